/* clgp_learner.c: see clgp_learner.h. Part of the clgp_casadi runtime (the same file in
 * every generated project and in `simulate`); ISO C99, libm only, no dynamic allocation. */
#include <math.h>
#include <string.h>

#include "clgp_learner.h"
#include "clgp_linalg.h"

#define NX CLGP_NX
#define NW CLGP_NW
#define NU CLGP_NU
#define NGP CLGP_NGP
#define NTHETA (NX + 2)

/* Work arrays of the generated functions (the largest over those called here). */
static casadi_int iw_step[CLGP_SZ_IW], iw_learn[CLGP_SZ_IW];
static casadi_real w_step[CLGP_SZ_W], w_learn[CLGP_SZ_W];

/* ---- GP window (docs/theory.md, "Online GP") ------------------------------------------- */

/* k(x, x2) from the generated kernel (the one CasADi SE kernel), with the given work arrays. */
static clgp_real kernel_in(const clgp_real *x, const clgp_real *x2, const clgp_real *ell, clgp_real sf2, casadi_int *iw,
                        casadi_real *w) {
  const casadi_real *arg[CLGP_SZ_ARG];
  casadi_real *res[CLGP_SZ_RES];
  clgp_real k;
  arg[0] = x;
  arg[1] = x2;
  arg[2] = ell;
  arg[3] = &sf2;
  res[0] = &k;
  CLGP_KERNEL(arg, res, iw, w, 0);
  return k;
}

static clgp_real kernel(const clgp_real *x, const clgp_real *x2, const clgp_real *ell, clgp_real sf2) {
  return kernel_in(x, x2, ell, sf2, iw_learn, w_learn);
}

/* The posterior mean mu(x) = sf2 sum_j alpha_j exp(sum_i c_i (x_i - X_ji)^2) over the n rows
 * of X (row-major, NX columns), with the step's work arrays (called from clgp_step): the
 * generated block of CLGP_GP_BLOCK points per call, so a call costs a fraction of its exps
 * and the block is straight-line code. A last partial block is padded with alpha = 0 (and
 * x's own inputs, whose exp is 1): its padding adds exactly 0. */
clgp_real clgp_window_mean(const clgp_real *X, const clgp_real *alpha, int n, const clgp_real *ell, clgp_real sf2,
                        const clgp_real *x) {
  const casadi_real *arg[CLGP_SZ_ARG];
  casadi_real *res[CLGP_SZ_RES];
  clgp_real mu = 0.0, part, Xt[CLGP_GP_BLOCK * NX], at[CLGP_GP_BLOCK];
  int j, i, full = n - n % CLGP_GP_BLOCK;
  arg[0] = x;
  arg[3] = ell;
  arg[4] = &sf2;
  res[0] = &part;
  for (j = 0; j < full; j += CLGP_GP_BLOCK) {
    arg[1] = X + j * NX;
    arg[2] = alpha + j;
    CLGP_GP_MEAN_BLOCK(arg, res, iw_step, w_step, 0);
    mu += part;
  }
  if (full < n) {
    for (j = 0; j < CLGP_GP_BLOCK; ++j) {
      for (i = 0; i < NX; ++i) Xt[j * NX + i] = full + j < n ? X[(full + j) * NX + i] : x[i];
      at[j] = full + j < n ? alpha[full + j] : 0.0;
    }
    arg[1] = Xt;
    arg[2] = at;
    CLGP_GP_MEAN_BLOCK(arg, res, iw_step, w_step, 0);
    mu += part;
  }
  return mu;
}

void clgp_window_init(clgp_window *g) { memset(g, 0, sizeof(*g)); }

/* L + (noise + j) I factorizable: the jitter loop of gp.regression.cholesky_with_jitter.
 * K holds the kernel matrix without noise (n x n, leading dimension NGP); the factor goes
 * to L. Returns 0 (jitter in *jitter), -1 for a non-finite K, or CLGP_ERR_PRECISION for a
 * window that cannot be factored in clgp_real: its largest kernel value is below CLGP_TINY
 * (float: subnormal, no jitter is representable relative to it), or it needs a jitter above
 * CLGP_JITTER_MAX max diag K (clgp_real.h: 10 in double, 1 % in float). */
static int cholesky_with_jitter(const clgp_real *K, int n, clgp_real noise, clgp_real *L, clgp_real *jitter) {
  clgp_real scale = CLGP_TINY, j = *jitter > 0.0 ? *jitter : 0.0;
  int a, b;
  for (a = 0; a < n; ++a) {
    if (!(CLGP_FABS(K[a * NGP + a]) < CLGP_HUGE)) return -1;
    if (CLGP_FABS(K[a * NGP + a]) > scale) scale = CLGP_FABS(K[a * NGP + a]);
  }
  if (!(scale > CLGP_TINY)) return CLGP_ERR_PRECISION;
  for (;;) {
    for (a = 0; a < n; ++a)
      for (b = 0; b < n; ++b) L[a * NGP + b] = K[a * NGP + b] + (a == b ? noise + j : 0.0);
    if (clgp_chol(L, n, NGP) == 0) {
      *jitter = j;
      return 0;
    }
    if (j > CLGP_JITTER_MAX * scale) return CLGP_ERR_PRECISION;
    j = 10.0 * j > CLGP_JITTER_STEP * scale ? 10.0 * j : CLGP_JITTER_STEP * scale;
  }
}

