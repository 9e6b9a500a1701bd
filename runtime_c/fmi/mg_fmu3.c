/* mg_fmu3.c - the FMI 3.0 API of a modelgen FMU over the core of mg_fmu.c.
 * Float64 (and Int32/Int64 for the integer parameters and enumerations) are the FMU's
 * variable types; every other type, clocks, adjoint derivatives and scheduled
 * execution are not offered by the model description, so their functions log and return
 * fmi3Error. The one instance block comes from calloc and goes back to free. */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "mg_fmu.h"

#define INST(c) ((mgf_inst *)(c))

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} mgf3_env;

static void mgf3_log(void *env, const char *name, int status, const char *category,
                     const char *message) {
    const mgf3_env *e = (const mgf3_env *)env;
    (void)name;
    if (e && e->log) e->log(e->env, (fmi3Status)status, category, message);
}

static void *mgf3_alloc(void *env, size_t n, size_t size) {
    (void)env;
    return calloc(n, size);
}

static void mgf3_free(void *env, void *p) {
    (void)env;
    free(p);
}

static fmi3Status unsupported(fmi3Instance c, const char *fn) {
    if (c) mgf_error(INST(c), fn, "not supported by this FMU (see its model description)");
    return fmi3Error;
}

static fmi3Instance instantiate(fmi3String name, fmi3String token, int me,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                fmi3Boolean loggingOn) {
    mgf3_env tmp;
    mgf_inst *s;
    tmp.env = env; tmp.log = log;
    if (!token) {
        if (log) log(env, fmi3Error, "logStatusError", "instantiate: instantiationToken is NULL");
        return NULL;
    }
    s = mgf_new(name, token, me, &tmp, mgf3_log, mgf3_alloc, mgf3_free, loggingOn ? 1 : 0);
    if (!s) return NULL;
    memcpy(mgf_user(s), &tmp, sizeof tmp);
    mgf_set_env(s, mgf_user(s));
    return s;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    size_t i;
    if (!c) return fmi3Error;
    for (i = 0; i < nCategories; ++i)
        if (!categories || !categories[i] ||
            (strcmp(categories[i], "logEvents") && strcmp(categories[i], "logStatusError"))) {
            mgf_error(INST(c), "fmi3SetDebugLogging", "unknown log category %s",
                      categories && categories[i] ? categories[i] : "(NULL)");
            return fmi3Error;
        }
    mgf_set_logging(INST(c), loggingOn ? 1 : 0);
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, 1, instanceEnvironment, logMessage,
                       loggingOn);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode and intermediate variables "
                       "are not supported (the FMU has no events)");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, 0, instanceEnvironment, logMessage,
                       loggingOn);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName,
                                               fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: not offered by this FMU");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (c) mgf_delete(INST(c));
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    int st;
    (void)stopTimeDefined; (void)stopTime;
    if (!c) return fmi3Error;
    st = mgf_enter_init(INST(c), startTime);
    if (st == MGF_OK && toleranceDefined) mgf_set_tolerance(INST(c), tolerance);
    return (fmi3Status)st;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_exit_init(INST(c));
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    if (!mgf_is_me(INST(c))) return unsupported(c, "fmi3EnterEventMode (co-simulation without events)");
    return (fmi3Status)mgf_enter_event(INST(c));
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_terminate(INST(c));
}

fmi3Status fmi3Reset(fmi3Instance c) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_reset(INST(c));
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    if (!c) return fmi3Error;
    if (nValues != nvr) {
        mgf_error(INST(c), "fmi3GetFloat64", "nValues %lu != nValueReferences %lu (scalars only)",
                  (unsigned long)nValues, (unsigned long)nvr);
        return fmi3Error;
    }
    return (fmi3Status)mgf_get(INST(c), "fmi3GetFloat64", 'r', vr, nvr, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    if (!c) return fmi3Error;
    if (nValues != nvr) {
        mgf_error(INST(c), "fmi3SetFloat64", "nValues %lu != nValueReferences %lu (scalars only)",
                  (unsigned long)nValues, (unsigned long)nvr);
        return fmi3Error;
    }
    return (fmi3Status)mgf_set(INST(c), "fmi3SetFloat64", 'r', vr, nvr, values);
}

