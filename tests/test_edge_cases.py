"""Numerical edge cases of the C runtimes, sample by sample through ctypes on the shared
library of modelgen.runtime.Runtime: singular configurations (theta_2 = 0 of
thesis-3dof), unreachable targets, mu above mu_max, lambda so large that the iteration
matrix loses rank, absurd loop parameters. Each gives a documented status
(docs/status.md), no call returns NaN, an error leaves the outputs and the state as they
were, and the runtime recovers: after a bad input the next valid sample succeeds; after
a state-caused error (the inverse itself diverged) a new init does."""
import ctypes
import re
from pathlib import Path

import numpy as np
import pytest

from modelgen.native import runtime
from modelgen.description import spec
from modelgen.studies import stability
from modelgen.planar.bodies import damping
from modelgen.native.cabi import _EVAL, _Model
from modelgen.native.cabi import IOParams as _IOParams
from modelgen.native.cabi import LoopParams as _LoopParams
from modelgen.native.cabi import ModalParams as _ModalParams
from modelgen.native.cabi import MtipParams as _MtipParams
from modelgen.native.cabi import WorkSize as _WS
from modelgen.native.cabi import _P
from modelgen.native.cabi import status_names
from modelgen.native.runtime import Runtime, RuntimeError_

ROOT = Path(__file__).resolve().parent.parent
OK, ARG, NONFINITE, SINGULAR, UNREACHABLE, DIVERGED = 0, 1, 2, 3, 4, 5
TH0 = np.array([0.95164408133278822, -0.42018823148253032, -0.53145584985025796])
SENT = -7.25


def _ptr(a):
    return a.ctypes.data_as(_P)


@pytest.fixture(scope="module")
def rt():
    return Runtime(spec.load("thesis-3dof"))


def _call(rt, slot, *ins, n_out=64):
    f = getattr(rt.model, slot)
    ins = [np.ascontiguousarray(x, float) for x in ins]
    out, w, iw = np.zeros(n_out), np.zeros(max(rt.model.sz_w, 1)), (ctypes.c_longlong * 64)()
    arg = (_P * 4)(*[_ptr(x) for x in ins])
    res = (_P * 8)(_ptr(out))
    assert _EVAL(f.eval)(arg, res, iw, _ptr(w), 0) == 0
    return out


def _tip(rt, theta):
    return _call(rt, "rigid_fk", theta)[:rt.robot.n_out]


