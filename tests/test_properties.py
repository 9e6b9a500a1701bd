"""Property-based tests (hypothesis) of the description parser and the generator: malformed
descriptions are refused with a message, valid ones generate.

- Any malformed description - random TOML-ish tables, valid descriptions with one
  mutation (wrong type, negative/zero/NaN/inf/huge number, unknown key, missing field,
  table replaced by a scalar, random string), random text and bytes - gives SpecError
  naming a key path (never another exception); a defect that must be an error is named
  exactly; through `modelgen generate` it exits 2 and writes nothing.
- Random valid descriptions (1-3 bodies, optional arms/tips/payload, 1-3 modes per arm,
  either basis) generate C that compiles strict and passes every `modelgen check`.
"""
import contextlib
import copy
import io
import json
import math
import os
import re
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, Phase, example, given, note, settings
from hypothesis import strategies as st

from modelgen import cli
from modelgen.checks import harness
from modelgen.description import spec
from modelgen.description.spec import SpecError

TOP = {"name", "description", "rigid", "body", "payload", "end_effector", "damping",
       "analysis", "gravity", "model"}
TABLE_KEYS = {
    "": TOP,
    "body": {"hub", "arm", "tip", "armature"},
    "hub": {"length", "mass", "inertia", "com"},
    "tip": {"length", "mass", "inertia", "com"},
    "payload": {"length", "mass", "inertia", "com"},
    "arm": {"length", "mass", "EI", "modes", "basis"},
    "end_effector": {"body", "x", "output"},
    "damping": {"d", "zeta", "joint"},
    "analysis": {"joints"},
    "gravity": {"g", "direction"},
    "model": {"stiffening"},
}
ALL_KEYS = sorted(set().union(*TABLE_KEYS.values()))
# required leaves (deleting one is an error named at it)
REQUIRED = {("hub", "length"), ("hub", "mass"), ("hub", "inertia"), ("tip", "length"),
            ("tip", "mass"), ("tip", "inertia"), ("payload", "mass"), ("payload", "inertia"),
            ("arm", "length"), ("arm", "mass"), ("arm", "EI"), ("arm", "modes"),
            ("body", "hub"), ("", "name"), ("", "body")}
TWO_LINK = {
    "name": "two-link",
    "description": "two links, one flexible",
    "body": [
        {"armature": 0.01,
         "hub": {"length": 0.1, "mass": 1.0, "inertia": 0.01, "com": 0.05},
         "arm": {"length": 0.5, "mass": 0.2, "EI": 30.0, "modes": 2, "basis": "eigen"},
         "tip": {"length": 0.05, "mass": 0.5, "inertia": 0.002, "com": 0.02}},
        {"hub": {"length": 0.3, "mass": 0.5, "inertia": 0.02, "com": 0.15}},
    ],
    "payload": {"length": 0.02, "mass": 0.2, "inertia": 0.001, "com": 0.01},
    "end_effector": {"body": 2, "x": 0.31, "output": "position"},
    "damping": {"d": 0.01, "joint": 0.01},
    "analysis": {"joints": "free"},
}
BASES = [TWO_LINK] + [tomllib.loads((spec.ROBOTS_DIR / f"{n}.toml").read_text())
                      for n in spec.bundled()]
