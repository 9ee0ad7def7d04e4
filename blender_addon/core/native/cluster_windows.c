/*
 * The window sums of UMBRELLA and VALUES over a partition of the mesh into
 * small connected clusters (issue 18.1): rk_cluster_labels, rk_cluster_fill
 * and rk_cluster_windows (roughness_kernel.h).
 *
 * A cluster is a connected piece of the vertices of one voxel cell: its
 * vertices and the mesh edges between them form a connected graph. When the
 * search of source c reaches one vertex of a cluster whose bounding sphere
 * lies inside the open ball by a relative margin of 1e-9, every vertex of the
 * cluster passes the test |p - c|^2 < r^2 (the rounding of that test is
 * relative to |p - c|, some 1e-16, far below the margin), and since the
 * cluster is connected, every one of them is in the window: the cluster joins
 * it whole, through its aggregates, and its internal edges (both ends inside)
 * give no edge point. Only its boundary half-edges are expanded, exactly as
 * the one-source search expands a vertex's. A cluster that the sphere cuts is
 * searched vertex by vertex. The members and edge points are numpy's, the
 * counts exact; the sums add in another order (equal to round-off).
 */

#include "rk_internal.h"

/*
 * The cell of one coordinate at level shift: the finest index, bounded (a
 * far vertex or a tiny cell must not overflow the cast), halved shift times.
 * A coarser index is computed from the finer one, never from the coordinate
 * again, so that each coarse cell is exactly a union of finer cells. Any
 * partition into connected pieces is exact: the cells only make them compact.
 */
RK_INLINE int64_t cell_of(double x, double lo, double inv, int64_t shift)
{
    double y = floor((x - lo) * inv);
    if (!(y < 4503599627370496.0)) y = 4503599627370496.0; /* 2^52; also catches 0 * inf */
    return (int64_t)y >> shift;
}

RK_INLINE int32_t find_root(int32_t *parent, int32_t x)
{
    while (parent[x] != x) {
        parent[x] = parent[parent[x]]; /* path halving: parents only ever get smaller */
        x = parent[x];
    }
    return x;
}

RK_EXPORT int64_t rk_cluster_labels(int64_t n, const double *pos, const int64_t *indptr, const int32_t *indices,
                                    double cell, int64_t shift, int32_t *label, int64_t *n_boundary)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY};
    for (int64_t v = 0; v < n; v++)
        for (int c = 0; c < 3; c++)
            if (pos[3 * v + c] < lo[c]) lo[c] = pos[3 * v + c];
    const double inv = 1.0 / cell;
    for (int64_t v = 0; v < n; v++) label[v] = (int32_t)v;
    /* Union by the smaller root: every parent is a smaller index than its child. */
    for (int64_t a = 0; a < n; a++) {
        const int64_t ax = cell_of(pos[3 * a], lo[0], inv, shift), ay = cell_of(pos[3 * a + 1], lo[1], inv, shift),
                      az = cell_of(pos[3 * a + 2], lo[2], inv, shift);
        for (int64_t h = indptr[a]; h < indptr[a + 1]; h++) {
            const int64_t b = indices[h];
            if (b <= a || cell_of(pos[3 * b], lo[0], inv, shift) != ax ||
                cell_of(pos[3 * b + 1], lo[1], inv, shift) != ay || cell_of(pos[3 * b + 2], lo[2], inv, shift) != az)
                continue;
            const int32_t ra = find_root(label, (int32_t)a), rb = find_root(label, (int32_t)b);
            if (ra < rb)
                label[rb] = ra;
            else if (rb < ra)
                label[ra] = rb;
        }
    }
    /* Ascending, each parent (smaller) already holds its set's number: roots take the next one. */
    int64_t count = 0;
    for (int64_t v = 0; v < n; v++) label[v] = label[v] == (int32_t)v ? (int32_t)count++ : label[label[v]];
    int64_t nb = 0;
    for (int64_t a = 0; a < n; a++)
        for (int64_t h = indptr[a]; h < indptr[a + 1]; h++) nb += label[indices[h]] != label[a];
    *n_boundary = nb;
    return count;
}

