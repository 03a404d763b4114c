/*
 * controller_core.c -- the 2-DOF anti-sway controller (paper section 4) in C99.
 *
 * Written for crane-cosim. Term-by-term the algorithm of
 * crane_components/controller.py (docs/model/controller.md); the C expressions
 * keep the Python operation order, so with the same coefficients the results are
 * the same doubles. Computed here at initialisation (no Python, no LAPACK):
 *   - the LQR gains: Newton-Kleinman iterations on the continuous algebraic
 *     Riccati equation, started from Bass' stabilising gain, each Lyapunov
 *     equation solved as a 16 x 16 Kronecker system with partial pivoting;
 *   - the notch coefficients: the pre-warped bilinear transform in closed form;
 *   - the exact zero-order hold of the reference model: cm_expm (crane_model.c).
 */
#include "controller_core.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "crane_model.h" /* cm_expm */

#define STABILITY_MARGIN 1e-6 /* [1/s], as crane_components.controller */
#define AC_PI 3.14159265358979323846
#define NK_MAXIT 80
#define NK_TOL 1e-12 /* relative change of P that counts as converged */

/* ------------------------------------------------------------ linear algebra */
static void mat4_mul(const double *A, const double *B, double *C) {
    int i, j, k;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            double s = 0.0;
            for (k = 0; k < 4; k++) s += A[4 * i + k] * B[4 * k + j];
            C[4 * i + j] = s;
        }
}

static double frob(int n, const double *A) {
    double s = 0.0;
    int i;
    for (i = 0; i < n; i++) s += A[i] * A[i];
    return sqrt(s);
}

/* Solve M x = b (n x n row-major, n <= 16) by Gaussian elimination with partial
 * pivoting; M and b are overwritten, x returned in b. -1 if (numerically) singular. */
static int solve(int n, double *M, double *b) {
    int i, j, k;
    double scale = 0.0;
    for (i = 0; i < n * n; i++)
        if (fabs(M[i]) > scale) scale = fabs(M[i]);
    if (!(scale > 0.0) || !isfinite(scale)) return -1;
    for (k = 0; k < n; k++) {
        int piv = k;
        double best = fabs(M[n * k + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(M[n * i + k]) > best) {
                best = fabs(M[n * i + k]);
                piv = i;
            }
        if (!(best > 1e-14 * scale)) return -1;
        if (piv != k) {
            for (j = 0; j < n; j++) {
                double t = M[n * k + j];
                M[n * k + j] = M[n * piv + j];
                M[n * piv + j] = t;
            }
            {
                double t = b[k];
                b[k] = b[piv];
                b[piv] = t;
            }
        }
        for (i = k + 1; i < n; i++) {
            double f = M[n * i + k] / M[n * k + k];
            if (f == 0.0) continue;
            M[n * i + k] = 0.0;
            for (j = k + 1; j < n; j++) M[n * i + j] -= f * M[n * k + j];
            b[i] -= f * b[k];
        }
    }
    for (i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (j = i + 1; j < n; j++) s -= M[n * i + j] * b[j];
        b[i] = s / M[n * i + i];
    }
    for (i = 0; i < n; i++)
        if (!isfinite(b[i])) return -1;
    return 0;
}

/* Solve S' X + X S = C for the 4 x 4 X (vectorised: a 16 x 16 Kronecker system,
 * row 4i+j is the (i, j) entry; unknown 4k+l is X[k][l]), then symmetrise. */
static int lyap4(const double S[16], const double C[16], double X[16]) {
    double G[256], x[16];
    int i, j, k;
    memset(G, 0, sizeof G);
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            int row = 4 * i + j;
            for (k = 0; k < 4; k++) {
                G[16 * row + 4 * k + j] += S[4 * k + i]; /* (S' X)_ij = sum_k S_ki X_kj */
                G[16 * row + 4 * i + k] += S[4 * k + j]; /* (X S)_ij = sum_k X_ik S_kj */
            }
            x[row] = C[row];
        }
    if (solve(16, G, x) != 0) return -1;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) X[4 * i + j] = 0.5 * (x[4 * i + j] + x[4 * j + i]);
    return 0;
}

