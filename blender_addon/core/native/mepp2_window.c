/* mepp2_window.c: MSDM2's windows as Lavoué's MEPP2 walks them (spec §6, "MEPP2 window").
 *
 * The numpy reference is blender_addon/core/mepp2_window.py; its docstring
 * gives the rules (the direction test, the two clipping functions) and why
 * the window is a set that does not depend on the walk's order. This file
 * walks it depth-first from the centre, as MEPP2 does, one centre at a time.
 *
 * C99, libm only, no globals: every call works in the caller's scratch, so
 * threads run it at once on disjoint blocks of centres, each with its own
 * scratch. Inputs are checked by the Python side (core/native/mepp2.py).
 *
 * Entry points (declarations for roughness_kernel.h):
 *
 *   int32_t mw_version(void);
 *       MW_VERSION; the binding refuses a library whose value differs.
 *
 *   void mw_curvature_tensors(int64_t n, const int64_t *indptr, const int32_t *indices,
 *                             const int32_t *hedge, const double *pos, const double *edge_t,
 *                             const double *radii, int32_t nr, const int64_t *sources,
 *                             int64_t count, double *out, int64_t *mark, int64_t *epoch,
 *                             int64_t *stack);
 *       For each centre sources[i] and radius radii[j], the sum over the used
 *       half-edges of its window (curvature clipping) of t * edge_t[hedge[k]]
 *       (6 doubles, the upper triangle), into out[6 (nr i + j) ..]; not
 *       divided by pi r^2.
 *
 *   void mw_local_scores(int64_t n, const int64_t *indptr, const int32_t *indices,
 *                        const double *pos, const double *matched, const double *x,
 *                        const double *y, const double *radii, int32_t nr,
 *                        const int64_t *sources, int64_t count, double *out, int64_t *mark,
 *                        int64_t *epoch, int64_t *stack, double *members);
 *       For each centre sources[i] and scale j, MSDM2's local score over its
 *       statistics window of radius radii[j] (statistics clipping), into
 *       out[nr i + j]. x, y (N x nr): the sampled and the matched curvature
 *       of each scale; matched (N x 3): the closest points.
 *
 * Scratch, per thread: mark (n int64, zero at first, never cleared: a walk
 * stamps it with ++*epoch), epoch (1 int64, zero at first), stack (n int64),
 * members (4 (n + indptr[n] + 1) doubles: a window holds the centre, at most
 * n - 1 other vertices and at most one point per half-edge).
 */

#include <math.h>
#include <stdint.h>

#define MW_VERSION 1
#define CLIP_CURVATURE 0
#define CLIP_STATISTICS 1

int32_t mw_version(void) { return MW_VERSION; }

