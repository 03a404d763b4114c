/*
 * ccore_api.c -- a flat C interface to the plant and controller cores for Python.
 *
 * Written for crane-cosim. crane_components/ccore.py compiles this file with
 * crane_model.c and controller_core.c into one shared library (no FMI layer) and
 * calls it through ctypes. Every object lives in a buffer Python allocates (size
 * from ccp_size / ccc_size, plain data, saved and restored by copying bytes).
 *
 * The step-size dependent coefficients of the plant and the design of the
 * controller (LQR gains, notch, exact ZOH of the reference model) are computed by
 * the Python cores, the reference implementation, and copied in here: the C code
 * performs the per-step arithmetic only, with the same operations in the same
 * order, so both give the same doubles.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "controller_core.h"
#include "crane_model.h"

/* Fill a struct's fields from a flat array in the order of a field list (k counts). */
#define FROM_ARRAY_P(name) q.name = p[k++];
#define FROM_ARRAY_R(name) p.name = r[k++];
#define AXIS_FROM_ARRAY(name) ax->name = v[k++];
#define ZOH_FROM_ARRAY(name, row, col) ax->name = v[k++];
#define MEAS_FROM_ARRAY(name) m.name = in[k++];
#define MEAS_FROM_OUTPUTS(name) in[k++] = o->name;

/* ------------------------------------------------------------------ plant */
typedef struct {
    CmModel mdl;
    CmState st;
    CmOutputs out; /* the outputs of st, refreshed after every change of st */
} CcPlant;

size_t ccp_size(void) { return sizeof(CcPlant); }

/* Byte offsets of the state (10 doubles, CmState order) and of the outputs
 * (12 doubles, CmOutputs order) inside a CcPlant. */
void ccp_offsets(size_t *state, size_t *outputs) {
    *state = offsetof(CcPlant, st);
    *outputs = offsetof(CcPlant, out);
}

/* p: K_x K_y T_x T_y K_z T_z D_x D_y L0 L_min g m load_radius load_height x0 y0 z0
 * max_substep (checked by the caller). */
void ccp_init(CcPlant *c, const double *p, int linear) {
    CmParams q;
    int k = 0;
    CM_REAL_PARAMS(FROM_ARRAY_P)
    q.linear = linear ? 1 : 0;
    cm_init(&c->mdl, &q);
    cm_reset(&c->mdl, &c->st);
    cm_outputs(&c->mdl, &c->st, &c->out);
}

/* Recompute the outputs after the state was written from Python. */
void ccp_refresh(CcPlant *c) { cm_outputs(&c->mdl, &c->st, &c->out); }

/* Coefficients of the step size h: linear, the 12 ZOH coefficients per axis. */
void ccp_set_linear(CcPlant *c, double h, const double *cx, const double *cy) {
    memcpy(c->mdl.coef.cx, cx, sizeof c->mdl.coef.cx);
    memcpy(c->mdl.coef.cy, cy, sizeof c->mdl.coef.cy);
    c->mdl.coef.h = h;
}

/* Nonlinear: n RK4 sub-steps of s, per axis exp(-s/2T), exp(-s/T), -T expm1(-s/T). */
void ccp_set_nonlinear(CcPlant *c, double h, long n, double s, const double *ex,
                       const double *ey) {
    memcpy(c->mdl.coef.ex, ex, sizeof c->mdl.coef.ex);
    memcpy(c->mdl.coef.ey, ey, sizeof c->mdl.coef.ey);
    c->mdl.coef.n = n;
    c->mdl.coef.s = s;
    c->mdl.coef.h = h;
}

/* One step with the voltages held. Returns 0; 1, 2, 3 if u_x, u_y, u_z is not
 * finite; 4 if h is not the step size of the coefficients set (state unchanged). */
int ccp_step(CcPlant *c, double h, double u_x, double u_y, double u_z) {
    if (!isfinite(u_x)) return 1;
    if (!isfinite(u_y)) return 2;
    if (!isfinite(u_z)) return 3;
    if (!(h == c->mdl.coef.h)) return 4;
    if (cm_step(&c->mdl, &c->st, h, u_x, u_y, u_z) != 0) return 4;
    cm_outputs(&c->mdl, &c->st, &c->out);
    return 0;
}

/* ------------------------------------------------------------------ controller */
typedef struct {
    AcController ctl;
    double out[8]; /* u_x u_y u_z, then the reference x_r y_r z_r vx_r vy_r */
} CcController;

