"""runtime_c/mg_sdre.c (the Q = 0 Riccati solver) and the inner-outer inverse step,
against scipy: solve_continuous_are where it is valid, an ordered-Schur numpy reference
(refsim.care0) everywhere; residual, symmetry, semi-definiteness, rank, closed loop."""
import ctypes

import numpy as np
import pytest
import scipy.linalg as sla

from modelgen.planar import kinematics
from modelgen.studies import manoeuvres
from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.studies import stability
from modelgen.planar.bodies import damping
from modelgen.native.runtime import Runtime
from modelgen.planar.functions import functions

TH = spec.load("thesis-3dof")
P_ = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def rt():
    r = Runtime(TH)
    L = r.lib
    L.mg_care0_work_size.restype = ctypes.c_size_t
    L.mg_care0.argtypes = [ctypes.c_int, ctypes.c_int, P_, P_, ctypes.c_double, P_,
                           ctypes.POINTER(ctypes.c_int), P_, ctypes.c_size_t]
    return r


def care0_c(rt, A, B, delta=1e-6):
    n, m = B.shape
    A, B = np.asfortranarray(A, float), np.asfortranarray(B, float)
    P = np.full((n, n), -7.0, order="F")
    w = np.zeros(rt.lib.mg_care0_work_size(n, m))
    r = ctypes.c_int(-1)
    st = rt.lib.mg_care0(n, m, A.ctypes.data_as(P_), B.ctypes.data_as(P_), delta,
                         P.ctypes.data_as(P_), ctypes.byref(r), w.ctypes.data_as(P_), w.size)
    return st, np.array(P), r.value


def check_solution(A, B, P, r, delta, tol):
    S = B @ B.T
    scale = max(1.0, np.abs(A).max() * np.abs(P).max(), np.abs(P @ S @ P).max())
    assert np.abs(P @ A + A.T @ P - P @ S @ P).max() <= tol * scale
    assert np.array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() >= -tol * max(1.0, np.abs(P).max())
    ev = np.linalg.eigvals(A)
    assert r == np.sum(ev.real > delta)
    if r:
        assert np.linalg.matrix_rank(P, tol=1e-9 * np.abs(P).max()) == r
    assert np.linalg.eigvals(A - S @ P).real.max() <= max(delta, 1e-9) + 1e-9


def _cond_Y(A, B, delta):
    T, Z, sdim = sla.schur(A, output="complex", sort=lambda x: x.real <= delta)
    if sdim == A.shape[0]:
        return 1.0
    F = Z[:, sdim:].conj().T @ B
    return np.linalg.cond(sla.solve_continuous_lyapunov(T[sdim:, sdim:], F @ F.conj().T))


def test_random_matrices_against_schur_reference_and_scipy(rt):
    rng = np.random.default_rng(1)
    checked_scipy = 0
    for _ in range(200):
        n, m = int(rng.integers(1, 14)), int(rng.integers(1, 4))
        A, B = rng.normal(size=(n, n)), rng.normal(size=(n, m))
        st, P, r = care0_c(rt, A, B)
        assert st == 0
        kappa = _cond_Y(A, B, 1e-6)
        check_solution(A, B, P, r, 1e-6, 1e-13 * kappa + 1e-11)
        Pr, rr = refsim.care0(A, B)
        assert rr == r
        assert np.abs(P - Pr).max() <= (1e-12 * kappa + 1e-11) * max(1, np.abs(Pr).max())
        ev = np.linalg.eigvals(A)
        if np.abs(ev.real).min() > 0.05 and kappa < 1e6:   # scipy's CARE is valid here
            Ps = sla.solve_continuous_are(A, B, np.zeros((n, n)), np.eye(m))
            assert np.abs(P - Ps).max() <= 1e-8 * max(1, np.abs(Ps).max())
            checked_scipy += 1
    assert checked_scipy > 50


