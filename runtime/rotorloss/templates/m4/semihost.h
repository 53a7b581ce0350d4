/* semihost.h: the two semihosting services the bundle's Cortex-M4 images use. */
#ifndef RL_SEMIHOST_H
#define RL_SEMIHOST_H

/* Stop the program: the debugger (QEMU) exits with `status` (SYS_EXIT_EXTENDED). */
void rl_semihost_exit(int status) __attribute__((noreturn));

/* Write a NUL-terminated string to the debugger's stdout (SYS_WRITE0). */
void rl_semihost_write(const char* text);

#endif /* RL_SEMIHOST_H */
