/*
 * The window searches of the roughness (spec §1), for a block of sources.
 *
 * C99, no dependencies, no Python headers: it is loaded with ctypes, so one
 * build serves every Python that Blender ships. It trusts its inputs only
 * because the Python wrapper (native/__init__.py) has checked them: dtypes,
 * contiguity, shapes, index ranges, finite coordinates.
 *
 * The window W(v, r) is the connected part of the open ball |x - p_v| < r
 * reached from v over mesh edges; an edge from a window vertex to a vertex
 * outside the ball gives an edge point where it crosses the sphere. Every
 * quantity below is a sum over the window, so the order of the search does
 * not matter; each source is searched on its own, which makes the result of
 * a source independent of the block and of the thread that computed it.
 *
 * Arithmetic follows the numpy backend (windows.py) operation for operation,
 * so that, built with -ffp-contract=off, the two agree to round-off (only
 * the order of the additions differs).
 */

#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(_WIN32)
#define RK_EXPORT __declspec(dllexport)
#else
#define RK_EXPORT __attribute__((visibility("default")))
#endif

/* One copy of the search per mode, its branches on the mode folded away. */
#if defined(__GNUC__) || defined(__clang__)
#define RK_INLINE static inline __attribute__((always_inline))
#else
#define RK_INLINE static inline
#endif

/* Must equal KERNEL_VERSION in native/__init__.py: the loader refuses any other. */
#define RK_VERSION 4

enum {
    RK_UMBRELLA = 0, /* out: sum of the edge-point vectors e - p_v (3), their count */
    RK_VALUES = 1,   /* out: sums of k per-vertex values over the members (k), member count */
    RK_TENSORS = 2,  /* out: sum of the clipped edge tensors (6) */
    RK_MOMENTS = 3   /* out: MSDM2's Gaussian-weighted moments W, Sx, Sy, Sxx, Syy, Sxy */
};

/* Or'ed into UMBRELLA or VALUES: the sources are searched 64 at a time (gang_rows). */
#define RK_GANGS 16

enum { RK_OK = 0, RK_QUEUE_FULL = 1, RK_BAD_MODE = 2 };

RK_EXPORT int32_t rk_version(void) { return RK_VERSION; }

/* The parameter t in (0, 1] where u + t w meets the sphere of radius r (uu = |u|^2 < r^2). */
static double crossing(double ux, double uy, double uz, double wx, double wy, double wz, double uu,
                       double r2)
{
    double a = wx * wx;
    a += wy * wy;
    a += wz * wz;
    double b = ux * wx;
    b += uy * wy;
    b += uz * wz;
    double c = uu - r2;
    double disc = b * b;
    disc -= a * c;
    double t = sqrt(disc);
    t -= b;
    t /= a;
    /* numpy's clip(t, tiny, 1): a vertex touching the sphere from inside still gives t > 0. */
    if (!(t >= 2.2250738585072014e-308)) t = 2.2250738585072014e-308;
    if (t > 1.0) t = 1.0;
    return t;
}

/*
 * Scratch of one thread: stamp[n] marks the vertices of the current source's
 * window with the current generation, so it is never cleared between
 * sources; *generation survives between calls. The queue holds the window
 * vertices with their offset from the source and squared distance
 * (qinfo, 4 doubles each); capacity is its length in entries. epq/eph
 * collect the edge points (queue slot of the inside end, half-edge) and
 * inh the half-edges inside the ball (TENSORS), capacity each.
 *
 * The search itself is branch-light: every expansion computes the distance
 * (the neighbour's position is in cache anyway) and appends to the queue
 * and to the edge-point list unconditionally, advancing each by a 0/1 flag.
 * Whether a neighbour is already in the window is a coin toss for the
 * branch predictor, and a mispredicted branch costs more than the
 * arithmetic. A stamped vertex always passed d2 < r2 with these very
 * operations, so d2 >= r2 says "out of the ball" whatever its stamp. The
 * sums are then taken over the lists, members first, edge points after.
 */
