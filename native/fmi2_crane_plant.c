/*
 * fmi2_crane_plant.c -- FMI 2.0 co-simulation interface of CranePlantNative.
 *
 * Written for crane-cosim. The variables (names, value references, causalities,
 * start values) come from the generated cp_variables.h (native/generate.py, from
 * fmus/crane_plant.py CranePlant.VARIABLES); the physics from crane_model.c.
 *
 * Behaviour (docs/native.md):
 *   - inputs are held over a communication step; outputs refer to the end of it;
 *   - parameters can be set before fmi2ExitInitializationMode only (later: fmi2Error);
 *   - fmi2ExitInitializationMode checks the parameters and returns fmi2Error with a
 *     log message naming the first bad one (e.g. L0 <= 0);
 *   - fmi2DoStep: a NaN/inf input gives fmi2Discard with a log naming the input,
 *     h <= 0 (or NaN/inf) gives fmi2Error; in both cases nothing advances;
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

#include "fmi2Functions.h"

#include "cp_variables.h"
#include "crane_model.h"

#define CP_MAGIC 0x43504e31u /* "CPN1" */

enum {
    PH_INSTANTIATED = 1,
    PH_INIT = 2,
    PH_STEP = 4,
    PH_TERMINATED = 8,
    PH_ERROR = 16,
};

enum { CAT_WARNING, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_ALL, N_CAT };
static const char *const CAT_NAMES[N_CAT] = {"logStatusWarning", "logStatusDiscard",
                                             "logStatusError", "logStatusFatal", "logAll"};

/* Everything fmi2GetFMUstate saves. Plain data (no pointers): serialisable by memcpy. */
typedef struct {
    unsigned int magic;
    unsigned int n_real, n_bool, size;
    int phase;
    int valid; /* the model was built from valid parameters (phase >= step) */
    double r[CP_NR];
    fmi2Boolean b[CP_NB > 0 ? CP_NB : 1];
    CmState st;
    double time; /* end of the last successful step [s] */
} CpData;

typedef struct {
    CpData d;
    CmModel mdl; /* parameters + step-size cache; rebuilt from d when restored */
    char *name;
    fmi2CallbackFunctions cb;
    int logging_on;
    int cat[N_CAT];
} CpInstance;

