"""`modelgen sweep SPEC.toml --out DIR`: a design of simulate runs on Dask (docs/sweeps.md).

The driver (this process) reads and checks the spec (modelgen.studies.sweep_spec), makes
the list of points, cuts it into chunks of `chunk` points and submits one task per chunk
that is not yet on disk: to an embedded `distributed.LocalCluster` (processes, one
thread each) by default, to an existing scheduler with `--scheduler`, or run in this
process with `--workers 0`. A task is `run_chunk(points)`: each worker process loads
every robot's C runtime once (the per-process caches below; the shared library itself
comes from the build cache, which the driver fills before submitting), runs its points
and returns one row per point. The driver writes each finished chunk as one Parquet
file, `DIR/data/chunk-NNNNNN.parquet`, written to a temporary name and renamed, so a
file on disk is always a complete chunk: a sweep interrupted and started again with
the same spec and DIR runs only the chunks that are missing. A point that fails (its
zero dynamics unstable, an unreachable path, a runtime status) is a row with its status
and message; the sweep goes on.

The rows hold every input (the point's own values, the feedforward parameters as
resolved, the gains as used), every metric of `modelgen simulate` (the inverse model
`ff_` and closed loop `cl_`: L_inf, L2 and final error per output coordinate, the tip
norms, peak torques), the status, the message and the wall times. Everything but the
wall times is a function of the point alone: a sweep gives the same numbers on one
process or on many, in any order.
"""
from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modelgen.studies import sweep_spec
from modelgen.studies.sweep_spec import PLANT, Spec, SweepSpecError

STATUSES = ("ok", "unstable", "runtime", "invalid", "error")
METRICS = ("Linf", "L2", "final")
WALL = ("wall_s", "c_wall_s")          # excluded from any comparison of results

# ------------------------------------------------------------------ per-process caches

_ROBOTS: dict = {}
_RUNTIMES: dict = {}


def _robot(path: str):
    if path not in _ROBOTS:
        from modelgen.description import formats
        _ROBOTS[path] = formats.find(path).load(path)
    return _ROBOTS[path]


def runtime(robot):
    """The robot's C runtime, built (or found in the build cache) and loaded once per
    process."""
    key = repr(robot)
    if key not in _RUNTIMES:
        from modelgen.native.runtime import Runtime
        _RUNTIMES[key] = Runtime(robot)
    return _RUNTIMES[key]


# ------------------------------------------------------------------ one point

@dataclass(frozen=True)
class Layout:
    """The columns of the sweep's rows (the same for every chunk)."""
    labels: tuple[str, ...]       # output coordinates over every robot of the sweep
    n_joints: int                 # the largest number of joints
    tip: dict                     # robot ref -> indices of the coordinates the tip norm takes
    digest: str = ""              # the driver's modelgen source digest (native/build.py)

    def columns(self) -> list[tuple[str, str]]:
        from modelgen.native.feedforward import PARAMS
        cols = [("point", "int64"), ("chunk", "int64"), ("seed", "int64"),
                ("robot", "string"), ("manoeuvre", "string"), ("ff", "string"),
                ("model", "string")]
        cols += [(p, "float64") for p in PARAMS]
        cols += [("Ts", "float64"), ("kp_scale", "float64"), ("kd_scale", "float64")]
        cols += [(f"{g}_{j + 1}", "float64") for g in ("kp", "kd") for j in range(self.n_joints)]
        cols += [("tau_max", "float64"), ("quantum", "float64"), ("noise", "float64")]
        cols += [(f"theta0_{j + 1}", "float64") for j in range(self.n_joints)]
        cols += [(k, "float64") for k in PLANT]
        for side in ("ff", "cl"):
            cols += [(f"{side}_{m}_{l}", "float64") for m in METRICS for l in self.labels]
            cols += [(f"{side}_{m}_tip", "float64") for m in METRICS]
            cols += [(f"{side}_tau_peak_{j + 1}", "float64") for j in range(self.n_joints)]
            cols += [(f"{side}_tau_peak", "float64")]
        cols += [("status", "string"), ("message", "string"), ("wall_s", "float64"),
                 ("c_wall_s", "float64")]
        return cols


