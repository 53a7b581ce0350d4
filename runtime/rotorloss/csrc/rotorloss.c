/* rotorloss.c: the onboard flight controller (see rotorloss.h).
 *
 * Knows its design and the measurements it is handed; nothing of the plant.
 * Same source in the simulator (csrc/world.c drives it) and in the exported
 * firmware bundle. */
#include <math.h>
#include <string.h>

#include "rotorloss.h"

#if defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__
#error "rotorloss.c checks its inputs for NaN and inf: do not compile it with -ffinite-math-only (-ffast-math)"
#endif

#ifdef RL_FLOAT
#define RL_FABS fabsf
#define RL_SQRT sqrtf
#else
#define RL_FABS fabs
#define RL_SQRT sqrt
#endif

typedef int (*rl_law_fn)(const rl_real*, const rl_real*, rl_real*, rl_real*);
typedef int (*rl_alloc_fn)(const rl_real*, const rl_real*, rl_real*);

/* the generated laws of each failed rotor (generated/onboard/<precision>/rl_laws_api.h) */
static const rl_law_fn LAW[4] = {rl_rotor1_law_eval, rl_rotor2_law_eval, rl_rotor3_law_eval,
                                 rl_rotor4_law_eval};
static const rl_alloc_fn ALLOCATION[4] = {rl_rotor1_allocation_eval, rl_rotor2_allocation_eval,
                                          rl_rotor3_allocation_eval, rl_rotor4_allocation_eval};

static rl_real clamp(rl_real v, rl_real lo, rl_real hi) { return v < lo ? lo : (v > hi ? hi : v); }

#ifdef RL_FLOAT
/* Single precision: sine and cosine of one angle together, and the arctangent
 * of a ratio, as Taylor polynomials after an exact reduction, for the
 * reflected frame and the yaw rotations (newlib's sinf, cosf and atan2f
 * execute about 35, 45 and 95 instructions a call on the Cortex-M4, these
 * about 25 and 50; docs/embedded.md).  Truncation below 3e-8; the float
 * results within 2.5e-7 of the exact ones (tests/test_pitch_frame.py:
 * 1.6e-7 and 2.0e-7 measured). */
/* sin r to r^9, cos r to r^8 for |r| <= pi/4: the next terms at pi/4 are
 * 1.7e-9 and 2.5e-8 (a fifth of a float's spacing at 1) */
static void sin_cos_kernel(rl_real r, rl_real* s, rl_real* c) {
  const rl_real z = r * r;
  *s = r + r * z * (RL_C(-1.0) / RL_C(6.0) +
                    z * (RL_C(1.0) / RL_C(120.0) +
                         z * (RL_C(-1.0) / RL_C(5040.0) + z * (RL_C(1.0) / RL_C(362880.0)))));
  *c = RL_C(1.0) +
       z * (RL_C(-0.5) + z * (RL_C(1.0) / RL_C(24.0) +
                              z * (RL_C(-1.0) / RL_C(720.0) +
                                   z * (RL_C(1.0) / RL_C(40320.0)))));
}

static void sin_cos(rl_real x, rl_real* s, rl_real* c) {
  /* x = n pi/2 + r, |r| <= pi/4, for |x| <= 3.9 (the callers: a wrapped yaw,
   * angles within tilt_max_law); pi/2 = P1 + P2 with n P1 exact for |n| <= 2.
   * Beyond (a float wrap_pi of a yaw of ~1e8 rad and more leaves up to
   * tens of rad), newlib's sinf and cosf, which the healthy law links anyway. */
  const rl_real P1 = RL_C(1.57079637050628662109375), P2 = RL_C(-4.37113900018624283e-8);
  int n;
  rl_real sr, cr;
  if (x <= RL_C(0.785398163397448310) && x >= RL_C(-0.785398163397448310)) {
    sin_cos_kernel(x, s, c); /* n = 0: most tilts */
    return;
  }
  if (!(x <= RL_C(3.9) && x >= RL_C(-3.9))) {
    *s = sinf(x);
    *c = cosf(x);
    return;
  }
  n = (int)(x * RL_C(0.636619772367581343) + (x > RL_C(0.0) ? RL_C(0.5) : RL_C(-0.5)));
  sin_cos_kernel((x - (rl_real)n * P1) - (rl_real)n * P2, &sr, &cr);
  switch (n & 3) {
    case 0: *s = sr; *c = cr; break;
    case 1: *s = cr; *c = -sr; break;
    case 2: *s = -sr; *c = -cr; break;
    default: *s = -cr; *c = sr; break;
  }
}

/* atan(y / x) for x > 0: |y / x| <= 1 (else pi/2 - atan(x / |y|)), then
 * atan t = pi/6 + atan((sqrt3 t - 1) / (t + sqrt3)) above 2 - sqrt3, so
 * that the series runs on |u| <= 0.268 (to u^11: the next term 2.8e-9). */
static rl_real atan_ratio(rl_real y, rl_real x) {
  const rl_real sqrt3 = RL_C(1.73205080756887729), pi_6 = RL_C(0.523598775598298873),
                pi_2 = RL_C(1.57079632679489662);
  const rl_real ay = y < RL_C(0.0) ? -y : y;
  const int flip = ay > x;
  rl_real t = flip ? x / ay : ay / x, base = RL_C(0.0), w, a;
  if (t > RL_C(0.267949192431122706)) {
    t = (sqrt3 * t - RL_C(1.0)) / (t + sqrt3);
    base = pi_6;
  }
  w = t * t;
  a = base + t + t * w * (RL_C(-1.0) / RL_C(3.0) +
                          w * (RL_C(1.0) / RL_C(5.0) +
                               w * (RL_C(-1.0) / RL_C(7.0) +
                                    w * (RL_C(1.0) / RL_C(9.0) +
                                         w * (RL_C(-1.0) / RL_C(11.0))))));
  if (flip) a = pi_2 - a;
  return y < RL_C(0.0) ? -a : a;
}
#else
static void sin_cos(rl_real x, rl_real* s, rl_real* c) {
  *s = sin(x);
  *c = cos(x);
}
static rl_real atan_ratio(rl_real y, rl_real x) { return atan2(y, x); }
#endif

/* An angle moved into [-pi, pi] by whole turns.  Keeps the yaw error of the
 * healthy loop the short way round, and the argument of sin_cos small: a
 * spinning vehicle's unwrapped yaw grows by ~20 rad/s.  In float, the
 * product turns * 2 pi is itself rounded: beyond |a| ~ 1e6 rad the result
 * may leave [-pi, pi] (by up to tens of rad at 6e8), which sin_cos hands to
 * newlib's routines. */
static rl_real wrap_pi(rl_real a) {
  const rl_real pi = RL_C(3.14159265358979323846), two_pi = RL_C(6.28318530717958647692);
  if (a >= -pi && a <= pi) return a;
  {
    /* |a| < RL_YAW_MAX (rl_step refuses more): the turns fit a long */
    const long turns = (long)(a * (RL_C(1.0) / two_pi) + (a > RL_C(0.0) ? RL_C(0.5) : RL_C(-0.5)));
    a -= (rl_real)turns * two_pi;
  }
  return a > pi ? a - two_pi : (a < -pi ? a + two_pi : a);
}

/* Speed-limited PID acceleration of one axis: kd (clamp(pv e + v_ff, +-vmax) - v) + ki i.
 * Without the limit (vmax = 0, or |pv e + v_ff| <= vmax) and feedforward this is
 * kp e - kd v + ki i; a feedforward v_ff holds e = 0 on a trajectory moving at v_ff.
 * *sig: what the integrator i integrates: the position error e, or, while the
 * speed limit holds, the speed error in position units (v_ref - v) / pv, so
 * that a thrust or drag bias is still trimmed out during a long limited
 * climb or descent (ipv = 1 / pv). */
static rl_real axis_accel(rl_real e, rl_real v, rl_real v_ff, rl_real integral, rl_real pv, rl_real ipv,
                          rl_real kd, rl_real ki, rl_real vmax, rl_real* sig) {
  rl_real v_ref = pv * e + v_ff;
  *sig = e;
  if (vmax > RL_C(0.0) && RL_FABS(v_ref) > vmax) {
    v_ref = v_ref > RL_C(0.0) ? vmax : -vmax;
    *sig = (v_ref - v) * ipv;
  }
  return kd * (v_ref - v) + ki * integral;
}

