/* fuzz_steps.c - seeded random driver for every runtime_c step API: no crash, no NaN out, a
 * documented status for every input.
 *
 *   fuzz_steps SECONDS [ITERATIONS [SEED [EPISODE]]]
 *
 * Runs random episodes - one API, a few bad init calls, one real init, then a sequence
 * of calls whose inputs are valid, random, extreme (+-1e300, 1e-300, denormals, DBL_MAX),
 * NaN/inf in one position, NULL, or go bad and then valid again - until SECONDS (CPU or
 * wall time; 0: no limit) or ITERATIONS episodes (0: no limit), whichever comes first.
 * EPISODE replays only that episode of the run (a failure prints its number). Linked
 * with the generated thesis-3dof, single-link and clamped-beam models; built strict and
 * under ASan/UBSan by tests/test_fuzz.py. Properties checked on every call:
 *
 *  - the status is a documented one (0..7), and the one the contract names when the
 *    input has exactly one defect (NULL -> MG_E_ARG, NaN/inf -> MG_E_NONFINITE, short
 *    workspace -> MG_E_WORKSPACE, parameter out of range -> MG_E_ARG); a step whose
 *    inputs are all finite and present never blames them (no ARG, no NONFINITE);
 *  - status 0: every output (and the inverse's state) is finite;
 *  - error: every output is unchanged (pre-filled with a byte pattern), the state is
 *    unchanged (mg_mtip_state), an init leaves the caller's struct untouched, and a
 *    pre-check failure (NULL, NaN, short workspace) writes nothing into the workspace;
 *  - recovery: every successful call is replayed on a twin instance that never saw
 *    the failed calls (other workspace, other garbage in it, the unwrapped model); both
 *    must agree bit for bit (outputs, state, inner-outer counters), so an error may not
 *    have touched the state, hidden parts included, and no result may depend on
 *    uninitialised workspace;
 *  - nothing outside the caller's memory is touched: every workspace, input and output
 *    array is exactly as large as the size query says, with guard bytes on both sides
 *    that are checked after each call (and poisoned for ASan: a read there aborts).
 * Some episodes run on a copy of the descriptor whose functions fail (return 1) or
 * return NaN/inf now and then (MG_E_MODEL and the error paths mid-step); some use a
 * descriptor without the closed-form IK (Newton path) or an incomplete one. APIs: the
 * four inverses stepped by mg_mtip_step (mg_mtip_init, mg_mtip_init_modal, mg_io_init,
 * mg_io_init_modal), mg_rigid_*, mg_loop_*, mg_damping and mg_simulate.
 * Ends with per-API call and status counts, the failed checks by kind, and the line
 * "N passed, N failed" (calls whose every property held / calls with a violation);
 * exit 1 on any failure. */
#include <float.h>
#include <stdarg.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "thesis_3dof_model.h"
#include "single_link_model.h"
#include "clamped_beam_model.h"
#include "mg_loop.h"
#include "mg_mtip.h"
#include "mg_rigid.h"
#include "mg_sim.h"

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/asan_interface.h>
#define POISON(p, n) ASAN_POISON_MEMORY_REGION((p), (n))
#define UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION((p), (n))
#else
#define POISON(p, n) ((void)(p), (void)(n))
#define UNPOISON(p, n) ((void)(p), (void)(n))
#endif

#define MAXN 8
#define MAXQ 16
#define GB 64            /* guard bytes on each side of every buffer */
#define GUARD 0xA5
#define SENT 0x5C        /* output pre-fill */
#define STRUCT_SENT 0x3C /* init: caller's struct pre-fill */

/* ------------------------------------------------------------------ bookkeeping */

enum { A_DAMPING, A_MTIP_INIT, A_MODAL_INIT, A_IO_INIT, A_IO_MODAL_INIT, A_MTIP_STEP,
       A_MODAL_STEP, A_IO_STEP, A_IO_MODAL_STEP, A_RIGID_INIT, A_RIGID_STEP, A_LOOP_INIT,
       A_LOOP_STEP, A_SIMULATE, A_COUNT };
static const char *API[A_COUNT] = {"mg_damping", "mg_mtip_init", "mg_mtip_init_modal",
                                   "mg_io_init", "mg_io_init_modal", "mg_mtip_step full",
                                   "mg_mtip_step modal", "mg_mtip_step io",
                                   "mg_mtip_step io-modal", "mg_rigid_init", "mg_rigid_step",
                                   "mg_loop_init", "mg_loop_step", "mg_simulate"};
static long calls[A_COUNT], stats[A_COUNT][10], n_pass, n_fail, n_twin, n_faults, n_episodes;
static long episode;
static unsigned long long ep_seed;
static int call_bad; /* a property of the current call failed */
static const char *cur_model = "";
static double g_fault_rate; /* probability that a wrapped model function misbehaves */

/* failures by kind (the message format) and API, for the summary */
static const char *kinds[64];
static int kind_api[64];
static long kind_count[64];
static int n_kinds;

static void fail(int api, const char *fmt, ...) {
    va_list ap;
    int k;
    for (k = 0; k < n_kinds; ++k)
        if (kinds[k] == fmt && kind_api[k] == api) break;
    if (k == n_kinds && n_kinds < 64) { kinds[k] = fmt; kind_api[k] = api; ++n_kinds; }
    if (k < 64) ++kind_count[k];
    if (n_fail < 40) {
        if (!call_bad)
            printf("FAIL episode %ld (seed %llu) %s on %s%s:\n", episode, ep_seed, API[api],
                   cur_model, g_fault_rate > 0 ? " (model faults on)" : "");
        printf("    ");
        va_start(ap, fmt);
        vprintf(fmt, ap);
        va_end(ap);
        printf("\n");
    }
    call_bad = 1;
}

static void begin_call(void) { call_bad = 0; }
static void end_call(void) {
    if (call_bad) ++n_fail; else ++n_pass;
}

/* ------------------------------------------------------------------ random numbers */

static unsigned long long rs = 88172645463325252ULL;
static unsigned long long rnext(void) {
    rs ^= rs >> 12; rs ^= rs << 25; rs ^= rs >> 27;
    return rs * 2685821657736338717ULL;
}
static double runif(void) { return (double)(rnext() >> 11) * (1.0 / 9007199254740992.0); }
static int rint_(int n) { return (int)(runif() * n); }
static double rrange(double a, double b) { return a + (b - a) * runif(); }
static double rlog(double lo, double hi) { return pow(10.0, rrange(lo, hi)); }

static double special(void) {
    switch (rint_(16)) {
    case 0: return NAN;
    case 1: return -NAN;
    case 2: return INFINITY;
    case 3: return -INFINITY;
    case 4: return 1e300;
    case 5: return -1e300;
    case 6: return 1e-300;
    case 7: return -1e-300;
    case 8: return 4.9406564584124654e-324; /* smallest denormal */
    case 9: return -DBL_MIN / 3;            /* a negative denormal */
    case 10: return DBL_MAX;
    case 11: return -DBL_MAX;
    case 12: return 0.0;
    case 13: return -0.0;
    case 14: return (rint_(2) ? 1 : -1) * rlog(30, 300);
    default: return (rint_(2) ? 1 : -1) * rlog(-320, -300);
    }
}
static double nonfinite(void) {
    switch (rint_(4)) {
    case 0: return NAN;
    case 1: return -NAN;
    case 2: return INFINITY;
    default: return -INFINITY;
    }
}
static double extreme_finite(void) {
    double x;
    do x = special(); while (!isfinite(x));
    return x;
}

/* ------------------------------------------------------------------ guarded buffers */

typedef struct { unsigned char *raw; size_t bytes; } gbuf;
static gbuf *live[64];
static int nlive;

static void *gb_new(gbuf *g, size_t bytes, int fill) {
    g->raw = malloc(bytes + 2 * GB);
    if (!g->raw) { fprintf(stderr, "out of memory\n"); exit(2); }
    g->bytes = bytes;
    memset(g->raw, GUARD, GB);
    memset(g->raw + GB, fill, bytes);
    memset(g->raw + GB + bytes, GUARD, GB);
    POISON(g->raw, GB);
    POISON(g->raw + GB + bytes, GB);
    if (nlive < 64) live[nlive++] = g;
    return g->raw + GB;
}
static double *gb_d(gbuf *g, size_t n, int fill) { return (double *)gb_new(g, n * sizeof(double), fill); }
static mg_int *gb_i(gbuf *g, size_t n, int fill) { return (mg_int *)gb_new(g, n * sizeof(mg_int), fill); }

