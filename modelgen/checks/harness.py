"""Validation harness: the compiled C of a model against references that do not share it.

References: CasADi evaluation of the same expressions (catches codegen/compile faults),
the independent quadrature model of `numref` (catches derivation faults), central
differences (J, Jdot qd), the skew-symmetry of Mdot - 2C (Mdot by CasADi's forward-mode
derivative of M and by central differences of the compiled M), energy conservation of
free undamped motion, and for clamped-mass beams the exact frequency equation.

Finite-difference tolerances are derived per sample, never fixed: a central difference
(f(t + h) - f(t - h)) / 2h of f(t) = F(q + t v) has truncation error h^2/6 |f'''| (plus
h^4/120 |f^(5)|, negligible while h |omega| << 1) and rounding error delta / h, where
delta = n u S bounds the rounding of one evaluation of F (sums of at most n = n_q terms
per output, each of size at most S, each carrying a relative error u). f''' comes from
CasADi's forward-mode derivative of the same expression (exact up to rounding), S from
the model's magnitudes at the sample; the factor 2 covers the h^4 term and the bound on
delta. The step is h = 1e-6, shortened along directions so fast (high modes' tip
slopes) that h^2/6 |f'''| would blur the check (`_step`). So the tolerance follows the
mode count, the rates and the size of M as the error does, and a correct large model
passes while a wrong entry still stands out. The sampled states are physical on any arm
the descriptions allow (`samples`: elastic coordinates sized by energy).
"""
from __future__ import annotations

import tempfile
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from modelgen.emit import planar as codegen
from modelgen.native.build import build_shared
from modelgen.native.cabi import CModel
from modelgen.description.spec import Robot
from modelgen.planar.chain import derive
from modelgen.planar.functions import functions
from modelgen.emit import folder

from modelgen.checks.results import (  # noqa: F401  (shared with checks/forward.py)
    _SHOW, H, MAX_KEPT, U, WH, CheckResult, Mismatch, _Collector, _fmt, _rel, as_json,
    sample_torque, samples, summary)


def check_casadi(cm: CModel, robot: Robot, pts, tol=1e-12) -> CheckResult:
    col = _Collector("C vs CasADi evaluation", tol)
    fns = functions(robot)
    rigid_fk = next(g.fn for g in fns if g.slot == "rigid_fk")
    for g in fns:
        if not cm.has(g.slot):
            col.res.add(Mismatch(col.res.name, g.cname, {}, "present", "absent", np.inf, tol))
            col.ratio, col.res.worst, col.res.tol = np.inf, np.inf, tol
            continue
        for q, qd in pts:
            ins = _inputs(g.slot, robot, q, qd, rigid_fk)
            ref = g.fn(*ins)
            ref = [np.array(r) for r in (ref if isinstance(ref, (list, tuple)) else [ref])]
            got = cm.call(g.slot, *ins)
            got = list(got) if isinstance(got, tuple) else [got]
            for k, (r, o) in enumerate(zip(ref, got)):
                col.compare(f"{g.cname}[out {k}]", dict(zip(g.fn.name_in(), ins)),
                            r.reshape(np.shape(o)), o)
    return col.res


def _inputs(slot, robot, q, qd, rigid_fk):
    N = robot.n_joints
    if slot in ("fd", "fd_derivs"):
        return [q, qd, sample_torque(robot, q)]
    if slot == "rigid_ik":  # a reachable target: the rigid pose of q's joint angles
        return [np.array(rigid_fk(q[:N])).ravel(), np.array([1.0])]
    if slot.startswith("rigid_"):
        return [q[:N], qd[:N]][:2 if slot in ("rigid_jdot_qd", "rigid_coriolis") else 1]
    return [q, qd][:2 if slot in ("jdot", "jdot_qd", "coriolis", "bias", "bundle") else 1]


