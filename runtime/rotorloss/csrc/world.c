/* world.c: the verification world around the onboard controller (see world.h). */
#include <math.h>
#include <string.h>

#include "world.h"
#include "world_plant.h"

/* v < lo ? lo : (v > hi ? hi : v) for lo <= hi, NaN and signed zeros included,
 * in the operand order of minsd/maxsd (no branch to mispredict) */
static double clampd(double v, double lo, double hi) {
  const double t = hi < v ? hi : v;
  return lo > t ? lo : t;
}

int rl_world_rk4(const double params[10], double x[12], const double f[4], double h, long steps) {
  long s;
  if (!(h > 0.0) || steps < 0) return 1;
  for (s = 0; s < steps; ++s) rl_world_plant_rk4(params, x, f, h);
  return 0;
}

/* -- sensor noise: splitmix64 + a 128-layer ziggurat (deterministic per seed) --
 *
 * The normal draws come from the ziggurat method of Marsaglia & Tsang (J. Stat.
 * Software 5(8), 2000), with their published 128-layer constants r and v: the
 * area under exp(-x^2/2) is cut into 128 layers of equal area v, the base one
 * with the tail beyond r.  A draw picks a layer and a point across it from one
 * 64-bit word; it is accepted at once inside the layer's rectangle (97.2 % of
 * draws: two multiplies and a compare), in the wedges by the density itself,
 * and in the base layer's tail by Marsaglia's exponential rejection.  Exact in
 * distribution (the tables are built here, in double, from r and v).  It
 * executes 40 % of the instructions of the Box-Muller draws it replaced (their
 * log and sincos were 17 % of a noisy flight's). */
#define RL_ZIG_LAYERS 128
#define RL_ZIG_R 3.442619855899       /* the tail's start (Marsaglia & Tsang, 128 layers) */
#define RL_ZIG_V 9.91256303526217e-3  /* each layer's area */

typedef struct {
  double x[RL_ZIG_LAYERS + 1]; /* layer edges, decreasing: x[0] = v / f(r), x[1] = r, x[128] = 0 */
  double f[RL_ZIG_LAYERS + 1]; /* f(x[i]) = exp(-x[i]^2 / 2) */
} rl_ziggurat;

typedef struct {
  unsigned long long s; /* splitmix64's state */
  rl_ziggurat zig;
} rl_rng;

