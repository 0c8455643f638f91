/* Robustness harness for the generated step.
 *   fpe_fuzz fuzz N SEED   N random states and counts, operating and extreme ranges; counts the
 *                          calls that raise FE_OVERFLOW, FE_INVALID or FE_DIVBYZERO
 *   fpe_fuzz fault         NaN / Inf in the state: command 0, fault latched until init
 *   fpe_fuzz probe VALUE   one step with every state VALUE: prints whether it raised (a self-test) */
#include "aof_controller.h"

#include <fenv.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned long long rng_state;

static double uniform(void) { /* xorshift64*, in [0, 1) */
  rng_state ^= rng_state >> 12;
  rng_state ^= rng_state << 25;
  rng_state ^= rng_state >> 27;
  return (double)((rng_state * 2685821657736338717ULL) >> 11) / 9007199254740992.0;
}

/* One sample of a one-position controller: its command. */
static aof_real step1(aof_state *s, int32_t counts) {
  aof_real u[AOF_NY];
  aof_step(s, &counts, u);
  return u[0];
}

static double sym(double scale) { return (2.0 * uniform() - 1.0) * scale; }

/* log-uniform magnitude in [lo, hi] with a random sign */
static double wide(double lo, double hi) {
  double m = lo * pow(hi / lo, uniform());
  return uniform() < 0.5 ? -m : m;
}

static const double OPERATING[AOF_NX] = {50.0, 0.1, 5000.0, 3.0, 3e4, 1.2e4};

static int fuzz(long n) {
  long k, bad = 0;
  int i;
  aof_state s;
  for (k = 0; k < n; ++k) {
    int extreme = (k % 2) == 1;
    int64_t err;
    aof_init(&s);
    for (i = 0; i < AOF_NX; ++i) s.xc[i] = (aof_real)(extreme ? wide(1e-6, 1e9) : sym(OPERATING[i]));
    err = extreme ? (int64_t)wide(1.0, 2147483647.0) : (int64_t)sym(200.0);
    s.started = 1u;
    s.last_counts[0] = (int32_t)(int64_t)sym(2147483647.0);
    s.position[0] = (int64_t)sym(4.0e18);
    s.r1_int = s.position[0] - err;
    s.r1_frac = (aof_real)uniform();
    feclearexcept(FE_ALL_EXCEPT);
    (void)step1(&s, s.last_counts[0] + (int32_t)sym(1000.0));
    if (fetestexcept(FE_OVERFLOW | FE_INVALID | FE_DIVBYZERO)) {
      if (bad < 3) {
        fprintf(stderr, "exception at input %ld (extreme %d): err %lld xc", k, extreme, (long long)err);
        for (i = 0; i < AOF_NX; ++i) fprintf(stderr, " %.9g", (double)s.xc[i]);
        fprintf(stderr, "\n");
      }
      ++bad;
    }
  }
  printf("inputs %ld exceptions %ld\n", n, bad);
  return bad != 0;
}

static int fault(void) {
  aof_state s;
  aof_real u;
  int i;
  const double poison[2] = {NAN, INFINITY};
  for (i = 0; i < 2; ++i) {
    aof_init(&s);
    (void)step1(&s, 0);
    s.xc[0] = (aof_real)poison[i];
    u = step1(&s, 30);
    if (u != 0 || s.fault == 0u) return printf("poisoned state not caught\n"), 1;
    s.xc[0] = 0;
    u = step1(&s, 60);
    if (u != 0 || s.fault == 0u) return printf("fault not latched\n"), 1;
    aof_init(&s);
    (void)step1(&s, 0);
    u = step1(&s, 30);
    if (s.fault != 0u || !isfinite(u)) return printf("init does not clear the fault\n"), 1;
  }
  aof_init(&s);
  (void)step1(&s, 0);
  s.r1_frac = (aof_real)NAN; /* a corrupt reference makes the position error NaN */
  u = step1(&s, 30);
  if (u != 0 || s.fault == 0u) return printf("NaN position error not caught\n"), 1;
  printf("fault handling ok\n");
  return 0;
}

static int probe(double value) {
  aof_state s;
  int i;
  aof_init(&s);
  for (i = 0; i < AOF_NX; ++i) s.xc[i] = (aof_real)value;
  s.started = 1u;
  feclearexcept(FE_ALL_EXCEPT);
  (void)step1(&s, 0);
  printf("raised %d\n", fetestexcept(FE_OVERFLOW | FE_INVALID | FE_DIVBYZERO) != 0);
  return 0;
}

int main(int argc, char **argv) {
  if (argc == 3 && strcmp(argv[1], "probe") == 0) return probe(strtod(argv[2], NULL));
  if (argc == 4 && strcmp(argv[1], "fuzz") == 0) {
    rng_state = strtoull(argv[3], NULL, 10) | 1ULL;
    return fuzz(strtol(argv[2], NULL, 10));
  }
  if (argc == 2 && strcmp(argv[1], "fault") == 0) return fault();
  fprintf(stderr, "usage: %s fuzz N SEED | fault\n", argv[0]);
  return 2;
}
