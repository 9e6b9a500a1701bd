"""Hostile and mistaken command lines: each is refused with one line naming the option
(or file and key) and the value, exit status 2, before anything is derived or compiled
(the build cache stays empty) and with nothing written."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import sigint_default

from modelgen.cli import main

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    d.mkdir()
    monkeypatch.setenv("MODELGEN_CACHE", str(d))
    return d


def _refused(capsys, argv, *words, cache=None):
    with pytest.raises(SystemExit) as e:      # argparse's own refusals exit via SystemExit
        rc = main(argv)
        raise SystemExit(rc)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    for w in words:
        assert w in err, (w, err)
    if cache is not None:
        assert list(cache.iterdir()) == [], "something was built before the refusal"
    return err


SIM = ["simulate", "thesis-3dof", "--manoeuvre", "line"]
BAD_SIMULATE = [
    (["--mu", "0"], "--mu: 0.0 is outside (0, 1]"),
    (["--mu", "2"], "--mu: 2.0 is outside (0, 1]"),
    (["--lambda", "-3"], "--lambda"),
    (["--damping", "-0.1"], "--damping"),
    (["--tau-max", "-1"], "--tau-max"),
    (["--quantum", "-1e-3"], "--quantum"),
    (["--kp", "nan", "1", "1"], "--kp"),
    (["--kd", "1", "inf", "1"], "--kd"),
    (["--kp", "1", "2"], "--kp: needs 3"),
    (["--theta-star", "0.1", "0.2", "--model", "modal"], "--theta-star: needs 3"),
    (["--theta-star", "0.1", "0.2", "0.3"], "--theta-star: applies to --model modal"),
    (["--theta0", "0.1"], "--theta0: needs 3"),
    (["--ff", "inner-outer", "--mu", "0.5"], "--mu does not apply to --ff inner-outer"),
    (["--ff", "rigid", "--lambda", "10"], "--lambda does not apply to --ff rigid"),
    (["--ff", "rigid", "--model", "modal"], "--model modal"),
    (["--damping", "0.01", "--zeta", "0.3"], "choose one elastic damping"),
    (["--Ts", "0"], "--Ts"),
    (["--loop", "ct"], "--loop"),
    (["--out", ""], "--out: an empty path"),
    (["--out", "/"], "--out /"),
    (["--out", "/proc/modelgen-test"], "--out /proc/modelgen-test"),
    (["--mass-scale", "2"], "--mass-scale"),
]


@pytest.mark.parametrize("extra,words", BAD_SIMULATE, ids=[" ".join(b[0]) for b in BAD_SIMULATE])
def test_simulate_refuses_before_building(capsys, empty_cache, extra, words):
    _refused(capsys, SIM + extra, words, cache=empty_cache)


def test_out_below_a_file_and_at_a_file(capsys, empty_cache, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    _refused(capsys, SIM + ["--out", str(f / "sub")], "is not a directory", cache=empty_cache)
    _refused(capsys, SIM + ["--out", str(f)], "exists and is not a directory", cache=empty_cache)
    _refused(capsys, ["stability", "thesis-3dof", "--out", str(f)], "not a directory")
    _refused(capsys, ["derive", "single-link", "--out", str(tmp_path)], "is a directory")
    _refused(capsys, ["generate", "single-link", "--out", str(f / "x")], "is not a directory")
    assert f.read_text() == "x"


def test_generate_root_and_empty_leave_no_lock_files(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, ["generate", "single-link", "--out", ""], "empty path")
    _refused(capsys, ["generate", "single-link", "--out", "/"], "--out /")
    assert list(tmp_path.iterdir()) == []


def test_successful_generate_leaves_only_the_folder(capsys, tmp_path):
    out = tmp_path / "gen"
    assert main(["generate", "single-link", "--out", str(out)]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["gen"]


def test_generate_again_after_make(capsys, tmp_path, cc):
    """Build products of the generated Makefile do not make the folder foreign."""
    out = tmp_path / "gen"
    assert main(["generate", "single-link", "--out", str(out)]) == 0
    subprocess.run(["make", "-s", "-C", str(out)], check=True, capture_output=True)
    assert (out / "single_link_selftest").exists()
    assert main(["generate", "single-link", "--out", str(out), "--modes", "3"]) == 0
    (out / "notes.txt").write_text("mine")
    _refused(capsys, ["generate", "single-link", "--out", str(out)], "notes.txt", "--force")


@pytest.mark.parametrize("argv,words", [
    (["stability", "thesis-3dof", "--grid", "0", "--out", "x"], "--grid"),
    (["stability", "thesis-3dof", "--grid", "-5", "--out", "x"], "--grid"),
    (["stability", "thesis-3dof", "--config", "nan", "0", "0"], "--config"),
    (["stability", "thesis-3dof", "--config", "0.1", "0.2"], "--config: needs 3"),
    (["stability", "single-link", "--out", "x"], "needs at least 3"),
    (["stability", "thesis-3dof"], "--out: the map needs a folder"),
    (["modes", "thesis-3dof", "--config", "nan", "0", "0"], "--config"),
    (["modes", "thesis-3dof", "--config", "1", "2"], "--config: needs 3"),
    (["generate", "thesis-3dof", "--modes", "1e11", "--out", "x"], "--modes"),
    (["generate", "thesis-3dof", "--modes", "31", "--out", "x"], "--modes"),
    (["generate", "thesis-3dof", "--modes", "0", "--out", "x"], "--modes"),
    (["check", "single-link", "--samples", "0"], "--samples"),
    (["check", "single-link", "--dir", "/nonexistent/dir"], "--dir"),
    (["generate", "thesis-3dof", "--name", "mg", "--out", "x"], "--name"),
    (["generate", "thesis-3dof", "--name", " - ", "--out", "x"], "--name"),
    (["stream", "thesis-3dof", "--theta0", "0", "0"], "--theta0: needs 3"),
    (["stream", "thesis-3dof", "--start", "0.5", "0.5"], "--start: needs 3"),
    (["stream", "thesis-3dof", "--theta0", "0", "0", "0", "--ff", "rigid", "--mu", "1"],
     "--mu does not apply"),
    (["simulate", "dd-arm", "--loop", "ct", "--kp", "1", "2"], "--kp: needs 3"),
    (["simulate", "dd-arm", "--loop", "ct", "--mu", "0.5"], "--mu"),
    (["simulate", "dd-arm"], "--loop"),
    (["simulate", "dd-arm", "--loop", "ct", "--mass-scale", "1", "2"], "--mass-scale"),
    (["simulate", "dd-arm", "--loop", "ct", "--trajectory", "nope"], "--trajectory"),
    (["simulate", "thesis-3dof", "--manoeuvre", "/nonexistent.csv"], "nonexistent"),
    (["simulate", "thesis-3dof"], "--manoeuvre"),
])
def test_other_commands_refuse_named(capsys, empty_cache, argv, words):
    _refused(capsys, argv, words, cache=empty_cache)


def test_toml_with_absurd_mode_count(capsys, tmp_path):
    src = (ROOT / "modelgen" / "description" / "robots" / "single-link.toml").read_text()
    bad = tmp_path / "many.toml"
    bad.write_text(src.replace("modes = 2", "modes = 99999999999").replace("modes = 3", "modes = 99999999999"))
    assert "99999999999" in bad.read_text()
    _refused(capsys, ["generate", str(bad), "--out", str(tmp_path / "o")], "modes",
             "at most 30")


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith("modelgen ")


def test_help_mentions_urdf_and_describes_options(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "URDF" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    h = capsys.readouterr().out
    for opt in ("--out", "--kp", "--kd", "--theta0", "--mu", "--lambda", "--joint-damping"):
        line = [ln for ln in h.splitlines() if opt in ln]
        assert line, opt


def _sigint_during(argv, out: Path, when_exists: Path | None = None, delay=1.5):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "modelgen.cli", *argv], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=sigint_default)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    outp, err = p.communicate(timeout=120)
    return p.returncode, err


def test_ctrl_c_exits_130_with_one_line_and_no_output(tmp_path):
    out = tmp_path / "sim"
    rc, err = _sigint_during(["simulate", "thesis-3dof", "--manoeuvre", "line", "--modes", "3",
                              "--out", str(out)], out)
    if rc == 0:
        pytest.skip("the run finished before the signal")
    assert rc == 130, err
    assert err.strip().splitlines()[-1] == "modelgen: interrupted", err
    assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == [], "partial files left beside --out"


# ------------------------------------------------------------------ found by probing

PROBED = [
    (["check", "single-link", "--seed", "-1"], "--seed"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--Ts", "1e-308"], "--Ts"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--Ts", "1e308"], "--Ts"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--Ts", "1e-9"], "--Ts"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--Ts", "-1e-3"], "--Ts"),
    (["simulate", "dd-arm", "--loop", "ct", "--Ts", "1e-308"], "--Ts"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--lambda", "1e308"], "--lambda"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--damping", "1e308"], "--damping"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--theta0", "1e308", "0", "0"],
     "--theta0"),
    (["simulate", "thesis-3dof", "--manoeuvre", "line", "--trajectory", "khosla-t1"],
     "--trajectory"),
    (["simulate", "dd-arm", "--loop", "ct", "--model", "modal"], "--model"),
    (["stability", "thesis-3dof", "--config", "0", "0.5", "1", "--grid", "5"], "--grid"),
    (["stability", "thesis-3dof", "--config", "0", "0", "0"], "--config 0 0 0"),
    (["stability", "thesis-3dof", "--theta2", "0", "0", "--out", "m"], "--theta2"),
    (["stream", "thesis-3dof", "--theta0", "0", "0", "0", "--branch", "1"], "--branch"),
    (["stream", "thesis-3dof", "--start", "0.9", "0.6", "0", "--branch", "0"], "--branch"),
    (["stream", "thesis-3dof", "--theta0", "0.9", "-0.4", "-0.5", "--Ts", "1e308"], "--Ts"),
    (["generate", "single-link", "--rigid", "--modes", "5", "--out", "x"], "--modes"),
    (["modes", "single-link", "--rigid"], "no elastic coordinates"),
    (["modes", ""], "ROBOT"),
    (["check", "thesis-3dof", "--dir", str(ROOT / "generated" / "single-link")], "--dir"),
    (["check", "thesis-3dof", "--modes", "3", "--dir", str(ROOT / "generated" / "thesis-3dof")],
     "--dir"),
    (["generate", "single-link", "--out", "e" * 300], "too long"),
]


@pytest.mark.parametrize("argv,words", PROBED, ids=[" ".join(a)[:60] for a, _ in PROBED])
def test_probed_inputs_refused_named(capsys, empty_cache, argv, words):
    _refused(capsys, argv, words, cache=empty_cache)


def test_negative_exponent_numbers_are_values(capsys):
    assert main(["modes", "thesis-3dof", "--config", "-1e-3", ".5", "1"]) == 0
    assert "-0.001" in capsys.readouterr().out


def test_unwritable_cache_is_named(capsys, tmp_path, monkeypatch):
    f = tmp_path / "afile"
    f.write_text("x")
    monkeypatch.setenv("MODELGEN_CACHE", str(f))
    # a name of its own: nothing of this model is already built in this process
    rc = main(["simulate", "single-link", "--manoeuvre", "single-link-slew", "--name",
               "cache-probe"])
    err = capsys.readouterr().err
    assert rc == 2 and "MODELGEN_CACHE" in err, err


def test_own_robot_needs_gains(capsys, tmp_path):
    src = (ROOT / "modelgen" / "description" / "robots" / "thesis-3dof.toml").read_text()
    p = tmp_path / "mine.toml"
    p.write_text(src.replace('name = "thesis-3dof"', 'name = "mine"'))
    _refused(capsys, ["simulate", str(p), "--manoeuvre", "line"], "--kp/--kd")


def test_urdf_saved_as_xml_is_read_as_urdf(capsys, tmp_path):
    x = tmp_path / "arm.xml"
    x.write_text((ROOT / "modelgen" / "description" / "robots" / "dd-arm.urdf").read_text())
    assert main(["generate", str(x), "--out", str(tmp_path / "g")]) == 0