RK_INLINE int search(int mode, const double *pos, const int64_t *indptr, const int32_t *indices,
                     const int32_t *hedge, const double *data, int64_t k, double r, int64_t v,
                     double *row, int32_t *stamp, int32_t gen, int32_t *queue, double *qinfo,
                     int32_t *epq, int32_t *eph, int32_t *inh, int64_t capacity)
{
    const double r2 = r * r;
    const double sx = pos[3 * v], sy = pos[3 * v + 1], sz = pos[3 * v + 2];
    int64_t head = 0, tail = 1, ne = 0, ni = 0;

    stamp[v] = gen;
    queue[0] = (int32_t)v;
    qinfo[0] = qinfo[1] = qinfo[2] = qinfo[3] = 0.0;
    while (head < tail) {
        const int64_t a = queue[head];
        const int64_t h0 = indptr[a], h1 = indptr[a + 1];
        if (tail + (h1 - h0) > capacity || ne + (h1 - h0) > capacity ||
            (mode == RK_TENSORS && ni + (h1 - h0) > capacity))
            return RK_QUEUE_FULL;
        for (int64_t h = h0; h < h1; h++) {
            const int64_t b = indices[h];
            const double dx = pos[3 * b] - sx;
            const double dy = pos[3 * b + 1] - sy;
            const double dz = pos[3 * b + 2] - sz;
            double d2 = dx * dx;
            d2 += dy * dy;
            d2 += dz * dz;
            const int32_t in = d2 < r2;
            const int32_t old = stamp[b];
            const int32_t fresh = in & (old != gen);
            stamp[b] = fresh ? gen : old;
            queue[tail] = (int32_t)b;
            double *ub = qinfo + 4 * tail;
            ub[0] = dx;
            ub[1] = dy;
            ub[2] = dz;
            ub[3] = d2;
            tail += fresh;
            epq[ne] = (int32_t)head;
            eph[ne] = (int32_t)h;
            ne += 1 - in;
            if (mode == RK_TENSORS) {
                inh[ni] = (int32_t)h;
                ni += in;
            }
        }
        head++;
    }

    double acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    if (mode == RK_VALUES) {
        for (int64_t q = 0; q < tail; q++) {
            const double *dv = data + (int64_t)queue[q] * k;
            for (int64_t c = 0; c < k; c++) acc[c] += dv[c];
        }
    } else if (mode == RK_MOMENTS) {
        const double gauss = -2.0 / (r * r);
        const double cx = data[2 * v], cy = data[2 * v + 1];
        acc[0] = 1.0; /* the source itself: w = exp(0), no deviation */
        for (int64_t q = 1; q < tail; q++) {
            const int64_t b = queue[q];
            const double w = exp(qinfo[4 * q + 3] * gauss);
            const double ex = data[2 * b] - cx, ey = data[2 * b + 1] - cy;
            const double wx = w * ex, wy = w * ey;
            acc[0] += w;
            acc[1] += wx;
            acc[2] += wy;
            acc[3] += wx * ex;
            acc[4] += wy * ey;
            acc[5] += wx * ey;
        }
    } else {
        for (int64_t i = 0; i < ni; i++) {
            const double *et = data + 6 * (int64_t)hedge[inh[i]];
            for (int c = 0; c < 6; c++) acc[c] += 0.5 * et[c];
        }
    }

    /* The edge points: the expansions that left the ball. */
    const double w_edge = exp(-2.0); /* MOMENTS: an edge point lies at d = h, sigma = h / 2 */
    const double cx = mode == RK_MOMENTS ? data[2 * v] : 0.0;
    const double cy = mode == RK_MOMENTS ? data[2 * v + 1] : 0.0;
    for (int64_t e = 0; e < ne; e++) {
        const int64_t q = epq[e], h = eph[e];
        const int64_t a = queue[q], b = indices[h];
        const double *ua = qinfo + 4 * q;
        const double ux = ua[0], uy = ua[1], uz = ua[2], uu = ua[3];
        const double dx = pos[3 * b] - sx;
        const double dy = pos[3 * b + 1] - sy;
        const double dz = pos[3 * b + 2] - sz;
        const double t = crossing(ux, uy, uz, dx - ux, dy - uy, dz - uz, uu, r2);
        if (mode == RK_TENSORS) {
            const double *et = data + 6 * (int64_t)hedge[h];
            for (int c = 0; c < 6; c++) acc[c] += t * et[c];
        } else if (mode == RK_VALUES) {
            for (int64_t c = 0; c < k; c++) acc[c] += (1.0 - t) * data[a * k + c] + t * data[b * k + c];
        } else {
            const double ex = ((1.0 - t) * data[2 * a] + t * data[2 * b]) - cx;
            const double ey = ((1.0 - t) * data[2 * a + 1] + t * data[2 * b + 1]) - cy;
            const double wx_ = w_edge * ex, wy_ = w_edge * ey;
            acc[0] += w_edge;
            acc[1] += wx_;
            acc[2] += wy_;
            acc[3] += wx_ * ex;
            acc[4] += wy_ * ey;
            acc[5] += wx_ * ey;
        }
    }
    if (mode == RK_VALUES) {
        for (int64_t c = 0; c < k; c++) row[c] = acc[c];
        row[k] = (double)(tail + ne);
    } else {
        for (int c = 0; c < 6; c++) row[c] = acc[c];
    }
    return RK_OK;
}

