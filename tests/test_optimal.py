"""The optimal noncausal feedforward (modelgen/studies/optimal.py), checked without the
optimiser:

* its torques, held over each period, integrated by an independent fixed-step Radau IIA
  written here on the numpy quadrature model (checks/numref.py), reproduce the
  optimiser's own trajectory (same discrete equations, other code: to the solver's
  constraint tolerance), and integrated by scipy's adaptive Radau at tight tolerance
  (the exact ZOH response) they reproduce it within the collocation's discretisation
  error, estimated by Richardson extrapolation of the numpy integrator at h and h/2;
* IPOPT reports Solve_Succeeded with its stated tolerance, and a failed solve raises;
* at small amplitude the torques agree with the linear-quadratic tracking solution of the
  model linearised at rest, discretised exactly (matrix exponential) and solved as one
  linear least-squares problem with numpy;
* the receding-horizon solution (overlapping windows, each started from the state the
  previous one committed) is a trajectory of the model (the numpy replay again), costs
  no less than the full-horizon optimum, and agrees with it better the longer the
  overlap, at the rate the truncation effect decays, with the a-posteriori seam
  estimate within a small factor of the true difference;
* bad input (preview, post, windows off the grid) is refused with exit 2 before anything
  is built, and an IPOPT failure exits 1 and writes nothing.

Problems are small (single link, 0.3 s quintic, Ts = 2 ms) so the file runs in seconds.
"""
import numpy as np
import pytest
from conftest import sigint_default
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from modelgen.checks.numref import NumericModel
from modelgen.cli import main
from modelgen.description.spec import load
from modelgen.studies import manoeuvres, optimal

TS = 2e-3
W_RATE = 1e-10


@pytest.fixture(scope="module")
def link():
    r = load("single-link")
    return r, NumericModel(r)


def _problem(r, amp, preview=0.1):
    tr = manoeuvres.quintic([0.0], [amp], 0.3, 0.5, TS, "test")
    p, n_pre, _ = optimal.extend(tr.p, TS, preview, 0.0)
    th0 = np.zeros(1)
    sol = optimal.solve(r, p, th0, TS, w_rate=W_RATE,
                        guess=optimal.rigid_guess(r, p, th0, TS))
    return p, th0, sol


@pytest.fixture(scope="module")
def moderate(link):
    """A 0.5 rad slew: well into the nonlinear range of the link's dynamics."""
    return _problem(link[0], 0.5)


# ------------------------------------------------------------- independent integrators

C3 = np.array([(4 - 6 ** 0.5) / 10, (4 + 6 ** 0.5) / 10, 1.0])   # Radau IIA nodes


def radau_tableau():
    """Radau IIA (3 stages) from its nodes: A_jl = int_0^{c_j} L_l(s) ds with L_l the
    Lagrange polynomials on c (computed here, not copied from the module under test)."""
    V = np.vander(C3, 3, increasing=True)            # V[j, k] = c_j^k
    coef = np.linalg.inv(V)                          # column l: coefficients of L_l
    P = np.array([[c ** (k + 1) / (k + 1) for k in range(3)] for c in C3])
    return P @ coef


def radau_replay(nm, tau, th0, h, sub=1):
    """Fixed-step Radau IIA (3 stages) on the numpy model, torque held per sample, `sub`
    steps per sample; Newton on the stage accelerations (finite-difference Jacobian per
    step). States at the samples."""
    A = radau_tableau()
    n, N = nm.n, nm.N
    q, v = np.r_[th0, np.zeros(n - N)], np.zeros(n)
    hs = h / sub
    out = [np.r_[q, v]]
    a = np.zeros(3 * n)

    def res(a, q, v, f_u):
        a = a.reshape(3, n)
        V = v + hs * A @ a
        Q = q + hs * A @ V
        return np.concatenate([nm.mass(Q[j]) @ a[j] - (f_u - nm.bias(Q[j], V[j])
                               - nm.K @ Q[j] - nm.D @ V[j]) for j in range(3)])
    for u in tau[:-1]:
        f_u = np.r_[u, np.zeros(n - N)]
        for _ in range(sub):
            r0 = res(a, q, v, f_u)
            d = 1e-6 * (1 + np.max(np.abs(a)))
            J = np.column_stack([(res(a + d * e, q, v, f_u) - r0) / d for e in np.eye(3 * n)])
            for it in range(30):
                da = np.linalg.solve(J, res(a, q, v, f_u))
                a = a - da
                if np.max(np.abs(da)) <= 1e-12 * (1 + np.max(np.abs(a))):   # roundoff ~1e-13
                    break
            else:
                raise AssertionError("the reference Radau stages did not converge")
            ar = a.reshape(3, n)
            V = v + hs * A @ ar
            Q = q + hs * A @ V
            q, v = Q[-1], V[-1]
        out.append(np.r_[q, v])
    return np.array(out)


