"""The model with gravity and geometric stiffening against the independent references of
tests/references (numpy FE, published tables, exact Euler-Bernoulli results).

The model is used only through its public functions: `mass` and `fd` of
modelgen.planar.functions (the generalized force h + K q is -M fd(q, qd, 0) for a
description without damping, however the model splits it), planar.equilibrium and the
`modelgen equilibrium` command.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from references.fe import FEChain, smooth_spin_up, uniform_beam
from test_gravity_references import ROTATING_CANTILEVER, SPIN, spin_beam, spin_law

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = ROOT / "modelgen" / "description" / "robots"


def beam_toml(path: Path, L, m, EI, modes, tip_mass=0.0, gravity=None, stiffening=None):
    """A uniform cantilever on a joint at the origin (no hub), as a description file."""
    text = [f'name = "{path.stem}"', "[[body]]",
            # the hub sits on the joint axis: with the joint locked or prescribed it
            # does not enter (the description requires a positive mass)
            "hub = { length = 0.0, mass = 0.001, inertia = 1e-9, com = 0.0 }",
            f"arm = {{ length = {L!r}, mass = {m!r}, EI = {EI!r}, modes = {modes} }}"]
    if tip_mass:
        text.append(f"tip = {{ length = 0.0, mass = {tip_mass!r}, inertia = 0.0, com = 0.0 }}")
    text += ["[end_effector]", "body = 1", 'output = "angle"']
    if gravity is not None:
        text += ["[gravity]", f"g = {gravity!r}", "direction = [0, -1]"]
    if stiffening:
        text += ["[model]", f'stiffening = "{stiffening}"']
    path.write_text("\n".join(text) + "\n")
    return path


def load(path):
    from modelgen.description.spec import load as _load
    return _load(str(path))


class Model:
    """M(q) and F(q, qd) = h + K q (= -M fd(q, qd, 0), no damping) of a description."""

    def __init__(self, robot):
        from modelgen.planar.functions import functions
        fs = {g.slot: g.fn for g in functions(robot)}
        self.mass_fn, self.fd_fn = fs["mass"], fs["fd"]
        self.N, self.n = robot.n_joints, robot.n_q

    def elastic_acceleration(self):
        """qdd_e(q, qd, thetadd) with the joints prescribed, as one CasADi function of
        the model's own `mass` and `fd` (one call per step of the integrator)."""
        import casadi as ca
        N, n = self.N, self.n
        q, qd, a = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("a", N)
        M = self.mass_fn(q)
        F = -M @ self.fd_fn(q, qd, ca.SX.zeros(N))
        return ca.Function("qdd_e", [q, qd, a],
                           [ca.solve(M[N:, N:], -M[N:, :N] @ a - F[N:])])

    def mass(self, q):
        return np.array(self.mass_fn(q), float)

    def force(self, q, qd, M=None):
        M = self.mass(q) if M is None else M
        return -M @ np.array(self.fd_fn(q, qd, np.zeros(self.N)), float).ravel()


# ------------------------------------------------------------------------ static sag

@pytest.mark.parametrize("stiffening", [None, "foreshortening"])
def test_sag_converges_to_euler_bernoulli_with_modes(tmp_path, stiffening):
    """Self weight q L^4/(8 EI) plus end load P L^3/(3 EI): the model's tip deflection
    converges as modes are added (never worse with one more), and is exact for the self
    weight alone (the first polynomial is that shape). Small load (w/L ~ 1e-5), so the
    linear formulas are exact to ~1e-10."""
    from modelgen.planar.equilibrium import equilibrium
    L, rhoA, EI, g = 0.8, 0.6, 4000.0, 9.81
    for tip in (0.0, 0.3):
        exact = -(rhoA * g * L**4 / (8 * EI) + tip * g * L**3 / (3 * EI))
        errs = []
        for k in (1, 2, 4, 6):
            r = load(beam_toml(tmp_path / f"b{k}_{int(tip * 10)}.toml", L, rhoA * L, EI, k,
                               tip, g, stiffening))
            e = equilibrium(r, [0.0])
            errs.append(abs(e.tip_deflection[0] / exact - 1))
            assert e.tau[0] == pytest.approx((rhoA * L * L / 2 + tip * L) * g, rel=1e-6)
        assert all(b <= a + 1e-9 for a, b in zip(errs, errs[1:])), errs
        assert errs[-1] < 1e-6, errs
        if tip == 0.0:
            assert errs[0] < 1e-9
        else:
            assert errs[0] > 1e-3        # one polynomial cannot carry the end load's shape


