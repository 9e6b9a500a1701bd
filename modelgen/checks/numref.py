"""Independent plain-numpy reference model of a planar flexible chain, by quadrature.

This module is the *reference* the validation harness compares the generated model
against, so it deliberately shares no code and no formulation with shapes.py,
bodies.py or chain.py. Only the description dataclasses of modelgen.spec are used.

Formulation (docs/theory.md section 1, written directly from the physics):

* Every position in the chain is a finite sum of terms R(c.q) w(q), where the angle
  c.q is *linear* in q (alpha_n = alpha_{n-1}^end + theta_n and alpha^end = alpha +
  psi'(l).q_e are both linear) and w(q) = w0 + W q is affine (u(x) = psi(x).q_e).
  Positions, their Jacobians dr/dq, their Hessians d2r/dq2 and the time derivative of
  the Jacobian therefore follow in closed form from dR/dbeta = R S, S = [[0,-1],[1,0]]:

      r          = sum R w
      dr/dq      = sum R S w c^T + R W
      d2r/dq dq  = sum -R w c c^T + R S (W c^T + c W^T)      (per component)

* Kinetic energy T = 1/2 int |v|^2 dm. Each flexible arm is a line of particles,
  integrated with Gauss-Legendre quadrature (enough points that the polynomial basis
  is integrated exactly; many more for the transcendental eigenfunctions). Each rigid
  part (hub, tip, payload) contributes 1/2 m |v_G|^2 + 1/2 I_G omega^2 with v_G the
  velocity of its centroid and I_G = I_face - m com^2 its inertia about the centroid;
  omega = c.qd is the rate of its (linear-in-q) frame angle. Joint armature adds to
  M[theta_n, theta_n].

      M    = sum_p m_p J_p^T J_p + sum_rigid I_G c c^T + diag(armature)
      h    = sum_p m_p J_p^T (d2r_p/dq2 : qd qd) - sum_p m_p J_p^T g
                                     (= C qd + g(q); rotational terms vanish)
      dM/dq_k = sum_p m_p (H_pk^T J_p + J_p^T H_pk),     H_pk = d(J_p)/dq_k
      C_ij = sum_k Gamma_ijk qd_k,  Gamma_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)

  h comes from the particle accelerations (d'Alembert), C from the textbook Christoffel
  symbols of dM/dq (computed by quadrature of the exact Hessians); the two are
  independent routes and the tests check C qd = h (without gravity).

* Gravity ([gravity]): V_g = -sum_p m_p g . r_p over the arm particles and the rigid
  centroids; its force -sum_p m_p J_p^T g is part of h.
* Stiffening ([model] stiffening = "foreshortening"): each arm point moves back along
  the arm axis by 1/2 q_e^T H(x) q_e, H(x) = int_0^x psi' psi'^T, built here from the
  numpy Legendre series; the terms w(q) then carry a quadratic part 1/2 q^T Q q and the
  closed-form Jacobians and Hessians gain its derivatives (Q q and Q).

* Shape functions are built here with numpy: the polynomial basis by the Stieltjes
  recurrence on numpy Legendre series over [0, l] (well conditioned), integrals by
  Gauss-Legendre quadrature; the clamped-free eigenfunctions from float roots of
  1 + cos b cosh b = 0, evaluated in an overflow/cancellation-free form and normalised
  to unit modal mass by quadrature. K_ee = EI int psi'' psi''^T dx by quadrature.
"""
from __future__ import annotations

import numpy as np
from numpy.polynomial import Legendre
from numpy.polynomial import legendre as _leg
from scipy.linalg import sqrtm
from scipy.optimize import brentq

from modelgen.description.spec import Arm, Rigid, Robot

_S = np.array([[0.0, -1.0], [1.0, 0.0]])   # d/dbeta R(beta) = R(beta) S


def gauss(n: int, a: float, b: float):
    """Gauss-Legendre nodes and weights on [a, b] (exact for degree 2n - 1)."""
    x, w = _leg.leggauss(n)
    return a + (b - a) * (x + 1) / 2, w * (b - a) / 2


def _rot(beta: float) -> np.ndarray:
    c, s = np.cos(beta), np.sin(beta)
    return np.array([[c, -s], [s, c]])


