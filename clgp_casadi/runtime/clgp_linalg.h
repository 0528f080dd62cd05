/* clgp_linalg.h: the dense linear algebra of the clgp_casadi runtime (row-major, leading
 * dimension ld, no allocation): Cholesky factor, triangular solves, the rank-one update and
 * the extreme eigenvalues of a small symmetric matrix. */
#ifndef CLGP_LINALG_H
#define CLGP_LINALG_H

/* x . y (four partial sums, a fixed order). */
double clgp_dot(const double *x, const double *y, int n);
/* A = L L^T in place (lower; the strict upper triangle zeroed); 0, or the 1-based first bad pivot. */
int clgp_chol(double *A, int n, int ld);
/* b <- L^-1 b. */
void clgp_solve_lower(const double *L, int n, int ld, double *b);
/* b <- L^-T b. */
void clgp_solve_upper_t(const double *L, int n, int ld, double *b);
/* L L^T + v v^T = L+ L+^T in O(n^2) (v is overwritten). */
void clgp_chol_update(double *L, int n, int ld, double *v);
/* Cyclic Jacobi: a (symmetric n x n, row-major) becomes diagonal; its diagonal the eigenvalues. */
void clgp_sym_jacobi(double *a, int n);

#endif /* CLGP_LINALG_H */
