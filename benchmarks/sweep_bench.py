"""Benchmark: `modelgen sweep` on Dask (targets).

    python3 benchmarks/sweep_bench.py [--part efficiency|overhead|montecarlo|all]
                                      [--points N] [--mc-samples N] [--out DIR]

efficiency  the same chunks of modified-tip line runs on an embedded LocalCluster of 1
            and of 2 worker processes (one thread each), timed from submission to the
            last result with the workers already warm (runtime loaded); parallel
            efficiency = T1 / (2 T2)  (target >= 0.85). Medians of --repeats.
overhead    per run, in this process: the wall time of the whole point (sweep.run_point:
            settings, trajectory, IK, zero-dynamics check, metrics) against the time
            inside the C simulation (Result.wall_s); fraction outside C = 1 - C / wall
            (target <= 10 %), median per method.
montecarlo  a 10^4-run Monte-Carlo of the line manoeuvre (random mu, d and PD gains,
            the spec of examples/study_sweep.toml without the plant mismatch) through
            the full `sweep` path on 2 workers; the rate, and the time on 64 workers
            extrapolated from the measured per-worker rate and the measured efficiency.

The machine is shared: the figures are what this run measured, with the load average
printed beside them.
"""
import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

SPEC = """
[sweep]
design = "{design}"
seed = 5
chunk = {chunk}
{samples}

[fixed]
robot = "thesis-3dof"
manoeuvre = "line"
ff = "{ff}"

{dims}
"""

MC_DIMS = """
[dims.mu]
range = [0.5, 0.95]
[dims.d]
range = [0.005, 0.1]
scale = "log"
[dims.kp_scale]
dist = "normal"
mean = 1.0
std = 0.15
range = [0.5, 1.5]
[dims.kd_scale]
dist = "normal"
mean = 1.0
std = 0.15
range = [0.5, 1.5]
"""


def _load():
    return f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"


def _warm(lay_digest):
    from modelgen.description import spec as dspec
    from modelgen.studies import sweep
    sweep._adopt_digest(lay_digest)
    sweep.runtime(dspec.load("thesis-3dof"))
    from modelgen.studies import stability
    stability._model(dspec.load("thesis-3dof"))
    return os.getpid()


def _timed_chunk(k, pts, lay):
    """run_chunk, and the CPU time this worker process spent on it."""
    from modelgen.studies import sweep
    c0 = time.process_time()
    _, rows = sweep.run_chunk(k, pts, lay)
    return time.process_time() - c0, len(rows)


def efficiency(tmp: Path, points: int, repeats: int):
    import logging

    from distributed import Client, LocalCluster

    from modelgen.studies import sweep, sweep_spec
    spec_path = tmp / "eff.toml"
    spec_path.write_text(SPEC.format(design="random", chunk=4, samples=f"samples = {points}",
                                     ff="modified-tip", dims=MC_DIMS))
    spec = sweep_spec.load(spec_path)
    pts = sweep_spec.points(spec)
    lay = sweep.layout(spec)
    sweep.prebuild(spec)
    groups = [pts[k * spec.chunk:(k + 1) * spec.chunk] for k in range(spec.n_chunks)]
    times, cpu = {}, {}
    for w in (1, 2):
        cluster = LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(cluster)
        try:
            client.run(_warm, lay.digest)
            ts, cs = [], []
            for _ in range(repeats):
                t0 = time.perf_counter()
                futs = [client.submit(_timed_chunk, k, g, lay, pure=False)
                        for k, g in enumerate(groups)]
                got = client.gather(futs)
                ts.append(time.perf_counter() - t0)
                cs.append(sum(c for c, _ in got) / sum(n for _, n in got))
                del futs
            times[w] = statistics.median(ts)
            cpu[w] = statistics.median(cs)
        finally:
            client.close()
            cluster.close()
    eff = times[1] / (2 * times[2])
    print(f"parallel efficiency: {points} modified-tip line runs in {spec.n_chunks} chunks "
          f"of {spec.chunk}; median of {repeats}")
    print(f"  1 worker  {times[1]:7.2f} s ({points / times[1]:6.1f} runs/s)")
    print(f"  2 workers {times[2]:7.2f} s ({points / times[2]:6.1f} runs/s)")
    print(f"  efficiency T1 / (2 T2) = {eff:.3f}  (target >= 0.85); {_load()}")
    print(f"  CPU time per run in the workers: {cpu[1] * 1e3:.1f} ms with 1, "
          f"{cpu[2] * 1e3:.1f} ms with 2 (ratio {cpu[1] / cpu[2]:.3f}: the work per run "
          "does not grow with the workers; a wall-time efficiency below it is the cores "
          "being shared with other processes)")
    return eff, points / times[1]


