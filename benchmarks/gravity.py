"""Benchmark: the cost of gravity. The generated bundle (M, h, p, J, Jdot qd) of a robot
without and with a [gravity] table, called from C in the same run (their ratio is the
issue's target, <= 1.3), and the C static equilibrium (mg_equil.h) per solve.
Usage: python benchmarks/gravity.py [ROBOT] [--modes K]

Timings on a shared 2-core machine are noisy: each figure is the median of 9 repeats
(the bundle: 200k calls over 64 varied states; the equilibrium: 2000 solves over 64 joint
configurations), and the two bundles run back to back.
"""
import argparse
import dataclasses
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from modelgen.description import spec  # noqa: E402
from modelgen.emit import folder, planar  # noqa: E402
from modelgen.native.build import STRICT, compiler  # noqa: E402
from modelgen.resources import RUNTIME  # noqa: E402


def _build(r, tmp: Path, bench: str, extra=()) -> Path:
    out = tmp / r.cname
    folder.write(planar.render(r), out, force=True)
    exe = tmp / f"{r.cname}_{bench}"
    m = r.cname
    subprocess.run([compiler(), *STRICT, "-O2", "-D_POSIX_C_SOURCE=199309L",
                    f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model", "-I", str(out),
                    "-I", str(RUNTIME), "-o", str(exe), str(HERE / bench),
                    *[str(RUNTIME / e) for e in extra], str(out / f"{m}_casadi.c"),
                    str(out / f"{m}_model.c"), "-lm"], check=True)
    return exe


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("robot", nargs="?", default="thesis-3dof")
    ap.add_argument("--modes", type=int, default=None)
    a = ap.parse_args()
    r = spec.load(a.robot)
    if a.modes:
        r = r.with_modes(a.modes)
    g = r.gravity or spec.Gravity(9.81, (0.0, -1.0))
    plain = dataclasses.replace(r, gravity=None, name=r.name + "-plain")
    grav = dataclasses.replace(r, gravity=g, name=r.name + "-gravity")
    print(f"{r.name} (n_q = {r.n_q}); compiler {compiler()}, -O2")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        exes = {x.name: _build(x, tmp, "bench_bundle.c") for x in (plain, grav)}
        eq = _build(grav, tmp, "bench_equil.c", ("mg_equil.c", "mg_linalg.c"))
        t = {}
        for name, exe in exes.items():
            f = subprocess.run([str(exe)], capture_output=True, text=True,
                               check=True).stdout.split()
            t[name] = float(f[1])
            print(f"  bundle {name:<28} median {t[name] / 1000:.3f} us per call")
        print(f"  ratio gravity / gravity-free: {t[grav.name] / t[plain.name]:.3f} "
              "(target <= 1.3)")
        f = subprocess.run([str(eq)], capture_output=True, text=True, check=True).stdout.split()
        print(f"  equilibrium (C, mg_equilibrium) median {float(f[1]) / 1000:.2f} us per solve "
              f"(min {float(f[3]) / 1000:.2f}, max {float(f[5]) / 1000:.2f}; {f[7]} Newton "
              "steps at the last configuration; target <= 50 us)")


if __name__ == "__main__":
    main()
