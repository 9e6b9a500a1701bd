"""`modelgen check`: compile the generated C and validate it against independent
references."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from modelgen.commands.common import EXIT_FAIL, is_arm, is_flexible, robot, robot_args
from modelgen.description.inputs import InputError, int_in

HELP = "compile the generated C and validate it"
DESCRIPTION = ("Compile the generated C and compare it with independent references; exit 1 "
               "on any mismatch.")


def add_arguments(p) -> None:
    robot_args(p)
    p.add_argument("--dir", metavar="DIR",
                   help="an already generated folder (default: generate afresh)")
    p.add_argument("--samples", type=int_in(1, 100000), default=20, metavar="N",
                   help="random states per check (default 20)")
    p.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0,
                   help="random seed, 0 to 2^32 - 1 (default 0)")
    p.add_argument("--real", choices=("double", "float"), default="double",
                   help="check the single-precision build against double references "
                        "(float; tolerances from u = 2^-24, docs/embedded.md) or the double "
                        "build (default)")
    p.add_argument("--json", action="store_true",
                   help="machine-readable results (every check with its status: passed, "
                        "failed or skipped) after the lines")


def run(args) -> int:
    from modelgen.checks import harness
    from modelgen.checks import spatial as spatial_checks
    from modelgen.checks import folder as folder_checks
    r = robot(args, flexible_ok=True)
    if is_flexible(r) and args.real != "double":
        raise InputError(f"--real {args.real}: float builds of arms with flexible links are not "
                         "available yet (docs/flexible_urdf.md)")
    changed = []
    if args.dir is not None:
        _check_generated_dir(Path(args.dir), r)
        missing, changed = folder_checks.verify(Path(args.dir))
        if missing:
            raise InputError(f"--dir {args.dir}: {', '.join(missing)} "
                             f"{'is' if len(missing) == 1 else 'are'} missing (listed in its "
                             f"manifest {folder_checks.MANIFEST}); generate the folder again")
        hdr = Path(args.dir) / f"{r.cname}_casadi.h"
        real = "float" if "--real float" in hdr.read_text(errors="replace") else "double"
        if real != args.real:
            raise InputError(f"--dir {args.dir}: generated with --real {real}; check it "
                             f"with --real {real}")

    out = sys.stderr if args.json else sys.stdout

    def show(res):
        # worst and tolerance of the same comparison (the largest error/tolerance ratio):
        # "ok" always means worst <= the tolerance printed next to it; "skip" never passes
        print(res.line(), flush=True, file=out)
        shown = res.mismatches[:harness.MAX_KEPT]
        for m in shown:
            print(m, file=out)
        if res.n_failed > len(shown):
            print(f"  ... and {res.n_failed - len(shown)} more mismatches", file=out)

    where = Path(args.dir) if args.dir else None
    if changed:
        print(f"note: {', '.join(changed)} differ{'s' if len(changed) == 1 else ''} from what "
              "modelgen wrote (SHA-256 in the manifest): checked as they are", file=out)
    if args.real == "float":
        from modelgen.checks import precision
        results = precision.run_float(r, where, n_samples=args.samples, seed=args.seed,
                                      on_result=show)
    elif is_flexible(r):
        from modelgen.checks import flexspatial
        results = flexspatial.check(r, where, n_samples=args.samples, seed=args.seed,
                                    on_result=show)
    elif is_arm(r):
        results = spatial_checks.check(r, where, n_samples=args.samples, seed=args.seed)
        for res in results:
            show(res)
    else:                           # each check printed as it finishes
        results = harness.run(r, where, n_samples=args.samples, seed=args.seed,
                              on_result=show)
    if where is not None:
        results.append(folder_checks.build(where))
        show(results[-1])
    bad = sum(not res.ok for res in results)
    for note in getattr(r, "notes", ()):
        print(f"note: {note}", file=out)
    print(harness.summary(r.name, results), file=out)
    if args.json:
        print(json.dumps(harness.as_json(r.name, results), indent=2))
    return EXIT_FAIL if bad else 0


def _check_generated_dir(d: Path, r) -> None:
    """--dir must hold the generated folder of this very description: its sources by the
    model's C prefix and the dimensions in its header (checked before compiling)."""
    hint = f"(generate it with `modelgen generate ... --out {d}`)"
    if not d.is_dir():
        raise InputError(f"--dir {d}: not a folder {hint}")
    m = r.cname
    for f in (f"{m}_casadi.c", f"{m}_model.c", f"{m}_model.h"):
        if not (d / f).is_file():
            others = sorted(p.name[:-len("_model.h")] for p in d.glob("*_model.h")
                            if p.name not in ("mg_model.h", "mg_rigid_model.h"))
            raise InputError(f"--dir {d}: no {f}; the folder holds "
                             f"{'the model ' + ', '.join(others) if others else 'no model'}, "
                             f"not {r.name} {hint}")
    text = (d / f"{m}_model.h").read_text(errors="replace")
    want = {"N_Q": r.n, "N": r.n} if is_arm(r) else {
        "N_JOINTS": r.n_joints, "N_Q": r.n_q, "N_OUT": r.n_out}
    for key, n in want.items():
        found = re.search(rf"#define {m.upper()}_{key} (\d+)", text)
        if found and int(found.group(1)) != n:
            raise InputError(f"--dir {d}: generated with {key.lower()} = {found.group(1)}, "
                             f"but {r.name} as described has {n} (another --modes or "
                             f"description?) {hint}")
