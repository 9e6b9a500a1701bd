/* mg_sdre.h - stabilising solution of the Q = 0 Riccati (Bernoulli) equation
 *
 *     P A + A^T P - P S P = 0,    S = B B^T  (B n x m),    A - S P Hurwitz,
 *
 * freestanding (no LAPACK, no malloc). With Q = 0, P lives on the unstable part of A:
 * an ordered complex Schur form A = Z T Z^H with the stable eigenvalues (Re <= delta)
 * first splits T = [[T11, T12], [0, T22]], T22 holding the r unstable ones; then
 * P = Re(Z2 Y^-1 Z2^H) with Y solving the small triangular Lyapunov equation
 * T22 Y + Y T22^H = Z2^H S Z2. The closed loop A - S P then has the stable eigenvalues
 * of A and the mirror images -conj(lambda) of the unstable ones. Newton-Kleinman is not
 * used: with Q = 0 it has non-stabilising fixed points.
 *
 * Eigenvalues with Re <= delta count as stable (P ignores them); an unstable mode that
 * B cannot reach makes Y singular and the call returns MG_E_SINGULAR. */
#ifndef MG_SDRE_H
#define MG_SDRE_H

#include <stddef.h>
#include "mg_status.h"

/* doubles of workspace mg_care0 needs for state dimension n and m inputs */
size_t mg_care0_work_size(int n, int m);

/* A: n x n, B: n x m (column-major). P: n x n output (symmetric, positive semi-definite).
 * rank (may be NULL): number of unstable eigenvalues of A = rank of P.
 * On error P is left unchanged. */
int mg_care0(int n, int m, const double *A, const double *B, double delta, double *P,
             int *rank, double *work, size_t n_work);

/* Eigenvalues of A (real and imaginary parts, n each), via the same Schur form;
 * for diagnostics and tests. */
int mg_eigenvalues(int n, const double *A, double *wr, double *wi, double *work,
                   size_t n_work);

#endif /* MG_SDRE_H */
