"""Descriptions: bundled robots load; every kind of bad file gives exit 2, names the
file, the key path and the problem, and writes nothing."""
import copy
import math

import pytest

from modelgen import cli
from modelgen.description import spec
from modelgen.description.spec import SpecError

GOOD = {
    "name": "two-link",
    "body": [
        {"hub": {"length": 0.1, "mass": 1.0, "inertia": 0.01, "com": 0.05},
         "arm": {"length": 0.5, "mass": 0.2, "EI": 30.0, "modes": 2},
         "tip": {"length": 0.05, "mass": 0.5, "inertia": 0.002, "com": 0.02}},
        {"hub": {"length": 0.3, "mass": 0.5, "inertia": 0.02, "com": 0.15}},
    ],
    "damping": {"d": 0.01, "joint": 0.01},
}


def test_bundled_robots_load():
    names = spec.bundled()
    assert {"thesis-3dof", "single-link", "clamped-beam"} <= set(names)
    r = spec.load("thesis-3dof")
    assert (r.n_joints, r.n_elastic, r.n_out) == (3, 4, 3)
    assert r.ee_x == pytest.approx(0.070 + 0.105)   # payload centroid beyond joint 3
    assert [b.armature for b in r.bodies] == [0.0, 0.05, 0.03]
    assert r.as_rigid().n_elastic == 0 and r.as_rigid().n_q == 3
    assert r.with_modes(3).n_elastic == 6


def test_user_file_works_like_a_bundled_name(tmp_path):
    import tomllib
    src = spec.ROBOTS_DIR / "single-link.toml"
    f = tmp_path / "mine.toml"
    f.write_text(src.read_text())
    a, b = spec.load(str(f)), spec.load("single-link")
    assert a.bodies == b.bodies and a.ee_x == b.ee_x and tomllib.loads(src.read_text())


def _mut(path, value=None, delete=False):
    d = copy.deepcopy(GOOD)
    *head, last = path
    t = d
    for k in head:
        t = t[k]
    if delete:
        del t[last]
    else:
        t[last] = value
    return d


BAD = [
    (_mut(["colour"], "red"), "colour", "unknown key"),
    (_mut(["body", 0, "arm", "stifness"], 3.0), "body[1].arm.stifness", "unknown key"),
    (_mut(["body", 0, "hub", "mass"], delete=True), "body[1].hub.mass", "missing"),
    (_mut(["body", 0, "arm", "EI"], "stiff"), "body[1].arm.EI", "must be a number"),
    (_mut(["body", 0, "arm", "length"], -0.5), "body[1].arm.length", "positive"),
    (_mut(["body", 0, "arm", "mass"], 0), "body[1].arm.mass", "positive"),
    (_mut(["body", 0, "arm", "EI"], 0.0), "body[1].arm.EI", "positive"),
    (_mut(["body", 0, "arm", "EI"], math.nan), "body[1].arm.EI", "finite"),
    (_mut(["body", 1, "hub", "length"], math.inf), "body[2].hub.length", "finite"),
    (_mut(["body", 0, "arm", "modes"], 0), "body[1].arm.modes", "at least 1"),
    (_mut(["body", 0, "arm", "modes"], 2.5), "body[1].arm.modes", "integer"),
    (_mut(["body", 0, "arm", "basis"], "fourier"), "body[1].arm.basis", "one of"),
    (_mut(["end_effector"], {"body": 3}), "end_effector.body", "does not exist"),
    (_mut(["end_effector"], {"body": 2, "x": 5.0}), "end_effector.x", "beyond"),
    (_mut(["body"], []), "body", "non-empty"),
    (_mut(["body"], delete=True), "body", "missing"),
    (_mut(["name"], " - "), "name", "no letters or digits"),
    (_mut(["name"], 3), "name", "non-empty string"),
    (_mut(["name"], "x" * 49), "name", "longer than"),
    (_mut(["name"], "MG-arm"), "name", "runtime's own"),
    (_mut(["damping", "zeta"], 0.1), "damping", "either d"),
    (_mut(["body", 0, "hub", "inertia"], 0.0001), "body[1].hub.inertia", "below mass*com^2"),
    (_mut(["rigid"], "yes"), "rigid", "true or false"),
]


