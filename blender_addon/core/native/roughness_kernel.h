/*
 * The roughness kernel's exported functions: the whole native boundary.
 *
 * C99, no dependencies, no Python headers: the library is loaded with
 * ctypes, so one build serves every Python that Blender ships. Each
 * declaration here has its ctypes signature in native/loader.py, and
 * tests/core/test_native_header.py checks the two against each other.
 *
 * Every function trusts its inputs: the Python wrappers (the modules of native/) check
 * dtypes, contiguity, shapes, index ranges and finite coordinates first.
 * Arrays are C-contiguous; (n, 3) means n rows of 3 doubles. Functions that
 * take a range [begin, end) write only the rows of that range, so that
 * threads can split a call without changing any result.
 *
 * The library is every .c file of this folder compiled together (one
 * algorithm per file); rk_internal.h holds the helpers they share.
 */

#ifndef ROUGHNESS_KERNEL_H
#define ROUGHNESS_KERNEL_H

#include <stdint.h>

#if defined(_WIN32)
#define RK_EXPORT __declspec(dllexport)
#else
#define RK_EXPORT __attribute__((visibility("default")))
#endif

/* Must equal KERNEL_VERSION in native/loader.py: the loader refuses any other. */
#define RK_VERSION 11

/* The modes of the window sums: what each source's row holds. */
enum {
    RK_UMBRELLA = 0, /* sum of the edge-point vectors e - p_v (3), their count */
    RK_VALUES = 1,   /* sums of k per-vertex values over the members and edge points (k <= 7), the count */
    RK_TENSORS = 2,  /* sum of the edge tensors clipped at the ball (6) */
    RK_MOMENTS = 3   /* MSDM2's Gaussian-weighted moments W, Sx, Sy, Sxx, Syy, Sxy */
};

/* What the functions that can fail return. */
enum { RK_OK = 0, RK_QUEUE_FULL = 1, RK_BAD_MODE = 2 };

/*
 * One thread's working memory for the window searches, owned by the caller
 * (native/window_calls.py's Scratch) and kept between calls: the marks are
 * never cleared between sources, a new generation number marks each search,
 * and the counters survive in the struct. n is the mesh's vertex count.
 */
typedef struct rk_scratch {
    int64_t capacity;   /* entries of queue and of each third of epbuf; the searches ask for more with RK_QUEUE_FULL */
    int64_t generation; /* the last mark written in stamp */
    int32_t *stamp;     /* n: the window of the current search, or a gang's base + 1 + local slot; zero at first */
    int32_t *cpos;      /* n: the last half-edge that met a vertex (the umbrella's order); unused by the gangs */
    int32_t *queue;     /* capacity: the window's vertices in the order found; the gangs' vertices met */
    double *qinfo;      /* 4 capacity: their offset from the source and squared distance; the gangs' local CSR
                           (8 capacity int32) */
    int32_t *cand;      /* capacity: the new vertices of a level (the umbrella); the gangs' local CSR ends */
    int32_t *epbuf;     /* 3 capacity: edge points (queue slot, half-edge) and inside half-edges; the gangs'
                           sweep lists and sort */
    uint64_t *mbuf;     /* 2 capacity: the gangs' reach and in-ball masks, a 64-bit mask each per vertex met */
} rk_scratch;

/*
 * A partition of the vertices into connected clusters with their aggregates
 * (cluster_windows.c), built per call by rk_cluster_labels and
 * rk_cluster_fill, then read by every thread's rk_cluster_windows. K = count.
 */
typedef struct rk_clusters {
    int64_t count;  /* K */
    int32_t *label; /* n: each vertex's cluster */
    double *centre; /* 3 K: the mean of the members' positions */
    double *radius; /* K: the largest distance of a member from centre */
    int32_t *size;  /* K: the members */
    double *sums;   /* k K: the sums of the k values over the members (VALUES) */
    int64_t *bptr;  /* K + 1: each cluster's range of bslot */
    int32_t *bslot; /* 2 bptr[K]: (vertex, CSR slot) of the half-edges leaving each cluster */
} rk_clusters;

/*
 * The connected pieces of the voxel cells of side cell * 2^shift (each a
 * union of the cells of the smaller shifts) into label (n, the clusters
 * numbered by their first vertex); returns K, and in n_boundary the
 * half-edges whose two ends are in different clusters.
 */
RK_EXPORT int64_t rk_cluster_labels(int64_t n, const double *pos, const int64_t *indptr, const int32_t *indices,
                                    double cell, int64_t shift, int32_t *label, int64_t *n_boundary);

/* Everything of clusters but count and label (given): data (n, k) the values, k = 0 for none. */
RK_EXPORT void rk_cluster_fill(int64_t n, const double *pos, const int64_t *indptr, const int32_t *indices,
                               const double *data, int64_t k, rk_clusters *clusters);

/* The most levels of clusters rk_cluster_windows takes. */
#define RK_CLUSTER_LEVELS 8

