"""C code for a rigid spatial arm (from URDF): CasADi's output, the `mg_rigid_model`
descriptor, build files and a self-test, in one self-contained folder."""
from __future__ import annotations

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


