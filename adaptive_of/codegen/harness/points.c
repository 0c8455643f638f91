/* The generated step at many given states: the round-off measurement's side of the C (prove-c --roundoff).
 *
 * Hand-written and plant-agnostic, like loop.c: it calls the controller through aof_controller.h
 * only. Two modes, both reading native doubles from stdin and writing native doubles to stdout.
 *
 *   points           per record: xc[NX], comp[NX], r1_frac, position[NY] (whole counts before the
 *                    sample), r1_int, change[NY] (the encoder's change this sample, whole counts);
 *                    the step runs once from that state (started, last counters 0).
 *   sequence EVERY   the raw counters of a run, NY a sample, from aof_init; for every sample k >= 1
 *                    with k % EVERY == 0 the record above of the state the step starts from.
 *
 * Each step writes, after its input record in sequence mode: u[NU] (the saturated commands the
 * step returns), u_unsat[NU], xc[NX], comp[NX], r1_int, r1_frac, fault (the state after it). */
#include "aof_controller.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef AOF_NU
#define AOF_NU AOF_NY
#endif
#define NIN (2 * AOF_NX + 2 + 2 * AOF_NY)
#define NOUT (2 * AOF_NU + 2 * AOF_NX + 3)

static void emit(const double *v, size_t n) {
  if (fwrite(v, sizeof(double), n, stdout) != n) {
    exit(3);
  }
}

static void result(const aof_state *s, const aof_real u[AOF_NU]) {
  double out[NOUT];
  size_t k = 0;
  int i;
  for (i = 0; i < AOF_NU; ++i) out[k++] = (double)u[i];
  for (i = 0; i < AOF_NU; ++i) out[k++] = (double)s->u[i];
  for (i = 0; i < AOF_NX; ++i) out[k++] = (double)s->xc[i];
  for (i = 0; i < AOF_NX; ++i) out[k++] = (double)s->comp[i];
  out[k++] = (double)s->r1_int;
  out[k++] = (double)s->r1_frac;
  out[k++] = (double)s->fault;
  emit(out, k);
}

static void record(const aof_state *s, const int32_t raw[AOF_NY]) {
  double in[NIN];
  size_t k = 0;
  int i;
  for (i = 0; i < AOF_NX; ++i) in[k++] = (double)s->xc[i];
  for (i = 0; i < AOF_NX; ++i) in[k++] = (double)s->comp[i];
  in[k++] = (double)s->r1_frac;
  for (i = 0; i < AOF_NY; ++i) in[k++] = (double)s->position[i];
  in[k++] = (double)s->r1_int;
  for (i = 0; i < AOF_NY; ++i) {
    uint32_t d = ((uint32_t)raw[i] - (uint32_t)s->last_counts[i]) & s->counter_mask;
    int64_t delta = (int64_t)d;
    if (d > (s->counter_mask >> 1u)) delta -= (int64_t)s->counter_mask + 1;
    in[k++] = (double)delta;
  }
  emit(in, k);
}

static int points(void) {
  double in[NIN];
  aof_state s;
  int32_t raw[AOF_NY];
  aof_real u[AOF_NU];
  int i;
  while (fread(in, sizeof(double), NIN, stdin) == NIN) {
    size_t k = 0;
    aof_init(&s);
    s.started = 1u;
    for (i = 0; i < AOF_NX; ++i) s.xc[i] = (aof_real)in[k++];
    for (i = 0; i < AOF_NX; ++i) s.comp[i] = (aof_real)in[k++];
    s.r1_frac = (aof_real)in[k++];
    for (i = 0; i < AOF_NY; ++i) s.position[i] = (int64_t)in[k++];
    s.r1_int = (int64_t)in[k++];
    for (i = 0; i < AOF_NY; ++i) {
      s.last_counts[i] = 0;
      raw[i] = (int32_t)(uint32_t)(uint64_t)(int64_t)in[k++];
    }
    AOF_STEP(&s, raw, u);
    result(&s, u);
  }
  return 0;
}

static int sequence(long every) {
  double in[AOF_NY];
  aof_state s;
  int32_t raw[AOF_NY];
  aof_real u[AOF_NU];
  long k = 0;
  int i;
  aof_init(&s);
  while (fread(in, sizeof(double), AOF_NY, stdin) == AOF_NY) {
    int keep = k >= 1 && k % every == 0;
    for (i = 0; i < AOF_NY; ++i) raw[i] = (int32_t)(uint32_t)(uint64_t)(int64_t)in[i];
    if (keep) record(&s, raw);
    AOF_STEP(&s, raw, u);
    if (keep) result(&s, u);
    ++k;
  }
  return 0;
}

int main(int argc, char **argv) {
  if (argc == 2 && strcmp(argv[1], "points") == 0) return points();
  if (argc == 3 && strcmp(argv[1], "sequence") == 0) {
    long every = strtol(argv[2], NULL, 10);
    if (every >= 1) return sequence(every);
  }
  fprintf(stderr, "usage: %s points | sequence EVERY (binary doubles on stdin)\n", argv[0]);
  return 2;
}
