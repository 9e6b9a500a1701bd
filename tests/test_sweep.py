"""`modelgen sweep` (modelgen/studies/sweep.py, sweep_spec.py): spec validation, the
designs (grid order, random points independent of the sample count, Latin-hypercube
stratification), determinism, resume after an interruption, failed points as rows, the
row's metrics against an independent computation, and the embedded Dask cluster."""
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyarrow")

from modelgen.cli import main  # noqa: E402
from modelgen.studies import sweep, sweep_spec  # noqa: E402
from modelgen.studies.sweep_spec import SweepSpecError  # noqa: E402

BASE = """
[sweep]
design = "grid"
seed = 3
chunk = 2

[fixed]
robot = "thesis-3dof"
manoeuvre = "line"
"""


def _spec(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ------------------------------------------------------------------ validation

BAD = [
    ("[sweep]\ndesign = 'grid'\n[fixd]\nmu = 1\n", "fixd", "unknown key"),
    ("[sweep]\ndesgin = 'grid'\n", "sweep.desgin", "unknown key"),
    ("[sweep]\ndesign = 'sobol'\n", "sweep.design", "'sobol'"),
    (BASE + "[dims.mue]\nvalues = [0.5]\n", "dims.mue", "unknown input"),
    (BASE + "[dims.mu]\nvalues = [0.5, 1.5]\n", "dims.mu.values", "outside"),
    (BASE + "[dims.mu]\nrange = [0.2, 0.9]\n", "dims.mu.num", "needs num"),
    (BASE + "[dims.mu]\nrange = [0.9, 0.2]\nnum = 3\n", "dims.mu.range", "lo < hi"),
    (BASE.replace("chunk = 2", "chunk = 2\nsamples = 4") + "[dims.mu]\nvalues = [0.5]\n",
     "sweep.samples", "random and lhs"),
    (BASE.replace("grid", "lhs") + "[dims.mu]\nrange = [0.2, 0.9]\n", "sweep.samples",
     "required"),
    (BASE + "ff = 'rigid'\n[dims.mu]\nvalues = [0.5]\n", "dims.mu", "applies to none"),
    (BASE + "kp = [1.0, 2.0]\nkd = [1.0, 2.0]\n", "fixed.kp", "3 joints"),
    (BASE + "zeta = 0.1\ndamping = 0.02\n", "fixed.zeta", "choose one"),
    # former spellings (docs/architecture.md, one spelling per concept): refused by name
    (BASE + "d = 0.02\n", "fixed.d", "renamed: write damping"),
    (BASE + "lambda_ = 20.0\n", "fixed.lambda_", "renamed: write lambda"),
    (BASE + "[dims.lambda_]\nvalues = [10.0, 20.0]\n", "dims.lambda_", "write dims.lambda"),
    (BASE + "[dims.payload_mass]\nvalues = [1.0]\n", "dims.payload_mass",
     "write dims.plant_payload"),
    (BASE.replace('"thesis-3dof"', '"no-such-robot"'), "fixed.robot", "no-such-robot"),
    (BASE.replace('"line"', '"single-link-slew"'), "fixed.manoeuvre", "output coordinate"),
    (BASE + "[dims.ff]\nvalues = ['modified-tip', 'pid']\n", "dims.ff.values", "'pid'"),
    (BASE + "[dims.lambda]\nrange = [0, 50]\nnum = 3\nscale = 'log'\n", "dims.lambda.range",
     "outside"),
    (BASE + "[dims.plant_payload]\nvalues = [1.0, -2.0]\n", "dims.plant_payload.values",
     "outside"),
    (BASE + "mu = 0.5\n[dims.mu]\nvalues = [0.5]\n", "dims.mu", "also given in [fixed]"),
    ("[sweep\n", "", "invalid TOML"),
]


@pytest.mark.parametrize("text, key, why", BAD)
def test_bad_spec_is_refused_naming_file_and_key_and_nothing_is_written(tmp_path, capsys,
                                                                         text, key, why):
    spec = _spec(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert str(spec) in err and why in err, err
    if key:
        assert f": {key}: " in err, err
    assert not out.exists()


def test_out_of_another_sweep_or_a_foreign_folder_is_refused(tmp_path, capsys):
    a = _spec(tmp_path, BASE + "ff = 'rigid'\n[dims.kp_scale]\nvalues = [1.0, 2.0]\n", "a.toml")
    b = _spec(tmp_path, BASE + "ff = 'rigid'\n[dims.kp_scale]\nvalues = [1.0, 3.0]\n", "b.toml")
    out = tmp_path / "out"
    assert main(["sweep", str(a), "--out", str(out), "--workers", "0", "--quiet"]) == 0
    before = sorted(p.name for p in (out / "data").iterdir())
    assert main(["sweep", str(b), "--out", str(out), "--workers", "0"]) == 2
    assert "another spec" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "data").iterdir()) == before
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["sweep", str(a), "--out", str(foreign), "--workers", "0"]) == 2
    assert "holds no sweep" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


