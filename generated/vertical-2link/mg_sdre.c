/* mg_sdre.c - the Q = 0 Riccati solve of mg_sdre.h (docs/theory.md sections 4.1, 4.3):
 * P = Re(Z2 Y^-1 Z2^H), Z2 an orthonormal basis of the left eigenvectors of the r
 * eigenvalues of A with Re > delta, T22 Y + Y T22^H = Z2^H B B^T Z2, T22 = Z2^H A Z2.
 *
 * 1. Eigenvalues, always (hessenberg + hqr): Householder reduction to Hessenberg form
 *    (about 4 n^3 flops), then EISPACK's Francis double-shift QR in real arithmetic,
 *    eigenvalues only (O(n^2) per sweep, typically a few sweeps per eigenvalue).
 *    Exceptional shifts at sweeps 10 and 20; at most 60 sweeps per eigenvalue (or
 *    2 x 2 block), beyond that MG_E_ITERATION. r = 0: P = 0, done.
 * 2. Main path, r <= KRON_MAX = 4 (left_subspace): for each unstable lambda, a complex LU
 *    of A^T - conj(lambda) I (O(n^3)) and exactly 3 inverse-iteration solves from a
 *    fixed start, no convergence test: the shift is an eigenvalue accurate to rounding,
 *    so each solve multiplies the wanted component by about gap / (eps |A|) against the
 *    others (gap: distance to the nearest other eigenvalue). A zero pivot (the shifted
 *    matrix is singular by design) is replaced by eps n max|A|.
 *    Gram-Schmidt, each projection done twice, gives Z2; a vector keeping <= 1e-6 of its
 *    norm (nearly dependent eigenvectors: a defective or tightly clustered unstable
 *    eigenvalue) sends the call to the fallback. Then the Lyapunov equation in Kronecker
 *    form, complex LU of order r^2 <= 16; a non-finite Y also falls back.
 * 3. Fallback, r > 4 or refused (schur, swap_diag): complex Schur form A = Z T Z^H by the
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
 * v: n doubles of scratch. About 4 n^3 flops (6 n^3 with Z); no iteration. */
