"""Rigid spatial arms: M, h, g, tau, pose and Jacobian against Pinocchio; generated C."""
import subprocess

import numpy as np
import pytest

from modelgen.emit import planar as codegen
from modelgen.spatial import model as spatial
from modelgen.description import urdf
from modelgen.description.spec import SpecError
from modelgen.emit import folder
from modelgen.emit import spatial as emit_spatial
from modelgen.checks import spatial as spatial_checks
from modelgen.native import cabi
from modelgen.native.build import build_shared
from modelgen.studies import report_spatial

try:
    import pinocchio as pin
except ImportError as e:   # CI installs it (the `test` extra); skip cleanly elsewhere
    pin = None
    PIN_REASON = f"pinocchio is not importable ({e}); pip install pin"
else:
    PIN_REASON = ""
needs_pin = pytest.mark.skipif(pin is None, reason=PIN_REASON or "pinocchio")

TOL = 1e-10
KEYS = ("mass", "bias", "gravity_torque", "nle", "id", "p", "R", "jac")


def _bundled(name, **kw):
    try:
        return urdf.load(name, **kw)
    except SpecError as e:
        pytest.skip(f"{name}: {e}")


def _casadi(arm, q, qd, qdd):
    E = spatial.evaluate(arm)
    p, R = E.fk(q)
    return dict(mass=E.mass(q), bias=E.bias(q, qd), gravity_torque=E.gravity_torque(q),
                nle=E.nle(q, qd), id=E.id(q, qd, qdd), p=p.ravel(), R=R, jac=E.jac(q))


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float).reshape(np.shape(a))
    return np.abs(a - b).max() / np.abs(b).max()


def _compare(arm, count, seed=0):
    model = spatial_checks.pinocchio_model(arm)
    worst = dict.fromkeys(KEYS, 0.0)
    for q, qd, qdd in spatial_checks.samples(arm, count, seed):
        got = _casadi(arm, q, qd, qdd)
        ref = spatial_checks.pinocchio_reference(model, arm, q, qd, qdd)
        for k in KEYS:
            worst[k] = max(worst[k], _rel(got[k], ref[k]))
    return worst


@needs_pin
@pytest.mark.parametrize("name", ["ur5", "panda", "dd-arm"])
def test_against_pinocchio_many_states(name):
    arm = _bundled(name)
    worst = _compare(arm, 200)
    bad = {k: v for k, v in worst.items() if not v <= TOL}
    assert not bad, f"{name}: relative errors above {TOL}: {bad}"


@needs_pin
def test_against_pinocchio_locked_joints_and_other_end():
    # UR5 cut after the elbow with the wrist locked (buildReducedModel), end at forearm_link
    arm = _bundled("ur5", end="forearm_link",
                   lock=["wrist_1_joint", "wrist_2_joint", "wrist_3_joint"])
    assert arm.n == 3
    worst = _compare(arm, 50, seed=1)
    assert max(worst.values()) <= TOL, worst


GENERAL = """<robot name="general">
  <link name="world"/>
  <link name="base"><inertial><mass value="3"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.2 -0.1 0.4"/></joint>
  <link name="a"><inertial><origin xyz="0.1 0.02 -0.03" rpy="0.3 0.2 0.1"/><mass value="2.5"/>
    <inertia ixx="0.04" ixy="0.002" ixz="-0.001" iyy="0.05" iyz="0.003" izz="0.03"/></inertial></link>
  <joint name="ja" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0.3 -0.5 0.8"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="b"><inertial><origin xyz="0.2 0 0.01"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.025"/></inertial></link>
  <joint name="jb" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.3 0.05 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="bx"><inertial><origin xyz="0 0.1 0"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="jbx" type="fixed"><parent link="b"/><child link="bx"/><origin xyz="0.1 0 0" rpy="0 0.5 0"/></joint>
  <link name="c"><inertial><origin xyz="0 0 0.1"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.012" iyz="0" izz="0.005"/></inertial></link>
  <joint name="jc" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.25 0 0" rpy="0 -1.5707963267948966 0.3"/><axis xyz="-1 0 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="tip"/>
  <joint name="jtip" type="fixed"><parent link="c"/><child link="tip"/><origin xyz="0.05 0.02 0.15" rpy="0.1 0.2 0.3"/></joint>
</robot>
"""


@needs_pin
def test_against_pinocchio_general_axes_offsets_and_gravity(tmp_path):
    """Unaligned and negative axes, rpy everywhere, fixed lumps, a tilted mount, a
    tipless end link without <inertial>, non-default gravity."""
    f = tmp_path / "general.urdf"
    f.write_text(GENERAL)
    arm = urdf.load(f, end="tip", gravity=(0.5, -1.0, -9.7))
    assert arm.n == 3 and arm.bodies[1].lumped == ("bx",)
    worst = _compare(arm, 100, seed=2)
    assert max(worst.values()) <= TOL, worst


