/* rotorloss closed-loop simulator (see sim.h). */
#include <math.h>
#include <string.h>

#include "sim.h"
#include "nominal_api.h"
#include "plant_api.h"
#include "rotor1_api.h"
#include "rotor2_api.h"
#include "rotor3_api.h"
#include "rotor4_api.h"

typedef int (*rl_law)(const double*, const double*, double*);
typedef int (*rl_param_fn)(const double*, double*);

typedef struct {
  rl_law alpha, beta, allocation;
  rl_param_fn equilibrium;
} rl_case;

static const rl_case CASES[4] = {
    {rotor1_alpha_eval, rotor1_beta_eval, rotor1_allocation_eval, rotor1_equilibrium_eval},
    {rotor2_alpha_eval, rotor2_beta_eval, rotor2_allocation_eval, rotor2_equilibrium_eval},
    {rotor3_alpha_eval, rotor3_beta_eval, rotor3_allocation_eval, rotor3_equilibrium_eval},
    {rotor4_alpha_eval, rotor4_beta_eval, rotor4_allocation_eval, rotor4_equilibrium_eval},
};

#define RL_MAX_N 64

static double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }
static double fmin_d(double a, double b) { return a < b ? a : b; }

/* out = C x + D in */
static void lti_output(const rl_lti* s, const double* x, const double* in, double* out) {
  int i, k;
  for (i = 0; i < s->p; ++i) {
    double acc = 0.0;
    for (k = 0; k < s->n; ++k) acc += s->C[i * s->n + k] * x[k];
    for (k = 0; k < s->m; ++k) acc += s->D[i * s->m + k] * in[k];
    out[i] = acc;
  }
}

/* x <- A x + B in */
static void lti_update(const rl_lti* s, double* x, const double* in) {
  double xn[RL_MAX_N];
  int i, k;
  for (i = 0; i < s->n; ++i) {
    double acc = 0.0;
    for (k = 0; k < s->n; ++k) acc += s->A[i * s->n + k] * x[k];
    for (k = 0; k < s->m; ++k) acc += s->B[i * s->m + k] * in[k];
    xn[i] = acc;
  }
  memcpy(x, xn, sizeof(double) * (size_t)s->n);
}

/* one step of a discrete LTI block */
static void lti_step(const rl_lti* s, double* x, const double* in, double* out) {
  lti_output(s, x, in, out);
  lti_update(s, x, in);
}

/* Solve the 3x3 system M z = r (M column-major, as CasADi returns it). */
static int solve3(const double* Mcm, const double* r, double* z) {
  double a[3][4];
  int i, j, k;
  for (i = 0; i < 3; ++i) {
    for (j = 0; j < 3; ++j) a[i][j] = Mcm[i + 3 * j];
    a[i][3] = r[i];
  }
  for (k = 0; k < 3; ++k) {
    int piv = k;
    for (i = k + 1; i < 3; ++i)
      if (fabs(a[i][k]) > fabs(a[piv][k])) piv = i;
    if (a[piv][k] == 0.0) return 1;
    if (piv != k)
      for (j = 0; j < 4; ++j) {
        double t = a[k][j];
        a[k][j] = a[piv][j];
        a[piv][j] = t;
      }
    for (i = k + 1; i < 3; ++i) {
      double f = a[i][k] / a[k][k];
      for (j = k; j < 4; ++j) a[i][j] -= f * a[k][j];
    }
  }
  for (i = 2; i >= 0; --i) {
    double acc = a[i][3];
    for (j = i + 1; j < 3; ++j) acc -= a[i][j] * z[j];
    z[i] = acc / a[i][i];
  }
  return 0;
}

/* The reduced inputs u from four thrusts (Eq. 4 rows of the inputs). */
static void inputs_from_thrusts(int rotor, const double* p, const double* f, double* u) {
  const double l = p[4], d = p[5];
  u[0] = f[0] + f[1] + f[2] + f[3];
  u[1] = (rotor == 2 || rotor == 4) ? l * (f[2] - f[0]) : l * (f[3] - f[1]);
  u[2] = d * (f[0] - f[1] + f[2] - f[3]);
}

