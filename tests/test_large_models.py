"""Checks that scale with the model: `harness.run` and the generated
self-test pass on correct large models whose magnitudes span decades, and still fail on
a corrupted one. Compiled at -O0: the 4x8-mode model takes minutes at -O2."""
import re
import subprocess
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from modelgen.checks import harness
from modelgen.description import spec
from modelgen.emit import folder
from modelgen.emit import planar as codegen
from modelgen.native.build import STRICT, build_shared, compiler
from modelgen.native.cabi import CModel
from modelgen.planar.functions import functions

CFLAGS = ("-O0",)


def arm(name, modes, basis="polynomial", length=1.0, mass=1.0, EI=1.0):
    """Four flexible bodies (hub, arm, tip) and a payload; lengths, masses and EI scaled."""
    L, m = length, mass
    body = {"armature": 0.01 * m * L ** 2,
            "hub": {"length": 0.05 * L, "mass": m, "inertia": 0.01 * m * L ** 2,
                    "com": 0.01 * L},
            "arm": {"length": 0.3 * L, "mass": 0.2 * m, "EI": 30.0 * EI, "modes": modes,
                    "basis": basis},
            "tip": {"length": 0.05 * L, "mass": 0.5 * m, "inertia": 0.002 * m * L ** 2,
                    "com": 0.02 * L}}
    return spec.parse({"name": name, "body": [body] * 4,
                       "payload": {"mass": 0.3 * m, "inertia": 0.001 * m * L ** 2,
                                   "com": 0.03 * L},
                       "end_effector": {"output": "pose"}}, f"{name}.toml")


# Over the samples |M| spans 1e4 (long-light, eigen) to 8e6 (arm4x8), K 4e3 to 4e14
# (short-stiff), the natural frequencies 3 rad/s (long-light) to 5e6 rad/s (short-stiff);
# arm4x8's tip slopes turn at 2.5e3 rad per unit of its highest mode coordinate.
ROBOTS = {
    "arm4x4": lambda: arm("arm4x4", 4),
    "arm4x8": lambda: arm("arm4x8", 8),
    "arm4x4-eigen": lambda: arm("arm4x4-eigen", 4, "eigen"),
    "long-light": lambda: arm("long-light", 2, length=10.0, mass=0.01, EI=0.01),
    "short-stiff": lambda: arm("short-stiff", 3, length=0.05, mass=10.0, EI=1e4),
}


def build(robot, root: Path):
    """(robot, generated folder, shared library, loaded CModel)."""
    d = root / robot.cname
    folder.write(codegen.render(robot), d)
    lib = build_shared(d, robot, root / f"lib{robot.cname}.so", extra=CFLAGS)
    return robot, d, lib, CModel(lib, robot)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """name -> build(ROBOTS[name]), once per module."""
    root = tmp_path_factory.mktemp("large")
    return lru_cache(maxsize=None)(lambda name: build(ROBOTS[name](), root))


def run_selftest(d: Path, lib: Path, robot, tmp: Path) -> subprocess.CompletedProcess:
    """The generated <m>_selftest.c linked against the already compiled model."""
    exe = tmp / f"{robot.cname}_selftest"
    subprocess.run([compiler(), *STRICT, *CFLAGS, "-I", str(d), "-o", str(exe),
                    str(d / f"{robot.cname}_selftest.c"), str(lib),
                    f"-Wl,-rpath,{lib.parent}", "-lm"], check=True)
    return subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)


def failing(results):
    return [f"{r.name}: {r.worst:.3g} > {r.tol:.3g}" for r in results if not r.ok]


@pytest.mark.parametrize("name", list(ROBOTS))
def test_checks_pass_on_correct_large_models(built, name):
    robot, d, lib, cm = built(name)
    results = harness.run_checks(cm, robot, n_samples=4, energy_seconds=1.0,
                                 energy_steps=1500)
    assert not failing(results)
    for r in results:        # "ok" means worst <= the tolerance reported with it
        assert r.worst <= r.tol


