/*
 * crane_model.c -- the crane plant of docs/model/plant.md (see crane_model.h).
 *
 * Written for crane-cosim as a transcription of crane_components/plant.py: the
 * same equations, the same closed forms and the same sub-step rule, with the
 * floating-point operations in the same order where that was natural (compile
 * without -ffast-math and with -ffp-contract=off to keep them).
 */
#include "crane_model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define CM_SUBSTEP_RTOL 1e-12 /* h/max_substep within this of an integer k: k sub-steps */
#define CM_MAX_SUBSTEPS 100000000L
#define CM_EXPM_THETA 1.0 /* scale until the 1-norm is <= this (see cm_expm) */

/* ---------------------------------------------------------------- parameters */
static int bad_positive(double v) { return !(isfinite(v) && v > 0.0); }
static int bad_nonnegative(double v) { return !(isfinite(v) && v >= 0.0); }

const char *cm_check_params(const CmParams *p, char *why, size_t why_size) {
    const struct {
        const char *name;
        double v;
        int kind; /* 0: > 0, 1: >= 0, 2: finite */
    } t[] = {
        {"K_x", p->K_x, 0},       {"K_y", p->K_y, 0},
        {"K_z", p->K_z, 0},       {"T_x", p->T_x, 0},
        {"T_y", p->T_y, 0},       {"T_z", p->T_z, 0},
        {"L0", p->L0, 0},         {"L_min", p->L_min, 0},
        {"g", p->g, 0},           {"m", p->m, 0},
        {"D_x", p->D_x, 1},       {"D_y", p->D_y, 1},
        {"load_radius", p->load_radius, 1}, {"load_height", p->load_height, 1},
        {"x0", p->x0, 2},         {"y0", p->y0, 2},
        {"z0", p->z0, 2},         {"max_substep", p->max_substep, 0},
    };
    static const char *reason[] = {"must be finite and > 0", "must be finite and >= 0",
                                   "must be finite"};
    size_t i;
    for (i = 0; i < sizeof t / sizeof t[0]; i++) {
        int bad = t[i].kind == 0   ? bad_positive(t[i].v)
                  : t[i].kind == 1 ? bad_nonnegative(t[i].v)
                                   : !isfinite(t[i].v);
        if (bad) {
            snprintf(why, why_size, "%s = %.17g: %s", t[i].name, t[i].v, reason[t[i].kind]);
            return t[i].name;
        }
    }
    if (p->L_min >= p->L0) {
        snprintf(why, why_size, "L_min = %.17g: must be < L0 = %.17g", p->L_min, p->L0);
        return "L_min";
    }
    if (p->z0 < 0.0) {
        snprintf(why, why_size, "z0 = %.17g: must be >= 0 (the load starts on the floor)", p->z0);
        return "z0";
    }
    return NULL;
}

void cm_init(CmModel *mdl, const CmParams *p) {
    memset(mdl, 0, sizeof *mdl);
    mdl->p = *p;
    mdl->H = p->z0 + 0.5 * p->load_height + p->L0;
    mdl->L_max = mdl->H - 0.5 * p->load_height;
    mdl->coef.h = NAN;
}

void cm_reset(const CmModel *mdl, CmState *s) {
    memset(s, 0, sizeof *s);
    s->x = mdl->p.x0;
    s->y = mdl->p.y0;
    s->L = mdl->p.L0;
}

void cm_outputs(const CmModel *mdl, const CmState *s, CmOutputs *o) {
    double L = s->L;
    double sa = sin(s->al), ca = cos(s->al), sb = sin(s->be), cb = cos(s->be);
    o->x_t = s->x;
    o->y_t = s->y;
    o->vx_t = s->vx;
    o->vy_t = s->vy;
    o->alpha = s->al;
    o->beta = s->be;
    o->dalpha = s->dal;
    o->dbeta = s->dbe;
    o->L = L;
    o->x_load = s->x - L * sa * cb;
    o->y_load = s->y - L * sb;
    o->z_load = mdl->H - L * ca * cb - 0.5 * mdl->p.load_height;
}

/* ---------------------------------------------------------------- expm */
#define CM_NMAX 8

