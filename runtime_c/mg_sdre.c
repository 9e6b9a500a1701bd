/* mg_sdre.c - the Q = 0 Riccati solve of mg_sdre.h (docs/theory.md sections 4.1, 4.3):
 * P = Re(Z2 Y^-1 Z2^H), Z2 an orthonormal basis of the left eigenvectors of the r
 * eigenvalues of A with Re > delta, T22 Y + Y T22^H = Z2^H B B^T Z2, T22 = Z2^H A Z2.
 *
 * 1. Eigenvalues, always (hessenberg + hqr): Householder reduction to Hessenberg form
 *    (about 10/3 n^3 flops, column-oriented loops), then EISPACK's Francis double-shift QR in real arithmetic,
 *    eigenvalues only (O(n^2) per sweep, typically a few sweeps per eigenvalue).
 *    Exceptional shifts at sweeps 10 and 20; at most 60 sweeps per eigenvalue (or
 *    2 x 2 block), beyond that MG_E_ITERATION. r = 0: P = 0, done.
 * 2. Main path, r <= FAST_MAX = 8 (left_subspace): the reflectors of the Hessenberg
 *    reduction are kept, so for each unstable lambda inverse iteration runs on the
 *    Hessenberg form: an O(n^2) LU of H - conj(lambda) I (pivoting between rows k, k+1)
 *    and exactly 3 transposed solves from a fixed start, no convergence test: the shift
 *    is an eigenvalue accurate to rounding, so each solve multiplies the wanted component
 *    by about gap / (eps |A|) against the others (gap: distance to the nearest other
 *    eigenvalue). A zero pivot (the shifted matrix is singular by design) is replaced by
 *    eps n max|A|. The vector is mapped back by the reflectors (O(n^2)); the second of a
 *    conjugate pair is the conjugate of the first. Checks, each sending the call to the
 *    fallback: the residual |A^T y - conj(lambda) y| <= 1e-9 n max|A| (with A itself);
 *    Gram-Schmidt (each projection done twice) keeping > 1e-6 of a vector's norm (else
 *    nearly dependent eigenvectors: a defective or tightly clustered unstable eigenvalue);
 *    T22 = Z2^H A Z2 lower triangular to 1e-8 (exact for this basis); Y finite. Y by
 *    forward substitution on the lower triangular T22, O(r^3).
 * 3. Fallback, r > 8 or refused (schur, swap_diag): complex Schur form A = Z T Z^H by the
 *    implicit single-shift complex QR on the Hessenberg matrix (Wilkinson shift,
 *    exceptional shift every 11th iteration, at most 60 n iterations per deflated
 *    eigenvalue, beyond that MG_E_ITERATION), Schur vectors accumulated, O(n^3) complex.
 *    Reordered stable-first by a bubble sort of adjacent Givens swaps (LAPACK ztrexc,
 *    O(n) each, at most r (n - r) swaps: a swap exchanges two diagonal entries exactly).
 *    r is recounted on the Schur diagonal (0 there: P = 0, rank 0, MG_OK).
 *    Z2 = the last r Schur vectors; Y by back substitution on the triangular T22.
 * 4. Common end (mg_care0): Hermitian part of Y, Cholesky Y = L L^H with a pivot test at
 *    1e-13 max(max Y_ii, max|B|^2 / max|A|) (below: an unstable mode B cannot reach,
 *    MG_E_SINGULAR), W = Z2 L^-H,
 *    P = Re(W W^H), symmetric positive semi-definite of rank r by construction, copied to
 *    the caller only if finite (else MG_E_DIVERGED).
 * Every loop is bounded: the two QR counts above, the reordering by construction
 * (r (n - r) swaps), fixed counts elsewhere. No allocation; all arrays are carved from
 * the caller's workspace (layout in mg_care0).
 *
 * Complex numbers are kept as separate real and imaginary arrays (no complex.h: strict
 * C99 freestanding targets and no type punning of the caller's double workspace).
 * Matrices are column-major: X[i + n j]. */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_sdre.h"

#define EPS MG_EPS

/* the QR iteration bounds of the opening comment, overridable at compile time so that
   tests can reach them: hqr's sweeps per deflation, schur's iterations per deflation
   and per unit of n (60 n) */
#ifndef MG_HQR_SWEEPS
#define MG_HQR_SWEEPS 60
#endif
#ifndef MG_SCHUR_SWEEPS
#define MG_SCHUR_SWEEPS 60
#endif
/* passes of the stable-first reordering, in units of n + 1 (r + 1 <= n + 1 suffice) */
#ifndef MG_SCHUR_ORDER_PASSES
#define MG_SCHUR_ORDER_PASSES 1
#endif

typedef struct { mg_real r, i; } cx;

static cx cmul(cx a, cx b) { cx z; z.r = a.r * b.r - a.i * b.i; z.i = a.r * b.i + a.i * b.r; return z; }
static cx cconj(cx a) { a.i = -a.i; return a; }
static cx cadd(cx a, cx b) { a.r += b.r; a.i += b.i; return a; }
static cx csub(cx a, cx b) { a.r -= b.r; a.i -= b.i; return a; }
static cx cscale(cx a, mg_real s) { a.r *= s; a.i *= s; return a; }
/* |a|, scaled by the larger part so that neither square can overflow (above ~1e154) or
   underflow (below ~1e-154); inputs are finite */
static mg_real cabs_(cx a) {
    mg_real m = mg_fmax(mg_fabs(a.r), mg_fabs(a.i)), x, y;
    if (m == 0) return 0;
    x = a.r / m; y = a.i / m;
    return m * mg_sqrt(x * x + y * y);
}
/* |re| + |im| (LAPACK's CABS1): within sqrt(2) of |a|, no sqrt; for the deflation tests */
static mg_real cabs1(cx a) { return mg_fabs(a.r) + mg_fabs(a.i); }
/* a / b by Smith's algorithm: scale by the larger of |b.r|, |b.i| first and never form
   |b|^2, which could overflow or underflow where the quotient does not */
static cx cdiv(cx a, cx b) {
    mg_real d;
    cx z;
    if (mg_fabs(b.r) >= mg_fabs(b.i)) {
        mg_real t = b.i / b.r; d = b.r + b.i * t;
        z.r = (a.r + a.i * t) / d; z.i = (a.i - a.r * t) / d;
    } else {
        mg_real t = b.r / b.i; d = b.i + b.r * t;
        z.r = (a.r * t + a.i) / d; z.i = (a.i * t - a.r) / d;
    }
    return z;
}
/* principal square root (Re >= 0): the larger part from sqrt((|a| + |Re a|) / 2), the
   other as Im a / (2 larger), avoiding the cancellation of |a| - |Re a| */
static cx csqrt_(cx a) {
    mg_real m = cabs_(a), re, im;
    cx z;
    if (m == 0) { z.r = z.i = 0; return z; }
    re = mg_sqrt(MG_R(0.5) * (m + mg_fabs(a.r)));
    im = a.i / (2 * re);
    if (a.r >= 0) { z.r = re; z.i = im; }
    else { z.r = mg_fabs(im); z.i = a.i >= 0 ? re : -re; }
    return z;
}

/* complex matrix in split storage */
typedef struct { mg_real *re, *im; int n; } cm;
static cx get(const cm *M, int i, int j) { cx z; z.r = M->re[i + M->n * j]; z.i = M->im[i + M->n * j]; return z; }
static void set(cm *M, int i, int j, cx z) { M->re[i + M->n * j] = z.r; M->im[i + M->n * j] = z.i; }

