/* replay.c: feed a recorded measurement sequence to rl_step, print the commands.
 *
 * The same file runs on the host and on the Cortex-M4 (QEMU, semihosting
 * stdio), so the two builds of one bundle can be compared command by
 * command.  replay_data.h (written by the rotorloss tests and bench) holds
 * RL_REPLAY_N samples of the 12 measurements, the hold position, yaw and
 * initial thrusts, and the sample before which the failure is reported.
 *
 * Output: "sizeof <bytes>", on the M4 "stack <bytes>" (high-water of main +
 * rl_step), "calibrate", then one line per sample: the mode and the four
 * thrusts as the hexadecimal bits of rl_real (exact).  rl_mark_begin and
 * rl_mark_end bracket every rl_step for the instruction counter.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "rl_design.h"
#include "replay_data.h"

void rl_mark_begin(void) __attribute__((noinline));
void rl_mark_end(void) __attribute__((noinline));
void rl_mark_begin(void) { __asm__ volatile("" ::: "memory"); }
void rl_mark_end(void) { __asm__ volatile("" ::: "memory"); }

static rl_real replay_cmd[RL_REPLAY_N][4];
static int replay_mode[RL_REPLAY_N];
static rl_controller replay_ctl;

#ifdef __arm__
extern uint32_t __stack_limit__;
extern uint32_t __stack_top__;
#define RL_PAINT 0xA5A5A5A5u

/* Fill the free stack below this frame with a pattern. */
static void __attribute__((noinline)) paint_stack(void) {
  volatile uint32_t* p = &__stack_limit__;
  volatile uint32_t* below = (volatile uint32_t*)__builtin_frame_address(0) - 64;
  while (p < below) {
    *p++ = RL_PAINT;
  }
}

/* Bytes of stack ever used (from the top of RAM down to the deepest write). */
static unsigned long stack_used(void) {
  const volatile uint32_t* p = &__stack_limit__;
  while (*p == RL_PAINT) {
    ++p;
  }
  return (unsigned long)((const volatile uint8_t*)&__stack_top__ - (const volatile uint8_t*)p);
}
#endif

static void print_real(rl_real v) {
#ifdef RL_FLOAT
  uint32_t u;
  memcpy(&u, &v, sizeof u);
  printf(" %08lx", (unsigned long)u);
#else
  uint64_t u;
  memcpy(&u, &v, sizeof u);
  printf(" %08lx%08lx", (unsigned long)(u >> 32), (unsigned long)(u & 0xffffffffu));
#endif
}

int main(void) {
  long k;
  int i;
  int status;
#ifdef __arm__
  paint_stack();
#endif
  for (i = 0; i < 3; ++i) { /* the counter's baseline: the markers alone */
    rl_mark_begin();
    rl_mark_end();
  }
  status = rl_init(&replay_ctl, rl_replay_hold, rl_replay_yaw);
#ifdef RL_REPLAY_HAS_TARGET
  status |= rl_set_target(&replay_ctl, rl_replay_target);
#endif
#ifdef RL_REPLAY_HAS_THRUST0
  status |= rl_set_thrust_estimate(&replay_ctl, rl_replay_thrust0);
#endif
  for (k = 0; k < RL_REPLAY_N; ++k) {
    if (k == RL_REPLAY_FAIL_SAMPLE) {
      status |= rl_report_failure(&replay_ctl, RL_REPLAY_FAIL_ROTOR);
    }
    rl_mark_begin();
    replay_mode[k] = rl_step(&replay_ctl, &rl_replay_meas[12 * k], replay_cmd[k]);
    rl_mark_end();
  }
#ifdef RL_REPLAY_SWITCH_PROBE
  /* the fault-tolerant samples a short recording does not reach: a move of
   * the hover-spin schedule down and back up (the outer loop's trim set past
   * the threshold, on a sample between outer-loop samples), each bracketed
   * like the flight's; the counter reads them after the flight's samples */
  if (replay_ctl.mode == RL_MODE_FAULT_TOLERANT && replay_ctl.design->nsched > 1 &&
      replay_ctl.sched > 0) {
    const rl_design* d = replay_ctl.design;
    const rl_real* last = &rl_replay_meas[12 * (RL_REPLAY_N - 1)];
    rl_real probe_cmd[4];
    int move;
    for (move = 0; move < 2; ++move) {
      const int from = replay_ctl.sched;
      const rl_real rho = move == 0 ? d->sched_down[from] - RL_C(0.01) : d->sched_up[from] + RL_C(0.01);
      int spare = d->outer_every; /* at most this many samples to a non-outer one */
      while (replay_ctl.samples_ft % d->outer_every != d->outer_every - 1 && spare-- > 0) {
        status |= rl_step(&replay_ctl, last, probe_cmd) < 0;
      }
      status |= spare < 0;
      replay_ctl.oi[2] = (rho - RL_C(1.0)) * d->params[1] / d->ki_z;
      rl_mark_begin();
      status |= rl_step(&replay_ctl, last, probe_cmd) < 0;
      rl_mark_end();
      status |= replay_ctl.sched == from;
    }
  }
#endif
  printf("sizeof %lu\n", (unsigned long)sizeof(rl_controller));
#ifdef __arm__
  printf("stack %lu\n", stack_used());
#endif
  for (k = 0; k < RL_REPLAY_N; ++k) {
    printf("%d", replay_mode[k]);
    for (i = 0; i < 4; ++i) {
      print_real(replay_cmd[k][i]);
    }
    printf("\n");
  }
  return status == 0 ? 0 : 2;
}
