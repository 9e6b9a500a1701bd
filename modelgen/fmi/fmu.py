"""Build a Functional Mock-up Unit (FMI 2.0 or 3.0) from a robot description.

One list of variables (`variables`) is the source of truth: the model description (XML)
and the C table of the FMU (mg_fmu_config.h, read by runtime_c/fmi/mg_fmu.c) are both
written from it, so names, value references, ranges and start values cannot disagree.
Both are jinja2 templates (templates/fmu_model_description.xml.j2, fmu_config.h.j2,
fmu_build_description.xml.j2): Python computes the values, the templates lay them out,
and the XML ones escape every value by one rule (xml_escape).
The feedforward parameters, their units, ranges and defaults and the method names come
from the registry (modelgen/native/feedforward.py); nothing here lists them.

Kinds: "plant" (planar flexible plant: model exchange and co-simulation), "feedforward"
and "closed-loop" (co-simulation, one controller sample per period Ts), and for rigid URDF
arms "plant" (model exchange and co-simulation of M_s(q) qdd = tau - nle_s(q, qd)).
docs/fmi.md describes every variable and the timing conventions.
"""
from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import jinja2
from markupsafe import Markup

from modelgen import __version__
from modelgen.description.inputs import RUN_INPUTS
from modelgen.description.outputs import OUTPUTS
from modelgen.native import feedforward as ffreg
from modelgen.native.build import STRICT, BuildError, compiler
from modelgen.emit.common import environment
from modelgen.resources import RUNTIME

FMI_DIR = RUNTIME / "fmi"
KINDS = ("plant", "feedforward", "closed-loop")
KIND_CODE = {"plant": 1, "feedforward": 2, "closed-loop": 3, "rigid-plant": 4}
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
INF = math.inf
MAX_NSUB = 1000000
ELASTIC = "m.kg(1/2)"      # unit of an elastic coordinate (Modelica unit syntax)
OPEN_MIN = 1e-9            # declared min of a parameter whose range is open at 0
# theta0 of a feedforward or closed-loop FMU when none is given: the first joint at 0, the
# others bent by this angle [rad] (the straight arm, theta = 0, is a singular configuration
# of a planar chain's tip Jacobian: the feedforward's inverse fails there)
REGULAR_BEND = 0.5

# unit name -> SI base-unit exponents (FMI <UnitDefinitions>)
UNITS = {"m": dict(m=1), "rad": dict(rad=1), "s": dict(s=1), "1/s": dict(s=-1),
         "m/s": dict(m=1, s=-1), "m/s2": dict(m=1, s=-2), "rad/s": dict(rad=1, s=-1),
         "rad/s2": dict(rad=1, s=-2), "N.m": dict(kg=1, m=2, s=-2),
         "N.m/rad": dict(kg=1, m=2, s=-2, rad=-1), "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1),
         "1": {}, "1/(kg.m)": dict(kg=-1, m=-1), "rad/(kg.m2)": dict(rad=1, kg=-1, m=-2),
         # the elastic coordinates: the mode shapes psi are mass-normalised (int psi psi^T
         # dm = I, so psi is in kg^-1/2 and the deflection psi^T q_e in m); FMI base units
         # have integer exponents, so these carry their name only
         ELASTIC: None, ELASTIC + "/s": None, ELASTIC + "/s2": None}


class FMUError(ValueError):
    """A build option is wrong; str() names it and the value."""


@dataclass
class Var:
    name: str
    block: str                 # the C offset macro MGF_O_<block> of its block
    causality: str             # parameter | input | output | local | independent
    variability: str           # fixed | tunable | continuous | discrete
    start: float | None = None
    unit: str = ""
    description: str = ""
    lo: float = -INF
    hi: float = INF
    type: str = "Real"         # Real | Integer | Enumeration
    enum: str | None = None    # declared type of an Enumeration
    derivative: int | None = None   # vr of the state this is the derivative of
    vr: int = 0


MAX_MAN_VALUES = 3_000_000   # entries of a built-in manoeuvre table (24 MB of doubles)


@dataclass
class Manoeuvre:
    """A desired tip trajectory sampled at Ts (sample k at t0 + k Ts), built into a
    feedforward or closed-loop FMU: p, pd, pdd are n x n_out."""
    name: str
    p: list
    pd: list
    pdd: list

    @property
    def n(self) -> int:
        return len(self.p)

    @classmethod
    def of(cls, name, p, pd, pdd, nout: int) -> "Manoeuvre":
        rows = [[[float(x) for x in r] for r in a] for a in (p, pd, pdd)]
        n = len(rows[0])
        if n < 1 or any(len(a) != n for a in rows) or any(
                len(r) != nout for a in rows for r in a):
            raise FMUError(f"--manoeuvre {name}: needs the same number (>= 1) of samples of "
                           f"p_d, pd_d, pdd_d with {nout} entries each")
        if 3 * n * nout > MAX_MAN_VALUES:
            raise FMUError(f"--manoeuvre {name}: {n} samples are too many to build into the "
                           f"FMU (at most {MAX_MAN_VALUES // (3 * nout)}; use a longer --Ts "
                           "or feed the inputs)")
        if not all(math.isfinite(x) for a in rows for r in a for x in r):
            raise FMUError(f"--manoeuvre {name}: a sample is not finite")
        return cls(str(name), *rows)


