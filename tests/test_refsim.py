"""The manoeuvres and the numpy reference of docs/runtime.md (modelgen.refsim).

(a) manoeuvre shapes and the CSV reader; (b) the modified-tip inverse on the line
manoeuvre runs and tracks its modified output; (c) ROS2 is second order and explicit
RK4 at 1 ms is unstable on the same right-hand side; (d) closed loop with the thesis'
PD gains: modified-tip FF against the rigid-FF baseline (Table 6.8 style), 3-DOF and
single link. Run with -s to see the tables.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from modelgen.emit import planar as codegen
from modelgen.planar import bodies
from modelgen.planar import kinematics
from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.studies import manoeuvres as man
from modelgen.planar.functions import functions

MU, LAM, D_EE, D_RR, TS = 0.75, 30.0, 0.03, 0.01, 1e-3


@lru_cache(maxsize=None)
def robot(name):
    return spec.load(name)


def fd(traj, t, h=1e-5):
    """Central differences of the exact (p, pd) of a bundled manoeuvre at times t."""
    pp, pdp, _ = traj.at(t + h)
    pm, pdm, _ = traj.at(t - h)
    return (pp - pm) / (2 * h), (pdp - pdm) / (2 * h)


# =========================================================== (a) manoeuvres

@pytest.mark.parametrize("name,ps,pf", [
    ("line", [0.904, 0.668, 0.0], [0.904, 0.0, 0.0]),
    ("slew", [0.3, 0.67, 2.36], [0.9, 0.0, 0.0]),
    ("single-link-slew", [0.0], [1.5]),
])
def test_quintic_manoeuvres(name, ps, pf):
    r = robot("single-link" if name == "single-link-slew" else "thesis-3dof")
    tr = man.get(name, r, TS)
    t, p, pd, pdd = tr
    assert t.size == 2501 and t[-1] == pytest.approx(2.5) and np.allclose(np.diff(t), TS)
    assert p.shape == pd.shape == pdd.shape == (2501, r.n_out)
    np.testing.assert_allclose(p[0], ps, atol=1e-15)
    np.testing.assert_allclose(p[-1], pf, atol=1e-15)
    after = t >= 1.5
    np.testing.assert_allclose(p[after], np.tile(pf, (after.sum(), 1)), atol=1e-15)
    for arr in (pd, pdd):      # zero velocity and acceleration at both ends and after t_f
        assert np.abs(arr[0]).max() == 0 and np.abs(arr[after]).max() == 0
    # quintic: peak speed 1.875 |dp| / t_f at t_f / 2, peak acceleration 5.7735 |dp| / t_f^2
    dp = np.abs(np.subtract(pf, ps))
    np.testing.assert_allclose(np.abs(pd[750]), 1.875 * dp / 1.5, rtol=1e-12)
    np.testing.assert_allclose(np.abs(pdd).max(0), 10 / math.sqrt(3) * dp / 1.5**2, rtol=1e-4)
    ts = np.linspace(0.01, 2.4, 37)
    d1, d2 = fd(tr, ts)
    _, pd_e, pdd_e = tr.at(ts)
    np.testing.assert_allclose(d1, pd_e, atol=1e-8)
    np.testing.assert_allclose(d2, pdd_e, atol=1e-6)


def test_quintic_direct():
    tr = man.quintic([1.0, -2.0], [3.0, 5.0], 0.5, 1.0, 0.01)
    assert tr.t.size == 101
    np.testing.assert_allclose(tr.p[25], [2.0, 1.5])     # symmetric: half way at t_f / 2
    with pytest.raises(ValueError, match="whole number of samples"):
        man.quintic([0.0], [1.0], 0.5, 1.0005, 0.001)
    with pytest.raises(ValueError, match="t_f"):
        man.quintic([0.0], [1.0], 0.0, 1.0, 0.001)


def test_circle():
    r = robot("thesis-3dof")
    tr = man.get("circle", r, TS)          # checks reachability of every sample
    t, p, pd, pdd = tr
    assert t[-1] == pytest.approx(16.0)
    c = np.array(man.CIRCLE_CENTRE)
    np.testing.assert_allclose(np.hypot(*(p[:, :2] - c).T), 0.2, rtol=1e-13)   # 400 mm
    assert np.all(p[:, 2] == 0) and np.all(pd[:, 2] == 0) and np.all(pdd[:, 2] == 0)
    np.testing.assert_allclose(p[0], [0.904, 0.534, 0.0], atol=1e-15)
    np.testing.assert_allclose(p[-1], p[0], atol=1e-12)
    for k in (0, -1):
        assert np.abs(pd[k]).max() < 1e-14 and np.abs(pdd[k]).max() < 1e-14
    s, sd, sdd, t_end = man.circle_angle(np.array([0.0, 6.0, 9.0, 15.0]))
    assert t_end == 15.0
    np.testing.assert_allclose(s, [0, 2 * np.pi, 4 * np.pi, 6 * np.pi], atol=1e-12)  # 3 turns
    mid = (t > 6.0) & (t < 9.0)             # constant-speed middle turn of 3 s
    np.testing.assert_allclose(np.hypot(pd[mid, 0], pd[mid, 1]), 0.2 * 2 * np.pi / 3,
                               rtol=1e-12)
    # angle, speed and acceleration continuous at the phase boundaries
    for tb in (6.0, 9.0):
        for a in man.circle_angle(np.array([tb - 1e-9, tb + 1e-9]))[:3]:
            assert abs(a[1] - a[0]) < 1e-6
    ts = np.linspace(0.05, 15.9, 101)
    d1, d2 = fd(tr, ts)
    _, pd_e, pdd_e = tr.at(ts)
    np.testing.assert_allclose(d1, pd_e, atol=1e-8)
    np.testing.assert_allclose(d2, pdd_e, atol=1e-6)
    # the theta_2 < 0 branch stays clear of the stretched-out singularity
    th = np.array([kinematics.ik(r, pk, -1.0) for pk in p[::100]])
    assert th[:, 1].max() < -0.25 and th[:, 1].min() > -np.pi + 0.5


def test_get_checks_robot():
    with pytest.raises(ValueError, match=r"'line' has 3 output.*'single-link' has n_out = 1"):
        man.get("line", robot("single-link"))
    with pytest.raises(ValueError, match=r"'single-link-slew' has 1 output.*n_out = 3"):
        man.get("single-link-slew", robot("thesis-3dof"))
    with pytest.raises(ValueError, match="unknown manoeuvre 'square'"):
        man.get("square", robot("thesis-3dof"))
    far = man.quintic([0.904, 0.668, 0.0], [1.5, 0.0, 0.0], 1.5, 2.5, TS, "far", -1.0)
    with pytest.raises(kinematics.Unreachable, match="outside the workspace"):
        man.check_reachable(robot("thesis-3dof"), far)


def test_csv_round_trip(tmp_path):
    tr = man.get("line", robot("thesis-3dof"), TS)
    f = tmp_path / "line.csv"
    man.to_csv(tr, f)
    back = man.from_csv(f, TS, n_out=3)
    for a, b in zip(back, tr):
        np.testing.assert_array_equal(a, b)
    # positions only: second-order finite differences
    f2 = tmp_path / "line_p.csv"
    man.to_csv(tr, f2, derivatives=False)
    pos = man.from_csv(f2, TS)
    np.testing.assert_array_equal(pos.p, tr.p)
    assert np.abs(pos.pd - tr.pd).max() < 1e-5 * np.abs(tr.pd).max()
    # the second difference sees the jerk jumps of the quintic at 0 and t_f: O(Ts) there
    assert np.abs(pos.pdd - tr.pdd).max() < 2e-2 * np.abs(tr.pdd).max()
    inner = (tr.t > 0.01) & (np.abs(tr.t - 1.5) > 0.01)
    assert np.abs(pos.pdd - tr.pdd)[inner].max() < 1e-5 * np.abs(tr.pdd).max()


def test_csv_comments_and_blank_lines(tmp_path):
    f = tmp_path / "c.csv"
    f.write_text("# my trajectory\n\nt,p1\n0,0\n0.5,0.25\n# note\n1.0,1.0\n1.5,2.25\n\n")
    tr = man.from_csv(f, 0.5)
    np.testing.assert_allclose(tr.p.ravel(), [0, 0.25, 1.0, 2.25])
    np.testing.assert_allclose(tr.pd.ravel(), [0, 1, 2, 3])        # p = t^2: exact
    np.testing.assert_allclose(tr.pdd.ravel(), [2, 2, 2, 2])


BAD = [
    ("", "empty file"),
    ("x,p1\n0,1\n", "line 1: bad header.*column 1 is 'x'"),
    ("t,p1,p3\n0,1,2\n", "line 1: bad header.*column 3 is 'p3', expected 'p2'"),
    ("t,p1,p2,pd1,pd2,pdd1\n", "line 1: bad header.*1 \\+ 3n"),
    ("t,p1,pd1,pdd2\n0,1,2,3\n", "column 4 is 'pdd2', expected 'pdd1'"),
    ("t,p1\n0,0\n0.1,1\n0.2,x\n0.3,2\n", "line 4, column 2 \\(p1\\): not a number: 'x'"),
    ("t,p1\n0,0\n0.1,1\n0.2,inf\n0.3,2\n", "line 4, column 2 \\(p1\\): not finite"),
    ("t,p1\n0,0\n0.1,1,5\n0.2,1\n0.3,2\n", "line 3: 3 field\\(s\\), the header has 2"),
    ("t,p1\n0,0\n0.1,1\n0.1,1\n0.3,2\n", "line 4, column 1 \\(t\\): t = 0.1 does not increase"),
    ("t,p1\n0,0\n0.1,1\n0.25,1\n0.3,2\n", "line 4, column 1 \\(t\\): .*off the uniform grid"),
    ("# c\nt,p1\n\n0,0\n0.1,1\n0.2,nan\n0.3,2\n", "line 6, column 2 \\(p1\\): not finite"),
    ("t,p1\n0,0\n0.1,1\n", "2 sample\\(s\\); at least 4"),
]


@pytest.mark.parametrize("text,msg", BAD)
def test_csv_errors(tmp_path, text, msg):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ValueError, match=msg) as e:
        man.from_csv(f, 0.1)
    assert str(f) in str(e.value)


def test_csv_off_grid_message_plain_numbers(tmp_path):
    """A numpy Ts (e.g. from a computed period) is printed as a plain number."""
    f = tmp_path / "bad.csv"
    f.write_text("t,p1\n0,0\n0.1,1\n0.25,1\n0.3,2\n")
    with pytest.raises(ValueError, match="Ts = 0.1 s") as e:
        man.from_csv(f, np.float64(0.1))
    assert "np.float64" not in str(e.value)


def test_csv_wrong_n_out_and_missing(tmp_path):
    f = tmp_path / "a.csv"
    f.write_text("t,p1\n0,0\n0.1,0\n0.2,0\n0.3,0\n")
    with pytest.raises(ValueError, match="line 1: .*1 output coordinate\\(s\\), the robot "
                                         "has n_out = 3"):
        man.from_csv(f, 0.1, n_out=3)
    with pytest.raises(ValueError, match="cannot read"):
        man.from_csv(tmp_path / "none.csv", 0.1)


# =========================================================== shared runs

@lru_cache(maxsize=None)
def line_runs():
    r = robot("thesis-3dof")
    tr = man.get("line", r, TS)
    mt = refsim.simulate(r, tr, "modified-tip", MU, LAM, D_EE, joint_damping=D_RR)
    rg = refsim.simulate(r, tr, "rigid")
    return tr, mt, rg


@lru_cache(maxsize=None)
def single_runs():
    r = robot("single-link")
    tr = man.get("single-link-slew", r, TS)
    mt = refsim.simulate(r, tr, "modified-tip", MU, LAM, D_EE, joint_damping=D_RR)
    rg = refsim.simulate(r, tr, "rigid")
    return tr, mt, rg


def d_ff(r):
    return bodies.damping(r, d=D_EE, joint_damping=D_RR)


def random_state(r, rng):
    N, n = r.n_joints, r.n_q
    q = np.concatenate([rng.uniform(-2, 2, N), rng.normal(0, 1e-3, n - N)])
    v = np.concatenate([rng.uniform(-1, 1, N), rng.normal(0, 0.1, n - N)])
    return q, v


# =========================================================== (b) modified tip, line

def test_rhs_is_its_sdc_form_and_enforces_the_filtered_output():
    """F(z, 0) = W(z) z (W is the exact state-dependent linear part, as the contract
    says), and J_mu qdd + Jdot S_mu v + lambda_ J_mu v = y exactly (so e = J_mu v - pd_d
    obeys de/dt = -lambda_ e in continuous time)."""
    r = robot("thesis-3dof")
    mt = refsim.ModifiedTip(r, MU, LAM, d_ff(r), [0.0, 1.2, -1.5], TS)
    fns = {g.slot: g.fn for g in functions(r)}
    rng = np.random.default_rng(1)
    n = r.n_q
    S = np.diag(mt.S)
    for _ in range(5):
        q, v = random_state(r, rng)
        y = rng.normal(0, 1, 3)
        F, u, W = mt.rhs(q, v, y)
        F0, _, _ = mt.rhs(q, v, np.zeros(3))
        z = np.concatenate([q, v])
        np.testing.assert_allclose(F0, W @ z, rtol=1e-9, atol=1e-9 * np.abs(F0).max())
        J, Jd = np.array(fns["jac"](q)), np.array(fns["jdot"](q, v))
        out = J @ S @ F[n:] + Jd @ S @ v + LAM * J @ S @ v
        np.testing.assert_allclose(out, y, atol=1e-9)


def test_modified_tip_line_runs_and_tracks():
    tr, mt, _ = line_runs()
    K = tr.t.size
    for key in ("p_ff", "tau_ff", "theta_d", "thetad_d"):
        assert mt[key].shape[0] == K and np.all(np.isfinite(mt[key]))
    r = robot("thesis-3dof")
    th0 = kinematics.ik(r, tr.p[0], -1.0)
    np.testing.assert_allclose(mt["theta_d"][0], th0, atol=1e-14)   # k = 0 only initialises
    assert mt["theta_d"][0, 1] < 0 and mt["theta_d"][-1, 1] < 0     # theta_2 < 0 branch
    np.testing.assert_allclose(mt["theta_d"][-1], [0.7645, -1.5309, 0.7664], atol=0.02)
    assert np.abs(mt["p_ff"] - tr.p).max() < 0.05                   # bounded, no blow-up
    err = np.abs(mt["pd_mu"] - tr.pd)
    bound = err.max()
    print(f"\nmodified output velocity error max |J_mu v - pd_d| = {bound:.3g} m/s "
          f"(x {err[:, 0].max():.3g}, y {err[:, 1].max():.3g}, phi {err[:, 2].max():.3g}); "
          f"peak |pd_d| = {np.abs(tr.pd).max():.3g}")
    assert err[0].max() == 0
    assert bound < 2e-4          # measured 9.5e-5 m/s at Ts = 1 ms: ROS2's O(Ts^2) error
    assert err[:, 2].max() < 1e-12   # phi's J is constant: the invariant is linear, exact


def test_tracking_residual_is_second_order():
    """The residual J_mu v - pd_d is integration error: it falls ~4x per halving of Ts."""
    r = robot("thesis-3dof")
    errs = []
    for Ts in (2e-3, 1e-3):
        tr = man.get("line", r, Ts, check_reach=False)
        inv = refsim.ModifiedTip(r, MU, LAM, d_ff(r), kinematics.ik(r, tr.p[0], -1.0), Ts)
        e = 0.0
        for k in range(int(round(1.3 / Ts)) + 1):
            inv.step(tr.p[k], tr.pd[k], tr.pdd[k])
            e = max(e, np.abs(inv.modified_velocity() - tr.pd[k]).max())
        errs.append(e)
    print(f"\ntracking residual 2 ms {errs[0]:.3g}, 1 ms {errs[1]:.3g}, "
          f"ratio {errs[0] / errs[1]:.2f}")
    assert 3.3 < errs[0] / errs[1] < 4.5


# =========================================================== (c) ROS2 order, RK4 stiffness

def test_reduced_solve_equals_full():
    """The contract's n x n reduction of (I - gamma h W) k = r is the full 2n solve."""
    r = robot("thesis-3dof")
    mt = refsim.ModifiedTip(r, MU, LAM, d_ff(r), [0.3, -1.0, 0.5], TS)
    rng = np.random.default_rng(2)
    n, h, g = r.n_q, TS, refsim.GAMMA
    q, v = random_state(r, rng)
    _, _, W = mt.rhs(q, v, np.zeros(3))
    Wq, Wv = W[n:, :n], W[n:, n:]
    r1, r2 = rng.normal(size=n), rng.normal(size=n)
    full = np.linalg.solve(np.eye(2 * n) - g * h * W, np.concatenate([r1, r2]))
    b = np.linalg.solve(np.eye(n) - g * h * Wv - g * g * h * h * Wq, r2 + g * h * Wq @ r1)
    a = r1 + g * h * b
    np.testing.assert_allclose(np.concatenate([a, b]), full, rtol=1e-12, atol=1e-12)


