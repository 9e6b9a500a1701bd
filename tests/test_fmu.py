"""FMI export (modelgen/fmi, runtime_c/fmi): the FMUs checked with clients nobody here
wrote. FMPy validates each model description and simulates each FMU with input signals;
the results are compared sample by sample with the C runtimes as `modelgen simulate` and
mg_ctl run them (relative 1e-9: the FMU calls the same runtime with the same arithmetic,
so any difference is a wrapper bug), and model exchange with CVode against the
co-simulation plant, with a tolerance from the plant integrator's own error. A second
importer builds the binary from the FMU's sources alone (FMPy's CMake build), and C
harnesses fuzz the FMI 2 and FMI 3 entry points of the plant, feedforward and closed-loop
FMUs under ASan/UBSan. The feedforward and closed-loop FMUs carry the line manoeuvre
(use_builtin_manoeuvre): with no inputs they reproduce `modelgen simulate` too."""
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

from modelgen.description import spec, urdf  # noqa: E402
from modelgen.fmi import fmu  # noqa: E402
from modelgen.native.build import compiler  # noqa: E402

REL = 1e-9
_KEEP_ALIVE = []


@pytest.fixture(scope="module")
def ref():
    """thesis-3dof, the line manoeuvre through `modelgen simulate`'s runtime."""
    from modelgen.studies.simulate import Settings, gains, run
    r = spec.load("thesis-3dof")
    st = Settings()
    res = run(r, "line", st)
    kp, kd = gains(r, st)
    return r, res, list(kp), list(kd)


def _signal(names_values, Ts):
    K = len(names_values[0][1])
    cols = [(f"{n}[{i + 1}]", a[:, i]) for n, a in names_values for i in range(a.shape[1])]
    sig = np.zeros(K, dtype=[("time", float)] + [(c, float) for c, _ in cols])
    sig["time"] = np.arange(K) * Ts
    for c, a in cols:
        sig[c] = a
    return sig


def _stack(rr, name, n):
    return np.stack([rr[f"{name}[{i + 1}]"] for i in range(n)], 1)


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


@pytest.fixture(scope="module")
def plant_fmus(ref, tmp_path_factory):
    r, res, _, _ = ref
    d = tmp_path_factory.mktemp("fmu")
    return {v: fmu.build(r, "plant", d / f"plant{v}.fmu", v, theta0=list(res.theta0))
            for v in (2, 3)}


@pytest.mark.parametrize("ver", [2, 3])
def test_plant_cs_equals_simulate(ref, plant_fmus, ver):
    r, res, _, _ = ref
    info = plant_fmus[ver]
    assert validate_fmu(str(info["path"])) == []
    out, Ts = res.out, 1e-3
    K = len(out["tau"])
    rr = fmpy.simulate_fmu(str(info["path"]), fmi_type="CoSimulation", stop_time=(K - 1) * Ts,
                           output_interval=Ts, input=_signal([("tau", out["tau"])], Ts),
                           output=[f"q[{i + 1}]" for i in range(r.n_q)] +
                           [f"p[{i + 1}]" for i in range(r.n_out)])
    assert len(rr) == K
    assert _rel(_stack(rr, "q", r.n_q), out["q"]) <= REL
    assert _rel(_stack(rr, "p", r.n_out), out["p_tip"]) <= REL


def test_plant_me_cvode_matches_cs(ref, plant_fmus, tmp_path):
    """ME (CVode, rtol 1e-10, torque held by input events) against the CS plant: both
    approximate the same ODE; the tolerance is twice the CS plant's own error, estimated
    against the same CS plant with 8x the sub-steps (ROS34PW2 is of order 3), plus CVode's."""
    r, res, _, _ = ref
    Ts, K = 1e-3, 301
    tau = res.out["tau"][:K]
    t = np.repeat(np.arange(K) * Ts, 2)[1:]
    vals = np.repeat(tau, 2, axis=0)[:-1]
    sig = np.zeros(len(t), dtype=[("time", float)] + [(f"tau[{i + 1}]", float) for i in range(3)])
    sig["time"] = t
    for i in range(3):
        sig[f"tau[{i + 1}]"] = vals[:, i]
    names = [f"q[{i + 1}]" for i in range(r.n_q)]
    path = str(plant_fmus[2]["path"])
    me = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="CVode",
                           relative_tolerance=1e-10, stop_time=(K - 1) * Ts, output_interval=Ts,
                           input=sig, output=names)
    _, idx = np.unique(np.round(me["time"] / Ts).astype(int), return_index=True)
    q_me = _stack(me, "q", r.n_q)[idx]
    fine = fmpy.simulate_fmu(path, fmi_type="CoSimulation", stop_time=(K - 1) * Ts,
                             output_interval=Ts, input=_signal([("tau", tau)], Ts), output=names,
                             start_values={"nsub": 8 * _nsub(r, res)})
    q_fine = _stack(fine, "q", r.n_q)
    q_cs = res.out["q"][:K]
    scale = np.abs(q_cs).max()
    err_cs = np.abs(q_cs - q_fine).max() * 8 / 7
    tol = 2 * err_cs + 1e-8 * scale
    assert np.abs(q_me - q_cs).max() <= tol
    assert np.abs(q_me - q_fine).max() <= tol / 2   # the finer plant is the closer one


def _nsub(r, res):
    from modelgen.native.runtime import Runtime  # noqa: F401  (the same rule as mg_loop.h)
    return 4


@pytest.fixture(scope="module")
def ctl_fmus(ref, tmp_path_factory):
    """The feedforward and closed-loop FMUs, FMI 2 and 3, each carrying the line manoeuvre
    (use_builtin_manoeuvre, start 1); the FMI 3 closed loop is built by the CLI."""
    from modelgen.cli import main
    r, res, kp, kd = ref
    tr = res.traj
    d = tmp_path_factory.mktemp("ctl")
    man = fmu.Manoeuvre("line", tr.p, tr.pd, tr.pdd)
    out = {(k, v): fmu.build(r, k, d / f"{k}{v}.fmu", v, theta0=list(res.theta0),
                             params=res.params, kp=kp, kd=kd, manoeuvre=man)["path"]
           for k in ("feedforward", "closed-loop") for v in (2, 3) if (k, v) != ("closed-loop", 3)}
    cl3 = d / "closed-loop3.fmu"
    assert main(["fmu", "thesis-3dof", "--kind", "closed-loop", "--fmi", "3", "--manoeuvre",
                 "line", "--builtin-manoeuvre", "--out", str(cl3)]) == 0
    out[("closed-loop", 3)] = cl3
    return out


