"""`modelgen stream`: the feedforward as a filter, tip samples on stdin, torques and joint
references on stdout."""
from __future__ import annotations

from modelgen.commands.common import ff_args, ff_given, robot, robot_args
from modelgen.description.inputs import (InputError, angle, check_period, finite, positive,
                                         vector)

HELP = ("feedforward as a filter: tip samples on stdin, torques and joint references on "
        "stdout")
DESCRIPTION = ("Reads one sample per stdin line: p_d, pd_d, pdd_d (n_out numbers each, spaces "
               "or commas, '#' comments). Writes per line: tau_ff[N] theta_d[N] thetad_d[N] "
               "p_ff[n_out]. A bad line is reported on stderr by number and skipped; exit 1 "
               "if any was. The modified-tip and inner-outer inverses integrate pd and pdd "
               "from the start configuration and do not read p (it must still be given); "
               "the rigid inverse solves its IK from p.")


def add_arguments(p) -> None:
    from modelgen.native.feedforward import METHODS
    robot_args(p)
    p.add_argument("--ff", choices=tuple(METHODS), default=None,
                   help="feedforward method (default modified-tip)")
    ff_args(p)
    p.add_argument("--Ts", type=positive, default=1e-3, metavar="SEC",
                   help="sample period [s], in [1e-07, 1] (default 1e-3)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--theta0", type=angle, nargs="+", metavar="THETA",
                   help="start joint angles [rad]")
    g.add_argument("--start", type=finite, nargs="+", metavar="P",
                   help="start tip output (solved by the IK; under [gravity] the angles "
                        "whose sagging arm puts the tip there)")
    p.add_argument("--branch", type=float, choices=(-1.0, 1.0), default=None,
                   help="elbow branch for --start: 1 or -1 (default -1)")


def run(args) -> int:
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF, resolve
    from modelgen.studies.stream import run_stream
    r = robot(args, urdf_ok=False)
    # the stream is the feedforward alone, which ignores joint friction and [actuator]
    # (docs/runtime.md, "Friction, drive lag and delay"): nothing to refuse
    N = r.n_joints
    args.theta0 = vector(args.theta0, N, "--theta0", "joint angles [rad]")
    args.start = vector(args.start, r.n_out, "--start", f"{r.output} coordinates")
    if args.branch is not None and args.theta0 is not None:
        raise InputError("--branch: picks the IK branch for --start; --theta0 gives the "
                         "start joint angles themselves")
    args.branch = -1.0 if args.branch is None else args.branch
    check_period(args.Ts)
    args.ff = args.ff or DEFAULT_FF
    args.values = resolve(args.ff, ff_given(args))
    return run_stream(r, args)
