/* mg_equil.c - see mg_equil.h and docs/theory.md section 1.9 */
#include <string.h>
#include "mg_equil.h"
#include "mg_linalg.h"

#define MG_EQUIL_TOL MG_R(1.0)

typedef struct {
    mg_real *x, *z, *h, *h2, *F, *Fn, *dx, *J, *L, *mw;
    mg_int *miw;
} work;

static void layout(work *w, const mg_model *m, mg_arena *a) {
    size_t n = (size_t)m->n_q, ne = (size_t)m->n_elastic;
    w->x = mg_take(a, n); w->z = mg_take(a, n); w->h = mg_take(a, n); w->h2 = mg_take(a, n);
    w->F = mg_take(a, ne + 1); w->Fn = mg_take(a, ne + 1); w->dx = mg_take(a, ne + 1);
    w->J = mg_take(a, ne * ne + 1); w->L = mg_take(a, ne * ne + 1);
    w->mw = mg_take(a, (size_t)m->bias.sz_w + 1);
    w->miw = mg_take_int(a, (size_t)m->bias.sz_iw + 1);
}

mg_worksize mg_equilibrium_work_size(const mg_model *m) {
    work w;
    mg_arena a = {0, 0, 0, 0, 0, 0};
    mg_worksize ws = {0, 0};
    if (!m) return ws;
    layout(&w, m, &a);
    ws.n_real = a.used_r; ws.n_int = a.used_i;
    return ws;
}

/* h = bias(x, 0) */
static int rest_bias(const mg_model *m, work *w, const mg_real *x, mg_real *h) {
    const mg_real *arg[2];
    mg_real *res[1];
    arg[0] = x; arg[1] = w->z; res[0] = h;
    if (mg_call(&m->bias, arg, res, w->miw, w->mw)) return MG_E_MODEL;
    return mg_all_finite(h, m->n_q) ? MG_OK : MG_E_DIVERGED;
}

/* F = h_e + (K x)_e, its max norm and the size S of the terms */
static mg_real residual(const mg_model *m, const mg_real *x, const mg_real *h, mg_real *F,
                        mg_real *S) {
    int n = m->n_q, N = m->n_joints, i, j;
    mg_real nf = 0, s = 0;
    for (i = N; i < n; ++i) {
        mg_real v = h[i], a = mg_fabs(h[i]);
        for (j = N; j < n; ++j) { v += m->K[i + n * j] * x[j]; a += mg_fabs(m->K[i + n * j] * x[j]); }
        F[i - N] = v;
        if (mg_fabs(v) > nf) nf = mg_fabs(v);
        if (a > s) s = a;
    }
    *S = s;
    return nf;
}

/* J = K_ee + d h_e / d q_e at x by forward differences (h = bias(x, 0) given) */
static int jacobian(const mg_model *m, work *w, const mg_real *h, mg_real scale) {
    int n = m->n_q, N = m->n_joints, ne = m->n_elastic, i, j, st;
    for (j = 0; j < ne; ++j) {
        mg_real xj = w->x[N + j], d;
        d = mg_sqrt(MG_EPS) * mg_fmax(mg_fabs(xj), scale);
        w->x[N + j] = xj + d;
        d = w->x[N + j] - xj;                 /* the step actually taken */
        st = rest_bias(m, w, w->x, w->h2);
        w->x[N + j] = xj;
        if (st) return st;
        for (i = 0; i < ne; ++i)
            w->J[i + ne * j] = m->K[(N + i) + n * (N + j)] + (w->h2[N + i] - h[N + i]) / d;
    }
    /* symmetrise (the Hessian of the potential) and factor */
    for (j = 0; j < ne; ++j)
        for (i = 0; i < ne; ++i)
            w->L[i + ne * j] = MG_R(0.5) * (w->J[i + ne * j] + w->J[j + ne * i]);
    return mg_chol(ne, w->L) ? MG_E_SINGULAR : MG_OK;
}

