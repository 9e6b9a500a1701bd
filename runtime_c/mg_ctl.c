/* mg_ctl.c - CT, FED and RFED joint control around a simulated rigid plant (mg_ctl.h;
 * docs/theory.md section 7.2).
 *
 * Per tick k: tau_k = law(measured z_k, reference k) - one generated call (id for CT and
 * FED, nle for RFED) plus O(n) arithmetic - optionally saturated at +-tau_max; then the
 * plant z = (q, qd), M_s(q) qdd = tau_k - nle_s(q, qd), is integrated over [t_k, t_k + Ts)
 * with tau_k held, by nsub classical RK4 sub-steps of h = Ts / nsub. Each RK4 stage costs
 * two generated calls (mass_s, nle_s) and a Cholesky solve (n^3 / 3 flops), so a tick
 * costs 1 + 8 nsub generated calls. No iteration: every loop runs a fixed count (n, the
 * nsub <= 1000000 sub-steps, the K ticks of mg_ctl_run).
 * Safeguards: every stage's state and the final state are checked finite (else
 * MG_E_DIVERGED), M_s must be positive definite (else MG_E_SINGULAR); the step works in
 * zs and commits to z only when all sub-steps succeeded, so an error leaves the state
 * as it was. */
#include <math.h>
#include <string.h>
#include "mg_ctl.h"
#include "mg_linalg.h"

/* the arrays of the state, carved in this order; run once with a counting arena
   (mg_ctl_work_size) and once for real (mg_ctl_init), so the two always agree */
static void layout(mg_ctl *s, const mg_rigid_model *m, mg_arena *a) {
    size_t n = (size_t)m->n;
    s->Kp = mg_take(a, n); s->Kd = mg_take(a, n); s->J = mg_take(a, n);
    s->scale = mg_take(a, n); s->z = mg_take(a, 2 * n); s->zs = mg_take(a, 2 * n);
    s->zt = mg_take(a, 2 * n); s->k1 = mg_take(a, 2 * n); s->k2 = mg_take(a, 2 * n);
    s->k3 = mg_take(a, 2 * n); s->k4 = mg_take(a, 2 * n); s->M = mg_take(a, n * n);
    s->b = mg_take(a, n); s->tau = mg_take(a, n); s->u = mg_take(a, n);
    /* + 1: a non-empty array even when the model needs no work (sz_w == 0) */
    s->mw = mg_take(a, (size_t)m->sz_w + 1);
    s->miw = mg_take_int(a, (size_t)m->sz_iw + 1);
    s->fr = mg_take(a, MG_CTL_FRICTION * n);
}

mg_worksize mg_ctl_work_size(const mg_rigid_model *m) {
    mg_ctl s;
    mg_arena a = {0, 0, 0, 0, 0, 0};
    mg_worksize ws = {0, 0};
    if (!m || m->n < 1) return ws;
    layout(&s, m, &a);
    ws.n_real = a.used_r; ws.n_int = a.used_i;
    return ws;
}

/* the functions used, with argument arrays of 3 and result arrays of 1 (as called here):
   a generated function may read sz_arg pointers of arg[] and sz_res of res[] (CasADi's
   sizes, which can exceed n_in), so they must fit the arrays on the stack in law() and
   plant_rhs() */
static int fn_ok(const mg_function *f, int n_in) {
    return f->eval && f->n_in == n_in && f->n_out == 1 && f->sz_arg <= 3 && f->sz_res <= 1;
}

static int model_ok(const mg_rigid_model *m) {
    return m && m->n >= 1 && fn_ok(&m->id, 3) && fn_ok(&m->nle, 2) && fn_ok(&m->mass_s, 2) &&
           fn_ok(&m->nle_s, 3);
}

static int nonneg_finite(const mg_real *x, int n) {
    int i;
    if (!mg_all_finite(x, n)) return 0;
    for (i = 0; i < n; ++i)
        if (x[i] < 0) return 0;
    return 1;
}

