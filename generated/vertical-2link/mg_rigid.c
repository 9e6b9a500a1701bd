/* mg_rigid.c - see mg_rigid.h and docs/runtime.md */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_rigid.h"

#define TWO_PI MG_R(6.283185307179586)

/* Iteration bounds (docs/runtime.md, "Worst-case bounds"), overridable at compile time so
   that tests can reach them: Newton iterations per sample of the numerical IK (square
   robots without a closed-form IK) and of the nearest-solution IK (redundant robots). */
#ifndef MG_RIGID_IK_ITER
#define MG_RIGID_IK_ITER 30
#endif
#ifndef MG_RIGID_RED_ITER
#define MG_RIGID_RED_ITER 30
#endif
#define RED_ITER MG_RIGID_RED_ITER

static void layout(mg_rigid *s, const mg_model *m, mg_arena *a) {
    size_t N = (size_t)m->n_joints, no = (size_t)m->n_out, n = (size_t)m->n_q;
    s->th = mg_take(a, N); s->thd = mg_take(a, N); s->Jr = mg_take(a, N * N);
    s->LU = mg_take(a, N * N); s->Mr = mg_take(a, N * N); s->Cr = mg_take(a, N * N);
    s->jd = mg_take(a, N); s->pr = mg_take(a, N); s->e = mg_take(a, N);
    s->th_new = mg_take(a, N); s->thd_new = mg_take(a, N); s->thdd = mg_take(a, N);
    s->mw = mg_take(a, (size_t)m->sz_w + 1);
    s->piv = mg_take_int(a, N); s->miw = mg_take_int(a, (size_t)m->sz_iw + 1);
    s->gq = mg_take(a, n); s->gz = mg_take(a, n); s->gh = mg_take(a, n);
    if (no < N) { /* only then: a square robot's workspace is as before */
        s->A = mg_take(a, no * no); s->L = mg_take(a, no * no); s->Jdf = mg_take(a, no * n);
        s->qf = mg_take(a, n); s->vf = mg_take(a, n); s->w = mg_take(a, no);
        s->g = mg_take(a, N); s->c = mg_take(a, no);
    }
}

mg_worksize mg_rigid_work_size(const mg_model *m) {
    mg_rigid s;
    mg_arena a = {0, 0, 0, 0, 0, 0};
    mg_worksize ws = {0, 0};
    if (!m) return ws;
    layout(&s, m, &a);
    ws.n_real = a.used_r; ws.n_int = a.used_i;
    return ws;
}

int mg_rigid_init(mg_rigid *s, const mg_model *m, const mg_real *theta0, mg_real *rwork,
                  size_t n_real, mg_int *iwork, size_t n_int) {
    mg_rigid t;
    mg_arena a;
    if (!s || !m || !theta0 || !rwork || !iwork) return MG_E_ARG;
    if (m->n_out < 1 || m->n_out > m->n_joints || !m->rigid_fk.eval || !m->rigid_jac.eval ||
        !m->rigid_mass.eval || !m->rigid_coriolis.eval || !m->rigid_jdot_qd.eval)
        return MG_E_ARG;
    if (m->n_out < m->n_joints && (!m->jdot.eval || m->jdot.sz_arg > 2 || m->jdot.sz_res > 1))
        return MG_E_ARG;
    if (!mg_all_finite(theta0, m->n_joints)) return MG_E_NONFINITE;
    a.r = rwork; a.i = iwork; a.cap_r = n_real; a.cap_i = n_int; a.used_r = a.used_i = 0;
    memset(&t, 0, sizeof t);
    layout(&t, m, &a);
    if (!mg_arena_ok(&a)) return MG_E_WORKSPACE;
    t.m = m; t.N = m->n_joints; t.k = 0; t.no = m->n_out; t.red = t.no < t.N;
    t.branch = (t.N >= 2 && mg_sin(theta0[1]) < 0) ? -MG_R(1.0) : MG_R(1.0);
    memcpy(t.th, theta0, sizeof(mg_real) * t.N);
    memset(t.thd, 0, sizeof(mg_real) * t.N);
    if (m->bias.eval) {   /* gravity: the bias at rest is not zero */
        const mg_real *arg[2];
        mg_real *res[1];
        int i, n = m->n_q, st;
        for (i = 0; i < n; ++i) { t.gq[i] = i < t.N ? theta0[i] : MG_R(0.0); t.gz[i] = MG_R(0.0); }
        arg[0] = t.gq; arg[1] = t.gz; res[0] = t.gh;
        if ((st = mg_call(&m->bias, arg, res, t.miw, t.mw))) return st;
        for (i = 0; i < n; ++i) if (t.gh[i] != MG_R(0.0)) t.grav = 1;
    }
    *s = t;
    return MG_OK;
}

