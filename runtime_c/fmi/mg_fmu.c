/* mg_fmu.c - see mg_fmu.h. Compiled with the generated mg_fmu_config.h, which includes
 * the model's header and defines the variable table and the value-reference offsets of
 * each block of variables (MGF_O_*) for this FMU's kind.
 *
 * Conventions: every real value set is checked finite and inside its declared range
 * before anything changes; a runtime error (a status of mg_status.h) makes the call
 * return MGF_ERROR with the status named in the log, leaves the runtime state as it was
 * (the runtimes guarantee it) and puts the instance in the error state (reset or free). */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "mg_fmu.h"
#include "mg_fmu_config.h"
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
#include "mg_equil.h"
#endif
#if MGF_KIND == MGF_RIGID_PLANT
#include "mg_ctl.h"
#endif
#include "mg_linalg.h"
#include "mg_status.h"
#include "mg_work.h"

#define MGF_MAX_SAMPLES_PER_STEP 10000000L
/* a communication step's end must be a sample instant within this relative round-off
   (of max(Ts, |t|)); an importer's declared tolerance widens it up to MGF_STEP_TOL_MAX */
#define MGF_STEP_TOL 1e-9
#define MGF_STEP_TOL_MAX 1e-6

struct mgf_inst {
    char name[64];
    double user[8];               /* the front end's copy of its callbacks */
    void *env;
    mgf_log_fn log;
    mgf_alloc_fn alloc;
    mgf_free_fn release;
    int logging, me, state, dirty;
    double time, t0, tol;         /* tol: relative round-off of a step's end */
    long k;                       /* controller samples done */
    double v[MGF_NV];
#if MGF_KIND == MGF_RIGID_PLANT
    const mg_rigid_model *m;
    double zs[2 * MGF_NQ], zt[2 * MGF_NQ], k1[2 * MGF_NQ], k2[2 * MGF_NQ],
        k3[2 * MGF_NQ], k4[2 * MGF_NQ], b[MGF_NQ];
#else
    mg_model mod;                 /* the model's descriptor with D pointing at Dm */
    double Dm[MGF_NQ * MGF_NQ];   /* the plant damping, D of the description x the scale */
    double h[MGF_NQ];
#endif
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
    mg_loop lo;
    double zero[MGF_NJ], tau_applied[MGF_NJ];
#endif
#if MGF_KIND == MGF_FEEDFORWARD || MGF_KIND == MGF_CLOSED_LOOP
    mg_ff_state ff;
    const mg_ff_method *method;
    double theta_star[MGF_NJ];
#endif
    double M[MGF_NQ * MGF_NQ], f[MGF_NQ], pw[MGF_NOUT_FK];
#if MGF_HAS_ME
    /* directional derivatives: fd_derivs' qdd, dqdd/dq, dqdd/dqd, dqdd/dtau (at qd and, for
       a damping scale != 1, at -qd), the tip Jacobian, the seed split by block */
    double jd[2][MGF_NQ * (1 + 2 * MGF_NQ + MGF_NJ)], jt[6 * MGF_NQ], dx[2 * MGF_NQ + MGF_NJ];
#endif
    double *rw, *mw;              /* runtime workspace, model function workspace */
    mg_int *iw, *miw;
    size_t n_rw, n_iw;
    size_t bytes;                 /* of the whole block (an FMU state copies it) */
};

/* ------------------------------------------------------------------ logging */

static void emit(mgf_inst *s, int status, const char *category, const char *fmt, va_list ap) {
    char buf[512];
    if (!s || !s->log) return;
    if (status == MGF_OK && !s->logging) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    s->log(s->env, s->name, status, category, buf);
}

