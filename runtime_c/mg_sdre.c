/* mg_sdre.c - see mg_sdre.h. Complex numbers are kept as separate real and imaginary
 * arrays (no complex.h: strict C99 freestanding targets and no type punning of the
 * caller's double workspace). Matrices are column-major: X[i + n j]. */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_sdre.h"

#define EPS 2.220446049250313e-16

typedef struct { double r, i; } cx;

static cx cmul(cx a, cx b) { cx z; z.r = a.r * b.r - a.i * b.i; z.i = a.r * b.i + a.i * b.r; return z; }
static cx cconj(cx a) { a.i = -a.i; return a; }
static cx cadd(cx a, cx b) { a.r += b.r; a.i += b.i; return a; }
static cx csub(cx a, cx b) { a.r -= b.r; a.i -= b.i; return a; }
static cx cscale(cx a, double s) { a.r *= s; a.i *= s; return a; }
static double cabs_(cx a) { return hypot(a.r, a.i); }
static cx cdiv(cx a, cx b) {
    double d;
    cx z;
    if (fabs(b.r) >= fabs(b.i)) {
        double t = b.i / b.r; d = b.r + b.i * t;
        z.r = (a.r + a.i * t) / d; z.i = (a.i - a.r * t) / d;
    } else {
        double t = b.r / b.i; d = b.i + b.r * t;
        z.r = (a.r * t + a.i) / d; z.i = (a.i * t - a.r) / d;
    }
    return z;
}
static cx csqrt_(cx a) {
    double m = cabs_(a), re, im;
    cx z;
    if (m == 0) { z.r = z.i = 0; return z; }
    re = sqrt(0.5 * (m + fabs(a.r)));
    im = a.i / (2 * re);
    if (a.r >= 0) { z.r = re; z.i = im; }
    else { z.r = fabs(im); z.i = a.i >= 0 ? re : -re; }
    return z;
}

/* complex matrix in split storage */
typedef struct { double *re, *im; int n; } cm;
static cx get(const cm *M, int i, int j) { cx z; z.r = M->re[i + M->n * j]; z.i = M->im[i + M->n * j]; return z; }
static void set(cm *M, int i, int j, cx z) { M->re[i + M->n * j] = z.r; M->im[i + M->n * j] = z.i; }

/* Givens G = [[c, s], [-conj(s), c]] with G [f; g] = [r; 0] */
static void givens(cx f, cx g, double *c, cx *s) {
    double af = cabs_(f), ag = cabs_(g), nrm;
    if (ag == 0) { *c = 1; s->r = s->i = 0; return; }
    if (af == 0) { *c = 0; *s = cscale(cconj(g), 1 / ag); return; }
    nrm = hypot(af, ag);
    *c = af / nrm;
    *s = cscale(cmul(cscale(f, 1 / af), cconj(g)), 1 / nrm);
}

/* rows k, k+1 of M, columns j0..n-1:  [x; y] <- G [x; y] */
static void rot_rows(cm *M, int k, int j0, double c, cx s) {
    int j;
    for (j = j0; j < M->n; ++j) {
        cx x = get(M, k, j), y = get(M, k + 1, j);
        set(M, k, j, cadd(cscale(x, c), cmul(s, y)));
        set(M, k + 1, j, csub(cscale(y, c), cmul(cconj(s), x)));
    }
}

/* columns k, k+1 of M, rows 0..i1:  [x y] <- [x y] G^H */
static void rot_cols(cm *M, int k, int i1, double c, cx s) {
    int i;
    for (i = 0; i <= i1; ++i) {
        cx x = get(M, i, k), y = get(M, i, k + 1);
        set(M, i, k, cadd(cscale(x, c), cmul(cconj(s), y)));
        set(M, i, k + 1, csub(cscale(y, c), cmul(s, x)));
    }
}

/* Real Hessenberg reduction A = Q H Q^T (Householder), then the complex QR algorithm
 * with Wilkinson shifts: T = Z^H A Z upper triangular, Z unitary. */
