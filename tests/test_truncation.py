"""What the assumed-modes truncation costs (docs/theory.md section 1.7, 'What truncation
costs'), against references written here from the Euler-Bernoulli beam equation:

* the clamped frequencies of the arm with its rigid tip body (mass m, static moment
  S = m c and inertia J about the face it is attached by): w = A (cosh bx - cos bx) +
  B (sinh bx - sin bx) meets w(0) = w'(0) = 0, and at x = l the tip body's inertial
  shear and moment, EI w''' = -omega^2 (m w + S w') and EI w'' = omega^2 (S w + J w');
  the 2 x 2 determinant's roots in b = (rho A omega^2 / EI)^(1/4) give omega exactly;
* the quasi-static tip deflection while the joint accelerates at alpha (the deflection
  that a slow manoeuvre carries): the beam loaded by its own inertia, q(x) =
  -rho A (r_h + x) alpha (r_h the hub's length), and by the tip body's, force
  -m (r_h + l + c) alpha and moment -(J + m c (r_h + l)) alpha at x = l; w(l) =
  int_0^l (l - x) M(x) dx / EI by exact polynomial integration. The model's: the
  elastic rows at rest, M_e,theta alpha + K q_e = 0, and w(l) = psi(l) . q_e.

`python3 tests/test_truncation.py` prints the table of the docs."""
import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as P
from scipy.optimize import brentq

from modelgen.description import spec
from modelgen.planar.chain import derive
from modelgen.planar.functions import functions
from modelgen.planar.modes import natural_frequencies
from modelgen.planar.shapes import arm_integrals


def exact_clamped(arm, tip, k):
    """First k clamped frequencies (rad/s) of the beam with the tip body."""
    l, EI, rhoA = arm.length, arm.EI, arm.mass / arm.length
    m, S, J = tip.mass, tip.mass * tip.com, tip.inertia

    def det(b):
        w2 = EI * b ** 4 / rhoA
        ch, c, sh, s = math.cosh(b * l), math.cos(b * l), math.sinh(b * l), math.sin(b * l)
        # w, w', w'', w''' at l of the two solutions (cosh - cos, sinh - sin)
        f = [(ch - c, b * (sh + s), b * b * (ch + c), b ** 3 * (sh - s)),
             (sh - s, b * (ch - c), b * b * (sh + s), b ** 3 * (ch + c))]
        rows = [[EI * g[3] + w2 * (m * g[0] + S * g[1]) for g in f],
                [EI * g[2] - w2 * (S * g[0] + J * g[1]) for g in f]]
        return (rows[0][0] * rows[1][1] - rows[0][1] * rows[1][0]) / math.cosh(b * l) ** 2
    out, b, db = [], 1e-6, 1e-3 / l
    while len(out) < k:
        if det(b) * det(b + db) < 0:
            out.append(brentq(det, b, b + db, xtol=1e-15, rtol=1e-15))
        b += db
    return np.array([math.sqrt(EI / rhoA) * x * x for x in out])


def exact_tip_deflection(hub, arm, tip, alpha=1.0):
    l, EI, rhoA = arm.length, arm.EI, arm.mass / arm.length
    rh = hub.length
    q = np.array([-rhoA * rh * alpha, -rhoA * alpha])          # q(x) = q0 + q1 x
    F = -tip.mass * (rh + l + tip.com) * alpha
    C = -(tip.inertia + tip.mass * tip.com * (rh + l)) * alpha
    # M(x) = C + F (l - x) + int_x^l q(s) (s - x) ds, as a polynomial in x
    s_q = P.polymul(q, [0, 1])                                 # s q(s)
    I1, I0 = P.polyint(s_q), P.polyint(q)                      # antiderivatives
    M = P.polyadd([C + F * l, -F], P.polysub([P.polyval(l, I1)], I1))
    M = P.polysub(M, P.polymul([0, 1], P.polysub([P.polyval(l, I0)], I0)))
    integrand = P.polymul([l, -1], M)
    return float(P.polyval(l, P.polyint(integrand)) - P.polyval(0, P.polyint(integrand))) / EI


def model_tip_deflection(r, alpha=1.0):
    N = r.n_joints
    mass = next(g.fn for g in functions(r) if g.slot == "mass")
    M = np.array(mass(np.zeros(r.n_q)))
    K = np.array(derive(r).K, float)
    qe = -np.linalg.solve(K[N:, N:], M[N:, :N] @ np.full(N, alpha))
    return float(arm_integrals(r.bodies[0].arm).psi_l @ qe)


