"""Real URDFs (the example-robot-data package): every serial-chain arm in it that Pinocchio
loads is accepted, generated, compiled and compared with Pinocchio by `modelgen check`;
every file modelgen refuses is refused with a SpecError naming the element and a real
limitation. Hostile files give one error line and exit status 2 through the CLI.

What was tried (robots/ of example-robot-data 4.x; `nv` Pinocchio's velocities) and the
outcome is the ARMS / REFUSED tables below; the other files of the package are legged
robots, humanoids, hands and drones: trees that branch at the base (refused like
baxter and talos_full_v2, choose --end and --lock), or carrying inertias that no body has
(refused like pr2, tiago and bolt). The bundled ur5, panda and dd-arm are in
test_spatial.py."""
import subprocess
import sys
from dataclasses import replace

import pytest

from modelgen import cli
from modelgen.checks import spatial as checks
from modelgen.description import urdf
from modelgen.description.spec import SpecError
from modelgen.emit import spatial as emit_spatial

pin = pytest.importorskip("pinocchio", reason="the comparison needs pinocchio (pip install pin)")

TOL = 1e-10          # relative to the model's magnitudes (checks.spatial.magnitudes)
CFLAGS = ("-O0",)    # generated code compiles at -O0 in 0.8 s instead of 1.6 s (Panda)


def robots_dir():
    try:
        return urdf.resolve("ur5").parents[2]
    except SpecError as e:
        pytest.skip(f"example-robot-data is not installed: {e}")


# (file under robots/, urdf.load keywords): all accepted, all agree with Pinocchio
ARMS = [
    ("ur_description/urdf/ur3_robot.urdf", {}),
    ("ur_description/urdf/ur3_joint_limited_robot.urdf", {}),
    ("ur_description/urdf/ur3_gripper.urdf", {}),
    ("ur_description/urdf/ur5_gripper.urdf", {}),
    ("ur_description/urdf/ur5_joint_limited_robot.urdf", {}),
    ("ur_description/urdf/ur10_robot.urdf", {"end": "tool0"}),   # a frame without <inertial>
    ("ur_description/urdf/ur10_joint_limited_robot.urdf", {}),
    ("panda_description/urdf/panda_collision.urdf", {}),         # fingers locked after the end
    ("kinova_description/robots/kinova.urdf", {}),               # continuous joints: (cos, sin)
    ("so_arm_description/urdf/so100.urdf", {}),
    ("so_arm_description/urdf/so101.urdf", {}),                  # gripper frame: point mass 1e-9
    ("so_arm_description/urdf/so101.urdf", {"end": "gripper_frame_link", "lock": ["gripper"]}),
    ("talos_data/robots/talos_left_arm.urdf", {}),               # F/T sensor links: point masses
    ("talos_data/robots/talos_left_arm.urdf",
     {"end": "wrist_left_ft_tool_link", "lock": ["gripper_left_joint"]}),
    ("double_pendulum_description/urdf/double_pendulum.urdf", {}),   # name "2dof_planar"
    ("double_pendulum_description/urdf/double_pendulum_continuous.urdf", {}),
    ("double_pendulum_description/urdf/double_pendulum_simple.urdf", {}),
    ("asr_twodof_description/urdf/TwoDofs.urdf", {}),
    ("finger_edu_description/robots/finger_edu.urdf", {}),       # a rod: principal moment 0
    ("xarm_description/urdf/xarm7.urdf", {}),
    ("z1_description/urdf/z1.urdf", {}),
    ("borinot_description/urdf/borinot_flying_arm_2.urdf", {}),  # the arms of flying bases,
    ("hextilt_description/urdf/hextilt_flying_arm_5.urdf", {}),  # base fixed
]


@pytest.mark.parametrize("rel,kw", ARMS, ids=[f"{r.split('/')[-1]}{'+' if k else ''}"
                                              for r, k in ARMS])
def test_real_arm_checks_against_pinocchio(rel, kw):
    arm = urdf.load(robots_dir() / rel, **kw)
    res = checks.check(arm, n_samples=10, tol=TOL, cflags=CFLAGS)
    assert all(r.ok for r in res), "\n".join(str(m) for r in res for m in r.mismatches[:2])
    pinocchio = [r for r in res if r.name == "C vs Pinocchio (crba, rnea, frames)"]
    assert pinocchio and pinocchio[0].tol <= 1e-9, [(r.name, r.detail) for r in res]


