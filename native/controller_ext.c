/*
 * controller_ext.c -- the controller options beyond the paper (controller_ext.h).
 *
 * Written for crane-cosim. Term by term the Python of crane_components/axis_control.py
 * (_Axis.step, step_scheduled), shapers.py (shaper_impulses, PositionShaper,
 * ScheduledNotch), lqr.py (GainSchedule, _CubicTable: scipy's not-a-knot CubicSpline)
 * and controller.py (keep_in, L_scale, hoist_lag_ff), in the same operation order;
 * the designs on the schedule's rope lengths use the paper's C design (ac_lqr,
 * cm_expm), so they agree with control.lqr / scipy.linalg.expm to a few ulp (the
 * gains to ~1e-13 relative, docs/native.md), not bit for bit.
 */
#include "controller_ext.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "crane_model.h" /* cm_expm */

#define ACX_PI 3.14159265358979323846

static int fail(char *why, size_t n, const char *name, double v, const char *reason) {
    snprintf(why, n, "%s = %.17g: %s", name, v, reason);
    return -1;
}

/* ------------------------------------------------------------ input shapers */
/* shapers.shaper_impulses: amplitudes a[0..k-1] (sum 1), times t[0..k-1]; returns k,
 * or 0 if EI has no solution at this damping. */
static int impulses(int kind, double omega, double zeta, double vtol, double a[3], double t[3]) {
    double s = sqrt(1.0 - zeta * zeta), K = exp(-zeta * ACX_PI / s);
    double Td = 2.0 * ACX_PI / (omega * s), total, head;
    int k, i;
    if (kind == ACX_ZV) {
        k = 2;
        a[0] = 1.0, a[1] = K;
        t[0] = 0.0, t[1] = 0.5 * Td;
    } else {
        k = 3;
        t[0] = 0.0, t[1] = 0.5 * Td, t[2] = Td;
        if (kind == ACX_ZVD) {
            a[0] = 1.0, a[1] = 2.0 * K, a[2] = K * K;
        } else { /* EI */
            double vp = vtol * pow(1.0 + K, 2.0) / (4.0 * K * K - vtol * pow(1.0 - K, 2.0));
            double b1, b2;
            if (!(0.0 < vp && vp < 1.0)) return 0;
            b1 = 0.25 * (1.0 + vp);
            b2 = 0.5 * (1.0 - vp);
            a[0] = b1, a[1] = b2 * K, a[2] = b1 * K * K;
        }
    }
    /* _normalised: Python's sum from 0, left to right; the last one makes the sum 1 */
    total = 0.0;
    for (i = 0; i < k; i++) total += a[i];
    for (i = 0; i < k; i++) a[i] = a[i] / total;
    head = 0.0;
    for (i = 0; i < k - 1; i++) head += a[i];
    a[k - 1] = 1.0 - head;
    return k;
}

/* The impulses at rope length L (_Axis._impulses / step_scheduled). */
static int impulses_at(const AcxAxis *e, double w, double zeta, double a[3], double t[3]) {
    return impulses(e->kind, w, zeta, e->vtol, a, t);
}

/* PositionShaper.set_impulses (a sequence longer than max_delay is not taken). */
static void shaper_set(AcxShaper *sh, double h, int k, const double a[3], const double t[3]) {
    int i;
    if (t[k - 1] > sh->max_delay) return;
    sh->ntaps = k - 1;
    for (i = 1; i < k; i++) {
        double x = t[i] / h, n = floor(x);
        sh->ta[i - 1] = a[i];
        sh->tn[i - 1] = (long)n;
        sh->tf[i - 1] = x - n;
    }
}

static void shaper_reset(AcxShaper *sh, double position) {
    int i;
    for (i = 0; i < sh->n; i++) sh->buf[i] = position;
    sh->head = sh->n - 1;
    sh->output = position;
}

/* PositionShaper.step: the newest position p in, the shaped position out. */
static double shaper_step(AcxShaper *sh, double p) {
    int N = sh->n, k = sh->head + 1, i;
    double acc = 0.0, y;
    if (k == N) k = 0;
    sh->buf[k] = p;
    sh->head = k;
    for (i = 0; i < sh->ntaps; i++) {
        long j0 = k - sh->tn[i], j1 = j0 - 1; /* Python's negative indices wrap */
        double p0, p1;
        if (j0 < 0) j0 += N;
        if (j1 < 0) j1 += N;
        p0 = sh->buf[j0];
        p1 = sh->buf[j1];
        acc += sh->ta[i] * ((p - p0) + sh->tf[i] * (p0 - p1));
    }
    y = p - acc;
    sh->output = y;
    return y;
}