# ------------------------------------------------------------ rotating-beam frequencies

def spin_frequencies(model: Model, omega: float, eps=1e-6):
    """In-plane frequencies of the model spinning steadily at omega with the joint
    locked: linearised about q_e = 0 (its relative equilibrium), gyroscopic terms kept."""
    N, n = model.N, model.n
    q, qd = np.zeros(n), np.zeros(n)
    qd[:N] = omega
    F0 = model.force(q, qd)[N:]
    K, G = np.zeros((n - N, n - N)), np.zeros((n - N, n - N))
    for j in range(n - N):
        d = np.zeros(n)
        d[N + j] = eps
        K[:, j] = (model.force(q + d, qd)[N:] - model.force(q - d, qd)[N:]) / (2 * eps)
        G[:, j] = (model.force(q, qd + d)[N:] - model.force(q, qd - d)[N:]) / (2 * eps)
    M = model.mass(q)[N:, N:]
    m = n - N
    A = np.block([[np.zeros((m, m)), np.eye(m)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, G)]])
    lam = np.linalg.eigvals(A)
    w = np.sort(lam.imag[lam.imag > 1e-9])
    # a softened mode with omega_0 < Omega has lambda real: report it as an imaginary root
    w_div = np.sort(lam.real[lam.real > 1e-9])
    return F0, w, w_div


def test_rotating_beam_frequencies_with_stiffening_match_published_table(tmp_path):
    """Frequency ratio vs nondimensional spin rate of a cantilever on a rotating hub:
    with foreshortening, sqrt(omega_in^2 + Omega^2) within 1 % of the published table
    for the first two modes at every tabulated rate; without it the model gives
    omega_in^2 = omega_0^2 - Omega^2, which is more than 5 % off at Omega >= 4 (28 % at 4)."""
    stiff = Model(load(beam_toml(tmp_path / "spin.toml", 1.0, 1.0, 1.0, 5,
                                 stiffening="foreshortening")))
    plain = Model(load(beam_toml(tmp_path / "plain.toml", 1.0, 1.0, 1.0, 5)))
    w0 = spin_frequencies(plain, 0.0)[1]
    for gamma, table in ROTATING_CANTILEVER.items():
        F0, w, _ = spin_frequencies(stiff, float(gamma))
        assert np.abs(F0).max() < 1e-9 * max(1.0, gamma**2)   # q_e = 0 is the spin state
        flap = np.sqrt(w[:2]**2 + gamma**2)
        np.testing.assert_allclose(flap, table, rtol=1e-2, err_msg=f"Omega = {gamma}")
        _, wp, wdiv = spin_frequencies(plain, float(gamma))
        w2 = w0[:2]**2 - gamma**2
        got = np.concatenate([-wdiv**2, wp**2]) if wdiv.size else wp**2
        np.testing.assert_allclose(np.sort(got)[:2], w2, rtol=1e-6, atol=1e-6)
        if gamma >= 4:
            assert abs(math.sqrt(max(w2[0], 0) + gamma**2) / table[0] - 1) > 0.05


# -------------------------------------------------------------------------- spin-up

def model_spin_up(model: Model, t_end=16.0, law=None):
    """Joint prescribed by the spin-up law, elastic rows integrated:
    M_ee qdd_e = -M_e0 thetadd - F_e(q, qd). Returns the solution."""
    law = spin_law() if law is None else law
    N, n = model.N, model.n
    acc = model.elastic_acceleration()

    def rhs(t, y):
        th, thd, thdd = law(t)
        q = np.concatenate([th, y[:n - N]])
        qd = np.concatenate([thd, y[n - N:]])
        return np.concatenate([y[n - N:], np.array(acc(q, qd, thdd), float).ravel()])

    sol = solve_ivp(rhs, (0.0, t_end), np.zeros(2 * (n - N)), method="DOP853", rtol=1e-7,
                    atol=1e-9, t_eval=np.linspace(0, t_end, 1601))
    return sol