def test_five_to_eight_unstable_eigenvalues(rt):
    """r = 5..8 (the main path's range since it reaches 8; before, r > 4 always took the
    ordered-Schur fallback): A = Q T Q^T with known unstable eigenvalues, real and in
    conjugate pairs, 3 inputs as the planar robots have; against the Schur reference
    (refsim.care0, scipy) with the conditioning of Y in the tolerance."""
    rng = np.random.default_rng(25)
    seen = set()
    for t in range(80):
        n, r = int(rng.integers(10, 22)), 5 + t % 4
        lam = []
        while len(lam) < r:
            re = rng.uniform(0.2, 2.0)
            if len(lam) + 2 <= r and rng.random() < 0.4:
                im = rng.uniform(0.5, 3.0)
                lam += [re + 1j * im, re - 1j * im]
            else:
                lam.append(re)
        T = np.triu(0.3 * rng.normal(size=(n, n)), 1)
        i = 0
        blocks = lam + list(-rng.uniform(0.2, 2.0, n - r))
        while i < n:
            x = blocks[i]
            if np.iscomplex(x):
                T[i, i] = T[i + 1, i + 1] = x.real
                T[i, i + 1], T[i + 1, i] = abs(x.imag), -abs(x.imag)
                i += 2
            else:
                T[i, i] = x.real
                i += 1
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        A, B = Q @ T @ Q.T, rng.normal(size=(n, 3))
        st, P, rank = care0_c(rt, A, B)
        assert st == 0 and rank == r
        kappa = _cond_Y(A, B, 1e-6)
        check_solution(A, B, P, rank, 1e-6, 1e-13 * kappa + 1e-11)
        Pr, rr = refsim.care0(A, B)
        assert rr == r
        assert np.abs(P - Pr).max() <= (1e-12 * kappa + 1e-11) * max(1, np.abs(Pr).max())
        seen.add(r)
    assert seen == {5, 6, 7, 8}


def test_hurwitz_gives_zero_and_uncontrollable_unstable_mode_fails(rt):
    A = np.diag([-1.0, -2.0, -3.0])
    st, P, r = care0_c(rt, A, np.ones((3, 1)))
    assert st == 0 and r == 0 and not P.any()
    A = np.diag([-1.0, 2.0, 0.5])
    B = np.array([[1.0], [0.0], [1.0]])             # the +2 mode is unreachable
    st, P, r = care0_c(rt, A, B)
    assert st == 3 and np.all(P == -7.0)            # MG_E_SINGULAR, P untouched
    with pytest.raises(refsim.RuntimeFailure):
        refsim.care0(A, B)


def test_near_imaginary_axis(rt):
    """Re lambda <= delta counts as stable; a pair just outside gives a finite, valid P.
    (scipy's CARE silently returns a non-stabilising P with eigenvalues on the axis.)"""
    rng = np.random.default_rng(2)
    for eps in (0.0, 1e-9, 1e-7, 1e-5, 1e-3):
        R = np.array([[eps, 5.0], [-5.0, eps]])
        Q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
        A = Q @ sla.block_diag(R, np.diag([-1.0, -0.5, 2.0])) @ Q.T
        B = rng.normal(size=(5, 2))
        st, P, r = care0_c(rt, A, B, delta=1e-6)
        assert st == 0 and np.all(np.isfinite(P))
        assert r == (3 if eps > 1e-6 else 1)
        check_solution(A, B, P, r, 1e-6, 1e-9 * _cond_Y(A, B, 1e-6))


def test_real_matrices_along_the_line_manoeuvre(rt):
    """A~ of the thesis-3dof inverse (full model, mu = 1) along the line: eigenvalues
    cross the axis as the configuration changes; P is right at every sample."""
    tr = manoeuvres.get("line", TH)
    D = damping(TH, d=0.03, joint_damping=0.01)
    ranks = set()
    for k in range(0, len(tr.t), 125):
        th = kinematics.ik(TH, tr.p[k], branch=-1)
        At = stability.zero_dynamics_matrix(TH, th, 1.0, 30.0, D)
        io = refsim.InnerOuter(TH, 30.0, D, th, 1e-3)
        Bt = None
        z = np.r_[th, np.zeros(TH.n_q + TH.n_elastic)]
        M, C, J, Jd, p = io.terms(z)
        G = np.linalg.solve(M, io.B)
        dinv, _ = refsim.clamped_inverse(J @ G, 0.05)
        Bt = np.vstack([G, np.zeros((TH.n_elastic, TH.n_joints))]) @ dinv
        st, P, r = care0_c(rt, At, Bt)
        assert st == 0
        ranks.add(r)
        check_solution(At, Bt, P, r, 1e-6, 1e-10 * _cond_Y(At, Bt, 1e-6))
        Pr, rr = refsim.care0(At, Bt)
        kappa = _cond_Y(At, Bt, 1e-6)
        assert rr == r and np.abs(P - Pr).max() <= (1e-12 * kappa + 1e-9) * max(1, np.abs(Pr).max())
    assert max(ranks) > 0      # the true tip is nonminimum phase: unstable zeros exist