def layout(spec: Spec) -> Layout:
    from modelgen.description.outputs import OUTPUTS
    labels, tip = [], {}
    for ref, r in spec.robots.items():
        o = OUTPUTS[r.output]
        for l in o.labels:
            if l not in labels:
                labels.append(l)
        tip[ref] = tuple(range(2)) if o.has_path else tuple(range(o.size))
    from modelgen.native.build import source_digest
    return Layout(tuple(labels), max(r.n_joints for r in spec.robots.values()), tip,
                  source_digest())


def _settings(p: dict, robot):
    """simulate.Settings of a point: the feedforward parameters that apply to its method
    (the others are not passed), the gains scaled, the plant mismatch if any."""
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF, METHODS
    from modelgen.studies.simulate import Settings, gains
    ff = p.get("ff", DEFAULT_FF)
    params = {k: p[k] for k in METHODS[ff].params if k in p}
    s = Settings(ff=ff, model=p.get("model", "full"), params=params, Ts=p.get("Ts", 1e-3),
                 kp=p.get("kp"), kd=p.get("kd"), tau_max=p.get("tau_max", 0.0),
                 quantum=p.get("quantum", 0.0), theta0=p.get("theta0"),
                 noise=p.get("noise", 0.0), seed=int(p.get("seed") or 0))
    kp, kd = gains(robot, s)
    s.kp = list(kp * p.get("kp_scale", 1.0))
    s.kd = list(kd * p.get("kd_scale", 1.0))
    plant = {k: p[k] for k in PLANT if p.get(k) is not None}
    if plant:
        s.plant = plant
    return s


def _status(e: BaseException) -> str:
    from modelgen.native.cabi import StatusError
    from modelgen.studies.simulate import ZeroDynamicsUnstable
    if isinstance(e, ZeroDynamicsUnstable):
        return "unstable"
    if isinstance(e, StatusError):
        return "runtime"
    if isinstance(e, ValueError):
        return "invalid"
    return "error"


def _tip_norms(t, p_d, p, idx) -> tuple[float, float, float]:
    """L_inf, L2 and final of the Euclidean norm of the error over the coordinates idx
    (the tip position x, y; the angle of an angle output)."""
    from modelgen.checks.metrics import metrics
    e = np.asarray(p, float)[:, idx] - np.asarray(p_d, float)[:, idx]
    n = np.sqrt((e * e).sum(axis=1))
    m = metrics(t, np.zeros_like(n), n)
    return float(m["Linf"][0]), float(m["L2"][0]), float(abs(m["final"][0]))


def run_point(p: dict, lay: Layout) -> dict:
    """One row: the point's inputs, the run's metrics, status, message, wall times."""
    from modelgen.native.feedforward import DEFAULT as DEFAULT_FF
    from modelgen.studies import simulate
    t0 = time.perf_counter()
    row = {k: p.get(k) for k in ("point", "chunk", "seed", "robot", "manoeuvre")}
    row["ff"] = p.get("ff", DEFAULT_FF)
    row["model"] = p.get("model", "full")
    row.update({k: p.get(k) for k in PLANT})
    row["Ts"] = p.get("Ts", 1e-3)
    for k, d in (("kp_scale", 1.0), ("kd_scale", 1.0), ("tau_max", 0.0), ("quantum", 0.0),
                 ("noise", 0.0)):
        row[k] = p.get(k, d)
    status, message = "ok", ""
    try:
        robot = _robot(p["robot_path"])
        s = _settings(p, robot)
        for k, v in s.resolved().items():
            row[k] = v
        for g in ("kp", "kd"):
            for j, v in enumerate(getattr(s, g)):
                row[f"{g}_{j + 1}"] = float(v)
        rt = runtime(robot)
        res = simulate.run(robot, p["manoeuvre_path"], s, rt)
        for j, v in enumerate(res.theta0):
            row[f"theta0_{j + 1}"] = float(v)
        from modelgen.description.outputs import OUTPUTS
        labels = OUTPUTS[robot.output].labels
        idx = list(lay.tip[p["robot"]])
        for side, m, key in (("ff", res.ff_metrics, "p_ff"), ("cl", res.cl_metrics, "p_tip")):
            for name in METRICS:
                for l, v in zip(labels, m[name]):
                    row[f"{side}_{name}_{l}"] = float(v)
            for name, v in zip(METRICS, _tip_norms(res.traj.t, res.traj.p, res.out[key], idx)):
                row[f"{side}_{name}_tip"] = v
            for j, v in enumerate(m["tau_peak"]):
                row[f"{side}_tau_peak_{j + 1}"] = float(v)
            row[f"{side}_tau_peak"] = float(np.max(m["tau_peak"]))
        row["c_wall_s"] = res.wall_s
        bad = [k for k in ("cl_L2_tip", "ff_L2_tip") if not math.isfinite(row[k])]
        if bad:
            status, message = "runtime", f"non-finite {', '.join(bad)}"
    except KeyboardInterrupt:
        raise
    except Exception as e:          # every failure is a row, never a crashed sweep
        if _interrupted(e):         # ... except an interrupt: never a row, never skipped
            raise KeyboardInterrupt from e
        status = _status(e)
        message = f"{type(e).__name__}: {e}" if status == "error" else str(e)
        if status == "error":
            message += " | " + traceback.format_exc(limit=3).replace("\n", " ")[-600:]
    row["status"], row["message"] = status, message
    row["wall_s"] = time.perf_counter() - t0
    return row


