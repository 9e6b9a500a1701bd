/* mg_rigid_model.h - the descriptor of a generated rigid spatial arm (from URDF).
 *
 * A generated rigid model exports one `const mg_rigid_model <name>_model`. The functions
 * follow CasADi's calling convention exactly as in mg_model.h (mg_function: arg[] dense
 * inputs, res[] dense outputs, matrices column-major, caller-owned iw/w of at least
 * sz_iw/sz_w elements, return 0 on success). Nothing allocates, nothing is global.
 *
 * Conventions (Pinocchio's): q, qd, qdd have n entries (one per revolute joint, base to
 * tip); tau = M(q) qdd + h(q, qd) + g(q); the root link is the world frame; the end
 * frame's Jacobian is 6 x n with rows [linear; angular] in world axes, the linear part
 * being the velocity of the frame's origin (LOCAL_WORLD_ALIGNED).
 *
 * Header only: no runtime_c source is needed for it. The descriptor is defined by the
 * arm's generated <name>_model.c, its functions by <name>_casadi.c; mg_ctl.h is the
 * runtime written against it (docs/theory.md section 7.1 derives the functions).
 */
#ifndef MG_RIGID_MODEL_H
#define MG_RIGID_MODEL_H

#include "mg_model.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    const char *name;
    int n;                          /* joints = entries of q, qd, qdd, tau */
    const mg_real *gravity;          /* 3: world gravity vector the model was derived with */
    const mg_real *body_mass;        /* n: mass of each moving body (lumped links included) */
    const char *const *joint_names; /* n */
    const char *end_frame;          /* URDF link of the end frame */

    mg_function mass;     /* q -> M[n x n] */
    mg_function bias;     /* q, qd -> h[n] (Coriolis and centrifugal) */
    mg_function gravity_torque; /* q -> g[n] */
    mg_function nle;      /* q, qd -> h + g [n] */
    mg_function id;       /* q, qd, qdd -> tau[n] (inverse dynamics) */
    mg_function fk;       /* q -> p[3], R[3 x 3] (world <- end frame) */
    mg_function jac;      /* q -> J[6 x n] */
    /* the same with body i's whole spatial inertia scaled by s[i] (plant mismatch) */
    mg_function mass_s;   /* q, s -> M[n x n] */
    mg_function nle_s;    /* q, qd, s -> h + g [n] */
    /* forward dynamics qdd = M^-1 (tau - h - g), by M = L diag(d) L^T, and its Jacobians
     * (docs/forward_dynamics.md): inputs (q[n], qd[n], tau[n]) */
    mg_function fd;        /* -> qdd[n] */
    mg_function fd_derivs; /* -> qdd[n], dqdd/dq[n x n], dqdd/dqd[n x n], dqdd/dtau[n x n] */

    int sz_arg, sz_res, sz_iw, sz_w;  /* maxima over all functions above */
} mg_rigid_model;

#ifdef __cplusplus
}
#endif

#endif /* MG_RIGID_MODEL_H */
