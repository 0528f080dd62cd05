/* clgp_sim.h: the closed loop of the clgp_casadi runtime: true plant + clgp_step + clgp_learn.
 *
 * The same file runs `simulate` (compiled into a shared library and called once per run
 * through ctypes) and the generated project's `make sim` (with clgp_sim_main.c). Per sample k
 * (t_k = k dt, zero-order hold):
 *
 *   x_meas = x_k + noise_k[0..n-1]
 *   a_k    = y^(n)(t_k^-) + noise_k[n..n+NU-1] - G(x_meas) u_(k-1)   ({plant}_measure; NU values)
 *   status = clgp_step(c, t_k, x_meas, a_k, u_k)               (or r_ref(t_k): runtime reference)
 *   x_k+1  = RK4 of the true plant over [t_k, t_k + dt] with the acting u ({plant}_plant_step)
 *   clgp_learn(c)                                              (no learning latency)
 *
 * and records x, w, the step's log, phi(x_meas) and the reference state x_ref(t_k) into the
 * caller's arrays. The run stops
 * at the first fault of clgp_step (status CLGP_RUN_FAULT: a non-finite input or output; the
 * non-finite quantity is named by run->fault_what) or when |x_i| exceeds the bound or is not
 * finite (CLGP_RUN_DIVERGED), with run->k_stop the sample. Nothing is allocated.
 */
#ifndef CLGP_SIM_H
#define CLGP_SIM_H

#include "clgp_learner.h"

/* The channels' orders n_i, channel i's states from sum_{j<i} n_j (one channel: n). */
#ifndef CLGP_ORDERS
#define CLGP_ORDERS {CLGP_NX}
#endif

#define CLGP_RUN_OK 0
#define CLGP_RUN_LEARNER 1  /* clgp_learn failed (run->learner_error) */
#define CLGP_RUN_DIVERGED 3 /* |x_i| > bound or x not finite at run->k_stop */
#define CLGP_RUN_FAULT 4    /* clgp_step returned a fault at run->k_stop */
#define CLGP_RUN_STOPPED 5  /* run->stop was set: ended at run->k_stop (an interrupt) */

/* What went non-finite on a fault (run->fault_what). */
#define CLGP_WHAT_STATE 1 /* the measured state x_meas */
#define CLGP_WHAT_ACCEL 2 /* the measured free acceleration a */
#define CLGP_WHAT_U 3     /* the command u (or the generated step failed) */
#define CLGP_WHAT_W 4     /* the weights w_k+1 */

typedef struct {
  /* inputs */
  long K;               /* samples */
  clgp_real d_scale;       /* the disturbance acts as d_scale d(x, t) from sample k_dist */
  long k_dist;          /* < 0: never */
  clgp_real bound;         /* divergence bound on max |x_i| */
  const clgp_real *x0;     /* NX */
  const clgp_real *w0;     /* NW */
  const clgp_real *noise;  /* K x (NX + NU), row-major, or NULL (exact sensors): states, then a */
  /* outputs (row-major); any may be NULL */
  clgp_real *X;            /* (K + 1) x NX true states */
  clgp_real *W;            /* (K + 1) x NW weights */
  clgp_real *LOG;          /* K x (CLGP_NLOG NU) column-major (term i of channel c, sample k at
                              (i NU + c) K + k), clgp_step's log */
  clgp_real *PHI;          /* K x (NU NW), Phi(x_meas), each row column-major NU x NW */
  clgp_real *XREF;         /* (K + 1) x NX, the reference r, r', ..., r^(n-1) at t_k */
  long *ev_k;           /* stack events: sample k + 1 after which the stack changed */
  clgp_real *ev_lam;       /* ... and lambda_min, lambda_max of Z^T Z then (2 per event) */
  long ev_capacity;
  long ev_count;        /* written: events recorded (at most ev_capacity are stored) */
  clgp_real *Z_end;        /* (NSTACK NU) x NW: the stack's rows at the end of learning (or of the
                              run), sample-major */
  clgp_real *y_end;        /* NSTACK NU */
  long stack_end[3];    /* size, recorded, replaced at that time */
  clgp_real refit_seconds; /* clock() time spent in clgp_learn on samples with a refit */
  clgp_real update_seconds;/* ... and on the other samples with a GP point (a stack candidate
                              alone is not timed: clock() costs about as much as its test) */
  long k_stop;          /* the sample the run stopped at (K when it completed) */
  int status;           /* CLGP_RUN_* */
  int fault_what;       /* CLGP_WHAT_* on CLGP_RUN_FAULT */
  int learner_error;    /* clgp_learn's return value on CLGP_RUN_LEARNER */
  volatile int stop;    /* set (by another thread) to end the run early: CLGP_RUN_STOPPED */
} clgp_run;

/* Run the closed loop; c is initialized here with cfg (clgp_init_config), its u_gp_fn and
 * u_gp_ctx are kept. Returns run->status. */
int clgp_sim_run(clgp_controller *c, const clgp_config *cfg, clgp_run *run);

unsigned long clgp_sizeof_run(void);

#endif /* CLGP_SIM_H */
