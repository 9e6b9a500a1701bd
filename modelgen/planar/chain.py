"""Symbolic derivation of the planar flexible chain with CasADi SX.

Every material point of a body segment is r(x) = sum_j f_j(x) c_j(q): the segment's
reference point, its axis R(alpha) e1 and q_ei R(alpha) e2 for each assumed mode.
The Gram matrix G_jl = int f_j f_l dm holds exactly the thesis' constant integrals
(mass, first and second moments, rigid-elastic coupling, elastic mass), and

    M = sum_jl G_jl J_j^T J_l,     C = sum_jl G_jl J_j^T dJ_l/dt,     h = C qd,

with J_j = dc_j/dq. For particles the Christoffel symbols reduce to r_i . r_jk, so this C
*is* the Christoffel matrix (Mdot - 2C skew), at a fraction of the cost of
differentiating M. Kinematics follow docs/theory.md section 1 (tip frame R(alpha + psi'(l) q_e)).

These sums are the reference (`Derivation.M, C, h`: the review document, the checks'
exact derivatives). The code is generated from the same M, C, h regrouped as twists and
suffix sums of segment moments (`Derivation.composite`, see `_composite`): equal to
rounding, with a few operations per entry instead of a few per entry and segment.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.description.outputs import OUTPUTS
from modelgen.planar.bodies import body_integrals, damping, stiffness
from modelgen.planar.shapes import foreshortening, foreshortening_at, shape_at
from modelgen.description.spec import Robot, Rigid


def _rot(a):
    return ca.vertcat(ca.horzcat(ca.cos(a), -ca.sin(a)), ca.horzcat(ca.sin(a), ca.cos(a)))


def _dm(v) -> ca.DM:
    return ca.DM(np.asarray(v, dtype=float))


@dataclass
class Segment:
    """Reference point P, angle beta and the bases c_j with their Gram matrix."""
    P: ca.SX
    beta: ca.SX
    bases: list
    G: np.ndarray
    modes: tuple[int, int] | None = None   # (index in q of the first, count): arm segment
    # to the next segment's P: a e1 + (psi . q_e) e2 (psi None: no deflection term)
    link: tuple = (0.0, None)

    @classmethod
    def rigid(cls, P, beta):
        return cls(P, beta, [P, ca.vertcat(ca.cos(beta), ca.sin(beta))], np.zeros((2, 2)))

    def add_rigid(self, part: Rigid, offset: float):
        """A rigid part whose connecting face sits `offset` along the segment axis."""
        m, s = part.mass, part.mass * part.com
        self.G[:2, :2] += [[m, m * offset + s],
                           [m * offset + s, part.inertia + 2 * offset * s + m * offset ** 2]]

    def point(self, x: float):
        return self.P + x * self.bases[1]


@dataclass
class Derivation:
    robot: Robot
    q: ca.SX
    qd: ca.SX
    p: ca.SX            # end-effector output
    J: ca.SX
    Jdqd: ca.SX
    M: ca.SX
    C: ca.SX
    h: ca.SX
    K: np.ndarray
    D: np.ndarray
    segments: list = field(default_factory=list)
    # the same M, C, h in composite form (`_composite`): what the C code is generated
    # from; M, C, h above are the Gram sums of the theory, kept as its reference
    composite: Composite | None = None
    # gravity (robot.gravity): its potential V_g(q) = -g . int r dm and the generalised
    # force g(q) = dV_g/dq, which h includes (h = C qd + g); None without gravity
    potential: ca.SX | None = None
    gravity: ca.SX | None = None

    @property
    def n(self):
        return self.q.numel()

    def kinetic_energy(self):
        return 0.5 * ca.dot(self.qd, self.M @ self.qd)


def _add_foreshortening(A: Segment, fs, ah: float, qe, k: int):
    """The axial shortening -1/2 q_e^T H(x) q_e e1 of every arm point as more bases:
    f_p = H_p(x) with c_p = -gamma_p q_r q_s e1 (gamma 1/2 on the diagonal, 1 off it)."""
    e1 = A.bases[1]
    P = len(fs.pairs)
    n0 = len(A.bases)
    A.bases += [-(0.5 if r == s else 1.0) * qe[r] * qe[s] * e1 for r, s in fs.pairs]
    G = np.pad(A.G, ((0, P), (0, P)))
    f = slice(n0, n0 + P)
    G[0, f] = G[f, 0] = fs.SH
    G[1, f] = G[f, 1] = ah * fs.SH + fs.SxH
    G[2:2 + k, f] = fs.PsiH
    G[f, 2:2 + k] = fs.PsiH.T
    G[f, f] = fs.HH
    A.G = G


def _segments(robot: Robot, q: ca.SX):
    """Build every segment of the chain; also return the end-effector point and angle."""
    N = robot.n_joints
    stiff = robot.stiffening == "foreshortening" and not robot.rigid
    o, a = ca.SX.zeros(2), ca.SX(0)
    segs, ee = [], None
    i = N
    for j, bi in enumerate(body_integrals(robot)):
        a = a + q[j]
        qe = q[i:i + bi.n_modes]
        i += bi.n_modes
        A = Segment.rigid(o, a)
        A.add_rigid(bi.hub, 0.0)
        segs.append(A)
        ah = bi.hub_length
        if bi.arm is not None:
            ai, k = bi.arm, bi.n_modes
            e2 = ca.vertcat(-ca.sin(a), ca.cos(a))
            A.bases += [qe[r] * e2 for r in range(k)]
            fs = foreshortening(robot.bodies[j].arm) if stiff and k else None
            G = np.zeros((2 + k, 2 + k))
            G[:2, :2] = [[ai.mass, ai.mass * ah + ai.Sx],
                         [ai.mass * ah + ai.Sx, ai.mass * ah * ah + 2 * ah * ai.Sx + ai.Jx]]
            if k:
                G[0, 2:] = G[2:, 0] = ai.Spsi
                G[1, 2:] = G[2:, 1] = ah * ai.Spsi + ai.Sxpsi
                G[2:, 2:] = ai.Mee
            A.G = np.pad(A.G, ((0, k), (0, k))) + G
            l = bi.arm_length
            if fs is not None:
                _add_foreshortening(A, fs, ah, qe, k)
            if k:
                A.modes, A.link = (i - k, k), (ah + l, ai.psi_l)
                e = A.point(ah + l) + ca.dot(_dm(ai.psi_l), qe) * e2
                if fs is not None:
                    e = e - 0.5 * ca.dot(qe, _dm(fs.H_l) @ qe) * A.bases[1]
                B = Segment.rigid(e, a + ca.dot(_dm(ai.dpsi_l), qe))
                segs.append(B)
                end, off = B, 0.0
            else:
                end, off = A, ah + l
        else:
            end, off = A, ah
        if bi.tip is not None:
            end.add_rigid(bi.tip, off)
        if j == robot.ee_body:
            ee = _point(robot, bi, A, end, off, qe, robot.ee_x)
        off += bi.tip_length
        if j == N - 1 and robot.payload is not None:
            end.add_rigid(robot.payload, off)
        end.link = (off, None)
        o, a = end.point(off), end.beta
    return segs, ee


def _point(robot, bi, A: Segment, end: Segment, end_off: float, qe, x: float):
    """Material point at distance x along the body's undeformed axis, and its angle."""
    ah = bi.hub_length
    if x <= ah or bi.arm is None:
        return A.point(x), A.beta
    if x <= ah + bi.arm_length:
        ps, dps = shape_at(robot.bodies[robot.ee_body].arm, x - ah)
        if bi.n_modes == 0:
            return A.point(x), A.beta
        e2 = ca.vertcat(-ca.sin(A.beta), ca.cos(A.beta))
        r = A.point(x) + ca.dot(_dm(ps), qe) * e2
        if robot.stiffening == "foreshortening":
            Hs = foreshortening_at(robot.bodies[robot.ee_body].arm, x - ah)
            r = r - 0.5 * ca.dot(qe, _dm(Hs) @ qe) * A.bases[1]
        return r, A.beta + ca.dot(_dm(dps), qe)
    return end.point(end_off + x - ah - bi.arm_length), end.beta


