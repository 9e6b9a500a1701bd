"""`modelgen export`: the dynamics as serialised CasADi Functions."""
from __future__ import annotations

from modelgen.commands.common import robot, robot_args

HELP = "the dynamics as serialised CasADi Functions"
DESCRIPTION = ("Write the explicit ODE xdot = f(x, u) (x = [q; qd], u = tau) to FILE and its "
               "implicit form F(xdot, x, u) = 0 to FILE with _implicit before the suffix, as "
               "CasADi Function.save files (docs/forward_dynamics.md).")


def add_arguments(p) -> None:
    robot_args(p)
    p.add_argument("--casadi", required=True, metavar="FILE",
                   help="the explicit ODE's file (e.g. arm.casadi); the implicit form goes "
                        "beside it (arm_implicit.casadi)")


def run(args) -> int:
    from modelgen.studies import export
    export.check_target(args.casadi)        # bad FILE: exit 2 before any derivation
    r = robot(args)
    print(export.describe(r, export.export(r, args.casadi)))
    return 0
