"""`modelgen derive` for a rigid arm: the chain, the lumped inertials and the operation
counts of the formulations, from templates/derive_arm.md.j2 and derive_arm.tex.j2 (a
complete LaTeX article; every name escaped by the one rule of emit/documents.py)."""
from __future__ import annotations

from dataclasses import dataclass

from modelgen.description.urdf import RigidArm
from modelgen.emit import documents
from modelgen.spatial.model import chain, formulations, functions


@dataclass
class _Table:
    title: str
    head: list
    rows: list
    after: str = ""
    cols: str = ""          # LaTeX column specification (default: every column l)


def render(arm: RigidArm, fmt: str = "md") -> str:
    """The review document of a rigid arm as Markdown ("md") or a LaTeX article
    ("tex")."""
    if fmt not in ("md", "tex"):
        raise ValueError(f"unknown format {fmt!r} (choose md or tex)")
    links, Re, pe = chain(arm)
    counts = formulations(arm)
    fns = functions(arm)
    rows = []
    for i, (b, L) in enumerate(zip(arm.bodies, links)):
        ax = "xyz"[L.k]
        rows.append((i + 1, b.joint, b.kind, f"{'-' if L.sign < 0 else '+'}{ax}",
                     ", ".join(f"{v:.6g}" for v in L.p0), f"{b.mass:.6g}",
                     ", ".join(f"{v:.6g}" for v in b.com),
                     ", ".join(b.lumped) or "-"))
    tables = [
        _Table("Chain (after lumping fixed and locked links)",
               ["#", "joint", "type", "axis (body frame)", "origin p0 [m]", "mass [kg]",
                "com [m]", "lumped links"], rows,
               "Body i frame = body i-1 frame * (R0_i, p0_i) * rotation about the axis by "
               "q_i; general axes are rotated onto z by a constant change of body frame.",
               "rp{3.1cm}p{1.3cm}p{1.1cm}p{2.5cm}p{1.1cm}p{2.1cm}p{2.1cm}"),
        _Table("Formulations (CasADi instructions after CSE)", ["formulation", "instructions"],
               sorted(counts.items())),
        _Table("Generated functions", ["function", "instructions", "what"],
               [(g.cname, g.fn.n_instructions(), g.doc) for g in fns],
               cols="p{4.4cm}rp{9.6cm}"),
    ]
    ctx = {"arm": arm, "gravity": list(arm.gravity), "tables": tables}
    if fmt == "md":
        return documents.render("derive_arm.md.j2", "md", **ctx).rstrip("\n") + "\n"
    body = documents.render("derive_arm.tex.j2", "tex", **ctx)
    return documents.article(f"{arm.name}: rigid serial arm from {arm.source}", body)
