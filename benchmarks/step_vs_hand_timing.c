/* step_vs_hand_timing.c: the generated paper-plant step against the hand-written one
 * (handwritten_step.c) in the same C loop (benchmarks/codegen_bench.py). argv[1]: "gen", "hand"
 * or "check" (print both steps' outputs once); argv[2], argv[3]: iterations, repeats. stdin: the
 * inputs. step_timing_config.h (written by the benchmark) includes the controller header and
 * names STEP, its work sizes STEP_SZ_* and the sample time STEP_DT. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "step_timing_config.h" /* the controller header, STEP, its sizes and STEP_DT */
#include "handwritten_step.h"
#define NIN 12
#define NOUT 7
static const long nnz_in[NIN] = {1, 2, 3, 9, 3, 1, 1, 2 * NGP, NGP, 2, 1, 1};
static const long nnz_out[NOUT] = {1, 3, 1, 1, 1, 1, 1};
static double in_data[64 + 3 * NGP], out_data[16];
static const casadi_real *arg[STEP_SZ_ARG];
static casadi_real *res[STEP_SZ_RES];
static casadi_int iw[STEP_SZ_IW + 1];
static casadi_real w[STEP_SZ_W + 1];
int main(int argc, char **argv) {
  long iters = argc > 2 ? atol(argv[2]) : 100000, i, j, k, r;
  int repeats = argc > 3 ? atoi(argv[3]) : 5, hand = argc > 1 && strcmp(argv[1], "hand") == 0;
  int check = argc > 1 && strcmp(argv[1], "check") == 0;
  double v, sink = 0.0, *t = in_data, *wk = in_data + 3, *w_next = out_data + 1;
  struct timespec t0, t1;
  for (i = 0, k = 0; i < NIN; ++i) {
    arg[i] = in_data + k;
    for (j = 0; j < nnz_in[i]; ++j, ++k) { if (scanf("%lf", &v) != 1) return 1; in_data[k] = v; }
  }
  for (i = 0, k = 0; i < NOUT; ++i) { res[i] = out_data + k; k += nnz_out[i]; }
  if (check) {
    STEP(arg, res, iw, w, 0);
    for (k = 0; k < 9; ++k) printf("%.17g ", out_data[k]);
    printf("\n");
    hand_step((const double *const *)arg, (double *const *)res);
    for (k = 0; k < 9; ++k) printf("%.17g ", out_data[k]);
    printf("\n");
    return 0;
  }
  for (r = 0; r < repeats; ++r) {
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if (hand) {
      for (i = 0; i < iters; ++i) {
        *t += STEP_DT;
        hand_step((const double *const *)arg, (double *const *)res);
        for (j = 0; j < 3; ++j) wk[j] = w_next[j];
        sink += out_data[0];
      }
    } else {
      for (i = 0; i < iters; ++i) {
        *t += STEP_DT;
        STEP(arg, res, iw, w, 0);
        for (j = 0; j < 3; ++j) wk[j] = w_next[j];
        sink += out_data[0];
      }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.6f\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)iters);
  }
  fprintf(stderr, "%g\n", sink);
  return 0;
}