class Inst:
    """One runtime instance (rigid, full, modal, io or loop) with a Python-owned struct
    and exactly sized workspace; step() pre-fills the outputs with SENT."""

    def __init__(self, rt, kind, theta0, model=None, **kw):
        L, r = rt.lib, rt.robot
        self.L, self.kind, self.N, self.n, self.no = L, kind, r.n_joints, r.n_q, r.n_out
        self.model = model if model is not None else rt.model
        mref = ctypes.byref(self.model)
        size = {"rigid": L.mg_rigid_work_size, "loop": L.mg_loop_work_size}.get(
            kind, L.mg_mtip_work_size)
        size.restype, size.argtypes = _WS, [ctypes.c_void_p]
        ws = size(mref)
        self.s = (ctypes.c_double * 4096)()     # larger than any runtime struct
        self.rw = np.zeros(ws.n_real)
        self.iw = (ctypes.c_longlong * max(ws.n_int, 1))()
        self.keep = [np.ascontiguousarray(theta0, float)]
        args = (_ptr(self.keep[0]), _ptr(self.rw), ctypes.c_size_t(ws.n_real), self.iw,
                ctypes.c_size_t(ws.n_int))
        if kind == "rigid":
            self.init_status = L.mg_rigid_init(self.s, mref, *args)
            return
        if kind == "loop":
            Kp = np.ascontiguousarray(kw.get("Kp", [125.0, 75.0, 60.0]), float)
            Kd = np.ascontiguousarray(kw.get("Kd", [100.0, 50.0, 25.0]), float)
            p = _LoopParams(_ptr(Kp), _ptr(Kd), kw.get("Ts", 1e-3), kw.get("tau_max", 0.0),
                            kw.get("quantum", 0.0))
            self.keep += [Kp, Kd, p]
            self.init_status = L.mg_loop_init(self.s, mref, ctypes.byref(p), *args)
            return
        D = kw.get("D")
        D = rt.damping(0.03, 0.0, 0.01) if D is None else D
        D = np.ascontiguousarray(np.asarray(D, float).ravel(order="F"))
        ts = np.ascontiguousarray(kw.get("theta_star", theta0), float)
        mu, lambda_, Ts = kw.get("mu", 0.75), kw.get("lambda_", 30.0), kw.get("Ts", 1e-3)
        if kind == "full":
            p = _MtipParams(mu, lambda_, _ptr(D), Ts)
            init = L.mg_mtip_init
        elif kind == "modal":
            p = _ModalParams(mu, lambda_, Ts, 0.03, 0.0, 0.01, _ptr(ts))
            init = L.mg_mtip_init_modal
        else:
            p = _IOParams(lambda_, Ts, _ptr(D), 0.05, 1e-6)
            init = L.mg_io_init
        self.keep += [D, ts, p]
        self.init_status = init(self.s, mref, ctypes.byref(p), *args)

    def step(self, p, pd, pdd):
        ins = [np.ascontiguousarray(x, float) for x in (p, pd, pdd)]
        out = [np.full(k, SENT) for k in (self.N, self.N, self.N, self.no)]
        fn = self.L.mg_rigid_step if self.kind == "rigid" else self.L.mg_mtip_step
        x0 = None if self.kind == "rigid" else self.state()
        st = fn(self.s, *[_ptr(x) for x in ins], *[_ptr(o) for o in out])
        _check(st, out)
        if st and x0 is not None:
            assert (self.state() == x0).all(), f"status {st} but the state changed"
        return st, out

    def loop_step(self, tau_ff, th, thd):
        ins = [np.ascontiguousarray(x, float) for x in (tau_ff, th, thd)]
        out = [np.full(self.N, SENT), np.full(self.no, SENT), np.full(self.n, SENT)]
        st = self.L.mg_loop_step(self.s, *[_ptr(x) for x in ins], *[_ptr(o) for o in out])
        _check(st, out)
        return st, out

    def state(self):
        q, v = np.zeros(self.n), np.zeros(self.n)
        self.L.mg_mtip_state(self.s, _ptr(q), _ptr(v))
        return np.concatenate([q, v])


def _check(st, out):
    """the contract of every call"""
    assert 0 <= st <= 7, st
    if st == OK:
        assert all(np.isfinite(o).all() for o in out), out
    else:
        assert all((o == SENT).all() for o in out), f"status {st} but outputs written"


# ------------------------------------------------------------------ singular configurations

def test_rigid_inverse_at_theta2_zero_is_singular_and_recovers(rt):
    g = Inst(rt, "rigid", TH0)
    assert g.init_status == OK
    good = _tip(rt, TH0)
    for th2 in (0.0, 1e-12, -1e-12, 1e-9, -1e-9):     # stretched out: J_r singular
        st, _ = g.step(_tip(rt, [0.3, th2, 0.2]), [0.0, 0.1, 0.0], [0.0, 0.0, 0.0])
        assert st == SINGULAR, (th2, st)
        st, out = g.step(good, [0, 0, 0], [0, 0, 0])          # the next valid sample
        assert st == OK and np.allclose(out[1], TH0, atol=1e-9)
    # near it the inverse is exact but large: finite, growing like 1/theta_2
    taus = []
    for th2 in (-1e-1, -1e-3, -1e-6):
        st, out = g.step(_tip(rt, [0.3, th2, 0.2]), [0.0, 0.1, 0.0], [0.0, 0.0, 0.0])
        assert st == OK and out[1][1] == pytest.approx(th2, rel=1e-6, abs=1e-9)
        taus.append(np.abs(out[0]).max())
    assert taus[0] < taus[1] < taus[2]


