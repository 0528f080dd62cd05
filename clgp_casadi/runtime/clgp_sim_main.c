/* clgp_sim_main.c: the closed-loop simulation of a generated project (`make sim`).
 *
 * Part of the clgp_casadi runtime: the run itself is clgp_sim_run (clgp_sim.c), the same
 * code `simulate` calls. The case and settings come from clgp_learner_config.h
 * (CLGP_DEFAULT_CONFIG and the CLGP_SIM_* values).
 *
 *   ./<plant>_sim [--T seconds] [--run DIR] [--help]
 *
 * stdout: one JSON object: avg_tracking_error_pct (with several channels the mean of the
 * channels'), phase_tracking_error_pct, w_final, the stack and GP counts (channel 0's
 * window), saturated_fraction, dropped_samples, faults, controller_bytes. With --run DIR the
 * recorded run is also written as NumPy .npy files (X, W, LOG (K x CLGP_NLOG NU, column
 * j NU + i: term j of channel i), PHI (K x NU NW): row k = sample k; EV: the stack events k,
 * lambda_min, lambda_max; Z, Y: the stack's rows at the end of learning, NSTACK NU of them;
 * float64 little-endian, float32 with --real float) and run.json (the counters), which `clgp report DIR`
 * turns into exactly the JSON of `clgp simulate --json` for the same case and settings.
 * Exit status: 0 ok, 1 the learner failed, 2 bad arguments (one line on stderr: an unknown
 * argument, a missing or bad value, an unwritable --run DIR), 3 the loop diverged, 4 a fault
 * (a non-finite input or output of clgp_step; never printed as a number). --help prints the
 * usage, the keys and the files.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "clgp_sim.h"

#define K_MAX CLGP_SIM_K /* the compiled-in run: --T may shorten it */

static clgp_controller ctl; /* static (its size is printed as controller_bytes), no malloc */
#define NU CLGP_NU
static clgp_real X[(K_MAX + 1) * CLGP_NX], W[(K_MAX + 1) * CLGP_NW], LOG[K_MAX * CLGP_NLOG * NU],
    PHI[K_MAX * NU * CLGP_NW], XREF[(K_MAX + 1) * CLGP_NX];
static long ev_k[K_MAX];
static clgp_real ev_lam[2 * K_MAX], ev_rows[3 * K_MAX], Z_end[CLGP_NSTACK * NU * CLGP_NW], y_end[CLGP_NSTACK * NU];
static const int orders[NU] = CLGP_ORDERS;
static const clgp_real x0[CLGP_NX] = CLGP_SIM_X0;
static const clgp_real w0[CLGP_NW] = CLGP_SIM_W0;
static const double phase_lo[3] = CLGP_SIM_PHASE_LO;
static const double phase_hi[3] = CLGP_SIM_PHASE_HI;
static const char *phase_label[3] = CLGP_SIM_PHASE_LABELS;

/* NumPy .npy v1.0: a 2-D clgp_real (float64, or float32) little-endian array, C order (or Fortran
 * order: column-major data, as clgp_sim_run writes LOG). 0 on success. */
static int write_npy_order(const char *dir, const char *name, const clgp_real *a, long rows, long cols,
                           int fortran) {
  char path[4096], header[128];
  FILE *f;
  size_t len;
  int pad;
  if (snprintf(path, sizeof(path), "%s/%s.npy", dir, name) >= (int)sizeof(path)) return -1;
  f = fopen(path, "wb");
  if (!f) return -1;
  len = (size_t)snprintf(header, sizeof(header), "{'descr': '<f%d', 'fortran_order': %s, 'shape': (%ld, %ld), }",
                         (int)sizeof(clgp_real), fortran ? "True" : "False", rows, cols);
  pad = (int)(64 - (10 + len + 1) % 64) % 64;
  fwrite("\x93NUMPY\x01\x00", 1, 8, f);
  fputc((int)((len + (size_t)pad + 1) & 0xff), f);
  fputc((int)((len + (size_t)pad + 1) >> 8), f);
  fwrite(header, 1, len, f);
  while (pad-- > 0) fputc(' ', f);
  fputc('\n', f);
  fwrite(a, sizeof(clgp_real), (size_t)(rows * cols), f);
  return fclose(f) == 0 ? 0 : -1;
}

static int write_npy(const char *dir, const char *name, const clgp_real *a, long rows, long cols) {
  return write_npy_order(dir, name, a, rows, cols, 0);
}

