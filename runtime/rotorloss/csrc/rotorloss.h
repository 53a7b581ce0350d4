/* rotorloss.h: the onboard flight controller of a quadrotor that may lose a rotor.
 *
 * One C99 module, compiled from this same source in the simulator and in the
 * exported firmware bundle.  It knows only its design (an rl_design: the
 * design vehicle model, the discretized loop-shaping blocks, the gains) and
 * the measurements it is handed each sample; it never sees the plant.
 *
 *   healthy (4 rotors): derived feedback linearization of (phi, theta, psi, z)
 *     with a position loop;
 *   fault tolerant (after rl_report_failure or the onboard detector; with
 *     pitch_frame, a loss of rotor 2 or 4 flown in the frame reflected across
 *     y = -x, where it is a loss of rotor 1 or 3): the
 *     outer loop (Eqs. 29b, 31) -> (phi_d, theta_d, r_d); the inner loop
 *     (loop-shaping blocks W2, Ks, W1 in Hanus form) -> v; the robust
 *     feedback-linearizing law u = u_eq + alpha(x_hat) + beta(x_hat) v
 *     (Eq. 21); the allocation to three rotors; saturation to [f_min, f_max].
 *   anti-windup: the realized input is predicted from the controller's own
 *     actuator model (f_min, f_max, rate limit of the design), never read
 *     from the vehicle.
 *
 * Precision: rl_real is float when RL_FLOAT is defined, double otherwise; one
 * precision per build.  No malloc, no mutable globals: all state lives in the
 * caller-owned rl_controller.
 *
 * Layout rule (the Python runtime reads the structs below from this file):
 * one field per line, types int, long or rl_real or an rl_* struct typedef
 * defined above, array sizes as products of integer literals and RL_*
 * macros.  Matrices are row-major, packed with their actual sizes from the
 * start of the array: entry (i, k) of an r x c matrix is at [i * c + k].
 */
#ifndef ROTORLOSS_H
#define ROTORLOSS_H

#ifdef RL_FLOAT
typedef float rl_real;
#define RL_C(x) x##f /* a literal of the build's precision */
#else
typedef double rl_real;
#define RL_C(x) x
#endif

#include "rl_laws_api.h" /* generated/onboard/<precision>: RL_LAW_NK and the law functions */

/* capacity of the inner-loop blocks (override at build time for a tight bundle) */
#ifndef RL_NK_MAX
#define RL_NK_MAX 12 /* order of Ks */
#endif
#ifndef RL_NW1_MAX
#define RL_NW1_MAX 5 /* order of W1 */
#endif
#ifndef RL_NW2_MAX
#define RL_NW2_MAX 1 /* order of W2 */
#endif
#define RL_NY_MAX 5 /* measured outputs of the inner loop: 3 or 5 (x_hat) */
#ifndef RL_DET_N_MAX
#define RL_DET_N_MAX 32 /* longest residual window of the failure detector (samples) */
#endif
#define RL_NW_MAX 3 /* shaped inputs w, v = S w */
/* non-zero entries of the sparse blocks [A B; C D] of Ks and of W1 (at most
 * (n + outputs) x (n + inputs)); an exported bundle compiles them tight */
#ifndef RL_KS_NNZ_MAX
#define RL_KS_NNZ_MAX 255
#endif
#ifndef RL_W1_NNZ_MAX
#define RL_W1_NNZ_MAX 64
#endif
/* gain scheduling on the hover spin: designs per failed rotor, and the
 * non-zero entries of the state maps between neighbouring designs */
#ifndef RL_NSCHED_MAX
#define RL_NSCHED_MAX 6
#endif
#ifndef RL_MAP_NNZ_MAX
#define RL_MAP_NNZ_MAX 576
#endif

/* the largest measured yaw (rad) rl_step takes: an unwrapped yaw may grow, by
 * whole turns, up to this (~16 years at 2 turns per second) */
#define RL_YAW_MAX RL_C(1.0e9)

/* modes (rl_step's return value when >= 0) and errors (< 0) */
#define RL_MODE_HEALTHY 0
#define RL_MODE_FAULT_TOLERANT 1
#define RL_ERR_NONFINITE (-1) /* a measurement is NaN or inf (or |psi| >= RL_YAW_MAX): safe command */
#define RL_ERR_SINGULAR (-2)  /* |phi| or |theta| too close to pi/2 for the law: safe command */
#define RL_ERR_ARG (-3)       /* bad argument (rotor index, design) */