# ----------------------------------------------------------------- shape functions

class PolynomialShapes:
    """Orthonormal clamped polynomials (docs/theory.md section 1), as numpy Legendre series on [0, l]."""

    def __init__(self, arm: Arm, k: int):
        l, rhoA = arm.length, arm.mass / arm.length
        X = Legendre([l / 2, l / 2], domain=[0, l], window=[-1, 1])   # the identity x
        xg, wg = gauss(k + 8, 0.0, l)            # exact for the degrees <= 2k + 9 used here
        integ = lambda p: float(wg @ p(xg))
        phis = [6 * l**2 * X**2 - 4 * l * X**3 + X**4]
        for j in range(1, k):
            p1 = phis[-1]
            a = integ(X * p1 * p1) / integ(p1 * p1)
            nxt = (X - a) * p1
            if j >= 2:
                p2 = phis[-2]
                nxt = nxt - (integ(X * p1 * p2) / integ(p2 * p2)) * p2
            phis.append(nxt)
        self.psi = [p / np.sqrt(rhoA * integ(p * p)) for p in phis]
        self.dpsi = [p.deriv() for p in self.psi]
        self.ddpsi = [p.deriv(2) for p in self.psi]
        self.degree = k + 3

    def shortening(self, x) -> np.ndarray:
        """H(x) = int_0^x psi' psi'^T (len(x), k, k): the axial shortening of the point
        at x is 1/2 q_e^T H(x) q_e (stiffening models)."""
        x = np.atleast_1d(np.asarray(x, float))
        k = len(self.psi)
        H = np.zeros((x.size, k, k))
        for r in range(k):
            for s in range(r, k):
                F = (self.dpsi[r] * self.dpsi[s]).integ()
                H[:, r, s] = H[:, s, r] = F(x) - F(0.0)
        return H

    def __call__(self, x, d: int = 0) -> np.ndarray:
        """psi^(d)(x) for an array x: shape (len(x), k)."""
        fs = (self.psi, self.dpsi, self.ddpsi)[d]
        x = np.atleast_1d(np.asarray(x, float))
        return np.stack([f(x) for f in fs], axis=-1) if fs else np.zeros((x.size, 0))


def clamped_free_betas(k: int) -> np.ndarray:
    """Roots of 1 + cos b cosh b = 0 (as cos b + 1/cosh b = 0), one in each ((i-1)pi, i pi)."""
    f = lambda b: np.cos(b) + 1.0 / np.cosh(b)
    out = []
    for i in range(1, k + 1):
        b = brentq(f, (i - 1) * np.pi, i * np.pi, xtol=1e-15, rtol=1e-15, maxiter=200)
        for _ in range(2):   # Newton polish
            b -= f(b) / (-np.sin(b) - np.tanh(b) / np.cosh(b))
        out.append(b)
    return np.array(out)


class EigenShapes:
    """Clamped-free eigenfunctions cosh z - cos z - s (sinh z - sin z), z = b x / l.

    Evaluated as E(z) + F(z) - cos z + s sin z with E = (1 - s) e^z / 2 and
    F = (1 + s) e^-z / 2, where (1 - s) e^z / 2 is rewritten with e^(z - b) so that no
    large hyperbolic terms cancel (cosh(b) ~ 1e13 for the tenth mode).
    """

    def __init__(self, arm: Arm, k: int, n_norm: int | None = None):
        self.l, rhoA = arm.length, arm.mass / arm.length
        self.b = clamped_free_betas(k)
        b = self.b
        self.s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        eb = np.exp(-b)
        self._ecoef = (np.sin(b) - np.cos(b) - eb) / (1 - eb * eb + 2 * eb * np.sin(b))
        xg, wg = gauss(n_norm or (60 + 8 * k), 0.0, self.l)
        self.scale = np.ones(k)
        self.scale = 1.0 / np.sqrt(rhoA * (wg @ self(xg) ** 2))    # unit modal mass
        self.degree = None

    def __call__(self, x, d: int = 0) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, float))[:, None]
        g = self.b / self.l
        z = g * x
        E = self._ecoef * np.exp(z - self.b)          # (1 - s) e^z / 2
        F = (1 + self.s) * np.exp(-z) / 2             # (1 + s) e^-z / 2
        s = self.s
        if d == 0:
            v = E + F - np.cos(z) + s * np.sin(z)     # cosh - s sinh - cos + s sin
        elif d == 1:
            v = g * (E - F + np.sin(z) + s * np.cos(z))
        elif d == 2:
            v = g * g * (E + F + np.cos(z) - s * np.sin(z))
        else:
            raise ValueError(d)
        return self.scale * v


