"""Descriptions without a closed-form IK, redundant ones (more joints than outputs)
included, through IK, simulate, the C inverses and the stability analysis (docs/runtime.md, "Redundant robots").

Five robots written here: a 4-body flexible arm with a pose output, a 3-joint arm with a
position output, a 2-joint arm with an angle output, a 1-joint arm with an angle output
(square, closed form) and a 5-body arm with a pose output. Each runs a quintic (written
as a CSV of tip samples) end to end through `simulate.run` (the C runtime, feedforward
inside the PD loop) with the modified-tip and the rigid feedforward, compared sample by
sample with the independent numpy reference (refsim) at relative 1e-8."""
from __future__ import annotations

import ctypes
import math
import subprocess
import tomllib
from functools import lru_cache

import numpy as np
import pytest

from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.native.runtime import Runtime
from modelgen.planar import kinematics
from modelgen.planar.bodies import damping
from modelgen.planar.functions import functions
from modelgen.studies import manoeuvres as man
from modelgen.studies import stability
from modelgen.studies.simulate import Settings, run

MU, LAM, TS = 0.75, 30.0, 1e-3
FLEX1 = ('hub = { length = 0.05, mass = 1.5, inertia = 0.02, com = 0.01 }\n'
         'arm = { length = 0.35, mass = 0.2, EI = 30.0, modes = 1 }\n'
         'tip = { length = 0.05, mass = 0.8, inertia = 0.004, com = 0.03 }\n')
FLEX2 = ('armature = 0.02\n'
         'hub = { length = 0.05, mass = 1.0, inertia = 0.005, com = 0.01 }\n'
         'arm = { length = 0.3, mass = 0.15, EI = 30.0, modes = 1 }\n'
         'tip = { length = 0.05, mass = 0.5, inertia = 0.002, com = 0.03 }\n')


def _rigid(length, mass):
    return (f"armature = 0.01\nhub = {{ length = {length}, mass = {mass}, "
            f"inertia = {mass * length * length / 3:.6g}, com = {length / 2} }}\n")


def _robot(name, bodies, output, payload=True):
    text = f'name = "{name}"\n' + "".join("[[body]]\n" + b for b in bodies)
    if payload:
        text += "[payload]\nmass = 0.5\ninertia = 0.005\ncom = 0.05\n"
    text += f'[end_effector]\noutput = "{output}"\n[damping]\nd = 0.001\njoint = 0.01\n'
    return spec.parse(tomllib.loads(text), f"<{name}>")


ROBOTS = {
    "4pose": _robot("red-4pose", [FLEX1, FLEX2, _rigid(0.2, 0.5), _rigid(0.1, 0.4)], "pose"),
    "3pos": _robot("red-3pos", [FLEX1, FLEX2, _rigid(0.15, 0.5)], "position"),
    "2ang": _robot("red-2ang", [FLEX1, FLEX2], "angle"),
    "1ang": _robot("sq-1ang", [FLEX1], "angle"),
    "5pose": _robot("red-5pose", [FLEX1, _rigid(0.25, 0.8), _rigid(0.2, 0.6),
                                  _rigid(0.15, 0.5), _rigid(0.1, 0.4)], "pose"),
}


@lru_cache(maxsize=None)
def runtime(key):
    return Runtime(ROBOTS[key])


def _fns(r):
    return {g.slot: g.fn for g in functions(r)}


def fk(r, th):
    return np.array(_fns(r)["rigid_fk"](th), dtype=float).ravel()


def _starts(r):
    """Start and end joint angles of the test manoeuvre (tip samples come from them)."""
    N = r.n_joints
    th_s = np.linspace(0.3, 0.9, N)
    return th_s, th_s + np.linspace(0.4, -0.3, N)


def quintic(r, T=1.0, Ts=TS, t_f=0.6):
    th_s, th_e = _starts(r)
    return man.quintic(fk(r, th_s), fk(r, th_e), t_f, T, Ts, name="test-quintic")


def _err(r, a, b):
    """max |a - b| with the angle rows of the output compared modulo 2 pi"""
    e = np.asarray(a, float) - np.asarray(b, float)
    rows = list(kinematics.angle_rows(r))
    e[..., rows] = kinematics.wrap(e[..., rows])
    return np.abs(e).max()


