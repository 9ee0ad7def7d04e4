/* mepp2_window.c: MSDM2's windows as Lavoué's MEPP2 walks them (spec §6, "MEPP2 window").
 *
 * The numpy reference is blender_addon/core/mepp2_window.py; its docstring
 * gives the rules (the direction test, the two clipping functions) and why
 * the window is a set that does not depend on the walk's order. MEPP2 walks
 * each radius separately; here one walk serves every radius of a call
 * (ascending), giving the same sets: a half-edge inside the sphere of one
 * radius is inside every larger one (the clipping parameter grows with the
 * radius, rounding included), so the window of radius r_j is the closure,
 * under r_j's rule, of the window of r_{j-1}. Stage j walks that closure
 * depth-first and handles each new vertex's half-edges for radii j and up;
 * every vertex of the largest window is scanned once.
 *
 * C99, libm only, no globals: every call works in the caller's scratch, so
 * threads run it at once on disjoint blocks of centres, each with its own
 * scratch. Inputs are checked by the Python side (core/native/mepp2.py).
 *
 * Entry points (declared, and documented, in roughness_kernel.h):
 *
 *   int32_t mw_version(void);
 *       MW_VERSION; the binding refuses a library whose value differs.
 *
 *   void mw_curvature_tensors(int64_t n, const int64_t *indptr, const int32_t *indices,
 *                             const int32_t *hedge, const double *pos, const double *edge_t,
 *                             const double *radii, int32_t nr, const int64_t *sources,
 *                             int64_t count, double *out, int64_t *mark, int64_t *epoch,
 *                             int32_t *stacks, int32_t *seen);
 *       For each centre sources[i] and radius radii[j], the sum over the used
 *       half-edges of its window (curvature clipping) of t * edge_t[hedge[k]]
 *       (6 doubles, the upper triangle), into out[6 (nr i + j) ..]; not
 *       divided by pi r^2.
 *
 *   int32_t mw_local_scores(int64_t n, const int64_t *indptr, const int32_t *indices,
 *                           const double *pos, const double *matched, const double *x,
 *                           const double *y, const double *radii, int32_t nr,
 *                           const int64_t *sources, int64_t count, double *out, int64_t *mark,
 *                           int64_t *epoch, int32_t *stacks, int32_t *seen, double *members,
 *                           int64_t capacity);
 *       For each centre sources[i] and scale j, MSDM2's local score over its
 *       statistics window of radius radii[j] (statistics clipping), into
 *       out[nr i + j]. x, y (N x nr): the sampled and the matched curvature
 *       of each scale; matched (N x 3): the closest points. Returns 0, or
 *       MW_MEMBERS_FULL when a window has more than `capacity` members (the
 *       caller grows the buffer and calls again; out is then incomplete).
 *
 * radii: 1 to MW_MAX_SCALES values, ascending. Scratch, per thread: mark (n
 * int64, zero at first, never cleared: a walk stamps it with STAMP * ++*epoch
 * plus its state), epoch (1 int64, zero at first), stacks (nr n int32: one
 * per stage, a vertex enters each at most once), seen (n int32), members
 * (5 capacity doubles).
 */

#include <math.h>
#include <stdint.h>

#include "roughness_kernel.h"

#define MW_VERSION 1
#define MW_MAX_SCALES 8
/* mark[v] - base, base = 16 * stamp: the smallest radius known to hold v (3 bits), and whether v was handled. */
#define LEVEL 7
#define HANDLED 8
#define STAMP 16
#define MW_MEMBERS_FULL 1
#define CLIP_CURVATURE 0
#define CLIP_STATISTICS 1

RK_EXPORT int32_t mw_version(void) { return MW_VERSION; }


static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* The clipping parameter of an edge vec starting at p, w = p - o, from a = vec.vec, b = 2 vec.w, ww = w.w (they do
 * not depend on the radius); *inside and *zero as in the Python clip(). */
static double clip(double a, double b, double ww, double radius, int rule, int *inside, int *zero) {
    double c = ww - radius * radius;
    double delta = b * b - 4.0 * a * c;
    double t1;
    *zero = a == 0.0;
    *inside = 0;
    if (rule == CLIP_CURVATURE) {
        if (*zero) {
            *inside = 1;
            return 1.0;
        }
        if (delta < 0.0) return 1.0;
        t1 = (-b + sqrt(delta)) / (2.0 * a);
        if (t1 >= 1.0) {
            *inside = 1;
            return 1.0;
        }
        return t1;
    }
    if (*zero || delta < 0.0) return 1.0;
    t1 = (-b + sqrt(delta)) / (2.0 * a);
    if (t1 < 0.0) return 1.0;
    if (t1 >= 1.0) {
        *inside = 1;
        return 1.0;
    }
    return t1 < 1e-16 ? 0.01 : t1;
}

