"""Joint friction of rigid URDF arms in mg_ctl's plant: the URDF's
<joint><dynamics damping="..." friction="..."/> (viscous N m s/rad, Coulomb N m) read by
description/urdf.py into the planar bodies' spec.Friction and subtracted, with the same
smooth Coulomb tanh(w / velocity), in mg_ctl_plant_rhs.

CT, FED and RFED on dd-arm with friction against an independent reference: Pinocchio's
own reading of the same URDF, its ABA at tau - tau_f(qd), integrated by scipy's DOP853
under the torques the C loop applied (zero-order hold). The C plant's classical RK4
error falls as h^4 towards it; an arm without <dynamics> (or with zeros) runs bit for bit
as before. The URDF plant FMU (co-simulation and model exchange) with the same friction
against the same reference. Run with -s to see the figures."""
import numpy as np
import pytest

from modelgen.description import urdf
from modelgen.description.spec import SpecError
from modelgen.studies import control

pin = pytest.importorskip("pinocchio")

DAMPING, FRICTION = (2.0, 1.5, 0.4), (3.0, 2.0, 0.5)
TS, K = 2e-3, 400


def _urdf(dyn):
    text = (urdf.Path(urdf.__file__).parent / "robots" / "dd-arm.urdf").read_text()
    for j, tag in enumerate(dyn):
        i = text.index(f'<joint name="joint{j + 1}"')
        k = text.index("</joint>", i)
        text = text[:k] + tag + "\n  " + text[k:]
    return text


def _reference(n, T=0.8):
    t = TS * np.arange(K)
    s = np.minimum(t / T, 1.0)
    amp = np.array([1.0, -0.8, 0.6])
    q = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, amp)
    qd = np.outer((30 * s**2 - 60 * s**3 + 30 * s**4) / T * (t < T), amp)
    qdd = np.outer((60 * s - 180 * s**2 + 120 * s**3) / T**2 * (t < T), amp)
    return q[:, :n], qd[:, :n], qdd[:, :n]


def _tau_f(fr, w):
    return fr.viscous * w + fr.coulomb * np.tanh(w / fr.velocity)


@pytest.fixture(scope="module")
def arms():
    tags = [f'<dynamics damping="{d}" friction="{f}"/>' for d, f in zip(DAMPING, FRICTION)]
    text = _urdf(tags)
    fx = urdf.loads(text, source="dd-arm-friction.urdf")
    zero = urdf.loads(_urdf(['<dynamics damping="0" friction="0"/>'] * 3), source="z.urdf")
    return urdf.load("dd-arm"), fx, zero, text


def test_urdf_dynamics_read_as_friction(arms):
    base, fx, zero, _ = arms
    assert all(b.friction is None for b in base.bodies + zero.bodies)
    for b, d, f in zip(fx.bodies, DAMPING, FRICTION):
        assert (b.friction.viscous, b.friction.coulomb) == (d, f)
    with pytest.raises(SpecError, match=r"joint\[name=joint2\]/dynamics.*damping='-1'"):
        urdf.loads(_urdf(["", '<dynamics damping="-1"/>']), source="bad.urdf")


@pytest.mark.parametrize("law", ["ct", "fed", "rfed"])
def test_loops_with_friction_against_pinocchio_aba(arms, law):
    from scipy.integrate import solve_ivp
    base, fx, zero, text = arms
    n = fx.n
    q_d, qd_d, qdd_d = _reference(n)
    kp, kd, J = np.full(n, 100.0), np.full(n, 20.0), np.ones(n)
    model = pin.buildModelFromXML(text)
    data = model.createData()
    frs = [b.friction for b in fx.bodies]

    def rhs(_t, z, tau):
        q, v = z[:n], z[n:]
        tf = np.array([_tau_f(f, w) for f, w in zip(frs, v)])
        return np.concatenate([v, pin.aba(model, data, q, v, tau - tf)])

    errs = []
    for nsub in (4, 16):
        out = control.controller(fx).run(law, q_d, qd_d, qdd_d, kp, kd, J, Ts=TS, nsub=nsub)
        z = np.concatenate([out["q"][0], out["qd"][0]])
        ref = [z[:n]]
        for k in range(K - 1):
            z = solve_ivp(rhs, (0, TS), z, args=(out["tau"][k],), method="DOP853",
                          rtol=1e-12, atol=1e-14).y[:, -1]
            ref.append(z[:n])
        errs.append(np.abs(out["q"] - np.array(ref)).max())
    # the same run without friction in the plant differs by far more
    plain = control.controller(base).run(law, q_d, qd_d, qdd_d, kp, kd, J, Ts=TS, nsub=4)
    off = np.abs(plain["q"] - out["q"]).max()
    print(f"\n{law} with friction vs Pinocchio ABA + DOP853: {errs[0]:.1e} (RK4 nsub 4), "
          f"{errs[1]:.1e} (16) rad; friction moves q by {off:.1e} rad")
    assert errs[0] < 1e-6 and errs[1] < errs[0] / 50
    assert off > 1e3 * errs[0]


