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
static double cabs_(cx a) { return sqrt(a.r * a.r + a.i * a.i); } /* inputs checked finite */
static double cabs1(cx a) { return fabs(a.r) + fabs(a.i); }          /* cheap, for tests */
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
    nrm = sqrt(af * af + ag * ag);
    *c = af / nrm;
    *s = cscale(cmul(cscale(f, 1 / af), cconj(g)), 1 / nrm);
}

/* rows k, k+1 of M, columns j0..j1:  [x; y] <- G [x; y] */
static void rot_rows(cm *M, int k, int j0, int j1, double c, cx s) {
    int j, n = M->n;
    double *re = M->re, *im = M->im;
    for (j = j0; j <= j1; ++j) {
        double *xr = re + k + n * j, *xi = im + k + n * j;
        double ar = xr[0], ai = xi[0], br = xr[1], bi = xi[1];
        xr[0] = c * ar + (s.r * br - s.i * bi);
        xi[0] = c * ai + (s.r * bi + s.i * br);
        xr[1] = c * br - (s.r * ar + s.i * ai);   /* - conj(s) x */
        xi[1] = c * bi - (s.r * ai - s.i * ar);
    }
}

/* columns k, k+1 of M, rows i0..i1:  [x y] <- [x y] G^H */
static void rot_cols(cm *M, int k, int i0, int i1, double c, cx s) {
    int i, n = M->n;
    double *xr = M->re + n * k, *xi = M->im + n * k, *yr = xr + n, *yi = xi + n;
    for (i = i0; i <= i1; ++i) {
        double ar = xr[i], ai = xi[i], br = yr[i], bi = yi[i];
        xr[i] = c * ar + (s.r * br + s.i * bi);   /* + conj(s) y */
        xi[i] = c * ai + (s.r * bi - s.i * br);
        yr[i] = c * br - (s.r * ar - s.i * ai);   /* - s x */
        yi[i] = c * bi - (s.r * ai + s.i * ar);
    }
}

/* Householder reduction of the real n x n H (in place) to upper Hessenberg form; the
 * orthogonal transformation is accumulated into Z (if not NULL, initialised by the caller) */
static void hessenberg(int n, double *H, double *Z, double *v) {
    int i, j, k;
    for (k = 0; k + 2 < n; ++k) {
        double alpha = 0, vv, beta;
        for (i = k + 1; i < n; ++i) alpha += H[i + n * k] * H[i + n * k];
        alpha = sqrt(alpha);
        if (alpha == 0) continue;
        if (H[k + 1 + n * k] > 0) alpha = -alpha;
        for (i = 0; i < n; ++i) v[i] = i <= k ? 0 : H[i + n * k];
        v[k + 1] -= alpha;
        vv = 0;
        for (i = k + 1; i < n; ++i) vv += v[i] * v[i];
        if (vv == 0) continue;
        beta = 2 / vv;
        for (j = 0; j < n; ++j) { /* H <- (I - beta v v^T) H */
            double s = 0;
            for (i = k + 1; i < n; ++i) s += v[i] * H[i + n * j];
            s *= beta;
            for (i = k + 1; i < n; ++i) H[i + n * j] -= s * v[i];
        }
        for (i = 0; i < n; ++i) { /* H <- H (I - beta v v^T), Z likewise */
            double s = 0, t = 0;
            for (j = k + 1; j < n; ++j) s += H[i + n * j] * v[j];
            s *= beta;
            for (j = k + 1; j < n; ++j) H[i + n * j] -= s * v[j];
            if (!Z) continue;
            for (j = k + 1; j < n; ++j) t += Z[i + n * j] * v[j];
            t *= beta;
            for (j = k + 1; j < n; ++j) Z[i + n * j] -= t * v[j];
        }
        for (i = k + 2; i < n; ++i) H[i + n * k] = 0;
    }
}

/* Eigenvalues of the real upper Hessenberg n x n matrix a (destroyed) by the Francis
 * double-shift QR algorithm (EISPACK hqr), real arithmetic: the cheap first pass of
 * mg_care0. 1-based indices through the macro, as in the classic formulation. */