class _NoShapes:
    degree = 0

    def __call__(self, x, d=0):
        return np.zeros((np.atleast_1d(x).size, 0))


def make_shapes(arm: Arm, k: int):
    if k == 0:
        return _NoShapes()
    return PolynomialShapes(arm, k) if arm.basis == "polynomial" else EigenShapes(arm, k)


# ----------------------------------------------------------------- kinematics

class _Pos:
    """A set of P points r_p(q) = sum_t R(c_t.q) (w0_t[p] + W_t[p] q + 1/2 q^T Q_t[p] q);
    Q (the arm's axial shortening, stiffening models only) is None for affine terms."""

    def __init__(self, n: int, P: int = 1, terms=None):
        self.n, self.P = n, P
        self.terms = list(terms or [])       # (c (n,), w0 (P,2), W (P,2,n), Q (P,2,n,n))

    def add(self, c, w0, W=None, Q=None):
        w0 = np.broadcast_to(np.asarray(w0, float), (self.P, 2)).copy()
        W = np.zeros((self.P, 2, self.n)) if W is None else \
            np.broadcast_to(W, (self.P, 2, self.n)).copy()
        if Q is not None:
            Q = np.broadcast_to(Q, (self.P, 2, self.n, self.n)).copy()
        out = _Pos(self.n, self.P, self.terms)
        out.terms.append((np.asarray(c, float).copy(), w0, W, Q))
        return out

    def spread(self, P: int) -> "_Pos":
        """The same single point repeated P times (to add per-point terms to it)."""
        assert self.P == 1
        return _Pos(self.n, P, [(c, np.repeat(w0, P, 0), np.repeat(W, P, 0),
                                 None if Q is None else np.repeat(Q, P, 0))
                                for c, w0, W, Q in self.terms])

    def eval(self, q, qd=None, hessian=False):
        """r (P,2), J (P,2,n); with qd: Jd = dJ/dt (P,2,n), a = Jd qd (P,2); H (P,2,n,n)."""
        P, n = self.P, self.n
        r, J = np.zeros((P, 2)), np.zeros((P, 2, n))
        Jd = np.zeros((P, 2, n)) if qd is not None else None
        H = np.zeros((P, 2, n, n)) if hessian else None
        for c, w0, W, Q in self.terms:
            R = _rot(c @ q)
            RS = R @ _S
            w = w0 + W @ q
            if Q is not None:            # w += 1/2 q^T Q q, dw/dq = W + Q q (Q symmetric)
                Qq = Q @ q
                w = w + 0.5 * (Qq @ q)
                W = W + Qq
            Rw, RSw = w @ R.T, w @ RS.T
            RW = np.einsum("ij,pjk->pik", R, W)
            RSW = np.einsum("ij,pjk->pik", RS, W)
            r += Rw
            J += RSw[:, :, None] * c + RW
            if qd is not None:
                om, wd = c @ qd, W @ qd
                Jd += (-om * Rw + wd @ RS.T)[:, :, None] * c + om * RSW
                if Q is not None:        # d/dt (dw/dq) = Q qd
                    Jd += np.einsum("ij,pjk->pik", R, Q @ qd)
            if hessian:
                H += (-Rw[:, :, None, None] * np.outer(c, c)
                      + RSW[:, :, :, None] * c[None, None, None, :]
                      + RSW[:, :, None, :] * c[None, None, :, None])
                if Q is not None:
                    H += np.einsum("ij,pjkl->pikl", R, Q)
        a = None if qd is None else np.einsum("pdi,i->pd", Jd, qd)
        return r, J, Jd, a, H


