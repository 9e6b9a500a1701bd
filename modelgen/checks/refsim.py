"""Independent numpy/scipy reference of the C runtimes, written from docs/runtime.md.

Sample by sample, exactly the algorithms of the contract:

* `ModifiedTip`   modified-tip inverse of the full model (or, with `modal=`, of the modal
                  model with modes frozen at theta*), ROS2 (Rosenbrock-W) integrator;
                  robots with more joints than outputs by the minimum-norm joint
                  accelerations about the posture term of docs/runtime.md
* `RigidInverse`  equivalent rigid inverse (closed-form IK, no integration; redundant
                  robots: the solution nearest the previous sample and J_r^+)
* `PDLoop`        decoupled PD joint loop with ZOH around the full plant, ROS34PW2
                  (Rosenbrock-W, order 3) sub-steps; the former RK4 on request
* `simulate`      feedforward -> PD -> plant per tick; `metrics` error norms

The model matrices (M, C, h, J, dJ/dt, p, K and the rigid equivalents) come from the
CasADi functions of `functions(robot)`, the same expressions the generated C
holds; everything algorithmic (the right-hand side, W, the ROS2 stages, the PD loop, the
plant integrator) is written here in numpy and shares no code with runtime_c/.
The ROS2 stages solve the full 2n x 2n system (I - gamma h W) k = r by LU; the contract's
n x n reduction is the same algebra (tests/test_refsim.py checks the two agree).
"""
from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve, lu_factor, lu_solve

from modelgen.planar.bodies import damping, stiffness
from modelgen.planar import kinematics
from modelgen.planar.kinematics import Unreachable, has_closed_form
from modelgen.description.outputs import OUTPUTS
from modelgen.description.spec import Robot
from modelgen.planar.functions import functions
from modelgen.checks.metrics import metrics  # noqa: F401  (re-exported)

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


class RuntimeFailure(RuntimeError):
    """A step failed; `code` is the mg_status name (MG_E_SINGULAR, MG_E_DIVERGED, ...)."""

    def __init__(self, code: str, msg: str):
        self.code = code
        super().__init__(f"{code}: {msg}")


# ------------------------------------------------------------------ model access

class _Model:
    """numpy views of the generated CasADi functions of one robot (cached per robot)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        f = {g.slot: g.fn for g in functions(robot)}
        self.f = f
        self.N, self.n, self.m = robot.n_joints, robot.n_q, robot.n_out
        self.K = stiffness(robot)
        self.D_plant = damping(robot)
        q, v = ca.SX.sym("q", self.n), ca.SX.sym("v", self.n)
        # one call for everything a step needs at one state (same expressions, inlined)
        self._full = ca.Function("ev", [q, v], [f["mass"](q), f["coriolis"](q, v),
                                                f["bias"](q, v), f["jac"](q),
                                                f["jdot"](q, v), f["fk"](q)], {"cse": True})
        self._dyn = ca.Function("dyn", [q, v], [f["mass"](q), f["bias"](q, v)], {"cse": True})
        th, thd = ca.SX.sym("th", self.N), ca.SX.sym("thd", self.N)
        self._rigid = ca.Function("rig", [th, thd], [
            f["rigid_fk"](th), f["rigid_jac"](th), f["rigid_jdot_qd"](th, thd),
            f["rigid_mass"](th), f["rigid_coriolis"](th, thd)], {"cse": True})

    def full(self, q, v):
        M, C, h, J, Jd, p = self._full(q, v)
        return (np.array(M), np.array(C), np.array(h).ravel(), np.array(J), np.array(Jd),
                np.array(p).ravel())

    def dyn(self, q, v):
        M, h = self._dyn(q, v)
        return np.array(M), np.array(h).ravel()

    def fk(self, q):
        return np.array(self.f["fk"](q)).ravel()

    def rigid(self, th, thd):
        p, J, Jdqd, M, C = self._rigid(th, thd)
        return (np.array(p).ravel(), np.array(J), np.array(Jdqd).ravel(), np.array(M),
                np.array(C))

    def ik(self, p, branch):
        if "rigid_ik" not in self.f:
            raise RuntimeFailure("MG_E_ARG", f"{self.robot.name}: no closed-form IK")
        th, ok = self.f["rigid_ik"](p, branch)
        if float(ok) != 1:
            raise Unreachable(f"{self.robot.name}: IK target {np.asarray(p).tolist()} is "
                              f"outside the workspace (MG_E_UNREACHABLE)")
        return np.array(th).ravel()

    def omega_max(self, q0) -> float:
        """Largest natural frequency of M(q0)^-1 K (free joints), rad/s."""
        M, _ = self.dyn(q0, np.zeros(self.n))
        lambda_ = np.linalg.eigvals(np.linalg.solve(M, self.K))
        return float(np.sqrt(max(0.0, np.max(lambda_.real))))

    def rate_bound(self, q0) -> float:
        """omega_max + delta_max, delta_max the largest eigenvalue of M(q0)^-1 D: a bound
        on the plant's spectral radius (|s| <= a + sqrt(b) for s^2 + a s + b = 0)."""
        M, _ = self.dyn(q0, np.zeros(self.n))
        dl = np.linalg.eigvals(np.linalg.solve(M, self.D_plant))
        return self.omega_max(q0) + float(max(0.0, np.max(dl.real)))


@lru_cache(maxsize=8)
def model(robot: Robot) -> _Model:
    return _Model(robot)


def rest(robot: Robot, theta0) -> np.ndarray:
    """The state q a run starts in at rest: [theta0; q_e] with q_e the static equilibrium
    under gravity (modelgen.planar.equilibrium, the Python solve; docs/theory.md 1.9),
    q_e = 0 without gravity."""
    th0 = np.asarray(theta0, float).ravel()
    if robot.gravity is None or robot.n_elastic == 0:
        return np.concatenate([th0, np.zeros(robot.n_q - th0.size)])
    from modelgen.planar.equilibrium import equilibrium
    return equilibrium(robot, th0).q


def gravity_torque(md: "_Model", th) -> np.ndarray:
    """The rigid robot's gravity torque: the joint rows of h((theta, 0), 0)."""
    q = np.concatenate([th, np.zeros(md.n - md.N)])
    return md.dyn(q, np.zeros(md.n))[1][:md.N]


def _chol(M):
    try:
        return cho_factor(M)
    except LinAlgError:
        raise RuntimeFailure("MG_E_SINGULAR", "M is not positive definite") from None


