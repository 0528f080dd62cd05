/* clgp_fmu_plant.c: the generated true plant as an FMI 2.0 co-simulation model (see clgp_fmi.h).
 *
 * One communication step from t_k is the step of clgp_sim.c: x_k+1 = RK4 substeps of the true
 * plant ({plant}_plant_step) over [t_k, t_k + dt] with the inputs u held, and the disturbance
 * d_scale d(x, t) acting from sample k_dist. The outputs at t_k are x_k and the measured free
 * accelerations a_i = y_i^(n_i)(t_k^-) - [G(x_k) u_(k-1)]_i ({plant}_measure, exact sensors),
 * which depend on the state only (no direct feedthrough). Value references, with p = CLGP_NU
 * channels (one channel: the variables u and a, a multi-input plant u[1..p] and a[1..p]):
 *
 *   Real    c              u[c+1]    input      the command of channel c, held over the step
 *   Real    p + i          x[i+1]    output     the state
 *   Real    p + n + c      a[c+1]    output     the measured free acceleration (clgp_step's a)
 *   Real    2p + n + i     x0[i+1]   parameter  the initial state (default: the run's x0)
 *   Real    2p + 2n        d_scale   parameter  the disturbance's scale (default: the case's)
 *   Integer 0              k_dist    parameter  the first disturbed sample (-1: never)
 */
#include <math.h>
#include <string.h>

#include "clgp_fmi.h"
#include "clgp_learner_config.h"

#define VR_X CLGP_NU
#define VR_A (CLGP_NU + CLGP_NX)
#define VR_X0 (2 * CLGP_NU + CLGP_NX)
#define VR_D_SCALE (2 * CLGP_NU + 2 * CLGP_NX)

typedef struct {
  double x[CLGP_NX], x0[CLGP_NX], u[CLGP_NU], u_prev[CLGP_NU], d_scale;
  int k_dist;
#if CLGP_SIM_DELAY > 0
  double u_line[CLGP_SIM_DELAY * CLGP_NU]; /* the device's transport delay: u sent, not yet acting */
#endif
} model;

static casadi_int iw_plant[CLGP_SIM_SZ_IW];
static casadi_real w_plant[CLGP_SIM_SZ_W];

/* One generated function: its inputs in[0..n_in-1], its first output into out. */
static int call(int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
                const double *const *in, int n_in, double *out) {
  const casadi_real *arg[CLGP_SIM_SZ_ARG > 5 ? CLGP_SIM_SZ_ARG : 5];
  casadi_real *res[CLGP_SIM_SZ_RES > 1 ? CLGP_SIM_SZ_RES : 1];
  int i;
  for (i = 0; i < n_in; ++i) arg[i] = in[i];
  res[0] = out;
  return f(arg, res, iw_plant, w_plant, 0);
}

unsigned long clgp_fmi_model_size(void) { return (unsigned long)sizeof(model); }

void clgp_fmi_model_defaults(void *p) {
  static const double x0[CLGP_NX] = CLGP_SIM_X0;
  model *m = (model *)p;
  memcpy(m->x0, x0, sizeof(x0));
  memcpy(m->x, x0, sizeof(x0));
  m->d_scale = CLGP_SIM_D_SCALE;
  m->k_dist = CLGP_SIM_K_DIST;
}

int clgp_fmi_model_start(void *p, double t, const char **message) {
  model *m = (model *)p;
  memcpy(m->x, m->x0, sizeof(m->x));
  memset(m->u_prev, 0, sizeof(m->u_prev));
#if CLGP_SIM_DELAY > 0
  memset(m->u_line, 0, sizeof(m->u_line)); /* 0 acts before t = 0 */
#endif
  return CLGP_FMI_OK;
}

static double d_scale_at(const model *m, long k) { return (m->k_dist >= 0 && k >= m->k_dist) ? m->d_scale : 0.0; }

int clgp_fmi_get_real(void *p, long k, double t, unsigned vr, double *value) {
  model *m = (model *)p;
  if (vr < VR_X) {
    *value = m->u[vr];
  } else if (vr < VR_A) {
    *value = m->x[vr - VR_X];
  } else if (vr < VR_X0) {
    double ds = d_scale_at(m, k), a[CLGP_NU];
    const double *in[5];
    in[0] = m->x; /* the true state, and the measured one (exact sensors) */
    in[1] = m->x;
    in[2] = m->u_prev;
    in[3] = &t;
    in[4] = &ds;
    *value = call(CLGP_MEASURE, in, 5, a) ? NAN : a[vr - VR_A];
  } else if (vr < VR_D_SCALE) {
    *value = m->x0[vr - VR_X0];
  } else if (vr == VR_D_SCALE) {
    *value = m->d_scale;
  } else {
    return CLGP_FMI_UNKNOWN;
  }
  return CLGP_FMI_OK;
}

int clgp_fmi_set_real(void *p, int mode, unsigned vr, double value) {
  model *m = (model *)p;
  if (vr < VR_X) {
    m->u[vr] = value;
    return CLGP_FMI_OK;
  }
  if (vr < VR_X0 || vr > VR_D_SCALE) return CLGP_FMI_UNKNOWN;
  if (mode == CLGP_FMI_STEPPING) return CLGP_FMI_FIXED;
  if (vr == VR_D_SCALE)
    m->d_scale = value;
  else
    m->x0[vr - VR_X0] = m->x[vr - VR_X0] = value;
  return CLGP_FMI_OK;
}

int clgp_fmi_get_integer(void *p, long k, double t, unsigned vr, int *value) {
  if (vr != 0) return CLGP_FMI_UNKNOWN;
  *value = ((model *)p)->k_dist;
  return CLGP_FMI_OK;
}

int clgp_fmi_set_integer(void *p, int mode, unsigned vr, int value) {
  if (vr != 0) return CLGP_FMI_UNKNOWN;
  if (mode == CLGP_FMI_STEPPING) return CLGP_FMI_FIXED;
  ((model *)p)->k_dist = value;
  return CLGP_FMI_OK;
}

int clgp_fmi_model_step(void *p, long k, double t, const char **message) {
  model *m = (model *)p;
  double xn[CLGP_NX], u[CLGP_NU], ds = d_scale_at(m, k);
  const double *in[4];
  int i;
  memcpy(u, m->u, sizeof(u));
#if CLGP_SIM_DELAY > 0
  { /* as clgp_sim.c: the u sent at sample k acts from k + CLGP_SIM_DELAY */
    double *slot = m->u_line + (k % CLGP_SIM_DELAY) * CLGP_NU;
    for (i = 0; i < CLGP_NU; ++i) {
      double u_now = slot[i];
      slot[i] = u[i];
      u[i] = u_now;
    }
  }
#endif
  in[0] = m->x;
  in[1] = u;
  in[2] = &t;
  in[3] = &ds;
  if (call(CLGP_PLANT_STEP, in, 4, xn)) {
    *message = "the plant step failed";
    return CLGP_FMI_ERROR;
  }
  for (i = 0; i < CLGP_NX; ++i)
    if (!(fabs(xn[i]) < HUGE_VAL)) {
      *message = "the plant state became non-finite";
      return CLGP_FMI_ERROR;
    }
  memcpy(m->x, xn, sizeof(xn));
  memcpy(m->u_prev, u, sizeof(u));
  return CLGP_FMI_OK;
}
