"""`modelgen check` for rigid arms: the generated C against CasADi, Pinocchio and central
differences."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from modelgen.checks.harness import CheckResult, _Collector
from modelgen.description.urdf import RigidArm
from modelgen.emit.folder import write
from modelgen.emit.spatial import render
from modelgen.native.build import build_shared
from modelgen.native.cabi import RigidCModel
from modelgen.spatial.model import functions


class PinocchioUnavailable(Exception):
    """Pinocchio cannot give a reference for this arm (the message says why)."""


def _build_from_urdf(pin, path: str):
    """pin.buildModelFromUrdf, with urdfdom's own messages (printed by the C++ library on
    file descriptor 2) captured to say why a file did not load."""
    import os
    import sys
    sys.stderr.flush()
    with tempfile.TemporaryFile() as err:
        saved = os.dup(2)
        try:
            os.dup2(err.fileno(), 2)
            try:
                return pin.buildModelFromUrdf(path)
            except (ValueError, RuntimeError) as e:
                os.dup2(saved, 2)
                err.seek(0)
                said = [ln.strip() for ln in err.read().decode("utf-8", "replace").splitlines()
                        if ln.strip().startswith("Error:")]
                why = said[0][len("Error:"):].strip() if said else str(e).strip()
                raise PinocchioUnavailable(f"Pinocchio could not load this file "
                                           f"({' '.join(why.split())})") from None
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def pinocchio_model(arm: RigidArm):
    """Pinocchio's model of the same URDF (buildModelFromUrdf, the arm's locked joints
    locked at zero by buildReducedModel), gravity set to the arm's; None without pinocchio.
    Inertias changed by --balance-inertia (`RigidArm.balanced`) are changed the same way in
    Pinocchio's bodies (the change about the link's centre of mass, placed by Pinocchio's
    own frame of the link). Raises PinocchioUnavailable when Pinocchio cannot load the file
    or its model's joints are not the arm's."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    model = _build_from_urdf(pin, str(arm.source))
    for link, dI, _com in arm.balanced:
        f = model.frames[model.getFrameId(link)]
        jid = f.parentJoint if hasattr(f, "parentJoint") else f.parent
        # a change of rotational inertia without mass is the same about every point: only
        # the frame's rotation acts on it; dynamic parameters are linear in the inertia
        R = np.array(f.placement.rotation)
        d = R @ np.asarray(dI, float) @ R.T
        v = np.array(model.inertias[jid].toDynamicParameters())
        v[4:] += (d[0, 0], d[0, 1], d[1, 1], d[0, 2], d[1, 2], d[2, 2])
        model.inertias[jid] = pin.Inertia.FromDynamicParameters(v)
    if arm.locked:
        model = pin.buildReducedModel(model, [model.getJointId(j) for j in arm.locked],
                                      pin.neutral(model))
    names = [model.names[i] for i in range(1, model.njoints)]
    if names != list(arm.joint_names):
        raise PinocchioUnavailable(
            f"Pinocchio's joints {names} are not the arm's {list(arm.joint_names)} (joints "
            "before the end frame's chain, or a different end frame)")
    if model.nv != arm.n:
        raise PinocchioUnavailable(f"Pinocchio's model has {model.nv} velocities, the arm "
                                   f"{arm.n}")
    model.gravity.linear = np.asarray(arm.gravity, float)
    return model


def pinocchio_q(model, q):
    """Pinocchio's configuration for joint angles q: a continuous joint is a unit complex
    number (cos q, sin q) in Pinocchio (JointModelRUB*, nq = 2), a revolute one the angle."""
    out = np.zeros(model.nq)
    for i in range(1, model.njoints):
        jt = model.joints[i]
        if jt.nq == 2:
            out[jt.idx_q:jt.idx_q + 2] = np.cos(q[jt.idx_v]), np.sin(q[jt.idx_v])
        else:
            out[jt.idx_q] = q[jt.idx_v]
    return out


def pinocchio_reference(model, arm: RigidArm, q, qd, qdd):
    """M, h, g, nle, tau, p, R, J from Pinocchio at one state."""
    import pinocchio as pin
    data = model.createData()
    q = pinocchio_q(model, q)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    tau = pin.rnea(model, data, q, qd, qdd)
    nle = pin.nonLinearEffects(model, data, q, qd)
    g = pin.computeGeneralizedGravity(model, data, q)
    fid = model.getFrameId(arm.end)
    pin.framesForwardKinematics(model, data, q)
    oM = data.oMf[fid]
    pin.computeJointJacobians(model, data, q)
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    return dict(mass=M, bias=nle - g, gravity_torque=g, nle=nle, id=tau,
                p=np.array(oM.translation), R=np.array(oM.rotation), jac=np.array(J))


