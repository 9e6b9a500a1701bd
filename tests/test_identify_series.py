"""Identification from time series (modelgen/studies/identify.py: multiple shooting).

References independent of the fitted model: the project's C plant (mg_loop's
ROS34PW2 through Runtime.replay) for records without friction, and a scipy simulation
(DOP853 at rtol 1e-11) of the independent quadrature model `modelgen.checks.numref`
with the friction, actuator lag and one-sample delay written out below."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from modelgen.checks.numref import NumericModel
from modelgen.description import spec
from modelgen.studies import identify as idf

Ts = 1e-3


def _with_drives(tmp_path, viscous, coulomb, bandwidth):
    """single-link with joint friction and an actuator, as a description file."""
    text = (spec.ROBOTS_DIR / "single-link.toml").read_text()
    text = text.replace("[end_effector]",
                        "[actuator]\nbandwidth = %r\ndelay = 1\n\n[end_effector]" % bandwidth)
    text = text.replace("tip = {", "friction = { viscous = %r, coulomb = %r, velocity = 0.05 }"
                        "\ntip = {" % (viscous, coulomb), 1)
    f = tmp_path / "drives.toml"
    f.write_text(text)
    return spec.load(f)


def _scipy_record(robot, T, tau_c):
    """The plant with friction tau_f = b w + c tanh(w / v), the lag
    tau_a' = bw (u - tau_a) and u_k = tau_c[k - 1] (one-sample delay), integrated by
    DOP853 sample by sample with u held."""
    nm = NumericModel(robot)
    fr, bw = robot.bodies[0].friction, robot.actuator.bandwidth
    n = robot.n_q

    def rhs(t, x, u):
        q, v, ta = x[:n], x[n:2 * n], x[2 * n]
        tf = fr.viscous * v[0] + fr.coulomb * math.tanh(v[0] / fr.velocity)
        f = np.zeros(n)
        f[0] = ta - tf
        a = np.linalg.solve(nm.mass(q), f - nm.bias(q, v) - nm.D @ v - nm.K @ q)
        return np.concatenate([v, a, [bw * (u - ta)]])

    K = tau_c.size
    x = np.zeros(2 * n + 1)
    x[2 * n] = tau_c[0]
    theta = np.zeros(K)
    for k in range(K):
        theta[k] = x[0]
        if k == K - 1:
            break
        u = tau_c[k - 1] if k else tau_c[0]
        x = solve_ivp(rhs, (0, Ts), x, args=(u,), method="DOP853", rtol=1e-11,
                      atol=1e-13).y[:, -1]
    return theta


def test_friction_and_lag_fit_against_an_independent_scipy_plant(tmp_path):
    truth = dict(viscous=0.05, coulomb=0.1, bandwidth=200.0)
    true_robot = _with_drives(tmp_path, **truth)
    nominal = _with_drives(tmp_path, viscous=0.02, coulomb=0.05, bandwidth=300.0)
    t = np.arange(0, 0.4 + Ts / 2, Ts)
    tau = 0.3 + 0.8 * np.sin(2 * np.pi * 2 * t) + 0.4 * np.sin(2 * np.pi * 9 * t)
    theta = _scipy_record(true_robot, t[-1], tau)
    rec = idf.SeriesRecord(t, tau[:, None], theta[:, None], None, "scipy")
    keys = ["body.1.friction.viscous", "body.1.friction.coulomb", "actuator.bandwidth"]
    res = idf.identify(nominal, [rec], keys)
    assert res.converged, res.status
    # noise-free: the estimates are limited by RK4 at 1 ms against DOP853 (h omega_max =
    # 0.1: ~1e-9 rad on theta over the record) and the noise floor's weighting
    np.testing.assert_allclose(res.estimate, [truth["viscous"], truth["coulomb"],
                                              truth["bandwidth"]], rtol=2e-3)
    # the model without friction (or with the lag off) cannot explain the record
    off = [r for r in res.residuals if r["kind"] == "series"][0]
    assert np.max(np.abs(off["model"][:, 0] - theta)) < 1e-6


def _c_plant_record(seed, noise, T=0.5):
    """single-link's EI and tip mass perturbed, a record of the C plant
    (`identify.plant_record`, shared with benchmarks/identify.py --part montecarlo)."""
    robot = spec.load("single-link")
    keys = ["body.1.arm.EI", "body.1.tip.mass"]
    truth = np.array([40.0, 1.75])
    plant = idf.with_values(robot, idf.parse_keys(robot, keys), truth)
    return robot, keys, truth, idf.plant_record(robot, plant, T, noise, seed, Ts,
                                                f"c-{seed}")


@pytest.mark.slow
def test_c_plant_records_monte_carlo():
    """Eight records of the C plant (PD loop around the perturbed single-link, 0.3 s at
    1 kHz) with seeded encoder noise of 1e-4 rad: the estimates' errors divided by their
    SE have a mean within 3/sqrt(8) of 0 and a spread near 1."""
    zs = []
    for seed in range(8):
        robot, keys, truth, rec = _c_plant_record(seed, 1e-4, T=0.3)
        res = idf.identify(robot, [rec], keys)
        assert res.converged and res.identifiable
        assert abs(res.residuals[0]["sigma"][0] / 1e-4 - 1) < 0.1   # the noise estimate
        zs.append((res.estimate - truth) / res.se)
    zs = np.array(zs)
    assert np.all(np.abs(zs.mean(axis=0)) < 3 / math.sqrt(8) + 0.5), zs
    assert np.all((0.3 < zs.std(axis=0)) & (zs.std(axis=0) < 2.0)), zs
    assert np.mean(np.abs(zs) < 1.96) >= 0.75


def test_series_initial_states_and_report(tmp_path):
    robot, keys, truth, rec = _c_plant_record(11, 1e-4, T=0.3)
    res = idf.identify(robot, [rec], keys)
    assert res.converged
    assert np.all(np.abs(res.estimate - truth) < 4 * res.se)
    assert res.dof == rec.t.size - 2 - 2 * robot.n_q
    paths = idf.write_report(res, tmp_path / "rep")
    assert {p.name for p in paths} == {"identify.json", "residuals_series_1.png"}


def test_read_series_columns(tmp_path):
    robot = spec.load("thesis-3dof")
    f = tmp_path / "log.csv"
    f.write_text("t,tau1,tau2,tau3,theta1,theta2,theta3,tip1\n0,0,0,0,0,0,0,0\n")
    with pytest.raises(idf.IdentifyError, match="tip columns must be all of tip1,tip2,tip3"):
        idf.read_series(f, robot)
    f.write_text("t,tau1,tau2,tau3,theta1,theta2,theta3\n0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n"
                 "0.003,0,0,0,0,0,0\n")
    with pytest.raises(idf.IdentifyError, match="uniformly sampled"):
        idf.read_series(f, robot)
    f.write_text("t,tau1,tau2,tau3,theta1,theta2,theta3\n0,0,0,0,0,0,x\n")
    with pytest.raises(idf.IdentifyError, match="line 2: not a number"):
        idf.read_series(f, robot)


def test_plant_fmu_refuses_the_actuator_it_cannot_hold(tmp_path):
    """friction and [actuator] are modelled by identify, simulate's plant, export and the
    FMUs (tests/test_fmu_effects.py), except the plant FMU's drive: it offers model
    exchange, whose continuous states cannot hold the one-sample delay, so `--kind plant`
    refuses [actuator] (exit 2, naming it and pointing to --kind closed-loop) before
    anything is built or written."""
    import subprocess
    import sys
    src = spec.ROBOTS_DIR.joinpath("single-link.toml").read_text()
    src = src.replace('arm = { length = 0.978',
                      'friction = { viscous = 0.05 }\narm = { length = 0.978')
    f = tmp_path / "fr.toml"
    f.write_text(src + "\n[actuator]\nbandwidth = 300.0\n")
    spec.load(str(f))                       # the description itself is valid
    argv = ["fmu", str(f), "--kind", "plant", "--out", str(tmp_path / "p.fmu")]
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", *argv], capture_output=True,
                       text=True, stdin=subprocess.DEVNULL, timeout=120)
    assert r.returncode == 2, (argv, r.stderr)
    assert "[actuator]" in r.stderr and "--kind closed-loop" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fr.toml"]


def test_compiled_assembly_matches_the_vm_and_finite_differences(tmp_path):
    """The NLP's derivatives as IPOPT gets them (the gradient, the sparse defect Jacobian,
    the Gauss-Newton Hessian assembled from the interval sensitivities) against central
    differences of the objective and the defects, and the compiled one-sample functions
    against CasADi's VM, on a short record with friction and the actuator lag."""
    robot = _with_drives(tmp_path, viscous=0.05, coulomb=0.1, bandwidth=200.0)
    keys = ["body.1.arm.EI", "body.1.friction.viscous", "actuator.bandwidth"]
    params = idf.parse_keys(robot, keys)
    t = np.arange(0, 0.045 + Ts / 2, Ts)
    tau = 0.3 + 0.8 * np.sin(2 * np.pi * 5 * t)
    rng = np.random.default_rng(3)
    rec = idf.SeriesRecord(t, tau[:, None], 0.01 * rng.standard_normal((t.size, 1)), None, "x")
    model = idf.SeriesModel(robot, params)
    pb = idf._SeriesProblem(model, rec, 20)          # two full intervals and one of 5
    assert pb.blocks == [20, 20, 5]
    ev = idf._Evaluator(len(params), lambda z: (np.zeros(0), np.zeros((0, z.size)), []), [pb])
    w = np.concatenate([rng.uniform(-0.2, 0.2, len(params))]
                       + [g + 0.01 * rng.standard_normal(g.size) for g in pb.guess])
    d = ev.at(w, True)
    sp = ev.jac_g.sp
    Jg = np.zeros((ev.ng, ev.nw))
    rows, cols = sp.get_triplet()
    Jg[rows, cols] = d["jac_g"]
    H = np.zeros((ev.nw, ev.nw))
    rows, cols = ev.hess.sp.get_triplet()
    H[rows, cols] = d["hess"]

    def residuals(v):
        z, (X,) = ev._split(v)
        return pb.evaluate(X, z, False)["r"]
    eps = 1e-6
    Jr = np.zeros((residuals(w).size, ev.nw))
    for i in range(ev.nw):
        e = np.zeros(ev.nw)
        e[i] = eps * max(1.0, abs(w[i]))
        Jr[:, i] = (residuals(w + e) - residuals(w - e)) / (2 * e[i])
        Jg_fd = (ev.at(w + e, False)["g"] - ev.at(w - e, False)["g"]) / (2 * e[i])
        np.testing.assert_allclose(Jg[:, i], Jg_fd, rtol=1e-5, atol=1e-6 * (1 + np.abs(Jg).max()))
    r = residuals(w)
    np.testing.assert_allclose(d["grad"], Jr.T @ r, rtol=1e-5, atol=1e-6 * np.abs(Jr.T @ r).max())
    np.testing.assert_allclose(H, np.triu(Jr.T @ Jr), rtol=1e-5,
                               atol=1e-6 * np.abs(Jr.T @ Jr).max())
    # the compiled one-sample functions give CasADi's VM values
    idf.COMPILE = False
    try:
        vm = idf.SeriesModel(robot, params).steps(Ts, ("theta",))
    finally:
        idf.COMPILE = True
    cc = model.steps(Ts, ("theta",))
    assert [f.class_name() for f in cc] == ["External"] * 3      # compiled C
    assert [f.class_name() for f in vm] == ["SXFunction"] * 3
    args = [w[len(params) + 5:len(params) + 5 + model.nx], np.eye(model.nx),
            np.zeros((model.nx, len(params))), [0.4], w[:len(params)]]
    for a, b in zip(vm[1](*args), cc[1](*args)):
        np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-13, atol=1e-13)


