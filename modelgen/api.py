"""The public Python API (`import modelgen as mg`), docs/python.md.

    >>> import modelgen as mg
    >>> robot = mg.load("thesis-3dof")
    >>> robot.n_joints, robot.n_elastic, robot.n_out
    (3, 4, 3)

`load` reads a description the way the CLI's ROBOT argument does; `build` compiles its
generated C (cached on disk like the CLI's builds) and returns a `Model` whose methods
take NumPy arrays, one state or a batch with a leading axis; `simulate`, `modes` and
`stability` run the studies the commands run and return result objects with
`.to_pandas()` and `.plot()`. The command line is a layer over these same functions.

Errors are exceptions with the CLI's messages: `InputError` (a ValueError) for a bad
argument, `modelgen.description.spec.SpecError` for a bad description, `BuildError`
for a compiler failure, `RuntimeError` for a C runtime status. A wrong-shape array
names the shape it should have; nothing is broadcast silently.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence, Union

import numpy as np

from modelgen.description import inputs, spec
from modelgen.description.spec import Robot, SpecError
from modelgen.description.urdf import RigidArm
from modelgen.emit.folder import OutputError
from modelgen.native.build import BuildError

if TYPE_CHECKING:                      # optional: pandas and matplotlib are imported lazily
    from modelgen.studies.identify import FitFailed
    import pandas
    from matplotlib.figure import Figure

__all__ = ["load", "build", "Model", "simulate", "modes", "stability", "identify",
           "IdentificationResult", "SimulationResult", "ControlResult", "ModesResult", "StabilityResult",
           "StabilityMapResult", "InputError", "SpecError", "BuildError", "FitFailed", "OutputError"]

Description = Union[Robot, RigidArm]
RobotRef = Union[str, Path, Robot, RigidArm]


def __getattr__(name: str):
    # FitFailed (identify's fit did not converge, a RuntimeError) lives with the fit;
    # imported on first use so that `import modelgen.api` does not load CasADi
    if name == "FitFailed":
        from modelgen.studies.identify import FitFailed
        return FitFailed
    raise AttributeError(f"module 'modelgen.api' has no attribute {name!r}")


class InputError(inputs.InputError, ValueError):
    """A value given to the API (or an option of the CLI) is wrong; str() names the
    argument (by its CLI option) and the value. The CLI prints it and exits with 2 (it is
    the CLI's description.inputs.InputError, and a ValueError)."""


# ------------------------------------------------------------------ descriptions

def load(robot: str | Path, *, modes: int | None = None, rigid: bool = False,
         name: str | None = None, end: str | None = None,
         lock: Sequence[str] | None = None, balance_inertia: bool = False,
         flexible: bool = False) -> Description:
    """A robot description, read as the CLI reads its ROBOT argument.

    robot: a bundled name (`modelgen list`: "thesis-3dof", "single-link", "clamped-beam",
    "dd-arm", "ur5", "panda"), a TOML description or a URDF file. Planar TOML robots take
    `modes` (assumed modes per flexible arm, 1 ... spec.MAX_MODES), `rigid` (the
    equivalent rigid robot, q_e = 0) and `name`; URDF arms take `end` (the end link),
    `lock` (joints locked at 0), `balance_inertia` (principal moments that break the
    triangle inequality replaced by the nearest valid ones) and `name`. Returns a planar
    `Robot` or a `RigidArm`. (The CLI's ROBOT argument and its options are read by this
    function.) `flexible=True` also returns a three-dimensional arm with flexible links
    (a `FlexArm`, docs/flexible_urdf.md) for the callers that take one; otherwise it is
    refused.

        >>> mg.load("thesis-3dof", modes=1).n_elastic
        2
        >>> mg.load("thesis-3dof", end="tip")
        Traceback (most recent call last):
        ...
        modelgen.description.spec.SpecError: thesis-3dof: --end/--lock: apply to URDF arms only
    """
    from modelgen.description import formats
    from modelgen.description.names import c_prefix
    if name is not None:
        try:
            c_prefix(name)
        except ValueError as e:
            raise InputError(f"--name: {e}") from None
    if modes is not None and (isinstance(modes, bool) or not isinstance(modes, (int, np.integer))
                              or not 1 <= modes <= spec.MAX_MODES):
        raise InputError(f"--modes: must be between 1 and {spec.MAX_MODES}, got {modes!r}")
    if not isinstance(robot, (str, Path)):
        raise InputError(f"ROBOT: a bundled name, a TOML or a URDF path, got {robot!r}")
    if not str(robot).strip():
        raise InputError("ROBOT: an empty name; give a bundled robot (modelgen list), a TOML "
                         "description or a URDF file")
    robot = str(robot)
    fmt = formats.find(robot)
    if fmt.model == "flexible-spatial":
        arm = fmt.load(robot, end=end, name=name)   # its own errors first, naming file and key
        if not flexible:
            raise SpecError(robot, "", "a three-dimensional arm with flexible links (URDF + "
                            "[[flexible]]): read by modelgen.description.flexurdf and modelled "
                            "by modelgen.spatial.flexible; only `modelgen modes`, `generate` "
                            "and `check` take it yet")
        for flag, val in (("--modes", modes), ("--rigid", rigid or None),
                          ("--lock", lock or None), ("--balance-inertia", balance_inertia or None)):
            if val is not None:
                raise SpecError(robot, flag, "does not apply to an arm with flexible links "
                                "(its modes are the [[flexible]] tables' modes)")
        return arm
    if fmt.model == "spatial":
        for flag, val in (("--modes", modes), ("--rigid", rigid or None)):
            if val is not None:
                raise SpecError(robot, flag, "does not apply to a rigid "
                                f"{fmt.name.upper()} arm (it has no elastic coordinates)")
        if isinstance(lock, str):
            lock = [lock]                  # one joint name, not its letters
        kw = {"end": end, "lock": tuple(lock or ())}
        if balance_inertia:
            kw["balance_inertia"] = True
        if name is not None:
            kw["name"] = name
        return fmt.load(robot, **{k: v for k, v in kw.items() if k in fmt.options})
    if end or lock:
        raise SpecError(robot, "--end/--lock", "apply to URDF arms only")
    if balance_inertia:
        raise SpecError(robot, "--balance-inertia", "applies to URDF arms only")
    r = fmt.load(robot)
    if name is not None:
        r = replace(r, name=name)
    if modes is not None:
        if rigid or r.rigid:
            raise InputError(f"--modes: {'--rigid asks for' if rigid else r.name + ' is'} "
                             "the equivalent rigid robot, which has no elastic coordinates")
        if all(b.arm is None for b in r.bodies):
            raise InputError(f"--modes: {r.name} has no flexible arm to give modes to")
        r = r.with_modes(modes)
    if rigid:
        r = r.as_rigid()
    return r


def _described(robot: RobotRef) -> Description:
    return robot if isinstance(robot, (Robot, RigidArm)) else load(robot)


def _planar(robot: RobotRef, command: str) -> Robot:
    r = _described(robot)
    if isinstance(r, RigidArm):
        where = str(robot) if isinstance(robot, (str, Path)) else str(r.source)
        raise SpecError(where, command, "applies to planar flexible robots "
                        "(TOML descriptions), not to rigid URDF arms")
    return r


# ------------------------------------------------------------------ argument checks

def vector(values, n: int, option: str, what: str) -> list[float] | None:
    """A vector argument with exactly n finite entries (None passes), else InputError
    naming the option (the CLI's check of --kp, --config, --theta0, ...)."""
    if values is None:
        return None
    _real(values, option, f"{n} {what} (shape ({n},))")
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{option}: needs {n} {what}, got {values!r}") from None
    a = a.reshape(-1) if a.ndim == 0 else a
    if a.ndim != 1:
        raise InputError(f"{option}: needs {n} {what} (shape ({n},)), got shape {a.shape}")
    if a.size != n:
        shown = " ".join(f"{v:g}" for v in a.ravel())
        raise InputError(f"{option}: needs {n} {what}, got {a.size} ({shown})")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{option}: must be finite numbers, got {a.tolist()}")
    return a.tolist()


def _real(values, option: str, expected: str) -> None:
    """Refuse a complex or boolean array (numpy would cast it to float silently)."""
    kind = np.asarray(values).dtype.kind if not isinstance(values, (str, bytes)) else "U"
    if kind in "bc":
        name = "complex" if kind == "c" else "boolean"
        raise InputError(f"{option}: needs real numbers, {expected}; got a {name} array")


def number(value, option: str, *, lo: float = -math.inf, positive: bool = False) -> float:
    """A finite number >= lo (> 0 with positive), else InputError naming the option."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{option}: not a number: {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{option}: must be a finite number, got {value!r}")
    if positive and not v > 0:
        raise InputError(f"{option}: must be > 0, got {value!r}")
    if v < lo:
        raise InputError(f"{option}: must be >= {lo:g}, got {value!r}")
    return v


def noise_settings(noise: float, seed: int | None) -> dict:
    """noise and seed checked as `simulate --noise/--seed` checks them: noise a standard
    deviation of at most 1 rad, a seed only with noise > 0."""
    from modelgen.description.inputs import RUN_INPUTS
    noise = RUN_INPUTS["noise"].check(noise)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
                or not 0 <= seed < 2 ** 64:
            raise InputError(f"--seed: must be an integer in 0 ... 2^64-1, got {seed!r}")
        if not noise > 0:
            raise InputError(f"--seed {seed}: applies with --noise > 0 (the noise it seeds)")
    return {"noise": noise, "seed": 0 if seed is None else int(seed)}


def _lambda_keyword(kw: dict) -> dict:
    """The run input `lambda` is a Python keyword: a call spells it lambda_ (the one
    place where Python's spelling differs from the run-input table's)."""
    if "lambda_" in kw:
        if "lambda" in kw:
            raise InputError("lambda_ and lambda both given: lambda_ is lambda")
        kw = {("lambda" if k == "lambda_" else k): v for k, v in kw.items()}
    return kw


def _ff_params(params: dict) -> dict:
    """Feedforward parameters given as keywords (names of native.feedforward.PARAMS:
    mu, lambda, damping, zeta, joint_damping, sigma_min, delta, ...); an unknown keyword is
    refused with the list of known ones."""
    from modelgen.native.feedforward import PARAMS
    params = _lambda_keyword(params)
    for k in params:
        if k not in PARAMS:
            raise InputError(f"unknown keyword {k!r} (feedforward parameters: "
                             f"{', '.join(PARAMS)})")
    return {k: params.get(k) for k in PARAMS}


# ------------------------------------------------------------------ compiled models

@dataclass(frozen=True)
class _Arg:
    name: str
    size: int
    unit: str


class Model:
    """A compiled model: the generated C of one description, loaded through ctypes.

    Every method takes NumPy arrays: one state (q of shape (n_q,)) or a batch with a
    leading axis (q of shape (B, n_q), evaluated in one C call); all inputs of a call
    are single states or batches of the same B, never mixed. Units are SI: joint angles
    rad (planar q = [theta; q_e]: q_e the elastic coordinates, the arms' deflection
    u(x) = psi(x)^T q_e in m), rates per second, torques N m.

    Attributes: robot (the description), n_q, n_joints (actuated joints), n_out (planar
    output size; 3 for a URDF arm's end position), c (the ctypes model: `call`, `bind`,
    `batch` of every generated function, including those without a method here).
    """

    def __init__(self, robot: Description, c):
        self.robot, self.c = robot, c
        self.spatial = isinstance(robot, RigidArm)
        if self.spatial:
            self.n_q = self.n_joints = robot.n
            self.n_out = 3
        else:
            self.n_q, self.n_joints, self.n_out = robot.n_q, robot.n_joints, robot.n_out
        n, N = self.n_q, self.n_joints
        q = _Arg("q", n, "rad" if self.spatial else "rad and m")
        qd = _Arg("qd", n, "rad/s" if self.spatial else "rad/s and m/s")
        tau = _Arg("tau", N, "N m")
        self._args = {"mass": (q,), "bias": (q, qd), "fk": (q,), "jac": (q,),
                      "fd": (q, qd, tau), "fd_derivs": (q, qd, tau)}

    def __repr__(self) -> str:
        kind = "URDF arm" if self.spatial else "planar"
        return f"<modelgen.Model {self.robot.name} ({kind}, n_q = {self.n_q})>"

    # -------------------------------------------------------------- evaluation
    def _inputs(self, slot: str, what: str, args) -> tuple[list[np.ndarray], int | None]:
        spec_ = self._args[slot]
        arrays, B, first = [], None, None
        for a_spec, x in zip(spec_, args):
            _real(x, f"{what}: {a_spec.name}",
                  f"shape ({a_spec.size},) or (B, {a_spec.size}) [{a_spec.unit}]")
            try:
                a = np.asarray(x, dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"{what}: {a_spec.name} must be an array of numbers of "
                                 f"shape ({a_spec.size},) or (B, {a_spec.size}), got "
                                 f"{type(x).__name__}") from None
            if a.ndim == 1 and a.shape[0] == a_spec.size:
                b = None
            elif a.ndim == 2 and a.shape[1] == a_spec.size:
                b = a.shape[0]
            else:
                raise InputError(f"{what}: {a_spec.name} must have shape ({a_spec.size},) or "
                                 f"(B, {a_spec.size}) [{a_spec.unit}], got shape {a.shape}")
            if first is None:
                B, first = b, a_spec.name
            elif b != B:
                one = lambda v, s: f"({s},)" if v is None else f"({v}, {s})"
                raise InputError(f"{what}: {a_spec.name} has shape {one(b, a_spec.size)} but "
                                 f"{first} has shape {one(B, spec_[0].size)}; give every input "
                                 "as one state, or every input with the same leading axis B "
                                 "(nothing is broadcast)")
            if not np.isfinite(a).all():
                bad = np.argwhere(~np.isfinite(a))
                raise InputError(f"{what}: {a_spec.name} has a non-finite entry at index "
                                 f"{tuple(int(i) for i in bad[0])}")
            if a_spec.name == "q":
                angles = a[..., :self.n_joints]
                if angles.size and np.abs(angles).max() > inputs.ANGLE_MAX:
                    raise InputError(f"{what}: q holds a joint angle of "
                                     f"{float(np.abs(angles).max()):g} rad, not a joint "
                                     f"configuration (|theta| <= {inputs.ANGLE_MAX:g})")
            arrays.append(a)
        return arrays, B

    def _eval(self, slot: str, what: str, *args):
        if len(args) != len(self._args[slot]):
            raise InputError(f"{what}: takes {len(self._args[slot])} arrays "
                             f"({', '.join(a.name for a in self._args[slot])}), got {len(args)}")
        arrays, B = self._inputs(slot, what, args)
        if not self.c.has(slot):
            raise InputError(f"{what}: the model {self.robot.name} has no {slot} function")
        if B == 0:
            shapes = self.c.shapes[slot]
            out = [np.empty((0,) + tuple(s)) for s in shapes]
            return out[0] if len(out) == 1 else tuple(out)
        out = self.c.call(slot, *arrays) if B is None else \
            self.c.batch(slot, *[np.ascontiguousarray(a) for a in arrays])
        for o in (out if isinstance(out, tuple) else (out,)):
            if not np.all(np.isfinite(o)):
                sizes = ", ".join(f"max |{s.name}| = {float(np.abs(a).max()) if a.size else 0:g}"
                                  f" {s.unit}" for s, a in zip(self._args[slot], arrays))
                raise InputError(f"{what}: the result is not finite for these inputs "
                                 f"({sizes}): an input is too large for double precision")
        return out

    def mass(self, q) -> np.ndarray:
        """M(q), the mass matrix [kg m^2 and mixed SI]: (n_q, n_q), or (B, n_q, n_q)
        for q of shape (B, n_q).

            >>> model = mg.build("single-link")
            >>> M = model.mass(np.zeros(model.n_q)); M.shape == (model.n_q, model.n_q)
            True
            >>> bool(np.allclose(M, M.T))
            True
        """
        return self._eval("mass", "mass(q)", q)

    def bias(self, q, qd) -> np.ndarray:
        """h(q, qd): the Coriolis and centrifugal forces C(q, qd) qd [N m, N], plus the
        gravity forces g(q) for a planar description with [gravity]: (n_q,) or
        (B, n_q). (For a URDF arm without gravity: model.c.call("nle", q, qd) adds it.)"""
        return self._eval("bias", "bias(q, qd)", q, qd)

    def fk(self, q):
        """Forward kinematics. Planar: the output p(q) ([x, y, phi] in m, m, rad for a
        pose; [x, y] in m for a position; [angle] in rad): (n_out,) or (B, n_out). URDF
        arm: (position (3,) in m, rotation matrix (3, 3)) of the end frame in the world
        (with B: (B, 3) and (B, 3, 3))."""
        return self._eval("fk", "fk(q)", q)

    def jacobian(self, q) -> np.ndarray:
        """J(q) = dp/dq. Planar: (n_out, n_q); URDF arm: (6, n) with rows [linear;
        angular] in world axes. With B states: (B, ...) of those."""
        return self._eval("jac", "jacobian(q)", q)

    def fd(self, q, qd, tau) -> np.ndarray:
        """Forward dynamics qdd = M^-1 (tau_full - h - K q - D qd) (planar; tau acts on
        the n_joints joints) or M^-1 (tau - h - g) (URDF arm): (n_q,) or (B, n_q) in
        rad/s^2 (and m/s^2 for the elastic coordinates). tau: (n_joints,) in N m.

            >>> model = mg.build("single-link")
            >>> q, qd = np.zeros(model.n_q), np.zeros(model.n_q)
            >>> tau = np.ones(model.n_joints)
            >>> a = model.fd(q, qd, tau)
            >>> tau_full = np.r_[tau, np.zeros(model.n_q - model.n_joints)]
            >>> bool(np.allclose(model.mass(q) @ a, tau_full))
            True
        """
        return self._eval("fd", "fd(q, qd, tau)", q, qd, tau)

    def fd_derivs(self, q, qd, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(qdd, dqdd/dq, dqdd/dqd, dqdd/dtau): the forward dynamics and its Jacobians,
        shapes (n_q,), (n_q, n_q), (n_q, n_q), (n_q, n_joints) (with B states a leading
        B axis on each); units those of fd divided by the input's."""
        return self._eval("fd_derivs", "fd_derivs(q, qd, tau)", q, qd, tau)


_MODELS: dict[str, Model] = {}


def build(robot: RobotRef, **options) -> Model:
    """The compiled model of a description (a name or path is `load`ed with `options`).

    The C is generated and compiled once and kept in the build cache ($MODELGEN_CACHE,
    else ~/.cache/modelgen/build) keyed by the description, modelgen's sources and the
    compiler flags, as the CLI's builds are; a second `build` of the same description
    (in this process or another) skips code generation and compilation.

        >>> model = mg.build("thesis-3dof")
        >>> model
        <modelgen.Model thesis-3dof (planar, n_q = 7)>
    """
    from modelgen.native.build import build_with_runtime
    from modelgen.native.cabi import CModel, RigidCModel
    if options and isinstance(robot, (Robot, RigidArm)):
        raise InputError(f"build: options {sorted(options)} apply when loading a name or "
                         "path; this description is already loaded")
    r = robot if isinstance(robot, (Robot, RigidArm)) else load(robot, **options)
    key = repr(r)
    hit = _MODELS.get(key)
    if hit is not None:
        return hit
    if isinstance(r, RigidArm):
        from modelgen.emit import spatial as emit_spatial
        lib = build_with_runtime(lambda: emit_spatial.render(r), r.cname, ("mg_batch.c",),
                                 "the model library")
        m = Model(r, RigidCModel(lib, r))
    else:
        from modelgen.emit import planar as emit_planar
        lib = build_with_runtime(lambda: emit_planar.render(r), r.cname, ("mg_batch.c",),
                                 "the model library", key=key)
        m = Model(r, CModel(lib, r))
    _MODELS[key] = m
    return m


# ------------------------------------------------------------------ results

class _Result:
    """Common to the result objects: `to_pandas()` (pandas is imported when called:
    `pip install modelgen[pandas]`) and `plot()` (a matplotlib Figure)."""

    def _frame(self, columns: dict, units: dict) -> "pandas.DataFrame":
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas() needs pandas: pip install 'modelgen[pandas]' "
                              "(or pip install pandas)") from None
        df = pd.DataFrame(columns)
        df.attrs["units"] = units
        return df