/* Givens G = [[c, s], [-conj(s), c]] with G [f; g] = [r; 0]: c = |f| / nrm real,
   s = (f / |f|) conj(g) / nrm, r = (f / |f|) nrm (the LAPACK zlartg convention).
   Everything is formed from f and g scaled by the largest of their parts (as LAPACK's
   dlartg scales by max(|f|, |g|)), and f / |f| from f scaled by its own largest part:
   no square overflows (the plain ones do above ~1e154) or underflows (below ~1e-154),
   and subnormal f, g keep full relative accuracy in c and s */
static void givens(cx f, cx g, mg_real *c, cx *s) {
    mg_real mf = mg_fmax(mg_fabs(f.r), mg_fabs(f.i)), mg = mg_fmax(mg_fabs(g.r), mg_fabs(g.i)), mx, af, ag, a, nrm;
    cx u, v, fs, gs;
    if (mg == 0) { *c = 1; s->r = s->i = 0; return; }
    if (mf == 0) { /* c = 0, s = conj(g) / |g| */
        gs.r = g.r / mg; gs.i = g.i / mg; ag = cabs_(gs);
        *c = 0; s->r = gs.r / ag; s->i = -gs.i / ag;
        return;
    }
    mx = mg_fmax(mf, mg);
    fs.r = f.r / mx; fs.i = f.i / mx; gs.r = g.r / mx; gs.i = g.i / mx; /* parts <= 1 */
    af = cabs_(fs); ag = cabs_(gs);
    nrm = mg_sqrt(af * af + ag * ag); /* in [1, 2]: the largest part is 1 */
    *c = af / nrm;
    u.r = f.r / mf; u.i = f.i / mf; a = cabs_(u); /* f / |f| from f's own scale */
    u.r /= a; u.i /= a;
    v.r = gs.r / nrm; v.i = -gs.i / nrm;          /* conj(g) / nrm, modulus <= 1 */
    *s = cmul(u, v);
}

/* rows k, k+1 of M, columns j0..j1:  [x; y] <- G [x; y] */
static void rot_rows(cm *M, int k, int j0, int j1, mg_real c, cx s) {
    int j, n = M->n;
    mg_real *re = M->re, *im = M->im;
    for (j = j0; j <= j1; ++j) {
        mg_real *xr = re + k + n * j, *xi = im + k + n * j;
        mg_real ar = xr[0], ai = xi[0], br = xr[1], bi = xi[1];
        xr[0] = c * ar + (s.r * br - s.i * bi);
        xi[0] = c * ai + (s.r * bi + s.i * br);
        xr[1] = c * br - (s.r * ar + s.i * ai);   /* - conj(s) x */
        xi[1] = c * bi - (s.r * ai - s.i * ar);
    }
}

/* columns k, k+1 of M, rows i0..i1:  [x y] <- [x y] G^H */
static void rot_cols(cm *M, int k, int i0, int i1, mg_real c, cx s) {
    int i, n = M->n;
    mg_real *xr = M->re + n * k, *xi = M->im + n * k, *yr = xr + n, *yi = xi + n;
    for (i = i0; i <= i1; ++i) {
        mg_real ar = xr[i], ai = xi[i], br = yr[i], bi = yi[i];
        xr[i] = c * ar + (s.r * br + s.i * bi);   /* + conj(s) y */
        xi[i] = c * ai + (s.r * bi - s.i * br);
        yr[i] = c * br - (s.r * ar - s.i * ai);   /* - s x */
        yi[i] = c * bi - (s.r * ai + s.i * ar);
    }
}

/* Householder reduction of the real n x n H (in place) to upper Hessenberg form; the
 * orthogonal transformation is accumulated into Z (if not NULL, initialised by the caller).
 * v: n doubles of scratch. w: NULL, or n (2 n with Z) doubles of scratch for the
 * column-oriented right update below. R: NULL, or an n x n array receiving the
 * reflectors (column k: v_k in rows k+1..n-1, beta_k on the diagonal, 0 for a skipped
 * one), so that A = Q H Q^T with Q = Q_0 Q_1 ... Q_{n-3}, Q_k = I - beta_k v_k v_k^T
 * (apply_q, apply_qt). About 10/3 n^3 flops (+ 4/3 n^3 with Z); no iteration.
 * The right update H <- H (I - beta v v^T) needs, per row i, s_i = sum_j H_ij v_j
 * (j ascending). With w the sums are accumulated column by column into w (contiguous,
 * vectorisable loops); each s_i receives exactly the same products in the same order as
 * the row-by-row loop used without w, so the result is bit for bit the same either way. */
static void hessenberg(int n, mg_real *H, mg_real *Z, mg_real *v, mg_real *w, mg_real *R) {
    int i, j, k;
    if (R) for (i = 0; i < n * n; ++i) R[i] = 0;
    for (k = 0; k + 2 < n; ++k) { /* reflector k zeroes column k below row k + 1 */
        mg_real alpha = 0, vv, beta;
        for (i = k + 1; i < n; ++i) alpha += H[i + n * k] * H[i + n * k];
        alpha = mg_sqrt(alpha);
        if (alpha == 0) continue; /* column already reduced */
        /* sign opposite to H[k+1, k], so v[k+1] = H[k+1, k] - alpha does not cancel */
        if (H[k + 1 + n * k] > 0) alpha = -alpha;
        for (i = 0; i < n; ++i) v[i] = i <= k ? 0 : H[i + n * k];
        v[k + 1] -= alpha;
        vv = 0;
        for (i = k + 1; i < n; ++i) vv += v[i] * v[i];
        if (vv == 0) continue; /* guard only: |v[k+1]| >= |alpha| > 0 barring underflow */
        beta = 2 / vv;
        if (R) { for (i = k + 1; i < n; ++i) R[i + n * k] = v[i]; R[k + n * k] = beta; }
        /* H <- (I - beta v v^T) H; columns j < k have exact zeros in rows > k and are
           unchanged (s = +0 there, and +0 - (+-0) = +0), so they are skipped. Four columns
           at a time: four independent sums (each still over i ascending, so bit for bit
           the one-column result) instead of one chain of dependent additions */
        for (j = k; j + 3 < n; j += 4) {
            mg_real s0 = 0, s1 = 0, s2 = 0, s3 = 0;
            mg_real *h0 = H + n * j, *h1 = h0 + n, *h2 = h1 + n, *h3 = h2 + n;
            for (i = k + 1; i < n; ++i) {
                mg_real vi = v[i];
                s0 += vi * h0[i]; s1 += vi * h1[i]; s2 += vi * h2[i]; s3 += vi * h3[i];
            }
            s0 *= beta; s1 *= beta; s2 *= beta; s3 *= beta;
            for (i = k + 1; i < n; ++i) {
                mg_real vi = v[i];
                h0[i] -= s0 * vi; h1[i] -= s1 * vi; h2[i] -= s2 * vi; h3[i] -= s3 * vi;
            }
        }
        for (; j < n; ++j) {
            mg_real s = 0;
            for (i = k + 1; i < n; ++i) s += v[i] * H[i + n * j];
            s *= beta;
            for (i = k + 1; i < n; ++i) H[i + n * j] -= s * v[i];
        }
        if (w) { /* H <- H (I - beta v v^T), Z likewise: column-oriented */
            mg_real *t = w + n;
            for (i = 0; i < n; ++i) w[i] = 0;
            if (Z) for (i = 0; i < n; ++i) t[i] = 0;
            for (j = k + 1; j < n; ++j) {
                mg_real vj = v[j];
                const mg_real *hj = H + n * j;
                for (i = 0; i < n; ++i) w[i] += hj[i] * vj;
                if (Z) { const mg_real *zj = Z + n * j; for (i = 0; i < n; ++i) t[i] += zj[i] * vj; }
            }
            for (i = 0; i < n; ++i) w[i] *= beta;
            if (Z) for (i = 0; i < n; ++i) t[i] *= beta;
            for (j = k + 1; j < n; ++j) {
                mg_real vj = v[j], *hj = H + n * j;
                for (i = 0; i < n; ++i) hj[i] -= w[i] * vj;
                if (Z) { mg_real *zj = Z + n * j; for (i = 0; i < n; ++i) zj[i] -= t[i] * vj; }
            }
        } else {
            for (i = 0; i < n; ++i) { /* the same, row by row (no scratch) */
                mg_real s = 0, t = 0;
                for (j = k + 1; j < n; ++j) s += H[i + n * j] * v[j];
                s *= beta;
                for (j = k + 1; j < n; ++j) H[i + n * j] -= s * v[j];
                if (!Z) continue;
                for (j = k + 1; j < n; ++j) t += Z[i + n * j] * v[j];
                t *= beta;
                for (j = k + 1; j < n; ++j) Z[i + n * j] -= t * v[j];
            }
        }
        for (i = k + 2; i < n; ++i) H[i + n * k] = 0; /* exact zeros, not rounding residue */
    }
}

