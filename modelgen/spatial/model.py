"""Rigid spatial serial arms (from URDF): CasADi SX derivation, C generation, checks.

Conventions (those of Pinocchio, against which the tests compare):
- body i frame = body i-1 frame * (R0_i, p0_i) * rotation(axis_i, q_i); the root link is
  the world frame; gravity is a world vector (default [0, 0, -9.81]).
- M(q) joint-space inertia, h(q, qd) Coriolis and centrifugal torques, g(q) gravity
  torques, tau = M qdd + h + g (inverse dynamics), nle = h + g.
- pose of the end frame: position p (3) and rotation matrix R (3 x 3, world <- end).
- Jacobian 6 x n of the end frame, rows [linear; angular], both in world axes, linear
  part the velocity of the end frame's origin: Pinocchio's LOCAL_WORLD_ALIGNED.

Derivation (see `derive`): the spatial algebra is written out scalar by scalar on Python
lists whose constant entries stay Python floats, so every zero of the URDF's offsets and
axes folds away before CasADi sees it, and each joint transform is applied in two stages
(the constant origin, then an elementary rotation about a coordinate axis; a general
axis is first rotated onto z by a constant change of the body frame). Inverse
dynamics, h, g and h + g are recursive Newton-Euler (O(n)); M is the composite rigid
body algorithm in local frames (O(n^2)). `formulations()` builds the alternatives
(tau = M qdd + h + g, M = sum J_i^T I_i J_i) so their cost can be compared: see
`benchmarks/pinocchio_bench.py` and the numbers in the module's tests.

Plant/model mismatch: `mass_s(q, s)` and `nle_s(q, qd, s)` take a per-body factor s
(n entries) multiplying each body's whole spatial inertia (mass, first moment, rotational
inertia: the link's mass scaled with its centre of mass and radius of gyration kept).
M, h and g are linear in the inertias, so one generated model serves any mismatch at run
time; with s = 1 the products by 1.0 are exact, i.e. the plant equals the nominal model
bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.dynamics import derivatives, forward_dynamics
from modelgen.symbolic import GenFunction
from modelgen.description.urdf import RigidArm

# descriptor slots, in the order of mg_rigid_model (runtime_c/mg_rigid_model.h)
SLOTS = ("mass", "bias", "gravity_torque", "nle", "id", "fk", "jac", "mass_s", "nle_s",
         "fd", "fd_derivs")
DOCS = {
    "mass": "q -> M[n x n] joint-space inertia",
    "bias": "q, qd -> h[n] Coriolis and centrifugal torques",
    "gravity_torque": "q -> g[n] gravity torques",
    "nle": "q, qd -> h + g [n]",
    "id": "q, qd, qdd -> tau = M qdd + h + g [n] (inverse dynamics)",
    "fk": "q -> p[3], R[3 x 3] end frame position and orientation (world)",
    "jac": "q -> J[6 x n] end frame Jacobian, rows [linear; angular], world axes",
    "mass_s": "q, s -> M with body i's spatial inertia scaled by s[i]",
    "nle_s": "q, qd, s -> h + g with body i's spatial inertia scaled by s[i]",
    "fd": "q, qd, tau -> qdd = M^-1 (tau - h - g) (forward dynamics, M = L diag(d) L^T)",
    "fd_derivs": "q, qd, tau -> qdd, dqdd/dq, dqdd/dqd, dqdd/dtau = M^-1 "
                 "(-M^-1 dID/dx at fixed qdd, ID by RNEA)",
}


# ------------------------------------------------------------------ 3-vector algebra
# vectors: lists of 3 entries, each a Python float or a CasADi SX scalar

def _add(a, b):
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def _sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _scale(s, a):
    return [s * a[0], s * a[1], s * a[2]]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _mv(R, v):
    """R v for R a 3x3 list of rows."""
    return [R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3)]


def _mtv(R, v):
    """R^T v."""
    return [R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3)]


def _mm(A, B):
    return [[A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3)]
            for i in range(3)]


def _sym_rot(R, S):
    """R S R^T for symmetric S, computing the upper triangle once."""
    A = _mm(R, S)
    out = [[0.0] * 3 for _ in range(3)]
    for a in range(3):
        for b in range(a, 3):
            out[a][b] = A[a][0] * R[b][0] + A[a][1] * R[b][1] + A[a][2] * R[b][2]
            out[b][a] = out[a][b]
    return out


def _rot(k, c, s):
    """Rotation by angle t about coordinate axis k, given c = cos t, s = sin t."""
    if k == 0:
        return [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    if k == 1:
        return [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def _unit(k, s=1.0):
    e = [0.0, 0.0, 0.0]
    e[k] = s
    return e


def _consts(A):
    return [[float(v) for v in row] for row in np.asarray(A, float)]


# ------------------------------------------------------------------ the chain, normalised

@dataclass(frozen=True)
class _Link:
    R0: list      # constant rotation parent body -> this body's origin frame
    p0: list      # origin in the parent body frame
    k: int        # joint axis = sign * e_k in the body frame
    sign: float
    m: float
    h: list       # first moment m c (body frame)
    Io: list      # rotational inertia about the body origin (3x3)


def _axis_frame(a: np.ndarray) -> np.ndarray:
    """A rotation Ra with Ra e_z = a (a unit), entries snapped."""
    from modelgen.description.urdf import _snap
    z = np.asarray(a, float)
    t = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(t, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return _snap(np.column_stack([x, y, z]))


def chain(arm: RigidArm):
    """Bodies with coordinate-axis joints: (links, Re, pe) with the end frame moved along."""
    links = []
    Rprev = np.eye(3)   # change of frame applied to the previous body (x_new = Rprev^T x_old)
    for b in arm.bodies:
        a = np.array(b.axis)
        R0 = Rprev.T @ b.R0m
        p0 = Rprev.T @ np.array(b.p0)
        k = int(np.argmax(np.abs(a)))
        if abs(abs(a[k]) - 1.0) < 1e-15 and np.all(np.delete(a, k) == 0):
            Ra, sign = np.eye(3), float(np.sign(a[k]))
        else:
            Ra, k, sign = _axis_frame(a), 2, 1.0
        R0 = R0 @ Ra
        com = Ra.T @ np.array(b.com)
        Ic = Ra.T @ b.Ic @ Ra
        m = b.mass
        Io = Ic + m * (com @ com * np.eye(3) - np.outer(com, com))
        Io = 0.5 * (Io + Io.T)
        links.append(_Link(_consts(R0), [float(v) for v in p0], k, sign, float(m),
                           [float(v) for v in m * com], _consts(Io)))
        Rprev = Ra
    Re = Rprev.T @ np.array(arm.Re)
    pe = Rprev.T @ np.array(arm.pe)
    return links, _consts(Re), [float(v) for v in pe]


# ------------------------------------------------------------------ transforms (two stages)

def _joint_cs(L: _Link, qi):
    return ca.cos(qi), L.sign * ca.sin(qi)


def _motion_in(L: _Link, cs, w, v):
    """Motion vector (w, v) of the parent body (at its origin, its axes) -> this body."""
    w1 = _mtv(L.R0, w)
    v1 = _mtv(L.R0, _add(v, _cross(w, L.p0)))
    E = _rot(L.k, *cs)
    return _mtv(E, w1), _mtv(E, v1)


def _force_out(L: _Link, cs, n, f):
    """Force (n about this origin, f) of this body -> the parent body's origin and axes."""
    E = _rot(L.k, *cs)
    n1, f1 = _mv(E, n), _mv(E, f)
    fp = _mv(L.R0, f1)
    return _add(_mv(L.R0, n1), _cross(L.p0, fp)), fp