def magnitudes(arm: RigidArm, M, qd, qdd) -> dict:
    """The size of the terms each quantity is summed from, at one state (M = the mass
    matrix there), so that a comparison is relative to the model and not to a value that
    happens to cancel (a gravity torque near an equilibrium, h at small qd):
      M: max |M_ij| (M is positive definite: its diagonal is a sum of positive terms);
      h: max|M| max|qd|^2 (h = Mdot qd - d(qd^T M qd / 2)/dq, dM/dq ~ M per radian);
      g: |g| sum_k m_k r_k, r_k = sum_{j<=k} |p0_j| + |c_k| bounds body k's lever arm
         about any joint axis, so it bounds every |g_i|;
      nle = h + g, tau = M qdd + h + g: the sums of their parts' magnitudes;
      p: the reach sum |p0_j| + |pe|; R: 1; J: max(1, reach) (unit axes, lever arms)."""
    Mx = float(np.abs(M).max())
    reach, lever = 0.0, 0.0
    for b in arm.bodies:
        reach += float(np.linalg.norm(b.p0))
        lever += b.mass * (reach + float(np.linalg.norm(b.com)))
    reach += float(np.linalg.norm(arm.pe))
    h = Mx * float(np.abs(qd).max()) ** 2
    g = float(np.linalg.norm(arm.gravity)) * lever
    return dict(mass=Mx, bias=h, gravity_torque=g, nle=h + g,
                id=Mx * float(np.abs(qdd).max()) + h + g, p=reach, R=1.0, jac=max(1.0, reach))


def _compare_all(col, arm, q, qd, qdd, ref: dict, got: dict):
    """Every quantity of `got` against `ref`, relative to max(|ref|, the model's size)."""
    size = magnitudes(arm, ref["mass"], qd, qdd)
    for k in got:
        scale = max(float(np.abs(ref[k]).max()), size[k])
        col.compare(k, {"q": q, "qd": qd, "qdd": qdd}, ref[k], got[k], scale=scale)


def samples(arm: RigidArm, count: int, seed: int = 0):
    """Random (q, qd, qdd): joints over their limits (or the circle), |qd| <= 2, |qdd| <= 5."""
    rng = np.random.default_rng(seed)
    lo = np.array([b.lower if b.lower is not None else -np.pi for b in arm.bodies])
    hi = np.array([b.upper if b.upper is not None else np.pi for b in arm.bodies])
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.uniform(-2, 2, arm.n), rng.uniform(-5, 5, arm.n)


def _outputs(src, q, qd, qdd):
    """Every quantity from a RigidCModel-like object with call(slot, ...)."""
    p, R = src.call("fk", q)
    return dict(mass=src.call("mass", q), bias=src.call("bias", q, qd),
                gravity_torque=src.call("gravity_torque", q), nle=src.call("nle", q, qd),
                id=src.call("id", q, qd, qdd), p=p, R=R, jac=src.call("jac", q))


class _CasadiSource:
    def __init__(self, arm):
        self.f = {g.slot: g.fn for g in functions(arm)}

    def call(self, slot, *ins):
        r = self.f[slot](*ins)
        r = [np.array(x) for x in (r if isinstance(r, (list, tuple)) else [r])]
        r = [x.ravel() if x.shape[1] == 1 else x for x in r]
        return r[0] if len(r) == 1 else tuple(r)


# The scaled functions at s = 1 evaluate the same sums as the nominal ones, but through
# other CasADi expression graphs (the products by s[i] change what CSE shares and the
# order of the additions), so they may differ by roundoff: each of the n bodies'
# contributions passes through O(10) roundings on its way up the chain, so the difference
# is below SCALED_ULPS * n * eps * (magnitude of the terms, `magnitudes`). Measured over
# 20 states of each bundled and example-robot-data arm (tests/test_urdf_real.py): at most
# 0.76 n eps of that magnitude (TwoDofs.urdf); zero on most arms.
SCALED_ULPS = 16


def sample_torque(arm: RigidArm, q, qdd) -> np.ndarray:
    """The torque of the forward-dynamics checks: the inverse dynamics of the sampled
    (q, 0, qdd) plus a joint-sized offset, so qdd is of the sampled size."""
    return np.asarray(qdd, float) * 0.5 + np.sin(3.0 * np.asarray(q, float)) * 2.0


