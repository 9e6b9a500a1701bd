"""Identification: the description's parameters from measured frequencies and time series.

`identify(robot, records, keys)` fits the named numeric keys of a planar description
(dotted paths with 1-based body numbers: ``body.2.arm.EI``, ``payload.mass``,
``body.1.armature``) to measured natural frequencies (`read_frequencies`), and returns
the estimates with standard errors, their correlation matrix and an identifiability
report; `fitted_toml` writes the fitted description, which loads with
`modelgen.description.spec.load` and gives back the fitted values (docs/identification.md).

The method:

* The model is affine in every fittable key once the elastic coordinates are expressed
  in the nominal description's basis. The assumed modes are normalised to unit modal
  mass, psi = phi / sqrt(rho A int phi^2), so a description with arm mass m has
  coordinates q_e = sqrt(m / m0) q~_e for the same deflection w = psi0 . q~_e; in q~
  the Gram integrals (masses, first and second moments, rigid-elastic couplings,
  armatures) enter M linearly and EI enters K linearly. `AffineModel` builds M~ and K~
  from one derivation per key (the nominal one plus a step in that key), and checks the
  affinity at a second point before it is used: a key that is not affine (a length: it
  moves the kinematics) is refused.
* Frequencies are the square roots of the generalised eigenvalues of (K~, M~) linearised
  at each record's configuration (joints free: rigid-body modes removed exactly, as in
  `modelgen.planar.modes`; locked: only the elastic block). Their derivatives are the
  eigenvalue sensitivities d lambda_i / dp = v_i^T (dK/dp - lambda_i dM/dp) v_i of the
  M-normalised modes v_i (exact for simple eigenvalues). Under [gravity] the
  linearisation is about the sagged equilibrium (`AffineModel.rest_linearisation`), the
  sensitivities including the rest state's motion dq*/dp.
* Time series (`read_series`: angles, optionally the tip output, its acceleration and
  arm curvatures) by output error on the model's ODE, multiple shooting: `SeriesModel`
  (the affine M~, h~ with gravity and foreshortening when described, friction, the
  drive's lag), its one-sample RK4 step with forward sensitivities compiled to C,
  `_SeriesProblem` (one record's intervals, mapped) and `_Evaluator` (the NLP's values,
  exact gradient, sparse defect Jacobian and Gauss-Newton Hessian for IPOPT).
* Each key is fitted in a log form z = log(p / p0) when its plausible range is positive,
  else in a scaled form z = p / s (s the nominal value, else 1 in SI units), bounded by
  the plausible range (`modelgen.description.spec.PLAUSIBLE`). CasADi's IPOPT minimises
  1/2 sum r^2 of the weighted residuals r = (w_model - w_measured) / sigma (and the
  series' output residuals), its gradient J^T r from the sensitivities and the
  Gauss-Newton Hessian J^T J (CasADi Callbacks, `_NlpFunction`). A fit is converged
  only when IPOPT reports Solve_Succeeded.
* Uncertainty: the Gauss-Newton Hessian J^T J and the residual variance
  s^2 = sum r^2 / (m - n) give Cov = s^2 (J^T J)^-1 (m residuals, n keys); with no
  residual degrees of freedom and every sigma given, s^2 = 1 (the stated sigmas). The
  95 % interval is +- t_{0.975, m - n} SE (the normal quantile without degrees of
  freedom).
* Identifiability: the singular values of the scaled sensitivity matrix
  S = J diag(dp/dz) (the sensitivity to relative changes of each key). A singular value
  below `RANK_TOL` times the largest marks a combination of keys (its right singular
  vector) the data cannot separate; such a fit is reported, never written.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np

from modelgen.description.spec import (PLAUSIBLE, Friction, Robot, SpecError,
                                       parse, tomllib)
from modelgen.planar.bodies import stiffness
from modelgen.planar.chain import derive

RANK_TOL = 1e-7          # singular value / largest below which a combination is inseparable
JOINTS = ("free", "locked")


class IdentifyError(ValueError):
    """Bad input to an identification: names the file or key and what is wrong."""


class FitFailed(RuntimeError):
    """The numerical fit did not converge (or is not identifiable): nothing is written."""

    def __init__(self, message: str, result: "Result | None" = None):
        super().__init__(message)
        self.result = result


# ------------------------------------------------------------------ keys

# part -> fittable fields (fields that move the kinematics are refused with the reason)
_PART_FIELDS = {"hub": ("mass", "inertia", "com"), "tip": ("mass", "inertia", "com"),
                "arm": ("mass", "EI"), "payload": ("mass", "inertia", "com")}
_KINEMATIC = {"length": "moves the kinematics (the model is affine only in masses, "
                        "moments, inertias, armatures, EI and damping)",
              "modes": "is an integer model size, not a parameter",
              "basis": "is a choice of shape functions, not a parameter",
              "x": "is the output point, not a parameter of the dynamics"}
_FRICTION_FIELDS = ("viscous", "coulomb", "stribeck")
_FIT_HELP = ("body.N.armature, body.N.hub|tip.mass|inertia|com, body.N.arm.mass|EI, "
             "body.N.friction.viscous|coulomb|stribeck, payload.mass|inertia|com, "
             "damping.d, damping.joint, actuator.bandwidth (N = 1-based body number)")


@dataclass(frozen=True)
class Param:
    """One fitted key: where it lives, its nominal value and its fitted form."""
    key: str                 # as the user spelled it, e.g. body.2.arm.EI
    body: int | None         # 0-based body index (None for payload/damping)
    part: str | None         # hub, tip, arm, payload, damping or None (armature)
    field: str               # mass, inertia, com, EI, armature, d, joint
    value: float             # nominal value
    lo: float
    hi: float
    unit: str
    log: bool                # fitted as z = log(p / value); else z = p / scale
    scale: float

    def z(self, p: float) -> float:
        return math.log(p / self.value) if self.log else p / self.scale

    def p(self, z: float) -> float:
        return self.value * math.exp(z) if self.log else z * self.scale

    def dp_dz(self, p: float) -> float:
        return p if self.log else self.scale

    @property
    def z_bounds(self) -> tuple[float, float]:
        if self.log:
            return math.log(self.lo / self.value), math.log(self.hi / self.value)
        return self.lo / self.scale, self.hi / self.scale


def parse_key(robot: Robot, key: str) -> Param:
    """The Param of a dotted key, or IdentifyError naming what is wrong with it."""
    if not isinstance(key, str) or not key:
        raise IdentifyError(f"--fit {key!r}: empty key (allowed: {_FIT_HELP})")
    parts = key.split(".")
    bad = lambda why: IdentifyError(f"--fit {key}: {why}")
    body = part = None
    if parts[0] == "body":
        if len(parts) < 3 or not re.fullmatch(r"[0-9]+", parts[1]):
            raise bad(f"expected body.N.<key> with a 1-based body number N (allowed: "
                      f"{_FIT_HELP})")
        n = int(parts[1])
        if not 1 <= n <= robot.n_joints:
            raise bad(f"body {n} does not exist (robot {robot.name!r} has "
                      f"{robot.n_joints} bodies)")
        body, rest = n - 1, parts[2:]
        b = robot.bodies[body]
        if rest == ["armature"]:
            fld, value = "armature", b.armature
        elif len(rest) == 2 and rest[0] in ("hub", "tip", "arm"):
            part, fld = rest
            obj = getattr(b, part)
            if obj is None:
                raise bad(f"body {n} has no {part}")
            if fld in _KINEMATIC:
                raise bad(f"{fld} {_KINEMATIC[fld]}: not fittable")
            if fld not in _PART_FIELDS[part]:
                raise bad(f"unknown key {fld!r} of body.{n}.{part} (fittable: "
                          f"{', '.join(_PART_FIELDS[part])})")
            value = getattr(obj, fld)
        elif len(rest) == 2 and rest[0] == "friction":
            part, fld = rest
            if fld not in _FRICTION_FIELDS:
                raise bad(f"unknown or unfittable key {fld!r} of body.{n}.friction "
                          f"(fittable: {', '.join(_FRICTION_FIELDS)}; velocity and "
                          "stribeck_velocity shape the curve and are given, not fitted)")
            fr = b.friction or Friction()
            value = getattr(fr, fld)
            if fld == "stribeck" and value is None:
                value = fr.coulomb
        else:
            raise bad(f"unknown key (allowed: {_FIT_HELP})")
    elif parts[0] == "actuator" and len(parts) == 2:
        part, fld = parts
        if fld != "bandwidth":
            raise bad(f"unknown key {fld!r} of actuator (fittable: bandwidth; the delay is "
                      "an integer number of samples)")
        if robot.actuator is None or not robot.actuator.bandwidth:
            raise bad("the description has no [actuator] bandwidth to start the fit from")
        value = robot.actuator.bandwidth
    elif parts[0] == "payload" and len(parts) == 2:
        part, fld = parts
        if robot.payload is None:
            raise bad(f"robot {robot.name!r} has no [payload]")
        if fld in _KINEMATIC:
            raise bad(f"{fld} {_KINEMATIC[fld]}: not fittable")
        if fld not in _PART_FIELDS["payload"]:
            raise bad(f"unknown key {fld!r} of payload (fittable: "
                      f"{', '.join(_PART_FIELDS['payload'])})")
        value = getattr(robot.payload, fld)
    elif parts[0] == "damping" and len(parts) == 2 and parts[1] in ("d", "joint"):
        part, fld = parts
        if fld == "d" and robot.damping.zeta:
            raise bad("the description uses modal damping zeta; damping.d cannot be fitted "
                      "alongside it")
        value = getattr(robot.damping, fld)
    else:
        raise bad(f"unknown key (allowed: {_FIT_HELP})")
    if robot.rigid and part == "arm" and fld == "EI":
        raise bad("the robot is rigid (rigid = true): EI does not enter its model")
    rng_key = fld
    lo, hi, unit = PLAUSIBLE[rng_key]
    if fld == "mass":
        lo = max(lo, 1e-6)
    log = lo > 0 and value > 0
    scale = abs(value) if value else 1.0
    return Param(key, body, part, fld, float(value), lo, hi, unit, log, scale)


def parse_keys(robot: Robot, keys) -> list[Param]:
    out, seen = [], set()
    for k in keys:
        p = parse_key(robot, k)
        ident = (p.body, p.part, p.field)
        if ident in seen:
            raise IdentifyError(f"--fit {k}: given twice")
        seen.add(ident)
        out.append(p)
    if not out:
        raise IdentifyError("--fit: at least one key is needed")
    return out


def with_values(robot: Robot, params: list[Param], values) -> Robot:
    """robot with each param set to its value (not validated: a fit may probe anything)."""
    bodies = list(robot.bodies)
    payload, damping, actuator = robot.payload, robot.damping, robot.actuator
    for prm, v in zip(params, values):
        v = float(v)
        if prm.part == "payload":
            payload = replace(payload, **{prm.field: v})
        elif prm.part == "damping":
            damping = replace(damping, **{prm.field: v})
        elif prm.part == "actuator":
            actuator = replace(actuator, bandwidth=v)
        elif prm.part == "friction":
            b = bodies[prm.body]
            bodies[prm.body] = replace(b, friction=replace(b.friction or Friction(),
                                                           **{prm.field: v}))
        elif prm.part is None:
            bodies[prm.body] = replace(bodies[prm.body], armature=v)
        else:
            b = bodies[prm.body]
            bodies[prm.body] = replace(b, **{prm.part: replace(getattr(b, prm.part),
                                                                **{prm.field: v})})
    return replace(robot, bodies=tuple(bodies), payload=payload, damping=damping,
                   actuator=actuator)


# ------------------------------------------------------------------ data

@dataclass(frozen=True)
class FrequencyRecord:
    """Measured natural frequencies at one configuration (rad/s, lowest first)."""
    config: np.ndarray
    joints: str
    frequencies: np.ndarray
    sigma: np.ndarray | None
    source: str = "<memory>"


def read_frequencies(path, robot: Robot) -> list[FrequencyRecord]:
    """The [[measurement]] tables of a TOML file, validated against the robot."""
    src = str(path)
    try:
        data = tomllib.loads(Path(path).read_bytes().decode("utf-8"))
    except OSError as e:
        raise IdentifyError(f"{src}: cannot read: {e.strerror}") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise IdentifyError(f"{src}: invalid TOML: {e}") from None
    extra = set(data) - {"measurement"}
    if extra:
        raise IdentifyError(f"{src}: {sorted(extra)[0]}: unknown key (allowed: "
                            "[[measurement]] tables)")
    ms = data.get("measurement")
    if not isinstance(ms, list) or not ms:
        raise IdentifyError(f"{src}: measurement: missing: at least one [[measurement]] "
                            "table with config, joints and frequencies")
    return [frequency_record(m, robot, f"{src}: measurement[{i + 1}]")
            for i, m in enumerate(ms)]


def _numbers(v, where: str, n: int | None = None) -> np.ndarray:
    if not isinstance(v, list) or not v or any(isinstance(x, bool) or not isinstance(
            x, (int, float)) for x in v):
        raise IdentifyError(f"{where}: must be a non-empty array of numbers, got {v!r}")
    a = np.array(v, dtype=float)
    if not np.all(np.isfinite(a)):
        raise IdentifyError(f"{where}: must be finite, got {v!r}")
    if n is not None and a.size != n:
        raise IdentifyError(f"{where}: expected {n} values, got {a.size}")
    return a


def frequency_record(m: dict, robot: Robot, where: str = "measurement") -> FrequencyRecord:
    """One [[measurement]] table (a dict) as a FrequencyRecord, or IdentifyError."""
    if not isinstance(m, dict):
        raise IdentifyError(f"{where}: must be a table")
    extra = set(m) - {"config", "joints", "frequencies", "sigma"}
    if extra:
        raise IdentifyError(f"{where}.{sorted(extra)[0]}: unknown key (allowed: config, "
                            "joints, frequencies, sigma)")
    for k in ("config", "frequencies"):
        if k not in m:
            raise IdentifyError(f"{where}.{k}: missing required field")
    config = _numbers(m["config"], f"{where}.config", robot.n_joints)
    joints = m.get("joints", robot.joints)
    if joints not in JOINTS:
        raise IdentifyError(f"{where}.joints: must be one of {', '.join(JOINTS)}, "
                            f"got {joints!r}")
    w = _numbers(m["frequencies"], f"{where}.frequencies")
    if np.any(w <= 0) or np.any(np.diff(w) <= 0):
        raise IdentifyError(f"{where}.frequencies: must be positive and ascending "
                            f"(lowest first), got {w.tolist()}")
    if w.size > robot.n_elastic:
        raise IdentifyError(f"{where}.frequencies: {w.size} measured but the model has "
                            f"only {robot.n_elastic} elastic frequencies (more assumed "
                            "modes per arm are needed)")
    sigma = None
    if "sigma" in m:
        sigma = _numbers(m["sigma"], f"{where}.sigma", w.size)
        if np.any(sigma <= 0):
            raise IdentifyError(f"{where}.sigma: must be positive, got {sigma.tolist()}")
    return FrequencyRecord(config, joints, w, sigma, where)


# ------------------------------------------------------------------ the affine model

def _coordinate_scale(robot: Robot, nominal: Robot) -> np.ndarray:
    """T with q(robot) = T q~(nominal basis): sqrt(m / m0) on each arm's coordinates."""
    t = [1.0] * robot.n_joints
    for b, b0, k in zip(robot.bodies, nominal.bodies, robot.arm_modes):
        if k:
            t += [math.sqrt(b.arm.mass / b0.arm.mass)] * k
    return np.array(t)


