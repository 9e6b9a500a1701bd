/* mg_model.h - the model descriptor every modelgen runtime is written against.
 *
 * A generated model exports one `const mg_model <name>_model`. Each function follows
 * CasADi's calling convention: arg[] points at dense inputs, res[] at dense outputs
 * (matrices column-major), iw/w are caller-owned work arrays of at least sz_iw/sz_w
 * elements, and the return value is 0 on success. Nothing allocates, nothing is global.
 *
 * Header only: no runtime_c source is needed for it. The descriptor itself is defined by
 * the model's generated <name>_model.c, its functions by <name>_casadi.c; the planar
 * runtimes (mg_mtip.h, mg_rigid.h, mg_loop.h, mg_sim.h, mg_ff.h) are written against it.
 */
#ifndef MG_MODEL_H
#define MG_MODEL_H

#ifdef __cplusplus
extern "C" {
#endif

#include <float.h>
#include <math.h>

typedef long long int mg_int; /* CasADi's casadi_int in generated code */

/* The real type of every model number, chosen at build time: double by default, float
 * when compiled with -DMG_REAL_FLOAT (it must then be defined for the generated model and
 * every runtime alike; `modelgen generate --real float` writes a build that does so).
 * It is CasADi's casadi_real of the generated code.
 *
 *   MG_R(x)       a literal of the real type: MG_R(0.5) is 0.5f for float, 0.5 for double
 *   MG_EPS        unit round-off spacing at 1 (FLT_EPSILON or DBL_EPSILON)
 *   MG_REAL_MAX   largest finite value (FLT_MAX or DBL_MAX)
 *   mg_sqrt mg_fabs mg_sin mg_cos mg_tan mg_atan2 mg_exp mg_log mg_pow mg_floor mg_ceil
 *   mg_fmax mg_fmin mg_ldexp mg_frexp   the math.h function of the real type (sqrtf ... for float), so
 *                 nothing is promoted to double by accident (-Wdouble-promotion clean)
 *   mg_isfinite   C99's type-generic isfinite
 *   mg_strtor     strtod / strtof (stdlib.h, included by the caller)
 *   MG_RDF(d, f)  a literal chosen by precision: d for double, f (as f##f) for float;
 *                 tolerances near the round-off of the type and sentinels beyond the
 *                 float range (1e300) use it so the double build is unchanged
 */
#ifdef MG_REAL_FLOAT
typedef float mg_real;
#define MG_R(x) x##f
#define MG_EPS FLT_EPSILON
#define MG_REAL_MAX FLT_MAX
#define mg_sqrt sqrtf
#define mg_fabs fabsf
#define mg_sin sinf
#define mg_cos cosf
#define mg_tan tanf
#define mg_atan2 atan2f
#define mg_exp expf
#define mg_log logf
#define mg_pow powf
#define mg_floor floorf
#define mg_ceil ceilf
#define mg_fmax fmaxf
#define mg_fmin fminf
#define mg_ldexp ldexpf
#define mg_frexp frexpf
#define mg_strtor strtof
#define MG_RDF(dv, fv) fv##f
#else
typedef double mg_real;
#define MG_R(x) x
#define MG_EPS DBL_EPSILON
#define MG_REAL_MAX DBL_MAX
#define mg_sqrt sqrt
#define mg_fabs fabs
#define mg_sin sin
#define mg_cos cos
#define mg_tan tan
#define mg_atan2 atan2
#define mg_exp exp
#define mg_log log
#define mg_pow pow
#define mg_floor floor
#define mg_ceil ceil
#define mg_fmax fmax
#define mg_fmin fmin
#define mg_ldexp ldexp
#define mg_frexp frexp
#define mg_strtor strtod
#define MG_RDF(dv, fv) dv
#endif
#define mg_isfinite(x) isfinite(x)

/* arg: sz_arg pointers (n_in used), res: sz_res pointers (n_out used); mem: CasADi's
 * memory slot, which the runtimes always pass as 0 (mg_call in mg_work.h) */
typedef int (*mg_eval_fn)(const mg_real **arg, mg_real **res, mg_int *iw, mg_real *w, int mem);

typedef struct {
    const char *name;   /* C symbol of the function */
    mg_eval_fn eval;    /* NULL when the model does not provide it */
    int n_in, n_out;
    int sz_arg, sz_res, sz_iw, sz_w;
} mg_function;

typedef struct {
    const char *name;
    int n_joints;   /* N: joint angles theta, first in q */
    int n_elastic;  /* elastic coordinates q_e, after theta */
    int n_q;        /* N + n_elastic */
    int n_out;      /* end-effector output dimension (3 pose, 2 position, 1 angle) */
    const int *arm_modes;   /* n_joints entries: elastic coordinates of each body */
    const mg_real *K;        /* n_q x n_q stiffness, column-major */
    const mg_real *D;        /* n_q x n_q damping from the description, column-major */
    const mg_real *armature; /* n_joints entries, already included in M */

    /* full model: inputs (q[n_q]) or (q[n_q], qd[n_q]) */
    mg_function fk;        /* q -> p[n_out] */
    mg_function jac;       /* q -> J[n_out x n_q] */
    mg_function jdot;      /* q, qd -> dJ/dt [n_out x n_q] */
    mg_function jdot_qd;   /* q, qd -> Jdot qd [n_out] */
    mg_function mass;      /* q -> M[n_q x n_q] */
    mg_function coriolis;  /* q, qd -> C[n_q x n_q] (Christoffel) */
    mg_function bias;      /* q, qd -> h = C qd [n_q] */
    mg_function bundle;    /* q, qd -> M, h, p, J, Jdot qd */

    /* equivalent rigid robot (q_e = 0): inputs (theta[N]) or (theta[N], thetad[N]) */
    mg_function rigid_fk;
    mg_function rigid_jac;
    mg_function rigid_jdot_qd;
    mg_function rigid_mass;
    mg_function rigid_coriolis;
    mg_function rigid_ik;  /* p[n_out], branch[1] -> theta[N], ok[1]; eval NULL if none */

    /* forward dynamics of the plant mg_loop simulates, M qdd = B tau - h - K q - D qd with
     * B = [I_N; 0] (docs/forward_dynamics.md): inputs (q[n_q], qd[n_q], tau[N]) */
    mg_function fd;        /* -> qdd[n_q] */
    mg_function fd_derivs; /* -> qdd[n_q], dqdd/dq[n_q x n_q], dqdd/dqd[n_q x n_q],
                              dqdd/dtau[n_q x N]; eval NULL above FD_DERIVS_MAX_NQ */

    int sz_arg, sz_res, sz_iw, sz_w;  /* maxima over all functions above */
} mg_model;

#ifdef __cplusplus
}
#endif

#endif /* MG_MODEL_H */
