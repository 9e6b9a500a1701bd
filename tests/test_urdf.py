"""URDF import: accepted chains, lumping, end frames, locking, and every refusal named."""
import math

import numpy as np
import pytest

from modelgen.description import urdf
from modelgen.description.spec import SpecError

INERTIAL = ('<inertial><origin xyz="{c}" rpy="{r}"/><mass value="{m}"/>'
            '<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def link(name, m="1.0", c="0.1 0 0", r="0 0 0", ixx="0.01", iyy="0.02", izz="0.03",
         inertial=True):
    body = INERTIAL.format(m=m, c=c, r=r, ixx=ixx, iyy=iyy, izz=izz) if inertial else ""
    return f'<link name="{name}">{body}</link>'


def joint(name, parent, child, kind="revolute", xyz="0 0 0.1", rpy="0 0 0", axis="0 0 1",
          extra=""):
    ax = f'<axis xyz="{axis}"/>' if axis is not None else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/>{ax}{extra}</joint>')


def robot(*parts, name="t"):
    return f'<robot name="{name}">' + "".join(parts) + "</robot>"


def chain3(**over):
    """base -> l1 -> l2 -> l3 (revolute z, y, x) + a fixed tool."""
    parts = {
        "links": [link("base"), link("l1"), link("l2"), link("l3"), link("tool", m="0", c="0 0 0",
                                                                         ixx="0", iyy="0", izz="0")],
        "joints": [joint("j1", "base", "l1"), joint("j2", "l1", "l2", axis="0 1 0"),
                   joint("j3", "l2", "l3", axis="1 0 0", rpy="0.1 0.2 0.3")]}
    parts.update(over)
    if len(parts["joints"]) == 1:
        parts["joints"] = parts["joints"] + [joint("j2", "l1", "l2"), joint("j3", "l2", "l3")]
    tool = joint("jt", "l3", "tool", kind="fixed", axis=None, xyz="0.05 0 0")
    return robot(*parts["links"], *parts["joints"], tool)


def err(text, **kw) -> SpecError:
    with pytest.raises(SpecError) as e:
        urdf.loads(text, "test.urdf", **kw)
    return e.value


def test_serial_chain_parsed():
    a = urdf.loads(chain3(), "test.urdf")
    assert a.n == 3 and a.joint_names == ("j1", "j2", "j3") and a.end == "l3"
    assert a.root == "base" and a.cname == "t"
    b = a.bodies[2]
    assert b.axis == (1.0, 0.0, 0.0) and b.lumped == ("tool",)
    R = np.array(b.R0)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-15)
    assert np.allclose(R, urdf.rpy_matrix((0.1, 0.2, 0.3)))
    a2 = urdf.loads(chain3(), "test.urdf", end="tool")
    assert a2.end == "tool" and a2.pe == (0.05, 0.0, 0.0)


def test_rpy_convention_is_urdf_fixed_axis():
    r, p, y = 0.3, -0.4, 1.1
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    assert np.allclose(urdf.rpy_matrix((r, p, y)), Rz @ Ry @ Rx, atol=1e-15)
    # exact right angles snap (cos(pi/2) = 6e-17 becomes 0)
    assert urdf.rpy_matrix((math.pi / 2, 0, 0))[1, 1] == 0.0


def test_lumping_keeps_mass_and_centroid():
    txt = chain3(links=[link("base"), link("l1"), link("l2"), link("l3", m="2", c="0 0 0"),
                        link("tool", m="1", c="0 0 0", ixx="0.01", iyy="0.01", izz="0.01")])
    a = urdf.loads(txt, "test.urdf")
    b = a.bodies[2]
    assert b.mass == 3.0
    assert np.allclose(b.com, (0.05 / 3, 0, 0))
    Ic = np.array(b.inertia)
    # parallel axis: 2 kg at 0 and 1 kg at 0.05 about the combined centroid
    d1, d2 = 0.05 / 3, 0.05 - 0.05 / 3
    assert Ic[1, 1] == pytest.approx(0.02 + 0.01 + 2 * d1 ** 2 + d2 ** 2, rel=1e-14)
    assert Ic[0, 0] == pytest.approx(0.01 + 0.01, rel=1e-14)


