/* mg_eigbatch.c - see mg_eigbatch.h. */
#include "mg_eigbatch.h"
#include "mg_sdre.h"
#include "mg_status.h"

int mg_eigenvalues_batch(long K, int n, const mg_real *A, mg_real *wr, mg_real *wi,
                         int *status, mg_real *work, size_t n_work) {
    long k;
    size_t nn;
    if (K < 0 || n <= 0 || !A || !wr || !wi || !status || !work) return MG_E_ARG;
    nn = (size_t)n * (size_t)n;
    if (n_work < nn + (size_t)n) return MG_E_WORKSPACE;
    for (k = 0; k < K; ++k)
        status[k] = mg_eigenvalues(n, A + (size_t)k * nn, wr + (size_t)k * (size_t)n,
                                   wi + (size_t)k * (size_t)n, work, n_work);
    return MG_OK;
}
