/* world_plant.c: the verification plant for the world, always in double.
 *
 * A translation unit of its own: CasADi's units share the casadi_real macro,
 * so the plant (double) and the onboard laws (float in a float build) must
 * never be included in the same file. */
#include "plant_api.h"
#include "world_plant.h"

int rl_world_plant(const double x[12], const double f[4], const double params[10], double xdot[12]) {
  return plant_eval(x, f, params, xdot);
}
