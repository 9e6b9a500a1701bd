/* test_bounds.c - the iteration bounds of runtime_c that tests/c/test_numerics.c does not
 * reach: the Newton IKs of mg_rigid.c (MG_RIGID_IK_ITER, square robots without a
 * closed-form IK; MG_RIGID_RED_ITER, redundant robots) and the pass bound of the
 * stable-first Schur reordering in mg_sdre.c (MG_SCHUR_ORDER_PASSES).
 *
 * Compiled by tests/test_bounds.py twice against two generated models (thesis_3dof and
 * bounds_red, thesis-3dof with a position output: 3 joints, 2 outputs): with the normal
 * bounds every case must converge (and the IKs reproduce the target); with tiny bounds
 * (-DMG_RIGID_IK_ITER=1 -DMG_RIGID_RED_ITER=1 -DMG_SCHUR_ORDER_PASSES=0) every case must
 * return its documented status with the outputs untouched. One line per case:
 *   <case> <status> <ok>      ok: 1 when the case's own checks (untouched, accuracy) held */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "mg_rigid.h"
#include "mg_sdre.h"
#include "thesis_3dof_model.h"
#include "bounds_red_model.h"

#define SENT 12345.0

static mg_real rw[1 << 16];
static mg_int iw[1 << 10];

/* the rigid fk of model m at th into p */
static int rigid_fk(const mg_model *m, const mg_real *th, mg_real *p) {
    static mg_real w[1 << 12];
    static mg_int i[1 << 8];
    const mg_real *arg[4] = {th, 0, 0, 0};
    mg_real *res[4] = {p, 0, 0, 0};
    return m->rigid_fk.eval(arg, res, i, w, 0);
}

/* one mg_rigid step from theta0 to the target fk(theta0 + delta): status, and whether
   theta_d reproduces the target (status 0) or theta_d stayed the sentinel (status != 0) */
static void ik_case(const char *name, const mg_model *m) {
    mg_rigid s;
    mg_real th0[8], th1[8], p[8], pd[8] = {0}, pdd[8] = {0}, tau[8], thd[8], pff[8];
    mg_real th[8], pc[8];
    mg_worksize ws = mg_rigid_work_size(m);
    int N = m->n_joints, no = m->n_out, i, st, ok = 1;
    for (i = 0; i < N; ++i) {
        th0[i] = MG_R(0.3) + MG_R(0.2) * i;
        th1[i] = th0[i] + (i % 2 ? -MG_R(0.05) : MG_R(0.05));
        th[i] = (mg_real)SENT;
    }
    if (ws.n_real > sizeof rw / sizeof rw[0] || ws.n_int > sizeof iw / sizeof iw[0] ||
        rigid_fk(m, th1, p) != 0) {
        printf("%s setup-failed 0\n", name);
        return;
    }
    st = mg_rigid_init(&s, m, th0, rw, ws.n_real, iw, ws.n_int);
    if (st != MG_OK) {
        printf("%s init-%d 0\n", name, st);
        return;
    }
    st = mg_rigid_step(&s, p, pd, pdd, tau, th, thd, pff);
    if (st == MG_OK) {
        /* the target reached: fk(theta_d) = p, and (square robot) theta_d = th1 */
        if (rigid_fk(m, th, pc) != 0) ok = 0;
        for (i = 0; i < no; ++i) ok &= fabs((double)(pc[i] - p[i])) <= 1e-9;
        if (no == N)
            for (i = 0; i < N; ++i) ok &= fabs((double)(th[i] - th1[i])) <= 1e-9;
    } else {
        for (i = 0; i < N; ++i) ok &= th[i] == (mg_real)SENT;
    }
    printf("%s %d %d\n", name, st, ok);
}

/* mg_care0 with 9 unstable eigenvalues (more than the main path's 8: the ordered Schur
   fallback runs, and with it the reordering) */
static void schur_case(void) {
    enum { n = 10, m = 1 };
    mg_real A[n * n], B[n * m], P[n * n];
    static mg_real work[4096];
    int i, j, rank = -7, st, ok = 1;
    const mg_real lam[n] = {-1, 1, 2, 3, 4, 5, 6, 7, 8, 9};
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) A[i + n * j] = i == j ? lam[i] : (i < j ? MG_R(0.3) : 0);
    for (i = 0; i < n; ++i) B[i] = 1;
    for (i = 0; i < n * n; ++i) P[i] = (mg_real)SENT;
    if (mg_care0_work_size(n, m) > sizeof work / sizeof work[0]) {
        printf("schur_order setup-failed 0\n");
        return;
    }
    st = mg_care0(n, m, A, B, MG_R(1e-6), P, &rank, work, sizeof work / sizeof work[0]);
    if (st == MG_OK) {
        ok = rank == 9;
        for (i = 0; i < n * n; ++i) ok &= isfinite((double)P[i]) && P[i] == P[(i / n) + n * (i % n)];
    } else {
        ok = rank == -7;
        for (i = 0; i < n * n; ++i) ok &= P[i] == (mg_real)SENT;
    }
    printf("schur_order %d %d\n", st, ok);
}

int main(void) {
    mg_model square = thesis_3dof_model;
    square.rigid_ik.eval = NULL; /* force the Newton IK of a square robot */
    ik_case("square_ik", &square);
    ik_case("redundant_ik", &bounds_red_model);
    schur_case();
    return 0;
}