/* Full factorization of the window plus (optionally) one more point xnew. */
static int refactor(clgp_window *g, const clgp_real *xnew, clgp_real *K) {
  int n = g->size + (xnew ? 1 : 0), a, b;
  for (a = 0; a < n; ++a) {
    const clgp_real *xa = a < g->size ? g->X + a * NX : xnew;
    for (b = 0; b <= a; ++b) {
      const clgp_real *xb = b < g->size ? g->X + b * NX : xnew;
      clgp_real kab = kernel(xa, xb, g->ell, g->sf2);
      K[a * NGP + b] = kab;
      K[b * NGP + a] = kab;
    }
  }
  return cholesky_with_jitter(K, n, g->sn2, g->L, &g->jitter);
}

static void drop_oldest(clgp_window *g) {
  clgp_real v[NGP];
  int i, j, n = g->size - 1;
  if (g->factored) {
    for (i = 0; i < n; ++i) v[i] = g->L[(i + 1) * NGP];
    for (i = 0; i < n; ++i)
      for (j = 0; j <= i; ++j) g->L[i * NGP + j] = g->L[(i + 1) * NGP + j + 1];
    for (i = 0; i < n; ++i) g->L[i * NGP + n] = 0.0;
    for (j = 0; j <= n; ++j) g->L[n * NGP + j] = 0.0;
    clgp_chol_update(g->L, n, NGP, v);
  }
  memmove(g->X, g->X + NX, sizeof(clgp_real) * (size_t)(n * NX));
  memmove(g->y, g->y + 1, sizeof(clgp_real) * (size_t)n);
  g->size = n;
}

/* Append (x, y), dropping the oldest point when full; O(N^2) once factored (wk: scratch
 * of the rare full refactorization when a pivot loses accuracy). */
int clgp_window_add(clgp_window *g, clgp_refit_work *wk, const clgp_real *x, clgp_real y) {
  int i, n;
  if (g->size == NGP) drop_oldest(g);
  n = g->size;
  if (g->factored) {
    clgp_real noise = g->sn2 + g->jitter, kss = kernel(x, x, g->ell, g->sf2), d2;
    if (n == 0) {
      g->L[0] = CLGP_SQRT(kss + noise);
    } else {
      clgp_real l[NGP];
      for (i = 0; i < n; ++i) l[i] = kernel(g->X + i * NX, x, g->ell, g->sf2);
      clgp_solve_lower(g->L, n, NGP, l);
      d2 = kss + noise;
      for (i = 0; i < n; ++i) d2 -= l[i] * l[i];
      if (!(d2 >= 0.5 * noise)) { /* accuracy lost: refactor */
        int rc = refactor(g, x, wk->K);
        if (rc != 0) return rc;
      } else {
        for (i = 0; i < n; ++i) g->L[n * NGP + i] = l[i];
        g->L[n * NGP + n] = CLGP_SQRT(d2);
      }
    }
  }
  memcpy(g->X + n * NX, x, sizeof(clgp_real) * NX);
  g->y[n] = y;
  g->size = n + 1;
  return 0;
}

/* alpha = (K + (sn2 + jitter) I)^-1 y by two triangular solves. */
void clgp_window_alpha(clgp_window *g) {
  memcpy(g->alpha, g->y, sizeof(clgp_real) * (size_t)g->size);
  clgp_solve_lower(g->L, g->size, NGP, g->alpha);
  clgp_solve_upper_t(g->L, g->size, NGP, g->alpha);
}

/* log p(y | X, theta) and its gradient (gp.regression.GaussianProcess._evaluate):
 * theta = [log ell_1..n, log sf2, log sn2], K + (sn2 + jitter) I = L L^T in wk->A,
 * alpha in wk->alpha; grad_j = 1/2 sum_ab (alpha_a alpha_b - Ky^-1_ab) dK_ab/dtheta_j with
 * dK/dtheta from the generated kernel gradient. grad may be NULL. */
