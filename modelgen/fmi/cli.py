"""`modelgen fmu`: the command's logic (modelgen/cli.py only registers it). Every option is
checked before anything is generated or compiled."""
from __future__ import annotations

import math


def ff_param_names() -> list[str]:
    """The feedforward parameters `modelgen fmu` offers (cli.py's ff_args adds their
    options): the registry's mg_ff_args fields used by a method with a C row. An offline
    method's parameters (the optimal feedforward's) are not options of this command."""
    from modelgen.fmi.fmu import c_methods, c_params
    used = {n for m in c_methods() for n in m.params}
    return [p.name for p in c_params() if p.name in used]


def add_arguments(sp, finite, nonneg, positive, angle, int_in) -> None:
    """The options of `modelgen fmu` (feedforward options are added by cli.py's ff_args
    from the registry, those of ff_param_names only)."""
    from modelgen.fmi.fmu import KINDS, MAX_NSUB, c_methods
    from modelgen.native.feedforward import METHODS
    sp.add_argument("--kind", choices=KINDS, required=True,
                    help="plant (model exchange + co-simulation), feedforward or closed-loop "
                         "(co-simulation, one controller sample per period)")
    sp.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    sp.add_argument("--out", required=True, metavar="FILE.fmu", help="the FMU to write")
    offline = [m for m in METHODS if m not in [c.name for c in c_methods()]]
    sp.add_argument("--ff", choices=list(METHODS), default=None,
                    help="start value of the feedforward method parameter: "
                         f"{', '.join(m.name for m in c_methods())} (default modified-tip)"
                         + (f"; {', '.join(offline)} is computed offline and refused"
                            if offline else ""))
    sp.add_argument("--model", choices=("full", "modal"), default=None,
                    help="feedforward / closed-loop: start value of the model parameter: "
                         "full (default), or modes frozen at --theta-star")
    sp.add_argument("--theta0", type=angle, nargs="+", metavar="THETA",
                    help="start joint angles [rad] (parameter theta0; default: the IK start "
                         "of --manoeuvre; else, feedforward and closed-loop, of the robot's "
                         "bundled manoeuvre, or joint 1 at 0 and the others at 0.5 rad; the "
                         "plant: 0)")
    sp.add_argument("--theta-star", type=angle, nargs="+", metavar="THETA",
                    help="--model modal: the frozen configuration [rad] (default theta0)")
    sp.add_argument("--manoeuvre", metavar="NAME|CSV",
                    help="planar robots: theta0 from the IK of this manoeuvre's start, and "
                         "its duration as the default stop time")
    sp.add_argument("--builtin-manoeuvre", action="store_true",
                    help="feedforward / closed-loop: build --manoeuvre's desired tip samples "
                         "into the FMU (parameter use_builtin_manoeuvre, start 1: it runs "
                         "with no inputs connected)")
    sp.add_argument("--Ts", type=positive, default=None, metavar="SEC",
                    help="controller / hold period [s] (default 1e-3; 2e-3 for URDF arms)")
    sp.add_argument("--nsub", type=int_in(0, MAX_NSUB), default=0, metavar="N",
                    help="plant sub-steps per period (0: the runtime's rule; URDF arms: 4)")
    sp.add_argument("--kp", type=nonneg, nargs="+", metavar="K",
                    help="closed-loop: PD position gains [N m/rad] (default: the thesis')")
    sp.add_argument("--kd", type=nonneg, nargs="+", metavar="K",
                    help="closed-loop: PD velocity gains [N m s/rad]")
    sp.add_argument("--tau-max", type=nonneg, default=None, metavar="NM",
                    help="closed-loop: torque saturation [N m] (0: none)")
    sp.add_argument("--quantum", type=nonneg, default=None, metavar="RAD",
                    help="closed-loop: encoder resolution [rad] (0: exact)")


