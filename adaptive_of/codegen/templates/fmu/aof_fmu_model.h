/* The model behind the FMI glue (fmi2.c, fmi3.c): the generated controller or the simulated plant,
 * advanced in fixed steps. Hand-written and design-agnostic: fmu_controller.c and fmu_plant.c
 * implement it over the generated names of aof_fmu_binding.h. */
#ifndef AOF_FMU_MODEL_H
#define AOF_FMU_MODEL_H

#include <stddef.h>
#include <stdint.h>

typedef struct aof_model aof_model;

/* Value reference 0 is the time (FMI 3's independent variable); a model's variables start at 1. */
#define AOF_MODEL_VR_TIME 0u

/* The instantiation token (FMI 2: guid) of modelDescription.xml. */
extern const char *const aof_model_token;

size_t aof_model_size(void);
void aof_model_init(aof_model *m);
/* 0: done; -1: no such variable of that type (or not writable); -2: a value refused (a parameter
 * or a state that is not a finite number: the plant's NaN never becomes a count silently). */
int aof_model_get_float(aof_model *m, uint32_t vr, double *value);
int aof_model_set_float(aof_model *m, uint32_t vr, double value);
int aof_model_get_int(aof_model *m, uint32_t vr, int32_t *value);
int aof_model_set_int(aof_model *m, uint32_t vr, int32_t value);
/* Advance by h seconds; -1: a step the model cannot take (not a whole number of samples); -2: the
 * state would not be finite (the step is not taken). */
int aof_model_do_step(aof_model *m, double h);

#endif
