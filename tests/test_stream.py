"""`modelgen stream` as a user pipes it: the line manoeuvre's samples in, the same
feedforward out as the whole-manoeuvre runtime computes; bad lines reported by number."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modelgen.description import spec
from modelgen.native import feedforward as ffreg
from modelgen.native.runtime import Runtime
from modelgen.planar import kinematics
from modelgen.studies import manoeuvres

ROOT = Path(__file__).resolve().parent.parent
K = 200


def _stream(args, lines):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "modelgen.cli", "stream", "thesis-3dof", *args],
                          input="".join(lines), capture_output=True, text=True, env=env,
                          timeout=300)


@pytest.mark.parametrize("ff", ["modified-tip", "inner-outer", "rigid"])
def test_stream_equals_the_runtime(ff):
    r = spec.load("thesis-3dof")
    tr = manoeuvres.get("line", r)
    th0 = kinematics.ik(r, tr.p[0], branch=-1)
    lines = [" ".join(repr(float(v)) for v in np.r_[tr.p[k], tr.pd[k], tr.pdd[k]]) + "\n"
             for k in range(K)]
    out = _stream(["--ff", ff, "--theta0", *(repr(float(t)) for t in th0)], ["# a comment\n", "\n", *lines])
    assert out.returncode == 0, out.stderr
    got = np.array([[float(x) for x in ln.split()] for ln in out.stdout.splitlines()])
    assert got.shape == (K, 3 + 3 + 3 + 3)
    values = ffreg.resolve(ff, {})
    c = Runtime(r).simulate((tr.p[:K], tr.pd[:K], tr.pdd[:K]),
                            ff=ffreg.METHODS[ff].c_name("full"), theta0=th0, params=values,
                            loop=False)
    want = np.hstack([c["tau_ff"], c["theta_d"], c["thetad_d"], c["p_ff"]])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_bad_lines_are_reported_by_number_and_skipped():
    good = "0.904 0.668 0 0 0 0 0 0 0\n"
    out = _stream(["--start", "0.904", "0.668", "0"],
                  [good, "1 2 3\n", "1 2 3 4 5 6 7 8 9 10\n", "abc\n", "nan 0 0 0 0 0 0 0 0\n",
                   good])
    assert out.returncode == 1
    assert len(out.stdout.splitlines()) == 2
    err = out.stderr
    assert "line 2: expected 9 numbers (p, pd, pdd), got 3" in err
    assert "line 3: expected 9 numbers (p, pd, pdd), got 10" in err
    assert "line 4:" in err and "not a number" in err
    assert "line 5: non-finite input" in err


def test_the_stream_filter_reads_damping_and_refuses_the_old_key_d():
    """The filter's keys are mg_ff_args' fields: `damping=` sets the elastic damping (the
    output equals the runtime's with that damping, and differs from the default's); the
    former key `d=` is refused (exit 2) with its new name."""
    from modelgen.studies.stream import build_stream
    r = spec.load("thesis-3dof")
    tr = manoeuvres.get("line", r)
    th0 = kinematics.ik(r, tr.p[0], branch=-1)
    k = 40
    lines = "".join(" ".join(repr(float(v)) for v in np.r_[tr.p[i], tr.pd[i], tr.pdd[i]]) + "\n"
                    for i in range(k))
    exe = str(build_stream(r))
    th = "theta0=" + ",".join(repr(float(t)) for t in th0)
    bad = subprocess.run([exe, "modified-tip", "d=0.2", th], input=lines, capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "the key d is renamed damping" in bad.stderr
    out = subprocess.run([exe, "modified-tip", "damping=0.2", th], input=lines,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    got = np.array([[float(x) for x in ln.split()] for ln in out.stdout.splitlines()])[:, :3]
    c = {d: Runtime(r).simulate((tr.p[:k], tr.pd[:k], tr.pdd[:k]), ff="modified-tip",
                                theta0=th0, params=ffreg.resolve("modified-tip", {"damping": d}),
                                loop=False)["tau_ff"] for d in (0.2, 0.03)}
    np.testing.assert_allclose(got, c[0.2], rtol=1e-13, atol=1e-13)
    assert np.abs(c[0.2] - c[0.03]).max() > 1e-6


def test_format_prints_plus_zero():
    """At rest at --start the third joint's torque is -0.0 in the C: the filter prints 0
    (mg_stream.c adds +0.0), every other number as before (%.17g)."""
    good = "0.904 0.668 0 0 0 0 0 0 0\n"
    out = _stream(["--start", "0.904", "0.668", "0"], [good])
    assert out.returncode == 0, out.stderr
    tok = out.stdout.split()
    assert len(tok) == 12 and "-0" not in tok, out.stdout
    assert tok[:3] == ["0", "0", "0"] and float(tok[4]) < 0     # real signs stay
