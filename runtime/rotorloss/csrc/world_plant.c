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

/* fdlibm's kernels on |r| <= pi/4, for an element type T whose arithmetic is
 * double's (double, and the lanes' vectors below, lane by lane): one text */
#define RL_TRIG_KERNELS(T, SIN_KERNEL, COS_KERNEL)                                                   \
  static T SIN_KERNEL(T r) { /* fdlibm's S1-S6 */                                                 \
    const T z = r * r, v = z * r;                                                                 \
    const T p = 8.33333333332248946124e-03 +                                                      \
                z * (-1.98412698298579493134e-04 +                                                \
                     z * (2.75573137070700676789e-06 +                                            \
                          z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)));   \
    return r + v * (-1.66666666666666324348e-01 + z * p);                                         \
  }                                                                                               \
  static T COS_KERNEL(T r) { /* fdlibm's C1-C6, 1 - r^2/2 with its rounding error added back */   \
    const T z = r * r, hz = 0.5 * z, w = 1.0 - hz;                                                \
    const T p = z * (4.16666666666666019037e-02 +                                                 \
                     z * (-1.38888888888741095749e-03 +                                           \
                          z * (2.48015872894767294178e-05 +                                       \
                               z * (-2.75573143513906633035e-07 +                                 \
                                    z * (2.08757232129817482790e-09 +                             \
                                         z * -1.13596475577881948265e-11)))));                    \
    return w + (((1.0 - w) - hz) + z * p);                                                        \
  }

RL_TRIG_KERNELS(double, trig_sin_kernel, trig_cos_kernel)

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

/* xdot = plant(x, f, params) through CasADi's calling convention, for an
 * element type T (double, and the lanes' vectors below) and its CALL */
#define RL_PLANT_EVAL(T, NAME, CALL)                                        \
  static void NAME(const T* x, const T* f, const T* p, T* xdot) {         \
    const T* arg[3];                                                      \
    T* res[1];                                                            \
    arg[0] = x;                                                           \
    arg[1] = f;                                                           \
    arg[2] = p;                                                           \
    res[0] = xdot;                                                        \
    CALL;                                                                 \
  }

RL_PLANT_EVAL(double, eval, plant(arg, res, 0, 0, 0))

/* Classical RK4 for xdot = plant(x, f(t)): stage 1 at the step's start, 2 and 3
 * at its middle, 4 at its end, each with the thrusts of its own time; for an
 * element type T whose arithmetic is double's (double, and the lanes'
 * vectors below), EVAL the plant on it: one text, the operations in one order. */
#define RL_RK4_STEP(T, NAME, EVAL)                                                                 \
  static void NAME(const T p[10], T x[12], const T fa[4], const T fm[4], const T fe[4], double h) { \
    T k1[12], k2[12], k3[12], k4[12], xt[12], x0[12];                                             \
    int i;                                                                                        \
    memcpy(x0, x, sizeof x0);                                                                     \
    EVAL(x0, fa, p, k1);                                                                          \
    for (i = 0; i < 12; ++i) xt[i] = x0[i] + 0.5 * h * k1[i];                                     \
    EVAL(xt, fm, p, k2);                                                                          \
    for (i = 0; i < 12; ++i) xt[i] = x0[i] + 0.5 * h * k2[i];                                     \
    EVAL(xt, fm, p, k3);                                                                          \
    for (i = 0; i < 12; ++i) xt[i] = x0[i] + h * k3[i];                                           \
    EVAL(xt, fe, p, k4);                                                                          \
    for (i = 0; i < 12; ++i) x[i] = x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]); \
  }

RL_RK4_STEP(double, rk4_step, eval)

/* Arguments copied to locals: the compiler knows they do not alias the stages. */
RL_FLATTEN void rl_world_plant_rk4_u(const double params[10], double x[12], const double f0[4],
                                     const double f_mid[4], const double f_end[4], double h) {
  double fa[4], fm[4], fe[4], p[10];
  memcpy(fa, f0, sizeof fa);
  memcpy(fm, f_mid, sizeof fm);
  memcpy(fe, f_end, sizeof fe);
  memcpy(p, params, sizeof p);
  rk4_step(p, x, fa, fm, fe, h);
}