def test_continuous_and_general_axis_accepted():
    txt = chain3(joints=[joint("j1", "base", "l1", kind="continuous"),
                         joint("j2", "l1", "l2", axis="1 1 0"),
                         joint("j3", "l2", "l3", axis="0 0 -2")])
    a = urdf.loads(txt, "test.urdf")
    assert a.bodies[0].kind == "continuous"
    assert np.allclose(a.bodies[1].axis, (2 ** -0.5, 2 ** -0.5, 0))
    assert a.bodies[2].axis == (0.0, 0.0, -1.0)


def test_explicit_lock_and_after_end():
    a = urdf.loads(chain3(), "test.urdf", lock=["j3"])
    assert a.n == 2 and a.locked == ("j3",) and set(a.bodies[1].lumped) == {"l3", "tool"}
    e = err(chain3(), end="l2")
    assert e.key == "joint[name=j3]" and "after the end frame" in e.message
    a = urdf.loads(chain3(), "test.urdf", end="l2", lock=["j3"])
    assert a.n == 2 and a.end == "l2"
    e = err(chain3(), lock=["nope"])
    assert e.key == "lock[nope]"
    e = err(chain3(), end="nope")
    assert e.key == "end[nope]" and "no link" in e.message
    e = err(chain3(), end="base")
    assert "no revolute" in e.message


@pytest.mark.parametrize("kind", ["floating", "planar", "prismatic"])
def test_unsupported_joint_on_the_chain_named(kind):
    txt = chain3(joints=[joint("j1", "base", "l1"), joint("bad", "l1", "l2", kind=kind),
                         joint("j3", "l2", "l3")])
    e = err(txt)
    assert e.key == "joint[name=bad]" and kind in e.message
    assert e.source == "test.urdf" and str(e).startswith("test.urdf: joint[name=bad]: ")


def test_prismatic_after_end_frame_locked_before_it_refused():
    fingers = [link("f1", m="0.1", c="0 0 0"), link("f2", m="0.1", c="0 0 0")]
    js = [joint("j1", "base", "l1"), joint("j2", "l1", "l2"), joint("j3", "l2", "l3"),
          joint("jt", "l3", "tool", kind="fixed", axis=None),
          joint("pf1", "l3", "f1", kind="prismatic", axis="0 1 0"),
          joint("pf2", "l3", "f2", kind="prismatic", axis="0 -1 0",
                extra='<mimic joint="pf1"/>')]
    base = [link("base"), link("l1"), link("l2"), link("l3"),
            link("tool", m="0", c="0 0 0", ixx="0", iyy="0", izz="0")]
    a = urdf.loads(robot(*base, *fingers, *js), "t.urdf", end="tool")
    assert a.n == 3 and a.locked == ("pf1", "pf2") and a.notes
    assert a.bodies[2].mass == pytest.approx(1.2)
    # a prismatic joint hanging off an earlier body is before the end frame
    js2 = js[:4] + [joint("pf1", "l2", "f1", kind="prismatic", axis="0 1 0")]
    e = err(robot(*base, fingers[0], *js2))
    assert e.key == "joint[name=pf1]" and "prismatic" in e.message and "before" in e.message


def test_branching_tree_named():
    txt = robot(link("base"), link("l1"), link("a"), link("b"),
                joint("j1", "base", "l1"), joint("ja", "l1", "a"), joint("jb", "l1", "b"))
    e = err(txt)
    assert e.key == "link[name=l1]" and "branches" in e.message and "ja" in e.message
    # choosing the end frame on one branch still refuses the moving other branch
    e = err(txt, end="a")
    assert e.key == "link[name=l1]" and "jb" in e.message
    a = urdf.loads(txt, "t.urdf", end="a", lock=["jb"])
    assert a.joint_names == ("j1", "ja")
    # fixed side branches are lumped, not refused
    txt2 = robot(link("base"), link("l1"), link("a"), link("s"),
                 joint("j1", "base", "l1"), joint("ja", "l1", "a"),
                 joint("js", "l1", "s", kind="fixed", axis=None))
    a = urdf.loads(txt2, "t.urdf")
    assert a.n == 2 and a.bodies[0].lumped == ("s",)