clgp_real clgp_gp_lml(const clgp_window *g, const clgp_real *theta, clgp_real *grad, clgp_refit_work *wk,
                   clgp_real jitter) {
  const casadi_real *arg[CLGP_SZ_ARG];
  casadi_real *res[CLGP_SZ_RES];
  clgp_real d[NX], ell[NX], kg[NX + 1], k, lml, sn2 = CLGP_EXP(theta[NX + 1]), sf2 = CLGP_EXP(theta[NX]);
  int N = g->size, a, b, i, j;
  for (i = 0; i < NX; ++i) ell[i] = CLGP_EXP(theta[i]);
  arg[0] = d;
  arg[1] = ell;
  arg[2] = &sf2;
  res[0] = &k;
  res[1] = kg;
  for (a = 0; a < N; ++a) /* the value alone here (the generated kernel; the gradient pass follows) */
    for (b = a; b < N; ++b) {
      k = kernel(g->X + a * NX, g->X + b * NX, ell, sf2);
      wk->K[a * NGP + b] = k;
      wk->K[b * NGP + a] = k;
    }
  for (a = 0; a < N; ++a)
    for (b = 0; b < N; ++b) wk->A[a * NGP + b] = wk->K[a * NGP + b] + (a == b ? sn2 + jitter : 0.0);
  if (clgp_chol(wk->A, N, NGP) != 0 && cholesky_with_jitter(wk->K, N, sn2, wk->A, &jitter) != 0)
    return -CLGP_HUGE;
  memcpy(wk->alpha, g->y, sizeof(clgp_real) * (size_t)N);
  clgp_solve_lower(wk->A, N, NGP, wk->alpha);
  clgp_solve_upper_t(wk->A, N, NGP, wk->alpha);
  lml = -0.5 * (clgp_real)N * CLGP_LOG(2.0 * 3.14159265358979323846);
  for (a = 0; a < N; ++a) lml += -0.5 * g->y[a] * wk->alpha[a] - CLGP_LOG(wk->A[a * NGP + a]);
  if (!grad) return lml;
  /* Ky^-1 = L^-T L^-1; the inverse of L is stored transposed in K (K is free now) */
  for (j = 0; j < N; ++j) { /* column j of L^-1 */
    for (i = 0; i < N; ++i) wk->tmp[i] = (i == j) ? 1.0 : 0.0;
    for (i = j; i < N; ++i)
      wk->tmp[i] = (wk->tmp[i] - clgp_dot(wk->A + i * NGP + j, wk->tmp + j, i - j)) / wk->A[i * NGP + i];
    for (i = 0; i < N; ++i) wk->K[j * NGP + i] = i >= j ? wk->tmp[i] : 0.0; /* row j of L^-T */
  }
  /* Kinv_ab = sum_q Linv_qa Linv_qb over q >= max(a, b): rows a and b of L^-T, contiguous */
  for (i = 0; i < NTHETA; ++i) grad[i] = 0.0;
  {
    clgp_real tr = 0.0, aa = 0.0;
    for (a = 0; a < N; ++a)
      for (b = a; b < N; ++b) {
        clgp_real kinv = clgp_dot(wk->K + a * NGP + b, wk->K + b * NGP + b, N - b), v;
        if (a == b) tr += kinv;
        v = (wk->alpha[a] * wk->alpha[b] - kinv) * (a == b ? 1.0 : 2.0);
        for (i = 0; i < NX; ++i) d[i] = g->X[a * NX + i] - g->X[b * NX + i];
        res[1] = kg;
        CLGP_KERNEL_GRAD(arg, res, iw_learn, w_learn, 0);
        for (i = 0; i <= NX; ++i) grad[i] += 0.5 * v * kg[i];
      }
    for (a = 0; a < N; ++a) aa += wk->alpha[a] * wk->alpha[a];
    grad[NX + 1] = 0.5 * sn2 * (aa - tr);
  }
  return lml;
}

/* Backtracking steps of one line search at most. */
#define LS_MAX 30

/* Projected gradient of f = -lml on the box: 0 where a bound is active. */
static clgp_real projected_norm(const clgp_real *x, const clgp_real *g, const clgp_real *lo, const clgp_real *hi) {
  clgp_real m = 0.0;
  int i;
  for (i = 0; i < NTHETA; ++i) {
    clgp_real pg = g[i];
    if ((x[i] <= lo[i] && pg > 0.0) || (x[i] >= hi[i] && pg < 0.0)) pg = 0.0;
    if (CLGP_FABS(pg) > m) m = CLGP_FABS(pg);
  }
  return m;
}

/* Minimize f = -lml from x (in place) by projected BFGS with Armijo backtracking on the box
 * [lo, hi]; the inverse-Hessian estimate starts as the identity, scaled by s^T y / y^T y
 * after the first step (Nocedal & Wright, eq. 6.20). Returns the final f (CLGP_HUGE if the
 * start cannot be evaluated). */
