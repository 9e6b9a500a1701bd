"""The independent numpy quadrature model (modelgen.numref) against the CasADi
derivation (modelgen.chain), and checks of numref on its own (finite differences,
symmetry and definiteness, C qd = h, skew symmetry, energy, exact frequencies)."""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from modelgen.description import spec
from modelgen.planar.chain import derive, rigid_expressions
from modelgen.checks.numref import NumericModel, clamped_free_betas, gauss

RTOL = 1e-10
N_CONFIGS = 20

# ------------------------------------------------------------------ robots

_EIGEN = {
    "name": "eigen-2link",
    "body": [
        {"hub": {"length": 0.05, "mass": 1.0, "inertia": 0.01, "com": 0.01},
         "arm": {"length": 0.4, "mass": 0.2, "EI": 36.882, "modes": 3, "basis": "eigen"},
         "tip": {"length": 0.05, "mass": 0.5, "inertia": 0.002, "com": 0.03}},
        {"armature": 0.02,
         "hub": {"length": 0.03, "mass": 0.5, "inertia": 0.001, "com": 0.01},
         "arm": {"length": 0.3, "mass": 0.15, "EI": 36.882, "modes": 4, "basis": "eigen"},
         "tip": {"length": 0.04, "mass": 0.3, "inertia": 0.001, "com": 0.02}},
    ],
    "payload": {"length": 0.02, "mass": 0.4, "inertia": 0.002, "com": 0.05},
    "end_effector": {"output": "pose"},
    "damping": {"zeta": 0.02, "joint": 0.01},
}

_ARM_EE = {   # end-effector inside body 2's arm; body 1 has no arm, body 2 no tip
    "name": "arm-ee",
    "body": [
        {"hub": {"length": 0.1, "mass": 1.0, "inertia": 0.02, "com": 0.05},
         "tip": {"length": 0.05, "mass": 0.5, "inertia": 0.002, "com": 0.03}},
        {"armature": 0.01,
         "hub": {"length": 0.04, "mass": 0.5, "inertia": 0.001, "com": 0.01},
         "arm": {"length": 0.5, "mass": 0.25, "EI": 36.882, "modes": 3}},
        {"hub": {"length": 0.05, "mass": 0.3, "inertia": 0.001, "com": 0.02},
         "arm": {"length": 0.3, "mass": 0.15, "EI": 20.0, "modes": 2},
         "tip": {"length": 0.03, "mass": 0.2, "inertia": 0.0004, "com": 0.01}},
    ],
    "payload": {"mass": 0.3, "inertia": 0.002, "com": 0.04},
    "end_effector": {"body": 2, "x": 0.3, "output": "pose"},
    "damping": {"d": 0.01, "joint": 0.01},
}

_ARM_EE_ANGLE = {   # single link, angle output of a point on the arm
    "name": "arm-ee-angle",
    "body": [{"hub": {"length": 0.037, "mass": 0.5, "inertia": 0.13, "com": 0.0},
              "arm": {"length": 0.978, "mass": 0.4841, "EI": 36.882, "modes": 3},
              "tip": {"length": 0.15, "mass": 1.637, "inertia": 0.018, "com": 0.075}}],
    "end_effector": {"x": 0.6, "output": "angle"},
}


def _custom(data, **kw):
    return spec.parse({**data, **kw}, f"<test {data['name']}>")


ROBOTS = {name: (lambda name=name: spec.load(name)) for name in spec.bundled()}
ROBOTS.update({
    "eigen-2link": lambda: _custom(_EIGEN),
    "arm-ee": lambda: _custom(_ARM_EE),
    "arm-ee-rigid": lambda: _custom(_ARM_EE, rigid=True),
    "arm-ee-position": lambda: _custom(_ARM_EE, end_effector={"body": 3, "x": 0.2,
                                                                "output": "position"}),
    "arm-ee-angle": lambda: _custom(_ARM_EE_ANGLE),
    "thesis-3dof-rigid": lambda: spec.load("thesis-3dof").as_rigid(),
    # gravity at an angle in the plane, and the foreshortening of every arm with an
    # end-effector inside an arm (its shortening enters the output)
    "arm-ee-gravity-stiffening": lambda: _custom(
        _ARM_EE, name="arm-ee-gs", gravity={"g": 9.81, "direction": [0.6, -0.8]},
        model={"stiffening": "foreshortening"}),
    "eigen-2link-gravity": lambda: _custom(_EIGEN, name="eigen-2link-g",
                                           gravity={"g": 9.81, "direction": [0, -1]}),
})
NAMES = sorted(ROBOTS)


