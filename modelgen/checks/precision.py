"""`modelgen check --real float`: the single-precision build against double references.

1. Every generated function in float (the folder of `generate --real float`, compiled
   with -DMG_REAL_FLOAT -Wdouble-promotion -Wfloat-conversion, called through its
   descriptor with float arrays) against CasADi's double evaluation of the same
   expressions at the same, float-rounded, inputs. So only the rounding inside the float
   evaluation is measured, and the tolerance follows from it by a running error analysis
   of the very expression graph that was emitted as C (`rounding_scale`): every
   operation w of the graph rounds its result with relative error at most rho u (u =
   2^-24, float's unit round-off; rho = 1 for + - * / sqrt, 2 for libm calls, which are
   within one ulp, 0 for exact ones such as negation, fabs, fmin), a literal is rounded
   once, and each rounding reaches output k through the partial derivative of f_k with
   respect to w. To first order |float - double| <= u S_k, with
   S_k = sum_w rho_w |df_k/dw| |w| (w over operations and inexact literals):
   the size of the terms that are rounded and summed into f_k, not the size of f_k,
   so an output that is ~0 by cancellation (a Jdot qd that vanishes identically) keeps
   the size of what cancels. The check demands error <= 2 u S_k (factor 2 for the
   second-order terms and the double reference's own rounding); the error printed is
   |float - double| / S_k, the tolerance 2 u.
2. The generated self-test of the float folder, compiled and run: its own tolerances are
   those of the double self-test scaled by FLT_EPSILON / DBL_EPSILON (modelgen.emit.precision).
   Its result reports the worst error/tolerance over its checks.
"""
from __future__ import annotations

import re
import subprocess
import tempfile
from functools import lru_cache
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
TOL_FACTOR = 2.0      # error <= TOL_FACTOR u S_k
DETAIL = ("error |float - double| / S, S = sum over the graph's operations of "
          "rho |df/dw| |w| (running error analysis), tolerance 2 u, u = 2^-24")


def _rho() -> dict:
    """Rounding of each CasADi operation in float C, in units of u (absent: 2)."""
    import casadi as ca
    exact = ("NEG", "FABS", "SIGN", "FMIN", "FMAX", "TWICE", "LT", "LE", "EQ", "NE", "NOT",
             "AND", "OR", "IF_ELSE_ZERO", "FLOOR", "CEIL", "COPYSIGN", "ASSIGN", "INPUT")
    rounded = ("ADD", "SUB", "MUL", "DIV", "INV", "SQ", "SQRT", "FMOD")
    rho = {getattr(ca, "OP_" + n): 0.0 for n in exact if hasattr(ca, "OP_" + n)}
    rho.update({getattr(ca, "OP_" + n): 1.0 for n in rounded if hasattr(ca, "OP_" + n)})
    return rho


@lru_cache(maxsize=None)
def _template(op: int, arity: int):
    """w = op(a[, b]) and its partial derivatives, as a CasADi function of scalars."""
    import casadi as ca
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    w = ca.SX.unary(op, a) if arity == 1 else ca.SX.binary(op, a, b)
    args = [a] if arity == 1 else [a, b]
    return ca.Function(f"op{op}", args, [w, *[ca.jacobian(w, x) for x in args]])


def rounding_scale(fn):
    """S_k of every output of the SX function fn (see the module docstring), as a CasADi
    function with fn's inputs and outputs: replays fn's algorithm instruction by
    instruction, carrying each value w with its first-order rounding bound E_w / u:
    E_w = sum_args |dw/da| E_a + rho u |w|, E = u |c| for a literal c not exact in
    float (0 if exact), 0 for an input (the inputs are the same float numbers on both sides)."""
    import casadi as ca
    rho = _rho()
    ins = fn.sx_in()
    val, err = {}, {}
    outs = [[ca.SX(0)] * fn.sparsity_out(i).nnz() for i in range(fn.n_out())]
    for k in range(fn.n_instructions()):
        op, i_in, i_out = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            val[i_out[0]], err[i_out[0]] = ins[i_in[0]].nz[i_in[1]], ca.SX(0)
        elif op == ca.OP_OUTPUT:
            outs[i_out[0]][i_out[1]] = err[i_in[0]]
        elif op == ca.OP_CONST:
            c = fn.instruction_constant(k)
            val[i_out[0]] = ca.SX(c)
            # a literal not exact in float is rounded once (to within u |c|; from its
            # decimal form, not via double, so not necessarily to float(c))
            e = abs(c) if np.isfinite(c) and float(np.float32(c)) != c else 0.0
            err[i_out[0]] = ca.SX(e)
        else:
            args = [val[i] for i in i_in]
            res = _template(op, len(args))(*args)
            w, ds = res[0], res[1:]
            e = rho.get(op, 2.0) * ca.fabs(w)
            for d, i in zip(ds, i_in):
                # if_else_zero: an exact input (E = 0) adds 0 even where dw/da is inf
                e = e + ca.if_else(err[i] != 0, ca.fabs(d) * err[i], 0)
            val[i_out[0]], err[i_out[0]] = w, e
    return ca.Function(fn.name() + "_rounding", ins,
                       [ca.SX(fn.sparsity_out(i), ca.vertcat(*o) if o else ca.SX(0, 1))
                        for i, o in enumerate(outs)])