/*
 * The smoothing's sum, in exactly the numpy backend's order of additions:
 * (A branch-free version of this search, as above, measured 13% slower on
 * the dragon: its candidate bookkeeping stores on every expansion.)
 * one BFS level at a time, each level's edge points summed on their own and
 * then added to the total, the next frontier ordered by the last expansion
 * that reached each new vertex. The smoothed positions feed back into ten
 * searches and the curvature of the smoothed mesh; in this order they are
 * bit for bit numpy's. Wide windows (radius >= 3 mean edges) go to
 * gang_rows instead, 2 to 3 times faster, equal to numpy to round-off
 * (1e-12 on every output of the pipeline, tested).
 *
 * cstamp/cpos mark the candidates of the current level (the level counter
 * is generation[1]); cand/cinfo hold them, as many as capacity.
 */
static int search_umbrella(const double *pos, const int64_t *indptr, const int32_t *indices, int64_t n,
                           double r, int64_t v, double *row, int32_t *stamp, int32_t gen,
                           int32_t *cstamp, int32_t *cpos, int64_t *generation, int32_t *queue,
                           double *qinfo, int32_t *cand, double *cinfo, int64_t capacity)
{
    const double r2 = r * r;
    const double sx = pos[3 * v], sy = pos[3 * v + 1], sz = pos[3 * v + 2];
    double acc[3] = {0.0, 0.0, 0.0};
    int64_t count = 0, head = 0, tail = 1;

    stamp[v] = gen;
    queue[0] = (int32_t)v;
    qinfo[0] = qinfo[1] = qinfo[2] = qinfo[3] = 0.0;
    while (head < tail) {
        if (generation[1] >= INT32_MAX - 1) {
            memset(cstamp, 0, (size_t)n * sizeof(int32_t));
            generation[1] = 0;
        }
        const int32_t level = (int32_t)++generation[1];
        const int64_t level_end = tail;
        int64_t nc = 0;
        double lacc[3] = {0.0, 0.0, 0.0};
        for (int64_t q = head; q < level_end; q++) {
            const int64_t a = queue[q];
            const double *ua = qinfo + 4 * q;
            const double ux = ua[0], uy = ua[1], uz = ua[2], uu = ua[3];
            for (int64_t h = indptr[a]; h < indptr[a + 1]; h++) {
                const int64_t b = indices[h];
                if (stamp[b] == gen) continue; /* an inside edge: no edge point */
                if (cstamp[b] == level) {
                    /* Reached again in this level: the later expansion claims it. */
                    const int64_t old = cpos[b];
                    if (nc >= capacity) return RK_QUEUE_FULL;
                    cand[old] = -1;
                    cpos[b] = (int32_t)nc;
                    cand[nc] = (int32_t)b;
                    memcpy(cinfo + 4 * nc, cinfo + 4 * old, 4 * sizeof(double));
                    nc++;
                    continue;
                }
                const double dx = pos[3 * b] - sx;
                const double dy = pos[3 * b + 1] - sy;
                const double dz = pos[3 * b + 2] - sz;
                double d2 = dx * dx;
                d2 += dy * dy;
                d2 += dz * dz;
                if (d2 < r2) {
                    if (nc >= capacity) return RK_QUEUE_FULL;
                    cstamp[b] = level;
                    cpos[b] = (int32_t)nc;
                    cand[nc] = (int32_t)b;
                    double *cb = cinfo + 4 * nc;
                    cb[0] = dx;
                    cb[1] = dy;
                    cb[2] = dz;
                    cb[3] = d2;
                    nc++;
                    continue;
                }
                double wx = dx - ux, wy = dy - uy, wz = dz - uz;
                const double t = crossing(ux, uy, uz, wx, wy, wz, uu, r2);
                wx *= t;
                wx += ux;
                wy *= t;
                wy += uy;
                wz *= t;
                wz += uz;
                lacc[0] += wx;
                lacc[1] += wy;
                lacc[2] += wz;
                count++;
            }
        }
        acc[0] += lacc[0];
        acc[1] += lacc[1];
        acc[2] += lacc[2];
        head = level_end;
        for (int64_t c = 0; c < nc; c++) {
            const int32_t b = cand[c];
            if (b < 0) continue;
            if (tail >= capacity) return RK_QUEUE_FULL;
            stamp[b] = gen;
            queue[tail] = b;
            memcpy(qinfo + 4 * tail, cinfo + 4 * c, 4 * sizeof(double));
            tail++;
        }
    }
    row[0] = acc[0];
    row[1] = acc[1];
    row[2] = acc[2];
    row[3] = (double)count;
    return RK_OK;
}


/* Sources searched together by the smoothing: one bit each in a 64-bit mask. */
#define RK_GANG 64
#define RK_GROUP 8
#define RK_GROUPS (RK_GANG / RK_GROUP)

#if defined(__GNUC__) || defined(__clang__)
#define RK_CTZ(x) __builtin_ctzll(x)
#else
static int RK_CTZ(uint64_t x)
{
    int i = 0;
    while (!(x & 1)) x >>= 1, i++;
    return i;
}
#endif

