/* mg_replay.h - a precomputed feedforward (tau_ff, theta_d, thetad_d per sample, e.g. the
 * optimal noncausal one of modelgen/studies/optimal.py) through the same PD loop and
 * plant as the causal methods of mg_sim.h. With Kp = Kd = 0 it is the feedforward alone
 * applied to the plant (open loop). */
#ifndef MG_REPLAY_H
#define MG_REPLAY_H

#include <stddef.h>
#include "mg_loop.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Arrays are row-major by sample. Inputs tau_ff, theta_d, thetad_d: K x N. Outputs tau:
 * K x N (applied over [t_k, t_k+1)), p_tip: K x n_out and q: K x n_q (the plant at t_k;
 * q may be NULL). `plant` is the simulated model (the nominal one, or another description
 * of the same robot). Returns the first non-zero status (outputs filled up to that
 * sample) and the samples completed in *done. Work size: mg_loop_work_size(plant). */
mg_worksize mg_replay_work_size(const mg_model *plant);
int mg_replay(const mg_model *plant, const mg_loop_params *lp, const mg_real *theta0, long K,
              const mg_real *tau_ff, const mg_real *theta_d, const mg_real *thetad_d,
              mg_real *tau, mg_real *p_tip, mg_real *q, long *done, mg_real *rwork,
              size_t n_real, mg_int *iwork, size_t n_int);

#ifdef __cplusplus
}
#endif

#endif /* MG_REPLAY_H */
