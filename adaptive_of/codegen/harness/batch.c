/* The Monte Carlo batch: many closed-loop runs of one generated controller in one process, metrics in C.
 *
 * Hand-written and plant-agnostic, like loop.c, whose sample it repeats operation for operation
 * (encoder with noise, the step through aof_controller.h, DAC, delay, plant; the I/O itself is
 * loop_io.h, the one copy both include), so that a run here
 * is the very run `loop --binary` makes. It reads the runs from stdin and writes, per run, one
 * record of metrics as native doubles (BATCH_FIXED numbers, then the AOF_NEST final estimates),
 * followed, for a run asked for with want = 1, by its row count (one double) and its rows in the
 * layout of loop.c's --binary rows (the CSV header line of those columns is the first line written).
 *
 * Input, per run: AOF_NP doubles (the plant's parameters), then two 64-bit integers (the noise
 * seed and want). Options: --t-end S --every N --noise-counts SIGMA --delay-samples K
 * --mode 0|1|2 (settling signal: 0 the velocity error x2 - r2, 1 the position error x1 - r1,
 * 2 stabilization: max |x1_i|, with max |x2_i| the second signal) --r1-index I (-1: r1 is the
 * loop's counts reference over AOF_COUNTS_PER_UNIT, else xc[I]) --r2-index J --r2-offset X
 * (-1: r2 is the loop's, else X + xc[J]) --band B (settling band, a fraction of the peak)
 * --tail S (seconds of the final error).
 * The metrics are those adaptive_of/experiments/montecarlo.py computes from a run's rows (kept rows,
 * k % every == 0); the same operations on the same doubles, so the numbers agree exactly. */
#include "aof_controller.h"

#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "loop_io.h"

#define NCOL AOF_NCOL /* loop_io.h's output row */

/* The numbers of a run's record, in order (montecarlo.BATCH_FIELDS names them). */
enum {
  B_SAMPLES,       /* samples simulated (full rate) */
  B_SATURATED,     /* samples whose |unsaturated command| exceeds the DAC's range */
  B_PEAK_U,        /* largest |unsaturated command|, DAC counts */
  B_STOPPED,       /* 1 when the plant's state left the finite range (the loop stopped) */
  B_STOPPED_AT,    /* its time, else -1 */
  B_BAD,           /* 1 when a kept row has a non-finite column or one beyond DIVERGED */
  B_BAD_AT,        /* the first such row's time, else -1 */
  B_ROWS,          /* kept rows */
  B_T_LAST,        /* time of the last kept row */
  B_SETTLE,        /* settling time of the signal, NaN when it does not settle */
  B_AFTER,         /* largest |second signal| from then on, NaN without settling */
  B_FINAL,         /* largest |signal| over the last --tail seconds */
  B_OVERSHOOT,     /* (max x2 - r2_end) / |r2_end| (first axis) */
  B_CROSSINGS,     /* sign changes of x2 - r2 beyond 1 in the second half */
  B_TAIL_E2,       /* largest |x2 - r2| over the last second */
  BATCH_FIXED
};

/* numpy's max: NaN as soon as one value is NaN. */
static double nanmax(double a, double b) {
  if (a != a || b != b) return a + b;
  return b > a ? b : a;
}

typedef struct {
  double t_end, sigma, band, tail, r2_offset;
  long every, delay;
  int mode, r1_index, r2_index;
} options;

typedef struct { /* the kept rows' signals of one run */
  double *t, *sig, *e2, *vel;
  double *rows; /* the full rows of a run asked for */
} buffers;

static int usage(const char *prog) {
  fprintf(stderr, "usage: %s [--t-end S] [--every N] [--noise-counts SIGMA] [--delay-samples K] [--mode 0|1|2]"
          " [--r1-index I] [--r2-index J] [--r2-offset X] [--band B] [--tail S] < runs\n", prog);
  return 2;
}