def _ctl_names(r, kind):
    names = [f"{n}[{i + 1}]" for n in ("tau_ff", "theta_d", "thetad_d") for i in range(3)]
    if kind == "closed-loop":
        names += [f"q[{i + 1}]" for i in range(r.n_q)] + [f"tau[{i + 1}]" for i in range(3)]
    return names


def _check_ctl(r, out, rr, kind):
    for n in ("tau_ff", "theta_d", "thetad_d"):
        assert _rel(_stack(rr, n, 3)[1:], out[n][:-1]) <= REL, n
    if kind == "closed-loop":
        assert _rel(_stack(rr, "q", r.n_q), out["q"]) <= REL
        assert _rel(_stack(rr, "tau", 3)[1:], out["tau"][:-1]) <= REL


def test_feedforward_and_closed_loop_equal_simulate(ref, ctl_fmus):
    """One controller sample per communication step: outputs after doStep(t_k) are sample
    k (the feedforward's, one step later in the result), the plant's state at t_k+1. The
    desired tip from the inputs (use_builtin_manoeuvre = 0)."""
    r, res, kp, kd = ref
    tr, out, Ts = res.traj, res.out, 1e-3
    K = len(tr.t)
    sig = _signal([("p_d", tr.p), ("pd_d", tr.pd), ("pdd_d", tr.pdd)], Ts)
    for kind in ("feedforward", "closed-loop"):
        path = str(ctl_fmus[kind, 2])
        assert validate_fmu(path) == []
        rr = fmpy.simulate_fmu(path, fmi_type="CoSimulation", stop_time=(K - 1) * Ts,
                               output_interval=Ts, input=sig, output=_ctl_names(r, kind),
                               start_values={"use_builtin_manoeuvre": 0})
        _check_ctl(r, out, rr, kind)


@pytest.mark.parametrize("ver", [2, 3])
def test_builtin_manoeuvre_needs_no_inputs(ref, ctl_fmus, ver):
    """The manoeuvre built into the FMU: FMPy with no input signal and the model
    description's default experiment (stop time = the manoeuvre's end) reproduces
    `modelgen simulate` sample by sample; the inputs are ignored (zero here)."""
    r, res, _, _ = ref
    out, Ts = res.out, 1e-3
    K = len(res.traj.t)
    for kind in ("feedforward", "closed-loop"):
        path = str(ctl_fmus[kind, ver])
        assert validate_fmu(path) == []
        md = fmpy.read_model_description(path)
        assert float(md.defaultExperiment.stopTime) == pytest.approx((K - 1) * Ts, rel=1e-12)
        rr = fmpy.simulate_fmu(path, fmi_type="CoSimulation", output_interval=Ts,
                               output=_ctl_names(r, kind))
        assert len(rr) == K
        _check_ctl(r, out, rr, kind)
    # without the table: a different (here: zero-input) run, so the check can fail
    rr = fmpy.simulate_fmu(str(ctl_fmus["closed-loop", ver]), fmi_type="CoSimulation",
                           output_interval=Ts, output=_ctl_names(r, "closed-loop"),
                           start_values={"use_builtin_manoeuvre": 0}, stop_time=0.1)
    assert _rel(_stack(rr, "tau_ff", 3)[1:], out["tau_ff"][:len(rr) - 1]) > 1e-3


def test_rigid_urdf_plant_equals_mg_ctl(tmp_path):
    """dd-arm: the torques of mg_ctl's computed-torque loop fed to the plant FMU give
    mg_ctl's plant states (the same RK4 sub-steps); model exchange with CVode agrees to
    the RK4 plant's error."""
    from modelgen.studies import control
    arm = urdf.load("dd-arm")
    res = control.simulate(arm, "ct")
    out, Ts = res.out, res.Ts
    K = 400
    info = fmu.build(arm, "plant", tmp_path / "dd3.fmu", 3, theta0=list(res.traj.q[0]))
    assert validate_fmu(str(info["path"])) == []
    rr = fmpy.simulate_fmu(str(info["path"]), fmi_type="CoSimulation", stop_time=(K - 1) * Ts,
                           output_interval=Ts, input=_signal([("tau", out["tau"][:K])], Ts),
                           output=[f"theta[{i + 1}]" for i in range(3)] +
                           [f"thetad[{i + 1}]" for i in range(3)])
    assert _rel(_stack(rr, "theta", 3), out["q"][:K]) <= REL
    assert _rel(_stack(rr, "thetad", 3), out["qd"][:K]) <= REL


def test_source_fmu_built_by_fmpy_gives_the_same_results(ref, plant_fmus, tmp_path):
    """Second importer: FMPy's CMake build of the FMU's sources (its own CMakeLists, not
    ours) replaces the binary; the co-simulation results are unchanged."""
    if not shutil.which("cmake"):
        pytest.skip("cmake not available")
    from fmpy.build import build_platform_binary
    r, res, _, _ = ref
    src = plant_fmus[2]["path"]
    d = tmp_path / "unz"
    with zipfile.ZipFile(src) as z:
        z.extractall(d)
    so = d / "binaries" / "linux64" / f"{plant_fmus[2]['identifier']}.so"
    so.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(d, tmp_path / "build")
    assert so.is_file()
    Ts, K = 1e-3, 500
    tau = res.out["tau"][:K]
    rr = fmpy.simulate_fmu(str(d), fmi_type="CoSimulation", stop_time=(K - 1) * Ts,
                           output_interval=Ts, input=_signal([("tau", tau)], Ts),
                           output=[f"q[{i + 1}]" for i in range(r.n_q)])
    assert _rel(_stack(rr, "q", r.n_q), res.out["q"][:K]) <= REL