class AffineModel:
    """M~(q~; p), K~(p) of a description with the keys `params`, affine in p.

    Built from the nominal derivation and one derivation per key at a step of that key;
    `mass_stiffness(config, p)` and the constant derivatives `dM(config)`, `dK` are
    numpy; `check_affine` compares the affine prediction with a fresh derivation at a
    point that moves every key, and raises IdentifyError for a key that is not affine.
    """

    def __init__(self, robot: Robot, params: list[Param]):
        self.robot, self.params = robot, params
        self.p0 = np.array([p.value for p in params])
        self.step = np.array([p.value if p.value else p.scale for p in params])
        self._M = [self._mass_function(robot)]
        self._T = [np.ones(robot.n_q)]
        self._K = [stiffness(robot)]
        self.gravity = robot.gravity is not None
        self._grav = [self._gravity_function(robot)] if self.gravity else []
        self._qe: dict = {}           # the last equilibrium per configuration (Newton's start)
        for i in range(len(params)):
            v = self.p0.copy()
            v[i] += self.step[i]
            r = with_values(robot, params, v)
            self._M.append(self._mass_function(r))
            if self.gravity:
                self._grav.append(self._gravity_function(r))
            T = _coordinate_scale(r, robot)
            self._T.append(T)
            self._K.append(T[:, None] * stiffness(r) * T[None, :])
        self.dK = np.array([(K - self._K[0]) / s for K, s in zip(self._K[1:], self.step)])
        self._cache: dict = {}

    @staticmethod
    def _mass_function(robot: Robot) -> ca.Function:
        dv = derive(robot)
        return ca.Function("M", [dv.q], [dv.M])

    @staticmethod
    def _gravity_function(robot: Robot) -> ca.Function:
        """(q, d) -> M(q), g(q), G = dg/dq (q), and the directional derivatives of M and G
        along d (the rest state's sensitivity to a key moves q)."""
        dv = derive(robot)
        n = robot.n_q
        q, d = dv.q, ca.SX.sym("d", n)
        G = ca.jacobian(dv.gravity, q)
        DM = ca.reshape(ca.jtimes(ca.vec(dv.M), q, d), n, n)
        DG = ca.reshape(ca.jtimes(ca.vec(G), q, d), n, n)
        return ca.Function("grav", [q, d], [dv.M, dv.gravity, G, DM, DG])

    def _gravity_terms(self, q, ds, p):
        """At q~ and the keys p: M~, g~, G~ (affine in p), their partial derivatives in
        each key (n_keys, ...), and the directional derivatives of M~ and G~ along each
        direction in ds, all in the nominal basis."""
        c = (np.asarray(p, float) - self.p0) / self.step
        wts = np.concatenate([[1.0 - c.sum()], c])
        parts = []
        for f, T in zip(self._grav, self._T):
            outs = [f(T * q, T * d) for d in ds] if ds else [f(T * q, np.zeros(q.size))]
            M, g, G = (np.array(a, float) for a in outs[0][:3])
            TT = T[:, None] * T[None, :]
            parts.append((TT * 0.5 * (M + M.T), T * g.ravel(), TT * 0.5 * (G + G.T),
                          [TT * np.array(o[3], float) for o in outs],
                          [TT * np.array(o[4], float) for o in outs]))
        M = sum(w * pt[0] for w, pt in zip(wts, parts))
        g = sum(w * pt[1] for w, pt in zip(wts, parts))
        G = sum(w * pt[2] for w, pt in zip(wts, parts))
        dM = np.array([(pt[0] - parts[0][0]) / s for pt, s in zip(parts[1:], self.step)])
        dg = np.array([(pt[1] - parts[0][1]) / s for pt, s in zip(parts[1:], self.step)])
        dG = np.array([(pt[2] - parts[0][2]) / s for pt, s in zip(parts[1:], self.step)])
        DM = [sum(w * pt[3][j] for w, pt in zip(wts, parts)) for j in range(len(ds))]
        DG = [sum(w * pt[4][j] for w, pt in zip(wts, parts)) for j in range(len(ds))]
        return M, g, G, dM, dg, dG, DM, DG

    def rest_linearisation(self, config, p):
        """Under gravity: the static equilibrium q~* at the joint angles config (Newton
        on the elastic rows K~ q~ + g~(q~) = 0), M~(q~*) and the linearisation's stiffness
        K~ + dg~/dq~ (q~*), and their total derivatives in each key (through dq~*/dp)."""
        N, n = self.robot.n_joints, self.robot.n_q
        th = np.asarray(config, float)
        key = tuple(th.tolist())
        qe = self._qe.get(key, np.zeros(n - N))
        _, K = self.mass_stiffness(config, p)
        for it in range(50):
            q = np.concatenate([th, qe])
            _, g, G, *_ = self._gravity_terms(q, [], p)
            F = (K @ q + g)[N:]
            H = (K + G)[N:, N:]
            dx = -np.linalg.solve(H, F)
            qe = qe + dx
            if np.abs(dx).max() <= 1e-14 * max(1.0, np.abs(qe).max()):
                break
        else:
            raise FitFailed(f"the static equilibrium at {th.tolist()} did not converge")
        self._qe[key] = qe
        q = np.concatenate([th, qe])
        M, g, G, dMp, dgp, dGp, _, _ = self._gravity_terms(q, [], p)
        Keff = K + G
        # dq~*/dp_k = -(K + G)_ee^-1 (dK_k q~ + dg~/dp_k)_e
        rhs = (np.einsum("kab,b->ka", self.dK, q) + dgp)[:, N:]
        dqe = -np.linalg.solve(Keff[N:, N:], rhs.T).T
        ds = [np.concatenate([np.zeros(N), d]) for d in dqe]
        _, _, _, _, _, _, DM, DG = self._gravity_terms(q, ds, p)
        dM = dMp + np.array(DM)
        dK = self.dK + dGp + np.array(DG)
        return M, Keff, dM, 0.5 * (dK + dK.transpose(0, 2, 1))

    def _masses(self, config) -> tuple[np.ndarray, np.ndarray]:
        key = tuple(np.asarray(config, dtype=float).tolist())
        if key not in self._cache:
            q = np.concatenate([np.asarray(config, float), np.zeros(self.robot.n_elastic)])
            Ms = []
            for f, T in zip(self._M, self._T):
                M = np.array(f(T * q), dtype=float)   # q_e = 0: T q = q
                Ms.append(T[:, None] * 0.5 * (M + M.T) * T[None, :])
            dM = np.array([(M - Ms[0]) / s for M, s in zip(Ms[1:], self.step)])
            self._cache[key] = (Ms[0], dM)
        return self._cache[key]

    def dM(self, config) -> np.ndarray:
        return self._masses(config)[1]

    def mass_stiffness(self, config, p) -> tuple[np.ndarray, np.ndarray]:
        M0, dM = self._masses(config)
        dp = np.asarray(p, float) - self.p0
        return M0 + np.tensordot(dp, dM, 1), self._K[0] + np.tensordot(dp, self.dK, 1)

    def check_affine(self, config) -> None:
        """Raise IdentifyError for a key in which M or K is not affine (to rounding)."""
        p = self.p0 + 0.5 * self.step
        r = with_values(self.robot, self.params, p)
        T = _coordinate_scale(r, self.robot)
        q = np.concatenate([np.asarray(config, float), np.zeros(self.robot.n_elastic)])
        M = np.array(self._mass_function(r)(q), dtype=float)
        M = T[:, None] * 0.5 * (M + M.T) * T[None, :]
        K = T[:, None] * stiffness(r) * T[None, :]
        Mp, Kp = self.mass_stiffness(config, p)
        err = max(np.abs(M - Mp).max() / max(np.abs(M).max(), 1e-300),
                  np.abs(K - Kp).max() / max(np.abs(K).max(), 1e-300))
        if self.gravity:       # the gravity force at a deflected state
            qd = q + np.concatenate([np.zeros(self.robot.n_joints),
                                     1e-2 * np.linspace(-1, 1, self.robot.n_elastic)])
            f = self._gravity_function(r)
            g = T * np.array(f(T * qd, np.zeros(qd.size))[1], float).ravel()
            gp = self._gravity_terms(qd, [], p)[1]
            err = max(err, np.abs(g - gp).max() / max(np.abs(g).max(), 1e-300))
        if err > 1e-9:
            raise IdentifyError(f"--fit {', '.join(p.key for p in self.params)}: the model "
                                f"is not affine in these keys (relative error {err:.1e}); "
                                "fit them one at a time to find the offending key")


