"""The command line by command (modelgen/commands): one module per command, options
declared once with the robots they apply to, help that lists only accepted options."""
import pytest

from modelgen import cli
from modelgen.commands import COMMANDS, simulate


def _sub(name):
    p = cli.parser()
    return next(a for a in p._actions if a.dest == "cmd").choices[name]


def test_every_command_is_one_module_with_arguments_and_run():
    p = cli.parser()
    names = list(next(a for a in p._actions if a.dest == "cmd").choices)
    assert names == list(COMMANDS)
    for name, mod in COMMANDS.items():
        assert callable(mod.add_arguments) and callable(mod.run) and mod.HELP, name
        assert _sub(name).get_default("fn") is mod.run


def test_stability_help_lists_only_the_parameters_it_reads():
    """stability analyses the modified-tip zero dynamics: an option the command would
    always refuse (--sigma-min, --delta, the optimal feedforward's) is not offered."""
    from modelgen.native.feedforward import METHODS, PARAMS
    text = _sub("stability").format_help()
    for name, q in PARAMS.items():
        assert (q.option in text) == (name in METHODS["modified-tip"].params), q.option


def _value(action):
    if action.choices:
        return [str(next(c for c in action.choices if c != action.default))]
    if action.dest == "plant":
        return ["thesis-3dof"]
    if action.dest == "manoeuvre":
        return ["line"]
    if action.dest in ("theta_star", "theta0", "kp", "kd"):
        return ["0.1"] * 3
    return ["2"] if action.dest != "mu" else ["0.5"]


@pytest.mark.parametrize("kind,robot,base", [
    (simulate.ARM, "thesis-3dof", ["--manoeuvre", "line"]),
    (simulate.PLANAR, "dd-arm", ["--loop", "ct"])])
def test_simulate_refuses_every_option_of_the_other_kind_of_robot(kind, robot, base, capsys):
    """Each simulate option is declared once for planar robots, URDF arms or both; every
    option of the other kind is refused by name (exit 2) before anything runs."""
    sp = _sub("simulate")
    scopes = sp.get_default("option_scopes")
    wrong = [a for a in sp._actions if a.dest in scopes and scopes[a.dest][1] == kind
             and a.dest != "loop"]
    assert len(wrong) >= (2 if kind == simulate.ARM else 10)
    for a in wrong:
        opt = a.option_strings[0]
        assert cli.main(["simulate", robot, *base, opt, *_value(a)]) == 2, opt
        err = capsys.readouterr().err
        assert f"{opt}" in err and ("rigid URDF arms" in err or "planar flexible" in err), err


def test_urdf_arms_take_manoeuvre_and_trajectory_is_refused_with_the_new_name(capsys):
    """One spelling for the desired motion of every robot (docs/architecture.md):
    --manoeuvre names a URDF arm's joint trajectory; the former --trajectory is refused
    with the new name, before anything runs."""
    import json
    assert cli.main(["simulate", "dd-arm", "--loop", "ct", "--trajectory", "khosla-t1"]) == 2
    assert "renamed --manoeuvre" in capsys.readouterr().err
    assert cli.main(["simulate", "dd-arm", "--loop", "ct", "--manoeuvre", "line"]) == 2
    assert "khosla-t1" in capsys.readouterr().err
    assert cli.main(["simulate", "dd-arm", "--loop", "ct", "--manoeuvre", "khosla-t1",
                     "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["manoeuvre"] == "khosla-t1" and "trajectory" not in out and "kp" in out


@pytest.mark.parametrize("value", ["1e308", "1e-300", "0"])
def test_mass_scale_has_the_bounds_of_the_run_input_table(value, capsys):
    """--mass-scale is refused outside RUN_INPUTS' range (exit 2, option and value named)
    instead of failing numerically (1e308: singular matrix, 1e-300: divergence)."""
    from modelgen.description.inputs import RUN_INPUTS
    assert not RUN_INPUTS["mass_scale"].contains(float(value))
    assert cli.main(["simulate", "dd-arm", "--loop", "ct", "--mass-scale", value]) == 2
    err = capsys.readouterr().err
    assert "--mass-scale" in err and RUN_INPUTS["mass_scale"].range_text() in err


def test_a_numerical_failure_is_exit_1_not_bad_input(monkeypatch, capsys):
    """numpy's LinAlgError is a ValueError; the CLI reports it as a numerical failure
    (exit 1), never as bad input (exit 2)."""
    import numpy as np

    def boom(args):
        raise np.linalg.LinAlgError("Singular matrix")
    monkeypatch.setattr(COMMANDS["list"], "run", boom)
    assert cli.main(["list"]) == 1
    assert "numerical failure" in capsys.readouterr().err


def test_format_prints_no_negative_zero(capsys):
    """`equilibrium` at an arm pointing straight up (theta_2 = 1e-7): the joint torques
    and the tip x are -1e-7 or so, printed at six decimals as 0.000000, not -0.000000;
    the shared formatter keeps real signs, and JSON has no -0.0."""
    from modelgen.commands.common import num, plus_zero
    assert num(-0.0, " .6f") == num(-4e-9, " .6f") == " 0.000000"
    assert num(-6e-7, " .6f") == "-0.000001" and num(-0.0, " .6e") == " 0.000000e+00"
    assert str(plus_zero({"a": [-0.0, (1.0, -0.0)], "b": -2.0})) == \
        "{'a': [0.0, [1.0, 0.0]], 'b': -2.0}"
    th = ["1.5707963267948966", "0.0000001"]
    assert cli.main(["equilibrium", "vertical-2link", "--config", *th]) == 0
    out = capsys.readouterr().out
    tau = next(ln for ln in out.splitlines() if ln.strip().startswith("tau"))
    assert tau.split()[1:3] == ["0.000000", "0.000000"], out
    assert "-0.000000" not in out, out
    assert cli.main(["equilibrium", "vertical-2link", "--config", *th, "--json"]) == 0
    assert "-0.0," not in capsys.readouterr().out
