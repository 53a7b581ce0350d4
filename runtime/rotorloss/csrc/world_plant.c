/* world_plant.c: the verification plant for the world and its RK4 step, always in double.
 *
 * A translation unit of its own: CasADi's units share the casadi_real macro,
 * so the plant (double) and the onboard laws (float in a float build) must
 * never be included in the same file.
 *
 * The generated plant (generated/plant.c, the one source of the model) is
 * compiled into this unit as well, its functions private to it, so that the
 * steps below evaluate it inline: the compiler then sees non-null arguments
 * and computes the thrust-only terms (rotor speeds from the four thrusts)
 * once per distinct set of thrusts instead of once per stage.  Its sin, cos
 * and fmax are the inline ones below: the operations and their order are the
 * generated plant's, and the step differs from the step through the generated
 * wrapper (libm's sin and cos) only in the trig's last bits (within 8 eps of
 * the state and its change, tests/test_world_speed.py). */
#include <math.h> /* declared here, outside the hidden region below: libm's own symbols */
#include <string.h>

#include "world_plant.h"

/* -- sin and cos of the plant's angles --
 *
 * The plant takes sin and cos of phi, theta and psi at each of the four RK4
 * stages: libm's sincos was 62 % of the plant's instructions (112 a call,
 * its rounding-mode guard included).  Here: x = k pi/2 + r with |r| <= pi/4
 * (k the nearest integer, by the 1.5 * 2^52 shifter; pi/2 = P1 + P2, P1 its
 * first 33 bits, so that k P1 and x - k P1 are exact for |k| < 2^20), then
 * the minimax polynomials of fdlibm's __kernel_sin and __kernel_cos (Sun
 * Microsystems, 1993: the published coefficients S1-S6 and C1-C6, accurate
 * to 2^-58 on |r| <= pi/4), the cosine's 1 - r^2/2 with its rounding error
 * added back, and the quadrant k mod 4.  Straight-line code (the far
 * arguments' libm value chosen last): the sin and the cos of one angle are
 * one computation after inlining.  Measured against
 * 50-digit references (tests/test_world_speed.py): within 1 ulp for
 * |x| <= pi/4, within 2^-52 absolute beyond (1.0014 * 2^-53 measured; near
 * the zeros of sin and cos, where pi/2's two parts leave ~1e-21 in r, a few
 * 1e-20, though many ulp of so small a result).  Beyond |x| >= 2^19 (and for
 * NaN and infinities), libm's sin and cos. */
#define RL_TRIG_LIMIT 524288.0                           /* 2^19 */
#define RL_TRIG_SHIFTER 6755399441055744.0               /* 1.5 * 2^52 */
#define RL_TRIG_2_OVER_PI 6.36619772367581382433e-01
#define RL_TRIG_P1 1.57079632673412561417e+00            /* pi/2, its first 33 bits */
#define RL_TRIG_P2 6.07710050650619224932e-11            /* pi/2 - P1 */

static double trig_reduce(double x, int* q) {
  const double k = (x * RL_TRIG_2_OVER_PI + RL_TRIG_SHIFTER) - RL_TRIG_SHIFTER;
  *q = (int)((long long)k & 3);
  return (x - k * RL_TRIG_P1) - k * RL_TRIG_P2;
}

static double trig_sin_kernel(double r) { /* fdlibm's S1-S6 */
  const double z = r * r, v = z * r;
  const double p = 8.33333333332248946124e-03 +
                   z * (-1.98412698298579493134e-04 +
                        z * (2.75573137070700676789e-06 +
                             z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)));
  return r + v * (-1.66666666666666324348e-01 + z * p);
}

static double trig_cos_kernel(double r) { /* fdlibm's C1-C6 */
  const double z = r * r, hz = 0.5 * z, w = 1.0 - hz;
  const double p = z * (4.16666666666666019037e-02 +
                        z * (-1.38888888888741095749e-03 +
                             z * (2.48015872894767294178e-05 +
                                  z * (-2.75573143513906633035e-07 +
                                       z * (2.08757232129817482790e-09 +
                                            z * -1.13596475577881948265e-11)))));
  return w + (((1.0 - w) - hz) + z * p);
}

/* straight-line code, the far arguments' libm call last: the sin and the cos
 * of one angle share their reduction and kernels after inlining */
static double plant_sin(double x) {
  int q;
  const double r = trig_reduce(fabs(x) < RL_TRIG_LIMIT ? x : 0.0, &q);
  const double a = (q & 1) ? trig_cos_kernel(r) : trig_sin_kernel(r);
  const double v = (q & 2) ? -a : a;
  return fabs(x) < RL_TRIG_LIMIT ? v : sin(x);
}

static double plant_cos(double x) {
  int q;
  const double r = trig_reduce(fabs(x) < RL_TRIG_LIMIT ? x : 0.0, &q);
  const double b = (q & 1) ? trig_sin_kernel(r) : trig_cos_kernel(r);
  const double v = ((q + 1) & 2) ? -b : b;
  return fabs(x) < RL_TRIG_LIMIT ? v : cos(x);
}

void rl_world_sin_cos(double x, double* s, double* c) {
  *s = plant_sin(x);
  *c = plant_cos(x);
}

/* C99's fmax as x86-64's libm computes it (maxsd: x > y ? x : y, and the
 * number of a number and a NaN), inline instead of a call per evaluation */
static double plant_fmax(double x, double y) {
  if (x != x) return y;
  if (y != y) return x;
  return x > y ? x : y;
}

#define sin plant_sin /* the generated plant's sin, cos and fmax, from here on */
#define cos plant_cos
#define fmax plant_fmax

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

/* Arguments copied to locals: the compiler knows they do not alias the stages.
 * Classical RK4 for xdot = plant(x, f(t)): stage 1 at the step's start, 2 and 3
 * at its middle, 4 at its end, each with the thrusts of its own time. */
RL_FLATTEN void rl_world_plant_rk4_u(const double params[10], double x[12], const double f0[4],
                                     const double f_mid[4], const double f_end[4], double h) {
  double k1[12], k2[12], k3[12], k4[12], xt[12], x0[12], fa[4], fm[4], fe[4], p[10];
  int i;
  memcpy(x0, x, sizeof x0);
  memcpy(fa, f0, sizeof fa);
  memcpy(fm, f_mid, sizeof fm);
  memcpy(fe, f_end, sizeof fe);
  memcpy(p, params, sizeof p);
  eval(x0, fa, p, k1);
  for (i = 0; i < 12; ++i) xt[i] = x0[i] + 0.5 * h * k1[i];
  eval(xt, fm, p, k2);
  for (i = 0; i < 12; ++i) xt[i] = x0[i] + 0.5 * h * k2[i];
  eval(xt, fm, p, k3);
  for (i = 0; i < 12; ++i) xt[i] = x0[i] + h * k3[i];
  eval(xt, fe, p, k4);
  for (i = 0; i < 12; ++i) x[i] = x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* constant thrusts: the same step, the same operations */
void rl_world_plant_rk4(const double params[10], double x[12], const double f[4], double h) {
  rl_world_plant_rk4_u(params, x, f, f, f, h);
}
