/* Embedding example: the robust linearizing law of rotor 2 from plain C.
 *
 * Build (from the repository root; nothing but the generated files):
 *   cc -std=c99 -O2 -Igenerated tests/c/embed_example.c generated/rotor2.c generated/plant.c -lm
 * Reads x_hat[5] and v[3] on stdin, prints u = u_eq + alpha + beta v, the four
 * thrusts and the verification-model derivative at that state.
 */
#include <stdio.h>

#include "plant_api.h"
#include "rotor2_api.h"

int main(void) {
  /* params = [m, g, Ixx, Izz, l, d, kr, kt, IR, b]: the paper's vehicle */
  const double params[10] = {0.5, 9.81, 5.9e-3, 1.16e-2, 0.255, 2.4e-3, 6e-3, 6e-3, 1.5e-5, 3.13e-5};
  double xh[5], v[3], alpha[3], beta[9], r_bar, u[3], f[4], x[12], xdot[12];
  int i, j;
  for (i = 0; i < 5; ++i)
    if (scanf("%lf", &xh[i]) != 1) return 2;
  for (i = 0; i < 3; ++i)
    if (scanf("%lf", &v[i]) != 1) return 2;

  if (rotor2_equilibrium_eval(params, &r_bar)) return 1;
  if (rotor2_alpha_eval(xh, params, alpha)) return 1;
  if (rotor2_beta_eval(xh, params, beta)) return 1;
  /* u = u_eq + alpha + beta v, u_eq = (m g, 0, kr r_bar); beta is column-major */
  u[0] = params[0] * params[1];
  u[1] = 0.0;
  u[2] = params[6] * r_bar;
  for (i = 0; i < 3; ++i) {
    u[i] += alpha[i];
    for (j = 0; j < 3; ++j) u[i] += beta[i + 3 * j] * v[j];
  }
  if (rotor2_allocation_eval(u, params, f)) return 1;

  /* x = [phi, theta, psi, p, q, r, x, y, z, vx, vy, vz] */
  for (i = 0; i < 12; ++i) x[i] = 0.0;
  x[0] = xh[0]; x[1] = xh[1]; x[3] = xh[2]; x[4] = xh[3]; x[5] = xh[4] + r_bar;
  if (plant_eval(x, f, params, xdot)) return 1;

  printf("r_bar %.17g\n", r_bar);
  printf("u %.17g %.17g %.17g\n", u[0], u[1], u[2]);
  printf("f %.17g %.17g %.17g %.17g\n", f[0], f[1], f[2], f[3]);
  printf("xdot");
  for (i = 0; i < 12; ++i) printf(" %.17g", xdot[i]);
  printf("\n");
  return 0;
}
