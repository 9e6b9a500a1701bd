"""The sweep specification (docs/sweeps.md): reading and checking a SPEC.toml, and the
design it describes (the list of points, each a dict of inputs).

Everything that can be refused is refused here, before a cluster is started or a file
written: an unknown table or key, a value of the wrong type or outside its range, a
feedforward parameter that applies to none of the methods in the design, gains of the
wrong length for a robot. The error names the file and the key (`SweepSpecError`, a
ValueError, so the CLI exits 2).

Designs:
  grid    the Cartesian product of every dimension (`values`, or `range` + `num`), the
          last dimension varying fastest;
  random  `samples` independent points; point i draws its values from a generator
          seeded by (seed, i) alone, so a point does not change when `samples` does;
  lhs     Latin hypercube of `samples` points: each continuous dimension's range is cut
          into `samples` strata of equal probability and every stratum holds exactly
          one point (a list of `values` is stratified the same way, by its index).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from modelgen.description.inputs import RENAMED, RUN_INPUTS

try:
    import tomllib
except ModuleNotFoundError:         # Python 3.10
    import tomli as tomllib

DESIGNS = ("grid", "random", "lhs")
KINDS = ("simulate",)
MAX_POINTS = 1_000_000     # the rows are read back whole at the end (plots)
PLANT = ("plant_payload", "plant_ei_scale", "plant_armature_scale")   # run-input names
MAX_PLANTS = 64


class SweepSpecError(ValueError):
    """A sweep spec is invalid; str() names the file and the key."""

    def __init__(self, source, key: str, message: str):
        self.source, self.key, self.message = str(source), key, message
        super().__init__(f"{source}: {key}: {message}" if key else f"{source}: {message}")


# ------------------------------------------------------------------ the inputs

@dataclass(frozen=True)
class Input:
    """One input a point can set: its kind ("str", "float", "int", "vector") and a
    checker (value -> value, ValueError with the reason)."""
    name: str
    kind: str
    help: str
    check: object = None
    default: object = None


def _float_in(lo, hi, lo_open=False, hi_open=False):
    def f(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"must be a number, got {v!r}")
        v = float(v)
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (
            v < hi if hi_open else v <= hi)
        if not ok:
            raise ValueError(f"{v!r} is outside {'(' if lo_open else '['}{lo:g}, "
                             f"{hi:g}{')' if hi_open else ']'}")
        return v
    return f


def _vector_of(check):
    def f(v):
        if not isinstance(v, list) or not v:
            raise ValueError(f"must be a non-empty list of numbers, got {v!r}")
        return [check(x) for x in v]
    return f


def _str(v):
    if not isinstance(v, str) or not v.strip():
        raise ValueError(f"must be a non-empty string, got {v!r}")
    return v


def _number(r):
    """The run input's range check, for a TOML value (a bool is not a number)."""
    def f(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"must be a number, got {v!r}")
        if not r.contains(float(v)):
            raise ValueError(f"{v!r} is outside {r.range_text()}"
                             f"{' ' + r.unit if r.unit else ''} ({r.meaning})")
        return float(v)
    return f


def _inputs() -> dict[str, Input]:
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF, METHODS, PARAMS

    def method(v):
        if v not in METHODS:
            raise ValueError(f"unknown feedforward {v!r} (choose from {', '.join(METHODS)})")
        return v

    def model(v):
        if v not in ("full", "modal"):
            raise ValueError(f"{v!r}: choose full or modal")
        return v

    ins = [Input("robot", "str", "a bundled planar robot or a TOML description", _str),
           Input("manoeuvre", "str", "a bundled manoeuvre or a CSV file of tip samples", _str),
           Input("ff", "str", "feedforward method", method, DEFAULT_FF),
           Input("model", "str", "full or modal", model, "full")]
    # every numeric input: its row of the run-input table (name, unit, range, meaning)
    numeric = [*PARAMS, "Ts", "kp", "kd", "kp_scale", "kd_scale", "tau_max", "quantum",
               "noise", "theta0", *PLANT]
    for name in numeric:
        r = RUN_INPUTS[name]
        unit = f" [{r.unit}]" if r.unit else ""
        # a feedforward parameter's default is the method's (resolved per point); a
        # plant input absent means the nominal plant
        default = None if name in PARAMS or name in PLANT else r.default
        if r.kind == "float":
            ins.append(Input(name, "float", r.meaning + unit, _number(r), default))
        else:
            ins.append(Input(name, "vector", r.meaning + unit, _vector_of(_number(r))))
    return {i.name: i for i in ins}


