/*
 * plant_fmu.c -- the model part of CranePlantNative.fmu.
 *
 * Written for crane-cosim. The FMI 2.0 functions are the shared fmi2_layer.c;
 * this file connects them to the physics of crane_model.c: the parameters from
 * the variable values (generated fmu_variables.h, from fmus/crane_plant.py
 * CranePlant.VARIABLES), one step with the voltages u_x, u_y, u_z held, the outputs.
 */
#include <stdio.h>

#include "fmi2_layer.h"

#define FROM_VALUE(name) p->name = d->r[FMU_R_##name];
#define TO_VALUE(name) r[FMU_R_##name] = o.name;

static void params_from_values(const FmuData *d, CmParams *p) {
    CM_REAL_PARAMS(FROM_VALUE)
    p->linear = d->b[FMU_B_linear] ? 1 : 0;
}

static void write_outputs(FmuData *d) {
    CmOutputs o;
    double *r = d->r;
    cm_outputs(&d->model.mdl, &d->model.st, &o);
    CM_OUTPUTS(TO_VALUE)
}

int fmu_model_build(FmuData *d, char *why, size_t why_size) {
    CmParams p;
    params_from_values(d, &p);
    if (cm_check_params(&p, why, why_size)) return -1;
    cm_init(&d->model.mdl, &p);
    cm_reset(&d->model.mdl, &d->model.st);
    write_outputs(d);
    return 0;
}

int fmu_model_step(FmuData *d, double h, char *why, size_t why_size) {
    CmState next = d->model.st;
    if (cm_step(&d->model.mdl, &next, h, d->r[FMU_R_u_x], d->r[FMU_R_u_y], d->r[FMU_R_u_z]) != 0) {
        snprintf(why, why_size,
                 "step size h = %g cannot be handled (coefficients not finite or too many"
                 " sub-steps)",
                 h);
        return -1;
    }
    d->model.st = next;
    write_outputs(d);
    return 0;
}
