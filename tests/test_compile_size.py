"""Generated C stays in pieces of bounded size (timings are in
benchmarks/compile_size.py, not here).

M, C and h are generated from their composite form (chain._composite); the references
here are CasADi evaluations of the theory's Gram sums (chain.derive's M, C, h), which
share only the segments' Gram matrices with it. A 4-body, 8-mode arm (n_q = 36) has its
mass matrix, Coriolis matrix and bundle emitted as several C functions of at most SPLIT
instructions, run by wrappers with the slots' names, CasADi's calling convention and
interface; compiled at -O0."""
import ctypes
import re

import casadi as ca
import numpy as np
import pytest

from modelgen.checks import harness
from modelgen.description import spec
from modelgen.emit import folder
from modelgen.emit import planar as codegen
from modelgen.native.build import build_shared
from modelgen.native.cabi import CModel
from modelgen.planar.chain import derive
from modelgen.planar.functions import PART, SPLIT, SplitFunction, functions

TOL = 1e-12
SPLIT_SLOTS = ("mass", "coriolis", "bundle")


def body(modes=2, arm=True, tip=True, basis="polynomial", hub_length=0.05, mass=1.0):
    b = {"armature": 0.01, "hub": {"length": hub_length, "mass": mass, "inertia": 0.01,
                                   "com": 0.01}}
    if arm:
        b["arm"] = {"length": 0.3, "mass": 0.2 * mass, "EI": 30.0, "modes": modes,
                    "basis": basis}
    if tip:
        b["tip"] = {"length": 0.05, "mass": 0.5 * mass, "inertia": 0.002, "com": 0.02}
    return b


def robot(name, bodies, payload=True, output="pose"):
    data = {"name": name, "body": bodies, "end_effector": {"output": output}}
    if payload:
        data["payload"] = {"mass": 0.3, "inertia": 0.001, "com": 0.03}
    return spec.parse(data, f"{name}.toml")


def large():
    return robot("big4x8", [body(8, mass=m) for m in (2.0, 1.0, 1.0, 0.5)])


def rel(got, ref, scale=None):
    ref = np.asarray(ref, float)
    got = np.asarray(got, float).reshape(ref.shape)
    s = np.abs(ref).max() if scale is None else scale
    return np.abs(got - ref).max() / s


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    r = large()
    d = tmp_path_factory.mktemp("split") / r.cname
    files = codegen.render(r)
    folder.write(files, d)
    lib = build_shared(d, r, d / f"lib{r.cname}.so", extra=("-O0",))
    return r, d, files, lib, CModel(lib, r)


# ---------------------------------------------------------- composite = Gram, no C

VARIANTS = {
    "rigid-middle": lambda: robot("rigid-middle", [body(), body(arm=False), body(3)]),
    "no-tips-no-payload": lambda: robot("bare", [body(tip=False), body(tip=False)],
                                        payload=False, output="position"),
    "eigen": lambda: robot("eigen", [body(3, basis="eigen"), body(basis="eigen")]),
    "hubless": lambda: robot("hubless", [body(hub_length=0.0), body(hub_length=0.0)]),
    "one-body": lambda: robot("one", [body(4)], output="angle"),
}


@pytest.mark.parametrize("name", ["thesis-3dof", "single-link", "clamped-beam",
                                  *VARIANTS])
def test_composite_form_is_the_gram_form(name):
    """Both forms of M, C, h at the harness's samples, and of the equivalent rigid
    robot; relative to the largest entry, as in `modelgen check`."""
    r = VARIANTS[name]() if name in VARIANTS else spec.load(name)
    for rr in (r, r.as_rigid()):
        dv = derive(rr)
        c = dv.composite
        f = ca.Function("f", [dv.q, dv.qd], [dv.M, dv.C, dv.h, c.M, c.C, c.h])
        for q, qd in harness.samples(rr, 4):
            M, C, h, Mc, Cc, hc = (np.array(x) for x in f(q, qd))
            assert rel(Mc, M) <= TOL and np.array_equal(Mc, Mc.T)
            if np.abs(C).max() > 0:          # a one-joint rigid arm has C = h = 0
                assert rel(Cc, C) <= TOL and rel(hc, h) <= TOL
            else:
                assert np.abs(Cc).max() == 0 and np.abs(hc).max() == 0


def test_composite_cut_reproduces_the_one_piece_form():
    """The two-stage form (stage values z, entries of z) is the same expression."""
    dv = derive(large())
    for which, full in (("M", dv.composite.M), ("C", dv.composite.C)):
        cut = dv.composite.cut[which]
        f = ca.Function("f", [dv.q, dv.qd], [ca.substitute(cut.X, cut.z, cut.defs), full])
        q, qd = next(harness.samples(large(), 1))
        X, F = (np.array(x) for x in f(q, qd))
        if which == "M":      # its upper triangle; the wrapper mirrors it
            assert np.all(np.tril(X, -1) == 0)
            X = np.triu(X) + np.triu(X, 1).T
        assert np.array_equal(X, F)


# ---------------------------------------------------------- the split C of a large model