def c_methods() -> list:
    """The registry's methods with a row in the C table (the causal ones, stepped one
    sample at a time); an offline method such as the optimal feedforward has none."""
    return [m for m in ffreg.METHODS.values() if m.c_names]


def c_params() -> list:
    """The registry's parameters that are fields of mg_ff_args."""
    return [p for p in ffreg.PARAMS.values() if getattr(p, "c_arg", True)]


def _unit(u: str) -> str:
    u = u.strip().replace(" ", ".")
    return u


def _rate(u: str, k: int) -> str:
    return u if k == 0 else f"{u}/s" if k == 1 else f"{u}/s2"


class Builder:
    """The variables of one FMU kind for one model, in value-reference order."""

    def __init__(self):
        self.vars: list[Var] = []
        self.blocks: dict[str, int] = {}
        self.enums: dict[str, list[tuple[str, str]]] = {}
        self.manoeuvre: Manoeuvre | None = None

    def block(self, block, names, **kw):
        self.blocks.setdefault(block, len(self.vars))
        starts = kw.pop("starts", None)
        descs = kw.pop("descs", None)
        units = kw.pop("units", None)
        for i, nm in enumerate(names):
            v = Var(nm, block, **kw)
            if starts is not None:
                v.start = float(starts[i])
            if descs is not None:
                v.description = descs[i]
            if units is not None:
                v.unit = units[i]
            v.vr = len(self.vars)
            self.vars.append(v)
        return self

    def one(self, block, name, **kw):
        return self.block(block, [name], **kw)


def _vec(name, n):
    return [f"{name}[{i + 1}]" for i in range(n)]


@dataclass
class ModelInfo:
    """What the FMU needs to know of the model: planar Robot or rigid URDF arm."""
    cname: str
    name: str
    spatial: bool
    N: int            # joints
    nq: int           # coordinates (= N for a rigid arm)
    nout: int         # tip output entries (planar: the output type; rigid: position 3)
    out_labels: tuple
    out_units: tuple
    joint_names: tuple

    @classmethod
    def of(cls, robot) -> "ModelInfo":
        if hasattr(robot, "n_q"):
            ot = OUTPUTS[robot.output]
            return cls(robot.cname, robot.name, False, robot.n_joints, robot.n_q, robot.n_out,
                       tuple(ot.labels), tuple(ot.units),
                       tuple(f"joint {i + 1}" for i in range(robot.n_joints)))
        return cls(robot.cname, robot.name, True, robot.n, robot.n, 3, ("x", "y", "z"),
                   ("m", "m", "m"), tuple(robot.joint_names))


