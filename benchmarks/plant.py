"""Benchmark: the PD loop's simulated plant (runtime_c/mg_loop.c), time per controller tick.

Usage: python benchmarks/plant.py [--models thesis-3dof,4x4,3x6,4x6] [--opt=-O2]
                                  [--ticks 2000] [--rk4-seconds 3]

For each model one C program (the generated model + mg_linalg.c + mg_loop.c) runs the PD
loop at Ts = 1 ms on a joint-space quintic (every joint 0.3 rad in 1 s, then held; no
feedforward), twice in the same run: the plant integrated by the former RK4 (sub-steps
from the spectral radius, mg_loop_set_integrator(MG_LOOP_RK4, 0)) and by ROS34PW2 (the
default). Each tick is timed alone (clock_gettime around mg_loop_step); the table gives
the median over the ticks of one run, the sub-steps per tick and the ratio, and the
largest tip deviation between the two over the ticks both ran (the RK4 run is cut to
about --rk4-seconds of wall time, at least 20 ticks).

The models: thesis-3dof as bundled, and N x K = N bodies each with a flexible arm of K
modes, built from thesis-3dof's bodies (a fourth, lighter one added), written below.
Compiling the generated C of the 4 x 6 model at -O2 takes 25 to 50 s on an idle
two-core machine and minutes on a loaded one: --opt=-O1 is quicker to build (the
per-tick times rise by about 1.4x).
"""
import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import numpy as np  # noqa: E402

from modelgen.description import spec  # noqa: E402
from modelgen.emit import folder  # noqa: E402
from modelgen.emit import planar as emit_planar  # noqa: E402
from modelgen.native.build import STRICT, compiler  # noqa: E402
from modelgen.resources import RUNTIME  # noqa: E402

BODIES = [  # armature, hub, arm (length, mass), tip: thesis-3dof's two arms, then lighter
    (0.0, "{ length = 0.037, mass = 2.532, inertia = 0.1278, com = 0.00064 }", (0.392, 0.191),
     "{ length = 0.077, mass = 2.241, inertia = 0.0149, com = 0.072 }"),
    (0.05, "{ length = 0.112, mass = 2.237, inertia = 0.0049, com = 0.014 }", (0.327, 0.159),
     "{ length = 0.066, mass = 1.059, inertia = 0.0047, com = 0.058 }"),
    (0.03, "{ length = 0.070, mass = 1.059, inertia = 0.0018, com = 0.010 }", (0.300, 0.146),
     "{ length = 0.060, mass = 0.800, inertia = 0.0030, com = 0.050 }"),
    (0.02, "{ length = 0.060, mass = 0.800, inertia = 0.0012, com = 0.010 }", (0.250, 0.122),
     "{ length = 0.050, mass = 0.500, inertia = 0.0015, com = 0.040 }"),
]
GAINS = ([125.0, 75.0, 60.0, 20.0], [100.0, 50.0, 25.0, 5.0])


def arm_toml(N: int, K: int) -> str:
    """N bodies, each hub + uniform aluminium arm with K modes + tip; thesis damping."""
    s = f'name = "arm-{N}x{K}"\n'
    for arm_, hub, (L, m), tip in BODIES[:N]:
        s += (f"[[body]]\narmature = {arm_}\nhub = {hub}\n"
              f"arm = {{ length = {L}, mass = {m}, EI = 36.882, modes = {K} }}\ntip = {tip}\n")
    return s + ('[payload]\nmass = 1.0\ninertia = 0.01\ncom = 0.05\n'
                '[end_effector]\noutput = "position"\n[damping]\nd = 0.001\njoint = 0.01\n')


DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "mg_loop.h"
#include MODEL_HEADER

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
/* argv: integrator nsub ticks max_seconds tipfile Kp[N] Kd[N] theta0[N] (nsub 0: the rule) */
int main(int argc, char **argv) {
    const mg_model *m = &MODEL;
    int N = m->n_joints, no = m->n_out, integ, nsub, ticks, k, i, st;
    double Kp[16], Kd[16], th0[16], thd[16], thdd[16], tff[16], tau[16], p[16], *dt, secs, T0;
    mg_loop lo;
    mg_loop_params lp;
    mg_worksize ws = mg_loop_work_size(m);
    double *rw = malloc(sizeof(double) * ws.n_real);
    mg_int *iw = malloc(sizeof(mg_int) * (ws.n_int + 1));
    FILE *tip;
    if (argc != 6 + 3 * N || N > 16 || !rw || !iw) return 2;
    integ = atoi(argv[1]); nsub = atoi(argv[2]); ticks = atoi(argv[3]); secs = atof(argv[4]);
    for (i = 0; i < N; ++i) {
        Kp[i] = atof(argv[6 + i]); Kd[i] = atof(argv[6 + N + i]);
        th0[i] = atof(argv[6 + 2 * N + i]);
        tff[i] = 0.0;
    }
    lp.Kp = Kp; lp.Kd = Kd; lp.Ts = 1e-3; lp.tau_max = 0.0; lp.quantum = 0.0;
    lp.noise = 0.0; lp.seed = 0;
    lp.friction = NULL; lp.bandwidth = 0.0; lp.delay = 0;
    if ((st = mg_loop_init(&lo, m, &lp, th0, rw, ws.n_real, iw, ws.n_int + 1))) return 10 + st;
    if ((st = mg_loop_set_integrator(&lo, integ, nsub))) return 20 + st;
    dt = malloc(sizeof(double) * (size_t)ticks);
    tip = fopen(argv[5], "w");
    if (!dt || !tip) return 3;
    T0 = now();
    for (k = 0; k < ticks; ++k) {
        double t = k * 1e-3, s = t < 1.0 ? t : 1.0, t0;
        double sh = s * s * s * (10 - 15 * s + 6 * s * s);
        double sd = t < 1.0 ? 30 * s * s * (1 - s) * (1 - s) : 0; /* d sh / dt, 1 s ramp */
        for (i = 0; i < N; ++i) { thd[i] = th0[i] + 0.3 * sh; thdd[i] = 0.3 * sd; }
        t0 = now();
        st = mg_loop_step(&lo, tff, thd, thdd, tau, p, NULL);
        dt[k] = now() - t0;
        if (st) return 30 + st;
        for (i = 0; i < no; ++i) fprintf(tip, "%.17g%c", p[i], i + 1 < no ? ' ' : '\n');
        if (now() - T0 > secs && k >= 19) { ++k; break; }
    }
    fclose(tip);
    ticks = k;
    qsort(dt, (size_t)ticks, sizeof(double), cmp);
    printf("%d %d %.6g\n", mg_loop_substeps(&lo), ticks, 1e6 * dt[ticks / 2]);
    free(dt); free(rw); free(iw);
    return 0;
}
"""


def build(robot, tmp: Path, opt: str) -> Path:
    gen = tmp / robot.cname
    folder.write(emit_planar.render(robot), gen, force=True)
    (tmp / "driver.c").write_text(DRIVER)
    exe = tmp / f"plant_{robot.cname}"
    m = robot.cname
    cmd = [compiler(), *STRICT, opt, f'-DMODEL_HEADER="{m}_model.h"', f"-DMODEL={m}_model",
           "-I", str(gen), "-I", str(RUNTIME), "-o", str(exe), str(tmp / "driver.c"),
           str(RUNTIME / "mg_linalg.c"), str(RUNTIME / "mg_loop.c"), str(RUNTIME / "mg_equil.c"),
           str(gen / f"{m}_casadi.c"), str(gen / f"{m}_model.c"), "-lm"]
    subprocess.run(cmd, check=True)
    return exe


def run(exe: Path, robot, integrator: int, ticks: int, secs: float, tip: Path, nsub: int = 0):
    N = robot.n_joints
    th0 = [0.95, -0.42, -0.53, 0.2][:N]
    args = [str(v) for v in (*GAINS[0][:N], *GAINS[1][:N], *th0)]
    r = subprocess.run([str(exe), str(integrator), str(nsub), str(ticks), str(secs), str(tip),
                        *args], capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"{exe.name} integrator {integrator}: exit {r.returncode}")
    nsub, done, med = r.stdout.split()
    return int(nsub), int(done), float(med), np.loadtxt(tip, ndmin=2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="thesis-3dof,4x4,3x6,4x6")
    ap.add_argument("--opt", default="-O2", help="C optimisation flag, e.g. --opt=-O1")
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--rk4-seconds", type=float, default=3.0)
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for name in a.models.split(","):
            if "x" in name and name[0].isdigit():
                N, K = map(int, name.split("x"))
                path = tmp / f"arm-{N}x{K}.toml"
                path.write_text(arm_toml(N, K))
                robot = spec.load(path)
            else:
                robot = spec.load(name)
            t0 = time.perf_counter()
            exe = build(robot, tmp, a.opt)
            tc = time.perf_counter() - t0
            ns_old, k_old, t_old, p_old = run(exe, robot, 1, a.ticks, a.rk4_seconds,
                                              tmp / "rk4.txt")
            ns_new, k_new, t_new, p_new = run(exe, robot, 0, a.ticks, 1e9, tmp / "ros.txt")
            dev = np.abs(p_new[:k_old] - p_old).max()
            rows.append((name, robot.n_q, ns_old, k_old, t_old, ns_new, k_new, t_new, dev, tc))
            print(f"  {name}: built in {tc:.0f} s", file=sys.stderr)
    print(f"plant time per 1 ms tick (median over the ticks of one run), C {a.opt}")
    print(f"{'model':>12} {'n_q':>4} | {'RK4 sub':>7} {'ticks':>6} {'us/tick':>9} | "
          f"{'ROS34PW2 sub':>12} {'ticks':>6} {'us/tick':>8} | {'ratio':>7} | "
          f"{'max |tip diff|':>14}")
    for name, nq, ns0, k0, t0, ns1, k1, t1, dev, _ in rows:
        print(f"{name:>12} {nq:4d} | {ns0:7d} {k0:6d} {t0:9.1f} | {ns1:12d} {k1:6d} "
              f"{t1:8.2f} | {t0 / t1:7.1f} | {dev:14.2e}")


if __name__ == "__main__":
    main()