/* out = C x + D in (row-major, p x n and p x m) */
static void lti_output(int n, int m, int p, const rl_real* C, const rl_real* D, const rl_real* x,
                       const rl_real* in, rl_real* out) {
  int i, k;
  for (i = 0; i < p; ++i) {
    rl_real acc = RL_C(0.0);
    for (k = 0; k < n; ++k) acc += C[i * n + k] * x[k];
    for (k = 0; k < m; ++k) acc += D[i * m + k] * in[k];
    out[i] = acc;
  }
}

/* x <- A x + B in */
static void lti_update(int n, int m, const rl_real* A, const rl_real* B, rl_real* x,
                       const rl_real* in) {
  rl_real xn[RL_NK_MAX > RL_NW1_MAX ? RL_NK_MAX : RL_NW1_MAX];
  int i, k;
  for (i = 0; i < n; ++i) {
    rl_real acc = RL_C(0.0);
    for (k = 0; k < n; ++k) acc += A[i * n + k] * x[k];
    for (k = 0; k < m; ++k) acc += B[i * m + k] * in[k];
    xn[i] = acc;
  }
  for (i = 0; i < n; ++i) x[i] = xn[i];
}

/* out[i] = row i of a sparse block times vec, for `nrows` rows from `row`
 * (compressed rows, see rl_inner_design): row i has row[i+1] - row[i]
 * entries, and `e` points at the first entry of the first row wanted. */
static void sparse_rows(const int* row, int nrows, const rl_entry* e, const rl_real* vec,
                        rl_real* out) {
  for (; nrows > 0; --nrows, ++row) {
    const rl_entry* const end = e + (row[1] - row[0]);
    rl_real acc = RL_C(0.0);
    if (e < end) do /* (a rotated loop: fewer instructions per entry at -Os) */
        acc += e->val * vec[e->col];
      while (++e < end);
    *out++ = acc;
  }
}

/* z = M^-1 r for 3x3 M (column-major, as the generated beta), by cofactors;
 * 1 (z untouched) if M is singular. */
static int solve3(const rl_real* M, const rl_real* r, rl_real* z) {
  /* M = [a b c; d e f; g h k] */
  const rl_real a = M[0], b = M[3], c = M[6], d = M[1], e = M[4], f = M[7], g = M[2], h = M[5],
                k = M[8];
  const rl_real A = e * k - f * h, B = f * g - d * k, C = d * h - e * g;
  const rl_real det = a * A + b * B + c * C;
  rl_real inv;
  if (det == RL_C(0.0) || !isfinite(det)) return 1;
  inv = RL_C(1.0) / det;
  z[0] = (A * r[0] + (c * h - b * k) * r[1] + (b * f - c * e) * r[2]) * inv;
  z[1] = (B * r[0] + (a * k - c * g) * r[1] + (c * d - a * f) * r[2]) * inv;
  z[2] = (C * r[0] + (b * g - a * h) * r[1] + (a * e - b * d) * r[2]) * inv;
  return 0;
}

/* The controller's model of its actuators over one sample: first-order lag
 * (motor_lag), rate limit, saturation, the handed-over rotor at 0 (failed:
 * 1..4, or 0).  The model stays within [f_min, f_max] without a clamp of its
 * own: it moves from f (within) toward the saturated command (within) by at
 * most the difference (motor_lag <= 1), up to the rounding of one step (a
 * learned ceiling f_hi below f_max: from above it moves down to it). */
static void actuator_model(const rl_design* d, int failed, const rl_real* f_cmd,
                           const rl_real* f, rl_real* f_next, rl_real h, rl_real f_hi) {
  int i;
  const rl_real step_max = d->rate_limit * h;
  for (i = 0; i < 4; ++i) {
    rl_real target = clamp(f_cmd[i], d->f_min, f_hi); /* f_hi: f_max, or the learned ceiling */
    rl_real step = clamp(d->motor_lag * (target - f[i]), -step_max, step_max);
    f_next[i] = (i == failed - 1) ? RL_C(0.0) : f[i] + step;
  }
}

/* The working pair of failure case `rotor` (the other axis's rotors, whose
 * difference is the torque about the lost axis, Eq. 4): indices a and a + 2,
 * a = 0 (rotors 1 and 3) for rotor 2 or 4, a = 1 (rotors 2 and 4) for rotor
 * 1 or 3. */
static int pair_first(int rotor) { return (rotor == 2 || rotor == 4) ? 0 : 1; }

/* The reduced inputs u of failure case `rotor` from four thrusts (Eq. 4). */
static void inputs_from_thrusts(int rotor, const rl_real* p, const rl_real* f, rl_real* u) {
  const rl_real l = p[4], dd = p[5];
  u[0] = f[0] + f[1] + f[2] + f[3];
  u[1] = (rotor == 2 || rotor == 4) ? l * (f[2] - f[0]) : l * (f[3] - f[1]);
  u[2] = dd * (f[0] - f[1] + f[2] - f[3]);
}

/* The reflected frame (rl_design.pitch_frame).  The reflection M: (x, y, z)
 * -> (-y, -x, z) across the line y = -x, applied to the Earth and body frames
 * alike, maps the vehicle onto itself with rotors 1 <-> 2 and 3 <-> 4
 * exchanged and, being improper, every propeller's spin onto the opposite
 * one, which is how the real rotors spin: a vehicle that lost rotor 2 (4) is,
 * seen in the reflected frame, exactly one that lost rotor 1 (3), and the
 * loops of rotor 1 (3) fly it.  Why: the laws track the ZYX angles (phi,
 * theta), and the lost axis is theta, the middle angle, for rotors 1 and 3
 * but phi for rotors 2 and 4 (docs/robustness.md: flights that lose rotor 2
 * with a slow motor fail where the mirror-image rotor-1 flights do not).
 *
 * The attitude there is M R M = Rz(-psi_zxy) Ry(b) Rx(a) for the vehicle's
 * Z-X-Y angles R = Rz(psi_zxy) Rx(a) Ry(b), so its ZYX angles are
 *   phi' = b = atan2(sin theta, cos theta cos phi),
 *   theta' = a = asin(cos theta sin phi)                     (R32 = cos theta sin phi)
 * and the yaw psi' = atan2(R12, R22) (needed by the outer loop only: its sine
 * and cosine are (R12, R22) / cos theta').  The body rates, a pseudovector,
 * become -M (p, q, r) = (q, p, -r); positions and velocities M x. */
typedef struct {
  rl_real x[12];   /* the measurement, reflected (the yaw x[2] and rates x[3], x[4] left out) */
  rl_real hold[3]; /* the position set point, reflected */
  rl_real trig[4]; /* sin phi', cos phi', sin theta', cos theta' (the law's inputs) */
  rl_real measured[3]; /* sin phi, cos phi, sin theta of the measured attitude (for psi') */
} rl_reflected;

/* (phi', theta') of the reflected attitude from (phi, theta), and their sines
 * and cosines exactly from those of (phi, theta): with R33 = cos theta cos phi
 * and cos theta' = sqrt(sin^2 theta + R33^2) (no cancellation),
 *   sin theta' = R32 = cos theta sin phi,  sin phi' = sin theta / cos theta',
 *   cos phi' = R33 / cos theta'.
 * theta' = asin(R32) as atan2(R32, cos theta') (newlib's asin sets errno,
 * which links a kilobyte of reentrancy data into the firmware).  The map is
 * its own inverse.  trig: (sin phi', cos phi', sin theta', cos theta');
 * measured: (sin phi, cos phi, sin theta). */
static void reflect_attitude(rl_real phi, rl_real theta, rl_real* out, rl_real* trig, rl_real* measured) {
  rl_real sf, cf, st, ct, r33, ctr, inv;
  sin_cos(phi, &sf, &cf);
  sin_cos(theta, &st, &ct);
  r33 = ct * cf; /* > 0: |phi|, |theta| < pi / 2 */
  ctr = RL_SQRT(st * st + r33 * r33);
  inv = RL_C(1.0) / ctr;
  out[0] = atan_ratio(st, r33);
  out[1] = atan_ratio(ct * sf, ctr);
  trig[0] = st * inv;
  trig[1] = r33 * inv;
  trig[2] = ct * sf;
  trig[3] = ctr;
  measured[0] = sf;
  measured[1] = cf;
  measured[2] = st;
}

/* The attitude, reflected (every sample; the body rates go straight into
 * x_hat, the yaw psi' enters through its sine and cosine only). */
