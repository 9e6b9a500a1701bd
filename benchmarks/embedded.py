"""Embedded targets: the whole line manoeuvre of thesis-3dof (2500 samples at 1 kHz) with
the modified tip and the SDRE inner-outer inverse, cross-compiled and run under QEMU
(Cortex-M4F float on MPS2 AN386, Cortex-M7 double on MPS2 AN500, aarch64 Linux float and
double under qemu-user) and natively in float, against the x86-64 double run.

Prints per run: the largest deviation of tau_ff from x86-64 double (absolute and relative
to max|tau_ff|), the closed-loop L2 tip errors of both and their relative difference,
instructions per feedforward step (median, p99, max; QEMU plugin counting executed guest
instructions between the program's per-step marks), the generated self-test's result on
the target, and the program's text/data/bss. One run each, no repetition (the counts are
deterministic).

    python3 benchmarks/embedded.py [--samples K] [--json out.json] [--only NAME ...]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from modelgen.description.spec import load
from modelgen.embedded import harness as H

RUNS = (("modified-tip", "cortex-m4f"), ("inner-outer", "cortex-m7"),
        ("inner-outer", "cortex-m4f"), ("modified-tip", "cortex-m7"),
        ("modified-tip", "aarch64-float"), ("inner-outer", "aarch64-double"),
        ("modified-tip", "x86-64-float"), ("inner-outer", "x86-64-float"))
TARGETS = {"modified-tip": ("cortex-m4f", 60_000), "inner-outer": ("cortex-m7", 300_000)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=None, help="first K samples only")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    ap.add_argument("--only", nargs="+", help="runs as METHOD@TARGET")
    a = ap.parse_args(argv)
    robot = load("thesis-3dof")
    results, refs = [], {}
    for ff, tname in RUNS:
        if a.only and f"{ff}@{tname}" not in a.only:
            continue
        t = H.TARGETS[tname]
        if t.missing():
            print(f"{ff:>13} @ {tname:<15} skipped: {', '.join(t.missing())} not installed")
            continue
        case = H.line_case(robot, ff, n=a.samples)
        if ff not in refs:
            refs[ff] = H.reference(case)
        t0 = time.perf_counter()
        try:
            run = H.run(case, t, H.workdir(f"bench-{ff}-{tname}"))
        except H.Refused as e:      # the SDRE inverse in float (docs/embedded.md)
            print(f"{ff:>13} @ {tname:<15} ({t.real}) refused at init: {e}")
            continue
        except RuntimeError as e:
            msg = [ln for ln in str(e).splitlines() if ln.startswith("ERROR")]
            print(f"{ff:>13} @ {tname:<15} ({t.real}) FAILED on the target: "
                  f"{msg[0] if msg else str(e).splitlines()[0]}")
            continue
        wall = time.perf_counter() - t0
        st = H.selftest(robot, t, H.workdir(f"bench-selftest-{tname}")).strip().splitlines()[-1]
        c = H.compare(case, refs[ff], run) | {"method": ff, "samples": int(case.p.shape[0]),
                                              "selftest": st, "wall_s": wall}
        results.append(c)
        ins = (f"insns/step median {c['insns_median']:.0f} p99 {c['insns_p99']:.0f} "
               f"max {c['insns_max']}" if "insns_median" in c else "insns/step n/a (native)")
        print(f"{ff:>13} @ {tname:<15} ({run.real}) tau_ff max dev {c['tau_ff_max_abs']:.2e} N m "
              f"({c['tau_ff_max_rel']:.1e} of max|tau_ff|); {ins}")
        if "L2_double" in c:
            fmt = lambda v: "[" + ", ".join(f"{x:.5e}" for x in v) + "]"  # noqa: E731
            print(f"{'':>31} L2 tip (x, y, phi) double {fmt(c['L2_double'])}, target "
                  f"{fmt(c['L2_target'])}, rel. diff max {max(c['L2_rel_diff']):.1e}")
        print(f"{'':>31} self-test: {st}; text {c.get('text')} data {c.get('data')} "
              f"bss {c.get('bss')} B; {wall:.1f} s wall")
        sys.stdout.flush()
    for ff, (tname, lim) in TARGETS.items():
        for c in results:
            if c["method"] == ff and c["target"] == tname and "insns_max" in c:
                print(f"target {ff} on {tname}: max {c['insns_max']} instructions/step "
                      f"(median {c['insns_median']:.0f}) vs <= {lim}: "
                      f"{'met' if c['insns_max'] <= lim else 'NOT met'}")
    for c in results:
        if c["real"] == "float" and "L2_rel_diff" in c:
            print(f"float L2 within 1 % of double, {c['method']} @ {c['target']}: "
                  f"{'yes' if max(c['L2_rel_diff']) <= 0.01 else 'NO'} "
                  f"(max rel. diff {max(c['L2_rel_diff']):.1e})")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