/* ScheduledNotch.step on the position (state q, r, u_prev of the axis). */
static double snotch_step(AcxAxis *e, double u, double omega, double zeta) {
    double d = e->damping, ic = tan(0.5 * omega * e->h) / omega, w2 = omega * omega;
    double q = e->q, r = e->r, m22 = 1.0 + 2.0 * d * omega * ic, det = m22 + w2 * ic * ic;
    double n1 = q + r * ic;
    double n2 = (1.0 - 2.0 * d * omega * ic) * r + w2 * ic * ((e->u_prev + u) - q);
    q = (m22 * n1 + ic * n2) / det;
    r = (n2 - w2 * ic * n1) / det;
    e->q = q, e->r = r, e->u_prev = u;
    return u + 2.0 * (zeta - d) * r / omega;
}

/* ------------------------------------------------------------ the schedule */
/* scipy.interpolate.CubicSpline(x, y, bc_type="not-a-knot") of one quantity (n > 3):
 * the slopes from the tridiagonal system scipy builds, solved without pivoting (it is
 * diagonally dominant on a geometric grid), then the coefficients per interval. */
static void spline(int n, const double *x, const double *y, int stride, double (*c)[12][4],
                   int q) {
    double dx[ACX_GRID], sl[ACX_GRID], lo[ACX_GRID], di[ACX_GRID], up[ACX_GRID], b[ACX_GRID];
    double s[ACX_GRID], d;
    int i;
    for (i = 0; i < n - 1; i++) {
        dx[i] = x[i + 1] - x[i];
        sl[i] = (y[stride * (i + 1)] - y[stride * i]) / dx[i];
    }
    d = x[2] - x[0];
    di[0] = dx[1];
    up[0] = d;
    b[0] = ((dx[0] + 2.0 * d) * dx[1] * sl[0] + dx[0] * dx[0] * sl[1]) / d;
    for (i = 1; i < n - 1; i++) {
        lo[i] = dx[i];
        di[i] = 2.0 * (dx[i - 1] + dx[i]);
        up[i] = dx[i - 1];
        b[i] = 3.0 * (dx[i] * sl[i - 1] + dx[i - 1] * sl[i]);
    }
    d = x[n - 1] - x[n - 3];
    lo[n - 1] = d;
    di[n - 1] = dx[n - 3];
    b[n - 1] = (dx[n - 2] * dx[n - 2] * sl[n - 3] + (2.0 * d + dx[n - 2]) * dx[n - 3] * sl[n - 2]) / d;
    for (i = 1; i < n; i++) { /* Thomas */
        double f = lo[i] / di[i - 1];
        di[i] -= f * up[i - 1];
        b[i] -= f * b[i - 1];
    }
    s[n - 1] = b[n - 1] / di[n - 1];
    for (i = n - 2; i >= 0; i--) s[i] = (b[i] - up[i] * s[i + 1]) / di[i];
    for (i = 0; i < n - 1; i++) {
        double t = (s[i] + s[i + 1] - 2.0 * sl[i]) / dx[i];
        c[i][q][0] = t / dx[i];
        c[i][q][1] = (sl[i] - s[i]) / dx[i] - t;
        c[i][q][2] = s[i];
        c[i][q][3] = y[stride * i];
    }
}

