/* example.c: the baked controller in a firmware loop (here: one second of a hover). */
#include <stdio.h>

#include "rl_design.h"

int main(void) {
  rl_controller ctl; /* all controller state: caller-owned, no heap */
  const rl_real hold[3] = {0, 0, 2}; /* hold 2 m above the origin */
  /* meas = (phi, theta, psi, p, q, r, x, y, z, vx, vy, vz): here a perfect hover */
  rl_real meas[12] = {0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0};
  rl_real f[4]; /* thrust commands (N) */
  int k, mode = rl_init(&ctl, hold, 0);
  for (k = 0; k < RL_DESIGN_RATE_HZ && mode >= 0; ++k) { /* 1 s at the design rate */
    /* firmware: wait for the period timer, read the sensors into meas */
    if (k == RL_DESIGN_RATE_HZ / 2) {
      rl_report_failure(&ctl, 2); /* the detector says: rotor 2 has stopped */
    }
    mode = rl_step(&ctl, meas, f); /* firmware: send f to the motor controllers */
  }
  printf("mode %d, thrusts %.4f %.4f %.4f %.4f N\n", mode, (double)f[0], (double)f[1],
         (double)f[2], (double)f[3]);
  return mode >= 0 ? 0 : 1;
}
