/* world_plant.h: the world's access to the double verification plant
 * (world_plant.c).  Includes no CasADi header, so it mixes with either build
 * of the onboard laws. */
#ifndef ROTORLOSS_WORLD_PLANT_H
#define ROTORLOSS_WORLD_PLANT_H

/* One classical RK4 step of h (s) of the generated plant with constant thrusts f (in place). */
void rl_world_plant_rk4(const double params[10], double x[12], const double f[4], double h);

#endif
