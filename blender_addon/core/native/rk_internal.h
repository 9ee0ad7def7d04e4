/*
 * What the kernel's C files share: the inline helpers of the window sums.
 * Not part of the boundary (roughness_kernel.h is).
 *
 * Arithmetic follows the numpy backend (window_search.py) operation for operation,
 * so that, built with -ffp-contract=off, the two agree to round-off: each
 * helper fixes one order of operations, and every copy of a sum uses it.
 */

#ifndef RK_INTERNAL_H
#define RK_INTERNAL_H

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "roughness_kernel.h"

/* One copy of a search per mode, its branches on the mode folded away. */
#if defined(__GNUC__) || defined(__clang__)
#define RK_INLINE static inline __attribute__((always_inline))
#else
#define RK_INLINE static inline
#endif

/* The parameter t in (0, 1] where u + t w meets the sphere of radius r (uu = |u|^2 < r^2). */
RK_INLINE double rk_crossing(double ux, double uy, double uz, double wx, double wy, double wz, double uu, double r2)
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

/* The offset (dx, dy, dz) of vertex b from the source s and its squared length, added as numpy adds it. */
RK_INLINE double rk_offset_d2(const double *pos, int64_t b, double sx, double sy, double sz, double *dx, double *dy,
                              double *dz)
{
    *dx = pos[3 * b] - sx;
    *dy = pos[3 * b + 1] - sy;
    *dz = pos[3 * b + 2] - sz;
    double d2 = *dx * *dx;
    d2 += *dy * *dy;
    d2 += *dz * *dz;
    return d2;
}

/*
 * Two doubles at once, each lane rounding as the scalar code (no fused
 * multiply-add: -ffp-contract=off, and none written): SSE2 (every x86-64)
 * or NEON (every aarch64), else plain C (RK_PLAIN_PAIRS forces it, to check
 * that the lanes give the scalar bits). Only operations that IEEE rounds
 * exactly: + - * / and the square root, and the crossing's clip.
 */