def _pyplot():
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        import sys
        if "matplotlib.pyplot" not in sys.modules:
            matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


@dataclass
class SimulationResult(_Result):
    """A planar manoeuvre (`simulate`): the inverse model's own tip p_ff and the
    feedforward inside the PD loop around the simulated plant.

    Arrays (one row per controller tick of Ts): t [s]; p_d (desired tip), p_ff (the
    inverse model's tip), p_tip (closed loop) in the output's units (m, rad);
    tau_ff, tau [N m]; theta_d, theta [rad]; q (the plant's coordinates). metrics:
    {"feedforward": ..., "closed_loop": ...} with Linf, L2 [unit s^1/2], final (per
    output coordinate) and tau_peak [N m]. raw: the studies.simulate.Result.
    """
    raw: Any
    robot: Robot = field(init=False)

    def __post_init__(self):
        self.robot = self.raw.robot

    t = property(lambda self: self.raw.traj.t)
    p_d = property(lambda self: self.raw.traj.p)
    p_ff = property(lambda self: self.raw.out["p_ff"])
    p_tip = property(lambda self: self.raw.out["p_tip"])
    tau_ff = property(lambda self: self.raw.out["tau_ff"])
    tau = property(lambda self: self.raw.out["tau"])
    theta_d = property(lambda self: self.raw.out["theta_d"])
    theta = property(lambda self: self.raw.out["q"][:, :self.robot.n_joints])
    q = property(lambda self: self.raw.out["q"])
    theta0 = property(lambda self: self.raw.theta0)
    params = property(lambda self: dict(self.raw.params))

    @property
    def metrics(self) -> dict:
        return {"feedforward": self.raw.ff_metrics, "closed_loop": self.raw.cl_metrics}

    def table(self) -> str:
        """The CLI's report (thesis Table 6.8 layout)."""
        from modelgen.studies.simulate import table
        return table(self.raw)

    def as_json(self) -> dict:
        """The CLI's --json document."""
        from modelgen.studies.simulate import as_json
        return as_json(self.raw)

    def to_pandas(self) -> "pandas.DataFrame":
        """Tidy time series: one row per controller tick, one column per quantity (the
        columns of `simulate --out`'s timeseries.csv: t, x_d, y_d, ..., x_tip, tau_ff_1,
        tau_1, theta_d_1, theta_1, deflection_1 ...); units in df.attrs["units"].

            >>> res = mg.simulate("single-link", "single-link-slew")
            >>> df = res.to_pandas()
            >>> list(df.columns[:4]), df.attrs["units"]["tau_1"]
            (['t', 'angle_d', 'angle_ff', 'angle_tip'], 'N m')
            >>> len(df) == len(res.t)
            True
        """
        from modelgen.studies.simulate import timeseries
        cols, units, data = timeseries(self.raw)
        return self._frame({c: data[:, i] for i, c in enumerate(cols)}, dict(zip(cols, units)))

    def plot(self) -> "Figure":
        """A figure of the tip error, the joint torques and (for a tip path) the path."""
        from modelgen.description.outputs import OUTPUTS
        plt = _pyplot()
        o = OUTPUTS[self.robot.output]
        path = o.has_path
        fig, axs = plt.subplots(1, 3 if path else 2, figsize=(14 if path else 10, 4))
        if path:
            ax = axs[0]
            ax.plot(self.p_d[:, 0], self.p_d[:, 1], "k--", label="desired")
            ax.plot(self.p_ff[:, 0], self.p_ff[:, 1], label="feedforward model")
            ax.plot(self.p_tip[:, 0], self.p_tip[:, 1], label="closed loop")
            ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.axis("equal"); ax.legend()
            ax.set_title("tip path")
        ae, at = axs[-2], axs[-1]
        for i, (lab, u) in enumerate(zip(o.labels, o.units)):
            ae.plot(self.t, self.p_tip[:, i] - self.p_d[:, i], label=f"{lab} [{u}]")
        ae.set_xlabel("t [s]"); ae.set_title("closed-loop tip error"); ae.legend()
        for j in range(self.robot.n_joints):
            at.plot(self.t, self.tau[:, j], label=f"tau_{j + 1}")
        at.set_xlabel("t [s]"); at.set_ylabel("torque [N m]"); at.legend()
        at.set_title("joint torques")
        for a in axs:
            a.grid(True, alpha=0.3)
        fig.suptitle(f"{self.robot.name} {self.raw.traj.name}: {self.raw.settings.ff}")
        fig.tight_layout()
        return fig

    def write(self, out: str | Path) -> list[Path]:
        """What `simulate --out DIR` writes (CSV, JSON, PNG), replacing DIR atomically."""
        from modelgen.studies.output import staged
        out = _out_dir(out)
        with staged(out) as tmp:
            files = write_simulation(self.raw, tmp)
        return [out / f.name for f in files]

    def animate(self, out: str | Path, *, exaggeration: float | None = None,
                fps: float = 25.0, speed: float = 0.5, mp4: bool | None = None) -> list[Path]:
        """The animation of `simulate --out DIR --animate` (studies/animate.py): the
        plant's arm with its deflections times `exaggeration` (default: the largest
        arm-end deflection drawn at about 8 % of the reach, a 1-2-5 factor, stated in
        every frame), the joints, the closed-loop tip path and the desired path; axes in
        m; `fps` frames per second showing the run at `speed` (0.5: slow motion x 2; a
        2.5 s manoeuvre plays in 5 s). Writes animation.gif, and animation.mp4 when
        ffmpeg is on PATH (mp4=True requires it, False skips it), into the folder `out`
        (created if missing; other files there stay), each file whole or not at all."""
        from modelgen.studies import animate
        from modelgen.studies.output import staged
        out = _out_dir(out)
        fps, speed = number(fps, "fps"), number(speed, "speed")
        if exaggeration is not None:
            exaggeration = number(exaggeration, "exaggeration")
        _value_errors(animate.plan, self.t, self.q, self.robot, exaggeration, fps, speed)
        with staged(out) as tmp:
            files = animate.simulation(self.raw, tmp, exaggeration=exaggeration, fps=fps,
                                       speed=speed, mp4=mp4)
        return [out / f.name for f in files]