def frequencies_and_sensitivities(model: AffineModel, rec: FrequencyRecord, p
                                  ) -> tuple[np.ndarray, np.ndarray]:
    """Model frequencies (the record's count, rad/s) and d omega / dp (m x n)."""
    N = model.robot.n_joints
    if model.gravity:
        # about the sagged equilibrium (modelgen.planar.modes): locked, the elastic block;
        # free, all coordinates with the N lowest (the joints' pendulum modes) dropped
        M, K, dM, dK = model.rest_linearisation(rec.config, p)
        if rec.joints == "locked":
            M, K, dM, dK = M[N:, N:], K[N:, N:], dM[:, N:, N:], dK[:, N:, N:]
        L = np.linalg.cholesky(M)
        A = np.linalg.solve(L, np.linalg.solve(L, K).T).T
        lam, Y = np.linalg.eigh(0.5 * (A + A.T))
        V = np.linalg.solve(L.T, Y)
        if rec.joints == "free":
            lam, V = lam[N:], V[:, N:]
        return _eigen_sensitivities(lam, V, dM, dK, rec.frequencies.size)
    M, K = model.mass_stiffness(rec.config, p)
    dM, dK = model.dM(rec.config), model.dK
    if rec.joints == "locked":
        M, K, dM, dK = M[N:, N:], K[N:, N:], dM[:, N:, N:], dK[:, N:, N:]
        Kr, S = K, M
    else:
        R = np.linalg.solve(M[:N, :N], M[:N, N:])
        S = M[N:, N:] - M[:N, N:].T @ R
        Kr = K[N:, N:]
    L = np.linalg.cholesky(0.5 * (S + S.T))
    A = np.linalg.solve(L, np.linalg.solve(L, Kr).T).T
    lam, Y = np.linalg.eigh(0.5 * (A + A.T))
    Ve = np.linalg.solve(L.T, Y)
    V = Ve if rec.joints == "locked" else np.vstack([-R @ Ve, Ve])
    return _eigen_sensitivities(lam, V, dM, dK, rec.frequencies.size)


def _eigen_sensitivities(lam, V, dM, dK, m: int):
    """The m lowest frequencies sqrt(lam) of M-normalised modes V and d omega / dp."""
    lam, V = lam[:m], V[:, :m]
    if np.any(lam <= 0):
        raise FitFailed("a model frequency is not positive at the current parameters")
    w = np.sqrt(lam)
    # d lambda_i / dp_k = v_i^T (dK_k - lambda_i dM_k) v_i  (v_i M-normalised)
    dlam = (np.einsum("ai,kab,bi->ik", V, dK, V)
            - lam[:, None] * np.einsum("ai,kab,bi->ik", V, dM, V))
    return w, dlam / (2 * w[:, None])


# ------------------------------------------------------------------ time series

@dataclass(frozen=True)
class SeriesRecord:
    """A measured time series: t (K,), tau (K, N) commanded joint torques [N m], theta
    (K, N) measured joint angles [rad], optional tip (K, n_out): the description's end
    effector output (its `output` type)."""
    t: np.ndarray
    tau: np.ndarray
    theta: np.ndarray
    tip: np.ndarray | None = None
    source: str = "<memory>"
    # more measured columns (K, len(columns)): tipacc1..M (the output's second time
    # derivative) and curvature<j>@<x> (arm j's bending curvature at x, 1/m), named so
    columns: tuple = ()
    extra: np.ndarray | None = None


_CURVATURE = re.compile(r"curvature([0-9]+)@([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)")


def series_columns(robot: Robot) -> tuple[list[str], list[str]]:
    """(required, optional) CSV column names for the robot (curvature<j>@<x> columns
    are optional too, `curvature_column` checks them)."""
    N = robot.n_joints
    req = ["t"] + [f"tau{i + 1}" for i in range(N)] + [f"theta{i + 1}" for i in range(N)]
    return req, ([f"tip{i + 1}" for i in range(robot.n_out)] if isinstance(robot, Robot)
                 else [])


def tipacc_columns(robot: Robot) -> list[str]:
    return [f"tipacc{i + 1}" for i in range(robot.n_out)] if isinstance(robot, Robot) else []


def curvature_column(robot: Robot, name: str, src: str):
    """(0-based body, x) of a column curvature<j>@<x>, None when the name is not of that
    form; IdentifyError for a body without a flexible arm or x outside the arm."""
    m = _CURVATURE.fullmatch(name)
    if m is None or not isinstance(robot, Robot):
        return None
    j, x = int(m.group(1)), float(m.group(2))
    if not 1 <= j <= robot.n_joints or robot.bodies[j - 1].arm is None \
            or robot.arm_modes[j - 1] == 0:
        raise IdentifyError(f"{src}: column {name!r}: body {j} has no flexible arm (robot "
                            f"{robot.name!r})")
    L = robot.bodies[j - 1].arm.length
    if not 0 <= x <= L:
        raise IdentifyError(f"{src}: column {name!r}: x = {x!r} m is outside body {j}'s "
                            f"arm (0 to {L!r} m from its root)")
    return j - 1, x


def curvature_shapes(arm, s: float) -> np.ndarray:
    """psi''(s) of the arm's assumed modes (1/m per unit q_e): the curvature is
    psi''(s) . q_e (modelgen.planar.shapes' bases, differentiated twice exactly)."""
    import mpmath
    from modelgen.planar import shapes
    if arm.basis == "polynomial":
        phis, scales = shapes._stieltjes(arm.length, arm.mass, arm.modes)
        sr = shapes._rat(s)
        sc = np.array([float(v.evalf(shapes._DPS)) for v in scales])
        return sc * np.array([float(p.diff(shapes.X).diff(shapes.X).eval(sr)) for p in phis])
    fns = shapes.eigen_basis(arm.length, arm.mass, arm.modes)
    with mpmath.workdps(shapes._DPS):
        S = mpmath.mpf(repr(float(s)))
        return np.array([float(f(S, 2)) for f in fns])