/*
 * The umbrella rows of up to 64 sources at once (a "gang", neighbours in
 * Z-order, so their windows overlap nearly whole). Each vertex met gets
 * inball, the sources whose open ball holds it, and reach, the sources whose
 * window holds it: a vertex joins source i's window when a neighbour in it
 * has bit i and the vertex is in ball i. Propagating the bits to a fixed
 * point gives each source exactly its connected window (spec §1), and the
 * ball tests of all 64 sources run as one straight loop, where one search
 * per source pays a data-dependent branch per expansion.
 *
 * Each source's edge points are then summed in the order of their inside
 * vertex's index and its CSR slot, the same whatever the gang, block or
 * thread: a row depends on its own window only. (Not numpy's order of
 * additions: equal to it to round-off.)
 *
 * Scratch: stamp (n) marks the vertices met by this gang with gen, lidx (n)
 * their local slot; lvert (capacity) their indices; bits (2 * capacity)
 * reach and inball; ring (capacity) the work queue, queued (capacity) its
 * flags, order and tmp (capacity each) the sort.
 */
RK_INLINE int gang_rows(int mode, const double *pos, const int64_t *indptr, const int32_t *indices,
                         const double *data, int64_t k, double r,
                         const int64_t *src, int64_t ns, double *out, int64_t width, int32_t *stamp,
                         int32_t gen, int32_t *lidx, int32_t *lvert, uint64_t *bits, int32_t *ring,
                         int32_t *queued, int32_t *order, int32_t *tmp, int64_t capacity)
{
    const double r2 = r * r;
    double sx[RK_GANG], sy[RK_GANG], sz[RK_GANG];
    for (int64_t i = 0; i < RK_GANG; i++) {
        /* Padding sources at infinity hold nothing: inf - x is inf, never < r2. */
        sx[i] = i < ns ? pos[3 * src[i]] : INFINITY;
        sy[i] = i < ns ? pos[3 * src[i] + 1] : INFINITY;
        sz[i] = i < ns ? pos[3 * src[i] + 2] : INFINITY;
    }
    /*
     * The ball tests by groups of 8 sources: a vertex beyond every ball of a
     * group (farther than r + R from its centre, R the group's radius) or
     * within all of them (nearer than r - R) skips the group's 8 tests. The
     * margins of 1e-9 are far beyond the round-off of d2, so the shortcuts
     * decide exactly as the test d2 < r2 itself.
     */
    double gx[RK_GROUPS], gy[RK_GROUPS], gz[RK_GROUPS], g_out2[RK_GROUPS], g_in2[RK_GROUPS];
    uint64_t g_all[RK_GROUPS];
    for (int g = 0; g < RK_GROUPS; g++) {
        const int64_t i0 = RK_GROUP * g, i1 = ns < i0 + RK_GROUP ? ns : i0 + RK_GROUP;
        gx[g] = gy[g] = gz[g] = 0.0;
        g_out2[g] = -1.0, g_in2[g] = -1.0, g_all[g] = 0;
        if (i1 <= i0) continue; /* no source here: every vertex skips it */
        for (int64_t i = i0; i < i1; i++) gx[g] += sx[i], gy[g] += sy[i], gz[g] += sz[i];
        gx[g] /= (double)(i1 - i0), gy[g] /= (double)(i1 - i0), gz[g] /= (double)(i1 - i0);
        double radius = 0.0;
        for (int64_t i = i0; i < i1; i++) {
            const double dx = sx[i] - gx[g], dy = sy[i] - gy[g], dz = sz[i] - gz[g];
            const double d = sqrt(dx * dx + dy * dy + dz * dz);
            if (d > radius) radius = d;
        }
        radius = radius * (1.0 + 1e-9) + 1e-300;
        g_out2[g] = (r + radius) * (r + radius) * (1.0 + 1e-9);
        if (radius < r) g_in2[g] = (r - radius) * (r - radius) * (1.0 - 1e-9);
        for (int64_t i = i0; i < i1; i++) g_all[g] |= (uint64_t)1 << i;
    }
    int64_t nl = 0, head = 0, count = 0;

#define RK_TOUCH(b, slot)                                                                  \
    do {                                                                                   \
        if (stamp[b] == gen) {                                                             \
            slot = lidx[b];                                                                \
        } else {                                                                           \
            if (nl >= capacity) return RK_QUEUE_FULL;                                      \
            stamp[b] = gen;                                                                \
            lidx[b] = (int32_t)nl;                                                         \
            lvert[nl] = (int32_t)(b);                                                      \
            const double px = pos[3 * (b)], py = pos[3 * (b) + 1], pz = pos[3 * (b) + 2]; \
            uint64_t m = 0;                                                                \
            for (int g = 0; g < RK_GROUPS; g++) {                                          \
                const double ex = px - gx[g], ey = py - gy[g], ez = pz - gz[g];            \
                const double e2 = ex * ex + ey * ey + ez * ez;                             \
                if (e2 >= g_out2[g]) continue;                                             \
                if (e2 <= g_in2[g]) {                                                      \
                    m |= g_all[g];                                                         \
                    continue;                                                              \
                }                                                                          \
                for (int i = RK_GROUP * g; i < RK_GROUP * (g + 1); i++) {                  \
                    const double dx = px - sx[i], dy = py - sy[i], dz = pz - sz[i];        \
                    double d2 = dx * dx;                                                   \
                    d2 += dy * dy;                                                         \
                    d2 += dz * dz;                                                         \
                    m |= (uint64_t)(d2 < r2) << i;                                         \
                }                                                                          \
            }                                                                              \
            bits[2 * nl] = 0;                                                              \
            bits[2 * nl + 1] = m;                                                          \
            queued[nl] = 0;                                                                \
            slot = (int32_t)nl++;                                                          \
        }                                                                                  \
    } while (0)

    for (int64_t i = 0; i < ns; i++) {
        int32_t l;
        const int64_t v = src[i];
        RK_TOUCH(v, l);
        bits[2 * l] |= (uint64_t)1 << i;
        if (!queued[l]) {
            queued[l] = 1;
            ring[head + count] = l; /* head is 0 here */
            count++;
        }
    }
    while (count > 0) {
        const int32_t l = ring[head];
        if (++head == capacity) head = 0;
        count--;
        queued[l] = 0;
        const int64_t a = lvert[l];
        for (int64_t h = indptr[a]; h < indptr[a + 1]; h++) {
            const int64_t b = indices[h];
            int32_t lb;
            RK_TOUCH(b, lb);
            const uint64_t grow = bits[2 * l] & bits[2 * lb + 1] & ~bits[2 * lb];
            if (grow) {
                bits[2 * lb] |= grow;
                if (!queued[lb]) {
                    queued[lb] = 1;
                    const int64_t at = head + count;
                    ring[at < capacity ? at : at - capacity] = lb;
                    count++;
                }
            }
        }
    }
#undef RK_TOUCH

    /* The reached vertices by index: an LSD radix sort, 11 bits a pass. */
    int64_t nr = 0;
    int32_t top = 0;
    for (int64_t l = 0; l < nl; l++) {
        if (bits[2 * l]) {
            order[nr++] = (int32_t)l;
            if (lvert[l] > top) top = lvert[l];
        }
    }
    for (int shift = 0; shift < 32 && (top >> shift) > 0; shift += 8) {
        int32_t hist[256];
        memset(hist, 0, sizeof hist);
        for (int64_t j = 0; j < nr; j++) hist[(lvert[order[j]] >> shift) & 255]++;
        int32_t sum = 0;
        for (int d = 0; d < 256; d++) {
            const int32_t c = hist[d];
            hist[d] = sum;
            sum += c;
        }
        for (int64_t j = 0; j < nr; j++) tmp[hist[(lvert[order[j]] >> shift) & 255]++] = order[j];
        memcpy(order, tmp, (size_t)nr * sizeof(int32_t));
    }

    /* UMBRELLA: the edge-point vectors (3); VALUES: the k value sums. */
    double acc[RK_GANG][8];
    int64_t cnt[RK_GANG];
    memset(acc, 0, sizeof acc);
    memset(cnt, 0, sizeof cnt);
    if (mode == RK_VALUES) {
        for (int64_t j = 0; j < nr; j++) {
            const int32_t l = order[j];
            const double *dv = data + (int64_t)lvert[l] * k;
            uint64_t reach = bits[2 * l];
            while (reach) {
                const int i = RK_CTZ(reach);
                reach &= reach - 1;
                for (int64_t c = 0; c < k; c++) acc[i][c] += dv[c];
                cnt[i]++;
            }
        }
    }
    for (int64_t j = 0; j < nr; j++) {
        const int32_t l = order[j];
        const int64_t a = lvert[l];
        const uint64_t reach = bits[2 * l];
        for (int64_t h = indptr[a]; h < indptr[a + 1]; h++) {
            const int64_t b = indices[h];
            uint64_t out_of = reach & ~bits[2 * (int64_t)lidx[b] + 1];
            while (out_of) {
                const int i = RK_CTZ(out_of);
                out_of &= out_of - 1;
                /* As the one-source search: u = p_a - p_s, the edge a + t (b - a). */
                const double ux = pos[3 * a] - sx[i], uy = pos[3 * a + 1] - sy[i], uz = pos[3 * a + 2] - sz[i];
                double uu = ux * ux;
                uu += uy * uy;
                uu += uz * uz;
                const double dx = pos[3 * b] - sx[i], dy = pos[3 * b + 1] - sy[i], dz = pos[3 * b + 2] - sz[i];
                double wx = dx - ux, wy = dy - uy, wz = dz - uz;
                const double t = crossing(ux, uy, uz, wx, wy, wz, uu, r2);
                if (mode == RK_VALUES) {
                    for (int64_t c = 0; c < k; c++) acc[i][c] += (1.0 - t) * data[a * k + c] + t * data[b * k + c];
                } else {
                    wx *= t;
                    wx += ux;
                    wy *= t;
                    wy += uy;
                    wz *= t;
                    wz += uz;
                    acc[i][0] += wx;
                    acc[i][1] += wy;
                    acc[i][2] += wz;
                }
                cnt[i]++;
            }
        }
    }
    const int64_t sums = mode == RK_VALUES ? k : 3;
    for (int64_t i = 0; i < ns; i++) {
        double *row = out + src[i] * width;
        for (int64_t c = 0; c < sums; c++) row[c] = acc[i][c];
        row[sums] = (double)cnt[i];
    }
    return RK_OK;
}

