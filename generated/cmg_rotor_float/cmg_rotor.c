/* cmg_rotor: adaptive output-feedback controller step (float).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#include <math.h>
#include <stddef.h>

#include "cmg_rotor.h"
#include "cmg_rotor_law.h"

void cmg_rotor_init(cmg_rotor_state *s) {
  int32_t i;
  s->xc[CMG_ROTOR_XC_Z] = 0.0f;
  s->xc[CMG_ROTOR_XC_THETA_HAT_1] = 0.0f;
  s->xc[CMG_ROTOR_XC_THETA_HAT_2] = 2000.0f;
  s->xc[CMG_ROTOR_XC_THETA_HAT_3] = 1.0f;
  s->xc[CMG_ROTOR_XC_R2_DEV] = -30000.0f;
  s->xc[CMG_ROTOR_XC_R3] = 0.0f;
  s->position[0] = 0;
  for (i = 0; i < CMG_ROTOR_NY; ++i) {
    s->last_counts[i] = 0;
    s->u[i] = 0.0f;
  }
  for (i = 0; i < CMG_ROTOR_NX; ++i) {
    s->comp[i] = 0.0f;
  }
  for (i = 0; i < CMG_ROTOR_NEST; ++i) {
    s->est[i] = 0.0f;
  }
  for (i = 0; i < CMG_ROTOR_NBETA; ++i) {
    s->beta[i] = 0.0f;
  }
  s->r1_int = 0;
  s->r1_frac = 0.0f;
  s->counter_mask = CMG_ROTOR_COUNTER_MASK;
  s->started = 0u;
  s->fault = 0u;
}

void cmg_rotor_step(cmg_rotor_state *s, const int32_t counts[CMG_ROTOR_NY], cmg_rotor_real u[CMG_ROTOR_NY]) {
  cmg_rotor_work w;
  int32_t i;
  for (i = 0; i < CMG_ROTOR_NY; ++i) {
    if (s->started != 0u) {
      /* unwrap the counter in integers: the difference modulo 2^bits, as a signed step */
      uint32_t d = ((uint32_t)counts[i] - (uint32_t)s->last_counts[i]) & s->counter_mask;
      int64_t delta = (int64_t)d;
      if (d > (s->counter_mask >> 1u)) {
        delta -= (int64_t)s->counter_mask;
        delta -= 1;
      }
      s->position[i] += delta;
    }
    s->last_counts[i] = counts[i];
    u[i] = 0.0f;
  }
  s->started = 1u;
  if (s->fault == 0u) {
    uint32_t ok = 1u;
    {
      /* the position error formed in integer counts before any rounding */
      int64_t e = s->position[0] - s->r1_int;
      w.y[0] = (cmg_rotor_real)e - s->r1_frac;
    }
    w.arg[0] = w.y;
    w.arg[1] = s->xc;
    w.res[0] = s->u;
    w.res[1] = u;
    w.res[2] = w.xc_next; /* dxc, turned into the next states in place below */
    w.res[3] = s->est;
    w.res[4] = s->beta;
    w.res[5] = &w.dr1;
    w.dr1 = 0.0f; /* the law writes it; set first so that no path reads it unset */
    w.res[6] = NULL;
    w.res[7] = NULL;
    (void)cmg_rotor_law(w.arg, w.res, NULL, NULL, 0);
    /* xc + dxc by compensated (Kahan) summation, clamped, tiny values flushed (codegen.step.integrate) */
    for (i = 0; i < CMG_ROTOR_NX; ++i) {
      cmg_rotor_real d = w.xc_next[i] - s->comp[i];
      cmg_rotor_real t = s->xc[i] + d;
      cmg_rotor_real c = (t - s->xc[i]) - d;
      if ((t > -1e-30f) && (t < 1e-30f)) {
        t = 0.0f;
        c = 0.0f;
      }
      w.xc_next[i] = t;
      w.comp_next[i] = c;
      if (isfinite(t) == 0) {
        ok = 0u;
      }
    }
    for (i = 0; i < CMG_ROTOR_NY; ++i) {
      if (isfinite(s->u[i]) == 0) {
        ok = 0u;
      }
    }
    if (isfinite(w.dr1) == 0) {
      ok = 0u;
    }
    if (ok != 0u) {
      for (i = 0; i < CMG_ROTOR_NX; ++i) {
        s->xc[i] = w.xc_next[i];
        s->comp[i] = w.comp_next[i];
      }
      {
        /* the position reference advances by dr1 counts: the integer part carried into r1_int */
        cmg_rotor_real frac = s->r1_frac + w.dr1;
        cmg_rotor_real k = floorf(frac);
        s->r1_int += (int64_t)k;
        s->r1_frac = frac - k;
      }
    } else {
      s->fault |= CMG_ROTOR_FAULT_NONFINITE;
      for (i = 0; i < CMG_ROTOR_NY; ++i) {
        u[i] = 0.0f;
      }
    }
  }
}
