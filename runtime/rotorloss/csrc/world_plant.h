/* world_plant.h: the world's access to the double verification plant
 * (world_plant.c).  Includes no CasADi header, so it mixes with either build
 * of the onboard laws. */
#ifndef ROTORLOSS_WORLD_PLANT_H
#define ROTORLOSS_WORLD_PLANT_H

/* One classical RK4 step of h (s) of the generated plant with constant thrusts f (in place). */
void rl_world_plant_rk4(const double params[10], double x[12], const double f[4], double h);

/* One classical RK4 step of h with time-varying thrusts: f0 at the start, f_mid
 * at h/2 (stages 2 and 3), f_end at h (stage 4). */
void rl_world_plant_rk4_u(const double params[10], double x[12], const double f0[4],
                          const double f_mid[4], const double f_end[4], double h);

/* Flights whose plants one call steps side by side (world_plant.c). */
#define RL_LANES 4

/* rl_world_plant_rk4_u for RL_LANES flights at once, on the lanes' layout:
 * value j of lane l at [j * RL_LANES + l] of P (10 values: params), X (12:
 * the state, in place), F0, FM, FE (4: the thrusts at the step's start,
 * middle and end); every lane is stepped, each lane's step the same bits as
 * its own rl_world_plant_rk4_u's. */
void rl_world_plant_rk4_soa(const double* P, double* X, const double* F0, const double* FM,
                            const double* FE, double h);

/* 1 when rl_world_plant_rk4_soa runs on vectors (an AVX2 build), 0 when
 * it steps each lane in turn. */
int rl_world_lanes_vector(void);

/* sin x and cos x as the plant evaluates them (world_plant.c): for tests. */
void rl_world_sin_cos(double x, double* s, double* c);

#endif