# ------------------------------------------------------------------ designs

def test_grid_is_the_cartesian_product_last_dimension_fastest(tmp_path):
    s = sweep_spec.load(_spec(tmp_path, BASE + "[dims.mu]\nvalues = [0.3, 0.6]\n"
                              "[dims.lambda]\nrange = [10.0, 90.0]\nnum = 3\nscale = 'log'\n"))
    pts = sweep_spec.points(s)
    lam = [10.0, 30.0, 90.0]                    # geometric: 10 * 3^k
    want = [(m, l) for m in (0.3, 0.6) for l in lam]
    got = [(p["mu"], p["lambda"]) for p in pts]
    assert [g[0] for g in got] == [w[0] for w in want]
    np.testing.assert_allclose([g[1] for g in got], [w[1] for w in want], rtol=1e-14)
    assert [p["point"] for p in pts] == list(range(6)) and s.n_chunks == 3
    assert all(p["robot"] == "thesis-3dof" for p in pts)


LHS = """
[sweep]
design = "lhs"
seed = 11
samples = 40

[fixed]
robot = "thesis-3dof"
manoeuvre = "line"

[dims.mu]
range = [0.2, 0.9]

[dims.lambda]
range = [5.0, 500.0]
scale = "log"

[dims.kp_scale]
dist = "normal"
mean = 1.0
std = 0.1

[dims.ff]
values = ["modified-tip", "inner-outer", "rigid", "modified-tip"]
"""


def test_lhs_puts_exactly_one_point_in_each_stratum_of_every_dimension(tmp_path):
    from scipy.special import ndtr
    s = sweep_spec.load(_spec(tmp_path, LHS))
    pts = sweep_spec.points(s)
    n = 40
    assert len(pts) == n

    def strata(u):
        k = np.floor(np.asarray(u) * n).astype(int)
        return sorted(k.tolist())

    mu = [p["mu"] for p in pts]
    assert strata((np.array(mu) - 0.2) / 0.7) == list(range(n))
    lam = np.log([p["lambda"] for p in pts])
    assert strata((lam - math.log(5.0)) / (math.log(500.0) - math.log(5.0))) == list(range(n))
    # the normal dimension: stratified in probability (its CDF, computed independently)
    kp = np.array([p["kp_scale"] for p in pts])
    assert strata(ndtr((kp - 1.0) / 0.1)) == list(range(n))
    # a list of values: its 4 entries equally often (n = 40 -> 10 strata each)
    ff = [p["ff"] for p in pts]
    assert ff.count("modified-tip") == 20 and ff.count("inner-outer") == 10
    # not a trivially ordered design: the dimensions are permuted independently
    assert abs(np.corrcoef(mu, lam)[0, 1]) < 0.6


def test_random_design_is_deterministic_and_a_point_depends_on_its_index_only(tmp_path):
    text = LHS.replace('"lhs"', '"random"')
    a = sweep_spec.points(sweep_spec.load(_spec(tmp_path, text, "a.toml")))
    b = sweep_spec.points(sweep_spec.load(_spec(tmp_path, text, "b.toml")))
    assert a == b
    fewer = sweep_spec.points(sweep_spec.load(
        _spec(tmp_path, text.replace("samples = 40", "samples = 7"), "c.toml")))
    assert fewer == a[:7]
    other = sweep_spec.points(sweep_spec.load(
        _spec(tmp_path, text.replace("seed = 11", "seed = 12"), "d.toml")))
    assert [p["mu"] for p in other] != [p["mu"] for p in a]
    assert len({p["seed"] for p in a}) == len(a)
    mu = np.array([p["mu"] for p in a])
    assert mu.min() >= 0.2 and mu.max() <= 0.9