def _interrupted(e: BaseException) -> bool:
    """An error caused by a Ctrl-C (a KeyboardInterrupt anywhere in its cause/context
    chain, or a solver that reports it was interrupted): the point did not fail, it was
    stopped, so it must not be written as a row (a rerun runs it again)."""
    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, KeyboardInterrupt):
            return True
        text = str(e)
        if "KeyboardInterrupt" in text or "NonIpopt_Exception_Thrown" in text and \
                "nterrupt" in text:
            return True
        e = e.__cause__ or e.__context__
    return False


def _adopt_digest(digest: str) -> None:
    """A worker takes the driver's source digest as its own before its first build, so
    it finds the library the driver built (the same binary for every worker, even if a
    source file was touched since the driver started)."""
    from modelgen.native import build
    if digest and not build._digest:
        build._digest.append(digest)


def run_chunk(index: int, pts: list[dict], lay: Layout) -> tuple[int, list[dict]]:
    """A task: the rows of one chunk of points (run on a worker)."""
    _adopt_digest(lay.digest)
    rows = []
    for p in pts:
        p = dict(p, chunk=index)
        rows.append(run_point(p, lay))
    return index, rows


# ------------------------------------------------------------------ the files

def chunk_path(out: Path, index: int) -> Path:
    return Path(out) / "data" / f"chunk-{index:06d}.parquet"


def _arrow_schema(lay: Layout):
    import pyarrow as pa
    types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string()}
    return pa.schema([(n, types[t]) for n, t in lay.columns()])


def write_chunk(out: Path, index: int, rows: list[dict], lay: Layout) -> Path:
    """One chunk as a Parquet file, written to a temporary name and renamed."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    schema = _arrow_schema(lay)
    cols = {}
    for f in schema:
        vals = [r.get(f.name) for r in rows]
        if pa.types.is_floating(f.type):
            vals = [np.nan if v is None else float(v) for v in vals]
        cols[f.name] = pa.array(vals, type=f.type)
    table = pa.Table.from_pydict(cols, schema=schema)
    dest = chunk_path(out, index)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    os.close(fd)
    try:
        pq.write_table(table, tmp)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)           # mkstemp's 0600 -> the usual file mode
        os.replace(tmp, dest)
        tmp = None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return dest


def read(out) -> "object":
    """The sweep's rows as a pyarrow Table, sorted by point."""
    import pyarrow.parquet as pq
    files = sorted((Path(out) / "data").glob("chunk-*.parquet"))
    if not files:
        raise ValueError(f"{out}: no chunks written yet")
    import pyarrow as pa
    t = pa.concat_tables([pq.read_table(f) for f in files])
    return t.sort_by("point")


MANIFEST = "sweep.json"