def write_simulation(raw, out_dir) -> list[Path]:
    from modelgen.studies.simulate import write
    return write(raw, out_dir)


def _out_dir(path, replace_ok: bool = True) -> Path:
    from modelgen.emit.folder import check_dest
    p = check_dest(path, "--out", "folder")
    if not p.parent.is_dir():
        raise InputError(f"--out {path}: the folder {p.parent} does not exist "
                         "(create it first)")
    return p


@dataclass
class ControlResult(_Result):
    """A URDF arm's control loops (`simulate(arm, loop=...)`): one studies.control
    SimResult per law in `runs`."""
    runs: list

    def table(self) -> str:
        from modelgen.studies.control import table
        return table(self.runs)

    def as_json(self) -> dict:
        from modelgen.studies.control import as_json
        return as_json(self.runs)

    def to_pandas(self) -> "pandas.DataFrame":
        """Tidy time series: one row per (loop, sample): loop, t, and per joint the
        desired and actual angle [rad] and the torque [N m]."""
        cols: dict = {"loop": [], "t": []}
        n = self.runs[0].arm.n
        units = {"t": "s"}
        for r in self.runs:
            cols["loop"] += [r.loop] * len(r.traj.t)
            cols["t"] += list(r.traj.t)
            for j in range(n):
                for key, name, unit in (("q_d", "q_d", "rad"), ("q", "q", "rad"),
                                        ("tau", "tau", "N m")):
                    arr = _control_series(r, key)
                    cols.setdefault(f"{name}_{j + 1}", []).extend(arr[:, j])
                    units[f"{name}_{j + 1}"] = unit
        return self._frame(cols, units)

    def plot(self) -> "Figure":
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(8, 4))
        for r in self.runs:
            e = _control_series(r, "q") - _control_series(r, "q_d")
            ax.plot(r.traj.t, np.abs(e).max(axis=1), label=r.loop)
        ax.set_xlabel("t [s]"); ax.set_ylabel("max |joint error| [rad]"); ax.legend()
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        return fig