static clgp_real projected_bfgs(const clgp_window *g, clgp_refit_work *wk, const clgp_config *cfg, clgp_real *x,
                             const clgp_real *lo, const clgp_real *hi, long *evaluations, long *iterations) {
  clgp_real gr[NTHETA], xn[NTHETA], gn[NTHETA], p[NTHETA], s[NTHETA], yv[NTHETA], H[NTHETA * NTHETA];
  clgp_real Hy[NTHETA], f, fn = 0.0;
  int i, j, ls, free_[NTHETA], scaled = 0;
  long it;
  for (i = 0; i < NTHETA; ++i) x[i] = x[i] < lo[i] ? lo[i] : (x[i] > hi[i] ? hi[i] : x[i]);
  f = -clgp_gp_lml(g, x, gr, wk, cfg->gp_jitter);
  *evaluations += 1;
  if (!(f < CLGP_HUGE)) return CLGP_HUGE;
  for (i = 0; i < NTHETA; ++i) gr[i] = -gr[i];
  for (i = 0; i < NTHETA * NTHETA; ++i) H[i] = 0.0;
  for (i = 0; i < NTHETA; ++i) H[i * NTHETA + i] = 1.0;
  for (it = 0; it < cfg->refit_maxiter; ++it) {
    clgp_real slope = 0.0, pmax = 0.0, t = 1.0, sy = 0.0, yHy = 0.0;
    if (projected_norm(x, gr, lo, hi) < cfg->refit_gtol) break;
    for (i = 0; i < NTHETA; ++i) free_[i] = !((x[i] <= lo[i] && gr[i] > 0.0) || (x[i] >= hi[i] && gr[i] < 0.0));
    for (i = 0; i < NTHETA; ++i) {
      p[i] = 0.0;
      if (!free_[i]) continue;
      for (j = 0; j < NTHETA; ++j)
        if (free_[j]) p[i] -= H[i * NTHETA + j] * gr[j];
    }
    for (i = 0; i < NTHETA; ++i) slope += p[i] * gr[i];
    if (!(slope < 0.0)) { /* not a descent direction: restart from steepest descent */
      for (i = 0; i < NTHETA * NTHETA; ++i) H[i] = 0.0;
      for (i = 0; i < NTHETA; ++i) {
        H[i * NTHETA + i] = 1.0;
        p[i] = free_[i] ? -gr[i] : 0.0;
      }
    }
    for (i = 0; i < NTHETA; ++i)
      if (CLGP_FABS(p[i]) > pmax) pmax = CLGP_FABS(p[i]);
    if (pmax > 1.0) t = 1.0 / pmax; /* at most one e-fold per hyperparameter and step */
    for (ls = 0; ls < LS_MAX; ++ls) {
      clgp_real dec = 0.0;
      for (i = 0; i < NTHETA; ++i) {
        xn[i] = x[i] + t * p[i];
        xn[i] = xn[i] < lo[i] ? lo[i] : (xn[i] > hi[i] ? hi[i] : xn[i]);
        dec += gr[i] * (xn[i] - x[i]);
      }
      /* the first-order decrease of this step is below the relative tolerance: converged */
      if (-dec <= cfg->refit_ftol * (CLGP_FABS(f) > 1.0 ? CLGP_FABS(f) : 1.0)) {
        ls = LS_MAX;
        break;
      }
      fn = -clgp_gp_lml(g, xn, gn, wk, cfg->gp_jitter);
      *evaluations += 1;
      if (fn < CLGP_HUGE && fn <= f + 1e-4 * dec) break;
      t *= 0.5;
    }
    *iterations += 1;
    if (ls == LS_MAX) break; /* no decrease along p: converged to round-off */
    for (i = 0; i < NTHETA; ++i) {
      gn[i] = -gn[i];
      s[i] = xn[i] - x[i];
      yv[i] = gn[i] - gr[i];
      sy += s[i] * yv[i];
    }
    if (sy > 1e-12) { /* BFGS update of the inverse Hessian */
      if (!scaled) { /* the first step fixes the scale of the identity start */
        clgp_real yy = 0.0;
        for (i = 0; i < NTHETA; ++i) yy += yv[i] * yv[i];
        for (i = 0; i < NTHETA * NTHETA; ++i) H[i] *= sy / yy;
        scaled = 1;
      }
      for (i = 0; i < NTHETA; ++i) {
        Hy[i] = 0.0;
        for (j = 0; j < NTHETA; ++j) Hy[i] += H[i * NTHETA + j] * yv[j];
      }
      for (i = 0; i < NTHETA; ++i) yHy += yv[i] * Hy[i];
      for (i = 0; i < NTHETA; ++i)
        for (j = 0; j < NTHETA; ++j)
          H[i * NTHETA + j] += (sy + yHy) * s[i] * s[j] / (sy * sy) - (Hy[i] * s[j] + s[i] * Hy[j]) / sy;
    }
    {
      clgp_real scale = CLGP_FABS(f) > CLGP_FABS(fn) ? CLGP_FABS(f) : CLGP_FABS(fn);
      int done = (f - fn) <= cfg->refit_ftol * (scale > 1.0 ? scale : 1.0);
      memcpy(x, xn, sizeof(xn));
      memcpy(gr, gn, sizeof(gn));
      f = fn;
      if (done) break;
    }
  }
  return f;
}

/* Refit the hyperparameters on the window and refactor: with cfg->warm_start after a first fit,
 * from the last fit's theta (the window has moved by a few points, so its optimum is close);
 * else from each of the two data-derived starts (sn2 = sf2/100 for noisy data, sn2 at its
 * lower bound for noise-free data), the better optimum winning (the first on a tie); at most
 * cfg->refit_maxiter projected-BFGS iterations on the box of the log-hyperparameters
 * theta = [log ell_1..n, log sf2, log sn2]. With cfg->fixed_hyper the fixed values are used (a budgeted GP: one factorization). */
