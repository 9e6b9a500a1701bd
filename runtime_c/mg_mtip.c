/* mg_mtip.c - modified-tip inverse, full model. The algorithm is docs/runtime.md. */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_mtip.h"

#define GAMMA 1.7071067811865475 /* 1 + 1/sqrt(2) */

static void layout(mg_mtip *s, const mg_model *m, mg_arena *a) {
    size_t n = (size_t)m->n_q, N = (size_t)m->n_joints, no = (size_t)m->n_out;
    s->D = mg_take(a, n * n); s->z = mg_take(a, 2 * n); s->F = mg_take(a, 2 * n);
    s->u = mg_take(a, N); s->p = mg_take(a, no); s->Wq = mg_take(a, n * n);
    s->Wv = mg_take(a, n * n); s->y_prev = mg_take(a, no);
    s->M = mg_take(a, n * n); s->L = mg_take(a, n * n); s->Minv = mg_take(a, n * n);
    s->h = mg_take(a, n); s->J = mg_take(a, no * n); s->Jd = mg_take(a, no * n);
    s->C = mg_take(a, n * n); s->G = mg_take(a, n * N); s->dm = mg_take(a, N * N);
    s->a0 = mg_take(a, n); s->t1 = mg_take(a, n); s->t2 = mg_take(a, n);
    s->X1 = mg_take(a, n * n); s->X2 = mg_take(a, n * n); s->X3 = mg_take(a, n * n); s->T = mg_take(a, no * n);
    s->S = mg_take(a, n * n); s->k1 = mg_take(a, 2 * n); s->k2 = mg_take(a, 2 * n);
    s->z2 = mg_take(a, 2 * n); s->F2 = mg_take(a, 2 * n); s->zn = mg_take(a, 2 * n);
    s->Fn = mg_take(a, 2 * n); s->un = mg_take(a, N); s->pn = mg_take(a, no);
    s->Wqn = mg_take(a, n * n); s->Wvn = mg_take(a, n * n);
    s->mw = mg_take(a, (size_t)m->sz_w + 1); s->jdq = mg_take(a, no);
    s->piv_d = mg_take_int(a, N); s->piv_S = mg_take_int(a, n);
    s->miw = mg_take_int(a, (size_t)m->sz_iw + 1);
}

mg_worksize mg_mtip_work_size(const mg_model *m) {
    mg_mtip s;
    mg_arena a = {0, 0, 0, 0, 0, 0};
    mg_worksize ws = {0, 0};
    if (!m) return ws;
    layout(&s, m, &a);
    ws.n_real = a.used_r; ws.n_int = a.used_i;
    return ws;
}

/* P X = X - G d^-1 (J_mu X) in place, X n x n (d already LU-factored in s->dm) */
static void project(mg_mtip *s, double *X) {
    int n = s->n, N = s->N, no = s->no, j;
    mg_gemm(no, n, n, 1.0, s->J, X, 0.0, s->T);
    for (j = 0; j < n; ++j) mg_lu_solve(N, s->dm, s->piv_d, s->T + no * j);
    mg_gemm(n, n, N, -1.0, s->G, s->T, 1.0, X);
}

