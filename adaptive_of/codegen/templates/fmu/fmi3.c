/* FMI 3.0 co-simulation API over one aof_fmu_model.h model (the controller or the plant).
 *
 * Hand-written and design-agnostic. Fixed steps: doStep takes what the model accepts (the
 * controller: whole sample periods). Float64 and Int32 variables only; no FMU state get/set, no
 * derivatives, no clocks, no model exchange or scheduled execution: those return fmi3Error. */
#include "fmi3Functions.h"

#include <stdlib.h>
#include <string.h>

#include "aof_fmu_model.h"

typedef struct {
  aof_model *model;
  fmi3LogMessageCallback logger;
  fmi3InstanceEnvironment env;
  double time;
} instance;

static void say(const instance *c, fmi3Status status, const char *message) {
  if (c->logger != NULL) c->logger(c->env, status, "logError", message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance_, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
  (void)instance_;
  (void)loggingOn;
  (void)nCategories;
  (void)categories;
  return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
  instance *c;
  (void)instanceName;
  (void)resourcePath;
  (void)visible;
  (void)loggingOn;
  (void)earlyReturnAllowed;
  (void)requiredIntermediateVariables;
  (void)nRequiredIntermediateVariables;
  (void)intermediateUpdate;
  if (instantiationToken == NULL || strcmp(instantiationToken, aof_model_token) != 0 || eventModeUsed) {
    if (logMessage != NULL)
      logMessage(instanceEnvironment, fmi3Error, "logError",
                 "not this FMU's instantiation token, or event mode asked for (no events)");
    return NULL;
  }
  c = calloc(1, sizeof(instance));
  if (c == NULL) return NULL;
  c->model = calloc(1, aof_model_size());
  if (c->model == NULL) {
    free(c);
    return NULL;
  }
  c->logger = logMessage;
  c->env = instanceEnvironment;
  aof_model_init(c->model);
  return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
  (void)instanceName;
  (void)instantiationToken;
  (void)resourcePath;
  (void)visible;
  (void)loggingOn;
  if (logMessage != NULL) logMessage(instanceEnvironment, fmi3Error, "logError", "co-simulation only");
  return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
  (void)instanceName;
  (void)instantiationToken;
  (void)resourcePath;
  (void)visible;
  (void)loggingOn;
  (void)clockUpdate;
  (void)lockPreemption;
  (void)unlockPreemption;
  if (logMessage != NULL) logMessage(instanceEnvironment, fmi3Error, "logError", "co-simulation only");
  return NULL;
}

void fmi3FreeInstance(fmi3Instance instance_) {
  instance *i = instance_;
  if (i == NULL) return;
  free(i->model);
  free(i);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance_, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
  instance *i = instance_;
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  i->time = startTime;
  return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance_) {
  (void)instance_;
  return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance_) {
  (void)instance_;
  return fmi3Error;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance_) {
  (void)instance_;
  return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance_) {
  (void)instance_;
  return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance_) {
  instance *i = instance_;
  aof_model_init(i->model);
  i->time = 0.0;
  return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance_, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
  instance *i = instance_;
  size_t k;
  if (nValues != nValueReferences) return fmi3Error;
  for (k = 0; k < nValueReferences; ++k) {
    if (valueReferences[k] == AOF_MODEL_VR_TIME) {
      values[k] = i->time;
    } else if (aof_model_get_float(i->model, valueReferences[k], &values[k]) != 0) {
      say(i, fmi3Error, "no Float64 variable of this value reference");
      return fmi3Error;
    }
  }
  return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance_, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
  instance *i = instance_;
  size_t k;
  if (nValues != nValueReferences) return fmi3Error;
  for (k = 0; k < nValueReferences; ++k) {
    int rc = aof_model_set_float(i->model, valueReferences[k], values[k]);
    if (rc != 0) {
      say(i, fmi3Error,
          rc == -2 ? "a parameter must be a finite number (NaN, infinity refused)"
                    : "no writable Float64 variable of this value reference");
      return fmi3Error;
    }
  }
  return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance_, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
  instance *i = instance_;
  size_t k;
  if (nValues != nValueReferences) return fmi3Error;
  for (k = 0; k < nValueReferences; ++k) {
    int rc = aof_model_get_int(i->model, valueReferences[k], &values[k]);
    if (rc != 0) {
      say(i, fmi3Error,
          rc == -2 ? "the position is not a finite number of counts"
                    : "no Int32 variable of this value reference");
      return fmi3Error;
    }
  }
  return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance_, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
  instance *i = instance_;
  size_t k;
  if (nValues != nValueReferences) return fmi3Error;
  for (k = 0; k < nValueReferences; ++k)
    if (aof_model_set_int(i->model, valueReferences[k], values[k]) != 0) {
      say(i, fmi3Error, "no writable Int32 variable of this value reference");
      return fmi3Error;
    }
  return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance_, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
  instance *i = instance_;
  (void)noSetFMUStatePriorToCurrentPoint;
  *eventHandlingNeeded = fmi3False;
  *terminateSimulation = fmi3False;
  *earlyReturn = fmi3False;
  int rc = aof_model_do_step(i->model, communicationStepSize);
  if (rc != 0) {
    *lastSuccessfulTime = i->time;
    say(i, fmi3Error,
        rc == -2 ? "the state would not be finite: the plant diverged"
                : "the step is not a whole number of sample periods");
    return fmi3Error;
  }
  i->time = currentCommunicationPoint + communicationStepSize;
  *lastSuccessfulTime = i->time;
  return fmi3OK;
}

/* Not provided (modelDescription.xml says so): other types, FMU state, derivatives, clocks, events. */
fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float32 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int8 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt8 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int16 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt16 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt32 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int64 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3String values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values;
  return fmi3Error;
}

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float32 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int8 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt8 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int16 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt16 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt32 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int64 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3String values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)values;
  return fmi3Error;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies) {
  (void)instance; (void)valueReference; (void)nDependencies;
  return fmi3Error;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
  (void)instance; (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
  return fmi3Error;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
  (void)instance; (void)FMUState;
  return fmi3Error;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
  (void)instance; (void)FMUState;
  return fmi3Error;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
  (void)instance; (void)FMUState;
  return fmi3Error;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
  (void)instance; (void)FMUState; (void)size;
  return fmi3Error;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
  (void)instance; (void)FMUState; (void)serializedState; (void)size;
  return fmi3Error;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState) {
  (void)instance; (void)serializedState; (void)size; (void)FMUState;
  return fmi3Error;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
  (void)instance; (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
  return fmi3Error;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
  (void)instance; (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
  return fmi3Error;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
  (void)instance;
  return fmi3Error;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
  (void)instance;
  return fmi3Error;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
  return fmi3Error;
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
  return fmi3Error;
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)shifts;
  return fmi3Error;
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return fmi3Error;
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)intervals;
  return fmi3Error;
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return fmi3Error;
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)shifts;
  return fmi3Error;
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return fmi3Error;
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
  (void)instance;
  return fmi3Error;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
  (void)instance; (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
  return fmi3Error;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
  (void)instance;
  return fmi3Error;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
  (void)instance; (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
  return fmi3Error;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
  (void)instance; (void)time;
  return fmi3Error;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
  (void)instance; (void)continuousStates; (void)nContinuousStates;
  return fmi3Error;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
  (void)instance; (void)derivatives; (void)nContinuousStates;
  return fmi3Error;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
  (void)instance; (void)eventIndicators; (void)nEventIndicators;
  return fmi3Error;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
  (void)instance; (void)continuousStates; (void)nContinuousStates;
  return fmi3Error;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
  (void)instance; (void)nominals; (void)nContinuousStates;
  return fmi3Error;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
  (void)instance; (void)nEventIndicators;
  return fmi3Error;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
  (void)instance; (void)nContinuousStates;
  return fmi3Error;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
  (void)instance; (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
  return fmi3Error;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
  (void)instance; (void)clockReference; (void)activationTime;
  return fmi3Error;
}

