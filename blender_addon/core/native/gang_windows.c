/*
 * The window sums of UMBRELLA and VALUES for 64 sources at once:
 * rk_gang_windows (roughness_kernel.h). The smoothing's wide windows
 * (radius >= 3 mean edges) and the averages come here.
 */

#include "rk_internal.h"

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
                const double wx = dx - ux, wy = dy - uy, wz = dz - uz;
                const double t = rk_crossing(ux, uy, uz, wx, wy, wz, uu, r2);
                if (mode == RK_VALUES)
                    rk_add_edge_values(acc[i], data, k, a, b, t);
                else
                    rk_add_edge_vector(acc[i], ux, uy, uz, wx, wy, wz, t);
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


/* The gang search of UMBRELLA or VALUES; the arguments as rk_windows' (roughness_kernel.h). */
RK_EXPORT int32_t rk_gang_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                                  const int32_t *indices, const int32_t *hedge, const double *data, int64_t k,
                                  double radius, const int64_t *sources, int64_t n_sources, double *out,
                                  int64_t width, rk_scratch *scratch)
{
    (void)hedge; /* the same arguments as rk_windows: the gangs clip no edge tensor */
    if ((mode != RK_UMBRELLA && mode != RK_VALUES) || (mode == RK_VALUES && (k < 1 || k > 7))) return RK_BAD_MODE;
    int32_t *const epbuf = scratch->epbuf;
    const int64_t capacity = scratch->capacity;
    for (int64_t i = 0; i < n_sources; i += RK_GANG) {
        const int32_t gen = rk_next_generation(scratch->stamp, n, &scratch->generation);
        const int64_t ns = n_sources - i < RK_GANG ? n_sources - i : RK_GANG;
        const int status =
            mode == RK_UMBRELLA
                ? gang_rows(RK_UMBRELLA, pos, indptr, indices, data, k, radius, sources + i, ns, out, width,
                            scratch->stamp, gen, scratch->cpos, scratch->queue, scratch->mbuf, epbuf, scratch->cand,
                            epbuf + capacity, epbuf + 2 * capacity, capacity)
                : gang_rows(RK_VALUES, pos, indptr, indices, data, k, radius, sources + i, ns, out, width,
                            scratch->stamp, gen, scratch->cpos, scratch->queue, scratch->mbuf, epbuf, scratch->cand,
                            epbuf + capacity, epbuf + 2 * capacity, capacity);
        if (status != RK_OK) return status;
    }
    return RK_OK;
}
