"""`modelgen` command line: builds the parser from the commands (modelgen/commands, one
module per command) and maps their outcome to the exit status.

Exit status: 0 ok, 1 a check, build or simulation failed, 2 bad input (named: file, key,
option, value; reported before any expensive work, nothing written), 130 interrupted.
Feedforward methods and their parameters come from the registry
(modelgen/native/feedforward.py): no command lists them itself.
"""
from __future__ import annotations

import argparse
import re
import sys

from modelgen import __version__
from modelgen.commands.common import EXIT_FAIL, EXIT_INPUT, EXIT_INTERRUPT
from modelgen.description import spec
from modelgen.description.inputs import InputError

__all__ = ["main", "parser", "EXIT_FAIL", "EXIT_INPUT", "EXIT_INTERRUPT", "InputError"]

# argparse takes "-1e-3" for an option (its own pattern knows only -1 and -.5): every
# parser of this CLI has no option that looks like a number, so all of these are values
_NEGATIVE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf$|^-nan$", re.I)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._negative_number_matcher = _NEGATIVE


def _command(argv) -> str | None:
    """The command word of argv (its first item that is not an option), or None."""
    args = sys.argv[1:] if argv is None else list(argv)
    return next((a for a in args if not a.startswith("-")), None)


def parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser; with `only` a known command, that command's arguments alone (the
    others are listed but get no arguments: building a command's arguments imports what
    its choices come from, e.g. the feedforward registry and its C ABI, which a warm
    `simulate` need not pay for every other command)."""
    from modelgen.commands import COMMANDS
    if only not in COMMANDS:
        only = None
    p = _Parser(prog="modelgen", description=(
        "Symbolic models of robot arms with flexible links (planar, TOML descriptions) and "
        "of rigid serial arms (URDF): CasADi derivation, C code, validation, and the causal "
        "inverses run in C. ROBOT is a bundled name (see `modelgen list`), a TOML "
        "description or a URDF file."),
        epilog="Exit status: 0 ok, 1 a check, build or simulation failed, 2 bad input, "
               "130 interrupted.")
    p.add_argument("--version", action="version", version=f"modelgen {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND",
                           parser_class=_Parser)
    for name, command in COMMANDS.items():
        kw = {"description": command.DESCRIPTION} if command.DESCRIPTION else {}
        sp = sub.add_parser(name, help=command.HELP, **kw)
        if only is None or name == only:
            command.add_arguments(sp)
            sp.set_defaults(fn=command.run)
    return p


def _numerical(e: BaseException) -> bool:
    """A numerical failure (numpy's LinAlgError, which is a ValueError), never bad input;
    the commands turn the ones that do mean bad input into InputError themselves."""
    np = sys.modules.get("numpy")
    return np is not None and isinstance(e, np.linalg.LinAlgError)


def main(argv=None) -> int:
    try:
        args = parser(_command(argv)).parse_args(argv)
        from modelgen.emit.folder import OutputError
        try:
            return args.fn(args)
        except ValueError as e:
            if _numerical(e):           # LinAlgError is a ValueError: not bad input
                print(f"modelgen: numerical failure: {e}", file=sys.stderr)
                return EXIT_FAIL
            print(f"modelgen: error: {e}", file=sys.stderr)
            return EXIT_INPUT
        except (spec.SpecError, OutputError, InputError) as e:
            print(f"modelgen: error: {e}", file=sys.stderr)
            return EXIT_INPUT
        except RuntimeError as e:   # the C compiler refused (a broken toolchain or folder)
            from modelgen.native.build import BuildError
            if not isinstance(e, BuildError):
                raise
            print(f"modelgen: {e}", file=sys.stderr)
            return EXIT_FAIL
        except BrokenPipeError:  # `modelgen ... | head`
            sys.stderr.close()
            return 0
        except OSError as e:        # a path the system refuses (too long, read-only, ...)
            where = f"{e.filename}: " if e.filename else ""
            print(f"modelgen: error: {where}{e.strerror or e}", file=sys.stderr)
            return EXIT_INPUT
    except KeyboardInterrupt:
        print("modelgen: interrupted", file=sys.stderr)
        return EXIT_INTERRUPT


if __name__ == "__main__":
    sys.exit(main())
