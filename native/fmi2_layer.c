/*
 * fmi2_layer.c -- the FMI 2.0 co-simulation functions of the native FMUs.
 *
 * Written for crane-cosim; one implementation for every native model (see
 * fmi2_layer.h for what a model adds). Behaviour (docs/native.md):
 *   - inputs are held over a communication step; outputs refer to the end of it;
 *   - parameters can be set before fmi2ExitInitializationMode only (later:
 *     fmi2Error), outputs and calculated parameters never;
 *   - fmi2ExitInitializationMode builds the model (fmu_model_build) and returns
 *     fmi2Error with a log message naming the first bad parameter;
 *   - fmi2DoStep: h <= 0 (or NaN/inf) gives fmi2Error, a NaN/inf Real input
 *     fmi2Discard with a log naming the input, a step the model refuses
 *     (fmu_model_step) fmi2Discard; in these cases nothing advances;
 *   - before initialisation the outputs are those of the current parameters
 *     (when valid), like InitialUnknowns should be;
 *   - fmi2Get/SetFMUstate and (de)serialisation save the whole instance data.
 * Messages with status Discard, Error or Fatal always reach the logger; OK and
 * Warning messages only with loggingOn and their category enabled. The text is
 * passed fully formatted (any '%' doubled), so hosts that format and hosts that
 * do not both show it right.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"

enum { CAT_WARNING, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_ALL, N_CAT };
static const char *const CAT_NAMES[N_CAT] = {"logStatusWarning", "logStatusDiscard",
                                             "logStatusError", "logStatusFatal", "logAll"};

typedef struct {
    FmuData d;
    char *name;
    fmi2CallbackFunctions cb;
    int logging_on;
    int cat[N_CAT];
} FmuInstance;

/* The variable types, for the typed get / set functions. */
typedef enum { T_REAL, T_INT, T_BOOL } VarType;
static const char *const TYPE_NAMES[3] = {"Real", "Integer", "Boolean"};

#define ANY_PHASE (PH_INSTANTIATED | PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR)
#define WHY_SIZE 512

/* ---------------------------------------------------------------- logging */
static void fmu_log(FmuInstance *c, fmi2Status status, const char *fmt, ...) {
    char raw[1024], msg[2048];
    size_t i, j;
    int cat;
    va_list ap;
    if (!c || !c->cb.logger) return;
    switch (status) {
    case fmi2Warning: cat = CAT_WARNING; break;
    case fmi2Discard: cat = CAT_DISCARD; break;
    case fmi2Error: cat = CAT_ERROR; break;
    case fmi2Fatal: cat = CAT_FATAL; break;
    default: cat = CAT_ALL; break;
    }
    if (status < fmi2Discard && !(c->logging_on && (c->cat[cat] || c->cat[CAT_ALL]))) return;
    va_start(ap, fmt);
    vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    /* The logger treats the message as a printf format; hosts that do not format
     * (e.g. Python callbacks) show it verbatim. So pass the finished text as the
     * format, with any '%' doubled, and no arguments. */
    for (i = 0, j = 0; raw[i] && j + 2 < sizeof msg; i++) {
        if (raw[i] == '%') msg[j++] = '%';
        msg[j++] = raw[i];
    }
    msg[j] = '\0';
    c->cb.logger(c->cb.componentEnvironment, c->name, status, CAT_NAMES[cat], msg);
}

static int bad_call(FmuInstance *c, const char *fn, int allowed) {
    if (!c) return 1;
    if (!(c->d.phase & allowed)) {
        fmu_log(c, fmi2Error, "%s: not allowed in the current state (%d)", fn, c->d.phase);
        return 1;
    }
    return 0;
}

/* ---------------------------------------------------------------- values */
static void set_start_values(FmuData *d) {
    int i;
    for (i = 0; i < FMU_NR; i++) d->r[i] = FMU_REAL_VARS[i].start;
    for (i = 0; i < FMU_NI; i++) d->i[i] = (fmi2Integer)FMU_INT_VARS[i].start;
    for (i = 0; i < FMU_NB; i++) d->b[i] = FMU_BOOL_VARS[i].start != 0.0 ? fmi2True : fmi2False;
}

