/* world.h: the verification world around the onboard controller.
 *
 * The world has its own vehicle (the true plant, which may differ from the
 * controller's design), motors, sensors and failures, and calls the
 * controller only through its public API (rotorloss.h), once per controller
 * period:
 *
 *   plant: generated `plant` (12 states, gyroscopic moment), fixed-step RK4;
 *   motors, exact in time: a first-order lag tau_motor towards the saturated
 *     command, its rate limited to rate_limit, in closed form over each RK4
 *     step (world.c), whose stages read the thrust of their own times; a failed
 *     rotor keeps fail_fraction of its thrust from t_fail on (0: complete loss);
 *   sensors, per controller sample: white noise on attitude, body rates,
 *     position and velocity, a constant gyro bias, a latency of whole samples;
 *   failure report: at t_report the world tells the controller which rotor
 *     failed (an oracle with a detection delay), if report is set.
 *
 * Layout rule as in rotorloss.h (the Python runtime reads these structs). */
#ifndef ROTORLOSS_WORLD_H
#define ROTORLOSS_WORLD_H

#include "rotorloss.h"
#include "world_plant.h"

/* the per-sample log: one source for the column names (Python reads this) */
#define RL_LOG_COLUMN_NAMES                                                                      \
  "t,phi,theta,psi,p,q,r,x,y,z,vx,vy,vz,f1,f2,f3,f4,phi_ref,theta_ref,r_ref,f1_cmd,f2_cmd,"      \
  "f3_cmd,f4_cmd,v1,v2,v3,mode,x_ref,y_ref,z_ref"
#define RL_LOG_COLUMNS 31

#define RL_WORLD_MAX_WAYPOINTS 8

#define RL_WORLD_OK 0
#define RL_WORLD_LOST_CONTROL 1
#define RL_WORLD_CRASHED 2
#define RL_WORLD_BAD_CONFIG 3
#define RL_WORLD_INTERRUPTED 4

typedef struct {
  double params[10];  /* true vehicle [m, g, Ixx, Izz, l, d, kr, kt, IR, b] */
  double f_min;       /* true motors (N, N, N/s) */
  double f_max;
  double rate_limit;
  double tau_motor;   /* first-order thrust lag (s); 0: none */
  double dt;          /* RK4 step (s) */
  int steps_per_sample; /* RK4 steps per controller period */
  long n_samples;     /* controller samples to fly */
  double tilt_limit;  /* |phi| or |theta| beyond: lost control (rad) */
  int check_ground;   /* z < 0: crashed */
  int fail_rotor;     /* 0: no failure; 1..4 */
  double t_fail;      /* s */
  double fail_fraction; /* thrust the failed rotor keeps (0: complete loss) */
  int report;         /* 1: report the failure to the controller at t_report (oracle) */
  double t_report;    /* s */
  double noise_attitude; /* standard deviations per sample (rad, rad/s, m, m/s) */
  double noise_rate;
  double noise_position;
  double noise_velocity;
  double gyro_bias[3];   /* constant body-rate bias (rad/s) */
  int latency_samples;   /* the controller sees the measurement of this many samples ago */
  long seed;             /* sensor-noise seed */
  double hold[3];        /* rl_init position (m) */
  double yaw;            /* rl_init yaw (rad) */
  int has_target;        /* 1: rl_set_target(target) after rl_init */
  double target[3];
  int attitude_only;     /* 1: rl_set_attitude_reference(att_ref) (inner loop only) */
  double att_ref[3];
  int seed_thrusts;      /* after rl_init, rl_set_thrust_estimate of: 0 nothing, 1 the thrusts the
                          * motors start at (f0, delivered), 2 f_seed (the controller's own
                          * values: its design's allocation, whatever the true limits) */
  double f_seed[4];
  double window;         /* summary: the last `window` seconds (s) */
  double ramp_until;     /* > 0: until then the set point moves from ramp_from at ramp_rate, fed
                          * forward as a velocity (a commanded climb or cruise), then
                          * rl_set_target(target) and no velocity feedforward */
  double ramp_from[3];   /* m */
  double ramp_rate[3];   /* m/s */
  double accel_at;       /* >= 0: from then on the guidance feeds accel forward
                          * (rl_set_feedforward; a manoeuvre); < 0: never */
  double accel[3];       /* m/s^2, Earth frame */
  int n_waypoints;       /* position steps: rl_set_target(waypoint[i]) at waypoint_t[i] */
  double waypoint_t[RL_WORLD_MAX_WAYPOINTS];
  double waypoint[RL_WORLD_MAX_WAYPOINTS * 3];
  int staircase_motors;  /* 1: the motor model of the integration study's comparison, the
                          * thrust moved once per RK4 step (lag 1 - exp(-dt / tau), the
                          * rate limit's rate_limit dt) and held over it; 0: exact in time */
} rl_world_config;

