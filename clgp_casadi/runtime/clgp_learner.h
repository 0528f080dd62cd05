/* clgp_learner.h: the online learner of clgp_casadi in ISO C99, fixed memory, no malloc.
 *
 * Part of the clgp_casadi runtime: this file is the same for every plant and is used
 * verbatim by `simulate` (compiled once per plant structure and loaded through ctypes) and
 * by every generated project. Sizes and the names of the generated CasADi functions it
 * calls come from clgp_learner_config.h, written per plant.
 *
 * Calling sequence (one clgp_controller, statically allocated by the caller):
 *
 *   clgp_init(&c, w0, x0);                      once, before the loop, with the compiled-in
 *                                               settings (CLGP_DEFAULT_CONFIG); or
 *   clgp_init_config(&c, &cfg, w0, x0);         with settings of the caller's (x0: the first
 *                                               measured state, used without an x_n' sensor)
 *   every sample, in the control interrupt:
 *     status = clgp_step(&c, t_k, x_k, a_k, u_k);
 *                                               a_k[i] = measured y_i^(n_i) - [G(x_k) u_(k-1)]_i,
 *                                               one per channel (CLGP_NU; one channel: &a);
 *                                               apply u_k[0..CLGP_NU-1]
 *                                               (r_ref_k instead of t_k: see CLGP_REFERENCE_ARG)
 *   in the background (main loop or a low-priority task), as often as possible:
 *     clgp_learn(&c);                           history stack, GP window, refits; returns
 *                                               at once when nothing is queued
 *
 * Status of clgp_step (CLGP_OK = 0, else a bit set):
 *   CLGP_FAULT_INPUT   x_k or a_k is not finite;
 *   CLGP_FAULT_OUTPUT  the generated step failed or gave a non-finite u_k or w_k+1;
 *   CLGP_DROPPED       the queue to clgp_learn was full: this sample was not queued (u_k is
 *                      valid; the learner falls behind, see c.dropped).
 * On a fault (INPUT or OUTPUT) every u_k[i] is the safe command -- the last finite u (cfg.safe_command
 * = CLGP_SAFE_HOLD, default) or 0 (CLGP_SAFE_ZERO) -- the weights keep their last finite
 * values, learning is frozen for the rest of the run (c.frozen, nothing more is queued) and
 * c.faults counts the faulty samples. A fault never lets a non-finite number reach u_k.
 *
 * With actuator limits (CLGP_ACTUATED), u_k is the command after the generated rate limit and
 * saturation (what the device can apply); the u acting at sample k is the one sent
 * CLGP_DELAY samples earlier (the device's transport delay). On a sample where the acting u
 * was limited the CL weight update is paused (c.saturated counts them), and c.u_prev is the
 * acting u.
 *
 * clgp_step never waits for clgp_learn: it reads the parameter set c.par[c.active] (the CL
 * step matrix cl_M = cl_matrix(Z^T Z), Z^T y, phi_last; the GP window X, alpha, ell, sf2),
 * evaluates u_GP = sum_j alpha_j k(x, X_j) over the published window with the generated
 * kernel, runs the generated step and puts the sample into a single-producer/single-consumer
 * queue. clgp_learn consumes the queue, updates its private state, writes the inactive
 * parameter set and publishes it with one store of c.active (a sig_atomic_t). This is safe
 * when clgp_step interrupts clgp_learn on one core (the usual ISR + main loop). With clgp_step
 * and clgp_learn on two cores or threads, define CLGP_PUBLISH_FENCE() as a release fence (e.g.
 * __atomic_thread_fence(__ATOMIC_RELEASE)) and CLGP_ACQUIRE_FENCE() as an acquire fence, and
 * call clgp_learn at most once per sample period plus the time of one step (so the set it
 * writes is not the one read). The generated functions' work arrays are static, one set for
 * clgp_step and one for clgp_learn: one controller per program.
 */
#ifndef CLGP_LEARNER_H
#define CLGP_LEARNER_H

#include <signal.h>

#include "clgp_learner_config.h"
#include "clgp_real.h"
#include "clgp_stack.h"