def check_out(out) -> Path:
    """--out: a non-empty path whose parent folder exists (DIR itself is made, never the
    folders above it)."""
    if not str(out).strip():
        raise SweepSpecError("--out", "", "an empty path: give the sweep's folder")
    out = Path(out)
    parent = out.absolute().parent
    if not parent.is_dir():
        raise SweepSpecError(out, "--out", f"the parent folder {parent} does not exist "
                             "(create it first)")
    return out


def prepare_out(out: Path, spec: Spec, force: bool = False) -> list[int]:
    """Check DIR (new, empty, or a sweep of this very spec) before anything is written;
    return the chunks already done."""
    out = Path(out)
    man = out / MANIFEST
    if out.exists() and not out.is_dir():
        raise SweepSpecError(out, "--out", "exists and is not a folder")
    if man.is_file():
        try:
            old = json.loads(man.read_text())
        except (OSError, ValueError) as e:
            raise SweepSpecError(out, "--out", f"unreadable {MANIFEST}: {e}") from None
        if old.get("digest") != spec.digest():
            raise SweepSpecError(out, "--out", f"holds a sweep of another spec "
                                 f"({old.get('spec', '?')}); choose another folder, or "
                                 "delete this one to start again")
    elif out.is_dir() and any(out.iterdir()):
        raise SweepSpecError(out, "--out", "is not empty and holds no sweep "
                             f"({MANIFEST}); choose a new or empty folder")
    done = []
    for f in sorted((out / "data").glob("chunk-*.parquet")):
        try:
            k = int(f.stem.split("-")[1])
        except (IndexError, ValueError):
            continue
        if 0 <= k < spec.n_chunks:
            done.append(k)
    return done


def _write_manifest(out: Path, spec: Spec, text: str) -> None:
    from modelgen import __version__
    from modelgen.studies.output import write_text
    man = out / MANIFEST
    if man.is_file():
        return
    write_text(out / "spec.toml", text)
    write_text(man, json.dumps({"spec": spec.source, "digest": spec.digest(),
                                "points": spec.n_points, "chunk": spec.chunk,
                                "chunks": spec.n_chunks, "modelgen": __version__,
                                "design": spec.design, "seed": spec.seed,
                                "dims": spec.varying()}, indent=2) + "\n")


# ------------------------------------------------------------------ progress

class Progress:
    """Points done and rate on stderr: one updating line on a terminal, a line per
    tenth otherwise."""

    def __init__(self, total: int, done: int = 0, stream=None, what="sweep"):
        self.total, self.done, self.what = total, done, what
        self.start_done = done
        self.stream = stream if stream is not None else sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.t0 = time.perf_counter()
        self.next_mark = 0.1
        self._show(force=True)

    def add(self, n: int):
        self.done += n
        self._show()

    def rate(self) -> float:
        el = time.perf_counter() - self.t0
        return (self.done - self.start_done) / el if el > 0 else 0.0

    def _show(self, force=False):
        frac = self.done / self.total if self.total else 1.0
        r = self.rate()
        left = (self.total - self.done) / r if r > 0 else float("nan")
        width = 24
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        eta = f", {left:.0f} s left" if math.isfinite(left) and self.done < self.total else ""
        text = (f"  {self.what} [{bar}] {self.done}/{self.total} points "
                f"({r:.1f}/s{eta})")
        if self.tty:
            self.stream.write("\r" + text + ("\n" if self.done >= self.total else ""))
            self.stream.flush()
        elif force or frac >= self.next_mark or self.done >= self.total:
            while self.next_mark <= frac:
                self.next_mark += 0.1
            self.stream.write(text + "\n")
            self.stream.flush()


# ------------------------------------------------------------------ the cluster

SCHEMES = ("tcp", "tls", "ws", "wss")
CONNECT_S = 5.0             # the whole check of a --scheduler address, at most (s)


def _scheduler_error(address, message):
    return SweepSpecError(f"--scheduler {address}", "", message)


