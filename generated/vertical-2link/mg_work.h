/* mg_work.h - carving a runtime's arrays out of the caller's workspace.
 *
 * Each runtime lays out its arrays with one function run twice: once with a counting
 * arena (base pointers NULL) to answer the size query, once for real at init.
 *
 * Header only (static inline functions): no runtime_c source is needed for it. */
#ifndef MG_WORK_H
#define MG_WORK_H

#include <stddef.h>
#include "mg_model.h"
#include "mg_status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    size_t n_real;   /* doubles */
    size_t n_int;    /* mg_int */
} mg_worksize;

typedef struct {
    mg_real *r; mg_int *i;
    size_t cap_r, cap_i, used_r, used_i;
} mg_arena;

/* n doubles from the arena; NULL while counting or when the workspace is exhausted. The
 * request is counted in used_r either way, so after the whole layout mg_arena_ok says
 * whether everything fitted and used_r, used_i are the sizes needed. */
static inline mg_real *mg_take(mg_arena *a, size_t n) {
    mg_real *p = (a->r && a->used_r + n <= a->cap_r) ? a->r + a->used_r : NULL;
    a->used_r += n;
    return p;
}

/* the same for n mg_int */
static inline mg_int *mg_take_int(mg_arena *a, size_t n) {
    mg_int *p = (a->i && a->used_i + n <= a->cap_i) ? a->i + a->used_i : NULL;
    a->used_i += n;
    return p;
}

static inline int mg_arena_ok(const mg_arena *a) {
    return a->used_r <= a->cap_r && a->used_i <= a->cap_i;
}

/* Calls a generated function (mem 0); MG_OK, or MG_E_MODEL if it is missing (eval NULL)
 * or returns non-zero. arg, res, iw, w must be as large as f's sz_* say. */
static inline int mg_call(const mg_function *f, const mg_real **arg, mg_real **res, mg_int *iw,
                   mg_real *w) {
    if (!f->eval) return MG_E_MODEL;
    return f->eval(arg, res, iw, w, 0) ? MG_E_MODEL : MG_OK;
}

#ifdef __cplusplus
}
#endif

#endif /* MG_WORK_H */
