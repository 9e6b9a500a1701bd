/* test_numerics.c - the numerical kernels of runtime_c (mg_sym_eig, mg_svd,
 * mg_clamped_inverse, mg_eigenvalues, mg_care0, and mg_sdre.c's static givens), checked in
 * C against references built independently of the code under test: matrices assembled
 * from known orthogonal factors and known eigen/singular values, residuals and
 * orthogonality computed with plain loops here, and the structure of the exact answer.
 *
 * Built twice by tests/test_numerics.py (strict flags; also under ASan/UBSan):
 *   - as is: accuracy on random, hard (repeated, clustered, graded, 1e+-200 scaled,
 *     rank-deficient) inputs, argument checks, outputs untouched on error;
 *   - with the iteration bounds made tiny (-DMG_SYM_EIG_SWEEPS=1 -DMG_SVD_SWEEPS=1
 *     -DMG_HQR_SWEEPS=4 -DMG_SCHUR_SWEEPS=0): every bound reached is MG_E_ITERATION and
 *     leaves the outputs as they were.
 * Sources: this file includes runtime_c/mg_sdre.c (to reach givens) and links
 * mg_linalg.c and mg_svd.c. Prints one line per check and "N passed, M failed". */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_svd.h"
#include "mg_sdre.c"

#define NMAX 20
#define SENT -7.25

static int npass, nfail;
static void check(int ok, const char *what) {
    printf("%-70s %s\n", what, ok ? "ok" : "FAIL");
    if (ok) ++npass; else ++nfail;
}

/* deterministic generator (64-bit LCG, top 53 bits) */
static unsigned long long rng_state = 20260101ULL;
static double urand(void) {
    rng_state = rng_state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}
static double srand1(void) { return 2 * urand() - 1; }

static int all_equal(const double *x, int n, double v) {
    int i;
    for (i = 0; i < n; ++i) if (x[i] != v) return 0;
    return 1;
}
static void fill(double *x, int n, double v) { int i; for (i = 0; i < n; ++i) x[i] = v; }

#define CW_N 20
static double cw[14 * CW_N * CW_N + 9 * CW_N + 2 * CW_N * CW_N];

static int care0(int n, int m, const double *A, const double *B, double delta, double *P,
                 int *rank) {
    size_t need = mg_care0_work_size(n, m);
    if (need > sizeof cw / sizeof cw[0]) { printf("  care0 workspace\n"); return -1; }
    return mg_care0(n, m, A, B, delta, P, rank, cw, need);
}

#if !defined(MG_SYM_EIG_SWEEPS) /* the accuracy tests: normal bounds */
static double maxabs(const double *x, int n) {
    double m = 0;
    int i;
    for (i = 0; i < n; ++i) m = fmax(m, fabs(x[i]));
    return m;
}
/* random orthogonal Q (n x n): product of n Householder reflections of random vectors */
static void rand_orth(int n, double *Q) {
    double v[NMAX];
    int i, j, k, r;
    for (i = 0; i < n * n; ++i) Q[i] = 0;
    for (i = 0; i < n; ++i) Q[i + n * i] = 1;
    for (r = 0; r < n; ++r) {
        double vv = 0;
        for (i = 0; i < n; ++i) { v[i] = srand1(); vv += v[i] * v[i]; }
        for (j = 0; j < n; ++j) { /* Q <- (I - 2 v v^T / v^T v) Q */
            double d = 0;
            for (k = 0; k < n; ++k) d += v[k] * Q[k + n * j];
            d *= 2 / vv;
            for (k = 0; k < n; ++k) Q[k + n * j] -= d * v[k];
        }
    }
}

/* X = L diag(d) R^T (n x n) */
static void ldrt(int n, const double *L, const double *d, const double *R, double *X) {
    int i, j, k;
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) {
            double acc = 0;
            for (k = 0; k < n; ++k) acc += L[i + n * k] * d[k] * R[j + n * k];
            X[i + n * j] = acc;
        }
}

/* max |Q^T Q - I| */
static double orth_err(int n, const double *Q) {
    double e = 0;
    int i, j, k;
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) {
            double acc = 0;
            for (k = 0; k < n; ++k) acc += Q[k + n * i] * Q[k + n * j];
            e = fmax(e, fabs(acc - (i == j)));
        }
    return e;
}

static double fro(const double *X, int n) {
    double s = 0, m = maxabs(X, n);
    int i;
    if (m == 0) return 0;
    for (i = 0; i < n; ++i) s += (X[i] / m) * (X[i] / m);
    return m * sqrt(s);
}

/* ---------------------------------------------------------------- mg_sym_eig */

/* decomposes A (n x n, symmetric), checks status, ascending w, |V^T V - I| and
   |A V - V W| <= 10 n eps |A|_F; returns 1 when all hold */
static int eig_ok(int n, const double *A, double *w_out) {
    double B[NMAX * NMAX], V[NMAX * NMAX], w[NMAX], res = 0, nA = fro(A, n * n);
    int i, j, k, st;
    memcpy(B, A, sizeof(double) * n * n);
    st = mg_sym_eig(n, B, w, V);
    if (st != MG_OK) { printf("  mg_sym_eig n=%d: status %d\n", n, st); return 0; }
    for (i = 1; i < n; ++i) if (w[i - 1] > w[i]) return 0;
    if (!(orth_err(n, V) <= 10 * n * DBL_EPSILON)) { printf("  orth %g\n", orth_err(n, V)); return 0; }
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) {
            double acc = 0;
            for (k = 0; k < n; ++k) acc += A[i + n * k] * V[k + n * j];
            res = fmax(res, fabs(acc - V[i + n * j] * w[j]));
        }
    if (!(res <= 10 * n * DBL_EPSILON * nA)) {
        printf("  n=%d residual %g > %g\n", n, res, 10 * n * DBL_EPSILON * nA);
        return 0;
    }
    if (w_out) memcpy(w_out, w, sizeof(double) * n);
    return 1;
}