static void reflect_inner(const rl_real* x, rl_reflected* m) {
  reflect_attitude(x[0], x[1], m->x, m->trig, m->measured);
}

/* The spin, positions, velocities and the set point, reflected (outer-loop samples). */
static void reflect_outer(const rl_real* x, const rl_real* hold, rl_reflected* m) {
  m->x[5] = -x[5];
  m->x[6] = -x[7];
  m->x[7] = -x[6];
  m->x[8] = x[8];
  m->x[9] = -x[10];
  m->x[10] = -x[9];
  m->x[11] = x[11];
  m->hold[0] = -hold[1];
  m->hold[1] = -hold[0];
  m->hold[2] = hold[2];
}

/* Rotors 1 <-> 2 and 3 <-> 4 exchanged (the reflection's permutation). */
static void swap_pairs(rl_real* f) {
  rl_real t = f[0];
  f[0] = f[1];
  f[1] = t;
  t = f[2];
  f[2] = f[3];
  f[3] = t;
}

int rl_init_design(rl_controller* ctl, const rl_design* d, const rl_real position[3], rl_real yaw) {
  int i;
  if (ctl == 0 || d == 0 || position == 0) return RL_ERR_ARG;
  if (!(d->Ts > RL_C(0.0)) || d->outer_every < 1) return RL_ERR_ARG;
  /* the actuator model's preconditions (it stays within [f_min, f_max] by them) */
  if (!(d->f_min <= d->f_max) || !(d->rate_limit >= RL_C(0.0)) || !(d->motor_lag > RL_C(0.0)) ||
      !(d->motor_lag <= RL_C(1.0)))
    return RL_ERR_ARG;
  /* tilts: the law's limit below pi/2 (its cosines stay positive, as the
   * reflected frame's arctangents assume), the set points' within it */
  if (!(d->tilt_max_law > RL_C(0.0)) || !(d->tilt_max_law < RL_C(1.5)) ||
      !(d->tilt_ref_max < d->tilt_max_law) || !(d->tilt_ref_max_healthy < d->tilt_max_law))
    return RL_ERR_ARG;
  /* the schedule: 1..RL_NSCHED_MAX designs, a home among them, and each
   * threshold pair ordered (a move up cannot be undone by the same trim) */
  if (d->nsched < 1 || d->nsched > RL_NSCHED_MAX || d->sched_home < 0 || d->sched_home >= d->nsched)
    return RL_ERR_ARG;
  for (i = 0; i + 1 < d->nsched; ++i)
    if (!(d->sched_down[i + 1] < d->sched_up[i])) return RL_ERR_ARG;
  /* the washout: off, or a gain within (0, 1] */
  if (!(d->ref_washout >= RL_C(0.0)) ||
      (d->ref_washout > RL_C(0.0) && !(d->wash_k > RL_C(0.0) && d->wash_k <= RL_C(1.0))))
    return RL_ERR_ARG;
  /* the learned ceiling: off, or windows of at least one sample starting
   * within the first, a floor within [f_min, f_max], a leak that only
   * raises it, a low-pass gain within (0, 1] and a weight trusted after
   * at least one healthy sample */
  if (d->ceil_enable &&
      (d->ceil_block < 1 || d->ceil_start < 0 || d->ceil_start >= d->ceil_block ||
       !(d->ceil_span > RL_C(0.0)) || !(d->ceil_floor >= d->f_min) || !(d->ceil_floor <= d->f_max) ||
       !(d->ceil_leak >= RL_C(0.0)) || !(d->ceil_w_alpha > RL_C(0.0)) ||
       !(d->ceil_w_alpha <= RL_C(1.0)) || d->ceil_w_samples < 1 || !(d->ceil_check >= RL_C(0.0)) ||
       !(d->ceil_shortfall >= RL_C(0.0)) || !(d->ceil_steady >= RL_C(0.0))))
    return RL_ERR_ARG;
  /* the weight's trim: off, or on the ceiling's weight (it starts nothing without
   * a trim band and an integrating altitude loop, rl_report_failure) */
  if (d->weight_trim != 0 && (d->weight_trim != 1 || !d->ceil_enable)) return RL_ERR_ARG;
  for (i = 0; i < 4; ++i) {
    const rl_inner_design* in = &d->inner[i];
    if (d->det_enable && (d->det_window < 2 || d->det_window > RL_DET_N_MAX || d->det_persist < 1))
      return RL_ERR_ARG;
    if ((in->ny != 3 && in->ny != 5) || in->nw < 1 || in->nw > RL_NW_MAX || in->nks < 0 ||
        in->nks > RL_NK_MAX || in->nw1 < 0 || in->nw1 > RL_NW1_MAX || in->nw2 < 0 ||
        in->nw2 > RL_NW2_MAX)
      return RL_ERR_ARG;
  }
  memset(ctl, 0, sizeof *ctl);
  ctl->design = d;
  ctl->mode = RL_MODE_HEALTHY;
  for (i = 0; i < 3; ++i) ctl->hold[i] = position[i];
  ctl->yaw_hold = yaw;
  for (i = 0; i < 4; ++i) {
    /* hover on four rotors until told otherwise (rl_set_thrust_estimate) */
    ctl->f_est[i] = clamp(RL_C(0.25) * d->params[0] * d->params[1], d->f_min, d->f_max);
    ctl->f_cmd[i] = ctl->f_est[i];
  }
  ctl->ceil_f = d->f_max;
  ctl->ceil_w = d->params[0] * d->params[1];
  return 0;
}

int rl_set_target(rl_controller* ctl, const rl_real target[3]) {
  int i;
  if (ctl == 0 || target == 0) return RL_ERR_ARG;
  for (i = 0; i < 3; ++i)
    if (!isfinite(target[i])) return RL_ERR_NONFINITE;
  for (i = 0; i < 3; ++i) ctl->hold[i] = target[i];
  return 0;
}

int rl_set_feedforward(rl_controller* ctl, const rl_real vel[3], const rl_real accel[3]) {
  int i;
  if (ctl == 0 || vel == 0 || accel == 0 || ctl->mode != RL_MODE_HEALTHY) return RL_ERR_ARG;
  for (i = 0; i < 3; ++i)
    if (!isfinite(vel[i]) || !isfinite(accel[i])) return RL_ERR_NONFINITE;
  for (i = 0; i < 3; ++i) {
    ctl->vel_ff[i] = vel[i];
    ctl->acc_ff[i] = accel[i];
  }
  return 0;
}

int rl_set_attitude_reference(rl_controller* ctl, const rl_real ref[3]) {
  int i;
  if (ctl == 0 || ref == 0) return RL_ERR_ARG;
  /* references in the vehicle's own angles fly the failed rotor's own law:
   * not once its loops fly (and hold their states) in the reflected frame */
  if (ctl->mode == RL_MODE_FAULT_TOLERANT && ctl->law_rotor != ctl->failed) return RL_ERR_ARG;
  for (i = 0; i < 3; ++i)
    if (!isfinite(ref[i])) return RL_ERR_NONFINITE;
  for (i = 0; i < 3; ++i) ctl->att_ref[i] = ref[i];
  ctl->attitude_only = 1;
  return 0;
}

int rl_set_thrust_estimate(rl_controller* ctl, const rl_real f[4]) {
  int i;
  if (ctl == 0 || f == 0) return RL_ERR_ARG;
  for (i = 0; i < 4; ++i)
    if (!isfinite(f[i])) return RL_ERR_NONFINITE;
  for (i = 0; i < 4; ++i) {
    ctl->f_est[i] = (i == ctl->failed - 1) ? RL_C(0.0) : clamp(f[i], ctl->design->f_min,
                                                               ctl->design->f_max);
    ctl->f_cmd[i] = ctl->f_est[i];
  }
  return 0;
}

