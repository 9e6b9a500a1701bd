"""Static elastic equilibrium under gravity at a joint configuration (docs/theory.md 1.9).

At rest (qd = 0) the model reads B tau = h(q, 0) + K q, with h(q, 0) = g(q) the
gravity force. Its elastic rows carry no torque, so the equilibrium deflection q_e at
joint angles theta solves

    F(q_e) = K_ee q_e + g_e(theta, q_e) = 0,     F = dV/dq_e,  V = 1/2 q^T K q + V_g(q),

and the joint rows give the torques that hold it, tau = g_theta(theta, q_e). F is the
gradient of the total potential V, so the solver is Newton's method on V with a
backtracking line search (at most MAX_ITER iterations, each at most MAX_HALVING
halvings): every step decreases V, and a Hessian dF/dq_e that is not positive definite
at the solution means that the arm has no stable equilibrium there (it buckles under its
own weight): that is an error, never a silently wrong deflection.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.description.spec import Robot

MAX_ITER = 50
MAX_HALVING = 30


class EquilibriumError(ValueError):
    """No stable equilibrium (buckling, or no convergence within the bounds)."""


@dataclass(frozen=True)
class Equilibrium:
    q: np.ndarray               # [theta; q_e]
    tau: np.ndarray             # joint torques that hold it (N m)
    output: np.ndarray          # end-effector output p(q)
    tip_deflection: np.ndarray  # transverse deflection psi(l) . q_e of each flexible arm (m)
    iterations: int
    residual: float             # |K_ee q_e + g_e| / scale at the solution
    min_stiffness: float        # smallest eigenvalue of dF/dq_e (positive: stable)

    def as_dict(self) -> dict:
        return {"q": self.q.tolist(), "tau": self.tau.tolist(),
                "output": self.output.tolist(),
                "tip_deflection": self.tip_deflection.tolist(),
                "iterations": self.iterations, "residual": self.residual}


@lru_cache(maxsize=16)
def _functions(robot: Robot):
    from modelgen.planar.chain import derive
    dv = derive(robot)
    N, n = robot.n_joints, robot.n_q
    th, qe = ca.SX.sym("theta", N), ca.SX.sym("qe", n - N)
    q = ca.vertcat(th, qe)
    sub = ca.Function("h0", [dv.q, dv.qd], [dv.h, dv.p])
    h0, p = sub(q, ca.SX.zeros(n))
    K = ca.DM(dv.K)
    F = h0[N:] + K[N:, N:] @ qe
    V = 0.5 * ca.dot(qe, K[N:, N:] @ qe)
    if dv.potential is not None:
        V = V + ca.Function("V", [dv.q], [dv.potential])(q)
    f = ca.Function(f"{robot.cname}_equilibrium", [th, qe],
                    [F, ca.jacobian(F, qe), V, h0[:N], p], {"cse": True})
    return f


def tip_rows(robot: Robot) -> list[tuple[int, np.ndarray]]:
    """(first elastic index in q, psi(l)) of every flexible arm, body by body."""
    from modelgen.planar.bodies import body_integrals
    out, i = [], robot.n_joints
    for bi in body_integrals(robot):
        if bi.n_modes:
            out.append((i, np.asarray(bi.arm.psi_l, float)))
            i += bi.n_modes
    return out


def equilibrium(robot: Robot, theta, tol: float = 1e-12) -> Equilibrium:
    """The stable elastic equilibrium at joint angles theta (Newton on V, bounded)."""
    N, ne = robot.n_joints, robot.n_elastic
    theta = np.asarray(theta, float).reshape(-1)
    if theta.size != N or not np.all(np.isfinite(theta)):
        raise ValueError(f"config must hold the {N} finite joint angle(s) of robot "
                         f"{robot.name!r}, got {theta.tolist()}")
    f = _functions(robot)

    def ev(x):
        F, H, V, tau, p = f(theta, x)
        return (np.array(F, float).ravel(), np.array(H, float), float(V),
                np.array(tau, float).ravel(), np.array(p, float).ravel())

    x = np.zeros(ne)
    F, H, V, tau, p = ev(x)
    # the residual's scale: the gravity load on the undeformed arm (zero without gravity)
    scale = max(float(np.abs(F).max()) if ne else 0.0, 1e-300)
    it, lam_min = 0, np.inf
    for it in range(1, MAX_ITER + 1):
        if ne == 0 or np.abs(F).max() <= tol * scale:
            break
        try:
            dx = -np.linalg.solve(H, F)
        except np.linalg.LinAlgError:
            raise EquilibriumError(f"robot {robot.name!r} at theta = {theta.tolist()}: "
                                   "the elastic stiffness under gravity is singular "
                                   "(the arm is at its buckling load)") from None
        t = 1.0
        for _ in range(MAX_HALVING):
            xn = x + t * dx
            Fn, Hn, Vn, taun, pn = ev(xn)
            if np.all(np.isfinite(Fn)) and Vn <= V + 1e-4 * t * float(F @ dx) + \
                    1e-14 * abs(V):
                break
            t *= 0.5
        else:
            raise EquilibriumError(f"robot {robot.name!r} at theta = {theta.tolist()}: "
                                   "no descent of the potential energy (the arm has no "
                                   "stable equilibrium: it buckles under its own weight)")
        x, F, H, V, tau, p = xn, Fn, Hn, Vn, taun, pn
        if np.abs(t * dx).max() <= 1e-15 * max(1.0, np.abs(x).max()) and \
                np.abs(F).max() <= 1e-8 * scale:
            break
    else:
        raise EquilibriumError(f"robot {robot.name!r} at theta = {theta.tolist()}: the "
                               f"equilibrium did not converge in {MAX_ITER} Newton steps "
                               f"(residual {np.abs(F).max() / scale:.3g})")
    if ne:
        lam_min = float(np.linalg.eigvalsh(0.5 * (H + H.T)).min())
        if lam_min <= 0:
            raise EquilibriumError(
                f"robot {robot.name!r} at theta = {theta.tolist()}: the equilibrium is "
                f"unstable (smallest stiffness eigenvalue {lam_min:.3g}): the arm buckles "
                "under its own weight")
    q = np.concatenate([theta, x])
    tips = np.array([float(psi @ q[i:i + psi.size]) for i, psi in tip_rows(robot)])
    res = float(np.abs(F).max() / scale) if ne else 0.0
    return Equilibrium(q, tau, p, tips, it, res, lam_min)


def stiffness_at(robot: Robot, q) -> np.ndarray:
    """K + d h(q, 0)/dq: the stiffness of the linearisation about a rest state q (the
    gravity and geometric stiffness added to the bending stiffness)."""
    from modelgen.planar.chain import derive
    dv = derive(robot)
    K = np.array(dv.K, float)
    if dv.gravity is None:
        return K
    fn = _gravity_jacobian(robot)
    G = np.array(fn(np.asarray(q, float)), float)
    return K + 0.5 * (G + G.T)


@lru_cache(maxsize=16)
def _gravity_jacobian(robot: Robot) -> ca.Function:
    from modelgen.planar.chain import derive
    dv = derive(robot)
    return ca.Function("dg", [dv.q], [ca.jacobian(dv.gravity, dv.q)])


def ik_at_rest(robot: Robot, p, theta, tol: float = 1e-12, max_iter: int = 30
               ) -> np.ndarray:
    """Joint angles whose static equilibrium puts the output at p: p(theta, q_e*(theta))
    = p (the rigid IK `theta` corrected for the sag; n_out = N). Newton's method with
    central differences of the equilibrium's output, at most max_iter steps."""
    theta = np.asarray(theta, float).copy()
    p = np.asarray(p, float).ravel()
    N = robot.n_joints
    if robot.gravity is None or robot.n_elastic == 0 or robot.n_out != N:
        return theta
    for _ in range(max_iter):
        r = equilibrium(robot, theta).output - p
        if np.abs(r).max() <= tol * max(1.0, np.abs(p).max()):
            return theta
        J = np.zeros((N, N))
        for j in range(N):
            d = np.zeros(N)
            d[j] = 1e-6
            J[:, j] = (equilibrium(robot, theta + d).output
                       - equilibrium(robot, theta - d).output) / 2e-6
        theta = theta - np.linalg.solve(J, r)
    raise EquilibriumError(f"robot {robot.name!r}: no joint angles hold the output at "
                           f"{p.tolist()} at rest (Newton did not converge in {max_iter} "
                           "steps)")