/* Channels (inputs) of a square multi-input plant (docs/theory.md, "Multi-input plants"):
 * every per-channel quantity (u, a, u_GP, u_rob, s, V, m_rob, the log's terms) is CLGP_NU
 * wide; the weights w are shared. */
#ifndef CLGP_NU
#define CLGP_NU 1
#endif

#ifndef CLGP_PUBLISH_FENCE
#define CLGP_PUBLISH_FENCE() ((void)0)
#endif
#ifndef CLGP_ACQUIRE_FENCE
#define CLGP_ACQUIRE_FENCE() ((void)0)
#endif

/* Status bits of clgp_step. */
#define CLGP_OK 0
#define CLGP_FAULT_INPUT 1
#define CLGP_FAULT_OUTPUT 2
#define CLGP_DROPPED 4

/* clgp_learn's error (c.error) for a GP window that cannot be factored in clgp_real: it needs
 * a Cholesky jitter above CLGP_JITTER_MAX times its largest kernel value (clgp_real.h). */
#define CLGP_ERR_PRECISION (-3)

/* The safe command on a fault (clgp_config.safe_command). */
#define CLGP_SAFE_HOLD 0
#define CLGP_SAFE_ZERO 1

/* What clgp_step hands to clgp_learn. */
#define CLGP_SAMPLE_STACK 1   /* a stack candidate (learning and novel) */
#define CLGP_SAMPLE_GP_DATA 2 /* a GP training point (x_k, y_k) */
#define CLGP_SAMPLE_REFIT 4   /* the GP hyperparameters are due for a refit after this sample */

/* The per-sample log of clgp_step (c.log): term j of channel i at c.log[j * CLGP_NU + i], the
 * terms in this order (novelty, one number per sample, is written into every channel's slot). */
#define CLGP_LOG_U 0          /* the law's command (before the actuator) */
#define CLGP_LOG_U_FBL 1
#define CLGP_LOG_U_SFB 2
#define CLGP_LOG_U_REF 3
#define CLGP_LOG_U_GP 4
#define CLGP_LOG_U_ROB 5
#define CLGP_LOG_S 6          /* b_i^T P_i e_i */
#define CLGP_LOG_V 7          /* e_i^T P_i e_i (V is the sum over channels) */
#define CLGP_LOG_A 8          /* the free acceleration used (measured or observed) */
#define CLGP_LOG_GP_TARGET 9  /* gp_sign (a - w^T phi) */
#define CLGP_LOG_NOVELTY 10   /* ||Phi - Phi_last||_F^2 / ||Phi||_F */
#define CLGP_LOG_M_NEXT 11    /* the robust gain of the next sample */
#define CLGP_LOG_U_APPLIED 12 /* the u acting over this sample (after limits and delay) */
#define CLGP_LOG_SATURATED 13 /* 1 if the acting u was limited */
#define CLGP_LOG_STACK_Y 14   /* the stack target of this sample */
#define CLGP_NLOG 15

/* The run-time settings of one controller (schedule, case, refit). clgp_init takes the
 * compiled-in CLGP_DEFAULT_CONFIG; the simulator passes its own. Sample counts k are in
 * samples of CLGP_DT. */
typedef struct {
  long k_learn_end;     /* CL runs for samples k < this (0: no learning) */
  long k_stack_from;    /* first valid stack pair (integral CL: one window) */
  long k_gp_data;       /* first GP data sample */
  long gp_every;        /* samples between GP data points */
  long k_gp_comp;       /* first refit: u_GP compensates from this sample */
  long gp_refit_every;  /* samples between refits */
  long refit_maxiter;   /* projected-BFGS iterations per start */
  int robust_on;        /* 1: the robust term acts */
  int gp_on;            /* 1: the online GP window learns and compensates */
  int fixed_hyper;      /* 1: refits use fixed_ell/sf2/sn2, no optimizer */
  int warm_start;       /* 1: a refit starts from the last fit's hyperparameters (one start) */
  int safe_command;     /* CLGP_SAFE_HOLD or CLGP_SAFE_ZERO */
  clgp_real gp_sign;       /* +1 corrected target, -1 the paper's sign */
  clgp_real eps_rec;       /* stack novelty threshold */
  clgp_real log_ell_lo, log_ell_hi, log_sf2_lo, log_sf2_hi, log_sn2_lo, log_sn2_hi;
  clgp_real gp_jitter;     /* initial Cholesky jitter of a refit */
  clgp_real refit_gtol;    /* projected-gradient max-norm (scipy L-BFGS-B's pgtol) */
  clgp_real refit_ftol;    /* relative decrease of -LML (L-BFGS-B's factr 1e7) */
  clgp_real fixed_ell[CLGP_NX], fixed_sf2, fixed_sn2;
} clgp_config;

