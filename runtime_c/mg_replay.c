/* mg_replay.c - see mg_replay.h */
#include "mg_replay.h"

mg_worksize mg_replay_work_size(const mg_model *plant) {
    return mg_loop_work_size(plant);
}

int mg_replay(const mg_model *plant, const mg_loop_params *lp, const mg_real *theta0, long K,
              const mg_real *tau_ff, const mg_real *theta_d, const mg_real *thetad_d,
              mg_real *tau, mg_real *p_tip, mg_real *q, long *done, mg_real *rwork,
              size_t n_real, mg_int *iwork, size_t n_int) {
    mg_loop lo;
    mg_worksize wl;
    long k;
    int st, N, no, n;
    if (!plant || !lp || !theta0 || !tau_ff || !theta_d || !thetad_d || !tau || !p_tip ||
        !done || !rwork || !iwork || K < 0)
        return MG_E_ARG;
    *done = 0;
    N = plant->n_joints; no = plant->n_out; n = plant->n_q;
    wl = mg_loop_work_size(plant);
    if (wl.n_real > n_real || wl.n_int > n_int) return MG_E_WORKSPACE;
    if ((st = mg_loop_init(&lo, plant, lp, theta0, rwork, wl.n_real, iwork, wl.n_int)))
        return st;
    for (k = 0; k < K; ++k) {
        if ((st = mg_loop_step(&lo, tau_ff + k * N, theta_d + k * N, thetad_d + k * N,
                               tau + k * N, p_tip + k * no, q ? q + k * n : NULL)))
            return st;
        *done = k + 1;
    }
    return MG_OK;
}
