/*
 * The topology (mesh.MeshTopology.build, in C, its integers identical).
 */

#include "rk_internal.h"

/* (key, side) of slot i goes before that of slot j: by hi, then by side index (sides are unique). */
static int before(const int64_t *key, const int64_t *sid, int64_t i, int64_t j)
{
    return key[i] < key[j] || (key[i] == key[j] && sid[i] < sid[j]);
}

static void swap_slots(int64_t *key, int64_t *sid, int64_t i, int64_t j)
{
    const int64_t k = key[i], s = sid[i];
    key[i] = key[j], sid[i] = sid[j];
    key[j] = k, sid[j] = s;
}

/*
 * Sorts slots [0, count) of (key, sid) by (key, sid): the stable order by
 * key, since the sids arrive ascending. A vertex has a few sides, sorted by
 * insertion; a hub (a fan's apex, thousands of sides) by heapsort, so that
 * no input makes the build quadratic.
 */
static void sort_bucket(int64_t *key, int64_t *sid, int64_t count)
{
    if (count <= 32) {
        for (int64_t i = 1; i < count; i++)
            for (int64_t j = i; j > 0 && before(key, sid, j, j - 1); j--) swap_slots(key, sid, j, j - 1);
        return;
    }
    for (int64_t top = count / 2 - 1, end = count;;) {
        int64_t root;
        if (top >= 0) {
            root = top--;
        } else {
            if (--end == 0) return;
            swap_slots(key, sid, 0, end);
            root = 0;
        }
        for (int64_t child; (child = 2 * root + 1) < end; root = child) {
            if (child + 1 < end && before(key, sid, child, child + 1)) child++;
            if (!before(key, sid, root, child)) break;
            swap_slots(key, sid, root, child);
        }
    }
}

/*
 * Of m faces (m, 3) on n vertices: the undirected edges sorted by (lo, hi),
 * the sides (directed face edges, self-loops dropped) sorted by (lo, hi,
 * side index), and per edge its first two sides. Outputs: edges (E, 2) and
 * n_edges; edge_faces (E, 2), -1 but where exactly two sides of distinct
 * faces meet, then same_way[e] (1 where both run the same direction); the
 * CSR indptr (n + 1), indices, halfedge_edge and halfedge_source (2E): each
 * vertex's edges to higher vertices by edge, then to lower ones by edge, as
 * numpy's stable argsort gives them. Scratch: cnt (n + 1) int64, side (3m)
 * and tmp (3m) int64. edges, edge_faces and same_way hold up to 3m rows,
 * the CSR arrays 6m entries.
 *
 * The sides go into one bucket per lo vertex in side order (a stable
 * counting sort), then each bucket is sorted by hi (sort_bucket): one pass
 * over the sides where two counting sorts, by hi and by lo, took two, each
 * recomputing both ends of every side.
 */
RK_EXPORT int64_t rk_topology(int64_t n, int64_t m, const int64_t *faces, int64_t *cnt, int64_t *side,
                              int64_t *tmp, int64_t *edges, int64_t *edge_faces, uint8_t *same_way,
                              int64_t *indptr, int64_t *indices, int64_t *halfedge_edge,
                              int64_t *halfedge_source)
{
    /* tmp: the sides by bucket; side: the hi end of each, at the same place. */
    memset(cnt, 0, (size_t)(n + 1) * sizeof(int64_t));
    for (int64_t f = 0; f < m; f++) {
        const int64_t *c = faces + 3 * f;
        for (int k = 0; k < 3; k++) {
            const int64_t a = c[k], b = c[k == 2 ? 0 : k + 1];
            if (a != b) cnt[(a < b ? a : b) + 1]++;
        }
    }
    for (int64_t v = 0; v < n; v++) cnt[v + 1] += cnt[v];
    for (int64_t f = 0; f < m; f++) {
        const int64_t *c = faces + 3 * f;
        for (int k = 0; k < 3; k++) {
            const int64_t a = c[k], b = c[k == 2 ? 0 : k + 1];
            if (a == b) continue;
            const int64_t at = cnt[a < b ? a : b]++;
            tmp[at] = 3 * f + k;
            side[at] = a < b ? b : a;
        }
    }
    /* Now cnt[v] is the end of v's bucket, cnt[v - 1] its start. */
    int64_t ne = 0;
    for (int64_t lo = 0, begin = 0; lo < n; begin = cnt[lo], lo++) {
        const int64_t end = cnt[lo];
        sort_bucket(side + begin, tmp + begin, end - begin);
        for (int64_t i = begin; i < end;) {
            const int64_t hi = side[i], s = tmp[i];
            int64_t j = i + 1;
            while (j < end && side[j] == hi) j++;
            edges[2 * ne] = lo, edges[2 * ne + 1] = hi;
            edge_faces[2 * ne] = edge_faces[2 * ne + 1] = -1;
            same_way[ne] = 0;
            if (j - i == 2 && s / 3 != tmp[i + 1] / 3) {
                const int64_t t = tmp[i + 1];
                edge_faces[2 * ne] = s / 3, edge_faces[2 * ne + 1] = t / 3;
                /* A side runs forward (a < b) where its first end is the lo one. */
                same_way[ne] = (faces[s] == lo) == (faces[t] == lo);
            }
            ne++;
            i = j;
        }
    }
    memset(indptr, 0, (size_t)(n + 1) * sizeof(int64_t));
    for (int64_t e = 0; e < ne; e++) indptr[edges[2 * e] + 1]++, indptr[edges[2 * e + 1] + 1]++;
    for (int64_t v = 0; v < n; v++) indptr[v + 1] += indptr[v];
    memcpy(cnt, indptr, (size_t)n * sizeof(int64_t));
    for (int pass = 0; pass < 2; pass++) {
        for (int64_t e = 0; e < ne; e++) {
            const int64_t a = edges[2 * e + pass], b = edges[2 * e + 1 - pass];
            const int64_t h = cnt[a]++;
            indices[h] = b, halfedge_edge[h] = e, halfedge_source[h] = a;
        }
    }
    return ne;
}

/*
 * mesh.mean_edge_length's sums: out[c] = the sum of |p_b - p_a| over the
 * edges [c RK_LENGTH_CHUNK, (c + 1) RK_LENGTH_CHUNK) of [0, n_edges), in
 * edge order; the caller adds the chunks. Fixed chunks, not one sum per
 * thread, so that the mean does not depend on the thread count.
 */
RK_EXPORT void rk_edge_length_sums(int64_t c_begin, int64_t c_end, int64_t n_edges, const double *pos,
                                   const int64_t *edges, double *out)
{
    for (int64_t c = c_begin; c < c_end; c++) {
        const int64_t e1 = (c + 1) * RK_LENGTH_CHUNK < n_edges ? (c + 1) * RK_LENGTH_CHUNK : n_edges;
        double sum = 0.0;
        for (int64_t e = c * RK_LENGTH_CHUNK; e < e1; e++) {
            const double *a = pos + 3 * edges[2 * e], *b = pos + 3 * edges[2 * e + 1];
            const double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
            sum += sqrt(dx * dx + dy * dy + dz * dz);
        }
        out[c] = sum;
    }
}