def test_closed_loop_and_cycles_named():
    txt = robot(link("base"), link("l1"), link("l2"), link("l3"),
                joint("j1", "base", "l1"), joint("j2", "l1", "l2"), joint("j3", "base", "l3"),
                joint("j4", "l3", "l2"))
    e = err(txt)
    assert e.key == "link[name=l2]" and "closed kinematic loop" in e.message
    e = err(robot(link("a"), link("b"), joint("j1", "a", "b"), joint("j2", "b", "a")))
    assert "cycle" in e.message
    e = err(robot(link("base"), link("l1"), link("x"), link("y"), joint("j1", "base", "l1"),
                  joint("j2", "x", "y"), joint("j3", "y", "x")))
    assert "cycle" in e.message or "not connected" in e.message
    e = err(robot(link("base"), link("l1"), link("other"), joint("j1", "base", "l1")))
    assert "several root links" in e.message


TOOL0 = link("tool", m="0", c="0 0 0", ixx="0", iyy="0", izz="0")


def with_l2(**kw):
    return chain3(links=[link("base"), link("l1"), link("l2", **kw), link("l3"), TOOL0])


def test_missing_inertial_is_massless():
    # URDF: no <inertial> is zero mass and inertia (Pinocchio reads it so); a massless
    # link between two joints is physical as long as something beyond it has inertia
    a = urdf.loads(with_l2(inertial=False), "test.urdf")
    assert a.bodies[1].mass == 0.0 and not np.any(a.bodies[1].Ic)
    assert a.bodies[2].mass == 1.0


def test_massless_subtree_is_singular_named():
    # j3 moves only l3 (no <inertial>) and the massless tool: row 3 of M is zero
    txt = chain3(links=[link("base"), link("l1"), link("l2"), link("l3", inertial=False), TOOL0])
    e = err(txt)
    assert e.key == "joint[name=j3]" and "massless" in e.message and "singular" in e.message
    assert "without <inertial>: l3" in e.message and "tool" in e.message
    # the shallowest such joint is named, with the others
    txt = chain3(links=[link("base"), link("l1"), link("l2", m="0", ixx="0", iyy="0", izz="0"),
                        link("l3", inertial=False), TOOL0])
    e = err(txt)
    assert e.key == "joint[name=j2]" and "j3" in e.message
    # locking the massless joint (or ending the chain before it) is the way out
    a = urdf.loads(txt, "test.urdf", lock=["j2", "j3"])
    assert a.n == 1


def test_point_mass_on_the_last_axis_is_singular_named():
    # j3 turns about x; l3 a point mass on its axis, the tool massless: M[3, 3] = 0
    txt = chain3(links=[link("base"), link("l1"), link("l2"),
                        link("l3", c="0.2 0 0", ixx="0", iyy="0", izz="0"), TOOL0])
    e = err(txt)
    assert e.key == "joint[name=j3]" and "no inertia about the joint axis" in e.message
    # off the axis it has a moment arm: accepted
    txt = chain3(links=[link("base"), link("l1"), link("l2"),
                        link("l3", c="0 0.2 0", ixx="0", iyy="0", izz="0"), TOOL0])
    assert urdf.loads(txt, "test.urdf").bodies[2].mass == 1.0


