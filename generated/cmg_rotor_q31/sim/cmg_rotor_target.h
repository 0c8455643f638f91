/* cmg_rotor: adaptive output-feedback controller step (target).
 * Spec cmg_rotor.toml, SHA-256 e234a7e9f5cb4b4278edfbbb7e6fe1965f0c8016545436f9427914cdd2cf3dd6.
 * Written by adaptive-of 0.2.0 with casadi 3.8.2.
 * generated; do not edit. */

#ifndef CMG_ROTOR_TARGET_H
#define CMG_ROTOR_TARGET_H

/* The simulated target: the plant's true parameters live here, never in the controller files. */
#define CMG_ROTOR_RATE_HZ 1000.0
#define CMG_ROTOR_NY 1
#define CMG_ROTOR_NP 4
#define CMG_ROTOR_COUNTS_PER_UNIT 1.0 /* encoder counts per count (x1 is in counts) */
#define CMG_ROTOR_DAC_MAX 32767
#define CMG_ROTOR_DAC_MIN -32767 /* the lowest code (-CMG_ROTOR_DAC_MAX: a symmetric DAC) */
#define CMG_ROTOR_U_PER_DAC 1.0 /* plant u per DAC count */
#define CMG_ROTOR_X1_0 {0.0}
#define CMG_ROTOR_X2_0 {0.0}
#define CMG_ROTOR_PLANT_P {0.003, 0.8065, 0.0096, 1799.3} /* a, b, c, f */
#define CMG_ROTOR_PLANT_P_NAMES {"a", "b", "c", "f"}
/* work sizes of cmg_rotor_plant (CasADi's sz_arg, sz_res, sz_iw, sz_w) */
#define CMG_ROTOR_PLANT_SZ_ARG 4
#define CMG_ROTOR_PLANT_SZ_RES 1
#define CMG_ROTOR_PLANT_SZ_IW 1
#define CMG_ROTOR_PLANT_SZ_W 13

#endif