/* theta with p_r(theta) = p, continuous with s->th (2 pi unwrapping) */
static int ik(mg_rigid *s, const mg_real *p, mg_real *th) {
    const mg_model *m = s->m;
    int N = s->N, i, it, st;
    const mg_real *arg[2];
    mg_real *res[2], ok = 0;
    if (m->rigid_ik.eval) {
        arg[0] = p; arg[1] = &s->branch; res[0] = th; res[1] = &ok;
        if ((st = mg_call(&m->rigid_ik, arg, res, s->miw, s->mw))) return st;
        if (ok != MG_R(1.0)) return MG_E_UNREACHABLE;
        for (i = 0; i < N; ++i) th[i] += TWO_PI * mg_floor((s->th[i] - th[i]) / TWO_PI + MG_R(0.5));
        return mg_all_finite(th, N) ? MG_OK : MG_E_UNREACHABLE;
    }
    memcpy(th, s->th, sizeof(mg_real) * N);
    for (it = 0; it < MG_RIGID_IK_ITER; ++it) { /* then MG_E_UNREACHABLE below */
        mg_real err = 0;
        arg[0] = th; res[0] = s->pr;
        if ((st = mg_call(&m->rigid_fk, arg, res, s->miw, s->mw))) return st;
        for (i = 0; i < N; ++i) { s->e[i] = p[i] - s->pr[i]; err += s->e[i] * s->e[i]; }
        if (err < MG_RDF(1e-26, 1e-12)) return MG_OK;
        res[0] = s->LU;
        if ((st = mg_call(&m->rigid_jac, arg, res, s->miw, s->mw))) return st;
        if (mg_lu(N, s->LU, s->piv)) return MG_E_UNREACHABLE;
        mg_lu_solve(N, s->LU, s->piv, s->e);
        for (i = 0; i < N; ++i) th[i] += s->e[i];
        if (!mg_all_finite(th, N)) return MG_E_UNREACHABLE;
    }
    return MG_E_UNREACHABLE;
}

/* J_r (LU in s->LU) too close to singular to invert: reciprocal condition number (1-norm)
 * below sqrt(eps). There the closed-form IK of a stretched or folded arm is roundoff
 * (theta_2 ~ sqrt(eps) instead of 0) and J_r^-1 turns it into torques of 1e20 N m. */
static int ill_conditioned(mg_rigid *s) {
    int N = s->N, i, j;
    mg_real an = 0, in = 0;
    for (j = 0; j < N; ++j) {
        mg_real c = 0;
        for (i = 0; i < N; ++i) { c += mg_fabs(s->Jr[i + N * j]); s->e[i] = i == j; }
        if (c > an) an = c;
        mg_lu_solve(N, s->LU, s->piv, s->e);
        for (c = 0, i = 0; i < N; ++i) c += mg_fabs(s->e[i]);
        if (c > in) in = c;
    }
    return !(an * in * MG_RDF(1.4901161193847656e-08, 3.4526698e-04) < MG_R(1.0));
}

/* ---------------------------------------------------------------- redundant robots */

/* A = J J^T of s->Jr (no x N) into s->A and its Cholesky factor into s->L */
static int gram(mg_rigid *s) {
    int N = s->N, no = s->no, i, j, k;
    for (j = 0; j < no; ++j)
        for (i = 0; i < no; ++i) {
            mg_real acc = 0;
            for (k = 0; k < N; ++k) acc += s->Jr[i + no * k] * s->Jr[j + no * k];
            s->A[i + no * j] = acc;
        }
    memcpy(s->L, s->A, sizeof(mg_real) * no * no);
    return mg_chol(no, s->L);
}