static int bytes_are(const unsigned char *p, size_t n, int b) {
    size_t i;
    for (i = 0; i < n; ++i)
        if (p[i] != (unsigned char)b) return 0;
    return 1;
}
static int gb_guard_ok(gbuf *g) {
    int ok;
    UNPOISON(g->raw, GB);
    UNPOISON(g->raw + GB + g->bytes, GB);
    ok = bytes_are(g->raw, GB, GUARD) && bytes_are(g->raw + GB + g->bytes, GB, GUARD);
    POISON(g->raw, GB);
    POISON(g->raw + GB + g->bytes, GB);
    return ok;
}
static void gb_free(gbuf *g) {
    int i;
    UNPOISON(g->raw, g->bytes + 2 * GB);
    free(g->raw);
    for (i = 0; i < nlive; ++i)
        if (live[i] == g) { live[i] = live[--nlive]; break; }
}
static void check_guards(int api) {
    int i;
    for (i = 0; i < nlive; ++i)
        if (!gb_guard_ok(live[i])) fail(api, "wrote outside a caller's buffer (buffer %d)", (int)(i));
}

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* ------------------------------------------------------------------ models */

typedef struct { const mg_model *m; const char *name; double centre[MAXN]; } model_ref;
static model_ref MODELS[3];

/* a copy of the descriptor whose functions can be made to fail */
static const mg_model *g_real;
static mg_model g_wrapped;

static int faulty(int rc, double **res, int n_res) {
    int j;
    if (g_fault_rate <= 0 || runif() >= g_fault_rate) return rc;
    ++n_faults;
    switch (rint_(3)) {
    case 0: return 1;
    case 1:
        for (j = 0; j < n_res; ++j)
            if (res[j]) res[j][0] = NAN;
        return rc;
    default:
        j = rint_(n_res);
        if (res[j]) res[j][0] = rint_(2) ? INFINITY : -NAN;
        return rc;
    }
}
#define WRAP(slot)                                                                          \
    static int w_##slot(const double **arg, double **res, mg_int *iw, double *w, int mem) { \
        return faulty(g_real->slot.eval(arg, res, iw, w, mem), res, g_real->slot.n_out);     \
    }
WRAP(fk) WRAP(jac) WRAP(jdot) WRAP(jdot_qd) WRAP(mass) WRAP(coriolis) WRAP(bias) WRAP(bundle)
WRAP(rigid_fk) WRAP(rigid_jac) WRAP(rigid_jdot_qd) WRAP(rigid_mass) WRAP(rigid_coriolis)
WRAP(rigid_ik)

static const mg_model *wrap(const mg_model *real) {
    g_real = real;
    g_fault_rate = 0;
    g_wrapped = *real;
#define W(slot) if (real->slot.eval) g_wrapped.slot.eval = w_##slot;
    W(fk) W(jac) W(jdot) W(jdot_qd) W(mass) W(coriolis) W(bias) W(bundle) W(rigid_fk)
    W(rigid_jac) W(rigid_jdot_qd) W(rigid_mass) W(rigid_coriolis) W(rigid_ik)
#undef W
    return &g_wrapped;
}

/* the model's own functions, for building valid samples */
static double fw[8192];
static mg_int fiw[256];
static void call_fn(const mg_function *f, const double *a0, const double *a1, double *r0) {
    const double *arg[2];
    double *res[5] = {0, 0, 0, 0, 0};
    arg[0] = a0; arg[1] = a1; res[0] = r0;
    if (f->eval(arg, res, fiw, fw, 0)) { fprintf(stderr, "%s failed\n", f->name); exit(2); }
}

/* a smooth joint path theta(t) = c + A sin(w t + ph), and the rigid tip along it */
typedef struct { double c[MAXN], A[MAXN], w[MAXN], ph[MAXN]; } traj_t;

static void traj_new(traj_t *tr, const model_ref *mr, double amp) {
    int i;
    for (i = 0; i < mr->m->n_joints; ++i) {
        tr->c[i] = mr->centre[i] + rrange(-0.1, 0.1);
        tr->A[i] = amp * runif();
        tr->w[i] = rrange(0.5, 8);
        tr->ph[i] = rrange(0, 6.283);
    }
}
static void traj_theta(const traj_t *tr, int N, double t, double *th, double *thd, double *thdd) {
    int i;
    for (i = 0; i < N; ++i) {
        double a = tr->w[i] * t + tr->ph[i];
        th[i] = tr->c[i] + tr->A[i] * sin(a);
        thd[i] = tr->A[i] * tr->w[i] * cos(a);
        thdd[i] = -tr->A[i] * tr->w[i] * tr->w[i] * sin(a);
    }
}
static void traj_tip(const mg_model *m, const traj_t *tr, double t, double *p, double *pd,
                     double *pdd) {
    int N = m->n_joints, no = m->n_out, i, j;
    double th[MAXN], thd[MAXN], thdd[MAXN], J[MAXN * MAXN], jd[MAXN];
    traj_theta(tr, N, t, th, thd, thdd);
    call_fn(&m->rigid_fk, th, NULL, p);
    call_fn(&m->rigid_jac, th, NULL, J);
    call_fn(&m->rigid_jdot_qd, th, thd, jd);
    for (i = 0; i < no; ++i) {
        pd[i] = 0; pdd[i] = jd[i];
        for (j = 0; j < N; ++j) { pd[i] += J[i + no * j] * thd[j]; pdd[i] += J[i + no * j] * thdd[j]; }
    }
}

/* ------------------------------------------------------------------ checks */

static void count(int api, int st) {
    ++calls[api];
    ++stats[api][st >= 0 && st <= MG_E_ITERATION ? st : 9];
    if (!(st >= 0 && st <= MG_E_ITERATION)) fail(api, "undocumented status %d", (int)(st));
}
/* want: a status, or -1 for any (all inputs finite and present: then neither
 * MG_E_NONFINITE nor MG_E_ARG, which name the caller's input, may come back) */
static void expect(int api, int st, int want, const char *what) {
    if (want >= 0 && st != want)
        fail(api, "%s: status %d (%s), expected %d (%s)", what, st, mg_status_str(st), want,
             mg_status_str(want));
    if (want < 0 && (st == MG_E_NONFINITE || st == MG_E_ARG) &&
        (api == A_MTIP_STEP || api == A_MODAL_STEP || api == A_IO_STEP ||
         api == A_IO_MODAL_STEP || api == A_RIGID_STEP || api == A_LOOP_STEP))
        fail(api, "status %d (%s) although every input was finite and present", st,
             mg_status_str(st));
}

/* input vector of n entries: mode 0 valid, 1 one non-finite entry, 2 one extreme
 * finite entry, 3 all extreme finite, 4 moderate random; returns 1 if non-finite */
static int gen_vec(double *x, const double *valid, int n, int mode) {
    int i, k = rint_(n > 0 ? n : 1);
    for (i = 0; i < n; ++i) x[i] = valid[i];
    if (n == 0) return 0;
    switch (mode) {
    case 1: x[k] = nonfinite(); return 1;
    case 2: x[k] = extreme_finite(); break;
    case 3: for (i = 0; i < n; ++i) x[i] = extreme_finite(); break;
    case 4: for (i = 0; i < n; ++i) x[i] = rrange(-1, 1) * rlog(-3, 4); break;
    default: break;
    }
    return 0;
}

/* ------------------------------------------------------------------ mg_damping */

