"""Gravity ([gravity] g, direction) and geometric stiffening ([model] stiffening =
"foreshortening"): descriptions, the model against exact results (Euler-Bernoulli static
sag, Greenhill's self-weight buckling), energy with potential energy, the classic
spin-up, and the static equilibrium."""
from __future__ import annotations

import copy
import dataclasses

import casadi as ca
import numpy as np
import pytest

from modelgen.checks.numref import NumericModel
from modelgen.description import spec
from modelgen.description.spec import SpecError
from modelgen.planar.chain import derive
from modelgen.planar.equilibrium import (EquilibriumError, equilibrium, stiffness_at,
                                         tip_rows)
from modelgen.planar.functions import functions
from modelgen.planar.modes import natural_frequencies

G = 9.81
BEAM = {"name": "beam", "body": [{"hub": {"length": 0.0, "mass": 0.1, "inertia": 0.0},
                                  "arm": {"length": 1.0, "mass": 2.0, "EI": 1e5,
                                          "modes": 2}}],
        "gravity": {"g": G, "direction": [0, -1]}}


def beam(modes=2, basis="polynomial", tip=0.0, EI=1e5, stiffening=None, **kw):
    d = copy.deepcopy(BEAM)
    d["body"][0]["arm"].update(modes=modes, basis=basis, EI=EI)
    if tip:
        d["body"][0]["tip"] = {"length": 0.0, "mass": tip, "inertia": 0.0}
    if stiffening:
        d["model"] = {"stiffening": stiffening}
    d.update(kw)
    return spec.parse(d, "<test beam>")


# ------------------------------------------------------------------ descriptions

@pytest.mark.parametrize("grav, key, text", [
    ({"g": 9.81, "direction": [0, 0]}, "gravity.direction", "zero vector"),
    ({"g": 9.81, "direction": [0, -2]}, "gravity.direction", "not a unit vector"),
    ({"g": 9.81, "direction": [0.7, -0.7]}, "gravity.direction", "not a unit vector"),
    ({"g": 9.81, "direction": [0, -1, 0]}, "gravity.direction", "two numbers"),
    ({"g": 9.81, "direction": ["0", -1]}, "gravity.direction", "two numbers"),
    ({"g": 9.81}, "gravity.direction", "missing"),
    ({"direction": [0, -1]}, "gravity.g", "missing"),
    ({"g": 0.0, "direction": [0, -1]}, "gravity.g", "positive"),
    ({"g": -9.81, "direction": [0, -1]}, "gravity.g", "positive"),
    ({"g": 9.81e6, "direction": [0, -1]}, "gravity.g", "not plausible"),
    ({"g": 9.81, "direction": [0, -1], "rho": 1}, "gravity.rho", "unknown key"),
])
def test_bad_gravity_is_refused_naming_the_key(grav, key, text):
    d = copy.deepcopy(BEAM)
    d["gravity"] = grav
    with pytest.raises(SpecError) as e:
        spec.parse(d, "bad.toml")
    assert e.value.key == key and text in e.value.message and "bad.toml" in str(e.value)


def test_bad_stiffening_is_refused():
    with pytest.raises(SpecError) as e:
        beam(stiffening="centrifugal")
    assert e.value.key == "model.stiffening" and "foreshortening" in e.value.message
    # a basis whose foreshortening integrals are not implemented exactly
    with pytest.raises(SpecError) as e:
        beam(basis="eigen", stiffening="foreshortening")
    assert e.value.key == "body[1].arm.basis" and "cannot carry" in e.value.message


def test_bad_gravity_exits_2_before_writing(tmp_path):
    import subprocess
    import sys
    f = tmp_path / "bad.toml"
    f.write_text(spec.ROBOTS_DIR.joinpath("vertical-2link.toml").read_text()
                 .replace("direction = [0, -1]", "direction = [0, 0]"))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "generate", str(f),
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and "gravity.direction" in r.stderr and not out.exists()


def test_no_gravity_is_todays_model():
    """Absent tables give the same Robot as before (so every generated file is bit for
    bit the same: tests/test_codegen.py's sync tests) and no gravity terms."""
    r = spec.load("thesis-3dof")
    assert r.gravity is None and r.stiffening == "none"
    assert derive(r).gravity is None
    d = dataclasses.replace(r, gravity=spec.Gravity(G, (0.0, -1.0)))
    assert derive(d).gravity is not None


# ------------------------------------------------------------------ exact static sag

