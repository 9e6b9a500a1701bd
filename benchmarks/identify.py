"""Benchmark: `modelgen identify` (issue 21 targets).

    python3 benchmarks/identify.py [--part frequencies|series|all] [--repeats N]
                                   [--seconds S] [--before B]

frequencies  thesis-3dof, four keys (both arms' EI, the payload mass, the elbow
             armature) from 3 configurations x 4 measured frequencies with 0.5 % noise:
             the whole `identify` call, cold (the affine model's derivations included)
             and warm (a repeated fit, as in a Monte Carlo study). Target <= 5 s.
series       single-link, four keys (the arm's EI, the tip mass, viscous and Coulomb
             joint friction) from an S-second record at 1 kHz (default 5 s) of the PD
             loop around the perturbed C plant, with 1e-4 rad encoder noise: the whole
             `identify` call, the first one (which compiles the one-sample functions
             unless the build cache has them) and the median of --repeats. Target <= 60 s.
             With --before B (default 1 s): the same fit on a B-second record with the
             functions in CasADi's virtual machine (COMPILE off) and compiled, medians
             of --repeats each, and their CPU ratio. The C plant has no friction, so the truth
             of the two friction keys is 0 and the nominal description starts them at
             0.02 N m s/rad and 0.02 N m.

The machine is shared: the figures are what this run measured (medians of --repeats),
with the load average printed beside them.
"""
import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from modelgen.description import spec                  # noqa: E402
from modelgen.planar import modes                      # noqa: E402
from modelgen.studies import identify as idf           # noqa: E402


def frequencies(repeats: int) -> None:
    robot = spec.load("thesis-3dof")
    keys = ["body.1.arm.EI", "body.2.arm.EI", "payload.mass", "body.2.armature"]
    truth = [40.0, 33.0, 2.6, 0.055]
    true_robot = idf.with_values(robot, idf.parse_keys(robot, keys), truth)
    rng = np.random.default_rng(0)
    recs = []
    for cfg in ([0.0, 0.0, 0.0], [0.0, 1.0, 0.5], [0.0, -1.2, 1.0]):
        w = modes.natural_frequencies(true_robot, cfg, "free")[:4]
        recs.append(idf.FrequencyRecord(np.array(cfg), "free",
                                        w * (1 + 0.005 * rng.standard_normal(4)), 0.005 * w))
    idf._MODELS.clear()
    t = time.perf_counter()
    res = idf.identify(robot, recs, keys)
    cold = time.perf_counter() - t
    warm = []
    for _ in range(repeats):
        t = time.perf_counter()
        res = idf.identify(robot, recs, keys)
        warm.append(time.perf_counter() - t)
    print(f"frequencies: thesis-3dof, 4 keys, 12 frequencies: cold {cold:.2f} s, warm median "
          f"{statistics.median(warm):.3f} s ({repeats} repeats); IPOPT {res.status} in "
          f"{res.iterations} iterations (target <= 5 s)")


def _series_record(seconds: float):
    from modelgen.native.runtime import Runtime
    Ts = 1e-3
    robot = spec.load("single-link")
    text = (spec.ROBOTS_DIR / "single-link.toml").read_text().replace(
        "tip = {", "friction = { viscous = 0.02, coulomb = 0.02, velocity = 0.05 }\ntip = {", 1)
    path = Path(os.environ.get("TMPDIR", "/tmp")) / "identify-bench-single-link.toml"
    path.write_text(text)
    nominal = spec.load(path)
    keys = ["body.1.arm.EI", "body.1.tip.mass", "body.1.friction.viscous",
            "body.1.friction.coulomb"]
    plant = idf.with_values(robot, idf.parse_keys(robot, keys[:2]), [40.0, 1.75])
    t = np.arange(0, seconds + Ts / 2, Ts)
    thd = 0.3 * np.sin(2 * np.pi * 0.7 * t) + 0.1 * np.sin(2 * np.pi * 3.1 * t)
    thdd = (0.3 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * t)
            + 0.1 * 2 * np.pi * 3.1 * np.cos(2 * np.pi * 3.1 * t))
    out = Runtime(robot).replay(np.zeros((t.size, 1)), thd[:, None], thdd[:, None], [0.0],
                                Ts=Ts, Kp=[20.0], Kd=[2.0], plant=plant)
    theta = out["q"][:, :1] + 1e-4 * np.random.default_rng(1).standard_normal((t.size, 1))
    return nominal, keys, idf.SeriesRecord(t, out["tau"], theta, None, "bench")


def _timed(nominal, keys, rec, compiled: bool, repeats: int):
    idf.COMPILE = compiled
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = idf.identify(nominal, [rec], keys)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    idf.COMPILE = True
    return statistics.median(walls), statistics.median(cpus), res


def series(seconds: float, repeats: int, before: float) -> None:
    nominal, keys, rec = _series_record(seconds)
    t0 = time.perf_counter()
    res = idf.identify(nominal, [rec], keys)          # compiles, unless the cache has it
    first = time.perf_counter() - t0
    wall, cpu, res = _timed(nominal, keys, rec, True, repeats)
    print(f"series: single-link, 4 keys, {seconds:g} s at 1 kHz: first call {first:.1f} s "
          f"(the step functions' C compiled unless cached); median {wall:.1f} s wall, "
          f"{cpu:.1f} s CPU ({repeats} repeats); IPOPT {res.status} in {res.iterations} "
          "iterations (target <= 60 s)")
    for k, e, s in zip(res.keys, res.estimate, res.se):
        print(f"  {k:<26} {e:12.6g} +- {s:.3g}")
    if before > 0:
        nominal, keys, rec = _series_record(before)
        vm = _timed(nominal, keys, rec, False, repeats)
        cc = _timed(nominal, keys, rec, True, repeats)
        print(f"series, {before:g} s record: CasADi's VM median {vm[0]:.1f} s wall "
              f"({vm[1]:.1f} s CPU), compiled {cc[0]:.1f} s wall ({cc[1]:.1f} s CPU): "
              f"{vm[1] / cc[1]:.1f}x in CPU; the same estimates to "
              f"{np.max(np.abs(vm[2].estimate - cc[2].estimate) / cc[2].se):.1e} SE")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("frequencies", "series", "all"), default="all")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--before", type=float, default=1.0, metavar="S",
                    help="also time CasADi's VM against the compiled step functions on an "
                         "S-second record (0: skip)")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if a.part in ("frequencies", "all"):
        frequencies(a.repeats)
    if a.part in ("series", "all"):
        series(a.seconds, a.repeats, a.before)


if __name__ == "__main__":
    main()
