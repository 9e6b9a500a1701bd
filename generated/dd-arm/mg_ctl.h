/* mg_ctl.h - model-based joint control laws of Khosla and Kanade (1988) around a
 * simulated rigid plant, against a generated rigid arm (mg_rigid_model.h).
 *
 * With e = q_d - q, ed = qd_d - qd, constant diagonal gains Kp, Kd and the constant
 * diagonal inertia J (docs/theory.md section 7.2; hats: the generated model):
 *   CT    tau = M^(q) (qdd_d + Kd ed + Kp e) + h^(q, qd) + g^(q)      = id(q, qd, u)
 *   FED   tau = M^(q_d) qdd_d + h^(q_d, qd_d) + g^(q_d) + J (Kp e + Kd ed)
 *                                                                   = id(q_d, qd_d, qdd_d) + ...
 *   RFED  tau = J (Kp e + Kd ed + qdd_d) + h^(q_d, qd_d) + g^(q_d)     = ... + nle(q_d, qd_d)
 * Each law costs one generated call (id or nle) per tick.
 *
 * The plant is the same arm with body i's whole spatial inertia scaled by plant_scale[i]
 * (NULL: all 1, the exact model; mass_s / nle_s of the descriptor, so any mismatch runs
 * from one generated model). Sampling: the state is measured exactly at t_k, tau_k is
 * held over [t_k, t_k + Ts) (zero-order hold) while the plant
 *   M_s(q) qdd = tau - nle_s(q, qd)
 * is integrated by nsub classical RK4 sub-steps.
 *
 * Conventions of every modelgen runtime: caller-owned workspace (mg_ctl_work_size), no
 * allocation, status codes of mg_status.h; on any error the state and the caller's
 * outputs are left exactly as they were, and no output is ever NaN.
 *
 * Sources: runtime_c/mg_ctl.c and runtime_c/mg_linalg.c, with the arm's generated
 * <name>_model.c and <name>_casadi.c (`modelgen generate` on a URDF arm writes them).
 * The descriptor m must outlive the mg_ctl state and the workspace handed to init; the
 * parameters (mg_ctl_params and its arrays) are copied at init. */
#ifndef MG_CTL_H
#define MG_CTL_H

#include <stddef.h>
#include "mg_rigid_model.h"
#include "mg_status.h"
#include "mg_work.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { MG_CTL_CT = 0, MG_CTL_FED = 1, MG_CTL_RFED = 2 };

#define MG_CTL_TS_DEFAULT MG_R(2e-3)  /* 500 Hz, the paper's sampling period */
#define MG_CTL_NSUB_DEFAULT 4

typedef struct {
    int law;                   /* MG_CTL_CT, MG_CTL_FED or MG_CTL_RFED */
    const mg_real *Kp, *Kd;     /* n gains each (>= 0) */
    const mg_real *J;           /* n: constant diagonal inertia (FED, RFED; may be NULL for CT) */
    mg_real Ts;                 /* controller period [s]; 0: MG_CTL_TS_DEFAULT */
    int nsub;                  /* RK4 sub-steps per period; 0: MG_CTL_NSUB_DEFAULT */
    const mg_real *plant_scale; /* n body inertia factors (> 0) of the plant; NULL: exact */
    mg_real tau_max;            /* |tau_i| <= tau_max; 0: no saturation */
    /* joint friction of the plant (the URDF's <dynamics damping friction>): NULL (none, as
       a zero-initialised params gives), or MG_CTL_FRICTION values per joint, joint after
       joint: viscous [N m s/rad], coulomb, stribeck [N m], stribeck_velocity, velocity
       [rad/s] (> 0 both): tau_f(w) = viscous w + (coulomb + (stribeck - coulomb)
       exp(-(w / stribeck_velocity)^2)) tanh(w / velocity) opposes the joint rate w, as in
       mg_loop.h; the plant is M_s(q) qdd = tau - tau_f(qd) - nle_s(q, qd). The laws do
       not compensate it. */
    const mg_real *friction;
} mg_ctl_params;
#define MG_CTL_FRICTION 5

typedef struct {
    const mg_rigid_model *m;
    int n, law, nsub;
    mg_real Ts, tau_max;
    long k;
    mg_real *Kp, *Kd, *J, *scale, *z, *zs, *zt, *k1, *k2, *k3, *k4, *M, *b, *tau, *u, *mw;
    mg_int *miw;
    mg_real *fr; /* MG_CTL_FRICTION n friction values; NULL without friction */
} mg_ctl;

