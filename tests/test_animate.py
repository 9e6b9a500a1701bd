"""Animations of the deforming arm (modelgen/studies/animate.py): the drawn shape is the
model's kinematics (joints, points along the arms and the end effector against the
independent numpy reference, checks/numref.py), the drawing shows exactly that shape,
the files are complete GIFs with the stated timing, written whole or not at all, and
the CLI's --animate options."""
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import modelgen as mg
from modelgen.checks.numref import NumericModel
from modelgen.studies import animate

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _q(robot, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, robot.n_q)
    q[robot.n_joints:] *= 0.05          # elastic coordinates of a few cm
    return q


def _point(robot, q, body, x):
    """The reference's material point at x along body's undeformed axis."""
    ref = NumericModel(replace(robot, ee_body=body, ee_x=x, output="position"))
    return ref.ee_point(q)[0]


@pytest.mark.parametrize("name", ["thesis-3dof", "single-link"])
def test_drawn_shape_is_the_reference_kinematics(name):
    robot = mg.load(name)
    for seed in range(3):
        q = _q(robot, seed)
        sh = animate.shape(robot, q)
        # joints: the point at x = 0 of each body
        for j in range(robot.n_joints):
            assert np.abs(sh.joints[j] - _point(robot, q, j, 0.0)).max() <= 1e-13
        # the end effector
        ee = NumericModel(robot).ee_point(q)[0]
        assert np.abs(sh.ee - ee).max() <= 1e-13
        # every sample point along every flexible arm (the modes summed along the beam)
        for j, b in enumerate(robot.bodies):
            if b.arm is None:
                continue
            s, _ = animate._arm_samples(b.arm)
            pts = sh.bodies[j][2:2 + len(s)]
            for x, p in zip(s, pts):
                assert np.abs(p - _point(robot, q, j, b.hub.length + x)).max() <= 1e-12
        # each body's polyline ends where the next joint is
        for j in range(robot.n_joints - 1):
            assert np.abs(sh.bodies[j][-1] - sh.joints[j + 1]).max() <= 1e-14


def test_exaggeration_scales_the_elastic_coordinates_only():
    robot = mg.load("thesis-3dof")
    q = _q(robot, 5)
    big = q.copy()
    big[robot.n_joints:] *= 20.0
    a, b = animate.shape(robot, q, 20.0), animate.shape(robot, big)
    for pa, pb in zip(a.bodies, b.bodies):
        assert np.array_equal(pa, pb)
    assert animate.nice_factor(0.5) == 1.0 and animate.nice_factor(37.0) == 20.0
    assert animate.nice_factor(5.0) == 5.0 and animate.nice_factor(1999.0) == 1000.0


def test_the_canvas_draws_the_shape():
    robot = mg.load("thesis-3dof")
    q = _q(robot, 7)
    sh = animate.shape(robot, q, 10.0)
    cv = animate._Canvas(robot, ((-1.5, 1.5), (-1.5, 1.5)), "t")
    cv.draw(sh)
    for ln, pts in zip(cv.lines, sh.bodies):
        x, y = ln.get_data()
        assert np.array_equal(np.c_[x, y], pts)
    assert np.array_equal(np.c_[cv.joints.get_data()], sh.joints)
    img = cv.image()
    assert img.size == (640, 480)


@pytest.fixture(scope="module")
def slew():
    return mg.simulate("single-link", "single-link-slew")


def test_simulation_gif_frames_timing_and_factor(slew, tmp_path):
    files = slew.animate(tmp_path / "a", speed=2.0, fps=20, mp4=False)
    assert [f.name for f in files] == ["animation.gif"]
    T = slew.t[-1] - slew.t[0]
    n = int(np.floor(T * 20 / 2.0 + 1e-9)) + 1          # one frame per 0.1 s of the run
    with Image.open(files[0]) as im:
        assert im.n_frames == n and im.size == (640, 480)
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
    assert durations[:-1] == [50] * (n - 1) and durations[-1] == 1000
    pl = animate.plan(slew.t, slew.q, slew.robot, None, 20, 2.0)
    assert np.allclose(slew.t[pl.index], slew.t[0] + np.arange(n) * 0.1, atol=1e-9)
    # the stated factor: the largest arm-end deflection drawn at ~8 % of the reach
    from modelgen.studies.simulate import deflections
    dmax = np.abs(deflections(slew.robot, slew.q)).max()
    X = pl.exaggeration
    assert X == animate.auto_exaggeration(slew.robot, slew.q)
    want = 0.08 * animate.reach(slew.robot) / dmax     # X: the largest 1-2-5 factor <= want
    assert (X == 1.0 and want < 2.0) or X <= want < 2.5 * X