/* eigenvalues lam (ascending), A = Q diag(lam) Q^T: decomposition ok and w within
   10 n eps |A|_F of lam (Weyl: the rounding in forming A is below that) */
static int eig_known(int n, const double *lam) {
    double Q[NMAX * NMAX], A[NMAX * NMAX], w[NMAX];
    int i;
    rand_orth(n, Q);
    ldrt(n, Q, lam, Q, A);
    if (!eig_ok(n, A, w)) return 0;
    for (i = 0; i < n; ++i)
        if (!(fabs(w[i] - lam[i]) <= 10 * n * DBL_EPSILON * fro(A, n * n))) return 0;
    return 1;
}

static void test_sym_eig(void) {
    double A[NMAX * NMAX], lam[NMAX], w[NMAX], V[NMAX * NMAX], w1[NMAX];
    int n, i, j, t, ok;
    for (ok = 1, t = 0; t < 200; ++t) { /* random symmetric, order 1 to 20 */
        n = 1 + t % NMAX;
        for (j = 0; j < n; ++j)
            for (i = j; i < n; ++i) A[i + n * j] = A[j + n * i] = srand1();
        ok &= eig_ok(n, A, NULL);
    }
    check(ok, "mg_sym_eig: 200 random symmetric, n 1..20");
    for (ok = 1, n = 3; n <= NMAX; ++n) { /* repeated: 1 (x n/2), 2, ..., and -3 */
        for (i = 0; i < n; ++i) lam[i] = i < n / 2 ? 1.0 : (i < n - 1 ? 2.0 : 5.0);
        lam[0] = -3;
        ok &= eig_known(n, lam);
    }
    check(ok, "mg_sym_eig: repeated eigenvalues, n 3..20");
    for (ok = 1, n = 3; n <= NMAX; ++n) { /* clustered: 1 + k 1e-12 and 1 + k 1e-9 */
        for (i = 0; i < n; ++i) lam[i] = 1 + i * (n % 2 ? 1e-12 : 1e-9);
        ok &= eig_known(n, lam);
    }
    check(ok, "mg_sym_eig: clustered eigenvalues (gaps 1e-12, 1e-9), n 3..20");
    for (ok = 1, n = 3; n <= NMAX; ++n) /* eigenvalues 1e-8 .. 1e8 */ {
        for (i = 0; i < n; ++i) lam[i] = pow(10.0, -8 + 16.0 * i / (n - 1));
        ok &= eig_known(n, lam);
    }
    check(ok, "mg_sym_eig: eigenvalues spanning 1e-8..1e8, n 3..20");
    for (ok = 1, t = 0; t < 60; ++t) { /* graded D S D, entries spanning 1e-8..1e8 */
        double d[NMAX];
        n = 3 + t % 18;
        for (i = 0; i < n; ++i) d[i] = pow(10.0, (t % 2 ? 4.0 : -4.0) * (1 - 2.0 * i / (n - 1)));
        for (j = 0; j < n; ++j)
            for (i = j; i < n; ++i) A[i + n * j] = A[j + n * i] = d[i] * srand1() * d[j];
        ok &= eig_ok(n, A, NULL);
    }
    check(ok, "mg_sym_eig: 60 graded D S D, entries 1e-8..1e8, n 3..20");
    { /* scale invariance: 1e200 A, 1e-200 A against A (old code: squares overflow) */
        double As[NMAX * NMAX];
        int k;
        n = 7;
        for (j = 0; j < n; ++j)
            for (i = j; i < n; ++i) A[i + n * j] = A[j + n * i] = srand1();
        ok = eig_ok(n, A, w1);
        for (k = 0; k < 2; ++k) {
            double sc = k ? 1e-200 : 1e200;
            for (i = 0; i < n * n; ++i) As[i] = A[i] * sc;
            ok &= eig_ok(n, As, w);
            for (i = 0; i < n; ++i) ok &= fabs(w[i] / sc - w1[i]) <= 10 * n * DBL_EPSILON * fro(A, n * n);
        }
        check(ok, "mg_sym_eig: 1e200 A and 1e-200 A: eigenvalues scale, accurate");
    }
    { /* zero and diagonal matrices: exact */
        double Z[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0}, Dg[9] = {3, 0, 0, 0, -1, 0, 0, 0, 2};
        ok = mg_sym_eig(3, Z, w, V) == MG_OK && all_equal(w, 3, 0) && orth_err(3, V) == 0;
        ok &= mg_sym_eig(3, Dg, w, V) == MG_OK && w[0] == -1 && w[1] == 2 && w[2] == 3;
        check(ok, "mg_sym_eig: zero and diagonal matrices exact");
    }
    { /* eigenvalue above DBL_MAX: MG_E_DIVERGED, w untouched; NaN: MG_E_NONFINITE */
        double Big[4] = {1.5e308, 1.5e308, 1.5e308, 1.5e308}, Nn[4] = {1, 0, 0, 1};
        fill(w, 2, SENT);
        ok = mg_sym_eig(2, Big, w, V) == MG_E_DIVERGED && all_equal(w, 2, SENT);
        Nn[1] = Nn[2] = strtod("nan", NULL);
        ok &= mg_sym_eig(2, Nn, w, V) == MG_E_NONFINITE && all_equal(w, 2, SENT);
        Big[0] = Big[3] = 1e308; Big[1] = Big[2] = 0.5e308; /* eigenvalues 1.5e308, 0.5e308 */
        ok &= mg_sym_eig(2, Big, w, V) == MG_OK && fabs(w[1] / 1.5e308 - 1) < 1e-15 &&
              fabs(w[0] / 0.5e308 - 1) < 1e-15;
        check(ok, "mg_sym_eig: near DBL_MAX ok, above: MG_E_DIVERGED; NaN: NONFINITE");
    }
}

