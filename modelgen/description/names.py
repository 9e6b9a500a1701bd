"""One name rule for every description format (TOML, URDF, `--name`).

A robot's name is what the user wrote; its C prefix (`cname`) starts every exported
symbol of the generated code (`<cname>_model`, `<cname>_mass`, ...). The prefix is
derived the same way whatever the format: every run of characters other than ASCII
letters, digits and '_' becomes one '_', leading and trailing '_' are dropped, and a
prefix that would start with a digit gets an 'r' in front ("2dof planar" ->
"r2dof_planar"). Refused: names with nothing to derive from, prefixes longer than
MAX_PREFIX characters, and the runtime's own prefix `mg` (its headers are mg_*.h and
its symbols mg_*; a model called mg would overwrite them in the generated folder).
"""
from __future__ import annotations

import re

MAX_PREFIX = 48
_RUN = re.compile(r"[^A-Za-z0-9_]+")
_UNDERSCORES = re.compile(r"_+")


def c_prefix(name: object) -> str:
    """The C prefix of a name, or ValueError saying why there is none."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"must be a non-empty string (it prefixes every C symbol), got {name!r}")
    p = _UNDERSCORES.sub("_", _RUN.sub("_", name)).strip("_")
    if not p:
        raise ValueError(f"{name!r} has no letters or digits to make a C prefix from; "
                         "choose another name (or --name)")
    if p[0].isdigit():
        p = "r" + p
    if len(p) > MAX_PREFIX:
        raise ValueError(f"{name!r}: its C prefix {p!r} is longer than {MAX_PREFIX} "
                         "characters; choose a shorter name (or --name)")
    if p.lower() == "mg" or p.lower().startswith("mg_"):
        raise ValueError(f"{name!r}: the C prefix 'mg' is the runtime's own (mg_model.h, "
                         "mg_rigid_model.h, mg_*): choose another name (or --name)")
    return p
