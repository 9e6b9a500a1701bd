/* mg_batch.h - one generated function evaluated at many states in one call.
 *
 * For callers that evaluate a model at thousands of states (Python studies, maps,
 * linearisations), so the per-state cost is the generated code's and not the caller's
 * call overhead. Needs mg_batch.c (and the model's own sources).
 *
 * Input j of state k is read at in[j] + k * in_stride[j], output i of state k is written
 * at out[i] + k * out_stride[i] (strides in doubles; a stride of 0 broadcasts one input to
 * every state). iw, w: the function's work arrays (sz_iw, sz_w). Returns MG_OK, MG_E_ARG
 * (NULL pointers, K < 0, more than MG_BATCH_MAX inputs or outputs), or MG_E_MODEL at the
 * first state whose evaluation fails, with *done = the states completed. */
#ifndef MG_BATCH_H
#define MG_BATCH_H

#include "mg_model.h"

#ifdef __cplusplus
extern "C" {
#endif

#define MG_BATCH_MAX 16

int mg_eval_batch(const mg_function *f, long K, const mg_real *const *in,
                  const long *in_stride, mg_real *const *out, const long *out_stride,
                  mg_int *iw, mg_real *w, long *done);

#ifdef __cplusplus
}
#endif

#endif /* MG_BATCH_H */
