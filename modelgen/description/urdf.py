"""URDF import: fixed-base serial chains of revolute / continuous joints.

A URDF file is parsed with xml.etree into an immutable `RigidArm`: one `Body` per moving
joint on the path from the root link to the chosen end frame, base to tip. Every link
rigidly attached to a body (through fixed joints, or joints locked at zero) is lumped
into that body's inertial, so the derivation (`modelgen.spatial`) only sees
  body i frame = body i-1 frame * origin_i (constant R, p) * rotation(axis_i, q_i).

What is accepted, what is refused (every refusal is a `SpecError` naming the file, the
element such as ``joint[name=foo]`` and the problem):
- joints: revolute and continuous move, fixed joints are constant transforms; floating,
  planar and prismatic joints are refused where they would move the chain, i.e. on the
  path to the end frame. Prismatic joints *after* the end frame (the Panda's fingers:
  they hang off the hand, which the last arm joint moves) are locked at zero and their
  links lumped into the last body (listed in `RigidArm.locked`); `lock=[...]` locks any
  other joint explicitly (at q = 0).
- trees: a link with two child branches that both contain moving joints is refused
  (choose the end frame or lock one branch); a link that is the child of two joints is a
  closed loop; links unreachable from the root, or several roots, are refused.
- inertials (of every link): a link without <inertial> is massless, as in the URDF
  specification and Pinocchio; masses must be finite and >= 0; an inertia must be one a
  rigid body can have (`inertia_problem`: positive semi-definite principal moments that
  satisfy the triangle inequality, so point masses, rods and laminae pass), and zero for
  a massless link where it moves (on the fixed base, where it does not enter the
  dynamics, a massless link's inertia is ignored with a note); every number must parse.
  Massless links and point masses (sensor, tool and gripper frames) are lumped like any
  other link and stay usable as end frames. `balance_inertia=True` (`--balance-inertia`)
  replaces principal moments that break the triangle inequality by the nearest ones
  that satisfy it (`balance_moments`), reported per link in `RigidArm.notes`.
- XML: names are read as written, as urdfdom does (no namespace processing): a default
  xmlns is harmless, prefixed elements and attributes of other vocabularies (drake:...)
  are ignored.
- messages name the way forward where there is one: a prismatic joint on a side branch
  before the end frame (gripper fingers next to a gripper servo) names the --end and
  --lock with which the file loads.
- M(q) must not be singular by construction (`_check_regular`): a moving joint whose
  whole subtree is massless, or a last body without inertia about its axis, is refused
  naming the joint.
- the end frame: any link (default: the child link of the last moving joint).
- the name: <robot name=...> (or the file's stem, or the `name` keyword, which overrides
  both) gives the C prefix `RigidArm.cname` by `names.c_prefix`, the rule of the TOML
  descriptions; a name without a usable prefix (empty, "mg", too long) is refused.

Constant rotations from rpy are "snapped" at roundoff level only: entries within `SNAP`
(1e-15) of 0 or +-1 become exact, so an exact right angle (rpy 1.5707963267948966, as in
the Panda) gives exact zeros that the generated code folds away, while a URDF's literal
angle such as the UR5's 1.57079632679 (cos = 4.9e-12) is kept as written. (Snapping at
1e-10 would fold the UR5's too - M from 404 to 318 CasADi instructions - but then differs
from Pinocchio's reading of the same file by up to 6e-10 relative, measured.)
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from xml.parsers import expat
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import numpy as np

from modelgen.description.names import c_prefix
from modelgen.description.spec import SpecError

MOVING = ("revolute", "continuous")
KNOWN = ("revolute", "continuous", "fixed", "prismatic", "floating", "planar")
SNAP = 1e-15
INERTIA_RTOL = 1e-5       # of the trace, see inertia_problem
POINT_RADIUS = 1e-6       # m, see inertia_problem
ROBOTS_DIR = Path(__file__).parent / "robots"

# bundled rigid arms: name -> (how to find the file, default end frame)
BUNDLED = {
    "dd-arm": ("modelgen", "dd-arm.urdf", "tool"),
    "ur5": ("example-robot-data", "robots/ur_description/urdf/ur5_robot.urdf", "tool0"),
    "panda": ("example-robot-data", "robots/panda_description/urdf/panda.urdf",
              "panda_hand_tcp"),
}


@dataclass(frozen=True)
class Body:
    """One moving body: the child link of a revolute/continuous joint plus every link
    rigidly attached to it. Everything is expressed in the body (joint) frame."""
    joint: str                 # joint name
    kind: str                  # "revolute" | "continuous"
    link: str                  # the joint's child link
    R0: tuple                  # 3x3 (row-major tuple of rows): parent body frame -> origin
    p0: tuple                  # origin position in the parent body frame
    axis: tuple                # unit axis in the body frame
    mass: float
    com: tuple                 # centre of mass in the body frame
    inertia: tuple             # 3x3 rotational inertia about the com, body axes
    lumped: tuple = ()         # other links lumped into this body
    lower: float | None = None
    upper: float | None = None
    # <dynamics damping friction>: spec.Friction (viscous = damping [N m s/rad], coulomb =
    # friction [N m], the planar bodies' smooth Coulomb), None without <dynamics>
    friction: object = None

    @property
    def R0m(self) -> np.ndarray:
        return np.array(self.R0, float)

    @property
    def Ic(self) -> np.ndarray:
        return np.array(self.inertia, float)


@dataclass(frozen=True)
class RigidArm:
    """A fixed-base serial arm: bodies base to tip, end frame on the last body."""
    name: str
    source: str
    root: str
    bodies: tuple
    end: str                   # end-frame link name
    Re: tuple                  # end frame orientation in the last body frame
    pe: tuple                  # end frame origin in the last body frame
    locked: tuple = ()         # joints locked at zero (explicitly or after the end frame)
    gravity: tuple = (0.0, 0.0, -9.81)
    description: str = ""
    base_mass: float = 0.0     # links fixed to the world (ignored by the dynamics)
    notes: tuple = field(default=(), compare=False)
    # --balance-inertia: (link, inertia added about its com in link axes, com in link axes)
    balanced: tuple = ()

    @property
    def cname(self) -> str:
        """C prefix of every generated symbol (`names.c_prefix`; checked by `parse`)."""
        return c_prefix(self.name)

    @property
    def n(self) -> int:
        return len(self.bodies)

    # the TOML Robot's names, so code that prints a robot works for both
    @property
    def n_joints(self) -> int:
        return self.n

    @property
    def joint_names(self) -> tuple:
        return tuple(b.joint for b in self.bodies)

    def with_gravity(self, g) -> "RigidArm":
        from dataclasses import replace
        return replace(self, gravity=tuple(float(v) for v in g))


# ---------------------------------------------------------------------- geometry

def _snap(R: np.ndarray) -> np.ndarray:
    R = np.array(R, float)
    for v in (0.0, 1.0, -1.0):
        R[np.abs(R - v) < SNAP] = v
    return R


def rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r), snapped."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    R = np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                  [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                  [-sp, cp * sr, cp * cr]])
    return _snap(R)


def _t(a) -> tuple:
    a = np.asarray(a, float)
    return tuple(tuple(float(v) for v in row) for row in a) if a.ndim == 2 else tuple(
        float(v) for v in a)


# ---------------------------------------------------------------------- inertials

def inertia_problem(mass: float, I: np.ndarray) -> str | None:
    """Why (mass, rotational inertia I about the centre of mass) is no rigid body, or None.

    A rigid body's inertia is I = integral of (|r|^2 1 - r r^T) dm, so its principal moments
    are a = Syy + Szz, b = Sxx + Szz, c = Sxx + Syy with S the (>= 0) second moments of the
    mass distribution: a, b, c >= 0 and each at most the sum of the other two (c <= a + b;
    equality for a flat lamina, two zeros for a rod, all zero for a point mass). Both
    conditions are tested with the tolerance INERTIA_RTOL * trace, which covers the
    eigensolver's roundoff (~1e-16 of the trace) and inertias written with six
    significant digits (each entry rounded by at most 5e-6 of itself), while the smallest
    violation among the example-robot-data URDFs is 9e-4 of the trace; plus
    mass * POINT_RADIUS^2, the inertia of the mass at 1 micrometre, so that an inertia
    meant as zero but written with leftovers (icub's head: ixz=2.40741e-35, the rest 0)
    passes as the point mass it is.
    A massless link (mass 0) must have no inertia at all."""
    if mass == 0:
        return None if not np.any(I) else "a massless link (mass 0) must have zero inertia"
    ev = np.linalg.eigvalsh(I)
    tol = INERTIA_RTOL * float(np.abs(ev).sum()) + mass * POINT_RADIUS ** 2
    pm = ", ".join(f"{e:.6g}" for e in ev)
    if ev[0] < -tol:
        return (f"not positive semi-definite (principal moments {pm}): no mass distribution "
                "has a negative moment of inertia")
    if ev[2] > ev[0] + ev[1] + tol:
        return (f"principal moments {pm} break the triangle inequality ({ev[2]:.6g} > "
                f"{ev[0]:.6g} + {ev[1]:.6g}): no mass distribution has them")
    return None


# ---------------------------------------------------------------------- parsing

class _Ctx:
    def __init__(self, source):
        self.source = source

    def fail(self, key, msg) -> NoReturn:
        raise SpecError(self.source, key, msg)

    def numbers(self, el, attr, key, n, default=None):
        s = el.get(attr)
        if s is None:
            if default is None:
                self.fail(key, f"missing attribute {attr!r}")
            return tuple(default)
        parts = s.split()
        if len(parts) != n:
            self.fail(key, f"{attr}={s!r}: expected {n} numbers, got {len(parts)}")
        try:
            vals = tuple(float(v) for v in parts)
        except ValueError:
            self.fail(key, f"{attr}={s!r}: not a number")
        if not all(math.isfinite(v) for v in vals):
            self.fail(key, f"{attr}={s!r}: must be finite")
        return vals

    def number(self, el, attr, key, default=None):
        return self.numbers(el, attr, key, 1, None if default is None else (default,))[0]


@dataclass
class _Link:
    name: str
    key: str
    mass: float | None = None           # None: no <inertial>
    com: tuple = (0.0, 0.0, 0.0)        # in the link frame
    inertia: np.ndarray | None = None   # about com, link axes
    stray: str = ""                     # mass 0 but this inertia written (see parse)
    balanced: tuple | None = None       # (old, new principal moments, dI link axes)


@dataclass
class _Joint:
    name: str
    key: str
    kind: str
    parent: str
    child: str
    xyz: tuple
    rpy: tuple
    axis: tuple
    lower: float | None
    upper: float | None
    mimic: bool
    order: int
    friction: object = None


def balance_moments(ev) -> np.ndarray:
    """The principal moments nearest to `ev` (ascending, >= 0) that satisfy the triangle
    inequality: the Euclidean projection onto the half-space c <= a + b (the only violated
    constraint when c is the largest), a and b raised and c lowered by d = (c - a - b) / 3,
    which makes c = a + b (a lamina). Moments that satisfy it are returned unchanged."""
    a, b, cc = (float(v) for v in ev)
    d = (cc - a - b) / 3.0
    return np.array([a, b, cc]) if d <= 0 else np.array([a + d, b + d, cc - d])


def _parse_link(c: _Ctx, el, balance: bool = False) -> _Link:
    name = el.get("name")
    key = f"link[name={name}]"
    lk = _Link(name, key)
    inert = el.find("inertial")
    if inert is None:
        return lk
    o = inert.find("origin")
    xyz = c.numbers(o, "xyz", f"{key}/inertial/origin", 3, (0, 0, 0)) if o is not None else (0, 0, 0)
    rpy = c.numbers(o, "rpy", f"{key}/inertial/origin", 3, (0, 0, 0)) if o is not None else (0, 0, 0)
    m = inert.find("mass")
    if m is None:
        c.fail(f"{key}/inertial", "missing <mass>")
    s = m.get("value")
    try:
        mass = float(s)
    except (TypeError, ValueError):
        c.fail(f"{key}/inertial/mass", f"value={s!r}: not a number")
    if not math.isfinite(mass):
        c.fail(f"{key}/inertial/mass", f"value={s!r}: must be finite")
    if mass < 0:
        c.fail(f"{key}/inertial/mass", f"value={s!r}: must not be negative")
    i = inert.find("inertia")
    if i is None:
        c.fail(f"{key}/inertial", "missing <inertia>")
    ik = f"{key}/inertial/inertia"
    v = {a: c.number(i, a, ik, 0.0 if a in ("ixy", "ixz", "iyz") else None)
         for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    I = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                  [v["ixz"], v["iyz"], v["izz"]]])
    written = " ".join(f"{a}={i.get(a)}" for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
                       if i.get(a) is not None)
    Ri = rpy_matrix(rpy)
    if mass == 0 and np.any(I):
        # harmless on the fixed base, refused where it moves: decided in parse
        lk.stray = f"{written} (mass {s})"
    else:
        problem = inertia_problem(mass, I)
        if problem and balance and "triangle inequality" in problem:
            ev, V = np.linalg.eigh(I)
            new = balance_moments(ev)
            I2 = V @ np.diag(new) @ V.T
            lk.balanced = (tuple(ev), tuple(new), Ri @ (I2 - I) @ Ri.T)
            I = 0.5 * (I2 + I2.T)
        elif problem:
            c.fail(ik, f"{written} (mass {s}): {problem}"
                   + ("; --balance-inertia replaces the principal moments by the nearest ones "
                      "that satisfy it" if "triangle inequality" in problem else ""))
    lk.mass, lk.com, lk.inertia = mass, tuple(xyz), Ri @ I @ Ri.T
    return lk


def _parse_joint(c: _Ctx, el, order: int, links) -> _Joint:
    name = el.get("name")
    key = f"joint[name={name}]"
    kind = el.get("type")
    if kind not in KNOWN:
        c.fail(key, f"unknown joint type {kind!r} (URDF types: {', '.join(KNOWN)})")
    pe, ce = el.find("parent"), el.find("child")
    if pe is None or pe.get("link") is None:
        c.fail(key, "missing <parent link=...>")
    if ce is None or ce.get("link") is None:
        c.fail(key, "missing <child link=...>")
    parent, child = pe.get("link"), ce.get("link")
    for role, ln in (("parent", parent), ("child", child)):
        if ln not in links:
            c.fail(f"{key}/{role}", f"link {ln!r} is not defined")
    if parent == child:
        c.fail(key, f"parent and child are the same link {parent!r}")
    o = el.find("origin")
    xyz = c.numbers(o, "xyz", f"{key}/origin", 3, (0, 0, 0)) if o is not None else (0.0,) * 3
    rpy = c.numbers(o, "rpy", f"{key}/origin", 3, (0, 0, 0)) if o is not None else (0.0,) * 3
    a = el.find("axis")
    axis = c.numbers(a, "xyz", f"{key}/axis", 3, (1, 0, 0)) if a is not None else (1.0, 0.0, 0.0)
    nrm = math.sqrt(sum(v * v for v in axis))
    if kind in MOVING + ("prismatic",) and not nrm > 0:
        c.fail(f"{key}/axis", "the axis must not be zero")
    if nrm > 0:
        axis = tuple(v / nrm for v in axis)
    lower = upper = None
    lim = el.find("limit")
    if lim is not None and kind == "revolute":
        lower = c.number(lim, "lower", f"{key}/limit", 0.0)
        upper = c.number(lim, "upper", f"{key}/limit", 0.0)
        if lower > upper:
            c.fail(f"{key}/limit", f"lower {lower:g} > upper {upper:g}")
    friction = None
    dyn = el.find("dynamics")
    if dyn is not None and kind in MOVING:
        vals = {}
        for attr in ("damping", "friction"):
            v = c.number(dyn, attr, f"{key}/dynamics", 0.0)
            if not (math.isfinite(v) and v >= 0):
                c.fail(f"{key}/dynamics", f"{attr}={dyn.get(attr)!r}: must be finite and >= 0")
            vals[attr] = v
        if vals["damping"] or vals["friction"]:
            from modelgen.description.spec import Friction
            friction = Friction(viscous=vals["damping"], coulomb=vals["friction"])
    return _Joint(name, key, kind, parent, child, tuple(xyz), tuple(rpy), tuple(axis), lower,
                  upper, el.find("mimic") is not None, order, friction)


def _read(ref) -> tuple[str, ET.Element]:
    p = Path(ref)
    try:
        text = p.read_bytes()
    except OSError as e:
        raise SpecError(str(p), "", f"cannot read: {e.strerror}") from None
    return str(p), _xml(text, str(p))


def _xml(text, source) -> ET.Element:
    """Parse keeping comments (a `modelgen:` comment is the arm's description).

    Names are read as written, without namespace processing, as urdfdom (TinyXML) reads
    them: a default ``xmlns="..."`` is an ordinary attribute and leaves <robot>, <link> and
    <joint> as they are; prefixed names of other vocabularies (Drake's ``drake:...``
    elements and attributes), declared or not, are names no URDF element has, so they are
    ignored like any unknown element or attribute."""
    if not text.strip():
        raise SpecError(source, "", "empty file (expected a URDF <robot> document)")
    tb = ET.TreeBuilder(insert_comments=True)
    px = expat.ParserCreate()          # no namespace_separator: no namespace processing
    px.buffer_text = True
    px.StartElementHandler = tb.start
    px.EndElementHandler = tb.end
    px.CharacterDataHandler = tb.data
    px.CommentHandler = tb.comment
    try:
        px.Parse(text, True)
        root = tb.close()
    except expat.ExpatError as e:
        raise SpecError(source, "", f"invalid XML: {expat.ErrorString(e.code)}: line "
                        f"{e.lineno}, column {e.offset}") from None
    except (ValueError, AssertionError) as e:   # e.g. text outside the root element
        raise SpecError(source, "", f"invalid XML: {e}") from None
    if root.tag != "robot":
        raise SpecError(source, str(root.tag), "the root element must be <robot>")
    return root


def parse(root: ET.Element, source: str, end: str | None = None, lock=(),
          gravity=(0.0, 0.0, -9.81), name: str | None = None,
          balance_inertia: bool = False, _hint: bool = True) -> RigidArm:
    """Validate a parsed <robot> element into a RigidArm (see the module doc); `name`
    replaces the robot's name (<robot name=...>, else the file's stem). `balance_inertia`:
    an inertia whose principal moments break the triangle inequality is replaced by the
    nearest one that satisfies it (`balance_moments`, same principal axes), each such link
    reported in `RigidArm.notes` with its relative change, instead of being refused."""
    c = _Ctx(source)
    # the name first: every C symbol carries its prefix (description.names.c_prefix)
    robot_name, name_key = name, "name"
    if robot_name is None:
        robot_name, name_key = root.get("name") or Path(source).stem, "robot[name]"
    try:
        c_prefix(robot_name)
    except ValueError as e:
        c.fail(name_key, str(e))
    links: dict[str, _Link] = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            c.fail("link", "a <link> without a name")
        if name in links:
            c.fail(f"link[name={name}]", "defined twice")
        links[name] = _parse_link(c, el, balance_inertia)
    if not links:
        c.fail("robot", "no <link> elements")
    joints: dict[str, _Joint] = {}
    for k, el in enumerate(root.findall("joint")):
        name = el.get("name")
        if not name:
            c.fail("joint", "a <joint> without a name")
        if name in joints:
            c.fail(f"joint[name={name}]", "defined twice")
        joints[name] = _parse_joint(c, el, k, links)
    lock = tuple(lock)
    for j in lock:
        if j not in joints:
            c.fail(f"lock[{j}]", f"no joint named {j!r}")

    # tree structure
    parent_of: dict[str, _Joint] = {}
    for j in joints.values():
        if j.child in parent_of:
            c.fail(f"link[name={j.child}]", f"child of two joints ({parent_of[j.child].name!r} and "
                   f"{j.name!r}): closed kinematic loops are not supported")
        parent_of[j.child] = j
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        if not roots:
            c.fail("robot", "no root link: the joints form a cycle")
        c.fail("robot", f"several root links ({', '.join(roots)}): the links are not one tree")
    rootname = roots[0]
    children: dict[str, list[_Joint]] = {n: [] for n in links}
    for j in sorted(joints.values(), key=lambda j: j.order):
        children[j.parent].append(j)
    reach, stack = set(), [rootname]
    while stack:
        n = stack.pop()
        reach.add(n)
        stack.extend(j.child for j in children[n])
    if len(reach) != len(links):
        bad = sorted(set(links) - reach)
        c.fail(f"link[name={bad[0]}]", "not connected to the root link "
               f"{rootname!r} (the joints form a cycle)")

    def moves(j: _Joint) -> bool:
        return j.kind != "fixed" and j.name not in lock

    def moving_below(j: _Joint, kinds=MOVING) -> list[_Joint]:
        """Moving joints in the subtree entered through j (j included), of these kinds."""
        out, st = [], [j]
        while st:
            x = st.pop()
            if moves(x) and x.kind in kinds:
                out.append(x)
            st.extend(children[x.child])
        return out

    # the path root -> end
    if end is None:
        path, cur = [], rootname
        while True:
            kids = [j for j in children[cur] if moving_below(j)]
            if len(kids) > 1:
                c.fail(f"link[name={cur}]", "branches into several moving chains (joints "
                       f"{', '.join(j.name for j in kids)}): choose the end frame or lock one")
            if not kids:
                break
            path.append(kids[0])
            cur = kids[0].child
        if not any(moves(j) for j in path):
            for j in joints.values():  # name the joint that would have moved, if any
                if j.kind in ("floating", "planar", "prismatic"):
                    c.fail(j.key, f"{j.kind} joints are not supported (fixed-base serial "
                           "chains of revolute, continuous and fixed joints only)")
            c.fail("robot", "no revolute or continuous joint: nothing moves")
        last = max(i for i, j in enumerate(path) if moves(j))
        endname = path[last].child
        path = path[:last + 1]
    else:
        if end not in links:
            c.fail(f"end[{end}]", f"no link named {end!r} (links: {', '.join(list(links)[:8])}"
                   f"{' ...' if len(links) > 8 else ''})")
        endname, path, cur = end, [], end
        while cur != rootname:
            j = parent_of[cur]
            path.append(j)
            cur = j.parent
        path.reverse()
    on_path = {j.name for j in path}
    for j in path:
        if not moves(j):
            continue
        if j.kind in ("floating", "planar"):
            c.fail(j.key, f"{j.kind} joints are not supported (fixed-base serial chains of "
                   "revolute, continuous and fixed joints only)")
        if j.kind == "prismatic":
            c.fail(j.key, "prismatic joints are not supported before the end frame (only "
                   "revolute, continuous and fixed joints move the chain)")
        if j.mimic:
            c.fail(f"{j.key}/mimic", "mimic joints are not supported on the chain")
    moving_path = [j for j in path if moves(j)]
    if not moving_path:
        c.fail(f"end[{endname}]", "no revolute or continuous joint between the root and "
               "the end frame")

    # which body each link belongs to: index into moving_path, -1 for the base
    body_of: dict[str, int] = {}
    auto_locked: list[str] = []
    last = len(moving_path) - 1

    def assign(link: str, b: int):
        body_of[link] = b
        for j in children[link]:
            if j.name in on_path:
                continue
            if moves(j):
                # an off-path joint that would move: a branch
                if j.kind in MOVING:
                    if link in after_end:
                        c.fail(j.key, f"moves links after the end frame {endname!r}: lock it "
                               "or choose an end frame after it")
                    c.fail(f"link[name={link}]", f"branches: joint {j.name!r} moves a second "
                           f"chain besides the one to the end frame {endname!r}; lock it or "
                           "choose another end frame")
                if j.kind in ("floating", "planar"):
                    c.fail(j.key, f"{j.kind} joints are not supported (fixed-base serial chains "
                           "of revolute, continuous and fixed joints only)")
                if j.kind == "prismatic":
                    if b != last:
                        c.fail(j.key, f"prismatic joint on a side branch (from link {link!r}, "
                               f"moved by joint {moving_path[b].name!r}) before the end "
                               f"frame {endname!r}: prismatic joints are not supported "
                               "before the end frame (only revolute, continuous and fixed "
                               "joints move the chain)" + _end_hint(j.parent))
                    for x in [j] + moving_below(j, ("prismatic",)):
                        if x.name not in auto_locked:
                            auto_locked.append(x.name)
            assign(j.child, b)

    after_end, st = set(), [endname]
    while st:
        x = st.pop()
        after_end.add(x)
        st.extend(j.child for j in children[x])

    def _end_hint(at: str) -> str:
        """The --end (and --lock) with which this file loads: the chain ended at the link
        the side branch hangs from, which locks the branch at zero after the end frame."""
        if not _hint:
            return ""
        extra: list[str] = []
        for _ in range(len(joints) + 1):
            try:
                parse(root, source, end=at, lock=lock + tuple(extra), gravity=gravity,
                      name=robot_name, balance_inertia=balance_inertia, _hint=False)
            except SpecError as e:
                jn = e.key[len("joint[name="):-1] if e.key.startswith("joint[name=") else None
                second = re.search(r"joint '(.+?)' moves a second chain", e.message)
                if second:
                    jn = second.group(1)
                if (second or "after the end frame" in e.message) and jn and jn not in extra:
                    extra.append(jn)
                    continue
                return ""
            return (f"; `--end {at}" + "".join(f" --lock {x}" for x in extra)
                    + "` ends the chain there and locks the branch at zero")
        return ""

    # walk the path, assigning bodies
    b = -1
    assign(rootname, -1)
    for j in path:
        if moves(j):
            b += 1
        assign(j.child, b)

    notes = []
    # a massless link written with an inertia: no mass distribution has one, but on the
    # fixed base (and links rigidly fixed to it) nothing of it enters the dynamics
    for ln, lk in links.items():
        if not lk.stray:
            continue
        if body_of.get(ln, -1) == -1:
            lk.inertia = np.zeros((3, 3))
            notes.append(f"link {ln}: mass 0 with inertia {lk.stray.split(' (mass')[0]} on "
                         "the fixed base: ignored (it does not move)")
        else:
            c.fail(f"{lk.key}/inertial/inertia", f"{lk.stray}: a massless link (mass 0) must "
                   "have zero inertia where it moves: no mass distribution of zero mass has a "
                   "moment of inertia, and this link moves with joint "
                   f"{moving_path[body_of[ln]].name!r}. Give it its mass or zero inertia")
    for ln, lk in links.items():
        if lk.balanced is not None:
            old, new, _ = lk.balanced
            d = float(np.linalg.norm(np.subtract(new, old)) / np.linalg.norm(old))
            small = (new[0] - old[0]) / old[0] if old[0] > 0 else float("inf")
            notes.append(f"link {ln}: --balance-inertia changed the principal moments "
                         f"{', '.join(f'{v:.6g}' for v in old)} to "
                         f"{', '.join(f'{v:.6g}' for v in new)} kg m^2 to satisfy the "
                         f"triangle inequality (relative change {d:.2g}; smallest moment "
                         f"{small:+.2%})")

    # transforms of every link relative to its body frame (q = 0 for locked joints)
    T: dict[str, tuple[np.ndarray, np.ndarray]] = {rootname: (np.eye(3), np.zeros(3))}
    order = [rootname]
    k = 0
    while k < len(order):
        n = order[k]
        k += 1
        for j in children[n]:
            R0, p0 = rpy_matrix(j.rpy), np.array(j.xyz)
            if j.name in on_path and moves(j):
                T[j.child] = (np.eye(3), np.zeros(3))   # a new body frame
            else:
                Rp, pp = T[n]
                T[j.child] = (_snap(Rp @ R0), Rp @ p0 + pp)
            order.append(j.child)

    bodies = []
    base_mass = 0.0
    for i, j in enumerate(moving_path):
        Rp, pp = T[j.parent]
        R0, p0 = _snap(Rp @ rpy_matrix(j.rpy)), Rp @ np.array(j.xyz) + pp
        m, h, Io, names = 0.0, np.zeros(3), np.zeros((3, 3)), []
        for ln, bi in body_of.items():
            lk = links[ln]
            if bi != i or lk.mass is None:
                continue
            Rl, pl = T[ln]
            cc = Rl @ np.array(lk.com) + pl
            Ic = Rl @ lk.inertia @ Rl.T
            m += lk.mass
            h += lk.mass * cc
            Io += Ic + lk.mass * (cc @ cc * np.eye(3) - np.outer(cc, cc))
            if ln != j.child:
                names.append(ln)
        com = h / m if m > 0 else np.zeros(3)
        Ic = Io - m * (com @ com * np.eye(3) - np.outer(com, com))
        Ic = 0.5 * (Ic + Ic.T)
        bodies.append(Body(j.name, j.kind, j.child, _t(R0), _t(p0), _t(j.axis), float(m),
                           _t(com), _t(Ic), tuple(names), j.lower, j.upper, j.friction))
    for ln, bi in body_of.items():
        mass = links[ln].mass
        if bi == -1 and mass:
            base_mass += mass
    _check_regular(c, moving_path, bodies, body_of, links)
    if body_of.get(endname) != last:
        c.fail(f"end[{endname}]", "the end frame must be on the last moving body")
    Re, pe = T[endname]
    if endname == moving_path[-1].child:
        Re, pe = np.eye(3), np.zeros(3)
    desc = ""
    for node in root.iter():
        text = node.text or ""
        if node.tag is ET.Comment and "modelgen:" in text:
            desc = " ".join(text.split("modelgen:", 1)[1].split())
            break
    if auto_locked:
        notes.append(f"locked at zero after the end frame: {', '.join(auto_locked)}")
    balanced = tuple((ln, _t(lk.balanced[2]), tuple(lk.com)) for ln, lk in links.items()
                     if lk.balanced is not None)
    return RigidArm(robot_name, source, rootname, tuple(bodies), endname, _t(Re), _t(pe),
                    tuple(list(lock) + auto_locked), tuple(float(v) for v in gravity), desc,
                    base_mass, tuple(notes), balanced)


def _check_regular(c: _Ctx, moving_path, bodies, body_of, links):
    """Refuse chains whose M(q) is singular at every q, naming the joint: a joint that
    moves only massless links (its row and column of M vanish), and a last body without
    inertia about its own axis (M[n, n] = a^T I_o a = 0: a point mass on the axis, or a
    rod along it). Other rank losses depend on q and are left to the runtimes."""
    def who(i):
        ls = [ln for ln, bi in body_of.items() if bi == i]
        bare = [ln for ln in ls if links[ln].mass is None]
        return ", ".join(ls) + (f" (without <inertial>: {', '.join(bare)})" if bare else "")

    n = len(bodies)
    for i in range(n):
        if all(b.mass == 0 for b in bodies[i:]):
            j = moving_path[i]
            rest = [x.name for x in moving_path[i + 1:]]
            c.fail(j.key, f"moves only massless links ({', '.join(who(k) for k in range(i, n))})"
                   f"{': so do ' + ', '.join(rest) if rest else ''}; M(q) would be singular "
                   f"(row {i + 1} zero). Give them a mass, lock the joint or end the chain "
                   "before it")
    b = bodies[-1]
    a, cm, Ic, m = np.array(b.axis), np.array(b.com), b.Ic, b.mass
    axial = a @ Ic @ a + m * (cm @ cm - (a @ cm) ** 2)
    # the terms are at most trace(Ic) + m |c|^2; below a few ulps of that it is zero
    if not axial > 8 * np.finfo(float).eps * (np.trace(Ic) + m * (cm @ cm)):
        c.fail(moving_path[-1].key, f"its body ({who(n - 1)}, mass {m:g}) has no inertia "
               f"about the joint axis ({axial:.3g} kg m^2): M(q) would be singular (entry "
               f"{n}, {n} zero). Give it an inertia, lock the joint or end the chain before it")


def resolve(name: str) -> Path:
    """Path of a bundled rigid arm ("dd-arm", "ur5", "panda")."""
    if name not in BUNDLED:
        raise SpecError(name, "", f"not a bundled rigid arm (bundled: {', '.join(BUNDLED)})")
    where, rel, _ = BUNDLED[name]
    if where == "modelgen":
        return ROBOTS_DIR / rel
    return _erd_share() / rel


def _erd_share() -> Path:
    """share/example-robot-data of the installed `example-robot-data` distribution."""
    import importlib.metadata as md
    try:
        dist = md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        raise SpecError("example-robot-data", "", "the UR5 and Panda come from the PyPI package "
                        "example-robot-data: pip install example-robot-data") from None
    for f in dist.files or ():
        s = str(f).replace("\\", "/")
        if s.endswith("share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"):
            return Path(str(dist.locate_file(f))).parents[3]
    raise SpecError("example-robot-data", "", "installed, but its share/example-robot-data "
                    "folder was not found")


def bundled() -> list[str]:
    return list(BUNDLED)


def is_urdf(ref) -> bool:
    """True for a bundled rigid arm name or a path ending in .urdf."""
    return str(ref) in BUNDLED or str(ref).lower().endswith(".urdf")


def load(ref, end: str | None = None, lock=(), gravity=(0.0, 0.0, -9.81),
         name: str | None = None, balance_inertia: bool = False) -> RigidArm:
    """A bundled rigid arm by name (with its default end frame) or a URDF file by path;
    `name` overrides the robot's name (and so the C prefix of the generated code)."""
    if str(ref) in BUNDLED:
        path = resolve(str(ref))
        end = end if end is not None else BUNDLED[str(ref)][2]
    else:
        path = Path(ref)
    source, root = _read(path)
    return parse(root, source, end=end, lock=lock, gravity=gravity, name=name,
                 balance_inertia=balance_inertia)


def loads(text: str, source: str = "<string>", **kw) -> RigidArm:
    """Parse URDF text (tests, generated descriptions); keywords as `parse`."""
    return parse(_xml(text, source), source, **kw)