/* Characteristic polynomial s^4 + c[3] s^3 + c[2] s^2 + c[1] s + c[0] (Faddeev-LeVerrier). */
static void charpoly4(const double A[16], double c[4]) {
    double M[16], AM[16];
    int i, k;
    memset(M, 0, sizeof M);
    for (i = 0; i < 4; i++) M[5 * i] = 1.0;
    for (k = 1; k <= 4; k++) {
        double tr = 0.0;
        mat4_mul(A, M, AM);
        for (i = 0; i < 4; i++) tr += AM[5 * i];
        c[4 - k] = -tr / k;
        for (i = 0; i < 16; i++) M[i] = AM[i];
        for (i = 0; i < 4; i++) M[5 * i] += c[4 - k];
    }
}

/* Routh-Hurwitz for s^4 + a1 s^3 + a2 s^2 + a3 s + a4. */
static int hurwitz_poly(double a1, double a2, double a3, double a4) {
    return a1 > 0.0 && a2 > 0.0 && a3 > 0.0 && a4 > 0.0 && a1 * a2 - a3 > 0.0 &&
           a1 * a2 * a3 - a3 * a3 - a1 * a1 * a4 > 0.0;
}

int ac_hurwitz4(const double M[16], double margin) {
    double S[16], c[4], nrm;
    int i;
    for (i = 0; i < 16; i++) S[i] = M[i];
    for (i = 0; i < 4; i++) S[5 * i] += margin;
    nrm = frob(16, S);
    if (!(nrm > 0.0) || !isfinite(nrm)) return 0;
    for (i = 0; i < 16; i++) S[i] /= nrm; /* eigenvalues scaled by 1/nrm > 0: same signs */
    charpoly4(S, c);
    return hurwitz_poly(c[3], c[2], c[1], c[0]);
}

/* |eig(M)| < 1: the Cayley transform W = (M - I)(M + I)^-1 maps the open unit disc
 * onto the open left half-plane (eigenvalue w = (z - 1)/(z + 1)), so the test is
 * Routh-Hurwitz on W. M = -I-ish (an eigenvalue at z = -1) counts as unstable. */
int ac_schur4(const double M[16]) {
    double P[16], W[16], Mi[16], col[16];
    int i, j;
    /* W' solves (M + I)' W' = (M - I)'; solve column by column of W' */
    for (j = 0; j < 4; j++) {
        for (i = 0; i < 16; i++) {
            int r = i / 4, k = i % 4;
            P[i] = M[4 * k + r] + (r == k ? 1.0 : 0.0); /* (M + I)' */
        }
        for (i = 0; i < 4; i++) col[i] = M[4 * j + i] - (i == j ? 1.0 : 0.0); /* row j of M - I */
        for (i = 0; i < 16; i++) Mi[i] = P[i];
        if (solve(4, Mi, col) != 0) return 0;
        for (i = 0; i < 4; i++) W[4 * j + i] = col[i]; /* row j of W */
    }
    return ac_hurwitz4(W, 0.0);
}

/* ------------------------------------------------------------ model and LQR */
void ac_axis_matrices(double K, double T, double L, double g, double D, double m, double A[16],
                      double B[4]) {
    memset(A, 0, 16 * sizeof(double));
    A[1] = 1.0;
    A[5] = -1.0 / T;
    A[11] = 1.0;
    A[13] = -1.0 / (T * L);
    A[14] = -g / L;
    A[15] = -D / (m * L * L);
    B[0] = 0.0;
    B[1] = K / T;
    B[2] = 0.0;
    B[3] = K / (T * L);
}

