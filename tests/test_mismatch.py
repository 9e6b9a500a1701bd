"""Plant/model mismatch: the PD loop's plant from a perturbed
description (studies/mismatch.py, mg_simulate_plant in runtime_c/mg_sim.c), the
feedforward from the nominal one.

Checked: what `perturb` changes (against the description's numbers), that no
perturbation is the nominal run bit for bit (also through the two-library path), that the
mismatched run's feedforward is the nominal one's and its loop is the perturbed plant's
own mg_loop driven by that feedforward (bit for bit), and the whole mismatched run against
the independent numpy references (refsim.ModifiedTip on the nominal robot inside
refsim.PDLoop on the perturbed one) sample by sample, also with another number of modes.
"""
import ctypes
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.native import feedforward as ffreg
from modelgen.native.cabi import LoopParams, WorkSize, _Model, ptr
from modelgen.native.runtime import Runtime
from modelgen.planar import kinematics
from modelgen.studies import manoeuvres, mismatch
from modelgen.studies.simulate import Settings, run

K = 600                      # samples of the single-link slew (0.6 s) for the C runs
K_REF = 250                  # ... and for the numpy references (slower)
KP, KD = [15.0], [25.0]      # thesis gains of single-link


@pytest.fixture(scope="module")
def sl():
    r = spec.load("single-link")
    tr = manoeuvres.get("single-link-slew", r)
    th0 = kinematics.ik(r, tr.p[0], branch=1.0)
    return r, tr, th0, Runtime(r)


def _sim(rt, tr, th0, k=K, plant=None, ff="modified-tip"):
    values = ffreg.resolve(ff, {})
    return rt.simulate((tr.p[:k], tr.pd[:k], tr.pdd[:k]), ff=ffreg.METHODS[ff].c_name("full"),
                       theta0=th0, params=values, Kp=np.array(KP), Kd=np.array(KD),
                       plant=plant), values


# ------------------------------------------------------------------ perturb itself

def test_perturb_changes_what_it_says():
    r = spec.load("thesis-3dof")
    assert mismatch.perturb(r) is r
    assert mismatch.perturb(r, plant_payload=None, plant_ei_scale=1.0, plant_armature_scale=1.0) is r
    p = mismatch.perturb(r, plant_payload=3.0, plant_ei_scale=0.8, plant_armature_scale=1.5)
    assert p.payload.mass == 3.0 and p.payload.com == r.payload.com
    assert p.payload.inertia == pytest.approx(r.payload.inertia * 3.0 / 2.385, rel=1e-15)
    for b0, b1 in zip(r.bodies, p.bodies):
        assert b1.armature == b0.armature * 1.5
        assert b1.hub == b0.hub and b1.tip == b0.tip
        if b0.arm:
            assert b1.arm.EI == b0.arm.EI * 0.8 and b1.arm.mass == b0.arm.mass
    assert (p.ee_x, p.output, p.damping, p.name) == (r.ee_x, r.output, r.damping, r.name)
    # no [payload]: the last body's tip is the payload
    s = spec.load("single-link")
    assert mismatch.payload_part(s) == "tip"
    q = mismatch.perturb(s, plant_payload=2.0)
    assert q.bodies[-1].tip.mass == 2.0
    assert q.bodies[-1].tip.inertia == pytest.approx(s.bodies[-1].tip.inertia * 2.0 / 1.637)
    # the stiffness follows EI: K_ee of the perturbed model is 0.8 K_ee (the mass integrals
    # do not change), computed independently by the model's own stiffness
    from modelgen.planar.bodies import stiffness
    np.testing.assert_allclose(stiffness(mismatch.perturb(s, plant_ei_scale=0.8)),
                               0.8 * stiffness(s), rtol=1e-14, atol=0)


@pytest.mark.parametrize("kw,msg", [
    (dict(plant_payload=0.0), "--plant-payload 0.0: must lie in"),
    (dict(plant_payload=float("nan")), "--plant-payload nan"),
    (dict(plant_payload="x"), "--plant-payload: must be a number"),
    (dict(plant_ei_scale=0.0), "--plant-ei-scale 0.0: must lie in"),
    (dict(plant_ei_scale=1e4), "--plant-ei-scale"),
    (dict(plant_armature_scale=-1.0), "--plant-armature-scale -1.0"),
])
def test_perturb_refuses_out_of_range(kw, msg):
    with pytest.raises(mismatch.MismatchError, match=msg.replace("(", r"\(")):
        mismatch.perturb(spec.load("thesis-3dof"), **kw)


