"""`modelgen simulate`: a manoeuvre through the C runtimes.

Planar flexible robots and rigid URDF arms take different options; each option is
declared once with the robots it applies to (PLANAR, ARM or BOTH) and the command
refuses, from that declaration, an option given for the other kind of robot."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from modelgen.commands.common import (EXIT_FAIL, check_out, ff_args, ff_given, is_arm,
                                      robot, robot_args)
from modelgen.description.inputs import (InputError, angle, finite, int_in, nonneg,
                                         positive, vector)

HELP = "run a manoeuvre through the C runtimes"
DESCRIPTION = ("Planar robots: a tip manoeuvre through a feedforward method, alone and inside "
               "the PD loop around the simulated plant. Rigid URDF arms: --loop "
               "ct|fed|rfed|all.")

PLANAR, ARM, BOTH = "planar", "arm", "both"


def add_arguments(p) -> None:
    from modelgen.native.feedforward import METHODS
    from modelgen.studies.manoeuvres import MANOEUVRES
    robot_args(p)
    scopes: dict = {}           # dest -> (option, PLANAR|ARM|BOTH, default)

    def add(scope, *flags, **kw):
        a = p.add_argument(*flags, **kw)
        scopes[a.dest] = (flags[0], scope, a.default)

    ff_help = "; ".join(f"{k}: {v.summary}" for k, v in METHODS.items())
    add(PLANAR, "--manoeuvre", metavar="NAME|CSV",
        help=f"{', '.join(MANOEUVRES)}, or a CSV file of tip samples "
             "(columns t then the output coordinates)")
    add(PLANAR, "--ff", choices=tuple(METHODS), default=None,
        help=f"feedforward method (default modified-tip). {ff_help}")
    add(PLANAR, "--model", choices=("full", "modal"), default="full",
        help="full model, or modes frozen at --theta-star")
    for a in ff_args(p):
        scopes[a.dest] = (a.option_strings[0], PLANAR, a.default)
    add(PLANAR, "--theta-star", type=angle, nargs="+", metavar="THETA",
        help="--model modal: joint angles [rad] the modes are frozen at "
             "(default: the manoeuvre's end)")
    add(PLANAR, "--theta0", type=angle, nargs="+", metavar="THETA",
        help="start joint angles [rad], or the guess that picks the IK branch "
             "(default: the manoeuvre's branch)")
    add(BOTH, "--Ts", type=positive, default=None, metavar="SEC",
        help="controller period [s] (default 1e-3; 2e-3 for the rigid-arm loops)")
    add(BOTH, "--kp", type=nonneg, nargs="+", metavar="K",
        help="PD position gains, one per joint [N m/rad] (default: the thesis')")
    add(BOTH, "--kd", type=nonneg, nargs="+", metavar="K",
        help="PD velocity gains, one per joint [N m s/rad]")
    add(ARM, "--loop", choices=("ct", "fed", "rfed", "all"),
        help="rigid URDF arms: computed torque, feedforward, reduced feedforward")
    add(ARM, "--trajectory", default=None,
        help="rigid URDF arms: joint trajectory (default khosla-t1)")
    add(ARM, "--mass-scale", type=finite, nargs="+", metavar="S",
        help="rigid URDF arms: plant body inertias x S (one, or one per body)")
    add(ARM, "--nsub", type=int_in(1, 1000), default=None, metavar="N",
        help="rigid URDF arms: plant RK4 sub-steps per period (default 4)")
    add(PLANAR, "--plant", metavar="FILE",
        help="plant/model mismatch: simulate the plant from this description "
             "(same joints and output; other modes allowed) while the "
             "feedforward uses ROBOT (docs/mismatch.md)")
    add(PLANAR, "--plant-payload", type=finite, default=None, metavar="KG",
        help="plant's payload mass [kg] (the [payload], else the last body's "
             "tip; its inertia scales with it), 1e-6 ... 1e5")
    add(PLANAR, "--plant-ei-scale", type=finite, default=None, metavar="S",
        help="plant's EI of every flexible arm x S, 1e-3 ... 1e3")
    add(PLANAR, "--plant-armature-scale", type=finite, default=None, metavar="S",
        help="plant's armature of every joint x S, 0 ... 1e3")
    add(BOTH, "--tau-max", type=nonneg, default=0.0, metavar="NM",
        help="torque saturation [N m] (0: none)")
    add(PLANAR, "--quantum", type=nonneg, default=0.0, metavar="RAD",
        help="encoder resolution [rad] (0: exact)")
    add(PLANAR, "--noise", type=nonneg, default=0.0, metavar="RAD",
        help="encoder noise: standard deviation of the measured joint angles "
             "[rad], 0 ... 1 (0: none); rates then come from backward differences")
    add(PLANAR, "--seed", type=int_in(0, 2 ** 64 - 1), default=None, metavar="N",
        help="--noise: seed of its deterministic sequence, 0 ... 2^64-1 "
             "(default 0)")
    p.add_argument("--out", metavar="DIR", help="write CSV time series and PNG plots here")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(option_scopes=scopes)


def _other_kind(args, kind: str) -> list[str]:
    """The options given (not at their default) that do not apply to `kind`."""
    return [opt for dest, (opt, scope, default) in args.option_scopes.items()
            if scope not in (BOTH, kind) and getattr(args, dest) != default]


def _taken(args, kind: str) -> list[str]:
    return [opt for opt, scope, _ in args.option_scopes.values() if scope in (BOTH, kind)]


def run(args) -> int:
    r = robot(args)
    if is_arm(r):
        return _simulate_arm(args, r)
    other = _other_kind(args, PLANAR)
    if other:
        raise InputError(f"{', '.join(other)}: appl{'ies' if len(other) == 1 else 'y'} to "
                         f"rigid URDF arms (the planar robot {r.name} runs a feedforward "
                         "inside the PD loop)")
    return _simulate_planar(args, r)


def _noise_args(args) -> dict:
    """--noise and --seed, checked: --noise at most 1 rad, --seed only with --noise > 0
    (without noise a seed would change nothing, so it is refused rather than ignored)."""
    if args.noise > 1.0:
        raise InputError(f"--noise {args.noise:g}: the encoder noise is a standard deviation "
                         "of at most 1 rad")
    if args.seed is not None and not args.noise > 0:
        raise InputError(f"--seed {args.seed}: applies with --noise > 0 (the noise it seeds)")
    return {"noise": args.noise, "seed": 0 if args.seed is None else args.seed}


def _plant_args(args) -> dict | None:
    """--plant FILE and --plant-payload/-ei-scale/-armature-scale as the keyword arguments
    of studies.mismatch.perturb (checked there, before anything is built)."""
    p = {k: v for k, v in (("description", args.plant), ("payload_mass", args.plant_payload),
                           ("ei_scale", args.plant_ei_scale),
                           ("armature_scale", args.plant_armature_scale)) if v is not None}
    return p or None


def _simulate_planar(args, r) -> int:
    from modelgen.native.feedforward import METHODS, PARAMS
    from modelgen.studies.output import staged
    from modelgen.studies.simulate import Settings, as_json, table, write
    from modelgen.studies.simulate import run as run_simulation
    if not args.manoeuvre:
        from modelgen.studies.manoeuvres import MANOEUVRES
        raise InputError(f"--manoeuvre: required ({', '.join(MANOEUVRES)} or a CSV file of "
                         "tip samples)")
    ff = args.ff or "modified-tip"
    N = r.n_joints
    if r.n_elastic == 0:
        given = [PARAMS[k].option for k, v in ff_given(args).items()
                 if v is not None and k in ("mu", "d", "zeta")]
        if args.model != "full":
            given.append("--model modal")
        if given:
            raise InputError(f"{', '.join(given)}: {r.name} has no elastic coordinates, so "
                             "there is no elastic motion to keep (mu), damp or freeze")
    st = Settings(ff=ff, model=args.model, params=ff_given(args),
                  Ts=args.Ts if args.Ts is not None else 1e-3,
                  kp=vector(args.kp, N, "--kp", "position gains [N m/rad]"),
                  kd=vector(args.kd, N, "--kd", "velocity gains [N m s/rad]"),
                  tau_max=args.tau_max, quantum=args.quantum, **_noise_args(args),
                  theta_star=vector(args.theta_star, N, "--theta-star", "joint angles [rad]"),
                  theta0=vector(args.theta0, N, "--theta0", "joint angles [rad]"),
                  plant=_plant_args(args))
    if args.theta_star is not None and args.model != "modal":
        raise InputError("--theta-star: applies to --model modal (the configuration the "
                         "modes are frozen at)")
    if args.model not in METHODS[ff].models:
        raise InputError(f"--model {args.model}: the {ff} feedforward has only "
                         f"{' and '.join(METHODS[ff].models)}")
    st.resolved()                        # parameters checked before anything is built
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
        if not args.json:
            print(f"wrote {', '.join(f.name for f in files)} to {args.out}")
    return 0


def _simulate_arm(args, r) -> int:
    from modelgen.studies import control
    from modelgen.studies.output import staged
    if not args.loop:
        raise InputError("--loop: a rigid URDF arm needs --loop ct|fed|rfed|all")
    other = _other_kind(args, ARM)
    if other:
        raise InputError(f"{', '.join(other)}: apply to planar flexible robots, not to "
                         f"the rigid URDF arm {r.name} (its loops take "
                         f"{', '.join(_taken(args, ARM))})")
    args.trajectory = args.trajectory or "khosla-t1"
    Ts = args.Ts if args.Ts is not None else 2e-3
    if not (1e-6 <= Ts <= 0.1):
        raise InputError(f"--Ts {Ts:g}: the control loops need a period between 1e-6 and 0.1 s")
    if args.trajectory not in control.TRAJECTORIES:
        raise InputError(f"--trajectory {args.trajectory}: choose from "
                         f"{', '.join(control.TRAJECTORIES)}")
    n = r.n
    kp = vector(args.kp, n, "--kp", "position gains")
    kd = vector(args.kd, n, "--kd", "velocity gains")
    ms = args.mass_scale
    if ms is not None and len(ms) not in (1, n):
        raise InputError(f"--mass-scale: one factor or {n} (one per body), got {len(ms)}")
    if ms is not None and not all(v > 0 for v in ms):
        raise InputError(f"--mass-scale: factors must be > 0, got {ms}")
    out = None
    if args.out is not None:
        out = check_out(args.out)
    loops = ("ct", "rfed", "fed") if args.loop == "all" else (args.loop,)
    try:
        res = control.compare(r, loops, trajectory_name=args.trajectory,
                              mass_scale=ms or 1.0,
                              Ts=Ts, kp=kp,
                              kd=kd, nsub=args.nsub or 4, tau_max=args.tau_max)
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