def _close(a, b, rtol, what):
    a, b = np.asarray(a), np.asarray(b)
    scale = np.abs(b).max(axis=0) + 1e-300
    err = (np.abs(a - b) / scale).max()
    assert err < rtol, f"{what}: relative error {err:.3g} >= {rtol:g}"


# ------------------------------------------------------------------ inverse kinematics

@pytest.mark.parametrize("key", list(ROBOTS))
def test_ik_reaches_the_target_and_theta0_picks_the_branch(key):
    r = ROBOTS[key]
    th_a, _ = _starts(r)
    th_b = -th_a                                  # the mirrored arm: the other branch
    for th in (th_a, th_b):
        p = fk(r, th)
        assert _err(r, fk(r, kinematics.ik(r, p)), p) < 1e-10
        # a guess that solves the target comes back unchanged (a square chain: the one
        # solution on that branch)
        np.testing.assert_allclose(kinematics.ik(r, p, guess=th), th, atol=1e-10)
    if r.n_joints < 2:
        return
    # the same target from guesses on both sides: two different solutions, each on its
    # guess's side (sign of theta_2) and each reaching the target
    p = fk(r, th_a)
    sa, sb = (kinematics.ik(r, p, guess=g) for g in (th_a + 0.05, th_b))
    assert _err(r, fk(r, sa), p) < 1e-10 and _err(r, fk(r, sb), p) < 1e-10
    assert np.sin(sa[1]) > 0 > np.sin(sb[1]), (sa, sb)
    if r.n_out < r.n_joints:
        # the secondary criterion: theta - guess has no component in the null space of
        # J_r (the optimality condition of the nearest solution), checked with numpy's SVD
        g = th_a + 0.05
        J = np.array(_fns(r)["rigid_jac"](sa))
        Z = np.linalg.svd(J)[2][r.n_out:]
        assert np.abs(Z @ (sa - g)).max() < 1e-8 * max(1, np.linalg.norm(sa - g))


def test_ik_nearest_solution_analytic():
    """2 equal links, angle output atan2(y, x) = theta1 + theta2 / 2 exactly: the solution
    nearest a guess is its orthogonal projection on that line, the one nearest 0 without."""
    r = ROBOTS["2ang"]
    assert kinematics.link_lengths(r)[0] == pytest.approx(kinematics.link_lengths(r)[1],
                                                          rel=1e-12)
    a = np.array([1.0, 0.5]) / math.sqrt(1.25)
    for phi, g in ((0.75, [0.4, 1.0]), (-1.2, [0.3, -2.0]), (2.9, [2.0, 2.0])):
        g = np.array(g)
        want = g + (phi - g @ [1.0, 0.5]) / math.sqrt(1.25) * a
        np.testing.assert_allclose(kinematics.ik(r, [phi], guess=g), want, atol=1e-10)
        np.testing.assert_allclose(kinematics.ik(r, [phi]), phi / math.sqrt(1.25) * a,
                                   atol=1e-10)


def test_unreachable_and_not_invertible():
    r = ROBOTS["4pose"]
    with pytest.raises(kinematics.Unreachable, match="outside the workspace"):
        kinematics.ik(r, [2.0, 0.0, 0.0])            # beyond the reach of the wrist
    tr = quintic(r)
    tr.p[300, 0] = 3.0
    with pytest.raises(kinematics.Unreachable, match="sample 300"):
        man.check_reachable(r, tr)
    two = _robot("two-pose", [FLEX1, FLEX2], "pose")
    with pytest.raises(kinematics.NotInvertible, match="end_effector.output.*only 2 joint"):
        kinematics.check_invertible(two)
    with pytest.raises(ValueError, match="only 2 joint"):
        run(two, "line", Settings(ff="rigid"))
    with pytest.raises(ValueError, match="only 2 joint"):
        stability.eigenvalues(two, [0.1, 0.2], MU, LAM, damping(two, d=0.03))


# ------------------------------------------------------------------ end to end

def _run(key, ff, csv, **kw):
    r = ROBOTS[key]
    N = r.n_joints
    s = Settings(ff=ff, kp=[40.0] * N, kd=[10.0] * N, theta0=list(_starts(r)[0]), **kw)
    return run(r, str(csv), s, runtime(key))