static void mat_mul(int n, const double *A, const double *B, double *C) {
    int i, j, k;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double acc = 0.0;
            for (k = 0; k < n; k++) acc += A[i * n + k] * B[k * n + j];
            C[i * n + j] = acc;
        }
}

/* Solve D X = N for X (n x n, n right-hand sides), Gaussian elimination with
 * partial pivoting; D and N are overwritten. Returns -1 if D is singular. */
static int solve(int n, double *D, double *N, double *X) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int piv = k;
        for (i = k + 1; i < n; i++)
            if (fabs(D[i * n + k]) > fabs(D[piv * n + k])) piv = i;
        if (D[piv * n + k] == 0.0) return -1;
        if (piv != k)
            for (j = 0; j < n; j++) {
                double t = D[k * n + j];
                D[k * n + j] = D[piv * n + j];
                D[piv * n + j] = t;
                t = N[k * n + j];
                N[k * n + j] = N[piv * n + j];
                N[piv * n + j] = t;
            }
        for (i = k + 1; i < n; i++) {
            double f = D[i * n + k] / D[k * n + k];
            if (f == 0.0) continue;
            for (j = k; j < n; j++) D[i * n + j] -= f * D[k * n + j];
            for (j = 0; j < n; j++) N[i * n + j] -= f * N[k * n + j];
        }
    }
    for (j = 0; j < n; j++)
        for (i = n - 1; i >= 0; i--) {
            double acc = N[i * n + j];
            for (k = i + 1; k < n; k++) acc -= D[i * n + k] * X[k * n + j];
            X[i * n + j] = acc / D[i * n + i];
        }
    return 0;
}

/*
 * exp(A) = (exp(A / 2^s))^(2^s), with exp(X) ~ D(X)^-1 N(X), the diagonal Pade
 * approximant of degree m = 13: N(X) = sum_j c_j X^j, D(X) = N(-X),
 * c_j = (2m - j)! m! / ((2m)! j! (m - j)!). s is the smallest integer with
 * ||A||_1 / 2^s <= 1: there the truncation error of the [13/13] approximant is
 * far below the unit roundoff (the remainder is ~ (m!)^2 / ((2m)! (2m+1)!) ~ 1e-35)
 * and D(X) is well conditioned (||D(X)^-1|| <= e^{1/2} roughly); the squarings
 * are exact in structure (zeros stay zeros).
 */
int cm_expm(int n, const double *A, double *E) {
    double X[CM_NMAX * CM_NMAX], P[CM_NMAX * CM_NMAX], T[CM_NMAX * CM_NMAX];
    double U[CM_NMAX * CM_NMAX], V[CM_NMAX * CM_NMAX];
    double Nm[CM_NMAX * CM_NMAX], Dm[CM_NMAX * CM_NMAX];
    double c[14], norm = 0.0, scale = 1.0;
    int i, j, s = 0, nn = n * n;
    const int m = 13;
    if (n < 1 || n > CM_NMAX) return -1;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(A[i * n + j]);
        if (!isfinite(col)) return -1;
        if (col > norm) norm = col;
    }
    while (norm * scale > CM_EXPM_THETA) {
        scale *= 0.5;
        s++;
        if (s > 1000) return -1;
    }
    for (i = 0; i < nn; i++) X[i] = A[i] * scale; /* exact: a power of two */
    c[0] = 1.0;
    for (j = 1; j <= m; j++) c[j] = c[j - 1] * (double)(m - j + 1) / ((double)j * (double)(2 * m - j + 1));
    /* U = odd part, V = even part: N = V + U, D = V - U */
    for (i = 0; i < nn; i++) {
        V[i] = (i % (n + 1) == 0) ? c[0] : 0.0;
        U[i] = c[1] * X[i];
        P[i] = X[i];
    }
    for (j = 2; j <= m; j++) {
        mat_mul(n, P, X, T);
        memcpy(P, T, sizeof(double) * (size_t)nn);
        for (i = 0; i < nn; i++) {
            if (j % 2 == 0)
                V[i] += c[j] * P[i];
            else
                U[i] += c[j] * P[i];
        }
    }
    for (i = 0; i < nn; i++) {
        Nm[i] = V[i] + U[i];
        Dm[i] = V[i] - U[i];
    }
    if (solve(n, Dm, Nm, E) != 0) return -1;
    for (; s > 0; s--) {
        mat_mul(n, E, E, T);
        memcpy(E, T, sizeof(double) * (size_t)nn);
    }
    for (i = 0; i < nn; i++)
        if (!isfinite(E[i])) return -1;
    return 0;
}

