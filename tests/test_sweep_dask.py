"""`modelgen sweep --scheduler` against a real deployment: a `dask scheduler` and two
`dask worker` processes on localhost (random free ports, one thread each). One worker is
killed (SIGKILL) while the sweep runs; the sweep must still finish with every point
exactly once, and its numbers must equal a run in a single process bit for bit (every
column except the wall times)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from modelgen.studies import sweep  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

SPEC = """
[sweep]
design = "grid"
seed = 7
chunk = 2

[fixed]
robot = "thesis-3dof"
manoeuvre = "line"

[dims.ff]
values = ["modified-tip", "rigid"]

[dims.mu]
values = [0.5, 0.75, 0.9, 1.0]

[dims.kp_scale]
values = [0.5, 1.0, 2.0]
"""


def _dask(*args):
    exe = shutil.which("dask")
    if exe:
        return [exe, *args]
    # older distributed: dask-scheduler / dask-worker
    return [shutil.which(f"dask-{args[0]}") or pytest.skip("no dask command"), *args[1:]]


def _bits(table, name):
    col = table.column(name)
    import pyarrow as pa
    if pa.types.is_floating(col.type):
        return np.asarray(col.to_numpy(zero_copy_only=False), np.float64).view(np.int64)
    return col.to_pylist()


def assert_same_results(a, b):
    assert a.column_names == b.column_names
    assert a.num_rows == b.num_rows
    for name in a.column_names:
        if name in sweep.WALL:
            continue
        x, y = _bits(a, name), _bits(b, name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y), name
        else:
            assert x == y, name


@pytest.fixture()
def cluster(tmp_path):
    procs = []
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    sched_file = tmp_path / "scheduler.json"
    logs = tmp_path / "logs"
    logs.mkdir()

    def start(name, *args):
        f = open(logs / f"{name}.log", "w")
        p = subprocess.Popen(_dask(*args), cwd=tmp_path, env=env, stdout=f,
                             stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(p)
        return p

    start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0",
          "--no-dashboard", "--scheduler-file", str(sched_file))
    t0 = time.monotonic()
    while not sched_file.is_file() or not sched_file.read_text().strip():
        assert time.monotonic() - t0 < 60, (logs / "scheduler.log").read_text()
        time.sleep(0.1)
    time.sleep(0.2)
    address = json.loads(sched_file.read_text())["address"]
    workers = [start(f"worker{i}", "worker", address, "--nthreads", "1", "--no-nanny",
                     "--no-dashboard", "--host", "127.0.0.1",
                     "--local-directory", str(tmp_path / f"w{i}")) for i in range(2)]
    from distributed import Client
    with Client(address, timeout="30s") as c:
        c.wait_for_workers(2, timeout=90)
    try:
        yield address, workers, logs
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_sweep_on_a_deployment_survives_a_killed_worker(tmp_path, cluster):
    address, workers, logs = cluster
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    # the single-process reference (this process; also fills the build cache)
    ref = sweep.sweep(spec, tmp_path / "ref", workers=0, progress=False, plots=False)
    assert ref.counts["ok"] >= 12 and ref.counts.get("unstable", 0) >= 3
    n, n_chunks = 24, 12
    out = tmp_path / "dist"
    p = subprocess.Popen([sys.executable, "-m", "modelgen.cli", "sweep", str(spec), "--out",
                          str(out), "--scheduler", address], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # kill one worker once both have delivered work and the sweep is under way
    t0 = time.monotonic()
    data = out / "data"
    while len(list(data.glob("chunk-*.parquet"))) < 2:
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < 90, "the sweep made no progress"
        time.sleep(0.01)
    written_at_kill = len(list(data.glob("chunk-*.parquet")))
    os.kill(workers[0].pid, signal.SIGKILL)
    workers[0].wait(timeout=10)
    assert written_at_kill < n_chunks, "the sweep finished before the worker was killed"
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 0, stderr
    assert "24 points" in stdout
    files = sorted(data.glob("chunk-*.parquet"))
    assert [f.name for f in files] == [f"chunk-{k:06d}.parquet" for k in range(n_chunks)]
    assert not list(data.glob(".*")), "a temporary file was left behind"
    got = sweep.read(out)
    assert got.column("point").to_pylist() == list(range(n))      # each point exactly once
    assert_same_results(sweep.read(tmp_path / "ref"), got)
    # the plots are beside the data
    assert (out / "plots" / "distributions.png").is_file()
