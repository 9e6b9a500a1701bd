/* mg_sim.c - see mg_sim.h */
#include "mg_sim.h"

mg_worksize mg_sim_work_size(const mg_model *m) {
    mg_worksize a = mg_mtip_work_size(m), b = mg_rigid_work_size(m), c = mg_loop_work_size(m),
                r;
    r.n_real = (a.n_real > b.n_real ? a.n_real : b.n_real) + c.n_real;
    r.n_int = (a.n_int > b.n_int ? a.n_int : b.n_int) + c.n_int;
    return r;
}

int mg_simulate(const mg_model *m, int ff, const void *ff_params, const mg_loop_params *lp,
                const double *theta0, long K, const double *p_d, const double *pd_d,
                const double *pdd_d, double *tau_ff, double *theta_d, double *thetad_d,
                double *p_ff, double *tau, double *p_tip, double *q, long *done,
                double *rwork, size_t n_real, mg_int *iwork, size_t n_int) {
    mg_mtip mt;
    mg_rigid rg;
    mg_loop lo;
    mg_worksize wf, wl;
    long k;
    int st, N, no, n;
    if (!m || !theta0 || !p_d || !pd_d || !pdd_d || !tau_ff || !theta_d || !thetad_d ||
        !p_ff || !done || !rwork || !iwork || K < 0)
        return MG_E_ARG;
    if (lp && (!tau || !p_tip || !q)) return MG_E_ARG;
    if (ff < MG_FF_MODIFIED_TIP || ff > MG_FF_INNER_OUTER_MODAL) return MG_E_ARG;
    if (ff != MG_FF_RIGID && !ff_params) return MG_E_ARG;
    *done = 0;
    N = m->n_joints; no = m->n_out; n = m->n_q;
    wf = ff == MG_FF_RIGID ? mg_rigid_work_size(m) : mg_mtip_work_size(m);
    wl = mg_loop_work_size(m);
    if (wf.n_real + wl.n_real > n_real || wf.n_int + wl.n_int > n_int) return MG_E_WORKSPACE;
    if (ff == MG_FF_RIGID)
        st = mg_rigid_init(&rg, m, theta0, rwork, wf.n_real, iwork, wf.n_int);
    else if (ff == MG_FF_MODIFIED_TIP)
        st = mg_mtip_init(&mt, m, (const mg_mtip_params *)ff_params, theta0, rwork, wf.n_real,
                          iwork, wf.n_int);
    else if (ff == MG_FF_MODIFIED_TIP_MODAL)
        st = mg_mtip_init_modal(&mt, m, (const mg_mtip_modal_params *)ff_params, theta0, rwork,
                                wf.n_real, iwork, wf.n_int);
    else if (ff == MG_FF_INNER_OUTER)
        st = mg_io_init(&mt, m, (const mg_io_params *)ff_params, theta0, rwork, wf.n_real,
                        iwork, wf.n_int);
    else
        st = mg_io_init_modal(&mt, m, &((const mg_io_modal_params *)ff_params)->io,
                              &((const mg_io_modal_params *)ff_params)->modal, theta0, rwork,
                              wf.n_real, iwork, wf.n_int);
    if (st) return st;
    if (lp && (st = mg_loop_init(&lo, m, lp, theta0, rwork + wf.n_real, wl.n_real,
                                 iwork + wf.n_int, wl.n_int)))
        return st;
    for (k = 0; k < K; ++k) {
        const double *pk = p_d + k * no, *pdk = pd_d + k * no, *pddk = pdd_d + k * no;
        double *tk = tau_ff + k * N, *thk = theta_d + k * N, *thdk = thetad_d + k * N;
        if (ff == MG_FF_RIGID)
            st = mg_rigid_step(&rg, pk, pdk, pddk, tk, thk, thdk, p_ff + k * no);
        else
            st = mg_mtip_step(&mt, pk, pdk, pddk, tk, thk, thdk, p_ff + k * no);
        if (st) return st;
        if (lp && (st = mg_loop_step(&lo, tk, thk, thdk, tau + k * N, p_tip + k * no,
                                     q + k * n)))
            return st;
        *done = k + 1;
    }
    return MG_OK;
}