@pytest.mark.parametrize("basis", ["polynomial", "eigen"])
def test_static_sag_converges_to_euler_bernoulli(basis):
    """Clamped beam (joint held at theta = 0) under self weight q L^4 / (8 EI) and with
    a tip mass P L^3 / (3 EI) more; EI is large, so the deflection is 1e-4 of the length
    and the model's geometric nonlinearity (exact tip rotation) is below 1e-8."""
    L, m, EI, Mt = 1.0, 2.0, 1e5, 1.5
    self_w = m * G * L ** 3 / (8 * EI)
    tip_w = Mt * G * L ** 3 / (3 * EI)
    for tip, exact in ((0.0, self_w), (Mt, self_w + tip_w)):
        errs = []
        for k in (1, 2, 3, 4, 6):
            e = equilibrium(beam(k, basis, tip), [0.0])
            assert e.tip_deflection.shape == (1,)
            errs.append(abs(e.tip_deflection[0] / -exact - 1))
        # converging as modes are added
        assert all(b <= a * 1.001 + 1e-12 for a, b in zip(errs, errs[1:])), errs
        if basis == "polynomial" and not tip:
            # the first polynomial is the uniform-load static shape: exact with 1 mode
            assert max(errs) < 1e-8, errs
        assert errs[-1] < (1e-7 if basis == "polynomial" else 2e-4), errs
        assert errs[0] > errs[-1] or errs[-1] < 1e-8


def test_sag_direction_and_torque():
    """Gravity along +x on a beam at theta = 0 loads it axially: no sag without
    stiffening; along -y the holding torque is the weight's moment m g L / 2."""
    r = beam(2, tip=0.0)
    e = equilibrium(r, [0.0])
    # torque that holds it: the weight's moment about the joint, with the sag's
    # (second order) shortening of the lever arm
    assert e.tau[0] == pytest.approx(2.0 * G * 0.5, rel=1e-6)
    ax = beam(2, **{"gravity": {"g": G, "direction": [1, 0]}})
    assert np.abs(equilibrium(ax, [0.0]).q[1:]).max() < 1e-15


def test_greenhill_self_weight_buckling():
    """An upright clamped column buckles under its own weight at q L^3 / EI = 7.837
    (Greenhill): with stiffening the model's critical load converges to it from above
    (Rayleigh-Ritz), and the equilibrium refuses a column beyond it."""
    L, m = 1.0, BEAM["body"][0]["arm"]["mass"]
    for k, tol in ((2, 3e-2), (4, 1e-4)):
        r = beam(k, EI=1.0, stiffening="foreshortening")
        q0 = np.array([np.pi / 2, *np.zeros(k)])
        K = stiffness_at(dataclasses.replace(r, gravity=None), q0)[1:, 1:]
        A = stiffness_at(r, q0)[1:, 1:] - K        # geometric stiffness at g = 9.81, EI = 1
        mu = np.linalg.eigvals(np.linalg.solve(K, -A)).real.max()
        critical = (1 / mu) * m * G * L ** 2 / 1.0  # q L^3 / EI (q = m g / L) at buckling
        assert critical == pytest.approx(7.837347, rel=tol)
        assert critical >= 7.837347 * (1 - 1e-9)
    EIc = m * G * L ** 2 / 7.837347
    ok = equilibrium(beam(4, EI=EIc * 1.02, stiffening="foreshortening"), [np.pi / 2])
    assert ok.min_stiffness > 0
    with pytest.raises(EquilibriumError, match="buckles"):
        equilibrium(beam(4, EI=EIc / 1.02, stiffening="foreshortening"), [np.pi / 2])
    # without stiffening the model has no geometric stiffness: no buckling at all
    assert equilibrium(beam(4, EI=EIc / 2), [np.pi / 2]).min_stiffness > 0


def test_hanging_beam_stiffens_upright_softens():
    """Locked-joint frequencies about the equilibrium: tension (hanging) raises, and
    compression (upright) lowers, the first frequency only with stiffening."""
    r = beam(3, EI=20.0, stiffening="foreshortening")
    f0 = natural_frequencies(dataclasses.replace(r, gravity=None), [0.0], "locked")[0]
    down = natural_frequencies(r, [-np.pi / 2], "locked")[0]
    up = natural_frequencies(r, [np.pi / 2], "locked")[0]
    assert up < f0 < down
    plain = beam(3, EI=20.0)
    assert natural_frequencies(plain, [-np.pi / 2], "locked")[0] == pytest.approx(f0,
                                                                                 rel=1e-9)


# ------------------------------------------------------------------ energy