class NumericModel:
    """Reference model of `robot`: M, h, C, K, D, forward kinematics and dynamics.

    n_quad: Gauss points per arm. None picks (modes + 6) for the polynomial basis (exact:
    the integrands have degree <= 2 modes + 6) and 60 + 8 modes for the eigenfunctions.
    """

    def __init__(self, robot: Robot, n_quad: int | None = None):
        self.robot = robot
        N, n = robot.n_joints, robot.n_q
        self.N, self.n = N, n
        self.n_quad = n_quad
        self.particles = []   # (_Pos, weights (P,))  arm line masses and rigid centroids
        self.rotors = []      # (c (n,), I_G)          rigid rotational inertia
        self.shapes = []
        self.armature = np.array([b.armature for b in robot.bodies])
        self.stiff = robot.stiffening == "foreshortening" and not robot.rigid
        # gravity acceleration vector in the base frame (zero: no gravity)
        self.g = np.zeros(2) if robot.gravity is None else \
            robot.gravity.g * np.asarray(robot.gravity.direction, float)
        self._build()
        self.K, self.D = self._stiffness_damping()
        self._rigid = None

    # ------------------------------------------------------------- assembly
    def _rigid_part(self, frame: _Pos, c, face: float, part: Rigid):
        """Rigid part whose face sits `face` along the frame axis of angle c.q."""
        G = frame.add(c, [face + part.com, 0.0])
        self.particles.append((G, np.array([part.mass])))
        self.rotors.append((np.asarray(c, float).copy(), part.inertia - part.mass * part.com**2))

    def _build(self):
        robot, N, n = self.robot, self.N, self.n
        o = _Pos(n)                    # o_1 = origin
        c_end = np.zeros(n)            # alpha_0^end = 0
        i = N
        self.arm_index = []
        for j, (body, k) in enumerate(zip(robot.bodies, robot.arm_modes)):
            c = c_end.copy()
            c[j] += 1.0                # alpha_j = alpha_{j-1}^end + theta_j
            sel = slice(i, i + k)
            i += k
            self.arm_index.append(sel)
            a = body.hub.length
            self._rigid_part(o, c, 0.0, body.hub)
            info = {"o": o, "c": c, "a": a, "k": k, "sel": sel, "l": 0.0, "shapes": None}
            if body.arm is not None:
                arm, l = body.arm, body.arm.length
                sh = make_shapes(arm, k)
                self.shapes.append(sh)
                # the shortening's H has degree 2k + 5: M's integrand then 4k + 10
                ng = self.n_quad or ((2 * k + 8 if self.stiff else k + 6)
                                     if arm.basis == "polynomial" or k == 0
                                     else 60 + 8 * k)
                xg, wg = gauss(ng, 0.0, l)
                W = np.zeros((ng, 2, n))
                W[:, 1, sel] = sh(xg)
                Qg = Qe = None
                if self.stiff and k:           # axial shortening -1/2 q^T H(x) q
                    Qg = np.zeros((ng, 2, n, n))
                    Qg[:, 0, sel, sel] = -sh.shortening(xg)
                    Qe = np.zeros((1, 2, n, n))
                    Qe[0, 0, sel, sel] = -sh.shortening(l)[0]
                pts = o.spread(ng).add(c, np.column_stack([a + xg, np.zeros(ng)]), W, Qg)
                self.particles.append((pts, wg * arm.mass / l))
                We = np.zeros((1, 2, n))
                We[0, 1, sel] = sh(l)[0]
                e = o.add(c, [a + l, 0.0], We, Qe)          # arm end
                ce = c.copy()
                ce[sel] += sh(l, 1)[0]                      # alpha^end = alpha + psi'(l).q_e
                info.update(l=l, shapes=sh, e=e, ce=ce)
                frame, cf, off = e, ce, 0.0
            else:
                frame, cf, off = o, c, a                     # hub end = o + R(alpha)[a; 0]
                info.update(e=o.add(c, [a, 0.0]), ce=c)
            if body.tip is not None:
                self._rigid_part(frame, cf, off, body.tip)
                off += body.tip.length
            if j == robot.ee_body:
                self._ee = self._ee_point(info, robot.ee_x)
            if j == N - 1 and robot.payload is not None:
                self._rigid_part(frame, cf, off, robot.payload)
            o, c_end = frame.add(cf, [off, 0.0]), cf

    def _ee_point(self, b, x):
        """Material point at x along the undeformed axis of a body, and its angle."""
        n = self.n
        if x <= b["a"]:
            return b["o"].add(b["c"], [x, 0.0]), b["c"]
        if b["shapes"] is not None and x <= b["a"] + b["l"]:
            s = x - b["a"]
            W = np.zeros((1, 2, n))
            W[0, 1, b["sel"]] = b["shapes"](s)[0]
            ang = b["c"].copy()
            ang[b["sel"]] += b["shapes"](s, 1)[0]
            Q = None
            if self.stiff and b["k"]:
                Q = np.zeros((1, 2, n, n))
                Q[0, 0, b["sel"], b["sel"]] = -b["shapes"].shortening(s)[0]
            return b["o"].add(b["c"], [x, 0.0], W, Q), ang
        return b["e"].add(b["ce"], [x - b["a"] - b["l"], 0.0]), b["ce"]

    def _stiffness_damping(self):
        robot, N, n = self.robot, self.N, self.n
        K = np.zeros((n, n))
        D = np.zeros((n, n))
        D[:N, :N] = robot.damping.joint * np.eye(N)
        sh_iter = iter(self.shapes)
        for body, sel in zip(robot.bodies, self.arm_index):
            if body.arm is None:
                continue
            sh = next(sh_iter)
            k = sel.stop - sel.start
            if k == 0:
                continue
            ng = sh.degree - 1 if sh.degree else 60 + 8 * k   # psi'' has degree k + 1
            xg, wg = gauss(max(ng, 2) + 2, 0.0, body.arm.length)
            d2 = sh(xg, 2)
            Kee = body.arm.EI * np.einsum("g,gi,gj->ij", wg, d2, d2)
            K[sel, sel] = Kee
            if robot.damping.zeta:
                D[sel, sel] = 2 * robot.damping.zeta * np.real(sqrtm(Kee))
            else:
                D[sel, sel] = robot.damping.d * Kee
        return K, D

    # ------------------------------------------------------------- kinematics
    def _q(self, q):
        q = np.asarray(q, float).ravel()
        if q.size != self.n:
            raise ValueError(f"expected {self.n} coordinates, got {q.size}")
        return q

    def ee_point(self, q, qd=None):
        """(position (2,), angle, J_pos (2,n), dangle/dq (n,), Jdot_qd_pos (2,) or None)."""
        pos, c = self._ee
        q = self._q(q)
        r, J, _, a, _ = pos.eval(q, None if qd is None else self._q(qd))
        return r[0], float(c @ q), J[0], c, None if a is None else a[0]

    def fk(self, q) -> np.ndarray:
        r, phi, *_ = self.ee_point(q)
        return {"pose": np.array([r[0], r[1], phi]), "position": r.copy(),
                "angle": np.array([np.arctan2(r[1], r[0])])}[self.robot.output]

    def jac(self, q) -> np.ndarray:
        r, _, Jp, c, _ = self.ee_point(q)
        out = self.robot.output
        if out == "pose":
            return np.vstack([Jp, c])
        if out == "position":
            return Jp.copy()
        x, y = r
        return ((x * Jp[1] - y * Jp[0]) / (x * x + y * y))[None, :]

    def jdot_qd(self, q, qd) -> np.ndarray:
        """sum_ij d2p/dq_i dq_j qd_i qd_j (the output acceleration at zero qdd)."""
        qd = self._q(qd)
        r, _, Jp, c, a = self.ee_point(q, qd)
        out = self.robot.output
        if out == "pose":
            return np.array([a[0], a[1], 0.0])      # the angle is linear in q
        if out == "position":
            return a.copy()
        x, y = r
        xd, yd = Jp @ qd
        r2 = x * x + y * y
        return np.array([(x * a[1] - y * a[0]) / r2
                         - 2 * (x * yd - y * xd) * (x * xd + y * yd) / r2**2])

    # ------------------------------------------------------------- dynamics
    def mass(self, q) -> np.ndarray:
        q = self._q(q)
        M = np.zeros((self.n, self.n))
        for pts, w in self.particles:
            _, J, *_ = pts.eval(q)
            M += np.einsum("p,pdi,pdj->ij", w, J, J)
        for c, IG in self.rotors:
            M += IG * np.outer(c, c)
        M[np.arange(self.N), np.arange(self.N)] += self.armature
        return M

    def bias(self, q, qd) -> np.ndarray:
        """h = C(q, qd) qd from the particle accelerations at qdd = 0."""
        q, qd = self._q(q), self._q(qd)
        h = np.zeros(self.n)
        for pts, w in self.particles:
            _, J, _, a, _ = pts.eval(q, qd)
            h += np.einsum("p,pdi,pd->i", w, J, a)
        # rigid rotation: omega = c.qd with constant c, so no rotational term
        return h + self.gravity_force(q)

    def gravity_force(self, q) -> np.ndarray:
        """dV_g/dq = -sum_p m_p J_p^T g over every particle and rigid centroid."""
        q = self._q(q)
        f = np.zeros(self.n)
        if not self.g.any():
            return f
        for pts, w in self.particles:
            _, J, *_ = pts.eval(q)
            f -= np.einsum("p,pdi,d->i", w, J, self.g)
        return f

    def potential_energy(self, q) -> float:
        """V = 1/2 q^T K q - sum_p m_p g . r_p (elastic plus gravity, zero at the base)."""
        q = self._q(q)
        V = 0.5 * float(q @ self.K @ q)
        for pts, w in self.particles:
            r, *_ = pts.eval(q)
            V -= float(w @ (r @ self.g))
        return V

    def dmass(self, q, base_invariance: bool = True) -> np.ndarray:
        """dM/dq as an (n, n, n) array [i, j, k] = dM_ij/dq_k (quadrature of exact Hessians).

        T is invariant under rotating the whole robot about the base joint, so dM/dtheta_1
        is exactly zero; with base_invariance the quadrature's roundoff there (~1e-18) is
        replaced by that exact zero (so C of a single rigid joint is exactly 0).
        """
        q = self._q(q)
        dM = np.zeros((self.n, self.n, self.n))
        for pts, w in self.particles:
            _, J, _, _, H = pts.eval(q, hessian=True)
            T = np.einsum("p,pdik,pdj->ijk", w, H, J)
            dM += T + T.transpose(1, 0, 2)
        if base_invariance:
            dM[:, :, 0] = 0.0
        return dM

    def coriolis(self, q, qd) -> np.ndarray:
        """Christoffel matrix C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k."""
        qd = self._q(qd)
        dM = self.dmass(q)
        G = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 0, 1))  # [i,j,k]
        return G @ qd

    def kinetic_energy(self, q, qd) -> float:
        """T summed part by part: 1/2 int |v|^2 dm + 1/2 I_G omega^2 + armature."""
        q, qd = self._q(q), self._q(qd)
        T = 0.0
        for pts, w in self.particles:
            _, J, *_ = pts.eval(q)
            v = J @ qd
            T += 0.5 * float(w @ np.sum(v * v, axis=1))
        for c, IG in self.rotors:
            T += 0.5 * IG * float(c @ qd) ** 2
        return T + 0.5 * float(self.armature @ qd[:self.N] ** 2)

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """qdd from M qdd + C qd + g + D qd + K q = B tau, B = [I_N; 0] (bias = C qd + g)."""
        q, qd = self._q(q), self._q(qd)
        f = np.zeros(self.n)
        f[:self.N] = np.asarray(tau, float).ravel()
        return np.linalg.solve(self.mass(q), f - self.bias(q, qd) - self.D @ qd - self.K @ q)

    # ------------------------------------------------------------- rigid equivalent
    @property
    def rigid(self) -> "NumericModel":
        """The equivalent rigid robot (every arm a rigid uniform bar, q_e = 0)."""
        if self._rigid is None:
            self._rigid = self if self.robot.n_elastic == 0 else \
                NumericModel(self.robot.as_rigid(), self.n_quad)
        return self._rigid

    def rigid_mass(self, theta):
        return self.rigid.mass(theta)

    def rigid_coriolis(self, theta, thetad):
        return self.rigid.coriolis(theta, thetad)

    def rigid_bias(self, theta, thetad):
        return self.rigid.bias(theta, thetad)

    def rigid_jac(self, theta):
        return self.rigid.jac(theta)

    def rigid_fk(self, theta):
        return self.rigid.fk(theta)

    def rigid_jdot_qd(self, theta, thetad):
        return self.rigid.jdot_qd(theta, thetad)
