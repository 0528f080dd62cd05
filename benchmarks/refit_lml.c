/* refit_lml.c: the C learner's refit in a generated project (benchmarks/refit_bench.py).
 * stdin: N + SHIFT points (x_1..x_n, y) of case e's GP data; argv[1]: the repetitions timed,
 * argv[2]: SHIFT. Three refits, each timed from the same window state:
 *   cold:  the first N points, no previous fit (the two data-derived starts);
 *   warm:  the window moved by SHIFT points (the oldest dropped), one start from the cold fit,
 *          as the schedule refits once a second with 10 new points;
 *   moved: the moved window, cold (what the warm refit should match).
 * Prints one JSON line: per refit its time, LML evaluations and hyperparameters, and the
 * refit's bounds and jitter. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "clgp_learner.h"
static clgp_controller c;
static clgp_window g, start;
static double X[(CLGP_NGP + 64) * CLGP_NX], y[CLGP_NGP + 64];
static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
/* Refit from `start` reps times; leaves the last fit in g and prints it as "name": {...}. */
static int refit(const char *name, int reps) {
  long ev = 0, it = 0;
  int r, j, status = 0;
  double t0 = now(), dt;
  for (r = 0; r < reps; ++r) {
    memcpy(&g, &start, sizeof(g));
    status |= clgp_window_refit(&g, &c.work, &c.cfg, &ev, &it);
  }
  dt = (now() - t0) / reps;
  printf("\"%s\": {\"ms\": %.6g, \"evaluations\": %.6g, \"iterations\": %.6g, \"status\": %d, \"ell\": [", name,
         1e3 * dt, (double)ev / reps, (double)it / reps, status);
  for (j = 0; j < CLGP_NX; ++j) printf("%s%.17g", j ? ", " : "", g.ell[j]);
  printf("], \"sf2\": %.17g, \"sn2\": %.17g, \"jitter\": %.17g}", g.sf2, g.sn2, g.jitter);
  return status;
}
int main(int argc, char **argv) {
  int reps = argc > 1 ? atoi(argv[1]) : 3, shift = argc > 2 ? atoi(argv[2]) : 10, i, j, status = 0;
  double x[CLGP_NX], w0[CLGP_NW] = {0};
  if (reps < 1 || shift < 0 || shift > 64) return 2;
  for (i = 0; i < CLGP_NGP + shift; ++i) {
    for (j = 0; j < CLGP_NX; ++j) if (scanf("%lf", &X[i * CLGP_NX + j]) != 1) return 1;
    if (scanf("%lf", &y[i]) != 1) return 1;
  }
  for (j = 0; j < CLGP_NX; ++j) x[j] = 0.1;
  clgp_init(&c, w0, x); /* the compiled-in settings (c.cfg) the refit reads */
  clgp_window_init(&start);
  for (i = 0; i < CLGP_NGP; ++i) clgp_window_add(&start, &c.work, X + i * CLGP_NX, y[i]);
  printf("{");
  status |= refit("cold", reps);
  memcpy(&start, &g, sizeof(g)); /* the cold fit, its theta the warm start */
  for (i = CLGP_NGP; i < CLGP_NGP + shift; ++i) clgp_window_add(&start, &c.work, X + i * CLGP_NX, y[i]);
  printf(", ");
  status |= refit("warm", reps);
  start.has_theta = 0;
  printf(", ");
  status |= refit("moved", reps);
  printf(", \"bounds\": {\"log_ell\": [%.17g, %.17g], \"log_sf2\": [%.17g, %.17g], \"log_sn2\": [%.17g, %.17g]}}\n",
         c.cfg.log_ell_lo, c.cfg.log_ell_hi, c.cfg.log_sf2_lo, c.cfg.log_sf2_hi, c.cfg.log_sn2_lo, c.cfg.log_sn2_hi);
  return status != 0;
}