def _control_series(r, key: str) -> np.ndarray:
    return np.asarray(r.traj.q if key == "q_d" else r.out[key])


@dataclass
class ModesResult(_Result):
    """Natural frequencies (`modes`): omega [rad/s] ascending, the mode shapes V (one
    M0-orthonormal column per frequency; rows all n_q coordinates with joints "free",
    the n_elastic ones with "locked"), at `config` [rad]. `pendulum`: with joints "free"
    under gravity, the eigenvalues lambda [1/s^2] of the N joints' pendulum modes left out
    of omega (negative: unstable); empty otherwise."""
    robot: Robot
    config: list
    joints: str
    omega: np.ndarray
    shapes: np.ndarray
    pendulum: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def pendulum_json(self) -> list:
        """One entry per pendulum mode: lambda [1/s^2], its frequency (null if unstable)
        and whether it is stable (lambda >= 0)."""
        return [{"lambda_1_s2": float(v), "stable": bool(v >= 0),
                 "omega_rad_s": float(math.sqrt(v)) if v >= 0 else None}
                for v in self.pendulum]

    @property
    def hz(self) -> np.ndarray:
        return self.omega / (2 * math.pi)

    def as_json(self) -> dict:
        """The CLI's --json document."""
        return {"robot": self.robot.name, "joints": self.joints, "config": list(self.config),
                "omega_rad_s": [float(v) for v in self.omega],
                "pendulum": self.pendulum_json()}

    def to_pandas(self) -> "pandas.DataFrame":
        """One row per mode: mode (1, 2, ...), omega_rad_s, f_hz.

            >>> mg.modes("clamped-beam").to_pandas().columns.tolist()
            ['mode', 'omega_rad_s', 'f_hz']
        """
        return self._frame({"mode": np.arange(1, len(self.omega) + 1),
                            "omega_rad_s": self.omega, "f_hz": self.hz},
                           {"mode": "", "omega_rad_s": "rad/s", "f_hz": "Hz"})

    def plot(self) -> "Figure":
        """One panel per mode shape (up to 6): the arm at rest and at plus and minus an
        amplitude whose largest displacement is 4 % of the reach."""
        from modelgen.studies import animate
        return animate.mode_figure(self)

    def animate(self, out: str | Path, *, fps: float = 20.0, mp4: bool | None = None
                ) -> list[Path]:
        """The animation of `modes --animate` (studies/animate.py): each mode shape (up
        to 6) oscillating for two cycles, one after the other; modes.gif, and modes.mp4
        when ffmpeg is on PATH, into the folder `out`."""
        from modelgen.studies import animate
        from modelgen.studies.output import staged
        out = _out_dir(out)
        fps = _value_errors(animate.check_fps, number(fps, "fps"))
        with staged(out) as tmp:
            files = animate.modes(self, tmp, fps=fps, mp4=mp4)
        return [out / f.name for f in files]


