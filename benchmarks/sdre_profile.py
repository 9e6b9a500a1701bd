"""Where the time of one inner-outer (SDRE) step goes, for growing models.

Usage: python3 benchmarks/sdre_profile.py [--models thesis-3dof:2 thesis-3dof:10 three-arm:10]
           [--steps 300] [--repeats 5] [--opt O2 O3 native] [--runtime DIR] [--no-e2e]
           [--model-opt O2|O3|native|each] [--keep DIR]

Models: NAME:K is a bundled robot (or a TOML path) with K modes on every flexible arm;
`three-arm` is thesis-3dof with a flexible arm on body 3 as well (arm = { length = 0.3,
mass = 0.2, EI = 36.882 }), so that three arms of 10 modes give n_q = 33.

For each model, on the first --steps samples of the `line` manoeuvre (feedforward alone,
default parameters of modelgen.native.feedforward):
  * the wall time per step of modelgen.native.runtime.Runtime(robot).simulate(...,
    ff="inner-outer", loop=False) (ctypes call, C runtime at -O2; median of 3);
  * the split of the step by benchmarks/bench_sdre_profile.c, a C driver that includes
    runtime_c/mg_sdre.c and mg_mtip.c to reach their static pieces, compiled in a
    temporary folder at each --opt level (O2 = -O2, O3 = -O3, native = -O3 -march=native;
    the generated model at -O2 unless --model-opt says otherwise). It runs the steps
    through mg_mtip_step, then replays every piece on the recorded inputs of each step,
    --repeats times. Per piece (microseconds per step): "med", the median over the
    repeats of the mean; "min", the mean over the steps of the fastest repeat of each
    step (robust against the other loads of a shared machine); "%", min over the min of
    the whole step in the same run. Rows marked "rest" are differences (a parent minus
    its timed pieces), so they carry the noise of both. Also: the SDRE's rank histogram,
    how often the ordered-Schur fallback ran, the Francis sweeps per step.
--runtime points the driver at another copy of runtime_c (to measure a prototype against
the tree's; the end-to-end row always uses the package's own runtime).
"""
from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import numpy as np  # noqa: E402

from modelgen.description import spec  # noqa: E402
from modelgen.emit import folder  # noqa: E402
from modelgen.emit import planar as codegen  # noqa: E402
from modelgen.native import feedforward as ffreg  # noqa: E402
from modelgen.native.build import STRICT, compiler  # noqa: E402
from modelgen.planar import kinematics  # noqa: E402
from modelgen.resources import RUNTIME  # noqa: E402
from modelgen.studies import manoeuvres  # noqa: E402

DRIVER = HERE / "bench_sdre_profile.c"
OPTS = {"O2": ["-O2"], "O3": ["-O3"], "native": ["-O3", "-march=native"]}
THIRD_ARM = {"length": 0.3, "mass": 0.2, "EI": 36.882, "modes": 10}

# (row label, driver key, calls per step, complexity in nx = n_q + n_e, n = n_q, r = rank)
ROWS = [
    ("model: bundle (M, h, p, J, Jdot qd)", "bundle", 2, "generated"),
    ("model: jdot", "jdot", 2, "generated"),
    ("model: coriolis C(q, qd)", "coriolis", 2, "generated"),
    ("mass: chol(M), M^-1, G", "mass", 2, "n^3"),
    ("A~, C~, d assembly (gemms) + rest of rhs", "rhs_rest", 2, "n^3 + nx^2 N"),
    ("Jacobi SVD of d (clamped inverse)", "svd", 2, "N^3"),
    ("static inner inverse: LU of A~", "lu_nx", 2, "nx^3"),
    ("SDRE: Hessenberg reduction", "hessenberg", 1, "nx^3"),
    ("SDRE: Francis QR sweeps (eigenvalues)", "hqr", 1, "nx^2 per sweep"),
    ("SDRE: inverse iteration, shifted Hessenberg LU", "invit_lu", 1, "r nx^2"),
    ("SDRE: inverse iteration, 3 solves each", "invit_solve", 1, "r nx^2"),
    ("SDRE: residuals, Gram-Schmidt, T22, triangular Lyapunov", "fast_rest", 1, "r nx^2 + r^3"),
    ("SDRE: ordered-Schur fallback (when taken)", "schur", 1, "nx^3 (complex)"),
    ("SDRE: fallback reordering", "reorder", 1, "r (nx - r) nx"),
    ("SDRE: Cholesky of Y, W, P = W W^H", "care0_rest", 1, "r nx^2"),
    ("ROS2: LU of S + 2 stage solves", "ros2", 1, "n^3"),
    ("step bookkeeping (rest)", "step_rest", 1, "n"),
]