# deterministic in CI; MODELGEN_HYPOTHESIS_RANDOM=1 explores new examples on every run
RANDOM = bool(os.environ.get("MODELGEN_HYPOTHESIS_RANDOM"))
QUICK = settings(max_examples=150, deadline=None, database=None, derandomize=not RANDOM,
                 suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------ TOML writer

def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _str(k)


def _str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _str(v)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_val(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    raise TypeError(type(v))


def to_toml(d: dict) -> str:
    """Any table of TOML values as TOML (nested tables and arrays inline)."""
    return "".join(f"{_key(k)} = {_val(v)}\n" for k, v in d.items())


# ------------------------------------------------------------------ strategies

INT64 = st.integers(-2**63, 2**63 - 1)
SCALARS = (st.booleans() | INT64 | st.floats(allow_nan=True, allow_infinity=True)
           | st.text(max_size=12))
KEYS = st.sampled_from(ALL_KEYS) | st.text(min_size=1, max_size=8)
TOMLISH = st.recursive(SCALARS, lambda c: st.lists(c, max_size=3)
                       | st.dictionaries(KEYS, c, max_size=4), max_leaves=25)


def _walk(d, path=(), table=""):
    """(path, table kind, key path) of every entry of a description."""
    for k, v in d.items():
        p = path + (k,)
        kp = f"{_keypath(path)}.{k}" if path else k
        yield p, table, kp
        if k == "body" and isinstance(v, list) and not path:
            for i, b in enumerate(v):
                yield p + (i,), "", f"body[{i + 1}]"
                yield from _walk(b, p + (i,), "body")
        elif isinstance(v, dict):
            yield from _walk(v, p, k)


def _keypath(path) -> str:
    out = ""
    for k in path:
        if isinstance(k, int):
            out += f"[{k + 1}]"
        else:
            out += f".{k}" if out else k
    return out


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def _kind(path):
    """the table kind of the entry at path (its parent's key, 'body' for a body)."""
    parent = path[:-1]
    if not parent:
        return ""
    if isinstance(parent[-1], int):
        return "body"
    return parent[-1]


@st.composite
def mutated(draw):
    """(description, mutation, key path, must_fail) with exactly one defect."""
    base = copy.deepcopy(draw(st.sampled_from(BASES)))
    entries = [(p, kp) for p, _, kp in _walk(base)]
    path, kp = draw(st.sampled_from(entries))
    leaf = path[-1]
    parent = _get(base, path[:-1])
    value = parent[leaf]
    kind = _kind(path)
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    table = isinstance(value, dict)
    ops = ["unknown", "delete", "type"]
    ops += ["nonfinite", "negative", "zero", "huge"] if number else []
    ops += ["scalar"] if table else []
    ops += ["string"] if isinstance(value, str) else []
    op = draw(st.sampled_from(ops))
    must = False
    if op == "unknown":                 # an unknown key in this table (or the parent's)
        tpath = path if table else path[:-1]
        tkind = ("body" if isinstance(leaf, int) else leaf) if table else kind
        t = _get(base, tpath)
        allowed = TABLE_KEYS[tkind]
        k = draw(st.text(min_size=1, max_size=10).filter(lambda s: s not in allowed))
        t[k] = draw(SCALARS)
        kp = f"{_keypath(tpath)}.{k}" if tpath else k
        must = True
    elif op == "delete":
        del parent[leaf]
        must = (kind, leaf) in REQUIRED or (kind == "" and leaf == "body")
        if isinstance(leaf, int):       # a whole body: fine if others remain
            must = not parent
            kp = "body"
    elif op == "type":
        if number:
            bad = draw(st.text(max_size=5) | st.lists(st.integers(), max_size=2)
                       | st.dictionaries(st.sampled_from(["a", "b"]), st.integers(), max_size=2)
                       | st.booleans())
        elif isinstance(value, str):
            bad = draw(st.integers(-5, 5) | st.floats(allow_nan=False) | st.booleans()
                       | st.lists(st.text(max_size=3), max_size=2))
        elif isinstance(value, bool):
            bad = draw(st.text(max_size=5) | st.integers(0, 1) | st.floats(0, 1))
        elif isinstance(value, list):   # [[body]] as a scalar
            bad = draw(st.text(max_size=5) | st.integers() | st.floats())
        else:                           # a table
            bad = draw(st.text(max_size=5) | st.integers() | st.lists(st.integers(), max_size=2)
                       | st.booleans())
        parent[leaf] = bad
        must = True
    elif op == "nonfinite":
        parent[leaf] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        must = True
    elif op == "negative":
        parent[leaf] = -draw(st.floats(1e-300, 1e300)) if isinstance(value, float) \
            else -draw(st.integers(1, 10**6))
        must = True
    elif op == "zero":
        parent[leaf] = 0.0 if isinstance(value, float) else 0
    elif op == "huge":
        parent[leaf] = draw(st.sampled_from([1e300, 1.7976931348623157e308, 10**18]))
    elif op == "scalar":
        parent[leaf] = draw(SCALARS)
        must = True
    elif op == "string":
        parent[leaf] = draw(st.text(max_size=20))
        must = False                    # may hit a valid name or choice
    return base, f"{op} {kp}", kp, must


def _assert_named(e: SpecError, source: str):
    assert e.key, f"no key named: {e}"
    assert str(e).startswith(f"{source}: {e.key}: "), str(e)
    assert e.message


# ------------------------------------------------------------------ the parser

RANDOM_TABLES = st.dictionaries(KEYS, TOMLISH, max_size=6) | st.builds(
    lambda extra, bodies: {**extra, "name": "r", "body": bodies},   # past name and body
    st.dictionaries(st.sampled_from(sorted(TOP - {"name", "body"})), TOMLISH, max_size=3),
    st.lists(st.dictionaries(st.sampled_from(sorted(TABLE_KEYS["body"])) | KEYS,
                             TOMLISH | st.dictionaries(KEYS, SCALARS, max_size=5),
                             max_size=4), max_size=3))


@QUICK
@given(RANDOM_TABLES)
def test_random_tables_give_a_named_spec_error(data):
    try:
        spec.parse(data, "random.toml")
    except SpecError as e:
        _assert_named(e, "random.toml")


@settings(max_examples=400, deadline=None, database=None, derandomize=not RANDOM,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_one_mutation_is_caught_and_named(case):
    data, what, kp, must = case
    note(what)
    try:
        spec.parse(data, "robot.toml")
    except SpecError as e:
        _assert_named(e, "robot.toml")
        if must:
            assert e.key == kp, f"{what}: reported at {e.key!r}: {e}"
    else:
        assert not must, f"{what}: accepted"


@settings(max_examples=60, deadline=None, database=None, derandomize=not RANDOM,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated().filter(lambda c: c[3]))
def test_cli_exit_2_and_nothing_written(case):
    data, what, kp, _ = case
    note(what)
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "bad.toml"
        f.write_text(to_toml(data), encoding="utf-8")
        assert tomllib.loads(f.read_text(encoding="utf-8")).keys() == data.keys()
        out = Path(tmp) / "out"
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = cli.main(["generate", str(f), "--out", str(out)])
        assert rc == 2, what
        assert str(f) in err.getvalue() and kp in err.getvalue(), err.getvalue()
        assert [p.name for p in Path(tmp).iterdir()] == ["bad.toml"]


@settings(max_examples=80, deadline=None, database=None, derandomize=not RANDOM)
@given(st.binary(max_size=200) | st.text(max_size=200).map(lambda s: s.encode("utf-8")))
@example(b"name = \n")
@example(b"\xff\xfe")
@example(b'name = "x"\n[[body]]\nhub = 3\n')
def test_random_files_exit_2_and_nothing_written(raw):
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "any.toml"
        f.write_bytes(raw)
        out = Path(tmp) / "out"
        try:
            spec.load(str(f))
        except SpecError as e:
            assert str(e).startswith(str(f))
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = cli.main(["generate", str(f), "--out", str(out)])
        assert rc == 2 and "modelgen: error:" in err.getvalue()
        assert [p.name for p in Path(tmp).iterdir()] == ["any.toml"]


# ------------------------------------------------------------------ valid descriptions

@st.composite
def valid_description(draw):
    """A physically sensible description: 1-3 bodies, arms with 1-3 modes (at most 4
    elastic coordinates in all, to bound the C size), optional tips and payload. Three
    corners have tests of their own below: one rigid joint alone (n_q = 1), an
    end-effector on the first joint's axis, and a hub far lighter than its arm."""
    f = lambda lo, hi: draw(st.floats(lo, hi))  # noqa: E731
    nb = draw(st.integers(1, 3))
    budget = 4
    bodies = []

    def part(length_lo=0.0, length=True, inertia_lo=1e-4):
        m = f(0.1, 3.0)
        com = f(0.0, 0.1)
        p = {"mass": m, "inertia": m * com * com * f(1.0, 2.0) + f(inertia_lo, 0.05),
             "com": com}
        if length:
            p["length"] = f(length_lo, 0.3)
        return p

    for i in range(nb):
        b = {"hub": part(inertia_lo=0.01)}   # a motor's rotor at least
        if budget and (draw(st.booleans()) or nb == 1):
            k = draw(st.integers(1, min(3, budget)))
            budget -= k
            b["arm"] = {"length": f(0.2, 0.8), "mass": f(0.05, 0.5), "EI": f(5.0, 60.0),
                        "modes": k, "basis": draw(st.sampled_from(["polynomial", "eigen"]))}
        if draw(st.booleans()):
            b["tip"] = part()
        if draw(st.booleans()):
            b["armature"] = f(0.0, 0.05)
        bodies.append(b)
    d = {"name": draw(st.from_regex(r"\A[A-Za-z][A-Za-z0-9_-]{0,12}\Z").filter(
        lambda s: s.replace("-", "_") != "mg")), "body": bodies}
    if draw(st.booleans()):
        d["payload"] = part(length=draw(st.booleans()))
    if draw(st.booleans()):
        d["end_effector"] = {"output": draw(st.sampled_from(["pose", "position", "angle"]))}
    dmp = draw(st.sampled_from(["none", "d", "zeta"]))
    if dmp != "none":
        d["damping"] = {dmp: f(0.0, 0.02), "joint": f(0.0, 0.02)}
    return d


@pytest.mark.slow
@settings(max_examples=5, deadline=None, database=None, derandomize=not RANDOM,
          phases=[Phase.explicit, Phase.generate],   # no shrinking: each example compiles
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(valid_description())
def test_random_valid_descriptions_generate_and_pass_check(data):
    robot = spec.parse(data, "random.toml")
    note(f"{robot.name}: {robot.n_joints} joints, {robot.n_elastic} elastic, "
         f"output {robot.output}\n{to_toml(data)}")
    results = harness.run(robot, n_samples=3)  # generates, compiles strict, checks
    bad = [f"{r.name}: worst {r.worst:.3g} > {r.tol:.3g}" for r in results if not r.ok]
    assert not bad, bad


@pytest.mark.slow
def test_light_hub_passes_the_energy_check():
    data = {"name": "A", "body": [{"hub": {"mass": 0.1, "inertia": 0.0001, "com": 0.0,
                                           "length": 0.0},
                                   "arm": {"length": 0.2, "mass": 0.05, "EI": 5.0,
                                           "modes": 1, "basis": "polynomial"}}]}
    results = harness.run(spec.parse(data, "light.toml"), n_samples=3)
    assert [r.name for r in results if not r.ok] == []


ONE_RIGID_JOINT = {"name": "one", "body": [{"hub": {"length": 0.3, "mass": 1.0,
                                                     "inertia": 0.05, "com": 0.15}}]}


def test_one_rigid_joint_passes_check():
    results = harness.run(spec.parse(ONE_RIGID_JOINT, "one.toml"), n_samples=3)
    assert all(r.ok for r in results)


def test_end_effector_on_the_base_axis_is_rejected():
    data = {"name": "axis", "body": [{"hub": {"length": 0.0, "mass": 1.0, "inertia": 0.05},
                                      "arm": {"length": 0.3, "mass": 0.2, "EI": 10.0,
                                              "modes": 1}}],
            "end_effector": {"x": 0.0, "output": "angle"}}
    with pytest.raises(SpecError) as e:
        spec.parse(data, "axis.toml")
    assert e.value.key == "end_effector.x"


def test_name_colliding_with_the_runtime_prefix_is_rejected():
    data = copy.deepcopy(TWO_LINK)
    data["name"] = "mg"
    with pytest.raises(SpecError) as e:
        spec.parse(data, "mg.toml")
    assert e.value.key == "name"