@dataclass
class StabilityResult(_Result):
    """The modified-tip zero dynamics at one configuration (`stability(config=...)`):
    eigenvalues of A~_mu [1/s], stable, mu_max, mu_top and the stable mu intervals."""
    robot: Robot
    config: list
    mu: float
    lambda_: float
    damping: str
    eigenvalues: np.ndarray
    stable: bool
    mu_max: float
    mu_top: float
    intervals: list

    def as_json(self) -> dict:
        """The CLI's --json document."""
        return {"robot": self.robot.name, "theta": list(self.config), "mu": self.mu,
                "lambda": self.lambda_,
                "eigenvalues": [[z.real, z.imag] for z in self.eigenvalues],
                "stable": self.stable, "mu_max": self.mu_max, "mu_top": self.mu_top,
                "intervals": self.intervals}

    def to_pandas(self) -> "pandas.DataFrame":
        """One row per eigenvalue: real, imag [1/s]."""
        ev = np.asarray(self.eigenvalues)
        return self._frame({"real": ev.real, "imag": ev.imag}, {"real": "1/s", "imag": "1/s"})

    def plot(self) -> "Figure":
        """The eigenvalues in the complex plane."""
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.axvline(0, color="k", lw=0.8)
        ax.plot(self.eigenvalues.real, self.eigenvalues.imag, "x")
        ax.set_xlabel("Re [1/s]"); ax.set_ylabel("Im [1/s]"); ax.grid(True, alpha=0.3)
        ax.set_title(f"{self.robot.name}: A~_mu, mu = {self.mu:g} "
                     f"({'stable' if self.stable else 'UNSTABLE'})", fontsize=9)
        fig.tight_layout()
        return fig


