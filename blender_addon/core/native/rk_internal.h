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