def test_check_fails_on_a_wrong_model():
    """The comparison can fail: a mass changed by 1e-7 relative shows against Pinocchio."""
    arm = urdf.load(robots_dir() / "double_pendulum_description/urdf/double_pendulum.urdf")
    b = arm.bodies[1]
    wrong = replace(arm, bodies=(arm.bodies[0], replace(b, mass=b.mass * (1 + 1e-7))))
    res = {r.name: r for r in checks.check(wrong, n_samples=4, cflags=CFLAGS)}
    assert res["C vs CasADi evaluation"].ok             # the C is the model's C ...
    bad = res["C vs Pinocchio (crba, rnea, frames)"]    # ... but the model is not the URDF's
    assert not bad.ok and 1e-9 < bad.worst < 1e-6


# (file, urdf.load keywords, the element named, words of the reason)
REFUSED = [
    ("ur_description/urdf/ur3.urdf", {}, "robot", "no <link>"),   # empty; Pinocchio fails too
    ("baxter_description/urdf/baxter.urdf", {}, "link[name=torso]", "branches"),
    ("talos_data/robots/talos_full_v2.urdf", {}, "link[name=base_link]", "branches"),
    ("so_arm_description/urdf/so101.urdf", {"end": "gripper_frame_link"},
     "link[name=gripper_link]", "joint 'gripper' moves a second chain"),
    ("z1_description/urdf/z1.urdf", {"end": "gripperStator"}, "joint[name=jointGripper]",
     "after the end frame"),
    ("hector_description/robots/quadrotor_base.urdf", {}, "robot", "nothing moves"),
    # inertias no body can have
    ("pr2_description/urdf/pr2.urdf", {}, "link[name=sensor_mount_link]/inertial/inertia",
     "triangle inequality"),
    ("tiago_description/robots/tiago.urdf", {},
     "link[name=base_antenna_left_link]/inertial/inertia", "not positive semi-definite"),
    # a massless foot with inertia: refused on the moving leg (the other leg, locked, is
    # part of the fixed base there, where its foot's inertia would only be noted)
    ("bolt_description/robots/bolt.urdf",
     {"end": "FL_FOOT", "lock": ("FR_HAA", "FR_HFE", "FR_KFE")},
     "link[name=FL_FOOT]/inertial/inertia",
     "massless link (mass 0) must have zero inertia where it moves"),
]


@pytest.mark.parametrize("rel,kw,key,words", REFUSED,
                         ids=[f"{r.split('/')[-1]}{'+' if k else ''}" for r, k, _, _ in REFUSED])
def test_real_refusals_named(rel, kw, key, words):
    path = robots_dir() / rel
    with pytest.raises(SpecError) as e:
        urdf.load(path, **kw)
    assert e.value.source == str(path) and e.value.key == key and words in e.value.message


def test_digit_name_generates_its_own_prefix(tmp_path):
    arm = urdf.load(robots_dir() / "double_pendulum_description/urdf/double_pendulum.urdf")
    assert arm.name == "2dof_planar" and arm.cname == "r2dof_planar"
    files = emit_spatial.render(arm)
    assert {"r2dof_planar_model.h", "r2dof_planar_casadi.c", "mg_rigid_model.h"} <= set(files)
    assert b"r2dof_planar_model" in files["r2dof_planar_model.c"]
    other = urdf.load(robots_dir() / "double_pendulum_description/urdf/double_pendulum.urdf",
                      name="pendulum")
    assert "pendulum_model.h" in emit_spatial.render(other)


@pytest.fixture
def hostile(tmp_path):
    (tmp_path / "text.urdf").write_text("this is not XML\n")
    (tmp_path / "empty.urdf").write_bytes(b"")
    (tmp_path / "dir.urdf").mkdir()
    (tmp_path / "mg.urdf").write_text('<robot name="mg"><link name="a"/></robot>')
    return {"text.urdf": "invalid XML", "empty.urdf": "empty file",
            "missing.urdf": "cannot read", "dir.urdf": "cannot read",
            "mg.urdf": "robot[name]: 'mg'"}


def test_hostile_files_through_the_cli(tmp_path, hostile, capsys):
    for name, words in hostile.items():
        f = tmp_path / name
        assert cli.main(["check", str(f)]) == 2, name
        out = capsys.readouterr()
        lines = out.err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"modelgen: error: {f}: "), out.err
        assert words in lines[0] and out.out == ""
    # and the real entry point
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "check", str(tmp_path / "text.urdf")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith("modelgen: error: ") and "invalid XML" in r.stderr