@pytest.mark.parametrize("field,value,key,words", [
    ("m", "nan", "link[name=l2]/inertial/mass", "finite"),
    ("m", "inf", "link[name=l2]/inertial/mass", "finite"),
    ("m", "-1", "link[name=l2]/inertial/mass", "negative"),
    ("m", "abc", "link[name=l2]/inertial/mass", "not a number"),
    ("ixx", "nan", "link[name=l2]/inertial/inertia", "finite"),
    ("ixx", "-0.01", "link[name=l2]/inertial/inertia", "not positive semi-definite"),
    ("izz", "0.5", "link[name=l2]/inertial/inertia", "triangle inequality"),
    ("c", "0 1", "link[name=l2]/inertial/origin", "expected 3 numbers"),
    ("c", "0 x 1", "link[name=l2]/inertial/origin", "not a number"),
    ("c", "0 inf 1", "link[name=l2]/inertial/origin", "finite"),
])
def test_bad_inertials_named(field, value, key, words):
    e = err(with_l2(**{field: value}))
    assert e.key == key and words in e.message
    assert value in e.message      # the value as written


def _inertial(ixx, iyy, izz, ixy="0", ixz="0", iyz="0", m="1"):
    return (f'<link name="l2"><inertial><mass value="{m}"/><inertia ixx="{ixx}" ixy="{ixy}" '
            f'ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial></link>')


def _chain_with(l2: str) -> str:
    return chain3(links=[link("base"), link("l1"), l2, link("l3"), TOOL0])


@pytest.mark.parametrize("scale", [1.0, 1e-9, 1e6])     # the tolerance is relative
def test_physical_inertias_accepted_impossible_refused(scale):
    # mass and inertia scaled together (a body of another density)
    def ok(*a, **k):
        return urdf.loads(_chain_with(_inertial(*(f"{float(v) * scale!r}" for v in a),
                                                m=f"{scale!r}", **k)), "t.urdf").bodies[1]

    def bad(*a, **k):
        return err(_chain_with(_inertial(*(f"{float(v) * scale!r}" for v in a),
                                         m=f"{scale!r}", **k)))

    assert not np.any(ok(0, 0, 0).Ic)            # point mass (sensor and tool frames)
    ok(0.01, 0.01, 0)                            # thin rod along z
    ok(0.01, 0.02, 0.03)                         # flat lamina: izz = ixx + iyy
    ok(0.01, 0.02, 0.03 * (1 + 5e-6))            # ... written to six digits
    e = bad(0.01, 0.02, 0.03 * (1 + 1e-4))
    assert e.key == "link[name=l2]/inertial/inertia" and "triangle" in e.message
    e = bad(0.01, 0.01, -0.01 * 1e-4)            # slightly negative: not roundoff
    assert "not positive semi-definite" in e.message
    # indefinite through the products of inertia (diagonal alone looks fine)
    e = bad(0.01, 0.01, 0.01, ixy=f"{0.02 * scale!r}")
    assert "not positive semi-definite" in e.message and "ixy=" in e.message
    # an inertia meant as zero, written with leftovers (icub's head): a point mass
    assert ok(0, 0, 0, ixz=f"{2.4e-35 * scale!r}").mass == scale


def test_massless_link_with_inertia_refused():
    e = err(with_l2(m="0"))
    assert e.key == "link[name=l2]/inertial/inertia" and "massless" in e.message


def test_bad_joints_named():
    e = err(chain3(joints=[joint("j1", "base", "l1", kind="hinge")]))
    assert e.key == "joint[name=j1]" and "unknown joint type 'hinge'" in e.message
    e = err(chain3(joints=[joint("j1", "base", "l1", xyz="0 0 nan")]))
    assert e.key == "joint[name=j1]/origin" and "finite" in e.message
    e = err(chain3(joints=[joint("j1", "base", "l1", axis="0 0 0")]))
    assert e.key == "joint[name=j1]/axis" and "zero" in e.message
    e = err(chain3(joints=[joint("j1", "base", "missing")]))
    assert e.key == "joint[name=j1]/child" and "not defined" in e.message
    e = err(robot(link("base"), link("l1"), joint("j1", "base", "l1"), joint("j1", "base", "l1")))
    assert e.key == "joint[name=j1]" and "twice" in e.message
    e = err(chain3(joints=[joint("j1", "base", "l1",
                                 extra='<limit lower="1" upper="-1" effort="1" velocity="1"/>')]))
    assert e.key == "joint[name=j1]/limit"


