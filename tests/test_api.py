"""The public Python API (modelgen.api, docs/python.md) against independent references:
the planar model against the numpy quadrature reference (checks/numref.py), a URDF arm
against Pinocchio, batches against loops of single calls, fd against M^-1(...), fd_derivs
against central differences of fd, and the API's errors against the CLI's messages."""
import doctest
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import modelgen as mg
from modelgen import api
from modelgen.checks.numref import NumericModel

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "modelgen.cli", *map(str, args)],
                          capture_output=True, text=True, env=ENV, cwd=ROOT)


@pytest.fixture(scope="module")
def planar():
    return mg.build("thesis-3dof")


def _states(n, B, seed=0, scale=1.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (B, n)) * scale


def test_docstring_examples_run():
    res = doctest.testmod(api, extraglobs={"mg": mg, "np": np},
                          optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 20 and res.failed == 0


def test_docs_python_md_examples_run():
    res = doctest.testfile(str(ROOT / "docs" / "python.md"), module_relative=False,
                           globs={"mg": mg, "np": np}, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 15 and res.failed == 0


def test_package_exports_the_api_and_is_typed():
    assert mg.load is api.load and mg.build is api.build and mg.simulate is api.simulate
    assert set(mg.API) <= set(dir(mg))
    assert (Path(mg.__file__).parent / "py.typed").is_file()
    with pytest.raises(AttributeError):
        mg.no_such_name


def test_planar_model_matches_the_numpy_reference(planar):
    r = planar.robot
    ref = NumericModel(r)
    n, N = planar.n_q, planar.n_joints
    Q = _states(n, 6, 1)
    QD = _states(n, 6, 2, 3.0)
    TAU = _states(N, 6, 3, 20.0)
    for q, qd, tau in zip(Q, QD, TAU):
        M = planar.mass(q)
        Mr = ref.mass(q)
        # double rounding of O(10) sums of products of entries ~ max|M|: 1e-12 relative
        assert np.abs(M - Mr).max() <= 1e-12 * np.abs(Mr).max()
        hr = ref.bias(q, qd)
        assert np.abs(planar.bias(q, qd) - hr).max() <= 1e-12 * np.abs(Mr).max() * 9
        # sums of O(n) terms of the size of the largest entry: 1e-14 n relative
        for mine, theirs in ((planar.fk(q), ref.fk(q)), (planar.jacobian(q), ref.jac(q))):
            assert np.abs(mine - theirs).max() <= 1e-14 * n * max(1.0, np.abs(theirs).max())
        a = planar.fd(q, qd, tau)
        ar = ref.forward_dynamics(q, qd, tau)
        # a solve with M: the reference's error grows with cond(M)
        tol = 1e-13 * np.linalg.cond(Mr) * max(1.0, np.abs(ar).max())
        assert np.abs(a - ar).max() <= tol


def test_fd_is_m_inverse_of_the_forces(planar):
    n, N = planar.n_q, planar.n_joints
    q, qd, tau = _states(n, 1, 4)[0], _states(n, 1, 5)[0], _states(N, 1, 6, 10)[0]
    K, D = planar.c.K, planar.c.D
    f = np.r_[tau, np.zeros(n - N)] - planar.bias(q, qd) - K @ q - D @ qd
    a = planar.fd(q, qd, tau)
    M = planar.mass(q)
    assert np.abs(M @ a - f).max() <= 1e-12 * np.abs(M).max() * np.abs(a).max() * n


def test_fd_derivs_against_central_differences(planar):
    n, N = planar.n_q, planar.n_joints
    q, qd, tau = _states(n, 1, 7)[0], _states(n, 1, 8)[0], _states(N, 1, 9, 10)[0]
    q[N:] *= 1e-2               # elastic coordinates of a few cm at most: realistic stiff
    qd[N:] *= 1e-1              # forces, so that the rounding of fd below stays small
    a, dq, dqd, dtau = planar.fd_derivs(q, qd, tau)
    assert np.array_equal(a, planar.fd(q, qd, tau))
    assert dq.shape == (n, n) and dqd.shape == (n, n) and dtau.shape == (n, N)
    h = 1e-6     # central differences
    for J, which, size in ((dq, 0, n), (dqd, 1, n), (dtau, 2, N)):
        num = np.zeros((n, size))
        for k in range(size):
            e = np.zeros(size)
            e[k] = h
            args_p, args_m = [q, qd, tau], [q, qd, tau]
            args_p[which] = args_p[which] + e
            args_m[which] = args_m[which] - e
            num[:, k] = (planar.fd(*args_p) - planar.fd(*args_m)) / (2 * h)
        # truncation (h / l)^2 relative, l ~ 1e-2 the scale on which the elastic forces
        # bend (measured: 1e-6 at h = 1e-5, 1e-8 at h = 1e-6), plus rounding 10 eps |a| / h
        tol = 1e-7 * np.abs(J).max() + 10 * 2.2e-16 * np.abs(a).max() / h
        assert np.abs(J - num).max() <= tol


def test_batches_equal_loops_of_single_calls(planar):
    n, N = planar.n_q, planar.n_joints
    B = 7
    Q, QD, TAU = _states(n, B, 10), _states(n, B, 11), _states(N, B, 12)
    M = planar.mass(Q)
    assert M.shape == (B, n, n)
    for k in range(B):
        assert np.array_equal(M[k], planar.mass(Q[k]))
    h = planar.bias(Q, QD)
    p = planar.fk(Q)
    J = planar.jacobian(Q)
    a = planar.fd(Q, QD, TAU)
    d = planar.fd_derivs(Q, QD, TAU)
    assert h.shape == (B, n) and p.shape == (B, 3) and J.shape == (B, 3, n)
    assert [x.shape for x in d] == [(B, n), (B, n, n), (B, n, n), (B, n, N)]
    for k in range(B):
        assert np.array_equal(h[k], planar.bias(Q[k], QD[k]))
        assert np.array_equal(p[k], planar.fk(Q[k]))
        assert np.array_equal(J[k], planar.jacobian(Q[k]))
        assert np.array_equal(a[k], planar.fd(Q[k], QD[k], TAU[k]))
        for x, y in zip(d, planar.fd_derivs(Q[k], QD[k], TAU[k])):
            assert np.array_equal(x[k], y)
    assert planar.mass(np.zeros((0, n))).shape == (0, n, n)


def test_wrong_shapes_are_refused_with_the_expected_shape(planar):
    n, N = planar.n_q, planar.n_joints
    with pytest.raises(mg.InputError, match=rf"q must have shape \({n},\) or \(B, {n}\).*"
                                            r"got shape \(3,\)"):
        planar.mass(np.zeros(3))
    with pytest.raises(mg.InputError, match=r"got shape \(2, 3, 7\)"):
        planar.mass(np.zeros((2, 3, n)))
    with pytest.raises(mg.InputError, match=rf"tau must have shape \({N},\)"):
        planar.fd(np.zeros(n), np.zeros(n), np.zeros(n))
    # one state with a batch: refused, never broadcast
    with pytest.raises(mg.InputError, match="nothing is broadcast"):
        planar.bias(np.zeros((4, n)), np.zeros(n))
    with pytest.raises(mg.InputError, match="nothing is broadcast"):
        planar.fd(np.zeros((4, n)), np.zeros((3, n)), np.zeros((4, N)))
    with pytest.raises(mg.InputError, match=r"non-finite entry at index \(1, 2\)"):
        q = np.zeros((2, n))
        q[1, 2] = np.nan
        planar.mass(q)
    with pytest.raises(mg.InputError, match="array of numbers"):
        planar.mass("abc")
    with pytest.raises(TypeError, match="qd"):
        planar.bias(np.zeros(n))


def test_build_is_cached_and_reuses_the_disk_cache(tmp_path):
    m1 = mg.build("single-link")
    assert mg.build("single-link") is m1
    assert mg.build(mg.load("single-link")) is m1
    # a fresh process finds the library in the build cache: no compiler run
    code = ("import modelgen as mg, modelgen.native.build as b, subprocess\n"
            "calls = []\n"
            "orig = subprocess.run\n"
            "subprocess.run = lambda *a, **k: calls.append(a) or orig(*a, **k)\n"
            "mg.build('single-link'); print(len(calls))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=ENV, check=True).stdout.strip()
    assert out == "0"


def test_urdf_arm_against_pinocchio():
    pytest.importorskip("pinocchio", reason="pinocchio (pip install pin)")
    from modelgen.checks import spatial as spatial_checks
    arm_model = mg.build("dd-arm")
    arm = arm_model.robot
    pm = spatial_checks.pinocchio_model(arm)
    n = arm.n
    Q, QD = _states(n, 5, 13, 2.0), _states(n, 5, 14, 2.0)
    Mb = arm_model.mass(Q)
    pb, Rb = arm_model.fk(Q)
    for k, (q, qd) in enumerate(zip(Q, QD)):
        ref = spatial_checks.pinocchio_reference(pm, arm, q, qd, np.zeros(n))
        s = np.abs(ref["mass"]).max()
        assert np.abs(arm_model.mass(q) - ref["mass"]).max() <= 1e-12 * s
        assert np.array_equal(Mb[k], arm_model.mass(q))
        assert np.abs(arm_model.bias(q, qd) - ref["bias"]).max() <= 1e-12 * s * 4 * np.abs(qd).max() ** 2
        p, R = arm_model.fk(q)
        assert np.allclose(p, ref["p"], rtol=0, atol=1e-14) and np.allclose(R, ref["R"], atol=1e-14)
        assert np.array_equal(pb[k], p) and np.array_equal(Rb[k], R)
        assert np.allclose(arm_model.jacobian(q), ref["jac"], rtol=0, atol=1e-13)
        tau = ref["nle"] + ref["mass"] @ np.ones(n)
        assert np.allclose(arm_model.fd(q, qd, tau), np.ones(n), rtol=0, atol=1e-10)


# ------------------------------------------------------------------ errors = the CLI's

def _cli_error(*args):
    r = _cli(*args)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("modelgen: error: ")
    return line[len("modelgen: error: "):]


@pytest.mark.parametrize("cli,call", [
    (("simulate", "single-link", "--manoeuvre", "single-link-slew", "--mu", "1.5"),
     lambda: mg.simulate("single-link", "single-link-slew", mu=1.5)),
    (("simulate", "single-link", "--manoeuvre", "single-link-slew", "--kp", "1", "2"),
     lambda: mg.simulate("single-link", "single-link-slew", kp=[1, 2])),
    (("simulate", "single-link", "--manoeuvre", "single-link-slew", "--seed", "3"),
     lambda: mg.simulate("single-link", "single-link-slew", seed=3)),
    (("simulate", "thesis-3dof", "--manoeuvre", "line", "--theta-star", "0", "0", "0"),
     lambda: mg.simulate("thesis-3dof", "line", theta_star=[0, 0, 0])),
    (("simulate", "dd-arm", "--loop", "ct", "--mu", "0.5"),
     lambda: mg.simulate("dd-arm", loop="ct", mu=0.5)),
    (("simulate", "thesis-3dof", "--manoeuvre", "no-such"),
     lambda: mg.simulate("thesis-3dof", "no-such")),
    (("modes", "thesis-3dof", "--config", "1", "2"),
     lambda: mg.modes("thesis-3dof", config=[1, 2])),
    (("modes", "dd-arm"), lambda: mg.modes("dd-arm")),
    (("modes", "thesis-3dof", "--rigid"), lambda: mg.modes(mg.load("thesis-3dof", rigid=True))),
    (("stability", "thesis-3dof", "--config", "0", "1", "-1", "--grid", "5"),
     lambda: mg.stability("thesis-3dof", config=[0, 1, -1], grid=5)),
    (("stability", "single-link", "--out", "x"), lambda: mg.stability("single-link")),
    (("generate", "dd-arm", "--modes", "2", "--out", "x"), lambda: mg.load("dd-arm", modes=2)),
    (("generate", "thesis-3dof", "--end", "tip", "--out", "x"),
     lambda: mg.load("thesis-3dof", end="tip")),
    (("generate", "no-such-robot", "--out", "x"), lambda: mg.load("no-such-robot")),
    (("stability", "vertical-2link", "--config", "0.3"),
     lambda: mg.stability("vertical-2link", config=[0.3])),
])
def test_api_errors_have_the_cli_messages(cli, call):
    want = _cli_error(*cli)
    with pytest.raises((ValueError, mg.SpecError)) as e:
        call()
    assert str(e.value) == want


# ------------------------------------------------------------------ studies

def test_simulate_matches_the_cli_and_its_files(tmp_path):
    res = mg.simulate("single-link", "single-link-slew", mu=0.8, kp=[15], kd=[25])
    r = _cli("simulate", "single-link", "--manoeuvre", "single-link-slew", "--mu", "0.8",
             "--kp", "15", "--kd", "25", "--json", "--out", tmp_path / "o")
    assert r.returncode == 0, r.stderr
    cli = json.loads(r.stdout)
    mine = res.as_json()
    for k in ("feedforward", "closed_loop", "theta0", "settings", "samples"):
        assert mine[k] == cli[k], k
    df = res.to_pandas()
    import csv
    with open(tmp_path / "o" / "timeseries.csv") as f:
        rows = list(csv.reader(f))
    assert list(df.columns) == rows[0] and len(df) == len(rows) - 1 == len(res.t)
    assert np.array_equal(df.to_numpy(), np.array(rows[1:], float))
    assert df.attrs["units"]["t"] == "s" and df.attrs["units"]["theta_1"] == "rad"
    # the metrics from the arrays: L_inf of the closed-loop tip error
    assert np.isclose(np.abs(res.p_tip - res.p_d).max(axis=0)[0],
                      res.metrics["closed_loop"]["Linf"][0], rtol=1e-12, atol=0)
    fig = res.plot()
    assert len(fig.axes) == 2
    files = res.write(tmp_path / "w")
    assert {f.name for f in files} >= {"timeseries.csv", "summary.json"}
    assert all(f.is_file() for f in files)


def test_simulate_urdf_arm_loops():
    res = mg.simulate("dd-arm", loop="ct")
    assert isinstance(res, mg.ControlResult)
    r = _cli("simulate", "dd-arm", "--loop", "ct", "--json")
    cli = json.loads(r.stdout)
    strip = lambda d: {k: {m: v for m, v in x.items() if m != "wall_s"} for k, x in d.items()}
    assert strip(res.as_json()["loops"]) == strip(cli["loops"])
    df = res.to_pandas()
    assert set(df["loop"]) == {"ct"} and "tau_1" in df.columns


def test_modes_and_stability_match_the_cli():
    res = mg.modes("thesis-3dof", config=[0, 0.5, -0.5])
    cli = json.loads(_cli("modes", "thesis-3dof", "--config", "0", "0.5", "-0.5",
                          "--json").stdout)
    assert res.as_json() == cli
    df = res.to_pandas()
    assert np.array_equal(df["omega_rad_s"], res.omega)
    assert np.allclose(df["f_hz"] * 2 * np.pi, res.omega, rtol=1e-15)
    st = mg.stability("thesis-3dof", config=[0, 1.0, -1.0], mu=0.8)
    cli = json.loads(_cli("stability", "thesis-3dof", "--config", "0", "1", "-1", "--mu",
                          "0.8", "--json").stdout)
    assert json.loads(json.dumps(st.as_json())) == cli
    assert len(st.to_pandas()) == len(st.eigenvalues)
    mp = mg.stability("thesis-3dof", grid=3, theta2=(0.5, 1.5), theta3=(-1, 1))
    df = mp.to_pandas()
    assert len(df) == 9 and df["theta2_rad"].iloc[0] == 0.5
    # the map at a grid point equals the single-configuration scan there
    one = mg.stability("thesis-3dof", config=[0, 1.5, 1.0])
    assert np.isclose(df["mu_max"].iloc[-1], one.mu_max, rtol=0, atol=1e-4)


def test_simulate_inputs_are_the_commands_options():
    """The API's keywords of simulate are the command's option dests, with the same
    option, the same robots they apply to and the same defaults (so the CLI, a layer over
    api.planar_simulation / api.arm_simulation, refuses and defaults exactly as the API)."""
    from modelgen import cli
    p = cli.parser()
    sp = next(a for a in p._actions if a.dest == "cmd").choices["simulate"]
    scopes = sp.get_default("option_scopes")
    assert {k: (opt, scope, d) for k, opt, scope, d in api.simulate_inputs()} == scopes
    assert [k for k, *_ in api.simulate_inputs()] == list(scopes)


# ------------------------------------------------------------------ review of the API's edges

def test_huge_finite_inputs_are_refused_never_nan(planar):
    m, z, N = planar, np.zeros(planar.n_q), planar.n_joints
    with pytest.raises(mg.InputError, match=r"mass\(q\): q holds a joint angle of 1e\+300 rad"):
        m.mass(np.full(m.n_q, 1e300))
    big_qe = z.copy()
    big_qe[N:] = 1e300                 # elastic coordinates [m]: no angle bound, result inf
    with pytest.raises(mg.InputError, match=r"mass\(q\): the result is not finite"):
        m.mass(big_qe)
    with pytest.raises(mg.InputError, match=r"bias\(q, qd\): the result is not finite.*"
                       r"max \|qd\| = 1e\+200"):
        m.bias(z, np.full(m.n_q, 1e200))
    with pytest.raises(mg.InputError, match=r"fd\(q, qd, tau\): the result is not finite.*"
                       r"max \|tau\| = 1e\+308"):
        m.fd(z, z, np.full(N, 1e308))
    with pytest.raises(mg.InputError, match="not finite"):      # a batch, one bad row
        m.bias(np.zeros((2, m.n_q)), np.array([np.zeros(m.n_q), np.full(m.n_q, 1e200)]))
    q = z.copy()
    q[:N] = 1000.0                     # the bound itself is a configuration
    M = m.mass(q)
    assert np.all(np.isfinite(M)) and np.allclose(M, M.T)


def test_complex_and_boolean_arrays_are_refused(planar):
    q = np.zeros(planar.n_q, dtype=complex)
    q[1] = 1j
    with pytest.raises(mg.InputError, match=r"mass\(q\): q: needs real numbers, shape "
                       r"\(7,\) or \(B, 7\) \[rad and m\]; got a complex array"):
        planar.mass(q)
    with pytest.raises(mg.InputError, match="got a boolean array"):
        planar.bias(np.zeros(planar.n_q), np.zeros(planar.n_q, dtype=bool))
    with pytest.raises(mg.InputError, match=r"--config: needs real numbers, 3 joint angles "
                       r"\[rad\] \(shape \(3,\)\); got a complex array"):
        mg.modes("thesis-3dof", config=[0, 1j, 0])
    with pytest.raises(mg.InputError, match="--config: .*boolean"):
        mg.modes("thesis-3dof", config=[True, False, True])


def test_wrong_shape_vectors_name_the_expected_shape():
    with pytest.raises(mg.InputError) as e:
        mg.modes("thesis-3dof", config=np.zeros((1, 3)))
    assert str(e.value) == "--config: needs 3 joint angles [rad] (shape (3,)), got shape (1, 3)"
    with pytest.raises(mg.InputError) as e:
        mg.simulate("single-link", "single-link-slew", kp=np.array([[50.0]]))
    assert str(e.value) == ("--kp: needs 1 position gains [N m/rad] (shape (1,)), "
                            "got shape (1, 1)")


def test_lock_takes_one_joint_name_as_a_string():
    one = mg.load("dd-arm", lock="joint2")
    assert one.joint_names == mg.load("dd-arm", lock=["joint2"]).joint_names
    assert one.joint_names == ("joint1", "joint3")


def test_identify_errors_are_input_errors_and_failures_are_exported():
    with pytest.raises(mg.InputError, match="--data: no records"):
        mg.identify("clamped-beam", [], ["body.1.arm.EI"])
    from modelgen.emit.folder import OutputError
    from modelgen.studies.identify import FitFailed
    assert mg.FitFailed is FitFailed and issubclass(mg.FitFailed, RuntimeError)
    assert mg.OutputError is OutputError
    assert {"FitFailed", "OutputError"} <= set(mg.API) and \
        {"FitFailed", "OutputError"} <= set(api.__all__)
    text = (ROOT / "docs" / "python.md").read_text()
    assert "mg.FitFailed" in text and "mg.OutputError" in text


def test_animation_arguments_one_check_same_wording(tmp_path):
    sim = mg.simulate("single-link", "single-link-slew")
    with pytest.raises(mg.InputError, match="exaggeration: not a number: 'big'"):
        sim.animate(tmp_path / "a", exaggeration="big")
    res = mg.modes("clamped-beam", joints="locked")
    msgs = []
    for r in (sim, res):
        with pytest.raises(mg.InputError) as e:
            r.animate(tmp_path / "b", fps=1000)
        msgs.append(str(e.value))
    assert msgs == ["fps 1000: choose between 1 and 100 frames per second"] * 2
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_docs_state_the_load_options_the_code_takes():
    from modelgen.description import spec
    text = (ROOT / "docs" / "python.md").read_text()
    assert f"(1 … {spec.MAX_MODES}," in text and "`balance_inertia=True`" in text
    mg.load("thesis-3dof", modes=spec.MAX_MODES)
    with pytest.raises(mg.InputError, match=f"between 1 and {spec.MAX_MODES}"):
        mg.load("thesis-3dof", modes=spec.MAX_MODES + 1)