/* Eigenvalues of the real upper Hessenberg n x n matrix a (destroyed) by the Francis
 * double-shift QR algorithm (EISPACK hqr), real arithmetic: the cheap first pass of
 * mg_care0. 1-based indices through the macro, as in the classic formulation.
 * The active window is rows/columns l..nn; a sweep chases a 3 x 3 Householder bulge down
 * it, the two shifts being the eigenvalues of its trailing 2 x 2 block (never formed:
 * only the first column of (H - s1 I)(H - s2 I), p q r below). Deflation when a
 * subdiagonal entry is below EPS times its two diagonal neighbours. Bound: `its` counts
 * the sweeps since the last deflation; 60 sweeps without one gives MG_E_ITERATION (wr, wi
 * then hold the eigenvalues deflated so far, at indices >= nn).
 * Only rows and columns 1..nn are ever accessed, so once nn < n the last column of a is
 * dead, and the entries of it that a deflation at nn would overwrite (rows nn - 1, nn of
 * column n) have been read by then: mg_eigenvalues passes wi = that column. */
#define AH(i, j) a[((i) - 1) + n * ((j) - 1)]
static int hqr(int n, mg_real *a, mg_real *wr, mg_real *wi) {
    int nn, m, l, k, j, its, i, mmin;
    mg_real z = 0, y, x, w, v, u, t, s, r = 0, q = 0, p = 0, anorm = 0;
    for (i = 1; i <= n; ++i) /* sum of |entries| of the Hessenberg part: scale if s == 0 */
        for (j = (i > 1 ? i - 1 : 1); j <= n; ++j) anorm += mg_fabs(AH(i, j));
    nn = n;
    t = MG_R(0.0); /* sum of the exceptional shifts subtracted from the diagonal so far */
    while (nn >= 1) {
        its = 0; /* reset after each deflation: the bound is per eigenvalue (or pair) */
        do {
            /* l = start of the unreduced block ending at nn (l == 1: none split off) */
            for (l = nn; l >= 2; --l) {
                s = mg_fabs(AH(l - 1, l - 1)) + mg_fabs(AH(l, l));
                if (s == MG_R(0.0)) s = anorm;
                if (mg_fabs(AH(l, l - 1)) <= EPS * s) { AH(l, l - 1) = MG_R(0.0); break; }
            }
            x = AH(nn, nn);
            if (l == nn) { /* a 1 x 1 block deflates: one real eigenvalue */
                wr[nn - 1] = x + t; wi[nn - 1] = MG_R(0.0); --nn;
            } else {
                y = AH(nn - 1, nn - 1);
                w = AH(nn, nn - 1) * AH(nn - 1, nn);
                if (l == nn - 1) {
                    /* a 2 x 2 block deflates: its eigenvalues x + p +- sqrt(p^2 + w),
                       real when q = p^2 + w >= 0, else a conjugate pair */
                    p = MG_R(0.5) * (y - x);
                    q = p * p + w;
                    z = mg_sqrt(mg_fabs(q));
                    x += t;
                    if (q >= MG_R(0.0)) {
                        /* the root farther from x, x + p + sign(p) sqrt(q), without
                           cancellation; the other from the product of the offsets, -w */
                        z = p + (p >= 0 ? z : -z);
                        wr[nn - 2] = wr[nn - 1] = x + z;
                        if (z != MG_R(0.0)) wr[nn - 1] = x - w / z;
                        wi[nn - 2] = wi[nn - 1] = MG_R(0.0);
                    } else {
                        wr[nn - 2] = wr[nn - 1] = x + p;
                        wi[nn - 2] = -z; wi[nn - 1] = z;
                    }
                    nn -= 2;
                } else {
                    if (its == MG_HQR_SWEEPS) return MG_E_ITERATION; /* no deflation */
                    /* exceptional shift (EISPACK's ad hoc values) to break a cycle of
                       the standard shifts; the diagonal is shifted by x, kept in t */
                    if (its == 10 || its == 20) {
                        t += x;
                        for (i = 1; i <= nn; ++i) AH(i, i) -= x;
                        s = mg_fabs(AH(nn, nn - 1)) + mg_fabs(AH(nn - 1, nn - 2));
                        y = x = MG_R(0.75) * s;
                        w = -MG_R(0.4375) * s * s;
                    }
                    ++its;
                    /* start the bulge at the largest m >= l where the fill it would make,
                       |H(m, m-1)| (|q| + |r|), is negligible against the diagonal (EPS):
                       a shorter chase; else at l */
                    for (m = nn - 2; m >= l; --m) {
                        z = AH(m, m);
                        r = x - z;
                        s = y - z;
                        p = (r * s - w) / AH(m + 1, m) + AH(m, m + 1);
                        q = AH(m + 1, m + 1) - z - r - s;
                        r = AH(m + 2, m + 1);
                        s = mg_fabs(p) + mg_fabs(q) + mg_fabs(r); /* scale (p, q, r) against overflow */
                        p /= s; q /= s; r /= s;
                        if (m == l) break;
                        u = mg_fabs(AH(m, m - 1)) * (mg_fabs(q) + mg_fabs(r));
                        v = mg_fabs(p) * (mg_fabs(AH(m - 1, m - 1)) + mg_fabs(z) + mg_fabs(AH(m + 1, m + 1)));
                        if (u <= EPS * v) break;
                    }
                    /* entries below the subdiagonal are never zeroed during a chase; clear
                       what the last sweep left there, as the new bulge builds on zeros */
                    for (i = m + 2; i <= nn; ++i) {
                        AH(i, i - 2) = MG_R(0.0);
                        if (i != m + 2) AH(i, i - 3) = MG_R(0.0);
                    }
                    /* chase: reflector k acts on rows/columns k..k+2 (k..k+1 at the end) */
                    for (k = m; k <= nn - 1; ++k) {
                        if (k != m) { /* the bulge column left by reflector k - 1 */
                            p = AH(k, k - 1);
                            q = AH(k + 1, k - 1);
                            r = MG_R(0.0);
                            if (k != nn - 1) r = AH(k + 2, k - 1);
                            if ((x = mg_fabs(p) + mg_fabs(q) + mg_fabs(r)) != MG_R(0.0)) { p /= x; q /= x; r /= x; }
                        }
                        s = mg_sqrt(p * p + q * q + r * r);
                        if (p < 0) s = -s;
                        if (s != MG_R(0.0)) {
                            if (k == m) {
                                if (l != m) AH(k, k - 1) = -AH(k, k - 1);
                            } else {
                                AH(k, k - 1) = -s * x;
                            }
                            /* reflector I - u w^T, u = (1, q, r), w = (x, y, z): both
                               multiples of the Householder vector (p + s, q, r) */
                            p += s;
                            x = p / s; y = q / s; z = r / s;
                            q /= p; r /= p;
                            for (j = k; j <= nn; ++j) { /* rows k..k+2 (window columns) */
                                p = AH(k, j) + q * AH(k + 1, j);
                                if (k != nn - 1) { p += r * AH(k + 2, j); AH(k + 2, j) -= p * z; }
                                AH(k + 1, j) -= p * y;
                                AH(k, j) -= p * x;
                            }
                            /* columns k..k+2; below row k + 3 they are zero (Hessenberg +
                               bulge), so rows l..min(nn, k + 3) suffice */
                            mmin = nn < k + 3 ? nn : k + 3;
                            for (i = l; i <= mmin; ++i) {
                                p = x * AH(i, k) + y * AH(i, k + 1);
                                if (k != nn - 1) { p += z * AH(i, k + 2); AH(i, k + 2) -= p * r; }
                                AH(i, k + 1) -= p * q;
                                AH(i, k) -= p;
                            }
                        }
                    }
                }
            }
        } while (nn >= 1 && l < nn - 1); /* leave after a deflation: resets its */
    }
    return MG_OK;
}
#undef AH

