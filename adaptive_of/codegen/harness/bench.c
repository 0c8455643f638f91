/* Benchmark of the generated step: ns per call in a tight loop, median of repetitions.
 * Hand-written. Usage: bench STEPS REPS y xc[0] .. xc[NX-1]
 * Starts every repetition from the given operating point (a steady-state sample of the
 * closed loop) and feeds counts that advance as the rotor does at the reference speed. */
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#include "aof_controller.h"
#ifndef AOF_NU /* one command per position, unless the binding says otherwise */
#define AOF_NU AOF_NY
#endif

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  long steps, k;
  int reps, r, i;
  double per[64], sink = 0.0;
  aof_state start, s;
  if (argc != 4 + AOF_NX) {
    fprintf(stderr, "usage: %s STEPS REPS y xc[0..%d]\n", argv[0], AOF_NX - 1);
    return 2;
  }
  steps = strtol(argv[1], NULL, 10);
  reps = (int)strtol(argv[2], NULL, 10);
  if (steps < 1 || reps < 1 || reps > 64) return 2;
  aof_init(&start);
  for (i = 0; i < AOF_NX; ++i) start.xc[i] = (aof_real)strtod(argv[4 + i], NULL);
  start.started = 1;
  start.position[0] = 0;
  start.last_counts[0] = 0;
  start.r1_int = -(int64_t)strtod(argv[3], NULL); /* position error y at the first sample */
  start.r1_frac = 0;
  for (r = 0; r < reps; ++r) {
    double t0, t1;
    int32_t counts[AOF_NY] = {0};
    aof_real u[AOF_NU];
    memcpy(&s, &start, sizeof s);
    t0 = now_ns();
    for (k = 0; k < steps; ++k) {
      counts[0] += 30; /* 30000 counts/s at 1 kHz */
      aof_step(&s, counts, u);
      sink += (double)u[0];
    }
    t1 = now_ns();
    per[r] = (t1 - t0) / (double)steps;
  }
  qsort(per, (size_t)reps, sizeof per[0], cmp);
  printf("ns_per_step_median %.3f\nns_per_step_min %.3f\nstate_bytes %lu\nfault %u\nsink %.6g\n", per[reps / 2], per[0],
         (unsigned long)sizeof(aof_state), (unsigned)s.fault, sink);
  return 0;
}
