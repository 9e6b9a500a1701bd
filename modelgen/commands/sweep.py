"""`modelgen sweep`: a design of simulate runs on Dask, one Parquet row per run."""
from __future__ import annotations

import sys

from modelgen.commands.common import EXIT_FAIL
from modelgen.description.inputs import int_in

HELP = "a design of simulate runs on Dask, to Parquet"
DESCRIPTION = ("Grid, random or Latin-hypercube designs over simulate inputs (docs/sweeps.md), "
               "run on an embedded Dask cluster or an existing one; one Parquet row per run, "
               "summary plots beside the data. Started again with the same spec and DIR, a "
               "sweep runs only the missing chunks.")


def add_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC.toml", help="the sweep specification")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder for data/ (Parquet chunks), plots/, spec.toml, sweep.json")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:port) instead of the "
                        "embedded local cluster")
    p.add_argument("--workers", type=int_in(0, 1024), default=None, metavar="N",
                   help="worker processes of the embedded cluster (default: the number of "
                        "cores, at most 8; 0: run in this process without Dask)")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def run(args) -> int:
    from modelgen.studies import sweep
    try:
        o = sweep.sweep(args.spec, args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.quiet)
    except RuntimeError as e:        # a task that failed on the cluster, a lost scheduler
        from modelgen.native.build import BuildError
        if isinstance(e, BuildError):
            raise
        print(f"modelgen: sweep stopped: {e} (the chunks written so far stay; run the "
              "same command again to finish)", file=sys.stderr)
        return EXIT_FAIL
    print(sweep.summary(o))
    return 0