void mgf_error(mgf_inst *s, const char *fn, const char *fmt, ...) {
    char buf[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (s && s->log) {
        char out[512];
        snprintf(out, sizeof out, "%s: %s", fn, buf);
        s->log(s->env, s->name, MGF_ERROR, "logStatusError", out);
    }
}

static void info(mgf_inst *s, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    emit(s, MGF_OK, "logEvents", fmt, ap);
    va_end(ap);
}

void *mgf_user(mgf_inst *s) { return s ? (void *)s->user : NULL; }
void mgf_set_env(mgf_inst *s, void *env) {
    if (s) s->env = env;
}

void mgf_set_logging(mgf_inst *s, int on) {
    if (s) s->logging = on;
}

static const char *state_name(int st) {
    switch (st) {
    case MGF_S_INSTANTIATED: return "instantiated";
    case MGF_S_INIT: return "initialization mode";
    case MGF_S_STEP: return "step mode";
    case MGF_S_EVENT: return "event mode";
    case MGF_S_CT: return "continuous-time mode";
    case MGF_S_TERMINATED: return "terminated";
    default: return "error state (call reset or free the instance)";
    }
}

int mgf_allowed(mgf_inst *s, const char *fn, int states) {
    if (!s) return 0;
    if (s->state & states) return 1;
    mgf_error(s, fn, "not allowed in %s", state_name(s->state));
    return 0;
}

int mgf_state(const mgf_inst *s) { return s ? s->state : 0; }
int mgf_is_me(const mgf_inst *s) { return s ? s->me : 0; }
double mgf_time(const mgf_inst *s) { return s ? s->time : 0.0; }

/* ------------------------------------------------------------------ model calls */

#define MGF_DESC (&MGF_MODEL)

static size_t model_sz_w(void) { return (size_t)MGF_DESC->sz_w + 1; }
static size_t model_sz_iw(void) { return (size_t)MGF_DESC->sz_iw + 1; }

#if MGF_KIND != MGF_FEEDFORWARD
/* tip output(s) of the plant at q into the output blocks */
static int tip(mgf_inst *s, const double *q) {
    const double *arg[2];
    double *res[2];
    int st;
    arg[0] = q; arg[1] = q;
    res[0] = s->pw;
#if MGF_KIND == MGF_RIGID_PLANT
    res[1] = s->pw + 3;
    if ((st = mg_call(&s->m->fk, arg, res, s->miw, s->mw))) return st;
    if (!mg_all_finite(s->pw, 12)) return MG_E_DIVERGED;
    memcpy(s->v + MGF_O_P, s->pw, sizeof(double) * 3);
    memcpy(s->v + MGF_O_R, s->pw + 3, sizeof(double) * 9);
#else
    res[1] = NULL;
    if ((st = mg_call(&s->mod.fk, arg, res, s->miw, s->mw))) return st;
    if (!mg_all_finite(s->pw, MGF_NOUT)) return MG_E_DIVERGED;
    memcpy(s->v + MGF_O_P, s->pw, sizeof(double) * MGF_NOUT);
#endif
    return MG_OK;
}
#endif

#ifdef MGF_O_DSCALE
/* the plant damping: D of the description times the damping scale */
static void scale_damping(mgf_inst *s, double c) {
    int i;
    for (i = 0; i < MGF_NQ * MGF_NQ; ++i) s->Dm[i] = c * MGF_DESC->D[i];
}
#endif

#if MGF_KIND == MGF_RIGID_PLANT
/* dz/dt of the rigid plant under the held torque: mg_ctl.c's own (mg_ctl_plant_rhs), with
 * the URDF joints' friction (<dynamics damping friction>, mg_loop's layout) when any */
#ifdef MGF_HAS_FRICTION
#define MGF_RIGID_FRICTION mgf_friction
#else
#define MGF_RIGID_FRICTION NULL
#endif
static int rigid_rhs(mgf_inst *s, const double *z, double *f) {
    return mg_ctl_plant_rhs(s->m, z, s->v + MGF_O_MSCALE, s->v + MGF_O_TAU_IN,
                            MGF_RIGID_FRICTION, s->M, s->b, s->miw, s->mw, f);
}
#endif

#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_RIGID_PLANT
/* qdd = M^-1 (B tau - h - K q - D qd) (planar) or M_s^-1 (tau - nle_s) (rigid) at the
 * current states and inputs, into the derivative block */
static int derivatives(mgf_inst *s) {
    const double *q = s->v + MGF_O_Q, *qd = s->v + MGF_O_QD;
    double *dq = s->v + MGF_O_DQ, *dqd = s->v + MGF_O_DQD;
    int st, n = MGF_NQ;
#if MGF_KIND == MGF_PLANT
    const double *tau = s->v + MGF_O_TAU_IN, *arg[2];
    double *res[1];
    int i;
#endif
    if (!s->dirty) return MG_OK;
    if (!mg_all_finite(q, 2 * n)) return MG_E_NONFINITE;
#if MGF_KIND == MGF_RIGID_PLANT
    /* the co-simulation plant's own right-hand side (q and qd are contiguous in v) */
    if ((st = rigid_rhs(s, q, s->k1))) return st;
    memcpy(s->f, s->k1 + n, sizeof(double) * (size_t)n);
#else
    arg[0] = q; arg[1] = qd; res[0] = s->M;
    if ((st = mg_call(&s->mod.mass, arg, res, s->miw, s->mw))) return st;
    res[0] = s->h;
    if ((st = mg_call(&s->mod.bias, arg, res, s->miw, s->mw))) return st;
    if ((st = mg_chol(n, s->M))) return st;
    for (i = 0; i < n; ++i) s->f[i] = -s->h[i];
    mg_gemv(n, n, -1.0, s->mod.K, q, 1.0, s->f);
    mg_gemv(n, n, -1.0, s->Dm, qd, 1.0, s->f);
    for (i = 0; i < MGF_NJ; ++i) s->f[i] += tau[i];
#ifdef MGF_HAS_FRICTION
    /* the description's joint friction (mg_loop.h's tau_f, smooth in the joint rate) */
    for (i = 0; i < MGF_NJ; ++i)
        s->f[i] -= mg_loop_friction(mgf_friction + MG_LOOP_FRICTION * i, qd[i], NULL);
#endif
    mg_chol_solve(n, s->M, s->f);
#endif
    if (!mg_all_finite(s->f, n)) return MG_E_DIVERGED;
    if ((st = tip(s, q))) return st;
    memcpy(dq, qd, sizeof(double) * (size_t)n);
    memcpy(dqd, s->f, sizeof(double) * (size_t)n);
    memcpy(s->v + MGF_O_TH, q, sizeof(double) * MGF_NJ);
    memcpy(s->v + MGF_O_THD, qd, sizeof(double) * MGF_NJ);
    s->dirty = 0;
    return MG_OK;
}
#endif

#if MGF_KIND == MGF_RIGID_PLANT
/* one period Ts of nsub classical RK4 sub-steps (mg_ctl_step's loop), committed only when
 * every stage succeeded */
static int rigid_period(mgf_inst *s) {
    int n2 = 2 * MGF_NQ, i, j, st, nsub = (int)s->v[MGF_O_NSUB];
    double h;
    if (nsub < 1) nsub = 4;
    h = s->v[MGF_O_TS] / nsub;
    memcpy(s->zs, s->v + MGF_O_Q, sizeof(double) * (size_t)n2);
    for (j = 0; j < nsub; ++j) {
        if ((st = rigid_rhs(s, s->zs, s->k1))) return st;
        for (i = 0; i < n2; ++i) s->zt[i] = s->zs[i] + 0.5 * h * s->k1[i];
        if ((st = rigid_rhs(s, s->zt, s->k2))) return st;
        for (i = 0; i < n2; ++i) s->zt[i] = s->zs[i] + 0.5 * h * s->k2[i];
        if ((st = rigid_rhs(s, s->zt, s->k3))) return st;
        for (i = 0; i < n2; ++i) s->zt[i] = s->zs[i] + h * s->k3[i];
        if ((st = rigid_rhs(s, s->zt, s->k4))) return st;
        for (i = 0; i < n2; ++i)
            s->zs[i] += h / 6.0 * (s->k1[i] + 2.0 * s->k2[i] + 2.0 * s->k3[i] + s->k4[i]);
        if (!mg_all_finite(s->zs, n2)) return MG_E_DIVERGED;
    }
    memcpy(s->v + MGF_O_Q, s->zs, sizeof(double) * (size_t)n2);
    return MG_OK;
}
#endif

/* ------------------------------------------------------------------ life cycle */

static size_t work_real(void) {
    size_t r = 0;
#if MGF_KIND == MGF_FEEDFORWARD || MGF_KIND == MGF_CLOSED_LOOP
    int i;
    for (i = 0; i < mg_ff_count(); ++i) {
        mg_worksize w = mg_ff_method_at(i)->work_size(MGF_DESC);
        if (w.n_real > r) r = w.n_real;
    }
#endif
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
    r += mg_loop_work_size(MGF_DESC).n_real;
#endif
    return r + 1;
}

static size_t work_int(void) {
    size_t r = 0;
#if MGF_KIND == MGF_FEEDFORWARD || MGF_KIND == MGF_CLOSED_LOOP
    int i;
    for (i = 0; i < mg_ff_count(); ++i) {
        mg_worksize w = mg_ff_method_at(i)->work_size(MGF_DESC);
        if (w.n_int > r) r = w.n_int;
    }
#endif
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
    r += mg_loop_work_size(MGF_DESC).n_int;
#endif
    return r + 1;
}

static void start_values(mgf_inst *s) {
    int i;
    for (i = 0; i < MGF_NV; ++i) s->v[i] = mgf_vars[i].start;
    s->time = s->t0 = 0.0;
    s->tol = MGF_STEP_TOL;
    s->k = 0;
    s->dirty = 1;
}

void mgf_set_tolerance(mgf_inst *s, double tol) {
    if (!s || !isfinite(tol)) return;
    s->tol = tol < MGF_STEP_TOL ? MGF_STEP_TOL : tol > MGF_STEP_TOL_MAX ? MGF_STEP_TOL_MAX : tol;
}

mgf_inst *mgf_new(const char *name, const char *token, int me, void *env, mgf_log_fn log,
                  mgf_alloc_fn alloc, mgf_free_fn release, int logging_on) {
    mgf_inst *s;
    size_t nr = work_real() + model_sz_w(), ni = work_int() + model_sz_iw(), bytes;
    char *block;
    if (!alloc || !release) {
        if (log) log(env, name ? name : "?", MGF_ERROR, "logStatusError",
                     "instantiate: no memory allocation functions");
        return NULL;
    }
    if (token && strcmp(token, MGF_TOKEN) != 0) {
        if (log) log(env, name ? name : "?", MGF_ERROR, "logStatusError",
                     "instantiate: the token/GUID does not match this FMU's model "
                     "description (" MGF_TOKEN ")");
        return NULL;
    }
    if (me && !MGF_HAS_ME) {
        if (log) log(env, name ? name : "?", MGF_ERROR, "logStatusError",
                     "instantiate: this FMU offers co-simulation only");
        return NULL;
    }
    bytes = sizeof(mgf_inst) + nr * sizeof(double) + ni * sizeof(mg_int);
    block = (char *)alloc(env, 1, bytes);
    if (!block) {
        if (log) log(env, name ? name : "?", MGF_ERROR, "logStatusError",
                     "instantiate: out of memory");
        return NULL;
    }
    memset(block, 0, bytes);
    s = (mgf_inst *)block;
    s->bytes = bytes;
    if (name) strncpy(s->name, name, sizeof s->name - 1);
    s->env = env; s->log = log; s->alloc = alloc; s->release = release;
    s->logging = logging_on; s->me = me;
    s->rw = (double *)(block + sizeof(mgf_inst));
    s->n_rw = work_real();
    s->mw = s->rw + s->n_rw;
    s->iw = (mg_int *)(s->mw + model_sz_w());
    s->n_iw = work_int();
    s->miw = s->iw + s->n_iw;
#if MGF_KIND == MGF_RIGID_PLANT
    s->m = MGF_DESC;
#else
    s->mod = *MGF_DESC;
    s->mod.D = s->Dm;
    memcpy(s->Dm, MGF_DESC->D, sizeof(double) * MGF_NQ * MGF_NQ);
#endif
    start_values(s);
    s->state = MGF_S_INSTANTIATED;
    info(s, "instantiated %s (%s)", MGF_ID, me ? "model exchange" : "co-simulation");
    return s;
}

void mgf_delete(mgf_inst *s) {
    if (s) s->release(s->env, s);
}

int mgf_reset(mgf_inst *s) {
    if (!s) return MGF_ERROR;
    start_values(s);
    s->state = MGF_S_INSTANTIATED;
    return MGF_OK;
}

/* the outputs and states before the first step, from the start values: at rest in the
 * static equilibrium under gravity at theta0 (mg_equil.h; q_e = 0 without gravity), as
 * mg_loop_init and mg_mtip_init start. loop_ready: the co-simulation loop is initialised
 * and holds that state; otherwise it is solved here in the runtime workspace, unused then
 * (before exitInitializationMode, and always in model exchange) */
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
static int rest_state(mgf_inst *s, double *q, int loop_ready) {
    mg_worksize eq = mg_equilibrium_work_size(&s->mod);
    if (loop_ready) return mg_loop_state(&s->lo, q, NULL);
    if (eq.n_real + MGF_NJ > s->n_rw || eq.n_int > s->n_iw) return MG_E_WORKSPACE;
    return mg_equilibrium(&s->mod, s->v + MGF_O_THETA0, q, s->rw + eq.n_real, NULL, s->rw,
                          eq.n_real, s->iw, eq.n_int);
}
#endif

static int initial_values(mgf_inst *s, int loop_ready) {
    int i, st = MG_OK;
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_RIGID_PLANT
    for (i = 0; i < 2 * MGF_NQ; ++i) s->v[MGF_O_Q + i] = 0.0;
    for (i = 0; i < MGF_NJ; ++i) s->v[MGF_O_Q + i] = s->v[MGF_O_THETA0 + i];
#if MGF_KIND == MGF_PLANT
    if ((st = rest_state(s, s->v + MGF_O_Q, loop_ready))) return st;
#else
    (void)loop_ready;
#endif
    s->dirty = 1;
    st = derivatives(s);
#else
    double q[MGF_NQ];
    for (i = 0; i < MGF_NQ; ++i) q[i] = 0.0;
    for (i = 0; i < MGF_NJ; ++i) {
        q[i] = s->v[MGF_O_THETA0 + i];
        s->v[MGF_O_THETA_D + i] = q[i];
        s->v[MGF_O_THETAD_D + i] = 0.0;
        s->v[MGF_O_TAU_FF + i] = 0.0;
    }
    for (i = 0; i < MGF_NOUT; ++i) s->v[MGF_O_P_FF + i] = 0.0;
#if MGF_KIND == MGF_CLOSED_LOOP
    if ((st = rest_state(s, q, loop_ready))) return st;
    for (i = 0; i < MGF_NJ; ++i) {
        s->v[MGF_O_TH + i] = q[i];
        s->v[MGF_O_THD + i] = 0.0;
        s->v[MGF_O_TAU_OUT + i] = 0.0;
    }
    for (i = 0; i < MGF_NQ; ++i) { s->v[MGF_O_Q + i] = q[i]; s->v[MGF_O_QD + i] = 0.0; }
    st = tip(s, q);
#else
    (void)loop_ready;
#endif
#endif
    return st;
}

int mgf_setup(mgf_inst *s, double t0) {
    if (!mgf_allowed(s, "setupExperiment", MGF_S_INSTANTIATED)) return MGF_ERROR;
    if (!isfinite(t0)) {
        mgf_error(s, "setupExperiment", "start time %g is not finite", t0);
        return MGF_ERROR;
    }
    s->time = s->t0 = t0;
    return MGF_OK;
}

int mgf_enter_init(mgf_inst *s, double t0) {
    if (!mgf_allowed(s, "enterInitializationMode", MGF_S_INSTANTIATED)) return MGF_ERROR;
    if (!isfinite(t0)) {
        mgf_error(s, "enterInitializationMode", "start time %g is not finite", t0);
        return MGF_ERROR;
    }
    s->time = s->t0 = t0;
    s->state = MGF_S_INIT;
    return MGF_OK;
}

static int runtime_error(mgf_inst *s, const char *fn, const char *what, int st) {
    mgf_error(s, fn, "%s failed at t = %.17g s (sample %ld): %s (mg_status %d)", what, s->time,
              s->k, mg_status_str(st), st);
    s->state = MGF_S_ERROR;
    return MGF_ERROR;
}

int mgf_exit_init(mgf_inst *s) {
    const char *fn = "exitInitializationMode";
    int st;
    if (!mgf_allowed(s, fn, MGF_S_INIT)) return MGF_ERROR;
#ifdef MGF_O_DSCALE
    /* mg_loop reads D's sparsity once at init: init with the description's D (a scale
       of 0 would hide it), then apply the scale */
    scale_damping(s, s->v[MGF_O_DSCALE] > 0 ? s->v[MGF_O_DSCALE] : 1.0);
#endif
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
    if (!s->me) {
        mg_loop_params lp;
        int i;
        memset(&lp, 0, sizeof lp); /* a field this front end does not know of: off */
        for (i = 0; i < MGF_NJ; ++i) s->zero[i] = 0.0;
#if MGF_KIND == MGF_PLANT
        lp.Kp = s->zero; lp.Kd = s->zero; lp.tau_max = 0.0; lp.quantum = 0.0;
#else
        lp.Kp = s->v + MGF_O_KP; lp.Kd = s->v + MGF_O_KD;
        lp.tau_max = s->v[MGF_O_TAU_MAX]; lp.quantum = s->v[MGF_O_QUANTUM];
#endif
        lp.Ts = s->v[MGF_O_TS];
        lp.noise = 0.0; lp.seed = 0; /* the FMUs have no encoder noise */
        lp.friction = NULL; lp.bandwidth = 0.0; lp.delay = 0;
#ifdef MGF_HAS_FRICTION
        lp.friction = mgf_friction;
#endif
#ifdef MGF_BANDWIDTH
        lp.bandwidth = MGF_BANDWIDTH; lp.delay = MGF_DELAY;
#endif
        {
            mg_worksize wl = mg_loop_work_size(&s->mod);
            size_t off = s->n_rw - 1 - wl.n_real, offi = s->n_iw - 1 - wl.n_int;
            st = mg_loop_init(&s->lo, &s->mod, &lp, s->v + MGF_O_THETA0, s->rw + off,
                              wl.n_real, s->iw + offi, wl.n_int);
        }
        if (st) return runtime_error(s, fn, "mg_loop_init", st);
        if ((int)s->v[MGF_O_NSUB] > 0 &&
            (st = mg_loop_set_integrator(&s->lo, MG_LOOP_ROS34PW2, (int)s->v[MGF_O_NSUB])))
            return runtime_error(s, fn, "mg_loop_set_integrator", st);
        info(s, "plant: %d ROS34PW2 sub-steps per period", mg_loop_substeps(&s->lo));
    }
#endif
#ifdef MGF_O_DSCALE
    scale_damping(s, s->v[MGF_O_DSCALE]);
#endif
#if MGF_KIND == MGF_FEEDFORWARD || MGF_KIND == MGF_CLOSED_LOOP
    {
        int meth = (int)s->v[MGF_O_METHOD] - 1, modal = (int)s->v[MGF_O_MODEL] - 1, i;
        const char *row = mgf_ff_rows[meth][modal];
        mg_ff_args a = mg_ff_defaults();
        mg_worksize wf;
        if (!row) {
            mgf_error(s, fn, "method = %s has no %s model (choose model = full)",
                      mgf_ff_rows[meth][0], modal ? "modal" : "full");
            return MGF_ERROR;
        }
        s->method = mg_ff_find(row);
        if (!s->method) {
            mgf_error(s, fn, "no feedforward %s in the C table", row);
            return MGF_ERROR;
        }
        for (i = 0; i < MGF_N_FFPARAMS; ++i)
            *(double *)((char *)&a + mgf_ffparams[i].offset) = s->v[mgf_ffparams[i].vr];
        if (a.zeta > 0) a.damping = 0.0; /* the registry's rule: modal zeta replaces damping K_ee */
        a.Ts = s->v[MGF_O_TS];
        for (i = 0; i < MGF_NJ; ++i) s->theta_star[i] = s->v[MGF_O_THETA_STAR + i];
        a.theta_star = modal ? s->theta_star : NULL;
        wf = s->method->work_size(&s->mod);
        st = s->method->init(&s->ff, &s->mod, &a, s->v + MGF_O_THETA0, s->rw, wf.n_real, s->iw,
                             wf.n_int);
        if (st) return runtime_error(s, fn, row, st);
        info(s, "feedforward %s initialised", row);
    }
#endif
    if ((st = initial_values(s, !s->me))) return runtime_error(s, fn, "the initial outputs", st);
    s->state = s->me ? MGF_S_EVENT : MGF_S_STEP;
    return MGF_OK;
}

int mgf_terminate(mgf_inst *s) {
    if (!mgf_allowed(s, "terminate", MGF_S_STEP | MGF_S_EVENT | MGF_S_CT)) return MGF_ERROR;
    s->state = MGF_S_TERMINATED;
    return MGF_OK;
}

/* ------------------------------------------------------------------ values */

int mgf_get(mgf_inst *s, const char *fn, char type, const unsigned *vr, size_t n, double *v) {
    size_t i;
    if (!mgf_allowed(s, fn, MGF_S_ANY)) return MGF_ERROR;
    if (n > 0 && (!vr || !v)) {
        mgf_error(s, fn, "NULL value reference or value array");
        return MGF_ERROR;
    }
    for (i = 0; i < n; ++i)
        if (vr[i] >= MGF_NV || mgf_vars[vr[i]].type != type) {
            mgf_error(s, fn, "value reference %u is not a variable of this type", vr[i]);
            return MGF_ERROR;
        }
    if (s->state == MGF_S_INIT) {
        int st = initial_values(s, 0);
        if (st) {
            mgf_error(s, fn, "the initial outputs: %s", mg_status_str(st));
            return MGF_ERROR;
        }
    }
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_RIGID_PLANT
    /* the derivatives (ME: and the outputs) are computed when asked for */
    if ((s->state & (MGF_S_EVENT | MGF_S_CT | MGF_S_STEP)) && s->dirty) {
        int need = s->me && (s->state & (MGF_S_EVENT | MGF_S_CT)), st;
        for (i = 0; i < n && !need; ++i)
            need = vr[i] >= MGF_O_DQ && vr[i] < MGF_O_DQ + 2 * MGF_NQ;
        st = need ? derivatives(s) : MG_OK;
        if (st) {
            mgf_error(s, fn, "the derivatives at t = %.17g: %s", s->time, mg_status_str(st));
            return MGF_ERROR;
        }
    }
#endif
    for (i = 0; i < n; ++i) v[i] = vr[i] == 0 ? s->time : s->v[vr[i]];
    return MGF_OK;
}

int mgf_set(mgf_inst *s, const char *fn, char type, const unsigned *vr, size_t n,
            const double *v) {
    size_t i;
    int stepping;
    if (!mgf_allowed(s, fn, MGF_S_INSTANTIATED | MGF_S_INIT | MGF_S_STEP | MGF_S_EVENT |
                                MGF_S_CT))
        return MGF_ERROR;
    if (n > 0 && (!vr || !v)) {
        mgf_error(s, fn, "NULL value reference or value array");
        return MGF_ERROR;
    }
    stepping = s->state & (MGF_S_STEP | MGF_S_EVENT | MGF_S_CT);
    for (i = 0; i < n; ++i) { /* every value checked before any is stored */
        const mgf_var *d;
        if (vr[i] >= MGF_NV || mgf_vars[vr[i]].type != type) {
            mgf_error(s, fn, "value reference %u is not a variable of this type", vr[i]);
            return MGF_ERROR;
        }
        d = &mgf_vars[vr[i]];
        if (d->causality != 'p' && d->causality != 'i') {
            mgf_error(s, fn, "%s (value reference %u) is %s and cannot be set", d->name, vr[i],
                      d->causality == 'o' ? "an output" : "calculated");
            return MGF_ERROR;
        }
        if (stepping && d->variability == 'f') {
            mgf_error(s, fn, "%s is a fixed parameter: set it before exitInitializationMode",
                      d->name);
            return MGF_ERROR;
        }
        if (!isfinite(v[i])) {
            mgf_error(s, fn, "%s = %g: not a finite number", d->name, v[i]);
            return MGF_ERROR;
        }
        if (v[i] < d->lo || v[i] > d->hi || (d->type == 'i' && v[i] != floor(v[i]))) {
            mgf_error(s, fn, "%s = %.17g: outside [%g, %g]%s", d->name, v[i], d->lo, d->hi,
                      d->type == 'i' ? " or not an integer" : "");
            return MGF_ERROR;
        }
    }
    for (i = 0; i < n; ++i) s->v[vr[i]] = v[i];
#ifdef MGF_O_DSCALE
    if (stepping) scale_damping(s, s->v[MGF_O_DSCALE]);
#endif
    s->dirty = 1;
    return MGF_OK;
}

/* ------------------------------------------------------------------ co-simulation */

/* one controller period of the kind's runtime, with the inputs held */
static int sample(mgf_inst *s, const char **what) {
    int st = MG_OK;
#if MGF_KIND == MGF_PLANT
    *what = "mg_loop_step (the plant)";
    st = mg_loop_step(&s->lo, s->v + MGF_O_TAU_IN, s->zero, s->zero, s->tau_applied, NULL,
                      NULL);
#elif MGF_KIND == MGF_RIGID_PLANT
    *what = "the rigid plant's RK4 step";
    st = rigid_period(s);
#else
    double tau_ff[MGF_NJ], th_d[MGF_NJ], thd_d[MGF_NJ], p_ff[MGF_NOUT];
    const double *p_d = s->v + MGF_O_P_D, *pd_d = s->v + MGF_O_PD_D, *pdd_d = s->v + MGF_O_PDD_D;
#ifdef MGF_MAN_N
    if (s->v[MGF_O_USE_MAN] != 0.0) { /* the built-in manoeuvre's sample k (the last held) */
        const double *row = mgf_man + (size_t)(s->k < MGF_MAN_N ? s->k : MGF_MAN_N - 1) *
                                          (3 * MGF_NOUT);
        p_d = row; pd_d = row + MGF_NOUT; pdd_d = row + 2 * MGF_NOUT;
    }
#endif
    *what = "the feedforward step";
    st = s->method->step(&s->ff, p_d, pd_d, pdd_d, tau_ff, th_d, thd_d, p_ff);
    if (st) return st;
#if MGF_KIND == MGF_CLOSED_LOOP
    *what = "mg_loop_step (the PD loop around the plant)";
    if ((st = mg_loop_step(&s->lo, tau_ff, th_d, thd_d, s->tau_applied, NULL, NULL)))
        return st;
    memcpy(s->v + MGF_O_TAU_OUT, s->tau_applied, sizeof tau_ff);
#endif
    memcpy(s->v + MGF_O_TAU_FF, tau_ff, sizeof tau_ff);
    memcpy(s->v + MGF_O_THETA_D, th_d, sizeof th_d);
    memcpy(s->v + MGF_O_THETAD_D, thd_d, sizeof thd_d);
    memcpy(s->v + MGF_O_P_FF, p_ff, sizeof p_ff);
#endif
    return st;
}

int mgf_do_step(mgf_inst *s, double t, double h) {
    const char *fn = "doStep", *what = "";
    double Ts, tol, e, scale;
    long m, j;
    int st;
    if (!mgf_allowed(s, fn, MGF_S_STEP)) return MGF_ERROR;
    Ts = s->v[MGF_O_TS];
    tol = s->tol;
    /* round-off scale: the step's end t + h is as exact as the larger of Ts and |t| */
    scale = Ts;
    if (isfinite(t) && fabs(t) > scale) scale = fabs(t);
    if (fabs(s->time) > scale) scale = fabs(s->time);
    if (!isfinite(t) || fabs(t - s->time) > tol * scale) {
        mgf_error(s, fn, "currentCommunicationPoint %.17g is not the FMU's time %.17g", t,
                  s->time);
        return MGF_ERROR;
    }
    /* the step must end on a sample instant t0 + m Ts within round-off; it runs the
       samples k .. m-1 (none: a remainder step far below Ts, a no-op) */
    e = (t + h - s->t0) / Ts;
    if (!isfinite(h) || !(h > 0) || !(e - (double)s->k < (double)MGF_MAX_SAMPLES_PER_STEP + 0.5) ||
        floor(e + 0.5) < (double)s->k ||
        fabs(t + h - (s->t0 + floor(e + 0.5) * Ts)) > tol * scale) {
        mgf_error(s, fn, "communicationStepSize %.17g is not a positive multiple of Ts = %g "
                  "within %g of max(Ts, |t|) (at most %ld periods; t = %.17g)", h, Ts, tol,
                  MGF_MAX_SAMPLES_PER_STEP, t);
        return MGF_ERROR;
    }
    m = (long)floor(e + 0.5) - s->k;
    if (m == 0) { /* e.g. the 1.6e-13 s remainder of summing 2500 steps of 1 ms */
        info(s, "doStep(%.17g, %.3g): ends on the current sample, nothing to do", t, h);
        return MGF_OK;
    }
    for (j = 0; j < m; ++j) {
        if ((st = sample(s, &what))) return runtime_error(s, fn, what, st);
        s->k += 1;
    }
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
    mg_loop_state(&s->lo, s->v + MGF_O_Q, s->v + MGF_O_QD);
#endif
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_RIGID_PLANT
    s->dirty = 1; /* the derivatives: on demand */
    memcpy(s->v + MGF_O_TH, s->v + MGF_O_Q, sizeof(double) * MGF_NJ);
    memcpy(s->v + MGF_O_THD, s->v + MGF_O_QD, sizeof(double) * MGF_NJ);
    if ((st = tip(s, s->v + MGF_O_Q))) return runtime_error(s, fn, "the tip output", st);
#elif MGF_KIND == MGF_CLOSED_LOOP
    memcpy(s->v + MGF_O_TH, s->v + MGF_O_Q, sizeof(double) * MGF_NJ);
    memcpy(s->v + MGF_O_THD, s->v + MGF_O_QD, sizeof(double) * MGF_NJ);
    if ((st = tip(s, s->v + MGF_O_Q))) return runtime_error(s, fn, "the tip output", st);
#endif
    s->time = s->t0 + (double)s->k * Ts;
    return MGF_OK;
}

/* ------------------------------------------------------------------ model exchange */

size_t mgf_n_states(void) { return MGF_HAS_ME ? 2 * MGF_NQ : 0; }

static int me_check(mgf_inst *s, const char *fn, int states, const void *x, size_t nx) {
    if (!mgf_allowed(s, fn, states)) return 0;
    if (!s->me) {
        mgf_error(s, fn, "a model-exchange function called on a co-simulation instance");
        return 0;
    }
    if (nx != mgf_n_states() || (nx && !x)) {
        mgf_error(s, fn, "%lu states given, the FMU has %lu", (unsigned long)nx,
                  (unsigned long)mgf_n_states());
        return 0;
    }
    return 1;
}

int mgf_set_time(mgf_inst *s, double t) {
    if (!me_check(s, "setTime", MGF_S_EVENT | MGF_S_CT, s, mgf_n_states())) return MGF_ERROR;
    if (!isfinite(t)) {
        mgf_error(s, "setTime", "time %g is not finite", t);
        return MGF_ERROR;
    }
    s->time = t;
    return MGF_OK;
}

int mgf_set_states(mgf_inst *s, const double *x, size_t nx) {
#if MGF_HAS_ME
    if (!me_check(s, "setContinuousStates", MGF_S_CT | MGF_S_EVENT, x, nx)) return MGF_ERROR;
    if (!mg_all_finite(x, (int)nx)) {
        mgf_error(s, "setContinuousStates", "a state is not finite");
        return MGF_ERROR;
    }
    memcpy(s->v + MGF_O_Q, x, sizeof(double) * nx);
    s->dirty = 1;
    return MGF_OK;
#else
    (void)x; (void)nx;
    mgf_error(s, "setContinuousStates", "this FMU has no model exchange");
    return MGF_ERROR;
#endif
}

int mgf_get_states(mgf_inst *s, double *x, size_t nx) {
#if MGF_HAS_ME
    int st;
    if (!me_check(s, "getContinuousStates", MGF_S_ANY & ~MGF_S_INSTANTIATED, x, nx))
        return MGF_ERROR;
    if (s->state == MGF_S_INIT && (st = initial_values(s, 0)))
        return runtime_error(s, "getContinuousStates", "the initial states", st);
    memcpy(x, s->v + MGF_O_Q, sizeof(double) * nx);
    return MGF_OK;
#else
    (void)x; (void)nx;
    mgf_error(s, "getContinuousStates", "this FMU has no model exchange");
    return MGF_ERROR;
#endif
}

int mgf_get_derivatives(mgf_inst *s, double *dx, size_t nx) {
#if MGF_HAS_ME
    int st;
    if (!me_check(s, "getDerivatives", MGF_S_ANY & ~MGF_S_INSTANTIATED, dx, nx))
        return MGF_ERROR;
    if (s->state == MGF_S_INIT && (st = initial_values(s, 0)))
        return runtime_error(s, "getDerivatives", "the initial states", st);
    if ((st = derivatives(s))) {
        mgf_error(s, "getDerivatives", "at t = %.17g: %s (mg_status %d)", s->time,
                  mg_status_str(st), st);
        return MGF_ERROR;
    }
    memcpy(dx, s->v + MGF_O_DQ, sizeof(double) * nx);
    return MGF_OK;
#else
    (void)dx; (void)nx;
    mgf_error(s, "getDerivatives", "this FMU has no model exchange");
    return MGF_ERROR;
#endif
}

int mgf_get_nominals(mgf_inst *s, double *x, size_t nx) {
    size_t i;
    if (!me_check(s, "getNominalsOfContinuousStates", MGF_S_ANY, x, nx)) return MGF_ERROR;
    for (i = 0; i < nx; ++i) x[i] = 1.0;
    return MGF_OK;
}

int mgf_enter_event(mgf_inst *s) {
    if (!me_check(s, "enterEventMode", MGF_S_EVENT | MGF_S_CT, s, mgf_n_states()))
        return MGF_ERROR;
    s->state = MGF_S_EVENT;
    return MGF_OK;
}

int mgf_enter_ct(mgf_inst *s) {
    if (!me_check(s, "enterContinuousTimeMode", MGF_S_EVENT, s, mgf_n_states()))
        return MGF_ERROR;
    s->state = MGF_S_CT;
    return MGF_OK;
}

#ifdef MGF_BENCH
/* benchmarks/fmu_step.py: one period of the runtime called directly on an initialised
 * instance's state (inputs copied in, the same outputs computed), without the FMI layer's
 * checks: the reference a co-simulation step is compared with */
int mgf_bench_direct(void *inst, const double *in, double *out);
int mgf_bench_direct(void *inst, const double *in, double *out) {
    mgf_inst *s = (mgf_inst *)inst;
    const char *what;
    int i, n = 0, st;
    for (i = 0; i < MGF_NV; ++i)
        if (mgf_vars[i].causality == 'i') s->v[i] = in[n++];
    if ((st = sample(s, &what))) return st;
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
    mg_loop_state(&s->lo, s->v + MGF_O_Q, s->v + MGF_O_QD);
    if ((st = tip(s, s->v + MGF_O_Q))) return st;
#elif MGF_KIND == MGF_RIGID_PLANT
    if ((st = tip(s, s->v + MGF_O_Q))) return st;
#endif
    out[0] = s->v[MGF_NV - 1];
    return MG_OK;
}
#endif

/* ------------------------------------------------------------------ FMU states
 *
 * An FMU state is a header and a verbatim copy of the instance's one block (struct,
 * runtime and model workspaces); serialised, it is those bytes. Setting it copies the
 * block back over everything but the importer's side (name, callbacks, logging) and
 * then re-points what the copy points to: pointers into the block it was taken from
 * (workspace arrays, the descriptor copy, the gains) move to the same offsets in this
 * block, and pointers to static data (the model descriptor's functions, the method
 * table) are taken afresh from this binary, so a state deserialised in another process
 * works too. A final scan refuses a state that still points into its old block (a
 * runtime struct that gained a pointer this list does not know). */

#define MGF_STATE_MAGIC "mgfstat1"
typedef struct {
    char magic[8];
    char token[48];
    uint64_t bytes, base, sum; /* sum: FNV-1a of the block copy, set when serialised */
    int me, state;
} mgf_state_hdr;
#define MGF_STATE_OFF ((sizeof(mgf_state_hdr) + 15u) / 16u * 16u)

size_t mgf_state_size(const mgf_inst *s) { return s ? MGF_STATE_OFF + s->bytes : 0; }

static int state_ok(mgf_inst *s, const char *fn, const void *st) {
    const mgf_state_hdr *h = (const mgf_state_hdr *)st;
    if (!st) {
        mgf_error(s, fn, "the FMU state is NULL");
        return 0;
    }
    if (memcmp(h->magic, MGF_STATE_MAGIC, 8) != 0 || strncmp(h->token, MGF_TOKEN, sizeof h->token)) {
        mgf_error(s, fn, "not an FMU state of this FMU (" MGF_TOKEN ")");
        return 0;
    }
    if (h->bytes != (uint64_t)s->bytes || h->me != s->me) {
        mgf_error(s, fn, "the FMU state is of a %s instance of %lu bytes, this one %s of %lu",
                  h->me ? "model-exchange" : "co-simulation", (unsigned long)h->bytes,
                  s->me ? "model exchange" : "co-simulation", (unsigned long)s->bytes);
        return 0;
    }
    return 1;
}

void *mgf_state_get(mgf_inst *s, void *reuse) {
    const char *fn = "getFMUstate";
    mgf_state_hdr *h;
    if (!mgf_allowed(s, fn, MGF_S_ANY & ~MGF_S_ERROR)) return NULL;
    if (reuse && !state_ok(s, fn, reuse)) return NULL;
    h = (mgf_state_hdr *)(reuse ? reuse : s->alloc(s->env, 1, mgf_state_size(s)));
    if (!h) {
        mgf_error(s, fn, "out of memory (%lu bytes)", (unsigned long)mgf_state_size(s));
        return NULL;
    }
    memset(h, 0, MGF_STATE_OFF); /* padding too: the checksum covers the header's bytes */
    memcpy(h->magic, MGF_STATE_MAGIC, 8);
    memset(h->token, 0, sizeof h->token);
    strncpy(h->token, MGF_TOKEN, sizeof h->token - 1);
    h->bytes = s->bytes;
    h->base = (uint64_t)(uintptr_t)s;
    h->me = s->me;
    h->state = s->state;
    memcpy((char *)h + MGF_STATE_OFF, s, s->bytes);
    return h;
}

typedef struct { uintptr_t old_lo, old_hi, base; } mgf_reloc;

static void *rb(const mgf_reloc *r, const void *p) {
    uintptr_t u = (uintptr_t)p;
    if (u >= r->old_lo && u < r->old_hi) return (void *)(r->base + (u - r->old_lo));
    return (void *)(uintptr_t)p;
}
#define RB(x) ((x) = rb(r, (x)))

static void relocate(mgf_inst *s, const mgf_reloc *r) {
    RB(s->rw); RB(s->mw); RB(s->iw); RB(s->miw);
#if MGF_KIND == MGF_RIGID_PLANT
    s->m = MGF_DESC;
#else
    s->mod = *MGF_DESC;
    s->mod.D = s->Dm;
#endif
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_CLOSED_LOOP
    {
        mg_loop *l = &s->lo;
        RB(l->m); RB(l->Kp); RB(l->Kd); RB(l->z); RB(l->th_prev); RB(l->thm); RB(l->zs);
        RB(l->zt); RB(l->ks); RB(l->c); RB(l->M); RB(l->Mn); RB(l->S); RB(l->h); RB(l->f);
        RB(l->tau); RB(l->mw); RB(l->pw); RB(l->Jw); RB(l->rows); RB(l->miw);
        RB(l->fx);
    }
#endif
#if MGF_KIND == MGF_FEEDFORWARD || MGF_KIND == MGF_CLOSED_LOOP
    if (s->method) {
        int meth = (int)s->v[MGF_O_METHOD] - 1, modal = (int)s->v[MGF_O_MODEL] - 1;
        s->method = mg_ff_find(mgf_ff_rows[meth][modal]);
    }
    if (s->method && !strcmp(s->method->name, "rigid")) {
        mg_rigid *g = &s->ff.rigid;
        RB(g->m); RB(g->th); RB(g->thd); RB(g->Jr); RB(g->LU); RB(g->Mr); RB(g->Cr); RB(g->jd);
        RB(g->pr); RB(g->e); RB(g->th_new); RB(g->thd_new); RB(g->thdd); RB(g->mw);
        RB(g->piv); RB(g->miw); RB(g->A); RB(g->L); RB(g->Jdf); RB(g->qf); RB(g->vf);
        RB(g->w); RB(g->g); RB(g->c);
    } else if (s->method) {
        mg_mtip *t = &s->ff.mtip;
        RB(t->m); RB(t->Ax); RB(t->bx); RB(t->Cx); RB(t->dinv); RB(t->Atl); RB(t->Alu);
        RB(t->Bt); RB(t->P); RB(t->Pn); RB(t->xv); RB(t->xb); RB(t->px); RB(t->cw); RB(t->sw);
        RB(t->piv_x); RB(t->Phi); RB(t->Qe); RB(t->Om2); RB(t->B); RB(t->Km); RB(t->D);
        RB(t->z); RB(t->F); RB(t->u); RB(t->p); RB(t->Wq); RB(t->Wv); RB(t->y_prev);
        RB(t->M); RB(t->L); RB(t->Minv); RB(t->h); RB(t->J); RB(t->Jd); RB(t->C); RB(t->G);
        RB(t->dm); RB(t->a0); RB(t->t1); RB(t->t2); RB(t->X1); RB(t->X2); RB(t->X3);
        RB(t->T); RB(t->S); RB(t->k1); RB(t->k2); RB(t->z2); RB(t->F2); RB(t->zn);
        RB(t->Fn); RB(t->un); RB(t->pn); RB(t->Wqn); RB(t->Wvn); RB(t->mw); RB(t->jdq);
        RB(t->qf); RB(t->vf); RB(t->Mr); RB(t->Cr); RB(t->ev); RB(t->piv_d); RB(t->piv_S);
        RB(t->miw); RB(t->th_ref); RB(t->Tm); RB(t->Gt); RB(t->Gi); RB(t->Jh); RB(t->Aa);
        RB(t->Y); RB(t->R); RB(t->Np); RB(t->U); RB(t->V1); RB(t->ss);
        RB(t->gK); RB(t->gQ); RB(t->gb); RB(t->gm); RB(t->gq); RB(t->gr); RB(t->gt);
        RB(t->gz);
    }
#endif
}

/* 1 when a pointer-aligned word of the instance struct still holds an address inside
 * the block the state was taken from (the safety net above) */
static int stale(const mgf_inst *s, const mgf_reloc *r) {
    const unsigned char *b = (const unsigned char *)s;
    size_t i;
    if (r->old_lo == r->base) return 0;
    for (i = 0; i + sizeof(uintptr_t) <= sizeof(mgf_inst); i += sizeof(void *)) {
        uintptr_t u;
        memcpy(&u, b + i, sizeof u);
        if (u >= r->old_lo && u < r->old_hi && (b + i < (const unsigned char *)s->v ||
                                                b + i >= (const unsigned char *)(s->v + MGF_NV)))
            return 1;
    }
    return 0;
}

int mgf_state_set(mgf_inst *s, const void *st) {
    const char *fn = "setFMUstate";
    const mgf_state_hdr *h = (const mgf_state_hdr *)st;
    char name[sizeof s->name];
    double user[8];
    void *env;
    mgf_log_fn log;
    mgf_alloc_fn alloc;
    mgf_free_fn release;
    int logging;
    mgf_reloc r;
    if (!mgf_allowed(s, fn, MGF_S_ANY)) return MGF_ERROR;
    if (!state_ok(s, fn, st)) return MGF_ERROR;
    memcpy(name, s->name, sizeof name);
    memcpy(user, s->user, sizeof user);
    env = s->env; log = s->log; alloc = s->alloc; release = s->release; logging = s->logging;
    memcpy(s, (const char *)h + MGF_STATE_OFF, s->bytes);
    memcpy(s->name, name, sizeof name);
    memcpy(s->user, user, sizeof user);
    s->env = env; s->log = log; s->alloc = alloc; s->release = release; s->logging = logging;
    r.old_lo = (uintptr_t)h->base;
    r.old_hi = r.old_lo + (uintptr_t)h->bytes;
    r.base = (uintptr_t)s;
    relocate(s, &r);
    s->state = h->state;
    if (stale(s, &r)) {
        mgf_error(s, fn, "the FMU state holds a pointer this FMU cannot move (instance left "
                  "in the error state)");
        s->state = MGF_S_ERROR;
        return MGF_ERROR;
    }
    return MGF_OK;
}

int mgf_state_free(mgf_inst *s, void *st) {
    if (!s) return MGF_ERROR;
    if (st) {
        if (!state_ok(s, "freeFMUstate", st)) return MGF_ERROR;
        s->release(s->env, st);
    }
    return MGF_OK;
}

static uint64_t fnv1a(uint64_t h, const unsigned char *p, size_t n) {
    size_t i;
    for (i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211u;
    }
    return h;
}

/* FNV-1a of a serialised state: its header (with sum = 0) and the block copy */
static uint64_t state_sum(const unsigned char *buf, size_t n) {
    mgf_state_hdr hh;
    memcpy(&hh, buf, sizeof hh);
    hh.sum = 0;
    return fnv1a(fnv1a(14695981039346656037u, (const unsigned char *)&hh, sizeof hh),
                 buf + MGF_STATE_OFF, n - MGF_STATE_OFF);
}

int mgf_state_serialize(mgf_inst *s, const void *st, unsigned char *buf, size_t n) {
    const char *fn = "serializeFMUstate";
    uint64_t sum;
    if (!s || !state_ok(s, fn, st)) return MGF_ERROR;
    if (!buf || n != mgf_state_size(s)) {
        mgf_error(s, fn, "needs a buffer of %lu bytes, got %lu%s",
                  (unsigned long)mgf_state_size(s), (unsigned long)n, buf ? "" : " (NULL)");
        return MGF_ERROR;
    }
    memcpy(buf, st, n);
    sum = state_sum(buf, n);
    memcpy(buf + offsetof(mgf_state_hdr, sum), &sum, sizeof sum); /* buf may be unaligned */
    return MGF_OK;
}

void *mgf_state_deserialize(mgf_inst *s, const unsigned char *buf, size_t n) {
    const char *fn = "deSerializeFMUstate";
    mgf_state_hdr hh;
    void *st;
    if (!s) return NULL;
    if (!buf || n != mgf_state_size(s)) {
        mgf_error(s, fn, "a serialised state of this FMU has %lu bytes, got %lu%s",
                  (unsigned long)mgf_state_size(s), (unsigned long)n, buf ? "" : " (NULL)");
        return NULL;
    }
    memcpy(&hh, buf, sizeof hh); /* buf may be unaligned */
    if (!state_ok(s, fn, &hh)) return NULL;
    if (hh.sum != state_sum(buf, n)) {
        mgf_error(s, fn, "the serialised state is damaged (checksum mismatch)");
        return NULL;
    }
    st = s->alloc(s->env, 1, n);
    if (!st) {
        mgf_error(s, fn, "out of memory (%lu bytes)", (unsigned long)n);
        return NULL;
    }
    memcpy(st, buf, n);
    return st;
}

/* ------------------------------------------------------------------ directional derivatives
 *
 * The plants' partial derivatives at the current states and inputs: the unknowns are
 * der(q), der(qd) and the outputs p (R), theta, thetad; the knowns the states q, qd and
 * the inputs tau. der(qd)'s come from the model's fd_derivs (CasADi's exact derivatives of
 * the forward dynamics the generator wrote), the outputs' from the tip Jacobian `jac`.
 * fd_derivs is of the description's damping D; with damping_scale c the plant is
 * qdd_c = fd(qd) - (c - 1) M^-1 D qd, and as fd(q, qd, tau) is a quadratic polynomial in qd
 * whose linear term is -M^-1 D qd, M^-1 D qd = (fd(-qd) - fd(qd)) / 2 exactly, so
 * qdd_c = (c + 1)/2 fd(qd) - (c - 1)/2 fd(-qd) and its Jacobians are the same combination
 * of fd_derivs at qd and at -qd (the qd block with the sign of the chain rule). The URDF
 * plant's fd_derivs is of the unscaled arm: with a mass_scale != 1 the derivatives are
 * refused (nothing in the generated code gives them exactly). */

#if MGF_HAS_ME
static int fd_jac(mgf_inst *s, const double *qd, const double *tau, double *out) {
    const double *arg[3];
    double *res[4];
    int n = MGF_NQ;
#if MGF_KIND == MGF_RIGID_PLANT
    const mg_function *f = &s->m->fd_derivs;
#else
    const mg_function *f = &s->mod.fd_derivs;
#endif
    if (!f->eval) return MG_E_ARG;
    arg[0] = s->v + MGF_O_Q; arg[1] = qd; arg[2] = tau;
    res[0] = out; res[1] = out + n; res[2] = out + n + n * n; res[3] = out + n + 2 * n * n;
    return mg_call(f, arg, res, s->miw, s->mw);
}
#endif

int mgf_directional(mgf_inst *s, const char *fn, const unsigned *unk, size_t nu,
                    const unsigned *kn, size_t nk, const double *seed, double *sens) {
#if MGF_HAS_ME
    int n = MGF_NQ, N = MGF_NJ, st, i, j;
    size_t a;
    double c = 1.0, *A, *B, *C, *dq, *dqd, *dtau, te[MGF_NJ];
#ifdef MGF_HAS_FRICTION
    double slope[MGF_NJ];
#endif
    const double *arg[1];
    double *res[2];
    if (!mgf_allowed(s, fn, MGF_S_INIT | MGF_S_STEP | MGF_S_EVENT | MGF_S_CT | MGF_S_TERMINATED))
        return MGF_ERROR;
    if ((nu && (!unk || !sens)) || (nk && (!kn || !seed))) {
        mgf_error(s, fn, "NULL value reference, seed or sensitivity array");
        return MGF_ERROR;
    }
    for (i = 0; i < 2 * n + N; ++i) s->dx[i] = 0.0;
    for (a = 0; a < nk; ++a) { /* the seed, by block: dq, dqd, dtau */
        unsigned v = kn[a];
        if (v >= MGF_O_Q && v < MGF_O_Q + 2u * (unsigned)n) s->dx[v - MGF_O_Q] += seed[a];
        else if (v >= MGF_O_TAU_IN && v < MGF_O_TAU_IN + (unsigned)N)
            s->dx[2 * n + (int)(v - MGF_O_TAU_IN)] += seed[a];
        else {
            mgf_error(s, fn, "known value reference %u is not a state q, qd or an input tau", v);
            return MGF_ERROR;
        }
        if (!isfinite(seed[a])) {
            mgf_error(s, fn, "seed %g of value reference %u is not finite", seed[a], v);
            return MGF_ERROR;
        }
    }
    for (a = 0; a < nu; ++a) {
        unsigned v = unk[a];
        if (!((v >= MGF_O_DQ && v < MGF_O_DQ + 2u * (unsigned)n) ||
              (v >= MGF_O_P && v < MGF_O_P + (unsigned)MGF_NOUT) ||
#ifdef MGF_O_R
              (v >= MGF_O_R && v < MGF_O_R + 9u) ||
#endif
              (v >= MGF_O_TH && v < MGF_O_TH + (unsigned)N) ||
              (v >= MGF_O_THD && v < MGF_O_THD + (unsigned)N))) {
            mgf_error(s, fn, "unknown value reference %u is not a derivative der(q), der(qd) or "
                      "an output", v);
            return MGF_ERROR;
        }
    }
    if (s->state == MGF_S_INIT && (st = initial_values(s, 0)))
        return runtime_error(s, fn, "the initial outputs", st);
    if (!mg_all_finite(s->v + MGF_O_Q, 2 * n) || !mg_all_finite(s->v + MGF_O_TAU_IN, N)) {
        mgf_error(s, fn, "a state or input is not finite");
        return MGF_ERROR;
    }
#if MGF_KIND == MGF_RIGID_PLANT
    for (i = 0; i < N; ++i)
        if (s->v[MGF_O_MSCALE + i] != 1.0) {
            mgf_error(s, fn, "mass_scale[%d] = %g: the derivatives are fd_derivs' of the unscaled "
                      "arm (mass_scale 1)", i + 1, s->v[MGF_O_MSCALE + i]);
            return MGF_ERROR;
        }
#else
    c = s->v[MGF_O_DSCALE];
#endif
    if ((st = derivatives(s))) { /* the outputs (R for dR) at the current states */
        mgf_error(s, fn, "the derivatives at t = %.17g: %s (mg_status %d)", s->time,
                  mg_status_str(st), st);
        return MGF_ERROR;
    }
    dq = s->dx; dqd = s->dx + n; dtau = s->dx + 2 * n;
    for (i = 0; i < N; ++i) {
        te[i] = s->v[MGF_O_TAU_IN + i];
#ifdef MGF_HAS_FRICTION
        te[i] -= mg_loop_friction(mgf_friction + MG_LOOP_FRICTION * i, s->v[MGF_O_QD + i],
                                  slope + i);
#endif
    }
    if ((st = fd_jac(s, s->v + MGF_O_QD, te, s->jd[0]))) {
        mgf_error(s, fn, "fd_derivs at t = %.17g: %s (mg_status %d)%s", s->time,
                  mg_status_str(st), st, st == MG_E_ARG ? " (not generated for this model)" : "");
        return MGF_ERROR;
    }
    A = s->jd[0] + n; B = A + n * n; C = B + n * n;
    if (c != 1.0) {
        double mqd[MGF_NQ], *A2 = s->jd[1] + n, *B2 = A2 + n * n, ca = 0.5 * (c + 1.0),
               cb = 0.5 * (c - 1.0);
        for (i = 0; i < n; ++i) mqd[i] = -s->v[MGF_O_QD + i];
        if ((st = fd_jac(s, mqd, te, s->jd[1]))) {
            mgf_error(s, fn, "fd_derivs at -qd: %s (mg_status %d)", mg_status_str(st), st);
            return MGF_ERROR;
        }
        for (i = 0; i < n * n; ++i) {
            A[i] = ca * A[i] - cb * A2[i];
            B[i] = ca * B[i] + cb * B2[i];
        }
    }
#ifdef MGF_HAS_FRICTION
    /* fd_derivs at the torque net of friction, tau - tau_f(qd): qd's column j gains
       dqdd/dtau_j (-slope_j) */
    for (j = 0; j < N; ++j)
        for (i = 0; i < n; ++i) B[i + j * n] -= C[i + j * n] * slope[j];
#endif
    /* tip Jacobian at q: planar n_out x n_q; URDF 6 x n (linear rows, then angular) */
    arg[0] = s->v + MGF_O_Q; res[0] = s->jt; res[1] = NULL;
#if MGF_KIND == MGF_RIGID_PLANT
    st = mg_call(&s->m->jac, arg, res, s->miw, s->mw);
#else
    st = mg_call(&s->mod.jac, arg, res, s->miw, s->mw);
#endif
    if (st) {
        mgf_error(s, fn, "the tip Jacobian: %s (mg_status %d)", mg_status_str(st), st);
        return MGF_ERROR;
    }
    for (a = 0; a < nu; ++a) {
        unsigned v = unk[a];
        double d = 0.0;
        if (v >= MGF_O_DQ && v < MGF_O_DQ + (unsigned)n) {
            d = dqd[v - MGF_O_DQ];
        } else if (v >= MGF_O_DQD && v < MGF_O_DQD + (unsigned)n) {
            int r = (int)(v - MGF_O_DQD);
            for (j = 0; j < n; ++j) d += A[r + j * n] * dq[j] + B[r + j * n] * dqd[j];
            for (j = 0; j < N; ++j) d += C[r + j * n] * dtau[j];
        } else if (v >= MGF_O_P && v < MGF_O_P + (unsigned)MGF_NOUT) {
            int r = (int)(v - MGF_O_P), rows = MGF_KIND == MGF_RIGID_PLANT ? 6 : MGF_NOUT;
            for (j = 0; j < n; ++j) d += s->jt[r + j * rows] * dq[j];
#ifdef MGF_O_R
        } else if (v >= MGF_O_R && v < MGF_O_R + 9u) {
            /* dR = [w]x R, w = J_angular dq (world axes); R column-major as the outputs */
            int e = (int)(v - MGF_O_R), r = e % 3, col = e / 3, k;
            double w[3] = {0.0, 0.0, 0.0}, Rc[3];
            for (k = 0; k < 3; ++k)
                for (j = 0; j < n; ++j) w[k] += s->jt[3 + k + j * 6] * dq[j];
            for (k = 0; k < 3; ++k) Rc[k] = s->v[MGF_O_R + k + 3 * col];
            d = r == 0 ? w[1] * Rc[2] - w[2] * Rc[1]
                : r == 1 ? w[2] * Rc[0] - w[0] * Rc[2] : w[0] * Rc[1] - w[1] * Rc[0];
#endif
        } else if (v >= MGF_O_TH && v < MGF_O_TH + (unsigned)N) {
            d = dq[v - MGF_O_TH];
        } else {
            d = dqd[v - MGF_O_THD];
        }
        sens[a] = d;
    }
    if (!mg_all_finite(sens, (int)nu)) {
        mgf_error(s, fn, "a derivative is not finite");
        return MGF_ERROR;
    }
    return MGF_OK;
#else
    (void)unk; (void)nu; (void)kn; (void)nk; (void)seed; (void)sens;
    mgf_error(s, fn, "not supported by this FMU (the plant FMUs provide directional "
              "derivatives)");
    return MGF_ERROR;
#endif
}
