"""Three-dimensional arms with flexible links (modelgen.description.flexurdf): the model.

Floating frame of reference with assumed modes. Each beam is clamped in its link's
(joint) frame at the link origin and runs along its axis e1; in the beam's axes
(e1, e2, e3) the point at arc length s, 0 <= s <= L, sits at

    r(s) = [s, v(s), w(s)],  v = sum_i psi_i(s) a_i,  w = sum_i psi_i(s) b_i,

and its cross-section is turned by R_s(s) = Rz(v'(s)) Ry(-w'(s)) Rx(theta(s)), theta =
sum_k chi_k(s) c_k: bending in the two planes (e1, e2) and (e1, e3), twist about e1. The
beam is inextensible and shear-free (Euler-Bernoulli); its cross-section carries the
polar inertia (kg m^2/m) about e1 only (no bending rotary inertia). The child joint (or
the end frame) is carried by the end section: position r(L), rotation R_s(L).

Shapes (`shapes`): "polynomial": s^2, s^3, ... for bending and s, s^2, ... for torsion,
mass-orthonormalised (so the exact static cantilever solutions under an end force,
moment and torque lie in the span of two bending and one torsion mode); "eigen": the
clamped-free Euler-Bernoulli eigenfunctions and the clamped-free torsion eigenfunctions
sin((2k-1) pi s / 2L), normalised the same way. Integrals over s are Gauss-Legendre sums
(exact for the polynomial basis' mass and stiffness matrices).

Coordinates x = [q (joints, URDF order), then per beam (base to tip) a, b, c].

This first version is written in Lagrangian (Jacobian) form, not yet in O(n) recursive
form: every mass element (each rigid body's centre of mass, each quadrature section of
a beam) has its world position and rotation as CasADi SX of x; then
    M = sum m Jv^T Jv + Jw^T I_world Jw,
    bias = d(M)/dt xd - 1/2 d(xd^T M xd)/dx   (Coriolis and centrifugal, Christoffel),
    gravity_torque = dV/dx, V = -sum m g . r,
and K = blockdiag(0, EI int psi'' psi''^T, GJ int chi' chi'^T), D = damping K per beam.
Equations of motion: M xdd + bias + gravity_torque + D xd + K x = [tau; 0].
With no modes the model is the URDF arm whose flexible links carry the beam's rigid
mass distribution (`equivalent_rigid_urdf`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.description.flexurdf import Beam, FlexArm

GAUSS_POLY_EXTRA = 4     # Gauss points beyond the polynomial degree need
GAUSS_EIGEN = 24         # Gauss points for the transcendental eigen shapes


# ------------------------------------------------------------------ shape functions

@dataclass(frozen=True)
class Shapes:
    """One beam's shapes at the quadrature points s (weights w) and at the end L."""
    s: np.ndarray
    w: np.ndarray
    psi: np.ndarray          # (nb, ng) bending shape values
    dpsi: np.ndarray         # (nb, ng) slopes
    chi: np.ndarray          # (nt, ng) twist shapes
    psi_L: np.ndarray        # (nb,)
    dpsi_L: np.ndarray
    chi_L: np.ndarray
    Kb: np.ndarray           # int psi'' psi''^T ds (nb, nb)  (times EI)
    Kt: np.ndarray           # int chi' chi'^T ds   (nt, nt)  (times GJ)


def _eigen_beta(i: int) -> float:
    """i-th root (1-based) of 1 + cos b cosh b = 0 by Newton from the asymptote."""
    b = (2 * i - 1) * math.pi / 2
    for _ in range(60):
        f = math.cos(b) + 1.0 / math.cosh(b)
        df = -math.sin(b) - math.tanh(b) / math.cosh(b)
        step = f / df
        b -= step
        if abs(step) < 1e-15 * b:
            break
    return b