def test_tip_acceleration_and_curvature_columns_against_an_independent_model(tmp_path):
    """tipacc1 and curvature1@0.3 of single-link from the independent quadrature model
    (numref: its own shape functions, psi'' and the output's J q'' + J' q'), simulated by
    DOP853: the fitted model's columns reproduce them (RK4 at 1 ms: to 1e-5 of each
    column's range), and EI and the tip mass come back to 1e-3 from theta, tipacc1 and
    curvature1@0.3 together; the columns read from a CSV, an unknown one refused."""
    robot = spec.load("single-link")
    keys = ["body.1.arm.EI", "body.1.tip.mass"]
    truth = np.array([40.0, 1.75])
    true_robot = idf.with_values(robot, idf.parse_keys(robot, keys), truth)
    nm = NumericModel(true_robot)
    n, xs = robot.n_q, 0.3
    t = np.arange(0, 0.2 + Ts / 2, Ts)
    tau = 0.5 * np.sin(2 * np.pi * 3 * t) + 0.3 * np.sin(2 * np.pi * 11 * t)

    def rhs(_, x, u):
        q, v = x[:n], x[n:]
        f = np.zeros(n)
        f[0] = u
        return np.concatenate([v, np.linalg.solve(nm.mass(q), f - nm.bias(q, v) - nm.D @ v
                                                  - nm.K @ q)])
    x = np.zeros(2 * n)
    cols = np.zeros((t.size, 3))
    psi2 = nm.shapes[0](np.array([xs]), 2)[0]
    for k in range(t.size):
        q, v = x[:n], x[n:]
        qdd = rhs(0, x, tau[k])[n:]
        cols[k] = [q[0], (nm.jac(q) @ qdd + nm.jdot_qd(q, v))[0], psi2 @ q[1:]]
        if k < t.size - 1:
            x = solve_ivp(rhs, (0, Ts), x, args=(tau[k],), method="DOP853", rtol=1e-11,
                          atol=1e-13).y[:, -1]
    f = tmp_path / "log.csv"
    f.write_text("t,tau1,theta1,tipacc1,curvature1@0.3\n" + "".join(
        ",".join(repr(float(v)) for v in (a, b, *row)) + "\n"
        for a, b, row in zip(t, tau, cols)))
    rec = idf.read_series(f, robot)
    assert rec.columns == ("tipacc1", "curvature1@0.3")
    res = idf.identify(robot, [rec], keys)
    assert res.converged, res.status
    np.testing.assert_allclose(res.estimate, truth, rtol=1e-3)
    model = [r for r in res.residuals if r["kind"] == "series"][0]
    assert model["columns"] == ["theta1", "tipacc1", "curvature1@0.3"]
    for j in range(3):
        err = np.abs(model["model"][:, j] - cols[:, j]).max()
        assert err < 1e-5 * np.ptp(cols[:, j]), (j, err, np.ptp(cols[:, j]))
    for bad, msg in (("curvature2@0.3", "body 2 has no flexible arm"),
                     ("curvature1@1.5", "outside body 1's arm"),
                     ("strain1", "unknown column 'strain1'")):
        f.write_text(f"t,tau1,theta1,{bad}\n0,0,0,0\n")
        with pytest.raises(idf.IdentifyError, match=msg):
            idf.read_series(f, robot)