int clgp_window_refit(clgp_window *g, clgp_refit_work *wk, const clgp_config *cfg, long *evaluations,
                      long *iterations) {
  clgp_real lo[NTHETA], hi[NTHETA], x[NTHETA], x0[NTHETA], best_x[NTHETA], best_f = CLGP_HUGE;
  clgp_real mean, var, sf2g;
  int N = g->size, i, j, start;
  if (N < 2) return -2;
  if (cfg->fixed_hyper) {
    for (i = 0; i < NX; ++i) g->ell[i] = cfg->fixed_ell[i];
    g->sf2 = cfg->fixed_sf2;
    g->sn2 = cfg->fixed_sn2;
  } else {
    for (i = 0; i < NX; ++i) {
      lo[i] = cfg->log_ell_lo;
      hi[i] = cfg->log_ell_hi;
    }
    lo[NX] = cfg->log_sf2_lo;
    hi[NX] = cfg->log_sf2_hi;
    lo[NX + 1] = cfg->log_sn2_lo;
    hi[NX + 1] = cfg->log_sn2_hi;
    /* data-derived start: ell_i = std of column i (1 if 0), sf2 = mean(y^2) (1 if 0) */
    for (i = 0; i < NX; ++i) {
      mean = 0.0;
      var = 0.0;
      for (j = 0; j < N; ++j) mean += g->X[j * NX + i];
      mean /= N;
      for (j = 0; j < N; ++j) var += (g->X[j * NX + i] - mean) * (g->X[j * NX + i] - mean);
      var = CLGP_SQRT(var / N);
      x0[i] = CLGP_LOG(var > 0.0 ? var : 1.0);
    }
    sf2g = 0.0;
    for (j = 0; j < N; ++j) sf2g += g->y[j] * g->y[j];
    sf2g /= N;
    if (sf2g == 0.0) sf2g = 1.0;
    x0[NX] = CLGP_LOG(sf2g);
    x0[NX + 1] = CLGP_LOG(1e-2 * sf2g);
    memcpy(best_x, x0, sizeof(best_x));
    if (cfg->warm_start && g->has_theta) { /* the window moved by a few points: one start, from the last fit */
      memcpy(x, g->theta, sizeof(x));
      best_f = projected_bfgs(g, wk, cfg, x, lo, hi, evaluations, iterations);
      memcpy(best_x, x, sizeof(best_x));
    } else {
      for (start = 0; start < 2; ++start) {
        clgp_real f;
        memcpy(x, x0, sizeof(x));
        x[NX + 1] = start == 0 ? CLGP_LOG(1e-2 * sf2g) : lo[NX + 1];
        f = projected_bfgs(g, wk, cfg, x, lo, hi, evaluations, iterations);
        if (f < best_f) {
          best_f = f;
          memcpy(best_x, x, sizeof(best_x));
        }
      }
    }
    if (!(best_f < CLGP_HUGE)) return -1;
    for (i = 0; i < NX; ++i) g->ell[i] = CLGP_EXP(best_x[i]);
    g->sf2 = CLGP_EXP(best_x[NX]);
    g->sn2 = CLGP_EXP(best_x[NX + 1]);
    memcpy(g->theta, best_x, sizeof(g->theta));
    g->has_theta = 1;
  }
  g->jitter = cfg->gp_jitter;
  i = refactor(g, 0, wk->K);
  if (i != 0) return i;
  g->factored = 1;
  return 0;
}

/* ---- the controller ---------------------------------------------------------------------- */

/* cl_M = cl_matrix(Z^T Z), the generated stack matrix of the CL step. */
static void stack_matrix(const clgp_real *ZtZ, clgp_real *cl_M) {
  const casadi_real *arg[CLGP_SZ_ARG];
  casadi_real *res[CLGP_SZ_RES];
  arg[0] = ZtZ; /* symmetric: row- = column-major */
  res[0] = cl_M;
  CLGP_CL_MATRIX(arg, res, iw_learn, w_learn, 0);
}

void clgp_init(clgp_controller *c, const clgp_real *w0, const clgp_real *x0) {
  static const clgp_config cfg = CLGP_DEFAULT_CONFIG;
  clgp_init_config(c, &cfg, w0, x0);
}

void clgp_init_config(clgp_controller *c, const clgp_config *cfg, const clgp_real *w0, const clgp_real *x0) {
  int i;
  memset(c, 0, sizeof(*c));
  c->cfg = *cfg;
#if CLGP_ACCEL_ESTIMATED
  {
    const casadi_real *arg[CLGP_SZ_ARG];
    casadi_real *res[CLGP_SZ_RES];
    arg[0] = x0;
    res[0] = c->sense;
    CLGP_SENSE_INIT(arg, res, iw_learn, w_learn, 0);
  }
#else
  (void)x0;
#endif
  for (i = 0; i < NW; ++i) c->w[i] = w0[i];
  for (i = 0; i < NU * NX; ++i) c->par[0].ell_gp[i] = c->par[1].ell_gp[i] = 1.0;
  for (i = 0; i < NU; ++i) c->par[0].sf2_gp[i] = c->par[1].sf2_gp[i] = 1.0;
  clgp_stack_init(&c->stack);
  for (i = 0; i < NU; ++i) clgp_window_init(&c->win[i]);
  stack_matrix(c->stack.ZtZ, c->par[0].cl_M); /* the empty stack's (all-zero Z^T Z) */
  memcpy(c->par[1].cl_M, c->par[0].cl_M, sizeof(c->par[1].cl_M));
}

static int all_finite(const clgp_real *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!(CLGP_FABS(v[i]) < CLGP_HUGE)) return 0;
  return 1;
}

/* The fault path: the safe command on every channel, learning frozen, the fault counted. */
static int fault(clgp_controller *c, int status, int what, clgp_real *u) {
  int i;
  if (!c->frozen) c->fault_what = what;
  for (i = 0; i < NU; ++i) {
    u[i] = c->cfg.safe_command == CLGP_SAFE_ZERO ? 0.0 : c->u_safe[i];
    c->m_rob[i] = 0.0;
  }
  c->frozen = 1;
  c->faults += 1;
  c->k += 1;
  return status;
}

