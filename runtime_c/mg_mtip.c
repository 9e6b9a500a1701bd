/* mg_mtip.c - modified-tip inverse, full model. The algorithm is docs/runtime.md. */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_mtip.h"
#include "mg_equil.h"
#include "mg_sdre.h"
#include "mg_svd.h"

#define GAMMA MG_R(1.7071067811865475) /* 1 + 1/sqrt(2) */
/* redundant robots: the null-space term is critically damped at omega_n = this * lambda
   (docs/runtime.md; modelgen.planar.kinematics.null_space_gains says the same) */
#define NULL_SPACE_RATIO MG_R(0.1)

static void layout(mg_mtip *s, const mg_model *m, mg_arena *a) {
    size_t n = (size_t)m->n_q, N = (size_t)m->n_joints, no = (size_t)m->n_out;
    size_t ne = (size_t)m->n_elastic;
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
    s->qf = mg_take(a, n); s->vf = mg_take(a, n); s->Mr = mg_take(a, N * N);
    s->Cr = mg_take(a, N * N);
    {   /* the modes' scratch at init (3 n^2 + n), the gravity terms' at run time */
        size_t ev = 3 * n * n + n, gv = n * n + 5 * n + N + ne * N;
        s->ev = mg_take(a, ev > gv ? ev : gv);
        s->gK = s->ev; s->gr = s->gK + n * n; s->gb = s->gr + n; s->gq = s->gb + n;
        s->gz = s->gq + n; s->gm = s->gz + n; s->gt = s->gm + n; s->gQ = s->gt + N;
    }
    s->Phi = mg_take(a, N * ne); s->Qe = mg_take(a, ne * ne); s->Om2 = mg_take(a, ne);
    s->B = mg_take(a, n * N); s->Km = mg_take(a, n * n);
    {   /* inner-outer */
        size_t nx = n + ne;
        s->Ax = mg_take(a, nx * nx); s->bx = mg_take(a, nx * N); s->Cx = mg_take(a, N * nx);
        s->dinv = mg_take(a, N * N); s->Atl = mg_take(a, nx * nx); s->Alu = mg_take(a, nx * nx);
        s->Bt = mg_take(a, nx * N); s->P = mg_take(a, nx * nx); s->Pn = mg_take(a, nx * nx);
        s->xv = mg_take(a, nx); s->xb = mg_take(a, nx); s->px = mg_take(a, nx);
        s->cw = mg_take(a, mg_care0_work_size((int)nx, (int)N));
        s->sw = mg_take(a, 3 * N * N + N); s->piv_x = mg_take_int(a, nx);
    }
    s->piv_d = mg_take_int(a, N); s->piv_S = mg_take_int(a, n);
    s->miw = mg_take_int(a, (size_t)m->sz_iw + 1);
    if (no < N) { /* redundant: only then (a square robot's workspace is as before) */
        s->th_ref = mg_take(a, N); s->Tm = mg_take(a, N * n); s->Gt = mg_take(a, N * N);
        s->Gi = mg_take(a, N * N); s->Jh = mg_take(a, no * N); s->Aa = mg_take(a, no * no);
        s->Y = mg_take(a, no * N); s->R = mg_take(a, N * no); s->Np = mg_take(a, N * N);
        s->U = mg_take(a, N * n); s->V1 = mg_take(a, N * n); s->ss = mg_take(a, N);
    }
    /* at init only: the static equilibrium the full model starts in (mg_equil.h) and its
       torques; last, so that init finds it at the end of the used workspace */
    mg_take(a, mg_equilibrium_work_size(m).n_real + N);
    mg_take_int(a, mg_equilibrium_work_size(m).n_int);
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
static void project(mg_mtip *s, mg_real *X) {
    int n = s->n, N = s->N, no = s->no, j;
    mg_gemm(no, n, n, MG_R(1.0), s->J, X, MG_R(0.0), s->T);
    for (j = 0; j < n; ++j) mg_lu_solve(N, s->dm, s->piv_d, s->T + no * j);
    mg_gemm(n, n, N, -MG_R(1.0), s->G, s->T, MG_R(1.0), X);
}

/* Gravity in the inverse's coordinates (docs/theory.md section 4.4): g = h(q, 0) of the
 * full model, the bias at rest; modal: g_m(eta) = E^T g(E eta), the full model's gravity
 * force at q = E eta projected on the modes. Into out (n; not s->gb, s->gq). */
static int grav_force(mg_mtip *s, const mg_real *q, mg_real *out) {
    const mg_model *m = s->m;
    int n = s->n, N = s->N, ne = s->ne, i, j, st;
    const mg_real *arg[2];
    mg_real *res[1];
    if (!s->modal) {
        arg[0] = q; arg[1] = s->gz; res[0] = out;
        if ((st = mg_call(&m->bias, arg, res, s->miw, s->mw))) return st;
        return mg_all_finite(out, n) ? MG_OK : MG_E_DIVERGED;
    }
    for (i = 0; i < N; ++i) s->gq[i] = q[i];
    mg_gemv(N, ne, MG_R(1.0), s->Phi, q + N, MG_R(1.0), s->gq);
    mg_gemv(ne, ne, MG_R(1.0), s->Qe, q + N, MG_R(0.0), s->gq + N);
    arg[0] = s->gq; arg[1] = s->gz; res[0] = s->gb;
    if ((st = mg_call(&m->bias, arg, res, s->miw, s->mw))) return st;
    for (i = 0; i < N; ++i) out[i] = s->gb[i];              /* E^T = [I 0; Phi^T Qe^T] */
    for (j = 0; j < ne; ++j) {
        mg_real acc = 0;
        for (i = 0; i < N; ++i) acc += s->Phi[i + N * j] * s->gb[i];
        for (i = 0; i < ne; ++i) acc += s->Qe[i + ne * j] * s->gb[N + i];
        out[N + j] = acc;
    }
    return mg_all_finite(out, n) ? MG_OK : MG_E_DIVERGED;
}

/* The tangent stiffness s->gK = K + dg/dq at q (central differences of grav_force, step
 * eps^(1/3) max(|q_j|, scale): 1 rad for the joints, s->qe_scale for the elastic
 * coordinates) and the residual s->gr = K q + g(q). */
static int grav_tangent(mg_mtip *s, const mg_real *q) {
    int n = s->n, N = s->N, i, j, st;
    const mg_real *K = s->modal ? s->Km : s->m->K;
    mg_real *x = s->t1;    /* free while the inverse's terms are assembled */
    if ((st = grav_force(s, q, s->gr))) return st;
    mg_gemv(n, n, MG_R(1.0), K, q, MG_R(1.0), s->gr);
    memcpy(x, q, sizeof(mg_real) * n);
    for (j = 0; j < n; ++j) {
        mg_real xj = x[j], d, *c = s->gK + n * j;
        d = MG_R(6.0554544523933395e-06) *                 /* eps^(1/3) */
            mg_fmax(mg_fabs(xj), j < N ? MG_R(1.0) : s->qe_scale);
        x[j] = xj + d;
        d = x[j] - xj;
        st = grav_force(s, x, c);
        x[j] = xj - d;
        if (!st) st = grav_force(s, x, s->gm);
        x[j] = xj;
        if (st) return st;
        for (i = 0; i < n; ++i) c[i] = K[i + n * j] + (c[i] - s->gm[i]) / (MG_R(2.0) * d);
    }
    return MG_OK;
}

/* At init: does the model have gravity (its bias at rest nonzero at theta0 or at a second,
 * generic configuration; a model without gravity gives exact zeros), and the deflection
 * scale |g_e| / max K_ee of its finite differences. The full model's bias is used. */
static int grav_probe(mg_mtip *t, const mg_real *theta0) {
    const mg_model *m = t->m;
    int n = t->n, N = t->N, i, k, st;
    mg_real gmax = 0, kmax = 0;
    const mg_real *arg[2];
    mg_real *res[1];
    t->grav = 0; t->qe_scale = MG_R(1.0);
    for (i = 0; i < n; ++i) t->gz[i] = MG_R(0.0);
    if (!m->bias.eval) return MG_OK;
    for (k = 0; k < 2; ++k) {
        for (i = 0; i < n; ++i)
            t->gq[i] = i < N ? theta0[i] + (mg_real)k * MG_R(0.37) * (mg_real)(i + 1)
                             : (mg_real)k * MG_R(1e-3);
        arg[0] = t->gq; arg[1] = t->gz; res[0] = t->gb;
        if ((st = mg_call(&m->bias, arg, res, t->miw, t->mw))) return st;
        if (!mg_all_finite(t->gb, n)) return MG_E_MODEL;
        for (i = 0; i < n; ++i) {
            if (t->gb[i] != MG_R(0.0)) t->grav = 1;
            if (i >= N && mg_fabs(t->gb[i]) > gmax) gmax = mg_fabs(t->gb[i]);
        }
    }
    for (i = N; i < n; ++i) if (m->K[i + n * i] > kmax) kmax = m->K[i + n * i];
    if (gmax > 0 && kmax > 0) t->qe_scale = gmax / kmax;
    return MG_OK;
}

/* The model terms at z, in the coordinates of the inverse: M, h = C v (without damping),
 * C (when want_C), J_mu and Jdot_mu (in s->J, s->Jd), the tip p. The damping s->D, the
 * stiffness (model K or s->Km) and the input matrix s->B are constant.
 * Full model: q itself, J_mu = J S_mu. Modal model (docs/theory.md section 3.5): q = eta = (eta_r, eta_e),
 * M = diag(M_rr(eta_r), I), C = diag(C_rr, 0), J_mu = [J_r, J_r Phi + mu J_e Q_e]. */
static int terms(mg_mtip *s, const mg_real *z, mg_real *p, int want_C) {
    const mg_model *m = s->m;
    int n = s->n, N = s->N, no = s->no, ne = s->ne, i, j, st;
    const mg_real *q = z, *v = z + n;
    const mg_real *arg[2];
    mg_real *res[5];
    if (!s->modal) {
        arg[0] = q; arg[1] = v;
        res[0] = s->M; res[1] = s->h; res[2] = p; res[3] = s->J; res[4] = s->jdq;
        if ((st = mg_call(&m->bundle, arg, res, s->miw, s->mw))) return st;
        res[0] = s->Jd;
        if ((st = mg_call(&m->jdot, arg, res, s->miw, s->mw))) return st;
        if (want_C) {
            res[0] = s->C;
            if ((st = mg_call(&m->coriolis, arg, res, s->miw, s->mw))) return st;
        }
        for (j = N; j < n; ++j)
            for (i = 0; i < no; ++i) { s->J[i + no * j] *= s->mu; s->Jd[i + no * j] *= s->mu; }
        return mg_all_finite(p, no) ? MG_OK : MG_E_DIVERGED; /* p_ff is an output too */
    }
    /* modal: rigid terms at eta_r, J and Jdot of the full model at (eta_r, 0) */
    for (i = 0; i < n; ++i) { s->qf[i] = i < N ? q[i] : MG_R(0.0); s->vf[i] = i < N ? v[i] : MG_R(0.0); }
    arg[0] = q; arg[1] = v;
    res[0] = s->Mr;
    if ((st = mg_call(&m->rigid_mass, arg, res, s->miw, s->mw))) return st;
    res[0] = s->Cr;
    if ((st = mg_call(&m->rigid_coriolis, arg, res, s->miw, s->mw))) return st;
    arg[0] = s->qf; arg[1] = s->vf;
    res[0] = s->T;   /* full J at (eta_r, 0) */
    if ((st = mg_call(&m->jac, arg, res, s->miw, s->mw))) return st;
    res[0] = s->X2;  /* full Jdot there, no x n */
    if ((st = mg_call(&m->jdot, arg, res, s->miw, s->mw))) return st;
    for (i = 0; i < n * n; ++i) { s->M[i] = MG_R(0.0); s->C[i] = MG_R(0.0); }
    for (j = 0; j < N; ++j)
        for (i = 0; i < N; ++i) { s->M[i + n * j] = s->Mr[i + N * j]; s->C[i + n * j] = s->Cr[i + N * j]; }
    for (i = N; i < n; ++i) s->M[i + n * i] = MG_R(1.0);
    mg_gemv(N, N, MG_R(1.0), s->Cr, v, MG_R(0.0), s->h);
    for (i = N; i < n; ++i) s->h[i] = MG_R(0.0);
    if (s->grav) {   /* h = C v + g_m(eta) */
        if ((st = grav_force(s, q, s->gm))) return st;
        for (i = 0; i < n; ++i) s->h[i] += s->gm[i];
    }
    /* J_mu = [J_r, J_r Phi + mu J_e Qe], Jdot_mu likewise */
    memcpy(s->J, s->T, sizeof(mg_real) * no * N);
    memcpy(s->Jd, s->X2, sizeof(mg_real) * no * N);
    if (ne) {
        mg_gemm(no, ne, N, MG_R(1.0), s->T, s->Phi, MG_R(0.0), s->J + no * N);
        mg_gemm(no, ne, ne, s->mu, s->T + no * N, s->Qe, MG_R(1.0), s->J + no * N);
        mg_gemm(no, ne, N, MG_R(1.0), s->X2, s->Phi, MG_R(0.0), s->Jd + no * N);
        mg_gemm(no, ne, ne, s->mu, s->X2 + no * N, s->Qe, MG_R(1.0), s->Jd + no * N);
    }
    /* the tip of the full model at q = E eta = (eta_r + Phi eta_e, Qe eta_e) */
    for (i = 0; i < N; ++i) s->qf[i] = q[i];
    mg_gemv(N, ne, MG_R(1.0), s->Phi, q + N, MG_R(1.0), s->qf);
    mg_gemv(ne, ne, MG_R(1.0), s->Qe, q + N, MG_R(0.0), s->qf + N);
    arg[0] = s->qf; res[0] = p;
    if ((st = mg_call(&m->fk, arg, res, s->miw, s->mw))) return st;
    return mg_all_finite(p, no) ? MG_OK : MG_E_DIVERGED;
}

/* M^-1 (s->Minv, via Cholesky: MG_E_SINGULAR if M is not positive definite) and
 * G = M^-1 B, from s->M as left by terms() */
static int invert_mass(mg_mtip *s) {
    int n = s->n, i, j, st;
    memcpy(s->L, s->M, sizeof(mg_real) * n * n);
    if ((st = mg_chol(n, s->L))) return st;
    for (j = 0; j < n; ++j) {
        mg_real *c = s->Minv + n * j;
        for (i = 0; i < n; ++i) c[i] = i == j;
        mg_chol_solve(n, s->L, c);
    }
    mg_gemm(n, s->N, n, MG_R(1.0), s->Minv, s->B, MG_R(0.0), s->G);
    return MG_OK;
}

/* Redundant robots (docs/runtime.md "Redundant robots"), after invert_mass: with
 * d = J_mu G (no x N, in s->dm) and G_theta = T G (the joint-acceleration response to
 * u, SPD), J^ = d G_theta^-1 maps joint accelerations to output accelerations.
 * Sets R = G_theta^-1 J^T (J^ J^T)^-1 (N x no) and Np = G_theta^-1 (I - J^+ J^) (N x N),
 * so that u = R r + Np s gives d u = r with the joint accelerations nearest s + T a0.
 * MG_E_SINGULAR when G_theta is not positive definite or J^ J^T is (numerically)
 * singular: a Cholesky pivot^2 below 1e-14 of the largest diagonal entry, i.e. a
 * condition number of J^ above about 1e7. */
static int resolve(mg_mtip *s) {
    int n = s->n, N = s->N, no = s->no, i, j, k, st;
    mg_real dmax = 0;
    mg_gemm(no, N, n, MG_R(1.0), s->J, s->G, MG_R(0.0), s->dm);
    mg_gemm(N, N, n, MG_R(1.0), s->Tm, s->G, MG_R(0.0), s->Gt);
    if ((st = mg_chol(N, s->Gt))) return st;
    for (j = 0; j < N; ++j) {
        mg_real *c = s->Gi + N * j;
        for (i = 0; i < N; ++i) c[i] = i == j;
        mg_chol_solve(N, s->Gt, c);
    }
    mg_gemm(no, N, N, MG_R(1.0), s->dm, s->Gi, MG_R(0.0), s->Jh);
    for (j = 0; j < no; ++j)
        for (i = 0; i < no; ++i) {
            mg_real acc = 0;
            for (k = 0; k < N; ++k) acc += s->Jh[i + no * k] * s->Jh[j + no * k];
            s->Aa[i + no * j] = acc;
        }
    for (i = 0; i < no; ++i) if (s->Aa[i * (no + 1)] > dmax) dmax = s->Aa[i * (no + 1)];
    if ((st = mg_chol(no, s->Aa))) return st;
    for (i = 0; i < no; ++i) {
        mg_real l = s->Aa[i * (no + 1)];
        if (!(l * l >= MG_RDF(1e-14, 1e-6) * dmax)) return MG_E_SINGULAR;
    }
    memcpy(s->Y, s->Jh, sizeof(mg_real) * no * N);        /* Y = (J^ J^T)^-1 J^ */
    for (j = 0; j < N; ++j) mg_chol_solve(no, s->Aa, s->Y + no * j);
    for (k = 0; k < no; ++k)                             /* R = G_theta^-1 Y^T */
        for (i = 0; i < N; ++i) {
            mg_real acc = 0;
            for (j = 0; j < N; ++j) acc += s->Gi[i + N * j] * s->Y[k + no * j];
            s->R[i + N * k] = acc;
        }
    memcpy(s->Np, s->Gi, sizeof(mg_real) * N * N);        /* Np = G_theta^-1 - R J^ */
    mg_gemm(N, N, no, -MG_R(1.0), s->R, s->Jh, MG_R(1.0), s->Np);
    return MG_OK;
}

/* rhs_mtip for a redundant robot, from the terms, M^-1, G and a0 at z:
 *   r = y - Jdot_mu v - lambda J_mu v - J_mu a0,   s = z_ns - T a0,
 *   z_ns = -kd T v - kp (T q - th_ref),   u = R r + Np s,   qdd = a0 + G u;
 *   Wq = -P M^-1 K - kp G Np T,
 *   Wv = -P M^-1 (C + D) - G R (Jdot_mu + lambda J_mu) - kd G Np T,
 * with P X = X - G U X, U = R J_mu + Np T (P = I - G d^-1 J_mu of the square case). */
static int rhs_red(mg_mtip *s, const mg_real *z, const mg_real *y, mg_real *F, mg_real *u,
                   mg_real *Wq, mg_real *Wv) {
    int n = s->n, N = s->N, no = s->no, i, st;
    const mg_real *q = z, *v = z + n;
    const mg_real *K = s->modal ? s->Km : s->m->K;
    mg_real *r = s->jdq;  /* no entries, free after terms() */
    if ((st = resolve(s))) return st;
    for (i = 0; i < no; ++i) r[i] = y[i];
    mg_gemv(no, n, -MG_R(1.0), s->Jd, v, MG_R(1.0), r);
    mg_gemv(no, n, -s->lambda, s->J, v, MG_R(1.0), r);
    mg_gemv(no, n, -MG_R(1.0), s->J, s->a0, MG_R(1.0), r);
    for (i = 0; i < N; ++i) s->ss[i] = s->kp_ns * s->th_ref[i];
    mg_gemv(N, n, -s->kd_ns, s->Tm, v, MG_R(1.0), s->ss);
    mg_gemv(N, n, -s->kp_ns, s->Tm, q, MG_R(1.0), s->ss);
    mg_gemv(N, n, -MG_R(1.0), s->Tm, s->a0, MG_R(1.0), s->ss);
    mg_gemv(N, no, MG_R(1.0), s->R, r, MG_R(0.0), u);
    mg_gemv(N, N, MG_R(1.0), s->Np, s->ss, MG_R(1.0), u);
    for (i = 0; i < n; ++i) F[i] = v[i];
    for (i = 0; i < n; ++i) F[n + i] = s->a0[i];
    mg_gemv(n, N, MG_R(1.0), s->G, u, MG_R(1.0), F + n);
    if (Wq) {
        mg_gemm(n, n, n, MG_R(1.0), s->Minv, K, MG_R(0.0), s->X1);
        for (i = 0; i < n * n; ++i) s->X2[i] = s->C[i] + s->D[i];
        mg_gemm(n, n, n, MG_R(1.0), s->Minv, s->X2, MG_R(0.0), s->X3);
        mg_gemm(N, n, no, MG_R(1.0), s->R, s->J, MG_R(0.0), s->U);
        mg_gemm(N, n, N, MG_R(1.0), s->Np, s->Tm, MG_R(1.0), s->U);
        mg_gemm(N, n, n, MG_R(1.0), s->U, s->X1, MG_R(0.0), s->V1);
        mg_gemm(n, n, N, -MG_R(1.0), s->G, s->V1, MG_R(1.0), s->X1);     /* P M^-1 K */
        mg_gemm(N, n, n, MG_R(1.0), s->U, s->X3, MG_R(0.0), s->V1);
        mg_gemm(n, n, N, -MG_R(1.0), s->G, s->V1, MG_R(1.0), s->X3);     /* P M^-1 (C + D) */
        mg_gemm(N, n, N, MG_R(1.0), s->Np, s->Tm, MG_R(0.0), s->V1);
        mg_gemm(n, n, N, MG_R(1.0), s->G, s->V1, MG_R(0.0), s->X2);      /* G Np T */
        for (i = 0; i < n * n; ++i) {
            Wq[i] = -s->X1[i] - s->kp_ns * s->X2[i];
            Wv[i] = -s->X3[i] - s->kd_ns * s->X2[i];
        }
        for (i = 0; i < no * n; ++i) s->T[i] = s->Jd[i] + s->lambda * s->J[i];
        mg_gemm(N, n, no, MG_R(1.0), s->R, s->T, MG_R(0.0), s->V1);
        mg_gemm(n, n, N, -MG_R(1.0), s->G, s->V1, MG_R(1.0), Wv);
        if (!mg_all_finite(Wq, n * n) || !mg_all_finite(Wv, n * n)) return MG_E_DIVERGED;
    }
    if (!mg_all_finite(F, 2 * n) || !mg_all_finite(u, N)) return MG_E_DIVERGED;
    return MG_OK;
}

/* F(z, y), the output u and tip p; W (Wq, Wv) too when Wq != NULL. */
static int rhs_mtip(mg_mtip *s, const mg_real *z, const mg_real *y, mg_real *F, mg_real *u,
               mg_real *p, mg_real *Wq, mg_real *Wv) {
    int n = s->n, N = s->N, no = s->no, i, j, st;
    const mg_real *q = z, *v = z + n;
    const mg_real *K = s->modal ? s->Km : s->m->K;
    if ((st = terms(s, z, p, Wq != NULL))) return st;
    if ((st = invert_mass(s))) return st;
    /* a0 = -M^-1 (h + D v + K q) */
    for (i = 0; i < n; ++i) s->t1[i] = s->h[i];
    mg_gemv(n, n, MG_R(1.0), s->D, v, MG_R(1.0), s->t1);
    mg_gemv(n, n, MG_R(1.0), K, q, MG_R(1.0), s->t1);
    mg_gemv(n, n, -MG_R(1.0), s->Minv, s->t1, MG_R(0.0), s->a0);
    if (s->red) return rhs_red(s, z, y, F, u, Wq, Wv);
    mg_gemm(no, N, n, MG_R(1.0), s->J, s->G, MG_R(0.0), s->dm);
    if ((st = mg_lu(N, s->dm, s->piv_d))) return st;
    /* u = d^-1 (y - Jd S v - lambda J_mu v - J_mu a0) */
    for (i = 0; i < no; ++i) u[i] = y[i];
    mg_gemv(no, n, -MG_R(1.0), s->Jd, v, MG_R(1.0), u);
    mg_gemv(no, n, -s->lambda, s->J, v, MG_R(1.0), u);
    mg_gemv(no, n, -MG_R(1.0), s->J, s->a0, MG_R(1.0), u);
    mg_lu_solve(N, s->dm, s->piv_d, u);
    for (i = 0; i < n; ++i) F[i] = v[i];
    for (i = 0; i < n; ++i) F[n + i] = s->a0[i];
    mg_gemv(n, N, MG_R(1.0), s->G, u, MG_R(1.0), F + n);
    if (Wq) {
        /* Wq = -P M^-1 K, Wv = -P M^-1 (C + D) - G d^-1 (Jd S + lambda J_mu) */
        mg_gemm(n, n, n, MG_R(1.0), s->Minv, K, MG_R(0.0), s->X1);
        for (i = 0; i < n * n; ++i) s->X2[i] = s->C[i] + s->D[i];
        mg_gemm(n, n, n, MG_R(1.0), s->Minv, s->X2, MG_R(0.0), s->X3);
        project(s, s->X1);
        project(s, s->X3);
        for (i = 0; i < n * n; ++i) { Wq[i] = -s->X1[i]; Wv[i] = -s->X3[i]; }
        for (i = 0; i < no * n; ++i) s->T[i] = s->Jd[i] + s->lambda * s->J[i];
        for (j = 0; j < n; ++j) mg_lu_solve(N, s->dm, s->piv_d, s->T + no * j);
        mg_gemm(n, n, N, -MG_R(1.0), s->G, s->T, MG_R(1.0), Wv);
        if (!mg_all_finite(Wq, n * n) || !mg_all_finite(Wv, n * n)) return MG_E_DIVERGED;
    }
    if (!mg_all_finite(F, 2 * n) || !mg_all_finite(u, N)) return MG_E_DIVERGED;
    return MG_OK;
}

/* 2^-e for x = f 2^e, f in [0.5, 1); 1 for x zero, tiny (2^-e would overflow for a
 * subnormal x), huge or not finite: such a row or column is left unscaled */
static mg_real pow2_inv(mg_real x) {
    int e = 0;
    if (x >= MG_RDF(1e-300, 1e-30) && x <= MG_RDF(1e300, 1e30)) (void)mg_frexp(x, &e);
    return mg_ldexp(MG_R(1.0), -e);
}

/* LU of W_r A W_c, A's columns and then rows scaled by powers of two to a largest
 * |entry| in [0.5, 1) (w[0..n): the column scales, w[n..2n): the row scales). The rows
 * and the unknowns of these matrices carry different units (accelerations and
 * velocities, v and q_e; torques and deflections, tau_0 and x_e), and mg_lu's pivot test,
 * relative to max |A|, then tests the units rather than the conditioning: on a very
 * stiff arm (EI = 1e9: M^-1 K_ee and M^-1 D_ee ~1e13..1e15 against the 1 of
 * dq_e/dt = v_e; K_t,:e ~1e11 against B's 1) it called the matrix singular at sample 0.
 * Equilibrated, the test compares like with like; powers of two are exact. */
static int lu_scaled(int n, mg_real *A, mg_int *piv, mg_real *w) {
    int i, j;
    for (j = 0; j < n; ++j) {
        mg_real cmax = MG_R(0.0), *c = A + n * j;
        for (i = 0; i < n; ++i) if (mg_fabs(c[i]) > cmax) cmax = mg_fabs(c[i]);
        w[j] = pow2_inv(cmax);
        for (i = 0; i < n; ++i) c[i] *= w[j];
    }
    for (i = 0; i < n; ++i) {
        mg_real rmax = MG_R(0.0);
        for (j = 0; j < n; ++j) if (mg_fabs(A[i + n * j]) > rmax) rmax = mg_fabs(A[i + n * j]);
        w[n + i] = pow2_inv(rmax);
        for (j = 0; j < n; ++j) A[i + n * j] *= w[n + i];
    }
    return mg_lu(n, A, piv);
}

/* x = A^-1 b = W_c (W_r A W_c)^-1 W_r b from lu_scaled's factors, in b */
static void lu_scaled_solve(int n, const mg_real *LU, const mg_int *piv, const mg_real *w,
                            mg_real *b) {
    int i;
    for (i = 0; i < n; ++i) b[i] *= w[n + i];
    mg_lu_solve(n, LU, piv, b);
    for (i = 0; i < n; ++i) b[i] *= w[i];
}

/* The inner-outer right-hand side. With Wq != NULL (the output evaluation at a new
 * state) the SDRE is solved there into s->Pn (the previous P kept if the solve fails);
 * otherwise (stage 2 of the step) the step's P, s->P, is used. */
static int rhs_io(mg_mtip *s, const mg_real *z, const mg_real *y, mg_real *F, mg_real *u,
                  mg_real *p, mg_real *Wq, mg_real *Wv) {
    int n = s->n, N = s->N, no = s->no, ne = s->ne, nx = s->nx, i, j, st, rank = 0;
    const mg_real *q = z, *v = z + n;
    const mg_real *K = s->modal ? s->Km : s->m->K;
    mg_real *Pu;
    if ((st = terms(s, z, p, 1))) return st;
    if ((st = invert_mass(s))) return st;
    for (i = 0; i < n * n; ++i) s->X2[i] = s->C[i] + s->D[i];
    mg_gemm(n, n, n, MG_R(1.0), s->Minv, s->X2, MG_R(0.0), s->X3);   /* M^-1 (C + D) */
    for (i = 0; i < ne; ++i) s->xv[n + i] = q[N + i];
    if (s->grav) {
        /* gravity (docs/theory.md section 4.4): with the tangent stiffness K_t = K + dg/dq
           and r = K q + g, [B, K_t,:e] (tau_0; x_e) = r gives the input offset tau_0 and
           the deviation x_e with K q + g - B tau_0 = K_t,:e x_e exactly (B = [I; 0], or
           the modal [I; Phi^T]); d x_e/dt = v_e + Q v_theta with [B, K_t,:e] (.; Q) =
           K_t,:theta (Q = -d q_e^0 / d theta) */
        /* equilibrated (lu_scaled; the scales in s->cw, free until mg_care0) */
        if ((st = grav_tangent(s, q))) return st;
        for (j = 0; j < n; ++j)
            for (i = 0; i < n; ++i)
                s->X2[i + n * j] = j < N ? s->B[i + n * j] : s->gK[i + n * j];
        if ((st = lu_scaled(n, s->X2, s->piv_x, s->cw))) return st;
        memcpy(s->gm, s->gr, sizeof(mg_real) * n);
        lu_scaled_solve(n, s->X2, s->piv_x, s->cw, s->gm);
        for (i = 0; i < N; ++i) s->gt[i] = s->gm[i];
        for (i = 0; i < ne; ++i) s->xv[n + i] = s->gm[N + i];
        for (j = 0; j < N; ++j) {
            memcpy(s->gm, s->gK + n * j, sizeof(mg_real) * n);
            lu_scaled_solve(n, s->X2, s->piv_x, s->cw, s->gm);
            for (i = 0; i < ne; ++i) s->gQ[i + ne * j] = s->gm[N + i];
        }
        K = s->gK;
    }
    mg_gemm(n, n, n, MG_R(1.0), s->Minv, K, MG_R(0.0), s->X1);       /* M^-1 K (K_t) */
    /* A, b, C(x) on x = (v, q_e) (docs/theory.md section 3.3) */
    for (i = 0; i < nx * nx; ++i) s->Ax[i] = MG_R(0.0);
    for (i = 0; i < nx * N; ++i) s->bx[i] = MG_R(0.0);
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) s->Ax[i + nx * j] = -s->X3[i + n * j];
    for (j = 0; j < ne; ++j) {
        for (i = 0; i < n; ++i) s->Ax[i + nx * (n + j)] = -s->X1[i + n * (N + j)];
        s->Ax[(n + j) + nx * (N + j)] = MG_R(1.0);
    }
    if (s->grav)
        for (j = 0; j < N; ++j)
            for (i = 0; i < ne; ++i) s->Ax[(n + i) + nx * j] = s->gQ[i + ne * j];
    for (j = 0; j < N; ++j)
        for (i = 0; i < n; ++i) s->bx[i + nx * j] = s->G[i + n * j];
    mg_gemm(no, n, n, -MG_R(1.0), s->J, s->X3, MG_R(0.0), s->T);     /* -J M^-1 (C + D) */
    for (i = 0; i < no * n; ++i) s->T[i] += s->Jd[i] + s->lambda * s->J[i];
    for (j = 0; j < n; ++j)
        for (i = 0; i < no; ++i) s->Cx[i + no * j] = s->T[i + no * j];
    mg_gemm(no, n, n, -MG_R(1.0), s->J, s->X1, MG_R(0.0), s->T);     /* -J M^-1 K */
    for (j = 0; j < ne; ++j)
        for (i = 0; i < no; ++i) s->Cx[i + no * (n + j)] = s->T[i + no * (N + j)];
    /* d = J M^-1 B with singular values clamped; Bt = b d^-1; A~ = A - Bt C */
    mg_gemm(no, N, n, MG_R(1.0), s->J, s->G, MG_R(0.0), s->dm);
    {
        int c = 0;
        if ((st = mg_clamped_inverse(N, s->dm, s->sigma_min, s->dinv, &c, s->sw)))
            return st == MG_E_NONFINITE ? MG_E_DIVERGED : st; /* d of a blown-up state */
        if (Wq && c) s->clamped_samples++;
    }
    mg_gemm(nx, N, N, MG_R(1.0), s->bx, s->dinv, MG_R(0.0), s->Bt);
    memcpy(s->Atl, s->Ax, sizeof(mg_real) * nx * nx);
    mg_gemm(nx, nx, N, -MG_R(1.0), s->Bt, s->Cx, MG_R(1.0), s->Atl);
    if (Wq) {
        st = mg_care0(nx, N, s->Atl, s->Bt, s->delta, s->Pn, &rank,
                      s->cw, mg_care0_work_size(nx, N));
        if (st) { memcpy(s->Pn, s->P, sizeof(mg_real) * nx * nx); s->sdre_failures++; }
        else s->sdre_rank = rank;
        Pu = s->Pn;
    } else {
        Pu = s->P;
    }
    /* c^ = C x + Bt^T P x;  static inner inverse A~ xb = -Bt y, y^ = Bt^T P xb + y */
    for (i = 0; i < n; ++i) s->xv[i] = v[i];
    memcpy(s->Alu, s->Atl, sizeof(mg_real) * nx * nx);
    if ((st = lu_scaled(nx, s->Alu, s->piv_x, s->cw))) return st; /* cw: free here */
    mg_gemv(nx, N, -MG_R(1.0), s->Bt, y, MG_R(0.0), s->xb);
    lu_scaled_solve(nx, s->Alu, s->piv_x, s->cw, s->xb);
    /* c^ = C x + Bt^T P x  (in jdq, free after terms) */
    mg_gemv(nx, nx, MG_R(1.0), Pu, s->xv, MG_R(0.0), s->px);
    mg_gemv(no, nx, MG_R(1.0), s->Cx, s->xv, MG_R(0.0), s->jdq);
    for (i = 0; i < no; ++i)
        for (j = 0; j < nx; ++j) s->jdq[i] += s->Bt[j + nx * i] * s->px[j];
    /* y^ - c^ = y + Bt^T P xb - c^  (in a0), u = d^-1 (y^ - c^) */
    mg_gemv(nx, nx, MG_R(1.0), Pu, s->xb, MG_R(0.0), s->px);
    for (i = 0; i < no; ++i) {
        mg_real acc = y[i] - s->jdq[i];
        for (j = 0; j < nx; ++j) acc += s->Bt[j + nx * i] * s->px[j];
        s->a0[i] = acc;
    }
    mg_gemv(N, N, MG_R(1.0), s->dinv, s->a0, MG_R(0.0), u);
    if (s->grav) for (i = 0; i < N; ++i) u[i] += s->gt[i];     /* u = tau_0 + u~ */
    /* vdot = -M^-1 (h + D v + K q) + M^-1 B u */
    K = s->modal ? s->Km : s->m->K;
    for (i = 0; i < n; ++i) s->t1[i] = s->h[i];
    mg_gemv(n, n, MG_R(1.0), s->D, v, MG_R(1.0), s->t1);
    mg_gemv(n, n, MG_R(1.0), K, q, MG_R(1.0), s->t1);
    for (i = 0; i < n; ++i) F[i] = v[i];
    mg_gemv(n, n, -MG_R(1.0), s->Minv, s->t1, MG_R(0.0), F + n);
    mg_gemv(n, N, MG_R(1.0), s->G, u, MG_R(1.0), F + n);
    if (Wq) { /* W from the closed loop A~ - Bt Bt^T P, in z = (q, v) coordinates */
        for (j = 0; j < nx; ++j)
            for (i = 0; i < N; ++i) {
                mg_real acc = 0;
                int k;
                for (k = 0; k < nx; ++k) acc += s->Bt[k + nx * i] * Pu[k + nx * j];
                s->Cx[i + N * j] = acc;
            }
        memcpy(s->Alu, s->Atl, sizeof(mg_real) * nx * nx);
        mg_gemm(nx, nx, N, -MG_R(1.0), s->Bt, s->Cx, MG_R(1.0), s->Alu);
        for (j = 0; j < n; ++j)
            for (i = 0; i < n; ++i) {
                Wv[i + n * j] = s->Alu[i + nx * j];
                Wq[i + n * j] = j < N ? MG_R(0.0) : s->Alu[i + nx * (n + j - N)];
            }
        if (s->grav)   /* x_e depends on theta too: d x_e / d theta = Q */
            for (j = 0; j < N; ++j)
                for (i = 0; i < n; ++i) {
                    mg_real acc = 0;
                    int k;
                    for (k = 0; k < ne; ++k) acc += s->Alu[i + nx * (n + k)] * s->gQ[k + ne * j];
                    Wq[i + n * j] = acc;
                }
        if (!mg_all_finite(Wq, n * n) || !mg_all_finite(Wv, n * n)) return MG_E_DIVERGED;
    }
    if (!mg_all_finite(F, 2 * n) || !mg_all_finite(u, N)) return MG_E_DIVERGED;
    return MG_OK;
}

