"""--real float: the generated C is single precision throughout (float literals and libm
calls, no promotion to double: -Wdouble-promotion -Wfloat-conversion clean with every
runtime), refuses to build as double, and agrees with CasADi's double evaluation and with
the x86-64 double runs within tolerances derived from float's unit round-off."""
import re
import subprocess

import numpy as np
import pytest

from modelgen.checks import precision
from modelgen.description.spec import load
from modelgen.emit import planar
from modelgen.emit.precision import _FLOAT_LIT, _split
from modelgen.native.build import STRICT, compiler
from modelgen.native.runtime import SOURCES
from modelgen.resources import RUNTIME

ROBOT = load("thesis-3dof")
U = 2.0 ** -24


@pytest.fixture(scope="module")
def float_files():
    return planar.render(ROBOT, real="float")


def _code(text):
    return "".join(t for code, t in _split(text) if code)


def test_float_casadi_has_no_double_literal_or_call(float_files):
    m = ROBOT.cname
    src = float_files[f"{m}_casadi.c"].decode()
    assert "#define casadi_real float" in src and "#error" in src
    code = _code(src)
    # _FLOAT_LIT matches unsuffixed floating literals only: none left, in the CasADi code
    # and in the descriptor's constants (K, D, armature)
    assert not _FLOAT_LIT.findall(code), _FLOAT_LIT.findall(code)[:5]
    assert re.search(r"\d\.\d*(e[+-]?\d+)?f", code)
    assert not re.search(r"(?<![\w.])(sin|cos|sqrt|fabs|exp|pow|tan|atan2|fmax|fmin)\(", code)
    model_c = _code(float_files[f"{m}_model.c"].decode())
    assert "_K[" in model_c and not _FLOAT_LIT.findall(model_c), _FLOAT_LIT.findall(model_c)[:5]
    dbl = planar.render(ROBOT)[f"{m}_casadi.c"].decode()
    assert "#define casadi_real double" in dbl and "MG_REAL_FLOAT" not in dbl


def test_float_selftest_is_mg_real_throughout_with_the_float_choices(float_files):
    """The self-test template is precision-aware: in float its code has no double (but
    the two casts that print in double), no unwrapped literal and no libm call outside
    the mg_ wrappers, and it takes the float step and tolerances of selftest_context
    (nothing is rewritten after rendering)."""
    from modelgen.emit.precision import selftest_context
    code = _code(float_files[f"{ROBOT.cname}_selftest.c"].decode())
    assert re.findall(r"\bdouble\b", code) == ["double"] * 2
    assert code.count("(double)err, (double)tol") == 1
    bare = _FLOAT_LIT.findall(re.sub(r"MG_R\([^)]*\)", "", code))
    assert not bare, f"floating literals outside MG_R(): {bare[:5]}"
    assert not re.search(r"(?<![\w.])(sin|cos|sqrt|fabs|exp|atan2|pow)\(", code)
    ctx = selftest_context("float")
    assert f"h = MG_R({ctx['fd_h']})" in code and f"wh > MG_R({ctx['fd_wh']})" in code
    assert "MG_R(1e-12) * (MG_EPS / MG_R(2.220446049250313e-16))" in code
    with pytest.raises(ValueError, match="--real"):
        selftest_context("half")