INPUTS: dict[str, Input] = {}


def inputs() -> dict[str, Input]:
    if not INPUTS:
        INPUTS.update(_inputs())
    return INPUTS


# ------------------------------------------------------------------ the spec

@dataclass
class Dim:
    name: str
    values: list | None = None          # categorical / explicit grid
    lo: float | None = None             # continuous range
    hi: float | None = None
    num: int | None = None              # grid points of a range
    scale: str = "linear"               # linear | log
    dist: str = "uniform"               # uniform | normal
    mean: float | None = None
    std: float | None = None

    @property
    def continuous(self) -> bool:
        return self.values is None

    def grid(self) -> list:
        if self.values is not None:
            return list(self.values)
        if self.scale == "log":
            return [float(v) for v in np.geomspace(self.lo, self.hi, self.num)]
        return [float(v) for v in np.linspace(self.lo, self.hi, self.num)]

    def from_unit(self, u: float):
        """The value at probability level u in [0, 1) (inverse CDF)."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.dist == "normal":
            from scipy.special import ndtri
            v = self.mean + self.std * float(ndtri(min(max(u, 1e-12), 1 - 1e-12)))
            if self.lo is not None:
                v = min(max(v, self.lo), self.hi)
            return v
        if self.scale == "log":
            return float(math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + u * (self.hi - self.lo))


@dataclass
class Spec:
    source: str
    design: str
    seed: int
    chunk: int
    samples: int | None
    fixed: dict
    dims: list[Dim]
    kind: str = "simulate"
    base: Path = field(default_factory=Path)
    robots: dict = field(default_factory=dict)   # robot reference -> Robot
    n_points: int = 0

    @property
    def n_chunks(self) -> int:
        return -(-self.n_points // self.chunk)

    def canonical(self) -> dict:
        return {"kind": self.kind, "design": self.design, "seed": self.seed,
                "chunk": self.chunk, "samples": self.samples, "fixed": self.fixed,
                "dims": [d.__dict__ for d in self.dims]}

    def digest(self) -> str:
        text = json.dumps(self.canonical(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def values_of(self, name: str) -> list:
        """Every value an input takes in the design (a range: its two ends)."""
        if name in self.fixed:
            return [self.fixed[name]]
        for d in self.dims:
            if d.name == name:
                if d.values is not None:
                    return list(d.values)
                return [v for v in (d.lo, d.hi, d.mean) if v is not None]
        default = inputs()[name].default
        return [default] if default is not None else []

    def varying(self) -> list[str]:
        return [d.name for d in self.dims]


_TOP = {"sweep", "fixed", "dims"}
_SWEEP = {"design", "seed", "chunk", "samples", "kind"}
_DIM = {"values", "range", "num", "scale", "dist", "mean", "std"}


def _table(src, data, key, allowed):
    if not isinstance(data, dict):
        raise SweepSpecError(src, key, f"must be a table, got {data!r}")
    bad = sorted(set(data) - allowed)
    if bad:
        raise SweepSpecError(src, f"{key}.{bad[0]}" if key else bad[0],
                             f"unknown key (allowed: {', '.join(sorted(allowed))})")
    return data


def _int(src, key, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise SweepSpecError(src, key, f"must be an integer from {lo} to {hi}, got {v!r}")
    return v


def _checked(src, key, inp: Input, v):
    try:
        return inp.check(v) if inp.check else v
    except ValueError as e:
        raise SweepSpecError(src, key, str(e)) from None


def _dim(src, name, data) -> Dim:
    key = f"dims.{name}"
    ins = inputs()
    if name in RENAMED:
        raise SweepSpecError(src, key, f"renamed: write dims.{RENAMED[name]} "
                             "(docs/architecture.md, one spelling per concept)")
    if name not in ins:
        raise SweepSpecError(src, key, f"unknown input (sweepable: {', '.join(ins)})")
    inp = ins[name]
    _table(src, data, key, _DIM)
    if ("values" in data) == ("range" in data or "mean" in data):
        raise SweepSpecError(src, key, "give either values = [...] or range = [lo, hi] "
                             "(or mean and std with dist = \"normal\")")
    if "values" in data:
        vals = data["values"]
        if not isinstance(vals, list) or not vals:
            raise SweepSpecError(src, f"{key}.values", f"must be a non-empty list, got {vals!r}")
        for k in ("num", "scale", "dist", "mean", "std"):
            if k in data:
                raise SweepSpecError(src, f"{key}.{k}", "applies to a range, not to values")
        return Dim(name, values=[_checked(src, f"{key}.values", inp, v) for v in vals])
    if inp.kind != "float":
        raise SweepSpecError(src, key, f"{name} is a {inp.kind} input: give values = [...]")
    dist = data.get("dist", "uniform")
    if dist not in ("uniform", "normal"):
        raise SweepSpecError(src, f"{key}.dist", f"{dist!r}: choose uniform or normal")
    scale = data.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise SweepSpecError(src, f"{key}.scale", f"{scale!r}: choose linear or log")
    lo = hi = None
    if "range" in data:
        r = data["range"]
        if not (isinstance(r, list) and len(r) == 2):
            raise SweepSpecError(src, f"{key}.range", f"must be [lo, hi], got {r!r}")
        lo, hi = (_checked(src, f"{key}.range", inp, v) for v in r)
        if not lo < hi:
            raise SweepSpecError(src, f"{key}.range", f"needs lo < hi, got {r!r}")
        if scale == "log" and lo <= 0:
            raise SweepSpecError(src, f"{key}.scale", f"log scale needs lo > 0, got {lo!r}")
    mean = std = None
    if dist == "normal":
        if scale == "log":
            raise SweepSpecError(src, f"{key}.scale", "applies to uniform ranges only")
        for k in ("mean", "std"):
            if k not in data:
                raise SweepSpecError(src, f"{key}.{k}", "required with dist = \"normal\"")
        mean = _checked(src, f"{key}.mean", inp, data["mean"])
        std = data["std"]
        if isinstance(std, bool) or not isinstance(std, (int, float)) or not (
                math.isfinite(std) and std > 0):
            raise SweepSpecError(src, f"{key}.std", f"must be a number > 0, got {std!r}")
        if lo is None and inp.check is not None:
            # a normal without a clip range must stay inside the input's own range over
            # (mean +- 8 std), else some points would be refused at run time
            for v in (mean - 8 * std, mean + 8 * std):
                _checked(src, f"{key}.std", inp, v)
    else:
        for k in ("mean", "std"):
            if k in data:
                raise SweepSpecError(src, f"{key}.{k}", "applies to dist = \"normal\"")
    num = data.get("num")
    if num is not None:
        num = _int(src, f"{key}.num", num, 1, 100000)
    return Dim(name, lo=lo, hi=hi, num=num, scale=scale, dist=dist, mean=mean,
               std=None if std is None else float(std))


def load(path) -> Spec:
    """Read and check a sweep spec; SweepSpecError names file and key."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise SweepSpecError(path, "", "no such file") from None
    except IsADirectoryError:
        raise SweepSpecError(path, "", "is a folder, not a TOML file") from None
    except UnicodeDecodeError as e:
        raise SweepSpecError(path, "", f"not UTF-8 text: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise SweepSpecError(path, "", f"invalid TOML: {e}") from None
    return parse(data, path)


def parse(data: dict, path) -> Spec:
    src = str(path)
    base = Path(path).resolve().parent if path else Path.cwd()
    _table(src, data, "", _TOP)
    sw = _table(src, data.get("sweep", {}), "sweep", _SWEEP)
    kind = sw.get("kind", "simulate")
    if kind not in KINDS:
        raise SweepSpecError(src, "sweep.kind", f"{kind!r}: choose from {', '.join(KINDS)}")
    design = sw.get("design", "grid")
    if design not in DESIGNS:
        raise SweepSpecError(src, "sweep.design", f"{design!r}: choose from {', '.join(DESIGNS)}")
    seed = _int(src, "sweep.seed", sw.get("seed", 0), 0, 2**63 - 1)
    chunk = _int(src, "sweep.chunk", sw.get("chunk", 16), 1, 100000)
    samples = sw.get("samples")
    if design == "grid":
        if samples is not None:
            raise SweepSpecError(src, "sweep.samples", "applies to random and lhs designs "
                                 "(a grid has as many points as the product of its dimensions)")
    else:
        if samples is None:
            raise SweepSpecError(src, "sweep.samples", f"required by design = \"{design}\"")
        samples = _int(src, "sweep.samples", samples, 1, MAX_POINTS)
    ins = inputs()
    for k in data.get("fixed", {}) if isinstance(data.get("fixed"), dict) else ():
        if k in RENAMED:
            raise SweepSpecError(src, f"fixed.{k}", f"renamed: write {RENAMED[k]} "
                                 "(docs/architecture.md, one spelling per concept)")
    fixed_raw = _table(src, data.get("fixed", {}), "fixed", set(ins))
    fixed = {k: _checked(src, f"fixed.{k}", ins[k], v) for k, v in fixed_raw.items()}
    dims_raw = data.get("dims", {})
    if not isinstance(dims_raw, dict):
        raise SweepSpecError(src, "dims", f"must be a table of tables, got {dims_raw!r}")
    dims = []
    for name, d in dims_raw.items():
        if name in fixed:
            raise SweepSpecError(src, f"dims.{name}", "also given in [fixed]: choose one")
        dims.append(_dim(src, name, d))
    for d in dims:
        if design == "grid" and d.continuous:
            if d.dist == "normal":
                raise SweepSpecError(src, f"dims.{d.name}.dist",
                                     "a grid takes values or range + num, not a distribution")
            if d.num is None:
                raise SweepSpecError(src, f"dims.{d.name}.num", "a grid range needs num "
                                     "(the number of grid points)")
        if design != "grid" and d.num is not None:
            raise SweepSpecError(src, f"dims.{d.name}.num",
                                 f"applies to grids; design = \"{design}\" draws `samples` points")
    for k in ("robot", "manoeuvre"):
        if k not in fixed and all(d.name != k for d in dims):
            raise SweepSpecError(src, f"fixed.{k}", "required (in [fixed] or as a dimension)")
    if design == "grid":
        n = 1
        for d in dims:
            n *= len(d.grid()) if d.values is not None else d.num
    else:
        n = samples
    if n > MAX_POINTS:
        raise SweepSpecError(src, "dims", f"{n} points (at most {MAX_POINTS})")
    spec = Spec(src, design, seed, chunk, samples, fixed, dims, kind, base, n_points=n)
    _cross_check(spec)
    return spec


def _resolve_path(spec: Spec, ref: str) -> str:
    """A file reference relative to the spec's folder (bundled names stay as they are)."""
    p = Path(ref)
    if not p.is_absolute() and (spec.base / p).exists():
        return str(spec.base / p)
    if p.exists():
        return str(p.resolve())         # workers may run in another folder
    return ref


def _cross_check(spec: Spec) -> None:
    """What depends on more than one key: robots load and are planar, manoeuvres exist,
    every feedforward parameter applies to some method of the design, vector lengths."""
    from modelgen.description import formats
    from modelgen.description.spec import SpecError
    from modelgen.native.feedforward import METHODS, PARAMS
    from modelgen.studies.manoeuvres import MANOEUVRES
    src = spec.source
    where = lambda k: f"fixed.{k}" if k in spec.fixed else f"dims.{k}"
    robots = {}
    for ref in spec.values_of("robot"):
        path = _resolve_path(spec, ref)
        try:
            fmt = formats.find(path)
            if fmt.model != "planar":
                raise SweepSpecError(src, where("robot"), f"{ref!r}: sweeps run planar "
                                     "flexible robots (TOML descriptions), not URDF arms")
            robots[ref] = fmt.load(path)
        except SpecError as e:
            raise SweepSpecError(src, where("robot"), f"{ref!r}: {e}") from None
    spec.robots = robots
    for m in spec.values_of("manoeuvre"):
        if m in MANOEUVRES:
            for ref, r in robots.items():
                if r.n_out != MANOEUVRES[m].n_out:
                    raise SweepSpecError(src, where("manoeuvre"), f"{m!r} has "
                                         f"{MANOEUVRES[m].n_out} output coordinate(s), robot "
                                         f"{ref!r} has {r.n_out} ({r.output})")
        elif not Path(_resolve_path(spec, m)).is_file():
            raise SweepSpecError(src, where("manoeuvre"), f"{m!r}: not a bundled manoeuvre "
                                 f"({', '.join(MANOEUVRES)}) nor a CSV file")
        else:       # a CSV: read and checked here, as `simulate` does, before any run
            from modelgen.studies.simulate import _trajectory
            for ref, r in robots.items():
                for Ts in spec.values_of("Ts"):
                    try:
                        _trajectory(r, _resolve_path(spec, m), float(Ts))
                    except ValueError as e:
                        raise SweepSpecError(src, where("manoeuvre"), f"{m!r} (robot "
                                             f"{ref!r}, Ts = {float(Ts):g} s): {e}") from None
    ffs = spec.values_of("ff")
    models = spec.values_of("model")
    for f in ffs:
        for md in models:
            if md not in METHODS[f].models:
                raise SweepSpecError(src, where("model"), f"{md!r}: the {f} feedforward has "
                                     f"only {' and '.join(METHODS[f].models)}")
    for name in PARAMS:
        if spec.values_of(name) and (name in spec.fixed or name in spec.varying()):
            if not any(name in METHODS[f].params for f in ffs):
                why = METHODS[ffs[0]].why_not.get(name, "")
                raise SweepSpecError(src, where(name), f"applies to none of the feedforward "
                                     f"methods of the sweep ({', '.join(ffs)}){': ' + why if why else ''}")
    if any("window" in METHODS[f].params for f in ffs):
        windows = [w for w in spec.values_of("window") if w > 0]
        overlaps = spec.values_of("overlap") or [PARAMS["overlap"].default]
        if windows and overlaps and min(windows) <= max(overlaps):
            key = "window" if "window" in spec.varying() or "overlap" not in spec.varying() \
                else "overlap"
            raise SweepSpecError(src, where(key), f"window {min(windows):g} s is not longer "
                                 f"than overlap {max(overlaps):g} s for some points (each "
                                 "receding-horizon window commits window - overlap; "
                                 "window = 0 picks it automatically)")
    zeta = spec.values_of("zeta")
    if ("zeta" in spec.fixed or "zeta" in spec.varying()) and (
            "damping" in spec.fixed or "damping" in spec.varying()):
        if any(z > 0 for z in zeta):
            raise SweepSpecError(src, where("zeta"), "zeta and damping both given: choose "
                                 "one elastic damping (modal zeta or stiffness-proportional "
                                 "damping)")
    for k in ("kp", "kd", "theta0"):
        for v in spec.values_of(k):
            for ref, r in robots.items():
                if len(v) != r.n_joints:
                    raise SweepSpecError(src, where(k), f"{v!r}: robot {ref!r} has "
                                         f"{r.n_joints} joints")
    for ref, r in robots.items():
        if r.n_elastic == 0:
            for k in ("mu", "damping", "zeta"):
                if k in spec.fixed or k in spec.varying():
                    raise SweepSpecError(src, where(k), f"robot {ref!r} has no elastic "
                                         "coordinates: nothing to keep (mu) or damp")
    if any(k in spec.fixed or k in spec.varying() for k in PLANT):
        try:
            from modelgen.studies import mismatch  # noqa: F401
            from modelgen.studies.simulate import Settings
            if "plant" not in Settings.__dataclass_fields__:
                raise ImportError
        except ImportError:
            k = next(k for k in PLANT if k in spec.fixed or k in spec.varying())
            raise SweepSpecError(src, where(k), "plant/model mismatch is not available in "
                                 "this modelgen (modelgen.studies.mismatch)") from None
        for k in PLANT:
            for v in spec.values_of(k) if (k in spec.fixed or k in spec.varying()) else ():
                for ref, r in robots.items():
                    try:
                        mismatch.perturb(r, **{k: v})
                    except ValueError as e:
                        raise SweepSpecError(src, where(k), f"robot {ref!r}: {e}") from None
        n_plants = len(plant_sets(spec))
        if n_plants > MAX_PLANTS:
            raise SweepSpecError(src, where(next(k for k in PLANT if k in spec.varying())),
                                 f"{n_plants} distinct plants: each is a model of its own, "
                                 f"generated and compiled once (seconds each); at most "
                                 f"{MAX_PLANTS} (give the mismatch as values = [...])")
    if not (spec.values_of("kp") and spec.values_of("kd")):
        from modelgen.studies.simulate import Settings, gains
        for ref, r in robots.items():
            try:
                gains(r, Settings(kp=(spec.values_of("kp") or [None])[0],
                                  kd=(spec.values_of("kd") or [None])[0]))
            except ValueError as e:
                raise SweepSpecError(src, "fixed.kp", f"robot {ref!r}: {e}") from None


# ------------------------------------------------------------------ the design

def plant_sets(spec: Spec) -> set:
    """The distinct (plant_payload, plant_ei_scale, plant_armature_scale) combinations of the design
    (None: not perturbed); a continuous range drawn at random counts one per sample."""
    if not any(k in spec.fixed or k in spec.varying() for k in PLANT):
        return set()
    for d in spec.dims:
        if d.name in PLANT and d.values is None and spec.design != "grid":
            return set(range(spec.n_points))        # every point its own plant
    if spec.design != "grid" and spec.n_points > 20000:
        # every combination of the listed values (a superset of those drawn), without
        # drawing the whole design
        lists = [spec.values_of(k) if any(d.name == k for d in spec.dims) else
                 [spec.fixed.get(k)] for k in PLANT]
        return set(itertools.product(*lists))
    return {tuple(v.get(k, spec.fixed.get(k)) for k in PLANT) for v in design_values(spec)}



def point_seed(seed: int, index: int) -> int:
    """The seed of point `index` (from the spec seed and the index only)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1, np.uint64)[0] >> 1)


_LHS: dict = {}             # spec digest -> the Latin hypercube's unit columns


def _lhs_units(spec: Spec) -> dict:
    """Latin hypercube: per dimension a random permutation of the n strata and a uniform
    position inside each stratum, from one generator seeded by the spec seed (numpy
    arrays: n floats per dimension, made once per process)."""
    key = spec.digest()
    if key not in _LHS:
        n = spec.samples
        rng = np.random.default_rng([spec.seed, 0x4C4853])
        cols = {}
        for d in spec.dims:
            perm = rng.permutation(n)
            cols[d.name] = (perm + rng.random(n)) / n
        _LHS.clear()
        _LHS[key] = cols
    return _LHS[key]


def values_at(spec: Spec, indices) -> list[dict]:
    """The design's varying values of the points `indices` (each made from the spec and
    its index alone: a grid by its mixed-radix digits, a random point from its own
    generator, an lhs point from the hypercube's columns)."""
    dims = spec.dims
    if spec.design == "grid":
        grids = [d.grid() for d in dims]
        out = []
        for i in indices:
            vals, r = {}, i
            for d, g in zip(reversed(dims), reversed(grids)):   # the last varies fastest
                r, j = divmod(r, len(g))
                vals[d.name] = g[j]
            out.append({d.name: vals[d.name] for d in dims})
        return out
    if spec.design == "random":
        out = []
        for i in indices:
            rng = np.random.default_rng(point_seed(spec.seed, i))
            out.append({d.name: d.from_unit(float(rng.random())) for d in dims})
        return out
    cols = _lhs_units(spec)
    return [{d.name: d.from_unit(float(cols[d.name][i])) for d in dims} for i in indices]


def design_values(spec: Spec) -> list[dict]:
    """The design's varying values, one dict per point (in point order)."""
    return values_at(spec, range(spec.n_points))


def chunk_points(spec: Spec, k: int) -> list[dict]:
    """The points of chunk k: the fixed inputs, the point's design values, its index,
    seed and resolved file paths."""
    idx = range(k * spec.chunk, min((k + 1) * spec.chunk, spec.n_points))
    paths = {}
    out = []
    for i, vals in zip(idx, values_at(spec, idx)):
        p = dict(spec.fixed)
        p.update(vals)
        p["point"] = i
        p["seed"] = point_seed(spec.seed, i)
        for key in ("robot", "manoeuvre"):
            if p[key] not in paths:
                paths[p[key]] = _resolve_path(spec, p[key])
            p[key + "_path"] = paths[p[key]]
        out.append(p)
    return out


def points(spec: Spec) -> list[dict]:
    """Every point (in point order; chunk_points makes one chunk's)."""
    return [p for k in range(spec.n_chunks) for p in chunk_points(spec, k)]
