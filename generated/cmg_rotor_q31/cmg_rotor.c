/* cmg_rotor: adaptive output-feedback controller step (q31).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#include <stddef.h>
#include <stdint.h>

#include "cmg_rotor.h"
#include "cmg_rotor_law.h"

void cmg_rotor_init(cmg_rotor_state *s) {
  int32_t i;
  s->xc[0] = INT64_C(0); /* z = 0 */
  s->xc[1] = INT64_C(0); /* theta_hat_1 = 0 */
  s->xc[2] = INT64_C(8388608000); /* theta_hat_2 = 2000 */
  s->xc[3] = INT64_C(4294967296); /* theta_hat_3 = 1 */
  s->xc[4] = INT64_C(-1006632960000); /* r2_dev = -30000 */
  s->xc[5] = INT64_C(0); /* r3 = 0 */
  s->position[0] = 0;
  for (i = 0; i < CMG_ROTOR_NY; ++i) {
    s->last_counts[i] = 0;
  }
  for (i = 0; i < CMG_ROTOR_NY; ++i) {
    s->u[i] = 0;
  }
  for (i = 0; i < CMG_ROTOR_NEST; ++i) {
    s->est[i] = 0;
  }
  for (i = 0; i < CMG_ROTOR_NBETA; ++i) {
    s->beta[i] = 0;
  }
  s->r1_int = 0;
  s->r1_frac = 0u;
  s->counter_mask = CMG_ROTOR_COUNTER_MASK;
  s->started = 0u;
  s->fault = 0u;
  s->saturated = 0u;
}

void cmg_rotor_step(cmg_rotor_state *s, const int32_t counts[CMG_ROTOR_NY], cmg_rotor_real u[CMG_ROTOR_NY]) {
  cmg_rotor_work w;
  int32_t i;
  uint32_t sat = 0u;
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
  }
  for (i = 0; i < CMG_ROTOR_NY; ++i) {
    u[i] = 0;
  }
  s->started = 1u;
  if (s->fault == 0u) {
    {
      /* the position error in int64 counts, saturated at the envelope, then less the reference's fraction */
      int64_t e = s->position[0] - s->r1_int;
      if (e < INT64_C(-106)) {
        e = INT64_C(-106);
        sat = 1u;
      } else if (e > INT64_C(59)) {
        e = INT64_C(59);
        sat = 1u;
      } else {
        /* inside the envelope */
      }
      w.y[0] = ((int32_t)e * 16777216) - (int32_t)((s->r1_frac + 128u) >> 8u);
    }
    w.x[0] = (int32_t)((s->xc[0] + INT64_C(4)) >> 3); /* z: Q28 -> Q25 */
    w.x[1] = (int32_t)s->xc[1]; /* theta_hat_1: Q36 */
    w.x[2] = (int32_t)((s->xc[2] + INT64_C(4)) >> 3); /* theta_hat_2: Q22 -> Q19 */
    w.x[3] = (int32_t)((s->xc[3] + INT64_C(2)) >> 2); /* theta_hat_3: Q32 -> Q30 */
    w.x[4] = (int32_t)((s->xc[4] + INT64_C(512)) >> 10); /* r2_dev: Q25 -> Q15 */
    w.x[5] = (int32_t)((s->xc[5] + INT64_C(32)) >> 6); /* r3: Q23 -> Q17 */
    cmg_rotor_law(w.y, w.x, &w.out);
    {
      /* z += dxc (Q28 -> Q28, exact); saturated at the envelope [-35.2, 9.1] */
      int64_t t = s->xc[0] + (int64_t)w.out.dxc[0] * INT64_C(1);
      if (t < INT64_C(-9448928051)) {
        t = INT64_C(-9448928051);
        sat = 1u;
      } else if (t > INT64_C(2442762649)) {
        t = INT64_C(2442762649);
        sat = 1u;
      } else {
        /* inside the envelope */
      }
      s->xc[0] = t;
    }
    {
      /* theta_hat_1 += dxc (Q35 -> Q36, exact); saturated at the envelope [-0.0246, 0.019] */
      int64_t t = s->xc[1] + (int64_t)w.out.dxc[1] * INT64_C(2);
      if (t < INT64_C(-1690499127)) {
        t = INT64_C(-1690499127);
        sat = 1u;
      } else if (t > INT64_C(1305670057)) {
        t = INT64_C(1305670057);
        sat = 1u;
      } else {
        /* inside the envelope */
      }
      s->xc[1] = t;
    }
    {
      /* theta_hat_2 += dxc (Q22 -> Q22, exact); saturated at the envelope [1520, 2880] */
      int64_t t = s->xc[2] + (int64_t)w.out.dxc[2] * INT64_C(1);
      if (t < INT64_C(6375342080)) {
        t = INT64_C(6375342080);
        sat = 1u;
      } else if (t > INT64_C(12079595520)) {
        t = INT64_C(12079595520);
        sat = 1u;
      } else {
        /* inside the envelope */
      }
      s->xc[2] = t;
    }
    {
      /* theta_hat_3 += dxc (Q32 -> Q32, exact); saturated at the envelope [0.64, 1.64] */
      int64_t t = s->xc[3] + (int64_t)w.out.dxc[3] * INT64_C(1);
      if (t < INT64_C(2748779070)) {
        t = INT64_C(2748779070);
        sat = 1u;
      } else if (t > INT64_C(7043746365)) {
        t = INT64_C(7043746365);
        sat = 1u;
      } else {
        /* inside the envelope */
      }
      s->xc[3] = t;
    }
    {
      /* r2_dev += dxc (Q25 -> Q25, exact); saturated at the envelope [-39000, 9000] */
      int64_t t = s->xc[4] + (int64_t)w.out.dxc[4] * INT64_C(1);
      if (t < INT64_C(-1308622848000)) {
        t = INT64_C(-1308622848000);
        sat = 1u;
      } else if (t > INT64_C(301989888000)) {
        t = INT64_C(301989888000);
        sat = 1u;
      } else {
        /* inside the envelope */
      }
      s->xc[4] = t;
    }
    {
      /* r3 += dxc (Q23 -> Q23, exact); saturated at the envelope [-3400, 14400] */
      int64_t t = s->xc[5] + (int64_t)w.out.dxc[5] * INT64_C(1);
      if (t < INT64_C(-28521267200)) {
        t = INT64_C(-28521267200);
        sat = 1u;
      } else if (t > INT64_C(120795955200)) {
        t = INT64_C(120795955200);
        sat = 1u;
      } else {
        /* inside the envelope */
      }
      s->xc[5] = t;
    }
    {
      /* the position reference advances by dr1 counts (Q23 -> Q32, exact): carried into r1_int */
      int64_t total = (int64_t)s->r1_frac + (int64_t)w.out.dr1 * INT64_C(512);
      s->r1_int += total >> 32;
      s->r1_frac = (uint32_t)((uint64_t)total & 0xFFFFFFFFu);
    }
    u[0] = w.out.u_sat[0];
    s->u[0] = w.out.u[0];
    for (i = 0; i < 3; ++i) {
      s->est[i] = w.out.est[i];
    }
    for (i = 0; i < 3; ++i) {
      s->beta[i] = w.out.beta[i];
    }
    if (sat != 0u) {
      s->saturated += 1u;
    }
  }
}
