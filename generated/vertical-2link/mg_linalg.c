/* mg_linalg.c - dense kernels for small matrices (n up to a few tens), column-major.
 *
 * mg_lu      right-looking Gaussian elimination with partial pivoting (row swaps applied
 *            to whole rows, so the factors are those of P A), 2/3 n^3 flops. Safeguard: a
 *            pivot at or below 1e-14 times the largest entry of A rejects the matrix as
 *            singular: such a pivot means a condition number near 1/eps, where the
 *            solution would carry no reliable digit.
 * mg_chol    left-looking Cholesky, column by column, n^3/3 flops; a non-positive pivot
 *            means "not positive definite".
 * mg_sym_eig cyclic Jacobi: sweep over all pairs (k, j), k < j, each rotation zeroing
 *            A[k, j] exactly (smaller-angle root for tan, |angle| <= pi/4, diagonal
 *            updated by formula), about 6 n^3 flops per sweep with V accumulated;
 *            quadratically convergent (3-8 sweeps on random symmetric matrices of order
 *            3 to 20; up to 10 with repeated eigenvalues, 14 on graded D S D matrices
 *            with entries 1e-8..1e8, the cases of tests/c/test_numerics.c). A is first
 *            symmetrised and scaled by a power of two to max|A| in [0.5, 1) (exact).
 *            Converged when every off-diagonal entry is <= eps max|A|: relative to the
 *            matrix norm and above the rounding level of the rotations, so reachable
 *            on any input; each eigenvalue is then within n eps |A| of the true one.
 *            Bound: MG_SYM_EIG_SWEEPS = 100 sweeps, then MG_E_ITERATION.
 * mg_gemm/gemv  plain loops in axpy order (the innermost loop runs down a column).
 * mg_lu's update, mg_chol's columns and the forward substitutions of mg_lu_solve and
 * mg_chol_solve also run down columns (contiguous, vectorisable); every entry receives the
 * same operations in the same order as the textbook row-oriented loops, so the results are
 * bit for bit those of the row-oriented versions.
 * No routine here allocates or keeps state; only mg_sym_eig iterates.
 * Contracts (sizes, status codes, what is overwritten on error): mg_linalg.h. */
#include <math.h>
#include "mg_linalg.h"
#include "mg_status.h"

/* mg_status.h's one function lives here because every runtime links this file */
const char *mg_status_str(int status) {
    switch (status) {
    case MG_OK: return "ok";
    case MG_E_ARG: return "bad argument";
    case MG_E_NONFINITE: return "non-finite input";
    case MG_E_SINGULAR: return "singular matrix";
    case MG_E_UNREACHABLE: return "target unreachable";
    case MG_E_DIVERGED: return "state diverged";
    case MG_E_MODEL: return "model function failed";
    case MG_E_WORKSPACE: return "workspace too small";
    case MG_E_ITERATION: return "iteration limit reached";
    case MG_E_PRECISION: return "not accurate in float: build with double";
    default: return "unknown status";
    }
}

int mg_all_finite(const mg_real *x, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (!(x[i] - x[i] == MG_R(0.0))) return 0; /* false for NaN and +-inf */
    return 1;
}

int mg_lu(int n, mg_real *A, mg_int *piv) {
    int i, j, k;
    mg_real amax = MG_R(0.0);
    for (i = 0; i < n * n; ++i) { /* read-only pass: A untouched when it fails */
        mg_real a = mg_fabs(A[i]);
        if (!(a <= MG_RDF(1e300, 1e30))) return MG_E_SINGULAR; /* NaN compares false, inf > 1e300 */
        if (a > amax) amax = a;
    }
    if (amax == MG_R(0.0)) return MG_E_SINGULAR;
    for (k = 0; k < n; ++k) {
        int p = k;
        mg_real best = mg_fabs(A[k + n * k]);
        for (i = k + 1; i < n; ++i)
            if (mg_fabs(A[i + n * k]) > best) { best = mg_fabs(A[i + n * k]); p = i; }
        /* relative to the original max |A|, so the test does not depend on units */
        if (!(best > MG_RDF(1e-14, 1e-6) * amax)) return MG_E_SINGULAR;
        piv[k] = p;
        if (p != k)
            for (j = 0; j < n; ++j) {
                mg_real t = A[k + n * j]; A[k + n * j] = A[p + n * j]; A[p + n * j] = t;
            }
        for (i = k + 1; i < n; ++i) A[i + n * k] /= A[k + n * k]; /* multipliers l_ik */
        /* the update column by column (contiguous, vectorisable): every entry gets the
           same single operation a_ij -= l_ik a_kj per k as row by row, so the factors are
           bit for bit those of the row-oriented loop */
        for (j = k + 1; j < n; ++j) {
            mg_real akj = A[k + n * j], *aj = A + n * j;
            const mg_real *l = A + n * k;
            for (i = k + 1; i < n; ++i) aj[i] -= l[i] * akj;
        }
    }
    return MG_OK;
}