/* The recorded run: the arrays as .npy, the counters as run.json. 0 on success. */
static int write_run(const char *dir, const clgp_run *run, const clgp_real *summary, double wall) {
  char path[4096];
  FILE *f;
  long i, n_ev = run->ev_count < run->ev_capacity ? run->ev_count : run->ev_capacity;
  for (i = 0; i < n_ev; ++i) {
    ev_rows[3 * i] = (clgp_real)ev_k[i];
    ev_rows[3 * i + 1] = ev_lam[2 * i];
    ev_rows[3 * i + 2] = ev_lam[2 * i + 1];
  }
  if (write_npy(dir, "X", X, run->K + 1, CLGP_NX) || write_npy(dir, "W", W, run->K + 1, CLGP_NW) ||
      write_npy_order(dir, "LOG", LOG, run->K, CLGP_NLOG * NU, 1) ||
      write_npy(dir, "PHI", PHI, run->K, NU * CLGP_NW) || write_npy(dir, "XREF", XREF, run->K + 1, CLGP_NX) ||
      write_npy(dir, "EV", ev_rows, n_ev, 3) || write_npy(dir, "Z", Z_end, CLGP_NSTACK * NU, CLGP_NW) ||
      write_npy(dir, "Y", y_end, CLGP_NSTACK * NU, 1))
    return -1;
  if (snprintf(path, sizeof(path), "%s/run.json", dir) >= (int)sizeof(path)) return -1;
  f = fopen(path, "w");
  if (!f) return -1;
  fprintf(f, "{\"K\": %ld, \"status\": %d, \"k_stop\": %ld, \"stack_end\": [%ld, %ld, %ld],\n", run->K,
          run->status, run->k_stop, run->stack_end[0], run->stack_end[1], run->stack_end[2]);
  fprintf(f, " \"refit_seconds\": %.17g, \"update_seconds\": %.17g, \"wall_s\": %.17g,\n \"summary\": [",
          run->refit_seconds, run->update_seconds, wall);
  for (i = 0; i < CLGP_NSUMMARY; ++i) fprintf(f, "%s%.17g", i ? ", " : "", summary[i]);
  fprintf(f, "]}\n");
  return fclose(f) == 0 ? 0 : -1;
}

static void print_number(double v) {
  if (fabs(v) < HUGE_VAL)
    printf("%.17g", v);
  else
    printf("null");
}

