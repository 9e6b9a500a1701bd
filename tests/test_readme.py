"""The README's Python example runs as written (in a scratch folder)."""
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def test_readme_python_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    ns = {}
    for b in blocks:
        exec(compile(b, "README.md", "exec"), ns)
    from modelgen.checks.numref import NumericModel
    ref = NumericModel(ns["robot"])
    assert ns["M"].shape == (7, 7)                    # thesis-3dof: n_q = 7
    assert np.abs(ns["M"] - ref.mass(ns["q"])).max() <= 1e-12 * np.abs(ns["M"]).max()
    assert np.allclose(ns["qdd"], ref.forward_dynamics(ns["q"], ns["qd"], np.ones(3)),
                       rtol=1e-10, atol=1e-10)
    assert ns["res"].metrics["closed_loop"]["L2"].shape == (3,)
    assert len(ns["df"]) == len(ns["res"].t) and ns["w"].shape == (4,)


def test_readme_friction_and_drive_example_runs_on_thesis_3dof():
    """The README's `[[body]] friction = {...}` (on body 2) and `[actuator] bandwidth = ...,
    delay = ...` on thesis-3dof, the line manoeuvre's feedforward through the PD loop
    with the thesis' gains, as `simulate` runs it (FxPlant: mg_loop with plant_effects),
    over its first second: every tick succeeds and the peak torques and tip error are within 2 % of the
    friction-only loop. A 300 rad/s lag with the delay (the example's old values) does
    not: the loop fails or its torques grow tenfold, so this test tells them apart."""
    from dataclasses import replace

    from modelgen.checks.refsim import THESIS_GAINS
    from modelgen.description import spec
    from modelgen.native.runtime import Runtime
    from modelgen.planar import kinematics
    from modelgen.studies import manoeuvres
    from test_friction_plant import FxPlant

    text = (ROOT / "README.md").read_text()
    fr = re.search(r"`\[\[body\]\] friction = \{([^}]*)\}`", text).group(1)
    fr = spec.Friction(**{k.strip(): float(v) for k, v in
                          (kv.split("=") for kv in fr.split(","))})
    m = re.search(r"`\[actuator\] bandwidth = ([0-9.eE+]+), delay = ([01])`", text)
    act = spec.Actuator(bandwidth=float(m.group(1)), delay=int(m.group(2)))
    r = spec.load("thesis-3dof")
    tr = manoeuvres.get("line", r)
    th0 = kinematics.ik(r, tr.p[0], branch=-1)
    ff = Runtime(r).simulate((tr.p, tr.pd, tr.pdd), theta0=th0, loop=False)
    Kp, Kd = THESIS_GAINS["thesis-3dof"]
    K = 1000     # the first second: the slow drive below fails at t = 0.62 s

    def run(actuator):
        bodies = list(r.bodies)
        bodies[1] = replace(bodies[1], friction=fr)
        c = FxPlant(replace(r, bodies=tuple(bodies), actuator=actuator), th0, Kp, Kd)
        tau, p, _ = c.run(ff["tau_ff"][:K], ff["theta_d"][:K], ff["thetad_d"][:K])
        return np.abs(tau).max(axis=0), np.abs(p[:, :2] - tr.p[:K, :2]).max()

    tau0, e0 = run(None)
    tau1, e1 = run(act)
    assert np.all(np.abs(tau1 / tau0 - 1) < 0.02), (tau0, tau1)
    assert abs(e1 / e0 - 1) < 0.02, (e0, e1)
    failed, tau_slow = False, None
    try:
        tau_slow, _ = run(spec.Actuator(bandwidth=300.0, delay=1))
    except AssertionError as e:     # FxPlant.step asserts a zero status
        assert "mg_loop_step: status" in str(e), e
        failed = True
    assert failed or tau_slow.max() > 10 * tau0.max(), tau_slow
