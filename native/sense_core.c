/*
 * sense_core.c -- the sensor's cone ray casts and the obstacle recognizer's update in C.
 *
 * Written for crane-cosim. crane_components/ccore_sense.py compiles this file into
 * its own shared library and calls it through ctypes. The Python implementations
 * (crane_components/uss.py: UltrasonicArray.true_ranges and first_hits;
 * crane_components/recognition.py: ObstacleRecognizer.update) are the reference:
 * these functions perform the same floating-point operations in the same order
 * (compiled with -ffp-contract=off), so they give the same doubles. Minima and
 * maxima are exact in any order; only the order of the arithmetic matters.
 *
 * Everything designed once (the rays' unit directions, the fan's floor ranges and
 * hull boxes, the recognizer's tolerances) comes from the Python side; all arrays
 * belong to Python (numpy) and are passed as pointers.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

/* numpy's minimum / maximum for values that are never NaN here */
static double mn(double a, double b) { return a <= b ? a : b; }
static double mx(double a, double b) { return a >= b ? a : b; }

/* ------------------------------------------------------------------ ray casts */

/* Distance from o along the unit ray d to the first of the boxes lo[b], hi[b]
 * (b with use[b] != 0, or all when use is NULL) or the floor z = 0: the slab method of
 * uss.first_hits, inf when nothing is hit, 0 from inside a box. */
static double first_hit(const double *o, const double *d, const double *lo, const double *hi,
                        long nb, const unsigned char *use) {
    double t = INFINITY, tb_min = INFINITY;
    long b;
    int c, any = 0;
    if (o[2] >= 0.0 && d[2] < 0.0) t = -o[2] / d[2];
    for (b = 0; b < nb; b++) {
        double tmin = 0.0, tmax = 0.0, tb;
        if (use && !use[b]) continue;
        any = 1;
        for (c = 0; c < 3; c++) {
            double t1, t2;
            const double l = lo[3 * b + c], h = hi[3 * b + c];
            if (d[c] == 0.0) {
                t1 = (o[c] >= l && o[c] <= h) ? -INFINITY : INFINITY;
                t2 = INFINITY;
            } else {
                const double inv = 1.0 / d[c];
                t1 = (l - o[c]) * inv;
                t2 = (h - o[c]) * inv;
            }
            if (c == 0) {
                tmin = mn(t1, t2);
                tmax = mx(t1, t2);
            } else {
                tmin = mx(tmin, mn(t1, t2));
                tmax = mn(tmax, mx(t1, t2));
            }
        }
        tmin = mx(tmin, 0.0);
        tb = tmax >= tmin ? tmin : INFINITY;
        tb_min = mn(tb_min, tb);
    }
    return any ? mn(t, tb_min) : t;
}

/* UltrasonicArray.true_ranges: per sensor s (n sensors of m rays d[s][i][3]) the
 * nearest first hit over its rays from o. floor_ranges[s]: the rays' floor distances
 * (their minimum per sensor). hull: per sensor the box around its rays' segments up
 * to the floor as offsets from o, lower (n x 3) then upper (n x 3); NULL when some
 * ray misses the floor (then every ray against every box). use: scratch of nb bytes. */