def _ff_state(r, Ts, T_end):
    tr = man.get("line", r, Ts, check_reach=False)
    inv = refsim.ModifiedTip(r, MU, LAM, d_ff(r), kinematics.ik(r, tr.p[0], -1.0), Ts)
    K = int(round(T_end / Ts))
    for k in range(K + 1):
        inv.step(tr.p[k], tr.pd[k], tr.pdd[k])
    return np.concatenate([inv.q, inv.v]), inv, tr


def test_ros2_second_order():
    """Halving Ts cuts the state error at t = 0.3 s by ~4 against an accurate solution
    (scipy Radau IIA, rtol 1e-10, on the same right-hand side with the exact y_d(t))."""
    r = robot("thesis-3dof")
    n, T_end = r.n_q, 0.3
    z2, _, _ = _ff_state(r, 2e-3, T_end)
    z1, inv, tr = _ff_state(r, 1e-3, T_end)
    zh, _, _ = _ff_state(r, 5e-4, T_end)

    def f(t, z):
        _, pd, pdd = tr.at(t)
        return inv.rhs(z[:n], z[n:], pdd[0] + LAM * pd[0])[0]
    z0 = np.concatenate([kinematics.ik(r, tr.p[0], -1.0), np.zeros(2 * n - 3)])
    sol = solve_ivp(f, (0.0, T_end), z0, method="Radau", rtol=1e-10, atol=1e-12)
    assert sol.success
    zr = sol.y[:, -1]
    rows = []
    for part, sl in (("q", slice(0, n)), ("v", slice(n, 2 * n))):
        e = [np.abs(z[sl] - zr[sl]).max() for z in (z2, z1, zh)]
        rows.append((part, e, e[0] / e[1], e[1] / e[2]))
    print("\nROS2 state error at t = 0.3 s vs Radau: "
          + "; ".join(f"{p}: 2 ms {e[0]:.3g}, 1 ms {e[1]:.3g}, 0.5 ms {e[2]:.3g}, "
                      f"ratios {a:.2f} {b:.2f}" for p, e, a, b in rows))
    for _, _, a, b in rows:
        assert 3.0 < a < 4.6 and 3.3 < b < 4.6


