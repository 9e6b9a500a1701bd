"""Benchmark: generated C against Pinocchio's C++ library, one program, same run.

    python3 benchmarks/pinocchio_bench.py [ROBOT ...] [--variants] [--iters N] [--repeats R]

For each rigid arm (default: ur5 panda) the generated M(q) is timed against
pinocchio::crba, the generated inverse dynamics against pinocchio::rnea, the generated
forward dynamics `fd` against pinocchio::aba and `fd_derivs` (qdd and its Jacobians
d/dq, d/dqd, d/dtau) against pinocchio::computeABADerivatives, on the same
1024 random states cycled, interleaved within each repeat; the table gives medians over
the repeats and the ratio generated / Pinocchio (target <= 1.0).

Setup: `pip install -e '.[bench]'` (pin, example-robot-data and cmeel-eigen, whose Eigen
headers Pinocchio's need); Pinocchio's headers, Eigen, Boost and libpinocchio_default.so live under
site-packages/cmeel.prefix. The C++ file is compiled with Pinocchio's own compile
definitions (-DBOOST_MPL_LIMIT_LIST_SIZE=30 ... -std=c++17); the Pinocchio models are
rebuilt in C++ from the joint types, placements and inertias of Python's
buildModelFromUrdf (the wheel has no urdfdom headers), the Panda's fingers locked with
buildReducedModel exactly as modelgen locks them. Both sides are compiled with the same
compiler and flags (-O3 -march=native by default; --flags to change). Compiling the C++
takes about 80 s; the object is cached in the build folder (--build) by content hash.

--variants also times the alternative formulations (M = sum J^T I J; tau = M qdd + h + g).
"""
from __future__ import annotations

import argparse
import os
import shutil
import dataclasses
import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from modelgen.emit import planar as codegen  # noqa: E402
from modelgen.spatial import model as spatial  # noqa: E402
from modelgen.description import urdf  # noqa: E402
from modelgen.native.build import STRICT, compiler  # noqa: E402
from modelgen.emit import folder
from modelgen.resources import RUNTIME
from modelgen.emit import spatial as emit_spatial

DEFINES = ["-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "-DBOOST_FUSION_INVOKE_MAX_ARITY=12", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS"]


def prefix() -> Path:
    import pinocchio
    p = Path(pinocchio.__file__).resolve()
    for a in p.parents:
        if (a / "include" / "pinocchio").is_dir() and (a / "lib").is_dir():
            return a
    raise SystemExit(f"Pinocchio's C++ headers not found above {p}")


def pin_model(arm: urdf.RigidArm, name: str):
    import pinocchio as pin
    model = pin.buildModelFromUrdf(str(urdf.resolve(name)))
    if arm.locked:
        model = pin.buildReducedModel(model, [model.getJointId(j) for j in arm.locked],
                                      pin.neutral(model))
    return model


