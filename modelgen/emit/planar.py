"""C code for a planar flexible model: CasADi's generator for the expressions, jinja2 for
the descriptor, build files and self-test.

The output folder is self-contained (sources, descriptor, build files, a self-test
main) and every exported symbol carries the model's name, so several models link into
one program. Writing is atomic (`modelgen.emit.folder`).
"""
from __future__ import annotations

from pathlib import Path

from modelgen import __version__
from modelgen.description.outputs import OUTPUTS
from modelgen.description.spec import Robot, SpecError
from modelgen.emit.common import environment, casadi_sources
from modelgen.emit.folder import write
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


FLOAT_MAX = 3.4028234663852886e38     # the largest finite float (FLT_MAX)


def check_float_range(robot: Robot, dv) -> None:
    """A float folder's constants must be floats: refuse (SpecError naming the keys of
    each arm concerned) a model whose stiffness K or damping D has an entry beyond
    FLOAT_MAX, which float C turns into inf (and -Werror=overflow refuses to compile).
    K of the mass-normalised elastic coordinates grows like EI beta^4 / (mass L^3), so a
    short, stiff, light arm with many modes leaves the float range inside the
    description's plausible ranges (arm length 1e-4 m, EI 1e12, mass 1e-6 kg, 30 modes:
    K up to 2e40)."""
    import numpy as np
    K, D = np.abs(np.asarray(dv.K, float)), np.abs(np.asarray(dv.D, float))
    over = (K > FLOAT_MAX) | (D > FLOAT_MAX)
    if not over.any():
        return
    N = robot.n_joints
    bad, k = [], N
    for i, nm in enumerate(robot.arm_modes):
        rows = slice(k, k + nm)
        if nm and (over[rows].any() or over[:, rows].any()):
            a = robot.bodies[i].arm
            bad.append(f"body[{i}].arm (EI = {a.EI:g} N m^2, length = {a.length:g} m, mass = "
                       f"{a.mass:g} kg, modes = {a.modes})")
        k += nm
    worst = float(max(K.max(), D.max()))
    raise SpecError(robot.source, "--real float", f"{int(over.sum())} of {K.size} entries of "
                    f"K or D exceed the float range (largest {worst:.3g} > {FLOAT_MAX:.3g}): "
                    f"{'; '.join(bad) or 'the elastic coordinates'} do not fit in float; "
                    "use --real double, fewer modes, or a longer, softer or heavier arm")


def check_float_literals(robot: Robot, files: dict) -> None:
    """Any other constant of the float C beyond FLOAT_MAX (products of the description's
    numbers that K and D do not show): refused like check_float_range, naming every
    flexible arm's keys."""
    import re
    lit = re.compile(rb"(?<![\w.])(\d+\.?\d*(?:[eE][+-]?\d+)?)f\b")
    big = [float(x) for src in files.values() for x in lit.findall(src)
           if float(x) > FLOAT_MAX]
    if big:
        arms = [f"body[{i}].arm (EI = {b.arm.EI:g} N m^2, length = {b.arm.length:g} m, "
                f"mass = {b.arm.mass:g} kg, modes = {b.arm.modes})"
                for i, b in enumerate(robot.bodies) if b.arm is not None]
        raise SpecError(robot.source, "--real float", f"{len(big)} constants of the float C "
                        f"exceed the float range (largest {max(big):.3g} > {FLOAT_MAX:.3g}): "
                        f"the model of {'; '.join(arms) or robot.name} does not fit in float; "
                        "use --real double")


def render(robot: Robot, real: str = "double") -> dict[str, bytes]:
    """All files of the output folder, name -> bytes (deterministic); real "float" for a
    single-precision folder (modelgen.emit.precision)."""
    dv = derive(robot)
    if real == "float":
        check_float_range(robot, dv)
    fns = functions(robot)
    m = robot.cname
    files = casadi_sources(m, _emitted(fns), real)
    if real == "float":
        check_float_literals(robot, files)
    sizes = {g.slot: _sizes(g) for g in fns}
    split = {g.slot: g for g in fns if isinstance(g, SplitFunction)}
    ctx = dict(robot=robot, m=m, M=m.upper(), fns=fns, slots=FUNCTIONS,
               present={g.slot: g for g in fns}, K=dv.K, D=dv.D, version=__version__,
               armature=[b.armature for b in robot.bodies], sizes=sizes, split=split,
               wrappers={s: _wrapper(g) for s, g in split.items()},
               sz={k: max(v[k] for v in sizes.values()) for k in _SIZES}, real=real,
               angle_rows=OUTPUTS[robot.output].angles)
    return package.complete(files, environment(real), ctx, "planar", "model.c.j2",
                            (("model.h.j2", f"{m}_model.h"),
                             ("selftest.c.j2", f"{m}_selftest.c"), ("Makefile.j2", "Makefile"),
                             ("CMakeLists.txt.j2", "CMakeLists.txt")))


def generate(robot: Robot, dest: Path, force: bool = False,
             real: str = "double") -> dict[str, bytes]:
    files = render(robot, real)
    write(files, dest, force)
    return files
