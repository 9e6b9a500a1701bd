"""Python overhead of one `simulate` run (target: time outside C <= 10 %).

With a warm, already built runtime (the build cache and one run beforehand), times
`modelgen.studies.simulate.run` end to end and the C call inside it (Result.wall_s: the
one mg_simulate call), over repeated runs whose mu changes every run (so the zero-dynamics
check along the path is recomputed each time, as in a sweep over mu), and over repeated
identical runs. Prints medians and the fraction of the wall time spent outside C.

    python3 benchmarks/overhead.py [--robot thesis-3dof] [--manoeuvre line] [--runs 20]
"""
from __future__ import annotations

import argparse
import statistics
import time

from modelgen.description.spec import load
from modelgen.native.runtime import Runtime
from modelgen.studies.simulate import Settings, run


def measure(robot, manoeuvre, settings_of, runs):
    rt = Runtime(robot)
    run(robot, manoeuvre, settings_of(0), rt)          # warm: build, caches, imports
    total, c = [], []
    for i in range(runs):
        t0 = time.perf_counter()
        res = run(robot, manoeuvre, settings_of(i), rt)
        total.append(time.perf_counter() - t0)
        c.append(res.wall_s)
    T, C = statistics.median(total), statistics.median(c)
    outside = statistics.median([1 - ci / ti for ci, ti in zip(c, total)])
    gap = statistics.median([ti - ci for ci, ti in zip(c, total)])
    return T, C, outside, gap


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="thesis-3dof")
    ap.add_argument("--manoeuvre", default="line")
    ap.add_argument("--runs", type=int, default=20)
    a = ap.parse_args(argv)
    r = load(a.robot)
    cases = {
        "mu varied per run": lambda i: Settings(params={"mu": 0.70 + 0.001 * i}),
        "identical runs": lambda i: Settings(),
        "plant mismatch (payload x 1.1)": lambda i: Settings(
            plant={"plant_payload": 1.1 * (r.payload.mass if r.payload else
                                          r.bodies[-1].tip.mass)}),
    }
    print(f"{r.name}, manoeuvre {a.manoeuvre}, {a.runs} runs each (medians)")
    print(f"{'case':<34}{'run [ms]':>10}{'C [ms]':>10}{'outside [ms]':>14}{'outside C':>11}")
    for name, f in cases.items():
        T, C, out, gap = measure(r, a.manoeuvre, f, a.runs)
        print(f"{name:<34}{1e3 * T:>10.1f}{1e3 * C:>10.1f}{1e3 * gap:>14.2f}{100 * out:>10.1f}%")
    print("run: simulate.run end to end; C: the mg_simulate call (Result.wall_s); outside: "
          "run - C per run; medians over the runs")


if __name__ == "__main__":
    main()