def test_rk4_at_1ms_diverges_on_the_same_rhs():
    r = robot("thesis-3dof")
    n = r.n_q
    tr = man.get("line", r, TS, check_reach=False)
    th0 = kinematics.ik(r, tr.p[0], -1.0)
    inv = refsim.ModifiedTip(r, MU, LAM, d_ff(r), th0, TS)
    _, _, W = inv.rhs(np.concatenate([th0, np.zeros(n - 3)]), np.zeros(n), np.zeros(3))
    lam_min = np.linalg.eigvals(W).real.min()
    print(f"\nfastest eigenvalue of W at theta_0: {lam_min:.4g} 1/s; "
          f"Ts * lambda_ = {TS * lam_min:.3g} (RK4 stable down to -2.785)")
    assert TS * lam_min < -2.785

    def F(t, z):
        _, pd, pdd = tr.at(t)
        return inv.rhs(z[:n], z[n:], pdd[0] + LAM * pd[0])[0]

    def rk4(h, steps):
        z = np.concatenate([th0, np.zeros(2 * n - 3)])
        for k in range(steps):
            t = k * h
            try:
                k1 = F(t, z)
                k2 = F(t + h / 2, z + h / 2 * k1)
                k3 = F(t + h / 2, z + h / 2 * k2)
                k4 = F(t + h, z + h * k3)
            except refsim.RuntimeFailure:
                return z, k
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(z)) or np.abs(z[n:]).max() > 1e6:
                return z, k + 1
        return z, steps
    _, k_div = rk4(TS, 200)
    print(f"explicit RK4 at 1 ms diverged after {k_div} steps")
    assert k_div < 200
    # not a bug in F: RK4 with a step inside its stability region stays with ROS2
    z_rk, k_ok = rk4(1e-4, 500)
    assert k_ok == 500
    z_ros, _, _ = _ff_state(r, 1e-4, 0.05)
    assert np.abs(z_rk - z_ros).max() < 1e-5


