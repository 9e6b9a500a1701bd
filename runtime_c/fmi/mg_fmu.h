/* mg_fmu.h - the FMI-independent core of a modelgen FMU (runtime_c/fmi/mg_fmu.c).
 *
 * One instance holds every variable of the FMU in one array indexed by value reference
 * (the table mgf_vars of the generated mg_fmu_config.h says name, type, causality,
 * variability, start and range of each), the runtime state of its kind and the caller-
 * owned workspace of the runtimes, all in ONE block allocated at instantiation (the only
 * allocation; the runtimes themselves never allocate). The FMI 2 and FMI 3 front ends
 * (mg_fmu2.c, mg_fmu3.c) only translate their API to these calls and map the status.
 *
 * Kinds (MGF_KIND in mg_fmu_config.h):
 *   MGF_PLANT        the planar flexible plant: ME (qdd = M^-1 (B tau - h - K q - D qd))
 *                    and CS (runtime_c/mg_loop.c with zero gains: tau_ff = the input)
 *   MGF_FEEDFORWARD  one row of the feedforward table (mg_ff.h), one sample per Ts (CS)
 *   MGF_CLOSED_LOOP  feedforward + PD loop + plant, as mg_simulate runs them (CS)
 *   MGF_RIGID_PLANT  a rigid URDF arm M_s(q) qdd = tau - nle_s(q, qd): ME, and CS by
 *                    the RK4 sub-steps of mg_ctl.c's plant (zero-order-hold torque)
 * Every call returns MGF_OK .. MGF_FATAL (the numbering FMI 2 and FMI 3 share) and logs a
 * message naming the function, the variable and the value on every non-OK return. */
#ifndef MG_FMU_H
#define MG_FMU_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* macros, not an enum: the core selects the kind's code with #if */
#define MGF_PLANT 1
#define MGF_FEEDFORWARD 2
#define MGF_CLOSED_LOOP 3
#define MGF_RIGID_PLANT 4
enum { MGF_OK = 0, MGF_WARNING = 1, MGF_DISCARD = 2, MGF_ERROR = 3, MGF_FATAL = 4 };
/* states of the FMI state machines (bit flags, so that a call lists where it is allowed) */
enum {
    MGF_S_INSTANTIATED = 1, MGF_S_INIT = 2, MGF_S_STEP = 4, MGF_S_EVENT = 8,
    MGF_S_CT = 16, MGF_S_TERMINATED = 32, MGF_S_ERROR = 64
};
#define MGF_S_ANY 127

typedef void (*mgf_log_fn)(void *env, const char *instance, int status, const char *category,
                           const char *message);
typedef void *(*mgf_alloc_fn)(void *env, size_t n, size_t size); /* zeroed, like calloc */
typedef void (*mgf_free_fn)(void *env, void *p);

typedef struct mgf_inst mgf_inst;

/* NULL (after logging why) when the token does not match, the interface is not offered or
 * the allocation failed. me: 1 model exchange, 0 co-simulation. */
mgf_inst *mgf_new(const char *name, const char *token, int me, void *env, mgf_log_fn log,
                  mgf_alloc_fn alloc, mgf_free_fn release, int logging_on);
void mgf_delete(mgf_inst *s);
/* 64 bytes inside the instance for the front end (a copy of its callback struct), and the
 * env pointer later log and release calls receive */
void *mgf_user(mgf_inst *s);
void mgf_set_env(mgf_inst *s, void *env);
void mgf_set_logging(mgf_inst *s, int on);
/* 1 when the call is allowed in the current state, else 0 after logging an error */
int mgf_allowed(mgf_inst *s, const char *fn, int states);
int mgf_state(const mgf_inst *s);
int mgf_is_me(const mgf_inst *s);
void mgf_error(mgf_inst *s, const char *fn, const char *fmt, ...);

int mgf_reset(mgf_inst *s);
/* the start time (instantiated state only; FMI 2's setupExperiment) */
int mgf_setup(mgf_inst *s, double t0);
/* the importer's declared relative tolerance (setupExperiment / enterInitializationMode):
 * the round-off a step's end may be off a sample instant, clipped to [1e-9, 1e-6] */
void mgf_set_tolerance(mgf_inst *s, double tol);
int mgf_enter_init(mgf_inst *s, double t0);
int mgf_exit_init(mgf_inst *s);
int mgf_terminate(mgf_inst *s);

/* value access by reference; type 'r' Float64/Real, 'i' Integer/Enumeration */
int mgf_get(mgf_inst *s, const char *fn, char type, const unsigned *vr, size_t n, double *v);
int mgf_set(mgf_inst *s, const char *fn, char type, const unsigned *vr, size_t n,
            const double *v);

/* co-simulation: t must be the instance's time and t + h a sample instant t0 + m Ts, both
 * within the round-off tolerance (relative to max(Ts, |t|)); a step that ends on the
 * current sample (a remainder far below Ts) is a no-op returning MGF_OK */
int mgf_do_step(mgf_inst *s, double t, double h);
double mgf_time(const mgf_inst *s);

/* FMU states (see mg_fmu.c): get (into `reuse` when not NULL) returns the state or NULL
 * after logging; a state can be set on any instance of this FMU of the same interface,
 * in this process or, deserialised, in another */
void *mgf_state_get(mgf_inst *s, void *reuse);
int mgf_state_set(mgf_inst *s, const void *st);
int mgf_state_free(mgf_inst *s, void *st);
size_t mgf_state_size(const mgf_inst *s);
int mgf_state_serialize(mgf_inst *s, const void *st, unsigned char *buf, size_t n);
void *mgf_state_deserialize(mgf_inst *s, const unsigned char *buf, size_t n);

/* the plants' partial derivatives sens = d unknowns / d knowns . seed at the current
 * states and inputs (unknowns: der(q), der(qd), outputs; knowns: q, qd, tau), from the
 * model's fd_derivs and tip Jacobian (see mg_fmu.c); MGF_ERROR for the other kinds */
int mgf_directional(mgf_inst *s, const char *fn, const unsigned *unk, size_t nu,
                    const unsigned *kn, size_t nk, const double *seed, double *sens);

/* model exchange (plant kinds) */
size_t mgf_n_states(void);
int mgf_set_time(mgf_inst *s, double t);
int mgf_set_states(mgf_inst *s, const double *x, size_t nx);
int mgf_get_states(mgf_inst *s, double *x, size_t nx);
int mgf_get_derivatives(mgf_inst *s, double *dx, size_t nx);
int mgf_get_nominals(mgf_inst *s, double *x, size_t nx);
int mgf_enter_event(mgf_inst *s);
int mgf_enter_ct(mgf_inst *s);

#ifdef __cplusplus
}
#endif

#endif /* MG_FMU_H */