def model(ref: str):
    """--models entry NAME[:K] -> Robot (ValueError naming the option on a bad K)."""
    name, _, k = ref.partition(":")
    if k and not (k.isdigit() and int(k) >= 1):
        raise ValueError(f"--models {ref}: the mode count after ':' must be an integer "
                         f">= 1, got {k!r}")
    if name == "three-arm":
        data = tomllib.loads((Path(spec.__file__).parent / "robots" /
                              "thesis-3dof.toml").read_text())
        data["name"] = "thesis-3dof-3arm"
        data["body"][2]["arm"] = dict(THIRD_ARM)
        robot = spec.parse(data, "<sdre_profile three-arm: thesis-3dof, arm on body 3>")
    else:
        robot = spec.load(name)
    return robot.with_modes(int(k)) if k else robot


def build(robot, runtime: Path, tmp: Path, opt: str, model_opt: str | None) -> Path:
    """The driver at `opt`; the generated model at `model_opt` (None: the same), its
    objects reused when already compiled at that level (a large model's CasADi file
    takes minutes)."""
    m = robot.cname
    # one folder per model: thesis-3dof with 2 and with 10 modes share the C name
    tag = f"{m}-q{robot.n_q}-{hashlib.sha256(repr(robot).encode()).hexdigest()[:10]}"
    gen = tmp / f"gen-{tag}"
    if not gen.exists():
        folder.write(codegen.render(robot), gen)
    out = tmp / f"prof-{tag}-{opt}"
    mopt = model_opt or opt
    objs = []
    parts = [("sdre", opt, ["-DPROF_PART_SDRE", "-DMG_HQR_SWEEPS=(prof_hqr_sweeps++, 60)"],
              DRIVER),
             ("mtip", opt, ["-DPROF_PART_MTIP"], DRIVER),
             ("main", opt, [f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model"], DRIVER),
             ("linalg", opt, [], runtime / "mg_linalg.c"), ("svd", opt, [], runtime / "mg_svd.c"),
             ("casadi", mopt, [], gen / f"{m}_casadi.c"), ("model", mopt, [], gen / f"{m}_model.c")]
    if (runtime / "mg_equil.c").is_file():   # the start at rest (mg_mtip.c's init)
        parts.append(("equil", opt, [], runtime / "mg_equil.c"))
    for part, level, defs, src in parts:
        flags = [*STRICT, *OPTS[level], "-I", str(gen), "-I", str(runtime)]
        o = tmp / f"{tag}-{level}-{part}.o"
        if part in ("casadi", "model") and o.exists():
            objs.append(str(o))
            continue
        cmd = [compiler(), *flags, *defs, "-c", "-o", str(o), str(src)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode:
            sys.exit(f"compiling {src} failed (if a wrapped static function of runtime_c "
                     f"changed its signature, update {DRIVER.name}):\n$ {' '.join(cmd)}\n"
                     f"{r.stderr}")
        objs.append(str(o))
    subprocess.run([compiler(), "-o", str(out), *objs, "-lm"], check=True)
    return out


def params():
    p = {k: v.default for k, v in ffreg.PARAMS.items()}
    return [p["lambda"], p["damping"], p["zeta"], p["joint_damping"], p["sigma_min"], p["delta"]]


def run_driver(exe: Path, robot, traj, th0, steps: int, repeats: int) -> dict:
    lines = [str(steps), " ".join(repr(float(x)) for x in th0)]
    for k in range(steps):
        lines.append(" ".join(repr(float(x)) for x in
                              np.concatenate([traj.p[k], traj.pd[k], traj.pdd[k]])))
    args = [str(exe), *(repr(float(x)) for x in params()), "1e-3", str(repeats)]
    r = subprocess.run(args, input="\n".join(lines) + "\n", capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"{exe.name} failed ({r.returncode}):\n{r.stderr}")
    out = {"med": {}, "min": {}, "frac": {}, "rank": {}}
    for line in r.stdout.splitlines():
        f = line.split()
        if f[0] in ("med", "min", "frac"):
            out[f[0]][f[1]] = float(f[2])
        elif f[0] == "rank":
            out["rank"][int(f[1])] = int(f[2])
        else:
            out[f[0]] = int(f[1])
    # the rows that are differences: what the timed sub-pieces leave of their parent
    for d in (out["med"], out["min"], out["frac"]):
        d["rhs_rest"] = d["rhs_io"] - sum(d[k] for k in ("bundle", "jdot", "coriolis", "mass",
                                                          "svd", "lu_nx", "care0"))
        d["fast_rest"] = d["fast"] - d["invit_lu"] - d["invit_solve"]
        d["care0_rest"] = d["care0"] - sum(d[k] for k in ("hessenberg", "hqr", "fast",
                                                           "schur", "reorder"))
        d["step_rest"] = d["step"] - d["rhs_io"] - d["ros2"]
    return out


def e2e(robot, traj, th0, steps: int) -> float:
    from modelgen.native.runtime import Runtime
    rt = Runtime(robot)
    s = (traj.p[:steps], traj.pd[:steps], traj.pdd[:steps])
    ts = []
    for _ in range(3):
        t0 = time.perf_counter()
        rt.simulate(s, ff="inner-outer", theta0=th0, loop=False)
        ts.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(ts)


def report(robot, res: dict, wall: float | None, steps: int):
    n, ne = robot.n_q, robot.n_elastic
    print(f"\n## {robot.name}: n_q = {n}, n_e = {ne}, nx = {n + ne}, N = {robot.n_joints} "
          f"({steps} steps of `line`)")
    if wall is not None:
        print(f"Runtime.simulate(ff='inner-outer', loop=False): {wall:.1f} us/step (-O2, median of 3)")
    opts = list(res)
    a = res[opts[0]]
    hist = ", ".join(f"r={k}: {v}" for k, v in sorted(a["rank"].items()))
    print(f"SDRE rank per sample: {hist}; fallback taken {a['fallbacks']} times "
          f"(fast path refused {a['fast_refused']}), {a['hqr_sweeps'] / a['steps']:.1f} "
          f"Francis sweeps/step, SDRE failures {a['sdre_failures']}, clamped samples "
          f"{a['clamped_samples']}")
    print("us per step: med = median over repeats of the mean, min = mean over the steps of "
          "the fastest repeat at each step; % = min / min of the step, same run")
    head = "| piece | calls/step | cost |" + "".join(
        f" {o} med | {o} min | {o} % |" for o in opts)
    print(head)
    print("|" + "---|" * (3 + 3 * len(opts)))

    def cells(key):
        return "".join(f" {res[o]['med'][key]:.1f} | {res[o]['min'][key]:.1f} | "
                       f"{100 * res[o]['min'][key] / res[o]['min']['step']:.1f} |" for o in opts)
    for label, key, calls, cost in ROWS:
        print(f"| {label} | {calls} | {cost} |{cells(key)}")
    print(f"| **SDRE total (mg_care0)** | 1 | |{cells('care0')}")
    print(f"| **step (mg_mtip_step)** | 1 | |{cells('step')}")
    if len(opts) > 1:
        print("ratio " + " / ".join(opts) + " of the step (min): " + ", ".join(
            f"{res[o]['min']['step'] / res[opts[0]]['min']['step']:.2f}" for o in opts))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", nargs="+",
                    default=["thesis-3dof:2", "thesis-3dof:10", "three-arm:10"])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--opt", nargs="+", choices=list(OPTS), default=["O2", "native"])
    ap.add_argument("--runtime", type=Path, default=RUNTIME)
    ap.add_argument("--model-opt", choices=[*OPTS, "each"], default="O2",
                    help="optimisation of the generated model (default O2 for every --opt, "
                    "compiled once); each = as --opt")
    ap.add_argument("--no-e2e", action="store_true",
                    help="skip the Runtime.simulate wall time (it compiles the runtime once "
                    "more unless modelgen's build cache has it)")
    ap.add_argument("--keep", type=Path, default=None,
                    help="build in this folder instead of a temporary one and reuse the "
                    "generated model and its objects found there (for repeated runs; "
                    "delete it after changing modelgen or the description)")
    a = ap.parse_args()
    if a.steps < 2:
        ap.error(f"--steps: {a.steps} must be >= 2")
    if a.repeats < 1:
        ap.error(f"--repeats: {a.repeats} must be >= 1")
    if not (a.runtime / "mg_sdre.c").is_file():
        ap.error(f"--runtime: {a.runtime} has no mg_sdre.c")
    robots = []
    for ref in a.models:
        try:
            robots.append(model(ref))
        except ValueError as e:
            ap.error(str(e))
        except spec.SpecError as e:
            ap.error(f"--models {ref}: {e}")
    print(f"driver built from {a.runtime}; cc = {compiler()}")
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        if a.keep is not None:
            tmp = a.keep
            tmp.mkdir(parents=True, exist_ok=True)
        for robot in robots:
            traj = manoeuvres.get("line", robot)
            if a.steps > traj.t.size:
                sys.exit(f"--steps: {a.steps} is more than the {traj.t.size} samples of "
                         f"the line manoeuvre")
            th0 = kinematics.ik(robot, traj.p[0], branch=-1)
            res = {}
            for opt in a.opt:
                exe = build(robot, a.runtime, tmp, opt,
                            None if a.model_opt == "each" else a.model_opt)
                res[opt] = run_driver(exe, robot, traj, th0, a.steps, a.repeats)
            wall = None if a.no_e2e else e2e(robot, traj, th0, a.steps)
            report(robot, res, wall, a.steps)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