/* One run: the loop of loop.c, the kept rows' signals in b, the record in out. */
static void run(const options *o, const double *p, uint64_t rng, int want, double *pending, buffers *b,
                double out[BATCH_FIXED + AOF_NEST]) {
  static const double x1_0[NY] = AOF_X1_0, x2_0[NV] = AOF_X2_0;
  long n_samples = (long)floor(o->t_end * AOF_RATE_HZ + 0.5), k, next_row = 0, rows = 0, saturated = 0;
  long samples = 0, j, last, first_late = -1;
  double x[NY + NV], max_u = 0.0, stopped_at = -1.0, bad_at = -1.0, peak, settle, after, final, t_last;
  double over, tail_e2, x2_max = -INFINITY, r2_end = 0.0, prev_sign = 0.0, crossings = 0.0, est[AOF_NEST + 1] = {0.0};
  aof_state ctl;
  int i;
  aof_init(&ctl);
  for (i = 0; i < NY; ++i) x[i] = x1_0[i];
  for (i = 0; i < NV; ++i) x[NY + i] = x2_0[i];
  if (o->delay > 0) memset(pending, 0, (size_t)o->delay * NU * sizeof(double));
  for (k = 0; k <= n_samples; ++k) {
    double t = (double)k / AOF_RATE_HZ;
    int64_t counts[NY];
    int32_t raw[NY];
    aof_real cmd[NU];
    double u[NU], xc[AOF_NX], r1, r2;
    int bad = 0, keep;
    for (i = 0; i < NY; ++i) {
      raw[i] = read_encoder(x[i], encoder_noise(o->sigma, &rng), &counts[i], 0xFFFFFFFFu, 0);
    }
    controller_sample(&ctl, raw, cmd, u, xc, &r1, &r2, &saturated, &max_u);
    delay_commands(pending, k, o->delay, u);
    ++samples;
    keep = k == next_row;
    if (keep) next_row = o->every > LONG_MAX - next_row ? LONG_MAX : next_row + o->every;
    if (keep) {
      double r1c, r2c, s, e;
      int ok = 1;
      if (want) output_row(b->rows + (size_t)rows * NCOL, t, counts, x, u, cmd, &ctl, r1, r2, xc);
      /* the columns as the trajectory has them: r1 in the plant's unit, u_unsat in the plant's unit */
      r1c = o->r1_index < 0 ? r1 / AOF_COUNTS_PER_UNIT : xc[o->r1_index];
      r2c = o->r2_index < 0 ? r2 : o->r2_offset + xc[o->r2_index];
      if (bad_at < 0.0) { /* every column of the run finite and within DIVERGED (u_cmd is not one) */
        /* a sum of magnitudes is at least each of them (rounding is monotonic) and NaN or inf with any:
         * within DIVERGED, every column is; beyond it, each column is checked */
        double acc = fabs(r1c) + fabs(r2c);
        for (i = 0; i < NY; ++i) acc += fabs((double)counts[i]);
        for (i = 0; i < NY + NV; ++i) acc += fabs(x[i]);
        for (i = 0; i < NU; ++i) acc += fabs(u[i]) + fabs(AOF_U_UNSAT(&ctl, i) * AOF_U_PER_DAC);
        for (i = 0; i < AOF_NEST; ++i) acc += fabs(AOF_EST_VALUE(&ctl, i));
        for (i = 0; i < AOF_NBETA; ++i) acc += fabs(AOF_BETA_VALUE(&ctl, i));
        for (i = 0; i < AOF_NX; ++i) acc += fabs(xc[i]);
        if (!(acc <= DIVERGED)) {
          ok &= fabs(r1c) <= DIVERGED;
          ok &= fabs(r2c) <= DIVERGED;
          for (i = 0; i < NY; ++i) ok &= fabs((double)counts[i]) <= DIVERGED;
          for (i = 0; i < NY + NV; ++i) ok &= fabs(x[i]) <= DIVERGED;
          for (i = 0; i < NU; ++i) {
            ok &= fabs(u[i]) <= DIVERGED;
            ok &= fabs(AOF_U_UNSAT(&ctl, i) * AOF_U_PER_DAC) <= DIVERGED;
          }
          for (i = 0; i < AOF_NEST; ++i) ok &= fabs(AOF_EST_VALUE(&ctl, i)) <= DIVERGED;
          for (i = 0; i < AOF_NBETA; ++i) ok &= fabs(AOF_BETA_VALUE(&ctl, i)) <= DIVERGED;
          for (i = 0; i < AOF_NX; ++i) ok &= fabs(xc[i]) <= DIVERGED;
          if (!ok) bad_at = t;
        }
      }
      if (o->mode == 2) {
        s = 0.0;
        e = 0.0;
        for (i = 0; i < NY; ++i) s = nanmax(s, fabs(x[i]));
        for (i = 0; i < NV; ++i) e = nanmax(e, fabs(x[NY + i]));
      } else {
        e = x[NY] - r2c;
        s = o->mode == 0 ? e : x[0] - r1c;
      }
      b->t[rows] = t;
      b->sig[rows] = s;
      b->e2[rows] = e;
      b->vel[rows] = x[NY] - r2c;
      ++rows;
      x2_max = nanmax(x2_max, x[NY]);
      r2_end = r2c;
      for (i = 0; i < AOF_NEST; ++i) est[i] = AOF_EST_VALUE(&ctl, i);
    }
    for (i = 0; i < NY + NV; ++i) bad = bad || !(fabs(x[i]) <= DIVERGED);
    if (bad) {
      stopped_at = t;
      break;
    }
    plant_step(x, u, p, 1.0 / AOF_RATE_HZ);
  }
  t_last = b->t[rows - 1];
  /* settling (sim.summary.settling_time): the last row outside band * peak */
  peak = 0.0;
  for (j = 0; j < rows; ++j) peak = nanmax(peak, fabs(b->sig[j]));
  last = -1;
  for (j = 0; j < rows; ++j)
    if (fabs(b->sig[j]) > o->band * peak) last = j;
  if (peak == 0.0) settle = 0.0;
  else if (last < 0) settle = b->t[0];
  else if (last == rows - 1) settle = NAN;
  else settle = b->t[last + 1];
  after = NAN;
  if (settle == settle) {
    after = -INFINITY;
    for (j = 0; j < rows; ++j)
      if (b->t[j] >= settle) after = nanmax(after, fabs(b->e2[j]));
  }
  final = -INFINITY;
  tail_e2 = -INFINITY;
  for (j = 0; j < rows; ++j) {
    if (b->t[j] >= t_last - o->tail) final = nanmax(final, fabs(b->sig[j]));
    if (b->t[j] >= t_last - 1.0) tail_e2 = nanmax(tail_e2, fabs(b->vel[j]));
    if (first_late < 0 && b->t[j] >= 0.5 * t_last) first_late = j;
  }
  over = (x2_max - r2_end) / fabs(r2_end);
  for (j = first_late < 0 ? rows : first_late; j < rows; ++j) {
    double v = b->vel[j], sgn;
    if (!(fabs(v) > 1.0)) continue;
    sgn = v > 0.0 ? 1.0 : -1.0;
    if (prev_sign != 0.0 && sgn != prev_sign) crossings += 1.0;
    prev_sign = sgn;
  }
  out[B_SAMPLES] = (double)samples;
  out[B_SATURATED] = (double)saturated;
  out[B_PEAK_U] = max_u;
  out[B_STOPPED] = stopped_at >= 0.0 ? 1.0 : 0.0;
  out[B_STOPPED_AT] = stopped_at;
  out[B_BAD] = bad_at >= 0.0 ? 1.0 : 0.0;
  out[B_BAD_AT] = bad_at;
  out[B_ROWS] = (double)rows;
  out[B_T_LAST] = t_last;
  out[B_SETTLE] = settle;
  out[B_AFTER] = after;
  out[B_FINAL] = final;
  out[B_OVERSHOOT] = over;
  out[B_CROSSINGS] = crossings;
  out[B_TAIL_E2] = tail_e2;
  for (i = 0; i < AOF_NEST; ++i) out[BATCH_FIXED + i] = est[i];
}