/* constant thrusts: the same step, the same operations */
void rl_world_plant_rk4(const double params[10], double x[12], const double f[4], double h) {
  rl_world_plant_rk4_u(params, x, f, f, f, h);
}

/* -- the same step for RL_LANES flights at once --
 *
 * With AVX2 on x86-64 (the flight library is built with -mavx2 where the
 * machine has it, native.py), each quantity of the step is a vector of
 * RL_LANES doubles, one flight per lane, and the plant is
 * generated/plant_lanes.h: the generated plant's statements on vectors
 * (derive/lanes.py).  Every lane performs the scalar step's IEEE operations
 * in its order (the kernels and the RK4 step are the scalar ones' text
 * above; nothing is contracted: the library is built with -ffp-contract=off
 * and no FMA), with the scalar step's reduction, quadrant and fmax lane by
 * lane below, so each lane's result is the scalar step's bit for bit
 * (tests/test_world_lanes.py).  The step of four flights takes about 0.37
 * of four scalar steps' time (docs/world.md).  Without AVX2 (two lanes of
 * SSE2 gained nothing measurable), the scalar step per lane. */
#if defined(__GNUC__) && defined(__AVX2__) && defined(__x86_64__)
#if RL_LANES != 4
#error "the lanes' vector code below is written for four lanes of AVX2"
#endif
typedef double rl_lanes __attribute__((vector_size(RL_LANES * sizeof(double))));
typedef unsigned long long rl_lane_bits __attribute__((vector_size(RL_LANES * sizeof(double))));

#define RL_LANES_SPLAT(c) ((rl_lanes){(c), (c), (c), (c)})
#define RL_LANE_BITS(c) ((rl_lane_bits){(c), (c), (c), (c)})

static rl_lane_bits lanes_bits(rl_lanes x) {
  rl_lane_bits b;
  memcpy(&b, &x, sizeof b);
  return b;
}

static rl_lanes lanes_real(rl_lane_bits b) {
  rl_lanes x;
  memcpy(&x, &b, sizeof x);
  return x;
}

/* m ? a : b lane by lane (m: a comparison's all-ones or zero lanes) */
static rl_lanes lanes_select(rl_lane_bits m, rl_lanes a, rl_lanes b) {
  return lanes_real((m & lanes_bits(a)) | (~m & lanes_bits(b)));
}

/* a comparison's lanes (all ones or zero) as bits */
#define RL_LANE_MASK(c) ((rl_lane_bits)(c))

static rl_lanes lanes_fabs(rl_lanes x) {
  return lanes_real(lanes_bits(x) & RL_LANE_BITS(0x7fffffffffffffffULL));
}

RL_TRIG_KERNELS(rl_lanes, lanes_sin_kernel, lanes_cos_kernel)

/* plant_sin and plant_cos of every lane: trig_reduce (the quadrant k mod 4
 * from the low bits of x 2/pi + 1.5 2^52, whose last mantissa bits are k's
 * in two's complement for |k| < 2^51: the scalar (long long)k & 3), the
 * kernels, the quadrant's sign (the sign bit flipped, as the scalar negation
 * does), and libm's own for the lanes beyond RL_TRIG_LIMIT (and NaN,
 * infinities) */
