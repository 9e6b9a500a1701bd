"""Three-dimensional arms with flexible links: a URDF arm plus a TOML naming its beams.

The TOML file is the description; it names the URDF (relative to the TOML file) and
lists which links are beams::

    urdf = "arm.urdf"
    end = "tool0"                  # optional: the end frame (default as for the URDF)
    [gravity]                      # optional: no [gravity] means no gravity, as in the
    g = 9.81                       # planar descriptions
    direction = [0, 0, -1]         # world frame, unit vector
    [[flexible]]
    link = "forearm"
    axis = [1, 0, 0]               # beam axis in the link frame, from the link origin
    length = 1.0
    EI = [6090.0, 6090.0]          # about the two axes normal to the beam, N m^2
    GJ = 4524.0                    # N m^2
    EA = 1.2e7                     # optional, N (read; axial deformation not modelled yet)
    mass_per_length = 0.814        # kg/m; the URDF inertial of the link is then ignored
    polar_inertia = 2.4e-4         # kg m^2/m about the beam axis (needed with torsion)
    modes = { bending = 4, torsion = 2 }   # bending: per plane
    basis = "polynomial"           # or "eigen"
    damping = 0.0                  # s: stiffness-proportional, D = damping * K

The beam's two bending planes are spanned by the axis and the two directions normal
to it (`Beam.frame`: e1 = axis, e2, e3 right-handed); EI = [EI about e3 (deflection
along e2), EI about e2 (deflection along e3)] = [EI_y, EI_z] in the beam's own (x along
the axis) axes. The child joint (and an end frame on the link) must sit at the beam's
end, origin = length * axis in the link frame; it moves and rotates with the end's
deflection, slopes and twist. An end frame at the link origin (the beam's clamped root)
is rigidly attached.

Every problem is a `SpecError(file, key, message)`; the URDF's own problems are
reported by `description.urdf` naming the URDF file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import numpy as np

from modelgen.description import urdf
from modelgen.description.spec import BASES, MAX_MODES, SpecError, tomllib
from modelgen.description.urdf import RigidArm

TOP_KEYS = {"urdf", "end", "name", "description", "gravity", "flexible"}
BEAM_KEYS = {"link", "axis", "length", "EI", "GJ", "EA", "mass_per_length", "polar_inertia",
             "modes", "basis", "damping"}
AT_END_RTOL = 1e-9     # of the length: a child joint at the beam's end
UNIT_RTOL = 1e-9       # gravity direction: a unit vector to this tolerance


@dataclass(frozen=True)
class Beam:
    """One flexible link: the body index in the RigidArm, its geometry and stiffness."""
    link: str
    body: int                  # index into RigidArm.bodies
    frame: tuple               # 3x3 rows e1 (axis), e2, e3 in the link (body) frame
    length: float
    EI: tuple                  # (EI_y: deflection along e2, EI_z: deflection along e3)
    GJ: float
    EA: float | None
    mass_per_length: float
    polar_inertia: float
    bending: int               # modes per bending plane
    torsion: int
    basis: str
    damping: float
    end_at_tip: bool           # the arm's end frame sits on this beam's end

    @property
    def n_modes(self) -> int:
        return 2 * self.bending + self.torsion


@dataclass(frozen=True)
class FlexArm:
    """A URDF arm whose listed links are beams; gravity is a world vector."""
    name: str
    source: str
    rigid: RigidArm            # the URDF arm as read (its flexible links' inertials ignored)
    beams: tuple               # Beam, base to tip
    gravity: tuple             # world acceleration of gravity (0 vector: none)
    notes: tuple = field(default=(), compare=False)

    @property
    def cname(self) -> str:
        return self.rigid.cname

    @property
    def n_joints(self) -> int:
        return len(self.rigid.bodies)

    @property
    def n_modes(self) -> int:
        return sum(b.n_modes for b in self.beams)

    # the dimensions of its `mg_model` descriptor (modelgen.spatial.flexfunctions)
    @property
    def n_elastic(self) -> int:
        return self.n_modes

    @property
    def n_q(self) -> int:
        return self.n_joints + self.n_modes

    @property
    def n_out(self) -> int:
        return 3           # the end frame's position in the world


def is_flexurdf(ref) -> bool:
    """A .toml file with a top-level `urdf` key."""
    p = Path(str(ref))
    if p.suffix.lower() != ".toml" or not p.is_file():
        return False
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError):
        return False
    return "urdf" in data


class _R:
    def __init__(self, source):
        self.source = source

    def fail(self, key, msg) -> NoReturn:
        raise SpecError(self.source, key, msg)

    def number(self, t, k, key, required=True, positive=False, nonneg=False, default=None):
        if k not in t:
            if required:
                self.fail(key, "missing required field")
            return default
        v = t[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            self.fail(key, f"must be finite, got {v!r}")
        if positive and not v > 0:
            self.fail(key, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            self.fail(key, f"must be >= 0, got {v!r}")
        return v

    def vector(self, t, k, key, n):
        if k not in t:
            self.fail(key, "missing required field")
        v = t[k]
        if (not isinstance(v, list) or len(v) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            self.fail(key, f"must be {n} numbers, got {v!r}")
        a = np.array(v, float)
        if not np.all(np.isfinite(a)):
            self.fail(key, f"must be finite, got {v!r}")
        return a

    def count(self, t, k, key):
        v = t.get(k, 0)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_MODES:
            self.fail(key, f"must be an integer between 0 and {MAX_MODES}, got {v!r}")
        return v

    def keys(self, t, allowed, key):
        if not isinstance(t, dict):
            self.fail(key, f"must be a table, got {t!r}")
        bad = sorted(set(t) - set(allowed))
        if bad:
            self.fail(f"{key}.{bad[0]}" if key else bad[0],
                      f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _frame(axis: np.ndarray) -> np.ndarray:
    """Rows e1 = axis, e2, e3 (right-handed); for a coordinate axis the next two
    coordinate axes in cyclic order (x -> y, z; y -> z, x; z -> x, y)."""
    e1 = axis / np.linalg.norm(axis)
    k = int(np.argmax(np.abs(e1)))
    if abs(abs(e1[k]) - 1.0) < 1e-15:
        e1 = np.zeros(3)
        e1[k] = 1.0 if axis[k] > 0 else -1.0
        e2 = np.zeros(3)
        e2[(k + 1) % 3] = 1.0
    else:
        t = np.array([0.0, 0.0, 1.0]) if abs(e1[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e2 = np.cross(t, e1)
        e2 /= np.linalg.norm(e2)
    e3 = np.cross(e1, e2)
    return np.array([e1, e2, e3])


def parse(data: dict, source: str, base: Path, end: str | None = None,
          name: str | None = None) -> FlexArm:
    r = _R(source)
    r.keys(data, TOP_KEYS, "")
    if "urdf" not in data:
        r.fail("urdf", "missing required field (the URDF file, relative to this file)")
    if not isinstance(data["urdf"], str) or not data["urdf"].strip():
        r.fail("urdf", f"must be a file name, got {data['urdf']!r}")
    upath = base / data["urdf"]
    if not upath.is_file():
        r.fail("urdf", f"no such file: {upath}")
    for k in ("end", "name", "description"):
        if k in data and not isinstance(data[k], str):
            r.fail(k, f"must be a string, got {data[k]!r}")
    gravity: tuple[float, ...] = (0.0, 0.0, 0.0)
    if "gravity" in data:
        gt = data["gravity"]
        r.keys(gt, {"g", "direction"}, "gravity")
        g = r.number(gt, "g", "gravity.g", positive=True)
        d = r.vector(gt, "direction", "gravity.direction", 3)
        nd = float(np.linalg.norm(d))
        if nd == 0.0:
            r.fail("gravity.direction", "is the zero vector: give the unit vector along "
                   "which gravity acts, e.g. [0, 0, -1]")
        if abs(nd - 1.0) > UNIT_RTOL:
            r.fail("gravity.direction", f"must be a unit vector, |direction| = {nd:.12g}")
        gravity = tuple(float(x) for x in g * d / nd)
    arm = urdf.load(upath, end=end if end is not None else data.get("end"),
                    gravity=gravity, name=name if name is not None else data.get("name"))
    raw = data.get("flexible", [])
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        r.fail("flexible", "give one or more [[flexible]] tables (the links that are beams)")
    body_of = {b.link: i for i, b in enumerate(arm.bodies)}
    beams, notes, seen = [], list(arm.notes), set()
    for j, t in enumerate(raw):
        key = f"flexible[{j}]"
        r.keys(t, BEAM_KEYS, key)
        link = t.get("link")
        if not isinstance(link, str):
            r.fail(f"{key}.link", f"must be a link name of {upath.name}, got {link!r}")
        if link == arm.root:
            r.fail(f"{key}.link", f"{link!r} is the base (the fixed root link of "
                   f"{upath.name}); a flexible link must be moved by a joint")
        if link not in body_of:
            fixed_to = [b.link for b in arm.bodies if link in b.lumped]
            why = (f"it is fixed to {fixed_to[0]!r}; make the moving link the beam"
                   if fixed_to else f"not a link moved by a joint on the path to the end "
                   f"frame {arm.end!r} (moving links: {', '.join(body_of)})")
            r.fail(f"{key}.link", f"{link!r}: {why}")
        if link in seen:
            r.fail(f"{key}.link", f"{link!r} is listed twice")
        seen.add(link)
        i = body_of[link]
        axis = r.vector(t, "axis", f"{key}.axis", 3)
        if not np.linalg.norm(axis) > 0:
            r.fail(f"{key}.axis", "is the zero vector: give the beam's direction in the "
                   "link frame, e.g. [1, 0, 0]")
        F = _frame(axis)
        length = r.number(t, "length", f"{key}.length", positive=True)
        EI = r.vector(t, "EI", f"{key}.EI", 2)
        if not np.all(EI > 0):
            r.fail(f"{key}.EI", f"must be two numbers > 0 [EI_y, EI_z], got {t['EI']!r}")
        GJ = r.number(t, "GJ", f"{key}.GJ", positive=True)
        EA = r.number(t, "EA", f"{key}.EA", required=False, positive=True)
        mpl = r.number(t, "mass_per_length", f"{key}.mass_per_length", positive=True)
        mt = t.get("modes")
        if mt is None:
            r.fail(f"{key}.modes", "missing required field, e.g. { bending = 2, torsion = 1 }")
        r.keys(mt, {"bending", "torsion"}, f"{key}.modes")
        nb = r.count(mt, "bending", f"{key}.modes.bending")
        nt = r.count(mt, "torsion", f"{key}.modes.torsion")
        Ip = r.number(t, "polar_inertia", f"{key}.polar_inertia", required=nt > 0,
                      positive=True, default=0.0)
        basis = t.get("basis", "polynomial")
        if basis not in BASES:
            r.fail(f"{key}.basis", f"must be one of {', '.join(BASES)}, got {basis!r}")
        damping = r.number(t, "damping", f"{key}.damping", required=False, nonneg=True,
                           default=0.0)
        tip = length * F[0]
        tol = AT_END_RTOL * length
        if i + 1 < len(arm.bodies):
            child = arm.bodies[i + 1]
            if np.linalg.norm(np.array(child.p0) - tip) > tol:
                r.fail(f"{key}.length", f"the child joint {child.joint!r} of {link!r} sits at "
                       f"{list(child.p0)} in the link frame, not at the beam's end "
                       f"length * axis = {tip.tolist()}")
            end_at_tip = False
        else:
            pe = np.array(arm.pe)
            end_at_tip = bool(np.linalg.norm(pe - tip) <= tol)
            if not end_at_tip and np.linalg.norm(pe) > tol:
                r.fail(f"{key}.length", f"the end frame {arm.end!r} sits at {pe.tolist()} "
                       f"on {link!r}: neither at the beam's root nor at its end "
                       f"length * axis = {tip.tolist()}")
        b = arm.bodies[i]
        lumped = f" (and of {', '.join(b.lumped)}, lumped into it)" if b.lumped else ""
        notes.append(f"link {link}: the URDF inertial{lumped} is ignored; the beam's "
                     f"mass_per_length {mpl:g} kg/m x {length:g} m = {mpl * length:g} kg "
                     f"replaces it")
        if EA is not None:
            notes.append(f"link {link}: EA is read but not used (axial deformation is not "
                         "modelled: the beam is inextensible)")
        beams.append(Beam(link, i, tuple(tuple(float(x) for x in row) for row in F), length,
                          (float(EI[0]), float(EI[1])), GJ, EA, mpl, Ip, nb, nt, basis,
                          damping, end_at_tip))
    beams.sort(key=lambda b: b.body)
    return FlexArm(arm.name, source, arm, tuple(beams), gravity, tuple(notes))


def load(ref, end: str | None = None, name: str | None = None) -> FlexArm:
    p = Path(str(ref))
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except OSError as e:
        raise SpecError(str(p), "", f"cannot read: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(str(p), "", f"invalid TOML: {e}") from None
    return parse(data, str(p), p.parent, end=end, name=name)