def _vec(x, n, what):
    x = np.asarray(x, dtype=float).ravel()
    if x.size != n:
        raise RuntimeFailure("MG_E_ARG", f"{what} must have {n} entries, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise RuntimeFailure("MG_E_NONFINITE", f"{what} is not finite: {x.tolist()}")
    return x


# ------------------------------------------------------------------ modified tip

class ModifiedTip:
    """Modified-tip inverse of the full model, integrated by ROS2 (docs/runtime.md).

    step(p_d, pd_d, pdd_d) -> (tau_ff, theta_d, thetad_d, p_ff) for the sample t_k; the
    first call only initialises. Attributes q, v hold the state at the last t_k.

    modal = dict(theta_star=..., d=..., zeta=..., joint_damping=...): the modal model instead
    (docs/runtime.md, docs/theory.md section 3.5): joints-free modes of M(theta*, 0) by scipy.linalg.eigh,
    M = diag(M_rr(eta_r), I), B = [I; Phi^T], K = diag(0, Omega^2), D = diag(joint_damping I,
    2 zeta Omega or d Omega^2), J_mu = [J_r, J_r Phi + mu J_e Q_e] at (eta_r, 0), the tip
    of the full model at (eta_r + Phi eta_e, Q_e eta_e); D_ff is then ignored.
    More joints than outputs: the joint accelerations T qdd (T = [I 0], modal [I Phi])
    nearest z = -kd T v - kp (T q - theta0) among those that give the output's, found
    from the KKT system of that least-squares problem; null_gains = (kp, kd), default
    ((lambda_/10)^2, 2 lambda_/10).
    """

    def __init__(self, robot: Robot, mu: float, lambda_: float, D_ff, theta0, Ts: float,
                 modal: dict | None = None, null_gains=None):
        self.md = md = model(robot)
        N, n = md.N, md.n
        if md.m > N:
            raise RuntimeFailure("MG_E_ARG", f"the inverse needs n_out <= N joints "
                                 f"({md.m} > {N})")
        if not (0 < mu <= 1) or not (lambda_ > 0) or not (Ts > 0):
            raise RuntimeFailure("MG_E_ARG", f"need 0 < mu <= 1, lambda_ > 0, Ts > 0 "
                                 f"(mu={mu}, lambda_={lambda_}, Ts={Ts})")
        self.mu, self.lambda_, self.Ts = float(mu), float(lambda_), float(Ts)
        self.S = np.concatenate([np.ones(N), np.full(n - N, mu)])     # diag of S_mu
        self.B = np.vstack([np.eye(N), np.zeros((n - N, N))])
        self.K = md.K
        self.T = np.hstack([np.eye(N), np.zeros((N, n - N))])        # q -> theta
        self.modal = modal is not None
        if self.modal:
            self._modes(robot, modal)
        else:
            D_ff = np.asarray(D_ff, dtype=float)
            if D_ff.shape != (n, n):
                raise RuntimeFailure("MG_E_ARG", f"D_ff must be {n} x {n}")
            self.D = D_ff
        self.red = md.m < N
        th0 = _vec(theta0, N, "theta0")
        self.th_ref = th0.copy()
        w = 0.1 * self.lambda_                       # docs/runtime.md: omega_n = lambda / 10
        self.kp, self.kd = (w * w, 2 * w) if null_gains is None else map(float, null_gains)
        # the full model starts at rest in its static equilibrium, the modal one at 0, or
        # under gravity at eta_0 = E^-1 q*(theta0), the same equilibrium (theory.md 3.5)
        if not modal:
            self.q = rest(robot, th0)
        elif robot.gravity is None:
            self.q = np.concatenate([th0, np.zeros(n - N)])
        else:
            qs = rest(robot, th0)
            ee = np.linalg.solve(self.Qe, qs[N:])
            self.q = np.r_[th0 - self.Phi @ ee, ee]
        self.v = np.zeros(n)
        self.k = 0
        self._cache = None       # (F, u, W, p) at the current state with y_{k}
        self.y_prev = None

    def _modes(self, robot, modal):
        import scipy.linalg as sla
        md, N, n = self.md, self.md.N, self.md.n
        ts = _vec(modal["theta_star"], N, "theta_star")
        M0, _ = md.dyn(rest(robot, ts), np.zeros(n))     # about theta*'s (sagged) rest
        w, V = sla.eigh(md.K, M0)
        V = V[:, N:]                              # the N rigid (zero) modes come first
        self.Phi, self.Qe, self.Om2 = V[:N], V[N:], w[N:]
        zeta, d = float(modal.get("zeta", 0.0)), float(modal.get("d", 0.0))
        dee = 2 * zeta * np.sqrt(self.Om2) if zeta > 0 else d * self.Om2
        self.D = np.diag(np.r_[np.full(N, float(modal.get("joint_damping", 0.0))), dee])
        self.K = np.diag(np.r_[np.zeros(N), self.Om2])
        self.B = np.vstack([np.eye(N), self.Phi.T])
        self.T = np.hstack([np.eye(N), self.Phi])
        th, thd = ca.SX.sym("th", N), ca.SX.sym("thd", N)
        f = md.f
        qf = ca.vertcat(th, ca.DM.zeros(n - N))
        vf = ca.vertcat(thd, ca.DM.zeros(n - N))
        self._modal_fn = ca.Function("modal", [th, thd], [
            f["rigid_mass"](th), f["rigid_coriolis"](th, thd), f["jac"](qf),
            f["jdot"](qf, vf)], {"cse": True})

    def _terms(self, q, v):
        """M, C, h, J_mu, Jdot_mu, p at (q, v) in the inverse's coordinates."""
        md, N, n = self.md, self.md.N, self.md.n
        if not self.modal:
            M, C, h, J, Jd, p = md.full(q, v)
            return M, C, h, J * self.S, Jd * self.S, p
        import scipy.linalg as sla
        Mr, Cr, J, Jd = (np.array(x) for x in self._modal_fn(q[:N], v[:N]))
        ne = n - N
        M = sla.block_diag(Mr, np.eye(ne))
        C = sla.block_diag(Cr, np.zeros((ne, ne)))
        mix = lambda A: np.hstack([A[:, :N], A[:, :N] @ self.Phi + self.mu * A[:, N:] @ self.Qe])
        qE = np.r_[q[:N] + self.Phi @ q[N:], self.Qe @ q[N:]]
        p = md.fk(qE)
        h = C @ v
        if self.md.robot.gravity is not None:     # g_m = E^T g(E eta)
            E = np.block([[np.eye(N), self.Phi], [np.zeros((ne, N)), self.Qe]])
            h = h + E.T @ md.dyn(qE, np.zeros(n))[1]
        return M, C, h, mix(J), mix(Jd), p

    # --- the right-hand side and W at one state
    def _eval(self, q, v, y, want_W=False):
        N, n = self.md.N, self.md.n
        M, C, h, Jmu, JdS, p = self._terms(q, v)
        c = _chol(M)
        K, D, lambda_ = self.K, self.D, self.lambda_
        a0 = -cho_solve(c, h + D @ v + K @ q)
        G = cho_solve(c, self.B)                       # M^-1 B
        dmu = Jmu @ G
        if self.red:
            return self._eval_red(q, v, y, want_W, M, C, c, a0, G, dmu, Jmu, JdS, p)
        try:
            dlu = lu_factor(dmu, check_finite=True)
        except (LinAlgError, ValueError):
            raise RuntimeFailure("MG_E_SINGULAR", "d_mu is singular") from None
        if np.linalg.cond(dmu) > 1e14:
            raise RuntimeFailure("MG_E_SINGULAR", "d_mu is singular")
        u = lu_solve(dlu, y - JdS @ v - lambda_ * (Jmu @ v) - Jmu @ a0)
        qdd = a0 + G @ u
        F = np.concatenate([v, qdd])
        W = None
        if want_W:
            Gd = G @ lu_solve(dlu, np.eye(N))            # G d_mu^-1 (n x N)
            P = np.eye(n) - Gd @ Jmu
            MiK = cho_solve(c, K)
            MiCD = cho_solve(c, C + D)
            Wq = -P @ MiK
            Wv = -P @ MiCD - Gd @ (JdS + lambda_ * Jmu)
            W = np.block([[np.zeros((n, n)), np.eye(n)], [Wq, Wv]])
        return F, u, W, p, Jmu

    def _eval_red(self, q, v, y, want_W, M, C, c, a0, G, dmu, Jmu, JdS, p):
        """More joints than outputs (docs/runtime.md, "Redundant robots")."""
        N, n, m, T, lambda_ = self.md.N, self.md.n, self.md.m, self.T, self.lambda_
        Gt = T @ G                                     # joint accelerations per unit u
        try:
            ct = cho_factor(Gt)
        except LinAlgError:
            raise RuntimeFailure("MG_E_SINGULAR", "T M^-1 B is not positive definite") from None
        Jh = cho_solve(ct, dmu.T).T                    # d_mu G_theta^-1 (m x N)
        if not np.all(np.isfinite(Jh)) or np.linalg.cond(Jh @ Jh.T) > 1e14:
            raise RuntimeFailure("MG_E_SINGULAR", "d_mu has lost rank")
        r = y - JdS @ v - lambda_ * (Jmu @ v) - Jmu @ a0
        z = -self.kd * (T @ v) - self.kp * (T @ q - self.th_ref)
        a0t = T @ a0
        kkt = np.block([[np.eye(N), Jh.T], [Jh, np.zeros((m, m))]])
        acc = np.linalg.solve(kkt, np.r_[z, r + Jh @ a0t])[:N]   # nearest z, output's
        u = cho_solve(ct, acc - a0t)
        F = np.concatenate([v, a0 + G @ u])
        W = None
        if want_W:
            Jp = np.linalg.pinv(Jh)
            R = cho_solve(ct, Jp)
            Np = cho_solve(ct, np.eye(N) - Jp @ Jh)
            P = np.eye(n) - G @ (R @ Jmu + Np @ T)
            GNT = G @ Np @ T
            Wq = -P @ cho_solve(c, self.K) - self.kp * GNT
            Wv = -P @ cho_solve(c, C + self.D) - G @ R @ (JdS + lambda_ * Jmu) - self.kd * GNT
            W = np.block([[np.zeros((n, n)), np.eye(n)], [Wq, Wv]])
        return F, u, W, p, Jmu

    def rhs(self, q, v, y):
        """F(z, y) and W(z) (for tests)."""
        F, u, W, _, _ = self._eval(q, v, np.asarray(y, float), want_W=True)
        return F, u, W

    def modified_velocity(self):
        """J_mu(q) v at the current state (tracks pd_d: d/dt e = -lambda_ e)."""
        return self.pd_mu.copy()

    def joints(self):
        """(theta, thetad) at the current state: T q, T v (q[:N], v[:N] of the full model)."""
        N = self.md.N
        if self.modal:
            return self.T @ self.q, self.T @ self.v
        return self.q[:N].copy(), self.v[:N].copy()

    def step(self, p_d, pd_d, pdd_d):
        m = self.md.m
        p_d, pd_d, pdd_d = (_vec(p_d, m, "p_d"), _vec(pd_d, m, "pd_d"),
                            _vec(pdd_d, m, "pdd_d"))
        y = pdd_d + self.lambda_ * pd_d
        n, h = self.md.n, self.Ts
        if self.k == 0:
            F, u, W, p, Jmu = self._eval(self.q, self.v, y, want_W=True)
        else:
            F1, _, W, _, _ = self._cache            # F(z_n, y_{k-1}) and W(z_n)
            z = np.concatenate([self.q, self.v])
            lu = lu_factor(np.eye(2 * n) - GAMMA * h * W)
            k1 = lu_solve(lu, F1)
            z1 = z + h * k1
            F2, _, _, _, _ = self._eval(z1[:n], z1[n:], y)
            k2 = lu_solve(lu, F2 - 2 * k1)
            znew = z + 1.5 * h * k1 + 0.5 * h * k2
            if not np.all(np.isfinite(znew)):
                raise RuntimeFailure("MG_E_DIVERGED", f"state not finite at k = {self.k}")
            F, u, W, p, Jmu = self._eval(znew[:n], znew[n:], y, want_W=True)
            self.q, self.v = znew[:n], znew[n:]
        self._cache = (F, u, W, p, None)
        self.pd_mu = Jmu @ self.v          # modified tip velocity J_mu v at t_k
        self.y_prev = y
        self.k += 1
        th, thd = self.joints()
        return u.copy(), th, thd, p.copy()


# ------------------------------------------------------------------ rigid inverse

class RigidInverse:
    """Equivalent rigid inverse: closed-form IK, J_r^-1, M_rr, C_rr (no state).

    More joints than outputs (docs/runtime.md, "Redundant robots"): theta_d is the
    solution nearest the previous sample's, by the iteration
    theta <- theta + g + J^+ (e - J g), g = theta_prev - theta (J^+ = numpy's pinv), at
    most 30 times until the step is below 1e-13 max(1, |theta|); thetad_d = J^+ pd_d,
    thetadd_d = J^+ (pdd_d - Jdot_r thetad_d) + (I - J^+ J) Jdot_r^T (J J^T)^-1 pd_d with
    Jdot_r from CasADi's jtimes of J_r (not the generated jdot the C uses).
    """

    def __init__(self, robot: Robot, theta0):
        self.md = md = model(robot)
        if md.m > md.N:
            raise RuntimeFailure("MG_E_ARG", "the inverse needs n_out <= N")
        self.red = md.m < md.N
        if not self.red and not has_closed_form(robot):
            raise RuntimeFailure("MG_E_ARG", f"{robot.name}: no closed-form IK")
        th0 = _vec(theta0, md.N, "theta0")
        # elbow branch fixed at init: the sign of sin(theta_2) (2- and 3-joint chains)
        self.branch = (1.0 if np.sin(th0[1]) >= 0 else -1.0) if md.N >= 2 else 1.0
        self.th_prev = th0.copy()
        self.k = 0
        if self.red:
            self.angles = list(OUTPUTS[robot.output].angles)   # wrapped rows
            th, thd = ca.SX.sym("th", md.N), ca.SX.sym("thd", md.N)
            self._jdot = ca.Function("jrdot", [th, thd],
                                     [ca.jtimes(md.f["rigid_jac"](th), th, thd)])

    def _nearest(self, p_d):
        md = self.md
        th = self.th_prev.copy()

        def residual(th):
            e = p_d - md.rigid(th, np.zeros(md.N))[0]
            e[self.angles] = (e[self.angles] + np.pi) % (2 * np.pi) - np.pi
            return e
        for _ in range(30):
            e = residual(th)
            J = md.rigid(th, np.zeros(md.N))[1]
            g = self.th_prev - th
            step = g + np.linalg.pinv(J) @ (e - J @ g)
            th = th + step
            if not np.all(np.isfinite(th)):
                break
            if np.abs(step).max() <= 1e-13 * max(1.0, np.abs(th).max()):
                return th
        if np.all(np.isfinite(th)) and np.abs(residual(th)).max() <= 1e-10:
            return th
        raise Unreachable(f"{md.robot.name}: IK target {p_d.tolist()} not reached from the "
                          f"previous sample (MG_E_UNREACHABLE)")

    def step(self, p_d, pd_d, pdd_d):
        md = self.md
        m = md.m
        p_d, pd_d, pdd_d = (_vec(p_d, m, "p_d"), _vec(pd_d, m, "pd_d"),
                            _vec(pdd_d, m, "pdd_d"))
        if self.red:
            th = self._nearest(p_d)
            p_r, Jr, _, _, _ = md.rigid(th, np.zeros(md.N))
            A = Jr @ Jr.T
            if not np.linalg.cond(A, 1) * math.sqrt(np.finfo(float).eps) < 1:
                raise RuntimeFailure("MG_E_SINGULAR", "J_r J_r^T is singular")
            Jp = np.linalg.pinv(Jr)
            thd = Jp @ pd_d
            Jd = np.array(self._jdot(th, thd))
            thdd = Jp @ (pdd_d - Jd @ thd) + (np.eye(md.N) - Jp @ Jr) @ Jd.T @ np.linalg.solve(
                A, pd_d)
            _, _, _, Mrr, Crr = md.rigid(th, thd)
            tau = Mrr @ thdd + Crr @ thd
            if md.robot.gravity is not None:
                tau = tau + gravity_torque(md, th)
            self.k += 1
            self.th_prev = th
            return tau, th, thd, p_r
        th = md.ik(p_d, self.branch)
        th = th + 2 * np.pi * np.floor((self.th_prev - th) / (2 * np.pi) + 0.5)  # unwrap
        p_r, Jr, _, _, _ = md.rigid(th, np.zeros(md.N))
        try:
            lu = lu_factor(Jr)
        except (LinAlgError, ValueError):
            raise RuntimeFailure("MG_E_SINGULAR", "J_r is singular") from None
        if np.linalg.cond(Jr) > 1e14:
            raise RuntimeFailure("MG_E_SINGULAR", "J_r is singular")
        thd = lu_solve(lu, pd_d)
        _, _, Jrdthd, Mrr, Crr = md.rigid(th, thd)
        thdd = lu_solve(lu, pdd_d - Jrdthd)
        tau = Mrr @ thdd + Crr @ thd
        if md.robot.gravity is not None:       # the rigid inverse compensates gravity
            tau = tau + gravity_torque(md, th)
        self.k += 1
        self.th_prev = th
        return tau, th, thd, p_r


# ------------------------------------------------------------------ PD loop + plant

_M64 = (1 << 64) - 1


def encoder_normals(seed: int, n: int) -> np.ndarray:
    """The encoder-noise stream of runtime_c/mg_loop.c, rewritten from the published
    algorithms in plain Python integers: splitmix64 seeds xoshiro256**, Box-Muller makes
    pairs (cos first, then sin) from u1 = (top 53 bits + 1) 2^-53, u2 = top 53 bits 2^-53."""
    x = int(seed) & _M64
    st = []
    for _ in range(4):
        x = (x + 0x9E3779B97F4A7C15) & _M64
        z = x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
        st.append(z ^ (z >> 31))

    def rotl(v, k):
        return ((v << k) | (v >> (64 - k))) & _M64

    def nxt():
        s0, s1, s2, s3 = st
        r = (rotl((s1 * 5) & _M64, 7) * 9) & _M64
        t = (s1 << 17) & _M64
        s2 ^= s0; s3 ^= s1; s1 ^= s2; s0 ^= s3
        s2 ^= t; s3 = rotl(s3, 45)
        st[:] = [s0, s1, s2, s3]
        return r

    out = np.empty(max(int(n), 0))
    for i in range(0, out.size, 2):
        u1 = ((nxt() >> 11) + 1) * 2.0 ** -53
        u2 = (nxt() >> 11) * 2.0 ** -53
        r, a = math.sqrt(-2.0 * math.log(u1)), 2 * math.pi * u2
        out[i] = r * math.cos(a)
        if i + 1 < out.size:
            out[i + 1] = r * math.sin(a)
    return out


class PDLoop:
    """Decoupled PD with ZOH around the full plant (description damping), ROS34PW2.

    step(tau_ff, theta_d, thetad_d) -> (tau_applied, p_tip, theta, qe): tau_k from the
    measurement at t_k, then the plant is integrated to t_{k+1}. The returned p_tip,
    theta, qe are of the plant state at t_k (the one measured for tau_k), so that they
    pair with the desired sample p_d(t_k); `state` holds the state at t_{k+1}.

    The plant integrator (docs/runtime.md) is ROS34PW2, a Rosenbrock-W method of order 3,
    with W = [[0, I], [-M^-1 K, -M^-1 D]] at each sub-step's start, the stages solved as
    2n x 2n systems by LU; n_sub from the slow modes of scipy's eigh(K, M(q0)).
    integrator="rk4" is the former classical RK4 (n_sub from the spectral-radius bound);
    n_sub fixes the sub-steps of either (the fine-step references of the tests).

    noise: a given K x N sequence of encoder angle errors [rad] (row k added to the
    angles measured at tick k, before quantisation); then, as with quantum > 0, the
    measured rate is the backward difference of the measured angles (0 at the first
    tick). encoder_normals(seed, K * N) times sigma, reshaped K x N, is the sequence the
    C loop adds with noise = sigma and that seed.

    The plant effects of the description (docs/runtime.md, "Friction, drive lag and
    delay"), written here from that text: each body's `friction` subtracts
    tau_f(w) = b w + (c + (s - c) exp(-(w/v_s)^2)) tanh(w/v) from its joint's torque (w
    the joint rate); [actuator] bandwidth adds the applied torques tau_a as N more
    states, tau_a' = bandwidth (u - tau_a), and [actuator] delay = 1 makes u the command
    of the previous tick. The drives start holding the rest state's joint torques
    h(q0, 0). W is the contract's: the friction slopes at the sub-step's start (clamped
    at 0) added to D, the lag's own block -bandwidth I and no tau_a -> v coupling; the
    stages are solved as full (2n + N) x (2n + N) systems.
    """

    # ROS34PW2 (Rang & Angermann 2005): stage i solves (I - g h W) k_i =
    # F(z + h sum_j A_ij k_j) + h W sum_j G_ij k_j, then z+ = z + h sum_i b_i k_i
    ROS_G = 4.3586652150845900e-01
    ROS_A = np.array([[0, 0, 0, 0], [8.7173304301691801e-01, 0, 0, 0],
                      [8.4457060015369423e-01, -1.1299064236484185e-01, 0, 0], [0, 0, 1, 0]])
    ROS_GIJ = np.array([[0, 0, 0, 0], [-8.7173304301691801e-01, 0, 0, 0],
                        [-9.0338057013044082e-01, 5.4180672388095326e-02, 0, 0],
                        [2.4212380706095346e-01, -1.2232505839045147e+00,
                         5.4526025533510214e-01, 0]])
    ROS_B = np.array([2.4212380706095346e-01, -1.2232505839045147e+00,
                      1.5452602553351020e+00, 4.3586652150845900e-01])
    Y_SLOW = 0.5          # h omega_slow <= 0.5 on the slow modes ...
    RING = 10.0           # ... those that ring for more than 10 periods
    MAX_SUB = 1_000_000

    def __init__(self, robot: Robot, Kp, Kd, Ts: float, theta0, tau_max: float = 0.0,
                 quantum: float = 0.0, D=None, integrator: str = "ros34pw2",
                 n_sub: int | None = None, noise=None):
        self.md = md = model(robot)
        N, n = md.N, md.n
        self.Kp = self._gain(Kp, N, "Kp")
        self.Kd = self._gain(Kd, N, "Kd")
        if not Ts > 0 or tau_max < 0 or quantum < 0:
            raise RuntimeFailure("MG_E_ARG", "need Ts > 0, tau_max >= 0, quantum >= 0")
        self.Ts, self.tau_max, self.quantum = float(Ts), float(tau_max), float(quantum)
        self.D = md.D_plant if D is None else np.asarray(D, float)
        self.q = rest(robot, _vec(theta0, N, "theta0"))
        self.v = np.zeros(n)
        self.B = np.vstack([np.eye(N), np.zeros((n - N, N))])
        self.omega_slow = self.slow_speed(self.q)
        ns = math.ceil(self.Ts * self.omega_slow / self.Y_SLOW)
        self.n_sub_ros = max(1, ns) if ns <= self.MAX_SUB else None
        ns = math.ceil(self.Ts * md.rate_bound(self.q) / 0.5)
        self.n_sub_rk4 = max(1, ns) if ns <= self.MAX_SUB else None
        if integrator not in ("ros34pw2", "rk4"):
            raise ValueError(f"integrator must be 'ros34pw2' or 'rk4', got {integrator!r}")
        if n_sub is not None and not (1 <= int(n_sub) <= self.MAX_SUB):
            raise ValueError(f"n_sub must be in 1..{self.MAX_SUB}, got {n_sub}")
        rule = self.n_sub_ros if integrator == "ros34pw2" else self.n_sub_rk4
        if self.n_sub_ros is None or (n_sub is None and rule is None):
            raise RuntimeFailure("MG_E_ARG", f"{integrator}: more than {self.MAX_SUB} "
                                 f"sub-steps per period")
        self.integrator = integrator
        self.n_sub = int(n_sub) if n_sub is not None else rule
        self.th_m_prev = None
        self.k = 0
        self.noise = None if noise is None else np.asarray(noise, float).reshape(-1, N)
        # the plant effects, from the description
        self.friction = [b.friction for b in robot.bodies]
        self.has_friction = any(f is not None for f in self.friction)
        act = robot.actuator
        self.bandwidth = float(act.bandwidth) if act else 0.0
        self.delay = int(act.delay) if act else 0
        hold = self.md.dyn(self.q, np.zeros(n))[1][:N]     # the joint torques at rest
        self.ta = hold.copy()                                # the lag's states
        self.u_prev = hold.copy()                            # the delay's buffer
        if self.bandwidth > 0:   # the lag's response resolved: h bandwidth <= Y_SLOW
            ns = math.ceil(self.Ts * max(self.omega_slow, self.bandwidth) / self.Y_SLOW)
            self.n_sub_ros = max(1, ns)
            ns = math.ceil(self.Ts * max(md.rate_bound(self.q), self.bandwidth) / 0.5)
            self.n_sub_rk4 = max(1, ns) if ns <= self.MAX_SUB else None
            if n_sub is None:
                self.n_sub = self.n_sub_ros if integrator == "ros34pw2" else self.n_sub_rk4

    def friction_torque(self, w):
        """tau_f of every joint at the joint rates w, and its slopes d tau_f / dw."""
        tf, sl = np.zeros(self.md.N), np.zeros(self.md.N)
        for j, f in enumerate(self.friction):
            if f is None:
                continue
            s = f.coulomb if f.stribeck is None else f.stribeck
            e = np.exp(-(w[j] / f.stribeck_velocity) ** 2)
            lev = f.coulomb + (s - f.coulomb) * e
            th = np.tanh(w[j] / f.velocity)
            tf[j] = f.viscous * w[j] + lev * th
            sl[j] = (f.viscous + lev * (1 - th * th) / f.velocity
                     - 2 * (s - f.coulomb) * e * w[j] / f.stribeck_velocity ** 2 * th)
        return tf, sl

    def slow_speed(self, q0) -> float:
        """omega_slow: the largest |s| over the slow modes at q0 (joints free). Modes:
        omega_i^2, phi_i from scipy's eigh(K, M(q0)) (phi^T M phi = I), modal damping
        delta_i = phi_i^T D phi_i, s the slowest root of s^2 + delta_i s + omega_i^2
        (|s| = omega_i when underdamped); slow: the lowest elastic mode, and every mode
        with |Re s| Ts RING < 1 (it rings for more than RING periods)."""
        import scipy.linalg as sla
        M, _ = self.md.dyn(q0, np.zeros(self.md.n))
        w2, Phi = sla.eigh(self.md.K, M)
        delta = np.einsum("ji,jk,ki->i", Phi, self.D, Phi)
        top, speed = max(float(w2.max()), 0.0), 0.0
        elastic = w2 > 1e-12 * top             # the others are rigid modes (omega = 0)
        low = w2[elastic].min() if elastic.any() else None
        for lambda_, dl in zip(w2[elastic], np.maximum(delta[elastic], 0.0)):
            om = math.sqrt(lambda_)
            if dl <= 2 * om:
                sig, sp = dl / 2, om
            else:                              # overdamped: the slow real root
                sig = lambda_ / (dl / 2 + math.sqrt(dl * dl / 4 - lambda_))
                sp = sig
            if lambda_ == low or sig * self.Ts * self.RING < 1:
                speed = max(speed, sp)
        return speed

    @staticmethod
    def _gain(G, N, what):
        G = np.asarray(G, dtype=float)
        if G.ndim == 0:
            G = np.full(N, float(G))
        if G.ndim == 1:
            G = np.diag(G)
        if G.shape != (N, N):
            raise RuntimeFailure("MG_E_ARG", f"{what} must be {N} x {N} or diagonal")
        return G

    def _acc(self, q, v, tau):
        M, h = self.md.dyn(q, v)
        if self.has_friction:
            tau = tau - self.friction_torque(v[:self.md.N])[0]
        return cho_solve(_chol(M), self.B @ tau - h - self.D @ v - self.md.K @ q)

    def _rhs(self, z, u):
        """dz/dt of the plant state z = [q; v] (+ tau_a with a lag) under the input u."""
        n = self.md.n
        if self.bandwidth > 0:
            ta = z[2 * n:]
            return np.concatenate([z[n:2 * n], self._acc(z[:n], z[n:2 * n], ta),
                                   self.bandwidth * (u - ta)])
        return np.concatenate([z[n:], self._acc(z[:n], z[n:], u)])

    def _ros_step_fx(self, z, u, hs):
        """One ROS34PW2 step of the plant with its effects: (2n + N) x (2n + N) stages."""
        n, N, K = self.md.n, self.md.N, self.md.K
        M, _ = self.md.dyn(z[:n], z[n:2 * n])
        c = _chol(M)
        D = self.D.copy()
        if self.has_friction:
            D[:N, :N] += np.diag(np.maximum(self.friction_torque(z[n:n + N])[1], 0.0))
        nz = z.size
        W = np.zeros((nz, nz))
        W[:n, n:2 * n] = np.eye(n)
        W[n:2 * n, :n] = -cho_solve(c, K)
        W[n:2 * n, n:2 * n] = -cho_solve(c, D)
        if nz > 2 * n:
            W[2 * n:, 2 * n:] = -self.bandwidth * np.eye(N)
        lu = lu_factor(np.eye(nz) - self.ROS_G * hs * W)
        k = np.zeros((4, nz))
        for i in range(4):
            zi = z + hs * (self.ROS_A[i] @ k)
            k[i] = lu_solve(lu, self._rhs(zi, u) + hs * (W @ (self.ROS_GIJ[i] @ k)))
        return z + hs * (self.ROS_B @ k)

    @property
    def effects(self) -> bool:
        return self.has_friction or self.bandwidth > 0 or self.delay > 0

    def _ros_step(self, q, v, tau, hs):
        """One ROS34PW2 step: the full 2n x 2n stage systems, W at (q, v)."""
        n, K = self.md.n, self.md.K
        M, _ = self.md.dyn(q, v)
        c = _chol(M)
        W = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-cho_solve(c, K), -cho_solve(c, self.D)]])
        lu = lu_factor(np.eye(2 * n) - self.ROS_G * hs * W)
        z = np.concatenate([q, v])
        k = np.zeros((4, 2 * n))
        for i in range(4):
            zi = z + hs * (self.ROS_A[i] @ k)
            Fi = np.concatenate([zi[n:], self._acc(zi[:n], zi[n:], tau)])
            k[i] = lu_solve(lu, Fi + hs * (W @ (self.ROS_GIJ[i] @ k)))
        z = z + hs * (self.ROS_B @ k)
        return z[:n], z[n:]

    def step(self, tau_ff, theta_d, thetad_d):
        N = self.md.N
        tau_ff = _vec(tau_ff, N, "tau_ff")
        theta_d = _vec(theta_d, N, "theta_d")
        thetad_d = _vec(thetad_d, N, "thetad_d")
        th = self.q[:N]
        if self.noise is not None:
            if self.k >= self.noise.shape[0]:
                raise RuntimeFailure("MG_E_ARG", f"noise sequence has {self.noise.shape[0]} "
                                     f"rows, tick {self.k} needs one more")
            th_n = th + self.noise[self.k]
            th_m = np.round(th_n / self.quantum) * self.quantum if self.quantum > 0 else th_n
            thd_m = (np.zeros(N) if self.th_m_prev is None
                     else (th_m - self.th_m_prev) / self.Ts)
            self.th_m_prev = th_m
        elif self.quantum > 0:
            th_m = np.round(th / self.quantum) * self.quantum
            thd_m = (np.zeros(N) if self.th_m_prev is None
                     else (th_m - self.th_m_prev) / self.Ts)
            self.th_m_prev = th_m
        else:
            th_m, thd_m = th.copy(), self.v[:N].copy()
        tau = tau_ff + self.Kp @ (theta_d - th_m) + self.Kd @ (thetad_d - thd_m)
        if self.tau_max > 0:
            tau = np.clip(tau, -self.tau_max, self.tau_max)
        p_tip = self.md.fk(self.q)
        rec = (tau.copy(), p_tip, self.q[:N].copy(), self.q[N:].copy())
        # n_sub equal sub-steps, tau held (ZOH)
        q, v = self.q, self.v
        hs = self.Ts / self.n_sub
        if self.effects:
            u = self.u_prev if self.delay else tau
            z = np.concatenate([q, v] + ([self.ta] if self.bandwidth > 0 else []))
            for _ in range(self.n_sub):
                if self.integrator == "ros34pw2":
                    z = self._ros_step_fx(z, u, hs)
                    continue
                k1 = self._rhs(z, u)
                k2 = self._rhs(z + hs / 2 * k1, u)
                k3 = self._rhs(z + hs / 2 * k2, u)
                k4 = self._rhs(z + hs * k3, u)
                z = z + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(z)):
                raise RuntimeFailure("MG_E_DIVERGED", f"plant state not finite at k = {self.k}")
            n = self.md.n
            self.q, self.v = z[:n], z[n:2 * n]
            if self.bandwidth > 0:
                self.ta = z[2 * n:]
            self.u_prev = tau.copy()
            self.k += 1
            return rec
        for _ in range(self.n_sub):
            if self.integrator == "ros34pw2":
                q, v = self._ros_step(q, v, tau, hs)
                continue
            a1 = self._acc(q, v, tau)      # classical RK4
            q2, v2 = q + hs / 2 * v, v + hs / 2 * a1
            a2 = self._acc(q2, v2, tau)
            q3, v3 = q + hs / 2 * v2, v + hs / 2 * a2
            a3 = self._acc(q3, v3, tau)
            q4, v4 = q + hs * v3, v + hs * a3
            a4 = self._acc(q4, v4, tau)
            q = q + hs / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + hs / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise RuntimeFailure("MG_E_DIVERGED", f"plant state not finite at k = {self.k}")
        self.q, self.v = q, v
        self.k += 1
        return rec

    @property
    def state(self):
        return self.q.copy(), self.v.copy()


