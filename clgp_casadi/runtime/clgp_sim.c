/* clgp_sim.c: see clgp_sim.h. Part of the clgp_casadi runtime; ISO C99, no allocation. */
#include <math.h>
#include <string.h>
#include <time.h>

#include "clgp_sim.h"

#define NU CLGP_NU
#define NA (CLGP_NX + NU) /* a noise row: the states, then the channels' a */

static casadi_int iw_sim[CLGP_SIM_SZ_IW];
static casadi_real w_sim[CLGP_SIM_SZ_W];

static int call4(int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
                 const clgp_real *a0, const clgp_real *a1, const clgp_real *a2, const clgp_real *a3, const clgp_real *a4,
                 clgp_real *out) {
  const casadi_real *arg[CLGP_SIM_SZ_ARG > 5 ? CLGP_SIM_SZ_ARG : 5];
  casadi_real *res[CLGP_SIM_SZ_RES > 1 ? CLGP_SIM_SZ_RES : 1];
  arg[0] = a0;
  arg[1] = a1;
  arg[2] = a2;
  arg[3] = a3;
  arg[4] = a4;
  res[0] = out;
  return f(arg, res, iw_sim, w_sim, 0);
}

static void snapshot_stack(clgp_controller *c, clgp_run *run) {
  const clgp_stack *s = &c->stack;
  if (run->Z_end) memcpy(run->Z_end, s->Z, sizeof(s->Z));
  if (run->y_end) memcpy(run->y_end, s->y, sizeof(s->y));
  run->stack_end[0] = s->size;
  run->stack_end[1] = s->recorded;
  run->stack_end[2] = s->replaced;
}

/* Row k of run->XREF from the reference Function (each channel's r_i^(n_i) dropped): the last
 * row, t_K, which no step evaluates (rows k < K are the steps' own x_ref). */
static void record_reference(clgp_run *run, long k) {
  static const int orders[NU] = CLGP_ORDERS;
  clgp_real dt = CLGP_DT, t = (clgp_real)k * dt, r[NA]; /* t_k as the loop forms it */
  int c, from = 0, to = 0;
  if (!run->XREF) return;
  if (call4(CLGP_REFERENCE, &t, 0, 0, 0, 0, r)) r[0] = NAN;
  for (c = 0; c < NU; ++c) {
    memcpy(run->XREF + k * CLGP_NX + to, r + from, (size_t)orders[c] * sizeof(clgp_real));
    to += orders[c];
    from += orders[c] + 1;
  }
}