def test_perturb_refuses_what_does_not_apply(tmp_path):
    s = spec.load("single-link")
    with pytest.raises(mismatch.MismatchError, match="no armature on any joint"):
        mismatch.perturb(s, plant_armature_scale=2.0)
    with pytest.raises(mismatch.MismatchError, match="no flexible arm"):
        mismatch.perturb(s.as_rigid(), plant_ei_scale=0.5)
    bare = replace(s, bodies=(replace(s.bodies[0], tip=None),))
    with pytest.raises(mismatch.MismatchError, match="has no payload"):
        mismatch.perturb(bare, plant_payload=1.0)
    with pytest.raises(mismatch.MismatchError, match="the plant has 3 joints"):
        mismatch.perturb(s, description="thesis-3dof")


# ------------------------------------------------------------------ C: bit for bit

def test_no_perturbation_is_the_nominal_run_bit_for_bit(sl):
    r, tr, th0, rt = sl
    nom, _ = _sim(rt, tr, th0)
    # the same description as a separate plant library (built as single-link-plant)
    two, _ = _sim(rt, tr, th0, plant=r)
    for k in nom:
        assert np.array_equal(nom[k], two[k]), k
    # and through simulate.run: an empty / identity perturbation is the nominal run
    a = run(r, "single-link-slew", Settings(), rt)
    b = run(r, "single-link-slew", Settings(plant={"plant_ei_scale": 1.0}), rt)
    assert "plant" not in b.extra
    for k in a.out:
        assert np.array_equal(a.out[k], b.out[k]), k


_P = ctypes.POINTER(ctypes.c_double)


def _loop_alone(rt_plant, th0, tau_ff, th_d, thd_d, Ts=1e-3):
    """The perturbed robot's own mg_loop (its library, as the nominal model there) driven
    by given feedforward samples: tau, p_tip, q per tick."""
    L, r = rt_plant.lib, rt_plant.robot
    m = _Model.in_dll(L, f"{r.cname}_model")
    L.mg_loop_work_size.restype = WorkSize
    L.mg_loop_work_size.argtypes = [ctypes.c_void_p]
    L.mg_loop_init.argtypes = [ctypes.c_void_p] * 4 + [_P, ctypes.c_size_t, ctypes.c_void_p,
                                                       ctypes.c_size_t]
    L.mg_loop_step.argtypes = [ctypes.c_void_p] + [_P] * 6
    ws = L.mg_loop_work_size(ctypes.byref(m))
    state = (ctypes.c_double * 1024)()
    rw = np.zeros(ws.n_real)
    iw = (ctypes.c_longlong * max(ws.n_int, 1))()
    kp, kd, t0 = np.array(KP), np.array(KD), np.ascontiguousarray(th0, float)
    lp = LoopParams(ptr(kp), ptr(kd), Ts, 0.0, 0.0)
    assert L.mg_loop_init(state, ctypes.byref(m), ctypes.byref(lp), ptr(t0), ptr(rw), ws.n_real,
                          iw, ws.n_int) == 0
    N, no, n = r.n_joints, r.n_out, r.n_q
    out = {"tau": np.zeros((len(tau_ff), N)), "p_tip": np.zeros((len(tau_ff), no)),
           "q": np.zeros((len(tau_ff), n))}
    for k in range(len(tau_ff)):
        ins = [np.ascontiguousarray(x[k]) for x in (tau_ff, th_d, thd_d)]
        row = [np.zeros(N), np.zeros(no), np.zeros(n)]
        assert L.mg_loop_step(state, *map(ptr, ins), *map(ptr, row)) == 0
        for key, v in zip(("tau", "p_tip", "q"), row):
            out[key][k] = v
    return out


@pytest.mark.parametrize("plant_kw", [dict(plant_payload=2.2, plant_ei_scale=0.85),
                                      dict(description="modes3")])
