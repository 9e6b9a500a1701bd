"""Stability of the modified-tip inverse (modelgen.stability): Ã_μ, μ_max, maps.

Checks: N eigenvalues at −λ at rest (and the identity behind it in any state), the
clamped-joint zero dynamics at μ = 0, independence of θ1, Ã_μ's eigenvalues against the
transmission zeros of an independently built linearisation (CasADi Jacobians of the
forward dynamics + Rosenbrock pencil), the thesis' Table 6.5 and §6.2.1 findings where
this model reproduces them, and the μ_max / map machinery (bisection, CSV, PNG, timing).
Run with -s to see the Table 6.5 comparison.
"""
from __future__ import annotations

import csv
from functools import lru_cache

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import linear_sum_assignment

from modelgen.description import spec
from modelgen.studies import stability as st
from modelgen.planar.bodies import damping, stiffness
from modelgen.planar.functions import functions

LAM = 30.0
TH65 = [0.0, 1.2, -1.5]           # thesis Table 6.5 configuration


@lru_cache(maxsize=None)
def robot(name="thesis-3dof"):
    return spec.load(name)


def D_ff(d, r=None, joint_damping=0.01):
    return damping(r or robot(), d=d, zeta=0.0, joint_damping=joint_damping)


def _configs(seed=1, k=6):
    rng = np.random.default_rng(seed)
    th = rng.uniform(-3, 3, (k, 3))
    th[:, 1] = np.where(np.abs(th[:, 1]) < 0.2, 0.5, th[:, 1])   # keep off θ2 = 0
    return th


def _match(a, b):
    """Optimal pairing of two eigenvalue sets; returns the worst |a_i − b_π(i)|."""
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    i, j = linear_sum_assignment(cost)
    return cost[i, j].max()


# ------------------------------------------------------------ (a) −λ eigenvalues

@pytest.mark.parametrize("mu", [0.0, 0.3, 0.7, 0.95])
@pytest.mark.parametrize("d", [0.005, 0.03])
def test_N_eigenvalues_at_minus_lambda_at_rest(mu, d):
    r = robot()
    N = r.n_joints
    for th in _configs():
        ev = st.eigenvalues(r, th, mu, LAM, D_ff(d))
        assert ev.size == r.n_q + r.n_elastic == N + 2 * r.n_elastic
        err = np.sort(np.abs(ev + LAM))
        assert err[N - 1] <= 1e-9 * LAM, (th, ev)


def test_left_eigenvector_identity_any_state():
    """[J_μ, 0] Ã_μ = −λ [J_μ, 0] − [J̇ S_μ, 0] for any (q, v): exactly −λ at rest only."""
    r = robot()
    f = {g.slot: g.fn for g in functions(r)}
    rng = np.random.default_rng(3)
    N, n, ne, mu = r.n_joints, r.n_q, r.n_elastic, 0.7
    for _ in range(4):
        th = rng.uniform(-2, 2, N)
        qe, v = 1e-3 * rng.standard_normal(ne), rng.standard_normal(n)
        q = np.r_[th, qe]
        At = st.zero_dynamics_matrix(r, th, mu, LAM, D_ff(0.03), qe=qe, v=v)
        S = np.diag(np.r_[np.ones(N), mu * np.ones(ne)])
        Jmu = np.array(f["jac"](q)) @ S
        L = np.hstack([Jmu, np.zeros((N, ne))])
        R = -LAM * L - np.hstack([np.array(f["jdot"](q, v)) @ S, np.zeros((N, ne))])
        assert np.abs(L @ At - R).max() <= 1e-9 * np.abs(L).max() * np.abs(At).max()


def test_mu_zero_gives_clamped_joint_modes():
    """At μ = 0 the zero dynamics are M_ee q̈_e + D_ee q̇_e + K_ee q_e = 0."""
    r = robot()
    N, ne = r.n_joints, r.n_elastic
    f = {g.slot: g.fn for g in functions(r)}
    D, K = D_ff(0.005), stiffness(r)
    for th in _configs(k=3):
        M = np.array(f["mass"](np.r_[th, np.zeros(ne)]))
        Mee, Dee, Kee = M[N:, N:], D[N:, N:], K[N:, N:]
        Z = np.block([[-np.linalg.solve(Mee, Dee), -np.linalg.solve(Mee, Kee)],
                      [np.eye(ne), np.zeros((ne, ne))]])
        want = np.r_[np.linalg.eigvals(Z), -LAM * np.ones(N)]
        got = st.eigenvalues(r, th, 0.0, LAM, D)
        assert _match(got, want) <= 1e-9 * np.abs(want).max()