int clgp_sim_run(clgp_controller *c, const clgp_config *cfg, clgp_run *run) {
  clgp_real x[CLGP_NX], xm[CLGP_NX + 1], xn[CLGP_NX], t, u[NU], a[NU], ds, dt = CLGP_DT;
#if CLGP_RUNTIME_REFERENCE
  clgp_real r_ref[NA];
#endif
#if CLGP_SIM_DELAY > 0
  clgp_real u_line[CLGP_SIM_DELAY * NU]; /* the plant side's delay: u sent, not yet acting (0 before t = 0) */
#endif
  clgp_u_gp_fn fn = c->u_gp_fn;
  void *ctx = c->u_gp_ctx;
  long k, K = run->K, changes = 0;
  int i, status;
  for (i = 0; i < CLGP_NX; ++i) xm[i] = run->x0[i] + (run->noise ? run->noise[i] : 0.0);
  clgp_init_config(c, cfg, run->w0, xm);
  c->u_gp_fn = fn;
  c->u_gp_ctx = ctx;
  memcpy(x, run->x0, sizeof(x));
#if CLGP_SIM_DELAY > 0
  memset(u_line, 0, sizeof(u_line));
#endif
  run->ev_count = 0;
  run->refit_seconds = run->update_seconds = 0.0;
  run->status = CLGP_RUN_OK;
  run->fault_what = 0;
  run->learner_error = 0;
  if (run->X) memcpy(run->X, x, sizeof(x));
  if (run->W) memcpy(run->W, c->w, sizeof(c->w));
  snapshot_stack(c, run);
  for (k = 0; k < K; ++k) {
    clgp_real u_prev[NU];
    if ((k & 1023) == 0 && run->stop) { /* asked to stop (Ctrl-C in the caller): end cleanly */
      run->status = CLGP_RUN_STOPPED;
      run->k_stop = k;
      return run->status;
    }
    long fits = c->fits;
    clock_t c0;
    memcpy(u_prev, c->u_prev, sizeof(u_prev));
    t = (clgp_real)k * dt;
    ds = (run->k_dist >= 0 && k >= run->k_dist) ? run->d_scale : 0.0;
    for (i = 0; i < CLGP_NX; ++i) xm[i] = x[i] + (run->noise ? run->noise[k * NA + i] : 0.0);
    if (call4(CLGP_MEASURE, x, xm, u_prev, &t, &ds, a))
      for (i = 0; i < NU; ++i) a[i] = NAN;
    if (run->noise)
      for (i = 0; i < NU; ++i) a[i] += run->noise[k * NA + CLGP_NX + i];
#if CLGP_RUNTIME_REFERENCE
    call4(CLGP_REFERENCE, &t, 0, 0, 0, 0, r_ref);
    status = clgp_step(c, r_ref, xm, a, u);
#else
    status = clgp_step(c, t, xm, a, u);
#endif
    if (run->XREF) memcpy(run->XREF + k * CLGP_NX, c->x_ref, sizeof(c->x_ref)); /* the step's x_ref(t_k) */
    if (status & (CLGP_FAULT_INPUT | CLGP_FAULT_OUTPUT)) {
      run->status = CLGP_RUN_FAULT;
      run->fault_what = c->fault_what;
      run->k_stop = k;
      return run->status;
    }
#if CLGP_SIM_DELAY > 0
    { /* the device's transport delay: the u sent at sample k acts from k + CLGP_SIM_DELAY */
      clgp_real *slot = u_line + (k % CLGP_SIM_DELAY) * NU;
      for (i = 0; i < NU; ++i) {
        clgp_real u_now = slot[i];
        slot[i] = u[i];
        u[i] = u_now;
      }
    }
#endif
    call4(CLGP_PLANT_STEP, x, u, &t, &ds, 0, xn);
    memcpy(x, xn, sizeof(x));
    if (c->tail != c->head && (c->q[c->tail].flags & (CLGP_SAMPLE_GP_DATA | CLGP_SAMPLE_REFIT))) {
      /* GP work queued: time the learner (clock() only then) */
      c0 = clock();
      status = clgp_learn(c);
      if (c->fits != fits)
        run->refit_seconds += (clgp_real)(clock() - c0) / CLOCKS_PER_SEC;
      else
        run->update_seconds += (clgp_real)(clock() - c0) / CLOCKS_PER_SEC;
    } else {
      status = clgp_learn(c);
    }
    if (run->X) memcpy(run->X + (k + 1) * CLGP_NX, x, sizeof(x));
    if (run->W) memcpy(run->W + (k + 1) * CLGP_NW, c->w, sizeof(c->w));
    if (run->LOG) /* column-major: each term's channel contiguous over the run */
      for (i = 0; i < CLGP_NLOG * NU; ++i) run->LOG[i * K + k] = c->log[i];
    if (run->PHI) memcpy(run->PHI + k * NU * CLGP_NW, c->phi, sizeof(c->phi));
    if (status != 0) {
      run->status = CLGP_RUN_LEARNER;
      run->learner_error = status;
      run->k_stop = k;
      return run->status;
    }
    if (c->stack.recorded != changes) { /* the stack changed after sample k */
      changes = c->stack.recorded;
      if (run->ev_count < run->ev_capacity) {
        run->ev_k[run->ev_count] = k + 1;
        run->ev_lam[2 * run->ev_count] = clgp_stack_lambda_min(&c->stack);
        run->ev_lam[2 * run->ev_count + 1] = clgp_stack_lambda_max(&c->stack);
      }
      run->ev_count += 1;
    }
    if (k + 1 == cfg->k_learn_end) snapshot_stack(c, run);
    for (i = 0; i < CLGP_NX; ++i)
      if (!(CLGP_FABS(x[i]) <= run->bound)) {
        run->status = CLGP_RUN_DIVERGED;
        run->k_stop = k + 1;
        return run->status;
      }
  }
  if (cfg->k_learn_end > K) snapshot_stack(c, run); /* learning ran to the end */
  record_reference(run, K);
  run->k_stop = K;
  return run->status;
}

unsigned long clgp_sizeof_run(void) { return (unsigned long)sizeof(clgp_run); }