def test_float_build_warning_free_and_guarded(tmp_path, float_files):
    d = tmp_path / "gen"
    d.mkdir()
    for k, v in float_files.items():
        (d / k).write_bytes(v)
    m = ROBOT.cname
    srcs = [str(RUNTIME / s) for s in SOURCES] + [str(d / f"{m}_casadi.c"), str(d / f"{m}_model.c")]
    flags = [*STRICT, "-O2", "-DMG_REAL_FLOAT", "-Wdouble-promotion", "-Wfloat-conversion"]
    for s in srcs:
        r = subprocess.run([compiler(), *flags, "-I", str(d), "-I", str(RUNTIME), "-c", s, "-o",
                            str(tmp_path / "x.o")], capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, (s, r.stderr)
    # without -DMG_REAL_FLOAT the float model refuses to compile (no silent ABI mismatch)
    r = subprocess.run([compiler(), *STRICT, "-I", str(d), "-c", str(d / f"{m}_model.c"), "-o",
                        str(tmp_path / "y.o")], capture_output=True, text=True)
    assert r.returncode != 0 and "compile with -DMG_REAL_FLOAT" in r.stderr


def test_float_check_passes_and_detects_errors(tmp_path):
    res = precision.run_float(ROBOT, n_samples=4)
    assert all(r.ok for r in res), [(r.name, r.worst, r.tol, r.detail) for r in res]
    assert res[0].worst > 0            # float really differs from double
    # the comparison fails for an error of 1e-3 relative (far above 2 u S_k
    # at these samples): the check can fail
    from modelgen.emit import folder
    from modelgen.native.build import build_shared
    from modelgen.native.cabi import CModel
    from modelgen.checks.harness import samples
    gen = tmp_path / "f"
    folder.write(planar.render(ROBOT, real="float"), gen)
    cm = CModel(build_shared(gen, ROBOT, tmp_path / "l.so", extra=precision.FLOAT_FLAGS),
                ROBOT, real="float")
    pts = list(samples(ROBOT, 2, 1))
    q = pts[0][0]
    assert cm.call("mass", q).dtype == np.float32
    Q = np.array([p[0] for p in pts])
    np.testing.assert_array_equal(cm.batch("fk", Q)[1], cm.call("fk", Q[1]))
    good = precision.check_float_vs_double(cm, ROBOT, pts)
    assert good.ok
    call = cm.call
    cm.call = lambda slot, *a: (lambda o: tuple(x * (1 + 1e-3) for x in o) if isinstance(o, tuple)
                                else o * (1 + 1e-3))(call(slot, *a))
    bad = precision.check_float_vs_double(cm, ROBOT, pts)
    assert not bad.ok and bad.n_failed > 0


def test_float_line_manoeuvre_matches_double():
    """The float build (x86-64, native) along the first 0.1 s of the line manoeuvre, in the
    closed loop, against the double runtime. tau_ff = M(q) qdd + ... from linear solves
    with the mass matrix: its error is bounded by 16 n_q u cond(M) max|tau_ff| (cond of M
    at the start, the worst along this short segment within a factor 2 - checked)."""
    pytest.importorskip("casadi")
    from modelgen.embedded import harness as H
    from modelgen.planar.functions import functions
    case = H.line_case(ROBOT, "modified-tip", n=100)
    mass = next(g.fn for g in functions(ROBOT) if g.slot == "mass")
    cond = max(np.linalg.cond(np.array(mass(np.concatenate([th, np.zeros(ROBOT.n_elastic)]))))
               for th in [case.theta0])
    ref = H.reference(case)
    run = H.run(case, H.TARGETS["x86-64-float"], H.workdir("test-precision-x86"))
    c = H.compare(case, ref, run)
    assert 0 < c["tau_ff_max_rel"] <= 2 * 16 * ROBOT.n_q * U * cond, (c, cond)
    # the tip errors of the loop: float within 1 % of double (the float build's target)
    assert max(c["L2_rel_diff"]) <= 0.01, c


# ------------------------------------------------------------------ rigid URDF arms

def load_arm(name):
    from modelgen.description import formats
    return formats.find(name).load(name)


def _arm(name):
    """A bundled arm; ur5 comes from example-robot-data (skipped without it)."""
    from modelgen.description.spec import SpecError
    try:
        return load_arm(name)
    except SpecError as e:
        pytest.skip(f"{name}: example-robot-data is not installed ({e})")


@pytest.mark.parametrize("name", ["dd-arm", "ur5"])
def test_arm_float_generate_make_check_and_check(tmp_path, name):
    """A URDF arm in float: the folder is float throughout (-Wdouble-promotion
    -Wfloat-conversion clean with mg_ctl.c, the URDF control loops), its `make check`
    passes with the precision-derived tolerances, and `modelgen check --real float`
    agrees with CasADi double within 2 u S_k (precision.rounding_scale)."""
    from modelgen import cli
    arm = _arm(name)
    d = tmp_path / "gen"
    assert cli.main(["generate", name, "--out", str(d), "--real", "float"]) == 0
    m = arm.cname
    code = _code((d / f"{m}_casadi.c").read_text())
    assert not _FLOAT_LIT.findall(code) and "#define casadi_real float" in code
    sel = (d / f"{m}_selftest.c").read_text()
    assert "double" not in _code(sel).replace("(double)err, (double)tol", "")
    for c in sorted(d.glob("*.c")):
        r = subprocess.run([compiler(), *STRICT, *precision.FLOAT_FLAGS, "-I", str(d), "-c",
                            str(c), "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, (c.name, r.stderr)
    assert "mg_ctl.c" in [c.name for c in d.glob("*.c")]
    r = subprocess.run(["make", "-s", "check"], cwd=d, capture_output=True, text=True)
    assert r.returncode == 0 and "17 passed, 0 failed" in r.stdout, r.stdout + r.stderr
    # the precision-derived tolerances are what the float self-test applies
    assert re.search(r"J linear rows .* tolerance 0\.066\)", r.stdout), r.stdout
    assert "h <= 8e-4" in r.stdout and "16 n u rel." in r.stdout
    res = precision.run_float(arm, d, n_samples=4)
    assert all(x.ok for x in res), [(x.name, x.worst, x.tol, x.detail) for x in res]
    assert 0 < res[0].worst <= res[0].tol <= 16 * arm.n * U * 1e4


def test_arm_float_check_catches_corruption(tmp_path):
    """A float model off by 1e-3 relative (outputs scaled) fails the comparison, and so
    does a folder whose CasADi C has one constant changed by 1 %."""
    from modelgen.checks.spatial import samples as arm_samples
    from modelgen.emit import folder, spatial
    from modelgen.native.build import build_shared
    from modelgen.native.cabi import RigidCModel
    arm = load_arm("dd-arm")
    gen = tmp_path / "f"
    folder.write(spatial.render(arm, real="float"), gen)
    cm = RigidCModel(build_shared(gen, arm, tmp_path / "l.so", extra=precision.FLOAT_FLAGS),
                     arm, real="float")
    assert cm.call("mass", np.zeros(arm.n)).dtype == np.float32
    pts = list(arm_samples(arm, 3, 1))
    assert precision.check_arm_float_vs_double(cm, arm, pts).ok
    call = cm.call
    cm.call = lambda slot, *a: (lambda o: tuple(x * (1 + 1e-3) for x in o) if isinstance(o, tuple)
                                else o * (1 + 1e-3))(call(slot, *a))
    bad = precision.check_arm_float_vs_double(cm, arm, pts)
    assert not bad.ok and bad.n_failed > 0
    # one literal of the generated mass matrix 1 % off
    src = (gen / f"{arm.cname}_casadi.c").read_text()
    start = src.index(f"{arm.cname}_mass")
    lit = re.compile(r"(\d\.\d{3,}e[+-]\d+)f").search(src, start)
    src = src[:lit.start()] + repr(float(lit.group(1)) * 1.01) + "f" + src[lit.end():]
    (gen / f"{arm.cname}_casadi.c").write_text(src)
    res = precision.run_float(arm, gen, n_samples=3)
    assert not res[0].ok and res[0].n_failed > 0


def test_inner_outer_refuses_at_init_in_float(tmp_path):
    """The SDRE inner-outer inverse has no reliable digit in float (runtime_c/mg_mtip.h,
    docs/embedded.md): its float build refuses at init with MG_E_PRECISION, full and
    modal, instead of failing at the first step; mg_status_str names the status."""
    import dataclasses
    from modelgen.embedded import harness as H
    case = H.line_case(ROBOT, "inner-outer", n=3)
    for method in (case.method, case.method + "-modal"):
        with pytest.raises(H.Refused, match="MG_E_PRECISION"):
            H.run(dataclasses.replace(case, method=method), H.TARGETS["x86-64-float"],
                  tmp_path / method)
    src = tmp_path / "s.c"
    src.write_text('#include <stdio.h>\n#include "mg_status.h"\n'
                   'int main(void) { printf("%d %s\\n", MG_E_PRECISION, '
                   'mg_status_str(MG_E_PRECISION)); return 0; }\n')
    exe = tmp_path / "s"
    r = subprocess.run([compiler(), *STRICT, "-DMG_REAL_FLOAT", "-I", str(RUNTIME), "-o",
                        str(exe), str(src), str(RUNTIME / "mg_linalg.c"), "-lm"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True).stdout
    assert out == f"{H.MG_E_PRECISION} not accurate in float: build with double\n"


# ------------------------------------------- tolerance from a running error analysis

@pytest.mark.parametrize("name", ["single-link", "clamped-beam"])
def test_float_check_passes_on_cancelling_outputs(name):
    """single-link's rigid Jdot qd vanishes identically (terms of size |qd|^2 cancel: ~1e-16
    in double, ~1e-7 in float) and clamped-beam's bundle has small outputs made of large
    terms: a tolerance relative to |f| fails them, the running-error bound 2 u S_k (S_k the
    size of the rounded terms) does not, and the self-test's summary is its real worst."""
    robot = load(name)
    res = precision.run_float(robot, n_samples=4)
    assert all(r.ok for r in res), [(r.name, r.worst, r.tol, r.detail) for r in res]
    assert 0 < res[0].worst <= res[0].tol == 2 * U
    st = res[1]
    assert 0 < st.worst <= st.tol and re.search(r"^\d+ passed, 0 failed; worst: ", st.detail)


def test_rounding_scale_is_the_size_of_the_rounded_terms():
    """S_k against hand-derived sums: f = (x + z)(x - z) + z^2 equals x^2 but is computed
    by cancellation, with z = 1e3 S must carry z^2, not |f|; libm calls count 2 u, exact
    operations 0, a literal inexact in float u |c|."""
    import casadi as ca
    x, y, z = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("z")
    f = ca.Function("f", [x, y, z], [(x + z) * (x - z) + z * z, ca.sin(x) * 3.0 * y,
                                     -ca.fabs(x)])
    S = precision.rounding_scale(f)
    xv, yv, zv = 0.7, -1.3, 1e3
    s0, s1, s2 = (float(v) for v in S(xv, yv, zv))
    # a = x + z, b = x - z (1 rounding each) reach a b through |b|, |a|; a b, z^2 and
    # the sum round once each: S = 3 |a b| + z^2 + |f|
    a, b = xv + zv, xv - zv
    assert s0 == pytest.approx(3 * abs(a * b) + zv ** 2 + abs(a * b + zv ** 2), rel=1e-12)
    assert s0 > 1e6 * abs(xv ** 2)          # the terms' size, not the result's
    # sin (libm: 2) reaches sin(x) 3 y with factor 3 |y|; 3.0 is exact; two products
    sv = abs(np.sin(xv))
    assert s1 == pytest.approx(2 * sv * 3 * abs(yv) + 2 * 3 * sv * abs(yv), rel=1e-12)
    assert s2 == 0.0                        # fabs and negation are exact
    # 0.1 x: the literal's rounding |x| |0.1| plus the product's |0.1 x|
    g = ca.Function("g", [x], [0.1 * x])
    assert float(precision.rounding_scale(g)(2.0)) == pytest.approx(0.2 + 0.2, rel=1e-12)


def test_float_selftest_summary_reports_its_worst(tmp_path):
    """The self-test's result is its worst error/tolerance line, not its last line; a
    FAIL line fails it."""
    robot = load("single-link")
    gen = tmp_path / "g"
    from modelgen.emit import folder
    folder.write(planar.render(robot, real="float"), gen)
    res = precision.check_float_selftest(gen, robot, tmp_path)
    out = subprocess.run([str(tmp_path / f"{robot.cname}_selftest_float")],
                         capture_output=True, text=True).stdout
    pairs = [(float(e), float(t)) for e, t in
             re.findall(r"\s(?:ok|FAIL)\s+\(error (\S+), tolerance (\S+)\)", out)]
    assert len(pairs) >= 10 and res.ok
    ratio = max(e / t for e, t in pairs if e > 0)
    assert res.worst / res.tol == pytest.approx(ratio) and res.worst > 0
    # the same folder with a self-test that reports one failure
    src = gen / f"{robot.cname}_selftest.c"
    text = src.read_text()
    assert "every call returned 0" in text
    fake = tmp_path / "fake"
    fake.mkdir()
    for f in gen.iterdir():
        (fake / f.name).write_bytes(f.read_bytes())
    (fake / src.name).write_text(
        '#include <stdio.h>\nint main(void) {\n'
        '  printf("a  ok    (error 1e-05, tolerance 0.001)\\n");\n'
        '  printf("b  FAIL  (error 0.5, tolerance 0.1)\\n");\n'
        '  printf("1 passed, 1 failed\\n");\n  return 1;\n}\n')
    bad = precision.check_float_selftest(fake, robot, tmp_path)
    assert not bad.ok and bad.n_failed == 1 and (bad.worst, bad.tol) == (0.5, 0.1)
