"""Inverse kinematics of the equivalent rigid robot, and what the inverses need of a chain.

* `ik`: closed form for the chains that allow it (1R angle, 2R position, 3R pose with the
  end effector on the last body's axis); numerical otherwise (damped least squares on
  the rigid equivalent's fk and Jacobian, then moved along the solution set to the
  solution nearest a reference configuration: the redundancy resolution of the start
  configuration, see `ik`). Unreachable targets raise `Unreachable` with the reason
  instead of returning a least-squares guess.
* `check_invertible`: a description whose output moves with fewer joints than it has
  coordinates (a 2-joint arm with a pose output) has no inverse at all; refused with a
  clear message before anything is compiled.
* `reach_violation`: the exact workspace test of a planar revolute chain (an annulus),
  for robots without a closed-form IK.
* `null_space_gains`: the documented default of the modified tip's null-space term
  (docs/runtime.md, "Redundant robots").
"""
from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.description.outputs import OUTPUTS
from modelgen.description.spec import Robot, SpecError


class Unreachable(ValueError):
    pass


class NotInvertible(SpecError, ValueError):
    """The description's output cannot be inverted (too few joints move it)."""


def link_lengths(robot: Robot) -> list[float]:
    """Rigid joint-to-joint lengths, the last one to the end-effector point."""
    N = robot.n_joints
    return [b.length for b in robot.bodies[:N - 1]] + [robot.ee_x]


def has_closed_form(robot: Robot) -> bool:
    N = robot.n_joints
    return robot.ee_body == N - 1 and (N, robot.output) in {(1, "angle"), (2, "position"),
                                                            (3, "pose")}


def angle_rows(robot: Robot) -> tuple[int, ...]:
    """Rows of the output that are angles (compared modulo 2 pi)."""
    return OUTPUTS[robot.output].angles