static void ep_damping(const model_ref *mr) {
    const mg_model *m = mr->m;
    int n = m->n_q, N = m->n_joints, i, st, want = -1, pre = 0;
    size_t nw = (size_t)(2 * n * n + n);
    gbuf gD, gw;
    double d = rrange(0, 0.05), zeta = 0, rigid = rrange(0, 0.1), *D, *w;
    const mg_model *mm = m;
    int r = rint_(13);
    if (rint_(2)) { zeta = rrange(0, 0.2); d = 0; }
    switch (r) {
    case 0: nw = (size_t)rint_((int)nw); want = MG_E_WORKSPACE; pre = 1; break;
    case 1: d = nonfinite(); want = MG_E_NONFINITE; pre = 1; break;
    case 2: zeta = nonfinite(); want = MG_E_NONFINITE; pre = 1; break;
    case 3: rigid = nonfinite(); want = MG_E_NONFINITE; pre = 1; break;
    case 4: d = -rlog(-300, 3); want = MG_E_ARG; pre = 1; break;
    case 5: rigid = -rlog(-300, 3); want = MG_E_ARG; pre = 1; break;
    case 6: d = extreme_finite(); zeta = extreme_finite(); rigid = extreme_finite(); break;
    case 10: /* so large that D would overflow */
        if (rint_(2)) { d = DBL_MAX / rrange(1, 2); zeta = 0; } else zeta = DBL_MAX / rrange(1, 2);
        want = MG_E_ARG; pre = 1;
        break;
    case 7: mm = NULL; want = MG_E_ARG; pre = 1; break;
    default: break;
    }
    D = gb_d(&gD, (size_t)(n * n), SENT);
    w = gb_d(&gw, nw, 0x11);
    begin_call();
    st = mg_damping(mm, d, zeta, rigid, r == 8 ? NULL : D, r == 9 ? NULL : w, nw);
    if (r == 8 || r == 9) { want = MG_E_ARG; pre = 1; }
    count(A_DAMPING, st);
    expect(A_DAMPING, st, want, "one defect");
    check_guards(A_DAMPING);
    if (st == 0) {
        if (!all_finite(D, n * n)) fail(A_DAMPING, "status 0 but D not finite");
        for (i = 0; i < N; ++i)
            if (D[i + n * i] != rigid) fail(A_DAMPING, "D_rr != rigid I at %d", (int)(i));
    } else {
        if (!bytes_are((unsigned char *)D, gD.bytes, SENT)) fail(A_DAMPING, "error but D written (status %d)", (int)(st));
        if (pre && !bytes_are((unsigned char *)w, gw.bytes, 0x11))
            fail(A_DAMPING, "pre-check error but work written (status %d)", (int)(st));
    }
    end_call();
    gb_free(&gD); gb_free(&gw);
}

/* ------------------------------------------------------------------ mg_mtip, mg_io */

/* the four inverses stepped by mg_mtip_step: modified tip (full, modal) and inner-outer
 * (full, modal) */
enum { K_FULL, K_MODAL, K_IO, K_IO_MODAL };
static const int INIT_API[4] = {A_MTIP_INIT, A_MODAL_INIT, A_IO_INIT, A_IO_MODAL_INIT};
static const int STEP_API[4] = {A_MTIP_STEP, A_MODAL_STEP, A_IO_STEP, A_IO_MODAL_STEP};

typedef struct {
    mg_mtip_params p;
    mg_mtip_modal_params mp;
    mg_io_params io;
} inv_params;

static int inv_init(int kind, mg_mtip *s, const mg_model *m, const inv_params *ip, int null_par,
                    const double *th, double *rw, size_t nr, mg_int *iw, size_t ni) {
    switch (kind) {
    case K_FULL: return mg_mtip_init(s, m, null_par ? NULL : &ip->p, th, rw, nr, iw, ni);
    case K_MODAL: return mg_mtip_init_modal(s, m, null_par ? NULL : &ip->mp, th, rw, nr, iw, ni);
    case K_IO: return mg_io_init(s, m, null_par ? NULL : &ip->io, th, rw, nr, iw, ni);
    default:
        return mg_io_init_modal(s, m, null_par == 1 ? NULL : &ip->io,
                                null_par == 2 ? NULL : &ip->mp, th, rw, nr, iw, ni);
    }
}

static void set_lambda(inv_params *ip, double x) { ip->p.lambda = ip->mp.lambda = ip->io.lambda = x; }
static void set_Ts(inv_params *ip, double x) { ip->p.Ts = ip->mp.Ts = ip->io.Ts = x; }

/* one init call with exactly one defect (or none: the control case) */
static void inv_bad_init(const model_ref *mr, const mg_model *m, int kind, mg_worksize ws) {
    int api = INIT_API[kind], N = m->n_joints, n = m->n_q, i, st, null_par = 0;
    int modal = kind == K_MODAL || kind == K_IO_MODAL, io = kind >= K_IO;
    int want = MG_E_ARG, pre = 1, r = rint_(20);
    mg_mtip s;
    inv_params ip;
    gbuf grw, giw, gth, gD, gts;
    double *rw, *th, *D, *ts;
    mg_int *iw;
    size_t nr = ws.n_real, ni = ws.n_int;
    mg_model bad = *m;
    const mg_model *mm = m;
    if (r == 5) { nr = (size_t)rint_((int)ws.n_real); want = MG_E_WORKSPACE; }
    if (r == 6) { ni = (size_t)rint_((int)ws.n_int); want = MG_E_WORKSPACE; }
    rw = gb_d(&grw, nr, 0x21);
    iw = gb_i(&giw, ni, 0x22);
    th = gb_d(&gth, (size_t)N, 0);
    D = gb_d(&gD, (size_t)(n * n), 0);
    ts = gb_d(&gts, (size_t)N, 0);
    for (i = 0; i < N; ++i) th[i] = ts[i] = mr->centre[i];
    for (i = 0; i < n * n; ++i) D[i] = 0;
    for (i = 0; i < n; ++i) D[i + n * i] = 0.01;
    ip.p.mu = 0.75; ip.p.lambda = 30; ip.p.D = D; ip.p.Ts = 1e-3;
    ip.mp.mu = 0.75; ip.mp.lambda = 30; ip.mp.Ts = 1e-3; ip.mp.damping = 0.03; ip.mp.zeta = 0;
    ip.mp.joint_damping = 0.01; ip.mp.theta_star = ts;
    ip.io.lambda = 30; ip.io.Ts = 1e-3; ip.io.D = D; ip.io.sigma_min = 0.05; ip.io.delta = 1e-6;
    switch (r) {
    case 0: break;                                   /* NULL s, below */
    case 1: mm = NULL; break;
    case 2: null_par = kind == K_IO_MODAL ? 1 + rint_(2) : 1; break;
    case 3:
        if (modal) ip.mp.theta_star = NULL;
        else ip.p.D = ip.io.D = NULL;
        break;
    case 4: break;                                   /* NULL theta0 */
    case 5: case 6: break;
    case 7: /* mu: ignored by the inner-outer inverses (the true tip, mu = 1) */
        ip.p.mu = ip.mp.mu = rint_(2) ? nonfinite() : (rint_(2) ? -rlog(-300, 0) : 1 + rlog(-12, 300));
        want = isfinite(ip.p.mu) ? MG_E_ARG : MG_E_NONFINITE;
        if (rint_(4) == 0) { ip.p.mu = ip.mp.mu = rint_(2) ? 0.0 : -0.0; want = MG_E_ARG; }
        if (io) want = MG_OK, pre = 0;
        break;
    case 8: set_lambda(&ip, rint_(2) ? nonfinite() : -rlog(-300, 3) * rint_(2));
        want = isfinite(ip.p.lambda) ? MG_E_ARG : MG_E_NONFINITE;
        break;
    case 9: set_Ts(&ip, rint_(2) ? nonfinite() : -rlog(-300, 3) * rint_(2));
        want = isfinite(ip.p.Ts) ? MG_E_ARG : MG_E_NONFINITE;
        break;
    case 10: th[rint_(N)] = nonfinite(); want = MG_E_NONFINITE; break;
    case 11:
        if (modal) ts[rint_(N)] = nonfinite();
        else D[rint_(n * n)] = nonfinite();
        want = MG_E_NONFINITE;
        break;
    case 12:
        switch (rint_(4)) {
        case 0: bad.n_out = bad.n_joints + 1; break;
        case 1: bad.bundle.eval = NULL; break;
        case 2: bad.jdot.eval = NULL; break;
        default: bad.rigid_mass.eval = NULL; break;
        }
        mm = &bad;
        break;
    case 13: /* modal damping out of range or not finite */
        if (modal) {
            double *q = rint_(3) == 0 ? &ip.mp.damping : (rint_(2) ? &ip.mp.zeta : &ip.mp.joint_damping);
            *q = rint_(2) ? nonfinite() : -rlog(-300, 3);
            want = isfinite(*q) ? MG_E_ARG : MG_E_NONFINITE;
        } else want = MG_OK, pre = 0;
        break;
    case 14: /* modal damping so large that D_ee overflows */
        if (modal) { ip.mp.damping = DBL_MAX / rrange(1, 2); ip.mp.zeta = 0; pre = 0; }
        else want = MG_OK, pre = 0;
        break;
    case 15: case 16: /* inner-outer: sigma_min, delta */
        if (io) {
            double *q = r == 15 ? &ip.io.sigma_min : &ip.io.delta;
            *q = rint_(2) ? nonfinite() : -rlog(-300, 3) * (r == 15 ? rint_(2) : 1);
            want = isfinite(*q) ? MG_E_ARG : MG_E_NONFINITE;
        } else want = MG_OK, pre = 0;
        break;
    default: /* a valid init: the control case of this batch */
        want = MG_OK; pre = 0;
        break;
    }
    memset(&s, STRUCT_SENT, sizeof s);
    begin_call();
    st = inv_init(kind, r == 0 ? NULL : &s, mm, &ip, null_par, r == 4 ? NULL : th, rw, nr, iw, ni);
    count(api, st);
    expect(api, st, want, "init with one defect");
    check_guards(api);
    if (st != MG_OK) {
        if (!bytes_are((unsigned char *)&s, sizeof s, STRUCT_SENT))
            fail(api, "error but the caller's struct was written (status %d)", (int)(st));
        if (pre && (!bytes_are((unsigned char *)rw, grw.bytes, 0x21) ||
                    !bytes_are((unsigned char *)iw, giw.bytes, 0x22)))
            fail(api, "pre-check error but the workspace was written (status %d)", (int)(st));
    }
    end_call();
    gb_free(&gts); gb_free(&gD); gb_free(&gth); gb_free(&giw); gb_free(&grw);
}

