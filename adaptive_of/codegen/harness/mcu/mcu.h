/* What the replay program needs from the bare-metal side (startup.c, measure.c). */
#ifndef AOF_MCU_H
#define AOF_MCU_H

#include <stdint.h>

#include "replay_controller.h"

/* SysTick, polled: a 24-bit down-counter on the processor clock. */
#define AOF_SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define AOF_SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define AOF_SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define AOF_SYST_MASK 0x00FFFFFFu

typedef void (*aof_step_fn)(aof_state *s, const int32_t counts[AOF_NY], aof_real u[AOF_NU]);

void aof_exit(int ok);
/* Same signature as the step and does nothing: the calibration of the measurement. */
void aof_empty_step(aof_state *s, const int32_t counts[AOF_NY], aof_real u[AOF_NU]);
/* Exactly 2 * n instructions (subs + bne per turn): the instructions-per-tick check. */
void aof_spin(uint32_t n);

#endif
