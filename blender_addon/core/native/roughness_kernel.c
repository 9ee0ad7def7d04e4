/*
 * The window searches of the roughness (spec §1), one source at a time:
 * rk_windows (roughness_kernel.h). The gangs (64 sources at once) are in
 * gang_windows.c.
 *
 * The window W(v, r) is the connected part of the open ball |x - p_v| < r
 * reached from v over mesh edges; an edge from a window vertex to a vertex
 * outside the ball gives an edge point where it crosses the sphere. Every
 * quantity below is a sum over the window, so the order of the search does
 * not matter; each source is searched on its own, which makes the result of
 * a source independent of the block and of the thread that computed it.
 */

#include "rk_internal.h"

RK_EXPORT int32_t rk_version(void) { return RK_VERSION; }

/*
 * Scratch of one thread: stamp[n] marks the vertices of the current source's
 * window with the current generation, so it is never cleared between
 * sources; scratch->generation survives between calls. The queue holds the window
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
 * A member's qinfo is written when it leaves the queue, by the operations
 * that found it: four stores a member rather than at every expansion (0.87
 * times the time of the averages' windows on Armadillo, the same bits).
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
    while (head < tail) {
        const int64_t a = queue[head];
        const int64_t h0 = indptr[a], h1 = indptr[a + 1];
        if (tail + (h1 - h0) > capacity || ne + (h1 - h0) > capacity ||
            (mode == RK_TENSORS && ni + (h1 - h0) > capacity))
            return RK_QUEUE_FULL;
        {
            /* a's offset, by the operations that found it (the source's: zeros): once a member, not at each expansion. */
            double *ua = qinfo + 4 * head;
            ua[0] = pos[3 * a] - sx;
            ua[1] = pos[3 * a + 1] - sy;
            ua[2] = pos[3 * a + 2] - sz;
            double d2 = ua[0] * ua[0];
            d2 += ua[1] * ua[1];
            d2 += ua[2] * ua[2];
            ua[3] = d2;
        }
        for (int64_t h = h0; h < h1; h++) {
            const int64_t b = indices[h];
            double dx, dy, dz;
            const double d2 = rk_offset_d2(pos, b, sx, sy, sz, &dx, &dy, &dz);
            const int64_t in = d2 < r2;
            const int32_t old = stamp[b];
            const int64_t fresh = in & (old != gen);
            stamp[b] = fresh ? gen : old;
            queue[tail] = (int32_t)b;
            tail += fresh;
            epq[ne] = (int32_t)head;
            eph[ne] = (int32_t)(mode == RK_TENSORS ? h : b); /* TENSORS reads the edge, the others the end */
            ne += in ^ 1;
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
            rk_add_moments(acc, w, data[2 * b] - cx, data[2 * b + 1] - cy);
        }
    } else {
        /* The six sums two by two (lane by lane the scalar additions), and the edge points' crossings two at once. */
        const rk_two half = RK_TWO_SET(0.5);
        rk_two s01 = RK_TWO_SET(0.0), s23 = RK_TWO_SET(0.0), s45 = RK_TWO_SET(0.0);
        for (int64_t i = 0; i < ni; i++) {
            const double *et = data + 6 * (int64_t)hedge[inh[i]];
            s01 = RK_TWO_ADD(s01, RK_TWO_MUL(half, RK_TWO_LOAD(et)));
            s23 = RK_TWO_ADD(s23, RK_TWO_MUL(half, RK_TWO_LOAD(et + 2)));
            s45 = RK_TWO_ADD(s45, RK_TWO_MUL(half, RK_TWO_LOAD(et + 4)));
        }
        const rk_two rr = RK_TWO_SET(r2);
        int64_t e = 0;
        for (; e + 1 < ne; e += 2) {
            const int64_t q0 = epq[e], h0 = eph[e], q1 = epq[e + 1], h1 = eph[e + 1];
            const int64_t b0 = indices[h0], b1 = indices[h1];
            const double *u0 = qinfo + 4 * q0, *u1 = qinfo + 4 * q1;
            const rk_two ux = RK_TWO_MAKE(u0[0], u1[0]), uy = RK_TWO_MAKE(u0[1], u1[1]);
            const rk_two uz = RK_TWO_MAKE(u0[2], u1[2]), uu = RK_TWO_MAKE(u0[3], u1[3]);
            const rk_two dx = RK_TWO_MAKE(pos[3 * b0] - sx, pos[3 * b1] - sx);
            const rk_two dy = RK_TWO_MAKE(pos[3 * b0 + 1] - sy, pos[3 * b1 + 1] - sy);
            const rk_two dz = RK_TWO_MAKE(pos[3 * b0 + 2] - sz, pos[3 * b1 + 2] - sz);
            const rk_two t = rk_crossing_two(ux, uy, uz, RK_TWO_SUB(dx, ux), RK_TWO_SUB(dy, uy), RK_TWO_SUB(dz, uz),
                                             uu, rr);
            const rk_two t0 = RK_TWO_SET(RK_TWO_LO(t)), t1 = RK_TWO_SET(RK_TWO_HI(t));
            const double *et0 = data + 6 * (int64_t)hedge[h0], *et1 = data + 6 * (int64_t)hedge[h1];
            s01 = RK_TWO_ADD(s01, RK_TWO_MUL(t0, RK_TWO_LOAD(et0)));
            s23 = RK_TWO_ADD(s23, RK_TWO_MUL(t0, RK_TWO_LOAD(et0 + 2)));
            s45 = RK_TWO_ADD(s45, RK_TWO_MUL(t0, RK_TWO_LOAD(et0 + 4)));
            s01 = RK_TWO_ADD(s01, RK_TWO_MUL(t1, RK_TWO_LOAD(et1)));
            s23 = RK_TWO_ADD(s23, RK_TWO_MUL(t1, RK_TWO_LOAD(et1 + 2)));
            s45 = RK_TWO_ADD(s45, RK_TWO_MUL(t1, RK_TWO_LOAD(et1 + 4)));
        }
        if (e < ne) {
            const int64_t q = epq[e], h = eph[e], b = indices[h];
            const double *ua = qinfo + 4 * q;
            const double t = rk_crossing(ua[0], ua[1], ua[2], (pos[3 * b] - sx) - ua[0], (pos[3 * b + 1] - sy) - ua[1],
                                         (pos[3 * b + 2] - sz) - ua[2], ua[3], r2);
            const double *et = data + 6 * (int64_t)hedge[h];
            const rk_two tt = RK_TWO_SET(t);
            s01 = RK_TWO_ADD(s01, RK_TWO_MUL(tt, RK_TWO_LOAD(et)));
            s23 = RK_TWO_ADD(s23, RK_TWO_MUL(tt, RK_TWO_LOAD(et + 2)));
            s45 = RK_TWO_ADD(s45, RK_TWO_MUL(tt, RK_TWO_LOAD(et + 4)));
        }
        RK_TWO_STORE(row, s01);
        RK_TWO_STORE(row + 2, s23);
        RK_TWO_STORE(row + 4, s45);
        return RK_OK;
    }

    /* The edge points: the expansions that left the ball. */
    const double w_edge = exp(-2.0); /* MOMENTS: an edge point lies at d = h, sigma = h / 2 */
    const double cx = mode == RK_MOMENTS ? data[2 * v] : 0.0;
    const double cy = mode == RK_MOMENTS ? data[2 * v + 1] : 0.0;
    for (int64_t e = 0; e < ne; e++) {
        const int64_t q = epq[e], h = eph[e];
        const int64_t a = queue[q], b = mode == RK_TENSORS ? indices[h] : h;
        const double *ua = qinfo + 4 * q;
        const double ux = ua[0], uy = ua[1], uz = ua[2], uu = ua[3];
        const double dx = pos[3 * b] - sx;
        const double dy = pos[3 * b + 1] - sy;
        const double dz = pos[3 * b + 2] - sz;
        const double t = rk_crossing(ux, uy, uz, dx - ux, dy - uy, dz - uz, uu, r2);
        if (mode == RK_TENSORS) {
            const double *et = data + 6 * (int64_t)hedge[h];
            for (int c = 0; c < 6; c++) acc[c] += t * et[c];
        } else if (mode == RK_VALUES) {
            rk_add_edge_values(acc, data, k, a, b, t);
        } else {
            const double ex = ((1.0 - t) * data[2 * a] + t * data[2 * b]) - cx;
            const double ey = ((1.0 - t) * data[2 * a + 1] + t * data[2 * b + 1]) - cy;
            rk_add_moments(acc, w_edge, ex, ey);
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

/* Edge point i's inside offset u (its queue slot's qinfo: x, y, z, |u|^2) and edge w = (p_b - p_v) - u. */
RK_INLINE void level_edge_point(const double *pos, const double *qinfo, const int32_t *epq, const int32_t *epb,
                                int64_t i, double sx, double sy, double sz, double *u, double *w)
{
    const int64_t b = epb[i];
    const double *ua = qinfo + 4 * (int64_t)epq[i];
    u[0] = ua[0], u[1] = ua[1], u[2] = ua[2], u[3] = ua[3];
    w[0] = (pos[3 * b] - sx) - ua[0];
    w[1] = (pos[3 * b + 1] - sy) - ua[1];
    w[2] = (pos[3 * b + 2] - sz) - ua[2];
}

/*
 * acc (3) += the sum of one level's edge points ep (queue slot, outside end) [0, ne), summed on their own first.
 * The crossings two at a time (rk_crossing_two: the square root and the division, the loop's longest operations,
 * one instruction for two), the points then added one by one in list order: the same bits as one at a time, 0.93
 * times the time of a smoothing pass on Armadillo.
 */
RK_INLINE void add_level_edge_points(double *acc, const double *pos, const double *qinfo, const int32_t *epq,
                                     const int32_t *epb, int64_t ne, double sx, double sy, double sz, double r2)
{
    double lacc[3] = {0.0, 0.0, 0.0};
    const rk_two rr = RK_TWO_SET(r2);
    int64_t i = 0;
    for (; i + 1 < ne; i += 2) {
        double u0[4], w0[3], u1[4], w1[3];
        level_edge_point(pos, qinfo, epq, epb, i, sx, sy, sz, u0, w0);
        level_edge_point(pos, qinfo, epq, epb, i + 1, sx, sy, sz, u1, w1);
        const rk_two ux = RK_TWO_MAKE(u0[0], u1[0]), uy = RK_TWO_MAKE(u0[1], u1[1]);
        const rk_two uz = RK_TWO_MAKE(u0[2], u1[2]), uu = RK_TWO_MAKE(u0[3], u1[3]);
        const rk_two wx = RK_TWO_MAKE(w0[0], w1[0]), wy = RK_TWO_MAKE(w0[1], w1[1]);
        const rk_two wz = RK_TWO_MAKE(w0[2], w1[2]);
        const rk_two t = rk_crossing_two(ux, uy, uz, wx, wy, wz, uu, rr);
        /* rk_add_edge_vector's u + t w, lane by lane */
        const rk_two px = RK_TWO_ADD(RK_TWO_MUL(wx, t), ux), py = RK_TWO_ADD(RK_TWO_MUL(wy, t), uy);
        const rk_two pz = RK_TWO_ADD(RK_TWO_MUL(wz, t), uz);
        lacc[0] += RK_TWO_LO(px);
        lacc[1] += RK_TWO_LO(py);
        lacc[2] += RK_TWO_LO(pz);
        lacc[0] += RK_TWO_HI(px);
        lacc[1] += RK_TWO_HI(py);
        lacc[2] += RK_TWO_HI(pz);
    }
    if (i < ne) {
        double u[4], w[3];
        level_edge_point(pos, qinfo, epq, epb, i, sx, sy, sz, u, w);
        const double t = rk_crossing(u[0], u[1], u[2], w[0], w[1], w[2], u[3], r2);
        rk_add_edge_vector(lacc, u[0], u[1], u[2], w[0], w[1], w[2], t);
    }
    acc[0] += lacc[0];
    acc[1] += lacc[1];
    acc[2] += lacc[2];
}

/*
 * The smoothing's sum, in exactly the numpy backend's order of additions:
 * one BFS level at a time, each level's edge points summed on their own and
 * then added to the total, the next frontier ordered by the last expansion
 * that reached each new vertex. The smoothed positions feed back into ten
 * searches and the curvature of the smoothed mesh; in this order they are
 * bit for bit numpy's. Wide windows (radius >= native.GANG_RADIUS mean
 * edges) go to rk_gang_windows instead, equal to numpy to round-off (1e-12
 * on every output of the pipeline, tested).
 *
 * Branch-light as search(): each level's expansions are appended to two
 * lists by 0/1 flags, its edge points (epq, epb: queue slot, outside end)
 * and the half-edges that found a new vertex (cand), while cpos[b] keeps
 * the last half-edge that met b (written at every expansion, fresh or not:
 * it is read for the new vertices only, and each expansion that meets one
 * in this level is fresh); the next frontier is then the candidates that
 * are their vertex's last, in list order, written without a branch (a
 * slot overwritten until its winner comes), their offsets computed again.
 * The first level needs no candidates (below). Against version 6 (a
 * separate expansion-index list, the cpos store and the candidate test
 * behind branches, the first level as the others): 0.70 times the time of
 * a smoothing pass on Armadillo, the same bits. (The version before that
 * moved a re-found candidate to the end of a list at a branch per
 * expansion: 1.08 times as long as version 6.)
 */
static int search_umbrella(const double *pos, const int64_t *indptr, const int32_t *indices, double r, int64_t v,
                           double *row, int32_t gen, rk_scratch *scratch)
{
    int32_t *const stamp = scratch->stamp, *const cpos = scratch->cpos;
    int32_t *const queue = scratch->queue, *const cand = scratch->cand;
    int32_t *const epq = scratch->epbuf, *const epb = epq + scratch->capacity;
    double *const qinfo = scratch->qinfo;
    const int64_t capacity = scratch->capacity;
    const double r2 = r * r;
    const double sx = pos[3 * v], sy = pos[3 * v + 1], sz = pos[3 * v + 2];
    double acc[3] = {0.0, 0.0, 0.0};
    int64_t count = 0, head = 1, tail = 1;

    stamp[v] = gen;
    queue[0] = (int32_t)v;
    qinfo[0] = qinfo[1] = qinfo[2] = qinfo[3] = 0.0;
    /*
     * The first level, the source's one-ring: each neighbour is met once, so
     * the next frontier is the ring's vertices in the ball in CSR order, and
     * their offsets are the ones just computed: written slot by slot, with no
     * candidate list.
     */
    {
        const int64_t h0 = indptr[v], h1 = indptr[v + 1];
        if (1 + (h1 - h0) > capacity) return RK_QUEUE_FULL;
        int64_t ne = 0;
        for (int64_t h = h0; h < h1; h++) {
            const int32_t b = indices[h];
            double dx, dy, dz;
            const double d2 = rk_offset_d2(pos, (int64_t)b, sx, sy, sz, &dx, &dy, &dz);
            const int64_t in = d2 < r2;
            const int32_t old = stamp[b];
            const int64_t fresh = in & (old != gen);
            stamp[b] = fresh ? gen : old;
            queue[tail] = b;
            double *ub = qinfo + 4 * tail;
            ub[0] = dx;
            ub[1] = dy;
            ub[2] = dz;
            ub[3] = d2;
            tail += fresh;
            epq[ne] = 0;
            epb[ne] = b;
            ne += in ^ 1;
        }
        add_level_edge_points(acc, pos, qinfo, epq, epb, ne, sx, sy, sz, r2);
        count += ne;
    }
    while (head < tail) {
        const int64_t level_end = tail;
        int64_t ne = 0, nc = 0;
        for (int64_t q = head; q < level_end; q++) {
            const int64_t a = queue[q];
            const int64_t h0 = indptr[a], h1 = indptr[a + 1];
            if (ne + (h1 - h0) > capacity || nc + (h1 - h0) > capacity) return RK_QUEUE_FULL;
            for (int64_t h = h0; h < h1; h++) {
                const int32_t b = indices[h];
                double dx, dy, dz;
                const double d2 = rk_offset_d2(pos, (int64_t)b, sx, sy, sz, &dx, &dy, &dz);
                /* A stamped vertex passed d2 < r2 with these very operations: out of the ball is never stamped. */
                const int64_t in = d2 < r2;
                const int64_t fresh = in & (stamp[b] != gen);
                epq[ne] = (int32_t)q;
                epb[ne] = b;
                ne += in ^ 1;
                cand[nc] = (int32_t)h;
                nc += fresh;
                cpos[b] = (int32_t)h; /* at every expansion: see above */
            }
        }
        add_level_edge_points(acc, pos, qinfo, epq, epb, ne, sx, sy, sz, r2);
        count += ne;
        head = level_end;
        if (tail + nc > capacity) return RK_QUEUE_FULL;
        for (int64_t i = 0; i < nc; i++) {
            const int32_t h = cand[i], b = indices[h];
            /* Written at every entry, kept at the last one that found b: the numpy order of the frontier. */
            stamp[b] = gen;
            queue[tail] = b;
            double *ub = qinfo + 4 * tail;
            ub[0] = pos[3 * (int64_t)b] - sx;
            ub[1] = pos[3 * (int64_t)b + 1] - sy;
            ub[2] = pos[3 * (int64_t)b + 2] - sz;
            double d2 = ub[0] * ub[0];
            d2 += ub[1] * ub[1];
            d2 += ub[2] * ub[2];
            ub[3] = d2;
            tail += cpos[b] == h;
        }
    }
    row[0] = acc[0];
    row[1] = acc[1];
    row[2] = acc[2];
    row[3] = (double)count;
    return RK_OK;
}

/* The single-source searches of each mode; the arguments as rk_windows' (roughness_kernel.h). */
RK_EXPORT int32_t rk_windows(int32_t mode, int64_t n, const double *pos, const int64_t *indptr,
                             const int32_t *indices, const int32_t *hedge, const double *data, int64_t k,
                             double radius, const int64_t *sources, int64_t n_sources, double *out,
                             int64_t width, rk_scratch *scratch)
{
    if (mode < RK_UMBRELLA || mode > RK_MOMENTS || (mode == RK_VALUES && (k < 1 || k > 7))) return RK_BAD_MODE;
    int32_t *const epbuf = scratch->epbuf;
    const int64_t capacity = scratch->capacity;
    for (int64_t i = 0; i < n_sources; i++) {
        const int32_t gen = rk_next_generation(scratch->stamp, n, &scratch->generation);
        const int64_t v = sources[i];
        double *const row = out + v * width;
        int status = RK_OK;
        switch (mode) {
        case RK_UMBRELLA:
            status = search_umbrella(pos, indptr, indices, radius, v, row, gen, scratch);
            break;
        case RK_VALUES:
            /* One value (the averages' curvature) a copy of its own: the sums in registers, no loop over k. */
            if (k == 1)
                status = search(RK_VALUES, pos, indptr, indices, hedge, data, 1, radius, v, row, scratch->stamp, gen,
                                scratch->queue, scratch->qinfo, epbuf, epbuf + capacity, epbuf + 2 * capacity,
                                capacity);
            else
                status = search(RK_VALUES, pos, indptr, indices, hedge, data, k, radius, v, row, scratch->stamp, gen,
                                scratch->queue, scratch->qinfo, epbuf, epbuf + capacity, epbuf + 2 * capacity,
                                capacity);
            break;
        case RK_TENSORS:
            status = search(RK_TENSORS, pos, indptr, indices, hedge, data, k, radius, v, row, scratch->stamp, gen,
                            scratch->queue, scratch->qinfo, epbuf, epbuf + capacity, epbuf + 2 * capacity, capacity);
            break;
        default:
            status = search(RK_MOMENTS, pos, indptr, indices, hedge, data, k, radius, v, row, scratch->stamp, gen,
                            scratch->queue, scratch->qinfo, epbuf, epbuf + capacity, epbuf + 2 * capacity, capacity);
            break;
        }
        if (status != RK_OK) return status;
    }
    return RK_OK;
}
