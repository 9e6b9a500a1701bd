"""`modelgen equilibrium`: the static elastic equilibrium under gravity at a joint
configuration (docs/theory.md section 1.9)."""
from __future__ import annotations

import json

from modelgen.commands.common import num, plus_zero, robot, robot_args
from modelgen.description.inputs import vector

# docs/theory.md section 8.1: beyond a tip deflection of about 10 % of the link the
# moderate-deflection model is off the nonlinear beam by more than 10 %
VALIDITY = 0.10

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
                   help="machine-readable output: q, tau, output, tip_deflection, "
                   "outside_validity")


def run(args) -> int:
    import numpy as np

    from modelgen.planar.equilibrium import equilibrium
    r = robot(args, urdf_ok=False)
    config = vector(args.config, r.n_joints, "--config", "joint angles [rad]")
    theta = np.zeros(r.n_joints) if config is None else np.asarray(config, float)
    e = equilibrium(r, theta)
    from modelgen.planar.bodies import body_integrals
    lengths = [b.arm.length for b, bi in zip(r.bodies, body_integrals(r)) if bi.n_modes]
    ratio = [abs(float(w)) / L for w, L in zip(e.tip_deflection, lengths)]
    outside = any(x > VALIDITY for x in ratio)
    if outside:
        import sys
        worst = max(range(len(ratio)), key=ratio.__getitem__)
        print(f"modelgen: warning: {r.name}: the tip deflection of flexible arm {worst + 1} "
              f"is {ratio[worst]:.0%} of its length ({e.tip_deflection[worst] * 1e3:.4g} mm on "
              f"{lengths[worst]:g} m), beyond the {VALIDITY:.0%} that docs/theory.md section "
              "8.1 gives as the moderate-deflection model's validity range (the error grows "
              "about as the square of w/L): the result is outside it", file=sys.stderr)
    if args.json:
        print(json.dumps(plus_zero({"robot": r.name, "config": theta.tolist(),
                                     **e.as_dict(), "outside_validity": outside}),
                         indent=2))
        return 0
    N = r.n_joints
    where = (f"under gravity (g = {r.gravity.g:g} m/s^2 along {list(r.gravity.direction)})"
             if r.gravity else "without gravity (no [gravity] table: q_e = 0, tau = 0)")
    print(f"{r.name}: static equilibrium {where}, theta = {theta.tolist()} rad")
    print(f"  converged in {e.iterations} Newton steps, residual {e.residual:.2g} "
          "(relative to the undeformed arm's gravity load)")
    if r.n_q > N:                   # a rigid model has no elastic coordinates
        print("  q_e      " + " ".join(num(v, " .6e") for v in e.q[N:]))
    print("  tau      " + " ".join(num(v, " .6f") for v in e.tau) + "  N m")
    print("  output   " + " ".join(num(v, " .6f") for v in e.output))
    if len(e.tip_deflection):
        print("  tip deflection of each flexible arm (transverse, in its own frame): "
              + ", ".join(f"{v * 1e3:.4f} mm" for v in e.tip_deflection))
    return 0
