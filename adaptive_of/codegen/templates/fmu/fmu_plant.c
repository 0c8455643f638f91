/* The simulated plant as an FMU model: the spec's equations with its true parameters, integrated by
 * the generated RK4 Function (its substeps over each communication step, the command held), behind
 * the DAC (round to a code, saturate, scale) and the floor encoder of the C target loop
 * (adaptive_of/codegen/harness/loop.c), operation for operation.
 *
 * Hand-written and design-agnostic: every generated name comes from aof_fmu_binding.h. */
#include "aof_fmu_model.h"
#include "aof_fmu_binding.h"
#include "aof_dac.h"

#include <math.h>

#define NY AOF_FMU_NY
#define NU AOF_FMU_NU
#define NV AOF_FMU_NV
#define NP AOF_FMU_NP

struct aof_model {
  double x[NY + NV]; /* x1 then x2 */
  double u[NU];      /* the command, DAC counts */
  double p[NP > 0 ? NP : 1];
  int iw[AOF_FMU_PLANT_SZ_IW];
  double w[AOF_FMU_PLANT_SZ_W];
};

const char *const aof_model_token = AOF_FMU_TOKEN;

size_t aof_model_size(void) { return sizeof(aof_model); }

void aof_model_init(aof_model *m) {
  static const double x1_0[NY] = AOF_FMU_X1_0, x2_0[NV] = AOF_FMU_X2_0;
  static const double p0[NP > 0 ? NP : 1] = AOF_FMU_PLANT_P;
  int i;
  for (i = 0; i < NY; ++i) m->x[i] = x1_0[i];
  for (i = 0; i < NV; ++i) m->x[NY + i] = x2_0[i];
  for (i = 0; i < NU; ++i) m->u[i] = 0.0;
  for (i = 0; i < NP; ++i) m->p[i] = p0[i];
}

/* The DAC of loop.c (aof_dac.h, the rule written once): round to the nearest code, saturate, a NaN gives 0. */
static double dac(double u) { return aof_dac(u, (double)AOF_FMU_DAC_MIN, (double)AOF_FMU_DAC_MAX); }

int aof_model_get_float(aof_model *m, uint32_t vr, double *value) {
  if (vr >= AOF_FMU_VR_X && vr < AOF_FMU_VR_X + NY + NV) {
    *value = m->x[vr - AOF_FMU_VR_X];
  } else if (vr >= AOF_FMU_VR_U && vr < AOF_FMU_VR_U + NU) {
    *value = m->u[vr - AOF_FMU_VR_U];
  } else if (vr >= AOF_FMU_VR_P && vr < AOF_FMU_VR_P + NP) {
    *value = m->p[vr - AOF_FMU_VR_P];
  } else {
    return -1;
  }
  return 0;
}

int aof_model_set_float(aof_model *m, uint32_t vr, double value) {
  if (vr >= AOF_FMU_VR_U && vr < AOF_FMU_VR_U + NU) {
    m->u[vr - AOF_FMU_VR_U] = value;
  } else if (vr >= AOF_FMU_VR_P && vr < AOF_FMU_VR_P + NP) {
    if (!isfinite(value)) return -2; /* a NaN or infinite parameter makes every state NaN: refused */
    m->p[vr - AOF_FMU_VR_P] = value;
  } else {
    return -1;
  }
  return 0;
}

/* The encoder of loop.c: the floor of the position in counts, as a 32-bit hardware counter. */
int aof_model_get_int(aof_model *m, uint32_t vr, int32_t *value) {
  int64_t counts;
  double position;
  if (vr < AOF_FMU_VR_COUNTS || vr >= AOF_FMU_VR_COUNTS + NY) return -1;
  position = floor(m->x[vr - AOF_FMU_VR_COUNTS] * AOF_FMU_COUNTS_PER_UNIT);
  if (!(fabs(position) < 9.2e18)) return -2; /* NaN, infinite or beyond 64 bits: no count, not 0 */
  counts = (int64_t)position;
  *value = (int32_t)(uint32_t)(uint64_t)counts;
  return 0;
}

int aof_model_set_int(aof_model *m, uint32_t vr, int32_t value) {
  (void)m;
  (void)vr;
  (void)value;
  return -1;
}

int aof_model_do_step(aof_model *m, double h) {
  const double *arg[AOF_FMU_PLANT_SZ_ARG];
  double *res[AOF_FMU_PLANT_SZ_RES];
  double next[NY + NV], u[NU];
  int i;
  if (!(h > 0.0)) return -1;
  for (i = 0; i < NU; ++i) u[i] = dac(m->u[i]) * AOF_FMU_U_PER_DAC;
  arg[0] = m->x;
  arg[1] = u;
  arg[2] = m->p;
  arg[3] = &h;
  res[0] = next;
  AOF_FMU_PLANT(arg, res, m->iw, m->w, 0);
  for (i = 0; i < NY + NV; ++i) {
    if (!isfinite(next[i])) return -2; /* diverged: the state stays the last finite one */
  }
  for (i = 0; i < NY + NV; ++i) m->x[i] = next[i];
  return 0;
}