def _bending_raw(basis, n, L, x):
    """Unnormalised bending shapes: values, slopes, curvatures at x (each (n, len x))."""
    if basis == "polynomial":
        v = [(x / L) ** (k + 1) for k in range(1, n + 1)]
        d = [(k + 1) * x ** k / L ** (k + 1) for k in range(1, n + 1)]
        dd = [(k + 1) * k * x ** (k - 1) / L ** (k + 1) for k in range(1, n + 1)]
        return tuple(np.array(a, float).reshape(n, len(x)) for a in (v, d, dd))
    vs, ds, dds = [], [], []
    for i in range(1, n + 1):
        bL = _eigen_beta(i)
        b = bL / L
        sig = (math.cosh(bL) + math.cos(bL)) / (math.sinh(bL) + math.sin(bL))
        t = b * x
        vs.append(np.cosh(t) - np.cos(t) - sig * (np.sinh(t) - np.sin(t)))
        ds.append(b * (np.sinh(t) + np.sin(t) - sig * (np.cosh(t) - np.cos(t))))
        dds.append(b * b * (np.cosh(t) + np.cos(t) - sig * (np.sinh(t) + np.sin(t))))
    return tuple(np.array(a, float).reshape(n, len(x)) for a in (vs, ds, dds))


def _torsion_raw(basis, n, L, x):
    if basis == "polynomial":
        v = np.array([(x / L) ** k for k in range(1, n + 1)])
        d = np.array([k * x ** (k - 1) / L ** k for k in range(1, n + 1)])
        return v.reshape(n, len(x)), d.reshape(n, len(x))
    k = np.arange(1, n + 1)[:, None] * 1.0
    a = (2 * k - 1) * math.pi / (2 * L)
    return np.sin(a * x), a * np.cos(a * x)


@lru_cache(maxsize=64)
def shapes(beam: Beam) -> Shapes:
    L, nb, nt = beam.length, beam.bending, beam.torsion
    ng = GAUSS_EIGEN if beam.basis == "eigen" else max(nb, nt) + 1 + GAUSS_POLY_EXTRA
    xg, wg = np.polynomial.legendre.leggauss(ng)
    s, w = 0.5 * L * (xg + 1.0), 0.5 * L * wg
    ends = np.array([L])
    pv, pd, pdd = _bending_raw(beam.basis, nb, L, s)
    pvL, pdL, _ = _bending_raw(beam.basis, nb, L, ends)
    tv, td = _torsion_raw(beam.basis, nt, L, s)
    tvL, _ = _torsion_raw(beam.basis, nt, L, ends)

    def normalise(vals, mass):
        """T with (T vals) mass-orthonormal: int (T v)(T v)^T mass ds = I."""
        if vals.shape[0] == 0:
            return np.zeros((0, 0))  # no modes
        G = (vals * (mass * w)) @ vals.T
        Lc = np.linalg.cholesky(G)
        return np.linalg.inv(Lc)

    Tb = normalise(pv, beam.mass_per_length)
    Tt = normalise(tv, beam.polar_inertia if nt else 1.0)
    psi, dpsi, ddpsi = Tb @ pv, Tb @ pd, Tb @ pdd
    chi, dchi = Tt @ tv, Tt @ td
    return Shapes(s, w, psi, dpsi, chi, (Tb @ pvL).ravel(), (Tb @ pdL).ravel(),
                  (Tt @ tvL).ravel(), (ddpsi * w) @ ddpsi.T, (dchi * w) @ dchi.T)


# ------------------------------------------------------------------ geometry (SX)

def _axis_rot(axis, q):
    """Rodrigues rotation about a unit axis (numbers) by angle q (SX)."""
    k = np.asarray(axis, float)
    K = ca.SX(np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]]))
    return ca.SX.eye(3) + ca.sin(q) * K + (1.0 - ca.cos(q)) * ca.mtimes(K, K)


def _elem(k, t):
    c, s = ca.cos(t), ca.sin(t)
    if k == 0:
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if k == 1:
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def section_rotation(dv, dw, th):
    """R_s = Rz(v') Ry(-w') Rx(theta), in the beam's axes."""
    return ca.mtimes(ca.mtimes(_elem(2, dv), _elem(1, -dw)), _elem(0, th))


