/* mg_rigid.h - equivalent rigid inverse: the baseline feedforward of every thesis table.
 * theta_d = IK(p_d), thetad_d = J_r^-1 pd_d, thetadd_d = J_r^-1 (pdd_d - Jdot_r thetad_d),
 * tau = M_rr thetadd_d + C_rr thetad_d (+ g_r(theta_d), the rigid robot's gravity torque,
 * for a model with gravity). Closed-form IK where the model has it (branch
 * chosen at init from theta0), damped Newton from the previous solution otherwise.
 * More joints than outputs (n_out < N): theta_d is the solution nearest the previous
 * sample's (bounded Newton iterations from it, starting at theta0), thetad_d = J_r^+ pd_d
 * and thetadd_d its exact time derivative (docs/runtime.md, "Redundant robots"). */
#ifndef MG_RIGID_H
#define MG_RIGID_H

#include <stddef.h>
#include "mg_model.h"
#include "mg_status.h"
#include "mg_work.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    const mg_model *m;
    int N;
    mg_real branch;
    long k;
    mg_real *th, *thd, *Jr, *LU, *Mr, *Cr, *jd, *pr, *e, *th_new, *thd_new, *thdd, *mw;
    mg_int *piv, *miw;
    /* redundant (n_out < N) only: J J^T and its Cholesky factor, the full model's
       dJ/dt at (theta, 0), its arguments, scratch */
    int no, red;
    mg_real *A, *L, *Jdf, *qf, *vf, *w, *g, *c;
    /* gravity (a model whose bias at rest is not zero): tau adds the rigid robot's gravity
       torque h_theta((theta, 0), 0); its arguments and result */
    int grav;
    mg_real *gq, *gz, *gh;
} mg_rigid;

mg_worksize mg_rigid_work_size(const mg_model *m);
int mg_rigid_init(mg_rigid *s, const mg_model *m, const mg_real *theta0, mg_real *rwork,
                  size_t n_real, mg_int *iwork, size_t n_int);
int mg_rigid_step(mg_rigid *s, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                  mg_real *tau, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff);

#ifdef __cplusplus
}
#endif

#endif /* MG_RIGID_H */
