/* startup.c: reset and vector table of the Cortex-M4F (QEMU mps2-an386).
 *
 * Reset: copy .data from flash, zero .bss, enable the FPU (CPACR bits 20-23,
 * then dsb; isb) before any floating-point instruction, run main and hand its
 * return value to the debugger as the exit status (semihosting).  Symbols
 * come from mps2_an386.ld.  With -DRL_SEMIHOSTING_STDIO (link with
 * --specs=rdimon.specs) stdio reaches the debugger's console: printf works
 * in main and is flushed before the exit.
 */
#include <stdint.h>
#ifdef RL_SEMIHOSTING_STDIO
#include <stdio.h>
void initialise_monitor_handles(void);
#endif

#include "semihost.h"

extern uint32_t __data_load__;
extern uint32_t __data_start__;
extern uint32_t __data_end__;
extern uint32_t __bss_start__;
extern uint32_t __bss_end__;
extern uint32_t __stack_top__;

int main(void);
void rl_reset_handler(void);
void rl_default_handler(void);

typedef void (*rl_vector)(void);

/* Initial stack pointer, then the 15 system exception handlers. */
struct rl_vector_table {
  uint32_t* initial_sp;
  rl_vector handlers[15];
};

__attribute__((section(".vectors"), used)) const struct rl_vector_table rl_vectors = {
  &__stack_top__,
  {rl_reset_handler,   /* reset */
   rl_default_handler, /* NMI */
   rl_default_handler, /* hard fault */
   rl_default_handler, /* memory management fault */
   rl_default_handler, /* bus fault */
   rl_default_handler, /* usage fault */
   0, 0, 0, 0,         /* reserved */
   rl_default_handler, /* SVCall */
   rl_default_handler, /* debug monitor */
   0,                  /* reserved */
   rl_default_handler, /* PendSV */
   rl_default_handler} /* SysTick */
};

#define RL_CPACR (*(volatile uint32_t*)0xE000ED88u)

void rl_reset_handler(void) {
  const uint32_t* src = &__data_load__;
  uint32_t* dst = &__data_start__;
  while (dst < &__data_end__) {
    *dst++ = *src++;
  }
  for (dst = &__bss_start__; dst < &__bss_end__; ++dst) {
    *dst = 0u;
  }
  RL_CPACR |= 0xFu << 20; /* CP10, CP11: full access */
  __asm__ volatile("dsb\n\tisb" ::: "memory");
#ifdef RL_SEMIHOSTING_STDIO
  {
    int status;
    initialise_monitor_handles();
    status = main();
    (void)fflush(stdout);
    rl_semihost_exit(status);
  }
#else
  rl_semihost_exit(main());
#endif
}

/* Any fault: leave QEMU with status 99 (never hang a test). */
void rl_default_handler(void) {
  rl_semihost_exit(99);
}