def test_inner_outer_step_matches_reference(rt):
    tr = manoeuvres.get("line", TH)
    th0 = kinematics.ik(TH, tr.p[0], branch=-1)
    D = damping(TH, d=0.03, joint_damping=0.01)
    K = 400
    c = rt.simulate((tr.p[:K], tr.pd[:K], tr.pdd[:K]), ff="inner-outer", theta0=th0,
                    params={"lambda": 30, "damping": 0.03, "joint_damping": 0.01}, loop=False)
    ref = refsim.InnerOuter(TH, 30.0, D, th0, 1e-3)
    out = [ref.step(tr.p[k], tr.pd[k], tr.pdd[k]) for k in range(K)]
    for i, key in enumerate(("tau_ff", "theta_d", "thetad_d", "p_ff")):
        b = np.array([o[i] for o in out])
        err = (np.abs(c[key] - b) / (np.abs(b).max(axis=0) + 1e-300)).max()
        assert err < 1e-7, (key, err)


class ModalInnerOuter(refsim.InnerOuter):
    """The numpy inner-outer with docs/theory.md section 3.5's modal terms (modes by scipy eigh)."""

    def __init__(self, robot, lambda_, zeta, rigid, theta_star, theta0, Ts):
        super().__init__(robot, lambda_, np.zeros((robot.n_q,) * 2), theta0, Ts)
        N, n = self.N, self.n
        f = {g.slot: g.fn for g in functions(robot)}
        self.f = f
        qs = np.r_[theta_star, np.zeros(n - N)]
        w, V = sla.eigh(self.md.K, np.array(f["mass"](qs)))
        self.Phi, self.Qe, Om2 = V[:N, N:], V[N:, N:], w[N:]
        self.K = np.diag(np.r_[np.zeros(N), Om2])
        self.D = np.diag(np.r_[rigid * np.ones(N), 2 * zeta * np.sqrt(Om2)])
        self.B = np.vstack([np.eye(N), self.Phi.T])

    def terms(self, z):
        N, n, f = self.N, self.n, self.f
        er, v = z[:N], z[n:]
        qf, vf = np.r_[er, np.zeros(n - N)], np.r_[v[:N], np.zeros(n - N)]
        M = sla.block_diag(np.array(f["rigid_mass"](er)), np.eye(n - N))
        C = sla.block_diag(np.array(f["rigid_coriolis"](er, v[:N])), np.zeros((n - N,) * 2))
        J, Jd = np.array(f["jac"](qf)), np.array(f["jdot"](qf, vf))
        Jm = np.hstack([J[:, :N], J[:, :N] @ self.Phi + J[:, N:] @ self.Qe])
        Jdm = np.hstack([Jd[:, :N], Jd[:, :N] @ self.Phi + Jd[:, N:] @ self.Qe])
        qE = np.r_[er + self.Phi @ z[N:n], self.Qe @ z[N:n]]
        return M, C, Jm, Jdm, np.array(f["fk"](qE)).ravel()

    def step(self, p_d, pd_d, pdd_d):
        u, _, _, p = super().step(p_d, pd_d, pdd_d)
        N, n = self.N, self.n
        return u, self.z[:N] + self.Phi @ self.z[N:n], self.z[n:n + N] + self.Phi @ self.z[n + N:], p


def test_modal_inner_outer_matches_reference(rt):
    tr = manoeuvres.get("line", TH)
    th0 = kinematics.ik(TH, tr.p[0], branch=-1)
    ths = kinematics.ik(TH, tr.p[-1], branch=-1)
    K = 300
    c = rt.simulate((tr.p[:K], tr.pd[:K], tr.pdd[:K]), ff="inner-outer-modal", theta0=th0,
                    params={"lambda": 30, "damping": 0.0, "zeta": 0.5, "joint_damping": 0.01},
                    theta_star=ths, loop=False)
    ref = ModalInnerOuter(TH, 30.0, 0.5, 0.01, ths, th0, 1e-3)
    out = [ref.step(tr.p[k], tr.pd[k], tr.pdd[k]) for k in range(K)]
    for i, key in enumerate(("tau_ff", "theta_d", "thetad_d", "p_ff")):
        b = np.array([o[i] for o in out])
        err = (np.abs(c[key] - b) / (np.abs(b).max(axis=0) + 1e-300)).max()
        assert err < 1e-7, (key, err)