void ss_true_ranges(const double *o, const double *d, long n, long m,
                    const double *floor_ranges, const double *hull, const double *lo,
                    const double *hi, long nb, unsigned char *use, double *out) {
    long s, i, b;
    int c;
    if (nb == 0) {
        memcpy(out, floor_ranges, (size_t)n * sizeof(double));
        return;
    }
    if (hull == NULL) {
        for (s = 0; s < n; s++) {
            double t = INFINITY;
            for (i = 0; i < m; i++) t = mn(t, first_hit(o, d + 3 * (s * m + i), lo, hi, nb, NULL));
            out[s] = t;
        }
        return;
    }
    /* the boxes that meet some sensor's hull (1e-9 m wider), and which sensors meet one */
    memset(use, 0, (size_t)nb);
    for (s = 0; s < n; s++) {
        int meets_any = 0;
        for (b = 0; b < nb; b++) {
            int meets = 1;
            for (c = 0; c < 3; c++) {
                const double s_lo = o[c] + hull[3 * s + c] - 1e-9;
                const double s_hi = o[c] + hull[3 * (n + s) + c] + 1e-9;
                if (!(s_lo <= hi[3 * b + c] && s_hi >= lo[3 * b + c])) meets = 0;
            }
            if (meets) {
                use[b] = 1;
                meets_any = 1;
            }
        }
        out[s] = meets_any ? -1.0 : floor_ranges[s]; /* -1: cast below */
    }
    for (s = 0; s < n; s++) {
        double t = INFINITY;
        if (out[s] != -1.0) continue;
        for (i = 0; i < m; i++) t = mn(t, first_hit(o, d + 3 * (s * m + i), lo, hi, nb, use));
        out[s] = t;
    }
}

/* numpy's clip(a, lo, hi) */
static double clip(double a, double lo, double hi) {
    a = a > lo ? a : lo;
    return a < hi ? a : hi;
}

static double quantise(double a, double res) { return res > 0.0 ? rint(a / res) * res : a; }

/* UltrasonicArray.measure after the casts: n true ranges t [m] and the draws of this
 * reading (noise: standard normal; drop, hit, frac: uniform on [0, 1); hit and frac
 * only read when spurious_prob > 0) into the readings out [m] and valid (0 / 1).
 * cfg: r_min r_max resolution noise_std dropout_prob spurious_prob. dead: one byte
 * per sensor (1: dead) or NULL. */
void ss_reading(const double *t, const double *noise, const double *drop, const double *hit,
                const double *frac, const unsigned char *dead, long n, const double *cfg,
                double *out, unsigned char *valid) {
    const double r_min = cfg[0], r_max = cfg[1], res = cfg[2], sd = cfg[3];
    long s;
    for (s = 0; s < n; s++) {
        const int echo = t[s] <= r_max;
        const double r = clip(quantise((echo ? t[s] : r_max) + sd * noise[s], res), r_min, r_max);
        int v = echo && drop[s] >= cfg[4] && r < r_max;
        double o = v ? r : r_max;
        if (cfg[5] > 0.0) {
            const double fake = clip(quantise(r_min + frac[s] * (o - r_min), res), r_min, r_max);
            if (hit[s] < cfg[5] && fake < r_max) {
                o = fake;
                v = 1;
            }
        }
        if (dead && dead[s]) {
            o = r_max;
            v = 0;
        }
        out[s] = o;
        valid[s] = (unsigned char)v;
    }
}

/* ------------------------------------------------------------------ recognition */

/* The recognizer's constants, in this order (rc_update's geo). */
enum {
    G_FINE, G_X_SIZE, G_Y_SIZE, G_Z_SIZE, G_H, G_SIN_STEEP, G_R_MAX, G_FREE_MARGIN,
    G_REFUTE_TOL, G_FLOOR_TOL, G_CREEP, G_COUNT_
};
/* The sizes (rc_update's dims). */
enum { D_COUNT, D_N_FREE, D_N_DENSE, D_NX, D_NY, D_K, D_FLOOR_IN_RANGE, D_COUNT_ };
/* The arrays (rc_update's arr). */
enum {
    A_CEIL, A_SOFT, A_NEED, A_OCC, A_HARD, A_STATE, A_HEIGHT, A_BOUND, A_SILENT,
    A_FINE_MARK, A_FINE_LIST, A_CELL_MARK, A_CELL_LIST, A_CREEP, A_PX, A_PY, A_PV, A_PM,
    A_COUNT_
};
/* The creep reference (arr[A_CREEP], doubles): valid, r0, r1, samples stored (-1: not
 * yet), capacity, samples needed, heading, then free_end and use_free of each sensor. */