/* The designs on ngrid rope lengths from lo to hi (np.geomspace), their spline. */
static int schedule_init(AcxAxis *e, const AcParams *p, int which, int feedback, double lo,
                         double hi, char *why, size_t n) {
    double K = which ? p->K_y : p->K_x, T = which ? p->T_y : p->T_x;
    double D = which ? p->D_y : p->D_x, h = p->h;
    double y[ACX_GRID][12], a = log10(lo), step;
    int k, i, j, N = ACX_GRID;
    const char *axis = which ? "y" : "x";
    e->ngrid = N;
    e->lo = lo;
    e->hi = hi;
    step = (log10(hi) - a) / (double)(N - 1);
    for (k = 0; k < N; k++) {
        double L = k == 0 ? lo : (k == N - 1 ? hi : pow(10.0, (double)k * step + a));
        double A[16], B[4], M[25], E[25], F[4] = {0.0, 0.0, 0.0, 0.0}, Mcl[16];
        char sub[200];
        e->x[k] = log(L);
        ac_axis_matrices(K, T, L, p->g, D, p->m, A, B);
        if (feedback && ac_lqr(A, B, p->Q, p->R, F, NULL, NULL, sub, sizeof sub) != 0) {
            snprintf(why, n, "schedule_L: LQR of axis %s at L = %.6g m has no solution: %s", axis,
                     L, sub);
            return -1;
        }
        memset(M, 0, sizeof M);
        for (i = 0; i < 4; i++) {
            for (j = 0; j < 4; j++) M[5 * i + j] = A[4 * i + j] * h;
            M[5 * i + 4] = B[i] * h;
        }
        if (cm_expm(5, M, E) != 0) return fail(why, n, "control_period", h, "no zero-order hold");
        if (feedback) {
            for (i = 0; i < 4; i++)
                for (j = 0; j < 4; j++) Mcl[4 * i + j] = E[5 * i + j] - E[5 * i + 4] * F[j];
            if (!ac_schur4(Mcl)) {
                snprintf(why, n, "control_period = %.17g: sampled LQR loop of axis %s is unstable"
                         " at L = %.6g m (schedule_L)", h, axis, L);
                return -1;
            }
        }
        for (i = 0; i < 4; i++) y[k][i] = F[i];
        /* the swing rows: Ad[2, 1:], Bd[2], Ad[3, 1:], Bd[3] */
        y[k][4] = E[11], y[k][5] = E[12], y[k][6] = E[13], y[k][7] = E[14];
        y[k][8] = E[16], y[k][9] = E[17], y[k][10] = E[18], y[k][11] = E[19];
    }
    for (i = 0; i < 12; i++) spline(N, e->x, &y[0][i], 12, e->c, i);
    return 0;
}

/* _CubicTable.locate + at: quantities q0..q0+m-1 at rope length L into out. */
static void schedule_at(const AcxAxis *e, double L, int q0, int m, double *out) {
    double x = log(fmin(fmax(L, e->lo), e->hi)), d;
    int j = 0, i;
    while (j < e->ngrid && e->x[j] <= x) j++; /* bisect_right */
    j -= 1;
    if (j < 0) j = 0;
    if (j > e->ngrid - 2) j = e->ngrid - 2;
    d = x - e->x[j];
    for (i = 0; i < m; i++) {
        const double *c = e->c[j][q0 + i];
        out[i] = ((c[0] * d + c[1]) * d + c[2]) * d + c[3];
    }
}

/* ------------------------------------------------------------ build */
static int axis_ext_init(AcxAxis *e, AcAxis *ax, const AcParams *p, const AcxOptions *o,
                         int which, double L_design, char *why, size_t n) {
    double D = which ? p->D_y : p->D_x, a[3], t[3], w;
    int k;
    e->kind = o->shaper;
    if (e->kind == ACX_NOTCH && !p->notch) e->kind = ACX_NONE;
    e->shaped = e->kind >= ACX_ZV;
    e->D_m = D / p->m;
    e->g = p->g;
    e->vtol = o->ei_vtol;
    e->h = p->h;
    e->damping = 0.5;
    ax->use_notch = e->kind == ACX_NOTCH;
    e->snotch = o->schedule_L && e->kind == ACX_NOTCH;
    if (o->schedule_L) {
        double lo = 0.1, hi = 1.5 * p->L0; /* (params.L_min, 1.5 L0) */
        if (schedule_init(e, p, which, ax->feedback, lo, hi, why, n) != 0) return -1;
        if (!(sqrt(p->g / lo) * p->h < ACX_PI))
            return fail(why, n, "control_period", p->h, "must be < pi/omega at L_min (notch)");
    }
    if (e->shaped) {
        double L_long = o->schedule_L ? e->hi : L_design, longest;
        w = sqrt(e->g / L_long);
        k = impulses_at(e, w, e->D_m / (2.0 * L_long * L_long * w), a, t);
        if (k == 0) return fail(why, n, "ei_vtol", o->ei_vtol, "no EI shaper at this damping");
        longest = t[k - 1];
        e->sh.n = (int)ceil(1.0001 * longest / p->h) + 3;
        if (e->sh.n > ACX_HISTORY_MAX)
            return fail(why, n, "shaper", o->shaper, "delay too long for the C history (4096 ticks)");
        e->sh.max_delay = (double)(e->sh.n - 2) * p->h;
        w = sqrt(e->g / L_design);
        k = impulses_at(e, w, e->D_m / (2.0 * L_design * L_design * w), a, t);
        if (k == 0) return fail(why, n, "ei_vtol", o->ei_vtol, "no EI shaper at this damping");
        e->sh.ntaps = 0;
        shaper_set(&e->sh, p->h, k, a, t);
        if (e->sh.ntaps == 0) return fail(why, n, "design_L", L_design, "shaper longer than its history");
    }
    return 0;
}