/*
 * The rows of sources[0 .. n_sources) for one mode, written at out[source * width].
 *
 * pos (n, 3) interleaved; indptr (n + 1), indices and hedge (the undirected
 * edge of each CSR slot) int32 of length indptr[n]; data per mode: unused
 * (UMBRELLA), (n, k) values (VALUES, k <= 7), (E, 6) edge tensors
 * (TENSORS), (n, 2) curvatures X and Y (MOMENTS). Returns RK_QUEUE_FULL
 * when a window outgrows the queue: the caller grows it and calls again
 * (rows already written are simply written again). The scratch: stamp,
 * cstamp and cpos (n each, zero at first), generation (2), queue and cand
 * (capacity, cand one more), qinfo and cinfo (4 * capacity), epbuf
 * (3 * capacity), mbuf (2 * capacity). mode | RK_GANGS (UMBRELLA or VALUES
 * only) searches the sources 64 at a time, in the order given (gang_rows).
 */
RK_EXPORT int32_t rk_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                             const int32_t *indices, const int32_t *hedge, const double *data,
                             int64_t k, double radius, const int64_t *sources, int64_t n_sources,
                             double *out, int64_t width, int32_t *stamp, int32_t *cstamp,
                             int32_t *cpos, int64_t *generation, int32_t *queue, double *qinfo,
                             int32_t *cand, double *cinfo, int32_t *epbuf, uint64_t *mbuf,
                             int64_t capacity)
{
    const int gang = (mode & RK_GANGS) != 0;
    mode &= ~RK_GANGS;
    if (mode < RK_UMBRELLA || mode > RK_MOMENTS || (mode == RK_VALUES && (k < 1 || k > 7)) ||
        (gang && mode != RK_UMBRELLA && mode != RK_VALUES))
        return RK_BAD_MODE;
    if (gang) {
        for (int64_t i = 0; i < n_sources; i += RK_GANG) {
            if (generation[0] >= INT32_MAX - 1) {
                memset(stamp, 0, (size_t)n * sizeof(int32_t));
                generation[0] = 0;
            }
            const int32_t gen = (int32_t)++generation[0];
            const int64_t ns = n_sources - i < RK_GANG ? n_sources - i : RK_GANG;
            const int status =
                mode == RK_UMBRELLA
                    ? gang_rows(RK_UMBRELLA, pos, indptr, indices, data, k, radius, sources + i, ns, out, width,
                                stamp, gen, cpos, queue, mbuf, epbuf, cand, epbuf + capacity,
                                epbuf + 2 * capacity, capacity)
                    : gang_rows(RK_VALUES, pos, indptr, indices, data, k, radius, sources + i, ns, out, width,
                                stamp, gen, cpos, queue, mbuf, epbuf, cand, epbuf + capacity,
                                epbuf + 2 * capacity, capacity);
            if (status != RK_OK) return status;
        }
        return RK_OK;
    }
    for (int64_t i = 0; i < n_sources; i++) {
        if (generation[0] >= INT32_MAX - 1) {
            memset(stamp, 0, (size_t)n * sizeof(int32_t));
            generation[0] = 0;
        }
        const int32_t gen = (int32_t)++generation[0];
        const int64_t v = sources[i];
        int status = RK_OK;
        switch (mode) {
        case RK_UMBRELLA:
            status = search_umbrella(pos, indptr, indices, n, radius, v, out + v * width, stamp, gen,
                                     cstamp, cpos, generation, queue, qinfo, cand, cinfo, capacity);
            break;
        case RK_VALUES:
            status = search(RK_VALUES, pos, indptr, indices, hedge, data, k, radius, v,
                            out + v * width, stamp, gen, queue, qinfo, epbuf, epbuf + capacity,
                            epbuf + 2 * capacity, capacity);
            break;
        case RK_TENSORS:
            status = search(RK_TENSORS, pos, indptr, indices, hedge, data, k, radius, v,
                            out + v * width, stamp, gen, queue, qinfo, epbuf, epbuf + capacity,
                            epbuf + 2 * capacity, capacity);
            break;
        default:
            status = search(RK_MOMENTS, pos, indptr, indices, hedge, data, k, radius, v,
                            out + v * width, stamp, gen, queue, qinfo, epbuf, epbuf + capacity,
                            epbuf + 2 * capacity, capacity);
            break;
        }
        if (status != RK_OK) return status;
    }
    return RK_OK;
}