def _outs(r):
    return list(r) if isinstance(r, (list, tuple)) else [r]


def _compare(res: CheckResult, state: list, label: str, ins: dict, r, o, s) -> None:
    """One output: entries' error |o - r| / S against TOL_FACTOR u (S = 0: exact)."""
    diff = np.abs(o - r)
    if not np.all(np.isfinite(o)) or not np.all(np.isfinite(s)):
        rel = np.full(o.shape, np.inf)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(s > 0, diff / np.where(s > 0, s, 1.0),
                           np.where(diff > 0, np.inf, 0.0))
    tol = TOL_FACTOR * U_FLOAT
    idx = np.unravel_index(int(np.argmax(rel)), rel.shape) if rel.size else ()
    err = float(rel[idx]) if rel.size else 0.0
    if err / tol > state[0]:
        state[0], res.worst, res.tol = err / tol, err, tol
    if not err <= tol:
        res.add(Mismatch(res.name, label, ins, r, o, err, tol, idx))


def check_float_vs_double(cm: CModel, robot: Robot, pts, seed: int = 0) -> CheckResult:
    res = CheckResult("float C vs CasADi double (same float-rounded inputs)", 0.0, 0.0,
                      detail=DETAIL)
    fns = functions(robot)
    rigid_fk = next(g.fn for g in fns if g.slot == "rigid_fk")
    state = [-1.0]
    for g in fns:
        if not cm.has(g.slot):
            res.add(Mismatch(res.name, g.cname, {}, "present", "absent", np.inf, 0.0))
            res.worst, res.tol, state[0] = np.inf, 0.0, np.inf
            continue
        scale = rounding_scale(g.fn)
        for q, qd in pts:
            ins = [np.asarray(a, np.float32).astype(float)
                   for a in _inputs(g.slot, robot, q, qd, rigid_fk)]
            ref = [np.array(o) for o in _outs(g.fn(*ins))]
            sk = [np.array(o) for o in _outs(scale(*ins))]
            got = [np.asarray(o, float) for o in _outs(cm.call(g.slot, *ins))]
            for k, (r, s, o) in enumerate(zip(ref, sk, got)):
                _compare(res, state, f"{g.cname}[out {k}]", dict(zip(g.fn.name_in(), ins)),
                         r.reshape(o.shape), o, s.reshape(o.shape))
    return res


_SELFTEST_LINE = re.compile(r"^(.*?)\s+(ok|FAIL)\s+\(error (\S+), tolerance (\S+)\)", re.M)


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
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)
    out = run.stdout
    mm = re.search(r"^(\d+) passed, (\d+) failed$", out, re.M)
    lines = _SELFTEST_LINE.findall(out)
    # worst and tolerance of the self-test check with the largest error/tolerance
    # (an error > 0 against tolerance 0 counts as inf; a FAIL line at least as 1+)
    best, worst_name = -1.0, ""
    for name, verdict, e, t in lines:
        e, t = float(e), float(t)
        ratio = 0.0 if e == 0 else (e / t if t > 0 else np.inf)
        if verdict == "FAIL":
            ratio = max(ratio, np.nextafter(1.0, 2.0))
        if ratio > best:
            best, worst_name, res.worst, res.tol = ratio, name.strip(), e, t
    failed = int(mm.group(2)) if mm else 1
    failed = max(failed, sum(v == "FAIL" for _, v, _, _ in lines))
    if run.returncode and not failed:
        failed = 1
    if failed:
        res.failed = failed
        if not res.worst > res.tol:
            res.worst, res.tol = np.inf, 0.0
    summary = mm.group(0) if mm else f"no summary line (exit status {run.returncode})"
    res.detail = summary + (f"; worst: {worst_name}" if worst_name else "")
    return res


