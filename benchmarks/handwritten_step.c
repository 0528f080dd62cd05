/* An independent, hand-written C step of the paper's plant (chowdhary2010) with the default
 * design and law, written from the equations (docs/theory.md), not from generated code:
 *
 *   r = 0.5 sin t, e = [r - x1, r' - x2], s = Pb^T e, V = e^T P e
 *   phi = [sin x1, |x2| x1, exp(x1 x2)]
 *   mu = sf2 sum_j alpha_j exp(sum_i c_i (x_i - X_ji)^2),  c_i = -1/(2 ell_i^2)
 *   u_rob = -m_rob sgn(s),  u = -w^T phi + k e + r'' - mu - u_rob
 *   c = -gamma (phi s - Zty),  w_next = w + learn (cl_M (w + dt c) - w)    (implicit CL step)
 *   m_next = (1 + rho) |a - w^T phi - mu|
 *
 * The constants K0, K1, PB0, PB1, P00, P01, P11, GAMMA, RHO, DT and NGP are -D defines from
 * the benchmark (the design's numbers). HAND_SIMD selects a vectorizable GP loop (the window
 * as two contiguous coordinate arrays, an OpenMP-SIMD reduction; with -ffast-math gcc calls
 * glibc's vector exp). Same argument order and layout as the generated {plant}_step. */
#include <math.h>

#include "handwritten_step.h"

static double sgn(double v) { return v > 0 ? 1.0 : (v < 0 ? -1.0 : 0.0); }

void hand_step(const double *const *arg, double *const *res) {
  const double t = arg[0][0], *x = arg[1], *w = arg[2], *M = arg[3], *Zty = arg[4];
  const double learn = arg[5][0], m_rob = arg[6][0], *X = arg[7], *alpha = arg[8], *ell = arg[9];
  const double sf2 = arg[10][0], a = arg[11][0];
  double r = 0.5 * sin(t), rd = 0.5 * cos(t), rdd = -r;
  double e0 = r - x[0], e1 = rd - x[1];
  double s = PB0 * e0 + PB1 * e1;
  double phi0 = sin(x[0]), phi1 = fabs(x[1]) * x[0], phi2 = exp(x[0] * x[1]);
  double wphi = w[0] * phi0 + w[1] * phi1 + w[2] * phi2;
  double c0 = -0.5 / (ell[0] * ell[0]), c1 = -0.5 / (ell[1] * ell[1]);
  double mu = 0.0, u_rob, v0, v1, v2;
  int j;
#ifdef HAND_SIMD
#pragma omp simd reduction(+ : mu)
#endif
  for (j = 0; j < NGP; ++j) {
    double d0 = x[0] - X[j], d1 = x[1] - X[NGP + j];
    mu += alpha[j] * exp(c0 * d0 * d0 + c1 * d1 * d1);
  }
  mu *= sf2;
  u_rob = -m_rob * sgn(s);
  res[0][0] = -wphi + K0 * e0 + K1 * e1 + rdd - mu - u_rob;
  v0 = w[0] + DT * (-GAMMA * (phi0 * s - Zty[0]));
  v1 = w[1] + DT * (-GAMMA * (phi1 * s - Zty[1]));
  v2 = w[2] + DT * (-GAMMA * (phi2 * s - Zty[2]));
  res[1][0] = w[0] + learn * (M[0] * v0 + M[3] * v1 + M[6] * v2 - w[0]);
  res[1][1] = w[1] + learn * (M[1] * v0 + M[4] * v1 + M[7] * v2 - w[1]);
  res[1][2] = w[2] + learn * (M[2] * v0 + M[5] * v1 + M[8] * v2 - w[2]);
  res[2][0] = mu;
  res[3][0] = u_rob;
  res[4][0] = s;
  res[5][0] = P00 * e0 * e0 + 2.0 * P01 * e0 * e1 + P11 * e1 * e1;
  res[6][0] = (1.0 + RHO) * fabs(a - wphi - mu);
}
