"""The C interface seen from Python: ctypes mirrors of the runtime headers' structs and
the loaders that read a compiled model through its descriptor.

This is the only place the layouts are written down in Python; `tests/test_cabi.py`
compiles a C program that prints every `sizeof` and `offsetof` of these structs from
the headers and compares them with what ctypes computes. The loaders read the
descriptor struct itself (not the individual symbols), so every check that passes
through them also checks the descriptor's layout and work sizes.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from modelgen.description.spec import Robot
from modelgen.description.urdf import RigidArm
from modelgen.native.build import BuildError
from modelgen.planar.functions import FUNCTIONS
from modelgen.spatial.model import SLOTS


class _Fn(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("eval", ctypes.c_void_p),
                ("n_in", ctypes.c_int), ("n_out", ctypes.c_int),
                ("sz_arg", ctypes.c_int), ("sz_res", ctypes.c_int),
                ("sz_iw", ctypes.c_int), ("sz_w", ctypes.c_int)]


def _model_struct(real):
    """mg_model with mg_real = real (ctypes.c_double, or c_float for -DMG_REAL_FLOAT)."""
    class _M(ctypes.Structure):
        _fields_ = ([("name", ctypes.c_char_p)]
                    + [(k, ctypes.c_int) for k in ("n_joints", "n_elastic", "n_q", "n_out")]
                    + [("arm_modes", ctypes.POINTER(ctypes.c_int))]
                    + [(k, ctypes.POINTER(real)) for k in ("K", "D", "armature")]
                    + [(s, _Fn) for s in FUNCTIONS]
                    + [(k, ctypes.c_int) for k in ("sz_arg", "sz_res", "sz_iw", "sz_w")])
    return _M


def _eval_type(real):
    """mg_eval_fn with mg_real = real."""
    return ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.POINTER(real)),
                            ctypes.POINTER(ctypes.POINTER(real)),
                            ctypes.POINTER(ctypes.c_longlong), ctypes.POINTER(real), ctypes.c_int)


_Model, _EVAL = _model_struct(ctypes.c_double), _eval_type(ctypes.c_double)
_ModelF, _EVALF = _model_struct(ctypes.c_float), _eval_type(ctypes.c_float)
# mg_real -> (ctypes type, numpy dtype) of a library built with that real type
REAL_TYPES = {"double": (ctypes.c_double, np.float64), "float": (ctypes.c_float, np.float32)}


class CallsThroughDescriptor:
    """call(slot, *inputs) for any compiled descriptor: needs self._fns (slot -> (ctypes
    function, mg_function meta)), self.shapes (slot -> output shapes: (r,) for vectors,
    (r, c) for matrices, even 1 x 1 ones), self.iw, self.w."""

    def has(self, slot: str) -> bool:
        return slot in self._fns

    def call(self, slot: str, *inputs):
        """The outputs at one state, as fresh numpy arrays (a bound call underneath)."""
        bound = self.__dict__.setdefault("_bound", {})
        b = bound.get(slot)
        if b is None:
            if slot not in self._fns:
                raise KeyError(f"the model has no function {slot!r}")
            b = bound[slot] = self.bind(slot)
        if len(inputs) != len(b.inputs):
            raise ValueError(f"{slot} takes {len(b.inputs)} inputs")
        for buf, x in zip(b.inputs, inputs):
            x = np.asarray(x, dtype=float).ravel()
            if x.size != buf.size:
                raise ValueError(f"{slot}: an input has {x.size} entries, expected {buf.size}")
            buf[:] = x
        out = b.run()
        return out.copy() if b._one else tuple(o.copy() for o in out)

    def bind(self, slot: str) -> "BoundCall":
        """A lean caller of one function: buffers and pointer arrays made once, so a call
        costs a copy of the inputs and the C (see BoundCall)."""
        fn, meta = self._fns[slot]
        return BoundCall(fn, meta, self._in_sizes(slot), self.shapes[slot], self.iw, self.w,
                         getattr(self, "real", "double"))

    def _in_sizes(self, slot: str) -> list[int]:
        f = self._fns[slot][1]
        # CasADi's sparsity is dense here: each input's size is read from the function
        return [int(self._sizes_in[slot][j]) for j in range(f.n_in)]

    def batch(self, slot: str, *inputs):
        """The function at K states in one C call (mg_eval_batch). Each input is K x size
        (or one row, broadcast to every state); returns K x shape arrays (one per
        output; matrices K x r x c)."""
        fn, meta = self._fns[slot]
        sizes = self._in_sizes(slot)
        if len(inputs) != meta.n_in:
            raise ValueError(f"{slot} takes {meta.n_in} inputs")
        ins, K = [], None
        ct, dt = REAL_TYPES[getattr(self, "real", "double")]
        for x, sz in zip(inputs, sizes):
            a = np.ascontiguousarray(np.asarray(x, dtype=dt))
            a = a.reshape(-1, sz) if a.size != sz or a.ndim > 1 else a.reshape(1, sz)
            if a.shape[0] != 1:
                if K is not None and a.shape[0] != K:
                    raise ValueError(f"{slot}: inputs with {K} and {a.shape[0]} states")
                K = a.shape[0]
            ins.append(a)
        K = 1 if K is None else K
        shapes = self.shapes[slot]
        outs = [np.empty((K, int(np.prod(s))), dtype=dt) for s in shapes]
        P = ctypes.POINTER(ct)
        in_p = (P * len(ins))(*[a.ctypes.data_as(P) for a in ins])
        in_s = (ctypes.c_long * len(ins))(*[0 if a.shape[0] == 1 else a.shape[1] for a in ins])
        out_p = (P * len(outs))(*[o.ctypes.data_as(P) for o in outs])
        out_s = (ctypes.c_long * len(outs))(*[o.shape[1] for o in outs])
        done = ctypes.c_long(0)
        st = self.lib.mg_eval_batch(ctypes.byref(meta), K, in_p, in_s, out_p, out_s, self.iw,
                                    self.w, ctypes.byref(done))
        if st:
            raise RuntimeError(f"{meta.name.decode()} failed at state {done.value} (status {st})")
        res = [o.reshape((K,) + tuple(s[::-1])).transpose((0,) + tuple(range(len(s), 0, -1)))
               for o, s in zip(outs, shapes)]
        return res[0] if len(res) == 1 else tuple(res)


class BoundCall:
    """`f(*inputs)` for one generated function with everything allocated up front. The
    returned arrays are views of internal buffers, overwritten by the next call (copy
    them to keep them). `f.inputs[j][:] = ...` and `f.run()` skip even the input copy."""

    def __init__(self, fn, meta, in_sizes, shapes, iw, w, real="double"):
        ct, dt = REAL_TYPES[real]
        P = ctypes.POINTER(ct)
        self._fn, self._iw, self._w = fn, iw, w
        self.inputs = [np.zeros(s, dtype=dt) for s in in_sizes]
        self._outs = [np.zeros(int(np.prod(s)), dtype=dt) for s in shapes]
        self.outputs = [o.reshape(s, order="F") for o, s in zip(self._outs, shapes)]
        self._arg = (P * max(meta.sz_arg, 1))(*[a.ctypes.data_as(P) for a in self.inputs])
        self._res = (P * max(meta.sz_res, 1))(*[o.ctypes.data_as(P) for o in self._outs])
        self._name = meta.name.decode()
        self._one = len(self.outputs) == 1

    def run(self):
        if self._fn(self._arg, self._res, self._iw, self._w, 0):
            raise RuntimeError(f"{self._name} failed")
        return self.outputs[0] if self._one else self.outputs

    def __call__(self, *inputs):
        for buf, x in zip(self.inputs, inputs):
            buf[:] = x
        return self.run()


class CModel(CallsThroughDescriptor):
    """A compiled planar model; `call(slot, *inputs)` returns the outputs as numpy arrays
    (float32 ones for a library built with real "float", -DMG_REAL_FLOAT)."""

    def __init__(self, lib_path: Path, robot: Robot, real: str = "double"):
        self.robot, self.real = robot, real
        self.lib = ctypes.CDLL(str(lib_path))
        self.desc = (_ModelF if real == "float" else _Model).in_dll(self.lib, f"{robot.cname}_model")
        d = self.desc
        if (d.n_joints, d.n_elastic, d.n_q, d.n_out) != (
                robot.n_joints, robot.n_elastic, robot.n_q, robot.n_out):
            raise BuildError(f"descriptor dimensions {(d.n_joints, d.n_elastic, d.n_q, d.n_out)}"
                             f" do not match the description")
        n = d.n_q
        self.K = np.ctypeslib.as_array(d.K, (n * n,)).reshape((n, n), order="F").copy()
        self.D = np.ctypeslib.as_array(d.D, (n * n,)).reshape((n, n), order="F").copy()
        self.iw = (ctypes.c_longlong * max(d.sz_iw, 1))()
        self.w = (REAL_TYPES[real][0] * max(d.sz_w, 1))()
        self._fns = {}
        N, no = robot.n_joints, robot.n_out
        self.shapes = {
            "fk": [(no,)], "jac": [(no, n)], "jdot": [(no, n)], "jdot_qd": [(no,)],
            "mass": [(n, n)], "coriolis": [(n, n)], "bias": [(n,)],
            "bundle": [(n, n), (n,), (no,), (no, n), (no,)],
            "rigid_fk": [(no,)], "rigid_jac": [(no, N)], "rigid_jdot_qd": [(no,)],
            "rigid_mass": [(N, N)], "rigid_coriolis": [(N, N)], "rigid_ik": [(N,), (1,)],
            "fd": [(n,)], "fd_derivs": [(n,), (n, n), (n, n), (n, N)]}
        for s in FUNCTIONS:
            f = getattr(d, s)
            if f.eval:
                self._fns[s] = ((_EVALF if real == "float" else _EVAL)(f.eval), f)
        two = {"jdot", "jdot_qd", "coriolis", "bias", "bundle"}
        rigid2 = {"rigid_jdot_qd", "rigid_coriolis"}
        self._sizes_in = {s: ([n, n] if s in two else [N, N] if s in rigid2 else
                              [no, 1] if s == "rigid_ik" else [N] if s.startswith("rigid_")
                              else [n, n, N] if s in ("fd", "fd_derivs")
                              else [n]) for s in FUNCTIONS}
        _batch_signature(self.lib, REAL_TYPES[real][0])


def _batch_signature(lib, real=ctypes.c_double):
    f = lib.mg_eval_batch
    P = ctypes.POINTER(real)
    f.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.POINTER(P), ctypes.POINTER(ctypes.c_long),
                  ctypes.POINTER(P), ctypes.POINTER(ctypes.c_long), ctypes.c_void_p,
                  ctypes.c_void_p, ctypes.POINTER(ctypes.c_long)]
    f.restype = ctypes.c_int


class RigidModelStruct(ctypes.Structure):
    """ctypes mirror of mg_rigid_model (runtime_c/mg_rigid_model.h)."""
    _fields_ = ([("name", ctypes.c_char_p), ("n", ctypes.c_int),
                 ("gravity", ctypes.POINTER(ctypes.c_double)), ("body_mass", ctypes.POINTER(ctypes.c_double)),
                 ("joint_names", ctypes.POINTER(ctypes.c_char_p)), ("end_frame", ctypes.c_char_p)]
                + [(s, _Fn) for s in SLOTS]
                + [(k, ctypes.c_int) for k in ("sz_arg", "sz_res", "sz_iw", "sz_w")])


class RigidModelStructF(ctypes.Structure):
    """mg_rigid_model of a library built with -DMG_REAL_FLOAT (mg_real float)."""
    _fields_ = [(k, ctypes.POINTER(ctypes.c_float) if k in ("gravity", "body_mass") else t)
                for k, t in RigidModelStruct._fields_]


class RigidCModel(CallsThroughDescriptor):
    """A compiled rigid model read through its descriptor; call(slot, *inputs) (float32
    arrays for a library built with real "float", -DMG_REAL_FLOAT)."""

    def __init__(self, lib_path: Path, arm: RigidArm, real: str = "double"):
        self.arm, self.real = arm, real
        self.lib = ctypes.CDLL(str(lib_path))
        self.desc = d = (RigidModelStructF if real == "float" else RigidModelStruct).in_dll(
            self.lib, f"{arm.cname}_model")
        if d.n != arm.n:
            raise BuildError(f"descriptor has n = {d.n}, the arm {arm.n}")
        self.iw = (ctypes.c_longlong * max(d.sz_iw, 1))()
        self.w = (REAL_TYPES[real][0] * max(d.sz_w, 1))()
        n = arm.n
        self.shapes = {"mass": [(n, n)], "bias": [(n,)], "gravity_torque": [(n,)],
                       "nle": [(n,)], "id": [(n,)], "fk": [(3,), (3, 3)],
                       "jac": [(6, n)], "mass_s": [(n, n)], "nle_s": [(n,)],
                       "fd": [(n,)], "fd_derivs": [(n,), (n, n), (n, n), (n, n)]}
        ev = _EVALF if real == "float" else _EVAL
        self._fns = {s: (ev(getattr(d, s).eval), getattr(d, s)) for s in SLOTS
                     if getattr(d, s).eval}
        self._sizes_in = {"mass": [n], "bias": [n, n], "gravity_torque": [n], "nle": [n, n],
                          "id": [n, n, n], "fk": [n], "jac": [n], "mass_s": [n, n],
                          "nle_s": [n, n, n], "fd": [n, n, n], "fd_derivs": [n, n, n]}
        _batch_signature(self.lib, REAL_TYPES[real][0])
        self.gravity = np.ctypeslib.as_array(d.gravity, (3,)).copy()
        self.body_mass = np.ctypeslib.as_array(d.body_mass, (n,)).copy()
        self.joint_names = [d.joint_names[i].decode() for i in range(n)]
        self.end_frame = d.end_frame.decode()


# ------------------------------------------------------------------ runtime structs

_P = ctypes.POINTER(ctypes.c_double)


class WorkSize(ctypes.Structure):
    """mg_worksize (mg_work.h)."""
    _fields_ = [("n_real", ctypes.c_size_t), ("n_int", ctypes.c_size_t)]


class FFArgs(ctypes.Structure):
    """mg_ff_args (mg_ff.h): the parameters of every feedforward method."""
    _fields_ = [(k, ctypes.c_double) for k in ("mu", "lambda", "Ts", "damping", "zeta",
                                                 "joint_damping", "sigma_min", "delta")] + [
        ("theta_star", _P)]


class MtipParams(ctypes.Structure):
    """mg_mtip_params (mg_mtip.h)."""
    _fields_ = [("mu", ctypes.c_double), ("lambda", ctypes.c_double), ("D", _P),
                ("Ts", ctypes.c_double)]


class ModalParams(ctypes.Structure):
    """mg_mtip_modal_params (mg_mtip.h)."""
    _fields_ = [("mu", ctypes.c_double), ("lambda", ctypes.c_double), ("Ts", ctypes.c_double),
                ("damping", ctypes.c_double), ("zeta", ctypes.c_double), ("joint_damping", ctypes.c_double),
                ("theta_star", _P)]


class IOParams(ctypes.Structure):
    """mg_io_params (mg_mtip.h)."""
    _fields_ = [("lambda", ctypes.c_double), ("Ts", ctypes.c_double), ("D", _P),
                ("sigma_min", ctypes.c_double), ("delta", ctypes.c_double)]


class LoopParams(ctypes.Structure):
    """mg_loop_params (mg_loop.h)."""
    _fields_ = [("Kp", _P), ("Kd", _P), ("Ts", ctypes.c_double), ("tau_max", ctypes.c_double),
                ("quantum", ctypes.c_double), ("noise", ctypes.c_double),
                ("seed", ctypes.c_uint64), ("friction", _P), ("bandwidth", ctypes.c_double),
                ("delay", ctypes.c_int)]


class Rng(ctypes.Structure):
    """mg_rng (mg_loop.h): the encoder-noise generator's state."""
    _fields_ = [("s", ctypes.c_uint64 * 4), ("spare", ctypes.c_double), ("has_spare", ctypes.c_int)]