def spin_robot(tmp_path, stiffening, modes=3):
    L, rhoA, EI = SPIN["L"], SPIN["rhoA"], SPIN["EI"]
    return load(beam_toml(tmp_path / f"kane_{stiffening}.toml", L, rhoA * L, EI, modes,
                          stiffening=stiffening))


def spin_tip(tmp_path, stiffening, law=None):
    from modelgen.planar.equilibrium import tip_rows
    r = spin_robot(tmp_path, stiffening)
    (i0, psi_l), = tip_rows(r)
    sol = model_spin_up(Model(r), law=law)
    assert sol.success
    return sol.t, sol.y[i0 - 1:i0 - 1 + psi_l.size].T @ psi_l


def test_spin_up_bounded_with_stiffening_and_growing_without(tmp_path):
    """The classic spin-up (10 m beam to 4 rad/s in 15 s, above its 3.80 rad/s first
    clamped frequency), 3 modes: with foreshortening the model's tip deflection follows
    the nonlinear FE (peak 0.401 m within 0.3 %, whole history within 1 % of the peak);
    without it the deflection grows without bound once the beam spins faster than its
    frequency (242 m at 16 s, still growing)."""
    t, w = spin_tip(tmp_path, "foreshortening")
    fe = spin_beam(6)
    out = fe.simulate(np.zeros(fe.n), np.zeros(fe.n), 16.0, 0.01, prescribed=spin_law(),
                      record=lambda t, q, v: (t, fe.tip_deflection(q)[0]))
    w_fe = np.interp(t, out[:, 0], out[:, 1])
    peak = np.abs(w_fe).max()
    assert np.abs(w).max() == pytest.approx(peak, rel=3e-3)
    assert np.abs(w - w_fe).max() < 1e-2 * peak

    t0, w0 = spin_tip(tmp_path, None)
    assert np.abs(w0[-1]) > 100 * peak                 # diverged (over 40 m)
    late = np.abs(w0[t0 > 12])
    assert late[-1] > 10 * late[0]                     # and still growing


def test_half_rate_spin_up_needs_stiffening_too(tmp_path):
    """The same spin-up to 2 rad/s, below the first frequency: the model without
    stiffening stays bounded but its peak tip deflection is 11 % too large against the
    FE (0.2298 m vs 0.2067 m); with foreshortening it is within 0.5 % (0.06 % measured)."""
    law = smooth_spin_up(2.0, SPIN["T"])
    fe = spin_beam(6)
    out = fe.simulate(np.zeros(fe.n), np.zeros(fe.n), 16.0, 0.01, prescribed=law,
                      record=lambda t, q, v: (t, fe.tip_deflection(q)[0]))
    peak = np.abs(out[:, 1]).max()
    assert np.abs(spin_tip(tmp_path, "foreshortening", law)[1]).max() == \
        pytest.approx(peak, rel=5e-3)
    assert np.abs(spin_tip(tmp_path, None, law)[1]).max() > 1.08 * peak


def test_spin_up_with_stiffening_matches_exudyn(tmp_path):
    """The same spin-up against Exudyn's geometrically exact beam (16 elements): peak
    tip deflection within 0.5 % and its time within 0.05 s; the deflection every
    second within 1 % of the peak."""
    pytest.importorskip("exudyn", reason="the comparison needs Exudyn (pip install exudyn)")
    from references.exudyn_ref import simulate_link
    law = spin_law()
    ex = simulate_link(spin_beam(2).links[0], t_end=16.0, dt=0.01, n_el=16,
                       prescribed=lambda t: law(t)[0][0], EA=SPIN["EA"])
    t, w = spin_tip(tmp_path, "foreshortening")
    ie, i = np.argmax(np.abs(ex[:, 2])), np.argmax(np.abs(w))
    assert w[i] == pytest.approx(ex[ie, 2], rel=5e-3)
    assert abs(t[i] - ex[ie, 0]) < 0.05
    ts = np.arange(1.0, 16.5)
    assert np.abs(np.interp(ts, t, w) - np.interp(ts, ex[:, 0], ex[:, 2])).max() < \
        1e-2 * abs(ex[ie, 2])


