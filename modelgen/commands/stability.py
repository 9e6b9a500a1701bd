"""`modelgen stability`: the modified-tip zero dynamics (eigenvalues, mu_max, maps)."""
from __future__ import annotations

import json

from modelgen.commands.common import check_out, ff_args, ff_given, progress, robot, robot_args
from modelgen.description.inputs import InputError, angle, finite, int_in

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
    """A layer over modelgen.api.stability (its checks, its analysis); prints or writes."""
    import numpy as np

    from modelgen import api
    from modelgen.studies import stability as stability_study
    from modelgen.studies.output import staged
    r = robot(args, urdf_ok=False)
    stability_study.check_supported(r)
    params = {k: v for k, v in ff_given(args).items() if v is not None}
    if args.config is not None:
        res = api.stability(r, args.config, grid=args.grid, theta2=args.theta2,
                            theta3=args.theta3, **params)
        if args.out is not None:
            raise InputError("--out: the single-configuration form prints its result; "
                             "--out belongs to the map (without --config)")
        if args.json:
            print(json.dumps(res.as_json(), indent=2))
            return 0
        print(f"{r.name}: eigenvalues of A~_mu [1/s] at theta = {res.config} rad, "
              f"mu = {res.mu:g}, lambda = {res.lambda_:g} 1/s, {res.damping}")
        for z in res.eigenvalues:
            print(f"  {z.real:14.6f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):12.6f} i")
        print(f"  {'stable' if res.stable else 'UNSTABLE'}; mu_max = "
              f"{res.mu_max:.4f}, stable intervals "
              f"{[(round(a, 4), round(b, 4)) for a, b in res.intervals]}")
        return 0
    if r.n_joints < 3:
        raise InputError(f"{r.name} has {r.n_joints} joint(s): the (theta2, theta3) map needs "
                         "at least 3; give --config THETA... for one configuration")
    if args.out is None:
        raise InputError("--out: the map needs a folder for its CSV and PNG "
                         f"(for example --out {r.cname}_stability)")
    out = check_out(args.out)
    grid = args.grid or 41
    res = api.stability(r, grid=grid, theta2=args.theta2, theta3=args.theta3,
                        progress=progress("map rows"), **params).raw
    with staged(out) as tmp:
        csv_path, png = stability_study.write_map(res, tmp)
    finite_mu = res.mu_max[np.isfinite(res.mu_max)]
    print(f"{r.name}: mu_max over a {grid} x {grid} (theta2, theta3) grid in "
          f"{res.seconds:.1f} s: min {finite_mu.min():.4f}, median {np.median(finite_mu):.4f}, "
          f"max {finite_mu.max():.4f}; wrote {out / csv_path.name} and {out / png.name}")
    return 0