@pytest.mark.parametrize("stiff", [None, "foreshortening"])
def test_energy_with_potential_is_conserved(stiff):
    """Free undamped swing under gravity (RK4 on the CasADi model): T + 1/2 q^T K q +
    V_g, V_g from the independent numpy model, stays constant; dropping V_g (or a wrong
    gravity force in h) breaks it by orders of magnitude."""
    r = spec.parse({**copy.deepcopy(spec.tomllib.loads(
        spec.ROBOTS_DIR.joinpath("vertical-2link.toml").read_text())),
        **({"model": {"stiffening": stiff}} if stiff else {})}, "<v2>")
    fn = {g.slot: g.fn for g in functions(r)}
    ref = NumericModel(r)
    n, N = r.n_q, r.n_joints
    q = np.concatenate([[0.3, -0.4], np.zeros(n - N)])
    qd = np.concatenate([[1.0, -1.5], np.zeros(n - N)])
    K = ref.K
    def f(x):
        q, v = x[:n], x[n:]
        M, h = (np.array(a, float) for a in fn["bundle"](q, v)[:2])
        return np.concatenate([v, np.linalg.solve(M, -h.ravel() - K @ q)])

    def energy(x):
        q, v = x[:n], x[n:]
        return ref.kinetic_energy(q, v) + ref.potential_energy(q)

    x = np.concatenate([q, qd])
    E0, T0 = energy(x), ref.kinetic_energy(q, qd)
    hstep = 2e-5
    for _ in range(5000):          # 0.1 s: the arm swings and bends
        k1 = f(x)
        k2 = f(x + hstep / 2 * k1)
        k3 = f(x + hstep / 2 * k2)
        k4 = f(x + hstep * k3)
        x = x + hstep / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(energy(x) - E0) / T0 < 1e-9
    # without V_g the sum is far from constant: gravity did work, the check can fail
    no_vg = lambda x: energy(x) - (ref.potential_energy(x[:n]) - 0.5 * x[:n] @ K @ x[:n])
    assert abs(no_vg(x) - no_vg(np.concatenate([q, qd]))) / T0 > 1e-3


# ------------------------------------------------------------------ spin-up

def _spin_up(stiffening, t_end=16.0):
    """Kane, Ryan & Banerjee's spin-up: a 10 m beam (EI = 14000 N m^2, rho A = 1.2 kg/m)
    whose base angle follows Omega_s / T (t^2 / 2 + (T / 2 pi)^2 (cos(2 pi t / T) - 1))
    to Omega_s = 4 rad/s at T = 15 s, prescribed; the elastic rows are integrated."""
    from scipy.integrate import solve_ivp
    r = spec.parse({"name": "spin", "body": [{
        "hub": {"length": 0.0, "mass": 1.0, "inertia": 0.0},
        "arm": {"length": 10.0, "mass": 12.0, "EI": 14000.0, "modes": 3}}],
        **({"model": {"stiffening": stiffening}} if stiffening else {})}, "<spin>")
    fn = {g.slot: g.fn for g in functions(r)}
    Ws, T = 4.0, 15.0
    K = derive(r).K[1:, 1:]
    psi_l = tip_rows(r)[0][1]

    def base(t):
        if t < T:
            w = 2 * np.pi / T
            return (Ws / T * (t * t / 2 + (np.cos(w * t) - 1) / w ** 2),
                    Ws / T * (t - np.sin(w * t) / w), Ws / T * (1 - np.cos(w * t)))
        return Ws * (t - T / 2), Ws, 0.0

    def rhs(t, x):
        th, thd, thdd = base(t)
        qe, ve = x[:3], x[3:]
        q, v = np.r_[th, qe], np.r_[thd, ve]
        M, h = (np.array(a, float) for a in fn["bundle"](q, v)[:2])
        h = h.ravel()
        a = np.linalg.solve(M[1:, 1:], -h[1:] - K @ qe - M[1:, 0] * thdd)
        return np.r_[ve, a]

    sol = solve_ivp(rhs, (0, t_end), np.zeros(6), rtol=1e-8, atol=1e-10, max_step=0.05)
    return np.abs(psi_l @ sol.y[:3]).max()


def test_spin_up_bounded_with_stiffening_diverges_without():
    stiff = _spin_up("foreshortening")
    plain = _spin_up(None)
    assert stiff < 0.5           # the nonlinear beam stays below 0.4 m
    assert plain > 10 * stiff    # the linear-kinematics model runs away


# ------------------------------------------------------------------ the command

def _cli(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "modelgen.cli", *args],
                          capture_output=True, text=True)