def test_animation_files_are_written_whole_or_not_at_all(slew, tmp_path, monkeypatch):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("x")

    def broken(res, d, **kw):
        (Path(d) / "animation.gif").write_bytes(b"GIF89a partial")
        raise KeyboardInterrupt
    monkeypatch.setattr(animate, "simulation", broken)
    with pytest.raises(KeyboardInterrupt):
        slew.animate(out)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_mp4_only_with_ffmpeg(slew, tmp_path):
    if animate.ffmpeg() is None:
        with pytest.raises(RuntimeError, match="ffmpeg"):
            slew.animate(tmp_path / "m", speed=5.0, mp4=True)
        assert not (tmp_path / "m" / "animation.gif").exists()
    else:
        files = slew.animate(tmp_path / "m", speed=5.0)
        assert [f.name for f in files] == ["animation.gif", "animation.mp4"]
        assert files[1].stat().st_size > 1000
        probe = Path(animate.ffmpeg()).with_name("ffprobe")
        if probe.is_file():
            out = subprocess.run([str(probe), "-v", "error", "-show_entries",
                                  "stream=codec_name,width,height,nb_frames", "-of",
                                  "default=noprint_wrappers=1", str(files[1])],
                                 capture_output=True, text=True, check=True).stdout.split()
            with Image.open(files[0]) as im:
                n = im.n_frames
            # the GIF's frames at 25/s, its last one held 1 s (25 frames) in the MP4
            assert out == ["codec_name=h264", "width=640", "height=480",
                           f"nb_frames={n - 1 + 25}"]


def test_bad_animation_arguments(slew, tmp_path):
    with pytest.raises(mg.InputError, match="fps 0.5"):
        slew.animate(tmp_path / "b", fps=0.5)
    with pytest.raises(mg.InputError, match="exaggeration 0.1"):
        slew.animate(tmp_path / "b", exaggeration=0.1)
    assert not (tmp_path / "b").exists()


def test_modes_animation_and_figure(tmp_path):
    res = mg.modes("thesis-3dof", config=[0, 0.5, -0.5])
    files = res.animate(tmp_path / "m", mp4=False)
    with Image.open(files[0]) as im:
        assert im.n_frames == len(res.omega) * 40         # two cycles of 20 frames each
    fig = res.plot()
    assert len(fig.axes) == len(res.omega)
    # the drawn mode: the shape of q0 + A v, displacement A times the mode vector's
    v = animate._mode_vector(res, 0)
    A = animate.mode_amplitude(res, v)
    q0 = animate._base_q(res)
    d = max(np.abs(pb - pa).max() for pa, pb in zip(animate.shape(res.robot, q0).bodies,
                                                   animate.shape(res.robot, q0 + A * v).bodies))
    # the amplitude is set on the linearised displacement; the free modes' joint rotation
    # at 4 % of the reach adds a second-order part of a few per cent
    assert d == pytest.approx(0.04 * animate.reach(res.robot), rel=0.05)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "modelgen.cli", *map(str, args)],
                          capture_output=True, text=True, env=ENV, cwd=ROOT)


def test_cli_animate_options(tmp_path):
    r = _cli("simulate", "single-link", "--manoeuvre", "single-link-slew", "--animate")
    assert r.returncode == 2 and "--animate: needs --out DIR" in r.stderr
    r = _cli("simulate", "dd-arm", "--loop", "ct", "--animate", "--out", tmp_path / "x")
    assert r.returncode == 2 and "no elastic shape" in r.stderr and not (tmp_path / "x").exists()
    r = _cli("modes", "single-link", "--out", tmp_path / "x")
    assert r.returncode == 2 and "--out: belongs to --animate" in r.stderr
    r = _cli("modes", "single-link", "--animate", "--out", tmp_path / "m")
    assert r.returncode == 0, r.stderr
    assert "wrote modes.gif" in r.stdout and (tmp_path / "m" / "modes.gif").is_file()
    r = _cli("simulate", "single-link", "--manoeuvre", "single-link-slew", "--out",
             tmp_path / "s", "--animate")
    assert r.returncode == 0, r.stderr
    with Image.open(tmp_path / "s" / "animation.gif") as im:
        assert im.n_frames == 126                         # 2.5 s at 25 frames/s x 2
    assert (tmp_path / "s" / "timeseries.csv").is_file()