# ------------------------------------------------ composite (recursive) form of M, C, h
#
# The same M, C and h as the Gram sums in `derive`, reorganised so that the work grows
# like n_q^2 with a small constant: the Gram sums pay about 2 x (bases) multiply-adds per
# entry for every segment outboard of the entry's coordinates, which is what made the
# generated C (and its compile time) grow faster than n_q^2.
#
# Every column of the Jacobian field u_i(r) = dr/dq_i is a planar twist on the segments
# outboard of coordinate i (the set T_i): u_i = w_i S (r - p) + tau_i^p for any reference
# point p, with S the rotation by +90 degrees, w_i constant (1 for a joint, psi_k'(l) for
# an elastic coordinate) and tau_i^p the velocity of p per unit rate of q_i; an elastic
# coordinate adds its deformation phi_k(x) e2 on its own arm. The sets are nested
# (theta_1 > q_1. > theta_2 > q_2. ... from the base) and start at a segment reference
# point P (joint: its joint, tau = 0; elastic: the arm end E, tau = psi_k(l) e2). So
#   M_ij = int u_i . u_j dm,  C_ij = int u_i . d/dt(u_j) dm,  h_i = int u_i . a0 dm
# (a0: the acceleration field at zero joint acceleration) reduce, for i inboard of j, to
# suffix sums over T_j of a few moments about P_j (mass m, c = int rho dm, J = int |rho|^2
# dm, L = int rho . nu dm, Pi = int nu dm, the inertial force F = int (S rho, 1) . a0 dm;
# rho = r - P_j, nu = v(r) - v(P_j)) dotted with the twist of the other coordinate, and
# h to the same suffix sums of F in O(n_q) (Newton-Euler in this notation). The
# coordinates of one arm share their base point E, so their twists anywhere are
# tau_k = w_k rho + psi_k u (rho = S (P - E), u = e2): each entry costs two multiplies
# and an add on top of two dot products per (arm or joint, coordinate) pair. All vectors
# are relative (link vectors, relative velocities; never positions from the base), so
# nothing cancels beyond the Gram form's own rounding: a high mode's twist (w of
# hundreds) taken about the base would. Own moments of a segment about its P (x along
# e1 from P, modes phi_k on an arm, s_k = G[0, 2+k], sx_k = G[1, 2+k]):
#   c = G01 e1 + (sum_k s_k q_k) e2,  J = G11 + q_e^T Mee q_e,
#   int phi_k rho dm = sx_k e1 + (Mee q_e)_k e2.

