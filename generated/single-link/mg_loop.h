/* mg_loop.h - decoupled PD joint loop at the controller rate around a simulated plant.
 *
 * tau_k = sat(tau_ff + Kp (theta_d - theta_m) + Kd (thetad_d - thetad_m)), held for one
 * period (zero-order hold) while the plant - the full flexible model with the
 * description's own damping - is integrated by ROS34PW2, a linearly implicit
 * Rosenbrock-W method of order 3 whose matrix carries the stiff linear part (K q + D v)
 * exactly, so its stability does not depend on the stiff elastic and damping eigenvalues.
 * The sub-steps per period follow from the slow modes alone (docs/runtime.md). The
 * former explicit RK4 (sub-steps from the spectral radius) is kept behind
 * mg_loop_set_integrator, for comparison and as a fine-step reference.
 * Optional torque saturation, encoder quantisation and encoder noise (a seeded,
 * deterministic Gaussian sequence; docs/runtime.md), and the plant effects of a real
 * arm (all off by default; docs/runtime.md "Friction, drive lag and delay"): joint
 * friction, a first-order current-loop lag of the applied torque (N extra plant states,
 * integrated with the plant) and a one-sample computation delay (a buffer of N). */
#ifndef MG_LOOP_H
#define MG_LOOP_H

#include <stddef.h>
#include <stdint.h>
#include "mg_model.h"
#include "mg_status.h"
#include "mg_work.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    const mg_real *Kp, *Kd; /* N gains each */
    mg_real Ts;             /* controller period [s] */
    mg_real tau_max;        /* saturation |tau_i| <= tau_max; 0: none */
    mg_real quantum;        /* encoder resolution [rad]; 0: exact angles and rates */
    mg_real noise;          /* standard deviation of the encoder angle noise [rad]; 0: none.
                               > 0: measured angle = quantise(theta + noise * n_k), n_k
                               standard normal, rate = backward difference of it (as with
                               quantum > 0). Set it (0) in every caller: not defaulted. */
    uint64_t seed;          /* seed of the noise sequence (read only when noise > 0) */
    /* The plant effects (set all three in every caller: not defaulted; NULL, 0, 0: none).
       friction: NULL, or MG_LOOP_FRICTION (5) values per joint, joint after joint:
       viscous [N m s/rad], coulomb, stribeck [N m], stribeck_velocity, velocity [rad/s]
       (> 0 both); the joint torque tau_f(w) = viscous w + (coulomb + (stribeck - coulomb)
       exp(-(w / stribeck_velocity)^2)) tanh(w / velocity) opposes the joint rate w.
       bandwidth: the drive's current loop [rad/s], tau_a' = bandwidth (u - tau_a); 0: the
       applied torque is the command. delay: 0 or 1 controller samples between the
       command and the drive (the drive holds the static equilibrium's torques before). */
    const mg_real *friction;
    mg_real bandwidth;
    int delay;
} mg_loop_params;
#define MG_LOOP_FRICTION 5

/* The noise generator: xoshiro256** (Blackman & Vigna) seeded by splitmix64, standard
 * normals by Box-Muller (both of a pair used, in order). No hidden state: it lives here. */
typedef struct {
    uint64_t s[4];
    mg_real spare;
    int has_spare;
} mg_rng;
void mg_rng_seed(mg_rng *g, uint64_t seed);
uint64_t mg_rng_next(mg_rng *g);
mg_real mg_rng_normal(mg_rng *g); /* finite: |value| <= sqrt(-2 log 2^-53) < 8.58 */
/* n standard normals of the stream of `seed` (the sequence a loop with that seed adds,
 * divided by its noise, joint by joint, tick by tick). MG_E_ARG for NULL out or n < 0. */
int mg_rng_normals(uint64_t seed, mg_real *out, long n);

enum { MG_LOOP_ROS34PW2 = 0, MG_LOOP_RK4 = 1 }; /* plant integrators */
#define MG_LOOP_MAX_SUB 1000000                 /* bound on sub-steps per period */

typedef struct {
    const mg_model *m;
    int n, N, nsub, integrator, nsub_ros, nsub_rk4;
    mg_real Ts, tau_max, quantum, omega_max, omega_slow, noise, bandwidth;
    int nz, has_friction, delay; /* nz: plant states, 2 n_q (+ n_joints with a lag) */
    long k;
    mg_rng rng;
    mg_real *Kp, *Kd, *z, *th_prev, *thm, *zs, *zt, *ks, *c, *M, *Mn, *S, *h, *f, *tau, *mw, *pw,
        *Jw, *rows, /* rows: per column of K, then of D, the range of its nonzero rows */
        *fx;        /* 5 N friction values, N delayed commands, N applied, N W-slopes */
    mg_int *miw;
} mg_loop;

mg_worksize mg_loop_work_size(const mg_model *m);
int mg_loop_init(mg_loop *s, const mg_model *m, const mg_loop_params *p, const mg_real *theta0,
                 mg_real *rwork, size_t n_real, mg_int *iwork, size_t n_int);
/* One controller tick. Outputs the torque commanded over [t_k, t_k+1) (the drive's
 * input: the applied torque itself without a lag or a delay) and the plant at t_k
 * (before the step): tip p (n_out), q (n_q). Any output pointer but tau may be NULL. */
int mg_loop_step(mg_loop *s, const mg_real *tau_ff, const mg_real *theta_d,
                 const mg_real *thetad_d, mg_real *tau, mg_real *p_tip, mg_real *q);
/* Selects the plant integrator (MG_LOOP_ROS34PW2, the default, or MG_LOOP_RK4) and its
 * sub-steps per period: nsub in 1..MG_LOOP_MAX_SUB fixes them, 0 restores that
 * integrator's own rule (MG_E_ARG for RK4 when its rule exceeds MG_LOOP_MAX_SUB). May be
 * called between steps; the state is kept. */
int mg_loop_set_integrator(mg_loop *s, int integrator, int nsub);
/* Sub-steps per period of the current integrator; -1 for NULL. */
int mg_loop_substeps(const mg_loop *s);
/* The plant state at the next tick (after the last step): q, v (n_q each, either may be
 * NULL). MG_E_ARG for a NULL s. */
int mg_loop_state(const mg_loop *s, mg_real *q, mg_real *v);
/* The joint torques the drives apply at the next tick (n_joints): the lag's state with a
 * bandwidth, else the (delayed) command of the last step. MG_E_ARG for NULL. */
int mg_loop_applied(const mg_loop *s, mg_real *tau);
/* tau_f(w) of one joint's MG_LOOP_FRICTION values (above), and its slope d tau_f / dw
 * into *slope when not NULL. */
mg_real mg_loop_friction(const mg_real *fr, mg_real w, mg_real *slope);

#ifdef __cplusplus
}
#endif

#endif /* MG_LOOP_H */