def test_equilibrium_command_json():
    import json
    r = _cli("equilibrium", "vertical-2link", "--config", "0.3", "-0.2", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {"q", "tau", "output", "tip_deflection"} <= set(d)
    e = equilibrium(spec.load("vertical-2link"), [0.3, -0.2])
    assert np.allclose(d["q"], e.q, rtol=0, atol=1e-15)
    assert np.allclose(d["tau"], e.tau, rtol=1e-14)
    # the arm sags: both links deflect down by millimetres, the holding torques carry
    # the weight (independent: the numpy model's gravity force at that q)
    assert all(-0.01 < t < -1e-4 for t in d["tip_deflection"])
    ref = NumericModel(spec.load("vertical-2link"))
    g = ref.gravity_force(np.array(d["q"]))
    assert np.allclose(d["tau"], g[:2], rtol=1e-12)
    assert np.abs(g[2:] + ref.K[2:, 2:] @ np.array(d["q"][2:])).max() < 1e-10 * np.abs(g).max()


def test_equilibrium_command_buckling_and_bad_input(tmp_path):
    EIc = 2.0 * G / 7.837347
    f = tmp_path / "column.toml"
    f.write_text(f'''name = "column"
[[body]]
hub = {{ length = 0.0, mass = 0.1, inertia = 0.0 }}
arm = {{ length = 1.0, mass = 2.0, EI = {EIc / 1.05!r}, modes = 4 }}
[gravity]
g = 9.81
direction = [0, -1]
[model]
stiffening = "foreshortening"
''')
    r = _cli("equilibrium", str(f), "--config", "1.5707963267948966")
    assert r.returncode == 2 and "buckles" in r.stderr and "column" in r.stderr
    r = _cli("equilibrium", str(f), "--config", "0", "0")
    assert r.returncode == 2 and "--config" in r.stderr
    r = _cli("equilibrium", "dd-arm")
    assert r.returncode == 2


def test_equilibrium_command_warns_outside_the_validity_range(tmp_path):
    """docs/theory.md section 8.1: beyond a tip deflection of 10 % of the link the model is
    outside its validity range; a too-soft copy of vertical-2link (EI = 2) is warned about
    on stderr and flagged in --json, the bundled one is not."""
    import json
    import re
    src = (spec.ROBOTS_DIR / "vertical-2link.toml").read_text()
    soft = tmp_path / "soft.toml"
    soft.write_text(re.sub(r"EI = [0-9.eE+-]+", "EI = 2.0", src))
    r = _cli("equilibrium", str(soft))
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr and "section 8.1" in r.stderr and "10%" in r.stderr
    j = json.loads(_cli("equilibrium", str(soft), "--json").stdout)
    # independent: the reported deflection against the arm's length from the file
    assert abs(j["tip_deflection"][0]) / 0.60 > 0.10 and j["outside_validity"] is True
    ok = _cli("equilibrium", "vertical-2link", "--json")
    assert "warning" not in ok.stderr and json.loads(ok.stdout)["outside_validity"] is False


def test_equilibrium_command_rigid_has_no_elastic_lines():
    r = _cli("equilibrium", "vertical-2link", "--rigid")
    assert r.returncode == 0, r.stderr
    assert "q_e" not in r.stdout and "tip deflection" not in r.stdout
    assert "tau" in r.stdout


# ------------------------------------------------------------------ the C equilibrium

def _with_gravity(r, direction=(0.0, -1.0)):
    return dataclasses.replace(r, gravity=spec.Gravity(G, direction), name=r.name + "-g")


def test_c_equilibrium_matches_python():
    """mg_equilibrium (finite-difference Jacobian, Cholesky) against the Python solve
    (CasADi's exact Jacobian, line search on V): the same q and tau to rounding."""
    from modelgen.native.runtime import Runtime
    for r, th in ((spec.load("vertical-2link"), [0.3, -0.2]),
                  (_with_gravity(spec.load("thesis-3dof")), [0.1, 0.2, 0.3])):
        rt = Runtime(r)
        q, tau, it = rt.equilibrium(th)
        e = equilibrium(r, th)
        N = r.n_joints
        assert 1 <= it <= 10
        assert np.abs(q - e.q).max() <= 1e-12 * np.abs(e.q[N:]).max()
        assert np.abs(tau - e.tau).max() <= 1e-12 * np.abs(e.tau).max()
    # without gravity: q = [theta; 0] exactly, no torque, no step
    rt = Runtime(spec.load("thesis-3dof"))
    q, tau, it = rt.equilibrium([0.1, 0.2, 0.3])
    assert it == 0 and list(q) == [0.1, 0.2, 0.3, 0, 0, 0, 0] and not tau.any()


def test_c_equilibrium_buckling_is_a_status():
    from modelgen.native.runtime import Runtime, RuntimeError_
    EIc = 2.0 * G / 7.837347
    r = beam(3, EI=EIc / 1.05, stiffening="foreshortening")
    rt = Runtime(r)
    with pytest.raises(RuntimeError_, match="MG_E_SINGULAR|singular"):
        rt.equilibrium([np.pi / 2])
    q, tau, it = rt.equilibrium([0.0])      # the same column held horizontal: stable
    assert np.allclose(q, equilibrium(r, [0.0]).q, rtol=1e-10, atol=1e-16)


@pytest.mark.parametrize("name", ["thesis-3dof", "single-link", "vertical-2link"])
def test_gravity_bundle_instructions_within_target(name):
    """The bundle with gravity costs at most 1.3x the gravity-free bundle (CasADi's
    instruction count after CSE, deterministic; benchmarks/gravity.py times both)."""
    r = spec.load(name)
    g = r.gravity or spec.Gravity(G, (0.0, -1.0))
    count = lambda x: next(f.fn for f in functions(x) if f.slot == "bundle").n_instructions()
    plain = count(dataclasses.replace(r, gravity=None, name=r.name + "-p"))
    grav = count(dataclasses.replace(r, gravity=g, name=r.name + "-g"))
    assert plain < grav <= 1.3 * plain


# ------------------------------------------------------------------ runs start at rest

def test_runs_start_at_rest_in_the_equilibrium():
    """vertical-2link held still: the modified-tip feedforward and the plant of the PD
    loop both start in the static equilibrium (mg_mtip_init, mg_loop_init), so nothing
    moves: the plant's state stays at rest to rounding and the feedforward torque is
    the holding torque. The rigid inverse compensates gravity (its torque is the rigid
    robot's gravity torque), so the loop only corrects the sag's small torque change."""
    from modelgen.native.runtime import Runtime
    from modelgen.planar.equilibrium import ik_at_rest
    from modelgen.planar.kinematics import ik
    r = spec.load("vertical-2link")
    rt = Runtime(r)
    K = 500
    p_hold = np.array([0.9, -0.5])
    th_r = ik(r, p_hold, branch=1.0)
    th0 = ik_at_rest(r, p_hold, th_r)
    e = equilibrium(r, th0)
    assert np.abs(e.output - p_hold).max() < 1e-12
    samples = (np.tile(p_hold, (K, 1)), np.zeros((K, 2)), np.zeros((K, 2)))
    kp, kd = [60.0, 20.0], [6.0, 1.5]
    out = rt.simulate(samples, ff="modified-tip", theta0=th0, Kp=kp, Kd=kd)
    assert np.abs(out["q"] - e.q).max() < 1e-10
    assert np.abs(out["tau_ff"] - e.tau).max() < 1e-8 * np.abs(e.tau).max()
    assert np.abs(out["p_tip"] - p_hold).max() < 1e-10
    # the independent numpy runtimes start in the same state (Python equilibrium)
    from modelgen.checks import refsim
    loop = refsim.PDLoop(r, kp, kd, 1e-3, th0)
    assert np.abs(loop.q - e.q).max() < 1e-13
    # rigid: tau_ff = g_r(theta_d); the plant (starting sagged at rest) moves by the
    # difference of holding torques over Kp only (a rigid inverse without gravity would
    # let the arm drop by g / Kp, 0.1 rad)
    out = rt.simulate(samples, ff="rigid", theta0=th_r, Kp=kp, Kd=kd)
    g_r = refsim.gravity_torque(refsim.model(r), th_r)
    assert np.abs(out["tau_ff"] - g_r).max() < 1e-12 * np.abs(g_r).max()
    assert np.abs(g_r).max() > 1.0
    assert np.abs(out["q"][:, :2] - th_r).max() < 2e-3
    ref = refsim.RigidInverse(r, th_r)
    tau, *_ = ref.step(p_hold, np.zeros(2), np.zeros(2))
    assert np.allclose(tau, g_r, rtol=1e-12)


def test_stability_with_gravity_runs():
    """`modelgen stability` on a [gravity] robot: about the sagged equilibrium
    (tests/test_gravity_inverses.py checks the numbers against an independent model)."""
    r = _cli("stability", "vertical-2link", "--config", "0.3", "-0.5")
    assert r.returncode == 0 and "mu_max = 0.989" in r.stdout, r.stderr
