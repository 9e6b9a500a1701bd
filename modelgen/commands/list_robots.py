"""`modelgen list`: the bundled robots."""
from __future__ import annotations

HELP = "bundled robots"
DESCRIPTION = None


def add_arguments(p) -> None:
    pass


def run(args) -> int:
    from modelgen.description import spec, urdf
    for name in spec.bundled():
        r = spec.load(name)
        print(f"{name:<16} {r.n_joints} joints, {r.n_elastic} elastic  {r.description}")
    for name in urdf.bundled():
        try:
            a = urdf.load(name)
            print(f"{name:<16} {a.n} joints, rigid (URDF, end frame {a.end})")
        except spec.SpecError as e:
            print(f"{name:<16} unavailable: {e}")
    return 0
