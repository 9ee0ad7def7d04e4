/*
 * The window sums of UMBRELLA, VALUES and TENSORS for 64 sources at once:
 * rk_gang_windows (roughness_kernel.h). The smoothing's, the averages' and
 * the curvatures' windows of radius >= native.GANG_RADIUS mean edges come here.
 */

#include "rk_internal.h"

#define RK_GANG 64
#define RK_GROUP 8
#define RK_GROUPS (RK_GANG / RK_GROUP)
#ifndef RK_BLOCK
#define RK_BLOCK 16 /* the members' blocks of indices (VALUES) */
#endif
#define RK_CHUNK 256 /* the edge points' half-edges collected before their crossings */
#if RK_GROUP != 8 || RK_GROUPS % 2
#error "the ball tests spread a group's bit over 8 sources and take the groups two at a time"
#endif

#if (defined(__GNUC__) || defined(__clang__)) && !defined(RK_NO_PREFETCH)
#define RK_PREFETCH(p) __builtin_prefetch(p)
#endif
#ifndef RK_AHEAD
#define RK_AHEAD 32 /* the search's vertices fetched ahead (gang_rows) */
#endif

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

/* |p - c|^2 of two centres c (x, y, z: two each) as the scalar code adds it: (dx dx + dy dy) + dz dz. */
RK_INLINE rk_two rk_two_d2(rk_two px, rk_two py, rk_two pz, const double *x, const double *y, const double *z)
{
    const rk_two dx = RK_TWO_SUB(px, RK_TWO_LOAD(x)), dy = RK_TWO_SUB(py, RK_TWO_LOAD(y));
    const rk_two dz = RK_TWO_SUB(pz, RK_TWO_LOAD(z));
    return RK_TWO_ADD(RK_TWO_ADD(RK_TWO_MUL(dx, dx), RK_TWO_MUL(dy, dy)), RK_TWO_MUL(dz, dz));
}

