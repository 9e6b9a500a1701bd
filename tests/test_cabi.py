"""The Python<->C interface has one source of truth: the headers.

Every ctypes mirror in modelgen.native.cabi (LAYOUTS) is compared, field by field, with
sizeof/offsetof printed by a C program compiled from runtime_c's headers; the status
names come from mg_status_str; the feedforward registry's methods are the C table's rows.
"""
import ctypes
import subprocess

import pytest

from modelgen.description import spec
from modelgen.native import feedforward as ffreg
from modelgen.native.build import STRICT
from modelgen.native.cabi import LAYOUTS, status_names
from modelgen.native.runtime import Runtime
from modelgen.resources import RUNTIME


def _c_layouts(cc, tmp_path):
    headers = sorted({h for _, h in LAYOUTS.values()})
    lines = ["#include <stddef.h>", "#include <stdio.h>"]
    lines += [f'#include "{h}"' for h in headers]
    lines += ["int main(void) {"]
    for cname, (py, _) in LAYOUTS.items():
        lines.append(f'    printf("{cname} sizeof %zu\\n", sizeof({cname}));')
        for fname, *_ in py._fields_:
            lines.append(f'    printf("{cname} {fname} %zu\\n", offsetof({cname}, {fname}));')
    lines += ["    return 0;", "}"]
    src = tmp_path / "layouts.c"
    src.write_text("\n".join(lines) + "\n")
    exe = tmp_path / "layouts"
    subprocess.run([cc, *STRICT, "-I", str(RUNTIME), "-o", str(exe), str(src)], check=True,
                   capture_output=True, text=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    got = {}
    for line in out.splitlines():
        name, field, value = line.split()
        got[(name, field)] = int(value)
    return got


def test_every_ctypes_mirror_matches_its_header(cc, tmp_path):
    c = _c_layouts(cc, tmp_path)
    for cname, (py, _) in LAYOUTS.items():
        assert ctypes.sizeof(py) == c[(cname, "sizeof")], cname
        for fname, *_ in py._fields_:
            assert getattr(py, fname).offset == c[(cname, fname)], f"{cname}.{fname}"


def test_a_wrong_mirror_would_be_caught(cc, tmp_path):
    """The comparison is not vacuous: a mirror with two fields swapped differs."""
    class Swapped(ctypes.Structure):
        _fields_ = [("n_int", ctypes.c_size_t), ("n_real", ctypes.c_double)]
    saved = LAYOUTS["mg_worksize"]
    LAYOUTS["mg_worksize"] = (Swapped, "mg_work.h")
    try:
        c = _c_layouts(cc, tmp_path)
    finally:
        LAYOUTS["mg_worksize"] = saved
    assert Swapped.n_real.offset != c[("mg_worksize", "n_real")]


@pytest.fixture(scope="module")
def rt():
    return Runtime(spec.load("single-link"))


def test_status_names_come_from_the_library(rt):
    names = status_names(rt.lib)
    header = (RUNTIME / "mg_status.h").read_text()
    assert len(names) == header.count("MG_E_") + 1
    assert names[0] == "ok" and names[3] == "singular matrix"


def test_registry_methods_are_the_c_table(rt):
    rows = set(rt.methods())
    named = {c for m in ffreg.METHODS.values() for c in m.c_names.values()}
    assert rows == named, (rows, named)


def test_registry_parameters_are_mg_ff_args_fields():
    from modelgen.native.cabi import FFArgs
    fields = {f for f, *_ in FFArgs._fields_}
    for p in ffreg.PARAMS.values():
        if p.c_arg:
            assert p.c_field in fields, p.name
        else:   # an offline solver's parameter: no C row may take it
            assert not any(p.name in m.params for m in ffreg.METHODS.values() if m.causal)


def test_resolve_refuses_what_does_not_apply_and_checks_ranges():
    with pytest.raises(ValueError, match="--mu does not apply to --ff inner-outer"):
        ffreg.resolve("inner-outer", {"mu": 0.5})
    with pytest.raises(ValueError, match=r"--mu: 0.0 is outside \(0, 1\]"):
        ffreg.resolve("modified-tip", {"mu": 0.0})
    with pytest.raises(ValueError, match="--lambda"):
        ffreg.resolve("modified-tip", {"lambda": -1.0})
    with pytest.raises(ValueError, match="choose one elastic damping"):
        ffreg.resolve("modified-tip", {"damping": 0.01, "zeta": 0.2})
    v = ffreg.resolve("modified-tip", {"mu": 0.8})
    assert v == {"mu": 0.8, "lambda": 30.0, "damping": 0.03, "zeta": 0.0, "joint_damping": 0.01}
    assert ffreg.resolve("rigid", {}) == {}