# ------------------------------------------------------------ (b) θ1

@pytest.mark.parametrize("moving", [False, True])
def test_independent_of_theta1(moving):
    r = robot()
    rng = np.random.default_rng(7)
    for th in _configs(k=4):
        qe = 1e-3 * rng.standard_normal(r.n_elastic) if moving else None
        v = rng.standard_normal(r.n_q) if moving else None
        ref = st.zero_dynamics_matrix(r, th, 0.7, LAM, D_ff(0.03), qe=qe, v=v)
        ev0 = st.eigenvalues(r, th, 0.7, LAM, D_ff(0.03), qe=qe, v=v)
        for t1 in (0.9, -2.5, 3.0):
            th1 = np.r_[t1, th[1:]]
            At = st.zero_dynamics_matrix(r, th1, 0.7, LAM, D_ff(0.03), qe=qe, v=v)
            assert np.linalg.norm(At - ref) <= 1e-9 * np.linalg.norm(ref)
            ev = st.eigenvalues(r, th1, 0.7, LAM, D_ff(0.03), qe=qe, v=v)
            assert _match(ev, ev0) <= 1e-9 * np.abs(ev0).max()
        s0 = st.mu_max(r, th, LAM, D_ff(0.005), n_grid=51)
        s1 = st.mu_max(r, np.r_[2.0, th[1:]], LAM, D_ff(0.005), n_grid=51)
        assert len(s0.intervals) == len(s1.intervals)
        assert np.ravel(s0.intervals) == pytest.approx(np.ravel(s1.intervals), abs=s0.tol)


# ------------------------------------------------------------ (e) transmission zeros

@lru_cache(maxsize=None)
def _linearised(name, mu, d):
    """Linearised plant at rest, built from the generated M, h, J, J̇ by CasADi
    Jacobians of the nonlinear forward dynamics and of y = J_μ q̈ + J̇ S_μ q̇ + λ J_μ q̇
    (no use of the A, b, C_μ, d_μ formulas). State (q̇, q_e), input τ; θ is a parameter."""
    r = robot(name)
    f = {g.slot: g.fn for g in functions(r)}
    N, n, ne = r.n_joints, r.n_q, r.n_elastic
    th = ca.SX.sym("th", N)
    qe, v, u = ca.SX.sym("qe", ne), ca.SX.sym("v", n), ca.SX.sym("u", N)
    q = ca.vertcat(th, qe)
    K, D = ca.DM(stiffness(r)), ca.DM(D_ff(d, r))
    S = ca.DM(np.diag(np.r_[np.ones(N), mu * np.ones(ne)]))
    Bm = ca.DM(np.vstack([np.eye(N), np.zeros((ne, N))]))
    qdd = ca.solve(f["mass"](q), Bm @ u - f["bias"](q, v) - D @ v - K @ q)
    Jmu = f["jac"](q) @ S
    y = Jmu @ qdd + f["jdot"](q, v) @ (S @ v) + LAM * Jmu @ v
    x = ca.vertcat(v, qe)
    xdot = ca.vertcat(qdd, v[N:])
    lin = ca.Function("lin", [th, x, u], [ca.jacobian(xdot, x), ca.jacobian(xdot, u),
                                          ca.jacobian(y, x), ca.jacobian(y, u)])
    return lin, n + ne


@pytest.mark.parametrize("name,mu,d", [("thesis-3dof", 0.7, 0.005),
                                       ("thesis-3dof", 0.8, 0.03),
                                       ("thesis-3dof", 0.4, 0.001),
                                       ("single-link", 0.6, 0.005)])
