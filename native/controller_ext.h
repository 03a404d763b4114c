/*
 * controller_ext.h -- the controller options beyond the paper, in C99, around the
 * paper's controller of controller_core.c.
 *
 * Written for crane-cosim. The same algorithm as crane_components/axis_control.py,
 * shapers.py and lqr.py (GainSchedule, _CubicTable) and controller.py (keep_in,
 * hoist_lag_ff, L_scale): the input shapers ZV, ZVD, EI on the position reference
 * (fractional delays), the schedule of the shaper or notch, the LQR gains and the
 * reference model's swing rows on the measured rope length (a not-a-knot cubic
 * spline in log L of the designs on 16 rope lengths, redesigned once L moved by more
 * than L_SCHEDULE_TOL), the rope length of the fixed design (design_L), the keep-in
 * box of the target and the hoist's lag feed-forward. Without any of them AcxController
 * is the paper's AcController and acx_step is ac_step (the same doubles).
 */
#ifndef CONTROLLER_EXT_H
#define CONTROLLER_EXT_H

#include <stddef.h>

#include "controller_core.h"

#define ACX_HISTORY_MAX 4096 /* shaper history [samples]: 4 s at 1 ms (ZVD at L = 1 m: 2 s) */
#define ACX_GRID 16          /* rope lengths of the schedule (ControllerConfig.schedule_points) */
#define ACX_L_SCHEDULE_TOL 1e-9 /* [m], crane_components.axis_control.L_SCHEDULE_TOL */

enum { ACX_NOTCH = 0, ACX_NONE = 1, ACX_ZV = 2, ACX_ZVD = 3, ACX_EI = 4 };

/* The options beyond the paper, as the Python FMU's parameters. */
typedef struct {
    int shaper;      /* ACX_NOTCH (paper) .. ACX_EI */
    int schedule_L;  /* schedule on the input L */
    double design_L; /* rope length of the fixed design [m]; 0: L0 */
    double ei_vtol, L_scale;
    int keep_in; /* clamp the target into the box, invert the hoist lag */
    double wall_margin, top_margin, x_size, y_size, z_size, load_radius, load_height;
} AcxOptions;

/* Input shaper on the sampled position reference (shapers.PositionShaper). */
typedef struct {
    int n;            /* history length */
    double max_delay; /* longest impulse time accepted [s] */
    int ntaps;        /* impulses after the first */
    double ta[2], tf[2];
    long tn[2];
    double buf[ACX_HISTORY_MAX];
    int head;
    double output;
} AcxShaper;

/* One horizontal axis's extension state (the rest is the paper's AcAxis). */
typedef struct {
    int kind, shaped, snotch; /* kind: ACX_*; shaped: a PositionShaper; snotch: scheduled notch */
    double D_m, g, vtol, h;
    AcxShaper sh;
    double q, r, u_prev, ps, damping; /* scheduled notch (shapers.ScheduledNotch) and its output */
    /* the schedule: grid x = log L, per interval the cubic of each quantity, highest power
     * first; quantities 0-3 the gains, 4-11 the swing rows */
    int ngrid;
    double lo, hi, x[ACX_GRID], c[ACX_GRID - 1][12][4];
    double L_last, w, zeta, gains[4], model[8];
} AcxAxis;

typedef struct {
    AcController base; /* the paper's controller: trapezoids, notch, gains, reference model */
    int ext;           /* 0: none of the options (acx_step is ac_step) */
    AcxAxis x, y;
    int scheduled, keep_in;
    double box[6], L_lo, L_hi, L_scale, L_schedule, T_z;
} AcxController;

/* Check and build (the paper's part by ac_init). Returns 0, or -1 with
 * "NAME = value: reason" in why. */
int acx_init(AcxController *c, const AcParams *p, const AcxOptions *o, char *why, size_t n);

/* Forget the measurement: the next acx_step starts the reference at it. */
void acx_reset(AcxController *c);

/* One tick with the target (x, y, z), the measurement and the rope length L [m]
 * (used with schedule_L); writes c->base.u. Inputs must be finite. */
void acx_step(AcxController *c, const double target[3], const AcMeas *m, double L);

#endif
