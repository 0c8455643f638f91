/* cmg_rotor: adaptive output-feedback controller step (target).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.1.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef CMG_ROTOR_TARGET_H
#define CMG_ROTOR_TARGET_H

#define CMG_ROTOR_RATE_HZ 1000.0
#define CMG_ROTOR_COUNTS_PER_REV 6667
#define CMG_ROTOR_DAC_MAX 32767
#define CMG_ROTOR_X1_0 0.0
#define CMG_ROTOR_X2_0 0.0
#define CMG_ROTOR_PLANT_A 0.003
#define CMG_ROTOR_PLANT_B 0.8065
#define CMG_ROTOR_PLANT_C 0.0096
#define CMG_ROTOR_PLANT_F 1799.3

#endif