@lru_cache(maxsize=None)
def robot(name):
    return ROBOTS[name]()


@lru_cache(maxsize=None)
def model(name):
    return NumericModel(robot(name))


@lru_cache(maxsize=None)
def casadi_fns(name):
    dv = derive(robot(name))
    full = ca.Function("full", [dv.q, dv.qd], [dv.M, dv.C, dv.h, dv.p, dv.J, dv.Jdqd])
    th, thd, Mrr, Crr, Jr, Jrd, pr = rigid_expressions(dv)
    rig = ca.Function("rigid", [th, thd], [Mrr, Crr, Jr, Jrd, pr])
    return dv, full, rig


def configs(name, count=N_CONFIGS, seed=0):
    r = robot(name)
    rng = np.random.default_rng(seed)
    N, n = r.n_joints, r.n_q
    for _ in range(count):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, N), rng.uniform(-0.05, 0.05, n - N)])
        qd = np.concatenate([rng.uniform(-2, 2, N), rng.uniform(-1, 1, n - N)])
        yield q, qd


def rel(a, b, floor=0.0):
    """max |a - b| / max(max |b|, floor): relative to the reference b (the CasADi value,
    as the harness measures). `floor` is the natural magnitude of the quantity, for
    references that vanish analytically (C of a single rigid joint is 0 up to roundoff)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float).reshape(a.shape)
    scale = max(np.abs(b).max(initial=0.0), floor)
    return np.abs(a - b).max(initial=0.0) / (scale if scale > 0 else 1.0)


def velocity_floor(M, qd):
    """Natural size of C(q, qd) (and of h / |qd|): |M| |qd| (lengths are O(1) m)."""
    return 1e-3 * np.abs(M).max() * np.abs(qd).max()


def _np(x):
    return np.array(x, dtype=float)


# ------------------------------------------------------------------ numref vs CasADi

@pytest.mark.parametrize("name", NAMES)
def test_kinematics_and_mass_match_casadi(name):
    nm, (_, full, _) = model(name), casadi_fns(name)
    worst = {}
    for q, qd in configs(name):
        M, _, _, p, J, Jd = map(_np, full(q, qd))
        for key, a, b in (("M", nm.mass(q), M), ("p", nm.fk(q), p), ("J", nm.jac(q), J),
                          ("Jdqd", nm.jdot_qd(q, qd), Jd)):
            worst[key] = max(worst.get(key, 0.0), rel(a, b))
    assert max(worst.values()) < RTOL, worst


@pytest.mark.parametrize("name", NAMES)
def test_bias_and_coriolis_match_casadi(name):
    nm, (_, full, _) = model(name), casadi_fns(name)
    worst = {"h": 0.0, "C": 0.0}
    for q, qd in configs(name):
        _, C, h, *_ = map(_np, full(q, qd))
        worst["h"] = max(worst["h"], rel(nm.bias(q, qd), h))
        worst["C"] = max(worst["C"], rel(nm.coriolis(q, qd), C))
    assert max(worst.values()) < RTOL, worst


@pytest.mark.parametrize("name", NAMES)
def test_rigid_equivalent_matches_casadi(name):
    nm, (_, _, rig) = model(name), casadi_fns(name)
    r = robot(name)
    worst = {}
    for q, qd in configs(name):
        th, thd = q[:r.n_joints], qd[:r.n_joints]
        Mrr, Crr, Jr, Jrd, pr = map(_np, rig(th, thd))
        cfloor = velocity_floor(Mrr, thd)                       # C of one joint is 0
        jfloor = 1e-3 * np.abs(Jr).max() * np.abs(thd).max() ** 2  # and so is its Jdot qd
        for key, a, b, fl in (("Mrr", nm.rigid_mass(th), Mrr, 0.0),
                              ("Crr", nm.rigid_coriolis(th, thd), Crr, cfloor),
                              ("Jr", nm.rigid_jac(th), Jr, 0.0),
                              ("Jrdqd", nm.rigid_jdot_qd(th, thd), Jrd, jfloor),
                              ("pr", nm.rigid_fk(th), pr, 0.0)):
            worst[key] = max(worst.get(key, 0.0), rel(a, b, fl))
    assert max(worst.values()) < RTOL, worst


@pytest.mark.parametrize("name", NAMES)
def test_stiffness_and_damping_match(name):
    nm, (dv, _, _) = model(name), casadi_fns(name)
    assert rel(nm.K, dv.K) < RTOL
    assert rel(nm.D, dv.D) < RTOL


# ------------------------------------------------------------------ numref on its own

@pytest.mark.parametrize("name", NAMES)
def test_jacobian_and_jdot_central_differences(name):
    nm = model(name)
    n, h = robot(name).n_q, 1e-6
    for q, qd in configs(name, 8, seed=1):
        Jfd = np.column_stack([(nm.fk(q + h * e) - nm.fk(q - h * e)) / (2 * h)
                               for e in np.eye(n)])
        assert rel(Jfd, nm.jac(q)) < 1e-7
        Jdfd = (nm.jac(q + h * qd) - nm.jac(q - h * qd)) @ qd / (2 * h)
        assert rel(Jdfd, nm.jdot_qd(q, qd)) < 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_mass_symmetric_positive_definite(name):
    nm = model(name)
    for q, _ in configs(name, 10, seed=2):
        M = nm.mass(q)
        assert np.abs(M - M.T).max() <= 1e-14 * np.abs(M).max()
        assert np.linalg.eigvalsh(M).min() > 0
        np.linalg.cholesky(M)


@pytest.mark.parametrize("name", NAMES)
def test_christoffel_consistency(name):
    """C qd = h (two independent routes), dM/dq vs differences, Mdot - 2C skew."""
    nm = model(name)
    eps = 1e-6
    for q, qd in configs(name, 5, seed=3):
        h, C = nm.bias(q, qd), nm.coriolis(q, qd)
        assert rel(C @ qd + nm.gravity_force(q), h) < 1e-12     # h = C qd + g(q)
        dM = nm.dmass(q, base_invariance=False)
        fd = np.stack([(nm.mass(q + eps * e) - nm.mass(q - eps * e)) / (2 * eps)
                       for e in np.eye(len(q))], axis=-1)
        assert rel(dM, fd) < 1e-6
        assert np.abs(dM[:, :, 0]).max() <= 1e-13 * np.abs(dM).max()  # base rotation
        Md = dM @ qd
        S = Md - 2 * C
        assert np.abs(S + S.T).max() <= 1e-12 * max(np.abs(Md).max(), np.abs(C).max())


@pytest.mark.parametrize("name", NAMES)
def test_energy_and_forward_dynamics(name):
    nm = model(name)
    r = robot(name)
    rng = np.random.default_rng(4)
    for q, qd in configs(name, 5, seed=4):
        M = nm.mass(q)
        T = nm.kinetic_energy(q, qd)
        assert abs(T - 0.5 * qd @ M @ qd) <= 1e-13 * abs(T)
        tau = rng.uniform(-1, 1, r.n_joints)
        qdd = nm.forward_dynamics(q, qd, tau)
        terms = [M @ qdd, nm.bias(q, qd), nm.D @ qd, nm.K @ q]
        Btau = np.concatenate([tau, np.zeros(r.n_elastic)])
        scale = max(np.abs(t).max() for t in terms + [Btau])
        assert np.abs(sum(terms) - Btau).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", NAMES)
def test_rigid_equivalent_is_qe_zero_slice(name):
    nm, r = model(name), robot(name)
    N, n = r.n_joints, r.n_q
    for q, qd in configs(name, 5, seed=5):
        th, thd = q[:N], qd[:N]
        q0 = np.concatenate([th, np.zeros(n - N)])
        qd0 = np.concatenate([thd, np.zeros(n - N)])
        assert rel(nm.rigid_mass(th), nm.mass(q0)[:N, :N]) < 1e-13
        assert rel(nm.rigid_coriolis(th, thd), nm.coriolis(q0, qd0)[:N, :N],
                   velocity_floor(nm.rigid_mass(th), thd)) < 1e-12
        assert rel(nm.rigid_jac(th), nm.jac(q0)[:, :N]) < 1e-13
        assert rel(nm.rigid_fk(th), nm.fk(q0)) < 1e-14
        assert rel(nm.rigid_jdot_qd(th, thd), nm.jdot_qd(q0, qd0),
                   1e-3 * np.abs(nm.rigid_jac(th)).max() * np.abs(thd).max() ** 2) < 1e-12


@pytest.mark.parametrize("name", ["clamped-beam", "thesis-3dof", "eigen-2link"])
def test_quadrature_converged(name):
    """More Gauss points change nothing: the default rule is exact (polynomials) or
    converged (eigenfunctions)."""
    nm, fine = model(name), NumericModel(robot(name), n_quad=120)
    for q, qd in configs(name, 3, seed=6):
        assert rel(nm.mass(q), fine.mass(q)) < 1e-13
        assert rel(nm.bias(q, qd), fine.bias(q, qd)) < 1e-12


# ------------------------------------------------------------------ shape functions

@pytest.mark.parametrize("name,body", [("clamped-beam", 0), ("thesis-3dof", 1),
                                       ("eigen-2link", 0), ("eigen-2link", 1)])
def test_shapes_orthonormal_and_clamped(name, body):
    nm, r = model(name), robot(name)
    arm = r.bodies[body].arm
    sh = nm.shapes[[b.arm is not None for b in r.bodies][:body + 1].count(True) - 1]
    xg, wg = gauss(200, 0.0, arm.length)
    P = sh(xg)
    Mee = (arm.mass / arm.length) * np.einsum("g,gi,gj->ij", wg, P, P)
    assert np.abs(Mee - np.eye(arm.modes)).max() < 1e-12
    assert np.abs(sh(0.0)).max() < 1e-13 and np.abs(sh(0.0, 1)).max() < 1e-12
    # derivatives consistent with differences of the values
    x, h = 0.37 * arm.length, 1e-6 * arm.length
    assert rel((sh(x + h) - sh(x - h)) / (2 * h), sh(x, 1)) < 1e-7
    assert rel((sh(x + h, 1) - sh(x - h, 1)) / (2 * h), sh(x, 2)) < 1e-7


def test_polynomial_first_shape_is_phi0():
    r = robot("single-link")
    arm, sh = r.bodies[0].arm, model("single-link").shapes[0]
    l = arm.length
    x = np.linspace(0, l, 7)
    phi0 = 6 * l**2 * x**2 - 4 * l * x**3 + x**4
    ratio = sh(x[1:])[:, 0] / phi0[1:]
    assert np.all(ratio > 0) and np.ptp(ratio) < 1e-12 * ratio.max()
    # psi''(l) = psi'''(l) = 0 for the first function
    assert abs(sh(l, 2)[0, 0]) < 1e-10 * np.abs(sh(l / 2, 2)[0, 0])


def test_eigen_roots_and_diagonal_stiffness():
    b = clamped_free_betas(5)
    assert np.allclose(b[:3], [1.8751040687119611, 4.6940911329741746, 7.8547574382376126],
                       rtol=1e-14)
    assert np.abs(1 + np.cos(b) * np.cosh(b)).max() < 1e-9 * np.cosh(b).max()
    r, nm = robot("eigen-2link"), model("eigen-2link")
    N = r.n_joints
    for arm, sel in zip([bd.arm for bd in r.bodies], nm.arm_index):
        Kee = nm.K[sel, sel]
        bk = clamped_free_betas(arm.modes)
        expect = arm.EI * (bk / arm.length) ** 4 / (arm.mass / arm.length)
        assert rel(Kee, np.diag(expect)) < 1e-11
    assert N == 2


# ------------------------------------------------------------------ exact frequencies

def _clamped_mass_frequencies(L, rhoA, EI, M, J, count):
    al, ga = M / (rhoA * L), J / (rhoA * L**3)

    def f(b):
        c, s, ch, sh = np.cos(b), np.sin(b), np.cosh(b), np.sinh(b)
        return (1 + c * ch + al * b * (c * sh - s * ch) - ga * b**3 * (ch * s + sh * c)
                + al * ga * b**4 * (1 - c * ch)) / ch

    grid = np.linspace(0.05, 40, 40000)
    v = f(grid)
    roots = [brentq(f, grid[i], grid[i + 1], xtol=1e-14)
             for i in np.nonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0]]
    return np.array(roots[:count]) ** 2 * np.sqrt(EI / (rhoA * L**4))


def test_clamped_beam_frequencies_table_2_1():
    """Locked joint, 10 polynomial functions: first five modes exact, sixth 0.04 %."""
    r, nm = robot("clamped-beam"), model("clamped-beam")
    b = r.bodies[0]
    M = nm.mass(np.zeros(r.n_q))[1:, 1:]
    K = nm.K[1:, 1:]
    Li = np.linalg.inv(np.linalg.cholesky(M))
    w = np.sqrt(np.sort(np.linalg.eigvalsh(Li @ K @ Li.T)))
    exact = _clamped_mass_frequencies(b.arm.length, b.arm.mass / b.arm.length, b.arm.EI,
                                      b.tip.mass, b.tip.inertia, 10)
    err = np.abs(w - exact) / exact
    assert err[:5].max() < 5e-5
    assert err[5] < 2e-3
    assert np.all(w >= exact * (1 - 1e-9))   # Rayleigh-Ritz bounds from above