def test_mismatch_is_nominal_feedforward_and_perturbed_loop(sl, plant_kw):
    r, tr, th0, rt = sl
    if plant_kw.get("description") == "modes3":
        plant_kw = dict(description=r.with_modes(3), plant_payload=1.8)
    P = mismatch.perturb(r, **plant_kw)
    assert P != r
    mm, _ = _sim(rt, tr, th0, plant=P)
    nom, _ = _sim(rt, tr, th0)
    for k in ("tau_ff", "theta_d", "thetad_d", "p_ff"):
        assert np.array_equal(mm[k], nom[k]), k
    assert mm["q"].shape == (K, P.n_q)
    # the mismatch matters: the closed-loop tip differs from the nominal plant's
    assert np.abs(mm["p_tip"] - nom["p_tip"]).max() > 1e-4
    alone = _loop_alone(Runtime(P), th0, nom["tau_ff"], nom["theta_d"], nom["thetad_d"])
    for k in ("tau", "p_tip", "q"):
        assert np.array_equal(mm[k], alone[k]), k


@pytest.mark.parametrize("plant_kw", [dict(plant_payload=2.2, plant_ei_scale=0.85),
                                      dict(modes=3, plant_payload=1.8)])
def test_mismatch_against_numpy_reference(sl, plant_kw):
    """refsim.ModifiedTip on the nominal single-link inside refsim.PDLoop on the perturbed
    one; C and numpy agree to 1e-8 of each coordinate's range (as the unperturbed loop
    does in test_plant.py: the same integrator and arithmetic, different code)."""
    r, tr, th0, rt = sl
    kw = dict(plant_kw)
    modes = kw.pop("modes", None)
    P = mismatch.perturb(r, description=r.with_modes(modes) if modes else None, **kw)
    c, values = _sim(rt, tr, th0, k=K_REF, plant=P)
    ff = refsim.make("modified-tip", r, values, th0, 1e-3)
    loop = refsim.PDLoop(P, KP, KD, 1e-3, th0)
    rows = []
    for k in range(K_REF):
        tau_ff, th_d, thd_d, p_ff = ff.step(tr.p[k], tr.pd[k], tr.pdd[k])
        tau, p, th, qe = loop.step(tau_ff, th_d, thd_d)
        rows.append((tau_ff, p_ff, tau, p, np.concatenate([th, qe])))
    N = r.n_joints
    for i, key in enumerate(("tau_ff", "p_ff", "tau", "p_tip", "q")):
        ref = np.array([row[i] for row in rows])
        got = c[key]
        cols = [slice(0, N), slice(N, None)] if key == "q" else [slice(None)]
        for cl in cols:
            scale = np.abs(ref[:, cl]).max(axis=0) + 1e-300
            err = (np.abs(got[:, cl] - ref[:, cl]) / scale).max()
            assert err < 1e-8, f"{key}: relative error {err:.3g}"


# ------------------------------------------------------------------ CLI

def _cli(*args):
    return subprocess.run([sys.executable, "-m", "modelgen.cli", *args], capture_output=True,
                          text=True)


@pytest.mark.parametrize("args,msg", [
    (["--plant-payload", "-1"], "--plant-payload -1.0: must lie in"),
    (["--plant-armature-scale", "2"], "no armature on any joint"),
    (["--plant", "thesis-3dof"], "--plant thesis-3dof: the plant has 3 joints"),
    (["--plant", "/nonexistent.toml"], "/nonexistent.toml"),
])
def test_cli_refuses_bad_plant_and_writes_nothing(tmp_path, args, msg):
    out = tmp_path / "o"
    r = _cli("simulate", "single-link", "--manoeuvre", "single-link-slew", "--out", str(out),
             *args)
    assert r.returncode == 2, r.stderr
    assert msg in r.stderr
    assert not out.exists()


def test_cli_mismatch_run(tmp_path):
    r = _cli("simulate", "single-link", "--manoeuvre", "single-link-slew", "--json",
             "--plant-payload", "2.0", "--plant-ei-scale", "0.9")
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    assert js["settings"]["plant"] == {"plant_payload": 2.0, "plant_ei_scale": 0.9}
    res = run(spec.load("single-link"), "single-link-slew",
              Settings(plant={"plant_payload": 2.0, "plant_ei_scale": 0.9}))
    assert js["closed_loop"]["L2"]["angle"] == float(res.cl_metrics["L2"][0])


# ------------------------------------------------------------------ per-run caches