#if defined(RK_PLAIN_PAIRS)
/* the plain C below */
#elif defined(__SSE2__) || defined(_M_X64) || (defined(_M_IX86_FP) && _M_IX86_FP >= 2)
#include <emmintrin.h>
typedef __m128d rk_two;
#define RK_TWO_SET(x) _mm_set1_pd(x)
#define RK_TWO_LOAD(p) _mm_loadu_pd(p)
#define RK_TWO_STORE(p, a) _mm_storeu_pd(p, a)
#define RK_TWO_MAKE(lo, hi) _mm_set_pd(hi, lo)
#define RK_TWO_ADD(a, b) _mm_add_pd(a, b)
#define RK_TWO_SUB(a, b) _mm_sub_pd(a, b)
#define RK_TWO_MUL(a, b) _mm_mul_pd(a, b)
#define RK_TWO_DIV(a, b) _mm_div_pd(a, b)
#define RK_TWO_SQRT(a) _mm_sqrt_pd(a)
/* rk_crossing's clip: max(t, tiny) is tiny where t is NaN or below it (maxpd returns its second operand then). */
#define RK_TWO_CLIP(t, lo, hi) _mm_min_pd(_mm_max_pd(t, lo), hi)
#define RK_TWO_LO(a) _mm_cvtsd_f64(a)
#define RK_TWO_HI(a) _mm_cvtsd_f64(_mm_unpackhi_pd(a, a))
/* Lane masks (all ones or all zeros), and the selects and sign operations of Jacobi's rotations. */
typedef __m128d rk_mask;
#define RK_TWO_EQ(a, b) _mm_cmpeq_pd(a, b)
#define RK_TWO_LT(a, b) _mm_cmplt_pd(a, b)
#define RK_TWO_GT(a, b) _mm_cmpgt_pd(a, b)
#define RK_TWO_LE(a, b) _mm_cmple_pd(a, b)
#define RK_MASK_BITS(m) ((unsigned)_mm_movemask_pd(m))
#define RK_MASK_AND(m, n) _mm_and_pd(m, n)
#define RK_MASK_OR(m, n) _mm_or_pd(m, n)
#define RK_TWO_SELECT(m, a, b) _mm_or_pd(_mm_and_pd(m, a), _mm_andnot_pd(m, b))
#define RK_TWO_ABS(a) _mm_andnot_pd(_mm_set1_pd(-0.0), a)
#define RK_TWO_NEG_WHERE(m, a) _mm_xor_pd(a, _mm_and_pd(m, _mm_set1_pd(-0.0)))
#define RK_TWO_DONE
#elif defined(__aarch64__) && defined(__ARM_NEON)
#include <arm_neon.h>
typedef float64x2_t rk_two;
#define RK_TWO_SET(x) vdupq_n_f64(x)
#define RK_TWO_LOAD(p) vld1q_f64(p)
#define RK_TWO_STORE(p, a) vst1q_f64(p, a)
#define RK_TWO_MAKE(lo, hi) vcombine_f64(vdup_n_f64(lo), vdup_n_f64(hi))
#define RK_TWO_ADD(a, b) vaddq_f64(a, b)
#define RK_TWO_SUB(a, b) vsubq_f64(a, b)
#define RK_TWO_MUL(a, b) vmulq_f64(a, b)
#define RK_TWO_DIV(a, b) vdivq_f64(a, b)
#define RK_TWO_SQRT(a) vsqrtq_f64(a)
/* NEON's max keeps a NaN: selects, tiny where not t >= tiny (NaN too), then 1 where t > 1. */
RK_INLINE float64x2_t rk_two_clip(float64x2_t t, float64x2_t lo, float64x2_t hi)
{
    t = vbslq_f64(vcgeq_f64(t, lo), t, lo);
    return vbslq_f64(vcgtq_f64(t, hi), hi, t);
}
#define RK_TWO_CLIP(t, lo, hi) rk_two_clip(t, lo, hi)
#define RK_TWO_LO(a) vgetq_lane_f64(a, 0)
#define RK_TWO_HI(a) vgetq_lane_f64(a, 1)
typedef uint64x2_t rk_mask;
#define RK_TWO_EQ(a, b) vceqq_f64(a, b)
#define RK_TWO_LT(a, b) vcltq_f64(a, b)
#define RK_TWO_GT(a, b) vcgtq_f64(a, b)
#define RK_TWO_LE(a, b) vcleq_f64(a, b)
#define RK_MASK_BITS(m) ((unsigned)(vgetq_lane_u64(m, 0) & 1) | (unsigned)(vgetq_lane_u64(m, 1) & 2))
#define RK_MASK_AND(m, n) vandq_u64(m, n)
#define RK_MASK_OR(m, n) vorrq_u64(m, n)
#define RK_TWO_SELECT(m, a, b) vbslq_f64(m, a, b)
#define RK_TWO_ABS(a) vabsq_f64(a)
#define RK_TWO_NEG_WHERE(m, a) \
    vreinterpretq_f64_u64(veorq_u64(vreinterpretq_u64_f64(a), vandq_u64(m, vdupq_n_u64(UINT64_C(1) << 63))))
