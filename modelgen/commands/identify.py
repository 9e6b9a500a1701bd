"""`modelgen identify`: a description's parameters from measured data
(modelgen/studies/identify.py, docs/identification.md)."""
from __future__ import annotations

import sys
from pathlib import Path

from modelgen.commands.common import EXIT_FAIL, robot, robot_args
from modelgen.description.inputs import InputError, int_in

HELP = "fit description parameters to measured frequencies and time series"
DESCRIPTION = (
    "Fits the numeric description keys --fit (dotted paths with 1-based body numbers: "
    "body.2.arm.EI, payload.mass, body.1.armature, damping.d, body.1.friction.viscous, "
    "actuator.bandwidth, ...) to the records in --data: TOML files of [[measurement]] "
    "tables (config = [theta...] rad, joints = \"locked\"|\"free\", frequencies = [...] "
    "rad/s lowest first, optional sigma = [...]) and CSV time series with the header "
    "t,tau1..tauN,theta1..thetaN[,tip1..tipM][,tipacc1..tipaccM][,curvature<j>@<x>...] "
    "(s, N m, rad; tip: the description's end effector output, tipacc its second time "
    "derivative, curvature<j>@<x> arm j's bending curvature in 1/m at x m from its root). CasADi + IPOPT, output error (multiple shooting on the model's ODE; "
    "frequencies through eigenvalue sensitivities). Prints the estimates with standard "
    "errors, 95 % intervals, correlations and the singular values of the scaled "
    "sensitivity matrix; writes the fitted description to --out only when the fit "
    "converged and every key is identifiable (else exit 1, nothing written). A URDF arm "
    "takes --fit inertial [friction]: its base inertial parameters (and the joints' "
    "viscous and Coulomb friction) from one CSV record by linear least squares on the "
    "joint-torque regressor; --out then lists them as [[base_parameter]] tables.")


def add_arguments(p) -> None:
    robot_args(p)
    p.add_argument("--data", nargs="+", required=True, metavar="FILE",
                   help="measured records: .toml ([[measurement]] frequency tables) and/or "
                        ".csv (time series)")
    p.add_argument("--fit", nargs="+", required=True, metavar="KEY", action="extend",
                   help="description keys to fit, e.g. body.1.arm.EI payload.mass")
    p.add_argument("--out", required=True, metavar="FITTED.toml",
                   help="the fitted description (written only for a converged, "
                        "identifiable fit)")
    p.add_argument("--report", metavar="DIR",
                   help="write identify.json and residual plots (PNG) here")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON instead of the table")
    p.add_argument("--max-iter", type=int_in(1, 10000), default=200, metavar="N",
                   help="IPOPT's iteration limit (1 to 10000, default 200); a fit that "
                        "reaches it did not converge and is not written")
    p.add_argument("--interval", type=int_in(1, 10000), default=20, metavar="SAMPLES",
                   help="time series: samples per multiple-shooting interval (default 20)")


def run(args) -> int:
    import json

    from modelgen.studies import identify as idf
    from modelgen.studies.output import write_text

    out = Path(args.out)
    if out.suffix != ".toml":
        raise InputError(f"--out {args.out}: the fitted description must be a .toml file")
    from modelgen.emit.folder import check_dest
    out = check_dest(args.out, "--out", "file")       # before any fit: option and value named
    if args.report:
        check_dest(args.report, "--report", "folder")
    r = robot(args)
    for f in args.data:
        if not Path(f).is_file():
            raise InputError(f"--data {f}: no such file")
    from modelgen.commands.common import is_arm
    if is_arm(r):
        return _rigid(args, r, out)
    records = idf.read_data(args.data, r)
    params = idf.parse_keys(r, args.fit)          # bad keys before any derivation
    del params
    res = idf.identify(r, records, args.fit, max_iter=args.max_iter,
                       interval=args.interval)
    if args.json:
        print(json.dumps(res.summary(), indent=2))
    else:
        print(idf.table(res))
    if args.report:
        for p in idf.write_report(res, args.report):
            print(f"wrote {p}", file=sys.stderr)
    try:
        text = idf.fitted_toml(res, header=f"fitted by modelgen identify from {r.source}: "
                               + ", ".join(f"{k} = {float(v)!r}" for k, v in
                                           zip(res.keys, res.estimate)))
    except idf.FitFailed as e:
        print(f"modelgen: {e}", file=sys.stderr)
        return EXIT_FAIL
    write_text(out, text)
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _rigid(args, arm, out: Path) -> int:
    """URDF arms: base inertial parameters (--fit inertial) and joint friction (--fit
    friction) by linear least squares on the joint-torque regressor."""
    import json

    import numpy as np

    from modelgen.studies import identify as idf
    from modelgen.studies import identify_rigid as idr
    from modelgen.studies.output import write_text

    bad = [k for k in args.fit if k not in ("inertial", "friction")]
    if bad or "inertial" not in args.fit:
        raise InputError(f"--fit {' '.join(args.fit)}: a URDF arm takes --fit inertial "
                         "[friction] (its base inertial parameters, and the joints' viscous "
                         "and Coulomb friction)")
    recs = []
    for f in args.data:
        if Path(f).suffix.lower() != ".csv":
            raise InputError(f"--data {f}: a URDF arm is identified from CSV time series")
        recs.append(idf.read_series(f, arm))
    t = recs[0].t
    tau = np.vstack([r.tau for r in recs])
    theta = np.vstack([r.theta for r in recs])
    if len(recs) > 1:
        raise InputError("--data: one CSV record per URDF fit (the rate filter needs a "
                         "continuous record)")
    res = idr.identify_rigid(arm, t, tau, theta, friction="friction" in args.fit)
    rows = [{"name": n, "estimate": float(e), "se": float(s), "nominal": float(v)}
            for n, e, s, v in zip(res.names, res.estimate, res.se, res.nominal)]
    if args.json:
        print(json.dumps({"robot": arm.name, "rank": res.rank, "dof": res.dof,
                          "residual_variance": res.s2, "base_parameters": rows}, indent=2))
    else:
        print(f"{arm.name}: {res.rank} base parameters, residual RMS per joint "
              + ", ".join(f"{v:.3g}" for v in res.residual_rms) + " N m")
        for row in rows:
            print(f"  {row['estimate']:>14.6g} +- {row['se']:<10.3g} (URDF {row['nominal']:.6g})"
                  f"  {row['name']}")
    text = "".join(f"[[base_parameter]]\nname = {json.dumps(row['name'])}\n"
                   f"estimate = {row['estimate']!r}\nse = {row['se']!r}\n"
                   f"urdf = {row['nominal']!r}\n\n" for row in rows)
    write_text(out, f"# base parameters of {arm.name} fitted by modelgen identify\n\n" + text)
    print(f"wrote {out}", file=sys.stderr)
    return 0