def variables(mi: ModelInfo, kind: str, opts: dict) -> Builder:
    """The variables of an FMU of `kind` ("plant", "feedforward", "closed-loop",
    "rigid-plant") with start values from opts."""
    N, nq, no = mi.N, mi.nq, mi.nout
    b = Builder()
    b.one("TIME", "time", causality="independent", variability="continuous", unit="s",
          description="simulation time")
    jn = mi.joint_names
    ang = ["rad"] * N
    if kind in ("plant", "rigid-plant"):
        b.block("TAU_IN", _vec("tau", N), causality="input", variability="continuous",
                starts=opts.get("tau_start") or [0.0] * N, unit="N.m",
                descs=[f"joint torque of {j} (held over each co-simulation period; start: "
                       "the holding torque at theta0)" for j in jn])
        b.block("P", _vec("p", no), causality="output", variability="continuous",
                units=list(mi.out_units), descs=[f"tip {lbl}" for lbl in mi.out_labels])
        if kind == "rigid-plant":
            b.block("R", [f"R[{i + 1},{j + 1}]" for j in range(3) for i in range(3)],
                    causality="output", variability="continuous", unit="1",
                    descs=[f"end-frame rotation (world <- end), row {i + 1} column {j + 1}"
                           for j in range(3) for i in range(3)])
        b.block("TH", _vec("theta", N), causality="output", variability="continuous",
                units=ang, descs=[f"angle of {j}" for j in jn])
        b.block("THD", _vec("thetad", N), causality="output", variability="continuous",
                unit="rad/s", descs=[f"rate of {j}" for j in jn])
        qdesc = [f"angle of {j}" for j in jn] + [f"elastic coordinate {i + 1}"
                                                for i in range(nq - N)]
        qunit = ang + [ELASTIC] * (nq - N)
        b.block("Q", _vec("q", nq), causality="local", variability="continuous",
                units=qunit, descs=["state: " + d for d in qdesc])
        b.block("QD", _vec("qd", nq), causality="local", variability="continuous",
                units=[u + "/s" for u in qunit],
                descs=["state: rate of " + d for d in qdesc])
        q0 = b.blocks["Q"]
        b.block("DQ", [f"der(q[{i + 1}])" for i in range(nq)], causality="local",
                variability="continuous", units=[u + "/s" for u in qunit],
                descs=[f"derivative of q[{i + 1}]: rate of {d}" for i, d in enumerate(qdesc)])
        for i in range(nq):
            b.vars[-nq + i].derivative = q0 + i
        b.block("DQD", [f"der(qd[{i + 1}])" for i in range(nq)], causality="local",
                variability="continuous", units=[u + "/s2" for u in qunit],
                descs=[f"derivative of qd[{i + 1}]: acceleration of {d}"
                       for i, d in enumerate(qdesc)])
        for i in range(nq):
            b.vars[-nq + i].derivative = q0 + nq + i
    else:
        ou = list(mi.out_units)
        for blk, nm, k, what in (("P_D", "p_d", 0, "desired tip"), ("PD_D", "pd_d", 1,
                                 "desired tip rate of"),
                                 ("PDD_D", "pdd_d", 2, "desired tip acceleration of")):
            b.block(blk, _vec(nm, no), causality="input", variability="discrete",
                    starts=[x if k == 0 else 0.0 for x in opts["p_start"]],
                    units=[_rate(u, k) for u in ou],
                    descs=[f"{what} {lbl} (sample k, held over the period)"
                           for lbl in mi.out_labels])
        b.block("TAU_FF", _vec("tau_ff", N), causality="output", variability="discrete",
                unit="N.m", descs=[f"feedforward torque of {j}, last sample" for j in jn])
        b.block("THETA_D", _vec("theta_d", N), causality="output", variability="discrete",
                unit="rad", descs=[f"joint reference of {j}, last sample" for j in jn])
        b.block("THETAD_D", _vec("thetad_d", N), causality="output", variability="discrete",
                unit="rad/s", descs=[f"joint rate reference of {j}, last sample" for j in jn])
        b.block("P_FF", _vec("p_ff", no), causality="output", variability="discrete",
                units=ou, descs=[f"tip {lbl} of the feedforward model, last sample"
                                 for lbl in mi.out_labels])
        if kind == "closed-loop":
            b.block("TAU_OUT", _vec("tau", N), causality="output", variability="discrete",
                    unit="N.m", descs=[f"torque applied to {j} over the last period" for j in jn])
            b.block("P", _vec("p", no), causality="output", variability="continuous",
                    units=ou, descs=[f"plant tip {lbl}" for lbl in mi.out_labels])
            b.block("TH", _vec("theta", N), causality="output", variability="continuous",
                    units=ang, descs=[f"plant angle of {j}" for j in jn])
            b.block("THD", _vec("thetad", N), causality="output", variability="continuous",
                    unit="rad/s", descs=[f"plant rate of {j}" for j in jn])
            qunit = ang + [ELASTIC] * (nq - N)
            qdesc = [f"angle of {j}" for j in jn] + [f"elastic coordinate {i + 1}"
                                                    for i in range(nq - N)]
            b.block("Q", _vec("q", nq), causality="local", variability="continuous",
                    units=qunit, descs=["plant " + d for d in qdesc])
            b.block("QD", _vec("qd", nq), causality="local", variability="continuous",
                    units=[u + "/s" for u in qunit],
                    descs=["plant rate of " + d for d in qdesc])
    # parameters
    th0 = list(opts["theta0"])
    b.block("THETA0", _vec("theta0", N), causality="parameter", variability="fixed",
            starts=th0, units=ang, lo=-1e3, hi=1e3,
            descs=[f"start angle of {j} (at rest: elastic coordinates in the static "
                   "equilibrium under gravity, 0 without)" for j in jn])
    b.one("TS", "Ts", causality="parameter", variability="fixed", start=opts["Ts"], unit="s",
          lo=RUN_INPUTS["Ts"].lo, hi=RUN_INPUTS["Ts"].hi, description="controller / zero-order-hold period: every "
          "communication step is a whole number of periods")
    if kind in ("plant", "closed-loop", "rigid-plant"):
        b.one("NSUB", "nsub", causality="parameter", variability="fixed", type="Integer",
              start=opts.get("nsub", 0) or (4 if kind == "rigid-plant" else 0), lo=0,
              hi=MAX_NSUB,
              description=("RK4 sub-steps per period of the rigid plant" if kind == "rigid-plant"
                           else "ROS34PW2 sub-steps per period of the plant (0: the rule of "
                                "mg_loop.h, from the slow modes)"))
    if kind in ("plant", "closed-loop"):
        b.one("DSCALE", "damping_scale", causality="parameter", variability="tunable",
              start=opts.get("damping_scale", 1.0), lo=0.0, hi=1e3, unit="1",
              description="plant damping D = damping_scale x the description's D "
                          "(tunable during the simulation)")
    if kind == "rigid-plant":
        ms = RUN_INPUTS["mass_scale"]
        b.block("MSCALE", _vec(ms.name, N), causality="parameter", variability="tunable",
                starts=opts.get("mass_scale") or [1.0] * N, lo=ms.lo, hi=ms.hi, unit="1",
                descs=[f"inertia factor of the body moved by {j} (mass, first and second "
                       "moments; a payload change; tunable)" for j in jn])
    if kind in ("feedforward", "closed-loop"):
        # d (torque -> output acceleration) is (m/s2)/(N m) on position rows and
        # (rad/s2)/(N m) on angle rows; its singular values have a unit only if one applies
        sigma_unit = {("m",): "1/(kg.m)", ("rad",): "rad/(kg.m2)"}.get(
            tuple(sorted(set(mi.out_units))), "1")
        methods = c_methods()
        b.enums["FeedforwardMethod"] = [(m.name, m.summary) for m in methods]
        b.enums["FeedforwardModel"] = [("full", "the full model"),
                                       ("modal", "modes frozen at theta_star")]
        b.one("METHOD", "method", causality="parameter", variability="fixed",
              type="Enumeration", enum="FeedforwardMethod", lo=1, hi=len(methods),
              start=1 + [m.name for m in methods].index(opts.get("ff", ffreg.DEFAULT)),
              description="feedforward method (the rows of runtime_c/mg_ff.c)")
        b.one("MODEL", "model", causality="parameter", variability="fixed", type="Enumeration",
              enum="FeedforwardModel", lo=1, hi=2,
              start=1 + ("full", "modal").index(opts.get("model", "full")),
              description="full model, or modes frozen at theta_star")
        vals = opts.get("params") or {}
        for p in c_params():
            # an open bound at 0 is declared as OPEN_MIN (FMI's min is inclusive)
            lo = p.lo if not p.lo_open else (OPEN_MIN if p.lo == 0 else
                                             math.nextafter(p.lo, INF))
            hi = p.hi if not p.hi_open or p.hi == INF else math.nextafter(p.hi, -INF)
            u = _unit(p.unit) or ("1" if p.name != "sigma_min" else sigma_unit)
            b.one("FF_" + p.c_field.upper(), p.name, causality="parameter",
                  variability="fixed", start=vals.get(p.name, p.default),
                  unit=u if u in UNITS else "", lo=lo, hi=hi,
                  description=f"{p.help}{'' if u in UNITS or not u else ' [' + p.unit + ']'}"
                  f"{' (d mixes m and rad rows: a plain number)' if p.name == 'sigma_min' and u == '1' else ''} "
                  f"(CLI {p.option}; applies to: "
                  f"{', '.join(m.name for m in methods if p.name in m.params) or 'none'})")
        ts = opts.get("theta_star")
        b.block("THETA_STAR", _vec("theta_star", N), causality="parameter", variability="fixed",
                starts=list(ts) if ts is not None else th0, units=ang, lo=-1e3, hi=1e3,
                descs=[f"model = modal: angle of {j} the modes are frozen at" for j in jn])
    if kind == "closed-loop":
        kp, kd = opts["kp"], opts["kd"]
        b.block("KP", _vec("Kp", N), causality="parameter", variability="fixed", starts=kp,
                unit="N.m/rad", lo=0.0, hi=RUN_INPUTS["kp"].hi, descs=[f"PD position gain of {j}" for j in jn])
        b.block("KD", _vec("Kd", N), causality="parameter", variability="fixed", starts=kd,
                unit="N.m.s/rad", lo=0.0, hi=RUN_INPUTS["kd"].hi, descs=[f"PD rate gain of {j}" for j in jn])
        b.one("TAU_MAX", "tau_max", causality="parameter", variability="fixed",
              start=opts.get("tau_max", 0.0), unit="N.m", lo=RUN_INPUTS["tau_max"].lo,
              hi=RUN_INPUTS["tau_max"].hi,
              description="torque saturation |tau_i| <= tau_max (0: none)")
        b.one("QUANTUM", "quantum", causality="parameter", variability="fixed",
              start=opts.get("quantum", 0.0), unit="rad", lo=RUN_INPUTS["quantum"].lo,
              hi=RUN_INPUTS["quantum"].hi,
              description="encoder resolution (0: exact angles and rates)")
    man = opts.get("manoeuvre")
    if man is not None and kind in ("feedforward", "closed-loop"):
        b.manoeuvre = man
        b.one("USE_MAN", "use_builtin_manoeuvre", causality="parameter", variability="fixed",
              type="Integer", start=1, lo=0, hi=1,
              description=f"1: sample k takes p_d, pd_d, pdd_d from the built-in manoeuvre "
                          f"{man.name} ({man.n} samples, the last held after its end) and "
                          "the inputs are ignored; 0: from the inputs")
    return b