/* ---------------------------------------------------------------- mg_svd */

/* SVD of A (n x n); checks status, s descending >= 0, U, V orthogonal to 10 n eps and
   |A - U S V^T| <= 10 n eps |A|_F; s copied to s_out */
static int svd_ok(int n, const double *A, double *s_out, double *U_out) {
    double U[NMAX * NMAX], V[NMAX * NMAX], s[NMAX], W[NMAX * NMAX], R[NMAX * NMAX];
    double tol = 10 * n * DBL_EPSILON, res = 0;
    int i, st;
    st = mg_svd(n, A, U, s, V, W);
    if (st != MG_OK) { printf("  mg_svd n=%d: status %d\n", n, st); return 0; }
    for (i = 0; i < n; ++i) if (!(s[i] >= 0) || (i && s[i] > s[i - 1])) return 0;
    if (!(orth_err(n, U) <= tol && orth_err(n, V) <= tol)) {
        printf("  n=%d orth U %g V %g\n", n, orth_err(n, U), orth_err(n, V));
        return 0;
    }
    ldrt(n, U, s, V, R);
    for (i = 0; i < n * n; ++i) res = fmax(res, fabs(R[i] - A[i]));
    if (!(res <= tol * fro(A, n * n))) { printf("  n=%d svd residual %g\n", n, res); return 0; }
    if (s_out) memcpy(s_out, s, sizeof(double) * n);
    if (U_out) memcpy(U_out, U, sizeof(double) * n * n);
    return 1;
}

static void test_svd(void) {
    double A[NMAX * NMAX], Q1[NMAX * NMAX], Q2[NMAX * NMAX], sig[NMAX], s[NMAX], s1[NMAX];
    double U[NMAX * NMAX];
    int n, i, j, t, ok;
    for (ok = 1, t = 0; t < 100; ++t) { /* random, known singular values */
        n = 1 + t % 10;
        rand_orth(n, Q1); rand_orth(n, Q2);
        for (i = 0; i < n; ++i) sig[i] = pow(10.0, -6.0 * i / (n > 1 ? n - 1 : 1));
        ldrt(n, Q1, sig, Q2, A);
        ok &= svd_ok(n, A, s, NULL);
        for (i = 0; i < n; ++i) ok &= fabs(s[i] - sig[i]) <= 10 * n * DBL_EPSILON;
    }
    check(ok, "mg_svd: 100 random with known singular values 1..1e-6, n 1..10");
    /* rank-deficient, n 4..8, 2..n zero singular values: U must be orthogonal to 1e-14
       (the old completion left columns unnormalised from n = 4 on) */
    for (ok = 1, t = 0; t < 60; ++t) {
        double e;
        int z;
        n = 4 + t % 5;
        z = 2 + (t / 5) % (n - 1); /* number of zero singular values */
        rand_orth(n, Q1); rand_orth(n, Q2);
        for (i = 0; i < n; ++i) sig[i] = i < n - z ? 1 + urand() : 0;
        if (t % 3 == 0) { /* exact structure: zero rows below n - z, zero columns */
            for (i = 0; i < n * n; ++i) A[i] = 0;
            for (j = 0; j < n - z; ++j)
                for (i = 0; i < n - z; ++i) A[(i + (t % 2)) % n + n * ((j * 3 + 1) % n)] = srand1();
        } else { /* rotated: the zero singular values are rounding-level */
            ldrt(n, Q1, sig, Q2, A);
        }
        ok &= svd_ok(n, A, s, U);
        e = orth_err(n, U);
        if (!(e <= 1e-14)) { printf("  n=%d zeros=%d |U^T U - I| = %g\n", n, z, e); ok = 0; }
    }
    check(ok, "mg_svd: rank-deficient n 4..8, 2..n zero singular values: U orthogonal");
    /* left null space spread evenly over the coordinates, A = (I - N N^T) X: N = the
       ones vector / sqrt(n) (n 4..8), or z columns of the Sylvester-Hadamard matrix /
       sqrt(n) (n = 4, 8, z 1..n-1). Every e_i then has the same residual, 1/n for the
       last null column: the old completion (residual^2 > 1/4 wanted) found none */
    for (ok = 1, t = 0; t < 5 + 3 + 7; ++t) {
        double N[NMAX * NMAX], X[NMAX * NMAX], e;
        int z, k, l;
        if (t < 5) { n = 4 + t; z = 1; } else if (t < 8) { n = 4; z = t - 4; } else { n = 8; z = t - 7; }
        for (k = 0; k < z; ++k)
            for (i = 0; i < n; ++i) {
                int b = i & (k + (t < 5 ? 0 : 1)), par = 0; /* column 0 of H: all ones */
                for (; b; b >>= 1) par ^= b & 1;
                N[i + n * k] = (par ? -1.0 : 1.0) / sqrt((double)n);
            }
        for (i = 0; i < n * n; ++i) X[i] = srand1();
        for (j = 0; j < n; ++j)
            for (i = 0; i < n; ++i) {
                double acc = X[i + n * j];
                for (k = 0; k < z; ++k)
                    for (l = 0; l < n; ++l) acc -= N[i + n * k] * N[l + n * k] * X[l + n * j];
                A[i + n * j] = acc;
            }
        ok &= svd_ok(n, A, s, U);
        e = orth_err(n, U);
        if (!(e <= 1e-14)) { printf("  flat null space n=%d z=%d |U^T U - I| = %g\n", n, z, e); ok = 0; }
    }
    check(ok, "mg_svd: left null space spread evenly (ones, Hadamard): U orthogonal");
    {
        double Z[16] = {0};
        ok = svd_ok(4, Z, s, U) && all_equal(s, 4, 0) && orth_err(4, U) == 0;
        check(ok, "mg_svd: zero matrix: s = 0, U orthogonal");
    }
    { /* 1e200 A and 1e-200 A */
        double As[NMAX * NMAX];
        int k;
        n = 6;
        for (i = 0; i < n * n; ++i) A[i] = srand1();
        ok = svd_ok(n, A, s1, NULL);
        for (k = 0; k < 2; ++k) {
            double sc = k ? 1e-200 : 1e200;
            for (i = 0; i < n * n; ++i) As[i] = A[i] * sc;
            ok &= svd_ok(n, As, s, NULL);
            for (i = 0; i < n; ++i) ok &= fabs(s[i] / sc - s1[i]) <= 10 * n * DBL_EPSILON * s1[0];
        }
        check(ok, "mg_svd: 1e200 A and 1e-200 A: singular values scale, accurate");
    }
    { /* singular value above DBL_MAX: MG_E_DIVERGED with U, s untouched */
        double Big[4] = {1.5e308, 1.5e308, 1.5e308, 1.5e308}, V[4], W[4];
        fill(U, 4, SENT); fill(s, 2, SENT);
        ok = mg_svd(2, Big, U, s, V, W) == MG_E_DIVERGED && all_equal(U, 4, SENT) &&
             all_equal(s, 2, SENT);
        check(ok, "mg_svd: singular value above DBL_MAX: MG_E_DIVERGED, U, s untouched");
    }
}

