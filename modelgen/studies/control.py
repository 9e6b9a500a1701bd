"""Python front end of runtime_c/mg_ctl: CT, FED and RFED loops on rigid arms (URDF).

The C does the simulation (one mg_ctl_run call per run, against the generated rigid
model); this module compiles it, builds the trajectory, picks gains and J, and reports
the maximum position and velocity error per joint in the layout of Khosla and Kanade's
Table 2 (docs/theory.md section 7.2).

    res = simulate("dd-arm", "ct", "khosla-t1", mass_scale=1.0)
    print(table([simulate("dd-arm", law) for law in ("ct", "rfed", "fed")]))
"""
from __future__ import annotations

import csv
import ctypes
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from modelgen.description import urdf
from modelgen.native.build import BuildError, build_with_runtime
from modelgen.native.cabi import CtlParams, CtlState, RigidModelStruct, StatusError, WorkSize
from modelgen.native.cabi import ptr as _ptr
from modelgen.spatial import model as spatial

SOURCES = ("mg_linalg.c", "mg_ctl.c")
LAWS = {"ct": 0, "fed": 1, "rfed": 2}
LAW_NAMES = {"ct": "CT", "fed": "FED", "rfed": "RFED"}
TRAJECTORIES = ("khosla-t1",)
# Table 1 of the paper, joints 1..6 (k_v = 2 sqrt(k_p), critically damped)
KP = (40.0, 58.0, 400.0, 2800.0, 1200.0, 3000.0)
KD = (12.6, 15.2, 40.0, 106.0, 69.3, 110.0)
# the paper's Table 2 (trajectory T1, measured on the CMU DD Arm II): joint -> law ->
# (max position error rad, max velocity error rad/s)
PAPER_TABLE2 = {1: {"ct": (0.082, 0.35), "rfed": (0.03, 0.20), "fed": (0.036, 0.40)},
                2: {"ct": (0.11, 0.55), "rfed": (0.18, 0.88), "fed": (0.13, 0.58)},
                3: {"ct": (0.008, 0.008), "rfed": (0.026, 0.23), "fed": (0.056, 0.2)}}

_P = ctypes.POINTER(ctypes.c_double)


class ControlError(StatusError):
    """A control runtime call returned a non-zero mg_status (named by the library)."""


# ------------------------------------------------------------------ building

def build(arm: urdf.RigidArm, extra=("-O2",)) -> Path:
    """Shared library of mg_ctl + mg_linalg + the arm's generated C (cached per process)."""
    # imported here: emitting pulls in jinja2, which a run of a built controller (and
    # every `simulate` that only reads TRAJECTORIES) should not pay for
    from modelgen.emit import spatial as emit_spatial
    return build_with_runtime(lambda: emit_spatial.render(arm), arm.cname, SOURCES, "the control runtime",
                              extra)




