"""`modelgen` command line. Exit status: 0 ok, 1 a check or build failed, 2 bad input."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from . import spec

EXIT_FAIL, EXIT_INPUT = 1, 2


def _robot(args):
    r = spec.load(args.robot)
    if getattr(args, "modes", None) is not None:
        if args.modes < 1:
            raise spec.SpecError(args.robot, "--modes", f"must be at least 1, got {args.modes}")
        r = r.with_modes(args.modes)
    if getattr(args, "rigid", False):
        r = r.as_rigid()
    return r


def cmd_generate(args) -> int:
    from . import codegen
    r = _robot(args)
    t0 = time.perf_counter()
    files = codegen.render(r)
    t1 = time.perf_counter()
    codegen.write(files, Path(args.out), force=args.force)
    print(f"{r.name}: wrote {len(files)} files to {args.out} "
          f"(derivation and codegen {t1 - t0:.2f} s)")
    print(f"  q: {r.n_joints} joints + {r.n_elastic} elastic coordinates; output {r.output}")
    print(f"  {'function':<28} instructions after CSE")
    for g in codegen.functions(r):
        print(f"  {g.cname:<28} {g.fn.n_instructions():>8}")
    return 0


def cmd_check(args) -> int:
    from . import harness
    r = _robot(args)
    results = harness.run(r, Path(args.dir) if args.dir else None, n_samples=args.samples,
                          seed=args.seed)
    bad = 0
    for res in results:
        print(f"{'ok  ' if res.ok else 'FAIL'} {res.name}: worst {res.worst:.3g} "
              f"(tolerance {res.tol:.3g}){'; ' + res.detail if res.detail else ''}")
        for m in res.mismatches[:5]:
            print(m)
        if len(res.mismatches) > 5:
            print(f"  ... and {len(res.mismatches) - 5} more mismatches")
        bad += not res.ok
    print(f"{r.name}: {len(results) - bad} passed, {bad} failed")
    return EXIT_FAIL if bad else 0


def cmd_modes(args) -> int:
    from .modes import natural_frequencies
    r = _robot(args)
    config = args.config
    if config is not None and len(config) != r.n_joints:
        raise spec.SpecError(args.robot, "--config",
                             f"needs {r.n_joints} joint angles, got {len(config)}")
    joints = args.joints or r.joints
    w = natural_frequencies(r, config, joints)
    if args.json:
        print(json.dumps({"robot": r.name, "joints": joints,
                          "config": list(config) if config is not None else [0.0] * r.n_joints,
                          "omega_rad_s": [float(v) for v in w]}, indent=2))
    else:
        print(f"{r.name}: natural frequencies, joints {joints}, "
              f"theta = {list(config) if config is not None else [0.0] * r.n_joints}")
        print(f"  {'mode':>4} {'rad/s':>14} {'Hz':>12}")
        for i, v in enumerate(w, 1):
            print(f"  {i:>4} {v:>14.6f} {v / 6.283185307179586:>12.6f}")
    return 0


def cmd_derive(args) -> int:
    from .report import render
    r = _robot(args)
    text = render(r, args.format)
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_list(args) -> int:
    for name in spec.bundled():
        r = spec.load(name)
        print(f"{name:<16} {r.n_joints} joints, {r.n_elastic} elastic  {r.description}")
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="modelgen", description=(
        "Symbolic models of planar robots with flexible links: CasADi derivation, C code, "
        "validation. ROBOT is a bundled name (see `modelgen list`) or a TOML file."))
    sub = p.add_subparsers(dest="cmd", required=True)

    def robot_args(sp, modes=True):
        sp.add_argument("robot", metavar="ROBOT|FILE")
        if modes:
            sp.add_argument("--modes", type=int, help="assumed modes per flexible arm "
                            "(overrides the description)")
        sp.add_argument("--rigid", action="store_true", help="the equivalent rigid robot")

    g = sub.add_parser("generate", help="write C code, descriptor and build files")
    robot_args(g)
    g.add_argument("--out", required=True, metavar="DIR")
    g.add_argument("--force", action="store_true",
                   help="replace DIR even if it holds files modelgen did not write")
    g.set_defaults(fn=cmd_generate)

    c = sub.add_parser("check", help="compile the generated C and validate it")
    robot_args(c)
    c.add_argument("--dir", help="an already generated folder (default: generate afresh)")
    c.add_argument("--samples", type=int, default=20, help="random configurations")
    c.add_argument("--seed", type=int, default=0)
    c.set_defaults(fn=cmd_check)

    m = sub.add_parser("modes", help="natural frequencies at a configuration")
    robot_args(m)
    m.add_argument("--config", type=float, nargs="+", metavar="THETA")
    m.add_argument("--joints", choices=("free", "locked"))
    m.add_argument("--json", action="store_true")
    m.set_defaults(fn=cmd_modes)

    d = sub.add_parser("derive", help="review document of the derivation")
    robot_args(d)
    d.add_argument("--format", choices=("md", "tex"), default="md")
    d.add_argument("--out", help="write to a file instead of stdout")
    d.set_defaults(fn=cmd_derive)

    ls = sub.add_parser("list", help="bundled robots")
    ls.set_defaults(fn=cmd_list)
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    from .codegen import OutputError
    try:
        return args.fn(args)
    except spec.SpecError as e:
        print(f"modelgen: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except OutputError as e:
        print(f"modelgen: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except BrokenPipeError:  # `modelgen ... | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