def test_bad_files_named(tmp_path):
    e = err("<robot><link name='a'>")
    assert "invalid XML" in e.message
    e = err("<sdf/>")
    assert "must be <robot>" in e.message
    with pytest.raises(SpecError) as ei:
        urdf.load(tmp_path / "none.urdf")
    assert "cannot read" in str(ei.value)
    with pytest.raises(SpecError):
        urdf.resolve("no-such-arm")


def test_bundled_dd_arm():
    a = urdf.load("dd-arm")
    assert a.n == 3 and a.end == "tool" and "DD Arm II" in a.description
    assert urdf.is_urdf("dd-arm") and urdf.is_urdf("x/y.URDF") and not urdf.is_urdf("thesis-3dof")
    assert "dd-arm" in urdf.bundled()


def _erd():
    try:
        return urdf.resolve("ur5")
    except SpecError as e:
        pytest.skip(f"example-robot-data is not installed: {e}")


def test_bundled_ur5_and_panda_from_example_robot_data():
    p = _erd()
    assert p.is_file() and "example-robot-data" in str(p)
    assert "modelgen" not in str(p.parent)      # never copied into the repository
    ur5 = urdf.load("ur5")
    assert ur5.n == 6 and ur5.end == "tool0" and ur5.locked == ()
    panda = urdf.load("panda")
    assert panda.n == 7 and panda.end == "panda_hand_tcp"
    assert panda.locked == ("panda_finger_joint1", "panda_finger_joint2")
    assert {"panda_hand", "panda_leftfinger", "panda_rightfinger"} <= set(panda.bodies[-1].lumped)


def _body():
    """chain3 without its <robot> element."""
    return chain3()[len('<robot name="t">'):-len("</robot>")]


@pytest.mark.parametrize("name,cname", [
    ("2dof_planar", "r2dof_planar"),          # example-robot-data's double pendulum
    ("my arm (v2)", "my_arm_v2"),
    ("UF_ROBOT", "UF_ROBOT"),
    ("dd-arm", "dd_arm"),
])
def test_robot_names_become_c_prefixes(name, cname):
    a = urdf.loads(robot(_body(), name=name), "t.urdf")
    assert a.name == name and a.cname == cname


@pytest.mark.parametrize("name", ["mg", "MG_tools", "---", " ", "x" * 60])
def test_robot_names_without_a_prefix_refused(name):
    body = _body()
    e = err(robot(body, name=name))
    assert e.key == "robot[name]" and repr(name) in e.message
    # the name override replaces it (and is checked the same way, under its own key)
    a = urdf.loads(robot(body, name=name), "t.urdf", name="arm 1")
    assert a.name == "arm 1" and a.cname == "arm_1"
    e = err(robot(body, name="fine"), name=name)
    assert e.key == "name" and repr(name) in e.message


def test_name_override_through_load(tmp_path):
    f = tmp_path / "2dof.urdf"
    f.write_text(chain3().replace('name="t"', "", 1))   # no name: the file's stem
    assert urdf.load(f).cname == "r2dof"
    assert urdf.load(f, name="pendulum").cname == "pendulum"


@pytest.mark.parametrize("content,words", [
    (b"hello, not xml", "invalid XML"),
    (b"", "empty file"),
    (b"  \n", "empty file"),
    (b"\x00\xff\xfe\x01", "invalid XML"),
    (b"<?xml version='1.0'?><sdf/>", "must be <robot>"),
])
def test_hostile_files_named(tmp_path, content, words):
    f = tmp_path / "arm.urdf"
    f.write_bytes(content)
    with pytest.raises(SpecError) as e:
        urdf.load(f)
    assert e.value.source == str(f) and words in e.value.message


