"""`modelgen check --real float`: the single-precision build against double references.

1. Every generated function in float (the folder of `generate --real float`, compiled
   with -DMG_REAL_FLOAT -Wdouble-promotion -Wfloat-conversion, called through its
   descriptor with float arrays) against CasADi's double evaluation of the same
   expressions at the same, float-rounded, inputs. So only the rounding inside the float
   evaluation is measured, and the tolerance follows from it: with u = 2^-24 (6.0e-8,
   float's unit round-off) and the function's condition kappa = |J_f| |x| / |f| (max
   norms; J_f by central differences in double along random directions), the error
   relative to max|f| must stay below 16 n_q u (1 + kappa): each stage's sums have at most
   n_q terms, each rounded with relative error u, and rounding inside the expression is
   amplified like a perturbation of the inputs, which kappa measures.
2. The generated self-test of the float folder, compiled and run: its own tolerances are
   those of the double self-test scaled by FLT_EPSILON / DBL_EPSILON (modelgen.emit.precision).
"""
from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from modelgen.checks.harness import CheckResult, Mismatch, _inputs, samples
from modelgen.description.spec import Robot
from modelgen.emit import folder
from modelgen.emit import planar as emit_planar
from modelgen.native.build import STRICT, build_shared, compiler
from modelgen.native.cabi import CModel
from modelgen.planar.functions import functions

U_FLOAT = 2.0 ** -24
FLOAT_FLAGS = ("-O2", "-DMG_REAL_FLOAT", "-Wdouble-promotion", "-Wfloat-conversion")


def _condition(fn, ins, rng, ndir: int = 4) -> float:
    """max over random directions of |f'(x) v| |x| / |f(x)| (max norms, inputs together)."""
    x = np.concatenate([np.ravel(a) for a in ins])
    sizes = np.cumsum([np.size(a) for a in ins])[:-1]
    f0 = np.concatenate([np.ravel(np.array(o)) for o in _outs(fn(*ins))])
    fmax = np.abs(f0).max()
    xmax = max(np.abs(x).max(), 1.0)
    if fmax == 0:
        return 0.0
    h = 1e-6 * xmax
    k = 0.0
    for _ in range(ndir):
        v = rng.uniform(-1, 1, x.size)
        fp = np.concatenate([np.ravel(np.array(o)) for o in _outs(fn(*np.split(x + h * v, sizes)))])
        fm = np.concatenate([np.ravel(np.array(o)) for o in _outs(fn(*np.split(x - h * v, sizes)))])
        k = max(k, np.abs(fp - fm).max() / (2 * h) * xmax / fmax)
    return float(k)


def _outs(r):
    return list(r) if isinstance(r, (list, tuple)) else [r]


def check_float_vs_double(cm: CModel, robot: Robot, pts, seed: int = 0) -> CheckResult:
    res = CheckResult("float C vs CasADi double (same float-rounded inputs)", 0.0, 0.0,
                      detail="tolerance 16 n_q u (1 + kappa) of max|f|, u = 2^-24")
    rng = np.random.default_rng(seed)
    fns = functions(robot)
    rigid_fk = next(g.fn for g in fns if g.slot == "rigid_fk")
    worst_ratio = -1.0
    n = robot.n_q
    for g in fns:
        if not cm.has(g.slot):
            res.add(Mismatch(res.name, g.cname, {}, "present", "absent", np.inf, 0.0))
            res.worst, res.tol, worst_ratio = np.inf, 0.0, np.inf
            continue
        for q, qd in pts:
            ins = [np.asarray(a, np.float32).astype(float)
                   for a in _inputs(g.slot, robot, q, qd, rigid_fk)]
            ref = [np.array(o) for o in _outs(g.fn(*ins))]
            got = [np.asarray(o, float) for o in _outs(cm.call(g.slot, *ins))]
            kappa = 0.0 if g.slot == "rigid_ik" else _condition(g.fn, ins, rng)
            for k, (r, o) in enumerate(zip(ref, got)):
                r = r.reshape(o.shape)
                scale = max(np.abs(r).max(), np.finfo(float).tiny)
                err = float(np.abs(o - r).max() / scale) if np.all(np.isfinite(o)) else np.inf
                tol = 16 * n * U_FLOAT * (1 + kappa)
                ratio = err / tol
                if ratio > worst_ratio:
                    worst_ratio, res.worst, res.tol = ratio, err, tol
                if not err <= tol:
                    idx = np.unravel_index(int(np.argmax(np.abs(o - r))), o.shape)
                    res.add(Mismatch(res.name, f"{g.cname}[out {k}]",
                                     dict(zip(g.fn.name_in(), ins)), r, o, err, tol, idx))
    return res


def check_float_selftest(gen_dir: Path, robot: Robot, work: Path) -> CheckResult:
    m = robot.cname
    exe = work / f"{m}_selftest_float"
    cmd = [compiler(), *STRICT, *FLOAT_FLAGS, "-I", str(gen_dir), "-o", str(exe),
           *[str(gen_dir / f"{m}_{x}.c") for x in ("casadi", "model", "selftest")], "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    res = CheckResult("generated self-test in float", 0.0, 0.0)
    if r.returncode or r.stderr.strip():
        res.worst, res.detail = np.inf, f"build failed: {r.stderr[-500:]}"
        res.failed = 1
        return res
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600).stdout
    mm = re.search(r"^(\d+) passed, (\d+) failed$", out, re.M)
    failed = int(mm.group(2)) if mm else 1
    res.worst = float(failed)
    res.failed = failed
    res.detail = mm.group(0) if mm else "no summary line"
    return res


def run_float(robot: Robot, gen_dir: Path | None = None, n_samples: int = 20, seed: int = 0,
              on_result=None) -> list[CheckResult]:
    with tempfile.TemporaryDirectory(prefix="modelgen-check-float-") as tmp:
        if gen_dir is None:
            gen_dir = Path(tmp) / robot.cname
            folder.write(emit_planar.render(robot, real="float"), gen_dir)
        lib = build_shared(gen_dir, robot, Path(tmp) / f"lib{robot.cname}_f.so",
                           extra=FLOAT_FLAGS)
        cm = CModel(lib, robot, real="float")
        pts = list(samples(robot, n_samples, seed))
        out = []
        for res in (check_float_vs_double(cm, robot, pts, seed),
                    check_float_selftest(Path(gen_dir), robot, Path(tmp))):
            out.append(res)
            if on_result:
                on_result(res)
        return out