/* acc, cnt += the crossings of np half-edges (local vertex pl, local CSR slot pe) with the balls of sources pm. */
RK_INLINE void gang_edge_points(int mode, const double *pos, const int64_t *indptr, const int32_t *hedge,
                                const double *data, int64_t k, const int32_t *lvert, const int32_t *lend,
                                const int32_t *lnbr, const double *sx, const double *sy, const double *sz,
                                rk_two R2, const int32_t *pl, const int32_t *pe, const uint64_t *pm, int np,
                                double (*acc)[8], int64_t *cnt)
{
    const rk_two ONE = RK_TWO_SET(1.0);
    for (int p = 0; p < np; p++) {
        const int32_t l = pl[p], e = pe[p];
        uint64_t out_of = pm[p];
        const int64_t a = lvert[l], b = lvert[lnbr[e]];
        const double *et = mode == RK_TENSORS ? data + 6 * (int64_t)hedge[indptr[a] + (e - (l ? lend[l - 1] : 0))] : data;
        const rk_two ax = RK_TWO_SET(pos[3 * a]), ay = RK_TWO_SET(pos[3 * a + 1]);
        const rk_two az = RK_TWO_SET(pos[3 * a + 2]), bx = RK_TWO_SET(pos[3 * b]);
        const rk_two by = RK_TWO_SET(pos[3 * b + 1]), bz = RK_TWO_SET(pos[3 * b + 2]);
        /* Two sources at a time (a lone last one twice, its copy dropped). */
        while (out_of) {
            const int i0 = RK_CTZ(out_of);
            out_of &= out_of - 1;
            /* A lone last source's copy goes to the spare row RK_GANG, without a branch. */
            const int two = out_of != 0, j1 = two ? RK_CTZ(out_of) : i0, i1 = two ? j1 : RK_GANG;
            out_of &= out_of - 1;
            /* As rk_crossing, lane by lane: u = p_a - p_s, w = (p_b - p_s) - u, the edge point u + t w. */
            const rk_two qx = RK_TWO_MAKE(sx[i0], sx[j1]), qy = RK_TWO_MAKE(sy[i0], sy[j1]);
            const rk_two qz = RK_TWO_MAKE(sz[i0], sz[j1]);
            const rk_two ux = RK_TWO_SUB(ax, qx), uy = RK_TWO_SUB(ay, qy), uz = RK_TWO_SUB(az, qz);
            const rk_two wx = RK_TWO_SUB(RK_TWO_SUB(bx, qx), ux), wy = RK_TWO_SUB(RK_TWO_SUB(by, qy), uy);
            const rk_two wz = RK_TWO_SUB(RK_TWO_SUB(bz, qz), uz);
            const rk_two uu = RK_TWO_ADD(RK_TWO_ADD(RK_TWO_MUL(ux, ux), RK_TWO_MUL(uy, uy)), RK_TWO_MUL(uz, uz));
            const rk_two t = rk_crossing_two(ux, uy, uz, wx, wy, wz, uu, R2);
            if (mode == RK_TENSORS) {
                /* As search(): t T, the edge's part inside the ball. */
                for (int c = 0; c < 6; c++) {
                    const rk_two v = RK_TWO_MUL(t, RK_TWO_SET(et[c]));
                    acc[i0][c] += RK_TWO_LO(v);
                    acc[i1][c] += RK_TWO_HI(v);
                }
            } else if (mode == RK_VALUES) {
                /* As rk_add_edge_values: (1 - t) v_a + t v_b. */
                const rk_two s = RK_TWO_SUB(ONE, t);
                for (int64_t c = 0; c < k; c++) {
                    const rk_two v = RK_TWO_ADD(RK_TWO_MUL(s, RK_TWO_SET(data[a * k + c])),
                                                  RK_TWO_MUL(t, RK_TWO_SET(data[b * k + c])));
                    acc[i0][c] += RK_TWO_LO(v);
                    acc[i1][c] += RK_TWO_HI(v);
                }
            } else {
                /* As rk_add_edge_vector: w t + u. */
                const rk_two ex = RK_TWO_ADD(RK_TWO_MUL(wx, t), ux), ey = RK_TWO_ADD(RK_TWO_MUL(wy, t), uy);
                const rk_two ez = RK_TWO_ADD(RK_TWO_MUL(wz, t), uz);
                acc[i0][0] += RK_TWO_LO(ex), acc[i0][1] += RK_TWO_LO(ey), acc[i0][2] += RK_TWO_LO(ez);
                acc[i1][0] += RK_TWO_HI(ex), acc[i1][1] += RK_TWO_HI(ey), acc[i1][2] += RK_TWO_HI(ez);
            }
            cnt[i0]++;
            cnt[i1]++;
        }
    }
}

/*
 * sum[q] += d (k values) and members[q] += weight in the lanes of the
 * sources of m: pair slot q holds sources 2q and 2q + 1, a lane whose source
 * is not in m adds +0.0 (rk_keep_mask).
 */
RK_INLINE void add_to_pair_slots(rk_two (*sum)[7], rk_two *members, uint64_t m, const rk_two *d, int64_t k,
                                 rk_two weight)
{
    uint64_t slots = (m | m >> 1) & 0x5555555555555555ull;
    while (slots) {
        const int s = RK_CTZ(slots);
        slots &= slots - 1;
        const rk_mask keep = rk_keep_mask((unsigned)(m >> s));
        rk_two *const row = sum[s >> 1];
        for (int64_t c = 0; c < k; c++) row[c] = RK_TWO_ADD(row[c], RK_TWO_KEEP(keep, d[c]));
        members[s >> 1] = RK_TWO_ADD(members[s >> 1], RK_TWO_KEEP(keep, weight));
    }
}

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
 * Two phases, so that the propagation never goes back to the mesh's arrays:
 * a plain search of the union meets each vertex once (its ball tests, and the
 * local indices of its neighbours, a local CSR, where it is in some ball: no
 * vertex in none can be reached), then the masks grow to the fixed point by
 * sweeps over those compact local arrays, backward and forward until nothing
 * changes (the search itself is the first forward sweep). Each sweep only adds bits that a neighbour's reach and the
 * vertex's own ball justify, starting from the sources' own bits, so the
 * sweeps end at the least fixed point: exactly the connected windows. (They
 * pull from the neighbours, which equals pushing to them: a mesh's adjacency
 * is symmetric.)
 *
 * Each source's edge points are then summed in the order of their inside
 * vertex's index and its CSR slot, the same whatever the gang, block or
 * thread: a row depends on its own window only. (Not numpy's order of
 * additions: equal to it to round-off.)
 *
 * Scratch: stamp (n) marks the vertices met by this gang with their local
 * slot (base + 1 + slot; *used says the slots taken); lvert (capacity) their
 * indices; reach and inball (capacity each) the masks; lend (capacity) the
 * end of each one's range in lnbr (lnbr_cap), the local CSR; order and tmp
 * (capacity each) the sweeps' lists, then the sort.
 */