enum { C_VALID, C_R0, C_R1, C_N, C_CAP, C_NEED, C_HEADING, C_KEY };

typedef struct {
    double *ceil, *soft, *need, *occ, *hard;
    long nxf, nyf;
    unsigned char *fmark;
    long *flist, nf; /* the fine cells changed by this reading, each once */
} Fine;

static void changed(Fine *F, long f) {
    if (!F->fmark[f]) {
        F->fmark[f] = 1;
        F->flist[F->nf++] = f;
    }
}

/* ObstacleRecognizer._drop_refuted_at for the fine cells flist[from..nf) */
static void drop_refuted(Fine *F, long from, double tol) {
    long q;
    for (q = from; q < F->nf; q++) {
        const long f = F->flist[q];
        const double top = F->ceil[f] + tol;
        if (F->soft[f] > top) F->soft[f] = -INFINITY;
        if (F->need[f] > top) {
            F->need[f] = INFINITY;
            F->occ[f] = -INFINITY;
        }
    }
}

/* The flat fine-cell index of (x, y), or -1 outside the workspace (_inside_index). */
static long fine_index(const double *g, const Fine *F, double x, double y) {
    long i, j;
    if (!(x >= 0.0 && x <= g[G_X_SIZE] && y >= 0.0 && y <= g[G_Y_SIZE])) return -1;
    i = (long)(x / g[G_FINE]); /* x >= 0: truncation is numpy's floor */
    j = (long)(y / g[G_FINE]);
    if (i > F->nxf - 1) i = F->nxf - 1;
    if (j > F->nyf - 1) j = F->nyf - 1;
    return i * F->nyf + j;
}

/* Lower the ceiling of the fine cell of the sample at offset (px, py) from (o0, o1). */
static void apply_free(const double *g, Fine *F, double o0, double o1, double px, double py,
                       double v) {
    const long f = fine_index(g, F, o0 + px, o1 + py);
    if (f >= 0 && v < F->ceil[f]) {
        F->ceil[f] = v;
        changed(F, f);
    }
}

/* Distance of (x, y) to the nearest fine-cell boundary or workspace edge [m] (_margins;
 * outside the workspace the distance to its edge, a lower bound, is enough). */
static double margin(const double *g, double x, double y) {
    const double c = g[G_FINE];
    double m = mn(mn(fabs(x), fabs(x - g[G_X_SIZE])), mn(fabs(y), fabs(y - g[G_Y_SIZE])));
    if (x >= 0.0) {
        const double q = x / c;
        m = mn(m, fabs(q - (double)(long)(q + 0.5)) * c);
    }
    if (y >= 0.0) {
        const double q = y / c;
        m = mn(m, fabs(q - (double)(long)(q + 0.5)) * c);
    }
    return m;
}

/* Every free-ray sample (_free_rays, _fan_rays, the free part of update):
 * min(t0 + step j, fe) d of every free ray, j up to the first that reaches fe and
 * below the fan-wide count nj, where it lies below the workspace top. apply: each
 * lowers the ceiling of its fine cell from the origin (o0, o1); else the samples'
 * offsets and values are stored in the creep arrays (as many as fit). Returns the
 * number of samples. */
