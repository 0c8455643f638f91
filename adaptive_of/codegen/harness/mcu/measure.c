/* Calibration helpers of the replay image, in their own translation unit so that the
 * compiler cannot inline them into the measured call site. */
#include "mcu.h"

void aof_empty_step(aof_state *s, const int32_t counts[AOF_NY], aof_real u[AOF_NU]) {
  (void)s;
  (void)counts;
  u[0] = 0;
}

void aof_spin(uint32_t n) {
  /* Two instructions per turn, written in assembly so the count does not depend on the
   * compiler. */
  __asm__ volatile(".syntax unified\n1:\n\tsubs %0, %0, #1\n\tbne 1b" : "+l"(n) : : "cc");
}