def read_series(path, robot: Robot) -> SeriesRecord:
    """A CSV time series `t,tau1..tauN,theta1..thetaN[,tip1..tipM]` (s, N m, rad; tip in
    the output's units), validated: every column present, numbers finite, t increasing."""
    src = str(path)
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise IdentifyError(f"{src}: cannot read: {getattr(e, 'strerror', None) or e}"
                            ) from None
    if not lines:
        raise IdentifyError(f"{src}: empty file (expected a header line)")
    header = [h.strip() for h in lines[0].split(",")]
    req, opt = series_columns(robot)
    missing = [c for c in req if c not in header]
    if missing:
        raise IdentifyError(f"{src}: missing column(s) {', '.join(missing)} (header must be "
                            f"{','.join(req)}" + (f"[,{','.join(opt)}]" if opt else "") + ")")
    acc = tipacc_columns(robot)
    extra = [c for c in header if c not in req + opt + acc
             and curvature_column(robot, c, src) is None]
    if extra:
        raise IdentifyError(f"{src}: unknown column {extra[0]!r} (allowed: "
                            f"{','.join(req + opt + acc)}"
                            + (", curvature<j>@<x>" if acc else "") + ")")
    if len(set(header)) != len(header):
        raise IdentifyError(f"{src}: a column is given twice")
    tips = [c for c in opt if c in header]
    if tips and len(tips) != len(opt):
        raise IdentifyError(f"{src}: tip columns must be all of {','.join(opt)}")
    accs = [c for c in acc if c in header]
    if accs and len(accs) != len(acc):
        raise IdentifyError(f"{src}: tip acceleration columns must be all of {','.join(acc)}")
    more = tuple(accs) + tuple(c for c in header if c not in req + opt + acc)
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(header):
            raise IdentifyError(f"{src}: line {i}: {len(cells)} values, header has "
                                f"{len(header)}")
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise IdentifyError(f"{src}: line {i}: not a number in {line.strip()!r}"
                                ) from None
        for c, v in zip(header, vals):
            if not math.isfinite(v):
                raise IdentifyError(f"{src}: line {i}, column {c}: {v!r} is not finite")
        rows.append(vals)
    if len(rows) < 3:
        raise IdentifyError(f"{src}: at least 3 samples are needed, got {len(rows)}")
    a = np.array(rows)
    col = {c: a[:, j] for j, c in enumerate(header)}
    t = col["t"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise IdentifyError(f"{src}: t is not increasing at line {k + 3} "
                            f"({float(t[k])!r} then {float(t[k + 1])!r})")
    if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean():
        raise IdentifyError(f"{src}: t must be uniformly sampled (steps from {float(dt.min())!r} "
                            f"to {float(dt.max())!r} s)")
    N = robot.n_joints
    tau = np.stack([col[f"tau{i + 1}"] for i in range(N)], axis=1)
    theta = np.stack([col[f"theta{i + 1}"] for i in range(N)], axis=1)
    tip = np.stack([col[c] for c in opt], axis=1) if tips else None
    ex = np.stack([col[c] for c in more], axis=1) if more else None
    return SeriesRecord(t, tau, theta, tip, src, more, ex)


def read_data(paths, robot: Robot) -> list:
    """Records from files: .toml frequency tables, .csv time series."""
    out = []
    for pth in paths:
        suffix = Path(pth).suffix.lower()
        if suffix == ".toml":
            out += read_frequencies(pth, robot)
        elif suffix == ".csv":
            out.append(read_series(pth, robot))
        else:
            raise IdentifyError(f"--data {pth}: expected a .toml file of [[measurement]] "
                                "tables or a .csv time series")
    if not out:
        raise IdentifyError("--data: at least one file is needed")
    return out


def plant_record(robot: Robot, plant: Robot, seconds: float, noise: float, seed: int,
                 Ts: float = 1e-3, source: str = "synthetic") -> SeriesRecord:
    """A synthetic record from the project's own C plant (benchmarks and tests): the PD
    loop (Kp 20, Kd 2) of `robot`'s runtime around `plant` (the perturbed description),
    tracking theta_d = 0.3 sin(2 pi 0.7 t) + 0.1 sin(2 pi 3.1 t) on joint 1 for
    `seconds` at 1/Ts, the measured angles with N(0, noise^2) encoder noise from
    `numpy.random.default_rng(seed)`. Single-joint robots only."""
    from modelgen.native.runtime import Runtime
    t = np.arange(0, seconds + Ts / 2, Ts)
    thd = 0.3 * np.sin(2 * np.pi * 0.7 * t) + 0.1 * np.sin(2 * np.pi * 3.1 * t)
    thdd = (0.3 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * t)
            + 0.1 * 2 * np.pi * 3.1 * np.cos(2 * np.pi * 3.1 * t))
    out = Runtime(robot).replay(np.zeros((t.size, 1)), thd[:, None], thdd[:, None], [0.0],
                                Ts=Ts, Kp=[20.0], Kd=[2.0], plant=plant)
    rng = np.random.default_rng(seed)
    theta = out["q"][:, :1] + noise * rng.standard_normal((t.size, 1))
    return SeriesRecord(t, out["tau"], theta, None, source)


def noise_level(y: np.ndarray) -> float:
    """The white-noise standard deviation of a smooth signal sampled fast: the second
    difference of white noise has variance 6 sigma^2, that of the signal itself is
    O(h^2 y'') and negligible at a few hundred Hz and above."""
    d2 = np.diff(y, 2)
    return float(np.sqrt(np.mean(d2 * d2) / 6.0))


def friction_torque(fr: Friction, w, viscous=None, coulomb=None, stribeck=None):
    """tau_f(w) of `Friction` (CasADi), with any of its three fitted values replaced."""
    b = fr.viscous if viscous is None else viscous
    c = fr.coulomb if coulomb is None else coulomb
    if stribeck is None and fr.stribeck is None:      # no Stribeck term: s follows c
        return b * w + c * ca.tanh(w / fr.velocity)
    s = fr.stribeck if stribeck is None else stribeck
    return b * w + (c + (s - c) * ca.exp(-(w / fr.stribeck_velocity) ** 2)) * ca.tanh(
        w / fr.velocity)


class SeriesModel:
    """The plant's ODE in the nominal basis with the keys as CasADi symbols.

    x = [q~; v~] (plus the applied torques with an actuator lag); the input is the
    commanded torque, held over each sample (delayed by [actuator] delay samples).
    M~ and h~ are affine in the keys (see the module docstring): the nominal derivation
    plus (p - p0) / step times each key's difference."""

    def __init__(self, robot: Robot, params: list[Param]):
        from modelgen.planar.bodies import damping as damping_matrix
        self.robot, self.params = robot, params
        N, n = robot.n_joints, robot.n_q
        self.N, self.n = N, n
        act = robot.actuator
        self.lag = bool(act and act.bandwidth) or any(p.part == "actuator" for p in params)
        self.delay = act.delay if act else 0
        self.nx = 2 * n + (N if self.lag else 0)
        if robot.damping.zeta and any(p.part == "arm" for p in params):
            raise IdentifyError("--fit: the description uses modal damping zeta, which is "
                                "not affine in the arm's EI and mass; use damping.d")
        z = ca.SX.sym("z", len(params))
        pz = [prm.value * ca.exp(z[i]) if prm.log else prm.scale * z[i]
              for i, prm in enumerate(params)]
        self.z = z
        p0 = np.array([prm.value for prm in params])
        step = np.array([prm.value if prm.value else prm.scale for prm in params])
        q, v, u = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("u", N)
        ta = ca.SX.sym("ta", N) if self.lag else None
        dv0 = derive(robot)
        Mh0 = ca.Function("Mh0", [dv0.q, dv0.qd], [dv0.composite.M, dv0.composite.h])
        M0, h0 = Mh0(q, v)
        M, h = M0, h0
        K = ca.DM(stiffness(robot))
        for i, prm in enumerate(params):
            if prm.part in ("damping", "friction", "actuator"):
                continue
            vals = p0.copy()
            vals[i] += step[i]
            r = with_values(robot, params, vals)
            T = _coordinate_scale(r, robot)
            dvk = derive(r)
            Mhk = ca.Function("Mhk", [dvk.q, dvk.qd], [dvk.composite.M, dvk.composite.h])
            Tm = ca.DM(np.diag(T))
            Mk, hk = Mhk(Tm @ q, Tm @ v)
            c = (pz[i] - p0[i]) / step[i]
            M = M + c * (Tm @ Mk @ Tm - M0)
            h = h + c * (Tm @ hk - h0)
            Kk = T[:, None] * stiffness(r) * T[None, :]
            K = K + c * ca.DM(Kk - stiffness(robot))
        self._Mh = ca.Function("Mh", [q, v, z], [M, h])
        val = {(prm.part, prm.field, prm.body): pz[i] for i, prm in enumerate(params)}
        d = val.get(("damping", "d", None), robot.damping.d)
        joint = val.get(("damping", "joint", None), robot.damping.joint)
        if robot.damping.zeta:
            D = ca.DM(damping_matrix(robot))
        else:
            D = ca.SX.zeros(n, n)
            D[:N, :N] = joint * ca.DM.eye(N)
            D[N:, N:] = d * K[N:, N:]
        tf = []
        for j, b in enumerate(robot.bodies):
            keys = {f: val.get(("friction", f, j)) for f in _FRICTION_FIELDS}
            if b.friction is None and all(x is None for x in keys.values()):
                tf.append(0)
                continue
            tf.append(friction_torque(b.friction or Friction(), v[j], **keys))
        tau = ta if self.lag else u
        rhs = ca.vertcat(tau - ca.vertcat(*tf), ca.SX.zeros(n - N)) - h - K @ q - D @ v
        acc = ca.solve(M, rhs)
        dx = [v, acc]
        x = [q, v]
        if self.lag:
            bw = val.get(("actuator", "bandwidth", None), act.bandwidth if act else 0.0)
            dx.append(bw * (u - ta))
            x.append(ta)
        self.x = ca.vertcat(*x)
        self.f = ca.Function("f", [self.x, u, z], [ca.vertcat(*dx)])
        fk = ca.Function("fk", [dv0.q], [dv0.p])
        self.out_theta = ca.Function("y", [self.x], [q[:N]])
        self.out_tip = ca.Function("ytip", [self.x], [fk(q)])
        qdd = ca.SX.sym("qdd", n)
        self.out_acc = ca.Function("yacc", [q, v, qdd], [ca.mtimes(
            ca.Function("J", [dv0.q], [dv0.J])(q), qdd) + ca.Function(
                "Jd", [dv0.q, dv0.qd], [dv0.Jdqd])(q, v)])
        # the spectral radius at the nominal point sets the RK4 sub-steps
        Mn = np.array(ca.Function("M", [q], [M0])(np.zeros(n)), dtype=float)
        Kn = stiffness(robot)
        lam = np.linalg.eigvals(np.linalg.solve(Mn, Kn)).real if n > N else np.zeros(1)
        self.omega_max = float(np.sqrt(max(lam.max(), 0.0)))
        if self.lag:        # the lag's pole -bandwidth sets the step as well
            self.omega_max = max(self.omega_max, float(act.bandwidth if act and
                                                       act.bandwidth else 0.0))
        self._steps: dict = {}

    def check_affine(self) -> None:
        """Raise IdentifyError when M~(q~) or h~(q~, v~) (gravity and the foreshortening's
        terms included) is not affine in the keys: the affine prediction against a fresh
        derivation at a point that moves every key, at a state with deflections and rates."""
        rng = np.random.default_rng(12345)
        n = self.n
        q = np.concatenate([rng.uniform(-1, 1, self.N), 1e-2 * rng.uniform(-1, 1, n - self.N)])
        v = rng.uniform(-1, 1, n)
        p = np.array([prm.value + 0.5 * (prm.value if prm.value else prm.scale)
                      for prm in self.params])
        M, h = (np.array(a, float) for a in self._Mh(q, v, [prm.z(x) for prm, x in
                                                             zip(self.params, p)]))
        r = with_values(self.robot, self.params, p)
        T = _coordinate_scale(r, self.robot)
        dv = derive(r)
        Mr, hr = (np.array(a, float) for a in ca.Function(
            "Mh", [dv.q, dv.qd], [dv.composite.M, dv.composite.h])(T * q, T * v))
        Mr, hr = T[:, None] * Mr * T[None, :], T * hr.ravel()
        err = max(np.abs(M - Mr).max() / max(np.abs(Mr).max(), 1e-300),
                  np.abs(h.ravel() - hr).max() / max(np.abs(hr).max(), 1e-300))
        if err > 1e-9:
            raise IdentifyError(f"--fit {', '.join(prm.key for prm in self.params)}: the "
                                f"model's equations of motion are not affine in these keys "
                                f"(relative error {err:.1e}); fit them one at a time to "
                                "find the offending key")

    def _outputs(self, kinds: tuple) -> ca.Function:
        """(x, u, z) -> the measured columns at a sample start, in `kinds` order:
        theta (the joint angles), tip (the description's end-effector output)."""
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.N)
        z = ca.SX.sym("z", self.z.numel())
        q = x[:self.n]
        ys, pdd = [], None
        for k in kinds:
            if k == "theta":
                ys.append(q[:self.N])
            elif k == "tip":
                ys.append(self.out_tip(x))
            elif k.startswith("tipacc"):
                # p'' = J q'' + J' q' with q'' the model's, the sample's input held
                if pdd is None:
                    pdd = self.out_acc(q, x[self.n:2 * self.n],
                                       self.f(x, u, z)[self.n:2 * self.n])
                ys.append(pdd[int(k[6:]) - 1])
            else:
                j, xs = curvature_column(self.robot, k, k)
                off = self.N + sum(self.robot.arm_modes[:j])
                kq = self.robot.arm_modes[j]
                ys.append(ca.dot(ca.DM(curvature_shapes(self.robot.bodies[j].arm, xs)),
                                 q[off:off + kq]))
        return ca.Function("y", [x, u, z], [ca.vertcat(*ys)])

    def steps(self, h: float, kinds: tuple):
        """The one-sample functions (compiled when COMPILE is on; kept per (h, kinds)):
        phi (x, u, z) -> (x after one sample, y at its start); step (x, Sx, Sz, u, z) ->
        the same with the forward sensitivities Sx = dx/dx0, Sz = dx/dz carried through
        (and those of y: Cy Sx, Cy Sz + dy/dz); y1 (x, u, z) -> (y, dy/dx, dy/dz)."""
        key = (h, kinds)
        if key in self._steps:
            return self._steps[key]
        nsub = max(1, int(math.ceil(h * self.omega_max / 1.0)))
        hs = h / nsub
        nx, nz = self.nx, self.z.numel()
        x, u, z = ca.SX.sym("x", nx), ca.SX.sym("u", self.N), ca.SX.sym("z", nz)
        y = self._outputs(kinds)(x, u, z)
        xe = x
        for _ in range(nsub):
            k1 = self.f(xe, u, z)
            k2 = self.f(xe + hs / 2 * k1, u, z)
            k3 = self.f(xe + hs / 2 * k2, u, z)
            k4 = self.f(xe + hs * k3, u, z)
            xe = xe + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        Sx, Sz = ca.SX.sym("Sx", nx, nx), ca.SX.sym("Sz", nx, nz)
        Ax, Az = ca.jacobian(xe, x), ca.jacobian(xe, z)
        Cx, Cz = ca.jacobian(y, x), ca.jacobian(y, z)
        phi = ca.Function("mg_idf_phi", [x, u, z], [xe, y])
        step = ca.Function("mg_idf_step", [x, Sx, Sz, u, z],
                           [xe, Ax @ Sx, Ax @ Sz + Az, y, Cx @ Sx, Cx @ Sz + Cz])
        y1 = ca.Function("mg_idf_y", [x, u, z], [y, Cx, Cz])
        out = tuple(_compiled(f) for f in (phi, step, y1))
        self._steps[key] = out
        return out

    def interval(self, s: int, h: float, kinds: tuple, deriv: bool) -> ca.Function:
        """Over s samples from x0 with the inputs U (N x s): (x0, U, z) -> (x after s
        samples, Y (ny x s) at the sample starts) and, with deriv, A = dx/dx0, B = dx/dz,
        YX (ny x nx s) and YZ (ny x nz s), the outputs' sensitivities per sample."""
        phi, step, _ = self.steps(h, kinds)
        nx, nz = self.nx, self.z.numel()
        x0, U, z = ca.MX.sym("x0", nx), ca.MX.sym("U", self.N, s), ca.MX.sym("z", nz)
        Z = ca.repmat(z, 1, s)
        if not deriv:
            X, Y = phi.mapaccum("acc", s)(x0, U, Z)
            return ca.Function("F", [x0, U, z], [X[:, -1], Y])
        X, SX_, SZ, Y, YX, YZ = step.mapaccum("acc", s, 3)(
            x0, ca.DM.eye(nx), ca.DM.zeros(nx, nz), U, Z)
        return ca.Function("G", [x0, U, z], [X[:, -1], Y, SX_[:, -nx:], SZ[:, -nz:], YX, YZ])


