"""The C runtimes against independent numpy/scipy implementations, sample by sample,
and the closed-loop results the thesis reports (modified tip far better than rigid)."""
import numpy as np
import pytest
import scipy.linalg as sla

from modelgen.emit import planar as codegen
from modelgen.planar import kinematics
from modelgen.studies import manoeuvres
from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.planar.bodies import damping, stiffness
from modelgen.native.runtime import Runtime, RuntimeError_
from modelgen.studies.simulate import Settings, run
from modelgen.planar.functions import functions

TH = spec.load("thesis-3dof")
KP, KD = [125.0, 75.0, 60.0], [100.0, 50.0, 25.0]


@pytest.fixture(scope="module")
def rt3():
    return Runtime(TH)


@pytest.fixture(scope="module")
def line():
    return manoeuvres.get("line", TH)


def _close(a, b, rtol, what):
    a, b = np.asarray(a), np.asarray(b)
    scale = np.abs(b).max(axis=0) + 1e-300
    err = (np.abs(a - b) / scale).max()
    assert err < rtol, f"{what}: relative error {err:.3g} >= {rtol:g}"
    return err


@pytest.mark.parametrize("ff", ["modified-tip", "rigid"])
def test_c_matches_numpy_reference_sample_by_sample(rt3, line, ff):
    th0 = kinematics.ik(TH, line.p[0], branch=-1)
    c = rt3.simulate((line.p, line.pd, line.pdd), ff=ff, theta0=th0,
                     params={"mu": 0.75, "lambda": 30, "damping": 0.03, "joint_damping": 0.01},
                     Kp=KP, Kd=KD)
    ref = refsim.simulate(TH, line, ff=ff, mu=0.75, lambda_=30.0, d=0.03, joint_damping=0.01,
                          Kp=KP, Kd=KD, theta0=th0)
    for key_c, key_r in (("tau_ff", "tau_ff"), ("theta_d", "theta_d"), ("thetad_d", "thetad_d"),
                         ("p_tip", "p"), ("tau", "tau")):
        _close(c[key_c], ref[key_r], 1e-8, f"{ff} {key_c}")


def test_single_link_matches_reference():
    r = spec.load("single-link")
    tr = manoeuvres.get("single-link-slew", r)
    th0 = kinematics.ik(r, tr.p[0])
    c = Runtime(r).simulate((tr.p, tr.pd, tr.pdd), theta0=th0,
                            params={"mu": 0.75, "lambda": 30, "damping": 0.03, "joint_damping": 0.01},
                            Kp=[15.0], Kd=[25.0])
    ref = refsim.simulate(r, tr, ff="modified-tip", mu=0.75, lambda_=30.0, d=0.03,
                          joint_damping=0.01, Kp=[15.0], Kd=[25.0], theta0=th0)
    _close(c["tau_ff"], ref["tau_ff"], 1e-8, "tau_ff")
    _close(c["p_tip"], ref["p"], 1e-8, "p_tip")


def test_damping_matches_python(rt3):
    for kw in (dict(d=0.03, joint_damping=0.01), dict(zeta=0.05, joint_damping=0.02)):
        np.testing.assert_allclose(rt3.damping(**kw), damping(TH, **kw), rtol=1e-12, atol=1e-12)


