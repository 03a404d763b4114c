/*
 * controller_fmi2.c -- FMI 2.0 co-simulation interface of AntiSwayControllerNative.
 *
 * Written for crane-cosim, on the pattern of fmi2_crane_plant.c. The variables
 * (names, value references, causalities, start values) come from the generated
 * ac_variables.h (native/controller_generate.py, from fmus/anti_sway_controller.py
 * AntiSwayController.VARIABLES); the controller from controller_core.c.
 *
 * Behaviour (docs/native.md):
 *   - inputs are held over a communication step, which must be a whole number n of
 *     control periods: the controller ticks n times; outputs refer to the end;
 *   - parameters can be set before fmi2ExitInitializationMode only (later: fmi2Error);
 *   - fmi2ExitInitializationMode checks the parameters, computes the LQR gains
 *     (F_x[1..4], F_y[1..4]) and returns fmi2Error with a log message naming the
 *     first bad parameter (Q / R when the Riccati equation has no stabilising
 *     solution);
 *   - fmi2DoStep: a NaN/inf input gives fmi2Discard with a log naming the input, a
 *     step that is not a multiple of control_period fmi2Discard, h <= 0 (or NaN/inf)
 *     fmi2Error; in these cases nothing advances;
 *   - fmi2Get/SetFMUstate and (de)serialisation save the whole instance data.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include "ac_variables.h"
#include "controller_core.h"

#define AC_MAGIC 0x41434e31u /* "ACN1" */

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
    unsigned int n_real, n_int, n_bool, size;
    int phase;
    int valid; /* the controller was built from valid parameters */
    double r[AC_NR];
    fmi2Integer i[AC_NI > 0 ? AC_NI : 1];
    fmi2Boolean b[AC_NB > 0 ? AC_NB : 1];
    AcController ctl;
    double time; /* end of the last successful step [s] */
} AcData;

typedef struct {
    AcData d;
    char *name;
    fmi2CallbackFunctions cb;
    int logging_on;
    int cat[N_CAT];
} AcInstance;

