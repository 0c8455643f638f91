/* The fixed-step target loop for every design: encoder -> generated controller step -> DAC -> plant.
 *
 * Hand-written and plant-agnostic: the controller comes from generated/<design>_<real>/ and the
 * plant (one RK4 step of the spec's equations, CasADi-generated) from its sim/ folder, both
 * through aof_controller.h. adaptive_of/loop.py is its Python twin, operation for operation.
 * To run on hardware, replace read_encoder() and write_dac() by the board's I/O and call the
 * body of the for-loop from the timer interrupt; the plant is then not needed.
 * Output: CSV on stdout, one row per --every samples (or, with --binary, the CSV header line and then
 * the rows as native doubles, for the Monte Carlo batch runner); full-rate statistics on stderr.
 * Disturbances for robustness campaigns: --noise-counts SIGMA adds Gaussian noise, rounded to whole
 * counts, to each counter reading; --delay-samples K applies each command K samples late (zero before);
 * --seed S seeds the noise. The generator is splitmix64 and Box-Muller, integer arithmetic and the same
 * double operations in the same order as loop.py, so that the Python twin draws the very same noise. */
#include "aof_controller.h"

#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "loop_io.h"

#define MAX_P 64

static int usage(const char *prog) {
  fprintf(stderr, "usage: %s [--t-end SECONDS] [--every N] [--stats-after SECONDS] [--counter-bits 16|32]"
          " [--counter-offset N] [--p v1,v2,...] [--stats] [--binary] [--noise-counts SIGMA]"
          " [--delay-samples K] [--seed S]\n", prog);
  return 2;
}

int main(int argc, char **argv) {
  double t_end = 20.0, stats_after = -1.0, max_err = 0.0, max_u = 0.0, diverged_at = -1.0, sigma = 0.0;
  long every = 1, n_samples, k, saturated = 0, samples = 0, delay = 0, next_row = 0;
  uint32_t mask = 0xFFFFFFFFu;
  int64_t offset = 0;
  uint64_t rng = 0;
  int i, stats = 0, binary = 0;
  double *pending = NULL; /* the last `delay` commands, a ring indexed by k % delay */
  static const double x1_0[NY] = AOF_X1_0, x2_0[NV] = AOF_X2_0;
  double p[MAX_P] = AOF_PLANT_P;
  double x[NY + NV];
  aof_state ctl;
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
    } else if (strcmp(argv[i], "--stats") == 0) {
      stats = 1;
    } else if (strcmp(argv[i], "--binary") == 0) {
      binary = 1;
    } else if (strcmp(argv[i], "--noise-counts") == 0 && i + 1 < argc) {
      sigma = strtod(argv[++i], &end);
      if (*end != '\0' || !(sigma >= 0.0) || sigma > 1e9) return usage(argv[0]);
    } else if (strcmp(argv[i], "--delay-samples") == 0 && i + 1 < argc) {
      delay = strtol(argv[++i], &end, 10);
      if (*end != '\0' || delay < 0 || delay > MAX_DELAY) return usage(argv[0]);
    } else if (strcmp(argv[i], "--seed") == 0 && i + 1 < argc) {
      if (argv[i + 1][0] == '-') return usage(argv[0]);
      rng = (uint64_t)strtoull(argv[++i], &end, 10);
      if (*end != '\0') return usage(argv[0]);
    } else if (strcmp(argv[i], "--every") == 0 && i + 1 < argc) {
      every = strtol(argv[++i], &end, 10);
      if (*end != '\0' || every < 1) return usage(argv[0]);
    } else if (strcmp(argv[i], "--p") == 0 && i + 1 < argc) {
      /* the plant's parameters, in the order of AOF_PLANT_P_NAMES (Monte Carlo, what-if runs) */
      char *s = argv[++i];
      int j;
      for (j = 0; j < AOF_NP; ++j) {
        p[j] = strtod(s, &end);
        if (end == s || (j + 1 < AOF_NP && *end != ',') || (j + 1 == AOF_NP && *end != '\0')) return usage(argv[0]);
        s = end + 1;
      }
    } else {
      return usage(argv[0]);
    }
  }
  if (delay > 0) {
    pending = calloc((size_t)delay * NU, sizeof(double));
    if (pending == NULL) {
      fprintf(stderr, "%s: no memory for %ld delayed samples\n", argv[0], delay);
      return 1;
    }
  }
  if (binary) {
    static char buf[1 << 16];
    setvbuf(stdout, buf, _IOFBF, sizeof buf);
  }
  aof_init(&ctl);
  ctl.counter_mask = mask;
  for (i = 0; i < NY; ++i) x[i] = x1_0[i];
  for (i = 0; i < NV; ++i) x[NY + i] = x2_0[i];
  n_samples = (long)floor(t_end * AOF_RATE_HZ + 0.5);
  output_header();
  for (k = 0; k <= n_samples; ++k) {
    double t = (double)k / AOF_RATE_HZ;
    int64_t counts[NY];
    int32_t raw[NY];
    aof_real cmd[NU];
    double u[NU], xc[AOF_NX], r1, r2;
    int bad = 0;
    for (i = 0; i < NY; ++i) {
      raw[i] = read_encoder(x[i], encoder_noise(sigma, &rng), &counts[i], mask, offset);
    }
    controller_sample(&ctl, raw, cmd, u, xc, &r1, &r2, &saturated, &max_u);
    delay_commands(pending, k, delay, u);
    ++samples;
    if (NY == 1 && stats_after >= 0.0 && t >= stats_after && fabs(x[NY] - r2) > max_err) max_err = fabs(x[NY] - r2);
    /* a row every `every` samples (k % every == 0) by the index of the next row: no division a sample */
    int keep = k == next_row;
    if (keep) next_row = every > LONG_MAX - next_row ? LONG_MAX : next_row + every;
    if (keep) {
      double row[AOF_NCOL];
      output_row(row, t, counts, x, u, cmd, &ctl, r1, r2, xc);
      if (binary) {
        fwrite(row, sizeof(double), (size_t)AOF_NCOL, stdout);
      } else {
        for (i = 0; i < AOF_NCOL; ++i) {
          const char *sep = i > 0 ? "," : "";
          if (i >= AOF_COL_COUNTS && i < AOF_COL_COUNTS + NY) {
            printf("%s%lld", sep, (long long)row[i]); /* |counts| < 2^53: exact as a double */
          } else if (i == AOF_COL_FAULT) {
            printf("%s%u", sep, (unsigned)row[i]);
          } else {
            printf("%s%.17g", sep, row[i]);
          }
        }
        printf("\n");
      }
    }
    for (i = 0; i < NY + NV; ++i) bad = bad || !(fabs(x[i]) <= DIVERGED);
    if (bad) {
      diverged_at = t;
      break;
    }
    plant_step(x, u, p, 1.0 / AOF_RATE_HZ);
  }
  if (stats || stats_after >= 0.0) {
    fprintf(stderr, "stats: samples %ld, every %ld, saturated %ld, max |u| %.17g, diverged %d, diverged_at %.17g",
            samples, every, saturated, max_u, diverged_at >= 0.0, diverged_at);
    if (stats_after >= 0.0) fprintf(stderr, ", max |x2 - r2| after %g s %.6g", stats_after, max_err);
    fprintf(stderr, ", fault %u\n", (unsigned)ctl.fault);
  }
  free(pending);
  return 0;
}
