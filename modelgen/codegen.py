"""C code generation: CasADi's generator for the expressions, jinja2 for the rest.

The output folder is self-contained (sources, descriptor, build files, a self-test
main) and every exported symbol carries the model's name, so several models link into
one program. Writing is atomic: the folder is built beside DIR and swapped in.
"""
from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import jinja2
import numpy as np

from . import __version__
from .chain import derive, rigid_expressions
from .kinematics import closed_form_ik, has_closed_form
from .spec import Robot

ROOT = Path(__file__).resolve().parent.parent
TEMPLATES = ROOT / "templates"
RUNTIME = ROOT / "runtime_c"
MANIFEST = ".modelgen-manifest"

# (descriptor slot, inputs, outputs) in the order of mg_model
FUNCTIONS = ("fk", "jac", "jdot", "jdot_qd", "mass", "coriolis", "bias", "bundle",
             "rigid_fk", "rigid_jac", "rigid_jdot_qd", "rigid_mass", "rigid_coriolis",
             "rigid_ik")


class OutputError(Exception):
    """The output folder cannot be written as asked."""


@dataclass
class GenFunction:
    slot: str
    fn: ca.Function
    doc: str

    @property
    def cname(self):
        return self.fn.name()


@lru_cache(maxsize=32)
def functions(robot: Robot, cse: bool = True) -> tuple[GenFunction, ...]:
    """The CasADi functions of a model, named <model>_<slot> (cached). cse=False gives
    the same outputs without common-subexpression elimination, for operation counts."""
    dv = derive(robot)
    m = robot.cname
    q, qd = dv.q, dv.qd
    opts = {"cse": True} if cse else {}
    d = ca.densify

    def F(slot, ins, outs, names_in, names_out, doc):
        return GenFunction(slot, ca.Function(f"{m}_{slot}", ins, [d(o) for o in outs],
                                             names_in, names_out, opts), doc)

    th, thd, Mrr, Crr, Jr, Jrd, pr = rigid_expressions(dv)
    out = [
        F("fk", [q], [dv.p], ["q"], ["p"], "end-effector output p(q)"),
        F("jac", [q], [dv.J], ["q"], ["J"], "J(q) = dp/dq"),
        F("jdot", [q, qd], [ca.jtimes(dv.J, q, qd)], ["q", "qd"], ["Jdot"],
          "dJ/dt as a matrix (for modified outputs J S)"),
        F("jdot_qd", [q, qd], [dv.Jdqd], ["q", "qd"], ["Jdot_qd"], "dJ/dt qd"),
        F("mass", [q], [dv.M], ["q"], ["M"], "mass matrix M(q), armatures included"),
        F("coriolis", [q, qd], [dv.C], ["q", "qd"], ["C"],
          "Christoffel Coriolis matrix C(q, qd)"),
        F("bias", [q, qd], [dv.h], ["q", "qd"], ["h"], "h = C(q, qd) qd"),
        F("bundle", [q, qd], [dv.M, dv.h, dv.p, dv.J, dv.Jdqd], ["q", "qd"],
          ["M", "h", "p", "J", "Jdot_qd"], "M, h, p, J, Jdot qd in one call"),
        F("rigid_fk", [th], [pr], ["theta"], ["p"], "rigid equivalent p_r(theta)"),
        F("rigid_jac", [th], [Jr], ["theta"], ["J_r"], "rigid equivalent J_r(theta)"),
        F("rigid_jdot_qd", [th, thd], [Jrd], ["theta", "thetad"], ["Jdot_r_thetad"],
          "rigid equivalent dJ_r/dt thetad"),
        F("rigid_mass", [th], [Mrr], ["theta"], ["M_rr"], "rigid equivalent M_rr(theta)"),
        F("rigid_coriolis", [th, thd], [Crr], ["theta", "thetad"], ["C_rr"],
          "rigid equivalent C_rr(theta, thetad)"),
    ]
    if has_closed_form(robot):
        p, br, thik, ok = closed_form_ik(robot)
        out.append(F("rigid_ik", [p, br], [thik, ok], ["p", "branch"], ["theta", "ok"],
                     "closed-form inverse kinematics of the rigid equivalent"))
    return tuple(out)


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


def _carray(a) -> str:
    """Column-major C initialiser with round-trip precision (repr of a double)."""
    a = np.asarray(a, dtype=float)
    flat = a.flatten(order="F") if a.ndim == 2 else a.ravel()
    return ", ".join(repr(float(v)) for v in flat)


def _env() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["carray"] = _carray
    return env


