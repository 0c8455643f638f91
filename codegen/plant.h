/* The simulated CMG rotor of report eq 4.6 (counts, counts/s), integrated with RK4.
 * Hand-written. On hardware this file is not used: see README "Embedding". */
#ifndef AOF_PLANT_H
#define AOF_PLANT_H

typedef struct {
  double x1; /* true rotor position, counts */
  double x2; /* true rotor velocity, counts/s */
  double a, b, c, f; /* x2' = -c x2 - f tanh(a x2) + b u */
} rotor_plant;

/* Advance the plant by dt with the command u held (zero-order hold), in n RK4 substeps. */
void rotor_plant_step(rotor_plant *p, double u, double dt, int n);

#endif
