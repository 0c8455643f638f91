/* cmg_rotor: adaptive output-feedback controller step (float).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.1.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef AOF_CONTROLLER_H
#define AOF_CONTROLLER_H

#include "cmg_rotor.h"
#include "cmg_rotor_target.h"

typedef cmg_rotor_state aof_state;
typedef cmg_rotor_real aof_real;
#define aof_init cmg_rotor_init
#define aof_step cmg_rotor_step
#define AOF_NAME "cmg_rotor"
#define AOF_REAL "float"
#define AOF_NEST CMG_ROTOR_NEST
#define AOF_NX CMG_ROTOR_NX
#define AOF_U_MAX CMG_ROTOR_U_MAX
#define AOF_THETA_HAT_INDEX {1, 2, 3}
#define AOF_XC_NAMES {"z", "theta_hat_1", "theta_hat_2", "theta_hat_3", "r2_dev", "r3"}
#define AOF_R2_INDEX 4   /* xc[AOF_R2_INDEX] is r2 - AOF_R2_OFFSET */
#define AOF_R2_OFFSET 30000.0
#define AOF_RATE_HZ CMG_ROTOR_RATE_HZ
#define AOF_DAC_MAX CMG_ROTOR_DAC_MAX
#define AOF_X1_0 CMG_ROTOR_X1_0
#define AOF_X2_0 CMG_ROTOR_X2_0
#define AOF_PLANT_A CMG_ROTOR_PLANT_A
#define AOF_PLANT_B CMG_ROTOR_PLANT_B
#define AOF_PLANT_C CMG_ROTOR_PLANT_C
#define AOF_PLANT_F CMG_ROTOR_PLANT_F

#endif
