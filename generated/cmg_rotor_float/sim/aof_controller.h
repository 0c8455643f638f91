/* cmg_rotor: adaptive output-feedback controller step (float).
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
#define AOF_REAL "float"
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
/* The values the loop logs, as doubles: the command before saturation, a command, the states, the
 * estimates, the I&I terms and the position reference (counts). */
#define AOF_U_UNSAT(s, i) ((double)(s)->u[i])
#define AOF_CMD_VALUE(c) ((double)(c))
#define AOF_XC_VALUE(s, i) ((double)(s)->xc[i])
#define AOF_EST_VALUE(s, i) ((double)(s)->est[i])
#define AOF_BETA_VALUE(s, i) ((double)(s)->beta[i])
#define AOF_R1_VALUE(s) ((double)(s)->r1_int + (double)(s)->r1_frac)

#endif