@dataclass
class _Element:
    """A mass element: world position r, rotation R, mass, inertia about r (own axes)."""
    r: ca.SX
    R: ca.SX
    m: float
    I: np.ndarray


@dataclass
class Derivation:
    x: ca.SX
    xd: ca.SX
    M: ca.SX
    g: ca.SX
    K: np.ndarray
    D: np.ndarray
    p: ca.SX
    R: ca.SX
    J: ca.SX
    n_joints: int
    n_modes: int


def _modal(beam: Beam, xs, off):
    nb, nt = beam.bending, beam.torsion
    a = xs[off:off + nb]
    b = xs[off + nb:off + 2 * nb]
    c = xs[off + 2 * nb:off + 2 * nb + nt]
    return a, b, c


def _lin(coef, vars_):
    """sum_i coef[i] * vars_[i] (0 when there are none)."""
    out = ca.SX(0)
    for ci, vi in zip(coef, vars_):
        out = out + float(ci) * vi
    return out


def derive_elements(arm: FlexArm):
    """(x, elements, end position, end rotation)."""
    bodies = arm.rigid.bodies
    beam_of = {b.body: b for b in arm.beams}
    n = len(bodies) + arm.n_modes
    x = ca.SX.sym("x", n)
    xs = [x[i] for i in range(n)]
    off = len(bodies)
    Ratt, patt = ca.SX.eye(3), ca.SX.zeros(3)   # the frame the next joint's origin is in
    elems = []
    for i, body in enumerate(bodies):
        R0 = ca.SX(np.array(body.R0, float))
        p0 = np.array(body.p0, float)
        beam_prev = beam_of.get(i - 1)
        if beam_prev is not None:       # the origin sits at the beam's end (checked)
            p0 = p0 - beam_prev.length * np.array(beam_prev.frame[0])
        p = patt + ca.mtimes(Ratt, ca.SX(p0))
        R = ca.mtimes(ca.mtimes(Ratt, R0), _axis_rot(body.axis, xs[i]))
        beam = beam_of.get(i)
        if beam is None:
            Ic = np.array(body.inertia, float)
            elems.append(_Element(p + ca.mtimes(R, ca.SX(np.array(body.com, float))), R,
                                  body.mass, Ic))
            Ratt, patt = R, p
            continue
        sh = shapes(beam)
        a, b, c = _modal(beam, xs, off)
        off += beam.n_modes
        F = np.array(beam.frame, float)          # rows e1, e2, e3 in the link frame
        RF = ca.mtimes(R, ca.SX(F.T))            # world <- beam axes
        Isec = np.diag([1.0, 0.0, 0.0])
        for g in range(len(sh.s)):
            v = _lin(sh.psi[:, g], a)
            w = _lin(sh.psi[:, g], b)
            local = ca.vertcat(float(sh.s[g]), v, w)
            Rs = section_rotation(_lin(sh.dpsi[:, g], a), _lin(sh.dpsi[:, g], b),
                                  _lin(sh.chi[:, g], c))
            wg = float(sh.w[g])
            elems.append(_Element(p + ca.mtimes(RF, local), ca.mtimes(RF, Rs),
                                  beam.mass_per_length * wg, beam.polar_inertia * wg * Isec))
        local = ca.vertcat(beam.length, _lin(sh.psi_L, a), _lin(sh.psi_L, b))
        RsL = section_rotation(_lin(sh.dpsi_L, a), _lin(sh.dpsi_L, b), _lin(sh.chi_L, c))
        patt = p + ca.mtimes(RF, local)
        Ratt = ca.mtimes(ca.mtimes(RF, RsL), ca.SX(F))   # back to link axes, deformed
    # the end frame, on the last body
    last = len(bodies) - 1
    beam = beam_of.get(last)
    pe = np.array(arm.rigid.pe, float)
    if beam is not None and not beam.end_at_tip:
        Ratt, patt = R, p                        # at the root: rigidly attached
    elif beam is not None:
        pe = pe - beam.length * np.array(beam.frame[0])
    pE = patt + ca.mtimes(Ratt, ca.SX(pe))
    RE = ca.mtimes(Ratt, ca.SX(np.array(arm.rigid.Re, float)))
    return x, elems, pE, RE