@dataclass
class StabilityMapResult(_Result):
    """mu_max over a (theta2, theta3) grid (`stability(grid=...)`); raw: the
    studies.stability.StabilityMap (arrays indexed [i2, i3])."""
    raw: Any

    def to_pandas(self) -> "pandas.DataFrame":
        """One row per grid point: theta2_rad, theta3_rad, mu_max, mu_top, n_intervals."""
        m = self.raw
        T2, T3 = np.meshgrid(m.theta2, m.theta3, indexing="ij")
        return self._frame({"theta2_rad": T2.ravel(), "theta3_rad": T3.ravel(),
                            "mu_max": m.mu_max.ravel(), "mu_top": m.mu_top.ravel(),
                            "n_intervals": m.n_intervals.ravel()},
                           {"theta2_rad": "rad", "theta3_rad": "rad", "mu_max": "",
                            "mu_top": "", "n_intervals": ""})

    def plot(self) -> "Figure":
        plt = _pyplot()
        m = self.raw
        fig, ax = plt.subplots(figsize=(6.4, 5.2))
        mesh = ax.pcolormesh(m.theta2, m.theta3, m.mu_max.T, shading="nearest")
        fig.colorbar(mesh, ax=ax).set_label("mu_max")
        ax.set_xlabel("theta2 [rad]"); ax.set_ylabel("theta3 [rad]")
        fig.tight_layout()
        return fig

    def write(self, out: str | Path) -> list[Path]:
        """What `stability --out DIR` writes (CSV and PNG), replacing DIR atomically."""
        from modelgen.studies import stability
        from modelgen.studies.output import staged
        out = _out_dir(out)
        with staged(out) as tmp:
            files = stability.write_map(self.raw, tmp)
        return [out / f.name for f in files]


# ------------------------------------------------------------------ studies

PLANAR, ARM, BOTH = "planar", "arm", "both"


def simulate_inputs() -> tuple:
    """(keyword, option, robots it applies to: "planar" | "arm" | "both", default) of
    every input of `simulate`, in the order of `modelgen simulate --help`: the one table
    of simulate's options. The command declares its options from it (commands/simulate.py
    takes each option's spelling, scope and default here and adds only the argparse type
    and help); a run input's option is RUN_INPUTS' spelling."""
    from modelgen.native.feedforward import PARAMS
    ri = inputs.RUN_INPUTS

    def run(k, scope, default=None):
        return (k, ri[k].option, scope, default)
    return ((("manoeuvre", "--manoeuvre", BOTH, None), ("ff", "--ff", PLANAR, None),
             ("model", "--model", PLANAR, "full"))
            + tuple((k, p.option, PLANAR, None) for k, p in PARAMS.items())
            + (run("theta_star", PLANAR), run("theta0", PLANAR), run("Ts", BOTH),
               run("kp", BOTH), run("kd", BOTH), ("loop", "--loop", ARM, None),
               run("mass_scale", ARM), ("nsub", "--nsub", ARM, None),
               ("plant", "--plant", PLANAR, None), run("plant_payload", PLANAR),
               run("plant_ei_scale", PLANAR), run("plant_armature_scale", PLANAR),
               run("tau_max", BOTH, 0.0), run("quantum", PLANAR, 0.0),
               run("noise", PLANAR, 0.0), ("seed", "--seed", PLANAR, None)))


def _is_default(v, d) -> bool:
    if d is None or v is None:
        return v is d
    try:
        return bool(v == d)
    except (TypeError, ValueError):
        return False


def _inputs(kw: dict) -> dict:
    kw = _lambda_keyword(kw)
    if kw.get("trajectory") is not None:
        raise InputError(f"--trajectory {kw['trajectory']}: renamed --manoeuvre (one "
                         "spelling for the desired motion of every robot)")
    kw.pop("trajectory", None)
    table = simulate_inputs()
    known = [k for k, *_ in table]
    for k in kw:
        if k not in known:
            raise InputError(f"simulate: unknown keyword {k!r} (it takes "
                             f"{', '.join(known)})")
    return {k: kw.get(k, d) for k, _, _, d in table}


def _other_kind(v: dict, kind: str) -> list[str]:
    """The inputs given (not at their default) that do not apply to `kind` of robot."""
    return [opt for k, opt, scope, d in simulate_inputs()
            if scope not in (BOTH, kind) and not _is_default(v[k], d)]


def simulate(robot: RobotRef, manoeuvre: str | Path | None = None, ff: str | None = None,
             **inputs) -> "SimulationResult | ControlResult":
    """A manoeuvre through the C runtimes, as `modelgen simulate` runs it.

    Planar robots: `manoeuvre` (a bundled name of studies/manoeuvres.py or a CSV of
    tip samples), the feedforward `ff` (default "modified-tip"; any method of
    native/feedforward.py), its parameters as keywords (mu, lambda_ (the run input
    lambda, a Python keyword), damping, zeta,
    joint_damping, sigma_min, delta, ...), model ("full" | "modal" with theta_star
    [rad]), controller period Ts [s] (default 1e-3), PD gains kp [N m/rad], kd
    [N m s/rad] (one per joint; default the thesis' for the bundled robots), tau_max
    [N m], quantum [rad], noise [rad] and seed, theta0 [rad], and plant/model mismatch
    (plant: a description file; plant_payload [kg], plant_ei_scale,
    plant_armature_scale). Returns a SimulationResult.

    URDF arms: loop ("ct" | "fed" | "rfed" | "all"), manoeuvre (a joint trajectory,
    default "khosla-t1"), mass_scale, kp, kd, Ts (default 2e-3), nsub, tau_max. Returns a
    ControlResult. The keywords are `simulate_inputs()`; one that does not apply to the
    robot is refused, as the command refuses its option.

        >>> res = mg.simulate("single-link", "single-link-slew", mu=0.8)
        >>> res.params["mu"]
        0.8
        >>> mg.simulate("single-link", "single-link-slew", mu=1.5)
        Traceback (most recent call last):
        ...
        modelgen.api.InputError: --mu: 1.5 is outside (0, 1] (fraction of the elastic tip motion kept in the modified output (1 = the true tip))
    """
    r = _described(robot)
    v = _inputs(dict(inputs, manoeuvre=manoeuvre, ff=ff))
    if isinstance(r, RigidArm):
        from modelgen.studies import control
        a = arm_simulation(r, **v)
        loops = a.pop("loops")
        return ControlResult(control.compare(r, loops, **a))
    from modelgen.studies.simulate import run
    st = planar_simulation(r, **v)
    return SimulationResult(_value_errors(run, r, str(v["manoeuvre"]), st))


def _value_errors(fn, *a, **kw):
    """fn(...) with plain ValueErrors of argument checking re-raised as InputError (the
    CLI prints both the same way; SpecError and other subclasses pass unchanged)."""
    try:
        return fn(*a, **kw)
    except ValueError as e:
        if type(e) not in (ValueError, inputs.InputError):
            raise
        raise InputError(str(e)) from None


