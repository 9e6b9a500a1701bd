"""`modelgen check` for three-dimensional arms with flexible links: the generated C
(an `mg_model` folder, modelgen.emit.spatial.render_flexible) against CasADi, against
the independent numpy model of `checks.flexref`, and its equivalent rigid robot against
Pinocchio on the URDF with each beam's rigid mass distribution."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from modelgen.checks.results import CheckResult, _Collector
from modelgen.emit import folder
from modelgen.emit.spatial import flexible_functions, render_flexible
from modelgen.native.build import build_shared
from modelgen.native.cabi import CModel
from modelgen.spatial.flexible import stiffness_damping


def samples(arm, count: int, seed: int = 0):
    """Random (q, qd): joints over the circle at up to 2 rad/s; each elastic coordinate
    carries at most the energy E = 1/2 (2 rad/s)^2 max_i M_ii of the joint motion
    (1/2 K_jj q_j^2 <= E, 1/2 M_jj qd_j^2 <= E at q_e = 0), within |q_j| <= 0.02,
    |qd_j| <= 1 (as the planar checks' samples)."""
    rng = np.random.default_rng(seed)
    N, n = arm.n_joints, arm.n_q
    mass = next(g.fn for g in flexible_functions(arm) if g.slot == "mass")
    Kd = np.diag(stiffness_damping(arm)[0])[N:]
    for _ in range(count):
        th, ue = rng.uniform(-np.pi, np.pi, N), rng.uniform(-1, 1, n - N)
        thd, ude = rng.uniform(-2, 2, N), rng.uniform(-1, 1, n - N)
        qa, qda = np.full(n - N, 0.02), np.ones(n - N)
        if n > N:
            Md = np.diag(np.array(mass(np.concatenate([th, np.zeros(n - N)]))))
            E = 0.5 * 4.0 * Md[:N].max()
            qa = np.minimum(qa, np.sqrt(2 * E / Kd))
            qda = np.minimum(qda, np.sqrt(2 * E / Md[N:]))
        yield np.concatenate([th, qa * ue]), np.concatenate([thd, qda * ude])


def _torque(arm, M):
    """Joint torques giving accelerations of a few rad/s^2: 5 M_ii sin(i + 1)."""
    N = arm.n_joints
    return np.array([5.0 * M[i, i] * np.sin(i + 1.0) for i in range(N)])


def _inputs(slot, arm, q, qd, M):
    N = arm.n_joints
    if slot in ("fd", "fd_derivs"):
        return [q, qd, _torque(arm, M)]
    if slot.startswith("rigid_"):
        return [q[:N], qd[:N]][:2 if slot in ("rigid_jdot_qd", "rigid_coriolis") else 1]
    return [q, qd][:2 if slot in ("jdot", "jdot_qd", "coriolis", "bias", "bundle") else 1]


def check_casadi(cm, arm, pts, tol=1e-12) -> CheckResult:
    col = _Collector("C vs CasADi evaluation", tol)
    fns = flexible_functions(arm)
    mass = next(g.fn for g in fns if g.slot == "mass")
    for g in fns:
        for q, qd in pts:
            ins = _inputs(g.slot, arm, q, qd, np.array(mass(q)))
            ref = g.fn(*ins)
            ref = [np.array(r) for r in (ref if isinstance(ref, (list, tuple)) else [ref])]
            got = cm.call(g.slot, *ins)
            got = list(got) if isinstance(got, tuple) else [got]
            for k, (r, o) in enumerate(zip(ref, got)):
                col.compare(f"{g.cname}[out {k}]", dict(zip(g.fn.name_in(), ins)),
                            r.reshape(np.shape(o)), o)
    return col.res


def check_reference(cm, arm, pts, tol=1e-10) -> CheckResult:
    """Against checks.flexref (numpy, recursive geometric Jacobians, complex-step time
    derivatives), and its Lagrange bias against the C's (Kane) bias."""
    from modelgen.checks.flexref import FlexReference
    ref = FlexReference(arm)
    col = _Collector("C vs independent numpy model (checks/flexref.py)", tol)
    N = arm.n_joints
    for q, qd in pts:
        ins = {"q": q, "qd": qd}
        col.compare("fk", ins, ref.fk(q), cm.call("fk", q))
        Jq = ref.jac(q)
        col.compare("jac", ins, Jq, cm.call("jac", q))
        col.compare("jdot_qd", ins, ref.jdot_qd(q, qd), cm.call("jdot_qd", q, qd),
                    scale=max(np.abs(Jq).max() * np.abs(qd).max() ** 2,
                              np.abs(ref.jdot_qd(q, qd)).max()))
        Mq = ref.mass(q)
        col.compare("mass", ins, Mq, cm.call("mass", q))
        sc = np.abs(Mq).max() * np.abs(qd).max()
        Cq, hq, gq = ref.coriolis(q, qd), ref.bias(q, qd), ref.gravity_force(q)
        col.compare("coriolis", ins, Cq, cm.call("coriolis", q, qd),
                    scale=max(sc, np.abs(Cq).max()))
        hs = max(sc * np.abs(qd).max(), np.abs(hq).max(), np.abs(gq).max())
        col.compare("bias", ins, hq, cm.call("bias", q, qd), scale=hs)
        col.compare("bias (Lagrange: Mdot qd - 1/2 d(qd^T M qd)/dq + g)", ins,
                    ref.bias_lagrange(q, qd), cm.call("bias", q, qd), scale=hs)
        tau = _torque(arm, Mq)
        a = ref.forward_dynamics(q, qd, tau)
        col.compare("fd", ins, a, cm.call("fd", q, qd, tau),
                    scale=max(np.abs(a).max(), 1.0) * np.linalg.cond(Mq))
        th, thd = q[:N], qd[:N]
        rins = {"theta": th, "thetad": thd}
        Mr = ref.rigid("rigid_mass", th)
        for s in ("rigid_fk", "rigid_jac", "rigid_mass"):
            col.compare(s, rins, ref.rigid(s, th), cm.call(s, th))
        Cr = ref.rigid("rigid_coriolis", th, thd)
        col.compare("rigid_coriolis", rins, Cr, cm.call("rigid_coriolis", th, thd),
                    scale=max(np.abs(Mr).max() * np.abs(thd).max(), np.abs(Cr).max()))
        col.compare("rigid_jdot_qd", rins, ref.rigid("rigid_jdot_qd", th, thd),
                    cm.call("rigid_jdot_qd", th, thd),
                    scale=np.abs(ref.rigid("rigid_jac", th)).max() * np.abs(thd).max() ** 2)
    col.compare("K", {}, ref.K, cm.K)
    col.compare("D", {}, ref.D, cm.D, scale=max(np.abs(ref.D).max(), 1e-300))
    return col.res


NAME_PIN = "rigid functions vs Pinocchio (beams as rigid bodies)"


def check_pinocchio(cm, arm, pts, tol=1e-9) -> CheckResult:
    """The equivalent rigid robot (q_e = 0) against Pinocchio on the URDF whose beams
    carry their rigid mass distribution (spatial.flexible.equivalent_rigid_urdf): M_rr,
    the joint rows of h + g at qd_e = 0, p and the position rows of J."""
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return CheckResult.skip(NAME_PIN, "pinocchio is not installed (pip install pin)")
    from modelgen.checks.spatial import (PinocchioUnavailable, pinocchio_model,
                                         pinocchio_reference)
    from modelgen.description import urdf
    from modelgen.spatial.flexible import equivalent_rigid_urdf
    col = _Collector(NAME_PIN, tol)
    N, n = arm.n_joints, arm.n_q
    with tempfile.TemporaryDirectory(prefix="modelgen-flex-") as tmp:
        p = Path(tmp) / "rigid.urdf"
        p.write_text(equivalent_rigid_urdf(arm, Path(arm.rigid.source).read_text()))
        rig = urdf.load(p, end=arm.rigid.end, gravity=arm.gravity)
        try:
            model = pinocchio_model(rig)
        except PinocchioUnavailable as e:
            return CheckResult.skip(NAME_PIN, str(e))
        for q, qd in pts:
            th, thd = q[:N], qd[:N]
            r = pinocchio_reference(model, rig, th, thd, np.zeros(N))
            ins = {"theta": th, "thetad": thd}
            x, xd = np.zeros(n), np.zeros(n)
            x[:N], xd[:N] = th, thd
            Mr = cm.call("rigid_mass", th)
            col.compare("rigid_mass", ins, r["mass"], Mr)
            sc = max(np.abs(r["mass"]).max() * np.abs(thd).max() ** 2,
                     np.abs(r["gravity_torque"]).max())
            col.compare("bias[joints] at q_e = 0", ins, r["nle"], cm.call("bias", x, xd)[:N],
                        scale=sc)
            col.compare("rigid_fk", ins, r["p"], cm.call("rigid_fk", th))
            col.compare("rigid_jac", ins, r["jac"][:3], cm.call("rigid_jac", th))
    return col.res


def check(arm, gen_dir: Path | None = None, n_samples: int = 20, seed: int = 0,
          on_result=None) -> list[CheckResult]:
    """Generate (unless gen_dir is given), compile, load and run every check; the
    folder's own self-test (make check) is run by the command for --dir."""
    with tempfile.TemporaryDirectory(prefix="modelgen-check-") as tmp:
        if gen_dir is None:
            gen_dir = Path(tmp) / arm.cname
            folder.write(render_flexible(arm), gen_dir)
        lib = build_shared(gen_dir, arm, Path(tmp) / f"lib{arm.cname}.so")
        cm = CModel(lib, arm)
        pts = list(samples(arm, n_samples, seed))
        results = []
        for step in (check_casadi, check_reference, check_pinocchio):
            res = step(cm, arm, pts)
            results.append(res)
            if on_result:
                on_result(res)
        return results