/* One non-zero entry of a sparse state-space block. */
typedef struct {
  rl_real val;
  int col; /* column in [state; input] */
} rl_entry;

/* One failed rotor's fault-tolerant inner loop (discretized, Tustin). */
typedef struct {
  int ny;  /* 3: y = (phi, theta, r - r_bar); 5: y = x_hat (state feedback) */
  int nw;  /* size of the shaped input w; v = S w */
  int nw2; /* order of W2 */
  int nks; /* order of Ks */
  int nw1; /* order of W1 */
  int w2_folded; /* 1: a static W2 (= N) is folded into Ks_B, Ks_D: z = y - ref */
  rl_real r_bar; /* spinning-hover yaw rate (rad/s), Eq. 22a */
  rl_real u_eq[3]; /* (m g, 0, kr r_bar) */
  rl_real W2_A[RL_NW2_MAX * RL_NW2_MAX];
  rl_real W2_B[RL_NW2_MAX * RL_NY_MAX];
  rl_real W2_C[RL_NY_MAX * RL_NW2_MAX];
  rl_real W2_D[RL_NY_MAX * RL_NY_MAX];
  rl_real N[RL_NY_MAX * RL_NY_MAX]; /* reference gain W2(1): z = W2 y - N ref */
  /* Ks and W1 (Hanus form: A - B D^-1 C, B D^-1, C, D) as sparse [A B; C D]:
   * rows 0..n-1 give the next state, rows n.. the output, from the vector
   * [state; input]; compressed rows: row i holds the entries row[i] ..
   * row[i+1]-1 (columns ascending, exact zeros left out).  Ks has one
   * block per scheduled design k (rl_design.nsched): its nks + nw + 1 row
   * pointers start at ks_row[k * (nks + nw + 1)], into the one ks[] pool */
  int ks_row[RL_NSCHED_MAX * RL_NK_MAX + RL_NSCHED_MAX * RL_NW_MAX + RL_NSCHED_MAX];
  rl_entry ks[RL_KS_NNZ_MAX];
  rl_real sched_r_bar[RL_NSCHED_MAX]; /* the hover spin design k linearizes about (rad/s) */
  /* Ks's state from design k to k + 1 (map 2k) and from k + 1 to k (map
   * 2k + 1): nks rows each, row pointers from map_row[m * (nks + 1)] */
  int map_row[2 * RL_NSCHED_MAX * RL_NK_MAX + 2 * RL_NSCHED_MAX];
  rl_entry map[RL_MAP_NNZ_MAX];
  int w1_row[RL_NW1_MAX + RL_NW_MAX + 1];
  rl_entry w1[RL_W1_NNZ_MAX];
  rl_real S[3 * RL_NW_MAX];     /* 3 x nw */
  rl_real Spinv[RL_NW_MAX * 3]; /* nw x 3, pseudo-inverse of S */
} rl_inner_design;

