/* step_timing.c: ns per call of a generated {plant}_step in a C loop (benchmarks/control_step.py).
 * step_timing_config.h (written per plant by the benchmark) includes the controller's headers and
 * names STEP, STEP_INCREF/CHECKOUT/RELEASE/DECREF, the sizes STEP_N_IN, STEP_NNZ_IN, ... of
 * {plant}_controller_sizes.h and the sample time STEP_DT. stdin: the inputs, column-major;
 * argv: iterations, repeats. Prints one ns figure per repeat. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "step_timing_config.h" /* the plant's controller headers and the names below */
#define AT_LEAST_1(n) ((n) > 0 ? (n) : 1)
static const long nnz_in[STEP_N_IN] = STEP_NNZ_IN;
static const long nnz_out[STEP_N_OUT] = STEP_NNZ_OUT;
static casadi_real in_data[STEP_NNZ_IN_TOTAL];
static casadi_real out_data[STEP_NNZ_OUT_TOTAL];
static const casadi_real *arg[STEP_SZ_ARG];
static casadi_real *res[STEP_SZ_RES];
static casadi_int iw[AT_LEAST_1(STEP_SZ_IW)];
static casadi_real w[AT_LEAST_1(STEP_SZ_W)];
int main(int argc, char **argv) {
  long iters = argc > 1 ? atol(argv[1]) : 100000, i, j, k, r;
  int repeats = argc > 2 ? atoi(argv[2]) : 5, mem;
  casadi_real *t = in_data, *wk = in_data + nnz_in[0] + nnz_in[1], *w_next = out_data + nnz_out[0];
  double v, sink = 0.0;
  struct timespec t0, t1;
  for (i = 0, k = 0; i < STEP_N_IN; ++i) {
    arg[i] = in_data + k;
    for (j = 0; j < nnz_in[i]; ++j, ++k) { if (scanf("%lf", &v) != 1) return 1; in_data[k] = v; }
  }
  for (i = 0, k = 0; i < STEP_N_OUT; ++i) { res[i] = out_data + k; k += nnz_out[i]; }
  STEP_INCREF();
  mem = STEP_CHECKOUT();
  for (r = 0; r < repeats; ++r) {
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (i = 0; i < iters; ++i) {
      *t += STEP_DT;
      STEP(arg, res, iw, w, mem);
      for (j = 0; j < nnz_out[1]; ++j) wk[j] = w_next[j];
      sink += out_data[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.6f\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)iters);
  }
  STEP_RELEASE(mem);
  STEP_DECREF();
  fprintf(stderr, "%g\n", sink);
  return 0;
}