static unsigned long long splitmix64(unsigned long long* s) {
  unsigned long long z = (*s += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

static double uniform01(unsigned long long* s) { /* (0, 1] */
  return ((double)(long long)(splitmix64(s) >> 11) + 1.0) * (1.0 / 9007199254740992.0);
}

/* the layers: x[i+1] is where the layer of area v above x[i] ends */
static void rng_init(rl_rng* r, unsigned long long seed) {
  rl_ziggurat* z = &r->zig;
  int i;
  r->s = seed;
  z->x[1] = RL_ZIG_R;
  z->f[1] = exp(-0.5 * RL_ZIG_R * RL_ZIG_R);
  z->x[0] = RL_ZIG_V / z->f[1];
  z->f[0] = exp(-0.5 * z->x[0] * z->x[0]);
  for (i = 1; i < RL_ZIG_LAYERS - 1; ++i) {
    z->x[i + 1] = sqrt(-2.0 * log(RL_ZIG_V / z->x[i] + z->f[i]));
    z->f[i + 1] = exp(-0.5 * z->x[i + 1] * z->x[i + 1]);
  }
  z->x[RL_ZIG_LAYERS] = 0.0;
  z->f[RL_ZIG_LAYERS] = 1.0;
}

/* the rare paths: the base layer's tail and a wedge's test (1 = accepted, *out the draw) */
static int gauss_slow(unsigned long long* s, const rl_ziggurat* zg, int i, double z, double* out) {
  if (i == 0) { /* the tail beyond r */
    double a, b;
    do {
      a = -log(uniform01(s)) / RL_ZIG_R;
      b = -log(uniform01(s));
    } while (b + b < a * a);
    *out = RL_ZIG_R + a;
    return 1;
  }
  *out = z;
  return zg->f[i] + uniform01(s) * (zg->f[i + 1] - zg->f[i]) < exp(-0.5 * z * z);
}

#if defined(__GNUC__)
#define RL_INLINE __attribute__((always_inline)) inline
#define RL_NOINLINE __attribute__((noinline))
#else
#define RL_INLINE
#define RL_NOINLINE
#endif

/* z with its sign bit flipped when bit 7 of the word is set: the same bits
 * as (-1) z, without a branch on a coin toss */
static RL_INLINE double with_sign(double z, unsigned long long u) {
  unsigned long long b;
  memcpy(&b, &z, sizeof b);
  b ^= (u & RL_ZIG_LAYERS) << 56; /* bit 7 to the sign bit, 63 */
  memcpy(&z, &b, sizeof z);
  return z;
}

/* one word's try: the layer i (bits 0-6) and the point z across it (bits
 * 11-63; bit 7 is the sign); 1 when z lies inside the layer's rectangle,
 * under the curve */
static RL_INLINE int gauss_try(unsigned long long u, const rl_ziggurat* zg, int* i, double* z) {
  *i = (int)(u & (RL_ZIG_LAYERS - 1));
  *z = (double)(long long)(u >> 11) * (1.0 / 9007199254740992.0) * zg->x[*i];
  return *z < zg->x[*i + 1];
}

/* a draw and the generator's state after it (returned by value: the common
 * path keeps the state in a register, no address of it escapes) */
typedef struct {
  double g;
  unsigned long long s;
} rl_draw;

/* the rest of a draw whose first try (word u: layer i, point z) fell outside
 * the rectangle: out of line, 2.8 % of draws */
static RL_NOINLINE rl_draw gauss_rest(unsigned long long s, const rl_ziggurat* zg, unsigned long long u, int i,
                                      double z) {
  rl_draw d;
  for (;;) {
    double g;
    if (gauss_slow(&s, zg, i, z, &g)) {
      d.g = with_sign(g, u);
      d.s = s;
      return d;
    }
    u = splitmix64(&s);
    if (gauss_try(u, zg, &i, &z)) {
      d.g = with_sign(z, u);
      d.s = s;
      return d;
    }
  }
}

/* sigma times a standard normal draw */
static RL_INLINE double gauss(unsigned long long* s, const rl_ziggurat* zg, double sigma) {
  unsigned long long st = *s;
  const unsigned long long u = splitmix64(&st);
  int i;
  double z;
  if (gauss_try(u, zg, &i, &z)) {
    *s = st;
    return sigma * with_sign(z, u);
  } else {
    const rl_draw d = gauss_rest(st, zg, u, i, z);
    *s = d.s;
    return sigma * d.g;
  }
}

int rl_world_normal_draws(unsigned long long seed, long n, double* out) {
  rl_rng rng;
  unsigned long long s;
  long k;
  if (n < 0 || !out) return 1;
  rng_init(&rng, seed);
  s = rng.s;
  for (k = 0; k < n; ++k) out[k] = gauss(&s, &rng.zig, 1.0);
  return 0;
}

/* one sample's sensor noise, in the order the sensors read it: three draws per
 * sensor (attitude, rates, position, velocity), none for an ideal sensor */
static void draw_noise(const rl_world_config* w, rl_rng* r, double* nz) {
  const double sigma[4] = {w->noise_attitude, w->noise_rate, w->noise_position, w->noise_velocity};
  unsigned long long s = r->s;
  int k;
  for (k = 0; k < 4; ++k) {
    double* out = nz + 3 * k;
    if (sigma[k] > 0.0) {
      out[0] = gauss(&s, &r->zig, sigma[k]);
      out[1] = gauss(&s, &r->zig, sigma[k]);
      out[2] = gauss(&s, &r->zig, sigma[k]);
    } else {
      out[0] = out[1] = out[2] = 0.0;
    }
  }
  r->s = s;
}

/* -- the motors, exact in time --
 *
 * With the command held over a step, each rotor's thrust follows
 *   df/dt = clamp((c - f) / tau, -R, R),  c = the command saturated to [f_min, f_max],
 * a first-order lag of time constant tau whose rate is limited to R (tau = 0:
 * df/dt = R sgn(c - f) until f = c).  From f0 at the step's start, e = c - f0:
 *   |e| <= R tau:  f(t) = c - e exp(-t / tau)                 (the lag throughout)
 *   |e| >  R tau:  f(t) = f0 + R sgn(e) t  until t1 = (|e| - R tau) / R,
 *                  then c - R tau sgn(e) exp(-(t - t1) / tau) (the lag after the ramp)
 *   tau = 0:       f(t) = f0 + R sgn(e) t  until it reaches c, then c.
 * Continuous, monotone from f0 towards c (so within [f_min, f_max] for f0
 * within; a thrust seeded outside is brought in at once).  The RK4 stages read
 * it at 0, h/2 and h: the plant sees the thrust of each stage's own time. */
typedef struct {
  double tau, R, f_min, f_max;
  double decay_mid, decay_end; /* exp(-h / (2 tau)), exp(-h / tau) */
} rl_motors;

static void motors_init(rl_motors* mo, const rl_world_config* w) {
  mo->tau = w->tau_motor;
  mo->R = w->rate_limit;
  mo->f_min = w->f_min;
  mo->f_max = w->f_max;
  mo->decay_mid = mo->tau > 0.0 ? exp(-0.5 * w->dt / mo->tau) : 0.0;
  mo->decay_end = mo->tau > 0.0 ? exp(-w->dt / mo->tau) : 0.0;
}

/* the thrust at t (0 < t <= h) from f0 under the held command c; decay = exp(-t / tau) */
static double thrust_at(const rl_motors* mo, double f0, double c, double t, double decay) {
  const double e = c - f0, a = fabs(e), ramp = (e < 0.0 ? -mo->R : mo->R) * t;
  double f;
  if (mo->tau > 0.0) {
    const double band = mo->R * mo->tau; /* |e| at which the rate limit lets go */
    if (a <= band) {
      f = c - e * decay;
    } else {
      const double t1 = (a - band) / mo->R;
      f = t <= t1 ? f0 + ramp : c - (e < 0.0 ? -band : band) * exp(-(t - t1) / mo->tau);
    }
  } else {
    f = a > mo->R * t ? f0 + ramp : c; /* (a NaN command: NaN, as with a lag) */
  }
  return clampd(f, mo->f_min, mo->f_max);
}

/* the motors over one step of h under the held command: f_start (the step's
 * start, saturated), f_mid (h/2), and f moved on to the step's end */
static void motors_step(const rl_motors* mo, const double* cmd, double* f, double* f_start,
                        double* f_mid, double h) {
  int i;
  for (i = 0; i < 4; ++i) {
    const double c = clampd(cmd[i], mo->f_min, mo->f_max);
    const double f0 = clampd(f[i], mo->f_min, mo->f_max);
    f_start[i] = f0;
    if (mo->tau > 0.0 && fabs(c - f0) <= mo->R * mo->tau) {
      /* the lag throughout (the common case, inline): thrust_at's first branch */
      f_mid[i] = clampd(c - (c - f0) * mo->decay_mid, mo->f_min, mo->f_max);
      f[i] = clampd(c - (c - f0) * mo->decay_end, mo->f_min, mo->f_max);
    } else {
      f_mid[i] = thrust_at(mo, f0, c, 0.5 * h, mo->decay_mid);
      f[i] = thrust_at(mo, f0, c, h, mo->decay_end);
    }
  }
}

/* the staircase: the thrust moved once per step of h (the discrete lag, its
 * step limited to R h), then held by the plant over the step */
static void motors_staircase(const rl_motors* mo, double lag, const double* cmd, double* f, double h) {
  int i;
  const double step_max = mo->R * h;
  for (i = 0; i < 4; ++i) {
    const double target = clampd(cmd[i], mo->f_min, mo->f_max);
    const double step = clampd(lag * (target - f[i]), -step_max, step_max);
    f[i] = clampd(f[i] + step, mo->f_min, mo->f_max);
  }
}

int rl_world_motor_thrust(const rl_world_config* w, double f0, double cmd, double t, double* out) {
  rl_motors mo;
  if (!w || !out || !(t > 0.0 && t <= w->dt) || !(w->rate_limit > 0.0) || !(w->tau_motor >= 0.0) ||
      !(w->f_max > w->f_min))
    return 1;
  motors_init(&mo, w);
  *out = thrust_at(&mo, clampd(f0, mo.f_min, mo.f_max), clampd(cmd, mo.f_min, mo.f_max), t,
                   mo.tau > 0.0 ? exp(-t / mo.tau) : 0.0);
  return 0;
}

/* thrusts the rotors deliver: the failed one keeps fail_fraction of its own */
static void delivered(const rl_world_config* w, int failed, const double* f, double* out) {
  int i;
  for (i = 0; i < 4; ++i) out[i] = (failed && i == w->fail_rotor - 1) ? w->fail_fraction * f[i] : f[i];
}

static int flying(const rl_world_config* w, const double* x, int* status) {
  int i;
  for (i = 0; i < 12; ++i)
    if (!isfinite(x[i])) {
      *status = RL_WORLD_LOST_CONTROL;
      return 0;
    }
  if (fabs(x[0]) > w->tilt_limit || fabs(x[1]) > w->tilt_limit) {
    *status = RL_WORLD_LOST_CONTROL;
    return 0;
  }
  if (w->check_ground && x[8] < 0.0) {
    *status = RL_WORLD_CRASHED;
    return 0;
  }
  return 1;
}

/* the summary's state at the failure (at the start until the rotor fails) */
static void at_failure(rl_world_summary* sm, const double* x) {
  sm->z_at_fail = x[8];
  sm->vz_at_fail = x[11];
  sm->tilt_at_fail = acos(cos(x[0]) * cos(x[1]));
}

static int config_ok(const rl_world_config* w) {
  int i;
  if (!(w->dt > 0.0) || w->steps_per_sample < 1 || w->n_samples < 0 || w->latency_samples < 0 ||
      w->latency_samples > 64 || w->n_waypoints < 0 || w->n_waypoints > RL_WORLD_MAX_WAYPOINTS || w->fail_rotor < 0 || w->fail_rotor > 4 || !(w->tilt_limit > 0.0) ||
      !(w->f_max > w->f_min) || !(w->rate_limit > 0.0) || !(w->tau_motor >= 0.0) ||
      !(w->fail_fraction >= 0.0 && w->fail_fraction <= 1.0) || !(w->window >= 0.0) ||
      (w->staircase_motors != 0 && w->staircase_motors != 1) || w->seed_thrusts < 0 || w->seed_thrusts > 2)
    return 0;
  for (i = 0; i < 10; ++i)
    if (!isfinite(w->params[i])) return 0;
  if (!(w->ramp_until >= 0.0) || !isfinite(w->ramp_until)) return 0;
  if (!isfinite(w->accel_at)) return 0;
  for (i = 0; i < 3; ++i) /* the feedforwards finite and within float range (a float controller) */
    if (!(fabs(w->accel[i]) <= 1e6) || !(fabs(w->ramp_rate[i]) <= 1e6) || !isfinite(w->ramp_from[i]))
      return 0;
  if (!(w->noise_attitude >= 0.0 && w->noise_rate >= 0.0 && w->noise_position >= 0.0 &&
        w->noise_velocity >= 0.0))
    return 0;
  return 1;
}

#define RL_LAT_MAX 65

/* One flight of the world: everything rl_world_run keeps from sample to
 * sample, so that the same code flies one flight (rl_world_run) or several
 * side by side (rl_world_run_lanes), each with its own state. */
typedef struct {
  const rl_world_config* w;
  rl_world_summary* sm;
  double* log;
  double* meas_log;
  rl_controller ctl;
  rl_rng rng;
  rl_motors motors;
  double x[12], f[4], fd[4], cmd[4], hist[RL_LAT_MAX][12];
  double nz[12]; /* the coming sample's sensor noise: drawn ahead, while the plant integrates
                  * (the same draws in the same order as drawing at the sample) */
  double f_start[4], f_mid[4], d_mid[4], d_end[4]; /* the step's motors (exact in time) */
  double t, Ts, t_window;
  /* the summary's distances, squared until the flight ends (sqrt is monotone:
   * the root of the largest square is the largest root, bit for bit) */
  double e2_max, e2_max_last, v2_max_last, e2_final;
  rl_real pos[3];
  long k, rows;
  int failed, status, mode, flown, reported, next_wp;
  int slot;     /* the latency ring's slot of this sample, k mod (latency_samples + 1) */
  int ramping;
  int accel_fed;
  int ff_dirty; /* the guidance's feedforward changed this sample */
  rl_real ff_v[3], ff_a[3];
} rl_flight;

/* The flight's start, up to its first sample: 1 when it flies, 0 when it
 * ended before (a bad configuration, or a start outside the flight envelope;
 * the summary says which). */
static int flight_start(rl_flight* fl, const rl_world_config* w, const rl_design* d, const double* x0,
                        const double* f0, double* log, double* meas_log, rl_world_summary* sm) {
  rl_real tmp[4];
  int i;
  memset(fl, 0, sizeof *fl);
  fl->w = w;
  fl->sm = sm;
  fl->log = log;
  fl->meas_log = meas_log;
  fl->status = RL_WORLD_OK;
  fl->ramping = w->ramp_until > 0.0 && w->has_target;
  fl->accel_fed = !(w->accel_at >= 0.0) || !w->has_target;
  memset(sm, 0, sizeof *sm);
  sm->declared_at = -1.0;
  sm->sched_end = -1; /* never fault tolerant */
  sm->status = RL_WORLD_BAD_CONFIG;
  if (!config_ok(w)) return 0;
  fl->Ts = w->dt * w->steps_per_sample;
  motors_init(&fl->motors, w);
  fl->t_window = (double)w->n_samples * fl->Ts - w->window;
  rng_init(&fl->rng, (unsigned long long)w->seed);
  memcpy(fl->x, x0, sizeof fl->x);
  memcpy(fl->f, f0, sizeof fl->f);
  for (i = 0; i < 3; ++i) fl->pos[i] = (rl_real)w->hold[i];
  if (rl_init_design(&fl->ctl, d, fl->pos, (rl_real)w->yaw) != 0) return 0;
  if (w->has_target) {
    for (i = 0; i < 3; ++i) fl->pos[i] = (rl_real)w->target[i];
    if (rl_set_target(&fl->ctl, fl->pos) != 0) return 0;
  }
  if (w->attitude_only) {
    for (i = 0; i < 3; ++i) fl->pos[i] = (rl_real)w->att_ref[i];
    if (rl_set_attitude_reference(&fl->ctl, fl->pos) != 0) return 0;
  }
  if (w->fail_rotor && !(w->t_fail > 0.0)) fl->failed = 1; /* failed from the start */
  if (w->seed_thrusts == 1) {
    delivered(w, fl->failed, fl->f, fl->fd);
    for (i = 0; i < 4; ++i) tmp[i] = (rl_real)fl->fd[i];
    rl_set_thrust_estimate(&fl->ctl, tmp);
  } else if (w->seed_thrusts == 2) {
    for (i = 0; i < 4; ++i) tmp[i] = (rl_real)w->f_seed[i];
    rl_set_thrust_estimate(&fl->ctl, tmp);
  }
  sm->status = RL_WORLD_OK;
  sm->min_z = fl->x[8];
  at_failure(sm, fl->x);
  if (!flying(w, fl->x, &fl->status)) return 0;
  draw_noise(w, &fl->rng, fl->nz);
  return 1;
}

/* Sample k of the flight, up to the plant: the world's events, the sensors,
 * the controller, the log and the summary, the next sample's noise.  1 when
 * the plant is to fly on over the sample, 0 when the flight ends here. */
static int flight_sample(rl_flight* fl, volatile const int* stop) {
  const rl_world_config* w = fl->w;
  rl_world_summary* sm = fl->sm;
  const double t = fl->t;
  const double* x = fl->x;
  double tilt, v2, e2 = 0.0;
  rl_real meas[12], cmd_r[4];
  int i;
  if (stop && *stop) {
    fl->status = RL_WORLD_INTERRUPTED;
    return 0;
  }
  if (w->fail_rotor && !fl->failed && t + 1e-12 >= w->t_fail) {
    fl->failed = 1;
    at_failure(sm, x);
  }
  if (!fl->accel_fed && t + 1e-12 >= w->accel_at) {
    for (i = 0; i < 3; ++i) fl->ff_a[i] = (rl_real)w->accel[i];
    fl->accel_fed = fl->ff_dirty = 1;
  }
  if (fl->ramping) {
    if (t + 1e-12 < w->ramp_until) {
      for (i = 0; i < 3; ++i) fl->pos[i] = (rl_real)(w->ramp_from[i] + w->ramp_rate[i] * t);
      if (fl->k == 0) {
        for (i = 0; i < 3; ++i) fl->ff_v[i] = (rl_real)w->ramp_rate[i];
        fl->ff_dirty = 1;
      }
    } else {
      for (i = 0; i < 3; ++i) fl->pos[i] = (rl_real)w->target[i];
      for (i = 0; i < 3; ++i) fl->ff_v[i] = 0;
      fl->ramping = 0;
      fl->ff_dirty = 1;
    }
    rl_set_target(&fl->ctl, fl->pos);
  }
  if (fl->ff_dirty && fl->ctl.mode == RL_MODE_HEALTHY) {
    /* the guidance's trajectory feedforward (after the hand-over the controller drops it) */
    if (rl_set_feedforward(&fl->ctl, fl->ff_v, fl->ff_a) != 0) {
      fl->status = RL_WORLD_BAD_CONFIG;
      return 0;
    }
  }
  fl->ff_dirty = 0;
  while (fl->next_wp < w->n_waypoints && t + 1e-12 >= w->waypoint_t[fl->next_wp]) {
    for (i = 0; i < 3; ++i) fl->pos[i] = (rl_real)w->waypoint[3 * fl->next_wp + i];
    rl_set_target(&fl->ctl, fl->pos);
    ++fl->next_wp;
  }
  if (w->fail_rotor && w->report && !fl->reported && t + 1e-12 >= w->t_report) {
    rl_report_failure(&fl->ctl, w->fail_rotor);
    fl->reported = 1;
  }
  /* -- sensors: noise, bias, latency -- */
  {
    double* m = fl->hist[fl->slot];
    const double* seen;
    const double* nz = fl->nz;
    const int slot = fl->slot;
    for (i = 0; i < 3; ++i) m[i] = x[i] + nz[i];
    for (i = 0; i < 3; ++i) m[3 + i] = x[3 + i] + w->gyro_bias[i] + nz[3 + i];
    for (i = 0; i < 3; ++i) m[6 + i] = x[6 + i] + nz[6 + i];
    for (i = 0; i < 3; ++i) m[9 + i] = x[9 + i] + nz[9 + i];
    /* the sample latency_samples ago: the ring's next slot (the first one until then) */
    seen = fl->hist[fl->k < w->latency_samples ? 0 : (slot == w->latency_samples ? 0 : slot + 1)];
    fl->slot = slot == w->latency_samples ? 0 : slot + 1;
    for (i = 0; i < 12; ++i) meas[i] = (rl_real)seen[i];
    if (fl->meas_log)
      for (i = 0; i < 12; ++i) fl->meas_log[fl->rows * 12 + i] = (double)meas[i];
  }
  /* -- the controller -- */
  fl->mode = rl_step(&fl->ctl, meas, cmd_r);
  if (fl->mode < 0) ++sm->ctl_errors;
  /* the mode this sample's command was computed in (a detection during the
   * call takes effect from the next one; ctl.mode already says so) */
  fl->flown = fl->mode >= 0 ? fl->mode : fl->ctl.mode;
  for (i = 0; i < 4; ++i) fl->cmd[i] = (double)cmd_r[i];
  if (fl->ctl.sched != sm->sched_end && fl->ctl.mode == RL_MODE_FAULT_TOLERANT) {
    if (sm->declared_rotor) ++sm->sched_switches; /* (not the hand-over's reset) */
    sm->sched_end = fl->ctl.sched;
  }
  if (fl->ctl.mode == RL_MODE_FAULT_TOLERANT && sm->declared_rotor == 0) {
    sm->declared_rotor = fl->ctl.failed;
    sm->declared_at = t;
  }
  /* -- log and summary (state at t, thrusts delivered from t) -- */
  delivered(w, fl->failed, fl->f, fl->fd);
  if (fl->log) {
    double* row = fl->log + fl->rows * RL_LOG_COLUMNS;
    rl_real ref[3];
    row[0] = t;
    memcpy(row + 1, x, sizeof fl->x);
    memcpy(row + 13, fl->fd, sizeof fl->fd);
    rl_references(&fl->ctl, ref); /* in the vehicle's angles */
    row[17] = (double)ref[0];
    row[18] = (double)ref[1];
    row[19] = fl->flown == RL_MODE_FAULT_TOLERANT ? (double)ref[2] : 0.0;
    memcpy(row + 20, fl->cmd, sizeof fl->cmd);
    for (i = 0; i < 3; ++i) row[24 + i] = (double)fl->ctl.v[i];
    row[27] = (double)fl->flown;
    for (i = 0; i < 3; ++i) row[28 + i] = (double)fl->ctl.hold[i];
  }
  ++fl->rows;
  tilt = fabs(x[0]) > fabs(x[1]) ? fabs(x[0]) : fabs(x[1]);
  for (i = 0; i < 3; ++i) e2 += (x[6 + i] - (double)fl->ctl.hold[i]) * (x[6 + i] - (double)fl->ctl.hold[i]);
  v2 = x[9] * x[9] + x[10] * x[10] + x[11] * x[11];
  if (tilt > sm->max_tilt) sm->max_tilt = tilt;
  if (fl->failed && tilt > sm->max_tilt_after_fail) sm->max_tilt_after_fail = tilt;
  if (x[8] < sm->min_z) sm->min_z = x[8];
  if (e2 > fl->e2_max) fl->e2_max = e2;
  if (t + 1e-12 >= fl->t_window) {
    if (e2 > fl->e2_max_last) fl->e2_max_last = e2;
    if (v2 > fl->v2_max_last) fl->v2_max_last = v2;
  }
  fl->e2_final = e2;
  sm->t_end = t;
  if (fl->k == w->n_samples) return 0;
  draw_noise(w, &fl->rng, fl->nz); /* the next sample's noise (independent of the state) */
  return 1;
}

/* The motors over the flight's next RK4 step (exact in time): the thrusts
 * delivered at its start (fd), middle (d_mid) and end (d_end). */
static void flight_motors(rl_flight* fl) {
  motors_step(&fl->motors, fl->cmd, fl->f, fl->f_start, fl->f_mid, fl->w->dt);
  delivered(fl->w, fl->failed, fl->f_start, fl->fd);
  delivered(fl->w, fl->failed, fl->f_mid, fl->d_mid);
  delivered(fl->w, fl->failed, fl->f, fl->d_end);
}

/* One RK4 step of the flight alone (either motor model). */
static void flight_step(rl_flight* fl) {
  const rl_world_config* w = fl->w;
  if (w->staircase_motors) {
    motors_staircase(&fl->motors, 1.0 - fl->motors.decay_end, fl->cmd, fl->f, w->dt);
    delivered(w, fl->failed, fl->f, fl->fd);
    rl_world_plant_rk4(w->params, fl->x, fl->fd, w->dt);
  } else {
    flight_motors(fl);
    rl_world_plant_rk4_u(w->params, fl->x, fl->fd, fl->d_mid, fl->d_end, w->dt);
  }
}

/* after the sample's plant: the next sample's time */
static void flight_next(rl_flight* fl) {
  ++fl->k;
  fl->t = (double)fl->k * fl->Ts;
}

static long flight_end(rl_flight* fl) {
  fl->sm->max_error = sqrt(fl->e2_max);
  fl->sm->max_error_last = sqrt(fl->e2_max_last);
  fl->sm->max_speed_last = sqrt(fl->v2_max_last);
  fl->sm->final_error = sqrt(fl->e2_final);
  fl->sm->rows = fl->rows;
  fl->sm->status = fl->status;
  memcpy(fl->sm->x_end, fl->x, sizeof fl->x);
  return fl->rows;
}

/* a flight that flight_start did not start: a refused configuration keeps its
 * summary (RL_WORLD_BAD_CONFIG, nothing flown); a start outside the envelope ends */
static long flight_unstarted(rl_flight* fl) {
  return fl->sm->status == RL_WORLD_BAD_CONFIG ? 0 : flight_end(fl);
}

long rl_world_run(const rl_world_config* w, const rl_design* d, const double* x0,
                  const double* f0, double* log, double* meas_log, volatile const int* stop,
                  rl_world_summary* sm) {
  rl_flight fl;
  int s;
  if (!flight_start(&fl, w, d, x0, f0, log, meas_log, sm)) return flight_unstarted(&fl);
  while (flight_sample(&fl, stop)) {
    /* -- the plant over one sample -- */
    for (s = 0; s < w->steps_per_sample; ++s) {
      flight_step(&fl);
      if (!flying(w, fl.x, &fl.status)) break;
    }
    if (fl.status != RL_WORLD_OK) break;
    flight_next(&fl);
  }
  return flight_end(&fl);
}

/* flights the lanes can fly side by side: the same step and steps per sample,
 * the motors exact in time (the staircase flies alone) */
static int lanes_compatible(int n, const rl_world_config* const* w) {
  int i;
  for (i = 0; i < n; ++i)
    if (!config_ok(w[i]) || w[i]->staircase_motors || w[i]->dt != w[0]->dt ||
        w[i]->steps_per_sample != w[0]->steps_per_sample)
      return 0;
  return 1;
}

/* lane l of the lanes' layout (world_plant.h) from or to n values */
static void lane_put(double* lanes, int l, const double* v, int n) {
  int j;
  for (j = 0; j < n; ++j) lanes[j * RL_LANES + l] = v[j];
}

static void lane_get(const double* lanes, int l, double* v, int n) {
  int j;
  for (j = 0; j < n; ++j) v[j] = lanes[j * RL_LANES + l];
}

/* lane `to` a copy of lane `from` (a lane no flight uses integrates a flying one's step) */
static void lane_copy(double* lanes, int from, int to, int n) {
  int j;
  for (j = 0; j < n; ++j) lanes[j * RL_LANES + to] = lanes[j * RL_LANES + from];
}

int rl_world_run_lanes(int n, const rl_world_config* const* w, const rl_design* const* d,
                       const double* const* x0, const double* const* f0, volatile const int* stop,
                       rl_world_summary* const* sm) {
  rl_flight fl[RL_LANES];
  /* flight i in lane i: its true vehicle, state and the step's thrusts */
  double P[10 * RL_LANES], X[12 * RL_LANES], FA[4 * RL_LANES], FM[4 * RL_LANES], FE[4 * RL_LANES];
  int live[RL_LANES], i, s;
  if (n < 1 || n > RL_LANES || !w || !d || !x0 || !f0 || !sm) return 1;
  for (i = 0; i < n; ++i)
    if (!w[i] || !d[i] || !x0[i] || !f0[i] || !sm[i]) return 1;
  if (!lanes_compatible(n, w)) {
    for (i = 0; i < n; ++i) rl_world_run(w[i], d[i], x0[i], f0[i], NULL, NULL, stop, sm[i]);
    return 0;
  }
  for (i = 0; i < RL_LANES; ++i) live[i] = 0;
  for (i = 0; i < n; ++i) {
    if (!(live[i] = flight_start(&fl[i], w[i], d[i], x0[i], f0[i], NULL, NULL, sm[i])))
      flight_unstarted(&fl[i]);
    lane_put(P, i, w[i]->params, 10);
    lane_put(X, i, fl[i].x, 12);
  }
  for (;;) {
    int first = -1;
    for (i = 0; i < n; ++i)
      if (live[i] && !(live[i] = flight_sample(&fl[i], stop))) flight_end(&fl[i]);
    for (s = 0; s < w[0]->steps_per_sample; ++s) {
      for (i = 0, first = -1; i < n; ++i)
        if (live[i]) {
          flight_motors(&fl[i]);
          lane_put(FA, i, fl[i].fd, 4);
          lane_put(FM, i, fl[i].d_mid, 4);
          lane_put(FE, i, fl[i].d_end, 4);
          if (first < 0) first = i;
        }
      if (first < 0) break;
      for (i = 0; i < RL_LANES; ++i)
        if (i >= n || !live[i]) { /* an idle lane flies a copy of a flying one (finite, cheap) */
          lane_copy(P, first, i, 10);
          lane_copy(X, first, i, 12);
          lane_copy(FA, first, i, 4);
          lane_copy(FM, first, i, 4);
          lane_copy(FE, first, i, 4);
        }
      rl_world_plant_rk4_soa(P, X, FA, FM, FE, w[0]->dt);
      for (i = 0; i < n; ++i)
        if (live[i]) {
          lane_get(X, i, fl[i].x, 12);
          if (!flying(w[i], fl[i].x, &fl[i].status)) {
            live[i] = 0;
            flight_end(&fl[i]);
          }
        }
    }
    if (first < 0) break; /* (every flight ended; one that ends in a step is seen here next time) */
    for (i = 0; i < n; ++i)
      if (live[i]) flight_next(&fl[i]);
  }
  return 0;
}

long rl_layout_sizeof(int which) {
  switch (which) {
    case 0: return (long)sizeof(rl_design);
    case 1: return (long)sizeof(rl_inner_design);
    case 2: return (long)sizeof(rl_controller);
    case 3: return (long)sizeof(rl_world_config);
    case 4: return (long)sizeof(rl_world_summary);
    default: return -1;
  }
}

const char* rl_log_column_names(void) { return RL_LOG_COLUMN_NAMES; }

const char* rl_precision(void) {
#ifdef RL_FLOAT
  return "float";
#else
  return "double";
#endif
}