typedef struct {
  long k;
  int flags;
  clgp_real x[CLGP_NX];
  clgp_real phi[CLGP_NU * CLGP_NW]; /* the stack regressor Phi (row-major, NU x NW): Phi(x_k), or the
                                       integral-CL average */
  clgp_real a[CLGP_NU];      /* the stack target: measured a_k, or the integral-CL y_k */
  clgp_real target[CLGP_NU]; /* GP targets y_k,i = gp_sign (a_k,i - [Phi(x_k) w_k]_i) */
} clgp_sample;

/* The parameters clgp_step reads (one published set). */
typedef struct {
  clgp_real cl_M[CLGP_NW * CLGP_NW]; /* the CL step's stack matrix cl_matrix(Z^T Z), column-major */
  clgp_real Zty[CLGP_NW];
  clgp_real phi_last[CLGP_NU * CLGP_NW]; /* last recorded regressor (novelty test), row-major */
  clgp_real X_gp[CLGP_NGP * CLGP_NX]; /* GP window, row-major N x n (the first n_gp rows; the
                                         channels' windows share their inputs x_k) */
  clgp_real alpha_gp[CLGP_NU * CLGP_NGP]; /* channel i's from i * CLGP_NGP */
  clgp_real ell_gp[CLGP_NU * CLGP_NX];    /* channel i's from i * CLGP_NX */
  clgp_real sf2_gp[CLGP_NU];
  int n_gp; /* 0: no GP compensation yet (before the first fit) */
} clgp_params;

/* GP window: the last CLGP_NGP points, oldest first, and the lower Cholesky factor of
 * K + (sn2 + jitter) I (row-major, leading dimension CLGP_NGP). */
typedef struct {
  clgp_real X[CLGP_NGP * CLGP_NX];
  clgp_real y[CLGP_NGP];
  int size;
  clgp_real L[CLGP_NGP * CLGP_NGP];
  int factored;
  clgp_real ell[CLGP_NX], sf2, sn2, jitter;
  clgp_real alpha[CLGP_NGP];
  clgp_real theta[CLGP_NX + 2]; /* the last fit's log-hyperparameters (warm start) */
  int has_theta;
} clgp_window;

/* Work space of one refit: the kernel matrix and the inverse of its factor. */
typedef struct {
  clgp_real K[CLGP_NGP * CLGP_NGP];
  clgp_real A[CLGP_NGP * CLGP_NGP];
  clgp_real alpha[CLGP_NGP];
  clgp_real tmp[CLGP_NGP];
} clgp_refit_work;

/* A compensator in the u_GP slot instead of the online window: f(x, ctx, u_gp) writes the
 * CLGP_NU values u_gp, from sample cfg.k_gp_comp on (c.u_gp_fn; NULL: the windows). */
typedef void (*clgp_u_gp_fn)(const clgp_real *x, void *ctx, clgp_real *u_gp);