# ------------------------------------------------------------------ simulate + metrics

THESIS_GAINS = {"thesis-3dof": (np.array([125.0, 75.0, 60.0]), np.array([100.0, 50.0, 25.0])),
                "single-link": (np.array([15.0]), np.array([25.0]))}


def simulate(robot: Robot, traj, ff: str = "modified-tip", mu: float = 0.75,
             lambda_: float = 30.0, d: float = 0.03, zeta: float = 0.0,
             joint_damping: float = 0.01, Kp=None, Kd=None, theta0=None,
             branch: float | None = None, tau_max: float = 0.0, quantum: float = 0.0,
             closed_loop: bool = True, model_kind: str = "full", theta_star=None,
             noise=None) -> dict:
    """Run feedforward -> PD -> plant over every sample of `traj` (t, p_d, pd_d, pdd_d).
    noise: the encoder angle errors, K x N (PDLoop).

    theta0 defaults to the rigid IK of p_d(0) on `branch` (default: traj.branch, else +1;
    kinematics.ik for chains without a closed form). model_kind "modal" (modified tip):
    modes frozen at theta_star (default theta0), damping (d or zeta, joint_damping).
    Returns time series (rows = samples t_k): t, p_d, p_ff, tau_ff, theta_d, thetad_d
    (and pd_mu = J_mu v of the modified-tip model), and if closed_loop tau, p, theta, qe
    (the plant at t_k, measured for tau_k) and n_sub.
    """
    t, p_d, pd_d, pdd_d = traj
    t = np.asarray(t, float)
    Ts = float(getattr(traj, "Ts", t[1] - t[0]))
    md = model(robot)
    if p_d.shape[1] != md.m:
        raise ValueError(f"trajectory has {p_d.shape[1]} output coordinates, robot "
                         f"{robot.name!r} has n_out = {md.m}")
    if branch is None:
        branch = getattr(traj, "branch", 1.0)
    if theta0 is None:
        theta0 = (md.ik(p_d[0], branch) if has_closed_form(robot)
                  else kinematics.ik(robot, p_d[0], branch=branch))
    theta0 = np.asarray(theta0, float)
    if ff == "modified-tip" and model_kind == "modal":
        ts = theta0 if theta_star is None else np.asarray(theta_star, float)
        inv = ModifiedTip(robot, mu, lambda_, None, theta0, Ts, modal=dict(
            theta_star=ts, d=0.0 if zeta else d, zeta=zeta, joint_damping=joint_damping))
    elif ff == "modified-tip":
        D_ff = damping(robot, d=0.0 if zeta else d, zeta=zeta, joint_damping=joint_damping)
        inv = ModifiedTip(robot, mu, lambda_, D_ff, theta0, Ts)
    elif ff == "rigid":
        inv = RigidInverse(robot, theta0)
    else:
        raise ValueError(f"ff must be 'modified-tip' or 'rigid', got {ff!r}")
    if Kp is None or Kd is None:
        Kp0, Kd0 = THESIS_GAINS.get(robot.name, (None, None))
        Kp = Kp0 if Kp is None else Kp
        Kd = Kd0 if Kd is None else Kd
    loop = (PDLoop(robot, Kp, Kd, Ts, theta0, tau_max, quantum, noise=noise)
            if closed_loop else None)
    K, N, n = t.size, md.N, md.n
    out = {"t": t, "p_d": np.asarray(p_d), "p_ff": np.empty((K, md.m)),
           "tau_ff": np.empty((K, N)), "theta_d": np.empty((K, N)),
           "thetad_d": np.empty((K, N))}
    if closed_loop:
        out.update(tau=np.empty((K, N)), p=np.empty((K, md.m)), theta=np.empty((K, N)),
                   qe=np.empty((K, n - N)), n_sub=loop.n_sub)
    if ff == "modified-tip":
        out["pd_mu"] = np.empty((K, md.m))
    for k in range(K):
        tau_ff, th_d, thd_d, p_ff = inv.step(p_d[k], pd_d[k], pdd_d[k])
        out["tau_ff"][k], out["theta_d"][k], out["thetad_d"][k], out["p_ff"][k] = \
            tau_ff, th_d, thd_d, p_ff
        if ff == "modified-tip":
            out["pd_mu"][k] = inv.pd_mu
        if closed_loop:
            tau, p, th, qe = loop.step(tau_ff, th_d, thd_d)
            out["tau"][k], out["p"][k], out["theta"][k], out["qe"][k] = tau, p, th, qe
    return out