@pytest.mark.parametrize("kind", ["full", "modal", "io"])
def test_modified_tip_near_theta2_zero(rt, kind):
    """d_mu is singular at theta_2 = 0 for the modified tip (full, modal); the inner-outer
    inverse clamps d's singular values and goes on. A theta_0 a little off works."""
    g = Inst(rt, kind, [0.3, 0.0, 0.2])
    assert g.init_status == OK
    st, _ = g.step([0, 0, 0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.0])
    assert st == (OK if kind == "io" else SINGULAR)
    g = Inst(rt, kind, [0.3, -1e-3, 0.2])
    for _ in range(20):
        assert g.step([0, 0, 0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.0])[0] == OK


@pytest.mark.parametrize("kind", ["full", "modal", "io"])
def test_tip_driven_out_of_the_workspace(rt, kind):
    """A tip trajectory that leaves the workspace (0.2 m/s outward for 3 s) takes the
    inverse through the stretched-out singularity: an error status (or, for the clamped
    inner-outer inverse, finite outputs), never NaN."""
    th0 = np.array([0.0, -0.3, 0.3])
    g = Inst(rt, kind, th0)
    seen = set()
    for _ in range(3000):
        st, _ = g.step(_tip(rt, th0), [0.2, 0.0, 0.0], [0.0, 0.0, 0.0])
        seen.add(st)
        if st:
            assert np.isfinite(g.state()).all()      # the last good state, kept
            break
    assert seen <= {OK, SINGULAR, DIVERGED}
    if kind != "io":
        assert seen & {SINGULAR, DIVERGED}
    # a new init recovers
    g = Inst(rt, kind, TH0)
    assert g.step(_tip(rt, TH0), [0, 0, 0], [0, 0, 0])[0] == OK


# ------------------------------------------------------------------ unreachable targets

def test_unreachable_target_rigid_closed_form_and_newton(rt):
    noik = _Model()
    ctypes.memmove(ctypes.byref(noik), ctypes.byref(rt.model), ctypes.sizeof(_Model))
    noik.rigid_ik.eval = None                            # damped Newton instead
    for model in (None, noik):
        g = Inst(rt, "rigid", TH0, model=model)
        assert g.init_status == OK
        good = _tip(rt, TH0)
        # beyond the reach, inside the inner hole (wrist 0.3 mm from the base, |L1 - L2|
        # = 1 mm), absurdly far
        for far in ([5.0, 0.0, 0.0], [0.1753, 0.0, 0.0], [1e6, -1e6, 3.0]):
            st, _ = g.step(far, [0, 0, 0], [0, 0, 0])
            assert st == UNREACHABLE, (far, st)
            st, out = g.step(good, [0, 0, 0], [0, 0, 0])      # recovers, same elbow
            assert st == OK and np.allclose(out[1], TH0, atol=1e-9)


def test_unreachable_sample_stops_simulate_with_its_index(rt):
    K = 12
    p = np.tile(_tip(rt, TH0), (K, 1))
    p[5] = [5.0, 0.0, 0.0]
    z = np.zeros_like(p)
    with pytest.raises(RuntimeError_) as e:
        rt.simulate((p, z, z), ff="rigid", theta0=TH0, loop=False)
    assert (e.value.status, e.value.done) == (UNREACHABLE, 5)
    p[5] = p[4]
    assert np.isfinite(rt.simulate((p, z, z), ff="rigid", theta0=TH0, loop=False)["tau_ff"]).all()


# ------------------------------------------------------------------ mu above mu_max

def _hold(g, rt, K=1500):
    """a short tip pulse, then hold still; (statuses, max |tau| while ok)"""
    seen, tmax = [], 0.0
    for k in range(K):
        st, out = g.step(_tip(rt, TH0), [0.0, -0.05, 0.0] if k < 20 else [0, 0, 0], [0, 0, 0])
        seen.append(st)
        if st == OK:
            tmax = max(tmax, float(np.abs(out[0]).max()))
        else:
            break
    return seen, tmax


