"""The run inputs (one table: name, unit, range, meaning) and the command line's value
types, shared by every front end.

RUN_INPUTS is the single source of every run input's spelling, unit, range and default:
the CLI options (modelgen/commands), the sweep spec (studies/sweep_spec.py), tune's
parameters and search ranges (studies/tune.py), the feedforward registry
(native/feedforward.py), the FMU parameters (fmi/fmu.py) and docs/inputs.md (checked
against `markdown_table()` by tests/test_docs.py) read it. A row's `name` is its one
spelling in every file format (TOML, JSON, CSV, Parquet, FMU variable); its option is
`--` + name with `_` written `-` unless the row says otherwise (docs/architecture.md,
"One spelling per concept").

Lowest layer on purpose: every layer checks values with the same rules and words. The
argparse types raise argparse.ArgumentTypeError (argparse then names the option, exit 2);
`vector` and `RunInput.check` raise InputError (a ValueError), which the CLI maps to exit 2.

Adding a run input: one row in RUN_INPUTS; then use `RUN_INPUTS[name]` where it is read
(the option's help, the sweep spec and docs/inputs.md follow from the row).
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from modelgen.description.spec import PLAUSIBLE

INF = math.inf


class InputError(ValueError):
    """A command-line or file value is wrong; str() names the option (or key) and the
    value."""


@dataclass(frozen=True)
class RunInput:
    """One run input. `lo`/`hi` with `lo_open`/`hi_open` give its range; `search` is
    tune's default search range (lo, hi, log scale) for a tunable parameter; `old` the
    former spellings, refused in files with the new name."""
    name: str
    unit: str
    lo: float
    hi: float
    meaning: str
    default: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    option_name: str = ""
    kind: str = "float"            # float | vector | angle
    search: tuple | None = None
    old: tuple = ()

    @property
    def option(self) -> str:
        return self.option_name or "--" + self.name.replace("_", "-")

    def range_text(self) -> str:
        lo = f"{'(' if self.lo_open else '['}{self.lo:g}"
        hi = f"{'inf' if self.hi == INF else f'{self.hi:g}'}{')' if self.hi_open else ']'}"
        return f"{lo}, {hi}"

    def contains(self, v: float) -> bool:
        return math.isfinite(v) and (v > self.lo if self.lo_open else v >= self.lo) and (
            v < self.hi if self.hi_open else v <= self.hi)

    def check(self, value, where: str | None = None) -> float:
        """The value as a float, or InputError naming `where` (default: the option), the
        value, the range and the meaning."""
        where = where or self.option
        if isinstance(value, bool):
            raise InputError(f"{where}: must be a number, got {value!r}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InputError(f"{where}: must be a number, got {value!r}") from None
        if not self.contains(v):
            unit = f" {self.unit}" if self.unit else ""
            raise InputError(f"{where}: {value!r} is outside {self.range_text()}{unit} "
                             f"({self.meaning})")
        return v

    @property
    def help(self) -> str:
        return self.meaning

    def option_help(self, extra: str = "") -> str:
        """The option's help: meaning, unit, range, default."""
        unit = f" [{self.unit}]" if self.unit else ""
        dflt = f", default {self.default:g}" if self.default is not None else ""
        return f"{self.meaning}{unit}{extra}; in {self.range_text()}{dflt}"


_MASS = PLAUSIBLE["mass"][:2]   # kg: the description's own mass range
_SCALE = (1e-3, 1e3)       # a factor on a plant property: a slip of units is refused

