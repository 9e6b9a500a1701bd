/* The timing harness the C benchmark drivers share (bench_bundle.c, bench_equil.c,
 * bench_runtime.c, bench_sdre_profile.c): a monotonic clock in seconds, the ascending
 * sort of a run's repeat times (median t[n / 2], minimum t[0], maximum t[n - 1]) and
 * the drivers' pseudo-random sample generator. Header-only (static functions, each driver using some); the
 * including file defines _POSIX_C_SOURCE 199309L before its first system header. */
#ifndef MG_BENCH_H
#define MG_BENCH_H

#include <stdlib.h>
#include <time.h>

/* a driver uses some of these helpers, not all: no unused-function warning for the rest */
#if defined(__GNUC__)
#define BENCH_FN static __attribute__((unused))
#else
#define BENCH_FN static
#endif

BENCH_FN double bench_now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

BENCH_FN int bench_cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* t[0..n) ascending */
BENCH_FN void bench_sort(double *t, int n) { qsort(t, (size_t)n, sizeof t[0], bench_cmp); }

/* the next value of the drivers' linear congruential sequence, as a number in
   [-0.5, 0.5] (the same samples as the drivers' former inline generators) */
BENCH_FN double bench_uniform(unsigned long *s) {
    *s = (*s * 1103515245u + 12345u) & 0x7fffffffu;
    return (double)*s / 2147483647.0 - 0.5;
}

#endif