/* Everything the controller knows: baked into firmware, or filled by the simulator. */
typedef struct {
  rl_real Ts;             /* controller period (s); rl_step is called once per period */
  rl_real params[10];     /* design vehicle model [m, g, Ixx, Izz, l, d, kr, kt, IR, b] */
  rl_real k[RL_LAW_NK];   /* parameter-only constants of the generated laws */
  rl_real f_min;          /* the controller's model of its actuators (N, N, N/s) */
  rl_real f_max;
  rl_real rate_limit;
  rl_real motor_lag;      /* 1 - exp(-Ts / tau_motor) of the controller's motor model (1: no lag) */
  rl_real tilt_max_law;   /* |phi|, |theta| beyond which the law is refused (rad) */
  /* parameter-only quantities of the loops below, precomputed (no division per step) */
  rl_real inv_g;          /* 1 / g */
  rl_real kt_over_m;      /* k_t / m: drag compensation of the position loops (Eqs. 30f, 32) */
  rl_real md_over_kr;     /* m d / k_r: u~3 -> spin set point (Eq. 29b) */
  rl_real lift_max;       /* 2 f_max / m: what the two rotors of a failed pair can lift */
  /* healthy law: PD on the linearized (phi, theta, psi, z), PD + I position loop */
  rl_real kp_att;
  rl_real kd_att;
  rl_real kp_att_boost;   /* stiffer attitude gains once an Euler rate passes att_boost_rate */
  rl_real kd_att_boost;
  rl_real att_boost_rate; /* rad/s (0: never); back to kp_att once max(|p|, |q|) is below half of it */
  int att_boost_departing; /* 1: it engages only while that rate moves its angle away from the set point */
  int mixer_priority;     /* 1: the healthy command saturates by priority (collective and tilt
                           * torques first, yaw last); 0: each rotor clipped on its own */
  rl_real kp_yaw;
  rl_real kd_yaw;
  rl_real kp_pos;
  rl_real kd_pos;
  rl_real ki_pos;
  rl_real kp_alt;
  rl_real kd_alt;
  rl_real ki_alt;
  rl_real tilt_ref_max_healthy; /* rad */
  /* both position loops: a = kd (v_ref - v) + ki int(e), v_ref = clamp(pv e, +-v_max):
   * the PID kp e - kd v + ki int(e) with pv = kp / kd, and a speed limit (0: none) */
  rl_real pv_pos;
  rl_real pv_alt;
  rl_real pv_xy;
  rl_real pv_z;
  rl_real ipv_pos;    /* 1 / pv_*: the speed error in position units, for the integrators */
  rl_real ipv_alt;
  rl_real ipv_xy;
  rl_real ipv_z;
  rl_real v_max_xy;   /* m/s */
  rl_real v_max_z;    /* m/s: the fault-tolerant loop's vertical limit */
  rl_real v_up_healthy;   /* m/s: the healthy law's climb limit (0: none) */
  rl_real v_down_healthy; /* m/s: the healthy law's descent limit (0: none) */
  rl_real descent_accel; /* m/s^2: fault tolerant, far above the target: descend at up to sqrt(2 a e) (0: v_max_z) */
  /* outer loop of the fault-tolerant mode: PID at (s + w)^3 per axis */
  rl_real kp_xy;
  rl_real kd_xy;
  rl_real ki_xy;
  rl_real kp_z;
  rl_real kd_z;
  rl_real ki_z;
  rl_real tilt_ref_max; /* rad */
  rl_real spin_band;    /* transient part of u~3: within +-spin_band g */
  rl_real trim_band;    /* hover trim (the integral) of u~3: within +-trim_band g */
  rl_real spin_slew;    /* the spin set point moves at most this fast (rad/s^2); 0: a step */
  rl_real int_zone_xy;  /* m: the horizontal integrators run only within this of the target, per axis (0: always) */
  rl_real ref_washout;  /* rad/s: the fault-tolerant tilt set points' washout in the spinning (yawed)
                         * frame, a first-order high-pass at this corner (0: off) */
  rl_real wash_k;       /* its gain per outer sample, 1 / (1 + ref_washout * outer period) */
  int outer_every;      /* the outer loop runs every outer_every samples */
  int torque_priority;  /* 1: a saturating working pair keeps its difference (the kept torque) */
  int pitch_frame;      /* 1: the lost axis is always the middle (pitch) angle: rotors 2 and 4 are
                         * flown in the reflected frame by the loops of rotors 1 and 3 (rotorloss.c) */
  int spin_hold;        /* 1: while the altitude loop asks for more lift, the spin slew holds the
                         * measured spin instead of braking it */
  int trim_rise;        /* 1: with the transient part of u~3 at the spin band's top, the hover
                         * trim goes on integrating while its integrand asks for more lift (below
                         * the target, or sinking faster than the descent's limit; within the
                         * trim band) */
  rl_real f_pair_max;   /* N: ... above this thrust (f_max less the margin the model may overstate) */
  /* the working pair's thrust ceiling learned in flight (fault-tolerant mode,
   * after a healthy flight that measured the weight): over each window of
   * ceil_block samples the vertical speed's change against the change the
   * thrust model predicts; a shortfall while the pair's model sits steady
   * and high is a true ceiling below f_max.  The thrust model clips at the
   * ceiling and the pair shifts below it, keeping its difference */
  int ceil_enable;      /* 1: learn the ceiling */
  int ceil_block;       /* samples per window (a multiple of outer_every) */
  int ceil_start;       /* fault-tolerant sample of the first window's start (off the outer samples) */
  rl_real ceil_span;    /* s: the window, ceil_block Ts */
  rl_real ceil_check;   /* N: the pair's higher model thrust above which a shortfall is judged */
  rl_real ceil_shortfall; /* N: a total-thrust shortfall below this is noise or model error */
  rl_real ceil_steady;  /* N: the pair's model moved less than this over the window */
  rl_real ceil_floor;   /* N: the ceiling never goes below this */
  rl_real ceil_leak;    /* N per window: the ceiling creeps back up towards f_max */
  rl_real ceil_w_alpha; /* the healthy weight's low-pass gain per sample */
  long ceil_w_samples;  /* healthy samples before the weight is trusted */
  int weight_trim;      /* 1 (needs ceil_enable; with a trim band and ki_z): a vehicle the healthy flight
                         * measured lighter than the model starts its hover trim at
                         * (W / (m g) - 1) g, its hover spin's weight factor, at the hand-over
                         * (heavier: at 0, as without) */
  /* onboard failure detection (healthy mode): the body-rate change over the
   * last det_window samples against the change the model predicts from the
   * commanded thrusts; a rotor whose signature explains the residual */
  int det_enable;       /* 1: detect and hand over by itself */
  int det_window;       /* samples in the residual window (<= RL_DET_N_MAX) */
  int det_persist;      /* consecutive samples the decision must hold */
  rl_real det_ratio;    /* residual along a rotor's signature / that of its complete loss */
  rl_real det_model_error; /* part of the predicted change the model may miss */
  rl_real det_min_thrust;  /* N: a rotor commanded below this is not judged */
  rl_real det_noise;    /* rad/s: residual floor (sensor noise) */
  rl_real l_over_Ixx;   /* l / I_xx */
  rl_real kr_over_Ixx;  /* k_r / I_xx (rotational drag) */
  rl_real gyro_coupling; /* (I_zz - I_xx) / I_xx */
  /* gain scheduling of the fault-tolerant inner loop on the hover spin: the
   * outer loop's trim settles at (rho - 1) g, rho = the hover spin over the
   * model's r_bar; design k was made at rho = s_k (ascending), flown from
   * sched_home at the hand-over, left for k + 1 once rho > sched_up[k] and
   * for k - 1 once rho < sched_down[k] */
  int nsched;           /* designs per rotor (1: no scheduling) */
  int sched_home;
  rl_real sched_up[RL_NSCHED_MAX];
  rl_real sched_down[RL_NSCHED_MAX];
  rl_real k_sched[RL_NSCHED_MAX * RL_LAW_NK]; /* the generated laws' constants of each design */
  rl_inner_design inner[4]; /* one per failed rotor 1..4 */
} rl_design;

