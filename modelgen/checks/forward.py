"""Checks of the generated forward dynamics (`fd`, `fd_derivs`) of a planar model, against
references that share neither its expressions nor its solver (docs/forward_dynamics.md):

* backward error: the C's qdd put back into M qdd = B tau - h - K q - D qd with the C's
  own M and h (numpy); a backward-stable LDL^T solve leaves a residual of at most
  gamma_{3n+1} sum_j sqrt(M_ii M_jj) |qdd_j| per row (Higham, Thm 10.4 with
  |R^T| |R| <= sqrt(M_ii M_jj)), plus the rounding of the residual and of the right side;
  the tolerance is twice that, per row: independent of M's conditioning;
* an independent formulation evaluated by CasADi: the theory's Gram-sum M and h
  (chain.derive, not the composite form the C is generated from) solved by CasADi's
  symbolic QR (MX `solve`), differentiated by CasADi's AD through that solve. Two
  backward-stable solves of matrices equal to rounding differ by at most about
  kappa(M) n u relatively: tolerance 16 n u kappa(M), kappa at each sample;
* central differences of the C's own fd for dqdd/dq, dqdd/dqd, dqdd/dtau: truncation
  estimated by Richardson (|D(2h) - D(h)| / 3), rounding delta / h with delta the
  forward error of one fd evaluation bounded through |M^-1| and the backward error
  above, plus the same bound for the C's own solve of each derivative column; tolerance
  twice their sum plus n u |D|.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from modelgen.checks.results import CheckResult, Mismatch, U, _Collector, sample_torque
from modelgen.description.spec import Robot
from modelgen.native.cabi import CModel
from modelgen.planar.chain import derive

H_FD = 1e-6
KAPPA_MAX = 1e-6     # central differences compared only where n u kappa(M) <= this


@lru_cache(maxsize=8)
def reference(robot: Robot) -> ca.Function:
    """(q, qd, tau) -> qdd, dqdd/dq, dqdd/dqd, dqdd/dtau from the Gram-sum M and h, MX
    solve (CasADi's QR) and AD through it."""
    dv = derive(robot)
    n, N = dv.n, robot.n_joints
    Mg = ca.Function("Mg", [dv.q], [dv.M])
    hg = ca.Function("hg", [dv.q, dv.qd], [dv.h])
    q, qd, tau = ca.MX.sym("q", n), ca.MX.sym("qd", n), ca.MX.sym("tau", N)
    B = np.vstack([np.eye(N), np.zeros((n - N, N))])
    rhs = ca.mtimes(ca.DM(B), tau) - hg(q, qd) - ca.mtimes(ca.DM(dv.K), q) \
        - ca.mtimes(ca.DM(dv.D), qd)
    qdd = ca.solve(Mg(q), rhs)
    return ca.Function("fd_reference", [q, qd, tau],
                       [qdd, ca.jacobian(qdd, q), ca.jacobian(qdd, qd), ca.jacobian(qdd, tau)])


def _parts(cm: CModel, robot: Robot, q, qd, tau):
    n, N = robot.n_q, robot.n_joints
    M = np.asarray(cm.call("mass", q)).reshape(n, n)
    h = np.asarray(cm.call("bias", q, qd)).ravel()
    Bt = np.concatenate([tau, np.zeros(n - N)])
    f = Bt - h - cm.K @ q - cm.D @ qd
    return M, h, Bt, f


def _backward_bound(cm: CModel, M, h, Bt, q, qd, x) -> np.ndarray:
    """Per row: the rounding budget of the residual M x - f of an LDL^T solve (module doc)."""
    n = M.shape[0]
    d = np.sqrt(np.diag(M))
    ax = np.abs(x)
    S = ((3 * n + 1) * U * d * (d @ ax) + n * U * np.abs(M) @ ax
         + (n + 3) * U * (np.abs(h) + np.abs(cm.K) @ np.abs(q) + np.abs(cm.D) @ np.abs(qd)
                          + np.abs(Bt))
         + n * U * np.abs(M).max() * np.abs(qd).max(initial=0.0) ** 2)
    return 2 * S


def check_residual(cm: CModel, robot: Robot, pts) -> CheckResult:
    col = _Collector("fd: backward error M qdd - (B tau - h - K q - D qd)", 0.0,
                     "tolerance per row 2 (gamma_{3n+1} sum_j sqrt(M_ii M_jj)|qdd_j| + "
                     "rounding of the residual and the right side), C's own M and h")
    for q, qd in pts:
        tau = sample_torque(robot, q)
        M, h, Bt, f = _parts(cm, robot, q, qd, tau)
        for slot in ("fd", "fd_derivs"):
            if not cm.has(slot):
                continue
            x = cm.call(slot, q, qd, tau)
            x = np.asarray(x[0] if isinstance(x, tuple) else x).ravel()
            tol = _backward_bound(cm, M, h, Bt, q, qd, x)
            s = max(np.abs(f).max(), tol.max())
            col.compare(slot, {"q": q, "qd": qd, "tau": tau}, f, M @ x, tol=tol / s, scale=s)
    return col.res


def check_reference(cm: CModel, robot: Robot, pts) -> CheckResult:
    n = robot.n_q
    ref = reference(robot)
    col = _Collector("fd, fd_derivs vs CasADi (Gram M, h; QR solve; AD)", 0.0,
                     f"tolerance 16 n u kappa(M) per sample, n = {n}; relative to max|ref| "
                     "of each output")
    for q, qd in pts:
        tau = sample_torque(robot, q)
        ins = {"q": q, "qd": qd, "tau": tau}
        r = [np.array(x) for x in ref(q, qd, tau)]
        M = np.asarray(cm.call("mass", q)).reshape(n, n)
        tol = 16 * n * U * np.linalg.cond(M)
        col.compare("fd", ins, r[0].ravel(), cm.call("fd", q, qd, tau), tol=tol)
        if cm.has("fd_derivs"):
            got = cm.call("fd_derivs", q, qd, tau)
            for k, name in enumerate(("qdd", "dqdd_dq", "dqdd_dqd", "dqdd_dtau")):
                col.compare(f"fd_derivs[{name}]", ins, r[k].reshape(np.shape(got[k])),
                            got[k], tol=tol)
    return col.res


def check_central_differences(cm: CModel, robot: Robot, pts, h: float = H_FD) -> CheckResult:
    n, N = robot.n_q, robot.n_joints
    col = _Collector("fd_derivs vs central differences of the C's fd", 0.0,
                     f"h = {h:g} (x max(1, |tau|) for tau); tolerance 2 (|D(2h) - D(h)|/3 + "
                     "delta/h + e_X) + n u |D|, delta = |M^-1| (backward error bound of fd), "
                     "e_X the same bound for the solve of each column of the C's derivative")
    if not cm.has("fd_derivs"):
        return CheckResult.skip(col.res.name, f"fd_derivs not in this folder (eval NULL, "
                                f"n_q = {n}); nothing compared")
    fd = lambda a, b, c: np.asarray(cm.call("fd", a, b, c), float).ravel()
    skipped = []
    for q, qd in pts:
        tau = sample_torque(robot, q)
        ins = {"q": q, "qd": qd, "tau": tau}
        got = cm.call("fd_derivs", q, qd, tau)
        M, hb, Bt, f = _parts(cm, robot, q, qd, tau)
        kappa = np.linalg.cond(M)
        if not n * U * kappa <= KAPPA_MAX:
            skipped.append(kappa)
            continue
        Minv = np.abs(np.linalg.inv(M))
        for k, (name, dim) in enumerate((("dqdd_dq", n), ("dqdd_dqd", n), ("dqdd_dtau", N))):
            D1, D2, T = np.zeros((n, dim)), np.zeros((n, dim)), np.zeros((n, dim))
            for j in range(dim):
                x = [q, qd, tau]
                step = h * (max(1.0, abs(tau[j])) if k == 2 else 1.0)
                e = np.zeros(dim)
                e[j] = 1.0

                def at(s):
                    y = [v.copy() for v in x]
                    y[k] = y[k] + s * e
                    qdd = fd(*y)
                    Mi, hi, Bi, _ = _parts(cm, robot, y[0], y[1], y[2])
                    return qdd, Minv @ _backward_bound(cm, Mi, hi, Bi, y[0], y[1], qdd)

                (a1, d1), (b1, e1) = at(step), at(-step)
                (a2, _), (b2, _) = at(2 * step), at(-2 * step)
                D1[:, j] = (a1 - b1) / (2 * step)
                D2[:, j] = (a2 - b2) / (4 * step)
                T[:, j] = 2 * (np.abs(D2[:, j] - D1[:, j]) / 3 + (d1 + e1) / (2 * step))
            X = np.asarray(got[k + 1]).reshape(n, dim)
            # the rounding of X itself: each column solves M X_j = -G_j (|G_j| ~ |M| |X_j|)
            # with the backward error of the module doc, carried to X_j through |M^-1|
            d = np.sqrt(np.diag(M))
            aX = np.abs(X)
            T += 2 * Minv @ ((3 * n + 1) * U * np.outer(d, d @ aX) + 2 * n * U * np.abs(M) @ aX)
            s = max(np.abs(D1).max(), 1e-300)
            col.compare(f"fd_derivs[{name}]", ins, D1, X, tol=(T + n * U * np.abs(D1)) / s,
                        scale=s)
    if skipped:
        why = (f"{len(skipped)} of {len(pts)} samples not compared: M is "
               f"numerically singular there (kappa up to {max(skipped):.3g}, "
               f"n u kappa > {KAPPA_MAX:g}: the rounding bounds are first order "
               "only, and qdd has no correct digits to difference)")
        if len(skipped) == len(pts):
            # nothing was compared: neither a pass nor a failure (README: skip)
            return CheckResult.skip(col.res.name, why)
        col.res.detail += "; " + why
    elif not pts:
        return CheckResult.skip(col.res.name, "no samples")
    return col.res


def checks(cm: CModel, robot: Robot, pts) -> list[CheckResult]:
    if not cm.has("fd"):
        res = CheckResult("forward dynamics", np.inf, 0.0, "fd missing from the descriptor")
        res.add(Mismatch(res.name, "fd", {}, "present", "absent", np.inf, 0.0))
        return [res]
    return [check_residual(cm, robot, pts), check_reference(cm, robot, pts),
            check_central_differences(cm, robot, pts)]