RK_INLINE int gang_rows(int mode, int64_t n, const double *pos, const int64_t *indptr, const int32_t *indices,
                         const int32_t *hedge, const double *data, int64_t k, double r,
                         const int64_t *src, int64_t ns, double *out, int64_t width, int32_t *stamp,
                         int32_t base, int64_t *used, int32_t *lvert, uint64_t *reach, uint64_t *inball,
                         int32_t *lend, int32_t *lnbr, int64_t lnbr_cap, int32_t *order, int32_t *tmp,
                         int64_t capacity)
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
    for (int g = 0; g < RK_GROUPS; g++) {
        const int64_t i0 = RK_GROUP * g, i1 = ns < i0 + RK_GROUP ? ns : i0 + RK_GROUP;
        gx[g] = gy[g] = gz[g] = 0.0;
        g_out2[g] = -1.0, g_in2[g] = -1.0;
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
    }
    const uint64_t all = ns < RK_GANG ? ((uint64_t)1 << ns) - 1 : ~(uint64_t)0;
    const rk_two R2 = RK_TWO_SET(r2);
    /*
     * Local slot l of this gang is marked base + 1 + l in stamp: every older
     * mark is at most base, so one load says whether a vertex was met and
     * where (a mark beyond the slots taken, whatever wrote it, is not taken
     * for one). A new vertex gets the next slot without a branch (the slot's
     * entries are written whether it is new or not; nl advances only if it
     * is); its ball tests wait for its turn in the search.
     */
