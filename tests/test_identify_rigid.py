"""Rigid URDF arms: the joint-torque regressor against Pinocchio's
computeJointTorqueRegressor, and base parameters plus joint friction recovered from a
record whose torques come from Pinocchio's RNEA (an implementation independent of the
project's) with friction written out here."""
import numpy as np
import pytest

from modelgen.checks import spatial as spatial_checks
from modelgen.description import urdf
from modelgen.studies import identify_rigid as idr

pin = pytest.importorskip("pinocchio")


def _arm():
    return urdf.load("dd-arm")


def test_regressor_matches_pinocchio():
    arm = _arm()
    model = spatial_checks.pinocchio_model(arm)
    data = model.createData()
    Y, phi0 = idr.regressor(arm)
    rng = np.random.default_rng(0)
    pin_phi = np.concatenate([model.inertias[j].toDynamicParameters()
                              for j in range(1, model.njoints)])
    np.testing.assert_allclose(phi0, pin_phi, rtol=1e-12, atol=1e-14)
    for _ in range(5):
        q, qd, qdd = (rng.uniform(-2, 2, arm.n) for _ in range(3))
        qp = spatial_checks.pinocchio_q(model, q)
        ref = pin.computeJointTorqueRegressor(model, data, qp, qd, qdd)
        got = np.array(Y(q, qd, qdd))
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * np.abs(ref).max())
        np.testing.assert_allclose(got @ phi0, pin.rnea(model, data, qp, qd, qdd),
                                   rtol=1e-12, atol=1e-12)


def test_base_parameters_and_friction_from_a_record():
    arm = _arm()
    model = spatial_checks.pinocchio_model(arm)
    data = model.createData()
    n = arm.n
    Ts = 1e-3
    t = np.arange(0, 4 + Ts / 2, Ts)
    # an exciting trajectory: a few incommensurate sines per joint
    freqs = np.array([[0.5, 1.3, 2.9], [0.7, 1.9, 3.7], [0.9, 2.3, 4.1]])[:n]
    amps = np.array([[0.8, 0.4, 0.2], [0.6, 0.5, 0.25], [0.7, 0.3, 0.3]])[:n]
    th = sum(amps[:, k, None] * np.sin(2 * np.pi * freqs[:, k, None] * t) for k in range(3)).T
    thd = sum(amps[:, k, None] * 2 * np.pi * freqs[:, k, None]
              * np.cos(2 * np.pi * freqs[:, k, None] * t) for k in range(3)).T
    thdd = sum(-amps[:, k, None] * (2 * np.pi * freqs[:, k, None]) ** 2
               * np.sin(2 * np.pi * freqs[:, k, None] * t) for k in range(3)).T
    b, c, v = np.array([0.3, 0.1, 0.05])[:n], np.array([0.5, 0.2, 0.1])[:n], 0.01
    tau = np.array([pin.rnea(model, data, spatial_checks.pinocchio_q(model, th[k]), thd[k],
                             thdd[k]) for k in range(t.size)])
    tau += b * thd + c * np.tanh(thd / v)
    res = idr.identify_rigid(arm, t, tau, th, velocity=v, window=11)
    phi = np.concatenate([model.inertias[j].toDynamicParameters()
                          for j in range(1, model.njoints)])
    truth = res.combination @ np.concatenate([phi, b, c])
    # the rates and accelerations come from the filter (a quartic over 11 samples): its
    # error on the fastest sine (25.8 rad/s, half-window 5 ms) is ~(0.13)^5 / 5! of
    # the acceleration, a few 1e-7, which sets the tolerance
    np.testing.assert_allclose(res.estimate, truth, rtol=1e-5,
                               atol=1e-5 * np.abs(truth).max())
    assert n == 3 and res.rank < 10 * n + 2 * n          # some parameters are not identifiable alone
    # the friction coefficients are base parameters of their own
    for i in range(n):
        assert any(nm == f"body.{i + 1}.friction.viscous" for nm in res.names)


def test_cli_urdf_base_parameters(tmp_path, capsys):
    from modelgen.cli import main
    arm = _arm()
    model = spatial_checks.pinocchio_model(arm)
    data = model.createData()
    t = np.arange(0, 2 + 5e-4, 1e-3)
    th = np.stack([0.7 * np.sin(2 * np.pi * f * t) + 0.3 * np.sin(2 * np.pi * 2.7 * f * t)
                   for f in (0.6, 0.8, 1.1)], axis=1)
    thd = np.gradient(th, t, axis=0, edge_order=2)
    thdd = np.gradient(thd, t, axis=0, edge_order=2)
    tau = np.array([pin.rnea(model, data, spatial_checks.pinocchio_q(model, a), b, c)
                    for a, b, c in zip(th, thd, thdd)])
    f = tmp_path / "log.csv"
    rows = ["t,tau1,tau2,tau3,theta1,theta2,theta3"]
    rows += [",".join(repr(float(x)) for x in (tk, *tk_tau, *tk_th))
             for tk, tk_tau, tk_th in zip(t, tau, th)]
    f.write_text("\n".join(rows) + "\n")
    out = tmp_path / "base.toml"
    assert main(["identify", "dd-arm", "--data", str(f), "--fit", "inertial", "--out",
                 str(out)]) == 0
    import tomllib
    base = tomllib.loads(out.read_text())["base_parameter"]
    for row in base:
        assert abs(row["estimate"] - row["urdf"]) < 1e-2 * max(1.0, abs(row["urdf"]))
    assert main(["identify", "dd-arm", "--data", str(f), "--fit", "body.1.arm.EI",
                 "--out", str(out)]) == 2
    assert "a URDF arm takes --fit inertial" in capsys.readouterr().err