/* ---------------------------------------------------------------- coefficients */
/* Row-major indices into the 5x5 expm of Phi's non-zero pattern, then Gamma's rows. */
static const int ZOH_ENTRIES[12] = {1, 6, 11, 12, 13, 16, 17, 18, 4, 9, 14, 19};

/* Exact ZOH of one axis: expm([[A, B], [0, 0]] h) = [[Phi, Gamma], [0, 1]], packed
 * as the 12 structurally non-zero coefficients (Phi = [[1, a, 0, 0], [0, b, 0, 0],
 * [0, c, d, e], [0, f, g, k]], Gamma = [G0, G1, G2, G3]). A, B: eq. (12) with L0. */
static int zoh_axis(double K, double T, double D, const CmParams *p, double h, double *out) {
    double L = p->L0, g = p->g, m = p->m;
    double M[25], E[25];
    int i;
    memset(M, 0, sizeof M);
    M[0 * 5 + 1] = 1.0;
    M[1 * 5 + 1] = -1.0 / T;
    M[2 * 5 + 3] = 1.0;
    M[3 * 5 + 1] = -1.0 / (T * L);
    M[3 * 5 + 2] = -g / L;
    M[3 * 5 + 3] = -D / (m * L * L);
    M[1 * 5 + 4] = K / T;
    M[3 * 5 + 4] = K / (T * L);
    for (i = 0; i < 25; i++) M[i] = M[i] * h;
    if (cm_expm(5, M, E) != 0) return -1;
    for (i = 0; i < 12; i++) out[i] = E[ZOH_ENTRIES[i]];
    return 0;
}

static int set_coefficients(CmModel *mdl, double h) {
    const CmParams *p = &mdl->p;
    CmCoef c;
    memset(&c, 0, sizeof c);
    if (p->linear) {
        if (zoh_axis(p->K_x, p->T_x, p->D_x, p, h, c.cx) != 0) return -1;
        if (zoh_axis(p->K_y, p->T_y, p->D_y, p, h, c.cy) != 0) return -1;
    } else {
        double q = ceil(h / p->max_substep * (1.0 - CM_SUBSTEP_RTOL));
        double s;
        if (!(q <= (double)CM_MAX_SUBSTEPS)) return -1;
        c.n = q < 1.0 ? 1 : (long)q;
        s = h / (double)c.n;
        c.s = s;
        c.ex[0] = exp(-0.5 * s / p->T_x);
        c.ex[1] = exp(-s / p->T_x);
        c.ex[2] = -p->T_x * expm1(-s / p->T_x);
        c.ey[0] = exp(-0.5 * s / p->T_y);
        c.ey[1] = exp(-s / p->T_y);
        c.ey[2] = -p->T_y * expm1(-s / p->T_y);
    }
    c.h = h;
    mdl->coef = c;
    return 0;
}

/* ---------------------------------------------------------------- hoist */
/* Advance the hoist exactly by tau for the constant target velocity c:
 * v' = (c - v)/T, L' = -v, hard stops at L_min (up) and L_max (floor). */
