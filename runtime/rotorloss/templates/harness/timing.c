/* timing.c: wall time of rl_step on the host over a recorded sequence.
 *
 * Replays replay_data.h REPEATS times (fresh rl_init each time) and times
 * every rl_step with CLOCK_MONOTONIC; prints the median, 99th percentile
 * and maximum over all timed steps in ns, and the mean of the fastest pass
 * (whole pass / samples, clock overhead excluded).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "rl_design.h"
#include "replay_data.h"

#define REPEATS 21

static long long ns_between(const struct timespec* a, const struct timespec* b) {
  return (long long)(b->tv_sec - a->tv_sec) * 1000000000LL + (long long)(b->tv_nsec - a->tv_nsec);
}

static int cmp_ll(const void* a, const void* b) {
  long long x = *(const long long*)a, y = *(const long long*)b;
  return (x > y) - (x < y);
}

static long long step_ns[REPEATS * RL_REPLAY_N];

static int replay(rl_controller* ctl, long long* per_step, volatile rl_real* sink) {
  rl_real cmd[4];
  struct timespec t0, t1;
  long k;
  int status = rl_init(ctl, rl_replay_hold, rl_replay_yaw);
#ifdef RL_REPLAY_HAS_TARGET
  status |= rl_set_target(ctl, rl_replay_target);
#endif
#ifdef RL_REPLAY_HAS_THRUST0
  status |= rl_set_thrust_estimate(ctl, rl_replay_thrust0);
#endif
  for (k = 0; k < RL_REPLAY_N; ++k) {
    if (k == RL_REPLAY_FAIL_SAMPLE) {
      status |= rl_report_failure(ctl, RL_REPLAY_FAIL_ROTOR);
    }
    if (per_step) {
      clock_gettime(CLOCK_MONOTONIC, &t0);
    }
    if (rl_step(ctl, &rl_replay_meas[12 * k], cmd) < 0) {
      status = 1;
    }
    if (per_step) {
      clock_gettime(CLOCK_MONOTONIC, &t1);
      per_step[k] = ns_between(&t0, &t1);
    }
    *sink += cmd[0];
  }
  return status;
}

int main(void) {
  rl_controller ctl;
  volatile rl_real sink = 0;
  struct timespec t0, t1;
  long long best_pass = -1, pass;
  long n = (long)REPEATS * RL_REPLAY_N;
  int r, status = 0;
  for (r = 0; r < REPEATS; ++r) {
    status |= replay(&ctl, &step_ns[(long)r * RL_REPLAY_N], &sink);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    status |= replay(&ctl, NULL, &sink);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    pass = ns_between(&t0, &t1);
    if (best_pass < 0 || pass < best_pass) {
      best_pass = pass;
    }
  }
  qsort(step_ns, (size_t)n, sizeof step_ns[0], cmp_ll);
  printf("median_ns %lld\np99_ns %lld\nmax_ns %lld\nmean_best_pass_ns %.1f\nsteps %ld\n",
         step_ns[n / 2], step_ns[(n * 99) / 100], step_ns[n - 1],
         (double)best_pass / (double)RL_REPLAY_N, n);
  return status == 0 ? 0 : 2;
}