static void hessenberg(int n, mg_real *H, mg_real *Z, mg_real *v) {
    int i, j, k;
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
        /* H <- (I - beta v v^T) H; columns j < k have zeros in rows > k and are unchanged */
        for (j = 0; j < n; ++j) {
            mg_real s = 0;
            for (i = k + 1; i < n; ++i) s += v[i] * H[i + n * j];
            s *= beta;
            for (i = k + 1; i < n; ++i) H[i + n * j] -= s * v[i];
        }
        for (i = 0; i < n; ++i) { /* H <- H (I - beta v v^T), Z likewise */
            mg_real s = 0, t = 0;
            for (j = k + 1; j < n; ++j) s += H[i + n * j] * v[j];
            s *= beta;
            for (j = k + 1; j < n; ++j) H[i + n * j] -= s * v[j];
            if (!Z) continue;
            for (j = k + 1; j < n; ++j) t += Z[i + n * j] * v[j];
            t *= beta;
            for (j = k + 1; j < n; ++j) Z[i + n * j] -= t * v[j];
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
static int schur(int n, const mg_real *A, cm *T, cm *Z, mg_real *v) {
    int want = Z != NULL;
    int i, j, k, hi, it = 0;
    mg_real anorm = 0;
    for (i = 0; i < n * n; ++i) { T->re[i] = A[i]; T->im[i] = 0; }
    if (want) {
        for (i = 0; i < n * n; ++i) { Z->re[i] = 0; Z->im[i] = 0; }
        for (i = 0; i < n; ++i) Z->re[i + n * i] = 1;
    }
    hessenberg(n, T->re, want ? Z->re : NULL, v); /* A is real: so are H and Q */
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

/* complex LU with partial pivoting in split storage, pivots kept as doubles (they live in
 * the double workspace); a zero pivot (an exactly singular shifted matrix in inverse
 * iteration) is replaced by tiny. The pivot search uses |re| + |im|, as LAPACK does. */
static void clu(int n, mg_real *Ar, mg_real *Ai, mg_real *piv, mg_real tiny) {
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int p = k;
        mg_real best = mg_fabs(Ar[k + n * k]) + mg_fabs(Ai[k + n * k]);
        cx d;
        for (i = k + 1; i < n; ++i) {
            mg_real a = mg_fabs(Ar[i + n * k]) + mg_fabs(Ai[i + n * k]);
            if (a > best) { best = a; p = i; }
        }
        piv[k] = p;
        if (p != k)
            for (j = 0; j < n; ++j) {
                mg_real t = Ar[k + n * j]; Ar[k + n * j] = Ar[p + n * j]; Ar[p + n * j] = t;
                t = Ai[k + n * j]; Ai[k + n * j] = Ai[p + n * j]; Ai[p + n * j] = t;
            }
        if (best == 0) { Ar[k + n * k] = tiny; Ai[k + n * k] = 0; }
        d.r = Ar[k + n * k]; d.i = Ai[k + n * k];
        for (i = k + 1; i < n; ++i) {
            cx a, l;
            a.r = Ar[i + n * k]; a.i = Ai[i + n * k];
            l = cdiv(a, d);
            Ar[i + n * k] = l.r; Ai[i + n * k] = l.i;
            for (j = k + 1; j < n; ++j) {
                cx u, t;
                u.r = Ar[k + n * j]; u.i = Ai[k + n * j];
                t = cmul(l, u);
                Ar[i + n * j] -= t.r; Ai[i + n * j] -= t.i;
            }
        }
    }
}

/* b <- A^-1 b from clu's factors: row swaps, unit lower solve, upper solve */
static void clu_solve(int n, const mg_real *Ar, const mg_real *Ai, const mg_real *piv,
                      mg_real *br, mg_real *bi) {
    int i, j;
    for (i = 0; i < n; ++i) {
        int p = (int)piv[i];
        if (p != i) {
            mg_real t = br[i]; br[i] = br[p]; br[p] = t;
            t = bi[i]; bi[i] = bi[p]; bi[p] = t;
        }
    }
    for (i = 0; i < n; ++i)
        for (j = 0; j < i; ++j) {
            cx l, b, t;
            l.r = Ar[i + n * j]; l.i = Ai[i + n * j]; b.r = br[j]; b.i = bi[j];
            t = cmul(l, b); br[i] -= t.r; bi[i] -= t.i;
        }
    for (i = n - 1; i >= 0; --i) {
        cx acc, d;
        acc.r = br[i]; acc.i = bi[i];
        for (j = i + 1; j < n; ++j) {
            cx u, b;
            u.r = Ar[i + n * j]; u.i = Ai[i + n * j]; b.r = br[j]; b.i = bi[j];
            acc = csub(acc, cmul(u, b));
        }
        d.r = Ar[i + n * i]; d.i = Ai[i + n * i];
        acc = cdiv(acc, d);
        br[i] = acc.r; bi[i] = acc.i;
    }
}

/* the fast path solves the r^2 x r^2 Kronecker Lyapunov system: r <= 4 keeps it at most
   16 x 16 (an LU of ~2700 complex multiply-adds) and its workspace fixed; more unstable
   modes take the Schur path */
#define KRON_MAX 4

/* Fast path: Q2 = orthonormal basis of the left eigenvectors of the r unstable
 * eigenvalues (inverse iteration on A^T - conj(lambda) I), Y from the dense Lyapunov
 * equation T22 Y + Y T22^H = Q2^H S Q2 with T22 = Q2^H A Q2. Returns non-zero when the
 * eigenvectors are (nearly) dependent, and the caller takes the ordered-Schur path.
 * Why left eigenvectors: y^H A = lambda y^H for each unstable lambda, so span(Q2) is
 * A^H-invariant, Q2^H A = T22 Q2^H, and it is the orthogonal complement of the stable
 * invariant subspace - the Z2 of mg_sdre.h without a Schur form. A real, so y is an
 * eigenvector of A^T for conj(lambda).
 * Out: Qr/Qi (n x r), Yr/Yi (r x r, leading dimension r). w: 2 n^2 + 3 n + K2 + 2 K2^2
 * (K2 = KRON_MAX^2), laid out below. A conjugate pair contributes two columns. */
static int left_subspace(int n, int m, const mg_real *A, const mg_real *B, const mg_real *lr,
                         const mg_real *li, int r, mg_real *Qr, mg_real *Qi, mg_real *Yr,
                         mg_real *Yi, mg_real *w) {
    /* w = L (2 n^2: the shifted LU, later T22) | piv (n + K2: holds the n pivots, then the
       r^2 <= K2 ones) | t (2 n: A q_j) | K (2 K2^2: the Kronecker matrix) */
    mg_real *Lr = w, *Li = w + n * n, *piv = w + 2 * n * n, anorm = 0;
    mg_real *tr = piv + n + KRON_MAX * KRON_MAX, *ti = tr + n, *Kr = ti + n;
    mg_real *Ki = Kr + KRON_MAX * KRON_MAX * KRON_MAX * KRON_MAX;
    int i, j, k, e, it, R = r * r;
    for (i = 0; i < n * n; ++i) anorm = mg_fmax(anorm, mg_fabs(A[i]));
    for (e = 0; e < r; ++e) {
        mg_real *qr = Qr + n * e, *qi = Qi + n * e, nrm;
        for (j = 0; j < n; ++j) /* A^T - conj(lambda) I */
            for (i = 0; i < n; ++i) { Lr[i + n * j] = A[j + n * i]; Li[i + n * j] = 0; }
        for (i = 0; i < n; ++i) { Lr[i + n * i] -= lr[e]; Li[i + n * i] += li[e]; }
        /* an exact zero pivot becomes eps n max|A|, the size of the rounding in lambda
           (1e-300 keeps it non-zero for A = 0) */
        clu(n, Lr, Li, piv, EPS * anorm * n + MG_RDF(1e-300, 1e-30));
        /* fixed start with distinct entries, unlikely to miss the wanted eigenvector */
        for (i = 0; i < n; ++i) { qr[i] = MG_R(1.0) / (1 + i); qi[i] = 0; }
        for (it = 0; it < 3; ++it) { /* exactly 3 solves, normalised after each */
            clu_solve(n, Lr, Li, piv, qr, qi);
            nrm = 0;
            for (i = 0; i < n; ++i) nrm += qr[i] * qr[i] + qi[i] * qi[i];
            nrm = mg_sqrt(nrm);
            if (!(nrm > 0 && nrm < MG_RDF(1e300, 1e30))) return 1; /* overflow or NaN: let Schur try */
            for (i = 0; i < n; ++i) { qr[i] /= nrm; qi[i] /= nrm; }
        }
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
    /* T22 = Q2^H A Q2 into Lr/Li (r x r, leading dimension r; the LU there is done with) */
    for (j = 0; j < r; ++j) {
        for (i = 0; i < n; ++i) { /* t = A q_j */
            mg_real ar = 0, ai = 0;
            for (k = 0; k < n; ++k) { ar += A[i + n * k] * Qr[k + n * j]; ai += A[i + n * k] * Qi[k + n * j]; }
            tr[i] = ar; ti[i] = ai;
        }
        for (i = 0; i < r; ++i) {
            cx acc;
            acc.r = acc.i = 0;
            for (k = 0; k < n; ++k) {
                cx a, b;
                a.r = Qr[k + n * i]; a.i = -Qi[k + n * i]; b.r = tr[k]; b.i = ti[k];
                acc = cadd(acc, cmul(a, b));
            }
            Lr[i + r * j] = acc.r; Li[i + r * j] = acc.i;
        }
    }
    /* Kronecker system (I (x) T22 + conj(T22) (x) I) vec Y = vec(F F^H), R x R, R = r^2,
       column-major with leading dimension R; vec stacks columns: Y[i, j] is entry i + r j.
       Its eigenvalues lambda_i + conj(lambda_j) have real part > 2 delta, so it is
       non-singular for delta >= 0 */
    for (i = 0; i < R * R; ++i) { Kr[i] = 0; Ki[i] = 0; }
    for (j = 0; j < r; ++j)
        for (i = 0; i < r; ++i)
            for (k = 0; k < r; ++k) {
                /* row (i, j) = i + r j; column (k, j) gets T22[i, k]; column (i, k) conj(T22[j, k]) */
                Kr[(i + r * j) + R * (k + r * j)] += Lr[i + r * k];
                Ki[(i + r * j) + R * (k + r * j)] += Li[i + r * k];
                Kr[(i + r * j) + R * (i + r * k)] += Lr[j + r * k];
                Ki[(i + r * j) + R * (i + r * k)] -= Li[j + r * k];
            }
    for (j = 0; j < r; ++j) /* right side (F F^H)[i, j] = sum_k F[i, k] conj(F[j, k]) */
        for (i = 0; i < r; ++i) {
            cx acc;
            acc.r = acc.i = 0;
            for (k = 0; k < m; ++k) {
                cx fi, fj; /* F = Q2^H B formed on the fly, entries (i, k) and (j, k) */
                int l;
                fi.r = fi.i = fj.r = fj.i = 0;
                for (l = 0; l < n; ++l) {
                    mg_real b = B[l + n * k];
                    fi.r += Qr[l + n * i] * b; fi.i -= Qi[l + n * i] * b;
                    fj.r += Qr[l + n * j] * b; fj.i -= Qi[l + n * j] * b;
                }
                acc = cadd(acc, cmul(fi, cconj(fj)));
            }
            Yr[i + r * j] = acc.r; Yi[i + r * j] = acc.i;
        }
    clu(R, Kr, Ki, piv, MG_RDF(1e-300, 1e-30)); /* non-singular (above): tiny only keeps cdiv defined */
    clu_solve(R, Kr, Ki, piv, Yr, Yi); /* vec Y in place of vec(F F^H) */
    return mg_all_finite(Yr, R) && mg_all_finite(Yi, R) ? 0 : 1;
}

size_t mg_care0_work_size(int n, int m) {
    size_t N = (size_t)n, M = (size_t)m;
    size_t K2 = KRON_MAX * KRON_MAX;
    /* T, Z, Q2, Y, L, W: 2 n^2 each; v, lambda: 3n; F: 2nm;
       left_subspace: 2n^2 + 3n + K2 + 2 K2^2 (the layout of mg_care0 below) */
    return 14 * N * N + 6 * N + 2 * N * M + K2 + 2 * K2 * K2;
}

int mg_eigenvalues(int n, const mg_real *A, mg_real *wr, mg_real *wi, mg_real *work,
                   size_t n_work) {
    mg_real *H = work, *v = work + (size_t)n * n;
    int st;
    if (n <= 0 || !A || !wr || !wi || !work) return MG_E_ARG;
    if (n_work < (size_t)n * n + n) return MG_E_WORKSPACE; /* H (n^2) | v (n) */
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    memcpy(H, A, sizeof(mg_real) * n * n);
    hessenberg(n, H, NULL, v);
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
       the Hessenberg matrix, Z.re and Z.im receive wr and wi; both are free until the
       fallback needs them) */
    memcpy(T.re, A, sizeof(mg_real) * n * n);
    hessenberg(n, T.re, NULL, v);
    if ((st = hqr(n, T.re, Z.re, Z.im))) return st;
    for (r = 0, i = 0; i < n; ++i) /* the unstable ones, Re > delta strictly */
        if (Z.re[i] > delta) { lr[r] = Z.re[i]; li[r] = Z.im[i]; ++r; }
    if (r == 0) { for (i = 0; i < n * n; ++i) P[i] = 0; if (rank) *rank = 0; return MG_OK; }
    if (r <= KRON_MAX) /* main path; if it refuses, the fallback overwrites its Q2, Y */
        fast = !left_subspace(n, m, A, B, lr, li, r, Qr, Qi, Yr, Yi, lw);
    if (!fast) {
        /* ordered complex Schur form: stable (Re <= delta) first, by adjacent swaps */
        if ((st = schur(n, A, &T, &Z, v))) return st;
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
        /* F = Z2^H B (r x m) */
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