def test_eigenvalues_are_transmission_zeros(name, mu, d):
    r = robot(name)
    lin, nx = _linearised(name, mu, d)
    N = r.n_joints
    ths = _configs(k=3)[:, :N] if N == 3 else np.array([[0.3], [-1.0]])
    for th in ths:
        A, b, C, dd = (np.array(m) for m in lin(th, np.zeros(nx), np.zeros(N)))
        pencil_a = np.block([[A, b], [C, dd]])
        pencil_b = np.block([[np.eye(nx), np.zeros((nx, N))],
                             [np.zeros((N, nx)), np.zeros((N, N))]])
        z = sl.eig(pencil_a, pencil_b, right=False)
        z = z[np.isfinite(z)]
        assert z.size == nx                    # d_μ invertible: all zeros finite
        ev = st.eigenvalues(r, th, mu, LAM, D_ff(d, r))
        assert _match(z, ev) <= 1e-7 * np.abs(ev).max(), (th, np.sort_complex(z), ev)


# ------------------------------------------------------------ (c) Table 6.5

THESIS_65 = {"pairs (d = 0.005 column)": [-6.6 + 51j, -17 + 80j, -139 + 190j],
             "pair magnitudes, |λ| (low-damping column)": [51, 81, 236]}


def _table_65(d):
    ev = st.eigenvalues(robot(), TH65, 0.7, LAM, D_ff(d))
    return ev


def test_table_6_5_comparison(capsys):
    rows = {d: _table_65(d) for d in (0.0, 0.001, 0.005, 0.03)}
    with capsys.disabled():
        print("\nTable 6.5: eigenvalues of Ã at θ = [0, 1.2, −1.5], μ = 0.7, λ = 30, "
              "D_rr = 0.01 I")
        print("  thesis (low damping): −0.066 ± 51i, ? ± 81i, ? ± 236i, −30 ×3")
        print("  thesis (d = 0.005?):  −6.6 ± 51i, −17 ± 80i, −139 ± 190i, −30 ×3")
        for d, ev in rows.items():
            keep = ev[ev.imag >= -1e-9 * np.abs(ev)]
            print(f"  modelgen d = {d:<6g}: " + ", ".join(
                f"{e.real:.4g}" + (f" ± {e.imag:.4g}i" if e.imag > 1e-9 * abs(e) else "")
                for e in keep[np.argsort(np.abs(keep))]))
    for d, ev in rows.items():
        assert np.sum(np.abs(ev + LAM) <= 1e-9 * LAM) >= 3
    # What holds: three at −30 and a lightly damped pair within 15 % of 51 rad/s.
    ev = rows[0.005]
    pairs = ev[ev.imag > 1e-6]
    assert np.any(np.abs(pairs.imag / 51 - 1) <= 0.15)
    assert st.is_stable(ev)


@pytest.mark.xfail(reason="thesis-3dof's zero dynamics at the Table 6.5 configuration are "
                   "|λ| ≈ 10.3, 57, 150, 446 (d = 0): no pairs near 80 or 190-236 rad/s, "
                   "and an extra 10 rad/s pair the thesis table does not list", strict=False)
def test_table_6_5_all_pairs():
    ev = _table_65(0.005)
    pairs = ev[ev.imag > 1e-6]
    for target in (51, 80, 190):
        assert np.any(np.abs(pairs.imag / target - 1) <= 0.15), target
    assert pairs.size == 3


# ------------------------------------------------------------ (d) thesis findings

COARSE2 = np.r_[np.linspace(-3, -0.2, 8), np.linspace(0.2, 3, 8)]   # θ2 = 0 is singular
COARSE3 = np.linspace(-3, 3, 13)


def test_d0005_mu07_stable_over_workspace():
    m = st.stability_map(robot(), LAM, D_ff(0.005), COARSE2, COARSE3, n_grid=41)
    assert (m.mu_max > 0.7).all(), m.mu_max.min()
    assert (m.n_intervals == 1).all()
    # direct check of μ = 0.7 at every grid point
    for a in COARSE2[::3]:
        for b in COARSE3[::3]:
            assert st.is_stable(st.eigenvalues(robot(), [0, a, b], 0.7, LAM, D_ff(0.005)))


