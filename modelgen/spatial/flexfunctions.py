"""The CasADi functions of a three-dimensional arm with flexible links, one per descriptor
slot of `mg_model` (runtime_c/mg_model.h), as `planar.functions` gives them for the
planar models: the same slots, names <model>_<slot>, inputs and outputs, so that the
generated folder, its self-test and every runtime written against `mg_model` take it.

The output p is the end frame's position in the world (n_out = 3). The model is that
of `modelgen.spatial.flexible` (floating frame of reference, assumed modes; its mass
elements, their world positions r_e(x) and rotations R_e(x)); the velocity-dependent
terms are written in Kane's form over the same elements instead of the Christoffel
form of `flexible.bias`, which costs an order of magnitude more instructions:

    Jv_e = dr_e/dx,  Jw_e: omega_e = Jw_e xd  (world axes),  I_e = R_e I_e^body R_e^T
    M    = sum_e m_e Jv_e^T Jv_e + Jw_e^T I_e Jw_e
    C    = sum_e m_e Jv_e^T Jvdot_e + Jw_e^T (I_e Jwdot_e + [omega_e]x I_e Jw_e)
    g(x) = -sum_e m_e Jv_e^T g_world
    h    = C xd + g(x)                 (with gravity, as the planar models' h)

C satisfies C xd = d'Alembert's inertia force less M xdd and Mdot - 2C is
skew-symmetric (Mdot = sum m (Jvdot^T Jv + Jv^T Jvdot) + Jwdot^T I Jw + Jw^T I Jwdot
+ Jw^T ([w]I - I[w]) Jw, so Mdot - 2C = (skew) - Jw^T ([w]I + I[w]) Jw, skew as well);
it is not the Christoffel matrix in general (the factorisation of h is not unique).
K and D are the beams' (`flexible.derive`); the plant is M xdd + h + K x + D xd =
[tau; 0]. The equivalent rigid robot is the model at q_e = 0 (the URDF arm with each
beam's rigid mass distribution, `flexible.equivalent_rigid_urdf`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.description.flexurdf import FlexArm
from modelgen.dynamics import derivatives, forward_dynamics
from modelgen.spatial.flexible import derive_elements, stiffness_damping
from modelgen.symbolic import GenFunction

# the slots of mg_model, in its order (planar.functions.FUNCTIONS)
FUNCTIONS = ("fk", "jac", "jdot", "jdot_qd", "mass", "coriolis", "bias", "bundle",
             "rigid_fk", "rigid_jac", "rigid_jdot_qd", "rigid_mass", "rigid_coriolis",
             "rigid_ik", "fd", "fd_derivs")
FD_DERIVS_MAX_NQ = 24     # as for the planar models (planar.functions)
# fd_derivs differentiates the inverse dynamics along each of the n_q coordinates: about
# n_q times the instructions of M a + h. Above this budget it is not generated (eval
# NULL, as the descriptor allows; fd always is): in this Jacobian form the bundled
# example's (n_q = 11) would be 3.7e5 instructions, 18 MB of C that GCC -O2 takes
# minutes over. The O(n) recursive form would bring it in (docs/flexible_urdf.md).
FD_DERIVS_MAX_INSTRUCTIONS = 100000


def _skew(w):
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]),
                      ca.horzcat(-w[1], w[0], 0))


@dataclass
class Kane:
    x: ca.SX
    xd: ca.SX
    M: ca.SX
    C: ca.SX
    g: ca.SX
    h: ca.SX
    p: ca.SX
    J: ca.SX
    Jdot: ca.SX
    Jdqd: ca.SX
    K: np.ndarray
    D: np.ndarray
    n_joints: int


@lru_cache(maxsize=8)
def kane(arm: FlexArm) -> Kane:
    """M, C, g, h and the end position's kinematics as SX of x, xd (see the module)."""
    x, elems, pE, _ = derive_elements(arm)
    K, D = stiffness_damping(arm)
    n = x.numel()
    xd = ca.SX.sym("xd", n)
    gvec = ca.SX(np.array(arm.gravity, float))
    M = ca.SX.zeros(n, n)
    C = ca.SX.zeros(n, n)
    g = ca.SX.zeros(n, 1)
    hv = ca.SX.zeros(n, 1)           # C xd, element by element (O(n) per element)
    for e in elems:
        if e.m == 0.0 and not np.any(e.I):
            continue
        Jv = ca.jacobian(e.r, x)
        if e.m != 0.0:
            Jvd = ca.jtimes(Jv, x, xd)
            M = M + e.m * ca.mtimes(Jv.T, Jv)
            C = C + e.m * ca.mtimes(Jv.T, Jvd)
            hv = hv + e.m * ca.mtimes(Jv.T, ca.mtimes(Jvd, xd))
            g = g - e.m * ca.mtimes(Jv.T, gvec)
        if np.any(e.I):
            # body-frame angular Jacobian from the columns c1, c2, c3 of R: the body
            # components of omega are c2dot . c3, c3dot . c1, c1dot . c2
            c = [e.R[:, k] for k in range(3)]
            Jb = ca.vertcat(*[ca.mtimes(c[(k + 2) % 3].T, ca.jacobian(c[(k + 1) % 3], x))
                              for k in range(3)])
            Jbd = ca.jtimes(Jb, x, xd)
            Ib = ca.SX(e.I)
            IJ = ca.mtimes(Ib, Jb)
            w = ca.mtimes(Jb, xd)
            Sw = _skew(w)
            M = M + ca.mtimes(Jb.T, IJ)
            C = C + ca.mtimes(Jb.T, ca.mtimes(Ib, Jbd + ca.mtimes(Sw, Jb)) + ca.mtimes(Sw, IJ))
            hv = hv + ca.mtimes(Jb.T, ca.mtimes(Ib, ca.mtimes(Jbd, xd))
                                + ca.cross(w, ca.mtimes(Ib, w)))
    J = ca.jacobian(pE, x)
    Jdot = ca.jtimes(J, x, xd)
    h = hv + g
    return Kane(x, xd, M, C, g, h, pE, J, Jdot, ca.mtimes(Jdot, xd), K, D, arm.n_joints)


