"""Instruction counts of every runtime step and of the model bundle, for the bundled
planar robots, by valgrind's callgrind (deterministic: the same binary on the same input
executes the same instructions whatever else the machine does).

Usage: python3 benchmarks/instructions.py [--check] [--update] [--robots NAME ...]

benchmarks/bench_runtime.c is built with -DMG_COUNT_INSTRUCTIONS at -O2 against the
committed generated/<robot> folder (runtime copies + generated model, kept in sync with
modelgen by tests/test_codegen.py) and run under
`valgrind --tool=callgrind --collect-atstart=no`: callgrind counts only between the
driver's client requests, i.e. 500 steps of each runtime kind (feedforward alone; the
plant + PD loop with the feedforward torque held at zero), 100 SDRE solves and 100 bundle
calls. The table gives instructions per call (the total over the calls divided by their
number).

  (no option)  print the table
  --check      compare with the committed table (benchmarks/instructions.md): exit 1 when
               a count grew by more than 10 % (tests/test_instructions.py runs this);
               a change that makes a runtime slower must update the table in the same
               commit, which makes the growth visible in review
  --update     rewrite the committed table with the counts measured now
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

TABLE = HERE / "instructions.md"
DRIVER = HERE / "bench_runtime.c"
TOLERANCE = 0.10          # a count may grow by this fraction before --check fails
# robot -> manoeuvre whose first and last samples give the driver's quintic
ROBOTS = {"thesis-3dof": "line", "single-link": "single-link-slew",
          "clamped-beam": "single-link-slew"}
STEPS = 500                                         # bench_runtime.c's STEPS when counting
CALLS = {"SDRE solve": 100, "model bundle": 100}    # its COUNT_CALLS
RUNTIME_SOURCES = ("mg_linalg.c", "mg_svd.c", "mg_sdre.c", "mg_mtip.c", "mg_rigid.c",
                   "mg_loop.c", "mg_equil.c")


def compiler_id(cc: str) -> str:
    """First line of `cc --version`: the counts belong to one compiler."""
    return subprocess.run([cc, "--version"], capture_output=True, text=True,
                          check=True).stdout.splitlines()[0].strip()


def _driver_args(name: str, manoeuvre: str) -> list[str]:
    from modelgen.description import spec
    from modelgen.planar import kinematics
    from modelgen.studies import manoeuvres
    r = spec.load(name)
    tr = manoeuvres.get(manoeuvre, r)
    th0 = kinematics.ik(r, tr.p[0], branch=-1)
    thf = kinematics.ik(r, tr.p[-1], branch=-1)
    return [repr(float(v)) for v in (*th0, *tr.p[0], *tr.p[-1], *thf)]


def measure(names=None, cc: str | None = None, gen_root: Path | None = None) -> dict[tuple[str, str], int]:
    """{(robot, kind): instructions per call} for the robots `names` (default: all),
    built from gen_root/<robot> (default: the committed generated/)."""
    from modelgen.native.build import STRICT, compiler
    from modelgen.description import spec
    if shutil.which("valgrind") is None:
        raise RuntimeError("valgrind is not installed (apt-get install valgrind)")
    cc = cc or compiler()
    out: dict[tuple[str, str], int] = {}
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        for name in names or ROBOTS:
            m = spec.load(name).cname
            gen = (gen_root or ROOT / "generated") / name
            exe = tmp / f"count-{m}"
            cmd = [cc, *STRICT, "-O2", "-DMG_COUNT_INSTRUCTIONS",
                   f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model", "-I", str(gen),
                   "-o", str(exe), str(DRIVER), *[str(gen / s) for s in RUNTIME_SOURCES],
                   str(gen / f"{m}_casadi.c"), str(gen / f"{m}_model.c"), "-lm"]
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            cg = tmp / f"cg-{m}"
            r = subprocess.run(["valgrind", "--tool=callgrind", "--collect-atstart=no",
                                f"--callgrind-out-file={cg}", str(exe),
                                *_driver_args(name, ROBOTS[name])],
                               capture_output=True, text=True)
            if r.returncode:
                raise RuntimeError(f"{exe.name} under callgrind failed:\n{r.stdout}{r.stderr}")
            for kind, n in parse_dumps(tmp, cg.name).items():
                out[(name, kind)] = n
    return out


def parse_dumps(folder: Path, stem: str) -> dict[str, int]:
    """{kind: instructions per call} from the callgrind dumps folder/stem.N, one per
    client-request dump of bench_runtime.c (its name is the kind)."""
    out = {}
    for f in sorted(folder.glob(f"{stem}.*")):
        text = f.read_text()
        trig = re.search(r"^desc: Trigger: Client Request: (.+)$", text, re.M)
        tot = re.search(r"^(?:totals|summary): (\d+)", text, re.M)
        if not trig or not tot:
            continue
        kind = trig.group(1).strip()
        calls = CALLS.get(kind, STEPS)
        out[kind] = round(int(tot.group(1)) / calls)
    return out


def render(counts: dict, cc_id: str) -> str:
    lines = ["# Instruction budgets of the runtimes",
             "",
             "Written by `python3 benchmarks/instructions.py --update`; checked by",
             "tests/test_instructions.py (`--check`), which fails when a count grows by more",
             f"than {TOLERANCE:.0%}. Instructions per call counted by valgrind's callgrind",
             "(benchmarks/bench_runtime.c at -O2 with -DMG_COUNT_INSTRUCTIONS, the committed",
             "generated/ folders; 500 steps of each kind of the robot's quintic manoeuvre,",
             "100 SDRE solves, 100 bundle calls).",
             "",
             f"compiler: `{cc_id}`",
             "",
             "| robot | step | instructions per call |",
             "|---|---|---|"]
    for (robot, kind), n in counts.items():
        lines.append(f"| {robot} | {kind} | {n} |")
    return "\n".join(lines) + "\n"


def read_table(path: Path = TABLE) -> tuple[dict, str | None]:
    counts, cc_id = {}, None
    for line in path.read_text().splitlines():
        m = re.match(r"^compiler: `(.+)`$", line)
        if m:
            cc_id = m.group(1)
        m = re.match(r"^\| ([^|]+) \| ([^|]+) \| (\d+) \|$", line)
        if m:
            counts[(m.group(1).strip(), m.group(2).strip())] = int(m.group(3))
    return counts, cc_id


def compare(measured: dict, table: dict) -> list[str]:
    """The problems --check reports: growth beyond TOLERANCE, entries missing either way."""
    bad = []
    for key, n in measured.items():
        if key not in table:
            bad.append(f"{key[0]} / {key[1]}: {n} instructions, not in {TABLE.name}")
        elif n > table[key] * (1 + TOLERANCE):
            bad.append(f"{key[0]} / {key[1]}: {n} instructions per call against "
                       f"{table[key]} in {TABLE.name} (+{n / table[key] - 1:.1%}, more than "
                       f"{TOLERANCE:.0%}): make it fast again or update the table "
                       f"(`python3 benchmarks/instructions.py --update`) in the same commit")
    for key in table:
        if key not in measured and key[0] in {k[0] for k in measured}:
            bad.append(f"{key[0]} / {key[1]}: in {TABLE.name} but not measured")
    return bad


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--update", action="store_true")
    ap.add_argument("--robots", nargs="+", choices=list(ROBOTS), default=list(ROBOTS))
    ap.add_argument("--generated", type=Path, default=None,
                    help="folder holding <robot>/ packages to count instead of generated/ "
                    "(e.g. an older checkout's, to compare)")
    a = ap.parse_args()
    from modelgen.native.build import compiler
    cc_id = compiler_id(compiler())
    counts = measure(a.robots, gen_root=a.generated)
    if a.update:
        TABLE.write_text(render(counts, cc_id))
        print(f"wrote {TABLE}")
    print(render(counts, cc_id))
    if a.check:
        table, t_cc = read_table()
        if t_cc != cc_id:
            print(f"note: the table was measured with `{t_cc}`, this is `{cc_id}`")
        bad = compare(counts, table)
        for b in bad:
            print("FAIL", b)
        sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
