"""The PD loop's simulated plant (runtime_c/mg_loop.c): ROS34PW2, a
Rosenbrock-W method of order 3 whose matrix holds the stiff linear part K q + D v, with
sub-steps from the slow modes (docs/runtime.md).

- C against the numpy reference (refsim.PDLoop, which solves the 2n x 2n stage systems
  the C reduces to n x n) sample by sample, both integrators;
- accuracy on the bundled manoeuvres against the former RK4 run with many small steps:
  tip deviation, closed-loop L2 figures, third-order convergence;
- energy: undamped zero-torque free motion conserves energy to third order, damped
  motion dissipates at every tick; E is computed in numpy from the CasADi M(q) and K;
- large K: a 3 x 6 model stays finite and conserves/dissipates over thousands of ticks
  with one sub-step per tick, where RK4 needs about a thousand;
- the sub-step count does not grow with the stiff eigenvalues (bounded analytically).
Run with -s to see the figures."""
import ctypes
import math
from functools import lru_cache

import numpy as np
import pytest

from modelgen.checks import refsim
from modelgen.checks.metrics import metrics
from modelgen.description import spec
from modelgen.emit import planar as emit_planar
from modelgen.native.build import build_with_runtime
from modelgen.native.cabi import LoopParams, WorkSize, _Model, _P
from modelgen.studies import simulate

ROS, RK4 = 0, 1
ARG = 1
TS = 1e-3
MAX_SUB = 1_000_000


def _p(a):
    return a.ctypes.data_as(_P)


@lru_cache(maxsize=None)
def lib(robot, opt="-O2"):
    """runtime_c's mg_loop.c + mg_linalg.c with the robot's generated model."""
    path = build_with_runtime(emit_planar.render(robot), robot.cname,
                              ("mg_linalg.c", "mg_loop.c", "mg_equil.c"), "the plant",
                              extra=(opt,))
    L = ctypes.CDLL(str(path))
    L.mg_loop_work_size.restype = WorkSize
    L.mg_loop_work_size.argtypes = [ctypes.c_void_p]
    L.mg_loop_init.argtypes = [ctypes.c_void_p] * 4 + [_P, ctypes.c_size_t, ctypes.c_void_p,
                                                       ctypes.c_size_t]
    L.mg_loop_set_integrator.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    L.mg_loop_substeps.argtypes = [ctypes.c_void_p]
    L.mg_loop_state.argtypes = [ctypes.c_void_p, _P, _P]
    L.mg_loop_step.argtypes = [ctypes.c_void_p] + [_P] * 6
    return L, _Model.in_dll(L, f"{robot.cname}_model")


class Plant:
    """One mg_loop instance through ctypes; `undamped` runs it on a copy of the
    descriptor whose D is zero."""

    def __init__(self, robot, theta0, Kp, Kd, Ts=TS, integrator=None, nsub=0,
                 undamped=False, opt="-O2"):
        L, model = lib(robot, opt)
        self.L, self.robot = L, robot
        self.N, self.n, self.no = robot.n_joints, robot.n_q, robot.n_out
        if undamped:
            model = _Model.from_buffer_copy(model)
            self.D0 = np.zeros(self.n * self.n)
            model.D = _p(self.D0)
        self.model = model
        ws = L.mg_loop_work_size(ctypes.byref(model))
        self.s = (ctypes.c_double * 1024)()             # larger than mg_loop
        self.rw = np.zeros(ws.n_real)
        self.iw = (ctypes.c_longlong * max(ws.n_int, 1))()
        self.keep = [np.ascontiguousarray(x, float) for x in (Kp, Kd, theta0)]
        self.lp = LoopParams(_p(self.keep[0]), _p(self.keep[1]), Ts, 0.0, 0.0)
        self.init_status = L.mg_loop_init(self.s, ctypes.byref(model), ctypes.byref(self.lp),
                                          _p(self.keep[2]), _p(self.rw), ws.n_real, self.iw,
                                          ws.n_int)
        if self.init_status == 0 and integrator is not None:
            assert self.set(integrator, nsub) == 0

    def set(self, integrator, nsub=0):
        return self.L.mg_loop_set_integrator(self.s, integrator, nsub)

    @property
    def nsub(self):
        return self.L.mg_loop_substeps(self.s)

    def state(self):
        q, v = np.zeros(self.n), np.zeros(self.n)
        assert self.L.mg_loop_state(self.s, _p(q), _p(v)) == 0
        return q, v

    def step(self, tau_ff, th_d, thd_d):
        ins = [np.ascontiguousarray(x, float) for x in (tau_ff, th_d, thd_d)]
        tau, p, q = np.zeros(self.N), np.zeros(self.no), np.zeros(self.n)
        st = self.L.mg_loop_step(self.s, *map(_p, ins), _p(tau), _p(p), _p(q))
        assert st == 0, f"mg_loop_step: status {st}"
        return tau, p, q

    def run(self, tau_ff, th_d, thd_d):
        """Every tick of the given inputs (K x N each): tau, p, q at t_k, stacked."""
        rows = [self.step(*x) for x in zip(tau_ff, th_d, thd_d)]
        return tuple(np.array(r) for r in zip(*rows))