int rl_report_failure(rl_controller* ctl, int rotor) {
  const rl_design* d;
  rl_real g, lift;
  if (ctl == 0 || rotor < 1 || rotor > 4) return RL_ERR_ARG;
  if (ctl->mode == RL_MODE_FAULT_TOLERANT) return ctl->failed == rotor ? 0 : RL_ERR_ARG;
  d = ctl->design;
  g = d->params[1];
  ctl->mode = RL_MODE_FAULT_TOLERANT;
  ctl->failed = rotor;
  ctl->law_rotor = rotor;
  if (d->pitch_frame && !ctl->attitude_only && (rotor == 2 || rotor == 4)) {
    /* the reflection: 2 <-> 1, 4 <-> 3; ctl->ref is kept in the frame the
     * loops fly (the first fault-tolerant sample sets it anew) */
    rl_real trig[4], measured[3], r[2];
    ctl->law_rotor = rotor - 1;
    reflect_attitude(ctl->ref[0], ctl->ref[1], r, trig, measured);
    ctl->ref[0] = r[0];
    ctl->ref[1] = r[1];
    ctl->ref[2] = -ctl->ref[2];
  }
  ctl->samples_ft = 0;
  /* the ceiling (f_max since rl_init_design) is learned only after a
   * healthy flight long enough to have measured the weight.  Level flight,
   * Eq. 3: T = m (g + a) and W = m g, so W = T g / (g + a) with T and a
   * low-passed alike: the low-pass of vz's derivative is the derivative of
   * vz's low-pass, (vz - vz_lp) / tau, tau = Ts / alpha (a vehicle whose
   * altitude loop is still recovering from a mass error accelerates). */
  lift = g + (ctl->ceil_vz_last - ctl->ceil_vz_lp) * d->ceil_w_alpha / d->Ts;
  ctl->ceil_g_w = d->ceil_enable && ctl->samples >= d->ceil_w_samples && ctl->ceil_w > RL_C(0.0) &&
                          lift > RL_C(0.5) * g
                      ? lift / ctl->ceil_w
                      : RL_C(0.0);
  ctl->ceil_count = d->ceil_start;
  memset(ctl->vel_ff, 0, sizeof ctl->vel_ff);
  memset(ctl->acc_ff, 0, sizeof ctl->acc_ff);
  /* the fault-tolerant loops start from rest.  Ks's and W1's states (ks_x,
   * w1_x) are written by the fault-tolerant step alone, which a controller
   * enters once, from rl_init_design's zeroed controller: they are at rest
   * here without a clear (two memset calls, 128 instructions of the
   * declaring call on the Cortex-M4; tests/test_controller_contracts.py checks
   * them at the hand-over) */
  memset(ctl->oi, 0, sizeof ctl->oi);
  ctl->r_cmd_set = 0;
  memset(ctl->xw2, 0, sizeof ctl->xw2);
  ctl->sched = d->sched_home;
  if (d->weight_trim && ctl->ceil_g_w > RL_C(0.0) && d->ki_z > RL_C(0.0) && d->trim_band > RL_C(0.0)) {
    /* the hover trim from the weight the healthy flight measured, W = g /
     * ceil_g_w: the hover spin is rho r_bar with rho = (m d / k_r) / the
     * model's, whose weight factor W / (m g) is known before the spin-up.
     * Only a lighter vehicle's: the model's r_bar asks it for more thrust
     * than it weighs, and the spin-up throws it up and sideways; a heavier
     * one's pair needs its thrust for the spin-up's torque first (taken
     * both ways, docs/robustness.md measured it losing heavy vehicles).
     * The schedule follows the trim from the first sample that checks it
     * (the second fault-tolerant one). */
    const rl_real trim = (RL_C(1.0) / (ctl->ceil_g_w * d->params[0]) - RL_C(1.0)) * g;
    if (trim < RL_C(0.0)) ctl->oi[2] = clamp(trim, -d->trim_band * g, RL_C(0.0)) / d->ki_z;
  }
  ctl->f_est[rotor - 1] = RL_C(0.0);
  ctl->f_cmd[rotor - 1] = RL_C(0.0); /* the safe command, too, leaves the stopped rotor at 0 */
  return 0;
}

/* The healthy command's saturation by priority, PX4's mixer order: the
 * collective and the two tilt torques first, yaw last.  The yaw pattern
 * yp (1, -1, 1, -1), yp = (f1 - f2 + f3 - f4) / 4, is orthogonal to the
 * collective (1, 1, 1, 1) and to the tilt patterns f1 - f3 and f2 - f4, so
 * removing it leaves those three as they were.  It is scaled to the headroom
 * the rest leaves (none while the rest saturates).  Then all four rotors
 * move together, so that the tilt torques are kept and the collective gives
 * way: up until the lowest command reaches f_min (whatever the highest: a
 * rotor then past f_max clips; a stopped rotor's partner cut to f_min is
 * what holds the lost axis before the hand-over), or, with only the high
 * side out, down as far as the low side allows.  A command within range is
 * returned unchanged (one that is not finite comes back NaN or unchanged:
 * rl_step refuses it). */
static void mix_priority(const rl_design* d, rl_real* f) {
  static const rl_real sign[4] = {RL_C(1.0), RL_C(-1.0), RL_C(1.0), RL_C(-1.0)};
  const rl_real yp = RL_C(0.25) * (f[0] - f[1] + f[2] - f[3]);
  rl_real a[4], s = RL_C(1.0), lo, hi, shift = RL_C(0.0);
  int i;
  if (f[0] >= d->f_min && f[0] <= d->f_max && f[1] >= d->f_min && f[1] <= d->f_max &&
      f[2] >= d->f_min && f[2] <= d->f_max && f[3] >= d->f_min && f[3] <= d->f_max)
    return;
  for (i = 0; i < 4; ++i) {
    const rl_real b = yp * sign[i]; /* this rotor's share of the yaw pattern */
    a[i] = f[i] - b;
    if (a[i] < d->f_min || a[i] > d->f_max) {
      s = RL_C(0.0);
    } else if (a[i] + b > d->f_max) { /* then b > 0: the ratio lies in [0, 1] */
      const rl_real r = (d->f_max - a[i]) / b;
      if (r < s) s = r;
    } else if (a[i] + b < d->f_min) { /* then b < 0 */
      const rl_real r = (d->f_min - a[i]) / b;
      if (r < s) s = r;
    }
  }
  if (s == RL_C(1.0)) return; /* a NaN (or a ratio rounded to 1: rl_step clips the ulp) */
  for (i = 0; i < 4; ++i) f[i] = a[i] + s * yp * sign[i];
  lo = hi = f[0];
  for (i = 1; i < 4; ++i) {
    if (f[i] < lo) lo = f[i];
    if (f[i] > hi) hi = f[i];
  }
  if (lo < d->f_min) { /* the low side first: a rotor past f_max then clips */
    shift = d->f_min - lo;
  } else if (hi > d->f_max) {
    shift = d->f_max - hi;
    if (shift < d->f_min - lo) shift = d->f_min - lo;
  }
  for (i = 0; i < 4; ++i) f[i] += shift;
}

/* Healthy quadrotor: position PD(+I) -> small-angle attitude set points, and
 * the derived feedback linearization of (phi, theta, psi, z). */
