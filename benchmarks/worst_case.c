/* worst_case.c - per-step time distribution of every feedforward and of the plant loop
 * along one manoeuvre (benchmarks/worst_case.py builds and runs it).
 *
 * Build: cc -O2 -DMODEL_HEADER='"<m>_model.h"' -DMODEL=<m>_model -I gen -I runtime_c
 *        worst_case.c <runtime sources> <model sources> -lm
 * argv: samples_file theta0[N] theta_star[N]; the samples file holds K lines of
 *       p[n_out] pd[n_out] pdd[n_out] (the manoeuvre at 1 kHz).
 * Every step is timed alone (CLOCK_MONOTONIC around the call). The manoeuvre runs once
 * untimed (warm caches, branch predictors, page faults in the workspace), then REPEATS
 * times timed. Per method it prints, in ns:
 *   pooled: median, p99, max over all K x REPEATS step times (what a non-real-time
 *           Linux process sees, interrupts and preemption included);
 *   per-step: the same over the K per-step minima across the repeats (the manoeuvre's
 *           own variation, the noise of the machine mostly removed);
 * and the workspace (reals, ints, bytes) and the state struct's size. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include MODEL_HEADER
#include "mg_ff.h"
#include "mg_loop.h"

#define MAXN 32
#define MAXK 20000
#define RW 262144
#define IW 4096
#define REPEATS 5

static mg_real P[MAXK][MAXN], PD[MAXK][MAXN], PDD[MAXK][MAXN];
static mg_real TAU[MAXK][MAXN], TH[MAXK][MAXN], THD[MAXK][MAXN];
static mg_real rw[RW];
static mg_int iw[IW];
static double t_all[REPEATS * MAXK], t_min[MAXK];

static double now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e9 * (double)t.tv_sec + (double)t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double quantile(double *x, long n, double q) { /* x sorted */
    long i = (long)(q * (double)(n - 1) + 0.5);
    return x[i < 0 ? 0 : (i >= n ? n - 1 : i)];
}

static void report(const char *name, long K, size_t n_real, size_t n_int, size_t state) {
    long n = K * REPEATS;
    qsort(t_all, (size_t)n, sizeof t_all[0], cmp);
    qsort(t_min, (size_t)K, sizeof t_min[0], cmp);
    printf("%s|pooled %.0f %.0f %.0f|per-step %.0f %.0f %.0f|work %lu %lu %lu|state %lu\n",
           name, quantile(t_all, n, 0.5), quantile(t_all, n, 0.99), t_all[n - 1],
           quantile(t_min, K, 0.5), quantile(t_min, K, 0.99), t_min[K - 1],
           (unsigned long)n_real, (unsigned long)n_int,
           (unsigned long)(n_real * sizeof(mg_real) + n_int * sizeof(mg_int)),
           (unsigned long)state);
}