def _omega_jac(R, x):
    """Jw (3 x n) with omega_world = Jw xd, from R(x): [dR/dx_k R^T] = skew(Jw[:, k])."""
    n = x.numel()
    cols = []
    for k in range(n):
        dR = ca.jacobian(R, x[k])         # d vec(R)/dx_k, column-major
        dRm = ca.reshape(dR, 3, 3)
        S = ca.mtimes(dRm, R.T)
        cols.append(ca.vertcat(S[2, 1], S[0, 2], S[1, 0]))
    return ca.horzcat(*cols)


@lru_cache(maxsize=8)
def derive(arm: FlexArm) -> Derivation:
    x, elems, pE, RE = derive_elements(arm)
    n = x.numel()
    nj = arm.n_joints
    xd = ca.SX.sym("xd", n)
    gvec = ca.SX(np.array(arm.gravity, float))
    M = ca.SX.zeros(n, n)
    V = ca.SX(0)
    for e in elems:
        if e.m == 0.0 and not np.any(e.I):
            continue
        Jv = ca.jacobian(e.r, x)
        M = M + e.m * ca.mtimes(Jv.T, Jv)
        if np.any(e.I):
            Jw = _omega_jac(e.R, x)
            Iw = ca.mtimes(ca.mtimes(e.R, ca.SX(e.I)), e.R.T)
            M = M + ca.mtimes(ca.mtimes(Jw.T, Iw), Jw)
        V = V - e.m * ca.dot(gvec, e.r)
    g = ca.gradient(V, x)
    K, D = stiffness_damping(arm)
    Jv = ca.jacobian(pE, x)
    Jw = _omega_jac(RE, x)
    return Derivation(x, xd, M, g, K, D, pE, RE, ca.vertcat(Jv, Jw), nj, arm.n_modes)


def stiffness_damping(arm: FlexArm):
    """K = blockdiag(0 (joints), per beam EI_y Kb, EI_z Kb, GJ Kt) and D = damping K."""
    nj = arm.n_joints
    n = nj + arm.n_modes
    K = np.zeros((n, n))
    D = np.zeros((n, n))
    off = nj
    for b in arm.beams:
        sh = shapes(b)
        nb = b.bending
        blk = np.zeros((b.n_modes, b.n_modes))
        blk[:nb, :nb] = b.EI[0] * sh.Kb
        blk[nb:2 * nb, nb:2 * nb] = b.EI[1] * sh.Kb
        blk[2 * nb:, 2 * nb:] = b.GJ * sh.Kt
        K[off:off + b.n_modes, off:off + b.n_modes] = blk
        D[off:off + b.n_modes, off:off + b.n_modes] = b.damping * blk
        off += b.n_modes
    return K, D


@lru_cache(maxsize=8)
def bias(arm: FlexArm) -> ca.SX:
    """Coriolis and centrifugal terms, d(M)/dt xd - 1/2 d(xd^T M xd)/dx (the costly part
    of the derivation, so apart from `derive`)."""
    d = derive(arm)
    Mxd = ca.mtimes(d.M, d.xd)
    return ca.mtimes(ca.jacobian(Mxd, d.x), d.xd) - 0.5 * ca.gradient(ca.dot(d.xd, Mxd), d.x)