def check_numref(cm: CModel, robot: Robot, pts, tol=1e-10) -> CheckResult:
    from modelgen.checks.numref import NumericModel
    ref = NumericModel(robot)
    col = _Collector("C vs independent numpy quadrature model", tol)
    N = robot.n_joints
    jdot = next(g.fn for g in functions(robot) if g.slot == "jdot")
    for q, qd in pts:
        ins = {"q": q, "qd": qd}
        col.compare("fk", ins, ref.fk(q), cm.call("fk", q))
        Jq = ref.jac(q)
        col.compare("jac", ins, Jq, cm.call("jac", q))
        # Jdot qd = sum_k Jdot_k qd_k: against the size of those terms (high modes' tip
        # slope rates make them exceed |J| |qd|^2 by orders), and at least |J| |qd|^2
        # (it vanishes for a 1R angle output). CasADi's Jdot only sizes the scale here.
        terms = (np.abs(np.array(jdot(q, qd))) @ np.abs(qd)).max(initial=0.0)
        col.compare("jdot_qd", ins, ref.jdot_qd(q, qd), cm.call("jdot_qd", q, qd),
                    scale=max(np.abs(Jq).max() * np.abs(qd).max() ** 2, terms))
        Mq = ref.mass(q)
        col.compare("mass", ins, Mq, cm.call("mass", q))
        # Coriolis terms are differences of products of M-sized terms (a large tip
        # inertia gives |M| >> |h|): measure them against |M| |qd| and |M| |qd|^2.
        sc = np.abs(Mq).max() * np.abs(qd).max()
        Cq, hq = ref.coriolis(q, qd), ref.bias(q, qd)
        col.compare("coriolis", ins, Cq, cm.call("coriolis", q, qd),
                    scale=max(sc, np.abs(Cq).max()))
        col.compare("bias", ins, hq, cm.call("bias", q, qd),
                    scale=max(sc * np.abs(qd).max(), np.abs(hq).max()))
        th, thd = q[:N], qd[:N]
        rins = {"theta": th, "thetad": thd}
        col.compare("rigid_mass", rins, ref.rigid_mass(th), cm.call("rigid_mass", th))
        Mr = ref.rigid_mass(th)
        col.compare("rigid_coriolis", rins, ref.rigid_coriolis(th, thd),
                    cm.call("rigid_coriolis", th, thd),
                    scale=max(np.abs(Mr).max() * np.abs(thd).max(),
                              np.abs(ref.rigid_coriolis(th, thd)).max()))
        col.compare("rigid_jac", rins, ref.rigid_jac(th), cm.call("rigid_jac", th))
        col.compare("rigid_fk", rins, ref.rigid_fk(th), cm.call("rigid_fk", th))
        col.compare("rigid_jdot_qd", rins, ref.rigid_jdot_qd(th, thd),
                    cm.call("rigid_jdot_qd", th, thd),
                    scale=np.abs(ref.rigid_jac(th)).max() * np.abs(thd).max() ** 2)
    col.compare("K", {}, ref.K, cm.K)
    col.compare("D", {}, ref.D, cm.D)
    return col.res


def _pos(x: float) -> float:
    return x if x > 0 else 1.0


@lru_cache(maxsize=16)
def _ad(robot: Robot):
    """CasADi functions of the model's own expressions, differentiated in forward mode
    (d/dt along v is jtimes(., q, v)): d3p(q, v) = p''' along v, and
    full(q, qd) = (J''', M''', Mdot, C, M, J, Jdot) along qd. They size the finite-difference
    tolerances; Mdot is also the exact reference of the skew check."""
    dv = derive(robot)
    q, v = dv.q, dv.qd

    def dt(x, k):
        for _ in range(k):
            x = ca.jtimes(x, q, v)
        return x

    Mdot = dt(dv.M, 1)
    d3p = ca.Function("d3p", [q, v], [dt(dv.p, 3)])
    full = ca.Function("full", [q, v], [dt(dv.J, 3), dt(Mdot, 2), Mdot, dv.C, dv.M, dv.J,
                                         dt(dv.J, 1)])
    return d3p, full