/* One sample: u_k (CLGP_NU commands) from the generated step with the published parameters. */
int clgp_step(clgp_controller *c, CLGP_REFERENCE_ARG, const clgp_real *x, const clgp_real *a_meas, clgp_real *u) {
  const casadi_real *arg[CLGP_SZ_ARG];
  casadi_real *res[CLGP_SZ_RES];
  const clgp_config *cfg = &c->cfg;
  const clgp_params *p;
  clgp_real learn = (c->k < cfg->k_learn_end && !c->frozen) ? 1.0 : 0.0;
  clgp_real w_next[NW], phi[NU * NW], s[NU], V[NU], m_next[NU], w_phi[NU], u_gp[NU], u_rob[NU], u_fbl[NU];
  clgp_real u_sfb[NU], u_ref[NU], cmd[NU], sat[NU], a[NU], zrow[NU * NW], zy[NU];
  clgp_real novelty = 0.0;
  int flags = 0, status = CLGP_OK, i, j;
  long k = c->k;
  const clgp_real *zphi = phi; /* the stack regressor as the step gives it (column-major) */
#if CLGP_ACCEL_ESTIMATED
  clgp_real sense_next[CLGP_NSENSE], stack_phi[NU * NW];
#endif
  if (!all_finite(x, NX)) return fault(c, CLGP_FAULT_INPUT, 1, u);
  if (!all_finite(a_meas, NU)) return fault(c, CLGP_FAULT_INPUT, 2, u);
  memcpy(a, a_meas, sizeof(a));
  for (i = 0; i < NU; ++i) {
    u_gp[i] = 0.0;
    sat[i] = 0.0;
  }
#if CLGP_ACCEL_ESTIMATED
  { /* no x_n' sensor: a from the observer, the stack pair from integral CL (a_meas unused) */
    const casadi_real *sarg[CLGP_SZ_ARG];
    casadi_real *sres[CLGP_SZ_RES];
    sarg[0] = c->sense;
    sarg[1] = x;
    sarg[2] = c->w;
    sarg[3] = c->u_prev;
    sres[0] = sense_next;
    sres[1] = a;
    sres[2] = stack_phi;
    sres[3] = zy;
    if (CLGP_SENSE(sarg, sres, iw_step, w_step, 0) || !all_finite(a, NU)) return fault(c, CLGP_FAULT_OUTPUT, 2, u);
    zphi = stack_phi;
  }
#else
  memcpy(zy, a, sizeof(zy));
#endif
  p = &c->par[c->active];
  CLGP_ACQUIRE_FENCE();
  if (c->u_gp_fn) {
    if (k >= cfg->k_gp_comp) c->u_gp_fn(x, c->u_gp_ctx, u_gp);
  } else if (p->n_gp > 0) { /* each channel's window: its own alpha and hyperparameters, the shared inputs */
    for (i = 0; i < NU; ++i)
      u_gp[i] = clgp_window_mean(p->X_gp, p->alpha_gp + i * NGP, p->n_gp, p->ell_gp + i * NX, p->sf2_gp[i], x);
  }
#if CLGP_RUNTIME_REFERENCE
  arg[0] = r_ref;
#else
  arg[0] = &t;
#endif
  arg[1] = x;
  arg[2] = c->w;
  arg[3] = p->cl_M;
  arg[4] = p->Zty;
  arg[5] = &learn;
  arg[6] = c->m_rob;
  arg[7] = u_gp;
  arg[8] = a;
  res[0] = cmd;
  res[1] = w_next;
  res[2] = u_gp;
  res[3] = u_rob;
  res[4] = s;
  res[5] = V;
  res[6] = m_next;
  res[7] = phi;
  res[8] = w_phi;
  res[9] = u_fbl;
  res[10] = u_sfb;
  res[11] = u_ref;
  res[12] = c->x_ref;
  if (CLGP_STEP_RECORD(arg, res, iw_step, w_step, 0)) return fault(c, CLGP_FAULT_OUTPUT, 3, u);
  if (!all_finite(cmd, NU)) return fault(c, CLGP_FAULT_OUTPUT, 3, u);
  if (!all_finite(w_next, NW)) return fault(c, CLGP_FAULT_OUTPUT, 4, u);
  memcpy(u, cmd, sizeof(cmd));
#if CLGP_ACTUATED
  { /* the generated actuator: limit the commands; pause CL where an acting u is limited */
    clgp_real u_act[NU], w_gated[NW];
    int any = 0;
    arg[0] = cmd;
    arg[1] = c->u_sent;
    res[0] = u;
    res[1] = sat;
    if (CLGP_ACTUATOR(arg, res, iw_step, w_step, 0)) return fault(c, CLGP_FAULT_OUTPUT, 3, u);
    memcpy(c->u_sent, u, sizeof(c->u_sent));
    memcpy(u_act, u, sizeof(u_act));
#if CLGP_DELAY > 0
    { /* what acts now was sent CLGP_DELAY samples ago (zeros before) */
      int d = (int)(k % CLGP_DELAY) * NU;
      for (i = 0; i < NU; ++i) {
        clgp_real s_now = sat[i];
        u_act[i] = c->delay_u[d + i];
        sat[i] = c->delay_sat[d + i];
        c->delay_u[d + i] = u[i];
        c->delay_sat[d + i] = s_now;
      }
    }
#endif
    arg[0] = c->w;
    arg[1] = w_next;
    arg[2] = sat;
    res[0] = w_gated;
    if (CLGP_GATE(arg, res, iw_step, w_step, 0)) return fault(c, CLGP_FAULT_OUTPUT, 4, u);
    memcpy(w_next, w_gated, sizeof(w_gated));
    for (i = 0; i < NU; ++i) any |= sat[i] != 0.0;
    if (any) c->saturated += 1;
    memcpy(c->u_prev, u_act, sizeof(u_act));
  }
#else
  memcpy(c->u_prev, u, sizeof(c->u_prev));
#endif
  /* the stack regressor row-major (the stack's rows: channel i's regressor row is row i) */
  for (i = 0; i < NU; ++i)
    for (j = 0; j < NW; ++j) zrow[i * NW + j] = zphi[j * NU + i];
  { /* novelty ||Phi - Phi_last||_F^2 / ||Phi||_F against the published Phi_last (0 for Phi = 0) */
    clgp_real nrm = 0.0, d2 = 0.0;
    for (i = 0; i < NU * NW; ++i) {
      nrm += zrow[i] * zrow[i];
      d2 += (zrow[i] - p->phi_last[i]) * (zrow[i] - p->phi_last[i]);
    }
    nrm = CLGP_SQRT(nrm);
    novelty = nrm > 0.0 ? d2 / nrm : 0.0;
  }
  if (learn != 0.0 && k >= cfg->k_stack_from && novelty >= cfg->eps_rec) flags |= CLGP_SAMPLE_STACK;
  if (cfg->gp_on && !c->u_gp_fn && !c->frozen) {
    if (k >= cfg->k_gp_data && (k - cfg->k_gp_data) % cfg->gp_every == 0) flags |= CLGP_SAMPLE_GP_DATA;
    if (k + 1 >= cfg->k_gp_comp && (k + 1 - cfg->k_gp_comp) % cfg->gp_refit_every == 0)
      flags |= CLGP_SAMPLE_REFIT;
  }
  if (flags) {
    int h = c->head, nh = (h + 1) % CLGP_QUEUE;
    if (nh == c->tail) {
      c->dropped += 1;
      status |= CLGP_DROPPED;
    } else {
      clgp_sample *q = &c->q[h];
      q->k = k;
      q->flags = flags;
      memcpy(q->x, x, sizeof(q->x));
      memcpy(q->phi, zrow, sizeof(q->phi));
      memcpy(q->a, zy, sizeof(q->a));
      for (i = 0; i < NU; ++i) q->target[i] = cfg->gp_sign * (a[i] - w_phi[i]);
      CLGP_PUBLISH_FENCE();
      c->head = nh;
    }
  }
  for (i = 0; i < NU; ++i) c->m_rob[i] = cfg->robust_on ? m_next[i] : 0.0;
#if CLGP_ACCEL_ESTIMATED
  memcpy(c->sense, sense_next, sizeof(sense_next));
#endif
  memcpy(c->w, w_next, sizeof(w_next));
  memcpy(c->phi, phi, sizeof(phi));
  for (i = 0; i < NU; ++i) {
    clgp_real *lg = c->log + i;
    lg[CLGP_LOG_U * NU] = cmd[i];
    lg[CLGP_LOG_U_FBL * NU] = u_fbl[i];
    lg[CLGP_LOG_U_SFB * NU] = u_sfb[i];
    lg[CLGP_LOG_U_REF * NU] = u_ref[i];
    lg[CLGP_LOG_U_GP * NU] = u_gp[i];
    lg[CLGP_LOG_U_ROB * NU] = u_rob[i];
    lg[CLGP_LOG_S * NU] = s[i];
    lg[CLGP_LOG_V * NU] = V[i];
    lg[CLGP_LOG_A * NU] = a[i];
    lg[CLGP_LOG_GP_TARGET * NU] = cfg->gp_sign * (a[i] - w_phi[i]);
    lg[CLGP_LOG_NOVELTY * NU] = novelty;
    lg[CLGP_LOG_M_NEXT * NU] = c->m_rob[i];
    lg[CLGP_LOG_U_APPLIED * NU] = c->u_prev[i];
    lg[CLGP_LOG_SATURATED * NU] = sat[i] != 0.0 ? 1.0 : 0.0;
    lg[CLGP_LOG_STACK_Y * NU] = zy[i];
  }
  memcpy(c->u_safe, u, sizeof(c->u_safe));
  c->k = k + 1;
  return status;
}

