"""Hostile and unusual command lines (issue: findings from new users): each gets the
contract's behaviour, exit 2 naming the option or key and value before anything is
written (or the error on stdout named), and never a half-finished run."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.description import spec
from modelgen.studies import manoeuvres

ROOT = Path(__file__).resolve().parent.parent


def _slew_csv(tmp_path, name="slew.csv", shift=0.0, edit=None):
    """single-link's slew as a positions-only CSV (t, p1) at Ts = 1 ms, times shifted by
    `shift`; `edit(lines)` may spoil it."""
    r = spec.load("single-link")
    traj = manoeuvres.get("single-link-slew", r, 1e-3)
    f = tmp_path / name
    manoeuvres.to_csv(manoeuvres.Trajectory(traj.t + shift, traj.p, traj.pd, traj.pdd,
                                            Ts=1e-3), f, derivatives=False)
    if edit:
        lines = f.read_text().splitlines()
        edit(lines)
        f.write_text("\n".join(lines) + "\n")
    return f


def _nan(lines):
    lines[5] = lines[5].split(",")[0] + ",nan"


def _absurd(lines):
    lines[3] = lines[3].split(",")[0] + ",1e300"


@pytest.mark.parametrize("spoil,words", [(_nan, "line 6, column 2 (p1): not finite: 'nan'"),
                                         (_absurd, "line 4, column 2 (p1): 1e300 rad is not "
                                                   "an angle")])
def test_a_bad_csv_manoeuvre_is_refused_by_simulate(tmp_path, capsys, spoil, words):
    f = _slew_csv(tmp_path, edit=spoil)
    for extra in ([], ["--ff", "optimal"]):
        out = tmp_path / "sim"
        assert main(["simulate", "single-link", "--manoeuvre", str(f), "--out", str(out),
                     *extra]) == 2
        err = capsys.readouterr().err
        assert words in err and str(f) in err, err
        assert not out.exists()


SWEEP = """
[sweep]
design = "grid"
chunk = 2

[fixed]
robot = "single-link"
manoeuvre = "{csv}"

[dims.mu]
values = [0.5, 0.6]
"""


@pytest.mark.parametrize("spoil,words", [(_nan, "not finite"), (_absurd, "not an angle")])
def test_a_bad_csv_manoeuvre_is_refused_by_sweep_and_tune(tmp_path, capsys, spoil, words):
    """Before: the sweep exited 0 with every row 'invalid' (data and plots written), tune
    said 'no feasible trial: widen --bounds' (exit 1)."""
    f = _slew_csv(tmp_path, edit=spoil)
    s = tmp_path / "sweep.toml"
    s.write_text(SWEEP.format(csv=f))
    out = tmp_path / "out"
    assert main(["sweep", str(s), "--out", str(out), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "fixed.manoeuvre" in err and words in err and "line " in err, err
    assert not out.exists()
    assert main(["tune", "single-link", "--manoeuvre", str(f), "--workers", "0",
                 "--trials", "2"]) == 2
    err = capsys.readouterr().err
    assert f"--manoeuvre {f}" in err and words in err, err


def test_a_csv_manoeuvre_starting_at_5_s_reports_its_duration(tmp_path, capsys):
    f = _slew_csv(tmp_path, shift=5.0)
    traj = manoeuvres.from_csv(f, 1e-3, n_out=1)
    assert traj.t[0] == 5.0 and traj.T == pytest.approx(2.5, abs=1e-12)
    assert main(["simulate", "single-link", "--manoeuvre", str(f)]) == 0
    out = capsys.readouterr().out
    assert "T = 2.5 s" in out and "T = 7.5 s" not in out, out


def test_duplicate_tune_bounds_and_params_are_refused(capsys):
    """Before: the second --bounds flag silently replaced the first."""
    assert main(["tune", "single-link", "--manoeuvre", "single-link-slew", "--workers", "0",
                 "--bounds", "mu=0.5:0.9", "--bounds", "mu=0.6:0.8"]) == 2
    assert "a second range for mu" in capsys.readouterr().err
    assert main(["tune", "single-link", "--manoeuvre", "single-link-slew", "--workers", "0",
                 "--params", "mu", "--params", "mu"]) == 2
    assert "names a parameter twice" in capsys.readouterr().err


def test_repeated_lock_flags_add_up():
    from modelgen.cli import parser
    a = parser().parse_args(["check", "x.urdf", "--lock", "a", "--lock", "b", "c"])
    assert a.lock == ["a", "b", "c"]


@pytest.mark.skipif(not os.path.isdir("/sys"), reason="needs /sys")
def test_export_to_a_folder_that_refuses_files_names_the_option(capsys):
    """/sys refuses new files even to root (for whom os.access says yes): the error names
    --casadi and the value, not an internal temporary file."""
    assert main(["export", "single-link", "--casadi", "/sys/x.casadi"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("modelgen: error: --casadi /sys/x.casadi: "), err
    assert "the folder /sys" in err and ".x.casadi." not in err, err


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_stream_into_a_full_device_reports_it():
    """Before: exit 0 with every output line lost."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with open("/dev/full", "w") as full:
        # thesis-3dof, as tests/test_stream.py: the stream program is built once a session
        line = "0.904 0.668 0 0 0 0 0 0 0\n"
        r = subprocess.run([sys.executable, "-m", "modelgen.cli", "stream", "thesis-3dof",
                            "--theta0", "0.2", "-0.5", "0.3"], input=line * 2, stdout=full,
                           stderr=subprocess.PIPE, text=True, env=env, timeout=300)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        "modelgen: error: the output (stdout), at input line 1: No space left on device"]


