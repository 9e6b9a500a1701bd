"""Natural frequencies and mode shapes of the undamped model, linearised at a configuration.

At q* = [theta*; q_e = 0] the linearised undamped equations are M0 q'' + K q = 0 with
M0 = M(q*) and K = blockdiag(0_N, K_ee) (docs/theory.md sections 1 and 3.5). Two joint conditions:

* ``joints="free"``: K v = w^2 M0 v on all n_q coordinates. Its N rigid-body modes are
  w = 0 and are dropped. They are removed exactly rather than by thresholding small
  eigenvalues: the theta rows of K vanish, so for w != 0 the theta block of a mode is
  v_r = -M_rr^-1 M_re v_e and the elastic block solves K_ee v_e = w^2 S v_e with the
  Schur complement S = M_ee - M_er M_rr^-1 M_re. The full vector [v_r; v_e] is
  M0-orthonormal exactly when v_e is S-orthonormal (these are docs/theory.md section 3.5's [Phi; Q_e]).
* ``joints="locked"``: the joints are clamped; only (M0_ee, K_ee) enters.

Either way the generalised symmetric problem K_ee v = w^2 S v is solved with numpy only:
Cholesky S = L L^T, then the ordinary symmetric eigenproblem of L^-1 K_ee L^-T.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.planar.bodies import stiffness
from modelgen.planar.chain import derive
from modelgen.description.spec import Robot

JOINTS = ("free", "locked")


@lru_cache(maxsize=32)
def _mass_function(robot: Robot) -> ca.Function:
    """casadi.Function q -> M(q), built once per (frozen, hashable) Robot."""
    dv = derive(robot)
    return ca.Function(f"{robot.cname}_M", [dv.q], [dv.M])


def mass_matrix(robot: Robot, config=None) -> np.ndarray:
    """M0 = M(q*) with q* = [config (default zeros); q_e = 0]."""
    N = robot.n_joints
    if config is None:
        theta = np.zeros(N)
    else:
        theta = np.asarray(config, dtype=float).reshape(-1)
        if theta.size != N:
            raise ValueError(f"config must hold the {N} joint angle(s) of robot "
                             f"{robot.name!r}: expected length {N}, got {theta.size}")
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"config must be finite, got {theta.tolist()}")
    q = np.concatenate([theta, np.zeros(robot.n_elastic)])
    M0 = np.array(_mass_function(robot)(q), dtype=float)
    return 0.5 * (M0 + M0.T)


def _gen_eigh(K: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K v = lam M v for symmetric K and s.p.d. M; lam ascending, V M-orthonormal."""
    L = np.linalg.cholesky(M)
    Linv_K = np.linalg.solve(L, K)                 # L^-1 K
    A = np.linalg.solve(L, Linv_K.T).T             # L^-1 K L^-T  (K symmetric)
    lam, Y = np.linalg.eigh(0.5 * (A + A.T))
    V = np.linalg.solve(L.T, Y)                    # v = L^-T y
    return lam, V