size_t ccc_size(void) { return sizeof(CcController); }

size_t ccc_out_offset(void) { return offsetof(CcController, out); }

/* r: K_x K_y T_x T_y K_z T_z D_x D_y L0 g m Q1 Q2 Q3 Q4 R v_max_x v_max_y v_max_z a_max
 * a_max_z u_max h. Returns 0, or -1 with "NAME = value: reason" in why. */
int ccc_init(CcController *c, const double *r, int mode, int notch, char *why, size_t n) {
    AcParams p;
    int i, k = 0;
    AC_PLANT_PARAMS(FROM_ARRAY_R)
    for (i = 0; i < 4; i++) p.Q[i] = r[k++];
    p.R = r[k++];
    AC_LIMITS(FROM_ARRAY_R)
    p.h = r[k++];
    p.mode = mode;
    p.notch = notch;
    memset(c->out, 0, sizeof c->out);
    return ac_init(&c->ctl, &p, why, n);
}

/* The design of one axis (0 x, 1 y) from the reference implementation, v: F1..F4,
 * notch b0 b1 b2 a1 a2, ZOH a01 b0 a11 b1 a21 a22 a23 b2 a31 a32 a33 b3. */
void ccc_set_axis(CcController *c, int which, const double *v) {
    AcAxis *ax = which ? &c->ctl.y : &c->ctl.x;
    int k = 4; /* after F */
    memcpy(ax->F, v, sizeof ax->F);
    AC_NOTCH(AXIS_FROM_ARRAY)
    AC_ZOH(ZOH_FROM_ARRAY)
}

void ccc_set_hoist(CcController *c, double z_gain, double kz_inv, double umax) {
    c->ctl.z_gain = z_gain;
    c->ctl.kz_inv = kz_inv;
    c->ctl.umax = umax;
}

static void publish(CcController *c) {
    memcpy(c->out, c->ctl.u, 3 * sizeof(double));
    ac_reference(&c->ctl, c->out + 3);
}

void ccc_reset(CcController *c) {
    ac_reset(&c->ctl);
    publish(c);
}

/* One tick. in: target x y z, then x_t y_t vx_t vy_t alpha beta dalpha dbeta z_load.
 * Returns 0 and writes out, or 1 + the index of the first input that is not finite
 * (nothing changed). */
int ccc_step(CcController *c, const double *in) {
    AcMeas m;
    int i, k = 3; /* k: the measurement follows the target */
    for (i = 0; i < 12; i++)
        if (!isfinite(in[i])) return i + 1;
    AC_MEAS(MEAS_FROM_ARRAY)
    ac_step(&c->ctl, in, &m);
    publish(c);
    return 0;
}

/* 1 when the three trapezoidal references rest at their targets. */
int ccc_profile_done(const CcController *c) {
    return c->ctl.x.traj.done && c->ctl.y.traj.done && c->ctl.z.done;
}

/* ------------------------------------------------------------------ the 1 ms pair */
/* n ticks of plant and controller as a Jacobi master steps them: at each tick the
 * plant steps with the voltages u held, then the controller steps on the target and
 * the plant outputs published before that tick, and u becomes its new voltages. The
 * same calls as n rounds of ccp_step and ccc_step, so the same doubles.
 * in: 12 doubles, the target x y z on entry; the rest is the controller's input of
 * the last tick (ccc_step's order). Returns the number of whole ticks done (n), or
 * at the first failure the tick it failed in, with *why the plant's code (1 to 4,
 * nothing stepped in that tick) or 16 + the controller's (the plant had stepped). */
long ccpair_run(CcPlant *p, CcController *c, double h, double *in, double *u, long n,
                int *why) {
    long i;
    int rc;
    *why = 0;
    for (i = 0; i < n; i++) {
        const CmOutputs *o = &p->out;
        int k = 3; /* the measurement, after the target: the outputs before this tick's step */
        AC_MEAS(MEAS_FROM_OUTPUTS)
        rc = ccp_step(p, h, u[0], u[1], u[2]);
        if (rc) {
            *why = rc;
            return i;
        }
        rc = ccc_step(c, in);
        if (rc) {
            *why = 16 + rc;
            return i;
        }
        memcpy(u, c->out, 3 * sizeof(double));
    }
    return n;
}
