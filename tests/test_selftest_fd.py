"""The generated self-test's forward-dynamics checks (templates/fd_selftest.c.j2, included
by selftest.c.j2 and rigid_selftest.c.j2): they pass on the correct planar, URDF and
float models, and each one fails when one output of fd or fd_derivs is corrupted.

A corruption wraps the descriptor's fd or fd_derivs in <m>_model.c by a function that
calls the generated one and then changes one output; only <m>_model.c is recompiled."""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from modelgen.native.build import STRICT

CHECKS = {"res": "fd: M qdd + c - B tau = 0", "same": "fd_derivs qdd = fd qdd",
          "dq": "fd_derivs d/dq against", "dqd": "fd_derivs d/dqd against",
          "dtau": "fd_derivs d/dtau against"}
FLAGS = " ".join(STRICT + ["-O1"])


def _generate(tmp: Path, robot: str, real: str = "double") -> Path:
    d = tmp / f"{robot}-{real}"
    subprocess.run(["modelgen", "generate", robot, "--out", str(d), "--real", real],
                   check=True, capture_output=True)
    subprocess.run(["make", "-s", f"CFLAGS={FLAGS}"], cwd=d, check=True, capture_output=True)
    return d


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sfd")
    return {key: _generate(tmp, *key) for key in
            (("thesis-3dof", "double"), ("dd-arm", "double"), ("thesis-3dof", "float"))}


def _check(d: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-s", f"CFLAGS={FLAGS}", "check"], cwd=d,
                          capture_output=True, text=True, timeout=300)


def _status(out: str) -> dict:
    """check key -> 'ok', 'FAIL' or 'skipped' from the self-test's output."""
    st = {}
    for key, name in CHECKS.items():
        m = re.search("^" + re.escape(name) + r".*?\s(ok|FAIL|skipped)\s", out, re.M)
        st[key] = m.group(1) if m else None
    return st


