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


def _arm_inputs(slot: str, q, qd, qdd, s):
    """The inputs of a rigid arm's function at one sample (checks.spatial's conventions:
    the forward dynamics at the torque of checks.spatial.sample_torque)."""
    from modelgen.checks.spatial import sample_torque
    tau = sample_torque(None, q, qdd)
    return {"mass": [q], "bias": [q, qd], "gravity_torque": [q], "nle": [q, qd],
            "id": [q, qd, qdd], "fk": [q], "jac": [q], "mass_s": [q, s], "nle_s": [q, qd, s],
            "fd": [q, qd, tau], "fd_derivs": [q, qd, tau]}[slot]


def _condition_outputs(fn, ins, rng, ndir: int = 4) -> list[float]:
    """_condition per output of fn: max over random directions v of |f_k'(x) v| |x| /
    |f_k(x)| (max norms), each output k against its own size."""
    x = np.concatenate([np.ravel(a) for a in ins])
    sizes = np.cumsum([np.size(a) for a in ins])[:-1]
    f0 = [np.ravel(np.array(o)) for o in _outs(fn(*ins))]
    xmax = max(np.abs(x).max(), 1.0)
    h = 1e-6 * xmax
    k = [0.0] * len(f0)
    for _ in range(ndir):
        v = rng.uniform(-1, 1, x.size)
        fp = _outs(fn(*np.split(x + h * v, sizes)))
        fm = _outs(fn(*np.split(x - h * v, sizes)))
        for i, (a, b, c) in enumerate(zip(fp, fm, f0)):
            fmax = np.abs(c).max()
            if fmax > 0:
                d = np.abs(np.ravel(np.array(a)) - np.ravel(np.array(b))).max() / (2 * h)
                k[i] = max(k[i], float(d * xmax / fmax))
    return k


def check_arm_float_vs_double(cm, arm, pts, seed: int = 0) -> CheckResult:
    """A rigid arm's float C against CasADi's double evaluation at the same float-rounded
    inputs. Per output k: error relative to max|f_k| below 16 n u (1 + kappa_k), kappa_k
    the output's condition (as for planar models); for fd and fd_derivs, which solve with
    M = L diag(d) L^T, plus kappa_inf(M): the factorisation's backward error (|dM| of
    order n u |M|) is not a perturbation of the inputs, and reaches the solution times
    cond(M)."""
    from modelgen.spatial.model import functions as arm_functions
    res = CheckResult("float C vs CasADi double (same float-rounded inputs)", 0.0, 0.0,
                      detail="tolerance 16 n u (1 + kappa [+ kappa_inf(M) for fd]) of "
                             "max|f|, u = 2^-24")
    rng = np.random.default_rng(seed)
    fns = arm_functions(arm)
    mass = next(g.fn for g in fns if g.slot == "mass")
    worst_ratio, n = -1.0, arm.n
    for g in fns:
        if not cm.has(g.slot):
            res.add(Mismatch(res.name, g.cname, {}, "present", "absent", np.inf, 0.0))
            res.worst, res.tol, worst_ratio = np.inf, 0.0, np.inf
            continue
        for q, qd, qdd in pts:
            s = rng.uniform(0.5, 1.5, n)
            ins = [np.asarray(a, np.float32).astype(float)
                   for a in _arm_inputs(g.slot, q, qd, qdd, s)]
            ref = [np.array(o) for o in _outs(g.fn(*ins))]
            got = _outs(cm.call(g.slot, *ins))
            kap = _condition_outputs(g.fn, ins, rng)
            if g.slot in ("fd", "fd_derivs"):
                kap = [k + float(np.linalg.cond(np.array(mass(ins[0])), np.inf)) for k in kap]
            for k, (r, o) in enumerate(zip(ref, got)):
                o = np.asarray(o, float)
                r = r.reshape(o.shape, order="F") if r.size == o.size else r
                scale = max(np.abs(r).max(), np.finfo(float).tiny)
                err = float(np.abs(o - r).max() / scale) if np.all(np.isfinite(o)) else np.inf
                tol = 16 * n * U_FLOAT * (1 + kap[k])
                ratio = err / tol
                if ratio > worst_ratio:
                    worst_ratio, res.worst, res.tol = ratio, err, tol
                if not err <= tol:
                    idx = np.unravel_index(int(np.argmax(np.abs(o - r))), o.shape)
                    res.add(Mismatch(res.name, f"{g.cname}[out {k}]",
                                     dict(zip(g.fn.name_in(), ins)), r, o, err, tol, idx))
    return res


def run_float_arm(arm, gen_dir: Path | None = None, n_samples: int = 20, seed: int = 0,
                  on_result=None) -> list[CheckResult]:
    """`modelgen check ARM.urdf --real float`: the float folder's functions against
    CasADi double (check_arm_float_vs_double) and its self-test compiled in float."""
    from modelgen.checks.spatial import samples as arm_samples
    from modelgen.emit import spatial as emit_spatial
    from modelgen.native.cabi import RigidCModel
    with tempfile.TemporaryDirectory(prefix="modelgen-check-float-") as tmp:
        if gen_dir is None:
            gen_dir = Path(tmp) / arm.cname
            folder.write(emit_spatial.render(arm, real="float"), gen_dir)
        lib = build_shared(gen_dir, arm, Path(tmp) / f"lib{arm.cname}_f.so", extra=FLOAT_FLAGS)
        cm = RigidCModel(lib, arm, real="float")
        pts = list(arm_samples(arm, n_samples, seed))
        out = []
        for res in (check_arm_float_vs_double(cm, arm, pts, seed),
                    check_float_selftest(Path(gen_dir), arm, Path(tmp))):
            out.append(res)
            if on_result:
                on_result(res)
        return out


def run_float(robot: Robot, gen_dir: Path | None = None, n_samples: int = 20, seed: int = 0,
              on_result=None) -> list[CheckResult]:
    from modelgen.description.urdf import RigidArm
    if isinstance(robot, RigidArm):
        return run_float_arm(robot, gen_dir, n_samples, seed, on_result)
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
