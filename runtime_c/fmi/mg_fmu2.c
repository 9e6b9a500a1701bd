/* mg_fmu2.c - the FMI 2.0 API of a modelgen FMU over the core of mg_fmu.c.
 * Every function checks its instance and arguments, calls the core and returns its
 * status; functions of capabilities the FMU does not declare return fmi2Error with a
 * logged message. Memory: the one instance block comes from the importer's
 * allocateMemory and goes back through its freeMemory. */
#include <string.h>
#include "fmi2Functions.h"
#include "mg_fmu.h"

#define INST(c) ((mgf_inst *)(c))

typedef struct { fmi2CallbackFunctions cb; } mgf2_env;

static void mgf2_log(void *env, const char *name, int status, const char *category,
                 const char *message) {
    const mgf2_env *e = (const mgf2_env *)env;
    if (e && e->cb.logger)
        e->cb.logger(e->cb.componentEnvironment, name, (fmi2Status)status, category, "%s",
                     message);
}

static void *mgf2_alloc(void *env, size_t n, size_t size) {
    const mgf2_env *e = (const mgf2_env *)env;
    return e->cb.allocateMemory(n, size);
}

static void mgf2_free(void *env, void *p) {
    const mgf2_env *e = (const mgf2_env *)env;
    fmi2CallbackFreeMemory f = e->cb.freeMemory;
    f(p);
}

static fmi2Status unsupported(fmi2Component c, const char *fn) {
    if (c) mgf_error(INST(c), fn, "not supported by this FMU (see its model description)");
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t i;
    if (!c) return fmi2Error;
    for (i = 0; i < nCategories; ++i)
        if (!categories || !categories[i] ||
            (strcmp(categories[i], "logEvents") && strcmp(categories[i], "logStatusError"))) {
            mgf_error(INST(c), "fmi2SetDebugLogging", "unknown log category %s",
                      categories && categories[i] ? categories[i] : "(NULL)");
            return fmi2Error;
        }
    mgf_set_logging(INST(c), loggingOn ? 1 : 0);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    mgf2_env tmp;
    mgf_inst *s;
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?",
                              fmi2Error, "logStatusError",
                              "fmi2Instantiate: fmuType %d is neither fmi2ModelExchange nor "
                              "fmi2CoSimulation", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?",
                              fmi2Error, "logStatusError", "fmi2Instantiate: fmuGUID is NULL");
        return NULL;
    }
    tmp.cb = *functions;
    s = mgf_new(instanceName, fmuGUID, fmuType == fmi2ModelExchange, &tmp, mgf2_log, mgf2_alloc, mgf2_free,
                loggingOn ? 1 : 0);
    if (!s) return NULL;
    memcpy(mgf_user(s), &tmp, sizeof tmp);
    mgf_set_env(s, mgf_user(s));
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c) mgf_delete(INST(c));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    int st;
    (void)stopTimeDefined; (void)stopTime;
    if (!c) return fmi2Error;
    st = mgf_setup(INST(c), startTime);
    if (st == MGF_OK && toleranceDefined) mgf_set_tolerance(INST(c), tolerance);
    return (fmi2Status)st;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_enter_init(INST(c), mgf_time(INST(c)));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_exit_init(INST(c));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_terminate(INST(c));
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_reset(INST(c));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_get(INST(c), "fmi2GetReal", 'r', vr, nvr, value);
}