def _fd_refs(cm, q, qd, tau):
    got = cm.call("fd_derivs", q, qd, tau)
    return [cm.call("fd", q, qd, tau)] + list(got)


FD_NAMES = ("fd", "fd_derivs[qdd]", "fd_derivs[dqdd_dq]", "fd_derivs[dqdd_dqd]",
            "fd_derivs[dqdd_dtau]")


def _fd_sizes(cm, q, qd, tau) -> tuple:
    """The size of the terms each output of FD_NAMES is made of at one state, so that an
    output that cancels to (nearly) zero is compared relative to what cancelled (a joint
    whose gravity torque does not depend on q has dqdd/dq = 0 exactly, and Pinocchio
    returns 3e-18 there): |M^-1| (|tau| + |h + g|) for qdd, |M^-1| (|M| |qdd| + |h + g| +
    |M| |qd|^2) for d/dq, |M^-1| |M| |qd| for d/dqd, |M^-1| for d/dtau (|.| the largest
    entry)."""
    got = cm.call("fd_derivs", q, qd, tau)
    Mx, Mi = float(np.abs(cm.call("mass", q)).max()), float(np.abs(got[3]).max())
    a, v = float(np.abs(got[0]).max()), float(np.abs(qd).max())
    nle = float(np.abs(cm.call("nle", q, qd)).max())
    f = Mi * (float(np.abs(tau).max()) + nle)
    return (f, f, Mi * (Mx * a + nle + Mx * v * v), Mi * Mx * v, Mi)


def check_forward(cm, arm: RigidArm, pts, pm, tol: float) -> list:
    """fd and fd_derivs of the C: against CasADi evaluation (1e-12), Pinocchio's aba and
    computeABADerivatives (`tol`, relative to max|reference| of each output) and central
    differences of the C's fd (step 1e-6, tolerance 1e-6 relative)."""
    out = []
    ref = _CasadiSource(arm)
    col = _Collector("fd, fd_derivs: C vs CasADi evaluation", 1e-12)
    for q, qd, qdd in pts:
        tau = sample_torque(arm, q, qdd)
        r = [ref.call("fd", q, qd, tau)] + list(ref.call("fd_derivs", q, qd, tau))
        for name, a, b in zip(FD_NAMES, r, _fd_refs(cm, q, qd, tau)):
            col.compare(name, {"q": q, "qd": qd, "tau": tau}, a, b)
    out.append(col.res)
    if pm is not None:
        import pinocchio as pin
        data = pm.createData()
        col = _Collector("fd, fd_derivs: C vs Pinocchio (aba, computeABADerivatives)", tol,
                         "relative to max|reference| of each output, or to the size of its "
                         "terms where larger (_fd_sizes)")
        for q, qd, qdd in pts:
            tau = sample_torque(arm, q, qdd)
            pq = pinocchio_q(pm, q)
            a = np.array(pin.aba(pm, data, pq, qd, tau))
            pin.computeABADerivatives(pm, data, pq, qd, tau)
            Minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
            r = [a, np.array(data.ddq), np.array(data.ddq_dq), np.array(data.ddq_dv), Minv]
            sizes = _fd_sizes(cm, q, qd, tau)
            for name, x, y, sz in zip(FD_NAMES, r, _fd_refs(cm, q, qd, tau), sizes):
                col.compare(name, {"q": q, "qd": qd, "tau": tau}, x, y,
                            scale=max(float(np.abs(x).max()), sz))
        out.append(col.res)
    col = _Collector("fd_derivs vs central differences of the C's fd", 1e-6,
                     "step 1e-6; relative to the size of the terms: |M^-1| (|M| |qdd| + "
                     "|h + g| + |M| |qd|^2) for d/dq, |M^-1| |M| |qd| for d/dqd, |M^-1| for "
                     "d/dtau")
    eps = 1e-6
    for q, qd, qdd in pts:
        tau = sample_torque(arm, q, qdd)
        got = cm.call("fd_derivs", q, qd, tau)
        sizes = _fd_sizes(cm, q, qd, tau)[2:]
        for k, name in enumerate(("dqdd_dq", "dqdd_dqd", "dqdd_dtau")):
            D = np.zeros((arm.n, arm.n))
            for j, e in enumerate(np.eye(arm.n)):
                x, y = [q, qd, tau], [q, qd, tau]
                x[k], y[k] = x[k] + eps * e, y[k] - eps * e
                D[:, j] = (cm.call("fd", *x) - cm.call("fd", *y)) / (2 * eps)
            col.compare(f"fd_derivs[{name}]", {"q": q, "qd": qd, "tau": tau}, D, got[k + 1],
                        scale=max(float(np.abs(D).max()), sizes[k]))
    out.append(col.res)
    return out