@pytest.mark.parametrize("kind", ["full", "modal"])
def test_mu_above_mu_max_grows_but_never_nan(rt, kind):
    D = damping(rt.robot, d=0.03, joint_damping=0.01)
    mm = stability.mu_max(rt.robot, TH0, 30.0, D).mu_max
    assert 0.9 < mm < 1.0
    stable, t_ok = _hold(Inst(rt, kind, TH0, mu=0.75 * mm, D=D), rt)
    assert set(stable) == {OK} and t_ok < 10
    for mu in (0.5 * (mm + 1.0), 1.0):               # just above mu_max, and the true tip
        seen, tmax = _hold(Inst(rt, kind, TH0, mu=mu, D=D), rt)
        assert set(seen) <= {OK, SINGULAR, DIVERGED}
        if mu == 1.0:   # the unstable zero dynamics show: huge torques or an error
            assert tmax > 100 * t_ok or seen[-1] in (SINGULAR, DIVERGED)
    g = Inst(rt, kind, TH0, mu=0.75, D=D)              # a valid mu recovers
    assert set(_hold(g, rt, 50)[0]) == {OK}


# ------------------------------------------------------------------ lambda too large

@pytest.mark.parametrize("kind", ["full", "modal", "io"])
@pytest.mark.parametrize("lambda_", [1e9, 1e300])
def test_huge_lambda_ends_singular_never_nan(rt, kind, lambda_):
    """lambda Ts >= 1e6: the iteration matrix (modified tip) or the closed-loop matrix
    (inner-outer) loses rank numerically; MG_E_SINGULAR within a few samples."""
    g = Inst(rt, kind, TH0, lambda_=lambda_)
    assert g.init_status == OK
    seen = []
    for k in range(300):
        st, _ = g.step(_tip(rt, TH0), [0.0, -0.1 * min(1.0, k / 100), 0.0],
                       [0.0, -1.0 if k < 100 else 0.0, 0.0])
        seen.append(st)
        if st:
            break
    assert seen[-1] == SINGULAR and set(seen) <= {OK, SINGULAR}
    g = Inst(rt, kind, TH0, lambda_=30.0)
    assert g.step(_tip(rt, TH0), [0, 0, 0], [0, 0, 0])[0] == OK


# ------------------------------------------------------------------ the PD loop plant

def test_loop_absurd_parameters_and_recovery(rt):
    assert Inst(rt, "loop", TH0, Ts=1e5).init_status == ARG         # > 1e6 sub-steps
    g = Inst(rt, "loop", TH0, Kp=[1e12] * 3, Kd=[1e12] * 3)
    seen = [g.loop_step([0, 0, 0], TH0 + 0.1, [0, 0, 0])[0] for _ in range(5)]
    assert seen[-1] in (SINGULAR, DIVERGED) and set(seen) <= {OK, SINGULAR, DIVERGED}
    g = Inst(rt, "loop", TH0, tau_max=5.0)
    assert g.loop_step([0, 0, 0], TH0, [0, 0, 0])[0] == OK
    assert g.loop_step([np.nan, 0, 0], TH0, [0, 0, 0])[0] == NONFINITE
    assert g.loop_step([1e300, -1e300, 0], TH0, [0, 0, 0])[0] == OK       # saturated
    st, (tau, _, _) = g.loop_step([0, 0, 0], TH0, [0, 0, 0])
    assert st == OK and np.abs(tau).max() <= 5.0


# ------------------------------------------------------------------ the status table

def test_status_doc_covers_every_code():
    doc = (ROOT / "docs" / "status.md").read_text()
    header = (ROOT / "runtime_c" / "mg_status.h").read_text()
    codes = dict((int(v), k) for k, v in re.findall(r"(MG_\w+) = (\d+)", header))
    names = status_names(Runtime(spec.load("single-link")).lib)
    assert set(codes) == set(names) == set(range(10))
    for code, name in codes.items():
        assert re.search(rf"^\| {code} \| `{name}` \|", doc, re.M), name
