/* The check of a certificate's proof: the quantised C loop run from given states, every sample measured against
 * the proven set.
 *
 * Hand-written and plant-agnostic, like loop.c, whose sample it repeats operation for operation (encoder, the step
 * through aof_controller.h, DAC, plant; loop_io.h). The set is the generated monitor (aof_monitor, CasADi C from
 * adaptive_of/verify/certificate_check.py): from the plant's state, the controller's states and its position
 * reference it gives AOF_NM numbers, the first AOF_NM_SET of them each below 1 inside the set (the rest: measures of
 * the run, such as the position error in counts).
 *
 * A floating-point step (double or float) only: the states are written as numbers. Input (stdin), per run: NY + NV doubles
 * (the plant's state), AOF_NX doubles (the controller's states). Output
 * (stdout), per run, native doubles: the samples run, the first sample outside the set (-1: none), whether the
 * plant left the finite range, then per monitor output its largest value over the run, then its largest value
 * over the run's last --tail seconds. Options: --t-end S --tail S. */
#include "aof_controller.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "loop_io.h"
#include "aof_monitor.h"

static int usage(const char *prog) {
  fprintf(stderr, "usage: %s [--t-end S] [--tail S] < starts\n", prog);
  return 2;
}

static void monitor(const double x[NY + NV], const aof_state *ctl, double out[AOF_NM]) {
  const double *arg[AOF_MONITOR_SZ_ARG];
  double *res[AOF_MONITOR_SZ_RES];
  static casadi_int iw[AOF_MONITOR_SZ_IW > 0 ? AOF_MONITOR_SZ_IW : 1];
  static double w[AOF_MONITOR_SZ_W > 0 ? AOF_MONITOR_SZ_W : 1];
  double xc[AOF_NX], r1 = AOF_R1_VALUE(ctl);
  int i;
  for (i = 0; i < AOF_NX; ++i) xc[i] = AOF_XC_VALUE(ctl, i);
  arg[0] = x;
  arg[1] = xc;
  arg[2] = &r1;
  res[0] = out;
  aof_monitor(arg, res, iw, w, 0);
}

int main(int argc, char **argv) {
  double t_end = 600.0, tail = 60.0;
  double p[] = AOF_PLANT_P;
  int i;
  (void)encoder_noise; /* loop_io.h's noise, delay and saturation count: not measured here */
  (void)delay_commands;
  (void)beyond_dac;
  (void)output_row; /* the loop's CSV row and header: this harness writes its own record */
  (void)output_header;
  (void)controller_sample; /* the loop's sample: this harness counts no saturation */
  for (i = 1; i < argc; ++i) {
    char *end = NULL;
    if (strcmp(argv[i], "--t-end") == 0 && i + 1 < argc) {
      t_end = strtod(argv[++i], &end);
      if (*end != '\0' || !(t_end >= 0.0) || t_end > 1e7) return usage(argv[0]);
    } else if (strcmp(argv[i], "--tail") == 0 && i + 1 < argc) {
      tail = strtod(argv[++i], &end);
      if (*end != '\0' || !(tail >= 0.0)) return usage(argv[0]);
    } else {
      return usage(argv[0]);
    }
  }
  for (;;) {
    double x[NY + NV], xc0[AOF_NX], worst[AOF_NM], late[AOF_NM], out[AOF_NM], rec[3];
    long n_samples = (long)floor(t_end * AOF_RATE_HZ + 0.5), k, first_out = -1, samples = 0;
    long tail_from = n_samples - (long)floor(tail * AOF_RATE_HZ + 0.5);
    int stopped = 0;
    aof_state ctl;
    if (fread(x, sizeof(double), NY + NV, stdin) != (size_t)(NY + NV)) break;
    if (fread(xc0, sizeof(double), AOF_NX, stdin) != (size_t)AOF_NX) return usage(argv[0]);
    aof_init(&ctl);
    for (i = 0; i < AOF_NX; ++i) ctl.xc[i] = (aof_real)xc0[i];
    for (i = 0; i < NY; ++i) ctl.position[i] = (int64_t)floor(x[i] * AOF_COUNTS_PER_UNIT);
    for (i = 0; i < AOF_NM; ++i) worst[i] = late[i] = -HUGE_VAL;
    for (k = 0; k <= n_samples; ++k) {
      int64_t counts[NY];
      int32_t raw[NY];
      aof_real cmd[NU];
      double u[NU];
      int bad = 0, j;
      /* the state at the sample, before the step: the proof's state */
      monitor(x, &ctl, out);
      for (j = 0; j < AOF_NM; ++j) {
        if (!(out[j] <= worst[j])) worst[j] = out[j] == out[j] ? out[j] : HUGE_VAL;
        if (k >= tail_from && !(out[j] <= late[j])) late[j] = out[j] == out[j] ? out[j] : HUGE_VAL;
        if (first_out < 0 && j < AOF_NM_SET && !(out[j] < 1.0)) first_out = k;
      }
      for (i = 0; i < NY; ++i) raw[i] = read_encoder(x[i], 0, &counts[i], 0xFFFFFFFFu, 0);
      AOF_STEP(&ctl, raw, cmd);
      for (i = 0; i < NU; ++i) u[i] = write_dac(AOF_CMD_VALUE(cmd[i])) * AOF_U_PER_DAC;
      ++samples;
      for (i = 0; i < NY + NV; ++i) bad = bad || !(fabs(x[i]) <= DIVERGED);
      if (bad) {
        stopped = 1;
        break;
      }
      plant_step(x, u, p, 1.0 / AOF_RATE_HZ);
    }
    rec[0] = (double)samples;
    rec[1] = (double)first_out;
    rec[2] = (double)stopped;
    fwrite(rec, sizeof(double), 3, stdout);
    fwrite(worst, sizeof(double), AOF_NM, stdout);
    fwrite(late, sizeof(double), AOF_NM, stdout);
  }
  return 0;
}
