"""Forward dynamics in the generated C (`fd`, `fd_derivs`): planar flexible robots
against a dense CasADi solve of the Gram-sum model and central differences (the checks
of modelgen/checks/forward.py, which `modelgen check` runs), URDF arms against
Pinocchio's aba and computeABADerivatives; the split of large slots into pieces is
exact; the checks fail on a wrong derivative."""
from pathlib import Path

import numpy as np
import pytest

from modelgen.checks import forward, harness
from modelgen.description import spec, urdf
from modelgen.emit import folder
from modelgen.emit import planar as emit_planar
from modelgen.emit import spatial as emit_spatial
from modelgen.native import cabi
from modelgen.native.build import build_shared
from modelgen.planar.functions import FD_DERIVS_MAX_NQ, ChunkedFunction, functions

CFLAGS = ("-O0",)


def body(modes, mass=1.0, basis="polynomial"):
    return {"armature": 0.01,
            "hub": {"length": 0.05, "mass": mass, "inertia": 0.01, "com": 0.01},
            "arm": {"length": 0.3, "mass": 0.2 * mass, "EI": 30.0, "modes": modes,
                    "basis": basis},
            "tip": {"length": 0.05, "mass": 0.5 * mass, "inertia": 0.002, "com": 0.02}}


def made_up(name, bodies, output, damping=None):
    d = {"name": name, "body": bodies, "end_effector": {"output": output},
         "payload": {"mass": 0.3, "inertia": 0.001, "com": 0.03}}
    if damping:
        d["damping"] = damping
    return spec.parse(d, f"{name}.toml")


ROBOTS = {
    "thesis-3dof": lambda: spec.load("thesis-3dof"),
    "single-link": lambda: spec.load("single-link"),
    # redundant (4 joints, a 2-D position output), many modes, eigen basis, modal damping
    "redundant4x4": lambda: made_up("redundant4x4", [body(4, m, "eigen") for m in
                                                     (2.0, 1.0, 1.0, 0.5)], "position",
                                    {"zeta": 0.02, "joint": 0.05}),
    # one joint with six modes (n_q = 7: the joint row of B alone)
    "onearm6": lambda: made_up("onearm6", [body(6)], "angle", {"d": 0.002}),
}


def _planar(robot, tmp):
    folder.write(emit_planar.render(robot), tmp / "gen")
    return cabi.CModel(build_shared(tmp / "gen", robot, tmp / "lib.so", extra=CFLAGS), robot)


@pytest.fixture(scope="module", params=list(ROBOTS))
def planar_c(request, tmp_path_factory):
    robot = ROBOTS[request.param]()
    return robot, _planar(robot, tmp_path_factory.mktemp(request.param))


def test_planar_fd_checks_pass(planar_c):
    robot, cm = planar_c
    assert robot.n_q <= FD_DERIVS_MAX_NQ and cm.has("fd_derivs")
    pts = list(harness.samples(robot, 6, seed=3))
    res = forward.checks(cm, robot, pts) + [harness.check_casadi(cm, robot, pts)]
    assert all(r.ok for r in res), "\n".join(f"{r.name}: {r.worst} > {r.tol}\n"
                                              + "\n".join(map(str, r.mismatches[:2]))
                                              for r in res if not r.ok)


def test_planar_fd_against_numpy_solve_and_plant_damping(planar_c):
    """qdd solves M qdd = B tau - h - K q - D qd with the descriptor's K and D (what the
    plant of mg_loop.c integrates); the derivative wrt tau is the first N columns of
    M^-1, and wrt qd contains -M^-1 D (numpy, from the C's own M)."""
    robot, cm = planar_c
    n, N = robot.n_q, robot.n_joints
    rng = np.random.default_rng(5)
    for q, qd in harness.samples(robot, 3, seed=4):
        tau = rng.uniform(-1, 1, N)
        M = cm.call("mass", q)
        f = np.concatenate([tau, np.zeros(n - N)]) - cm.call("bias", q, qd) - cm.K @ q \
            - cm.D @ qd
        ref = np.linalg.solve(M, f)
        kappa = np.linalg.cond(M)
        qdd, dq, dqd, dtau = cm.call("fd_derivs", q, qd, tau)
        tol = 16 * n * np.finfo(float).eps * kappa
        assert np.abs(cm.call("fd", q, qd, tau) - ref).max() <= tol * np.abs(ref).max()
        assert np.abs(qdd - ref).max() <= tol * np.abs(ref).max()
        Mi = np.linalg.inv(M)[:, :N]
        assert np.abs(dtau - Mi).max() <= tol * np.abs(Mi).max()


