/* clgp_linalg.c: see clgp_linalg.h. Part of the clgp_casadi runtime; ISO C99, libm only. */
#include <math.h>

#include "clgp_linalg.h"

/* x . y over n entries, in four interleaved partial sums (independent chains: the loop is
 * not bound by the latency of one addition; the order is fixed, so the result is too). */
clgp_real clgp_dot(const clgp_real *x, const clgp_real *y, int n) {
  clgp_real s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  int k = 0;
  for (; k + 4 <= n; k += 4) {
    s0 += x[k] * y[k];
    s1 += x[k + 1] * y[k + 1];
    s2 += x[k + 2] * y[k + 2];
    s3 += x[k + 3] * y[k + 3];
  }
  for (; k < n; ++k) s0 += x[k] * y[k];
  return (s0 + s1) + (s2 + s3);
}

/* A = L L^T in place (lower; the strict upper triangle is zeroed). 0 on success, else the
 * (1-based) index of the first pivot that is not positive (LAPACK dpotrf's criterion). */
int clgp_chol(clgp_real *A, int n, int ld) {
  int i, j;
  for (j = 0; j < n; ++j) {
    clgp_real s = A[j * ld + j] - clgp_dot(A + j * ld, A + j * ld, j);
    if (!(s > 0.0)) return j + 1;
    s = CLGP_SQRT(s);
    A[j * ld + j] = s;
    s = 1.0 / s;
    for (i = j + 1; i < n; ++i) A[i * ld + j] = (A[i * ld + j] - clgp_dot(A + i * ld, A + j * ld, j)) * s;
    for (i = 0; i < j; ++i) A[i * ld + j] = 0.0;
  }
  return 0;
}

/* b <- L^-1 b (forward substitution). */
void clgp_solve_lower(const clgp_real *L, int n, int ld, clgp_real *b) {
  int i;
  for (i = 0; i < n; ++i) b[i] = (b[i] - clgp_dot(L + i * ld, b, i)) / L[i * ld + i];
}

/* b <- L^-T b (back substitution). */
void clgp_solve_upper_t(const clgp_real *L, int n, int ld, clgp_real *b) {
  int i, k;
  for (i = n - 1; i >= 0; --i) {
    clgp_real v = b[i];
    for (k = i + 1; k < n; ++k) v -= L[k * ld + i] * b[k];
    b[i] = v / L[i * ld + i];
  }
}

/* L L^T + v v^T = L+ L+^T in O(n^2) (a stable update; v is overwritten). */
void clgp_chol_update(clgp_real *L, int n, int ld, clgp_real *v) {
  int i, k;
  for (k = 0; k < n; ++k) {
    clgp_real lkk = L[k * ld + k];
    clgp_real r = CLGP_SQRT(lkk * lkk + v[k] * v[k]);
    clgp_real c = r / lkk, s = v[k] / lkk, ci = lkk / r;
    L[k * ld + k] = r;
    for (i = k + 1; i < n; ++i) {
      L[i * ld + k] = (L[i * ld + k] + s * v[i]) * ci;
      v[i] = c * v[i] - s * L[i * ld + k];
    }
  }
}

/* Cyclic Jacobi rotations: the symmetric n x n a (row-major) becomes diagonal, its diagonal
 * the eigenvalues, accurate to a few ulp of ||a|| (as LAPACK's dsyevd). */
void clgp_sym_jacobi(clgp_real *a, int n) {
  int i, j, k, sweep;
  for (sweep = 0; sweep < 60; ++sweep) {
    clgp_real off = 0.0, diag = 0.0;
    for (i = 0; i < n; ++i) {
      diag += a[i * n + i] * a[i * n + i];
      for (j = i + 1; j < n; ++j) off += a[i * n + j] * a[i * n + j];
    }
    if (off <= 1e-36 * diag || off == 0.0) break;
    for (i = 0; i < n; ++i) {
      for (j = i + 1; j < n; ++j) {
        clgp_real apq = a[i * n + j], app, aqq, theta, t, c, s;
        if (apq == 0.0) continue;
        app = a[i * n + i];
        aqq = a[j * n + j];
        theta = (aqq - app) / (2.0 * apq);
        t = (theta >= 0 ? 1.0 : -1.0) / (CLGP_FABS(theta) + CLGP_SQRT(theta * theta + 1.0));
        c = 1.0 / CLGP_SQRT(t * t + 1.0);
        s = t * c;
        for (k = 0; k < n; ++k) { /* columns i, j */
          clgp_real aki = a[k * n + i], akj = a[k * n + j];
          a[k * n + i] = c * aki - s * akj;
          a[k * n + j] = s * aki + c * akj;
        }
        for (k = 0; k < n; ++k) { /* rows i, j */
          clgp_real aik = a[i * n + k], ajk = a[j * n + k];
          a[i * n + k] = c * aik - s * ajk;
          a[j * n + k] = s * aik + c * ajk;
        }
        a[i * n + j] = 0.0;
        a[j * n + i] = 0.0;
      }
    }
  }
}