def test_run_caches_do_not_change_results():
    """simulate.run keeps the bundled manoeuvre, the path's IK and its zero-dynamics
    matrices between runs (benchmarks/overhead.py); the outputs stay those of a run built
    from scratch, and a mu the path cannot take is still refused after a passing run."""
    from modelgen.studies.simulate import ZeroDynamicsUnstable, gains
    r = spec.load("thesis-3dof")
    rt = Runtime(r)
    a = run(r, "line", Settings(), rt)
    b = run(r, "line", Settings(), rt)
    tr = manoeuvres.get("line", r)                      # fresh, not the cached one
    th0 = kinematics.ik(r, tr.p[0], branch=tr.branch)
    kp, kd = gains(r, Settings())
    c = rt.simulate((tr.p, tr.pd, tr.pdd), ff="modified-tip", theta0=th0,
                    params=ffreg.resolve("modified-tip", {}), Kp=kp, Kd=kd)
    for k in c:
        assert np.array_equal(a.out[k], b.out[k]) and np.array_equal(a.out[k], c[k]), k
    with pytest.raises(ZeroDynamicsUnstable, match="--mu 0.99999: .* is unstable at"):
        run(r, "line", Settings(params={"mu": 0.99999}), rt)
    with pytest.raises(ValueError, match="assignment destination is read-only"):
        a.traj.p[0, 0] = 1.0                            # the shared trajectory is read-only


def test_stiffness_only_plant_needs_no_build_and_equals_the_built_one(sl):
    """An EI-only plant reuses the nominal library with the plant's K and D in a copy of
    the descriptor; the same plant compiled as its own library (forced here by another
    description text, which changes no number) gives the same run bit for bit."""
    r, tr, th0, rt = sl
    P = mismatch.perturb(r, plant_ei_scale=0.7)
    fast, _ = _sim(rt, tr, th0, plant=P)
    assert isinstance(rt._plants[repr(P)][0], tuple)       # no library of its own
    built, _ = _sim(rt, tr, th0, plant=replace(P, description="built separately"))
    for k in fast:
        assert np.array_equal(fast[k], built[k]), k
    nom, _ = _sim(rt, tr, th0)
    assert np.abs(fast["q"][:, 1:] - nom["q"][:, 1:]).max() > 1e-6


def test_plant_build_is_not_in_the_simulation_wall_time(monkeypatch):
    """The mismatched plant's library is built before the timed simulation (reported on
    its own, text and JSON): when the timed call starts, the plant is already built."""
    from modelgen.studies.simulate import as_json, table as report
    r = spec.load("single-link")
    rt = Runtime(r)
    events = []
    real_plant, real_sim = rt.plant_model, rt.simulate
    monkeypatch.setattr(rt, "plant_model",
                        lambda p: (events.append("plant_model"), real_plant(p))[1])
    monkeypatch.setattr(rt, "simulate", lambda *a, **k: (
        events.append(("simulate", len(rt._plants))), real_sim(*a, **k))[1])
    res = run(r, "single-link-slew", Settings(plant={"plant_ei_scale": 0.8}), rt)
    assert events[0] == "plant_model" and ("simulate", 1) in events
    assert events.index(("simulate", 1)) > 0
    assert res.extra["plant_build_s"] > 0.0
    assert "the plant's library built separately" in report(res)
    assert as_json(res)["plant_build_s"] == res.extra["plant_build_s"]
    nominal = run(r, "single-link-slew", Settings(), rt)
    assert "plant_build_s" not in as_json(nominal) and "separately" not in report(nominal)


@pytest.mark.parametrize("ref", ["dd-arm", "{robots}/dd-arm.urdf", "{tmp}/arm.xml"])
def test_plant_urdf_refused_as_not_planar(tmp_path, capsys, ref):
    """--plant with a URDF (bundled, by path, or a URDF saved as .xml) is refused as a
    rigid arm (the plant must be a planar TOML description), not as 'invalid TOML'."""
    from modelgen.cli import main
    robots = spec.ROBOTS_DIR
    (tmp_path / "arm.xml").write_text((robots / "dd-arm.urdf").read_text())
    ref = ref.format(robots=robots, tmp=tmp_path)
    assert main(["simulate", "single-link", "--manoeuvre", "single-link-slew",
                 "--plant", ref, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"--plant {ref}: a rigid URDF arm" in err and "planar TOML description" in err
    assert "invalid TOML" not in err and not (tmp_path / "out").exists()


def test_unknown_robot_lists_every_bundled_name(capsys):
    from modelgen.cli import main
    from modelgen.description import urdf
    assert main(["simulate", "no-such-robot", "--manoeuvre", "line"]) == 2
    err = capsys.readouterr().err
    assert "not a bundled robot" in err
    names = spec.bundled() + urdf.bundled()
    assert "dd-arm" in names and "thesis-3dof" in names
    for n in names:
        assert n in err, (n, err)
