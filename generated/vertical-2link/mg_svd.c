/* mg_svd.c - SVD by one-sided Jacobi (Hestenes), and the clamped inverse built on it.
 *
 * Method: W = A V is driven to orthogonal columns by plane rotations V <- V G applied to
 * column pairs (j, k); then s_j = |W_j|, U_j = W_j / s_j. A pair is rotated unless its
 * columns are already orthogonal to |cos angle| <= 1e-15 or one of them is below
 * eps max|A|; a sweep visits every pair once, about 9 n^3 flops (dot products plus the
 * rotations of W and V). Convergence is quadratic: 2-9 sweeps (the last one
 * rotation-free) on random, nearly singular and rank-deficient matrices of order 2 to 10.
 * Bound: MG_SVD_SWEEPS = 60 sweeps with rotations (a compile-time macro, for tests); a
 * pair still to rotate after them is MG_E_ITERATION.
 * Safeguards: A is scaled by a power of two to max|A| in [0.5, 1) first (exact), so no
 * square overflows or underflows; the rotation angle uses the smaller-angle root for tan,
 * without cancellation; singular values at or below 1e-15 n max|A| are treated as zero:
 * their U columns are not W_j / s_j (pure rounding noise) but the unit vector with the
 * largest residual against the U columns already set, Gram-Schmidt twice, normalised.
 * Contracts: mg_svd.h. */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_svd.h"

/* 2-9 sweeps are needed (the opening comment); overridable at compile time so that tests
   can reach the bound */
#ifndef MG_SVD_SWEEPS
#define MG_SVD_SWEEPS 60
#endif

#define EPS MG_EPS