/* Real Hessenberg reduction A = Q H Q^T (Householder), then the complex QR algorithm
 * with Wilkinson shifts: T = Z^H A Z upper triangular, Z unitary. With Z == NULL only
 * the eigenvalues are wanted (diag T): rotations then touch the active window only (no
 * caller does so today; mg_care0 and mg_eigenvalues get eigenvalues from hqr).
 * Implicit single shift: the first rotation comes from the first column of T - mu I in
 * the window l..hi, the next ones chase the bulge at (k + 1, k - 1) to the bottom.
 * Bound: `it` counts the iterations since the last deflation at hi; more than 60 n
 * gives MG_E_ITERATION. */
static int schur(int n, const mg_real *A, cm *T, cm *Z, mg_real *v, mg_real *w) {
    int want = Z != NULL;
    int i, j, k, hi, it = 0;
    mg_real anorm = 0;
    for (i = 0; i < n * n; ++i) { T->re[i] = A[i]; T->im[i] = 0; }
    if (want) {
        for (i = 0; i < n * n; ++i) { Z->re[i] = 0; Z->im[i] = 0; }
        for (i = 0; i < n; ++i) Z->re[i + n * i] = 1;
    }
    hessenberg(n, T->re, want ? Z->re : NULL, v, w, NULL); /* A is real: so are H and Q */
    for (i = 0; i < n * n; ++i) anorm = mg_fmax(anorm, mg_fabs(T->re[i]));
    if (!(anorm < MG_RDF(1e300, 1e30))) return MG_E_NONFINITE; /* overflowed in the reduction */
    hi = n - 1;
    while (hi > 0) { /* T[hi+1.., hi+1..] is triangular already */
        int l;
        for (l = hi; l > 0; --l) { /* l = top of the unreduced window ending at hi */
            mg_real s = cabs1(get(T, l, l)) + cabs1(get(T, l - 1, l - 1));
            if (s == 0) s = anorm;
            if (cabs1(get(T, l, l - 1)) <= EPS * s) { T->re[l + n * (l - 1)] = 0; T->im[l + n * (l - 1)] = 0; break; }
        }
        if (l == hi) { --hi; it = 0; continue; } /* T[hi, hi] converged: deflate */
        if (++it > MG_SCHUR_SWEEPS * n) return MG_E_ITERATION; /* no convergence */
        {
            cx a = get(T, hi - 1, hi - 1), b = get(T, hi - 1, hi), c = get(T, hi, hi - 1),
               d = get(T, hi, hi), mu, x, y;
            if (it % 11 == 10) { /* exceptional shift (iterations 10, 21, ...): breaks cycles */
                mu = d; mu.r += MG_R(0.75) * cabs_(c);
            } else { /* Wilkinson: eigenvalue of the trailing 2x2 closer to d */
                cx h = cscale(csub(a, d), MG_R(0.5)), disc = csqrt_(cadd(cmul(h, h), cmul(b, c)));
                cx m = cscale(cadd(a, d), MG_R(0.5)), m1 = cadd(m, disc), m2 = csub(m, disc);
                mu = cabs_(csub(m1, d)) <= cabs_(csub(m2, d)) ? m1 : m2;
            }
            x = csub(get(T, l, l), mu); /* first column of T - mu I, window rows l, l+1 */
            y = get(T, l + 1, l);
            for (k = l; k < hi; ++k) {
                mg_real cs;
                cx sn;
                if (k > l) { x = get(T, k, k - 1); y = get(T, k + 1, k - 1); } /* the bulge */
                givens(x, y, &cs, &sn);
                /* rows k, k+1 from the bulge column on; up to column n - 1 when Z is
                   wanted, since T12 right of the window must follow for A = Z T Z^H */
                rot_rows(T, k, k > l ? k - 1 : l, want ? n - 1 : hi, cs, sn);
                /* columns k, k+1 down to row k + 2 (nothing below: Hessenberg + bulge) */
                rot_cols(T, k, want ? 0 : l, k + 2 < hi ? k + 2 : hi, cs, sn);
                if (want) rot_cols(Z, k, 0, n - 1, cs, sn);
                /* the old bulge entry (k + 1, k - 1) is zero by construction: store it so */
                if (k > l) { T->re[k + 1 + n * (k - 1)] = 0; T->im[k + 1 + n * (k - 1)] = 0; }
            }
        }
    }
    for (j = 0; j < n; ++j) /* clean the strictly lower part (rounding residue only) */
        for (i = j + 1; i < n; ++i) { T->re[i + n * j] = 0; T->im[i + n * j] = 0; }
    for (i = 0; i < n * n; ++i)
        if (!(mg_fabs(T->re[i]) < MG_RDF(1e300, 1e30) && mg_fabs(T->im[i]) < MG_RDF(1e300, 1e30))) return MG_E_NONFINITE;
    return MG_OK;
}

/* swap the adjacent diagonal entries k, k+1 of the triangular T (LAPACK ztrexc): the
 * rotation G with G [T(k, k+1); t22 - t11] = [r; 0] maps the eigenvector of t22 onto e_k.
 * T <- G T G^H is then [[t22, T(k, k+1)], [0, t11]] on the 2 x 2 block (T(k, k+1) is
 * unchanged, as in ztrexc), so only rows k, k+1 right of the block and columns k, k+1
 * above it are rotated, and the diagonal is set exactly: a swap permutes it, which is
 * what makes mg_care0's reordering loop terminate. Z <- Z G^H keeps A = Z T Z^H. */
