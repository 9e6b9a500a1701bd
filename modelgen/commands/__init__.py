"""The commands of `modelgen`, one module each.

Every module has HELP (one line for `modelgen --help`), DESCRIPTION (the command's own
--help text, or None), add_arguments(parser) and run(args) -> exit status. run raises
InputError / SpecError / ValueError for bad input (the CLI prints it, exit 2) and returns
1 for a failed check, build or simulation. Adding a command: a new module here and its
row in COMMANDS (the order is the order of `modelgen --help`)."""
from __future__ import annotations

from modelgen.commands import (check, derive, equilibrium, export, fmu, generate,
                               identify, list_robots, modes, simulate, stability, stream,
                               sweep, tune)

COMMANDS = {
    "generate": generate,
    "check": check,
    "modes": modes,
    "equilibrium": equilibrium,
    "derive": derive,
    "simulate": simulate,
    "stability": stability,
    "stream": stream,
    "sweep": sweep,
    "tune": tune,
    "identify": identify,
    "export": export,
    "fmu": fmu,
    "list": list_robots,
}