typedef struct {
    mg_mtip s;
    gbuf grw, giw;
    double *rw;
    mg_int *iw;
} mtip_inst;

static void ep_inverse(const model_ref *mr, int kind) {
    const mg_model *real = mr->m, *m = wrap(real);
    int api_i = INIT_API[kind], api = STEP_API[kind];
    int N = m->n_joints, n = m->n_q, no = m->n_out, i, k, L, st, st2, streak = 0, faults;
    mg_worksize ws = mg_mtip_work_size(m);
    mtip_inst *a = malloc(sizeof *a), *b = malloc(sizeof *b);
    inv_params ip;
    gbuf gth, gD, gts, gin[3], gout[4], gout2[4];
    double *th, *D, *ts, *in[3], *out[4], *out2[4], dw[3 * MAXQ * MAXQ];
    double q0[MAXQ], v0[MAXQ], q1[MAXQ], v1[MAXQ], q2[MAXQ], v2[MAXQ];
    double vp[MAXN], vpd[MAXN], vpdd[MAXN], Ts;
    traj_t tr;
    if (!a || !b) exit(2);
    for (k = rint_(4); k > 0; --k) inv_bad_init(mr, m, kind, ws);
    /* the real init, mostly sensible parameters, sometimes extreme valid ones */
    traj_new(&tr, mr, rint_(4) ? 0.3 : 1.5);
    th = gb_d(&gth, (size_t)N, 0);
    D = gb_d(&gD, (size_t)(n * n), 0);
    ts = gb_d(&gts, (size_t)N, 0);
    traj_theta(&tr, N, 0.0, th, vp, vpd);
    for (i = 0; i < N; ++i) ts[i] = tr.c[i] + rrange(-0.3, 0.3);
    ip.p.mu = ip.mp.mu = rrange(0.02, 1.0);
    set_lambda(&ip, rlog(-1, 3));
    set_Ts(&ip, rlog(-4, -2));
    ip.mp.damping = rrange(0, 0.05); ip.mp.zeta = rint_(3) ? 0 : rrange(0, 0.3);
    ip.mp.joint_damping = rrange(0, 0.1);
    ip.io.sigma_min = rlog(-3, 0); ip.io.delta = rint_(2) ? 1e-6 : rlog(-9, 1);
    if (rint_(8) == 0) {
        switch (rint_(6)) {
        case 0: ip.p.mu = ip.mp.mu = rint_(2) ? 1e-300 : 4.9406564584124654e-324; break;
        case 1: set_lambda(&ip, rint_(2) ? 1e300 : 1e-300); break;
        case 2: set_Ts(&ip, rint_(2) ? 1e-300 : rlog(0, 300)); break;
        case 3: ip.mp.damping = rlog(2, 300); break;
        case 4: ip.io.sigma_min = rint_(2) ? 1e-300 : rlog(2, 300); ip.io.delta = rlog(-300, 300); break;
        default: for (i = 0; i < N; ++i) th[i] = extreme_finite(); break;
        }
    }
    if (mg_damping(real, ip.mp.damping, ip.mp.zeta, ip.mp.joint_damping, D, dw, sizeof dw / sizeof dw[0]))
        mg_damping(real, 0.03, 0, 0.01, D, dw, sizeof dw / sizeof dw[0]);
    ip.p.D = ip.io.D = D;
    ip.mp.theta_star = ts;
    Ts = ip.p.Ts;
    a->rw = gb_d(&a->grw, ws.n_real, 0x5A); a->iw = gb_i(&a->giw, ws.n_int, 0x5A);
    b->rw = gb_d(&b->grw, ws.n_real, 0xC3); b->iw = gb_i(&b->giw, ws.n_int, 0xC3);
    memset(&a->s, STRUCT_SENT, sizeof a->s);
    begin_call();
    st = inv_init(kind, &a->s, m, &ip, 0, th, a->rw, ws.n_real, a->iw, ws.n_int);
    st2 = inv_init(kind, &b->s, real, &ip, 0, th, b->rw, ws.n_real, b->iw, ws.n_int);
    count(api_i, st);
    if (st != st2) fail(api_i, "twin init disagrees: %d", (int)(st2));
    check_guards(api_i);
    if (st && !bytes_are((unsigned char *)&a->s, sizeof a->s, STRUCT_SENT))
        fail(api_i, "error but the caller's struct was written (status %d)", (int)(st));
    end_call();
    for (i = 0; i < 3; ++i) in[i] = gb_d(&gin[i], (size_t)no, 0);
    for (i = 0; i < 4; ++i) {
        out[i] = gb_d(&gout[i], (size_t)(i < 3 ? N : no), SENT);
        out2[i] = gb_d(&gout2[i], (size_t)(i < 3 ? N : no), SENT);
    }
    faults = rint_(5) == 0;
    L = st ? 0 : 1 + rint_(kind >= K_IO ? 80 : 300);
    for (k = 0; k < L; ++k) {
        int mode = 0, nullarg = -1, want = -1, pnull = 0;
        double u = runif();
        g_fault_rate = (faults && k > L / 3 && k < 2 * L / 3) ? 0.08 : 0.0;
        traj_tip(real, &tr, k * Ts, vp, vpd, vpdd);
        if (u < 0.70) mode = 0;
        else if (u < 0.80) mode = 1;
        else if (u < 0.85) mode = 2;
        else if (u < 0.89) mode = 3;
        else if (u < 0.93) mode = 4;
        else if (u < 0.96) nullarg = rint_(6);
        else pnull = 1;
        if (mode == 1) { /* one non-finite entry in one input (p_d too: it is checked) */
            int w = rint_(3);
            for (i = 0; i < 3; ++i)
                gen_vec(in[i], i == 0 ? vp : (i == 1 ? vpd : vpdd), no, i == w);
            want = MG_E_NONFINITE;
        } else {
            gen_vec(in[0], vp, no, mode);
            gen_vec(in[1], vpd, no, mode);
            gen_vec(in[2], vpdd, no, mode);
        }
        if (nullarg >= 0) want = MG_E_ARG;
        for (i = 0; i < 4; ++i) memset(out[i], SENT, gout[i].bytes);
        mg_mtip_state(&a->s, q0, v0);
        begin_call();
        st = mg_mtip_step(&a->s, pnull ? NULL : in[0], nullarg == 0 ? NULL : in[1],
                          nullarg == 1 ? NULL : in[2], nullarg == 2 ? NULL : out[0],
                          nullarg == 3 ? NULL : out[1], nullarg == 4 ? NULL : out[2],
                          nullarg == 5 ? NULL : out[3]);
        count(api, st);
        expect(api, st, want, "step with one defect");
        check_guards(api);
        mg_mtip_state(&a->s, q1, v1);
        if (st == MG_OK) {
            for (i = 0; i < 4; ++i)
                if (!all_finite(out[i], i < 3 ? N : no)) fail(api, "status 0, output %d not finite", (int)(i));
            if (!all_finite(q1, n) || !all_finite(v1, n)) fail(api, "status 0, state not finite");
            /* the twin, which never saw a failed call, must agree bit for bit */
            for (i = 0; i < 4; ++i) memset(out2[i], SENT, gout2[i].bytes);
            st2 = mg_mtip_step(&b->s, pnull ? NULL : in[0], in[1], in[2], out2[0], out2[1],
                               out2[2], out2[3]);
            ++n_twin;
            mg_mtip_state(&b->s, q2, v2);
            if (st2 != MG_OK) fail(api, "twin failed where the fuzzed instance succeeded: %d", (int)(st2));
            else {
                for (i = 0; i < 4; ++i)
                    if (memcmp(out[i], out2[i], gout[i].bytes))
                        fail(api, "output %d differs from the twin (state touched by an earlier error?)", (int)(i));
                if (memcmp(q1, q2, sizeof(double) * n) || memcmp(v1, v2, sizeof(double) * n))
                    fail(api, "state differs from the twin");
                if (a->s.sdre_failures != b->s.sdre_failures ||
                    a->s.clamped_samples != b->s.clamped_samples || a->s.sdre_rank != b->s.sdre_rank)
                    fail(api, "inner-outer counters differ from the twin (%ld %ld %d vs %ld %ld %d)",
                         a->s.sdre_failures, a->s.clamped_samples, a->s.sdre_rank,
                         b->s.sdre_failures, b->s.clamped_samples, b->s.sdre_rank);
            }
            check_guards(api);
            streak = 0;
        } else {
            for (i = 0; i < 4; ++i)
                if (!bytes_are((unsigned char *)out[i], gout[i].bytes, SENT))
                    fail(api, "error but output %d written", (int)(i));
            if (memcmp(q0, q1, sizeof(double) * n) || memcmp(v0, v1, sizeof(double) * n))
                fail(api, "error but the state changed (status %d)", (int)(st));
            if (want < 0 && g_fault_rate == 0 && ++streak > 3) { end_call(); break; }
        }
        end_call();
    }
    g_fault_rate = 0;
    for (i = 0; i < 4; ++i) { gb_free(&gout[i]); gb_free(&gout2[i]); }
    for (i = 0; i < 3; ++i) gb_free(&gin[i]);
    gb_free(&a->grw); gb_free(&a->giw); gb_free(&b->grw); gb_free(&b->giw);
    gb_free(&gts); gb_free(&gD); gb_free(&gth);
    free(a); free(b);
}

