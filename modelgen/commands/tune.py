"""`modelgen tune`: feedforward parameters minimising the closed-loop tip error (Optuna TPE
on Dask)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from modelgen.commands.common import EXIT_FAIL, robot
from modelgen.description.inputs import int_in, nonneg, vector

HELP = "feedforward parameters minimising the closed-loop tip error (Optuna TPE on Dask)"
DESCRIPTION = ("Chooses the feedforward's parameters to minimise the closed-loop L2 tip error "
               "sqrt(int |p_tip - p_d|^2 dt) [m s^1/2], subject to stable zero dynamics along "
               "the path (modified-tip); reports them against the thesis' defaults. "
               "docs/sweeps.md.")


def add_arguments(p) -> None:
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF, METHODS
    from modelgen.studies.manoeuvres import MANOEUVRES
    p.add_argument("robot", metavar="ROBOT",
                   help="a bundled planar robot (modelgen list) or a TOML description")
    p.add_argument("--manoeuvre", required=True, metavar="NAME|CSV",
                   help=f"{', '.join(MANOEUVRES)}, or a CSV file of tip samples")
    p.add_argument("--ff", choices=tuple(METHODS), default=DEFAULT_FF,
                   help=f"feedforward method (default {DEFAULT_FF})")
    from modelgen.studies.tune import DEFAULT_TUNED
    p.add_argument("--params", nargs="+", action="extend", metavar="NAME",
                   help="parameters to tune (default: " + "; ".join(
                       f"{k} {' '.join(v)}" for k, v in DEFAULT_TUNED.items()) + ")")
    p.add_argument("--bounds", nargs="+", action="extend", metavar="NAME=LO:HI",
                   help="search range of a tuned parameter (defaults in docs/sweeps.md)")
    p.add_argument("--trials", type=int_in(1, 100000), default=40, metavar="N",
                   help="trials in all, the thesis defaults first (default 40)")
    p.add_argument("--batch", type=int_in(1, 4096), default=None, metavar="B",
                   help="trials asked and evaluated together (default 2 x workers)")
    p.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0,
                   help="the sampler's seed (default 0)")
    p.add_argument("--kp", type=nonneg, nargs="+", metavar="K",
                   help="PD position gains, one per joint (default: the thesis')")
    p.add_argument("--kd", type=nonneg, nargs="+", metavar="K",
                   help="PD velocity gains, one per joint")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler")
    p.add_argument("--workers", type=int_in(0, 1024), default=None, metavar="N",
                   help="worker processes of the embedded cluster (default: cores, at "
                        "most 8; 0: in this process)")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def run(args) -> int:
    import os

    from modelgen.studies import sweep, tune
    sweep.check_workers(args.scheduler, args.workers)
    r = robot(args, urdf_ok=False)
    N = r.n_joints
    fixed = {k: v for k, v in (("kp", vector(args.kp, N, "--kp", "position gains")),
                               ("kd", vector(args.kd, N, "--kd", "velocity gains")))
             if v is not None}
    path = str(Path(args.robot).resolve()) if os.path.isfile(args.robot) else args.robot
    man = str(Path(args.manoeuvre).resolve()) if os.path.isfile(args.manoeuvre) else args.manoeuvre
    pb = tune.problem(args.robot, path, r, man, args.ff, args.params, args.bounds, fixed)
    workers = args.workers if args.workers is not None else max(1, min(os.cpu_count() or 1, 8))
    batch = args.batch or max(2, 2 * workers)
    try:
        o = tune.tune(pb, trials=args.trials, batch=batch, seed=args.seed,
                      scheduler=args.scheduler, workers=workers)
    except RuntimeError as e:
        from modelgen.native.build import BuildError
        if isinstance(e, BuildError):
            raise
        print(f"modelgen: tune: {e}", file=sys.stderr)
        return EXIT_FAIL
    print(json.dumps(tune.as_json(o), indent=2) if args.json else tune.report(o))
    return 0
