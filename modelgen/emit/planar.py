"""C code for a planar flexible model: CasADi's generator for the expressions, jinja2 for
the descriptor, build files and self-test.

The output folder is self-contained (sources, descriptor, build files, a self-test
main) and every exported symbol carries the model's name, so several models link into
one program. Writing is atomic (`modelgen.emit.folder`).
"""
from __future__ import annotations

from pathlib import Path

from modelgen import __version__
from modelgen.description.spec import Robot
from modelgen.emit.common import environment, casadi_sources
from modelgen.emit.folder import write
from modelgen.emit.precision import selftest_float
from modelgen.emit import package
from modelgen.planar.chain import derive
from modelgen.planar.functions import FUNCTIONS, SplitFunction, functions
from modelgen.symbolic import GenFunction

_SIZES = ("arg", "res", "iw", "w")


def _sizes(g: GenFunction) -> dict[str, int]:
    """Work sizes of the C function of a slot (a split slot's are its wrapper's)."""
    if isinstance(g, SplitFunction):
        return {k: getattr(g, f"sz_{k}") for k in _SIZES}
    return {k: int(getattr(g.fn, f"sz_{k}")()) for k in _SIZES}


def _emitted(fns) -> list[GenFunction]:
    """The CasADi functions that become C: a slot's own, or a split slot's pieces (a
    piece shared by two slots, the mass stages of mass and bundle, once)."""
    out, seen = [], set()
    for g in fns:
        for f in ([c.fn for c in g.calls] if isinstance(g, SplitFunction) else [g.fn]):
            if f.name() not in seen:
                seen.add(f.name())
                out.append(GenFunction(g.slot, f, g.doc))
    return out


def _wrapper(g: SplitFunction) -> dict:
    """C snippets of a split slot's wrapper (templates/model.c.j2): per call, the guard
    (the results that need it), the argument and result pointers."""
    blocks = []     # (guard, calls): consecutive calls under the same guard
    for c in g.calls:
        # a piece's own pointer arrays are exactly its inputs and outputs (no calls)
        assert c.fn.sz_arg() == c.fn.n_in() and c.fn.sz_res() == c.fn.n_out(), c.fn.name()
        guard = g.guard(c)

        def ptr(base, k, off):
            p = f"{base}[{k}]"
            if not off:
                return p
            # NULL stays NULL (no arithmetic on it) unless the guard excludes it
            return f"{p} + {off}" if guard == (k,) else f"{p} ? {p} + {off} : 0"

        def work(off):
            return f"w + {off}" if off else "w"

        ins = [ptr("arg", i[1], 0) if i[0] == "arg" else work(i[1]) for i in c.ins]
        outs = [work(o[1]) if o[0] == "w" else ptr("res", o[1], o[2]) for o in c.outs]
        call = dict(name=c.fn.name(), ins=ins, outs=outs)
        text = " || ".join(f"res[{k}]" for k in guard)
        if blocks and blocks[-1][0] == text:
            blocks[-1][1].append(call)
        else:
            blocks.append((text, [call]))
    calls = [c for _, cs in blocks for c in cs]
    return dict(blocks=blocks, n_a=max(len(c["ins"]) for c in calls),
                n_r=max(len(c["outs"]) for c in calls))


def render(robot: Robot, real: str = "double") -> dict[str, bytes]:
    """All files of the output folder, name -> bytes (deterministic); real "float" for a
    single-precision folder (modelgen.emit.precision)."""
    dv = derive(robot)
    fns = functions(robot)
    m = robot.cname
    files = casadi_sources(m, _emitted(fns), real)
    sizes = {g.slot: _sizes(g) for g in fns}
    split = {g.slot: g for g in fns if isinstance(g, SplitFunction)}
    ctx = dict(robot=robot, m=m, M=m.upper(), fns=fns, slots=FUNCTIONS,
               present={g.slot: g for g in fns}, K=dv.K, D=dv.D, version=__version__,
               armature=[b.armature for b in robot.bodies], sizes=sizes, split=split,
               wrappers={s: _wrapper(g) for s, g in split.items()},
               sz={k: max(v[k] for v in sizes.values()) for k in _SIZES}, real=real)
    return package.complete(files, environment(real), ctx, "planar", "model.c.j2",
                            (("model.h.j2", f"{m}_model.h"),
                             ("selftest.c.j2", f"{m}_selftest.c"), ("Makefile.j2", "Makefile"),
                             ("CMakeLists.txt.j2", "CMakeLists.txt")), selftest_float)


def generate(robot: Robot, dest: Path, force: bool = False,
             real: str = "double") -> dict[str, bytes]:
    files = render(robot, real)
    write(files, dest, force)
    return files
