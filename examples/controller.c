/* controller.c - how a real-time controller uses a generated model and runtime_c.
 *
 * A 1 kHz loop: each tick takes one sample of the desired tip trajectory (here the
 * thesis' line manoeuvre, computed on the fly), asks the modified-tip inverse for the
 * feedforward torque and joint reference, and closes the PD joint loop. The "robot" is
 * runtime_c's simulated plant (mg_loop); on hardware, replace mg_loop_step by your
 * encoder read and torque write. Everything is static: no malloc, no hidden state.
 *
 * Build and run (from this folder):  make && ./controller
 */
#include <math.h>
#include <stdio.h>
#include "thesis_3dof_model.h"
#include "mg_loop.h"
#include "mg_mtip.h"
#include "mg_rigid.h"

#define M_MODEL thesis_3dof_model
#define NJ THESIS_3DOF_N_JOINTS
#define NQ THESIS_3DOF_N_Q
#define TS 1e-3
#define T_END 2.5
/* workspace sizes: generous upper bounds, checked against the size queries at start */
#define RW 8192
#define IW 256

static void line_sample(double t, double *p, double *pd, double *pdd) {
    const double ps[NJ] = {0.904, 0.668, 0.0}, pf[NJ] = {0.904, 0.0, 0.0}, tf = 1.5;
    double s = t / tf, a, b, c;
    int i;
    if (s > 1) s = 1;
    a = s * s * s * (10 - 15 * s + 6 * s * s);
    b = t < tf ? 30 * s * s * (1 - 2 * s + s * s) / tf : 0;
    c = t < tf ? 60 * s * (1 - 3 * s + 2 * s * s) / (tf * tf) : 0;
    for (i = 0; i < NJ; ++i) {
        p[i] = ps[i] + (pf[i] - ps[i]) * a;
        pd[i] = (pf[i] - ps[i]) * b;
        pdd[i] = (pf[i] - ps[i]) * c;
    }
}

int main(void) {
    static double rw_ff[RW], rw_loop[RW], rw_ik[RW], Dff[NQ * NQ], dwork[2 * NQ * NQ + NQ];
    static mg_int iw_ff[IW], iw_loop[IW], iw_ik[IW];
    const double Kp[NJ] = {125, 75, 60}, Kd[NJ] = {100, 50, 25};
    double theta0[NJ], p[NJ], pd[NJ], pdd[NJ], tau_ff[NJ], th_d[NJ], thd_d[NJ], p_ff[NJ];
    double tau[NJ], p_tip[NJ], q[NQ], emax[NJ] = {0, 0, 0}, tmax[NJ] = {0, 0, 0};
    mg_mtip ff;
    mg_rigid ik;
    mg_loop robot;
    mg_mtip_params fp;
    mg_loop_params lp;
    mg_worksize a = mg_mtip_work_size(&M_MODEL), b = mg_loop_work_size(&M_MODEL),
                c = mg_rigid_work_size(&M_MODEL);
    long k, K = (long)(T_END / TS + 0.5);
    int st, i;
    if (a.n_real > RW || b.n_real > RW || c.n_real > RW || a.n_int > IW || b.n_int > IW ||
        c.n_int > IW) {
        fprintf(stderr, "workspace too small\n");
        return 1;
    }
    /* start configuration: rigid inverse kinematics of the first sample, elbow-down
       branch (theta2 < 0) chosen by the seed angles */
    {
        double seed[NJ] = {1.0, -0.5, -0.5};
        line_sample(0.0, p, pd, pdd);
        st = mg_rigid_init(&ik, &M_MODEL, seed, rw_ik, RW, iw_ik, IW);
        if (!st) st = mg_rigid_step(&ik, p, pd, pdd, tau_ff, theta0, thd_d, p_ff);
        if (st) { fprintf(stderr, "start: %s\n", mg_status_str(st)); return 1; }
    }
    /* feedforward damping d K_ee (d = 0.03 s) and D_rr = 0.01 I; mu = 0.75, lambda = 30 */
    st = mg_damping(&M_MODEL, 0.03, 0.0, 0.01, Dff, dwork, sizeof dwork / sizeof dwork[0]);
    fp.mu = 0.75; fp.lambda = 30.0; fp.D = Dff; fp.Ts = TS;
    if (!st) st = mg_mtip_init(&ff, &M_MODEL, &fp, theta0, rw_ff, RW, iw_ff, IW);
    lp.Kp = Kp; lp.Kd = Kd; lp.Ts = TS; lp.tau_max = 0.0; lp.quantum = 0.0;
    lp.noise = 0.0; lp.seed = 0;
    lp.friction = NULL; lp.bandwidth = 0.0; lp.delay = 0;
    if (!st) st = mg_loop_init(&robot, &M_MODEL, &lp, theta0, rw_loop, RW, iw_loop, IW);
    if (st) { fprintf(stderr, "init: %s\n", mg_status_str(st)); return 1; }

    for (k = 0; k <= K; ++k) {                 /* the 1 kHz loop */
        line_sample(k * TS, p, pd, pdd);
        st = mg_mtip_step(&ff, p, pd, pdd, tau_ff, th_d, thd_d, p_ff);
        if (st) { fprintf(stderr, "t = %.3f: feedforward: %s\n", k * TS, mg_status_str(st)); return 1; }
        st = mg_loop_step(&robot, tau_ff, th_d, thd_d, tau, p_tip, q);
        if (st) { fprintf(stderr, "t = %.3f: plant: %s\n", k * TS, mg_status_str(st)); return 1; }
        for (i = 0; i < NJ; ++i) {
            if (fabs(p_tip[i] - p[i]) > emax[i]) emax[i] = fabs(p_tip[i] - p[i]);
            if (fabs(tau[i]) > tmax[i]) tmax[i] = fabs(tau[i]);
        }
    }
    printf("thesis-3dof line manoeuvre, modified-tip feedforward + PD loop, %ld ticks at %g Hz\n",
           K + 1, 1.0 / TS);
    printf("max tip error: x %.2f mm, y %.2f mm, phi %.2f mrad\n", 1e3 * emax[0], 1e3 * emax[1],
           1e3 * emax[2]);
    printf("final tip error: x %.2f mm, y %.2f mm, phi %.2f mrad\n", 1e3 * (p_tip[0] - p[0]),
           1e3 * (p_tip[1] - p[1]), 1e3 * (p_tip[2] - p[2]));
    printf("peak torque: %.3f %.3f %.3f N m\n", tmax[0], tmax[1], tmax[2]);
    return 0;
}
