"""Benchmark: worst case, not just the median, for the runtimes on thesis-3dof.

Usage: python3 benchmarks/worst_case.py [--modes K] [--cpu N] [--cc CC]

Along the line manoeuvre (2.5 s at 1 kHz) every step of the modified tip (full, modal),
the inner-outer inverse (full, modal), the equivalent rigid inverse and the plant loop
(PD + simulated flexible plant) is timed alone (benchmarks/worst_case.c: clock_gettime
around each call, one untimed warm-up pass, 5 timed passes, the process pinned to one
CPU). Reported: median, p99, max and max/median (target: max/median <= 3), pooled over all
passes and over the per-step minima across passes (the manoeuvre's own variation with
most of the machine's noise removed).

Then, for the model and each runtime: code size (text/data/bss from `size` on the object
compiled -O2), workspace bytes (the runtimes' *_work_size for this model, plus the
state struct), and the worst-case stack depth of each entry point: GCC's
-fstack-usage gives each function's own frame, -fcallgraph-info=su the call edges after
inlining (per object file); the depth of a function is its frame plus the deepest callee,
over the whole graph (all runtime objects and the model), with the one kind of indirect
call in the runtimes (a model function through its descriptor, mg_call in mg_work.h)
charged as the deepest generated model function. A cycle in the graph (recursion) is
reported and fails the run; so does an unbounded dynamic frame (VLA, alloca; GCC's
"dynamic,bounded", which x86-64 reports for calls passing arguments on the stack, is a
reliable maximum and counted as such). C library calls
(memcpy, sqrt, ...) are leaves outside the graph: their own stack is the C library's,
listed but not counted.
"""
import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from modelgen.description import spec  # noqa: E402
from modelgen.emit import folder, planar  # noqa: E402
from modelgen.native.build import compiler  # noqa: E402
from modelgen.planar import kinematics  # noqa: E402
from modelgen.resources import RUNTIME  # noqa: E402
from modelgen.studies import manoeuvres  # noqa: E402

RUNTIMES = ("mg_linalg.c", "mg_svd.c", "mg_sdre.c", "mg_mtip.c", "mg_rigid.c", "mg_ff.c",
            "mg_loop.c", "mg_equil.c")
OPT = ["-std=c99", "-O2"]
# entry points: what a controller calls per step, and once at start
ENTRIES = {
    "modified-tip / inner-outer step (full, modal)": "mg_mtip_step",
    "rigid step": "mg_rigid_step",
    "plant loop step": "mg_loop_step",
    "modified-tip init": "mg_mtip_init",
    "modified-tip modal init": "mg_mtip_init_modal",
    "inner-outer init": "mg_io_init",
    "inner-outer modal init": "mg_io_init_modal",
    "rigid init": "mg_rigid_init",
    "plant loop init": "mg_loop_init",
}


def timing(gen, m, robot, cc, cpu, tmp):
    tr = manoeuvres.get("line", robot)
    th0 = kinematics.ik(robot, tr.p[0], branch=-1)
    ths = kinematics.ik(robot, tr.p[-1], branch=-1, guess=th0)
    samples = tmp / "line.txt"
    with open(samples, "w") as f:
        for k in range(len(tr.p)):
            f.write(" ".join(repr(float(v)) for v in (*tr.p[k], *tr.pd[k], *tr.pdd[k])) + "\n")
    exe = tmp / "worst_case"
    subprocess.run([cc, *OPT, f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model",
                    "-I", str(gen), "-I", str(RUNTIME), "-o", str(exe),
                    str(HERE / "worst_case.c"), *[str(RUNTIME / s) for s in RUNTIMES],
                    str(gen / f"{m}_casadi.c"), str(gen / f"{m}_model.c"), "-lm"], check=True)

    def pin():
        os.sched_setaffinity(0, {cpu})

    out = subprocess.run([str(exe), str(samples), *map(repr, map(float, th0)),
                          *map(repr, map(float, ths))], capture_output=True, text=True,
                         check=True, preexec_fn=pin).stdout
    rows, meta = [], {}
    for line in out.strip().splitlines():
        parts = line.split("|")
        if len(parts) == 2:
            meta[parts[0]] = float(parts[1])
            continue
        pooled = [float(v) for v in parts[1].split()[1:]]
        per = [float(v) for v in parts[2].split()[1:]]
        work = [int(v) for v in parts[3].split()[1:]]
        state = int(parts[4].split()[1])
        rows.append((parts[0], pooled, per, work, state))
    return rows, meta


def code_size(gen, m, cc, tmp):
    units = {"model": [gen / f"{m}_casadi.c", gen / f"{m}_model.c"]}
    units.update({s[:-2]: [RUNTIME / s] for s in RUNTIMES})
    sizes = {}
    for name, srcs in units.items():
        tot = [0, 0, 0]
        for s in srcs:
            o = tmp / (s.stem + ".size.o")
            subprocess.run([cc, *OPT, "-I", str(gen), "-I", str(RUNTIME), "-c", "-o", str(o),
                            str(s)], check=True)
            line = subprocess.run(["size", str(o)], capture_output=True, text=True,
                                  check=True).stdout.splitlines()[1].split()
            tot = [t + int(v) for t, v in zip(tot, line[:3])]
        sizes[name] = tot
    return sizes


def _parse_ci(path):
    """nodes {title: (frame bytes, qualifier)} and edges [(src, dst)] of one .ci file"""
    text = path.read_text()
    nodes, edges, extern = {}, [], set()
    for t, label in re.findall(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
        mm = re.search(r"(\d+) bytes \(([\w,]+)\)", label)
        if mm:
            nodes[t] = (int(mm.group(1)), mm.group(2))
        else:
            extern.add(t)
    edges = re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text)
    return nodes, edges, extern


