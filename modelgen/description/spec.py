"""Robot descriptions: TOML files validated into immutable dataclasses.

Validation is strict (unknown keys are errors) because a typo in a mass or a
stiffness silently gives a wrong model, the worst outcome for the users.
Every error names the file, the key path and what is wrong.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NoReturn

from modelgen.description.names import c_prefix
from modelgen.description.outputs import OUTPUTS as OUTPUT_TYPES

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

ROBOTS_DIR = Path(__file__).parent / "robots"
BASES = ("polynomial", "eigen")
# [model] stiffening: "none" (today's model) or "foreshortening" (the second-order axial
# shortening of every flexible arm, docs/theory.md section 1.8); bases that carry it
STIFFENING = ("none", "foreshortening")
STIFFENING_BASES = ("polynomial",)
# [gravity] direction must be a unit vector to this relative tolerance
UNIT_TOL = 1e-6
# assumed modes per arm: beyond ~30 the polynomial basis is numerically singular in double
# precision and the generated C would take hours to compile; real models use 1 to 10
MAX_MODES = 30
OUTPUTS = tuple(OUTPUT_TYPES)

# Plausibility ranges of every numeric key (SI; README "Robot descriptions"), applied by
# _Reader.number by key name. Generous around real arms (a 0.1 mm flexure to a 1 km
# boom, a milligram to 100 t, EI of a 0.1 mm polymer strip to a 3 m solid steel shaft),
# so what falls outside is a slip of units or exponents: 1e-300 m arms gave rho A = inf,
# 1e200 m links overflowed the self-tests. Inertias follow from mass x length^2 (1e5 kg
# at 1e3 m). Keys that may be 0 (rigid parts' lengths, com, inertia, armature, x,
# damping) have no lower bound: a tiny value is the harmless point-part limit. Inside
# these ranges the generated constants are finite and the checks pass even at the
# corners (tests/test_large_models.py).
PLAUSIBLE = {
    "length": (0.0, 1e3, "m"),           # hub, tip, payload
    "arm.length": (1e-4, 1e3, "m"),      # a flexible arm
    "com": (0.0, 1e3, "m"),
    "x": (0.0, 1e3, "m"),                # end_effector.x
    "mass": (1e-6, 1e5, "kg"),
    "inertia": (0.0, 1e11, "kg m^2"),    # about the part's face
    "armature": (0.0, 1e11, "kg m^2"),
    "EI": (1e-6, 1e12, "N m^2"),
    "d": (0.0, 10.0, "s"),               # D = d K: zeta_i = d omega_i / 2
    "zeta": (0.0, 10.0, ""),             # ten times critical
    "joint": (0.0, 1e6, "N m s/rad"),
    "g": (1e-6, 1e3, "m/s^2"),           # [gravity] magnitude (the Sun's surface: 274)
    # joint friction (body.friction) and the actuator ([actuator]); see Friction, Actuator
    "viscous": (0.0, 1e6, "N m s/rad"),
    "coulomb": (0.0, 1e6, "N m"),
    "stribeck": (0.0, 1e6, "N m"),
    "stribeck_velocity": (1e-6, 1e3, "rad/s"),
    "velocity": (1e-9, 1e3, "rad/s"),
    "bandwidth": (1e-3, 1e7, "rad/s"),
}


class SpecError(Exception):
    """A description is invalid; str() names file, key path and problem."""

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key, self.message = source, key, message
        where = f"{source}: {key}: " if key else f"{source}: "
        super().__init__(where + message)


@dataclass(frozen=True)
class Rigid:
    """A rigid part: length, mass, inertia about its connecting face, centroid distance."""
    length: float
    mass: float
    inertia: float
    com: float


@dataclass(frozen=True)
class Arm:
    """A uniform Euler-Bernoulli beam clamped to the hub end."""
    length: float
    mass: float
    EI: float
    modes: int
    basis: str = "polynomial"


@dataclass(frozen=True)
class Friction:
    """Joint friction torque opposing the joint rate w (docs/identification.md):

    tau_f(w) = viscous w + (coulomb + (stribeck - coulomb) exp(-(w / stribeck_velocity)^2))
               tanh(w / velocity)

    tanh(w / velocity) is the smooth stand-in for sign(w): within 1 % of it for
    |w| > 2.65 velocity. stribeck (the breakaway torque at rest) defaults to coulomb,
    which switches the Stribeck term off."""
    viscous: float = 0.0
    coulomb: float = 0.0
    stribeck: float | None = None
    stribeck_velocity: float = 0.1
    velocity: float = 0.01


@dataclass(frozen=True)
class Actuator:
    """The joint drives: a first-order current-loop lag tau' = bandwidth (tau_c - tau)
    (bandwidth in rad/s; absent: none) and a computation delay of `delay` controller
    samples (0 or 1) between measuring and applying the torque."""
    bandwidth: float = 0.0
    delay: int = 0


@dataclass(frozen=True)
class Body:
    hub: Rigid
    arm: Arm | None
    tip: Rigid | None
    armature: float = 0.0
    friction: Friction | None = None

    @property
    def length(self) -> float:
        """Undeformed distance from this joint to the next one."""
        return (self.hub.length + (self.arm.length if self.arm else 0.0)
                + (self.tip.length if self.tip else 0.0))


@dataclass(frozen=True)
class Damping:
    d: float = 0.0        # D_ee = d * K_ee  [s]
    zeta: float = 0.0     # modal: D_ee = 2 zeta sqrt(K_ee) in the arm's own basis
    joint: float = 0.0    # D_rr = joint * I (joint damping)


@dataclass(frozen=True)
class Gravity:
    """Uniform gravity in the plane of motion: acceleration g * direction (base frame,
    x along theta = 0), direction a unit vector."""
    g: float
    direction: tuple[float, float]

    @property
    def vector(self) -> tuple[float, float]:
        return (self.g * self.direction[0], self.g * self.direction[1])


@dataclass(frozen=True)
class Robot:
    name: str
    bodies: tuple[Body, ...]
    payload: Rigid | None
    ee_body: int          # 0-based
    ee_x: float           # distance from joint ee_body along the undeformed axis
    output: str
    damping: Damping
    joints: str = "free"  # default joint condition for `modes`
    description: str = ""
    rigid: bool = False
    source: str = "<memory>"
    gravity: Gravity | None = None       # None: no gravity (a horizontal arm)
    stiffening: str = "none"             # "foreshortening": docs/theory.md section 1.8
    actuator: Actuator | None = None

    @property
    def cname(self) -> str:
        return c_prefix(self.name)

    @property
    def n_joints(self) -> int:
        return len(self.bodies)

    @property
    def arm_modes(self) -> tuple[int, ...]:
        """Elastic coordinates per body (0 for rigid bodies or a rigid robot)."""
        return tuple(0 if (self.rigid or b.arm is None) else b.arm.modes for b in self.bodies)

    @property
    def n_elastic(self) -> int:
        return sum(self.arm_modes)

    @property
    def n_q(self) -> int:
        return self.n_joints + self.n_elastic

    @property
    def n_out(self) -> int:
        return OUTPUT_TYPES[self.output].size

    def as_rigid(self) -> "Robot":
        return replace(self, rigid=True, name=self.name if self.rigid else self.name + "-rigid")

    def with_modes(self, modes: int) -> "Robot":
        """Same robot with `modes` assumed modes on every flexible arm."""
        bodies = tuple(replace(b, arm=replace(b.arm, modes=modes)) if b.arm else b
                       for b in self.bodies)
        return replace(self, bodies=bodies)


# ---------------------------------------------------------------- validation

class _Reader:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, msg: str) -> NoReturn:
        raise SpecError(self.source, key, msg)

    def table(self, data, key: str, allowed: set[str]) -> dict:
        if not isinstance(data, dict):
            self.fail(key, f"must be a table, got {type(data).__name__}")
        for k in data:
            if k not in allowed:
                self.fail(f"{key}.{k}" if key else k,
                          f"unknown key (allowed: {', '.join(sorted(allowed))})")
        return data

    def number(self, data: dict, key: str, path: str, *, required=True, default=None,
               positive=False, nonneg=False) -> float:
        full = f"{path}.{key}" if path else key
        if key not in data:
            if required:
                self.fail(full, "missing required field")
            return default
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(full, f"must be a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            self.fail(full, f"must be finite, got {v!r}")
        if positive and v <= 0:
            self.fail(full, f"must be positive, got {v!r}")
        if nonneg and v < 0:
            self.fail(full, f"must not be negative, got {v!r}")
        lo, hi, unit = PLAUSIBLE["arm.length" if path.endswith(".arm") and key == "length"
                                 else key]
        if not lo <= v <= hi:
            u = f" {unit}" if unit else ""
            self.fail(full, f"{v!r}{u} is not plausible: allowed {lo:g} to {hi:g}{u}")
        return v

    def integer(self, data, key, path, *, default=None, minimum=None, maximum=None) -> int:
        full = f"{path}.{key}"
        if key not in data:
            if default is None:
                self.fail(full, "missing required field")
            return default
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(full, f"must be an integer, got {type(v).__name__} {v!r}")
        if minimum is not None and v < minimum:
            self.fail(full, f"must be at least {minimum}, got {v}")
        if maximum is not None and v > maximum:
            self.fail(full, f"must be at most {maximum}, got {v}")
        return v

    def choice(self, data, key, path, options, default):
        full = f"{path}.{key}" if path else key
        v = data.get(key, default)
        if not isinstance(v, str) or v not in options:
            self.fail(full, f"must be one of {', '.join(options)}, got {v!r}")
        return v

    def boolean(self, data, key, default):
        v = data.get(key, default)
        if not isinstance(v, bool):
            self.fail(key, f"must be true or false, got {v!r}")
        return v

    def rigid(self, data, path, *, length_required=True) -> Rigid:
        self.table(data, path, {"length", "mass", "inertia", "com"})
        length = self.number(data, "length", path, required=length_required, default=0.0,
                             nonneg=True)
        mass = self.number(data, "mass", path, positive=True)
        inertia = self.number(data, "inertia", path, nonneg=True)
        com = self.number(data, "com", path, required=False, default=0.0, nonneg=True)
        # A rigid part's inertia about its face cannot be below m*rc^2 (parallel axes).
        if inertia < mass * com * com * (1 - 1e-9):
            self.fail(f"{path}.inertia", f"{inertia!r} is below mass*com^2 = "
                      f"{mass * com * com!r}: not physically possible")
        return Rigid(length, mass, inertia, com)

    def friction(self, data, path) -> Friction:
        self.table(data, path, {"viscous", "coulomb", "stribeck", "stribeck_velocity",
                                "velocity"})
        f = Friction(viscous=self.number(data, "viscous", path, required=False, default=0.0),
                     coulomb=self.number(data, "coulomb", path, required=False, default=0.0),
                     stribeck=self.number(data, "stribeck", path, required=False),
                     stribeck_velocity=self.number(data, "stribeck_velocity", path,
                                                   required=False, default=0.1),
                     velocity=self.number(data, "velocity", path, required=False,
                                          default=0.01))
        return f

    def arm(self, data, path) -> Arm:
        self.table(data, path, {"length", "mass", "EI", "modes", "basis"})
        return Arm(length=self.number(data, "length", path, positive=True),
                   mass=self.number(data, "mass", path, positive=True),
                   EI=self.number(data, "EI", path, positive=True),
                   modes=self.integer(data, "modes", path, minimum=1,
                                       maximum=MAX_MODES),
                   basis=self.choice(data, "basis", path, BASES, "polynomial"))


def parse(data: dict, source: str = "<memory>") -> Robot:
    r = _Reader(source)
    r.table(data, "", {"name", "description", "rigid", "body", "payload", "end_effector",
                       "damping", "analysis", "gravity", "model", "actuator"})
    name = data.get("name")
    try:
        c_prefix(name)
    except ValueError as e:
        r.fail("name", str(e))
    assert isinstance(name, str)    # c_prefix refuses everything else
    desc = data.get("description", "")
    if not isinstance(desc, str):
        r.fail("description", f"must be a string, got {desc!r}")
    rigid = r.boolean(data, "rigid", False)

    raw_bodies = data.get("body")
    if raw_bodies is None:
        r.fail("body", "missing required field: at least one [[body]]")
    if not isinstance(raw_bodies, list) or not raw_bodies:
        r.fail("body", "must be a non-empty array of tables [[body]]")
    bodies = []
    for i, b in enumerate(raw_bodies):
        path = f"body[{i + 1}]"
        r.table(b, path, {"hub", "arm", "tip", "armature", "friction"})
        if "hub" not in b:
            r.fail(f"{path}.hub", "missing required field")
        hub = r.rigid(b["hub"], f"{path}.hub")
        arm = r.arm(b["arm"], f"{path}.arm") if "arm" in b else None
        tip = r.rigid(b["tip"], f"{path}.tip") if "tip" in b else None
        armature = r.number(b, "armature", path, required=False, default=0.0, nonneg=True)
        friction = r.friction(b["friction"], f"{path}.friction") if "friction" in b else None
        bodies.append(Body(hub, arm, tip, armature, friction))

    payload = r.rigid(data["payload"], "payload", length_required=False) \
        if "payload" in data else None

    ee = r.table(data.get("end_effector", {}), "end_effector", {"body", "x", "output"})
    nb = len(bodies)
    ee_body = ee.get("body", nb)
    if isinstance(ee_body, bool) or not isinstance(ee_body, int):
        r.fail("end_effector.body", f"must be an integer body number, got {ee_body!r}")
    if not 1 <= ee_body <= nb:
        r.fail("end_effector.body", f"body {ee_body} does not exist (the robot has {nb})")
    last = bodies[ee_body - 1]
    if "x" in ee:
        ee_x = r.number(ee, "x", "end_effector", nonneg=True)
    elif payload is not None and ee_body == nb:
        ee_x = last.length + payload.com
    else:
        ee_x = last.length
    reach = last.length + (payload.length if (payload and ee_body == nb) else 0.0)
    if payload is not None and ee_body == nb:
        reach = max(reach, last.length + payload.com)
    if ee_x > reach * (1 + 1e-12) + 1e-12:
        r.fail("end_effector.x", f"{ee_x!r} m lies beyond body {ee_body} "
               f"(which ends {reach!r} m from its joint)")
    default_out = {1: "angle", 2: "position"}.get(nb, "pose")
    output = r.choice(ee, "output", "end_effector", OUTPUTS, default_out)
    if output == "angle" and ee_body == 1 and ee_x == 0.0:
        r.fail("end_effector.x", "the angle output atan2(y, x) of a point on the first "
               "joint's axis is undefined: x must be > 0")

    dmp = data.get("damping", {})
    if isinstance(dmp, dict) and "rigid" in dmp:
        r.fail("damping.rigid", "renamed damping.joint (the joint damping D_rr = joint I; "
               "'rigid' now only means the equivalent rigid robot)")
    dmp = r.table(dmp, "damping", {"d", "zeta", "joint"})
    damping = Damping(d=r.number(dmp, "d", "damping", required=False, default=0.0, nonneg=True),
                      zeta=r.number(dmp, "zeta", "damping", required=False, default=0.0,
                                    nonneg=True),
                      joint=r.number(dmp, "joint", "damping", required=False, default=0.0,
                                     nonneg=True))
    if damping.d and damping.zeta:
        r.fail("damping", "give either d (stiffness-proportional) or zeta (modal), not both")

    ana = r.table(data.get("analysis", {}), "analysis", {"joints"})
    joints = r.choice(ana, "joints", "analysis", ("free", "locked"), "free")

    actuator = None
    if "actuator" in data:
        act = r.table(data["actuator"], "actuator", {"bandwidth", "delay"})
        actuator = Actuator(
            bandwidth=r.number(act, "bandwidth", "actuator", required=False, default=0.0),
            delay=r.integer(act, "delay", "actuator", default=0, minimum=0, maximum=1))

    gravity = _gravity(r, data["gravity"]) if "gravity" in data else None
    mdl = r.table(data.get("model", {}), "model", {"stiffening"})
    stiffening = r.choice(mdl, "stiffening", "model", STIFFENING, "none")
    if stiffening != "none" and not rigid:
        for i, b in enumerate(bodies):
            if b.arm is not None and b.arm.basis not in STIFFENING_BASES:
                r.fail(f"body[{i + 1}].arm.basis", f"{b.arm.basis!r} cannot carry "
                       f"model.stiffening = {stiffening!r}: its foreshortening integrals "
                       f"are exact only for the basis {', '.join(STIFFENING_BASES)}")

    return Robot(name=name, bodies=tuple(bodies), payload=payload, ee_body=ee_body - 1,
                 ee_x=ee_x, output=output, damping=damping, joints=joints,
                 description=desc, rigid=rigid, source=source, gravity=gravity,
                 stiffening=stiffening, actuator=actuator)


def _gravity(r: _Reader, raw) -> Gravity:
    """[gravity] g (m/s^2, positive) and direction (a unit 2-vector in the plane)."""
    grav = r.table(raw, "gravity", {"g", "direction"})
    g = r.number(grav, "g", "gravity", positive=True)
    if "direction" not in grav:
        r.fail("gravity.direction", "missing required field (a unit vector [x, y] in the "
               "plane of motion, e.g. [0, -1])")
    d = grav["direction"]
    if (not isinstance(d, list) or len(d) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in d)):
        r.fail("gravity.direction", f"must be two numbers [x, y], got {d!r}")
    d = [float(v) for v in d]
    if not all(math.isfinite(v) for v in d):
        r.fail("gravity.direction", f"must be finite, got {d!r}")
    norm = math.hypot(*d)
    if norm == 0.0:
        r.fail("gravity.direction", "is the zero vector: give the unit vector along "
               "which gravity acts, e.g. [0, -1]")
    if abs(norm - 1.0) > UNIT_TOL:
        r.fail("gravity.direction", f"{d!r} is not a unit vector (|d| = {norm!r}); "
               "give it normalised to 1 within 1e-6 (g holds the magnitude)")
    return Gravity(g, (d[0] / norm, d[1] / norm))


def bundled() -> list[str]:
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))


def load(ref: str | Path) -> Robot:
    """Load a bundled robot by name, or a description file by path."""
    p = Path(ref)
    if not p.suffix and (ROBOTS_DIR / f"{ref}.toml").exists():
        p = ROBOTS_DIR / f"{ref}.toml"
    elif not p.exists():
        raise SpecError(str(ref), "", "no such file, and not a bundled robot "
                        f"(bundled: {', '.join(bundled())})")
    try:
        text = p.read_bytes().decode("utf-8")
        data = tomllib.loads(text)
    except UnicodeDecodeError as e:
        raise SpecError(str(p), "", f"not UTF-8 text: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(str(p), "", f"invalid TOML: {e}") from None
    except OSError as e:
        raise SpecError(str(p), "", f"cannot read: {e.strerror}") from None
    return parse(data, str(p))
