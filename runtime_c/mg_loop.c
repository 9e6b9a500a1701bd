/* mg_loop.c - see mg_loop.h and docs/runtime.md */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_loop.h"

static void layout(mg_loop *s, const mg_model *m, mg_arena *a) {
    size_t n = (size_t)m->n_q, N = (size_t)m->n_joints, no = (size_t)m->n_out;
    s->Kp = mg_take(a, N); s->Kd = mg_take(a, N); s->z = mg_take(a, 2 * n);
    s->th_prev = mg_take(a, N); s->zt = mg_take(a, 2 * n); s->k1 = mg_take(a, 2 * n);
    s->k2 = mg_take(a, 2 * n); s->k3 = mg_take(a, 2 * n); s->k4 = mg_take(a, 2 * n);
    s->zs = mg_take(a, 2 * n); s->M = mg_take(a, n * n); s->h = mg_take(a, n);
    s->tau = mg_take(a, N); s->mw = mg_take(a, (size_t)m->sz_w + 1);
    s->pw = mg_take(a, 3 * n * n + n); s->Jw = mg_take(a, no * n + no + no);
    s->miw = mg_take_int(a, (size_t)m->sz_iw + 1);
}

mg_worksize mg_loop_work_size(const mg_model *m) {
    mg_loop s;
    mg_arena a = {0, 0, 0, 0, 0, 0};
    mg_worksize ws = {0, 0};
    if (!m) return ws;
    layout(&s, m, &a);
    ws.n_real = a.used_r; ws.n_int = a.used_i;
    return ws;
}

/* dz/dt of the plant with torque s->tau */
static int plant_rhs(mg_loop *s, const double *z, double *f) {
    const mg_model *m = s->m;
    int n = s->n, N = s->N, i, st;
    const double *q = z, *v = z + n;
    const double *arg[2];
    double *res[5];
    arg[0] = q; arg[1] = v;
    res[0] = s->M; res[1] = s->h; res[2] = s->Jw; res[3] = s->Jw + s->m->n_out;
    res[4] = s->Jw + s->m->n_out * (n + 1);
    if ((st = mg_call(&m->bundle, arg, res, s->miw, s->mw))) return st;
    if ((st = mg_chol(n, s->M))) return st;
    for (i = 0; i < n; ++i) f[n + i] = -s->h[i];
    mg_gemv(n, n, -1.0, m->D, v, 1.0, f + n);
    mg_gemv(n, n, -1.0, m->K, q, 1.0, f + n);
    for (i = 0; i < N; ++i) f[n + i] += s->tau[i];
    mg_chol_solve(n, s->M, f + n);
    for (i = 0; i < n; ++i) f[i] = v[i];
    return MG_OK;
}

/* largest eigenvalue of L^-1 X L^-T for symmetric X, M(q0) = L L^T already in L */
static int top_eig(mg_loop *s, const double *L, const double *X, double *top) {
    int n = s->n, i, j, r, st;
    double *A = s->pw + n * n, *V = s->pw + 2 * n * n, *w = s->pw + 3 * n * n;
    for (j = 0; j < n; ++j) { /* A = L^-1 X, column by column (forward substitution) */
        double *c = A + n * j;
        for (i = 0; i < n; ++i) c[i] = X[i + n * j];
        for (i = 0; i < n; ++i) {
            for (r = 0; r < i; ++r) c[i] -= L[i + n * r] * c[r];
            c[i] /= L[i + n * i];
        }
    }
    for (i = 0; i < n; ++i) { /* A <- A L^-T, row by row (V as the row buffer) */
        for (j = 0; j < n; ++j) V[j] = A[i + n * j];
        for (j = 0; j < n; ++j) {
            for (r = 0; r < j; ++r) V[j] -= L[j + n * r] * V[r];
            V[j] /= L[j + n * j];
        }
        for (j = 0; j < n; ++j) A[i + n * j] = V[j];
    }
    for (j = 0; j < n; ++j) /* symmetrise against roundoff */
        for (i = j + 1; i < n; ++i) A[i + n * j] = A[j + n * i] = 0.5 * (A[i + n * j] + A[j + n * i]);
    if ((st = mg_sym_eig(n, A, w, V))) return st;
    *top = w[n - 1] > 0 ? w[n - 1] : 0;
    return MG_OK;
}

/* A bound on the plant's spectral radius at q0: omega_max + delta_max, with omega_max^2 and
 * delta_max the largest eigenvalues of M^-1 K and M^-1 D (|s| <= a + sqrt(b) for every
 * root of s^2 + a s + b = 0 with 0 <= a <= delta_max, 0 <= b <= omega_max^2). */
static int rate_bound(mg_loop *s, double *rho) {
    const mg_model *m = s->m;
    double *L = s->pw, k2, dmax;
    const double *arg[1];
    double *res[1];
    int st;
    arg[0] = s->z; res[0] = L;
    if ((st = mg_call(&m->mass, arg, res, s->miw, s->mw))) return st;
    if ((st = mg_chol(s->n, L))) return st;
    if ((st = top_eig(s, L, m->K, &k2))) return st;
    if ((st = top_eig(s, L, m->D, &dmax))) return st;
    s->omega_max = sqrt(k2);
    *rho = s->omega_max + dmax;
    return MG_OK;
}