/* The controller: caller-owned, filled by rl_init / rl_init_design. */
typedef struct {
  const rl_design* design;
  int mode;          /* RL_MODE_HEALTHY or RL_MODE_FAULT_TOLERANT */
  int failed;        /* 0: none; 1..4: the rotor handed over to */
  int law_rotor;     /* the failure case whose loops fly: failed, or its reflection (pitch_frame) */
  int attitude_only; /* 1: inner loop only, references att_ref (paper Sec. IV.A) */
  long samples;      /* rl_step calls since rl_init */
  long samples_ft;   /* rl_step calls since the hand-over */
  rl_real hold[3];   /* position set point (m) */
  rl_real vel_ff[3]; /* healthy position loops' feedforward: velocity (m/s) ... */
  rl_real acc_ff[3]; /* ... and acceleration (m/s^2), Earth frame */
  rl_real yaw_hold;  /* healthy yaw set point (rad) */
  rl_real att_ref[3];  /* attitude-only references: phi_d, theta_d, r_d (rad, rad, rad/s) */
  rl_real ref[3];      /* inner references in use: phi_d, theta_d, r_d (absolute; in the
                        * reflected frame while law_rotor != failed) */
  rl_real oi[3];       /* outer-loop integrators */
  rl_real hi[3];       /* healthy position-loop integrators */
  int att_boost;       /* 1: the stiff attitude gains are in use */
  rl_real v[3];        /* last linearizing-law input v (in the frame the law flies) */
  rl_real r_cmd;       /* slewed spin set point (rad/s) */
  int r_cmd_set;       /* spin slew: 0 not started, 1 slewing down from the measured r (or holding
                        * it, spin_hold), 2 done */
  rl_real xw2[RL_NW2_MAX];
  int sched;         /* the scheduled design flying (0 .. nsched - 1) */
  rl_real ks_x[RL_NK_MAX + RL_NY_MAX]; /* Ks: its state, then its input z this sample */
  rl_real w1_x[RL_NW1_MAX + RL_NW_MAX]; /* W1 (Hanus): its state, then its input */
  rl_real f_cmd[4];  /* last thrust command (N) */
  rl_real f_est[4];  /* the controller's model of the realized thrusts (N) */
  /* failure detector */
  rl_real det_rate[RL_DET_N_MAX * 2];  /* measured (p, q), ring */
  rl_real det_pred[RL_DET_N_MAX * 2];  /* predicted change of (p, q) over each sample, ring */
  rl_real det_thrust[RL_DET_N_MAX * 4]; /* thrust model over each sample, ring */
  int det_head;        /* next slot */
  long det_filled;     /* samples in the rings */
  int det_candidate;   /* rotor the residual points to (0: none) */
  int det_count;       /* consecutive samples it did */
  int detected;        /* 1: the hand-over came from the detector */
  rl_real det_score;   /* last residual / complete-loss residual of the candidate */
  /* the working pair's learned ceiling (rl_design.ceil_*) */
  rl_real ceil_f;      /* N: the ceiling (f_max until a shortfall lowers it) */
  rl_real ceil_w;      /* N: the weight the healthy flight carried (its thrust model, low-passed) */
  rl_real ceil_vz_lp;  /* m/s: the healthy vertical speed, low-passed as ceil_w */
  rl_real ceil_vz_last; /* m/s: the last one it took */
  rl_real ceil_g_w;    /* g / W, the weight W from ceil_w, frozen at the hand-over (0: none measured) */
  rl_real ceil_vz0;    /* the window's first sample: the measured vertical speed, ... */
  rl_real ceil_tc0;    /* ... the thrust model's sum times cos(phi) cos(theta), ... */
  rl_real ceil_c0;     /* ... cos(phi) cos(theta), ... */
  rl_real ceil_pair[2]; /* ... and the working pair's model thrusts */
  int ceil_started;    /* 1: a window has begun (0 again after a refused sample) */
  long ceil_count;     /* fault-tolerant samples to the next window's first */
  /* the tilt set points' washout (ref_washout): its last input and output, (u~1, u~2) / u~3
   * before the bound */
  rl_real wash_in[2];
  rl_real wash_out[2];
} rl_controller;