#define RK_TWO_DONE
#endif
#ifndef RK_TWO_DONE
typedef struct {
    double x0, x1;
} rk_two;
RK_INLINE rk_two rk_two_of(double x0, double x1)
{
    rk_two v;
    v.x0 = x0, v.x1 = x1;
    return v;
}
RK_INLINE double rk_two_clip1(double t, double lo, double hi)
{
    t = t >= lo ? t : lo;
    return t > hi ? hi : t;
}
#define RK_TWO_SET(x) rk_two_of(x, x)
#define RK_TWO_LOAD(p) rk_two_of((p)[0], (p)[1])
#define RK_TWO_STORE(p, a) ((p)[0] = (a).x0, (p)[1] = (a).x1)
#define RK_TWO_MAKE(lo, hi) rk_two_of(lo, hi)
#define RK_TWO_ADD(a, b) rk_two_of((a).x0 + (b).x0, (a).x1 + (b).x1)
#define RK_TWO_SUB(a, b) rk_two_of((a).x0 - (b).x0, (a).x1 - (b).x1)
#define RK_TWO_MUL(a, b) rk_two_of((a).x0 * (b).x0, (a).x1 * (b).x1)
#define RK_TWO_DIV(a, b) rk_two_of((a).x0 / (b).x0, (a).x1 / (b).x1)
#define RK_TWO_SQRT(a) rk_two_of(sqrt((a).x0), sqrt((a).x1))
#define RK_TWO_CLIP(t, lo, hi) rk_two_of(rk_two_clip1((t).x0, (lo).x0, (hi).x0), rk_two_clip1((t).x1, (lo).x1, (hi).x1))
#define RK_TWO_LO(a) ((a).x0)
#define RK_TWO_HI(a) ((a).x1)
typedef struct {
    int m0, m1;
} rk_mask;
RK_INLINE rk_mask rk_mask_of(int m0, int m1)
{
    rk_mask m;
    m.m0 = m0, m.m1 = m1;
    return m;
}
#define RK_TWO_EQ(a, b) rk_mask_of((a).x0 == (b).x0, (a).x1 == (b).x1)
#define RK_TWO_LT(a, b) rk_mask_of((a).x0 < (b).x0, (a).x1 < (b).x1)
#define RK_TWO_GT(a, b) rk_mask_of((a).x0 > (b).x0, (a).x1 > (b).x1)
#define RK_TWO_LE(a, b) rk_mask_of((a).x0 <= (b).x0, (a).x1 <= (b).x1)
#define RK_MASK_BITS(m) ((unsigned)((m).m0 != 0) | (unsigned)((m).m1 != 0) << 1)
#define RK_MASK_AND(m, n) rk_mask_of((m).m0 && (n).m0, (m).m1 && (n).m1)
#define RK_MASK_OR(m, n) rk_mask_of((m).m0 || (n).m0, (m).m1 || (n).m1)
#define RK_TWO_SELECT(m, a, b) rk_two_of((m).m0 ? (a).x0 : (b).x0, (m).m1 ? (a).x1 : (b).x1)
#define RK_TWO_ABS(a) rk_two_of(fabs((a).x0), fabs((a).x1))
#define RK_TWO_NEG_WHERE(m, a) rk_two_of((m).m0 ? -(a).x0 : (a).x0, (m).m1 ? -(a).x1 : (a).x1)
#endif

/* The lanes where a < b (a <= b) as the bits 1 and 2 of an unsigned: the gangs' ball tests. */
#define RK_TWO_LT_BITS(a, b) RK_MASK_BITS(RK_TWO_LT(a, b))
#define RK_TWO_LE_BITS(a, b) RK_MASK_BITS(RK_TWO_LE(a, b))

/*
 * The lanes of a kept where bits says (1 the low lane, 2 the high one), +0.0
 * in the others: added to a sum that never is -0.0 (one that starts at +0.0),
 * a dropped lane leaves it unchanged, bit for bit. The gangs' pair slots.
 */
#if defined(RK_PLAIN_PAIRS) || !(defined(__SSE2__) || defined(_M_X64) || (defined(_M_IX86_FP) && _M_IX86_FP >= 2) || \
                                 (defined(__aarch64__) && defined(__ARM_NEON)))