def test_modal_inner_outer_line_magnitudes(rt):
    """thesis-3dof, modal, zeta = 0.5, lambda = 30, line: the tip reaches close to the end
    point and the errors have the magnitude of docs/theory.md sections 6 and 9 (feedforward L_inf y 2.53,
    phi 0.053; simulation y 4.32, phi 3.00; x 1e-2)."""
    from modelgen.studies.simulate import Settings, run
    res = run(TH, "line", Settings(ff="inner-outer", model="modal", params={"zeta": 0.5}), rt)
    ff, cl = res.ff_metrics, res.cl_metrics
    assert np.all(np.abs(cl["final"][:2]) < 0.02)            # within 2 cm of the end point
    assert ff["Linf"][1] < 2 * 0.0253 and ff["Linf"][2] < 2 * 0.00053 * 10
    assert cl["Linf"][1] < 2 * 0.0432 and cl["Linf"][2] < 2 * 0.0300


def test_eigenvalue_crossing_the_axis(rt):
    """Sweeping mu through mu_max moves zeros of A~_mu across the imaginary axis: the
    rank of P follows the unstable count, and P shrinks continuously to 0 as an eigenvalue
    reaches the axis (Y ~ |F|^2 / 2 Re(lambda)), never garbage."""
    D = damping(TH, d=0.03, joint_damping=0.01)
    th = np.array([0.0, 1.2, -1.5])
    G = np.linalg.solve(np.array(refsim.model(TH).dyn(np.r_[th, np.zeros(4)], np.zeros(7))[0]),
                        np.vstack([np.eye(3), np.zeros((4, 3))]))
    scan = stability.mu_max(TH, th, 30.0, D)
    ranks, sizes = [], []
    for mu in np.linspace(scan.mu_max - 0.01, 1.0, 41):
        At = stability.zero_dynamics_matrix(TH, th, mu, 30.0, D)
        J = np.array(refsim.model(TH).full(np.r_[th, np.zeros(4)], np.zeros(7))[3])
        Jmu = J.copy()
        Jmu[:, 3:] *= mu
        Bt = np.vstack([G, np.zeros((4, 3))]) @ np.linalg.inv(Jmu @ G)
        st, P, r = care0_c(rt, At, Bt)
        assert st == 0 and np.all(np.isfinite(P))
        check_solution(At, Bt, P, r, 1e-6, 1e-9 * _cond_Y(At, Bt, 1e-6))
        ranks.append(r)
        sizes.append(np.abs(P).max())
    assert ranks[0] == 0 and ranks[-1] > 0 and sorted(ranks) == ranks
    first = ranks.index(next(r for r in ranks if r > 0))
    assert sizes[first] < sizes[-1]          # small P just after the crossing, growing after


def test_eigenvalues_against_numpy(rt):
    """mg_eigenvalues (Hessenberg + Francis double-shift QR, the solver's first pass)."""
    L = rt.lib
    L.mg_eigenvalues.argtypes = [ctypes.c_int, P_, P_, P_, P_, ctypes.c_size_t]
    rng = np.random.default_rng(3)
    for t in range(300):
        n = int(rng.integers(1, 20))
        A = rng.normal(size=(n, n)) * 10 ** rng.uniform(-3, 3)
        A = np.triu(A) if t % 5 == 0 else (A + A.T if t % 7 == 0 else A)
        A = np.asfortranarray(A)
        wr, wi, w = np.zeros(n), np.zeros(n), np.zeros(n * n + n)
        assert L.mg_eigenvalues(n, A.ctypes.data_as(P_), wr.ctypes.data_as(P_),
                                wi.ctypes.data_as(P_), w.ctypes.data_as(P_), w.size) == 0
        ref = np.linalg.eigvals(A)
        got = wr + 1j * wi
        err = max(np.abs(ref - g).min() for g in got) / max(1.0, np.abs(ref).max())
        assert err < 1e-12