class CtlParams(ctypes.Structure):
    """mg_ctl_params (mg_ctl.h)."""
    _fields_ = [("law", ctypes.c_int), ("Kp", _P), ("Kd", _P), ("J", _P), ("Ts", ctypes.c_double),
                ("nsub", ctypes.c_int), ("plant_scale", _P), ("tau_max", ctypes.c_double),
                ("friction", _P)]


class CtlState(ctypes.Structure):
    """mg_ctl (mg_ctl.h)."""
    _fields_ = ([("m", ctypes.c_void_p), ("n", ctypes.c_int), ("law", ctypes.c_int),
                 ("nsub", ctypes.c_int), ("Ts", ctypes.c_double), ("tau_max", ctypes.c_double),
                 ("k", ctypes.c_long)]
                + [(f, _P) for f in ("Kp", "Kd", "J", "scale", "z", "zs", "zt", "k1", "k2", "k3",
                                     "k4", "M", "b", "tau", "u", "mw")]
                + [("miw", ctypes.POINTER(ctypes.c_longlong)), ("fr", _P)])


# C type name -> (ctypes mirror, header declaring it); tests/test_cabi.py compiles a
# program printing sizeof and every offsetof of these from the headers
LAYOUTS = {
    "mg_function": (_Fn, "mg_model.h"), "mg_model": (_Model, "mg_model.h"),
    "mg_rigid_model": (RigidModelStruct, "mg_rigid_model.h"),
    "mg_worksize": (WorkSize, "mg_work.h"), "mg_ff_args": (FFArgs, "mg_ff.h"),
    "mg_mtip_params": (MtipParams, "mg_mtip.h"),
    "mg_mtip_modal_params": (ModalParams, "mg_mtip.h"),
    "mg_io_params": (IOParams, "mg_mtip.h"), "mg_loop_params": (LoopParams, "mg_loop.h"),
    "mg_rng": (Rng, "mg_loop.h"),
    "mg_ctl_params": (CtlParams, "mg_ctl.h"), "mg_ctl": (CtlState, "mg_ctl.h"),
}


def ptr(a):
    """A float64 C-contiguous numpy array as double*."""
    assert a.dtype == np.float64 and a.flags["C_CONTIGUOUS"]
    return a.ctypes.data_as(_P)


def status_names(lib) -> dict[int, str]:
    """Status code -> name, read from the library's mg_status_str (mg_status.h), so the
    names exist in one place: the C."""
    fn = lib.mg_status_str
    fn.restype = ctypes.c_char_p
    fn.argtypes = [ctypes.c_int]
    names, code = {}, 0
    while True:
        s = fn(code).decode()
        if s == "unknown status":
            return names
        names[code] = s
        code += 1


class StatusError(RuntimeError):
    """A C runtime call failed; `status` is its mg_status code, `done` the samples done."""

    def __init__(self, lib, what: str, status: int, done=None):
        self.status, self.done = status, done
        at = f" at sample {done}" if done is not None else ""
        name = status_names(lib).get(status, "unknown status")
        super().__init__(f"{what} failed{at}: {name} (status {status})")