def _rot90(a):
    return (-a[1], a[0])


def _num(x) -> bool:
    return isinstance(x, (int, float))


def _mul(k, x):
    """k * x with the python numbers 0 and 1 folded (CasADi keeps 1.0 * x as a product)."""
    for a, b in ((k, x), (x, k)):
        if _num(a):
            if a == 0:
                return 0
            if a == 1:
                return b
    return k * x


def _sum(*xs):
    out = 0
    for x in xs:
        if _num(x) and x == 0:
            continue
        out = x if _num(out) and out == 0 else out + x
    return out


def _vadd(*vs):
    return (_sum(*(v[0] for v in vs)), _sum(*(v[1] for v in vs)))


def _vscale(k, a):
    return (_mul(k, a[0]), _mul(k, a[1]))


def _vdot(a, b):
    return _sum(_mul(a[0], b[0]), _mul(a[1], b[1]))


_ZERO = (0, 0)


@dataclass
class _Coord:
    """One coordinate; _composite adds its 3-vectors (rotation part, translation part)
    about its group's base point: hM (M), gC (C, i inboard), lam and mu (C, i outboard),
    the "o" variants of these used with coordinates inboard of its arm, and hb (h)."""
    index: int            # position in q
    w: float              # rotation rate of T_i per unit rate of q_i
    psi: float            # velocity of the group's base point per unit rate, along u
    group: int
    mode: int = -1        # mode number on its arm (elastic coordinates)


@dataclass
class _Group:
    """A joint (one coordinate, base point its joint O, u = 0) or the elastic
    coordinates of one arm (base point the arm end E, u = e2 of the arm). For a member
    i, tau_i = w_i rho + psi_i u and d/dt tau_i = w_i rhod + psi_i ud at every segment
    of T (rho = S (P_s - base), rhod its rate)."""
    start: int            # first segment of T
    members: list
    u: tuple = _ZERO
    ud: tuple = _ZERO
    arm: int = -1         # the arm segment (elastic)
    rho: dict = field(default_factory=dict)
    rhod: dict = field(default_factory=dict)