#define MGF2_CHUNK 64
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    double buf[MGF2_CHUNK];
    size_t i, j;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return (fmi2Status)mgf_get(INST(c), "fmi2GetInteger", 'i', NULL, 1, NULL);
    for (i = 0; i < nvr; i += MGF2_CHUNK) {
        size_t n = nvr - i < MGF2_CHUNK ? nvr - i : MGF2_CHUNK;
        int st = mgf_get(INST(c), "fmi2GetInteger", 'i', vr + i, n, buf);
        if (st) return (fmi2Status)st;
        for (j = 0; j < n; ++j) value[i + j] = (fmi2Integer)buf[j];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    (void)vr; (void)value;
    return nvr ? unsupported(c, "fmi2GetBoolean (the FMU has no Boolean variables)") : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr; (void)value;
    return nvr ? unsupported(c, "fmi2GetString (the FMU has no String variables)") : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_set(INST(c), "fmi2SetReal", 'r', vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    double buf[MGF2_CHUNK];
    size_t j;
    if (!c) return fmi2Error;
    if (nvr > MGF2_CHUNK) {
        mgf_error(INST(c), "fmi2SetInteger", "at most %d values per call", MGF2_CHUNK);
        return fmi2Error;
    }
    if (nvr && (!vr || !value)) return (fmi2Status)mgf_set(INST(c), "fmi2SetInteger", 'i', NULL, 1, NULL);
    for (j = 0; j < nvr; ++j) buf[j] = (double)value[j];
    return (fmi2Status)mgf_set(INST(c), "fmi2SetInteger", 'i', vr, nvr, buf);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return nvr ? unsupported(c, "fmi2SetBoolean (the FMU has no Boolean variables)") : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr; (void)value;
    return nvr ? unsupported(c, "fmi2SetString (the FMU has no String variables)") : fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    void *st;
    if (!c) return fmi2Error;
    if (!FMUstate) {
        mgf_error(INST(c), "fmi2GetFMUstate", "FMUstate is NULL");
        return fmi2Error;
    }
    st = mgf_state_get(INST(c), *FMUstate);
    if (!st) return fmi2Error;
    *FMUstate = st;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_state_set(INST(c), FMUstate);
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    int st;
    if (!c) return fmi2Error;
    if (!FMUstate) return fmi2OK;
    st = mgf_state_free(INST(c), *FMUstate);
    if (st == MGF_OK) *FMUstate = NULL;
    return (fmi2Status)st;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    if (!c) return fmi2Error;
    if (!size) {
        mgf_error(INST(c), "fmi2SerializedFMUstateSize", "size is NULL");
        return fmi2Error;
    }
    *size = mgf_state_size(INST(c));
    return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_state_serialize(INST(c), FMUstate, (unsigned char *)serializedState,
                                           size);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    void *st;
    if (!c) return fmi2Error;
    if (!FMUstate) {
        mgf_error(INST(c), "fmi2DeSerializeFMUstate", "FMUstate is NULL");
        return fmi2Error;
    }
    st = mgf_state_deserialize(INST(c), (const unsigned char *)serializedState, size);
    if (!st) return fmi2Error;
    *FMUstate = st;
    return fmi2OK;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_directional(INST(c), "fmi2GetDirectionalDerivative", vUnknown_ref,
                                       nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
}

/* ------------------------------------------------------------------ model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_enter_event(INST(c));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (!c || !mgf_allowed(INST(c), "fmi2NewDiscreteStates", MGF_S_EVENT)) return fmi2Error;
    if (!info) {
        mgf_error(INST(c), "fmi2NewDiscreteStates", "eventInfo is NULL");
        return fmi2Error;
    }
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_enter_ct(INST(c));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c || !mgf_allowed(INST(c), "fmi2CompletedIntegratorStep", MGF_S_CT)) return fmi2Error;
    if (!enterEventMode || !terminateSimulation) {
        mgf_error(INST(c), "fmi2CompletedIntegratorStep", "NULL output pointer");
        return fmi2Error;
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_set_time(INST(c), time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_set_states(INST(c), x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_get_derivatives(INST(c), derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    if (!c) return fmi2Error;
    if (ni != 0) {
        mgf_error(INST(c), "fmi2GetEventIndicators", "the FMU has no event indicators, %lu asked",
                  (unsigned long)ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_get_states(INST(c), x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    if (!c) return fmi2Error;
    return (fmi2Status)mgf_get_nominals(INST(c), x_nominal, nx);
}

/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    if (mgf_is_me(INST(c))) return unsupported(c, "fmi2DoStep on a model-exchange instance");
    return (fmi2Status)mgf_do_step(INST(c), currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return unsupported(c, "fmi2CancelStep (doStep never runs asynchronously)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        *value = mgf_time(INST(c));
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus for this status kind");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
