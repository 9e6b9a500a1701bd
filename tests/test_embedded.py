"""Cross targets under QEMU (a short cross test; the whole manoeuvre and the figures are
benchmarks/embedded.py): the instruction counter against loops of known length, the
generated self-test on Cortex-M4F (float) and aarch64 (double), and the start of the line
manoeuvre on Cortex-M4F (modified tip, float) and Cortex-M7 (inner-outer, double) against
the x86-64 double runtime. Skipped, naming the missing tools, where the Debian packages
(gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm qemu-user gcc-aarch64-linux-gnu
libc6-dev-arm64-cross; .ci/run installs them) are absent."""
import subprocess

import numpy as np
import pytest

from modelgen.description.spec import load
from modelgen.embedded import csrc
from modelgen.embedded import harness as H
from modelgen.planar.functions import functions

ROBOT = load("thesis-3dof")
U = {"float": 2.0 ** -24, "double": 2.0 ** -53}


def _need(name):
    t = H.TARGETS[name]
    if t.missing():
        pytest.skip(f"{name}: {', '.join(t.missing())} not installed (apt-get install "
                    f"{' '.join(H.APT_PACKAGES)})")
    return t


LOOP_C = r"""
#include <stdio.h>
__attribute__((noinline)) void mg_mark(void) { __asm__ volatile("" ::: "memory"); }
__attribute__((noinline)) void spin(unsigned n) { __asm__ volatile(SPIN : "+r"(n) :: "cc"); }
int main(void) {
    mg_mark(); spin(1000u); mg_mark(); spin(3000u); mg_mark();
    printf("DONE\n");
    return 0;
}
"""
SPIN = {"cortex-m4f": '"1: subs %0, %0, #1\\n\\tbne 1b"',
        "aarch64-float": '"1: subs %w0, %w0, #1\\n\\tb.ne 1b"'}


