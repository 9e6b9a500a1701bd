"""`modelgen export ROBOT --casadi FILE`: the model's dynamics as serialised CasADi
Functions for NMPC and estimation tools (docs/forward_dynamics.md).

Two files are written (CasADi's Function.save; load with casadi.Function.load, no
modelgen needed):

* FILE, the explicit ODE  `<model>_ode`:  (x, u) -> (xdot),
  x = [q; qd] (2 n_q), u = tau (N joint torques; n for a URDF arm), xdot = [qd; qdd]
  with qdd = fd(q, qd, tau), the expression the generated C's `fd` slot is made of;
* FILE with `_implicit` before its suffix, the implicit form `<model>_dae`:
  (xdot, x, u) -> (res), res = [xdot_q - qd; M(q) xdot_qd - (B tau - h - K q - D qd)]
  (URDF: B = I, h + g from the RNEA, K = D = 0), zero exactly on the trajectories of the
  explicit form; no factorisation inside, for collocation and implicit integrators.

Both are SX Functions: CasADi's AD works on them after loading (jacobian, jtimes), and
`Function.generate` turns them into C again.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np


def implicit_path(path: Path) -> Path:
    path = Path(path)
    return path.with_name(f"{path.stem}_implicit{path.suffix}")


def functions(model) -> tuple[ca.Function, ca.Function]:
    """(explicit ODE, implicit residual) of a planar Robot or a URDF RigidArm."""
    from modelgen.description.urdf import RigidArm
    if isinstance(model, RigidArm):
        from modelgen.spatial.model import derive, functions as spatial_functions
        fns = {g.slot: g.fn for g in spatial_functions(model)}
        d = derive(model)
        n = N = model.n
        M_of, n_of = (ca.Function("M", [d.q], [d.M]),
                      ca.Function("nle", [d.q, d.qd], [d.nle]))
        K = D = np.zeros((n, n))
    else:
        from modelgen.planar.chain import derive
        from modelgen.planar.functions import functions as planar_functions
        fns = {g.slot: g.fn for g in planar_functions(model)}
        dv = derive(model)
        n, N = model.n_q, model.n_joints
        M_of = ca.Function("M", [dv.q], [dv.composite.M])
        n_of = ca.Function("h", [dv.q, dv.qd], [dv.composite.h])
        K, D = dv.K, dv.D
    m = model.cname
    x, u, xdot = ca.SX.sym("x", 2 * n), ca.SX.sym("u", N), ca.SX.sym("xdot", 2 * n)
    q, qd = x[:n], x[n:]
    qdd = fns["fd"](q, qd, u)
    ode = ca.Function(f"{m}_ode", [x, u], [ca.vertcat(qd, qdd)], ["x", "u"], ["xdot"],
                      {"cse": True})
    Bu = ca.vertcat(u, ca.SX(n - N, 1))
    res = ca.vertcat(xdot[:n] - qd,
                     ca.mtimes(M_of(q), xdot[n:]) + n_of(q, qd) + ca.mtimes(ca.DM(K), q)
                     + ca.mtimes(ca.DM(D), qd) - Bu)
    dae = ca.Function(f"{m}_dae", [xdot, x, u], [res], ["xdot", "x", "u"], ["res"],
                      {"cse": True})
    return ode, dae


def check_target(path) -> Path:
    """The output file, validated before any work (both files it names: FILE and the
    implicit form beside it): ValueError naming --casadi."""
    p = Path(path)
    if not str(path).strip():
        raise ValueError("--casadi: an empty file name")
    if p.exists() and p.is_dir():
        raise ValueError(f"--casadi {path}: is a folder; give a file name")
    imp = implicit_path(p)
    if imp.exists() and imp.is_dir():
        raise ValueError(f"--casadi {path}: the implicit form's file {imp} is a folder; "
                         "remove it or give another file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"--casadi {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"--casadi {path}: the folder {parent} is not writable")
    try:                # root passes os.access everywhere: try what _save will do
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", dir=parent)
    except OSError as e:
        raise ValueError(f"--casadi {path}: cannot write in the folder {parent} "
                         f"({e.strerror or e})") from None
    os.close(fd)
    os.unlink(probe)
    return p


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _save(fn: ca.Function, dest: Path) -> str:
    """Function.save into a temporary file beside dest (mode as an ordinary new file's:
    0666 less the umask); the caller renames it into place."""
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", dir=dest.parent)
    os.close(fd)
    try:
        fn.save(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return tmp


def export(model, path) -> list[Path]:
    """Both files saved to temporary files first, then renamed into place: a failure in
    either leaves neither target written."""
    dest = check_target(path)
    ode, dae = functions(model)
    out = [dest, implicit_path(dest)]
    tmps = []
    try:
        for fn, p in zip((ode, dae), out):
            tmps.append(_save(fn, p))
        for tmp, p in zip(tmps, out):
            os.replace(tmp, p)
    except BaseException:
        for tmp in tmps:
            Path(tmp).unlink(missing_ok=True)
        raise
    return out


def describe(model, paths) -> str:
    from modelgen.description.urdf import RigidArm
    arm = isinstance(model, RigidArm)
    n = model.n if arm else model.n_q
    N = model.n if arm else model.n_joints
    return (f"{model.name}: wrote {paths[0]} ({model.cname}_ode: x[{2 * n}], u[{N}] -> "
            f"xdot[{2 * n}]) and {paths[1]} ({model.cname}_dae: xdot[{2 * n}], x[{2 * n}], "
            f"u[{N}] -> res[{2 * n}]); x = [q; qd], u = tau")
