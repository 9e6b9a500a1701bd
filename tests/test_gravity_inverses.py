"""The inner-outer inverse and the modal model under gravity (docs/theory.md sections 3.5
and 4.4): the C runtimes against the independent numpy references (refsim, and a modal
inner-outer reference written here), held still at rest in the sagged equilibrium, and
tracking the bundled vertical-2link's manoeuvre."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import scipy.linalg as sla

from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.native.runtime import Runtime
from modelgen.planar import kinematics
from modelgen.planar.bodies import damping
from modelgen.planar.equilibrium import equilibrium, ik_at_rest
from modelgen.planar.functions import functions
from modelgen.studies import manoeuvres

V2 = spec.load("vertical-2link")
LAM, TS = 30.0, 1e-3
IO = {"lambda": LAM, "damping": 0.03, "joint_damping": 0.01}
MODAL = {"lambda": LAM, "damping": 0.0, "zeta": 0.5, "joint_damping": 0.01, "mu": 0.75}
KEYS = ("tau_ff", "theta_d", "thetad_d", "p_ff")


@pytest.fixture(scope="module")
def rt():
    return Runtime(V2)


@pytest.fixture(scope="module")
def reach():
    tr = manoeuvres.get("vertical-reach", V2)
    th = kinematics.ik(V2, tr.p[0], branch=getattr(tr, "branch", 1.0))
    th0 = ik_at_rest(V2, tr.p[0], th)
    ths = kinematics.ik(V2, tr.p[-1], branch=getattr(tr, "branch", 1.0), guess=th0)
    return tr, th0, ths


def _agree(c, out, tol=1e-7):
    """Relative to each column's peak, as tests/test_sdre.py's gravity-free comparisons."""
    for i, key in enumerate(KEYS):
        b = np.array([o[i] for o in out])
        err = (np.abs(c[key] - b) / (np.abs(b).max(axis=0) + 1e-300)).max()
        assert err < tol, (key, err)


def test_inner_outer_matches_reference(rt, reach):
    tr, th0, _ = reach
    K = 300
    c = rt.simulate((tr.p[:K], tr.pd[:K], tr.pdd[:K]), ff="inner-outer", theta0=th0,
                    params=IO, loop=False)
    ref = refsim.InnerOuter(V2, LAM, damping(V2, d=0.03, joint_damping=0.01), th0, TS)
    _agree(c, [ref.step(tr.p[k], tr.pd[k], tr.pdd[k]) for k in range(K)])


def _stiff_beam():
    """A single flexible link in gravity with geometric stiffening (angle output, so
    that the inner-outer inverse applies), sagging 4 % of its length held horizontal."""
    d = {"name": "io-stiff-beam",
         "body": [{"hub": {"length": 0.05, "mass": 0.5, "inertia": 1e-3, "com": 0.02},
                   "armature": 0.02,
                   "arm": {"length": 0.8, "mass": 0.3, "EI": 12.0, "modes": 3},
                   "tip": {"length": 0.02, "mass": 0.2, "inertia": 5e-5, "com": 0.01}}],
         "gravity": {"g": 9.81, "direction": [0, -1]},
         "model": {"stiffening": "foreshortening"}}
    return spec.parse(copy.deepcopy(d), "<io stiff beam>")


def test_inner_outer_with_stiffening_matches_reference():
    """Gravity and geometric stiffening (the tangent stiffness carries the geometric
    stiffness): a quintic swing of 0.4 rad from below the horizontal."""
    r = _stiff_beam()
    assert r.n_out == 1 and r.n_joints == 1
    t = np.arange(0, 0.6 + TS / 2, TS)
    s = np.clip(t / 0.5, 0, 1)
    p0 = -0.3
    p = p0 + 0.4 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    pd = 0.4 * (30 * s**2 - 60 * s**3 + 30 * s**4) / 0.5
    pdd = 0.4 * (60 * s - 180 * s**2 + 120 * s**3) / 0.25
    P = [a[:, None] for a in (p, pd, pdd)]
    th0 = ik_at_rest(r, np.array([p0]), np.array([p0]))
    e = equilibrium(r, th0)
    assert np.abs(e.tip_deflection).max() > 0.02 * 0.8      # a real sag
    c = Runtime(r).simulate(P, ff="inner-outer", theta0=th0, params=IO, loop=False)
    ref = refsim.InnerOuter(r, LAM, damping(r, d=0.03, joint_damping=0.01), th0, TS)
    out = [ref.step(P[0][k], P[1][k], P[2][k]) for k in range(t.size)]
    _agree(c, out)
    assert abs(c["p_ff"][-1, 0] - p[-1]) < 1e-3            # and it reaches the target


class ModalGravityIO(refsim.InnerOuter):
    """The numpy inner-outer inverse on docs/theory.md 3.5's modal model with gravity:
    modes of (K, M(q*(theta*))) by scipy's eigh, g_m = E^T g(E eta) with the Jacobian
    E^T dg/dq E (CasADi), started at eta_0 = E^-1 q*(theta0)."""

    def __init__(self, robot, zeta, rigid, theta_star, theta0):
        super().__init__(robot, LAM, np.zeros((robot.n_q,) * 2), theta0, TS)
        N, n = self.N, self.n
        self.f = {g.slot: g.fn for g in functions(robot)}
        qs = equilibrium(robot, theta_star).q
        w, V = sla.eigh(self.md.K, np.array(self.f["mass"](qs)))
        self.Phi, self.Qe, Om2 = V[:N, N:], V[N:, N:], w[N:]
        self.E = np.block([[np.eye(N), self.Phi], [np.zeros((n - N, N)), self.Qe]])
        self.K = np.diag(np.r_[np.zeros(N), Om2])
        self.D = np.diag(np.r_[rigid * np.ones(N), 2 * zeta * np.sqrt(Om2)])
        self.B = np.vstack([np.eye(N), self.Phi.T])
        q0 = equilibrium(robot, theta0).q
        self.z = np.r_[np.linalg.solve(self.E, q0), np.zeros(n)]

    def gravity(self, eta):
        g, dg = self._g(self.E @ eta)
        return self.E.T @ np.array(g).ravel(), self.E.T @ np.array(dg) @ self.E

    def terms(self, z):
        N, n, f = self.N, self.n, self.f
        er, v = z[:N], z[n:]
        qf, vf = np.r_[er, np.zeros(n - N)], np.r_[v[:N], np.zeros(n - N)]
        M = sla.block_diag(np.array(f["rigid_mass"](er)), np.eye(n - N))
        C = sla.block_diag(np.array(f["rigid_coriolis"](er, v[:N])), np.zeros((n - N,) * 2))
        J, Jd = np.array(f["jac"](qf)), np.array(f["jdot"](qf, vf))
        Jm = np.hstack([J[:, :N], J[:, :N] @ self.Phi + J[:, N:] @ self.Qe])
        Jdm = np.hstack([Jd[:, :N], Jd[:, :N] @ self.Phi + Jd[:, N:] @ self.Qe])
        return M, C, Jm, Jdm, np.array(f["fk"](self.E @ z[:n])).ravel()

    def step(self, p_d, pd_d, pdd_d):
        u, _, _, p = super().step(p_d, pd_d, pdd_d)
        T = self.E[:self.N]
        return u, T @ self.z[:self.n], T @ self.z[self.n:], p


def test_modal_inverses_match_reference(rt, reach):
    tr, th0, ths = reach
    K = 300
    S = (tr.p[:K], tr.pd[:K], tr.pdd[:K])
    c = rt.simulate(S, ff="inner-outer-modal", theta0=th0, params=MODAL, theta_star=ths,
                    loop=False)
    ref = ModalGravityIO(V2, 0.5, 0.01, ths, th0)
    _agree(c, [ref.step(tr.p[k], tr.pd[k], tr.pdd[k]) for k in range(K)])
    c = rt.simulate(S, ff="modified-tip-modal", theta0=th0, params=MODAL, theta_star=ths,
                    loop=False)
    ref = refsim.ModifiedTip(V2, 0.75, LAM, None, th0, TS, modal=dict(
        theta_star=ths, d=0.0, zeta=0.5, joint_damping=0.01))
    _agree(c, [ref.step(tr.p[k], tr.pd[k], tr.pdd[k]) for k in range(K)])


@pytest.mark.parametrize("ff", ["inner-outer", "inner-outer-modal", "modified-tip-modal"])
def test_held_still_at_rest(rt, ff):
    """Held still at a sagged pose, each inverse gives the holding torque of the Python
    equilibrium (independent of the C solve) and neither it nor the PD loop's plant moves."""
    K = 400
    p_hold = np.array([0.9, -0.5])
    th0 = ik_at_rest(V2, p_hold, kinematics.ik(V2, p_hold, branch=1.0))
    e = equilibrium(V2, th0)
    assert np.abs(e.q[2:]).max() > 1e-4 and np.abs(e.tau).max() > 1.0
    samples = (np.tile(p_hold, (K, 1)), np.zeros((K, 2)), np.zeros((K, 2)))
    ts = th0 + np.array([0.4, -0.3])       # modal: modes frozen elsewhere
    out = rt.simulate(samples, ff=ff, theta0=th0, params=MODAL if "modal" in ff else IO,
                      theta_star=ts, Kp=[60.0, 20.0], Kd=[6.0, 1.5])
    assert np.abs(out["tau_ff"] - e.tau).max() < 1e-9 * np.abs(e.tau).max()
    assert np.abs(out["theta_d"] - th0).max() < 1e-12
    assert np.abs(out["thetad_d"]).max() < 1e-10
    assert np.abs(out["q"] - e.q).max() < 1e-10
    assert np.abs(out["p_ff"] - p_hold).max() < 1e-11
    assert np.abs(out["p_tip"] - p_hold).max() < 1e-10