static long free_samples(const double *g, const long *dims, Fine *F, void **arr,
                         const double *dfree, const double *free_end,
                         const unsigned char *use_free, double o0, double o1, int apply) {
    const long nb = dims[D_COUNT], n = dims[D_N_FREE];
    const double H = g[G_H], zmax = g[G_Z_SIZE] + 1e-9, step = g[G_FINE];
    double *px = arr[A_PX], *py = arr[A_PY], *pv = arr[A_PV];
    const long cap = (long)((double *)arr[A_CREEP])[C_CAP];
    double span_max = 0.0;
    long b, i, j, nj, q = 0;
    int first = 1;
    /* the fan-wide sample count: ceil(largest span / step) + 1 */
    for (b = 0; b < nb; b++) {
        const double fe = free_end[b];
        double span = 0.0;
        if (!use_free[b]) continue;
        for (i = 0; i < n; i++) {
            const double dz = dfree[3 * (b * n + i) + 2];
            double t0 = H > zmax ? (dz < 0.0 ? (zmax - H) / dz : INFINITY) : 0.0;
            t0 = mn(t0, fe);
            span = i == 0 ? fe - t0 : mx(span, fe - t0);
        }
        span_max = first ? span : mx(span_max, span);
        first = 0;
    }
    nj = (long)ceil(span_max / step) + 1;
    for (b = 0; b < nb; b++) {
        const double fe = free_end[b];
        if (!use_free[b]) continue;
        for (i = 0; i < n; i++) {
            const double *d = dfree + 3 * (b * n + i);
            double t0 = H > zmax ? (d[2] < 0.0 ? (zmax - H) / d[2] : INFINITY) : 0.0;
            t0 = mn(t0, fe);
            for (j = 0; j < nj; j++) {
                const double tj = t0 + step * (double)j;
                const double t = mn(tj, fe);
                const double z = H + t * d[2];
                if (z <= zmax) {
                    if (apply) {
                        apply_free(g, F, o0, o1, t * d[0], t * d[1], mx(z, 0.0));
                    } else if (q < cap) {
                        px[q] = t * d[0];
                        py[q] = t * d[1];
                        pv[q] = mx(z, 0.0);
                    }
                    q++;
                }
                if (t == fe) break; /* the first sample at fe: later ones repeat it */
            }
        }
    }
    return q;
}

/* The creeping shortcut (ObstacleRecognizer._free_points): while the free lengths and
 * the bearing are those of the reading last applied in full (the reference) and the
 * sensors have moved by less than G_CREEP since, a sample whose margin (at the
 * reference) exceeds the shift (+ 1e-12 m for rounding) is in the fine cell, and has
 * the inside flag, it had then: it cannot lower that cell's ceiling again (ceilings
 * only go down). Only the others are applied. The reference's samples and margins are
 * stored at its first creeping reading. Returns 1 if it applied the reading so. */
static int free_creep(const double *g, const long *dims, Fine *F, void **arr,
                      const double *dfree, double h, const double *free_end,
                      const unsigned char *use_free, double o0, double o1) {
    double *cr = arr[A_CREEP], *pm = arr[A_PM];
    const double *px = arr[A_PX], *py = arr[A_PY], *pv = arr[A_PV];
    const long nb = dims[D_COUNT];
    double shift;
    long b, q, n;
    if (cr[C_VALID] == 0.0 || cr[C_HEADING] != h) return 0;
    for (b = 0; b < nb; b++)
        if (cr[C_KEY + b] != free_end[b] || cr[C_KEY + nb + b] != (double)use_free[b]) return 0;
    shift = mx(fabs(o0 - cr[C_R0]), fabs(o1 - cr[C_R1]));
    if (!(shift < g[G_CREEP])) return 0;
    if (cr[C_N] < 0.0) { /* the first creeping reading: store the samples, their margins */
        n = free_samples(g, dims, F, arr, dfree, free_end, use_free, 0.0, 0.0, 0);
        cr[C_NEED] = (double)n;
        if (n > (long)cr[C_CAP]) { /* no room (the caller makes more): no shortcut */
            cr[C_VALID] = 0.0;
            return 0;
        }
        for (q = 0; q < n; q++) pm[q] = margin(g, cr[C_R0] + px[q], cr[C_R1] + py[q]);
        cr[C_N] = (double)n;
    }
    n = (long)cr[C_N];
    for (q = 0; q < n; q++)
        if (pm[q] <= shift + 1e-12) apply_free(g, F, o0, o1, px[q], py[q], pv[q]);
    return 1;
}