static void test_clamped_inverse(void) {
    double A[NMAX * NMAX], Q1[NMAX * NMAX], Q2[NMAX * NMAX], sig[NMAX], inv[NMAX];
    double Ai[NMAX * NMAX], Ref[NMAX * NMAX], work[3 * NMAX * NMAX + NMAX];
    const double nan = strtod("nan", NULL), inf = strtod("inf", NULL);
    int n = 5, i, c = -1, ok = 1, t;
    for (t = 0; t < 20; ++t) { /* against V diag(1 / max(sig, s_min)) U^T from the factors */
        double smin = 1e-3, err = 0;
        int want = 0;
        rand_orth(n, Q1); rand_orth(n, Q2);
        for (i = 0; i < n; ++i) {
            sig[i] = pow(10.0, -6.0 * urand());
            inv[i] = 1 / fmax(sig[i], smin);
            want += sig[i] < smin;
        }
        ldrt(n, Q1, sig, Q2, A);
        ldrt(n, Q2, inv, Q1, Ref);
        ok &= mg_clamped_inverse(n, A, smin, Ai, &c, work) == MG_OK && c == want;
        /* entries of Ref are <= 1/smin; the SVD of A is accurate to n eps |A| absolutely,
           amplified by at most 1/smin^2 in 1/max(s, smin) */
        for (i = 0; i < n * n; ++i) err = fmax(err, fabs(Ai[i] - Ref[i]));
        ok &= err <= 10 * n * DBL_EPSILON / (smin * smin);
    }
    check(ok, "mg_clamped_inverse: 20 random against the factors' clamped inverse");
    fill(Ai, n * n, SENT); c = -1;
    ok = mg_clamped_inverse(n, A, 1e-3, NULL, &c, work) == MG_E_ARG && c == -1;
    ok &= mg_clamped_inverse(n, A, 1e-3, Ai, &c, NULL) == MG_E_ARG;
    ok &= mg_clamped_inverse(n, NULL, 1e-3, Ai, &c, work) == MG_E_ARG;
    ok &= mg_clamped_inverse(0, A, 1e-3, Ai, &c, work) == MG_E_ARG;
    ok &= mg_clamped_inverse(n, A, 0.0, Ai, &c, work) == MG_E_ARG;
    ok &= mg_clamped_inverse(n, A, -1.0, Ai, &c, work) == MG_E_ARG;
    check(ok && all_equal(Ai, n * n, SENT) && c == -1,
          "mg_clamped_inverse: NULL Ainv/work/A, n 0, s_min <= 0: MG_E_ARG, untouched");
    ok = mg_clamped_inverse(n, A, nan, Ai, &c, work) == MG_E_NONFINITE;
    ok &= mg_clamped_inverse(n, A, inf, Ai, &c, work) == MG_E_NONFINITE;
    ok &= mg_clamped_inverse(n, A, -inf, Ai, &c, work) == MG_E_NONFINITE;
    check(ok && all_equal(Ai, n * n, SENT) && c == -1,
          "mg_clamped_inverse: s_min NaN, +-inf: MG_E_NONFINITE, untouched");
}

/* ---------------------------------------------------------------- mg_sdre */

/* G [f; g] = [r; 0] with c real in [0, 1], c^2 + |s|^2 = 1, checked on f, g scaled by
   m = max(|parts|) (G does not depend on a common real scale, and the check's own
   products must not overflow) */
static int givens_ok(cx f, cx g) {
    double c, m = fmax(fmax(fabs(f.r), fabs(f.i)), fmax(fabs(g.r), fabs(g.i)));
    cx s, fs, gs, y;
    givens(f, g, &c, &s);
    if (!(c >= 0 && c <= 1) || !mg_all_finite(&s.r, 1) || !mg_all_finite(&s.i, 1)) return 0;
    if (!(fabs(c * c + s.r * s.r + s.i * s.i - 1) <= 4 * DBL_EPSILON)) return 0;
    fs.r = f.r / m; fs.i = f.i / m; gs.r = g.r / m; gs.i = g.i / m;
    y = csub(cscale(gs, c), cmul(cconj(s), fs)); /* second row: -conj(s) f + c g */
    return cabs1(y) <= 8 * DBL_EPSILON;
}