static void healthy_step(rl_controller* ctl, const rl_real* x, rl_real* f_cmd) {
  const rl_design* d = ctl->design;
  rl_real y[4], dy[4], w[4], e[3], ax, ay, sp, cp;
  const rl_real lim = d->tilt_ref_max_healthy;
  rl_real sx, sy, sz;
  int i;
  sin_cos(wrap_pi(x[2]), &sp, &cp);
  rl_nominal_outputs_eval(x, d->k, y, dy);
  for (i = 0; i < 3; ++i) e[i] = ctl->hold[i] - x[6 + i];
  ax = axis_accel(e[0], x[9], ctl->vel_ff[0], ctl->hi[0], d->pv_pos, d->ipv_pos, d->kd_pos, d->ki_pos,
                  d->v_max_xy, &sx) + ctl->acc_ff[0];
  ay = axis_accel(e[1], x[10], ctl->vel_ff[1], ctl->hi[1], d->pv_pos, d->ipv_pos, d->kd_pos, d->ki_pos,
                  d->v_max_xy, &sy) + ctl->acc_ff[1];
  ctl->ref[0] = clamp((sp * ax - cp * ay) * d->inv_g, -lim, lim);
  ctl->ref[1] = clamp((cp * ax + sp * ay) * d->inv_g, -lim, lim);
  ctl->ref[2] = RL_C(0.0);
  {
    /* attitude gains: gentle in normal flight (motor lag leaves them stable),
     * stiff while the attitude departs fast from its set point (a stopped
     * rotor before the hand-over: the faster the partner rotor is cut, the
     * less the lost axis spins up) */
    const rl_real rate = RL_FABS(x[3]) > RL_FABS(x[4]) ? RL_FABS(x[3]) : RL_FABS(x[4]);
    const rl_real rb = d->att_boost_rate;
    rl_real kp = d->kp_att, kd = d->kd_att;
    if (rb > RL_C(0.0)) {
      int engage;
      if (d->att_boost_departing) /* moving away from the set point, not towards it */
        engage = (RL_FABS(dy[0]) > rb && dy[0] * (y[0] - ctl->ref[0]) > RL_C(0.0)) ||
                 (RL_FABS(dy[1]) > rb && dy[1] * (y[1] - ctl->ref[1]) > RL_C(0.0));
      else
        engage = rate > rb;
      if (engage) ctl->att_boost = 1;
      else if (rate < RL_C(0.5) * rb) ctl->att_boost = 0;
      if (ctl->att_boost) {
        kp = d->kp_att_boost;
        kd = d->kd_att_boost;
      }
    }
    w[0] = -kp * (y[0] - ctl->ref[0]) - kd * dy[0];
    w[1] = -kp * (y[1] - ctl->ref[1]) - kd * dy[1];
  }
  /* yaw authority is small (tau_r = d (f1 - f2 + f3 - f4)): a slow yaw loop */
  w[2] = -d->kp_yaw * wrap_pi(y[2] - ctl->yaw_hold) - d->kd_yaw * dy[2];
  /* climbs and descents have their own limits (a speed command upwards: the climb's) */
  w[3] = axis_accel(e[2], dy[3], ctl->vel_ff[2], ctl->hi[2], d->pv_alt, d->ipv_alt, d->kd_alt, d->ki_alt,
                    d->pv_alt * e[2] + ctl->vel_ff[2] > RL_C(0.0) ? d->v_up_healthy : d->v_down_healthy,
                    &sz) + ctl->acc_ff[2];
  rl_nominal_law_eval(x, w, d->k, f_cmd);
  if (d->mixer_priority) mix_priority(d, f_cmd);
  /* integrate only while no set point saturates */
  if (RL_FABS(ctl->ref[0]) < lim && RL_FABS(ctl->ref[1]) < lim) {
    ctl->hi[0] += d->Ts * sx;
    ctl->hi[1] += d->Ts * sy;
  }
  ctl->hi[2] += d->Ts * sz;
}

/* Outer loop (Sec. III.C.2): PID on the Earth-frame accelerations of Eqs.
 * (32a-b) and (30f), rotated by the measured yaw (Eq. 31), inverted through
 * Eq. (29b).  Sets ctl->ref = (phi_d, theta_d, r_d); h: its period (s);
 * x, hold and the yaw's (sp, cp) = (sin psi, cos psi) in the frame the loops fly. */
static void outer_references(rl_controller* ctl, const rl_real* x, const rl_real* hold, rl_real sp,
                             rl_real cp, rl_real r_bar, rl_real h) {
  const rl_design* d = ctl->design;
  const rl_real g = d->params[1];
  rl_real e[3], a[3], ut3, u1, u2;
  const rl_real lim = d->tilt_ref_max;
  rl_real sx, sy, sz;
  int i, sat_xy, sat_z;
  for (i = 0; i < 3; ++i) e[i] = hold[i] - x[6 + i];
  a[0] = axis_accel(e[0], x[9], RL_C(0.0), ctl->oi[0], d->pv_xy, d->ipv_xy, d->kd_xy, d->ki_xy, d->v_max_xy,
                    &sx) + d->kt_over_m * x[9];
  a[1] = axis_accel(e[1], x[10], RL_C(0.0), ctl->oi[1], d->pv_xy, d->ipv_xy, d->kd_xy, d->ki_xy, d->v_max_xy,
                    &sy) + d->kt_over_m * x[10];
  {
    /* far above the target the descent may be faster than v_max_z: as fast
     * as a braking of descent_accel can still stop, sqrt(2 a |e|) (a spin-up
     * throws the vehicle up by tens of metres; thrust, and with it the spin,
     * brakes only slowly) */
    rl_real vz_max = d->v_max_z;
    if (d->descent_accel > RL_C(0.0) && e[2] < RL_C(0.0) && vz_max > RL_C(0.0)) {
      const rl_real v_brake = RL_SQRT(RL_C(2.0) * d->descent_accel * -e[2]);
      if (v_brake > vz_max) vz_max = v_brake;
    }
    a[2] = axis_accel(e[2], x[11], RL_C(0.0), RL_C(0.0), d->pv_z, d->ipv_z, d->kd_z, RL_C(0.0), vz_max, &sz) +
           d->kt_over_m * x[11];
  }
  /* Eq. 30f: u~3 = a_z + g; Eq. 29b: u~3 = kr r_d / (d m).  The transient
   * part stays within +-spin_band g; the integral acts outside that band as
   * the trim of the hover spin, which a mass or k_r / d error moves away from
   * the model's r_bar (bounded to the trim band) */
  if (d->trim_band <= RL_C(0.0)) {
    /* the design before the robustness campaigns: the integral inside the band */
    const rl_real all = a[2] + d->ki_z * ctl->oi[2] + g;
    ut3 = clamp(all, (RL_C(1.0) - d->spin_band) * g, (RL_C(1.0) + d->spin_band) * g);
    if (ut3 > d->lift_max) ut3 = d->lift_max;
    sat_z = ut3 != all;
  } else {
    const rl_real trim = clamp(d->ki_z * ctl->oi[2], -d->trim_band * g, d->trim_band * g);
    const rl_real pd = clamp(a[2], -d->spin_band * g, d->spin_band * g);
    sat_z = pd != a[2];
    /* the transient part at the band's top while the integrand asks for more
     * lift (below the target, or sinking faster than the descent's limit): a
     * heavy vehicle, whose hover spin is past the band, needs the trim to rise */
    if (d->trim_rise && sat_z && a[2] > RL_C(0.0) && sz > RL_C(0.0)) sat_z = 0;
    ut3 = pd + g + trim;
    if (ut3 > d->lift_max) {
      ut3 = d->lift_max;
      sat_z = 1;
    }
    if (ut3 < RL_C(0.1) * g) ut3 = RL_C(0.1) * g;
  }
  /* Eq. 31: (u~1, u~2) = R(psi)^T (uu1, uu2), (sp, cp) = (sin psi, cos psi) */
  u1 = (sp * a[0] - cp * a[1]) / ut3;
  u2 = (cp * a[0] + sp * a[1]) / ut3;
  if (d->ref_washout > RL_C(0.0)) {
    /* the washout in the spinning frame (docs/robustness.md, "A washout in the
     * spinning frame"): one torque axis cannot hold an arbitrary tilt fixed
     * in this frame, and a set point fixed in it can lock the vehicle into an
     * orbit that turns with the spin.  A set point fixed on Earth turns here at the
     * spin, far above the corner, and passes.  Backward Euler, from the first
     * fault-tolerant sample on (no step at the hand-over). */
    if (ctl->samples_ft == 0) {
      ctl->wash_out[0] = u1;
      ctl->wash_out[1] = u2;
    } else {
      ctl->wash_out[0] = d->wash_k * (ctl->wash_out[0] + u1 - ctl->wash_in[0]);
      ctl->wash_out[1] = d->wash_k * (ctl->wash_out[1] + u2 - ctl->wash_in[1]);
    }
    ctl->wash_in[0] = u1;
    ctl->wash_in[1] = u2;
    u1 = ctl->wash_out[0];
    u2 = ctl->wash_out[1];
  }
  /* Eq. 29b: phi_d = u~1 / u~3, theta_d = u~2 / u~3 (bounded) */
  ctl->ref[0] = clamp(u1, -lim, lim);
  ctl->ref[1] = clamp(u2, -lim, lim);
  ctl->ref[2] = (r_bar > RL_C(0.0) ? ut3 : -ut3) * d->md_over_kr;
  if (d->spin_slew > RL_C(0.0) && ctl->r_cmd_set < 2) {
    /* soften the braking of an over-fast spin at the hand-over: thrust is
     * what brakes it (tau_r = d u_f), so a spin set point that steps below
     * the measured spin cuts the thrust and drops the vehicle.  From the
     * measured spin the set point slews at spin_slew down to the outer
     * loop's; once it has met it (at once when spinning up) it follows it. */
    const rl_real step = d->spin_slew * h;
    if (!ctl->r_cmd_set) {
      ctl->r_cmd = x[5];
      ctl->r_cmd_set = 1;
    }
    if (RL_FABS(ctl->ref[2]) >= RL_FABS(ctl->r_cmd) || ctl->ref[2] * ctl->r_cmd <= RL_C(0.0)) {
      ctl->r_cmd_set = 2;
    } else {
      /* while the altitude loop asks for more lift the spin is held, not
       * braked (a heavy vehicle's hover spin can be the one it has) */
      if (d->spin_hold && a[2] > RL_C(0.0)) ctl->r_cmd = x[5];
      else ctl->r_cmd -= ctl->r_cmd > RL_C(0.0) ? step : -step;
      ctl->ref[2] = ctl->r_cmd;
    }
  }
  /* conditional integration: no windup while a set point saturates, nor
   * (int_zone_xy) while far from the target: the integral trims what the
   * model misses near the set point; integrated over the tens of metres of
   * a failure's sideways excursion it overshoots the return and leaves a
   * slow tail */
  sat_xy = RL_FABS(u1) >= lim || RL_FABS(u2) >= lim;
  if (d->int_zone_xy > RL_C(0.0) &&
      (RL_FABS(e[0]) > d->int_zone_xy || RL_FABS(e[1]) > d->int_zone_xy))
    sat_xy = 1;
  if (!sat_xy) {
    ctl->oi[0] += h * sx;
    ctl->oi[1] += h * sy;
  }
  if (!sat_z) {
    /* the trim stops at its band (no windup beyond it) */
    const rl_real next = ctl->oi[2] + h * sz;
    if (d->trim_band <= RL_C(0.0) || RL_FABS(d->ki_z * next) <= d->trim_band * g ||
        RL_FABS(next) < RL_FABS(ctl->oi[2]))
      ctl->oi[2] = next;
  }
}

