/* world_plant.h: the world's access to the double verification plant
 * (world_plant.c).  Includes no CasADi header, so it mixes with either build
 * of the onboard laws. */
#ifndef ROTORLOSS_WORLD_PLANT_H
#define ROTORLOSS_WORLD_PLANT_H

int rl_world_plant(const double x[12], const double f[4], const double params[10], double xdot[12]);

#endif
