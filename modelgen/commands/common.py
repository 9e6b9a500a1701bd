"""What several commands share: the ROBOT argument and its options, the feedforward
parameter options (from the registry), study outputs, progress lines.

Value types and InputError live in the lowest layer (modelgen/description/inputs.py);
this module holds what needs the layers above (descriptions, the feedforward registry,
atomic outputs)."""
from __future__ import annotations

import sys
import time

from modelgen.description import spec
from modelgen.description.inputs import InputError, int_in

EXIT_FAIL, EXIT_INPUT, EXIT_INTERRUPT = 1, 2, 130


# ------------------------------------------------------------------ printed numbers

def num(v, spec: str) -> str:
    """v formatted with the format spec (e.g. " .6f"), without a minus sign on a value
    that prints as zero (-0.0, or -4e-9 at six decimals): "-0.000000" reads as a sign
    the quantity does not have."""
    s = format(float(v), spec)
    return format(0.0, spec) if float(s) == 0.0 else s


def plus_zero(x):
    """A JSON-bound value (nested lists/dicts of floats) with -0.0 made +0.0."""
    if isinstance(x, float):
        return x + 0.0
    if isinstance(x, dict):
        return {k: plus_zero(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plus_zero(v) for v in x]
    return x


# ------------------------------------------------------------------ the ROBOT argument

def robot_args(sp, modes: bool = True) -> None:
    sp.add_argument("robot", metavar="ROBOT",
                    help="a bundled robot (modelgen list), a TOML description or a "
                         "URDF file")
    if modes:
        sp.add_argument("--modes", type=int_in(1, spec.MAX_MODES), metavar="K",
                        help="assumed modes per flexible arm (overrides the "
                             f"description; 1 to {spec.MAX_MODES})")
    sp.add_argument("--rigid", action="store_true",
                    help="the equivalent rigid robot (every elastic coordinate = 0)")
    sp.add_argument("--name", help="the model's name (its C prefix is derived from it; "
                                   "default: the description's)")
    sp.add_argument("--end", metavar="LINK",
                    help="URDF: the end frame (default: the child link of the last revolute "
                         "or continuous joint on the chain from the root; a bundled arm's "
                         "tool frame)")
    sp.add_argument("--lock", metavar="JOINT", nargs="+", action="extend",
                    help="URDF: joints locked at 0")
    sp.add_argument("--balance-inertia", action="store_true",
                    help="URDF: replace principal moments of inertia that break the "
                         "triangle inequality by the nearest ones that satisfy it (each "
                         "change reported with its relative size; default: refuse them)")


def is_arm(r) -> bool:
    from modelgen.description.urdf import RigidArm
    return isinstance(r, RigidArm)


def robot(args, urdf_ok: bool = True, flexible_ok: bool = False):
    """The description named by args.robot and its options, read by modelgen.api.load
    (the format that claims it, modelgen.description.formats): a planar flexible Robot
    or a spatial RigidArm. urdf_ok=False: the command is for planar robots only."""
    from modelgen import api
    from modelgen.description import formats
    if not urdf_ok and str(args.robot).strip():
        fmt = formats.find(args.robot)
        if fmt.model == "spatial":
            raise spec.SpecError(args.robot, args.cmd, "applies to planar flexible robots "
                                 f"(TOML descriptions), not to rigid {fmt.name.upper()} arms")
    return api.load(args.robot, modes=getattr(args, "modes", None),
                    rigid=getattr(args, "rigid", False), name=getattr(args, "name", None),
                    end=getattr(args, "end", None), lock=getattr(args, "lock", None),
                    balance_inertia=getattr(args, "balance_inertia", False),
                    flexible=flexible_ok)


def is_flexible(r) -> bool:
    """A three-dimensional arm with flexible links (modelgen.description.flexurdf)."""
    from modelgen.description.flexurdf import FlexArm
    return isinstance(r, FlexArm)


# ------------------------------------------------------------------ feedforward parameters

def ff_args(sp, names=None) -> list:
    """One option per registry parameter (modelgen/native/feedforward.py PARAMS), or per
    parameter in `names`; returns the argparse actions."""
    from modelgen.description.inputs import finite
    from modelgen.native.feedforward import PARAMS
    actions = []
    for name, q in PARAMS.items():
        if names is not None and name not in names:
            continue
        unit = f" [{q.unit}]" if q.unit else ""
        actions.append(sp.add_argument(q.option, dest=name, type=finite, default=None,
                        metavar=name.rstrip("_").upper(),
                        help=f"{q.help}{unit}; in {q.range_text()}, default {q.default:g}"))
    return actions


def ff_given(args) -> dict:
    """The registry's parameters as given on the command line (None: not given)."""
    from modelgen.native.feedforward import PARAMS
    return {name: getattr(args, name, None) for name in PARAMS}


def ff_option(name: str) -> str:
    from modelgen.native.feedforward import PARAMS
    return PARAMS[name].option


# ------------------------------------------------------------------ outputs

def check_out(path, kind: str = "folder", option: str = "--out"):
    """A study's output (folder or file), checked before any work: as check_dest, and its
    parent folder must exist (like export and fmu; only `generate` creates a chain)."""
    from modelgen.emit.folder import check_dest
    p = check_dest(path, option, kind)
    if not p.parent.is_dir():
        raise InputError(f"{option} {path}: the folder {p.parent} does not exist "
                         "(create it first)")
    return p


def progress(what: str):
    """A progress callback (done, total) writing one updating line to stderr when it is
    a terminal; silent otherwise (pipes and CI logs stay clean)."""
    if not sys.stderr.isatty():
        return None
    t0 = time.perf_counter()

    def report(done: int, total: int):
        el = time.perf_counter() - t0
        rate = done / el if el > 0 else 0.0
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r  {what}: {done}/{total} ({rate:.1f}/s){end}")
        sys.stderr.flush()
    return report