/* What a walk feeds: the curvature's tensor sums, or the statistics' members. */
typedef struct {
    int rule;
    /* curvature */
    const double *edge_t;
    const int32_t *hedge;
    double acc[MW_MAX_SCALES][6];
    /* statistics */
    const double *pos, *matched, *xs, *ys;
    int32_t nr;
    const double *o, *om;
    double inv[MW_MAX_SCALES];
    double *members;
    int64_t count, capacity;
    double sums[MW_MAX_SCALES][4]; /* per scale: sum w1, sum w2, sum w1 x1, sum w2 x2 */
} sink_t;

/* A member of scale j: its two curvatures and weights, from its points p1 (sampled side) and p2 (matched). */
static int put_member(sink_t *k, int32_t j, double x1, double x2, const double *p1, const double *p2) {
    double d1[3] = {p1[0] - k->o[0], p1[1] - k->o[1], p1[2] - k->o[2]};
    double d2[3] = {p2[0] - k->om[0], p2[1] - k->om[1], p2[2] - k->om[2]};
    double *m;
    if (k->count == k->capacity) return MW_MEMBERS_FULL;
    m = k->members + 5 * k->count++;
    m[0] = (double)j;
    m[1] = x1;
    m[2] = x2;
    m[3] = exp(-dot3(d1, d1) * k->inv[j]);
    m[4] = exp(-dot3(d2, d2) * k->inv[j]);
    k->sums[j][0] += m[3];
    k->sums[j][1] += m[4];
    k->sums[j][2] += x1 * m[3];
    k->sums[j][3] += x2 * m[4];
    return 0;
}

/* Half-edge k = a -> b crosses the sphere of radius j with parameter t (or is kept whole, or has zero length). */
static int crossing(sink_t *k, int32_t j, int64_t a, int64_t b, int64_t he, double t, int zero) {
    if (k->rule == CLIP_CURVATURE) {
        const double *et = k->edge_t + 6 * (int64_t)k->hedge[he];
        for (int c = 0; c < 6; c++) k->acc[j][c] += t * et[c];
        return 0;
    } else {
        int32_t nr = k->nr;
        const double *pa = k->pos + 3 * a, *pb = k->pos + 3 * b;
        const double *ma = k->matched + 3 * a, *mb = k->matched + 3 * b;
        double xa = k->xs[a * nr + j], xb = k->xs[b * nr + j], ya = k->ys[a * nr + j], yb = k->ys[b * nr + j];
        double p1[3], p2[3];
        if (zero) return put_member(k, j, xb, yb, pb, mb);
        for (int c = 0; c < 3; c++) {
            p1[c] = pa[c] + t * (pb[c] - pa[c]);
            p2[c] = ma[c] + t * (mb[c] - ma[c]);
        }
        return put_member(k, j, (1.0 - t) * xa + t * xb, (1.0 - t) * ya + t * yb, p1, p2);
    }
}

/* Half-edge he = a -> b stays inside the spheres of radius j and up. */
static void inside_from(sink_t *k, int32_t j, int32_t nr, int64_t he) {
    if (k->rule == CLIP_CURVATURE) {
        const double *et = k->edge_t + 6 * (int64_t)k->hedge[he];
        for (int32_t jj = j; jj < nr; jj++)
            for (int c = 0; c < 6; c++) k->acc[jj][c] += et[c];
    }
}