@pytest.mark.parametrize("model", ["full", "modal"])
def test_inner_outer_tracks_the_vertical_reach(rt, model):
    """vertical-2link, vertical-reach, the loop's gains of the README: the inner-outer
    feedforward's own tip within 1 mm; in the PD loop within 2.5 cm (the same arm
    without gravity gives 1.7 cm full and 0.9 cm modal, so the gap to the modified
    tip's 0.13 cm is the inverse's, not gravity's: docs/theory.md section 4.4)."""
    from modelgen.studies.simulate import Settings, run
    res = run(V2, "vertical-reach", Settings(ff="inner-outer", model=model, kp=[60, 20],
                                             kd=[6, 1.5]), rt)
    assert np.all(res.ff_metrics["Linf"] < 1e-3)
    assert np.all(res.cl_metrics["Linf"] < 2.5e-2)
    assert np.all(np.abs(res.cl_metrics["final"]) < 1e-3)


# ------------------------------------------------------------------ stability with gravity

def _fd_inverse_spectrum(r, th, mu, D):
    """Eigenvalues of the modified-tip inverse (docs/theory.md 3.4, y = 0) linearised at
    rest in the sagged equilibrium, from the independent model (checks/numref.py: its own
    M, h with gravity, J, K), its own equilibrium (scipy fsolve on K q_e + g_e = 0) and
    central differences of the whole 2 n_q right-hand side; the N eigenvalues of the
    joint angles (integrators, about 0) are dropped."""
    from modelgen.checks.numref import NumericModel
    ref = NumericModel(r)
    N, n = r.n_joints, r.n_q
    K = ref.K
    Fe = lambda e: K[N:, N:] @ e + ref.gravity_force(np.r_[th, e])[N:]
    qe = np.zeros(n - N)
    for _ in range(8):             # Newton, central-difference Jacobian
        Je = np.array([(Fe(qe + h) - Fe(qe - h)) / 2e-7 for h in 1e-7 * np.eye(n - N)]).T
        qe = qe - np.linalg.solve(Je, Fe(qe))
    assert np.abs(Fe(qe)).max() < 1e-12 * np.abs(ref.gravity_force(np.r_[th, qe])).max()
    S = np.r_[np.ones(N), np.full(n - N, mu)]
    Bm = np.vstack([np.eye(N), np.zeros((n - N, N))])

    def F(z):
        q, v = z[:n], z[n:]
        M = ref.mass(q)
        a0 = -np.linalg.solve(M, ref.bias(q, v) + D @ v + K @ q)
        G = np.linalg.solve(M, Bm)
        Jmu = ref.jac(q) * S
        # y = 0; Jdot_mu v is quadratic in v: no part of the linearisation at v = 0
        u = np.linalg.solve(Jmu @ G, -LAM * Jmu @ v - Jmu @ a0)
        return np.r_[v, a0 + G @ u]

    z0 = np.r_[th, qe, np.zeros(n)]
    A = np.zeros((2 * n, 2 * n))
    for j in range(2 * n):
        h = 1e-6 if j < N else (1e-7 if j < n else 1e-5)
        dz = np.zeros(2 * n)
        dz[j] = h
        A[:, j] = (F(z0 + dz) - F(z0 - dz)) / (2 * h)
    ev = np.linalg.eigvals(A)
    ev = ev[np.argsort(np.abs(ev))][N:]
    return ev[np.lexsort((ev.imag, ev.real))]