def check_scheduler(address: str, timeout: float = CONNECT_S) -> str:
    """The address of a reachable Dask scheduler, or SweepSpecError naming the option:
    the form first (SCHEME://HOST:PORT or HOST:PORT), then a plain TCP connection (a
    refused port fails at once), then Dask's handshake and an `identity` request that
    must answer as a scheduler (an HTTP server or anything else on the port is refused,
    not read as a message). Every step is bounded by `timeout` seconds in all."""
    import asyncio
    import socket
    text = address.strip() if isinstance(address, str) else ""
    scheme, sep, rest = text.rpartition("://")
    scheme = scheme if sep else "tcp"
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    if scheme not in SCHEMES or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise _scheduler_error(address, "expected a Dask scheduler address "
                               "SCHEME://HOST:PORT (scheme tcp, tls, ws or wss), e.g. "
                               "tcp://10.0.0.5:8786")
    full = f"{scheme}://{rest}"
    t_end = time.monotonic() + timeout
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except socket.gaierror as e:
        raise _scheduler_error(address, f"unknown host {host!r} ({e.strerror})") from None
    except OSError as e:
        raise _scheduler_error(address, f"cannot connect: "
                               f"{e.strerror or type(e).__name__ or e}") from None
    if scheme != "tcp":
        return full                 # TLS/websocket: the Client's own handshake decides

    async def probe():
        from distributed.comm import connect
        comm = await connect(full, timeout=max(0.5, t_end - time.monotonic()))
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        ident = asyncio.run(asyncio.wait_for(probe(), max(0.5, t_end - time.monotonic())))
    except (asyncio.TimeoutError, TimeoutError):
        raise _scheduler_error(address, f"no Dask answer within {timeout:g} s (is a Dask "
                               "scheduler listening there?)") from None
    except Exception as e:          # a foreign protocol: garbage frames, a closed stream
        raise _scheduler_error(address, "not a Dask scheduler (the handshake failed: "
                               f"{type(e).__name__})") from None
    if not (isinstance(ident, dict) and ident.get("type") == "Scheduler"):
        kind = ident.get("type") if isinstance(ident, dict) else type(ident).__name__
        raise _scheduler_error(address, f"answers as {kind!r}, not as a Dask scheduler")
    return full


def _quiet_sigint():
    """A context in which a Ctrl-C is deferred (main thread only), for starting and
    closing the embedded cluster: a SIGINT that arrives meanwhile is recorded and handed
    to the handler found on entry when the context ends (a KeyboardInterrupt there, so
    exit 130 once the cluster is up or closed; nothing if SIGINT was ignored on entry)."""
    import contextlib
    import signal
    import threading

    @contextlib.contextmanager
    def ctx():
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        got = []
        old = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, old)
            if got and callable(old):
                old(signal.SIGINT, None)
    return ctx()


def _workers_ignore_sigint():
    """A context in which the processes that multiprocessing spawns (Dask's worker
    processes) start with SIGINT ignored from their first instruction, so a Ctrl-C at the
    terminal, which reaches the whole process group, stops the driver alone; the driver
    closes the cluster (one line, no worker tracebacks). A spawned process is started by
    exec of `multiprocessing.spawn.get_executable()`; inside, that is a two-line shell
    script that ignores SIGINT and execs the same Python (an ignored signal stays ignored
    across exec, a handled one does not: so the driver itself keeps its handler). Without
    /bin/sh the workers start as before."""
    import contextlib
    import shlex
    from multiprocessing import spawn

    @contextlib.contextmanager
    def ctx():
        if not os.path.exists("/bin/sh"):
            yield
            return
        exe = spawn.get_executable()        # str or bytes
        with tempfile.TemporaryDirectory(prefix="modelgen-workers-") as tmp:
            wrapper = Path(tmp) / "python"
            wrapper.write_text(f"#!/bin/sh\ntrap '' INT\nexec {shlex.quote(os.fsdecode(exe))} "
                               '"$@"\n')
            wrapper.chmod(0o700)
            spawn.set_executable(str(wrapper))
            try:
                yield
            finally:
                spawn.set_executable(exe)
    return ctx()


def close(client, cluster) -> None:
    """Close a Client and its embedded cluster (Ctrl-C deferred while the workers stop)."""
    if client is not None:
        client.close()
    if cluster is not None:
        with _quiet_sigint():
            cluster.close()


