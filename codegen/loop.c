/* The 1 kHz target loop: encoder -> generated controller step -> DAC -> plant.
 *
 * Hand-written; the controller comes from generated/<design>_<real>/ through
 * aof_controller.h. To run on hardware, replace read_encoder() and write_dac() by the
 * board's I/O and call the body of the for-loop from the 1 kHz timer interrupt; plant.c
 * is then not needed. Output: CSV on stdout, one row per --every samples. */
#include "aof_controller.h"
#include "plant.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SUBSTEPS 4 /* RK4 substeps of the plant per sample: 0.25 ms, at rounding level (README) */

/* The optical encoder: the floor of the true position in counts, as a wrapping hardware
 * counter of the given mask (32 or 16 bits) that starts at an arbitrary offset. */
static int32_t read_encoder(const rotor_plant *p, int64_t *counts, uint32_t mask, int64_t offset) {
  *counts = (int64_t)floor(p->x1);
  return (int32_t)((uint32_t)((uint64_t)(*counts + offset)) & mask);
}

/* The 16-bit DAC: round to the nearest count, saturate at +-AOF_DAC_MAX. */
static double write_dac(double u) {
  double code = floor(u + 0.5);
  if (code > AOF_DAC_MAX) code = AOF_DAC_MAX;
  if (code < -AOF_DAC_MAX) code = -AOF_DAC_MAX;
  if (code != code) code = 0; /* NaN: the controller already returns 0 on a fault */
  return code;
}

static int usage(const char *prog) {
  fprintf(stderr, "usage: %s [--t-end SECONDS] [--every N] [--stats-after SECONDS] [--counter-bits 16|32]"
          " [--counter-offset N]\n", prog);
  return 2;
}

int main(int argc, char **argv) {
  double t_end = 20.0, stats_after = -1.0, max_err = 0.0, max_u = 0.0;
  long every = 1, n_samples, k, saturated = 0;
  uint32_t mask = 0xFFFFFFFFu;
  int64_t offset = 0;
  int i;
  static const int theta_index[AOF_NEST] = AOF_THETA_HAT_INDEX;
  static const char *const xc_names[AOF_NX] = AOF_XC_NAMES;
  aof_state ctl;
  rotor_plant plant;
  for (i = 1; i < argc; ++i) {
    char *end = NULL;
    if (strcmp(argv[i], "--t-end") == 0 && i + 1 < argc) {
      t_end = strtod(argv[++i], &end);
      if (*end != '\0' || !(t_end >= 0.0) || t_end > 1e7) return usage(argv[0]);
    } else if (strcmp(argv[i], "--stats-after") == 0 && i + 1 < argc) {
      stats_after = strtod(argv[++i], &end);
      if (*end != '\0' || !(stats_after >= 0.0)) return usage(argv[0]);
    } else if (strcmp(argv[i], "--counter-bits") == 0 && i + 1 < argc) {
      long bits = strtol(argv[++i], &end, 10);
      if (*end != '\0' || (bits != 16 && bits != 32)) return usage(argv[0]);
      mask = bits == 16 ? 0xFFFFu : 0xFFFFFFFFu;
    } else if (strcmp(argv[i], "--counter-offset") == 0 && i + 1 < argc) {
      offset = (int64_t)strtoll(argv[++i], &end, 10);
      if (*end != '\0') return usage(argv[0]);
    } else if (strcmp(argv[i], "--every") == 0 && i + 1 < argc) {
      every = strtol(argv[++i], &end, 10);
      if (*end != '\0' || every < 1) return usage(argv[0]);
    } else {
      return usage(argv[0]);
    }
  }
  aof_init(&ctl);
  ctl.counter_mask = mask;
  plant.x1 = AOF_X1_0;
  plant.x2 = AOF_X2_0;
  plant.a = AOF_PLANT_A;
  plant.b = AOF_PLANT_B;
  plant.c = AOF_PLANT_C;
  plant.f = AOF_PLANT_F;
  n_samples = (long)floor(t_end * AOF_RATE_HZ + 0.5);
  printf("t,counts,x1,x2,u,u_cmd,u_unsat");
  for (i = 0; i < AOF_NEST; ++i) printf(",est_%d", i + 1);
  for (i = 0; i < AOF_NEST; ++i) printf(",theta_hat_%d", i + 1);
  for (i = 0; i < AOF_NEST; ++i) printf(",beta_%d", i + 1);
  printf(",r1,r2,fault");
  for (i = 0; i < AOF_NX; ++i) printf(",xc_%s", xc_names[i]);
  printf("\n");
  for (k = 0; k <= n_samples; ++k) {
    double t = (double)k / AOF_RATE_HZ;
    int64_t counts;
    int32_t raw = read_encoder(&plant, &counts, mask, offset);
    /* the sample's reference and estimates, before the step advances them */
    double r1 = (double)ctl.r1_int + (double)ctl.r1_frac;
    double r2 = AOF_R2_INDEX >= 0 ? AOF_R2_OFFSET + (double)ctl.xc[AOF_R2_INDEX >= 0 ? AOF_R2_INDEX : 0] : 0.0;
    double theta_hat[AOF_NEST], xc[AOF_NX];
    aof_real cmd;
    double u;
    for (i = 0; i < AOF_NEST; ++i) theta_hat[i] = (double)ctl.xc[theta_index[i]];
    for (i = 0; i < AOF_NX; ++i) xc[i] = (double)ctl.xc[i];
    cmd = aof_step(&ctl, raw);
    u = write_dac((double)cmd);
    if (fabs((double)ctl.u) > (double)AOF_U_MAX) ++saturated;
    if (fabs((double)ctl.u) > max_u) max_u = fabs((double)ctl.u);
    if (stats_after >= 0.0 && t >= stats_after && fabs(plant.x2 - r2) > max_err) max_err = fabs(plant.x2 - r2);
    if (k % every == 0) {
      printf("%.17g,%lld,%.17g,%.17g,%.17g,%.17g,%.17g", t, (long long)counts, plant.x1, plant.x2, u, (double)cmd,
             (double)ctl.u);
      for (i = 0; i < AOF_NEST; ++i) printf(",%.17g", (double)ctl.est[i]);
      for (i = 0; i < AOF_NEST; ++i) printf(",%.17g", theta_hat[i]);
      for (i = 0; i < AOF_NEST; ++i) printf(",%.17g", (double)ctl.beta[i]);
      printf(",%.17g,%.17g,%u", r1, r2, (unsigned)ctl.fault);
      for (i = 0; i < AOF_NX; ++i) printf(",%.17g", xc[i]);
      printf("\n");
    }
    rotor_plant_step(&plant, u, 1.0 / AOF_RATE_HZ, SUBSTEPS);
  }
  if (stats_after >= 0.0)
    fprintf(stderr, "stats: samples %ld, saturated %ld, max |u| %.6g, max |x2 - r2| after %g s %.6g, fault %u\n",
            n_samples + 1, saturated, max_u, stats_after, max_err, (unsigned)ctl.fault);
  return 0;
}