/*
 * C(v) / (D / 2) of tensors [begin, end) (6 upper-triangle entries each): the sum of the
 * two largest eigenvalue magnitudes, i.e. |k1| + |k2| with the normal's
 * eigenvalue (the one nearest zero) dropped (spec §2).
 *
 * Cyclic Jacobi rotations: unlike the closed form (the roots of the
 * characteristic cubic through acos), whose error grows to sqrt(ulp) near
 * the repeated eigenvalues of a sphere, Jacobi's eigenvalues are exact to a
 * few ulp of the tensor's norm, as LAPACK's, and it needs no library.
 */
RK_EXPORT void rk_curvature_magnitudes(int64_t begin, int64_t end, const double *tensors, double *out)
{
    for (int64_t i = begin; i < end; i++) {
        const double *t6 = tensors + 6 * i;
        double a[3][3] = {{t6[0], t6[1], t6[2]}, {t6[1], t6[3], t6[4]}, {t6[2], t6[4], t6[5]}};
        for (int sweep = 0; sweep < 64; sweep++) {
            if (a[0][1] == 0.0 && a[0][2] == 0.0 && a[1][2] == 0.0) break;
            for (int pq = 0; pq < 3; pq++) {
                const int p = pq == 2 ? 1 : 0, q = pq == 0 ? 1 : 2, o = 3 - p - q;
                const double apq = a[p][q];
                if (apq == 0.0) continue;
                const double app = a[p][p], aqq = a[q][q];
                /* Below the round-off of both diagonal entries: it moves no eigenvalue. */
                if (fabs(app) + 1e3 * fabs(apq) == fabs(app) && fabs(aqq) + 1e3 * fabs(apq) == fabs(aqq)) {
                    a[p][q] = a[q][p] = 0.0;
                    continue;
                }
                const double theta = (aqq - app) / (2.0 * apq);
                double t;
                if (fabs(theta) > 1e150) {
                    t = 0.5 / theta; /* theta^2 would overflow */
                } else {
                    t = 1.0 / (fabs(theta) + sqrt(theta * theta + 1.0));
                    if (theta < 0.0) t = -t;
                }
                const double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                a[p][p] = app - t * apq;
                a[q][q] = aqq + t * apq;
                a[p][q] = a[q][p] = 0.0;
                const double aop = a[o][p], aoq = a[o][q];
                a[o][p] = a[p][o] = c * aop - s * aoq;
                a[o][q] = a[q][o] = s * aop + c * aoq;
            }
        }
        const double e0 = fabs(a[0][0]), e1 = fabs(a[1][1]), e2 = fabs(a[2][2]);
        const double lo = e0 < e1 ? (e0 < e2 ? e0 : e2) : (e1 < e2 ? e1 : e2);
        /* The two largest of three: the total less the smallest, summed without it. */
        out[i] = lo == e0 ? e1 + e2 : (lo == e1 ? e0 + e2 : e0 + e1);
    }
}

