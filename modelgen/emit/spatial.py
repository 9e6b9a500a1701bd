"""C code for a rigid spatial arm (from URDF): CasADi's output, the `mg_rigid_model`
descriptor, build files and a self-test, in one self-contained folder."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from modelgen import __version__
from modelgen.description.urdf import RigidArm
from modelgen.emit.common import casadi_sources, environment
from modelgen.emit.folder import write
from modelgen.emit import package
from modelgen.spatial.model import SLOTS, chain, functions


def render(arm: RigidArm, mass: str = "crba", inverse: str = "rnea",
           real: str = "double") -> dict:
    """All files of the output folder for a rigid arm, name -> bytes (deterministic); real
    "float" for a single-precision folder (modelgen.emit.precision)."""
    fns = functions(arm, mass, inverse)
    m = arm.cname
    files = casadi_sources(m, fns, real)
    links, _, _ = chain(arm)
    ctx = dict(arm=arm, robot=arm, m=m, M=m.upper(), fns=fns, slots=SLOTS, version=__version__,
               present={g.slot: g for g in fns}, gravity=list(arm.gravity),
               masses=[b.mass for b in arm.bodies], formulation=f"M: {mass}, id: {inverse}",
               sz={k: max(int(getattr(g.fn, f"sz_{k}")()) for g in fns)
                   for k in ("arg", "res", "iw", "w")}, real=real)
    return package.complete(files, environment(real), ctx, "spatial", "rigid_model.c.j2",
                            (("rigid_model.h.j2", f"{m}_model.h"),
                             ("rigid_selftest.c.j2", f"{m}_selftest.c"),
                             ("rigid_Makefile.j2", "Makefile"),
                             ("CMakeLists.txt.j2", "CMakeLists.txt")))


def generate(arm: RigidArm, dest: Path, force: bool = False, real: str = "double") -> dict:
    """Render and write the folder atomically (modelgen.emit.folder.write)."""
    files = render(arm, real=real)
    write(files, Path(dest), force)
    return files




# ------------------------------------------------------------------ arms with flexible links

class _FlexView:
    """What the planar templates read of a description (robot.name, n_joints, ...), for
    a FlexArm (modelgen.description.flexurdf): its folder is an `mg_model` folder."""

    def __init__(self, arm):
        self.name = arm.name
        self.urdf = arm.rigid.source
        self.end = arm.rigid.end
        self.beams = arm.beams
        self.n_joints = arm.n_joints
        self.n_elastic = arm.n_modes
        self.n_q = arm.n_joints + arm.n_modes
        self.n_out = 3
        self.cname = arm.cname
        self.output = "position"
        self.gravity = any(v != 0.0 for v in arm.gravity)
        modes = {b.body: b.n_modes for b in arm.beams}
        self.arm_modes = [modes.get(i, 0) for i in range(arm.n_joints)]


@lru_cache(maxsize=8)
def flexible_functions(arm) -> tuple:
    """The slot functions of a FlexArm as emitted: a slot of more than planar SPLIT
    instructions cut into C functions of about PART (planar.functions.chunked)."""
    from modelgen.planar.functions import chunked
    from modelgen.spatial.flexfunctions import functions as flex_functions
    return tuple(chunked(g) for g in flex_functions(arm))


def render_flexible(arm, real: str = "double") -> dict:
    """All files of the output folder of a three-dimensional arm with flexible links
    (an `mg_model` folder with the planar runtimes), name -> bytes (deterministic)."""
    from modelgen.emit.planar import _SIZES, _emitted, _sizes, _wrapper
    from modelgen.planar.functions import SplitFunction
    from modelgen.spatial.flexfunctions import FUNCTIONS
    from modelgen.spatial.flexible import stiffness_damping
    if real != "double":
        from modelgen.description.spec import SpecError
        raise SpecError(arm.source, "--real", "float builds of arms with flexible links are "
                        "not available yet (docs/flexible_urdf.md); use --real double")
    fns = flexible_functions(arm)
    m = arm.cname
    view = _FlexView(arm)
    K, D = stiffness_damping(arm)
    files = casadi_sources(m, _emitted(fns), real)
    sizes = {g.slot: _sizes(g) for g in fns}
    split = {g.slot: g for g in fns if isinstance(g, SplitFunction)}
    ctx = dict(robot=view, m=m, M=m.upper(), fns=fns, slots=FUNCTIONS,
               present={g.slot: g for g in fns}, K=K, D=D, version=__version__,
               armature=[0.0] * arm.n_joints, sizes=sizes, split=split,
               wrappers={s: _wrapper(g) for s, g in split.items()},
               sz={k: max(v[k] for v in sizes.values()) for k in _SIZES}, real=real,
               angle_rows=())       # the output is a position: no angle rows
    return package.complete(files, environment(real), ctx, "planar", "model.c.j2",
                            (("flexarm_model.h.j2", f"{m}_model.h"),
                             ("selftest.c.j2", f"{m}_selftest.c"), ("Makefile.j2", "Makefile"),
                             ("CMakeLists.txt.j2", "CMakeLists.txt")))