def wrap(x):
    """x mapped to [-pi, pi)."""
    return (np.asarray(x, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def effective_joints(robot: Robot) -> int:
    """Joints that move the end-effector output of the rigid equivalent: those up to the
    end-effector's body, the body's own joint only when it moves the output (always for a
    pose; for a point only when the point is off the joint axis, x > 0)."""
    k = robot.ee_body
    return k + (1 if robot.output == "pose" or robot.ee_x > 0 else 0)


def check_invertible(robot: Robot) -> None:
    """NotInvertible (a SpecError and a ValueError) when fewer joints move the output than
    it has coordinates: no inverse (rigid, modified tip, inner-outer) exists, whatever the
    trajectory. More joints than coordinates is fine (redundant, docs/runtime.md)."""
    eff, no = effective_joints(robot), robot.n_out
    if eff >= no:
        return
    where = (f"the end effector sits on body {robot.ee_body + 1}"
             + (" on its joint axis (x = 0)" if robot.output != "pose" and robot.ee_x == 0
                else ""))
    raise NotInvertible(robot.source, "end_effector.output",
                        f"the {robot.output!r} output has {no} coordinates but only {eff} "
                        f"joint(s) move it ({where}); an inverse needs at least {no} "
                        f"(choose a smaller output, e.g. 'position' or 'angle', or move the "
                        f"end effector to a later body)")


def null_space_gains(lambda_: float) -> tuple[float, float]:
    """(k_p, k_d) of the modified tip's null-space term for a redundant robot:
    critically damped at omega_n = lambda_ / 10, ten times slower than the output filter
    (k_p = omega_n^2, k_d = 2 omega_n). The C runtime uses the same rule
    (mg_mtip.c, NULL_SPACE_RATIO) unless mg_mtip_set_null_space overrides it."""
    w = 0.1 * float(lambda_)
    return w * w, 2.0 * w


def closed_form_ik(robot: Robot):
    """CasADi expressions (p, branch) -> (theta, ok); ok = 1 when reachable."""
    N = robot.n_joints
    p, branch = ca.SX.sym("p", robot.n_out), ca.SX.sym("branch")
    L = link_lengths(robot)
    if N == 1:
        return p, branch, p[0], ca.SX(1)
    if N == 3:
        phi = p[2]
        wx, wy = p[0] - L[2] * ca.cos(phi), p[1] - L[2] * ca.sin(phi)
    else:
        wx, wy = p[0], p[1]
    L1, L2 = L[0], L[1]
    c2 = (wx * wx + wy * wy - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    ok = ca.if_else(ca.fabs(c2) <= 1 + 1e-12, 1, 0)
    c2c = ca.fmin(ca.fmax(c2, -1), 1)
    s2 = ca.sign(branch) * ca.sqrt(1 - c2c * c2c)
    s2 = ca.if_else(branch == 0, ca.sqrt(1 - c2c * c2c), s2)
    th2 = ca.atan2(s2, c2c)
    th1 = ca.atan2(wy, wx) - ca.atan2(L2 * s2, L1 + L2 * c2c)
    th = [th1, th2] + ([phi - th1 - th2] if N == 3 else [])
    return p, branch, ca.vertcat(*th), ok


@lru_cache(maxsize=32)
def _closed_form_fn(robot: Robot):
    """closed_form_ik as one CasADi Function, built once per robot (ik is called per
    sample along a path by the studies)."""
    ps, bs, th, ok = closed_form_ik(robot)
    return ca.Function("ik", [ps, bs], [th, ok])


# ------------------------------------------------------------------ workspace

def _annulus(links) -> tuple[float, float]:
    """Distances from the base a planar chain of revolute joints with these link lengths
    reaches: exactly [max(0, a_max - (sum - a_max)), sum]."""
    s = float(sum(links))
    a = float(max(links)) if links else 0.0
    return max(0.0, a - (s - a)), s


def reach_violation(robot: Robot, P) -> tuple[int, str] | None:
    """The first sample of P (K x n_out) outside the rigid workspace, with the reason, or
    None. Exact for the planar revolute chain (no joint limits): a point output is
    reachable iff its distance from the base lies in the annulus of the links up to the
    end effector; a pose iff its wrist (the point x before the end effector along phi)
    lies in the annulus of the links before the end-effector body. An output without the
    tip's x, y (OUTPUTS[...].has_path false: angles only) is always reachable."""
    P = np.atleast_2d(np.asarray(P, dtype=float))
    if not OUTPUTS[robot.output].has_path:
        return None
    k = robot.ee_body
    L = [b.length for b in robot.bodies[:k]]
    if robot.output == "pose":
        W = P[:, :2] - robot.ee_x * np.column_stack([np.cos(P[:, 2]), np.sin(P[:, 2])])
        what, links = "wrist", L
    else:
        W, what, links = P[:, :2], "end effector", L + [robot.ee_x]
    lo, hi = _annulus(links)
    r = np.hypot(W[:, 0], W[:, 1])
    bad = (r > hi * (1 + 1e-12) + 1e-12) | (r < lo * (1 - 1e-12) - 1e-12)
    if not bad.any():
        return None
    i = int(np.argmax(bad))
    return i, (f"the {what} would be {r[i]:.6g} m from the base, outside the reachable "
               f"[{lo:.6g}, {hi:.6g}] m")


# ------------------------------------------------------------------ numerical IK

@lru_cache(maxsize=32)
def _rigid_fns(robot: Robot):
    """rigid fk, J_r and the Hessian (theta, nu) -> sum_i nu_i d2 p_i / dtheta2."""
    # from the derivation, as planar/functions.py builds its rigid_fk and rigid_jac slots
    # (functions imports this module for the closed forms, not the other way round)
    from modelgen.planar.chain import derive, rigid_expressions
    th_s, _, _, _, Jr, _, pr = rigid_expressions(derive(robot))
    fk = ca.Function(f"{robot.cname}_rigid_fk", [th_s], [ca.densify(pr)], ["theta"], ["p"],
                     {"cse": True})
    jac = ca.Function(f"{robot.cname}_rigid_jac", [th_s], [ca.densify(Jr)], ["theta"],
                      ["J_r"], {"cse": True})
    th, nu = ca.SX.sym("theta", robot.n_joints), ca.SX.sym("nu", robot.n_out)
    hess = ca.Function("ik_hess", [th, nu], [ca.hessian(ca.dot(nu, fk(th)), th)[0]])
    return fk, jac, hess


RESTARTS = 8          # further starts when the first one fails (fixed seed: deterministic)
_SEED = 20240614


def ik(robot: Robot, p, branch: float | None = None, guess=None, fk=None, jac=None,
       tol: float = 1e-12, max_iter: int = 200) -> np.ndarray:
    """theta with p_rigid(theta) = p (angle rows of the output compared modulo 2 pi).

    Closed form (`has_closed_form`): the elbow branch is `branch` (+1: sin theta_2 >= 0),
    or when branch is None the sign of sin(guess[1]) (+1 without a guess); with a guess
    every angle is moved by a multiple of 2 pi to the nearest of the guess's.

    Otherwise (any other chain, redundant ones included) numerically, from a start
    towards a reference configuration r:
    1. damped least squares (Levenberg-Marquardt: dtheta = J^T (J J^T + m I)^-1 e, e the
       residual with its angle rows wrapped to [-pi, pi), m adapted) until |e| <= tol,
       at most max_iter steps;
    2. the secondary criterion: moved along the solution set (steps projected on the
       null space of J, each pulled back onto it by minimum-norm Gauss-Newton steps) to
       a local minimiser of |theta - r| (at most 200 steps), then every angle moved by a
       multiple of 2 pi to the nearest of r's. A square chain has no such freedom and
       step 2 changes nothing; a guess that already solves the target comes back as is.
    With a guess: r = guess and the first start is the guess; its solution is returned
    (so the guess picks the branch: the solution on its side of the solution set). Only
    if it fails, RESTARTS starts r + uniform(-pi, pi)^N (fixed seed) are tried and the
    solution nearest r is kept.
    Without a guess: r = 0, and every start is tried (0 with the joints after the first
    bent by 0.5 rad, to the side of `branch` first, then to the other, and the RESTARTS
    random ones); the solution nearest 0 is returned (`branch` only breaks ties).
    fk, jac: callables theta -> p, J_r (default: the model's CasADi functions).
    """
    p = np.asarray(p, dtype=float).ravel()
    if p.size != robot.n_out or not np.all(np.isfinite(p)):
        raise ValueError(f"target must be {robot.n_out} finite numbers, got {p.tolist()}")
    N = robot.n_joints
    if guess is not None:
        guess = np.asarray(guess, dtype=float).ravel()
        if guess.size != N or not np.all(np.isfinite(guess)):
            raise ValueError(f"the IK guess must be {N} finite joint angles, got "
                             f"{guess.tolist()}")
    if has_closed_form(robot):
        if branch is None:
            branch = -1.0 if (guess is not None and N >= 2 and np.sin(guess[1]) < 0) else 1.0
        th, ok = _closed_form_fn(robot)(p, branch)
        if float(ok) != 1:
            raise Unreachable(f"{robot.name}: target {p.tolist()} is outside the workspace "
                              f"(wrist at distance beyond |L1 +- L2|)")
        th = np.array(th, dtype=float).ravel()
        if guess is not None:
            th = th + 2 * np.pi * np.round((guess - th) / (2 * np.pi))
        return th
    check_invertible(robot)
    bad = reach_violation(robot, p)
    if bad is not None:
        raise Unreachable(f"{robot.name}: target {p.tolist()} is outside the workspace "
                          f"({bad[1]})")
    hess = None
    if fk is None and jac is None:
        cfk, cjac, chess = _rigid_fns(robot)
        fk = lambda t: np.array(cfk(t), dtype=float).ravel()
        jac = lambda t: np.array(cjac(t), dtype=float).reshape(robot.n_out, N)
        hess = lambda t, nu: np.array(chess(t, nu), dtype=float)
    elif fk is None or jac is None:
        raise ValueError("give both fk and jac callables, or neither")
    solver = _Solver(robot, p, fk, jac, tol, max_iter, hess)
    rng = np.random.default_rng(_SEED)
    if guess is not None:
        sol = solver.solve(guess.copy(), guess)
        if sol is not None:
            return sol
        starts, ref = guess + rng.uniform(-np.pi, np.pi, (RESTARTS, N)), guess
    else:
        side = 1.0 if branch is None or branch >= 0 else -1.0
        first = np.full(N, 0.5 * side)
        first[0] = 0.0
        starts = np.vstack([first, -first, rng.uniform(-np.pi, np.pi, (RESTARTS, N))])
        ref = np.zeros(N)
    sols = [s for s in (solver.solve(x, ref) for x in starts) if s is not None]
    if not sols:
        raise Unreachable(f"{robot.name}: no joint angles reach {p.tolist()} "
                          f"({len(starts) + (guess is not None)} starts, best residual "
                          f"{solver.best:.3g}); the target is likely outside the workspace")
    return min(sols, key=lambda s: float(np.linalg.norm(s - ref)))


class _Solver:
    """The numerical IK of one target (see `ik`)."""

    def __init__(self, robot, p, fk, jac, tol, max_iter, hess=None):
        self.p, self.fk, self.jac, self.tol, self.max_iter = p, fk, jac, tol, max_iter
        self.hess = hess
        self.rows = list(angle_rows(robot))
        self.best = math.inf

    def residual(self, th):
        e = self.p - np.asarray(self.fk(th), dtype=float).ravel()
        e[self.rows] = wrap(e[self.rows])
        return e

    def lm(self, th):
        """Levenberg-Marquardt from th: a solution or None."""
        e = self.residual(th)
        f = float(e @ e)
        m = None
        for _ in range(self.max_iter):
            self.best = min(self.best, math.sqrt(f))
            if not math.isfinite(f):
                return None
            if math.sqrt(f) <= self.tol:
                return th
            J = self.jac(th)
            A = J @ J.T
            scale = max(float(np.max(np.diag(A))), 1e-300)
            m = 1e-3 * scale if m is None else m
            while True:
                step = J.T @ np.linalg.solve(A + m * np.eye(A.shape[0]), e)
                cand = th + step
                ec = self.residual(cand)
                fc = float(ec @ ec)
                if fc < f:
                    th, e, f = cand, ec, fc
                    m = max(m / 10, 1e-15 * scale)
                    break
                m *= 10
                if m > 1e12 * scale:       # no descent: a local minimum of |e| > 0
                    return None
        return th if math.sqrt(f) <= self.tol else None

    def retract(self, th):
        """th pulled back onto the solution set by minimum-norm Gauss-Newton steps."""
        for _ in range(30):
            e = self.residual(th)
            if not np.all(np.isfinite(e)):
                return None
            if np.linalg.norm(e) <= self.tol:
                return th
            J = self.jac(th)
            try:
                th = th + J.T @ np.linalg.solve(J @ J.T, e)
            except np.linalg.LinAlgError:
                return None
        return None

    def nearest(self, th, ref):
        """A local minimiser of |theta - ref| on the solution set, starting at th: Newton
        steps on the optimality conditions (theta - ref + J^T nu = 0, p(theta) = target)
        where the Hessian is known and positive definite on the null space of J, else
        projected-gradient steps; every step pulled back onto the solution set and kept
        only if it brings theta nearer ref."""
        d = np.linalg.norm(th - ref)
        N = th.size
        for _ in range(200):
            J = self.jac(th)
            g = th - ref
            try:
                nu = -np.linalg.solve(J @ J.T, J @ g)
            except np.linalg.LinAlgError:
                break
            pg = g + J.T @ nu                     # g projected on the null space of J
            if np.linalg.norm(pg, np.inf) <= 1e-12 * max(1.0, d):
                break
            if self.hess is not None:
                H = np.eye(N) + self.hess(th, nu)
                Z = np.linalg.svd(J)[2][J.shape[0]:].T
                if Z.size and np.linalg.eigvalsh(Z.T @ H @ Z).min() > 0:
                    no = J.shape[0]
                    K = np.block([[H, J.T], [J, np.zeros((no, no))]])
                    step = np.linalg.solve(K, np.r_[-pg, self.residual(th)])[:N]
                    cand = self.retract(th + step)
                    # not farther than roundoff: near the minimiser |theta - ref| is flat
                    if cand is not None and np.linalg.norm(cand - ref) <= d * (1 + 1e-12):
                        th, d = cand, np.linalg.norm(cand - ref)
                        continue
            a = 1.0
            while a > 1e-6:
                cand = self.retract(th - a * pg)
                if cand is not None and np.linalg.norm(cand - ref) < d:
                    th, d = cand, np.linalg.norm(cand - ref)
                    break
                a /= 2
            else:
                break
        return th

    def solve(self, start, ref):
        th = self.lm(np.array(start, dtype=float))
        if th is None:
            return None
        th = self.nearest(th, ref)
        return th + 2 * np.pi * np.round((ref - th) / (2 * np.pi))