/* failed: index of the stopped rotor (0..3), or -1 while all four work */
static void actuator_step(const rl_sim_config* c, int failed, const double* f_cmd, double* f,
                          double h) {
  int i;
  for (i = 0; i < 4; ++i) {
    double target = clamp(f_cmd[i], c->f_min, c->f_max);
    double step = clamp(target - f[i], -c->rate_limit * h, c->rate_limit * h);
    f[i] = (i == failed) ? 0.0 : clamp(f[i] + step, c->f_min, c->f_max);
  }
}

/* Healthy quadrotor: position PD -> small-angle attitude set points, and the
 * derived feedback linearization of (phi, theta, psi, z) (derive/nominal.py). */
static void nominal_control(const rl_sim_config* c, const double* x, double psi_d, double* ref,
                            double* f_cmd) {
  const double g = c->params[1];
  double y[4], dy[4], w[4], ax, ay, sp = sin(x[2]), cp = cos(x[2]);
  nominal_outputs_eval(x, c->params, y, dy);
  ax = c->kp_pos * (c->target[0] - x[6]) - c->kd_pos * x[9];
  ay = c->kp_pos * (c->target[1] - x[7]) - c->kd_pos * x[10];
  ref[0] = clamp((sp * ax - cp * ay) / g, -c->tilt_ref_max, c->tilt_ref_max);
  ref[1] = clamp((cp * ax + sp * ay) / g, -c->tilt_ref_max, c->tilt_ref_max);
  ref[2] = 0.0;
  w[0] = -c->kp_att * (y[0] - ref[0]) - c->kd_att * dy[0];
  w[1] = -c->kp_att * (y[1] - ref[1]) - c->kd_att * dy[1];
  /* yaw authority is small (tau_r = d (f1 - f2 + f3 - f4)): a slow yaw loop */
  w[2] = -c->kp_yaw * (y[2] - psi_d) - c->kd_yaw * dy[2];
  w[3] = c->kp_alt * (c->target[2] - y[3]) - c->kd_alt * dy[3];
  nominal_law_eval(x, w, c->params, f_cmd);
}

