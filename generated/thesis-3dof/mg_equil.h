/* mg_equil.h - the static elastic equilibrium under gravity (docs/theory.md section 1.9).
 *
 * At rest the model reads B tau = h(q, 0) + K q (h(q, 0) = g(q), the gravity force of a
 * model with a [gravity] table; zero without). At joint angles theta the elastic
 * deflection q_e solves F(q_e) = h_e([theta; q_e], 0) + K_ee q_e = 0 and the joint rows
 * give the holding torques tau = h_theta + (K q)_theta. The solver is Newton's method
 * from q_e = 0 with the Jacobian dF/dq_e = K_ee + dg_e/dq_e, the gravity part by forward
 * differences of the model's bias (n_e + 1 calls), factored by Cholesky (it is the
 * Hessian of the potential energy, so it must be positive definite at a stable
 * equilibrium), and reused while the residual falls at least a hundredfold per step (chord
 * steps, one bias call each); a backtracking halving of the step bounds every iteration.
 * Converged when |F| <= MG_EQUIL_TOL (n_q + 16) eps S, S = max_i (|h_i| + sum_j |K_ij
 * q_j|) (the size of the terms that cancel), or when a step changes q_e by less than
 * 8 eps |q_e|. A model without gravity returns q = [theta; 0], tau = 0 after one bias call.
 *
 * Status: MG_OK; MG_E_ARG (NULL, missing bias); MG_E_NONFINITE (theta); MG_E_WORKSPACE;
 * MG_E_MODEL; MG_E_SINGULAR when dF/dq_e is not positive definite at the start or at the
 * solution (no stable equilibrium: the arm buckles under its own weight);
 * MG_E_ITERATION when MG_EQUIL_MAX_ITER Newton steps do not converge. On error q and tau
 * are untouched. Nothing allocates; every loop is bounded.
 *
 * Compile with mg_equil.c mg_linalg.c. */
#ifndef MG_EQUIL_H
#define MG_EQUIL_H

#include <stddef.h>
#include "mg_model.h"
#include "mg_status.h"
#include "mg_work.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef MG_EQUIL_MAX_ITER
#define MG_EQUIL_MAX_ITER 50      /* Newton (or chord) steps */
#endif
#ifndef MG_EQUIL_MAX_HALVING
#define MG_EQUIL_MAX_HALVING 30   /* step halvings per step */
#endif

mg_worksize mg_equilibrium_work_size(const mg_model *m);
/* theta (n_joints) -> q (n_q) = [theta; q_e] and tau (n_joints); iterations (may be
 * NULL): Newton steps taken. */
int mg_equilibrium(const mg_model *m, const mg_real *theta, mg_real *q, mg_real *tau,
                   int *iterations, mg_real *rwork, size_t n_real, mg_int *iwork,
                   size_t n_int);

#ifdef __cplusplus
}
#endif

#endif /* MG_EQUIL_H */