def test_d003_stable_up_to_mu08():
    m = st.stability_map(robot(), LAM, D_ff(0.03), COARSE2, COARSE3, n_grid=41)
    assert (m.mu_max >= 0.8).all(), m.mu_max.min()


def test_true_tip_inverse_is_unstable():
    """μ = 1 (the true tip) is nonminimum phase everywhere: μ_top < 1."""
    m = st.stability_map(robot(), LAM, D_ff(0.03), COARSE2, COARSE3, n_grid=11)
    assert (m.mu_top < 1.0).all()
    assert not st.is_stable(st.eigenvalues(robot(), TH65, 1.0, LAM, D_ff(0.03)))


@pytest.mark.xfail(reason="thesis Fig. 6.23 (light damping): stable only for μ < 0.3 and "
                   "0.7 < μ < 0.8 at θ2 = 1.2, θ3 = −1.5; this model is stable on one "
                   "interval [0, ≈0.996] for d = 0.001", strict=False)
def test_light_damping_two_intervals():
    s = st.mu_max(robot(), TH65, LAM, D_ff(0.001))
    assert len(s.intervals) >= 2


def test_singular_theta2_zero_unstable():
    s = st.mu_max(robot(), [0, 0, 0.5], LAM, D_ff(0.005), n_grid=21)
    assert s.mu_max == 0.0 and s.intervals == ()


# ------------------------------------------------------------ μ_max machinery

@pytest.mark.parametrize("d", [0.001, 0.005, 0.03])
def test_mu_max_boundary_is_bisected(d):
    r, tol = robot(), 1e-4
    s = st.mu_max(r, TH65, LAM, D_ff(d), tol=tol)
    assert s.stable_at_zero and 0.9 < s.mu_max < 1.0
    assert st.is_stable(st.eigenvalues(r, TH65, s.mu_max, LAM, D_ff(d)))
    assert not st.is_stable(st.eigenvalues(r, TH65, s.mu_max + 1.01 * tol, LAM, D_ff(d)))
    mr = st.max_real_part(r, TH65, np.linspace(0, s.mu_max, 30), LAM, D_ff(d))
    assert (mr < 0).all()
    # a finer grid finds the same boundary
    s2 = st.mu_max(r, TH65, LAM, D_ff(d), tol=tol, n_grid=1001)
    assert abs(s2.mu_max - s.mu_max) <= 2 * tol


def test_undamped_model_is_marginal():
    """d = 0: the zero dynamics are purely imaginary, the strict test says unstable."""
    ev = st.eigenvalues(robot(), TH65, 0.7, LAM, D_ff(0.0))
    assert np.abs(ev.real[np.abs(ev + LAM) > 1e-6]).max() < 1e-9 * np.abs(ev).max()
    assert st.mu_max(robot(), TH65, LAM, D_ff(0.0), n_grid=21).mu_max == 0.0


def test_single_link():
    r = robot("single-link")
    s = st.mu_max(r, [0.0], LAM, D_ff(0.005, r))
    assert s.stable_at_zero and 0 < s.mu_max < 1
    with pytest.raises(ValueError, match="3 joints"):
        st.stability_map(r, LAM, D_ff(0.005, r), [0.1], [0.1])


def test_describe_damping():
    r = robot()
    assert st.describe_damping(r, D_ff(0.03)) == "d = 0.03 s, D_rr = 0.01 I"
    assert st.describe_damping(r, damping(r, d=0.0, zeta=0.5, joint_damping=0.0)) == \
        "zeta = 0.5, D_rr = 0 I"
    D = D_ff(0.03)
    D[0, 3] = 1.0
    assert st.describe_damping(r, D) == "custom D_ff"