def casadi_sources(m: str, fns) -> dict[str, bytes]:
    """<m>_casadi.c and .h from CasADi's code generator, internal symbols prefixed <m>_,
    unused parameters marked used (warning-free under -Wextra)."""
    files: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{m}_casadi", {"with_header": True, "prefix": f"{m}_",
                                              "casadi_real": "double"})
        for g in fns:
            cg.add(g.fn)
        cg.generate(tmp + os.sep)
        for name in (f"{m}_casadi.c", f"{m}_casadi.h"):
            files[name] = Path(tmp, name).read_bytes()
    files[f"{m}_casadi.c"] = _silence_unused(files[f"{m}_casadi.c"])
    return files


def render(robot: Robot) -> dict[str, bytes]:
    """All files of the output folder, name -> bytes (deterministic)."""
    dv = derive(robot)
    fns = functions(robot)
    m = robot.cname
    files = casadi_sources(m, fns)
    ctx = dict(robot=robot, m=m, M=m.upper(), fns=fns, slots=FUNCTIONS,
               present={g.slot: g for g in fns}, K=dv.K, D=dv.D, version=__version__,
               armature=[b.armature for b in robot.bodies],
               sz={k: max(int(getattr(g.fn, f"sz_{k}")()) for g in fns)
                   for k in ("arg", "res", "iw", "w")})
    env = _env()
    for tpl, name in (("model.h.j2", f"{m}_model.h"), ("model.c.j2", f"{m}_model.c"),
                      ("selftest.c.j2", f"{m}_selftest.c"), ("Makefile.j2", "Makefile"),
                      ("CMakeLists.txt.j2", "CMakeLists.txt")):
        files[name] = env.get_template(tpl).render(**ctx).encode()
    files["mg_model.h"] = (RUNTIME / "mg_model.h").read_bytes()
    files[MANIFEST] = _manifest(files)
    return files


def _manifest(files: dict[str, bytes]) -> bytes:
    lines = ["# written by modelgen; lists every file it owns in this folder"]
    lines += [f"{hashlib.sha256(b).hexdigest()}  {n}" for n, b in sorted(files.items())]
    return ("\n".join(lines) + "\n").encode()


def _owned(dest: Path) -> set[str] | None:
    mf = dest / MANIFEST
    if not mf.is_file():
        return None
    names = set()
    for line in mf.read_text(errors="replace").splitlines():
        if line and not line.startswith("#"):
            names.add(line.split("  ", 1)[-1])
    return names | {MANIFEST}


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    r = fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE)
    return r == 0


def _remove_stale(dest: Path) -> None:
    """Remove the temp folders of earlier runs into dest that died (SIGKILL, power loss)
    before their cleanup: `.NAME.tmp-XXXXXXXX` (mkdtemp) and `.NAME.old-PID-NS` (the
    fallback without renameat2). Called with the lock held, when no other run into dest
    has a temp folder. A fallback run that died between its two renames left no dest:
    its `.old-` folder, the previous output, is put back first."""
    pat = re.compile(rf"^\.{re.escape(dest.name)}\.(tmp-[a-z0-9_]{{8}}|old-\d+-\d+)$")
    stale = [p for p in dest.parent.iterdir()
             if pat.match(p.name) and p.is_dir() and not p.is_symlink()]
    olds = sorted((p for p in stale if pat.match(p.name).group(1).startswith("old-")),
                  key=lambda p: p.stat().st_mtime)
    if olds and not os.path.lexists(dest):
        os.rename(olds[-1], dest)
        stale.remove(olds[-1])
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)


def write(files: dict[str, bytes], dest: Path, force: bool = False) -> None:
    """Write the folder atomically; refuse to replace files modelgen did not write."""
    dest = Path(dest).absolute()
    if dest.exists() and not dest.is_dir():
        raise OutputError(f"{dest}: exists and is not a directory")
    dest.parent.mkdir(parents=True, exist_ok=True)
    lock_path = dest.parent / f".{dest.name}.modelgen-lock"
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)   # concurrent runs into one folder serialise
        _remove_stale(dest)
        if dest.exists():
            owned = _owned(dest)
            present = {p.name for p in dest.iterdir()}
            foreign = present - (owned or set())
            if foreign and not force:
                raise OutputError(
                    f"{dest}: holds files modelgen did not write ({', '.join(sorted(foreign)[:5])}"
                    f"{' ...' if len(foreign) > 5 else ''}); use --force to replace the folder")
        tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-", dir=dest.parent))
        try:
            for name, data in files.items():
                with open(tmp / name, "wb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
            os.chmod(tmp, 0o755)
            if dest.exists():
                if not _exchange(tmp, dest):
                    old = dest.parent / f".{dest.name}.old-{os.getpid()}-{time.time_ns()}"
                    os.rename(dest, old)
                    os.rename(tmp, dest)
                    tmp = old
            else:
                os.rename(tmp, dest)
                tmp = None
        finally:
            if tmp is not None and tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)


def generate(robot: Robot, dest: Path, force: bool = False) -> dict[str, bytes]:
    files = render(robot)
    write(files, dest, force)
    return files