def _segment_moments(segs, qs, qds):
    """Per segment: frame, own moments about P, the link vector to the next P."""
    sg = []
    for s in segs:
        G = s.G
        e1 = (s.bases[1][0], s.bases[1][1])
        e2 = _rot90(e1)
        d = dict(m=float(G[0, 0]), e1=e1, e2=e2, c=_vscale(float(G[0, 1]), e1),
                 J=float(G[1, 1]), L=0, arm=None)
        if s.modes:
            i0, k = s.modes
            qe, qde = qs[i0:i0 + k], qds[i0:i0 + k]
            sk = [float(G[0, 2 + r]) for r in range(k)]
            Mq = [_sum(*(_mul(float(G[2 + r, 2 + l]), qe[l]) for l in range(k)))
                  for r in range(k)]
            d["c"] = _vadd(d["c"], _vscale(_sum(*(_mul(sk[r], qe[r]) for r in range(k))),
                                           e2))
            d["J"] = _sum(d["J"], *(_mul(qe[r], Mq[r]) for r in range(k)))
            d["L"] = _sum(*(_mul(qde[r], Mq[r]) for r in range(k)))     # int rho . delta
            d["arm"] = dict(sk=sk, sx=[float(G[1, 2 + r]) for r in range(k)], Mq=Mq,
                            sig=_sum(*(_mul(sk[r], qde[r]) for r in range(k))))
        a, psi = s.link
        ld, ldd = 0, 0          # the link's deflection along e2, and its rate
        if psi is not None:
            i0, k = s.modes
            ld = _sum(*(_mul(float(psi[r]), qs[i0 + r]) for r in range(k)))
            ldd = _sum(*(_mul(float(psi[r]), qds[i0 + r]) for r in range(k)))
        d.update(la=a, ld=ld, ldd=ldd, ell=_vadd(_vscale(a, e1), _vscale(ld, e2)))
        sg.append(d)
    return sg