def _corrupt(src: Path, dst: Path, slot: str, body: str) -> Path:
    """A copy of the built folder whose descriptor's `slot` runs `body` after the
    generated function (res, the outputs; r, its status)."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, symlinks=True)
    mc = next(dst.glob("*_model.c"))
    m = mc.name[:-len("_model.c")]
    text = mc.read_text()
    eval_ = f".eval = {m}_{slot},"
    assert text.count(eval_) == 1
    wrapper = (f"static int h9_bad(const mg_real **arg, mg_real **res, mg_int *iw, mg_real *w,"
               f" int mem) {{\n  int r = {m}_{slot}(arg, res, iw, w, mem);\n  {body}\n"
               "  return r;\n}\n\n")
    # before the descriptor, after every definition
    at = text.rindex("\n", 0, text.index(f"{m}_model = {{")) + 1
    text = text[:at] + wrapper + text[at:]
    mc.write_text(text.replace(eval_, ".eval = h9_bad,"))
    return dst


def _out(r):
    return r.stdout + r.stderr


@pytest.mark.parametrize("key", [("thesis-3dof", "double"), ("dd-arm", "double"),
                                 ("thesis-3dof", "float")], ids=lambda k: "-".join(k))
def test_fd_checks_pass_on_the_correct_model(folders, key):
    r = _check(folders[key])
    assert r.returncode == 0, _out(r)
    assert r.stderr == ""
    st = _status(r.stdout)
    assert st["res"] == "ok" and st["same"] == "ok", r.stdout
    if key[1] == "double":
        # double: every sample is compared (n u kappa_1(M) <= 1e-3)
        assert all(v == "ok" for v in st.values()), r.stdout
        assert "samples not compared" not in r.stdout
    else:
        # float: thesis-3dof's M has kappa_1 > 1e5, n u kappa_1 > 1e-3: the Jacobians
        # are reported skipped (not failed) with the reason
        assert all(st[k] in ("ok", "skipped") for k in ("dq", "dqd", "dtau")), r.stdout
    assert re.search(r"^\d+ passed, 0 failed$", r.stdout, re.M), r.stdout


# slot, C statement after the generated function, the check that must fail, the checks
# that must stay ok (the corruption is seen where it should be and nowhere else)
CASES = {
    "fd-sign-flip": ("fd", "res[0][0] = -res[0][0];", "res", ()),
    "fd-rel-1e-9": ("fd", "res[0][1] *= 1 + 1e-9;", "res", ()),
    "fd_derivs-qdd": ("fd_derivs", "if (res[0]) res[0][0] *= 1 + 1e-9;", "same",
                      ("res", "dq", "dqd", "dtau")),
    "fd_derivs-dq": ("fd_derivs", "if (res[1]) res[1][{i}] += 1e-5 * {big};", "dq",
                     ("res", "same", "dqd", "dtau")),
    "fd_derivs-dqd": ("fd_derivs", "if (res[2]) res[2][{i}] += 1e-5 * {big};", "dqd",
                      ("res", "same", "dq", "dtau")),
    "fd_derivs-dtau": ("fd_derivs", "if (res[3]) res[3][{i}] += 1e-5 * {big};", "dtau",
                       ("res", "same", "dq", "dqd")),
}


def _largest(k: int, n: int) -> str:
    """C expression: the largest |entry| of output k (n entries), and its index as {i}."""
    return (f"mg_real b = 0; int i, j = 0; for (i = 0; i < {n}; ++i) "
            f"if ((res[{k}][i] < 0 ? -res[{k}][i] : res[{k}][i]) > b) "
            f"{{ b = res[{k}][i] < 0 ? -res[{k}][i] : res[{k}][i]; j = i; }}")


@pytest.mark.parametrize("robot", ["thesis-3dof", "dd-arm"])
@pytest.mark.parametrize("case", list(CASES))
def test_each_fd_check_fails_on_a_corrupted_output(folders, tmp_path, robot, case):
    slot, stmt, fails, stays = CASES[case]
    n, nu = (7, 3) if robot == "thesis-3dof" else (3, 3)
    if "{i}" in stmt:
        k = int(stmt[stmt.index("res[") + 4])
        size = n * (nu if k == 3 else n)
        stmt = ("if (res[%d]) { %s; res[%d][j] += (mg_real)1e-5 * b; }"
                % (k, _largest(k, size), k))
    d = _corrupt(folders[(robot, "double")], tmp_path / "bad", slot, stmt)
    r = _check(d)
    assert r.returncode != 0, _out(r)
    st = _status(r.stdout)
    assert st[fails] == "FAIL", r.stdout
    for k in stays:
        assert st[k] == "ok", (k, r.stdout)


def test_float_selftest_catches_a_sign_flip_in_fd(folders, tmp_path):
    d = _corrupt(folders[("thesis-3dof", "float")], tmp_path / "badf", "fd",
                 "res[0][0] = -res[0][0];")
    r = _check(d)
    assert r.returncode != 0 and _status(r.stdout)["res"] == "FAIL", r.stdout


def test_null_fd_derivs_is_skipped_not_failed(folders, tmp_path):
    """fd_derivs' eval NULL (as in folders generated before every planar model had it):
    the self-test prints the fd_derivs checks as skipped and still passes."""
    src = folders[("thesis-3dof", "double")]
    d = tmp_path / "null"
    shutil.copytree(src, d, symlinks=True)
    mc = d / "thesis_3dof_model.c"
    text = mc.read_text()
    eval_ = ".eval = thesis_3dof_fd_derivs,"
    assert text.count(eval_) == 1
    mc.write_text(text.replace(eval_, ".eval = 0,"))
    r = _check(d)
    assert r.returncode == 0, _out(r)
    st = _status(r.stdout)
    assert st == {"res": "ok", "same": "skipped", "dq": "skipped", "dqd": "skipped",
                  "dtau": "skipped"}, r.stdout
    assert re.search(r"^\d+ passed, 0 failed$", r.stdout, re.M)