/* The residual e = p - p_r(th) (no entries, in s->e) with the angle row wrapped to
 * [-pi, pi): the last of a pose (n_out 3), the angle output (n_out 1). */
static int residual(mg_rigid *s, const mg_real *p, const mg_real *th) {
    const mg_real *arg[2];
    mg_real *res[2];
    int no = s->no, i, st;
    arg[0] = th; res[0] = s->pr;
    if ((st = mg_call(&s->m->rigid_fk, arg, res, s->miw, s->mw))) return st;
    for (i = 0; i < no; ++i) s->e[i] = p[i] - s->pr[i];
    if (no != 2) {
        mg_real *a = s->e + no - 1;
        *a -= TWO_PI * mg_floor(*a / TWO_PI + MG_R(0.5));
    }
    return mg_all_finite(s->e, no) ? MG_OK : MG_E_UNREACHABLE;
}

/* th = the solution of p_r(th) = p nearest s->th (the previous sample's): iterate
 *   th <- th + g + J^T (J J^T)^-1 (e - J g),   g = s->th - th,
 * whose fixed points are exactly the points where e = 0 and th - s->th is orthogonal to
 * the null space of J (the optimality conditions of min |th - s->th| on the solution
 * set); Newton with the Hessian of the Lagrangian approximated by I, linear with a rate
 * of order |th - s->th| (~1e-3 per 1 ms sample, converged in 4-5 iterations). At most
 * RED_ITER iterations: converged when the step is below 1e-13 max(1, |th|); otherwise
 * the last iterate is kept if it solves the task (|e| <= 1e-10), else MG_E_UNREACHABLE. */
static int ik_nearest(mg_rigid *s, const mg_real *p, mg_real *th) {
    const mg_real *arg[2];
    mg_real *res[2];
    int N = s->N, no = s->no, i, it, st;
    memcpy(th, s->th, sizeof(mg_real) * N);
    for (it = 0; it < RED_ITER; ++it) {
        mg_real big = MG_R(1.0), step = MG_R(0.0);
        if ((st = residual(s, p, th))) return st;
        arg[0] = th; res[0] = s->Jr;
        if ((st = mg_call(&s->m->rigid_jac, arg, res, s->miw, s->mw))) return st;
        if (gram(s)) return MG_E_SINGULAR;
        for (i = 0; i < N; ++i) s->g[i] = s->th[i] - th[i];
        memcpy(s->c, s->e, sizeof(mg_real) * no);
        mg_gemv(no, N, -MG_R(1.0), s->Jr, s->g, MG_R(1.0), s->c);
        mg_chol_solve(no, s->L, s->c);
        for (i = 0; i < N; ++i) {
            mg_real d = s->g[i];
            int k;
            for (k = 0; k < no; ++k) d += s->Jr[k + no * i] * s->c[k];
            th[i] += d;
            if (mg_fabs(d) > step) step = mg_fabs(d);
            if (mg_fabs(th[i]) > big) big = mg_fabs(th[i]);
        }
        if (!mg_all_finite(th, N)) return MG_E_UNREACHABLE;
        if (step <= MG_RDF(1e-13, 1e-5) * big) return MG_OK;
    }
    if ((st = residual(s, p, th))) return st;
    for (i = 0, it = 0; i < no; ++i) if (!(mg_fabs(s->e[i]) <= MG_RDF(1e-10, 1e-5))) it = 1;
    return it ? MG_E_UNREACHABLE : MG_OK;
}

/* cond_1(J J^T) * sqrt(eps) >= 1: the Cholesky solves with J J^T would keep fewer than
 * half the digits (cond(J) above ~ 8e3) and J^+ blows roundoff up into the torques. */
