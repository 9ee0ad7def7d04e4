/*
 * Closest points on a triangle mesh (distance.py's TriangleBVH, in C).
 */

#include "rk_internal.h"

static double dot3(const double *x, const double *y)
{
    double s = x[0] * y[0];
    s += x[1] * y[1];
    s += x[2] * y[2];
    return s;
}

/* bvh._closest_on_edges: the nearest of the three edges, for a (near) zero-area triangle. */
static void closest_on_edges(const double *p, const double *a, const double *b, const double *c,
                             double *bary)
{
    const double *xs[3] = {a, b, c}, *ys[3] = {b, c, a};
    double best = INFINITY;
    bary[0] = bary[1] = bary[2] = 0.0;
    for (int k = 0; k < 3; k++) {
        const double *x = xs[k], *y = ys[k];
        const double e[3] = {y[0] - x[0], y[1] - x[1], y[2] - x[2]};
        const double px[3] = {p[0] - x[0], p[1] - x[1], p[2] - x[2]};
        const double e2 = dot3(e, e);
        double t = e2 > 0 ? dot3(px, e) / e2 : 0.0;
        t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t); /* np.clip: NaN stays NaN */
        const double diff[3] = {p[0] - (x[0] + t * e[0]), p[1] - (x[1] + t * e[1]), p[2] - (x[2] + t * e[2])};
        const double d2 = dot3(diff, diff);
        if (d2 < best) {
            best = d2;
            bary[0] = bary[1] = bary[2] = 0.0;
            bary[k] = 1.0 - t;
            bary[(k + 1) % 3] = t;
        }
    }
}

/*
 * distance.closest_point_on_triangles for one point: Ericson's Voronoi
 * regions, the first of his tests winning, with the same arithmetic.
 * Returns the squared distance; bary gets the closest point's coordinates.
 */
static double closest_on_triangle(const double *p, const double *a, const double *b, const double *c,
                                  double *bary)
{
    const double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const double ac[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const double ap[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]};
    const double bp[3] = {p[0] - b[0], p[1] - b[1], p[2] - b[2]};
    const double cp[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
    const double d1 = dot3(ab, ap), d2 = dot3(ac, ap), d3 = dot3(ab, bp);
    const double d4 = dot3(ac, bp), d5 = dot3(ab, cp), d6 = dot3(ac, cp);
    const double va = d3 * d6 - d5 * d4, vb = d5 * d2 - d1 * d6, vc = d1 * d4 - d3 * d2;
    const double denom = va + vb + vc;
    const double e43 = d4 - d3, e56 = d5 - d6;
    if (d1 <= 0 && d2 <= 0) {
        bary[0] = 1.0, bary[1] = 0.0, bary[2] = 0.0;
    } else if (d3 >= 0 && d4 <= d3) {
        bary[0] = 0.0, bary[1] = 1.0, bary[2] = 0.0;
    } else if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        const double t = d1 / (d1 - d3);
        bary[0] = 1.0 - t, bary[1] = t, bary[2] = 0.0;
    } else if (d6 >= 0 && d5 <= d6) {
        bary[0] = 0.0, bary[1] = 0.0, bary[2] = 1.0;
    } else if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        const double t = d2 / (d2 - d6);
        bary[0] = 1.0 - t, bary[1] = 0.0, bary[2] = t;
    } else if (va <= 0 && e43 >= 0 && e56 >= 0) {
        const double t = e43 / (e43 + e56);
        bary[0] = 0.0, bary[1] = 1.0 - t, bary[2] = t;
    } else {
        const double v = vb / denom, w = vc / denom;
        bary[0] = 1.0 - v - w, bary[1] = v, bary[2] = w;
    }
    const double ab2 = dot3(ab, ab), ac2 = dot3(ac, ac);
    if (!(denom > 1e-12 * ab2 * ac2) || !isfinite(bary[0]) || !isfinite(bary[1]) || !isfinite(bary[2]))
        closest_on_edges(p, a, b, c, bary);
    double diff[3];
    for (int k = 0; k < 3; k++) diff[k] = p[k] - ((bary[0] * a[k] + bary[1] * b[k]) + bary[2] * c[k]);
    return dot3(diff, diff);
}