static void test_givens(void) {
    static const double mags[] = {1e200, 1e-200, 1.0, 1e308, 1e-310, 3e154, 1e-160};
    int a, b, ok = 1;
    for (a = 0; a < 7; ++a)
        for (b = 0; b < 7; ++b) {
            cx f, g;
            f.r = mags[a]; f.i = -0.75 * mags[a];
            g.r = -0.5 * mags[b]; g.i = mags[b];
            if (!givens_ok(f, g)) { printf("  givens |f| %g |g| %g\n", mags[a], mags[b]); ok = 0; }
            f.i = 0; g.r = 0;
            if (!givens_ok(f, g)) { printf("  givens (real f) |f| %g |g| %g\n", mags[a], mags[b]); ok = 0; }
        }
    check(ok, "givens: |f|, |g| from 1e-310 to 1e308 (1e+-200 included)");
}

/* the residual of P A + A^T P - P B B^T P (relative) and max Re eig(A - B B^T P) by
   mg_eigenvalues (checked against constructed eigenvalues in test_eigenvalues) */
static int care0_solution_ok(int n, const double *A, const double *B, int m, const double *P) {
    double S[CW_N * CW_N], F[CW_N * CW_N], wr[CW_N], wi[CW_N], ew[CW_N * CW_N + CW_N];
    double res = 0, scale = 1 + maxabs(A, n * n) * maxabs(P, n * n), remax = -1e300;
    int i, j, k, l;
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) {
            double acc = 0;
            for (k = 0; k < m; ++k) acc += B[i + n * k] * B[j + n * k];
            S[i + n * j] = acc;
        }
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) {
            double acc = 0, psp = 0;
            for (k = 0; k < n; ++k) acc += P[i + n * k] * A[k + n * j] + A[k + n * i] * P[k + n * j];
            for (k = 0; k < n; ++k)
                for (l = 0; l < n; ++l) psp += P[i + n * k] * S[k + n * l] * P[l + n * j];
            res = fmax(res, fabs(acc - psp));
            F[i + n * j] = A[i + n * j];
            for (k = 0; k < n; ++k) F[i + n * j] -= S[i + n * k] * P[k + n * j];
        }
    if (!(res <= 1e-12 * scale)) { printf("  care0 residual %g\n", res); return 0; }
    if (mg_eigenvalues(n, F, wr, wi, ew, sizeof ew / sizeof ew[0]) != MG_OK) return 0;
    for (i = 0; i < n; ++i) remax = fmax(remax, wr[i]);
    if (!(remax <= 1e-9)) { printf("  closed loop Re %g\n", remax); return 0; }
    return 1;
}

static void test_care0(void) {
    double A[CW_N * CW_N], B[CW_N * CW_N], P[CW_N * CW_N];
    int rank = -1, ok, t, hits = 0, trials = 0;
    { /* delta < 0: MG_E_ARG, P and rank untouched; -0.0 is zero */
        double a[1] = {-1}, b[1] = {1};
        fill(P, 1, SENT);
        ok = care0(1, 1, a, b, -1e-6, P, &rank) == MG_E_ARG && P[0] == SENT && rank == -1;
        ok &= care0(1, 1, a, b, -0.0, P, &rank) == MG_OK && P[0] == 0 && rank == 0;
        check(ok, "mg_care0: delta < 0 is MG_E_ARG (P, rank untouched)");
    }
    { /* an unstable mode B cannot reach: MG_E_SINGULAR, P and rank untouched; beside a
         reachable one (Y 2 x 2, relative pivot) and alone (r = 1: Y is rounding-level,
         the old relative-only test passed it and returned P ~ 1e94) */
        double a3[9] = {-1, 0, 0, 0, 2, 0, 0, 0, 0.5}, b3[3] = {1, 0, 1};
        double a2[4] = {1, 0, 0, -1}, b2[2] = {0, 1};
        fill(P, 9, SENT); rank = -1;
        ok = care0(3, 1, a3, b3, 1e-6, P, &rank) == MG_E_SINGULAR && all_equal(P, 9, SENT) &&
             rank == -1;
        check(ok, "mg_care0: unreachable beside reachable: MG_E_SINGULAR, P, rank untouched");
        ok = care0(2, 1, a2, b2, 1e-6, P, &rank) == MG_E_SINGULAR && all_equal(P, 9, SENT) &&
             rank == -1;
        check(ok, "mg_care0: single unreachable unstable mode: MG_E_SINGULAR");
    }
    { /* P = 2 a / b^2 = 2e320 not finite: MG_E_DIVERGED, rank untouched */
        double a[1] = {1}, b[1] = {1e-160};
        fill(P, 1, SENT); rank = -1;
        ok = care0(1, 1, a, b, 1e-6, P, &rank) == MG_E_DIVERGED && P[0] == SENT && rank == -1;
        check(ok, "mg_care0: P overflowing: MG_E_DIVERGED, P, rank untouched");
    }
    /* the fallback's recount finding r = 0: ten copies of the 2 x 2 block
       Q [[0, b], [0, -1]] Q^T (eigenvalues exactly 0 and -1), delta = 0. Where the
       double-shift QR puts the zero eigenvalue at +rounding (more than FAST_MAX counted
       unstable: the Schur fallback) and the complex Schur form at <= 0, the answer is
       P = 0 of rank 0; where both say > 0, a valid P. Either way MG_OK. */
    for (ok = 1, t = 0; t < 300; ++t) {
        double a = 6.283185307179586 * urand(), c = cos(a), s = sin(a), bb = 4 * urand() - 2;
        double Q[4], blk[4], X[4], wr[CW_N], wi[CW_N], ew[CW_N * CW_N + CW_N];
        int i, j, k, n = CW_N, pos = 0, st;
        Q[0] = c; Q[1] = s; Q[2] = -s; Q[3] = c;
        /* blk = Q [[0, bb], [0, -1]] Q^T */
        for (j = 0; j < 2; ++j)
            for (i = 0; i < 2; ++i) X[i + 2 * j] = Q[i] * (j ? bb : 0) + Q[i + 2] * (j ? -1 : 0);
        for (j = 0; j < 2; ++j)
            for (i = 0; i < 2; ++i) blk[i + 2 * j] = X[i] * Q[j] + X[i + 2] * Q[j + 2];
        for (i = 0; i < n * n; ++i) { A[i] = 0; B[i] = i % (n + 1) == 0; }
        for (k = 0; k < n / 2; ++k)
            for (j = 0; j < 2; ++j)
                for (i = 0; i < 2; ++i) A[(2 * k + i) + n * (2 * k + j)] = blk[i + 2 * j];
        if (mg_eigenvalues(n, A, wr, wi, ew, sizeof ew / sizeof ew[0]) != MG_OK) { ok = 0; break; }
        for (i = 0; i < n; ++i) pos += wr[i] > 0;
        if (pos <= FAST_MAX) continue; /* the main path: not this test */
        ++trials;
        fill(P, n * n, SENT); rank = -1;
        st = care0(n, n, A, B, 0.0, P, &rank);
        if (st != MG_OK) { printf("  trial %d: status %d\n", t, st); ok = 0; continue; }
        if (rank == 0) { ++hits; ok &= all_equal(P, n * n, 0); }
        else ok &= care0_solution_ok(n, A, B, n, P);
    }
    printf("  recount: %d trials on the fallback, %d with r = 0 there\n", trials, hits);
    check(ok && hits > 0 && trials > hits,
          "mg_care0: fallback recount r = 0 gives P = 0, rank 0, MG_OK");
}