/* Write the inactive parameter set from the learner's state and publish it. */
static void publish(clgp_controller *c) {
  int next = 1 - c->active, i;
  clgp_params *p = &c->par[next];
  const clgp_window *g = &c->win[0]; /* every channel's window holds the same inputs x_k */
  stack_matrix(c->stack.ZtZ, p->cl_M);
  memcpy(p->Zty, c->stack.Zty, sizeof(p->Zty));
  memcpy(p->phi_last, c->stack.phi_last, sizeof(p->phi_last));
  if (g->factored) {
    memcpy(p->X_gp, g->X, sizeof(clgp_real) * (size_t)(g->size * NX));
    for (i = 0; i < NU; ++i) {
      memcpy(p->alpha_gp + i * NGP, c->win[i].alpha, sizeof(clgp_real) * (size_t)g->size);
      memcpy(p->ell_gp + i * NX, c->win[i].ell, sizeof(clgp_real) * NX);
      p->sf2_gp[i] = c->win[i].sf2;
    }
    p->n_gp = g->size;
  } else {
    const clgp_params *q = &c->par[c->active];
    memcpy(p->X_gp, q->X_gp, sizeof(p->X_gp));
    memcpy(p->alpha_gp, q->alpha_gp, sizeof(p->alpha_gp));
    memcpy(p->ell_gp, q->ell_gp, sizeof(p->ell_gp));
    memcpy(p->sf2_gp, q->sf2_gp, sizeof(p->sf2_gp));
    p->n_gp = q->n_gp;
  }
  CLGP_PUBLISH_FENCE();
  c->active = next;
}

