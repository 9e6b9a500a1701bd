"""CT, FED and RFED loops (runtime_c/mg_ctl.c) on rigid arms: the paper's finding, the
laws against a Python evaluation, the trajectory, and the runtime conventions."""
import numpy as np
import pytest

from modelgen.studies import control
from modelgen.spatial import model as spatial
from modelgen.description import urdf
from modelgen.description.spec import SpecError
from modelgen.emit import folder
from modelgen.resources import RUNTIME
from modelgen.emit import spatial as emit_spatial

LAWS = ("ct", "rfed", "fed")


@pytest.fixture(scope="module")
def dd():
    return urdf.load("dd-arm")


@pytest.fixture(scope="module")
def exact(dd):
    return {r.loop: r for r in control.compare(dd, LAWS)}


@pytest.fixture(scope="module")
def heavy(dd):
    return {r.loop: r for r in control.compare(dd, LAWS, mass_scale=1.3)}


def test_khosla_t1_reconstruction():
    Ts = 1e-3
    tr = control.khosla_t1(3, Ts)
    assert tr.T == pytest.approx(3.5)
    assert np.abs(tr.qd[:, :2]).max() == pytest.approx(2.0, abs=1e-12)
    assert np.abs(tr.qdd[:, :2]).max() == pytest.approx(7.5, rel=1e-4)
    hold = (tr.t > 1.5) & (tr.t < 1.75)
    assert np.allclose(tr.q[hold, 0], 1.5) and np.allclose(tr.q[hold, 1], -1.5)
    cruise = ((tr.t >= 0.75) & (tr.t <= 1.0)) | ((tr.t >= 2.25) & (tr.t <= 2.5))
    assert np.allclose(np.abs(tr.qd[cruise, :2]), 2.0)
    assert np.all(tr.q[:, 2] == 0) and np.allclose(tr.q[-1], 0, atol=1e-12)
    assert np.allclose(tr.q[0], 0) and np.allclose(tr.qd[0], 0)
    # consistent derivatives (central differences)
    assert np.abs(np.gradient(tr.q, Ts, axis=0) - tr.qd)[1:-1].max() < 1e-5
    assert np.abs(np.gradient(tr.qd, Ts, axis=0) - tr.qdd)[1:-1].max() < 1e-3
    with pytest.raises(ValueError):
        control.trajectory("t2", 3)


def test_exact_model_ct_and_fed_alike_rfed_worse(exact):
    """The paper's finding with an exact model: CT and FED track alike (only the 2 ms
    zero-order hold separates them from perfect tracking), RFED - the constant diagonal J
    instead of D(theta) - is far worse."""
    ct, fed, rfed = exact["ct"], exact["fed"], exact["rfed"]
    assert ct.pos_err.max() < 2e-3 and fed.pos_err.max() < 2e-3
    for j in range(2):
        assert 1 / 3 < ct.pos_err[j] / fed.pos_err[j] < 3
        assert 1 / 3 < ct.vel_err[j] / fed.vel_err[j] < 3
    assert np.all(rfed.pos_err > 20 * np.maximum(ct.pos_err, fed.pos_err))
    assert np.all(rfed.vel_err > 20 * np.maximum(ct.vel_err, fed.vel_err))
    # joint 2, where the off-diagonal M12 dominates M22, suffers most (as in Table 2)
    assert rfed.pos_err[1] == rfed.pos_err.max()


def test_mass_mismatch_separates_the_laws(exact, heavy):
    ct, fed, rfed = heavy["ct"], heavy["fed"], heavy["rfed"]
    assert ct.pos_err[:2].min() > 10 * exact["ct"].pos_err[:2].max()
    assert fed.pos_err[:2].min() > 10 * exact["fed"].pos_err[:2].max()
    errs = [r.pos_err for r in (ct, fed, rfed)]
    for a in range(3):
        for b in range(a + 1, 3):
            assert np.abs(errs[a] - errs[b]).max() > 0.2 * np.maximum(errs[a], errs[b]).max()
    assert ct.pos_err[2] < fed.pos_err[2] < rfed.pos_err[2]   # CT decouples joint 3 best
    assert rfed.pos_err[1] > max(ct.pos_err[1], fed.pos_err[1])


