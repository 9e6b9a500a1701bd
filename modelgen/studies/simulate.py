"""`modelgen simulate`: a manoeuvre through the C runtimes, reported like thesis Table 6.8.

The C does the simulation (runtime.Runtime.simulate); this module picks the manoeuvre,
the start configuration and the gains, computes the error norms and writes the files.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from modelgen.description.inputs import check_period
from modelgen.studies.runs import Result, plant_build_s  # noqa: F401  (re-exported)
from modelgen.planar import kinematics
from modelgen.studies import manoeuvres
from modelgen.checks.metrics import metrics
from modelgen.native import feedforward as ffreg
from modelgen.native.runtime import Runtime
from modelgen.native.runtime import cached as runtime_cached
from modelgen.description.outputs import OUTPUTS
from modelgen.description.spec import Robot

# thesis PD gains (docs/theory.md sections 6 and 9), by number of joints
DEFAULT_GAINS = {3: ([125.0, 75.0, 60.0], [100.0, 50.0, 25.0]), 1: ([15.0], [25.0])}


@dataclass
class Settings:
    """One simulate run. `params` holds the feedforward parameters the user gave (names of
    modelgen.native.feedforward.PARAMS; the others take their defaults, and one that does
    not apply to `ff` is refused by `run`)."""
    ff: str = ffreg.DEFAULT
    model: str = "full"          # full | modal (modes frozen at theta_star)
    params: dict = field(default_factory=dict)
    Ts: float = 1e-3
    kp: list | None = None
    kd: list | None = None
    tau_max: float = 0.0
    quantum: float = 0.0
    noise: float = 0.0               # encoder angle noise, standard deviation [rad]; 0: none
    seed: int = 0                    # its stream (mg_loop.h), 0 <= seed < 2**64
    theta_star: list | None = None   # modal: frozen configuration (default: the end)
    theta0: list | None = None       # start joint angles, or the IK's guess (branch)
    # plant/model mismatch: keyword arguments of modelgen.studies.mismatch.perturb
    # (plant_payload, plant_ei_scale, plant_armature_scale, description); None: plant = model
    plant: dict | None = None

    def resolved(self) -> dict:
        """Every parameter of the method, checked, with defaults filled in."""
        return ffreg.resolve(self.ff, self.params, self.model)


def _bundled(robot: Robot) -> bool:
    return _bundled_source(robot.source)


@lru_cache(maxsize=256)
def _bundled_source(source: str) -> bool:     # resolving paths costs, once per source
    from modelgen.description.spec import ROBOTS_DIR
    try:
        return Path(source).resolve().parent == ROBOTS_DIR.resolve()
    except (OSError, ValueError):
        return False


def solvers() -> dict:
    """The solver of each offline method of the registry (Method.offline): a function
    (robot, traj, theta0, settings, values, kp, kd, runtime, plant) -> Result."""
    from modelgen.studies import optimal
    return {"optimal": optimal.run}


def gains(robot: Robot, s: Settings):
    """The PD gains: given, or the thesis' for the bundled robots they were tuned for. A
    robot of the user's gets no default: gains tuned for another arm can make its loop
    diverge (the thesis-3dof gains on a lighter 3-joint arm do)."""
    N = robot.n_joints
    kp, kd = s.kp, s.kd
    if kp is None or kd is None:
        if N not in DEFAULT_GAINS or not _bundled(robot):
            raise ValueError(f"--kp/--kd: {robot.name} needs PD gains, {N} of each "
                             f"(the defaults are the thesis' for its bundled robots only)")
        dkp, dkd = DEFAULT_GAINS[N]
        kp, kd = kp or dkp, kd or dkd
    if len(kp) != N or len(kd) != N:
        raise ValueError(f"--kp and --kd need {N} values each, got {len(kp)} and {len(kd)}")
    return np.array(kp, float), np.array(kd, float)




def trajectory(robot: Robot, name: str, Ts: float):
    check_period(Ts)
    if name in manoeuvres.MANOEUVRES:
        check_period(Ts, manoeuvres.MANOEUVRES[name].make(1e-2).T)
    if Path(name).suffix.lower() == ".csv" or Path(name).is_file():
        return manoeuvres.from_csv(name, Ts, n_out=robot.n_out,
                                   angles=OUTPUTS[robot.output].angles)
    return manoeuvres.get(name, robot, Ts)


_TRAJECTORIES: dict = {}


def _trajectory(robot: Robot, manoeuvre: str, Ts: float):
    """trajectory() checked reachable; a bundled manoeuvre is made and checked once per
    (robot, name, Ts) and shared read-only by the runs of a study (a CSV file is read
    every time: it may change)."""
    key = (id(robot), manoeuvre, float(Ts))      # by identity: hashing a Robot costs
    hit = _TRAJECTORIES.get(key)
    if hit is not None and hit[0] is robot and not Path(manoeuvre).is_file():
        return hit[1]
    traj = trajectory(robot, manoeuvre, Ts)
    manoeuvres.check_reachable(robot, traj)
    if manoeuvre in manoeuvres.MANOEUVRES and not Path(manoeuvre).is_file():
        for a in (traj.t, traj.p, traj.pd, traj.pdd):
            if isinstance(a, np.ndarray):
                a.setflags(write=False)
        if len(_TRAJECTORIES) > 64:
            _TRAJECTORIES.clear()
        _TRAJECTORIES[key] = (robot, traj)
    return traj


def check_ff(robot: Robot, ff: str | None) -> None:
    """The feedforward method's refusals for this robot (ValueError), shared by `simulate`
    and `fmu` so that both refuse the same combinations with the same message (the
    registry's rules, feedforward.check_robot)."""
    if ff in ffreg.METHODS:
        ffreg.check_robot(ff, robot)


def run(robot: Robot, manoeuvre: str, s: Settings, rt: Runtime | None = None) -> Result:
    values = s.resolved()
    if s.theta_star is not None and s.model != "modal":
        raise ValueError("--theta-star applies to --model modal only")
    # everything that can be refused is checked before the runtime is compiled; joint
    # friction and [actuator] act in the loop's plant (mg_loop.h), not in the inverse
    plant = _plant(robot, s)
    kinematics.check_invertible(robot)
    check_ff(robot, s.ff)
    guess = None
    if s.theta0 is not None:
        guess = np.asarray(s.theta0, float).ravel()
        if guess.size != robot.n_joints or not np.all(np.isfinite(guess)):
            raise ValueError(f"--theta0: {robot.name} needs {robot.n_joints} finite joint "
                             f"angles [rad], got {np.asarray(s.theta0).ravel().tolist()}")
    traj = _trajectory(robot, manoeuvre, s.Ts)
    kp, kd = gains(robot, s)
    # the start: the IK solution nearest --theta0 (which picks the branch), else on the
    # manoeuvre's suggested branch; the modal default theta* the end's nearest the start
    branch = None if guess is not None else getattr(traj, "branch", 1.0)
    theta0 = kinematics.ik(robot, traj.p[0], branch=branch, guess=guess)
    if robot.gravity is not None and s.ff in ("modified-tip", "inner-outer", "optimal"):
        # under gravity the run starts at rest in the static equilibrium (the runtimes'
        # init): the joint angles whose sagging arm puts the tip at p_d(0), so that it
        # starts without an offset or a transient (docs/theory.md section 1.9)
        from modelgen.planar.equilibrium import ik_at_rest
        theta0 = ik_at_rest(robot, traj.p[0], theta0)
    if s.ff == "modified-tip" and s.model == "full":
        # with the runtime in the build cache, D_ff, M and J come from the compiled model
        # (a warm run derives nothing); a cold one checks first, before compiling
        if rt is None and runtime_cached(robot):
            rt = Runtime(robot)
        check_zero_dynamics(robot, traj, values, theta0,
                            eig=getattr(rt, "eigenvalues_batch", None), runtime=rt)
    if not ffreg.METHODS[s.ff].causal:   # offline (e.g. studies/optimal.py), then the C loop
        return solvers()[s.ff](robot, traj, theta0, s, values, kp, kd, rt, plant)
    kind = ffreg.METHODS[s.ff].c_name(s.model)
    ts = None
    if s.model == "modal":
        ts = s.theta_star if s.theta_star is not None else kinematics.ik(
            robot, traj.p[-1], branch=branch, guess=theta0)
        ts = np.asarray(ts, float)
    rt = rt or Runtime(robot)
    plant_build = plant_build_s(rt, plant)     # not part of the simulation's wall time
    t0 = time.perf_counter()
    out = rt.simulate((traj.p, traj.pd, traj.pdd), ff=kind, theta0=theta0, params=values,
                      Ts=s.Ts, Kp=kp, Kd=kd, tau_max=s.tau_max, quantum=s.quantum,
                      theta_star=ts, plant=plant, noise=s.noise, seed=s.seed)
    wall = time.perf_counter() - t0
    ffm = metrics(traj.t, traj.p, out["p_ff"], out["tau_ff"])
    clm = metrics(traj.t, traj.p, out["p_tip"], out["tau"])
    return Result(robot, s, traj, theta0, out, ffm, clm, wall, values,
                  extra={} if plant is None else {"plant": plant,
                                                  "plant_build_s": plant_build})


def _plant(robot: Robot, s: Settings) -> Robot | None:
    """The plant's description (studies/mismatch.py), None when it is the model's."""
    if not s.plant:
        return None
    from modelgen.studies import mismatch
    p = mismatch.perturb(robot, **s.plant)
    return None if p == robot else p


class ZeroDynamicsUnstable(ValueError):
    """The requested mu makes the modified-tip inverse unstable somewhere on the path."""


_PATHS: dict = {}
_VERDICTS: dict = {}


def _path_configurations(robot: Robot, P: np.ndarray, theta0) -> np.ndarray:
    """Rigid IK of the tip samples P, each solved from the previous one (from theta0);
    cached per (robot, samples, start): a study repeats them run after run."""
    key = (id(robot), P.tobytes(), np.asarray(theta0, float).tobytes())
    if key not in _PATHS or _PATHS[key][0] is not robot:
        th, rows = np.asarray(theta0, float), []
        for p in P:
            th = kinematics.ik(robot, p, guess=th)
            rows.append(th)
        if len(_PATHS) > 256:
            _PATHS.clear()
        _PATHS[key] = (robot, np.array(rows))
    return _PATHS[key][1]


def check_zero_dynamics(robot: Robot, traj, values: dict, theta0, points: int = 41,
                        eig=None, runtime=None) -> None:
    """Before a modified-tip run: A~_mu (docs/theory.md section 3.3) at rest at `points`
    configurations along the path (rigid IK of the desired tip, each solved from the
    previous one) must be Hurwitz at the requested mu. Where it is not, the run would
    diverge part-way ("singular matrix" at some step); instead say so now, with mu_max
    there. All configurations in one batched test (stability.rest_stability; `eig`: the
    runtime's batched eigenvalues when one is at hand); the path's IK and matrices are
    kept for the next run of the same path."""
    from modelgen.studies import stability
    if runtime is not None and hasattr(runtime, "rest_terms"):
        D = runtime.damping(values["damping"], values["zeta"], values["joint_damping"])
        terms = runtime.rest_terms
    else:
        from modelgen.planar.bodies import damping
        D = damping(robot, d=values["damping"], zeta=values["zeta"],
                    joint_damping=values["joint_damping"])
        terms = None
    mu, lambda_ = values["mu"], values["lambda"]
    ks = np.unique(np.linspace(0, len(traj.t) - 1, points).round().astype(int))
    ths = _path_configurations(robot, traj.p[ks], theta0)
    vkey = (id(robot), ths.tobytes(), float(mu), float(lambda_), D.tobytes())
    if vkey in _VERDICTS and _VERDICTS[vkey][0] is robot:
        stable = _VERDICTS[vkey][1]                   # this path, mu and D passed before
    else:
        stable = stability.rest_stability(robot, ths, mu, lambda_, D, eig=eig, terms=terms)
        if len(_VERDICTS) > 1024:
            _VERDICTS.clear()
        _VERDICTS[vkey] = (robot, stable)
    # all configurations in one batch; those that fail are checked (and reported) one by
    # one, in path order, as before
    for i in np.nonzero(~stable)[0]:
        k, th = ks[i], ths[i]
        try:
            ev = stability.eigenvalues(robot, th, mu, lambda_, D)
        except np.linalg.LinAlgError as e:
            raise ZeroDynamicsUnstable(f"the modified-tip inverse of {robot.name} cannot run "
                                       f"through t = {traj.t[k]:.3f} s of the manoeuvre: {e} "
                                       "(start elsewhere, or --theta0 for another branch)")
        if not stability.is_stable(ev):
            scan = stability.mu_max(robot, th, lambda_, D)
            raise ZeroDynamicsUnstable(
                f"--mu {mu:g}: the modified-tip inverse of {robot.name} is unstable at "
                f"t = {traj.t[k]:.3f} s of the manoeuvre (theta = "
                f"{np.round(th, 4).tolist()} rad), where mu_max = {scan.mu_max:.4f} "
                f"(lambda = {lambda_:g}, stable mu intervals "
                f"{[(round(a, 4), round(b, 4)) for a, b in scan.intervals]}); choose a "
                f"smaller --mu, more damping, or see `modelgen stability {robot.name} "
                f"--config ...`")


def _labels(robot: Robot):
    return list(OUTPUTS[robot.output].labels)


def _units(robot: Robot):
    return list(OUTPUTS[robot.output].units)


def describe(res: Result) -> str:
    """The method and every parameter it ran with, as one line."""
    s = res.settings
    if not res.params:
        return s.ff
    vals = ", ".join(f"{ffreg.PARAMS[k].option.lstrip('-')} = {v:g}" for k, v in res.params.items())
    return f"{s.ff} ({s.model} model; {vals})"


def table(res: Result) -> str:
    """Table 6.8 layout: per tip coordinate L_inf, L2, RMS and final error (x 1e-2 of the
    coordinate's unit), for the inverse model's own tip p_ff and the closed loop; peak torques."""
    r, s = res.robot, res.settings
    lab, un = _labels(r), _units(r)
    T = float(res.traj.t[-1] - res.traj.t[0]) if len(res.traj.t) > 1 else 0.0
    lines = [f"{r.name}, manoeuvre {res.traj.name}, feedforward {describe(res)}, "
             f"T = {res.traj.T:g} s, Ts = {s.Ts:g} s",
             f"{'tip error x 1e-2':<28}{'inverse model':>14}{'closed loop':>14}"]
    if "plant" in res.extra:
        from modelgen.studies.mismatch import describe as _mm
        lines.insert(1, f"plant/model mismatch: the plant is {_mm(s.plant)} "
                        "(the feedforward uses the nominal description)")
    if s.noise > 0:
        lines.insert(1, f"encoder noise: standard deviation {s.noise:g} rad on the measured "
                        f"joint angles, seed {s.seed} (rates: backward differences)")
    for i, (l, u) in enumerate(zip(lab, un)):
        rows = (("Linf", "L_inf", u, 1.0), ("L2", "L2", u + " s^1/2", 1.0),
                ("L2", "RMS", u, 1.0 / np.sqrt(T) if T > 0 else np.nan),
                ("final", "final", u, 1.0))
        for key, name, unit, f in rows:
            lines.append(f"{l + ' ' + name + ' [' + unit + ']':<28}"
                         f"{100 * f * res.ff_metrics[key][i]:>14.3f}"
                         f"{100 * f * res.cl_metrics[key][i]:>14.3f}")
    lines.append(f"{'peak torque':<28}{'inverse model':>14}{'closed loop':>14}")
    for j in range(r.n_joints):
        lines.append(f"{'|tau_' + str(j + 1) + '| [N m]':<28}"
                     f"{res.ff_metrics['tau_peak'][j]:>14.3f}{res.cl_metrics['tau_peak'][j]:>14.3f}")
    lines += res.extra.get("lines", [])    # method-specific (the optimal solver's report)
    lines.append("L2 = sqrt(integral of e^2 dt) over the manoeuvre, RMS = L2 / sqrt(T); "
                 "final = error at the last sample")
    lines.append(f"wall time of the C simulation: {res.wall_s * 1e3:.1f} ms "
                 f"({len(res.traj.t)} controller ticks)"
                 + (f"; the plant's library built separately in "
                    f"{res.extra['plant_build_s'] * 1e3:.1f} ms (cached after the first run)"
                    if "plant_build_s" in res.extra else ""))
    return "\n".join(lines)


def as_json(res: Result) -> dict:
    r = res.robot
    lab = _labels(r)
    pack = lambda m: {k: {l: float(v) for l, v in zip(lab, m[k])} for k in ("Linf", "L2", "final")} | {
        "tau_peak": [float(v) for v in m["tau_peak"]]}
    s = res.settings
    settings = {"ff": s.ff, "model": s.model, **res.params, "Ts": s.Ts,
                "kp": None if s.kp is None else list(s.kp),
                "kd": None if s.kd is None else list(s.kd), "tau_max": s.tau_max,
                "quantum": s.quantum, "noise": s.noise, "seed": s.seed if s.noise > 0 else None,
                "theta_star": None if s.theta_star is None else list(s.theta_star),
                "plant": _plant_json(s.plant)}
    return {"robot": r.name, "manoeuvre": res.traj.name, "settings": settings,
            "units": {"Linf": "coordinate unit", "L2": "coordinate unit s^1/2",
                      "final": "coordinate unit", "tau_peak": "N m"},
            "theta0": res.theta0.tolist(), "feedforward": pack(res.ff_metrics),
            "closed_loop": pack(res.cl_metrics), "wall_s": res.wall_s,
            "samples": int(len(res.traj.t))} | (
                {"plant_build_s": res.extra["plant_build_s"]}
                if "plant_build_s" in res.extra else {}) | (
                {"optimal": res.extra["optimal"]} if "optimal" in res.extra else {})


def _plant_json(plant: dict | None):
    if not plant:
        return None
    return {k: (getattr(v, "source", None) or str(v)) if k == "description" else v
            for k, v in plant.items()}


def deflections(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Arm-end deflection u_n(l_n) = psi_n(l_n)^T q_e,n of each flexible arm (K x arms)."""
    from modelgen.planar.bodies import body_integrals
    cols, i = [], robot.n_joints
    for bi in body_integrals(robot):
        if bi.n_modes:
            cols.append(q[:, i:i + bi.n_modes] @ bi.arm.psi_l)
            i += bi.n_modes
    return np.column_stack(cols) if cols else np.zeros((q.shape[0], 0))


def timeseries(res: Result) -> tuple[list[str], list[str], np.ndarray]:
    """The columns of timeseries.csv: names, units and the data (one row per controller
    tick): t, desired/feedforward-model/closed-loop tip, tau_ff, tau, theta_d, theta and
    the plant's arm-end deflections."""
    r, o, tr = res.robot, res.out, res.traj
    lab, un = _labels(r), _units(r)
    N = r.n_joints
    defl = deflections(res.extra.get("plant", r), o["q"])
    cols = (["t"] + [f"{l}_d" for l in lab] + [f"{l}_ff" for l in lab] + [f"{l}_tip" for l in lab]
            + [f"tau_ff_{j + 1}" for j in range(N)] + [f"tau_{j + 1}" for j in range(N)]
            + [f"theta_d_{j + 1}" for j in range(N)] + [f"theta_{j + 1}" for j in range(N)]
            + [f"deflection_{a + 1}" for a in range(defl.shape[1])])
    units = (["s"] + 3 * un + 2 * N * ["N m"] + 2 * N * ["rad"] + defl.shape[1] * ["m"])
    data = np.column_stack([tr.t, tr.p, o["p_ff"], o["p_tip"], o["tau_ff"], o["tau"],
                            o["theta_d"], o["q"][:, :N], defl])
    return cols, units, data


def write(res: Result, out_dir: Path) -> list[Path]:
    """CSV time series and PNG plots (tip path, tip error, joint torques, deflections)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r, o, tr = res.robot, res.out, res.traj
    lab = _labels(r)
    N = r.n_joints
    defl = deflections(res.extra.get("plant", r), o["q"])
    cols, _, data = timeseries(res)
    files = [out_dir / "timeseries.csv", out_dir / "summary.json"]
    with open(files[0], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for row in data:
            w.writerow([repr(float(v)) for v in row])
    files[1].write_text(json.dumps(as_json(res), indent=2) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    title = f"{r.name} {tr.name}: {res.settings.ff}"
    if OUTPUTS[r.output].has_path:
        # left: the paths at arm scale; right: the same with the deviation from the desired
        # path magnified, so centimetre errors on a metre-sized path are visible
        fig, (ax, az) = plt.subplots(1, 2, figsize=(11, 5))
        dev = max(float(np.abs(o["p_tip"][:, :2] - tr.p[:, :2]).max()),
                  float(np.abs(o["p_ff"][:, :2] - tr.p[:, :2]).max()), 1e-12)
        ext = float(np.ptp(tr.p[:, :2], axis=0).max()) or 1.0
        want = 0.3 * ext / dev              # the largest deviation drawn at ~30 % of the path
        gain = max([g * 10.0 ** k for k in range(0, 7) for g in (1, 2, 5)
                    if g * 10.0 ** k <= want] or [1.0])
        for a, g in ((ax, 1.0), (az, gain)):
            a.plot(tr.p[:, 0], tr.p[:, 1], "k--", label="desired")
            for key, name in (("p_ff", "inverse model"), ("p_tip", "closed loop")):
                q = tr.p[:, :2] + g * (o[key][:, :2] - tr.p[:, :2])
                a.plot(q[:, 0], q[:, 1], label=name)
            a.set_xlabel("x [m]"); a.set_ylabel("y [m]"); a.axis("equal")
            a.grid(True, alpha=0.3)
        ax.legend(); ax.set_title(title + ": tip path", fontsize=9)
        az.set_title(f"deviation from the desired path x {gain:g} "
                     f"(largest {100 * dev:.2f} cm)", fontsize=9)
        fig.tight_layout()
        files.append(out_dir / "tip_path.png"); fig.savefig(files[-1], dpi=110); plt.close(fig)
    fig, axs = plt.subplots(len(lab), 1, figsize=(7, 2.2 * len(lab)), sharex=True, squeeze=False)
    for i, (l, u) in enumerate(zip(lab, _units(r))):
        axs[i, 0].plot(tr.t, 1e2 * (o["p_ff"][:, i] - tr.p[:, i]), label="inverse model")
        axs[i, 0].plot(tr.t, 1e2 * (o["p_tip"][:, i] - tr.p[:, i]), label="closed loop")
        axs[i, 0].set_ylabel(f"{l} error [{'cm' if u == 'm' else '1e-2 rad'}]"); axs[i, 0].grid(True, alpha=0.3)
    axs[0, 0].legend(); axs[-1, 0].set_xlabel("t [s]"); axs[0, 0].set_title(title + ": tip error")
    files.append(out_dir / "tip_error.png"); fig.tight_layout(); fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for j in range(N):
        ax.plot(tr.t, o["tau"][:, j], label=f"tau_{j + 1} closed loop")
        ax.plot(tr.t, o["tau_ff"][:, j], "--", label=f"tau_ff_{j + 1}")
    ax.set_xlabel("t [s]"); ax.set_ylabel("torque [N m]"); ax.legend(fontsize=7, ncol=2)
    ax.set_title(title + ": joint torques"); ax.grid(True, alpha=0.3)
    files.append(out_dir / "joint_torques.png"); fig.tight_layout(); fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    if defl.shape[1]:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for a in range(defl.shape[1]):
            ax.plot(tr.t, 1e3 * defl[:, a], label=f"arm {a + 1} end (plant)")
        ax.set_xlabel("t [s]"); ax.set_ylabel("deflection [mm]"); ax.legend()
        ax.set_title(title + ": link deflections"); ax.grid(True, alpha=0.3)
        files.append(out_dir / "deflections.png"); fig.tight_layout()
        fig.savefig(files[-1], dpi=110); plt.close(fig)
    return files
