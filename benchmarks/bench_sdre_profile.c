/* bench_sdre_profile.c - where the time of one inner-outer step goes (benchmarks/sdre_profile.py).
 *
 * One file, three translation units, chosen by a macro:
 *   -DPROF_PART_SDRE  #includes runtime_c/mg_sdre.c and exports thin wrappers around its
 *                     static pieces (Hessenberg reduction, Francis QR, the fast path, the
 *                     complex LU of inverse iteration, the ordered Schur fallback); it is
 *                     compiled with MG_HQR_SWEEPS defined as a comma expression that counts
 *                     the Francis sweeps (the bound itself stays 60);
 *   -DPROF_PART_MTIP  #includes runtime_c/mg_mtip.c and exports invert_mass, rhs_io and
 *                     the ROS2 stage algebra of step();
 *   (neither)         the driver below, linked with those two, mg_linalg.c, mg_svd.c and
 *                     the generated model (-DMODEL_HEADER='"<m>_model.h"' -DMODEL=<m>_model).
 * The runtime sources are used as they are, not copied: if one of the wrapped static
 * functions changes its signature, this file stops compiling and needs the same change.
 *
 * stdin: K, then theta0 (N numbers), then K samples p[n_out] pd[n_out] pdd[n_out].
 * argv: lambda d zeta joint_damping sigma_min delta Ts repeats.
 * Per repeat: the K steps through mg_mtip_step (mg_io_init, full model), each timed; then
 * every piece replayed on the inputs recorded in the first repeat (the stage states z2, z_n,
 * the SDRE inputs A~ and Bt, d, the W of the previous step), each call timed with
 * clock_gettime (each piece's time is kept per step and per repeat). Steps 1..K-1 are
 * counted (step 0 evaluates the right-hand side once). The inverse-iteration rows redo
 * left_subspace's shifted LU and solves outside it, so that it can be split.
 * Prints "key value" lines: the counts (rank histogram, fallbacks, Francis sweeps), and
 * per piece "med" (median over repeats of the mean us per step), "min" (mean over the
 * steps of the fastest repeat of each step) and "frac" (median over repeats of the
 * piece's share of the step time of that repeat). */
#define _POSIX_C_SOURCE 199309L

#if defined(PROF_PART_SDRE)
long prof_hqr_sweeps;
#include "mg_sdre.c"

void prof_hessenberg(int n, double *H, double *v, double *w, double *R) { hessenberg(n, H, NULL, v, w, R); }
int prof_hqr(int n, double *H, double *wr, double *wi) { return hqr(n, H, wr, wi); }
int prof_fast_max(void) { return FAST_MAX; }
int prof_left_subspace(int n, int m, const double *A, const double *B, const double *Hh,
                       const double *Rf, const double *lr, const double *li, int r,
                       double *Qr, double *Qi, double *Yr, double *Yi, double *Fr,
                       double *Fi, double *Tr, double *Ti, double *w) {
    return left_subspace(n, m, A, B, Hh, Rf, lr, li, r, Qr, Qi, Yr, Yi, Fr, Fi, Tr, Ti, w);
}
/* inverse iteration's LU of H - conj(lambda) I (U in w, multipliers and swaps after it) */
void prof_hlu(int n, const double *H, double lr, double li, double *w, double tiny) {
    cx mu;
    mu.r = lr; mu.i = -li;
    hlu(n, H, mu, w, w + n * n, w + 2 * n * n, w + 2 * n * n + n, w + 2 * n * n + 2 * n, tiny);
}
void prof_hlu_solve(int n, const double *w, double *xr, double *xi) {
    hlu_solve_t(n, w, w + n * n, w + 2 * n * n, w + 2 * n * n + n, w + 2 * n * n + 2 * n, xr, xi);
}
int prof_schur(int n, const double *A, double *Tr, double *Ti, double *Zr, double *Zi,
               double *v, double *w) {
    cm T, Z;
    T.n = Z.n = n; T.re = Tr; T.im = Ti; Z.re = Zr; Z.im = Zi;
    return schur(n, A, &T, &Z, v, w);
}
/* mg_care0's reordering loop (stable first by adjacent swaps); returns the swaps made */
int prof_reorder(int n, double delta, double *Tr, double *Ti, double *Zr, double *Zi) {
    cm T, Z;
    int k, changed, swaps = 0;
    T.n = Z.n = n; T.re = Tr; T.im = Ti; Z.re = Zr; Z.im = Zi;
    do {
        changed = 0;
        for (k = 0; k + 1 < n; ++k)
            if (T.re[k + n * k] > delta && T.re[(k + 1) * (n + 1)] <= delta) {
                swap_diag(&T, &Z, k);
                changed = 1;
                ++swaps;
            }
    } while (changed);
    return swaps;
}