def _composite(robot: Robot, q: ca.SX, qd: ca.SX, segs: list) -> "Composite":
    """M, C, h of the chain from twists and suffix sums of segment moments."""
    n, ns = q.numel(), len(segs)
    qs = [q[i] for i in range(n)]
    qds = [qd[i] for i in range(n)]
    sg = _segment_moments(segs, qs, qds)
    bis = body_integrals(robot)
    # groups in nesting order; the segments' rotation rates W
    groups, coords = [], []
    W, b = 0, 0
    for si, s in enumerate(segs):
        if si and segs[si - 1].modes:           # a B segment: its arm's group starts here
            sg[si]["W"] = W
            continue
        # an A segment: body b's joint
        groups.append(_Group(si, [_Coord(b, 1.0, 0.0, len(groups))]))
        W = _sum(W, qds[b])
        sg[si]["W"] = W
        if s.modes:
            ai, (i0, k) = bis[b].arm, s.modes
            WA = W
            g = _Group(si + 1, [], u=sg[si]["e2"], ud=_vscale(_mul(-1, WA), sg[si]["e1"]),
                       arm=si)
            for r in range(k):
                g.members.append(_Coord(i0 + r, float(ai.dpsi_l[r]), float(ai.psi_l[r]),
                                        len(groups), r))
                W = _sum(W, _mul(float(ai.dpsi_l[r]), qds[i0 + r]))
            groups.append(g)
        b += 1
    for g in groups:
        coords += g.members
    for d in sg:
        # d/dt of the link vector: rotation of the segment plus the arm's deflection rate
        d["elld"] = _vadd(_vscale(d["W"], _rot90(d["ell"])), _vscale(d["ldd"], d["e2"]))
    # rho = S (P_s - base) and its rate along T: rho^{s+1} = rho^s + S ell_s
    for g in groups:
        r, rd = _ZERO, _ZERO
        g.rho[g.start], g.rhod[g.start] = r, rd
        for si in range(g.start, ns - 1):
            r = _vadd(r, _rot90(sg[si]["ell"]))
            rd = _vadd(rd, _rot90(sg[si]["elld"]))
            g.rho[si + 1], g.rhod[si + 1] = r, rd
    # acceleration of each P at zero joint acceleration: A_{s+1} = A_s + W_s S elld_s,
    # minus W_A ldd e1 where an arm's coordinates start (d/dt of psi_k e2 = -psi_k W_A e1)
    Acc = _ZERO
    for si, d in enumerate(sg):
        d["A"] = Acc
        if si + 1 < ns:
            Acc = _vadd(Acc, _vscale(d["W"], _rot90(d["elld"])),
                        _vscale(_mul(_mul(-1, d["W"]), d["ldd"]), d["e1"]))
    # own velocity moments and inertial forces about P
    for d in sg:
        m, c, Wd, A = d["m"], d["c"], d["W"], d["A"]
        sig = d["arm"]["sig"] if d["arm"] else 0
        d["Pi"] = _vadd(_vscale(Wd, _rot90(c)), _vscale(sig, d["e2"]))
        d["Fw"] = _sum(_mul(_mul(2, Wd), d["L"]), _vdot(_rot90(c), A))
        d["Ft"] = _vadd(_vscale(_mul(_mul(-1, Wd), Wd), c),
                        _vscale(_mul(_mul(-2, Wd), sig), d["e1"]), _vscale(m, A))
    # suffix sums about each segment's P
    X = None
    for si in range(ns - 1, -1, -1):
        d = sg[si]
        if X is None:
            X = {k: d[k] for k in ("m", "c", "J", "L", "Pi", "Fw", "Ft")}
        else:
            l, ld, mp = d["ell"], d["elld"], X["m"]
            X = dict(m=d["m"] + mp,
                     c=_vadd(d["c"], X["c"], _vscale(mp, l)),
                     J=_sum(d["J"], X["J"], _mul(2, _vdot(l, X["c"])), _mul(mp, _vdot(l, l))),
                     L=_sum(d["L"], X["L"], _vdot(l, X["Pi"]), _vdot(X["c"], ld),
                            _mul(mp, _vdot(l, ld))),
                     Pi=_vadd(d["Pi"], X["Pi"], _vscale(mp, ld)),
                     Fw=_sum(d["Fw"], X["Fw"], _vdot(_rot90(l), X["Ft"])),
                     Ft=_vadd(d["Ft"], X["Ft"]))
        d["X"] = X
    # per-coordinate 3-vectors (rotation part, translation part) about its base point
    for g in groups:
        X = sg[g.start]["X"]
        m, Sc, SPi = X["m"], _rot90(X["c"]), _rot90(X["Pi"])
        for cc in g.members:
            w = cc.w
            t, td = _vscale(cc.psi, g.u), _vscale(cc.psi, g.ud)
            cc.hM = (_sum(_mul(w, X["J"]), _vdot(Sc, t)), _vadd(_vscale(m, t), _vscale(w, Sc)))
            cc.gC = (_sum(_mul(w, X["L"]), _vdot(Sc, td)), _vadd(_vscale(w, SPi), _vscale(m, td)))
            cc.lam = _sum(_mul(w, X["L"]), _vdot(t, SPi))
            cc.mu = cc.hM[1]
            cc.hb = _sum(_mul(w, X["Fw"]), _vdot(t, X["Ft"]))
            cc.hMo, cc.gCo, cc.lamo, cc.muo = cc.hM, cc.gC, cc.lam, cc.mu
            if g.arm < 0:
                continue
            # its deformation phi_k e2 on its own arm A meets the twist of a coordinate i
            # inboard of A; taken at E (tau_i^A = tau_i^E - w_i S ell_A) these terms fold
            # into the 3-vectors used for such i (the "o" variants; e1 . e2 = 0 used)
            d = sg[g.arm]
            r, WA = cc.mode, d["W"]
            sk, sx, Mq = d["arm"]["sk"][r], d["arm"]["sx"][r], d["arm"]["Mq"][r]
            MqE = _sum(Mq, _mul(-sk, d["ld"]))      # int phi_k (r - E) . e2 dm
            ske2 = _vscale(sk, d["e2"])
            cc.hMo = (_sum(cc.hM[0], sx - sk * d["la"]), _vadd(cc.hM[1], ske2))
            cc.gCo = (_sum(cc.gC[0], _mul(WA, MqE)),
                      _vadd(cc.gC[1], _vscale(_mul(-WA, sk), d["e1"])))
            cc.lamo = _sum(cc.lam, _mul(-WA, MqE))
            cc.muo = _vadd(cc.mu, ske2)
            # h: int phi_k e2 . a0 dm on the arm = -W_A^2 (Mee q_e)_k + s_k e2 . A_A
            cc.hb = _sum(cc.hb, _mul(_mul(-WA, WA), Mq), _vdot(ske2, d["A"]))
    h = [0] * n
    for cc in coords:
        h[cc.index] = cc.hb
    mee = {gi: segs[g.arm].G[2:, 2:] for gi, g in enumerate(groups) if g.arm >= 0}
    parts = (groups, mee, robot)
    return Composite(_entries(*parts, "M"), _entries(*parts, "C"),
                     ca.vertcat(*[ca.SX(x) for x in h]),
                     {w: _Cut(parts, w) for w in ("M", "C")})