def _arm_inputs(slot: str, q, qd, qdd, s):
    """The inputs of a rigid arm's function at one sample (checks.spatial's conventions:
    the forward dynamics at the torque of checks.spatial.sample_torque)."""
    from modelgen.checks.spatial import sample_torque
    tau = sample_torque(None, q, qdd)
    return {"mass": [q], "bias": [q, qd], "gravity_torque": [q], "nle": [q, qd],
            "id": [q, qd, qdd], "fk": [q], "jac": [q], "mass_s": [q, s], "nle_s": [q, qd, s],
            "fd": [q, qd, tau], "fd_derivs": [q, qd, tau]}[slot]


def check_arm_float_vs_double(cm, arm, pts, seed: int = 0) -> CheckResult:
    """A rigid arm's float C against CasADi's double evaluation at the same float-rounded
    inputs, every output entry within 2 u S_k (rounding_scale; as for planar models). fd
    and fd_derivs factorise M = L diag(d) L^T inside the expression graph, so the
    factorisation's rounding is part of S_k."""
    from modelgen.spatial.model import functions as arm_functions
    res = CheckResult("float C vs CasADi double (same float-rounded inputs)", 0.0, 0.0,
                      detail=DETAIL)
    rng = np.random.default_rng(seed)
    state = [-1.0]
    for g in arm_functions(arm):
        if not cm.has(g.slot):
            res.add(Mismatch(res.name, g.cname, {}, "present", "absent", np.inf, 0.0))
            res.worst, res.tol, state[0] = np.inf, 0.0, np.inf
            continue
        scale = rounding_scale(g.fn)
        for q, qd, qdd in pts:
            s = rng.uniform(0.5, 1.5, arm.n)
            ins = [np.asarray(a, np.float32).astype(float)
                   for a in _arm_inputs(g.slot, q, qd, qdd, s)]
            ref = [np.array(o) for o in _outs(g.fn(*ins))]
            sk = [np.array(o) for o in _outs(scale(*ins))]
            got = _outs(cm.call(g.slot, *ins))
            for k, (r, sc, o) in enumerate(zip(ref, sk, got)):
                o = np.asarray(o, float)
                if r.size == o.size:
                    r, sc = r.reshape(o.shape, order="F"), sc.reshape(o.shape, order="F")
                else:   # shape mismatch: fails as not finite-comparable
                    o = np.full(r.shape, np.inf)
                _compare(res, state, f"{g.cname}[out {k}]", dict(zip(g.fn.name_in(), ins)),
                         r, o, sc)
    return res


def run_float(robot, gen_dir: Path | None = None, n_samples: int = 20, seed: int = 0,
              on_result=None) -> list[CheckResult]:
    """`modelgen check ROBOT --real float`: the float folder's functions against CasADi
    double (check_float_vs_double, or check_arm_float_vs_double for URDF arms) and its
    self-test compiled in float."""
    from modelgen.description.urdf import RigidArm
    if isinstance(robot, RigidArm):
        from modelgen.checks.spatial import samples as sample_points
        from modelgen.emit import spatial as emit
        from modelgen.native.cabi import RigidCModel as Model
        check = check_arm_float_vs_double
    else:
        sample_points, emit, Model, check = samples, emit_planar, CModel, check_float_vs_double
    with tempfile.TemporaryDirectory(prefix="modelgen-check-float-") as tmp:
        if gen_dir is None:
            gen_dir = Path(tmp) / robot.cname
            folder.write(emit.render(robot, real="float"), gen_dir)
        lib = build_shared(gen_dir, robot, Path(tmp) / f"lib{robot.cname}_f.so",
                           extra=FLOAT_FLAGS)
        cm = Model(lib, robot, real="float")
        pts = list(sample_points(robot, n_samples, seed))
        out = []
        for res in (check(cm, robot, pts, seed),
                    check_float_selftest(Path(gen_dir), robot, Path(tmp))):
            out.append(res)
            if on_result:
                on_result(res)
        return out
