"""`modelgen modes`: natural frequencies of the elastic modes at a configuration."""
from __future__ import annotations

import json

from modelgen.commands.common import robot, robot_args
from modelgen.description.inputs import InputError, angle, vector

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
    from modelgen.planar.modes import natural_frequencies
    r = robot(args, urdf_ok=False)
    config = vector(args.config, r.n_joints, "--config", "joint angles [rad]")
    joints = args.joints or r.joints
    if r.n_elastic == 0:
        raise InputError(f"{r.name} has no elastic coordinates (rigid arms only"
                         f"{', or --rigid' if args.rigid else ''}): there are no natural "
                         "frequencies of the elastic modes to report")
    w = natural_frequencies(r, config, joints)
    if args.json:
        print(json.dumps({"robot": r.name, "joints": joints,
                          "config": list(config) if config is not None else [0.0] * r.n_joints,
                          "omega_rad_s": [float(v) for v in w]}, indent=2))
    else:
        print(f"{r.name}: natural frequencies, joints {joints}, "
              f"theta = {list(config) if config is not None else [0.0] * r.n_joints} rad")
        print(f"  {'mode':>4} {'rad/s':>14} {'Hz':>12}")
        for i, v in enumerate(w, 1):
            print(f"  {i:>4} {v:>14.6f} {v / 6.283185307179586:>12.6f}")
    return 0
