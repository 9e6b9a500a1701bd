"""The generated folder as an installable C package: `make install PREFIX=...` and CMake's
install() put lib<m>.a (model + runtimes), the headers, a pkg-config file and a CMake
package config into a prefix; examples/cmake_consumer, a project outside the folder,
finds it (find_package and pkg-config), links it and prints M(q)^-1 (1,1), which is
checked against the independent numpy model (modelgen.checks.numref)."""
import hashlib
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from modelgen.checks.numref import NumericModel
from modelgen.description import spec
from modelgen.emit import folder, planar
from modelgen.emit import package
from modelgen.native.build import STRICT

ROOT = Path(__file__).resolve().parent.parent
CONSUMER = ROOT / "examples" / "cmake_consumer"
ROBOT = "thesis-3dof"
FLAGS = " ".join(STRICT + ["-O1"])
HAVE_CMAKE = shutil.which("cmake") is not None
HAVE_PKGCONFIG = shutil.which("pkg-config") is not None


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"{cmd}\n{r.stdout}\n{r.stderr}"
    return r


@pytest.fixture(scope="module")
def robot():
    return spec.load(ROBOT)


@pytest.fixture(scope="module")
def gen(tmp_path_factory, robot):
    d = tmp_path_factory.mktemp("pkg") / "gen"
    folder.write(planar.render(robot), d)
    return d


@pytest.fixture(scope="module")
def make_prefix(gen, cc, tmp_path_factory):
    prefix = tmp_path_factory.mktemp("pkg") / "make-prefix"
    r = run(["make", "-s", "-j2", f"CC={cc}", f"CFLAGS={FLAGS}", "install",
             f"PREFIX={prefix}"], cwd=gen)
    assert r.stderr == ""           # warning-free, model and runtimes
    return prefix


@pytest.fixture(scope="module")
def cmake_prefix(gen, tmp_path_factory):
    if not HAVE_CMAKE:
        pytest.skip("cmake not installed")
    top = tmp_path_factory.mktemp("pkg")
    src = top / "src"
    shutil.copytree(gen, src)
    run(["cmake", "-S", str(src), "-B", str(top / "build"), f"-DCMAKE_C_FLAGS={FLAGS}",
         "-DCMAKE_INSTALL_LIBDIR=lib"])
    run(["cmake", "--build", str(top / "build"), "-j2"])
    prefix = top / "cmake-prefix"   # chosen at install time: the package is relocatable
    run(["cmake", "--install", str(top / "build"), "--prefix", str(prefix)])
    return prefix


def reference(robot) -> tuple[float, float]:
    """(M(q)^-1)_11 at the consumer's q from the Gauss-quadrature numpy model, and its
    tolerance: entries of the two M agree to a few n_q u (rounding of sums of n_q terms
    each), which first-order perturbation of the inverse amplifies by at most cond(M);
    the Cholesky solve in C adds the same order. Tolerance 2 cond(M) 10 n_q u."""
    q = 0.1 * np.arange(1, robot.n_q + 1)
    M = NumericModel(robot).mass(q)
    ref = float(np.linalg.inv(M)[0, 0])
    rel = 2 * np.linalg.cond(M) * 10 * robot.n_q * np.finfo(float).eps
    return ref, rel * abs(ref)


