/* The generated controller as an FMU model: one controller sample per sample period, the raw
 * encoder counter in, the saturated command (DAC counts) out.
 *
 * Hand-written and design-agnostic: every generated name comes from aof_fmu_binding.h. The output
 * at a communication point is the sample's command for the counter set there (direct feedthrough,
 * as on the target: read, step, write); doStep commits the sample and advances the states. The
 * state outputs are the states at the sample, before the step advances them (the C loop's log). */
#include "aof_fmu_model.h"
#include "aof_fmu_binding.h"

#include <math.h>

struct aof_model {
  AOF_FMU_STATE s;    /* the controller at this sample */
  AOF_FMU_STATE next; /* the controller after this sample's step, for the counters set */
  int32_t counts[AOF_FMU_NY];
  AOF_FMU_REAL u[AOF_FMU_NU];
  int fresh; /* next and u are computed for the counters set */
};

const char *const aof_model_token = AOF_FMU_TOKEN;

size_t aof_model_size(void) { return sizeof(aof_model); }

void aof_model_init(aof_model *m) {
  static const int32_t counts0[AOF_FMU_NY] = AOF_FMU_COUNTS0;
  int i;
  AOF_FMU_INIT(&m->s);
  for (i = 0; i < AOF_FMU_NY; ++i) m->counts[i] = counts0[i];
  for (i = 0; i < AOF_FMU_NU; ++i) m->u[i] = 0;
  m->fresh = 0;
}

/* This sample's step on a copy of the controller: the copy becomes the state at doStep. The state is
 * plain data holding no pointer (the step's scratch is on its own stack), so the copy is the
 * controller itself and the state at the sample is untouched until doStep commits. */
static void sample(aof_model *m) {
  if (m->fresh) return;
  m->next = m->s;
  AOF_FMU_STEP(&m->next, m->counts, m->u);
  m->fresh = 1;
}

int aof_model_get_float(aof_model *m, uint32_t vr, double *value) {
  if (vr >= AOF_FMU_VR_U && vr < AOF_FMU_VR_U + AOF_FMU_NU) {
    sample(m);
    *value = (double)m->u[vr - AOF_FMU_VR_U];
  } else if (vr >= AOF_FMU_VR_EST && vr < AOF_FMU_VR_EST + AOF_FMU_NEST) {
    sample(m);
    *value = (double)AOF_FMU_EST(&m->next, vr - AOF_FMU_VR_EST);
  } else if (vr >= AOF_FMU_VR_XC && vr < AOF_FMU_VR_XC + AOF_FMU_NX) {
    *value = (double)AOF_FMU_XC(&m->s, vr - AOF_FMU_VR_XC);
  } else {
    return -1;
  }
  return 0;
}

int aof_model_set_float(aof_model *m, uint32_t vr, double value) {
  (void)m;
  (void)vr;
  (void)value;
  return -1;
}

int aof_model_get_int(aof_model *m, uint32_t vr, int32_t *value) {
  if (vr >= AOF_FMU_VR_COUNTS && vr < AOF_FMU_VR_COUNTS + AOF_FMU_NY) {
    *value = m->counts[vr - AOF_FMU_VR_COUNTS];
  } else if (vr == AOF_FMU_VR_FAULT) {
    sample(m);
    *value = (int32_t)AOF_FMU_FAULT(&m->next);
  } else {
    return -1;
  }
  return 0;
}

int aof_model_set_int(aof_model *m, uint32_t vr, int32_t value) {
  if (vr < AOF_FMU_VR_COUNTS || vr >= AOF_FMU_VR_COUNTS + AOF_FMU_NY) return -1;
  if (m->counts[vr - AOF_FMU_VR_COUNTS] != value) m->fresh = 0;
  m->counts[vr - AOF_FMU_VR_COUNTS] = value;
  return 0;
}

int aof_model_do_step(aof_model *m, double h) {
  double n = floor(h * AOF_FMU_RATE_HZ + 0.5);
  long k;
  if (!(n >= 1.0) || n > 1e9 || fabs(n / AOF_FMU_RATE_HZ - h) > 1e-9 / AOF_FMU_RATE_HZ) return -1;
  for (k = 0; k < (long)n; ++k) { /* whole samples, the counters held */
    sample(m);
    m->s = m->next;
    m->fresh = 0;
  }
  return 0;
}
