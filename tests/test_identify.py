"""Identification from natural frequencies (modelgen/studies/identify.py).

References independent of the code under test: the exact clamped-mass frequency equation
(written out below), `modelgen.planar.modes` on a re-derived perturbed description (not
the affine model the fit uses), and the statistics of a seeded Monte Carlo study."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import t as student_t

from modelgen.description import spec
from modelgen.planar import modes
from modelgen.studies import identify as idf


def _records(robot, configs, joints, count, rel_sigma=None, rng=None):
    out = []
    for cfg in configs:
        w = modes.natural_frequencies(robot, cfg, joints)[:count]
        sigma = None if rel_sigma is None else rel_sigma * w
        if rng is not None:
            w = w + sigma * rng.standard_normal(w.size)
        out.append(idf.FrequencyRecord(np.array(cfg, float), joints, w, sigma))
    return out


THESIS_CONFIGS = ([0.0, 0.0, 0.0], [0.0, 1.0, 0.5], [0.0, -1.2, 1.0])


def test_noise_free_recovers_four_keys_to_solver_tolerance():
    robot = spec.load("thesis-3dof")
    keys = ["body.1.arm.EI", "body.2.arm.EI", "payload.mass", "body.2.armature"]
    truth = [40.0, 33.0, 2.6, 0.055]
    true_robot = idf.with_values(robot, idf.parse_keys(robot, keys), truth)
    res = idf.identify(robot, _records(true_robot, THESIS_CONFIGS, "free", 4), keys)
    assert res.converged and res.status == "Solve_Succeeded"
    np.testing.assert_allclose(res.estimate, truth, rtol=1e-9)
    assert res.identifiable
    # the fitted description loads (spec.parse) and gives back the estimates
    text = idf.fitted_toml(res)
    back = spec.parse(spec.tomllib.loads(text), "fitted")
    for prm, v in zip(res.params, res.estimate):
        assert idf.prm_value(back, prm) == v
    np.testing.assert_allclose(modes.natural_frequencies(back, THESIS_CONFIGS[1], "free"),
                               modes.natural_frequencies(true_robot, THESIS_CONFIGS[1],
                                                         "free"), rtol=1e-9)


def _clamped_mass_betas(alpha, gamma, k):
    """Roots of the clamped beam with a tip mass Mt and rotary inertia J at x = L:
    with w(x) = A (cosh - cos)(b x/L) + B (sinh - sin)(b x/L), the end conditions
    EI w''(L) = J w^2 w'(L), EI w'''(L) = -Mt w^2 w(L) give, divided by cosh b,
    F(b) = 1 + cos b cosh b + a b (cos b sinh b - sin b cosh b)
           - g b^3 (cosh b sin b + sinh b cos b) + a g b^4 (1 - cos b cosh b),
    a = Mt / (rho A L), g = J / (rho A L^3), omega = b^2 sqrt(EI / (rho A L^4))."""
    def F(b):
        c, s, ch, sh = math.cos(b), math.sin(b), math.cosh(b), math.sinh(b)
        return (1 + c * ch + alpha * b * (c * sh - s * ch) - gamma * b ** 3 * (ch * s + sh * c)
                + alpha * gamma * b ** 4 * (1 - c * ch)) / ch
    grid = np.arange(1e-6, 4 * k + 8, 1e-3)
    v = np.array([F(b) for b in grid])
    roots = [brentq(F, grid[i], grid[i + 1], xtol=1e-15)
             for i in np.nonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0]]
    return np.array(roots[:k])


def test_clamped_beam_fit_against_the_exact_frequency_equation():
    robot = spec.load("clamped-beam")          # 10 polynomial modes, joint locked
    body = robot.bodies[0]
    L, m, J = body.arm.length, body.arm.mass, body.tip.inertia
    EI_true, Mt_true = 41.5, 1.5
    rhoA = m / L
    b = _clamped_mass_betas(Mt_true / (rhoA * L), J / (rhoA * L ** 3), 3)
    w = b ** 2 * np.sqrt(EI_true / (rhoA * L ** 4))
    rec = idf.FrequencyRecord(np.zeros(1), "locked", w, None)
    res = idf.identify(robot, [rec], ["body.1.arm.EI", "body.1.tip.mass"])
    assert res.converged
    # 10 assumed modes: the first three frequencies converge from above to ~1e-9
    np.testing.assert_allclose(res.estimate, [EI_true, Mt_true], rtol=1e-6)
    np.testing.assert_allclose(res.residuals[0]["model"], w, rtol=1e-7)


def test_monte_carlo_unbiased_and_intervals_cover():
    """100 synthetic record sets (3 configurations x 4 frequencies, sigma 0.5 %, seeded):
    estimates unbiased within their standard errors, 95 % intervals covering the truth in
    90-99 % of the records."""
    robot = spec.load("thesis-3dof")
    keys = ["body.1.arm.EI", "payload.mass"]
    truth = np.array([34.0, 2.2])
    true_robot = idf.with_values(robot, idf.parse_keys(robot, keys), truth)
    clean = _records(true_robot, THESIS_CONFIGS, "free", 4)
    rng = np.random.default_rng(20261222)
    est, se, cover = [], [], []
    for _ in range(100):
        recs = [idf.FrequencyRecord(r.config, r.joints,
                                    r.frequencies * (1 + 0.005 * rng.standard_normal(4)),
                                    0.005 * r.frequencies) for r in clean]
        res = idf.identify(robot, recs, keys)
        assert res.converged
        est.append(res.estimate)
        se.append(res.se)
        cover.append((res.ci95[:, 0] <= truth) & (truth <= res.ci95[:, 1]))
    est, se, cover = map(np.array, (est, se, cover))
    bias = est.mean(axis=0) - truth
    # the mean of 100 estimates has standard error ~ se / 10
    assert np.all(np.abs(bias) < 3 * se.mean(axis=0) / 10), (bias, se.mean(axis=0))
    # the stated SE matches the spread of the estimates (within the Monte Carlo's own 20 %)
    np.testing.assert_allclose(est.std(axis=0, ddof=1), se.mean(axis=0), rtol=0.25)
    rate = cover.mean()
    assert 0.90 <= rate <= 0.99, rate


def test_inseparable_combination_reported_not_written():
    """Locked clamped beam: scaling EI and every mass and inertia together leaves every
    frequency unchanged, so the four keys cannot be separated."""
    robot = spec.load("clamped-beam")
    keys = ["body.1.arm.EI", "body.1.arm.mass", "body.1.tip.mass", "body.1.tip.inertia"]
    rec = _records(robot, [[0.0]], "locked", 4)
    res = idf.identify(robot, rec, keys)
    assert not res.identifiable
    combo = res.inseparable[0]["combination"]
    assert set(combo) == set(keys)
    w = np.array([combo[k] for k in keys])
    np.testing.assert_allclose(w / w[0], [1, 1, 1, 1], atol=1e-6)   # equal relative changes
    assert np.all(np.isinf(res.se))
    with pytest.raises(idf.FitFailed, match="cannot separate"):
        idf.fitted_toml(res)


def test_a_key_the_data_cannot_reach_is_refused():
    robot = spec.load("clamped-beam")
    rec = _records(robot, [[0.0]], "locked", 3)
    with pytest.raises(idf.IdentifyError, match="damping.d: the data cannot reach"):
        idf.identify(robot, rec, ["body.1.arm.EI", "damping.d"])
    # the hub sits on the locked joint: no locked-joint frequency depends on its mass
    with pytest.raises(idf.IdentifyError, match="body.1.hub.mass: the data cannot reach"):
        idf.identify(robot, rec, ["body.1.hub.mass"])


@pytest.mark.parametrize("key, message", [
    ("body.4.arm.EI", "body 4 does not exist"),
    ("body.3.arm.EI", "body 3 has no arm"),
    ("body.1.arm.length", "moves the kinematics"),
    ("body.1.arm.stiffness", "unknown key 'stiffness'"),
    ("payload.weight", "unknown key 'weight'"),
    ("gravity", "unknown key"),
    ("body.x.armature", "1-based body number"),
])
def test_bad_keys(key, message):
    with pytest.raises(idf.IdentifyError, match=message):
        idf.parse_key(spec.load("thesis-3dof"), key)


@pytest.mark.parametrize("table, message", [
    ({"config": [0.0], "frequencies": [5.0, 3.0]}, "ascending"),
    ({"config": [0.0, 1.0], "frequencies": [5.0]}, "expected 1 values"),
    ({"config": [0.0], "frequencies": [5.0], "sigma": [0.1, 0.2]}, "expected 1 values"),
    ({"config": [0.0], "frequencies": [5.0], "sigma": [0.0]}, "positive"),
    ({"config": [0.0], "frequencies": [5.0], "joints": "clamped"}, "free, locked"),
    ({"config": [0.0], "frequencies": [float("nan")]}, "finite"),
    ({"config": [0.0]}, "frequencies: missing"),
    ({"config": [0.0], "frequencies": [1.0, 2.0, 3.0]}, "only 2 elastic"),
    ({"config": [0.0], "frequencies": [5.0], "freq": 1}, "freq: unknown key"),
])
def test_bad_frequency_records(table, message):
    with pytest.raises(idf.IdentifyError, match=message):
        idf.frequency_record(table, spec.load("single-link"))


def test_read_frequencies_file(tmp_path):
    f = tmp_path / "hammer.toml"
    f.write_text('[[measurement]]\nconfig = [0.0]\njoints = "free"\n'
                 'frequencies = [27.9, 102.7]\nsigma = [0.1, 0.3]\n')
    recs = idf.read_frequencies(f, spec.load("single-link"))
    assert recs[0].joints == "free" and recs[0].frequencies.tolist() == [27.9, 102.7]
    f.write_text("[[measurement]]\nconfig = [0.0\n")
    with pytest.raises(idf.IdentifyError, match="invalid TOML"):
        idf.read_frequencies(f, spec.load("single-link"))


def test_ipopt_not_converging_is_never_written():
    robot = spec.load("single-link")
    true_robot = idf.with_values(robot, idf.parse_keys(robot, ["body.1.arm.EI"]), [50.0])
    rec = _records(true_robot, [[0.0]], "free", 2)
    res = idf.identify(robot, rec, ["body.1.arm.EI"], max_iter=1)
    assert not res.converged and res.status == "Maximum_Iterations_Exceeded"
    with pytest.raises(idf.FitFailed, match="did not converge"):
        idf.fitted_toml(res)


def test_standard_error_formula_on_a_one_key_fit():
    """One key, single-link, free joints: ω_i ∝ sqrt(EI) for a fixed mass distribution,
    so d ω_i / d EI = ω_i / (2 EI) exactly; the SE is s / |J| with J = that column."""
    robot = spec.load("single-link")
    rng = np.random.default_rng(3)
    recs = _records(robot, [[0.0]] * 3, "free", 2, rel_sigma=0.01, rng=rng)
    res = idf.identify(robot, recs, ["body.1.arm.EI"])
    EI = res.estimate[0]
    J = np.concatenate([r["model"] / (2 * EI) / r["sigma"] for r in res.residuals])
    r = np.concatenate([r["weighted_residual"] for r in res.residuals])
    s2 = r @ r / (r.size - 1)
    np.testing.assert_allclose(res.se[0], math.sqrt(s2 / (J @ J)), rtol=1e-6)
    q = student_t.ppf(0.975, r.size - 1)
    np.testing.assert_allclose(res.ci95[0], [EI - q * res.se[0], EI + q * res.se[0]])


# ------------------------------------------------------------------ the command

def _hammer(tmp_path, robot_name="single-link", ei=40.0):
    robot = spec.load(robot_name)
    true_robot = idf.with_values(robot, idf.parse_keys(robot, ["body.1.arm.EI"]), [ei])
    w = modes.natural_frequencies(true_robot, [0.0], "free")
    f = tmp_path / "hammer.toml"
    f.write_text(f'[[measurement]]\nconfig = [0.0]\njoints = "free"\n'
                 f'frequencies = [{float(w[0])!r}, {float(w[1])!r}]\n')
    return f


def test_cli_fits_writes_and_round_trips(tmp_path, capsys):
    from modelgen.cli import main
    data = _hammer(tmp_path)
    out = tmp_path / "fitted.toml"
    rc = main(["identify", "single-link", "--data", str(data), "--fit", "body.1.arm.EI",
               "--out", str(out), "--report", str(tmp_path / "rep")])
    assert rc == 0
    assert "body.1.arm.EI" in capsys.readouterr().out
    back = spec.load(out)
    assert back.bodies[0].arm.EI == pytest.approx(40.0, rel=1e-9)
    assert (tmp_path / "rep" / "identify.json").exists()
    assert (tmp_path / "rep" / "residuals_frequencies.png").stat().st_size > 1000


@pytest.mark.parametrize("fit, text, message", [
    (["body.1.arm.EI", "damping.d"], None, "damping.d: the data cannot reach"),
    (["body.1.arm.Ei"], None, "unknown key 'Ei'"),
    (["body.1.arm.EI"], "t,tau1,theta2\n0,0,0\n", "missing column(s) theta1"),
    (["body.1.arm.EI"], "t,tau1,theta1\n0,0,0\n0.002,0,0\n0.001,0,0\n", "not increasing"),
    (["body.1.arm.EI"], "t,tau1,theta1\n0,0,0\n0.001,nan,0\n0.002,0,0\n",
     "line 3, column tau1: nan is not finite"),
    (["body.1.arm.EI"], "t,tau1,theta1,speed\n0,0,0,0\n", "unknown column 'speed'"),
])
def test_cli_bad_input_exit_2_nothing_written(tmp_path, capsys, fit, text, message):
    from modelgen.cli import main
    data = _hammer(tmp_path)
    if text is not None:
        data = tmp_path / "log.csv"
        data.write_text(text)
    out = tmp_path / "fitted.toml"
    rc = main(["identify", "single-link", "--data", str(data), "--fit", *fit,
               "--out", str(out)])
    assert rc == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_cli_not_converged_exit_1_nothing_written(tmp_path, capsys):
    from modelgen.cli import main
    out = tmp_path / "fitted.toml"
    rc = main(["identify", "single-link", "--data", str(_hammer(tmp_path)), "--fit",
               "body.1.arm.EI", "--out", str(out), "--max-iter", "1"])
    assert rc == 1
    assert "did not converge" in capsys.readouterr().err
    assert not out.exists()


# ------------------------------------------------------------------ friction and actuator keys

def _single_link_data():
    return spec.tomllib.loads((spec.ROBOTS_DIR / "single-link.toml").read_text())


def test_friction_and_actuator_parse_and_default_off():
    base = spec.load("single-link")
    assert base.bodies[0].friction is None and base.actuator is None
    d = _single_link_data()
    d["body"][0]["friction"] = {"viscous": 0.05, "coulomb": 0.2}
    d["actuator"] = {"bandwidth": 300.0, "delay": 1}
    r = spec.parse(d, "x")
    fr = r.bodies[0].friction
    assert (fr.viscous, fr.coulomb, fr.stribeck, fr.velocity) == (0.05, 0.2, None, 0.01)
    assert (r.actuator.bandwidth, r.actuator.delay) == (300.0, 1)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["body"][0].update(friction={"viscus": 0.1}), "body[1].friction.viscus: unknown key"),
    (lambda d: d["body"][0].update(friction={"coulomb": -1.0}), "not plausible"),
    (lambda d: d["body"][0].update(friction={"velocity": 0.0}), "friction.velocity"),
    (lambda d: d.update(actuator={"delay": 2}), "actuator.delay: must be at most 1"),
    (lambda d: d.update(actuator={"bandwidth": 0.0}), "actuator.bandwidth"),
])
def test_friction_and_actuator_bad_values(edit, message):
    d = _single_link_data()
    edit(d)
    with pytest.raises(spec.SpecError, match=message.replace("[", r"\[").replace("]", r"\]")):
        spec.parse(d, "x")


def test_friction_keys_round_trip_in_the_fitted_description():
    robot = spec.load("single-link")
    keys = ["body.1.friction.viscous", "body.1.friction.coulomb"]
    prm = idf.parse_keys(robot, keys)
    res = idf.Result(robot=robot, fitted=None, keys=keys, nominal=np.zeros(2),
                     estimate=np.array([0.031, 0.12]), se=np.ones(2), correlation=np.eye(2),
                     ci95=np.zeros((2, 2)), singular_values=np.ones(2), inseparable=[],
                     residuals=[], status="Solve_Succeeded", iterations=1, converged=True,
                     dof=1, s2=1.0, cost=0.0, params=prm)
    back = spec.parse(spec.tomllib.loads(idf.fitted_toml(res)), "fitted")
    assert (back.bodies[0].friction.viscous, back.bodies[0].friction.coulomb) == (0.031, 0.12)
    with pytest.raises(idf.IdentifyError, match="no \\[actuator\\] bandwidth"):
        idf.parse_key(robot, "actuator.bandwidth")
    with pytest.raises(idf.IdentifyError, match="shape the curve"):
        idf.parse_key(robot, "body.1.friction.velocity")


# ------------------------------------------------------------------ refused before the fit

@pytest.mark.parametrize("where, message", [
    ("out-under-file", "--out "), ("out-proc", "--out /proc/f.toml"),
    ("report-proc", "--report /proc/rep")])
def test_cli_outputs_checked_before_the_fit(tmp_path, capsys, monkeypatch, where, message):
    from modelgen.cli import main
    called = []
    monkeypatch.setattr(idf, "identify", lambda *a, **k: called.append(1))
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = {"out-under-file": str(afile / "f.toml"), "out-proc": "/proc/f.toml"}.get(
        where, str(tmp_path / "fitted.toml"))
    extra = ["--report", "/proc/rep"] if where == "report-proc" else []
    rc = main(["identify", "single-link", "--data", str(_hammer(tmp_path)), "--fit",
               "body.1.arm.EI", "--out", out, *extra])
    err = capsys.readouterr().err
    assert rc == 2 and not called
    assert message in err and ".modelgen-probe" not in err and "tmp" not in err.split(message)[0]
    assert not (tmp_path / "fitted.toml").exists()


def test_cli_more_keys_than_data_values_refused_no_nan(tmp_path, capsys):
    from modelgen.cli import main
    out = tmp_path / "fitted.toml"
    rc = main(["identify", "single-link", "--data", str(_hammer(tmp_path)), "--fit",
               "body.1.arm.EI", "body.1.arm.mass", "body.1.armature", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 2, cap.err
    assert "--fit: 3 keys but the data give only 2 values" in cap.err
    assert "nan" not in (cap.out + cap.err).lower()
    assert not out.exists()


@pytest.mark.parametrize("robot_name, text, message, absent", [
    ("single-link", "t,tau1,theta1\n0,0,0\n0.001,0,0\n0.0026,0,0\n0.003,0,0\n",
     "t must be uniformly sampled (steps from 0.0004", "np.float64"),
    ("single-link", "t,tau1,theta1\n0,0,0\n0.002,0,0\n0.001,0,0\n",
     "(0.002 then 0.001)", "np.float64"),
    ("dd-arm", "t,tau1\n0,0\n", "(header must be t,tau1,tau2,tau3,theta1,theta2,theta3)",
     "[,]"),
])
def test_cli_csv_messages_plain(tmp_path, capsys, robot_name, text, message, absent):
    from modelgen.cli import main
    data = tmp_path / "log.csv"
    data.write_text(text)
    fit = "inertial" if robot_name == "dd-arm" else "body.1.arm.EI"
    rc = main(["identify", robot_name, "--data", str(data), "--fit", fit,
               "--out", str(tmp_path / "f.toml")])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and absent not in err, err