int main(int argc, char **argv) {
    const mg_model *m = &MODEL;
    const char *methods[5] = {"modified-tip", "modified-tip-modal", "inner-outer",
                              "inner-outer-modal", "rigid"};
    int N = m->n_joints, no = m->n_out, i, r, j, st;
    long K = 0, k;
    mg_real th0[MAXN], ths[MAXN], pff[MAXN], tau[MAXN];
    FILE *f;
    double t0, t1, over;
    if (argc != 2 + 2 * N || N > MAXN || no > MAXN) { fprintf(stderr, "bad arguments\n"); return 2; }
    for (i = 0; i < N; ++i) { th0[i] = (mg_real)atof(argv[2 + i]); ths[i] = (mg_real)atof(argv[2 + N + i]); }
    if (!(f = fopen(argv[1], "r"))) { fprintf(stderr, "cannot open %s\n", argv[1]); return 2; }
    for (K = 0; K < MAXK; ++K) {
        double v;
        int ok = 1;
        for (i = 0; i < 3 * no && ok; ++i) {
            ok = fscanf(f, "%lf", &v) == 1;
            if (ok) (i < no ? P[K] : i < 2 * no ? PD[K] : PDD[K])[i % no] = (mg_real)v;
        }
        if (!ok) break;
    }
    fclose(f);
    if (K < 10) { fprintf(stderr, "too few samples\n"); return 2; }
    /* the timer's own cost: back-to-back readings */
    for (k = 0; k < K; ++k) { t0 = now_ns(); t1 = now_ns(); t_min[k] = t1 - t0; }
    qsort(t_min, (size_t)K, sizeof t_min[0], cmp);
    over = t_min[K / 2];
    printf("timer|%.0f\n", over);
    printf("steps|%ld\n", K);

    for (j = 0; j < 5; ++j) {
        const mg_ff_method *ff = mg_ff_find(methods[j]);
        mg_ff_args a = mg_ff_defaults();
        mg_worksize ws;
        if (!ff) { fprintf(stderr, "no method %s\n", methods[j]); return 1; }
        a.theta_star = ths;
        if (j == 1 || j == 3) { a.damping = 0; a.zeta = MG_R(0.5); }
        ws = ff->work_size(m);
        if (ws.n_real > RW || ws.n_int > IW) { fprintf(stderr, "workspace\n"); return 1; }
        for (k = 0; k < K; ++k) t_min[k] = 1e300;
        for (r = -1; r < REPEATS; ++r) { /* r = -1: the untimed warm-up run */
            mg_ff_state s;
            if ((st = ff->init(&s, m, &a, th0, rw, ws.n_real, iw, ws.n_int))) {
                fprintf(stderr, "%s init: %s\n", methods[j], mg_status_str(st));
                return 1;
            }
            for (k = 0; k < K; ++k) {
                t0 = now_ns();
                st = ff->step(&s, P[k], PD[k], PDD[k], TAU[k], TH[k], THD[k], pff);
                t1 = now_ns() - t0;
                if (st) {
                    fprintf(stderr, "%s step %ld: %s\n", methods[j], k, mg_status_str(st));
                    return 1;
                }
                if (r >= 0) {
                    t_all[r * K + k] = t1;
                    if (t1 < t_min[k]) t_min[k] = t1;
                }
            }
        }
        report(methods[j], K, ws.n_real, ws.n_int, sizeof(mg_ff_state));
    }
    /* the plant loop around the last feedforward's (rigid) references would be a
       different plant motion: use the modified tip's, recomputed */
    {
        const mg_ff_method *ff = mg_ff_find("modified-tip");
        mg_ff_args a = mg_ff_defaults();
        mg_ff_state s;
        mg_worksize ws = ff->work_size(m);
        if ((st = ff->init(&s, m, &a, th0, rw, ws.n_real, iw, ws.n_int))) return 1;
        for (k = 0; k < K; ++k)
            if ((st = ff->step(&s, P[k], PD[k], PDD[k], TAU[k], TH[k], THD[k], pff))) return 1;
    }
    {
        mg_real Kp[MAXN], Kd[MAXN];
        mg_loop_params lp;
        mg_worksize ws = mg_loop_work_size(m);
        for (i = 0; i < N; ++i) { Kp[i] = 50; Kd[i] = 20; }
        lp.Kp = Kp; lp.Kd = Kd; lp.Ts = MG_R(1e-3); lp.tau_max = 0; lp.quantum = 0;
        lp.noise = 0; lp.seed = 0;
        lp.friction = NULL; lp.bandwidth = 0; lp.delay = 0;
        if (ws.n_real > RW || ws.n_int > IW) return 1;
        for (k = 0; k < K; ++k) t_min[k] = 1e300;
        for (r = -1; r < REPEATS; ++r) {
            mg_loop lo;
            if ((st = mg_loop_init(&lo, m, &lp, th0, rw, ws.n_real, iw, ws.n_int))) {
                fprintf(stderr, "loop init: %s\n", mg_status_str(st));
                return 1;
            }
            for (k = 0; k < K; ++k) {
                t0 = now_ns();
                st = mg_loop_step(&lo, TAU[k], TH[k], THD[k], tau, NULL, NULL);
                t1 = now_ns() - t0;
                if (st) { fprintf(stderr, "loop step %ld: %s\n", k, mg_status_str(st)); return 1; }
                if (r >= 0) {
                    t_all[r * K + k] = t1;
                    if (t1 < t_min[k]) t_min[k] = t1;
                }
            }
        }
        report("plant loop", K, ws.n_real, ws.n_int, sizeof(mg_loop));
    }
    return 0;
}
