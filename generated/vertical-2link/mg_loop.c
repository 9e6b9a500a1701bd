/* mg_loop.c - see mg_loop.h and docs/runtime.md */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_loop.h"
#include "mg_equil.h"

/* ROS34PW2 (Rang & Angermann, BIT 45, 2005): order 3 for any W (a W-method), L-stable,
 * stiffly accurate. Stage i: (I - g h W) k_i = F(z + h sum_j A_ij k_j) + h W sum_j G_ij k_j
 * (j < i); z+ = z + h sum_i B_i k_i. */
#define RG MG_R(4.3586652150845900e-01)
static const mg_real RA[4][3] = {{0, 0, 0},
                                {MG_R(8.7173304301691801e-01), 0, 0},
                                {MG_R(8.4457060015369423e-01), -MG_R(1.1299064236484185e-01), 0},
                                {0, 0, MG_R(1.0)}};
static const mg_real RGm[4][3] = {{0, 0, 0},
                                 {-MG_R(8.7173304301691801e-01), 0, 0},
                                 {-MG_R(9.0338057013044082e-01), MG_R(5.4180672388095326e-02), 0},
                                 {MG_R(2.4212380706095346e-01), -MG_R(1.2232505839045147e+00),
                                  MG_R(5.4526025533510214e-01)}};
static const mg_real RB[4] = {MG_R(2.4212380706095346e-01), -MG_R(1.2232505839045147e+00),
                             MG_R(1.5452602553351020e+00), MG_R(4.3586652150845900e-01)};
/* sub-step rule (docs/runtime.md): h omega_slow <= Y_SLOW, omega_slow the fastest of the
 * slow modes (the lowest elastic one and those that ring for more than RING periods) */
#define Y_SLOW MG_R(0.5)
#define RING MG_R(10.0)

static void layout(mg_loop *s, const mg_model *m, mg_arena *a) {
    size_t n = (size_t)m->n_q, N = (size_t)m->n_joints, no = (size_t)m->n_out;
    size_t nz = 2 * n + N; /* room for the lag's states, used with a bandwidth only */
    s->Kp = mg_take(a, N); s->Kd = mg_take(a, N); s->z = mg_take(a, nz);
    s->th_prev = mg_take(a, N); s->thm = mg_take(a, N); s->zs = mg_take(a, nz); s->zt = mg_take(a, nz);
    s->ks = mg_take(a, 4 * nz); s->c = mg_take(a, nz); s->M = mg_take(a, n * n);
    s->Mn = mg_take(a, n * n); s->S = mg_take(a, n * n); s->h = mg_take(a, n);
    s->f = mg_take(a, n); s->tau = mg_take(a, N);
    s->mw = mg_take(a, (size_t)m->sz_w + 1); s->pw = mg_take(a, 4 * n * n + 2 * n);
    s->Jw = mg_take(a, no * n + no + no); s->miw = mg_take_int(a, (size_t)m->sz_iw + 1);
    s->rows = mg_take(a, 4 * n);
    s->fx = mg_take(a, (MG_LOOP_FRICTION + 3) * N);
    /* at init only: the static equilibrium the plant starts in (mg_equil.h), and its
       torques; last, so that init finds it at the end of the used workspace */
    mg_take(a, mg_equilibrium_work_size(m).n_real + N);
    mg_take_int(a, mg_equilibrium_work_size(m).n_int);
}

/* K and D are block diagonal per arm (and zero on the joints for K), mostly zero at many
 * modes: per column j of the n x n A, the rows [lo_j, hi_j) holding its nonzeros. Kept in
 * the real workspace (small integers are exact in a double; no integer workspace). */
static void row_ranges(int n, const mg_real *A, mg_real *lo, mg_real *hi) {
    int i, j;
    for (j = 0; j < n; ++j) {
        lo[j] = hi[j] = 0;
        for (i = 0; i < n; ++i)
            if (A[i + n * j] != MG_R(0.0)) { if (hi[j] == 0) lo[j] = i; hi[j] = i + 1; }
    }
}

/* y += alpha A x, A with its row ranges */
static void range_mv(int n, const mg_real *A, const mg_real *lo, const mg_real *hi,
                     mg_real alpha, const mg_real *x, mg_real *y) {
    int i, j;
    for (j = 0; j < n; ++j) {
        mg_real xj = alpha * x[j];
        for (i = (int)lo[j]; i < (int)hi[j]; ++i) y[i] += A[i + n * j] * xj;
    }
}