RK_EXPORT void rk_cluster_fill(int64_t n, const double *pos, const int64_t *indptr, const int32_t *indices,
                               const double *data, int64_t k, rk_clusters *cl)
{
    const int64_t nk = cl->count;
    const int32_t *label = cl->label;
    memset(cl->centre, 0, (size_t)(3 * nk) * sizeof(double));
    memset(cl->size, 0, (size_t)nk * sizeof(int32_t));
    memset(cl->radius, 0, (size_t)nk * sizeof(double));
    if (k > 0) memset(cl->sums, 0, (size_t)(k * nk) * sizeof(double));
    memset(cl->bptr, 0, (size_t)(nk + 1) * sizeof(int64_t));
    for (int64_t v = 0; v < n; v++) {
        const int64_t K = label[v];
        cl->size[K]++;
        for (int c = 0; c < 3; c++) cl->centre[3 * K + c] += pos[3 * v + c];
        for (int64_t c = 0; c < k; c++) cl->sums[K * k + c] += data[v * k + c];
        for (int64_t h = indptr[v]; h < indptr[v + 1]; h++) cl->bptr[K + 1] += label[indices[h]] != K;
    }
    for (int64_t K = 0; K < nk; K++) {
        for (int c = 0; c < 3; c++) cl->centre[3 * K + c] /= (double)cl->size[K];
        cl->bptr[K + 1] += cl->bptr[K];
    }
    /* The bounding radius about the centre as rounded: the inside test uses that very point. */
    for (int64_t v = 0; v < n; v++) {
        const int64_t K = label[v];
        const double dx = pos[3 * v] - cl->centre[3 * K], dy = pos[3 * v + 1] - cl->centre[3 * K + 1],
                     dz = pos[3 * v + 2] - cl->centre[3 * K + 2];
        const double d = sqrt(dx * dx + dy * dy + dz * dz);
        if (d > cl->radius[K]) cl->radius[K] = d;
    }
    /* The boundary half-edges (vertex, CSR slot) by cluster, in vertex order: bptr[K] is the fill cursor. */
    for (int64_t v = 0; v < n; v++) {
        const int64_t K = label[v];
        for (int64_t h = indptr[v]; h < indptr[v + 1]; h++) {
            if (label[indices[h]] == K) continue;
            const int64_t at = cl->bptr[K]++;
            cl->bslot[2 * at] = (int32_t)v;
            cl->bslot[2 * at + 1] = (int32_t)h;
        }
    }
    for (int64_t K = nk; K > 0; K--) cl->bptr[K] = cl->bptr[K - 1];
    cl->bptr[0] = 0;
}

/*
 * One source's row. levels[0 .. n_levels) are partitions from the finest to
 * the coarsest, each cluster of a level a union of clusters of the level
 * below (cells of twice the side, on the same grid). cmark holds every
 * level's marks one level after the other (off[l] the first of level l):
 * gen once the cluster is taken whole for this source, -gen once it is found
 * cut. A vertex's clusters are always decided from the coarsest down, at the
 * first touch of any of their vertices, so a cluster taken whole has no part
 * in the window before. The queue holds vertices (>= 0) and taken clusters
 * (-1 - off[l] - K).
 */