static void refresh_initial_outputs(FmuInstance *c) {
    char why[WHY_SIZE];
    if (c->d.phase & (PH_INSTANTIATED | PH_INIT)) (void)fmu_model_build(&c->d, why, sizeof why);
}

/* The table entry of value reference vr of a type, or NULL. *k is its index. */
static const FmuVar *lookup(VarType type, fmi2ValueReference vr, int *k) {
    switch (type) {
    case T_REAL: *k = fmu_real_index(vr); return *k < 0 ? NULL : &FMU_REAL_VARS[*k];
    case T_INT: *k = fmu_int_index(vr); return *k < 0 ? NULL : &FMU_INT_VARS[*k];
    default: *k = fmu_bool_index(vr); return *k < 0 ? NULL : &FMU_BOOL_VARS[*k];
    }
}

static void unknown_vr(FmuInstance *c, const char *fn, VarType type, fmi2ValueReference vr) {
    static const int count[3] = {FMU_NR, FMU_NI, FMU_NB};
    if (count[type] == 0)
        fmu_log(c, fmi2Error, "%s: unknown value reference %u (no %s variables)", fn, vr,
                TYPE_NAMES[type]);
    else
        fmu_log(c, fmi2Error, "%s: unknown value reference %u", fn, vr);
}

static int null_args(FmuInstance *c, const char *fn, size_t nvr, const void *vr,
                     const void *value) {
    if (nvr > 0 && (!vr || !value)) {
        fmu_log(c, fmi2Error, "%s: NULL value reference or value array", fn);
        return 1;
    }
    return 0;
}

static fmi2Status get_values(fmi2Component comp, const char *fn, VarType type,
                             const fmi2ValueReference vr[], size_t nvr, void *value) {
    FmuInstance *c = (FmuInstance *)comp;
    size_t i;
    int k;
    if (bad_call(c, fn, ANY_PHASE) || null_args(c, fn, nvr, vr, value)) return fmi2Error;
    if (type == T_REAL && nvr > 0) refresh_initial_outputs(c);
    for (i = 0; i < nvr; i++) {
        if (!lookup(type, vr[i], &k)) {
            unknown_vr(c, fn, type, vr[i]);
            return fmi2Error;
        }
        switch (type) {
        case T_REAL: ((fmi2Real *)value)[i] = c->d.r[k]; break;
        case T_INT: ((fmi2Integer *)value)[i] = c->d.i[k]; break;
        default: ((fmi2Boolean *)value)[i] = c->d.b[k]; break;
        }
    }
    return fmi2OK;
}

/* May a variable of this causality be set now? Logs and returns 0 if not. */
static int settable(FmuInstance *c, const char *fn, const FmuVar *v) {
    if (v->causality == FMU_OUTPUT || v->causality == FMU_CALCULATED) {
        fmu_log(c, fmi2Error, "%s: %s is %s and cannot be set", fn, v->name,
                v->causality == FMU_OUTPUT ? "an output" : "a calculated parameter");
        return 0;
    }
    if (v->causality == FMU_PARAMETER && !(c->d.phase & (PH_INSTANTIATED | PH_INIT))) {
        fmu_log(c, fmi2Error, "%s: %s is a fixed parameter: it cannot be set after initialisation",
                fn, v->name);
        return 0;
    }
    return 1;
}

