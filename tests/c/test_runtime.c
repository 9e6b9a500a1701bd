/* test_runtime.c - runtime_c conventions, checked in C (run under ASan/UBSan by pytest):
 * status codes for bad input, outputs and state untouched on error, recovery, workspace
 * bounds, no NaN out. Linked with the thesis-3dof (MODEL) generated model. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "thesis_3dof_model.h"
#include "mg_loop.h"
#include "mg_mtip.h"
#include "mg_rigid.h"

#define M (&thesis_3dof_model)
#define NQ THESIS_3DOF_N_Q
#define RW 8192
#define IW 64

static int npass, nfail;
static void check(int ok, const char *what) {
    printf("%-62s %s\n", what, ok ? "ok" : "FAIL");
    if (ok) ++npass; else ++nfail;
}

static double rw[RW], rw2[RW], D[NQ * NQ], dw[2 * NQ * NQ + NQ];
static mg_int iw[IW], iw2[IW];

int main(void) {
    const double th0[3] = {0.95164408133278822, -0.42018823148253032, -0.53145584985025796};
    double p[3] = {0.904, 0.668, 0.0}, pd[3] = {0, -0.01, 0}, pdd[3] = {0, -0.1, 0};
    double tau[3], th[3], thd[3], pff[3], q[NQ], v[NQ], q2[NQ], v2[NQ];
    double sent[3] = {-7, -7, -7};
    mg_mtip ff, ff2;
    mg_rigid rg;
    mg_loop lo;
    mg_mtip_params mp;
    mg_worksize ws = mg_mtip_work_size(M);
    const double nan = strtod("nan", NULL), inf = strtod("inf", NULL);
    const double Kp[3] = {125, 75, 60}, Kd[3] = {100, 50, 25};
    mg_loop_params lp;
    int st, i, k, finite = 1;

    check(mg_damping(M, 0.03, 0, 0.01, D, dw, sizeof dw / sizeof dw[0]) == MG_OK, "mg_damping ok");
    check(mg_damping(M, -1, 0, 0.01, D, dw, sizeof dw / sizeof dw[0]) == MG_E_ARG, "mg_damping rejects d < 0");
    check(mg_damping(M, 0.03, 0, 0.01, D, dw, 3) == MG_E_WORKSPACE, "mg_damping small workspace");
    mg_damping(M, 0.03, 0, 0.01, D, dw, sizeof dw / sizeof dw[0]);
    mp.mu = 0.75; mp.lambda = 30; mp.D = D; mp.Ts = 1e-3;
    /* init argument checks */
    check(mg_mtip_init(NULL, M, &mp, th0, rw, RW, iw, IW) == MG_E_ARG, "init: NULL state");
    check(mg_mtip_init(&ff, M, &mp, th0, rw, ws.n_real - 1, iw, IW) == MG_E_WORKSPACE,
          "init: workspace one double short");
    check(mg_mtip_init(&ff, M, &mp, th0, rw, ws.n_real, iw, ws.n_int) == MG_OK,
          "init: exact workspace size is enough");
    mp.mu = 1.5;
    check(mg_mtip_init(&ff, M, &mp, th0, rw, RW, iw, IW) == MG_E_ARG, "init: mu > 1");
    mp.mu = nan;
    check(mg_mtip_init(&ff, M, &mp, th0, rw, RW, iw, IW) == MG_E_NONFINITE, "init: mu NaN");
    mp.mu = 0.75; mp.lambda = 0;
    check(mg_mtip_init(&ff, M, &mp, th0, rw, RW, iw, IW) == MG_E_ARG, "init: lambda = 0");
    mp.lambda = 30; mp.Ts = -1e-3;
    check(mg_mtip_init(&ff, M, &mp, th0, rw, RW, iw, IW) == MG_E_ARG, "init: Ts < 0");
    mp.Ts = 1e-3;
    /* the workspace is the caller's: a guard value right after it must survive */
    {
        double guard = 12345.0;
        rw[ws.n_real] = guard;
        st = mg_mtip_init(&ff, M, &mp, th0, rw, ws.n_real, iw, ws.n_int);
        for (k = 0; k < 200 && !st; ++k) st = mg_mtip_step(&ff, p, pd, pdd, tau, th, thd, pff);
        check(!st && rw[ws.n_real] == guard, "steps never write past the workspace");
    }
    st = mg_mtip_init(&ff, M, &mp, th0, rw, RW, iw, IW);
    for (k = 0; k < 10 && !st; ++k) st = mg_mtip_step(&ff, p, pd, pdd, tau, th, thd, pff);
    check(st == MG_OK, "ten good steps");
    mg_mtip_state(&ff, q, v);
    /* bad input: status, outputs and state unchanged */
    memcpy(tau, sent, sizeof sent); memcpy(th, sent, sizeof sent);
    pd[1] = nan;
    check(mg_mtip_step(&ff, p, pd, pdd, tau, th, thd, pff) == MG_E_NONFINITE, "step: NaN velocity");
    pd[1] = -0.01; pdd[2] = inf;
    check(mg_mtip_step(&ff, p, pd, pdd, tau, th, thd, pff) == MG_E_NONFINITE, "step: inf acceleration");
    pdd[2] = 0;
    check(mg_mtip_step(&ff, p, pd, NULL, tau, th, thd, pff) == MG_E_ARG, "step: NULL input");
    mg_mtip_state(&ff, q2, v2);
    check(!memcmp(tau, sent, sizeof sent) && !memcmp(th, sent, sizeof sent),
          "outputs unchanged after errors");
    check(!memcmp(q, q2, sizeof q) && !memcmp(v, v2, sizeof v), "state unchanged after errors");
    /* ... and it recovers: the same next sample gives what an undisturbed twin gives */
    st = mg_mtip_init(&ff2, M, &mp, th0, rw2, RW, iw2, IW);
    pd[1] = -0.01;
    for (k = 0; k < 10 && !st; ++k) st = mg_mtip_step(&ff2, p, pd, pdd, tau, th, thd, pff);
    {
        double t1[3], t2[3];
        int a = mg_mtip_step(&ff, p, pd, pdd, t1, th, thd, pff);
        int b = mg_mtip_step(&ff2, p, pd, pdd, t2, th, thd, pff);
        check(!a && !b && !memcmp(t1, t2, sizeof t1), "recovers: identical to an undisturbed twin");
    }
    /* extreme but finite input: an error status or finite outputs, never NaN */
    for (k = 0; k < 50; ++k) {
        double big[3] = {1e6, -1e6, 1e6};
        st = mg_mtip_step(&ff, p, big, big, tau, th, thd, pff);
        if (!st) for (i = 0; i < 3; ++i) finite &= isfinite(tau[i]) && isfinite(th[i]) && isfinite(pff[i]);
    }
    check(finite, "huge accelerations: finite outputs or an error");
    /* rigid inverse: unreachable target, then recovery */
    check(mg_rigid_init(&rg, M, th0, rw, RW, iw, IW) == MG_OK, "rigid init");
    {
        double far[3] = {5.0, 0.0, 0.0}, z[3] = {0, 0, 0};
        memcpy(tau, sent, sizeof sent);
        check(mg_rigid_step(&rg, far, z, z, tau, th, thd, pff) == MG_E_UNREACHABLE,
              "rigid: unreachable target");
        check(!memcmp(tau, sent, sizeof sent), "rigid: outputs unchanged");
        check(mg_rigid_step(&rg, p, z, z, tau, th, thd, pff) == MG_OK &&
              fabs(th[1] - th0[1]) < 1e-12, "rigid: recovers on the same elbow branch");
    }
    {   /* theta2 = 0 stretched out: J_r singular */
        double ext[3] = {0.0, 0.0, 0.0}, pe[3], z[3] = {0, 0, 0}, vel[3] = {0, 0.1, 0};
        const double *arg[1]; double *res[1]; mg_int wi[4]; double ww[4];
        arg[0] = ext; res[0] = pe;
        M->rigid_fk.eval(arg, res, wi, ww, 0);
        mg_rigid_init(&rg, M, ext, rw, RW, iw, IW);
        st = mg_rigid_step(&rg, pe, vel, z, tau, th, thd, pff);
        check(st == MG_E_SINGULAR, "rigid: stretched-out singular configuration");
    }
    /* PD loop */
    lp.Kp = Kp; lp.Kd = Kd; lp.Ts = 1e-3; lp.tau_max = 5.0; lp.quantum = 2 * 3.141592653589793 / 4000;
    lp.noise = 0; lp.seed = 0;
    lp.friction = NULL; lp.bandwidth = 0; lp.delay = 0;
    check(mg_loop_init(&lo, M, &lp, th0, rw, RW, iw, IW) == MG_OK, "loop init");
    {
        double tff[3] = {100, -100, 0}, pt[3], qq[NQ];
        st = mg_loop_step(&lo, tff, th0, sent, tau, pt, qq);
        check(!st && fabs(tau[0]) <= 5.0 && fabs(tau[1]) <= 5.0, "loop: torque saturated");
        tff[0] = nan;
        check(mg_loop_step(&lo, tff, th0, sent, tau, pt, qq) == MG_E_NONFINITE, "loop: NaN torque");
    }
    printf("%d passed, %d failed\n", npass, nfail);
    return nfail != 0;
}