static int rhs(mg_mtip *s, const mg_real *z, const mg_real *y, mg_real *F, mg_real *u,
               mg_real *p, mg_real *Wq, mg_real *Wv) {
    return s->io ? rhs_io(s, z, y, F, u, p, Wq, Wv) : rhs_mtip(s, z, y, F, u, p, Wq, Wv);
}

int mg_damping(const mg_model *m, mg_real d, mg_real zeta, mg_real joint_damping, mg_real *D,
               mg_real *work, size_t n_work) {
    int n, N, i, j, b, off;
    mg_real kmax = 0, big;
    if (!m || !D || !work) return MG_E_ARG;
    n = m->n_q; N = m->n_joints;
    if (n_work < (size_t)(2 * n * n + n)) return MG_E_WORKSPACE;
    if (!mg_all_finite(&d, 1) || !mg_all_finite(&zeta, 1) || !mg_all_finite(&joint_damping, 1))
        return MG_E_NONFINITE;
    if (!(d >= 0 && zeta >= 0 && joint_damping >= 0)) return MG_E_ARG;
    /* D must come out finite (D is left unchanged on error): every entry of d K_ee is at
       most d max|K_ee|, of 2 zeta sqrt(K_ee) at most 2 zeta n sqrt(n max|K_ee|) */
    for (j = N; j < n; ++j)
        for (i = N; i < n; ++i) {
            mg_real a = mg_fabs(m->K[i + n * j]);
            if (!(a <= MG_RDF(1e300, 1e30))) return MG_E_ARG;
            if (a > kmax) kmax = a;
        }
    big = zeta > 0 ? 2 * zeta * n * mg_sqrt(n * kmax) : d * kmax;
    if (!mg_all_finite(&big, 1)) return MG_E_ARG;
    for (i = 0; i < n * n; ++i) D[i] = MG_R(0.0);
    for (i = 0; i < N; ++i) D[i + n * i] = joint_damping;
    off = N;
    for (b = 0; b < N; ++b) {
        int k = m->arm_modes[b];
        mg_real *A = work, *V = work + k * k, *w = work + 2 * k * k;
        if (k == 0) continue;
        for (j = 0; j < k; ++j)
            for (i = 0; i < k; ++i) A[i + k * j] = m->K[(off + i) + n * (off + j)];
        if (zeta > 0) {
            int r, st = mg_sym_eig(k, A, w, V);
            if (st) return st;
            for (j = 0; j < k; ++j)
                for (i = 0; i < k; ++i) {
                    mg_real acc = 0;
                    for (r = 0; r < k; ++r)
                        acc += V[i + k * r] * mg_sqrt(w[r] > 0 ? w[r] : 0) * V[j + k * r];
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

static int check_model(const mg_model *m) {
    if (m->n_out < 1 || m->n_out > m->n_joints || !m->bundle.eval || !m->jdot.eval ||
        !m->coriolis.eval || !m->jac.eval || !m->fk.eval || !m->rigid_mass.eval ||
        !m->rigid_coriolis.eval)
        return MG_E_ARG;
    if (m->bundle.sz_arg > 2 || m->bundle.sz_res > 5) return MG_E_ARG;
    return MG_OK;
}

/* everything but the model coordinates: parameters, workspace, initial state */
static int init_common(mg_mtip *t, const mg_model *m, mg_real mu, mg_real lambda, mg_real Ts,
                       const mg_real *theta0, mg_real *rwork, size_t n_real, mg_int *iwork,
                       size_t n_int) {
    mg_arena a;
    int i, st;
    if ((st = check_model(m))) return st;
    if (!mg_all_finite(&mu, 1) || !mg_all_finite(&lambda, 1) || !mg_all_finite(&Ts, 1) ||
        !mg_all_finite(theta0, m->n_joints))
        return MG_E_NONFINITE;
    if (!(mu > 0 && mu <= 1) || !(lambda > 0) || !(Ts > 0)) return MG_E_ARG;
    if (m->n_out < m->n_joints) { /* the null-space gain (lambda/10)^2 must not overflow */
        mg_real w = NULL_SPACE_RATIO * lambda;
        w *= w;
        if (!mg_all_finite(&w, 1)) return MG_E_ARG;
    }
    a.r = rwork; a.i = iwork; a.cap_r = n_real; a.cap_i = n_int; a.used_r = a.used_i = 0;
    memset(t, 0, sizeof *t);
    layout(t, m, &a);
    if (!mg_arena_ok(&a)) return MG_E_WORKSPACE;
    t->m = m; t->n = m->n_q; t->N = m->n_joints; t->no = m->n_out; t->ne = m->n_elastic;
    t->mu = mu; t->lambda = lambda; t->Ts = Ts; t->k = 0;
    for (i = 0; i < 2 * t->n; ++i) t->z[i] = MG_R(0.0);
    memcpy(t->z, theta0, sizeof(mg_real) * t->N);
    for (i = 0; i < t->n * t->N; ++i) t->B[i] = MG_R(0.0);
    for (i = 0; i < t->N; ++i) t->B[i + t->n * i] = MG_R(1.0);
    t->red = t->no < t->N;
    if (t->red) { /* T = [I 0] (the modal init adds Phi), posture theta0, default gains */
        mg_real w = NULL_SPACE_RATIO * lambda;
        t->kp_ns = w * w; t->kd_ns = MG_R(2.0) * w;   /* finite: checked above */
        memcpy(t->th_ref, theta0, sizeof(mg_real) * t->N);
        for (i = 0; i < t->N * t->n; ++i) t->Tm[i] = MG_R(0.0);
        for (i = 0; i < t->N; ++i) t->Tm[i + t->N * i] = MG_R(1.0);
    }
    return MG_OK;
}

/* the start at rest: q = [theta0; q_e] in the static equilibrium under gravity
 * (mg_equil.h; q_e = 0 exactly without gravity), from the end of the workspace */
static int rest_state(mg_mtip *t, const mg_model *m, const mg_real *theta0, mg_real *rwork,
                      mg_int *iwork) {
    mg_worksize eq = mg_equilibrium_work_size(m), all = mg_mtip_work_size(m);
    mg_real *er = rwork + (all.n_real - eq.n_real - (size_t)t->N);
    if (!m->bias.eval) return MG_OK;
    return mg_equilibrium(m, theta0, t->z, er + eq.n_real, NULL, er, eq.n_real,
                          iwork + (all.n_int - eq.n_int), eq.n_int);
}

int mg_mtip_init(mg_mtip *s, const mg_model *m, const mg_mtip_params *p,
                 const mg_real *theta0, mg_real *rwork, size_t n_real, mg_int *iwork,
                 size_t n_int) {
    mg_mtip t;
    int st;
    if (!s || !m || !p || !p->D || !theta0 || !rwork || !iwork) return MG_E_ARG;
    if (!mg_all_finite(p->D, m->n_q * m->n_q)) return MG_E_NONFINITE;
    if ((st = init_common(&t, m, p->mu, p->lambda, p->Ts, theta0, rwork, n_real, iwork,
                          n_int)))
        return st;
    memcpy(t.D, p->D, sizeof(mg_real) * t.n * t.n);
    if ((st = rest_state(&t, m, theta0, rwork, iwork))) return st;
    if ((st = grav_probe(&t, theta0))) return st;
    *s = t;
    return MG_OK;
}

/* Joints-free modes of M(q*) at q* (theta_star's static equilibrium; (theta_star, 0)
 * without gravity, in t->qf): K v = w^2 M v via L^-1 K L^-T. The n_e largest are the
 * elastic modes [Phi; Qe], M-orthonormal. */
static int modes(mg_mtip *t) {
    const mg_model *m = t->m;
    int n = t->n, N = t->N, ne = t->ne, i, j, r, st;
    mg_real *L = t->ev, *A = t->ev + n * n, *V = t->ev + 2 * n * n, *w = t->ev + 3 * n * n;
    const mg_real *arg[1];
    mg_real *res[1];
    arg[0] = t->qf; res[0] = L;
    if ((st = mg_call(&m->mass, arg, res, t->miw, t->mw))) return st;
    if ((st = mg_chol(n, L))) return st;
    for (j = 0; j < n; ++j) { /* A = L^-1 K */
        mg_real *c = A + n * j;
        for (i = 0; i < n; ++i) c[i] = m->K[i + n * j];
        for (i = 0; i < n; ++i) {
            for (r = 0; r < i; ++r) c[i] -= L[i + n * r] * c[r];
            c[i] /= L[i + n * i];
        }
    }
    for (i = 0; i < n; ++i) { /* A <- A L^-T, row by row */
        for (j = 0; j < n; ++j) t->t1[j] = A[i + n * j];
        for (j = 0; j < n; ++j) {
            for (r = 0; r < j; ++r) t->t1[j] -= L[j + n * r] * t->t1[r];
            t->t1[j] /= L[j + n * j];
        }
        for (j = 0; j < n; ++j) A[i + n * j] = t->t1[j];
    }
    for (j = 0; j < n; ++j)
        for (i = j + 1; i < n; ++i) A[i + n * j] = A[j + n * i] = MG_R(0.5) * (A[i + n * j] + A[j + n * i]);
    if ((st = mg_sym_eig(n, A, w, V))) return st;
    if (ne && !(w[N] > 0)) return MG_E_SINGULAR;
    for (j = 0; j < ne; ++j) { /* v = L^-T V[:, N + j] */
        mg_real *c = V + n * (N + j);
        for (i = n - 1; i >= 0; --i) {
            for (r = i + 1; r < n; ++r) c[i] -= L[r + n * i] * c[r];
            c[i] /= L[i + n * i];
        }
        for (i = 0; i < N; ++i) t->Phi[i + N * j] = c[i];
        for (i = 0; i < ne; ++i) t->Qe[i + ne * j] = c[N + i];
        t->Om2[j] = w[N + j];
    }
    return MG_OK;
}

int mg_mtip_init_modal(mg_mtip *s, const mg_model *m, const mg_mtip_modal_params *p,
                       const mg_real *theta0, mg_real *rwork, size_t n_real, mg_int *iwork,
                       size_t n_int) {
    mg_mtip t;
    int st, i, j, n, N;
    if (!s || !m || !p || !p->theta_star || !theta0 || !rwork || !iwork) return MG_E_ARG;
    if (!mg_all_finite(&p->damping, 1) || !mg_all_finite(&p->zeta, 1) ||
        !mg_all_finite(&p->joint_damping, 1) || !mg_all_finite(p->theta_star, m->n_joints))
        return MG_E_NONFINITE;
    if (p->damping < 0 || p->zeta < 0 || p->joint_damping < 0) return MG_E_ARG;
    if ((st = init_common(&t, m, p->mu, p->lambda, p->Ts, theta0, rwork, n_real, iwork,
                          n_int)))
        return st;
    n = t.n; N = t.N;
    /* gravity (docs/theory.md section 3.5): the modes of M at theta_star's sagged
       equilibrium, the start eta_0 = E^-1 q*(theta0) at rest in the full model's
       equilibrium, and g_m(eta) = E^T g(E eta) in h (terms) */
    if ((st = grav_probe(&t, theta0))) return st;
    for (i = 0; i < n; ++i) t.qf[i] = i < N ? p->theta_star[i] : MG_R(0.0);
    if (t.grav) {
        mg_real *qs = t.X1;
        if ((st = rest_state(&t, m, p->theta_star, rwork, iwork))) return st;
        memcpy(t.qf, t.z, sizeof(mg_real) * n);
        for (i = 0; i < 2 * n; ++i) t.z[i] = MG_R(0.0);
        memcpy(t.z, theta0, sizeof(mg_real) * N);
        if ((st = rest_state(&t, m, theta0, rwork, iwork))) return st;
        memcpy(qs, t.z, sizeof(mg_real) * n);      /* q*(theta0), kept in X1 over modes */
        if ((st = modes(&t))) return st;
        if (t.ne) {   /* eta_e = Qe^-1 q_e*, eta_r = theta0 - Phi eta_e */
            memcpy(t.X2, t.Qe, sizeof(mg_real) * t.ne * t.ne);
            if ((st = mg_lu(t.ne, t.X2, t.piv_x))) return st;
            memcpy(t.z + N, qs + N, sizeof(mg_real) * t.ne);
            mg_lu_solve(t.ne, t.X2, t.piv_x, t.z + N);
            mg_gemv(N, t.ne, -MG_R(1.0), t.Phi, t.z + N, MG_R(1.0), t.z);
        }
    } else if ((st = modes(&t))) {
        return st;
    }
    for (i = 0; i < n; ++i) t.gz[i] = MG_R(0.0);   /* modes() used ev */
    t.modal = 1;
    for (i = 0; i < n * n; ++i) { t.D[i] = MG_R(0.0); t.Km[i] = MG_R(0.0); }
    for (i = 0; i < N; ++i) t.D[i + n * i] = p->joint_damping;
    for (j = 0; j < t.ne; ++j) {
        mg_real om2 = t.Om2[j];
        t.Km[(N + j) * (n + 1)] = om2;
        t.D[(N + j) * (n + 1)] = p->zeta > 0 ? 2 * p->zeta * mg_sqrt(om2) : p->damping * om2;
        for (i = 0; i < N; ++i) t.B[(N + j) + n * i] = t.Phi[i + N * j]; /* B = [I; Phi^T] */
        if (t.red)                                   /* theta = eta_r + Phi eta_e */
            for (i = 0; i < N; ++i) t.Tm[i + N * (N + j)] = t.Phi[i + N * j];
    }
    if (!mg_all_finite(t.D, n * n)) return MG_E_ARG; /* d or zeta so large D_ee overflows */
    *s = t;
    return MG_OK;
}

/* io_square: the inner-outer inverse is defined for n_out = N only. Its Riccati problem
 * and the factorisation's static inner inverse use d^-1 and the N-dimensional input; for
 * n_out < N the SDRE would have to be posed on the output with a null-space input of its
 * own (docs/runtime.md, "Redundant robots"): refused at init with MG_E_ARG. */

/* checked before the caller's struct is written, which an error must leave unchanged */
static int io_check(const mg_io_params *p) {
    if (!mg_all_finite(&p->sigma_min, 1) || !mg_all_finite(&p->delta, 1)) return MG_E_NONFINITE;
    if (!(p->sigma_min > 0) || p->delta < 0) return MG_E_ARG;
    return MG_OK;
}

static int io_setup(mg_mtip *t, const mg_io_params *p) {
    int i, st = io_check(p);
    if (st) return st;
    t->io = 1; t->mu = MG_R(1.0); t->nx = t->n + t->ne;
    t->sigma_min = p->sigma_min; t->delta = p->delta;
    for (i = 0; i < t->nx * t->nx; ++i) { t->P[i] = MG_R(0.0); t->Pn[i] = MG_R(0.0); }
    return MG_OK;
}

int mg_io_init(mg_mtip *s, const mg_model *m, const mg_io_params *p, const mg_real *theta0,
               mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int) {
    mg_mtip_params mp;
    int st;
    if (!p || !m) return MG_E_ARG;
    if (m->n_out != m->n_joints) return MG_E_ARG; /* see io_square */
    if ((st = io_check(p))) return st;
#ifdef MG_REAL_FLOAT
    return MG_E_PRECISION; /* no reliable digit in float: mg_mtip.h, docs/embedded.md */
#endif
    mp.mu = MG_R(1.0); mp.lambda = p->lambda; mp.D = p->D; mp.Ts = p->Ts;
    if ((st = mg_mtip_init(s, m, &mp, theta0, rwork, n_real, iwork, n_int))) return st;
    if ((st = io_setup(s, p))) { s->m = 0; return st; }
    return MG_OK;
}

int mg_io_init_modal(mg_mtip *s, const mg_model *m, const mg_io_params *p,
                     const mg_mtip_modal_params *mp, const mg_real *theta0, mg_real *rwork,
                     size_t n_real, mg_int *iwork, size_t n_int) {
    mg_mtip_modal_params q;
    int st;
    if (!p || !mp || !m) return MG_E_ARG;
    if (m->n_out != m->n_joints) return MG_E_ARG; /* see io_square */
    if ((st = io_check(p))) return st;
#ifdef MG_REAL_FLOAT
    return MG_E_PRECISION; /* as mg_io_init */
#endif
    q = *mp;
    q.mu = MG_R(1.0); q.lambda = p->lambda; q.Ts = p->Ts;
    if ((st = mg_mtip_init_modal(s, m, &q, theta0, rwork, n_real, iwork, n_int))) return st;
    if ((st = io_setup(s, p))) { s->m = 0; return st; }
    return MG_OK;
}

void mg_mtip_modal_frequencies(const mg_mtip *s, mg_real *omega) {
    int j;
    if (!s || !omega || !s->modal) return;
    for (j = 0; j < s->ne; ++j) omega[j] = mg_sqrt(s->Om2[j]);
}

/* (I - g W) (a, b) = (r1, r2) with W = [[0 I],[Wq Wv]]: reduced to the n x n matrix S */
static void wsolve(mg_mtip *s, mg_real g, const mg_real *r, mg_real *out) {
    int n = s->n, i;
    mg_real *b = out + n;
    for (i = 0; i < n; ++i) b[i] = r[n + i];
    mg_gemv(n, n, g, s->Wq, r, MG_R(1.0), b);
    mg_lu_solve(n, s->S, s->piv_S, b);
    for (i = 0; i < n; ++i) out[i] = r[i] + g * b[i];
}

static int step(mg_mtip *s, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                mg_real *tau, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff) {
    int n, N, no, i, st;
    mg_real *y, h, g;
    mg_real *sw;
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
        memcpy(s->zn, s->z, sizeof(mg_real) * 2 * n);
    } else {
        h = s->Ts; g = GAMMA * h;
        for (i = 0; i < n * n; ++i) s->S[i] = -g * s->Wv[i] - g * g * s->Wq[i];
        for (i = 0; i < n; ++i) s->S[i + n * i] += MG_R(1.0);
        if ((st = mg_lu(n, s->S, s->piv_S))) return st;
        wsolve(s, g, s->F, s->k1);
        for (i = 0; i < 2 * n; ++i) s->z2[i] = s->z[i] + h * s->k1[i];
        if ((st = rhs(s, s->z2, y, s->F2, s->un, s->pn, NULL, NULL))) return st;
        for (i = 0; i < 2 * n; ++i) s->F2[i] -= MG_R(2.0) * s->k1[i];
        wsolve(s, g, s->F2, s->k2);
        for (i = 0; i < 2 * n; ++i) s->zn[i] = s->z[i] + MG_R(1.5) * h * s->k1[i] + MG_R(0.5) * h * s->k2[i];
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
    if (s->io) { sw = s->P; s->P = s->Pn; s->Pn = sw; }
    memcpy(s->y_prev, y, sizeof(mg_real) * no);
    s->k += 1;
    memcpy(tau, s->u, sizeof(mg_real) * N);
    memcpy(theta_d, s->z, sizeof(mg_real) * N);
    memcpy(thetad_d, s->z + n, sizeof(mg_real) * N);
    if (s->modal) { /* theta = eta_r + Phi eta_e */
        mg_gemv(N, s->ne, MG_R(1.0), s->Phi, s->z + N, MG_R(1.0), theta_d);
        mg_gemv(N, s->ne, MG_R(1.0), s->Phi, s->z + n + N, MG_R(1.0), thetad_d);
    }
    memcpy(p_ff, s->p, sizeof(mg_real) * no);
    return MG_OK;
}

int mg_mtip_step(mg_mtip *s, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                 mg_real *tau, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff) {
    /* the inner-outer counters are state too: a failed sample leaves them as they were */
    long fails = s ? s->sdre_failures : 0, clamped = s ? s->clamped_samples : 0;
    int rank = s ? s->sdre_rank : 0;
    int st = step(s, p_d, pd_d, pdd_d, tau, theta_d, thetad_d, p_ff);
    if (st && s) { s->sdre_failures = fails; s->clamped_samples = clamped; s->sdre_rank = rank; }
    return st;
}

int mg_mtip_set_null_space(mg_mtip *s, mg_real kp, mg_real kd, const mg_real *theta_ref) {
    if (!s || !s->m) return MG_E_ARG;
    if (!mg_all_finite(&kp, 1) || !mg_all_finite(&kd, 1) ||
        (theta_ref && !mg_all_finite(theta_ref, s->N)))
        return MG_E_NONFINITE;
    if (kp < 0 || kd < 0) return MG_E_ARG;
    if (!s->red) return MG_OK;
    s->kp_ns = kp; s->kd_ns = kd;
    if (theta_ref) memcpy(s->th_ref, theta_ref, sizeof(mg_real) * s->N);
    return MG_OK;
}

void mg_mtip_state(const mg_mtip *s, mg_real *q, mg_real *v) {
    if (!s || !s->z) return;
    if (q) memcpy(q, s->z, sizeof(mg_real) * s->n);
    if (v) memcpy(v, s->z + s->n, sizeof(mg_real) * s->n);
}
