/* clgp_fmu_controller.c: the generated controller as an FMI 2.0 co-simulation model (see clgp_fmi.h).
 *
 * The whole learner runs inside the FMU, in the order clgp_sim.c runs it: at the
 * communication point t_k the inputs x[1..n] (the measured state) and a (the measured free
 * accelerations a_i = y_i^(n_i) - [G(x) u_(k-1)]_i, one per channel, as clgp_step takes them)
 * give u_k = clgp_step(t_k, x, a) (computed when a u is read, or in fmi2DoStep if none is: u
 * depends on the inputs at the same point, direct feedthrough); fmi2DoStep then runs
 * clgp_learn (no learning latency) and advances to t_k+1. Value references, with p = CLGP_NU
 * channels (one channel: the variables a and u, a multi-input plant a[1..p] and u[1..p]):
 *
 *   Real    0 .. n-1          x[i]     input      the measured state
 *   Real    n + c             a[c+1]   input      the measured free acceleration of channel c
 *   Real    n + p + c         u[c+1]   output     the command for [t_k, t_k+1) (0 during initialization)
 *   Real    n + 2p + j        w[j+1]   output     the weights w_k the step at t_k uses
 *   Real    n + 2p + m + j    w0[j+1]  parameter  the initial weights w(0) (default: the case's)
 *   Integer 0                 status   output     the last clgp_step status (clgp_learner.h)
 *   Integer 1                 faults   output     samples with a fault (u was the safe command)
 */
#include <math.h>
#include <string.h>

#include "clgp_fmi.h"
#include "clgp_learner.h"

#define VR_A CLGP_NX
#define VR_U (CLGP_NX + CLGP_NU)
#define VR_W (CLGP_NX + 2 * CLGP_NU)
#define VR_W0 (CLGP_NX + 2 * CLGP_NU + CLGP_NW)

typedef struct {
  clgp_controller c;
  double x[CLGP_NX], a[CLGP_NU], u[CLGP_NU], w0[CLGP_NW], w_k[CLGP_NW];
  int started; /* 1: initialization is over (clgp_init_config ran) */
  int stepped; /* 1: u_k was computed at this communication point */
  int status;
} model;

#if CLGP_RUNTIME_REFERENCE
static casadi_int iw_ref[CLGP_SIM_SZ_IW];
static casadi_real w_ref[CLGP_SIM_SZ_W];
#endif

unsigned long clgp_fmi_model_size(void) { return (unsigned long)sizeof(model); }

void clgp_fmi_model_defaults(void *p) {
  static const double w0[CLGP_NW] = CLGP_SIM_W0;
  model *m = (model *)p;
  memcpy(m->w0, w0, sizeof(w0));
}

int clgp_fmi_model_start(void *p, double t, const char **message) {
  static const clgp_config cfg = CLGP_DEFAULT_CONFIG;
  model *m = (model *)p;
  clgp_init_config(&m->c, &cfg, m->w0, m->x); /* x: the first measured state, as in clgp_sim_run */
  m->started = 1;
  m->stepped = 0;
  m->status = CLGP_OK;
  return CLGP_FMI_OK;
}

static void step(model *m, double t) {
  memcpy(m->w_k, m->c.w, sizeof(m->w_k)); /* the weights this step uses (the w output at t_k) */
#if CLGP_RUNTIME_REFERENCE
  double r_ref[CLGP_NX + CLGP_NU]; /* [r_i, .., r_i^(n_i)] channel after channel */
  const casadi_real *arg[CLGP_SIM_SZ_ARG > 1 ? CLGP_SIM_SZ_ARG : 1];
  casadi_real *res[CLGP_SIM_SZ_RES > 1 ? CLGP_SIM_SZ_RES : 1];
  arg[0] = &t;
  res[0] = r_ref;
  CLGP_REFERENCE(arg, res, iw_ref, w_ref, 0);
  m->status = clgp_step(&m->c, r_ref, m->x, m->a, m->u);
#else
  m->status = clgp_step(&m->c, t, m->x, m->a, m->u);
#endif
  m->stepped = 1;
}

int clgp_fmi_get_real(void *p, long k, double t, unsigned vr, double *value) {
  model *m = (model *)p;
  if (vr < CLGP_NX) {
    *value = m->x[vr];
  } else if (vr < VR_U) {
    *value = m->a[vr - VR_A];
  } else if (vr < VR_W) { /* before the first sample (initialization): no command yet, 0 */
    if (m->started && !m->stepped) step(m, t);
    *value = m->started ? m->u[vr - VR_U] : 0.0;
  } else if (vr < VR_W0) { /* w_k: before the step at t_k, or saved by it */
    *value = !m->started ? m->w0[vr - VR_W] : m->stepped ? m->w_k[vr - VR_W] : m->c.w[vr - VR_W];
  } else if (vr < VR_W0 + CLGP_NW) {
    *value = m->w0[vr - VR_W0];
  } else {
    return CLGP_FMI_UNKNOWN;
  }
  return CLGP_FMI_OK;
}

int clgp_fmi_set_real(void *p, int mode, unsigned vr, double value) {
  model *m = (model *)p;
  double *slot;
  if (vr < CLGP_NX)
    slot = &m->x[vr];
  else if (vr < VR_U)
    slot = &m->a[vr - VR_A];
  else if (vr >= VR_W0 && vr < VR_W0 + CLGP_NW) {
    if (mode == CLGP_FMI_STEPPING) return CLGP_FMI_FIXED;
    m->w0[vr - VR_W0] = value;
    return CLGP_FMI_OK;
  } else
    return CLGP_FMI_UNKNOWN;
  /* u_k is computed once per sample (clgp_step queues it for the learner): an input may not
   * change after that at the same communication point */
  if (m->stepped && memcmp(slot, &value, sizeof(value)) != 0) return CLGP_FMI_FIXED;
  *slot = value;
  return CLGP_FMI_OK;
}

int clgp_fmi_get_integer(void *p, long k, double t, unsigned vr, int *value) {
  model *m = (model *)p;
  if (vr == 0)
    *value = m->status;
  else if (vr == 1)
    *value = (int)m->c.faults;
  else
    return CLGP_FMI_UNKNOWN;
  return CLGP_FMI_OK;
}

int clgp_fmi_set_integer(void *p, int mode, unsigned vr, int value) { return CLGP_FMI_UNKNOWN; }

int clgp_fmi_model_step(void *p, long k, double t, const char **message) {
  model *m = (model *)p;
  long faults = m->c.faults;
  int err;
  if (!m->stepped) step(m, t);
  m->stepped = 0;
  err = clgp_learn(&m->c);
  if (err != 0) {
    *message = err == -2 ? "clgp_learn: the GP refit needs >= 2 window points"
                         : "clgp_learn: the GP refit failed (non-finite kernel matrix)";
    return CLGP_FMI_ERROR;
  }
  if (faults == 0 && m->c.faults > 0) {
    *message = "clgp_step fault (a non-finite input or output): u is the safe command, learning is frozen";
    return CLGP_FMI_WARNING;
  }
  return CLGP_FMI_OK;
}