# =========================================================== rigid inverse and PD loop

def test_rigid_inverse():
    tr, _, rg = line_runs()
    np.testing.assert_allclose(rg["p_ff"], tr.p, atol=1e-12)
    th, thd = rg["theta_d"], rg["thetad_d"]
    np.testing.assert_allclose(np.gradient(th, TS, axis=0)[1:-1], thd[1:-1], atol=5e-5)
    thdd = np.gradient(thd, TS, axis=0)
    md = refsim.model(robot("thesis-3dof"))
    for k in (300, 750, 1200):
        _, _, _, Mrr, Crr = md.rigid(th[k], thd[k])
        np.testing.assert_allclose(rg["tau_ff"][k], Mrr @ thdd[k] + Crr @ thd[k], atol=2e-4)
    assert np.all(th[:, 1] < 0)      # branch fixed from theta_0
    with pytest.raises(kinematics.Unreachable):
        refsim.RigidInverse(robot("thesis-3dof"), th[0]).step([2.0, 0, 0], [0] * 3, [0] * 3)


def test_pd_loop_details():
    r = robot("thesis-3dof")
    th0 = np.array([0.95, -0.42, -0.53])
    Kp, Kd = refsim.THESIS_GAINS["thesis-3dof"]
    loop = refsim.PDLoop(r, Kp, Kd, TS, th0)
    md = refsim.model(r)
    q0 = np.concatenate([th0, np.zeros(4)])
    w, rho = md.omega_max(q0), md.rate_bound(q0)
    M = np.array({g.slot: g.fn for g in functions(r)}["mass"](q0))
    dmax = np.linalg.eigvals(np.linalg.solve(M, md.D_plant)).real.max()
    assert rho == pytest.approx(w + dmax) and dmax > 0               # damping counted
    assert loop.n_sub_rk4 == max(1, math.ceil(TS * rho / 0.5)) == 2   # the former RK4 rule
    assert refsim.PDLoop(r, Kp, Kd, 4e-3, th0).n_sub_rk4 == math.ceil(4e-3 * rho / 0.5) > 2
    assert loop.n_sub == loop.n_sub_ros == 1        # ROS34PW2: the slow modes (test_plant)
    for _ in range(20):          # at rest on the reference: stays at rest, exactly
        tau, p, th, qe = loop.step(np.zeros(3), th0, np.zeros(3))
    assert np.all(tau == 0) and np.all(th == th0) and np.all(qe == 0)
    # saturation and the quantised measurement
    lq = refsim.PDLoop(r, Kp, Kd, TS, th0, tau_max=2.0, quantum=2 * np.pi / 4000)
    tau, *_ = lq.step(np.zeros(3), th0 + 0.1, np.ones(3))
    th_m = np.round(th0 / lq.quantum) * lq.quantum
    expect = np.clip(Kp * (th0 + 0.1 - th_m) + Kd * 1.0, -2, 2)   # thd_m = 0 at k = 0
    np.testing.assert_allclose(tau, expect)
    th1 = lq.state[0][:3]
    tau2, _, thm2, _ = lq.step(np.zeros(3), th0, np.zeros(3))
    th_m1 = np.round(th1 / lq.quantum) * lq.quantum
    np.testing.assert_allclose(thm2, th1)
    np.testing.assert_allclose(
        tau2, np.clip(Kp * (th0 - th_m1) + Kd * (0 - (th_m1 - th_m) / TS), -2, 2))