# ------------------------------------------------------------------ C configuration

def _cnum(x: float) -> str:
    if x == INF:
        return "HUGE_VAL"
    if x == -INF:
        return "-HUGE_VAL"
    return repr(float(x))


def _cstr(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


_XML_ESCAPES = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "\n": "&#10;",
                "\r": "&#13;", "\t": "&#9;"}


def xml_escape(v) -> Markup:
    """The one escaping rule of the XML templates: a value is text inside a double-quoted
    attribute or an element (&, <, >, " and the whitespace controls as references)."""
    if isinstance(v, Markup):       # a macro's output: already escaped
        return v
    return Markup("".join(_XML_ESCAPES.get(c, c) for c in ("" if v is None else str(v))))


def _templates(xml: bool) -> jinja2.Environment:
    """The C header's environment (emit.common's, with cnum) or the XML one, in which
    every value written by `{{ }}` passes xml_escape (autoescape with it as finalize)."""
    env = environment()
    env.filters["cnum"] = _cnum
    if xml:
        env.autoescape = True
        env.finalize = xml_escape
    return env


def config_header(mi: ModelInfo, kind: str, b: Builder, ident: str, token: str,
                  effects=(None, 0.0, 0)) -> str:
    """mg_fmu_config.h from templates/fmu_config.h.j2; `effects` (check_plant_effects):
    the joint friction (mg_loop_params.friction) or None, the drive's bandwidth and delay."""
    fr, bw, delay = effects
    causality = {"parameter": "p", "input": "i", "output": "o", "local": "l",
                 "independent": "t"}
    rows = [dict(name=v.name, type="r" if v.type == "Real" else "i",
                 causality=causality[v.causality], variability=v.variability[0],
                 start=v.start or 0.0, lo=v.lo, hi=v.hi) for v in b.vars]
    man = None
    if "USE_MAN" in b.blocks:
        m = b.manoeuvre
        man = dict(name=m.name, n=m.n, rows=[[float(x) for x in (*m.p[k], *m.pd[k], *m.pdd[k])]
                                             for k in range(m.n)])
    ff = kind in ("feedforward", "closed-loop")
    return _templates(False).get_template("fmu_config.h.j2").render(
        version=__version__, ident=ident, token=token, cname=mi.cname, kind=kind,
        code=KIND_CODE[kind], N=mi.N, nq=mi.nq, nout=mi.nout,
        nout_fk=12 if mi.spatial else mi.nout,
        has_me=1 if kind in ("plant", "rigid-plant") else 0, blocks=b.blocks, vars=rows,
        friction=None if fr is None else [float(x) for x in fr], bandwidth=float(bw),
        delay=int(delay),
        manoeuvre=man, ff=ff, ffparams=[p.c_field for p in c_params()] if ff else [],
        ff_rows=[[m.c_names.get("full"), m.c_names.get("modal")] for m in c_methods()]
        if ff else [])