/* ------------------------------------------------------------------ mg_rigid */

static void ep_rigid(const model_ref *mr) {
    const mg_model *real = mr->m, *m;
    mg_model noik;
    int N = real->n_joints, no = real->n_out, i, k, L, st, st2, streak = 0, faults;
    mg_worksize ws = mg_rigid_work_size(real);
    mg_rigid a, b, s;
    gbuf grw, giw, grw2, giw2, gth, gin[3], gout[4], gout2[4];
    double *rw, *rw2, *th, *in[3], *out[4], *out2[4], vp[MAXN], vpd[MAXN], vpdd[MAXN];
    mg_int *iw, *iw2;
    double Ts = rlog(-4, -2);
    traj_t tr;
    int newton = rint_(3) == 0;
    m = wrap(real);
    if (newton) { g_wrapped.rigid_ik.eval = NULL; }
    noik = g_wrapped;
    traj_new(&tr, mr, rint_(4) ? 0.3 : 1.0);
    th = gb_d(&gth, (size_t)N, 0);
    traj_theta(&tr, N, 0.0, th, vpd, vpdd);
    /* bad inits, one defect each */
    for (k = rint_(4); k > 0; --k) {
        int r = rint_(10), want = MG_E_ARG;
        size_t nr = ws.n_real, ni = ws.n_int;
        mg_model bad = noik;
        const mg_model *mm = m;
        double save = th[0];
        if (r == 4) { nr = (size_t)rint_((int)nr); want = MG_E_WORKSPACE; }
        if (r == 5) { ni = (size_t)rint_((int)ni); want = MG_E_WORKSPACE; }
        rw = gb_d(&grw, nr, 0x21); iw = gb_i(&giw, ni, 0x22);
        if (r == 1) mm = NULL;
        if (r == 6) { th[rint_(N)] = nonfinite(); want = MG_E_NONFINITE; }
        if (r == 7) {
            switch (rint_(3)) {
            case 0: bad.n_out = N + 1; break;
            case 1: bad.rigid_jac.eval = NULL; break;
            default: bad.rigid_jdot_qd.eval = NULL; break;
            }
            mm = &bad;
        }
        if (r >= 8) want = MG_OK;
        memset(&s, STRUCT_SENT, sizeof s);
        begin_call();
        st = mg_rigid_init(r == 0 ? NULL : &s, mm, r == 2 ? NULL : th, r == 3 ? NULL : rw, nr,
                           iw, ni);
        count(A_RIGID_INIT, st);
        expect(A_RIGID_INIT, st, want, "init with one defect");
        check_guards(A_RIGID_INIT);
        if (st && !bytes_are((unsigned char *)&s, sizeof s, STRUCT_SENT))
            fail(A_RIGID_INIT, "error but the caller's struct was written (status %d)", (int)(st));
        if (st && (!bytes_are((unsigned char *)rw, grw.bytes, 0x21) ||
                   !bytes_are((unsigned char *)iw, giw.bytes, 0x22)))
            fail(A_RIGID_INIT, "error but the workspace was written (status %d)", (int)(st));
        end_call();
        th[0] = save;
        traj_theta(&tr, N, 0.0, th, vpd, vpdd);
        gb_free(&grw); gb_free(&giw);
    }
    rw = gb_d(&grw, ws.n_real, 0x5A); iw = gb_i(&giw, ws.n_int, 0x5A);
    rw2 = gb_d(&grw2, ws.n_real, 0xC3); iw2 = gb_i(&giw2, ws.n_int, 0xC3);
    if (rint_(10) == 0) for (i = 0; i < N; ++i) th[i] = extreme_finite();
    begin_call();
    st = mg_rigid_init(&a, m, th, rw, ws.n_real, iw, ws.n_int);
    /* the twin runs on the real model (with or without the IK) */
    {
        static mg_model twin_model;
        twin_model = *real;
        if (newton) twin_model.rigid_ik.eval = NULL;
        st2 = mg_rigid_init(&b, &twin_model, th, rw2, ws.n_real, iw2, ws.n_int);
        count(A_RIGID_INIT, st);
        if (st != st2) fail(A_RIGID_INIT, "twin init disagrees: %d", (int)(st2));
        check_guards(A_RIGID_INIT);
        end_call();
        for (i = 0; i < 3; ++i) in[i] = gb_d(&gin[i], (size_t)no, 0);
        for (i = 0; i < 4; ++i) {
            out[i] = gb_d(&gout[i], (size_t)N, SENT);
            out2[i] = gb_d(&gout2[i], (size_t)N, SENT);
        }
        faults = rint_(5) == 0;
        L = st ? 0 : 1 + rint_(200);
        for (k = 0; k < L; ++k) {
            int mode = 0, nullarg = -1, want = -1, far = 0;
            double u = runif();
            g_fault_rate = (faults && k > L / 3 && k < 2 * L / 3) ? 0.08 : 0.0;
            traj_tip(real, &tr, k * Ts, vp, vpd, vpdd);
            if (u < 0.65) mode = 0;
            else if (u < 0.75) mode = 1;
            else if (u < 0.80) mode = 2;
            else if (u < 0.84) mode = 3;
            else if (u < 0.88) mode = 4;
            else if (u < 0.93) far = 1;
            else nullarg = rint_(7);
            if (mode == 1) {
                int w = rint_(3);
                for (i = 0; i < 3; ++i)
                    gen_vec(in[i], i == 0 ? vp : (i == 1 ? vpd : vpdd), no, i == w);
                want = MG_E_NONFINITE;
            } else {
                gen_vec(in[0], vp, no, mode);
                gen_vec(in[1], vpd, no, mode);
                gen_vec(in[2], vpdd, no, mode);
            }
            if (far && N >= 2) { /* a position beyond the reach */
                in[0][0] = vp[0] * rrange(5, 1e6);
                in[0][1] = vp[1] * rrange(5, 1e6);
                if (!(fabs(in[0][0]) + fabs(in[0][1]) > 10)) in[0][0] = 10;
                if (g_fault_rate == 0) want = MG_E_UNREACHABLE;
            }
            if (nullarg >= 0) want = MG_E_ARG;
            for (i = 0; i < 4; ++i) memset(out[i], SENT, gout[i].bytes);
            begin_call();
            st = mg_rigid_step(&a, nullarg == 0 ? NULL : in[0], nullarg == 1 ? NULL : in[1],
                               nullarg == 2 ? NULL : in[2], nullarg == 3 ? NULL : out[0],
                               nullarg == 4 ? NULL : out[1], nullarg == 5 ? NULL : out[2],
                               nullarg == 6 ? NULL : out[3]);
            count(A_RIGID_STEP, st);
            expect(A_RIGID_STEP, st, want, far ? "target beyond the reach" : "step with one defect");
            check_guards(A_RIGID_STEP);
            if (st == MG_OK) {
                for (i = 0; i < 4; ++i)
                    if (!all_finite(out[i], N)) fail(A_RIGID_STEP, "status 0, output %d not finite", (int)(i));
                for (i = 0; i < 4; ++i) memset(out2[i], SENT, gout2[i].bytes);
                st2 = mg_rigid_step(&b, in[0], in[1], in[2], out2[0], out2[1], out2[2], out2[3]);
                ++n_twin;
                if (st2 != MG_OK) fail(A_RIGID_STEP, "twin failed where the fuzzed instance succeeded: %d", (int)(st2));
                else
                    for (i = 0; i < 4; ++i)
                        if (memcmp(out[i], out2[i], gout[i].bytes))
                            fail(A_RIGID_STEP, "output %d differs from the twin", (int)(i));
                check_guards(A_RIGID_STEP);
                streak = 0;
            } else {
                for (i = 0; i < 4; ++i)
                    if (!bytes_are((unsigned char *)out[i], gout[i].bytes, SENT))
                        fail(A_RIGID_STEP, "error but output %d written", (int)(i));
                if (want < 0 && g_fault_rate == 0 && ++streak > 20) { end_call(); break; }
            }
            end_call();
        }
    }
    g_fault_rate = 0;
    for (i = 0; i < 4; ++i) { gb_free(&gout[i]); gb_free(&gout2[i]); }
    for (i = 0; i < 3; ++i) gb_free(&gin[i]);
    gb_free(&grw); gb_free(&giw); gb_free(&grw2); gb_free(&giw2); gb_free(&gth);
}