@pytest.mark.parametrize("key", list(ROBOTS))
def test_simulate_end_to_end_matches_reference(key, tmp_path):
    r = ROBOTS[key]
    tr = quintic(r)
    csv = tmp_path / "tip.csv"
    man.to_csv(tr, csv)
    res = {}
    for ff in ("modified-tip", "rigid"):
        res[ff] = c = _run(key, ff, csv)
        np.testing.assert_allclose(c.theta0, _starts(r)[0], atol=1e-10)  # --theta0 solves it
        ref = refsim.simulate(r, tr, ff=ff, mu=MU, lambda_=LAM, d=0.03, joint_damping=0.01,
                              theta0=c.theta0, closed_loop=False)
        for k in ("tau_ff", "theta_d", "thetad_d", "p_ff"):
            _close(c.out[k], ref[k], 1e-8, f"{key} {ff} {k}")
    motion = np.abs(tr.p - tr.p[0]).max(axis=0)
    # the rigid inverse's own tip is the target (its IK converged at every sample)
    assert _err(r, res["rigid"].out["p_ff"], tr.p) < 1e-10
    # the modified tip's model tip follows the target to a few per cent of the motion
    # (mu = 0.75 keeps a quarter of the elastic deflection out of the output) and ends
    # near it; inside the loop it beats the rigid feedforward on every coordinate
    mt = res["modified-tip"]
    assert np.all(mt.ff_metrics["Linf"] < 0.2 * motion), (mt.ff_metrics["Linf"], motion)
    assert np.all(np.abs(mt.ff_metrics["final"]) < 0.05 * motion)
    assert np.all(mt.cl_metrics["L2"] < res["rigid"].cl_metrics["L2"]), (
        mt.cl_metrics["L2"], res["rigid"].cl_metrics["L2"])


@pytest.mark.parametrize("key", ["4pose", "1ang"])
def test_modal_matches_reference(key):
    """the modal modified tip (modes frozen at theta* = the end nearest the start),
    redundant and square, against refsim's modal reference (scipy's eigh modes)"""
    r = ROBOTS[key]
    tr = quintic(r, T=0.8)
    th0 = kinematics.ik(r, tr.p[0], guess=_starts(r)[0])
    ts = kinematics.ik(r, tr.p[-1], guess=th0)
    c = runtime(key).simulate((tr.p, tr.pd, tr.pdd), ff="modified-tip-modal", theta0=th0,
                              params={"mu": MU, "lambda": LAM, "damping": 0.0, "zeta": 0.5, "joint_damping": 0.01}, Ts=TS, loop=False,
                              theta_star=ts)
    ref = refsim.simulate(r, tr, ff="modified-tip", mu=MU, lambda_=LAM, d=0.0, zeta=0.5,
                          joint_damping=0.01, theta0=th0, closed_loop=False,
                          model_kind="modal", theta_star=ts)
    for k in ("tau_ff", "theta_d", "thetad_d", "p_ff"):
        _close(c[k], ref[k], 1e-8, f"modal {k}")


@pytest.mark.parametrize("key", ["3pos", "4pose"])
def test_rigid_redundant_rates_are_the_derivatives(key):
    """thetad_d and thetadd_d (from tau_ff = M_rr thetadd + C_rr thetad) against central
    differences of theta_d and thetad_d. The solution nearest the previous sample is a
    first-order (implicit-Euler-like) discretisation of thetad = J^+ pd, and the
    quintic's jerk jumps at t = 0 and t_f: both errors are first order in Ts, so halving
    Ts must halve them (a wrong formula would leave an O(1) error)."""
    r = ROBOTS[key]
    f = _fns(r)
    errs = []
    for Ts in (1e-3, 5e-4):
        tr = quintic(r, Ts=Ts)
        th0 = kinematics.ik(r, tr.p[0], guess=_starts(r)[0])
        c = runtime(key).simulate((tr.p, tr.pd, tr.pdd), ff="rigid", theta0=th0, Ts=Ts,
                                  loop=False)
        th, thd = c["theta_d"], c["thetad_d"]
        thdd = np.array([np.linalg.solve(np.array(f["rigid_mass"](a)),
                                         tau - np.array(f["rigid_coriolis"](a, b)) @ b)
                         for a, b, tau in zip(th, thd, c["tau_ff"])])
        e1 = np.abs((th[2:] - th[:-2]) / (2 * Ts) - thd[1:-1]).max() / np.abs(thd).max()
        e2 = np.abs((thd[2:] - thd[:-2]) / (2 * Ts) - thdd[1:-1]).max() / np.abs(thdd).max()
        errs.append((e1, e2))
    (a1, a2), (b1, b2) = errs
    assert a1 < 1e-3 and a2 < 2e-2, errs
    assert b1 < 0.6 * a1 and b2 < 0.6 * a2, errs