static double box_dist2(const double *p, const double *lo, const double *hi)
{
    double g[3];
    for (int k = 0; k < 3; k++) {
        double x = lo[k] - p[k], y = p[k] - hi[k];
        x = x > y ? x : y;
        g[k] = x > 0.0 ? x : 0.0;
    }
    return dot3(g, g);
}

#define RK_MAX_LEVELS 62

/*
 * Queries [q_begin, q_end) of points p (Q, 3): the exact closest triangle
 * slot. The tree (distance.TriangleBVH): n_levels levels, root first, level
 * l's boxes at lo/hi[level_start[l] ..], node j's children 2j and 2j + 1
 * (the last one repeated where a level is odd); the last level's node j
 * holds slots j * leaf_size .. of the triangle corners a, b, c with their
 * bounding spheres (centre, radius). best_d2/slot/bary come in with a first
 * guess and leave with the answer: depth first, children in order, the
 * bound tightened by each better triangle (pruning only drops what is
 * provably farther, with numpy's relative slack of 1e-9), a triangle
 * replacing the best only when strictly nearer, so ties keep the first found.
 */
RK_EXPORT int32_t rk_closest(int64_t q_begin, int64_t q_end, const double *p, int64_t n_levels,
                             const int64_t *level_start, const double *lo, const double *hi,
                             int64_t leaf_size, const double *a, const double *b, const double *c,
                             const double *centre, const double *radius, double *best_d2,
                             int64_t *best_slot, double *best_bary)
{
    if (n_levels < 1 || n_levels > RK_MAX_LEVELS) return RK_BAD_MODE;
    int64_t stack_level[2 * RK_MAX_LEVELS + 2], stack_node[2 * RK_MAX_LEVELS + 2];
    for (int64_t q = q_begin; q < q_end; q++) {
        const double *pq = p + 3 * q;
        double best = best_d2[q];
        double bound = best * (1.0 + 1e-9);
        int64_t top = 0;
        stack_level[0] = 0, stack_node[0] = 0, top = 1;
        while (top > 0) {
            top--;
            const int64_t level = stack_level[top], node = stack_node[top];
            const int64_t box = level_start[level] + node;
            if (box_dist2(pq, lo + 3 * box, hi + 3 * box) > bound) continue;
            if (level == n_levels - 1) {
                for (int64_t s = node * leaf_size; s < (node + 1) * leaf_size; s++) {
                    const double *cs = centre + 3 * s;
                    const double dd[3] = {pq[0] - cs[0], pq[1] - cs[1], pq[2] - cs[2]};
                    const double gap = sqrt(dot3(dd, dd)) - radius[s];
                    if (!(gap <= 0 || gap * gap <= bound)) continue;
                    double bary[3];
                    const double d2 = closest_on_triangle(pq, a + 3 * s, b + 3 * s, c + 3 * s, bary);
                    if (d2 < best) {
                        best = d2;
                        bound = best * (1.0 + 1e-9);
                        best_slot[q] = s;
                        best_bary[3 * q] = bary[0], best_bary[3 * q + 1] = bary[1], best_bary[3 * q + 2] = bary[2];
                    }
                }
                continue;
            }
            const int64_t n_child = level_start[level + 2] - level_start[level + 1];
            const int64_t c0 = 2 * node, c1 = 2 * node + 1 < n_child ? 2 * node + 1 : n_child - 1;
            /* Pushed second, popped first: the children are searched in order. */
            if (c1 != c0) stack_level[top] = level + 1, stack_node[top] = c1, top++;
            stack_level[top] = level + 1, stack_node[top] = c0, top++;
        }
        best_d2[q] = best;
    }
    return RK_OK;
}

