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
#include <stdio.h>
#include <string.h>
#include "mg_fmu.h"
#include "mg_fmu_config.h"
#include "mg_linalg.h"
#include "mg_status.h"
#include "mg_work.h"

#define MGF_MAX_SAMPLES_PER_STEP 10000000L

struct mgf_inst {
    char name[64];
    double user[8];               /* the front end's copy of its callbacks */
    void *env;
    mgf_log_fn log;
    mgf_alloc_fn alloc;
    mgf_free_fn release;
    int logging, me, state, dirty;
    double time, t0;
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
    double *rw, *mw;              /* runtime workspace, model function workspace */
    mg_int *iw, *miw;
    size_t n_rw, n_iw;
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
/* dz/dt of the rigid plant under the held torque: exactly mg_ctl.c's plant_rhs */
static int rigid_rhs(mgf_inst *s, const double *z, double *f) {
    const mg_rigid_model *m = s->m;
    int n = MGF_NQ, i, st;
    const double *arg[3];
    double *res[1];
    const double *sc = s->v + MGF_O_BSCALE, *tau = s->v + MGF_O_TAU_IN;
    if (!mg_all_finite(z, 2 * n)) return MG_E_DIVERGED;
    arg[0] = z; arg[1] = sc; res[0] = s->M;
    if ((st = mg_call(&m->mass_s, arg, res, s->miw, s->mw))) return st;
    arg[0] = z; arg[1] = z + n; arg[2] = sc; res[0] = s->b;
    if ((st = mg_call(&m->nle_s, arg, res, s->miw, s->mw))) return st;
    if ((st = mg_chol(n, s->M))) return st;
    for (i = 0; i < n; ++i) f[n + i] = tau[i] - s->b[i];
    mg_chol_solve(n, s->M, f + n);
    for (i = 0; i < n; ++i) f[i] = z[n + i];
    return MG_OK;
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
    s->k = 0;
    s->dirty = 1;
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

/* the outputs and states before the first step, from the start values */
static int initial_values(mgf_inst *s) {
    int i, st = MG_OK;
#if MGF_KIND == MGF_PLANT || MGF_KIND == MGF_RIGID_PLANT
    for (i = 0; i < 2 * MGF_NQ; ++i) s->v[MGF_O_Q + i] = 0.0;
    for (i = 0; i < MGF_NJ; ++i) s->v[MGF_O_Q + i] = s->v[MGF_O_THETA0 + i];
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
    for (i = 0; i < MGF_NJ; ++i) {
        s->v[MGF_O_TH + i] = q[i];
        s->v[MGF_O_THD + i] = 0.0;
        s->v[MGF_O_TAU_OUT + i] = 0.0;
    }
    for (i = 0; i < MGF_NQ; ++i) { s->v[MGF_O_Q + i] = q[i]; s->v[MGF_O_QD + i] = 0.0; }
    st = tip(s, q);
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
        if (a.zeta > 0) a.d = 0.0; /* the registry's rule: modal zeta replaces d K_ee */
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
    if ((st = initial_values(s))) return runtime_error(s, fn, "the initial outputs", st);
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
        int st = initial_values(s);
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
    double Ts, r;
    long m, j;
    int st;
    if (!mgf_allowed(s, fn, MGF_S_STEP)) return MGF_ERROR;
    Ts = s->v[MGF_O_TS];
    if (!isfinite(t) || fabs(t - s->time) > 1e-9 * (fabs(s->time) > Ts ? fabs(s->time) : Ts)) {
        mgf_error(s, fn, "currentCommunicationPoint %.17g is not the FMU's time %.17g", t,
                  s->time);
        return MGF_ERROR;
    }
    r = h / Ts;
    if (!isfinite(h) || !(h > 0) || !(r < (double)MGF_MAX_SAMPLES_PER_STEP + 0.5) ||
        fabs(r - floor(r + 0.5)) > 1e-6 || floor(r + 0.5) < 1) {
        mgf_error(s, fn, "communicationStepSize %.17g is not a positive multiple of Ts = %g "
                  "(at most %ld periods)", h, Ts, MGF_MAX_SAMPLES_PER_STEP);
        return MGF_ERROR;
    }
    m = (long)floor(r + 0.5);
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
    if (!me_check(s, "getContinuousStates", MGF_S_ANY & ~MGF_S_INSTANTIATED, x, nx))
        return MGF_ERROR;
    if (s->state == MGF_S_INIT) initial_values(s);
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
    if (s->state == MGF_S_INIT) initial_values(s);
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
