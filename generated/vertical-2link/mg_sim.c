/* mg_sim.c - see mg_sim.h.
 *
 * The workspace is split in two: the feedforward's part in front (the largest any method
 * of the table needs, so one size query serves all) and the loop's part behind it. */
#include "mg_sim.h"

mg_worksize mg_sim_work_size(const mg_model *m) {
    mg_worksize r, c = mg_loop_work_size(m);
    int i;
    r.n_real = 0; r.n_int = 0;
    for (i = 0; i < mg_ff_count(); ++i) {
        mg_worksize w = mg_ff_method_at(i)->work_size(m);
        if (w.n_real > r.n_real) r.n_real = w.n_real;
        if (w.n_int > r.n_int) r.n_int = w.n_int;
    }
    r.n_real += c.n_real;
    r.n_int += c.n_int;
    return r;
}

mg_worksize mg_sim_plant_work_size(const mg_model *m, const mg_model *plant) {
    mg_worksize r = {0, 0}, a, b;
    if (!m) return r;
    r = mg_sim_work_size(m);
    if (!plant || plant == m) return r;
    a = mg_loop_work_size(m);
    b = mg_loop_work_size(plant);
    r.n_real = r.n_real - a.n_real + b.n_real;
    r.n_int = r.n_int - a.n_int + b.n_int;
    return r;
}

int mg_simulate(const mg_model *m, const mg_ff_method *ff, const mg_ff_args *fa,
                const mg_loop_params *lp, const mg_real *theta0, long K, const mg_real *p_d,
                const mg_real *pd_d, const mg_real *pdd_d, mg_real *tau_ff, mg_real *theta_d,
                mg_real *thetad_d, mg_real *p_ff, mg_real *tau, mg_real *p_tip, mg_real *q,
                long *done, mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int) {
    return mg_simulate_plant(m, m, ff, fa, lp, theta0, K, p_d, pd_d, pdd_d, tau_ff, theta_d,
                             thetad_d, p_ff, tau, p_tip, q, done, rwork, n_real, iwork, n_int);
}

int mg_simulate_plant(const mg_model *m, const mg_model *plant, const mg_ff_method *ff,
                      const mg_ff_args *fa, const mg_loop_params *lp, const mg_real *theta0,
                      long K, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                      mg_real *tau_ff, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff,
                      mg_real *tau, mg_real *p_tip, mg_real *q, long *done, mg_real *rwork,
                      size_t n_real, mg_int *iwork, size_t n_int) {
    mg_ff_state st_ff;
    mg_loop lo;
    mg_worksize wf, wl;
    long k;
    int st, N, no, n;
    if (!m || !plant || !ff || !fa || !theta0 || !p_d || !pd_d || !pdd_d || !tau_ff || !theta_d ||
        !thetad_d || !p_ff || !done || !rwork || !iwork || K < 0)
        return MG_E_ARG;
    if (lp && (!tau || !p_tip || !q)) return MG_E_ARG;
    if (plant->n_joints != m->n_joints || plant->n_out != m->n_out) return MG_E_ARG;
    *done = 0;
    N = m->n_joints; no = m->n_out; n = plant->n_q;
    wf = ff->work_size(m);
    wl = mg_loop_work_size(plant);
    if (wf.n_real + wl.n_real > n_real || wf.n_int + wl.n_int > n_int) return MG_E_WORKSPACE;
    if ((st = ff->init(&st_ff, m, fa, theta0, rwork, wf.n_real, iwork, wf.n_int))) return st;
    if (lp && (st = mg_loop_init(&lo, plant, lp, theta0, rwork + wf.n_real, wl.n_real,
                                 iwork + wf.n_int, wl.n_int)))
        return st;
    for (k = 0; k < K; ++k) {
        const mg_real *pk = p_d + k * no, *pdk = pd_d + k * no, *pddk = pdd_d + k * no;
        mg_real *tk = tau_ff + k * N, *thk = theta_d + k * N, *thdk = thetad_d + k * N;
        if ((st = ff->step(&st_ff, pk, pdk, pddk, tk, thk, thdk, p_ff + k * no))) return st;
        if (lp && (st = mg_loop_step(&lo, tk, thk, thdk, tau + k * N, p_tip + k * no,
                                     q + k * n)))
            return st;
        *done = k + 1;
    }
    return MG_OK;
}
