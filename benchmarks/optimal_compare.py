"""The causal inverses against the optimal noncausal feedforward, side by side.

For each manoeuvre (line, slew, circle on thesis-3dof; single-link-slew on single-link)
and method (rigid, modified-tip, inner-outer, optimal without and with pre-actuation),
through `modelgen.studies.simulate.run` (the same path as `modelgen simulate`): the
feedforward-alone and closed-loop tip errors (L2, L_inf, final; the largest over the
output coordinates, in the output's unit), the peak feedforward torque, and the time the
feedforward took (the C simulation for the causal ones, the IPOPT solve for optimal;
"build" is the NLP construction). Ratio: modified-tip ff-alone L_inf / method's.

    python3 benchmarks/optimal_compare.py [--manoeuvres line slew circle single-link-slew]
                                          [--preview 0.5]

One run per cell (the solve is seconds to minutes; a median of repeats is not worth it).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from modelgen.description.spec import load
from modelgen.studies.simulate import Settings, run

ROBOT = {"line": "thesis-3dof", "slew": "thesis-3dof", "circle": "thesis-3dof",
         "single-link-slew": "single-link"}


def cells(preview: float):
    yield "rigid", {}
    yield "modified-tip", {}
    yield "inner-outer", {}
    yield "optimal", {}
    yield "optimal", {"preview": preview}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manoeuvres", nargs="+", default=list(ROBOT), choices=list(ROBOT))
    ap.add_argument("--preview", type=float, default=0.5, help="pre-actuation [s]")
    a = ap.parse_args(argv)
    hdr = (f"{'manoeuvre':<17}{'method':<22}{'ff L2':>10}{'ff Linf':>10}{'ff final':>10}"
           f"{'cl L2':>10}{'cl Linf':>10}{'cl final':>10}{'|tau|max':>9}{'time s':>8}"
           f"{'build s':>8}{'mtip/x':>8}  IPOPT")
    print(hdr)
    print("-" * len(hdr))
    for man in a.manoeuvres:
        robot = load(ROBOT[man])
        ref = None
        for ff, params in cells(a.preview):
            name = ff + (f" (preview {params['preview']:g} s)" if params else "")
            t0 = time.perf_counter()
            try:
                res = run(robot, man, Settings(ff=ff, params=params))
            except Exception as e:           # report and go on: the table is the point
                print(f"{man:<17}{name:<22}failed: {e}")
                continue
            total = time.perf_counter() - t0
            f, c = res.ff_metrics, res.cl_metrics
            big = lambda m, k: float(np.max(np.abs(m[k])))
            opt = res.extra.get("optimal")
            solve = opt["solve_s"] if opt else res.wall_s
            build = opt["build_s"] if opt else float("nan")
            if ff == "modified-tip":
                ref = big(f, "Linf")
            ratio = ref / big(f, "Linf") if ref else float("nan")
            win = ("1 NLP" if opt and opt["windows"] == 1 else
                   f"{opt['windows']} windows of {opt['window_s']:g} s, overlap "
                   f"{opt['overlap_s']:g} s, seam {opt['seam_dtau']:.1e} N m" if opt else "")
            ip = (f"{opt['status']}, {opt['iterations']} it, tol {opt['ipopt_tol']:g}, "
                  f"{opt['variables']} vars/NLP, {win}, total {total:.0f} s") if opt else ""
            print(f"{man:<17}{name:<22}{big(f, 'L2'):>10.2e}{big(f, 'Linf'):>10.2e}"
                  f"{big(f, 'final'):>10.2e}{big(c, 'L2'):>10.2e}{big(c, 'Linf'):>10.2e}"
                  f"{big(c, 'final'):>10.2e}{float(np.max(f['tau_peak'])):>9.2f}"
                  f"{solve:>8.2f}{build:>8.1f}{ratio:>8.1f}  {ip}", flush=True)
    print("errors: the largest over the output coordinates [m or rad; L2 in unit s^1/2]; "
          "optimal over the extended window (preview included); time: C simulation "
          "(causal) or IPOPT solve (optimal)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