static void axis_ext_reset(AcxAxis *e, AcAxis *ax, double p) {
    ac_axis_reset(ax, p);
    e->q = p, e->r = 0.0, e->u_prev = p, e->ps = p;
    if (e->shaped) shaper_reset(&e->sh, p);
    e->L_last = NAN;
}

int acx_init(AcxController *c, const AcParams *p, const AcxOptions *o, char *why, size_t n) {
    AcParams pd = *p;
    double L_design;
    memset(c, 0, sizeof *c);
    c->ext = o->shaper != ACX_NOTCH || o->schedule_L || o->design_L != 0.0 || o->keep_in;
    if (!c->ext) return ac_init(&c->base, p, why, n); /* the paper's controller */
    if (ac_check_params(p, why, n) != 0) return -1;
    if (!(o->shaper >= ACX_NOTCH && o->shaper <= ACX_EI))
        return fail(why, n, "shaper", o->shaper, "must be 0..4 (notch, none, zv, zvd, ei)");
    if (!(o->design_L >= 0.0)) return fail(why, n, "design_L", o->design_L, "must be > 0 (or 0 for L0)");
    if (o->design_L != 0.0 && !(o->design_L > 0.1)) /* the design is checked as an L0 */
        return fail(why, n, "design_L", o->design_L, "must be > L_min = 0.1 m (or 0 for L0)");
    if (!(o->ei_vtol > 0.0 && o->ei_vtol < 1.0)) return fail(why, n, "ei_vtol", o->ei_vtol, "must be in (0, 1)");
    if (!(o->L_scale > 0.0)) return fail(why, n, "L_scale", o->L_scale, "must be > 0");
    L_design = o->design_L == 0.0 ? p->L0 : o->design_L;
    pd.L0 = L_design; /* the fixed design (notch, gains, ZOH) at design_L */
    if (ac_init(&c->base, &pd, why, n) != 0) return -1;
    if (axis_ext_init(&c->x, &c->base.x, p, o, 0, L_design, why, n) != 0) return -1;
    if (axis_ext_init(&c->y, &c->base.y, p, o, 1, L_design, why, n) != 0) return -1;
    c->scheduled = o->schedule_L;
    c->L_lo = 0.1;
    c->L_hi = 1.5 * p->L0;
    c->L_scale = o->L_scale;
    c->L_schedule = L_design;
    c->T_z = p->T_z;
    c->keep_in = o->keep_in;
    if (o->keep_in) { /* reference.keep_in_box */
        const struct { const char *name; double v; } size[] = {
            {"x_size", o->x_size}, {"y_size", o->y_size}, {"z_size", o->z_size},
            {"load_radius", o->load_radius}, {"load_height", o->load_height}};
        const double sz[2] = {o->x_size, o->y_size};
        double r = o->load_radius, m = o->wall_margin, zh;
        size_t i;
        for (i = 0; i < sizeof size / sizeof size[0]; i++)
            if (!(size[i].v > 0.0)) return fail(why, n, size[i].name, size[i].v, "must be > 0");
        if (!(m >= 0.0)) return fail(why, n, "wall_margin", m, "must be >= 0");
        if (!(o->top_margin >= 0.0)) return fail(why, n, "top_margin", o->top_margin, "must be >= 0");
        for (i = 0; i < 2; i++) {
            double lo = r + m, hi = sz[i] - r - m;
            c->box[2 * i] = lo <= hi ? lo : 0.5 * sz[i];
            c->box[2 * i + 1] = lo <= hi ? hi : 0.5 * sz[i];
        }
        zh = o->z_size - o->load_height - o->top_margin;
        c->box[4] = 0.0;
        c->box[5] = zh > 0.0 ? zh : 0.0;
    }
    acx_reset(c);
    return 0;
}