# ------------------------------------------------------------------ null space, direct C

class _MtipParams(ctypes.Structure):       # mg_mtip_params (mg_mtip.h)
    _fields_ = [("mu", ctypes.c_double), ("lambda_", ctypes.c_double),
                ("D", ctypes.POINTER(ctypes.c_double)), ("Ts", ctypes.c_double)]


class _WS(ctypes.Structure):
    _fields_ = [("n_real", ctypes.c_size_t), ("n_int", ctypes.c_size_t)]


def _p(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Mtip:
    """mg_mtip_init / mg_mtip_set_null_space / mg_mtip_step through ctypes."""

    def __init__(self, key, theta0, D):
        rt = runtime(key)
        L, self.r = rt.lib, rt.robot
        P = ctypes.POINTER(ctypes.c_double)
        L.mg_mtip_work_size.restype, L.mg_mtip_work_size.argtypes = _WS, [ctypes.c_void_p]
        L.mg_mtip_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, P, P,
                                   ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t]
        L.mg_mtip_set_null_space.argtypes = [ctypes.c_void_p, ctypes.c_double,
                                             ctypes.c_double, P]
        L.mg_mtip_step.argtypes = [ctypes.c_void_p] + [P] * 7
        L.mg_io_init.argtypes = [ctypes.c_void_p] * 4 + [P, ctypes.c_size_t,
                                                         ctypes.c_void_p, ctypes.c_size_t]
        self.L, self.model = L, ctypes.byref(rt.model)
        ws = L.mg_mtip_work_size(self.model)
        self.s = (ctypes.c_double * 16384)()
        self.rw, self.iw = np.zeros(ws.n_real), (ctypes.c_longlong * max(ws.n_int, 1))()
        self.ws = ws
        self.D = np.ascontiguousarray(np.asarray(D, float).ravel(order="F"))
        self.th0 = np.ascontiguousarray(theta0, float)
        self.params = _MtipParams(MU, LAM, _p(self.D), TS)
        self.init_status = L.mg_mtip_init(self.s, self.model, ctypes.byref(self.params),
                                          _p(self.th0), _p(self.rw), ws.n_real, self.iw,
                                          ws.n_int)

    def set_null_space(self, kp, kd, ref=None):
        ref = None if ref is None else np.ascontiguousarray(ref, float)
        return self.L.mg_mtip_set_null_space(self.s, kp, kd, None if ref is None else _p(ref))

    def run(self, tr):
        N, no = self.r.n_joints, self.r.n_out
        out = [np.zeros((len(tr.t), k)) for k in (N, N, N, no)]
        for k in range(len(tr.t)):
            ins = [np.ascontiguousarray(x[k]) for x in (tr.p, tr.pd, tr.pdd)]
            row = [np.zeros(o.shape[1]) for o in out]
            st = self.L.mg_mtip_step(self.s, *[_p(x) for x in ins], *[_p(x) for x in row])
            assert st == 0, (k, st)
            for o, x in zip(out, row):
                o[k] = x
        return out