def test_missing_file_and_directory_named(tmp_path):
    for p, words in ((tmp_path / "none.urdf", "No such file"), (tmp_path, "directory")):
        with pytest.raises(SpecError) as e:
            urdf.load(p)
        assert e.value.source == str(p) and "cannot read" in e.value.message
        assert words in e.value.message


# ------------------------------------------------------------------ files written by others

def _same_arm(a, b):
    return a.bodies == b.bodies and a.end == b.end and a.joint_names == b.joint_names


@pytest.mark.parametrize("head,attr", [
    ('<robot name="t" xmlns="http://www.ros.org">', ""),                 # a default xmlns
    ('<robot name="t" xmlns:drake="http://drake.mit.edu">', ' drake:ignore="true"'),
    ('<robot name="t">', ' drake:ignore="true"'),                        # prefix not declared
    ('<robot name="t" xmlns:xacro="http://ros.org/wiki/xacro">', ' xacro:x="1"'),
])
def test_namespaced_urdf_read_like_urdfdom(head, attr):
    """Names are read as written (urdfdom/TinyXML do no namespace processing): a default
    xmlns changes nothing, foreign prefixed attributes and elements are ignored."""
    plain = chain3()
    text = plain.replace('<robot name="t">', head, 1).replace(
        '<joint name="j2"', f'<joint name="j2"{attr}', 1).replace(
        "</robot>", '<drake:joint name="x" type="prismatic"/><drake:collision_filter_group '
        'name="g"/></robot>')
    assert _same_arm(urdf.loads(text, "test.urdf"), urdf.loads(plain, "test.urdf"))


def test_prefixed_root_is_not_a_robot():
    e = err('<urdf:robot xmlns:urdf="http://x" name="t"><link name="a"/></urdf:robot>')
    assert e.key == "urdf:robot" and "root element must be <robot>" in e.message


def test_massless_link_with_inertia_on_the_fixed_base_is_noted():
    """pybullet_data's kuka_iiwa: the base link has mass 0 and an inertia. On the base (and
    on links fixed to it) nothing of it enters M: accepted with a note."""
    base = link("base", m="0.0", c="0 0 0")
    plate = link("plate", m="0", c="0 0 0", ixx="0.5", iyy="0.5", izz="0.5")
    text = chain3(links=[base, plate, link("l1"), link("l2"), link("l3"),
                         link("tool", m="0", c="0 0 0", ixx="0", iyy="0", izz="0")],
                  joints=[joint("jp", "base", "plate", kind="fixed", axis=None),
                          joint("j1", "plate", "l1"), joint("j2", "l1", "l2", axis="0 1 0"),
                          joint("j3", "l2", "l3", axis="1 0 0", rpy="0.1 0.2 0.3")])
    a = urdf.loads(text, "test.urdf")
    notes = [n for n in a.notes if "mass 0 with inertia" in n]
    assert len(notes) == 2 and "link base:" in notes[0] and "link plate:" in notes[1]
    assert all("fixed base: ignored" in n for n in notes)
    ref = urdf.loads(chain3(), "test.urdf")
    assert a.bodies[1:] == ref.bodies[1:] and a.bodies[0].mass == ref.bodies[0].mass


def test_massless_link_with_inertia_that_moves_is_refused_naming_the_joint():
    text = chain3(links=[link("base"), link("l1"), link("l2", m="0", c="0 0 0"), link("l3"),
                         link("tool", m="0", c="0 0 0", ixx="0", iyy="0", izz="0")])
    e = err(text)
    assert e.key == "link[name=l2]/inertial/inertia"
    assert "zero inertia where it moves" in e.message and "joint 'j2'" in e.message