def _d_ff(r):
    from modelgen.checks.numref import NumericModel
    K = NumericModel(r).K
    D = 0.03 * K
    D[:r.n_joints, :r.n_joints] = 0.01 * np.eye(r.n_joints)
    return D


@pytest.mark.parametrize("stiff", [False, True])
def test_zero_dynamics_with_gravity_against_independent_linearisation(stiff):
    """Ã_μ about the sagged equilibrium (docs/theory.md 3.3) against central differences
    of an independent model's inverse: the spectra at μ = 0.75 at three configurations,
    and μ_max: stable just below it, unstable just above, by the independent spectrum."""
    import dataclasses
    from modelgen.studies import stability
    r = (dataclasses.replace(V2, stiffening="foreshortening", name="vertical-2link-s")
         if stiff else V2)
    D = _d_ff(r)
    for th in ([0.3, -0.5], [-1.2, 1.0], [0.9, 0.6]):
        th = np.array(th)
        ev = stability.eigenvalues(r, th, 0.75, LAM, D)
        ref = _fd_inverse_spectrum(r, th, 0.75, D)
        rho = np.abs(ref).max()
        assert ev.size == ref.size == r.n_q + r.n_elastic
        assert np.abs(ev - ref).max() < 1e-9 * rho, (th, ev, ref)   # 3e-12 measured
    th = np.array([0.3, -0.5])
    scan = stability.mu_max(r, th, LAM, D)
    assert 0.5 < scan.mu_max < 1.0
    for mu, stable in ((scan.mu_max - 2e-3, True), (scan.mu_max + 2e-3, False)):
        assert (_fd_inverse_spectrum(r, th, mu, D).real.max() < 0) == stable, mu


