/* learner_timing.c: the C learner's per-call costs in a generated project (benchmarks/codegen_bench.py):
 * one cold refit of a full window (no previous fit; benchmarks/refit_bench.py times the warm
 * ones), a window update (add + alpha) and clgp_step. stdin: N + 1 points
 * (x_1..x_n, y); argv[1]: the refits to time. Prints one JSON line. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "clgp_learner.h"
static clgp_controller c;
static clgp_window g;
static double X[CLGP_NGP * CLGP_NX + CLGP_NX], y[CLGP_NGP + 1];
static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
int main(int argc, char **argv) {
  /* stdin: N + 1 points (x_1..x_n, y), the window and one more; argv[1]: refits to time */
  int reps = argc > 1 ? atoi(argv[1]) : 3, i, j, r;
  long ev = 0, it = 0, k;
  double t0, t_refit, t_add, t_step, x[CLGP_NX], u, a = 0.1, w0[CLGP_NW] = {0};
  for (i = 0; i <= CLGP_NGP; ++i) {
    for (j = 0; j < CLGP_NX; ++j) if (scanf("%lf", &X[i * CLGP_NX + j]) != 1) return 1;
    if (scanf("%lf", &y[i]) != 1) return 1;
  }
  for (j = 0; j < CLGP_NX; ++j) x[j] = 0.1;
  clgp_init(&c, w0, x); /* the compiled-in settings (c.cfg) the refit reads */
  clgp_window_init(&g);
  for (i = 0; i < CLGP_NGP; ++i) clgp_window_add(&g, &c.work, X + i * CLGP_NX, y[i]);
  t0 = now();
  for (r = 0; r < reps; ++r) { /* each a cold refit: without has_theta = 0 the later ones would warm-start */
    g.has_theta = 0;
    clgp_window_refit(&g, &c.work, &c.cfg, &ev, &it);
  }
  t_refit = (now() - t0) / reps;
  clgp_window_alpha(&g);
  c.work.K[0] = 0.0;
  t0 = now();
  for (r = 0; r < 200; ++r) {
    clgp_window_add(&g, &c.work, X + (r % CLGP_NGP) * CLGP_NX, y[r % CLGP_NGP]);
    clgp_window_alpha(&g);
  }
  t_add = (now() - t0) / 200;
  clgp_init(&c, w0, x);
  t0 = now();
  for (k = 0; k < 200000; ++k) { c.k = 20000; clgp_step(&c, 1e-3 * k, x, &a, &u); c.tail = c.head; }
  t_step = (now() - t0) / 200000;
  printf("{\"refit_ms\": %.6g, \"evaluations\": %g, \"iterations\": %g, \"add_us\": %.6g, \"step_ns\": %.6g, "
         "\"controller_bytes\": %lu, \"sn2\": %.17g, \"sf2\": %.17g}\n", 1e3 * t_refit, (double)ev / reps,
         (double)it / reps, 1e6 * t_add, 1e9 * t_step, (unsigned long)sizeof(c), g.sn2, g.sf2);
  return 0;
}
