/* FMI 2.0 Co-Simulation glue, written once: instance life cycle, get/set by value
 * reference, FMU state snapshots and the step. All physics lives in model.c and the part
 * modules; every error is logged with what was refused and returned as fmi2Error. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

typedef enum { PHASE_INSTANTIATED, PHASE_INIT, PHASE_STEPPING, PHASE_TERMINATED, PHASE_ERROR } Phase;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    Phase phase;
    ModelState s;
} Instance;

static void log_msg(const Instance *inst, fmi2Status status, const char *category,
                    const char *fmt, ...) {
    char buf[1024];
    va_list args;
    if (!inst->cb.logger) return;
    if (status == fmi2OK && !inst->logging_on) return;
    va_start(args, fmt);
    vsnprintf(buf, sizeof(buf), fmt, args);
    va_end(args);
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, category, "%s", buf);
}

static fmi2Status fail(Instance *inst, const char *fmt, const char *detail) {
    log_msg(inst, fmi2Error, "logStatusError", fmt, detail);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *inst = (Instance *)c;
    (void)nCategories;
    (void)categories;
    inst->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "ConveyorPlant supports Co-Simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "GUID %s does not match this binary (%s)",
                              fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->cb = *functions;
    inst->name = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1);
    if (!inst->name) {
        functions->freeMemory(inst);
        return NULL;
    }
    strcpy(inst->name, instanceName);
    inst->logging_on = loggingOn;
    inst->phase = PHASE_INSTANTIATED;
    model_set_defaults(&inst->s);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    inst->cb.freeMemory(inst->name);
    inst->cb.freeMemory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (startTime != 0.0) return fail(inst, "%s", "the plant starts at time 0 only");
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst->phase != PHASE_INSTANTIATED)
        return fail(inst, "%s", "fmi2EnterInitializationMode called out of order");
    inst->phase = PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    char err[512];
    if (inst->phase != PHASE_INIT)
        return fail(inst, "%s", "fmi2ExitInitializationMode called out of order");
    if (!model_initialize(&inst->s, err, sizeof(err))) {
        inst->phase = PHASE_ERROR;
        return fail(inst, "invalid parameter: %s", err);
    }
    inst->phase = PHASE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Instance *)c)->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    model_set_defaults(&inst->s);
    inst->phase = PHASE_INSTANTIATED;
    return fmi2OK;
}

/* ---- get / set */

static fmi2Status check_set(Instance *inst, VarKind kind, fmi2ValueReference vr,
                            unsigned int *index) {
    Causality causality;
    if (!model_variable_index(kind, vr, index)) {
        log_msg(inst, fmi2Error, "logStatusError", "no variable with value reference %u", vr);
        return fmi2Error;
    }
    causality = model_variable_causality(kind, *index);
    if (causality == CAUSALITY_OUTPUT)
        return fail(inst, "%s is an output and cannot be set", model_variable_name(kind, *index));
    if (causality == CAUSALITY_PARAMETER && inst->phase != PHASE_INSTANTIATED &&
        inst->phase != PHASE_INIT)
        return fail(inst, "%s is a fixed parameter: set it before initialization",
                    model_variable_name(kind, *index));
    return fmi2OK;
}