static int gram_ill_conditioned(mg_rigid *s) {
    int no = s->no, i, j;
    mg_real an = 0, in = 0;
    for (j = 0; j < no; ++j) {
        mg_real c = 0;
        for (i = 0; i < no; ++i) { c += mg_fabs(s->A[i + no * j]); s->c[i] = i == j; }
        if (c > an) an = c;
        mg_chol_solve(no, s->L, s->c);
        for (c = 0, i = 0; i < no; ++i) c += mg_fabs(s->c[i]);
        if (c > in) in = c;
    }
    return !(an * in * MG_RDF(1.4901161193847656e-08, 3.4526698e-04) < MG_R(1.0));
}

/* Both paths end here: M_rr, C_rr and p_r at (th_new, thd_new), tau = M_rr thdd + C_rr
 * thd_new into s->e, p_r into s->pr. MG_E_DIVERGED if tau, thd_new or p_r is not finite
 * (the state is not committed then). */
static int torque(mg_rigid *s) {
    const mg_model *m = s->m;
    const mg_real *arg[2];
    mg_real *res[1];
    int N = s->N, st;
    arg[0] = s->th_new; arg[1] = s->thd_new;
    res[0] = s->Mr;
    if ((st = mg_call(&m->rigid_mass, arg, res, s->miw, s->mw))) return st;
    res[0] = s->Cr;
    if ((st = mg_call(&m->rigid_coriolis, arg, res, s->miw, s->mw))) return st;
    res[0] = s->pr;
    if ((st = mg_call(&m->rigid_fk, arg, res, s->miw, s->mw))) return st;
    mg_gemv(N, N, MG_R(1.0), s->Mr, s->thdd, MG_R(0.0), s->e);
    mg_gemv(N, N, MG_R(1.0), s->Cr, s->thd_new, MG_R(1.0), s->e);
    if (s->grav) {   /* + g_r(theta): the joint rows of h((theta, 0), 0) */
        int i;
        memcpy(s->gq, s->th_new, sizeof(mg_real) * (size_t)N);
        arg[0] = s->gq; arg[1] = s->gz; res[0] = s->gh;
        if ((st = mg_call(&m->bias, arg, res, s->miw, s->mw))) return st;
        for (i = 0; i < N; ++i) s->e[i] += s->gh[i];
    }
    if (!mg_all_finite(s->e, N) || !mg_all_finite(s->thd_new, N) ||
        !mg_all_finite(s->pr, s->no))
        return MG_E_DIVERGED;
    return MG_OK;
}

/* The sample succeeded: the new joint state becomes the state, and the outputs. */
static void commit(mg_rigid *s, mg_real *tau, mg_real *theta_d, mg_real *thetad_d,
                   mg_real *p_ff) {
    size_t N = (size_t)s->N;
    memcpy(s->th, s->th_new, sizeof(mg_real) * N);
    memcpy(s->thd, s->thd_new, sizeof(mg_real) * N);
    s->k += 1;
    memcpy(tau, s->e, sizeof(mg_real) * N);
    memcpy(theta_d, s->th, sizeof(mg_real) * N);
    memcpy(thetad_d, s->thd, sizeof(mg_real) * N);
    memcpy(p_ff, s->pr, sizeof(mg_real) * (size_t)s->no);
}

/* The redundant step: theta nearest the previous, thetad = J^+ pd (J^+ = J^T (J J^T)^-1),
 * thetadd = d/dt (J^+ pd) = J^+ (pdd - Jdot thetad) + (I - J^+ J) Jdot^T w, w = (J J^T)^-1 pd
 * (Jdot = dJ_r/dt: the first N columns of the full model's dJ/dt at (theta, 0),
 * (thetad, 0)), tau = M_rr thetadd + C_rr thetad. */