def _start(robot, traj, kind: str, ff: str) -> list[float]:
    """theta0 from a manoeuvre's first desired tip, as `simulate` picks it: the IK on the
    manoeuvre's branch; under [gravity], for the plant and the modified-tip and
    inner-outer inverses (which start at rest in the static equilibrium), the angles whose
    sagging arm puts the tip there (planar.equilibrium.ik_at_rest)."""
    from modelgen.planar import kinematics
    theta0 = kinematics.ik(robot, traj.p[0], branch=getattr(traj, "branch", 1.0))
    if robot.gravity is not None and (kind == "plant" or ff in ("modified-tip",
                                                                "inner-outer")):
        from modelgen.planar.equilibrium import ik_at_rest
        theta0 = ik_at_rest(robot, traj.p[0], theta0)
    return [float(x) for x in theta0]


def run(args, robot, ff_given: dict, input_error, sim=None) -> int:
    """sim: the module modelgen.studies.simulate (passed in by modelgen/cli.py: it is above
    this layer), for the manoeuvre's start and the thesis' PD gains."""
    from modelgen.emit.folder import check_dest
    from modelgen.fmi import fmu
    from modelgen.fmi.fmu import c_methods as fmu_c_methods
    spatial = not hasattr(robot, "n_q")
    N = robot.n if spatial else robot.n_joints
    builtin = getattr(args, "builtin_manoeuvre", False)
    planar_only = [o for o, v in (("--manoeuvre", args.manoeuvre), ("--ff", args.ff),
                                  ("--theta-star", args.theta_star), ("--kp", args.kp),
                                  ("--kd", args.kd))
                   if v is not None] + [f"--{k}" for k, v in ff_given.items() if v is not None]
    if spatial and planar_only:
        raise input_error(f"{', '.join(planar_only)}: apply to planar flexible robots; a URDF "
                          "arm exports its plant only")
    if spatial and args.kind != "plant":
        raise input_error(f"--kind {args.kind}: a rigid URDF arm exports --kind plant only (its "
                          "loops are mg_ctl's computed-torque laws, not these runtimes)")
    if args.kind == "plant" and not spatial:
        extra = [o for o, v in (("--ff", args.ff), ("--theta-star", args.theta_star),
                                ("--kp", args.kp), ("--kd", args.kd)) if v is not None]
        extra += [f"--{k}" for k, v in ff_given.items() if v is not None]
        if extra:
            raise input_error(f"{', '.join(extra)}: do not apply to --kind plant (its input is "
                              "the joint torque)")
    # options of another kind: refused with the reason, not ignored
    loop_only = [o for o, v in (("--kp", args.kp), ("--kd", args.kd),
                                ("--tau-max", args.tau_max), ("--quantum", args.quantum))
                 if v is not None]
    if args.kind == "plant":
        extra = loop_only + (["--model"] if args.model is not None else [])
        if extra:
            raise input_error(f"{', '.join(extra)}: do not apply to --kind plant (it is the "
                              "plant alone: no feedforward model, no PD loop, no saturation "
                              "or encoder; its input is the joint torque)")
    if args.kind == "feedforward" and loop_only:
        raise input_error(f"{', '.join(loop_only)}: apply to --kind closed-loop only (the "
                          "feedforward FMU has no PD loop, saturation or encoder)")
    if args.theta_star is not None and args.model != "modal":
        raise input_error("--theta-star: applies to --model modal (the configuration the "
                          "modes are frozen at)")
    if builtin and args.kind == "plant":
        raise input_error("--builtin-manoeuvre: applies to --kind feedforward and closed-loop "
                          "(the plant's input is the joint torque)")
    if builtin and not args.manoeuvre:
        raise input_error("--builtin-manoeuvre: needs --manoeuvre NAME|CSV (the samples to "
                          "build in)")
    if args.ff is not None and args.ff not in [m.name for m in fmu_c_methods()]:
        raise input_error(f"--ff {args.ff}: computed offline over the whole manoeuvre, it has "
                          "no per-sample C step to put in an FMU (choose from "
                          f"{', '.join(m.name for m in fmu_c_methods())}; `modelgen simulate "
                          f"--ff {args.ff}` runs it)")
    for opt, v in (("--theta0", args.theta0), ("--theta-star", args.theta_star),
                   ("--kp", args.kp), ("--kd", args.kd)):
        if v is not None and len(v) != N:
            raise input_error(f"{opt}: needs {N} values, got {len(v)}")
    if args.out is None or not str(args.out).endswith(".fmu"):
        raise input_error(f"--out {args.out}: the file name must end in .fmu")
    out = check_dest(args.out, "--out", "file")
    if not out.parent.is_dir():
        raise input_error(f"--out {args.out}: the folder {out.parent} does not exist "
                          "(create it first)")
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF
    ff = args.ff or DEFAULT_FF
    model = args.model or "full"
    Ts = args.Ts if args.Ts is not None else (2e-3 if spatial else 1e-3)
    from modelgen.description.inputs import check_period
    check_period(Ts)
    if not spatial:
        try:
            fmu.check_plant_effects(robot, args.kind)
        except fmu.FMUError as e:
            raise input_error(str(e)) from None
    params = {}
    if args.kind != "plant":
        try:
            sim.check_ff(robot, ff)
        except ValueError as e:
            raise input_error(str(e)) from None
        from modelgen.native import feedforward as ffreg
        try:
            params = ffreg.resolve(ff, ff_given, model)
        except ValueError as e:
            raise input_error(str(e)) from None
    theta0, stop, man = args.theta0, None, None
    kp, kd = args.kp, args.kd
    if not spatial:
        if args.manoeuvre:
            try:
                traj = sim.trajectory(robot, args.manoeuvre, Ts)
            except ValueError as e:
                raise input_error(f"--manoeuvre {args.manoeuvre}: {e}") from None
            stop = float(traj.t[-1])
            if builtin:
                man = fmu.Manoeuvre(str(args.manoeuvre), traj.p, traj.pd, traj.pdd)
            if theta0 is None:
                theta0 = _start(robot, traj, args.kind, ff)
        if theta0 is None and args.kind in ("feedforward", "closed-loop"):
            # no --theta0, no --manoeuvre: the start of the manoeuvre bundled for this
            # robot (thesis-3dof: line), else fmu.regular_theta0 (in fmu.build)
            own = [m.name for m in sim.manoeuvres.MANOEUVRES.values() if m.robot == robot.name]
            try:
                traj = sim.trajectory(robot, own[0], Ts) if own else None
            except ValueError:     # e.g. a --Ts too long for it: the regular start
                traj = None
            if traj is not None:
                theta0 = _start(robot, traj, args.kind, ff)
        if args.kind == "closed-loop":
            kpv, kdv = sim.gains(robot, sim.Settings(kp=kp, kd=kd))
            kp, kd = list(kpv), list(kdv)
    try:
        info = fmu.build(robot, args.kind, out, args.fmi, ff=ff, model=model,
                         params=params, theta0=theta0, theta_star=args.theta_star, Ts=Ts,
                         nsub=args.nsub, kp=kp, kd=kd, tau_max=args.tau_max or 0.0,
                         quantum=args.quantum or 0.0, stop=stop, manoeuvre=man)
    except fmu.FMUError as e:
        raise input_error(str(e)) from None
    nv = len(info["variables"])
    print(f"wrote {out} ({info['size'] / 1024:.0f} KiB): FMI {args.fmi}.0, "
          f"{'model exchange and co-simulation' if info['kind'] in ('plant', 'rigid-plant') else 'co-simulation'}, "
          f"model identifier {info['identifier']}, {nv} variables")
    if math.isfinite(Ts):
        print(f"communication step: a multiple of Ts = {Ts:g} s")
    if man is not None:
        print(f"built-in manoeuvre {man.name}: {len(man.p)} samples, stop time {stop:g} s "
              "(use_builtin_manoeuvre = 1; 0 takes the inputs)")
    return 0