/* Workspace for m: n^2 + 26 n + sz_w + 1 doubles and sz_iw + 1 mg_int; {0, 0} when m is
 * NULL or has no joint. */
mg_worksize mg_ctl_work_size(const mg_rigid_model *m);

/* Plant state q0, qd0 (n each; qd0 may be NULL: at rest), law and gains from p.
 * Returns MG_E_ARG (a NULL pointer, a model lacking id, nle, mass_s or nle_s with the
 * argument counts used here, law out of range, J NULL for FED/RFED, a negative gain or
 * J, Ts < 0, tau_max < 0, nsub outside 0..1000000, plant_scale entry not > 0, a negative
 * friction torque or a friction velocity not > 0),
 * MG_E_NONFINITE (a non-finite parameter, q0 or qd0), MG_E_WORKSPACE, or MG_OK.
 * On error *s and the workspace are untouched. */
int mg_ctl_init(mg_ctl *s, const mg_rigid_model *m, const mg_ctl_params *p, const mg_real *q0,
                const mg_real *qd0, mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int);

/* The control law alone (what a real controller calls each tick): tau (n) from the
 * measured q, qd and the reference q_d, qd_d, qdd_d (n each). Does not touch the plant
 * state or the tick count. Returns MG_E_ARG (NULL), MG_E_NONFINITE (an input not
 * finite), MG_E_MODEL (the generated call failed), MG_E_DIVERGED (tau not finite), or
 * MG_OK; tau is written only on MG_OK. */
int mg_ctl_torque(mg_ctl *s, const mg_real *q, const mg_real *qd, const mg_real *q_d,
                  const mg_real *qd_d, const mg_real *qdd_d, mg_real *tau);

/* One controller tick around the plant: outputs the torque applied over [t_k, t_k+1) and
 * the plant state at t_k (before the step), then advances the plant to t_k+1. q and qd
 * may be NULL. Returns mg_ctl_torque's codes, MG_E_SINGULAR (the plant's M_s not positive
 * definite) or MG_E_DIVERGED (a plant state not finite) from the sub-steps, or MG_OK.
 * On error the plant state, the tick count and tau, q, qd are all unchanged. */
int mg_ctl_step(mg_ctl *s, const mg_real *q_d, const mg_real *qd_d, const mg_real *qdd_d,
                mg_real *tau, mg_real *q, mg_real *qd);

/* A whole run of K ticks; arrays row-major by sample (sample k of an n-vector at [k n]).
 * Inputs q_d, qd_d, qdd_d; outputs tau, q, qd (plant at t_k; none may be NULL here),
 * K n entries each. Runs mg_ctl_init (its codes) then mg_ctl_step K times; returns the
 * first non-zero step status, with the samples completed in *done (*done is set to 0
 * first; outputs are filled for samples 0 .. *done - 1, later ones untouched), or
 * MG_E_ARG for K < 0 or a NULL pointer. The workspace is mg_ctl_work_size's. */
int mg_ctl_run(const mg_rigid_model *m, const mg_ctl_params *p, const mg_real *q0,
               const mg_real *qd0, long K, const mg_real *q_d, const mg_real *qd_d,
               const mg_real *qdd_d, mg_real *tau, mg_real *q, mg_real *qd, long *done,
               mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int);

/* The plant's right-hand side, dz/dt = (qd, M_s(q)^-1 (tau - tau_f(qd) - nle_s(q, qd)))
 * at z = (q, qd) (2n) with the body inertia factors scale (n), the held torque tau (n)
 * and the joint friction fr (MG_CTL_FRICTION n values as in mg_ctl_params; NULL: none),
 * into f (2n): what mg_ctl_step's RK4 integrates, and the URDF plant FMU's derivatives
 * (runtime_c/fmi/mg_fmu.c), so both integrate one function. M (n^2) and b (n) are
 * scratch; iw, w the generated functions' work (the descriptor's sizes). Returns
 * MG_E_DIVERGED for a non-finite z, MG_E_SINGULAR if M_s is not positive definite,
 * MG_E_ARG for a NULL pointer or a descriptor whose mass_s / nle_s do not fit. */
int mg_ctl_plant_rhs(const mg_rigid_model *m, const mg_real *z, const mg_real *scale,
                     const mg_real *tau, const mg_real *fr, mg_real *M, mg_real *b,
                     mg_int *iw, mg_real *w, mg_real *f);

#ifdef __cplusplus
}
#endif

#endif /* MG_CTL_H */
