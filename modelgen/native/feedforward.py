"""The feedforward methods: one registry read by the CLI, `simulate`, `stream`, `stability`
and the references.

The C side is the table in runtime_c/mg_ff.c (rows found by name); this module says, for
each method, which parameters apply (with their option spelling, default, unit and
range), whether a modal variant exists, which runtime sources it needs and which
independent reference implements it. Front ends never list method or parameter names
themselves: they iterate METHODS and PARAMS.

Adding a method: its C (a new runtime_c/mg_<name>.c/.h), a row in runtime_c/mg_ff.c
(and a member of mg_ff_state in mg_ff.h), an entry in METHODS below, its reference in
modelgen/checks/refsim.py. See docs/architecture.md.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field, fields

from modelgen.description.inputs import RUN_INPUTS, RunInput
from modelgen.native.cabi import FFArgs
from modelgen.resources import FEEDFORWARD_SOURCES


@dataclass(frozen=True)
class Param(RunInput):
    """A feedforward parameter: its run input (modelgen/description/inputs.py: name,
    option, unit, range, default, meaning) and its field of mg_ff_args (`c_field`; none
    for a parameter of an offline solver, c_arg False)."""
    c_field: str = ""
    c_arg: bool = True     # a field of mg_ff_args (False: used by an offline solver only)


def _param(name: str, c_field: str | None = None, c_arg: bool = True) -> Param:
    r = RUN_INPUTS[name]
    return Param(**{f.name: getattr(r, f.name) for f in fields(RunInput)},
                 c_field=c_field or name, c_arg=c_arg)


PARAMS: dict[str, Param] = {p.name: p for p in (
    _param("mu"), _param("lambda"), _param("damping"), _param("zeta"),
    _param("joint_damping"), _param("sigma_min"), _param("delta"),
    # the optimal (offline, noncausal) feedforward, modelgen/studies/optimal.py
    *(_param(n, c_arg=False) for n in ("preview", "post", "rate_weight", "window",
                                       "overlap")),
)}

_DAMPING = ("damping", "zeta", "joint_damping")


@dataclass(frozen=True)
class Method:
    """A feedforward method. `c_names` maps the model variant ("full", "modal") to the
    row of runtime_c/mg_ff.c. Its independent reference is the entry of the same name in
    modelgen/checks/refsim.py REFERENCES; an offline method's solver is the entry in
    modelgen/studies/simulate.py SOLVERS (the layers above read this registry, never the
    other way round)."""
    name: str
    summary: str
    params: tuple[str, ...]
    c_names: dict = field(default_factory=dict)
    why_not: dict = field(default_factory=dict)   # parameter -> why it does not apply
    # computed offline over the whole manoeuvre in Python; its torques then drive the C
    # loop (runtime_c/mg_replay.c). No C row, not causal.
    offline: bool = False
    # defined for as many outputs as joints only (no redundant robots): why, else ""
    square_only: str = ""

    @property
    def causal(self) -> bool:
        return not self.offline

    @property
    def models(self) -> tuple[str, ...]:
        if self.offline:
            return ("full",)
        return tuple(self.c_names)

    def c_name(self, model: str) -> str:
        if self.offline and model in self.models:
            raise ValueError(f"--ff {self.name}: computed offline over the whole manoeuvre "
                             "(noncausal), it has no causal C row; a streaming or "
                             "per-sample use needs a causal method")
        if model not in self.c_names:
            raise ValueError(f"--model {model}: the {self.name} feedforward has only "
                             f"{' and '.join(self.c_names)}")
        return self.c_names[model]


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("modified-tip", "causal inverse of the modified output J_mu = [J_r, mu J_e] "
           "(ROS2 integrated)", ("mu", "lambda") + _DAMPING,
           {"full": "modified-tip", "modal": "modified-tip-modal"}),
    Method("inner-outer", "SDRE inner-outer factorised inverse of the true tip",
           ("lambda",) + _DAMPING + ("sigma_min", "delta"),
           {"full": "inner-outer", "modal": "inner-outer-modal"},
           {"mu": "the inner-outer inverse tracks the true tip (mu = 1); --mu belongs to "
                  "--ff modified-tip"},
           square_only="the SDRE inner-outer inverse is defined for as many outputs as "
                       "joints only"),
    Method("rigid", "inverse of the equivalent rigid robot (the baseline)", (),
           {"full": "rigid"},
           {p: "the rigid inverse has no parameters" for p in PARAMS}),
    Method("optimal", "noncausal optimum over the whole manoeuvre: min int |tip error|^2 + "
           "rate-weight int |dtau/dt|^2 on the nominal model (CasADi + IPOPT, offline)",
           ("preview", "post", "rate_weight", "window", "overlap"),
           why_not={p: "the optimal feedforward uses the nominal model with the plant's own "
                       "damping and tracks the true tip; it has no inverse parameters"
                    for p in ("mu", "lambda", "damping", "zeta", "joint_damping", "sigma_min",
                              "delta")},
           offline=True),
)}
for _m in METHODS.values():   # the optimal feedforward's parameters belong to it alone
    if _m.causal:
        _m.why_not.update({p: "it belongs to --ff optimal (the offline optimum)"
                           for p in ("preview", "post", "rate_weight", "window",
                                     "overlap")
                           if p not in _m.why_not})

# the method a run uses when none is named (--ff's default everywhere: CLI, API, sweeps,
# tune, FMUs)
DEFAULT = "modified-tip"
assert DEFAULT in METHODS

# every runtime_c source the table (mg_ff.c) links, in link order (the one list is in
# modelgen/resources.py)
SOURCES = FEEDFORWARD_SOURCES


def check_robot(method: str, robot) -> None:
    """The method's refusals for this robot (ValueError naming --ff), read by every front
    end that runs a method (simulate, stream, fmu)."""
    m = METHODS[method]
    if m.square_only and robot.n_out < robot.n_joints:
        others = " or ".join(f"--ff {o.name}" for o in METHODS.values()
                             if o.causal and not o.square_only)
        raise ValueError(f"--ff {method}: {robot.name} has more joints ({robot.n_joints}) "
                         f"than outputs ({robot.n_out}); {m.square_only} (docs/runtime.md, "
                         f"'Redundant robots'): use {others}")


def resolve(method: str, given: dict, model: str = "full") -> dict:
    """The full parameter set of a method from what the user gave (name -> value, None
    for not given): checks each given value's range, refuses parameters that do not
    apply (saying why), fills defaults. ValueError names the option."""
    if method not in METHODS:
        raise ValueError(f"--ff: unknown feedforward {method!r} (choose from "
                         f"{', '.join(METHODS)})")
    m = METHODS[method]
    if m.causal or model not in m.models:
        m.c_name(model)
    out = {}
    for name, value in given.items():
        if name not in PARAMS:
            raise ValueError(_unknown(name))
        if value is None:
            continue
        p = PARAMS[name]
        if name not in m.params:
            why = m.why_not.get(name, f"it is not a parameter of the {method} feedforward")
            raise ValueError(f"{p.option} does not apply to --ff {method}: {why}")
        out[name] = p.check(value)
    if "zeta" in out and "damping" in out and out["zeta"] > 0:
        raise ValueError(f"{PARAMS['zeta'].option} and {PARAMS['damping'].option} both given: "
                         "choose one elastic damping (modal zeta or stiffness-proportional d)")
    for name in m.params:
        out.setdefault(name, PARAMS[name].default)
    if out.get("zeta", 0.0) > 0:
        out["damping"] = 0.0     # the modal damping replaces d K_ee
    return out


def _unknown(name: str) -> str:
    from modelgen.description.inputs import RENAMED
    if name in RENAMED:
        return f"feedforward parameter {name!r} is renamed {RENAMED[name]!r}"
    return f"unknown feedforward parameter {name!r} (the registry has {', '.join(PARAMS)})"


def c_args(values: dict, Ts: float, theta_star=None) -> tuple[FFArgs, object]:
    """mg_ff_args for the C table from resolved values (registry names; a name it does
    not know is refused, never ignored); returns the struct and the array it points into
    (keep it alive while C uses the struct)."""
    import numpy as np
    for name in values:
        if name not in PARAMS:
            raise ValueError(_unknown(name))
    a = FFArgs()
    for p in PARAMS.values():
        if p.c_arg:
            setattr(a, p.c_field, float(values.get(p.name, p.default)))
    a.Ts = float(Ts)
    keep = None
    if theta_star is not None:
        keep = np.ascontiguousarray(np.asarray(theta_star, dtype=float).ravel())
        a.theta_star = keep.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    return a, keep