class Controller:
    """The compiled control runtime of one arm."""

    def __init__(self, arm: urdf.RigidArm):
        self.arm = arm
        self.lib = ctypes.CDLL(str(build(arm)))
        self.model = RigidModelStruct.in_dll(self.lib, f"{arm.cname}_model")
        if self.model.n != arm.n:
            raise BuildError(f"descriptor has n = {self.model.n}, the arm {arm.n}")
        L = self.lib
        L.mg_ctl_work_size.restype = WorkSize
        L.mg_ctl_work_size.argtypes = [ctypes.c_void_p]
        L.mg_ctl_run.argtypes = [ctypes.c_void_p, ctypes.c_void_p, _P, _P, ctypes.c_long, _P, _P,
                                 _P, _P, _P, _P, ctypes.POINTER(ctypes.c_long), _P, ctypes.c_size_t,
                                 ctypes.POINTER(ctypes.c_longlong), ctypes.c_size_t]

    def run(self, law: str, q_d, qd_d, qdd_d, Kp, Kd, J=None, Ts=2e-3, nsub=4,
            plant_scale=None, tau_max=0.0, q0=None, qd0=None) -> dict:
        """K ticks; q_d, qd_d, qdd_d are K x n. Returns tau, q, qd (K x n, plant at t_k)."""
        n = self.arm.n
        if law not in LAWS:
            raise ValueError(f"unknown loop {law!r} (choose from {', '.join(LAWS)})")
        ref = [np.ascontiguousarray(np.asarray(a, float)) for a in (q_d, qd_d, qdd_d)]
        K = ref[0].shape[0]
        for a in ref:
            if a.shape != (K, n):
                raise ValueError(f"references must be {K} x {n}, got {a.shape}")
        vec = lambda x, d: np.ascontiguousarray(np.asarray(d if x is None else x, float).ravel())
        Kp, Kd = vec(Kp, None), vec(Kd, None)
        Jv = vec(J, np.zeros(n))
        sc = None if plant_scale is None else vec(plant_scale, None)
        q0 = vec(q0, ref[0][0] if K else np.zeros(n))
        qd0 = vec(qd0, ref[1][0] if K else np.zeros(n))
        for nm, a in (("Kp", Kp), ("Kd", Kd), ("J", Jv), ("q0", q0), ("qd0", qd0)) + (
                (("plant_scale", sc),) if sc is not None else ()):
            if a.size != n:
                raise ValueError(f"{nm} needs {n} entries, got {a.size}")
        fr = friction_values(self.arm)
        p = CtlParams(LAWS[law], _ptr(Kp), _ptr(Kd), _ptr(Jv), Ts, nsub,
                      _ptr(sc) if sc is not None else ctypes.cast(None, _P), tau_max,
                      _ptr(fr) if fr is not None else ctypes.cast(None, _P))
        out = {k: np.zeros((K, n)) for k in ("tau", "q", "qd")}
        ws = self.lib.mg_ctl_work_size(ctypes.byref(self.model))
        rw = np.zeros(max(ws.n_real, 1))
        iw = (ctypes.c_longlong * max(ws.n_int, 1))()
        done = ctypes.c_long(0)
        st = self.lib.mg_ctl_run(ctypes.byref(self.model), ctypes.byref(p), _ptr(q0), _ptr(qd0),
                                 K, *(_ptr(a) for a in ref), _ptr(out["tau"]), _ptr(out["q"]),
                                 _ptr(out["qd"]), ctypes.byref(done), _ptr(rw), ws.n_real, iw,
                                 ws.n_int)
        if st:
            raise ControlError(self.lib, f"{LAW_NAMES[law]} run of {self.arm.name}", st,
                               done.value)
        return out


def friction_values(arm):
    """The URDF joints' friction (<dynamics damping friction>, urdf.Body.friction) as
    mg_ctl_params.friction takes it (MG_CTL_FRICTION values per joint, mg_loop's layout),
    or None when no joint has any (the plant without friction, bit for bit)."""
    from modelgen.native.runtime import plant_effects
    return plant_effects(arm)[0]


class Stepper:
    """Tick-by-tick use of mg_ctl (init, torque, step) with the caller-owned workspace;
    methods return the C status code (0 ok) so callers and tests see it directly."""

    def __init__(self, ctl: Controller, law: str, Kp, Kd, J=None, Ts=2e-3, nsub=4,
                 plant_scale=None, tau_max=0.0, q0=None, qd0=None, n_real=None, n_int=None):
        L = ctl.lib
        self.ctl, self.n = ctl, ctl.arm.n
        L.mg_ctl_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, _P, _P, _P,
                                  ctypes.c_size_t, ctypes.POINTER(ctypes.c_longlong),
                                  ctypes.c_size_t]
        L.mg_ctl_step.argtypes = [ctypes.c_void_p, _P, _P, _P, _P, _P, _P]
        L.mg_ctl_torque.argtypes = [ctypes.c_void_p, _P, _P, _P, _P, _P, _P]
        n = self.n
        arr = lambda x, d=None: None if x is None and d is None else np.ascontiguousarray(
            np.asarray(d if x is None else x, float).ravel())
        self._keep = [arr(Kp), arr(Kd), arr(J), arr(plant_scale), arr(q0, np.zeros(n)),
                      arr(qd0), friction_values(ctl.arm)]
        Kp, Kd, J, sc, q0, qd0, fr = self._keep
        nul = ctypes.cast(None, _P)
        self.params = CtlParams(LAWS.get(law, law) if isinstance(law, str) else law, _ptr(Kp),
                              _ptr(Kd), _ptr(J) if J is not None else nul, Ts, nsub,
                              _ptr(sc) if sc is not None else nul, tau_max,
                              _ptr(fr) if fr is not None else nul)
        ws = L.mg_ctl_work_size(ctypes.byref(ctl.model))
        self.n_real = ws.n_real if n_real is None else n_real
        self.n_int = ws.n_int if n_int is None else n_int
        self.rw = np.zeros(max(self.n_real, 1))
        self.iw = (ctypes.c_longlong * max(self.n_int, 1))()
        self.state = CtlState()
        self.status = L.mg_ctl_init(ctypes.byref(self.state), ctypes.byref(ctl.model),
                                    ctypes.byref(self.params), _ptr(q0),
                                    _ptr(qd0) if qd0 is not None else nul, _ptr(self.rw),
                                    self.n_real, self.iw, self.n_int)

    def step(self, q_d, qd_d, qdd_d, tau, q=None, qd=None) -> int:
        nul = ctypes.cast(None, _P)
        ins = [np.ascontiguousarray(np.asarray(a, float)) for a in (q_d, qd_d, qdd_d)]
        return self.ctl.lib.mg_ctl_step(ctypes.byref(self.state), *(_ptr(a) for a in ins),
                                        _ptr(tau), _ptr(q) if q is not None else nul,
                                        _ptr(qd) if qd is not None else nul)

    def torque(self, q, qd, q_d, qd_d, qdd_d, tau) -> int:
        ins = [np.ascontiguousarray(np.asarray(a, float)) for a in (q, qd, q_d, qd_d, qdd_d)]
        return self.ctl.lib.mg_ctl_torque(ctypes.byref(self.state), *(_ptr(a) for a in ins),
                                          _ptr(tau))


