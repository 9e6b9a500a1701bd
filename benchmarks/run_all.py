"""Every benchmark in one command, one Markdown table and one CSV.

Usage: python3 benchmarks/run_all.py [--out DIR] [--repeats R] [--only NAME ...] [--skip NAME ...]

Rows, each with the median, minimum and maximum of its samples and the ratio of the median
to the anchor's median measured in the same run:
  * anchor: a fixed C loop (10^6 dependent multiply-adds, -O2), so that the ratios compare
    across machines and loads (a slower moment slows the anchor as well);
  * the C runtime steps of thesis-3dof (benchmarks/bench_runtime.c: each kind's time per
    step over the 2500-step line manoeuvre, 7 repeats; the SDRE solve, 7 x 2000 solves)
    and the model bundle (benchmarks/bench_bundle.c, 9 repeats of 200000 calls): the
    median, minimum and maximum over those repeats (the drivers print them);
  * every benchmark script of this folder, run as its usage line gives (default
    arguments), R times (--repeats, default 1): its wall time. Each run's output is
    kept in DIR/<script>.txt, where its own figures are.
Writes DIR/benchmarks.md and DIR/benchmarks.csv (default DIR: benchmarks/results).
Speed is never asserted in the tests; instruction counts are (benchmarks/instructions.py).
"""
from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

# the scripts, in the order they run (cheap first); each with the arguments it runs with
SCRIPTS = {
    "instructions": [], "bundle": [], "runtime": [], "plant": [], "overhead": [],
    "python_calls": [], "warm_start": [], "worst_case": [], "fmu_step": [],
    "sdre_profile": ["--no-e2e"],
    "stability_map": [], "optimal_compare": [], "embedded": [], "pinocchio_bench": [],
    "sweep_bench": [], "compile_size": [], "growth": [], "fd_derivs_growth": [],
}
ANCHOR_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(void) {
    volatile double seed = 0.999999;
    int r;
    for (r = 0; r < 9; ++r) {
        double x = 1.0, a = seed, t0 = now();
        long i;
        for (i = 0; i < 1000000; ++i) x = x * a + 1e-9;
        printf("%.3f %g\n", (now() - t0) * 1e6, x);
    }
    return 0;
}
"""


def stats(xs):
    return statistics.median(xs), min(xs), max(xs)


def anchor(cc: str, tmp: Path) -> list[float]:
    src, exe = tmp / "anchor.c", tmp / "anchor"
    src.write_text(ANCHOR_C)
    subprocess.run([cc, "-O2", "-o", str(exe), str(src)], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    return [float(line.split()[0]) for line in out.split("\n") if line.strip()]


def runtime_rows(cc: str, tmp: Path) -> list[tuple[str, str, list[float]]]:
    """(row, unit, samples): bench_runtime.c's kinds (median/min/max of its repeats, which
    it prints) and bench_bundle.c."""
    from modelgen.description import spec
    from modelgen.emit import folder
    from modelgen.emit import planar as codegen
    from modelgen.native.runtime import SOURCES
    from modelgen.planar import kinematics
    from modelgen.resources import RUNTIME
    from modelgen.studies import manoeuvres
    r = spec.load("thesis-3dof")
    m = r.cname
    gen = tmp / "gen"
    folder.write(codegen.render(r), gen)
    tr = manoeuvres.get("line", r)
    th0 = kinematics.ik(r, tr.p[0], branch=-1)
    thf = kinematics.ik(r, tr.p[-1], branch=-1)
    exe = tmp / "bench_runtime"
    subprocess.run([cc, "-std=c99", "-O2", f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model",
                    "-I", str(gen), "-I", str(RUNTIME), "-o", str(exe),
                    str(HERE / "bench_runtime.c"), *[str(RUNTIME / s) for s in SOURCES],
                    str(gen / f"{m}_casadi.c"), str(gen / f"{m}_model.c"), "-lm"], check=True)
    out = subprocess.run([str(exe), *(repr(float(v)) for v in (*th0, *tr.p[0], *tr.p[-1], *thf))],
                         capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.strip().splitlines():
        name, rest = line.split(":", 1)
        f = rest.split()
        vals = {f[i]: float(f[i + 1]) for i in range(0, len(f) - 1, 2) if f[i].endswith("_ns")}
        rows.append((f"thesis-3dof C: {name.strip()}", "us",
                     [vals["median_ns"] / 1e3, vals["min_ns"] / 1e3, vals["max_ns"] / 1e3]))
    exe = tmp / "bench_bundle"
    subprocess.run([cc, "-std=c99", "-O2", f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model",
                    "-I", str(gen), "-o", str(exe), str(HERE / "bench_bundle.c"),
                    str(gen / f"{m}_casadi.c"), str(gen / f"{m}_model.c"), "-lm"], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    f = out.split()
    vals = {f[i]: float(f[i + 1]) for i in range(0, len(f) - 1, 2) if f[i].endswith("_ns")}
    rows.append(("thesis-3dof C: model bundle", "us",
                 [vals["median_ns"] / 1e3, vals["min_ns"] / 1e3, vals["max_ns"] / 1e3]))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=HERE / "results")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--only", nargs="+", choices=list(SCRIPTS), default=None)
    ap.add_argument("--skip", nargs="+", choices=list(SCRIPTS), default=[])
    a = ap.parse_args()
    if a.repeats < 1:
        ap.error(f"--repeats: {a.repeats} must be >= 1")
    from modelgen.native.build import compiler
    cc = compiler()
    a.out.mkdir(parents=True, exist_ok=True)
    rows: list[tuple[str, str, list[float]]] = []
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        anc = anchor(cc, tmp)
        rows.append(("anchor: 1e6 dependent multiply-adds in C (-O2)", "us", anc))
        rows += runtime_rows(cc, tmp)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    for name, args in SCRIPTS.items():
        if (a.only and name not in a.only) or name in a.skip:
            continue
        walls, log = [], a.out / f"{name}.txt"
        with log.open("w") as fh:
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                r = subprocess.run([sys.executable, str(HERE / f"{name}.py"), *args],
                                   stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
                walls.append(time.perf_counter() - t0)
                if r.returncode:
                    print(f"{name}.py exited {r.returncode} (see {log})", file=sys.stderr)
        rows.append((f"script: {name}.py {' '.join(args)}".rstrip(), "s", walls))
        print(f"{name}: {statistics.median(walls):.1f} s", file=sys.stderr)
    a_med = statistics.median(anc)
    md = ["| benchmark | unit | median | min | max | median / anchor |", "|---|---|---|---|---|---|"]
    with (a.out / "benchmarks.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["benchmark", "unit", "median", "min", "max", "ratio_to_anchor", "samples"])
        for label, unit, xs in rows:
            med, lo, hi = stats(xs)
            ratio = (med * (1e6 if unit == "s" else 1)) / a_med
            w.writerow([label, unit, f"{med:.6g}", f"{lo:.6g}", f"{hi:.6g}", f"{ratio:.4g}", len(xs)])
            md.append(f"| {label} | {unit} | {med:.4g} | {lo:.4g} | {hi:.4g} | {ratio:.3g} |")
    text = ("# Benchmarks, one run\n\nanchor median: "
            f"{a_med:.1f} us; ratio = median (in us) / anchor median (us); script outputs in "
            "the .txt files beside this one.\n\n" + "\n".join(md) + "\n")
    (a.out / "benchmarks.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