/* Gain scheduling on the hover spin (docs/robustness.md): the outer loop's
 * trim of u~3 settles at (rho - 1) g, where rho is the vehicle's hover spin
 * over the model's r_bar (Eq. 29b: the spin that holds the weight).  Past a
 * threshold the neighbouring design takes over, Ks's state mapped into its
 * coordinates (the designs' observer states estimate the same state of the
 * shaped model). */
static void schedule(rl_controller* ctl, const rl_inner_design* in) {
  const rl_design* d = ctl->design;
  const int k = ctl->sched, rows = in->nks + 1;
  const rl_real rho = RL_C(1.0) + d->ki_z * ctl->oi[2] * d->inv_g;
  const int* row;
  rl_real x[RL_NK_MAX];
  int i, m;
  if (k + 1 < d->nsched && rho > d->sched_up[k]) {
    m = 2 * k;
    ctl->sched = k + 1;
  } else if (k > 0 && rho < d->sched_down[k]) {
    m = 2 * k - 1;
    ctl->sched = k - 1;
  } else {
    return;
  }
  row = in->map_row + m * rows;
  sparse_rows(row, in->nks, in->map + row[0], ctl->ks_x, x);
  for (i = 0; i < in->nks; ++i) ctl->ks_x[i] = x[i];
}

/* One fault-tolerant sample: outer loop, inner loop, robust law, allocation,
 * and the Hanus update from the predicted realized input. */
/* The working pair's thrust ceiling (rl_design.ceil_*), at the first sample
 * of each window of N = ceil_block fault-tolerant samples, in the loops'
 * frame (the working pair rotors 2 and 4, or 1 and 3 for rotor 2 or 4's
 * own loops), with the thrust model f_est of
 * the sample that just ended, the measured vertical speed vz and
 * c = cos(phi) cos(theta).
 *
 * Over the window, Eq. 3's vertical line with the mass from the weight W
 * the healthy flight carried (m = W / g) predicts the change
 *   dvz = N Ts (g / W (T c)_mean - g),  T = f1 + f2 + f3 + f4,
 * (T c)_mean from the window's two ends (the translational drag k_t vz / m,
 * 0.012 m/s^2 at 1 m/s on the paper's vehicle, is left out); the measured
 * change falls short by a total thrust s = (dvz - (vz - vz0)) W / (g N Ts
 * c_mean).  Judged only when the pair's model sat steady and high at both
 * ends (a ramp's motor lag, which the model knows only to its own time
 * constant, would look like a shortfall): with the higher rotor h and the
 * difference D, both rotors past the ceiling (D < s) put it at
 * h - (s + D) / 2, the higher alone at h - s.  Otherwise the ceiling
 * creeps back up towards f_max.  Two ends, no sum over the window: the
 * other samples pay only the countdown (the Cortex-M4's budget). */
static void ceiling_update(rl_controller* ctl, rl_real vz, rl_real c) {
  const rl_design* d = ctl->design;
  const rl_real* f = ctl->f_est;
  /* the working pair: 2 and 4, or 1 and 3 when rotor 2 or 4's own loops
   * fly (no reflection) */
  const int a = pair_first(ctl->law_rotor), b = a + 2;
  const rl_real tc = (f[0] + f[1] + f[2] + f[3]) * c;
  if (ctl->ceil_started) {
    const rl_real g = d->params[1];
    const rl_real dm = RL_FABS(f[b] - f[a]), hm = f[b] > f[a] ? f[b] : f[a];
    const rl_real pred = d->ceil_span * (ctl->ceil_g_w * RL_C(0.5) * (ctl->ceil_tc0 + tc) - g);
    const rl_real s = (pred - (vz - ctl->ceil_vz0)) /
                      (ctl->ceil_g_w * d->ceil_span * RL_C(0.5) * (ctl->ceil_c0 + c));
    const int steady = RL_FABS(f[a] - ctl->ceil_pair[0]) < d->ceil_steady &&
                       RL_FABS(f[b] - ctl->ceil_pair[1]) < d->ceil_steady;
    if (steady && hm > d->ceil_check && s > d->ceil_shortfall && ctl->ceil_c0 + c > RL_C(1.0)) {
      rl_real est = dm < s ? hm - RL_C(0.5) * (s + dm) : hm - s;
      if (est < d->ceil_floor) est = d->ceil_floor;
      if (est < ctl->ceil_f) ctl->ceil_f = est;
    } else {
      ctl->ceil_f += d->ceil_leak;
      if (ctl->ceil_f > d->f_max) ctl->ceil_f = d->f_max;
    }
  }
  ctl->ceil_started = 1;
  ctl->ceil_vz0 = vz;
  ctl->ceil_tc0 = tc;
  ctl->ceil_c0 = c;
  ctl->ceil_pair[0] = f[a];
  ctl->ceil_pair[1] = f[b];
}