/* ------------------------------------------------------------------ mg_loop */

static void ep_loop(const model_ref *mr) {
    const mg_model *real = mr->m, *m = wrap(real);
    int N = m->n_joints, n = m->n_q, no = m->n_out, i, k, L, st, st2, faults;
    mg_worksize ws = mg_loop_work_size(m);
    mg_loop *a = malloc(sizeof *a), *b = malloc(sizeof *b), *s = malloc(sizeof *s);
    mg_loop_params lp;
    gbuf gKp, gKd, gth, grw, giw, grw2, giw2, gin[3], gout[3], gout2[3];
    double *Kp, *Kd, *th, *rw, *rw2, *in[3], *out[3], *out2[3], vth[MAXN], vthd[MAXN], vtff[MAXN], thdd[MAXN];
    mg_int *iw, *iw2;
    traj_t tr;
    if (!a || !b || !s) exit(2);
    traj_new(&tr, mr, 0.3);
    Kp = gb_d(&gKp, (size_t)N, 0); Kd = gb_d(&gKd, (size_t)N, 0); th = gb_d(&gth, (size_t)N, 0);
    for (i = 0; i < N; ++i) { Kp[i] = rlog(0, 3); Kd[i] = rlog(-1, 2); }
    traj_theta(&tr, N, 0.0, th, vthd, thdd);
    lp.Kp = Kp; lp.Kd = Kd; lp.Ts = rlog(-4, -2.5);
    lp.tau_max = rint_(2) ? 0.0 : rlog(-1, 2);
    lp.quantum = rint_(2) ? 0.0 : rlog(-5, -2);
    lp.noise = 0.0; lp.seed = 0;
    lp.friction = NULL; lp.bandwidth = 0.0; lp.delay = 0;
    if (rint_(8) == 0) {
        switch (rint_(4)) {
        case 0: lp.quantum = rint_(2) ? 4.9406564584124654e-324 : 1e-300; break;
        case 1: lp.quantum = rlog(0, 300); break;
        case 2: lp.Ts = rint_(2) ? 1e-300 : 4.9406564584124654e-324; break;
        default: for (i = 0; i < N; ++i) Kp[i] = rlog(10, 300); break;
        }
    }
    /* bad inits */
    for (k = rint_(4); k > 0; --k) {
        int r = rint_(14), want = MG_E_ARG, pre = 1;
        size_t nr = ws.n_real, ni = ws.n_int;
        mg_loop_params bp = lp;
        mg_model bad = *m;
        const mg_model *mm = m;
        double save = 0;
        int idx = rint_(N);
        if (r == 4) { nr = (size_t)rint_((int)nr); want = MG_E_WORKSPACE; }
        if (r == 5) { ni = (size_t)rint_((int)ni); want = MG_E_WORKSPACE; }
        rw = gb_d(&grw, nr, 0x21); iw = gb_i(&giw, ni, 0x22);
        switch (r) {
        case 1: mm = NULL; break;
        case 6: save = Kp[idx]; Kp[idx] = nonfinite(); want = MG_E_NONFINITE; break;
        case 7: save = Kd[idx]; Kd[idx] = nonfinite(); want = MG_E_NONFINITE; break;
        case 8: save = th[idx]; th[idx] = nonfinite(); want = MG_E_NONFINITE; break;
        case 9:
            switch (rint_(3)) {
            case 0: bp.Ts = nonfinite(); want = MG_E_NONFINITE; break;
            case 1: bp.tau_max = nonfinite(); want = MG_E_NONFINITE; break;
            default: bp.quantum = nonfinite(); want = MG_E_NONFINITE; break;
            }
            break;
        case 10:
            switch (rint_(4)) {
            case 0: bp.Ts = -rlog(-300, 0) * rint_(2); break;
            case 1: bp.tau_max = -rlog(-300, 3); break;
            case 2: bp.quantum = -rlog(-300, 3); break;
            default: bp.Ts = rlog(6, 300); pre = 0; break; /* too many sub-steps */
            }
            break;
        case 11:
            switch (rint_(3)) {
            case 0: bad.bundle.eval = NULL; break;
            case 1: bad.mass.eval = NULL; break;
            default: bad.fk.eval = NULL; break;
            }
            mm = &bad;
            break;
        case 12: bp.Kp = NULL; break;
        case 13: want = -1; pre = 0; break;
        default: break;
        }
        memset(s, STRUCT_SENT, sizeof *s);
        begin_call();
        st = mg_loop_init(r == 0 ? NULL : s, mm, r == 3 && rint_(2) ? NULL : &bp,
                          r == 2 ? NULL : th, r == 3 ? NULL : rw, nr, iw, ni);
        count(A_LOOP_INIT, st);
        expect(A_LOOP_INIT, st, want, "init with one defect");
        check_guards(A_LOOP_INIT);
        if (st && !bytes_are((unsigned char *)s, sizeof *s, STRUCT_SENT))
            fail(A_LOOP_INIT, "error but the caller's struct was written (status %d)", (int)(st));
        if (st && pre && (!bytes_are((unsigned char *)rw, grw.bytes, 0x21) ||
                          !bytes_are((unsigned char *)iw, giw.bytes, 0x22)))
            fail(A_LOOP_INIT, "pre-check error but the workspace was written (status %d)", (int)(st));
        end_call();
        if (r == 6) Kp[idx] = save;
        if (r == 7) Kd[idx] = save;
        if (r == 8) th[idx] = save;
        gb_free(&grw); gb_free(&giw);
    }
    rw = gb_d(&grw, ws.n_real, 0x5A); iw = gb_i(&giw, ws.n_int, 0x5A);
    rw2 = gb_d(&grw2, ws.n_real, 0xC3); iw2 = gb_i(&giw2, ws.n_int, 0xC3);
    begin_call();
    st = mg_loop_init(a, m, &lp, th, rw, ws.n_real, iw, ws.n_int);
    st2 = mg_loop_init(b, real, &lp, th, rw2, ws.n_real, iw2, ws.n_int);
    count(A_LOOP_INIT, st);
    if (st != st2) fail(A_LOOP_INIT, "twin init disagrees: %d", (int)(st2));
    check_guards(A_LOOP_INIT);
    end_call();
    for (i = 0; i < 3; ++i) in[i] = gb_d(&gin[i], (size_t)N, 0);
    out[0] = gb_d(&gout[0], (size_t)N, SENT); out2[0] = gb_d(&gout2[0], (size_t)N, SENT);
    out[1] = gb_d(&gout[1], (size_t)no, SENT); out2[1] = gb_d(&gout2[1], (size_t)no, SENT);
    out[2] = gb_d(&gout[2], (size_t)n, SENT); out2[2] = gb_d(&gout2[2], (size_t)n, SENT);
    faults = rint_(5) == 0;
    L = st ? 0 : 1 + rint_(120);
    if (!st && a->nsub > 50) L = 1 + (int)(20000 / a->nsub) % 50; /* bound the cost */
    for (k = 0; k < L; ++k) {
        int mode = 0, nullarg = -1, want = -1, want_p = rint_(4) != 0, want_q = rint_(4) != 0;
        double u = runif();
        g_fault_rate = (faults && k > L / 3 && k < 2 * L / 3) ? 0.05 : 0.0;
        traj_theta(&tr, N, k * lp.Ts, vth, vthd, thdd);
        for (i = 0; i < N; ++i) vtff[i] = 0.5 * sin(3.0 * k * lp.Ts + i);
        if (u < 0.70) mode = 0;
        else if (u < 0.80) mode = 1;
        else if (u < 0.85) mode = 2;
        else if (u < 0.89) mode = 3;
        else if (u < 0.94) mode = 4;
        else nullarg = rint_(4);
        if (mode == 1) {
            int w = rint_(3);
            for (i = 0; i < 3; ++i) gen_vec(in[i], i == 0 ? vtff : (i == 1 ? vth : vthd), N, i == w);
            want = MG_E_NONFINITE;
        } else {
            gen_vec(in[0], vtff, N, mode);
            gen_vec(in[1], vth, N, mode);
            gen_vec(in[2], vthd, N, mode);
        }
        if (nullarg >= 0) want = MG_E_ARG;
        for (i = 0; i < 3; ++i) memset(out[i], SENT, gout[i].bytes);
        begin_call();
        st = mg_loop_step(a, nullarg == 0 ? NULL : in[0], nullarg == 1 ? NULL : in[1],
                          nullarg == 2 ? NULL : in[2], nullarg == 3 ? NULL : out[0],
                          want_p ? out[1] : NULL, want_q ? out[2] : NULL);
        count(A_LOOP_STEP, st);
        expect(A_LOOP_STEP, st, want, "step with one defect");
        check_guards(A_LOOP_STEP);
        if (st == MG_OK) {
            if (!all_finite(out[0], N)) fail(A_LOOP_STEP, "status 0, tau not finite");
            if (want_p && !all_finite(out[1], no)) fail(A_LOOP_STEP, "status 0, p_tip not finite");
            if (want_q && !all_finite(out[2], n)) fail(A_LOOP_STEP, "status 0, q not finite");
            if (!want_p && !bytes_are((unsigned char *)out[1], gout[1].bytes, SENT))
                fail(A_LOOP_STEP, "p_tip NULL but written");
            for (i = 0; i < 3; ++i) memset(out2[i], SENT, gout2[i].bytes);
            st2 = mg_loop_step(b, in[0], in[1], in[2], out2[0], want_p ? out2[1] : NULL,
                               want_q ? out2[2] : NULL);
            ++n_twin;
            if (st2 != MG_OK) fail(A_LOOP_STEP, "twin failed where the fuzzed instance succeeded: %d", (int)(st2));
            else
                for (i = 0; i < 3; ++i)
                    if (memcmp(out[i], out2[i], gout[i].bytes))
                        fail(A_LOOP_STEP, "output %d differs from the twin", (int)(i));
            check_guards(A_LOOP_STEP);
        } else {
            for (i = 0; i < 3; ++i)
                if (!bytes_are((unsigned char *)out[i], gout[i].bytes, SENT))
                    fail(A_LOOP_STEP, "error but output %d written", (int)(i));
        }
        end_call();
    }
    g_fault_rate = 0;
    for (i = 0; i < 3; ++i) { gb_free(&gout[i]); gb_free(&gout2[i]); gb_free(&gin[i]); }
    gb_free(&grw); gb_free(&giw); gb_free(&grw2); gb_free(&giw2);
    gb_free(&gKp); gb_free(&gKd); gb_free(&gth);
    free(a); free(b); free(s);
}