int mg_loop_init(mg_loop *s, const mg_model *m, const mg_loop_params *p, const double *theta0,
                 double *rwork, size_t n_real, mg_int *iwork, size_t n_int) {
    mg_loop t;
    mg_arena a;
    int i, st;
    double ns, rho;
    if (!s || !m || !p || !p->Kp || !p->Kd || !theta0 || !rwork || !iwork) return MG_E_ARG;
    if (!m->bundle.eval || !m->mass.eval || !m->fk.eval || m->bundle.sz_res > 5) return MG_E_ARG;
    if (!mg_all_finite(p->Kp, m->n_joints) || !mg_all_finite(p->Kd, m->n_joints) ||
        !mg_all_finite(&p->Ts, 1) || !mg_all_finite(&p->tau_max, 1) ||
        !mg_all_finite(&p->quantum, 1) || !mg_all_finite(theta0, m->n_joints))
        return MG_E_NONFINITE;
    if (!(p->Ts > 0) || p->tau_max < 0 || p->quantum < 0) return MG_E_ARG;
    a.r = rwork; a.i = iwork; a.cap_r = n_real; a.cap_i = n_int; a.used_r = a.used_i = 0;
    memset(&t, 0, sizeof t);
    layout(&t, m, &a);
    if (!mg_arena_ok(&a)) return MG_E_WORKSPACE;
    t.m = m; t.n = m->n_q; t.N = m->n_joints; t.Ts = p->Ts; t.tau_max = p->tau_max;
    t.quantum = p->quantum; t.k = 0;
    memcpy(t.Kp, p->Kp, sizeof(double) * t.N);
    memcpy(t.Kd, p->Kd, sizeof(double) * t.N);
    for (i = 0; i < 2 * t.n; ++i) t.z[i] = 0.0;
    memcpy(t.z, theta0, sizeof(double) * t.N);
    if ((st = rate_bound(&t, &rho))) return st;
    ns = ceil(t.Ts * rho / 0.5);
    if (!(ns < 1e6)) return MG_E_ARG;
    t.nsub = ns < 1 ? 1 : (int)ns;
    *s = t;
    return MG_OK;
}

static double quantise(double x, double qn) {
    return qn > 0 ? qn * floor(x / qn + 0.5) : x;
}

int mg_loop_step(mg_loop *s, const double *tau_ff, const double *theta_d,
                 const double *thetad_d, double *tau, double *p_tip, double *q) {
    const mg_model *m;
    int n, N, i, j, st;
    double hs;
    const double *arg[1];
    double *res[1];
    if (!s || !s->m || !tau_ff || !theta_d || !thetad_d || !tau) return MG_E_ARG;
    m = s->m; n = s->n; N = s->N;
    if (!mg_all_finite(tau_ff, N) || !mg_all_finite(theta_d, N) ||
        !mg_all_finite(thetad_d, N))
        return MG_E_NONFINITE;
    for (i = 0; i < N; ++i) {
        double thm = quantise(s->z[i], s->quantum), thdm, t;
        if (s->quantum > 0)
            thdm = s->k == 0 ? 0.0 : (thm - s->th_prev[i]) / s->Ts;
        else
            thdm = s->z[n + i];
        t = tau_ff[i] + s->Kp[i] * (theta_d[i] - thm) + s->Kd[i] * (thetad_d[i] - thdm);
        if (s->tau_max > 0) t = t > s->tau_max ? s->tau_max : (t < -s->tau_max ? -s->tau_max : t);
        s->tau[i] = t;
    }
    if (p_tip) { /* pw is free after init */
        arg[0] = s->z; res[0] = s->pw;
        if ((st = mg_call(&m->fk, arg, res, s->miw, s->mw))) return st;
        if (!mg_all_finite(s->pw, m->n_out)) return MG_E_DIVERGED;
    }
    /* RK4 sub-steps into zs; the state is committed only if every stage succeeded */
    hs = s->Ts / s->nsub;
    memcpy(s->zs, s->z, sizeof(double) * 2 * n);
    for (j = 0; j < s->nsub; ++j) {
        if ((st = plant_rhs(s, s->zs, s->k1))) return st;
        for (i = 0; i < 2 * n; ++i) s->zt[i] = s->zs[i] + 0.5 * hs * s->k1[i];
        if ((st = plant_rhs(s, s->zt, s->k2))) return st;
        for (i = 0; i < 2 * n; ++i) s->zt[i] = s->zs[i] + 0.5 * hs * s->k2[i];
        if ((st = plant_rhs(s, s->zt, s->k3))) return st;
        for (i = 0; i < 2 * n; ++i) s->zt[i] = s->zs[i] + hs * s->k3[i];
        if ((st = plant_rhs(s, s->zt, s->k4))) return st;
        for (i = 0; i < 2 * n; ++i)
            s->zs[i] += hs / 6.0 * (s->k1[i] + 2.0 * s->k2[i] + 2.0 * s->k3[i] + s->k4[i]);
    }
    if (!mg_all_finite(s->zs, 2 * n)) return MG_E_DIVERGED;
    if (p_tip) memcpy(p_tip, s->pw, sizeof(double) * m->n_out);
    if (q) memcpy(q, s->z, sizeof(double) * n);
    for (i = 0; i < N; ++i) s->th_prev[i] = quantise(s->z[i], s->quantum);
    memcpy(tau, s->tau, sizeof(double) * N);
    memcpy(s->z, s->zs, sizeof(double) * 2 * n);
    s->k += 1;
    return MG_OK;
}
