"""`modelgen generate`: write C code, descriptor and build files."""
from __future__ import annotations

import time

from modelgen.commands.common import is_arm, is_flexible, robot, robot_args

HELP = "write C code, descriptor and build files"
DESCRIPTION = ("Derive the model and write a self-contained folder of C (sources, header, "
               "Makefile, CMakeLists.txt, self-test).")


def add_arguments(p) -> None:
    robot_args(p)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="the folder to write (replaced atomically; build products of a "
                        "previous `make` are dropped)")
    p.add_argument("--force", action="store_true",
                   help="replace DIR even if it holds files modelgen did not write "
                        "(they are deleted)")
    p.add_argument("--real", choices=("double", "float"), default="double",
                   help="the real type of the generated C and its runtimes (default double; "
                        "float builds with -DMG_REAL_FLOAT, see docs/embedded.md)")


def run(args) -> int:
    from modelgen.emit import folder
    from modelgen.emit import planar as emit_planar
    from modelgen.emit import spatial as emit_spatial
    from modelgen.planar.functions import functions as planar_functions
    from modelgen.spatial.model import functions as spatial_functions
    out = folder.check_dest(args.out)
    r = robot(args, flexible_ok=True)
    if is_flexible(r):
        return _flexible(r, args, out)
    arm = is_arm(r)
    t0 = time.perf_counter()
    files = (emit_spatial.render(r, real=args.real) if arm
             else emit_planar.render(r, real=args.real))
    t1 = time.perf_counter()
    folder.write(files, out, force=args.force)
    print(f"{r.name}: wrote {len(files)} files to {args.out} "
          f"(derivation and codegen {t1 - t0:.2f} s)")
    if arm:
        print(f"  q: {r.n} revolute joints; end frame {r.end}")
        for note in r.notes:
            print(f"  note: {note}")
    else:
        print(f"  q: {r.n_joints} joints + {r.n_elastic} elastic coordinates; output {r.output}")
    print(f"  {'function':<28} instructions after CSE (emitted as)")
    for g in (spatial_functions(r) if arm else planar_functions(r)):
        calls = getattr(g, "calls", ())
        parts = (f"  ({len(calls)} C functions of at most "
                 f"{max(c.fn.n_instructions() for c in calls)})" if calls else "")
        print(f"  {g.cname:<28} {g.fn.n_instructions():>8}{parts}")
    return 0


def _flexible(r, args, out) -> int:
    """A three-dimensional arm with flexible links: an `mg_model` folder
    (modelgen.emit.spatial.render_flexible, docs/flexible_urdf.md)."""
    from modelgen.emit import folder
    from modelgen.emit import spatial as emit_spatial
    if args.real != "double":
        from modelgen.description.spec import SpecError
        raise SpecError(r.source, "--real", "float builds of arms with flexible links are not "
                        "available yet (docs/flexible_urdf.md); use --real double")
    t0 = time.perf_counter()
    files = emit_spatial.render_flexible(r)
    t1 = time.perf_counter()
    folder.write(files, out, force=args.force)
    print(f"{r.name}: wrote {len(files)} files to {args.out} "
          f"(derivation and codegen {t1 - t0:.2f} s)")
    print(f"  q: {r.n_joints} revolute joints + {r.n_elastic} elastic coordinates "
          f"({', '.join(b.link for b in r.beams)}); output: position of {r.rigid.end}")
    for note in r.notes:
        print(f"  note: {note}")
    print(f"  {'function':<28} instructions after CSE (emitted as)")
    fns = emit_spatial.flexible_functions(r)
    for g in fns:
        calls = getattr(g, "calls", ())
        parts = (f"  ({len(calls)} C functions of at most "
                 f"{max(c.fn.n_instructions() for c in calls)})" if calls else "")
        print(f"  {g.cname:<28} {g.fn.n_instructions():>8}{parts}")
    if not any(g.slot == "fd_derivs" for g in fns):
        print("  fd_derivs: not generated (over the size budget of "
              "modelgen/spatial/flexfunctions.py; eval NULL in the descriptor)")
    return 0
