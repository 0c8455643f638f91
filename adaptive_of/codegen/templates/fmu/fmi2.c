/* FMI 2.0 co-simulation API over one aof_fmu_model.h model (the controller or the plant).
 *
 * Hand-written and design-agnostic. Fixed steps: doStep takes what the model accepts (the
 * controller: whole sample periods). No FMU state get/set, no derivatives: those return fmi2Error. */
#include "fmi2Functions.h"

#include <stdlib.h>
#include <string.h>

#include "aof_fmu_model.h"

typedef struct {
  aof_model *model;
  fmi2CallbackLogger logger;
  fmi2ComponentEnvironment env;
  char *name;
  double time;
} instance;

static void say(const instance *c, fmi2Status status, const char *message) {
  if (c->logger != NULL) c->logger(c->env, c->name, status, "logError", "%s", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  (void)c;
  (void)loggingOn;
  (void)nCategories;
  (void)categories;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  instance *c;
  size_t n;
  (void)fmuResourceLocation;
  (void)visible;
  (void)loggingOn;
  if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, aof_model_token) != 0) {
    if (functions != NULL && functions->logger != NULL)
      functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logError",
                        "not this FMU's co-simulation guid");
    return NULL;
  }
  c = calloc(1, sizeof(instance));
  if (c == NULL) return NULL;
  c->model = calloc(1, aof_model_size());
  n = instanceName != NULL ? strlen(instanceName) : 0;
  c->name = calloc(n + 1, 1);
  if (c->model == NULL || c->name == NULL) {
    free(c->model);
    free(c->name);
    free(c);
    return NULL;
  }
  if (n > 0) memcpy(c->name, instanceName, n);
  c->logger = functions != NULL ? functions->logger : NULL;
  c->env = functions != NULL ? functions->componentEnvironment : NULL;
  aof_model_init(c->model);
  return c;
}

void fmi2FreeInstance(fmi2Component c) {
  instance *i = c;
  if (i == NULL) return;
  free(i->model);
  free(i->name);
  free(i);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  instance *i = c;
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  i->time = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  (void)c;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  (void)c;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  (void)c;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  instance *i = c;
  aof_model_init(i->model);
  i->time = 0.0;
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  instance *i = c;
  size_t k;
  for (k = 0; k < nvr; ++k)
    if (aof_model_get_float(i->model, vr[k], &value[k]) != 0) {
      say(i, fmi2Error, "no Real variable of this value reference");
      return fmi2Error;
    }
  return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  instance *i = c;
  size_t k;
  for (k = 0; k < nvr; ++k) {
    int32_t v;
    int rc = aof_model_get_int(i->model, vr[k], &v);
    if (rc != 0) {
      say(i, fmi2Error,
          rc == -2 ? "the position is not a finite number of counts"
                    : "no Integer variable of this value reference");
      return fmi2Error;
    }
    value[k] = (fmi2Integer)v;
  }
  return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  (void)value;
  if (nvr == 0) return fmi2OK;
  (void)vr;
  say(c, fmi2Error, "the FMU has no Boolean variable");
  return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  (void)value;
  if (nvr == 0) return fmi2OK;
  (void)vr;
  say(c, fmi2Error, "the FMU has no String variable");
  return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  instance *i = c;
  size_t k;
  for (k = 0; k < nvr; ++k) {
    int rc = aof_model_set_float(i->model, vr[k], value[k]);
    if (rc != 0) {
      say(i, fmi2Error,
          rc == -2 ? "a parameter must be a finite number (NaN, infinity refused)"
                    : "no writable Real variable of this value reference");
      return fmi2Error;
    }
  }
  return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  instance *i = c;
  size_t k;
  for (k = 0; k < nvr; ++k)
    if (aof_model_set_int(i->model, vr[k], (int32_t)value[k]) != 0) {
      say(i, fmi2Error, "no writable Integer variable of this value reference");
      return fmi2Error;
    }
  return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  (void)value;
  if (nvr == 0) return fmi2OK;
  (void)vr;
  say(c, fmi2Error, "the FMU has no Boolean variable");
  return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  (void)value;
  if (nvr == 0) return fmi2OK;
  (void)vr;
  say(c, fmi2Error, "the FMU has no String variable");
  return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
  instance *i = c;
  (void)noSetFMUStatePriorToCurrentCommunicationPoint;
  int rc = aof_model_do_step(i->model, communicationStepSize);
  if (rc != 0) {
    say(i, fmi2Error,
        rc == -2 ? "the state would not be finite: the plant diverged"
                : "the step is not a whole number of sample periods");
    return fmi2Error;
  }
  i->time = currentCommunicationPoint + communicationStepSize;
  return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
  (void)c;
  (void)s;
  (void)value;
  return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
  instance *i = c;
  if (s != fmi2LastSuccessfulTime) return fmi2Discard;
  *value = i->time;
  return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
  (void)c;
  (void)s;
  (void)value;
  return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
  (void)c;
  (void)s;
  (void)value;
  return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
  (void)c;
  (void)s;
  (void)value;
  return fmi2Discard;
}

/* Not provided (modelDescription.xml says so): FMU state, derivatives, model exchange. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  (void)c; (void)FMUstate;
  return fmi2Error;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
  (void)c; (void)FMUstate;
  return fmi2Error;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  (void)c; (void)FMUstate;
  return fmi2Error;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
  (void)c; (void)FMUstate; (void)size;
  return fmi2Error;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
  (void)c; (void)FMUstate; (void)serializedState; (void)size;
  return fmi2Error;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate* FMUstate) {
  (void)c; (void)serializedState; (void)size; (void)FMUstate;
  return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
  (void)c; (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
  return fmi2Error;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
  (void)c;
  return fmi2Error;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* fmi2eventInfo) {
  (void)c; (void)fmi2eventInfo;
  return fmi2Error;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
  (void)c;
  return fmi2Error;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint, fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
  (void)c; (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
  return fmi2Error;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
  (void)c; (void)time;
  return fmi2Error;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  (void)c; (void)x; (void)nx;
  return fmi2Error;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
  (void)c; (void)derivatives; (void)nx;
  return fmi2Error;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
  (void)c; (void)eventIndicators; (void)ni;
  return fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  (void)c; (void)x; (void)nx;
  return fmi2Error;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
  (void)c; (void)x_nominal; (void)nx;
  return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], const fmi2Real value[]) {
  (void)c; (void)vr; (void)nvr; (void)order; (void)value;
  return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
  (void)c; (void)vr; (void)nvr; (void)order; (void)value;
  return fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
  (void)c;
  return fmi2Error;
}