/* Start healthy, holding `position` (m) and `yaw` (rad), with design `d`. */
int rl_init_design(rl_controller* ctl, const rl_design* d, const rl_real position[3], rl_real yaw);
#ifdef RL_BAKED_DESIGN
/* The same with the design baked into this build (exported bundles). */
int rl_init(rl_controller* ctl, const rl_real position[3], rl_real yaw);
#endif
/* Position set point (m). */
int rl_set_target(rl_controller* ctl, const rl_real target[3]);
/* Feedforward of the healthy position loops along a trajectory through the
 * set point (Earth frame, e.g. from a trajectory generator): `vel` (m/s) is
 * added to their speed command (then speed-limited), `accel` (m/s^2) to their
 * acceleration command (the horizontal part then tilt-limited; the vertical
 * part is not limited).  Healthy mode only: refused (RL_ERR_ARG) once fault
 * tolerant; rl_report_failure clears both. */
int rl_set_feedforward(rl_controller* ctl, const rl_real vel[3], const rl_real accel[3]);
/* Rotor 1..4 has stopped: hand over to the fault-tolerant loops now. */
int rl_report_failure(rl_controller* ctl, int rotor);
/* Fly the inner loop only, with references (phi_d, theta_d, r_d) (paper Sec. IV.A): the
 * vehicle's own angles, so the failed rotor's own law flies (no reflection). */
int rl_set_attitude_reference(rl_controller* ctl, const rl_real ref[3]);
/* Seed the actuator model with known thrusts (N), e.g. from ESC telemetry at start-up. */
int rl_set_thrust_estimate(rl_controller* ctl, const rl_real f[4]);
/* The inner references in use, (phi_d, theta_d, r_d), in the vehicle's own
 * ZYX angles (ctl->ref holds them in the frame the loops fly). */
int rl_references(const rl_controller* ctl, rl_real ref[3]);
/* One controller period: meas = (phi, theta, psi, p, q, r, x, y, z, vx, vy, vz),
 * thrust_cmd in N within [f_min, f_max].  Returns the mode the command was
 * computed in, or a negative RL_ERR_* with a safe command (the last finite
 * command).  When the onboard detector declares a failure during a call, that
 * call's command is still the healthy law's and ctl->mode is already
 * RL_MODE_FAULT_TOLERANT: the fault-tolerant loop flies from the next call. */
int rl_step(rl_controller* ctl, const rl_real meas[12], rl_real thrust_cmd[4]);

#endif /* ROTORLOSS_H */
