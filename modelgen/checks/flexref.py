"""Independent plain-numpy reference of a three-dimensional arm with flexible links
(modelgen.description.flexurdf), for `modelgen check`.

It shares no code and no formulation with modelgen.spatial.flexible / flexfunctions
(which build world positions of mass elements as CasADi expressions and differentiate
them symbolically); only the description dataclasses are read. Written from the
kinematics of the assumed-mode beam (docs/flexible_urdf.md):

* Shapes: polynomial bending xi^2, xi^3, ... and torsion xi, xi^2, ... (xi = s/L),
  mass-orthonormalised through the exact Gram matrices (Hilbert-type integrals
  mu L / (j + k + 3), Ip L / (j + k + 1)) by Cholesky; stiffness integrals in closed
  form. Eigen: roots of 1 + cos b cosh b by brentq, normalised by a 96-point Gauss rule,
  K = EI beta^4 / mu diagonal (torsion: GJ a^2 / Ip). The beam's mass is lumped at the
  Gauss-Legendre points of the model's rule (max(bending, torsion) + 5 points for the
  polynomial basis, 24 for the eigen one): the rule is part of the model's definition
  (it integrates the polynomial basis' translational terms exactly; the sections'
  polar inertia turns with the slopes, which no finite rule integrates exactly).
* Geometric Jacobians, propagated frame by frame from the base (no symbolic
  differentiation): a constant offset c moves the velocity by omega x (R c); a joint adds
  its world axis to Jw; a beam section at s moves with RF d(s), d = [s, v, w], and turns
  by Rz(v') Ry(-w') Rx(theta) relative to the beam's axes, whose rate is
  ez v'dot + Rz(v') ey (-w'dot) + Rz(v') Ry(-w') ex theta'dot; the child frame at the
  end moves with the end section.
* Time derivatives of the Jacobians by the complex step (every operation above is
  complex-analytic): Jdot = Im J(x + i eps xd) / eps, eps = 1e-30, exact to rounding.
* M = sum m Jv^T Jv + Jw^T I Jw; Kane's C = sum m Jv^T Jvdot + Jw^T (I Jwdot +
  [w]x I Jw); g = -sum m Jv^T g; and independently Lagrange's bias from the complex-step
  derivatives of M: Mdot xd - 1/2 d(xd^T M xd)/dx (`bias_lagrange`).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

EPS = 1e-30
POLY_EXTRA = 5        # the model's rule: max(bending, torsion) + 5 points
EIGEN_POINTS = 24


def _rot_axis(k, q):
    k = np.asarray(k, float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(q) * K + (1.0 - np.cos(q)) * (K @ K)


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.result_type(t, float))


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.result_type(t, float))


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.result_type(t, float))


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]],
                    dtype=np.result_type(v, float))


class _BeamShapes:
    """Bending shapes psi (values, slopes, curvatures) and twist shapes chi (values,
    rates) as callables of s, and the modal stiffness blocks."""

    def __init__(self, beam):
        L, nb, nt = beam.length, beam.bending, beam.torsion
        mu, Ip = beam.mass_per_length, beam.polar_inertia
        self.beam = beam
        if beam.basis == "polynomial":
            j = np.arange(1, nb + 1)
            G = mu * L / (j[:, None] + j[None, :] + 3.0)
            self.Tb = np.linalg.inv(np.linalg.cholesky(G)) if nb else np.zeros((0, 0))
            Kphi = ((j + 1) * j)[:, None] * ((j + 1) * j)[None, :] / (
                L ** 3 * (j[:, None] + j[None, :] - 1.0))
            self.Kb = self.Tb @ Kphi @ self.Tb.T
            k = np.arange(1, nt + 1)
            Gt = Ip * L / (k[:, None] + k[None, :] + 1.0) if nt else np.zeros((0, 0))
            self.Tt = np.linalg.inv(np.linalg.cholesky(Gt)) if nt else np.zeros((0, 0))
            Kt = (k[:, None] * k[None, :]) / (L * (k[:, None] + k[None, :] - 1.0))
            self.Kt = self.Tt @ Kt @ self.Tt.T
            ng = max(nb, nt) + POLY_EXTRA
        else:
            f = lambda b: 1.0 + math.cos(b) * math.cosh(b)
            self.betas = np.array([brentq(f, (i - 0.5) * math.pi - 1.2, (i - 0.5) * math.pi + 1.2,
                                          xtol=1e-15) if i > 1 else brentq(f, 1.0, 2.5, xtol=1e-15)
                                   for i in range(1, nb + 1)]) / L
            xs, ws = np.polynomial.legendre.leggauss(96)
            s, w = 0.5 * L * (xs + 1), 0.5 * L * ws
            raw = self._eig(s)[0]
            self.nb_scale = 1.0 / np.sqrt((raw ** 2 * w).sum(axis=1) * mu) if nb else np.zeros(0)
            self.Kb = np.diag(self.betas ** 4 / mu) if nb else np.zeros((0, 0))
            self.a = (2 * np.arange(1, nt + 1) - 1) * math.pi / (2 * L)
            self.nt_scale = np.sqrt(2.0 / (Ip * L)) * np.ones(nt) if nt else np.zeros(0)
            self.Kt = np.diag(self.a ** 2 / Ip) if nt else np.zeros((0, 0))
            ng = EIGEN_POINTS
        xg, wg = np.polynomial.legendre.leggauss(ng)
        self.s, self.w = 0.5 * L * (xg + 1.0), 0.5 * L * wg

    def _eig(self, s):
        L = self.beam.length
        out_v, out_d = [], []
        for b in self.betas:
            bL = b * L
            sig = (math.cosh(bL) + math.cos(bL)) / (math.sinh(bL) + math.sin(bL))
            t = b * s
            out_v.append(np.cosh(t) - np.cos(t) - sig * (np.sinh(t) - np.sin(t)))
            out_d.append(b * (np.sinh(t) + np.sin(t) - sig * (np.cosh(t) - np.cos(t))))
        n = len(self.betas)
        return np.array(out_v).reshape(n, -1), np.array(out_d).reshape(n, -1)

    def bending(self, s):
        """(psi, psi') at the points s, each (nb, len s)."""
        s = np.atleast_1d(np.asarray(s, float))
        nb, L = self.beam.bending, self.beam.length
        if self.beam.basis == "polynomial":
            j = np.arange(1, nb + 1)[:, None]
            xi = s[None, :] / L
            return self.Tb @ xi ** (j + 1), self.Tb @ ((j + 1) * xi ** j / L)
        v, d = self._eig(s)
        return self.nb_scale[:, None] * v, self.nb_scale[:, None] * d

    def torsion(self, s):
        s = np.atleast_1d(np.asarray(s, float))
        nt, L = self.beam.torsion, self.beam.length
        if self.beam.basis == "polynomial":
            k = np.arange(1, nt + 1)[:, None]
            return self.Tt @ (s[None, :] / L) ** k
        return self.nt_scale[:, None] * np.sin(self.a[:, None] * s[None, :])


class FlexReference:
    """The arm's M, C, h, g, K, D, end position and its Jacobians, in numpy."""

    def __init__(self, arm):
        self.arm = arm
        self.nj = arm.n_joints
        self.n = arm.n_joints + arm.n_modes
        self.shapes = {b.body: _BeamShapes(b) for b in arm.beams}
        self.g = np.array(arm.gravity, float)
        n = self.n
        self.K = np.zeros((n, n))
        self.D = np.zeros((n, n))
        off = self.nj
        for b in arm.beams:
            sh, nb = self.shapes[b.body], b.bending
            sl = slice(off, off + b.n_modes)
            blk = np.zeros((b.n_modes, b.n_modes))
            blk[:nb, :nb] = b.EI[0] * sh.Kb
            blk[nb:2 * nb, nb:2 * nb] = b.EI[1] * sh.Kb
            blk[2 * nb:, 2 * nb:] = b.GJ * sh.Kt
            self.K[sl, sl] = blk
            self.D[sl, sl] = b.damping * blk
            off += b.n_modes

    # -------------------------------------------------------------- kinematics
    def _walk(self, x):
        """Mass elements [(m, I_body (3x3, own axes), r, R, Jv, Jw)] and the end frame's
        (p, Jp), for x real or complex."""
        arm, n = self.arm, self.n
        dt = np.result_type(x, float)
        beams = {b.body: b for b in arm.beams}
        R, p = np.eye(3, dtype=dt), np.zeros(3, dtype=dt)
        Jp, Jw = np.zeros((3, n), dt), np.zeros((3, n), dt)
        elems = []
        off = self.nj
        bodies = arm.rigid.bodies
        last = None
        for i, body in enumerate(bodies):
            c = np.array(body.p0, float)
            if i - 1 in beams:
                c = c - beams[i - 1].length * np.array(beams[i - 1].frame[0])
            rc = R @ c
            p = p + rc
            Jp = Jp - _skew(rc) @ Jw
            R0 = np.array(body.R0, float)
            axis = np.array(body.axis, float)
            Jw = Jw.copy()
            Jw[:, i] += R @ R0 @ axis
            R = R @ R0 @ _rot_axis(axis, x[i])
            last = (R, p, Jp, Jw)
            if i not in beams:
                com = np.array(body.com, float)
                rc = R @ com
                elems.append((body.mass, np.array(body.inertia, float), p + rc, R,
                              Jp - _skew(rc) @ Jw, Jw))
                continue
            b, sh = beams[i], self.shapes[i]
            nb, nt = b.bending, b.torsion
            a, bb, cc = x[off:off + nb], x[off + nb:off + 2 * nb], x[off + 2 * nb:off + b.n_modes]
            F = np.array(b.frame, float)
            RF = R @ F.T

            def section(s):
                psi, dpsi = sh.bending(np.array([s]))
                psi, dpsi = psi[:, 0], dpsi[:, 0]
                chi = sh.torsion(np.array([s]))[:, 0]
                v, w = psi @ a, psi @ bb
                dv, dw, th = dpsi @ a, dpsi @ bb, chi @ cc
                d = np.array([s, v, w], dtype=dt)
                rd = RF @ d
                Jps = Jp - _skew(rd) @ Jw
                Jws = Jw.copy()
                Rz, Ry = _rz(dv), _ry(-dw)
                for k in range(nb):
                    Jps[:, off + k] += RF[:, 1] * psi[k]
                    Jps[:, off + nb + k] += RF[:, 2] * psi[k]
                    Jws[:, off + k] += RF[:, 2] * dpsi[k]
                    Jws[:, off + nb + k] += -(RF @ Rz[:, 1]) * dpsi[k]
                for k in range(nt):
                    Jws[:, off + 2 * nb + k] += (RF @ Rz @ Ry[:, 0]) * chi[k]
                Rs = Rz @ Ry @ _rx(th)
                return p + rd, RF @ Rs, Jps, Jws

            Isec = np.diag([b.polar_inertia, 0.0, 0.0])
            for s, w in zip(sh.s, sh.w):
                r, Rw, Jps, Jws = section(s)
                elems.append((b.mass_per_length * w, Isec * w, r, Rw, Jps, Jws))
            rL, RL, JpL, JwL = section(b.length)
            if i + 1 < len(bodies) or b.end_at_tip:
                R, p, Jp, Jw = RL @ F, rL, JpL, JwL
            off += b.n_modes
        if beams.get(len(bodies) - 1) is not None and not beams[len(bodies) - 1].end_at_tip:
            R, p, Jp, Jw = last
        pe = np.array(arm.rigid.pe, float)
        b = beams.get(len(bodies) - 1)
        if b is not None and b.end_at_tip:
            pe = pe - b.length * np.array(b.frame[0])
        rc = R @ pe
        return elems, p + rc, Jp - _skew(rc) @ Jw

    def _jdot(self, x, xd):
        xc = np.asarray(x, float) + 1j * EPS * np.asarray(xd, float)
        ec, pc, Jc = self._walk(xc)
        return ([(np.imag(e[4]) / EPS, np.imag(e[5]) / EPS) for e in ec], np.imag(Jc) / EPS)

    def fk(self, x):
        return self._walk(np.asarray(x, float))[1]

    def jac(self, x):
        return self._walk(np.asarray(x, float))[2]

    def jdot_qd(self, x, xd):
        return self._jdot(x, xd)[1] @ np.asarray(xd, float)

    def mass(self, x):
        elems = self._walk(np.asarray(x, float))[0]
        M = np.zeros((self.n, self.n))
        for m, I, r, R, Jv, Jw in elems:
            Iw = R @ I @ R.T
            M += m * Jv.T @ Jv + Jw.T @ Iw @ Jw
        return M

    def gravity_force(self, x):
        elems = self._walk(np.asarray(x, float))[0]
        return -sum(m * Jv.T @ self.g for m, _, _, _, Jv, _ in elems)

    def coriolis(self, x, xd):
        """Kane's C (the model's factorisation: C xd + g = h, Mdot - 2C skew)."""
        xd = np.asarray(xd, float)
        elems = self._walk(np.asarray(x, float))[0]
        dots = self._jdot(x, xd)[0]
        C = np.zeros((self.n, self.n))
        for (m, I, r, R, Jv, Jw), (Jvd, Jwd) in zip(elems, dots):
            Iw = R @ I @ R.T
            w = Jw @ xd
            C += m * Jv.T @ Jvd + Jw.T @ (Iw @ Jwd + _skew(w) @ Iw @ Jw)
        return C

    def bias(self, x, xd):
        """h = C xd + g (Kane)."""
        return self.coriolis(x, xd) @ np.asarray(xd, float) + self.gravity_force(x)

    def bias_lagrange(self, x, xd):
        """h = Mdot xd - 1/2 d(xd^T M xd)/dx + g, dM by the complex step of `mass`."""
        x, xd = np.asarray(x, float), np.asarray(xd, float)
        Mc = lambda z: self._mass_c(z)
        Md = np.imag(Mc(x + 1j * EPS * xd)) / EPS
        grad = np.array([np.imag(xd @ Mc(x + 1j * EPS * np.eye(self.n)[k]) @ xd) / EPS
                         for k in range(self.n)])
        return Md @ xd - 0.5 * grad + self.gravity_force(x)

    def _mass_c(self, z):
        elems = self._walk(z)[0]
        M = np.zeros((self.n, self.n), complex)
        for m, I, r, R, Jv, Jw in elems:
            M += m * Jv.T @ Jv + Jw.T @ (R @ I @ R.T) @ Jw
        return M

    def forward_dynamics(self, x, xd, tau):
        x, xd = np.asarray(x, float), np.asarray(xd, float)
        rhs = -self.bias(x, xd) - self.K @ x - self.D @ xd
        rhs[:self.nj] += tau
        return np.linalg.solve(self.mass(x), rhs)

    def rigid(self, name, theta, thetad=None):
        """rigid_* slots: the model at q_e = 0 (qd_e = 0)."""
        x = np.zeros(self.n)
        x[:self.nj] = theta
        xd = np.zeros(self.n)
        if thetad is not None:
            xd[:self.nj] = thetad
        nj = self.nj
        return {"rigid_fk": lambda: self.fk(x), "rigid_jac": lambda: self.jac(x)[:, :nj],
                "rigid_mass": lambda: self.mass(x)[:nj, :nj],
                "rigid_coriolis": lambda: self.coriolis(x, xd)[:nj, :nj],
                "rigid_jdot_qd": lambda: self.jdot_qd(x, xd)}[name]()