def energy(robot, q, v):
    """1/2 v^T M(q) v + 1/2 q^T K q with the numpy model (CasADi M, numpy K)."""
    md = refsim.model(robot)
    M, _ = md.dyn(q, v)
    return 0.5 * v @ M @ v + 0.5 * q @ md.K @ q


def quintic_inputs(N, K, Ts, amp=0.3, T=0.3, th0=None):
    """theta_d: th0 + amp * quintic over T, then held; thetad_d its rate; tau_ff a small
    sinusoid (so the elastic modes are driven off their quasi-static path too)."""
    t = np.arange(K) * Ts
    s = np.clip(t / T, 0, 1)
    th = th0 + amp * (s ** 3 * (10 - 15 * s + 6 * s * s))[:, None] * np.ones(N)
    thd = (amp / T * 30 * s ** 2 * (1 - s) ** 2)[:, None] * np.ones(N)
    tff = 0.5 * np.sin(2 * np.pi * 3 * t[:, None] + np.arange(N))
    return tff, th, thd


GAINS = {"thesis-3dof": refsim.THESIS_GAINS["thesis-3dof"],
         "single-link": refsim.THESIS_GAINS["single-link"]}
TH0 = {"thesis-3dof": np.array([0.95, -0.42, -0.53]), "single-link": np.array([0.1])}


# =========================================================== C against numpy

@pytest.mark.parametrize("name,Ts,integrator", [
    ("thesis-3dof", 1e-3, "ros34pw2"), ("thesis-3dof", 4e-3, "ros34pw2"),
    ("single-link", 1e-3, "ros34pw2"), ("thesis-3dof", 1e-3, "rk4")])
def test_c_matches_numpy_sample_by_sample(name, Ts, integrator):
    r = spec.load(name)
    Kp, Kd = (g * (TS / Ts) for g in GAINS[name])   # the sampled PD loop stays stable
    K = 300 if Ts == 1e-3 else 120
    tff, th, thd = quintic_inputs(r.n_joints, K, Ts, th0=TH0[name])
    ref = refsim.PDLoop(r, Kp, Kd, Ts, TH0[name], integrator=integrator)
    c = Plant(r, TH0[name], Kp, Kd, Ts, integrator=ROS if integrator == "ros34pw2" else RK4)
    assert c.nsub == ref.n_sub
    if integrator == "ros34pw2":
        assert ref.n_sub == (2 if Ts == 4e-3 else 1)
    tau, p, q = c.run(tff, th, thd)
    out = [ref.step(*x) for x in zip(tff, th, thd)]
    N = r.n_joints
    for what, a, b in (("tau", tau, [o[0] for o in out]), ("p", p, [o[1] for o in out]),
                       ("theta", q[:, :N], [o[2] for o in out]),
                       ("q_e", q[:, N:], [o[3] for o in out])):
        b = np.asarray(b)
        scale = np.abs(b).max(axis=0) + 1e-300       # per coordinate (q_e ~ 1e-4)
        err = (np.abs(a - b) / scale).max()
        assert err < 1e-8, f"{what}: relative error {err:.3g}"
    qc, vc = c.state()
    qr, vr = ref.state
    np.testing.assert_allclose(vc, vr, rtol=0, atol=1e-8 * np.abs(vr).max())
    np.testing.assert_allclose(qc, qr, rtol=0, atol=1e-8 * np.abs(qr).max())


# =========================================================== accuracy on the manoeuvres

@pytest.mark.parametrize("name,manoeuvre", [("thesis-3dof", "line"),
                                            ("single-link", "single-link-slew")])