int mg_ctl_init(mg_ctl *s, const mg_rigid_model *m, const mg_ctl_params *p, const mg_real *q0,
                const mg_real *qd0, mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int) {
    mg_ctl t;
    mg_arena a;
    int i, n;
    if (!s || !model_ok(m) || !p || !p->Kp || !p->Kd || !q0 || !rwork || !iwork) return MG_E_ARG;
    n = m->n;
    if (p->law < MG_CTL_CT || p->law > MG_CTL_RFED) return MG_E_ARG;
    if (p->law != MG_CTL_CT && !p->J) return MG_E_ARG;
    if (!mg_all_finite(p->Kp, n) || !mg_all_finite(p->Kd, n) || !mg_all_finite(&p->Ts, 1) ||
        !mg_all_finite(&p->tau_max, 1) || !mg_all_finite(q0, n) ||
        (qd0 && !mg_all_finite(qd0, n)) || (p->J && !mg_all_finite(p->J, n)) ||
        (p->plant_scale && !mg_all_finite(p->plant_scale, n)))
        return MG_E_NONFINITE;
    if (!nonneg_finite(p->Kp, n) || !nonneg_finite(p->Kd, n) || (p->J && !nonneg_finite(p->J, n)))
        return MG_E_ARG;
    /* nsub <= 1e6 bounds the work of one tick (8 nsub generated calls) */
    if (p->Ts < 0 || p->tau_max < 0 || p->nsub < 0 || p->nsub > 1000000) return MG_E_ARG;
    if (p->plant_scale)
        for (i = 0; i < n; ++i)
            if (!(p->plant_scale[i] > 0)) return MG_E_ARG;
    if (p->friction) {
        if (!mg_all_finite(p->friction, MG_CTL_FRICTION * n)) return MG_E_NONFINITE;
        for (i = 0; i < n; ++i) {
            const mg_real *f = p->friction + MG_CTL_FRICTION * i;
            if (f[0] < 0 || f[1] < 0 || f[2] < 0 || !(f[3] > 0) || !(f[4] > 0)) return MG_E_ARG;
        }
    }
    /* built in the local t and copied to *s only at the end: *s untouched on error, and
       nothing is written into the workspace before the size check passed */
    a.r = rwork; a.i = iwork; a.cap_r = n_real; a.cap_i = n_int; a.used_r = a.used_i = 0;
    memset(&t, 0, sizeof t);
    layout(&t, m, &a);
    if (!mg_arena_ok(&a)) return MG_E_WORKSPACE;
    t.m = m; t.n = n; t.law = p->law; t.k = 0;
    t.Ts = p->Ts > 0 ? p->Ts : MG_CTL_TS_DEFAULT;
    t.nsub = p->nsub > 0 ? p->nsub : MG_CTL_NSUB_DEFAULT;
    t.tau_max = p->tau_max;
    for (i = 0; i < n; ++i) {
        t.Kp[i] = p->Kp[i]; t.Kd[i] = p->Kd[i];
        t.J[i] = p->J ? p->J[i] : MG_R(0.0);
        t.scale[i] = p->plant_scale ? p->plant_scale[i] : MG_R(1.0);
        t.z[i] = q0[i]; t.z[n + i] = qd0 ? qd0[i] : MG_R(0.0);
    }
    if (p->friction)
        memcpy(t.fr, p->friction, sizeof(mg_real) * (size_t)(MG_CTL_FRICTION * n));
    else
        t.fr = NULL;
    *s = t;
    return MG_OK;
}

/* the law into s->tau (s->u as scratch); nothing else changes. s->tau is scratch too:
   the caller's tau receives it only on success */
