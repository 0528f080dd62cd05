/* clgp_real.h: the one number type of the clgp_casadi runtime and the libm functions on it.
 *
 * clgp_real is double unless clgp_learner_config.h defines CLGP_REAL_FLOAT 1 (`clgp codegen
 * --real float`), where it is float like the generated functions' casadi_real, and the math
 * goes through the single-precision libm (sqrtf, expf, ...). The double build is the
 * reference: every constant below is the one the runtime used before the type existed.
 *
 *   CLGP_REAL_NAME     "double" or "float" (messages)
 *   CLGP_EPSILON       the unit round-off of clgp_real
 *   CLGP_TINY          a positive floor below every meaningful kernel diagonal
 *   CLGP_JITTER_STEP   smallest jitter of the Cholesky loop, relative to max diag K
 *   CLGP_JITTER_MAX    largest jitter the loop accepts, relative to max diag K: above it the
 *                      window cannot be factored in this precision and the refit fails
 *   CLGP_EIG_FLOOR     c of the history stack's round-off floor c m eps lambda_max (clgp_stack.c)
 */
#ifndef CLGP_REAL_H
#define CLGP_REAL_H

#include <float.h>
#include <math.h>

#include "clgp_learner_config.h"

#ifndef CLGP_REAL_FLOAT
#define CLGP_REAL_FLOAT 0
#endif

#if CLGP_REAL_FLOAT
typedef float clgp_real;
#define CLGP_REAL_NAME "float"
#define CLGP_SQRT sqrtf
#define CLGP_EXP expf
#define CLGP_LOG logf
#define CLGP_FABS fabsf
#define CLGP_FLOOR floorf
#define CLGP_HUGE HUGE_VALF
#define CLGP_EPSILON FLT_EPSILON
#define CLGP_TINY FLT_MIN
/* float: the loop starts at 8 ulp of the largest diagonal (a rounding-level jitter), and a
 * jitter beyond 1 % of it changes the GP's fit by more than its own noise floor allows */
#define CLGP_JITTER_STEP (8.0f * FLT_EPSILON)
#define CLGP_JITTER_MAX 1e-2f
#define CLGP_EIG_FLOOR 1.0f
#else
typedef double clgp_real;
#define CLGP_REAL_NAME "double"
#define CLGP_SQRT sqrt
#define CLGP_EXP exp
#define CLGP_LOG log
#define CLGP_FABS fabs
#define CLGP_FLOOR floor
#define CLGP_HUGE HUGE_VAL
#define CLGP_EPSILON DBL_EPSILON
#define CLGP_TINY 1e-300
#define CLGP_JITTER_STEP 1e-12
#define CLGP_JITTER_MAX 10.0
#define CLGP_EIG_FLOOR 64.0
#endif

#endif /* CLGP_REAL_H */
