/* clgp_stack.h: the history stack of concurrent learning (docs/theory.md section 4).
 *
 * Part of the clgp_casadi runtime; needs only CLGP_NW (regressor length m), CLGP_NSTACK
 * (capacity p) and CLGP_NU (channels, default 1) from clgp_learner_config.h. A sample is a
 * matrix regressor Phi (CLGP_NU x CLGP_NW, row-major: one row per channel) and its targets y
 * (CLGP_NU); Z stacks the samples' rows, so Z^T Z = sum_k Phi_k^T Phi_k and Z^T y = sum_k
 * Phi_k^T y_k (one channel: Phi = phi^T, the scalar-target stack). A sample is a candidate
 * when its novelty ||Phi - Phi_last||_F^2 / ||Phi||_F reaches eps_rec; it is appended while
 * there is room, and when the stack is full it replaces the stored sample whose replacement
 * most raises lambda_min(Z^T Z), if any does.
 */
#ifndef CLGP_STACK_H
#define CLGP_STACK_H

#include "clgp_learner_config.h"
#include "clgp_real.h"

#ifndef CLGP_NU
#define CLGP_NU 1
#endif

/* History stack: p = CLGP_NSTACK samples. */
typedef struct {
  clgp_real Z[CLGP_NSTACK * CLGP_NU * CLGP_NW]; /* sample j's rows from row j * CLGP_NU: Phi_j */
  clgp_real y[CLGP_NSTACK * CLGP_NU];
  int size; /* samples */
  clgp_real ZtZ[CLGP_NW * CLGP_NW];
  clgp_real Zty[CLGP_NW];
  clgp_real phi_last[CLGP_NU * CLGP_NW];
  int has_last;
  clgp_real eig[CLGP_NW]; /* the spectrum of Z^T Z (cyclic Jacobi), valid with lam_valid */
  clgp_real lam_min, lam_max;
  int lam_valid;
  long recorded, replaced;
} clgp_stack;

void clgp_stack_init(clgp_stack *s);
clgp_real clgp_stack_novelty(const clgp_stack *s, const clgp_real *phi);
int clgp_stack_consider(clgp_stack *s, const clgp_real *phi, const clgp_real *y, clgp_real eps_rec);
clgp_real clgp_stack_lambda_min(clgp_stack *s);
clgp_real clgp_stack_lambda_max(clgp_stack *s);
unsigned long clgp_sizeof_stack(void);

#endif /* CLGP_STACK_H */
