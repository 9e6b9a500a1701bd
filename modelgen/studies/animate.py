"""Animations of the deforming arm: `simulate --out DIR --animate`, `modes --animate`,
`SimulationResult.animate`, `ModesResult.animate` (docs/python.md).

What is drawn is the model's own kinematics (the same as modelgen/planar/chain.py, in
numpy): each body is its hub, its flexible arm and its tip along the body's axis; a
point at distance s along an arm sits at o + R(alpha) [a + s, u(s)] with u(s) =
psi(s)^T q_e (the assumed modes summed along the beam, 21 points per arm), the arm's
end face turns by psi'(l)^T q_e and the next body starts at its end. Joints are dots,
the end effector a cross. The elastic coordinates are multiplied by a stated
exaggeration factor before drawing (the joint angles are not), so that deflections of
millimetres on a metre-sized arm are visible; the factor is printed in every frame.
(The second-order axial shortening of `stiffening = "foreshortening"` models is not
drawn.) Axes are in metres and the same for every frame.

Frame rate and duration: frames at `fps` (default 25) show the manoeuvre in slow motion
by `speed` (default 0.5: a 2.5 s manoeuvre plays in 5 s, one frame per 20 ms of
simulated time, resolving vibrations up to 25 Hz), the last frame held for 1 s. Files:
a GIF (Pillow), and an MP4 (H.264) when an `ffmpeg` executable is on PATH; both written
into a staging folder and moved into place (nothing half-written).
"""
from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from modelgen.description.outputs import OUTPUTS
from modelgen.description.spec import Arm, Robot

ARM_POINTS = 21          # sample points along each flexible arm
HOLD_S = 1.0             # the last frame is held this long