# ------------------------------------------------------------------ model description

def _num(x) -> str:
    return repr(float(x)) if isinstance(x, float) else str(x)


def _initial(v: Var):
    if v.causality == "parameter":
        return "exact"
    if v.causality in ("output", "local"):
        return "calculated"
    return None


def _start(v: Var):
    if v.causality in ("parameter", "input"):
        return int(v.start) if v.type != "Real" else _num(float(v.start))
    return None


def _bounds(v: Var):
    lo = None if v.lo == -INF else (int(v.lo) if v.type != "Real" else _num(v.lo))
    hi = None if v.hi == INF else (int(v.hi) if v.type != "Real" else _num(v.hi))
    return lo, hi


def model_description(mi: ModelInfo, kind: str, b: Builder, fmi: int, ident: str, token: str,
                      sources: list[str], stop: float) -> str:
    """modelDescription.xml (FMI 2.0 or 3.0) from templates/fmu_model_description.xml.j2;
    here only the values, the template escapes them."""
    has_me = kind in ("plant", "rigid-plant")
    Ts = next(v.start for v in b.vars if v.name == "Ts")
    what = {"plant": "the flexible plant", "rigid-plant": "the rigid plant",
            "feedforward": "the feedforward", "closed-loop": "the PD loop around the plant "
            "with the feedforward"}[kind]
    units = sorted({v.unit for v in b.vars if v.unit})
    for u in units:
        if u not in UNITS:
            raise FMUError(f"unit {u!r} has no FMI definition")
    outs = [v for v in b.vars if v.causality == "output"]
    states = [v for v in b.vars if v.block in ("Q", "QD")] if has_me else []
    ders = [v for v in b.vars if v.derivative is not None] if has_me else []
    # FMU states for every kind; directional derivatives for the plants (fd_derivs;
    # every model has them, planar ones above FD_DERIVS_MAX_NQ too)
    st = "FMUstate" if fmi == 2 else "FMUState"
    caps = [(f"canGetAndSet{st}", "true"), (f"canSerialize{st}", "true")]
    if has_me:
        caps.append(("providesDirectionalDerivative" + ("" if fmi == 2 else "s"), "true"))
    tag = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration"}
    rows = [dict(name=v.name, vr=v.vr, description=v.description, causality=v.causality,
                 variability=v.variability, initial=_initial(v), type=v.type,
                 tag=tag[v.type], enum=v.enum, unit=v.unit, lo=_bounds(v)[0],
                 hi=_bounds(v)[1], start=_start(v), derivative=v.derivative)
            for v in b.vars]
    return _templates(True).get_template("fmu_model_description.xml.j2").render(
        fmi=fmi, model_name=f"{mi.name} {kind}", token=token, ident=ident,
        description=f"modelgen {kind} FMU of {mi.name}: {what} (docs/fmi.md)",
        tool=f"modelgen {__version__}", has_me=has_me, caps=caps, sources=sources,
        units=[(u, UNITS[u]) for u in units], enums=list(b.enums.items()),
        stop=_num(float(stop)), Ts=_num(float(Ts)), vars=rows, outputs=outs,
        derivatives=ders, initial_unknowns=sorted(outs + states + ders, key=lambda v: v.vr))


