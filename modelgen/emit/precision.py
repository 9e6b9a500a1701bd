"""The real type of generated code: `double` (default) or `float`.

Float output is the double output made single precision by deterministic text
transforms, applied outside comments, string and character literals:

- CasADi's C (`casadi_real` float): every floating literal gets the `f` suffix and every
  libm call its float version (sin -> sinf ...), so nothing is evaluated in double by
  accident (the code is -Wdouble-promotion -Wfloat-conversion clean);
- runtime-style C (the self-tests, inside the templates' `{% filter as_real %}`):
  `double` -> `mg_real`, literals -> `MG_R(x)`, libm calls -> the `mg_` wrappers of
  runtime_c/mg_model.h, DBL_EPSILON -> MG_EPS; what else differs in a float self-test
  (steps, fixed tolerances) is in `selftest_context`, which the templates read.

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


# The self-tests' precision-dependent choices, read by the templates (selftest.c.j2,
# rigid_selftest.c.j2 and fd_selftest.c.j2 they include; `real` is in their context). A
# template is written in double C inside `{% filter as_real %}` (to_mg_real for float,
# nothing for double); the numbers below are what differs beyond the arithmetic type.
#
# Fixed tolerances and finite-difference steps are tuned for double: in float, a fixed
# tolerance X becomes X * (FLT_EPSILON / DBL_EPSILON) (`tol`), and the step h (1e-6) and
# its bound on omega h (1e-4) grow by (FLT_EPSILON / DBL_EPSILON)^(1/3) = 815, which keeps
# the balance of truncation (~h^2) against rounding (~u/h) of the double choice.
#
# The rigid self-test's central-difference checks (h against the Lagrangian identity, J
# against the pose) use the same step h and a fixed tolerance 1e-7. Their error is
# truncation ~ h^2 plus rounding ~ u / h; with h scaled by r^(1/3), r = FLT_EPSILON /
# DBL_EPSILON = 2^29, both terms grow by r^(2/3) = 2^(58/3) = 6.6e5, and so does the
# tolerance (`tol_fd`: 1e-7 -> 0.066 of the terms' size). Its "not zero" guards (`tiny`,
# 1e-300) are 1e-30 in float, where 1e-300 is 0.
_U_RATIO = "(MG_EPS / 2.220446049250313e-16)"
_R23 = "6.6e5"


def selftest_context(real: str) -> dict:
    """The template variables of the self-tests for `real` ("double" or "float")."""
    if real not in REALS:
        raise ValueError(f"--real {real}: choose from {', '.join(REALS)}")
    if real == "double":
        return dict(fd_h="1e-6", fd_wh="1e-4", fd_trunc="1.7e-9", tiny="1e-300",
                    print_cast="", u_name="DBL_EPSILON",
                    tol=lambda x: x, tol_fd=lambda x: x)
    # (8e-2)^2 / 6 = 1.1e-3: the truncation bound that the longer step allows
    return dict(fd_h="8e-4", fd_wh="8e-2", fd_trunc="1.1e-3", tiny="1e-30",
                print_cast="(double)", u_name="MG_EPS = FLT_EPSILON",
                tol=lambda x: f"{x} * {_U_RATIO}", tol_fd=lambda x: f"{x} * {_R23}")


def as_real(real: str):
    """The `as_real` filter of the templates: double C as it is, or in mg_real."""
    return to_mg_real if real == "float" else (lambda s: s)