/* Free volume: the creeping shortcut, or every sample applied and this reading the new
 * reference (its samples not stored yet). */
static void free_rays(const double *g, const long *dims, Fine *F, void **arr, double h,
                      const double *dfree, const double *free_end,
                      const unsigned char *use_free, double o0, double o1) {
    double *cr = arr[A_CREEP];
    long b;
    const long nb = dims[D_COUNT];
    if (free_creep(g, dims, F, arr, dfree, h, free_end, use_free, o0, o1)) return;
    free_samples(g, dims, F, arr, dfree, free_end, use_free, o0, o1, 1);
    cr[C_VALID] = 1.0;
    cr[C_R0] = o0;
    cr[C_R1] = o1;
    cr[C_N] = -1.0;
    cr[C_HEADING] = h;
    for (b = 0; b < nb; b++) {
        cr[C_KEY + b] = free_end[b];
        cr[C_KEY + nb + b] = (double)use_free[b];
    }
}

/* Echoes (_cap, _caps, the echo part of update): the cap of each echoing sensor at
 * its range, attributed to every cap point free evidence does not rule out. */
static void echo_caps(const double *g, const long *dims, Fine *F, const double *ddense,
                      const double *r, double o0, double o1) {
    const long nb = dims[D_COUNT], n = dims[D_N_DENSE];
    const double H = g[G_H], tol = g[G_REFUTE_TOL], top_z = g[G_Z_SIZE] + 1e-9;
    long b, i;
    for (b = 0; b < nb; b++) {
        const double rb = r[b];
        double z_e = H - rb * g[G_SIN_STEEP];
        int any_cand = 0;
        if (!(rb < g[G_R_MAX])) continue;
        if (0.0 > z_e) z_e = 0.0; /* Python's max(z_e, 0.0) */
        /* first pass: is some cap point a reflector candidate? (else the echo is hard) */
        for (i = 0; i < n && !any_cand; i++) {
            const double *d = ddense + 3 * (b * n + i);
            const double cz = H + rb * d[2];
            const long f = fine_index(g, F, o0 + rb * d[0], o1 + rb * d[1]);
            if (f >= 0 && cz <= top_z && F->ceil[f] >= mx(cz, z_e) - tol) any_cand = 1;
        }
        for (i = 0; i < n; i++) {
            const double *d = ddense + 3 * (b * n + i);
            const double cz = H + rb * d[2];
            const double need = mx(cz, z_e);
            const long f = fine_index(g, F, o0 + rb * d[0], o1 + rb * d[1]);
            double ce;
            int moved = 0;
            if (f < 0 || !(cz <= top_z)) continue;
            ce = F->ceil[f];
            if (ce >= z_e - tol && z_e > F->soft[f]) { /* height layer */
                F->soft[f] = z_e;
                moved = 1;
            }
            if (ce >= need - tol) { /* occupancy layer */
                if (need < F->need[f]) {
                    F->need[f] = need;
                    moved = 1;
                }
                if (z_e > F->occ[f]) {
                    F->occ[f] = z_e;
                    moved = 1;
                }
            }
            if (!any_cand && z_e > F->hard[f]) { /* the map contradicts the whole cap */
                F->hard[f] = z_e;
                moved = 1;
            }
            if (moved) changed(F, f);
        }
    }
}