int ac_lqr(const double A[16], const double B[4], const double q[4], double r, double F[4],
           int *iterations, double *residual, char *why, size_t why_size) {
    double S[16], C[16], X[16], P[16], Pold[16], y[4], Xs[16], T1[16];
    double beta = 1.0, rel = INFINITY, prev = INFINITY;
    int i, j, it, extra = 0, done = 0;
    if (iterations) *iterations = 0;
    if (residual) *residual = NAN;
    /* Bass' stabilising start: -(A + beta I) is Hurwitz for beta > max Re eig(A)
     * (beta >= ||A||_inf + 1 suffices); X solves (A + beta I) X + X (A + beta I)' = 2 B B'
     * and F0 = B' X^-1 puts every closed-loop eigenvalue at Re = -beta. */
    for (i = 0; i < 4; i++) {
        double row = 0.0;
        for (j = 0; j < 4; j++) row += fabs(A[4 * i + j]);
        if (row + 1.0 > beta) beta = row + 1.0;
    }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            S[4 * i + j] = A[4 * j + i] + (i == j ? beta : 0.0); /* S = (A + beta I)' */
            C[4 * i + j] = 2.0 * B[i] * B[j];
        }
    if (lyap4(S, C, X) != 0) {
        snprintf(why, why_size, "(A, B) is not controllable (Bass start failed)");
        return -1;
    }
    for (i = 0; i < 16; i++) Xs[i] = X[i];
    for (i = 0; i < 4; i++) y[i] = B[i];
    if (solve(4, Xs, y) != 0) {
        snprintf(why, why_size, "(A, B) is not controllable (singular Gramian)");
        return -1;
    }
    for (i = 0; i < 4; i++) F[i] = y[i];
    memset(P, 0, sizeof P);
    /* Newton-Kleinman: Ac = A - B F, Ac' P + P Ac = -(Q + F' r F), F <- r^-1 B' P.
     * Converges quadratically from a stabilising F; stop when the relative change
     * of P is <= NK_TOL (then one more iteration) or stagnates at rounding level. */
    for (it = 1; it <= NK_MAXIT; it++) {
        for (i = 0; i < 4; i++)
            for (j = 0; j < 4; j++) {
                S[4 * i + j] = A[4 * i + j] - B[i] * F[j];
                C[4 * i + j] = -(F[i] * r * F[j] + (i == j ? q[i] : 0.0));
            }
        for (i = 0; i < 16; i++) Pold[i] = P[i];
        if (lyap4(S, C, P) != 0) {
            snprintf(why, why_size, "Lyapunov equation singular at Newton iteration %d", it);
            return -1;
        }
        for (j = 0; j < 4; j++) {
            double s = 0.0;
            for (i = 0; i < 4; i++) s += B[i] * P[4 * i + j];
            F[j] = s / r;
        }
        for (i = 0; i < 16; i++) T1[i] = P[i] - Pold[i];
        prev = rel;
        rel = frob(16, T1) / frob(16, P);
        if (!isfinite(rel)) break;
        if (iterations) *iterations = it;
        if (extra) {
            done = 1;
            break;
        }
        if (rel <= NK_TOL) extra = 1;
        else if (rel < 1e-9 && rel >= prev) { /* stagnation at rounding level */
            done = 1;
            break;
        }
    }
    if (!done) {
        snprintf(why, why_size, "Newton-Kleinman did not converge (relative change %.3g after %d "
                 "iterations)", rel, NK_MAXIT);
        return -1;
    }
    for (i = 0; i < 4; i++)
        if (!isfinite(F[i])) {
            snprintf(why, why_size, "gain not finite");
            return -1;
        }
    if (residual) { /* ||A'P + PA - P B r^-1 B'P + Q|| / (2||A'P|| + ||P B r^-1 B'P|| + ||Q||) */
        double R1[16], n1 = 0.0, n2 = 0.0, n3 = 0.0, PB[4];
        for (i = 0; i < 4; i++) {
            double s = 0.0;
            for (j = 0; j < 4; j++) s += P[4 * i + j] * B[j];
            PB[i] = s;
        }
        for (i = 0; i < 4; i++)
            for (j = 0; j < 4; j++) {
                double atp = 0.0, pa = 0.0;
                int k;
                for (k = 0; k < 4; k++) {
                    atp += A[4 * k + i] * P[4 * k + j];
                    pa += P[4 * i + k] * A[4 * k + j];
                }
                R1[4 * i + j] = atp + pa - PB[i] * PB[j] / r + (i == j ? q[i] : 0.0);
                n1 += atp * atp;
                n2 += (PB[i] * PB[j] / r) * (PB[i] * PB[j] / r);
                n3 += (i == j ? q[i] * q[i] : 0.0);
            }
        *residual = frob(16, R1) / (2.0 * sqrt(n1) + sqrt(n2) + sqrt(n3));
    }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) S[4 * i + j] = A[4 * i + j] - B[i] * F[j];
    if (!ac_hurwitz4(S, STABILITY_MARGIN)) {
        snprintf(why, why_size, "the closed loop A - B F has an eigenvalue with Re >= -%g 1/s "
                 "(no stabilising solution: every mode must be weighted, Q[1] > 0 and the "
                 "swing weighted)", STABILITY_MARGIN);
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------ trapezoid */
static void trap_plan(AcTrap *t, double p0, double v0, double target) {
    double V = t->v_max, A = t->a_max;
    double d = target - p0;
    double ds = v0 * fabs(v0) / (2.0 * A);
    double s, D, w0, wp, x, a1, t1, d1, t3, d3, d2, t2;
    if (d - ds > 0.0) s = 1.0;
    else if (d - ds < 0.0) s = -1.0;
    else s = v0 >= 0.0 ? 1.0 : -1.0;
    D = s * d;
    w0 = s * v0;
    x = A * D + 0.5 * w0 * w0;
    wp = sqrt(0.0 > x ? 0.0 : x); /* Python max(x, 0.0) */
    if (V < wp) wp = V;
    a1 = wp >= w0 ? A : -A;
    t1 = fabs(wp - w0) / A;
    d1 = w0 * t1 + 0.5 * a1 * t1 * t1;
    t3 = wp / A;
    d3 = 0.5 * wp * t3;
    d2 = D - d1 - d3;
    t2 = (wp > 0.0 && d2 > 0.0) ? d2 / wp : 0.0;
    t->p0 = p0;
    t->v0 = v0;
    t->target = target;
    t->s = s;
    t->w0 = w0;
    t->wp = wp;
    t->a1 = a1;
    t->d1 = d1;
    t->T1 = t1;
    t->T2 = t1 + t2;
    t->T3 = t1 + t2 + t3;
    t->n = 0;
    t->done = t->T3 <= 0.0 && p0 == target;
    t->pos = t->done ? target : p0;
}

static double trap_eval(const AcTrap *t, double tau) {
    double s = t->s, r;
    if (tau >= t->T3) return t->target;
    if (tau < t->T1) return t->p0 + s * (t->w0 * tau + 0.5 * t->a1 * tau * tau);
    if (tau < t->T2) {
        double p = t->p0 + s * (t->d1 + t->wp * (tau - t->T1));
        if (s * (p - t->target) > 0.0) p = t->target; /* rounding guard while cruising */
        return p;
    }
    r = t->T3 - tau;
    return t->target - s * 0.5 * t->a_max * r * r;
}

static double trap_speed(const AcTrap *t, double tau) {
    double s = t->s;
    if (tau >= t->T3) return 0.0;
    if (tau < t->T1) return s * (t->w0 + t->a1 * tau);
    if (tau < t->T2) return s * t->wp;
    return s * t->a_max * (t->T3 - tau);
}

static void trap_reset(AcTrap *t, double position) {
    trap_plan(t, position, 0.0, position);
    t->command = 0.0;
}

static double trap_velocity(const AcTrap *t) {
    if (t->done) return 0.0;
    return trap_speed(t, (double)t->n * t->h);
}

static void trap_set_target(AcTrap *t, double target) {
    if (target != t->target) trap_plan(t, t->pos, trap_velocity(t), target);
}

static double trap_step(AcTrap *t) {
    double tau, p, v;
    if (t->done) {
        t->command = 0.0;
        return 0.0;
    }
    t->n += 1;
    tau = (double)t->n * t->h;
    p = trap_eval(t, tau);
    v = (p - t->pos) / t->h;
    t->pos = p;
    if (tau >= t->T3) t->done = 1;
    t->command = v;
    return v;
}

/* ------------------------------------------------------------ parameters */
static int bad(char *why, size_t n, const char *name, double v, const char *reason) {
    snprintf(why, n, "%s = %.17g: %s", name, v, reason);
    return -1;
}

static int check_params(const AcParams *p, char *why, size_t n) {
    const struct { const char *name; double v; int kind; } pos[] = {
        /* kind 0: finite and > 0; 1: finite and >= 0 */
        {"K_x", p->K_x, 0}, {"K_y", p->K_y, 0}, {"K_z", p->K_z, 0}, {"T_x", p->T_x, 0},
        {"T_y", p->T_y, 0}, {"T_z", p->T_z, 0}, {"L0", p->L0, 0},   {"g", p->g, 0},
        {"m", p->m, 0},     {"D_x", p->D_x, 1}, {"D_y", p->D_y, 1},
    };
    const struct { const char *name; double v; } cfg[] = {
        {"v_max_x", p->v_max_x}, {"v_max_y", p->v_max_y}, {"v_max_z", p->v_max_z},
        {"a_max", p->a_max},     {"a_max_z", p->a_max_z}, {"u_max", p->u_max},
    };
    char name[8];
    size_t i;
    if (p->mode != 0 && p->mode != 1)
        return bad(why, n, "mode", p->mode, "must be 0 (feed-forward) or 1 (2-DOF)");
    for (i = 0; i < 4; i++) {
        snprintf(name, sizeof name, "Q[%d]", (int)i + 1);
        if (!isfinite(p->Q[i])) return bad(why, n, name, p->Q[i], "must be finite");
        if (p->Q[i] < 0.0) return bad(why, n, name, p->Q[i], "must be >= 0");
    }
    if (!(isfinite(p->R) && p->R > 0.0)) return bad(why, n, "R", p->R, "must be finite and > 0");
    for (i = 0; i < sizeof cfg / sizeof cfg[0]; i++)
        if (!(isfinite(cfg[i].v) && cfg[i].v > 0.0))
            return bad(why, n, cfg[i].name, cfg[i].v, "must be finite and > 0");
    for (i = 0; i < sizeof pos / sizeof pos[0]; i++) {
        if (pos[i].kind == 0 && !(isfinite(pos[i].v) && pos[i].v > 0.0))
            return bad(why, n, pos[i].name, pos[i].v, "must be finite and > 0");
        if (pos[i].kind == 1 && !(isfinite(pos[i].v) && pos[i].v >= 0.0))
            return bad(why, n, pos[i].name, pos[i].v, "must be finite and >= 0");
    }
    /* The Python FMU builds a CraneParameters with the default L_min = 0.1 m. */
    if (!(0.1 < p->L0)) return bad(why, n, "L0", p->L0, "must be > L_min = 0.1 m");
    if (!(isfinite(p->h) && p->h > 0.0))
        return bad(why, n, "control_period", p->h, "must be finite and > 0");
    return 0;
}

static int axis_init(AcAxis *ax, const AcParams *p, int which, double *F_out, int *iters,
                     double *resid, char *why, size_t n) {
    double K = which ? p->K_y : p->K_x, T = which ? p->T_y : p->T_x;
    double D = which ? p->D_y : p->D_x, h = p->h, L = p->L0;
    double A[16], B[4], M[25], E[25], Mcl[16], omega_n, zeta, c, c2, n1, d1, n0, a0;
    char sub[200];
    int i, j;
    const char *axis = which ? "y" : "x";
    memset(ax, 0, sizeof *ax);
    ax->K = K;
    ax->traj.v_max = which ? p->v_max_y : p->v_max_x;
    ax->traj.a_max = p->a_max;
    ax->traj.h = h;
    /* notch eq. (11), tuned to L0, zeros damped like the swing */
    omega_n = sqrt(p->g / L);
    zeta = D / (2.0 * p->m * L * L * omega_n);
    if (!(zeta < 1.0)) return bad(why, n, "zeta", zeta, "must be < 1 (a notch needs complex zeros)");
    if (omega_n * h >= AC_PI) {
        snprintf(why, n, "control_period = %.17g: must be < pi/omega_n = %.4g s for pre-warping",
                 h, AC_PI / omega_n);
        return -1;
    }
    ax->omega_n = omega_n;
    ax->zeta = zeta;
    /* s = c (z - 1)/(z + 1), c = omega_n / tan(omega_n h / 2); num s^2 + n1 s + n0,
     * den s^2 + d1 s + n0 (d1 = 2 * 0.5 * omega_n); coefficients divided by a0. */
    c = omega_n / tan(0.5 * omega_n * h);
    c2 = c * c;
    n0 = omega_n * omega_n;
    n1 = 2.0 * zeta * omega_n;
    d1 = 2.0 * 0.5 * omega_n;
    a0 = c2 + d1 * c + n0;
    ax->nb0 = (c2 + n1 * c + n0) / a0;
    ax->nb1 = 2.0 * (n0 - c2) / a0;
    ax->nb2 = (c2 - n1 * c + n0) / a0;
    ax->na1 = 2.0 * (n0 - c2) / a0;
    ax->na2 = (c2 - d1 * c + n0) / a0;
    ax->use_notch = p->notch ? 1 : 0;
    ax->feedback = p->mode == 1;
    /* LQR eqs. (13)-(14) */
    ac_axis_matrices(K, T, L, p->g, D, p->m, A, B);
    if (ac_lqr(A, B, p->Q, p->R, ax->F, iters, resid, sub, sizeof sub) != 0) {
        snprintf(why, n, "Q = (%.17g, %.17g, %.17g, %.17g), R = %.17g: LQR of axis %s has no "
                 "solution: %s", p->Q[0], p->Q[1], p->Q[2], p->Q[3], p->R, axis, sub);
        return -1;
    }
    for (i = 0; i < 4; i++) F_out[i] = ax->F[i];
    /* exact ZOH: expm([[A h, B h], [0, 0]]) */
    memset(M, 0, sizeof M);
    for (i = 0; i < 4; i++) {
        for (j = 0; j < 4; j++) M[5 * i + j] = A[4 * i + j] * h;
        M[5 * i + 4] = B[i] * h;
    }
    if (cm_expm(5, M, E) != 0) {
        snprintf(why, n, "control_period = %.17g: zero-order hold not computable", h);
        return -1;
    }
    if (ax->feedback) {
        for (i = 0; i < 4; i++)
            for (j = 0; j < 4; j++) Mcl[4 * i + j] = E[5 * i + j] - E[5 * i + 4] * ax->F[j];
        if (!ac_schur4(Mcl)) {
            snprintf(why, n, "control_period = %.17g: sampled LQR loop of axis %s is unstable", h,
                     axis);
            return -1;
        }
    }
#define ZOH_FROM_E(name, row, col) ax->name = E[5 * (row) + (col)];
    AC_ZOH(ZOH_FROM_E)
#undef ZOH_FROM_E
    return 0;
}

static void axis_reset(AcAxis *ax, double p) {
    trap_reset(&ax->traj, p);
    ax->z1 = 0.0;
    ax->z2 = 0.0;
    ax->pr = p;
    ax->vr = 0.0;
    ax->thr = 0.0;
    ax->omr = 0.0;
}

int ac_init(AcController *c, const AcParams *p, char *why, size_t why_size) {
    double F[4];
    memset(c, 0, sizeof *c);
    if (check_params(p, why, why_size) != 0) return -1;
    c->h = p->h;
    if (axis_init(&c->x, p, 0, F, &c->lqr_iterations[0], &c->lqr_residual[0], why, why_size))
        return -1;
    if (axis_init(&c->y, p, 1, F, &c->lqr_iterations[1], &c->lqr_residual[1], why, why_size))
        return -1;
    c->z.v_max = p->v_max_z;
    c->z.a_max = p->a_max_z;
    c->z.h = p->h;
    c->z_gain = 1.0 / (4.0 * p->K_z * p->T_z);
    c->kz_inv = 1.0 / p->K_z;
    c->umax = p->u_max;
    ac_reset(c);
    return 0;
}

void ac_reset(AcController *c) {
    c->initialised = 0;
    c->ticks = 0;
    axis_reset(&c->x, 0.0);
    axis_reset(&c->y, 0.0);
    trap_reset(&c->z, 0.0);
    c->u[0] = c->u[1] = c->u[2] = 0.0;
}

static double clip(double u, double umax) {
    if (u > umax) return umax;
    if (u < -umax) return -umax;
    return u;
}

/* Feedback (F NULL: none), saturation, and the reference model's next tick; model =
 * the swing rows (a21, a22, a23, b2, a31, a32, a33, b3) of the exact ZOH. */
static double axis_close(AcAxis *ax, double u_ff, double p, double v, double th, double om,
                         double umax, const double *F, const double model[8]) {
    double u, pr = ax->pr, vr = ax->vr, thr = ax->thr, omr = ax->omr;
    if (F != NULL)
        u = u_ff - (F[0] * (p - pr) + F[1] * (v - vr) + F[2] * th + F[3] * om);
    else
        u = u_ff;
    u = clip(u, umax);
    /* reference state at the next tick (exact ZOH of eq. (12) under u_ff) */
    ax->pr = pr + ax->a01 * vr + ax->b0 * u_ff;
    ax->vr = ax->a11 * vr + ax->b1 * u_ff;
    ax->thr = model[0] * vr + model[1] * thr + model[2] * omr + model[3] * u_ff;
    ax->omr = model[4] * vr + model[5] * thr + model[6] * omr + model[7] * u_ff;
    return u;
}

/* The notch of eq. (11) on one sample (direct form II transposed). */
static double notch_step(AcAxis *ax, double u_ref) {
    double y = ax->nb0 * u_ref + ax->z1;
    ax->z1 = ax->nb1 * u_ref - ax->na1 * y + ax->z2;
    ax->z2 = ax->nb2 * u_ref - ax->na2 * y;
    return y;
}

static double axis_step(AcAxis *ax, double target, double p, double v, double th, double om,
                        double umax) {
    const double model[8] = {ax->a21, ax->a22, ax->a23, ax->b2, ax->a31, ax->a32, ax->a33, ax->b3};
    double u_ref, u_ff;
    trap_set_target(&ax->traj, target);
    u_ref = trap_step(&ax->traj) / ax->K;
    u_ff = ax->use_notch ? notch_step(ax, u_ref) : u_ref;
    return axis_close(ax, u_ff, p, v, th, om, umax, ax->feedback ? ax->F : NULL, model);
}

void ac_step(AcController *c, const double target[3], const AcMeas *m) {
    double zr, u_z;
    if (!c->initialised) {
        axis_reset(&c->x, m->x_t);
        axis_reset(&c->y, m->y_t);
        trap_reset(&c->z, m->z_load);
        c->initialised = 1;
    }
    c->u[0] = axis_step(&c->x, target[0], m->x_t, m->vx_t, m->alpha, m->dalpha, c->umax);
    c->u[1] = axis_step(&c->y, target[1], m->y_t, m->vy_t, m->beta, m->dbeta, c->umax);
    trap_set_target(&c->z, target[2]);
    zr = c->z.pos;
    u_z = trap_step(&c->z) * c->kz_inv + c->z_gain * (zr - m->z_load);
    c->u[2] = clip(u_z, c->umax);
    c->ticks += 1;
}

void ac_reference(const AcController *c, double ref[5]) {
    ref[0] = c->x.pr;
    ref[1] = c->y.pr;
    ref[2] = c->z.pos;
    ref[3] = c->x.vr;
    ref[4] = c->y.vr;
}

/* ------------------------------------------------------------ for controller_ext.c
 * The pieces the options beyond the paper (controller_ext.c) reuse, unchanged. */
int ac_check_params(const AcParams *p, char *why, size_t n) { return check_params(p, why, n); }
int ac_axis_init(AcAxis *ax, const AcParams *p, int which, char *why, size_t n) {
    double F[4];
    int iters;
    double resid;
    return axis_init(ax, p, which, F, &iters, &resid, why, n);
}
void ac_axis_reset(AcAxis *ax, double p) { axis_reset(ax, p); }
void ac_trap_reset(AcTrap *t, double position) { trap_reset(t, position); }
void ac_trap_set_target(AcTrap *t, double target) { trap_set_target(t, target); }
double ac_trap_step(AcTrap *t) { return trap_step(t); }
double ac_trap_velocity(const AcTrap *t) { return trap_velocity(t); }
double ac_notch_step(AcAxis *ax, double u_ref) { return notch_step(ax, u_ref); }
double ac_axis_close(AcAxis *ax, double u_ff, double p, double v, double th, double om,
                     double umax, const double *F, const double model[8]) {
    return axis_close(ax, u_ff, p, v, th, om, umax, F, model);
}
double ac_clip(double u, double umax) { return clip(u, umax); }
