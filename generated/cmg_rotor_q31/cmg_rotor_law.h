/* cmg_rotor: adaptive output-feedback controller step (q31).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef CMG_ROTOR_LAW_H
#define CMG_ROTOR_LAW_H

/* The law in q31: integers only, every value in its own Q format (a value v is held as the integer
 * v 2^frac), proven to fit its 32-bit word for every input in the envelope the step holds its inputs in.
 * Inputs: y[1] (the position error, counts), xc[6] (z, theta_hat_1, theta_hat_2, theta_hat_3, r2_dev, r3), each in the format CMG_ROTOR_Y_FRAC / CMG_ROTOR_XC_VIEW_FRAC of
 * cmg_rotor.h; outputs in the formats below. */
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  int32_t u[1]; /* Q{13} */
  int32_t u_sat[1]; /* Q{13} */
  int32_t dxc[6]; /* Q{28, 35, 22, 32, 25, 23} */
  int32_t est[3]; /* Q{32, 15, 28} */
  int32_t beta[3]; /* Q{29, 14, 25} */
  int32_t dr1; /* Q23: the reference's advance, counts */
} cmg_rotor_law_out;

void cmg_rotor_law(const int32_t y[1], const int32_t xc[6], cmg_rotor_law_out *out);

#ifdef __cplusplus
}
#endif

#endif