int main(int argc, char **argv) {
  options o = {20.0, 0.0, 0.02, 1.0, 0.0, 1, 0, 0, -1, -1};
  double p[AOF_NP + 1], *pending = NULL, out[BATCH_FIXED + AOF_NEST];
  long n_rows, runs = 0;
  buffers b;
  int i;
  for (i = 1; i < argc; ++i) {
    char *end = NULL;
    if (i + 1 >= argc) return usage(argv[0]);
    if (strcmp(argv[i], "--t-end") == 0) {
      o.t_end = strtod(argv[++i], &end);
      if (*end != '\0' || !(o.t_end >= 0.0) || o.t_end > 1e7) return usage(argv[0]);
    } else if (strcmp(argv[i], "--every") == 0) {
      o.every = strtol(argv[++i], &end, 10);
      if (*end != '\0' || o.every < 1) return usage(argv[0]);
    } else if (strcmp(argv[i], "--noise-counts") == 0) {
      o.sigma = strtod(argv[++i], &end);
      if (*end != '\0' || !(o.sigma >= 0.0) || o.sigma > 1e9) return usage(argv[0]);
    } else if (strcmp(argv[i], "--delay-samples") == 0) {
      o.delay = strtol(argv[++i], &end, 10);
      if (*end != '\0' || o.delay < 0 || o.delay > MAX_DELAY) return usage(argv[0]);
    } else if (strcmp(argv[i], "--mode") == 0) {
      o.mode = (int)strtol(argv[++i], &end, 10);
      if (*end != '\0' || o.mode < 0 || o.mode > 2) return usage(argv[0]);
    } else if (strcmp(argv[i], "--r1-index") == 0) {
      o.r1_index = (int)strtol(argv[++i], &end, 10);
      if (*end != '\0' || o.r1_index < -1 || o.r1_index >= AOF_NX) return usage(argv[0]);
    } else if (strcmp(argv[i], "--r2-index") == 0) {
      o.r2_index = (int)strtol(argv[++i], &end, 10);
      if (*end != '\0' || o.r2_index < -1 || o.r2_index >= AOF_NX) return usage(argv[0]);
    } else if (strcmp(argv[i], "--r2-offset") == 0) {
      o.r2_offset = strtod(argv[++i], &end);
      if (*end != '\0') return usage(argv[0]);
    } else if (strcmp(argv[i], "--band") == 0) {
      o.band = strtod(argv[++i], &end);
      if (*end != '\0' || !(o.band >= 0.0)) return usage(argv[0]);
    } else if (strcmp(argv[i], "--tail") == 0) {
      o.tail = strtod(argv[++i], &end);
      if (*end != '\0' || !(o.tail >= 0.0)) return usage(argv[0]);
    } else {
      return usage(argv[0]);
    }
  }
  n_rows = (long)floor(o.t_end * AOF_RATE_HZ + 0.5) / o.every + 1;
  b.t = malloc((size_t)n_rows * sizeof(double));
  b.sig = malloc((size_t)n_rows * sizeof(double));
  b.e2 = malloc((size_t)n_rows * sizeof(double));
  b.vel = malloc((size_t)n_rows * sizeof(double));
  b.rows = malloc((size_t)n_rows * NCOL * sizeof(double));
  if (o.delay > 0) pending = malloc((size_t)o.delay * NU * sizeof(double));
  if (!b.t || !b.sig || !b.e2 || !b.vel || !b.rows || (o.delay > 0 && !pending)) {
    fprintf(stderr, "%s: no memory for %ld rows\n", argv[0], n_rows);
    return 1;
  }
  {
    static char buf[1 << 16];
    setvbuf(stdout, buf, _IOFBF, sizeof buf);
  }
  output_header();
  for (;;) {
    uint64_t seed_want[2];
    if (fread(p, sizeof(double), AOF_NP, stdin) != (size_t)AOF_NP) break;
    if (fread(seed_want, sizeof(uint64_t), 2, stdin) != 2) {
      fprintf(stderr, "%s: a run's record is cut short\n", argv[0]);
      return 1;
    }
    run(&o, p, o.sigma > 0.0 ? seed_want[0] : 0u, seed_want[1] != 0u, pending, &b, out);
    fwrite(out, sizeof(double), BATCH_FIXED + AOF_NEST, stdout);
    if (seed_want[1] != 0u) {
      double rows = out[B_ROWS];
      fwrite(&rows, sizeof(double), 1, stdout);
      fwrite(b.rows, sizeof(double), (size_t)out[B_ROWS] * NCOL, stdout);
    }
    ++runs;
  }
  fprintf(stderr, "batch: runs %ld\n", runs);
  free(b.t);
  free(b.sig);
  free(b.e2);
  free(b.vel);
  free(b.rows);
  free(pending);
  return 0;
}
