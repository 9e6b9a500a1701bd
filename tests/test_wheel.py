"""The package as a user installs it: a wheel (and an sdist) built from the checkout carry
the templates, the C runtimes and the bundled robots; installed non-editable into a fresh
virtual environment, `generate`, `check` and `simulate` work from a folder outside the
checkout."""
import os
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


# no PYTHONPATH in any step: with one pointing at a checkout, pip would count the
# checkout's egg-info as an installed modelgen and skip installing the wheel
CLEAN = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def _run(cmd, **kw):
    kw.setdefault("env", CLEAN)
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"$ {' '.join(map(str, cmd))}\n{r.stdout}\n{r.stderr}"
    return r.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    d = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(d), str(ROOT)])
    (w,) = d.glob("modelgen-*.whl")
    return w


def test_wheel_and_sdist_carry_templates_runtime_and_robots(wheel, tmp_path):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"modelgen/py.typed", "modelgen/api.py"} <= names     # PEP 561: typed package
    for f in sorted((ROOT / "templates").glob("*.j2")):
        assert f"modelgen/templates/{f.name}" in names
    for f in sorted((ROOT / "runtime_c").glob("*.[ch]")):
        assert f"modelgen/runtime_c/{f.name}" in names
    for f in sorted((ROOT / "runtime_c" / "fmi").iterdir()):   # the FMU sources
        assert f"modelgen/runtime_c/fmi/{f.name}" in names
    for f in sorted((ROOT / "modelgen" / "description" / "robots").iterdir()):
        assert f"modelgen/description/robots/{f.name}" in names
    meta = zipfile.ZipFile(wheel).read(
        next(n for n in names if n.endswith("METADATA"))).decode()
    assert "License-Expression: " in meta or "License: " in meta
    _run([sys.executable, "-m", "build", "--sdist", "--outdir", str(tmp_path), str(ROOT)])
    (sdist,) = tmp_path.glob("modelgen-*.tar.gz")
    members = tarfile.open(sdist).getnames()
    for sub in ("templates/model.c.j2", "runtime_c/mg_ff.c", "LICENSE", "README.md"):
        assert any(m.endswith(sub) for m in members), sub


def test_installed_wheel_runs_outside_the_checkout(wheel, tmp_path):
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    py = venv / "bin" / "python"
    # dependencies from the registry (pip's cache makes this quick after the first time)
    _run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", str(wheel)])
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = CLEAN
    where = _run([str(py), "-c", "import modelgen, modelgen.resources as r; "
                  "print(modelgen.__file__); print(r.TEMPLATES); print(r.RUNTIME)"],
                 cwd=work, env=env).split()
    for p in where:
        assert str(venv) in p and str(ROOT) not in p, where
    mg = str(venv / "bin" / "modelgen")
    out = _run([mg, "generate", "single-link", "--out", "gen"], cwd=work, env=env)
    assert "wrote" in out
    out = _run([mg, "check", "single-link", "--dir", "gen", "--samples", "4"], cwd=work,
               env=env)
    assert "0 failed" in out
    out = _run([mg, "simulate", "single-link", "--manoeuvre", "single-link-slew"], cwd=work,
               env=env)
    assert "angle L_inf" in out
    # the commands that read runtime_c/fmi and write single files, from the wheel too
    out = _run([mg, "fmu", "single-link", "--kind", "plant", "--out", "plant.fmu"],
               cwd=work, env=env)
    assert zipfile.is_zipfile(work / "plant.fmu"), out
    _run([mg, "export", "single-link", "--casadi", "ode.casadi"], cwd=work, env=env)
    assert sorted(p.name for p in work.iterdir()) == ["gen", "ode.casadi",
                                                      "ode_implicit.casadi", "plant.fmu"]
