"""A warm `modelgen simulate` (the robot's runtime already in the build cache) loads the
cached library without the symbolic layers: no sympy import and no derivation (the
emitter modelgen.emit.planar is imported only when the cache misses; the reachability and
zero-dynamics checks use the closed-form IK and the compiled model). Writing plots with
--out is not part of this (matplotlib, and the deflections' shape integrals). Nor are the
emitters' templates (jinja2) or the other commands' modules (the CLI builds the chosen
command's arguments only). What remains of the wall time is measured in
benchmarks/warm_start.py and benchmarks/overhead.py, not asserted here."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PROBE = r"""
import sys, runpy
sys.argv = ["modelgen", "simulate", "thesis-3dof", "--manoeuvre", "line"]
try:
    runpy.run_module("modelgen.cli", run_name="__main__")
except SystemExit as e:
    assert not e.code, e.code
bad = sorted(m for m in ("sympy", "modelgen.emit.planar", "modelgen.planar.chain",
                         "modelgen.planar.shapes", "jinja2", "modelgen.fmi.fmu")
             if m in sys.modules)
print("LOADED", ",".join(bad))
"""


def test_warm_simulate_imports_no_sympy_and_derives_nothing(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "modelgen.cli", "simulate", "thesis-3dof", "--manoeuvre", "line"]
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=tmp_path)  # warms the cache
    r = subprocess.run([sys.executable, "-c", PROBE],
                       capture_output=True, text=True, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    line = [x for x in r.stdout.splitlines() if x.startswith("LOADED")][-1]
    assert line == "LOADED ", line
    assert "tracking" in r.stdout.lower() or "rms" in r.stdout.lower() or len(r.stdout) > 200
