"""What every check of the compiled C shares: the result and mismatch records, the
relative-error collector, the sampled states and torques (used by checks/harness.py and
checks/forward.py, which import this module and not each other)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from modelgen.description.spec import Robot
from modelgen.planar.chain import derive
from modelgen.planar.functions import functions

U = float(np.finfo(float).eps)   # 2.2e-16: twice the unit roundoff, a conservative u
H = 1e-6                         # the step of every central difference below, at most
WH = 1e-4                        # and at most WH / omega along a fast direction (_step)
MAX_KEPT = 5                     # mismatches kept per check; the rest are only counted
_SHOW = 36                       # arrays up to this size are printed whole


def _fmt(a) -> str:
    """An array at round-trip precision, summarised (corners only) beyond _SHOW entries."""
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        return str(a)
    return np.array2string(a, precision=17, separator=",", threshold=_SHOW, edgeitems=2,
                           max_line_width=120)


@dataclass(repr=False)
class Mismatch:
    """One failing comparison. str() and repr() stay bounded for large matrices: whole
    arrays up to 36 entries, else their corners, and always the entry that failed worst."""
    check: str
    function: str
    inputs: dict
    expected: object
    got: object
    error: float
    tol: float
    index: tuple | None = None   # the entry with the largest error / tolerance

    def __str__(self):
        ins = ", ".join(f"{k}={_fmt(v)}" for k, v in self.inputs.items())
        at = ""
        if self.index is not None:
            e, g = np.asarray(self.expected), np.asarray(self.got)
            try:
                at = (f"\n  worst entry {tuple(int(i) for i in self.index)}: expected "
                      f"{float(e[self.index])!r}, got {float(g.reshape(e.shape)[self.index])!r}")
            except (IndexError, ValueError, TypeError):
                at = ""
        return (f"MISMATCH [{self.check}] {self.function}({ins}):\n"
                f"  expected {_fmt(self.expected)}\n"
                f"  got      {_fmt(self.got)}{at}\n"
                f"  relative error {self.error:.3g} > tolerance {self.tol:.3g}")

    __repr__ = __str__


@dataclass
class CheckResult:
    """One check over all samples. `worst` and `tol` are the error and the tolerance of
    the comparison with the largest error / tolerance ratio, so ok <=> worst <= tol even
    where the tolerance differs from sample to sample or from entry to entry."""
    name: str
    worst: float
    tol: float
    detail: str = ""
    mismatches: list = field(default_factory=list)   # the first MAX_KEPT
    failed: int = 0                                  # every failing comparison
    skipped: bool = False    # the comparison did not happen (detail says why): no pass

    @classmethod
    def skip(cls, name: str, reason: str) -> "CheckResult":
        """A reference that could not be run: neither passed nor failed."""
        return cls(name, 0.0, 0.0, f"skipped: {reason}", skipped=True)

    @property
    def status(self) -> str:
        """"skipped", "passed" or "failed" (a skipped check is never a pass)."""
        return "skipped" if self.skipped else "passed" if self.ok else "failed"

    def add(self, m: Mismatch):
        self.failed += 1
        if len(self.mismatches) < MAX_KEPT:
            self.mismatches.append(m)

    @property
    def n_failed(self) -> int:
        return max(self.failed, len(self.mismatches))

    @property
    def ratio(self) -> float:
        """worst / tol (0 for an exact match, inf for any error against tolerance 0)."""
        if self.worst == 0:
            return 0.0
        return self.worst / self.tol if self.tol > 0 else float("inf")

    @property
    def ok(self):
        """Nothing failed (True for a skipped check: it does not fail a run; count passes
        with `status`, `summary`)."""
        return not self.n_failed and self.worst <= self.tol

    def line(self) -> str:
        """The one-line report of `modelgen check`: "ok" always means worst <= the
        tolerance printed next to it; a skipped check says so and why."""
        if self.skipped:
            return f"skip {self.name}: {self.detail}"
        return (f"{'ok  ' if self.ok else 'FAIL'} {self.name}: worst {self.worst:.3g} "
                f"(tolerance {self.tol:.3g}, error/tolerance {self.ratio:.2g})"
                f"{'; ' + self.detail if self.detail else ''}")


def summary(name: str, results) -> str:
    """"NAME: P passed, F failed[, S skipped]": skipped checks are counted apart."""
    st = [r.status for r in results]
    sk = st.count("skipped")
    return (f"{name}: {st.count('passed')} passed, {st.count('failed')} failed"
            + (f", {sk} skipped" if sk else ""))


def as_json(name: str, results) -> dict:
    """The results machine-readable: every check with its status, and the counts."""
    st = [r.status for r in results]
    return {"robot": name, "passed": st.count("passed"), "failed": st.count("failed"),
            "skipped": st.count("skipped"),
            "checks": [{"name": r.name, "status": r.status, "worst": r.worst, "tol": r.tol,
                        "detail": r.detail, "mismatches": r.n_failed} for r in results]}


def _rel(a, b, scale=None) -> np.ndarray:
    """|a - b| entry by entry over max |b| (or over `scale`, the size of what cancels in
    b); inf everywhere when shapes differ or anything is not finite."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size == b.size:
        a = a.reshape(b.shape)   # (1, 1) matrices of one-joint robots come back as (1,)
    if a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return np.full(max(b.size, 1), np.inf)
    s = np.max(np.abs(b), initial=0.0) if scale is None else scale
    d = np.abs(a - b)
    return d / s if s > 0 else d