int main(int argc, char **argv) {
  static const clgp_config cfg = CLGP_DEFAULT_CONFIG;
  /* the run's bookkeeping and metrics in double whatever clgp_real is (the loop is clgp_real) */
  double T = (double)K_MAX * CLGP_DT, dt = CLGP_DT, avg = 0.0, e_ph[3] = {0.0, 0.0, 0.0};
  double t_end, wall;
  clgp_real summary[CLGP_NSUMMARY];
  clock_t c0;
  const char *run_dir = 0;
  long k, n_ph[3] = {0, 0, 0};
  int i, ph, status, ch, y0 = 0;
  clgp_run run;
  for (i = 1; i < argc; ++i) {
    if (strcmp(argv[i], "--T") == 0 && i + 1 < argc) {
      char *end;
      T = strtod(argv[++i], &end);
      if (*end != '\0' || !(T >= dt) || !(T <= (double)K_MAX * dt * (1.0 + 1e-12))) {
        fprintf(stderr, "%s: error: --T must be a number in [dt, %g] s (the compiled-in run), got %s\n", argv[0],
                (double)K_MAX * dt, argv[i]);
        return 2;
      }
    } else if (strcmp(argv[i], "--run") == 0 && i + 1 < argc) {
      run_dir = argv[++i];
    } else if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
      printf("usage: %s [--T seconds] [--run DIR] [--help]\n\n"
             "Runs the compiled-in case %s of %s closed-loop in C (true plant, controller, learner:\n"
             "clgp_sim_run, the loop clgp simulate runs) and prints one JSON object on stdout:\n"
             "plant, case, T, avg_tracking_error_pct, phase_tracking_error_pct, w_final, stack, gp,\n"
             "saturated_fraction, dropped_samples, faults, controller_bytes.\n\n"
             "  --T seconds  run this long, in [dt, %g] (default: the whole compiled-in run)\n"
             "  --run DIR    also write the recorded run into the existing directory DIR: X, W, LOG,\n"
             "               PHI, XREF, EV, Z, Y as .npy (float64, row k = sample k; LOG and PHI\n"
             "               channel-minor, Z, Y the stack's rows) and run.json;\n"
             "               `clgp report .` turns it into the JSON of clgp simulate --json\n"
             "  --help       this text\n\n"
             "exit status: 0 ok, 1 the learner failed, 2 bad arguments, 3 diverged, 4 a clgp_step fault\n"
             "(the project's README.md and the clgp_casadi docs describe every key and file)\n",
             argv[0], CLGP_SIM_CASE, CLGP_SIM_PLANT, (double)K_MAX * dt);
      return 0;
    } else if ((strcmp(argv[i], "--T") == 0 || strcmp(argv[i], "--run") == 0) && i + 1 == argc) {
      fprintf(stderr, "%s: error: %s needs a value (see --help)\n", argv[0], argv[i]);
      return 2;
    } else {
      fprintf(stderr, "%s: error: unknown argument %s (usage: %s [--T seconds] [--run DIR] [--help])\n", argv[0],
              argv[i], argv[0]);
      return 2;
    }
  }
  memset(&run, 0, sizeof(run));
  run.K = (long)floor(T / dt + 0.5);
  run.d_scale = CLGP_SIM_D_SCALE;
  run.k_dist = CLGP_SIM_K_DIST;
  run.bound = CLGP_SIM_BOUND;
  run.x0 = x0;
  run.w0 = w0;
  run.X = X;
  run.W = W;
  run.LOG = LOG;
  run.PHI = PHI;
  run.XREF = XREF;
  run.ev_k = ev_k;
  run.ev_lam = ev_lam;
  run.ev_capacity = K_MAX;
  run.Z_end = Z_end;
  run.y_end = y_end;
  c0 = clock();
  status = clgp_sim_run(&ctl, &cfg, &run);
  wall = (double)(clock() - c0) / CLOCKS_PER_SEC;
  if (status == CLGP_RUN_FAULT) {
    fprintf(stderr, "%s: error: clgp_step fault at t = %g s (a non-finite %s)\n", argv[0], (double)run.k_stop * dt,
            ctl.fault_what == 1 ? "state" : ctl.fault_what == 2 ? "free acceleration" : ctl.fault_what == 3 ? "u" : "w");
    return 4;
  }
  if (status == CLGP_RUN_DIVERGED) {
    fprintf(stderr, "%s: error: diverged at t = %g s (|x| > %g or not finite)\n", argv[0], (double)run.k_stop * dt,
            run.bound);
    return 3;
  }
  if (status == CLGP_RUN_LEARNER) {
    fprintf(stderr, "%s: error: %s at t = %g s\n", argv[0],
            run.learner_error == -2 ? "the GP refit needs >= 2 window points"
            : run.learner_error == CLGP_ERR_PRECISION
                ? "the GP window cannot be factored in " CLGP_REAL_NAME " (kernel values below its normal range, "
                  "or a Cholesky jitter above CLGP_JITTER_MAX of them)"
                : "the GP refit failed (non-finite kernel matrix)",
            (double)run.k_stop * dt);
    return 1;
  }
  clgp_summary(&ctl, summary);
  if (run_dir && write_run(run_dir, &run, summary, wall) != 0) {
    fprintf(stderr, "%s: error: cannot write the run into %s\n", argv[0], run_dir);
    return 2;
  }
  t_end = (double)run.K * dt;
  for (ch = 0; ch < NU; ++ch) { /* the tracking error in %: 100 |r_i - y_i| / max |r_i|, mean over channels */
    double amp = 0.0, e_all = 0.0, e_c[3] = {0.0, 0.0, 0.0};
    for (ph = 0; ph < 3; ++ph) n_ph[ph] = 0;
    for (k = 0; k <= run.K; ++k) {
      double t = (double)k * dt, r = (double)XREF[k * CLGP_NX + y0], e; /* r_i(t_k) as the loop computed it */
      if (fabs(r) > amp) amp = fabs(r);
      e = fabs(r - (double)X[k * CLGP_NX + y0]);
      e_all += e;
      for (ph = 0; ph < 3; ++ph)
        if (t >= phase_lo[ph] - 1e-12 && (ph < 2 ? t < phase_hi[ph] - 1e-12 : t <= phase_hi[ph] + 1e-12)) {
          e_c[ph] += e;
          n_ph[ph] += 1;
        }
    }
    if (amp == 0.0) amp = 1.0;
    avg += 100.0 * e_all / (double)(run.K + 1) / amp / NU;
    for (ph = 0; ph < 3; ++ph)
      if (n_ph[ph] > 0) e_ph[ph] += 100.0 * e_c[ph] / (double)n_ph[ph] / amp / NU;
    y0 += orders[ch];
  }
  printf("{\"plant\": \"%s\", \"case\": \"%s\", \"T\": ", CLGP_SIM_PLANT, CLGP_SIM_CASE);
  print_number(t_end);
  printf(",\n \"avg_tracking_error_pct\": ");
  print_number(avg);
  printf(",\n \"phase_tracking_error_pct\": {");
  for (ph = 0; ph < 3; ++ph) {
    printf("%s\"%s\": ", ph ? ", " : "", phase_label[ph]);
    if (n_ph[ph] > 0 && phase_lo[ph] < t_end)
      print_number(e_ph[ph]);
    else
      printf("null");
  }
  printf("},\n \"w_final\": [");
  for (i = 0; i < CLGP_NW; ++i) {
    printf("%s", i ? ", " : "");
    print_number(W[run.K * CLGP_NW + i]);
  }
  printf("],\n \"stack\": {\"size\": %ld, \"lambda_min\": ", run.stack_end[0]);
  print_number(clgp_stack_lambda_min(&ctl.stack));
  printf(", \"recorded\": %ld, \"replaced\": %ld},\n", run.stack_end[1], run.stack_end[2]);
  printf(" \"gp\": {\"fits\": %ld, \"window_updates\": %ld, \"likelihood_evaluations\": %ld, "
         "\"iterations\": %ld, \"window_size\": %d},\n",
         ctl.fits, ctl.updates, ctl.evaluations, ctl.iterations, ctl.win[0].size);
  printf(" \"saturated_fraction\": ");
  print_number(run.K ? (double)ctl.saturated / (double)run.K : 0.0);
  printf(",\n \"dropped_samples\": %ld, \"faults\": %ld, \"controller_bytes\": %lu}\n", ctl.dropped, ctl.faults,
         (unsigned long)sizeof(ctl));
  return 0;
}
