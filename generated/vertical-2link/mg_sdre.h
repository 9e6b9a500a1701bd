/* mg_sdre.h - stabilising solution of the Q = 0 Riccati (Bernoulli) equation
 *
 *     P A + A^T P - P S P = 0,    S = B B^T  (B n x m),    A - S P Hurwitz,
 *
 * freestanding (no LAPACK, no malloc); docs/theory.md sections 4.1 (the equation) and 4.3
 * (the solver). With Q = 0, P lives on the unstable part of A: let Z2 (n x r, orthonormal)
 * span the orthogonal complement of A's stable invariant subspace, i.e. the left
 * eigenvectors of the r eigenvalues with Re > delta, and T22 = Z2^H A Z2. Then
 * P = Re(Z2 Y^-1 Z2^H), Y solving the r x r Lyapunov equation
 * T22 Y + Y T22^H = Z2^H S Z2. The closed loop A - S P then has the stable eigenvalues of
 * A and the mirror images -conj(lambda) of the unstable ones. Newton-Kleinman is not used:
 * with Q = 0 it has non-stabilising fixed points.
 *
 * How Z2 and Y are found (details and bounds: the opening comment of mg_sdre.c):
 *   main path (r <= 8): the eigenvalues by real Hessenberg reduction + Francis
 *     double-shift QR, a left eigenvector of each unstable one by inverse iteration on the
 *     Hessenberg form (O(n^2) each), checked by its residual with A, orthonormalised into
 *     Z2; Y by substitution on T22 = Z2^H A Z2, lower triangular for this basis;
 *   fallback (r > 8, or a check refusing the vectors): an ordered complex Schur form
 *     A = Z T Z^H, stable eigenvalues first by adjacent swaps, Z2 its last r columns,
 *     Y by back substitution on the triangular T22.
 *
 * Eigenvalues with Re <= delta count as stable (P ignores them). delta must be >= 0 (the
 * default is 1e-6 s^-1, docs/theory.md section 4.2): a negative one would count
 * eigenvalues with Re in (delta, 0] as unstable, for which the Lyapunov equation can be
 * singular, and is rejected with MG_E_ARG, as mg_mtip does. An unstable mode that B
 * cannot reach makes Y singular and the call returns MG_E_SINGULAR.
 *
 * Sources: runtime_c/mg_sdre.c and runtime_c/mg_linalg.c. */
#ifndef MG_SDRE_H
#define MG_SDRE_H

#include <stddef.h>
#include "mg_model.h"
#include "mg_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* doubles of workspace mg_care0 needs for state dimension n >= 1 and m >= 1 inputs:
 * 14 n^2 + 9 n + 2 n m */
size_t mg_care0_work_size(int n, int m);

/* A: n x n, B: n x m (column-major, not modified). P: n x n output (symmetric, positive
 * semi-definite, rank r). rank (may be NULL): r, the number of eigenvalues of A with
 * Re > delta. work: n_work >= mg_care0_work_size(n, m) doubles, scratch.
 * Returns MG_OK (r == 0 gives P = 0 exactly, also when the fallback's recount on the
 * Schur diagonal finds no eigenvalue above delta), or
 *   MG_E_ARG        n <= 0, m <= 0, A, B, P, work NULL, or delta < 0;
 *   MG_E_WORKSPACE  n_work too small;
 *   MG_E_NONFINITE  A, B or delta not finite (or the Schur form overflowing);
 *   MG_E_ITERATION  a QR iteration reached its bound without converging;
 *   MG_E_SINGULAR   Y is not positive definite: an unstable mode B cannot reach (a
 *                   Cholesky pivot of Y below 1e-13 max(max Y_ii, max|B|^2 / max|A|));
 *   MG_E_DIVERGED   the computed P is not finite.
 * On every error P and *rank are left unchanged. */
int mg_care0(int n, int m, const mg_real *A, const mg_real *B, mg_real delta, mg_real *P,
             int *rank, mg_real *work, size_t n_work);

/* Eigenvalues of A (n x n, not modified; real and imaginary parts in wr, wi, n each) by
 * the main path's first pass, Hessenberg reduction + Francis double-shift QR; for
 * diagnostics and tests. Order: as deflated from the bottom of the Hessenberg matrix (not
 * sorted); a complex pair is adjacent, negative imaginary part first. work: n_work >=
 * n^2 + n doubles. Returns MG_OK, MG_E_ARG (n <= 0 or a NULL pointer), MG_E_WORKSPACE,
 * MG_E_NONFINITE (A not finite) or MG_E_ITERATION (an eigenvalue needed more than 60
 * double-shift sweeps); wr and wi are written only on MG_OK. */
int mg_eigenvalues(int n, const mg_real *A, mg_real *wr, mg_real *wi, mg_real *work,
                   size_t n_work);

#ifdef __cplusplus
}
#endif

#endif /* MG_SDRE_H */