static fmi2Status check_get(Instance *inst, VarKind kind, fmi2ValueReference vr,
                            unsigned int *index) {
    if (!model_variable_index(kind, vr, index)) {
        log_msg(inst, fmi2Error, "logStatusError", "no variable with value reference %u", vr);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    unsigned int index;
    size_t n;
    for (n = 0; n < nvr; ++n) {
        if (check_get(inst, KIND_REAL, vr[n], &index) != fmi2OK) return fmi2Error;
        value[n] = inst->s.r[index];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    unsigned int index;
    size_t n;
    for (n = 0; n < nvr; ++n) {
        if (check_get(inst, KIND_INTEGER, vr[n], &index) != fmi2OK) return fmi2Error;
        value[n] = inst->s.i[index];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    unsigned int index;
    size_t n;
    for (n = 0; n < nvr; ++n) {
        if (check_get(inst, KIND_BOOLEAN, vr[n], &index) != fmi2OK) return fmi2Error;
        value[n] = inst->s.b[index] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    return fail((Instance *)c, "%s", "the plant has no String variables");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    unsigned int index;
    size_t n;
    for (n = 0; n < nvr; ++n) {
        if (check_set(inst, KIND_REAL, vr[n], &index) != fmi2OK) return fmi2Error;
        inst->s.r[index] = value[n];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    unsigned int index;
    size_t n;
    for (n = 0; n < nvr; ++n) {
        if (check_set(inst, KIND_INTEGER, vr[n], &index) != fmi2OK) return fmi2Error;
        inst->s.i[index] = value[n];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    unsigned int index;
    size_t n;
    for (n = 0; n < nvr; ++n) {
        if (check_set(inst, KIND_BOOLEAN, vr[n], &index) != fmi2OK) return fmi2Error;
        inst->s.b[index] = value[n] ? 1 : 0;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    return fail((Instance *)c, "%s", "the plant has no String variables");
}

/* ---- FMU state: a copy of ModelState, which holds no pointers */

typedef struct {
    Phase phase;
    ModelState s;
} Snapshot;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    Snapshot *snap = (Snapshot *)*FMUstate;
    if (!snap) {
        snap = (Snapshot *)inst->cb.allocateMemory(1, sizeof(Snapshot));
        if (!snap) return fail(inst, "%s", "out of memory for the FMU state");
        *FMUstate = snap;
    }
    snap->phase = inst->phase;
    snap->s = inst->s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = (Instance *)c;
    const Snapshot *snap = (const Snapshot *)FMUstate;
    if (!snap) return fail(inst, "%s", "fmi2SetFMUstate: no state given");
    inst->phase = snap->phase;
    inst->s = snap->s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (FMUstate && *FMUstate) {
        inst->cb.freeMemory(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    *size = sizeof(Snapshot) + sizeof(unsigned int);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte state[],
                                 size_t size) {
    Instance *inst = (Instance *)c;
    const unsigned int tag = MODEL_STATE_TAG;
    if (size < sizeof(Snapshot) + sizeof(tag))
        return fail(inst, "%s", "fmi2SerializeFMUstate: buffer too small");
    memcpy(state, &tag, sizeof(tag));
    memcpy(state + sizeof(tag), FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    unsigned int tag;
    if (size != sizeof(Snapshot) + sizeof(tag))
        return fail(inst, "%s", "fmi2DeSerializeFMUstate: the state has the wrong size");
    memcpy(&tag, serializedState, sizeof(tag));
    if (tag != MODEL_STATE_TAG)
        return fail(inst, "%s", "fmi2DeSerializeFMUstate: the state is from another build");
    if (!*FMUstate) {
        *FMUstate = inst->cb.allocateMemory(1, sizeof(Snapshot));
        if (!*FMUstate) return fail(inst, "%s", "out of memory for the FMU state");
    }
    memcpy(*FMUstate, serializedState + sizeof(tag), sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown;
    (void)nUnknown;
    (void)vKnown;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((Instance *)c, "%s", "directional derivatives are not provided");
}

/* ---- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Instance *)c, "%s", "input derivatives are not supported (inputs are held)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Instance *)c, "%s", "output derivatives are not provided");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    char err[512];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst->phase != PHASE_STEPPING)
        return fail(inst, "%s", "fmi2DoStep before initialization, after an error or terminate");
    if (communicationStepSize < 0.0)
        return fail(inst, "%s", "fmi2DoStep: negative communication step");
    /* 1e-9 s: the caller's clock and the plant's may differ by summed rounding */
    if (currentCommunicationPoint - inst->s.time_s > 1e-9 ||
        inst->s.time_s - currentCommunicationPoint > 1e-9) {
        log_msg(inst, fmi2Error, "logStatusError",
                "fmi2DoStep at t = %.9f s but the plant is at t = %.9f s",
                currentCommunicationPoint, inst->s.time_s);
        return fmi2Error;
    }
    if (!model_check_inputs(&inst->s, err, sizeof(err))) return fail(inst, "invalid input: %s", err);
    model_do_step(&inst->s, communicationStepSize);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return fail((Instance *)c, "%s", "fmi2CancelStep: steps complete synchronously");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)c;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->s.time_s;
        return fmi2OK;
    }
    return fmi2Discard;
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