RK_INLINE int cluster_row(int mode, const double *pos, const int64_t *indptr, const int32_t *indices,
                          const double *data, int64_t k, double r, int64_t v, double *row, int32_t *stamp,
                          int32_t gen, int32_t *queue, int64_t capacity, const rk_clusters *levels,
                          int64_t n_levels, const int64_t *off, int32_t *cmark)
{
    const double r2 = r * r, inner = r * (1.0 - 1e-9);
    const double sx = pos[3 * v], sy = pos[3 * v + 1], sz = pos[3 * v + 2];
    double acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    int64_t count = 0, head = 0, tail = 0;

    /* b is in the ball and next to the window (or the source): it, or its largest inside cluster, joins. */
#define RK_JOIN(b)                                                                                  \
    do {                                                                                            \
        /* Stamped: a vertex of the window already (the commonest case, so tested first). */        \
        if (stamp[b] == gen) break;                                                                 \
        int joined = 0;                                                                             \
        for (int64_t l = n_levels - 1; l >= 0; l--) {                                               \
            const rk_clusters *cl = levels + l;                                                     \
            const int64_t K = cl->label[b];                                                         \
            int32_t *const mk = cmark + off[l] + K;                                                 \
            if (*mk == gen) {                                                                       \
                joined = 1;                                                                         \
                break;                                                                              \
            }                                                                                       \
            if (*mk == -gen) continue;                                                              \
            const double *q = cl->centre + 3 * K;                                                   \
            const double qx = q[0] - sx, qy = q[1] - sy, qz = q[2] - sz;                            \
            if (sqrt(qx * qx + qy * qy + qz * qz) + cl->radius[K] < inner) {                        \
                if (tail >= capacity) return RK_QUEUE_FULL;                                         \
                *mk = gen;                                                                          \
                queue[tail++] = (int32_t)(-1 - off[l] - K);                                         \
                if (mode == RK_VALUES) {                                                            \
                    count += cl->size[K];                                                           \
                    for (int64_t c = 0; c < k; c++) acc[c] += cl->sums[K * k + c];                  \
                }                                                                                   \
                joined = 1;                                                                         \
                break;                                                                              \
            }                                                                                       \
            *mk = -gen;                                                                             \
        }                                                                                           \
        if (joined) break;                                                                          \
        if (tail >= capacity) return RK_QUEUE_FULL;                                                 \
        stamp[b] = gen;                                                                             \
        queue[tail++] = (int32_t)(b);                                                               \
        if (mode == RK_VALUES) {                                                                    \
            count++;                                                                                \
            for (int64_t c = 0; c < k; c++) acc[c] += data[(int64_t)(b) * k + c];                   \
        }                                                                                           \
    } while (0)

    /* The half-edge h from window vertex a (offset ux, uy, uz from the source, uu its square): as search(). */
#define RK_EXPAND(a, h)                                                                             \
    do {                                                                                            \
        const int64_t b_ = indices[h];                                                              \
        const double dx = pos[3 * b_] - sx;                                                         \
        const double dy = pos[3 * b_ + 1] - sy;                                                     \
        const double dz = pos[3 * b_ + 2] - sz;                                                     \
        double d2 = dx * dx;                                                                        \
        d2 += dy * dy;                                                                              \
        d2 += dz * dz;                                                                              \
        if (d2 < r2) {                                                                              \
            RK_JOIN(b_);                                                                            \
        } else {                                                                                    \
            const double wx = dx - ux, wy = dy - uy, wz = dz - uz;                                  \
            const double t = rk_crossing(ux, uy, uz, wx, wy, wz, uu, r2);                           \
            if (mode == RK_VALUES)                                                                  \
                rk_add_edge_values(acc, data, k, a, b_, t);                                         \
            else                                                                                    \
                rk_add_edge_vector(acc, ux, uy, uz, wx, wy, wz, t);                                 \
            count++;                                                                                \
        }                                                                                           \
    } while (0)

    RK_JOIN(v);
    while (head < tail) {
        const int32_t item = queue[head++];
        if (item >= 0) {
            const int64_t a = item;
            const double ux = pos[3 * a] - sx, uy = pos[3 * a + 1] - sy, uz = pos[3 * a + 2] - sz;
            double uu = ux * ux;
            uu += uy * uy;
            uu += uz * uz;
            for (int64_t h = indptr[a]; h < indptr[a + 1]; h++) RK_EXPAND(a, h);
        } else {
            const int64_t at = -1 - (int64_t)item;
            int64_t l = 0;
            while (at >= off[l + 1]) l++;
            const rk_clusters *cl = levels + l;
            const int64_t K = at - off[l];
            int64_t a = -1;
            double ux = 0.0, uy = 0.0, uz = 0.0, uu = 0.0;
            for (int64_t j = cl->bptr[K]; j < cl->bptr[K + 1]; j++) {
                if (cl->bslot[2 * j] != a) { /* the slots come by vertex: one offset per vertex */
                    a = cl->bslot[2 * j];
                    ux = pos[3 * a] - sx, uy = pos[3 * a + 1] - sy, uz = pos[3 * a + 2] - sz;
                    uu = ux * ux;
                    uu += uy * uy;
                    uu += uz * uz;
                }
                const int64_t h = cl->bslot[2 * j + 1];
                RK_EXPAND(a, h);
            }
        }
    }
#undef RK_EXPAND
#undef RK_JOIN
    const int64_t sums = mode == RK_VALUES ? k : 3;
    for (int64_t c = 0; c < sums; c++) row[c] = acc[c];
    row[sums] = (double)count;
    return RK_OK;
}

RK_EXPORT int32_t rk_cluster_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                                     const int32_t *indices, const int32_t *hedge, const double *data, int64_t k,
                                     double radius, const int64_t *sources, int64_t n_sources, double *out,
                                     int64_t width, rk_scratch *scratch, const rk_clusters *levels,
                                     int64_t n_levels, int32_t *cmark)
{
    (void)hedge; /* the arguments of rk_windows: no edge tensor here */
    if ((mode != RK_UMBRELLA && mode != RK_VALUES) || (mode == RK_VALUES && (k < 1 || k > 7))) return RK_BAD_MODE;
    if (n_levels < 1 || n_levels > RK_CLUSTER_LEVELS) return RK_BAD_MODE;
    int64_t off[RK_CLUSTER_LEVELS + 1];
    off[0] = 0;
    for (int64_t l = 0; l < n_levels; l++) off[l + 1] = off[l] + levels[l].count;
    for (int64_t i = 0; i < n_sources; i++) {
        const int32_t gen = rk_next_generation(scratch->stamp, n, &scratch->generation);
        /* The stamps were just cleared (or are new): the cluster marks go with them. */
        if (gen == 1) memset(cmark, 0, (size_t)off[n_levels] * sizeof(int32_t));
        const int64_t v = sources[i];
        const int status = mode == RK_VALUES
                               ? cluster_row(RK_VALUES, pos, indptr, indices, data, k, radius, v, out + v * width,
                                             scratch->stamp, gen, scratch->queue, scratch->capacity, levels,
                                             n_levels, off, cmark)
                               : cluster_row(RK_UMBRELLA, pos, indptr, indices, data, k, radius, v,
                                             out + v * width, scratch->stamp, gen, scratch->queue,
                                             scratch->capacity, levels, n_levels, off, cmark);
        if (status != RK_OK) return status;
    }
    return RK_OK;
}