/* y += alpha (K xq + D xv) */
static void kd_mv(const mg_loop *s, mg_real alpha, const mg_real *xq, const mg_real *xv,
                  mg_real *y) {
    int n = s->n;
    range_mv(n, s->m->K, s->rows, s->rows + n, alpha, xq, y);
    range_mv(n, s->m->D, s->rows + 2 * n, s->rows + 3 * n, alpha, xv, y);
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

/* tanh(x) and its derivative 1 - tanh^2 from one exp of -2|x| (no overflow) */
static mg_real tanh_d(mg_real x, mg_real *d) {
    mg_real e = mg_exp(-MG_R(2.0) * (x < 0 ? -x : x)), t = (MG_R(1.0) - e) / (MG_R(1.0) + e);
    if (d) *d = MG_R(4.0) * e / ((MG_R(1.0) + e) * (MG_R(1.0) + e));
    return x < 0 ? -t : t;
}

mg_real mg_loop_friction(const mg_real *fr, mg_real w, mg_real *slope) {
    mg_real b = fr[0], c = fr[1], st = fr[2], vs = fr[3], vel = fr[4], r = w / vs, dt;
    mg_real e = mg_exp(-r * r), lev = c + (st - c) * e, t = tanh_d(w / vel, &dt);
    if (slope) *slope = b + lev * dt / vel - MG_R(2.0) * (st - c) * e * r / vs * t;
    return b * w + lev * t;
}

/* the joint torques the drives apply in the plant state z: the lag's states, else the
   (delayed) command */
static const mg_real *applied(const mg_loop *s, const mg_real *z) {
    return s->bandwidth > 0 ? z + 2 * s->n : s->fx + (MG_LOOP_FRICTION + 1) * s->N;
}

/* M(q) into Mo and the force f = B tau - h(q, v) - D v - K q, so that M qdd = f
   (tau: the applied torques less the joint friction) */
static int plant_force(mg_loop *s, const mg_real *z, mg_real *Mo, mg_real *f) {
    const mg_model *m = s->m;
    int n = s->n, i, st;
    const mg_real *arg[2];
    mg_real *res[1];
    arg[0] = z; arg[1] = z + n;
    res[0] = Mo;
    if ((st = mg_call(&m->mass, arg, res, s->miw, s->mw))) return st;
    res[0] = s->h;
    if ((st = mg_call(&m->bias, arg, res, s->miw, s->mw))) return st;
    for (i = 0; i < n; ++i) f[i] = -s->h[i];
    kd_mv(s, -MG_R(1.0), z, z + n, f);
    if (s->nz == 2 * n && !s->has_friction && !s->delay) {
        for (i = 0; i < s->N; ++i) f[i] += s->tau[i];
    } else {
        const mg_real *ta = applied(s, z);
        for (i = 0; i < s->N; ++i) {
            f[i] += ta[i];
            if (s->has_friction) f[i] -= mg_loop_friction(s->fx + MG_LOOP_FRICTION * i, z[n + i], NULL);
        }
    }
    return MG_OK;
}

/* y += alpha Df x: the joint friction's slopes at the step's start (W's friction part) */
static void fr_mv(const mg_loop *s, mg_real alpha, const mg_real *x, mg_real *y) {
    const mg_real *sl = s->fx + (MG_LOOP_FRICTION + 2) * s->N;
    int i;
    if (!s->has_friction) return;
    for (i = 0; i < s->N; ++i) y[i] += alpha * sl[i] * x[i];
}

/* One ROS34PW2 step of length hs from zs, in place. W = [[0, I], [-Mn^-1 K, -Mn^-1 D]]
 * with Mn = M(q) at the step's start: the stiff linear part exactly, Coriolis and the
 * configuration dependence of M left to the method's W-order. A stage system
 * (I - g hs W)(a, b) = (r_q, r_v) reduces to n x n: S b = Mn r_v - g hs K r_q,
 * a = r_q + g hs b, S = Mn + g hs D + (g hs)^2 K (symmetric positive definite), and
 * Mn r_v needs no inverse: with r = F(z_i) + hs W c, Mn r_v = Mn M(q_i)^-1 f(z_i)
 * - hs (K c_q + D c_v).
 * Joint friction adds its slopes Df at the step's start to W's D (S = Mn + g hs (D + Df)
 * + ...: stable under a steep smooth Coulomb term); a lag's states tau_a get W's exact
 * block -bandwidth I, their coupling into the accelerations left out of W (any W keeps
 * the order): (1 + g hs bw) k = bw (u - tau_a,i - hs c_a). */
static int ros_step(mg_loop *s, mg_real hs) {
    const mg_model *m = s->m;
    int n = s->n, nz = s->nz, N = s->N, i, j, l, st;
    mg_real gh = RG * hs, *k[4];
    for (i = 0; i < 4; ++i) k[i] = s->ks + nz * i;
    if ((st = plant_force(s, s->zs, s->Mn, s->f))) return st;
    for (i = 0; i < n * n; ++i) s->S[i] = s->Mn[i] + gh * m->D[i] + gh * gh * m->K[i];
    if (s->has_friction) {
        mg_real *sl = s->fx + (MG_LOOP_FRICTION + 2) * N, d;
        for (i = 0; i < N; ++i) {
            mg_loop_friction(s->fx + MG_LOOP_FRICTION * i, s->zs[n + i], &d);
            sl[i] = d > 0 ? d : MG_R(0.0); /* S stays positive definite */
            s->S[i + n * i] += gh * sl[i];
        }
    }
    if ((st = mg_chol(n, s->S))) return st;
    for (i = 0; i < 4; ++i) {
        mg_real *a = k[i], *b = k[i] + n;
        for (l = 0; l < nz; ++l) { s->zt[l] = s->zs[l]; s->c[l] = MG_R(0.0); }
        for (j = 0; j < i; ++j)
            for (l = 0; l < nz; ++l) {
                s->zt[l] += hs * RA[i][j] * k[j][l];
                s->c[l] += RGm[i][j] * k[j][l];
            }
        if (i == 0) {
            memcpy(b, s->f, sizeof(mg_real) * n);          /* Mn M(q)^-1 f = f */
        } else {
            if ((st = plant_force(s, s->zt, s->M, s->f))) return st;
            if ((st = mg_chol(n, s->M))) return st;
            mg_chol_solve(n, s->M, s->f);                  /* qdd at the stage */
            mg_gemv(n, n, MG_R(1.0), s->Mn, s->f, MG_R(0.0), b);
            kd_mv(s, -hs, s->c, s->c + n, b);
            fr_mv(s, -hs, s->c + n, b);
        }
        for (l = 0; l < n; ++l) a[l] = s->zt[n + l] + hs * s->c[n + l];   /* r_q */
        range_mv(n, m->K, s->rows, s->rows + n, -gh, a, b);
        mg_chol_solve(n, s->S, b);
        for (l = 0; l < n; ++l) a[l] += gh * b[l];
        if (nz > 2 * n) {   /* the lag: W's block -bw I, exactly */
            const mg_real *u = s->fx + (MG_LOOP_FRICTION + 1) * N, bw = s->bandwidth;
            for (l = 0; l < N; ++l)
                k[i][2 * n + l] = bw * (u[l] - s->zt[2 * n + l] - hs * s->c[2 * n + l]) /
                                  (MG_R(1.0) + gh * bw);
        }
    }
    for (i = 0; i < 4; ++i)
        for (l = 0; l < nz; ++l) s->zs[l] += hs * RB[i] * k[i][l];
    return MG_OK;
}

/* dz/dt of the plant with torque s->tau (the RK4 path, as before) */
static int plant_rhs(mg_loop *s, const mg_real *z, mg_real *f) {
    const mg_model *m = s->m;
    int n = s->n, N = s->N, i, st;
    const mg_real *q = z, *v = z + n;
    const mg_real *arg[2];
    mg_real *res[5];
    arg[0] = q; arg[1] = v;
    res[0] = s->M; res[1] = s->h; res[2] = s->Jw; res[3] = s->Jw + s->m->n_out;
    res[4] = s->Jw + s->m->n_out * (n + 1);
    if ((st = mg_call(&m->bundle, arg, res, s->miw, s->mw))) return st;
    if ((st = mg_chol(n, s->M))) return st;
    for (i = 0; i < n; ++i) f[n + i] = -s->h[i];
    mg_gemv(n, n, -MG_R(1.0), m->D, v, MG_R(1.0), f + n);
    mg_gemv(n, n, -MG_R(1.0), m->K, q, MG_R(1.0), f + n);
    if (s->nz == 2 * n && !s->has_friction && !s->delay) {
        for (i = 0; i < N; ++i) f[n + i] += s->tau[i];
    } else {
        const mg_real *ta = applied(s, z), *u = s->fx + (MG_LOOP_FRICTION + 1) * N;
        for (i = 0; i < N; ++i) {
            f[n + i] += ta[i];
            if (s->has_friction) f[n + i] -= mg_loop_friction(s->fx + MG_LOOP_FRICTION * i, v[i], NULL);
            if (s->nz > 2 * n) f[2 * n + i] = s->bandwidth * (u[i] - ta[i]);
        }
    }
    mg_chol_solve(n, s->M, f + n);
    for (i = 0; i < n; ++i) f[i] = v[i];
    return MG_OK;
}

static int rk4_step(mg_loop *s, mg_real hs) {
    int n2 = s->nz, i, st;
    mg_real *k1 = s->ks, *k2 = k1 + n2, *k3 = k2 + n2, *k4 = k3 + n2;
    if ((st = plant_rhs(s, s->zs, k1))) return st;
    for (i = 0; i < n2; ++i) s->zt[i] = s->zs[i] + MG_R(0.5) * hs * k1[i];
    if ((st = plant_rhs(s, s->zt, k2))) return st;
    for (i = 0; i < n2; ++i) s->zt[i] = s->zs[i] + MG_R(0.5) * hs * k2[i];
    if ((st = plant_rhs(s, s->zt, k3))) return st;
    for (i = 0; i < n2; ++i) s->zt[i] = s->zs[i] + hs * k3[i];
    if ((st = plant_rhs(s, s->zt, k4))) return st;
    for (i = 0; i < n2; ++i) s->zs[i] += hs / MG_R(6.0) * (k1[i] + MG_R(2.0) * k2[i] + MG_R(2.0) * k3[i] + k4[i]);
    return MG_OK;
}

/* A = L^-1 X L^-T for symmetric X, L lower triangular; row a buffer of n */
static void congruence(int n, const mg_real *L, const mg_real *X, mg_real *A, mg_real *row) {
    int i, j, r;
    for (j = 0; j < n; ++j) { /* A = L^-1 X, column by column (forward substitution) */
        mg_real *c = A + n * j;
        for (i = 0; i < n; ++i) c[i] = X[i + n * j];
        for (i = 0; i < n; ++i) {
            for (r = 0; r < i; ++r) c[i] -= L[i + n * r] * c[r];
            c[i] /= L[i + n * i];
        }
    }
    for (i = 0; i < n; ++i) { /* A <- A L^-T, row by row */
        for (j = 0; j < n; ++j) row[j] = A[i + n * j];
        for (j = 0; j < n; ++j) {
            for (r = 0; r < j; ++r) row[j] -= L[j + n * r] * row[r];
            row[j] /= L[j + n * j];
        }
        for (j = 0; j < n; ++j) A[i + n * j] = row[j];
    }
    for (j = 0; j < n; ++j) /* symmetrise against roundoff */
        for (i = j + 1; i < n; ++i) A[i + n * j] = A[j + n * i] = MG_R(0.5) * (A[i + n * j] + A[j + n * i]);
}

/* The modes of the plant linearised at q0 (joints free), from M(q0) = L L^T:
 * omega_i^2, phi_i the eigenpairs of L^-1 K L^-T, delta_i = phi_i^T L^-1 D L^-T phi_i the
 * modal damping. Sets
 *   rho   = omega_max + delta_max (delta_max the top eigenvalue of L^-1 D L^-T), a bound on
 *           the spectral radius, for the RK4 rule;
 *   wslow = the largest |s| of the slow modes, s the slowest root of
 *           s^2 + delta_i s + omega_i^2 (|s| = omega_i when underdamped). Slow: the
 *           lowest elastic mode, and every mode that rings for more than RING periods
 *           (|Re s| Ts RING < 1). */
static int plant_modes(mg_loop *s, mg_real *rho, mg_real *wslow) {
    const mg_model *m = s->m;
    int n = s->n, i, j, st;
    mg_real *L = s->pw, *A = L + n * n, *AD = A + n * n, *V = AD + n * n, *w = V + n * n;
    mg_real *row = w + n, wtop, dtop, w2low = -MG_R(1.0);
    const mg_real *arg[1];
    mg_real *res[1];
    arg[0] = s->z; res[0] = L;
    if ((st = mg_call(&m->mass, arg, res, s->miw, s->mw))) return st;
    if ((st = mg_chol(n, L))) return st;
    congruence(n, L, m->K, A, row);
    congruence(n, L, m->D, AD, row);
    if ((st = mg_sym_eig(n, A, w, V))) return st;
    wtop = w[n - 1] > 0 ? w[n - 1] : 0;
    *wslow = MG_R(0.0);
    for (i = 0; i < n; ++i) /* the lowest elastic mode: w2low (w's order not relied on) */
        if (w[i] > MG_RDF(1e-12, 1e-5) * wtop && (w2low < 0 || w[i] < w2low)) w2low = w[i];
    for (i = 0; i < n; ++i) {
        const mg_real *phi = V + n * i;
        mg_real w2 = w[i], dl = MG_R(0.0), om, sig, speed;
        if (!(w2 > MG_RDF(1e-12, 1e-5) * wtop)) continue;            /* a rigid mode (omega = 0) */
        for (j = 0; j < n; ++j) row[j] = MG_R(0.0);
        mg_gemv(n, n, MG_R(1.0), AD, phi, MG_R(0.0), row);
        for (j = 0; j < n; ++j) dl += phi[j] * row[j];
        if (dl < 0) dl = 0;
        om = mg_sqrt(w2);
        if (dl <= MG_R(2.0) * om) { sig = MG_R(0.5) * dl; speed = om; }             /* underdamped */
        else { sig = w2 / (MG_R(0.5) * dl + mg_sqrt(MG_R(0.25) * dl * dl - w2)); speed = sig; } /* slow root */
        if ((w2 == w2low || sig * s->Ts * RING < MG_R(1.0)) && speed > *wslow) *wslow = speed;
    }
    if ((st = mg_sym_eig(n, AD, row, V))) return st;   /* AD destroyed: its eigenvalues */
    dtop = row[n - 1] > 0 ? row[n - 1] : 0;
    s->omega_max = mg_sqrt(wtop);
    *rho = s->omega_max + dtop;
    return MG_OK;
}

int mg_loop_init(mg_loop *s, const mg_model *m, const mg_loop_params *p, const mg_real *theta0,
                 mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int) {
    mg_loop t;
    mg_arena a;
    int i, st;
    mg_real ns, rho, wslow;
    if (!s || !m || !p || !p->Kp || !p->Kd || !theta0 || !rwork || !iwork) return MG_E_ARG;
    if (!m->bundle.eval || !m->mass.eval || !m->bias.eval || !m->fk.eval ||
        m->bundle.sz_res > 5)
        return MG_E_ARG;
    if (!mg_all_finite(p->Kp, m->n_joints) || !mg_all_finite(p->Kd, m->n_joints) ||
        !mg_all_finite(&p->Ts, 1) || !mg_all_finite(&p->tau_max, 1) ||
        !mg_all_finite(&p->quantum, 1) || !mg_all_finite(&p->noise, 1) ||
        !mg_all_finite(theta0, m->n_joints))
        return MG_E_NONFINITE;
    if (!(p->Ts > 0) || p->tau_max < 0 || p->quantum < 0 || p->noise < 0) return MG_E_ARG;
    if (!mg_all_finite(&p->bandwidth, 1) ||
        (p->friction && !mg_all_finite(p->friction, MG_LOOP_FRICTION * m->n_joints)))
        return MG_E_NONFINITE;
    if (p->bandwidth < 0 || (p->delay != 0 && p->delay != 1)) return MG_E_ARG;
    if (p->friction)
        for (i = 0; i < m->n_joints; ++i) {
            const mg_real *fr = p->friction + MG_LOOP_FRICTION * i;
            if (fr[0] < 0 || fr[1] < 0 || fr[2] < 0 || !(fr[3] > 0) || !(fr[4] > 0))
                return MG_E_ARG;
        }
    a.r = rwork; a.i = iwork; a.cap_r = n_real; a.cap_i = n_int; a.used_r = a.used_i = 0;
    memset(&t, 0, sizeof t);
    layout(&t, m, &a);
    if (!mg_arena_ok(&a)) return MG_E_WORKSPACE;
    t.m = m; t.n = m->n_q; t.N = m->n_joints; t.Ts = p->Ts; t.tau_max = p->tau_max;
    t.quantum = p->quantum; t.k = 0;
    t.noise = p->noise;
    mg_rng_seed(&t.rng, p->seed);
    memcpy(t.Kp, p->Kp, sizeof(mg_real) * t.N);
    memcpy(t.Kd, p->Kd, sizeof(mg_real) * t.N);
    t.bandwidth = p->bandwidth; t.delay = p->delay; t.has_friction = p->friction != NULL;
    t.nz = 2 * t.n + (t.bandwidth > 0 ? t.N : 0);
    for (i = 0; i < 2 * t.n + t.N; ++i) t.z[i] = MG_R(0.0);
    for (i = 0; i < (MG_LOOP_FRICTION + 3) * t.N; ++i) t.fx[i] = MG_R(0.0);
    if (p->friction) memcpy(t.fx, p->friction, sizeof(mg_real) * MG_LOOP_FRICTION * t.N);
    memcpy(t.z, theta0, sizeof(mg_real) * t.N);
    {   /* at rest in the static equilibrium under gravity (q_e = 0 without gravity); the
           drives (the lag's states, the delay's buffer) hold its torques */
        mg_worksize eq = mg_equilibrium_work_size(m);
        mg_real *er = rwork + (a.used_r - eq.n_real - (size_t)t.N);
        if ((st = mg_equilibrium(m, theta0, t.z, er + eq.n_real, NULL, er, eq.n_real,
                                 iwork + (a.used_i - eq.n_int), eq.n_int)))
            return st;
        if (t.nz > 2 * t.n) memcpy(t.z + 2 * t.n, er + eq.n_real, sizeof(mg_real) * t.N);
        memcpy(t.fx + MG_LOOP_FRICTION * t.N, er + eq.n_real, sizeof(mg_real) * t.N);
    }
    row_ranges(t.n, m->K, t.rows, t.rows + t.n);
    row_ranges(t.n, m->D, t.rows + 2 * t.n, t.rows + 3 * t.n);
    if ((st = plant_modes(&t, &rho, &wslow))) return st;
    if (t.bandwidth > wslow) wslow = t.bandwidth; /* the lag's response resolved too */
    t.omega_slow = wslow;
    ns = mg_ceil(t.Ts * wslow / Y_SLOW);
    if (!(ns <= MG_LOOP_MAX_SUB)) return MG_E_ARG;
    t.nsub_ros = ns < 1 ? 1 : (int)ns;
    if (t.bandwidth > rho) rho = t.bandwidth;
    ns = mg_ceil(t.Ts * rho / MG_R(0.5));        /* RK4: h rho <= 0.5, well inside its region */
    t.nsub_rk4 = ns <= MG_LOOP_MAX_SUB ? (ns < 1 ? 1 : (int)ns) : 0;  /* 0: unavailable */
    t.integrator = MG_LOOP_ROS34PW2;
    t.nsub = t.nsub_ros;
    *s = t;
    return MG_OK;
}

int mg_loop_set_integrator(mg_loop *s, int integrator, int nsub) {
    int rule;
    if (!s || !s->m) return MG_E_ARG;
    if (integrator != MG_LOOP_ROS34PW2 && integrator != MG_LOOP_RK4) return MG_E_ARG;
    if (nsub < 0 || nsub > MG_LOOP_MAX_SUB) return MG_E_ARG;
    rule = integrator == MG_LOOP_RK4 ? s->nsub_rk4 : s->nsub_ros;
    if (nsub == 0 && rule == 0) return MG_E_ARG;
    s->integrator = integrator;
    s->nsub = nsub ? nsub : rule;
    return MG_OK;
}

int mg_loop_substeps(const mg_loop *s) {
    return s ? s->nsub : -1;
}

int mg_loop_applied(const mg_loop *s, mg_real *tau) {
    if (!s || !s->m || !tau) return MG_E_ARG;
    memcpy(tau, s->bandwidth > 0 ? s->z + 2 * s->n
                                 : (s->delay ? s->fx + MG_LOOP_FRICTION * s->N : s->tau),
           sizeof(mg_real) * s->N);
    return MG_OK;
}

int mg_loop_state(const mg_loop *s, mg_real *q, mg_real *v) {
    if (!s || !s->m) return MG_E_ARG;
    if (q) memcpy(q, s->z, sizeof(mg_real) * s->n);
    if (v) memcpy(v, s->z + s->n, sizeof(mg_real) * s->n);
    return MG_OK;
}

/* splitmix64 (Steele, Lea & Flood) fills the xoshiro256** state: never all zero */
static uint64_t splitmix64(uint64_t *x) {
    uint64_t z = (*x += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

void mg_rng_seed(mg_rng *g, uint64_t seed) {
    int i;
    if (!g) return;
    for (i = 0; i < 4; ++i) g->s[i] = splitmix64(&seed);
    g->spare = MG_R(0.0);
    g->has_spare = 0;
}

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

uint64_t mg_rng_next(mg_rng *g) { /* xoshiro256** 1.0 */
    uint64_t *s = g->s, r = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0]; s[3] ^= s[1]; s[1] ^= s[2]; s[0] ^= s[3];
    s[2] ^= t; s[3] = rotl(s[3], 45);
    return r;
}

/* Box-Muller on the top 53 bits: u1 in (0, 1] (log finite), u2 in [0, 1) */
mg_real mg_rng_normal(mg_rng *g) {
    mg_real u1, u2, r, a;
    if (g->has_spare) { g->has_spare = 0; return g->spare; }
    u1 = (mg_real)((mg_rng_next(g) >> 11) + 1) * MG_R(1.1102230246251565404e-16);
    u2 = (mg_real)(mg_rng_next(g) >> 11) * MG_R(1.1102230246251565404e-16);
    r = mg_sqrt(-MG_R(2.0) * mg_log(u1));
    a = MG_R(6.283185307179586) * u2;
    g->spare = r * mg_sin(a);
    g->has_spare = 1;
    return r * mg_cos(a);
}

int mg_rng_normals(uint64_t seed, mg_real *out, long n) {
    mg_rng g;
    long i;
    if (!out || n < 0) return MG_E_ARG;
    mg_rng_seed(&g, seed);
    for (i = 0; i < n; ++i) out[i] = mg_rng_normal(&g);
    return MG_OK;
}

static mg_real quantise(mg_real x, mg_real qn) {
    return qn > 0 ? qn * mg_floor(x / qn + MG_R(0.5)) : x;
}

int mg_loop_step(mg_loop *s, const mg_real *tau_ff, const mg_real *theta_d,
                 const mg_real *thetad_d, mg_real *tau, mg_real *p_tip, mg_real *q) {
    const mg_model *m;
    int n, N, i, j, st;
    mg_real hs;
    mg_rng rng;
    const mg_real *arg[1];
    mg_real *res[1];
    if (!s || !s->m || !tau_ff || !theta_d || !thetad_d || !tau) return MG_E_ARG;
    m = s->m; n = s->n; N = s->N;
    if (!mg_all_finite(tau_ff, N) || !mg_all_finite(theta_d, N) ||
        !mg_all_finite(thetad_d, N))
        return MG_E_NONFINITE;
    rng = s->rng; /* advanced on a copy, committed with the state */
    for (i = 0; i < N; ++i) {
        mg_real thm, thdm, t;
        thm = s->noise > 0 ? quantise(s->z[i] + s->noise * mg_rng_normal(&rng), s->quantum)
                           : quantise(s->z[i], s->quantum);
        s->thm[i] = thm;
        if (s->quantum > 0 || s->noise > 0)
            thdm = s->k == 0 ? MG_R(0.0) : (thm - s->th_prev[i]) / s->Ts;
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
    {   /* the drive's input over this period: the command, or the last one (delay) */
        mg_real *prev = s->fx + MG_LOOP_FRICTION * N, *u = prev + N;
        memcpy(u, s->delay ? prev : s->tau, sizeof(mg_real) * N);
    }
    /* sub-steps into zs; the state is committed only if every stage succeeded */
    hs = s->Ts / s->nsub;
    memcpy(s->zs, s->z, sizeof(mg_real) * s->nz);
    for (j = 0; j < s->nsub; ++j) {
        st = s->integrator == MG_LOOP_RK4 ? rk4_step(s, hs) : ros_step(s, hs);
        if (st) return st;
    }
    if (!mg_all_finite(s->zs, s->nz)) return MG_E_DIVERGED;
    if (p_tip) memcpy(p_tip, s->pw, sizeof(mg_real) * m->n_out);
    if (q) memcpy(q, s->z, sizeof(mg_real) * n);
    memcpy(s->th_prev, s->thm, sizeof(mg_real) * N);
    s->rng = rng;
    memcpy(tau, s->tau, sizeof(mg_real) * N);
    memcpy(s->z, s->zs, sizeof(mg_real) * s->nz);
    if (s->delay) memcpy(s->fx + MG_LOOP_FRICTION * N, s->tau, sizeof(mg_real) * N);
    s->k += 1;
    return MG_OK;
}