RK_INLINE rk_mask rk_keep_mask(unsigned bits)
{
    return rk_mask_of(bits & 1, bits & 2);
}
#define RK_TWO_KEEP(m, a) RK_TWO_SELECT(m, a, RK_TWO_SET(0.0))
#elif defined(__aarch64__) && defined(__ARM_NEON)
RK_INLINE rk_mask rk_keep_mask(unsigned bits)
{
    static const uint64_t masks[4][2] = {{0, 0}, {~UINT64_C(0), 0}, {0, ~UINT64_C(0)}, {~UINT64_C(0), ~UINT64_C(0)}};
    return vld1q_u64(masks[bits & 3]);
}
#define RK_TWO_KEEP(m, a) vreinterpretq_f64_u64(vandq_u64(m, vreinterpretq_u64_f64(a)))
#else
RK_INLINE rk_mask rk_keep_mask(unsigned bits)
{
    static const uint64_t masks[4][2] = {{0, 0}, {~UINT64_C(0), 0}, {0, ~UINT64_C(0)}, {~UINT64_C(0), ~UINT64_C(0)}};
    return _mm_castsi128_pd(_mm_loadu_si128((const __m128i *)masks[bits & 3]));
}
#define RK_TWO_KEEP(m, a) _mm_and_pd(m, a)
#endif

/* rk_crossing of two edge points at once, lane by lane the same operations (a square root and a division each). */
RK_INLINE rk_two rk_crossing_two(rk_two ux, rk_two uy, rk_two uz, rk_two wx, rk_two wy, rk_two wz, rk_two uu,
                                 rk_two r2)
{
    const rk_two a = RK_TWO_ADD(RK_TWO_ADD(RK_TWO_MUL(wx, wx), RK_TWO_MUL(wy, wy)), RK_TWO_MUL(wz, wz));
    const rk_two b = RK_TWO_ADD(RK_TWO_ADD(RK_TWO_MUL(ux, wx), RK_TWO_MUL(uy, wy)), RK_TWO_MUL(uz, wz));
    const rk_two disc = RK_TWO_SUB(RK_TWO_MUL(b, b), RK_TWO_MUL(a, RK_TWO_SUB(uu, r2)));
    const rk_two t = RK_TWO_DIV(RK_TWO_SUB(RK_TWO_SQRT(disc), b), a);
    return RK_TWO_CLIP(t, RK_TWO_SET(2.2250738585072014e-308), RK_TWO_SET(1.0));
}

/*
 * The next mark of a generation-stamped array (marks of n entries, *counter
 * the last mark used): a new number makes every old mark stale at once, so
 * the array is cleared only when the counter would overflow.
 */
RK_INLINE int32_t rk_next_generation(int32_t *marks, int64_t n, int64_t *counter)
{
    if (*counter >= INT32_MAX - 1) {
        memset(marks, 0, (size_t)n * sizeof(int32_t));
        *counter = 0;
    }
    return (int32_t)++*counter;
}

/* acc (3) += the edge point u + t w, as numpy's ep_vec (eq. 2's e - p_v). */
RK_INLINE void rk_add_edge_vector(double *acc, double ux, double uy, double uz, double wx, double wy, double wz,
                                  double t)
{
    wx *= t;
    wx += ux;
    wy *= t;
    wy += uy;
    wz *= t;
    wz += uz;
    acc[0] += wx;
    acc[1] += wy;
    acc[2] += wz;
}

/* acc (k) += the k values of the edge point at t on the edge a -> b (eq. 2's interpolation). */
RK_INLINE void rk_add_edge_values(double *acc, const double *data, int64_t k, int64_t a, int64_t b, double t)
{
    for (int64_t c = 0; c < k; c++) acc[c] += (1.0 - t) * data[a * k + c] + t * data[b * k + c];
}

/* acc (6) += one point's weighted moments W, Sx, Sy, Sxx, Syy, Sxy (window_sums.moments). */
RK_INLINE void rk_add_moments(double *acc, double w, double ex, double ey)
{
    const double wx = w * ex, wy = w * ey;
    acc[0] += w;
    acc[1] += wx;
    acc[2] += wy;
    acc[3] += wx * ex;
    acc[4] += wy * ey;
    acc[5] += wx * ey;
}

#endif
