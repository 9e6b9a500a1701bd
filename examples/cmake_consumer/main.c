/* A program outside the generated folder linking an installed modelgen package: the
 * model (its descriptor and generated functions) and the runtimes (here mg_linalg's
 * Cholesky and the feedforward table of mg_ff) all come from lib<MODEL>.a.
 *
 * Built by this folder's CMakeLists.txt, or by hand with pkg-config:
 *   cc -std=c99 -DMODEL=thesis_3dof -DMODEL_UC=THESIS_3DOF \
 *      -DMODEL_HEADER='"thesis_3dof_model.h"' main.c $(pkg-config --cflags --libs thesis_3dof)
 *
 * It prints the package's identity, then M(q)^-1 (1,1) at q_i = 0.1 (i + 1) (i = 0 ... n_q-1,
 * SI units) and the modified-tip feedforward's workspace size; exit status 0 when every
 * call succeeded. */
#include <stdio.h>

#include MODEL_HEADER
#include "mg_ff.h"
#include "mg_linalg.h"
#include "mg_status.h"

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define DESCRIPTOR CAT(MODEL, _model)
#define NQ CAT(MODEL_UC, _N_Q)

int main(void) {
    const mg_model *m = &DESCRIPTOR;
    static mg_real q[NQ], M[NQ * NQ], x[NQ], w[CAT(MODEL_UC, _SZ_W) + 1];
    static mg_int iw[CAT(MODEL_UC, _SZ_IW) + 1];
    const mg_real *arg[CAT(MODEL_UC, _SZ_ARG) + 1];
    mg_real *res[CAT(MODEL_UC, _SZ_RES) + 1];
    const mg_ff_method *ff;
    mg_worksize ws;
    int i, st;

    printf("model %s modelgen %s digest %s\n", CAT(MODEL_UC, _MODEL_NAME),
           CAT(MODEL_UC, _MODELGEN_VERSION), CAT(MODEL_UC, _MODEL_DIGEST));
    for (i = 0; i < NQ; ++i) q[i] = (mg_real)(0.1 * (i + 1));
    arg[0] = q;
    res[0] = M;
    if (m->mass.eval(arg, res, iw, w, 0) != 0) {
        fprintf(stderr, "mass evaluation failed\n");
        return 1;
    }
    st = mg_chol(NQ, M);
    if (st != MG_OK) {
        fprintf(stderr, "mg_chol: %s\n", mg_status_str(st));
        return 1;
    }
    for (i = 0; i < NQ; ++i) x[i] = 0;
    x[0] = 1;
    mg_chol_solve(NQ, M, x);
    printf("minv11 %.17g\n", (double)x[0]);
    ff = mg_ff_find("modified-tip");
    if (ff == NULL) {
        fprintf(stderr, "modified-tip not in the feedforward table\n");
        return 1;
    }
    ws = ff->work_size(m);
    printf("ff %s work %lu reals %lu ints\n", ff->name, (unsigned long)ws.n_real,
           (unsigned long)ws.n_int);
    return 0;
}