def test_c_laws_match_python_evaluation(dd, heavy):
    """tau_k recorded by the C equals the law evaluated in Python (CasADi) on the
    recorded plant state and the reference."""
    E = spatial.evaluate(dd)
    for law, r in heavy.items():
        tr, o = r.traj, r.out
        for k in range(0, len(tr.t), 97):
            q, qd = o["q"][k], o["qd"][k]
            e, ed = tr.q[k] - q, tr.qd[k] - qd
            if law == "ct":
                ref = E.id(q, qd, tr.qdd[k] + r.Kd * ed + r.Kp * e)
            elif law == "fed":
                ref = E.id(tr.q[k], tr.qd[k], tr.qdd[k]) + r.J * (r.Kp * e + r.Kd * ed)
            else:
                ref = r.J * (r.Kp * e + r.Kd * ed + tr.qdd[k]) + E.nle(tr.q[k], tr.qd[k])
            assert np.abs(o["tau"][k] - ref).max() <= 1e-12 * (1 + np.abs(ref).max()), (law, k)


def test_plant_integration_converged(dd):
    a = control.simulate(dd, "rfed", mass_scale=1.3, nsub=4)
    b = control.simulate(dd, "rfed", mass_scale=1.3, nsub=32)
    assert np.abs(a.out["q"] - b.out["q"]).max() < 1e-7
    assert np.abs(a.out["qd"] - b.out["qd"]).max() < 1e-6


