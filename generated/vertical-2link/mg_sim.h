/* mg_sim.h - a whole manoeuvre in one call: any feedforward method of the table
 * (mg_ff.h) alone, or inside the PD loop around the simulated plant. For offline
 * studies and the Python front end; a real-time controller calls the step functions
 * itself (examples/controller.c). */
#ifndef MG_SIM_H
#define MG_SIM_H

#include <stddef.h>
#include "mg_ff.h"
#include "mg_loop.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Arrays are row-major by sample: sample k of a quantity with d entries at [k d].
 * Inputs p_d, pd_d, pdd_d: K x n_out. Outputs tau_ff, theta_d, thetad_d: K x N,
 * p_ff: K x n_out; with lp != NULL also tau: K x N, p_tip: K x n_out, q: K x n_q (plant).
 * Returns the first non-zero init or step status (outputs filled up to that sample) and
 * the number of samples completed in *done. The work size covers every method. */
mg_worksize mg_sim_work_size(const mg_model *m);
int mg_simulate(const mg_model *m, const mg_ff_method *ff, const mg_ff_args *fa,
                const mg_loop_params *lp, const mg_real *theta0, long K, const mg_real *p_d,
                const mg_real *pd_d, const mg_real *pdd_d, mg_real *tau_ff, mg_real *theta_d,
                mg_real *thetad_d, mg_real *p_ff, mg_real *tau, mg_real *p_tip, mg_real *q,
                long *done, mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int);

/* Plant/model mismatch: the feedforward runs on m, the PD loop's simulated plant on
 * `plant` (another model of the same robot: perturbed payload, stiffness, armature, or
 * other assumed modes). plant must have m's n_joints and n_out (else MG_E_ARG); q is
 * K x plant->n_q. mg_simulate(m, ...) is mg_simulate_plant(m, m, ...). The work size
 * covers every method on m with the loop on plant. */
mg_worksize mg_sim_plant_work_size(const mg_model *m, const mg_model *plant);
int mg_simulate_plant(const mg_model *m, const mg_model *plant, const mg_ff_method *ff,
                      const mg_ff_args *fa, const mg_loop_params *lp, const mg_real *theta0,
                      long K, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                      mg_real *tau_ff, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff,
                      mg_real *tau, mg_real *p_tip, mg_real *q, long *done, mg_real *rwork,
                      size_t n_real, mg_int *iwork, size_t n_int);

#ifdef __cplusplus
}
#endif

#endif /* MG_SIM_H */
