/*
 * The Taubin half-step of smoothing.adaptive_smoothing, after its umbrella
 * window sums: in numpy five passes over (N, 3) arrays between two kernel
 * calls, serial, ten times a computation.
 */

#include "rk_internal.h"

RK_EXPORT void rk_umbrella_step(int64_t begin, int64_t end, const double *rows, double factor, double *pos)
{
    for (int64_t i = begin; i < end; i++) {
        const double *row = rows + 4 * i;
        /* numpy's where(count > 0, count, 1): no edge point leaves the sums 0, and the vertex in place. */
        const double count = row[3] > 0.0 ? row[3] : 1.0;
        for (int c = 0; c < 3; c++) {
            double s = row[c] / count;
            s *= factor;
            pos[3 * i + c] += s;
        }
    }
}