/* F(z, y), the output u and tip p; W (Wq, Wv) too when Wq != NULL. */
static int rhs(mg_mtip *s, const double *z, const double *y, double *F, double *u,
               double *p, double *Wq, double *Wv) {
    const mg_model *m = s->m;
    int n = s->n, N = s->N, no = s->no, i, j, st;
    const double *q = z, *v = z + n;
    const double *arg[2];
    double *res[5];
    arg[0] = q; arg[1] = v;
    res[0] = s->M; res[1] = s->h; res[2] = p; res[3] = s->J; res[4] = s->jdq;
    if ((st = mg_call(&m->bundle, arg, res, s->miw, s->mw))) return st;
    res[0] = s->Jd;
    if ((st = mg_call(&m->jdot, arg, res, s->miw, s->mw))) return st;
    if (Wq) {
        res[0] = s->C;
        if ((st = mg_call(&m->coriolis, arg, res, s->miw, s->mw))) return st;
    }
    memcpy(s->L, s->M, sizeof(double) * n * n);
    if ((st = mg_chol(n, s->L))) return st;
    for (j = 0; j < n; ++j) {
        double *c = s->Minv + n * j;
        for (i = 0; i < n; ++i) c[i] = i == j;
        mg_chol_solve(n, s->L, c);
    }
    memcpy(s->G, s->Minv, sizeof(double) * n * N);
    /* a0 = -M^-1 (h + D v + K q) */
    for (i = 0; i < n; ++i) s->t1[i] = s->h[i];
    mg_gemv(n, n, 1.0, s->D, v, 1.0, s->t1);
    mg_gemv(n, n, 1.0, m->K, q, 1.0, s->t1);
    mg_gemv(n, n, -1.0, s->Minv, s->t1, 0.0, s->a0);
    /* J_mu = J S_mu and Jd S_mu, in place */
    for (j = N; j < n; ++j)
        for (i = 0; i < no; ++i) { s->J[i + no * j] *= s->mu; s->Jd[i + no * j] *= s->mu; }
    mg_gemm(no, N, n, 1.0, s->J, s->G, 0.0, s->dm);
    if ((st = mg_lu(N, s->dm, s->piv_d))) return st;
    /* u = d^-1 (y - Jd S v - lambda J_mu v - J_mu a0) */
    for (i = 0; i < no; ++i) u[i] = y[i];
    mg_gemv(no, n, -1.0, s->Jd, v, 1.0, u);
    mg_gemv(no, n, -s->lambda, s->J, v, 1.0, u);
    mg_gemv(no, n, -1.0, s->J, s->a0, 1.0, u);
    mg_lu_solve(N, s->dm, s->piv_d, u);
    for (i = 0; i < n; ++i) F[i] = v[i];
    for (i = 0; i < n; ++i) F[n + i] = s->a0[i];
    mg_gemv(n, N, 1.0, s->G, u, 1.0, F + n);
    if (Wq) {
        /* Wq = -P M^-1 K, Wv = -P M^-1 (C + D) - G d^-1 (Jd S + lambda J_mu) */
        mg_gemm(n, n, n, 1.0, s->Minv, m->K, 0.0, s->X1);
        for (i = 0; i < n * n; ++i) s->X2[i] = s->C[i] + s->D[i];
        mg_gemm(n, n, n, 1.0, s->Minv, s->X2, 0.0, s->X3);
        project(s, s->X1);
        project(s, s->X3);
        for (i = 0; i < n * n; ++i) { Wq[i] = -s->X1[i]; Wv[i] = -s->X3[i]; }
        for (i = 0; i < no * n; ++i) s->T[i] = s->Jd[i] + s->lambda * s->J[i];
        for (j = 0; j < n; ++j) mg_lu_solve(N, s->dm, s->piv_d, s->T + no * j);
        mg_gemm(n, n, N, -1.0, s->G, s->T, 1.0, Wv);
        if (!mg_all_finite(Wq, n * n) || !mg_all_finite(Wv, n * n)) return MG_E_DIVERGED;
    }
    if (!mg_all_finite(F, 2 * n) || !mg_all_finite(u, N)) return MG_E_DIVERGED;
    return MG_OK;
}

int mg_damping(const mg_model *m, double d, double zeta, double rigid, double *D,
               double *work, size_t n_work) {
    int n, N, i, j, b, off;
    if (!m || !D || !work) return MG_E_ARG;
    n = m->n_q; N = m->n_joints;
    if (n_work < (size_t)(2 * n * n + n)) return MG_E_WORKSPACE;
    if (!(d >= 0 && zeta >= 0 && rigid >= 0) || !mg_all_finite(&d, 1) ||
        !mg_all_finite(&zeta, 1) || !mg_all_finite(&rigid, 1))
        return MG_E_ARG;
    for (i = 0; i < n * n; ++i) D[i] = 0.0;
    for (i = 0; i < N; ++i) D[i + n * i] = rigid;
    off = N;
    for (b = 0; b < N; ++b) {
        int k = m->arm_modes[b];
        double *A = work, *V = work + k * k, *w = work + 2 * k * k;
        if (k == 0) continue;
        for (j = 0; j < k; ++j)
            for (i = 0; i < k; ++i) A[i + k * j] = m->K[(off + i) + n * (off + j)];
        if (zeta > 0) {
            int r, st = mg_sym_eig(k, A, w, V);
            if (st) return st;
            for (j = 0; j < k; ++j)
                for (i = 0; i < k; ++i) {
                    double acc = 0;
                    for (r = 0; r < k; ++r)
                        acc += V[i + k * r] * sqrt(w[r] > 0 ? w[r] : 0) * V[j + k * r];
                    D[(off + i) + n * (off + j)] = 2 * zeta * acc;
                }
        } else {
            for (j = 0; j < k; ++j)
                for (i = 0; i < k; ++i) D[(off + i) + n * (off + j)] = d * A[i + k * j];
        }
        off += k;
    }
    return MG_OK;
}

