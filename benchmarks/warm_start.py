"""Wall time of a warm command-line run (target: a warm `simulate` of a bundled
robot in under 0.5 s) and what its imports cost.

    python3 benchmarks/warm_start.py [--runs 5] [--tree LABEL=DIR ...] [-- ARGS...]

ARGS default to `simulate thesis-3dof --manoeuvre line --json`. For each tree (default:
this checkout) the command runs once to warm the build cache and the byte-code cache
(compiled modules go to a temporary PYTHONPYCACHEPREFIX, so the sources stay clean and a
PYTHONDONTWRITEBYTECODE in the environment does not make every run recompile them), then
--runs times as `python3 -m modelgen ARGS` (trees without modelgen/__main__.py through
`-c`). Prints per tree the median, minimum and maximum wall time and CPU time (user +
system of the child; the CPU time is the less load-dependent figure on a shared
machine), the ratio of the medians to the first tree's, and from one `-X importtime`
run the cumulative import time of the heaviest packages and whether sympy, scipy or
matplotlib were imported at all.
"""
from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT = ["simulate", "thesis-3dof", "--manoeuvre", "line", "--json"]
HEAVY = ("sympy", "scipy", "matplotlib", "casadi", "numpy", "jinja2", "pandas", "modelgen")


def _cmd(tree: Path, args, extra=()) -> list[str]:
    if (tree / "modelgen" / "__main__.py").is_file():
        return [sys.executable, *extra, "-m", "modelgen", *args]
    return [sys.executable, *extra, "-c",
            "import sys; from modelgen.cli import main; sys.exit(main())", *args]


def _run(cmd, env) -> tuple[float, float]:
    """(wall, cpu) seconds of one child run; raises on a non-zero exit."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode:
        raise SystemExit(f"{' '.join(cmd)}: exit {r.returncode}\n{r.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def imports(cmd, env) -> dict[str, float]:
    """Package -> summed self import time (s) of one run under -X importtime."""
    r = subprocess.run(cmd[:1] + ["-X", "importtime"] + cmd[1:], env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    out: dict[str, float] = {}
    for line in r.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s*(\S+)", line)
        if m:
            top = m.group(2).split(".")[0]
            out[top] = out.get(top, 0.0) + int(m.group(1)) * 1e-6
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--tree", nargs="+", default=None,
                    help="LABEL=DIR of a modelgen checkout (default: this one)")
    ap.add_argument("args", nargs="*", default=None)
    a = ap.parse_args()
    if a.runs < 1:
        ap.error("--runs: at least 1")
    args = a.args or DEFAULT
    trees = {}
    for item in a.tree or [f"tree={HERE.parent}"]:
        label, _, d = item.partition("=")
        if not d or not (Path(d) / "modelgen" / "cli.py").is_file():
            ap.error(f"--tree {item}: expected LABEL=DIR with DIR/modelgen/cli.py")
        trees[label] = Path(d).resolve()
    rows, anchor = [], None
    with tempfile.TemporaryDirectory() as cache:
        for label, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=str(tree),
                       PYTHONPYCACHEPREFIX=str(Path(cache) / label))
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            cmd = _cmd(tree, args)
            _run(cmd, env)                              # warm: build cache, byte code
            walls, cpus = zip(*[_run(cmd, env) for _ in range(a.runs)])
            imp = imports(cmd, env)
            med = statistics.median(walls)
            anchor = anchor or med
            rows.append((label, walls, cpus, med / anchor, imp))
    print(f"command: modelgen {' '.join(args)}   ({a.runs} warm runs per tree)")
    print("| tree | wall median | min | max | CPU median | min | max | ratio (wall) |")
    print("|---|---|---|---|---|---|---|---|")
    for label, w, c, ratio, _ in rows:
        print(f"| {label} | {statistics.median(w):.3f} s | {min(w):.3f} | {max(w):.3f} | "
              f"{statistics.median(c):.3f} s | {min(c):.3f} | {max(c):.3f} | {ratio:.2f} |")
    for label, *_, imp in rows:
        heavy = ", ".join(f"{k} {imp.get(k, 0.0) * 1e3:.0f} ms" for k in HEAVY)
        absent = [k for k in ("sympy", "scipy", "matplotlib") if k not in imp]
        print(f"{label}: imports (self time summed per package) {heavy}; "
              f"total {sum(imp.values()) * 1e3:.0f} ms; not imported: "
              f"{', '.join(absent) or 'none'}")


if __name__ == "__main__":
    main()
