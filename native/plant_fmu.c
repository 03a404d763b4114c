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

static void params_from_values(const FmuData *d, CmParams *p) {
    p->K_x = d->r[FMU_R_K_x];
    p->K_y = d->r[FMU_R_K_y];
    p->T_x = d->r[FMU_R_T_x];
    p->T_y = d->r[FMU_R_T_y];
    p->K_z = d->r[FMU_R_K_z];
    p->T_z = d->r[FMU_R_T_z];
    p->D_x = d->r[FMU_R_D_x];
    p->D_y = d->r[FMU_R_D_y];
    p->L0 = d->r[FMU_R_L0];
    p->L_min = d->r[FMU_R_L_min];
    p->g = d->r[FMU_R_g];
    p->m = d->r[FMU_R_m];
    p->load_radius = d->r[FMU_R_load_radius];
    p->load_height = d->r[FMU_R_load_height];
    p->x0 = d->r[FMU_R_x0];
    p->y0 = d->r[FMU_R_y0];
    p->z0 = d->r[FMU_R_z0];
    p->max_substep = d->r[FMU_R_max_substep];
    p->linear = d->b[FMU_B_linear] ? 1 : 0;
}

static void write_outputs(FmuData *d) {
    CmOutputs o;
    double *r = d->r;
    cm_outputs(&d->model.mdl, &d->model.st, &o);
    r[FMU_R_x_t] = o.x_t;
    r[FMU_R_y_t] = o.y_t;
    r[FMU_R_vx_t] = o.vx_t;
    r[FMU_R_vy_t] = o.vy_t;
    r[FMU_R_alpha] = o.alpha;
    r[FMU_R_beta] = o.beta;
    r[FMU_R_dalpha] = o.dalpha;
    r[FMU_R_dbeta] = o.dbeta;
    r[FMU_R_L] = o.L;
    r[FMU_R_x_load] = o.x_load;
    r[FMU_R_y_load] = o.y_load;
    r[FMU_R_z_load] = o.z_load;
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
