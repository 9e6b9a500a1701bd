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
