"""`modelgen` command line.

Exit status: 0 ok, 1 a check, build or simulation failed, 2 bad input (named: file, key,
option, value; reported before any expensive work, nothing written), 130 interrupted.
Feedforward methods and their parameters come from the registry
(modelgen/native/feedforward.py): this module lists none of them itself.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from pathlib import Path

from modelgen import __version__
from modelgen.description import spec

EXIT_FAIL, EXIT_INPUT, EXIT_INTERRUPT = 1, 2, 130


class InputError(Exception):
    """A command-line value is wrong; str() names the option and the value."""


# ------------------------------------------------------------------ option types

def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def _nonneg(text: str) -> float:
    v = _finite(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _positive(text: str) -> float:
    v = _finite(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def _int_in(lo: int, hi: int):
    def f(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {v}")
        return v
    f.__name__ = "integer"
    return f


def _vector(values, n: int, option: str, what: str):
    """A vector option given with the right number of entries, else InputError."""
    if values is None:
        return None
    if len(values) != n:
        raise InputError(f"{option}: needs {n} {what}, got {len(values)} "
                         f"({' '.join(f'{v:g}' for v in values)})")
    return list(values)


# ------------------------------------------------------------------ descriptions

def _is_arm(r) -> bool:
    from modelgen.description.urdf import RigidArm
    return isinstance(r, RigidArm)


def _robot(args, urdf_ok: bool = True):
    """The description named by args.robot, read by the format that claims it
    (modelgen.description.formats): a planar flexible Robot or a spatial RigidArm."""
    from dataclasses import replace

    from modelgen.description import formats
    from modelgen.description.names import c_prefix
    name = getattr(args, "name", None)
    if name is not None:
        try:
            c_prefix(name)
        except ValueError as e:
            raise InputError(f"--name: {e}") from None
    if not str(args.robot).strip():
        raise InputError("ROBOT: an empty name; give a bundled robot (modelgen list), a TOML "
                         "description or a URDF file")
    fmt = formats.find(args.robot)
    if fmt.model == "spatial":
        if not urdf_ok:
            raise spec.SpecError(args.robot, args.cmd, "applies to planar flexible robots "
                                 f"(TOML descriptions), not to rigid {fmt.name.upper()} arms")
        for flag, val in (("--modes", getattr(args, "modes", None)),
                          ("--rigid", getattr(args, "rigid", False) or None)):
            if val is not None:
                raise spec.SpecError(args.robot, flag, "does not apply to a rigid "
                                     f"{fmt.name.upper()} arm (it has no elastic coordinates)")
        kw = {"end": getattr(args, "end", None),
              "lock": tuple(getattr(args, "lock", None) or ())}
        if name is not None:
            kw["name"] = name
        return fmt.load(args.robot, **{k: v for k, v in kw.items() if k in fmt.options})
    if getattr(args, "end", None) or getattr(args, "lock", None):
        raise spec.SpecError(args.robot, "--end/--lock", "apply to URDF arms only")
    r = fmt.load(args.robot)
    if name is not None:
        r = replace(r, name=name)
    if getattr(args, "modes", None) is not None:
        if getattr(args, "rigid", False) or r.rigid:
            raise InputError(f"--modes: {'--rigid asks for' if args.rigid else r.name + ' is'} "
                             "the equivalent rigid robot, which has no elastic coordinates")
        if all(b.arm is None for b in r.bodies):
            raise InputError(f"--modes: {r.name} has no flexible arm to give modes to")
        r = r.with_modes(args.modes)
    if getattr(args, "rigid", False):
        r = r.as_rigid()
    return r


def _ff_given(args) -> dict:
    from modelgen.native.feedforward import PARAMS
    return {name: getattr(args, name, None) for name in PARAMS}


# ------------------------------------------------------------------ commands

def cmd_generate(args) -> int:
    from modelgen.emit import folder
    from modelgen.emit import planar as emit_planar
    from modelgen.emit import spatial as emit_spatial
    from modelgen.planar.functions import functions as planar_functions
    from modelgen.spatial.model import functions as spatial_functions
    out = folder.check_dest(args.out)
    r = _robot(args)
    arm = _is_arm(r)
    t0 = time.perf_counter()
    files = (emit_spatial.render(r, real=args.real) if arm
             else emit_planar.render(r, real=args.real))
    t1 = time.perf_counter()
    folder.write(files, out, force=args.force)
    print(f"{r.name}: wrote {len(files)} files to {args.out} "
          f"(derivation and codegen {t1 - t0:.2f} s)")
    if arm:
        print(f"  q: {r.n} revolute joints; end frame {r.end}")
        for note in r.notes:
            print(f"  note: {note}")
    else:
        print(f"  q: {r.n_joints} joints + {r.n_elastic} elastic coordinates; output {r.output}")
    print(f"  {'function':<28} instructions after CSE (emitted as)")
    for g in (spatial_functions(r) if arm else planar_functions(r)):
        calls = getattr(g, "calls", ())
        parts = (f"  ({len(calls)} C functions of at most "
                 f"{max(c.fn.n_instructions() for c in calls)})" if calls else "")
        print(f"  {g.cname:<28} {g.fn.n_instructions():>8}{parts}")
    return 0


def cmd_check(args) -> int:
    from modelgen.checks import harness
    from modelgen.checks import spatial as spatial_checks
    r = _robot(args)
    if args.dir is not None:
        _check_generated_dir(Path(args.dir), r)
        hdr = Path(args.dir) / f"{r.cname}_casadi.h"
        real = "float" if "--real float" in hdr.read_text(errors="replace") else "double"
        if real != args.real:
            raise InputError(f"--dir {args.dir}: generated with --real {real}; check it "
                             f"with --real {real}")
    def show(res):
        # worst and tolerance of the same comparison (the largest error/tolerance ratio):
        # "ok" always means worst <= the tolerance printed next to it
        print(f"{'ok  ' if res.ok else 'FAIL'} {res.name}: worst {res.worst:.3g} "
              f"(tolerance {res.tol:.3g}, error/tolerance {res.ratio:.2g})"
              f"{'; ' + res.detail if res.detail else ''}", flush=True)
        shown = res.mismatches[:harness.MAX_KEPT]
        for m in shown:
            print(m)
        if res.n_failed > len(shown):
            print(f"  ... and {res.n_failed - len(shown)} more mismatches")

    where = Path(args.dir) if args.dir else None
    if args.real == "float":
        from modelgen.checks import precision
        results = precision.run_float(r, where, n_samples=args.samples, seed=args.seed,
                                      on_result=show)
    elif _is_arm(r):
        results = spatial_checks.check(r, where, n_samples=args.samples, seed=args.seed)
        for res in results:
            show(res)
    else:                           # each check printed as it finishes
        results = harness.run(r, where, n_samples=args.samples, seed=args.seed,
                              on_result=show)
    bad = sum(not res.ok for res in results)
    print(f"{r.name}: {len(results) - bad} passed, {bad} failed")
    return EXIT_FAIL if bad else 0


def _check_generated_dir(d: Path, r) -> None:
    """--dir must hold the generated folder of this very description: its sources by the
    model's C prefix and the dimensions in its header (checked before compiling)."""
    hint = f"(generate it with `modelgen generate ... --out {d}`)"
    if not d.is_dir():
        raise InputError(f"--dir {d}: not a folder {hint}")
    m = r.cname
    for f in (f"{m}_casadi.c", f"{m}_model.c", f"{m}_model.h"):
        if not (d / f).is_file():
            others = sorted(p.name[:-len("_model.h")] for p in d.glob("*_model.h")
                            if p.name not in ("mg_model.h", "mg_rigid_model.h"))
            raise InputError(f"--dir {d}: no {f}; the folder holds "
                             f"{'the model ' + ', '.join(others) if others else 'no model'}, "
                             f"not {r.name} {hint}")
    text = (d / f"{m}_model.h").read_text(errors="replace")
    want = {"N_Q": r.n, "N": r.n} if _is_arm(r) else {
        "N_JOINTS": r.n_joints, "N_Q": r.n_q, "N_OUT": r.n_out}
    for key, n in want.items():
        found = re.search(rf"#define {m.upper()}_{key} (\d+)", text)
        if found and int(found.group(1)) != n:
            raise InputError(f"--dir {d}: generated with {key.lower()} = {found.group(1)}, "
                             f"but {r.name} as described has {n} (another --modes or "
                             f"description?) {hint}")