def test_accuracy_against_fine_rk4(name, manoeuvre):
    """modelgen simulate's closed loop (C, ROS34PW2 plant, one sub-step per 1 ms tick)
    against the same feedforward and PD inputs through the former RK4 plant at 16 times
    its sub-steps. The reference's own error is bounded by halving its step."""
    r = spec.load(name)
    res = simulate.run(r, manoeuvre, simulate.Settings())
    o, tr = res.out, res.traj
    kp, kd = simulate.gains(r, simulate.Settings())
    ins = (o["tau_ff"], o["theta_d"], o["thetad_d"])
    fine = Plant(r, res.theta0, kp, kd, integrator=RK4)
    rule = fine.nsub
    fine.set(RK4, 16 * rule)
    tau_f, p_f, _ = fine.run(*ins)
    half = Plant(r, res.theta0, kp, kd, integrator=RK4, nsub=8 * rule)
    ref_err = np.abs(half.run(*ins)[1] - p_f).max()
    ros = Plant(r, res.theta0, kp, kd)
    assert ros.nsub == 1
    p1 = ros.run(*ins)[1]
    np.testing.assert_allclose(p1, o["p_tip"], rtol=0, atol=1e-12)   # the same plant
    p2 = Plant(r, res.theta0, kp, kd, integrator=ROS, nsub=2).run(*ins)[1]
    dev1, dev2 = np.abs(p1 - p_f).max(), np.abs(p2 - p_f).max()
    m_ros, m_ref = metrics(tr.t, tr.p, p1), metrics(tr.t, tr.p, p_f)
    l2 = np.abs(m_ros["L2"] / m_ref["L2"] - 1).max()
    linf = m_ref["Linf"].max()
    print(f"\n{name} {manoeuvre}: RK4 reference {16 * rule} sub-steps (its own error "
          f"{ref_err:.1e}); ROS34PW2 1 sub-step: max |tip - ref| {dev1:.2e} "
          f"(tracking L_inf {linf:.3e}, ratio {dev1 / linf:.1e}), L2 figures within "
          f"{l2:.1e} relative; 2 sub-steps {dev2:.2e} (ratio {dev1 / dev2:.2f}, order 3: 8)")
    assert ref_err < 0.01 * dev2                       # the reference is exact here
    assert 5 < dev1 / dev2 < 12                        # third order
    assert l2 < 1e-3                                   # the plant's accuracy target: 0.1 % of L2
    assert dev1 < 1e-4 * linf                          # far below the tracking error


# =========================================================== energy

def _pulse(N, K, k_on=50, amp=0.5):
    tff = np.zeros((K, N))
    tff[:k_on] = amp * (1.0 + 0.3 * np.arange(N))
    return tff


def _energies(plant, tff):
    """E after every tick (plant state at t_{k+1})."""
    z = np.zeros_like(tff)
    E = []
    for k in range(tff.shape[0]):
        plant.step(tff[k], z[k], z[k])
        E.append(energy(plant.robot, *plant.state()))
    return np.array(E)


@pytest.mark.parametrize("name", ["single-link", "thesis-3dof"])
def test_energy_free_motion(name):
    """Kp = Kd = 0: a torque pulse for 50 ticks, then zero torque. Undamped (D = 0), the
    exact flow keeps E; ROS34PW2 never gains energy, its loss falls like h^3 (ratio 8
    per halving) and at the rule's sub-steps is below 1 % of what the description's
    damping dissipates over the same time. With that damping E falls at every tick and
    follows the fine-step RK4 plant's."""
    r = spec.load(name)
    N, K, k0 = r.n_joints, 1000, 50
    tff, z = _pulse(N, K), np.zeros(N)
    th0 = TH0[name]
    drift = {}
    for ns in (1, 2, 4):
        E = _energies(Plant(r, th0, z, z, integrator=ROS, nsub=ns, undamped=True), tff)
        drift[ns] = np.abs(E[k0:] / E[k0 - 1] - 1).max()
        assert np.diff(E[k0 - 1:]).max() <= 1e-13 * E[k0 - 1]   # never gains energy
    rule = Plant(r, th0, z, z, undamped=True).nsub
    Ed = _energies(Plant(r, th0, z, z), tff)
    ref = Plant(r, th0, z, z, integrator=RK4)
    ref.set(RK4, 16 * ref.nsub)
    Er = _energies(ref, tff)
    dE = np.diff(Ed[k0 - 1:])
    print(f"\n{name}: undamped free motion, max |E/E0 - 1| over {K - k0} ticks: "
          + ", ".join(f"{ns} sub-step(s) {d:.2e}" for ns, d in drift.items())
          + f" (rule: {rule}); damped: E falls by {1 - Ed[-1] / Ed[k0 - 1]:.3e}, "
          f"fine RK4 {1 - Er[-1] / Er[k0 - 1]:.3e}")
    assert drift[1] / drift[2] > 5 and drift[2] / drift[4] > 5
    assert drift[rule] < 0.01 * (1 - Er[-1] / Er[k0 - 1])   # << the physical dissipation
    assert np.all(dE <= 1e-13 * Ed[k0 - 1]) and Ed[-1] < Ed[k0 - 1]
    assert np.abs(Ed - Er).max() < 1e-4 * (Er[k0 - 1] - Er[-1])


