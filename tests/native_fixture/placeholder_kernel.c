/* A stand-in for the native kernel, kept out of the package: the build and
 * the zip tests use it until the real kernel's source is there.  Like the
 * real kernel it is C99, needs libm only, and exports its version. */
#include <math.h>
#include <stddef.h>

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

EXPORT int roughness_kernel_version(void) { return 1; }

/* Writes out[i] = sqrt(x[i]) and returns the sum, so that a sanitizer build
 * sees real loads, stores and a libm call through ctypes. */
EXPORT double roughness_placeholder_sqrt_sum(const double *x, double *out, ptrdiff_t n)
{
    double total = 0.0;
    for (ptrdiff_t i = 0; i < n; ++i) {
        out[i] = sqrt(x[i]);
        total += out[i];
    }
    return total;
}