def _fk_terms(J: np.ndarray, q: np.ndarray, N: int) -> tuple[float, float]:
    """(S_p, S_J): bounds on the terms summed in fk and in J at q. A position output is
    the sum of the link vectors, and link k's vector is the difference of J's joint
    columns k and k + 1 turned by 90 degrees (dp/dtheta_k = e_z x (p - o_k)); an angle
    output sums theta_k and the tip slopes J_k q_k; an elastic coordinate adds
    deflections and slopes of size J_k q_k. Hence S_p = 3 sum_k max|J_k| a_k with
    a_k = max(1, |q_k|) for joints and |q_k| for elastic coordinates, and for J, whose
    columns are such sums themselves, S_J = 3 sum_k max|J_k| max(1, |q_k|)."""
    c = np.abs(J).max(axis=0, initial=0.0)
    a = np.abs(q)
    S_J = 3.0 * float(np.sum(c * np.maximum(1.0, a)))
    S_p = 3.0 * float(np.sum(c[:N] * np.maximum(1.0, a[:N])) + np.sum(c[N:] * a[N:]))
    return S_p, S_J


def _step(d3: float, S: float, d1: float, h: float = H) -> float:
    """h, or less where the direction is fast. A term a cos(omega t) has |f'| = a omega
    and |f'''| = a omega^3, so omega is taken as the larger of (max|f'''| / S)^(1/3) (S
    bounds the terms) and (max|f'''| / d1)^(1/2) (d1 = max|f'|); h <= WH / omega keeps
    the truncation below WH^2/6 = 1.7e-9 of the terms while the rounding n u / WH stays
    ~1e-10. The highest mode of the 4x8-mode test arm turns its tip by 2.5e3 rad per unit
    coordinate: along that e_j, h = 1e-6 alone would resolve only 1e-6."""
    w = max(np.cbrt(d3 / S) if S > 0 else 0.0, np.sqrt(d3 / d1) if d1 > 0 else 0.0)
    return min(h, WH / w) if w > 0 and np.isfinite(w) else h


FD_DETAIL = ("h = min({h:g}, 1e-4 / omega), omega by _step; tolerance = "
             "2 (h^2/6 max|f'''| + delta/h) + delta per sample (J: per column), f''' by "
             "CasADi forward AD, delta = n u S = {n} u S, S = 3 sum_k max|J_k| a_k (_fk_terms); "
             "relative to |J|, |J| |qd|, |J| |qd|^2")