@pytest.fixture(scope="module")
def panda_c(tmp_path_factory):
    arm = _bundled("panda")
    d = tmp_path_factory.mktemp("panda")
    folder.write(emit_spatial.render(arm), d / "gen")
    lib = build_shared(d / "gen", arm, d / "libpanda.so")    # -Werror -pedantic
    return arm, cabi.RigidCModel(lib, arm)


def test_generated_c_descriptor(panda_c):
    arm, cm = panda_c
    assert cm.joint_names == list(arm.joint_names) and cm.end_frame == "panda_hand_tcp"
    assert np.allclose(cm.gravity, [0, 0, -9.81])
    assert cm.body_mass == pytest.approx([b.mass for b in arm.bodies])
    for s in spatial.SLOTS:
        assert cm.has(s)


@needs_pin
def test_generated_c_against_pinocchio(panda_c):
    arm, cm = panda_c
    model = spatial_checks.pinocchio_model(arm)
    for q, qd, qdd in spatial_checks.samples(arm, 30, seed=3):
        got = spatial_checks._outputs(cm, q, qd, qdd)
        ref = spatial_checks.pinocchio_reference(model, arm, q, qd, qdd)
        for k in KEYS:
            assert _rel(got[k], ref[k]) <= TOL, k


def test_check_reports(panda_c):
    arm, _ = panda_c
    res = spatial_checks.check(arm, n_samples=5)
    names = [r.name for r in res]
    assert names[0] == "C vs CasADi evaluation" and any("Pinocchio" in n for n in names)
    assert all(r.ok for r in res), [(r.name, r.worst, r.detail) for r in res]
    if pin is None:
        assert any("skipped" in r.detail for r in res)


def test_plant_scale_functions(panda_c):
    arm, cm = panda_c
    rng = np.random.default_rng(4)
    q, qd = rng.uniform(-2, 2, arm.n), rng.uniform(-2, 2, arm.n)
    s = rng.uniform(0.5, 1.5, arm.n)
    # M and h + g are linear in the body inertias: sum over bodies of the unit-scaled parts
    parts_M = [cm.call("mass_s", q, np.eye(arm.n)[i]) for i in range(arm.n)]
    parts_n = [cm.call("nle_s", q, qd, np.eye(arm.n)[i]) for i in range(arm.n)]
    assert _rel(sum(si * P for si, P in zip(s, parts_M)), cm.call("mass_s", q, s)) < 1e-13
    assert _rel(sum(si * P for si, P in zip(s, parts_n)), cm.call("nle_s", q, qd, s)) < 1e-13
    assert np.array_equal(cm.call("mass_s", q, np.ones(arm.n)), cm.call("mass", q))


def test_formulation_costs():
    """The chosen formulations are the cheapest after CSE (RNEA for id, CRBA for M)."""
    arm = urdf.load("dd-arm")
    c = spatial.formulations(arm)
    assert c["M: crba"] < c["M: jtmj"] and c["id: rnea"] < c["id: mhg"]
    E = spatial.evaluate(arm)
    f = {g.slot: g.fn for g in spatial.functions(arm, "jtmj", "mhg")}
    q, qd, qdd = np.array([0.3, -1.0, 0.4]), np.array([1.0, -0.5, 2.0]), np.array([3, -1, 2.0])
    assert _rel(np.array(f["mass"](q)), E.mass(q)) < 1e-14
    assert _rel(np.array(f["id"](q, qd, qdd)).ravel(), E.id(q, qd, qdd)) < 1e-14


def test_generated_folder_builds_and_selftest_passes(tmp_path):
    arm = urdf.load("dd-arm")
    files = emit_spatial.render(arm)
    assert files == emit_spatial.render(arm)     # deterministic
    assert set(files) >= {"dd_arm_casadi.c", "dd_arm_casadi.h", "dd_arm_model.c",
                          "dd_arm_model.h", "dd_arm_selftest.c", "Makefile", "CMakeLists.txt",
                          "mg_model.h", "mg_rigid_model.h", folder.MANIFEST}
    assert b"DD Arm II" in files["dd_arm_model.h"]
    d = tmp_path / "dd"
    emit_spatial.generate(arm, d)
    r = subprocess.run(["make", "-s", "check"], cwd=d, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 failed" in r.stdout
    # a folder with foreign files is refused (the atomic writer of codegen)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "mine.txt").write_text("x")
    with pytest.raises(folder.OutputError):
        emit_spatial.generate(arm, tmp_path / "other")


def test_review_document():
    arm = urdf.load("dd-arm")
    md = report_spatial.render(arm)
    assert "| 3 | joint3 | revolute | +x |" in md and "M: crba" in md
    tex = report_spatial.render(arm, "tex")      # a whole LaTeX article, tables as longtable
    assert tex.startswith("\\documentclass") and "\\begin{longtable}" in tex
    assert tex.rstrip().endswith("\\end{document}")
