"""Compile generated C with the system compiler and call it through the descriptor.

The loader reads the `mg_model` struct itself (not the individual symbols), so every
check that passes through it also checks the descriptor's layout and work sizes.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .codegen import FUNCTIONS
from .spec import Robot

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


class BuildError(RuntimeError):
    pass


def compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise BuildError("no C compiler found (set CC)")
    return cc


def build_shared(src_dir: Path, robot: Robot, out: Path, extra=("-O2",)) -> Path:
    """Compile <m>_casadi.c and <m>_model.c of a generated folder into a shared library."""
    m = robot.cname
    srcs = [str(Path(src_dir) / f"{m}_casadi.c"), str(Path(src_dir) / f"{m}_model.c")]
    cmd = [compiler(), *STRICT, *extra, "-fPIC", "-shared", "-o", str(out), *srcs, "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"compiling {src_dir} failed:\n$ {' '.join(cmd)}\n{r.stderr}")
    return Path(out)


class _Fn(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("eval", ctypes.c_void_p),
                ("n_in", ctypes.c_int), ("n_out", ctypes.c_int),
                ("sz_arg", ctypes.c_int), ("sz_res", ctypes.c_int),
                ("sz_iw", ctypes.c_int), ("sz_w", ctypes.c_int)]


class _Model(ctypes.Structure):
    _fields_ = ([("name", ctypes.c_char_p)]
                + [(k, ctypes.c_int) for k in ("n_joints", "n_elastic", "n_q", "n_out")]
                + [("arm_modes", ctypes.POINTER(ctypes.c_int))]
                + [(k, ctypes.POINTER(ctypes.c_double)) for k in ("K", "D", "armature")]
                + [(s, _Fn) for s in FUNCTIONS]
                + [(k, ctypes.c_int) for k in ("sz_arg", "sz_res", "sz_iw", "sz_w")])


_EVAL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.POINTER(ctypes.c_double)),
                         ctypes.POINTER(ctypes.POINTER(ctypes.c_double)),
                         ctypes.POINTER(ctypes.c_longlong), ctypes.POINTER(ctypes.c_double),
                         ctypes.c_int)


class CallsThroughDescriptor:
    """call(slot, *inputs) for any compiled descriptor: needs self._fns (slot -> (ctypes
    function, mg_function meta)), self.shapes (slot -> output shapes: (r,) for vectors,
    (r, c) for matrices, even 1 x 1 ones), self.iw, self.w."""

    def has(self, slot: str) -> bool:
        return slot in self._fns

    def call(self, slot: str, *inputs):
        fn, meta = self._fns[slot]
        if len(inputs) != meta.n_in:
            raise ValueError(f"{slot} takes {meta.n_in} inputs")
        ins = [np.ascontiguousarray(np.asarray(x, dtype=float).ravel()) for x in inputs]
        outs = [np.zeros(int(np.prod(shp))) for shp in self.shapes[slot]]
        P = ctypes.POINTER(ctypes.c_double)
        arg = (P * max(meta.sz_arg, 1))(*[a.ctypes.data_as(P) for a in ins])
        res = (P * max(meta.sz_res, 1))(*[o.ctypes.data_as(P) for o in outs])
        rc = fn(arg, res, self.iw, self.w, 0)
        if rc != 0:
            raise RuntimeError(f"{meta.name.decode()} returned {rc}")
        shaped = [o.reshape(shp, order="F") for o, shp in zip(outs, self.shapes[slot])]
        return shaped[0] if len(shaped) == 1 else tuple(shaped)


class CModel(CallsThroughDescriptor):
    """A compiled planar model; `call(slot, *inputs)` returns the outputs as numpy arrays."""

    def __init__(self, lib_path: Path, robot: Robot):
        self.robot = robot
        self.lib = ctypes.CDLL(str(lib_path))
        self.desc = _Model.in_dll(self.lib, f"{robot.cname}_model")
        d = self.desc
        if (d.n_joints, d.n_elastic, d.n_q, d.n_out) != (
                robot.n_joints, robot.n_elastic, robot.n_q, robot.n_out):
            raise BuildError(f"descriptor dimensions {(d.n_joints, d.n_elastic, d.n_q, d.n_out)}"
                             f" do not match the description")
        n = d.n_q
        self.K = np.ctypeslib.as_array(d.K, (n * n,)).reshape((n, n), order="F").copy()
        self.D = np.ctypeslib.as_array(d.D, (n * n,)).reshape((n, n), order="F").copy()
        self.iw = (ctypes.c_longlong * max(d.sz_iw, 1))()
        self.w = (ctypes.c_double * max(d.sz_w, 1))()
        self._fns = {}
        N, no = robot.n_joints, robot.n_out
        self.shapes = {
            "fk": [(no,)], "jac": [(no, n)], "jdot": [(no, n)], "jdot_qd": [(no,)],
            "mass": [(n, n)], "coriolis": [(n, n)], "bias": [(n,)],
            "bundle": [(n, n), (n,), (no,), (no, n), (no,)],
            "rigid_fk": [(no,)], "rigid_jac": [(no, N)], "rigid_jdot_qd": [(no,)],
            "rigid_mass": [(N, N)], "rigid_coriolis": [(N, N)], "rigid_ik": [(N,), (1,)]}
        for s in FUNCTIONS:
            f = getattr(d, s)
            if f.eval:
                self._fns[s] = (_EVAL(f.eval), f)



_built: dict[str, Path] = {}
_build_tmp = tempfile.TemporaryDirectory(prefix="modelgen-build-")


def build_with_runtime(files: dict[str, bytes], cname: str, sources, what: str,
                       extra=("-O2",), main: str | None = None, defines=()) -> Path:
    """Generated model files + runtime_c `sources` compiled strict into a shared library,
    or with `main` (a runtime_c file with main()) into an executable. Cached per process
    by the content of everything that goes in."""
    from .codegen import RUNTIME, write
    srcs = [RUNTIME / s for s in sources] + ([RUNTIME / main] if main else [])
    key = hashlib.sha256(b"".join(files[k] for k in sorted(files))
                         + repr((extra, main, defines)).encode()
                         + b"".join(p.read_bytes() for p in sorted(RUNTIME.glob("*.[ch]")))
                         ).hexdigest()
    if key in _built:
        return _built[key]
    d = Path(_build_tmp.name) / key[:16]
    write(files, d / "gen", force=True)
    out = d / (f"{cname}_{main[:-2]}" if main else f"lib{cname}_rt.so")
    cmd = [compiler(), *STRICT, *extra, *(() if main else ("-fPIC", "-shared")), *defines,
           "-I", str(RUNTIME), "-I", str(d / "gen"), "-o", str(out), *map(str, srcs),
           str(d / "gen" / f"{cname}_casadi.c"), str(d / "gen" / f"{cname}_model.c"), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise BuildError(f"building {what} failed:\n$ {' '.join(cmd)}\n{r.stderr}")
    _built[key] = out
    return out