@lru_cache(maxsize=64)
def _arm_samples(arm: Arm, n: int = ARM_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(s (n,), psi(s) (n, k)): the arm's assumed modes at n points from root to end."""
    from modelgen.planar.shapes import shape_at
    s = np.linspace(0.0, arm.length, n)
    if arm.modes == 0:
        return s, np.zeros((n, 0))
    return s, np.array([shape_at(arm, float(x))[0] for x in s])


@lru_cache(maxsize=64)
def _arm_end(arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    from modelgen.planar.shapes import arm_integrals
    ai = arm_integrals(arm)
    return ai.psi_l, ai.dpsi_l


@lru_cache(maxsize=256)
def _shape_at(arm: Arm, s: float):
    from modelgen.planar.shapes import shape_at
    return shape_at(arm, s)


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


@dataclass
class Shape:
    """The arm drawn at one configuration: joints (N, 2) [m], one polyline per body
    (P_j, 2) [m] from its joint to the next joint (or its free end), the end-effector
    point ee (2,) [m]."""
    joints: np.ndarray
    bodies: list
    ee: np.ndarray


def shape(robot: Robot, q, scale: float = 1.0) -> Shape:
    """The arm at q = [theta; q_e] (n_q,) with the elastic coordinates times `scale`
    (the exaggeration factor), by the model's kinematics (see the module docstring)."""
    q = np.asarray(q, dtype=float).ravel()
    N = robot.n_joints
    o, beta_prev = np.zeros(2), 0.0
    i = N
    joints, lines, ee = [], [], None
    for j, (b, k) in enumerate(zip(robot.bodies, robot.arm_modes)):
        qe = scale * q[i:i + k]
        i += k
        alpha = beta_prev + q[j]
        R = _rot(alpha)
        e1, e2 = R[:, 0], R[:, 1]
        joints.append(o.copy())
        a = b.hub.length
        pts = [o, o + a * e1]
        if b.arm is not None:
            s, psi = _arm_samples(b.arm)
            u = psi @ qe if k else np.zeros(len(s))
            pts += list(o + np.outer(a + s, e1) + np.outer(u, e2))
            l = b.arm.length
            if k:
                psi_l, dpsi_l = _arm_end(b.arm)
                frame, beta, off = o + (a + l) * e1 + float(psi_l @ qe) * e2, \
                    alpha + float(dpsi_l @ qe), 0.0
            else:
                frame, beta, off = o, alpha, a + l
        else:
            frame, beta, off = o, alpha, a
        f1 = _rot(beta)[:, 0]
        tip = b.tip.length if b.tip is not None else 0.0
        nxt = frame + (off + tip) * f1
        if j == robot.ee_body:
            ee = _ee_point(robot, b, k, o, e1, e2, alpha, frame, f1, off, qe)
        if j == N - 1:
            extra = (robot.payload.length if robot.payload is not None else 0.0)
            end = frame + (off + tip + extra) * f1
            pts.append(end)
            # the end effector may sit beyond the last part (a point on its axis)
            if ee is not None and np.hypot(*(ee - o)) > np.hypot(*(end - o)) + 1e-12:
                pts.append(ee)
        else:
            pts.append(nxt)
        lines.append(np.array(pts))
        o, beta_prev = nxt, beta
    return Shape(np.array(joints), lines, ee)


def _ee_point(robot, b, k, o, e1, e2, alpha, frame, f1, off, qe) -> np.ndarray:
    """The material point at ee_x along the end-effector body's undeformed axis
    (planar/chain.py _point)."""
    x, a = robot.ee_x, b.hub.length
    if x <= a or b.arm is None:
        return o + x * e1
    l = b.arm.length
    if x <= a + l:
        if k == 0:
            return o + x * e1
        ps, _ = _shape_at(b.arm, float(x - a))
        return o + x * e1 + float(np.asarray(ps) @ qe) * e2
    return frame + (off + x - a - l) * f1


def _rest_point(robot: Robot) -> float:
    return float(np.hypot(*shape(robot, np.zeros(robot.n_q)).ee))


def reach(robot: Robot) -> float:
    """An upper bound of the arm's extent from the base [m]."""
    r = sum(b.length for b in robot.bodies) + (robot.payload.length if robot.payload else 0.0)
    return max(r, robot.ee_x + sum(b.length for b in robot.bodies[:robot.ee_body]))


def nice_factor(want: float) -> float:
    """The largest of 1, 2, 5, 10, 20, ... not above `want` (at least 1)."""
    if not want > 1:
        return 1.0
    e = math.floor(math.log10(want))
    for m in (5, 2, 1):
        if m * 10.0 ** e <= want:
            return float(m * 10.0 ** e)
    return 1.0


def arm_end_deflections(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """|u(l)| of every flexible arm at each row of Q (K x arms) [m]."""
    cols, i = [], robot.n_joints
    for b, k in zip(robot.bodies, robot.arm_modes):
        if b.arm is not None and k:
            cols.append(np.abs(Q[:, i:i + k] @ _arm_end(b.arm)[0]))
        i += k
    return np.column_stack(cols) if cols else np.zeros((len(Q), 0))


def auto_exaggeration(robot: Robot, Q: np.ndarray, fraction: float = 0.08) -> float:
    """A factor that draws the largest arm-end deflection in Q at about `fraction` of the
    arm's reach, rounded down to 1, 2 or 5 times a power of ten (1: no exaggeration)."""
    d = arm_end_deflections(robot, Q)
    dmax = float(d.max()) if d.size else 0.0
    if not dmax > 0:
        return 1.0
    return nice_factor(fraction * reach(robot) / dmax)


# ------------------------------------------------------------------ drawing

class _Canvas:
    """One matplotlib figure whose artists are updated frame by frame."""

    def __init__(self, robot: Robot, limits, title: str, size=(6.4, 4.8), dpi=100):
        import matplotlib
        matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        self.fig = Figure(figsize=size, dpi=dpi)
        FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_subplot(1, 1, 1)
        (x0, x1), (y0, y1) = limits
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
        ax.set_title(title, fontsize=9)
        self.rigid = [ax.plot([], [], color="0.75", lw=1.0, zorder=1)[0]
                      for _ in robot.bodies]
        self.lines = [ax.plot([], [], color=f"C{j}", lw=2.5, solid_capstyle="round",
                              zorder=3)[0] for j in range(len(robot.bodies))]
        self.joints = ax.plot([], [], "o", color="k", ms=6, zorder=4)[0]
        self.ee = ax.plot([], [], "x", color="k", ms=8, mew=2, zorder=5)[0]
        self.text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8,
                            family="monospace")

    def draw(self, sh: Shape, rigid: Shape | None = None, text: str = ""):
        for ln, pts in zip(self.lines, sh.bodies):
            ln.set_data(pts[:, 0], pts[:, 1])
        for ln, pts in zip(self.rigid, rigid.bodies if rigid is not None else []):
            ln.set_data(pts[:, 0], pts[:, 1])
        self.joints.set_data(sh.joints[:, 0], sh.joints[:, 1])
        self.ee.set_data([sh.ee[0]], [sh.ee[1]])
        self.text.set_text(text)

    def image(self):
        from PIL import Image
        self.fig.canvas.draw()
        rgba = np.asarray(self.fig.canvas.buffer_rgba())
        return Image.fromarray(rgba[..., :3].copy())


def _limits(points: np.ndarray, margin: float = 0.08):
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    pad = margin * span
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


def ffmpeg() -> str | None:
    """The ffmpeg executable on PATH, or None (then no MP4 is written)."""
    return shutil.which("ffmpeg")


def _save(frames, durations_ms, fps: float, stem: Path, mp4: bool | None) -> list[Path]:
    """frames (PIL RGB images) as stem.gif, and stem.mp4 when ffmpeg is there (mp4=None)
    or required (mp4=True)."""
    gif = stem.with_suffix(".gif")
    pal = [f.convert("P", palette=1, colors=128) for f in frames]    # 1: ADAPTIVE
    pal[0].save(gif, save_all=True, append_images=pal[1:], duration=list(durations_ms),
                loop=0, disposal=1)
    files = [gif]
    exe = ffmpeg()
    if mp4 and exe is None:
        raise RuntimeError("an MP4 needs ffmpeg on PATH (not found)")
    if exe is not None and mp4 is not False:
        path = stem.with_suffix(".mp4")
        w, h = frames[0].size
        w2, h2 = w - w % 2, h - h % 2
        cmd = [exe, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w2}x{h2}", "-r", f"{fps:g}", "-i", "-", "-an", "-vcodec", "libx264",
               "-pix_fmt", "yuv420p", str(path)]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            for f, d in zip(frames, durations_ms):
                raw = np.asarray(f)[:h2, :w2].tobytes()
                for _ in range(max(1, round(d * fps / 1000.0))):
                    proc.stdin.write(raw)
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace")
        finally:
            rc = proc.wait()
        if rc:
            raise RuntimeError(f"ffmpeg failed writing {path.name}: {err.strip()}")
        files.append(path)
    return files


# ------------------------------------------------------------------ simulate

@dataclass
class Plan:
    """The frames of a simulation animation: sample indices, exaggeration, timing."""
    index: np.ndarray
    exaggeration: float
    fps: float
    speed: float


def check_fps(fps: float) -> float:
    """Frames per second of every animation: 1 ... 100."""
    if not (1.0 <= fps <= 100.0):
        raise ValueError(f"fps {fps:g}: choose between 1 and 100 frames per second")
    return fps


def plan(t: np.ndarray, Q: np.ndarray, robot: Robot, exaggeration: float | None = None,
         fps: float = 25.0, speed: float = 0.5) -> Plan:
    check_fps(fps)
    if not (0.01 <= speed <= 100.0):
        raise ValueError(f"speed {speed:g}: choose between 0.01 and 100 (1: real time)")
    if exaggeration is not None and not (1.0 <= exaggeration <= 1e6):
        raise ValueError(f"exaggeration {exaggeration:g}: choose between 1 and 1e6")
    T = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    n = max(1, int(math.floor(T * fps / speed + 1e-9)) + 1)
    times = t[0] + np.arange(n) * speed / fps
    idx = np.clip(np.searchsorted(t, times - 1e-12), 0, len(t) - 1)
    X = auto_exaggeration(robot, Q) if exaggeration is None else float(exaggeration)
    return Plan(idx, X, float(fps), float(speed))


def simulation(res, out_dir, exaggeration: float | None = None, fps: float = 25.0,
               speed: float = 0.5, mp4: bool | None = None,
               stem: str = "animation") -> list[Path]:
    """The animation of a planar simulate run (studies.simulate.Result) written into
    out_dir (a staging folder): the plant's deformed arm, its joints and end effector,
    the closed-loop tip path so far and the desired path."""
    robot = res.extra.get("plant", res.robot)
    Q = np.asarray(res.out["q"], dtype=float)
    t = np.asarray(res.traj.t, dtype=float)
    pl = plan(t, Q, robot, exaggeration, fps, speed)
    X = pl.exaggeration
    true_ee = np.array([shape(robot, Q[k]).ee for k in pl.index])
    out = OUTPUTS[res.robot.output]
    if out.has_path:
        desired = np.asarray(res.traj.p)[:, :2]
    else:                   # an angle output: the end effector at the desired angle
        rr = _rest_point(robot)
        ang = np.asarray(res.traj.p)[:, 0]
        desired = rr * np.column_stack([np.cos(ang), np.sin(ang)])
    shapes = [shape(robot, Q[k], X) for k in pl.index]
    pts = np.vstack([np.vstack(s.bodies) for s in shapes] + [desired, np.zeros((1, 2))])
    title = (f"{res.robot.name} {res.traj.name}: {res.settings.ff}, closed loop; "
             f"deflections x {X:g}")
    cv = _Canvas(robot, _limits(pts), title)
    ax = cv.ax
    ax.plot(desired[:, 0], desired[:, 1], "k--", lw=1.0, label="desired tip path", zorder=2)
    trail = ax.plot([], [], color="C3", lw=1.2, label="tip path (true scale)", zorder=2)[0]
    ax.plot([], [], color="0.75", lw=1.0, label="undeformed (same joint angles)")
    cv.fig.legend(loc="lower center", ncol=3, fontsize=7, frameon=False)
    cv.fig.subplots_adjust(bottom=0.16)
    frames = []
    for n, (k, sh) in enumerate(zip(pl.index, shapes)):
        rigid = shape(robot, np.r_[Q[k, :robot.n_joints], np.zeros(robot.n_elastic)])
        d = arm_end_deflections(robot, Q[k:k + 1])
        dtext = (" ".join(f"{1e3 * v:6.2f}" for v in d[0]) + " mm") if d.size else "-"
        cv.draw(sh, rigid, f"t = {t[k]:5.3f} s (slow motion x {1 / pl.speed:g})\n"
                           f"arm-end deflection {dtext}")
        trail.set_data(true_ee[:n + 1, 0], true_ee[:n + 1, 1])
        frames.append(cv.image())
    durations = [1000.0 / pl.fps] * len(frames)
    durations[-1] = HOLD_S * 1000.0
    return _save(frames, durations, pl.fps, Path(out_dir) / stem, mp4)


def frame_png(res, path, k: int, exaggeration: float | None = None) -> Path:
    """One frame of the simulation's animation (sample k) as a PNG, for inspection."""
    robot = res.extra.get("plant", res.robot)
    Q = np.asarray(res.out["q"], dtype=float)
    X = auto_exaggeration(robot, Q) if exaggeration is None else float(exaggeration)
    sh = shape(robot, Q[k], X)
    rigid = shape(robot, np.r_[Q[k, :robot.n_joints], np.zeros(robot.n_elastic)])
    cv = _Canvas(robot, _limits(np.vstack(sh.bodies + rigid.bodies + [np.zeros((1, 2))])),
                 f"{res.robot.name}: t = {res.traj.t[k]:.3f} s, deflections x {X:g}")
    cv.draw(sh, rigid)
    cv.image().save(path)
    return Path(path)


# ------------------------------------------------------------------ modes

def _mode_vector(res, i: int) -> np.ndarray:
    """Mode i as a full n_q vector (locked joints: theta rows 0)."""
    r = res.robot
    v = np.asarray(res.shapes[:, i], dtype=float)
    if v.size == r.n_elastic:
        v = np.r_[np.zeros(r.n_joints), v]
    return v


def _base_q(res) -> np.ndarray:
    """The configuration the modes are about: the joint angles and q_e = 0, or the
    static equilibrium under gravity."""
    r = res.robot
    q0 = np.r_[np.asarray(res.config, float), np.zeros(r.n_elastic)]
    if getattr(r, "gravity", None) is not None:
        from modelgen.planar.equilibrium import equilibrium
        q0 = np.asarray(equilibrium(r, np.asarray(res.config, float)).q, dtype=float)
    return q0


def mode_amplitude(res, v: np.ndarray, fraction: float = 0.04) -> float:
    """The multiple of the (arbitrarily scaled) mode vector v drawn: its largest point
    displacement is `fraction` of the arm's reach (probed at unit amplitude, small)."""
    r = res.robot
    q0 = _base_q(res)
    eps = 1e-6
    a, b = shape(r, q0), shape(r, q0 + eps * v)
    disp = max(float(np.abs(pb - pa).max()) for pa, pb in zip(a.bodies, b.bodies)) / eps
    return fraction * reach(r) / disp if disp > 0 else 0.0


def modes(res, out_dir, fps: float = 20.0, cycles: int = 2, frames_per_cycle: int = 20,
          max_modes: int = 6, mp4: bool | None = None, stem: str = "modes") -> list[Path]:
    """Each mode shape (of a ModesResult) oscillating, one after the other: `cycles`
    cycles of `frames_per_cycle` frames each, at `fps`; the amplitude of each drawn so
    that its largest displacement is about 4 % of the reach (a mode's scale is arbitrary)."""
    r = res.robot
    q0 = _base_q(res)
    n = min(max_modes, len(res.omega))
    if n == 0:
        raise ValueError(f"{r.name} has no elastic modes to animate")
    vs = [_mode_vector(res, i) for i in range(n)]
    amps = [mode_amplitude(res, v) for v in vs]
    pts = [np.vstack(shape(r, q0 + s * A * v).bodies) for v, A in zip(vs, amps)
           for s in (-1.0, 1.0)]
    cv = _Canvas(r, _limits(np.vstack(pts + [np.zeros((1, 2))])),
                 f"{r.name}: mode shapes, joints {res.joints}, theta = {res.config} rad")
    rest = shape(r, q0)
    frames = []
    for i, (v, A) in enumerate(zip(vs, amps)):
        for f in range(cycles * frames_per_cycle):
            s = math.sin(2 * math.pi * f / frames_per_cycle)
            cv.draw(shape(r, q0 + s * A * v), rest,
                    f"mode {i + 1}: omega = {res.omega[i]:.4g} rad/s "
                    f"({res.omega[i] / (2 * math.pi):.4g} Hz)\n"
                    f"amplitude: largest displacement 4 % of the reach")
            frames.append(cv.image())
    durations = [1000.0 / fps] * len(frames)
    return _save(frames, durations, fps, Path(out_dir) / stem, mp4)


def mode_figure(res):
    """A matplotlib Figure with one panel per mode (up to 6): the arm at rest (grey) and
    at plus and minus the drawn amplitude."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    r = res.robot
    q0 = _base_q(res)
    n = min(6, len(res.omega))
    cols = min(3, max(n, 1))
    rows = max(1, math.ceil(n / cols))
    fig = Figure(figsize=(4 * cols, 3.4 * rows))
    rest = shape(r, q0)
    for i in range(n):
        ax = fig.add_subplot(rows, cols, i + 1)
        v = _mode_vector(res, i)
        A = mode_amplitude(res, v)
        for pts in rest.bodies:
            ax.plot(pts[:, 0], pts[:, 1], color="0.75", lw=1)
        for s, style in ((1.0, "-"), (-1.0, "--")):
            sh = shape(r, q0 + s * A * v)
            for j, pts in enumerate(sh.bodies):
                ax.plot(pts[:, 0], pts[:, 1], style, color=f"C{j}", lw=2)
            ax.plot(sh.joints[:, 0], sh.joints[:, 1], "ko", ms=4)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"mode {i + 1}: {res.omega[i]:.4g} rad/s "
                     f"({res.omega[i] / (2 * math.pi):.3g} Hz)", fontsize=9)
        ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.grid(True, alpha=0.3)
    fig.suptitle(f"{r.name}: mode shapes (amplitude: largest displacement 4 % of the "
                 "reach)", fontsize=10)
    fig.tight_layout()
    return fig
