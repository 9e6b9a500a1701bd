/* mg_mtip.h - modified-tip causal inverse of a flexible robot (docs/theory.md section 3).
 *
 * One sample of the desired tip trajectory in, one sample of feedforward torque and joint
 * reference out. The output is J_mu qdd + Jdot_mu qd + lambda J_mu qd with J_mu = [J_r, mu J_e];
 * its inverse is integrated with ROS2, a linearly implicit Rosenbrock-W method that stays
 * stable on the stiff feedforward model at the controller rate (docs/runtime.md).
 *
 * A robot with more joints than outputs (n_out < N) is resolved by the minimum-norm joint
 * accelerations about a posture term (mg_mtip_set_null_space); the inner-outer inverse
 * needs n_out = N and refuses others at init (MG_E_ARG).
 *
 * Usage:
 *   mg_worksize ws = mg_mtip_work_size(&model);
 *   double rw[ws.n_real]; mg_int iw[ws.n_int];          (or static arrays of known size)
 *   mg_mtip ff; mg_mtip_params p = { 0.75, 30.0, D_ff, 1e-3 };
 *   status = mg_mtip_init(&ff, &model, &p, theta0, rw, ws.n_real, iw, ws.n_int);
 *   each tick: status = mg_mtip_step(&ff, p_d, pd_d, pdd_d, tau, theta_d, thetad_d, p_ff);
 */
#ifndef MG_MTIP_H
#define MG_MTIP_H

#include <stddef.h>
#include "mg_model.h"
#include "mg_status.h"
#include "mg_work.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    mg_real mu;         /* fraction of the elastic tip motion kept in the output, (0, 1] */
    mg_real lambda;     /* output filter y = pdd + lambda pd, > 0 [1/s] */
    const mg_real *D;   /* n_q x n_q feedforward damping, column-major (see mg_damping) */
    mg_real Ts;         /* sample period [s] */
} mg_mtip_params;

typedef struct {
    mg_real mu, lambda, Ts; /* as in mg_mtip_params */
    mg_real damping;    /* elastic damping D_ee = damping Omega^2 (stiffness-proportional) ... */
    mg_real zeta;       /* ... or, if > 0, D_ee = 2 zeta Omega (modal) */
    mg_real joint_damping;      /* D_rr = rigid I */
    const mg_real *theta_star; /* N joint angles the modes are frozen at */
} mg_mtip_modal_params;

/* SDRE inner-outer factorised inverse (docs/theory.md section 4): the true tip (mu = 1), d's singular
 * values raised to sigma_min, the Q = 0 SDRE solved once per sample (mg_sdre.h). */
typedef struct {
    mg_real lambda, Ts;
    const mg_real *D;   /* full model: n_q x n_q feedforward damping */
    mg_real sigma_min;  /* d's singular values below this are raised to it (thesis: 0.05) */
    mg_real delta;      /* eigenvalues of A~ with Re <= delta count as stable [1/s] */
} mg_io_params;

typedef struct {
    const mg_model *m;
    int n, N, no, ne, modal, io;
    /* inner-outer: x = (v, q_e) of dimension nx; the last P (kept when a solve fails) */
    int nx, sdre_rank;
    long sdre_failures, clamped_samples;
    mg_real sigma_min, delta;
    mg_real *Ax, *bx, *Cx, *dinv, *Atl, *Alu, *Bt, *P, *Pn, *xv, *xb, *px, *cw, *sw;
    mg_int *piv_x;
    mg_real mu, lambda, Ts;
    long k;            /* samples taken */
    /* modal model (docs/theory.md section 3.5): Phi (N x ne), Qe (ne x ne), Omega^2 (ne), and the constant
       modal B = [I; Phi^T], K_m = diag(0, Omega^2) */
    mg_real *Phi, *Qe, *Om2, *B, *Km;
    /* state z = (q, v) and the right-hand side F(z, y_prev) with its W = [[0 I],[Wq Wv]] */
    mg_real *D, *z, *F, *u, *p, *Wq, *Wv, *y_prev;
    /* scratch */
    mg_real *M, *L, *Minv, *h, *J, *Jd, *C, *G, *dm, *a0, *t1, *t2, *X1, *X2, *X3, *T;
    mg_real *S, *k1, *k2, *z2, *F2, *zn, *Fn, *un, *pn, *Wqn, *Wvn, *mw, *jdq, *qf, *vf, *Mr,
        *Cr, *ev;
    mg_int *piv_d, *piv_S, *miw;
    /* gravity (a model whose bias at rest is not zero; docs/theory.md section 4.4): the
       tangent stiffness K + dg/dq (gK, n x n), the residual K q + g (gr), the gravity force
       (gb), the inverse's input offset tau_0 (gt), dq_e^0/dtheta (gQ, n_e x N), scratch
       (gq, gm, gz = 0); all inside ev (no workspace of their own) */
    int grav;
    mg_real qe_scale;
    mg_real *gK, *gr, *gb, *gt, *gq, *gz, *gm, *gQ;
    /* redundant robots (n_out < N; docs/runtime.md "Redundant robots"): joint
       accelerations nearest z = -kd_ns thetad - kp_ns (theta - th_ref) that give the
       output's; T maps the coordinates to theta (N x n: [I 0], modal [I Phi]). The
       arrays exist only when red != 0. */
    int red;
    mg_real kp_ns, kd_ns;
    mg_real *th_ref, *Tm, *Gt, *Gi, *Jh, *Aa, *Y, *R, *Np, *U, *V1, *ss;
} mg_mtip;