/* Column j of the N x nr curvatures (a scale's). */
#define X(v) xs[(int64_t)(v) * nr + j]
#define Y(v) ys[(int64_t)(v) * nr + j]

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* The clipping parameter of the edge vec starting at p, w = p - o; *inside, *zero as in the Python clip(). */
static double clip(const double *vec, const double *w, double radius, int rule, int *inside, int *zero) {
    double a = dot3(vec, vec);
    double b = 2.0 * dot3(vec, w);
    double c = dot3(w, w) - radius * radius;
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

void mw_curvature_tensors(int64_t n, const int64_t *indptr, const int32_t *indices, const int32_t *hedge,
                          const double *pos, const double *edge_t, const double *radii, int32_t nr,
                          const int64_t *sources, int64_t count, double *out, int64_t *mark, int64_t *epoch,
                          int64_t *stack) {
    (void)n;
    for (int64_t ij = 0; ij < count * nr; ij++) {
        int64_t s = sources[ij / nr];
        double radius = radii[ij % nr];
        int64_t stamp = ++*epoch;
        const double *o = pos + 3 * s;
        double acc[6] = {0, 0, 0, 0, 0, 0};
        int64_t top = 0;
        stack[top++] = s;
        mark[s] = stamp;
        while (top) {
            int64_t a = stack[--top];
            const double *pa = pos + 3 * a;
            double w[3] = {pa[0] - o[0], pa[1] - o[1], pa[2] - o[2]};
            for (int64_t k = indptr[a]; k < indptr[a + 1]; k++) {
                int64_t b = indices[k];
                const double *pb = pos + 3 * b;
                double vec[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
                int inside, zero;
                double t;
                const double *et;
                if (a != s && !(dot3(vec, w) > 0.0)) continue;
                t = clip(vec, w, radius, CLIP_CURVATURE, &inside, &zero);
                et = edge_t + 6 * (int64_t)hedge[k];
                for (int c = 0; c < 6; c++) acc[c] += t * et[c];
                if (inside && mark[b] != stamp) {
                    mark[b] = stamp;
                    stack[top++] = b;
                }
            }
        }
        for (int c = 0; c < 6; c++) out[6 * ij + c] = acc[c];
    }
}

/* One member: its two curvatures and its two weights. */
static void put_member(double *m, double x1, double x2, const double *p1, const double *c1, const double *p2,
                       const double *c2, double inv) {
    double d1[3] = {p1[0] - c1[0], p1[1] - c1[1], p1[2] - c1[2]};
    double d2[3] = {p2[0] - c2[0], p2[1] - c2[1], p2[2] - c2[2]};
    m[0] = x1;
    m[1] = x2;
    m[2] = exp(-dot3(d1, d1) * inv);
    m[3] = exp(-dot3(d2, d2) * inv);
}

static double local_score(const double *members, int64_t count) {
    double s1 = 0, s2 = 0, m1 = 0, m2 = 0, v1 = 0, v2 = 0, cov = 0;
    double mu1, mu2, var1, var2, sig1, sig2, prod, lum, con, str;
    for (int64_t i = 0; i < count; i++) {
        const double *m = members + 4 * i;
        s1 += m[2];
        s2 += m[3];
        m1 += m[0] * m[2];
        m2 += m[1] * m[3];
    }
    mu1 = m1 / s1;
    mu2 = m2 / s2;
    for (int64_t i = 0; i < count; i++) {
        const double *m = members + 4 * i;
        double dx = m[0] - mu1, dy = m[1] - mu2;
        v1 += m[2] * (dx * dx);
        v2 += m[3] * (dy * dy);
        cov += m[3] * (dx * dy);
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

void mw_local_scores(int64_t n, const int64_t *indptr, const int32_t *indices, const double *pos,
                     const double *matched, const double *xs, const double *ys, const double *radii, int32_t nr,
                     const int64_t *sources, int64_t count, double *out, int64_t *mark, int64_t *epoch,
                     int64_t *stack, double *members) {
    (void)n;
    for (int64_t ij = 0; ij < count * nr; ij++) {
        int64_t s = sources[ij / nr];
        int32_t j = (int32_t)(ij % nr);
        double radius = radii[j];
        double sigma = 0.5 * radius;
        double inv = 0.5 / (sigma * sigma);
        int64_t stamp = ++*epoch;
        const double *o = pos + 3 * s;
        const double *om = matched + 3 * s;
        int64_t top = 0, nm = 0;
        stack[top++] = s;
        mark[s] = stamp;
        put_member(members + 4 * nm++, X(s), Y(s), o, o, om, om, inv);
        while (top) {
            int64_t a = stack[--top];
            const double *pa = pos + 3 * a;
            const double *ma = matched + 3 * a;
            double w[3] = {pa[0] - o[0], pa[1] - o[1], pa[2] - o[2]};
            for (int64_t k = indptr[a]; k < indptr[a + 1]; k++) {
                int64_t b = indices[k];
                const double *pb = pos + 3 * b;
                const double *mb = matched + 3 * b;
                double vec[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
                int inside, zero;
                double t;
                if (a != s && !(dot3(vec, w) > 0.0)) continue;
                t = clip(vec, w, radius, CLIP_STATISTICS, &inside, &zero);
                if (inside) {
                    if (mark[b] != stamp) {
                        mark[b] = stamp;
                        stack[top++] = b;
                        put_member(members + 4 * nm++, X(b), Y(b), pb, o, mb, om, inv);
                    }
                } else if (zero) {
                    put_member(members + 4 * nm++, X(b), Y(b), pb, o, mb, om, inv);
                } else {
                    double p1[3], p2[3];
                    for (int c = 0; c < 3; c++) {
                        p1[c] = pa[c] + t * vec[c];
                        p2[c] = ma[c] + t * (mb[c] - ma[c]);
                    }
                    put_member(members + 4 * nm++, (1.0 - t) * X(a) + t * X(b), (1.0 - t) * Y(a) + t * Y(b), p1, o,
                               p2, om, inv);
                }
            }
        }
        out[ij] = local_score(members, nm);
    }
}
