/* Bare-metal start-up for the replay image under QEMU (MPS2 boards): the vector table,
 * a Reset_Handler that enables the FPU, copies .data, clears .bss and runs main(), and
 * the semihosting exit. Hand-written for adaptive-of; a vendor project replaces this file
 * with its CMSIS start-up. newlib's crt0 is not used: with rdimon it hung under QEMU. */
#include <stdint.h>

#include "mcu.h"

extern uint32_t __data_load[], __data_start[], __data_end[], __bss_start[], __bss_end[];
extern uint32_t __stack_top[];
extern int main(void);
extern void initialise_monitor_handles(void);

void Reset_Handler(void);
void Default_Handler(void);

/* The table the core reads at reset: initial stack pointer, then the handlers. Only the
 * 16 system exceptions: the replay uses no peripheral interrupt (SysTick is polled). */
__attribute__((section(".vectors"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)__stack_top,     (uintptr_t)Reset_Handler,   (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, 0u,
    0u,                         0u,                         0u,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, 0u,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
};

/* Semihosting SYS_EXIT (0x18): ADP_Stopped_ApplicationExit (0x20026) makes QEMU exit 0,
 * any other reason exits 1, so a fault or a failed replay is visible in the exit status. */
void aof_exit(int ok) {
  register uint32_t r0 __asm__("r0") = 0x18u;
  register uint32_t r1 __asm__("r1") = ok ? 0x20026u : 0x20023u;
  __asm__ volatile("bkpt 0xab" : : "r"(r0), "r"(r1) : "memory");
  for (;;) {
  }
}

/* Any fault ends the run with a failing exit status instead of hanging until the timeout. */
void Default_Handler(void) { aof_exit(0); }

void Reset_Handler(void) {
  uint32_t *src = __data_load, *dst = __data_start;
#if defined(__ARM_FP)
  /* CPACR: full access to CP10 and CP11 before the first floating-point instruction;
   * without it the first VLDR/VADD takes a UsageFault (NOCP). A core without an FPU has no CPACR. */
  *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
  __asm__ volatile("dsb\n\tisb" : : : "memory");
#endif
  while (dst < __data_end) *dst++ = *src++;
  for (dst = __bss_start; dst < __bss_end;) *dst++ = 0u;
  initialise_monitor_handles(); /* newlib rdimon: stdout through semihosting */
  aof_exit(main() == 0);
}