/* ---------------------------------------------------------------- logging */
static void cp_log(CpInstance *c, fmi2Status status, const char *fmt, ...) {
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

static int bad_call(CpInstance *c, const char *fn, int allowed) {
    if (!c) return 1;
    if (!(c->d.phase & allowed)) {
        cp_log(c, fmi2Error, "%s: not allowed in the current state (%d)", fn, c->d.phase);
        return 1;
    }
    return 0;
}

/* ---------------------------------------------------------------- values */
static void set_start_values(CpData *d) {
    int i;
    for (i = 0; i < CP_NR; i++) d->r[i] = CP_REAL_VARS[i].start;
    for (i = 0; i < CP_NB; i++) d->b[i] = CP_BOOL_VARS[i].start ? fmi2True : fmi2False;
}

static void params_from_values(const CpData *d, CmParams *p) {
    p->K_x = d->r[CP_R_K_x];
    p->K_y = d->r[CP_R_K_y];
    p->T_x = d->r[CP_R_T_x];
    p->T_y = d->r[CP_R_T_y];
    p->K_z = d->r[CP_R_K_z];
    p->T_z = d->r[CP_R_T_z];
    p->D_x = d->r[CP_R_D_x];
    p->D_y = d->r[CP_R_D_y];
    p->L0 = d->r[CP_R_L0];
    p->L_min = d->r[CP_R_L_min];
    p->g = d->r[CP_R_g];
    p->m = d->r[CP_R_m];
    p->load_radius = d->r[CP_R_load_radius];
    p->load_height = d->r[CP_R_load_height];
    p->x0 = d->r[CP_R_x0];
    p->y0 = d->r[CP_R_y0];
    p->z0 = d->r[CP_R_z0];
    p->max_substep = d->r[CP_R_max_substep];
    p->linear = d->b[CP_B_linear] ? 1 : 0;
}

static void write_outputs(CpInstance *c) {
    CmOutputs o;
    double *r = c->d.r;
    cm_outputs(&c->mdl, &c->d.st, &o);
    r[CP_R_x_t] = o.x_t;
    r[CP_R_y_t] = o.y_t;
    r[CP_R_vx_t] = o.vx_t;
    r[CP_R_vy_t] = o.vy_t;
    r[CP_R_alpha] = o.alpha;
    r[CP_R_beta] = o.beta;
    r[CP_R_dalpha] = o.dalpha;
    r[CP_R_dbeta] = o.dbeta;
    r[CP_R_L] = o.L;
    r[CP_R_x_load] = o.x_load;
    r[CP_R_y_load] = o.y_load;
    r[CP_R_z_load] = o.z_load;
}

/* Build the model from the parameter values and reset the state; 0 if valid. */
static int build(CpInstance *c, char *why, size_t why_size) {
    CmParams p;
    params_from_values(&c->d, &p);
    if (cm_check_params(&p, why, why_size)) return -1;
    cm_init(&c->mdl, &p);
    cm_reset(&c->mdl, &c->d.st);
    write_outputs(c);
    return 0;
}

/* Before initialisation the outputs are the initial outputs for the current
 * parameters (when they are valid), like InitialUnknowns should be. */
static void refresh_initial_outputs(CpInstance *c) {
    char why[256];
    if (c->d.phase & (PH_INSTANTIATED | PH_INIT)) (void)build(c, why, sizeof why);
}

/* ---------------------------------------------------------------- common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CpInstance *c = (CpInstance *)comp;
    size_t i;
    int j;
    if (!c) return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    if (nCategories == 0) {
        for (j = 0; j < N_CAT; j++) c->cat[j] = c->logging_on;
        return fmi2OK;
    }
    if (!categories) {
        cp_log(c, fmi2Error, "fmi2SetDebugLogging: categories = NULL");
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
            cp_log(c, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s'",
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
    CpInstance tmp, *c;
    int j;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    if (functions) tmp.cb = *functions;
    tmp.name = (char *)(instanceName ? instanceName : "CranePlantNative");
    if (!instanceName || !instanceName[0]) {
        cp_log(&tmp, fmi2Error, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        cp_log(&tmp, fmi2Error, "fmi2Instantiate: %s supports co-simulation only",
               CP_MODEL_IDENTIFIER);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, CP_GUID) != 0) {
        cp_log(&tmp, fmi2Error, "fmi2Instantiate: GUID %s does not match %s",
               fmuGUID ? fmuGUID : "(null)", CP_GUID);
        return NULL;
    }
    c = (CpInstance *)calloc(1, sizeof *c);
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
    c->d.magic = CP_MAGIC;
    c->d.n_real = CP_NR;
    c->d.n_bool = CP_NB;
    c->d.size = (unsigned int)sizeof(CpData);
    c->d.phase = PH_INSTANTIATED;
    set_start_values(&c->d);
    refresh_initial_outputs(c);
    cp_log(c, fmi2OK, "fmi2Instantiate: %s", instanceName);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp) {
    CpInstance *c = (CpInstance *)comp;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    CpInstance *c = (CpInstance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (bad_call(c, "fmi2SetupExperiment", PH_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        cp_log(c, fmi2Error, "fmi2SetupExperiment: startTime = %g must be finite", startTime);
        return fmi2Error;
    }
    c->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    CpInstance *c = (CpInstance *)comp;
    if (bad_call(c, "fmi2EnterInitializationMode", PH_INSTANTIATED)) return fmi2Error;
    c->d.phase = PH_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    CpInstance *c = (CpInstance *)comp;
    char why[256];
    if (bad_call(c, "fmi2ExitInitializationMode", PH_INIT)) return fmi2Error;
    if (build(c, why, sizeof why) != 0) {
        c->d.phase = PH_ERROR;
        c->d.valid = 0;
        cp_log(c, fmi2Error, "fmi2ExitInitializationMode: invalid parameter %s", why);
        return fmi2Error;
    }
    c->d.valid = 1;
    c->d.phase = PH_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    CpInstance *c = (CpInstance *)comp;
    if (bad_call(c, "fmi2Terminate", PH_STEP)) return fmi2Error;
    c->d.phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    CpInstance *c = (CpInstance *)comp;
    if (!c) return fmi2Error;
    c->d.phase = PH_INSTANTIATED;
    c->d.valid = 0;
    c->d.time = 0.0;
    memset(&c->d.st, 0, sizeof c->d.st);
    set_start_values(&c->d);
    refresh_initial_outputs(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------- get / set */
#define ANY_PHASE (PH_INSTANTIATED | PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR)

static int null_args(CpInstance *c, const char *fn, size_t nvr, const void *vr,
                     const void *value) {
    if (nvr > 0 && (!vr || !value)) {
        cp_log(c, fmi2Error, "%s: NULL value reference or value array", fn);
        return 1;
    }
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    CpInstance *c = (CpInstance *)comp;
    size_t i;
    if (bad_call(c, "fmi2GetReal", ANY_PHASE) || null_args(c, "fmi2GetReal", nvr, vr, value))
        return fmi2Error;
    if (nvr > 0) refresh_initial_outputs(c);
    for (i = 0; i < nvr; i++) {
        int k = cp_real_index(vr[i]);
        if (k < 0) {
            cp_log(c, fmi2Error, "fmi2GetReal: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        value[i] = c->d.r[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    CpInstance *c = (CpInstance *)comp;
    size_t i;
    if (bad_call(c, "fmi2GetBoolean", ANY_PHASE) ||
        null_args(c, "fmi2GetBoolean", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = cp_bool_index(vr[i]);
        if (k < 0) {
            cp_log(c, fmi2Error, "fmi2GetBoolean: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        value[i] = c->d.b[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    CpInstance *c = (CpInstance *)comp;
    (void)value;
    if (bad_call(c, "fmi2GetInteger", ANY_PHASE)) return fmi2Error;
    if (nvr > 0) {
        cp_log(c, fmi2Error, "fmi2GetInteger: unknown value reference %u (no Integer variables)",
               vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    CpInstance *c = (CpInstance *)comp;
    (void)value;
    if (bad_call(c, "fmi2GetString", ANY_PHASE)) return fmi2Error;
    if (nvr > 0) {
        cp_log(c, fmi2Error, "fmi2GetString: unknown value reference %u (no String variables)",
               vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

/* May a variable of this causality be set now? Logs and returns 0 if not. */
static int settable(CpInstance *c, const char *fn, const char *name, int causality) {
    if (causality == CP_OUTPUT) {
        cp_log(c, fmi2Error, "%s: %s is an output and cannot be set", fn, name);
        return 0;
    }
    if (causality == CP_PARAMETER && !(c->d.phase & (PH_INSTANTIATED | PH_INIT))) {
        cp_log(c, fmi2Error, "%s: %s is a fixed parameter: it cannot be set after initialisation",
               fn, name);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    CpInstance *c = (CpInstance *)comp;
    size_t i;
    fmi2Status status = fmi2OK;
    if (bad_call(c, "fmi2SetReal", PH_INSTANTIATED | PH_INIT | PH_STEP) ||
        null_args(c, "fmi2SetReal", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = cp_real_index(vr[i]);
        if (k < 0) {
            cp_log(c, fmi2Error, "fmi2SetReal: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        if (!settable(c, "fmi2SetReal", CP_REAL_VARS[k].name, CP_REAL_VARS[k].causality)) {
            status = fmi2Error;
            continue;
        }
        c->d.r[k] = value[i];
    }
    return status;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    CpInstance *c = (CpInstance *)comp;
    size_t i;
    fmi2Status status = fmi2OK;
    if (bad_call(c, "fmi2SetBoolean", PH_INSTANTIATED | PH_INIT | PH_STEP) ||
        null_args(c, "fmi2SetBoolean", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = cp_bool_index(vr[i]);
        if (k < 0) {
            cp_log(c, fmi2Error, "fmi2SetBoolean: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        if (!settable(c, "fmi2SetBoolean", CP_BOOL_VARS[k].name, CP_BOOL_VARS[k].causality)) {
            status = fmi2Error;
            continue;
        }
        c->d.b[k] = value[i] ? fmi2True : fmi2False;
    }
    return status;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    CpInstance *c = (CpInstance *)comp;
    (void)value;
    if (bad_call(c, "fmi2SetInteger", ANY_PHASE)) return fmi2Error;
    if (nvr > 0) {
        cp_log(c, fmi2Error, "fmi2SetInteger: unknown value reference %u (no Integer variables)",
               vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    CpInstance *c = (CpInstance *)comp;
    (void)value;
    if (bad_call(c, "fmi2SetString", ANY_PHASE)) return fmi2Error;
    if (nvr > 0) {
        cp_log(c, fmi2Error, "fmi2SetString: unknown value reference %u (no String variables)",
               vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    CpInstance *c = (CpInstance *)comp;
    CpData *s;
    if (bad_call(c, "fmi2GetFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate) {
        cp_log(c, fmi2Error, "fmi2GetFMUstate: FMUstate = NULL");
        return fmi2Error;
    }
    s = (CpData *)*FMUstate;
    if (!s) {
        s = (CpData *)calloc(1, sizeof *s);
        if (!s) {
            cp_log(c, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    *s = c->d;
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

static fmi2Status restore(CpInstance *c, const CpData *s, const char *fn) {
    char why[256];
    if (s->magic != CP_MAGIC || s->n_real != CP_NR || s->n_bool != CP_NB ||
        s->size != (unsigned int)sizeof(CpData)) {
        cp_log(c, fmi2Error, "%s: not a %s state", fn, CP_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    c->d = *s;
    if (c->d.valid) {
        CmParams p;
        params_from_values(&c->d, &p);
        if (cm_check_params(&p, why, sizeof why)) {
            cp_log(c, fmi2Error, "%s: saved parameters invalid: %s", fn, why);
            return fmi2Error;
        }
        cm_init(&c->mdl, &p); /* the step-size cache is a function of h only */
    }
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    CpInstance *c = (CpInstance *)comp;
    if (bad_call(c, "fmi2SetFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate) {
        cp_log(c, fmi2Error, "fmi2SetFMUstate: FMUstate = NULL");
        return fmi2Error;
    }
    return restore(c, (const CpData *)FMUstate, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    CpInstance *c = (CpInstance *)comp;
    if (!c) return fmi2Error;
    if (FMUstate && *FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    CpInstance *c = (CpInstance *)comp;
    (void)FMUstate;
    if (bad_call(c, "fmi2SerializedFMUstateSize", ANY_PHASE)) return fmi2Error;
    if (!size) return fmi2Error;
    *size = sizeof(CpData);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    CpInstance *c = (CpInstance *)comp;
    if (bad_call(c, "fmi2SerializeFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate || !serializedState || size < sizeof(CpData)) {
        cp_log(c, fmi2Error, "fmi2SerializeFMUstate: bad arguments (size %zu, need %zu)", size,
               sizeof(CpData));
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(CpData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    CpInstance *c = (CpInstance *)comp;
    CpData tmp, *s;
    if (bad_call(c, "fmi2DeSerializeFMUstate", ANY_PHASE)) return fmi2Error;
    if (!serializedState || !FMUstate || size != sizeof(CpData)) {
        cp_log(c, fmi2Error, "fmi2DeSerializeFMUstate: bad arguments (size %zu, need %zu)", size,
               sizeof(CpData));
        return fmi2Error;
    }
    memcpy(&tmp, serializedState, sizeof tmp);
    if (tmp.magic != CP_MAGIC || tmp.n_real != CP_NR || tmp.n_bool != CP_NB ||
        tmp.size != (unsigned int)sizeof(CpData)) {
        cp_log(c, fmi2Error, "fmi2DeSerializeFMUstate: not a %s state", CP_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    s = (CpData *)*FMUstate;
    if (!s) {
        s = (CpData *)calloc(1, sizeof *s);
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
    cp_log((CpInstance *)comp, fmi2Error, "fmi2GetDirectionalDerivative: not provided");
    return fmi2Error;
}

/* ---------------------------------------------------------------- co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    cp_log((CpInstance *)comp, fmi2Error,
           "fmi2SetRealInputDerivatives: inputs are not interpolated (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    cp_log((CpInstance *)comp, fmi2Error,
           "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    CpInstance *c = (CpInstance *)comp;
    const int inputs[3] = {CP_R_u_x, CP_R_u_y, CP_R_u_z};
    CmState next;
    double h = communicationStepSize;
    int i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (bad_call(c, "fmi2DoStep", PH_STEP)) return fmi2Error;
    if (!(h > 0.0 && isfinite(h))) {
        cp_log(c, fmi2Error, "fmi2DoStep: communication step size h = %g must be finite and > 0",
               h);
        return fmi2Error;
    }
    if (!isfinite(currentCommunicationPoint)) {
        cp_log(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %g must be finite",
               currentCommunicationPoint);
        return fmi2Error;
    }
    for (i = 0; i < 3; i++) {
        double u = c->d.r[inputs[i]];
        if (!isfinite(u)) {
            cp_log(c, fmi2Discard,
                   "fmi2DoStep at t = %.17g refused: input %s = %g must be finite (state unchanged)",
                   currentCommunicationPoint, CP_REAL_VARS[inputs[i]].name, u);
            return fmi2Discard;
        }
    }
    next = c->d.st;
    if (cm_step(&c->mdl, &next, h, c->d.r[CP_R_u_x], c->d.r[CP_R_u_y], c->d.r[CP_R_u_z]) != 0) {
        cp_log(c, fmi2Discard,
               "fmi2DoStep at t = %.17g refused: step size h = %g cannot be handled"
               " (coefficients not finite or too many sub-steps)",
               currentCommunicationPoint, h);
        return fmi2Discard;
    }
    c->d.st = next;
    c->d.time = currentCommunicationPoint + h;
    write_outputs(c);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    cp_log((CpInstance *)comp, fmi2Error, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    cp_log((CpInstance *)comp, fmi2Discard, "fmi2GetStatus: fmi2DoStep never returns fmi2Pending");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    CpInstance *c = (CpInstance *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = c->d.time;
        return fmi2OK;
    }
    cp_log(c, fmi2Discard, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    cp_log((CpInstance *)comp, fmi2Discard, "fmi2GetIntegerStatus: no integer status");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    CpInstance *c = (CpInstance *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False; /* the plant never asks to stop */
        return fmi2OK;
    }
    cp_log(c, fmi2Discard, "fmi2GetBooleanStatus: only fmi2Terminated is provided");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    cp_log((CpInstance *)comp, fmi2Discard, "fmi2GetStringStatus: no string status");
    return fmi2Discard;
}
