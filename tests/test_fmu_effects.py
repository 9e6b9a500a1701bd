"""The plant effects (joint friction, the drive's lag and delay; docs/runtime.md
"Friction, drive lag and delay") in the FMUs, checked with FMPy:

- the closed-loop FMU (co-simulation, mg_loop with friction, a 1000 rad/s lag and the
  one-sample delay) against `modelgen simulate`'s run of the same description: the same
  runtime with the same arithmetic, so within 1e-12 relative;
- the plant FMU's co-simulation with friction against the same run's plant driven by
  its recorded torques (1e-12);
- the plant FMU's model exchange with friction (CVode) against the independent numpy
  plant refsim.PDLoop._rhs integrated by scipy's DOP853, and its directional
  derivatives (friction's slope in the qd columns) against central differences;
- the refusal of [actuator] for the plant FMU (it offers model exchange), naming the key.
Run with -s to see the figures."""
from dataclasses import replace

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from modelgen.checks import refsim  # noqa: E402
from modelgen.description import spec  # noqa: E402
from modelgen.fmi import fmu  # noqa: E402
from test_fmu import _me_jacobians, _rel, _signal, _stack  # noqa: E402

TS = 1e-3
# the transition velocities of the size of the joint rates below, so that the friction
# slope (and with it the qd columns of the Jacobian) is not negligible anywhere
FR = spec.Friction(viscous=0.02, coulomb=0.1, stribeck=0.15, stribeck_velocity=0.4,
                   velocity=0.3)


def with_effects(r, actuator=None):
    return replace(r, bodies=tuple(replace(b, friction=FR) for b in r.bodies),
                   actuator=actuator)


@pytest.fixture(scope="module")
def fx():
    """single-link with friction, a drive lag and the delay; `simulate`'s run of it."""
    from modelgen.studies.simulate import Settings, gains, run
    r = with_effects(spec.load("single-link"), spec.Actuator(bandwidth=1000.0, delay=1))
    st = Settings()
    res = run(r, "single-link-slew", st)
    kp, kd = gains(r, st)
    return r, res, list(kp), list(kd)


def test_closed_loop_fmu_with_effects_equals_simulate(fx, tmp_path):
    """The closed-loop FMU with its built-in slew against `simulate`'s run (whose closed
    loop moves off the friction-free one: test_friction_plant)."""
    r, res, kp, kd = fx
    tr, out = res.traj, res.out
    info = fmu.build(r, "closed-loop", tmp_path / "cl.fmu", 2, theta0=list(res.theta0),
                     params=res.params, kp=kp, kd=kd,
                     manoeuvre=fmu.Manoeuvre("slew", tr.p, tr.pd, tr.pdd))
    K = len(tr.t)
    names = [f"q[{i + 1}]" for i in range(r.n_q)] + ["tau[1]"]
    rr = fmpy.simulate_fmu(str(info["path"]), fmi_type="CoSimulation", stop_time=(K - 1) * TS,
                           output_interval=TS, output=names)
    eq, et = _rel(_stack(rr, "q", r.n_q), out["q"]), _rel(_stack(rr, "tau", 1)[1:],
                                                          out["tau"][:-1])
    print(f"\nclosed-loop FMU with effects vs simulate: q {eq:.1e}, tau {et:.1e} relative")
    assert eq <= 1e-12 and et <= 1e-12


@pytest.fixture(scope="module")
def plant_fmu(fx, tmp_path_factory):
    r, res, _, _ = fx
    rf = replace(r, actuator=None)             # friction only: the plant FMU's effects
    d = tmp_path_factory.mktemp("fxplant")
    return rf, fmu.build(rf, "plant", d / "plant.fmu", 2, theta0=list(res.theta0))


def test_plant_cs_with_friction_equals_the_loop_plant(fx, plant_fmu):
    """The co-simulation plant driven by torques: the C loop's plant (mg_loop with
    Kp = Kd = 0) under the same torques, through simulate's runtime. The torques: those
    the closed loop of `simulate` applied (its own plant has the lag too, so this plant
    moves on its own path; the reference is the open-loop C plant)."""
    from test_friction_plant import FxPlant
    rf, info = plant_fmu
    _, res, _, _ = fx
    tau = res.out["tau"][:400]
    K = len(tau)
    rr = fmpy.simulate_fmu(str(info["path"]), fmi_type="CoSimulation", stop_time=(K - 1) * TS,
                           output_interval=TS, input=_signal([("tau", tau)], TS),
                           output=[f"q[{i + 1}]" for i in range(rf.n_q)])
    c = FxPlant(rf, list(res.theta0), [0.0], [0.0])
    qs = []
    for k in range(K):
        qs.append(c.state()[0])
        c.step(tau[k], [0.0], [0.0])
    e = _rel(_stack(rr, "q", rf.n_q), np.array(qs))
    print(f"\nplant FMU (CS) with friction vs the C loop plant: {e:.1e} relative")
    assert e <= 1e-12