# =========================================================== large K

ARM3X6 = """name = "plant-3x6"
[[body]]
hub = { length = 0.037, mass = 2.532, inertia = 0.1278, com = 0.00064 }
arm = { length = 0.392, mass = 0.191, EI = 36.882, modes = 6 }
tip = { length = 0.077, mass = 2.241, inertia = 0.0149, com = 0.072 }
[[body]]
armature = 0.05
hub = { length = 0.112, mass = 2.237, inertia = 0.0049, com = 0.014 }
arm = { length = 0.327, mass = 0.159, EI = 36.882, modes = 6 }
tip = { length = 0.066, mass = 1.059, inertia = 0.0047, com = 0.058 }
[[body]]
armature = 0.03
hub = { length = 0.070, mass = 1.059, inertia = 0.0018, com = 0.010 }
arm = { length = 0.300, mass = 0.146, EI = 36.882, modes = 6 }
tip = { length = 0.060, mass = 0.800, inertia = 0.0030, com = 0.050 }
[payload]
mass = 1.0
inertia = 0.01
com = 0.05
[end_effector]
output = "position"
[damping]
d = 0.001
joint = 0.01
"""


@pytest.fixture(scope="module")
def arm3x6(tmp_path_factory):
    path = tmp_path_factory.mktemp("plant") / "plant-3x6.toml"
    path.write_text(ARM3X6)
    r = spec.load(path)
    lib(r, "-O1")          # the generated C of 3 x 6 modes: -O2 takes minutes
    return r


def test_large_k_stays_stable(arm3x6):
    r, N = arm3x6, 3
    th0, Kp, Kd = TH0["thesis-3dof"], *GAINS["thesis-3dof"]
    ros = Plant(r, th0, Kp, Kd, opt="-O1")
    rk4 = Plant(r, th0, Kp, Kd, integrator=RK4, opt="-O1")
    ref = refsim.PDLoop(r, Kp, Kd, TS, th0)
    assert ros.nsub == ref.n_sub == 1 and rk4.nsub == ref.n_sub_rk4 > 500
    K = 3000
    tff, th, thd = quintic_inputs(N, K, TS, amp=0.5, T=1.0, th0=th0)
    tau, p, q = ros.run(tff, th, thd)
    assert np.isfinite(q).all() and np.isfinite(p).all()
    # against RK4 at its own rule (h rho <= 0.5) over the first 60 ticks, and numpy
    p_rk4 = rk4.run(tff[:60], th[:60], thd[:60])[1]
    out = [ref.step(*x) for x in zip(tff[:60], th[:60], thd[:60])]
    dev = np.abs(p[:60] - p_rk4).max()
    print(f"\n3 x 6: ROS34PW2 1 sub-step vs RK4 {rk4.nsub}: max |tip diff| {dev:.2e} m "
          f"over 60 ticks; tip moved {np.abs(p - p[0]).max():.3f} m in {K} ticks")
    assert dev < 1e-6
    np.testing.assert_allclose(p[:60], [o[1] for o in out], rtol=0, atol=1e-10)
    # free motion after a pulse, one sub-step although omega_max h ~ 22: finite; the
    # undamped energy stays (the unresolved top modes carry next to none of it), the
    # damped one falls at every tick
    z = np.zeros(N)
    tp, k0 = _pulse(N, K), 50
    Eu = _energies(Plant(r, th0, z, z, integrator=ROS, nsub=1, undamped=True, opt="-O1"), tp)
    Ed = _energies(Plant(r, th0, z, z, opt="-O1"), tp)
    drift = np.abs(Eu[k0:] / Eu[k0 - 1] - 1).max()
    grow = (Eu[k0:] / Eu[k0 - 1]).max() - 1
    print(f"3 x 6 free motion over {K - k0} ticks: undamped max |E/E0 - 1| {drift:.2e} "
          f"(largest rise {grow:.1e}), damped E falls by {1 - Ed[-1] / Ed[k0 - 1]:.3e}")
    assert np.isfinite(Eu).all() and drift < 0.01 * (1 - Ed[-1] / Ed[k0 - 1])
    assert grow < 1e-9                                  # never gains energy
    assert np.all(np.diff(Ed[k0 - 1:]) <= 1e-13 * Ed[k0 - 1]) and Ed[-1] < Ed[k0 - 1]


