"""fd_derivs above FD_DERIVS_MAX_NQ coordinates (planar/functions.py `_fd_derivs_large`):
the factor, dID/dq of the Lagrangian form, 2 C + D for dID/dqd and one solve function
called per column, as a sequence of calls on a work array.

Checked on small models (the form forced by FD_DERIVS_MAX_NQ = 0 on an uncached call of
`functions`), where M is well conditioned: the calls run here one by one exactly as the
generated wrapper runs them (inputs from arg / w, outputs to w / res) and must agree with
the one-piece straight-line fd_derivs of the same model (Jacobians of the assembled
M a + h + K q + D qd by CasADi AD, one LDL^T solve for all columns) to rounding, and
with central differences of fd. Models: thesis-3dof with 2 modes per arm (n = 7), the
gravity beam (g(q) in dID/dq) and the foreshortening beam (Gram-form C: dID/dqd by AD of
the Lagrangian form). The emitted C of the form is checked by `modelgen check` on a
model above the limit (docs/forward_dynamics.md). About 20 s."""
import copy

import numpy as np
import pytest

from modelgen.description import spec
from modelgen.planar import functions as pf

from test_gravity import beam


def _models():
    return {"thesis-3dof K=2": spec.load("thesis-3dof").with_modes(2),
            "gravity beam": beam(modes=3),
            "foreshortening beam": beam(modes=2, stiffening="foreshortening")}


def _large(robot, monkeypatch):
    monkeypatch.setattr(pf, "FD_DERIVS_MAX_NQ", 0)
    g = {g.slot: g for g in pf.functions.__wrapped__(robot)}["fd_derivs"]
    assert isinstance(g, pf.SplitFunction) and len(g.calls) > 2 * robot.n_q
    return g


def run_calls(g, args):
    """The wrapper of templates/model.c.j2 in numpy: each call in order, every result
    wanted."""
    w = np.full(g.nz, np.nan)
    res = [np.full(g.fn.nnz_out(k), np.nan) for k in range(g.fn.n_out())]
    for c in g.calls:
        ins = []
        for i, kind in enumerate(c.ins):
            size = c.fn.nnz_in(i)
            ins.append(np.asarray(args[kind[1]], float) if kind[0] == "arg"
                       else w[kind[1]:kind[1] + size].copy())
        outs = c.fn(*ins)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        for o, kind in zip(outs, c.outs):
            v = np.asarray(o, float).ravel(order="F")
            if kind[0] == "w":
                w[kind[1]:kind[1] + v.size] = v
            else:
                res[kind[1]][kind[2]:kind[2] + v.size] = v
    return [r.reshape(g.fn.size_out(k), order="F") for k, r in enumerate(res)]


@pytest.mark.parametrize("name", list(_models()))
def test_large_form_matches_the_straight_line_form_and_differences(name, monkeypatch):
    robot = _models()[name]
    n, N = robot.n_q, robot.n_joints
    fns = {g.slot: g for g in pf.functions(robot)}
    ref, fd = fns["fd_derivs"].fn, fns["fd"].fn
    g = _large(robot, monkeypatch)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = np.concatenate([rng.uniform(-2, 2, N), rng.uniform(-0.02, 0.02, n - N)])
        qd = rng.uniform(-1, 1, n)
        tau = rng.uniform(-5, 5, N)
        want = [np.array(v) for v in ref(q, qd, tau)]
        got = run_calls(g, [q, qd, tau])
        one = [np.array(v) for v in g.fn(q, qd, tau)]
        # qdd: the same operations as fd, so the same bits
        assert np.array_equal(got[0].ravel(), np.array(fd(q, qd, tau)).ravel())
        for k in range(4):
            s = np.abs(want[k]).max() + 1e-300
            # a different but equal formula (Lagrange vs composite): rounding of the
            # right sides (their terms reach |dM/dq| |qdd|, here within ~1e3 of the
            # result) times M^-1 (kappa < 1e4 at these samples): 1e-9 relative
            assert np.abs(got[k] - want[k]).max() <= 1e-9 * s, (name, k)
            assert np.abs(one[k] - got[k]).max() <= 1e-12 * s, (name, k)
        # central differences of fd: qdd is quadratic in qd, so its difference is exact
        # but for rounding at any step (h = 0.1); in q Richardson-extrapolated (error
        # O(h^4); the stiff modes make one difference's h^2 term too large). Rounding:
        # about u max|qdd| / h per entry (|qdd| reaches 1e8 here), and 1e-6 for the rest
        def diff(k, x, h):
            D = np.zeros((n, n))
            for j in range(n):
                e = np.zeros(n)
                e[j] = h
                ap = fd(x + e, qd, tau) if k == 1 else fd(q, x + e, tau)
                am = fd(x - e, qd, tau) if k == 1 else fd(q, x - e, tau)
                D[:, j] = (np.array(ap) - np.array(am)).ravel() / (2 * h)
            return D

        amax = np.abs(got[0]).max()
        for k, x, h in ((1, q, 1e-4), (2, qd, 0.1)):
            D = diff(k, x, h) if k == 2 else (4 * diff(k, x, h / 2) - diff(k, x, h)) / 3
            s = np.abs(got[k]).max()
            tol = 1e-6 * s + 10 * 2.2e-16 * amax / (h / 2)
            assert np.abs(D - got[k]).max() <= tol, (name, k, np.abs(D - got[k]).max(), tol)


def test_a_model_above_the_limit_gets_fd_derivs():
    """No longer refused above FD_DERIVS_MAX_NQ: thesis-3dof with 11 modes per arm
    (n_q = 25) has the calls form, and its code holds one solve function for the
    2 n + N solves (the emitted functions are far fewer than the calls)."""
    robot = spec.load("thesis-3dof").with_modes(11)
    assert robot.n_q > pf.FD_DERIVS_MAX_NQ
    g = {g.slot: g for g in pf.functions(robot)}["fd_derivs"]
    assert isinstance(g, pf.SplitFunction)
    names = [c.fn.name() for c in g.calls]
    assert names.count("thesis_3dof_fd_derivs_solve") == 2 * robot.n_q
    assert len(set(names)) < len(names) - 2 * robot.n_q + 2