static void hoist_advance(double *Lp, double *vp, double c, double tau, double T, double L_min,
                          double L_max) {
    double L = *Lp, v = *vp;
    int seg, it;
    for (seg = 0; seg < 8; seg++) {
        double d, em, L_end, v_end, t_ext, t_a, t_b, bound;
        int out_is_above;
        if (L >= L_max && v <= 0.0) {
            if (c <= 0.0) {
                *Lp = L_max;
                *vp = 0.0;
                return;
            }
            L = L_max;
            v = 0.0;
        } else if (L <= L_min && v >= 0.0) {
            if (c >= 0.0) {
                *Lp = L_min;
                *vp = 0.0;
                return;
            }
            L = L_min;
            v = 0.0;
        }
        d = v - c;
        em = expm1(-tau / T);
        L_end = L - c * tau + d * T * em;
        v_end = c + d * (1.0 + em);
        /* L(t) has at most one extremum, where v changes sign */
        if ((v > 0.0 && 0.0 > v_end) || (v < 0.0 && 0.0 < v_end)) {
            double L_ext;
            t_ext = -T * log(-c / d);
            L_ext = L - c * t_ext - c * T - d * T;
            if (L_ext > L_max || L_ext < L_min) {
                t_a = 0.0;
                t_b = t_ext;
                bound = L_ext > L_max ? L_max : L_min;
            } else if (L_end > L_max || L_end < L_min) {
                t_a = t_ext;
                t_b = tau;
                bound = L_end > L_max ? L_max : L_min;
            } else {
                *Lp = L_end;
                *vp = v_end;
                return;
            }
        } else if (L_end > L_max || L_end < L_min) {
            t_a = 0.0;
            t_b = tau;
            bound = L_end > L_max ? L_max : L_min;
        } else {
            *Lp = L_end;
            *vp = v_end;
            return;
        }
        /* bisection for the first time L(t) reaches bound on [t_a, t_b] */
        out_is_above = bound == L_max;
        for (it = 0; it < 200; it++) {
            double t_m = 0.5 * (t_a + t_b), L_m;
            if (t_m <= t_a || t_m >= t_b) break;
            L_m = L - c * t_m + d * T * expm1(-t_m / T);
            if (((L_m > bound) == out_is_above) && L_m != bound)
                t_b = t_m;
            else
                t_a = t_m;
        }
        L = bound;
        v = 0.0;
        tau -= t_b;
        if (tau <= 0.0) break;
    }
    *Lp = L;
    *vp = v;
}

/* ---------------------------------------------------------------- stepping */
static void step_linear(CmModel *mdl, CmState *st, double h, double u_x, double u_y,
                        double u_z) {
    const double *k = mdl->coef.cx;
    const CmParams *p = &mdl->p;
    double v = st->vx, th = st->al, om = st->dal;
    st->x += k[0] * v + k[8] * u_x;
    st->vx = k[1] * v + k[9] * u_x;
    st->al = k[2] * v + k[3] * th + k[4] * om + k[10] * u_x;
    st->dal = k[5] * v + k[6] * th + k[7] * om + k[11] * u_x;
    k = mdl->coef.cy;
    v = st->vy;
    th = st->be;
    om = st->dbe;
    st->y += k[0] * v + k[8] * u_y;
    st->vy = k[1] * v + k[9] * u_y;
    st->be = k[2] * v + k[3] * th + k[4] * om + k[10] * u_y;
    st->dbe = k[5] * v + k[6] * th + k[7] * om + k[11] * u_y;
    hoist_advance(&st->L, &st->vz, p->K_z * u_z, h, p->T_z, p->L_min, mdl->L_max);
}

/* Swing accelerations of the spherical pendulum (docs/model/plant.md):
 * ax, ay trolley accelerations, L rope length, Ld = L' = -v_z. */
static void rhs(double g, double dx, double dy, double al, double dal, double be, double dbe,
                double ax, double ay, double L, double Ld, double *dda, double *ddb) {
    double sa = sin(al), ca = cos(al), sb = sin(be), cb = cos(be);
    double iL = 1.0 / L, icb = 1.0 / cb;
    *dda = (ca * ax - g * sa) * iL * icb - 2.0 * Ld * dal * iL + 2.0 * sb * icb * dal * dbe -
           dx * dal * iL * iL * icb * icb;
    *ddb = (cb * ay - sb * (sa * ax + g * ca)) * iL - 2.0 * Ld * dbe * iL - sb * cb * dal * dal -
           dy * dbe * iL * iL;
}

/* The swing state (alpha, dalpha, beta, dbeta), or its time derivative. */
typedef struct {
    double a, da, b, db;
} Swing;

/* x + w * k, component by component (an RK4 stage's argument). */
static Swing swing_advance(Swing x, double w, Swing k) {
    Swing r;
    r.a = x.a + w * k.a;
    r.da = x.da + w * k.da;
    r.b = x.b + w * k.b;
    r.db = x.db + w * k.db;
    return r;
}

