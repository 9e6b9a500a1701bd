"""Cross-compile a feedforward manoeuvre for an embedded target, run it under QEMU and
compare it with the x86-64 double run.

Targets (TARGETS): Cortex-M4F in float (MPS2 AN386 under qemu-system-arm, semihosting),
Cortex-M7 in double (MPS2 AN500), aarch64 Linux (static, qemu-aarch64) in either, and the
host itself in float (x86-64, no emulator). The program (csrc.MAIN_C) runs the
feedforward step by step and then the whole closed loop (mg_simulate), and prints
tau_ff and the plant's tip per sample. Instructions per step come from a QEMU TCG plugin
(csrc.PLUGIN_C) that counts executed guest instructions and records the count at each
call of the program's mg_mark(), which it calls before every step.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from modelgen.embedded import csrc
from modelgen.emit import planar as emit_planar
from modelgen.native import feedforward as ffreg
from modelgen.native.build import STRICT
from modelgen.native.runtime import SOURCES, Runtime
from modelgen.planar import kinematics
from modelgen.resources import RUNTIME
from modelgen.studies import simulate as sim


class Unavailable(RuntimeError):
    """A toolchain or emulator the target needs is not installed."""


MG_E_PRECISION = 9      # runtime_c/mg_status.h


class Refused(RuntimeError):
    """The method refused at init in the target's real type (MG_E_PRECISION: the
    inner-outer inverse in float, runtime_c/mg_mtip.h)."""


_FLOAT_WARN = ["-Wdouble-promotion", "-Wfloat-conversion"]
_M_COMMON = ["-mthumb", "-mfloat-abi=hard", "-O2", "-ffunction-sections", "-fdata-sections",
             "--specs=rdimon.specs", "-nostartfiles", "-Wl,--gc-sections"]


@dataclass(frozen=True)
class Target:
    name: str
    real: str                 # "float" | "double"
    cc: str
    flags: tuple
    qemu: tuple | None        # emulator command before the program (None: run natively)
    bare: bool = False        # bare-metal Cortex-M (startup + linker script)
    note: str = ""

    def missing(self) -> list[str]:
        tools = [self.cc] + ([self.qemu[0]] if self.qemu else [])
        return [t for t in tools if shutil.which(t) is None]


TARGETS = {t.name: t for t in (
    Target("cortex-m4f", "float", "arm-none-eabi-gcc",
           ("-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", *_M_COMMON),
           ("qemu-system-arm", "-M", "mps2-an386"), True,
           "MPS2 AN386 (Cortex-M4, single-precision FPU), semihosting"),
    Target("cortex-m7", "double", "arm-none-eabi-gcc",
           ("-mcpu=cortex-m7", "-mfpu=fpv5-d16", *_M_COMMON),
           ("qemu-system-arm", "-M", "mps2-an500"), True,
           "MPS2 AN500 (Cortex-M7, double-precision FPU), semihosting"),
    Target("aarch64-float", "float", "aarch64-linux-gnu-gcc", ("-O2", "-static"),
           ("qemu-aarch64",), note="aarch64 Linux, static, qemu-user"),
    Target("aarch64-double", "double", "aarch64-linux-gnu-gcc", ("-O2", "-static"),
           ("qemu-aarch64",), note="aarch64 Linux, static, qemu-user"),
    Target("x86-64-float", "float", "cc", ("-O2",), None, note="the host, float"),
)}

APT_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-system-arm", "qemu-user",
                "gcc-aarch64-linux-gnu", "libc6-dev-arm64-cross")


@dataclass
class Case:
    """One manoeuvre: the robot, the C method, its arguments and the samples."""
    robot: object
    method: str               # row of the C table (mg_ff.h)
    Ts: float
    args: dict                # mg_ff_args field -> value
    theta0: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    t: np.ndarray
    p: np.ndarray
    pd: np.ndarray
    pdd: np.ndarray
    loop: bool = True


def line_case(robot, ff: str = ffreg.DEFAULT, Ts: float = 1e-3, n: int | None = None,
              loop: bool = True, manoeuvre: str = "line", kp=None, kd=None) -> Case:
    """The bundled line manoeuvre (modelgen simulate ROBOT line --ff FF [--kp --kd]), or
    another bundled `manoeuvre`, its first n samples when n is given. Under [gravity] the
    start is simulate's: the angles whose sagging arm puts the tip at p_d(0) (the runtimes
    start at rest in the static equilibrium)."""
    s = sim.Settings(ff=ff, Ts=Ts, kp=kp, kd=kd)
    values = s.resolved()
    traj = sim.trajectory(robot, manoeuvre, Ts)
    kp, kd = sim.gains(robot, s)
    theta0 = kinematics.ik(robot, traj.p[0], branch=getattr(traj, "branch", 1.0))
    if getattr(robot, "gravity", None) is not None and ff in ("modified-tip", "inner-outer"):
        from modelgen.planar.equilibrium import ik_at_rest
        theta0 = ik_at_rest(robot, traj.p[0], theta0)
    fa, _ = ffreg.c_args(values, Ts)
    args = {k: float(getattr(fa, k)) for k, _ in fa._fields_ if k != "theta_star"}
    k = slice(0, n)
    return Case(robot, ffreg.METHODS[ff].c_name("full"), Ts, args, np.asarray(theta0, float),
                kp, kd, traj.t[k], traj.p[k], traj.pd[k], traj.pdd[k], loop)


def reference(case: Case) -> dict:
    """The x86-64 double run (the ctypes runtime, validated by the project's tests)."""
    rt = Runtime(case.robot)
    values = {}
    for p in ffreg.PARAMS.values():
        if p.c_arg and p.c_field in case.args:
            values[p.name] = case.args[p.c_field]
    out = rt.simulate((case.p, case.pd, case.pdd), ff=case.method, theta0=case.theta0,
                      params=values, Ts=case.Ts, Kp=case.kp, Kd=case.kd, loop=case.loop)
    return out


def _carr(name: str, a, real: str) -> str:
    a = np.asarray(a, float).ravel()
    suf = "f" if real == "float" else ""
    body = ",\n".join(", ".join(repr(float(v)) + suf for v in a[i:i + 6])
                      for i in range(0, a.size, 6))
    return f"static const mg_real {name}[{max(a.size, 1)}] = {{\n{body or '0'}\n}};\n"


def data_header(case: Case, real: str, rw: int, iw: int) -> str:
    r = case.robot
    suf = "f" if real == "float" else ""
    sets = " ".join(f"(a).{k} = {v!r}{suf};" for k, v in case.args.items())
    lines = [f"/* {case.method} on {r.name}: {case.p.shape[0]} samples, Ts {case.Ts:g} s */",
             f"#define MG_H_MODEL {r.cname}_model",
             f"#define MG_H_METHOD \"{case.method}\"",
             f"#define MG_H_K {case.p.shape[0]}L", f"#define MG_H_N {r.n_joints}",
             f"#define MG_H_NO {r.n_out}", f"#define MG_H_NQ {r.n_q}",
             f"#define MG_H_RW {rw}", f"#define MG_H_IW {iw}",
             f"#define MG_H_TS {case.Ts!r}{suf}", f"#define MG_H_LOOP {int(case.loop)}",
             f"#define MG_H_DIGITS {9 if real == 'float' else 17}",
             f"#define MG_H_SET_ARGS(a) do {{ {sets} }} while (0)",
             _carr("mg_h_theta0", case.theta0, real), _carr("mg_h_kp", case.kp, real),
             _carr("mg_h_kd", case.kd, real), _carr("mg_h_p", case.p, real),
             _carr("mg_h_pd", case.pd, real), _carr("mg_h_pdd", case.pdd, real)]
    return "\n".join(lines) + "\n"


def _run(cmd, cwd=None, timeout=1800):
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    return r


def plugin(work: Path) -> Path:
    """The instruction-counting plugin, compiled for the host."""
    so = work / "libmgcount.so"
    if not so.is_file():
        (work / "mgcount.c").write_text(csrc.PLUGIN_C)
        r = _run(["cc", "-O2", "-shared", "-fPIC", "-o", str(so), str(work / "mgcount.c")])
        if r.returncode:
            raise RuntimeError(f"building the QEMU plugin failed:\n{r.stderr}")
    return so


@dataclass
class Run:
    target: str
    real: str
    tau_ff: np.ndarray
    p_tip: np.ndarray | None
    insns: np.ndarray | None        # per step (None natively)
    size: dict = field(default_factory=dict)
    stdout_tail: str = ""


def _c_sources(robot, real: str, gen: Path) -> Path:
    """The model's generated C sources and headers in `real`, written into `gen`."""
    gen.mkdir(exist_ok=True)
    for name, data in emit_planar.render(robot, real=real).items():
        if name.endswith((".c", ".h")):
            (gen / name).write_bytes(data)
    return gen


def build(case: Case, target: Target, work: Path) -> Path:
    """Generate the model in the target's real type and compile the program."""
    missing = target.missing()
    if missing:
        raise Unavailable(f"{target.name}: {', '.join(missing)} not installed (Debian: "
                          f"apt-get install {' '.join(APT_PACKAGES)})")
    work.mkdir(parents=True, exist_ok=True)
    r = case.robot
    gen = _c_sources(r, target.real, work / "gen")
    # work sizes on the host are the target's: they count reals and ints, not bytes
    # (the C checks the target's own mg_sim_work_size against them)
    rt = Runtime(r)
    ws = rt.lib.mg_sim_work_size(rt._mref)
    n_real, n_int = int(ws.n_real * 1.25) + 64, int(ws.n_int * 1.25) + 64
    (work / "mg_h_data.h").write_text(data_header(case, target.real, n_real, n_int))
    (work / "mg_h_main.c").write_text(csrc.MAIN_C)
    srcs = [str(RUNTIME / s) for s in SOURCES] + [str(gen / f"{r.cname}_casadi.c"),
                                                   str(gen / f"{r.cname}_model.c"),
                                                   str(work / "mg_h_main.c")]
    flags = [*STRICT, *target.flags]
    if target.real == "float":
        flags += ["-DMG_REAL_FLOAT", *_FLOAT_WARN]
    if target.bare:
        (work / "mg_h_startup.c").write_text(csrc.STARTUP_C)
        (work / "mg_h_link.ld").write_text(csrc.LINKER_LD)
        srcs.append(str(work / "mg_h_startup.c"))
        flags += ["-T", str(work / "mg_h_link.ld")]
    exe = work / f"mg_h_{target.name}.elf"
    cmd = [target.cc, *flags, f"-DMG_H_MODEL_HEADER=\"{r.cname}_model.h\"", "-I", str(gen),
           "-I", str(RUNTIME), "-I", str(work), "-o", str(exe), *srcs, "-lm"]
    res = _run(cmd)
    if res.returncode or res.stderr.strip():
        raise RuntimeError(f"cross build for {target.name} failed:\n$ {' '.join(cmd)}\n"
                           f"{res.stderr[-4000:]}")
    return exe


def selftest(robot, target: Target, work: Path, timeout: float = 600) -> str:
    """The generated self-test of the model in the target's real type, built for and run
    on the target; returns its output (raises unless it ends in "N passed, 0 failed")."""
    missing = target.missing()
    if missing:
        raise Unavailable(f"{target.name}: {', '.join(missing)} not installed")
    work.mkdir(parents=True, exist_ok=True)
    gen = _c_sources(robot, target.real, work / "selftest")
    m = robot.cname
    srcs = [str(gen / f"{m}_{x}.c") for x in ("casadi", "model", "selftest")]
    flags = [*STRICT, *target.flags] + (["-DMG_REAL_FLOAT"] if target.real == "float" else [])
    if target.bare:
        (work / "mg_h_startup.c").write_text(csrc.STARTUP_C)
        (work / "mg_h_link.ld").write_text(csrc.LINKER_LD)
        srcs.append(str(work / "mg_h_startup.c"))
        flags += ["-T", str(work / "mg_h_link.ld")]
    exe = work / f"{m}_selftest_{target.name}.elf"
    cmd = [target.cc, *flags, "-I", str(gen), "-o", str(exe), *srcs, "-lm"]
    res = _run(cmd)
    if res.returncode or res.stderr.strip():
        raise RuntimeError(f"building the self-test for {target.name} failed:\n{res.stderr[-4000:]}")
    if target.qemu is None:
        cmd = [str(exe)]
    elif target.bare:
        cmd = [*target.qemu, "-nographic", "-monitor", "none", "-serial", "null",
               "-semihosting-config", "enable=on,target=native", "-kernel", str(exe)]
    else:
        cmd = [*target.qemu, str(exe)]
    res = _run(cmd, timeout=timeout)
    if res.returncode or not re.search(r"^\d+ passed, 0 failed$", res.stdout, re.M):
        raise RuntimeError(f"{target.name}: self-test failed (status {res.returncode}):\n"
                           f"{res.stdout[-3000:]}{res.stderr[-1000:]}")
    return res.stdout


def equilibrium_run(robot, thetas, target: Target, work: Path, timeout: float = 600) -> list:
    """mg_equilibrium (mg_equil.h) of the model in the target's real type at each row of
    `thetas`, built for and run on the target: per row a dict with status, iterations, q
    and tau (on error q and tau hold the program's sentinel 7: untouched by the call)."""
    missing = target.missing()
    if missing:
        raise Unavailable(f"{target.name}: {', '.join(missing)} not installed")
    work.mkdir(parents=True, exist_ok=True)
    th = np.atleast_2d(np.asarray(thetas, float))
    N, nq = robot.n_joints, robot.n_q
    gen = _c_sources(robot, target.real, work / "gen")
    # mg_equilibrium_work_size: 4 n_q + 5 (n_e + 1) + 2 (n_e^2 + 1) + the bias function's
    # workspace; a generous static bound (the program checks it against the real size)
    ne = robot.n_elastic
    n_real = 4 * nq + 5 * (ne + 1) + 2 * (ne * ne + 1) + 20000
    data = [f"#define MG_H_MODEL {robot.cname}_model", f"#define MG_E_K {th.shape[0]}L",
            f"#define MG_E_N {N}", f"#define MG_E_NQ {nq}",
            f"#define MG_E_RW {n_real}", "#define MG_E_IW 4096",
            f"#define MG_H_DIGITS {9 if target.real == 'float' else 17}",
            _carr("mg_e_theta", th, target.real)]
    (work / "mg_e_data.h").write_text("\n".join(data) + "\n")
    (work / "mg_e_main.c").write_text(csrc.EQUIL_C)
    srcs = [str(RUNTIME / s) for s in ("mg_equil.c", "mg_linalg.c")] + \
        [str(gen / f"{robot.cname}_casadi.c"), str(gen / f"{robot.cname}_model.c"),
         str(work / "mg_e_main.c")]
    flags = [*STRICT, *target.flags]
    if target.real == "float":
        flags += ["-DMG_REAL_FLOAT", *_FLOAT_WARN]
    if target.bare:
        (work / "mg_h_startup.c").write_text(csrc.STARTUP_C)
        (work / "mg_h_link.ld").write_text(csrc.LINKER_LD)
        srcs.append(str(work / "mg_h_startup.c"))
        flags += ["-T", str(work / "mg_h_link.ld")]
    exe = work / f"mg_e_{target.name}.elf"
    cmd = [target.cc, *flags, f"-DMG_H_MODEL_HEADER=\"{robot.cname}_model.h\"", "-I",
           str(gen), "-I", str(RUNTIME), "-I", str(work), "-o", str(exe), *srcs, "-lm"]
    res = _run(cmd)
    if res.returncode or res.stderr.strip():
        raise RuntimeError(f"equilibrium build for {target.name} failed:\n{res.stderr[-4000:]}")
    if target.qemu is None:
        cmd = [str(exe)]
    elif target.bare:
        cmd = [*target.qemu, "-nographic", "-monitor", "none", "-serial", "null",
               "-semihosting-config", "enable=on,target=native", "-kernel", str(exe)]
    else:
        cmd = [*target.qemu, str(exe)]
    res = _run(cmd, timeout=timeout)
    if res.returncode or "DONE" not in res.stdout:
        raise RuntimeError(f"{target.name}: the equilibrium program failed (status "
                           f"{res.returncode}):\n{res.stdout[-2000:]}{res.stderr[-1000:]}")
    out = []
    for line in res.stdout.splitlines():
        parts = line.split()
        if parts and parts[0] == "E":
            v = [float(x) for x in parts[4:]]
            out.append(dict(status=int(parts[2]), iterations=int(parts[3]),
                            q=np.array(v[:nq]), tau=np.array(v[nq:nq + N])))
    return out


def _marker(target: Target, exe: Path) -> int:
    nm = target.cc.replace("gcc", "nm") if target.cc != "cc" else "nm"
    out = _run([nm, str(exe)]).stdout
    m = re.search(r"^([0-9a-fA-F]+) [Tt] mg_mark$", out, re.M)
    if not m:
        raise RuntimeError(f"no mg_mark in {exe}")
    return int(m.group(1), 16) & ~1     # Thumb: the symbol's low bit is the mode


def sizes(target: Target, exe: Path) -> dict:
    sz = target.cc.replace("gcc", "size") if target.cc != "cc" else "size"
    out = _run([sz, str(exe)]).stdout.splitlines()
    if len(out) >= 2:
        t, d, b = (int(x) for x in out[1].split()[:3])
        return {"text": t, "data": d, "bss": b}
    return {}


def run(case: Case, target: Target, work: Path, count: bool = True,
        timeout: float = 1800) -> Run:
    exe = build(case, target, work)
    counts = work / "insns.txt"
    if target.qemu is None:
        cmd = [str(exe)]
    else:
        cmd = list(target.qemu)
        if count:
            so = plugin(work)
            cmd += ["-plugin", f"{so},marker={_marker(target, exe):#x},out={counts}"]
        if target.bare:
            cmd += ["-nographic", "-monitor", "none", "-serial", "null",
                    "-semihosting-config", "enable=on,target=native", "-kernel", str(exe)]
        else:
            cmd += [str(exe)]
    res = _run(cmd, timeout=timeout)
    if f"ERROR init {MG_E_PRECISION}" in res.stdout:
        raise Refused(f"{target.name}: {case.method} refused at init in {target.real} "
                      f"(MG_E_PRECISION, \"not accurate in float: build with double\")")
    if res.returncode or "DONE" not in res.stdout:
        raise RuntimeError(f"{target.name}: the program failed (status {res.returncode}):\n"
                           f"$ {' '.join(cmd)}\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
    rows = {"F": {}, "P": {}}
    for line in res.stdout.splitlines():
        parts = line.split()
        if parts and parts[0] in rows:
            rows[parts[0]][int(parts[1])] = [float(x) for x in parts[2:]]
    K = case.p.shape[0]
    tau = np.array([rows["F"][k] for k in range(K)])
    ptip = np.array([rows["P"][k] for k in range(K)]) if case.loop else None
    insns = None
    if target.qemu is not None and count:
        marks = [int(x) for x in counts.read_text().splitlines() if x.isdigit()]
        insns = np.diff(np.array(marks[:K + 1], dtype=np.int64))
    return Run(target.name, target.real, tau, ptip, insns, sizes(target, exe),
               res.stdout[-300:])


def l2(t, p, p_tip) -> np.ndarray:
    """Per tip coordinate L2 = sqrt(integral of e^2 dt) (trapezoid), as the simulate
    report (modelgen.checks.metrics)."""
    from modelgen.checks.metrics import metrics
    return np.asarray(metrics(t, p, p_tip, np.zeros((len(t), 1)))["L2"], float)


def compare(case: Case, ref: dict, r: Run) -> dict:
    """Largest deviation of tau_ff from the x86-64 double run (absolute and relative to
    max|tau_ff|) and the L2 tip errors of both runs, with their relative difference."""
    d = np.abs(r.tau_ff - ref["tau_ff"])
    out = {"target": r.target, "real": r.real, "tau_ff_max_abs": float(d.max()),
           "tau_ff_max_rel": float(d.max() / max(np.abs(ref["tau_ff"]).max(), 1e-300))}
    if r.p_tip is not None:
        a, b = l2(case.t, case.p, ref["p_tip"]), l2(case.t, case.p, r.p_tip)
        out.update(L2_double=a.tolist(), L2_target=b.tolist(),
                   L2_rel_diff=(np.abs(b - a) / np.maximum(np.abs(a), 1e-300)).tolist())
    if r.insns is not None:
        out.update(insns_median=float(np.median(r.insns)), insns_max=int(r.insns.max()),
                   insns_p99=float(np.percentile(r.insns, 99)))
    out.update(r.size)
    return out


def workdir(tag: str) -> Path:
    base = Path(os.environ.get("MODELGEN_EMBEDDED_WORK", tempfile.gettempdir()))
    h = hashlib.sha256(tag.encode()).hexdigest()[:10]
    return base / f"modelgen-embedded-{os.getuid()}-{h}"