/* ObstacleRecognizer._refresh_cells for the grid cells containing the changed fine cells. */
static void refresh_cells(const double *g, const long *dims, Fine *F, void **arr) {
    const long nx = dims[D_NX], ny = dims[D_NY], k = dims[D_K];
    const double tol = g[G_REFUTE_TOL], ftol = g[G_FLOOR_TOL];
    unsigned char *cmark = arr[A_CELL_MARK];
    long *clist = arr[A_CELL_LIST];
    signed char *state = arr[A_STATE];
    double *height = arr[A_HEIGHT], *bound = arr[A_BOUND];
    long q, nc = 0, a, bb;
    (void)nx;
    for (q = 0; q < F->nf; q++) {
        const long f = F->flist[q];
        const long cell = (f / F->nyf / k) * ny + (f % F->nyf) / k;
        F->fmark[f] = 0;
        if (!cmark[cell]) {
            cmark[cell] = 1;
            clist[nc++] = cell;
        }
    }
    for (q = 0; q < nc; q++) {
        const long cell = clist[q], ci = cell / ny, cj = cell % ny;
        double hmax = -INFINITY, cmin = INFINITY, lower;
        int occ = 0, first = 1;
        cmark[cell] = 0;
        for (a = 0; a < k; a++) {
            for (bb = 0; bb < k; bb++) {
                const long f = (ci * k + a) * F->nyf + cj * k + bb;
                const double ce = F->ceil[f], hd = F->hard[f];
                const double occ_h = mn(F->occ[f], ce + tol);
                const double h = mx(mx(F->soft[f], occ_h), hd);
                if (occ_h > ftol || hd > ftol) occ = 1;
                hmax = first ? h : mx(hmax, h);
                cmin = first ? ce : mn(cmin, ce);
                first = 0;
            }
        }
        lower = occ ? hmax : -INFINITY;
        if (lower > ftol) {
            state[cell] = 2; /* OCCUPIED */
            height[cell] = lower;
        } else {
            state[cell] = cmin <= ftol ? 1 : 0; /* FREE : UNKNOWN */
            height[cell] = 0.0;
        }
        bound[cell] = cmin + tol;
    }
}

/* One reading (ObstacleRecognizer.update after its input checks): r, the count
 * ranges [m]; o0, o1 the sensors' origin [m]; h the bearing [rad]; dfree, ddense the
 * unit rays of the free and the cap patterns (count x n x 3). Updates the evidence, the silent
 * counters and the grid cells that changed. Returns 0, or 1 (nothing changed) if
 * a range is not finite or < 0. */
int rc_update(const double *geo, const long *dims, void **arr, const double *r, double o0,
              double o1, double h, const double *dfree, const double *ddense) {
    const long nb = dims[D_COUNT];
    long b, *silent = arr[A_SILENT];
    double free_end[64];
    unsigned char use_free[64];
    Fine F;
    if (nb > 64) return 2;
    for (b = 0; b < nb; b++)
        if (!isfinite(r[b]) || r[b] < 0.0) return 1;
    F.ceil = arr[A_CEIL];
    F.soft = arr[A_SOFT];
    F.need = arr[A_NEED];
    F.occ = arr[A_OCC];
    F.hard = arr[A_HARD];
    F.nxf = dims[D_NX] * dims[D_K];
    F.nyf = dims[D_NY] * dims[D_K];
    F.fmark = arr[A_FINE_MARK];
    F.flist = arr[A_FINE_LIST];
    F.nf = 0;
    for (b = 0; b < nb; b++) {
        const int echo = r[b] < geo[G_R_MAX];
        silent[b] = echo ? 0 : silent[b] + 1;
        free_end[b] = (echo ? r[b] : geo[G_R_MAX]) - geo[G_FREE_MARGIN];
        use_free[b] = (echo || !dims[D_FLOOR_IN_RANGE]) && free_end[b] > 0.0;
    }
    for (b = 0; b < nb && !use_free[b]; b++) {
    }
    if (b < nb) {
        free_rays(geo, dims, &F, arr, h, dfree, free_end, use_free, o0, o1);
        drop_refuted(&F, 0, geo[G_REFUTE_TOL]);
    }
    echo_caps(geo, dims, &F, ddense, r, o0, o1);
    /* again over every changed cell: a cell the free rays changed may have moved in
     * the echoes too; for the others it finds nothing more to drop */
    drop_refuted(&F, 0, geo[G_REFUTE_TOL]);
    refresh_cells(geo, dims, &F, arr);
    return 0;
}
