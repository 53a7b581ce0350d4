/* size_probe.c: what the controller adds to a Cortex-M4 image.
 *
 * Built twice with the same start-up code: without RL_PROBE_CONTROLLER (an
 * empty main) and with it (rl_init, a hand-over to a rotor chosen at run
 * time, rl_step in both modes), so that every part of the controller that a
 * firmware can reach is linked: the difference of the two images is the
 * controller's flash and RAM, libm parts included.
 */
#ifdef RL_PROBE_CONTROLLER
#include "rl_design.h"

static rl_controller probe_ctl;
volatile rl_real probe_meas[12];
volatile rl_real probe_cmd[4];
volatile int probe_rotor = 2;

int main(void) {
  rl_real meas[12];
  rl_real cmd[4];
  rl_real hold[3] = {0, 0, 2};
  int i, k, status = rl_init(&probe_ctl, hold, 0);
  for (k = 0; k < 2; ++k) {
    if (k == 1) {
      status |= rl_report_failure(&probe_ctl, probe_rotor);
    }
    for (i = 0; i < 12; ++i) {
      meas[i] = probe_meas[i];
    }
    if (rl_step(&probe_ctl, meas, cmd) < 0) {
      status = 1;
    }
    for (i = 0; i < 4; ++i) {
      probe_cmd[i] = cmd[i];
    }
  }
  return status < 0 ? 1 : 0;
}
#else
int main(void) {
  return 0;
}
#endif