def export(model, name: str) -> str:
    """The data file block: joint types, axes, parents, placements, inertias."""
    lines = [f"robot {name} {model.njoints - 1}"]
    for i in range(1, model.njoints):
        j = model.joints[i]
        t = j.shortname()
        axis = [0.0, 0.0, 0.0]
        if t == "JointModelRevoluteUnaligned":
            axis = list(j.extract().axis)
        M = model.jointPlacements[i]
        Y = model.inertias[i]
        num = lambda vs: " ".join(repr(float(v)) for v in vs)
        lines.append(f"joint {model.names[i]} {t} {num(axis)} {int(model.parents[i])} "
                     f"{num(M.rotation.ravel())} {num(M.translation)} {num([Y.mass])} "
                     f"{num(Y.lever)} {num(np.asarray(Y.inertia).ravel())}")
    return "\n".join(lines) + "\n"


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode:
        raise SystemExit(f"$ {' '.join(map(str, cmd))}\n{r.stdout}\n{r.stderr}")
    return r.stdout


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("robots", nargs="*", default=["ur5", "panda"])
    ap.add_argument("--variants", action="store_true", help="also the alternative formulations")
    ap.add_argument("--iters", type=int, default=200000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--flags", default="-O3 -march=native")
    ap.add_argument("--build", default=str(HERE.parent / "build" / "pinocchio-bench"))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    flags = a.flags.split()
    build = Path(a.build)
    build.mkdir(parents=True, exist_ok=True)
    pre = prefix()
    cc = compiler()
    cxx = os.environ.get("CXX") or shutil.which("g++") or "c++"

    combos = [("crba", "rnea")]
    if a.variants:
        combos += [("jtmj", "mhg")]
    objs, descs, data = [], [], ""
    t0 = time.perf_counter()
    for name in a.robots:
        arm = urdf.load(name)
        pm = pin_model(arm, name)
        for mass, inv in combos:
            v = arm if (mass, inv) == combos[0] else dataclasses.replace(
                arm, name=f"{arm.name}_{mass}_{inv}")
            files = emit_spatial.render(v, mass, inv)
            gd = build / f"gen_{v.cname}"
            folder.write(files, gd, force=True)
            for src in (f"{v.cname}_casadi.c", f"{v.cname}_model.c"):
                o = build / (src[:-2] + ".o")
                run([cc, *STRICT, *flags, "-c", "-I", str(gd), "-o", str(o), str(gd / src)])
                objs.append(o)
            descs.append(v.cname)
            data += export(pm, name)
    t_gen = time.perf_counter() - t0
    mc = build / "bench_models.c"
    mc.write_text("#include \"mg_rigid_model.h\"\n"
                  + "".join(f"extern const mg_rigid_model {d}_model;\n" for d in descs)
                  + "const mg_rigid_model *const bench_models[] = {"
                  + ", ".join(f"&{d}_model" for d in descs) + "};\n"
                  + f"const int bench_n_models = {len(descs)};\n")
    run([cc, *STRICT, *flags, "-c", "-I", str(RUNTIME), "-o", str(build / "bench_models.o"),
         str(mc)])
    (build / "models.txt").write_text(data)

    cpp = HERE / "pinocchio_bench.cpp"
    key = hashlib.sha256(cpp.read_bytes() + " ".join(flags).encode() + str(pre).encode()
                         + (RUNTIME / "mg_rigid_model.h").read_bytes()
                         + (RUNTIME / "mg_model.h").read_bytes()).hexdigest()[:16]
    cobj = build / f"pinocchio_bench-{key}.o"
    t_cxx = 0.0
    if not cobj.exists():
        t1 = time.perf_counter()
        run([cxx, "-std=c++17", *DEFINES, *flags, "-DNDEBUG", "-I", str(pre / "include"),
             "-I", str(pre / "include" / "eigen3"), "-I", str(RUNTIME), "-c", "-o",
             str(cobj), str(cpp)])
        t_cxx = time.perf_counter() - t1
    exe = build / "pinocchio_bench"
    run([cxx, "-o", str(exe), str(cobj), str(build / "bench_models.o"), *map(str, objs),
         f"-L{pre / 'lib'}", "-lpinocchio_default", f"-Wl,-rpath,{pre / 'lib'}", "-lm"])
    out = run([str(exe), str(build / "models.txt"), str(a.iters), str(a.repeats)])
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    if a.json:
        print(json.dumps(rows, indent=2))
        return 0
    import pinocchio
    print(f"generated C vs Pinocchio {pinocchio.__version__} C++ ({cxx} / {cc} {' '.join(flags)}),"
          f" medians of {a.repeats} repeats x {a.iters} calls over 1024 random states")
    print(f"(code generation {t_gen:.1f} s" + (f", C++ compile {t_cxx:.0f} s" if t_cxx else
                                             ", C++ object cached") + ")")
    print(f"{'model':<22}{'n':>3}  {'function':<26}{'generated':>11}{'Pinocchio':>11}"
          f"{'ratio':>8}{'max rel diff':>14}")
    for r in rows:
        fn = {"M": "M(q) vs crba", "id": "M qdd + h + g vs rnea", "fd": "fd vs aba",
              "fd_derivs": "fd_derivs vs ABA derivs"}[r["what"]]
        print(f"{r['model']:<22}{r['n']:>3}  {fn:<26}{r['generated_ns'] / 1000:>9.3f}us"
              f"{r['pinocchio_ns'] / 1000:>9.3f}us{r['generated_ns'] / r['pinocchio_ns']:>8.2f}"
              f"{r['max_rel_diff']:>14.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