void mg_lu_solve(int n, const mg_real *LU, const mg_int *piv, mg_real *b) {
    int i, j;
    for (i = 0; i < n; ++i) { /* b <- P b: the swaps in the order mg_lu made them */
        int p = (int)piv[i];
        if (p != i) { mg_real t = b[i]; b[i] = b[p]; b[p] = t; }
    }
    /* L y = P b, unit diagonal, column by column: b_i receives the same subtractions
       l_ij b_j in the same order (j ascending) as the row-oriented loop */
    for (j = 0; j < n; ++j) {
        mg_real bj = b[j];
        for (i = j + 1; i < n; ++i) b[i] -= LU[i + n * j] * bj;
    }
    for (i = n - 1; i >= 0; --i) { /* U x = y */
        for (j = i + 1; j < n; ++j) b[i] -= LU[i + n * j] * b[j];
        b[i] /= LU[i + n * i];
    }
}

int mg_chol(int n, mg_real *A) {
    int i, j, k;
    for (j = 0; j < n; ++j) {
        mg_real d = A[j + n * j], *aj = A + n * j;
        for (k = 0; k < j; ++k) d -= A[j + n * k] * A[j + n * k]; /* row j of L so far */
        if (!(d > MG_R(0.0)) || !(d < MG_RDF(1e300, 1e30))) return MG_E_SINGULAR; /* also catches NaN, inf */
        d = mg_sqrt(d);
        A[j + n * j] = d;
        /* column j below the diagonal, k by k (contiguous in i): each entry receives the
           subtractions l_ik l_jk in the same order (k ascending) as an inner loop over k */
        for (k = 0; k < j; ++k) {
            mg_real ljk = A[j + n * k];
            const mg_real *ak = A + n * k;
            for (i = j + 1; i < n; ++i) aj[i] -= ak[i] * ljk;
        }
        for (i = j + 1; i < n; ++i) aj[i] /= d;
    }
    return MG_OK;
}

void mg_chol_solve(int n, const mg_real *L, mg_real *b) {
    int i, j;
    for (j = 0; j < n; ++j) { /* L y = b by columns: b_i gets the l_ij y_j in j order, then / l_ii */
        mg_real yj = b[j] /= L[j + n * j];
        for (i = j + 1; i < n; ++i) b[i] -= L[i + n * j] * yj;
    }
    for (i = n - 1; i >= 0; --i) { /* L^T x = y, L^T[i, j] = L[j, i] read below the diagonal */
        for (j = i + 1; j < n; ++j) b[i] -= L[j + n * i] * b[j];
        b[i] /= L[i + n * i];
    }
}

/* 7 times the most measured (14 sweeps, the opening comment); overridable at compile
   time so that tests can reach the bound */
#ifndef MG_SYM_EIG_SWEEPS
#define MG_SYM_EIG_SWEEPS 100
#endif