def test_plant_me_with_friction_matches_numpy_reference(fx, plant_fmu):
    """Model exchange, CVode, the torque held by input events, against refsim's numpy
    plant (its own mass, bias, K, D and friction_torque, from the text of
    docs/runtime.md) integrated by DOP853 at rtol 1e-12 interval by interval; a 1 N m
    sine of 5 Hz moves the joint at rates of ~1 rad/s, across the friction's transition.
    The difference is CVode's own error: 4.7e-7 of the motion at rtol 1e-10 (as without
    friction: 4.4e-7), falling ~160x at rtol 1e-12 (2.9e-9); asserted: <= 1e-6 and
    falling by more than 30, so the two integrate the same ODE."""
    from scipy.integrate import solve_ivp
    rf, info = plant_fmu
    _, res, _, _ = fx
    K = 301
    tau = (1.0 * np.sin(2 * np.pi * 5 * TS * np.arange(K)))[:, None]
    t = np.repeat(np.arange(K) * TS, 2)[1:]
    sig = np.zeros(len(t), dtype=[("time", float), ("tau[1]", float)])
    sig["time"] = t
    sig["tau[1]"] = np.repeat(tau, 2, axis=0)[:-1, 0]
    names = [f"q[{i + 1}]" for i in range(rf.n_q)]
    q_me = []
    for rtol in (1e-10, 1e-12):
        me = fmpy.simulate_fmu(str(info["path"]), fmi_type="ModelExchange", solver="CVode",
                               relative_tolerance=rtol, stop_time=(K - 1) * TS,
                               output_interval=TS, input=sig, output=names)
        _, idx = np.unique(np.round(me["time"] / TS).astype(int), return_index=True)
        q_me.append(_stack(me, "q", rf.n_q)[idx])
    pl = refsim.PDLoop(rf, [0.0], [0.0], TS, list(res.theta0))
    z = np.concatenate([pl.q, pl.v])
    ref = [z[:rf.n_q].copy()]
    for k in range(K - 1):
        s = solve_ivp(lambda _t, x: pl._rhs(x, tau[k]), (0, TS), z, method="DOP853",
                      rtol=1e-12, atol=1e-14)
        z = s.y[:, -1]
        ref.append(z[:rf.n_q].copy())
    ref = np.array(ref)
    rates = np.abs(np.diff(ref[:, 0])).max() / TS
    move = np.abs(ref - ref[0]).max()
    err, fine = (np.abs(q - ref).max() for q in q_me)
    print(f"\nME (CVode) with friction vs numpy + DOP853: {err / move:.2e} (rtol 1e-10), "
          f"{fine / move:.2e} (1e-12) of a move {move:.3g} (joint rates up to {rates:.2f} "
          "rad/s)")
    assert rates > FR.velocity and move > 1e-2
    assert err <= 1e-6 * move and fine < err / 30
    # without friction in the reference the difference is far larger: friction is in it
    pl.has_friction = False
    z = np.concatenate([pl.q, np.zeros(rf.n_q)])
    for k in range(K - 1):
        z = solve_ivp(lambda _t, x: pl._rhs(x, tau[k]), (0, TS), z, method="DOP853",
                      rtol=1e-10, atol=1e-12).y[:, -1]
    assert np.abs(z[:rf.n_q] - ref[-1]).max() > 1e3 * err


def test_plant_me_directional_derivatives_with_friction(plant_fmu):
    """getDirectionalDerivative of the plant with friction: fd_derivs at the torque net
    of friction with -slope dqdd/dtau in the joint's qd column, against Richardson
    central differences of the FMU's own derivatives (h = 1e-4, states in +-0.5, so the
    joint rate is within the friction's transition)."""
    _, info = plant_fmu
    J, Js, seedv, R = _me_jacobians(info["path"], 2, ())
    e = np.abs(J - R).max() / np.abs(R).max()
    print(f"\nME directional derivatives with friction vs central differences: {e:.1e}")
    assert e < 1e-8
    assert np.abs(Js - J @ seedv).max() <= 1e-12 * np.abs(J).max() * len(seedv)


def test_plant_fmu_refuses_the_actuator(tmp_path, capsys):
    """--kind plant of a description with [actuator]: exit 2 naming the keys and the
    closed-loop kind, before building; --kind closed-loop of it builds."""
    from modelgen.cli import main
    from test_friction_plant import _fx_toml
    p = _fx_toml(tmp_path)
    out = tmp_path / "p.fmu"
    assert main(["fmu", str(p), "--kind", "plant", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "[actuator] bandwidth = 1000, delay = 1" in err and "--kind closed-loop" in err
    assert not out.exists()
    with pytest.raises(fmu.FMUError, match=r"\[actuator\] delay = 1;"):
        fmu.build(with_effects(spec.load("single-link"), spec.Actuator(delay=1)), "plant",
                  out)