def planar_simulation(r: Robot, **inputs):
    """Every check of `modelgen simulate` for a planar robot, before anything is built;
    returns the run's studies.simulate.Settings. `inputs`: keywords of simulate_inputs()."""
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF, METHODS, PARAMS
    from modelgen.studies.simulate import Settings
    v = _inputs(inputs)
    other = _other_kind(v, PLANAR)
    if other:
        raise InputError(f"{', '.join(other)}: appl{'ies' if len(other) == 1 else 'y'} to "
                         f"rigid URDF arms (the planar robot {r.name} runs a feedforward "
                         "inside the PD loop)")
    if not v["manoeuvre"]:
        from modelgen.studies.manoeuvres import MANOEUVRES
        raise InputError(f"--manoeuvre: required ({', '.join(MANOEUVRES)} or a CSV file of "
                         "tip samples)")
    ff, model = v["ff"] or DEFAULT_FF, v["model"]
    if ff not in METHODS:
        raise InputError(f"--ff: unknown feedforward {ff!r} (choose from {', '.join(METHODS)})")
    if model not in ("full", "modal"):
        raise InputError(f"--model {model}: choose from full, modal")
    given = {k: v[k] for k in PARAMS}
    N = r.n_joints
    if r.n_elastic == 0:
        bad = [PARAMS[k].option for k, x in given.items()
               if x is not None and k in ("mu", "damping", "zeta")]
        if model != "full":
            bad.append("--model modal")
        if bad:
            raise InputError(f"{', '.join(bad)}: {r.name} has no elastic coordinates, so "
                             "there is no elastic motion to keep (mu), damp or freeze")
    plant = {k: v[k] for k in ("plant_payload", "plant_ei_scale", "plant_armature_scale")
             if v[k] is not None}
    if v["plant"] is not None:
        plant = {"description": v["plant"], **plant}
    st = Settings(ff=ff, model=model, params=given,
                  Ts=number(v["Ts"], "--Ts", positive=True) if v["Ts"] is not None else 1e-3,
                  kp=_gains(v["kp"], N, "--kp", "position gains [N m/rad]"),
                  kd=_gains(v["kd"], N, "--kd", "velocity gains [N m s/rad]"),
                  tau_max=number(v["tau_max"], "--tau-max", lo=0.0),
                  quantum=number(v["quantum"], "--quantum", lo=0.0),
                  **noise_settings(v["noise"], v["seed"]),
                  theta_star=vector(v["theta_star"], N, "--theta-star", "joint angles [rad]"),
                  theta0=vector(v["theta0"], N, "--theta0", "joint angles [rad]"),
                  plant=plant or None)
    if v["theta_star"] is not None and model != "modal":
        raise InputError("--theta-star: applies to --model modal (the configuration the "
                         "modes are frozen at)")
    if model not in METHODS[ff].models:
        raise InputError(f"--model {model}: the {ff} feedforward has only "
                         f"{' and '.join(METHODS[ff].models)}")
    _value_errors(st.resolved)           # parameters checked before anything is built
    return st


def _gains(values, n, option, what):
    v = vector(values, n, option, what)
    if v is not None and min(v) < 0:
        raise InputError(f"{option}: must be >= 0, got {v}")
    return v


def arm_simulation(r: RigidArm, **inputs) -> dict:
    """Every check of `modelgen simulate` for a URDF arm; returns the loops to run and
    studies.control.compare's keyword arguments. `inputs`: keywords of simulate_inputs()."""
    from modelgen.description.inputs import RUN_INPUTS, check_period
    from modelgen.studies import control
    v = _inputs(inputs)
    loop = v["loop"]
    if not loop:
        raise InputError("--loop: a rigid URDF arm needs --loop ct|fed|rfed|all")
    other = _other_kind(v, ARM)
    if other:
        taken = [opt for _, opt, scope, _ in simulate_inputs() if scope in (BOTH, ARM)]
        raise InputError(f"{', '.join(other)}: apply to planar flexible robots, not to "
                         f"the rigid URDF arm {r.name} (its loops take {', '.join(taken)})")
    if loop not in ("ct", "fed", "rfed", "all"):
        raise InputError(f"--loop {loop}: choose from ct, fed, rfed, all")
    trajectory = v["manoeuvre"] or control.TRAJECTORIES[0]
    Ts = check_period(number(v["Ts"], "--Ts", positive=True) if v["Ts"] is not None
                      else 2e-3)
    if trajectory not in control.TRAJECTORIES:
        raise InputError(f"--manoeuvre {trajectory}: a rigid URDF arm runs a joint "
                         f"trajectory: choose from {', '.join(control.TRAJECTORIES)}")
    n = r.n
    check_period(Ts, float(control.trajectory(trajectory, n, 1e-2).t[-1]), "trajectory")
    kp = _gains(v["kp"], n, "--kp", "position gains")
    kd = _gains(v["kd"], n, "--kd", "velocity gains")
    ms = v["mass_scale"]
    if ms is not None:
        ms = [float(x) for x in np.atleast_1d(np.asarray(ms, dtype=float))]
        if len(ms) not in (1, n):
            raise InputError(f"--mass-scale: one factor or {n} (one per body), got {len(ms)}")
        for x in ms:
            RUN_INPUTS["mass_scale"].check(x)
    nsub = v["nsub"]
    if nsub is not None and (isinstance(nsub, bool) or not isinstance(nsub, (int, np.integer))
                             or not 1 <= nsub <= 1000):
        raise InputError(f"--nsub: must be between 1 and 1000, got {nsub!r}")
    loops = ("ct", "rfed", "fed") if loop == "all" else (loop,)
    return {"loops": loops, "trajectory_name": trajectory, "mass_scale": ms or 1.0, "Ts": Ts,
            "kp": kp, "kd": kd, "nsub": nsub or 4,
            "tau_max": number(v["tau_max"], "--tau-max", lo=0.0)}


def modes(robot: RobotRef, config=None, joints: str | None = None) -> ModesResult:
    """Natural frequencies [rad/s] and mode shapes of the undamped model linearised at
    `config` (joint angles [rad], default all 0; q_e = 0), joints "free" or "locked"
    (default: the description's [analysis] joints), as `modelgen modes`.

        >>> res = mg.modes("clamped-beam", joints="locked")
        >>> res.omega.shape, bool(res.omega[0] > 0)
        ((10,), True)
    """
    from modelgen.planar.modes import JOINTS, mode_shapes
    r = _planar(robot, "modes")
    config = vector(config, r.n_joints, "--config", "joint angles [rad]")
    if config is not None and max(abs(v) for v in config) > 1e3:
        raise InputError(f"--config: {config} rad is not a joint configuration "
                         "(|theta| <= 1000)")
    if joints is not None and joints not in JOINTS:
        raise InputError(f"--joints {joints}: choose from {', '.join(JOINTS)}")
    joints = joints or r.joints
    if r.n_elastic == 0:
        raise InputError(f"{r.name} has no elastic coordinates (rigid arms only"
                         f"{', or --rigid' if r.rigid else ''}): there are no natural "
                         "frequencies of the elastic modes to report")
    w, V = mode_shapes(r, config, joints)
    from modelgen.planar.modes import pendulum_modes
    pend = pendulum_modes(r, config) if joints == "free" else np.zeros(0)
    return ModesResult(r, list(config) if config is not None else [0.0] * r.n_joints,
                       joints, w, V, pend)


