/* cmg_rotor: adaptive output-feedback controller step (double).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef CMG_ROTOR_H
#define CMG_ROTOR_H

/* The cmg_rotor controller, the only header an application includes.
 *
 *   cmg_rotor_state s;                 every byte the controller keeps between samples: no heap, no globals
 *   cmg_rotor_init(&s);                the spec's initial conditions; the fault flags cleared
 *   cmg_rotor_step(&s, counts, u);     one sample, every CMG_ROTOR_DT s:
 *       counts[CMG_ROTOR_NY]  in: the raw encoder counters (int32_t; they may wrap, see CMG_ROTOR_COUNTER_MASK)
 *       u[CMG_ROTOR_NY]       out: the commands, DAC counts, saturated to [CMG_ROTOR_U_MIN, CMG_ROTOR_U_MAX]
 *
 * The same signature for one position or several. The step cannot fail: when a result is not finite
 * the commands are 0, the states keep their last finite values and CMG_ROTOR_FAULT_NONFINITE is latched in
 * s.fault; from then on the step only follows the counters and writes 0 until cmg_rotor_init. s.xc (indices
 * CMG_ROTOR_XC_*), s.est, s.beta and s.u are the last sample's values, for logging; s.counter_mask may be set
 * after init for a narrower counter. The step's scratch, cmg_rotor_work (CasADi's arguments and results),
 * lives on the step's own stack, never in the state.
 *
 * Sizes (a test compiles sizeof against these numbers):
 *   sizeof(cmg_rotor_state) = 192 B on LP64 (x86-64, AArch64), 192 B on ILP32 (Cortex-M, arm-none-eabi)
 *   sizeof(cmg_rotor_work)  = 192 B on LP64, 152 B on ILP32
 * cmg_rotor_work is sized from CasADi's cmg_rotor_law_SZ_*: SZ_ARG 2, SZ_RES 8, SZ_IW 0, SZ_W 0
 * (a size of 0 declares no array). */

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
#define CMG_ROTOR_U_MIN -32767.0 /* the lowest command, DAC counts (-CMG_ROTOR_U_MAX: a symmetric actuator) */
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

/* The controller's state: what it keeps from one sample to the next. */
typedef struct {
  int64_t position[CMG_ROTOR_NY];       /* unwrapped encoder positions, counts */
  int64_t r1_int;                       /* position reference: integer counts ... */
  int32_t last_counts[CMG_ROTOR_NY];    /* last raw counter values */
  uint32_t counter_mask;                /* CMG_ROTOR_COUNTER_MASK, or set after init */
  uint32_t started;                     /* 0 until the first sample */
  uint32_t fault;                       /* CMG_ROTOR_FAULT_* bits, latched until init */
  cmg_rotor_real xc[CMG_ROTOR_NX];      /* z, theta_hat_1, theta_hat_2, theta_hat_3, r2_dev, r3 */
  cmg_rotor_real comp[CMG_ROTOR_NX];    /* Kahan compensation of each state */
  cmg_rotor_real r1_frac;               /* ... plus a fraction in [0, 1) */
  cmg_rotor_real u[CMG_ROTOR_NY];       /* commands before saturation, DAC counts, last sample */
  cmg_rotor_real est[CMG_ROTOR_NEST];   /* theta_hat_i + beta_i, last sample */
  cmg_rotor_real beta[CMG_ROTOR_NBETA]; /* beta_i, last sample */
} cmg_rotor_state;

/* The step's scratch, on its stack: meaningless between calls. */
typedef struct {
  const cmg_rotor_real *arg[2];           /* CasADi's inputs: y, xc */
  cmg_rotor_real *res[8];                 /* CasADi's outputs: u, u_sat, dxc, est, beta, dr1, xc_lo, xc_hi */
  cmg_rotor_real y[CMG_ROTOR_NY];         /* the law's input: position error or positions, counts */
  cmg_rotor_real xc_next[CMG_ROTOR_NX];   /* the law's increments dxc, then the next states */
  cmg_rotor_real comp_next[CMG_ROTOR_NX]; /* the next Kahan compensations */
  cmg_rotor_real dr1;                     /* the position reference's advance this sample, counts */
} cmg_rotor_work;

/* Load the spec's initial conditions and clear the fault flags. */
void cmg_rotor_init(cmg_rotor_state *s);

/* One sample: unwrap the counters, evaluate the law, write the saturated commands to u. */
void cmg_rotor_step(cmg_rotor_state *s, const int32_t counts[CMG_ROTOR_NY], cmg_rotor_real u[CMG_ROTOR_NY]);

#ifdef __cplusplus
}
#endif

#endif
