/* clgp_linalg.h: the dense linear algebra of the clgp_casadi runtime (row-major, leading
 * dimension ld, no allocation): Cholesky factor, triangular solves, the rank-one update and
 * the extreme eigenvalues of a small symmetric matrix. */
#ifndef CLGP_LINALG_H
#define CLGP_LINALG_H

#include "clgp_real.h"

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
/* lambda_min and lambda_max of the symmetric n x n matrix a (overwritten), cyclic Jacobi. */
void clgp_sym_eig_extremes(clgp_real *a, int n, clgp_real *lo, clgp_real *hi);

#endif /* CLGP_LINALG_H */
