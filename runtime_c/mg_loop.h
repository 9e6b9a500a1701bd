/* mg_loop.h - decoupled PD joint loop at the controller rate around a simulated plant.
 *
 * tau_k = sat(tau_ff + Kp (theta_d - theta_m) + Kd (thetad_d - thetad_m)), held for one
 * period (zero-order hold) while the plant - the full flexible model with the
 * description's own damping - is integrated by RK4 with sub-steps fine enough for its
 * highest natural frequency. Optional torque saturation and encoder quantisation. */
#ifndef MG_LOOP_H
#define MG_LOOP_H

#include <stddef.h>
#include "mg_model.h"
#include "mg_status.h"
#include "mg_work.h"

typedef struct {
    const double *Kp, *Kd; /* N gains each */
    double Ts;             /* controller period [s] */
    double tau_max;        /* saturation |tau_i| <= tau_max; 0: none */
    double quantum;        /* encoder resolution [rad]; 0: exact angles and rates */
} mg_loop_params;

typedef struct {
    const mg_model *m;
    int n, N, nsub;
    double Ts, tau_max, quantum, omega_max;
    long k;
    double *Kp, *Kd, *z, *th_prev, *zt, *k1, *k2, *k3, *k4, *zs, *M, *h, *tau, *mw, *pw,
        *Jw;
    mg_int *miw;
} mg_loop;

mg_worksize mg_loop_work_size(const mg_model *m);
int mg_loop_init(mg_loop *s, const mg_model *m, const mg_loop_params *p, const double *theta0,
                 double *rwork, size_t n_real, mg_int *iwork, size_t n_int);
/* One controller tick. Outputs the torque applied over [t_k, t_k+1) and the plant at t_k
 * (before the step): tip p (n_out), q (n_q). Any output pointer but tau may be NULL. */
int mg_loop_step(mg_loop *s, const double *tau_ff, const double *theta_d,
                 const double *thetad_d, double *tau, double *p_tip, double *q);

#endif /* MG_LOOP_H */