/* the main path up to FAST_MAX = 8 unstable eigenvalues (earlier versions sent r > 4 to the
   ordered-Schur fallback): A = Q T Q^T with r = 1..8 unstable eigenvalues (real ones and
   conjugate pairs, Re in [0.2, 2]) among n = 9..20, B random n x n (well-conditioned Y,
   so that care0_solution_ok's 1e-12 holds; tests/test_sdre.py covers 3 inputs against an
   independent Schur reference with a conditioning-aware tolerance). The white-box part
   repeats mg_care0's first steps and asserts that left_subspace accepts the vectors
   (returns 0: no fallback) and that its Y gives the same P as mg_care0 returned */
static void test_fast_path(void) {
    static double A[CW_N * CW_N], T[CW_N * CW_N], Q[CW_N * CW_N], B[CW_N * CW_N], P[CW_N * CW_N];
    static double H[CW_N * CW_N], Hc[CW_N * CW_N], Rf[CW_N * CW_N], wr[CW_N], wi[CW_N];
    static double lr[CW_N], li[CW_N], Qr[CW_N * CW_N], Qi[CW_N * CW_N], Yr[64], Yi[64];
    static double Fr[CW_N * CW_N], Fi[CW_N * CW_N], Tr[64], Ti[64], v[CW_N], w[2 * CW_N * CW_N + 6 * CW_N];
    int t, ok = 1, accepted = 0, per_r[FAST_MAX + 1] = {0}, m;
    for (t = 0; t < 240; ++t) {
        int n = 9 + t % 12, want = 1 + t % FAST_MAX, i, j, k, l, r, rank = -1, st, e;
        for (j = 0; j < n; ++j) for (i = 0; i < n; ++i) T[i + n * j] = i < j ? 0.3 * srand1() : 0;
        for (i = 0, e = 0; i < n;) {
            int unstable = e < want;
            double re = unstable ? 0.2 + 1.8 * urand() : -0.2 - 1.8 * urand();
            if (i + 1 < n && (!unstable || e + 2 <= want) && urand() < 0.4) {
                double b = 0.5 + urand(), c = 0.5 + urand();
                T[i + n * i] = T[i + 1 + n * (i + 1)] = re;
                T[i + n * (i + 1)] = b; T[i + 1 + n * i] = -c;
                i += 2; e += unstable ? 2 : 0;
            } else {
                T[i + n * i] = re; i += 1; e += unstable;
            }
        }
        rand_orth(n, Q);
        for (j = 0; j < n; ++j)
            for (i = 0; i < n; ++i) {
                double acc = 0;
                for (k = 0; k < n; ++k)
                    for (l = 0; l < n; ++l) acc += Q[i + n * k] * T[k + n * l] * Q[j + n * l];
                A[i + n * j] = acc;
            }
        m = n;
        for (i = 0; i < n * m; ++i) B[i] = srand1();
        st = care0(n, m, A, B, 1e-6, P, &rank);
        if (st != MG_OK || rank != want || !care0_solution_ok(n, A, B, m, P)) {
            printf("  fast path n=%d r=%d: status %d rank %d\n", n, want, st, rank); ok = 0; continue;
        }
        /* mg_care0's steps 1-2 by hand */
        memcpy(H, A, sizeof(double) * n * n);
        hessenberg(n, H, NULL, v, w, Rf);
        memcpy(Hc, H, sizeof(double) * n * n);
        if (hqr(n, H, wr, wi) != MG_OK) { ok = 0; continue; }
        for (r = 0, i = 0; i < n; ++i) if (wr[i] > 1e-6) { lr[r] = wr[i]; li[r] = wi[i]; ++r; }
        if (r != want) { ok = 0; continue; }
        if (left_subspace(n, m, A, B, Hc, Rf, lr, li, r, Qr, Qi, Yr, Yi, Fr, Fi, Tr, Ti, w)) {
            printf("  fast path refused n=%d r=%d\n", n, r); ok = 0; continue;
        }
        ++accepted; ++per_r[r];
        { /* P = Re(Q2 Y^-1 Q2^H) from the fast path's own Q2, Y, by a dense complex solve
             (Gauss-Jordan on [Y | Q2^H], r <= 8), against mg_care0's P */
            double Mr[64], Mi[64], err = 0, pmax = maxabs(P, n * n);
            static double Xr[8 * CW_N], Xi[8 * CW_N];
            int c, rr = r;
            for (i = 0; i < rr; ++i) {
                for (j = 0; j < rr; ++j) { Mr[i + 8 * j] = Yr[i + rr * j]; Mi[i + 8 * j] = Yi[i + rr * j]; }
            }
            for (i = 0; i < rr; ++i) for (j = 0; j < n; ++j) { Xr[i + 8 * j] = Qr[j + n * i]; Xi[i + 8 * j] = -Qi[j + n * i]; }
            for (c = 0; c < rr; ++c) { /* no pivoting: Y is Hermitian positive definite */
                double dr = Mr[c + 8 * c], di = Mi[c + 8 * c], d2 = dr * dr + di * di;
                for (i = 0; i < rr; ++i) {
                    double fr, fi;
                    if (i == c) continue;
                    fr = (Mr[i + 8 * c] * dr + Mi[i + 8 * c] * di) / d2;
                    fi = (Mi[i + 8 * c] * dr - Mr[i + 8 * c] * di) / d2;
                    for (j = 0; j < rr; ++j) {
                        double ar = Mr[c + 8 * j], ai = Mi[c + 8 * j];
                        Mr[i + 8 * j] -= fr * ar - fi * ai; Mi[i + 8 * j] -= fr * ai + fi * ar;
                    }
                    for (j = 0; j < n; ++j) {
                        double ar = Xr[c + 8 * j], ai = Xi[c + 8 * j];
                        Xr[i + 8 * j] -= fr * ar - fi * ai; Xi[i + 8 * j] -= fr * ai + fi * ar;
                    }
                }
            }
            for (c = 0; c < rr; ++c) { /* M is diagonal now: X row c / M_cc */
                double dr = Mr[c + 8 * c], di = Mi[c + 8 * c], d2 = dr * dr + di * di;
                for (j = 0; j < n; ++j) {
                    double ar = Xr[c + 8 * j], ai = Xi[c + 8 * j];
                    Xr[c + 8 * j] = (ar * dr + ai * di) / d2; Xi[c + 8 * j] = (ai * dr - ar * di) / d2;
                }
            }
            for (j = 0; j < n; ++j) /* P_ij = Re sum_k Q2[i, k] X[k, j] */
                for (i = 0; i < n; ++i) {
                    double acc = 0;
                    for (k = 0; k < rr; ++k) acc += Qr[i + n * k] * Xr[k + 8 * j] - Qi[i + n * k] * Xi[k + 8 * j];
                    err = fmax(err, fabs(acc - P[i + n * j]));
                }
            if (!(err <= 1e-9 * (1 + pmax))) { printf("  fast path P differs by %g (|P| %g)\n", err, pmax); ok = 0; }
        }
    }
    printf("  fast path accepted %d of 240, by r:", accepted);
    for (t = 1; t <= FAST_MAX; ++t) printf(" %d", per_r[t]);
    printf("\n");
    for (t = 5; t <= FAST_MAX; ++t) ok &= per_r[t] >= 20;
    check(ok && accepted == 240, "mg_care0: main path for r = 1..8, residual-checked, same P");
}

