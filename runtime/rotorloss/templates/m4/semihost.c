/* semihost.c: ARM semihosting calls (bkpt 0xab, r0 = operation, r1 = argument). */
#include <stdint.h>

#include "semihost.h"

#define RL_SYS_WRITE0 0x04u
#define RL_SYS_EXIT_EXTENDED 0x20u
#define RL_ADP_STOPPED_APPLICATION_EXIT 0x20026u

static uint32_t rl_semihost_call(uint32_t op, const void* arg) {
  register uint32_t r0 __asm__("r0") = op;
  register const void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

void rl_semihost_exit(int status) {
  uint32_t block[2];
  block[0] = RL_ADP_STOPPED_APPLICATION_EXIT;
  block[1] = (uint32_t)status;
  (void)rl_semihost_call(RL_SYS_EXIT_EXTENDED, block);
  for (;;) {
  }
}

void rl_semihost_write(const char* text) {
  (void)rl_semihost_call(RL_SYS_WRITE0, text);
}