def check_finite_differences(cm: CModel, robot: Robot, pts, h: float = H) -> CheckResult:
    """J and Jdot (and Jdot qd) of the C against central differences of the C's fk and J.

    Column j of J is (fk(q + h e_j) - fk(q - h e_j)) / 2h, off by at most
    h^2/6 max|d3p/dq_j^3| + delta_p/h; Jdot is the central difference of J along qd, off
    by h^2/6 max|J'''| + delta_J/h (J''' the third time derivative along qd), and Jdot qd
    by that times sum |qd|. delta = n u S is the rounding of one evaluation of fk or J
    (module doc, `_fk_terms`); each step is h or less (`_step`)."""
    n, no = robot.n_q, robot.n_out
    d3p, full = _ad(robot)
    col = _Collector("J and Jdot qd vs central differences", 0.0,
                     FD_DETAIL.format(h=h, n=n))
    fk = lambda x: np.asarray(cm.call("fk", x), float).reshape(no)
    jac = lambda x: np.asarray(cm.call("jac", x), float).reshape(no, n)
    for q, qd in pts:
        ins = {"q": q, "qd": qd}
        J3, _, _, _, _, Jref, Jd_ad = (np.array(x) for x in full(q, qd))
        Jref = Jref.reshape(no, n)
        sJ = _pos(np.abs(Jref).max(initial=0.0))
        S_p, S_J = _fk_terms(Jref, q, robot.n_joints)
        dp, dJ = n * U * S_p, n * U * S_J      # rounding of one evaluation of fk, of J
        Jfd, TJ = np.zeros((no, n)), np.zeros((no, n))
        for j, e in enumerate(np.eye(n)):
            d3 = np.abs(np.array(d3p(q, e))).max(initial=0.0)
            hj = _step(d3, S_p, np.abs(Jref[:, j]).max(initial=0.0), h)
            Jfd[:, j] = (fk(q + hj * e) - fk(q - hj * e)) / (2 * hj)
            TJ[:, j] = 2 * (hj * hj / 6 * d3 + dp / hj) + dJ
        col.compare("jac", ins, Jfd, jac(q), tol=TJ / sJ, scale=sJ)

        d3 = np.abs(J3).max(initial=0.0)
        hd = _step(d3, S_J, np.abs(Jd_ad).max(initial=0.0), h)
        Jd_fd = (jac(q + hd * qd) - jac(q - hd * qd)) / (2 * hd)
        aq = np.abs(qd)
        sJd = _pos(max(sJ * aq.max(initial=0.0), np.abs(Jd_fd).max(initial=0.0)))
        TJd = 2 * (hd * hd / 6 * d3 + dJ / hd) + n * U * sJd
        col.compare("jdot", ins, Jd_fd, np.asarray(cm.call("jdot", q, qd)).reshape(no, n),
                    tol=TJd / sJd, scale=sJd)
        v = Jd_fd @ qd
        sv = _pos(max(sJ * aq.max(initial=0.0) ** 2, np.abs(v).max(initial=0.0)))
        col.compare("jdot_qd", ins, v, cm.call("jdot_qd", q, qd),
                    tol=(TJd * aq.sum() + n * U * sv) / sv, scale=sv)
    return col.res


SKEW_EXACT = ("tolerance 12 n u = 12 * {n} u relative to S_C = max(|Mdot|, |C|, |M| |qd|): "
              "rounding only")
SKEW_FD = ("h = min({h:g}, 1e-4 / omega), omega by _step; tolerance "
           "2 (2 e_M + 4 n u S_C) per sample, e_M = h^2/6 max|M'''| + n u |M| / h, M''' by "
           "CasADi forward AD, n = {n}; relative to S_C = max(|Mdot|, |C|, |M| |qd|)")


def check_skew(cm: CModel, robot: Robot, pts, h: float = H) -> list[CheckResult]:
    """Mdot - 2C skew-symmetric, for the C's Coriolis matrix (the Christoffel matrix built
    from the mass integrals, not by differentiating M), two ways:

    * Mdot exact, by CasADi's forward-mode derivative of the same M expression: only
      rounding separates S + S^T = 2 Mdot - 2 (C + C^T) from 0, at most 2 + 4 times the
      rounding n u S_C of one entry (S_C bounds the terms of C and Mdot); safety 2.
    * Mdot by central differences of the compiled M along qd (independent of CasADi's
      derivative): each entry is off by at most e_M = h^2/6 max|M'''| + delta_M/h with
      delta_M = n u |M| (the terms of M_ij are bounded by sqrt(M_ii M_jj) <= |M|, since
      every mass integral matrix is positive semidefinite); S + S^T is off by 2 e_M plus
      4 roundings of C; safety 2. The step is h or less (`_step`).
    """
    n = robot.n_q
    _, full = _ad(robot)
    exact = _Collector("Mdot - 2C skew-symmetric (Mdot by CasADi AD of M)", 12 * n * U,
                       SKEW_EXACT.format(n=n))
    fd = _Collector("Mdot - 2C skew-symmetric (Mdot by central differences)", 0.0,
                    SKEW_FD.format(h=h, n=n))
    for q, qd in pts:
        ins = {"q": q, "qd": qd}
        _, M3, Mdot, Cref, Mref = (np.array(x) for x in full(q, qd)[:5])
        C = np.asarray(cm.call("coriolis", q, qd), float).reshape(n, n)
        sM = np.abs(Mref).max()
        sC = _pos(max(np.abs(Mdot).max(), np.abs(Cref).max(),
                      sM * np.abs(qd).max(initial=0.0)))
        S = Mdot - 2 * C
        exact.compare("coriolis", ins, -S.T, S, tol=12 * n * U, scale=sC)
        d3 = np.abs(M3).max()
        hs = _step(d3, sM, np.abs(Mdot).max(), h)
        Md = (np.asarray(cm.call("mass", q + hs * qd), float).reshape(n, n)
              - np.asarray(cm.call("mass", q - hs * qd), float).reshape(n, n)) / (2 * hs)
        eM = hs * hs / 6 * d3 + n * U * sM / hs
        S = Md - 2 * C
        fd.compare("coriolis", ins, -S.T, S, tol=2 * (2 * eM + 4 * n * U * sC) / sC,
                   scale=sC)
    return [exact.res, fd.res]