/* ------------------------------------------------------------------ mg_simulate */

static void ep_simulate(const model_ref *mr) {
    const mg_model *m = mr->m;
    int N = m->n_joints, n = m->n_q, no = m->n_out, i, j, st, want = -1, pre = 0;
    long K = rint_(40), done = -5, r;
    int ff = rint_(5), loop = rint_(2), defect = rint_(10);
    mg_worksize ws = mg_sim_work_size(m);
    size_t nr = ws.n_real, ni = ws.n_int;
    mg_ff_args fa = mg_ff_defaults();
    const mg_ff_args *pfa = &fa;
    const mg_ff_method *meth;
    const char *name;
    mg_loop_params lp;
    gbuf gD, gts, gth, gKp, gKd, grw, giw, gin[3], gout[7];
    double *ts, *th, *Kp, *Kd, *rw, *in[3], *out[7], vp[MAXN], vpd[MAXN], vpdd[MAXN];
    double Ts = rlog(-4, -2.5);
    mg_int *iw;
    int width[7], io, mtip;
    traj_t tr;
    traj_new(&tr, mr, 0.3);
    (void)gb_d(&gD, 1, 0); ts = gb_d(&gts, (size_t)N, 0); th = gb_d(&gth, (size_t)N, 0);
    Kp = gb_d(&gKp, (size_t)N, 0); Kd = gb_d(&gKd, (size_t)N, 0);
    traj_theta(&tr, N, 0.0, th, vpd, vpdd);
    for (i = 0; i < N; ++i) { ts[i] = th[i]; Kp[i] = rlog(0, 3); Kd[i] = rlog(-1, 2); }
    /* the row by index, as the table orders them; its name says which checks apply */
    meth = mg_ff_method_at(ff % mg_ff_count());
    name = meth->name;
    io = strncmp(name, "inner-outer", 11) == 0;
    mtip = strncmp(name, "modified-tip", 12) == 0;
    fa.mu = rrange(0.1, 1); fa.lambda = rlog(0, 2.5); fa.Ts = Ts; fa.damping = 0.03; fa.zeta = 0;
    fa.joint_damping = 0.01; fa.theta_star = ts; fa.sigma_min = 0.05; fa.delta = 1e-6;
    lp.Kp = Kp; lp.Kd = Kd; lp.Ts = Ts; lp.tau_max = 0; lp.quantum = 0;
    lp.noise = 0; lp.seed = 0;
    lp.friction = NULL; lp.bandwidth = 0; lp.delay = 0;
    if (io && K > 12) K = 12; /* the SDRE per sample is expensive */
    if (defect == 0) { /* smaller than any feedforward's own workspace */
        mg_worksize a = mg_rigid_work_size(m), b = mg_mtip_work_size(m);
        nr = (size_t)rint_((int)(a.n_real < b.n_real ? a.n_real : b.n_real));
        want = MG_E_WORKSPACE; pre = 1;
    }
    if (defect == 1) { meth = mg_ff_method_at(rint_(2) ? -1 : 1000); want = MG_E_ARG; pre = 1; }
    if (defect == 2) { K = -1 - rint_(5); want = MG_E_ARG; pre = 1; }
    if (defect == 3) { th[rint_(N)] = nonfinite(); want = MG_E_NONFINITE; }
    if (defect == 4) {
        fa.mu = nonfinite();
        if (mtip) want = MG_E_NONFINITE;
        if (io) { fa.sigma_min = nonfinite(); want = MG_E_NONFINITE; }
    }
    if (defect == 5) { Kp[rint_(N)] = nonfinite(); if (loop) want = MG_E_NONFINITE; }
    rw = gb_d(&grw, nr, 0x21); iw = gb_i(&giw, ni, 0x22);
    for (i = 0; i < 3; ++i) in[i] = gb_d(&gin[i], (size_t)(K > 0 ? K : 0) * (size_t)no, 0);
    for (j = 0; j < 7; ++j) {
        width[j] = j < 3 ? N : (j == 3 ? no : (j == 4 ? N : (j == 5 ? no : n)));
        out[j] = gb_d(&gout[j], (size_t)(K > 0 ? K : 0) * (size_t)width[j], SENT);
    }
    for (r = 0; r < K; ++r) {
        int mode = 0;
        double u = runif();
        traj_tip(m, &tr, r * Ts, vp, vpd, vpdd);
        if (defect >= 7 && u < 0.05) mode = 1;
        else if (defect >= 7 && u < 0.08) mode = 2 + rint_(3);
        gen_vec(in[0] + r * no, vp, no, mode == 1 ? 0 : mode);
        gen_vec(in[1] + r * no, vpd, no, mode);
        gen_vec(in[2] + r * no, vpdd, no, mode);
    }
    if (defect == 6) { pfa = NULL; want = MG_E_ARG; pre = 1; }
    begin_call();
    st = mg_simulate(m, meth, pfa, loop ? &lp : NULL, th, K, in[0], in[1], in[2], out[0], out[1],
                     out[2], out[3], loop ? out[4] : NULL, loop ? out[5] : NULL,
                     loop ? out[6] : NULL, &done, rw, nr, iw, ni);
    count(A_SIMULATE, st);
    expect(A_SIMULATE, st, want, "one defect");
    check_guards(A_SIMULATE);
    if (st == MG_OK && done != K) fail(A_SIMULATE, "status 0 but done != K (%ld)", done);
    if (st != MG_OK && !pre && !(done >= 0 && done <= K))
        fail(A_SIMULATE, "done out of range: %ld", done);
    if (pre && !bytes_are((unsigned char *)rw, grw.bytes, 0x21))
        fail(A_SIMULATE, "pre-check error but the workspace was written (status %d)", (int)(st));
    if (done < 0 || done > K) done = 0;
    for (j = 0; j < 7; ++j) {
        const unsigned char *o = (const unsigned char *)out[j];
        size_t row = sizeof(double) * (size_t)width[j];
        if (j >= 4 && !loop) {
            if (!bytes_are(o, gout[j].bytes, SENT)) fail(A_SIMULATE, "loop output %d written without a loop", (int)(j));
            continue;
        }
        if (!all_finite(out[j], (int)done * width[j]))
            fail(A_SIMULATE, "completed samples of output %d not finite", (int)(j));
        if (st == MG_OK) continue;
        /* the failing sample: feedforward rows may be filled only if the loop failed */
        if (done < K) {
            const unsigned char *rowp = o + row * (size_t)done;
            int untouched = bytes_are(rowp, row, SENT);
            if (j >= 4 && !untouched) fail(A_SIMULATE, "loop output %d written at the failing sample", (int)(j));
            if (j < 4 && !untouched && !all_finite(out[j] + done * width[j], width[j]))
                fail(A_SIMULATE, "feedforward output %d non-finite at the failing sample", (int)(j));
            if (done + 1 < K && !bytes_are(rowp + row, row * (size_t)(K - done - 1), SENT))
                fail(A_SIMULATE, "output %d written after the failing sample", (int)(j));
        }
    }
    end_call();
    for (j = 0; j < 7; ++j) gb_free(&gout[j]);
    for (i = 0; i < 3; ++i) gb_free(&gin[i]);
    gb_free(&grw); gb_free(&giw); gb_free(&gKp); gb_free(&gKd); gb_free(&gth); gb_free(&gts);
    gb_free(&gD);
}