# =========================================================== (d) closed loop

def _table(title, rows, labels, thesis=None):
    out = [title, f"{'':32s}" + "".join(f"{'Linf ' + c:>10s}" for c in labels)
           + "".join(f"{'L2 ' + c:>10s}" for c in labels) + "   peak |tau| N m"]
    for name, m in rows.items():
        out.append(f"{name:32s}" + "".join(f"{100 * v:10.3f}" for v in m["Linf"])
                   + "".join(f"{100 * v:10.3f}" for v in m["L2"])
                   + "   " + " ".join(f"{v:.2f}" for v in m["tau_peak"]))
    for name, v in (thesis or {}).items():
        out.append(f"{'thesis ' + name:32s}" + " " * 10 * len(labels)
                   + "".join(f"{x:10.2f}" for x in v))
    return "\n".join(out)


def test_closed_loop_line_modified_tip_beats_rigid():
    tr, mt, rg = line_runs()
    assert mt["n_sub"] == rg["n_sub"] == 1   # ROS34PW2, sub-steps from the slow modes
    rows = {"modified-tip FF": refsim.metrics(tr.t, tr.p, mt["p_ff"], mt["tau_ff"]),
            "modified-tip closed loop": refsim.metrics(tr.t, tr.p, mt["p"], mt["tau"]),
            "rigid FF closed loop": refsim.metrics(tr.t, tr.p, rg["p"], rg["tau"])}
    print("\n" + _table("line, thesis-3dof, x 1e-2 m or rad (mu 0.75, lambda_ 30, d 0.03, "
                        "Kp 125/75/60, Kd 100/50/25, Ts 1 ms)", rows, ("x", "y", "phi"),
                        refsim.THESIS_L2_LINE))
    ratio = rows["modified-tip closed loop"]["L2"] / rows["rigid FF closed loop"]["L2"]
    print("L2 ratio modified-tip / rigid, closed loop:", np.round(ratio, 3))
    assert np.all(ratio < 0.6)
    for m in rows.values():
        assert np.all(np.isfinite(m["L2"])) and np.all(m["Linf"] < 0.5)
    # same order as the thesis' feedforward figures (a different plant model: within 4x)
    ff = rows["modified-tip FF"]["L2"] * 100
    thesis = np.array(refsim.THESIS_L2_LINE["modified-tip FF"])
    assert np.all(ff < 4 * thesis) and np.all(ff > thesis / 4)


