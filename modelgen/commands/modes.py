"""`modelgen modes`: natural frequencies of the elastic modes at a configuration."""
from __future__ import annotations

import json

from modelgen.commands.common import robot, robot_args
from modelgen.description.inputs import angle

HELP = "natural frequencies at a configuration"
DESCRIPTION = None


def add_arguments(p) -> None:
    robot_args(p)
    p.add_argument("--config", type=angle, nargs="+", metavar="THETA",
                   help="joint angles [rad], one per joint (default: all 0)")
    p.add_argument("--joints", choices=("free", "locked"),
                   help="joint condition (default: the description's [analysis] joints)")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def run(args) -> int:
    from modelgen import api
    r = robot(args, urdf_ok=False)
    res = api.modes(r, args.config, args.joints)     # the checks and the analysis
    if args.json:
        print(json.dumps(res.as_json(), indent=2))
    else:
        print(f"{r.name}: natural frequencies, joints {res.joints}, theta = {res.config} rad")
        print(f"  {'mode':>4} {'rad/s':>14} {'Hz':>12}")
        for i, v in enumerate(res.omega, 1):
            print(f"  {i:>4} {v:>14.6f} {v / 6.283185307179586:>12.6f}")
    return 0
