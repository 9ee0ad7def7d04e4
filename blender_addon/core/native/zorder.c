/*
 * The Z-order (zorder.morton_order, in C, its permutation identical):
 * numpy's codes and its stable argsort were 2.2 ms of Armadillo's 9 ms
 * serial head, and some 0.4 s of the 5M sphere's.
 */

#include "rk_internal.h"

/* Two zero bits inserted between the low 21 bits of x (zorder._spread_bits). */
static uint64_t spread_bits(uint64_t x)
{
    x &= 0x1FFFFFu;
    x = (x | (x << 32)) & 0x1F00000000FFFFull;
    x = (x | (x << 16)) & 0x1F0000FF0000FFull;
    x = (x | (x << 8)) & 0x100F00F00F00F00Full;
    x = (x | (x << 4)) & 0x10C30C30C30C30C3ull;
    x = (x | (x << 2)) & 0x1249249249249249ull;
    return x;
}

/*
 * numpy's clip(floor(x), 0, 2^21 - 1) as an integer, without floor (a libm
 * call where the target has no SSE4.1): below 0 (or NaN, which numpy's cast
 * and mask make 0) the cell is 0, and in [0, 2^21) truncation is the floor.
 */
static uint64_t grid_cell(double x)
{
    if (!(x >= 0.0)) return 0;
    if (x >= 2097151.0) return 2097151u;
    return (uint64_t)x;
}

RK_EXPORT void rk_morton_codes(int64_t begin, int64_t end, const double *points, const double *lo, double scale,
                               uint64_t *codes)
{
    for (int64_t i = begin; i < end; i++) {
        const double *p = points + 3 * i;
        /* (p - lo) * scale, two roundings as numpy's: no fused multiply-add (-ffp-contract=off). */
        const double x = (p[0] - lo[0]) * scale, y = (p[1] - lo[1]) * scale, z = (p[2] - lo[2]) * scale;
        codes[i] = spread_bits(grid_cell(x)) | (spread_bits(grid_cell(y)) << 1) | (spread_bits(grid_cell(z)) << 2);
    }
}

#define DIGIT_BITS 8
#define DIGITS (1 << DIGIT_BITS)
#define PASSES (64 / DIGIT_BITS)

/*
 * order: 0..n-1 sorted stably by codes, the permutation of numpy's
 * argsort(kind="stable"). A least-significant-digit radix sort of bytes:
 * each pass is stable, so equal codes keep their index order. The eight
 * histograms are counted in one reading of the codes, and a byte that
 * every code shares is skipped. Bytes rather than wider digits: the
 * histogram stays in L1 and the scatter in few streams (5M codes: 105 ms
 * against 146 with 11-bit digits). keys, key_tmp and order_tmp (n) are
 * scratch.
 */
RK_EXPORT void rk_sort_codes(int64_t n, const uint64_t *codes, uint64_t *keys, uint64_t *key_tmp, int64_t *order,
                             int64_t *order_tmp)
{
    int64_t count[PASSES][DIGITS];
    memset(count, 0, sizeof count);
    for (int64_t i = 0; i < n; i++)
        for (int p = 0; p < PASSES; p++) count[p][(codes[i] >> (p * DIGIT_BITS)) & (DIGITS - 1)]++;
    int64_t *const out = order;
    int sorted = 0; /* passes done: before the first, the keys are the codes in index order */
    for (int p = 0; p < PASSES; p++) {
        int64_t *c = count[p];
        if (n > 0 && c[(codes[0] >> (p * DIGIT_BITS)) & (DIGITS - 1)] == n) continue;
        for (int64_t d = 0, at = 0; d < DIGITS; d++) {
            const int64_t k = c[d];
            c[d] = at, at += k;
        }
        const int shift = p * DIGIT_BITS;
        if (!sorted) {
            for (int64_t i = 0; i < n; i++) {
                const int64_t to = c[(codes[i] >> shift) & (DIGITS - 1)]++;
                key_tmp[to] = codes[i], order_tmp[to] = i;
            }
        } else {
            for (int64_t i = 0; i < n; i++) {
                const int64_t to = c[(keys[i] >> shift) & (DIGITS - 1)]++;
                key_tmp[to] = keys[i], order_tmp[to] = order[i];
            }
        }
        sorted++;
        uint64_t *k = keys;
        keys = key_tmp, key_tmp = k;
        int64_t *o = order;
        order = order_tmp, order_tmp = o;
    }
    if (!sorted)
        for (int64_t i = 0; i < n; i++) order[i] = i;
    /* After an odd number of passes the sorted indices are in the scratch. */
    if (order != out) memcpy(out, order, (size_t)n * sizeof(int64_t));
}
