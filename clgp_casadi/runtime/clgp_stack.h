/* clgp_stack.h: the history stack of concurrent learning (docs/theory.md section 4).
 *
 * Part of the clgp_casadi runtime; needs only CLGP_NW (regressor length m) and CLGP_NSTACK
 * (capacity p) from clgp_learner_config.h. A point (phi, y) is a candidate when its novelty
 * ||phi - phi_last||^2 / ||phi|| reaches eps_rec; it is appended while there is room, and when
 * the stack is full it replaces the stored point whose replacement most raises
 * lambda_min(Z^T Z), if any does.
 */
#ifndef CLGP_STACK_H
#define CLGP_STACK_H

#include "clgp_learner_config.h"
#include "clgp_real.h"

/* History stack: p = CLGP_NSTACK points. */
typedef struct {
  clgp_real Z[CLGP_NSTACK * CLGP_NW]; /* row j = phi_j */
  clgp_real y[CLGP_NSTACK];
  int size;
  clgp_real ZtZ[CLGP_NW * CLGP_NW];
  clgp_real Zty[CLGP_NW];
  clgp_real phi_last[CLGP_NW];
  int has_last;
  clgp_real eig[CLGP_NW]; /* the spectrum of Z^T Z (cyclic Jacobi), valid with lam_valid */
  clgp_real lam_min, lam_max;
  int lam_valid;
  long recorded, replaced;
} clgp_stack;

void clgp_stack_init(clgp_stack *s);
clgp_real clgp_stack_novelty(const clgp_stack *s, const clgp_real *phi);
int clgp_stack_consider(clgp_stack *s, const clgp_real *phi, clgp_real y, clgp_real eps_rec);
clgp_real clgp_stack_lambda_min(clgp_stack *s);
clgp_real clgp_stack_lambda_max(clgp_stack *s);
unsigned long clgp_sizeof_stack(void);

#endif /* CLGP_STACK_H */