/* The walk from s for every radius; returns the number of vertices in seen (s first), or -1 if the sink is full. */
static int64_t walk(sink_t *k, int64_t n, const int64_t *indptr, const int32_t *indices, const double *pos,
                    const double *radii, int32_t nr, int64_t s, int64_t *mark, int64_t base, int32_t *stacks,
                    int32_t *seen) {
    const double *o = pos + 3 * s;
    int64_t tops[MW_MAX_SCALES] = {0};
    int64_t nseen = 0;
    mark[s] = base;
    stacks[tops[0]++] = (int32_t)s;
    for (int32_t j = 0; j < nr; j++) {
        int32_t *stack = stacks + j * n;
        while (tops[j]) {
            int64_t a = stack[--tops[j]];
            const double *pa = pos + 3 * a;
            double w[3] = {pa[0] - o[0], pa[1] - o[1], pa[2] - o[2]};
            if ((mark[a] - base) & HANDLED) continue;
            mark[a] = base + HANDLED + j;
            seen[nseen++] = (int32_t)a;
            for (int64_t he = indptr[a]; he < indptr[a + 1]; he++) {
                int64_t b = indices[he];
                const double *pb = pos + 3 * b;
                double vec[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
                double vw = dot3(vec, w), vv, ww;
                if (a != s && !(vw > 0.0)) continue;
                vv = dot3(vec, vec);
                ww = dot3(w, w);
                for (int32_t jj = j; jj < nr; jj++) {
                    int inside, zero;
                    double t = clip(vv, 2.0 * vw, ww, radii[jj], k->rule, &inside, &zero);
                    if (inside) {
                        int64_t st = mark[b] - base;
                        if (mark[b] < base || (!(st & HANDLED) && (st & LEVEL) > jj)) {
                            mark[b] = base + jj;
                            stacks[jj * n + tops[jj]++] = (int32_t)b;
                        }
                        inside_from(k, jj, nr, he);
                        break;
                    }
                    if (crossing(k, jj, a, b, he, t, zero)) return -1;
                }
            }
        }
    }
    return nseen;
}

RK_EXPORT void mw_curvature_tensors(int64_t n, const int64_t *indptr, const int32_t *indices, const int32_t *hedge,
                          const double *pos, const double *edge_t, const double *radii, int32_t nr,
                          const int64_t *sources, int64_t count, double *out, int64_t *mark, int64_t *epoch,
                          int32_t *stacks, int32_t *seen) {
    sink_t k;
    k.rule = CLIP_CURVATURE;
    k.edge_t = edge_t;
    k.hedge = hedge;
    for (int64_t i = 0; i < count; i++) {
        for (int32_t j = 0; j < nr; j++)
            for (int c = 0; c < 6; c++) k.acc[j][c] = 0.0;
        walk(&k, n, indptr, indices, pos, radii, nr, sources[i], mark, STAMP * ++*epoch, stacks, seen);
        for (int32_t j = 0; j < nr; j++)
            for (int c = 0; c < 6; c++) out[6 * (nr * i + j) + c] = k.acc[j][c];
    }
}

/* MSDM2's local score of scale j from the members tagged j (two passes, as MEPP2: the first one's sums were
 * taken as the members came). */
static double local_score(const sink_t *k, int32_t j) {
    double s1 = k->sums[j][0], s2 = k->sums[j][1];
    double mu1 = k->sums[j][2] / s1, mu2 = k->sums[j][3] / s2;
    double v1 = 0, v2 = 0, cov = 0;
    double var1, var2, sig1, sig2, prod, lum, con, str;
    double tag = (double)j;
    for (int64_t i = 0; i < k->count; i++) {
        const double *m = k->members + 5 * i;
        double dx, dy;
        if (m[0] != tag) continue;
        dx = m[1] - mu1;
        dy = m[2] - mu2;
        v1 += m[3] * (dx * dx);
        v2 += m[4] * (dy * dy);
        cov += m[4] * (dx * dy);
    }
    var1 = v1 / s1;
    var2 = v2 / s2;
    cov = cov / s1;
    sig1 = sqrt(var1);
    sig2 = sqrt(var2);
    prod = sqrt(var1 * var2);
    lum = fabs(mu1 - mu2) / ((mu1 > mu2 ? mu1 : mu2) + 1.0);
    con = fabs(sig1 - sig2) / ((sig1 > sig2 ? sig1 : sig2) + 1.0);
    str = fabs(prod - cov) / (prod + 1.0);
    return (lum + con + 0.5 * str) / 2.5;
}

RK_EXPORT int32_t mw_local_scores(int64_t n, const int64_t *indptr, const int32_t *indices, const double *pos,
                        const double *matched, const double *xs, const double *ys, const double *radii, int32_t nr,
                        const int64_t *sources, int64_t count, double *out, int64_t *mark, int64_t *epoch,
                        int32_t *stacks, int32_t *seen, double *members, int64_t capacity) {
    sink_t k;
    k.rule = CLIP_STATISTICS;
    k.pos = pos;
    k.matched = matched;
    k.xs = xs;
    k.ys = ys;
    k.nr = nr;
    k.members = members;
    k.capacity = capacity;
    for (int32_t j = 0; j < nr; j++) {
        double sigma = 0.5 * radii[j];
        k.inv[j] = 0.5 / (sigma * sigma);
    }
    for (int64_t i = 0; i < count; i++) {
        int64_t s = sources[i];
        int64_t base = STAMP * ++*epoch;
        int64_t nseen;
        k.o = pos + 3 * s;
        k.om = matched + 3 * s;
        k.count = 0;
        for (int32_t j = 0; j < nr; j++)
            for (int c = 0; c < 4; c++) k.sums[j][c] = 0.0;
        for (int32_t j = 0; j < nr; j++)
            if (put_member(&k, j, xs[s * nr + j], ys[s * nr + j], k.o, k.om)) return MW_MEMBERS_FULL;
        nseen = walk(&k, n, indptr, indices, pos, radii, nr, s, mark, base, stacks, seen);
        if (nseen < 0) return MW_MEMBERS_FULL;
        /* Every visited vertex but the centre is a member of each window that holds it. */
        for (int64_t q = 1; q < nseen; q++) {
            int64_t v = seen[q];
            for (int32_t j = (int32_t)((mark[v] - base) & LEVEL); j < nr; j++)
                if (put_member(&k, j, xs[v * nr + j], ys[v * nr + j], pos + 3 * v, matched + 3 * v))
                    return MW_MEMBERS_FULL;
        }
        for (int32_t j = 0; j < nr; j++) out[nr * i + j] = local_score(&k, j);
    }
    return 0;
}