#define MGF3_CHUNK 64
/* the integer getters and setters through doubles (the values are small integers) */
#define MGF3_INT(TYPE, CTYPE)                                                              \
    fmi3Status fmi3Get##TYPE(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,    \
                             CTYPE values[], size_t nValues) {                             \
        double buf[MGF3_CHUNK];                                                            \
        size_t j;                                                                          \
        int st;                                                                            \
        if (!c) return fmi3Error;                                                          \
        if (nValues != nvr || nvr > MGF3_CHUNK || (nvr && (!vr || !values))) {             \
            mgf_error(INST(c), "fmi3Get" #TYPE, "bad arguments (nValues %lu, at most %d)", \
                      (unsigned long)nValues, MGF3_CHUNK);                                 \
            return fmi3Error;                                                              \
        }                                                                                  \
        if ((st = mgf_get(INST(c), "fmi3Get" #TYPE, 'i', vr, nvr, buf))) return (fmi3Status)st; \
        for (j = 0; j < nvr; ++j) values[j] = (CTYPE)buf[j];                               \
        return fmi3OK;                                                                     \
    }                                                                                      \
    fmi3Status fmi3Set##TYPE(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,    \
                             const CTYPE values[], size_t nValues) {                       \
        double buf[MGF3_CHUNK];                                                            \
        size_t j;                                                                          \
        if (!c) return fmi3Error;                                                          \
        if (nValues != nvr || nvr > MGF3_CHUNK || (nvr && (!vr || !values))) {             \
            mgf_error(INST(c), "fmi3Set" #TYPE, "bad arguments (nValues %lu, at most %d)", \
                      (unsigned long)nValues, MGF3_CHUNK);                                 \
            return fmi3Error;                                                              \
        }                                                                                  \
        for (j = 0; j < nvr; ++j) buf[j] = (double)values[j];                              \
        return (fmi3Status)mgf_set(INST(c), "fmi3Set" #TYPE, 'i', vr, nvr, buf);           \
    }
MGF3_INT(Int32, fmi3Int32)
MGF3_INT(Int64, fmi3Int64)

/* types the FMU has no variables of */
#define MGF3_NONE(TYPE, CTYPE)                                                             \
    fmi3Status fmi3Get##TYPE(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,    \
                             CTYPE values[], size_t nValues) {                             \
        (void)vr; (void)values; (void)nValues;                                             \
        return nvr ? unsupported(c, "fmi3Get" #TYPE " (no variables of this type)") : fmi3OK; \
    }                                                                                      \
    fmi3Status fmi3Set##TYPE(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,    \
                             const CTYPE values[], size_t nValues) {                       \
        (void)vr; (void)values; (void)nValues;                                             \
        return nvr ? unsupported(c, "fmi3Set" #TYPE " (no variables of this type)") : fmi3OK; \
    }
MGF3_NONE(Float32, fmi3Float32)
MGF3_NONE(Int8, fmi3Int8)
MGF3_NONE(UInt8, fmi3UInt8)
MGF3_NONE(Int16, fmi3Int16)
MGF3_NONE(UInt16, fmi3UInt16)
MGF3_NONE(UInt32, fmi3UInt32)
MGF3_NONE(UInt64, fmi3UInt64)
MGF3_NONE(Boolean, fmi3Boolean)
MGF3_NONE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr ? unsupported(c, "fmi3GetBinary (no variables of this type)") : fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr ? unsupported(c, "fmi3SetBinary (no variables of this type)") : fmi3OK;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr ? unsupported(c, "fmi3GetClock (no clocks)") : fmi3OK;
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr ? unsupported(c, "fmi3SetClock (no clocks)") : fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(c, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    void *st;
    if (!c) return fmi3Error;
    if (!FMUState) {
        mgf_error(INST(c), "fmi3GetFMUState", "FMUState is NULL");
        return fmi3Error;
    }
    st = mgf_state_get(INST(c), *FMUState);
    if (!st) return fmi3Error;
    *FMUState = st;
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_state_set(INST(c), FMUState);
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    int st;
    if (!c) return fmi3Error;
    if (!FMUState) return fmi3OK;
    st = mgf_state_free(INST(c), *FMUState);
    if (st == MGF_OK) *FMUState = NULL;
    return (fmi3Status)st;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    (void)FMUState;
    if (!c) return fmi3Error;
    if (!size) {
        mgf_error(INST(c), "fmi3SerializedFMUStateSize", "size is NULL");
        return fmi3Error;
    }
    *size = mgf_state_size(INST(c));
    return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_state_serialize(INST(c), FMUState, (unsigned char *)serializedState,
                                           size);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    void *st;
    if (!c) return fmi3Error;
    if (!FMUState) {
        mgf_error(INST(c), "fmi3DeserializeFMUState", "FMUState is NULL");
        return fmi3Error;
    }
    st = mgf_state_deserialize(INST(c), (const unsigned char *)serializedState, size);
    if (!st) return fmi3Error;
    *FMUState = st;
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    if (!c) return fmi3Error;
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        mgf_error(INST(c), "fmi3GetDirectionalDerivative", "nSeed %lu != nKnowns %lu or "
                  "nSensitivity %lu != nUnknowns %lu (scalars only)", (unsigned long)nSeed,
                  (unsigned long)nKnowns, (unsigned long)nSensitivity, (unsigned long)nUnknowns);
        return fmi3Error;
    }
    return (fmi3Status)mgf_directional(INST(c), "fmi3GetDirectionalDerivative", unknowns,
                                       nUnknowns, knowns, nKnowns, seed, sensitivity);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(c, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterConfigurationMode (no structural parameters)");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3ExitConfigurationMode (no structural parameters)");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal (no clocks)");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction (no clocks)");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal (no clocks)");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction (no clocks)");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal (no clocks)");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction (no clocks)");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal (no clocks)");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction (no clocks)");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    return unsupported(c, "fmi3EvaluateDiscreteStates (no clocks)");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    if (!c || !mgf_allowed(INST(c), "fmi3UpdateDiscreteStates", MGF_S_EVENT)) return fmi3Error;
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime) {
        mgf_error(INST(c), "fmi3UpdateDiscreteStates", "NULL output pointer");
        return fmi3Error;
    }
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_enter_ct(INST(c));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c || !mgf_allowed(INST(c), "fmi3CompletedIntegratorStep", MGF_S_CT)) return fmi3Error;
    if (!enterEventMode || !terminateSimulation) {
        mgf_error(INST(c), "fmi3CompletedIntegratorStep", "NULL output pointer");
        return fmi3Error;
    }
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_set_time(INST(c), time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_set_states(INST(c), x, nx);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_get_derivatives(INST(c), derivatives, nx);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    (void)eventIndicators;
    if (!c) return fmi3Error;
    if (ni != 0) {
        mgf_error(INST(c), "fmi3GetEventIndicators", "the FMU has no event indicators, %lu asked",
                  (unsigned long)ni);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_get_states(INST(c), x, nx);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    if (!c) return fmi3Error;
    return (fmi3Status)mgf_get_nominals(INST(c), nominals, nx);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    if (!c) return fmi3Error;
    if (!n) {
        mgf_error(INST(c), "fmi3GetNumberOfEventIndicators", "nEventIndicators is NULL");
        return fmi3Error;
    }
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    if (!c) return fmi3Error;
    if (!n) {
        mgf_error(INST(c), "fmi3GetNumberOfContinuousStates", "nContinuousStates is NULL");
        return fmi3Error;
    }
    *n = mgf_is_me(INST(c)) ? mgf_n_states() : 0;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterStepMode (co-simulation without event mode is always in "
                          "step mode after initialization)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(c, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    int st;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi3Error;
    if (mgf_is_me(INST(c))) return unsupported(c, "fmi3DoStep on a model-exchange instance");
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        mgf_error(INST(c), "fmi3DoStep", "NULL output pointer");
        return fmi3Error;
    }
    st = mgf_do_step(INST(c), currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = mgf_time(INST(c));
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition (no scheduled execution)");
}