#elif defined(PROF_PART_MTIP)
#include "mg_mtip.c"

int prof_invert_mass(mg_mtip *s) { return invert_mass(s); }
/* rhs_io at z into the instance's stage-2 buffers; with_W also solves the SDRE (the
   step's third evaluation), without it uses s->P (the second) */
int prof_rhs_io(mg_mtip *s, const double *z, const double *y, int with_W) {
    return rhs_io(s, z, y, s->F2, s->un, s->pn, with_W ? s->Wqn : NULL,
                  with_W ? s->Wvn : NULL);
}
/* the ROS2 linear algebra of step() for k > 0: S = I - g Wv - g^2 Wq, its LU, the two
   stage solves (from s->Wq, s->Wv, s->F; results into scratch) */
int prof_ros2(mg_mtip *s) {
    int n = s->n, i, st;
    double g = GAMMA * s->Ts;
    for (i = 0; i < n * n; ++i) s->S[i] = -g * s->Wv[i] - g * g * s->Wq[i];
    for (i = 0; i < n; ++i) s->S[i + n * i] += 1.0;
    if ((st = mg_lu(n, s->S, s->piv_S))) return st;
    wsolve(s, g, s->F, s->k1);
    wsolve(s, g, s->F, s->k2);
    return MG_OK;
}

#else /* the driver */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>
#include MODEL_HEADER
#include "mg_bench.h"
#include "mg_linalg.h"
#include "mg_mtip.h"
#include "mg_sdre.h"
#include "mg_svd.h"

extern long prof_hqr_sweeps;
void prof_hessenberg(int n, double *H, double *v, double *w, double *R);
int prof_hqr(int n, double *H, double *wr, double *wi);
int prof_fast_max(void);
int prof_left_subspace(int n, int m, const double *A, const double *B, const double *Hh,
                       const double *Rf, const double *lr, const double *li, int r,
                       double *Qr, double *Qi, double *Yr, double *Yi, double *Fr,
                       double *Fi, double *Tr, double *Ti, double *w);
void prof_hlu(int n, const double *H, double lr, double li, double *w, double tiny);
void prof_hlu_solve(int n, const double *w, double *xr, double *xi);
int prof_schur(int n, const double *A, double *Tr, double *Ti, double *Zr, double *Zi,
               double *v, double *w);
int prof_reorder(int n, double delta, double *Tr, double *Ti, double *Zr, double *Zi);
int prof_invert_mass(mg_mtip *s);
int prof_rhs_io(mg_mtip *s, const double *z, const double *y, int with_W);
int prof_ros2(mg_mtip *s);