# ----------------------------------------------------------------------- equilibrium

def cli_equilibrium(robot: str, config) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "equilibrium", robot,
                        "--config", *map(str, config), "--json"], capture_output=True,
                       text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def variant(tmp_path, robot: str, modes: int, stiffening: bool, extra: str = "") -> Path:
    """A copy of a bundled description with `modes` per arm, stiffening on or off."""
    text = (ROBOTS / f"{robot}.toml").read_text()
    text = text.replace("modes = 2", f"modes = {modes}")
    name = f"{robot}-{modes}{'s' if stiffening else ''}"
    text = text.replace(f'name = "{robot}"', f'name = "{name}"') + extra
    if stiffening:
        text += '\n[model]\nstiffening = "foreshortening"\n'
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


CONFIGS = ([0.0, 0.0], [0.7, -1.1], [-0.4, 2.0])


def test_equilibrium_of_vertical_2link_matches_fe(tmp_path):
    """The equilibrium under gravity against the FE chain (8 elements per arm, the
    moderate-rotation strain, mesh-converged to 1e-7) at three configurations. With
    foreshortening and 6 modes per arm the model's tip deflections agree to 1e-4 and
    the torques and the output to 1e-6; without it, the same modes miss the bending
    stiffness change from the arms' axial gravity load (0.3 % on link 1 at theta =
    (0.7, -1.1)), which is what the stiffening is for."""
    from modelgen.planar.equilibrium import equilibrium
    fe = FEChain.from_toml(ROBOTS / "vertical-2link.toml", n_el=8)
    stiff = load(variant(tmp_path, "vertical-2link", 6, True))
    plain = load(variant(tmp_path, "vertical-2link", 6, False))
    for th in CONFIGS:
        q, tau = fe.equilibrium(th)
        w = fe.tip_deflection(q)
        e = equilibrium(stiff, th)
        np.testing.assert_allclose(e.tip_deflection, w, rtol=1e-4)
        np.testing.assert_allclose(e.tau, tau, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(e.output, fe.output_of(q), atol=1e-6 * np.abs(w).max())
        if th == [0.7, -1.1]:
            e0 = equilibrium(plain, th)
            assert abs(e0.tip_deflection[0] / w[0] - 1) > 2e-3


def test_equilibrium_command_on_bundled_vertical_2link_within_one_percent():
    """`modelgen equilibrium vertical-2link --config ... --json` (2 modes per arm, no
    stiffening, as bundled): JSON keys q, tau, output, tip_deflection; tip deflections
    within 1 % of the converged FE (0.6 % measured), torques within 1e-4 of the
    largest."""
    fe = FEChain.from_toml(ROBOTS / "vertical-2link.toml", n_el=8)
    for th in CONFIGS:
        res = cli_equilibrium("vertical-2link", th)
        assert set(res) >= {"q", "tau", "output", "tip_deflection"}
        assert len(res["q"]) == 2 + 4 and res["q"][:2] == pytest.approx(th)
        q, tau = fe.equilibrium(th)
        w = fe.tip_deflection(q)
        np.testing.assert_allclose(res["tip_deflection"], w, rtol=1e-2, atol=1e-2 * np.abs(w).max())
        np.testing.assert_allclose(res["tau"], tau, rtol=1e-4, atol=1e-4 * np.abs(tau).max())
        np.testing.assert_allclose(res["output"], fe.output_of(q), atol=3e-2 * np.abs(w).max())


def fe_richardson(path, theta, meshes=(8, 16)):
    """The FE equilibrium's torque, tip deflection and output, extrapolated from two
    meshes (the particles' axial positions interpolate the foreshortening linearly
    between nodes, an O(h^2) error that matters at large sag)."""
    res = []
    for n_el in meshes:
        fe = FEChain.from_toml(path, n_el=n_el)
        q, tau = fe.equilibrium(theta)
        res.append((tau, fe.tip_deflection(q), fe.output_of(q)))
    return [(4 * b - a) / 3 for a, b in zip(*res)]


def test_equilibrium_of_single_link_in_gravity_matches_fe(tmp_path):
    """The bundled single-link turned into a vertical plane, over a sweep of joint
    angles (axial gravity load from tension to compression). Its sag is large, 0.166 m
    (17 % of the arm) held horizontal. With foreshortening and 6 modes the tip
    deflection, torque and output agree with the mesh-extrapolated FE to 1e-5: both are
    second-order (moderate-rotation) theories, so they agree with each other, not
    necessarily with the exact elastica at this sag."""
    from modelgen.planar.equilibrium import equilibrium
    grav = '\n[gravity]\ng = 9.81\ndirection = [0, -1]\n'
    path = variant(tmp_path, "single-link", 6, True, grav)
    r = load(path)
    for th in (-1.5, -0.5, 0.0, 1.0, 1.5):
        e = equilibrium(r, [th])
        tau, w, out = fe_richardson(path, [th])
        assert e.tip_deflection[0] == pytest.approx(w[0], rel=1e-5, abs=1e-7)
        assert e.tau[0] == pytest.approx(tau[0], rel=1e-5, abs=1e-7)
        assert e.output[0] == pytest.approx(out[0], abs=1e-5 * abs(w[0]))


# ------------------------------------------------ frequencies about the equilibrium

def test_modes_about_gravity_equilibrium_match_fe(tmp_path):
    """`modes` linearised about the equilibrium under gravity (single-link in a vertical
    plane, 6 modes, foreshortening), hanging, horizontal (sagging 0.166 m) and 1 rad
    above it, joints locked and free, against the FE (16 elements) linearised about its
    own equilibrium: the first three frequencies within 3e-4 (1e-5..5e-5 measured; with
    free joints the FE's pendulum mode is dropped as `modes` drops it). Without
    stiffening the hanging arm's first frequency is 8 % low: the gravity tension."""
    from modelgen.planar.modes import natural_frequencies
    grav = '\n[gravity]\ng = 9.81\ndirection = [0, -1]\n'
    path = variant(tmp_path, "single-link", 6, True, grav)
    r = load(path)
    fe = FEChain.from_toml(path, n_el=16)
    for th in (-math.pi / 2, 0.0, 1.0):
        q, _ = fe.equilibrium([th])
        for joints in ("locked", "free"):
            lam = fe.eigenvalues(q, joints)
            if joints == "free":
                lam = lam[1:]                      # the pendulum mode
            w_fe = np.sqrt(lam[:3])
            w = natural_frequencies(r, [th], joints)[:3]
            np.testing.assert_allclose(w, w_fe, rtol=3e-4, err_msg=f"{th} {joints}")
    plain = load(variant(tmp_path, "single-link", 6, False, grav))
    q, _ = fe.equilibrium([-math.pi / 2])
    w1 = natural_frequencies(plain, [-math.pi / 2], "locked")[0]
    assert w1 < 0.95 * math.sqrt(fe.eigenvalues(q, "locked")[0])


def test_pendulum_modes_under_gravity_match_fe(tmp_path, capsys):
    """With free joints the N lowest eigenvalues of the linearisation under gravity, the
    joints' pendulum modes, are reported apart (`pendulum_modes`, `modes` text and the
    JSON key "pendulum"), never dropped: hanging positive, upright negative (unstable), horizontal
    near 0,
    against the FE's lowest eigenvalue about its own equilibrium: 8.857, 1.452, -8.862
    1/s^2 at theta = -pi/2, 0, pi/2, within 3e-6..5e-6 measured (rtol 1e-4)."""
    import json
    from modelgen.cli import main
    from modelgen.planar.modes import pendulum_modes
    grav = '\n[gravity]\ng = 9.81\ndirection = [0, -1]\n'
    path = variant(tmp_path, "single-link", 6, True, grav)
    r = load(path)
    fe = FEChain.from_toml(path, n_el=16)
    for th in (-math.pi / 2, 0.0, math.pi / 2):
        q, _ = fe.equilibrium([th])
        lam_fe = fe.eigenvalues(q, "free")[0]
        lam = pendulum_modes(r, [th])
        assert lam.shape == (1,)
        np.testing.assert_allclose(lam, [lam_fe], rtol=1e-4, err_msg=f"{th}")
        if th != 0.0:     # horizontal: small, positive from the sag alone
            assert (lam[0] > 0) == (th < 0) and (lam[0] < 0) == (th > 0)
    assert main(["modes", str(path), "--joints", "free", "--config", "1.5707963",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["omega_rad_s"]) == 6 and len(doc["pendulum"]) == 1
    assert doc["pendulum"][0]["stable"] is False and doc["pendulum"][0]["omega_rad_s"] is None
    assert main(["modes", str(path), "--joints", "free", "--config", "1.5707963"]) == 0
    assert "P1 unstable (lambda = -" in capsys.readouterr().out
    assert main(["modes", str(path), "--joints", "locked", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pendulum"] == []


def test_negative_elastic_eigenvalue_is_an_error_not_clipped():
    """A negative elastic eigenvalue beyond rounding (10 n u max|lambda|) is an unstable
    equilibrium: LinAlgError (exit 1), not a frequency of 0; within rounding it is 0."""
    from modelgen.planar import modes
    r = load("single-link")
    assert modes._omega(r, np.array([-1e-14, 4.0]), [0.0]).tolist() == [0.0, 2.0]
    with pytest.raises(np.linalg.LinAlgError, match="lambda = -0.5 1/s.2 < 0"):
        modes._omega(r, np.array([-0.5, 4.0]), [0.0])


# ------------------------------------------------- M and h at random states vs the FE

def clamped_polynomials(L: float, m: float, k: int):
    """The model's basis rebuilt here from its definition (docs/theory.md 1.2): phi_0 =
    6 L^2 x^2 - 4 L x^3 + x^4, the three-term recurrence, psi = phi / sqrt(rho A int phi^2)."""
    from numpy.polynomial import Polynomial as P
    x = P([0.0, 1.0])
    integ = lambda p: float(p.integ()(L) - p.integ()(0.0))
    phis = [6 * L**2 * x**2 - 4 * L * x**3 + x**4]
    prev = None
    for _ in range(1, k):
        p1 = phis[-1]
        a = integ(x * p1 * p1) / integ(p1 * p1)
        nxt = (x - a) * p1
        if prev is not None:
            nxt = nxt - integ(p1 * p1) / integ(prev * prev) * prev
        prev = p1
        phis.append(nxt)
    return [p / math.sqrt(m / L * integ(p * p)) for p in phis]


class ModalMap:
    """The FE state of a modal state: nodal w and phi interpolate psi q_e, and with
    stiffening the nodal u is the inextensional shortening -1/2 int_0^x (psi' q_e)^2."""

    def __init__(self, fe: FEChain, modes: int, stiffening: bool):
        self.fe, self.stiff = fe, stiffening
        self.arms = []
        N = fe.N
        j = N
        for b, ln in enumerate(fe.links):
            if ln.arm is None:
                continue
            psi = clamped_polynomials(ln.arm.length, ln.arm.mass, modes)
            dpsi = [p.deriv() for p in psi]
            xs = ln.arm.length / fe.n_el * np.arange(1, fe.n_el + 1)
            W = np.array([[p(x) for p in psi] for x in xs])
            Ph = np.array([[p(x) for p in dpsi] for x in xs])
            H = []
            for x in xs:
                H.append(np.array([[float((p * r).integ()(x)) for r in dpsi] for p in dpsi]))
            self.arms.append((b, slice(j, j + modes), W, Ph, np.array(H)))
            j += modes
        self.n = j

    def __call__(self, q, qd):
        """q_FE, dq_FE/dq (n_FE x n) and the second derivative along qd."""
        fe = self.fe
        N = fe.N
        qF = np.zeros(fe.n)
        J = np.zeros((fe.n, self.n))
        s = np.zeros(fe.n)
        qF[:N] = q[:N]
        J[:N, :N] = np.eye(N)
        for b, sl, W, Ph, H in self.arms:
            qe, ve = q[sl], qd[sl]
            for i in range(fe.n_el):
                iu, iw, ip = (fe.dof(b, i + 1, c) for c in "uwp")
                qF[iw], qF[ip] = W[i] @ qe, Ph[i] @ qe
                J[iw, sl], J[ip, sl] = W[i], Ph[i]
                if self.stiff:
                    qF[iu] = -0.5 * qe @ H[i] @ qe
                    J[iu, sl] = -H[i] @ qe
                    s[iu] = -ve @ H[i] @ ve
        return qF, J, s


@pytest.mark.parametrize("stiffening", [False, True])
def test_mass_and_bias_with_gravity_match_fe_at_random_states(tmp_path, stiffening):
    """vertical-2link (2 modes per arm, as bundled) at 4 random states (tip deflections
    1 to 15 cm on the 0.6 m and 0.5 m arms, random rates): the model's M and h
    (h = C qd + g) against the FE's kinetic energy and gravity force for the same
    material motion, M_FE and h_FE - Q_g projected through the modal map. The FE
    interpolates the shape's w with cubics (error h^4) and, with stiffening, the
    shortening's u linearly (error h^2), so there two meshes (16, 32) are extrapolated
    (Richardson) before the comparison. Measured: 4e-7 relative at most."""
    from modelgen.planar.functions import functions
    k = 2
    path = variant(tmp_path, "vertical-2link", k, stiffening)
    r = load(path)
    fs = {g.slot: g.fn for g in functions(r)}
    rng = np.random.default_rng(19)
    meshes = (16, 32) if stiffening else (16,)
    maps = [ModalMap(FEChain.from_toml(path, n_el=n_el), k, stiffening) for n_el in meshes]
    for _ in range(4):
        q = np.concatenate([rng.uniform(-math.pi, math.pi, 2), rng.uniform(-1, 1, 2 * k) * 0.02])
        qd = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-1, 1, 2 * k)])
        M = np.array(fs["mass"](q), float)
        h = np.array(fs["bias"](q, qd), float).ravel()
        est = []
        for mp in maps:
            qF, J, s = mp(q, qd)
            MF, hF, Qg = mp.fe.mass_bias_gravity(qF, J @ qd)
            est.append((J.T @ MF @ J, J.T @ (MF @ s + hF - Qg)))
        if stiffening:
            err = [np.abs(M - e[0]).max() / np.abs(M).max() for e in est]
            assert 3.5 < err[0] / err[1] < 4.5, err          # the h^2 convergence
            M_fe = (4 * est[1][0] - est[0][0]) / 3
            h_fe = (4 * est[1][1] - est[0][1]) / 3
        else:
            M_fe, h_fe = est[0]
        assert np.abs(M - M_fe).max() < 2e-6 * np.abs(M).max()
        assert np.abs(h - h_fe).max() < 2e-6 * np.abs(h).max()


def test_open_loop_swing_in_gravity_matches_exudyn():
    """The bundled single-link hanging in gravity (no damping), swung by a 0.2 s sine
    torque pulse of 1 N m (tip deflection 2.3 % of the arm), 1 s against Exudyn: with
    foreshortening (4 modes) the tip deflection history is within 1.5 % of its peak and
    the joint angle within 1.5 % of its range (0.7 % and 0.6 % measured); without
    stiffening the model misses the tension of the hanging arm and is off by more than
    50 % (187 %). The table over amplitudes is `python -m references.validity`."""
    pytest.importorskip("exudyn", reason="the comparison needs Exudyn (pip install exudyn)")
    from references.validity import errors
    e = errors(1.0, cases=((4, True), (2, False)))
    assert 0.02 < e["ratio"] < 0.03
    tip, angle = e[(4, True)]
    assert tip < 1.5e-2 and angle < 1.5e-2, e
    assert e[(2, False)][0] > 0.5, e