def _entries(groups, mee, robot: Robot, which: str, cut=lambda key, v: v,
             upper=False) -> ca.SX:
    """M or C (n x n) from the groups' rho, u and the coordinates' 3-vectors; every such
    value passes through cut(key, value) first (see _Cut). upper: M's entries on and
    above the diagonal only (in the order of q), zeros below."""
    n = sum(len(g.members) for g in groups)
    X = [[0] * n for _ in range(n)]
    for G, gj in enumerate(groups):
        s = gj.start
        for bj, cj in enumerate(gj.members):
            j = cj.index
            for g, gi in enumerate(groups[:G + 1]):
                same = g == G
                extra = gj.arm >= 0 and not same    # i inboard of j's arm
                o = "o" if extra else ""
                rho = cut(("rho", g, s), gi.rho[s])
                u = cut(("u", g), gi.u)
                members = gi.members[:bj + 1] if same else gi.members
                if which == "M":
                    v = cut(("hM" + o, G, bj), getattr(cj, "hM" + o))
                    al, be = _sum(v[0], _vdot(rho, v[1])), _vdot(u, v[1])
                    for ci in members:
                        x = _sum(_mul(ci.w, al), _mul(ci.psi, be))
                        if same and gi.arm >= 0:
                            x = _sum(x, float(mee[G][ci.mode, cj.mode]))
                        i = ci.index
                        if upper:
                            X[min(i, j)][max(i, j)] = x
                        else:
                            X[i][j] = X[j][i] = x
                    continue
                # C_ij, i inboard of (or equal to) j
                v = cut(("gC" + o, G, bj), getattr(cj, "gC" + o))
                al, be = _sum(v[0], _vdot(rho, v[1])), _vdot(u, v[1])
                # C_ji = w_i lam_j + (d/dt tau_i) . mu_j
                rhod = cut(("rhod", g, s), gi.rhod[s])
                ud = cut(("ud", g), gi.ud)
                lam = cut(("lam" + o, G, bj), getattr(cj, "lam" + o))
                mu = cut(("mu" + o, G, bj), getattr(cj, "mu" + o))
                al2, be2 = _sum(lam, _vdot(rhod, mu)), _vdot(ud, mu)
                for ci in members:
                    X[ci.index][j] = _sum(_mul(ci.w, al), _mul(ci.psi, be))
                    if ci is not cj:
                        X[j][ci.index] = _sum(_mul(ci.w, al2), _mul(ci.psi, be2))
    if which == "M":
        for j, bd in enumerate(robot.bodies):
            X[j][j] = _sum(X[j][j], bd.armature)
    return ca.reshape(ca.vertcat(*[ca.SX(X[i][j]) for j in range(n) for i in range(n)]),
                      n, n)


class _Cut:
    """M or C in two stages, for code that splits them into several C functions: the
    values the entries are built from (`defs`, a function of q, qd: the groups' rho, u
    and the coordinates' 3-vectors, O(n_q) of them) and the entries as a function of
    symbols `z` standing for them (`X`; for M its upper triangle, the rest mirrored by
    the caller). Each entry then costs a few multiply-adds of z, and the columns of one
    group share their dot products, so X splits into column blocks of whole groups
    that share nothing but z. Constants stay in X."""

    def __init__(self, parts, which: str):
        self._defs, self._syms, self._memo = [], [], {}
        self.X = _entries(*parts, which, self._cut, upper=which == "M")
        self.defs = ca.vertcat(*self._defs) if self._defs else ca.SX(0, 1)
        self.z = ca.vertcat(*self._syms) if self._syms else ca.SX(0, 1)
        groups = parts[0]
        # column ranges of q that hold whole groups (a joint; an arm's coordinates)
        self.groups = [(g.members[0].index, g.members[-1].index + 1) for g in groups]

    def _cut(self, key, v):
        if key not in self._memo:
            self._memo[key] = self._symbolise(v)
        return self._memo[key]

    def _symbolise(self, v):
        if isinstance(v, tuple):
            return tuple(self._symbolise(x) for x in v)
        if _num(v):
            return v
        if v.is_constant():
            return float(v)
        s = ca.SX.sym(f"z{len(self._syms)}")
        self._defs.append(v)
        self._syms.append(s)
        return s


