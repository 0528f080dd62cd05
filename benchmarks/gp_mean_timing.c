/* gp_mean_timing.c: the runtime's GP mean (clgp_window_mean, by blocks of the generated
 * gp_mean_block), linked from a generated project, against the per-point loop over the
 * generated kernel it replaced (benchmarks/gp_mean_bench.py). Both read the same window
 * (row-major N x NX) and call functions generated from the one SE kernel expression; only the
 * loop differs. Prints one JSON line: the ns per mean of each
 * form (the minimum and median over interleaved rounds) and their largest relative
 * difference over the test points. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "clgp_learner.h"

#define NX CLGP_NX
#define NMAX CLGP_NGP
#define ROUNDS 15

static casadi_int iw[CLGP_SZ_IW + 1];
static casadi_real w[CLGP_SZ_W + 1];
static double X[NMAX * NX], alpha[NMAX], ell[NX], sf2 = 1.3, xs[64 * NX];

static double per_point(const double *x, int n) { /* the form it replaced: one generated kernel call per point */
  const casadi_real *arg[CLGP_SZ_ARG];
  casadi_real *res[CLGP_SZ_RES];
  double mu = 0.0, k;
  int j;
  arg[0] = x;
  arg[2] = ell;
  arg[3] = &sf2;
  res[0] = &k;
  for (j = 0; j < n; ++j) {
    arg[1] = X + j * NX;
    CLGP_KERNEL(arg, res, iw, w, 0);
    mu += alpha[j] * k;
  }
  return mu;
}

/* the runtime's own (clgp_learner.c): blocks of the generated gp_mean_block */
static double blocked(const double *x, int n) { return clgp_window_mean(X, alpha, n, ell, sf2, x); }

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  double d = *(const double *)a - *(const double *)b;
  return (d > 0) - (d < 0);
}

int main(int argc, char **argv) {
  int n = argc > 1 ? atoi(argv[1]) : 100, r, i, j, form;
  long calls = argc > 2 ? atol(argv[2]) : 20000, c;
  double t[3][ROUNDS], sink = 0.0, rel = 0.0;
  unsigned s = 12345u;
  if (n < 1 || n > NMAX) return 2;
  for (i = 0; i < n * NX; ++i) { /* a well-conditioned window: points spread over a unit box */
    s = s * 1103515245u + 12345u;
    X[i] = (double)(s >> 8) / 16777216.0 - 0.5;
  }
  for (j = 0; j < n; ++j) { /* weights of one sign: no cancellation, so the relative difference is round-off */
    s = s * 1103515245u + 12345u;
    alpha[j] = 0.1 + 0.9 * (double)(s >> 8) / 16777216.0;
  }
  for (i = 0; i < NX; ++i) ell[i] = 0.4 + 0.1 * i;
  for (i = 0; i < 64 * NX; ++i) {
    s = s * 1103515245u + 12345u;
    xs[i] = (double)(s >> 8) / 16777216.0 - 0.5;
  }
  for (i = 0; i < 64; ++i) {
    double a = per_point(xs + i * NX, n), b = blocked(xs + i * NX, n), d = fabs(a - b) / fabs(a);
    if (d > rel) rel = d;
  }
  for (r = 0; r < ROUNDS; ++r) {
    double t0;
    for (form = 0; form < 2; ++form) { /* interleaved: per-point, blocked, per-point, ... */
      t0 = now();
      for (c = 0; c < calls; ++c) sink += form ? blocked(xs + (c & 63) * NX, n) : per_point(xs + (c & 63) * NX, n);
      t[form][r] = 1e9 * (now() - t0) / (double)calls;
    }
    t0 = now(); /* libm's exp alone, over the exponents of a window's range, as many calls as the means */
    for (c = 0; c < calls; ++c)
      for (j = 0; j < n; ++j) sink += exp(-3.0 * alpha[j] - 1e-9 * (double)(c & 63));
    t[2][r] = 1e9 * (now() - t0) / ((double)calls * n);
  }
  for (form = 0; form < 3; ++form) qsort(t[form], ROUNDS, sizeof(double), cmp);
  printf("{\"n\": %d, \"per_point_ns\": [%.3f, %.3f], \"blocked_ns\": [%.3f, %.3f], \"exp_ns\": [%.3f, %.3f], "
         "\"max_rel_diff\": %.3e, \"sink\": %.6e}\n", n, t[0][0], t[0][ROUNDS / 2], t[1][0], t[1][ROUNDS / 2], t[2][0],
         t[2][ROUNDS / 2], rel, sink);
  return 0;
}