#define RK_TOUCH(b, slot)                                       \
    do {                                                        \
        const int32_t seen = stamp[b] - base - 1;               \
        const int32_t fresh = (uint32_t)seen >= (uint32_t)nl;   \
        slot = fresh ? (int32_t)nl : seen;                      \
        stamp[b] = base + 1 + slot;                             \
        lvert[nl] = (int32_t)(b);                               \
        reach[nl] = 0;                                          \
        nl += fresh;                                            \
    } while (0)

    int64_t nl = 0;
    if (ns > capacity) return RK_QUEUE_FULL;
    for (int64_t i = 0; i < ns; i++) {
        int32_t l;
        const int64_t v = src[i];
        RK_TOUCH(v, l);
        reach[l] |= (uint64_t)1 << i;
    }
    /* The sources are the first slots: they expand even outside their own ball (r tiny), as reach says. */
    const int64_t n_seeds = nl;
    int64_t ne = 0;
    for (int64_t l = 0; l < nl; l++) {
        const int64_t a = lvert[l];
#ifdef RK_PREFETCH
        /*
         * The mesh's arrays of the vertices the search takes next, ahead (the
         * union is a queue: its later slots are already known): RK_AHEAD on,
         * the position and the CSR range; half as far, the neighbours'
         * indices. No effect on the results. (Not for TENSORS: its unions at
         * a few mean edges are small, and gained nothing.)
         */
        if (mode != RK_TENSORS && l + RK_AHEAD < nl) {
            const int64_t f = lvert[l + RK_AHEAD];
            RK_PREFETCH(pos + 3 * f);
            RK_PREFETCH(indptr + f);
        }
        if (mode != RK_TENSORS && l + RK_AHEAD / 2 < nl) RK_PREFETCH(indices + indptr[lvert[l + RK_AHEAD / 2]]);
#endif
        const double px = pos[3 * a], py = pos[3 * a + 1], pz = pos[3 * a + 2];
        const rk_two qx = RK_TWO_SET(px), qy = RK_TWO_SET(py), qz = RK_TWO_SET(pz);
        unsigned in = 0, cut = 0;
        for (int g = 0; g < RK_GROUPS; g += 2) {
            const rk_two e2 = rk_two_d2(qx, qy, qz, gx + g, gy + g, gz + g);
            const unsigned inside = RK_TWO_LE_BITS(e2, RK_TWO_LOAD(g_in2 + g));
            in |= inside << g;
            cut |= (RK_TWO_LT_BITS(e2, RK_TWO_LOAD(g_out2 + g)) & ~inside) << g;
        }
        /* Each group's bit spread over its 8 sources' (RK_GROUP 8). */
        uint64_t m = in;
        m = (m | m << 28) & 0x0000000F0000000Full;
        m = (m | m << 14) & 0x0003000300030003ull;
        m = (m | m << 7) & 0x0101010101010101ull;
        m = (m * 0xFF) & all;
        while (cut) {
            const int g = RK_CTZ(cut);
            cut &= cut - 1;
            /* The group's four pairs side by side, their bits joined after (no chain through m). */
            const int i = RK_GROUP * g;
            const unsigned b0 = RK_TWO_LT_BITS(rk_two_d2(qx, qy, qz, sx + i, sy + i, sz + i), R2);
            const unsigned b1 = RK_TWO_LT_BITS(rk_two_d2(qx, qy, qz, sx + i + 2, sy + i + 2, sz + i + 2), R2);
            const unsigned b2 = RK_TWO_LT_BITS(rk_two_d2(qx, qy, qz, sx + i + 4, sy + i + 4, sz + i + 4), R2);
            const unsigned b3 = RK_TWO_LT_BITS(rk_two_d2(qx, qy, qz, sx + i + 6, sy + i + 6, sz + i + 6), R2);
            m |= (uint64_t)(b0 | b1 << 2 | b2 << 4 | b3 << 6) << i;
        }
        inball[l] = m;
        if (m || l < n_seeds) {
            const int64_t h0 = indptr[a], h1 = indptr[a + 1];
            if (ne + (h1 - h0) > lnbr_cap || nl + (h1 - h0) > capacity) return RK_QUEUE_FULL;
            /* The first forward sweep (below) at the same time: a vertex new here has reach 0. */
            uint64_t pulled = 0;
            for (int64_t h = h0; h < h1; h++) {
                const int64_t b = indices[h];
                int32_t lb;
                RK_TOUCH(b, lb);
                lnbr[ne++] = lb;
                pulled |= reach[lb];
            }
            reach[l] |= pulled & m;
        }
        lend[l] = (int32_t)ne;
    }