int mg_sym_eig(int n, mg_real *A, mg_real *w, mg_real *V) {
    int i, j, k, sweep, e = 0;
    mg_real amax = MG_R(0.0), tol;
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    /* symmetrise (halves first: no overflow) and find max |A| */
    for (j = 0; j < n; ++j)
        for (i = j; i < n; ++i) {
            mg_real a = MG_R(0.5) * A[i + n * j] + MG_R(0.5) * A[j + n * i];
            A[i + n * j] = A[j + n * i] = a;
            if (mg_fabs(a) > amax) amax = mg_fabs(a);
        }
    /* scale by 2^-e so that max |A| is in [0.5, 1): exact (only entries below 2^-1022
       relative, far under the tolerance, lose bits), and no rotation can overflow or
       underflow whatever the units; the eigenvalues are scaled back at the end */
    if (amax > MG_R(0.0)) {
        (void)mg_frexp(amax, &e);
        for (i = 0; i < n * n; ++i) A[i] = mg_ldexp(A[i], -e);
    }
    /* an off-diagonal entry at or below eps max|A| is treated as zero: leaving all of them
       changes each eigenvalue by at most n eps max|A| <= n eps |A|_2 (Weyl), the
       backward error of the rotations themselves. Rounding in a rotation is relative to
       the off-diagonal entries it combines (the target entry is set to zero exactly,
       the diagonal updated by formula), so the tolerance is reachable on any input */
    tol = MG_EPS * mg_ldexp(amax, -e);
    for (i = 0; i < n * n; ++i) V[i] = MG_R(0.0);
    for (i = 0; i < n; ++i) V[i + n * i] = MG_R(1.0);
    for (sweep = 0;; ++sweep) {
        int rotate = 0;
        for (k = 0; k < n - 1 && !rotate; ++k)
            for (j = k + 1; j < n; ++j)
                if (mg_fabs(A[k + n * j]) > tol) { rotate = 1; break; }
        if (!rotate) break; /* converged */
        if (sweep == MG_SYM_EIG_SWEEPS) return MG_E_ITERATION; /* w untouched */
        for (k = 0; k < n - 1; ++k)
            for (j = k + 1; j < n; ++j) {
                mg_real apq = A[k + n * j], app, aqq, theta, t, c, s;
                if (!(mg_fabs(apq) > tol)) continue;
                app = A[k + n * k]; aqq = A[j + n * j];
                /* t = tan of the rotation angle, the root of t^2 + 2 theta t - 1 = 0 of
                   smaller magnitude (|angle| <= pi/4), written without cancellation;
                   |theta| <= 1 / tol ~ 1e16 after the scaling: theta^2 cannot overflow */
                theta = (aqq - app) / (MG_R(2.0) * apq);
                t = (theta >= 0 ? MG_R(1.0) : -MG_R(1.0)) / (mg_fabs(theta) + mg_sqrt(theta * theta + MG_R(1.0)));
                c = MG_R(1.0) / mg_sqrt(t * t + MG_R(1.0)); s = t * c;
                for (i = 0; i < n; ++i) { /* A <- G^T A G outside the 2 x 2 block, mirrored */
                    mg_real aik, aij;
                    if (i == k || i == j) continue;
                    aik = A[i + n * k]; aij = A[i + n * j];
                    A[i + n * k] = A[k + n * i] = c * aik - s * aij;
                    A[i + n * j] = A[j + n * i] = s * aik + c * aij;
                }
                /* the block: diagonal by the exact-arithmetic formulas, target zeroed */
                A[k + n * k] = app - t * apq;
                A[j + n * j] = aqq + t * apq;
                A[k + n * j] = A[j + n * k] = MG_R(0.0);
                for (i = 0; i < n; ++i) { /* V <- V G: columns of V stay the eigenvectors */
                    mg_real vik = V[i + n * k], vij = V[i + n * j];
                    V[i + n * k] = c * vik - s * vij;
                    V[i + n * j] = s * vik + c * vij;
                }
            }
    }
    /* |eigenvalue| <= n max|A| (scaled: <= n), so scaling back overflows only for
       entries near DBL_MAX / n: reported before w is touched */
    for (i = 0; i < n; ++i) {
        mg_real d = mg_ldexp(A[i + n * i], e);
        if (!mg_all_finite(&d, 1)) return MG_E_DIVERGED;
    }
    for (i = 0; i < n; ++i) w[i] = mg_ldexp(A[i + n * i], e);
    for (i = 1; i < n; ++i) { /* insertion sort, eigenvectors along */
        for (j = i; j > 0 && w[j - 1] > w[j]; --j) {
            mg_real t = w[j]; w[j] = w[j - 1]; w[j - 1] = t;
            for (k = 0; k < n; ++k) {
                t = V[k + n * j]; V[k + n * j] = V[k + n * (j - 1)]; V[k + n * (j - 1)] = t;
            }
        }
    }
    return MG_OK;
}

void mg_gemm(int m, int n, int k, mg_real alpha, const mg_real *A, const mg_real *B,
             mg_real beta, mg_real *C) {
    int i, j, l;
    for (j = 0; j < n; ++j) {
        /* beta == 0 must not read C (BLAS convention: garbage or NaN there is dropped) */
        for (i = 0; i < m; ++i) C[i + m * j] = beta == MG_R(0.0) ? MG_R(0.0) : beta * C[i + m * j];
        for (l = 0; l < k; ++l) {
            mg_real b = alpha * B[l + k * j];
            if (b == MG_R(0.0)) continue; /* skip exact zeros (speed; see mg_linalg.h on NaN) */
            for (i = 0; i < m; ++i) C[i + m * j] += A[i + m * l] * b; /* C_j += A_l b */
        }
    }
}

void mg_gemv(int m, int n, mg_real alpha, const mg_real *A, const mg_real *x, mg_real beta,
             mg_real *y) {
    int i, j;
    for (i = 0; i < m; ++i) y[i] = beta == MG_R(0.0) ? MG_R(0.0) : beta * y[i];
    for (j = 0; j < n; ++j) {
        mg_real b = alpha * x[j];
        if (b == MG_R(0.0)) continue;
        for (i = 0; i < m; ++i) y[i] += A[i + m * j] * b;
    }
}
