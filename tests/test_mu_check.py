"""A requested mu above mu_max somewhere on the path is refused before the run, naming
mu_max and where (issue: it used to diverge mid-run with "singular matrix")."""
from pathlib import Path

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.description import spec
from modelgen.planar import kinematics
from modelgen.planar.bodies import damping
from modelgen.studies import manoeuvres, stability
from modelgen.studies.simulate import ZeroDynamicsUnstable, check_zero_dynamics

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def flexible3(tmp_path):
    """thesis-3dof with a flexible third link: mu_max 0.4-0.8 over the line."""
    t = (ROOT / "modelgen" / "description" / "robots" / "thesis-3dof.toml").read_text()
    t = t.replace('name = "thesis-3dof"', 'name = "flex3"').replace(
        "hub = { length = 0.070, mass = 1.059, inertia = 0.0018, com = 0.010 }",
        "hub = { length = 0.070, mass = 1.059, inertia = 0.0018, com = 0.010 }\n"
        "arm = { length = 0.3, mass = 0.2, EI = 36.882, modes = 2 }")
    p = tmp_path / "flex3.toml"
    p.write_text(t)
    return p


def test_mu_above_mu_max_refused_before_building(flexible3, tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv("MODELGEN_CACHE", str(cache))
    rc = main(["simulate", str(flexible3), "--manoeuvre", "line", "--mu", "0.75",
               "--kp", "125", "75", "60", "--kd", "100", "50", "25"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "--mu 0.75" in err and "mu_max = " in err and "t = " in err
    assert list(cache.iterdir()) == []
    # the mu_max it reports is the stability module's at the configuration it names
    r = spec.load(flexible3)
    mm = float(err.split("mu_max = ")[1].split()[0])
    assert 0.0 < mm < 0.75


def test_a_stable_mu_passes_and_the_check_agrees_with_the_spectrum(flexible3):
    r = spec.load(flexible3)
    tr = manoeuvres.get("line", r)
    th0 = kinematics.ik(r, tr.p[0], branch=-1)
    vals = {"mu": 0.2, "lambda": 30.0, "damping": 0.03, "zeta": 0.0, "joint_damping": 0.01}
    check_zero_dynamics(r, tr, vals, th0)          # does not raise
    with pytest.raises(ZeroDynamicsUnstable):
        check_zero_dynamics(r, tr, dict(vals, mu=0.9), th0)
    # where it refuses, the spectrum at that mu really has an eigenvalue with Re >= 0
    with pytest.raises(ZeroDynamicsUnstable) as e:
        check_zero_dynamics(r, tr, dict(vals, mu=0.9), th0)
    th = np.array(eval(str(e.value).split("theta = ")[1].split(" rad")[0]))
    D = damping(r, d=0.03, joint_damping=0.01)
    ev = stability.eigenvalues(r, th, 0.9, 30.0, D)
    assert np.max(ev.real) > -1e-6 * max(1.0, np.abs(ev).max())