typedef struct {
  clgp_config cfg;
  /* published parameter sets: clgp_step reads par[active] */
  clgp_params par[2];
  volatile sig_atomic_t active;
  /* owned by clgp_step */
  clgp_real w[CLGP_NW];
  clgp_real m_rob[CLGP_NU];
  long k;
  clgp_real log[CLGP_NLOG * CLGP_NU]; /* the last step's terms (CLGP_LOG_*, channel-minor) */
  clgp_real phi[CLGP_NU * CLGP_NW];   /* the last step's Phi(x_k), column-major NU x NW */
  clgp_real x_ref[CLGP_NX];     /* the last step's reference state r, r', ..., r^(n-1) at t_k */
  clgp_real sense[CLGP_NSENSE]; /* CLGP_ACCEL_ESTIMATED: observer and integral-CL state */
  clgp_real u_prev[CLGP_NU];    /* the u acting over the last sample */
  clgp_real u_safe[CLGP_NU];    /* the last finite u sent (the held safe command) */
  long saturated;            /* samples on which the acting u was limited (CLGP_ACTUATED) */
  long faults;               /* samples with a fault status */
  int frozen;                /* 1 after a fault: no more learning */
  int fault_what;            /* the first fault: 1 x, 2 a, 3 u (or the generated step), 4 w */
  clgp_u_gp_fn u_gp_fn;
  void *u_gp_ctx;
#if CLGP_ACTUATED
  clgp_real u_sent[CLGP_NU]; /* the last u sent (the rate limit's reference) */
#if CLGP_DELAY > 0
  clgp_real delay_u[CLGP_DELAY * CLGP_NU], delay_sat[CLGP_DELAY * CLGP_NU]; /* sent, not yet acting: u and its
                                                                            flag, slot j's at j * CLGP_NU */
#endif
#endif
  /* the queue: clgp_step writes q[head], clgp_learn reads q[tail] */
  clgp_sample q[CLGP_QUEUE];
  volatile sig_atomic_t head, tail;
  long dropped;
  /* owned by clgp_learn */
  clgp_stack stack;
  clgp_window win[CLGP_NU]; /* one GP window per channel */
  clgp_refit_work work;
  long fits, updates, evaluations, iterations;
  int error; /* nonzero: a refit failed (see clgp_learn) */
} clgp_controller;

/* The reference: compiled in (t, the time in s) or, generated with runtime_reference,
 * r_ref = [r_i, r_i', ..., r_i^(n_i)] at the sample, channel after channel (CLGP_NX + CLGP_NU
 * numbers). */
#if CLGP_RUNTIME_REFERENCE
#define CLGP_REFERENCE_ARG const clgp_real *r_ref
#else
#define CLGP_REFERENCE_ARG clgp_real t
#endif

void clgp_init(clgp_controller *c, const clgp_real *w0, const clgp_real *x0);
void clgp_init_config(clgp_controller *c, const clgp_config *cfg, const clgp_real *w0, const clgp_real *x0);
int clgp_step(clgp_controller *c, CLGP_REFERENCE_ARG, const clgp_real *x, const clgp_real *a_meas, clgp_real *u);
int clgp_learn(clgp_controller *c);

/* The pieces, also usable alone. */
void clgp_window_init(clgp_window *g);
int clgp_window_add(clgp_window *g, clgp_refit_work *wk, const clgp_real *x, clgp_real y);
int clgp_window_refit(clgp_window *g, clgp_refit_work *wk, const clgp_config *cfg, long *evaluations,
                      long *iterations);
void clgp_window_alpha(clgp_window *g);
clgp_real clgp_window_mean(const clgp_real *X, const clgp_real *alpha, int n, const clgp_real *ell, clgp_real sf2,
                        const clgp_real *x);
clgp_real clgp_gp_lml(const clgp_window *g, const clgp_real *theta, clgp_real *grad, clgp_refit_work *wk,
                   clgp_real jitter);

/* A compensator in the u_GP slot (NULL: the online window). */
void clgp_set_compensator(clgp_controller *c, clgp_u_gp_fn fn, void *ctx);

/* Counters and hyperparameters (see clgp_learner.c), CLGP_NSUMMARY numbers. */
#define CLGP_NSUMMARY (11 + CLGP_NX + (CLGP_NU - 1) * (CLGP_NX + 2))
void clgp_summary(const clgp_controller *c, clgp_real *out);

/* Sizes of the structs, for a binding to check its layout against. */
unsigned long clgp_sizeof_controller(void);
unsigned long clgp_sizeof_config(void);
unsigned long clgp_sizeof_window(void);
unsigned long clgp_sizeof_work(void);

#endif /* CLGP_LEARNER_H */
