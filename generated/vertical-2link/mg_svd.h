/* mg_svd.h - singular values of small square matrices (one-sided Jacobi) and the
 * thesis' fix for a nearly singular d: raise every singular value below s_min to s_min
 * (docs/theory.md section 4.2, step 2).
 *
 * Sources: runtime_c/mg_svd.c and runtime_c/mg_linalg.c. No allocation; the method,
 * its cost and its sweep bound are in the opening comment of mg_svd.c. */
#ifndef MG_SVD_H
#define MG_SVD_H

#include "mg_model.h"
#include "mg_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A = U diag(s) V^T for n x n A (column-major, not modified); U, V (n x n) orthogonal,
 * s (n) >= 0 descending. Columns of U for zero singular values (s_j <= 1e-15 n max|A|)
 * are completed to an orthonormal basis (any n, see mg_svd.c).
 * work: n*n doubles, scratch. Returns MG_OK, MG_E_ARG (n <= 0 or a NULL pointer) or
 * MG_E_NONFINITE (A not finite) - U, s, V untouched then -, MG_E_ITERATION (the columns
 * still not orthogonal after the sweep bound, MG_SVD_SWEEPS = 60 unless defined at
 * compile time) or MG_E_DIVERGED (a singular value above DBL_MAX: entries near DBL_MAX);
 * on these two U and s are untouched but V, the rotations' accumulator, is overwritten. */
int mg_svd(int n, const mg_real *A, mg_real *U, mg_real *s, mg_real *V, mg_real *work);

/* Ainv = V diag(1 / max(s, s_min)) U^T, the inverse of A with its singular values
 * clamped from below; *clamped (may be NULL) counts the raised ones. work: 3 n^2 + n
 * doubles, scratch. Returns MG_E_ARG (n <= 0, A, Ainv or work NULL, s_min <= 0),
 * MG_E_NONFINITE (s_min NaN or infinite), otherwise mg_svd's status; Ainv (n x n) and
 * *clamped are written only on MG_OK. */
int mg_clamped_inverse(int n, const mg_real *A, mg_real s_min, mg_real *Ainv, int *clamped,
                       mg_real *work);

#ifdef __cplusplus
}
#endif

#endif /* MG_SVD_H */