# ------------------------------------------------------------------ thesis comparison

THESIS_L2_LINE = {   # x, y, phi; x 1e-2 m or rad (thesis Table 6.7; docs/theory.md section 9)
    "modified-tip FF": (0.49, 0.88, 0.96),
    "modified-tip simulation": (0.80, 1.04, 1.59),
    "modified-tip experiment": (0.88, 2.26, 3.32),
    "rigid FF experiment": (1.93, 6.75, 9.64),
}


# ------------------------------------------------------------------ SDRE inner-outer

def care0(A, B, delta=1e-6):
    """Stabilising P of P A + A^T P - P B B^T P = 0 (Q = 0) by scipy's ordered complex
    Schur form and Lyapunov solver: the reference for runtime_c/mg_sdre.c. Returns
    (P, rank); raises RuntimeFailure("MG_E_SINGULAR") for an unreachable unstable mode."""
    import scipy.linalg as sla
    T, Z, sdim = sla.schur(A, output="complex", sort=lambda x: x.real <= delta)
    r = A.shape[0] - sdim
    if r == 0:
        return np.zeros_like(A), 0
    Z2, T22 = Z[:, sdim:], T[sdim:, sdim:]
    F = Z2.conj().T @ B
    Y = sla.solve_continuous_lyapunov(T22, F @ F.conj().T)
    Y = 0.5 * (Y + Y.conj().T)
    w = np.linalg.eigvalsh(Y)
    if not w.min() > 1e-13 * max(w.max(), 1e-300):
        raise RuntimeFailure("MG_E_SINGULAR", "an unstable mode is not reachable (Y singular)")
    P = (Z2 @ np.linalg.solve(Y, Z2.conj().T)).real
    return 0.5 * (P + P.T), r