void acx_reset(AcxController *c) {
    ac_reset(&c->base);
    if (!c->ext) return;
    axis_ext_reset(&c->x, &c->base.x, 0.0);
    axis_ext_reset(&c->y, &c->base.y, 0.0);
}

/* ------------------------------------------------------------ one tick */
static double axis_ext_step(AcxAxis *e, AcAxis *ax, int scheduled, double target, double p,
                            double v, double th, double om, double umax, double L) {
    const double *gains = ax->feedback ? ax->F : NULL, *model;
    double fixed[8], u_ff;
    ac_trap_set_target(&ax->traj, target);
    if (scheduled) {
        if (!(fabs(L - e->L_last) <= ACX_L_SCHEDULE_TOL)) { /* redesign once L moved */
            double w = e->w = sqrt(e->g / L);
            e->L_last = L;
            e->zeta = e->D_m / (2.0 * L * L * w);
            if (e->shaped) {
                double a[3], t[3];
                int k = impulses_at(e, w, e->zeta, a, t);
                if (k > 0) shaper_set(&e->sh, e->h, k, a, t);
            }
            schedule_at(e, L, 0, 4, e->gains);
            schedule_at(e, L, 4, 8, e->model);
        }
        gains = ax->feedback ? e->gains : NULL;
        model = e->model;
    } else {
        fixed[0] = ax->a21, fixed[1] = ax->a22, fixed[2] = ax->a23, fixed[3] = ax->b2;
        fixed[4] = ax->a31, fixed[5] = ax->a32, fixed[6] = ax->a33, fixed[7] = ax->b3;
        model = fixed;
    }
    if (e->shaped) {
        double ps_old = e->sh.output;
        ac_trap_step(&ax->traj);
        u_ff = (shaper_step(&e->sh, ax->traj.pos) - ps_old) / (e->h * ax->K);
    } else if (scheduled && e->snotch) {
        double ps;
        ac_trap_step(&ax->traj);
        ps = snotch_step(e, ax->traj.pos, e->w, e->zeta);
        u_ff = (ps - e->ps) / (e->h * ax->K);
        e->ps = ps;
    } else {
        double u_ref = ac_trap_step(&ax->traj) / ax->K;
        u_ff = ax->use_notch ? ac_notch_step(ax, u_ref) : u_ref;
    }
    return ac_axis_close(ax, u_ff, p, v, th, om, umax, gains, model);
}

void acx_step(AcxController *c, const double target[3], const AcMeas *m, double L) {
    AcController *b = &c->base;
    double tx = target[0], ty = target[1], tz = target[2], zr, v0, u_z, Ls = 0.0;
    AcTrap *zt = &b->z;
    if (!c->ext) {
        ac_step(b, target, m);
        return;
    }
    if (!b->initialised) {
        axis_ext_reset(&c->x, &b->x, m->x_t);
        axis_ext_reset(&c->y, &b->y, m->y_t);
        ac_trap_reset(zt, m->z_load);
        b->initialised = 1;
    }
    if (c->keep_in) { /* reference._clamp_target: min(max(t, lo), hi) */
        tx = fmin(fmax(tx, c->box[0]), c->box[1]);
        ty = fmin(fmax(ty, c->box[2]), c->box[3]);
        tz = fmin(fmax(tz, c->box[4]), c->box[5]);
    }
    if (c->scheduled) {
        Ls = L * c->L_scale;
        Ls = Ls < c->L_lo ? c->L_lo : (Ls > c->L_hi ? c->L_hi : Ls);
        c->L_schedule = Ls;
    }
    b->u[0] = axis_ext_step(&c->x, &b->x, c->scheduled, tx, m->x_t, m->vx_t, m->alpha,
                            m->dalpha, b->umax, Ls);
    b->u[1] = axis_ext_step(&c->y, &b->y, c->scheduled, ty, m->y_t, m->vy_t, m->beta, m->dbeta,
                            b->umax, Ls);
    /* the hoist (AntiSwayController._step_hoist), the lag inverted with keep_in */
    ac_trap_set_target(zt, tz);
    zr = zt->pos;
    v0 = c->keep_in ? ac_trap_velocity(zt) : 0.0;
    u_z = ac_trap_step(zt) * b->kz_inv + b->z_gain * (zr - m->z_load);
    if (c->keep_in) u_z += c->T_z * (ac_trap_velocity(zt) - v0) / b->h * b->kz_inv;
    b->u[2] = ac_clip(u_z, b->umax);
    b->ticks += 1;
}
