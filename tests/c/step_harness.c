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
    s.last_counts = (int32_t)last;
    s.started = started;
    s.position = (int64_t)position;
    s.r1_int = (int64_t)r1_int;
    s.r1_frac = (aof_real)r1_frac;
    s.fault = 0u;
    for (i = 0; i < AOF_NX; ++i) {
      if (scanf("%lf", &x) != 1) return 1;
      s.xc[i] = (aof_real)x;
      s.comp[i] = 0; /* each line is a fresh state: no compensation carried over */
    }
    out = aof_step(&s, (int32_t)counts);
    printf("%.17g %.17g %lld %lld %.17g %u", (double)out, (double)s.u, (long long)s.position, (long long)s.r1_int,
           (double)s.r1_frac, (unsigned)s.fault);
    for (i = 0; i < AOF_NX; ++i) printf(" %.17g", (double)s.xc[i]);
    for (i = 0; i < AOF_NEST; ++i) printf(" %.17g", (double)s.est[i]);
    for (i = 0; i < AOF_NEST; ++i) printf(" %.17g", (double)s.beta[i]);
    printf("\n");
  }
  return 0;
}