/* What a flight comes to, computed on the fly (no log needed). */
typedef struct {
  long rows;             /* samples flown (logged rows) */
  int status;            /* RL_WORLD_* */
  int declared_rotor;    /* the rotor the controller handed over to (0: none) */
  double declared_at;    /* s (-1: never) */
  double t_end;          /* s */
  double x_end[12];
  double max_tilt;       /* max(|phi|, |theta|) over the flight (rad) */
  double max_tilt_after_fail; /* from t_fail on (rad) */
  double min_z;          /* m */
  double z_at_fail;      /* m */
  double vz_at_fail;     /* m/s: vertical speed when the rotor fails */
  double tilt_at_fail;   /* rad: the body z axis from the vertical, acos(cos phi cos theta), at the failure */
  double max_error;      /* largest distance from the controller's position set point (m) */
  double max_error_last; /* ... over the last `window` seconds (m) */
  double max_speed_last; /* largest speed over the last `window` seconds (m/s) */
  double final_error;    /* m */
  long ctl_errors;       /* rl_step calls that returned an error */
  int sched_end;         /* the controller's scheduled inner-loop design at the end, an index into
                          * its schedule (its telemetry; -1: never fault tolerant) */
  int sched_switches;    /* how often the schedule moved */
} rl_world_summary;

/* Fly: x0 (12) and f0 (4 actual thrusts). log: NULL or (n_samples + 1) rows
 * of RL_LOG_COLUMNS; meas_log: NULL or (n_samples + 1) rows of the 12
 * measurements handed to the controller.  `stop` (may be NULL) is polled
 * every sample: non-zero ends the flight with RL_WORLD_INTERRUPTED.
 * Returns the number of samples flown; the summary is always filled. */
long rl_world_run(const rl_world_config* w, const rl_design* d, const double* x0,
                  const double* f0, double* log, double* meas_log, volatile const int* stop,
                  rl_world_summary* summary);

/* rl_world_run for n (1..RL_LANES, world_plant.h) flights side by side, metrics
 * only: flight i is w[i], d[i], x0[i], f0[i] and its summary sm[i], each the
 * same bit for bit as its own rl_world_run's (the lanes step the plants
 * together; every other part of a flight is its own).  Flights of different
 * steps or steps per sample, or with the staircase motors, fly one after the
 * other.  Returns 0, or 1 (nothing flown) for n outside 1..RL_LANES or a NULL
 * pointer. */
int rl_world_run_lanes(int n, const rl_world_config* const* w, const rl_design* const* d,
                       const double* const* x0, const double* const* f0, volatile const int* stop,
                       rl_world_summary* const* sm);

/* RK4 with constant thrusts f: `steps` steps of h from x (in place). */
int rl_world_rk4(const double params[10], double x[12], const double f[4], double h, long steps);

/* The motors' thrust t after a step's start (0 < t <= dt) from thrust f0 under
 * the held command cmd, for w's motors (f_min, f_max, rate_limit, tau_motor):
 * for tests and tools.  Returns 1 (out untouched) for t outside (0, dt] or
 * motors the world refuses, else 0. */
int rl_world_motor_thrust(const rl_world_config* w, double f0, double cmd, double t, double* out);

/* The first n standard normal draws of the sensor noise's stream for `seed`
 * (the sensors scale them by their sigma, in their order): for tests and
 * tools.  Returns 1 for n < 0 or a NULL out, else 0. */
int rl_world_normal_draws(unsigned long long seed, long n, double* out);

/* sizeof of the shared structs, in this build (layout check from Python):
 * 0 rl_design, 1 rl_inner_design, 2 rl_controller, 3 rl_world_config,
 * 4 rl_world_summary; -1 otherwise. */
long rl_layout_sizeof(int which);
/* the log's column names (RL_LOG_COLUMN_NAMES) and the precision ("double" or "float") */
const char* rl_log_column_names(void);
const char* rl_precision(void);

#endif
