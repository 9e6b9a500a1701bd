"""An independent planar nonlinear finite-element model of a flexible chain (numpy only).

It shares no code and no formulation with modelgen: it reads the description TOML itself
and discretises every arm into beam elements instead of assumed modes.

Formulation
-----------
Body n has a floating frame at its joint axis with absolute angle alpha_n. Its arm (length
L, rho A, EI, EA) is cut into `n_el` elements; node i carries the axial displacement u_i,
the transverse displacement w_i and the cross-section rotation phi_i, all in the body
frame. Node 0 is clamped to the hub end (u = w = phi = 0). Within an element u is linear
and w is a Hermite cubic in (w, phi) at both ends, so a material point at x along the arm
sits at

    r(x) = o_n + R(alpha_n) [a + x + u(x), w(x)]

(a = hub length). The kinetic energy 1/2 int |r_t|^2 dm is integrated with five Gauss
points per element, which is exact for these polynomials: this is the consistent mass,
and it keeps every inertial coupling of the large rotation (centrifugal, Coriolis, the
axial-transverse coupling). The strain energy is

    U = 1/2 int EA eps^2 dx + 1/2 int EI w''^2 dx,     eps = u' + 1/2 w'^2,

the moderate-rotation (von Karman) strain, taken as its mean over each element (the
field-consistent membrane strain: with linear u and cubic w, the pointwise strain cannot
vanish in inextensional bending, and an element would lock in membrane). Axial tension from spin or from gravity enters
through eps and stiffens bending (the geometric stiffness int N w'^2); nothing about it is
added by hand. The arm end carries the tip body and the next joint, turned by phi_L:
alpha_end = alpha_n + phi_L. Hubs, tips and the payload are rigid bodies (mass, inertia
about the face, centroid on the axis). Gravity g*d acts on every particle and rigid body.

Equations of motion in q = [theta; nodal dofs of every arm]:

    M(q) qdd + h(q, qd) + dU/dq - Q_g(q) = B tau.

Kinematics are sums of terms R(c.q) (w0 + W q) with c.q linear (every frame angle is a sum
of joint angles and nodal rotations), so r, dr/dq and the convective acceleration
(dJ/dt) qd come out in closed form. The linearisations used for frequencies are central
differences of the exact residual; the time integrator is Newmark (trapezoidal by default)
with Newton iterations on an exact elastic tangent.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

_S = np.array([[0.0, -1.0], [1.0, 0.0]])
_GX, _GW = np.polynomial.legendre.leggauss(5)
_GX = (_GX + 1) / 2           # on [0, 1]
_GW = _GW / 2


def _rot(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, -s], [s, c]])


@dataclass
class Rigid:
    length: float = 0.0
    mass: float = 0.0
    inertia: float = 0.0        # about the connecting face
    com: float = 0.0            # face -> centroid distance along the axis


@dataclass
class Beam:
    length: float
    mass: float
    EI: float
    EA: float | None = None     # None: inextensible in effect (radius of gyration L/1000)

    def ea(self) -> float:
        return self.EA if self.EA is not None else self.EI * (1000.0 / self.length) ** 2


@dataclass
class Link:
    hub: Rigid
    arm: Beam | None = None
    tip: Rigid | None = None
    armature: float = 0.0


@dataclass
class Term:
    """Points r = R(c.q) (w0 + W q): c (n,), w0 (P, 2), W (P, 2, n)."""
    c: np.ndarray
    w0: np.ndarray
    W: np.ndarray


def _rigid(d) -> Rigid:
    return Rigid(float(d.get("length", 0.0)), float(d.get("mass", 0.0)),
                 float(d.get("inertia", 0.0)), float(d.get("com", 0.0)))


def read_toml(path) -> dict:
    """The parts of a modelgen planar description this reference uses, read directly."""
    data = tomllib.loads(Path(path).read_text())
    links = []
    for b in data["body"]:
        arm = None
        if "arm" in b:
            a = b["arm"]
            arm = Beam(float(a["length"]), float(a["mass"]), float(a["EI"]))
        links.append(Link(_rigid(b["hub"]), arm, _rigid(b["tip"]) if "tip" in b else None,
                          float(b.get("armature", 0.0))))
    payload = _rigid(data["payload"]) if "payload" in data else None
    g = np.zeros(2)
    if "gravity" in data:
        gr = data["gravity"]
        g = float(gr.get("g", 9.81)) * np.asarray(gr.get("direction", [0.0, -1.0]), float)
    ee = data.get("end_effector", {})
    return dict(links=links, payload=payload, gravity=g, ee_body=int(ee.get("body", len(links))) - 1,
                ee_x=ee.get("x"), output=ee.get("output", "pose"))


class FEChain:
    """The chain of `links` with `n_el` beam elements per arm, gravity vector `gravity`."""

    def __init__(self, links, payload=None, gravity=(0.0, 0.0), n_el: int = 8,
                 ee_body: int | None = None, ee_x: float | None = None, output: str = "pose"):
        self.links = list(links)
        self.payload = payload
        self.g = np.asarray(gravity, float)
        self.n_el = n_el
        self.N = len(self.links)
        # dof layout: joints, then (u, w, phi) of nodes 1..n_el of every arm, body by body
        self.off = []
        k = self.N
        for ln in self.links:
            self.off.append(k if ln.arm is not None else None)
            k += 3 * n_el if ln.arm is not None else 0
        self.n = k
        self.ee_body = self.N - 1 if ee_body is None else ee_body
        self.ee_x = ee_x
        self.output = output
        self._build()

    @classmethod
    def from_toml(cls, path, n_el: int = 8, EA: float | None = None, gravity=None) -> "FEChain":
        d = read_toml(path)
        for ln in d["links"]:
            if ln.arm is not None:
                ln.arm.EA = EA
        g = d["gravity"] if gravity is None else np.asarray(gravity, float)
        return cls(d["links"], d["payload"], g, n_el, d["ee_body"], d["ee_x"], d["output"])

    # ------------------------------------------------------------ element interpolation
    def _arm_rows(self, b: int, x: np.ndarray):
        """Rows mapping q to u(x), w(x), w'(x), w''(x) on arm b (x in [0, L], shape (P,))."""
        L = self.links[b].arm.length
        h = L / self.n_el
        x = np.atleast_1d(np.asarray(x, float))
        e = np.minimum((x / h).astype(int), self.n_el - 1)
        s = x / h - e
        P = x.size
        U, Wv, W1, W2 = (np.zeros((P, self.n)) for _ in range(4))
        H = np.stack([1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3),
                      3 * s**2 - 2 * s**3, h * (-s**2 + s**3)], 1)
        H1 = np.stack([-6 * s + 6 * s**2, h * (1 - 4 * s + 3 * s**2),
                       6 * s - 6 * s**2, h * (-2 * s + 3 * s**2)], 1) / h
        H2 = np.stack([-6 + 12 * s, h * (-4 + 6 * s), 6 - 12 * s, h * (-2 + 6 * s)], 1) / h**2
        o = self.off[b]
        for p in range(P):
            for j, node in enumerate((e[p], e[p] + 1)):
                if node == 0:
                    continue
                iu = o + 3 * (node - 1)
                U[p, iu] = (1 - s[p]) if j == 0 else s[p]
                for row, Hm in ((Wv, H), (W1, H1), (W2, H2)):
                    row[p, iu + 1] = Hm[p, 2 * j]
                    row[p, iu + 2] = Hm[p, 2 * j + 1]
        return U, Wv, W1, W2

    def dof(self, b: int, node: int, which: str) -> int:
        """Index of u, w or phi of node (1..n_el) of arm b."""
        return self.off[b] + 3 * (node - 1) + "uwp".index(which)

    # -------------------------------------------------------------------- assembly
    def _build(self):
        n = self.n
        e_th = np.eye(n)
        self.particles = []     # (terms, masses)   point masses of the arms
        self.bodies = []        # (terms, mass, I_G, angle vector)   rigid bodies
        self.beams = []         # per arm: element data for the strain energy
        self.frames = []        # per body: (origin terms, alpha, end terms, alpha_end)
        origin, alpha_prev = [], np.zeros(n)

        def pt(terms, c, w0):
            return terms + [Term(c, np.atleast_2d(np.asarray(w0, float)), np.zeros((1, 2, n)))]

        for b, ln in enumerate(self.links):
            alpha = alpha_prev + e_th[b]
            hub = ln.hub
            if hub.mass or hub.inertia:
                self.bodies.append((pt(origin, alpha, [hub.com, 0.0]), hub.mass,
                                    hub.inertia - hub.mass * hub.com**2, alpha))
            if ln.arm is not None:
                arm = ln.arm
                L, h = arm.length, arm.length / self.n_el
                xg = (np.arange(self.n_el)[:, None] + _GX[None, :]).ravel() * h
                wg = np.tile(_GW * h, self.n_el)
                U, Wv, W1, W2 = self._arm_rows(b, xg)
                P = xg.size
                w0 = np.stack([hub.length + xg, np.zeros(P)], 1)
                W = np.stack([U, Wv], 1)
                terms = [Term(t.c, np.repeat(t.w0, P, 0), np.repeat(t.W, P, 0)) for t in origin]
                terms.append(Term(alpha, w0, W))
                self.particles.append((terms, arm.mass / L * wg))
                # strain-energy data: per element the mean axial strain
                # eps_e = (u2 - u1)/h + 1/(2h) int w'^2 dx (constant along the element, which
                # keeps inextensional bending free of membrane locking), and w'' at the
                # Gauss points for the bending energy
                elems = []
                for e in range(self.n_el):
                    sl = slice(5 * e, 5 * e + 5)
                    du = np.zeros(n)
                    if e:
                        du[self.dof(b, e, "u")] = -1.0 / h
                    du[self.dof(b, e + 1, "u")] = 1.0 / h
                    idx = np.flatnonzero(np.abs(W1[sl]).sum(0))
                    G = (W1[sl][:, idx].T * wg[sl]) @ W1[sl][:, idx] / h
                    elems.append((du, idx, G))
                self.beams.append((elems, W2, wg, arm.ea(), arm.EI, h))
                iL = self.dof(b, self.n_el, "u")
                Wend = np.zeros((1, 2, n))
                Wend[0, 0, iL] = 1.0
                Wend[0, 1, iL + 1] = 1.0
                end = origin + [Term(alpha, np.array([[hub.length + L, 0.0]]), Wend)]
                alpha_end = alpha + e_th[iL + 2]
            else:
                end = pt(origin, alpha, [hub.length, 0.0])
                alpha_end = alpha
            tip = ln.tip
            if tip is not None and (tip.mass or tip.inertia):
                self.bodies.append((pt(end, alpha_end, [tip.com, 0.0]), tip.mass,
                                    tip.inertia - tip.mass * tip.com**2, alpha_end))
            nxt = pt(end, alpha_end, [tip.length if tip is not None else 0.0, 0.0]) \
                if ln.arm is not None else pt(origin, alpha, [hub.length, 0.0])
            self.frames.append((origin, alpha, end, alpha_end))
            origin, alpha_prev = nxt, alpha_end
        if self.payload is not None and (self.payload.mass or self.payload.inertia):
            p = self.payload
            self.bodies.append((pt(origin, alpha_prev, [p.com, 0.0]), p.mass,
                                p.inertia - p.mass * p.com**2, alpha_prev))
        self.armature = np.zeros(n)
        self.armature[:self.N] = [ln.armature for ln in self.links]

    @staticmethod
    def _eval(terms, q, qd=None):
        """r (P, 2), J (P, 2, n) and (dJ/dt) qd (P, 2) of a sum of terms."""
        r = J = a = 0.0
        for t in terms:
            R = _rot(t.c @ q)
            w = t.w0 + t.W @ q
            Rw = w @ R.T
            RSw = Rw @ _S.T
            r = r + Rw
            J = J + RSw[:, :, None] * t.c[None, None, :] + np.einsum("ij,pjk->pik", R, t.W)
            if qd is not None:
                om = t.c @ qd
                Wqd = (t.W @ qd) @ R.T
                a = a - Rw * om**2 + 2 * om * (Wqd @ _S.T)
        return r, J, a

    # --------------------------------------------------------------------- dynamics
    def mass_bias_gravity(self, q, qd=None):
        """M(q), h(q, qd) (= C qd) and the gravity force Q_g(q)."""
        q = np.asarray(q, float)
        qd = np.zeros(self.n) if qd is None else np.asarray(qd, float)
        M = np.diag(self.armature)
        h = np.zeros(self.n)
        Qg = np.zeros(self.n)
        for terms, m in self.particles:
            _, J, a = self._eval(terms, q, qd)
            mJ = J * m[:, None, None]
            M += np.einsum("pik,pil->kl", mJ, J)
            h += np.einsum("pik,pi->k", mJ, a)
            Qg += np.einsum("pik,i->k", mJ, self.g)
        for terms, m, IG, c in self.bodies:
            _, J, a = self._eval(terms, q, qd)
            M += m * J[0].T @ J[0] + IG * np.outer(c, c)
            h += m * J[0].T @ a[0]
            Qg += m * J[0].T @ self.g
        return M, h, Qg

    def strain(self, q):
        """Strain energy U, its gradient and its exact Hessian."""
        q = np.asarray(q, float)
        U, f, K = 0.0, np.zeros(self.n), np.zeros((self.n, self.n))
        for elems, W2, wg, EA, EI, h in self.beams:
            for du, idx, G in elems:
                qi = q[idx]
                Gq = G @ qi
                eps = du @ q + 0.5 * qi @ Gq
                de = du.copy()
                de[idx] += Gq
                U += 0.5 * EA * h * eps**2
                f += EA * h * eps * de
                K += EA * h * np.outer(de, de)
                K[np.ix_(idx, idx)] += EA * h * eps * G
            wpp = W2 @ q
            U += 0.5 * wg @ (EI * wpp**2)
            f += W2.T @ (wg * EI * wpp)
            K += (W2.T * (wg * EI)) @ W2
        return U, f, K

    def potential(self, q) -> float:
        """U - sum m g.r over all mass."""
        V = self.strain(q)[0]
        for terms, m in self.particles:
            r = self._eval(terms, q)[0]
            V -= m @ (r @ self.g)
        for terms, m, _, _ in self.bodies:
            V -= m * self._eval(terms, q)[0][0] @ self.g
        return V

    def energy(self, q, qd) -> float:
        M = self.mass_bias_gravity(q)[0]
        return 0.5 * qd @ M @ qd + self.potential(q)

    def force(self, q, qd):
        """F(q, qd) = h + dU/dq - Q_g: the equation is M qdd + F = B tau."""
        _, h, Qg = self.mass_bias_gravity(q, qd)
        return h + self.strain(q)[1] - Qg

    # ---------------------------------------------------------------- equilibrium
    def free(self, locked=None) -> np.ndarray:
        """Indices of the dofs not in `locked` (default: the joints)."""
        locked = range(self.N) if locked is None else locked
        return np.array([i for i in range(self.n) if i not in set(locked)], int)

    def equilibrium(self, theta, qd_joint=None, tol=1e-11, max_iter=60, q0=None):
        """Elastic equilibrium with the joints held at theta (and turning at qd_joint, for
        a relative equilibrium in steady spin): F_e(q, qd) = 0 by Newton. Returns q and
        the joint torques F_theta that hold it."""
        q = np.zeros(self.n) if q0 is None else np.array(q0, float)
        q[:self.N] = theta
        qd = np.zeros(self.n)
        if qd_joint is not None:
            qd[:self.N] = qd_joint
        fr = self.free()
        scale = None
        for it in range(max_iter):
            F = self.force(q, qd)[fr]
            if scale is None:
                scale = max(np.abs(F).max(), np.abs(self.strain(q)[2]).max() * 1e-12, 1e-300)
            K = self._tangent(q, qd)[np.ix_(fr, fr)]
            dq = np.linalg.solve(K, -F)
            q[fr] += dq
            if np.abs(dq).max() < tol * max(1.0, np.abs(q[fr]).max()):
                return q, self.force(q, qd)[:self.N]
        raise RuntimeError(f"FE equilibrium did not converge ({max_iter} Newton steps)")

    def _tangent(self, q, qd, eps=1e-7):
        """dF/dq: the exact elastic Hessian plus central differences of h - Q_g."""
        K = self.strain(q)[2].copy()
        for k in range(self.n):
            dq = np.zeros(self.n)
            s = eps * max(1.0, abs(q[k]))
            dq[k] = s
            _, hp, gp = self.mass_bias_gravity(q + dq, qd)
            _, hm, gm = self.mass_bias_gravity(q - dq, qd)
            K[:, k] += ((hp - gp) - (hm - gm)) / (2 * s)
        return K

    def _gyro(self, q, qd, eps=1e-6):
        G = np.zeros((self.n, self.n))
        for k in range(self.n):
            d = np.zeros(self.n)
            d[k] = eps
            G[:, k] = (self.mass_bias_gravity(q, qd + d)[1] - self.mass_bias_gravity(q, qd - d)[1]) / (2 * eps)
        return G

    def eigenvalues(self, q, joints: str = "locked") -> np.ndarray:
        """Signed omega^2 (ascending) of M dqdd + K dq = 0 about the equilibrium q (no spin);
        with free joints the joints' pendulum modes are among them (negative when the
        arm is held above its joint)."""
        fr = self.free() if joints == "locked" else np.arange(self.n)
        M = self.mass_bias_gravity(q)[0][np.ix_(fr, fr)]
        K = self._tangent(q, np.zeros(self.n))[np.ix_(fr, fr)]
        return np.sort(np.real(np.linalg.eigvals(np.linalg.solve(M, K))))

    def frequencies(self, q, qd=None, joints: str = "locked", count: int | None = None):
        """Natural frequencies (rad/s, ascending) of the motion linearised about q (an
        equilibrium, or a relative equilibrium turning at qd): M dqdd + G dqd + K dq = 0
        with the joints locked, or free (joint torques held constant)."""
        qd = np.zeros(self.n) if qd is None else np.asarray(qd, float)
        fr = self.free() if joints == "locked" else np.arange(self.n)
        M = self.mass_bias_gravity(q)[0][np.ix_(fr, fr)]
        K = self._tangent(q, qd)[np.ix_(fr, fr)]
        G = self._gyro(q, qd)[np.ix_(fr, fr)]
        m = fr.size
        if not np.any(qd):
            w2 = np.sort(np.real(np.linalg.eigvals(np.linalg.solve(M, K))))
            w = np.sqrt(np.clip(w2, 0.0, None))
        else:
            A = np.block([[np.zeros((m, m)), np.eye(m)],
                          [-np.linalg.solve(M, K), -np.linalg.solve(M, G)]])
            lam = np.linalg.eigvals(A)
            w = np.sort(np.abs(lam.imag[lam.imag > 0]))
        if joints == "free":
            w = w[w > 1e-6 * max(w.max(), 1.0)]
        return w[:count] if count else w

    # ------------------------------------------------------------------ outputs
    def tip_deflection(self, q) -> np.ndarray:
        """Each arm's transverse end deflection w(L) in its body frame (m)."""
        return np.array([q[self.dof(b, self.n_el, "w")] for b, ln in enumerate(self.links)
                         if ln.arm is not None])

    def point(self, q, body: int, x: float):
        """Position and absolute angle of the material point at distance x along body's
        undeformed axis (hub, arm or rigid tip)."""
        origin, alpha, end, alpha_end = self.frames[body]
        ln = self.links[body]
        a = ln.hub.length
        n = self.n
        if ln.arm is None or x <= a:
            terms, c = origin + [Term(alpha, np.array([[x, 0.0]]), np.zeros((1, 2, n)))], alpha
        elif x <= a + ln.arm.length:
            U, Wv, W1, _ = self._arm_rows(body, np.array([x - a]))
            W = np.stack([U, Wv], 1)
            terms = origin + [Term(alpha, np.array([[x, 0.0]]), W)]
            return self._eval(terms, q)[0][0], alpha @ q + float(W1[0] @ q)
        else:
            terms = end + [Term(alpha_end, np.array([[x - a - ln.arm.length, 0.0]]),
                                np.zeros((1, 2, n)))]
            c = alpha_end
        return self._eval(terms, q)[0][0], c @ q

    def body_length(self, b: int) -> float:
        ln = self.links[b]
        return ln.hub.length + (ln.arm.length if ln.arm else 0.0) + (ln.tip.length if ln.tip else 0.0)

    def output_of(self, q) -> np.ndarray:
        """The description's end-effector output (angle, position or pose)."""
        b = self.ee_body
        x = self.ee_x
        if x is None:
            x = self.body_length(b)
            if b == self.N - 1 and self.payload is not None:
                x += self.payload.com
        if b == self.N - 1 and self.payload is not None and x > self.body_length(b):
            origin = self.frames[b]
            p, phi = self.point(q, b, self.body_length(b))
            p = p + (x - self.body_length(b)) * np.array([np.cos(phi), np.sin(phi)])
        else:
            p, phi = self.point(q, b, x)
        if self.output == "angle":
            return np.array([math.atan2(p[1], p[0])])
        if self.output == "position":
            return p
        return np.array([p[0], p[1], phi])

    # ------------------------------------------------------------ time simulation
    def simulate(self, q0, qd0, t_end, dt, prescribed=None, tau=None, gamma=0.5, beta=0.25,
                 record=None, tol=1e-10, max_iter=25):
        """Newmark integration of M qdd + F(q, qd) = B tau(t) from (q0, qd0).

        prescribed(t) -> (theta, thetad, thetadd) drives the joints (their torques are
        whatever it takes); otherwise tau(t) -> (N,) acts on them. record(t, q, qd) is
        called at every step and its results returned as an array."""
        q, v = np.array(q0, float), np.array(qd0, float)
        fr = self.free() if prescribed is not None else np.arange(self.n)
        N = self.N

        def rhs_tau(t):
            r = np.zeros(self.n)
            if tau is not None and prescribed is None:
                r[:N] = tau(t)
            return r

        M, _, _ = self.mass_bias_gravity(q)
        a = np.zeros(self.n)
        if prescribed is not None:
            q[:N], v[:N], a[:N] = prescribed(0.0)
        Ff = self.force(q, v)
        rhs = rhs_tau(0.0) - Ff - M[:, :N] @ a[:N] * (prescribed is not None)
        a[fr] = np.linalg.solve(M[np.ix_(fr, fr)], rhs[fr])
        out = [record(0.0, q, v)] if record else []
        steps = int(round(t_end / dt))
        for k in range(1, steps + 1):
            t = k * dt
            qp = q + dt * v + dt**2 * (0.5 - beta) * a
            vp = v + dt * (1 - gamma) * a
            an = a.copy()
            if prescribed is not None:
                th, thd, thdd = prescribed(t)
                an[:N] = thdd
            Jac = None
            for it in range(max_iter):
                qn = qp + beta * dt**2 * an
                vn = vp + gamma * dt * an
                if prescribed is not None:
                    qn[:N], vn[:N] = th, thd
                M, h, Qg = self.mass_bias_gravity(qn, vn)
                _, f, Ks = self.strain(qn)
                res = (M @ an + h + f - Qg - rhs_tau(t))[fr]
                if Jac is None or it % 4 == 3:
                    Jac = M[np.ix_(fr, fr)] + beta * dt**2 * Ks[np.ix_(fr, fr)]
                da = np.linalg.solve(Jac, -res)
                an[fr] += da
                if np.abs(da).max() * beta * dt**2 <= tol * max(1.0, np.abs(qn[fr]).max()):
                    break
            else:
                raise RuntimeError(f"Newmark step at t = {t:g} did not converge")
            q = qp + beta * dt**2 * an
            v = vp + gamma * dt * an
            if prescribed is not None:
                q[:N], v[:N] = th, thd
            a = an
            if record:
                out.append(record(t, q, v))
        return np.array(out) if record else (q, v)