static int schur(int n, const double *A, cm *T, cm *Z, double *v) {
    int i, j, k, hi, it = 0;
    double anorm = 0;
    for (i = 0; i < n * n; ++i) { T->re[i] = A[i]; T->im[i] = 0; Z->re[i] = 0; Z->im[i] = 0; }
    for (i = 0; i < n; ++i) Z->re[i + n * i] = 1;
    for (k = 0; k + 2 < n; ++k) { /* Householder on column k below the subdiagonal */
        double alpha = 0, vv, beta;
        for (i = k + 1; i < n; ++i) alpha += T->re[i + n * k] * T->re[i + n * k];
        alpha = sqrt(alpha);
        if (alpha == 0) continue;
        if (T->re[k + 1 + n * k] > 0) alpha = -alpha;
        for (i = 0; i < n; ++i) v[i] = i <= k ? 0 : T->re[i + n * k];
        v[k + 1] -= alpha;
        vv = 0;
        for (i = k + 1; i < n; ++i) vv += v[i] * v[i];
        if (vv == 0) continue;
        beta = 2 / vv;
        for (j = 0; j < n; ++j) { /* H <- (I - beta v v^T) H */
            double s = 0;
            for (i = k + 1; i < n; ++i) s += v[i] * T->re[i + n * j];
            s *= beta;
            for (i = k + 1; i < n; ++i) T->re[i + n * j] -= s * v[i];
        }
        for (i = 0; i < n; ++i) { /* H <- H (I - beta v v^T), Z likewise */
            double s = 0, t = 0;
            for (j = k + 1; j < n; ++j) { s += T->re[i + n * j] * v[j]; t += Z->re[i + n * j] * v[j]; }
            s *= beta; t *= beta;
            for (j = k + 1; j < n; ++j) { T->re[i + n * j] -= s * v[j]; Z->re[i + n * j] -= t * v[j]; }
        }
        for (i = k + 2; i < n; ++i) T->re[i + n * k] = 0;
    }
    for (i = 0; i < n * n; ++i) anorm = fmax(anorm, fabs(T->re[i]));
    if (!(anorm < 1e300)) return MG_E_NONFINITE;
    hi = n - 1;
    while (hi > 0) {
        int l;
        for (l = hi; l > 0; --l) {
            double s = cabs_(get(T, l, l)) + cabs_(get(T, l - 1, l - 1));
            if (s == 0) s = anorm;
            if (cabs_(get(T, l, l - 1)) <= EPS * s) { T->re[l + n * (l - 1)] = 0; T->im[l + n * (l - 1)] = 0; break; }
        }
        if (l == hi) { --hi; it = 0; continue; }
        if (++it > 60 * n) return MG_E_SINGULAR; /* no convergence */
        {
            cx a = get(T, hi - 1, hi - 1), b = get(T, hi - 1, hi), c = get(T, hi, hi - 1),
               d = get(T, hi, hi), mu, x, y;
            if (it % 11 == 10) { /* exceptional shift */
                mu = d; mu.r += 0.75 * cabs_(c);
            } else { /* Wilkinson: eigenvalue of the trailing 2x2 closer to d */
                cx h = cscale(csub(a, d), 0.5), disc = csqrt_(cadd(cmul(h, h), cmul(b, c)));
                cx m = cscale(cadd(a, d), 0.5), m1 = cadd(m, disc), m2 = csub(m, disc);
                mu = cabs_(csub(m1, d)) <= cabs_(csub(m2, d)) ? m1 : m2;
            }
            x = csub(get(T, l, l), mu);
            y = get(T, l + 1, l);
            for (k = l; k < hi; ++k) {
                double cs;
                cx sn;
                if (k > l) { x = get(T, k, k - 1); y = get(T, k + 1, k - 1); }
                givens(x, y, &cs, &sn);
                rot_rows(T, k, k > l ? k - 1 : l, cs, sn);
                rot_cols(T, k, k + 2 < hi ? k + 2 : hi, cs, sn);
                rot_cols(Z, k, n - 1, cs, sn);
                if (k > l) { T->re[k + 1 + n * (k - 1)] = 0; T->im[k + 1 + n * (k - 1)] = 0; }
            }
        }
    }
    for (j = 0; j < n; ++j) /* clean the strictly lower part */
        for (i = j + 1; i < n; ++i) { T->re[i + n * j] = 0; T->im[i + n * j] = 0; }
    for (i = 0; i < n * n; ++i)
        if (!(fabs(T->re[i]) < 1e300 && fabs(T->im[i]) < 1e300)) return MG_E_NONFINITE;
    return MG_OK;
}