def check_energy(cm: CModel, robot: Robot, seconds=3.0, max_steps=40000, tol=1e-6,
                 seed=1) -> CheckResult:
    """Free undamped motion (tau = 0, D = 0): total energy must stay constant.

    The robot starts undeformed with random joint rates and small elastic rates (a lone
    spinning link would never bend otherwise). RK4 damps a mode of frequency w by
    (w h)^6 / 72 of its energy per step: steps of 0.02/omega_max keep that below 1e-12, so
    even 40000 steps with all the energy in the top mode stay below tol / 20.
    """
    rng = np.random.default_rng(seed)
    N, n = robot.n_joints, robot.n_q
    K = cm.K
    q = np.concatenate([rng.uniform(-1, 1, N), np.zeros(n - N)])
    qd = np.concatenate([rng.uniform(-1, 1, N), rng.uniform(-0.05, 0.05, n - N)])
    Li = np.linalg.inv(np.linalg.cholesky(cm.call("mass", q)))
    wmax = np.sqrt(max(np.linalg.eigvalsh(Li @ K @ Li.T).max(), 1.0))
    h = min(1e-3, 0.02 / wmax)
    steps = int(min(max_steps, np.ceil(seconds / h)))

    def f(q, qd):
        M, hb = cm.call("bundle", q, qd)[:2]
        return qd, np.linalg.solve(M, -hb - K @ q)

    # gravity's potential V_g from the independent model (numref), so the check also
    # tests that the generated h holds exactly dV_g/dq; its zero is arbitrary (the base),
    # so the drift is taken relative to T + 1/2 q^T K q + |V_g| at the start
    Vg = (lambda q: 0.0)
    if robot.gravity is not None:
        from modelgen.checks.numref import NumericModel
        ref = NumericModel(robot)
        Vg = lambda q: ref.potential_energy(q) - 0.5 * q @ ref.K @ q

    def energy(q, qd):
        return 0.5 * qd @ cm.call("mass", q) @ qd + 0.5 * q @ K @ q + Vg(q)

    E0 = energy(q, qd)
    Escale = abs(E0) if robot.gravity is None else abs(E0 - Vg(q)) + abs(Vg(q))
    for _ in range(steps):  # classical RK4
        k1 = f(q, qd)
        k2 = f(q + h / 2 * k1[0], qd + h / 2 * k1[1])
        k3 = f(q + h / 2 * k2[0], qd + h / 2 * k2[1])
        k4 = f(q + h * k3[0], qd + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    E1 = energy(q, qd)
    worst = abs(E1 - E0) / Escale
    res = CheckResult("energy conservation, free undamped motion", worst, tol,
                      f"{steps * h:.3g} s in {steps} RK4 steps of {h:.3g} s "
                      f"(highest frequency {wmax:.4g} rad/s), E0 = {E0:.6g} J, "
                      f"elastic energy at the end {0.5 * q @ K @ q:.3g} J")
    if not worst <= tol:
        res.add(Mismatch(res.name, "bundle", {"t": steps * h}, E0, E1, worst, tol))
    return res


def is_clamped_mass_beam(robot: Robot) -> bool:
    b = robot.bodies[0]
    return (robot.n_joints == 1 and b.arm is not None and robot.n_elastic > 0
            and b.hub.length == 0 and b.tip is not None and b.tip.com == 0
            and b.tip.length == 0 and robot.payload is None)


def check_clamped_frequencies(cm: CModel, robot: Robot) -> CheckResult:
    """Locked-joint frequencies from the compiled M against the exact frequency equation;
    the first ceil(k/2) modes must be within 2 % (the Table 2.1 convergence pattern)."""
    from modelgen.checks.exact import clamped_mass_frequencies
    b = robot.bodies[0]
    N = robot.n_joints
    M = cm.call("mass", np.zeros(robot.n_q))[N:, N:]
    K = cm.K[N:, N:]
    Li = np.linalg.inv(np.linalg.cholesky(M))
    w = np.sqrt(np.sort(np.linalg.eigvalsh(Li @ K @ Li.T)))
    k = len(w)
    exact = clamped_mass_frequencies(b.arm.length, b.arm.mass / b.arm.length, b.arm.EI,
                                     b.tip.mass, b.tip.inertia, k)
    err = (w - exact) / exact
    m = (k + 1) // 2
    tol = 0.02
    rows = ", ".join(f"{i + 1}: {100 * e:.3g} %" for i, e in enumerate(err))
    res = CheckResult("clamped-mass frequencies vs exact equation", float(np.abs(err[:m]).max()),
                      tol, f"errors per mode: {rows}")
    for i in range(m):
        if not abs(err[i]) <= tol:
            res.add(Mismatch(res.name, f"mode {i + 1}", {}, exact[i], w[i], abs(err[i]), tol))
    return res


def _forward_checks(cm: CModel, robot: Robot, pts) -> list[CheckResult]:
    from modelgen.checks.forward import checks   # fd and fd_derivs (checks/forward.py)
    return checks(cm, robot, pts)


def run_checks(cm: CModel, robot: Robot, n_samples: int = 20, seed: int = 0,
               energy_seconds: float = 3.0, energy_steps: int = 40000,
               on_result=None) -> list[CheckResult]:
    """Every check on an already compiled and loaded model. `on_result(result)`, if given,
    is called as each check finishes (the CLI prints it then, not at the end)."""
    pts = list(samples(robot, n_samples, seed))
    steps = [lambda: [check_casadi(cm, robot, pts)], lambda: [check_numref(cm, robot, pts)],
             lambda: [check_finite_differences(cm, robot, pts)],
             lambda: list(check_skew(cm, robot, pts)),
             lambda: [check_energy(cm, robot, energy_seconds, max_steps=energy_steps)],
             lambda: _forward_checks(cm, robot, pts)]
    if is_clamped_mass_beam(robot):
        steps.append(lambda: [check_clamped_frequencies(cm, robot)])
    results = []
    for step in steps:
        for res in step():
            results.append(res)
            if on_result:
                on_result(res)
    return results


def run(robot: Robot, gen_dir: Path | None = None, n_samples: int = 20, seed: int = 0,
        energy_seconds: float = 3.0, cflags=("-O2",), energy_steps: int = 40000,
        on_result=None) -> list[CheckResult]:
    """Generate (unless gen_dir is given), compile (with `cflags` besides the strict
    ones), load, and run every check."""
    with tempfile.TemporaryDirectory(prefix="modelgen-check-") as tmp:
        if gen_dir is None:
            gen_dir = Path(tmp) / robot.cname
            folder.write(codegen.render(robot), gen_dir)
        lib = build_shared(gen_dir, robot, Path(tmp) / f"lib{robot.cname}.so", extra=cflags)
        return run_checks(CModel(lib, robot), robot, n_samples, seed, energy_seconds,
                          energy_steps, on_result)