/* ---------------------------------------------------------------- logging */
static void ac_log(AcInstance *c, fmi2Status status, const char *fmt, ...) {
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

static int bad_call(AcInstance *c, const char *fn, int allowed) {
    if (!c) return 1;
    if (!(c->d.phase & allowed)) {
        ac_log(c, fmi2Error, "%s: not allowed in the current state (%d)", fn, c->d.phase);
        return 1;
    }
    return 0;
}

/* ---------------------------------------------------------------- values */
static void set_start_values(AcData *d) {
    int i;
    for (i = 0; i < AC_NR; i++) d->r[i] = AC_REAL_VARS[i].start;
    for (i = 0; i < AC_NI; i++) d->i[i] = AC_INT_VARS[i].start;
    for (i = 0; i < AC_NB; i++) d->b[i] = AC_BOOL_VARS[i].start ? fmi2True : fmi2False;
}

static void params_from_values(const AcData *d, AcParams *p) {
    const double *r = d->r;
    p->K_x = r[AC_R_K_x];
    p->K_y = r[AC_R_K_y];
    p->T_x = r[AC_R_T_x];
    p->T_y = r[AC_R_T_y];
    p->K_z = r[AC_R_K_z];
    p->T_z = r[AC_R_T_z];
    p->D_x = r[AC_R_D_x];
    p->D_y = r[AC_R_D_y];
    p->L0 = r[AC_R_L0];
    p->g = r[AC_R_g];
    p->m = r[AC_R_m];
    p->Q[0] = r[AC_R_Q_1];
    p->Q[1] = r[AC_R_Q_2];
    p->Q[2] = r[AC_R_Q_3];
    p->Q[3] = r[AC_R_Q_4];
    p->R = r[AC_R_R];
    p->mode = d->i[AC_I_mode];
    p->v_max_x = r[AC_R_v_max_x];
    p->v_max_y = r[AC_R_v_max_y];
    p->v_max_z = r[AC_R_v_max_z];
    p->a_max = r[AC_R_a_max];
    p->a_max_z = r[AC_R_a_max_z];
    p->u_max = r[AC_R_u_max];
    p->notch = d->b[AC_B_notch] ? 1 : 0;
    p->h = r[AC_R_control_period];
}

/* Outputs and calculated parameters from the controller. Before the first tick the
 * reference rests at the measurement (x_t, y_t, z_load), as in the Python adapter. */
static void write_outputs(AcInstance *c) {
    double *r = c->d.r, ref[5];
    const AcController *k = &c->d.ctl;
    int i;
    r[AC_R_u_x] = k->u[0];
    r[AC_R_u_y] = k->u[1];
    r[AC_R_u_z] = k->u[2];
    if (k->ticks == 0) {
        ref[0] = r[AC_R_x_t];
        ref[1] = r[AC_R_y_t];
        ref[2] = r[AC_R_z_load];
        ref[3] = 0.0;
        ref[4] = 0.0;
    } else {
        ac_reference(k, ref);
    }
    r[AC_R_x_r] = ref[0];
    r[AC_R_y_r] = ref[1];
    r[AC_R_z_r] = ref[2];
    r[AC_R_vx_r] = ref[3];
    r[AC_R_vy_r] = ref[4];
    {
        const int fx[4] = {AC_R_F_x_1, AC_R_F_x_2, AC_R_F_x_3, AC_R_F_x_4};
        const int fy[4] = {AC_R_F_y_1, AC_R_F_y_2, AC_R_F_y_3, AC_R_F_y_4};
        for (i = 0; i < 4; i++) {
            r[fx[i]] = k->x.F[i];
            r[fy[i]] = k->y.F[i];
        }
    }
}

/* A parameter set to NaN/inf: the first one, by declaration order (index). */
static int nonfinite_parameter(const AcData *d) {
    int i;
    for (i = 0; i < AC_NR; i++)
        if (AC_REAL_VARS[i].causality == AC_PARAMETER && !isfinite(d->r[i])) return i;
    return -1;
}

/* Build the controller from the parameter values (gains at initialisation); 0 if valid. */
static int build(AcInstance *c, char *why, size_t why_size) {
    AcParams p;
    int k = nonfinite_parameter(&c->d);
    if (k >= 0) {
        snprintf(why, why_size, "%s = %g: must be finite", AC_REAL_VARS[k].name, c->d.r[k]);
        return -1;
    }
    params_from_values(&c->d, &p);
    if (ac_init(&c->d.ctl, &p, why, why_size) != 0) return -1;
    write_outputs(c);
    return 0;
}

/* Before initialisation the outputs are the initial outputs for the current
 * parameters and inputs (when valid), like InitialUnknowns should be. */
static void refresh_initial_outputs(AcInstance *c) {
    char why[512];
    if (c->d.phase & (PH_INSTANTIATED | PH_INIT)) (void)build(c, why, sizeof why);
}

/* ---------------------------------------------------------------- common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    AcInstance *c = (AcInstance *)comp;
    size_t i;
    int j;
    if (!c) return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    if (nCategories == 0) {
        for (j = 0; j < N_CAT; j++) c->cat[j] = c->logging_on;
        return fmi2OK;
    }
    if (!categories) {
        ac_log(c, fmi2Error, "fmi2SetDebugLogging: categories = NULL");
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
            ac_log(c, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s'",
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
    AcInstance tmp, *c;
    int j;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    if (functions) tmp.cb = *functions;
    tmp.name = (char *)(instanceName ? instanceName : "AntiSwayControllerNative");
    if (!instanceName || !instanceName[0]) {
        ac_log(&tmp, fmi2Error, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        ac_log(&tmp, fmi2Error, "fmi2Instantiate: %s supports co-simulation only",
               AC_MODEL_IDENTIFIER);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, AC_GUID) != 0) {
        ac_log(&tmp, fmi2Error, "fmi2Instantiate: GUID %s does not match %s",
               fmuGUID ? fmuGUID : "(null)", AC_GUID);
        return NULL;
    }
    c = (AcInstance *)calloc(1, sizeof *c);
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
    c->d.magic = AC_MAGIC;
    c->d.n_real = AC_NR;
    c->d.n_int = AC_NI;
    c->d.n_bool = AC_NB;
    c->d.size = (unsigned int)sizeof(AcData);
    c->d.phase = PH_INSTANTIATED;
    set_start_values(&c->d);
    refresh_initial_outputs(c);
    ac_log(c, fmi2OK, "fmi2Instantiate: %s", instanceName);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp) {
    AcInstance *c = (AcInstance *)comp;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    AcInstance *c = (AcInstance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (bad_call(c, "fmi2SetupExperiment", PH_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        ac_log(c, fmi2Error, "fmi2SetupExperiment: startTime = %g must be finite", startTime);
        return fmi2Error;
    }
    c->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    AcInstance *c = (AcInstance *)comp;
    if (bad_call(c, "fmi2EnterInitializationMode", PH_INSTANTIATED)) return fmi2Error;
    c->d.phase = PH_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    AcInstance *c = (AcInstance *)comp;
    char why[512];
    if (bad_call(c, "fmi2ExitInitializationMode", PH_INIT)) return fmi2Error;
    if (build(c, why, sizeof why) != 0) {
        c->d.phase = PH_ERROR;
        c->d.valid = 0;
        ac_log(c, fmi2Error, "fmi2ExitInitializationMode: invalid parameter %s", why);
        return fmi2Error;
    }
    c->d.valid = 1;
    c->d.phase = PH_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    AcInstance *c = (AcInstance *)comp;
    if (bad_call(c, "fmi2Terminate", PH_STEP)) return fmi2Error;
    c->d.phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    AcInstance *c = (AcInstance *)comp;
    if (!c) return fmi2Error;
    c->d.phase = PH_INSTANTIATED;
    c->d.valid = 0;
    c->d.time = 0.0;
    memset(&c->d.ctl, 0, sizeof c->d.ctl);
    set_start_values(&c->d);
    refresh_initial_outputs(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------- get / set */
#define ANY_PHASE (PH_INSTANTIATED | PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR)

static int null_args(AcInstance *c, const char *fn, size_t nvr, const void *vr,
                     const void *value) {
    if (nvr > 0 && (!vr || !value)) {
        ac_log(c, fmi2Error, "%s: NULL value reference or value array", fn);
        return 1;
    }
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    AcInstance *c = (AcInstance *)comp;
    size_t i;
    if (bad_call(c, "fmi2GetReal", ANY_PHASE) || null_args(c, "fmi2GetReal", nvr, vr, value))
        return fmi2Error;
    if (nvr > 0) refresh_initial_outputs(c);
    for (i = 0; i < nvr; i++) {
        int k = ac_real_index(vr[i]);
        if (k < 0) {
            ac_log(c, fmi2Error, "fmi2GetReal: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        value[i] = c->d.r[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    AcInstance *c = (AcInstance *)comp;
    size_t i;
    if (bad_call(c, "fmi2GetBoolean", ANY_PHASE) ||
        null_args(c, "fmi2GetBoolean", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = ac_bool_index(vr[i]);
        if (k < 0) {
            ac_log(c, fmi2Error, "fmi2GetBoolean: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        value[i] = c->d.b[k];
    }
    return fmi2OK;
}


fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    AcInstance *c = (AcInstance *)comp;
    (void)value;
    if (bad_call(c, "fmi2GetString", ANY_PHASE)) return fmi2Error;
    if (nvr > 0) {
        ac_log(c, fmi2Error, "fmi2GetString: unknown value reference %u (no String variables)",
               vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

/* May a variable of this causality be set now? Logs and returns 0 if not. */
static int settable(AcInstance *c, const char *fn, const char *name, int causality) {
    if (causality == AC_OUTPUT || causality == AC_CALCULATED) {
        ac_log(c, fmi2Error, "%s: %s is %s and cannot be set", fn, name,
               causality == AC_OUTPUT ? "an output" : "a calculated parameter");
        return 0;
    }
    if (causality == AC_PARAMETER && !(c->d.phase & (PH_INSTANTIATED | PH_INIT))) {
        ac_log(c, fmi2Error, "%s: %s is a fixed parameter: it cannot be set after initialisation",
               fn, name);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    AcInstance *c = (AcInstance *)comp;
    size_t i;
    fmi2Status status = fmi2OK;
    if (bad_call(c, "fmi2SetReal", PH_INSTANTIATED | PH_INIT | PH_STEP) ||
        null_args(c, "fmi2SetReal", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = ac_real_index(vr[i]);
        if (k < 0) {
            ac_log(c, fmi2Error, "fmi2SetReal: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        if (!settable(c, "fmi2SetReal", AC_REAL_VARS[k].name, AC_REAL_VARS[k].causality)) {
            status = fmi2Error;
            continue;
        }
        c->d.r[k] = value[i];
    }
    return status;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    AcInstance *c = (AcInstance *)comp;
    size_t i;
    fmi2Status status = fmi2OK;
    if (bad_call(c, "fmi2SetBoolean", PH_INSTANTIATED | PH_INIT | PH_STEP) ||
        null_args(c, "fmi2SetBoolean", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = ac_bool_index(vr[i]);
        if (k < 0) {
            ac_log(c, fmi2Error, "fmi2SetBoolean: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        if (!settable(c, "fmi2SetBoolean", AC_BOOL_VARS[k].name, AC_BOOL_VARS[k].causality)) {
            status = fmi2Error;
            continue;
        }
        c->d.b[k] = value[i] ? fmi2True : fmi2False;
    }
    return status;
}


fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    AcInstance *c = (AcInstance *)comp;
    (void)value;
    if (bad_call(c, "fmi2SetString", ANY_PHASE)) return fmi2Error;
    if (nvr > 0) {
        ac_log(c, fmi2Error, "fmi2SetString: unknown value reference %u (no String variables)",
               vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    AcInstance *c = (AcInstance *)comp;
    size_t i;
    if (bad_call(c, "fmi2GetInteger", ANY_PHASE) ||
        null_args(c, "fmi2GetInteger", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = ac_int_index(vr[i]);
        if (k < 0) {
            ac_log(c, fmi2Error, "fmi2GetInteger: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        value[i] = c->d.i[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    AcInstance *c = (AcInstance *)comp;
    size_t i;
    fmi2Status status = fmi2OK;
    if (bad_call(c, "fmi2SetInteger", PH_INSTANTIATED | PH_INIT | PH_STEP) ||
        null_args(c, "fmi2SetInteger", nvr, vr, value))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int k = ac_int_index(vr[i]);
        if (k < 0) {
            ac_log(c, fmi2Error, "fmi2SetInteger: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        if (!settable(c, "fmi2SetInteger", AC_INT_VARS[k].name, AC_INT_VARS[k].causality)) {
            status = fmi2Error;
            continue;
        }
        c->d.i[k] = value[i];
    }
    return status;
}

/* ---------------------------------------------------------------- FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    AcInstance *c = (AcInstance *)comp;
    AcData *s;
    if (bad_call(c, "fmi2GetFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate) {
        ac_log(c, fmi2Error, "fmi2GetFMUstate: FMUstate = NULL");
        return fmi2Error;
    }
    s = (AcData *)*FMUstate;
    if (!s) {
        s = (AcData *)calloc(1, sizeof *s);
        if (!s) {
            ac_log(c, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    *s = c->d;
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

static fmi2Status restore(AcInstance *c, const AcData *s, const char *fn) {
    if (s->magic != AC_MAGIC || s->n_real != AC_NR || s->n_int != AC_NI || s->n_bool != AC_NB ||
        s->size != (unsigned int)sizeof(AcData)) {
        ac_log(c, fmi2Error, "%s: not a %s state", fn, AC_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    c->d = *s; /* the controller (coefficients included) is plain data */
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    AcInstance *c = (AcInstance *)comp;
    if (bad_call(c, "fmi2SetFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate) {
        ac_log(c, fmi2Error, "fmi2SetFMUstate: FMUstate = NULL");
        return fmi2Error;
    }
    return restore(c, (const AcData *)FMUstate, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    AcInstance *c = (AcInstance *)comp;
    if (!c) return fmi2Error;
    if (FMUstate && *FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    AcInstance *c = (AcInstance *)comp;
    (void)FMUstate;
    if (bad_call(c, "fmi2SerializedFMUstateSize", ANY_PHASE)) return fmi2Error;
    if (!size) return fmi2Error;
    *size = sizeof(AcData);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    AcInstance *c = (AcInstance *)comp;
    if (bad_call(c, "fmi2SerializeFMUstate", ANY_PHASE)) return fmi2Error;
    if (!FMUstate || !serializedState || size < sizeof(AcData)) {
        ac_log(c, fmi2Error, "fmi2SerializeFMUstate: bad arguments (size %zu, need %zu)", size,
               sizeof(AcData));
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(AcData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    AcInstance *c = (AcInstance *)comp;
    AcData tmp, *s;
    if (bad_call(c, "fmi2DeSerializeFMUstate", ANY_PHASE)) return fmi2Error;
    if (!serializedState || !FMUstate || size != sizeof(AcData)) {
        ac_log(c, fmi2Error, "fmi2DeSerializeFMUstate: bad arguments (size %zu, need %zu)", size,
               sizeof(AcData));
        return fmi2Error;
    }
    memcpy(&tmp, serializedState, sizeof tmp);
    if (tmp.magic != AC_MAGIC || tmp.n_real != AC_NR || tmp.n_int != AC_NI || tmp.n_bool != AC_NB ||
        tmp.size != (unsigned int)sizeof(AcData)) {
        ac_log(c, fmi2Error, "fmi2DeSerializeFMUstate: not a %s state", AC_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    s = (AcData *)*FMUstate;
    if (!s) {
        s = (AcData *)calloc(1, sizeof *s);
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
    ac_log((AcInstance *)comp, fmi2Error, "fmi2GetDirectionalDerivative: not provided");
    return fmi2Error;
}

/* ---------------------------------------------------------------- co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    ac_log((AcInstance *)comp, fmi2Error,
           "fmi2SetRealInputDerivatives: inputs are not interpolated (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    ac_log((AcInstance *)comp, fmi2Error,
           "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    AcInstance *c = (AcInstance *)comp;
    AcController next;
    AcMeas m;
    double h = communicationStepSize, hc, target[3], nd;
    const double *r;
    long n, k;
    int i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (bad_call(c, "fmi2DoStep", PH_STEP)) return fmi2Error;
    if (!(h > 0.0 && isfinite(h))) {
        ac_log(c, fmi2Error, "fmi2DoStep: communication step size h = %g must be finite and > 0",
               h);
        return fmi2Error;
    }
    if (!isfinite(currentCommunicationPoint)) {
        ac_log(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %g must be finite",
               currentCommunicationPoint);
        return fmi2Error;
    }
    r = c->d.r;
    for (i = 0; i < AC_NR; i++) {
        if (AC_REAL_VARS[i].causality != AC_INPUT || isfinite(r[i])) continue;
        ac_log(c, fmi2Discard,
               "fmi2DoStep at t = %.17g refused: input %s = %g must be finite (state unchanged)",
               currentCommunicationPoint, AC_REAL_VARS[i].name, r[i]);
        return fmi2Discard;
    }
    hc = c->d.ctl.h;
    nd = floor(h / hc + 0.5);
    if (!(nd >= 1.0 && nd < 1e9 && fabs(nd * hc - h) <= 1e-9 * h)) {
        ac_log(c, fmi2Discard,
               "fmi2DoStep at t = %.17g refused: step size h = %.17g must be a multiple of "
               "control_period = %.17g s (state unchanged)",
               currentCommunicationPoint, h, hc);
        return fmi2Discard;
    }
    n = (long)nd;
    target[0] = r[AC_R_x_n];
    target[1] = r[AC_R_y_n];
    target[2] = r[AC_R_z_n];
    m.x_t = r[AC_R_x_t];
    m.y_t = r[AC_R_y_t];
    m.vx_t = r[AC_R_vx_t];
    m.vy_t = r[AC_R_vy_t];
    m.alpha = r[AC_R_alpha];
    m.beta = r[AC_R_beta];
    m.dalpha = r[AC_R_dalpha];
    m.dbeta = r[AC_R_dbeta];
    m.z_load = r[AC_R_z_load];
    next = c->d.ctl;
    for (k = 0; k < n; k++) ac_step(&next, target, &m); /* inputs held over the step */
    c->d.ctl = next;
    c->d.time = currentCommunicationPoint + h;
    write_outputs(c);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    ac_log((AcInstance *)comp, fmi2Error, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    ac_log((AcInstance *)comp, fmi2Discard, "fmi2GetStatus: fmi2DoStep never returns fmi2Pending");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    AcInstance *c = (AcInstance *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = c->d.time;
        return fmi2OK;
    }
    ac_log(c, fmi2Discard, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    ac_log((AcInstance *)comp, fmi2Discard, "fmi2GetIntegerStatus: no integer status");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    AcInstance *c = (AcInstance *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False; /* the controller never asks to stop */
        return fmi2OK;
    }
    ac_log(c, fmi2Discard, "fmi2GetBooleanStatus: only fmi2Terminated is provided");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    ac_log((AcInstance *)comp, fmi2Discard, "fmi2GetStringStatus: no string status");
    return fmi2Discard;
}