def exact_replay(nm, tau, th0, h):
    """The ZOH response by scipy's adaptive Radau at tight tolerance, per sample."""
    n, N = nm.n, nm.N
    z = np.r_[th0, np.zeros(2 * n - N)]
    out = [z]
    for u in tau[:-1]:
        f_u = np.r_[u, np.zeros(n - N)]

        def rhs(t, z):
            q, v = z[:n], z[n:]
            return np.r_[v, np.linalg.solve(nm.mass(q), f_u - nm.bias(q, v) - nm.K @ q
                                            - nm.D @ v)]
        s = solve_ivp(rhs, (0.0, h), z, method="DOP853", rtol=1e-12, atol=1e-14)
        assert s.success
        z = s.y[:, -1]
        out.append(z)
    return np.array(out)


def tips(nm, Z):
    return np.array([nm.fk(z[:nm.n]) for z in Z])


# ------------------------------------------------------------------------ the checks

def test_tableau_matches_the_module():
    """The module's Radau IIA coefficients are the collocation ones computed here."""
    c, A = optimal.RADAU[3]
    assert np.allclose(c, C3, rtol=0, atol=1e-15)
    assert np.allclose(A, radau_tableau(), rtol=0, atol=1e-14)


def test_ipopt_status_and_tolerance(moderate):
    _, _, sol = moderate
    assert sol.status == "Solve_Succeeded" and sol.success
    assert sol.tol == optimal.TOL == 1e-8
    assert sol.inf_pr <= sol.tol and sol.inf_du <= sol.tol


def test_replay_through_the_numpy_plant(link, moderate):
    r, nm = link
    p, th0, sol = moderate
    Zh = radau_replay(nm, sol.tau, th0, TS, 1)
    # same scheme, other code: the optimiser's states are the scheme's to the accumulated
    # constraint residual (IPOPT's inf_pr ~1e-15 per defect, 300 steps) plus the two
    # models' roundoff difference (~1e-13 relative): 1e-9 rad is far above that sum and
    # far below any discretisation or modelling error
    assert np.max(np.abs(Zh[:, :nm.n] - sol.q)) < 1e-9
    assert np.max(np.abs(tips(nm, Zh) - sol.p)) < 1e-9
    # the exact ZOH response: within the order-5 global error of the collocation,
    # estimated from h and h/2 (Richardson: e_h = (x_h - x_h/2) 2^5 / (2^5 - 1)),
    # with a factor 3 for the estimate's own uncertainty
    Zh2 = radau_replay(nm, sol.tau, th0, TS, 2)
    p_h, p_h2 = tips(nm, Zh), tips(nm, Zh2)
    e_rich = np.max(np.abs(p_h - p_h2)) * 32 / 31
    Ze = exact_replay(nm, sol.tau, th0, TS)
    err = np.max(np.abs(tips(nm, Ze) - sol.p))
    assert err <= 3 * e_rich + 1e-11, (err, e_rich)
    # and the estimate is small against what is being measured (the tracking error)
    assert e_rich < 0.01 * np.max(np.abs(sol.p - p))


def _lq(nm, p, th0, h, w_rate):
    """min sum_k h e_k^2 + w_rate sum_k h ((u_k - u_k-1)/h)^2 for the linearisation at
    rest (exact ZOH discretisation), k over the samples the optimiser weights."""
    n, N = nm.n, nm.N
    q0 = np.r_[th0, np.zeros(n - N)]
    M = nm.mass(q0)
    Mi = np.linalg.inv(M)
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ nm.K, -Mi @ nm.D]])
    Bc = np.vstack([np.zeros((n, N)), Mi[:, :N]])
    E = expm(np.block([[Ac, Bc], [np.zeros((N, 2 * n + N))]]) * h)
    Ad, Bd = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
    C = np.hstack([nm.jac(q0), np.zeros((p.shape[1], n))])
    K = p.shape[0]
    ni = K - 1                                       # torques u_0 .. u_{K-2}
    G = np.zeros((ni, ni))                           # y_k (k = 1..K-1) = sum_j G[k-1, j] u_j
    Ak_B = Bd.copy()
    for d in range(ni):                              # y_{j+1+d} gets C Ad^d Bd u_j
        g = (C @ Ak_B).item()
        for j in range(ni - d):
            G[j + d, j] = g
        Ak_B = Ad @ Ak_B
    y0 = nm.fk(q0)[0]
    r = p[1:, 0] - y0
    Dm = (np.eye(ni) - np.eye(ni, k=-1)) / h         # (u_k - u_{k-1}) / h, u_{-1} = 0
    Als = np.vstack([np.sqrt(h) * G, np.sqrt(w_rate * h) * Dm])
    b = np.r_[np.sqrt(h) * r, np.zeros(ni)]
    u, *_ = np.linalg.lstsq(Als, b, rcond=None)
    return u


