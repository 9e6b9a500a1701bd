"""Worst-case bounds of the runtimes (docs/runtime.md, "Worst-case bounds"): every
open-ended loop of runtime_c/*.c is in the documented table with a named, overridable
constant, and the bounds tests/c/test_numerics.c does not reach (the Newton IKs of
mg_rigid.c, the Schur reordering of mg_sdre.c) return their documented status, outputs
untouched, when compiled tiny (tests/c/test_bounds.c)."""
import re
import subprocess
from pathlib import Path

import pytest

from modelgen.description import spec
from modelgen.emit import folder, planar
from modelgen.native.build import STRICT

ROOT = Path(__file__).resolve().parent.parent
RT = ROOT / "runtime_c"
DOC = (ROOT / "docs" / "runtime.md").read_text()
MG_OK, MG_E_UNREACHABLE, MG_E_ITERATION = 0, 4, 8
TINY = ["-DMG_RIGID_IK_ITER=1", "-DMG_RIGID_RED_ITER=1", "-DMG_SCHUR_ORDER_PASSES=0"]


def _table():
    sec = DOC.split("## Worst-case bounds", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in sec.splitlines():
        m = re.match(r"^\| `(mg_\w+\.c)` `(\w+)` \|[^|]*\|([^|]*)\|", line)
        if m:
            rows.append((m.group(1), m.group(2), re.findall(r"`(MG_[A-Z0-9_]+)`", m.group(3))))
    return rows


def _open_ended_loops():
    """(file, enclosing function, line) of every while, do and for(;;) in the runtimes
    (mg_stream.c is the stream program's main, not a runtime: the table says so)."""
    out = []
    for f in sorted(RT.glob("*.c")):
        if f.name == "mg_stream.c":
            continue
        fn = None
        for i, line in enumerate(f.read_text().splitlines()):
            d = re.match(r"^[A-Za-z_][\w \*]*?\b(\w+)\(", line)
            if d and not line.rstrip().endswith(";"):
                fn = d.group(1)
            code = re.sub(r"/\*.*?(\*/|$)", "", line)
            if (re.search(r"\bwhile\s*\(", code) and not re.search(r"}\s*while", code)) \
                    or re.search(r"\bdo\s*\{", code) or re.search(r"\bfor\s*\([^;]*;\s*;", code):
                out.append((f.name, fn, i + 1))
    return out


def test_every_open_ended_loop_is_documented_with_a_bound():
    rows = {(f, fn) for f, fn, _ in _table()}
    loops = _open_ended_loops()
    assert loops, "the scan found no loop at all: it is broken"
    missing = [loc for loc in loops if loc[:2] not in rows]
    assert not missing, f"loops without a documented bound in docs/runtime.md: {missing}"


def test_documented_constants_exist_and_are_overridable():
    rows = _table()
    assert len(rows) >= 8
    for f, fn, consts in rows:
        src = (RT / f).read_text()
        assert re.search(rf"^(?:static )?[\w \*]+?\b{fn}\(", src, re.M), (f, fn)
        for c in consts:
            hdr = [h.read_text() for h in RT.glob("*.h")]
            defined = re.search(rf"#define {c}\b", src) or any(re.search(rf"#define {c}\b", h) for h in hdr)
            assert defined, (f, c)
            if re.search(rf"#define {c}\b", src):   # the .c ones: tests shrink them with -D
                assert re.search(rf"#ifndef {c}\s*\n#define {c}\b", src), (f, c)
            # the constant is what the code compares against (not just documented)
            assert len(re.findall(rf"\b{c}\b", src + "".join(hdr))) >= 2, (f, c)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """thesis-3dof and the same arm with a position output (3 joints, 2 outputs)."""
    d = tmp_path_factory.mktemp("bounds")
    folder.write(planar.render(spec.load("thesis-3dof")), d / "sq")
    toml = (ROOT / "modelgen" / "description" / "robots" / "thesis-3dof.toml").read_text()
    toml = re.sub(r'^name = ".*"$', 'name = "bounds-red"', toml, count=1, flags=re.M)
    toml = re.sub(r'^output = "pose"', 'output = "position"', toml, count=1, flags=re.M)
    assert 'name = "bounds-red"' in toml and 'output = "position"' in toml
    (d / "red.toml").write_text(toml)
    red = spec.load(str(d / "red.toml"))
    assert (red.n_joints, red.n_out) == (3, 2)
    folder.write(planar.render(red), d / "red")
    return d


@pytest.fixture(scope="module")
def model_objs(models, cc):
    """The two models' generated C, compiled once (-O0: only the runtimes under test are
    compiled per variant, with the sanitizers)."""
    objs = []
    for sub, m in (("sq", "thesis_3dof"), ("red", "bounds_red")):
        for s in ("casadi", "model"):
            o = models / f"{m}_{s}.o"
            subprocess.run([cc, *STRICT, "-O0", "-c", "-I", str(models / sub), "-o", str(o),
                            str(models / sub / f"{m}_{s}.c")], check=True)
            objs.append(o)
    return objs


def _run(models, objs, cc, flags):
    exe = models / ("bounds" + str(len(flags)))
    srcs = [RT / s for s in ("mg_rigid.c", "mg_linalg.c", "mg_sdre.c")] + objs
    san = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all"] \
        if "gcc" in subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.lower() \
        or "clang" in cc else []
    r = subprocess.run([cc, *STRICT, "-O1", "-g", *san, *flags, "-I", str(RT), "-I",
                        str(models / "sq"), "-I", str(models / "red"), "-o", str(exe),
                        str(ROOT / "tests" / "c" / "test_bounds.c"), *map(str, srcs), "-lm"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    r = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    out = {}
    for line in r.stdout.splitlines():
        name, st, ok = line.split()
        out[name] = (int(st), int(ok))
    assert set(out) == {"square_ik", "redundant_ik", "schur_order"}, r.stdout
    return out


def test_normal_bounds_converge(models, model_objs, cc):
    """With the shipped bounds every case converges, the IKs onto their target."""
    out = _run(models, model_objs, cc, [])
    assert out == {"square_ik": (MG_OK, 1), "redundant_ik": (MG_OK, 1),
                   "schur_order": (MG_OK, 1)}, out


def test_tiny_bounds_return_their_status_outputs_untouched(models, model_objs, cc):
    out = _run(models, model_objs, cc, TINY)
    assert out == {"square_ik": (MG_E_UNREACHABLE, 1), "redundant_ik": (MG_E_UNREACHABLE, 1),
                   "schur_order": (MG_E_ITERATION, 1)}, out
