"""`modelgen stability`: the modified-tip zero dynamics (eigenvalues, mu_max, maps)."""
from __future__ import annotations

import json

from modelgen.commands.common import check_out, ff_args, ff_given, progress, robot, robot_args
from modelgen.description.inputs import InputError, angle, finite, int_in, vector

HELP = "modified-tip zero dynamics: eigenvalues, mu_max, maps"
DESCRIPTION = ("Eigenvalues of A~_mu and mu_max at one configuration (--config), or a mu_max "
               "map over (theta2, theta3) written as CSV and PNG (--out).")
METHOD = "modified-tip"         # the zero dynamics analysed are this method's


def add_arguments(p) -> None:
    from modelgen.native.feedforward import METHODS
    robot_args(p)
    ff_args(p, METHODS[METHOD].params)   # only the parameters the analysis reads
    p.add_argument("--config", type=angle, nargs="+", metavar="THETA",
                   help="one configuration, joint angles [rad]: eigenvalues and mu_max")
    p.add_argument("--theta2", type=finite, nargs=2, default=None, metavar=("LO", "HI"),
                   help="map range of theta2 [rad] (default -3 3)")
    p.add_argument("--theta3", type=finite, nargs=2, default=None, metavar=("LO", "HI"),
                   help="map range of theta3 [rad] (default -3 3)")
    p.add_argument("--grid", type=int_in(2, 2001), default=None, metavar="N",
                   help="map points per axis (default 41)")
    p.add_argument("--out", metavar="DIR", help="folder for the map's CSV and PNG")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def run(args) -> int:
    import numpy as np

    from modelgen.native.feedforward import resolve
    from modelgen.planar.bodies import damping
    from modelgen.studies import stability
    from modelgen.studies.output import staged
    r = robot(args, urdf_ok=False)
    v = resolve(METHOD, ff_given(args))
    D = damping(r, d=v["d"], zeta=v["zeta"], joint_damping=v["joint_damping"])
    lambda_ = v["lambda_"]
    if args.config is not None:
        config = vector(args.config, r.n_joints, "--config", "joint angles [rad]")
        for opt, given in (("--grid", args.grid), ("--theta2", args.theta2),
                           ("--theta3", args.theta3)):
            if given is not None:
                raise InputError(f"{opt}: belongs to the map; with --config the command "
                                 "analyses that one configuration")
        if args.out is not None:
            raise InputError("--out: the single-configuration form prints its result; "
                             "--out belongs to the map (without --config)")
        try:
            ev = stability.eigenvalues(r, config, v["mu"], lambda_, D)
        except np.linalg.LinAlgError as e:
            raise InputError(f"--config {' '.join(f'{t:g}' for t in config)}: {e}") from None
        scan = stability.mu_max(r, config, lambda_, D)
        if args.json:
            print(json.dumps({"robot": r.name, "theta": config, "mu": v["mu"],
                              "lambda": lambda_, "eigenvalues": [[z.real, z.imag] for z in ev],
                              "stable": stability.is_stable(ev), "mu_max": scan.mu_max,
                              "mu_top": scan.mu_top, "intervals": scan.intervals}, indent=2))
            return 0
        print(f"{r.name}: eigenvalues of A~_mu [1/s] at theta = {config} rad, "
              f"mu = {v['mu']:g}, lambda = {lambda_:g} 1/s, {stability.describe_damping(r, D)}")
        for z in ev:
            print(f"  {z.real:14.6f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):12.6f} i")
        print(f"  {'stable' if stability.is_stable(ev) else 'UNSTABLE'}; mu_max = "
              f"{scan.mu_max:.4f}, stable intervals "
              f"{[(round(a, 4), round(b, 4)) for a, b in scan.intervals]}")
        return 0
    if r.n_joints < 3:
        raise InputError(f"{r.name} has {r.n_joints} joint(s): the (theta2, theta3) map needs "
                         "at least 3; give --config THETA... for one configuration")
    if args.out is None:
        raise InputError("--out: the map needs a folder for its CSV and PNG "
                         f"(for example --out {r.cname}_stability)")
    out = check_out(args.out)
    args.grid = args.grid or 41
    args.theta2, args.theta3 = args.theta2 or (-3.0, 3.0), args.theta3 or (-3.0, 3.0)
    for opt, (lo, hi) in (("--theta2", args.theta2), ("--theta3", args.theta3)):
        if not lo < hi or abs(lo) > 1e3 or abs(hi) > 1e3:
            raise InputError(f"{opt} {lo:g} {hi:g}: need LO < HI, both within +-1000 rad")
    g2 = np.linspace(args.theta2[0], args.theta2[1], args.grid)
    g3 = np.linspace(args.theta3[0], args.theta3[1], args.grid)
    res = stability.stability_map(r, lambda_, D, g2, g3, progress=progress("map rows"))
    with staged(out) as tmp:
        csv_path, png = stability.write_map(res, tmp)
    finite_mu = res.mu_max[np.isfinite(res.mu_max)]
    print(f"{r.name}: mu_max over a {args.grid} x {args.grid} (theta2, theta3) grid in "
          f"{res.seconds:.1f} s: min {finite_mu.min():.4f}, median {np.median(finite_mu):.4f}, "
          f"max {finite_mu.max():.4f}; wrote {out / csv_path.name} and {out / png.name}")
    return 0