/* Set the variables it may (an unknown value reference stops at once). */
static fmi2Status set_values(fmi2Component comp, const char *fn, VarType type,
                             const fmi2ValueReference vr[], size_t nvr, const void *value) {
    FmuInstance *c = (FmuInstance *)comp;
    fmi2Status status = fmi2OK;
    const FmuVar *v;
    size_t i;
    int k;
    if (bad_call(c, fn, PH_INSTANTIATED | PH_INIT | PH_STEP) || null_args(c, fn, nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (!(v = lookup(type, vr[i], &k))) {
            unknown_vr(c, fn, type, vr[i]);
            return fmi2Error;
        }
        if (!settable(c, fn, v)) {
            status = fmi2Error;
            continue;
        }
        switch (type) {
        case T_REAL: c->d.r[k] = ((const fmi2Real *)value)[i]; break;
        case T_INT: c->d.i[k] = ((const fmi2Integer *)value)[i]; break;
        default: c->d.b[k] = ((const fmi2Boolean *)value)[i] ? fmi2True : fmi2False; break;
        }
    }
    return status;
}

/* ---------------------------------------------------------------- common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    FmuInstance *c = (FmuInstance *)comp;
    size_t i;
    int j;
    if (!c) return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    if (nCategories == 0) {
        for (j = 0; j < N_CAT; j++) c->cat[j] = c->logging_on;
        return fmi2OK;
    }
    if (!categories) {
        fmu_log(c, fmi2Error, "fmi2SetDebugLogging: categories = NULL");
        return fmi2Error;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (j = 0; j < N_CAT; j++)
            if (categories[i] && strcmp(categories[i], CAT_NAMES[j]) == 0) {
                c->cat[j] = c->logging_on;
                found = 1;
            }
        if (!found) {
            fmu_log(c, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s'",
                    categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    FmuInstance tmp, *c;
    int j;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    if (functions) tmp.cb = *functions;
    tmp.name = (char *)(instanceName ? instanceName : FMU_MODEL_IDENTIFIER);
    if (!instanceName || !instanceName[0]) {
        fmu_log(&tmp, fmi2Error, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fmu_log(&tmp, fmi2Error, "fmi2Instantiate: %s supports co-simulation only",
                FMU_MODEL_IDENTIFIER);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FMU_GUID) != 0) {
        fmu_log(&tmp, fmi2Error, "fmi2Instantiate: GUID %s does not match %s",
                fmuGUID ? fmuGUID : "(null)", FMU_GUID);
        return NULL;
    }
    c = (FmuInstance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->name = (char *)malloc(strlen(instanceName) + 1);
    if (!c->name) {
        free(c);
        return NULL;
    }
    strcpy(c->name, instanceName);
    c->cb = tmp.cb;
    c->logging_on = loggingOn ? 1 : 0;
    for (j = 0; j < N_CAT; j++) c->cat[j] = c->logging_on;
    c->d.magic = FMU_MAGIC;
    c->d.n_real = FMU_NR;
    c->d.n_int = FMU_NI;
    c->d.n_bool = FMU_NB;
    c->d.size = (unsigned int)sizeof(FmuData);
    c->d.phase = PH_INSTANTIATED;
    set_start_values(&c->d);
    refresh_initial_outputs(c);
    fmu_log(c, fmi2OK, "fmi2Instantiate: %s", instanceName);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp) {
    FmuInstance *c = (FmuInstance *)comp;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    FmuInstance *c = (FmuInstance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (bad_call(c, "fmi2SetupExperiment", PH_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        fmu_log(c, fmi2Error, "fmi2SetupExperiment: startTime = %g must be finite", startTime);
        return fmi2Error;
    }
    c->d.time = startTime;
    return fmi2OK;
}

/* Leaving initialisation: the model is built from the parameter values; an invalid
 * one puts the instance in PH_ERROR. Returns 0, or -1 (logged). */
static int build_model(FmuInstance *c) {
    char why[WHY_SIZE];
    if (fmu_model_build(&c->d, why, sizeof why) != 0) {
        c->d.phase = PH_ERROR;
        c->d.valid = 0;
        fmu_log(c, fmi2Error, "fmi2ExitInitializationMode: invalid parameter %s", why);
        return -1;
    }
    c->d.valid = 1;
    return 0;
}

/* A call that moves the instance from phase `allowed` to phase `next`; `enter`, if
 * not NULL, runs first and may refuse (-1: fmi2Error, the phase is its to set). */
static fmi2Status transition(fmi2Component comp, const char *fn, int allowed, int next,
                             int (*enter)(FmuInstance *)) {
    FmuInstance *c = (FmuInstance *)comp;
    if (bad_call(c, fn, allowed)) return fmi2Error;
    if (enter && enter(c) != 0) return fmi2Error;
    c->d.phase = next;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    return transition(comp, "fmi2EnterInitializationMode", PH_INSTANTIATED, PH_INIT, NULL);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    return transition(comp, "fmi2ExitInitializationMode", PH_INIT, PH_STEP, build_model);
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    return transition(comp, "fmi2Terminate", PH_STEP, PH_TERMINATED, NULL);
}

fmi2Status fmi2Reset(fmi2Component comp) {
    FmuInstance *c = (FmuInstance *)comp;
    if (!c) return fmi2Error;
    c->d.phase = PH_INSTANTIATED;
    c->d.valid = 0;
    c->d.time = 0.0;
    memset(&c->d.model, 0, sizeof c->d.model);
    set_start_values(&c->d);
    refresh_initial_outputs(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------- get / set */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return get_values(comp, "fmi2GetReal", T_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return get_values(comp, "fmi2GetInteger", T_INT, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return get_values(comp, "fmi2GetBoolean", T_BOOL, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return set_values(comp, "fmi2SetReal", T_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return set_values(comp, "fmi2SetInteger", T_INT, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return set_values(comp, "fmi2SetBoolean", T_BOOL, vr, nvr, value);
}

/* No String variables: any value reference is unknown. */
static fmi2Status no_strings(fmi2Component comp, const char *fn, const fmi2ValueReference vr[],
                             size_t nvr) {
    FmuInstance *c = (FmuInstance *)comp;
    if (bad_call(c, fn, ANY_PHASE)) return fmi2Error;
    if (nvr > 0) {
        fmu_log(c, fmi2Error, "%s: unknown value reference %u (no String variables)", fn,
                vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)value;
    return no_strings(comp, "fmi2GetString", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)value;
    return no_strings(comp, "fmi2SetString", vr, nvr);
}

/* ---------------------------------------------------------------- FMU state */
static int is_own_state(const FmuData *s) {
    return s->magic == FMU_MAGIC && s->n_real == FMU_NR && s->n_int == FMU_NI &&
           s->n_bool == FMU_NB && s->size == (unsigned int)sizeof(FmuData);
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    FmuInstance *c = (FmuInstance *)comp;
    FmuData *s;
    if (bad_call(c, "fmi2GetFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate) {
        fmu_log(c, fmi2Error, "fmi2GetFMUstate: FMUstate = NULL");
        return fmi2Error;
    }
    s = (FmuData *)*FMUstate;
    if (!s) {
        s = (FmuData *)calloc(1, sizeof *s);
        if (!s) {
            fmu_log(c, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    *s = c->d;
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    FmuInstance *c = (FmuInstance *)comp;
    if (bad_call(c, "fmi2SetFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate) {
        fmu_log(c, fmi2Error, "fmi2SetFMUstate: FMUstate = NULL");
        return fmi2Error;
    }
    if (!is_own_state((const FmuData *)FMUstate)) {
        fmu_log(c, fmi2Error, "fmi2SetFMUstate: not a %s state", FMU_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    c->d = *(const FmuData *)FMUstate; /* the model's state (caches included) is plain data */
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    FmuInstance *c = (FmuInstance *)comp;
    if (!c) return fmi2Error;
    if (FMUstate && *FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    FmuInstance *c = (FmuInstance *)comp;
    (void)FMUstate;
    if (bad_call(c, "fmi2SerializedFMUstateSize", ANY_PHASE)) return fmi2Error;
    if (!size) return fmi2Error;
    *size = sizeof(FmuData);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    FmuInstance *c = (FmuInstance *)comp;
    if (bad_call(c, "fmi2SerializeFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate || !serializedState || size < sizeof(FmuData)) {
        fmu_log(c, fmi2Error, "fmi2SerializeFMUstate: bad arguments (size %zu, need %zu)", size,
                sizeof(FmuData));
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(FmuData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    FmuInstance *c = (FmuInstance *)comp;
    FmuData tmp, *s;
    if (bad_call(c, "fmi2DeSerializeFMUstate", ANY_PHASE)) return fmi2Error;
    if (!serializedState || !FMUstate || size != sizeof(FmuData)) {
        fmu_log(c, fmi2Error, "fmi2DeSerializeFMUstate: bad arguments (size %zu, need %zu)", size,
                sizeof(FmuData));
        return fmi2Error;
    }
    memcpy(&tmp, serializedState, sizeof tmp);
    if (!is_own_state(&tmp)) {
        fmu_log(c, fmi2Error, "fmi2DeSerializeFMUstate: not a %s state", FMU_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    s = (FmuData *)*FMUstate;
    if (!s) {
        s = (FmuData *)calloc(1, sizeof *s);
        if (!s) return fmi2Error;
    }
    *s = tmp;
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    fmu_log((FmuInstance *)comp, fmi2Error, "fmi2GetDirectionalDerivative: not provided");
    return fmi2Error;
}

/* ---------------------------------------------------------------- co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    fmu_log((FmuInstance *)comp, fmi2Error,
            "fmi2SetRealInputDerivatives: inputs are not interpolated (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    fmu_log((FmuInstance *)comp, fmi2Error,
            "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    FmuInstance *c = (FmuInstance *)comp;
    double h = communicationStepSize;
    char why[WHY_SIZE];
    int i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (bad_call(c, "fmi2DoStep", PH_STEP)) return fmi2Error;
    if (!(h > 0.0 && isfinite(h))) {
        fmu_log(c, fmi2Error, "fmi2DoStep: communication step size h = %g must be finite and > 0",
                h);
        return fmi2Error;
    }
    if (!isfinite(currentCommunicationPoint)) {
        fmu_log(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %g must be finite",
                currentCommunicationPoint);
        return fmi2Error;
    }
    for (i = 0; i < FMU_NR; i++) {
        if (FMU_REAL_VARS[i].causality != FMU_INPUT || isfinite(c->d.r[i])) continue;
        fmu_log(c, fmi2Discard,
                "fmi2DoStep at t = %.17g refused: input %s = %g must be finite (state unchanged)",
                currentCommunicationPoint, FMU_REAL_VARS[i].name, c->d.r[i]);
        return fmi2Discard;
    }
    if (fmu_model_step(&c->d, h, why, sizeof why) != 0) {
        fmu_log(c, fmi2Discard, "fmi2DoStep at t = %.17g refused: %s", currentCommunicationPoint,
                why);
        return fmi2Discard;
    }
    c->d.time = currentCommunicationPoint + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    fmu_log((FmuInstance *)comp, fmi2Error, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending");
    return fmi2Error;
}

/* A status the FMU does not provide: fmi2Discard with the reason. */
static fmi2Status not_provided(fmi2Component comp, const char *fn, const char *reason) {
    fmu_log((FmuInstance *)comp, fmi2Discard, "%s: %s", fn, reason);
    return fmi2Discard;
}

/* The five status getters. NO_STATUS: one the FMU does not provide at all.
 * ONE_STATUS: one that answers a single kind with value_expr (c is the instance) and
 * refuses the others; a NULL instance or value pointer is fmi2Error. */
#define NO_STATUS(fn, type, reason)                                                    \
    fmi2Status fn(fmi2Component comp, const fmi2StatusKind s, type *value) {          \
        (void)s, (void)value;                                                         \
        return not_provided(comp, #fn, reason);                                       \
    }
#define ONE_STATUS(fn, type, kind, value_expr, reason)                                 \
    fmi2Status fn(fmi2Component comp, const fmi2StatusKind s, type *value) {          \
        FmuInstance *c = (FmuInstance *)comp;                                         \
        if (!c || !value) return fmi2Error;                                           \
        if (s == kind) {                                                              \
            *value = value_expr;                                                      \
            return fmi2OK;                                                            \
        }                                                                             \
        return not_provided(comp, #fn, reason);                                       \
    }

NO_STATUS(fmi2GetStatus, fmi2Status, "fmi2DoStep never returns fmi2Pending")
ONE_STATUS(fmi2GetRealStatus, fmi2Real, fmi2LastSuccessfulTime, c->d.time,
           "only fmi2LastSuccessfulTime is provided")
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer, "no integer status")
/* fmi2Terminated is always fmi2False: the model never asks to stop. */
ONE_STATUS(fmi2GetBooleanStatus, fmi2Boolean, fmi2Terminated, fmi2False,
           "only fmi2Terminated is provided")
NO_STATUS(fmi2GetStringStatus, fmi2String, "no string status")