# ------------------------------------------------------------------ running

RUN = BASE + """
[dims.ff]
values = ["rigid", "modified-tip"]

[dims.mu]
values = [0.75, 1.0]

[dims.kp_scale]
values = [1.0, 2.0]
"""


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A complete single-process sweep: 8 points in 4 chunks."""
    d = tmp_path_factory.mktemp("sweep")
    spec = _spec(d, RUN)
    o = sweep.sweep(spec, d / "out", workers=0, progress=False)
    return spec, d / "out", o


def test_rows_hold_inputs_metrics_and_failures(reference):
    from modelgen.description import spec as dspec
    from modelgen.studies import simulate
    spec, out, o = reference
    t = sweep.read(out).to_pydict()
    assert t["point"] == list(range(8)) and t["chunk"] == [0, 0, 1, 1, 2, 2, 3, 3]
    # the modified-tip points at mu = 1 exceed mu_max on the line: rows with the status
    # and the message, not a crashed sweep
    for i in range(8):
        unstable = t["ff"][i] == "modified-tip" and t["mu"][i] == 1.0
        assert t["status"][i] == ("unstable" if unstable else "ok"), t["message"][i]
        if unstable:
            assert "mu_max" in t["message"][i] and math.isnan(t["cl_L2_tip"][i])
    # the rigid inverse has no mu: its rows say so with NaN, whatever the design said
    assert all(math.isnan(t["mu"][i]) for i in range(8) if t["ff"][i] == "rigid")
    assert o.counts == {"ok": 6, "unstable": 2}
    # the gains as used: the thesis' times kp_scale
    i = t["kp_scale"].index(2.0)
    assert [t[f"kp_{j}"][i] for j in (1, 2, 3)] == [250.0, 150.0, 120.0]
    # one row against its own run and an independent norm (scipy's trapezoid)
    from scipy.integrate import trapezoid
    i = next(i for i in range(8) if t["status"][i] == "ok" and t["ff"][i] == "modified-tip")
    r = dspec.load("thesis-3dof")
    s = simulate.Settings(ff="modified-tip", params={"mu": 0.75},
                          kp=[125.0 * t["kp_scale"][i], 75.0 * t["kp_scale"][i],
                              60.0 * t["kp_scale"][i]],
                          kd=[100.0 * t["kd_scale"][i], 50.0 * t["kd_scale"][i],
                              25.0 * t["kd_scale"][i]])
    res = simulate.run(r, "line", s)
    e = res.out["p_tip"] - res.traj.p
    assert t["cl_L2_x"][i] == pytest.approx(math.sqrt(trapezoid(e[:, 0] ** 2, res.traj.t)),
                                            rel=1e-12)
    assert t["cl_L2_tip"][i] == pytest.approx(
        math.sqrt(trapezoid((e[:, :2] ** 2).sum(axis=1), res.traj.t)), rel=1e-12)
    assert t["cl_Linf_tip"][i] == pytest.approx(np.hypot(e[:, 0], e[:, 1]).max(), rel=1e-14)
    assert t["cl_tau_peak"][i] == pytest.approx(np.abs(res.out["tau"]).max(), rel=1e-14)
    ef = res.out["p_ff"] - res.traj.p
    assert t["ff_final_tip"][i] == pytest.approx(np.hypot(*ef[-1, :2]), rel=1e-12)
    assert t["theta0_2"][i] == pytest.approx(res.theta0[1], abs=0)
    # L2 of the tip norm is the root of the sum of squares of the coordinates' L2
    for k in range(8):
        if t["status"][k] == "ok":
            assert t["cl_L2_tip"][k] == pytest.approx(
                math.hypot(t["cl_L2_x"][k], t["cl_L2_y"][k]), rel=1e-12)
    assert all(t["wall_s"][k] >= t["c_wall_s"][k] > 0 for k in range(8)
               if t["status"][k] == "ok")
    assert {p.name for p in (out / "plots").iterdir()} >= {
        "distributions.png", "error_vs_mu.png", "error_vs_kp_scale.png",
        "heatmap_mu_kp_scale.png"}


def test_resume_runs_only_the_missing_chunks_and_gives_the_same_rows(reference, tmp_path):
    import shutil

    from test_sweep_dask import assert_same_results
    spec, out, _ = reference
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    data = copy / "data"
    (data / "chunk-000002.parquet").unlink()          # as if interrupted before chunk 2
    (data / ".chunk-000002.parquet.x.tmp").write_bytes(b"half")   # a torn write
    kept = {f.name: f.stat().st_mtime_ns for f in data.glob("chunk-*.parquet")}
    time.sleep(0.01)
    o = sweep.sweep(spec, copy, workers=0, progress=False, plots=False)
    assert o.ran_points == 2 and o.skipped_chunks == 3
    for name, mt in kept.items():
        assert (data / name).stat().st_mtime_ns == mt      # untouched
    assert_same_results(sweep.read(out), sweep.read(copy))
    o = sweep.sweep(spec, copy, workers=0, progress=False, plots=False)
    assert o.ran_points == 0


def test_a_runtime_failure_is_a_row(monkeypatch, reference):
    from modelgen.native.cabi import StatusError
    from modelgen.studies import simulate
    spec, _, _ = reference
    s = sweep_spec.load(spec)
    p = dict(sweep_spec.points(s)[0], chunk=0)

    class Boom(StatusError):
        def __init__(self):
            Exception.__init__(self, "rigid simulation of thesis-3dof: MG_ERR_NONFINITE at step 7")

    def fail(*a, **k):
        raise Boom()
    monkeypatch.setattr(simulate, "run", fail)
    row = sweep.run_point(p, sweep.layout(s))
    assert row["status"] == "runtime" and "step 7" in row["message"]
    assert math.isnan(row.get("cl_L2_tip", math.nan))


def test_embedded_local_cluster_gives_the_single_process_rows(reference, tmp_path):
    pytest.importorskip("distributed")
    from test_sweep_dask import assert_same_results
    spec, out, _ = reference
    o = sweep.sweep(spec, tmp_path / "dask", workers=2, progress=False, plots=False)
    assert o.ran_points == 8
    assert_same_results(sweep.read(out), sweep.read(tmp_path / "dask"))


def test_progress_reports_points_and_rate():
    import io
    buf = io.StringIO()
    p = sweep.Progress(20, 4, stream=buf)
    for _ in range(8):
        p.add(2)
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("  sweep [") and "4/20 points" in lines[0]
    assert "20/20 points" in lines[-1] and "/s" in lines[-1]
    assert len(lines) <= 11


# ------------------------------------------------------------------ hostile inputs (review 2026-12-15)

RIGID = BASE + "ff = 'rigid'\n[dims.kp_scale]\nvalues = [1.0, 2.0, 3.0, 4.0]\n"


@pytest.mark.parametrize("cause", ["plain", "chained"])
def test_an_interrupted_point_is_never_a_row_and_the_rerun_runs_it(monkeypatch, tmp_path,
                                                                   capsys, cause):
    """Ctrl-C inside a point (a KeyboardInterrupt, or a solver error it caused) stops the
    sweep with exit 130; the interrupted chunk is not written, so a rerun runs it."""
    from modelgen.studies import simulate
    spec = _spec(tmp_path, RIGID)
    out = tmp_path / "out"
    real, calls = simulate.run, []

    def interrupted(*a, **k):
        calls.append(1)
        if len(calls) == 3:                       # the first point of chunk 1
            if cause == "plain":
                raise KeyboardInterrupt
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt:
                raise RuntimeError("IPOPT returned NonIpopt_Exception_Thrown") from None
        return real(*a, **k)
    monkeypatch.setattr(simulate, "run", interrupted)
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--quiet"]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "modelgen: interrupted"
    assert sorted(p.name for p in (out / "data").glob("*.parquet")) == ["chunk-000000.parquet"]
    monkeypatch.setattr(simulate, "run", real)
    o = sweep.sweep(spec, out, workers=0, progress=False, plots=False)
    assert o.ran_points == 2 and o.counts == {"ok": 4}


def test_interrupt_detection_follows_the_cause_chain():
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as k:
            raise ValueError("wrapped") from k
    except ValueError as e:
        assert sweep._interrupted(e)
    assert not sweep._interrupted(RuntimeError("IPOPT returned Infeasible_Problem_Detected"))


def _server(reply: bytes):
    """A TCP server on a free port that answers every connection with `reply` and
    closes it (an HTTP server, not Dask)."""
    import socket
    import threading
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            try:
                c.sendall(reply)
            except OSError:
                pass
            c.close()
    threading.Thread(target=serve, daemon=True).start()
    return srv


def _free_port():
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                    # nothing listens there now: refused
    return port


def test_a_bad_scheduler_address_exits_2_naming_the_option_and_writes_nothing(tmp_path,
                                                                              capsys):
    pytest.importorskip("distributed")
    spec = _spec(tmp_path, RIGID)
    out = tmp_path / "out"
    http = _server(b"HTTP/1.0 200 OK\r\nContent-Length: 1000000000\r\n\r\n" + b"x" * 4096)
    try:
        cases = [("bogus", "expected a Dask scheduler address"),
                 ("tcp://127.0.0.1", "expected a Dask scheduler address"),
                 ("udp://127.0.0.1:8786", "expected a Dask scheduler address"),
                 (f"tcp://127.0.0.1:{_free_port()}", "cannot connect"),
                 (f"tcp://127.0.0.1:{http.getsockname()[1]}", "not a Dask scheduler")]
        for address, why in cases:
            assert main(["sweep", str(spec), "--out", str(out), "--scheduler", address]) == 2
            err = capsys.readouterr().err
            assert f"--scheduler {address}: " in err and why in err, err
            assert "Traceback" not in err and "[" not in err      # no progress bar
            assert not out.exists()
    finally:
        http.close()
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1",
                 "--workers", "2"]) == 2
    assert "--workers 2: sizes the embedded cluster" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("where, why", [("", "empty path"),
                                        ("missing/x", "does not exist")])
def test_out_needs_an_existing_parent_and_a_name(tmp_path, capsys, where, why):
    spec = _spec(tmp_path, RIGID)
    out = str(tmp_path / where) if where else ""
    assert main(["sweep", str(spec), "--out", out, "--workers", "0"]) == 2
    assert why in capsys.readouterr().err
    assert not (tmp_path / "missing").exists() and sorted(os.listdir(tmp_path)) == ["spec.toml"]


def test_a_window_not_longer_than_the_overlap_is_refused_from_the_spec(tmp_path, capsys):
    spec = _spec(tmp_path, BASE + "ff = 'optimal'\n[dims.window]\nvalues = [0.5, 2.0]\n")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert ": dims.window: " in err and "not longer than overlap 1 s" in err
    assert not out.exists()
    ok = sweep_spec.load(_spec(tmp_path, BASE + "ff = 'optimal'\nwindow = 2.0\n"
                               "[dims.overlap]\nvalues = [0.5, 1.0]\n", "ok.toml"))
    assert ok.n_points == 2


def test_every_sweep_key_is_documented():
    text = (Path(__file__).resolve().parents[1] / "docs" / "sweeps.md").read_text()
    for k in sweep_spec._SWEEP:
        assert f"{k} = " in text, k


def test_a_large_design_is_made_chunk_by_chunk(tmp_path, capsys):
    """A million random points: a chunk's points are made on their own (the same as
    from the whole design), nothing is drawn up front; more points are refused."""
    text = BASE.replace("design = \"grid\"", "design = \"random\"\nsamples = {n}") + \
        "[dims.mu]\nrange = [0.5, 0.9]\n"
    small = sweep_spec.load(_spec(tmp_path, text.format(n=9), "s.toml"))
    whole = sweep_spec.points(small)
    for k in range(small.n_chunks):
        assert sweep_spec.chunk_points(small, k) == whole[2 * k:2 * k + 2]
    big = sweep_spec.load(_spec(tmp_path, text.format(n=sweep_spec.MAX_POINTS), "b.toml"))
    last = sweep_spec.chunk_points(big, big.n_chunks - 1)
    i = sweep_spec.MAX_POINTS - 1
    rng = np.random.default_rng(sweep_spec.point_seed(3, i))
    assert [p["point"] for p in last] == [i - 1, i]
    assert last[-1]["mu"] == 0.5 + rng.random() * (0.9 - 0.5)
    # lhs: the same stratification chunk by chunk as whole
    lhs = sweep_spec.load(_spec(tmp_path, text.format(n=7).replace("random", "lhs"), "l.toml"))
    assert sweep_spec.points(lhs) == [p for k in range(4) for p in sweep_spec.chunk_points(lhs, k)]
    over = _spec(tmp_path, text.format(n=sweep_spec.MAX_POINTS + 1), "o.toml")
    assert main(["sweep", str(over), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "sweep.samples" in capsys.readouterr().err


def _spawned_child_survives_sigint(q):
    import os
    import signal
    import time
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.2)
    q.put(signal.getsignal(signal.SIGINT) is signal.SIG_IGN)


def test_the_embedded_cluster_workers_ignore_ctrl_c():
    """Processes spawned as Dask spawns its workers (multiprocessing, "spawn"), inside
    _workers_ignore_sigint, start with SIGINT ignored and survive one, so a Ctrl-C reaches
    the driver alone (which closes the cluster): one line, no worker tracebacks. The
    driver's own handler is what it was (compared with the one found at the start)."""
    import multiprocessing
    import signal
    before = signal.getsignal(signal.SIGINT)    # whatever this run was started with
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    with sweep._workers_ignore_sigint():
        assert signal.getsignal(signal.SIGINT) is before
        p = ctx.Process(target=_spawned_child_survives_sigint, args=(q,))
        p.start()
        ignored = q.get(timeout=60)
        p.join(timeout=60)
    assert ignored is True and p.exitcode == 0
    assert signal.getsignal(signal.SIGINT) is before
    from multiprocessing import spawn
    assert os.path.samefile(os.fsdecode(spawn.get_executable()), sys.executable)


