/* The controller's single-precision sine/cosine and arctangent kernels
 * (static in csrc/rotorloss.c), exposed for tests/test_pitch_frame.py. */
#include "rotorloss.c"

void rl_test_sin_cos(float x, float* s, float* c);
float rl_test_atan_ratio(float y, float x);

void rl_test_sin_cos(float x, float* s, float* c) { sin_cos(x, s, c); }
float rl_test_atan_ratio(float y, float x) { return atan_ratio(y, x); }