def clamped_inverse(d, s_min):
    U, s, Vt = np.linalg.svd(d)
    return (Vt.T / np.maximum(s, s_min)) @ U.T, int(np.sum(s < s_min))


class InnerOuter:
    """docs/theory.md section 4 per sample, in numpy/scipy (docs/runtime.md timing and ROS2 step):
    A, b, C, d at the state; d's singular values raised to sigma_min; the SDRE solved once
    per sample at the new state (the previous P kept if it fails); c^ = C x + Bt^T P x;
    static inner inverse A~ xb = -Bt y, y^ = Bt^T P xb + y; u = d^-1 (y^ - c^);
    W = the closed loop A~ - Bt Bt^T P. Bt = b d^-1. `terms` can be overridden (modal)."""

    def __init__(self, robot: Robot, lambda_, D_ff, theta0, Ts, sigma_min=0.05, delta=1e-6):
        self.md = model(robot)
        md = self.md
        if md.m != md.N:   # as mg_io_init: docs/runtime.md, "Redundant robots"
            raise RuntimeFailure("MG_E_ARG", f"{robot.name}: the inner-outer inverse needs "
                                 f"as many outputs as joints ({md.m} != {md.N})")
        self.N, self.n, self.ne = md.N, md.n, md.n - md.N
        self.lambda_, self.Ts, self.smin, self.delta = lambda_, Ts, sigma_min, delta
        self.D = np.asarray(D_ff, float)
        self.K = md.K
        self.B = np.vstack([np.eye(self.N), np.zeros((self.ne, self.N))])
        self.z = np.r_[rest(robot, theta0), np.zeros(self.n)]
        self.P = np.zeros((self.n + self.ne,) * 2)
        self.k, self.yprev, self.failures = 0, None, 0
        self.grav = robot.gravity is not None
        if self.grav:     # g(q) = h(q, 0) and its exact Jacobian (CasADi), full model
            qs = ca.SX.sym("q", self.n)
            g = md.f["bias"](qs, ca.DM.zeros(self.n))
            self._g = ca.Function("g", [qs], [g, ca.jacobian(g, qs)])

    def terms(self, z):
        q, v = z[:self.n], z[self.n:]
        M, C, h, J, Jd, p = self.md.full(q, v)
        return M, C, J, Jd, p

    def gravity(self, q):
        """g(q) and dg/dq in the inverse's coordinates (overridden by a modal model)."""
        g, dg = self._g(q)
        return np.array(g).ravel(), np.array(dg)

    def _eval(self, z, y, new_P):
        n, N, ne = self.n, self.N, self.ne
        q, v = z[:n], z[n:]
        M, C, J, Jd, p = self.terms(z)
        Mi = np.linalg.inv(M)
        G = Mi @ self.B
        Kt, xe, tau0, Q, g = self.K, q[N:], np.zeros(N), np.zeros((ne, N)), 0.0
        if self.grav:
            # docs/theory.md 4.4: r = K q + g = B tau0 + Kt[:, e] xe with Kt = K + dg/dq,
            # and d xe/dt = v_e + Q v_theta with [B, Kt[:, e]] (., Q) = Kt[:, theta]
            g, dg = self.gravity(q)
            Kt = self.K + dg
            Z = np.hstack([self.B, Kt[:, N:]])
            sol = np.linalg.solve(Z, np.c_[self.K @ q + g, Kt[:, :N]])
            tau0, xe, Q = sol[:N, 0], sol[N:, 0], sol[N:, 1:]
        X3, X1 = Mi @ (C + self.D), Mi @ Kt
        A = np.zeros((n + ne, n + ne))
        A[:n, :n], A[:n, n:] = -X3, -X1[:, N:]
        A[n:, N:n] = np.eye(ne)
        A[n:, :N] = Q
        b = np.vstack([G, np.zeros((ne, N))])
        Cx = np.hstack([-J @ X3 + Jd + self.lambda_ * J, -J @ X1[:, N:]])
        dinv, clamped = clamped_inverse(J @ G, self.smin)
        Bt = b @ dinv
        At = A - Bt @ Cx
        P = self.P
        if new_P:
            try:
                P, _ = care0(At, Bt, self.delta)
            except RuntimeFailure:
                self.failures += 1
        x = np.r_[v, xe]
        chat = Cx @ x + Bt.T @ P @ x
        xb = np.linalg.solve(At, -Bt @ y)
        yhat = Bt.T @ P @ xb + y
        u = tau0 + dinv @ (yhat - chat)
        vdot = -Mi @ (C @ v + g + self.D @ v + self.K @ q) + G @ u
        Acl = At - Bt @ Bt.T @ P
        W = np.zeros((2 * n, 2 * n))
        W[:n, n:] = np.eye(n)
        W[n:, n:] = Acl[:n, :n]
        W[n:, N:n] = Acl[:n, n:]
        W[n:, :N] = Acl[:n, n:] @ Q
        return np.r_[v, vdot], u, W, P, p

    def step(self, p_d, pd_d, pdd_d):
        y = np.asarray(pdd_d, float) + self.lambda_ * np.asarray(pd_d, float)
        h, g = self.Ts, (1 + 1 / np.sqrt(2)) * self.Ts
        if self.k:
            F0, _, W, _, _ = self._eval(self.z, self.yprev, False)
            A = np.eye(2 * self.n) - g * W
            k1 = np.linalg.solve(A, F0)
            k2 = np.linalg.solve(A, self._eval(self.z + h * k1, y, False)[0] - 2 * k1)
            self.z = self.z + h * (1.5 * k1 + 0.5 * k2)
        _, u, _, self.P, p = self._eval(self.z, y, True)
        self.yprev, self.k = y, self.k + 1
        return u, self.z[:self.N].copy(), self.z[self.n:self.n + self.N].copy(), p