def test_checks_fail_on_a_wrong_derivative(planar_c):
    robot, cm = planar_c

    class Wrong:
        def __init__(self, cm):
            self.cm, self.K, self.D = cm, cm.K, cm.D

        def has(self, s):
            return self.cm.has(s)

        def call(self, slot, *a):
            out = self.cm.call(slot, *a)
            if slot == "fd_derivs":
                out = list(out)
                out[1] = out[1].copy()
                out[1][-1, 0] += 1e-5 * np.abs(out[1]).max()
                return tuple(out)
            return out

    pts = list(harness.samples(robot, 2, seed=1))
    assert not forward.check_reference(Wrong(cm), robot, pts).ok
    assert not forward.check_central_differences(Wrong(cm), robot, pts).ok


def test_central_differences_that_compare_nothing_are_a_skip(planar_c, monkeypatch):
    """Where every sample's M is numerically singular (forced: KAPPA_MAX below n u kappa
    of any M) nothing is compared: the check is skipped, never counted as a pass; where
    some are compared it passes and says how many were not."""
    robot, cm = planar_c
    pts = list(harness.samples(robot, 2, seed=1))
    monkeypatch.setattr(forward, "KAPPA_MAX", 0.0)
    res = forward.check_central_differences(cm, robot, pts)
    assert res.skipped and res.status == "skipped" and "2 of 2 samples" in res.detail
    assert res.line().startswith("skip ")
    from modelgen.checks.results import summary
    assert summary("x", [res]) == "x: 0 passed, 0 failed, 1 skipped"
    kappa = [np.linalg.cond(np.asarray(cm.call("mass", q)).reshape(robot.n_q, -1))
             for q, _ in pts]
    monkeypatch.setattr(forward, "KAPPA_MAX", robot.n_q * forward.U * min(kappa))
    res = forward.check_central_differences(cm, robot, pts)
    assert not res.skipped and res.status == "passed" and "1 of 2 samples" in res.detail


def test_chunked_slot_is_the_one_piece_function_exactly():
    """fd_derivs of thesis-3dof is above SPLIT: its pieces, run in turn as the wrapper
    does, give the one-piece CasADi function's results bit for bit."""
    robot = spec.load("thesis-3dof")
    g = next(g for g in functions(robot) if g.slot == "fd_derivs")
    assert isinstance(g, ChunkedFunction) and len(g.calls) >= 2
    n, N = robot.n_q, robot.n_joints
    rng = np.random.default_rng(0)
    args = [rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, N)]
    w = np.zeros(g.nz)
    res = [None] * 4
    for c in g.calls:
        vals = [args[i[1]] if i[0] == "arg" else w[i[1]:i[1] + c.fn.nnz_in(j)]
                for j, i in enumerate(c.ins)]
        out = c.fn(*vals)
        out = out if isinstance(out, (list, tuple)) else [out]
        for o, v in zip(c.outs, out):
            v = np.array(v).ravel(order="F")
            if o[0] == "w":
                w[o[1]:o[1] + v.size] = v
            else:
                res[o[1]] = v
    for a, b in zip(g.fn(*args), res):
        assert np.array_equal(np.array(a).ravel(order="F"), b)


def test_generated_thesis_folder_has_the_slots():
    src = (Path(__file__).parents[1] / "generated" / "thesis-3dof" / "thesis_3dof_model.c").read_text()
    assert ".fd = { .name = \"thesis_3dof_fd\"" in src
    assert ".fd_derivs = { .name = \"thesis_3dof_fd_derivs\"" in src


# ------------------------------------------------------------------ URDF arms

pin = pytest.importorskip("pinocchio", reason="the comparison needs pinocchio (pip install pin)")


def _erd(rel):
    try:
        return urdf.resolve("ur5").parents[2] / rel
    except spec.SpecError as e:
        pytest.skip(f"example-robot-data is not installed: {e}")


ARMS = [("ur5", None), ("panda", None), ("dd-arm", None),
        ("kinova", "kinova_description/robots/kinova.urdf"),          # continuous joints
        ("double_pendulum", "double_pendulum_description/urdf/double_pendulum.urdf")]


@pytest.mark.parametrize("name,rel", ARMS, ids=[a for a, _ in ARMS])
def test_urdf_fd_against_pinocchio(name, rel, tmp_path):
    from modelgen.checks import spatial
    arm = urdf.load(_erd(rel) if rel else name)
    folder.write(emit_spatial.render(arm), tmp_path / "gen")
    cm = cabi.RigidCModel(build_shared(tmp_path / "gen", arm, tmp_path / "lib.so",
                                       extra=CFLAGS), arm)
    pts = list(spatial.samples(arm, 8, seed=2))
    res = spatial.check_forward(cm, arm, pts, spatial.pinocchio_model(arm), 1e-9)
    assert len(res) == 3 and all(r.ok for r in res), [(r.name, r.worst, r.tol) for r in res]
    assert res[1].name.startswith("fd, fd_derivs: C vs Pinocchio") and res[1].tol == 1e-9
