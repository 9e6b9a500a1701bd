/* mg_sim.h - a whole manoeuvre in one call: feedforward (modified tip or rigid) alone, or
 * inside the PD loop around the simulated plant. For offline studies and the Python
 * front end; a real-time controller calls the step functions itself (examples/). */
#ifndef MG_SIM_H
#define MG_SIM_H

#include <stddef.h>
#include "mg_loop.h"
#include "mg_mtip.h"
#include "mg_rigid.h"

enum { MG_FF_MODIFIED_TIP = 0, MG_FF_RIGID = 1, MG_FF_MODIFIED_TIP_MODAL = 2,
       MG_FF_INNER_OUTER = 3, MG_FF_INNER_OUTER_MODAL = 4 };

typedef struct { mg_io_params io; mg_mtip_modal_params modal; } mg_io_modal_params;

/* Arrays are row-major by sample: sample k of a quantity with d entries at [k d].
 * Inputs p_d, pd_d, pdd_d: K x n_out. Outputs tau_ff, theta_d, thetad_d: K x N,
 * p_ff: K x n_out; with lp != NULL also tau: K x N, p_tip: K x n_out, q: K x n_q (plant).
 * Returns the first non-zero step status (outputs filled up to that sample) and the
 * number of samples completed in *done. ff_params: mg_mtip_params for MG_FF_MODIFIED_TIP,
 * mg_mtip_modal_params for MG_FF_MODIFIED_TIP_MODAL, mg_io_params for MG_FF_INNER_OUTER,
 * mg_io_modal_params for MG_FF_INNER_OUTER_MODAL, ignored (may be NULL) for MG_FF_RIGID. */
mg_worksize mg_sim_work_size(const mg_model *m);
int mg_simulate(const mg_model *m, int ff, const void *ff_params, const mg_loop_params *lp,
                const double *theta0, long K, const double *p_d, const double *pd_d,
                const double *pdd_d, double *tau_ff, double *theta_d, double *thetad_d,
                double *p_ff, double *tau, double *p_tip, double *q, long *done,
                double *rwork, size_t n_real, mg_int *iwork, size_t n_int);

#endif /* MG_SIM_H */