def test_plant_is_the_scaled_model(dd):
    """One tick of the plant against an independent RK4 of M_s qdd = tau - nle_s."""
    E = spatial.evaluate(dd)
    fn = {g.slot: g.fn for g in spatial.functions(dd)}
    s = np.array([1.3, 0.8, 1.1])
    st = control.Stepper(control.controller(dd), "rfed", control.KP[:3], control.KD[:3],
                         np.ones(3), Ts=2e-3, nsub=2, plant_scale=s,
                         q0=[0.1, -0.2, 0.3], qd0=[0.5, -1.0, 2.0])
    assert st.status == 0
    tau = np.zeros(3)
    q, qd = np.zeros(3), np.zeros(3)
    ref = (np.array([0.2, -0.1, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 2.0, 1.0]))
    assert st.step(*ref, tau, q, qd) == 0
    assert np.allclose(q, [0.1, -0.2, 0.3]) and np.allclose(qd, [0.5, -1.0, 2.0])

    def f(z):
        Ms = np.array(fn["mass_s"](z[:3], s))
        ns = np.array(fn["nle_s"](z[:3], z[3:], s)).ravel()
        return np.concatenate([z[3:], np.linalg.solve(Ms, tau - ns)])
    z = np.array([0.1, -0.2, 0.3, 0.5, -1.0, 2.0])
    h = 1e-3
    for _ in range(2):
        k1 = f(z); k2 = f(z + h / 2 * k1); k3 = f(z + h / 2 * k2); k4 = f(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert st.step(*ref, tau, q, qd) == 0
    assert np.abs(np.concatenate([q, qd]) - z).max() < 1e-13
    # and the law alone, without the plant
    t2 = np.zeros(3)
    assert st.torque(q, qd, *ref, t2) == 0
    e, ed = ref[0] - q, ref[1] - qd
    want = 1.0 * (np.array(control.KP[:3]) * e + np.array(control.KD[:3]) * ed + ref[2]) + \
        E.nle(ref[0], ref[1])
    assert np.abs(t2 - want).max() < 1e-12


def test_runtime_conventions(dd):
    c = control.controller(dd)
    kp, kd, J = control.KP[:3], control.KD[:3], [12.3, 2.0, 0.25]
    assert control.Stepper(c, 3, kp, kd, J).status == 1              # unknown law
    assert control.Stepper(c, "fed", kp, kd, None).status == 1        # FED needs J
    assert control.Stepper(c, "ct", kp, kd, None).status == 0         # CT does not
    assert control.Stepper(c, "ct", kp, kd, J, Ts=-1).status == 1
    assert control.Stepper(c, "ct", kp, kd, J, plant_scale=[1, 0, 1]).status == 1
    assert control.Stepper(c, "ct", [np.nan, 1, 1], kd, J).status == 2
    assert control.Stepper(c, "ct", [-1, 1, 1], kd, J).status == 1
    ws = control.Stepper(c, "ct", kp, kd, J)
    assert control.Stepper(c, "ct", kp, kd, J, n_real=ws.n_real - 1).status == 7
    assert control.Stepper(c, "ct", kp, kd, J, n_int=ws.n_int - 1).status == 7
    # a NaN reference: status 2, outputs untouched, state unchanged
    a, b = control.Stepper(c, "fed", kp, kd, J), control.Stepper(c, "fed", kp, kd, J)
    ref = (np.array([0.1, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    tau, q, qd = np.full(3, 7.0), np.full(3, 7.0), np.full(3, 7.0)
    assert a.step(np.array([np.nan, 0, 0]), ref[1], ref[2], tau, q, qd) == 2
    assert np.all(tau == 7.0) and np.all(q == 7.0) and np.all(qd == 7.0)
    ta, tb = np.zeros(3), np.zeros(3)
    for _ in range(3):
        assert a.step(*ref, ta) == 0 and b.step(*ref, tb) == 0
    assert np.array_equal(ta, tb) and a.state.k == b.state.k == 3
    # a diverging plant: status 5 at that sample, outputs filled up to it, never NaN
    tr = control.khosla_t1(3)
    bad_qdd = tr.qdd.copy()
    bad_qdd[100, 0] = np.inf
    with pytest.raises(control.ControlError) as e:
        c.run("ct", tr.q, tr.qd, bad_qdd, kp, kd, J)
    assert e.value.status == 2 and e.value.done == 100
    with pytest.raises(control.ControlError) as e:
        c.run("ct", tr.q, tr.qd, tr.qdd * 1e200, kp, kd, J)
    assert e.value.status == 5
    with pytest.raises(ValueError):
        c.run("pd", tr.q, tr.qd, tr.qdd, kp, kd, J)


def test_simulate_front_end(dd, exact, tmp_path):
    rows = control.table([exact[k] for k in LAWS])
    assert "Pos Error" in rows and "RFED" in rows and "exact model" in rows
    assert len([ln for ln in rows.splitlines() if ln[:1] in "123"]) == 3
    files = control.write([exact[k] for k in LAWS], tmp_path)
    names = {f.name for f in files}
    assert {"timeseries_ct.csv", "summary.json", "position_errors.png",
            "velocity_errors.png", "torques.png", "position_tracking.png"} <= names
    assert all(f.stat().st_size > 0 for f in files)
    js = control.as_json([exact["ct"]])
    assert js["loops"]["ct"]["max_position_error_rad"] == exact["ct"].pos_err.tolist()
    with pytest.raises(ValueError):
        control.simulate(dd, "ct", mass_scale=[1, 2])
    with pytest.raises(ValueError):
        control.simulate(dd, "ct", mass_scale=-1)
    assert control.typical_J(dd) == pytest.approx([12.3, 2.0, 0.25])


def test_panda_seven_joints():
    try:
        arm = urdf.load("panda")
    except SpecError as e:
        pytest.skip(f"panda: {e}")
    rs = {r.loop: r for r in control.compare(arm, ("ct", "rfed"))}
    assert rs["ct"].Kp.size == 7 and rs["ct"].Kp[6] == control.KP[5]
    assert rs["ct"].pos_err.max() < 1e-2
    assert rs["rfed"].pos_err.max() > 5 * rs["ct"].pos_err.max()


CTL_MAIN = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "mg_ctl.h"
#include "dd_arm_model.h"

int main(void) {
  const mg_rigid_model *m = &dd_arm_model;
  mg_worksize ws = mg_ctl_work_size(m);
  /* exactly sized heap buffers, so the sanitizer sees any overrun */
  double *rw = malloc(sizeof(double) * ws.n_real);
  mg_int *iw = malloc(sizeof(mg_int) * ws.n_int);
  double Kp[3] = {40, 58, 400}, Kd[3] = {12.6, 15.2, 40}, J[3] = {12.3, 2.0, 0.25};
  double sc[3] = {1.3, 0.9, 1.1}, q0[3] = {0, 0, 0};
  long K = 400, k, done = -1;
  double *qd_ = calloc(3 * K, sizeof(double)), *qdd_ = calloc(3 * K, sizeof(double));
  double *q_ = calloc(3 * K, sizeof(double)), *tau = calloc(3 * K, sizeof(double));
  double *q = calloc(3 * K, sizeof(double)), *qd = calloc(3 * K, sizeof(double));
  int law, st, bad = 0;
  mg_ctl s;
  for (k = 0; k < K; ++k) {
    double t = 0.002 * k;
    q_[3 * k] = 0.5 * sin(t); qd_[3 * k] = 0.5 * cos(t); qdd_[3 * k] = -0.5 * sin(t);
  }
  for (law = 0; law < 3; ++law) {
    double fr[15] = {2, 3, 3, 0.1, 0.01, 1.5, 2, 2, 0.1, 0.01, 0.4, 0.5, 0.5, 0.1, 0.01};
    mg_ctl_params p = {0, 0, 0, 0, 0.0, 0, 0, 0.0, 0};
    p.law = law; p.Kp = Kp; p.Kd = Kd; p.J = J; p.plant_scale = sc;
    p.friction = law == 1 ? fr : 0; /* FED with the URDF friction's plant (mg_ctl.h) */
    st = mg_ctl_run(m, &p, q0, 0, K, q_, qd_, qdd_, tau, q, qd, &done, rw, ws.n_real, iw,
                    ws.n_int);
    if (st || done != K) { printf("law %d: status %d done %ld\n", law, st, done); bad = 1; }
    for (k = 0; k < 3 * K; ++k)
      if (!(fabs(q[k]) < 10 && fabs(tau[k]) < 1e4)) { bad = 1; break; }
    p.nsub = 0; p.Ts = 0;
    if (mg_ctl_init(&s, m, &p, q0, 0, rw, ws.n_real - 1, iw, ws.n_int) != MG_E_WORKSPACE) bad = 1;
    if (mg_ctl_init(&s, m, &p, q0, 0, rw, ws.n_real, iw, ws.n_int - 1) != MG_E_WORKSPACE) bad = 1;
    if (mg_ctl_init(&s, m, &p, q0, 0, rw, ws.n_real, iw, ws.n_int)) bad = 1;
    if (s.Ts != MG_CTL_TS_DEFAULT || s.nsub != MG_CTL_NSUB_DEFAULT) bad = 1;
    if (mg_ctl_step(&s, 0, qd_, qdd_, tau, 0, 0) != MG_E_ARG) bad = 1;
    if (mg_ctl_torque(0, q, qd, q_, qd_, qdd_, tau) != MG_E_ARG) bad = 1;
    if (mg_ctl_init(0, m, &p, q0, 0, rw, ws.n_real, iw, ws.n_int) != MG_E_ARG) bad = 1;
    if (mg_ctl_init(&s, 0, &p, q0, 0, rw, ws.n_real, iw, ws.n_int) != MG_E_ARG) bad = 1;
    p.friction = fr; fr[4] = 0; /* a zero friction velocity: refused */
    if (mg_ctl_init(&s, m, &p, q0, 0, rw, ws.n_real, iw, ws.n_int) != MG_E_ARG) bad = 1;
    fr[4] = 0.01;
  }
  if (mg_ctl_run(m, 0, q0, 0, K, q_, qd_, qdd_, tau, q, qd, &done, rw, ws.n_real, iw,
                 ws.n_int) != MG_E_ARG || done != 0) bad = 1;
  if (mg_ctl_work_size(0).n_real != 0) bad = 1;
  free(rw); free(iw); free(qd_); free(qdd_); free(q_); free(tau); free(q); free(qd);
  printf("%s\n", bad ? "FAIL" : "ok");
  return bad;
}
"""


def test_c_runtime_under_sanitizers(dd, tmp_path):
    import subprocess
    from modelgen.emit import planar as codegen
    from modelgen.native.build import STRICT, compiler
    gen = tmp_path / "gen"
    folder.write(emit_spatial.render(dd), gen)
    main = tmp_path / "main.c"
    main.write_text(CTL_MAIN)
    exe = tmp_path / "ctl_san"
    rt = RUNTIME
    san = ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
           "-fno-omit-frame-pointer"]
    cmd = [compiler(), *STRICT, *san, "-I", str(gen), "-I", str(rt), "-o", str(exe), str(main),
           str(rt / "mg_ctl.c"), str(rt / "mg_linalg.c"), str(gen / "dd_arm_casadi.c"),
           str(gen / "dd_arm_model.c"), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr, r.stderr
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