/* eigenvalues of Q T Q^T, T block upper triangular with known 1x1 and 2x2 blocks */
static void test_eigenvalues(void) {
    double A[NMAX * NMAX], T[NMAX * NMAX], Q[NMAX * NMAX];
    double wr[NMAX], wi[NMAX], work[NMAX * NMAX + NMAX], er[NMAX], ei[NMAX];
    int n, i, j, t, ok = 1;
    for (t = 0; t < 100; ++t) {
        int ne = 0;
        double err = 0, nA;
        n = 1 + t % 12;
        for (j = 0; j < n; ++j) for (i = 0; i < n; ++i) T[i + n * j] = i < j ? srand1() : 0;
        for (i = 0; i < n;) {
            double re = srand1();
            if (i + 1 < n && urand() < 0.5) { /* [[re, b], [-c, re]], b c > 0: re +- i sqrt(bc) */
                double b = 0.2 + urand(), c = 0.2 + urand();
                T[i + n * i] = T[i + 1 + n * (i + 1)] = re;
                T[i + n * (i + 1)] = b; T[i + 1 + n * i] = -c;
                er[ne] = re; ei[ne++] = sqrt(b * c); er[ne] = re; ei[ne++] = -sqrt(b * c);
                i += 2;
            } else {
                T[i + n * i] = re; er[ne] = re; ei[ne++] = 0; i += 1;
            }
        }
        rand_orth(n, Q);
        for (j = 0; j < n; ++j) /* A = Q T Q^T */
            for (i = 0; i < n; ++i) {
                double acc = 0;
                int k, l;
                for (k = 0; k < n; ++k)
                    for (l = 0; l < n; ++l) acc += Q[i + n * k] * T[k + n * l] * Q[j + n * l];
                A[i + n * j] = acc;
            }
        nA = fro(A, n * n);
        if (mg_eigenvalues(n, A, wr, wi, work, (size_t)(n * n + n)) != MG_OK) { ok = 0; continue; }
        for (i = 0; i < n; ++i) { /* each computed eigenvalue near a known one */
            double best = 1e300;
            for (j = 0; j < n; ++j) best = fmin(best, hypot(wr[i] - er[j], wi[i] - ei[j]));
            err = fmax(err, best);
        }
        /* well-separated random eigenvalues: perturbation ~ eps |A| times a condition
           number of a few; defective pairs are not generated */
        if (!(err <= 1e-9 * (1 + nA))) { printf("  n=%d eig err %g\n", n, err); ok = 0; }
    }
    check(ok, "mg_eigenvalues: 100 matrices Q T Q^T, known eigenvalues, n 1..12");
}

