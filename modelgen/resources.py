"""Where the jinja2 templates and the hand-written C runtimes are.

In a checkout (and an editable install) they are the top-level `templates/` and
`runtime_c/` folders beside the package; a wheel carries them inside the package as
`modelgen/templates` and `modelgen/runtime_c` (see pyproject.toml). Both layouts hold
the same files, so everything else asks this module and never builds the path itself.

It also holds, as data in the lowest layer, which runtime_c files each use needs, in link
order: the feedforward table's sources (native/feedforward.py SOURCES, the stream filter,
the FMUs) and what a generated folder copies and builds into its library
(emit/package.py). examples/Makefile, docs/packaging.md and README's runtime table are
checked against these lists (tests/test_docs.py).
"""
from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def _find(name: str) -> Path:
    for base in (_PKG, _PKG.parent):
        if (base / name).is_dir():
            return base / name
    raise FileNotFoundError(f"modelgen installation is incomplete: no {name}/ folder "
                            f"in {_PKG} or {_PKG.parent}")


TEMPLATES = _find("templates")
RUNTIME = _find("runtime_c")

# every runtime_c source the feedforward table (mg_ff.c) links, in link order
FEEDFORWARD_SOURCES = ("mg_linalg.c", "mg_svd.c", "mg_sdre.c", "mg_mtip.c", "mg_rigid.c",
                       "mg_ff.c", "mg_equil.c")

# What each kind of model's runtimes need (runtime_c; README's runtime table): the
# planar flexible models get every feedforward, the PD loop around the simulated plant
# and the one-call manoeuvre; the rigid URDF arms the computed-torque loops.
PLANAR_RUNTIME = dict(
    headers=("mg_model.h", "mg_status.h", "mg_work.h", "mg_linalg.h", "mg_svd.h",
             "mg_sdre.h", "mg_mtip.h", "mg_rigid.h", "mg_ff.h", "mg_loop.h", "mg_sim.h",
             "mg_equil.h"),
    sources=FEEDFORWARD_SOURCES[:-1] + ("mg_loop.c", "mg_sim.c") + FEEDFORWARD_SOURCES[-1:])
SPATIAL_RUNTIME = dict(
    headers=("mg_model.h", "mg_rigid_model.h", "mg_status.h", "mg_work.h", "mg_linalg.h",
             "mg_ctl.h"),
    sources=("mg_linalg.c", "mg_ctl.c"))
