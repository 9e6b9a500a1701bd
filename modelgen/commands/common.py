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


def robot(args, urdf_ok: bool = True):
    """The description named by args.robot, read by the format that claims it
    (modelgen.description.formats): a planar flexible Robot or a spatial RigidArm."""
    from dataclasses import replace

    from modelgen.description import formats
    from modelgen.description.names import c_prefix
    name = getattr(args, "name", None)
    if name is not None:
        try:
            c_prefix(name)
        except ValueError as e:
            raise InputError(f"--name: {e}") from None
    if not str(args.robot).strip():
        raise InputError("ROBOT: an empty name; give a bundled robot (modelgen list), a TOML "
                         "description or a URDF file")
    fmt = formats.find(args.robot)
    if fmt.model == "spatial":
        if not urdf_ok:
            raise spec.SpecError(args.robot, args.cmd, "applies to planar flexible robots "
                                 f"(TOML descriptions), not to rigid {fmt.name.upper()} arms")
        for flag, val in (("--modes", getattr(args, "modes", None)),
                          ("--rigid", getattr(args, "rigid", False) or None)):
            if val is not None:
                raise spec.SpecError(args.robot, flag, "does not apply to a rigid "
                                     f"{fmt.name.upper()} arm (it has no elastic coordinates)")
        kw = {"end": getattr(args, "end", None),
              "lock": tuple(getattr(args, "lock", None) or ())}
        if getattr(args, "balance_inertia", False):
            kw["balance_inertia"] = True
        if name is not None:
            kw["name"] = name
        return fmt.load(args.robot, **{k: v for k, v in kw.items() if k in fmt.options})
    if getattr(args, "end", None) or getattr(args, "lock", None):
        raise spec.SpecError(args.robot, "--end/--lock", "apply to URDF arms only")
    if getattr(args, "balance_inertia", False):
        raise spec.SpecError(args.robot, "--balance-inertia", "applies to URDF arms only")
    r = fmt.load(args.robot)
    if name is not None:
        r = replace(r, name=name)
    if getattr(args, "modes", None) is not None:
        if getattr(args, "rigid", False) or r.rigid:
            raise InputError(f"--modes: {'--rigid asks for' if args.rigid else r.name + ' is'} "
                             "the equivalent rigid robot, which has no elastic coordinates")
        if all(b.arm is None for b in r.bodies):
            raise InputError(f"--modes: {r.name} has no flexible arm to give modes to")
        r = r.with_modes(args.modes)
    if getattr(args, "rigid", False):
        r = r.as_rigid()
    return r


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
