/* mg_eigbatch.h - eigenvalues of many small real matrices in one call.
 *
 * For studies that test thousands of small matrices for stability (the mu_max maps of
 * modelgen/studies/stability.py): the per-matrix cost is mg_eigenvalues' (Hessenberg
 * reduction + Francis double-shift QR, mg_sdre.h) and not the caller's call overhead.
 * Needs mg_eigbatch.c, mg_sdre.c and mg_linalg.c. */
#ifndef MG_EIGBATCH_H
#define MG_EIGBATCH_H

#include <stddef.h>
#include "mg_model.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Matrix k (n x n, column-major) is A[k n^2 .. (k+1) n^2); its eigenvalues go to
 * wr[k n ..], wi[k n ..] and mg_eigenvalues' status to status[k] (on a non-zero status
 * that matrix's wr, wi are left as they were; the batch goes on). work: n_work >= n^2 + n.
 * Returns MG_OK, or MG_E_ARG (K < 0, n <= 0, a NULL pointer) / MG_E_WORKSPACE before
 * touching any output. */
int mg_eigenvalues_batch(long K, int n, const mg_real *A, mg_real *wr, mg_real *wi,
                         int *status, mg_real *work, size_t n_work);

#ifdef __cplusplus
}
#endif

#endif /* MG_EIGBATCH_H */
