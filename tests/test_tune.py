"""`modelgen tune` (modelgen/studies/tune.py): the chosen parameters are feasible, never
worse than the thesis defaults, reproduce their reported error in an independent run,
are deterministic for a seed; infeasible trials are recognised; bad options exit 2."""
import json
import math

import numpy as np
import pytest

pytest.importorskip("optuna")

from modelgen.cli import main  # noqa: E402
from modelgen.description import spec as dspec  # noqa: E402
from modelgen.studies import simulate, tune  # noqa: E402


def _run(capsys, *extra):
    rc = main(["tune", "thesis-3dof", "--manoeuvre", "line", "--workers", "0", "--json",
               *extra])
    out = capsys.readouterr().out
    assert rc == 0
    return json.loads(out)


@pytest.fixture(scope="module")
def tuned():
    r = dspec.load("thesis-3dof")
    pb = tune.problem("thesis-3dof", "thesis-3dof", r, "line", "modified-tip",
                      bounds=["mu=0.7:1.0"])
    return r, tune.tune(pb, trials=12, batch=3, seed=5, workers=0)


def test_tuned_values_are_feasible_better_than_the_defaults_and_reproduce(tuned):
    from scipy.integrate import trapezoid
    r, o = tuned
    best, default = o.best, o.default
    assert default["trial"] == 0 and default["values"] == {"mu": 0.75, "lambda": 30.0, "damping": 0.03}
    # the defaults are the first trial, so the best can only improve on them
    assert best["cl_L2_tip"] <= default["cl_L2_tip"]
    assert best["status"] == "ok"
    for n, (lo, hi, _) in o.problem.bounds.items():
        assert lo <= best["values"][n] <= hi
    statuses = [t["status"] for t in o.trials]
    assert set(statuses) <= {"ok", "unstable"}
    # an independent run with the chosen values: stable zero dynamics along the path, and
    # the objective recomputed from the time series (scipy's trapezoid)
    s = simulate.Settings(ff="modified-tip", params=dict(best["values"]))
    res = simulate.run(r, "line", s)          # runs check_zero_dynamics first: no raise
    e = res.out["p_tip"][:, :2] - res.traj.p[:, :2]
    J = math.sqrt(trapezoid((e * e).sum(axis=1), res.traj.t))
    assert best["cl_L2_tip"] == pytest.approx(J, rel=1e-12)
    # the thesis defaults' objective, the same way
    res0 = simulate.run(r, "line", simulate.Settings(ff="modified-tip"))
    e0 = res0.out["p_tip"][:, :2] - res0.traj.p[:, :2]
    assert default["cl_L2_tip"] == pytest.approx(
        math.sqrt(trapezoid((e0 * e0).sum(axis=1), res0.traj.t)), rel=1e-12)
    text = tune.report(o)
    assert "thesis default" in text and "objective" in text


def test_infeasible_trials_are_marked_and_the_choice_is_feasible():
    r = dspec.load("thesis-3dof")
    # mu in [0.999, 1]: above mu_max at the start of the line for most of the range
    pb = tune.problem("thesis-3dof", "thesis-3dof", r, "line", "modified-tip",
                      params=["mu"], bounds=["mu=0.999:1.0"])
    o = tune.tune(pb, trials=6, batch=2, seed=1, workers=0)
    st = [t["status"] for t in o.trials]
    assert "unstable" in st
    assert o.best["status"] == "ok" and o.best["values"]["mu"] < 0.9997
    # the defaults (mu = 0.75) lie outside the range: evaluated apart, for the report
    assert o.default["values"] == {"mu": 0.75} and o.default["status"] == "ok"
    assert o.default["trial"] == -1 and all(t["trial"] >= 0 for t in o.trials)


def test_same_seed_same_result(capsys):
    a = _run(capsys, "--trials", "6", "--batch", "3", "--seed", "9", "--params", "mu", "damping")
    b = _run(capsys, "--trials", "6", "--batch", "3", "--seed", "9", "--params", "mu", "damping")
    assert a["trials"] == b["trials"] and a["best"] == b["best"]
    assert a["objective"].startswith("closed-loop L2 tip error")
    c = _run(capsys, "--trials", "6", "--batch", "3", "--seed", "10", "--params", "mu", "damping")
    assert [t["values"] for t in c["trials"][1:]] != [t["values"] for t in a["trials"][1:]]


@pytest.mark.parametrize("args, why", [
    (["--ff", "rigid"], "no parameters"),
    (["--ff", "inner-outer", "--params", "mu"], "does not apply"),
    (["--params", "mu", "--bounds", "mu=0.5:1.5"], "--mu"),
    (["--params", "mu", "--bounds", "lambda=1:2"], "not tuned"),
    (["--params", "zeta", "damping"], "tune one"),
    (["--bounds", "mu=0.9"], "NAME=LO:HI"),
    # former spellings (docs/architecture.md): refused with the new name
    (["--params", "mu", "lambda_"], "renamed lambda"),
    (["--params", "d"], "renamed damping"),
    (["--params", "mu", "--bounds", "d=0.01:0.1"], "renamed damping"),
])
def test_bad_options_exit_2(capsys, args, why):
    rc = main(["tune", "thesis-3dof", "--manoeuvre", "line", "--workers", "0", *args])
    assert rc == 2
    assert why in capsys.readouterr().err


# ------------------------------------------------------------------ hostile inputs (review 2026-12-15)

@pytest.mark.parametrize("args, why", [
    (["--ff", "optimal"], "no search ranges"),
    (["--ff", "optimal", "--params", "rate_weight"], "--params rate_weight: tune has no "
                                                     "search range"),
    (["--ff", "optimal", "--params", "preview"], "--params preview: tune has no search"),
    (["--params", "mu", "--bounds", "mu=0.3:0.5", "mu=0.6:0.9"], "a second range for mu"),
    (["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "--workers 2: sizes the "
                                                             "embedded cluster"),
])
def test_hostile_options_exit_2_without_a_traceback(capsys, args, why):
    rc = main(["tune", "thesis-3dof", "--manoeuvre", "line", *args])
    err = capsys.readouterr().err
    assert rc == 2 and why in err and "Traceback" not in err, err


def test_defaults_outside_the_bounds_are_run_as_a_valid_reference(capsys):
    """--bounds excluding the default: the defaults' own run (trial -1) is a valid run,
    not refused for its seed."""
    d = _run(capsys, "--params", "mu", "--bounds", "mu=0.1:0.2", "--trials", "1")
    assert d["default"]["trial"] == -1 and d["default"]["values"] == {"mu": 0.75}
    assert "seed" not in (d["default"]["message"] or "")
    assert d["default"]["status"] == "ok"


def test_an_angle_output_reports_rad_units(capsys):
    r = dspec.load("single-link")
    assert tune.unit(r) == "rad" and tune.unit(dspec.load("thesis-3dof")) == "m"
    rc = main(["tune", "single-link", "--manoeuvre", "single-link-slew", "--workers", "0",
               "--params", "lambda", "--trials", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "rad s^1/2" in out and "m s^1/2" not in out and "(x, y)" not in out
    assert "closed-loop L_inf tip [rad]" in out
