"""ruff (configured in pyproject.toml: pyflakes and syntax errors) passes over the
package, so an unused import, an undefined name or a shadowed definition is caught by
the tests, not by the next reader."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _ruff():
    exe = shutil.which("ruff")
    if exe:
        return [exe]
    pytest.importorskip("ruff")
    return [sys.executable, "-m", "ruff"]


def test_ruff_passes_over_the_package():
    p = subprocess.run(_ruff() + ["check", "--no-cache", "modelgen"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]


def test_ruff_finds_what_it_is_configured_for(tmp_path):
    """The configuration is in effect: an unused import in a file under the same settings
    fails (a linter that passes everything would pass the test above)."""
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n")
    p = subprocess.run(_ruff() + ["check", "--no-cache", "--config",
                                  str(ROOT / "pyproject.toml"), str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and "F401" in p.stdout


def _mypy():
    pytest.importorskip("mypy")
    return [sys.executable, "-m", "mypy", "--no-error-summary"]


def test_mypy_passes_over_the_configured_layers(tmp_path):
    """mypy with pyproject.toml's [tool.mypy] (the description layer and resources.py,
    untyped bodies checked too) reports nothing, and reads every file of those layers."""
    p = subprocess.run(_mypy() + ["--cache-dir", str(tmp_path), "--verbose"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]
    want = {f"modelgen/description/{f.name}" for f in (ROOT / "modelgen/description").glob("*.py")}
    want.add("modelgen/resources.py")
    found = set()
    for line in p.stderr.splitlines():     # --verbose: "Found source: BuildSource(path='...'"
        if "Found source:" in line and "path='" in line:
            found.add(Path(line.split("path='", 1)[1].split("'", 1)[0]).as_posix())
    assert want <= found, sorted(want - found)


def test_mypy_finds_what_it_is_configured_for(tmp_path):
    """The configuration is in effect: a wrong assignment and a call of an optional value,
    the kinds of error fixed in the checked layers, fail under the same settings."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f(x: str | None) -> str:\n    return x.strip()\n\n\nn: int = 'a'\n")
    p = subprocess.run(_mypy() + ["--config-file", str(ROOT / "pyproject.toml"),
                                  "--cache-dir", str(tmp_path / "cache"), str(bad)],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stdout + p.stderr
    assert "union-attr" in p.stdout and "assignment" in p.stdout, p.stdout