# ------------------------------------------------------------------ the registry's view


def make(method: str, robot: Robot, values: dict, theta0, Ts: float):
    """The independent reference of a feedforward method of the registry
    (modelgen.native.feedforward.METHODS), full model, built from the registry's resolved
    parameter values: an object with step(p_d, pd_d, pdd_d) -> (tau_ff, theta_d,
    thetad_d, p_ff), as the C row of the same name computes them."""
    cls = REFERENCES.get(method)
    if cls is None:
        raise ValueError(f"the {method} feedforward has no full-model reference")
    if cls is RigidInverse:
        return RigidInverse(robot, theta0)
    D = damping(robot, d=values["damping"], zeta=values["zeta"],
                joint_damping=values["joint_damping"])
    if cls is ModifiedTip:
        return ModifiedTip(robot, values["mu"], values["lambda"], D, theta0, Ts)
    if cls is InnerOuter:
        return InnerOuter(robot, values["lambda"], D, theta0, Ts, values["sigma_min"],
                          values["delta"])
    raise ValueError(f"no reference adapter for {cls.__name__}")


# the independent reference of each causal method of the registry (full model), by name:
# tests/test_registry_references.py compares each with its C row and fails for a causal
# method that has none
REFERENCES = {"modified-tip": ModifiedTip, "inner-outer": InnerOuter, "rigid": RigidInverse}