static void swap_diag(cm *T, cm *Z, int k) {
    int n = T->n;
    cx t11 = get(T, k, k), t22 = get(T, k + 1, k + 1), sn;
    mg_real cs;
    givens(get(T, k, k + 1), csub(t22, t11), &cs, &sn);
    if (k + 2 < n) rot_rows(T, k, k + 2, n - 1, cs, sn);
    if (k > 0) rot_cols(T, k, 0, k - 1, cs, sn);
    set(T, k, k, t22);
    set(T, k + 1, k + 1, t11);
    rot_cols(Z, k, 0, n - 1, cs, sn);
}

/* y <- Q y and y <- Q^T y for the reflectors R of hessenberg (A = Q H Q^T,
 * Q = Q_0 Q_1 ... Q_{n-3}): Q y applies Q_{n-3} first, Q^T y applies Q_0 first. y is
 * complex (split), the reflectors real: each is applied to both parts. */
static void apply_refl(int n, const mg_real *R, int k, mg_real *yr, mg_real *yi) {
    const mg_real *vk = R + n * k;
    mg_real beta = vk[k], sr = 0, si = 0;
    int i;
    if (beta == 0) return; /* skipped reflector: identity */
    for (i = k + 1; i < n; ++i) { sr += vk[i] * yr[i]; si += vk[i] * yi[i]; }
    sr *= beta; si *= beta;
    for (i = k + 1; i < n; ++i) { yr[i] -= sr * vk[i]; yi[i] -= si * vk[i]; }
}
static void apply_q(int n, const mg_real *R, mg_real *yr, mg_real *yi) {
    int k;
    for (k = n - 3; k >= 0; --k) apply_refl(n, R, k, yr, yi);
}

/* LU of the complex upper Hessenberg matrix H - mu I (H real, n x n, not modified), with
 * partial pivoting between the two candidate rows k, k+1 of each step: O(n^2). Out: U
 * (upper triangle of Ur/Ui, n x n), the multipliers lr_/li_ (n - 1) and sw (n - 1, 1 where
 * rows k and k+1 were swapped). A zero pivot (H - mu I exactly singular: mu is an
 * eigenvalue to rounding, which is what inverse iteration wants) becomes tiny.
 * Then H - mu I = P_0 L_0^-1 P_1 L_1^-1 ... P_{n-2} L_{n-2}^-1 U, L_k = I - l_k e_{k+1} e_k^T. */
static void hlu(int n, const mg_real *H, cx mu, mg_real *Ur, mg_real *Ui, mg_real *mr,
                mg_real *mi, mg_real *sw, mg_real tiny) {
    int i, j, k;
    for (j = 0; j < n; ++j) { /* rows 0..j+1 of column j: the Hessenberg part */
        int top = j + 1 < n ? j + 1 : n - 1;
        for (i = 0; i <= top; ++i) { Ur[i + n * j] = H[i + n * j]; Ui[i + n * j] = 0; }
        Ur[j + n * j] -= mu.r; Ui[j + n * j] -= mu.i;
    }
    for (k = 0; k + 1 < n; ++k) {
        cx a, b, l;
        a.r = Ur[k + n * k]; a.i = Ui[k + n * k];
        b.r = Ur[k + 1 + n * k]; b.i = Ui[k + 1 + n * k];
        sw[k] = cabs1(b) > cabs1(a);
        if (sw[k] != 0) { /* swap rows k, k+1 from column k on */
            for (j = k; j < n; ++j) {
                mg_real t = Ur[k + n * j]; Ur[k + n * j] = Ur[k + 1 + n * j]; Ur[k + 1 + n * j] = t;
                t = Ui[k + n * j]; Ui[k + n * j] = Ui[k + 1 + n * j]; Ui[k + 1 + n * j] = t;
            }
            a = b;
        }
        if (a.r == 0 && a.i == 0) { a.r = tiny; Ur[k + n * k] = tiny; Ui[k + n * k] = 0; }
        b.r = Ur[k + 1 + n * k]; b.i = Ui[k + 1 + n * k];
        l = cdiv(b, a);
        mr[k] = l.r; mi[k] = l.i;
        Ur[k + 1 + n * k] = 0; Ui[k + 1 + n * k] = 0;
        for (j = k + 1; j < n; ++j) { /* row k+1 -= l row k */
            cx u, t;
            u.r = Ur[k + n * j]; u.i = Ui[k + n * j];
            t = cmul(l, u);
            Ur[k + 1 + n * j] -= t.r; Ui[k + 1 + n * j] -= t.i;
        }
    }
    if (Ur[(n - 1) * (n + 1)] == 0 && Ui[(n - 1) * (n + 1)] == 0) Ur[(n - 1) * (n + 1)] = tiny;
}

/* x <- (H - mu I)^-T x (plain transpose) from hlu's factors: U^T w = x (forward, U's
 * columns contiguous), then x = P_0 L_0^T P_1 L_1^T ... P_{n-2} L_{n-2}^T w */
static void hlu_solve_t(int n, const mg_real *Ur, const mg_real *Ui, const mg_real *mr,
                        const mg_real *mi, const mg_real *sw, mg_real *xr, mg_real *xi) {
    int i, k;
    for (i = 0; i < n; ++i) {
        cx acc, d;
        acc.r = xr[i]; acc.i = xi[i];
        for (k = 0; k < i; ++k) {
            cx u, w;
            u.r = Ur[k + n * i]; u.i = Ui[k + n * i]; w.r = xr[k]; w.i = xi[k];
            acc = csub(acc, cmul(u, w));
        }
        d.r = Ur[i + n * i]; d.i = Ui[i + n * i];
        acc = cdiv(acc, d);
        xr[i] = acc.r; xi[i] = acc.i;
    }
    for (k = n - 2; k >= 0; --k) {
        cx l, w;
        mg_real t;
        l.r = mr[k]; l.i = mi[k]; w.r = xr[k + 1]; w.i = xi[k + 1];
        w = cmul(l, w);
        xr[k] -= w.r; xi[k] -= w.i;                 /* L_k^T: x_k -= l_k x_{k+1} */
        if (sw[k] != 0) {                            /* P_k */
            t = xr[k]; xr[k] = xr[k + 1]; xr[k + 1] = t;
            t = xi[k]; xi[k] = xi[k + 1]; xi[k + 1] = t;
        }
    }
}

/* the fast path handles up to this many unstable eigenvalues (the rest take the ordered
   Schur fallback) */
#ifndef FAST_MAX
#define FAST_MAX 8
#endif

/* F = Q^H B (r x m, leading dimension r) for the n x r complex basis Q = Qr + i Qi and
 * the real n x m B: the fast path's Q2 and the ordered-Schur path's Z2 alike. */
static void basis_h_b(int n, int m, int r, const mg_real *Qr, const mg_real *Qi,
                      const mg_real *B, mg_real *Fr, mg_real *Fi) {
    int i, j, k;
    for (j = 0; j < m; ++j)
        for (i = 0; i < r; ++i) {
            mg_real fr = 0, fi = 0;
            for (k = 0; k < n; ++k) {
                mg_real b = B[k + n * j];
                fr += Qr[k + n * i] * b;
                fi -= Qi[k + n * i] * b;
            }
            Fr[i + r * j] = fr; Fi[i + r * j] = fi;
        }
}