#else
/* ---------------------------------------------------------------- iteration bounds */

static void test_limits(void) {
    double A[36], B[36], V[36], w[6], U[36], s[6], W[36], Ai[36], work[3 * 36 + 6];
    double wr[8], wi[8], ew[72], H[64], P[100], Bm[100], Ab[100];
    int i, j, ok, c = -1, rank = -1, hit;
    for (j = 0; j < 6; ++j) for (i = j; i < 6; ++i) A[i + 6 * j] = A[j + 6 * i] = srand1();
    memcpy(B, A, sizeof A);
    fill(w, 6, SENT);
    ok = mg_sym_eig(6, B, w, V) == MG_E_ITERATION && all_equal(w, 6, SENT);
    for (i = 0; i < 36; ++i) B[i] = i % 7 == 0 ? i : 0; /* diagonal: converged at once */
    ok &= mg_sym_eig(6, B, w, V) == MG_OK && w[0] == 0 && w[5] == 35;
    check(ok, "limit: mg_sym_eig MG_E_ITERATION with w untouched; diagonal ok");
    fill(U, 36, SENT); fill(s, 6, SENT);
    ok = mg_svd(6, A, U, s, V, W) == MG_E_ITERATION && all_equal(U, 36, SENT) &&
         all_equal(s, 6, SENT);
    fill(Ai, 36, SENT);
    ok &= mg_clamped_inverse(6, A, 1e-3, Ai, &c, work) == MG_E_ITERATION &&
          all_equal(Ai, 36, SENT) && c == -1;
    for (i = 0; i < 36; ++i) B[i] = i % 7 == 0 ? i : 0; /* (mg_sym_eig destroyed B) */
    ok &= mg_svd(6, B, U, s, V, W) == MG_OK && s[0] == 35; /* orthogonal columns */
    check(ok, "limit: mg_svd, mg_clamped_inverse MG_E_ITERATION, outputs untouched");
    /* random 8 x 8; with 4 sweeps per deflation the double-shift QR gives up on most, on
       some after deflating a few eigenvalues (which the old code had already written) */
    for (hit = 0, j = 0; j < 50; ++j) {
        for (i = 0; i < 64; ++i) H[i] = srand1();
        fill(wr, 8, SENT); fill(wi, 8, SENT);
        i = mg_eigenvalues(8, H, wr, wi, ew, 72);
        if (i == MG_E_ITERATION) { ++hit; ok = all_equal(wr, 8, SENT) && all_equal(wi, 8, SENT); if (!ok) break; }
    }
    check(hit > 0 && ok, "limit: mg_eigenvalues MG_E_ITERATION, wr and wi untouched");
    /* mg_care0: hqr's bound on a random unstable 6 x 6, schur's on block-diagonal
       rotations 1 +- 2i (hqr needs no sweep for 2 x 2 blocks; r = 10 > 4: Schur path) */
    for (i = 0; i < 36; ++i) Bm[i] = i % 7 == 0;
    fill(P, 36, SENT); rank = -1;
    for (hit = 0, j = 0; j < 50 && !hit; ++j) {
        for (i = 0; i < 36; ++i) A[i] = srand1() + (i % 7 == 0);
        i = care0(6, 6, A, Bm, 1e-6, P, &rank);
        hit = i == MG_E_ITERATION;
    }
    ok = hit && all_equal(P, 36, SENT) && rank == -1;
    for (i = 0; i < 100; ++i) { Ab[i] = 0; Bm[i] = i % 11 == 0; }
    for (i = 0; i < 10; i += 2) {
        Ab[i + 10 * i] = Ab[i + 1 + 10 * (i + 1)] = 1;
        Ab[i + 10 * (i + 1)] = 2; Ab[i + 1 + 10 * i] = -2;
    }
    fill(P, 100, SENT);
    ok &= care0(10, 10, Ab, Bm, 1e-6, P, &rank) == MG_E_ITERATION && all_equal(P, 100, SENT) &&
          rank == -1;
    check(ok, "limit: mg_care0 MG_E_ITERATION (hqr, schur), P and rank untouched");
    check(strcmp(mg_status_str(MG_E_ITERATION), "iteration limit reached") == 0,
          "mg_status_str(MG_E_ITERATION)");
}
#endif

int main(void) {
    setvbuf(stdout, NULL, _IOLBF, BUFSIZ); /* every line out before a crash */
#if defined(MG_SYM_EIG_SWEEPS)
    test_limits();
#else
    test_sym_eig();
    test_svd();
    test_clamped_inverse();
    test_givens();
    test_care0();
    test_fast_path();
    test_eigenvalues();
#endif
    printf("%d passed, %d failed\n", npass, nfail);
    return nfail ? 1 : 0;
}
