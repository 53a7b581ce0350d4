/* world_plant.c: the verification plant for the world and its RK4 step, always in double.
 *
 * A translation unit of its own: CasADi's units share the casadi_real macro,
 * so the plant (double) and the onboard laws (float in a float build) must
 * never be included in the same file.
 *
 * The generated plant (generated/plant.c, the one source of the model) is
 * compiled into this unit as well, its functions private to it, so that the
 * step below evaluates it inline: the compiler then sees non-null arguments,
 * computes the thrust-only terms (rotor speeds from the four thrusts) once
 * per step instead of once per stage, and pairs each angle's sin and cos into
 * one sincos call.  None of this changes an operation or its order: the step
 * is bit for bit the step through the generated wrapper. */
#include <math.h> /* declared here, outside the hidden region below: libm's own symbols */
#include <string.h>

#include "world_plant.h"

#define CASADI_SYMBOL_EXPORT static          /* the generated functions, private here */
#define CASADI_CODEGEN_PREFIX
#define CODEGEN_PREFIX rl_world_plant_        /* and its internal symbols renamed */
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter" /* CasADi's (iw, w, mem) */
#pragma GCC diagnostic ignored "-Wunused-function" /* its metadata functions */
#pragma GCC visibility push(hidden)                 /* its fmax helper: not interposable */
#endif
#include "plant.c"
#if defined(__GNUC__)
#pragma GCC visibility pop
#pragma GCC diagnostic pop
#endif

#if defined(__GNUC__)
#define RL_FLATTEN __attribute__((flatten))
#else
#define RL_FLATTEN
#endif

/* xdot = plant(x, f, params), through CasADi's calling convention */
static void eval(const double* x, const double* f, const double* p, double* xdot) {
  const double* arg[3];
  double* res[1];
  arg[0] = x;
  arg[1] = f;
  arg[2] = p;
  res[0] = xdot;
  plant(arg, res, 0, 0, 0);
}

/* Arguments copied to locals: the compiler knows they do not alias the stages. */
RL_FLATTEN void rl_world_plant_rk4(const double params[10], double x[12], const double f[4], double h) {
  double k1[12], k2[12], k3[12], k4[12], xt[12], x0[12], fl[4], p[10];
  int i;
  memcpy(x0, x, sizeof x0);
  memcpy(fl, f, sizeof fl);
  memcpy(p, params, sizeof p);
  eval(x0, fl, p, k1);
  for (i = 0; i < 12; ++i) xt[i] = x0[i] + 0.5 * h * k1[i];
  eval(xt, fl, p, k2);
  for (i = 0; i < 12; ++i) xt[i] = x0[i] + 0.5 * h * k2[i];
  eval(xt, fl, p, k3);
  for (i = 0; i < 12; ++i) xt[i] = x0[i] + h * k3[i];
  eval(xt, fl, p, k4);
  for (i = 0; i < 12; ++i) x[i] = x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}