/* Fast path: Q2 = orthonormal basis of the left eigenvectors of the r unstable
 * eigenvalues, T22 = Q2^H A Q2 and Y from T22 Y + Y T22^H = F F^H, F = Q2^H B.
 * Returns non-zero when a check fails, and the caller takes the ordered-Schur path.
 * Why left eigenvectors: y^H A = lambda y^H for each unstable lambda, so span(Q2) is
 * A^H-invariant, Q2^H A = T22 Q2^H, and it is the orthogonal complement of the stable
 * invariant subspace - the Z2 of mg_sdre.h without a Schur form. A real, so y is an
 * eigenvector of A^T for conj(lambda).
 * The eigenvectors by inverse iteration on the Hessenberg form: with A = Q H Q^T (Hh, the
 * reflectors Rf of hessenberg), A^T y = conj(lambda) y is H^T x = conj(lambda) x,
 * y = Q x, so each unstable eigenvalue costs an O(n^2) LU of H - conj(lambda) I and
 * exactly 3 O(n^2) transposed solves from a fixed start (no convergence test: the shift
 * is an eigenvalue accurate to rounding, so each solve multiplies the wanted component by
 * about gap / (eps |A|) against the others), then O(n^2) to apply Q. The second of a
 * conjugate pair is the conjugate of the first's vector.
 * Checks, each sending the call to the fallback:
 *   residual: |A^T y - conj(lambda) y|_2 <= 1e-9 n max|A| for the unit y (computed with
 *     A itself, not with the Hessenberg form);
 *   independence: Gram-Schmidt (each projection twice) keeping > 1e-6 of a vector's norm;
 *   triangularity: T22 is lower triangular in exact arithmetic (T22 = R^-H Lambda R^H
 *     for the Gram-Schmidt factor R); a strict upper part above 1e-8 max|T22| means the
 *     basis is not invariant to working accuracy;
 *   Y finite.
 * Y then by forward substitution on the lower triangular T22, O(r^3) (the dense r^2 x r^2
 * Kronecker form of earlier versions limited r to 4).
 * Out: Qr/Qi (n x r), Yr/Yi (r x r, leading dimension r), F in Fr/Fi (r x m, leading
 * dimension r). w: 2 n^2 + 6 n doubles, laid out below. */
static int left_subspace(int n, int m, const mg_real *A, const mg_real *B, const mg_real *Hh,
                         const mg_real *Rf, const mg_real *lr, const mg_real *li, int r,
                         mg_real *Qr, mg_real *Qi, mg_real *Yr, mg_real *Yi, mg_real *Fr,
                         mg_real *Fi, mg_real *Tr, mg_real *Ti, mg_real *w) {
    /* w = U (2 n^2: the Hessenberg LU) | multipliers (2n) | swaps (n) | t (2n: A q) |
       Tr/Ti: T22 (r x r each, caller's) */
    mg_real *Ur = w, *Ui = w + n * n, *mr = Ui + n * n, *mi = mr + n, *sw = mi + n;
    mg_real *tr = sw + n, *ti = tr + n, anorm = 0, tmax = 0;
    int i, j, k, e, it;
    for (i = 0; i < n * n; ++i) anorm = mg_fmax(anorm, mg_fabs(A[i]));
    for (e = 0; e < r; ++e) {
        mg_real *qr = Qr + n * e, *qi = Qi + n * e, nrm, res;
        cx mu;
        mu.r = lr[e]; mu.i = -li[e]; /* conj(lambda) */
        if (e > 0 && li[e] != 0 && lr[e] == lr[e - 1] && li[e] == -li[e - 1]) {
            /* the conjugate of the previous eigenvalue: the conjugate vector (before its
               Gram-Schmidt, which is redone below against all earlier columns) */
            for (i = 0; i < n; ++i) { qr[i] = tr[i]; qi[i] = -ti[i]; }
        } else {
            /* an exact zero pivot becomes eps n max|A|, the size of the rounding in
               lambda (1e-300 keeps it non-zero for A = 0) */
            hlu(n, Hh, mu, Ur, Ui, mr, mi, sw, EPS * anorm * n + MG_RDF(1e-300, 1e-30));
            /* fixed start with distinct entries, unlikely to miss the wanted eigenvector */
            for (i = 0; i < n; ++i) { qr[i] = MG_R(1.0) / (1 + i); qi[i] = 0; }
            for (it = 0; it < 3; ++it) { /* exactly 3 solves, normalised after each */
                hlu_solve_t(n, Ur, Ui, mr, mi, sw, qr, qi);
                nrm = 0;
                for (i = 0; i < n; ++i) nrm += qr[i] * qr[i] + qi[i] * qi[i];
                nrm = mg_sqrt(nrm);
                if (!(nrm > 0 && nrm < MG_RDF(1e300, 1e30))) return 1; /* overflow or NaN: let Schur try */
                for (i = 0; i < n; ++i) { qr[i] /= nrm; qi[i] /= nrm; }
            }
            apply_q(n, Rf, qr, qi); /* y = Q x, still unit (Q orthogonal) */
            /* kept for a conjugate partner, before Gram-Schmidt changes q */
            for (i = 0; i < n; ++i) { tr[i] = qr[i]; ti[i] = qi[i]; }
        }
        /* residual of the eigenvector with A itself: |A^T q - conj(lambda) q|_2 */
        res = 0;
        for (i = 0; i < n; ++i) {
            mg_real ar = -(mu.r * qr[i] - mu.i * qi[i]), ai = -(mu.r * qi[i] + mu.i * qr[i]);
            const mg_real *ac = A + n * i; /* column i of A = row i of A^T */
            for (k = 0; k < n; ++k) { ar += ac[k] * qr[k]; ai += ac[k] * qi[k]; }
            res += ar * ar + ai * ai;
        }
        nrm = 0;
        for (i = 0; i < n; ++i) nrm += qr[i] * qr[i] + qi[i] * qi[i];
        if (!(mg_sqrt(res) <= MG_RDF(1e-9, 1e-4) * n * anorm * mg_sqrt(nrm))) return 1;
        /* Gram-Schmidt against q_0..q_e-1, each projection applied twice (one pass can
           leave a non-orthogonal residue when q is nearly in their span) */
        for (k = 0; k < e; ++k) {
            for (it = 0; it < 2; ++it) {
                cx d;
                d.r = d.i = 0;
                for (i = 0; i < n; ++i) { /* q_k^H q */
                    cx a, b;
                    a.r = Qr[i + n * k]; a.i = -Qi[i + n * k]; b.r = qr[i]; b.i = qi[i];
                    d = cadd(d, cmul(a, b));
                }
                for (i = 0; i < n; ++i) {
                    cx a, t;
                    a.r = Qr[i + n * k]; a.i = Qi[i + n * k];
                    t = cmul(d, a); qr[i] -= t.r; qi[i] -= t.i;
                }
            }
        }
        nrm = 0;
        for (i = 0; i < n; ++i) nrm += qr[i] * qr[i] + qi[i] * qi[i];
        nrm = mg_sqrt(nrm);
        /* q was unit: nrm is the sine of its angle to span(q_0..q_e-1); below 1e-6 the
           basis would be ill-determined (a nearly defective unstable eigenvalue) */
        if (!(nrm > MG_RDF(1e-6, 1e-3))) return 1;
        for (i = 0; i < n; ++i) { qr[i] /= nrm; qi[i] /= nrm; }
    }
    /* T22 = Q2^H A Q2 (r x r, leading dimension r) */
    for (j = 0; j < r; ++j) {
        for (i = 0; i < n; ++i) { tr[i] = 0; ti[i] = 0; }
        for (k = 0; k < n; ++k) { /* t = A q_j, column by column */
            mg_real br = Qr[k + n * j], bi = Qi[k + n * j];
            const mg_real *ac = A + n * k;
            for (i = 0; i < n; ++i) { tr[i] += ac[i] * br; ti[i] += ac[i] * bi; }
        }
        for (i = 0; i < r; ++i) {
            cx acc;
            acc.r = acc.i = 0;
            for (k = 0; k < n; ++k) {
                cx a, b;
                a.r = Qr[k + n * i]; a.i = -Qi[k + n * i]; b.r = tr[k]; b.i = ti[k];
                acc = cadd(acc, cmul(a, b));
            }
            Tr[i + r * j] = acc.r; Ti[i + r * j] = acc.i;
            tmax = mg_fmax(tmax, cabs1(acc));
        }
    }
    for (j = 1; j < r; ++j) /* strict upper part: zero in exact arithmetic */
        for (i = 0; i < j; ++i) {
            cx t;
            t.r = Tr[i + r * j]; t.i = Ti[i + r * j];
            if (!(cabs1(t) <= MG_RDF(1e-8, 1e-3) * tmax)) return 1;
        }
    basis_h_b(n, m, r, Qr, Qi, B, Fr, Fi); /* F = Q2^H B (r x m) */
    /* T Y + Y T^H = F F^H, T lower triangular: entry (i, j) is
       (T_ii + conj(T_jj)) Y_ij = (F F^H)_ij - sum_{k<i} T_ik Y_kj - sum_{k<j} Y_ik conj(T_jk),
       so j and i both run upwards: the Y_kj (k < i) of this column and the columns k < j
       are known. T_ii + conj(T_jj) has real part > 2 delta (T_ii are the unstable
       eigenvalues to rounding): no zero division for delta >= 0 */
    for (j = 0; j < r; ++j)
        for (i = 0; i < r; ++i) {
            cx rhs, den, y;
            rhs.r = rhs.i = 0;
            for (k = 0; k < m; ++k) {
                cx a, b;
                a.r = Fr[i + r * k]; a.i = Fi[i + r * k];
                b.r = Fr[j + r * k]; b.i = -Fi[j + r * k];
                rhs = cadd(rhs, cmul(a, b));
            }
            for (k = 0; k < i; ++k) {
                cx t, yk;
                t.r = Tr[i + r * k]; t.i = Ti[i + r * k];
                yk.r = Yr[k + r * j]; yk.i = Yi[k + r * j];
                rhs = csub(rhs, cmul(t, yk));
            }
            for (k = 0; k < j; ++k) {
                cx t, yk;
                t.r = Tr[j + r * k]; t.i = -Ti[j + r * k];
                yk.r = Yr[i + r * k]; yk.i = Yi[i + r * k];
                rhs = csub(rhs, cmul(yk, t));
            }
            den.r = Tr[i + r * i] + Tr[j + r * j]; den.i = Ti[i + r * i] - Ti[j + r * j];
            if (!(den.r > 0)) return 1; /* only if T22's diagonal lost the unstable eigenvalues */
            y = cdiv(rhs, den);
            Yr[i + r * j] = y.r; Yi[i + r * j] = y.i;
        }
    return mg_all_finite(Yr, r * r) && mg_all_finite(Yi, r * r) ? 0 : 1;
}

