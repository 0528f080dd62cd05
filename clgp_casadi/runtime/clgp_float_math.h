/* clgp_float_math.h: single-precision libm for CasADi's generated functions (`--real float`).
 *
 * With casadi_real = float, CasADi's generated code still calls the double functions
 * (sin(x), exp(x), ...): every call would convert to double and back, and on a single-
 * precision FPU (Cortex-M4F) run the double arithmetic in software. The project's Makefile
 * force-includes this header (-include) into the generated files only, so each call is the
 * float function of C99 (sinf, expf, ...). <tgmath.h> would do the same but needs the complex
 * long double functions, which newlib lacks. */
#ifndef CLGP_FLOAT_MATH_H
#define CLGP_FLOAT_MATH_H

#include <math.h>

#define sin(x) sinf(x)
#define cos(x) cosf(x)
#define tan(x) tanf(x)
#define asin(x) asinf(x)
#define acos(x) acosf(x)
#define atan(x) atanf(x)
#define atan2(y, x) atan2f(y, x)
#define sinh(x) sinhf(x)
#define cosh(x) coshf(x)
#define tanh(x) tanhf(x)
#define asinh(x) asinhf(x)
#define acosh(x) acoshf(x)
#define atanh(x) atanhf(x)
#define exp(x) expf(x)
#define expm1(x) expm1f(x)
#define log(x) logf(x)
#define log1p(x) log1pf(x)
#define log10(x) log10f(x)
#define pow(x, y) powf(x, y)
#define sqrt(x) sqrtf(x)
#define fabs(x) fabsf(x)
#define floor(x) floorf(x)
#define ceil(x) ceilf(x)
#define fmod(x, y) fmodf(x, y)
#define fmin(x, y) fminf(x, y)
#define fmax(x, y) fmaxf(x, y)
#define copysign(x, y) copysignf(x, y)
#define erf(x) erff(x)
#define hypot(x, y) hypotf(x, y)

#endif /* CLGP_FLOAT_MATH_H */
