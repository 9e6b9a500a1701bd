/* mg_svd.h - singular values of small square matrices (one-sided Jacobi) and the
 * thesis' fix for a nearly singular d: raise every singular value below s_min to s_min. */
#ifndef MG_SVD_H
#define MG_SVD_H

#include "mg_status.h"

/* A = U diag(s) V^T for n x n A (column-major); U, V orthogonal, s >= 0 descending.
 * work: n*n doubles. */
int mg_svd(int n, const double *A, double *U, double *s, double *V, double *work);

/* Ainv = V diag(1 / max(s, s_min)) U^T, the inverse of A with its singular values
 * clamped from below; *clamped (may be NULL) counts the raised ones. work: 3 n^2 + n. */
int mg_clamped_inverse(int n, const double *A, double s_min, double *Ainv, int *clamped,
                       double *work);

#endif /* MG_SVD_H */