def test_large_slots_are_split_into_bounded_c_functions(built):
    r, d, files, _, _ = built
    fns = {g.slot: g for g in functions(r)}
    for s in SPLIT_SLOTS:
        g = fns[s]
        assert isinstance(g, SplitFunction) and g.fn.n_instructions() > SPLIT, s
        assert all(c.fn.n_instructions() <= SPLIT for c in g.calls), s
        assert len(g.calls) >= 3, s
    assert not isinstance(fns["bias"], SplitFunction)
    # the C itself: no function body longer than SPLIT statements; the wrappers carry
    # the slot names and sit in <m>_model.c, declared in <m>_model.h
    src = files[f"{r.cname}_casadi.c"].decode()
    bodies = re.findall(r"^static int casadi_f\d+\([^)]*\) \{\n(.*?)^\}", src, re.M | re.S)
    assert len(bodies) == len(codegen._emitted(functions(r)))
    sizes = [sum(1 for ln in b.splitlines() if "=" in ln and "casadi_real a" not in ln)
             for b in bodies]
    assert max(sizes) <= SPLIT, max(sizes)
    model_c = files[f"{r.cname}_model.c"].decode()
    model_h = files[f"{r.cname}_model.h"].decode()
    for s in SPLIT_SLOTS:
        name = f"{r.cname}_{s}"
        assert re.search(rf"^int {name}\(const casadi_real\*\* arg", model_c, re.M)
        assert f"int {name}(" in model_h and not re.search(rf"\b{name}\(", src)


def test_split_functions_agree_with_the_gram_form(built):
    r, _, _, _, cm = built
    dv = derive(r)
    ref = ca.Function("ref", [dv.q, dv.qd], [dv.M, dv.C, dv.h, dv.p, dv.J, dv.Jdqd])
    for q, qd in harness.samples(r, 3):
        M, C, h, p, J, Jd = (np.array(x) for x in ref(q, qd))
        jd_scale = np.abs(J).max() * np.dot(qd, qd)   # what cancels in Jdot qd
        Mb, hb, pb, Jb, Jdb = cm.call("bundle", q, qd)
        for got, want, scale in ((Mb, M, None), (hb, h, None), (pb, p, None),
                                 (Jb, J, None), (Jdb, Jd, jd_scale),
                                 (cm.call("mass", q), M, None),
                                 (cm.call("coriolis", q, qd), C, None),
                                 (cm.call("bias", q, qd), h, None)):
            assert rel(got, want, scale) <= TOL
        assert np.array_equal(Mb, Mb.T)


def _bundle(lib, r, q, qd, want):
    """<m>_bundle called directly, only the results in `want` given (others NULL)."""
    n, no = r.n_q, r.n_out
    f = getattr(lib, f"{r.cname}_bundle")
    P = ctypes.POINTER(ctypes.c_double)
    f.argtypes = [ctypes.POINTER(P), ctypes.POINTER(P), ctypes.POINTER(ctypes.c_longlong),
                  P, ctypes.c_int]
    sizes = (n * n, n, no, no * n, no)
    outs = [np.full(k, 7.0) for k in sizes]
    ins = [np.ascontiguousarray(x, float) if x is not None else None for x in (q, qd)]
    arg = (P * 2)(*[x.ctypes.data_as(P) if x is not None else None for x in ins])
    res = (P * 5)(*[o.ctypes.data_as(P) if k in want else None for k, o in enumerate(outs)])
    sz = ctypes.c_longlong()
    getattr(lib, f"{r.cname}_bundle_work")(None, None, None, ctypes.byref(sz))
    w = (ctypes.c_double * sz.value)()
    assert f(arg, res, (ctypes.c_longlong * 1)(), w, 0) == 0
    return outs


def test_wrapper_skips_null_results_and_reads_null_inputs_as_zero(built):
    r, _, _, lib, cm = built
    lib = ctypes.CDLL(str(lib))
    q, qd = next(harness.samples(r, 1, seed=3))
    full = cm.call("bundle", q, qd)
    only_m = _bundle(lib, r, q, qd, {0})
    assert np.array_equal(only_m[0], full[0].ravel(order="F"))
    assert all(np.all(o == 7.0) for o in only_m[1:])        # untouched
    no_m = _bundle(lib, r, q, qd, {1, 2, 3, 4})
    assert np.all(no_m[0] == 7.0)
    for got, want in zip(no_m[1:], full[1:]):
        assert np.array_equal(got, np.asarray(want).ravel(order="F"))
    zero_rate = _bundle(lib, r, q, None, {0, 1, 2, 3, 4})
    at_rest = cm.call("bundle", q, np.zeros(r.n_q))
    for got, want in zip(zero_rate, at_rest):
        assert np.array_equal(got, np.asarray(want).ravel(order="F"))


def test_wrappers_keep_casadis_interface(built):
    """casadi.external loads the split slots from the library like one-piece ones: names,
    sparsity, work sizes (equal to the descriptor's) and values."""
    r, _, _, lib, cm = built
    q, qd = next(harness.samples(r, 1, seed=5))
    for s in SPLIT_SLOTS:
        e = ca.external(f"{r.cname}_{s}", str(lib))
        meta = cm._fns[s][1]
        assert (e.n_in(), e.n_out(), e.sz_w(), e.sz_iw()) == (meta.n_in, meta.n_out,
                                                             meta.sz_w, meta.sz_iw)
        ins = [q, qd][:e.n_in()]
        got = e(*ins)
        got = got if isinstance(got, (list, tuple)) else [got]
        want = cm.call(s, *ins)
        want = want if isinstance(want, tuple) else [want]
        for a, b in zip(got, want):
            assert np.array_equal(np.array(a).reshape(np.shape(b)), b)


def test_small_models_stay_in_one_piece():
    """thesis-3dof's kinematic and mass-matrix slots are far below SPLIT: one C function
    each, as before. Its fd_derivs (about 6300 instructions) is the one slot above SPLIT,
    and is split like any large slot."""
    fns = [g for g in functions(spec.load("thesis-3dof")) if g.slot != "fd_derivs"]
    assert not any(isinstance(g, SplitFunction) for g in fns)
    assert max(g.fn.n_instructions() for g in fns) < PART