def _client(scheduler: str | None, workers: int):
    """A distributed Client: to `scheduler` (checked first, check_scheduler), or to an
    embedded LocalCluster of `workers` processes with one thread each. Returns (client,
    cluster or None)."""
    import logging

    from distributed import Client, LocalCluster
    if scheduler:
        address = check_scheduler(scheduler)
        try:
            return Client(address, timeout=f"{CONNECT_S:g}s"), None
        except Exception as e:      # OSError, TimeoutError, a protocol error
            raise _scheduler_error(scheduler, f"cannot connect: {type(e).__name__}: "
                                   f"{e}") from None
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    cluster = None
    try:
        # a Ctrl-C while the workers start: after, exit 130; the workers ignore it
        with _quiet_sigint(), _workers_ignore_sigint():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.CRITICAL)
    except BaseException:
        close(None, cluster)
        raise
    return Client(cluster), cluster


WORKERS_PER_CORE = 4        # --workers above this many per core is refused


def max_workers() -> int:
    """The most worker processes an embedded cluster may have here: WORKERS_PER_CORE per
    core (each worker is a process with one thread; beyond a few per core they only
    compete for the cores, and hundreds take minutes to start)."""
    return WORKERS_PER_CORE * (os.cpu_count() or 1)


def check_workers(scheduler, workers) -> None:
    """--workers sizes the embedded cluster: refused beside --scheduler, and above
    max_workers()."""
    if workers is not None and workers < 0:
        raise SweepSpecError("--workers", "", f"{workers}: must be >= 0")
    if workers is not None and workers > max_workers():
        raise SweepSpecError(f"--workers {workers}", "", f"at most {max_workers()} on this "
                             f"machine ({WORKERS_PER_CORE} per core, {os.cpu_count() or 1} "
                             "cores): more worker processes only compete for the cores; "
                             "use --scheduler for a larger cluster")
    if scheduler is not None and workers is not None:
        raise SweepSpecError(f"--workers {workers}", "", "sizes the embedded cluster; "
                             "with --scheduler the scheduler's own workers run the tasks "
                             "(give one of the two)")


def prebuild(spec: Spec) -> None:
    """Every robot's runtime library into the build cache (once, here), so the workers
    only load it."""
    from modelgen.native.runtime import build
    for r in spec.robots.values():
        build(r)
    sets = sweep_spec.plant_sets(spec)
    if sets:
        from modelgen.studies import mismatch
        for ref, r in spec.robots.items():
            rt = runtime(r)
            for combo in sets:
                kw = {k: v for k, v in zip(PLANT, combo) if v is not None}
                plant = mismatch.perturb(r, **kw)
                if plant != r:
                    rt.plant_model(plant)


IN_FLIGHT = 4               # tasks queued per worker at a time (the rest made later)


def execute(spec: Spec, out: Path, chunks: list[int], lay: Layout, client=None,
            progress: Progress | None = None) -> int:
    """Run the given chunks (in this process when client is None) and write each as it
    finishes; returns the rows written. A chunk's points are made when it is submitted
    (sweep_spec.chunk_points), so a large design is never held in memory whole."""
    written = 0
    if client is None:
        for k in chunks:
            _, rows = run_chunk(k, sweep_spec.chunk_points(spec, k), lay)
            write_chunk(out, k, rows, lay)
            written += len(rows)
            if progress:
                progress.add(len(rows))
        return written
    from distributed import as_completed
    tag = spec.digest()[:12]
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    except Exception:
        n_workers = 1
    todo = iter(chunks)

    def submit(k):
        return client.submit(run_chunk, k, sweep_spec.chunk_points(spec, k), lay,
                             key=f"modelgen-sweep-{tag}-{k:06d}", pure=False, retries=2)

    import itertools
    first = [submit(k) for k in itertools.islice(todo, IN_FLIGHT * n_workers)]
    queue = as_completed(first)
    for fut in queue:
        try:
            k, rows = fut.result()
        except Exception as e:     # KilledWorker, a lost scheduler, a failed task
            raise RuntimeError(f"a chunk failed on the cluster: {type(e).__name__}: "
                               f"{e}") from e
        write_chunk(out, k, rows, lay)
        written += len(rows)
        fut.release()
        nxt = next(todo, None)
        if nxt is not None:
            queue.add(submit(nxt))
        if progress:
            progress.add(len(rows))
    return written