@lru_cache(maxsize=8)
def functions(arm: FlexArm, cse: bool = True) -> tuple[GenFunction, ...]:
    """The slot functions <model>_<slot> (FUNCTIONS order; rigid_ik absent: no closed
    form; fd_derivs absent above FD_DERIVS_MAX_NQ coordinates or FD_DERIVS_MAX_INSTRUCTIONS)."""
    k = kane(arm)
    m = arm.cname
    x, xd = k.x, k.xd
    nj, n = k.n_joints, x.numel()
    opts = {"cse": True} if cse else {}

    def F(slot, ins, outs, ni, no, doc):
        return GenFunction(slot, ca.Function(f"{m}_{slot}", ins, [ca.densify(o) for o in outs],
                                             ni, no, opts), doc)

    th, thd = ca.SX.sym("theta", nj), ca.SX.sym("thetad", nj)
    zq = ca.vertcat(th, ca.SX.zeros(n - nj))
    zqd = ca.vertcat(thd, ca.SX.zeros(n - nj))

    def rig(e):
        return ca.substitute(ca.substitute(e, x, zq), xd, zqd)

    Mrr, Crr = rig(k.M[:nj, :nj]), rig(k.C[:nj, :nj])
    pr, Jr, Jrd = rig(k.p), rig(k.J[:, :nj]), rig(k.Jdqd)
    out = [
        F("fk", [x], [k.p], ["q"], ["p"], "end frame position p(q) (world, 3)"),
        F("jac", [x], [k.J], ["q"], ["J"], "J(q) = dp/dq (3 x n_q)"),
        F("jdot", [x, xd], [k.Jdot], ["q", "qd"], ["Jdot"], "dJ/dt as a matrix"),
        F("jdot_qd", [x, xd], [k.Jdqd], ["q", "qd"], ["Jdot_qd"], "dJ/dt qd"),
        F("mass", [x], [k.M], ["q"], ["M"], "mass matrix M(q)"),
        F("coriolis", [x, xd], [k.C], ["q", "qd"], ["C"],
          "Coriolis matrix C(q, qd) in Kane's form (Mdot - 2C skew, not Christoffel)"),
        F("bias", [x, xd], [k.h], ["q", "qd"], ["h"], "h = C(q, qd) qd + g(q)"),
        F("bundle", [x, xd], [k.M, k.h, k.p, k.J, k.Jdqd], ["q", "qd"],
          ["M", "h", "p", "J", "Jdot_qd"], "M, h, p, J, Jdot qd in one call"),
        F("rigid_fk", [th], [pr], ["theta"], ["p"], "rigid equivalent p_r(theta)"),
        F("rigid_jac", [th], [Jr], ["theta"], ["J_r"], "rigid equivalent J_r(theta)"),
        F("rigid_jdot_qd", [th, thd], [Jrd], ["theta", "thetad"], ["Jdot_r_thetad"],
          "rigid equivalent dJ_r/dt thetad"),
        F("rigid_mass", [th], [Mrr], ["theta"], ["M_rr"], "rigid equivalent M_rr(theta)"),
        F("rigid_coriolis", [th, thd], [Crr], ["theta", "thetad"], ["C_rr"],
          "rigid equivalent C_rr(theta, thetad)"),
    ]
    tau = ca.SX.sym("tau", nj)
    K, D = ca.DM(k.K), ca.DM(k.D)
    B = ca.vertcat(ca.SX.eye(nj), ca.SX(n - nj, nj))
    qdd, factor = forward_dynamics(k.M, k.h + K @ x + D @ xd, B, tau)
    out.append(F("fd", [x, xd, tau], [qdd], ["q", "qd", "tau"], ["qdd"],
                 "qdd = M^-1 (B tau - h - K q - D qd), B = [I_N; 0], by M = L diag(d) L^T"))
    a = ca.SX.sym("a", n)
    inverse = ca.Function("inverse_dynamics", [x, xd, a], [k.M @ a + k.h + K @ x + D @ xd],
                          {"cse": True})
    if n <= FD_DERIVS_MAX_NQ and n * inverse.n_instructions() <= FD_DERIVS_MAX_INSTRUCTIONS:
        dq, dqd, dtau = derivatives(inverse, x, xd, qdd, factor, B)
        out.append(F("fd_derivs", [x, xd, tau], [qdd, dq, dqd, dtau], ["q", "qd", "tau"],
                     ["qdd", "dqdd_dq", "dqdd_dqd", "dqdd_dtau"],
                     "qdd and its Jacobians d/dq, d/dqd, d/dtau (-M^-1 dID/dx at fixed qdd)"))
    return tuple(out)
