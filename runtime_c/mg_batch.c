/* mg_batch.c - see mg_batch.h. A loop over states around CasADi's calling convention:
 * the argument and result pointer arrays are rebuilt per state (cheap: a few pointers),
 * nothing is copied. */
#include "mg_batch.h"
#include "mg_status.h"

int mg_eval_batch(const mg_function *f, long K, const mg_real *const *in,
                  const long *in_stride, mg_real *const *out, const long *out_stride,
                  mg_int *iw, mg_real *w, long *done) {
    const mg_real *arg[MG_BATCH_MAX];
    mg_real *res[MG_BATCH_MAX];
    long k;
    int j;
    if (!f || !f->eval || !in || !in_stride || !out || !out_stride || !done || K < 0)
        return MG_E_ARG;
    if (f->n_in > MG_BATCH_MAX || f->n_out > MG_BATCH_MAX || f->sz_arg > MG_BATCH_MAX ||
        f->sz_res > MG_BATCH_MAX)
        return MG_E_ARG;
    *done = 0;
    for (j = 0; j < MG_BATCH_MAX; ++j) { arg[j] = 0; res[j] = 0; }
    for (k = 0; k < K; ++k) {
        for (j = 0; j < f->n_in; ++j) arg[j] = in[j] + k * in_stride[j];
        for (j = 0; j < f->n_out; ++j) res[j] = out[j] + k * out_stride[j];
        if (f->eval(arg, res, iw, w, 0)) return MG_E_MODEL;
        *done = k + 1;
    }
    return MG_OK;
}
