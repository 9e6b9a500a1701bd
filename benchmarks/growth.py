"""Growth of every runtime step with the model size, by instruction counts (callgrind),
and the exponent of a power-law fit over the sizes.

Usage: python3 benchmarks/growth.py [--modes 1 2 ... 10] [--runtime LABEL=DIR ...]
           [--kinds "inner-outer full" ...] [--keep DIR]

thesis-3dof with K modes on each flexible arm (n_q = 3 + 2 K) for every K of --modes
(default 1..10: ten sizes, n_q = 5..23). Each model is generated once and its C compiled
once at -O2; benchmarks/bench_runtime.c (-DMG_COUNT_INSTRUCTIONS) is linked with the
runtime sources of each --runtime folder (default: this tree's runtime_c; give an older
checkout's runtime_c as e.g. old=/tmp/old/runtime_c to compare) and run under
`valgrind --tool=callgrind --collect-atstart=no` on the line manoeuvre's quintic (500
steps per kind, 100 SDRE solves and bundle calls; benchmarks/instructions.py describes
the counting). Prints, per runtime and kind, the instructions per call at each n_q and
the exponent b of count ~ a n_q^b fitted by least squares on the logarithms over all
sizes, plus the largest ratio between neighbouring sizes' local exponents (a cliff shows
up there).
"""
from __future__ import annotations

import argparse
import hashlib
import math
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import instructions  # noqa: E402

SOURCES = instructions.RUNTIME_SOURCES


def fit(ns, ys):
    """Exponent b of y = a n^b, least squares on (log n, log y)."""
    x = [math.log(n) for n in ns]
    y = [math.log(v) for v in ys]
    mx, my = sum(x) / len(x), sum(y) / len(y)
    return sum((a - mx) * (b - my) for a, b in zip(x, y)) / sum((a - mx) ** 2 for a in x)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--modes", type=int, nargs="+", default=list(range(1, 11)))
    ap.add_argument("--runtime", nargs="+", default=None,
                    help="LABEL=DIR of runtime sources (default: tree=runtime_c)")
    ap.add_argument("--kinds", nargs="+", default=None, help="only these rows")
    ap.add_argument("--keep", type=Path, default=None,
                    help="build folder reused between runs (generated models, objects)")
    a = ap.parse_args()
    if len(a.modes) < 2 or min(a.modes) < 1:
        ap.error("--modes: at least two mode counts >= 1")
    from modelgen.description import spec
    from modelgen.emit import folder
    from modelgen.emit import planar as codegen
    from modelgen.native.build import STRICT, compiler
    from modelgen.resources import RUNTIME
    runtimes = {}
    for item in a.runtime or [f"tree={RUNTIME}"]:
        label, _, d = item.partition("=")
        if not d or not (Path(d) / "mg_sdre.c").is_file():
            ap.error(f"--runtime {item}: expected LABEL=DIR with DIR/mg_sdre.c")
        runtimes[label] = Path(d)
    cc = compiler()
    args = instructions._driver_args("thesis-3dof", "line")
    counts: dict[str, dict[str, dict[int, int]]] = {lab: {} for lab in runtimes}
    ctx = tempfile.TemporaryDirectory()
    tmp = a.keep or Path(ctx.name)
    tmp.mkdir(parents=True, exist_ok=True)
    nqs = []
    for K in a.modes:
        r = spec.load("thesis-3dof").with_modes(K)
        m, nq = r.cname, r.n_q
        nqs.append(nq)
        tag = f"K{K}-{hashlib.sha256(repr(r).encode()).hexdigest()[:10]}"
        gen = tmp / f"gen-{tag}"
        if not gen.exists():
            folder.write(codegen.render(r), gen)
        objs = []
        for part in ("casadi", "model"):
            o = tmp / f"{tag}-{part}.o"
            if not o.exists():
                subprocess.run([cc, *STRICT, "-O2", "-I", str(gen), "-c", "-o", str(o),
                                str(gen / f"{m}_{part}.c")], check=True)
            objs.append(str(o))
        for label, rt in runtimes.items():
            exe = tmp / f"count-{tag}-{label}"
            subprocess.run([cc, *STRICT, "-O2", "-DMG_COUNT_INSTRUCTIONS",
                            f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model",
                            "-I", str(rt), "-I", str(gen), "-o", str(exe),
                            str(instructions.DRIVER),
                            *[str(rt / s) for s in SOURCES if (rt / s).is_file()], *objs,
                            "-lm"], check=True)
            cg = tmp / f"cg-{tag}-{label}"
            for f in tmp.glob(f"{cg.name}.*"):
                f.unlink()
            res = subprocess.run(["valgrind", "--tool=callgrind", "--collect-atstart=no",
                                  f"--callgrind-out-file={cg}", str(exe), *args],
                                 capture_output=True, text=True)
            if res.returncode:
                sys.exit(f"{exe.name} failed under callgrind:\n{res.stdout}{res.stderr}")
            for kind, n in instructions.parse_dumps(tmp, cg.name).items():
                counts[label].setdefault(kind, {})[nq] = n
            print(f"n_q = {nq}: {label} counted", file=sys.stderr)
    print(f"thesis-3dof, modes {a.modes} per arm (n_q = {nqs}); instructions per call "
          "(callgrind, -O2)\n")
    for label in runtimes:
        print(f"### runtime `{label}` ({runtimes[label]})\n")
        print("| step | " + " | ".join(f"n_q={n}" for n in nqs) + " | exponent | max local |")
        print("|---|" + "---|" * (len(nqs) + 2))
        for kind, row in counts[label].items():
            if a.kinds and kind not in a.kinds:
                continue
            ys = [row[n] for n in nqs]
            local = [math.log(ys[i + 1] / ys[i]) / math.log(nqs[i + 1] / nqs[i])
                     for i in range(len(nqs) - 1)]
            print(f"| {kind} | " + " | ".join(f"{y}" for y in ys) +
                  f" | {fit(nqs, ys):.2f} | {max(local):.2f} |")
        print()
    if len(runtimes) > 1:
        labels = list(runtimes)
        print(f"ratio {labels[1]} / {labels[0]} per size:\n")
        print("| step | " + " | ".join(f"n_q={n}" for n in nqs) + " |")
        print("|---|" + "---|" * len(nqs))
        for kind in counts[labels[0]]:
            if a.kinds and kind not in a.kinds:
                continue
            print(f"| {kind} | " + " | ".join(
                f"{counts[labels[1]][kind][n] / counts[labels[0]][kind][n]:.2f}" for n in nqs) + " |")


if __name__ == "__main__":
    main()
