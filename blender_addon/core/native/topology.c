/*
 * The topology (mesh.MeshTopology.build, in C, its integers identical).
 */

#include "rk_internal.h"

/*
 * Of m faces (m, 3) on n vertices: the undirected edges sorted by (lo, hi),
 * the sides (directed face edges, self-loops dropped) sorted by (lo, hi,
 * side index) with two stable counting sorts, and per edge its first two
 * sides. Outputs: edges (E, 2) and n_edges; edge_faces (E, 2), -1 but where
 * exactly two sides of distinct faces meet, then same_way[e] (1 where both
 * run the same direction); the CSR indptr (n + 1), indices, halfedge_edge
 * and halfedge_source (2E): each vertex's edges to higher vertices by edge,
 * then to lower ones by edge, as numpy's stable argsort gives them.
 * Scratch: cnt (n + 1) int64, side (3m) and tmp (3m) int64. edges,
 * edge_faces and same_way hold up to 3m rows, the CSR arrays 6m entries.
 */
RK_EXPORT int64_t rk_topology(int64_t n, int64_t m, const int64_t *faces, int64_t *cnt, int64_t *side,
                              int64_t *tmp, int64_t *edges, int64_t *edge_faces, uint8_t *same_way,
                              int64_t *indptr, int64_t *indices, int64_t *halfedge_edge,
                              int64_t *halfedge_source)
{
#define SIDE_A(s) faces[s]
#define SIDE_B(s) faces[3 * ((s) / 3) + ((s) % 3 == 2 ? 0 : (s) % 3 + 1)]
#define SIDE_LO(s) (SIDE_A(s) < SIDE_B(s) ? SIDE_A(s) : SIDE_B(s))
#define SIDE_HI(s) (SIDE_A(s) < SIDE_B(s) ? SIDE_B(s) : SIDE_A(s))
    int64_t ns = 0;
    for (int64_t s = 0; s < 3 * m; s++)
        if (SIDE_A(s) != SIDE_B(s)) tmp[ns++] = s;
    /* Stable by hi, then stable by lo: sorted by (lo, hi, side). */
    for (int pass = 0; pass < 2; pass++) {
        int64_t *from = pass == 0 ? tmp : side, *to = pass == 0 ? side : tmp;
        memset(cnt, 0, (size_t)(n + 1) * sizeof(int64_t));
        for (int64_t i = 0; i < ns; i++) cnt[(pass == 0 ? SIDE_HI(from[i]) : SIDE_LO(from[i])) + 1]++;
        for (int64_t v = 0; v < n; v++) cnt[v + 1] += cnt[v];
        for (int64_t i = 0; i < ns; i++) to[cnt[pass == 0 ? SIDE_HI(from[i]) : SIDE_LO(from[i])]++] = from[i];
    }
    int64_t ne = 0;
    for (int64_t i = 0; i < ns;) {
        const int64_t s = tmp[i], lo = SIDE_LO(s), hi = SIDE_HI(s);
        int64_t j = i + 1;
        while (j < ns && SIDE_LO(tmp[j]) == lo && SIDE_HI(tmp[j]) == hi) j++;
        edges[2 * ne] = lo, edges[2 * ne + 1] = hi;
        edge_faces[2 * ne] = edge_faces[2 * ne + 1] = -1;
        same_way[ne] = 0;
        if (j - i == 2 && tmp[i] / 3 != tmp[i + 1] / 3) {
            const int64_t t = tmp[i + 1];
            edge_faces[2 * ne] = s / 3, edge_faces[2 * ne + 1] = t / 3;
            same_way[ne] = (SIDE_A(s) < SIDE_B(s)) == (SIDE_A(t) < SIDE_B(t));
        }
        ne++;
        i = j;
    }
#undef SIDE_A
#undef SIDE_B
#undef SIDE_LO
#undef SIDE_HI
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