/* Consume the queued samples (history stack, GP windows and refits). Returns 0, or -1 if a
 * refit failed (c->error set), -2 if a refit found < 2 points and CLGP_ERR_PRECISION if a
 * window cannot be factored in clgp_real. Every channel's window takes the same inputs x_k
 * with its own target and is refitted at the same samples, each with its own
 * hyperparameters: the channels' disturbances differ in scale (a shoulder's load torque is
 * not an elbow's) and in how fast they vary with x, so one shared sf2 and ell would fit
 * neither; independent outputs also keep each refit the SISO one (docs/theory.md,
 * "Multi-input plants"). */
int clgp_learn(clgp_controller *c) {
  while (c->tail != c->head) {
    clgp_sample *q = &c->q[c->tail];
    int changed = 0, rc, i;
    CLGP_ACQUIRE_FENCE();
    if ((q->flags & CLGP_SAMPLE_STACK) && clgp_stack_consider(&c->stack, q->phi, q->a, c->cfg.eps_rec))
      changed = 1;
    if (q->flags & CLGP_SAMPLE_GP_DATA) {
      for (i = 0; i < NU; ++i) {
        rc = clgp_window_add(&c->win[i], &c->work, q->x, q->target[i]);
        if (rc != 0) return c->error = rc;
      }
      c->updates += 1;
      if (c->fits > 0) {
        for (i = 0; i < NU; ++i) clgp_window_alpha(&c->win[i]);
        changed = 1;
      }
    }
    if (q->flags & CLGP_SAMPLE_REFIT) {
      for (i = 0; i < NU; ++i) {
        rc = clgp_window_refit(&c->win[i], &c->work, &c->cfg, &c->evaluations, &c->iterations);
        if (rc != 0) return c->error = rc;
        clgp_window_alpha(&c->win[i]);
      }
      c->fits += 1;
      changed = 1;
    }
    c->tail = (c->tail + 1) % CLGP_QUEUE;
    if (changed) publish(c);
  }
  return 0;
}

unsigned long clgp_sizeof_controller(void) { return (unsigned long)sizeof(clgp_controller); }
unsigned long clgp_sizeof_window(void) { return (unsigned long)sizeof(clgp_window); }
unsigned long clgp_sizeof_work(void) { return (unsigned long)sizeof(clgp_refit_work); }
unsigned long clgp_sizeof_config(void) { return (unsigned long)sizeof(clgp_config); }

void clgp_set_compensator(clgp_controller *c, clgp_u_gp_fn fn, void *ctx) {
  c->u_gp_fn = fn;
  c->u_gp_ctx = ctx;
}

/* The learner's counters and the GP windows' hyperparameters, for a binding:
 * out = [fits, window updates, LML evaluations, iterations, window size, sf2, sn2,
 *        dropped, saturated, faults, stack size, ell_1..ell_n] for channel 0, then
 *        [sf2, sn2, ell_1..ell_n] of each channel 1..CLGP_NU-1 (CLGP_NSUMMARY numbers). */
void clgp_summary(const clgp_controller *c, clgp_real *out) {
  int i, j;
  out[0] = (clgp_real)c->fits;
  out[1] = (clgp_real)c->updates;
  out[2] = (clgp_real)c->evaluations;
  out[3] = (clgp_real)c->iterations;
  out[4] = (clgp_real)c->win[0].size;
  out[5] = c->win[0].sf2;
  out[6] = c->win[0].sn2;
  out[7] = (clgp_real)c->dropped;
  out[8] = (clgp_real)c->saturated;
  out[9] = (clgp_real)c->faults;
  out[10] = (clgp_real)c->stack.size;
  for (i = 0; i < NX; ++i) out[11 + i] = c->win[0].ell[i];
  for (j = 1; j < NU; ++j) {
    clgp_real *o = out + 11 + NX + (j - 1) * (NX + 2);
    o[0] = c->win[j].sf2;
    o[1] = c->win[j].sn2;
    for (i = 0; i < NX; ++i) o[2 + i] = c->win[j].ell[i];
  }
}
