"""`modelgen fmu`: the plant, the feedforward or the closed loop as an FMI 2.0/3.0 FMU (the
options and their checks are modelgen/fmi/cli.py's)."""
from __future__ import annotations

from modelgen.commands.common import ff_args, ff_given, robot, robot_args
from modelgen.description.inputs import InputError, angle, finite, int_in, nonneg, positive

HELP = "export the plant, the feedforward or the closed loop as an FMI 2.0/3.0 FMU"
DESCRIPTION = ("Write a Functional Mock-up Unit (sources, a binary for this platform, the "
               "model description); docs/fmi.md lists its variables.")


def add_arguments(p) -> None:
    from modelgen.fmi import cli as fmi_cli
    robot_args(p)
    fmi_cli.add_arguments(p, finite, nonneg, positive, angle, int_in)
    ff_args(p, fmi_cli.ff_param_names())


def run(args) -> int:
    from modelgen.fmi import cli as fmi_cli
    from modelgen.studies import simulate
    return fmi_cli.run(args, robot(args), ff_given(args), InputError, simulate)