int mg_equilibrium(const mg_model *m, const mg_real *theta, mg_real *q, mg_real *tau,
                   int *iterations, mg_real *rwork, size_t n_real, mg_int *iwork,
                   size_t n_int) {
    work w;
    mg_arena a;
    int n, N, ne, i, j, it, k, st, fresh;
    mg_real nf, S, scale, kmax = 0, prev;
    if (!m || !theta || !q || !tau || !rwork || !iwork || !m->bias.eval || !m->K)
        return MG_E_ARG;
    if (m->bias.sz_arg > 2 || m->bias.sz_res > 1) return MG_E_ARG;
    if (!mg_all_finite(theta, m->n_joints)) return MG_E_NONFINITE;
    a.r = rwork; a.i = iwork; a.cap_r = n_real; a.cap_i = n_int; a.used_r = a.used_i = 0;
    layout(&w, m, &a);
    if (!mg_arena_ok(&a)) return MG_E_WORKSPACE;
    n = m->n_q; N = m->n_joints; ne = m->n_elastic;
    for (i = 0; i < n; ++i) { w.x[i] = i < N ? theta[i] : MG_R(0.0); w.z[i] = MG_R(0.0); }
    if ((st = rest_bias(m, &w, w.x, w.h))) return st;
    nf = residual(m, w.x, w.h, w.F, &S);
    it = 0;
    if (ne > 0 && nf > 0) {
        /* the deflection scale |g_e| / max K_ii: the finite-difference step's reference */
        for (i = N; i < n; ++i) if (m->K[i + n * i] > kmax) kmax = m->K[i + n * i];
        if (!(kmax > 0)) return MG_E_SINGULAR;
        scale = nf / kmax;
        if ((st = jacobian(m, &w, w.h, scale))) return st;
        fresh = 1;
        prev = nf;
        for (it = 1; ; ++it) {
            mg_real t = MG_R(1.0), dmax = 0, xmax = 0, nfn = 0, Sn = 0;
            if (it > MG_EQUIL_MAX_ITER) return MG_E_ITERATION;
            for (i = 0; i < ne; ++i) w.dx[i] = -w.F[i];
            mg_chol_solve(ne, w.L, w.dx);
            for (k = 0; k < MG_EQUIL_MAX_HALVING; ++k) {
                for (i = 0; i < ne; ++i) w.x[N + i] += t * w.dx[i];
                st = rest_bias(m, &w, w.x, w.h2);
                if (!st) nfn = residual(m, w.x, w.h2, w.Fn, &Sn);
                if (!st && nfn < nf) break;
                for (i = 0; i < ne; ++i) w.x[N + i] -= t * w.dx[i];
                if (st && st != MG_E_DIVERGED) return st;
                t *= MG_R(0.5);
            }
            if (k == MG_EQUIL_MAX_HALVING) {
                if (!fresh) {  /* a stale Jacobian: refresh it and try again */
                    if ((st = jacobian(m, &w, w.h, scale))) return st;
                    fresh = 1;
                    continue;
                }
                return MG_E_ITERATION;
            }
            for (i = 0; i < ne; ++i) {
                if (mg_fabs(t * w.dx[i]) > dmax) dmax = mg_fabs(t * w.dx[i]);
                if (mg_fabs(w.x[N + i]) > xmax) xmax = mg_fabs(w.x[N + i]);
            }
            memcpy(w.h, w.h2, sizeof(mg_real) * (size_t)n);
            memcpy(w.F, w.Fn, sizeof(mg_real) * (size_t)ne);
            nf = nfn; S = Sn;
            if (nf <= MG_EQUIL_TOL * (mg_real)(n + 16) * MG_EPS * S ||
                dmax <= MG_R(8.0) * MG_EPS * xmax)
                break;
            fresh = 0;
            if (nf > MG_R(0.01) * prev) {    /* slow: Newton with a fresh Jacobian */
                if ((st = jacobian(m, &w, w.h, scale))) return st;
                fresh = 1;
            }
            prev = nf;
        }
        /* stable: dF/dq_e positive definite at the solution */
        if ((st = jacobian(m, &w, w.h, scale))) return st;
    }
    for (j = 0; j < N; ++j) {
        mg_real v = w.h[j];
        for (i = 0; i < n; ++i) v += m->K[j + n * i] * w.x[i];
        tau[j] = v;
    }
    memcpy(q, w.x, sizeof(mg_real) * (size_t)n);
    if (iterations) *iterations = it;
    return MG_OK;
}
