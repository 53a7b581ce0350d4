/* fly_raw: fly the world once from raw struct images written by Python
 * (design.bin = rl_design, world.bin = rl_world_config), for sanitizer runs.
 * Prints: rows status declared_rotor.
 * With a third argument N (1..RL_LANES): then flies N copies of the world,
 * copy i with seed + i and i more samples, side by side (rl_world_run_lanes),
 * and prints "lanes" and how many of their summaries equal the copy's own
 * rl_world_run's byte for byte. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "world.h"

static int read_exact(const char* path, void* dst, size_t n) {
  FILE* fh = fopen(path, "rb");
  size_t got;
  if (!fh) return 1;
  got = fread(dst, 1, n, fh);
  fclose(fh);
  return got != n;
}

int main(int argc, char** argv) {
  static rl_design design;
  static rl_world_config world;
  rl_world_summary summary;
  double x0[12] = {0}, f0[4], *log, *meas;
  long rows;
  int i;
  if ((argc != 3 && argc != 4) || read_exact(argv[1], &design, sizeof design) ||
      read_exact(argv[2], &world, sizeof world)) {
    fprintf(stderr, "usage: fly_raw design.bin world.bin [N] (struct images of this build)\n");
    return 2;
  }
  for (i = 0; i < 3; ++i) x0[6 + i] = world.hold[i];
  for (i = 0; i < 4; ++i) f0[i] = 0.25 * world.params[0] * world.params[1];
  log = malloc(sizeof(double) * RL_LOG_COLUMNS * (size_t)(world.n_samples + 1));
  meas = malloc(sizeof(double) * 12 * (size_t)(world.n_samples + 1));
  if (!log || !meas) return 2;
  rows = rl_world_run(&world, &design, x0, f0, log, meas, 0, &summary);
  printf("%ld %d %d\n", rows, summary.status, summary.declared_rotor);
  if (argc == 4) {
    static rl_world_config w[RL_LANES];
    rl_world_summary lane_sm[RL_LANES], own;
    const rl_world_config* wp[RL_LANES];
    const rl_design* dp[RL_LANES];
    const double* xp[RL_LANES];
    const double* fp[RL_LANES];
    rl_world_summary* sp[RL_LANES];
    int n = atoi(argv[3]), same = 0;
    if (n < 1 || n > RL_LANES) return 2;
    for (i = 0; i < n; ++i) {
      w[i] = world;
      w[i].seed += i;
      w[i].n_samples += i;
      wp[i] = &w[i];
      dp[i] = &design;
      xp[i] = x0;
      fp[i] = f0;
      sp[i] = &lane_sm[i];
    }
    if (rl_world_run_lanes(n, wp, dp, xp, fp, 0, sp) != 0) return 3;
    for (i = 0; i < n; ++i) {
      rl_world_run(&w[i], &design, x0, f0, NULL, NULL, 0, &own);
      same += !memcmp(&own, &lane_sm[i], sizeof own);
    }
    printf("lanes %d\n", same);
  }
  free(log);
  free(meas);
  return 0;
}
