"""`modelgen stream`: compile runtime_c/mg_stream.c with the model and run it as a filter."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from modelgen.native import feedforward as ffreg
from modelgen.planar import kinematics
from modelgen.native.build import build_with_runtime
from modelgen.emit.planar import render
from modelgen.description.spec import Robot

STREAM_SOURCES = ffreg.SOURCES


def build_stream(robot: Robot) -> Path:
    m = robot.cname
    return build_with_runtime(lambda: render(robot), m, STREAM_SOURCES, "the stream program",
                              main="mg_stream.c", key=repr(robot),
                              defines=(f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model"))


def run_stream(robot: Robot, args) -> int:
    """args: ff, values (resolved feedforward parameters), Ts, theta0 or start + branch."""
    kinematics.check_invertible(robot)
    ffreg.check_robot(args.ff, robot)
    if args.theta0 is not None:
        th0 = args.theta0
    else:
        try:   # any chain: closed form, or numerical (nearest 0, see kinematics.ik)
            th0 = kinematics.ik(robot, args.start, branch=args.branch).tolist()
            if robot.gravity is not None and args.ff in ("modified-tip", "inner-outer"):
                # as simulate: the inverse starts at rest in the sagged equilibrium, so
                # the angles whose sagging arm puts the tip at --start
                from modelgen.planar.equilibrium import ik_at_rest
                th0 = [float(x) for x in ik_at_rest(robot, args.start, th0)]
        except ValueError as e:
            raise ValueError(f"--start: {e}") from None
    exe = build_stream(robot)
    row = ffreg.METHODS[args.ff].c_name("full")
    kv = [f"{ffreg.PARAMS[k].c_field}={v!r}" for k, v in args.values.items()]
    argv = [str(exe), row, *kv, f"Ts={float(args.Ts)!r}",
            "theta0=" + ",".join(repr(float(t)) for t in th0)]
    sys.stdout.flush()
    return subprocess.run(argv, stdin=sys.stdin, stdout=sys.stdout, stderr=sys.stderr,
                          env=os.environ).returncode