def _inertia_out(L: _Link, cs, m, h, Io):
    """Spatial inertia (m, h, Io) in this body frame -> the parent body frame."""
    E = _rot(L.k, *cs)
    h1, I1 = _mv(E, h), _sym_rot(E, Io)
    u = _mv(L.R0, h1)
    I2 = _sym_rot(L.R0, I1)
    p = L.p0
    up = _dot(u, p)
    pp = _dot(p, p)
    out = [[0.0] * 3 for _ in range(3)]
    for a in range(3):
        for b in range(a, 3):
            d = 1.0 if a == b else 0.0
            out[a][b] = (I2[a][b] - (p[a] * u[b] + u[a] * p[b]) + 2.0 * up * d
                         - m * (p[a] * p[b] - pp * d))
            out[b][a] = out[a][b]
    return m, _add(u, _scale(m, p)), out


# ------------------------------------------------------------------ algorithms

def rnea(links, q, qd, qdd, gravity, scale=None):
    """Recursive Newton-Euler: tau for (q, qd, qdd); qd or qdd may be None (zero)."""
    n = len(links)
    w, v = [0.0] * 3, [0.0] * 3
    aw, av = [0.0] * 3, [-float(x) for x in gravity]   # base acceleration -g
    cs = [_joint_cs(L, q[i]) for i, L in enumerate(links)]
    forces = []
    for i, L in enumerate(links):
        w, v = _motion_in(L, cs[i], w, v)
        aw, av = _motion_in(L, cs[i], aw, av)
        if qd is not None:
            wj = _unit(L.k, L.sign * qd[i])
            w = _add(w, wj)
            # a += v x (S qd)
            aw, av = _add(aw, _cross(w, wj)), _add(av, _cross(v, wj))
        if qdd is not None:
            aw = _add(aw, _unit(L.k, L.sign * qdd[i]))
        # f = I a + v x* (I v)
        n_ = _add(_mv(L.Io, aw), _cross(L.h, av))
        f_ = _sub(_scale(L.m, av), _cross(L.h, aw))
        if qd is not None:
            mn = _add(_mv(L.Io, w), _cross(L.h, v))
            mf = _sub(_scale(L.m, v), _cross(L.h, w))
            n_ = _add(n_, _add(_cross(w, mn), _cross(v, mf)))
            f_ = _add(f_, _cross(w, mf))
        if scale is not None:
            n_, f_ = _scale(scale[i], n_), _scale(scale[i], f_)
        forces.append([n_, f_])
    tau = [None] * n
    for i in range(n - 1, -1, -1):
        L = links[i]
        n_, f_ = forces[i]
        tau[i] = L.sign * n_[L.k]
        if i > 0:
            np_, fp = _force_out(L, cs[i], n_, f_)
            forces[i - 1][0] = _add(forces[i - 1][0], np_)
            forces[i - 1][1] = _add(forces[i - 1][1], fp)
    return tau


