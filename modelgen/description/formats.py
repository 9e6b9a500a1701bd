"""Description formats: which parser reads a ROBOT argument, and what it yields.

Each format says which references it claims (a bundled name or a file suffix), how to
load one, and which model it describes: "planar" (flexible links, modelgen.planar) or
"spatial" (rigid serial arm, modelgen.spatial) or "flexible-spatial" (a URDF arm with
beams, modelgen.spatial.flexible; `modelgen modes`, `generate` and `check` take it yet). The CLI asks `find(ref)` and never
tests suffixes itself. Adding a format: its parser module in this folder and an entry
in FORMATS (first match wins; the TOML entry takes everything else).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from modelgen.description import flexurdf, spec, urdf


@dataclass(frozen=True)
class Format:
    name: str
    model: str                      # "planar" | "spatial" | "flexible-spatial"
    claims: Callable[[str], bool]
    load: Callable
    options: tuple[str, ...]        # the format-specific load options it accepts


def _looks_like_urdf(ref: str) -> bool:
    """A .urdf path or bundled arm, or any other file whose text starts as an XML <robot>
    (a URDF saved as .xml); a .toml file is always TOML."""
    if urdf.is_urdf(ref):
        return True
    from pathlib import Path
    p = Path(ref)
    if p.suffix.lower() == ".toml" or not p.is_file():
        return False
    try:
        with open(p, "rb") as f:
            head = f.read(4096).lstrip()
    except OSError:
        return False
    return head.startswith(b"<") and b"<robot" in head


def accepted_names() -> str:
    """Every bundled name a ROBOT argument accepts, by format (for error messages)."""
    return (f"bundled: {', '.join(spec.bundled())} (planar, TOML) and "
            f"{', '.join(urdf.bundled())} (rigid URDF arms; ur5 and panda from the "
            "example-robot-data package)")


def _load_toml(ref):
    """spec.load, with a missing file / unknown name naming every bundled robot of every
    format (spec.load alone lists the planar ones: it also serves planar-only options)."""
    from pathlib import Path
    p = Path(ref)
    if not p.exists() and not (not p.suffix and (spec.ROBOTS_DIR / f"{ref}.toml").exists()):
        raise spec.SpecError(str(ref), "", "no such file, and not a bundled robot "
                             f"({accepted_names()})")
    return spec.load(ref)


FORMATS: tuple[Format, ...] = (
    Format("urdf", "spatial", _looks_like_urdf, urdf.load,
           ("end", "lock", "name", "balance_inertia")),
    Format("flexible-urdf", "flexible-spatial", flexurdf.is_flexurdf, flexurdf.load,
           ("end", "name")),
    Format("toml", "planar", lambda ref: True, _load_toml, ()),
)


def find(ref) -> Format:
    return next(f for f in FORMATS if f.claims(str(ref)))