def test_mu_max_tends_to_the_gravity_free_one_as_g_vanishes():
    import dataclasses
    from modelgen.studies import stability
    th = np.array([0.3, -0.5])
    D = _d_ff(V2)
    free = stability.mu_max(dataclasses.replace(V2, gravity=None, name="v2-free"), th, LAM, D)
    mus = [stability.mu_max(dataclasses.replace(V2, gravity=spec.Gravity(g, (0.0, -1.0)),
                                                name=f"v2-g{g:g}"), th, LAM, D).mu_max
           for g in (9.81, 1e-3)]
    assert abs(mus[1] - free.mu_max) <= 2e-4          # the bisection's tolerance
    assert abs(mus[0] - free.mu_max) > 1e-3           # gravity does move it


def test_inner_outer_on_a_very_stiff_arm_under_gravity(reach):
    """EI = 1e9 on both links (M^-1 K_ee ~1e15): mg_lu's pivot test, relative to max |A|,
    had called A~ (and [B, K_t,:e]) singular at sample 0 because their rows and columns
    carry different units; they are now equilibrated by powers of two (lu_scaled). Against
    the numpy reference: theta_d and p_ff as closely as the nominal arm; the torque within
    1e-3 of its peak, since its rounding error grows with the stiffness (measured
    relative error of tau_ff against the reference: 6e-9 at EI = 1e5, 7e-7 at 1e7,
    5e-5 at 1e9, i.e. eps times the ~1e11 ratio of the largest to the smallest terms)."""
    tomllib = spec.tomllib
    with open(spec.ROBOTS_DIR / "vertical-2link.toml", "rb") as fh:
        d = tomllib.load(fh)
    for b in d["body"]:
        b["arm"]["EI"] = 1e9
    d["name"] = "vertical-2link-stiff"
    r = spec.parse(d, "<stiff vertical-2link>")
    tr, th0, _ = reach
    th0 = ik_at_rest(r, tr.p[0], th0)
    K = 60
    c = Runtime(r).simulate((tr.p[:K], tr.pd[:K], tr.pdd[:K]), ff="inner-outer",
                            theta0=th0, params=IO, loop=False)
    ref = refsim.InnerOuter(r, LAM, damping(r, d=0.03, joint_damping=0.01), th0, TS)
    out = [ref.step(tr.p[k], tr.pd[k], tr.pdd[k]) for k in range(K)]
    for i, key in enumerate(KEYS):
        b = np.array([o[i] for o in out])
        err = (np.abs(c[key] - b) / np.abs(b).max(axis=0)).max()
        assert err < {"tau_ff": 1e-3, "thetad_d": 1e-4}.get(key, 1e-7), (key, err)
