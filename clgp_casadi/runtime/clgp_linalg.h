/* clgp_linalg.h: the dense linear algebra of the clgp_casadi runtime (row-major, leading
 * dimension ld, no allocation): Cholesky factor, triangular solves, the rank-one update and
 * the extreme eigenvalues of a small symmetric matrix. */
#ifndef CLGP_LINALG_H
#define CLGP_LINALG_H

#include "clgp_real.h"

/* x . y (four partial sums, a fixed order). */
clgp_real clgp_dot(const clgp_real *x, const clgp_real *y, int n);
/* A = L L^T in place (lower; the strict upper triangle zeroed); 0, or the 1-based first bad pivot. */
int clgp_chol(clgp_real *A, int n, int ld);
/* b <- L^-1 b. */
void clgp_solve_lower(const clgp_real *L, int n, int ld, clgp_real *b);
/* b <- L^-T b. */
void clgp_solve_upper_t(const clgp_real *L, int n, int ld, clgp_real *b);
/* L L^T + v v^T = L+ L+^T in O(n^2) (v is overwritten). */
void clgp_chol_update(clgp_real *L, int n, int ld, clgp_real *v);
/* Cyclic Jacobi: a (symmetric n x n, row-major) becomes diagonal; its diagonal the eigenvalues. */
void clgp_sym_jacobi(clgp_real *a, int n);

#endif /* CLGP_LINALG_H */