def test_errors_are_fmi_errors_with_a_message(plant_fmus):
    """NaN input, out-of-order call, bad parameter, bad step: fmi2Error and a log line
    naming the problem; the instance stays usable after a refused set."""
    import ctypes
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2StepFinishedTYPE)
    from fmpy import calloc, free
    from fmpy.logging import addLoggerProxy
    path = str(plant_fmus[2]["path"])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    msgs = []

    def log(env, name, status, cat, msg):
        msgs.append(msg.decode())
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.stepFinished = fmi2StepFinishedTYPE()
    addLoggerProxy(ctypes.byref(cb))    # formats the variadic logger's message
    # FMPy's proxy keeps the Python logger in one global of its C library, for every
    # FMU: keep this one alive, or a later error logged through FMPy's default callbacks
    # would call a freed ctypes thunk (a segmentation fault)
    _KEEP_ALIVE.append(cb)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")
    s.instantiate(callbacks=cb)
    cases = [(lambda: s.doStep(0.0, 1e-3), "not allowed in instantiated")]
    for call, text in cases:
        with pytest.raises(FMICallException):
            call()
        assert text in msgs[-1]
    s.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException):
        s.setReal([vr["Ts"]], [-1.0])
    assert "Ts = -1" in msgs[-1] and "outside" in msgs[-1]
    s.enterInitializationMode()
    s.exitInitializationMode()
    for call, text in ((lambda: s.setReal([vr["tau[1]"]], [float("nan")]), "tau[1] = nan"),
                       (lambda: s.setReal([vr["theta0[1]"]], [0.0]), "fixed parameter"),
                       (lambda: s.setReal([vr["p[1]"]], [0.0]), "an output"),
                       (lambda: s.doStep(0.0, 1.5e-3), "multiple of Ts"),
                       (lambda: s.doStep(1.0, 1e-3), "not the FMU's time")):
        with pytest.raises(FMICallException):
            call()
        assert text in msgs[-1], msgs[-1]
    s.setReal([vr["tau[1]"]], [0.1])
    s.doStep(0.0, 2e-3)                             # two periods in one step
    assert s.getReal([vr["time"]])[0] == pytest.approx(2e-3, rel=1e-12)
    # round-off: a remainder far below Ts is a no-op (OK, outputs unchanged), a step
    # ending on a sample within 1e-9 of max(Ts, |t|) is whole; 1e-6 off is refused
    y = s.getReal([vr["p[1]"], vr["q[4]"]])
    s.doStep(2e-3, 1.6e-16)
    assert s.getReal([vr["p[1]"], vr["q[4]"]]) == y
    assert s.getReal([vr["time"]])[0] == pytest.approx(2e-3, rel=1e-12)
    s.doStep(2e-3 + 1.6e-16, 1e-3 * (1 + 5e-10))
    assert s.getReal([vr["time"]])[0] == pytest.approx(3e-3, rel=1e-12)
    assert s.getReal([vr["q[4]"]]) != y[1:]
    with pytest.raises(FMICallException):
        s.doStep(3e-3, 1e-3 * (1 + 1e-6))
    assert "multiple of Ts" in msgs[-1]
    s.terminate()
    s.freeInstance()


SAN = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-g", "-O1",
       "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]


@pytest.fixture(scope="module")
def objcache(tmp_path_factory):
    """Sanitized objects of the FMU sources that do not include mg_fmu_config.h (the
    model, the runtimes, the FMI front ends), shared by the FMUs of one model: keyed by
    the source and every header but the configuration, so a changed file recompiles."""
    return tmp_path_factory.mktemp("obj"), {}


def _sanitized_harness(fmu_path, ver, objcache, tmp_path):
    import hashlib
    from concurrent.futures import ThreadPoolExecutor
    from pathlib import Path
    cache_dir, cache = objcache
    d = tmp_path / f"unz-{Path(fmu_path).stem}"
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(d)
    src = d / "sources"
    hdr = hashlib.sha256(b"".join(h.name.encode() + h.read_bytes()
                                  for h in sorted(src.glob("*.h"))
                                  if h.name != "mg_fmu_config.h")).hexdigest()
    harness = Path(__file__).parent / "c" / f"fmu_fuzz_fmi{ver}.c"
    own, jobs, objs = [str(harness)], [], []
    for c in sorted(src.glob("*.c")):
        if b"mg_fmu_config.h" in c.read_bytes():
            own.append(str(c))
            continue
        key = hashlib.sha256(hdr.encode() + c.read_bytes()).hexdigest()[:24]
        o = cache_dir / f"{c.stem}-{key}.o"
        objs.append(str(o))
        if key not in cache:
            cache[key] = o
            jobs.append([compiler(), *SAN, "-c", "-I", str(src), str(c), "-o", str(o)])
    with ThreadPoolExecutor(2) as ex:
        rs = list(ex.map(lambda cmd: subprocess.run(cmd, capture_output=True, text=True), jobs))
    exe = tmp_path / f"fuzz-{Path(fmu_path).stem}"
    rs.append(subprocess.run([compiler(), *SAN, "-I", str(src), *own, *objs, "-o", str(exe),
                              "-lm"], capture_output=True, text=True))
    for r in rs:
        if r.returncode and "sanitize" in r.stderr:
            pytest.skip("no sanitizer runtime: " + r.stderr[:200])
        assert r.returncode == 0, r.stderr
    return exe


def _fuzz(exe, iters, seeds):
    import os
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0")
    for seed in seeds:
        p = subprocess.run([str(exe), str(iters), str(seed)], capture_output=True, text=True,
                           timeout=120, env=env)
        assert p.returncode == 0, p.stdout + p.stderr
        counts = dict(zip(p.stdout.split()[::2], map(int, p.stdout.split()[1::2])))
        assert counts["ok"] > 100 and counts["error"] > 100   # both paths exercised
        assert counts["log"] >= counts["error"]               # every error was logged
        assert counts["fatal"] == 0 and counts["nonfinite"] == 0
        yield counts


@pytest.mark.parametrize("kind", ["plant", "feedforward", "closed-loop"])
def test_fuzz_fmi2_under_sanitizers(kind, plant_fmus, ctl_fmus, objcache, tmp_path):
    path = plant_fmus[2]["path"] if kind == "plant" else ctl_fmus[kind, 2]
    exe = _sanitized_harness(path, 2, objcache, tmp_path)
    for counts in _fuzz(exe, 6000, (1, 2, 3) if kind == "plant" else (1, 2)):
        assert counts["leaked"] == 0


@pytest.mark.parametrize("kind", ["plant", "feedforward", "closed-loop"])
def test_fuzz_fmi3_under_sanitizers(kind, plant_fmus, ctl_fmus, objcache, tmp_path):
    """The FMI 3 entry points (the plant's model exchange and co-simulation instances side
    by side): every fmi3Error and every refused instantiation logged an error message
    during that very call (silent 0); leaks are LeakSanitizer's."""
    path = plant_fmus[3]["path"] if kind == "plant" else ctl_fmus[kind, 3]
    exe = _sanitized_harness(path, 3, objcache, tmp_path)
    for counts in _fuzz(exe, 6000, (1, 2)):
        assert counts["silent"] == 0
        assert counts["errlog"] >= counts["error"]