int mg_svd(int n, const mg_real *A, mg_real *U, mg_real *s, mg_real *V, mg_real *work) {
    mg_real *W = work, amax = 0, scale, tol;
    int i, j, k, sweep, e = 0;
    if (n <= 0 || !A || !U || !s || !V || !work) return MG_E_ARG;
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    for (i = 0; i < n * n; ++i) amax = mg_fmax(amax, mg_fabs(A[i]));
    /* W = A 2^-e with max |W| in [0.5, 1): exact (bar entries below 2^-1022 of max |A|),
       and the squared column norms below can neither overflow nor underflow for any
       units; s is scaled back at the end */
    if (amax > 0) (void)mg_frexp(amax, &e);
    for (i = 0; i < n * n; ++i) W[i] = mg_ldexp(A[i], -e);
    scale = mg_ldexp(amax, -e);
    tol = MG_RDF(1e-15, 2e-6); /* |cos angle| of a pair counted as orthogonal */
    for (i = 0; i < n * n; ++i) V[i] = 0;
    for (i = 0; i < n; ++i) V[i + n * i] = 1;
    /* rotate column pairs until orthogonal: at most MG_SVD_SWEEPS sweeps with rotations,
       the last one must find nothing left to rotate, else MG_E_ITERATION */
    for (sweep = 0;; ++sweep) {
        int rotated = 0;
        for (j = 0; j < n - 1; ++j)
            for (k = j + 1; k < n; ++k) {
                mg_real a = 0, b = 0, c = 0, zeta, t, cs, sn; /* |W_j|^2, |W_k|^2, W_j.W_k */
                for (i = 0; i < n; ++i) {
                    a += W[i + n * j] * W[i + n * j];
                    b += W[i + n * k] * W[i + n * k];
                    c += W[i + n * j] * W[i + n * k];
                }
                /* orthogonal already (relative to the column norms: scale-free), or one
                   column below eps max|W|: rotating it would change no singular value
                   by more than eps max|A|, and it ends among the zero ones */
                if (mg_fabs(c) <= tol * mg_sqrt(a) * mg_sqrt(b) || mg_fmin(a, b) <= EPS * EPS * scale * scale)
                    continue;
                if (sweep == MG_SVD_SWEEPS) return MG_E_ITERATION; /* s untouched */
                rotated = 1;
                /* the rotation making the pair's 2x2 Gram matrix diagonal, as in Jacobi;
                   |zeta| <= max(a, b) / (2 tol sqrt(a b)) <= sqrt(n) / (tol eps) here
                   (a, b <= n, > eps^2 / 4 after the scaling): zeta^2 cannot overflow */
                zeta = (b - a) / (2 * c);
                t = (zeta >= 0 ? MG_R(1.0) : -MG_R(1.0)) / (mg_fabs(zeta) + mg_sqrt(1 + zeta * zeta));
                cs = 1 / mg_sqrt(1 + t * t); sn = cs * t;
                for (i = 0; i < n; ++i) {
                    mg_real x = W[i + n * j], y = W[i + n * k];
                    W[i + n * j] = cs * x - sn * y; W[i + n * k] = sn * x + cs * y;
                    x = V[i + n * j]; y = V[i + n * k];
                    V[i + n * j] = cs * x - sn * y; V[i + n * k] = sn * x + cs * y;
                }
            }
        if (!rotated) break; /* a whole sweep without rotation: converged */
    }
    { /* s_max <= sqrt(n) max|A|: scaled back it overflows only for entries near
         DBL_MAX / sqrt(n); reported before s and U are written */
        mg_real big = 0, t;
        for (j = 0; j < n; ++j) {
            mg_real nrm = 0;
            for (i = 0; i < n; ++i) nrm += W[i + n * j] * W[i + n * j];
            big = mg_fmax(big, nrm);
        }
        t = mg_ldexp(mg_sqrt(big), e);
        if (!mg_all_finite(&t, 1)) return MG_E_DIVERGED;
    }
    for (j = 0; j < n; ++j) {
        mg_real nrm = 0;
        for (i = 0; i < n; ++i) nrm += W[i + n * j] * W[i + n * j];
        s[j] = mg_sqrt(nrm); /* scaled; back at the end */
    }
    for (j = 0; j < n; ++j) { /* sort descending (selection), columns of W and V along */
        int best = j;
        for (k = j + 1; k < n; ++k) if (s[k] > s[best]) best = k;
        if (best != j) {
            mg_real t = s[j]; s[j] = s[best]; s[best] = t;
            for (i = 0; i < n; ++i) {
                t = W[i + n * j]; W[i + n * j] = W[i + n * best]; W[i + n * best] = t;
                t = V[i + n * j]; V[i + n * j] = V[i + n * best]; V[i + n * best] = t;
            }
        }
    }
    /* U = W diag(1/s); null directions completed by Gram-Schmidt. The sort put the null
       columns last, so every column k < j of U is already set and orthonormal. */
    for (j = 0; j < n; ++j) {
        if (s[j] > MG_RDF(1e-15, 1e-6) * scale * n) {
            for (i = 0; i < n; ++i) U[i + n * j] = W[i + n * j] / s[j];
        } else {
            /* the unit vector e_b whose residual after projecting out U_0..U_j-1 is the
               largest: the residuals' squares 1 - sum_k U[e, k]^2 sum to n - j >= 1 over
               e, so the largest is >= 1/n and |residual| >= 1/sqrt(n). Projected twice
               (the second pass removes what rounding left of the first), then normalised */
            int e_, b = 0, pass;
            mg_real best = -1, nrm = 0;
            for (e_ = 0; e_ < n; ++e_) {
                mg_real r = 1;
                for (k = 0; k < j; ++k) r -= U[e_ + n * k] * U[e_ + n * k];
                if (r > best) { best = r; b = e_; }
            }
            for (i = 0; i < n; ++i) U[i + n * j] = i == b;
            for (pass = 0; pass < 2; ++pass)
                for (k = 0; k < j; ++k) {
                    mg_real d = 0;
                    for (i = 0; i < n; ++i) d += U[i + n * k] * U[i + n * j];
                    for (i = 0; i < n; ++i) U[i + n * j] -= d * U[i + n * k];
                }
            for (i = 0; i < n; ++i) nrm += U[i + n * j] * U[i + n * j];
            nrm = mg_sqrt(nrm);
            for (i = 0; i < n; ++i) U[i + n * j] /= nrm;
        }
    }
    for (j = 0; j < n; ++j) s[j] = mg_ldexp(s[j], e); /* finite: checked above */
    return MG_OK;
}

int mg_clamped_inverse(int n, const mg_real *A, mg_real s_min, mg_real *Ainv, int *clamped,
                       mg_real *work) {
    mg_real *U, *V, *s, *w;
    int i, j, k, st, c = 0;
    if (n <= 0 || !A || !Ainv || !work) return MG_E_ARG;
    if (!mg_all_finite(&s_min, 1)) return MG_E_NONFINITE;
    if (!(s_min > 0)) return MG_E_ARG;
    /* work = U (n^2) | V (n^2) | s (n) | mg_svd's scratch (n^2) */
    U = work; V = work + n * n; s = work + 2 * n * n; w = work + 2 * n * n + n;
    if ((st = mg_svd(n, A, U, s, V, w))) return st;
    for (k = 0; k < n; ++k) if (s[k] < s_min) { s[k] = s_min; ++c; } /* now s >= s_min > 0 */
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) {
            mg_real acc = 0;
            for (k = 0; k < n; ++k) acc += V[i + n * k] * U[j + n * k] / s[k]; /* V S^-1 U^T */
            Ainv[i + n * j] = acc;
        }
    if (clamped) *clamped = c;
    return MG_OK;
}
