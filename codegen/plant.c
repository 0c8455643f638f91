/* RK4 integration of the rotor x1' = x2, x2' = -c x2 - f tanh(a x2) + b u (report eq 4.6).
 * adaptive_of/loop.py performs the same operations in the same order, so that the Python
 * twin of this loop agrees with it sample by sample. */
#include "plant.h"

#include <math.h>

static double accel(const rotor_plant *p, double x2, double u) {
  return -p->c * x2 - p->f * tanh(p->a * x2) + p->b * u;
}

void rotor_plant_step(rotor_plant *p, double u, double dt, int n) {
  double h = dt / (double)n;
  int i;
  for (i = 0; i < n; ++i) {
    double v1 = p->x2;
    double a1 = accel(p, v1, u);
    double v2 = p->x2 + 0.5 * h * a1;
    double a2 = accel(p, v2, u);
    double v3 = p->x2 + 0.5 * h * a2;
    double a3 = accel(p, v3, u);
    double v4 = p->x2 + h * a3;
    double a4 = accel(p, v4, u);
    p->x1 = p->x1 + h / 6.0 * (v1 + 2.0 * v2 + 2.0 * v3 + v4);
    p->x2 = p->x2 + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
  }
}