def test_null_space_term_stops_the_joints_in_a_long_hold():
    """3-joint position arm: after a 0.6 s move the target is held for 4.4 s. With the
    default null-space term the joints come to rest (critically damped at lambda/10 =
    3 rad/s: after 4 s e^-12 (1 + 12) ~ 1e-4 of the velocity is left); with the gains
    set to 0 the null-space velocity left by the move is never braked and the joints
    drift. The C with changed gains and posture matches the numpy reference given the
    same. The rigid inverse holds the joints exactly."""
    key = "3pos"
    r = ROBOTS[key]
    tr = quintic(r, T=5.0)
    th0 = kinematics.ik(r, tr.p[0], guess=_starts(r)[0])
    D = damping(r, d=0.03, joint_damping=0.01)
    hold = tr.t >= 0.6
    last = tr.t >= 4.0
    default = Mtip(key, th0, D)
    assert default.init_status == 0
    _, th_d, thd_d, _ = default.run(tr)
    peak = np.abs(thd_d).max()
    assert np.abs(thd_d[last]).max() < 1e-3 * peak
    free = Mtip(key, th0, D)
    assert free.set_null_space(-1.0, 0.0) == 1               # MG_E_ARG, nothing changed
    assert free.set_null_space(0.0, 0.0) == 0
    _, th_f, thd_f, _ = free.run(tr)
    drift = np.abs(th_f[-1] - th_f[np.argmax(last)]).max()   # over the last second
    still = np.abs(th_d[-1] - th_d[np.argmax(last)]).max()
    assert drift > 1e-3 and drift > 100 * still, (drift, still)
    assert np.abs(thd_f[last]).max() > 0.1 * np.abs(thd_f[hold]).max()
    # other gains and posture: C against the reference given the same
    ref_th = th0 + np.array([0.1, -0.1, 0.05])
    other = Mtip(key, th0, D)
    assert other.set_null_space(4.0, 4.0, ref_th) == 0
    short = quintic(r, T=1.0)
    tau_c, th_c, _, _ = other.run(short)
    ref = refsim.ModifiedTip(r, MU, LAM, D, th0, TS, null_gains=(4.0, 4.0))
    ref.th_ref = ref_th
    out = [ref.step(*x) for x in zip(short.p, short.pd, short.pdd)]
    _close(tau_c, [o[0] for o in out], 1e-8, "tau_ff with set gains")
    _close(th_c, [o[1] for o in out], 1e-8, "theta_d with set gains")
    c = runtime(key).simulate((tr.p, tr.pd, tr.pdd), ff="rigid", theta0=th0, Ts=TS,
                              loop=False)
    i0 = np.argmax(hold)
    assert np.abs(c["theta_d"][hold] - c["theta_d"][i0]).max() < 1e-12


def test_inner_outer_refused_for_redundant_robots():
    key = "4pose"
    r = ROBOTS[key]
    th0 = kinematics.ik(r, quintic(r).p[0], guess=_starts(r)[0])
    m = Mtip(key, th0, damping(r, d=0.03, joint_damping=0.01))

    class IO(ctypes.Structure):                               # mg_io_params
        _fields_ = [("lambda_", ctypes.c_double), ("Ts", ctypes.c_double),
                    ("D", ctypes.POINTER(ctypes.c_double)), ("sigma_min", ctypes.c_double),
                    ("delta", ctypes.c_double)]
    p = IO(LAM, TS, _p(m.D), 0.05, 1e-6)
    s = (ctypes.c_double * 16384)()
    assert m.L.mg_io_init(s, m.model, ctypes.byref(p), _p(m.th0), _p(m.rw), m.ws.n_real,
                          m.iw, m.ws.n_int) == 1              # MG_E_ARG
    assert not any(s)                                         # the struct left untouched
    with pytest.raises(refsim.RuntimeFailure, match="MG_E_ARG"):
        refsim.InnerOuter(r, LAM, damping(r, d=0.03), th0, TS)
    with pytest.raises(ValueError, match="--ff inner-outer.*more joints"):
        run(r, "line", Settings(ff="inner-outer", kp=[1.0] * 4, kd=[1.0] * 4))


def test_theta0_setting_is_checked():
    r = ROBOTS["4pose"]
    with pytest.raises(ValueError, match="--theta0.*4 finite joint angles"):
        run(r, "line", Settings(ff="rigid", kp=[1.0] * 4, kd=[1.0] * 4, theta0=[0.1, 0.2]))


# ------------------------------------------------------------------ stability