def test_cli_refuses_bad_input_before_building(tmp_path, capsys):
    from modelgen.cli import main
    out = tmp_path / "x.fmu"
    assert main(["fmu", "dd-arm", "--kind", "closed-loop", "--out", str(out)]) == 2
    assert main(["fmu", "thesis-3dof", "--kind", "plant", "--mu", "0.5", "--out", str(out)]) == 2
    assert main(["fmu", "thesis-3dof", "--kind", "plant", "--out", str(tmp_path / "x.zip")]) == 2
    assert main(["fmu", "thesis-3dof", "--kind", "feedforward", "--mu", "2",
                 "--out", str(out)]) == 2
    assert main(["fmu", "thesis-3dof", "--kind", "closed-loop", "--ff", "optimal",
                 "--out", str(out)]) == 2
    assert main(["fmu", "thesis-3dof", "--kind", "plant", "--manoeuvre", "line",
                 "--builtin-manoeuvre", "--out", str(out)]) == 2
    assert main(["fmu", "thesis-3dof", "--kind", "closed-loop", "--builtin-manoeuvre",
                 "--out", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "--mu" in err and "--kind closed-loop" in err
    assert "--ff optimal: computed offline" in err and "no per-sample C step" in err
    assert err.count("--builtin-manoeuvre:") == 2


def test_fmu_help_lists_only_causal_parameters(capsys):
    """`modelgen fmu --help` offers the options of the parameters that are mg_ff_args
    fields of a method with a C row, and no offline-only ones (read from the registry);
    an offline option is refused by argparse (exit 2)."""
    from modelgen.cli import main
    from modelgen.native import feedforward as ffreg
    with pytest.raises(SystemExit):
        main(["fmu", "--help"])
    text = capsys.readouterr().out
    causal = [m for m in ffreg.METHODS.values() if m.c_names]
    offline = [m for m in ffreg.METHODS.values() if not m.c_names]
    assert offline, "the registry has no offline method: this test checks nothing"
    shown = {p.option for p in ffreg.PARAMS.values()
             if any(p.name in m.params for m in causal) and p.c_arg}
    hidden = {p.option for p in ffreg.PARAMS.values()} - shown
    assert hidden and shown
    opts = {w.rstrip(",") for w in text.split() if w.startswith("--")}
    assert shown <= opts
    assert not hidden & opts, hidden & opts
    for m in offline:          # the method itself is still named, with the refusal
        assert m.name in text
    for opt in sorted(hidden):
        with pytest.raises(SystemExit) as e:
            main(["fmu", "thesis-3dof", "--kind", "closed-loop", opt, "1", "--out", "x.fmu"])
        assert e.value.code == 2


@pytest.mark.parametrize("kind, extra, words", [
    ("plant", ["--tau-max", "5"], ["--tau-max", "--kind plant"]),
    ("plant", ["--model", "modal"], ["--model", "--kind plant"]),
    ("plant", ["--quantum", "0.001"], ["--quantum", "--kind plant"]),
    ("feedforward", ["--quantum", "0.001"], ["--quantum", "closed-loop only"]),
    ("feedforward", ["--tau-max", "5"], ["--tau-max", "closed-loop only"]),
    ("feedforward", ["--kd", "1", "1", "1"], ["--kd", "closed-loop only"]),
    ("closed-loop", ["--theta-star", "0", "0", "0"], ["--theta-star", "--model modal"]),
    ("feedforward", ["--theta-star", "0", "0", "0", "--model", "full"],
     ["--theta-star", "--model modal"]),
])
def test_options_of_another_kind_refused(tmp_path, capsys, kind, extra, words):
    """An option the kind does not use is refused (exit 2) with the reason, before any
    compiling; nothing is written."""
    from modelgen.cli import main
    out = tmp_path / "x.fmu"
    assert main(["fmu", "thesis-3dof", "--kind", kind, "--out", str(out)] + extra) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (w, err)
    assert list(tmp_path.iterdir()) == []


def test_missing_out_folder_refused_before_compiling(tmp_path, capsys, monkeypatch):
    from modelgen.cli import main
    from modelgen.fmi import fmu as fmu_mod

    def no_build(*a, **k):
        raise AssertionError("built although --out's folder is missing")

    monkeypatch.setattr(fmu_mod, "build", no_build)
    out = tmp_path / "nonexist" / "p.fmu"
    assert main(["fmu", "single-link", "--kind", "plant", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out {out}" in err and "does not exist" in err and ".part" not in err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ other importers' habits

DRIVER = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-g"]


def _driver(fmu_path, ver, tmp_path, outputs, inputs=(), rows=None, state=True, lag=7,
            san=False, dd=None):
    """Run tests/c/fmu_driver.c (an OMSimulator-like master of our own on the FMI C API)
    on the FMU's binary, or with san on the FMU's sources built with ASan/UBSan; returns
    the times and outputs of instance A's first run and the driver's summary."""
    import os
    from pathlib import Path
    md = fmpy.read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = tmp_path / f"drv-{Path(fmu_path).stem}"
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(d)
    ident = md.coSimulation.modelIdentifier
    src = d / "sources"
    flags = DRIVER + (SAN if san else ["-O1"])
    lib = d / "binaries" / fmu.PLATFORM[ver] / f"{ident}.so"
    if san:
        lib = d / "san.so"
        r = subprocess.run([compiler(), *SAN, "-fPIC", "-shared", "-I", str(src), "-o", str(lib),
                            *map(str, sorted(src.glob("*.c"))), "-lm"],
                           capture_output=True, text=True)
        if r.returncode and "sanitize" in r.stderr:
            pytest.skip("no sanitizer runtime: " + r.stderr[:200])
        assert r.returncode == 0, r.stderr
    exe = d / "driver"
    r = subprocess.run([compiler(), *flags, *(["-DMG_FMI3"] if ver == 3 else []), "-I", str(src),
                        str(Path(__file__).parent / "c" / "fmu_driver.c"), "-o", str(exe),
                        "-ldl", "-lm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    Ts = float(md.defaultExperiment.stepSize)
    stop = float(md.defaultExperiment.stopTime)
    token = md.guid if ver == 2 else md.instantiationToken
    rows = np.zeros((0, len(inputs))) if rows is None else np.asarray(rows)
    plan = [f"lib {lib}", f"token {token}", f"Ts {Ts!r}", f"stop {stop!r}",
            f"state {int(state)}", f"lag {lag}",
            f"out {len(outputs)} " + " ".join(str(vr[n]) for n in outputs),
            f"in {len(inputs)} " + " ".join(str(vr[n]) for n in inputs)]
    if dd:
        plan.append(f"dd {len(dd[0])} " + " ".join(str(vr[n]) for n in dd[0]) +
                    f" {len(dd[1])} " + " ".join(str(vr[n]) for n in dd[1]))
    plan.append(f"rows {len(rows)}")
    plan += [" ".join(repr(float(x)) for x in row) for row in rows] + ["end", ""]
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0")
    p = subprocess.run([str(exe)], input="\n".join(plan), capture_output=True, text=True,
                       timeout=300, env=env)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
    a = np.array([[float(x) for x in ln.split()[1:]] for ln in p.stdout.splitlines()
                  if ln.startswith("A ")])
    last = p.stdout.splitlines()[-1].split()
    summary = dict(zip(last[1::2], map(int, last[2::2])))
    rem = [float(ln.split()[1]) for ln in p.stdout.splitlines() if ln.startswith("remainder")]
    D = np.array([[float(x) for x in ln.split()[2:]] for ln in p.stdout.splitlines()
                  if ln.startswith("D ")]).T
    return (a[:, 0], a[:, 1:], summary, rem, Ts) + ((D,) if dd else ())


@pytest.mark.parametrize("ver", [2, 3])
def test_driver_sums_steps_and_ends_with_the_remainder(ref, ctl_fmus, tmp_path, ver):
    """An OMSimulator-like master (our C driver: dlopen, steps of Ts summed in floating
    point, the last step the remainder 2.5 - sum, two instances side by side, reset and
    re-initialisation, FMU state set back and deserialised into the other instance) on the
    closed-loop FMU with its built-in line manoeuvre: every status OK, the remainder step
    (~1.6e-13 s) a no-op with the outputs unchanged, and the outputs over the whole
    manoeuvre equal to `modelgen simulate`'s (relative 1e-9)."""
    r, res, _, _ = ref
    out = res.out
    K = len(res.traj.t)
    names = _ctl_names(r, "closed-loop")
    t, y, summ, rem, Ts = _driver(ctl_fmus["closed-loop", ver], ver, tmp_path, names)
    # one remainder step in each of the five runs (A, B, the rerun, the two restored halves)
    assert summ["remainders"] == 1 and len(rem) == 5 and 0 < rem[0] < 1e-9 * Ts
    assert summ["steps"] == K and len(t) == K + 1          # 2500 periods and the remainder
    assert summ["compared"] >= 3 * K * len(names)          # B, the rerun, the restored halves
    assert t[-1] == (K - 1) * Ts
    assert np.array_equal(y[-1], y[-2])                     # the remainder changed nothing
    col = {n: i for i, n in enumerate(names)}

    def block(n, m):
        return y[:K, [col[f"{n}[{i + 1}]"] for i in range(m)]]
    assert _rel(block("q", r.n_q), out["q"]) <= REL
    for n in ("tau_ff", "theta_d", "thetad_d", "tau"):
        assert _rel(block(n, 3)[1:], out[n][:-1]) <= REL, n


def test_driver_plant_with_inputs_under_sanitizers(ref, plant_fmus, tmp_path):
    """The same master on the FMI 3 plant built from its sources with ASan/UBSan, fed the
    torques of `modelgen simulate` (sample k's torque held over [t_k, t_k+1)): the states
    equal the simulation's (relative 1e-9), the remainder step is a no-op, and the FMU
    state moved into the other instance (its pointers relocated) runs clean."""
    r, res, _, _ = ref
    out = res.out
    K = 1008       # the first length >= 600 whose summed steps fall short of (K - 1) Ts
    tt, n = 0.0, 0
    while tt < (K - 1) * 1e-3:
        tt += min(1e-3, (K - 1) * 1e-3 - tt)
        n += 1
    assert n == K                                           # K - 1 periods and a remainder
    path = tmp_path / "plant3.fmu"
    fmu.build(r, "plant", path, 3, theta0=list(res.theta0), stop=(K - 1) * 1e-3)
    names = [f"q[{i + 1}]" for i in range(r.n_q)] + [f"p[{i + 1}]" for i in range(r.n_out)]
    qd = [f"qd[{i + 1}]" for i in range(r.n_q)]
    taus = ["tau[1]", "tau[2]", "tau[3]"]
    unk = [f"der(qd[{i + 1}])" for i in range(r.n_q)] + [f"p[{i + 1}]" for i in range(r.n_out)]
    kn = names[:r.n_q] + qd + taus
    t, y, summ, rem, Ts, D = _driver(path, 3, tmp_path, names + qd, inputs=taus,
                                     rows=out["tau"][:K], san=True, dd=(unk, kn))
    assert summ["steps"] == K and summ["remainders"] == 1
    assert _rel(y[:K, :r.n_q], out["q"][:K]) <= REL
    assert _rel(y[:K, r.n_q:r.n_q + r.n_out], out["p_tip"][:K]) <= REL
    assert np.array_equal(y[-1], y[-2])
    # the directional derivatives the driver got at the end of A's run (through the C API)
    # equal FMPy's of a model-exchange instance at the same states and the last torque
    import ctypes
    m, md, vr = _low_level(path, 3, 1, "me")
    _init(m, 3)
    m.enterContinuousTimeMode()
    x = [float(v) for v in y[-1, :r.n_q]] + [float(v) for v in y[-1, r.n_q + r.n_out:]]
    m.setContinuousStates((ctypes.c_double * len(x))(*x), len(x))
    m.setFloat64([vr[n] for n in taus], [float(v) for v in out["tau"][K - 1]])
    ref_D = np.array([m.getDirectionalDerivative([vr[n] for n in unk], [vr[n] for n in kn],
                                                 list(e)) for e in np.eye(len(kn))]).T
    assert D.shape == (len(unk), len(kn)) and np.array_equal(D, ref_D)
    assert np.abs(D).max() > 0
    m.terminate()
    m.freeInstance()


def _low_level(path, ver, me, name="x"):
    """An FMPy low-level instance (model exchange or co-simulation) and the variables."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, FMU2Slave
    from fmpy.fmi3 import FMU3Model, FMU3Slave
    md = read_model_description(str(path))
    ident = (md.modelExchange if me else md.coSimulation).modelIdentifier
    cls = {(2, 1): FMU2Model, (2, 0): FMU2Slave, (3, 1): FMU3Model, (3, 0): FMU3Slave}[ver, me]
    m = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=ident,
            instanceName=name)
    m.instantiate()
    return m, md, {v.name: v.valueReference for v in md.modelVariables}


def _init(m, ver, sets=()):
    if ver == 2:
        m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    for vr, val in sets:
        (m.setReal if ver == 2 else m.setFloat64)([vr], [val])
    m.exitInitializationMode()


def _me_jacobians(path, ver, sets, h=1e-4, seed=0):
    """The FMU's directional derivatives (every unit seed of the states q, qd and inputs
    tau; unknowns der(.) and the outputs) at a random state and input, and the reference:
    Richardson-extrapolated central differences of the FMU's own derivatives and outputs
    (the mass, bias and Cholesky path of mg_fmu.c, not fd_derivs)."""
    import ctypes
    m, md, vr = _low_level(path, ver, 1)
    _init(m, ver, sets)
    m.enterContinuousTimeMode()
    get = m.getReal if ver == 2 else m.getFloat64
    put = m.setReal if ver == 2 else m.setFloat64
    states = [v.valueReference for v in md.modelVariables if v.name.startswith(("q[", "qd["))]
    taus = [v.valueReference for v in md.modelVariables if v.name.startswith("tau[")]
    unk = [v.valueReference for v in md.modelVariables
           if v.name.startswith("der(") or v.causality == "output"]
    nx = len(states)
    rng = np.random.default_rng(seed)
    z0 = np.concatenate([rng.uniform(-0.5, 0.5, nx), rng.uniform(-1, 1, len(taus))])

    def F(z):
        m.setContinuousStates((ctypes.c_double * nx)(*z[:nx]), nx)
        put(taus, list(z[nx:]))
        return np.array(get(unk))
    F(z0)
    J = np.array([m.getDirectionalDerivative(unk, states + taus, list(e))
                  for e in np.eye(len(z0))]).T
    seedv = rng.uniform(-1, 1, len(z0))       # a general direction: J seed
    Js = np.array(m.getDirectionalDerivative(unk, states + taus, list(seedv)))
    R = np.zeros_like(J)
    for j in range(len(z0)):
        def cd(hh):
            e = np.zeros(len(z0))
            e[j] = hh
            return (F(z0 + e) - F(z0 - e)) / (2 * hh)
        R[:, j] = (4 * cd(h / 2) - cd(h)) / 3
    m.terminate()
    m.freeInstance()
    return J, Js, seedv, R


@pytest.mark.parametrize("ver, dscale", [(2, 1.0), (3, 2.5)])
def test_directional_derivatives_of_the_planar_plant(plant_fmus, ver, dscale):
    """providesDirectionalDerivative: fd_derivs' Jacobians (combined at qd and -qd for a
    damping_scale != 1) and the tip Jacobian, through FMPy's low-level API, against
    central differences of the FMU's derivatives and outputs. Richardson with h = 1e-4:
    truncation ~h^4 |f^(5)| and rounding ~eps |f| / h (|f| ~ 2e6 for der(qd)) give a
    measured 3e-10 of max |J|; the damping scale moves J by 9e-3 of max |J|."""
    path = plant_fmus[ver]["path"]
    md = fmpy.read_model_description(str(path))
    caps = md.modelExchange
    assert caps.canGetAndSetFMUstate and caps.canSerializeFMUstate
    if ver == 2:
        assert caps.providesDirectionalDerivative
    else:   # FMPy does not read FMI 3's attribute
        with zipfile.ZipFile(path) as z:
            assert b'providesDirectionalDerivatives="true"' in z.read("modelDescription.xml")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    J, Js, seedv, R = _me_jacobians(path, ver, [(vr["damping_scale"], dscale)])
    scale = np.abs(R).max()
    assert np.abs(J - R).max() <= 1e-8 * scale
    assert np.abs(Js - J @ seedv).max() <= 1e-12 * scale
    if dscale != 1.0:
        J1, _, _, _ = _me_jacobians(path, ver, [])
        assert np.abs(J1 - J).max() > 1e-4 * scale      # the scale is in the Jacobian


def test_directional_derivatives_of_the_urdf_plant_and_in_co_simulation(tmp_path):
    """dd-arm (FMI 3): der(qd) from the rigid fd_derivs, p and R from the 6 x n Jacobian
    (dR = [J_w dq]x R) against central differences (measured 2e-12 of max |J|); a
    co-simulation instance after 50 steps gives the model-exchange instance's derivatives
    at the same states and inputs bit for bit; mass_scale != 1 is refused with the reason."""
    from fmpy.fmi1 import FMICallException
    arm = urdf.load("dd-arm")
    path = tmp_path / "dd.fmu"
    fmu.build(arm, "plant", path, 3, theta0=[0.3, -0.4, 0.5])
    J, Js, seedv, R = _me_jacobians(path, 3, [])
    assert np.abs(J - R).max() <= 1e-8 * np.abs(R).max()
    cs, md, vr = _low_level(path, 3, 0, "cs")
    _init(cs, 3)
    taus = [vr[f"tau[{i + 1}]"] for i in range(3)]
    cs.setFloat64(taus, [0.5, -0.2, 0.1])
    for k in range(50):
        cs.doStep(k * 2e-3, 2e-3)
    states = [v.valueReference for v in md.modelVariables if v.name.startswith(("q[", "qd["))]
    unk = [v.valueReference for v in md.modelVariables
           if v.name.startswith("der(") or v.causality == "output"]
    x = cs.getFloat64(states)
    d_cs = cs.getDirectionalDerivative(unk, states + taus, list(seedv))
    me, _, _ = _low_level(path, 3, 1, "me")
    _init(me, 3)
    me.enterContinuousTimeMode()
    import ctypes
    me.setContinuousStates((ctypes.c_double * len(x))(*x), len(x))
    me.setFloat64(taus, [0.5, -0.2, 0.1])
    assert me.getDirectionalDerivative(unk, states + taus, list(seedv)) == d_cs
    cs.setFloat64([vr["mass_scale[1]"]], [2.0])
    with pytest.raises(FMICallException):
        cs.getDirectionalDerivative(unk, states, [1.0] * len(states))
    for m in (cs, me):
        m.terminate()
        m.freeInstance()


@pytest.mark.parametrize("ver", [2, 3])
def test_fmu_state_get_set_serialise_through_fmpy(ref, ctl_fmus, ver):
    """canGetAndSetFMUstate / canSerializeFMUstate through FMPy's low-level API on the
    closed loop (built-in manoeuvre): state taken at step 300, 300 more steps, state set
    back and the same 300 steps again bit for bit; serialised, deserialised into a second
    instance, which then gives the same 300 steps; a damaged byte is refused (checksum)."""
    from fmpy.fmi1 import FMICallException
    r, res, _, _ = ref
    path = ctl_fmus["closed-loop", ver]
    md = fmpy.read_model_description(str(path))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    a, _, vr = _low_level(path, ver, 0, "a")
    b, _, _ = _low_level(path, ver, 0, "b")
    _init(a, ver)
    _init(b, ver)
    get = a.getReal if ver == 2 else a.getFloat64
    outs = [vr[n] for n in _ctl_names(r, "closed-loop")]
    Ts = 1e-3
    for k in range(300):
        a.doStep(k * Ts, Ts)
    st = a.getFMUstate() if ver == 2 else a.getFMUState()

    def run(inst, k0):
        g = inst.getReal if ver == 2 else inst.getFloat64
        rows = []
        for k in range(k0, k0 + 300):
            inst.doStep(k * Ts, Ts)
            rows.append(g(outs))
        return np.array(rows)
    first = run(a, 300)
    assert _rel(first[:, :3], res.out["tau_ff"][300:600]) <= REL
    (a.setFMUstate if ver == 2 else a.setFMUState)(st)
    assert get([0]) == [300 * Ts]
    assert np.array_equal(run(a, 300), first)
    blob = (a.serializeFMUstate if ver == 2 else a.serializeFMUState)(st)
    (a.freeFMUstate if ver == 2 else a.freeFMUState)(st)
    deser = b.deSerializeFMUstate if ver == 2 else b.deserializeFMUState
    st_b = deser(blob)
    (b.setFMUstate if ver == 2 else b.setFMUState)(st_b)
    assert np.array_equal(run(b, 300), first)
    bad = bytearray(blob)
    bad[len(bad) // 2] ^= 0x10
    with pytest.raises(FMICallException):
        deser(bytes(bad))
    for m in (a, b):
        m.terminate()
        m.freeInstance()


def test_every_real_has_a_unit_and_every_variable_a_description(plant_fmus, ctl_fmus, ref):
    """Units on every Real (elastic coordinates m.kg(1/2), their rates and der(.), the
    dimensionless scales and mu, zeta "1"), descriptions on every variable, the closed
    loop's q and qd with the plant's units, no min below 1e-9 (was 5e-324)."""
    r = ref[0]
    units = {}
    for path in [plant_fmus[2]["path"], plant_fmus[3]["path"], *ctl_fmus.values()]:
        md = fmpy.read_model_description(str(path))
        for v in md.modelVariables:
            assert v.description, (path, v.name)
            if v.type in ("Real", "Float64"):
                assert v.unit, (path, v.name)
                units.setdefault(v.name, set()).add(v.unit)
            if v.min is not None:
                assert float(v.min) == 0 or abs(float(v.min)) >= 1e-9, (v.name, v.min)
    N = r.n_joints
    assert units[f"q[{N + 1}]"] == {"m.kg(1/2)"} and units[f"qd[{N + 1}]"] == {"m.kg(1/2)/s"}
    assert units[f"der(qd[{N + 1}])"] == {"m.kg(1/2)/s2"} and units["q[1]"] == {"rad"}
    for n in ("damping_scale", "mu", "zeta"):
        assert units[n] == {"1"}, n


def test_unconnected_fmus_hold_still_under_fmpy_defaults(tmp_path, ref):
    """FMPy's simulate_fmu with every default (no inputs, the default experiment) on
    feedforward and closed-loop FMUs built without --theta0 or --manoeuvre: theta0 is the
    line manoeuvre's IK start (CLI) or fmu.regular_theta0 (fmu.build), the desired-tip
    inputs start at the tip there, and the arm holds still: torques 0, angles theta0 (the
    old start theta0 = 0, p_d = 0 failed at t = 0 with a singular matrix)."""
    from modelgen.cli import main
    from modelgen.planar import kinematics
    from modelgen.studies import manoeuvres
    r = ref[0]
    line = manoeuvres.get("line", r)
    th_line = kinematics.ik(r, line.p[0], branch=getattr(line, "branch", 1.0))
    cases = []
    for kind, ver in (("feedforward", 2), ("closed-loop", 3)):
        path = tmp_path / f"{kind}{ver}.fmu"
        assert main(["fmu", "thesis-3dof", "--kind", kind, "--fmi", str(ver),
                     "--out", str(path)]) == 0
        cases.append((path, th_line, line.p[0]))
    path = tmp_path / "regular.fmu"
    fmu.build(r, "closed-loop", path, 2, kp=[100.0] * 3, kd=[5.0] * 3)
    cases.append((path, np.array(fmu.regular_theta0(3)), None))
    for path, th0, p_start in cases:
        md = fmpy.read_model_description(str(path))
        start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
        assert [start[f"theta0[{i + 1}]"] for i in range(3)] == pytest.approx(th0, abs=1e-12)
        rr = fmpy.simulate_fmu(str(path))
        assert rr["time"][-1] == pytest.approx(1.0)
        tau = _stack(rr, "tau_ff", 3)
        assert np.abs(tau).max() <= 1e-12
        th = _stack(rr, "theta" if "theta[1]" in rr.dtype.names else "theta_d", 3)
        assert np.abs(th - th0).max() <= 1e-12
        if p_start is not None:      # the tip at the IK start is the manoeuvre's start
            p0 = [start[f"p_d[{j + 1}]"] for j in range(3)]
            assert np.abs(np.array(p0) - p_start).max() <= 1e-9
        assert all(start[f"{n}[{j + 1}]"] == 0.0 for n in ("pd_d", "pdd_d") for j in range(3))


def test_libcosim_runs_the_closed_loop_to_the_end(ref, ctl_fmus):
    """A second importer from the registry: libcosim (libcosimpy, the Open Simulation
    Platform's co-simulation library on FMI Library; integer-nanosecond time) runs the
    FMI 2 closed loop with its built-in line manoeuvre to 2.5 s; its time series of the
    plant state q and the torques equal `modelgen simulate`'s (relative 1e-9; the
    controller outputs one period later, as in FMPy)."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    r, res, _, _ = ref
    out = res.out
    path = str(ctl_fmus["closed-loop", 2])
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ex = CosimExecution.from_step_size(step_size=1_000_000)          # 1 ms in ns
    i = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=path, instance_name="loop"))
    obs = CosimObserver.create_time_series(buffer_size=5000)
    ex.add_observer(observer=obs)
    names = [f"q[{k + 1}]" for k in range(r.n_q)] + ["tau_ff[1]", "tau_ff[2]", "tau_ff[3]",
                                                    "tau[1]", "tau[2]", "tau[3]"]
    for n in names:
        obs.start_time_series(i, vr[n], CosimVariableType.REAL)
    assert ex.simulate_until(target_time=2_500_000_000)
    assert ex.status().current_time == 2_500_000_000
    series = {}
    for n in names:
        t, _, y = obs.time_series_real_samples(i, vr[n], from_step=0, sample_count=5000)
        series[n] = np.array(y)
    K = len(series["q[1]"])
    assert K >= 2500 and np.array_equal(np.array(t[:3]), [0, 1_000_000, 2_000_000])
    q = np.stack([series[f"q[{k + 1}]"] for k in range(r.n_q)], 1)
    assert _rel(q, out["q"][:K]) <= REL
    for n in ("tau_ff", "tau"):
        y = np.stack([series[f"{n}[{k + 1}]"] for k in range(3)], 1)
        assert _rel(y[1:], out[n][:K - 1]) <= REL, n


@pytest.mark.parametrize("ver", [2, 3])
def test_gravity_plant_starts_at_rest_in_the_equilibrium(tmp_path, capsys, ver):
    """vertical-2link ([gravity]): the plant FMU (built by the CLI at theta0) starts in the
    static equilibrium `modelgen equilibrium --json` gives (q, and the torque inputs' start
    values are its holding torques), and under those torques it stays there, in model
    exchange (FMPy's CVode, rtol 1e-10) and in co-simulation. Tolerances: the C Newton
    (mg_equil.h, |F| <= (n_q + 16) eps S) and the Python one (|F| <= 1e-12 of the load)
    each leave q_e within their residual / the smallest stiffness eigenvalue of the
    solution; at rest the integrator's error is relative to |q| (CVode's rtol, the ROS34PW2
    plant's round-off), and the sag itself (mm) is 10^5 times larger than either."""
    import json
    from modelgen.cli import main
    from modelgen.planar.equilibrium import equilibrium, stiffness_at
    th0 = [-0.5, 0.8]
    assert main(["equilibrium", "vertical-2link", "--config", *map(str, th0), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    r = spec.load("vertical-2link")
    N, nq = r.n_joints, r.n_q
    q_js, tau_js, p_js = (np.array(js[k]) for k in ("q", "tau", "output"))
    eq = equilibrium(r, th0)
    assert np.abs(eq.q - q_js).max() == 0.0     # the CLI prints the Python solution
    H = stiffness_at(r, eq.q)[N:, N:]
    S = np.abs(H @ eq.q[N:]).max()              # the size of the terms that cancel
    tol_q = 2 * (1e-12 + (nq + 16) * np.finfo(float).eps) * S / eq.min_stiffness
    path = tmp_path / f"v2plant{ver}.fmu"
    assert main(["fmu", "vertical-2link", "--kind", "plant", "--fmi", str(ver),
                 "--theta0", *map(str, th0), "--out", str(path)]) == 0
    capsys.readouterr()
    md = fmpy.read_model_description(str(path))
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    assert [start[f"tau[{i + 1}]"] for i in range(N)] == pytest.approx(tau_js, rel=1e-14)
    names = [f"q[{i + 1}]" for i in range(nq)] + [f"p[{j + 1}]" for j in range(r.n_out)]
    sag = np.abs(q_js[N:]).max()
    assert sag > 1e5 * tol_q                     # the old start q_e = 0 fails by far
    for kind, extra in (("ModelExchange", dict(solver="CVode", relative_tolerance=1e-10)),
                        ("CoSimulation", {})):
        rr = fmpy.simulate_fmu(str(path), fmi_type=kind, stop_time=0.5, output_interval=1e-3,
                               output=names, **extra)
        q = _stack(rr, "q", nq)
        p = _stack(rr, "p", r.n_out)
        assert np.abs(q[0] - q_js).max() <= tol_q, kind
        assert np.abs(p[0] - p_js).max() <= tol_q * 10, kind
        # held at its holding torques it stays at rest: within the integration tolerance
        tol_t = 1e-10 * 10 * np.abs(q_js).max() + tol_q
        assert np.abs(q - q_js).max() <= tol_t, (kind, np.abs(q - q_js).max(), tol_t)
        assert np.abs(p - p_js).max() <= 10 * tol_t, kind


def test_xml_templates_escape_every_value():
    """The XML templates pass every value through one rule (fmu.xml_escape): an identifier
    and file names holding markup and quotes come back unchanged from an XML parser, and
    the manoeuvre name in the C header's comment cannot close the comment."""
    import xml.etree.ElementTree as ET
    ident, names = 'a<b>&"c\'', ["x&y.c", 'q"\n.c']
    root = ET.fromstring(fmu.build_description(ident, names))
    assert root.find("BuildConfiguration").get("modelIdentifier") == ident
    assert [e.get("name") for e in root.iter("SourceFile")] == names
    r = spec.load("single-link")
    mi = fmu.ModelInfo.of(r)
    man = fmu.Manoeuvre.of("x */ y", [[0.0] * mi.nout], [[0.0] * mi.nout],
                           [[0.0] * mi.nout], mi.nout)
    b = fmu.variables(mi, "feedforward", dict(
        theta0=[0.0] * mi.N, p_start=[0.0] * mi.nout, tau_start=None, theta_star=None,
        Ts=1e-3, nsub=0, kp=None, kd=None, tau_max=0.0, quantum=0.0, damping_scale=1.0,
        mass_scale=None, ff="modified-tip", model="full",
        params=fmu.ffreg.resolve("modified-tip", {}, "full"), manoeuvre=man))
    h = fmu.config_header(mi, "feedforward", b, "i", "t")
    assert "manoeuvre x * / y:" in h and h.count("*/") == h.count("/*")
    md = ET.fromstring(fmu.model_description(mi, "feedforward", b, 3, "i", "t", names, 1.0))
    assert md.get("instantiationToken") == "t"
    assert {v.get("name") for v in md.find("ModelVariables")} == {v.name for v in b.vars}