def test_closed_loop_single_link_modified_tip_beats_rigid():
    tr, mt, rg = single_runs()
    rows = {"modified-tip FF": refsim.metrics(tr.t, tr.p, mt["p_ff"], mt["tau_ff"]),
            "modified-tip closed loop": refsim.metrics(tr.t, tr.p, mt["p"], mt["tau"]),
            "rigid FF closed loop": refsim.metrics(tr.t, tr.p, rg["p"], rg["tau"])}
    print("\n" + _table("single-link slew 1.5 rad / 1.5 s, x 1e-2 rad (mu 0.75, lambda_ 30, "
                        "d 0.03, Kp 15, Kd 25)", rows, ("angle",)))
    k = int(round(1.2 / TS))
    R = robot("single-link").ee_x
    print(f"tip error at t = 1.2 s: FF {1e3 * R * (mt['p_ff'][k, 0] - tr.p[k, 0]):.1f} mm, "
          f"closed loop {1e3 * R * (mt['p'][k, 0] - tr.p[k, 0]):.1f} mm, rigid FF closed "
          f"loop {1e3 * R * (rg['p'][k, 0] - tr.p[k, 0]):.1f} mm (thesis 8 / 14 mm); "
          f"max |e|: modified tip {rows['modified-tip closed loop']['Linf'][0]:.3f} rad, "
          f"rigid {rows['rigid FF closed loop']['Linf'][0]:.3f} rad "
          f"(thesis experiment 0.024 / 0.188)")
    ratio = rows["modified-tip closed loop"]["L2"] / rows["rigid FF closed loop"]["L2"]
    print("L2 ratio modified-tip / rigid, closed loop:", np.round(ratio, 3))
    assert np.all(ratio < 0.5)
    assert rows["modified-tip closed loop"]["Linf"][0] < rows["rigid FF closed loop"]["Linf"][0] / 2