#define AH(i, j) a[((i) - 1) + n * ((j) - 1)]
static int hqr(int n, double *a, double *wr, double *wi) {
    int nn, m, l, k, j, its, i, mmin;
    double z = 0, y, x, w, v, u, t, s, r = 0, q = 0, p = 0, anorm = 0;
    for (i = 1; i <= n; ++i)
        for (j = (i > 1 ? i - 1 : 1); j <= n; ++j) anorm += fabs(AH(i, j));
    nn = n;
    t = 0.0;
    while (nn >= 1) {
        its = 0;
        do {
            for (l = nn; l >= 2; --l) {
                s = fabs(AH(l - 1, l - 1)) + fabs(AH(l, l));
                if (s == 0.0) s = anorm;
                if (fabs(AH(l, l - 1)) <= EPS * s) { AH(l, l - 1) = 0.0; break; }
            }
            x = AH(nn, nn);
            if (l == nn) {
                wr[nn - 1] = x + t; wi[nn - 1] = 0.0; --nn;
            } else {
                y = AH(nn - 1, nn - 1);
                w = AH(nn, nn - 1) * AH(nn - 1, nn);
                if (l == nn - 1) {
                    p = 0.5 * (y - x);
                    q = p * p + w;
                    z = sqrt(fabs(q));
                    x += t;
                    if (q >= 0.0) {
                        z = p + (p >= 0 ? z : -z);
                        wr[nn - 2] = wr[nn - 1] = x + z;
                        if (z != 0.0) wr[nn - 1] = x - w / z;
                        wi[nn - 2] = wi[nn - 1] = 0.0;
                    } else {
                        wr[nn - 2] = wr[nn - 1] = x + p;
                        wi[nn - 2] = -z; wi[nn - 1] = z;
                    }
                    nn -= 2;
                } else {
                    if (its == 60) return MG_E_SINGULAR;
                    if (its == 10 || its == 20) { /* exceptional shift */
                        t += x;
                        for (i = 1; i <= nn; ++i) AH(i, i) -= x;
                        s = fabs(AH(nn, nn - 1)) + fabs(AH(nn - 1, nn - 2));
                        y = x = 0.75 * s;
                        w = -0.4375 * s * s;
                    }
                    ++its;
                    for (m = nn - 2; m >= l; --m) {
                        z = AH(m, m);
                        r = x - z;
                        s = y - z;
                        p = (r * s - w) / AH(m + 1, m) + AH(m, m + 1);
                        q = AH(m + 1, m + 1) - z - r - s;
                        r = AH(m + 2, m + 1);
                        s = fabs(p) + fabs(q) + fabs(r);
                        p /= s; q /= s; r /= s;
                        if (m == l) break;
                        u = fabs(AH(m, m - 1)) * (fabs(q) + fabs(r));
                        v = fabs(p) * (fabs(AH(m - 1, m - 1)) + fabs(z) + fabs(AH(m + 1, m + 1)));
                        if (u <= EPS * v) break;
                    }
                    for (i = m + 2; i <= nn; ++i) {
                        AH(i, i - 2) = 0.0;
                        if (i != m + 2) AH(i, i - 3) = 0.0;
                    }
                    for (k = m; k <= nn - 1; ++k) {
                        if (k != m) {
                            p = AH(k, k - 1);
                            q = AH(k + 1, k - 1);
                            r = 0.0;
                            if (k != nn - 1) r = AH(k + 2, k - 1);
                            if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) { p /= x; q /= x; r /= x; }
                        }
                        s = sqrt(p * p + q * q + r * r);
                        if (p < 0) s = -s;
                        if (s != 0.0) {
                            if (k == m) {
                                if (l != m) AH(k, k - 1) = -AH(k, k - 1);
                            } else {
                                AH(k, k - 1) = -s * x;
                            }
                            p += s;
                            x = p / s; y = q / s; z = r / s;
                            q /= p; r /= p;
                            for (j = k; j <= nn; ++j) {
                                p = AH(k, j) + q * AH(k + 1, j);
                                if (k != nn - 1) { p += r * AH(k + 2, j); AH(k + 2, j) -= p * z; }
                                AH(k + 1, j) -= p * y;
                                AH(k, j) -= p * x;
                            }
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
        } while (nn >= 1 && l < nn - 1);
    }
    return MG_OK;
}
#undef AH

/* Real Hessenberg reduction A = Q H Q^T (Householder), then the complex QR algorithm
 * with Wilkinson shifts: T = Z^H A Z upper triangular, Z unitary. With Z == NULL only
 * the eigenvalues are wanted (diag T): rotations then touch the active window only. */
static int schur(int n, const double *A, cm *T, cm *Z, double *v) {
    int want = Z != NULL;
    int i, j, k, hi, it = 0;
    double anorm = 0;
    for (i = 0; i < n * n; ++i) { T->re[i] = A[i]; T->im[i] = 0; }
    if (want) {
        for (i = 0; i < n * n; ++i) { Z->re[i] = 0; Z->im[i] = 0; }
        for (i = 0; i < n; ++i) Z->re[i + n * i] = 1;
    }
    hessenberg(n, T->re, want ? Z->re : NULL, v);
    for (i = 0; i < n * n; ++i) anorm = fmax(anorm, fabs(T->re[i]));
    if (!(anorm < 1e300)) return MG_E_NONFINITE;
    hi = n - 1;
    while (hi > 0) {
        int l;
        for (l = hi; l > 0; --l) {
            double s = cabs1(get(T, l, l)) + cabs1(get(T, l - 1, l - 1));
            if (s == 0) s = anorm;
            if (cabs1(get(T, l, l - 1)) <= EPS * s) { T->re[l + n * (l - 1)] = 0; T->im[l + n * (l - 1)] = 0; break; }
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
                rot_rows(T, k, k > l ? k - 1 : l, want ? n - 1 : hi, cs, sn);
                rot_cols(T, k, want ? 0 : l, k + 2 < hi ? k + 2 : hi, cs, sn);
                if (want) rot_cols(Z, k, 0, n - 1, cs, sn);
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
    if (k + 2 < n) rot_rows(T, k, k + 2, n - 1, cs, sn);
    if (k > 0) rot_cols(T, k, 0, k - 1, cs, sn);
    set(T, k, k, t22);
    set(T, k + 1, k + 1, t11);
    rot_cols(Z, k, 0, n - 1, cs, sn);
}

/* complex LU with partial pivoting in split storage, pivots kept as doubles; a zero pivot
 * (an exactly singular shifted matrix in inverse iteration) is replaced by tiny */
static void clu(int n, double *Ar, double *Ai, double *piv, double tiny) {
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int p = k;
        double best = fabs(Ar[k + n * k]) + fabs(Ai[k + n * k]);
        cx d;
        for (i = k + 1; i < n; ++i) {
            double a = fabs(Ar[i + n * k]) + fabs(Ai[i + n * k]);
            if (a > best) { best = a; p = i; }
        }
        piv[k] = p;
        if (p != k)
            for (j = 0; j < n; ++j) {
                double t = Ar[k + n * j]; Ar[k + n * j] = Ar[p + n * j]; Ar[p + n * j] = t;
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

static void clu_solve(int n, const double *Ar, const double *Ai, const double *piv,
                      double *br, double *bi) {
    int i, j;
    for (i = 0; i < n; ++i) {
        int p = (int)piv[i];
        if (p != i) {
            double t = br[i]; br[i] = br[p]; br[p] = t;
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

#define KRON_MAX 4 /* the fast path solves the r^2 x r^2 Kronecker Lyapunov system */

/* Fast path: Q2 = orthonormal basis of the left eigenvectors of the r unstable
 * eigenvalues (inverse iteration on A^T - conj(lambda) I), Y from the dense Lyapunov
 * equation T22 Y + Y T22^H = Q2^H S Q2 with T22 = Q2^H A Q2. Returns non-zero when the
 * eigenvectors are (nearly) dependent, and the caller takes the ordered-Schur path. */
static int left_subspace(int n, int m, const double *A, const double *B, const double *lr,
                         const double *li, int r, double *Qr, double *Qi, double *Yr,
                         double *Yi, double *w) {
    double *Lr = w, *Li = w + n * n, *piv = w + 2 * n * n, anorm = 0;
    double *tr = piv + n + KRON_MAX * KRON_MAX, *ti = tr + n, *Kr = ti + n;
    double *Ki = Kr + KRON_MAX * KRON_MAX * KRON_MAX * KRON_MAX;
    int i, j, k, e, it, R = r * r;
    for (i = 0; i < n * n; ++i) anorm = fmax(anorm, fabs(A[i]));
    for (e = 0; e < r; ++e) {
        double *qr = Qr + n * e, *qi = Qi + n * e, nrm;
        for (j = 0; j < n; ++j) /* A^T - conj(lambda) I */
            for (i = 0; i < n; ++i) { Lr[i + n * j] = A[j + n * i]; Li[i + n * j] = 0; }
        for (i = 0; i < n; ++i) { Lr[i + n * i] -= lr[e]; Li[i + n * i] += li[e]; }
        clu(n, Lr, Li, piv, EPS * anorm * n + 1e-300);
        for (i = 0; i < n; ++i) { qr[i] = 1.0 / (1 + i); qi[i] = 0; }
        for (it = 0; it < 3; ++it) {
            clu_solve(n, Lr, Li, piv, qr, qi);
            nrm = 0;
            for (i = 0; i < n; ++i) nrm += qr[i] * qr[i] + qi[i] * qi[i];
            nrm = sqrt(nrm);
            if (!(nrm > 0 && nrm < 1e300)) return 1;
            for (i = 0; i < n; ++i) { qr[i] /= nrm; qi[i] /= nrm; }
        }
        for (k = 0; k < e; ++k) { /* Gram-Schmidt, twice for stability */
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
        nrm = sqrt(nrm);
        if (!(nrm > 1e-6)) return 1; /* dependent: a (nearly) defective unstable eigenvalue */
        for (i = 0; i < n; ++i) { qr[i] /= nrm; qi[i] /= nrm; }
    }
    /* T22 = Q2^H A Q2 (in Lr/Li, r x r), F = Q2^H B (in Yr/Yi temporarily: r x m) */
    for (j = 0; j < r; ++j) {
        for (i = 0; i < n; ++i) { /* w = A q_j */
            double ar = 0, ai = 0;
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
    /* Kronecker system (I (x) T22 + conj(T22) (x) I) vec Y = vec(F F^H) */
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
    for (j = 0; j < r; ++j)
        for (i = 0; i < r; ++i) {
            cx acc;
            acc.r = acc.i = 0;
            for (k = 0; k < m; ++k) {
                cx fi, fj;
                int l;
                fi.r = fi.i = fj.r = fj.i = 0;
                for (l = 0; l < n; ++l) {
                    double b = B[l + n * k];
                    fi.r += Qr[l + n * i] * b; fi.i -= Qi[l + n * i] * b;
                    fj.r += Qr[l + n * j] * b; fj.i -= Qi[l + n * j] * b;
                }
                acc = cadd(acc, cmul(fi, cconj(fj)));
            }
            Yr[i + r * j] = acc.r; Yi[i + r * j] = acc.i;
        }
    clu(R, Kr, Ki, piv, 1e-300);
    clu_solve(R, Kr, Ki, piv, Yr, Yi);
    return mg_all_finite(Yr, R) && mg_all_finite(Yi, R) ? 0 : 1;
}

size_t mg_care0_work_size(int n, int m) {
    size_t N = (size_t)n, M = (size_t)m;
    size_t K2 = KRON_MAX * KRON_MAX;
    /* T, Z, Q2, Y, L, W: 2 n^2 each; v, lambda: 3n; F: 2nm; left_subspace: 2n^2 + 3n + K2 + 2 K2^2 */
    return 14 * N * N + 6 * N + 2 * N * M + K2 + 2 * K2 * K2;
}

int mg_eigenvalues(int n, const double *A, double *wr, double *wi, double *work,
                   size_t n_work) {
    if (n <= 0 || !A || !wr || !wi || !work) return MG_E_ARG;
    if (n_work < (size_t)n * n + n) return MG_E_WORKSPACE;
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    memcpy(work, A, sizeof(double) * n * n);
    hessenberg(n, work, NULL, work + n * n);
    return hqr(n, work, wr, wi);
}

int mg_care0(int n, int m, const double *A, const double *B, double delta, double *P,
             int *rank, double *work, size_t n_work) {
    cm T, Z;
    double *v, *lr, *li, *Fr, *Fi, *Qr, *Qi, *Yr, *Yi, *Lr, *Li, *Wr, *Wi, *lw, ymax = 0;
    int i, j, k, r, s, st, changed, fast = 0;
    if (n <= 0 || m <= 0 || !A || !B || !P || !work) return MG_E_ARG;
    if (n_work < mg_care0_work_size(n, m)) return MG_E_WORKSPACE;
    if (!mg_all_finite(A, n * n) || !mg_all_finite(B, n * m) || !mg_all_finite(&delta, 1))
        return MG_E_NONFINITE;
    T.n = Z.n = n;
    T.re = work; T.im = T.re + n * n; Z.re = T.im + n * n; Z.im = Z.re + n * n;
    Qr = Z.im + n * n; Qi = Qr + n * n; Yr = Qi + n * n; Yi = Yr + n * n;
    Lr = Yi + n * n; Li = Lr + n * n; Wr = Li + n * n; Wi = Wr + n * n;
    v = Wi + n * n; lr = v + n; li = lr + n; Fr = li + n; Fi = Fr + n * m; lw = Fi + n * m;
    /* eigenvalues first, cheaply: real Hessenberg + Francis double-shift QR (T.re, T.im
       serve as scratch and as wr/wi) */
    memcpy(T.re, A, sizeof(double) * n * n);
    hessenberg(n, T.re, NULL, v);
    if ((st = hqr(n, T.re, Z.re, Z.im))) return st;
    for (r = 0, i = 0; i < n; ++i)
        if (Z.re[i] > delta) { lr[r] = Z.re[i]; li[r] = Z.im[i]; ++r; }
    if (r == 0) { for (i = 0; i < n * n; ++i) P[i] = 0; if (rank) *rank = 0; return MG_OK; }
    if (r <= KRON_MAX)
        fast = !left_subspace(n, m, A, B, lr, li, r, Qr, Qi, Yr, Yi, lw);
    if (!fast) {
        /* ordered complex Schur form: stable (Re <= delta) first, by adjacent swaps */
        if ((st = schur(n, A, &T, &Z, v))) return st;
        do {
            changed = 0;
            for (k = 0; k + 1 < n; ++k)
                if (T.re[k + n * k] > delta && T.re[(k + 1) * (n + 1)] <= delta) {
                    swap_diag(&T, &Z, k);
                    changed = 1;
                }
        } while (changed);
        for (r = 0, i = 0; i < n; ++i) r += T.re[i * (n + 1)] > delta;
        s = n - r;
        for (j = 0; j < r; ++j)
            for (i = 0; i < n; ++i) { Qr[i + n * j] = Z.re[i + n * (s + j)]; Qi[i + n * j] = Z.im[i + n * (s + j)]; }
        /* F = Z2^H B (r x m) */
        for (j = 0; j < m; ++j)
            for (i = 0; i < r; ++i) {
                double fr = 0, fi = 0;
                for (k = 0; k < n; ++k) {
                    double b = B[k + n * j];
                    fr += Qr[k + n * i] * b;
                    fi -= Qi[k + n * i] * b;
                }
                Fr[i + r * j] = fr; Fi[i + r * j] = fi;
            }
        /* Y: T22 Y + Y T22^H = F F^H with T22 triangular, back substitution */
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
    if (rank) *rank = r;
    /* Hermitian part, then Cholesky Y = L L^H; a tiny pivot = an unreachable mode */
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
    /* W = Q2 L^-H (n x r): row by row, W_i L^H = Q2_i (L^H upper triangular) */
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
    /* P = Re(W W^H) into scratch (Y is free now), copied out only if finite */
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