static int law(mg_ctl *s, const mg_real *q, const mg_real *qd, const mg_real *q_d,
               const mg_real *qd_d, const mg_real *qdd_d) {
    const mg_rigid_model *m = s->m;
    int n = s->n, i, st;
    const mg_real *arg[3];
    mg_real *res[1];
    res[0] = s->tau;
    if (s->law == MG_CTL_CT) { /* u = qdd_d + Kd ed + Kp e, then tau = id(q, qd, u) */
        for (i = 0; i < n; ++i)
            s->u[i] = qdd_d[i] + s->Kd[i] * (qd_d[i] - qd[i]) + s->Kp[i] * (q_d[i] - q[i]);
        arg[0] = q; arg[1] = qd; arg[2] = s->u;
        if ((st = mg_call(&m->id, arg, res, s->miw, s->mw))) return st;
    } else if (s->law == MG_CTL_FED) { /* id on the reference, + J (Kp e + Kd ed) */
        arg[0] = q_d; arg[1] = qd_d; arg[2] = qdd_d;
        if ((st = mg_call(&m->id, arg, res, s->miw, s->mw))) return st;
        for (i = 0; i < n; ++i)
            s->tau[i] += s->J[i] * (s->Kp[i] * (q_d[i] - q[i]) + s->Kd[i] * (qd_d[i] - qd[i]));
    } else { /* RFED: nle on the reference, + J (Kp e + Kd ed + qdd_d) */
        arg[0] = q_d; arg[1] = qd_d;
        if ((st = mg_call(&m->nle, arg, res, s->miw, s->mw))) return st;
        for (i = 0; i < n; ++i)
            s->tau[i] += s->J[i] * (s->Kp[i] * (q_d[i] - q[i]) + s->Kd[i] * (qd_d[i] - qd[i]) +
                                    qdd_d[i]);
    }
    if (s->tau_max > 0) /* clamp; a NaN passes both tests and is caught just below */
        for (i = 0; i < n; ++i)
            s->tau[i] = s->tau[i] > s->tau_max ? s->tau_max
                        : (s->tau[i] < -s->tau_max ? -s->tau_max : s->tau[i]);
    return mg_all_finite(s->tau, n) ? MG_OK : MG_E_DIVERGED;
}

int mg_ctl_torque(mg_ctl *s, const mg_real *q, const mg_real *qd, const mg_real *q_d,
                  const mg_real *qd_d, const mg_real *qdd_d, mg_real *tau) {
    int st;
    if (!s || !s->m || !q || !qd || !q_d || !qd_d || !qdd_d || !tau) return MG_E_ARG;
    if (!mg_all_finite(q, s->n) || !mg_all_finite(qd, s->n) || !mg_all_finite(q_d, s->n) ||
        !mg_all_finite(qd_d, s->n) || !mg_all_finite(qdd_d, s->n))
        return MG_E_NONFINITE;
    if ((st = law(s, q, qd, q_d, qd_d, qdd_d))) return st;
    memcpy(tau, s->tau, sizeof(mg_real) * (size_t)s->n);
    return MG_OK;
}

/* f = (qd, M_s(q)^-1 (tau - nle_s(q, qd))) (mg_ctl.h); z = (q, qd), so z itself is the q
   argument and z + n the qd one */
int mg_ctl_plant_rhs(const mg_rigid_model *m, const mg_real *z, const mg_real *scale,
                     const mg_real *tau, const mg_real *fr, mg_real *M, mg_real *b,
                     mg_int *iw, mg_real *w, mg_real *f) {
    int n, i, st;
    const mg_real *arg[3];
    mg_real *res[1];
    if (!m || m->n < 1 || !fn_ok(&m->mass_s, 2) || !fn_ok(&m->nle_s, 3) || !z || !scale ||
        !tau || !M || !b || !f)
        return MG_E_ARG;
    n = m->n;
    if (!mg_all_finite(z, 2 * n)) return MG_E_DIVERGED;
    arg[0] = z; arg[1] = scale; res[0] = M;
    if ((st = mg_call(&m->mass_s, arg, res, iw, w))) return st;
    arg[0] = z; arg[1] = z + n; arg[2] = scale; res[0] = b;
    if ((st = mg_call(&m->nle_s, arg, res, iw, w))) return st;
    if ((st = mg_chol(n, M))) return st; /* M_s not positive definite: MG_E_SINGULAR */
    for (i = 0; i < n; ++i) f[n + i] = tau[i] - b[i];
    if (fr) /* joint friction (mg_ctl.h): mg_loop.c's tau_f, its tanh from one exp */
        for (i = 0; i < n; ++i) {
            const mg_real *c = fr + MG_CTL_FRICTION * i, wi = z[n + i], r = wi / c[3],
                          x = wi / c[4], e = mg_exp(-r * r),
                          et = mg_exp(-MG_R(2.0) * (x < 0 ? -x : x)),
                          t = (MG_R(1.0) - et) / (MG_R(1.0) + et);
            f[n + i] -= c[0] * wi + (c[1] + (c[2] - c[1]) * e) * (x < 0 ? -t : t);
        }
    mg_chol_solve(n, M, f + n);
    for (i = 0; i < n; ++i) f[i] = z[n + i];
    return MG_OK;
}