/* swap the adjacent diagonal entries k, k+1 of the triangular T (LAPACK ztrexc) */
static void swap_diag(cm *T, cm *Z, int k) {
    int n = T->n;
    cx t11 = get(T, k, k), t22 = get(T, k + 1, k + 1), sn;
    double cs;
    givens(get(T, k, k + 1), csub(t22, t11), &cs, &sn);
    if (k + 2 < n) rot_rows(T, k, k + 2, cs, sn);
    if (k > 0) rot_cols(T, k, k - 1, cs, sn);
    set(T, k, k, t22);
    set(T, k + 1, k + 1, t11);
    rot_cols(Z, k, n - 1, cs, sn);
}

size_t mg_care0_work_size(int n, int m) {
    size_t N = (size_t)n, M = (size_t)m;
    return 10 * N * N + N + 2 * N * M;
}

int mg_eigenvalues(int n, const double *A, double *wr, double *wi, double *work,
                   size_t n_work) {
    cm T, Z;
    int i, st;
    if (n <= 0 || !A || !wr || !wi || !work) return MG_E_ARG;
    if (n_work < mg_care0_work_size(n, 1)) return MG_E_WORKSPACE;
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    T.n = Z.n = n;
    T.re = work; T.im = work + n * n; Z.re = work + 2 * n * n; Z.im = work + 3 * n * n;
    if ((st = schur(n, A, &T, &Z, work + 4 * n * n))) return st;
    for (i = 0; i < n; ++i) { wr[i] = T.re[i + n * i]; wi[i] = T.im[i + n * i]; }
    return MG_OK;
}