def build_description(ident: str, sources: list[str]) -> str:
    """sources/buildDescription.xml (FMI 3.0) from templates/fmu_build_description.xml.j2."""
    return _templates(True).get_template("fmu_build_description.xml.j2").render(
        ident=ident, sources=sources)


# ------------------------------------------------------------------ sources and build

PLANAR_RT = {"plant": ("mg_linalg.c", "mg_loop.c", "mg_equil.c"),
             "feedforward": ffreg.SOURCES,
             "closed-loop": ffreg.SOURCES + ("mg_loop.c",),
             "rigid-plant": ("mg_linalg.c", "mg_ctl.c")}   # mg_ctl_plant_rhs


def model_files(robot, spatial: bool) -> dict[str, bytes]:
    """The generated model's own C files (the descriptor and its functions)."""
    if spatial:
        from modelgen.emit import spatial as em
    else:
        from modelgen.emit import planar as em
    files = em.render(robot)
    m = robot.cname
    keep = [f"{m}_casadi.c", f"{m}_casadi.h", f"{m}_model.c", f"{m}_model.h"]
    return {k: files[k] for k in keep}


def sources(robot, mi: ModelInfo, kind: str, fmi: int, config: str) -> dict[str, bytes]:
    files = model_files(robot, mi.spatial)
    rt_c = list(dict.fromkeys(PLANAR_RT[kind]))
    if kind == "rigid-plant" and "#define MGF_HAS_FRICTION" in config:
        rt_c += ["mg_loop.c", "mg_equil.c"]      # mg_loop_friction's slope for the ME Jacobian
    for h in sorted(RUNTIME.glob("*.h")):
        files[h.name] = h.read_bytes()
    for c in rt_c:
        files[c] = (RUNTIME / c).read_bytes()
    for f in ("mg_fmu.h", "mg_fmu.c", f"mg_fmu{fmi}.c", *FMI_HEADERS[fmi]):
        files[f] = (FMI_DIR / f).read_bytes()
    files["mg_fmu_config.h"] = config.encode()
    return files


def c_sources(files: dict) -> list[str]:
    return sorted(k for k in files if k.endswith(".c"))


