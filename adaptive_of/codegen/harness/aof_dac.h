/* The DAC's rule, written once: round to the nearest code, saturate to [lo, hi]; a NaN gives 0.
 * Included by the target loop (loop_io.h) and by the plant FMU (fmu_plant.c); its Python twin is
 * adaptive_of/core/quantize.py's dac(), held to this file by tests/codegen/test_dac_rule.py. */
#ifndef AOF_DAC_H
#define AOF_DAC_H

#include <math.h>

static double aof_dac(double u, double lo, double hi) {
  double code;
  if (u != u) return 0.0;
  code = floor(u + 0.5);
  if (code > hi) code = hi;
  if (code < lo) code = lo;
  return code;
}

#endif