@pytest.mark.parametrize("name", list(ROBOTS))
def test_generated_selftest_passes_on_correct_large_models(built, tmp_path, name):
    robot, d, lib, _ = built(name)
    r = run_selftest(d, lib, robot, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert re.search(r"^\d+ passed, 0 failed$", r.stdout, re.M), r.stdout
    for err, tol in re.findall(r"error ([\d.e+-]+|inf|nan), tolerance ([\d.e+-]+)", r.stdout):
        assert float(err) <= float(tol)


def corner(L, m, EI):
    """Two bodies whose every part sits at the same end of the plausible ranges."""
    part = {"length": L, "mass": m, "inertia": m * L * L, "com": L / 2}
    body = {"hub": part, "arm": {"length": L, "mass": m, "EI": EI, "modes": 2},
            "tip": part, "armature": m * L * L}
    return spec.parse({"name": "corner", "body": [body, body], "payload": part,
                       "end_effector": {"output": "pose"}}, "corner.toml")


LO, HI = 0, 1
CORNERS = [(LO, LO, HI), (LO, LO, LO), (HI, HI, LO), (HI, HI, HI)]   # arm length, mass, EI


@pytest.mark.parametrize("corner_at", CORNERS, ids=lambda c: "LM-EI:" + "".join(
    "lh"[i] for i in c))
def test_checks_pass_at_the_corners_of_the_plausible_ranges(tmp_path, corner_at):
    """The smallest, lightest, stiffest arm spec.py accepts has locked frequencies of
    1e14 to 6e15 rad/s and tip slopes of 3e7 and 2e8 rad per unit of its mode
    coordinates; the harness and the generated self-test still pass on it, on states of
    realistic (energy-bounded) size, as on the other corners."""
    P = spec.PLAUSIBLE
    L, m, EI = (P[k][i] for k, i in zip(("arm.length", "mass", "EI"), corner_at))
    robot, d, lib, cm = build(corner(L, m, EI), tmp_path)
    results = harness.run_checks(cm, robot, n_samples=4, energy_seconds=1.0,
                                 energy_steps=1500)
    assert not failing(results)
    r = run_selftest(d, lib, robot, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr


def test_run_end_to_end_on_a_long_light_arm():
    robot = ROBOTS["long-light"]()
    results = harness.run(robot, n_samples=3, energy_seconds=1.0, cflags=CFLAGS,
                          energy_steps=1500)
    assert not failing(results)


def test_a_small_coriolis_error_stands_out_on_the_largest_model(built):
    """One Coriolis entry off by 1e-7 of the Coriolis scale: both skew checks see it on
    the 36-coordinate model (the fixed tolerances before failed the correct model itself,
    by 1e-5 in the harness and 1e-3 in the self-test)."""
    robot, _, _, cm = built("arm4x8")
    n = robot.n_q

    class Perturbed:
        def __getattr__(self, k):
            return getattr(cm, k)

        def call(self, slot, *ins):
            out = cm.call(slot, *ins)
            if slot == "coriolis":
                out = np.array(out, float).reshape(n, n)
                out[1, 5] += 1e-7 * np.abs(out).max()
            return out

    pts = list(harness.samples(robot, 2))
    exact, fd = harness.check_skew(Perturbed(), robot, pts)
    assert not exact.ok and not fd.ok
    assert exact.mismatches[0].function == "coriolis"
    assert all(r.ok for r in harness.check_skew(cm, robot, pts))


def _flip_largest_coriolis_entry(d: Path, robot) -> int:
    """Negate, in <m>_casadi.c, the output entry of the Coriolis function that is largest
    at a sample (CasADi's evaluation picks it); returns its column-major index."""
    src = d / f"{robot.cname}_casadi.c"
    text = src.read_text()
    start = text.index(f"/* {robot.cname}_coriolis:")
    end = text.index("\n}\n", start)
    body = text[start:end]
    assigned = {int(k): v for k, v in re.findall(r"res\[0\]\[(\d+)\]=(a\w+);", body)}
    fn = next(g.fn for g in functions(robot) if g.slot == "coriolis")
    q, qd = next(harness.samples(robot, 1, seed=7))
    C = np.abs(np.array(fn(q, qd))).ravel(order="F")
    k = max(assigned, key=lambda i: C[i])
    old = f"res[0][{k}]={assigned[k]};"
    assert body.count(old) == 1
    src.write_text(text[:start] + body.replace(old, f"res[0][{k}]=(-{assigned[k]});")
                   + text[end:])
    return k


def test_a_sign_flip_in_one_coriolis_entry_fails_check_and_selftest(tmp_path):
    robot = ROBOTS["arm4x4"]()
    d = tmp_path / robot.cname
    folder.write(codegen.render(robot), d)
    k = _flip_largest_coriolis_entry(d, robot)
    lib = build_shared(d, robot, tmp_path / "libbad.so", extra=CFLAGS)
    cm = CModel(lib, robot)
    pts = list(harness.samples(robot, 3))
    bad = {r.name for r in harness.check_skew(cm, robot, pts) if not r.ok}
    assert len(bad) == 2, f"entry {k}: {bad}"
    assert not harness.check_casadi(cm, robot, pts).ok
    r = run_selftest(d, lib, robot, tmp_path)
    assert r.returncode == 1
    assert re.search(r"^Mdot - 2C skew-symmetric.*FAIL", r.stdout, re.M), r.stdout
