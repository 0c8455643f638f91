/* Calibration helpers of the replay image, in their own translation unit so that the
 * compiler cannot inline them into the measured call site. */
#include "mcu.h"

#if AOF_FRAME
void aof_empty_step(aof_state *s, const int32_t *counts, aof_real *u) {
  (void)s;
  (void)counts;
  (void)u;
}
#else
aof_real aof_empty_step(aof_state *s, int32_t counts) {
  (void)s;
  (void)counts;
  return 0;
}
#endif

void aof_spin(uint32_t n) {
  /* Two instructions per turn, written in assembly so the count does not depend on the
   * compiler. */
  __asm__ volatile("1:\n\tsubs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}