@dataclass
class Outcome:
    spec: Spec
    out: Path
    points: int
    skipped_chunks: int
    ran_points: int
    seconds: float                # running the points (cluster start included)
    setup_s: float                # building the runtimes
    counts: dict
    plots: list
    best: dict | None


def sweep(spec_path, out, scheduler=None, workers=None, progress=True, plots=True) -> Outcome:
    """The whole command: check (the spec, DIR, the cluster), run what is missing, plot.
    Nothing is written before every check passed and the cluster is reachable."""
    check_workers(scheduler, workers)
    spec = sweep_spec.load(spec_path)
    out = check_out(out)
    done = prepare_out(out, spec)
    if workers is None:
        workers = max(1, min(os.cpu_count() or 1, 8))
    lay = layout(spec)
    todo = [k for k in range(spec.n_chunks) if k not in set(done)]
    text = Path(spec_path).read_text()
    t0 = time.perf_counter()
    ran = 0
    setup = 0.0
    client = cluster = None
    start_s = 0.0                  # starting / reaching the cluster
    try:
        if todo and (scheduler or workers):
            client, cluster = _client(scheduler, workers)     # refused: nothing written
            start_s = time.perf_counter() - t0
        out.mkdir(exist_ok=True)
        _write_manifest(out, spec, text)
        if todo:
            prebuild(spec)
            setup = time.perf_counter() - t0 - start_s
            t0 = time.perf_counter() - start_s
            n_done = sum(min(spec.chunk, spec.n_points - k * spec.chunk) for k in done)
            pr = Progress(spec.n_points, n_done) if progress else None
            ran = execute(spec, out, todo, lay, client, pr)
    finally:
        close(client, cluster)
    seconds = time.perf_counter() - t0
    table = read(out)
    st = table.column("status").to_pylist()
    counts = {s: st.count(s) for s in STATUSES if st.count(s)}
    if len(st) != spec.n_points:
        raise RuntimeError(f"{out}: {len(st)} rows for {spec.n_points} points")
    files = []
    if plots:
        from modelgen.studies import sweep_plots
        files = sweep_plots.write(table, spec, out / "plots")
    best = None
    ok = [i for i, s in enumerate(st) if s == "ok"]
    if ok:
        err = table.column("cl_L2_tip").to_pylist()
        i = min(ok, key=lambda j: err[j])
        best = {"point": i, "cl_L2_tip": err[i],
                **{d: table.column(d)[i].as_py() for d in spec.varying()}}
    return Outcome(spec, out, spec.n_points, len(done), ran, seconds, setup, counts, files, best)


def summary(o: Outcome) -> str:
    c = ", ".join(f"{n} {s}" for s, n in o.counts.items())
    lines = [f"sweep {o.spec.source}: {o.points} points ({c})"]
    if o.ran_points:
        lines.append(f"  ran {o.ran_points} points in {o.seconds:.1f} s "
                     f"({o.ran_points / max(o.seconds, 1e-9):.1f} points/s, cluster start "
                     f"included; building the runtimes {o.setup_s:.1f} s)"
                     + (f"; {o.skipped_chunks} chunks were already on disk"
                        if o.skipped_chunks else ""))
    else:
        lines.append("  every chunk was already on disk: nothing to run")
    if o.best:
        vals = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                         for k, v in o.best.items() if k not in ("point", "cl_L2_tip"))
        lines.append(f"  smallest closed-loop L2 tip error {o.best['cl_L2_tip']:.4g} "
                     f"(m s^1/2 for position outputs) at point {o.best['point']}"
                     + (f": {vals}" if vals else ""))
    lines.append(f"  wrote {o.out / 'data'} ({o.spec.n_chunks} Parquet chunks)"
                 + (f" and {len(o.plots)} plots in {o.out / 'plots'}" if o.plots else ""))
    return "\n".join(lines)