/* The time derivative of the swing state x (rhs's accelerations). */
static Swing swing_rate(double g, double dx, double dy, Swing x, double ax, double ay, double L,
                        double Ld) {
    Swing k;
    k.a = x.da;
    k.b = x.db;
    rhs(g, dx, dy, x.a, x.da, x.b, x.db, ax, ay, L, Ld, &k.da, &k.db);
    return k;
}

static void step_nonlinear(CmModel *mdl, CmState *st, double u_x, double u_y, double u_z) {
    const CmParams *p = &mdl->p;
    const CmCoef *cf = &mdl->coef;
    const double Exh = cf->ex[0], Ex = cf->ex[1], Fx = cf->ex[2];
    const double Eyh = cf->ey[0], Ey = cf->ey[1], Fy = cf->ey[2];
    const double Tx = p->T_x, Ty = p->T_y, Tz = p->T_z, g = p->g;
    const double dx = p->D_x / p->m, dy = p->D_y / p->m;
    const double L_min = p->L_min, L_max = mdl->L_max;
    const double cx = p->K_x * u_x, cy = p->K_y * u_y, cz = p->K_z * u_z;
    const double s = cf->s, hs = 0.5 * s, s6 = s / 6.0;
    double x = st->x, vx = st->vx, y = st->y, vy = st->vy;
    double al = st->al, dal = st->dal, be = st->be, dbe = st->dbe;
    double L = st->L, vz = st->vz;
    long i;
    for (i = 0; i < cf->n; i++) {
        double ex = vx - cx, ey = vy - cy;
        double ax0 = -ex / Tx, axh = -ex * Exh / Tx, ax1 = -ex * Ex / Tx;
        double ay0 = -ey / Ty, ayh = -ey * Eyh / Ty, ay1 = -ey * Ey / Ty;
        double Lh = L, vzh = vz, L1 = L, vz1 = vz;
        Swing x0, k1, k2, k3, k4;
        hoist_advance(&Lh, &vzh, cz, hs, Tz, L_min, L_max);
        hoist_advance(&L1, &vz1, cz, s, Tz, L_min, L_max);
        x0.a = al;
        x0.da = dal;
        x0.b = be;
        x0.db = dbe;
        k1 = swing_rate(g, dx, dy, x0, ax0, ay0, L, -vz);
        k2 = swing_rate(g, dx, dy, swing_advance(x0, hs, k1), axh, ayh, Lh, -vzh);
        k3 = swing_rate(g, dx, dy, swing_advance(x0, hs, k2), axh, ayh, Lh, -vzh);
        k4 = swing_rate(g, dx, dy, swing_advance(x0, s, k3), ax1, ay1, L1, -vz1);
        al += s6 * (k1.a + 2.0 * (k2.a + k3.a) + k4.a);
        be += s6 * (k1.b + 2.0 * (k2.b + k3.b) + k4.b);
        dal += s6 * (k1.da + 2.0 * (k2.da + k3.da) + k4.da);
        dbe += s6 * (k1.db + 2.0 * (k2.db + k3.db) + k4.db);
        x += cx * s + ex * Fx;
        vx = cx + ex * Ex;
        y += cy * s + ey * Fy;
        vy = cy + ey * Ey;
        L = L1;
        vz = vz1;
    }
    st->x = x;
    st->vx = vx;
    st->y = y;
    st->vy = vy;
    st->al = al;
    st->dal = dal;
    st->be = be;
    st->dbe = dbe;
    st->L = L;
    st->vz = vz;
}

int cm_step(CmModel *mdl, CmState *s, double h, double u_x, double u_y, double u_z) {
    if (!(h > 0.0 && isfinite(h))) return -1;
    if (!(h == mdl->coef.h)) {
        if (set_coefficients(mdl, h) != 0) return -1;
    }
    if (mdl->p.linear)
        step_linear(mdl, s, h, u_x, u_y, u_z);
    else
        step_nonlinear(mdl, s, u_x, u_y, u_z);
    return 0;
}