/*
 * rk_windows for UMBRELLA or VALUES, a cluster wholly inside the ball taken
 * at once: the same members and edge points, the sums equal to round-off.
 * levels (n_levels) from the finest to the coarsest, each cluster a union of
 * clusters of the level below, all of these very positions (and values);
 * cmark (the levels' counts together) is the thread's, zero at first.
 */
RK_EXPORT int32_t rk_cluster_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                                     const int32_t *indices, const int32_t *hedge, const double *data, int64_t k,
                                     double radius, const int64_t *sources, int64_t n_sources, double *out,
                                     int64_t width, rk_scratch *scratch, const rk_clusters *levels,
                                     int64_t n_levels, int32_t *cmark);

/* RK_VERSION: the loader calls nothing else before it matches. */
RK_EXPORT int32_t rk_version(void);

/*
 * The rows of sources[0 .. n_sources) for one mode, one source at a time,
 * written at out[source * width]. pos (n, 3); indptr (n + 1) int64; indices
 * and hedge (the undirected edge of each CSR slot) int32 of length
 * indptr[n]; data per mode: unused (UMBRELLA), (n, k) values (VALUES),
 * (E, 6) edge tensors (TENSORS), (n, 2) curvatures X and Y (MOMENTS).
 * RK_QUEUE_FULL: a window outgrew the scratch; the caller grows it and calls
 * again (rows already written are written again, the same).
 */
RK_EXPORT int32_t rk_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                             const int32_t *indices, const int32_t *hedge, const double *data, int64_t k,
                             double radius, const int64_t *sources, int64_t n_sources, double *out,
                             int64_t width, rk_scratch *scratch);

/*
 * rk_windows for UMBRELLA, VALUES or TENSORS, 64 sources at a time (a gang: give
 * them in Z-order, so that their windows overlap): each vertex met is tested
 * against the 64 balls at once. Equal to rk_windows to round-off (the order
 * of the additions differs).
 */
RK_EXPORT int32_t rk_gang_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                                  const int32_t *indices, const int32_t *hedge, const double *data, int64_t k,
                                  double radius, const int64_t *sources, int64_t n_sources, double *out,
                                  int64_t width, rk_scratch *scratch);

/* |k1| + |k2| of the (N, 6) upper-triangle tensors [begin, end) into out (spec §2). */
RK_EXPORT void rk_curvature_magnitudes(int64_t begin, int64_t end, const double *tensors, double *out);

/*
 * Faces [f_begin, f_end): unit normals (M, 3) and bad (M), the degenerate
 * faces (double area <= tiny2) and, where ref is not NULL, the faces turned
 * by 60 degrees or more against the reference positions (the fold guard).
 */
RK_EXPORT void rk_face_normals(int64_t f_begin, int64_t f_end, const double *pos, const double *ref,
                               const int64_t *faces, const uint8_t *flip, double tiny2, double ref_tiny2,
                               double *normals, uint8_t *bad);

/* Edges [e_begin, e_end): beta(e) |e| e_hat e_hat^T as (E, 6) upper triangles; mepp2 picks asin(sin theta). */
RK_EXPORT void rk_edge_tensors(int64_t e_begin, int64_t e_end, const double *pos, const int64_t *faces,
                               const int64_t *edges, const int64_t *edge_faces, const double *normals,
                               const uint8_t *bad, int32_t mepp2, double *out);

/*
 * MSDM2's windows as Lavoue's MEPP2 walks them (mepp2_window.c; spec §6,
 * "MEPP2 window"). One walk serves every radius of a call: radii holds 1 to
 * 8 values, ascending. Scratch, per thread: mark (n int64, zero at first,
 * never cleared), epoch (1 int64, zero at first), stacks (nr n int32), seen
 * (n int32), members (5 capacity doubles).
 */
/* Must equal MW_VERSION in native/mepp2.py. */
RK_EXPORT int32_t mw_version(void);

/*
 * For each centre sources[i] and radius radii[j], the sum over the used
 * half-edges of its window (curvature clipping) of t * edge_t[hedge[k]] (6
 * doubles, the upper triangle), into out[6 (nr i + j) ..]; not divided by
 * pi r^2.
 */
RK_EXPORT void mw_curvature_tensors(int64_t n, const int64_t *indptr, const int32_t *indices, const int32_t *hedge,
                                    const double *pos, const double *edge_t, const double *radii, int32_t nr,
                                    const int64_t *sources, int64_t count, double *out, int64_t *mark,
                                    int64_t *epoch, int32_t *stacks, int32_t *seen);

/*
 * For each centre sources[i] and scale j, MSDM2's local score over its
 * statistics window of radius radii[j] (statistics clipping), into
 * out[nr i + j]. x, y (N, nr): the sampled and the matched curvature of each
 * scale; matched (N, 3): the closest points. Returns 0, or 1 (members full)
 * when a window has more than `capacity` members: the caller grows the
 * buffer and calls again (out is then incomplete).
 */