@pytest.mark.parametrize("amp", [1e-3])
def test_small_amplitude_agrees_with_linear_lq(link, amp):
    r, nm = link
    p, th0, sol = _problem(r, amp)
    u_lq = _lq(nm, p, th0, TS, W_RATE)
    u = sol.tau[:-1, 0]
    rel = np.max(np.abs(u - u_lq)) / np.max(np.abs(u_lq))
    # differences: the nonlinear terms and the collocation against the exact
    # discretisation ((omega h)^6 / 2400 ~ 1e-8 for the link's fastest mode, 103 rad/s).
    # The link's dynamics are odd under reflecting the motion (theta, q_e -> -theta,
    # -q_e), so the first nonlinear correction is cubic: relative size ~ amp^2 = 1e-6
    # times a modest constant. 1e-4 allows that constant up to 100 (measured: 3e-6).
    assert rel < 1e-4, rel
    # at a large amplitude the same comparison must fail (the check can see nonlinearity)
    p5, th5, sol5 = _problem(r, 0.5) if amp != 0.5 else (p, th0, sol)
    u5 = _lq(nm, p5, th5, TS, W_RATE)
    rel5 = np.max(np.abs(sol5.tau[:-1, 0] - u5)) / np.max(np.abs(u5))
    assert rel5 > 3 * rel


def test_compiled_pieces_match_the_vm(link, moderate, monkeypatch):
    """The piece derivatives run as compiled C (CasADi's code generator, the system
    compiler); with compilation off the same NLP is evaluated by CasADi's VM: the same
    arithmetic in another order, so the solutions agree to roundoff amplified by the
    Newton steps (1e-9 of the peak torque is far above that, far below any error)."""
    r, _ = link
    p, th0, sol = moderate
    pc = optimal._pieces(r, TS, 3)
    assert [getattr(pc, k).class_name() for k in ("grad", "jac", "hess")] == ["External"] * 3
    monkeypatch.setattr(optimal, "COMPILE", False)
    assert optimal._pieces(r, TS, 3).hess.class_name() == "SXFunction"
    vm = optimal.solve(r, p, th0, TS, w_rate=W_RATE, guess=optimal.rigid_guess(r, p, th0, TS))
    assert vm.iterations == sol.iterations
    assert np.max(np.abs(vm.tau - sol.tau)) < 1e-9 * np.max(np.abs(sol.tau))


def test_ipopt_failure_raises(link):
    r, _ = link
    tr = manoeuvres.quintic([0.0], [0.5], 0.3, 0.5, TS, "test")
    with pytest.raises(optimal.OptimalFailed, match="Maximum_Iterations_Exceeded"):
        optimal.solve(r, tr.p, np.zeros(1), TS, max_iter=1)


# ------------------------------------------------------------- receding-horizon windows

@pytest.fixture(scope="module")
def gentle(link):
    """0.3 rad in 1 s, held 0.5 s, Ts = 5 ms: 300 intervals, the full horizon and
    windows of 1 s with 0.4 s and 0.8 s overlap."""
    r, _ = link
    ts = 5e-3
    tr = manoeuvres.quintic([0.0], [0.3], 1.0, 1.5, ts, "gentle")
    th0 = np.zeros(1)
    g = optimal.rigid_guess(r, tr.p, th0, ts)
    run = lambda **kw: optimal.solve(r, tr.p, th0, ts, w_rate=W_RATE, guess=g, **kw)
    return ts, tr.p, th0, run(window=100.0), {o: run(window=1.0, overlap=o)
                                              for o in (0.4, 0.8)}