COMPILE = True     # the one-sample functions as C (CasADi's code generator, -O1, cached)


def _compiled(f: ca.Function) -> ca.Function:
    """f compiled into the build cache (the same machinery as `modelgen optimal`'s
    pieces), or f itself (CasADi's virtual machine, same values) when COMPILE is off,
    the function is too large or there is no working compiler."""
    if not COMPILE:
        return f
    from modelgen.studies.optimal import _compiled as compiled
    g = compiled(f)
    return f if g is None else g


class _SeriesProblem:
    """One record's multiple-shooting pieces: the nodes (one state per interval start and
    one at the last sample), the continuity defects and the weighted output residuals,
    evaluated for all intervals at once (the interval function mapped over them)."""

    def __init__(self, model: SeriesModel, rec: SeriesRecord, S: int):
        N, n = model.N, model.n
        K = rec.t.size
        h = float(rec.t[1] - rec.t[0])
        u = rec.tau
        if model.delay:
            u = np.vstack([u[:1], u[:-1]])
        self.rec, self.model = rec, model
        self.with_tip = rec.tip is not None
        self.kinds = ("theta",) + (("tip",) if self.with_tip else ()) + tuple(rec.columns)
        Y = np.hstack([rec.theta] + ([rec.tip] if self.with_tip else [])
                      + ([rec.extra] if rec.columns else []))
        self.sigma = np.array([max(noise_level(Y[:, j]), 1e-9 * (1 + np.ptp(Y[:, j])))
                               for j in range(Y.shape[1])])
        self.Y = Y
        self.ny = Y.shape[1]
        self.S = S
        nint, rem = divmod(K - 1, S)
        self.blocks = [S] * nint + ([rem] if rem else [])
        self.nodes = len(self.blocks) + 1
        self.u = u
        self.starts = np.cumsum([0] + self.blocks)[:-1]
        self.K = K
        # the interval groups: the nint full intervals mapped, the remainder alone
        self.groups = []
        if nint:
            F, G = (model.interval(S, h, self.kinds, d) for d in (False, True))
            self.groups.append((np.arange(nint), S, F.map(nint), G.map(nint),
                                ca.DM(u[:nint * S].T)))
        if rem:
            k0 = nint * S
            self.groups.append((np.array([nint]), rem, model.interval(rem, h, self.kinds,
                                                                         False),
                                model.interval(rem, h, self.kinds, True),
                                ca.DM(u[k0:k0 + rem].T)))
        self._G1 = {s: model.interval(s, h, self.kinds, True) for s in set(self.blocks)}
        self.y1 = model.steps(h, self.kinds)[2]
        self.wt = 1.0 / self.sigma
        # initial guess of the nodes: measured angles, their central-difference rates
        w = np.gradient(rec.theta, h, axis=0)
        self.guess = []
        for k in list(self.starts) + [K - 1]:
            x = np.zeros(model.nx)
            x[:N], x[n:n + N] = rec.theta[k], w[k]
            if model.lag:
                x[2 * n:] = u[k]
            self.guess.append(x)

    def evaluate(self, X: np.ndarray, z: np.ndarray, deriv: bool) -> dict:
        """At the nodes X (nx x nodes) and keys z: the weighted residuals r (sample-major,
        K ny), the continuity defects g (nx per interval) and, with deriv, per node the
        residual Jacobians C (in the node's state) and D (in z), per interval A and B (the
        defect's Jacobians in its start node and in z)."""
        nx, nz, ny = self.model.nx, z.size, self.ny
        r = np.empty(self.K * ny)
        g = np.empty(nx * (self.nodes - 1))
        out = {"r": r, "g": g}
        if deriv:
            A = np.empty((self.nodes - 1, nx, nx))
            B = np.empty((self.nodes - 1, nx, nz))
            C = [None] * self.nodes
            D = [None] * self.nodes
        zc = ca.DM(z)
        for js, s, F, G, U in self.groups:
            m = js.size
            res = (G if deriv else F)(ca.DM(X[:, js]), U, zc)
            xn = np.array(res[0]).reshape(nx, m)
            Yb = np.array(res[1]).reshape(ny, m, s).transpose(1, 2, 0)      # (m, s, ny)
            k0 = self.starts[js[0]]
            meas = self.Y[k0:k0 + m * s].reshape(m, s, ny)
            r[k0 * ny:(k0 + m * s) * ny] = ((Yb - meas) * self.wt).ravel()
            g[js[0] * nx:(js[-1] + 1) * nx] = (xn - X[:, js + 1]).T.ravel()
            if deriv:
                A[js] = np.array(res[2]).reshape(nx, m, nx).transpose(1, 0, 2)
                B[js] = np.array(res[3]).reshape(nx, m, nz).transpose(1, 0, 2)
                wt = np.tile(self.wt, s)[None, :, None]
                Cg = np.array(res[4]).reshape(ny, m, s, nx).transpose(1, 2, 0, 3).reshape(
                    m, s * ny, nx) * wt
                Dg = np.array(res[5]).reshape(ny, m, s, nz).transpose(1, 2, 0, 3).reshape(
                    m, s * ny, nz) * wt
                for i, j in enumerate(js):
                    C[j], D[j] = Cg[i], Dg[i]
        yl, Cl, Dl = (np.array(a, dtype=float) for a in
                      self.y1(X[:, -1], self.u[-1], zc))
        r[(self.K - 1) * ny:] = (yl.ravel() - self.Y[-1]) * self.wt
        if deriv:
            C[-1] = Cl.reshape(ny, nx) * self.wt[:, None]
            D[-1] = Dl.reshape(ny, nz) * self.wt[:, None]
            out.update(A=A, B=B, C=C, D=D)
        return out

    def sensitivities(self, x0: np.ndarray, z: np.ndarray):
        """Weighted residuals and their Jacobians in z and x0 by forward propagation
        (single shooting from x0: the multiple-shooting solution is continuous)."""
        nx, nz, ny = self.model.nx, z.size, self.ny
        r, Jz, Jx, traj = [], [], [], []
        x = np.asarray(x0, float)
        Sx, Sz = np.eye(nx), np.zeros((nx, nz))
        zc = ca.DM(z)
        for k0, s in zip(self.starts, self.blocks):
            res = self._G1[s](x, ca.DM(self.u[k0:k0 + s].T), zc)
            xn, Yb, A, B, YX, YZ = (np.array(a, dtype=float) for a in res)
            C = YX.reshape(ny, s, nx).transpose(1, 0, 2).reshape(s * ny, nx)
            D = YZ.reshape(ny, s, nz).transpose(1, 0, 2).reshape(s * ny, nz)
            w = np.tile(self.wt, s)
            Yv = Yb.T.reshape(-1)
            r.append((Yv - self.Y[k0:k0 + s].reshape(-1)) * w)
            Jx.append(w[:, None] * (C @ Sx))
            Jz.append(w[:, None] * (C @ Sz + D))
            traj.append(Yb.T)
            Sx, Sz = A @ Sx, A @ Sz + B
            x = xn.ravel()
        yl, Cl, Dl = (np.array(a, dtype=float) for a in self.y1(x, self.u[-1], zc))
        yl = yl.ravel()
        w = self.wt
        r.append((yl - self.Y[-1]) * w)
        Jx.append(w[:, None] * (Cl @ Sx))
        Jz.append(w[:, None] * (Cl @ Sz + Dl))
        traj.append(yl[None, :])
        return (np.concatenate(r), np.vstack(Jz), np.vstack(Jx), np.vstack(traj))


