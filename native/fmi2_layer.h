/*
 * fmi2_layer.h -- the FMI 2.0 co-simulation layer shared by the native FMUs.
 *
 * Written for crane-cosim. fmi2_layer.c implements every fmi2* function once, for
 * any model; a model adds a small part of its own:
 *
 *   - the generated fmu_variables.h (native/generate.py, from the Python FMU's
 *     VARIABLES): model identifier, GUID, state magic number, the variable tables
 *     FMU_REAL_VARS / FMU_INT_VARS / FMU_BOOL_VARS with their index enums
 *     (FMU_R_<name>, FMU_I_<name>, FMU_B_<name>) and value-reference lookups; it
 *     includes the model's header, which defines FmuModelState;
 *   - a C file with the two functions declared at the end of this header
 *     (plant_fmu.c, controller_fmu.c).
 *
 * Everything fmi2GetFMUstate saves is one plain struct, FmuData (no pointers:
 * serialisable by memcpy), so the model's state FmuModelState must be plain data.
 */
#ifndef FMI2_LAYER_H
#define FMI2_LAYER_H

#include <stddef.h>

#include "fmi2Functions.h"

#include "fmu_variables.h"

/* The instance's phase (the FMI 2.0 CS state machine). */
enum {
    PH_INSTANTIATED = 1,
    PH_INIT = 2,
    PH_STEP = 4,
    PH_TERMINATED = 8,
    PH_ERROR = 16,
};

typedef struct {
    unsigned int magic;
    unsigned int n_real, n_int, n_bool, size;
    int phase;
    int valid; /* the model was built from valid parameters */
    double r[FMU_NR > 0 ? FMU_NR : 1];
    fmi2Integer i[FMU_NI > 0 ? FMU_NI : 1];
    fmi2Boolean b[FMU_NB > 0 ? FMU_NB : 1];
    FmuModelState model;
    double time; /* end of the last successful step [s] */
} FmuData;

/* ---- implemented by the model -------------------------------------------------- */

/* Build the model from the parameter values in d: check them, set up the model,
 * reset its state and write the outputs (and calculated parameters) into d.
 * Returns 0, or -1 with "NAME = value: reason" in why. */
int fmu_model_build(FmuData *d, char *why, size_t why_size);

/* Advance the model of a built d by the communication step h [s] (> 0, finite; all
 * Real inputs finite) with the inputs held, and write the outputs. Returns 0, or
 * -1 with the reason in why and d unchanged (the step is then refused with
 * fmi2Discard). */
int fmu_model_step(FmuData *d, double h, char *why, size_t why_size);

#endif