_controllers: dict = {}


def controller(arm: urdf.RigidArm) -> Controller:
    if arm not in _controllers:
        _controllers[arm] = Controller(arm)
    return _controllers[arm]


# ------------------------------------------------------------------ trajectories

@dataclass
class Trajectory:
    name: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def T(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


def _blend(t, t0, tb):
    """Quintic smoothstep S(s), its integral and derivative, s = (t - t0) / tb."""
    s = np.clip((t - t0) / tb, 0.0, 1.0)
    S = s ** 3 * (10 - 15 * s + 6 * s * s)
    dS = 30 * s ** 2 * (1 - s) ** 2 / tb
    P = tb * (s ** 4 * (2.5 - 3 * s + s * s)) + np.maximum(t - (t0 + tb), 0.0)
    return S, P, dS


def khosla_t1(n: int, Ts: float = 2e-3, T: float = 3.5) -> Trajectory:
    """Trajectory T1 of Khosla and Kanade as reconstructed in docs/theory.md section 7.2.

    Joint 1: 0 -> 1.5 rad, joint 2: 0 -> -1.5 rad, linear ramps over [0.5, 1.25] s and
    [2.0, 2.75] s (2 rad/s) with a 0.75 s hold between; each corner is joined by a 0.5 s
    blend centred on it whose velocity is a quintic smoothstep (acceleration continuous,
    zero at the blend ends), which gives exactly the stated peaks 2 rad/s and 7.5 rad/s^2
    and constant speed over 0.75-1.0 s and 2.25-2.5 s. Other joints hold zero.
    """
    if n < 2:
        raise ValueError("khosla-t1 moves joints 1 and 2: the arm needs at least 2 joints")
    t = np.arange(int(round(T / Ts)) + 1) * Ts
    V, tb = 2.0, 0.5
    corners = ((0.5, +V), (1.25, -V), (2.0, -V), (2.75, +V))
    p = np.zeros_like(t)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for tc, dv in corners:
        S, P, dS = _blend(t, tc - tb / 2, tb)
        p += dv * P
        v += dv * S
        a += dv * dS
    q, qd, qdd = (np.zeros((len(t), n)) for _ in range(3))
    for j, sgn in ((0, 1.0), (1, -1.0)):
        q[:, j], qd[:, j], qdd[:, j] = sgn * p, sgn * v, sgn * a
    return Trajectory("khosla-t1", t, q, qd, qdd)


def trajectory(name: str, n: int, Ts: float = 2e-3) -> Trajectory:
    if name == "khosla-t1":
        return khosla_t1(n, Ts)
    raise ValueError(f"unknown trajectory {name!r} (choose from {', '.join(TRAJECTORIES)})")


# ------------------------------------------------------------------ runs

def gains(n: int, kp=None, kd=None):
    """Table 1 gains for joints 1..6 (joints beyond 6 repeat joint 6's)."""
    ext = lambda g: np.array([g[min(i, len(g) - 1)] for i in range(n)], float)
    kp = ext(KP) if kp is None else np.asarray(kp, float)
    kd = ext(KD) if kd is None else np.asarray(kd, float)
    if kp.size != n or kd.size != n:
        raise ValueError(f"--kp and --kd need {n} values each, got {kp.size} and {kd.size}")
    return kp, kd


def typical_J(arm: urdf.RigidArm, q_typ=None) -> np.ndarray:
    """J = diag M(q_typ) of the model (default q_typ = 0, the arm's zero position)."""
    q = np.zeros(arm.n) if q_typ is None else np.asarray(q_typ, float)
    return np.diag(spatial.evaluate(arm).mass(q)).copy()


def _scale(arm, mass_scale):
    s = np.asarray(mass_scale, float).ravel()
    if s.size == 1:
        s = np.full(arm.n, float(s[0]))
    if s.size != arm.n:
        raise ValueError(f"mass_scale needs 1 or {arm.n} values, got {s.size}")
    if not np.all(np.isfinite(s)) or not np.all(s > 0):
        raise ValueError(f"mass_scale must be positive, got {s.tolist()}")
    return s


@dataclass
class SimResult:
    arm: urdf.RigidArm
    loop: str
    traj: Trajectory
    mass_scale: np.ndarray
    Kp: np.ndarray
    Kd: np.ndarray
    J: np.ndarray
    Ts: float
    out: dict
    pos_err: np.ndarray     # max |q_d - q| per joint
    vel_err: np.ndarray     # max |qd_d - qd| per joint
    wall_s: float
    extra: dict = field(default_factory=dict)


def _arm(robot) -> urdf.RigidArm:
    return robot if isinstance(robot, urdf.RigidArm) else urdf.load(robot)


def simulate(robot, loop: str, trajectory_name: str = "khosla-t1", mass_scale=1.0,
             Ts: float = 2e-3, kp=None, kd=None, J=None, nsub: int = 4,
             tau_max: float = 0.0) -> SimResult:
    """One loop on one arm: robot is a RigidArm, a bundled name or a URDF path.

    mass_scale (scalar or n values) multiplies the plant's body inertias; the controller
    keeps the nominal model. J defaults to diag M(0)."""
    arm = _arm(robot)
    if loop not in LAWS:
        raise ValueError(f"unknown loop {loop!r} (choose from {', '.join(LAWS)})")
    tr = trajectory(trajectory_name, arm.n, Ts)
    Kp, Kd = gains(arm.n, kp, kd)
    Jv = typical_J(arm) if J is None else np.asarray(J, float)
    s = _scale(arm, mass_scale)
    c = controller(arm)
    t0 = time.perf_counter()
    out = c.run(loop, tr.q, tr.qd, tr.qdd, Kp, Kd, Jv, Ts=Ts, nsub=nsub,
                plant_scale=None if np.all(s == 1.0) else s, tau_max=tau_max)
    wall = time.perf_counter() - t0
    pe = np.abs(tr.q - out["q"]).max(axis=0)
    ve = np.abs(tr.qd - out["qd"]).max(axis=0)
    return SimResult(arm, loop, tr, s, Kp, Kd, Jv, Ts, out, pe, ve, wall)


def compare(robot, loops=("ct", "rfed", "fed"), **kw) -> list:
    """The paper's comparison: the same run for each law (Table 2's column order)."""
    arm = _arm(robot)
    return [simulate(arm, lp, **kw) for lp in loops]


def table(results, joints=None) -> str:
    """Table 2 layout: per joint, max position error (rad) and max velocity error (rad/s)
    for each law side by side."""
    if not results:
        return ""
    r0 = results[0]
    n = r0.arm.n
    joints = range(n) if joints is None else joints
    sc = r0.mass_scale
    mis = ("exact model" if np.all(sc == 1.0) else
           "plant body inertias x " + (f"{sc[0]:g}" if np.all(sc == sc[0]) else
                                       ", ".join(f"{v:g}" for v in sc)))
    lines = [f"{r0.arm.name}, trajectory {r0.traj.name}, Ts = {r0.Ts:g} s ({1 / r0.Ts:g} Hz), "
             f"{mis}; J = diag({', '.join(f'{v:.4g}' for v in r0.J)})",
             "Maximum tracking errors (Table 2 layout)",
             f"{'':<10}" + "".join(f"{LAW_NAMES[r.loop]:^26}" for r in results),
             f"{'':<10}" + "".join(f"{'Pos Error':>13}{'Vel Error':>13}" for _ in results),
             f"{'Joint No.':<10}" + "".join(f"{'(rad)':>13}{'(rad/s)':>13}" for _ in results)]
    for j in joints:
        lines.append(f"{j + 1:<10}" + "".join(f"{r.pos_err[j]:>13.3g}{r.vel_err[j]:>13.3g}"
                                              for r in results))
    lines.append("peak |tau| [N m]: " + "; ".join(
        f"{LAW_NAMES[r.loop]} " + ", ".join(f"{v:.3g}" for v in np.abs(r.out['tau']).max(axis=0))
        for r in results))
    lines.append(f"wall time of the C simulations: "
                 f"{sum(r.wall_s for r in results) * 1e3:.1f} ms ({len(r0.traj.t)} ticks each)")
    return "\n".join(lines)


def as_json(results) -> dict:
    r0 = results[0]
    # field names: docs/architecture.md, one spelling per concept
    return {"robot": r0.arm.name, "manoeuvre": r0.traj.name, "Ts": r0.Ts,
            "mass_scale": r0.mass_scale.tolist(), "J": r0.J.tolist(), "kp": r0.Kp.tolist(),
            "kd": r0.Kd.tolist(), "samples": int(len(r0.traj.t)),
            "loops": {r.loop: {"max_position_error_rad": r.pos_err.tolist(),
                               "max_velocity_error_rad_s": r.vel_err.tolist(),
                               "peak_torque_Nm": np.abs(r.out["tau"]).max(axis=0).tolist(),
                               "wall_s": r.wall_s} for r in results}}


def write(results, out_dir) -> list:
    """timeseries_<loop>.csv, summary.json and PNG plots of the errors and torques."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r0 = results[0]
    n, t = r0.arm.n, r0.traj.t
    files = []
    for r in results:
        f = out_dir / f"timeseries_{r.loop}.csv"
        cols = (["t"] + [f"q_d_{j + 1}" for j in range(n)] + [f"q_{j + 1}" for j in range(n)]
                + [f"qd_d_{j + 1}" for j in range(n)] + [f"qd_{j + 1}" for j in range(n)]
                + [f"tau_{j + 1}" for j in range(n)])
        data = np.column_stack([t, r.traj.q, r.out["q"], r.traj.qd, r.out["qd"], r.out["tau"]])
        with open(f, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for row in data:
                w.writerow([repr(float(v)) for v in row])
        files.append(f)
    f = out_dir / "summary.json"
    f.write_text(json.dumps(as_json(results), indent=2) + "\n")
    files.append(f)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    shown = [j for j in range(n) if j < 3] or list(range(n))
    title = f"{r0.arm.name} {r0.traj.name}"
    for key, lab, unit, fname in (("q", "position error", "rad", "position_errors.png"),
                                  ("qd", "velocity error", "rad/s", "velocity_errors.png")):
        ref = r0.traj.q if key == "q" else r0.traj.qd
        fig, axs = plt.subplots(len(shown), 1, figsize=(7, 2.2 * len(shown)), sharex=True,
                                squeeze=False)
        for i, j in enumerate(shown):
            for r in results:
                axs[i, 0].plot(t, ref[:, j] - r.out[key][:, j], label=LAW_NAMES[r.loop])
            axs[i, 0].set_ylabel(f"joint {j + 1} [{unit}]")
            axs[i, 0].grid(True, alpha=0.3)
        axs[0, 0].legend()
        axs[0, 0].set_title(f"{title}: {lab} (desired - actual)")
        axs[-1, 0].set_xlabel("t [s]")
        fig.tight_layout()
        files.append(out_dir / fname)
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    fig, axs = plt.subplots(len(shown), 1, figsize=(7, 2.2 * len(shown)), sharex=True,
                            squeeze=False)
    for i, j in enumerate(shown):
        for r in results:
            axs[i, 0].plot(t, r.out["tau"][:, j], label=LAW_NAMES[r.loop])
        axs[i, 0].set_ylabel(f"tau_{j + 1} [N m]")
        axs[i, 0].grid(True, alpha=0.3)
    axs[0, 0].legend()
    axs[0, 0].set_title(f"{title}: applied torques")
    axs[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    files.append(out_dir / "torques.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    fig, axs = plt.subplots(2, 1, figsize=(7, 4.4), sharex=True)
    for j in range(min(n, 2)):
        axs[j].plot(t, r0.traj.q[:, j], "k--", label="desired")
        for r in results:
            axs[j].plot(t, r.out["q"][:, j], label=LAW_NAMES[r.loop])
        axs[j].set_ylabel(f"joint {j + 1} [rad]")
        axs[j].grid(True, alpha=0.3)
    axs[0].legend()
    axs[0].set_title(f"{title}: position tracking")
    axs[-1].set_xlabel("t [s]")
    fig.tight_layout()
    files.append(out_dir / "position_tracking.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files
