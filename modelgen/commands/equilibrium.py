"""`modelgen equilibrium`: the static elastic equilibrium under gravity at a joint
configuration (docs/theory.md section 1.9)."""
from __future__ import annotations

import json

from modelgen.commands.common import robot, robot_args
from modelgen.description.inputs import vector

HELP = "static elastic equilibrium under gravity at a configuration"
DESCRIPTION = ("The elastic deflection q_e with K q_e + g_e(theta, q_e) = 0 at the joint "
               "angles --config (Newton's method on the potential energy, bounded), the "
               "joint torques that hold it, the end-effector output and each flexible "
               "arm's transverse tip deflection in metres. An arm that has no stable "
               "equilibrium there (it buckles under its own weight) is an error (exit 2).")


def add_arguments(p) -> None:
    from modelgen.description.inputs import angle
    robot_args(p)
    p.add_argument("--config", type=angle, nargs="+", metavar="THETA",
                   help="joint angles [rad], one per joint (default: all 0)")
    p.add_argument("--json", action="store_true",
                   help="machine-readable output: q, tau, output, tip_deflection")


def run(args) -> int:
    import numpy as np

    from modelgen.planar.equilibrium import equilibrium
    r = robot(args, urdf_ok=False)
    config = vector(args.config, r.n_joints, "--config", "joint angles [rad]")
    theta = np.zeros(r.n_joints) if config is None else np.asarray(config, float)
    e = equilibrium(r, theta)
    if args.json:
        print(json.dumps({"robot": r.name, "config": theta.tolist(), **e.as_dict()},
                         indent=2))
        return 0
    N = r.n_joints
    where = (f"under gravity (g = {r.gravity.g:g} m/s^2 along {list(r.gravity.direction)})"
             if r.gravity else "without gravity (no [gravity] table: q_e = 0, tau = 0)")
    print(f"{r.name}: static equilibrium {where}, theta = {theta.tolist()} rad")
    print(f"  converged in {e.iterations} Newton steps, residual {e.residual:.2g} "
          "(relative to the undeformed arm's gravity load)")
    print("  q_e      " + " ".join(f"{v: .6e}" for v in e.q[N:]))
    print("  tau      " + " ".join(f"{v: .6f}" for v in e.tau) + "  N m")
    print("  output   " + " ".join(f"{v: .6f}" for v in e.output))
    print("  tip deflection of each flexible arm (transverse, in its own frame): "
          + ", ".join(f"{v * 1e3:.4f} mm" for v in e.tip_deflection))
    return 0
