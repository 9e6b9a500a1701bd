"""`modelgen check` end to end: passes on every bundled robot, and catches a corrupted
generated file with a message naming the function, the input, expected and got; the
summary never says "ok" above its tolerance and a failure's dump stays short."""
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from modelgen import cli
from modelgen.description import spec

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", spec.bundled())
def test_check_passes_on_bundled(capsys, name):
    assert cli.main(["check", name, "--samples", "8"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"\d+ passed, 0 failed", out)
    assert "FAIL" not in out


def test_check_on_committed_folder(capsys):
    assert cli.main(["check", "single-link", "--dir",
                     str(ROOT / "generated" / "single-link"), "--samples", "5"]) == 0


def test_check_catches_a_corrupted_constant(tmp_path, capsys):
    d = tmp_path / "single-link"
    shutil.copytree(ROOT / "generated" / "single-link", d)
    src = d / "single_link_casadi.c"
    text = src.read_text()
    # change one floating-point literal inside the mass matrix function
    start = text.index("single_link_mass:")
    m = re.compile(r"(\d+\.\d{6,})").search(text, start)
    assert m, "no literal to corrupt"
    bad = text[:m.start()] + repr(float(m.group(1)) * (1 + 1e-6)) + text[m.end():]
    src.write_text(bad)
    assert cli.main(["check", "single-link", "--dir", str(d), "--samples", "3"]) == 1
    out = capsys.readouterr().out
    assert "MISMATCH" in out and "single_link_mass" in out
    assert "expected" in out and "got" in out and "q=" in out
    assert re.search(r"\d+ passed, [1-9]\d* failed", out)


def test_modes_cli(capsys):
    assert cli.main(["modes", "clamped-beam", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["joints"] == "locked" and len(data["omega_rad_s"]) == 10
    assert data["omega_rad_s"][0] == pytest.approx(7.853, rel=1e-3)   # exact: 7.853 rad/s
    assert cli.main(["modes", "thesis-3dof", "--config", "0", "1.2", "-1.5"]) == 0
    assert "rad/s" in capsys.readouterr().out
    assert cli.main(["modes", "thesis-3dof", "--config", "0", "1.2"]) == 2
    assert "--config" in capsys.readouterr().err


def test_derive_cli(tmp_path, capsys):
    assert cli.main(["derive", "single-link"]) == 0
    assert "ψ1(x)" in capsys.readouterr().out
    out = tmp_path / "r.tex"
    assert cli.main(["derive", "thesis-3dof", "--format", "tex", "--out", str(out)]) == 0
    assert out.read_text().startswith("\\documentclass")


# ------------------------------------- the summary and the dump of a harness run

def test_ok_always_means_worst_within_the_reported_tolerance():
    """A comparison with its own (looser) tolerance: the result reports that tolerance
    with its error, never the error against the check's default."""
    from modelgen.checks.harness import _Collector
    col = _Collector("demo", 1e-7)
    col.compare("f", {}, np.ones(3), np.ones(3) * (1 + 5e-7), tol=1e-6)
    col.compare("g", {}, np.ones(3), np.ones(3) * (1 + 5e-8))
    r = col.res
    assert r.ok and r.worst <= r.tol
    assert r.worst == pytest.approx(5e-7) and r.tol == 1e-6 and r.ratio == pytest.approx(0.5)
    # per-entry tolerances: the entry with the largest error/tolerance ratio is reported
    col.compare("h", {}, np.ones(2), np.array([1 + 3e-6, 1 + 1e-9]),
                tol=np.array([1e-5, 1.5e-9]))
    assert r.ok and r.worst == pytest.approx(1e-9, rel=1e-6) and r.tol == 1.5e-9
    col.compare("k", {}, np.ones(2), np.array([1.0, 1 + 2e-6]), tol=1e-6)
    assert not r.ok and r.worst > r.tol and r.n_failed == 1


def test_cli_check_prints_worst_within_tolerance_on_ok_lines(capsys):
    assert cli.main(["check", "thesis-3dof", "--samples", "4"]) == 0
    lines = [l for l in capsys.readouterr().out.splitlines() if l.startswith(("ok", "FAIL"))]
    assert len(lines) >= 6
    for line in lines:
        worst, tol = map(float, re.search(r"worst (\S+) \(tolerance ([^,]+),", line).groups())
        assert (worst <= tol) == line.startswith("ok"), line


def test_failure_dump_is_bounded():
    from modelgen.checks.harness import MAX_KEPT, Mismatch, _Collector
    col = _Collector("demo", 1e-12)
    rng = np.random.default_rng(0)
    for _ in range(1000):
        a = rng.standard_normal((40, 40))
        col.compare("mass", {"q": rng.standard_normal(36)}, a, a * (1 + 1e-6))
    r = col.res
    assert r.n_failed == 1000 and len(r.mismatches) == MAX_KEPT and not r.ok
    m = r.mismatches[0]
    assert isinstance(m, Mismatch)
    assert len(str(m)) < 3000 and len(repr(m)) < 3000   # 1600 entries each, twice
    assert "worst entry (" in str(m) and "..." in str(m)


def test_cli_check_caps_the_dump(tmp_path, capsys):
    d = tmp_path / "single-link"
    shutil.copytree(ROOT / "generated" / "single-link", d)
    src = d / "single_link_casadi.c"
    text = src.read_text()
    start = text.index("single_link_mass:")
    m = re.compile(r"(\d+\.\d{6,})").search(text, start)
    src.write_text(text[:m.start()] + repr(float(m.group(1)) * 1.01) + text[m.end():])
    assert cli.main(["check", "single-link", "--dir", str(d), "--samples", "20"]) == 1
    out = capsys.readouterr().out
    assert re.search(r"\.\.\. and \d+ more mismatches", out)
    assert out.count("MISMATCH") <= 5 * 6 and len(out) < 60000