@pytest.mark.parametrize("name", ["cortex-m4f", "aarch64-float"])
def test_instruction_counter_counts_a_known_loop(tmp_path, name):
    """spin(n) executes 2 n loop instructions plus a constant: the counts between the marks
    differ by exactly 2 (3000 - 1000) = 4000 (analytic reference)."""
    t = _need(name)
    (tmp_path / "loop.c").write_text(LOOP_C)
    srcs = [str(tmp_path / "loop.c")]
    flags = list(t.flags) + [f"-DSPIN={SPIN[name]}"]
    if t.bare:
        (tmp_path / "s.c").write_text(csrc.STARTUP_C)
        (tmp_path / "l.ld").write_text(csrc.LINKER_LD)
        srcs.append(str(tmp_path / "s.c"))
        flags += ["-T", str(tmp_path / "l.ld")]
    exe = tmp_path / "loop.elf"
    r = subprocess.run([t.cc, *flags, "-o", str(exe), *srcs], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    so = H.plugin(tmp_path)
    out = tmp_path / "n.txt"
    cmd = [*t.qemu, "-plugin", f"{so},marker={H._marker(t, exe):#x},out={out}"]
    cmd += (["-nographic", "-monitor", "none", "-serial", "null", "-semihosting-config",
             "enable=on,target=native", "-kernel", str(exe)] if t.bare else [str(exe)])
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert "DONE" in r.stdout, r.stdout + r.stderr
    marks = [int(x) for x in out.read_text().splitlines() if x.isdigit()]
    assert len(marks) == 3
    a, b = marks[1] - marks[0], marks[2] - marks[1]
    assert b - a == 4000 and 2000 <= a <= 2050, (a, b)


@pytest.mark.parametrize("name", ["cortex-m4f", "aarch64-double"])
def test_generated_selftest_on_target(tmp_path, name):
    out = H.selftest(ROBOT, _need(name), tmp_path)
    assert "11 passed, 0 failed" in out or " passed, 0 failed" in out


def _cond_mass(theta):
    mass = next(g.fn for g in functions(ROBOT) if g.slot == "mass")
    return np.linalg.cond(np.array(mass(np.concatenate([theta, np.zeros(ROBOT.n_elastic)]))))


@pytest.mark.parametrize("ff,name", [("modified-tip", "cortex-m4f"), ("inner-outer", "cortex-m7")])
def test_line_start_on_target_matches_x86_double(ff, name):
    """The first 0.1 s of the line manoeuvre, feedforward and closed loop, on the target
    against the x86-64 double runtime: tau_ff within 2 x 16 n_q u cond(M) of max|tau_ff|
    (u of the target's real type; the newlib libm of the double target differs from
    glibc's in the last bit), the loop's tip L2 errors within 1 % (float) of double, and
    instruction counts per step recorded for every step."""
    t = _need(name)
    case = H.line_case(ROBOT, ff, n=100)
    ref = H.reference(case)
    run = H.run(case, t, H.workdir(f"test-{ff}-{name}"))
    c = H.compare(case, ref, run)
    tol = 2 * 16 * ROBOT.n_q * U[t.real] * _cond_mass(case.theta0)
    assert c["tau_ff_max_rel"] <= tol, (c, tol)
    assert max(c["L2_rel_diff"]) <= (0.01 if t.real == "float" else 1e-9), c
    assert run.insns.shape == (100,) and run.insns.min() > 1000


# ------------------------------------------------------------------ gravity

def test_gravity_model_on_targets_matches_x86_double():
    """vertical-2link ([gravity]), the first 0.1 s of its vertical-reach manoeuvre (modified
    tip, --kp 60 20 --kd 6 1.5; the start at rest in the sagged equilibrium) on Cortex-M4F
    (float), Cortex-M7 (double) and aarch64 (double; its float build is the host float
    one) against the x86-64 double
    runtime, with the line test's precision-derived tolerances (tau_ff within
    2 x 16 n_q u cond(M), the loop's L2 tip errors within 1 % in float)."""
    from modelgen.planar.equilibrium import equilibrium
    r = load("vertical-2link")
    case = H.line_case(r, "modified-tip", n=100, manoeuvre="vertical-reach", kp=[60, 20],
                       kd=[6, 1.5])
    ref = H.reference(case)
    mass = next(g.fn for g in functions(r) if g.slot == "mass")
    cond = np.linalg.cond(np.array(mass(equilibrium(r, case.theta0).q)))
    ran = 0
    for name in ("cortex-m4f", "cortex-m7", "aarch64-double"):
        t = H.TARGETS[name]
        if t.missing():
            continue
        run = H.run(case, t, H.workdir(f"test-gravity-{name}"), count=False)
        c = H.compare(case, ref, run)
        tol = 2 * 16 * r.n_q * U[t.real] * cond
        assert c["tau_ff_max_rel"] <= tol, (name, c, tol)
        assert max(c["L2_rel_diff"]) <= (0.01 if t.real == "float" else 1e-9), (name, c)
        ran += 1
    if not ran:
        _need("cortex-m4f")


@pytest.mark.parametrize("name", ["x86-64-float", "cortex-m4f"])
def test_float_equilibrium_is_bounded_and_returns_a_status(tmp_path, name):
    """mg_equilibrium built with MG_REAL_FLOAT: at five configurations of vertical-2link it
    returns MG_OK within MG_EQUIL_MAX_ITER steps, q_e within 4 (n_q + 16) u S / lambda_min
    of the double Python solution, S = max(|H| |q_e|) with H the stiffness K_ee + dg_e/dq_e
    (planar.equilibrium; the stopping test |F| <= (n_q + 16) u S plus the float model's
    rounding of its constants and of F, relative u in every term of H q_e, through
    |H^-1| = 1 / lambda_min: Skeel's componentwise forward error bound) and the holding torques within the same error carried
    through the joint rows (|dg_theta/dq_e| dq_e plus u |h|); an upright arm too soft to
    hold itself (EI / 200) returns MG_E_SINGULAR or MG_E_ITERATION with q and tau
    untouched, never a hang or a NaN (on the host)."""
    import re
    from modelgen.planar.equilibrium import EquilibriumError, equilibrium, stiffness_at
    t = _need(name)
    r = load("vertical-2link")
    N, n = r.n_joints, r.n_q
    thetas = np.array([[0.0, 0.0], [-0.5, 0.8], [-1.0, 1.146], [2.5, -1.2], [-np.pi / 2, 0.3]])
    res = H.equilibrium_run(r, thetas, t, tmp_path / "stiff")
    assert len(res) == len(thetas)
    u = U["float"]
    for th, got in zip(thetas, res):
        th32 = th.astype(np.float32).astype(float)       # the angles as the program has them
        eq = equilibrium(r, th32)
        Hf = stiffness_at(r, eq.q)
        S = (np.abs(Hf[N:, N:]) @ np.abs(eq.q[N:])).max()     # |H| |q_e| (Skeel)
        lam = eq.min_stiffness
        tol_q = 4 * (n + 16) * u * S / lam
        tol_t = np.abs(Hf[:N, N:]).max() * tol_q * (n - N) + 4 * (n + 16) * u * np.abs(eq.tau).max()
        assert got["status"] == 0 and 1 <= got["iterations"] <= 50, (th, got)
        assert np.abs(got["q"][N:] - eq.q[N:]).max() <= tol_q, (th, got["q"], eq.q, tol_q)
        assert np.abs(got["tau"] - eq.tau).max() <= tol_t, (th, got["tau"], eq.tau, tol_t)
        assert np.abs(eq.q[N:]).max() > 100 * tol_q      # the sag itself is resolved
    if name != "x86-64-float":          # the refusal once, on the host
        return
    src = open(r.source).read()
    soft = re.sub(r"EI = ([0-9.]+)", lambda m: f"EI = {float(m.group(1)) / 200:g}", src)
    p = tmp_path / "soft.toml"
    p.write_text(soft.replace('name = "vertical-2link"', 'name = "v2-soft"'))
    rs = load(str(p))
    with pytest.raises(EquilibriumError):
        equilibrium(rs, [np.pi / 2, 0.0])
    bad = H.equilibrium_run(rs, [[np.pi / 2, 0.0]], t, tmp_path / "soft")[0]
    assert bad["status"] in (3, 8), bad                 # MG_E_SINGULAR, MG_E_ITERATION
    assert np.all(bad["q"] == 7.0) and np.all(bad["tau"] == 7.0)