def cmd_modes(args) -> int:
    from modelgen.planar.modes import natural_frequencies
    r = _robot(args, urdf_ok=False)
    config = _vector(args.config, r.n_joints, "--config", "joint angles [rad]")
    joints = args.joints or r.joints
    if r.n_elastic == 0:
        raise InputError(f"{r.name} has no elastic coordinates (rigid arms only"
                         f"{', or --rigid' if args.rigid else ''}): there are no natural "
                         "frequencies of the elastic modes to report")
    w = natural_frequencies(r, config, joints)
    if args.json:
        print(json.dumps({"robot": r.name, "joints": joints,
                          "config": list(config) if config is not None else [0.0] * r.n_joints,
                          "omega_rad_s": [float(v) for v in w]}, indent=2))
    else:
        print(f"{r.name}: natural frequencies, joints {joints}, "
              f"theta = {list(config) if config is not None else [0.0] * r.n_joints} rad")
        print(f"  {'mode':>4} {'rad/s':>14} {'Hz':>12}")
        for i, v in enumerate(w, 1):
            print(f"  {i:>4} {v:>14.6f} {v / 6.283185307179586:>12.6f}")
    return 0


def cmd_derive(args) -> int:
    from modelgen.studies import report_spatial
    from modelgen.studies.report import render
    from modelgen.studies.output import write_text
    out = _check_out(args.out, "file") if args.out is not None else None
    r = _robot(args)
    text = report_spatial.render(r, args.format) if _is_arm(r) else render(r, args.format)
    if out:
        write_text(out, text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def _noise_args(args) -> dict:
    """--noise and --seed, checked: --noise at most 1 rad, --seed only with --noise > 0
    (without noise a seed would change nothing, so it is refused rather than ignored)."""
    if args.noise > 1.0:
        raise InputError(f"--noise {args.noise:g}: the encoder noise is a standard deviation "
                         "of at most 1 rad")
    if args.seed is not None and not args.noise > 0:
        raise InputError(f"--seed {args.seed}: applies with --noise > 0 (the noise it seeds)")
    return {"noise": args.noise, "seed": 0 if args.seed is None else args.seed}


def _simulate_arm(args, r) -> int:
    from modelgen.studies import control
    from modelgen.studies.output import staged
    if not args.loop:
        raise InputError("--loop: a rigid URDF arm needs --loop ct|fed|rfed|all")
    planar_only = [o for o, v in (("--manoeuvre", args.manoeuvre), ("--theta-star", args.theta_star),
                                  ("--theta0", args.theta0), ("--quantum", args.quantum or None),
                                  ("--noise", args.noise or None), ("--seed", args.seed),
                                  ("--model", None if args.model == "full" else args.model),
                                  ("--plant ...", _plant_args(args)))
                   if v is not None]
    args.trajectory = args.trajectory or "khosla-t1"
    Ts = args.Ts if args.Ts is not None else 2e-3
    if not (1e-6 <= Ts <= 0.1):
        raise InputError(f"--Ts {Ts:g}: the control loops need a period between 1e-6 and 0.1 s")
    planar_only += [PARAM_OPTIONS[k] for k, v in _ff_given(args).items() if v is not None]
    if args.ff is not None:
        planar_only.append("--ff")
    if planar_only:
        raise InputError(f"{', '.join(planar_only)}: apply to planar flexible robots, not to "
                         f"the rigid URDF arm {r.name} (its loops take --loop, --trajectory, "
                         "--mass-scale, --kp, --kd, --Ts, --nsub, --tau-max)")
    if args.trajectory not in control.TRAJECTORIES:
        raise InputError(f"--trajectory {args.trajectory}: choose from "
                         f"{', '.join(control.TRAJECTORIES)}")
    n = r.n
    kp = _vector(args.kp, n, "--kp", "position gains")
    kd = _vector(args.kd, n, "--kd", "velocity gains")
    ms = args.mass_scale
    if ms is not None and len(ms) not in (1, n):
        raise InputError(f"--mass-scale: one factor or {n} (one per body), got {len(ms)}")
    if ms is not None and not all(v > 0 for v in ms):
        raise InputError(f"--mass-scale: factors must be > 0, got {ms}")
    out = None
    if args.out is not None:
        out = _check_out(args.out)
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


def _plant_args(args) -> dict | None:
    """--plant FILE and --plant-payload/-ei-scale/-armature-scale as the keyword arguments
    of studies.mismatch.perturb (checked there, before anything is built)."""
    p = {k: v for k, v in (("description", args.plant), ("payload_mass", args.plant_payload),
                           ("ei_scale", args.plant_ei_scale),
                           ("armature_scale", args.plant_armature_scale)) if v is not None}
    return p or None


def cmd_simulate(args) -> int:
    from modelgen.native.feedforward import METHODS
    from modelgen.studies.output import staged
    from modelgen.studies.simulate import Settings, as_json, run, table, write
    r = _robot(args)
    if _is_arm(r):
        return _simulate_arm(args, r)
    for opt, v in (("--loop", args.loop), ("--mass-scale", args.mass_scale),
                   ("--nsub", args.nsub), ("--trajectory", args.trajectory)):
        if v is not None:
            raise InputError(f"{opt}: applies to rigid URDF arms (the planar robot {r.name} "
                             "runs a feedforward inside the PD loop)")
    if not args.manoeuvre:
        from modelgen.studies.manoeuvres import MANOEUVRES
        raise InputError(f"--manoeuvre: required ({', '.join(MANOEUVRES)} or a CSV file of "
                         "tip samples)")
    ff = args.ff or "modified-tip"
    N = r.n_joints
    if r.n_elastic == 0:
        given = [PARAM_OPTIONS[k] for k, v in _ff_given(args).items()
                 if v is not None and k in ("mu", "d", "zeta")]
        if args.model != "full":
            given.append("--model modal")
        if given:
            raise InputError(f"{', '.join(given)}: {r.name} has no elastic coordinates, so "
                             "there is no elastic motion to keep (mu), damp or freeze")
    st = Settings(ff=ff, model=args.model, params=_ff_given(args),
                  Ts=args.Ts if args.Ts is not None else 1e-3,
                  kp=_vector(args.kp, N, "--kp", "position gains [N m/rad]"),
                  kd=_vector(args.kd, N, "--kd", "velocity gains [N m s/rad]"),
                  tau_max=args.tau_max, quantum=args.quantum, **_noise_args(args),
                  theta_star=_vector(args.theta_star, N, "--theta-star", "joint angles [rad]"),
                  theta0=_vector(args.theta0, N, "--theta0", "joint angles [rad]"),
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
        out = _check_out(args.out)
    try:
        res = run(r, args.manoeuvre, st)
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


def cmd_stability(args) -> int:
    import numpy as np

    from modelgen.native.feedforward import resolve
    from modelgen.planar.bodies import damping
    from modelgen.studies import stability
    from modelgen.studies.output import staged
    r = _robot(args, urdf_ok=False)
    v = resolve("modified-tip", _ff_given(args))
    D = damping(r, d=v["d"], zeta=v["zeta"], joint_damping=v["joint_damping"])
    lambda_ = v["lambda_"]
    if args.config is not None:
        config = _vector(args.config, r.n_joints, "--config", "joint angles [rad]")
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
    out = _check_out(args.out)
    args.grid = args.grid or 41
    args.theta2, args.theta3 = args.theta2 or (-3.0, 3.0), args.theta3 or (-3.0, 3.0)
    for opt, (lo, hi) in (("--theta2", args.theta2), ("--theta3", args.theta3)):
        if not lo < hi or abs(lo) > 1e3 or abs(hi) > 1e3:
            raise InputError(f"{opt} {lo:g} {hi:g}: need LO < HI, both within +-1000 rad")
    g2 = np.linspace(args.theta2[0], args.theta2[1], args.grid)
    g3 = np.linspace(args.theta3[0], args.theta3[1], args.grid)
    res = stability.stability_map(r, lambda_, D, g2, g3, progress=_progress("map rows"))
    with staged(out) as tmp:
        csv_path, png = stability.write_map(res, tmp)
    finite = res.mu_max[np.isfinite(res.mu_max)]
    print(f"{r.name}: mu_max over a {args.grid} x {args.grid} (theta2, theta3) grid in "
          f"{res.seconds:.1f} s: min {finite.min():.4f}, median {np.median(finite):.4f}, "
          f"max {finite.max():.4f}; wrote {out / csv_path.name} and {out / png.name}")
    return 0


def _check_out(path, kind: str = "folder", option: str = "--out"):
    """A study's output (folder or file), checked before any work: as check_dest, and its
    parent folder must exist (like export and fmu; only `generate` creates a chain)."""
    from modelgen.emit.folder import check_dest
    p = check_dest(path, option, kind)
    if not p.parent.is_dir():
        raise InputError(f"{option} {path}: the folder {p.parent} does not exist "
                         "(create it first)")
    return p


def _progress(what: str):
    """A progress callback (done, total) writing one updating line to stderr when it is
    a terminal; silent otherwise (pipes and CI logs stay clean)."""
    if not sys.stderr.isatty():
        return None
    t0 = time.perf_counter()

    def report(done: int, total: int):
        el = time.perf_counter() - t0
        rate = done / el if el > 0 else 0.0
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r  {what}: {done}/{total} ({rate:.1f}/s){end}")
        sys.stderr.flush()
    return report


def cmd_stream(args) -> int:
    from modelgen.studies.stream import run_stream
    r = _robot(args, urdf_ok=False)
    N = r.n_joints
    args.theta0 = _vector(args.theta0, N, "--theta0", "joint angles [rad]")
    args.start = _vector(args.start, r.n_out, "--start", f"{r.output} coordinates")
    if args.branch is not None and args.theta0 is not None:
        raise InputError("--branch: picks the IK branch for --start; --theta0 gives the "
                         "start joint angles themselves")
    args.branch = -1.0 if args.branch is None else args.branch
    if not (1e-6 <= args.Ts <= 1.0):
        raise InputError(f"--Ts {args.Ts:g}: a sample period must be between 1e-6 and 1 s")
    args.ff = args.ff or "modified-tip"
    from modelgen.native.feedforward import resolve
    args.values = resolve(args.ff, _ff_given(args))
    return run_stream(r, args)


def cmd_sweep(args) -> int:
    from modelgen.studies import sweep
    try:
        o = sweep.sweep(args.spec, args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.quiet)
    except RuntimeError as e:        # a task that failed on the cluster, a lost scheduler
        from modelgen.native.build import BuildError
        if isinstance(e, BuildError):
            raise
        print(f"modelgen: sweep stopped: {e} (the chunks written so far stay; run the "
              "same command again to finish)", file=sys.stderr)
        return EXIT_FAIL
    print(sweep.summary(o))
    return 0


def cmd_tune(args) -> int:
    import os

    from modelgen.studies import sweep, tune
    sweep.check_workers(args.scheduler, args.workers)
    r = _robot(args, urdf_ok=False)
    N = r.n_joints
    fixed = {k: v for k, v in (("kp", _vector(args.kp, N, "--kp", "position gains")),
                               ("kd", _vector(args.kd, N, "--kd", "velocity gains")))
             if v is not None}
    path = str(Path(args.robot).resolve()) if os.path.isfile(args.robot) else args.robot
    man = str(Path(args.manoeuvre).resolve()) if os.path.isfile(args.manoeuvre) else args.manoeuvre
    pb = tune.problem(args.robot, path, r, man, args.ff, args.params, args.bounds, fixed)
    workers = args.workers if args.workers is not None else max(1, min(os.cpu_count() or 1, 8))
    batch = args.batch or max(2, 2 * workers)
    try:
        o = tune.tune(pb, trials=args.trials, batch=batch, seed=args.seed,
                      scheduler=args.scheduler, workers=workers)
    except RuntimeError as e:
        from modelgen.native.build import BuildError
        if isinstance(e, BuildError):
            raise
        print(f"modelgen: tune: {e}", file=sys.stderr)
        return EXIT_FAIL
    print(json.dumps(tune.as_json(o), indent=2) if args.json else tune.report(o))
    return 0


def cmd_export(args) -> int:
    from modelgen.studies import export
    export.check_target(args.casadi)        # bad FILE: exit 2 before any derivation
    r = _robot(args)
    print(export.describe(r, export.export(r, args.casadi)))
    return 0


def cmd_fmu(args) -> int:
    from modelgen.fmi import cli as fmi_cli
    from modelgen.studies import simulate
    return fmi_cli.run(args, _robot(args), _ff_given(args), InputError, simulate)


def cmd_list(args) -> int:
    from modelgen.description import urdf
    for name in spec.bundled():
        r = spec.load(name)
        print(f"{name:<16} {r.n_joints} joints, {r.n_elastic} elastic  {r.description}")
    for name in urdf.bundled():
        try:
            a = urdf.load(name)
            print(f"{name:<16} {a.n} joints, rigid (URDF, end frame {a.end})")
        except spec.SpecError as e:
            print(f"{name:<16} unavailable: {e}")
    return 0


# ------------------------------------------------------------------ parser

PARAM_OPTIONS: dict = {}


# argparse takes "-1e-3" for an option (its own pattern knows only -1 and -.5): every
# parser of this CLI has no option that looks like a number, so all of these are values
_NEGATIVE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf$|^-nan$", re.I)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._negative_number_matcher = _NEGATIVE


def _angle(text: str) -> float:
    """A joint angle [rad]: finite and within +-1000 rad (about 160 turns)."""
    v = _finite(text)
    if abs(v) > 1e3:
        raise argparse.ArgumentTypeError(f"{text!r} rad is not a joint angle (|theta| <= 1000)")
    return v


def parser() -> argparse.ArgumentParser:
    from modelgen.native.feedforward import METHODS, PARAMS
    PARAM_OPTIONS.update({k: p.option for k, p in PARAMS.items()})
    p = _Parser(prog="modelgen", description=(
        "Symbolic models of robot arms with flexible links (planar, TOML descriptions) and "
        "of rigid serial arms (URDF): CasADi derivation, C code, validation, and the causal "
        "inverses run in C. ROBOT is a bundled name (see `modelgen list`), a TOML "
        "description or a URDF file."),
        epilog="Exit status: 0 ok, 1 a check, build or simulation failed, 2 bad input, "
               "130 interrupted.")
    p.add_argument("--version", action="version", version=f"modelgen {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND",
                           parser_class=_Parser)

    def robot_args(sp, modes=True):
        sp.add_argument("robot", metavar="ROBOT",
                        help="a bundled robot (modelgen list), a TOML description or a "
                             "URDF file")
        if modes:
            sp.add_argument("--modes", type=_int_in(1, spec.MAX_MODES), metavar="K",
                            help="assumed modes per flexible arm (overrides the "
                                 f"description; 1 to {spec.MAX_MODES})")
        sp.add_argument("--rigid", action="store_true",
                        help="the equivalent rigid robot (every elastic coordinate = 0)")
        sp.add_argument("--name", help="the model's name (its C prefix is derived from it; "
                                       "default: the description's)")
        sp.add_argument("--end", metavar="LINK", help="URDF: the end frame (default: last link)")
        sp.add_argument("--lock", metavar="JOINT", nargs="+",
                        help="URDF: joints locked at 0")

    def ff_args(sp, names=None):
        for name, q in PARAMS.items():
            if names is not None and name not in names:
                continue
            unit = f" [{q.unit}]" if q.unit else ""
            sp.add_argument(q.option, dest=name, type=_finite, default=None,
                            metavar=name.rstrip("_").upper(),
                            help=f"{q.help}{unit}; in {q.range_text()}, default {q.default:g}")

    g = sub.add_parser("generate", help="write C code, descriptor and build files",
                       description="Derive the model and write a self-contained folder of C "
                                   "(sources, header, Makefile, CMakeLists.txt, self-test).")
    robot_args(g)
    g.add_argument("--out", required=True, metavar="DIR",
                   help="the folder to write (replaced atomically; build products of a "
                        "previous `make` are dropped)")
    g.add_argument("--force", action="store_true",
                   help="replace DIR even if it holds files modelgen did not write "
                        "(they are deleted)")
    g.add_argument("--real", choices=("double", "float"), default="double",
                   help="the real type of the generated C and its runtimes (default double; "
                        "float builds with -DMG_REAL_FLOAT, see docs/embedded.md)")
    g.set_defaults(fn=cmd_generate)

    c = sub.add_parser("check", help="compile the generated C and validate it",
                       description="Compile the generated C and compare it with independent "
                                   "references; exit 1 on any mismatch.")
    robot_args(c)
    c.add_argument("--dir", metavar="DIR",
                   help="an already generated folder (default: generate afresh)")
    c.add_argument("--samples", type=_int_in(1, 100000), default=20, metavar="N",
                   help="random states per check (default 20)")
    c.add_argument("--seed", type=_int_in(0, 2**32 - 1), default=0,
                   help="random seed, 0 to 2^32 - 1 (default 0)")
    c.add_argument("--real", choices=("double", "float"), default="double",
                   help="check the single-precision build against double references "
                        "(float; tolerances from u = 2^-24, docs/embedded.md) or the double "
                        "build (default)")
    c.set_defaults(fn=cmd_check)

    m = sub.add_parser("modes", help="natural frequencies at a configuration")
    robot_args(m)
    m.add_argument("--config", type=_angle, nargs="+", metavar="THETA",
                   help="joint angles [rad], one per joint (default: all 0)")
    m.add_argument("--joints", choices=("free", "locked"),
                   help="joint condition (default: the description's [analysis] joints)")
    m.add_argument("--json", action="store_true", help="machine-readable output")
    m.set_defaults(fn=cmd_modes)

    d = sub.add_parser("derive", help="review document of the derivation")
    robot_args(d)
    d.add_argument("--format", choices=("md", "tex"), default="md",
                   help="Markdown (default) or LaTeX")
    d.add_argument("--out", metavar="FILE", help="write to a file instead of stdout")
    d.set_defaults(fn=cmd_derive)

    ff_names = tuple(METHODS)
    ff_help = "; ".join(f"{k}: {v.summary}" for k, v in METHODS.items())
    si = sub.add_parser("simulate", help="run a manoeuvre through the C runtimes",
                        description="Planar robots: a tip manoeuvre through a feedforward "
                                    "method, alone and inside the PD loop around the simulated "
                                    "plant. Rigid URDF arms: --loop ct|fed|rfed|all.")
    robot_args(si)
    from modelgen.studies.manoeuvres import MANOEUVRES
    si.add_argument("--manoeuvre", metavar="NAME|CSV",
                    help=f"{', '.join(MANOEUVRES)}, or a CSV file of tip samples "
                         "(columns t then the output coordinates)")
    si.add_argument("--ff", choices=ff_names, default=None,
                    help=f"feedforward method (default modified-tip). {ff_help}")
    si.add_argument("--model", choices=("full", "modal"), default="full",
                    help="full model, or modes frozen at --theta-star")
    ff_args(si)
    si.add_argument("--theta-star", type=_angle, nargs="+", metavar="THETA",
                    help="--model modal: joint angles [rad] the modes are frozen at "
                         "(default: the manoeuvre's end)")
    si.add_argument("--theta0", type=_angle, nargs="+", metavar="THETA",
                    help="start joint angles [rad], or the guess that picks the IK branch "
                         "(default: the manoeuvre's branch)")
    si.add_argument("--Ts", type=_positive, default=None, metavar="SEC",
                    help="controller period [s] (default 1e-3; 2e-3 for the rigid-arm loops)")
    si.add_argument("--kp", type=_nonneg, nargs="+", metavar="K",
                    help="PD position gains, one per joint [N m/rad] (default: the thesis')")
    si.add_argument("--kd", type=_nonneg, nargs="+", metavar="K",
                    help="PD velocity gains, one per joint [N m s/rad]")
    si.add_argument("--loop", choices=("ct", "fed", "rfed", "all"),
                    help="rigid URDF arms: computed torque, feedforward, reduced feedforward")
    si.add_argument("--trajectory", default=None,
                    help="rigid URDF arms: joint trajectory (default khosla-t1)")
    si.add_argument("--mass-scale", type=_finite, nargs="+", metavar="S",
                    help="rigid URDF arms: plant body inertias x S (one, or one per body)")
    si.add_argument("--nsub", type=_int_in(1, 1000), default=None, metavar="N",
                    help="rigid URDF arms: plant RK4 sub-steps per period (default 4)")
    si.add_argument("--plant", metavar="FILE",
                    help="plant/model mismatch: simulate the plant from this description "
                         "(same joints and output; other modes allowed) while the "
                         "feedforward uses ROBOT (docs/mismatch.md)")
    si.add_argument("--plant-payload", type=_finite, default=None, metavar="KG",
                    help="plant's payload mass [kg] (the [payload], else the last body's "
                         "tip; its inertia scales with it), 1e-6 ... 1e5")
    si.add_argument("--plant-ei-scale", type=_finite, default=None, metavar="S",
                    help="plant's EI of every flexible arm x S, 1e-3 ... 1e3")
    si.add_argument("--plant-armature-scale", type=_finite, default=None, metavar="S",
                    help="plant's armature of every joint x S, 0 ... 1e3")
    si.add_argument("--tau-max", type=_nonneg, default=0.0, metavar="NM",
                    help="torque saturation [N m] (0: none)")
    si.add_argument("--quantum", type=_nonneg, default=0.0, metavar="RAD",
                    help="encoder resolution [rad] (0: exact)")
    si.add_argument("--noise", type=_nonneg, default=0.0, metavar="RAD",
                    help="encoder noise: standard deviation of the measured joint angles "
                         "[rad], 0 ... 1 (0: none); rates then come from backward differences")
    si.add_argument("--seed", type=_int_in(0, 2 ** 64 - 1), default=None, metavar="N",
                    help="--noise: seed of its deterministic sequence, 0 ... 2^64-1 "
                         "(default 0)")
    si.add_argument("--out", metavar="DIR", help="write CSV time series and PNG plots here")
    si.add_argument("--json", action="store_true", help="machine-readable output")
    si.set_defaults(fn=cmd_simulate)

    sb = sub.add_parser("stability", help="modified-tip zero dynamics: eigenvalues, mu_max, maps",
                        description="Eigenvalues of A~_mu and mu_max at one configuration "
                                    "(--config), or a mu_max map over (theta2, theta3) written "
                                    "as CSV and PNG (--out).")
    robot_args(sb)
    ff_args(sb)
    sb.add_argument("--config", type=_angle, nargs="+", metavar="THETA",
                    help="one configuration, joint angles [rad]: eigenvalues and mu_max")
    sb.add_argument("--theta2", type=_finite, nargs=2, default=None, metavar=("LO", "HI"),
                    help="map range of theta2 [rad] (default -3 3)")
    sb.add_argument("--theta3", type=_finite, nargs=2, default=None, metavar=("LO", "HI"),
                    help="map range of theta3 [rad] (default -3 3)")
    sb.add_argument("--grid", type=_int_in(2, 2001), default=None, metavar="N",
                    help="map points per axis (default 41)")
    sb.add_argument("--out", metavar="DIR", help="folder for the map's CSV and PNG")
    sb.add_argument("--json", action="store_true", help="machine-readable output")
    sb.set_defaults(fn=cmd_stability)

    sr = sub.add_parser("stream", help="feedforward as a filter: tip samples on stdin, "
                        "torques and joint references on stdout",
                        description="Reads one sample per stdin line: p_d, pd_d, pdd_d "
                                    "(n_out numbers each, spaces or commas, '#' comments). "
                                    "Writes per line: tau_ff[N] theta_d[N] thetad_d[N] "
                                    "p_ff[n_out]. A bad line is reported on stderr by number "
                                    "and skipped; exit 1 if any was. The modified-tip and "
                                    "inner-outer inverses integrate pd and pdd from the start "
                                    "configuration and do not read p (it must still be "
                                    "given); the rigid inverse solves its IK from p.")
    robot_args(sr)
    sr.add_argument("--ff", choices=ff_names, default=None,
                    help="feedforward method (default modified-tip)")
    ff_args(sr)
    sr.add_argument("--Ts", type=_positive, default=1e-3, metavar="SEC",
                    help="sample period [s] (default 1e-3)")
    g = sr.add_mutually_exclusive_group(required=True)
    g.add_argument("--theta0", type=_angle, nargs="+", metavar="THETA",
                   help="start joint angles [rad]")
    g.add_argument("--start", type=_finite, nargs="+", metavar="P",
                   help="start tip output (solved by the rigid IK)")
    sr.add_argument("--branch", type=float, choices=(-1.0, 1.0), default=None,
                    help="elbow branch for --start: 1 or -1 (default -1)")
    sr.set_defaults(fn=cmd_stream)

    sw = sub.add_parser("sweep", help="a design of simulate runs on Dask, to Parquet",
                        description="Grid, random or Latin-hypercube designs over simulate "
                                    "inputs (docs/sweeps.md), run on an embedded Dask "
                                    "cluster or an existing one; one Parquet row per run, "
                                    "summary plots beside the data. Started again with the "
                                    "same spec and DIR, a sweep runs only the missing chunks.")
    sw.add_argument("spec", metavar="SPEC.toml", help="the sweep specification")
    sw.add_argument("--out", required=True, metavar="DIR",
                    help="folder for data/ (Parquet chunks), plots/, spec.toml, sweep.json")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="an existing Dask scheduler (tcp://host:port) instead of the "
                         "embedded local cluster")
    sw.add_argument("--workers", type=_int_in(0, 1024), default=None, metavar="N",
                    help="worker processes of the embedded cluster (default: the number of "
                         "cores, at most 8; 0: run in this process without Dask)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    sw.set_defaults(fn=cmd_sweep)

    tu = sub.add_parser("tune", help="feedforward parameters minimising the closed-loop "
                        "tip error (Optuna TPE on Dask)",
                        description="Chooses the feedforward's parameters to minimise the "
                                    "closed-loop L2 tip error sqrt(int |p_tip - p_d|^2 dt) "
                                    "[m s^1/2], subject to stable zero dynamics along the "
                                    "path (modified-tip); reports them against the thesis' "
                                    "defaults. docs/sweeps.md.")
    tu.add_argument("robot", metavar="ROBOT",
                    help="a bundled planar robot (modelgen list) or a TOML description")
    tu.add_argument("--manoeuvre", required=True, metavar="NAME|CSV",
                    help=f"{', '.join(MANOEUVRES)}, or a CSV file of tip samples")
    tu.add_argument("--ff", choices=ff_names, default="modified-tip",
                    help="feedforward method (default modified-tip)")
    tu.add_argument("--params", nargs="+", metavar="NAME",
                    help="parameters to tune (default: modified-tip mu lambda_ d; "
                         "inner-outer lambda_ d sigma_min)")
    tu.add_argument("--bounds", nargs="+", metavar="NAME=LO:HI",
                    help="search range of a tuned parameter (defaults in docs/sweeps.md)")
    tu.add_argument("--trials", type=_int_in(1, 100000), default=40, metavar="N",
                    help="trials in all, the thesis defaults first (default 40)")
    tu.add_argument("--batch", type=_int_in(1, 4096), default=None, metavar="B",
                    help="trials asked and evaluated together (default 2 x workers)")
    tu.add_argument("--seed", type=_int_in(0, 2**32 - 1), default=0,
                    help="the sampler's seed (default 0)")
    tu.add_argument("--kp", type=_nonneg, nargs="+", metavar="K",
                    help="PD position gains, one per joint (default: the thesis')")
    tu.add_argument("--kd", type=_nonneg, nargs="+", metavar="K",
                    help="PD velocity gains, one per joint")
    tu.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler")
    tu.add_argument("--workers", type=_int_in(0, 1024), default=None, metavar="N",
                    help="worker processes of the embedded cluster (default: cores, at "
                         "most 8; 0: in this process)")
    tu.add_argument("--json", action="store_true", help="machine-readable output")
    tu.set_defaults(fn=cmd_tune)

    ex = sub.add_parser("export", help="the dynamics as serialised CasADi Functions",
                        description="Write the explicit ODE xdot = f(x, u) (x = [q; qd], "
                                    "u = tau) to FILE and its implicit form F(xdot, x, u) = 0 "
                                    "to FILE with _implicit before the suffix, as CasADi "
                                    "Function.save files (docs/forward_dynamics.md).")
    robot_args(ex)
    ex.add_argument("--casadi", required=True, metavar="FILE",
                    help="the explicit ODE's file (e.g. arm.casadi); the implicit form goes "
                         "beside it (arm_implicit.casadi)")
    ex.set_defaults(fn=cmd_export)

    fm = sub.add_parser("fmu", help="export the plant, the feedforward or the closed loop "
                        "as an FMI 2.0/3.0 FMU", description="Write a Functional Mock-up Unit "
                        "(sources, a binary for this platform, the model description); "
                        "docs/fmi.md lists its variables.")
    robot_args(fm)
    from modelgen.fmi import cli as fmi_cli
    fmi_cli.add_arguments(fm, _finite, _nonneg, _positive, _angle, _int_in)
    ff_args(fm, fmi_cli.ff_param_names())
    fm.set_defaults(fn=cmd_fmu)

    ls = sub.add_parser("list", help="bundled robots")
    ls.set_defaults(fn=cmd_list)
    return p


def main(argv=None) -> int:
    try:
        args = parser().parse_args(argv)
        from modelgen.emit.folder import OutputError
        try:
            return args.fn(args)
        except (spec.SpecError, OutputError, InputError, ValueError) as e:
            print(f"modelgen: error: {e}", file=sys.stderr)
            return EXIT_INPUT
        except RuntimeError as e:   # the C compiler refused (a broken toolchain or folder)
            from modelgen.native.build import BuildError
            if not isinstance(e, BuildError):
                raise
            print(f"modelgen: {e}", file=sys.stderr)
            return EXIT_FAIL
        except BrokenPipeError:  # `modelgen ... | head`
            sys.stderr.close()
            return 0
        except OSError as e:        # a path the system refuses (too long, read-only, ...)
            where = f"{e.filename}: " if e.filename else ""
            print(f"modelgen: error: {where}{e.strerror or e}", file=sys.stderr)
            return EXIT_INPUT
    except KeyboardInterrupt:
        print("modelgen: interrupted", file=sys.stderr)
        return EXIT_INTERRUPT


if __name__ == "__main__":
    sys.exit(main())
