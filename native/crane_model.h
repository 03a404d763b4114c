/*
 * crane_model.h -- the crane plant of docs/model/plant.md in plain C99.
 *
 * The physics of CranePlantNative.fmu, independent of FMI: the linear model
 * (eq. (12) per axis with the constant rope length L0, exact zero-order hold)
 * and the nonlinear model (spherical pendulum with moving suspension point and
 * varying rope length, classical RK4 sub-steps), both with the closed-form
 * trolley and hoist servos. A C transcription of crane_components/plant.py;
 * SI units throughout.
 */
#ifndef CRANE_MODEL_H
#define CRANE_MODEL_H

#include <stddef.h>

/* Field lists: X(name) once per field, in declaration order. The names are also
 * the FMU's variable names (FMU_R_<name> of the generated fmu_variables.h), and the
 * order is that of the flat arrays of ccore_api.c (crane_components/ccore.py). */
#define CM_REAL_PARAMS(X)                                                               \
    X(K_x) X(K_y) X(T_x) X(T_y) X(K_z) X(T_z) X(D_x) X(D_y) X(L0) X(L_min) X(g) X(m)  \
    X(load_radius) X(load_height) X(x0) X(y0) X(z0) X(max_substep)
#define CM_OUTPUTS(X)                                                                   \
    X(x_t) X(y_t) X(vx_t) X(vy_t) X(alpha) X(beta) X(dalpha) X(dbeta) X(L) X(x_load)  \
    X(y_load) X(z_load)
#define CM_DOUBLE_FIELD(name) double name;

/* Parameters (CraneParameters fields, plus max_substep and linear). */
typedef struct {
    CM_REAL_PARAMS(CM_DOUBLE_FIELD)
    int linear;
} CmParams;

/* The continuous state: trolley X, swing alpha, trolley Y, swing beta, hoist. */
typedef struct {
    double x, vx, al, dal;
    double y, vy, be, dbe;
    double L, vz;
} CmState;

typedef struct {
    CM_OUTPUTS(CM_DOUBLE_FIELD)
} CmOutputs;

/* Coefficients that depend on the step size h only (recomputed when h changes). */
typedef struct {
    double h;            /* step size they belong to; NaN = none */
    double cx[12], cy[12]; /* linear: a b c d e f g k G0 G1 G2 G3 of each axis */
    long n;              /* nonlinear: number of RK4 sub-steps */
    double s;            /* nonlinear: sub-step h / n */
    double ex[3], ey[3]; /* nonlinear: exp(-s/2T), exp(-s/T), -T expm1(-s/T) */
} CmCoef;

typedef struct {
    CmParams p;
    double H;     /* suspension height z0 + load_height/2 + L0 */
    double L_max; /* H - load_height/2: the load's bottom face on the floor */
    CmCoef coef;
} CmModel;

/* Check the parameters like CraneParameters / CranePlant do. Returns NULL if
 * valid, else the name of the first bad parameter, with the reason in why. */
const char *cm_check_params(const CmParams *p, char *why, size_t why_size);

/* Set up the model (parameters must be valid); clears the coefficient cache. */
void cm_init(CmModel *mdl, const CmParams *p);

/* The state at reset: trolley above the start, L = L0, everything at rest. */
void cm_reset(const CmModel *mdl, CmState *s);

/* Advance by h [s] (> 0, finite) with the voltages held; returns 0, or -1 if
 * the coefficients cannot be computed (the state is then unchanged). */
int cm_step(CmModel *mdl, CmState *s, double h, double u_x, double u_y, double u_z);

void cm_outputs(const CmModel *mdl, const CmState *s, CmOutputs *o);

/* Matrix exponential of the n x n row-major matrix A (n <= 8): scaling and
 * squaring with the diagonal [13/13] Pade approximant. Returns 0, or -1 for a
 * non-finite input or a singular denominator. */
int cm_expm(int n, const double *A, double *E);

#endif
