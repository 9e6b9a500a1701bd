/* mg_ff.c - the feedforward table (see mg_ff.h).
 *
 * Each row adapts one method's own init to the common mg_ff_args. The methods with a
 * damping matrix build it with mg_damping in the caller's workspace, after the method's
 * own arrays: D (n_q^2) and mg_damping's scratch (2 n_q^2 + n_q) are only needed during
 * init (the method copies D), so the work size is the method's plus those. */
#include <string.h>
#include "mg_ff.h"

static size_t damping_extra(const mg_model *m) {
    size_t n = m ? (size_t)m->n_q : 0;
    return 3 * n * n + n;
}

static mg_worksize ws_mtip(const mg_model *m) {
    mg_worksize w = mg_mtip_work_size(m);
    w.n_real += damping_extra(m);
    return w;
}

static mg_worksize ws_rigid(const mg_model *m) { return mg_rigid_work_size(m); }

/* D from the arguments in the workspace tail; the method's own part stays in front */
static int ff_damping(const mg_model *m, const mg_ff_args *a, mg_real *rwork, size_t n_real,
                      mg_real **D, size_t *n_own) {
    size_t n = (size_t)m->n_q, extra = damping_extra(m);
    mg_worksize own = mg_mtip_work_size(m);
    if (own.n_real + extra > n_real) return MG_E_WORKSPACE;
    *n_own = own.n_real;
    *D = rwork + own.n_real;
    return mg_damping(m, a->damping, a->zeta, a->joint_damping, *D, *D + n * n, 2 * n * n + n);
}

static int init_mtip(mg_ff_state *s, const mg_model *m, const mg_ff_args *a,
                     const mg_real *theta0, mg_real *rw, size_t n_real, mg_int *iw,
                     size_t n_int) {
    mg_mtip_params p;
    mg_real *D;
    size_t own;
    int st;
    if (!s || !m || !a || !rw) return MG_E_ARG;
    if ((st = ff_damping(m, a, rw, n_real, &D, &own))) return st;
    p.mu = a->mu; p.lambda = a->lambda; p.D = D; p.Ts = a->Ts;
    return mg_mtip_init(&s->mtip, m, &p, theta0, rw, own, iw, n_int);
}

static int init_io(mg_ff_state *s, const mg_model *m, const mg_ff_args *a,
                   const mg_real *theta0, mg_real *rw, size_t n_real, mg_int *iw,
                   size_t n_int) {
    mg_io_params p;
    mg_real *D;
    size_t own;
    int st;
    if (!s || !m || !a || !rw) return MG_E_ARG;
    if ((st = ff_damping(m, a, rw, n_real, &D, &own))) return st;
    p.lambda = a->lambda; p.Ts = a->Ts; p.D = D; p.sigma_min = a->sigma_min;
    p.delta = a->delta;
    return mg_io_init(&s->mtip, m, &p, theta0, rw, own, iw, n_int);
}

static mg_mtip_modal_params modal_params(const mg_ff_args *a, const mg_real *theta0) {
    mg_mtip_modal_params p;
    p.mu = a->mu; p.lambda = a->lambda; p.Ts = a->Ts; p.damping = a->damping; p.zeta = a->zeta;
    p.joint_damping = a->joint_damping;
    p.theta_star = a->theta_star ? a->theta_star : theta0;
    return p;
}

static int init_mtip_modal(mg_ff_state *s, const mg_model *m, const mg_ff_args *a,
                           const mg_real *theta0, mg_real *rw, size_t n_real, mg_int *iw,
                           size_t n_int) {
    mg_mtip_modal_params p;
    if (!s || !a) return MG_E_ARG;
    p = modal_params(a, theta0);
    return mg_mtip_init_modal(&s->mtip, m, &p, theta0, rw, n_real, iw, n_int);
}

static int init_io_modal(mg_ff_state *s, const mg_model *m, const mg_ff_args *a,
                         const mg_real *theta0, mg_real *rw, size_t n_real, mg_int *iw,
                         size_t n_int) {
    mg_io_params p;
    mg_mtip_modal_params mp;
    if (!s || !a) return MG_E_ARG;
    mp = modal_params(a, theta0);
    mp.mu = MG_R(1.0); /* the inner-outer inverse tracks the true tip */
    p.lambda = a->lambda; p.Ts = a->Ts; p.D = NULL; p.sigma_min = a->sigma_min;
    p.delta = a->delta;
    return mg_io_init_modal(&s->mtip, m, &p, &mp, theta0, rw, n_real, iw, n_int);
}

static int init_rigid(mg_ff_state *s, const mg_model *m, const mg_ff_args *a,
                      const mg_real *theta0, mg_real *rw, size_t n_real, mg_int *iw,
                      size_t n_int) {
    (void)a;
    if (!s) return MG_E_ARG;
    return mg_rigid_init(&s->rigid, m, theta0, rw, n_real, iw, n_int);
}

static int step_mtip(mg_ff_state *s, const mg_real *p_d, const mg_real *pd_d,
                     const mg_real *pdd_d, mg_real *tau, mg_real *theta_d, mg_real *thetad_d,
                     mg_real *p_ff) {
    if (!s) return MG_E_ARG;
    return mg_mtip_step(&s->mtip, p_d, pd_d, pdd_d, tau, theta_d, thetad_d, p_ff);
}

static int step_rigid(mg_ff_state *s, const mg_real *p_d, const mg_real *pd_d,
                      const mg_real *pdd_d, mg_real *tau, mg_real *theta_d, mg_real *thetad_d,
                      mg_real *p_ff) {
    if (!s) return MG_E_ARG;
    return mg_rigid_step(&s->rigid, p_d, pd_d, pdd_d, tau, theta_d, thetad_d, p_ff);
}

/* The order is the Python registry's and nothing else's: rows are found by name. */
static const mg_ff_method METHODS[] = {
    {"modified-tip", ws_mtip, init_mtip, step_mtip},
    {"rigid", ws_rigid, init_rigid, step_rigid},
    {"modified-tip-modal", ws_mtip, init_mtip_modal, step_mtip},
    {"inner-outer", ws_mtip, init_io, step_mtip},
    {"inner-outer-modal", ws_mtip, init_io_modal, step_mtip},
};

mg_ff_args mg_ff_defaults(void) {
    mg_ff_args a;
    a.mu = MG_R(0.75); a.lambda = MG_R(30.0); a.Ts = MG_R(1e-3); a.damping = MG_R(0.03);
    a.zeta = MG_R(0.0); a.joint_damping = MG_R(0.01); a.sigma_min = MG_R(0.05);
    a.delta = MG_R(1e-6); a.theta_star = NULL;
    return a;
}

int mg_ff_count(void) { return (int)(sizeof METHODS / sizeof METHODS[0]); }

const mg_ff_method *mg_ff_method_at(int i) {
    return i >= 0 && i < mg_ff_count() ? &METHODS[i] : NULL;
}

const mg_ff_method *mg_ff_find(const char *name) {
    int i;
    if (!name) return NULL;
    for (i = 0; i < mg_ff_count(); ++i)
        if (strcmp(METHODS[i].name, name) == 0) return &METHODS[i];
    return NULL;
}