static int fault_tolerant_step(rl_controller* ctl, const rl_real* meas, rl_real* f_cmd) {
  const rl_design* d = ctl->design;
  const int j = ctl->law_rotor;
  const int reflected = j != ctl->failed;
  const rl_inner_design* in = &d->inner[j - 1];
  rl_reflected m;
  const rl_real* x = meas;
  const rl_real* hold = ctl->hold;
  rl_real r_bar;
  const rl_real* k_law;
  const int* ks_row;
  rl_real xh[9], y[RL_NY_MAX], yref[RL_NY_MAX], zw[RL_NY_MAX], *z; /* x_hat, then its trig */
  rl_real w[RL_NW_MAX], alpha[3], beta[9], u[3], u_real[3];
  rl_real dv[3], v_real[3];
  int i, s, ceil_slot = 0;
  if (reflected) {
    reflect_inner(meas, &m);
    /* the law flies at (phi', theta'): |theta'| <= |phi| always, but |phi'|
     * may pass tilt_max_law within the measured box (up to 1.556 rad) */
    if (RL_FABS(m.x[0]) > d->tilt_max_law) {
      ctl->ceil_started = 0; /* a refused sample breaks the ceiling's window */
      return RL_ERR_SINGULAR;
    }
    x = m.x;
    hold = m.hold;
    swap_pairs(ctl->f_est); /* the actuator model in the reflected rotors' order */
  }
  /* the ceiling's window: its first sample, off the outer ones (ceil_start;
   * counted on the samples that run, as samples_ft is) */
  if (ctl->ceil_g_w > RL_C(0.0) && ctl->ceil_count-- == 0) {
    ceil_slot = 1;
    ctl->ceil_count = d->ceil_block - 1;
  }
  if (ctl->attitude_only) {
    for (i = 0; i < 3; ++i) ctl->ref[i] = ctl->att_ref[i];
  } else if (ctl->samples_ft % d->outer_every == 0) {
    rl_real sp, cp;
    sin_cos(wrap_pi(meas[2]), &sp, &cp);
    if (reflected) {
      reflect_outer(meas, ctl->hold, &m);
      /* (sin psi', cos psi') = (R12, R22) / cos theta' */
      const rl_real sf = m.measured[0], cf = m.measured[1], st = m.measured[2];
      const rl_real r12 = cp * st * sf - sp * cf, r22 = sp * st * sf + cp * cf;
      const rl_real inv = RL_C(1.0) / m.trig[3];
      sp = r12 * inv;
      cp = r22 * inv;
    }
    outer_references(ctl, x, hold, sp, cp, in->r_bar, d->Ts * (rl_real)d->outer_every);
    /* an outer loop at the full rate (below 150 Hz): every sample is an outer one */
    if (d->outer_every == 1 && d->nsched > 1) schedule(ctl, in);
  } else if (d->nsched > 1 && !ceil_slot) {
    schedule(ctl, in); /* between outer samples: the two never share one, nor with the ceiling */
  }
  r_bar = in->sched_r_bar[ctl->sched];
  k_law = d->k_sched + ctl->sched * RL_LAW_NK;
  ks_row = in->ks_row + ctl->sched * (in->nks + in->nw + 1);
  xh[0] = x[0];
  xh[1] = x[1];
  if (reflected) {
    /* the body rates, a pseudovector: -M (p, q, r) = (q, p, -r) */
    xh[2] = meas[4];
    xh[3] = meas[3];
    xh[4] = -meas[5] - r_bar;
    for (i = 0; i < 4; ++i) xh[5 + i] = m.trig[i];
  } else {
    xh[2] = meas[3];
    xh[3] = meas[4];
    xh[4] = meas[5] - r_bar;
    sin_cos(meas[0], &xh[5], &xh[6]);
    sin_cos(meas[1], &xh[7], &xh[8]);
  }
  if (ceil_slot) ceiling_update(ctl, meas[11], xh[6] * xh[8]); /* cos(phi) cos(theta) = R33, either frame */
  if (in->ny == 5) {
    /* state feedback: an Earth-fixed tilt spins with p = q = 0 */
    for (i = 0; i < 5; ++i) y[i] = xh[i];
    yref[0] = ctl->ref[0];
    yref[1] = ctl->ref[1];
    yref[2] = RL_C(0.0);
    yref[3] = RL_C(0.0);
    yref[4] = ctl->ref[2] - r_bar;
  } else {
    y[0] = xh[0];
    y[1] = xh[1];
    y[2] = xh[4];
    yref[0] = ctl->ref[0];
    yref[1] = ctl->ref[1];
    yref[2] = ctl->ref[2] - r_bar;
  }
  /* z = W2 y - N ref;  u_s = Ks z;  w = W1 u_s (Hanus form); z is Ks's input,
   * stored after its state */
  z = ctl->ks_x + in->nks;
  if (in->w2_folded) {
    for (i = 0; i < in->ny; ++i) z[i] = y[i] - yref[i]; /* W2 = N static, inside Ks */
  } else {
    lti_output(in->nw2, in->ny, in->ny, in->W2_C, in->W2_D, ctl->xw2, y, zw);
    lti_update(in->nw2, in->ny, in->W2_A, in->W2_B, ctl->xw2, y);
    for (i = 0; i < in->ny; ++i) {
      z[i] = zw[i];
      for (s = 0; s < in->ny; ++s) z[i] -= in->N[in->ny * i + s] * yref[s];
    }
  }
  {
    /* [x_Ks+; u_s] = [A B; C D] [x_Ks; z], then w = C1 x_W1 + D1 u_s (Eq. 27's blocks) */
    rl_real out[RL_NK_MAX];
    const int nks = in->nks, nw1 = in->nw1;
    sparse_rows(ks_row, nks, in->ks + ks_row[0], ctl->ks_x, out); /* Ks's next state */
    /* u_s straight into W1's input (read before the state moves on) */
    sparse_rows(ks_row + nks, in->nw, in->ks + ks_row[nks], ctl->ks_x, ctl->w1_x + nw1);
    for (i = 0; i < nks; ++i) ctl->ks_x[i] = out[i];
    sparse_rows(in->w1_row + nw1, in->nw, in->w1 + in->w1_row[nw1], ctl->w1_x, w);
  }
  for (i = 0; i < 3; ++i) {
    ctl->v[i] = RL_C(0.0);
    for (s = 0; s < in->nw; ++s) ctl->v[i] += in->S[in->nw * i + s] * w[s];
  }
  /* Eq. 21: u = u_eq + alpha(x_hat) + beta(x_hat) v */
  LAW[j - 1](xh, k_law, alpha, beta);
  for (i = 0; i < 3; ++i)
    u[i] = in->u_eq[i] + alpha[i] + beta[i] * ctl->v[0] + beta[i + 3] * ctl->v[1] +
           beta[i + 6] * ctl->v[2];
  ALLOCATION[j - 1](u, d->k, f_cmd);
  if (d->torque_priority || ctl->ceil_f < d->f_max) {
    /* the kept torque before the collective: when one rotor of the working
     * pair would pass f_pair_max (below f_max by what the model may
     * overstate) or the learned ceiling, shift both by the excess, so that
     * their difference (the torque about the lost axis, Eq. 4) survives and
     * the collective (and the spin-up, tau_r = d u_f) gives way */
    const int a = pair_first(j), b = a + 2;
    const rl_real hi = f_cmd[a] > f_cmd[b] ? f_cmd[a] : f_cmd[b];
    const rl_real lo = f_cmd[a] < f_cmd[b] ? f_cmd[a] : f_cmd[b];
    const rl_real top = d->torque_priority && d->f_pair_max < ctl->ceil_f ? d->f_pair_max : ctl->ceil_f;
    rl_real shift = RL_C(0.0);
    if (hi > top)
      shift = top - hi;
    else if (lo < d->f_min)
      shift = d->f_min - lo;
    f_cmd[a] += shift;
    f_cmd[b] += shift;
  }
  /* Hanus: the input the actuators will realize over this sample, by the
   * controller's own actuator model (advanced here: it saturates the command
   * itself, so the command rl_step sends changes nothing), mapped back to w */
  actuator_model(d, j, f_cmd, ctl->f_est, ctl->f_est, d->Ts, ctl->ceil_f);
  inputs_from_thrusts(j, d->params, ctl->f_est, u_real);
  /* v_real = v + beta^-1 (u_real - u): beta v_real = u_real - u_eq - alpha */
  for (i = 0; i < 3; ++i) dv[i] = u_real[i] - u[i];
  if (solve3(beta, dv, v_real))
    for (i = 0; i < 3; ++i) v_real[i] = RL_C(0.0);
  for (i = 0; i < 3; ++i) v_real[i] += ctl->v[i];
  {
    rl_real* w_real = ctl->w1_x + in->nw1; /* W1's input in the update */
    rl_real out[RL_NW1_MAX];
    for (s = 0; s < in->nw; ++s)
      w_real[s] = in->Spinv[3 * s] * v_real[0] + in->Spinv[3 * s + 1] * v_real[1] +
                  in->Spinv[3 * s + 2] * v_real[2];
    sparse_rows(in->w1_row, in->nw1, in->w1, ctl->w1_x, out);
    for (i = 0; i < in->nw1; ++i) ctl->w1_x[i] = out[i];
  }
  if (reflected) {
    swap_pairs(ctl->f_est);
    swap_pairs(f_cmd);
  }
  ++ctl->samples_ft;
  return 0;
}

/* The failure detector (healthy mode), once per sample with the measured
 * rates and the thrust model of the sample that just ended.
 *
 * Residual over the window: R = (p, q)_now - (p, q)_N ago - sum of the
 * model's predicted changes (Euler's equations with the thrust model).  A
 * stopped rotor j removes its torque: R points along its signature
 * (rotor 1: +q, 3: -q, 2: +p, 4: -p) with the size N Ts l f_j / I_xx of a
 * complete loss.  Declared when, for det_persist samples, one rotor's
 * component exceeds det_ratio of that size plus a margin for what the model
 * may miss (det_model_error of the predicted change, det_noise), and the
 * other axis' residual is smaller.  Returns the rotor declared (0: none). */