static void rk4(const double* p, double* x, const double* f, double h) {
  double k1[12], k2[12], k3[12], k4[12], xt[12];
  int i;
  plant_eval(x, f, p, k1);
  for (i = 0; i < 12; ++i) xt[i] = x[i] + 0.5 * h * k1[i];
  plant_eval(xt, f, p, k2);
  for (i = 0; i < 12; ++i) xt[i] = x[i] + 0.5 * h * k2[i];
  plant_eval(xt, f, p, k3);
  for (i = 0; i < 12; ++i) xt[i] = x[i] + h * k3[i];
  plant_eval(xt, f, p, k4);
  for (i = 0; i < 12; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static int healthy(const rl_sim_config* c, const double* x, int* status) {
  int i;
  for (i = 0; i < 12; ++i)
    if (!isfinite(x[i])) {
      *status = RL_LOST_CONTROL;
      return 0;
    }
  if (fabs(x[0]) > c->tilt_limit || fabs(x[1]) > c->tilt_limit) {
    *status = RL_LOST_CONTROL;
    return 0;
  }
  if (c->check_ground && x[8] < 0.0) {
    *status = RL_CRASHED;
    return 0;
  }
  return 1;
}

/* Outer loop (Sec. III.C.2): PID on the Earth-frame accelerations of Eqs.
 * (32a-b) and (30f), rotated by the measured yaw (Eq. 31), inverted through
 * Eq. (29b).  State: integrators oi[3]. */
void rl_outer_references(const rl_sim_config* c, const double* x, double r_bar, double* oi,
                         double h, double* ref) {
  const double* p = c->params;
  const double m = p[0], g = p[1], d = p[5], kr = p[6], kt = p[7];
  double e[3], a[3], ut3, ux, uy, sp, cp, u1, u2, tmax, lim;
  int i;
  for (i = 0; i < 3; ++i) e[i] = c->target[i] - x[6 + i];
  a[0] = c->kp_xy * e[0] - c->kd_xy * x[9] + c->ki_xy * oi[0] + kt / m * x[9];
  a[1] = c->kp_xy * e[1] - c->kd_xy * x[10] + c->ki_xy * oi[1] + kt / m * x[10];
  a[2] = c->kp_z * e[2] - c->kd_z * x[11] + c->ki_z * oi[2] + kt / m * x[11];
  /* Eq. 30f: u~3 = a_z + g; Eq. 29b: u~3 = kr x6d / (d m) */
  ut3 = a[2] + g;
  tmax = (2.0 * c->f_max) / m; /* what the healthy pair can lift */
  ut3 = clamp(ut3, (1.0 - c->spin_band) * g, fmin_d((1.0 + c->spin_band) * g, tmax));
  /* Eq. 31: (u~1, u~2) = R(psi)^T (uu1, uu2) */
  sp = sin(x[2]);
  cp = cos(x[2]);
  ux = a[0];
  uy = a[1];
  u1 = sp * ux - cp * uy;
  u2 = cp * ux + sp * uy;
  /* Eq. 29b: phi_d = u~1 / u~3, theta_d = u~2 / u~3 (bounded) */
  lim = c->tilt_ref_max;
  ref[0] = clamp(u1 / ut3, -lim, lim);
  ref[1] = clamp(u2 / ut3, -lim, lim);
  ref[2] = (r_bar > 0 ? 1.0 : -1.0) * ut3 * d * m / kr - r_bar; /* r_d - r_bar */
  /* conditional integration: no windup while a set point saturates */
  {
    int sat_xy = fabs(u1 / ut3) >= lim || fabs(u2 / ut3) >= lim;
    int sat_z = (a[2] + g) != ut3;
    if (!sat_xy) {
      oi[0] += h * e[0];
      oi[1] += h * e[1];
    }
    if (!sat_z) oi[2] += h * e[2];
  }
}

long rl_simulate(const rl_sim_config* c, const double* x0, const double* f0, double* xw2,
                 double* xks, double* xw1, double* log, int* status) {
  const rl_case* lc;
  double x[12], f[4], f_cmd[4], r_bar, u_eq[3], oi[3] = {0.0, 0.0, 0.0};
  double ref[3], y[5], yref[5], z[5], us[3], w[3], v[3] = {0.0, 0.0, 0.0}, alpha[3], beta[9];
  double u[3], xh[5], f_real[4], u_real[3], dv[3], v_real[3], w_real[3];
  double t = 0.0, Ts, outer_t = 0.0, psi_d;
  long k, rows = 0;
  int i, s, failed, tolerant;
  *status = RL_OK;
  if (c->rotor < 1 || c->rotor > 4 || c->W2.n > RL_MAX_N || c->Ks.n > RL_MAX_N ||
      c->W1h.n > RL_MAX_N || c->steps_per_sample < 1 || !(c->dt > 0.0) ||
      (c->ny != 3 && c->ny != 5) || c->nw < 1 || c->nw > 3 || c->W2.m != c->ny ||
      c->Ks.m != c->ny || c->Ks.p != c->nw || c->W1h.m != c->nw || c->W1h.p != c->nw) {
    *status = RL_BAD_CONFIG;
    return 0;
  }
  lc = &CASES[c->rotor - 1];
  lc->equilibrium(c->params, &r_bar);
  u_eq[0] = c->params[0] * c->params[1];
  u_eq[1] = 0.0;
  u_eq[2] = c->params[6] * r_bar;
  memcpy(x, x0, sizeof x);
  memcpy(f, f0, sizeof f);
  psi_d = x0[2];
  Ts = c->dt * c->steps_per_sample;
  memcpy(ref, c->ref_const, sizeof ref);
  failed = c->failure ? -1 : c->rotor - 1;
  if (failed >= 0) f[failed] = 0.0;
  if (!healthy(c, x, status)) return 0;

  for (k = 0; k <= c->n_samples; ++k) {
    if (c->failure && failed < 0 && t + 1e-12 >= c->t_fail) {
      failed = c->rotor - 1;
      f[failed] = 0.0; /* the rotor stops */
    }
    tolerant = !c->failure || t + 1e-12 >= c->t_fail + c->detect_delay;
    if (!tolerant) {
      /* -- healthy flight (and the detection delay): nominal law -- */
      nominal_control(c, x, psi_d, ref, f_cmd);
      for (i = 0; i < 3; ++i) v[i] = 0.0;
      outer_t = t;
    } else {
      /* -- fault-tolerant controller sample -- */
      if (c->outer && t + 1e-12 >= outer_t) {
        rl_outer_references(c, x, r_bar, oi, c->outer_period, ref);
        outer_t += c->outer_period;
      }
      xh[0] = x[0]; xh[1] = x[1]; xh[2] = x[3]; xh[3] = x[4]; xh[4] = x[5] - r_bar;
      if (c->ny == 5) {
        /* state feedback: an Earth-fixed tilt spins with p = q = 0 */
        memcpy(y, xh, sizeof xh);
        yref[0] = ref[0]; yref[1] = ref[1]; yref[2] = 0.0; yref[3] = 0.0; yref[4] = ref[2];
      } else {
        y[0] = xh[0]; y[1] = xh[1]; y[2] = xh[4];
        yref[0] = ref[0]; yref[1] = ref[1]; yref[2] = ref[2];
      }
      lti_step(&c->W2, xw2, y, z);
      for (i = 0; i < c->ny; ++i)
        for (s = 0; s < c->ny; ++s) z[i] -= c->N[c->ny * i + s] * yref[s];
      lti_step(&c->Ks, xks, z, us);
      lti_output(&c->W1h, xw1, us, w);
      for (i = 0; i < 3; ++i) {
        v[i] = 0.0;
        for (s = 0; s < c->nw; ++s) v[i] += c->S[c->nw * i + s] * w[s];
      }
      lc->alpha(xh, c->params, alpha);
      lc->beta(xh, c->params, beta);
      for (i = 0; i < 3; ++i)
        u[i] = u_eq[i] + alpha[i] + beta[i] * v[0] + beta[i + 3] * v[1] + beta[i + 6] * v[2];
      lc->allocation(u, c->params, f_cmd);
      /* realized thrust over the sample -> realized v (Hanus) */
      memcpy(f_real, f, sizeof f);
      actuator_step(c, failed, f_cmd, f_real, Ts);
      inputs_from_thrusts(c->rotor, c->params, f_real, u_real);
      for (i = 0; i < 3; ++i) dv[i] = u_real[i] - u_eq[i] - alpha[i];
      if (solve3(beta, dv, v_real)) memcpy(v_real, v, sizeof v);
      for (s = 0; s < c->nw; ++s)
        w_real[s] = c->Spinv[3 * s] * v_real[0] + c->Spinv[3 * s + 1] * v_real[1] +
                    c->Spinv[3 * s + 2] * v_real[2];
      lti_update(&c->W1h, xw1, w_real);
    }

    /* -- log this sample (state at t, thrusts applied from t) -- */
    {
      double* row = log + rows * RL_LOG_COLUMNS;
      row[0] = t;
      memcpy(row + 1, x, sizeof x);
      memcpy(row + 13, f, sizeof f);
      row[17] = ref[0];
      row[18] = ref[1];
      row[19] = tolerant ? ref[2] + r_bar : 0.0;
      memcpy(row + 20, f_cmd, sizeof f_cmd);
      memcpy(row + 24, v, sizeof v);
      row[27] = tolerant ? 1.0 : 0.0;
      row[28] = c->target[0];
      row[29] = c->target[1];
      row[30] = c->target[2];
      ++rows;
    }
    if (k == c->n_samples) break;
    /* -- plant over one sample -- */
    for (s = 0; s < c->steps_per_sample; ++s) {
      actuator_step(c, failed, f_cmd, f, c->dt);
      rk4(c->params, x, f, c->dt);
      if (!healthy(c, x, status)) return rows;
    }
    t = (double)(k + 1) * Ts;
  }
  return rows;
}
