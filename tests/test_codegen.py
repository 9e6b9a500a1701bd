"""Generated C: reproducible, prefixed, strict-clean, linkable side by side, written
atomically; the committed generated/ folder is what modelgen writes today."""
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from modelgen import cli
from modelgen.emit import planar as codegen
from modelgen.description import spec
from modelgen.native.build import STRICT
from modelgen.emit import folder

ROOT = Path(__file__).resolve().parent.parent
BUNDLED = spec.bundled()


@pytest.fixture(scope="module")
def rendered():
    return {name: codegen.render(spec.load(name)) for name in BUNDLED}


@pytest.mark.parametrize("name", BUNDLED)
def test_committed_output_is_current(rendered, name):
    d = ROOT / "generated" / name
    files = rendered[name]
    on_disk = {p.name for p in d.iterdir()} if d.is_dir() else set()
    assert on_disk == set(files), (
        f"generated/{name} is stale: run `modelgen generate {name} --out generated/{name}`")
    for fname, data in files.items():
        assert (d / fname).read_bytes() == data, (
            f"generated/{name}/{fname} differs from what modelgen writes: "
            f"run `modelgen generate {name} --out generated/{name}`")


def test_render_is_deterministic(rendered):
    assert codegen.render(spec.load("single-link")) == rendered["single-link"]


@pytest.mark.parametrize("name", BUNDLED)
def test_strict_build_and_generated_selftest(tmp_path, cc, name):
    d = tmp_path / name
    shutil.copytree(ROOT / "generated" / name, d)
    flags = " ".join(STRICT + ["-O1"])
    r = subprocess.run(["make", "-s", f"CC={cc}", f"CFLAGS={flags}", "check"], cwd=d,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stderr == ""               # warning-free
    assert re.search(r"^\d+ passed, 0 failed$", r.stdout, re.M), r.stdout


def test_every_exported_symbol_is_prefixed(tmp_path, cc):
    name = "thesis-3dof"
    m = spec.load(name).cname
    d = ROOT / "generated" / name
    for src in (f"{m}_casadi.c", f"{m}_model.c"):
        obj = tmp_path / (src + ".o")
        subprocess.run([cc, *STRICT, "-c", "-o", str(obj), str(d / src)], check=True)
        nm = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True,
                            text=True, check=True).stdout
        syms = [line.split()[-1] for line in nm.splitlines() if line.strip()]
        assert syms and all(s.startswith(m + "_") for s in syms), syms


def test_two_models_link_into_one_program(tmp_path, cc):
    main = tmp_path / "main.c"
    main.write_text(
        '#include <stdio.h>\n#include "thesis_3dof_model.h"\n#include "single_link_model.h"\n'
        "int main(void) {\n"
        "  const mg_model *a = &thesis_3dof_model, *b = &single_link_model;\n"
        "  double q[7] = {0}, M[49], q1[3] = {0}, M1[9];\n"
        "  const double *arg[1]; double *res[1]; mg_int iw[1]; double w[1];\n"
        "  arg[0] = q; res[0] = M; if (a->mass.eval(arg, res, iw, w, 0)) return 1;\n"
        "  arg[0] = q1; res[0] = M1; if (b->mass.eval(arg, res, iw, w, 0)) return 1;\n"
        '  printf("%d %d %.6f %.6f\\n", a->n_q, b->n_q, M[0], M1[0]);\n'
        "  return 0;\n}\n")
    srcs = []
    for name in ("thesis-3dof", "single-link"):
        d = ROOT / "generated" / name
        m = spec.load(name).cname
        srcs += [str(d / f"{m}_casadi.c"), str(d / f"{m}_model.c"), "-I", str(d)]
    exe = tmp_path / "both"
    r = subprocess.run([cc, *STRICT, "-o", str(exe), str(main), *srcs, "-lm"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert out[:2] == ["7", "3"] and float(out[2]) > 0 and float(out[3]) > 0


@pytest.mark.skipif(not shutil.which("cmake"), reason="cmake not installed")
def test_cmake_build(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT / "generated" / "single-link", src)
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(src), "-B", str(b), "-DCMAKE_C_FLAGS=" + " ".join(STRICT)],
                   check=True, capture_output=True)
    r = subprocess.run(["cmake", "--build", str(b)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run(["ctest", "--output-on-failure"], cwd=b, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout


def test_build_files_have_no_absolute_paths(rendered):
    for name, files in rendered.items():
        for f in ("Makefile", "CMakeLists.txt"):
            text = files[f].decode()
            assert str(ROOT) not in text and "/tmp" not in text and "/home" not in text


# ------------------------------------------------------------ atomic writing

def test_refuses_folder_with_foreign_files(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert cli.main(["generate", "single-link", "--out", str(out)]) == 2
    assert "did not write" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert cli.main(["generate", "single-link", "--out", str(out), "--force"]) == 0
    assert not (out / "notes.txt").exists() and (out / "single_link_model.h").exists()


def test_regenerating_own_output_replaces_it(tmp_path):
    out = tmp_path / "out"
    assert cli.main(["generate", "single-link", "--out", str(out)]) == 0
    assert cli.main(["generate", "single-link", "--modes", "3", "--out", str(out)]) == 0
    assert b"SINGLE_LINK_N_ELASTIC 3" in (out / "single_link_model.h").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith("-lock")) == ["out"]


def test_interrupted_write_leaves_old_output(tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert cli.main(["generate", "single-link", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    files = codegen.render(spec.load("single-link").with_modes(3))
    real_fsync, calls = os.fsync, []

    def dying_fsync(fd):
        calls.append(fd)
        if len(calls) == 4:
            raise KeyboardInterrupt   # as if the user pressed Ctrl-C midway
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", dying_fsync)
    with pytest.raises(KeyboardInterrupt):
        folder.write(files, out)
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith("-lock")) == ["out"]


def test_selftest_wraps_the_angle_rows_the_output_registry_names(rendered, monkeypatch):
    """The IK round trip of the self-test compares the output rows that
    description/outputs.py marks as angles modulo 2 pi, and only those: single-link's
    `angle` output has its row 0 wrapped; with the registry saying it has no angle row
    the wrap is gone (the template reads the registry, it does not list output types)."""
    import dataclasses
    from modelgen.description.outputs import OUTPUTS
    wrap = "if (k == NO - 1) d = atan2(sin(d), cos(d));"
    assert wrap in rendered["single-link"]["single_link_selftest.c"].decode()
    assert wrap in rendered["thesis-3dof"]["thesis_3dof_selftest.c"].decode()   # pose: row 2
    monkeypatch.setitem(OUTPUTS, "angle", dataclasses.replace(OUTPUTS["angle"], angles=()))
    src = codegen.render(spec.load("single-link"))["single_link_selftest.c"].decode()
    assert "rigid IK round trip" in src and "atan2(sin(d), cos(d))" not in src
    monkeypatch.setitem(OUTPUTS, "pose", dataclasses.replace(OUTPUTS["pose"], angles=(0, 2)))
    src = codegen.render(spec.load("thesis-3dof"))["thesis_3dof_selftest.c"].decode()
    assert "if (k == NO - 3 || k == NO - 1) d = atan2(sin(d), cos(d));" in src