def library_digest(d: Path, m: str) -> str:
    """The digest the header states, recomputed here from the files on disk: every .c of
    the library and every installed header but <m>_model.h, in name order."""
    names = sorted(n.name for n in d.iterdir()
                   if (n.suffix == ".c" and not n.name.endswith("_selftest.c"))
                   or (n.suffix == ".h" and n.name != f"{m}_model.h"))
    h = hashlib.sha256()
    for n in names:
        data = (d / n).read_bytes()
        h.update(n.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    return h.hexdigest()


def check_output(out: str, robot, gen: Path):
    m = robot.cname
    ident = re.search(r"^model (\S+) modelgen (\S+) digest ([0-9a-f]{64})$", out, re.M)
    assert ident, out
    assert ident.group(1) == robot.name
    from modelgen import __version__
    assert ident.group(2) == __version__
    assert ident.group(3) == library_digest(gen, m)
    got = float(re.search(r"^minv11 (\S+)$", out, re.M).group(1))
    ref, tol = reference(robot)
    assert abs(got - ref) <= tol, (got, ref, tol)
    assert re.search(r"^ff modified-tip work [1-9]\d* reals \d+ ints$", out, re.M), out


def expected_files(robot) -> set[str]:
    m = robot.cname
    rt = package.PLANAR_RUNTIME
    return ({f"include/{m}/{h}" for h in (f"{m}_model.h", f"{m}_casadi.h", *rt["headers"])}
            | {f"lib/lib{m}.a", f"lib/pkgconfig/{m}.pc", f"lib/cmake/{m}/{m}Config.cmake",
               f"lib/cmake/{m}/{m}ConfigVersion.cmake", f"lib/cmake/{m}/{m}Targets.cmake"})


def installed(prefix: Path) -> set[str]:
    return {str(p.relative_to(prefix)) for p in prefix.rglob("*") if p.is_file()}


def test_make_install_layout_and_library(make_prefix, robot, cc):
    m = robot.cname
    assert installed(make_prefix) == expected_files(robot)
    nm = run(["nm", "-g", "--defined-only", str(make_prefix / "lib" / f"lib{m}.a")]).stdout
    syms = {line.split()[-1] for line in nm.splitlines() if len(line.split()) == 3}
    # the model and the runtimes it needs, every symbol prefixed
    assert {f"{m}_model", f"{m}_mass", "mg_chol", "mg_ff_find", "mg_loop_step",
            "mg_simulate"} <= syms
    assert all(s.startswith((m + "_", "mg_")) for s in syms), sorted(syms)


def test_cmake_install_layout(cmake_prefix, robot):
    m = robot.cname
    files = installed(cmake_prefix)
    # CMake adds its per-configuration target file beside <m>Targets.cmake
    assert expected_files(robot) <= files
    extra = files - expected_files(robot)
    assert all(re.fullmatch(rf"lib/cmake/{m}/{m}Targets-\w+\.cmake", f) for f in extra), extra


@pytest.mark.skipif(not HAVE_CMAKE, reason="cmake not installed")
@pytest.mark.parametrize("which", ["make", "cmake"])
@pytest.mark.parametrize("how", ["find_package", "pkg-config"])
def test_consumer_cmake_project(request, tmp_path, robot, gen, which, how):
    """examples/cmake_consumer against each prefix, found either way, built strict."""
    if how == "pkg-config" and not HAVE_PKGCONFIG:
        pytest.skip("pkg-config not installed")
    prefix = request.getfixturevalue(f"{which}_prefix")
    b = tmp_path / "build"
    env = dict(os.environ, PKG_CONFIG_PATH="")
    run(["cmake", "-S", str(CONSUMER), "-B", str(b), f"-DMODEL={robot.cname}",
         f"-DCMAKE_PREFIX_PATH={prefix}", f"-DCMAKE_C_FLAGS={FLAGS}",
         f"-DCONSUMER_USE_PKGCONFIG={'ON' if how == 'pkg-config' else 'OFF'}"], env=env)
    r = run(["cmake", "--build", str(b)], env=env)
    assert "warning" not in r.stdout + r.stderr
    check_output(run([str(b / "consumer")]).stdout, robot, gen)


@pytest.mark.skipif(not HAVE_PKGCONFIG, reason="pkg-config not installed")
@pytest.mark.parametrize("which", ["make", "cmake"])
def test_consumer_with_plain_cc_and_pkg_config(request, tmp_path, robot, gen, cc, which):
    """The command line main.c documents: cc ... $(pkg-config --cflags --libs m)."""
    prefix = request.getfixturevalue(f"{which}_prefix")
    m, M = robot.cname, robot.cname.upper()
    env = dict(os.environ, PKG_CONFIG_PATH=str(prefix / "lib" / "pkgconfig"))
    flags = run(["pkg-config", "--cflags", "--libs", m], env=env).stdout.split()
    exe = tmp_path / "consumer"
    run([cc, *STRICT, f"-DMODEL={m}", f"-DMODEL_UC={M}", f'-DMODEL_HEADER="{m}_model.h"',
         "-o", str(exe), str(CONSUMER / "main.c"), *flags])
    check_output(run([str(exe)]).stdout, robot, gen)


@pytest.mark.skipif(not HAVE_CMAKE, reason="cmake not installed")
def test_package_version_check(make_prefix, robot, tmp_path):
    """find_package(m VERSION) accepts this version and refuses a newer or other major."""
    m = robot.cname
    from modelgen import __version__
    major, minor = (int(v) for v in __version__.split(".")[:2])
    script = tmp_path / "v.cmake"
    results = {}
    for want in (f"{major}.{minor}", __version__, f"{major}.{minor + 1}", f"{major + 1}.0"):
        script.write_text(f'set(PACKAGE_FIND_VERSION "{want}")\n'
                          f'string(REPLACE "." ";" _v "{want}")\n'
                          'list(GET _v 0 PACKAGE_FIND_VERSION_MAJOR)\n'
                          'list(GET _v 1 PACKAGE_FIND_VERSION_MINOR)\n'
                          f'include("{make_prefix}/lib/cmake/{m}/{m}ConfigVersion.cmake")\n'
                          'message("${PACKAGE_VERSION_COMPATIBLE} ${PACKAGE_VERSION_EXACT}")\n')
        results[want] = run(["cmake", "-P", str(script)]).stderr.split()
    assert results[f"{major}.{minor}"][0] == "TRUE"
    assert results[__version__] == ["TRUE", "TRUE"]
    assert results[f"{major}.{minor + 1}"][0] == "FALSE"
    assert results[f"{major + 1}.0"][0] == "FALSE"


def test_version_macros_match_package(gen, robot):
    from modelgen import __version__
    M = robot.cname.upper()
    h = (gen / f"{robot.cname}_model.h").read_text()
    assert f'#define {M}_MODELGEN_VERSION "{__version__}"' in h
    assert f'#define {M}_MODEL_NAME "{robot.name}"' in h
    digest = re.search(rf'#define {M}_MODEL_DIGEST "([0-9a-f]{{64}})"', h).group(1)
    assert digest == library_digest(gen, robot.cname)
    assert f"# model digest {digest}" in (gen / f"{robot.cname}.pc.in").read_text()


def test_digest_follows_the_numbers(robot):
    """Another model (one mode less) has other sources, so another digest; the same model
    rendered again the same one."""
    def dig(r):
        return re.search(rb'_MODEL_DIGEST "(\w+)"', planar.render(r)[f"{r.cname}_model.h"]).group(1)
    assert dig(robot) == dig(spec.load(ROBOT))
    assert dig(robot) != dig(robot.with_modes(1))


def test_make_install_refuses_relative_prefix_and_uninstall_removes_all(gen, cc, tmp_path):
    r = subprocess.run(["make", "-s", f"CC={cc}", f"CFLAGS={FLAGS}", "install",
                        "PREFIX=relative/dir"], cwd=gen, capture_output=True, text=True)
    assert r.returncode != 0 and "PREFIX must be an absolute path" in r.stderr
    assert not (gen / "relative").exists()
    # a staged install (DESTDIR) and its uninstall leave nothing behind
    stage, prefix = tmp_path / "stage", "/opt/ctl"
    run(["make", "-s", f"CC={cc}", f"CFLAGS={FLAGS}", "install", f"DESTDIR={stage}",
         f"PREFIX={prefix}"], cwd=gen)
    pc = (stage / "opt/ctl/lib/pkgconfig" / f"{spec.load(ROBOT).cname}.pc").read_text()
    assert "prefix=/opt/ctl\n" in pc and str(stage) not in pc
    run(["make", "-s", "uninstall", f"DESTDIR={stage}", f"PREFIX={prefix}"], cwd=gen)
    assert [p for p in stage.rglob("*") if p.is_file()] == []


def test_rigid_arm_folder_installs_too(tmp_path, cc):
    """A URDF arm's folder (generated/dd-arm) builds and installs the same way, with the
    rigid runtimes (mg_ctl) in its library."""
    src = tmp_path / "dd"
    shutil.copytree(ROOT / "generated" / "dd-arm", src)
    prefix = tmp_path / "prefix"
    run(["make", "-s", "-j2", f"CC={cc}", f"CFLAGS={FLAGS}", "install", f"PREFIX={prefix}"],
        cwd=src)
    m = "dd_arm"
    assert {f"lib/lib{m}.a", f"include/{m}/mg_ctl.h", f"include/{m}/{m}_model.h",
            f"lib/pkgconfig/{m}.pc", f"lib/cmake/{m}/{m}Config.cmake"} <= installed(prefix)
    nm = run(["nm", "-g", "--defined-only", str(prefix / "lib" / f"lib{m}.a")]).stdout
    assert " T mg_ctl_step\n" in nm and " T mg_lu\n" in nm, nm