size_t mg_care0_work_size(int n, int m) {
    size_t N = (size_t)n, M = (size_t)m;
    /* T, Z, Q2, Y, L, W: 2 n^2 each; v, lambda: 3n; F: 2nm;
       scratch: 2n^2 + 6n (left_subspace; hessenberg and schur use 2n of it) */
    return 14 * N * N + 9 * N + 2 * N * M;
}

int mg_eigenvalues(int n, const mg_real *A, mg_real *wr, mg_real *wi, mg_real *work,
                   size_t n_work) {
    mg_real *H = work, *v = work + (size_t)n * n;
    int st;
    if (n <= 0 || !A || !wr || !wi || !work) return MG_E_ARG;
    if (n_work < (size_t)n * n + n) return MG_E_WORKSPACE; /* H (n^2) | v (n) | (n) */
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    memcpy(H, A, sizeof(mg_real) * n * n);
    /* with n more doubles the column-oriented loop (the same result, bit for bit) */
    hessenberg(n, H, NULL, v, n_work >= (size_t)n * n + 2 * (size_t)n ? v + n : NULL, NULL);
    /* computed into the workspace, copied out only on success: the real parts into v
       (free after the reduction), the imaginary parts into the last column of H, which
       hqr no longer reads by the time it writes there (see hqr) */
    if ((st = hqr(n, H, v, H + (size_t)n * (n - 1)))) return st;
    memcpy(wr, v, sizeof(mg_real) * n);
    memcpy(wi, H + (size_t)n * (n - 1), sizeof(mg_real) * n);
    return MG_OK;
}