int mg_care0(int n, int m, const double *A, const double *B, double delta, double *P,
             int *rank, double *work, size_t n_work) {
    cm T, Z;
    double *v, *Fr, *Fi, *Yr, *Yi, *Lr, *Li, *Wr, *Wi, ymax = 0;
    int i, j, k, r, s, st, changed;
    if (n <= 0 || m <= 0 || !A || !B || !P || !work) return MG_E_ARG;
    if (n_work < mg_care0_work_size(n, m)) return MG_E_WORKSPACE;
    if (!mg_all_finite(A, n * n) || !mg_all_finite(B, n * m) || !mg_all_finite(&delta, 1))
        return MG_E_NONFINITE;
    T.n = Z.n = n;
    T.re = work; T.im = work + n * n; Z.re = work + 2 * n * n; Z.im = work + 3 * n * n;
    v = work + 4 * n * n;
    Fr = v + n; Fi = Fr + n * m;
    Yr = Fi + n * m; Yi = Yr + n * n; Lr = Yi + n * n; Li = Lr + n * n;
    Wr = Li + n * n; Wi = Wr + n * n;
    if ((st = schur(n, A, &T, &Z, v))) return st;
    /* order: stable (Re <= delta) first, by adjacent swaps (bubble) */
    do {
        changed = 0;
        for (k = 0; k + 1 < n; ++k)
            if (T.re[k + n * k] > delta && T.re[(k + 1) * (n + 1)] <= delta) {
                swap_diag(&T, &Z, k);
                changed = 1;
            }
    } while (changed);
    for (r = 0, i = 0; i < n; ++i) r += T.re[i * (n + 1)] > delta;
    if (rank) *rank = r;
    if (r == 0) { for (i = 0; i < n * n; ++i) P[i] = 0; return MG_OK; }
    s = n - r; /* Z2 = columns s..n-1, T22 = T[s.., s..] */
    /* F = Z2^H B (r x m) */
    for (j = 0; j < m; ++j)
        for (i = 0; i < r; ++i) {
            double fr = 0, fi = 0;
            for (k = 0; k < n; ++k) {
                double b = B[k + n * j];
                fr += Z.re[k + n * (s + i)] * b;
                fi -= Z.im[k + n * (s + i)] * b;
            }
            Fr[i + r * j] = fr; Fi[i + r * j] = fi;
        }
    /* Y: T22 Y + Y T22^H = F F^H, back substitution (i, j from the bottom right) */
    for (j = r - 1; j >= 0; --j)
        for (i = r - 1; i >= 0; --i) {
            cx rhs, den, y;
            rhs.r = rhs.i = 0;
            for (k = 0; k < m; ++k) { /* (F F^H)_ij */
                cx a, b;
                a.r = Fr[i + r * k]; a.i = Fi[i + r * k];
                b.r = Fr[j + r * k]; b.i = -Fi[j + r * k];
                rhs = cadd(rhs, cmul(a, b));
            }
            for (k = i + 1; k < r; ++k) {
                cx t = get(&T, s + i, s + k), yk;
                yk.r = Yr[k + r * j]; yk.i = Yi[k + r * j];
                rhs = csub(rhs, cmul(t, yk));
            }
            for (k = j + 1; k < r; ++k) {
                cx t = cconj(get(&T, s + j, s + k)), yk;
                yk.r = Yr[i + r * k]; yk.i = Yi[i + r * k];
                rhs = csub(rhs, cmul(yk, t));
            }
            den = cadd(get(&T, s + i, s + i), cconj(get(&T, s + j, s + j)));
            y = cdiv(rhs, den);
            Yr[i + r * j] = y.r; Yi[i + r * j] = y.i;
        }
    /* Hermitian part, then Cholesky Y = L L^H; a tiny pivot = an uncontrollable mode */
    for (j = 0; j < r; ++j)
        for (i = 0; i <= j; ++i) {
            double ar = 0.5 * (Yr[i + r * j] + Yr[j + r * i]), ai = 0.5 * (Yi[i + r * j] - Yi[j + r * i]);
            Yr[i + r * j] = ar; Yi[i + r * j] = ai; Yr[j + r * i] = ar; Yi[j + r * i] = -ai;
        }
    for (i = 0; i < r; ++i) ymax = fmax(ymax, Yr[i + r * i]);
    if (!(ymax > 0)) return MG_E_SINGULAR;
    for (j = 0; j < r; ++j) {
        double d = Yr[j + r * j];
        for (k = 0; k < j; ++k) d -= Lr[j + r * k] * Lr[j + r * k] + Li[j + r * k] * Li[j + r * k];
        if (!(d > 1e-13 * ymax)) return MG_E_SINGULAR;
        d = sqrt(d);
        Lr[j + r * j] = d; Li[j + r * j] = 0;
        for (i = j + 1; i < r; ++i) {
            cx acc;
            acc.r = Yr[i + r * j]; acc.i = Yi[i + r * j];
            for (k = 0; k < j; ++k) {
                cx a, b;
                a.r = Lr[i + r * k]; a.i = Li[i + r * k];
                b.r = Lr[j + r * k]; b.i = -Li[j + r * k];
                acc = csub(acc, cmul(a, b));
            }
            Lr[i + r * j] = acc.r / d; Li[i + r * j] = acc.i / d;
        }
    }
    /* W = Z2 L^-H (n x r): row by row, W_i L^H = Z2_i (L^H upper triangular) */
    for (i = 0; i < n; ++i)
        for (j = 0; j < r; ++j) {
            cx acc;
            acc.r = Z.re[i + n * (s + j)]; acc.i = Z.im[i + n * (s + j)];
            for (k = 0; k < j; ++k) { /* (L^H)_kj = conj(L_jk) */
                cx w, l;
                w.r = Wr[i + n * k]; w.i = Wi[i + n * k];
                l.r = Lr[j + r * k]; l.i = -Li[j + r * k];
                acc = csub(acc, cmul(w, l));
            }
            Wr[i + n * j] = acc.r / Lr[j + r * j]; Wi[i + n * j] = acc.i / Lr[j + r * j];
        }
    /* P = Re(W W^H) into scratch (Y is free now), symmetric positive semi-definite by
       construction; copied out only if finite, so P is unchanged on error */
    for (j = 0; j < n; ++j)
        for (i = j; i < n; ++i) {
            double acc = 0;
            for (k = 0; k < r; ++k)
                acc += Wr[i + n * k] * Wr[j + n * k] + Wi[i + n * k] * Wi[j + n * k];
            Yr[i + n * j] = Yr[j + n * i] = acc;
        }
    if (!mg_all_finite(Yr, n * n)) return MG_E_DIVERGED;
    memcpy(P, Yr, sizeof(double) * n * n);
    return MG_OK;
}
