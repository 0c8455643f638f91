/* The simulated target's I/O, shared by loop.c (one run) and batch.c (a Monte Carlo task's runs):
 * the encoder noise generator, the encoder, the command delay, the DAC and one sample of the plant.
 * One copy, so a batch run is the very run `loop --binary` makes; adaptive_of/sim/twin.py is their
 * Python twin.
 * Include after aof_controller.h and <math.h>, <stdint.h>. */
#ifndef AOF_LOOP_IO_H
#define AOF_LOOP_IO_H

#include "aof_dac.h"

#define DIVERGED 1e12     /* a state beyond this (or non-finite) ends the run */
#define NY AOF_NY
#ifndef AOF_NU /* one command and one velocity per position, unless the binding says otherwise */
#define AOF_NU AOF_NY
#endif
#ifndef AOF_NV
#define AOF_NV AOF_NY
#endif
#define NU AOF_NU
#define NV AOF_NV
#define MAX_DELAY 1000000L /* samples (1000 s at 1 kHz) */
#define TWO_PI 6.283185307179586

/* splitmix64 (Steele, Lea, Flood 2014): a 64-bit state, one add and three xor-shift-multiplies a draw. */
static uint64_t splitmix64(uint64_t *state) {
  uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/* One standard normal draw by Box-Muller (the cosine branch only): u1 in (0, 1] so that log(u1) is
 * finite, u2 in [0, 1); 53-bit integers times 2^-53 are exact doubles. */
static double gauss(uint64_t *state) {
  double u1 = (double)((splitmix64(state) >> 11) + 1u) * 0x1.0p-53;
  double u2 = (double)(splitmix64(state) >> 11) * 0x1.0p-53;
  return sqrt(-2.0 * log(u1)) * cos(TWO_PI * u2);
}

/* The optical encoder: the floor of the true position in counts plus the reading's noise (whole
 * counts), as a wrapping hardware counter of the given mask (32 or 16 bits) that starts at an
 * arbitrary offset. */
static int32_t read_encoder(double x1, int64_t noise, int64_t *counts, uint32_t mask, int64_t offset) {
  *counts = (int64_t)floor(x1 * AOF_COUNTS_PER_UNIT) + noise;
  return (int32_t)((uint32_t)((uint64_t)(*counts + offset)) & mask);
}

/* The reading's noise in whole counts: a normal draw of standard deviation sigma, rounded half up (0 for
 * sigma 0, no draw). */
static int64_t encoder_noise(double sigma, uint64_t *rng) {
  return sigma > 0.0 ? (int64_t)floor(sigma * gauss(rng) + 0.5) : 0;
}

/* The command delay: the plant gets the command of sample k - delay (0 before the first); pending, the
 * last delay samples' commands, a ring indexed by k % delay. */
static void delay_commands(double *pending, long k, long delay, double u[NU]) {
  int i;
  double *slot;
  if (delay <= 0) return;
  slot = pending + (size_t)(k % delay) * NU;
  for (i = 0; i < NU; ++i) {
    double late = slot[i];
    slot[i] = u[i];
    u[i] = late;
  }
}

/* The DAC (aof_dac.h: the rule written once) on the target's codes. */
static double write_dac(double u) { return aof_dac(u, (double)AOF_DAC_MIN, (double)AOF_DAC_MAX); }

/* Is an unsaturated command beyond the DAC's range? (A NaN is not counted: the step writes 0 then.) */
static int beyond_dac(double u) { return u > (double)AOF_DAC_MAX || u < (double)AOF_DAC_MIN; }

/* The output row, written once for loop.c (CSV and --binary) and batch.c: t, counts, x1, x2, u, u_cmd,
 * u_unsat, the estimates, the betas, fault, r1, r2, the controller's states (the header's order). */
#define AOF_NCOL (1 + 2 * NY + NV + 3 * NU + AOF_NEST + AOF_NBETA + 3 + AOF_NX)
#define AOF_COL_COUNTS 1                          /* the first encoder count (integers, printed so) */
#define AOF_COL_FAULT (AOF_NCOL - AOF_NX - 3)     /* the fault flags (an unsigned integer) */

/* One sample of the controller, written once for loop.c and batch.c: the reference and states before the
 * step advances them (r1, r2, xc), the step, and the commands through the DAC (u, in the plant's unit);
 * counts the samples whose unsaturated command is beyond the DAC and keeps the peak |u_unsat|. */
static void controller_sample(aof_state *ctl, const int32_t raw[NY], aof_real cmd[NU], double u[NU], double xc[],
                              double *r1, double *r2, long *saturated, double *max_u) {
  int i;
  *r1 = AOF_R1_VALUE(ctl);
  *r2 = AOF_R2_INDEX >= 0 ? AOF_R2_OFFSET + AOF_XC_VALUE(ctl, AOF_R2_INDEX >= 0 ? AOF_R2_INDEX : 0) : 0.0;
  for (i = 0; i < AOF_NX; ++i) xc[i] = AOF_XC_VALUE(ctl, i);
  AOF_STEP(ctl, raw, cmd);
  for (i = 0; i < NU; ++i) {
    double un = fabs(AOF_U_UNSAT(ctl, i));
    u[i] = write_dac(AOF_CMD_VALUE(cmd[i])) * AOF_U_PER_DAC;
    if (beyond_dac(AOF_U_UNSAT(ctl, i))) ++*saturated;
    if (un > *max_u) *max_u = un;
  }
}

/* One column name, or n numbered ones (x1_1, x1_2, ...), after a comma. */
static void header(const char *name, int n) {
  int i;
  if (n == 1) printf(",%s", name);
  else for (i = 0; i < n; ++i) printf(",%s_%d", name, i + 1);
}

/* The output row's header line (the names of output_row's columns, in its order). Needs <stdio.h>. */
static void output_header(void) {
  static const char *const xc_names[AOF_NX] = AOF_XC_NAMES;
  int i;
  printf("t");
  header("counts", NY);
  header("x1", NY);
  header("x2", NV);
  header("u", NU);
  header("u_cmd", NU);
  header("u_unsat", NU);
  for (i = 0; i < AOF_NEST; ++i) printf(",est_%d", i + 1);
  for (i = 0; i < AOF_NBETA; ++i) printf(",beta_%d", i + 1);
  printf(",fault,r1,r2");
  for (i = 0; i < AOF_NX; ++i) printf(",xc_%s", xc_names[i]);
  printf("\n");
}

static void output_row(double row[AOF_NCOL], double t, const int64_t counts[NY], const double x[NY + NV],
                       const double u[NU], const aof_real cmd[NU], const aof_state *ctl, double r1, double r2,
                       const double xc[]) {
  int i, m = 0;
  row[m++] = t;
  for (i = 0; i < NY; ++i) row[m++] = (double)counts[i];
  for (i = 0; i < NY + NV; ++i) row[m++] = x[i];
  for (i = 0; i < NU; ++i) row[m++] = u[i];
  for (i = 0; i < NU; ++i) row[m++] = AOF_CMD_VALUE(cmd[i]);
  for (i = 0; i < NU; ++i) row[m++] = AOF_U_UNSAT(ctl, i);
  for (i = 0; i < AOF_NEST; ++i) row[m++] = AOF_EST_VALUE(ctl, i);
  for (i = 0; i < AOF_NBETA; ++i) row[m++] = AOF_BETA_VALUE(ctl, i);
  row[m++] = (double)ctl->fault;
  row[m++] = r1;
  row[m++] = r2;
  for (i = 0; i < AOF_NX; ++i) row[m++] = xc[i];
}

/* One sample of the plant with u held (zero-order hold): CasADi's RK4 substeps (codegen.SUBSTEPS). */
static void plant_step(double x[NY + NV], const double u[NU], const double *p, double dt) {
  const double *arg[AOF_PLANT_SZ_ARG];
  double *res[AOF_PLANT_SZ_RES];
  static int iw[AOF_PLANT_SZ_IW]; /* static: the simulated plant's work, not the controller's */
  static double w[AOF_PLANT_SZ_W];
  double next[NY + NV];
  int i;
  arg[0] = x;
  arg[1] = u;
  arg[2] = p;
  arg[3] = &dt;
  res[0] = next;
  aof_plant(arg, res, iw, w, 0);
  for (i = 0; i < NY + NV; ++i) x[i] = next[i];
}

#endif