def crba(links, q, scale=None):
    """Composite rigid body algorithm in local frames: M as an n x n list."""
    n = len(links)
    cs = [_joint_cs(L, q[i]) for i, L in enumerate(links)]
    comp = []
    for i, L in enumerate(links):
        s = 1.0 if scale is None else scale[i]
        comp.append([s * L.m, _scale(s, L.h), [[s * x for x in row] for row in L.Io]])
    M = [[0.0] * n for _ in range(n)]
    for i in range(n - 1, -1, -1):
        L = links[i]
        m, h, Io = comp[i]
        e = _unit(L.k, L.sign)
        nF, fF = _mv(Io, e), _cross(e, h)        # F = Ic S
        M[i][i] = L.sign * nF[L.k]
        for j in range(i, 0, -1):
            nF, fF = _force_out(links[j], cs[j], nF, fF)
            Lp = links[j - 1]
            M[i][j - 1] = M[j - 1][i] = Lp.sign * nF[Lp.k]
        if i > 0:
            mp, hp, Ip = _inertia_out(L, cs[i], m, h, Io)
            c = comp[i - 1]
            c[0] = c[0] + mp
            c[1] = _add(c[1], hp)
            c[2] = [[c[2][a][b] + Ip[a][b] for b in range(3)] for a in range(3)]
    return M


def jtmj(links, q):
    """M = sum_i J_i^T I_i J_i with body Jacobians J_i in body frames (the alternative)."""
    n = len(links)
    cs = [_joint_cs(L, q[i]) for i, L in enumerate(links)]
    cols = []     # columns of the current body Jacobian: (w, v)
    M = [[0.0] * n for _ in range(n)]
    for i, L in enumerate(links):
        cols = [_motion_in(L, cs[i], w, v) for w, v in cols]
        cols.append((_unit(L.k, L.sign), [0.0] * 3))
        IJ = [(_add(_mv(L.Io, w), _cross(L.h, v)), _sub(_scale(L.m, v), _cross(L.h, w)))
              for w, v in cols]
        for a in range(i + 1):
            for b in range(a, i + 1):
                val = _dot(cols[a][0], IJ[b][0]) + _dot(cols[a][1], IJ[b][1])
                M[a][b] = M[a][b] + val
                M[b][a] = M[a][b]
    return M


def kinematics(links, Re, pe, q):
    """World pose (p, R) of the end frame and its 6 x n Jacobian (LOCAL_WORLD_ALIGNED)."""
    R = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    p = [0.0] * 3
    axes, origins = [], []
    for i, L in enumerate(links):
        p = _add(p, _mv(R, L.p0))
        R = _mm(_mm(R, L.R0), _rot(L.k, *_joint_cs(L, q[i])))
        axes.append([L.sign * R[r][L.k] for r in range(3)])
        origins.append(p)
    pE = _add(p, _mv(R, pe))
    RE = _mm(R, Re)
    J = []
    for z, o in zip(axes, origins):
        J.append(_cross(z, _sub(pE, o)) + z)
    return pE, RE, J


# ------------------------------------------------------------------ derivation

@dataclass
class Derivation:
    q: ca.SX
    qd: ca.SX
    qdd: ca.SX
    s: ca.SX
    M: ca.SX
    h: ca.SX
    g: ca.SX
    nle: ca.SX
    tau: ca.SX
    p: ca.SX
    R: ca.SX
    J: ca.SX
    M_s: ca.SX
    nle_s: ca.SX


def _col(xs):
    return ca.vertcat(*[ca.SX(x) if isinstance(x, float) else x for x in xs])


def _mat(rows):
    return ca.vertcat(*[ca.horzcat(*[ca.SX(x) if isinstance(x, float) else x for x in r])
                        for r in rows])


