"""Desired tip trajectories, sampled at the controller period T_s (docs/theory.md sections 6 and 9).

Every generator returns a `Trajectory`: t (K,) with t_k = t_0 + k T_s, and the desired
tip output p_d, its velocity pd_d and acceleration pdd_d, each (K, n_out). It unpacks
as ``t, p, pd, pdd = traj``. Derivatives are analytic for the bundled manoeuvres.

Bundled manoeuvres (registry `MANOEUVRES`, `get(name, robot, Ts)`):

* ``line`` (thesis-3dof, pose output): [0.904, 0.668, 0] -> [0.904, 0, 0] (m, m, rad),
  quintic in t_f = 1.5 s, held to T = 2.5 s; elbow branch theta_2 < 0.
* ``slew`` (pose output): [0.3, 0.67, 2.36] -> [0.9, 0, 0], 1.5 s, T = 2.5 s;
  elbow branch theta_2 < 0.
* ``circle`` (pose output): 400 mm diameter, three turns, orientation held at phi = 0.
  Choice made here (the thesis' figure did not survive): centre c = [0.904, 0.334] m
  (the midpoint of the line manoeuvre), radius r = 0.2 m, start at the top of the circle
  (polar angle beta_0 = pi/2, i.e. [0.904, 0.534]) and run counter-clockwise. The polar
  angle is beta(t) = beta_0 + s(t) with the angular *speed*

      s'(t) = w_c * S((t) / t_a)                    accelerating turn,  0 <= t <= t_a
      s'(t) = w_c                                   middle turn,        t_a <= t <= t_a + t_c
      s'(t) = w_c * (1 - S((t - t_a - t_c) / t_a))  decelerating turn

  with S the quintic smoothstep 10x^3 - 15x^4 + 6x^5 (integral 1/2 over [0, 1]),
  t_c = 3 s for the constant-speed turn, so w_c = 2 pi / 3 rad/s, and t_a = 4 pi / w_c
  = 6 s so each blend covers exactly one turn (w_c t_a / 2 = 2 pi). Angular speed,
  acceleration and jerk are continuous (S' and S'' vanish at both ends), and tip
  velocity and acceleration are zero at the start and at the end. The circle ends at its
  start point at t = 15 s and is held to T = 16 s. Reachability on the theta_2 < 0
  branch: the wrist (0.175 m behind the payload centroid) stays between 0.60 m and
  1.002 m from the shoulder (L1 + L2 = 1.011 m), |theta_2| >= 0.27 rad
  (checked against the rigid IK by `get`, and in tests/test_refsim.py).
* ``single-link-slew`` (angle output): 0 -> 1.5 rad, 1.5 s quintic, T = 2.5 s.

`from_csv(path, Ts)` reads a user trajectory (see its docstring for the format).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from modelgen.description.inputs import ANGLE_MAX

# ---------------------------------------------------------------- the container


@dataclass
class Trajectory:
    t: np.ndarray          # (K,)
    p: np.ndarray          # (K, n_out)
    pd: np.ndarray         # (K, n_out)
    pdd: np.ndarray        # (K, n_out)
    Ts: float
    name: str = ""
    branch: float = 1.0    # suggested elbow branch for the rigid IK (sign of theta_2)
    fn: Callable | None = field(default=None, repr=False)   # exact (p, pd, pdd)(t) if known

    def __iter__(self):
        return iter((self.t, self.p, self.pd, self.pdd))

    @property
    def n_out(self) -> int:
        return self.p.shape[1]

    @property
    def T(self) -> float:
        """The duration t_end - t_0 (a CSV's time stamps may start anywhere)."""
        return float(self.t[-1] - self.t[0])

    def at(self, t):
        """Exact (p, pd, pdd) at arbitrary times t (bundled manoeuvres only)."""
        if self.fn is None:
            raise ValueError(f"trajectory {self.name!r} is sampled data only")
        return self.fn(np.atleast_1d(np.asarray(t, dtype=float)))


def _grid(T: float, Ts: float) -> np.ndarray:
    if not (Ts > 0 and math.isfinite(Ts)):
        raise ValueError(f"Ts must be a positive finite number, got {Ts!r}")
    if not (T >= 0 and math.isfinite(T)):
        raise ValueError(f"T must be a non-negative finite number, got {T!r}")
    K = int(round(T / Ts)) + 1
    if abs((K - 1) * Ts - T) > 1e-9 * max(T, Ts):
        raise ValueError(f"T = {T!r} s is not a whole number of samples Ts = {Ts!r} s")
    return np.arange(K) * Ts


# ---------------------------------------------------------------- quintic

def smoothstep(x):
    """S(x) = 10x^3 - 15x^4 + 6x^5 on x clipped to [0, 1], and dS/dx, d2S/dx2."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    s = x**3 * (10 - 15 * x + 6 * x * x)
    ds = 30 * x * x * (1 - x) ** 2
    dds = 60 * x * (1 - x) * (1 - 2 * x)
    return s, ds, dds


def _quintic_fn(p_s, p_f, t_f):
    p_s, p_f = np.atleast_1d(np.asarray(p_s, float)), np.atleast_1d(np.asarray(p_f, float))
    if p_s.shape != p_f.shape or p_s.ndim != 1:
        raise ValueError(f"p_s and p_f must be vectors of one length, got {p_s.shape} "
                         f"and {p_f.shape}")
    if not (t_f > 0 and math.isfinite(t_f)):
        raise ValueError(f"t_f must be positive, got {t_f!r}")
    dp = p_f - p_s

    def fn(t):
        s, ds, dds = smoothstep(t / t_f)
        return (p_s + np.outer(s, dp), np.outer(ds / t_f, dp), np.outer(dds / t_f**2, dp))
    return fn


def quintic(p_s, p_f, t_f: float, T: float, Ts: float, name: str = "quintic",
            branch: float = 1.0) -> Trajectory:
    """Point-to-point quintic p_s -> p_f in t_f, held at p_f until T (thesis section 6.1)."""
    fn = _quintic_fn(p_s, p_f, t_f)
    t = _grid(T, Ts)
    return Trajectory(t, *fn(t), Ts=Ts, name=name, branch=branch, fn=fn)


# ---------------------------------------------------------------- circle

CIRCLE_CENTRE = (0.904, 0.334)
CIRCLE_RADIUS = 0.2
CIRCLE_PHI = 0.0
CIRCLE_BETA0 = math.pi / 2
CIRCLE_TC = 3.0


def circle_angle(t, t_c: float = CIRCLE_TC, turns_blend: float = 1.0):
    """Travelled polar angle s(t) and its first two derivatives (see module docstring)."""
    t = np.asarray(t, dtype=float)
    wc = 2 * math.pi / t_c
    ta = 2 * (2 * math.pi * turns_blend) / wc   # w_c t_a / 2 = one blend's angle
    t2, t3 = ta + t_c, 2 * ta + t_c
    s = np.empty_like(t)
    sd = np.empty_like(t)
    sdd = np.empty_like(t)
    # the integral of S: I(x) = 5/2 x^4 - 3 x^5 + x^6, I(1) = 1/2
    integ = lambda x: x**4 * (2.5 - 3 * x + x * x)
    a = t <= ta
    x = np.clip(t / ta, 0, 1)
    S, dS, _ = smoothstep(x)
    s[a], sd[a], sdd[a] = (wc * ta * integ(x))[a], (wc * S)[a], (wc * dS / ta)[a]
    b = (t > ta) & (t <= t2)
    s[b], sd[b], sdd[b] = wc * ta / 2 + wc * (t[b] - ta), wc, 0.0
    c = t > t2
    x = np.clip((t - t2) / ta, 0, 1)
    S, dS, _ = smoothstep(x)
    s_c = wc * ta / 2 + wc * t_c + wc * ta * (x - integ(x))
    s[c], sd[c], sdd[c] = s_c[c], (wc * (1 - S))[c], (-wc * dS / ta)[c]
    return s, sd, sdd, t3


def _circle_fn(centre=CIRCLE_CENTRE, radius=CIRCLE_RADIUS, phi=CIRCLE_PHI,
               beta0=CIRCLE_BETA0, t_c=CIRCLE_TC):
    cx, cy = centre

    def fn(t):
        s, sd, sdd, _ = circle_angle(t, t_c)
        b = beta0 + s
        cb, sb = np.cos(b), np.sin(b)
        p = np.column_stack([cx + radius * cb, cy + radius * sb, np.full_like(b, phi)])
        pd = np.column_stack([-radius * sd * sb, radius * sd * cb, np.zeros_like(b)])
        pdd = np.column_stack([-radius * (sdd * sb + sd * sd * cb),
                               radius * (sdd * cb - sd * sd * sb), np.zeros_like(b)])
        return p, pd, pdd
    return fn


def circle(Ts: float, T: float | None = None, **kw) -> Trajectory:
    fn = _circle_fn(**kw)
    t_end = circle_angle(0.0, kw.get("t_c", CIRCLE_TC))[3]
    t = _grid(t_end + 1.0 if T is None else T, Ts)
    return Trajectory(t, *fn(t), Ts=Ts, name="circle", branch=-1.0, fn=fn)


# ---------------------------------------------------------------- registry

@dataclass(frozen=True)
class Manoeuvre:
    name: str
    n_out: int
    make: Callable[[float], Trajectory]
    description: str
    robot: str            # the robot it was designed for


MANOEUVRES: dict[str, Manoeuvre] = {m.name: m for m in (
    Manoeuvre("line", 3, lambda Ts: quintic([0.904, 0.668, 0.0], [0.904, 0.0, 0.0], 1.5, 2.5,
                                            Ts, "line", -1.0),
              "straight line [0.904, 0.668, 0] -> [0.904, 0, 0], quintic 1.5 s, T = 2.5 s",
              "thesis-3dof"),
    Manoeuvre("slew", 3, lambda Ts: quintic([0.3, 0.67, 2.36], [0.9, 0.0, 0.0], 1.5, 2.5,
                                            Ts, "slew", -1.0),
              "slew [0.3, 0.67, 2.36] -> [0.9, 0, 0], quintic 1.5 s, T = 2.5 s",
              "thesis-3dof"),
    Manoeuvre("circle", 3, lambda Ts: circle(Ts),
              "circle, 400 mm diameter about [0.904, 0.334], phi = 0, three turns "
              "(6 s accelerating, 3 s constant, 6 s decelerating), T = 16 s", "thesis-3dof"),
    Manoeuvre("single-link-slew", 1,
              lambda Ts: quintic([0.0], [1.5], 1.5, 2.5, Ts, "single-link-slew", 1.0),
              "tip angle 0 -> 1.5 rad, quintic 1.5 s, T = 2.5 s", "single-link"),
    Manoeuvre("vertical-reach", 2,
              lambda Ts: quintic([0.9, -0.5], [0.6, 0.7], 1.5, 2.5, Ts, "vertical-reach",
                                 1.0),
              "tip [0.9, -0.5] -> [0.6, 0.7] m against gravity, quintic 1.5 s, T = 2.5 s",
              "vertical-2link"),
)}


def get(name: str, robot=None, Ts: float = 1e-3, check_reach: bool = True) -> Trajectory:
    """A bundled manoeuvre sampled at Ts; checks it suits `robot` (n_out, reachability)."""
    if name not in MANOEUVRES:
        raise ValueError(f"unknown manoeuvre {name!r} (bundled: {', '.join(MANOEUVRES)})")
    m = MANOEUVRES[name]
    if robot is not None and robot.n_out != m.n_out:
        raise ValueError(f"manoeuvre {name!r} has {m.n_out} output coordinate(s) "
                         f"(designed for {m.robot}) but robot {robot.name!r} has "
                         f"n_out = {robot.n_out} ({robot.output} output)")
    traj = m.make(Ts)
    if robot is not None and check_reach:
        check_reachable(robot, traj)
    return traj


def check_reachable(robot, traj: Trajectory) -> None:
    """Raise kinematics.Unreachable (a ValueError) if a sample is outside the rigid
    workspace: by the closed-form IK where the robot has one, else by the exact
    workspace (annulus) test of kinematics.reach_violation."""
    from modelgen.planar.kinematics import (Unreachable, _closed_form_fn, has_closed_form,
                                            reach_violation)
    if not has_closed_form(robot):
        bad = reach_violation(robot, traj.p)
        if bad is not None:
            k, why = bad
            raise Unreachable(f"manoeuvre {traj.name!r}: sample {k} (t = {traj.t[k]:g} s, "
                              f"p = {traj.p[k].tolist()}) is outside the workspace of "
                              f"{robot.name!r}: {why}")
        return
    # the closed-form IK alone (the generated rigid_ik is built from the same
    # expressions): no derivation of the model's other functions for this check
    ik = _closed_form_fn(robot)
    K = traj.t.size
    _, ok = ik.map(K)(traj.p.T, np.full((1, K), traj.branch))
    ok = np.asarray(ok).ravel()
    if not np.all(ok == 1):
        k = int(np.argmin(ok == 1))
        raise Unreachable(f"manoeuvre {traj.name!r}: sample {k} (t = {traj.t[k]:g} s, "
                          f"p = {traj.p[k].tolist()}) is outside the workspace of "
                          f"{robot.name!r}")


# ---------------------------------------------------------------- CSV

def from_csv(path, Ts: float, n_out: int | None = None, rtol: float = 1e-6,
             angles=()) -> Trajectory:
    """A user trajectory from a CSV file of tip samples.

    Format: a header line, then one sample per line, comma separated. The header is
    either ``t,p1,...,pn,pd1,...,pdn,pdd1,...,pdn`` (positions, velocities and
    accelerations) or ``t,p1,...,pn`` (positions only). Blank lines and lines starting
    with ``#`` are ignored (before and after the header). Units: s and the robot's
    output units (m, rad).

    Validation (every error is a ValueError naming the file, the line and, where it
    applies, the column number and name): the header's names and count; every row has as
    many fields as the header; every value is a finite number; the positions that are
    angles (`angles`: 0-based output rows, the robot's output type) are within
    +-ANGLE_MAX (1000 rad, the range of every angle input); t is strictly increasing
    and sampled uniformly at Ts: every t_k must be within rtol * Ts of t_0 + k Ts. There
    is **no resampling**: data at another rate is rejected with the line where it
    deviates, so the runtime always sees the user's own samples. The returned t is the
    exact grid t_0 + k Ts.

    Positions only: the derivatives are computed by finite differences, second order
    everywhere: central differences (p_{k+1} - p_{k-1}) / 2Ts and
    (p_{k+1} - 2 p_k + p_{k-1}) / Ts^2 inside, the one-sided second-order formulas at
    the two ends. Exact for quadratics; no filtering, so the samples must be smooth
    (measurement noise is amplified by 1/Ts and 1/Ts^2). At least 4 samples are needed.
    """
    path = Path(path)
    src = str(path)
    if not (Ts > 0 and math.isfinite(Ts)):
        raise ValueError(f"{src}: Ts must be a positive finite number, got {Ts!r}")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ValueError(f"{src}: cannot read: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{src}: not UTF-8 text: {e}") from None

    rows = []   # (line number, fields)
    for lineno, fields in _csv_lines(text):
        rows.append((lineno, fields))
    if not rows:
        raise ValueError(f"{src}: empty file (expected a header t,p1,...)")
    hline, header = rows[0]
    header = [h.strip() for h in header]
    ncol = len(header)

    def bad_header(msg):
        raise ValueError(f"{src}: line {hline}: bad header {','.join(header)!r}: {msg}; "
                         f"expected t,p1..pn[,pd1..pdn,pdd1..pdn]")
    if header[0] != "t":
        bad_header(f"column 1 is {header[0]!r}, must be 't'")
    full = any(h.startswith("pd") for h in header)
    if full and (ncol - 1) % 3:
        bad_header(f"{ncol} columns: with derivatives the header needs 1 + 3n columns")
    n = (ncol - 1) // 3 if full else ncol - 1
    if n < 1:
        bad_header("no position column")
    expect = ["t"] + [f"p{i + 1}" for i in range(n)]
    if full:
        expect += [f"pd{i + 1}" for i in range(n)] + [f"pdd{i + 1}" for i in range(n)]
    for j, (got, want) in enumerate(zip(header, expect)):
        if got != want:
            bad_header(f"column {j + 1} is {got!r}, expected {want!r}")
    if n_out is not None and n != n_out:
        bad_header(f"{n} output coordinate(s), the robot has n_out = {n_out}")

    angle_cols = {int(a) for a in angles if 0 <= int(a) < n}
    data = np.empty((len(rows) - 1, ncol))
    for i, (lineno, fields) in enumerate(rows[1:]):
        if len(fields) != ncol:
            raise ValueError(f"{src}: line {lineno}: {len(fields)} field(s), the header has "
                             f"{ncol} ({','.join(header)})")
        for j, f in enumerate(fields):
            try:
                v = float(f)
            except ValueError:
                raise ValueError(f"{src}: line {lineno}, column {j + 1} ({header[j]}): "
                                 f"not a number: {f.strip()!r}") from None
            if not math.isfinite(v):
                raise ValueError(f"{src}: line {lineno}, column {j + 1} ({header[j]}): "
                                 f"not finite: {f.strip()!r}")
            if j - 1 in angle_cols and abs(v) > ANGLE_MAX:
                raise ValueError(f"{src}: line {lineno}, column {j + 1} ({header[j]}): "
                                 f"{f.strip()} rad is not an angle a manoeuvre can have "
                                 f"(|angle| <= {ANGLE_MAX:g} rad)")
            data[i, j] = v
    K = data.shape[0]
    need = 2 if full else 4
    if K < need:
        raise ValueError(f"{src}: {K} sample(s); at least {need} are needed"
                         + ("" if full else " to differentiate positions"))
    t = data[:, 0]
    lines = [ln for ln, _ in rows[1:]]
    for k in range(1, K):
        if not t[k] > t[k - 1]:
            raise ValueError(f"{src}: line {lines[k]}, column 1 (t): t = {float(t[k])!r} does "
                             f"not increase (previous sample t = {float(t[k - 1])!r})")
    grid = t[0] + np.arange(K) * Ts
    dev = np.abs(t - grid)
    if np.any(dev > rtol * Ts):
        k = int(np.argmax(dev > rtol * Ts))
        raise ValueError(f"{src}: line {lines[k]}, column 1 (t): t = {float(t[k])!r} is off "
                         f"the uniform grid t_0 + k*Ts = {float(grid[k])!r} (Ts = {float(Ts)!r} s, sample "
                         f"k = {k}); resample the file at Ts (no resampling is done)")
    p = data[:, 1:1 + n]
    if full:
        pd, pdd = data[:, 1 + n:1 + 2 * n], data[:, 1 + 2 * n:]
    else:
        pd, pdd = differentiate(p, Ts)
    return Trajectory(grid, p.copy(), pd.copy(), pdd.copy(), Ts=Ts, name=path.stem)


def differentiate(p: np.ndarray, Ts: float):
    """Second-order finite-difference first and second derivatives along axis 0."""
    p = np.asarray(p, dtype=float)
    pd = np.gradient(p, Ts, axis=0, edge_order=2)
    pdd = np.empty_like(p)
    pdd[1:-1] = (p[2:] - 2 * p[1:-1] + p[:-2]) / Ts**2
    pdd[0] = (2 * p[0] - 5 * p[1] + 4 * p[2] - p[3]) / Ts**2
    pdd[-1] = (2 * p[-1] - 5 * p[-2] + 4 * p[-3] - p[-4]) / Ts**2
    return pd, pdd


def _csv_lines(text: str):
    """(1-based line number, fields) of the non-blank, non-comment lines."""
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        yield lineno, next(csv.reader([line]))


def to_csv(traj: Trajectory, path, derivatives: bool = True) -> None:
    """Write a trajectory in the format `from_csv` reads (round-trip precision)."""
    n = traj.n_out
    cols = ["t"] + [f"p{i + 1}" for i in range(n)]
    arrs = [traj.t[:, None], traj.p]
    if derivatives:
        cols += [f"pd{i + 1}" for i in range(n)] + [f"pdd{i + 1}" for i in range(n)]
        arrs += [traj.pd, traj.pdd]
    data = np.hstack(arrs)
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(cols) + "\n")
        for row in data:
            f.write(",".join(repr(float(v)) for v in row) + "\n")