@lru_cache(maxsize=8)
def functions(arm: FlexArm) -> dict:
    """CasADi functions of x (and xd): mass, bias, gravity_torque, nle, fk, jac."""
    d = derive(arm)
    h = bias(arm)
    m, x, xd = arm.cname, d.x, d.xd
    opts = {"cse": True}
    F = lambda nm, ins, outs: ca.Function(f"{m}_{nm}", ins, [ca.densify(o) for o in outs],
                                          opts)
    return {
        "mass": F("mass", [x], [d.M]),
        "bias": F("bias", [x, xd], [h]),
        "gravity_torque": F("gravity_torque", [x], [d.g]),
        "nle": F("nle", [x, xd], [h + d.g]),
        "fk": F("fk", [x], [d.p, d.R]),
        "jac": F("jac", [x], [d.J]),
    }


def equivalent_rigid_urdf(arm: FlexArm, text: str) -> str:
    """The URDF text with each flexible link's <inertial> replaced by its beam's rigid
    mass distribution (mass mu L at L/2 along the axis, mu L^3/12 across, polar inertia
    times L about the axis): the arm the model equals with no modes."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(text)
    for b in arm.beams:
        link = next(el for el in root.findall("link") if el.get("name") == b.link)
        for el in link.findall("inertial"):
            link.remove(el)
        F = np.array(b.frame, float)
        L, mu = b.length, b.mass_per_length
        I = (mu * L ** 3 / 12.0) * (np.outer(F[1], F[1]) + np.outer(F[2], F[2])) \
            + b.polar_inertia * L * np.outer(F[0], F[0])
        c = 0.5 * L * F[0]
        inn = ET.SubElement(link, "inertial")
        ET.SubElement(inn, "origin", xyz=" ".join(repr(float(v)) for v in c), rpy="0 0 0")
        ET.SubElement(inn, "mass", value=repr(float(mu * L)))
        ET.SubElement(inn, "inertia", ixx=repr(float(I[0, 0])), ixy=repr(float(I[0, 1])), ixz=repr(float(I[0, 2])),
                      iyy=repr(float(I[1, 1])), iyz=repr(float(I[1, 2])), izz=repr(float(I[2, 2])))
    return ET.tostring(root, encoding="unicode")


def frequencies(arm: FlexArm, q, max_iter: int = 50):
    """Natural frequencies (rad/s, ascending) with the joints locked at q, about the
    static equilibrium of the elastic coordinates in gravity (Newton on
    K_ee x_e + g_e(q, x_e) = 0), stiffness K_ee + d g_e / d x_e (the gravity term of the
    deformed kinematics; no geometric stiffening: the beams are inextensible and their
    foreshortening is not modelled yet). Returns (omega, x_e at the equilibrium).
    Raises ValueError when the equilibrium is not found (numerical failure)."""
    d = derive(arm)
    nj, ne = d.n_joints, d.n_modes
    q = np.asarray(q, float).ravel()
    xe = ca.SX.sym("xe", ne)
    sub = ca.vertcat(ca.DM(q), xe)
    g_e = ca.substitute(d.g[nj:], d.x, sub)
    M_e = ca.substitute(d.M[nj:, nj:], d.x, sub)
    Kee = d.K[nj:, nj:]
    res = ca.Function("res", [xe], [ca.mtimes(ca.DM(Kee), xe) + g_e,
                                     ca.DM(Kee) + ca.jacobian(g_e, xe), M_e])
    x = np.zeros(ne)
    for _ in range(max_iter):
        r, Kt, _ = (np.array(v) for v in res(x))
        step = np.linalg.solve(Kt, r.ravel())
        x = x - step
        if np.abs(step).max() <= 1e-13 * max(1.0, np.abs(x).max()):
            break
    else:
        raise ValueError(f"{arm.source}: no static equilibrium of the elastic coordinates "
                         f"at q = {q.tolist()} within {max_iter} Newton steps")
    _, Kt, M = (np.array(v) for v in res(x))
    Kt = 0.5 * (Kt + Kt.T)
    Lc = np.linalg.cholesky(0.5 * (M + M.T))
    Li = np.linalg.inv(Lc)
    lam = np.sort(np.linalg.eigvalsh(Li @ Kt @ Li.T))
    return np.sqrt(np.clip(lam, 0.0, None)), x