def stack(gen, m, cc, tmp):
    d = tmp / "su"
    d.mkdir()
    srcs = [gen / f"{m}_casadi.c", gen / f"{m}_model.c"] + [RUNTIME / s for s in RUNTIMES]
    for s in srcs:
        subprocess.run([cc, *OPT, "-fstack-usage", "-fcallgraph-info=su", "-I", str(gen),
                        "-I", str(RUNTIME), "-c", "-o", str(d / (s.stem + ".o")), str(s)],
                       check=True, cwd=d)
    local, glob_, calls, libc = {}, {}, {}, set()
    per_file = {}
    for ci in sorted(d.glob("*.ci")):
        nodes, edges, extern = _parse_ci(ci)
        per_file[ci.stem] = (nodes, edges)
        for t, v in nodes.items():
            local[(ci.stem, t)] = v
            glob_.setdefault(t, (ci.stem, v))
            if ":" in t:   # a static function's title is "path:name"
                glob_.setdefault(t.rsplit(":", 1)[1], (ci.stem, v))
        libc |= extern
    # "dynamic,bounded" (x86-64: a call passing arguments on the stack) is still a reliable
    # maximum per GCC's documentation; "dynamic" alone (VLA, alloca) is not
    dynamic = [f"{f}:{t}" for (f, t), (_, q) in local.items()
               if "dynamic" in q and "bounded" not in q]
    # resolve each edge: the same file's definition first (static functions), then global
    for f, (nodes, edges) in per_file.items():
        for a, b in edges:
            if b == "__indirect_call":
                tgt = ("*", "indirect")
            elif b in nodes:
                tgt = (f, b)
            elif b in glob_:
                f2 = glob_[b][0]
                tgt = (f2, b) if (f2, b) in local else next(
                    (k for k in local if k[0] == f2 and k[1].endswith(":" + b)), None)
            else:
                tgt = None   # C library
            if tgt:
                calls.setdefault((f, a), set()).add(tgt)
    model_entries = [(f, t) for (f, t) in local if f.startswith(m) and t.startswith(m + "_")
                     and not t.endswith(("_checkout", "_release", "_incref", "_decref", "_n_in",
                                         "_n_out", "_name_in", "_name_out", "_sparsity_in",
                                         "_sparsity_out", "_work", "_work_bytes", "_default_in"))]
    memo, onpath = {}, set()

    def depth(node):
        if node == ("*", "indirect"):
            return max(depth(e) for e in model_entries)
        if node in memo:
            return memo[node]
        if node in onpath:
            raise RuntimeError(f"recursion through {node}")
        onpath.add(node)
        own = local.get(node, (0, ""))[0]
        sub = max((depth(c) for c in calls.get(node, ())), default=0)
        onpath.discard(node)
        memo[node] = own + sub
        return memo[node]

    result = {}
    for label, fn in ENTRIES.items():
        node = next(((f, t) for (f, t) in local if t == fn), None)
        result[label] = depth(node) if node else None
    model_max = max(depth(e) for e in model_entries)
    defined = {t for (_, t) in local} | {t.rsplit(":", 1)[1] for (_, t) in local if ":" in t}
    return result, model_max, dynamic, sorted(libc - defined - {"__indirect_call"})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", type=int, default=2)
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last allowed)")
    ap.add_argument("--cc", default=None)
    a = ap.parse_args()
    cc = a.cc or compiler()
    cpu = a.cpu if a.cpu is not None else max(os.sched_getaffinity(0))
    r = spec.load("thesis-3dof").with_modes(a.modes)
    m = r.cname
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        gen = tmp / "gen"
        folder.write(planar.render(r), gen)
        rows, meta = timing(gen, m, r, cc, cpu, tmp)
        sizes = code_size(gen, m, cc, tmp)
        depths, model_max, dynamic, libc = stack(gen, m, cc, tmp)
    ver = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    print(f"thesis-3dof ({a.modes} modes per flexible link), line manoeuvre, {int(meta['steps'])} "
          f"steps at 1 kHz; {ver}, -O2, pinned to CPU {cpu}; timer overhead "
          f"{meta['timer']:.0f} ns (included)")
    print()
    print("per-step time, ns        | pooled over 5 passes              | per-step minimum over the passes")
    print("method                   | median    p99     max  max/med    | median    p99     max  max/med")
    for name, pooled, per, work, state in rows:
        print(f"{name:24s} | {pooled[0]:6.0f} {pooled[1]:7.0f} {pooled[2]:7.0f} {pooled[2] / pooled[0]:6.2f}"
              f"     | {per[0]:6.0f} {per[1]:7.0f} {per[2]:7.0f} {per[2] / per[0]:6.2f}")
    print()
    print("workspace (this model)   | reals   ints   bytes | state struct bytes")
    for name, pooled, per, work, state in rows:
        print(f"{name:24s} | {work[0]:5d} {work[1]:6d} {work[2]:7d} | {state}")
    print()
    print("code size, bytes (size on the -O2 object) | text    data   bss")
    for name, (tx, da, bs) in sizes.items():
        print(f"{name:41s} | {tx:6d} {da:6d} {bs:5d}")
    print()
    print("worst-case stack, bytes (-fstack-usage over -fcallgraph-info's graph)")
    for label, dpt in depths.items():
        print(f"  {label:48s} {dpt if dpt is not None else 'not found'}")
    print(f"  {'deepest generated model function':48s} {model_max}")
    print(f"  recursion: none (the graph is acyclic); dynamic frames: {dynamic or 'none'}")
    print(f"  C library leaves, not counted: {', '.join(libc)}")
    if dynamic:
        sys.exit(1)


if __name__ == "__main__":
    main()
