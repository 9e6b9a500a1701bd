"""`modelgen modes`: natural frequencies of the elastic modes at a configuration."""
from __future__ import annotations

import json

from modelgen.commands.common import robot, robot_args
from modelgen.description.inputs import InputError, angle

HELP = "natural frequencies at a configuration"
DESCRIPTION = None


def add_arguments(p) -> None:
    robot_args(p)
    p.add_argument("--config", type=angle, nargs="+", metavar="THETA",
                   help="joint angles [rad], one per joint (default: all 0)")
    p.add_argument("--joints", choices=("free", "locked"),
                   help="joint condition (default: the description's [analysis] joints)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--animate", action="store_true",
                   help="with --out: write modes.gif (and modes.mp4 when ffmpeg is on PATH), "
                        "each mode shape (up to 6) oscillating for two cycles")
    p.add_argument("--out", metavar="DIR", help="--animate: the folder for the animation")


def run(args) -> int:
    from modelgen import api
    from modelgen.commands.common import check_out
    from modelgen.description import formats
    if str(args.robot).strip() and formats.find(args.robot).model == "flexible-spatial":
        return _flexible_arm(args)
    r = robot(args, urdf_ok=False)
    if args.out is not None and not args.animate:
        raise InputError("--out: belongs to --animate (the folder for the animation); the "
                         "frequencies are printed")
    if args.animate and args.out is None:
        raise InputError("--animate: needs --out DIR (the folder for modes.gif)")
    out = check_out(args.out) if args.animate else None
    res = api.modes(r, args.config, args.joints)     # the checks and the analysis
    if args.json:
        print(json.dumps(res.as_json(), indent=2))
    else:
        print(f"{r.name}: natural frequencies, joints {res.joints}, theta = {res.config} rad")
        print(f"  {'mode':>4} {'rad/s':>14} {'Hz':>12}")
        for i, v in enumerate(res.omega, 1):
            print(f"  {i:>4} {v:>14.6f} {v / 6.283185307179586:>12.6f}")
        if len(res.pendulum):
            print("  the joints' pendulum modes under gravity (not counted above):")
            for i, e in enumerate(res.pendulum_json(), 1):
                w = e["omega_rad_s"]
                print(f"  {'P' + str(i):>4} " + (f"{w:>14.6f} {w / 6.283185307179586:>12.6f}"
                      if e["stable"] else f"unstable (lambda = {e['lambda_1_s2']:.6g} "
                      "1/s^2 < 0)"))
        print(truncation_note(r))
    if out is not None:
        from modelgen.studies import animate
        from modelgen.studies.output import staged
        with staged(out) as tmp:
            files = animate.modes(res, tmp)
        if not args.json:
            print(f"wrote {', '.join(f.name for f in files)} to {args.out}")
    return 0


def _flexible_arm(args) -> int:
    """A URDF arm with beams (docs/flexible_urdf.md): joints locked, about the static
    equilibrium of the elastic coordinates (modelgen.spatial.flexible.frequencies)."""
    import numpy as np
    from modelgen.description import flexurdf
    from modelgen.spatial import flexible
    for opt, given in (("--modes", args.modes), ("--rigid", args.rigid or None),
                       ("--lock", args.lock), ("--balance-inertia", args.balance_inertia or None),
                       ("--animate", args.animate or None), ("--out", args.out)):
        if given is not None:
            raise InputError(f"{opt}: not available for URDF arms with flexible links yet")
    if args.joints == "free":
        raise InputError("--joints free: not available for URDF arms with flexible links "
                         "yet (their modes are computed with the joints locked)")
    arm = flexurdf.load(args.robot, end=args.end, name=args.name)
    q = np.zeros(arm.n_joints) if args.config is None else np.array(args.config, float)
    if q.size != arm.n_joints:
        raise InputError(f"--config: {arm.name} has {arm.n_joints} joints, got {q.size} "
                         "angles")
    omega, xe = flexible.frequencies(arm, q)
    if args.json:
        print(json.dumps({"robot": arm.name, "joints": "locked", "config": q.tolist(),
                          "omega": omega.tolist(), "hz": (omega / (2 * np.pi)).tolist(),
                          "equilibrium": xe.tolist(), "notes": list(arm.notes)}, indent=2))
        return 0
    print(f"{arm.name}: natural frequencies, joints locked, theta = {q.tolist()} rad")
    print(f"  {'mode':>4} {'rad/s':>14} {'Hz':>12}")
    for i, v in enumerate(omega, 1):
        print(f"  {i:>4} {v:>14.6f} {v / 6.283185307179586:>12.6f}")
    for n in arm.notes:
        print(f"  note: {n}")
    print("  about the static equilibrium in gravity, without geometric stiffening "
          "(docs/flexible_urdf.md); assumed modes converge from above")
    return 0


def truncation_note(r) -> str:
    """What the truncation of each flexible arm costs, in words and measured figures
    (docs/theory.md section 1.7, 'What truncation costs'; tests/test_truncation.py)."""
    arms = [f"body[{i}].arm {b.arm.modes} {b.arm.basis}" for i, b in enumerate(r.bodies)
            if b.arm is not None and not r.rigid]
    import textwrap
    return textwrap.fill("truncation: " + ", ".join(arms) + " modes. Assumed modes give upper bounds "
            "that converge from above; the highest of an arm's modes are the least "
            "accurate (rerun with --modes K+2 to see them move). Against the exact beam "
            "equation (single-link, clamped): 2 polynomial modes put omega1 0.26 % and "
            "omega2 0.50 % high and the quasi-static tip deflection 0.67 % low; 6 modes "
            "are within 3e-7. The eigen basis converges slowly under a heavy tip body "
            "(omega2 still 2 % high at 12 modes): prefer the polynomial basis "
            "(docs/theory.md section 1.7).", width=92, initial_indent="  ",
                         subsequent_indent="    ")
