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
        /* By key alone: an equal key stops the shift, so equal keys keep their (ascending) sids' order. */
        for (int64_t i = 1; i < count; i++) {
            const int64_t k = key[i], s = sid[i];
            int64_t j = i;
            for (; j > 0 && key[j - 1] > k; j--) key[j] = key[j - 1], sid[j] = sid[j - 1];
            key[j] = k, sid[j] = s;
        }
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
 * mesh.MeshTopology.build in parts, so that threads can share it. Of m
 * faces (m, 3) on n vertices: the undirected edges sorted by (lo, hi), the
 * sides (directed face edges, self-loops dropped) sorted by (lo, hi, side
 * index), per edge its first two sides, and the CSR of both directions of
 * every edge: each vertex's edges to higher vertices by edge, then to lower
 * ones by edge, as numpy's stable argsort gives them.
 *
 * The sides go into one bucket per lo vertex in side order (a stable
 * counting sort), then each bucket is sorted by hi (sort_bucket): one pass
 * over the sides where two counting sorts, by hi and by lo, took two. The
 * counting sort runs on P face ranges, each counting into a row of its own
 * and placing its sides after those of the ranges before it in the same
 * bucket, so that the buckets hold the sides in side order whatever P; the
 * buckets, the edges and the CSR then on P vertex ranges, each range's
 * edges numbered after those of the ranges before it.
 *
 * cnt is (P + 1, n) int64: face range t counts and places its sides in row
 * t + 1 (rk_topology_count, rk_topology_starts, rk_topology_scatter), which
 * leaves in row P each lo vertex's bucket end (bucket v is [ends[v - 1],
 * ends[v]), with ends[-1] = 0); vertex range r counts and places the CSR's
 * half-edges from higher vertices down to lower ones in row r
 * (rk_topology_sort, rk_topology_offsets, rk_topology_csr). side and tmp
 * (3m) int64 hold the bucketed sides' hi ends and 2 (3 face + corner) +
 * forward (1 where the side runs from lo to hi): ordered as the sides.
 * The calls go in this order, every range of one call done before the next
 * call starts: count, starts, scatter, sort, offsets, then edges and csr.
 */

/*
 * Row (n): the sides of faces [f_begin, f_end) per lo vertex. And slots
 * [3 f_begin, 3 f_end) of side and tmp written once a page: every range
 * scatters all over them, so their fresh pages were faulted in by both
 * threads at once, which took as long as by one.
 */
RK_EXPORT void rk_topology_count(int64_t f_begin, int64_t f_end, int64_t n, const int64_t *faces, int64_t *row,
                                 int64_t *side, int64_t *tmp)
{
    for (int64_t i = 3 * f_begin; i < 3 * f_end; i += 512) side[i] = tmp[i] = 0;
    memset(row, 0, (size_t)n * sizeof(int64_t));
    for (int64_t f = f_begin; f < f_end; f++) {
        const int64_t *c = faces + 3 * f;
        for (int k = 0; k < 3; k++) {
            const int64_t a = c[k], b = c[k == 2 ? 0 : k + 1];
            if (a != b) row[a < b ? a : b]++;
        }
    }
}

/*
 * Rows 1 .. parts of cnt: the counts become the first slot of each (vertex,
 * face range), vertex by vertex and, within a vertex, face range by face
 * range: the sides' order. Serial, but one read and one write per count
 * (4 ms of the 0.6 s on 5M vertices).
 */
RK_EXPORT void rk_topology_starts(int64_t n, int64_t parts, int64_t *cnt)
{
    int64_t at = 0;
    for (int64_t v = 0; v < n; v++) {
        for (int64_t t = 1; t <= parts; t++) {
            const int64_t c = cnt[t * n + v];
            cnt[t * n + v] = at;
            at += c;
        }
    }
}

/* The sides of faces [f_begin, f_end) into their buckets, at row's slots (rk_topology_count's row, then starts'). */
RK_EXPORT void rk_topology_scatter(int64_t f_begin, int64_t f_end, const int64_t *faces, int64_t *row, int64_t *side,
                                   int64_t *tmp)
{
    for (int64_t f = f_begin; f < f_end; f++) {
        const int64_t *c = faces + 3 * f;
        for (int k = 0; k < 3; k++) {
            const int64_t a = c[k], b = c[k == 2 ? 0 : k + 1];
            if (a == b) continue;
            const int64_t at = row[a < b ? a : b]++;
            /* Its direction beside it: the edges then need not read the faces back (a cache miss each). */
            tmp[at] = 2 * (3 * f + k) + (a < b);
            side[at] = a < b ? b : a;
        }
    }
}