/* the timed pieces; the sum rows are formed in Python */
enum {
    T_STEP,       /* mg_mtip_step, the whole sample */
    T_RHS,        /* the two rhs_io evaluations of a step (stage 2 without, stage 3 with the SDRE) */
    T_BUNDLE, T_JDOT, T_CORIOLIS, /* the model calls of terms(), twice per step */
    T_MASS,       /* invert_mass: Cholesky of M, M^-1 (n solves), G = M^-1 B; twice */
    T_SVD,        /* mg_clamped_inverse of d (Jacobi SVD); twice */
    T_LU_NX,      /* the static inner inverse's LU of A~ (nx x nx); twice */
    T_CARE0,      /* mg_care0, once per step */
    T_HESS, T_HQR,            /* its eigenvalue pass */
    T_FAST,       /* left_subspace (inverse iteration + Gram-Schmidt + Lyapunov) */
    T_INVIT_LU, T_INVIT_SOLVE, /* inside it: the shifted complex LUs, the 3 solves each */
    T_SCHUR, T_REORDER,       /* the fallback, when it runs */
    T_ROS2,       /* LU of the ROS2 iteration matrix S (n x n) and two stage solves */
    T_N
};
static const char *tname[T_N] = {
    "step", "rhs_io", "bundle", "jdot", "coriolis", "mass", "svd", "lu_nx", "care0",
    "hessenberg", "hqr", "fast", "invit_lu", "invit_solve", "schur", "reorder", "ros2"};