def mode_shapes(robot: Robot, config=None, joints: str | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(omega, V): elastic natural frequencies (rad/s, ascending) and M0-orthonormal modes.

    V has one column per frequency. For ``joints="free"`` its rows are all n_q
    coordinates [theta; q_e]; for ``joints="locked"`` only the n_elastic coordinates q_e.
    A robot without elastic coordinates gives an empty omega (and V with no columns).
    """
    joints = robot.joints if joints is None else joints
    if joints not in JOINTS:
        raise ValueError(f"joints must be one of {', '.join(JOINTS)}, got {joints!r}")
    N, ne = robot.n_joints, robot.n_elastic
    M0 = mass_matrix(robot, config)              # validates config even with ne = 0
    rows = robot.n_q if joints == "free" else ne
    if ne == 0:
        return np.zeros(0), np.zeros((rows, 0))
    if robot.gravity is not None:
        return _gravity_modes(robot, config, joints)
    Kee = stiffness(robot)[N:, N:]
    Mrr, Mre, Mee = M0[:N, :N], M0[:N, N:], M0[N:, N:]
    if joints == "free":
        R = np.linalg.solve(Mrr, Mre)            # M_rr^-1 M_re
        S = Mee - Mre.T @ R
    else:
        S = Mee
    lam, Ve = _gen_eigh(Kee, 0.5 * (S + S.T))
    omega = _omega(robot, lam, np.zeros(N) if config is None else np.ravel(config))
    V = np.vstack([-R @ Ve, Ve]) if joints == "free" else Ve
    return omega, V


def natural_frequencies(robot: Robot, config=None, joints: str | None = None) -> np.ndarray:
    """Elastic natural frequencies (rad/s, ascending) of the model linearised at config.

    config: the N joint angles (default zeros); q_e = 0. joints: "free" (rigid-body
    modes dropped) or "locked"; default the description's [analysis] joints.
    """
    return mode_shapes(robot, config, joints)[0]


def _rounding(lam: np.ndarray) -> float:
    """The rounding of the eigenvalues of a symmetric-definite pencil solved through its
    Cholesky factor: about n u max|lambda|; 10 times that decides a sign."""
    return 10 * lam.size * float(np.finfo(float).eps) * float(np.max(np.abs(lam), initial=0.0))


def _omega(robot: Robot, lam: np.ndarray, theta) -> np.ndarray:
    """sqrt(lambda) of elastic eigenvalues; a negative one (beyond rounding) is an unstable
    equilibrium (an arm buckled under gravity), never clipped to 0 (LinAlgError)."""
    tol = _rounding(lam)
    bad = np.nonzero(lam < -tol)[0]
    if bad.size:
        raise np.linalg.LinAlgError(
            f"{robot.name} at theta = {[round(float(t), 6) for t in theta]} rad: elastic "
            f"eigenvalue {int(bad[0]) + 1} is lambda = {float(lam[bad[0]]):.6g} 1/s^2 < 0: the "
            "equilibrium is unstable (buckled under gravity), so it has no natural frequency")
    return np.sqrt(np.maximum(lam, 0.0))


def pendulum_modes(robot: Robot, config=None) -> np.ndarray:
    """The N lowest eigenvalues lambda [1/s^2] of M(q*) v'' + K_t v = 0 with the joints free
    under gravity: the joints' pendulum modes that mode_shapes(joints="free") leaves out
    (negative: unstable, e.g. an arm held above its joint). Empty without gravity (then they
    are N exact zeros, the rigid-body modes) or without elastic coordinates."""
    if robot.gravity is None or robot.n_elastic == 0:
        return np.zeros(0)
    return _gravity_eigs(robot, config, "free")[2]


def _gravity_eigs(robot: Robot, config, joints: str):
    from modelgen.planar.equilibrium import equilibrium, stiffness_at
    N = robot.n_joints
    theta = np.zeros(N) if config is None else np.asarray(config, float).reshape(-1)
    eq = equilibrium(robot, theta)
    M0 = np.array(_mass_function(robot)(eq.q), dtype=float)
    M0 = 0.5 * (M0 + M0.T)
    Kq = stiffness_at(robot, eq.q)
    if joints == "locked":
        lam, V = _gen_eigh(Kq[N:, N:], M0[N:, N:])
        return lam, V, np.zeros(0), theta
    lam, V = _gen_eigh(Kq, M0)
    # the rounding of the whole spectrum, decided before the split
    lam_p = np.where(np.abs(lam[:N]) <= _rounding(lam), 0.0, lam[:N])
    return lam[N:], V[:, N:], lam_p, theta


def _gravity_modes(robot: Robot, config, joints: str) -> tuple[np.ndarray, np.ndarray]:
    """Modes of the linearisation about the static equilibrium under gravity
    (docs/theory.md section 1.9): M(q*) v'' + (K + dg/dq(q*)) v = 0 with the joint torques
    held at the values that hold q*. Locked joints: the elastic block only. Free joints:
    all n_q coordinates; gravity gives the joints a (pendulum) stiffness of their own,
    so the N lowest eigenvalues, the joints' pendulum modes (negative for an arm held
    above its joint), are left out here instead of N exact zeros and reported by
    pendulum_modes. A negative elastic eigenvalue is an error (_omega), never clipped."""
    lam, V, _, theta = _gravity_eigs(robot, config, joints)
    return _omega(robot, lam, theta), V