def test_map_41x41_and_files(tmp_path):
    # speed is measured in benchmarks/stability_map.py, not asserted here
    r = robot()
    g = np.linspace(-3, 3, 41)
    m = st.stability_map(r, LAM, D_ff(0.005), g, g)
    assert m.mu_max.shape == (41, 41)
    # agrees with the single-configuration scan
    for i, j in ((5, 7), (30, 12), (28, 40)):
        s = st.mu_max(r, [0, g[i], g[j]], LAM, D_ff(0.005), n_grid=m.n_grid)
        assert m.mu_max[i, j] == pytest.approx(s.mu_max, abs=1e-12)
    csv_path, png_path = st.write_map(m, tmp_path / "out")
    rows = list(csv.reader(open(csv_path)))
    assert rows[1][:3] == ["theta2_rad", "theta3_rad", "mu_max"]
    assert len(rows) == 2 + 41 * 41
    assert float(rows[2][0]) == -3.0 and float(rows[2][2]) == pytest.approx(m.mu_max[0, 0],
                                                                             rel=1e-5)
    assert png_path.stat().st_size > 10000
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_joint_damping_does_not_enter():
    """D_rr acts in the actuated coordinates, so the inverse cancels it: the spectrum of
    Ã_μ at rest depends on D_ee only (the zero dynamics' elastic rows carry D_ee)."""
    r = robot()
    for th in _configs(k=3):
        a = st.eigenvalues(r, th, 0.7, LAM, D_ff(0.005, joint_damping=0.0))
        b = st.eigenvalues(r, th, 0.7, LAM, D_ff(0.005, joint_damping=2.0))
        assert _match(a, b) <= 1e-9 * np.abs(a).max()


# ------------------------------------------------------------ the reduced, batched scan
# (the 201 x 201 map of mu_max). Scans at rest test the zero dynamics
# M~(mu) qe'' + D~(mu) qe' + K_ee qe = 0 (2 n_e states) with the C runtime's batched
# eigenvalues, close calls on the full A~_mu; the former path (reduced=False) is the
# reference: the same decisions, hence the same maps, bit for bit.

def _coupled():
    D = D_ff(0.005)
    D[3, 0] = D[0, 3] = 0.02            # a D_e_theta block: the D~ = D_ee - mu D_e_theta R term
    return D


def _reduced_spectrum(r, th, mu, D):
    mdl = st._model(r)
    M, J, _ = st._eval_rest(mdl, np.atleast_2d(th))
    rd = st._freeze(mdl, M, J, D).red
    ne = mdl.ne
    Mt = rd.Mee[0] - mu * rd.MR[0]
    Dt = rd.Dee - mu * rd.DR[0]
    Z = np.block([[np.zeros((ne, ne)), np.eye(ne)], [-np.linalg.solve(Mt, rd.Kee),
                                                     -np.linalg.solve(Mt, Dt)]])
    return np.linalg.eigvals(Z)


@pytest.mark.parametrize("D", [D_ff(0.005), D_ff(0.001), _coupled(),
                               damping(robot(), d=0.0, zeta=0.05, joint_damping=0.01)],
                         ids=["d0.005", "d0.001", "coupled", "zeta"])
@pytest.mark.parametrize("mu", [0.0, 0.5, 0.9])
def test_reduced_zero_dynamics_are_the_spectrum_of_A_tilde(D, mu):
    """The 2 n_e eigenvalues of the reduced companion matrix are those of the full Ã_μ
    other than its N at −λ (to rounding relative to the spectral radius)."""
    r = robot()
    for th in _configs(seed=3, k=4):
        full = st.eigenvalues(r, th, mu, LAM, D)
        rest = full[np.argsort(np.abs(full + LAM))][r.n_joints:]
        red = _reduced_spectrum(r, th, mu, D)
        assert _match(red, rest) <= 1e-8 * np.abs(full).max()


@pytest.mark.parametrize("D,lam", [(D_ff(0.005), LAM), (D_ff(0.0005), 10.0), (_coupled(), LAM),
                                   (damping(robot(), d=0.0, zeta=0.02, joint_damping=0.0),
                                    LAM)], ids=["d0.005", "d0.0005", "coupled", "zeta"])
def test_map_equals_the_former_full_path(D, lam):
    r = robot()
    g = np.linspace(-3, 3, 13)          # includes theta2 = 0 (singular) and near-singular rows
    new = st.stability_map(r, lam, D, g, g, n_grid=41)
    old = st.stability_map(r, lam, D, g, g, n_grid=41, reduced=False)
    assert np.array_equal(new.mu_max, old.mu_max)
    assert np.array_equal(new.n_intervals, old.n_intervals)
    assert np.array_equal(np.isnan(new.mu_top), np.isnan(old.mu_top))
    assert new.intervals == old.intervals
    numpy_eig = st.stability_map(r, lam, D, g, g, n_grid=41, native=False)
    assert numpy_eig.intervals == old.intervals