static double median(double *v, int n) {
    bench_sort(v, n);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* the driver's own arrays (zeroed), released at exit (atexit in main); the runtime
   itself allocates nothing: its workspace comes from here */
static void *blocks[128];
static int n_blocks;

static void release(void) {
    while (n_blocks > 0) free(blocks[--n_blocks]);
}

static void *must(size_t n) {
    void *p = n_blocks < 128 ? calloc(n ? n : 1, 1) : NULL;
    if (!p) { fprintf(stderr, "out of memory\n"); exit(3); }
    return blocks[n_blocks++] = p;
}

static int init(mg_mtip *s, const mg_io_params *p, const double *th0, double *rw,
                size_t nr, mg_int *iw, size_t ni) {
    int st = mg_io_init(s, &MODEL, p, th0, rw, nr, iw, ni);
    if (st) fprintf(stderr, "mg_io_init: %s\n", mg_status_str(st));
    return st;
}

/* adds the call's time to piece `slot` of sample k in this repeat */
#define TIME(slot, call) do { double t0_ = bench_now(); call; SAMPLE(slot) += bench_now() - t0_; } while (0)
#define SAMPLE_AT(slot, k_, r_) ts[((size_t)(slot) * K + (size_t)(k_)) * (size_t)R + (size_t)(r_)]
#define SAMPLE(slot) SAMPLE_AT(slot, k, rep)

int main(int argc, char **argv) {
    const mg_model *m = &MODEL;
    int N = m->n_joints, no = m->n_out, n = m->n_q, ne = m->n_elastic, nx = n + ne;
    int K, i, k, rep, R, st, kmax = prof_fast_max();
    size_t nn = (size_t)nx * nx;
    double lambda, d, zeta, jd, Ts, *D, *dw, *th0, *Pd, *PDd, *PDDd, tau[64], th[64], thd[64],
        pff[64];
    double *Z2, *ZN, *AT, *BT, *DM, *WQ, *WV, *FF, **tab, *ratio[T_N], *wr, *wi, *H, *v,
        *lr, *li, *Qr, *Qi, *Yr, *Yi, *lw, *Lr, *Li, *qr, *qi, *Tr, *Ti, *Zr, *Zi,
        *cw, *P, *Ainv, *sw, *ylist, *ts;
    long rank_hist[65], fallbacks = 0, refused = 0, swaps = 0, sweeps = 0, fails = 0,
         clamped = 0;
    mg_io_params ip;
    mg_worksize ws = mg_mtip_work_size(m);
    double *rw = must(sizeof(double) * ws.n_real), *rw2 = must(sizeof(double) * ws.n_real);
    mg_int *ipv, *iw = must(sizeof(mg_int) * (ws.n_int + 1)), *iw2 = must(sizeof(mg_int) * (ws.n_int + 1));
    mg_mtip s, s2;
    size_t cwn = mg_care0_work_size(nx, N);

    atexit(release);
    if (argc != 9 || N > 64 || no > 64) { fprintf(stderr, "usage: see the opening comment\n"); return 2; }
    lambda = atof(argv[1]); d = atof(argv[2]); zeta = atof(argv[3]); jd = atof(argv[4]);
    ip.sigma_min = atof(argv[5]); ip.delta = atof(argv[6]); Ts = atof(argv[7]);
    R = atoi(argv[8]);
    if (scanf("%d", &K) != 1 || K < 2 || R < 1) { fprintf(stderr, "bad input\n"); return 2; }
    th0 = must(sizeof(double) * N);
    Pd = must(sizeof(double) * K * no); PDd = must(sizeof(double) * K * no);
    PDDd = must(sizeof(double) * K * no);
    for (i = 0; i < N; ++i) if (scanf("%lf", th0 + i) != 1) return 2;
    for (k = 0; k < K; ++k) {
        for (i = 0; i < no; ++i) if (scanf("%lf", Pd + k * no + i) != 1) return 2;
        for (i = 0; i < no; ++i) if (scanf("%lf", PDd + k * no + i) != 1) return 2;
        for (i = 0; i < no; ++i) if (scanf("%lf", PDDd + k * no + i) != 1) return 2;
    }
    D = must(sizeof(double) * n * n); dw = must(sizeof(double) * (2 * n * n + n));
    if ((st = mg_damping(m, d, zeta, jd, D, dw, 2 * n * n + n))) {
        fprintf(stderr, "mg_damping: %s\n", mg_status_str(st)); return 1;
    }
    ip.lambda = lambda; ip.Ts = Ts; ip.D = D;

    /* what the first repeat records, per step k */
    Z2 = must(sizeof(double) * K * 2 * n); ZN = must(sizeof(double) * K * 2 * n);
    AT = must(sizeof(double) * K * nn); BT = must(sizeof(double) * K * nx * N);
    DM = must(sizeof(double) * K * N * N); WQ = must(sizeof(double) * K * n * n);
    WV = must(sizeof(double) * K * n * n); FF = must(sizeof(double) * K * 2 * n);
    ylist = must(sizeof(double) * K * no);
    /* scratch of the replay */
    wr = must(sizeof(double) * nx); wi = must(sizeof(double) * nx);
    H = must(sizeof(double) * nn); v = must(sizeof(double) * nx);
    lr = must(sizeof(double) * nx); li = must(sizeof(double) * nx);
    Qr = must(sizeof(double) * nn); Qi = must(sizeof(double) * nn);
    Yr = must(sizeof(double) * nn); Yi = must(sizeof(double) * nn);
    lw = must(sizeof(double) * cwn); cw = must(sizeof(double) * cwn);
    Lr = must(sizeof(double) * nn); Li = must(sizeof(double) * nn);
    qr = must(sizeof(double) * nx); qi = must(sizeof(double) * nx);
    Tr = must(sizeof(double) * nn); Ti = must(sizeof(double) * nn);
    Zr = must(sizeof(double) * nn); Zi = must(sizeof(double) * nn);
    P = must(sizeof(double) * nn); Ainv = must(sizeof(double) * N * N);
    sw = must(sizeof(double) * (3 * N * N + N)); ipv = must(sizeof(mg_int) * nx);
    tab = must(sizeof(double *) * T_N);
    ts = must(sizeof(double) * T_N * (size_t)K * (size_t)R); /* zeroed */
    for (i = 0; i < T_N; ++i) { tab[i] = must(sizeof(double) * R); ratio[i] = must(sizeof(double) * R); }
    for (i = 0; i <= 64; ++i) rank_hist[i] = 0;

    for (rep = 0; rep < R; ++rep) {
        /* 1. the real run */
        if (init(&s, &ip, th0, rw, ws.n_real, iw, ws.n_int)) return 1;
        for (k = 0; k < K; ++k) {
            double t0;
            if (rep == 0 && k > 0) { /* the W, F the ROS2 stage of step k factors */
                memcpy(WQ + (size_t)k * n * n, s.Wq, sizeof(double) * n * n);
                memcpy(WV + (size_t)k * n * n, s.Wv, sizeof(double) * n * n);
                memcpy(FF + (size_t)k * 2 * n, s.F, sizeof(double) * 2 * n);
            }
            t0 = bench_now();
            st = mg_mtip_step(&s, Pd + k * no, PDd + k * no, PDDd + k * no, tau, th, thd, pff);
            SAMPLE(T_STEP) = bench_now() - t0;
            if (st) { fprintf(stderr, "step %d: %s\n", k, mg_status_str(st)); return 1; }
            if (rep == 0) {
                memcpy(Z2 + (size_t)k * 2 * n, s.z2, sizeof(double) * 2 * n);
                memcpy(ZN + (size_t)k * 2 * n, s.z, sizeof(double) * 2 * n);
                /* the last rhs_io of a step is the one that solved the SDRE: its A~, Bt
                   and d are still in the instance */
                memcpy(AT + (size_t)k * nn, s.Atl, sizeof(double) * nn);
                memcpy(BT + (size_t)k * nx * N, s.Bt, sizeof(double) * nx * N);
                memcpy(DM + (size_t)k * N * N, s.dm, sizeof(double) * N * N);
                for (i = 0; i < no; ++i) ylist[k * no + i] = PDDd[k * no + i] + lambda * PDd[k * no + i];
            }
        }
        if (rep == 0) { fails = s.sdre_failures; clamped = s.clamped_samples; }
        /* 2. the replay, piece by piece, on a second instance */
        if (init(&s2, &ip, th0, rw2, ws.n_real, iw2, ws.n_int)) return 1;
        for (k = 1; k < K; ++k) {
            const double *A = AT + (size_t)k * nn, *B = BT + (size_t)k * nx * N;
            const double *y = ylist + k * no;
            int stage, r, c, e;
            for (stage = 0; stage < 2; ++stage) {
                const double *z = (stage ? ZN : Z2) + (size_t)k * 2 * n;
                const double *arg[2];
                double *res[5];
                arg[0] = z; arg[1] = z + n;
                res[0] = s2.M; res[1] = s2.h; res[2] = s2.pn; res[3] = s2.J; res[4] = s2.jdq;
                TIME(T_BUNDLE, st = mg_call(&m->bundle, arg, res, s2.miw, s2.mw));
                res[0] = s2.Jd;
                TIME(T_JDOT, st |= mg_call(&m->jdot, arg, res, s2.miw, s2.mw));
                res[0] = s2.C;
                TIME(T_CORIOLIS, st |= mg_call(&m->coriolis, arg, res, s2.miw, s2.mw));
                TIME(T_MASS, st |= prof_invert_mass(&s2));
                TIME(T_SVD, st |= mg_clamped_inverse(N, DM + (size_t)k * N * N, ip.sigma_min, Ainv, &c, sw));
                memcpy(Lr, A, sizeof(double) * nn);
                TIME(T_LU_NX, st |= mg_lu(nx, Lr, ipv));
                TIME(T_RHS, st |= prof_rhs_io(&s2, z, y, stage));
                if (st) { fprintf(stderr, "replay %d: %s\n", k, mg_status_str(st)); return 1; }
                if (stage) { double *t_ = s2.P; s2.P = s2.Pn; s2.Pn = t_; } /* as step() commits */
            }
            memcpy(s2.Wq, WQ + (size_t)k * n * n, sizeof(double) * n * n);
            memcpy(s2.Wv, WV + (size_t)k * n * n, sizeof(double) * n * n);
            memcpy(s2.F, FF + (size_t)k * 2 * n, sizeof(double) * 2 * n);
            TIME(T_ROS2, st = prof_ros2(&s2));
            if (st) { fprintf(stderr, "ros2 %d: %s\n", k, mg_status_str(st)); return 1; }
            /* the SDRE and its pieces on the step's A~, Bt */
            TIME(T_CARE0, st = mg_care0(nx, N, A, B, ip.delta, P, &r, cw, cwn));
            if (st) { fprintf(stderr, "care0 %d: %s\n", k, mg_status_str(st)); return 1; }
            memcpy(H, A, sizeof(double) * nn);
            TIME(T_HESS, prof_hessenberg(nx, H, v, lw, Zr)); /* as mg_care0: reflectors kept */
            memcpy(Ti, H, sizeof(double) * nn);              /* the copy inverse iteration uses */
            if (rep == 0) prof_hqr_sweeps = 0;
            TIME(T_HQR, st = prof_hqr(nx, H, wr, wi));
            if (rep == 0) sweeps += prof_hqr_sweeps;
            if (st) { fprintf(stderr, "hqr %d: %s\n", k, mg_status_str(st)); return 1; }
            for (r = 0, i = 0; i < nx; ++i)
                if (wr[i] > ip.delta) { lr[r] = wr[i]; li[r] = wi[i]; ++r; }
            if (rep == 0) rank_hist[r < 64 ? r : 64]++;
            if (r == 0) continue;
            c = 1; /* fallback needed */
            if (r <= kmax) {
                TIME(T_FAST, c = prof_left_subspace(nx, N, A, B, Ti, Zr, lr, li, r, Qr, Qi, Yr,
                                                    Yi, Tr, Tr + nn / 2, Lr, Li, lw));
                if (rep == 0 && c) ++refused;
                /* its inverse iteration alone: the shifted Hessenberg LU and 3 solves per
                   eigenvalue (every eigenvalue here; left_subspace conjugates the second of
                   a pair instead) */
                for (e = 0; e < r; ++e) {
                    double anorm = 0;
                    int a;
                    for (i = 0; i < (int)nn; ++i) anorm = anorm > fabs(A[i]) ? anorm : fabs(A[i]);
                    TIME(T_INVIT_LU, prof_hlu(nx, Ti, lr[e], li[e], lw, 2.220446049250313e-16 * anorm * nx + 1e-300));
                    for (a = 0; a < nx; ++a) { qr[a] = 1.0 / (1 + a); qi[a] = 0; }
                    TIME(T_INVIT_SOLVE, for (a = 0; a < 3; ++a) prof_hlu_solve(nx, lw, qr, qi));
                }
            }
            if (c) {
                if (rep == 0) ++fallbacks;
                TIME(T_SCHUR, st = prof_schur(nx, A, Tr, Ti, Zr, Zi, v, lw));
                if (st) { fprintf(stderr, "schur %d: %s\n", k, mg_status_str(st)); return 1; }
                TIME(T_REORDER, c = prof_reorder(nx, ip.delta, Tr, Ti, Zr, Zi));
                if (rep == 0) swaps += c;
            }
        }
    }
    printf("n_q %d\nn_e %d\nnx %d\nN %d\nsteps %d\nrepeats %d\n", n, ne, nx, N, K - 1, R);
    printf("sdre_failures %ld\nclamped_samples %ld\nfallbacks %ld\nfast_refused %ld\n"
           "reorder_swaps %ld\nhqr_sweeps %ld\nkron_max %d\n",
           fails, clamped, fallbacks, refused, swaps, sweeps, kmax);
    for (i = 0; i <= 64; ++i) if (rank_hist[i]) printf("rank %d %ld\n", i, rank_hist[i]);
    /* per piece: med = median over repeats of the mean per step; min = mean over the
       steps of the fastest of the repeats at that step (what is left when the other
       loads of a shared machine are filtered out sample by sample); frac = median over
       repeats of the piece's sum over the steps / the step's, both of that repeat */
    for (i = 0; i < T_N; ++i) {
        double mn = 0;
        for (rep = 0; rep < R; ++rep) {
            double a = 0, b = 0;
            for (k = 1; k < K; ++k) { a += SAMPLE(i); b += SAMPLE(T_STEP); }
            tab[i][rep] = a / (K - 1) * 1e6;
            ratio[i][rep] = a / b;
        }
        for (k = 1; k < K; ++k) {
            double b = SAMPLE_AT(i, k, 0);
            int q;
            for (q = 1; q < R; ++q) b = SAMPLE_AT(i, k, q) < b ? SAMPLE_AT(i, k, q) : b;
            mn += b;
        }
        printf("med %s %.4f\nmin %s %.4f\nfrac %s %.6f\n", tname[i], median(tab[i], R),
               tname[i], mn / (K - 1) * 1e6, tname[i], median(ratio[i], R));
    }
    return 0;
}
#endif
