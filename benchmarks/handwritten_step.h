/* The hand-written reference step of benchmarks/handwritten_step.c. */
#ifndef HANDWRITTEN_STEP_H
#define HANDWRITTEN_STEP_H
void hand_step(const double *const *arg, double *const *res);
#endif