def stability(robot: RobotRef, config=None, *, grid: int | None = None,
              theta2: tuple[float, float] | None = None,
              theta3: tuple[float, float] | None = None, progress=None,
              **params) -> "StabilityResult | StabilityMapResult":
    """The modified-tip inverse's zero dynamics, as `modelgen stability`.

    With `config` (joint angles [rad]): the eigenvalues of A~_mu [1/s], whether they
    are stable, and mu_max with the stable mu intervals (StabilityResult). Without: a
    mu_max map over a grid x grid (default 41) (theta2, theta3) grid over the ranges
    theta2, theta3 [rad] (default -3 ... 3) (StabilityMapResult). Feedforward
    parameters as keywords (mu, lambda_ (the run input lambda: a Python keyword), damping,
    zeta, joint_damping).

        >>> res = mg.stability("thesis-3dof", config=[0, 1.0, -1.0])
        >>> res.stable, round(res.mu_max, 2) >= 0.75
        (True, True)
    """
    from modelgen.native.feedforward import resolve
    from modelgen.planar.bodies import damping
    from modelgen.studies import stability as stab
    r = _planar(robot, "stability")
    _value_errors(stab.check_supported, r)
    v = _value_errors(resolve, "modified-tip", _ff_params(params))
    D = damping(r, d=v["damping"], zeta=v["zeta"], joint_damping=v["joint_damping"])
    lambda_ = v["lambda"]
    if config is not None:
        config = vector(config, r.n_joints, "--config", "joint angles [rad]")
        for opt, given in (("--grid", grid), ("--theta2", theta2), ("--theta3", theta3)):
            if given is not None:
                raise InputError(f"{opt}: belongs to the map; with --config the command "
                                 "analyses that one configuration")
        try:
            ev = stab.eigenvalues(r, config, v["mu"], lambda_, D)
        except np.linalg.LinAlgError as e:
            raise InputError(f"--config {' '.join(f'{t:g}' for t in config)}: {e}") from None
        scan = stab.mu_max(r, config, lambda_, D)
        return StabilityResult(r, config, v["mu"], lambda_, stab.describe_damping(r, D),
                               np.asarray(ev), bool(stab.is_stable(ev)), scan.mu_max,
                               scan.mu_top, scan.intervals)
    if r.n_joints < 3:
        raise InputError(f"{r.name} has {r.n_joints} joint(s): the (theta2, theta3) map needs "
                         "at least 3; give --config THETA... for one configuration")
    if grid is not None and (isinstance(grid, bool) or not isinstance(grid, (int, np.integer))
                             or not 2 <= grid <= 2001):
        raise InputError(f"--grid: must be between 2 and 2001, got {grid!r}")
    grid = grid or 41
    ranges = []
    for opt, rng in (("--theta2", theta2), ("--theta3", theta3)):
        rng = (-3.0, 3.0) if rng is None else tuple(vector(rng, 2, opt, "numbers LO HI"))
        lo, hi = rng
        if not lo < hi or abs(lo) > 1e3 or abs(hi) > 1e3:
            raise InputError(f"{opt} {lo:g} {hi:g}: need LO < HI, both within +-1000 rad")
        ranges.append(rng)
    g2 = np.linspace(ranges[0][0], ranges[0][1], grid)
    g3 = np.linspace(ranges[1][0], ranges[1][1], grid)
    return StabilityMapResult(stab.stability_map(r, lambda_, D, g2, g3, progress=progress))


def identify(robot: RobotRef, data, keys: Sequence[str], **options) -> "IdentificationResult":
    """The description's keys fitted to measured natural frequencies
    (modelgen.studies.identify, the library of `modelgen identify`).

    data: files (or one file) as `modelgen identify --data` reads them (.toml files of
    [[measurement]] tables: config [rad], joints, frequencies [rad/s], optional sigma;
    .csv time series t, tau1..N, theta1..N), or a list of records (studies.identify
    FrequencyRecord, SeriesRecord). keys: dotted
    description keys with 1-based body numbers ("body.2.arm.EI", "payload.mass").
    options: the fit's keywords (tol, max_iter, start, interval, ...). Returns an IdentificationResult
    (`.fitted` the fitted Robot, `.to_pandas()` one row per key, `.fitted_toml()`).

        >>> mg.identify("clamped-beam", [], ["body.1.arm.EI"])
        Traceback (most recent call last):
        ...
        modelgen.api.InputError: --data: no records

    Bad input raises InputError; a fit that does not converge raises FitFailed.
    """
    from modelgen.studies import identify as ident
    try:
        return _identify(robot, data, keys, **options)
    except ident.IdentifyError as e:
        raise InputError(str(e)) from None


def _identify(robot, data, keys, **options) -> "IdentificationResult":
    from modelgen.studies import identify as ident
    r = _planar(robot, "identify")
    if isinstance(data, (str, Path)):
        data = [data]
    data = list(data)
    if data and all(isinstance(d, (str, Path)) for d in data):
        records = ident.read_data(data, r)         # .toml frequency tables, .csv series
    else:
        records = data
    if isinstance(keys, str):
        keys = [keys]
    return IdentificationResult(ident.identify(r, records, list(keys), **options))


@dataclass
class IdentificationResult(_Result):
    """What `identify` found; raw: the studies.identify.Result (estimate, se,
    correlation, ci95, singular_values, inseparable, residuals, converged, ...)."""
    raw: Any

    @property
    def fitted(self) -> Robot:
        return self.raw.fitted

    def as_json(self) -> dict:
        return self.raw.summary()

    def fitted_toml(self, header: str = "") -> str:
        """The fitted description as TOML (refused for a fit that did not converge or
        is not identifiable)."""
        from modelgen.studies.identify import fitted_toml
        return fitted_toml(self.raw, header)

    def to_pandas(self) -> "pandas.DataFrame":
        """One row per fitted key: key, unit, nominal, estimate, se, ci95_lo, ci95_hi."""
        r = self.raw
        ci = np.asarray(r.ci95, dtype=float).reshape(-1, 2)
        return self._frame({"key": list(r.keys), "unit": [p.unit for p in r.params],
                            "nominal": np.asarray(r.nominal, float),
                            "estimate": np.asarray(r.estimate, float),
                            "se": np.asarray(r.se, float), "ci95_lo": ci[:, 0],
                            "ci95_hi": ci[:, 1]}, {})

    def plot(self) -> "Figure":
        """Measured against fitted frequencies, one marker per mode and record."""
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(5, 4))
        for rec in self.raw.residuals:
            ax.plot(rec["measured"], rec["model"], "o", label=str(rec.get("source", "")))
        lo, hi = ax.get_xlim()
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_xlabel("measured [rad/s]"); ax.set_ylabel("fitted model [rad/s]")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        return fig