def check(arm: RigidArm, gen_dir: Path | None = None, n_samples: int = 20, seed: int = 0,
          tol: float = 1e-10, cflags=("-O2",)) -> list:
    """`modelgen check` for a rigid arm: compile, load, compare (harness.CheckResult list).

    C against CasADi evaluation (1e-12); against Pinocchio (crba, rnea, nonLinearEffects,
    computeGeneralizedGravity, frame placement, getFrameJacobian LOCAL_WORLD_ALIGNED) at
    `tol` when pinocchio imports (else a result saying it was skipped), both relative to
    the model's magnitudes (`magnitudes`); h against the Lagrangian identity by central
    differences; J against central differences of the pose; the scaled plant functions at
    s = 1 against the nominal ones (SCALED_ULPS). `cflags`: optimisation of the compile."""
    results = []
    with tempfile.TemporaryDirectory(prefix="modelgen-check-") as tmp:
        if gen_dir is None:
            gen_dir = Path(tmp) / arm.cname
            write(render(arm), gen_dir)
        cm = RigidCModel(build_shared(gen_dir, arm, Path(tmp) / f"lib{arm.cname}.so",
                                      extra=tuple(cflags)), arm)
        pts = list(samples(arm, n_samples, seed))
        ref = _CasadiSource(arm)
        col = _Collector("C vs CasADi evaluation", 1e-12)
        for q, qd, qdd in pts:
            _compare_all(col, arm, q, qd, qdd, _outputs(ref, q, qd, qdd),
                         _outputs(cm, q, qd, qdd))
        results.append(col.res)
        s1 = np.ones(arm.n)
        col = _Collector("scaled plant at s = 1 vs nominal", SCALED_ULPS * arm.n
                         * np.finfo(float).eps)
        for q, qd, qdd in pts:
            M = cm.call("mass", q)
            size = magnitudes(arm, M, qd, qdd)
            col.compare("mass_s(s=1)", {"q": q}, M, cm.call("mass_s", q, s1),
                        scale=size["mass"])
            col.compare("nle_s(s=1)", {"q": q, "qd": qd}, cm.call("nle", q, qd),
                        cm.call("nle_s", q, qd, s1), scale=size["nle"])
        results.append(col.res)
        try:
            pm = pinocchio_model(arm)
            if pm is None:
                results.append(CheckResult.skip("C vs Pinocchio", "pinocchio is not "
                                                "installed (pip install pin)"))
        except PinocchioUnavailable as e:
            pm = None
            results.append(CheckResult.skip("C vs Pinocchio", str(e)))
        if pm is not None:
            col = _Collector("C vs Pinocchio (crba, rnea, frames)", tol)
            for q, qd, qdd in pts:
                _compare_all(col, arm, q, qd, qdd, pinocchio_reference(pm, arm, q, qd, qdd),
                             _outputs(cm, q, qd, qdd))
            results.append(col.res)
        results.extend(check_forward(cm, arm, pts, pm, tol))
        col = _Collector("h and J vs central differences", 1e-6)
        eps = 1e-6
        for q, qd, _ in pts:
            Md = (cm.call("mass", q + eps * qd) - cm.call("mass", q - eps * qd)) / (2 * eps)
            dT = np.array([(qd @ cm.call("mass", q + eps * e) @ qd
                            - qd @ cm.call("mass", q - eps * e) @ qd) / (4 * eps)
                           for e in np.eye(arm.n)])
            M = cm.call("mass", q)
            col.compare("bias (Lagrange)", {"q": q, "qd": qd}, Md @ qd - dT, cm.call("bias", q, qd),
                        scale=np.abs(M).max() * np.abs(qd).max() ** 2)
            J = cm.call("jac", q)
            Jfd = np.zeros((6, arm.n))
            for j, e in enumerate(np.eye(arm.n)):
                pp, Rp = cm.call("fk", q + eps * e)
                pm_, Rm = cm.call("fk", q - eps * e)
                W = (Rp - Rm) / (2 * eps) @ cm.call("fk", q)[1].T
                Jfd[:3, j] = (pp - pm_) / (2 * eps)
                Jfd[3:, j] = [W[2, 1], W[0, 2], W[1, 0]]
            col.compare("jac", {"q": q}, Jfd, J, scale=max(1.0, np.abs(J).max()))
        results.append(col.res)
    return results