/* ------------------------------------------------------------------ zeroed structs */

static void zeroed_structs(void) {
    mg_mtip s;
    mg_rigid r;
    mg_loop l;
    double x[MAXQ] = {0}, o[4][MAXQ];
    int st;
    memset(&s, 0, sizeof s); memset(&r, 0, sizeof r); memset(&l, 0, sizeof l);
    begin_call();
    st = mg_mtip_step(&s, x, x, x, o[0], o[1], o[2], o[3]); count(A_MTIP_STEP, st);
    expect(A_MTIP_STEP, st, MG_E_ARG, "never initialised");
    st = mg_mtip_step(NULL, x, x, x, o[0], o[1], o[2], o[3]); count(A_MTIP_STEP, st);
    expect(A_MTIP_STEP, st, MG_E_ARG, "NULL state");
    st = mg_rigid_step(&r, x, x, x, o[0], o[1], o[2], o[3]); count(A_RIGID_STEP, st);
    expect(A_RIGID_STEP, st, MG_E_ARG, "never initialised");
    st = mg_loop_step(&l, x, x, x, o[0], o[1], o[2]); count(A_LOOP_STEP, st);
    expect(A_LOOP_STEP, st, MG_E_ARG, "never initialised");
    st = mg_loop_step(NULL, x, x, x, o[0], o[1], o[2]); count(A_LOOP_STEP, st);
    expect(A_LOOP_STEP, st, MG_E_ARG, "NULL state");
    end_call();
}

/* ------------------------------------------------------------------ main */

int main(int argc, char **argv) {
    double seconds = argc > 1 ? atof(argv[1]) : 5.0;
    long iters = argc > 2 ? atol(argv[2]) : 0;
    unsigned long long seed = argc > 3 ? strtoull(argv[3], NULL, 10) : 1ULL;
    long only = argc > 4 ? atol(argv[4]) : -1; /* replay one episode of a run */
    clock_t c0 = clock();
    time_t t0 = time(NULL);
    double el = 0;
    int a, k, mi;
    MODELS[0].m = &thesis_3dof_model; MODELS[0].name = "thesis-3dof";
    MODELS[0].centre[0] = 0.95164408133278822; MODELS[0].centre[1] = -0.42018823148253032;
    MODELS[0].centre[2] = -0.53145584985025796;
    MODELS[1].m = &single_link_model; MODELS[1].name = "single-link"; MODELS[1].centre[0] = 0.3;
    MODELS[2].m = &clamped_beam_model; MODELS[2].name = "clamped-beam"; MODELS[2].centre[0] = 0.0;
    for (mi = 0; mi < 3; ++mi)
        if (MODELS[mi].m->n_q > MAXQ || MODELS[mi].m->n_joints > MAXN ||
            MODELS[mi].m->sz_w > 8000 || MODELS[mi].m->sz_iw > 250) {
            fprintf(stderr, "fuzz_steps: model %s too large for the harness\n", MODELS[mi].name);
            return 2;
        }
    zeroed_structs();
    for (episode = 0; iters <= 0 || episode < iters; ++episode) {
        const model_ref *mr;
        el = (double)(clock() - c0) / CLOCKS_PER_SEC;
        if (seconds > 0 && (el >= seconds || difftime(time(NULL), t0) >= seconds)) break;
        if (only >= 0 && episode > only) break;
        if (only >= 0 && episode != only) continue;
        ep_seed = seed * 1000003ULL + (unsigned long long)episode;
        rs = ep_seed * 0x9E3779B97F4A7C15ULL + 0x2545F4914F6CDD1DULL;
        if (!rs) rs = 1;
        for (k = 0; k < 4; ++k) rnext();
        k = rint_(12);
        mi = k < 6 ? 0 : (k < 10 ? 1 : 2);   /* thesis-3dof half the time */
        mr = &MODELS[mi];
        cur_model = mr->name;
        switch (rint_(14)) {
        case 0: ep_damping(mr); break;
        case 1: case 2: ep_inverse(mr, K_FULL); break;
        case 3: case 4: ep_inverse(mr, K_MODAL); break;
        case 5: ep_inverse(mr, K_IO); break;
        case 6: ep_inverse(mr, K_IO_MODAL); break;
        case 7: case 8: ep_rigid(mr); break;
        case 9: case 10: ep_loop(mr); break;
        default: ep_simulate(mr); break;
        }
        ++n_episodes;
        if (nlive) { fprintf(stderr, "fuzz_steps: leaked buffers in episode %ld\n", episode); return 2; }
    }
    el = (double)(clock() - c0) / CLOCKS_PER_SEC;
    printf("fuzz_steps: seed %llu, %ld episodes in %.1f s CPU (%.0f s wall), %ld twin replays, "
           "%ld injected model faults\n", seed, n_episodes, el, difftime(time(NULL), t0), n_twin,
           n_faults);
    printf("%-22s %8s %8s %6s %6s %6s %6s %6s %6s %6s %6s %6s\n", "api", "calls", "ok", "arg",
           "nonfin", "singul", "unreach", "diverg", "model", "wspace", "iter", "other");
    for (a = 0; a < A_COUNT; ++a) {
        printf("%-22s %8ld", API[a], calls[a]);
        for (k = 0; k < 10; ++k) printf(" %*ld", k ? 6 : 8, stats[a][k]);
        printf("\n");
    }
    if (n_kinds) printf("failed checks by kind:\n");
    for (k = 0; k < n_kinds; ++k) {
        printf("  %8ld  %s: ", kind_count[k], API[kind_api[k]]);
        printf("%s\n", kinds[k]);
    }
    printf("%ld passed, %ld failed\n", n_pass, n_fail);
    return n_fail != 0;
}