def overhead(tmp: Path, points: int):
    from modelgen.studies import sweep, sweep_spec
    print(f"time outside C per run (this process, {points} runs per method, after one "
          f"warm-up run each)")
    res = {}
    for ff in ("modified-tip", "inner-outer", "rigid"):
        dims = ("[dims.mu]\nrange = [0.5, 0.95]\n" if ff == "modified-tip" else
                "[dims.kp_scale]\nrange = [0.8, 1.2]\n")
        p = tmp / f"ovh-{ff}.toml"
        p.write_text(SPEC.format(design="random", chunk=4, samples=f"samples = {points + 1}",
                                 ff=ff, dims=dims))
        spec = sweep_spec.load(p)
        pts = sweep_spec.points(spec)
        lay = sweep.layout(spec)
        rows = [sweep.run_point(dict(q, chunk=0), lay) for q in pts]
        rows = [r for r in rows[1:] if r["status"] == "ok"]
        wall = statistics.median(r["wall_s"] for r in rows)
        c = statistics.median(r["c_wall_s"] for r in rows)
        frac = statistics.median(1 - r["c_wall_s"] / r["wall_s"] for r in rows)
        res[ff] = frac
        print(f"  {ff:<13} run {wall * 1e3:7.1f} ms, in C {c * 1e3:7.1f} ms, outside C "
              f"{100 * frac:5.1f} %  (target <= 10 %)")
    print(f"  {_load()}")
    return res


def montecarlo(tmp: Path, samples: int, out: Path | None, eff: float | None):
    from modelgen.studies import sweep
    p = tmp / "mc.toml"
    p.write_text(SPEC.format(design="random", chunk=50, samples=f"samples = {samples}",
                             ff="modified-tip", dims=MC_DIMS))
    out = out or tmp / "mc"
    t0 = time.perf_counter()
    o = sweep.sweep(p, out, workers=2, progress=True, plots=True)
    total = time.perf_counter() - t0
    rate = o.ran_points / o.seconds if o.seconds else float("nan")
    print(f"Monte-Carlo of the line manoeuvre: {o.points} runs ({o.counts}) on 2 workers")
    print(f"  running {o.seconds:.1f} s ({rate:.1f} runs/s, cluster start included), "
          f"the whole command {total:.1f} s (building {o.setup_s:.1f} s, plots included)")
    per_worker = rate / 2                  # each of the 2 workers, as measured
    t64 = samples / (per_worker * 64)
    print(f"  extrapolation to 64 workers: {samples} runs in about {t64:.0f} s "
          f"({per_worker * 64:.0f} runs/s): the per-worker rate measured here "
          f"({per_worker:.1f} runs/s, which already carries the 1 -> 2 worker efficiency"
          f"{f' {eff:.2f}' if eff is not None else ''}) times 64, assuming the runs stay "
          f"independent (they are) and the scheduler is not the limit (a chunk of "
          f"{o.spec.chunk} runs is one task: {o.spec.n_chunks} tasks, far below its "
          "throughput); 64 workers need at least 64 chunks, and a cluster start of "
          "seconds is not included")
    print(f"  {_load()}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--part", default="all",
                    choices=("efficiency", "overhead", "montecarlo", "all"))
    ap.add_argument("--points", type=int, default=96)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mc-samples", type=int, default=10000)
    ap.add_argument("--efficiency", type=float, default=None,
                    help="montecarlo alone: the efficiency measured before")
    ap.add_argument("--out", type=Path, default=None, help="montecarlo: keep the sweep here")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        eff = a.efficiency
        if a.part in ("efficiency", "all"):
            eff, _ = efficiency(tmp, a.points, a.repeats)
        if a.part in ("overhead", "all"):
            overhead(tmp, 20)
        if a.part in ("montecarlo", "all"):
            montecarlo(tmp, a.mc_samples, a.out, eff)


if __name__ == "__main__":
    main()
