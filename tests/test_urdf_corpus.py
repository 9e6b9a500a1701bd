"""URDFs written by others: the serial arms of pybullet_data (the `pybullet` test extra)
and what `check` reports about a file Pinocchio cannot read.

tests/data/pybullet_corpus.md records, per serial arm of pybullet_data, whether modelgen
accepts it (and what `modelgen check` against Pinocchio then says) or refuses it and why;
tests/data/pybullet_corpus.py regenerates it. Here: the table is what modelgen does now,
no file that Pinocchio loads is refused without a physical reason (the REASONS of the
script), and every accepted arm's M(q) and inverse dynamics (CasADi evaluation, no C
build: the C is compared in the table and in test_urdf_real.py) agree with Pinocchio's."""
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from modelgen.checks import harness
from modelgen.checks import spatial as checks
from modelgen.description import urdf
from modelgen.spatial import model as spatial

pin = pytest.importorskip("pinocchio", reason="the comparison needs pinocchio (pip install pin)")
pytest.importorskip("pybullet_data", reason="the corpus is pybullet_data (pip install pybullet)")

_spec = importlib.util.spec_from_file_location(
    "pybullet_corpus", Path(__file__).parent / "data" / "pybullet_corpus.py")
corpus = importlib.util.module_from_spec(_spec)
sys.modules["pybullet_corpus"] = corpus
_spec.loader.exec_module(corpus)


@pytest.fixture(scope="module")
def arms():
    found, _ = corpus.corpus()
    return [(rel, nv, *corpus.classify(corpus.data_path() / rel)) for rel, nv in found]


def _table():
    rows = {}
    for line in corpus.TABLE.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if len(cells) == 5 and cells[0] not in ("file", "---|---|---|---|---"):
            rows[cells[0]] = cells
    return rows


def test_the_committed_table_is_what_modelgen_does(arms):
    rows = _table()
    assert sorted(rows) == sorted(rel for rel, *_ in arms), "regenerate the table"
    for rel, nv, status, detail, _ in arms:
        assert rows[rel][1] == str(nv) and rows[rel][2] == status, rel
        if status == "refused":
            assert rows[rel][4].split(":")[0] == detail.split(":")[0], rel
        else:
            assert rows[rel][3].endswith("0 failed") or "0 failed (" in rows[rel][3], rel


def test_no_serial_arm_is_refused_without_a_physical_reason(arms):
    assert len(arms) >= 10 and {"kuka_iiwa/model.urdf", "xarm/xarm6_robot.urdf"} <= {
        a[0] for a in arms}
    for rel, _, status, detail, _ in arms:
        assert status != "refused" or not detail.startswith("UNEXPLAINED"), (rel, detail)
    # the arms once refused: kuka (massless base with inertia), xarm6 (triangle inequality)
    st = {rel: status for rel, _, status, _, _ in arms}
    assert st["kuka_iiwa/model.urdf"] == "accepted"
    assert st["xarm/xarm6_robot.urdf"] == "accepted with --balance-inertia"


def test_every_accepted_arm_agrees_with_pinocchio(arms):
    """M and the inverse dynamics of every accepted file (one of each set of identical
    models) against Pinocchio at 3 random states, relative to max |M| and to the size of
    the torque's terms (checks.spatial.magnitudes): 1e-12, 100 times the roundoff of the
    sums of the largest arm's (7 bodies) terms."""
    seen = set()
    for rel, _, status, _, arm in arms:
        if arm is None or arm.bodies in seen:
            continue
        seen.add(arm.bodies)
        pm = checks.pinocchio_model(arm)
        E = spatial.evaluate(arm)
        for q, qd, qdd in checks.samples(arm, 3, seed=1):
            ref = checks.pinocchio_reference(pm, arm, q, qd, qdd)
            size = checks.magnitudes(arm, ref["mass"], qd, qdd)
            M, tau = E.mass(q), E.id(q, qd, qdd)
            assert np.abs(M - ref["mass"]).max() <= 1e-12 * size["mass"], rel
            assert np.abs(tau - ref["id"]).max() <= 1e-12 * size["id"], rel
    assert len(seen) >= 6


ONE = ('<robot name="one"><link name="base"/><link name="l1"><inertial><origin xyz="0.1 0 0"/>'
       '<mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/>'
       '</inertial></link><joint name="j1" type="revolute"><parent link="base"/>'
       '<child link="l1"/><origin xyz="{xyz}"/><axis xyz="0 0 1"/>'
       '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')