static int plant_rhs(mg_ctl *s, const mg_real *z, mg_real *f) {
    return mg_ctl_plant_rhs(s->m, z, s->scale, s->tau, s->fr, s->M, s->b, s->miw, s->mw, f);
}

int mg_ctl_step(mg_ctl *s, const mg_real *q_d, const mg_real *qd_d, const mg_real *qdd_d,
                mg_real *tau, mg_real *q, mg_real *qd) {
    int n, i, j, st;
    mg_real h;
    if (!s || !s->m || !q_d || !qd_d || !qdd_d || !tau) return MG_E_ARG;
    n = s->n;
    if (!mg_all_finite(q_d, n) || !mg_all_finite(qd_d, n) || !mg_all_finite(qdd_d, n))
        return MG_E_NONFINITE;
    /* the state is measured exactly at t_k: the law sees z itself */
    if ((st = law(s, s->z, s->z + n, q_d, qd_d, qdd_d))) return st;
    /* RK4 sub-steps into zs; committed only if every stage succeeded */
    h = s->Ts / s->nsub;
    memcpy(s->zs, s->z, sizeof(mg_real) * 2 * (size_t)n);
    for (j = 0; j < s->nsub; ++j) {
        if ((st = plant_rhs(s, s->zs, s->k1))) return st;
        for (i = 0; i < 2 * n; ++i) s->zt[i] = s->zs[i] + MG_R(0.5) * h * s->k1[i];
        if ((st = plant_rhs(s, s->zt, s->k2))) return st;
        for (i = 0; i < 2 * n; ++i) s->zt[i] = s->zs[i] + MG_R(0.5) * h * s->k2[i];
        if ((st = plant_rhs(s, s->zt, s->k3))) return st;
        for (i = 0; i < 2 * n; ++i) s->zt[i] = s->zs[i] + h * s->k3[i];
        if ((st = plant_rhs(s, s->zt, s->k4))) return st;
        for (i = 0; i < 2 * n; ++i)
            s->zs[i] += h / MG_R(6.0) * (s->k1[i] + MG_R(2.0) * s->k2[i] + MG_R(2.0) * s->k3[i] + s->k4[i]);
        if (!mg_all_finite(s->zs, 2 * n)) return MG_E_DIVERGED;
    }
    /* outputs first (tau and the state at t_k), then the commit to t_k+1 */
    memcpy(tau, s->tau, sizeof(mg_real) * (size_t)n);
    if (q) memcpy(q, s->z, sizeof(mg_real) * (size_t)n);
    if (qd) memcpy(qd, s->z + n, sizeof(mg_real) * (size_t)n);
    memcpy(s->z, s->zs, sizeof(mg_real) * 2 * (size_t)n);
    s->k += 1;
    return MG_OK;
}

int mg_ctl_run(const mg_rigid_model *m, const mg_ctl_params *p, const mg_real *q0,
               const mg_real *qd0, long K, const mg_real *q_d, const mg_real *qd_d,
               const mg_real *qdd_d, mg_real *tau, mg_real *q, mg_real *qd, long *done,
               mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int) {
    mg_ctl s; /* the struct on the stack, its arrays in the caller's workspace */
    long k;
    int st;
    size_t n;
    if (done) *done = 0; /* before the checks: *done is valid on every return */
    if (!done || K < 0 || !q_d || !qd_d || !qdd_d || !tau || !q || !qd) return MG_E_ARG;
    if ((st = mg_ctl_init(&s, m, p, q0, qd0, rwork, n_real, iwork, n_int))) return st;
    n = (size_t)m->n;
    for (k = 0; k < K; ++k) {
        size_t o = (size_t)k * n; /* sample k's row */
        if ((st = mg_ctl_step(&s, q_d + o, qd_d + o, qdd_d + o, tau + o, q + o, qd + o)))
            return st;
        *done = k + 1;
    }
    return MG_OK;
}