@lru_cache(maxsize=16)
def derive(arm: RigidArm, mass: str = "crba", inverse: str = "rnea") -> Derivation:
    """SX expressions of the arm; `mass` crba|jtmj, `inverse` rnea|mhg (M qdd + h + g)."""
    links, Re, pe = chain(arm)
    n = len(links)
    q, qd, qdd, s = (ca.SX.sym(nm, n) for nm in ("q", "qd", "qdd", "s"))
    qs, qds, qdds, ss = ([x[i] for i in range(n)] for x in (q, qd, qdd, s))
    gvec = arm.gravity
    zero = (0.0, 0.0, 0.0)
    M = _mat(crba(links, qs) if mass == "crba" else jtmj(links, qs))
    h = _col(rnea(links, qs, qds, None, zero))
    g = _col(rnea(links, qs, None, None, gvec))
    nle = _col(rnea(links, qs, qds, None, gvec))
    if inverse == "rnea":
        tau = _col(rnea(links, qs, qds, qdds, gvec))
    else:
        tau = ca.mtimes(M, qdd) + nle
    pE, RE, Jc = kinematics(links, Re, pe, qs)
    J = ca.horzcat(*[_col(c) for c in Jc])
    M_s = _mat(crba(links, qs, ss))
    nle_s = _col(rnea(links, qs, qds, None, gvec, ss))
    return Derivation(q, qd, qdd, s, M, h, g, nle, tau, _col(pE), _mat(RE), J, M_s, nle_s)


@lru_cache(maxsize=16)
def functions(arm: RigidArm, mass: str = "crba", inverse: str = "rnea") -> tuple:
    """The CasADi functions <model>_<slot> (SLOTS order), CSE applied."""
    d = derive(arm, mass, inverse)
    m = arm.cname
    opts = {"cse": True}
    q, qd, qdd, s = d.q, d.qd, d.qdd, d.s

    def F(slot, ins, outs, ni, no):
        return GenFunction(slot, ca.Function(f"{m}_{slot}", ins, [ca.densify(o) for o in outs],
                                             ni, no, opts), DOCS[slot])

    # forward dynamics: the factor of the CRBA M, the RNEA's h + g; its derivatives from
    # the RNEA differentiated with qdd held fixed (dynamics.derivatives)
    tau = ca.SX.sym("tau", d.q.numel())
    B = ca.SX.eye(d.q.numel())
    acc, factor = forward_dynamics(d.M, d.nle, B, tau)
    inverse = ca.Function("inverse_dynamics", [q, qd, d.qdd], [d.tau])
    dq, dqd, dtau = derivatives(inverse, q, qd, acc, factor, B)
    return (
        F("mass", [q], [d.M], ["q"], ["M"]),
        F("bias", [q, qd], [d.h], ["q", "qd"], ["h"]),
        F("gravity_torque", [q], [d.g], ["q"], ["g"]),
        F("nle", [q, qd], [d.nle], ["q", "qd"], ["nle"]),
        F("id", [q, qd, qdd], [d.tau], ["q", "qd", "qdd"], ["tau"]),
        F("fk", [q], [d.p, d.R], ["q"], ["p", "R"]),
        F("jac", [q], [d.J], ["q"], ["J"]),
        F("mass_s", [q, s], [d.M_s], ["q", "s"], ["M"]),
        F("nle_s", [q, qd, s], [d.nle_s], ["q", "qd", "s"], ["nle"]),
        F("fd", [q, qd, tau], [acc], ["q", "qd", "tau"], ["qdd"]),
        F("fd_derivs", [q, qd, tau], [acc, dq, dqd, dtau], ["q", "qd", "tau"],
          ["qdd", "dqdd_dq", "dqdd_dqd", "dqdd_dtau"]),
    )


def formulations(arm: RigidArm) -> dict:
    """Instruction counts after CSE of the alternative formulations (for the review)."""
    out = {}
    for mass in ("crba", "jtmj"):
        f = functions(arm, mass, "rnea")
        out[f"M: {mass}"] = f[0].fn.n_instructions()
    for inv in ("rnea", "mhg"):
        f = functions(arm, "crba", inv)
        out[f"id: {inv}"] = f[4].fn.n_instructions()
    return out


def evaluate(arm: RigidArm):
    """Numeric callables of the CasADi functions (numpy in, numpy out)."""
    fns = {g.slot: g.fn for g in functions(arm)}

    class _E:
        def __getattr__(self, slot):
            f = fns[slot]

            def call(*a):
                r = f(*a)
                if isinstance(r, (list, tuple)):
                    return tuple(np.array(x) for x in r)
                x = np.array(r)
                return x.ravel() if x.shape[1] == 1 else x
            return call
    return _E()
