/* mg_linalg.h - the small dense linear algebra the runtimes need (column-major).
 * No allocation: every routine works in place or in caller-provided arrays. */
#ifndef MG_LINALG_H
#define MG_LINALG_H

#include "mg_model.h"

/* LU with partial pivoting of the n x n matrix A (leading dimension n), in place.
 * Returns MG_E_SINGULAR when a pivot is zero or the matrix is badly conditioned
 * (|pivot| <= 1e-14 max |A|) or not finite. */
int mg_lu(int n, double *A, mg_int *piv);
void mg_lu_solve(int n, const double *LU, const mg_int *piv, double *b);

/* Cholesky A = L L^T in place (lower triangle); MG_E_SINGULAR if not positive definite. */
int mg_chol(int n, double *A);
void mg_chol_solve(int n, const double *L, double *b);

/* Eigen-decomposition of a symmetric n x n matrix by cyclic Jacobi rotations:
 * A is destroyed, w receives the eigenvalues in ascending order, V (n x n) the
 * orthonormal eigenvectors as columns. Returns MG_E_NONFINITE on non-finite input. */
int mg_sym_eig(int n, double *A, double *w, double *V);

/* C = alpha A B + beta C with A m x k, B k x n (all column-major, tight). */
void mg_gemm(int m, int n, int k, double alpha, const double *A, const double *B,
             double beta, double *C);
/* y = alpha A x + beta y, A m x n */
void mg_gemv(int m, int n, double alpha, const double *A, const double *x, double beta,
             double *y);

int mg_all_finite(const double *x, int n);

#endif /* MG_LINALG_H */
