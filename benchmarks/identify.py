"""Benchmark: `modelgen identify` (targets: a 5 s record in <= 60 s, frequencies in <= 5 s).

    python3 benchmarks/identify.py [--part frequencies|series|montecarlo|all]
                                   [--repeats N] [--seconds S] [--before B]
                                   [--records N] [--record-seconds S] [--noise SIGMA]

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
montecarlo   the coverage check on the C plant: --records (default 50) seeded records of
             the PD loop around single-link with EI 40 N m^2 and tip mass 1.75 kg
             (nominal 36.882 and 1.637), --record-seconds (default 0.3 s) at 1 kHz with --noise
             (default 1e-4 rad) encoder noise (`identify.plant_record`, the records of
             tests/test_identify_series.py), each fitted from the nominal description:
             mean and spread of (estimate - truth) / SE per key, the 95 % intervals'
             coverage of the truth against Binomial(n, 0.95)'s central 95 % range, the
             estimated noise level, wall and CPU time.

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


PLANT_KEYS = ["body.1.arm.EI", "body.1.tip.mass"]     # perturbed in the C plant
PLANT_TRUTH = np.array([40.0, 1.75])


def _series_record(seconds: float):
    robot = spec.load("single-link")
    text = (spec.ROBOTS_DIR / "single-link.toml").read_text().replace(
        "tip = {", "friction = { viscous = 0.02, coulomb = 0.02, velocity = 0.05 }\ntip = {", 1)
    path = Path(os.environ.get("TMPDIR", "/tmp")) / "identify-bench-single-link.toml"
    path.write_text(text)
    nominal = spec.load(path)
    keys = PLANT_KEYS + ["body.1.friction.viscous", "body.1.friction.coulomb"]
    plant = idf.with_values(robot, idf.parse_keys(robot, PLANT_KEYS), PLANT_TRUTH)
    return nominal, keys, idf.plant_record(robot, plant, seconds, 1e-4, 1, source="bench")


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


def _binomial_range(n: int, p: float = 0.95, level: float = 0.95) -> tuple[int, int]:
    """The central `level` range of Binomial(n, p): the counts k_lo..k_hi with
    P(k < k_lo) <= (1 - level) / 2 and P(k > k_hi) <= (1 - level) / 2."""
    from scipy.stats import binom
    a = (1 - level) / 2
    return int(binom.ppf(a, n, p)), int(binom.isf(a, n, p))


def montecarlo(records: int, seconds: float, noise: float) -> None:
    """Seeds 0..records-1: the C plant (single-link with EI 40 N m^2 and tip mass 1.75 kg,
    nominal 36.882 and 1.637) in the PD loop, `seconds` at 1 kHz with `noise` rad of encoder
    noise, fitted from the nominal description (EI and the tip mass)."""
    robot = spec.load("single-link")
    plant = idf.with_values(robot, idf.parse_keys(robot, PLANT_KEYS), PLANT_TRUTH)
    zs, inside, sigmas, failed = [], [], [], 0
    w0, c0, t0 = time.perf_counter(), time.process_time(), os.times()
    for seed in range(records):
        rec = idf.plant_record(robot, plant, seconds, noise, seed, source=f"c-{seed}")
        res = idf.identify(robot, [rec], PLANT_KEYS)
        if not (res.converged and res.identifiable):
            failed += 1
            continue
        zs.append((res.estimate - PLANT_TRUTH) / res.se)
        inside.append((res.ci95[:, 0] <= PLANT_TRUTH) & (PLANT_TRUTH <= res.ci95[:, 1]))
        sigmas.append(res.residuals[0]["sigma"][0])
    wall, cpu, t1 = time.perf_counter() - w0, time.process_time() - c0, os.times()
    child = (t1.children_user + t1.children_system) - (t0.children_user + t0.children_system)
    zs, inside, sigmas = np.array(zs), np.array(inside), np.array(sigmas)
    n = len(zs)
    lo, hi = _binomial_range(n)
    print(f"montecarlo: single-link C plant, {records} records of {seconds:g} s at 1 kHz, "
          f"encoder noise {noise:g} rad; {n} fits converged and identifiable, {failed} not; "
          f"{wall:.1f} s wall, {cpu:.1f} s CPU + {child:.1f} s in child processes (compilers; "
          f"{wall / records:.2f} s wall a record, record making included)")
    print(f"  noise level estimated: mean {sigmas.mean():.4g} rad (truth {noise:g}), "
          f"spread {sigmas.std(ddof=1):.2g}, range {sigmas.min():.4g}..{sigmas.max():.4g}")
    print(f"  (estimate - truth) / SE: the mean's own SE is 1/sqrt({n}) = {1 / np.sqrt(n):.3f}; "
          f"95 % coverage of the truth, binomial(n = {n}, 0.95) central 95 % range "
          f"{lo}..{hi} ({lo / n:.0%}..{hi / n:.0%})")
    for j, k in enumerate(PLANT_KEYS):
        z = zs[:, j]
        c = int(inside[:, j].sum())
        print(f"  {k:<18} truth {PLANT_TRUTH[j]:g}: z mean {z.mean():+.3f}, spread "
              f"(sd) {z.std(ddof=1):.3f}, |z| max {np.abs(z).max():.2f}; covered {c}/{n} "
              f"= {c / n:.0%} {'inside' if lo <= c <= hi else 'OUTSIDE'} {lo}..{hi}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("frequencies", "series", "montecarlo", "all"),
                    default="all")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--before", type=float, default=1.0, metavar="S",
                    help="also time CasADi's VM against the compiled step functions on an "
                         "S-second record (0: skip)")
    ap.add_argument("--records", type=int, default=50,
                    help="montecarlo: how many seeded C-plant records (default 50)")
    ap.add_argument("--record-seconds", type=float, default=0.3, metavar="S",
                    help="montecarlo: each record's length (default 0.3 s)")
    ap.add_argument("--noise", type=float, default=1e-4,
                    help="montecarlo: encoder noise in rad (default 1e-4)")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if a.part in ("frequencies", "all"):
        frequencies(a.repeats)
    if a.part in ("series", "all"):
        series(a.seconds, a.repeats, a.before)
    if a.part in ("montecarlo", "all"):
        montecarlo(a.records, a.record_seconds, a.noise)


if __name__ == "__main__":
    main()