#undef RK_TOUCH
    *used = nl;

    /*
     * Sweeps backward and forward (the search above was the first forward
     * one) until nothing changes, each over the vertices that can still grow
     * only (in some ball whose bit they lack: most are full after the first
     * sweep), kept in ascending slots, order and tmp in turn.
     */
    int32_t *const todo = order, *const left = tmp;
    int64_t n_todo = 0;
    for (int64_t l = 0; l < nl; l++) {
        todo[n_todo] = (int32_t)l;
        n_todo += (inball[l] & ~reach[l]) != 0;
    }
    while (n_todo) {
        uint64_t changed = 0;
        int64_t w = n_todo; /* left[w ...] holds those still open, ascending */
        for (int64_t j = n_todo - 1; j >= 0; j--) {
            const int32_t l = todo[j];
            uint64_t m = 0;
            for (int64_t e = l ? lend[l - 1] : 0; e < lend[l]; e++) m |= reach[lnbr[e]];
            const uint64_t grown = reach[l] | (m & inball[l]);
            changed |= grown ^ reach[l];
            reach[l] = grown;
            left[w - 1] = l;
            w -= (inball[l] & ~grown) != 0;
        }
        if (!changed) break;
        changed = 0;
        const int64_t n_left = n_todo - w;
        n_todo = 0;
        for (int64_t j = 0; j < n_left; j++) {
            const int32_t l = left[w + j];
            uint64_t m = 0;
            for (int64_t e = l ? lend[l - 1] : 0; e < lend[l]; e++) m |= reach[lnbr[e]];
            const uint64_t grown = reach[l] | (m & inball[l]);
            changed |= grown ^ reach[l];
            reach[l] = grown;
            todo[n_todo] = l;
            n_todo += (inball[l] & ~grown) != 0;
        }
        if (!changed) break;
    }

    /*
     * The reached vertices by index: an LSD radix sort, 8 bits a pass, of
     * the index less the least (Z-order keeps a gang's indices near each
     * other: mostly two passes, not three).
     */
    int64_t nr = 0;
    int32_t lo = INT32_MAX, hi = 0;
    for (int64_t l = 0; l < nl; l++) {
        const int32_t v = lvert[l], in = reach[l] != 0;
        order[nr] = (int32_t)l;
        nr += in;
        lo = in && v < lo ? v : lo;
        hi = in && v > hi ? v : hi;
    }
    for (int shift = 0; shift < 32 && ((hi - lo) >> shift) > 0; shift += 8) {
        int32_t hist[256];
        memset(hist, 0, sizeof hist);
        for (int64_t j = 0; j < nr; j++) hist[((lvert[order[j]] - lo) >> shift) & 255]++;
        int32_t sum = 0;
        for (int d = 0; d < 256; d++) {
            const int32_t c = hist[d];
            hist[d] = sum;
            sum += c;
        }
        for (int64_t j = 0; j < nr; j++) tmp[hist[((lvert[order[j]] - lo) >> shift) & 255]++] = order[j];
        memcpy(order, tmp, (size_t)nr * sizeof(int32_t));
    }

    /* UMBRELLA: the edge-point vectors (3); VALUES: the k value sums; TENSORS: the clipped edge tensors (6). */
    double acc[RK_GANG + 1][8]; /* and a spare row */
    int64_t cnt[RK_GANG + 1];
    memset(acc, 0, sizeof acc);
    memset(cnt, 0, sizeof cnt);
    if (mode == RK_VALUES) {
        /*
         * The members' values by pair slots: sources 2q and 2q + 1 side by
         * side in the lanes of sum[q] (a vertex reached by one of the two
         * adds +0.0 in the other's lane, which changes nothing: each lane
         * adds as one source alone would). A gang's neighbouring sources
         * share nearly all their members, so a slot mostly takes both: about
         * half the iterations of one source at a time.
         */
        rk_two sum[RK_GANG / 2][7], members[RK_GANG / 2];
        const rk_two ONE = RK_TWO_SET(1.0);
        for (int q = 0; q < RK_GANG / 2; q++) {
            members[q] = RK_TWO_SET(0.0);
            for (int64_t c = 0; c < k; c++) sum[q][c] = RK_TWO_SET(0.0);
        }
        for (int64_t j0 = 0; j0 < nr;) {
            /*
             * By blocks of RK_BLOCK indices (from a multiple of RK_BLOCK), in
             * index order: a block whose every vertex is in the window of
             * source i adds to it its sum, once (that sum taken in index
             * order); otherwise the block's members in i's window add one by
             * one, in index order. Which blocks a source takes whole depends
             * on its window alone, and so does its row (the blocks are the
             * mesh's, not the gang's). Most of a wide window's members are in
             * whole blocks: a source's additions there drop some sixteenfold.
             */
            const int32_t block = lvert[order[j0]] / RK_BLOCK;
            const int64_t first = (int64_t)block * RK_BLOCK;
            const int64_t size = n - first < RK_BLOCK ? n - first : RK_BLOCK;
            uint64_t whole = ~(uint64_t)0;
            int64_t j1 = j0;
            for (; j1 < nr && lvert[order[j1]] / RK_BLOCK == block; j1++) whole &= reach[order[j1]];
            if (j1 - j0 != size) whole = 0;
            if (whole) {
                double b[7];
                for (int64_t c = 0; c < k; c++) b[c] = 0.0;
                for (int64_t j = j0; j < j1; j++) {
                    const double *dv = data + (int64_t)lvert[order[j]] * k;
                    for (int64_t c = 0; c < k; c++) b[c] += dv[c];
                }
                rk_two d[7];
                for (int64_t c = 0; c < k; c++) d[c] = RK_TWO_SET(b[c]);
                add_to_pair_slots(sum, members, whole, d, k, RK_TWO_SET((double)size));
            }
            for (int64_t j = j0; j < j1; j++) {
                const int32_t l = order[j];
                const double *dv = data + (int64_t)lvert[l] * k;
                const uint64_t m = reach[l] & ~whole;
                rk_two d[7];
                for (int64_t c = 0; c < k; c++) d[c] = RK_TWO_SET(dv[c]);
                add_to_pair_slots(sum, members, m, d, k, ONE);
            }
            j0 = j1;
        }
        for (int q = 0; q < RK_GANG / 2; q++) {
            for (int64_t c = 0; c < k; c++) acc[2 * q][c] = RK_TWO_LO(sum[q][c]), acc[2 * q + 1][c] = RK_TWO_HI(sum[q][c]);
            cnt[2 * q] = (int64_t)RK_TWO_LO(members[q]), cnt[2 * q + 1] = (int64_t)RK_TWO_HI(members[q]);
        }
    }
    /*
     * UMBRELLA and VALUES: the edge points in two steps, the half-edges that
     * leave the ball of some source holding their start, each with those
     * sources, appended without a branch (about half the half-edges leave
     * one: a branch there was a coin toss), then their crossings, a chunk at
     * a time, in the same order. TENSORS adds half of each edge inside the
     * ball of a source to it on the way, and takes each half-edge's
     * crossings at once: there the two steps were 1.07 times as long (the
     * inside halves' branch remains, the edge points are fewer).
     */
    int32_t pl[RK_CHUNK], pe[RK_CHUNK];
    uint64_t pm[RK_CHUNK];
    int np = 0;
    for (int64_t j = 0; j < nr; j++) {
        const int32_t l = order[j];
        const uint64_t m = reach[l];
        /* A reached vertex expanded: its range holds its neighbours in CSR order, half-edges indptr[a] on. */
        const int64_t e0 = l ? lend[l - 1] : 0;
        for (int64_t e = e0; e < lend[l]; e++) {
            const uint64_t ib = inball[lnbr[e]];
            pl[np] = l, pe[np] = (int32_t)e, pm[np] = m & ~ib;
            if (mode == RK_TENSORS) {
                /* b in the ball of a source whose window holds a is in that window: half the edge from each end. */
                uint64_t both = m & ib;
                if (both) {
                    const double *et = data + 6 * (int64_t)hedge[indptr[lvert[l]] + (e - e0)];
                    double h[6];
                    for (int c = 0; c < 6; c++) h[c] = 0.5 * et[c];
                    while (both) {
                        const int i = RK_CTZ(both);
                        both &= both - 1;
                        for (int c = 0; c < 6; c++) acc[i][c] += h[c];
                    }
                }
                if (pm[np])
                    gang_edge_points(mode, pos, indptr, hedge, data, k, lvert, lend, lnbr, sx, sy, sz, R2, pl, pe,
                                     pm, 1, acc, cnt);
                continue;
            }
            np += pm[np] != 0;
            if (np == RK_CHUNK) {
                gang_edge_points(mode, pos, indptr, hedge, data, k, lvert, lend, lnbr, sx, sy, sz, R2, pl, pe, pm,
                                 np, acc, cnt);
                np = 0;
            }
        }
    }
    gang_edge_points(mode, pos, indptr, hedge, data, k, lvert, lend, lnbr, sx, sy, sz, R2, pl, pe, pm, np, acc,
                     cnt);
    const int64_t sums = mode == RK_VALUES ? k : mode == RK_TENSORS ? 6 : 3;
    for (int64_t i = 0; i < ns; i++) {
        double *row = out + src[i] * width;
        for (int64_t c = 0; c < sums; c++) row[c] = acc[i][c];
        if (mode != RK_TENSORS) row[sums] = (double)cnt[i]; /* TENSORS has no count */
    }
    return RK_OK;
}