def test_a_comparison_that_did_not_happen_is_not_a_pass(tmp_path):
    """urdfdom refuses a tab inside xyz, modelgen reads it: the Pinocchio comparison is
    reported as skipped with urdfdom's reason, counted apart from the passes (summary and
    JSON), and does not fail the run."""
    f = tmp_path / "tab.urdf"
    f.write_text(ONE.format(xyz="0\t0 0.1"))
    arm = urdf.load(f)
    res = checks.check(arm, n_samples=2, cflags=("-O0",))
    skipped = [r for r in res if r.skipped]
    assert [r.name for r in skipped] == ["C vs Pinocchio"]
    why = skipped[0].detail
    assert why.startswith("skipped: Pinocchio could not load this file (")
    assert "Unable to parse component" in why
    assert skipped[0].status == "skipped" and skipped[0].line().startswith("skip ")
    assert all(r.ok for r in res)
    n = len(res)
    assert harness.summary("one", res) == f"one: {n - 1} passed, 0 failed, 1 skipped"
    js = harness.as_json("one", res)
    assert (js["passed"], js["failed"], js["skipped"]) == (n - 1, 0, 1)
    assert [c["status"] for c in js["checks"]].count("passed") == n - 1
    # the same file written as urdfdom reads it is compared (crba/rnea and aba), passes
    f.write_text(ONE.format(xyz="0 0 0.1"))
    res = checks.check(urdf.load(f), n_samples=2, cflags=("-O0",))
    assert harness.summary("one", res) == f"one: {n + 1} passed, 0 failed"


def test_an_output_that_cancels_is_compared_relative_to_its_terms():
    """pybullet_data's minitaur_single_motor: one joint whose gravity torque does not
    depend on q, so dqdd/dq = 0 exactly in the C and -3.5e-18 in Pinocchio's
    computeABADerivatives; relative to max|reference| that was an error of 1 (a false
    failure), relative to the size of its terms (checks.spatial._fd_sizes) it is roundoff."""
    arm = urdf.load(corpus.data_path() / "quadruped" / "minitaur_single_motor.urdf")
    res = {r.name: r for r in checks.check(arm, n_samples=10, cflags=("-O0",))}
    fd = res["fd, fd_derivs: C vs Pinocchio (aba, computeABADerivatives)"]
    assert fd.ok and fd.worst < 1e-14, fd.line()


def test_check_cli_reports_the_skip_notes_and_json(tmp_path, capsys):
    """`modelgen check` on pybullet_data's two-joint demo arm with --balance-inertia: the
    changed links are reported (never silent) and every check passes against a Pinocchio
    model changed the same way; without the option the file is refused naming it. On the
    tab file the Pinocchio line says `skip` and the JSON counts it apart."""
    from modelgen import cli
    xarm = str(corpus.data_path() / "TwoJointRobot_w_fixedJoints.urdf")
    assert cli.main(["check", xarm, "--samples", "2"]) == 2
    assert "--balance-inertia" in capsys.readouterr().err
    assert cli.main(["check", xarm, "--samples", "2", "--balance-inertia"]) == 0
    out = capsys.readouterr().out
    notes = [ln for ln in out.splitlines() if ln.startswith("note: link ")]
    assert len(notes) == 2 and all("relative change" in n for n in notes), out
    assert out.splitlines()[-1] == "TwoJointRobot: 7 passed, 0 failed"
    f = tmp_path / "tab.urdf"
    f.write_text(ONE.format(xyz="0\t0 0.1"))
    assert cli.main(["check", str(f), "--samples", "2", "--json"]) == 0
    cap = capsys.readouterr()
    js = json.loads(cap.out)
    assert js["skipped"] == 1 and js["failed"] == 0
    assert [c["name"] for c in js["checks"] if c["status"] == "skipped"] == ["C vs Pinocchio"]
    assert any(ln.startswith("skip C vs Pinocchio: skipped: Pinocchio could not load")
               for ln in cap.err.splitlines()), cap.err
    assert cap.err.splitlines()[-1].endswith("failed, 1 skipped")
    # --balance-inertia is a URDF option
    assert cli.main(["check", "single-link", "--balance-inertia"]) == 2
    assert "--balance-inertia" in capsys.readouterr().err


def test_end_help_says_what_the_default_is(capsys):
    from modelgen import cli
    with pytest.raises(SystemExit):
        cli.main(["check", "--help"])
    h = " ".join(capsys.readouterr().out.split())
    assert "the child link of the last revolute or continuous joint" in h
    assert "--balance-inertia" in h