int mg_care0(int n, int m, const mg_real *A, const mg_real *B, mg_real delta, mg_real *P,
             int *rank, mg_real *work, size_t n_work) {
    cm T, Z;
    mg_real *v, *lr, *li, *Fr, *Fi, *Qr, *Qi, *Yr, *Yi, *Lr, *Li, *Wr, *Wi, *lw, ymax = 0;
    int i, j, k, r, s, st, changed, passes = 0, fast = 0;
    if (n <= 0 || m <= 0 || !A || !B || !P || !work) return MG_E_ARG;
    if (n_work < mg_care0_work_size(n, m)) return MG_E_WORKSPACE;
    if (!mg_all_finite(A, n * n) || !mg_all_finite(B, n * m) || !mg_all_finite(&delta, 1))
        return MG_E_NONFINITE;
    /* delta < 0 would count eigenvalues with Re in (delta, 0] as unstable, for which the
       Lyapunov equation can be singular (lambda_i + conj(lambda_j) = 0) */
    if (delta < 0) return MG_E_ARG;
    /* work = T, Z, Q2, Y, L, W (re, im: n^2 each) | v, lambda_re, lambda_im (n each) |
       F (re, im: n m each) | left_subspace's scratch: mg_care0_work_size in order */
    T.n = Z.n = n;
    T.re = work; T.im = T.re + n * n; Z.re = T.im + n * n; Z.im = Z.re + n * n;
    Qr = Z.im + n * n; Qi = Qr + n * n; Yr = Qi + n * n; Yi = Yr + n * n;
    Lr = Yi + n * n; Li = Lr + n * n; Wr = Li + n * n; Wi = Wr + n * n;
    v = Wi + n * n; lr = v + n; li = lr + n; Fr = li + n; Fi = Fr + n * m; lw = Fi + n * m;
    /* eigenvalues first, cheaply: real Hessenberg + Francis double-shift QR (T.re holds
       the Hessenberg matrix, T.im a copy of it and Wr the reflectors for the fast path,
       Z.re and Z.im receive wr and wi; all are free until the fallback or the end needs
       them) */
    memcpy(T.re, A, sizeof(mg_real) * n * n);
    hessenberg(n, T.re, NULL, v, lw, Wr);
    memcpy(T.im, T.re, sizeof(mg_real) * n * n);
    if ((st = hqr(n, T.re, Z.re, Z.im))) return st;
    for (r = 0, i = 0; i < n; ++i) /* the unstable ones, Re > delta strictly */
        if (Z.re[i] > delta) { lr[r] = Z.re[i]; li[r] = Z.im[i]; ++r; }
    if (r == 0) { for (i = 0; i < n * n; ++i) P[i] = 0; if (rank) *rank = 0; return MG_OK; }
    if (r <= FAST_MAX) /* main path; if it refuses, the fallback overwrites its Q2, Y */
        fast = !left_subspace(n, m, A, B, T.im, Wr, lr, li, r, Qr, Qi, Yr, Yi, Fr, Fi,
                              Lr, Li, lw);
    if (!fast) {
        /* ordered complex Schur form: stable (Re <= delta) first, by adjacent swaps */
        if ((st = schur(n, A, &T, &Z, v, lw))) return st;
        /* bubble sort on the key "unstable": each swap moves one unstable entry past one
           stable one and permutes the diagonal exactly (swap_diag), so the loop ends after
           at most r (n - r) swaps in at most r + 1 <= n + 1 passes; the pass count is
           still checked (MG_SCHUR_ORDER_PASSES n + 1, then MG_E_ITERATION), so that even
           a broken invariant cannot loop forever */
        do {
            if (++passes > MG_SCHUR_ORDER_PASSES * (n + 1)) return MG_E_ITERATION;
            changed = 0;
            for (k = 0; k + 1 < n; ++k) /* T[k, k] unstable above T[k+1, k+1] stable */
                if (T.re[k + n * k] > delta && T.re[(k + 1) * (n + 1)] <= delta) {
                    swap_diag(&T, &Z, k);
                    changed = 1;
                }
        } while (changed);
        /* r recounted on the Schur diagonal: an eigenvalue within rounding of delta may
           fall on the other side than in hqr; this count is the consistent one here */
        for (r = 0, i = 0; i < n; ++i) r += T.re[i * (n + 1)] > delta;
        /* none left: A counts as stable here, and P = 0 is the stabilising solution */
        if (r == 0) { for (i = 0; i < n * n; ++i) P[i] = 0; if (rank) *rank = 0; return MG_OK; }
        s = n - r; /* stable count: T22 = T[s.., s..], Z2 = Z[:, s..] */
        for (j = 0; j < r; ++j)
            for (i = 0; i < n; ++i) { Qr[i + n * j] = Z.re[i + n * (s + j)]; Qi[i + n * j] = Z.im[i + n * (s + j)]; }
        basis_h_b(n, m, r, Qr, Qi, B, Fr, Fi); /* F = Z2^H B (r x m) */
        /* Y: T22 Y + Y T22^H = F F^H with T22 upper triangular, back substitution.
           Entry (i, j): (T_ii + conj(T_jj)) Y_ij = (F F^H)_ij - sum_{k>i} T_ik Y_kj
           - sum_{k>j} Y_ik conj(T_jk), so j and i both run downwards: the Y_kj (k > i)
           of this column and the columns k > j are known. T_ii + conj(T_jj) has real
           part > 2 delta: no zero division for delta >= 0. */
        for (j = r - 1; j >= 0; --j)
            for (i = r - 1; i >= 0; --i) {
                cx rhs, den, y;
                rhs.r = rhs.i = 0;
                for (k = 0; k < m; ++k) {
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
    }
    /* Hermitian part (Y is Hermitian in exact arithmetic; this also makes its diagonal
       real), then Cholesky Y = L L^H; a tiny pivot = an unreachable mode */
    for (j = 0; j < r; ++j)
        for (i = 0; i <= j; ++i) {
            mg_real ar = MG_R(0.5) * (Yr[i + r * j] + Yr[j + r * i]), ai = MG_R(0.5) * (Yi[i + r * j] - Yi[j + r * i]);
            Yr[i + r * j] = ar; Yi[i + r * j] = ai; Yr[j + r * i] = ar; Yi[j + r * i] = -ai;
        }
    for (i = 0; i < r; ++i) ymax = mg_fmax(ymax, Yr[i + r * i]);
    /* no positive diagonal: nothing reachable */
    if (!(ymax > 0)) return MG_E_SINGULAR;
    /* the pivots are also compared with yref = max|B|^2 / max|A|, the size of Y for a
       mode B reaches (Y ~ |F|^2 / (2 Re lambda), Re lambda <= n max|A|): a pivot below
       1e-13 yref means P above 1e13 times its natural scale |A| / |B|^2 along that
       direction. Without it a single unreachable mode (r == 1, or all r unreachable)
       passed the relative test with a rounding-level Y and gave a huge, meaningless P */
    {
        mg_real amax = 0, bmax = 0, yref;
        for (i = 0; i < n * n; ++i) amax = mg_fmax(amax, mg_fabs(A[i]));
        for (i = 0; i < n * m; ++i) bmax = mg_fmax(bmax, mg_fabs(B[i]));
        yref = bmax / amax * bmax; /* amax > 0: A has an eigenvalue with Re > delta */
        if (yref > ymax) ymax = mg_fmin(yref, MG_RDF(1e300, 1e30));
    }
    for (j = 0; j < r; ++j) {
        mg_real d = Yr[j + r * j];
        for (k = 0; k < j; ++k) d -= Lr[j + r * k] * Lr[j + r * k] + Li[j + r * k] * Li[j + r * k];
        /* relative pivot test: below 1e-13 max(max Y_ii, yref), P ~ Y^-1 would amplify
           rounding by more than 1e13 along an (almost) unreachable unstable direction */
        if (!(d > MG_RDF(1e-13, 1e-5) * ymax)) return MG_E_SINGULAR;
        d = mg_sqrt(d);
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
    /* W = Q2 L^-H (n x r): row by row, W_i L^H = Q2_i (L^H upper triangular,
       L^H[k, j] = conj(L[j, k])), so that W W^H = Q2 Y^-1 Q2^H */
    for (i = 0; i < n; ++i)
        for (j = 0; j < r; ++j) {
            cx acc;
            acc.r = Qr[i + n * j]; acc.i = Qi[i + n * j];
            for (k = 0; k < j; ++k) {
                cx w, l;
                w.r = Wr[i + n * k]; w.i = Wi[i + n * k];
                l.r = Lr[j + r * k]; l.i = -Li[j + r * k];
                acc = csub(acc, cmul(w, l));
            }
            Wr[i + n * j] = acc.r / Lr[j + r * j]; Wi[i + n * j] = acc.i / Lr[j + r * j];
        }
    /* P = Re(W W^H) into scratch (Y is free now; leading dimension n), lower triangle
       computed and mirrored so P is exactly symmetric; copied out only if finite */
    for (j = 0; j < n; ++j)
        for (i = j; i < n; ++i) {
            mg_real acc = 0;
            for (k = 0; k < r; ++k)
                acc += Wr[i + n * k] * Wr[j + n * k] + Wi[i + n * k] * Wi[j + n * k];
            Yr[i + n * j] = Yr[j + n * i] = acc;
        }
    if (!mg_all_finite(Yr, n * n)) return MG_E_DIVERGED;
    memcpy(P, Yr, sizeof(mg_real) * n * n);
    if (rank) *rank = r; /* outputs written only here, on success */
    return MG_OK;
}