def test_zero_dynamics_bit_for_bit(arms):
    """<dynamics damping="0" friction="0"/> is no friction: the same samples bit for bit
    as the arm without the tags (friction NULL in mg_ctl_params)."""
    base, _, zero, _ = arms
    assert control.friction_values(base) is None and control.friction_values(zero) is None
    q_d, qd_d, qdd_d = _reference(base.n)
    a = control.controller(base).run("ct", q_d, qd_d, qdd_d, [100.0] * 3, [20.0] * 3)
    b = control.controller(zero).run("ct", q_d, qd_d, qdd_d, [100.0] * 3, [20.0] * 3)
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_urdf_plant_fmu_with_friction_against_pinocchio_aba(arms, tmp_path):
    """The URDF plant FMU of dd-arm with <dynamics> (FMI 2 through FMPy): co-simulation
    (mg_ctl_plant_rhs with the friction, 4 RK4 sub-steps a 2 ms period) under held torques
    against Pinocchio's ABA at tau - tau_f(qd) integrated by DOP853; the model-exchange
    directional derivatives (friction's slope in the qd columns) against central
    differences of the FMU's own derivatives."""
    pytest.importorskip("fmpy")
    from scipy.integrate import solve_ivp
    from test_fmu import _init, _low_level, _me_jacobians
    from modelgen.fmi import fmu
    _, fx, _, text = arms
    n, th0 = fx.n, [0.3, -0.4, 0.5]
    path = tmp_path / "ddf.fmu"
    fmu.build(fx, "plant", path, 2, theta0=th0)
    J, Js, seedv, R = _me_jacobians(path, 2, [])
    assert np.abs(J - R).max() <= 1e-8 * np.abs(R).max()      # measured 1.9e-12
    model = pin.buildModelFromXML(text)
    data = model.createData()
    frs = [b.friction for b in fx.bodies]
    cs, md, vr = _low_level(path, 2, 0, "cs")
    _init(cs, 2)
    taus = [vr[f"tau[{i + 1}]"] for i in range(n)]
    ths = [vr[f"theta[{i + 1}]"] for i in range(n)]
    z = np.concatenate([th0, np.zeros(n)])
    z0, err, off = z.copy(), 0.0, 0.0           # z0: the same arm without friction
    for k in range(100):
        tau = np.array([6.0, -4.0, 1.5]) * np.cos(2 * np.pi * k * TS / 0.2)
        cs.setReal(taus, list(tau))
        cs.doStep(k * TS, TS)

        def rhs(_t, x, c=1.0):
            q, v = x[:n], x[n:]
            tf = np.array([_tau_f(f, w) for f, w in zip(frs, v)])
            return np.concatenate([v, pin.aba(model, data, q, v, tau - c * tf)])
        z = solve_ivp(rhs, (0, TS), z, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        z0 = solve_ivp(rhs, (0, TS), z0, method="DOP853", rtol=1e-11, atol=1e-12,
                       args=(0.0,)).y[:, -1]
        th = np.array(cs.getReal(ths))
        err, off = max(err, np.abs(th - z[:n]).max()), max(off, np.abs(th - z0[:n]).max())
    cs.terminate()
    cs.freeInstance()
    print(f"URDF plant FMU with friction: max |theta - Pinocchio| {err:.2e} rad over 0.2 s "
          f"(without friction in the reference {off:.2e}); "
          f"ME Jacobian vs central differences {np.abs(J - R).max() / np.abs(R).max():.1e}")
    assert err < 1e-6 and off > 1e-2