@dataclass
class Composite:
    """M, C, h in composite form, and M, C cut into two stages (`_Cut`)."""
    M: ca.SX
    C: ca.SX
    h: ca.SX
    cut: dict


@lru_cache(maxsize=16)
def derive(robot: Robot) -> Derivation:
    """Cached: Robot is immutable, and the SX graphs are only read afterwards."""
    n = robot.n_q
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    segs, (pos, phi) = _segments(robot, q)
    M = ca.SX.zeros(n, n)
    C = ca.SX.zeros(n, n)
    h = ca.SX.zeros(n)
    for s in segs:
        Js = [ca.jacobian(c, q) for c in s.bases]
        Jds = [ca.jtimes(Jc, q, qd) for Jc in Js]
        acc = [Jd @ qd for Jd in Jds]       # c_j'' at zero joint acceleration
        for jj, Jj in enumerate(Js):
            if Jj.nnz() == 0:
                continue
            W = sum((s.G[jj, ll] * Js[ll] for ll in range(len(Js)) if s.G[jj, ll]),
                    ca.SX.zeros(2, n))
            # The axis R(beta) e1 paired with itself gives J1^T dJ1/dt = 0 identically
            # (beta is linear in q); leaving it out is exact and removes a roundoff of
            # eps * inertia * betadot^2 that CasADi cannot simplify away.
            cor = [ll for ll in range(len(Js)) if s.G[jj, ll] and not jj == ll == 1]
            Wd = sum((s.G[jj, ll] * Jds[ll] for ll in cor), ca.SX.zeros(2, n))
            M += Jj.T @ W
            C += Jj.T @ Wd
            h += Jj.T @ sum((s.G[jj, ll] * acc[ll] for ll in cor), ca.SX.zeros(2))
    for j, b in enumerate(robot.bodies):
        M[j, j] += b.armature
    M = ca.triu(M) + ca.triu(M, False).T   # exact symmetry; halves what CSE must find
    p = OUTPUTS[robot.output].expression(pos, phi, ca.vertcat, ca.atan2)
    J = ca.jacobian(p, q)
    Jdqd = ca.jtimes(J @ qd, q, qd)
    if robot.stiffening == "foreshortening" and not robot.rigid and robot.n_elastic:
        # the composite recursion assumes arm ends that move linearly with q_e; with the
        # quadratic shortening the code is generated from the Gram sums themselves
        comp = Composite(M, C, h, {})
    else:
        comp = _composite(robot, q, qd, segs)
    Vg = grav = None
    if robot.gravity is not None:
        Vg, grav = gravity_terms(robot, q, segs)
        h = h + grav
        comp = Composite(comp.M, comp.C, comp.h + grav, comp.cut)
    return Derivation(robot, q, qd, p, J, Jdqd, M, C, h, stiffness(robot), damping(robot),
                      segs, comp, Vg, grav)


def gravity_terms(robot: Robot, q: ca.SX, segs: list):
    """V_g(q) = -g . int r dm = -g . sum_seg sum_j G_0j c_j (f_0 = 1, so the first Gram
    row holds each basis' mass moment), and g(q) = dV_g/dq by reverse differentiation."""
    gx, gy = robot.gravity.vector
    gv = ca.DM([gx, gy])
    V = ca.SX(0)
    for s in segs:
        for j, c in enumerate(s.bases):
            if s.G[0, j]:
                V = V - float(s.G[0, j]) * ca.dot(gv, c)
    return V, ca.gradient(V, q)


def rigid_expressions(dv: Derivation):
    """M_rr, C_rr, J_r, J_r' theta_dot of the equivalent rigid robot (q_e = 0)."""
    N = dv.robot.n_joints
    th, thd = ca.SX.sym("theta", N), ca.SX.sym("thetad", N)
    sub_q = ca.vertcat(th, ca.SX.zeros(dv.n - N))
    sub_qd = ca.vertcat(thd, ca.SX.zeros(dv.n - N))
    M, C = dv.composite.M, dv.composite.C
    f = ca.Function("tmp", [dv.q, dv.qd], [M[:N, :N], C[:N, :N], dv.J[:, :N], dv.p])
    Mrr, Crr, Jr, pr = f(sub_q, sub_qd)
    Jrd = ca.jtimes(Jr @ thd, th, thd)
    return th, thd, Mrr, Crr, Jr, Jrd, pr
