"""`modelgen export ROBOT --casadi FILE`: the serialised explicit ODE and implicit form
load in a fresh Python process without modelgen (examples/casadi_export.py), integrate,
and agree with the generated C's fd; bad input exits 2 and writes nothing."""
import json
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from modelgen import cli
from modelgen.checks import harness
from modelgen.description import spec, urdf
from modelgen.native import cabi
from modelgen.native.build import build_shared

ROOT = Path(__file__).parents[1]
EPS = np.finfo(float).eps


def _c_model(name):
    gen = ROOT / "generated" / name
    return gen


@pytest.mark.parametrize("name", ["thesis-3dof", "dd-arm"])
def test_export_matches_the_generated_c(name, tmp_path):
    f = tmp_path / f"{name}.casadi"
    assert cli.main(["export", name, "--casadi", str(f)]) == 0
    assert f.exists() and (tmp_path / f"{name}_implicit.casadi").exists()
    r = urdf.load(name) if name == "dd-arm" else spec.load(name)
    lib = build_shared(ROOT / "generated" / name, r, tmp_path / "lib.so", extra=("-O0",))
    cm = cabi.RigidCModel(lib, r) if name == "dd-arm" else cabi.CModel(lib, r)
    n = r.n if name == "dd-arm" else r.n_q
    N = r.n if name == "dd-arm" else r.n_joints
    ode, dae = ca.Function.load(str(f)), ca.Function.load(str(tmp_path / f"{name}_implicit.casadi"))
    assert ode.name_in() == ["x", "u"] and ode.name_out() == ["xdot"]
    assert dae.name_in() == ["xdot", "x", "u"] and dae.name_out() == ["res"]
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, qd, tau = rng.uniform(-1, 1, n) * 0.1, rng.uniform(-1, 1, n), rng.uniform(-1, 1, N)
        xdot = np.array(ode(np.r_[q, qd], tau)).ravel()
        qdd = cm.call("fd", q, qd, tau)
        # the same expression evaluated by CasADi's VM and by the compiled C: rounding
        assert np.array_equal(xdot[:n], qd)
        assert np.abs(xdot[n:] - qdd).max() <= 1e-12 * max(1.0, np.abs(qdd).max())
        # the implicit form vanishes on the explicit one (M qdd - f: backward error)
        M = cm.call("mass", q)
        res = np.array(dae(xdot, np.r_[q, qd], tau)).ravel()
        assert np.abs(res[:n]).max() == 0
        assert np.abs(res[n:]).max() <= 8 * n * EPS * (np.abs(M).max() * np.abs(qdd).max()
                                                      + np.abs(tau).max() + 1.0) * 10


def test_example_integrates_in_a_fresh_process_without_modelgen(tmp_path):
    f = tmp_path / "t.casadi"
    assert cli.main(["export", "thesis-3dof", "--casadi", str(f)]) == 0
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "casadi_export.py"), str(f),
                          "--T", "0.05", "--dt", "1e-4", "--cvodes"],
                         capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    data = json.loads(out.strip().splitlines()[-1])
    assert data["modelgen_imported"] is False
    # RK4 at 1e-4 s against cvodes at 1e-12: the RK4 error (h^4) is far below 1e-6 here
    assert np.abs(np.array(data["x_rk4"]) - np.array(data["x_cvodes"])).max() < 1e-6
    assert np.abs(np.array(data["x_rk4"])).max() > 1e-4     # it moved
    assert data["implicit_residual"] < 1e-9


@pytest.mark.parametrize("args,what", [
    (["export", "thesis-3dof", "--casadi", "/nonexistent-dir/x.casadi"], "does not exist"),
    (["export", "no-such-robot", "--casadi", "{tmp}/x.casadi"], "no-such-robot"),
    (["export", "thesis-3dof", "--casadi", "{tmp}"], "is a folder"),
])
def test_bad_input_exits_2_and_writes_nothing(args, what, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert cli.main(args) == 2
    assert what in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_implicit_target_a_folder_refused_before_writing(tmp_path, capsys):
    """Both targets are checked up front: with FILE_implicit a folder nothing is written
    (neither FILE nor a temporary file)."""
    (tmp_path / "b_implicit.casadi").mkdir()
    assert cli.main(["export", "single-link", "--casadi", str(tmp_path / "b.casadi")]) == 2
    err = capsys.readouterr().err
    assert "--casadi" in err and "b_implicit.casadi" in err and "is a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b_implicit.casadi"]


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_files_honour_the_umask(tmp_path, capsys, mask):
    """Written like any new file: mode 0666 less the umask (not mkstemp's 0600)."""
    import os
    import stat
    old = os.umask(mask)
    try:
        assert cli.main(["export", "single-link", "--casadi", str(tmp_path / "a.casadi")]) == 0
    finally:
        os.umask(old)
    capsys.readouterr()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["a.casadi", "a_implicit.casadi"]      # no temporary file left
    for n in names:
        assert stat.S_IMODE((tmp_path / n).stat().st_mode) == 0o666 & ~mask, n
