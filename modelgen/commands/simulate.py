"""`modelgen simulate`: a manoeuvre through the C runtimes.

Planar flexible robots and rigid URDF arms take different options; each option's
spelling, the robots it applies to (planar, arm or both) and its default are a row of
modelgen.api.simulate_inputs() (run inputs spelled as RUN_INPUTS spells them), and the
API refuses, from that table, an option given for the other kind of robot."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from modelgen.commands.common import EXIT_FAIL, check_out, ff_args, is_arm, robot, robot_args
from modelgen.description.inputs import (RUN_INPUTS, InputError, angle, finite, int_in, nonneg,
                                         positive)

HELP = "run a manoeuvre through the C runtimes"
DESCRIPTION = ("Planar robots: a tip manoeuvre through a feedforward method, alone and inside "
               "the PD loop around the simulated plant. Rigid URDF arms: --loop "
               "ct|fed|rfed|all.")

PLANAR, ARM, BOTH = "planar", "arm", "both"    # the scopes of api.simulate_inputs()


def add_arguments(p) -> None:
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF, METHODS
    from modelgen.studies.manoeuvres import MANOEUVRES
    from modelgen.api import simulate_inputs
    robot_args(p)
    # the option, the robots it applies to and the default of each input: the API's table
    table = {k: (opt, scope, d) for k, opt, scope, d in simulate_inputs()}
    scopes: dict = {}           # dest -> (option, PLANAR|ARM|BOTH, default)

    def add(dest, **kw):
        opt, _, default = scopes[dest] = table[dest]
        p.add_argument(opt, dest=dest, default=default, **kw)

    ff_help = "; ".join(f"{k}: {v.summary}" for k, v in METHODS.items())
    from modelgen.studies.control import TRAJECTORIES
    add("manoeuvre", metavar="NAME|CSV",
        help=f"planar robots: {', '.join(MANOEUVRES)}, or a CSV file of tip samples "
             "(columns t then the output coordinates); rigid URDF arms: the joint "
             f"trajectory {', '.join(TRAJECTORIES)} (default {TRAJECTORIES[0]})")
    add("ff", choices=tuple(METHODS),
        help=f"feedforward method (default {DEFAULT_FF}). {ff_help}")
    add("model", choices=("full", "modal"),
        help="full model, or modes frozen at --theta-star")
    for a in ff_args(p):
        assert (a.option_strings[0], a.default) == table[a.dest][::2], a.dest
        scopes[a.dest] = table[a.dest]
    add("theta_star", type=angle, nargs="+", metavar="THETA",
        help="--model modal: joint angles [rad] the modes are frozen at "
             "(default: the manoeuvre's end)")
    add("theta0", type=angle, nargs="+", metavar="THETA",
        help="start joint angles [rad], or the guess that picks the IK branch "
             "(default: the manoeuvre's branch)")
    ri = RUN_INPUTS
    add("Ts", type=positive, metavar="SEC",
        help=f"controller period [s], {ri['Ts'].range_text()}, at most a tenth of the "
             "manoeuvre (default 1e-3; 2e-3 for the rigid-arm loops)")
    add("kp", type=nonneg, nargs="+", metavar="K",
        help="PD position gains, one per joint [N m/rad] (default: the thesis')")
    add("kd", type=nonneg, nargs="+", metavar="K",
        help="PD velocity gains, one per joint [N m s/rad]")
    add("loop", choices=("ct", "fed", "rfed", "all"),
        help="rigid URDF arms: computed torque, feedforward, reduced feedforward")
    # the former spelling of --manoeuvre for URDF arms: refused with the new name
    p.add_argument("--trajectory", default=None, help=argparse.SUPPRESS)
    add("mass_scale", type=finite, nargs="+", metavar="S",
        help=f"{ri['mass_scale'].meaning}, {ri['mass_scale'].range_text()}")
    add("nsub", type=int_in(1, 1000), metavar="N",
        help="rigid URDF arms: plant RK4 sub-steps per period (default 4)")
    add("plant", metavar="FILE",
        help="plant/model mismatch: simulate the plant from this description "
             "(same joints and output; other modes allowed) while the "
             "feedforward uses ROBOT (docs/mismatch.md)")
    for name, metavar in (("plant_payload", "KG"), ("plant_ei_scale", "S"),
                          ("plant_armature_scale", "S")):
        q = ri[name]
        add(name, type=finite, metavar=metavar,
            help=f"{q.meaning}{' [' + q.unit + ']' if q.unit else ''}, {q.range_text()}")
    for name, metavar in (("tau_max", "NM"), ("quantum", "RAD"), ("noise", "RAD")):
        add(name, type=nonneg, metavar=metavar, help=ri[name].option_help())
    add("seed", type=int_in(0, 2 ** 64 - 1), metavar="N",
        help="--noise: seed of its deterministic sequence, 0 ... 2^64-1 "
             "(default 0)")
    p.add_argument("--out", metavar="DIR", help="write CSV time series and PNG plots here")
    p.add_argument("--animate", action="store_true",
                   help="planar robots, with --out: also write animation.gif (and "
                        "animation.mp4 when ffmpeg is on PATH) of the plant's deformed arm, "
                        "deflections exaggerated by the factor stated in each frame, at 25 "
                        "frames/s in slow motion x 2")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(option_scopes=scopes)


def _inputs(args) -> dict:
    """The command's options as the keywords of modelgen.api.simulate_inputs() (the
    option dests are those keywords)."""
    return {dest: getattr(args, dest) for dest in args.option_scopes}


def run(args) -> int:
    """A layer over the Python API: modelgen.api checks every input (the same messages
    as exceptions) and the studies run it."""
    from modelgen import api
    if args.trajectory is not None:
        raise InputError(f"--trajectory {args.trajectory}: renamed --manoeuvre (one "
                         "spelling for the desired motion of every robot)")
    r = robot(args)
    if args.animate and is_arm(r):
        raise InputError(f"--animate: draws the deforming planar arm; the rigid URDF arm "
                         f"{r.name} has no elastic shape to animate")
    if args.animate and args.out is None:
        raise InputError("--animate: needs --out DIR (the folder for animation.gif)")
    if is_arm(r):
        return _simulate_arm(args, r, api.arm_simulation(r, **_inputs(args)))
    return _simulate_planar(args, r, api.planar_simulation(r, **_inputs(args)))


def _simulate_planar(args, r, st) -> int:
    from modelgen.studies.output import staged
    from modelgen.studies.simulate import as_json, table, write
    from modelgen.studies.simulate import run as run_simulation
    out = None
    if args.out is not None:
        out = check_out(args.out)
    try:
        res = run_simulation(r, args.manoeuvre, st)
    except RuntimeError as e:        # a C runtime status
        print(f"modelgen: {e}", file=sys.stderr)
        return EXIT_FAIL
    print(json.dumps(as_json(res), indent=2) if args.json else table(res))
    if out:
        with staged(out) as tmp:
            files = write(res, tmp)
            if args.animate:
                from modelgen.studies import animate
                files += animate.simulation(res, tmp)
        if not args.json:
            print(f"wrote {', '.join(f.name for f in files)} to {args.out}")
    return 0


def _simulate_arm(args, r, a: dict) -> int:
    from modelgen.studies import control
    from modelgen.studies.output import staged
    out = None
    if args.out is not None:
        out = check_out(args.out)
    loops = a.pop("loops")
    try:
        res = control.compare(r, loops, **a)
    except control.ControlError as e:
        print(f"modelgen: {e}", file=sys.stderr)
        return EXIT_FAIL
    print(json.dumps(control.as_json(res), indent=2) if args.json else control.table(res))
    if out:
        with staged(out) as tmp:
            files = control.write(res, tmp)
        if not args.json:
            print(f"wrote {', '.join(Path(f).name for f in files)} to {args.out}")
    return 0