RUN_INPUTS: dict[str, RunInput] = {r.name: r for r in (
    # the feedforward parameters (native/feedforward.py says which method reads which)
    RunInput("mu", "", 0.0, 1.0, "fraction of the elastic tip motion kept in the modified "
             "output (1 = the true tip)", 0.75, lo_open=True, search=(0.05, 1.0, False)),
    # upper bounds: far beyond any useful value, low enough that the products the
    # inverses form (lambda^2, d omega^2) stay finite for every plausible model
    RunInput("lambda", "1/s", 0.0, 1e4, "output filter y = pdd + lambda pd", 30.0,
             lo_open=True, search=(1.0, 300.0, True), old=("lambda_",)),
    RunInput("damping", "s", 0.0, 10.0, "feedforward elastic damping D_ee = d K_ee", 0.03,
             search=(1e-4, 0.3, True), old=("d",)),
    RunInput("zeta", "", 0.0, 10.0, "modal feedforward damping D_ee = 2 zeta sqrt(K_ee) "
             "(replaces --damping when given)", 0.0, search=(1e-3, 1.0, True)),
    RunInput("joint_damping", "N m s/rad", 0.0, 1e6, "feedforward joint damping "
             "D_rr = joint_damping I", 0.01, search=(1e-4, 1.0, True)),
    RunInput("sigma_min", "", 0.0, 1e3, "the singular values of the inner-outer inverse's "
             "d are raised to this", 0.05, lo_open=True, search=(1e-3, 1.0, True)),
    RunInput("delta", "1/s", 0.0, 1e3, "eigenvalues of A~ with Re <= delta count as "
             "stable in the inner-outer factorisation", 1e-6, search=(1e-9, 1e-3, True)),
    RunInput("preview", "s", 0.0, 10.0, "optimal: pre-actuation window before the "
             "manoeuvre (desired tip held at its start, torque free)", 0.0),
    RunInput("post", "s", 0.0, 10.0, "optimal: window after the manoeuvre (desired tip "
             "held at its end)", 0.0),
    RunInput("rate_weight", "unit^2 s^2/(N m)^2", 0.0, 1.0, "optimal: weight of "
             "int |dtau/dt|^2 dt against int |tip error|^2 dt", 1e-10),
    RunInput("window", "s", 0.0, 1000.0, "optimal: length of each receding-horizon NLP "
             "(0: automatic, one NLP up to 4000 intervals, else windows)", 0.0),
    RunInput("overlap", "s", 0.0, 10.0, "optimal: the part of each window re-solved by "
             "the next one (not committed)", 1.0),
    # the loop around the plant
    RunInput("Ts", "s", 1e-7, 1.0, "controller / sample period", 1e-3, option_name="--Ts"),
    RunInput("kp", "N m/rad", 0.0, 1e9, "PD position gains, one per joint", kind="vector"),
    RunInput("kd", "N m s/rad", 0.0, 1e9, "PD velocity gains, one per joint", kind="vector"),
    RunInput("kp_scale", "", 0.0, 1e6, "factor on the PD position gains", 1.0),
    RunInput("kd_scale", "", 0.0, 1e6, "factor on the PD velocity gains", 1.0),
    RunInput("tau_max", "N m", 0.0, 1e9, "torque saturation (0: none)", 0.0),
    RunInput("quantum", "rad", 0.0, 1.0, "encoder resolution (0: exact)", 0.0),
    RunInput("noise", "rad", 0.0, 1.0, "encoder noise: standard deviation of the measured "
             "joint angles (0: none); rates then come from backward differences", 0.0),
    RunInput("theta0", "rad", -1e3, 1e3, "start joint angles, or the guess that picks the "
             "IK branch", kind="angle"),
    RunInput("theta_star", "rad", -1e3, 1e3, "--model modal: the joint angles the modes "
             "are frozen at", kind="angle"),
    # the plant (plant/model mismatch; URDF arms: the plant's inertias)
    RunInput("plant_payload", "kg", *_MASS, "plant's payload mass (the [payload], else the "
             "last body's tip; its inertia scales with it)", old=("payload_mass",)),
    RunInput("plant_ei_scale", "", *_SCALE, "plant's EI of every flexible arm x S", 1.0,
             old=("ei_scale",)),
    RunInput("plant_armature_scale", "", 0.0, _SCALE[1], "plant's armature of every joint "
             "x S", 1.0, old=("armature_scale",)),
    RunInput("mass_scale", "", *_SCALE, "rigid URDF arms: plant body inertias x S (one "
             "factor, or one per body)", 1.0, kind="vector"),
)}

MAX_SAMPLES = 10_000_000      # samples of one run (T / Ts): memory of its time series


def check_period(Ts: float, T: float | None = None, what: str = "manoeuvre") -> float:
    """The controller period: in RUN_INPUTS["Ts"]'s range and, given the run's duration
    T, at most a tenth of it and at most MAX_SAMPLES samples. InputError names --Ts."""
    Ts = RUN_INPUTS["Ts"].check(Ts)
    if T is not None:
        if T / Ts > MAX_SAMPLES:
            raise InputError(f"--Ts {Ts:g}: the {T:g} s {what} would need {T / Ts:.3g} "
                             f"samples (at most {MAX_SAMPLES:g})")
        if Ts > T / 10:
            raise InputError(f"--Ts {Ts:g}: longer than a tenth of the {T:g} s {what}")
    return Ts


# a former spelling -> the run input that replaced it
RENAMED: dict[str, str] = {o: r.name for r in RUN_INPUTS.values() for o in r.old}


def markdown_table() -> str:
    """The table of docs/inputs.md (tests/test_docs.py compares the two)."""
    rows = ["| name | option | unit | range | default | meaning |",
            "|---|---|---|---|---|---|"]
    for r in RUN_INPUTS.values():
        dflt = f"{r.default:g}" if r.default is not None else ""
        rows.append(f"| `{r.name}` | `{r.option}` | {r.unit} | {r.range_text()} | {dflt} | "
                    f"{r.meaning.replace('|', '&#124;')} |")
    return "\n".join(rows) + "\n"


def finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def nonneg(text: str) -> float:
    v = finite(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def positive(text: str) -> float:
    v = finite(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def int_in(lo: int, hi: int):
    def f(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {v}")
        return v
    f.__name__ = "integer"
    return f


ANGLE_MAX = 1e3    # rad: the largest angle any input takes (about 160 turns)


def angle(text: str) -> float:
    """A joint angle [rad]: finite and within +-ANGLE_MAX (1000 rad, about 160 turns)."""
    v = finite(text)
    if abs(v) > ANGLE_MAX:
        raise argparse.ArgumentTypeError(f"{text!r} rad is not a joint angle (|theta| <= 1000)")
    return v


def vector(values, n: int, option: str, what: str):
    """A vector option given with the right number of entries, else InputError."""
    if values is None:
        return None
    if len(values) != n:
        raise InputError(f"{option}: needs {n} {what}, got {len(values)} "
                         f"({' '.join(f'{v:g}' for v in values)})")
    return list(values)