def test_check_dir_verifies_the_manifest_and_builds_the_folder(tmp_path, capsys):
    """Before: `check --dir G` passed (exit 0) a folder whose runtime copy was missing or
    did not compile, while `make -C G` failed. A file of the manifest missing: exit 2
    naming it, before compiling; a copy that does not compile: the folder's own build
    fails (exit 1), the changed file noted; the folder itself is not written."""
    g = tmp_path / "G"
    assert main(["generate", "single-link", "--out", str(g)]) == 0
    capsys.readouterr()
    text = (g / "mg_linalg.c").read_text()
    (g / "mg_linalg.c").unlink()
    assert main(["check", "single-link", "--dir", str(g), "--samples", "2"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (f"modelgen: error: --dir {g}: mg_linalg.c is missing (listed in "
                           "its manifest .modelgen-manifest); generate the folder again")
    (g / "mg_linalg.c").write_text(text + "static int broken = ;\n")
    before = sorted(p.name for p in g.iterdir())
    assert main(["check", "single-link", "--dir", str(g), "--samples", "2"]) == 1
    out = capsys.readouterr().out
    assert "note: mg_linalg.c differs from what modelgen wrote" in out
    assert "FAIL the folder's own build (make check: library, self-test run)" in out
    assert "mg_linalg.c:" in out and "error" in out
    assert out.strip().splitlines()[-1].endswith(" passed, 1 failed")
    assert sorted(p.name for p in g.iterdir()) == before


TINY = """name = "tiny"
[[body]]
hub = { length = 0.037, mass = 0.5, inertia = 0.13144, com = 0.0 }
arm = { length = 1e-4, mass = 1e-6, EI = 1e12, modes = 14 }
tip = { length = 0.150, mass = 1.637, inertia = 0.018, com = 0.075 }
[end_effector]
body = 1
x = 0.1
output = "angle"
[damping]
d = 10.0
joint = 0.01
"""


def test_generate_float_refuses_a_model_beyond_the_float_range(tmp_path, capsys):
    """Every key inside its plausible range (arm 0.1 mm, EI 1e12, 1 mg, d = 10 s), but
    D = d K reaches 1.2e39 > FLT_MAX = 3.4e38: float C would hold inf (and -Werror=overflow
    refuses it). Before: exit 0 and a folder that does not compile. The bound is checked
    here against numpy's float32 limit and float32 arithmetic, not modelgen's constant."""
    from modelgen.planar.chain import derive
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    out = tmp_path / "out"
    assert main(["generate", str(f), "--real", "float", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{f}: --real float:" in err and "exceed the float range" in err
    assert "body[0].arm (EI = 1e+12 N m^2, length = 0.0001 m, mass = 1e-06 kg, modes = 14)" in err
    assert not out.exists()
    dv = derive(spec.load(f))
    D = np.asarray(dv.D, float)
    with np.errstate(over="ignore"):
        assert not np.all(np.isfinite(D.astype(np.float32)))     # it does not fit
    assert np.abs(D).max() > float(np.finfo(np.float32).max)
