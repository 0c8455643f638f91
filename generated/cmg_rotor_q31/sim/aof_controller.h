/* cmg_rotor: adaptive output-feedback controller step (q31).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef AOF_CONTROLLER_H
#define AOF_CONTROLLER_H

/* Generic names for the simulated target loop (adaptive_of/harness/loop.c). */
#include "cmg_rotor.h"
#include "cmg_rotor_target.h"
#include "cmg_rotor_plant.h"

typedef cmg_rotor_state aof_state;
typedef cmg_rotor_real aof_real;
#define aof_init cmg_rotor_init
#define aof_plant cmg_rotor_plant
#define aof_plant_work cmg_rotor_plant_work
#define AOF_NAME "cmg_rotor"
#define AOF_REAL "q31"
#define AOF_NY CMG_ROTOR_NY
#define AOF_NP CMG_ROTOR_NP
#define AOF_NEST CMG_ROTOR_NEST
#define AOF_NBETA CMG_ROTOR_NBETA
#define AOF_NX CMG_ROTOR_NX
#define AOF_U_MAX CMG_ROTOR_U_MAX
#define AOF_XC_NAMES {"z", "theta_hat_1", "theta_hat_2", "theta_hat_3", "r2_dev", "r3"}
#define AOF_EST_NAMES {"theta_1", "theta_2", "theta_3"}
#define AOF_R2_INDEX 4   /* xc[AOF_R2_INDEX] is r2 - AOF_R2_OFFSET; -1: no velocity reference */
#define AOF_R2_OFFSET 30000.0
#define AOF_RATE_HZ CMG_ROTOR_RATE_HZ
#define AOF_COUNTS_PER_UNIT CMG_ROTOR_COUNTS_PER_UNIT
#define AOF_DAC_MAX CMG_ROTOR_DAC_MAX
#define AOF_DAC_MIN CMG_ROTOR_DAC_MIN
#define AOF_U_PER_DAC CMG_ROTOR_U_PER_DAC
#define AOF_X1_0 CMG_ROTOR_X1_0
#define AOF_X2_0 CMG_ROTOR_X2_0
#define AOF_PLANT_P CMG_ROTOR_PLANT_P
#define AOF_PLANT_P_NAMES CMG_ROTOR_PLANT_P_NAMES
#define AOF_PLANT_SZ_ARG CMG_ROTOR_PLANT_SZ_ARG
#define AOF_PLANT_SZ_RES CMG_ROTOR_PLANT_SZ_RES
#define AOF_PLANT_SZ_IW CMG_ROTOR_PLANT_SZ_IW
#define AOF_PLANT_SZ_W CMG_ROTOR_PLANT_SZ_W
/* One sample of the controller: raw counters in, saturated commands (DAC counts) out. */
#define aof_step cmg_rotor_step
#define AOF_STEP(s, raw, u) cmg_rotor_step((s), (raw), (u))
/* The values the loop logs, as doubles: every integer of the q31 controller over 2^(its fraction bits). */
#include <math.h>
static inline double aof_xc_value(const aof_state *s, int i) {
  static const int frac[CMG_ROTOR_NX] = CMG_ROTOR_XC_FRAC;
  return ldexp((double)s->xc[i], -frac[i]);
}
static inline double aof_est_value(const aof_state *s, int i) {
  static const int frac[CMG_ROTOR_NEST] = CMG_ROTOR_EST_FRAC;
  return ldexp((double)s->est[i], -frac[i]);
}
static inline double aof_beta_value(const aof_state *s, int i) {
  static const int frac[CMG_ROTOR_NBETA] = CMG_ROTOR_BETA_FRAC;
  return ldexp((double)s->beta[i], -frac[i]);
}
#define AOF_U_UNSAT(s, i) ldexp((double)(s)->u[i], -CMG_ROTOR_U_FRAC)
#define AOF_CMD_VALUE(c) ldexp((double)(c), -CMG_ROTOR_U_FRAC)
#define AOF_XC_VALUE(s, i) aof_xc_value((s), (i))
#define AOF_EST_VALUE(s, i) aof_est_value((s), (i))
#define AOF_BETA_VALUE(s, i) aof_beta_value((s), (i))
#define AOF_R1_VALUE(s) ((double)(s)->r1_int + ldexp((double)(s)->r1_frac, -32))

#endif
