/* clgp_stack.c: see clgp_stack.h. Part of the clgp_casadi runtime; ISO C99, libm only. */
#include <float.h>
#include <math.h>
#include <string.h>

#include "clgp_linalg.h"
#include "clgp_stack.h"

#define NW CLGP_NW
#define NU CLGP_NU
#define NSTACK CLGP_NSTACK
#define NS (NU * NW) /* numbers in one sample's regressor */

/* ---- history stack (docs/theory.md, "History stack") ------------------------------------- */

void clgp_stack_init(clgp_stack *s) { memset(s, 0, sizeof(*s)); }

/* ||Phi - Phi_last||_F^2 / ||Phi||_F (CLGP_HUGE before the first sample, 0 for Phi = 0). */
clgp_real clgp_stack_novelty(const clgp_stack *s, const clgp_real *phi) {
  clgp_real nrm = 0.0, d2 = 0.0;
  int i;
  if (!s->has_last) return CLGP_HUGE;
  for (i = 0; i < NS; ++i) nrm += phi[i] * phi[i];
  nrm = CLGP_SQRT(nrm);
  if (nrm == 0.0) return 0.0;
  for (i = 0; i < NS; ++i) d2 += (phi[i] - s->phi_last[i]) * (phi[i] - s->phi_last[i]);
  return d2 / nrm;
}

/* The spectrum of Z^T Z, computed once per change of the stack. */
static void stack_eigen(clgp_stack *s) {
  if (!s->lam_valid) {
    clgp_real lo = 0.0, hi = 0.0;
    int i;
    memset(s->eig, 0, sizeof(s->eig));
    if (s->size > 0) {
      clgp_real a[NW * NW];
      memcpy(a, s->ZtZ, sizeof(a));
      clgp_sym_jacobi(a, NW);
      lo = hi = a[0];
      for (i = 0; i < NW; ++i) {
        s->eig[i] = a[i * NW + i];
        if (s->eig[i] < lo) lo = s->eig[i];
        if (s->eig[i] > hi) hi = s->eig[i];
      }
    }
    s->lam_min = lo > 0.0 ? lo : 0.0;
    s->lam_max = hi > 0.0 ? hi : 0.0;
    s->lam_valid = 1;
  }
}

/* lambda_min(Z^T Z) (0 for an empty stack; clipped at 0). */
clgp_real clgp_stack_lambda_min(clgp_stack *s) {
  stack_eigen(s);
  return s->lam_min;
}

/* lambda_max(Z^T Z) (0 for an empty stack). */
clgp_real clgp_stack_lambda_max(clgp_stack *s) {
  stack_eigen(s);
  return s->lam_max;
}

/* The replacement rule, deterministic and explicit about rank deficiency (docs/theory.md,
 * "History stack"). With B = Z^T Z + Phi^T Phi, eigenvalues below the floor delta = c m eps
 * (lambda_max(Z^T Z) + ||Phi||_F^2) -- Weyl's bound on lambda_max(B), above every candidate's
 * Gram matrix -- are round-off: numerically zero. A Gram matrix scores (r, l): its numerical
 * rank r and its smallest eigenvalue above delta (0 at rank 0). A score beats another if its
 * rank is higher, or the rank is equal and l is larger by more than delta. The candidates
 * whose score beats the current stack's are eligible; among them the best wins, ties (within
 * delta, in index order) to the lower index. While the stack is rank-deficient this maximizes
 * the rank first, then the smallest nonzero eigenvalue, instead of comparing eigenvalues that
 * are all round-off. c = CLGP_EIG_FLOOR (clgp_real.h): 64 in double; 1 in float, the backward
 * error of the Jacobi sweep itself, since 64 m eps is 3e-5 lambda_max in float, the size of
 * the single-replacement gains that raise lambda_min. */
static void score(clgp_real *a, clgp_real floor_, int *rank, clgp_real *lam) {
  int i;
  clgp_sym_jacobi(a, NW);
  *rank = 0;
  *lam = 0.0;
  for (i = 0; i < NW; ++i) {
    clgp_real d = a[i * NW + i];
    if (d > floor_) {
      if (*rank == 0 || d < *lam) *lam = d;
      *rank += 1;
    }
  }
}

static int beats(int r1, clgp_real l1, int r0, clgp_real l0, clgp_real floor_) {
  return r1 > r0 || (r1 == r0 && l1 > l0 + floor_);
}

/* The Schur pre-test margin: z_j^T M^-1 z_j >= 1 + SCHUR_MARGIN rules candidate j out. It
 * leaves near-ties to the eigenvalue comparison: 1e-9 in double; in float (eps 1.2e-7, and M
 * nearly singular by construction) 1e-3, below which q's round-off decided the float stack. */
#if CLGP_REAL_FLOAT
#define SCHUR_MARGIN 1e-3
#else
#define SCHUR_MARGIN 1e-9
#endif

/* The eligible stored sample whose replacement by Phi scores best, or -1. At full numerical
 * rank the exact pre-test comes first. Replacing sample j (rows Z_j, NU x m) gives B - Z_j^T
 * Z_j, which can exceed tau = lambda_min(Z^T Z) + delta only if M = B - tau I > 0 (the
 * candidate is below B) and M - Z_j^T Z_j > 0, i.e. (Schur complement of the block matrix
 * [[M, Z_j^T], [Z_j, I]]) I - Z_j M^-1 Z_j^T > 0, i.e. lambda_max(Z_j M^-1 Z_j^T) < 1. That
 * lambda_max is at least every diagonal entry q_ji = ||L^-1 z_ji||^2 (z_ji: row i of Z_j, M =
 * L L^T), so q_j = max_i q_ji >= 1 rules sample j out; with one channel q_j is z_j^T M^-1 z_j
 * and the test is exact. One m x m Cholesky factor and NU triangular solves per sample; only
 * the samples it leaves (q_j below 1 + a margin for round-off, usually none or a few) are
 * scored by their eigenvalues. */