/*
 * Unit normal of face f into nrm (zero where its double area is at most
 * tiny2 or not finite, then returns 1): mesh.face_normals, operation for
 * operation, with the flipped faces' normals negated.
 */
static int face_normal(const double *pos, const int64_t *faces, const uint8_t *flip, double tiny2,
                       int64_t f, double *nrm)
{
    const double *p0 = pos + 3 * faces[3 * f], *p1 = pos + 3 * faces[3 * f + 1],
                 *p2 = pos + 3 * faces[3 * f + 2];
    const double ax = p1[0] - p0[0], ay = p1[1] - p0[1], az = p1[2] - p0[2];
    const double bx = p2[0] - p0[0], by = p2[1] - p0[1], bz = p2[2] - p0[2];
    double cx = ay * bz;
    cx -= az * by;
    double cy = az * bx;
    cy -= ax * bz;
    double cz = ax * by;
    cz -= ay * bx;
    double nn = cx * cx;
    nn += cy * cy;
    nn += cz * cz;
    const double norm = sqrt(nn);
    if (norm <= tiny2 || !isfinite(norm)) {
        nrm[0] = nrm[1] = nrm[2] = 0.0;
        return 1;
    }
    const double sign = flip[f] ? -1.0 : 1.0;
    nrm[0] = sign * (cx / norm);
    nrm[1] = sign * (cy / norm);
    nrm[2] = sign * (cz / norm);
    return 0;
}

