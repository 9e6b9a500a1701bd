"""`modelgen derive`: the review document of the derivation (Markdown or LaTeX)."""
from __future__ import annotations

import sys

from modelgen.commands.common import check_out, is_arm, robot, robot_args

HELP = "review document of the derivation"
DESCRIPTION = None


def add_arguments(p) -> None:
    robot_args(p)
    p.add_argument("--format", choices=("md", "tex"), default="md",
                   help="Markdown (default) or LaTeX")
    p.add_argument("--out", metavar="FILE", help="write to a file instead of stdout")


def run(args) -> int:
    from modelgen.studies import report_spatial
    from modelgen.studies.output import write_text
    from modelgen.studies.report import render
    out = check_out(args.out, "file") if args.out is not None else None
    r = robot(args)
    text = report_spatial.render(r, args.format) if is_arm(r) else render(r, args.format)
    if out:
        write_text(out, text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0