def single_link(modes, basis="polynomial", tip_mass=None):
    r = spec.load("single-link")
    b = r.bodies[0]
    from dataclasses import replace
    arm = replace(b.arm, modes=modes, basis=basis)
    tip = b.tip if tip_mass is None else replace(b.tip, mass=tip_mass)
    return replace(r, bodies=(replace(b, arm=arm, tip=tip),))


def test_the_exact_references_meet_their_limits():
    """No tip body: b l = 1.8751, 4.6941 (the clamped-free beam); a uniform load alone:
    w(l) = q l^4 / 8 EI."""
    r = spec.load("single-link")
    from dataclasses import replace
    b = r.bodies[0]
    bare = replace(b.tip, mass=0.0, inertia=0.0, com=0.0)
    w = exact_clamped(b.arm, bare, 2)
    bl = np.sqrt(w * math.sqrt(b.arm.mass / b.arm.length / b.arm.EI)) * b.arm.length
    assert np.allclose(bl, [1.87510406871196, 4.69409113297418], rtol=1e-12)
    hub0 = replace(b.hub, length=0.0)
    # with r_h = 0 and no tip, q = -rhoA x alpha: w(l) = -11 q1 l^5 / (120 EI)
    got = exact_tip_deflection(hub0, b.arm, bare)
    rhoA, l = b.arm.mass / b.arm.length, b.arm.length
    assert got == pytest.approx(-11 * rhoA * l ** 5 / (120 * b.arm.EI), rel=1e-13)


@pytest.mark.parametrize("modes,basis,w1_err,w2_err,tip_err", [
    (2, "polynomial", (2.5e-3, 2.7e-3), (4.9e-3, 5.2e-3), (6.6e-3, 6.9e-3)),
    (6, "polynomial", (0.0, 1e-8), (0.0, 1e-6), (0.0, 1e-8)),
    (6, "eigen", (8e-4, 1e-3), (4e-2, 4.5e-2), (4e-4, 6e-4)),
])
def test_single_link_truncation(modes, basis, w1_err, w2_err, tip_err):
    """The bundled single-link (2 polynomial modes) and the same arm with 6 polynomial or
    clamped-free eigenfunction modes: relative errors of the first two clamped
    frequencies (always from above: Rayleigh-Ritz) and of the quasi-static tip deflection,
    inside the ranges docs/theory.md quotes."""
    r = single_link(modes, basis)
    b = r.bodies[0]
    ex = exact_clamped(b.arm, b.tip, 2)
    got = natural_frequencies(r, joints="locked")[:2]
    e = (got - ex) / ex
    assert np.all(e > -1e-12)
    assert w1_err[0] <= e[0] <= w1_err[1] and w2_err[0] <= e[1] <= w2_err[1], e
    wt = exact_tip_deflection(b.hub, b.arm, b.tip)
    et = abs(model_tip_deflection(r) / wt - 1)
    assert tip_err[0] <= et <= tip_err[1], et


def table():
    """The docs' table: PYTHONPATH=. python3 tests/test_truncation.py"""
    for basis, modes in [("polynomial", k) for k in (1, 2, 3, 4, 6)] + \
            [("eigen", k) for k in (2, 4, 6, 12)]:
        r = single_link(modes, basis)
        b = r.bodies[0]
        k = min(modes, 2)
        ex = exact_clamped(b.arm, b.tip, k)
        e = (natural_frequencies(r, joints="locked")[:k] - ex) / ex
        wt = exact_tip_deflection(b.hub, b.arm, b.tip)
        print(f"{basis:<10} {modes:>2}  omega1 {e[0]:+.2e}  "
              + (f"omega2 {e[1]:+.2e}  " if k > 1 else "")
              + f"tip {model_tip_deflection(r) / wt - 1:+.2e}")



def test_modes_output_says_what_truncation_costs(capsys):
    from modelgen.cli import main
    assert main(["modes", "single-link"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "truncation: body[0].arm 2 polynomial modes" in out
    assert "omega1 0.26 %" in out and "--modes K+2" in out and "docs/theory.md" in out


if __name__ == "__main__":
    table()