static int step_red(mg_rigid *s, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d) {
    const mg_model *m = s->m;
    int N = s->N, no = s->no, n = m->n_q, i, k, st;
    const mg_real *arg[2];
    mg_real *res[1];
    if ((st = ik_nearest(s, p_d, s->th_new))) return st;
    arg[0] = s->th_new; res[0] = s->Jr;
    if ((st = mg_call(&m->rigid_jac, arg, res, s->miw, s->mw))) return st;
    if (gram(s) || gram_ill_conditioned(s)) return MG_E_SINGULAR;
    memcpy(s->w, pd_d, sizeof(mg_real) * no);
    mg_chol_solve(no, s->L, s->w);
    for (i = 0; i < N; ++i) {                       /* thetad = J^T w */
        mg_real acc = 0;
        for (k = 0; k < no; ++k) acc += s->Jr[k + no * i] * s->w[k];
        s->thd_new[i] = acc;
    }
    for (i = 0; i < n; ++i) {
        s->qf[i] = i < N ? s->th_new[i] : MG_R(0.0);
        s->vf[i] = i < N ? s->thd_new[i] : MG_R(0.0);
    }
    arg[0] = s->qf; arg[1] = s->vf; res[0] = s->Jdf;
    if ((st = mg_call(&m->jdot, arg, res, s->miw, s->mw))) return st;
    /* b = Jdot^T w (in thdd), c = pdd - Jdot thetad - J b, thdd = b + J^T (J J^T)^-1 c */
    for (i = 0; i < N; ++i) {
        mg_real acc = 0;
        for (k = 0; k < no; ++k) acc += s->Jdf[k + no * i] * s->w[k];
        s->thdd[i] = acc;
    }
    memcpy(s->c, pdd_d, sizeof(mg_real) * no);
    mg_gemv(no, N, -MG_R(1.0), s->Jdf, s->thd_new, MG_R(1.0), s->c);  /* first N columns = Jdot_r */
    mg_gemv(no, N, -MG_R(1.0), s->Jr, s->thdd, MG_R(1.0), s->c);
    mg_chol_solve(no, s->L, s->c);
    for (i = 0; i < N; ++i)
        for (k = 0; k < no; ++k) s->thdd[i] += s->Jr[k + no * i] * s->c[k];
    return torque(s);
}

int mg_rigid_step(mg_rigid *s, const mg_real *p_d, const mg_real *pd_d, const mg_real *pdd_d,
                  mg_real *tau, mg_real *theta_d, mg_real *thetad_d, mg_real *p_ff) {
    const mg_model *m;
    int N, i, st;
    const mg_real *arg[2];
    mg_real *res[1];
    if (!s || !s->m || !p_d || !pd_d || !pdd_d || !tau || !theta_d || !thetad_d || !p_ff)
        return MG_E_ARG;
    m = s->m; N = s->N;
    if (s->red) {
        int no = s->no;
        if (!mg_all_finite(p_d, no) || !mg_all_finite(pd_d, no) || !mg_all_finite(pdd_d, no))
            return MG_E_NONFINITE;
        if ((st = step_red(s, p_d, pd_d, pdd_d))) return st;
        commit(s, tau, theta_d, thetad_d, p_ff);
        return MG_OK;
    }
    if (!mg_all_finite(p_d, N) || !mg_all_finite(pd_d, N) || !mg_all_finite(pdd_d, N))
        return MG_E_NONFINITE;
    if ((st = ik(s, p_d, s->th_new))) return st;
    arg[0] = s->th_new;
    res[0] = s->Jr;
    if ((st = mg_call(&m->rigid_jac, arg, res, s->miw, s->mw))) return st;
    memcpy(s->LU, s->Jr, sizeof(mg_real) * N * N);
    if ((st = mg_lu(N, s->LU, s->piv))) return st;
    if (ill_conditioned(s)) return MG_E_SINGULAR;
    memcpy(s->thd_new, pd_d, sizeof(mg_real) * N);
    mg_lu_solve(N, s->LU, s->piv, s->thd_new);
    arg[1] = s->thd_new;
    res[0] = s->jd;
    if ((st = mg_call(&m->rigid_jdot_qd, arg, res, s->miw, s->mw))) return st;
    for (i = 0; i < N; ++i) s->thdd[i] = pdd_d[i] - s->jd[i];
    mg_lu_solve(N, s->LU, s->piv, s->thdd);
    if ((st = torque(s))) return st;
    commit(s, tau, theta_d, thetad_d, p_ff);
    return MG_OK;
}
