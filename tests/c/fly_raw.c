/* fly_raw: fly the world once from raw struct images written by Python
 * (design.bin = rl_design, world.bin = rl_world_config), for sanitizer runs.
 * Prints: rows status declared_rotor. */
#include <stdio.h>
#include <stdlib.h>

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
  if (argc != 3 || read_exact(argv[1], &design, sizeof design) ||
      read_exact(argv[2], &world, sizeof world)) {
    fprintf(stderr, "usage: fly_raw design.bin world.bin (struct images of this build)\n");
    return 2;
  }
  for (i = 0; i < 3; ++i) x0[6 + i] = world.hold[i];
  for (i = 0; i < 4; ++i) f0[i] = 0.25 * world.params[0] * world.params[1];
  log = malloc(sizeof(double) * RL_LOG_COLUMNS * (size_t)(world.n_samples + 1));
  meas = malloc(sizeof(double) * 12 * (size_t)(world.n_samples + 1));
  if (!log || !meas) return 2;
  rows = rl_world_run(&world, &design, x0, f0, log, meas, 0, &summary);
  printf("%ld %d %d\n", rows, summary.status, summary.declared_rotor);
  free(log);
  free(meas);
  return 0;
}
