"""Rigid URDF arms: base inertial parameters and joint friction by linear least squares.

The joint torques of a rigid arm are linear in each body's ten inertial parameters
phi_i = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] (I about the body's
joint-frame origin, body axes; Pinocchio's dynamic-parameter order), so

    tau = Y(q, qd, qdd) phi + diag(qd) b + diag(tanh(qd / v)) c

with Y the joint-torque regressor (n x 10 n), b the viscous and c the Coulomb friction
coefficients (the smooth sign of docs/identification.md, velocity v). `regressor(arm)`
builds Y as the exact Jacobian of the project's recursive Newton-Euler
(`modelgen.spatial.model.rnea`) in the inertial parameters, written as CasADi symbols.

Not every parameter reaches the torques: some never do (a base body's mass), some only
in fixed combinations. QR with column pivoting of the stacked regressor W picks r
independent columns (the base parameters); the others are combinations of them,
beta = phi_B + R11^-1 R12 phi_D, and the least-squares fit W_B beta = tau gives beta with
Cov = s^2 (W_B^T W_B)^-1, s^2 = RSS / (m - r). The joint rates and accelerations come
from the measured angles by a Savitzky-Golay filter (a local cubic or quartic fitted to
`window` samples), as a real controller's log has angles only.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from modelgen.description.urdf import RigidArm
from modelgen.spatial.model import _Link, chain, rnea

PARAMS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def _symbolic_links(arm: RigidArm):
    """The arm's links with every inertial parameter a CasADi symbol (phi, 10 n) and the
    nominal values of those symbols."""
    links, _, _ = chain(arm)
    phi = ca.SX.sym("phi", 10 * len(links))
    out, nominal = [], []
    for i, L in enumerate(links):
        p = [phi[10 * i + k] for k in range(10)]
        Io = [[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]]
        out.append(_Link(L.R0, L.p0, L.k, L.sign, p[0], [p[1], p[2], p[3]], Io))
        I = np.array([[float(x) for x in row] for row in L.Io])
        nominal += [L.m, *[float(x) for x in L.h], I[0, 0], I[0, 1], I[1, 1], I[0, 2],
                    I[1, 2], I[2, 2]]
    return out, phi, np.array(nominal)


def regressor(arm: RigidArm) -> tuple[ca.Function, np.ndarray]:
    """(Y, phi0): Y(q, qd, qdd) -> the n x 10 n joint-torque regressor, and the arm's own
    inertial parameters phi0 (so tau = Y phi0 is its inverse dynamics with gravity)."""
    links, phi, phi0 = _symbolic_links(arm)
    n = len(links)
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    tau = ca.vertcat(*rnea(links, q, qd, qdd, arm.gravity))
    Y = ca.jacobian(tau, phi)
    return ca.Function("Y", [q, qd, qdd], [Y]), phi0


def derivatives(t: np.ndarray, theta: np.ndarray, window: int = 31, order: int = 4):
    """(q, qd, qdd) from sampled angles by a Savitzky-Golay filter (uniform t)."""
    from scipy.signal import savgol_filter
    h = float(t[1] - t[0])
    w = min(window, theta.shape[0] - (1 - theta.shape[0] % 2))
    if w <= order:
        raise ValueError(f"the record has {theta.shape[0]} samples: at least {order + 2} "
                         "are needed for the rate and acceleration filter")
    f = lambda d: savgol_filter(theta, w, order, deriv=d, delta=h, axis=0)  # noqa: E731
    return f(0), f(1), f(2)


@dataclass
class RigidResult:
    names: list[str]            # the base parameters, each phi_i + combination
    estimate: np.ndarray
    se: np.ndarray
    nominal: np.ndarray         # the description's value of each base parameter
    rank: int
    singular_values: np.ndarray
    combination: np.ndarray     # base = combination @ [phi; b; c]
    dof: int
    s2: float
    residual_rms: np.ndarray    # per joint, N m


def stacked(arm: RigidArm, q, qd, qdd, friction: bool = True, velocity: float = 0.01):
    """The stacked regressor W ((K n) x (10 n [+ 2 n])) over K samples."""
    Y, _ = regressor(arm)
    K, n = q.shape
    Ym = Y.map(K)
    W = np.array(Ym(q.T, qd.T, qdd.T)).reshape(n, K, 10 * n)   # [Y_0, Y_1, ...]
    W = np.transpose(W, (1, 0, 2)).reshape(K * n, 10 * n)
    if friction:
        Fv = np.zeros((K, n, n))
        Fc = np.zeros((K, n, n))
        idx = np.arange(n)
        Fv[:, idx, idx] = qd
        Fc[:, idx, idx] = np.tanh(qd / velocity)
        W = np.hstack([W, Fv.reshape(K * n, n), Fc.reshape(K * n, n)])
    return W


def identify_rigid(arm: RigidArm, t, tau, theta, *, friction: bool = True,
                   velocity: float = 0.01, window: int = 31, rank_tol: float = 1e-8
                   ) -> RigidResult:
    """Base inertial parameters (and viscous, Coulomb joint friction) of `arm` from a
    record: t (K,), tau (K, n) joint torques, theta (K, n) joint angles."""
    from scipy.linalg import qr
    q, qd, qdd = derivatives(np.asarray(t, float), np.asarray(theta, float), window)
    edge = window // 2 + 1                 # the filter's end samples are less accurate
    q, qd, qdd, tau = q[edge:-edge], qd[edge:-edge], qdd[edge:-edge], \
        np.asarray(tau, float)[edge:-edge]
    n = arm.n
    W = stacked(arm, q, qd, qdd, friction, velocity)
    y = tau.reshape(-1)
    scale = np.linalg.norm(W, axis=0)
    scale[scale == 0] = 1.0
    Q, R, piv = qr(W / scale, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > rank_tol * d[0]))
    B, D = piv[:r], piv[r:]
    # W_D = W_B X  (X = R11^-1 R12 in scaled columns)
    X = np.linalg.solve(R[:r, :r], R[:r, r:]) * scale[D][None, :] / scale[B][:, None]
    comb = np.zeros((r, W.shape[1]))
    comb[np.arange(r), B] = 1.0
    comb[:, D] = X
    comb[np.abs(comb) < 1e-10] = 0.0
    WB = W[:, B]
    beta, *_ = np.linalg.lstsq(WB, y, rcond=None)
    res = y - WB @ beta
    dof = y.size - r
    s2 = float(res @ res / dof)
    cov = s2 * np.linalg.inv(WB.T @ WB)
    names_all = [f"body.{i + 1}.{p}" for i in range(n) for p in PARAMS]
    if friction:
        names_all += [f"body.{i + 1}.friction.viscous" for i in range(n)]
        names_all += [f"body.{i + 1}.friction.coulomb" for i in range(n)]
    names = []
    for row in comb:
        lead = int(np.argmax(row == 1.0))
        terms = [f"{c:+.6g} {names_all[j]}" for j, c in enumerate(row)
                 if c and j != lead]
        names.append(names_all[lead] + (" " + " ".join(terms) if terms else ""))
    _, phi0 = regressor(arm)
    full0 = np.concatenate([phi0, np.zeros(W.shape[1] - phi0.size)])
    sv = np.linalg.svd(W / scale, compute_uv=False)
    return RigidResult(names=names, estimate=beta, se=np.sqrt(np.diag(cov)),
                       nominal=comb @ full0, rank=r, singular_values=sv, combination=comb,
                       dof=dof, s2=s2,
                       residual_rms=np.sqrt(np.mean(res.reshape(-1, n) ** 2, axis=0)))