/* The gang search of UMBRELLA, VALUES or TENSORS; the arguments as rk_windows' (roughness_kernel.h). */
RK_EXPORT int32_t rk_gang_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                                  const int32_t *indices, const int32_t *hedge, const double *data, int64_t k,
                                  double radius, const int64_t *sources, int64_t n_sources, double *out,
                                  int64_t width, rk_scratch *scratch)
{
    if ((mode != RK_UMBRELLA && mode != RK_VALUES && mode != RK_TENSORS) || (mode == RK_VALUES && (k < 1 || k > 7)))
        return RK_BAD_MODE;
    /*
     * The scratch's arrays in the gangs' roles: the search's offsets (qinfo,
     * 4 capacity doubles, which the gangs do not use) hold the local CSR.
     */
    const int64_t capacity = scratch->capacity;
    int32_t *const lvert = scratch->queue, *const lend = scratch->cand, *const lnbr = (int32_t *)scratch->qinfo;
    uint64_t *const reach = scratch->mbuf, *const inball = scratch->mbuf + capacity;
    int32_t *const order = scratch->epbuf, *const tmp = scratch->epbuf + capacity;
    const int64_t lnbr_cap = 8 * capacity;
    for (int64_t i = 0; i < n_sources; i += RK_GANG) {
        /* This gang's marks are base + 1 ... base + capacity at most (gang_rows). */
        if (scratch->generation > INT32_MAX - 1 - capacity) {
            memset(scratch->stamp, 0, (size_t)n * sizeof(int32_t));
            scratch->generation = 0;
        }
        const int32_t base = (int32_t)scratch->generation;
        const int64_t ns = n_sources - i < RK_GANG ? n_sources - i : RK_GANG;
        int64_t used = 0;
        int status;
        if (mode == RK_UMBRELLA)
            status = gang_rows(RK_UMBRELLA, n, pos, indptr, indices, hedge, data, 0, radius, sources + i, ns, out, width,
                               scratch->stamp, base, &used, lvert, reach, inball, lend, lnbr, lnbr_cap, order, tmp,
                               capacity);
        else if (mode == RK_TENSORS)
            status = gang_rows(RK_TENSORS, n, pos, indptr, indices, hedge, data, 0, radius, sources + i, ns, out, width,
                               scratch->stamp, base, &used, lvert, reach, inball, lend, lnbr, lnbr_cap, order, tmp,
                               capacity);
        else if (k == 1) /* the averages: one value */
            status = gang_rows(RK_VALUES, n, pos, indptr, indices, hedge, data, 1, radius, sources + i, ns, out, width,
                               scratch->stamp, base, &used, lvert, reach, inball, lend, lnbr, lnbr_cap, order, tmp,
                               capacity);
        else
            status = gang_rows(RK_VALUES, n, pos, indptr, indices, hedge, data, k, radius, sources + i, ns, out, width,
                               scratch->stamp, base, &used, lvert, reach, inball, lend, lnbr, lnbr_cap, order, tmp,
                               capacity);
        /* A gang cut short may have marked up to capacity slots. */
        scratch->generation += status == RK_OK ? used : capacity;
        if (status != RK_OK) return status;
    }
    return RK_OK;
}
