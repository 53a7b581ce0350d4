/* rotorloss verification-model simulator: the whole closed loop in C.
 *
 * Plant: generated `plant` (12 states, gyroscopic moment), fixed-step RK4.
 * Actuators, per integration step: saturation [f_min, f_max], then thrust
 * rate limit |df/dt| <= rate_limit; the failed rotor at 0.
 * Controller, every steps_per_sample steps (zero-order hold):
 *   y = (phi, theta, r - r_bar), ref = (phi_d, theta_d, r_d - r_bar)
 *   z   = W2 y - N ref                  (W2 discrete LTI, N = W2(1))
 *   u_s = Ks z                          (the reference error passes the low-pass
 *                                        Ks before W1's lead: no derivative kick)
 *   w   = W1 u_s, in Hanus form driven by the realized w (anti-windup)
 *   v   = S w                           (S = I, or the input directions that
 *                                        keep the opposite rotor at zero)
 *   u   = u_eq + alpha(x_hat) + beta(x_hat) v,  f_cmd = allocation(u)
 * All matrices row-major (numpy C order). */
#ifndef ROTORLOSS_SIM_H
#define ROTORLOSS_SIM_H

#define RL_LOG_COLUMNS 31

enum { RL_OK = 0, RL_LOST_CONTROL = 1, RL_CRASHED = 2, RL_BAD_CONFIG = 3 };

typedef struct {
  int n, m, p;             /* states, inputs, outputs */
  const double *A, *B, *C, *D;
} rl_lti;

typedef struct {
  int rotor;               /* failed rotor 1..4 */
  long n_samples;          /* controller samples to run */
  int steps_per_sample;    /* RK4 steps per controller sample */
  double dt;               /* RK4 step (s) */
  double params[10];       /* [m, g, Ixx, Izz, l, d, kr, kt, IR, b] */
  double f_min, f_max, rate_limit;
  double tilt_limit;       /* |phi| or |theta| beyond: lost control (rad) */
  int check_ground;        /* z < 0: crashed */
  rl_lti W2, Ks, W1h;      /* W1h: Hanus form, A - B D^-1 C, B D^-1, C, D */
  const double *N;         /* ny x ny reference gain W2(1) */
  int ny;                  /* 3: y = (phi, theta, r - r_bar); 5: y = x_hat (state feedback) */
  int nw;                  /* size of the shaped input w; v = S w */
  const double *S, *Spinv; /* 3 x nw and nw x 3 (S = I for the full-input design) */
  /* outer loop (mode 1): position references -> (phi_d, theta_d, r_d) */
  int outer;
  double target[3];
  double kp_xy, kd_xy, ki_xy, kp_z, kd_z, ki_z;
  double tilt_ref_max, outer_period;  /* outer loop runs every outer_period s */
  double spin_band;        /* |u~3 / g - 1| <= spin_band: r_d within that band of r_bar */
  double ref_const[3];     /* mode 0: constant inner references */
  /* failure scenario: healthy flight under the nominal law until t_fail,
   * rotor `rotor` stops at t_fail, the fault-tolerant loops take over at
   * t_fail + detect_delay (their states start from zero then). */
  int failure;
  double t_fail, detect_delay;
  double kp_att, kd_att, kp_pos, kd_pos, kp_alt, kd_alt;
  double kp_yaw, kd_yaw;
} rl_sim_config;

/* The outer loop's set points (phi_d, theta_d, r_d - r_bar) for state x:
 * Eqs. 29b, 31; integrators oi[3] advanced by h.  Exposed for tests. */
void rl_outer_references(const rl_sim_config* cfg, const double* x, double r_bar, double* oi,
                         double h, double* ref);

/* Runs the loop from x0 (12) and f0 (4 actual thrusts). The work arrays hold
 * the controller states (zeros at start) and are updated in place.
 * log: n_samples + 1 rows of RL_LOG_COLUMNS doubles: t, x[12], f[4],
 * phi_ref, theta_ref, r_ref, f_cmd[4], v[3], mode (0 nominal, 1 fault
 * tolerant), target[3].
 * Returns the number of rows written; *status one of RL_*. */
long rl_simulate(const rl_sim_config* cfg, const double* x0, const double* f0,
                 double* xw2, double* xks, double* xw1, double* log, int* status);

#endif