mg_worksize mg_mtip_work_size(const mg_model *m);
int mg_mtip_init(mg_mtip *s, const mg_model *m, const mg_mtip_params *p,
                 const mg_real *theta0, mg_real *rwork, size_t n_real, mg_int *iwork,
                 size_t n_int);
/* The modal variant: elastic modes of M(theta_star, 0) frozen, chosen at run time.
 * The step's theta_d = eta_r + Phi eta_e; p_ff = p(E eta) of the full model. With gravity
 * (docs/theory.md section 3.5): modes of M at theta_star's sagged equilibrium, the gravity
 * force E^T g(E eta), the start eta_0 = E^-1 q*(theta0) at rest in the equilibrium. */
int mg_mtip_init_modal(mg_mtip *s, const mg_model *m, const mg_mtip_modal_params *p,
                       const mg_real *theta0, mg_real *rwork, size_t n_real, mg_int *iwork,
                       size_t n_int);
/* The inner-outer inverse, full model (damping matrix p->D) or modal (modes frozen at
 * mp->theta_star, damping from mp; mp->mu is ignored); stepped by mg_mtip_step. With
 * gravity it factorises about the equilibrium of the current configuration, the holding
 * torque an input offset (docs/theory.md section 4.4; 2 n_q more bias calls per right-hand
 * side), and starts at rest in the static equilibrium.
 * Built with -DMG_REAL_FLOAT both return MG_E_PRECISION once the parameters are valid
 * (nothing initialised): its matrix A~ = A - Bt C has kappa_2 ~ 2.6e9 on thesis-3dof
 * (1.5e4 after row/column equilibration), far above 1/u = 1.7e7 of float, and its
 * eigenvalues, the SDRE's input, come out of a float Schur form with relative errors
 * u |A~| cond(lambda) / |lambda| of 0.1 to 150; measured, float tau_ff deviates by 71 %
 * of max|tau_ff| in the first 50 steps (docs/embedded.md). Use the double build. */
int mg_io_init(mg_mtip *s, const mg_model *m, const mg_io_params *p, const mg_real *theta0,
               mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int);
int mg_io_init_modal(mg_mtip *s, const mg_model *m, const mg_io_params *p,
                     const mg_mtip_modal_params *mp, const mg_real *theta0, mg_real *rwork,
                     size_t n_real, mg_int *iwork, size_t n_int);
/* Natural frequencies Omega (n_elastic, ascending) of a modal inverse. */
void mg_mtip_modal_frequencies(const mg_mtip *s, mg_real *omega);
/* p_d may be NULL (unused by this inverse); pd_d, pdd_d have n_out entries. */
int mg_mtip_step(mg_mtip *s, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                 mg_real *tau, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff);
/* Copies the inverse's state q (n_q) and v (n_q); either may be NULL. */
void mg_mtip_state(const mg_mtip *s, mg_real *q, mg_real *v);
/* Redundant robots (n_out < N): the null-space gains kp [1/s^2], kd [1/s] (>= 0) and,
 * unless NULL, the N-angle posture theta_ref. Init sets theta_ref = theta0 and the
 * critically damped kp = (lambda/10)^2, kd = 2 lambda/10. Takes effect from the next
 * sample (set it before the first step for a consistent run); no effect when
 * n_out = N. MG_E_ARG (not initialised, negative gain), MG_E_NONFINITE. */
int mg_mtip_set_null_space(mg_mtip *s, mg_real kp, mg_real kd, const mg_real *theta_ref);

/* D = blockdiag(rigid I_N, per arm d K_ee or, if zeta > 0, 2 zeta sqrt(K_ee)).
 * work: at least 2 n_q^2 + n_q doubles. */
int mg_damping(const mg_model *m, mg_real d, mg_real zeta, mg_real joint_damping, mg_real *D,
               mg_real *work, size_t n_work);

#ifdef __cplusplus
}
#endif

#endif /* MG_MTIP_H */