def test_a_ctrl_c_while_the_cluster_starts_or_closes_is_deferred_not_lost():
    """A SIGINT inside _quiet_sigint (where the embedded cluster starts and closes) is
    held and reaches the handler found on entry when the context ends: KeyboardInterrupt
    there, after the body finished. (Before, it was ignored: the run went on to exit 0.)"""
    import signal
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    finished = False
    try:
        with pytest.raises(KeyboardInterrupt):
            with sweep._quiet_sigint():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)                   # nothing is raised in here
                finished = True
        assert finished
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())
    finally:
        signal.signal(signal.SIGINT, before)


FAKE_CLUSTER = """
import sys, time
import distributed
class Slow:
    def __init__(self, *a, **k):
        sys.stderr.write("STARTING\\n"); sys.stderr.flush()
        time.sleep(1.0)
        sys.stderr.write("STARTED\\n"); sys.stderr.flush()
    def close(self):
        sys.stderr.write("CLOSED\\n"); sys.stderr.flush()
distributed.LocalCluster = Slow
from modelgen.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_while_the_embedded_cluster_starts_exits_130(tmp_path):
    """Through the CLI: a Ctrl-C while the workers start (a stand-in cluster that takes a
    second) lets the start finish, closes the cluster, exits 130 with one line; nothing
    is written."""
    import signal
    import subprocess
    import sys
    from conftest import ROOT, sigint_default
    spec = _spec(tmp_path, BASE + "[dims.mu]\nvalues = [0.5, 0.6]\n")
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-c", FAKE_CLUSTER, "sweep", str(spec), "--out",
                          str(out), "--workers", "1"], env=env, cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=sigint_default)
    line = p.stderr.readline()
    assert line.strip() == "STARTING", line + p.stderr.read()
    p.send_signal(signal.SIGINT)
    outp, err = p.communicate(timeout=120)
    lines = [ln for ln in err.splitlines() if ln not in ("STARTED", "CLOSED")]
    assert p.returncode == 130, err
    assert lines == ["modelgen: interrupted"], err
    assert "STARTED" in err and "CLOSED" in err
    assert not out.exists() and outp == ""


def test_workers_far_above_the_cores_are_refused_at_once(tmp_path, capsys):
    spec = _spec(tmp_path, BASE + "[dims.mu]\nvalues = [0.5]\n")
    n = sweep.max_workers() + 1
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", str(n)]) == 2
    err = capsys.readouterr().err
    assert f"--workers {n}" in err and f"at most {sweep.max_workers()}" in err
    assert not (tmp_path / "o").exists()
    assert main(["tune", "single-link", "--manoeuvre", "single-link-slew", "--workers",
                 str(n)]) == 2
    assert f"--workers {n}" in capsys.readouterr().err
