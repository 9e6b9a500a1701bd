"""The independent references for gravity and geometric stiffening, validated on exact and
published results before anything is compared with them (tests/references; no modelgen
import here).

Published table used: natural frequencies of a uniform cantilever on a rotating hub of
zero radius, bending out of the plane of rotation (flapwise), as nondimensional
omega sqrt(rho A L^4 / EI) against the nondimensional spin rate Omega sqrt(rho A L^4 / EI):
the classic values of Wright, Smith, Thompson and Worley (1982), reproduced by Hodges and
Rutkowski (1981) with finite elements, by Yoo and Shin (1998) and by Banerjee (2000, the
dynamic stiffness method), from which the five-digit values below are taken. A planar
(in-plane, chordwise) bending mode of the same beam has omega_in^2 = omega_flap^2 - Omega^2
(the in-plane centrifugal softening), which is how the planar references are compared.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from references.fe import FEChain, Link, Rigid, smooth_spin_up, uniform_beam

ROBOTS = Path(__file__).resolve().parent.parent / "modelgen" / "description" / "robots"

# spin rate: (first, second) flapwise frequency, both nondimensional (see the docstring)
ROTATING_CANTILEVER = {
    0: (3.5160, 22.0345), 1: (3.6816, 22.1810), 2: (4.1373, 22.6149),
    3: (4.7973, 23.3203), 4: (5.5850, 24.2733), 5: (6.4495, 25.4461),
    6: (7.3604, 26.8091), 7: (8.2996, 28.3341), 8: (9.2568, 29.9954),
    9: (10.2257, 31.7705), 10: (11.2023, 33.6404), 11: (12.1843, 35.5890),
    12: (13.1702, 37.6031),
}
CLAMPED_BETA_L = (1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349)

# the classic spin-up benchmark (Kane, Ryan and Banerjee, 1987): a 10 m aluminium beam,
# 1.2 kg/m, EI = 14,000 N m^2, EA = 2.8e7 N, spun up to 4 rad/s over 15 s
SPIN = dict(L=10.0, rhoA=1.2, EI=14000.0, EA=2.8e7, omega=4.0, T=15.0)


def spin_beam(n_el):
    return uniform_beam(SPIN["L"], SPIN["rhoA"], SPIN["EI"], EA=SPIN["EA"], n_el=n_el)


def spin_law():
    return smooth_spin_up(SPIN["omega"], SPIN["T"])


def test_fe_cantilever_sag_matches_euler_bernoulli():
    """Self-weight q L^4/(8 EI), end load P L^3/(3 EI) and both together. The load is
    small (w/L ~ 1e-5), so the nonlinear FE must give the linear result to ~(w/L)^2;
    Hermite elements are exact at the nodes for these loads on any mesh."""
    L, rhoA, EI, g, P = 0.8, 0.6, 4000.0, 9.81, 0.3 * 9.81
    for n_el in (1, 2, 5):
        for tip in (0.0, 0.3):
            fe = uniform_beam(L, rhoA, EI, n_el=n_el, tip_mass=tip, gravity=(0.0, -g))
            q, tau = fe.equilibrium([0.0])
            exact = -(rhoA * g * L**4 / (8 * EI) + tip * g * L**3 / (3 * EI))
            assert fe.tip_deflection(q)[0] == pytest.approx(exact, rel=1e-6)
            # the holding torque carries the whole weight at its lever arm
            assert tau[0] == pytest.approx((rhoA * L * L / 2 + tip * L) * g, rel=1e-6)


def test_fe_large_sag_keeps_linear_drop_and_shortens():
    """At a sag of 10 % of the length, the moderate-rotation strain keeps the linear
    drop exactly (no axial load in a horizontal cantilever under a vertical load, so no
    geometric stiffness: the softening of a large sag is beyond the FE's order and is
    left to Exudyn), while the end moves inwards by the inextensional foreshortening
    1/2 int w'^2, checked against that integral of the FE's own shape."""
    L, rhoA, EI, g = 1.0, 1.0, 1.0 * 9.81 / (8 * 0.1), 9.81   # linear sag = 0.1 L
    fe = uniform_beam(L, rhoA, EI, n_el=16, gravity=(0.0, -g))
    q, _ = fe.equilibrium([0.0])
    assert fe.tip_deflection(q)[0] == pytest.approx(-0.1, rel=1e-6)
    x = np.linspace(0, L, 2001)
    slope = np.array([fe._arm_rows(0, xi)[2][0] @ q for xi in x])
    shortening = 0.5 * np.trapezoid(slope**2, x)
    u_end = q[fe.dof(0, fe.n_el, "u")]
    assert u_end == pytest.approx(-shortening, rel=2e-3)


def test_fe_clamped_beam_frequencies():
    L, rhoA, EI = 1.3, 0.7, 55.0
    fe = uniform_beam(L, rhoA, EI, n_el=16)
    w = fe.frequencies(np.zeros(fe.n), count=4)
    exact = np.array(CLAMPED_BETA_L)**2 * math.sqrt(EI / (rhoA * L**4))
    np.testing.assert_allclose(w[:3], exact[:3], rtol=1e-4)
    assert abs(w[3] / exact[3] - 1) < 3e-4


@pytest.mark.parametrize("gamma", [0, 2, 4, 6, 8, 10, 12])
def test_fe_rotating_cantilever_table(gamma):
    """In-plane frequencies of the FE beam spinning steadily at gamma (linearised about
    its relative equilibrium, Coriolis coupling with the axial motion included), turned
    into flapwise ones by omega^2 + Omega^2, against the published table. The FE's axial
    tension is piecewise constant, so the frequencies converge as h^2: two meshes and a
    Richardson extrapolation, each within the stated tolerance."""
    L, rhoA, EI = 1.0, 1.0, 1.0            # nondimensional: Omega = gamma
    res = []
    for n_el in (8, 16):
        fe = uniform_beam(L, rhoA, EI, EA=1e7, n_el=n_el)
        q, _ = fe.equilibrium([0.0], qd_joint=[gamma])
        qd = np.zeros(fe.n)
        qd[0] = gamma
        w = fe.frequencies(q, qd, count=2)
        res.append(np.sqrt(w**2 + gamma**2))
    coarse, fine = res
    richardson = (4 * fine - coarse) / 3
    table = np.array(ROTATING_CANTILEVER[gamma])
    np.testing.assert_allclose(fine, table, rtol=1.5e-3)
    np.testing.assert_allclose(richardson, table, rtol=1.5e-4)


def test_fe_free_swing_conserves_energy_under_gravity():
    """Free undamped swing of the bundled single-link in a vertical plane, released
    horizontal and undeformed: kinetic + strain + gravity potential is conserved to the
    trapezoidal rule's O(dt^2) error (halving dt divides the drift by ~4) while the arm
    falls through a height of about 0.7 m."""
    fe = FEChain.from_toml(ROBOTS / "single-link.toml", n_el=3, gravity=(0.0, -9.81))
    drift = []
    for dt in (4e-3, 2e-3):
        out = fe.simulate(np.zeros(fe.n), np.zeros(fe.n), 0.4, dt,
                          record=lambda t, q, v: (fe.energy(q, v), fe.potential(q)))
        E, V = out[:, 0], out[:, 1]
        assert V[0] - V.min() > 10.0       # J: the swing is large
        drift.append(np.abs(E - E[0]).max() / (V[0] - V.min()))
    assert drift[1] < 1e-4
    assert 2.5 < drift[0] / drift[1] < 6


def test_fe_spin_up_bounded_and_mesh_converged():
    """The classic spin-up with every nonlinear term: the tip deflection stays below
    0.41 m (the beam spins at 4 rad/s, above its 3.80 rad/s first clamped frequency, and
    only the centrifugal stiffening keeps it bounded); two meshes agree to 0.3 %."""
    peaks = []
    for n_el in (4, 8):
        fe = spin_beam(n_el)
        out = fe.simulate(np.zeros(fe.n), np.zeros(fe.n), 16.0, 0.01, prescribed=spin_law(),
                          record=lambda t, q, v: (t, fe.tip_deflection(q)[0]))
        i = np.argmax(np.abs(out[:, 1]))
        peaks.append(out[i])
        assert abs(out[-1, 1]) < 0.02           # after the spin-up: small residual swing
    (t4, w4), (t8, w8) = peaks
    assert -0.41 < w8 < -0.39 and 6.5 < t8 < 7.5
    assert w4 == pytest.approx(w8, rel=3e-3)


# ----------------------------------------------------------------------- Exudyn

def test_exudyn_spin_up_matches_fe():
    """Exudyn's geometrically exact beam against the FE on the spin-up: the peak tip
    deflection and its time, and the deflection every second."""
    pytest.importorskip("exudyn", reason="the comparison needs Exudyn (pip install exudyn)")
    from references.exudyn_ref import simulate_link
    law = spin_law()
    fe = spin_beam(6)
    ex = simulate_link(fe.links[0], t_end=16.0, dt=0.01, n_el=16,
                       prescribed=lambda t: law(t)[0][0], EA=SPIN["EA"])
    out = fe.simulate(np.zeros(fe.n), np.zeros(fe.n), 16.0, 0.01, prescribed=law,
                      record=lambda t, q, v: (t, fe.tip_deflection(q)[0]))
    ie, i = np.argmax(np.abs(ex[:, 2])), np.argmax(np.abs(out[:, 1]))
    assert ex[ie, 2] == pytest.approx(out[i, 1], rel=5e-3)
    assert abs(ex[ie, 0] - out[i, 0]) < 0.1
    w_ex = np.interp(np.arange(1, 17), ex[:, 0], ex[:, 2])
    w_fe = np.interp(np.arange(1, 17), out[:, 0], out[:, 1])
    assert np.abs(w_ex - w_fe).max() < 5e-3 * np.abs(out[:, 1]).max()


def test_exudyn_gravity_swing_matches_fe():
    """The bundled single-link released horizontal in gravity: joint angle and tip
    deflection of Exudyn (32 elements) and the FE over 0.4 s of the swing."""
    pytest.importorskip("exudyn", reason="the comparison needs Exudyn (pip install exudyn)")
    from references.exudyn_ref import simulate_link
    fe = FEChain.from_toml(ROBOTS / "single-link.toml", n_el=4, gravity=(0.0, -9.81))
    ex = simulate_link(fe.links[0], gravity=(0.0, -9.81), t_end=0.4, dt=5e-4, n_el=32)
    out = fe.simulate(np.zeros(fe.n), np.zeros(fe.n), 0.4, 1e-3,
                      record=lambda t, q, v: (t, q[0], fe.tip_deflection(q)[0]))
    t = np.linspace(0.02, 0.4, 39)
    th_ex, w_ex = np.interp(t, ex[:, 0], ex[:, 1]), np.interp(t, ex[:, 0], ex[:, 2])
    th_fe, w_fe = np.interp(t, out[:, 0], out[:, 1]), np.interp(t, out[:, 0], out[:, 2])
    assert np.abs(w_fe).max() > 5e-3          # m: the arm really bends
    assert np.abs(th_ex - th_fe).max() < 2e-3 * np.abs(th_fe).max()
    assert np.abs(w_ex - w_fe).max() < 3e-2 * np.abs(w_fe).max()