@pytest.mark.parametrize("key", list(ROBOTS))
def test_atilde_is_what_the_runtime_integrates(key):
    """At rest, W of the numpy reference (2n states (q, v), the null-space term
    included) has the n_out zero eigenvalues of the output's own position and otherwise
    exactly the spectrum of stability's A~ on (v, q_e, xi). The null-space pair of a
    rigid-like arm is a double (defective) eigenvalue at -lambda/10, which roundoff moves
    by O(sqrt(eps rho)): the match is to 10 sqrt(eps) rho, rho the spectral radius."""
    r = ROBOTS[key]
    N, n, m = r.n_joints, r.n_q, r.n_out
    D = damping(r, d=0.03, joint_damping=0.01)
    th = _starts(r)[0]
    for mu in (0.5, 0.9):
        ev = stability.eigenvalues(r, th, mu, LAM, D)
        assert ev.size == n + (n - N) + (N - m)
        _, _, W = refsim.ModifiedTip(r, mu, LAM, D, th, TS).rhs(
            np.r_[th, np.zeros(n - N)], np.zeros(n), np.zeros(m))
        ew = np.linalg.eigvals(W)
        order = np.argsort(np.abs(ew))
        rho = np.abs(ew).max()
        assert np.abs(ew[order[:m]]).max() < 1e-9 * rho            # the output's position
        rest = ew[order[m:]]
        for z in ev:
            assert np.abs(rest - z).min() < 10 * math.sqrt(np.finfo(float).eps) * rho, z
        if m < N:   # m eigenvalues at -lambda, two per null-space direction near -lambda/10
            assert np.sum(np.abs(ev + LAM) < 1e-6 * LAM) >= m
        assert stability.is_stable(ev)
    scan = stability.mu_max(r, th, LAM, D, n_grid=41)
    assert scan.stable_at_zero and 0 < scan.mu_max <= 1


def test_maps_need_three_joints_and_work_for_redundant_robots():
    for key in ("2ang", "1ang"):
        r = ROBOTS[key]
        with pytest.raises(ValueError, match="at least 3 joints"):
            stability.stability_map(r, LAM, damping(r, d=0.03), [0.1], [0.1])
    r = ROBOTS["4pose"]
    res = stability.stability_map(r, LAM, damping(r, d=0.03, joint_damping=0.01),
                                  np.linspace(0.3, 1.5, 3), np.linspace(-1.0, 1.0, 3),
                                  n_grid=21, tol=1e-3)
    assert res.mu_max.shape == (3, 3) and np.all(res.mu_max > 0)


# ------------------------------------------------------------------ sanitizers

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include MODEL_HEADER
#include "mg_mtip.h"
#include "mg_rigid.h"
/* stdin: K, theta0[N], then K samples p, pd, pdd; runs the full and modal modified tip
   and the rigid inverse, prints their last outputs */