def test_mu_max_equals_the_former_full_path():
    r = robot()
    for D in (D_ff(0.001), D_ff(0.03), _coupled()):
        for th in list(_configs(seed=5, k=5)) + [TH65, [0, 1e-7, 0.3]]:
            a = st.mu_max(r, th, LAM, D)
            b = st.mu_max(r, th, LAM, D, reduced=False)
            assert a == b


def test_native_eigenvalues_against_numpy():
    r = robot()
    eig = st.native_eigenvalues(r)
    assert eig is not None
    rng = np.random.default_rng(7)
    A = rng.normal(size=(50, 8, 8))
    A[:10] = np.triu(A[:10])                    # real eigenvalues on the diagonal
    w, status = eig(A)
    assert (status == 0).all()
    for a, wk in zip(A, w):
        ref = np.linalg.eigvals(a)
        assert _match(wk, ref) <= 1e-12 * max(1.0, np.abs(ref).max()) * 100
    bad = A[:2].copy()
    bad[1, 0, 0] = np.nan
    w, status = eig(bad)
    assert status[0] == 0 and status[1] != 0 and np.isnan(w[1]).all()


def test_cond_below_is_numpys_decision():
    rng = np.random.default_rng(11)
    d = rng.normal(size=(400, 3, 3))
    # near the limit: singular values 1 and 1e-12 * (0.2 ... 5)
    U, _, Vt = np.linalg.svd(rng.normal(size=(200, 3, 3)))
    s = np.stack([np.ones(200), np.ones(200), 1.0 / (st.MAX_COND * np.geomspace(0.2, 5, 200))], 1)
    d = np.concatenate([d, U * s[:, None, :] @ Vt, np.zeros((1, 3, 3))])
    assert np.array_equal(st._cond_below(d, st.MAX_COND), np.linalg.cond(d) < st.MAX_COND)


def test_rest_stability_matches_one_by_one():
    r = robot()
    ths = np.vstack([_configs(seed=2, k=8), [[0, 0, 0.5]], [TH65]])
    for mu, D in ((0.7, D_ff(0.005)), (0.999, D_ff(0.005)), (0.5, D_ff(0.0))):
        got = st.rest_stability(r, ths, mu, LAM, D)
        for th, g in zip(ths, got):
            try:
                want = st.is_stable(st.eigenvalues(r, th, mu, LAM, D))
            except np.linalg.LinAlgError:
                want = False
            assert g == want


def test_stiff_arm_is_stable_by_sign(tmp_path):
    """EI = 1e9 (spectral radius 1.9e11): every eigenvalue is negative, the slowest the
    N = 3 at -lambda exactly (module doc) and the zero dynamics near -1/d; the margin
    1e3 n u rho (~0.5 s^-1 here) decides them by sign. It used to be 1e-9 rho = 190 and
    called this arm unstable, mu_max = 0."""
    from pathlib import Path
    src = Path(st.__file__).parent.parent / "description" / "robots" / "thesis-3dof.toml"
    p = tmp_path / "stiff.toml"
    p.write_text(src.read_text().replace("EI = 36.882", "EI = 1e9"))
    r = spec.load(p)
    th = [0.95, -0.42, -0.53]
    ev = st.eigenvalues(r, th, 0.75, LAM, D_ff(0.03, r))
    rho = np.abs(ev).max()
    assert rho > 1e11 and ev.real.max() < 0
    assert np.sum(np.abs(ev + LAM) <= 1e-6 * LAM) >= 1
    assert st.is_stable(ev)
    assert ev.real.max() < -10 * st._margin(rho, ev.size)   # decided well inside (64x)
    s = st.mu_max(r, th, LAM, D_ff(0.03, r), n_grid=21)
    assert s.stable_at_zero and s.mu_max > 0.9