# ------------------------------------------------------------------ the fit

@dataclass
class Result:
    """What an identification found (see the module docstring for the definitions)."""
    robot: Robot                  # the nominal description
    fitted: Robot                 # with the estimates
    keys: list[str]
    nominal: np.ndarray
    estimate: np.ndarray
    se: np.ndarray                # standard errors (inf for an unidentifiable key)
    correlation: np.ndarray
    ci95: np.ndarray              # (n, 2)
    singular_values: np.ndarray
    inseparable: list[dict]       # {"singular_value", "combination": {key: weight}}
    residuals: list[dict]         # per record: source, measured, model, sigma, residual
    status: str
    iterations: int
    converged: bool
    dof: int
    s2: float
    cost: float
    params: list[Param] = field(default_factory=list, repr=False)

    @property
    def identifiable(self) -> bool:
        return not self.inseparable

    def summary(self) -> dict:
        """A JSON-able summary (the report's identify.json)."""
        return {"robot": self.robot.name, "status": self.status,
                "converged": self.converged, "iterations": self.iterations,
                "identifiable": self.identifiable, "dof": self.dof,
                "residual_variance": self.s2, "cost": self.cost,
                "parameters": [{"key": k, "unit": p.unit, "nominal": float(n),
                                "estimate": float(e), "se": _json_float(s),
                                "ci95": [_json_float(c) for c in ci]}
                               for k, p, n, e, s, ci in zip(self.keys, self.params,
                                                            self.nominal, self.estimate,
                                                            self.se, self.ci95)],
                "correlation": [[_json_float(x) for x in row] for row in self.correlation],
                "singular_values": self.singular_values.tolist(),
                "inseparable": self.inseparable,
                "records": [{k: (v.tolist() if isinstance(v, np.ndarray) else v)
                             for k, v in r.items()} for r in self.residuals]}


def _json_float(x):
    x = float(x)
    return x if math.isfinite(x) else None