TROSSEN = robot(
    link("base_link"), link("shoulder_link"), link("upper_arm_link"), link("gripper_link"),
    '<link name="ee_arm_link"/>', link("gripper_prop_link", m="0.01"),
    link("gripper_bar_link", m="0.03"), '<link name="fingers_link"/>',
    link("left_finger_link", m="0.01"), link("right_finger_link", m="0.01"),
    joint("waist", "base_link", "shoulder_link"),
    joint("shoulder", "shoulder_link", "upper_arm_link", axis="0 1 0"),
    joint("wrist_angle", "upper_arm_link", "gripper_link", axis="0 1 0"),
    joint("ee_arm", "gripper_link", "ee_arm_link", kind="fixed", axis=None),
    joint("gripper", "ee_arm_link", "gripper_prop_link", kind="continuous", axis="1 0 0"),
    joint("gripper_bar", "ee_arm_link", "gripper_bar_link", kind="fixed", axis=None),
    joint("ee_bar", "gripper_bar_link", "fingers_link", kind="fixed", axis=None),
    joint("left_finger", "fingers_link", "left_finger_link", kind="prismatic", axis="0 1 0"),
    joint("right_finger", "fingers_link", "right_finger_link", kind="prismatic",
          axis="0 -1 0"), name="px100")


def test_prismatic_fingers_on_a_side_branch_suggest_the_end_that_works():
    """The Trossen arms: the gripper servo (continuous) ends the default chain, the
    prismatic fingers hang from a fixed side branch of the wrist's body. The message names
    the branch and the --end/--lock with which the file loads, and those do."""
    e = err(TROSSEN)
    assert e.key == "joint[name=left_finger]"
    assert "side branch (from link 'fingers_link', moved by joint 'wrist_angle')" in e.message
    assert "`--end fingers_link --lock gripper`" in e.message
    a = urdf.loads(TROSSEN, "test.urdf", end="fingers_link", lock=["gripper"])
    assert a.joint_names == ("waist", "shoulder", "wrist_angle")
    assert a.locked == ("gripper", "left_finger", "right_finger")


def test_balance_inertia_is_the_smallest_change_and_never_silent():
    """An inertia that breaks the triangle inequality (principal moments 1, 2, 4) is refused
    and the refusal names --balance-inertia; with it, the principal moments become the
    nearest (Euclidean) ones satisfying it, found here independently by SLSQP, with the
    same principal axes, and the change is reported."""
    from scipy.optimize import minimize
    bad = link("l2", ixx="0.01", iyy="0.02", izz="0.04")
    text = chain3(links=[link("base"), link("l1"), bad, link("l3"),
                         link("tool", m="0", c="0 0 0", ixx="0", iyy="0", izz="0")])
    e = err(text)
    assert "triangle inequality" in e.message and "--balance-inertia" in e.message
    a = urdf.loads(text, "test.urdf", balance_inertia=True)
    note = [n for n in a.notes if n.startswith("link l2: --balance-inertia")]
    assert len(note) == 1 and "relative change" in note[0]
    ev = np.array([0.01, 0.02, 0.04])
    r = minimize(lambda x: np.sum((x - ev) ** 2), ev, method="SLSQP", tol=1e-16,
                 constraints=[{"type": "ineq", "fun": lambda x: x[0] + x[1] - x[2]}])
    ref = urdf.loads(chain3(), "test.urdf")
    # the body of l2 is l2 alone (com 0.1 0 0): its inertia about the com is the new one
    got = np.linalg.eigvalsh(np.array(a.bodies[1].inertia))
    assert np.allclose(np.sort(got), np.sort(r.x), rtol=0, atol=1e-9)
    assert got[2] <= got[0] + got[1] + 1e-15
    assert np.allclose(np.diag(a.bodies[1].inertia), np.sort(r.x)[[0, 1, 2]], atol=1e-9)
    assert a.bodies[0] == ref.bodies[0] and a.bodies[2] == ref.bodies[2]
    assert urdf.loads(chain3(), "test.urdf", balance_inertia=True).notes == ref.notes
    # a negative moment is not balanced: it stays refused
    neg = chain3(links=[link("base"), link("l1"), link("l2", ixx="-0.01"), link("l3"),
                        link("tool", m="0", c="0 0 0", ixx="0", iyy="0", izz="0")])
    assert "not positive semi-definite" in err(neg, balance_inertia=True).message
