/* mcu_count.c: instructions per clgp_step, per window update and per refit on an emulated
 * Cortex-M (benchmarks/mcu_bench.py; linked with a generated project's MCU objects).
 *
 * qemu-system-arm runs it with -icount shift=0: every executed instruction advances the
 * virtual clock by exactly 1 ns. The board's CMSDK APB timer 0 (0x40000000) counts that clock
 * down at its 25 MHz PCLK, 40 ns per tick, so instructions = 40 ticks. The program calibrates
 * this on a loop of known length, runs the compiled-in closed loop (clgp_sim_run) until its GP
 * window is full and refitted, then times, on copies of that controller state:
 *   step    one clgp_step (the control interrupt), averaged over REPS calls
 *   update  one window update of clgp_learn (clgp_window_add + alpha), averaged over REPS
 *   refit   one hyperparameter refit of the full window (clgp_window_refit, warm start)
 * and prints one JSON line. A timer read pair's own cost is measured and subtracted. */
#include <stdio.h>
#include <string.h>

#include "clgp_sim.h"

#define TIMER ((volatile unsigned long *)0x40000000UL) /* CTRL, VALUE, RELOAD */
#define NS_PER_TICK 40.0
#define REPS 64
#define LOOP 100000L

static clgp_controller ctl, copy;

static unsigned long now(void) { return TIMER[1]; }

/* LOOP iterations of two instructions (subs, bne): 2 LOOP instructions in all */
static void known_loop(void) {
  unsigned long n = LOOP;
  __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}

int main(void) {
  static const clgp_config cfg = CLGP_DEFAULT_CONFIG;
  static const clgp_real x0[CLGP_NX] = CLGP_SIM_X0, w0[CLGP_NW] = CLGP_SIM_W0;
  clgp_real x[CLGP_NX], a[CLGP_NU] = {0}, u[CLGP_NU], t;
  clgp_run run;
  unsigned long t0, t1, empty, loop_ticks, step_ticks = 0, update_ticks = 0, refit_ticks;
  long ev = 0, it = 0, i;
  int rc;
  TIMER[2] = 0xFFFFFFFFUL;
  TIMER[1] = 0xFFFFFFFFUL;
  TIMER[0] = 1UL;
  t0 = now();
  t1 = now();
  empty = t0 - t1;
  t0 = now();
  known_loop();
  t1 = now();
  loop_ticks = t0 - t1 - empty;
  memset(&run, 0, sizeof(run));
  run.K = CLGP_SIM_K;
  run.d_scale = CLGP_SIM_D_SCALE;
  run.k_dist = CLGP_SIM_K_DIST;
  run.bound = CLGP_SIM_BOUND;
  run.x0 = x0;
  run.w0 = w0;
  rc = clgp_sim_run(&ctl, &cfg, &run);
  if (rc != CLGP_RUN_OK || ctl.fits < 1 || ctl.win[0].size != CLGP_NGP) {
    printf("{\"error\": \"the run did not fill and fit the window (status %d, fits %ld, size %d)\"}\n", rc,
           ctl.fits, ctl.win[0].size);
    return 1;
  }
  for (i = 0; i < CLGP_NX; ++i) x[i] = 0.05 * (clgp_real)(i + 1);
  t = (clgp_real)CLGP_SIM_K * CLGP_DT;
  for (i = 0; i < REPS; ++i) {
    memcpy(&copy, &ctl, sizeof(ctl));
    t0 = now();
#if CLGP_RUNTIME_REFERENCE
    {
      clgp_real r[CLGP_NX + CLGP_NU] = {0};
      clgp_step(&copy, r, x, a, u);
    }
#else
    clgp_step(&copy, t, x, a, u);
#endif
    t1 = now();
    step_ticks += t0 - t1 - empty;
    memcpy(&copy, &ctl, sizeof(ctl));
    t0 = now();
    clgp_window_add(&copy.win[0], &copy.work, x, 0.01 * (clgp_real)i);
    clgp_window_alpha(&copy.win[0]);
    t1 = now();
    update_ticks += t0 - t1 - empty;
  }
  memcpy(&copy, &ctl, sizeof(ctl));
  t0 = now();
  rc = clgp_window_refit(&copy.win[0], &copy.work, &copy.cfg, &ev, &it);
  t1 = now();
  refit_ticks = t0 - t1 - empty;
  printf("{\"loop_instructions\": %.0f, \"loop_expected\": %ld, \"step\": %.1f, \"update\": %.1f, "
         "\"refit\": %.0f, \"refit_status\": %d, \"refit_evaluations\": %ld, \"refit_iterations\": %ld, "
         "\"window\": %d, \"real_bytes\": %d}\n",
         NS_PER_TICK * (double)loop_ticks, 2 * LOOP, NS_PER_TICK * (double)step_ticks / REPS,
         NS_PER_TICK * (double)update_ticks / REPS, NS_PER_TICK * (double)refit_ticks, rc, ev, it, CLGP_NGP,
         (int)sizeof(clgp_real));
  return 0;
}