# =========================================================== the sub-step count

def test_substeps_do_not_grow_with_stiffness():
    """thesis-3dof with 1..6 modes per arm: the RK4 rule grows with omega_max and
    d omega_max^2, ROS34PW2's stays at one per 1 ms tick. For stiffness-proportional
    damping D >= d K every mode has delta_i >= d omega_i^2, so a mode that rings for more
    than 10 periods has omega_i < sqrt(2 / (10 d Ts)) whatever K: omega_slow is bounded
    by that or the lowest mode."""
    base = spec.load("thesis-3dof")
    th0, Kp, Kd = TH0["thesis-3dof"], *GAINS["thesis-3dof"]
    d = base.damping.d
    rows = []
    for modes in range(1, 7):
        r = base.with_modes(modes)
        for Ts in (1e-3, 4e-3):
            lp = refsim.PDLoop(r, Kp, Kd, Ts, th0)
            md = refsim.model(r)
            M, _ = md.dyn(lp.q, np.zeros(r.n_q))
            w = np.sqrt(np.maximum(np.linalg.eigvals(np.linalg.solve(M, md.K)).real, 0))
            w1 = np.sort(w)[r.n_joints]
            assert lp.omega_slow <= max(w1, math.sqrt(2 / (10 * d * Ts))) * (1 + 1e-9)
            rows.append((modes, Ts, lp.n_sub, lp.n_sub_rk4))
    print("\nmodes, Ts, ROS34PW2 sub-steps, RK4 sub-steps:", rows)
    ros1 = [ns for _, Ts, ns, _ in rows if Ts == 1e-3]
    rk1 = [nr for _, Ts, _, nr in rows if Ts == 1e-3]
    assert ros1 == [1] * 6
    assert all(a < b for a, b in zip(rk1, rk1[1:])) and rk1[-1] > 500
    assert max(ns for _, Ts, ns, _ in rows if Ts == 4e-3) <= 2
    # the C computes the same counts
    for Ts in (1e-3, 4e-3):
        c, ref = Plant(base, th0, Kp, Kd, Ts), refsim.PDLoop(base, Kp, Kd, Ts, th0)
        assert c.nsub == ref.n_sub
        assert c.set(RK4) == 0 and c.nsub == ref.n_sub_rk4


def test_set_integrator_arguments():
    r = spec.load("thesis-3dof")
    th0, Kp, Kd = TH0["thesis-3dof"], *GAINS["thesis-3dof"]
    c = Plant(r, th0, Kp, Kd)
    L = c.L
    assert L.mg_loop_set_integrator(None, ROS, 0) == ARG and L.mg_loop_substeps(None) == -1
    assert L.mg_loop_state(None, None, None) == ARG
    for integ, ns in ((2, 0), (-1, 0), (ROS, -1), (RK4, MAX_SUB + 1)):
        assert c.set(integ, ns) == ARG and c.nsub == 1
    assert c.set(RK4, MAX_SUB) == 0 and c.nsub == MAX_SUB
    assert c.set(ROS) == 0 and c.nsub == 1
    # Ts = 1000 s: RK4's rule (about 1.4e6 sub-steps) is unavailable, ROS34PW2's (from
    # the lowest mode, ~42 rad/s) is not; Ts = 1e5 s exceeds both
    big = Plant(r, th0, Kp, Kd, Ts=1e3)
    ref = refsim.PDLoop(r, Kp, Kd, 1e3, th0)
    assert big.init_status == 0 and big.nsub == ref.n_sub > 1000 and ref.n_sub_rk4 is None
    assert big.set(RK4) == ARG and big.set(RK4, 10) == 0 and big.nsub == 10
    assert Plant(r, th0, Kp, Kd, Ts=1e5).init_status == ARG
    with pytest.raises(refsim.RuntimeFailure, match="MG_E_ARG"):
        refsim.PDLoop(r, Kp, Kd, 1e5, th0)
    with pytest.raises(ValueError, match="integrator"):
        refsim.PDLoop(r, Kp, Kd, TS, th0, integrator="euler")