def test_window_plan():
    full = optimal.AUTO_FULL
    assert optimal.plan(full, 1e-3) == (full, 1000)            # one NLP
    assert optimal.plan(full + 1, 1e-3) == (optimal.AUTO_WINDOW, 1000)
    assert optimal.plan(10 * full, 1e-4, overlap=0.5) == (15000, 5000)   # >= 3 overlaps
    assert optimal.plan(500, 1e-3, window=0.3, overlap=0.1) == (300, 100)
    assert optimal.plan(500, 1e-3, window=0.5, overlap=0.1)[0] == 500   # covers it all
    with pytest.raises(ValueError, match="--window 0.1 s must be longer than --overlap"):
        optimal.plan(500, 1e-3, window=0.1, overlap=0.1)
    with pytest.raises(ValueError, match="at most"):
        optimal.plan(10 ** 6, 1e-3, window=100.0, overlap=0.1)
    # a window barely longer than its overlap: thousands of NLPs, refused (counted:
    # 1 + ceil((6000 - 1002) / 2) = 2500); the automatic plan stays within the cap
    with pytest.raises(ValueError, match="2500 NLPs .*at most 1000"):
        optimal.plan(6000, 1e-3, window=1.002, overlap=1.0)
    assert optimal.plan(6000, 1e-3, window=1.2, overlap=1.0) == (1200, 1000)   # 25 NLPs
    for ts, ov in ((1e-3, 1.0), (1e-3, 0.0), (1e-4, 0.3)):
        L, O = optimal.plan(optimal.MAX_HORIZON, ts, overlap=ov)
        assert 1 + -(-(optimal.MAX_HORIZON - L) // (L - O)) <= optimal.MAX_WINDOWS


def test_windowed_agrees_with_full_horizon(link, gentle):
    r, nm = link
    ts, p, th0, full, win = gentle
    assert len(full.info["windows"]) == 1
    assert [len(win[o].info["windows"]) for o in (0.4, 0.8)] == [2, 4]
    scale = np.max(np.abs(full.tau))
    rel = {o: np.max(np.abs(s.tau - full.tau)) / scale for o, s in win.items()}
    for o, s in win.items():
        # the stitched solution is one trajectory of the model (each window starts from
        # the state the previous one committed): the independent replay follows it
        Z = radau_replay(nm, s.tau, th0, ts, 1)
        assert np.max(np.abs(Z[:, :nm.n] - s.q)) < 1e-9
        # the full horizon is the optimum: a windowed solution costs no less (to the
        # solver's tolerance on J ~ 1e-8 relative)
        assert s.cost >= full.cost * (1 - 1e-7)
        # the seam estimate (torque change at the commit points) is of the order of the
        # true difference: measured 2 to 4 times below it
        seam = s.info["seam_dtau"] / scale
        assert seam <= rel[o] <= 10 * seam, (o, seam, rel[o])
    # the effect of truncating the horizon decays with the overlap, about exp(-O / tau)
    # with tau ~ 0.12 s for the link (measured 2.5e-3 at 0.4 s and 8.4e-5 at 0.8 s)
    assert rel[0.8] < rel[0.4] / 10
    assert rel[0.8] < 1e-3


# ------------------------------------------------------------------------ the command

def _csv(tmp_path):
    tr = manoeuvres.quintic([0.0], [0.3], 0.2, 0.3, 1e-3, "short")
    f = tmp_path / "short.csv"
    manoeuvres.to_csv(tr, f)
    return f


@pytest.mark.parametrize("extra, words", [
    (["--preview", "-0.1"], ["--preview", "-0.1"]),
    (["--preview", "50"], ["--preview", "50", "[0, 10]"]),
    (["--post", "1e9"], ["--post"]),
    (["--preview", "0.0005"], ["--preview", "whole number"]),
    (["--rate-weight", "-1"], ["--rate-weight"]),
    (["--mu", "0.5"], ["--mu", "does not apply to --ff optimal"]),
    (["--window", "0.0005"], ["--window", "whole number"]),
    (["--window", "-1"], ["--window", "-1", "[0, 1000]"]),
    (["--window", "0.1"], ["--window 0.1 s", "--overlap 1 s"]),
    (["--window", "0.2", "--overlap", "0.1005"], ["--overlap", "whole number"]),
    (["--window", "0.003", "--overlap", "0.001", "--preview", "3"],
     ["--window 0.003 s", "1650 NLPs", "at most 1000"]),    # 1 + ceil((3300 - 3) / 2)
])
def test_bad_input_refused_before_building(tmp_path, capsys, monkeypatch, extra, words):
    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv("MODELGEN_CACHE", str(cache))
    rc = main(["simulate", "single-link", "--manoeuvre", str(_csv(tmp_path)), "--ff",
               "optimal", "--out", str(tmp_path / "out")] + extra)
    err = capsys.readouterr().err
    assert rc == 2, err
    for w in words:
        assert w in err, (w, err)
    assert list(cache.iterdir()) == [] and not (tmp_path / "out").exists()


def test_preview_on_a_causal_method_refused(capsys):
    rc = main(["simulate", "single-link", "--manoeuvre", "single-link-slew", "--preview", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "--preview does not apply to --ff modified-tip" in err


def test_ipopt_failure_exits_1_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(optimal, "MAX_ITER", 1)
    rc = main(["simulate", "single-link", "--manoeuvre", str(_csv(tmp_path)), "--ff",
               "optimal", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "Maximum_Iterations_Exceeded" in err and "no torques" in err
    assert not (tmp_path / "out").exists()


def test_command_end_to_end(tmp_path, capsys):
    """The torques drive the C loop: with plant = model the closed loop and the open-loop
    replay follow the optimiser's tip (the PD corrects almost nothing)."""
    import json
    rc = main(["simulate", "single-link", "--manoeuvre", str(_csv(tmp_path)), "--ff",
               "optimal", "--preview", "0.1", "--json", "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert rc == 0
    js = json.loads(out)
    o = js["optimal"]
    assert o["status"] == "Solve_Succeeded" and o["preview_s"] == pytest.approx(0.1)
    assert js["samples"] == 401
    ff = js["feedforward"]["L_inf" if "L_inf" in js["feedforward"] else "Linf"]["angle"]
    cl = js["closed_loop"]["Linf"]["angle"]
    ol = o["open_loop"]["Linf"]["angle"]
    # the C plant (ROS34PW2, order 3) against the model's collocation: close, not equal
    assert abs(cl - ff) < 0.05 * ff + 1e-7 and abs(ol - ff) < 0.05 * ff + 1e-7
    assert (tmp_path / "out" / "timeseries.csv").exists()


# ------------------------------------------------------------------ Ctrl-C inside IPOPT

# the CLI with the NLP solve announced on stderr, and whether the interrupt left IPOPT as
# KeyboardInterrupt reported (the CLI must print only its own line besides these markers)
ANNOUNCING = """
import sys
from modelgen.studies import optimal
real = optimal._solve_nlp
def announced(*a, **k):
    sys.stderr.write("SOLVING\\n"); sys.stderr.flush()
    try:
        return real(*a, **k)
    except KeyboardInterrupt:
        sys.stderr.write("KI-FROM-SOLVE\\n"); sys.stderr.flush()
        raise
optimal._solve_nlp = announced
from modelgen.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("extra", [[], ["--window", "1", "--overlap", "0.5"]])
def test_ctrl_c_during_ipopt_is_an_interrupt(tmp_path, extra):
    """SIGINT while IPOPT iterates (one NLP, or the first receding-horizon window): exit
    130 with the CLI's one line, not 'not solved' (NonIpopt_Exception_Thrown) and not
    CasADi's KeyboardInterruptException warning; nothing written."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-c", ANNOUNCING, "simulate", "single-link",
                          "--manoeuvre", "single-link-slew", "--ff", "optimal",
                          "--out", str(out)] + extra, env=env, cwd=root,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=sigint_default)
    line = p.stderr.readline()
    assert line.strip() == "SOLVING", line + p.stderr.read()
    time.sleep(0.3)             # into IPOPT's iterations (one NLP takes about a second)
    p.send_signal(signal.SIGINT)
    err = p.stderr.read()
    rc = p.wait(timeout=120)
    lines = [ln for ln in err.splitlines() if ln not in ("SOLVING", "KI-FROM-SOLVE")]
    assert rc == 130, err
    assert lines == ["modelgen: interrupted"], err
    assert "KI-FROM-SOLVE" in err, err          # it did land inside the solve
    assert not out.exists()


@pytest.mark.parametrize("args", [
    ["simulate", "single-link", "--manoeuvre", "single-link-slew", "--ff", "optimal"],
    ["simulate", "single-link", "--manoeuvre", "single-link-slew"],
    ["simulate", "dd-arm", "--loop", "ct"],
    ["stability", "thesis-3dof"],
    ["derive", "single-link"],
])
def test_study_out_with_a_missing_parent_refused(tmp_path, capsys, monkeypatch, args):
    """A study's --out whose parent folder does not exist: exit 2 naming it, before any
    work, and no folder chain created (as export and fmu do)."""
    monkeypatch.setattr(optimal, "solve", lambda *a, **k: pytest.fail("solved"))
    out = tmp_path / "missing" / "deeper" / ("r.md" if args[0] == "derive" else "x")
    assert main(args + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out {out}: the folder {out.parent} does not exist" in err, err
    assert list(tmp_path.iterdir()) == []
