/* Test harness: set a controller state from stdin, take one step, print the result.
 * Input per line: counts last_counts started position r1_int r1_frac xc[0..NX-1]
 * Output per line: u_sat u position r1_int r1_frac fault xc[..] est[..] beta[..] */
#include "aof_controller.h"

#include <stdio.h>

int main(void) {
  aof_state s;
  long long counts, last, position, r1_int;
  int started, i;
  double r1_frac, x;
  aof_init(&s);
  while (scanf("%lld %lld %d %lld %lld %lf", &counts, &last, &started, &position, &r1_int, &r1_frac) == 6) {
    aof_real out;
    int32_t raw = (int32_t)counts;
    s.last_counts[0] = (int32_t)last;
    s.started = (uint32_t)started;
    s.position[0] = (int64_t)position;
    s.r1_int = (int64_t)r1_int;
    s.r1_frac = (aof_real)r1_frac;
    s.fault = 0u;
    for (i = 0; i < AOF_NX; ++i) {
      if (scanf("%lf", &x) != 1) return 1;
      s.xc[i] = (aof_real)x;
      s.comp[i] = 0; /* each line is a fresh state: no compensation carried over */
    }
    aof_step(&s, &raw, &out);
    printf("%.17g %.17g %lld %lld %.17g %u", (double)out, (double)s.u[0], (long long)s.position[0], (long long)s.r1_int,
           (double)s.r1_frac, (unsigned)s.fault);
    for (i = 0; i < AOF_NX; ++i) printf(" %.17g", (double)s.xc[i]);
    for (i = 0; i < AOF_NEST; ++i) printf(" %.17g", (double)s.est[i]);
    for (i = 0; i < AOF_NEST; ++i) printf(" %.17g", (double)s.beta[i]);
    printf("\n");
  }
  return 0;
}
