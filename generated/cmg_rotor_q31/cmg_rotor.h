/* cmg_rotor: adaptive output-feedback controller step (q31).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef CMG_ROTOR_H
#define CMG_ROTOR_H

/* The cmg_rotor controller in q31 (integers only: no floating point, no heap, no writable globals),
 * the only header an application includes.
 *
 *   cmg_rotor_state s;                 every byte the controller keeps between samples
 *   cmg_rotor_init(&s);                the spec's initial conditions; the flags cleared
 *   cmg_rotor_step(&s, counts, u);     one sample, 1000 times a second:
 *       counts[CMG_ROTOR_NY]  in: the raw encoder counters (int32_t; they may wrap, see CMG_ROTOR_COUNTER_MASK)
 *       u[CMG_ROTOR_NY]       out: the commands in DAC counts as Q13 integers (u / 2^13; CMG_ROTOR_U_TO_DAC(u)
 *                        rounds one to the nearest code), saturated to [CMG_ROTOR_U_MIN, CMG_ROTOR_U_MAX]
 *
 * Formats and proof. Every value of the law has its own Q format (v held as v 2^frac in 32 bits), chosen
 * from its proven range over the envelope below (prove-c's: the nominal C loop, the certificate and the projection box, widened); the states are int64
 * accumulators (CMG_ROTOR_XC_FRAC) whose increments add exactly. The step saturates its inputs at the envelope:
 * the position error at [-106, 59] counts, each state at its box (s.saturated counts the samples where
 * that acted; inside the envelope it never does). Proven bounds of |this step - the exact law| over the
 * envelope, per sample: command 0.0196 DAC counts; the states' increments z 8.44e-09, theta_hat_1 9.39e-11, theta_hat_2 5.23e-05, theta_hat_3 1.08e-09, r2_dev 5.89e-08, r3 2.56e-07.
 *
 * s.xc (indices CMG_ROTOR_XC_*, Q CMG_ROTOR_XC_FRAC), s.u (Q13), s.est (Q CMG_ROTOR_EST_FRAC) and s.beta
 * (Q CMG_ROTOR_BETA_FRAC) are the last sample's values, for logging; s.r1_int + s.r1_frac / 2^32 the position
 * reference in counts.
 *
 * Sizes (a test compiles sizeof against these numbers):
 *   sizeof(cmg_rotor_state) = 120 B on LP64 (x86-64, AArch64), 120 B on ILP32 (Cortex-M, arm-none-eabi)
 *   sizeof(cmg_rotor_work)  = 88 B on LP64, 88 B on ILP32 */

#include <stdint.h>

#include "cmg_rotor_law.h"

#ifdef __cplusplus
extern "C" { /* the controller is C; a C++ loop links it as such */
#endif

typedef int32_t cmg_rotor_real; /* a command: Q13 DAC counts */

#define CMG_ROTOR_NX 6          /* controller states: z, theta_hat_1, theta_hat_2, theta_hat_3, r2_dev, r3 */
#define CMG_ROTOR_NY 1          /* measured positions (encoder counters) and commands */
#define CMG_ROTOR_NEST 3        /* estimates theta_hat_i + beta_i */
#define CMG_ROTOR_NBETA 3       /* I&I terms beta_i */
#define CMG_ROTOR_RATE_HZ_INT 1000  /* samples per second */
#define CMG_ROTOR_U_MAX INT32_C(268427264) /* command limit: 32767 DAC counts as a Q13 integer */
#define CMG_ROTOR_U_MIN INT32_C(-268427264) /* the lowest command: -32767 DAC counts (-CMG_ROTOR_U_MAX: a symmetric actuator) */
#define CMG_ROTOR_U_FRAC 13      /* fraction bits of a command */
#define CMG_ROTOR_U_TO_DAC(v) ((int32_t)(((v) + (1 << (CMG_ROTOR_U_FRAC - 1))) >> CMG_ROTOR_U_FRAC)) /* to the nearest code */
#define CMG_ROTOR_Y_FRAC {24}
#define CMG_ROTOR_XC_VIEW_FRAC {25, 36, 19, 30, 15, 17}
#define CMG_ROTOR_XC_FRAC {28, 36, 22, 32, 25, 23}
#define CMG_ROTOR_EST_FRAC {32, 15, 28}
#define CMG_ROTOR_BETA_FRAC {29, 14, 25}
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

/* Fault flags (latched until cmg_rotor_init). Integers cannot become NaN: CMG_ROTOR_FAULT_NONFINITE is never set,
 * kept so that every precision has the same flags. */
#define CMG_ROTOR_FAULT_NONFINITE 1u

/* The controller's state: what it keeps from one sample to the next. */
typedef struct {
  int64_t position[CMG_ROTOR_NY];    /* unwrapped encoder positions, counts */
  int64_t r1_int;                    /* position reference: integer counts ... */
  int64_t xc[CMG_ROTOR_NX];          /* z, theta_hat_1, theta_hat_2, theta_hat_3, r2_dev, r3: accumulators, Q CMG_ROTOR_XC_FRAC */
  int32_t last_counts[CMG_ROTOR_NY]; /* last raw counter values */
  uint32_t counter_mask;             /* CMG_ROTOR_COUNTER_MASK, or set after init */
  uint32_t started;                  /* 0 until the first sample */
  uint32_t fault;                    /* CMG_ROTOR_FAULT_* bits, latched until init */
  uint32_t r1_frac;                  /* ... plus r1_frac / 2^32 */
  uint32_t saturated;                /* samples whose inputs the step saturated at the envelope */
  int32_t u[CMG_ROTOR_NY];           /* commands before saturation, Q13 DAC counts, last sample */
  int32_t est[CMG_ROTOR_NEST];       /* theta_hat_i + beta_i, Q CMG_ROTOR_EST_FRAC, last sample */
  int32_t beta[CMG_ROTOR_NBETA];     /* beta_i, Q CMG_ROTOR_BETA_FRAC, last sample */
} cmg_rotor_state;

/* The step's scratch, on its stack: meaningless between calls. */
typedef struct {
  int32_t y[CMG_ROTOR_NY];        /* the law's input y, Q CMG_ROTOR_Y_FRAC */
  int32_t x[CMG_ROTOR_NX];        /* the states as the law reads them, Q CMG_ROTOR_XC_VIEW_FRAC */
  cmg_rotor_law_out out; /* the law's outputs */
} cmg_rotor_work;

/* Load the spec's initial conditions and clear the flags. */
void cmg_rotor_init(cmg_rotor_state *s);

/* One sample: unwrap the counters, evaluate the law, write the saturated commands to u. */
void cmg_rotor_step(cmg_rotor_state *s, const int32_t counts[CMG_ROTOR_NY], cmg_rotor_real u[CMG_ROTOR_NY]);

#ifdef __cplusplus
}
#endif

#endif