/*
 * Buckets [v_begin, v_end) sorted by (hi, side index); degree[v] (the
 * indptr + 1 of rk_topology_offsets) the number of v's edges, all to higher
 * vertices, and row (n) the number of the range's edges to each hi vertex.
 * Returns the range's edges.
 */
RK_EXPORT int64_t rk_topology_sort(int64_t v_begin, int64_t v_end, int64_t n, const int64_t *ends, int64_t *side,
                                   int64_t *tmp, int64_t *degree, int64_t *row)
{
    memset(row, 0, (size_t)n * sizeof(int64_t));
    int64_t ne = 0;
    for (int64_t lo = v_begin, begin = lo ? ends[lo - 1] : 0; lo < v_end; begin = ends[lo], lo++) {
        const int64_t end = ends[lo];
        sort_bucket(side + begin, tmp + begin, end - begin);
        int64_t d = 0;
        for (int64_t i = begin; i < end; i++) {
            if (i == begin || side[i] != side[i - 1]) d++, row[side[i]]++;
        }
        degree[lo] = d;
        ne += d;
    }
    return ne;
}

/*
 * Serial, after every range's sort: indptr (n + 1) from each vertex's edges
 * to higher vertices (indptr[v + 1], as sort left it) and to lower ones
 * (rows 0 .. parts - 1 of cnt), and those rows turned into the first slot
 * of each (vertex, vertex range): after the vertex's own half-edges to
 * higher vertices, by range. As rk_topology_starts, a few ms on 5M vertices.
 */
RK_EXPORT void rk_topology_offsets(int64_t n, int64_t parts, int64_t *indptr, int64_t *cnt)
{
    indptr[0] = 0;
    for (int64_t v = 0; v < n; v++) {
        int64_t at = indptr[v] + indptr[v + 1];
        for (int64_t r = 0; r < parts; r++) {
            const int64_t c = cnt[r * n + v];
            cnt[r * n + v] = at;
            at += c;
        }
        indptr[v + 1] = at;
    }
}

/*
 * The edges of the sorted buckets [v_begin, v_end), numbered from e_begin:
 * edges (E, 2), edge_faces (E, 2) -1 but where exactly two sides of
 * distinct faces meet, then same_way (1 where both run the same direction).
 */
RK_EXPORT void rk_topology_edges(int64_t v_begin, int64_t v_end, int64_t e_begin, const int64_t *ends,
                                 const int64_t *side, const int64_t *tmp, int64_t *edges, int64_t *edge_faces,
                                 uint8_t *same_way)
{
    int64_t ne = e_begin;
    for (int64_t lo = v_begin, begin = lo ? ends[lo - 1] : 0; lo < v_end; begin = ends[lo], lo++) {
        const int64_t end = ends[lo];
        for (int64_t i = begin; i < end;) {
            const int64_t hi = side[i], s = tmp[i];
            int64_t j = i + 1;
            while (j < end && side[j] == hi) j++;
            edges[2 * ne] = lo, edges[2 * ne + 1] = hi;
            edge_faces[2 * ne] = edge_faces[2 * ne + 1] = -1;
            same_way[ne] = 0;
            if (j - i == 2 && (s >> 1) / 3 != (tmp[i + 1] >> 1) / 3) {
                const int64_t t = tmp[i + 1];
                edge_faces[2 * ne] = (s >> 1) / 3, edge_faces[2 * ne + 1] = (t >> 1) / 3;
                same_way[ne] = (s & 1) == (t & 1);
            }
            ne++;
            i = j;
        }
    }
}

/*
 * The CSR slots of edges [e_begin, e_end) (a vertex range's, from
 * rk_topology_edges; e_begin the first edge of its lo vertex): indices,
 * halfedge_edge and halfedge_source, the lo half at indptr[lo] on, the hi
 * half at row's slots (the range's row of rk_topology_offsets).
 */
RK_EXPORT void rk_topology_csr(int64_t e_begin, int64_t e_end, const int64_t *edges, const int64_t *indptr,
                               int64_t *row, int64_t *indices, int64_t *halfedge_edge, int64_t *halfedge_source)
{
    for (int64_t e = e_begin, lo = -1, at = 0; e < e_end; e++) {
        const int64_t a = edges[2 * e], b = edges[2 * e + 1];
        if (a != lo) lo = a, at = indptr[a];
        indices[at] = b, halfedge_edge[at] = e, halfedge_source[at] = a;
        at++;
        const int64_t h = row[b]++;
        indices[h] = a, halfedge_edge[h] = e, halfedge_source[h] = b;
    }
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