@pytest.mark.parametrize("data,key,words", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_description_is_named(data, key, words):
    with pytest.raises(SpecError) as e:
        spec.parse(data, "robot.toml")
    assert e.value.key == key
    assert words in e.value.message
    assert str(e.value).startswith("robot.toml: " + key)


def _toml(d):
    """Minimal TOML writer for the test descriptions (tables, arrays of tables)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v + '"'
        if isinstance(v, float) and math.isnan(v):
            return "nan"
        if isinstance(v, float) and math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)
    lines = []
    for k, v in d.items():
        if not isinstance(v, (dict, list)) or (isinstance(v, list) and not v):
            lines.append(f"{k} = {val(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{a} = {val(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v:
            for item in v:
                lines.append(f"[[{k}]]")
                lines += [f"{a} = {val(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("data,key,words", BAD[:12], ids=[b[1] for b in BAD[:12]])
def test_cli_bad_file_exit_2_and_nothing_written(tmp_path, capsys, data, key, words):
    f = tmp_path / "bad.toml"
    f.write_text(_toml(data))
    out = tmp_path / "out"
    rc = cli.main(["generate", str(f), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert str(f) in err and key in err and words in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


def test_cli_invalid_toml_and_missing_file(tmp_path, capsys):
    f = tmp_path / "broken.toml"
    f.write_text("name = \n")
    assert cli.main(["generate", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "invalid TOML" in capsys.readouterr().err
    assert cli.main(["generate", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_good_description_roundtrips_through_toml(tmp_path):
    f = tmp_path / "two.toml"
    f.write_text(_toml(GOOD))
    r = spec.load(str(f))
    assert r.n_q == 4 and r.output == "position" and r.ee_x == pytest.approx(0.3)  # along body 2 from joint 2


# ------------------------------------------------ plausibility ranges of the description

IMPLAUSIBLE = [   # (path, value, key path, range): each was accepted before the ranges
    (["body", 0, "arm", "length"], 1e-300, "body[1].arm.length", "arm.length"),  # C had inf
    (["body", 0, "hub", "length"], 1e200, "body[1].hub.length", "length"),
    (["body", 0, "hub", "mass"], 1e-300, "body[1].hub.mass", "mass"),
    (["body", 0, "tip", "mass"], 1e6, "body[1].tip.mass", "mass"),
    (["body", 0, "arm", "mass"], 1e-9, "body[1].arm.mass", "mass"),
    (["body", 0, "arm", "EI"], 1e13, "body[1].arm.EI", "EI"),
    (["body", 0, "arm", "EI"], 1e-7, "body[1].arm.EI", "EI"),
    (["body", 0, "hub", "com"], 2e3, "body[1].hub.com", "com"),
    (["body", 1, "hub", "inertia"], 1e12, "body[2].hub.inertia", "inertia"),
    (["body", 0, "armature"], 1e12, "body[1].armature", "armature"),
    (["damping", "d"], 100.0, "damping.d", "d"),
    (["damping", "joint"], 1e7, "damping.joint", "joint"),
]


@pytest.mark.parametrize("path,value,key,kind", IMPLAUSIBLE)
def test_implausible_value_is_rejected_with_key_value_and_range(path, value, key, kind):
    with pytest.raises(SpecError) as e:
        spec.parse(_mut(path, value), "big.toml")
    lo, hi, unit = spec.PLAUSIBLE[kind]
    assert e.value.key == key
    assert repr(value) in e.value.message
    assert f"allowed {lo:g} to {hi:g} {unit}".rstrip() in e.value.message


def test_implausible_zeta_and_end_effector_x_are_rejected():
    d = _mut(["damping"], {"zeta": 50.0})
    with pytest.raises(SpecError, match=r"damping\.zeta: 50\.0 is not plausible"):
        spec.parse(d, "z.toml")
    d = _mut(["end_effector"], {"x": 5e3})
    with pytest.raises(SpecError, match=r"end_effector\.x: 5000\.0 m is not plausible"):
        spec.parse(d, "x.toml")


def test_range_limits_and_zeros_are_accepted():
    P = spec.PLAUSIBLE
    d = _mut(["body", 0, "arm"], {"length": P["arm.length"][0], "mass": P["mass"][0],
                                  "EI": P["EI"][1], "modes": 1})
    d["body"][1]["hub"] = {"length": P["length"][1], "mass": P["mass"][1],
                           "inertia": P["inertia"][1], "com": 0.0}
    d["body"][0]["armature"] = 0.0
    d["damping"] = {"d": P["d"][1], "joint": 0.0}
    r = spec.parse(d, "limits.toml")
    assert r.bodies[0].arm.length == 1e-4 and r.bodies[1].hub.mass == 1e5


def test_cli_rejects_an_implausible_length_and_writes_nothing(tmp_path, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(_toml(_mut(["body", 0, "arm", "length"], 1e-300)))
    out = tmp_path / "out"
    assert cli.main(["generate", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "body[1].arm.length" in err and "1e-300" in err and "0.0001 to 1000 m" in err
    assert not out.exists()


def test_code_emission_never_writes_a_non_finite_constant():
    from modelgen.emit.common import _carray
    assert _carray([[1.0, 2.0], [3.0, 4.0]]) == "1.0, 3.0, 2.0, 4.0"
    for v in (math.inf, -math.inf, math.nan):
        with pytest.raises(ValueError, match="non-finite constant"):
            _carray([[1.0, v], [0.0, 1.0]])
