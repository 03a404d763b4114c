/*
 * controller_fmu.c -- the model part of AntiSwayControllerNative.fmu.
 *
 * Written for crane-cosim. The FMI 2.0 functions are the shared fmi2_layer.c;
 * this file connects them to the controller of controller_core.c: the parameters
 * from the variable values (generated fmu_variables.h, from
 * fmus/anti_sway_controller.py AntiSwayController.VARIABLES), the LQR gains as
 * calculated parameters, a communication step of n whole control periods (the
 * controller ticks n times with the inputs held), the outputs. The options beyond the
 * paper (shaper, schedule_L, design_L, ei_vtol, L_scale, keep_in and its sizes) go to
 * controller_ext.c; without them it is the paper's controller_core.c.
 */
#include <math.h>
#include <stdio.h>

#include "fmi2_layer.h"

#define FROM_VALUE(name) p->name = r[FMU_R_##name];
#define MEAS_FROM_VALUE(name) m.name = r[FMU_R_##name];

static void params_from_values(const FmuData *d, AcParams *p) {
    static const int q[4] = {FMU_R_Q_1, FMU_R_Q_2, FMU_R_Q_3, FMU_R_Q_4};
    const double *r = d->r;
    int i;
    AC_PLANT_PARAMS(FROM_VALUE)
    for (i = 0; i < 4; i++) p->Q[i] = r[q[i]];
    p->R = r[FMU_R_R];
    p->mode = d->i[FMU_I_mode];
    AC_LIMITS(FROM_VALUE)
    p->notch = d->b[FMU_B_notch] ? 1 : 0;
    p->h = r[FMU_R_control_period];
}

static void options_from_values(const FmuData *d, AcxOptions *o) {
    const double *r = d->r;
    o->shaper = d->i[FMU_I_shaper];
    o->schedule_L = d->b[FMU_B_schedule_L] ? 1 : 0;
    o->design_L = r[FMU_R_design_L];
    o->ei_vtol = r[FMU_R_ei_vtol];
    o->L_scale = r[FMU_R_L_scale];
    o->keep_in = d->b[FMU_B_keep_in] ? 1 : 0;
    o->wall_margin = r[FMU_R_wall_margin];
    o->top_margin = r[FMU_R_top_margin];
    o->x_size = r[FMU_R_x_size];
    o->y_size = r[FMU_R_y_size];
    o->z_size = r[FMU_R_z_size];
    o->load_radius = r[FMU_R_load_radius];
    o->load_height = r[FMU_R_load_height];
}

/* Outputs and calculated parameters from the controller. Before the first tick the
 * reference rests at the measurement (x_t, y_t, z_load), as in the Python adapter. */
static void write_outputs(FmuData *d) {
    static const int fx[4] = {FMU_R_F_x_1, FMU_R_F_x_2, FMU_R_F_x_3, FMU_R_F_x_4};
    static const int fy[4] = {FMU_R_F_y_1, FMU_R_F_y_2, FMU_R_F_y_3, FMU_R_F_y_4};
    double *r = d->r, ref[5];
    const AcController *k = &d->model.ctl.base;
    int i;
    r[FMU_R_u_x] = k->u[0];
    r[FMU_R_u_y] = k->u[1];
    r[FMU_R_u_z] = k->u[2];
    if (k->ticks == 0) {
        ref[0] = r[FMU_R_x_t];
        ref[1] = r[FMU_R_y_t];
        ref[2] = r[FMU_R_z_load];
        ref[3] = 0.0;
        ref[4] = 0.0;
    } else {
        ac_reference(k, ref);
    }
    r[FMU_R_x_r] = ref[0];
    r[FMU_R_y_r] = ref[1];
    r[FMU_R_z_r] = ref[2];
    r[FMU_R_vx_r] = ref[3];
    r[FMU_R_vy_r] = ref[4];
    for (i = 0; i < 4; i++) {
        r[fx[i]] = k->x.F[i];
        r[fy[i]] = k->y.F[i];
    }
}

/* A parameter set to NaN/inf: the first one, by declaration order (index). */
static int nonfinite_parameter(const FmuData *d) {
    int i;
    for (i = 0; i < FMU_NR; i++)
        if (FMU_REAL_VARS[i].causality == FMU_PARAMETER && !isfinite(d->r[i])) return i;
    return -1;
}

int fmu_model_build(FmuData *d, char *why, size_t why_size) {
    AcParams p;
    AcxOptions o;
    int k = nonfinite_parameter(d);
    if (k >= 0) {
        snprintf(why, why_size, "%s = %g: must be finite", FMU_REAL_VARS[k].name, d->r[k]);
        return -1;
    }
    params_from_values(d, &p);
    options_from_values(d, &o);
    if (acx_init(&d->model.ctl, &p, &o, why, why_size) != 0) return -1;
    write_outputs(d);
    return 0;
}

int fmu_model_step(FmuData *d, double h, char *why, size_t why_size) {
    const double *r = d->r;
    double hc = d->model.ctl.base.h, nd = floor(h / hc + 0.5), target[3];
    AcMeas m;
    long n, k;
    if (!(nd >= 1.0 && nd < 1e9 && fabs(nd * hc - h) <= 1e-9 * h)) {
        snprintf(why, why_size,
                 "step size h = %.17g must be a multiple of control_period = %.17g s (state"
                 " unchanged)",
                 h, hc);
        return -1;
    }
    n = (long)nd;
    target[0] = r[FMU_R_x_n];
    target[1] = r[FMU_R_y_n];
    target[2] = r[FMU_R_z_n];
    AC_MEAS(MEAS_FROM_VALUE)
    /* inputs held over the step (in place: a tick cannot fail) */
    for (k = 0; k < n; k++) acx_step(&d->model.ctl, target, &m, r[FMU_R_L]);
    write_outputs(d);
    return 0;
}
