/* Time alpha + beta of one failure case in a C loop (bench/bench_inner_law.py).
 * Usage: loop_alpha_beta N REPEATS  -> one line per repeat: ns per evaluation */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include ROTOR_API_HEADER

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char** argv) {
  const double params[10] = {0.5, 9.81, 5.9e-3, 1.16e-2, 0.255, 2.4e-3, 6e-3, 6e-3, 1.5e-5, 3.13e-5};
  long n = argc > 1 ? atol(argv[1]) : 100000, i;
  int rep, repeats = argc > 2 ? atoi(argv[2]) : 7;
  double xh[5] = {0.075, 0.025, 0.03, 0.02, 0.738}, alpha[3], beta[9];
  volatile double sink = 0.0;
  for (rep = 0; rep < repeats; ++rep) {
    double t0 = now();
    for (i = 0; i < n; ++i) {
      xh[0] = 0.075 + 1e-9 * (double)i; /* defeat hoisting */
      ROTOR_ALPHA(xh, params, alpha);
      ROTOR_BETA(xh, params, beta);
      sink += alpha[0] + beta[0];
    }
    printf("%.3f\n", (now() - t0) / (double)n * 1e9);
  }
  return sink == 12345.0;
}