static int best_replacement(clgp_stack *s, const clgp_real *phi) {
  clgp_real B[NW * NW], M[NW * NW], dinv[NW], cand[NW * NW], q[NSTACK], floor_, l0 = 0.0, lbest = 0.0, pp = 0.0;
  int i, j, k, r, c, r0 = 0, rbest = -1, jbest = -1, full;
  stack_eigen(s);
  for (i = 0; i < NS; ++i) pp += phi[i] * phi[i];
  floor_ = CLGP_EIG_FLOOR * NW * CLGP_EPSILON * (s->lam_max + pp);
  for (i = 0; i < NW; ++i)
    if (s->eig[i] > floor_) {
      if (r0 == 0 || s->eig[i] < l0) l0 = s->eig[i];
      r0 += 1;
    }
  for (i = 0; i < NW; ++i)
    for (j = 0; j < NW; ++j) {
      clgp_real b = s->ZtZ[i * NW + j];
      for (c = 0; c < NU; ++c) b += phi[c * NW + i] * phi[c * NW + j];
      B[i * NW + j] = b;
    }
  full = r0 == NW;
  if (full) {
    clgp_real tau = l0 + floor_, qmin = CLGP_HUGE;
    for (i = 0; i < NW; ++i)
      for (j = 0; j < NW; ++j) M[i * NW + j] = B[i * NW + j] - (i == j ? tau : 0.0);
    if (clgp_chol(M, NW, NW) != 0) return -1;
    for (i = 0; i < NW; ++i) dinv[i] = 1.0 / M[i * NW + i];
    for (r = 0; r < NSTACK; ++r) { /* q_r = max_c ||L^-1 z_rc||^2, forward substitution */
      q[r] = 0.0;
      for (c = 0; c < NU; ++c) {
        const clgp_real *z = s->Z + (r * NU + c) * NW;
        clgp_real v[NW], qr = 0.0;
        for (i = 0; i < NW; ++i) {
          clgp_real acc = z[i];
          for (k = 0; k < i; ++k) acc -= M[i * NW + k] * v[k];
          v[i] = acc * dinv[i];
          qr += v[i] * v[i];
        }
        if (c == 0 || qr > q[r]) q[r] = qr;
      }
      if (q[r] < qmin) qmin = q[r];
    }
    if (qmin >= 1.0 + SCHUR_MARGIN) return -1;
  }
  for (r = 0; r < NSTACK; ++r) {
    const clgp_real *z = s->Z + r * NS;
    clgp_real l;
    int rk;
    if (full && q[r] >= 1.0 + SCHUR_MARGIN) continue; /* cannot beat the current stack */
    for (i = 0; i < NW; ++i)
      for (j = 0; j < NW; ++j) {
        clgp_real b = B[i * NW + j];
        for (c = 0; c < NU; ++c) b -= z[c * NW + i] * z[c * NW + j];
        cand[i * NW + j] = b;
      }
    score(cand, floor_, &rk, &l);
    if (!beats(rk, l, r0, l0, floor_)) continue;
    if (jbest < 0 || beats(rk, l, rbest, lbest, floor_)) {
      rbest = rk;
      lbest = l;
      jbest = r;
    }
  }
  return jbest;
}

/* Record (Phi, y) if novel and useful; 1 if the stack changed. */
int clgp_stack_consider(clgp_stack *s, const clgp_real *phi, const clgp_real *y, clgp_real eps_rec) {
  int i, j, r, rows;
  if (clgp_stack_novelty(s, phi) < eps_rec) return 0;
  if (s->size < NSTACK) {
    memcpy(s->Z + s->size * NS, phi, sizeof(clgp_real) * NS);
    memcpy(s->y + s->size * NU, y, sizeof(clgp_real) * NU);
    s->size += 1;
  } else {
    r = best_replacement(s, phi);
    if (r < 0) return 0;
    memcpy(s->Z + r * NS, phi, sizeof(clgp_real) * NS);
    memcpy(s->y + r * NU, y, sizeof(clgp_real) * NU);
    s->replaced += 1;
  }
  memcpy(s->phi_last, phi, sizeof(clgp_real) * NS);
  s->has_last = 1;
  s->recorded += 1;
  rows = s->size * NU; /* Z^T Z and Z^T y over every stored row */
  for (i = 0; i < NW; ++i) {
    clgp_real b = 0.0;
    for (j = 0; j < NW; ++j) {
      clgp_real a = 0.0;
      for (r = 0; r < rows; ++r) a += s->Z[r * NW + i] * s->Z[r * NW + j];
      s->ZtZ[i * NW + j] = a;
    }
    for (r = 0; r < rows; ++r) b += s->Z[r * NW + i] * s->y[r];
    s->Zty[i] = b;
  }
  s->lam_valid = 0;
  return 1;
}


unsigned long clgp_sizeof_stack(void) { return (unsigned long)sizeof(clgp_stack); }