class _Collector:
    def __init__(self, name, tol, detail=""):
        self.res = CheckResult(name, 0.0, tol, detail)
        self.ratio = 0.0

    def compare(self, fn, inputs, expected, got, tol=None, scale=None):
        """Relative error of `got` against `expected`; `tol` a number or one per entry."""
        tol = self.res.tol if tol is None else tol
        err = _rel(got, expected, scale)
        tols = np.broadcast_to(np.asarray(tol, float), err.shape) if np.ndim(tol) else \
            np.full(err.shape, float(tol))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(err == 0, 0.0, err / tols)
        ratio = np.where(np.isnan(ratio), np.inf, ratio)   # a NaN tolerance fails
        k = int(np.argmax(ratio)) if ratio.size else 0
        r, e, t = (float(ratio.flat[k]), float(err.flat[k]), float(tols.flat[k])) \
            if ratio.size else (0.0, 0.0, float(np.min(tols, initial=0.0)))
        if r > self.ratio:
            self.ratio, self.res.worst, self.res.tol = r, e, t
        if not r <= 1:
            idx = np.unravel_index(k, err.shape) if err.shape == np.shape(expected) else None
            self.res.add(Mismatch(self.res.name, fn, inputs, expected, got, e, t, idx))


def samples(robot: Robot, count: int, seed: int = 0):
    """Random (q, qd): joints over the circle at up to 2 rad/s, elastic coordinates of
    realistic size. The elastic coordinates are mass-normalised, so a fixed range means
    metres of deflection on a gram-light arm and nothing on a heavy one; instead each
    carries at most the energy E = 1/2 (2 rad/s)^2 max_i M_ii of the joint motion:
    1/2 K_jj q_j^2 <= E and 1/2 M_jj qd_j^2 <= E (M at the sampled joint angles,
    q_e = 0), within the former fixed ranges |q_j| <= 0.02, |qd_j| <= 1."""
    rng = np.random.default_rng(seed)
    N, n = robot.n_joints, robot.n_q
    mass = next(g.fn for g in functions(robot) if g.slot == "mass")
    Kd = np.diag(derive(robot).K)[N:]
    for _ in range(count):
        th, ue = rng.uniform(-np.pi, np.pi, N), rng.uniform(-1, 1, n - N)
        thd, ude = rng.uniform(-2, 2, N), rng.uniform(-1, 1, n - N)
        qa, qda = np.full(n - N, 0.02), np.ones(n - N)
        if n > N:
            Md = np.diag(np.array(mass(np.concatenate([th, np.zeros(n - N)]))))
            E = 0.5 * 4.0 * Md[:N].max()
            qa = np.minimum(qa, np.sqrt(2 * E / Kd))
            qda = np.minimum(qda, np.sqrt(2 * E / Md[N:]))
        yield np.concatenate([th, qa * ue]), np.concatenate([thd, qda * ude])


def sample_torque(robot: Robot, q) -> np.ndarray:
    """A joint torque for the forward-dynamics checks at q, deterministic in q: M_ii(q)
    times an acceleration of at most 5 rad/s^2 (sign and size vary with q)."""
    N = robot.n_joints
    mass = next(g.fn for g in functions(robot) if g.slot == "mass")
    Mq = np.diag(np.array(mass(q)))[:N]
    return Mq * 5.0 * np.sin(7.0 * np.asarray(q[:N], float) + np.arange(1, N + 1))