def compile_binary(src: Path, names: list[str], out: Path, extra=("-O2",)) -> None:
    cmd = [compiler(), *STRICT, *extra, "-fPIC", "-shared", "-fvisibility=hidden", "-I",
           str(src), "-o", str(out), *(str(src / n) for n in names), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise BuildError(f"compiling the FMU failed:\n$ {' '.join(cmd)}\n{r.stderr}")


def regular_theta0(n: int) -> list[float]:
    """The start angles of a feedforward or closed-loop FMU built without theta0: joint 1
    at 0, every further joint bent by REGULAR_BEND (away from the straight arm, where a
    planar chain's tip Jacobian is singular)."""
    return [0.0] + [REGULAR_BEND] * (n - 1)


def rest_at(robot, theta) -> tuple[list[float], list[float]]:
    """The planar model at rest at joint angles theta: its tip output and the joint
    torques that hold it, in the static equilibrium under gravity (q_e = 0 and zero
    torques without [gravity]), where the FMUs' runtimes start (mg_equil.h)."""
    if getattr(robot, "gravity", None) is None:
        from modelgen.planar.functions import functions
        fk = {g.slot: g.fn for g in functions(robot)}["fk"]
        q = list(theta) + [0.0] * (robot.n_q - robot.n_joints)
        return [float(x) for x in list(fk(q).full().ravel())], [0.0] * robot.n_joints
    from modelgen.planar.equilibrium import equilibrium
    eq = equilibrium(robot, theta)
    return [float(x) for x in eq.output], [float(x) for x in eq.tau]


def tip_at(robot, theta) -> list[float]:
    """The planar model's tip output at rest at theta (q = (theta, 0) without gravity,
    the static equilibrium with it): the desired-tip inputs' start values, so that an FMU
    with its inputs unconnected holds still."""
    return rest_at(robot, theta)[0]


def check_plant_effects(robot, kind: str):
    """The description's plant effects as mg_loop_params takes them (plant_effects), or
    FMUError for what this kind cannot model. Joint friction (`[[body]] friction`, smooth
    in the joint rate) is in every planar FMU: the co-simulation plants run it in mg_loop,
    the model-exchange plant adds it to the right-hand side and to its directional
    derivatives; the URDF plant's (<dynamics damping friction>) is in mg_ctl_plant_rhs, and
    in its directional derivatives the same way. [actuator] (the drive lag and the one-sample delay) needs the
    closed-loop FMU: the plant FMU also offers model exchange, whose continuous states
    cannot hold a sample delay, and the lag's N states are not among them."""
    from modelgen.native.runtime import plant_effects
    if kind == "rigid-plant":
        # <dynamics damping friction> (urdf.Body.friction): mg_ctl_plant_rhs's friction,
        # the same values mg_ctl's loops take (`modelgen control`)
        return plant_effects(robot)[0], 0.0, 0
    fr, bw, delay = plant_effects(robot)
    if kind == "plant" and (bw or delay):
        keys = ", ".join(f"{k} = {v:g}" for k, v in (("bandwidth", bw), ("delay", delay)) if v)
        raise FMUError(f"--kind plant: {robot.name} has [actuator] {keys}; "
                       "the plant FMU offers model exchange, whose continuous states cannot "
                       "hold a sample delay (nor do they hold the lag's states): use --kind "
                       "closed-loop (co-simulation, the C loop's plant models them), or "
                       "remove [actuator] for the plant FMU")
    if kind == "feedforward":
        return None, 0.0, 0     # no plant in it
    return fr, bw, delay


def identifier(mi: ModelInfo, kind: str) -> str:
    return f"{mi.cname}_{kind.replace('-', '_')}"


def build(robot, kind: str, out, fmi: int = 2, *, ff: str = ffreg.DEFAULT,
          model: str = "full", params: dict | None = None, theta0=None, theta_star=None,
          Ts: float | None = None, nsub: int = 0, kp=None, kd=None, tau_max: float = 0.0,
          quantum: float = 0.0, damping_scale: float = 1.0, mass_scale=None,
          stop: float | None = None, manoeuvre: Manoeuvre | None = None,
          extra=("-O2",)) -> dict:
    """Write the FMU to `out` (atomically) and return facts about it (identifier, size,
    the variables). `params` are feedforward parameters by registry name (checked and
    completed with the registry's defaults). `manoeuvre` (feedforward and closed-loop):
    the desired tip samples built into the FMU, used when the parameter
    use_builtin_manoeuvre is 1 (its start value)."""
    mi = ModelInfo.of(robot)
    if fmi not in (2, 3):
        raise FMUError(f"--fmi {fmi}: choose 2 or 3")
    if kind not in KINDS:
        raise FMUError(f"--kind {kind}: choose from {', '.join(KINDS)}")
    if mi.spatial:
        if kind != "plant":
            raise FMUError(f"--kind {kind}: a rigid URDF arm exports its plant only (the "
                           "feedforward and closed-loop FMUs are the planar flexible "
                           "runtimes; URDF arms run mg_ctl's control laws instead)")
        kind = "rigid-plant"
    N = mi.N
    effects = check_plant_effects(robot, kind)
    for nm, vec in (("--theta0", theta0), ("--theta-star", theta_star), ("--kp", kp),
                    ("--kd", kd), ("--mass-scale", mass_scale)):
        if vec is not None and (len(vec) != N or not all(math.isfinite(x) for x in vec)):
            raise FMUError(f"{nm}: needs {N} finite values, got {list(vec)}")
    for x in mass_scale or ():
        if not RUN_INPUTS["mass_scale"].contains(x):
            raise FMUError(f"--mass-scale: {x!r} is outside "
                           f"{RUN_INPUTS['mass_scale'].range_text()}")
    Ts = Ts if Ts is not None else (2e-3 if mi.spatial else 1e-3)
    from modelgen.description.inputs import InputError, check_period
    try:
        check_period(Ts)
    except InputError as e:
        raise FMUError(str(e)) from None
    if not (0 <= nsub <= MAX_NSUB):
        raise FMUError(f"--nsub {nsub}: must be between 0 and {MAX_NSUB}")
    values = None
    if kind in ("feedforward", "closed-loop"):
        if ff in ffreg.METHODS and ff not in [m.name for m in c_methods()]:
            raise FMUError(f"--ff {ff}: computed offline over the whole manoeuvre, it has no "
                           "per-sample C step to put in an FMU (choose from "
                           f"{', '.join(m.name for m in c_methods())})")
        values = ffreg.resolve(ff, dict(params or {}), model)
    if manoeuvre is not None:
        if kind not in ("feedforward", "closed-loop"):
            raise FMUError(f"--builtin-manoeuvre: applies to --kind feedforward and "
                           f"closed-loop (the {kind} FMU's input is the joint torque)")
        manoeuvre = Manoeuvre.of(manoeuvre.name, manoeuvre.p, manoeuvre.pd, manoeuvre.pdd,
                                 mi.nout)
        if stop is None:
            stop = (manoeuvre.n - 1) * Ts
    if kind == "closed-loop" and (kp is None or kd is None):
        raise FMUError("--kp/--kd: the closed-loop FMU needs the PD gains")
    if theta0 is None:
        theta0 = regular_theta0(N) if kind in ("feedforward", "closed-loop") else [0.0] * N
    p_start = tip_at(robot, theta0) if kind in ("feedforward", "closed-loop") else None
    # the plant's torque inputs start at the holding torques at theta0 (zero without
    # gravity), so that an unconnected plant stays at rest in its start state
    tau_start = rest_at(robot, theta0)[1] if kind == "plant" else None
    opts = dict(theta0=theta0, p_start=p_start, tau_start=tau_start, theta_star=theta_star, Ts=Ts, nsub=nsub, kp=kp, kd=kd,
                tau_max=tau_max, quantum=quantum, damping_scale=damping_scale,
                mass_scale=mass_scale, ff=ff, model=model, params=values,
                manoeuvre=manoeuvre)
    b = variables(mi, kind, opts)
    ident = identifier(mi, kind)
    # the token: a digest of what the FMU is (model, kind, version, variables)
    h = hashlib.sha256(repr((repr(robot), kind, fmi, __version__,
                             [(v.name, v.start) for v in b.vars],
                             None if manoeuvre is None else
                             (manoeuvre.p, manoeuvre.pd, manoeuvre.pdd))).encode()).hexdigest()
    token = "{%s-%s-%s-%s-%s}" % (h[:8], h[8:12], h[12:16], h[16:20], h[20:32])
    config = config_header(mi, kind, b, ident, token, effects)
    files = sources(robot, mi, kind, fmi, config)
    csrc = c_sources(files)
    md = model_description(mi, kind, b, fmi, ident, token, csrc, stop or 1.0)
    out = Path(out)
    tmp = Path(tempfile.mkdtemp(prefix=".fmu-", dir=out.parent if out.parent.exists() else None))
    try:
        src = tmp / "sources"
        src.mkdir()
        for k, v in files.items():
            (src / k).write_bytes(v)
        if fmi == 3:
            (src / "buildDescription.xml").write_text(build_description(ident, csrc))
        lic = tmp / "documentation" / "licenses"
        lic.mkdir(parents=True)
        shutil.copy(FMI_DIR / "LICENSE-FMI.txt", lic / "LICENSE-FMI.txt")
        bindir = tmp / "binaries" / PLATFORM[fmi]
        bindir.mkdir(parents=True)
        compile_binary(src, csrc, bindir / f"{ident}.so", extra)
        (tmp / "modelDescription.xml").write_text(md)
        part = out.with_name(f".{out.name}.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(tmp / "modelDescription.xml", "modelDescription.xml")
            for f in sorted(tmp.rglob("*")):
                rel = f.relative_to(tmp).as_posix()
                if f.is_file() and rel != "modelDescription.xml":
                    z.write(f, rel)
        os.replace(part, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dict(path=out, identifier=ident, kind=kind, fmi=fmi, size=out.stat().st_size,
                variables=b.vars, token=token)


def vrs(fmu_vars, prefix: str) -> list[int]:
    """Value references of the variables named prefix[1], prefix[2], ... in order."""
    return [v.vr for v in fmu_vars if v.name.startswith(prefix + "[")]
