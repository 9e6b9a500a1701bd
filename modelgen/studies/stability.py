"""Stability of the modified-tip inverse: Ã_μ, its eigenvalues, μ_max and stability maps.

docs/theory.md section 3.3 (thesis §5.3, §6.2.1). The inverse's state is x = (v, q_e) with v = q̇ (n
entries: θ̇ then q̇_e) and q_e (n_e entries), dimension n + n_e = N + 2 n_e; θ is not
in x, only the configuration dependence on it is kept. With S_μ = diag(1_N, μ 1_{n_e}),
J_μ = J S_μ, K_e = K[:, N:] (the q_e columns of K) and B = [I_N; 0]:

    A   = [[−M⁻¹(D + C), −M⁻¹K_e], [[0 I], 0]]          b   = [M⁻¹B; 0]
    C_μ = [−J_μ M⁻¹(D + C) + J̇ S_μ + λ J_μ, −J_μ M⁻¹K_e]   d_μ = J_μ M⁻¹B
    Ã_μ = A − b d_μ⁻¹ C_μ

D is the feedforward damping D_ff, C = C(q, v) the Christoffel Coriolis matrix and J̇ =
J̇(q, v) the time derivative of J as a matrix; at rest (v = 0, q_e = 0, the default) both
vanish. The output is y = d/dt(J_μ q̇) + λ J_μ q̇, so at rest the rows [J_μ, 0] are left
eigenvectors of Ã_μ with eigenvalue −λ: N (= number of outputs) eigenvalues sit exactly
at −λ and the other 2 n_e are the zero dynamics of the modified tip rate J_μ q̇. At μ = 0
those are the clamped-joint elastic modes (M_ee q̈_e + D_ee q̇_e + K_ee q_e = 0). Away
from rest the J̇ S_μ v term moves the N eigenvalues off −λ (Ã_μ is then a
frozen-coefficient matrix, not a linearisation).

A robot with more joints than outputs (m = n_out < N) is inverted with a null-space
posture term (docs/runtime.md, "Redundant robots"); its Ã_μ (`_atilde_redundant`) has
the state x = (v, q_e, ξ), ξ the N − m null-space coordinates of θ − θ_0: m eigenvalues
at −λ and 2 n_e + 2 (N − m) zero dynamics, the elastic modes coupled with the null-space
motion (critically damped at λ/10 on a rigid robot). μ_max is then the largest μ for
which all of those are stable.

With D_ff block-diagonal, the joint damping D_rr acts in the actuated coordinates and
the inverse cancels it: the spectrum of Ã_μ at rest depends on D_ee only; with D_ee = 0
the zero dynamics found for thesis-3dof are purely imaginary (marginal, "unstable" here).

Ã_μ does not depend on θ1: a base rotation rotates J's position rows, J_μ → T J_μ with T
orthogonal, and d_μ⁻¹ C_μ is unchanged.

Stability test ("Hurwitz"): every eigenvalue has Re < −δ with δ = `HURWITZ_C` · n · u ·
max(1, ρ) (s⁻¹), n the number of eigenvalues, u = 2.2e-16, ρ the spectral radius: the
eigenvalue solver's backward error n u ‖A‖ (‖A‖ ~ ρ) times 1000 for the eigenvalues'
condition numbers. A real part below −δ is decided by its sign; the marginal zero
dynamics of D_ee = 0 come out with |Re| ≈ 2.4 u ρ and stay unstable. (It was 1e-9 ρ,
which at ρ = 1.9e11 — a stiff arm, EI = 1e9 — asked for Re < −190 and called an arm
whose slowest eigenvalue is −30 unstable.) A matrix with non-finite entries or a d_μ whose condition number
exceeds `MAX_COND` (singular configuration, e.g. θ2 = 0) counts as unstable.

Everything numeric is batched with numpy: M and J come from the model's CasADi Functions
evaluated with `Function.map` over all configurations at once, and the eigenvalues of
all (configuration, μ) pairs of one scan or bisection step are computed in one
`numpy.linalg.eigvals` call.

Scans at rest (μ_max, maps) use the zero dynamics directly instead of all of Ã_μ: on
the invariant subspace J_μ v = 0 (the kernel of the left eigenvectors [J_μ, 0]) the
velocity is v = T v_e with T = [−μ J_θ⁻¹ J_e; I], and the elastic rows of the equations
of motion, where the torque does not enter, give

    M̃(μ) q̈_e + D̃(μ) q̇_e + K_ee q_e = 0,   M̃ = M_ee − μ M_eθ J_θ⁻¹ J_e,
                                             D̃ = D_ee − μ D_eθ J_θ⁻¹ J_e,

a 2 n_e × 2 n_e companion matrix whose eigenvalues are the 2 n_e zero dynamics of Ã_μ
(the other N are exactly −λ). The Hurwitz test is applied to those plus −λ, the same
test on the same spectrum; only the rounding differs. Where that decision is close
(largest real part within `GUARD` · max(1, ρ) of the margin), where d_μ counts as
singular, and where J_θ is ill-conditioned (cond > `REDUCE_COND`), the pair is decided
on the full Ã_μ, so the decisions are the full Ã_μ's unless an eigenvalue's rounding
error exceeds GUARD · ρ (tests/test_stability.py compares maps and μ_max with the full
path). Redundant robots and states away from rest always use the full Ã_μ.

With [gravity], "at rest" is the sagged equilibrium q* = (θ, q_e*(θ)) and x = (v, q̃_e)
with q̃_e the deviation from the equilibrium of the current θ (docs/theory.md 3.3 and
4.4): K_t = K + ∂g/∂q(q*) replaces K (Q = M⁻¹K_t,:e), q̃_e' = v_e + Qg v_θ with Qg =
K_t,ee⁻¹ K_t,eθ, M and J at q*; always decided on the full Ã_μ.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from modelgen.planar.kinematics import check_invertible, null_space_gains


def check_supported(r) -> None:
    """Refuse a robot the zero-dynamics analysis does not cover (the one check of
    `modelgen stability` and modelgen.api.stability). Every planar description is
    covered now: with [gravity] the analysis linearises about the sagged equilibrium
    (docs/theory.md section 3.3, "Gravity"), so nothing is refused here."""
    return None
from modelgen.description.spec import Robot

U = float(np.finfo(float).eps)   # 2.2e-16
HURWITZ_C = 1e3       # Hurwitz margin: HURWITZ_C n u max(1, spectral radius) (module doc)
MAX_COND = 1e12       # d_μ with a larger condition number counts as singular
_CHUNK = 20000        # (configuration, μ) pairs per batched eigenvalue call
REDUCE_COND = 1e6     # J_θ better conditioned than this: the reduced zero dynamics
GUARD = 1e-7          # reduced decisions this close (relative) to the margin: full Ã_μ


# ------------------------------------------------------------ model evaluation

@dataclass(frozen=True)
class _Model:
    fns: dict
    K: np.ndarray
    N: int
    n: int
    ne: int
    robot: object = None    # with [gravity]: the description (its rest is the sagged one)


@lru_cache(maxsize=16)
def _model(robot: Robot) -> _Model:
    from modelgen.planar.functions import functions
    N, n = robot.n_joints, robot.n_q
    check_invertible(robot)     # fewer joints moving the output than it has: no inverse
    from modelgen.planar.bodies import stiffness   # here: the symbolic layers load on use
    return _Model({g.slot: g.fn for g in functions(robot)}, stiffness(robot), N, n,
                  n - N, robot if robot.gravity is not None else None)


def _rest_gravity(mdl: _Model, thetas: np.ndarray):
    """With gravity: the sagged rest q* (B, n) of each θ (modelgen.planar.equilibrium)
    and the tangent stiffness K_t = K + ∂g/∂q there (B, n, n)."""
    from modelgen.planar.equilibrium import equilibrium, stiffness_at
    qs = np.array([equilibrium(mdl.robot, th).q for th in thetas])
    return qs, np.array([stiffness_at(mdl.robot, q) for q in qs])


def _eval_rest(mdl: _Model, thetas: np.ndarray):
    """M (B, n, n) and J (B, m, n) at rest for a batch of θ (B, N), and the tangent
    stiffness K_t (B, n, n; None without gravity): at q = (θ, 0), or with gravity at the
    sagged equilibrium q* = (θ, q_e*(θ))."""
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    B, n = thetas.shape[0], mdl.n
    Q = np.zeros((n, B))
    Q[:mdl.N] = thetas.T
    Kt = None
    if mdl.robot is not None:
        qs, Kt = _rest_gravity(mdl, thetas)
        Q = qs.T.copy()
    fm, fj = mdl.fns["mass"], mdl.fns["jac"]
    if B == 1:
        M = np.array(fm(Q))[None]
        J = np.array(fj(Q))[None]
    else:
        M = np.array(_mapped(fm, B)(Q)).reshape(n, B, n).transpose(1, 0, 2)
        J = np.array(_mapped(fj, B)(Q)).reshape(-1, B, n).transpose(1, 0, 2)
    return M, J, Kt


_MAPS: dict = {}


def _mapped(fn, B: int):
    """fn.map(B), made once per (function, B): building a map costs milliseconds."""
    key = (id(fn), B)
    if key not in _MAPS:
        if len(_MAPS) > 64:
            _MAPS.clear()
        _MAPS[key] = (fn, fn.map(B))     # fn kept alive with its id
    return _MAPS[key][1]


@dataclass
class _Frozen:
    """Per-configuration matrices that do not depend on μ (batch axis first)."""
    G: np.ndarray       # M⁻¹B                        (B, n, N)
    P: np.ndarray       # M⁻¹(D + C)                  (B, n, n)
    Q: np.ndarray       # M⁻¹K_e (gravity: M⁻¹K_t,:e)  (B, n, n_e)
    J: np.ndarray       # J                           (B, N, n)
    Jd: np.ndarray      # J̇ (matrix)                  (B, N, n)
    N: int
    ne: int
    red: "_Reduced | None" = None   # at rest, square: the zero dynamics' own matrices
    Qg: "np.ndarray | None" = None  # gravity: K_t,ee⁻¹ K_t,eθ (B, n_e, N)

    def take(self, idx):
        return _Frozen(self.G[idx], self.P[idx], self.Q[idx], self.J[idx], self.Jd[idx],
                       self.N, self.ne, None if self.red is None else self.red.take(idx),
                       None if self.Qg is None else self.Qg[idx])


@dataclass
class _Reduced:
    """M̃(μ) = Mee − μ MeT R, D̃(μ) = Dee − μ DeT R with R = J_θ⁻¹ J_e (module
    docstring), d_μ = d0 + μ d1; `good`: J_θ finite and conditioned below REDUCE_COND."""
    Mee: np.ndarray     # (B, n_e, n_e)
    MR: np.ndarray      # M_eθ R (B, n_e, n_e)
    DR: np.ndarray      # D_eθ R (B, n_e, n_e)
    d0: np.ndarray      # J_θ (M⁻¹B)_θ (B, N, N)
    d1: np.ndarray      # J_e (M⁻¹B)_e (B, N, N)
    good: np.ndarray    # (B,)
    Dee: np.ndarray     # (n_e, n_e)
    Kee: np.ndarray     # (n_e, n_e)
    eig: object = None  # batched eigenvalues (B x n x n -> values, status); None: numpy

    def take(self, idx):
        return _Reduced(self.Mee[idx], self.MR[idx], self.DR[idx], self.d0[idx],
                        self.d1[idx], self.good[idx], self.Dee, self.Kee, self.eig)


def native_eigenvalues(robot: Robot):
    """The C runtime's batched eigenvalues (mg_eigbatch.h, through the robot's cached
    runtime build), or None where nothing can be compiled (numpy is used then)."""
    try:
        from modelgen.native.runtime import Runtime
        return Runtime(robot).eigenvalues_batch
    except Exception:               # no compiler, unwritable cache: numpy instead
        return None


def _reduce(mdl: _Model, M, J, D_ff, G) -> _Reduced:
    N = mdl.N
    Jt, Je = J[:, :, :N], J[:, :, N:]
    good = np.isfinite(Jt).all(axis=(1, 2)) & np.isfinite(Je).all(axis=(1, 2))
    cond = np.full(len(J), np.inf)
    cond[good] = np.linalg.cond(Jt[good])
    good &= cond < REDUCE_COND
    R = np.zeros(Je.shape)
    if good.any():
        R[good] = np.linalg.solve(Jt[good], Je[good])
    return _Reduced(M[:, N:, N:], M[:, N:, :N] @ R, D_ff[N:, :N] @ R,
                    Jt @ G[:, :N, :], Je @ G[:, N:, :], good, D_ff[N:, N:],
                    mdl.K[N:, N:])


def _freeze(mdl: _Model, M, J, D_ff, Ccor=None, Jdot=None, reduce=True,
            Kt=None) -> _Frozen:
    D_ff = np.asarray(D_ff, dtype=float)
    if D_ff.shape != (mdl.n, mdl.n):
        raise ValueError(f"D_ff must be {mdl.n} x {mdl.n}, got {D_ff.shape}")
    Dc = D_ff[None] if Ccor is None else D_ff[None] + Ccor
    Minv = np.linalg.inv(M)
    N = mdl.N
    G = Minv[:, :, :N]
    P = Minv @ Dc
    Jd = np.zeros_like(J) if Jdot is None else np.broadcast_to(Jdot, J.shape)
    if Kt is not None:
        # gravity (docs/theory.md 3.3): x = (v, q~_e), q~_e the deviation from the
        # equilibrium of the current θ; K_t,:e in place of K_e and q~_e' = v_e + Qg v_θ.
        # Always on the full Ã_μ (the reduced zero dynamics assume q̇_e = v_e).
        Q = Minv @ Kt[:, :, N:]
        Qg = (np.linalg.solve(Kt[:, N:, N:], Kt[:, N:, :N]) if mdl.ne
              else np.zeros((len(M), 0, N)))
        return _Frozen(G, P, Q, J, Jd, N, mdl.ne, None, Qg)
    Q = Minv @ mdl.K[:, N:]
    red = None
    if reduce and Ccor is None and Jdot is None and J.shape[1] == mdl.N and mdl.ne > 0:
        red = _reduce(mdl, M, J, D_ff, G)
    return _Frozen(G, P, Q, J, Jd, mdl.N, mdl.ne, red)


def _atilde(fz: _Frozen, mu: np.ndarray, lambda_: float):
    """Ã_μ for a batch (one μ per entry); also a mask of entries with a usable d_μ."""
    B, n, N, ne = fz.J.shape[0], fz.J.shape[2], fz.N, fz.ne
    if fz.J.shape[1] < N:
        return _atilde_redundant(fz, mu, lambda_)
    mu = np.broadcast_to(np.asarray(mu, dtype=float), (B,))
    s = np.ones((B, 1, n))
    s[:, 0, N:] = mu[:, None]
    Jmu = fz.J * s
    d = Jmu @ fz.G                                               # (B, N, N)
    Cmu = np.concatenate([-Jmu @ fz.P + fz.Jd * s + lambda_ * Jmu, -Jmu @ fz.Q], axis=2)
    ok = np.isfinite(d).all(axis=(1, 2))
    cond = np.full(B, np.inf)
    cond[ok] = np.linalg.cond(d[ok])
    ok &= cond < MAX_COND
    X = np.full((B, N, n + ne), np.nan)
    if ok.any():
        X[ok] = np.linalg.solve(d[ok], Cmu[ok])
    At = np.zeros((B, n + ne, n + ne))
    At[:, :n, :n] = -fz.P
    At[:, :n, n:] = -fz.Q
    At[:, n:, N:n] = np.eye(ne)
    if fz.Qg is not None:
        At[:, n:, :N] = fz.Qg
    At[:, :n, :] -= fz.G @ X
    ok &= np.isfinite(At).all(axis=(1, 2))
    return At, ok


def _atilde_redundant(fz: _Frozen, mu: np.ndarray, lambda_: float):
    """Ã_μ of a robot with more joints than outputs (m < N), on x = (v, q_e, ξ).

    What the C runtime integrates (docs/runtime.md, "Redundant robots"): u = R r + N_p s,
    r = y − (J̇ S_μ + λ J_μ) v − J_μ a0, s = −k_d θ̇ − k_p (θ − θ_0) − a0_θ, with
    Ĵ = d_μ G_θ⁻¹ (G_θ = the θ rows of M⁻¹B), R = G_θ⁻¹ Ĵ⁺, N_p = G_θ⁻¹ Z Zᵀ and Z an
    orthonormal basis of the null space of Ĵ (here from its SVD), k_p, k_d =
    kinematics.null_space_gains(λ). In q = (θ, q_e) the closed loop's θ-dependence is
    only −k_p G N_p (θ − θ_0): the output directions of θ do not feed back (the m zero
    eigenvalues a rest linearisation in (q, v) adds are the output's own position,
    ignored here as θ is for a square robot), the null-space ones do, through
    ξ = Zᵀ (θ − θ_0) with ξ̇ = Zᵀ θ̇. Hence, with P = I − G (R J_μ + N_p E), E = [I 0]:

        v̇  = [−P M⁻¹(D + C) − G R (J̇ S_μ + λ J_μ) − k_d G N_p E] v − P M⁻¹K_e q_e
              − k_p G G_θ⁻¹ Z ξ
        q̇_e = v_e,   ξ̇ = Zᵀ θ̇

    At rest this is exactly the linearisation of the runtime's closed loop at θ_0 = θ.
    An Ĵ with condition number above MAX_COND counts as singular (unstable).
    """
    B, m, n = fz.J.shape
    N, ne = fz.N, fz.ne
    r = N - m
    kp, kd = null_space_gains(lambda_)
    mu = np.broadcast_to(np.asarray(mu, dtype=float), (B,))
    s = np.ones((B, 1, n))
    s[:, 0, N:] = mu[:, None]
    Jmu, JdS = fz.J * s, fz.Jd * s
    G = fz.G
    Gt = G[:, :N, :]                                             # (B, N, N)
    ok = np.isfinite(Jmu).all(axis=(1, 2)) & np.isfinite(G).all(axis=(1, 2))
    X = n + ne + r
    At = np.full((B, X, X), np.nan)
    if not ok.any():
        return At, ok
    idx = np.nonzero(ok)[0]
    Gi = np.linalg.inv(Gt[idx])
    Jh = (Jmu[idx] @ G[idx]) @ Gi                                # (b, m, N)
    _, sv, Vt = np.linalg.svd(Jh)
    good = (sv[:, -1] > 0) & (sv[:, 0] < MAX_COND * sv[:, -1])
    Z = np.swapaxes(Vt[:, m:, :], 1, 2)                         # (b, N, r)
    Jp = np.linalg.pinv(Jh)                                      # (b, N, m)
    R = Gi @ Jp
    Np = Gi @ Z @ np.swapaxes(Z, 1, 2)
    NpE = np.concatenate([Np, np.zeros((len(idx), N, ne))], axis=2)   # N_p E (b, N, n)
    Gb = G[idx]
    P = np.eye(n) - Gb @ (R @ Jmu[idx] + NpE)
    A = np.zeros((len(idx), X, X))
    A[:, :n, :n] = -P @ fz.P[idx] - Gb @ R @ (JdS[idx] + lambda_ * Jmu[idx]) - kd * Gb @ NpE
    A[:, :n, n:n + ne] = -P @ fz.Q[idx]
    A[:, :n, n + ne:] = -kp * Gb @ Gi @ Z
    A[:, n:n + ne, N:n] = np.eye(ne)
    if fz.Qg is not None:
        A[:, n:n + ne, :N] = fz.Qg[idx]
    A[:, n + ne:, :N] = np.swapaxes(Z, 1, 2)
    At[idx] = A
    ok[idx] = good & np.isfinite(A).all(axis=(1, 2))
    At[~ok] = np.nan
    return At, ok


def _spectra(fz: _Frozen, mu, lambda_):
    """Eigenvalues (B, n + n_e [+ N − m]), NaN rows where Ã_μ is undefined."""
    At, ok = _atilde(fz, mu, lambda_)
    ev = np.full(At.shape[:2], np.nan + 0j)
    if ok.any():
        ev[ok] = np.linalg.eigvals(At[ok])
    return ev


def _margin(rho, n: int):
    """The Hurwitz margin δ of n eigenvalues with spectral radius rho (module doc)."""
    return HURWITZ_C * n * U * np.maximum(1.0, rho)


def _hurwitz(ev: np.ndarray) -> np.ndarray:
    """Row-wise stability test of eigenvalue arrays (NaN rows are unstable)."""
    with np.errstate(invalid="ignore"):
        rho = np.max(np.abs(ev), axis=-1)
        smax = np.max(ev.real, axis=-1)
        return np.isfinite(smax) & (smax < -_margin(rho, ev.shape[-1]))


def _cond_below(d: np.ndarray, limit: float) -> np.ndarray:
    """cond_2(d_k) < limit for a stack of square matrices, as np.linalg.cond decides it,
    mostly without an SVD: cond_1 = |d|_1 |d^-1|_1 lies within a factor m (the size) of
    cond_2, so only the matrices whose cond_1 falls in [limit / m, limit m] need it."""
    m = d.shape[1]
    try:
        di = np.linalg.inv(d)
    except np.linalg.LinAlgError:           # an exactly singular one in the stack
        return np.linalg.cond(d) < limit
    with np.errstate(invalid="ignore", over="ignore"):
        c1 = np.abs(d).sum(axis=1).max(axis=1) * np.abs(di).sum(axis=1).max(axis=1)
    out = np.isfinite(c1) & (c1 * m < limit)
    unsure = ~out & ~(c1 / m >= limit)
    if unsure.any():
        out[unsure] = np.linalg.cond(d[unsure]) < limit
    return out


def _stable_reduced(fz: _Frozen, idx: np.ndarray, mu: np.ndarray,
                    lambda_: float) -> np.ndarray:
    """The Hurwitz test of Ã_μ at rest for the pairs (configuration idx[k], μ[k]) from the
    zero dynamics (module docstring); configurations whose J_θ is ill-conditioned, and
    close calls, go through the full Ã_μ."""
    rd, N, ne = fz.red, fz.N, fz.ne
    B = len(idx)
    mu = np.broadcast_to(np.asarray(mu, dtype=float), (B,))
    out = np.zeros(B, dtype=bool)
    good = rd.good[idx]
    g = np.nonzero(good)[0]
    bad = np.nonzero(~good)[0]
    if bad.size:
        out[bad] = _hurwitz(_spectra(fz.take(idx[bad]), mu[bad], lambda_))
    if not g.size:
        return out
    ig = idx[g]
    m = mu[g][:, None, None]
    d = rd.d0[ig] + m * rd.d1[ig]
    ok = np.isfinite(d).all(axis=(1, 2))
    ok[ok] = _cond_below(d[ok], MAX_COND)
    Mt = rd.Mee[ig] - m * rd.MR[ig]
    rhs = np.concatenate([np.broadcast_to(rd.Kee, Mt.shape), rd.Dee - m * rd.DR[ig]], axis=2)
    Z = np.zeros((g.size, 2 * ne, 2 * ne))
    Z[:, :ne, ne:] = np.eye(ne)
    if ok.any():
        Z[ok, ne:, :] = -np.linalg.solve(Mt[ok], rhs[ok])
    ok &= np.isfinite(Z).all(axis=(1, 2))
    ev = np.full((g.size, 2 * ne + N), np.nan + 0j)
    ev[:, 2 * ne:] = -lambda_
    if ok.any() and rd.eig is not None:
        w, st = rd.eig(Z[ok])
        ev[ok, :2 * ne] = w
        ok[np.nonzero(ok)[0][st != 0]] = False      # not converged: the full Ã_μ decides
    elif ok.any():
        ev[ok, :2 * ne] = np.linalg.eigvals(Z[ok])
    out[g] = _hurwitz(ev)
    # decided again on the full Ã_μ: where d_μ counted as singular, and where the largest
    # real part lies within GUARD of the stability margin (there the two roundings could
    # decide differently); so the decisions are the full Ã_μ's
    with np.errstate(invalid="ignore"):
        rho = np.maximum(1.0, np.max(np.abs(ev), axis=1))
        near = np.abs(np.max(ev.real, axis=1) + _margin(rho, ev.shape[1])) <= GUARD * rho
    again = g[~ok | near]
    if again.size:
        out[again] = _hurwitz(_spectra(fz.take(idx[again]), mu[again], lambda_))
    return out


def _stable_pairs(fz: _Frozen, idx: np.ndarray, mu: np.ndarray, lambda_: float,
                  reduced: bool = True) -> np.ndarray:
    """Stability of (configuration idx[k], μ[k]) pairs, chunked. `reduced` (at rest, as
    many outputs as joints): from the zero dynamics; False: from all of Ã_μ (the former
    path, kept as the reference of tests/test_stability.py)."""
    out = np.zeros(len(idx), dtype=bool)
    for a in range(0, len(idx), _CHUNK):
        sl = slice(a, a + _CHUNK)
        if reduced and fz.red is not None:
            out[sl] = _stable_reduced(fz, idx[sl], mu[sl], lambda_)
        else:
            out[sl] = _hurwitz(_spectra(fz.take(idx[sl]), mu[sl], lambda_))
    return out


# ------------------------------------------------------------ single configuration

def _state(robot: Robot, theta, qe, v):
    mdl = _model(robot)
    theta = np.asarray(theta, dtype=float).ravel()
    if theta.size != mdl.N:
        raise ValueError(f"theta must have {mdl.N} entries, got {theta.size}")
    q = np.concatenate([theta, np.zeros(mdl.ne) if qe is None
                        else np.asarray(qe, dtype=float).ravel()])
    if q.size != mdl.n:
        raise ValueError(f"qe must have {mdl.ne} entries")
    v = np.zeros(mdl.n) if v is None else np.asarray(v, dtype=float).ravel()
    if v.size != mdl.n:
        raise ValueError(f"v must have {mdl.n} entries (θ̇ then q̇_e)")
    return mdl, q, v


def _frozen_at(robot, theta, D_ff, qe=None, v=None) -> _Frozen:
    mdl, q, v = _state(robot, theta, qe, v)
    f = mdl.fns
    Kt = None
    if mdl.robot is not None:     # gravity: at the sagged rest unless q_e is given
        if qe is None:
            q = _rest_gravity(mdl, q[None, :mdl.N])[0][0]
        from modelgen.planar.equilibrium import stiffness_at
        Kt = stiffness_at(robot, q)[None]
    M = np.array(f["mass"](q))[None]
    J = np.array(f["jac"](q))[None]
    at_rest = not v.any()
    Ccor = None if at_rest else np.array(f["coriolis"](q, v))[None]
    Jdot = None if at_rest else np.array(f["jdot"](q, v))[None]
    return _freeze(mdl, M, J, D_ff, Ccor, Jdot, Kt=Kt)


def zero_dynamics_matrix(robot: Robot, theta, mu: float, lambda_: float, D_ff,
                         qe=None, v=None) -> np.ndarray:
    """Ã_μ = A − b d_μ⁻¹ C_μ at q = (θ, q_e), q̇ = v, in the state x = (v, q_e).

    Shape (n + n_e) × (n + n_e); for more joints than outputs the state is (v, q_e, ξ)
    of n + n_e + N − n_out (see `_atilde_redundant`). Defaults: at rest (q_e = 0, v = 0).
    Raises numpy.linalg.LinAlgError if d_μ is singular (condition number above MAX_COND).
    """
    At, ok = _atilde(_frozen_at(robot, theta, D_ff, qe, v), np.array([mu]), lambda_)
    if not ok[0]:
        th = [round(float(t), 6) for t in np.ravel(theta)]
        raise np.linalg.LinAlgError(f"d_mu = J_mu M^-1 B is singular at theta = {th} rad "
                                    f"(mu = {mu:g}): a singular configuration of the arm")
    return At[0]


def eigenvalues(robot: Robot, theta, mu: float, lambda_: float, D_ff, qe=None,
                v=None) -> np.ndarray:
    """Eigenvalues of Ã_μ sorted by real part, then imaginary part (ascending)."""
    ev = np.linalg.eigvals(zero_dynamics_matrix(robot, theta, mu, lambda_, D_ff, qe, v))
    return ev[np.lexsort((ev.imag, ev.real))]


def is_stable(ev) -> bool:
    """The Hurwitz test used throughout (see the module docstring)."""
    return bool(_hurwitz(np.asarray(ev)[None])[0])


def max_real_part(robot: Robot, theta, mus, lambda_: float, D_ff) -> np.ndarray:
    """max Re eig Ã_μ at rest for each μ in `mus` (thesis Figures 6.23-6.24); NaN where
    d_μ is singular."""
    mus = np.asarray(mus, dtype=float).ravel()
    fz = _frozen_at(robot, theta, D_ff).take(np.zeros(mus.size, dtype=int))
    return np.max(_spectra(fz, mus, lambda_).real, axis=1)


# ------------------------------------------------------------ μ_max

@dataclass(frozen=True)
class MuScan:
    """Result of a μ scan at one configuration (at rest).

    intervals: the stable μ-intervals found in [0, mu_hi], ascending, as (lo, hi) pairs.
        Each end is a μ that passed the Hurwitz test and lies within `tol` of a
        stability boundary (bisection between neighbouring grid points), except ends
        at 0 or mu_hi which are the scan limits themselves. An interval, or a gap
        between two intervals, narrower than the grid step can be missed.
    mu_max: the upper end of the stable interval that starts at μ = 0 (thesis Fig.
        6.21: increase μ from 0 until the inverse turns unstable); every μ in
        [0, mu_max] on the grid and in the bisection is stable. 0.0 if μ = 0 itself is
        unstable (undamped model, or d_0 singular).
    mu_top: the largest stable μ ≤ mu_hi (thesis Fig. 6.20: decrease μ from mu_hi
        until stable), i.e. the upper end of the last interval; NaN if none.
    """
    theta: tuple
    lambda_: float
    mu_hi: float
    tol: float
    intervals: tuple
    mu_max: float
    mu_top: float

    @property
    def stable_at_zero(self) -> bool:
        return bool(self.intervals) and self.intervals[0][0] == 0.0


def _mu_grid(mu_hi: float, n_grid: int) -> np.ndarray:
    if not mu_hi > 0:
        raise ValueError(f"mu_hi must be positive, got {mu_hi}")
    if n_grid < 2:
        raise ValueError("n_grid must be at least 2")
    return np.linspace(0.0, mu_hi, n_grid)


def _scan_batch(fz: _Frozen, lambda_: float, mus: np.ndarray, tol: float, reduced=True):
    """Scan every configuration of fz on the μ grid and bisect every boundary.

    Returns a list (per configuration) of interval lists [(lo, hi), ...].
    """
    B, G = fz.J.shape[0], mus.size
    idx = np.repeat(np.arange(B), G)
    st = _stable_pairs(fz, idx, np.tile(mus, B), lambda_, reduced).reshape(B, G)
    # boundaries between grid points k and k+1
    cb, kb = np.nonzero(st[:, 1:] != st[:, :-1])
    lo_stable = st[cb, kb]                                # stable side is the lower point
    s_pt = np.where(lo_stable, mus[kb], mus[kb + 1])     # known stable μ
    u_pt = np.where(lo_stable, mus[kb + 1], mus[kb])     # known unstable μ
    n_iter = max(0, math.ceil(math.log2((mus[1] - mus[0]) / tol))) if len(cb) else 0
    for _ in range(n_iter):
        mid = 0.5 * (s_pt + u_pt)
        ok = _stable_pairs(fz, cb, mid, lambda_, reduced)
        s_pt = np.where(ok, mid, s_pt)
        u_pt = np.where(ok, u_pt, mid)
    out = []
    bound = {}
    for c, k, sp in zip(cb, kb, s_pt):
        bound[(int(c), int(k))] = float(sp)
    for c in range(B):
        iv, start = [], None
        for k in range(G):
            if st[c, k] and start is None:
                start = 0.0 if k == 0 else bound[(c, k - 1)]
            if st[c, k] and (k == G - 1 or not st[c, k + 1]):
                iv.append((start, float(mus[-1]) if k == G - 1 else bound[(c, k)]))
                start = None
        out.append(iv)
    return out


def _summary(iv):
    mu_max = iv[0][1] if iv and iv[0][0] == 0.0 else 0.0
    mu_top = iv[-1][1] if iv else math.nan
    return mu_max, mu_top


def mu_max(robot: Robot, theta, lambda_: float, D_ff, tol: float = 1e-4, mu_hi: float = 1.0,
           n_grid: int = 201, reduced: bool = True) -> MuScan:
    """Stable μ-intervals and μ_max of the modified-tip inverse at θ, at rest.

    μ is scanned on `n_grid` equally spaced points of [0, mu_hi] (both directions of the
    thesis' search at once: from 0 up and from mu_hi down) and every change of stability
    between neighbouring points is refined by bisection to `tol`. See MuScan.
    """
    mus = _mu_grid(mu_hi, n_grid)
    fz = _frozen_at(robot, theta, D_ff)
    iv = _scan_batch(fz, lambda_, mus, tol, reduced)[0]
    mmax, mtop = _summary(iv)
    return MuScan(tuple(float(t) for t in np.ravel(theta)), float(lambda_), float(mu_hi),
                  float(tol), tuple(iv), mmax, mtop)


# ------------------------------------------------------------ maps

def describe_damping(robot: Robot, D_ff) -> str:
    """A short label for D_ff: 'd = ..., D_rr = ... I', 'zeta = ...' or 'custom D_ff'."""
    D = np.asarray(D_ff, dtype=float)
    N = robot.n_joints
    r = float(D[0, 0])
    parts = []
    rigid_ok = np.allclose(D[:N, :N], r * np.eye(N), rtol=1e-12, atol=1e-15)
    from modelgen.planar.bodies import damping as _damping, stiffness
    K = stiffness(robot)
    Kee, Dee = K[N:, N:], D[N:, N:]
    elastic = None
    if not Dee.any():
        elastic = "d = 0"
    else:
        dd = float(np.sum(Dee * Kee) / np.sum(Kee * Kee))
        if np.allclose(Dee, dd * Kee, rtol=1e-9, atol=1e-12 * np.abs(Dee).max()):
            elastic = f"d = {dd:.4g} s"
        else:
            z1 = _damping(robot, d=0.0, zeta=1.0, joint_damping=0.0)[N:, N:]
            zz = float(np.sum(Dee * z1) / np.sum(z1 * z1))
            if np.allclose(Dee, zz * z1, rtol=1e-9, atol=1e-12 * np.abs(Dee).max()):
                elastic = f"zeta = {zz:.4g}"
    coupled = np.abs(D[:N, N:]).max(initial=0) > 0 or np.abs(D[N:, :N]).max(initial=0) > 0
    if elastic is None or not rigid_ok or coupled:
        return "custom D_ff"
    parts.append(elastic)
    parts.append(f"D_rr = {r:.4g} I")
    return ", ".join(parts)


@dataclass
class StabilityMap:
    """μ_max over a (θ2, θ3) grid; arrays are indexed [i2, i3]."""
    robot: str
    lambda_: float
    damping: str
    theta1: float
    theta2: np.ndarray
    theta3: np.ndarray
    mu_max: np.ndarray        # see MuScan.mu_max
    mu_top: np.ndarray        # see MuScan.mu_top
    n_intervals: np.ndarray   # number of stable μ-intervals in [0, mu_hi]
    mu_hi: float
    tol: float
    n_grid: int
    seconds: float = 0.0
    intervals: list = field(default_factory=list, repr=False)   # [i2][i3] -> intervals


def stability_map(robot: Robot, lambda_: float, D_ff, theta2_grid, theta3_grid,
                  theta1: float = 0.0, tol: float = 1e-4, mu_hi: float = 1.0,
                  n_grid: int = 101, label: str | None = None,
                  progress=None, reduced: bool = True, native: bool = True) -> StabilityMap:
    """μ_max (and the other MuScan summaries) at every (θ2, θ3) of the grid, at rest.

    Joints beyond the third are held at 0. The robot needs at least three joints.
    `progress(done_rows, total_rows)`, if given, is called as θ2 rows are finished
    (the rows are scanned in batches; the result does not depend on the batching).
    `reduced=False` tests stability on all of Ã_μ instead of the zero dynamics (the
    former path; the same maps up to decisions within rounding of a boundary).
    `native` (default): the zero dynamics' eigenvalues by the C runtime's batched
    Hessenberg + QR (mg_eigbatch.h; the robot's runtime is built once, cached) instead
    of numpy's; close calls are decided on the full Ã_μ by numpy either way.
    """
    t0 = time.perf_counter()
    if robot.n_joints < 3:
        raise ValueError(f"{robot.name}: a (theta2, theta3) map needs at least 3 joints "
                         f"(the robot has {robot.n_joints}); use the single-configuration "
                         f"form (--config) instead")
    mdl = _model(robot)
    t2 = np.asarray(theta2_grid, dtype=float).ravel()
    t3 = np.asarray(theta3_grid, dtype=float).ravel()
    T2, T3 = np.meshgrid(t2, t3, indexing="ij")
    th = np.zeros((T2.size, mdl.N))
    th[:, 0], th[:, 1], th[:, 2] = theta1, T2.ravel(), T3.ravel()
    mus = _mu_grid(mu_hi, n_grid)
    eig = native_eigenvalues(robot) if native and reduced else None
    rows = max(1, _CHUNK // max(1, t3.size * n_grid))   # θ2 rows per batch
    ivs = []
    for r0 in range(0, t2.size, rows):
        sl = slice(r0 * t3.size, min(t2.size, r0 + rows) * t3.size)
        M, J, Kt = _eval_rest(mdl, th[sl])
        fz = _freeze(mdl, M, J, D_ff, Kt=Kt)
        if fz.red is not None:
            fz.red.eig = eig
        ivs += _scan_batch(fz, lambda_, mus, tol, reduced)
        if progress:
            progress(min(t2.size, r0 + rows), t2.size)
    summ = np.array([_summary(iv) for iv in ivs]).reshape(T2.shape + (2,))
    nint = np.array([len(iv) for iv in ivs]).reshape(T2.shape)
    grid_iv = [[ivs[i * t3.size + j] for j in range(t3.size)] for i in range(t2.size)]
    return StabilityMap(robot.name, float(lambda_),
                        label if label is not None else describe_damping(robot, D_ff),
                        float(theta1), t2, t3, summ[..., 0], summ[..., 1], nint,
                        float(mu_hi), float(tol), int(n_grid),
                        time.perf_counter() - t0, grid_iv)


def write_map(result: StabilityMap, out_dir) -> tuple[Path, Path]:
    """Write <robot>_stability.csv (one row per grid point) and <robot>_stability.png.

    CSV columns: theta2_rad, theta3_rad, mu_max, mu_top, n_intervals, intervals
    (the stable μ-intervals as 'lo:hi' separated by ';'). Returns both paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = result.robot.replace("-", "_") + "_stability"
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        # one comment line, written raw: a csv-quoted "# ..." field would not be a comment
        # to readers that skip lines starting with '#' (pandas comment='#', numpy)
        f.write(f"# {result.robot}: modified-tip inverse; lambda = {result.lambda_:g} 1/s; "
                f"{result.damping}; theta1 = {result.theta1:g} rad; at rest; "
                f"mu in [0; {result.mu_hi:g}]; {result.n_grid} grid points; "
                f"boundaries to {result.tol:g}\n".replace(",", ";"))
        w.writerow(["theta2_rad", "theta3_rad", "mu_max", "mu_top", "n_intervals",
                    "intervals"])
        for i, a in enumerate(result.theta2):
            for j, b in enumerate(result.theta3):
                iv = result.intervals[i][j] if result.intervals else []
                w.writerow([repr(float(a)), repr(float(b)), f"{result.mu_max[i, j]:.6g}",
                            f"{result.mu_top[i, j]:.6g}", int(result.n_intervals[i, j]),
                            ";".join(f"{lo:.6g}:{hi:.6g}" for lo, hi in iv)])

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=120)
    try:
        # μ_max = 0 (unstable already at μ = 0, e.g. the singular θ2 = 0) is drawn grey
        # so that the colour scale resolves the rest of the map.
        data = np.ma.masked_less_equal(result.mu_max.T, 0.0)
        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.6")
        lo = float(data.min()) if data.count() else 0.0
        hi = float(data.max()) if data.count() else result.mu_hi
        if hi - lo < 1e-6:
            lo, hi = lo - 0.5e-3, hi + 0.5e-3
        mesh = ax.pcolormesh(result.theta2, result.theta3, data, shading="nearest",
                             cmap=cmap, vmin=lo, vmax=hi)
        cb = fig.colorbar(mesh, ax=ax)
        cb.set_label(r"$\mu_{max}$ (grey: unstable at $\mu$ = 0)")
        ax.set_xlabel(r"$\theta_2$ (rad)")
        ax.set_ylabel(r"$\theta_3$ (rad)")
        ax.set_title(f"{result.robot}: $\\mu_{{max}}$, $\\lambda$ = {result.lambda_:g} 1/s, "
                     f"{result.damping}", fontsize=10)
        fig.tight_layout()
        fig.savefig(png_path)
    finally:
        plt.close(fig)
    return csv_path, png_path


# ------------------------------------------------------------ many configurations at once

_REST: dict = {}     # (id(robot), thetas, D_ff) -> (robot, frozen matrices): paths run after run


def rest_stability(robot: Robot, thetas, mu: float, lambda_: float, D_ff,
                   eig=None, terms=None) -> np.ndarray:
    """Whether Ã_μ at rest passes `is_stable` at each configuration of `thetas` (B x N);
    False also where d_μ is singular (where `eigenvalues` would raise). One batch, the
    decisions of the scans (`_stable_pairs`: the zero dynamics, close calls on the full
    Ã_μ), for studies/simulate.check_zero_dynamics along a path. `eig`: a batched
    eigenvalue function (`native_eigenvalues`), else numpy's. `terms`: thetas -> (M, J,
    K) at rest from a compiled model (Runtime.rest_terms), else the CasADi functions of
    the description are derived (once per robot). The matrices of a path are
    kept (per robot, configurations and D_ff) for the next call, which may change μ."""
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    D_ff = np.asarray(D_ff, dtype=float)
    key = (id(robot), thetas.tobytes(), D_ff.tobytes())
    hit = _REST.get(key)
    if hit is None or hit[0] is not robot:
        Kt = None
        if terms is not None and getattr(robot, "gravity", None) is None:
            # M, J, K from a compiled model (no symbolic derivation: a warm run)
            check_invertible(robot)
            M, J, K = terms(thetas)
            N, n = robot.n_joints, robot.n_q
            mdl = _Model({}, np.asarray(K, float), N, n, n - N)
        else:
            mdl = _model(robot)
            M, J, Kt = _eval_rest(mdl, thetas)
        if len(_REST) > 64:
            _REST.clear()
        hit = _REST[key] = (robot, _freeze(mdl, M, J, D_ff, Kt=Kt))
    fz = hit[1]
    if fz.red is not None:
        fz.red.eig = eig
    B = len(thetas)
    return _stable_pairs(fz, np.arange(B), np.full(B, float(mu)), lambda_)