def uniform_beam(L, rhoA, EI, EA=None, n_el=8, tip_mass=0.0, gravity=(0.0, 0.0), hub_radius=0.0):
    """A uniform cantilever on a joint at the origin (a hub of radius hub_radius, no hub
    mass), optionally with a point mass at its end."""
    tip = Rigid(0.0, tip_mass, 0.0, 0.0) if tip_mass else None
    return FEChain([Link(Rigid(hub_radius, 0.0, 0.0, 0.0), Beam(L, rhoA * L, EI, EA), tip)],
                   None, gravity, n_el, 0, hub_radius + L, "position")


def smooth_spin_up(omega_s: float, T_s: float):
    """The spin-up law of the classic rotating-beam benchmark: theta_dot rises from 0 to
    omega_s over T_s as omega_s/T_s (t - T_s/(2 pi) sin(2 pi t / T_s)), then stays."""
    def law(t):
        if t < T_s:
            th = omega_s / T_s * (t**2 / 2 + (T_s / (2 * math.pi))**2 * (math.cos(2 * math.pi * t / T_s) - 1))
            thd = omega_s / T_s * (t - T_s / (2 * math.pi) * math.sin(2 * math.pi * t / T_s))
            thdd = omega_s / T_s * (1 - math.cos(2 * math.pi * t / T_s))
        else:
            th = omega_s * T_s / 2 + omega_s * (t - T_s)
            thd, thdd = omega_s, 0.0
        return np.array([th]), np.array([thd]), np.array([thdd])
    return law