int mg_mtip_init(mg_mtip *s, const mg_model *m, const mg_mtip_params *p,
                 const double *theta0, double *rwork, size_t n_real, mg_int *iwork,
                 size_t n_int) {
    mg_mtip t;
    mg_arena a;
    int n, i;
    if (!s || !m || !p || !p->D || !theta0 || !rwork || !iwork) return MG_E_ARG;
    if (m->n_out != m->n_joints || !m->bundle.eval || !m->jdot.eval || !m->coriolis.eval)
        return MG_E_ARG;
    if (m->bundle.sz_arg > 2 || m->bundle.sz_res > 5 || m->jdot.sz_res > 5 ||
        m->coriolis.sz_res > 5)
        return MG_E_ARG;
    if (!mg_all_finite(&p->mu, 1) || !mg_all_finite(&p->lambda, 1) ||
        !mg_all_finite(&p->Ts, 1) || !mg_all_finite(theta0, m->n_joints) ||
        !mg_all_finite(p->D, m->n_q * m->n_q))
        return MG_E_NONFINITE;
    if (!(p->mu > 0 && p->mu <= 1) || !(p->lambda > 0) || !(p->Ts > 0)) return MG_E_ARG;
    a.r = rwork; a.i = iwork; a.cap_r = n_real; a.cap_i = n_int; a.used_r = a.used_i = 0;
    memset(&t, 0, sizeof t);
    layout(&t, m, &a);
    if (!mg_arena_ok(&a)) return MG_E_WORKSPACE;
    t.m = m; n = t.n = m->n_q; t.N = m->n_joints; t.no = m->n_out;
    t.mu = p->mu; t.lambda = p->lambda; t.Ts = p->Ts; t.k = 0;
    memcpy(t.D, p->D, sizeof(double) * n * n);
    for (i = 0; i < 2 * n; ++i) t.z[i] = 0.0;
    memcpy(t.z, theta0, sizeof(double) * t.N);
    *s = t;
    return MG_OK;
}

/* (I - g W) (a, b) = (r1, r2) with W = [[0 I],[Wq Wv]]: reduced to the n x n matrix S */
static void wsolve(mg_mtip *s, double g, const double *r, double *out) {
    int n = s->n, i;
    double *b = out + n;
    for (i = 0; i < n; ++i) b[i] = r[n + i];
    mg_gemv(n, n, g, s->Wq, r, 1.0, b);
    mg_lu_solve(n, s->S, s->piv_S, b);
    for (i = 0; i < n; ++i) out[i] = r[i] + g * b[i];
}

int mg_mtip_step(mg_mtip *s, const double *p_d, const double *pd_d, const double *pdd_d,
                 double *tau, double *theta_d, double *thetad_d, double *p_ff) {
    int n, N, no, i, st;
    double *y, h, g;
    double *sw;
    if (!s || !s->m || !pd_d || !pdd_d || !tau || !theta_d || !thetad_d || !p_ff)
        return MG_E_ARG;
    n = s->n; N = s->N; no = s->no;
    if ((p_d && !mg_all_finite(p_d, no)) || !mg_all_finite(pd_d, no) ||
        !mg_all_finite(pdd_d, no))
        return MG_E_NONFINITE;
    y = s->t2; /* y_k = pdd + lambda pd */
    for (i = 0; i < no; ++i) y[i] = pdd_d[i] + s->lambda * pd_d[i];
    if (s->k == 0) {
        if ((st = rhs(s, s->z, y, s->Fn, s->un, s->pn, s->Wqn, s->Wvn))) return st;
        memcpy(s->zn, s->z, sizeof(double) * 2 * n);
    } else {
        h = s->Ts; g = GAMMA * h;
        for (i = 0; i < n * n; ++i) s->S[i] = -g * s->Wv[i] - g * g * s->Wq[i];
        for (i = 0; i < n; ++i) s->S[i + n * i] += 1.0;
        if ((st = mg_lu(n, s->S, s->piv_S))) return st;
        wsolve(s, g, s->F, s->k1);
        for (i = 0; i < 2 * n; ++i) s->z2[i] = s->z[i] + h * s->k1[i];
        if ((st = rhs(s, s->z2, y, s->F2, s->un, s->pn, NULL, NULL))) return st;
        for (i = 0; i < 2 * n; ++i) s->F2[i] -= 2.0 * s->k1[i];
        wsolve(s, g, s->F2, s->k2);
        for (i = 0; i < 2 * n; ++i) s->zn[i] = s->z[i] + 1.5 * h * s->k1[i] + 0.5 * h * s->k2[i];
        if (!mg_all_finite(s->zn, 2 * n)) return MG_E_DIVERGED;
        if ((st = rhs(s, s->zn, y, s->Fn, s->un, s->pn, s->Wqn, s->Wvn))) return st;
    }
    /* commit */
    sw = s->z; s->z = s->zn; s->zn = sw;
    sw = s->F; s->F = s->Fn; s->Fn = sw;
    sw = s->Wq; s->Wq = s->Wqn; s->Wqn = sw;
    sw = s->Wv; s->Wv = s->Wvn; s->Wvn = sw;
    sw = s->u; s->u = s->un; s->un = sw;
    sw = s->p; s->p = s->pn; s->pn = sw;
    memcpy(s->y_prev, y, sizeof(double) * no);
    s->k += 1;
    memcpy(tau, s->u, sizeof(double) * N);
    memcpy(theta_d, s->z, sizeof(double) * N);
    memcpy(thetad_d, s->z + n, sizeof(double) * N);
    memcpy(p_ff, s->p, sizeof(double) * no);
    return MG_OK;
}

void mg_mtip_state(const mg_mtip *s, double *q, double *v) {
    if (!s || !s->z) return;
    if (q) memcpy(q, s->z, sizeof(double) * s->n);
    if (v) memcpy(v, s->z + s->n, sizeof(double) * s->n);
}
