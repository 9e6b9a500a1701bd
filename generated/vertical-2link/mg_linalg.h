/* mg_linalg.h - the small dense linear algebra the runtimes need (column-major:
 * entry (i, j) of an n-row matrix X is X[i + n j]).
 *
 * Sources: runtime_c/mg_linalg.c alone (it also defines mg_status_str of mg_status.h).
 * No allocation: every routine works in place or in caller-provided arrays. These are
 * internal building blocks: no argument checks (the callers pass n >= 1 and arrays of the
 * sizes stated), and the input arrays must not alias the outputs unless "in place" says so.
 * Algorithms, costs and iteration bounds: the opening comment of mg_linalg.c. */
#ifndef MG_LINALG_H
#define MG_LINALG_H

#include "mg_model.h"

#ifdef __cplusplus
extern "C" {
#endif

/* LU with partial pivoting P A = L U of the n x n matrix A (leading dimension n), in
 * place: L (unit diagonal, not stored) below the diagonal, U on and above; piv (n entries)
 * the row swapped with row k at step k. Returns MG_OK, or MG_E_SINGULAR when an entry is
 * not finite or above 1e300 in magnitude, when A = 0 (A and piv untouched in those cases),
 * or when a pivot is <= 1e-14 max |A| (badly conditioned; A and piv are then partly
 * overwritten: callers factor a copy). */
int mg_lu(int n, mg_real *A, mg_int *piv);
/* b (n) <- A^-1 b from mg_lu's LU and piv (after a successful mg_lu; cannot fail). */
void mg_lu_solve(int n, const mg_real *LU, const mg_int *piv, mg_real *b);

/* Cholesky A = L L^T in place: reads the diagonal and lower triangle only, writes L there,
 * leaves the strict upper triangle untouched. Returns MG_OK, or MG_E_SINGULAR when a pivot
 * is not positive, is 1e300 or more, or is NaN (A not positive definite or not finite);
 * the columns before the failing one are then already overwritten. */
int mg_chol(int n, mg_real *A);
/* b (n) <- (L L^T)^-1 b, reading the lower triangle of L only (after a successful mg_chol). */
void mg_chol_solve(int n, const mg_real *L, mg_real *b);

/* Eigen-decomposition of a symmetric n x n matrix by cyclic Jacobi rotations:
 * A (both triangles read and symmetrised, (A + A^T) / 2) is destroyed, w (n) receives
 * the eigenvalues in ascending order, V (n x n) the orthonormal eigenvectors as columns;
 * |A V - V diag(w)| is of the order n eps |A|. Returns MG_OK, MG_E_NONFINITE on
 * non-finite input (A, w, V untouched), MG_E_ITERATION when an off-diagonal entry is
 * still above eps max|A| after MG_SYM_EIG_SWEEPS = 100 sweeps (a compile-time macro, for
 * tests), or MG_E_DIVERGED when an eigenvalue exceeds DBL_MAX (entries near DBL_MAX / n);
 * on these two w is untouched, A and V hold intermediate values. */
int mg_sym_eig(int n, mg_real *A, mg_real *w, mg_real *V);

/* C = alpha A B + beta C with A m x k, B k x n (all column-major, tight). With beta == 0
 * C is not read (it may hold garbage). An entry alpha B[l, j] == 0 skips column l of A, so
 * a non-finite A entry facing an exact zero does not reach C (unlike reference BLAS). */
void mg_gemm(int m, int n, int k, mg_real alpha, const mg_real *A, const mg_real *B,
             mg_real beta, mg_real *C);
/* y = alpha A x + beta y, A m x n; beta == 0 and zero x entries as in mg_gemm. */
void mg_gemv(int m, int n, mg_real alpha, const mg_real *A, const mg_real *x, mg_real beta,
             mg_real *y);

/* 1 when all n entries of x are finite (n <= 0: 1), 0 when one is NaN or infinite. */
int mg_all_finite(const mg_real *x, int n);

#ifdef __cplusplus
}
#endif

#endif /* MG_LINALG_H */
