/* cmg_rotor: adaptive output-feedback controller step (double).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#include "cmg_rotor.h"
#include "cmg_rotor_law.h"

#include <math.h>

void cmg_rotor_init(cmg_rotor_state *s) {
  int i;
  s->xc[0] = 0.0; /* z */
  s->xc[1] = 0.0; /* theta_hat_1 */
  s->xc[2] = 2000.0; /* theta_hat_2 */
  s->xc[3] = 1.0; /* theta_hat_3 */
  s->xc[4] = -30000.0; /* r2_dev */
  s->xc[5] = 0.0; /* r3 */
  s->position = 0;
  s->last_counts = 0;
  s->counter_mask = CMG_ROTOR_COUNTER_MASK;
  s->started = 0;
  s->r1_int = 0;
  s->r1_frac = 0;
  s->u = 0;
  s->u_sat = 0;
  s->dr1 = 0;
  s->fault = 0u;
  for (i = 0; i < CMG_ROTOR_NEST; ++i) s->est[i] = 0;
  for (i = 0; i < CMG_ROTOR_NBETA; ++i) s->beta[i] = 0;
  for (i = 0; i < CMG_ROTOR_NX; ++i) s->comp[i] = 0;
}

cmg_rotor_real cmg_rotor_step(cmg_rotor_state *s, int32_t counts) {
  cmg_rotor_real y;
  int i, ok;
  if (s->started) {
    /* unwrap the counter in integers: the difference modulo 2^bits, as a signed step */
    uint32_t d = ((uint32_t)counts - (uint32_t)s->last_counts) & s->counter_mask;
    int64_t delta = (int64_t)d;
    if (d > (s->counter_mask >> 1)) delta -= (int64_t)s->counter_mask + 1;
    s->position += delta;
  }
  s->started = 1;
  s->last_counts = counts;
  if (s->fault) return 0;
  /* position error formed in integer counts before any rounding */
  y = (cmg_rotor_real)(s->position - s->r1_int) - s->r1_frac;
  s->arg[0] = &y;
  s->arg[1] = s->xc;
  s->res[0] = &s->u;
  s->res[1] = &s->u_sat;
  s->res[2] = s->dxc;
  s->res[3] = s->est;
  s->res[4] = s->beta;
  s->res[5] = &s->dr1;
  s->res[6] = 0;
  s->res[7] = 0;
  cmg_rotor_law(s->arg, s->res, s->iw, s->w, 0);
  /* xc + dxc by compensated (Kahan) summation, clamped, tiny values flushed (adaptive_of.discrete.integrate) */
  for (i = 0; i < CMG_ROTOR_NX; ++i) {
    cmg_rotor_real d = s->dxc[i] - s->comp[i];
    cmg_rotor_real t = s->xc[i] + d;
    cmg_rotor_real c = (t - s->xc[i]) - d;
    if (t > -1e-30 && t < 1e-30) {
      t = 0;
      c = 0;
    }
    s->xc_next[i] = t;
    s->comp_next[i] = c;
  }
  ok = isfinite(s->u) && isfinite(s->dr1);
  for (i = 0; i < CMG_ROTOR_NX; ++i) ok = ok && isfinite(s->xc_next[i]);
  if (!ok) {
    s->fault |= CMG_ROTOR_FAULT_NONFINITE;
    return 0;
  }
  for (i = 0; i < CMG_ROTOR_NX; ++i) {
    s->xc[i] = s->xc_next[i];
    s->comp[i] = s->comp_next[i];
  }
  {
    cmg_rotor_real frac = s->r1_frac + s->dr1;
    cmg_rotor_real k = floor(frac);
    s->r1_int += (int64_t)k;
    s->r1_frac = frac - k;
  }
  return s->u_sat;
}