int main(void) {
    const mg_model *m = &MODEL;
    int N = m->n_joints, no = m->n_out, K, k, i, kind, st;
    static double th0[64], D[4096], dw[8256], tau[64], th[64], thd[64], pff[64];
    double *P;
    if (scanf("%d", &K) != 1 || K < 1) return 2;
    for (i = 0; i < N; ++i) if (scanf("%lf", &th0[i]) != 1) return 2;
    P = malloc(sizeof(double) * (size_t)(3 * no * K));
    if (!P) return 2;
    for (k = 0; k < 3 * no * K; ++k) if (scanf("%lf", &P[k]) != 1) return 2;
    if (mg_damping(m, 0.03, 0.0, 0.01, D, dw, sizeof dw / sizeof dw[0])) return 3;
    for (kind = 0; kind < 3; ++kind) {
        mg_mtip mt;
        mg_rigid rg;
        mg_worksize ws = kind == 2 ? mg_rigid_work_size(m) : mg_mtip_work_size(m);
        double *w = malloc(sizeof(double) * ws.n_real);
        mg_int *wi = malloc(sizeof(mg_int) * (ws.n_int ? ws.n_int : 1));
        if (!w || !wi) return 2;
        if (kind == 0) {
            mg_mtip_params p;
            p.mu = 0.75; p.lambda = 30; p.D = D; p.Ts = 1e-3;
            st = mg_mtip_init(&mt, m, &p, th0, w, ws.n_real, wi, ws.n_int);
        } else if (kind == 1) {
            mg_mtip_modal_params p;
            p.mu = 0.75; p.lambda = 30; p.Ts = 1e-3; p.damping = 0; p.zeta = 0.5; p.joint_damping = 0.01;
            p.theta_star = th0;
            st = mg_mtip_init_modal(&mt, m, &p, th0, w, ws.n_real, wi, ws.n_int);
        } else {
            st = mg_rigid_init(&rg, m, th0, w, ws.n_real, wi, ws.n_int);
        }
        if (st) return 10 + st;
        if (kind < 2 && mg_mtip_set_null_space(&mt, 9.0, 6.0, th0)) return 4;
        for (k = 0; k < K; ++k) {
            const double *s = P + 3 * no * k;
            st = kind == 2 ? mg_rigid_step(&rg, s, s + no, s + 2 * no, tau, th, thd, pff)
                           : mg_mtip_step(&mt, s, s + no, s + 2 * no, tau, th, thd, pff);
            if (st) return 20 + st;
        }
        for (i = 0; i < N; ++i) printf("%.17g %.17g %.17g\n", tau[i], th[i], thd[i]);
        free(w); free(wi);
    }
    free(P);
    return 0;
}
"""


def test_redundant_paths_clean_under_sanitizers(tmp_path, cc):
    """The redundant paths of mg_mtip.c (full, modal) and mg_rigid.c built strict under
    ASan + UBSan with the 2-joint angle arm's generated C; the last outputs equal the
    optimised library's (through mg_simulate) to roundoff."""
    from modelgen.emit import planar as emit_planar
    from modelgen.emit.folder import write
    from modelgen.native.build import STRICT
    from modelgen.resources import RUNTIME
    key = "2ang"
    r = ROBOTS[key]
    m = r.cname
    gen = tmp_path / "gen"
    write(emit_planar.render(r), gen, force=True)
    (tmp_path / "driver.c").write_text(DRIVER)
    srcs = [tmp_path / "driver.c", gen / f"{m}_casadi.c", gen / f"{m}_model.c"] + [
        RUNTIME / s for s in ("mg_linalg.c", "mg_svd.c", "mg_sdre.c", "mg_mtip.c",
                              "mg_rigid.c", "mg_equil.c")]
    exe = tmp_path / "drv"
    san = ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    b = subprocess.run([cc, *STRICT, *san, f'-DMODEL_HEADER="{m}_model.h"',
                        f"-DMODEL={m}_model", "-I", str(RUNTIME), "-I", str(gen), "-o",
                        str(exe), *map(str, srcs), "-lm"], capture_output=True, text=True)
    assert b.returncode == 0 and not b.stderr, b.stderr
    tr = quintic(r, T=0.5)
    th0 = kinematics.ik(r, tr.p[0], guess=_starts(r)[0])
    text = "\n".join([str(len(tr.t)), " ".join(repr(float(x)) for x in th0)] + [
        " ".join(repr(float(x)) for x in np.r_[a, b_, c]) for a, b_, c in
        zip(tr.p, tr.pd, tr.pdd)])
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True)
    assert out.returncode == 0 and not out.stderr, (out.returncode, out.stderr[-2000:])
    got = np.array([[float(v) for v in line.split()] for line in out.stdout.split("\n")
                    if line.strip()]).reshape(3, r.n_joints, 3)
    rt = runtime(key)
    params = {"mu": MU, "lambda": LAM, "damping": 0.03, "zeta": 0.0, "joint_damping": 0.01}
    full = rt.simulate((tr.p, tr.pd, tr.pdd), ff="modified-tip", theta0=th0, params=params,
                       Ts=TS, loop=False)
    modal = rt.simulate((tr.p, tr.pd, tr.pdd), ff="modified-tip-modal", theta0=th0,
                        params={**params, "damping": 0.0, "zeta": 0.5}, Ts=TS, loop=False,
                        theta_star=th0)
    rigid = rt.simulate((tr.p, tr.pd, tr.pdd), ff="rigid", theta0=th0, Ts=TS, loop=False)
    for g, c in zip(got, (full, modal, rigid)):
        want = np.column_stack([c["tau_ff"][-1], c["theta_d"][-1], c["thetad_d"][-1]])
        np.testing.assert_allclose(g, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