static void lanes_sin_cos(rl_lanes x, rl_lanes* s, rl_lanes* c) {
  const rl_lane_bits near = RL_LANE_MASK(lanes_fabs(x) < RL_TRIG_LIMIT);
  const rl_lanes xr = lanes_select(near, x, RL_LANES_SPLAT(0.0));
  const rl_lanes shifted = xr * RL_TRIG_2_OVER_PI + RL_TRIG_SHIFTER;
  const rl_lanes k = shifted - RL_TRIG_SHIFTER;
  const rl_lane_bits q = lanes_bits(shifted) & 3;
  const rl_lanes r = (xr - k * RL_TRIG_P1) - k * RL_TRIG_P2;
  const rl_lanes ks = lanes_sin_kernel(r), kc = lanes_cos_kernel(r);
  const rl_lane_bits odd = RL_LANE_MASK((q & 1) != 0);
  rl_lanes a = lanes_real(lanes_bits(lanes_select(odd, kc, ks)) ^ ((q & 2) << 62));
  rl_lanes b = lanes_real(lanes_bits(lanes_select(odd, ks, kc)) ^ (((q + 1) & 2) << 62));
  int i;
  if (!(near[0] & near[1] & near[2] & near[3])) /* (rare: one test for all the lanes) */
    for (i = 0; i < RL_LANES; ++i)
      if (!near[i]) {
        a[i] = sin(x[i]);
        b[i] = cos(x[i]);
      }
  *s = a;
  *c = b;
}

static rl_lanes rl_lanes_sin(rl_lanes x) {
  rl_lanes s, c;
  lanes_sin_cos(x, &s, &c);
  return s;
}

static rl_lanes rl_lanes_cos(rl_lanes x) {
  rl_lanes s, c;
  lanes_sin_cos(x, &s, &c);
  return c;
}

/* plant_fmax lane by lane: x > y ? x : y, and the number of a number and a NaN */
static rl_lanes rl_lanes_fmax(rl_lanes x, rl_lanes y) {
  const rl_lanes r = lanes_select(RL_LANE_MASK(x > y), x, y);
  return lanes_select(RL_LANE_MASK(x != x), y, lanes_select(RL_LANE_MASK(y != y), x, r));
}

static rl_lanes rl_lanes_sqrt(rl_lanes x) {
  rl_lanes r;
  int i;
  for (i = 0; i < RL_LANES; ++i) r[i] = sqrt(x[i]);
  return r;
}

#include "plant_lanes.h"

RL_PLANT_EVAL(rl_lanes, lanes_eval, plant_lanes(arg, res))

/* rl_world_plant_rk4_u's step, its operations in its order, on lanes */
RL_RK4_STEP(rl_lanes, lanes_rk4, lanes_eval)

RL_FLATTEN void rl_world_plant_rk4_soa(const double* P, double* X, const double* F0, const double* FM,
                                       const double* FE, double h) {
  rl_lanes p[10], x[12], fa[4], fm[4], fe[4];
  memcpy(p, P, sizeof p);
  memcpy(x, X, sizeof x);
  memcpy(fa, F0, sizeof fa);
  memcpy(fm, FM, sizeof fm);
  memcpy(fe, FE, sizeof fe);
  lanes_rk4(p, x, fa, fm, fe, h);
  memcpy(X, x, sizeof x);
}

int rl_world_lanes_vector(void) { return 1; }
#else
/* each lane's own scalar step, lane by lane */
void rl_world_plant_rk4_soa(const double* P, double* X, const double* F0, const double* FM,
                            const double* FE, double h) {
  double p[10], x[12], fa[4], fm[4], fe[4];
  int j, l;
  for (l = 0; l < RL_LANES; ++l) {
    for (j = 0; j < 10; ++j) p[j] = P[j * RL_LANES + l];
    for (j = 0; j < 12; ++j) x[j] = X[j * RL_LANES + l];
    for (j = 0; j < 4; ++j) {
      fa[j] = F0[j * RL_LANES + l];
      fm[j] = FM[j * RL_LANES + l];
      fe[j] = FE[j * RL_LANES + l];
    }
    rl_world_plant_rk4_u(p, x, fa, fm, fe, h);
    for (j = 0; j < 12; ++j) X[j * RL_LANES + l] = x[j];
  }
}

int rl_world_lanes_vector(void) { return 0; }
#endif
