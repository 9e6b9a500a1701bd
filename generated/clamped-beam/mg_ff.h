/* mg_ff.h - every feedforward method behind one table.
 *
 * Each method of the project (the modified tip, the SDRE inner-outer inverse, each with
 * the full model or modes frozen at a configuration, and the equivalent rigid inverse)
 * is one row of mg_ff_methods: its name as the command line spells it, a work-size
 * query, an init taking the one argument struct below, and a step. The whole-manoeuvre
 * driver (mg_sim.h), the stream filter (mg_stream.c) and the Python front end all go
 * through this table, so a new method is a new row here and nothing else in C.
 *
 * The method-specific APIs (mg_mtip_init, mg_io_init, mg_rigid_init, ...) stay the way a
 * real-time controller links a single method without the table.
 *
 * Usage:
 *   const mg_ff_method *ff = mg_ff_find("modified-tip");
 *   mg_ff_args a = mg_ff_defaults(); a.mu = 0.8;
 *   mg_worksize ws = ff->work_size(&model);
 *   mg_ff_state st;
 *   status = ff->init(&st, &model, &a, theta0, rw, ws.n_real, iw, ws.n_int);
 *   each tick: status = ff->step(&st, p_d, pd_d, pdd_d, tau, theta_d, thetad_d, p_ff);
 */
#ifndef MG_FF_H
#define MG_FF_H

#include <stddef.h>
#include "mg_model.h"
#include "mg_mtip.h"
#include "mg_rigid.h"
#include "mg_status.h"
#include "mg_work.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The parameters of every method; each method reads the ones it needs (the Python
 * registry, modelgen/native/feedforward.py, says which) and ignores the rest. */
typedef struct {
    mg_real mu;            /* modified tip: fraction of the elastic tip motion kept, (0, 1] */
    mg_real lambda;        /* output filter y = pdd + lambda pd [1/s], > 0 */
    mg_real Ts;            /* sample period [s], > 0 */
    mg_real damping;       /* feedforward damping D_ee = damping K_ee [s] ... */
    mg_real zeta;          /* ... or, when > 0, the modal D_ee = 2 zeta sqrt(K_ee) */
    mg_real joint_damping; /* D_rr = joint_damping I [N m s/rad] */
    mg_real sigma_min;     /* inner-outer: d's singular values are raised to this */
    mg_real delta;         /* inner-outer: Re(eig A~) <= delta counts as stable [1/s] */
    const mg_real *theta_star; /* modal methods: the N joint angles the modes are frozen at */
} mg_ff_args;

/* The state of any method (the caller owns it; no method keeps hidden state). */
typedef union {
    mg_mtip mtip;
    mg_rigid rigid;
} mg_ff_state;

typedef struct {
    const char *name;     /* as on the command line: "modified-tip", "inner-outer-modal" */
    mg_worksize (*work_size)(const mg_model *m);
    int (*init)(mg_ff_state *s, const mg_model *m, const mg_ff_args *a,
                const mg_real *theta0, mg_real *rwork, size_t n_real, mg_int *iwork,
                size_t n_int);
    /* p_d, pd_d, pdd_d: n_out each; tau, theta_d, thetad_d: N each; p_ff: n_out */
    int (*step)(mg_ff_state *s, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                mg_real *tau, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff);
} mg_ff_method;

/* The thesis' values: mu 0.75, lambda 30, Ts 1e-3, damping 0.03, zeta 0, joint_damping 0.01,
 * sigma_min 0.05, delta 1e-6, theta_star NULL. */
mg_ff_args mg_ff_defaults(void);
int mg_ff_count(void);
/* Row i of the table, NULL when i is out of range. */
const mg_ff_method *mg_ff_method_at(int i);
/* The row named `name`, NULL when there is none. */
const mg_ff_method *mg_ff_find(const char *name);

#ifdef __cplusplus
}
#endif

#endif /* MG_FF_H */