class _Pattern:
    """A fixed sparsity pattern built from blocks of (row, col) indices (duplicates are
    summed; with triu only the upper triangle is kept), and the map from the blocks'
    values, concatenated in the same order, to its nonzeros."""

    def __init__(self, nrow: int, ncol: int, rows, cols, triu: bool = False):
        rows = np.concatenate([np.asarray(r, np.int64).ravel() for r in rows] or [[]])
        cols = np.concatenate([np.asarray(c, np.int64).ravel() for c in cols] or [[]])
        ok = rows <= cols if triu else np.ones(rows.size, bool)
        key = cols * nrow + rows
        uniq = np.unique(key[ok])
        self.slot = np.where(ok, np.searchsorted(uniq, key), uniq.size)
        self.nnz = uniq.size
        colind = np.searchsorted(uniq // nrow, np.arange(ncol + 1))
        self.sp = ca.Sparsity(nrow, ncol, colind.tolist(), (uniq % nrow).tolist())

    def values(self, parts) -> np.ndarray:
        v = np.concatenate([np.asarray(p, float).ravel() for p in parts] or [[]])
        return np.bincount(self.slot, weights=v, minlength=self.nnz + 1)[:self.nnz]


def _block(r0, c0, nr: int, nc: int):
    """Row and column indices of dense nr x nc blocks at (r0[i], c0[i]), C order."""
    r0, c0 = np.atleast_1d(r0), np.atleast_1d(c0)
    R = r0[:, None, None] + np.arange(nr)[None, :, None]
    C = c0[:, None, None] + np.arange(nc)[None, None, :]
    R, C = np.broadcast_arrays(R, C)
    return R.ravel(), C.ravel()


class _Evaluator:
    """The identification NLP in w = [z; nodes of record 1; ...]: the stacked weighted
    residuals r(w) (frequencies, then each record sample by sample), the continuity
    defects g(w), and at a point their exact first derivatives: the gradient J^T r of
    f = 1/2 |r|^2, the sparse Jacobian of g and the Gauss-Newton Hessian J^T J (upper
    triangle) assembled block by block from the intervals' sensitivities. Values are
    kept for the last few points (IPOPT asks for f, g and their derivatives at the same
    points)."""

    def __init__(self, n: int, freq_fn, problems):
        self.n, self.freq_fn, self.problems = n, freq_fn, problems
        self.xoff, self.goff = [], []
        nw, ng = n, 0
        for pb in problems:
            self.xoff.append(nw)
            self.goff.append(ng)
            nw += pb.model.nx * pb.nodes
            ng += pb.model.nx * (pb.nodes - 1)
        self.nw, self.ng = nw, ng
        jr, jc, hr, hc = [], [], [], []
        R, C = _block(0, 0, n, n)
        hr.append(R), hc.append(C)
        for pb, xo, go in zip(problems, self.xoff, self.goff):
            nx, J = pb.model.nx, pb.nodes - 1
            j = np.arange(J)
            for r0, c0, nc in ((go + j * nx, np.zeros(J, np.int64), n),
                               (go + j * nx, xo + j * nx, nx)):
                R, C = _block(r0, c0, nx, nc)
                jr.append(R), jc.append(C)
            jr.append((go + j[:, None] * nx + np.arange(nx)).ravel())
            jc.append((xo + (j[:, None] + 1) * nx + np.arange(nx)).ravel())
            k = np.arange(pb.nodes)
            for r0, c0, nr in ((np.zeros(k.size, np.int64), xo + k * nx, n),
                               (xo + k * nx, xo + k * nx, nx)):
                R, C = _block(r0, c0, nr, nx)
                hr.append(R), hc.append(C)
        self.jac_g = _Pattern(ng, nw, jr, jc)
        self.hess = _Pattern(nw, nw, hr, hc, triu=True)
        self._memo: dict = {}

    def _split(self, w):
        z = w[:self.n]
        return z, [w[xo:xo + pb.model.nx * pb.nodes].reshape(pb.nodes, pb.model.nx).T
                   for pb, xo in zip(self.problems, self.xoff)]

    def at(self, w: np.ndarray, deriv: bool) -> dict:
        key = w.tobytes()
        hit = self._memo.get(key)
        if hit is not None and (hit["deriv"] or not deriv):
            return hit
        if len(self._memo) > 8:
            self._memo.clear()
        with np.errstate(over="ignore", invalid="ignore"):   # a trial step that overflows
            res = self._at(w, deriv)                         # is refused by IPOPT
        self._memo[key] = res
        return res

    def _at(self, w: np.ndarray, deriv: bool) -> dict:
        z, Xs = self._split(w)
        r_f, J_f, _ = self.freq_fn(z)
        outs = [pb.evaluate(X, z, deriv) for pb, X in zip(self.problems, Xs)]
        r = np.concatenate([r_f] + [o["r"] for o in outs])
        g = np.concatenate([o["g"] for o in outs] or [np.zeros(0)])
        res = {"deriv": deriv, "f": 0.5 * float(r @ r), "g": g}
        if deriv:
            grad = np.zeros(self.nw)
            grad[:self.n] = J_f.T @ r_f
            Hzz = J_f.T @ J_f
            jparts, hparts = [], []
            for pb, o, xo in zip(self.problems, outs, self.xoff):
                nx, ny = pb.model.nx, pb.ny
                jparts += [o["B"], o["A"], -np.ones((pb.nodes - 1, nx))]
                HzX, HXX = [], []
                rows = list(pb.starts * ny) + [(pb.K - 1) * ny]
                lens = [s * ny for s in pb.blocks] + [ny]
                for k, (C, D) in enumerate(zip(o["C"], o["D"])):
                    rk = o["r"][rows[k]:rows[k] + lens[k]]
                    grad[:self.n] += D.T @ rk
                    grad[xo + k * nx:xo + (k + 1) * nx] = C.T @ rk
                    Hzz += D.T @ D
                    HzX.append(D.T @ C)
                    HXX.append(C.T @ C)
                hparts += [np.array(HzX), np.array(HXX)]
            res.update(grad=grad, jac_g=self.jac_g.values(jparts),
                       hess=self.hess.values([Hzz] + hparts))
        return res


class _NlpFunction(ca.Callback):
    """One function of the NLP for IPOPT, evaluated by an _Evaluator: f (w) -> 1/2 |r|^2
    (its Jacobian: grad (w, f) -> J^T r), g (w) -> the defects (its Jacobian, sparse:
    jac_g (w, g)), hess (w, lam_f) -> lam_f J^T J (upper triangle, sparse)."""

    def __init__(self, name: str, ev: _Evaluator, kind: str):
        ca.Callback.__init__(self)
        self.ev, self.kind = ev, kind
        self._keep = []
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 1 if self.kind in ("f", "g") else 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        if i == 0:
            return ca.Sparsity.dense(self.ev.nw, 1)
        return ca.Sparsity.dense(self.ev.ng if self.kind == "jac_g" else 1, 1)

    def get_sparsity_out(self, i):
        ev = self.ev
        return {"f": ca.Sparsity.dense(1, 1), "g": ca.Sparsity.dense(ev.ng, 1),
                "grad": ca.Sparsity.dense(1, ev.nw), "jac_g": ev.jac_g.sp,
                "hess": ev.hess.sp}[self.kind]

    def eval(self, args):
        w = np.array(args[0], dtype=float).ravel()
        v = self.ev.at(w, self.kind not in ("f", "g"))
        if self.kind == "f":
            return [ca.DM(v["f"])]
        if self.kind == "g":
            return [ca.DM(v["g"])]
        if self.kind == "grad":
            return [ca.DM(v["grad"].reshape(1, -1))]
        if self.kind == "jac_g":
            return [ca.DM(self.ev.jac_g.sp, v["jac_g"])]
        return [ca.DM(self.ev.hess.sp, float(args[1]) * v["hess"])]

    def has_jacobian(self):
        return self.kind in ("f", "g")

    def get_jacobian(self, name, inames, onames, opts):
        cb = _NlpFunction(name, self.ev, "grad" if self.kind == "f" else "jac_g")
        self._keep.append(cb)
        return cb

    def has_jac_sparsity(self, oind, iind):
        return self.kind == "g"

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.ev.jac_g.sp


def identify(robot: Robot, records, keys, *, tol: float = 1e-10, max_iter: int = 200,
             start=None, interval: int = 20) -> Result:
    """Fit the description keys `keys` of `robot` to measured records.

    robot: the nominal planar description (the fit starts from its values, or from the
    physical values `start`). records: FrequencyRecord (`read_frequencies`) and
    SeriesRecord (`read_series`) objects, any mix. keys: dotted keys (`parse_key`).
    interval: samples per multiple-shooting interval of the time series.
    Returns a Result, converged or not (check `result.converged`; `fitted_toml` refuses a
    fit that did not converge or is not identifiable). Raises IdentifyError for bad
    input: an unknown key, a key none of the records depends on, a key that is not affine
    in the model, a record that does not fit the robot.
    """
    params = parse_keys(robot, keys)
    records = list(records)
    if not records:
        raise IdentifyError("--data: no records")
    freq = [r for r in records if isinstance(r, FrequencyRecord)]
    series = [r for r in records if isinstance(r, SeriesRecord)]
    if len(freq) + len(series) != len(records):
        raise IdentifyError("records must be FrequencyRecord or SeriesRecord objects")
    if freq and robot.n_elastic == 0:
        raise IdentifyError(f"robot {robot.name!r} has no elastic coordinates: it has no "
                            "natural frequencies to fit")
    for rec in freq:
        if rec.config.size != robot.n_joints:
            raise IdentifyError(f"{rec.source}.config: expected {robot.n_joints} values")
        if rec.frequencies.size > robot.n_elastic:
            raise IdentifyError(f"{rec.source}.frequencies: more than the model's "
                                f"{robot.n_elastic} elastic frequencies")
    for rec in series:
        for c in rec.columns:
            if c not in tipacc_columns(robot) and curvature_column(robot, c, rec.source) is None:
                raise IdentifyError(f"{rec.source}: unknown column {c!r}")
        if rec.columns and (rec.extra is None or np.shape(rec.extra) != (rec.t.size,
                                                                         len(rec.columns))):
            raise IdentifyError(f"{rec.source}: expected {len(rec.columns)} more column(s) "
                                f"{', '.join(rec.columns)} of {rec.t.size} samples")
        if rec.tau.shape[1] != robot.n_joints or rec.theta.shape[1] != robot.n_joints:
            raise IdentifyError(f"{rec.source}: expected {robot.n_joints} torque and angle "
                                "columns")
    if not isinstance(interval, int) or interval < 1:
        raise IdentifyError(f"interval must be a positive integer, got {interval!r}")
    n = len(params)
    m = sum(int(r.frequencies.size) for r in freq) + sum(
        int(r.theta.size) + (0 if r.tip is None else int(np.asarray(r.tip).size))
        + (0 if r.extra is None else int(np.asarray(r.extra).size))
        for r in series)
    if n > m:        # more unknowns than residuals: nothing to fit, refused before IPOPT
        raise IdentifyError(f"--fit: {n} keys but the data give only {m} values")
    z0 = np.array([prm.z(prm.value) for prm in params]) if start is None else \
        np.array([prm.z(float(s)) for prm, s in zip(params, start)])

    # frequencies: numpy residuals and their eigenvalue-sensitivity Jacobian
    fmodel = None
    weights = [1.0 / r.sigma if r.sigma is not None else np.ones(r.frequencies.size)
               for r in freq]
    m_f = sum(r.frequencies.size for r in freq)
    if freq:
        fmodel = _affine_model(robot, params)
        for rec in freq:
            fmodel.check_affine(rec.config)

    def freq_fn(z):
        if not freq:
            return np.zeros(0), np.zeros((0, n)), []
        p = np.array([prm.p(zi) for prm, zi in zip(params, z)])
        try:
            out = [frequencies_and_sensitivities(fmodel, rec, p) for rec in freq]
        except (np.linalg.LinAlgError, FitFailed):
            return np.full(m_f, 1e10), np.zeros((m_f, n)), []
        r = np.concatenate([(w - rec.frequencies) * wt
                            for (w, _), rec, wt in zip(out, freq, weights)])
        J = np.vstack([wt[:, None] * dw for (_, dw), wt in zip(out, weights)])
        dpdz = np.array([prm.dp_dz(pi) for prm, pi in zip(params, p)])
        return r, J * dpdz[None, :], [w for w, _ in out]

    # time series: the model's ODE, multiple shooting
    problems = []
    if series:
        smodel = SeriesModel(robot, params)
        smodel.check_affine()
        problems = [_SeriesProblem(smodel, rec, interval) for rec in series]

    def all_sensitivities(z, x0s):
        """Stacked weighted residuals, Jacobian in z, Jacobian in the records' x0."""
        r_f, J_f, w_f = freq_fn(z)
        rs, Jzs, Jxs, trajs = [r_f], [J_f], [], []
        for pb, x0 in zip(problems, x0s):
            r, Jz, Jx, traj = pb.sensitivities(x0, z)
            rs.append(r)
            Jzs.append(Jz)
            Jxs.append(Jx)
            trajs.append(traj)
        m = sum(a.size for a in rs)
        Jx = np.zeros((m, sum(a.shape[1] for a in Jxs)))
        row, colx = r_f.size, 0
        for a in Jxs:
            Jx[row:row + a.shape[0], colx:colx + a.shape[1]] = a
            row, colx = row + a.shape[0], colx + a.shape[1]
        return np.concatenate(rs), np.vstack(Jzs), Jx, w_f, trajs

    # a key the data cannot reach: its sensitivity is zero at the start
    x0_guess = [pb.guess[0] for pb in problems]
    r0, Jz0, Jx0, _, _ = all_sensitivities(z0, x0_guess)
    Jred0 = _project_out(Jz0, Jx0)
    col = np.linalg.norm(Jz0, axis=0)
    scale = max(col.max(), 1e-300)
    for prm, c in zip(params, col):
        if c <= 1e-12 * scale:
            raise IdentifyError(f"--fit {prm.key}: the data cannot reach this parameter "
                                "(no measured quantity depends on it)")
    # combinations the data cannot separate: reported at the start, IPOPT not run (its
    # Gauss-Newton Hessian would be singular along them)
    rel = np.array([_rel(prm, prm.p(zi)) / prm.dp_dz(prm.p(zi)) for prm, zi in zip(params, z0)])
    sv0 = np.linalg.svd(Jred0 * rel[None, :], compute_uv=False)
    if sv0.size < n or sv0[-1] <= RANK_TOL * sv0[0]:
        return _result(robot, params, z0, x0_guess, all_sensitivities, freq, weights,
                       problems, "Not_Identifiable", 0, False)

    ev = _Evaluator(n, freq_fn, problems)
    w0 = np.concatenate([z0] + [np.concatenate(pb.guess) for pb in problems])
    lb = [prm.z_bounds[0] for prm in params] + [-np.inf] * (ev.nw - n)
    ub = [prm.z_bounds[1] for prm in params] + [np.inf] * (ev.nw - n)
    wv = ca.MX.sym("w", ev.nw)
    fcb = _NlpFunction("identify_f", ev, "f")
    nlp = {"x": wv, "f": fcb(wv)}
    keep = [fcb]                      # CasADi holds callbacks by reference only
    if ev.ng:
        gcb = _NlpFunction("identify_g", ev, "g")
        nlp["g"] = gcb(wv)
        keep.append(gcb)
    # the Gauss-Newton Hessian of the Lagrangian, J^T J of the stacked residuals (the
    # constraints' curvature dropped): positive semidefinite, cheap, and the right
    # model of a small-residual least-squares problem
    hcb = _NlpFunction("identify_h", ev, "hess")
    keep.append(hcb)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ev.ng)
    hess = ca.Function("nlp_hess_l", [wv, ca.MX.sym("p", 0), lam_f, lam_g], [hcb(wv, lam_f)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    opts = {"ipopt.tol": tol, "ipopt.max_iter": max_iter, "ipopt.print_level": 0,
            "print_time": False, "ipopt.sb": "yes", "ipopt.acceptable_iter": 0,
            "show_eval_warnings": False,   # a trial step that overflows: IPOPT backs off
            "hess_lag": hess}
    solver = ca.nlpsol("identify", "ipopt", nlp, opts)
    args = {"x0": w0, "lbx": lb, "ubx": ub}
    if ev.ng:
        args["lbg"] = args["ubg"] = 0
    sol = solver(**args)
    del keep
    stats = solver.stats()
    status = stats.get("return_status", "unknown")
    converged = bool(stats.get("success")) and status == "Solve_Succeeded"
    wsol = np.array(sol["x"]).ravel()
    # IPOPT may end a bound's relaxation (1e-8) outside it: the estimate is the bound
    z = np.array([min(max(zi, prm.z_bounds[0]), prm.z_bounds[1])
                  for zi, prm in zip(wsol[:n], params)])
    x0s = [wsol[off:off + pb.model.nx] for pb, off in zip(problems, ev.xoff)]
    return _result(robot, params, z, x0s, all_sensitivities, freq, weights, problems,
                   status, int(stats.get("iter_count", -1)), converged)


def _rel(prm: Param, p: float) -> float:
    """The scale of a change of a key in the identifiability analysis: its value for a
    key fitted in log form (relative changes), its fixed scale for one fitted in scaled
    form (a friction coefficient near 0 is not thereby unidentifiable)."""
    return p if prm.log else prm.scale


def _project_out(Jz: np.ndarray, Jx: np.ndarray) -> np.ndarray:
    """Jz with the directions the nuisance columns Jx explain removed (the Jacobian of
    the residuals in z once the records' initial states are fitted too)."""
    if Jx.shape[1] == 0:
        return Jz
    Q, R = np.linalg.qr(Jx)
    keep = np.abs(np.diag(R)) > 1e-12 * max(np.abs(np.diag(R)).max(), 1e-300)
    Q = Q[:, keep]
    return Jz - Q @ (Q.T @ Jz)


_MODELS: dict = {}


def _affine_model(robot: Robot, params: list[Param]) -> AffineModel:
    """AffineModel per (robot, keys), kept for repeated fits (a Monte Carlo study)."""
    key = (robot, tuple(p.key for p in params))
    if key not in _MODELS:
        if len(_MODELS) > 16:
            _MODELS.clear()
        _MODELS[key] = AffineModel(robot, params)
    return _MODELS[key]


def _result(robot, params, z, x0s, all_sensitivities, freq, weights, problems, status,
            iterations, converged) -> Result:
    from scipy.special import stdtrit     # Student's t quantile (scipy.stats is slow to import)

    n = len(params)
    p = np.array([prm.p(zi) for prm, zi in zip(params, z)])
    r, Jz, Jx, ws, trajs = all_sensitivities(z, x0s)
    dpdz = np.array([prm.dp_dz(pi) for prm, pi in zip(params, p)])
    Jp = Jz / dpdz[None, :]
    m = r.size
    dof = m - n - Jx.shape[1]
    cost = float(r @ r)
    all_sigma = not problems and all(rec.sigma is not None for rec in freq)
    if dof > 0:
        s2 = cost / dof
        q = float(stdtrit(dof, 0.975))
    elif all_sigma:
        s2, q = 1.0, 1.959963984540054
    else:
        s2, q = float("nan"), float("nan")
    # identifiability: the sensitivity to relative changes, initial states projected out
    Jred = _project_out(Jp, Jx)
    rel = np.array([_rel(prm, pi) for prm, pi in zip(params, p)])
    U, sv, Vt = np.linalg.svd(Jred * rel[None, :], full_matrices=True)
    sv_full = np.concatenate([sv, np.zeros(max(0, n - sv.size))])
    inseparable = []
    for i in range(n):
        if sv_full[i] <= RANK_TOL * max(sv_full[0], 1e-300):
            v = Vt[i]
            v = v / v[np.argmax(np.abs(v))]
            inseparable.append({"singular_value": float(sv_full[i]),
                                "combination": {prm.key: round(float(c), 6)
                                                for prm, c in zip(params, v)
                                                if abs(c) > 1e-6}})
    H = Jred.T @ Jred          # the Gauss-Newton Hessian with the initial states eliminated
    if inseparable:
        se = np.full(n, np.inf)
        null = np.array([[prm.key in d["combination"] for prm in params]
                         for d in inseparable]).any(axis=0)
        keep = ~null
        if keep.any():
            Ck = s2 * np.linalg.inv(H[np.ix_(keep, keep)])
            se[keep] = np.sqrt(np.diag(Ck))
        corr = np.full((n, n), np.nan)
        np.fill_diagonal(corr, 1.0)
    else:
        C = s2 * np.linalg.inv(H)
        se = np.sqrt(np.diag(C))
        corr = C / np.outer(se, se)
    ci = np.stack([p - q * se, p + q * se], axis=1)
    residuals = []
    for rec, w, wt in zip(freq, ws, weights):
        residuals.append({"kind": "frequencies", "source": rec.source, "config": rec.config,
                          "joints": rec.joints, "measured": rec.frequencies, "model": w,
                          "sigma": rec.sigma if rec.sigma is not None else None,
                          "weighted_residual": (w - rec.frequencies) * wt})
    for pb, traj in zip(problems, trajs):
        residuals.append({"kind": "series", "source": pb.rec.source, "t": pb.rec.t,
                          "measured": pb.Y, "model": traj, "sigma": pb.sigma,
                          "columns": series_columns(robot)[0][1 + robot.n_joints:]
                          + (series_columns(robot)[1] if pb.with_tip else [])
                          + list(pb.rec.columns)})
    return Result(robot=robot, fitted=with_values(robot, params, p),
                  keys=[prm.key for prm in params], nominal=np.array([x.value for x in params]),
                  estimate=p, se=se, correlation=corr, ci95=ci, singular_values=sv_full,
                  inseparable=inseparable, residuals=residuals, status=status,
                  iterations=iterations, converged=converged, dof=dof, s2=s2, cost=cost,
                  params=params)


# ------------------------------------------------------------------ the fitted description

def _source_data(robot: Robot) -> dict:
    try:
        return tomllib.loads(Path(robot.source).read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise IdentifyError(f"{robot.source}: cannot re-read the description to write the "
                            f"fitted one: {e}") from None


def fitted_data(result: Result) -> dict:
    """The nominal description's TOML data with the fitted keys replaced."""
    data = _source_data(result.robot)
    rob = result.robot
    data["name"] = rob.name                         # --name, --modes, --rigid as run
    if rob.rigid:
        data["rigid"] = True
    for b, raw in zip(rob.bodies, data["body"]):
        if b.arm is not None:
            raw["arm"]["modes"] = b.arm.modes
    for prm, v in zip(result.params, result.estimate):
        v = float(v)
        if prm.part in ("payload", "damping", "actuator"):
            data.setdefault(prm.part, {})[prm.field] = v
        else:
            b = data["body"][prm.body]
            if prm.part is None:
                b["armature"] = v
            else:
                b.setdefault(prm.part, {})[prm.field] = v
    return data


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write the non-finite number {v!r}")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}"
                                for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_value(k)


def dumps_toml(data: dict, header: str = "") -> str:
    """A description dict as TOML: scalars, then [table]s, then [[array]]s of tables
    (nested tables inline). Enough for every description; `tomllib.loads` reads it back."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    later = []
    for k, v in data.items():
        if isinstance(v, dict):
            later += ["", f"[{_toml_key(k)}]"] + [f"{_toml_key(a)} = {_toml_value(b)}"
                                                 for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for it in v:
                later += ["", f"[[{_toml_key(k)}]]"] + [f"{_toml_key(a)} = {_toml_value(b)}"
                                                       for a, b in it.items()]
        else:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    lines += later
    return "\n".join(lines) + "\n"


def fitted_toml(result: Result, header: str = "") -> str:
    """The fitted description as TOML text; checked to load and give back the estimates.

    Raises FitFailed for a fit that did not converge or is not identifiable, and when the
    fitted values do not make a valid description (SpecError's message)."""
    if not result.identifiable:
        combos = "; ".join(", ".join(f"{w:+g} {k}" for k, w in d["combination"].items())
                           for d in result.inseparable)
        raise FitFailed("the data cannot separate these combinations of the fitted keys "
                        f"(relative changes): {combos}; no fitted description written",
                        result)
    if not result.converged:
        raise FitFailed(f"the fit did not converge (IPOPT: {result.status}); "
                        "no fitted description written", result)
    text = dumps_toml(fitted_data(result), header)
    try:
        back = parse(tomllib.loads(text), "<fitted>")
    except SpecError as e:
        raise FitFailed(f"the fitted values do not make a valid description: {e}",
                        result) from None
    got = [prm_value(back, prm) for prm in result.params]
    if not np.allclose(got, result.estimate, rtol=1e-15, atol=0):
        raise FitFailed("the fitted description does not round-trip", result)
    return text


def prm_value(robot: Robot, prm: Param) -> float:
    """The value of a key in a robot (the inverse of `with_values`)."""
    if prm.part == "payload":
        return getattr(robot.payload, prm.field)
    if prm.part == "damping":
        return getattr(robot.damping, prm.field)
    if prm.part == "actuator":
        return robot.actuator.bandwidth
    b = robot.bodies[prm.body]
    if prm.part == "friction":
        fr = b.friction or Friction()
        v = getattr(fr, prm.field)
        return fr.coulomb if v is None else v
    return b.armature if prm.part is None else getattr(getattr(b, prm.part), prm.field)


# ------------------------------------------------------------------ the report

def table(result: Result) -> str:
    """The estimates, standard errors, 95 % intervals, correlations and singular values
    as text (what `modelgen identify` prints)."""
    lines = [f"{result.robot.name}: {len(result.keys)} key(s), IPOPT {result.status} in "
             f"{result.iterations} iterations; {result.dof} residual degrees of freedom, "
             f"residual variance {result.s2:.4g}",
             f"  {'key':<26} {'nominal':>13} {'estimate':>13} {'SE':>11} "
             f"{'95 % interval':>27}  unit"]
    for k, prm, n0, e, s, ci in zip(result.keys, result.params, result.nominal,
                                    result.estimate, result.se, result.ci95):
        iv = f"[{ci[0]:.6g}, {ci[1]:.6g}]" if math.isfinite(s) else "unidentifiable"
        lines.append(f"  {k:<26} {n0:>13.6g} {e:>13.6g} {s:>11.3g} {iv:>27}  {prm.unit}")
    if len(result.keys) > 1:
        lines.append("  correlation:")
        for k, row in zip(result.keys, result.correlation):
            lines.append(f"    {k:<26} " + " ".join(
                f"{x:>7.3f}" if np.isfinite(x) else f"{'-':>7}" for x in row))
    lines.append("  singular values of the scaled sensitivity matrix: "
                 + ", ".join(f"{v:.3g}" for v in result.singular_values))
    for d in result.inseparable:
        combo = " ".join(f"{w:+.3g} {k}" for k, w in d["combination"].items())
        lines.append(f"  NOT IDENTIFIABLE: the data cannot separate {combo} "
                     f"(relative changes; singular value {d['singular_value']:.2g})")
    return "\n".join(lines)


def write_report(result: Result, out_dir) -> list[Path]:
    """identify.json (the summary) and residual plots (PNG) into out_dir, atomically."""
    import json

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from modelgen.studies.output import staged

    out_dir = Path(out_dir)
    names = []
    with staged(out_dir) as tmp:
        (tmp / "identify.json").write_text(json.dumps(result.summary(), indent=2) + "\n")
        names.append("identify.json")
        fr = [r for r in result.residuals if r["kind"] == "frequencies"]
        if fr:
            fig, ax = plt.subplots(figsize=(7, 4))
            for i, r in enumerate(fr):
                k = np.arange(1, len(r["measured"]) + 1)
                rel = (np.asarray(r["model"]) - r["measured"]) / r["measured"]
                ax.plot(k + 0.05 * i, rel * 100, "o", label=r["source"])
            ax.axhline(0, color="k", lw=0.5)
            ax.set_xlabel("mode")
            ax.set_ylabel("(model - measured) / measured [%]")
            ax.set_title(f"{result.robot.name}: frequency residuals after the fit")
            ax.legend(fontsize=7)
            fig.tight_layout()
            fig.savefig(tmp / "residuals_frequencies.png", dpi=110)
            plt.close(fig)
            names.append("residuals_frequencies.png")
        for i, r in enumerate(x for x in result.residuals if x["kind"] == "series"):
            cols = r["columns"]
            fig, axes = plt.subplots(len(cols), 1, figsize=(8, 2.2 * len(cols)),
                                     sharex=True, squeeze=False)
            res = np.asarray(r["model"]) - np.asarray(r["measured"])
            for j, (ax, c) in enumerate(zip(axes[:, 0], cols)):
                ax.plot(r["t"], res[:, j], lw=0.6)
                ax.axhline(2 * r["sigma"][j], color="r", lw=0.5, ls="--")
                ax.axhline(-2 * r["sigma"][j], color="r", lw=0.5, ls="--")
                ax.set_ylabel(f"{c} model - measured")
            axes[-1, 0].set_xlabel("t [s]")
            axes[0, 0].set_title(f"{Path(r['source']).name}: output residuals "
                                 "(dashed: +-2 sigma of the noise)")
            fig.tight_layout()
            name = f"residuals_series_{i + 1}.png"
            fig.savefig(tmp / name, dpi=110)
            plt.close(fig)
            names.append(name)
    return [out_dir / n for n in names]
