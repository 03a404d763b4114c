/*
 * controller_core.h -- the 2-DOF anti-sway controller of paper section 4 in C99.
 *
 * Written for crane-cosim. The same algorithm as crane_components/controller.py
 * (docs/model/controller.md): per horizontal axis a trapezoidal reference, the
 * pre-warped Tustin notch filter eq. (11), the LQR feedback eqs. (13)-(14) around
 * the exact-ZOH reference model eq. (12); the hoist Z a proportional servo with
 * velocity feed-forward; every output clipped to +-u_max. The LQR gains are
 * computed here at initialisation (ac_lqr: Newton-Kleinman on the continuous
 * algebraic Riccati equation, docs/native.md).
 */
#ifndef CONTROLLER_CORE_H
#define CONTROLLER_CORE_H

#include <stddef.h>

/* Field lists: X(name) once per field, in declaration order. The names are also
 * the FMU's variable names (FMU_R_<name> of the generated fmu_variables.h), and the
 * order is that of the flat arrays of ccore_api.c (crane_components/ccore.py). */
#define AC_PLANT_PARAMS(X) \
    X(K_x) X(K_y) X(T_x) X(T_y) X(K_z) X(T_z) X(D_x) X(D_y) X(L0) X(g) X(m)
#define AC_LIMITS(X) X(v_max_x) X(v_max_y) X(v_max_z) X(a_max) X(a_max_z) X(u_max)
#define AC_MEAS(X) X(x_t) X(y_t) X(vx_t) X(vy_t) X(alpha) X(beta) X(dalpha) X(dbeta) X(z_load)
/* An axis's notch coefficients (a0 = 1), and its exact-ZOH reference model:
 * X(name, row, column) of the entry in expm([[A h, B h], [0, 0]]) (5 x 5). */
#define AC_NOTCH(X) X(nb0) X(nb1) X(nb2) X(na1) X(na2)
#define AC_ZOH(X)                                                                         \
    X(a01, 0, 1) X(b0, 0, 4) X(a11, 1, 1) X(b1, 1, 4) X(a21, 2, 1) X(a22, 2, 2) X(a23, 2, 3) \
    X(b2, 2, 4) X(a31, 3, 1) X(a32, 3, 2) X(a33, 3, 3) X(b3, 3, 4)
#define AC_DOUBLE_FIELD(name) double name;
#define AC_ZOH_FIELD(name, row, col) double name;

/* Parameters (SI), as the Python FMU's parameters. */
typedef struct {
    AC_PLANT_PARAMS(AC_DOUBLE_FIELD)
    double Q[4], R;
    int mode; /* 0 feed-forward, 1 2-DOF */
    AC_LIMITS(AC_DOUBLE_FIELD)
    int notch;
    double h; /* control period [s] */
} AcParams;

/* Trapezoidal reference of one axis: the plan (a function of p0, v0, target)
 * and the tick count inside it. Plain data. */
typedef struct {
    double v_max, a_max, h;
    double p0, v0, target;
    double s, w0, wp, a1, d1, T1, T2, T3;
    long n;
    int done;
    double pos, command;
} AcTrap;

/* One horizontal axis: trapezoid -> notch -> (LQR) and the reference model. */
typedef struct {
    double K;
    AcTrap traj;
    AC_NOTCH(AC_DOUBLE_FIELD)       /* notch coefficients, a0 = 1 */
    double z1, z2;                  /* notch state (direct form II transposed) */
    int use_notch, feedback;
    double F[4];                           /* LQR gain */
    AC_ZOH(AC_ZOH_FIELD)                   /* exact ZOH */
    double pr, vr, thr, omr;               /* reference state */
    double omega_n, zeta;
} AcAxis;

/* The whole controller (plain data, no pointers: saved by memcpy). */
typedef struct {
    AcAxis x, y;
    AcTrap z;
    double z_gain, kz_inv, umax, h;
    int initialised;
    long ticks;
    double u[3]; /* last output voltages */
    /* diagnostics of the Riccati solution, per axis */
    int lqr_iterations[2];
    double lqr_residual[2];
} AcController;

/* Measurement of one tick (controller inputs). */
typedef struct {
    AC_MEAS(AC_DOUBLE_FIELD)
} AcMeas;

/* Continuous-time (A, B) of one axis (row-major 4 x 4, 4), as
 * crane_components/model.py axis_matrices. */
void ac_axis_matrices(double K, double T, double L, double g, double D, double m, double A[16],
                      double B[4]);

/* LQR gain F (u = -F x) of (A, B) with Q = diag(q), R = r: the stabilising
 * solution P of A'P + PA - P B r^-1 B'P + Q = 0, F = r^-1 B'P. Returns 0, or -1
 * (with the reason in why) if no stabilising solution was found. iterations and
 * residual (relative Riccati residual) may be NULL. */
int ac_lqr(const double A[16], const double B[4], const double q[4], double r, double F[4],
           int *iterations, double *residual, char *why, size_t why_size);

/* Check the parameters and build the controller (gains, notch, ZOH, reset).
 * Returns 0, or -1 with "NAME = value: reason" in why. */
int ac_init(AcController *c, const AcParams *p, char *why, size_t why_size);

/* Forget the measurement: the next ac_step starts the reference at it. */
void ac_reset(AcController *c);

/* One tick with the target (x, y, z) and the measurement; writes c->u. Inputs
 * must be finite (checked by the caller). */
void ac_step(AcController *c, const double target[3], const AcMeas *m);

/* Reference outputs (x_r, y_r, z_r, vx_r, vy_r). */
void ac_reference(const AcController *c, double ref[5]);

/* Helpers exposed for the tests' sake (also used internally). */
int ac_hurwitz4(const double M[16], double margin);    /* Re(eig(M)) < -margin */
int ac_schur4(const double M[16]);                     /* |eig(M)| < 1 */

/* Pieces reused by controller_ext.c (the options beyond the paper), as in ac_step. */
int ac_check_params(const AcParams *p, char *why, size_t n);
int ac_axis_init(AcAxis *ax, const AcParams *p, int which, char *why, size_t n); /* at p->L0 */
void ac_axis_reset(AcAxis *ax, double p);
void ac_trap_reset(AcTrap *t, double position);
void ac_trap_set_target(AcTrap *t, double target);
double ac_trap_step(AcTrap *t);
double ac_trap_velocity(const AcTrap *t);
double ac_notch_step(AcAxis *ax, double u_ref);
/* feedback (F NULL: none), clip, reference model with the swing rows model[8] */
double ac_axis_close(AcAxis *ax, double u_ff, double p, double v, double th, double om,
                     double umax, const double *F, const double model[8]);
double ac_clip(double u, double umax);

#endif
