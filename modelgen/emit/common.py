"""Emission shared by the planar and the spatial models: CasADi's C with every symbol
prefixed and warning-free, and the jinja2 environment over `templates/`."""
from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import casadi as ca
import jinja2
import numpy as np

from modelgen.emit.precision import as_real, casadi_float, guard
from modelgen.resources import TEMPLATES


_FN_OPEN = re.compile(
    rb"^((?:static |CASADI_SYMBOL_EXPORT )?\w+\*? \w+\((?:const )?casadi_real\*\* arg, "
    rb"casadi_real\*\* res, casadi_int\* iw, casadi_real\* w, int mem\) ?\{)$", re.M)
_RELEASE_OPEN = re.compile(rb"^(CASADI_SYMBOL_EXPORT void \w+_release\(int mem\) \{)$", re.M)


def _silence_unused(src: bytes) -> bytes:
    """Mark CasADi's always-present but often unused parameters as used.

    CasADi's output is not -Wextra clean (unused iw, w, mem); casting them to void
    keeps the generated code warning-free without pragmas that hide other warnings.
    """
    src = _FN_OPEN.sub(rb"\1\n  (void)arg; (void)res; (void)iw; (void)w; (void)mem;", src)
    return _RELEASE_OPEN.sub(rb"\1\n  (void)mem;", src)


def _carray(a, suffix: str = "") -> str:
    """Column-major C initialiser with round-trip precision (repr of a double); suffix
    "f" makes float literals (the nearest float, as the compiler rounds it)."""
    a = np.asarray(a, dtype=float)
    flat = a.flatten(order="F") if a.ndim == 2 else a.ravel()
    bad = np.flatnonzero(~np.isfinite(flat))
    if bad.size:   # repr would write inf / nan, which is not C and not a model
        raise ValueError(f"refusing to write a non-finite constant into C: entry "
                         f"{int(bad[0])} (column-major) of a {a.shape} array is "
                         f"{float(flat[bad[0]])!r} ({bad.size} non-finite entries)")
    return ", ".join(_lit(repr(float(v)), suffix) for v in flat)


def _lit(r: str, suffix: str) -> str:
    if not suffix:
        return r
    return (r if ("." in r or "e" in r) else r + ".") + suffix


def cstring(s: str) -> str:
    """A C string literal of any text: quotes, backslashes and everything outside
    printable ASCII escaped (octal, three digits, so no following character can extend
    the escape). Names from a URDF are arbitrary XML attribute text."""
    out = []
    for b in str(s).encode("utf-8"):
        c = chr(b)
        if c in '"\\?':
            out.append("\\" + c)
        elif 32 <= b < 127:
            out.append(c)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def ctext(s) -> str:
    """Text safe inside a C comment and a Makefile/CMake comment line: one line (runs of
    whitespace, newlines included, become one space), no comment terminator, printable
    ASCII and UTF-8 letters only."""
    s = " ".join(str(s).split())
    s = "".join(c if c.isprintable() else "?" for c in s)
    return s.replace("*/", "* /").replace("/*", "/ *")


def environment(real: str = "double") -> jinja2.Environment:
    """The templates; real "float" writes float literals (carray) for mg_real arrays and
    turns double C into mg_real C inside `{% filter as_real %}`."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["carray"] = (lambda a: _carray(a, "f")) if real == "float" else _carray
    env.filters["as_real"] = as_real(real)
    env.filters["cstring"] = cstring
    env.filters["ctext"] = ctext
    return env


def casadi_sources(m: str, fns, real: str = "double") -> dict[str, bytes]:
    """<m>_casadi.c and .h from CasADi's code generator, internal symbols prefixed <m>_,
    unused parameters marked used (warning-free under -Wextra). real "float": casadi_real
    float, float literals and libm calls, and a guard requiring -DMG_REAL_FLOAT."""
    files: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{m}_casadi", {"with_header": True, "prefix": f"{m}_",
                                              "casadi_real": real})
        for g in fns:
            cg.add(g.fn)
        cg.generate(tmp + os.sep)
        for name in (f"{m}_casadi.c", f"{m}_casadi.h"):
            files[name] = Path(tmp, name).read_bytes()
    files[f"{m}_casadi.c"] = _silence_unused(files[f"{m}_casadi.c"])
    if real == "float":
        for name in (f"{m}_casadi.c", f"{m}_casadi.h"):
            files[name] = casadi_float(files[name], guard(m))
    return files
