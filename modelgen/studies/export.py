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

With joint friction (`[[body]] friction`) the joint torque is tau - tau_f(qd_j)
(docs/identification.md's tau_f; tanh and exp in the expression); with an [actuator]
bandwidth the applied torques tau_a are N more states, x = [q; qd; tau_a] and
tau_a' = bandwidth (u - tau_a), u the commanded torque (docs/runtime.md, "Friction,
drive lag and delay"). The one-sample delay is a property of the sampling, not of the
ODE: `describe` says so; the caller applies u one controller sample late.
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
    bw, frs = _effects(model)
    nx = 2 * n + (N if bw else 0)
    x, u, xdot = ca.SX.sym("x", nx), ca.SX.sym("u", N), ca.SX.sym("xdot", nx)
    q, qd = x[:n], x[n:2 * n]
    tau = x[2 * n:] if bw else u                 # the applied torques
    if any(f is not None for f in frs):
        tau = tau - ca.vertcat(*[friction_torque(f, qd[j]) if f is not None else 0
                                 for j, f in enumerate(frs)])
    qdd = fns["fd"](q, qd, tau)
    rates = [qd, qdd] + ([bw * (u - x[2 * n:])] if bw else [])
    ode = ca.Function(f"{m}_ode", [x, u], [ca.vertcat(*rates)], ["x", "u"], ["xdot"],
                      {"cse": True})
    Bu = ca.vertcat(tau, ca.SX(n - N, 1))
    res = [xdot[:n] - qd,
           ca.mtimes(M_of(q), xdot[n:2 * n]) + n_of(q, qd) + ca.mtimes(ca.DM(K), q)
           + ca.mtimes(ca.DM(D), qd) - Bu]
    if bw:
        res.append(xdot[2 * n:] - bw * (u - x[2 * n:]))
    res = ca.vertcat(*res)
    dae = ca.Function(f"{m}_dae", [xdot, x, u], [res], ["xdot", "x", "u"], ["res"],
                      {"cse": True})
    return ode, dae


def _effects(model):
    """([actuator] bandwidth or 0, each joint's Friction or None) of a planar Robot; a
    URDF arm has neither."""
    from modelgen.description.urdf import RigidArm
    if isinstance(model, RigidArm):
        return 0.0, []
    act = model.actuator
    return (float(act.bandwidth) if act and act.bandwidth else 0.0,
            [b.friction for b in model.bodies])


def friction_torque(f, w):
    """tau_f(w) of a Friction (docs/identification.md), as a CasADi expression."""
    s = f.coulomb if f.stribeck is None else f.stribeck
    lev = f.coulomb + (s - f.coulomb) * ca.exp(-(w / f.stribeck_velocity) ** 2)
    return f.viscous * w + lev * ca.tanh(w / f.velocity)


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
    bw, frs = _effects(model)
    nx = 2 * n + (N if bw else 0)
    text = (f"{model.name}: wrote {paths[0]} ({model.cname}_ode: x[{nx}], u[{N}] -> "
            f"xdot[{nx}]) and {paths[1]} ({model.cname}_dae: xdot[{nx}], x[{nx}], "
            f"u[{N}] -> res[{nx}]); "
            + ("x = [q; qd; tau_a] (the drives' lag), u = the commanded tau" if bw
               else "x = [q; qd], u = tau"))
    if any(f is not None for f in frs):
        text += "; with the joint friction"
    act = getattr(model, "actuator", None)
    if act is not None and act.delay:
        text += ("\n[actuator] delay = 1 is not in the ODE (a sampling effect): apply u "
                 "one controller sample late")
    return text
