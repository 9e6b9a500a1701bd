"""`modelgen stream`: compile runtime_c/mg_stream.c with the model and run it as a filter."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from . import kinematics
from .cbuild import STRICT, BuildError, compiler
from .codegen import RUNTIME, render, write
from .runtime import _tmp
from .spec import Robot


def build_stream(robot: Robot) -> Path:
    m = robot.cname
    d = Path(_tmp.name) / f"stream-{m}"
    exe = d / f"{m}_stream"
    if exe.exists():
        return exe
    write(render(robot), d / "gen", force=True)
    cmd = [compiler(), *STRICT, "-O2", f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model",
           "-I", str(RUNTIME), "-I", str(d / "gen"), "-o", str(exe), str(RUNTIME / "mg_stream.c"),
           *[str(RUNTIME / s) for s in ("mg_linalg.c", "mg_svd.c", "mg_sdre.c", "mg_mtip.c",
                                        "mg_rigid.c")],
           str(d / "gen" / f"{m}_casadi.c"), str(d / "gen" / f"{m}_model.c"), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise BuildError(f"building the stream program failed:\n{r.stderr}")
    return exe


def run_stream(robot: Robot, args) -> int:
    if args.theta0 is not None:
        th0 = args.theta0
        if len(th0) != robot.n_joints:
            print(f"modelgen: error: --theta0 needs {robot.n_joints} angles", file=sys.stderr)
            return 2
    else:
        try:
            th0 = kinematics.ik(robot, args.start, branch=args.branch).tolist()
        except ValueError as e:
            print(f"modelgen: error: --start: {e}", file=sys.stderr)
            return 2
    exe = build_stream(robot)
    argv = [str(exe), args.ff, repr(args.mu), repr(args.lam),
            repr(0.0 if args.zeta else args.damping), repr(args.zeta), repr(args.rigid_damping),
            repr(args.Ts), *[repr(float(t)) for t in th0]]
    sys.stdout.flush()
    return subprocess.run(argv, stdin=sys.stdin, stdout=sys.stdout, stderr=sys.stderr,
                          env=os.environ).returncode