class ModalReference:
    """docs/theory.md section 3.5 in numpy/scipy: joints-free modes at q* by scipy.linalg.eigh,
    M_rr(eta_r) eta_r'' + (C_rr + D_rr) eta_r' = tau, eta_e'' + D_ee eta_e' + Om^2 eta_e
    = Phi^T tau, output rate J_r eta_r' + (J_r Phi + mu J_e Qe) eta_e', integrated with the
    same ROS2 step (W from the state-dependent-coefficient form) written afresh here."""

    def __init__(self, robot, mu, lambda_, zeta, rigid, theta_star, theta0, Ts):
        f = {g.slot: g.fn for g in functions(robot)}
        self.f, self.N, self.n = f, robot.n_joints, robot.n_q
        N, n = self.N, self.n
        qs = np.concatenate([theta_star, np.zeros(n - N)])
        w, V = sla.eigh(stiffness(robot), np.array(f["mass"](qs)))
        V = V[:, N:]                                  # elastic modes (N zero modes first)
        self.Phi, self.Qe, self.Om2 = V[:N], V[N:], w[N:]
        ne = n - N
        self.D = np.diag(np.r_[rigid * np.ones(N), 2 * zeta * np.sqrt(self.Om2)])
        self.K = np.diag(np.r_[np.zeros(N), self.Om2])
        self.B = np.vstack([np.eye(N), self.Phi.T])
        self.mu, self.lambda_, self.Ts, self.ne = mu, lambda_, Ts, ne
        self.z = np.r_[theta0, np.zeros(ne), np.zeros(n)]
        self.k, self.yprev = 0, None

    def terms(self, z):
        N, n = self.N, self.n
        er, v = z[:N], z[n:]
        qf, vf = np.r_[er, np.zeros(n - N)], np.r_[v[:N], np.zeros(n - N)]
        f = self.f
        M = sla.block_diag(np.array(f["rigid_mass"](er)), np.eye(self.ne))
        C = sla.block_diag(np.array(f["rigid_coriolis"](er, v[:N])), np.zeros((self.ne,) * 2))
        J, Jd = np.array(f["jac"](qf)), np.array(f["jdot"](qf, vf))
        Jm = np.hstack([J[:, :N], J[:, :N] @ self.Phi + self.mu * J[:, N:] @ self.Qe])
        Jdm = np.hstack([Jd[:, :N], Jd[:, :N] @ self.Phi + self.mu * Jd[:, N:] @ self.Qe])
        return M, C, Jm, Jdm

    def F(self, z, y):
        n = self.n
        q, v = z[:n], z[n:]
        M, C, Jm, Jdm = self.terms(z)
        Mi = np.linalg.inv(M)
        G = Mi @ self.B
        a0 = -Mi @ ((C + self.D) @ v + self.K @ q)
        d = Jm @ G
        u = np.linalg.solve(d, y - Jdm @ v - self.lambda_ * Jm @ v - Jm @ a0)
        P = np.eye(n) - G @ np.linalg.solve(d, Jm)
        Wq = -P @ Mi @ self.K
        Wv = -P @ Mi @ (C + self.D) - G @ np.linalg.solve(d, Jdm + self.lambda_ * Jm)
        W = np.block([[np.zeros((n, n)), np.eye(n)], [Wq, Wv]])
        return np.r_[v, a0 + G @ u], u, W

    def step(self, pd, pdd):
        y = pdd + self.lambda_ * pd
        g = (1 + 1 / np.sqrt(2)) * self.Ts
        if self.k:
            F0, _, W = self.F(self.z, self.yprev)
            A = np.eye(2 * self.n) - g * W
            k1 = np.linalg.solve(A, F0)
            k2 = np.linalg.solve(A, self.F(self.z + self.Ts * k1, y)[0] - 2 * k1)
            self.z = self.z + self.Ts * (1.5 * k1 + 0.5 * k2)
        _, u, _ = self.F(self.z, y)
        self.yprev, self.k = y, self.k + 1
        N, n = self.N, self.n
        th = self.z[:N] + self.Phi @ self.z[N:n]
        return u, th


def test_modal_modified_tip_matches_reference(rt3, line):
    th0 = kinematics.ik(TH, line.p[0], branch=-1)
    ths = kinematics.ik(TH, line.p[-1], branch=-1)
    K = 600
    c = rt3.simulate((line.p[:K], line.pd[:K], line.pdd[:K]), ff="modified-tip-modal",
                     theta0=th0, params={"mu": 0.75, "lambda": 30, "damping": 0.0, "zeta": 0.5, "joint_damping": 0.01},
                     theta_star=ths, loop=False)
    ref = ModalReference(TH, 0.75, 30.0, 0.5, 0.01, ths, th0, 1e-3)
    out = [ref.step(line.pd[k], line.pdd[k]) for k in range(K)]
    _close(c["tau_ff"], [o[0] for o in out], 1e-8, "modal tau_ff")
    _close(c["theta_d"], [o[1] for o in out], 1e-8, "modal theta_d")


def test_closed_loop_line_far_better_than_rigid(rt3):
    mt = run(TH, "line", Settings(ff="modified-tip"), rt3)
    rg = run(TH, "line", Settings(ff="rigid"), rt3)
    ratio = mt.cl_metrics["L2"] / rg.cl_metrics["L2"]
    assert np.all(ratio < 0.6), ratio              # measured 0.45, 0.29, 0.28
    assert np.all(mt.cl_metrics["L2"] < 0.05)      # a few centimetres / centiradians
    modal = run(TH, "line", Settings(ff="modified-tip", model="modal", params={"zeta": 0.5}), rt3)
    assert np.all(modal.cl_metrics["L2"] / rg.cl_metrics["L2"] < 0.6)


def test_runtime_reports_status_and_stops(rt3, line):
    th0 = kinematics.ik(TH, line.p[0], branch=-1)
    p = line.p.copy()
    p[100, 0] = 5.0                                 # unreachable for the rigid IK
    with pytest.raises(RuntimeError_) as e:
        rt3.simulate((p, line.pd, line.pdd), ff="rigid", theta0=th0, Kp=KP, Kd=KD)
    assert e.value.status == 4 and e.value.done == 100
    with pytest.raises(RuntimeError_) as e:
        rt3.simulate((line.p, line.pd, line.pdd), ff="modified-tip", theta0=th0,
                     params=dict(mu=1.5), Kp=KP, Kd=KD)
    assert e.value.status == 1
