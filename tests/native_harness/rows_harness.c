/*
 * The kernel's window rows from a mesh in files, for tests/build/test_kernel_arm64.py (its own
 * folder: every .c beside the placeholder kernel of tests/native_fixture is built into it):
 * the same program built for this machine and for arm64 (run under
 * qemu-aarch64) must write the same bytes, so that the gangs' SSE2, NEON
 * and plain C paths are checked against each other where only x86 runs.
 *
 * Reads head.bin (n, half-edges, k: int64), pos.bin (n, 3), indptr.bin,
 * indices.bin and hedge.bin (int32), values.bin (n, k), etens.bin (half-edges / 2, 6),
 * radii.bin; writes out.bin: per radius the gang UMBRELLA, VALUES and TENSORS
 * rows (TENSORS where the gangs take it) and the one-source UMBRELLA, VALUES
 * and TENSORS rows, then the curvature magnitudes of n made-up tensors.
 */
#include <stdio.h>
#include <stdlib.h>

#include "roughness_kernel.h"

static void *slurp(const char *name, long *size)
{
    FILE *f = fopen(name, "rb");
    if (f == NULL) {
        perror(name);
        exit(1);
    }
    fseek(f, 0, SEEK_END);
    *size = ftell(f);
    fseek(f, 0, SEEK_SET);
    void *p = malloc((size_t)*size + 8);
    if (p == NULL || fread(p, 1, (size_t)*size, f) != (size_t)*size) exit(2);
    fclose(f);
    return p;
}

static void check(int status)
{
    if (status != RK_OK) {
        fprintf(stderr, "kernel status %d\n", status);
        exit(3);
    }
}

int main(void)
{
    long size;
    const int64_t *head = slurp("head.bin", &size);
    const int64_t n = head[0], m = head[1], k = head[2];
    const double *pos = slurp("pos.bin", &size);
    const int64_t *indptr = slurp("indptr.bin", &size);
    const int32_t *indices = slurp("indices.bin", &size);
    const int32_t *hedge = slurp("hedge.bin", &size);
    const double *values = slurp("values.bin", &size);
    const double *etens = slurp("etens.bin", &size);
    const double *radii = slurp("radii.bin", &size);
    const long n_radii = size / 8;
    const int64_t cap = n + m + 16; /* a window's vertices, a level's edge points: never full */
    rk_scratch sc;
    sc.capacity = cap;
    sc.generation = 0;
    sc.stamp = calloc((size_t)n, 4);
    sc.cpos = calloc((size_t)n, 4);
    sc.queue = malloc((size_t)cap * 4);
    sc.qinfo = malloc((size_t)cap * 32);
    sc.cand = malloc((size_t)cap * 4);
    sc.epbuf = malloc((size_t)cap * 12);
    sc.mbuf = malloc((size_t)cap * 16);
    int64_t *src = malloc((size_t)n * 8);
    double *rows = calloc((size_t)n * 8, 8);
    for (int64_t i = 0; i < n; i++) src[i] = i;
    FILE *out = fopen("out.bin", "wb");
    for (long j = 0; j < n_radii; j++) {
        check(rk_gang_windows(RK_UMBRELLA, n, pos, indptr, indices, hedge, values, 0, radii[j], src, n, rows, 4, &sc));
        fwrite(rows, 8, (size_t)n * 4, out);
        check(rk_gang_windows(RK_VALUES, n, pos, indptr, indices, hedge, values, k, radii[j], src, n, rows, k + 1, &sc));
        fwrite(rows, 8, (size_t)(n * (k + 1)), out);
        const int32_t st = rk_gang_windows(RK_TENSORS, n, pos, indptr, indices, hedge, etens, 0, radii[j], src, n,
                                           rows, 6, &sc);
        if (st == RK_OK) fwrite(rows, 8, (size_t)n * 6, out);
        check(rk_windows(RK_UMBRELLA, n, pos, indptr, indices, hedge, values, 0, radii[j], src, n, rows, 4, &sc));
        fwrite(rows, 8, (size_t)n * 4, out);
        check(rk_windows(RK_VALUES, n, pos, indptr, indices, hedge, values, k, radii[j], src, n, rows, k + 1, &sc));
        fwrite(rows, 8, (size_t)(n * (k + 1)), out);
        check(rk_windows(RK_TENSORS, n, pos, indptr, indices, hedge, etens, 0, radii[j], src, n, rows, 6, &sc));
        fwrite(rows, 8, (size_t)n * 6, out);
    }
    double *t6 = malloc((size_t)n * 48), *mag = malloc((size_t)n * 8);
    for (int64_t i = 0; i < 6 * n; i++) t6[i] = pos[(i * 7) % (3 * n)] * (double)(1 + i % 5);
    rk_curvature_magnitudes(0, n, t6, mag);
    fwrite(mag, 8, (size_t)n, out);
    fclose(out);
    return 0;
}