/*
 * Faces [f_begin, f_end): their unit normals (M, 3) and bad (M), the faces
 * whose normal does not count: degenerate (double area at most tiny2, of
 * the mesh's scale), or, where ref is not NULL (the reference positions,
 * ref_tiny2 their threshold), turned by 60 degrees or more against it
 * (mesh.FOLD_COS). Ranges are independent, for threads.
 */
RK_EXPORT void rk_face_normals(int64_t f_begin, int64_t f_end, const double *pos, const double *ref,
                               const int64_t *faces, const uint8_t *flip, double tiny2, double ref_tiny2,
                               double *normals, uint8_t *bad)
{
    for (int64_t f = f_begin; f < f_end; f++) {
        double *nf = normals + 3 * f;
        bad[f] = (uint8_t)face_normal(pos, faces, flip, tiny2, f, nf);
        if (ref != NULL) {
            double nr[3];
            face_normal(ref, faces, flip, ref_tiny2, f, nr);
            double dot = nf[0] * nr[0];
            dot += nf[1] * nr[1];
            dot += nf[2] * nr[2];
            if (dot < 0.5) bad[f] = 1;
        }
    }
}

/*
 * Edges [e_begin, e_end): beta(e) |e| e_hat e_hat^T as (E, 6) upper
 * triangles (curvature.edge_tensors), beta by mesh.dihedral_angles from the
 * normals and bad of rk_face_normals; mepp2 picks beta = asin(sin theta)
 * over theta itself. edge_faces[e] is (-1, -1) or two faces.
 */
RK_EXPORT void rk_edge_tensors(int64_t e_begin, int64_t e_end, const double *pos, const int64_t *faces,
                               const int64_t *edges, const int64_t *edge_faces, const double *normals,
                               const uint8_t *bad, int32_t mepp2, double *out)
{
    for (int64_t e = e_begin; e < e_end; e++) {
        const int64_t a = edges[2 * e], b = edges[2 * e + 1];
        const int64_t f0 = edge_faces[2 * e], f1 = edge_faces[2 * e + 1];
        double beta = 0.0;
        if (f0 >= 0 && !bad[f0] && !bad[f1]) {
            const double *n0 = normals + 3 * f0, *n1 = normals + 3 * f1;
            double cosv = n0[0] * n1[0];
            cosv += n0[1] * n1[1];
            cosv += n0[2] * n1[2];
            double cx = n0[1] * n1[2];
            cx -= n0[2] * n1[1];
            double cy = n0[2] * n1[0];
            cy -= n0[0] * n1[2];
            double cz = n0[0] * n1[1];
            cz -= n0[1] * n1[0];
            double ss = cx * cx;
            ss += cy * cy;
            ss += cz * cz;
            const double angle = atan2(sqrt(ss), cosv);
            const int64_t far = faces[3 * f1] + faces[3 * f1 + 1] + faces[3 * f1 + 2] - a - b;
            double side = n0[0] * (pos[3 * far] - pos[3 * a]);
            side += n0[1] * (pos[3 * far + 1] - pos[3 * a + 1]);
            side += n0[2] * (pos[3 * far + 2] - pos[3 * a + 2]);
            beta = side > 0 ? -angle : angle; /* convex: the far vertex below the first face */
            if (mepp2) beta = asin(sin(beta));
        }
        const double vx = pos[3 * b] - pos[3 * a], vy = pos[3 * b + 1] - pos[3 * a + 1],
                     vz = pos[3 * b + 2] - pos[3 * a + 2];
        double ll = vx * vx;
        ll += vy * vy;
        ll += vz * vz;
        const double length = sqrt(ll);
        const double scale = length > 0 ? beta / length : 0.0;
        double *o = out + 6 * e;
        o[0] = scale * vx * vx;
        o[1] = scale * vx * vy;
        o[2] = scale * vx * vz;
        o[3] = scale * vy * vy;
        o[4] = scale * vy * vz;
        o[5] = scale * vz * vz;
    }
}

/* ------------------------------------------------------------------------
 * Closest points on a triangle mesh (distance.py's TriangleBVH, in C).
 */

static double dot3(const double *x, const double *y)
{
    double s = x[0] * y[0];
    s += x[1] * y[1];
    s += x[2] * y[2];
    return s;
}

/* distance._closest_on_edges: the nearest of the three edges, for a (near) zero-area triangle. */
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

/* ------------------------------------------------------------------------
 * The topology (mesh.MeshTopology.build, in C, its integers identical).
 */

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