static int detect(rl_controller* ctl, const rl_real* x) {
  const rl_design* d = ctl->design;
  const int n = d->det_window;
  const int head = ctl->det_head;
  rl_real* rate = &ctl->det_rate[2 * head];
  rl_real* pred = &ctl->det_pred[2 * head];
  rl_real* thr = &ctl->det_thrust[4 * head];
  const int oldest = (head + 1) % n; /* the slot of N samples ago, after this one is written */
  rl_real pp, pq;
  int i, best = 0;
  /* predicted change over the sample that ended now, from the previous rates */
  if (ctl->det_filled > 0) {
    const int prev = (head + n - 1) % n;
    const rl_real p0 = ctl->det_rate[2 * prev], q0 = ctl->det_rate[2 * prev + 1];
    const rl_real* f = ctl->f_est;
    pp = d->l_over_Ixx * (f[3] - f[1]) - d->kr_over_Ixx * p0 - d->gyro_coupling * q0 * x[5];
    pq = d->l_over_Ixx * (f[2] - f[0]) - d->kr_over_Ixx * q0 + d->gyro_coupling * p0 * x[5];
    pred[0] = pp * d->Ts;
    pred[1] = pq * d->Ts;
  } else {
    pred[0] = pred[1] = RL_C(0.0);
  }
  for (i = 0; i < 4; ++i) thr[i] = ctl->f_est[i];
  rate[0] = x[3];
  rate[1] = x[4];
  ctl->det_head = (head + 1) % n;
  ++ctl->det_filled;
  ctl->det_score = RL_C(0.0);
  if (ctl->det_filled > n) {
    /* window: samples oldest+1 .. head (n - 1 changes) */
    rl_real Rp = rate[0] - ctl->det_rate[2 * oldest], Rq = rate[1] - ctl->det_rate[2 * oldest + 1];
    rl_real Pp = RL_C(0.0), Pq = RL_C(0.0), fbar[4] = {RL_C(0.0), RL_C(0.0), RL_C(0.0), RL_C(0.0)};
    rl_real span = RL_C(0.0);
    int k = (oldest + 1) % n, m;
    for (m = 0; m < n - 1; ++m) {
      Pp += ctl->det_pred[2 * k];
      Pq += ctl->det_pred[2 * k + 1];
      for (i = 0; i < 4; ++i) fbar[i] += ctl->det_thrust[4 * k + i];
      span += d->Ts;
      k = (k + 1) % n;
    }
    Rp -= Pp;
    Rq -= Pq;
    {
      /* signature axis and sign per rotor: 1 +q, 2 +p, 3 -q, 4 -p */
      static const int axis[4] = {1, 0, 1, 0};
      static const int sign[4] = {1, 1, -1, -1};
      rl_real best_score = RL_C(0.0);
      for (i = 0; i < 4; ++i) {
        const rl_real f_mean = fbar[i] / (rl_real)(n - 1);
        const rl_real along = (axis[i] ? Rq : Rp) * (rl_real)sign[i];
        const rl_real across = axis[i] ? Rp : Rq;
        const rl_real full = span * d->l_over_Ixx * f_mean; /* complete loss */
        const rl_real margin =
            d->det_model_error * RL_FABS(axis[i] ? Pq : Pp) + d->det_noise;
        rl_real score;
        if (f_mean < d->det_min_thrust) continue;
        score = (along - margin) / full;
        if (score > best_score && RL_FABS(across) < along) {
          best_score = score;
          best = i + 1;
        }
      }
      ctl->det_score = best_score;
      if (best_score < d->det_ratio) best = 0;
    }
  }
  if (best && best == ctl->det_candidate) {
    if (++ctl->det_count >= d->det_persist) return best;
  } else {
    ctl->det_candidate = best;
    ctl->det_count = best ? 1 : 0;
  }
  return 0;
}

int rl_references(const rl_controller* ctl, rl_real ref[3]) {
  int i;
  if (ctl == 0 || ref == 0) return RL_ERR_ARG;
  if (ctl->mode == RL_MODE_FAULT_TOLERANT && ctl->law_rotor != ctl->failed) {
    rl_real trig[4], measured[3];
    reflect_attitude(ctl->ref[0], ctl->ref[1], ref, trig, measured);
    ref[2] = -ctl->ref[2];
  } else {
    for (i = 0; i < 3; ++i) ref[i] = ctl->ref[i];
  }
  return 0;
}

/* 1 if all n entries are finite.  0 * x is NaN for an infinite or NaN x and
 * +-0 otherwise (IEEE 754; the compiler may not fold it without
 * -ffinite-math-only, which no build of this file uses), so the sum is zero
 * iff every entry is finite: one comparison instead of a classification per
 * entry (7 instructions each on the Cortex-M4). */
static int all_finite(const rl_real* v, int n) {
  rl_real acc = RL_C(0.0);
  int i;
  for (i = 0; i < n; ++i) acc += RL_C(0.0) * v[i];
  return acc == RL_C(0.0);
}

int rl_step(rl_controller* ctl, const rl_real meas[12], rl_real thrust_cmd[4]) {
  const rl_design* d;
  rl_real f[4];
  int i, mode, declared = 0;
  if (ctl == 0 || ctl->design == 0 || meas == 0 || thrust_cmd == 0) return RL_ERR_ARG;
  d = ctl->design;
  if (!all_finite(meas, 12) || !(RL_FABS(meas[2]) < RL_YAW_MAX)) {
    for (i = 0; i < 4; ++i) thrust_cmd[i] = ctl->f_cmd[i];
    ctl->ceil_started = 0; /* a refused sample breaks the ceiling's window */
    return RL_ERR_NONFINITE;
  }
  if (RL_FABS(meas[0]) > d->tilt_max_law || RL_FABS(meas[1]) > d->tilt_max_law) {
    for (i = 0; i < 4; ++i) thrust_cmd[i] = ctl->f_cmd[i];
    ctl->ceil_started = 0;
    return RL_ERR_SINGULAR;
  }
  mode = ctl->mode;
  if (mode == RL_MODE_FAULT_TOLERANT) {
    if (fault_tolerant_step(ctl, meas, f)) { /* the reflected tilt too close to pi/2: nothing moved */
      for (i = 0; i < 4; ++i) thrust_cmd[i] = ctl->f_cmd[i];
      return RL_ERR_SINGULAR;
    }
  } else {
    healthy_step(ctl, meas, f);
    if (d->det_enable) declared = detect(ctl, meas);
  }
  if (!all_finite(f, 4)) { /* cannot happen for finite measurements within tilt_max_law */
    for (i = 0; i < 4; ++i) thrust_cmd[i] = ctl->f_cmd[i];
    return RL_ERR_NONFINITE;
  }
  for (i = 0; i < 4; ++i) {
    f[i] = (i == ctl->failed - 1) ? RL_C(0.0) : clamp(f[i], d->f_min, d->f_max);
    ctl->f_cmd[i] = thrust_cmd[i] = f[i];
  }
  /* the actuator model follows the command actually sent (the fault-tolerant
   * step has advanced it already) */
  if (mode == RL_MODE_HEALTHY) {
    actuator_model(d, ctl->failed, f, ctl->f_est, ctl->f_est, d->Ts, d->f_max);
    if (d->ceil_enable) {
      /* the weight the rotors carry (N), from level healthy flight (not
       * while the boost holds a departing attitude): the thrust model's sum
       * and the vertical speed, low-passed alike (rl_report_failure); the
       * speed's from the first measurement, boost or not */
      if (ctl->samples == 0) ctl->ceil_vz_lp = meas[11];
      if (!ctl->att_boost) {
        ctl->ceil_w += d->ceil_w_alpha * (ctl->f_est[0] + ctl->f_est[1] + ctl->f_est[2] + ctl->f_est[3] - ctl->ceil_w);
        ctl->ceil_vz_lp += d->ceil_w_alpha * (meas[11] - ctl->ceil_vz_lp);
        ctl->ceil_vz_last = meas[11];
      }
    }
  }
  ++ctl->samples;
  /* a detection hands over after this sample's (healthy) command: the
   * fault-tolerant loop starts with the next call, so that no single call
   * runs the detector, the hand-over and the fault-tolerant loop */
  if (declared) {
    rl_report_failure(ctl, declared);
    ctl->detected = 1;
  }
  return mode;
}

#ifdef RL_BAKED_DESIGN
extern const rl_design rl_baked_design;
int rl_init(rl_controller* ctl, const rl_real position[3], rl_real yaw) {
  return rl_init_design(ctl, &rl_baked_design, position, yaw);
}
#endif