RK_EXPORT int32_t mw_local_scores(int64_t n, const int64_t *indptr, const int32_t *indices, const double *pos,
                                  const double *matched, const double *x, const double *y, const double *radii,
                                  int32_t nr, const int64_t *sources, int64_t count, double *out, int64_t *mark,
                                  int64_t *epoch, int32_t *stacks, int32_t *seen, double *members,
                                  int64_t capacity);

/*
 * Queries [q_begin, q_end) of points p (Q, 3): the exact closest triangle
 * slot of distance.TriangleBVH's tree, refining the guess in best_*.
 * RK_BAD_MODE when the tree has no level or more than 62.
 */
RK_EXPORT int32_t rk_closest(int64_t q_begin, int64_t q_end, const double *p, int64_t n_levels,
                             const int64_t *level_start, const double *lo, const double *hi, int64_t leaf_size,
                             const double *a, const double *b, const double *c, const double *centre,
                             const double *radius, double *best_d2, int64_t *best_slot, double *best_bary);

/*
 * mesh.MeshTopology.build in parts (topology.c), its integers identical to
 * numpy's whatever the parts: P face ranges, then P vertex ranges, each call
 * over all its ranges before the next. cnt (P + 1, n) int64 and side, tmp
 * (3m) int64 are scratch; edges, edge_faces and same_way hold E rows (the
 * sum of rk_topology_sort's counts), the CSR arrays 2E entries, indptr n + 1.
 */
/* Face range t's sides per lo vertex into row = cnt + (t + 1) n; side and tmp's pages of its slots touched. */
RK_EXPORT void rk_topology_count(int64_t f_begin, int64_t f_end, int64_t n, const int64_t *faces, int64_t *row,
                                 int64_t *side, int64_t *tmp);

/* Serial: rows 1 .. parts of cnt, the counts, become each (vertex, face range)'s first bucket slot. */
RK_EXPORT void rk_topology_starts(int64_t n, int64_t parts, int64_t *cnt);

/* Face range t's sides into the buckets: side (hi ends) and tmp (2 (3 face + corner) + forward); row as in count. */
RK_EXPORT void rk_topology_scatter(int64_t f_begin, int64_t f_end, const int64_t *faces, int64_t *row, int64_t *side,
                                   int64_t *tmp);

/*
 * Vertex range r's buckets sorted (ends = cnt + P n, the bucket ends);
 * degree = indptr + 1 gets each vertex's edges to higher ones, row = cnt +
 * r n the range's edges per hi vertex. Returns the range's edge count.
 */
RK_EXPORT int64_t rk_topology_sort(int64_t v_begin, int64_t v_end, int64_t n, const int64_t *ends, int64_t *side,
                                   int64_t *tmp, int64_t *degree, int64_t *row);

/* Serial: indptr, and rows 0 .. parts - 1 of cnt as each (vertex, vertex range)'s first CSR slot from below. */
RK_EXPORT void rk_topology_offsets(int64_t n, int64_t parts, int64_t *indptr, int64_t *cnt);

/* Vertex range r's edges, numbered from e_begin (the edges of the ranges before): edges, edge_faces, same_way. */
RK_EXPORT void rk_topology_edges(int64_t v_begin, int64_t v_end, int64_t e_begin, const int64_t *ends,
                                 const int64_t *side, const int64_t *tmp, int64_t *edges, int64_t *edge_faces,
                                 uint8_t *same_way);

/* Vertex range r's edges [e_begin, e_end) into the CSR: indices, halfedge_edge, halfedge_source; row as in sort. */
RK_EXPORT void rk_topology_csr(int64_t e_begin, int64_t e_end, const int64_t *edges, const int64_t *indptr,
                               int64_t *row, int64_t *indices, int64_t *halfedge_edge, int64_t *halfedge_source);

/* The edges' lengths summed by chunks of RK_LENGTH_CHUNK edges, chunks [c_begin, c_end), each in edge order. */
#define RK_LENGTH_CHUNK 4096
RK_EXPORT void rk_edge_length_sums(int64_t c_begin, int64_t c_end, int64_t n_edges, const double *pos,
                                   const int64_t *edges, double *out);

/*
 * zorder.ZOrder's Morton codes of points [begin, end) (N, 3): per axis
 * clip(floor((p - lo) * scale), 0, 2^21 - 1), the three interleaved x, y, z.
 */
RK_EXPORT void rk_morton_codes(int64_t begin, int64_t end, const double *points, const double *lo, double scale,
                               uint64_t *codes);

/*
 * smoothing.adaptive_smoothing's half-step on vertices [begin, end):
 * pos += factor * (sum / count) of each UMBRELLA row (N, 4) of pos, a
 * row without edge points leaving its vertex in place; numpy's roundings.
 */
RK_EXPORT void rk_umbrella_step(int64_t begin, int64_t end, const double *rows, double factor, double *pos);

/* order (n): the indices sorted stably by codes (numpy's stable argsort); keys, key_tmp, order_tmp (n) scratch. */
RK_EXPORT void rk_sort_codes(int64_t n, const uint64_t *codes, uint64_t *keys, uint64_t *key_tmp, int64_t *order,
                             int64_t *order_tmp);

#endif
