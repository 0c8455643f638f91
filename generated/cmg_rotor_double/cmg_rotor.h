/* cmg_rotor: adaptive output-feedback controller step (double).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef CMG_ROTOR_H
#define CMG_ROTOR_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" { /* the controller is C; a C++ loop links it as such */
#endif

typedef double cmg_rotor_real;

#define CMG_ROTOR_NX 6          /* controller states: z, theta_hat_1, theta_hat_2, theta_hat_3, r2_dev, r3 */
#define CMG_ROTOR_NY 1          /* measured positions (encoder counters) and commands */
#define CMG_ROTOR_NEST 3        /* estimates theta_hat_i + beta_i */
#define CMG_ROTOR_NBETA 3       /* I&I terms beta_i */
#define CMG_ROTOR_DT 0.001     /* sample period, s */
#define CMG_ROTOR_U_MAX 32767.0 /* command limit, DAC counts */
#define CMG_ROTOR_XC_Z 0
#define CMG_ROTOR_XC_THETA_HAT_1 1
#define CMG_ROTOR_XC_THETA_HAT_2 2
#define CMG_ROTOR_XC_THETA_HAT_3 3
#define CMG_ROTOR_XC_R2_DEV 4
#define CMG_ROTOR_XC_R3 5

/* Width of the hardware encoder counter: the step unwraps differences modulo 2^bits. */
#ifndef CMG_ROTOR_COUNTER_MASK
#define CMG_ROTOR_COUNTER_MASK 0xFFFFFFFFu /* 32-bit; 0xFFFFu for a 16-bit counter */
#endif

/* Fault flags (latched until cmg_rotor_init). */
#define CMG_ROTOR_FAULT_NONFINITE 1u

/* The whole controller: no heap, no globals. CasADi's work arrays are sized from
 * cmg_rotor_law_work (sz_arg 2, sz_res 8, sz_iw 0, sz_w 29). */
typedef struct {
  cmg_rotor_real xc[CMG_ROTOR_NX];        /* z, theta_hat_1, theta_hat_2, theta_hat_3, r2_dev, r3 */
  int64_t position;          /* unwrapped encoder position, counts */
  int32_t last_counts;       /* last raw counter value */
  uint32_t counter_mask;     /* CMG_ROTOR_COUNTER_MASK, or set after init */
  int started;               /* 0 until the first sample */
  int64_t r1_int;            /* position reference: integer counts ... */
  cmg_rotor_real r1_frac;           /* ... plus a fraction in [0, 1) */
  cmg_rotor_real u;                 /* command before saturation, last sample */
  cmg_rotor_real est[CMG_ROTOR_NEST];     /* theta_hat_i + beta_i, last sample */
  cmg_rotor_real beta[CMG_ROTOR_NBETA];    /* beta_i, last sample */
  uint32_t fault;            /* CMG_ROTOR_FAULT_* bits */
  /* outputs and work of the CasADi law */
  cmg_rotor_real comp[CMG_ROTOR_NX];      /* Kahan compensation of each state */
  cmg_rotor_real u_sat;
  cmg_rotor_real dxc[CMG_ROTOR_NX];       /* Euler increments T * f(xc, y) */
  cmg_rotor_real xc_next[CMG_ROTOR_NX];
  cmg_rotor_real comp_next[CMG_ROTOR_NX];
  cmg_rotor_real dr1;
  const cmg_rotor_real *arg[2];
  cmg_rotor_real *res[8];
  int iw[1];
  cmg_rotor_real w[29];
} cmg_rotor_state;

/* Load the spec's initial conditions and clear the fault flags. */
void cmg_rotor_init(cmg_rotor_state *s);

/* One sample: takes the raw encoder counter (it may wrap), returns the saturated
 * command in DAC counts. On a non-finite result the command is 0 and the fault is latched. */
cmg_rotor_real cmg_rotor_step(cmg_rotor_state *s, int32_t counts);

#ifdef __cplusplus
}
#endif

#endif
