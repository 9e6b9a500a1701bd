"""The real type of generated code: `double` (default) or `float`.

Float output is the double output made single precision by deterministic text
transforms, applied outside comments, string and character literals:

- CasADi's C (`casadi_real` float): every floating literal gets the `f` suffix and every
  libm call its float version (sin -> sinf ...), so nothing is evaluated in double by
  accident (the code is -Wdouble-promotion -Wfloat-conversion clean);
- runtime-style C (the self-test): `double` -> `mg_real`, literals -> `MG_R(x)`, libm
  calls -> the `mg_` wrappers of runtime_c/mg_model.h, DBL_EPSILON -> MG_EPS.

A float folder's headers refuse to compile without -DMG_REAL_FLOAT (its Makefile and
CMakeLists pass it), so a float model cannot be linked against double runtimes.
"""
from __future__ import annotations

import re

REALS = ("double", "float")

_FLOAT_LIT = re.compile(
    r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")
_LIBM = ("sqrt", "fabs", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh",
         "cosh", "tanh", "asinh", "acosh", "atanh", "exp", "expm1", "log", "log1p", "log10",
         "pow", "floor", "ceil", "fmax", "fmin", "fmod", "erf", "erfc", "cbrt", "hypot",
         "copysign", "round", "trunc", "ldexp", "frexp")
_LIBM_CALL = re.compile(r"(?<![\w.>])(" + "|".join(_LIBM) + r")(?=\s*\()")
_MG_WRAPPED = ("sqrt", "fabs", "sin", "cos", "tan", "atan2", "exp", "log", "pow", "floor",
               "ceil", "fmax", "fmin", "ldexp", "frexp", "isfinite")
_MG_CALL = re.compile(r"(?<![\w.>])(" + "|".join(_MG_WRAPPED) + r")(?=\s*\()")


def _split(src: str):
    """(is_code, text) pieces of C source: comments, string/char literals and #include
    lines are not code."""
    out, buf, i, n = [], [], 0, len(src)

    def flush():
        if buf:
            out.append((True, "".join(buf)))
            buf.clear()
    while i < n:
        if src.startswith("/*", i):
            j = src.index("*/", i) + 2
        elif src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
        elif src[i] in "\"'":
            q, j = src[i], i + 1
            while src[j] != q:
                j += 2 if src[j] == "\\" else 1
            j += 1
        elif src.startswith("#include", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
        else:
            buf.append(src[i])
            i += 1
            continue
        flush()
        out.append((False, src[i:j]))
        i = j
    flush()
    return out


def _code_map(src: str, fn) -> str:
    return "".join(fn(t) if code else t for code, t in _split(src))


def casadi_float(src: bytes, guard: str) -> bytes:
    """CasADi's C generated with casadi_real float, made single precision throughout."""
    def fix(t: str) -> str:
        t = _FLOAT_LIT.sub(lambda m: m.group(1) + "f", t)
        return _LIBM_CALL.sub(lambda m: m.group(1) + "f", t)
    text = _code_map(src.decode(), fix)
    return (guard + text).encode()


def guard(m: str) -> str:
    """C lines that stop a float model from being compiled as double."""
    return (f"/* {m}: generated with --real float (mg_real is float) */\n"
            "#ifndef MG_REAL_FLOAT\n"
            f"#error \"{m} was generated with --real float: compile with -DMG_REAL_FLOAT\"\n"
            "#endif\n")


def to_mg_real(src: str) -> str:
    """Runtime-style C in double -> the same C in mg_real (MG_R literals, mg_ math)."""
    def fix(t: str) -> str:
        t = re.sub(r"\bdouble\b", "mg_real", t)
        t = re.sub(r"\bDBL_EPSILON\b", "MG_EPS", t)
        t = re.sub(r"\bDBL_MAX\b", "MG_REAL_MAX", t)
        t = re.sub(r"\bHUGE_VAL\b", "HUGE_VALF", t)
        t = re.sub(r"(?<![\w.>])cbrt(?=\s*\()", "cbrtf", t)
        t = _MG_CALL.sub(lambda m: "mg_" + m.group(1), t)
        return _FLOAT_LIT.sub(lambda m: "MG_R(" + m.group(1) + ")", t)
    return _code_map(src, fix)


# The self-test's fixed tolerances and finite-difference steps are tuned for double: in
# float, a fixed tolerance X becomes X * (FLT_EPSILON / DBL_EPSILON), and the step h
# (1e-6) and its bound on omega h (1e-4) grow by (FLT_EPSILON / DBL_EPSILON)^(1/3) = 815,
# which keeps the balance of truncation (~h^2) against rounding (~u/h) of the double
# choice.
_U_RATIO = "(MG_EPS / MG_R(2.220446049250313e-16))"
_FIXED_TOL = re.compile(r"(report\(\"[^\"]*\", \w+, )MG_R\(([0-9.eE+-]+)\)\)")


def selftest_float(src: str) -> str:
    """The rendered double self-test, in float: arithmetic in mg_real with u = MG_EPS."""
    t = to_mg_real(src)
    t, n = _FIXED_TOL.subn(lambda m: f"{m.group(1)}MG_R({m.group(2)}) * {_U_RATIO})", t)
    t = t.replace('"FAIL", err, tol);', '"FAIL", (double)err, (double)tol);')
    t = t.replace("h = MG_R(1e-6)", "h = MG_R(8e-4)").replace('h <= 1e-6"', 'h <= 8e-4"')
    t = t.replace("wh > MG_R(1e-4)", "wh > MG_R(8e-2)").replace(
        "h *= MG_R(1e-4) / wh", "h *= MG_R(8e-2) / wh")
    return t


# The rigid self-test's central-difference checks (h against the Lagrangian identity, J
# against the pose) use a fixed step eps = 1e-6 and a fixed tolerance 1e-7. Their error is
# truncation ~ eps^2 plus rounding ~ u / eps; with eps scaled by r^(1/3), r = FLT_EPSILON /
# DBL_EPSILON = 2^29, both terms grow by r^(2/3) = 2^(58/3) = 6.6e5, and so does the
# tolerance (1e-7 -> 0.066 of the terms' size). Every other fixed tolerance is a sum of
# roundings and scales by r (as in the planar self-test).
_R23 = "MG_R(6.6e5)"
_FD_REPORT = re.compile(r"(report\(\"[^\"]*\", (?:eH|eJl|eJa), MG_R\([0-9.eE+-]+\)) \* "
                        + re.escape(_U_RATIO) + r"\)")


def rigid_selftest_float(src: str) -> str:
    """The rendered double rigid self-test (templates/rigid_selftest.c.j2), in float."""
    t = selftest_float(src)
    t, n_fd = _FD_REPORT.subn(lambda m: f"{m.group(1)} * {_R23})", t)
    t = t.replace("eps = MG_R(1e-6);", "eps = MG_R(8e-4);")
    t = t.replace("MG_R(1e-300)", "MG_R(1e-30)")   # "not zero" guards: 1e-300 is 0 in float
    # mass_s, nle_s at s = 1: bit-identical in double, but in float a constant CasADi folded
    # in double (m c) is rounded once where the scaled graph rounds m, c and s m c: a few
    # u per term, carried through the n bodies' sums like the nominal one (checks.spatial
    # SCALED_ULPS): 16 n u of the terms' size
    old = 'report("mass_s, nle_s at s = 1 equal mass, nle exactly", eS1, 0);'
    assert old in t, "rigid self-test template changed"
    t = t.replace(old, 'report("mass_s, nle_s at s = 1 = mass, nle (16 n u rel.)", eS1, '
                       '16 * N * MG_EPS);')
    assert n_fd == 3 and "eps = MG_R(8e-4);" in t, "rigid self-test template changed"
    return t
