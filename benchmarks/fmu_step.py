"""Per-step cost of a co-simulation step of the FMUs against the direct C calls they wrap.

For each kind (plant, feedforward, closed-loop on thesis-3dof; plant on dd-arm) one C
program is compiled from the FMU's own sources: it times K steps of fmi2SetReal(inputs) +
fmi2DoStep + fmi2GetReal(outputs), and K steps of the runtime called directly (mg_loop_step
with zero gains, the feedforward row's step, both, or the rigid plant's RK4 period through
the same instance), interleaved in R rounds; the medians per step and their ratio are
printed (target: FMU / direct <= 1.2).

    python3 benchmarks/fmu_step.py [--rounds R] [--steps K]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

BENCH_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"
#include "mg_fmu_config.h"
int mgf_bench_direct(void *inst, const double *in, double *out);
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) { (void)e; (void)n; (void)s; (void)c; fprintf(stderr, "%s\n", m); }
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
static int cmp(const void *a, const void *b) { double x = *(const double *)a, y = *(const double *)b; return (x > y) - (x < y); }
int main(int argc, char **argv) {
    const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    int R = atoi(argv[1]), K = atoi(argv[2]), r, k;
    double Ts = mgf_vars[MGF_O_TS].start, *tf = malloc(sizeof(double) * R), *td = malloc(sizeof(double) * R);
    fmi2ValueReference in[MGF_NV], out[MGF_NV];
    double vin[MGF_NV], vout[MGF_NV];
    size_t nin = 0, nout = 0, i;
    for (i = 0; i < MGF_NV; ++i) {
        if (mgf_vars[i].causality == 'i') in[nin++] = (fmi2ValueReference)i;
        if (mgf_vars[i].causality == 'o') out[nout++] = (fmi2ValueReference)i;
    }
    for (r = 0; r < R; ++r) {
        fmi2Component a = fmi2Instantiate("a", fmi2CoSimulation, MGF_TOKEN, NULL, &cb, 0, 0);
        fmi2Component b = fmi2Instantiate("b", fmi2CoSimulation, MGF_TOKEN, NULL, &cb, 0, 0);
        double t0, t = 0;
        if (!a || !b) return 1;
        fmi2SetupExperiment(a, 0, 0, 0, 0, 0); fmi2EnterInitializationMode(a); fmi2ExitInitializationMode(a);
        fmi2SetupExperiment(b, 0, 0, 0, 0, 0); fmi2EnterInitializationMode(b); fmi2ExitInitializationMode(b);
        t0 = now();
        for (k = 0; k < K; ++k) {
            for (i = 0; i < nin; ++i) vin[i] = 1e-3 * (double)(k % 7);
            if (fmi2SetReal(a, in, nin, vin) || fmi2DoStep(a, t, Ts, 1) || fmi2GetReal(a, out, nout, vout)) return 2;
            t += Ts;
        }
        tf[r] = (now() - t0) / K;
        t0 = now();
        for (k = 0; k < K; ++k) {
            for (i = 0; i < nin; ++i) vin[i] = 1e-3 * (double)(k % 7);
            if (mgf_bench_direct(b, vin, vout)) return 3;
        }
        td[r] = (now() - t0) / K;
        fmi2FreeInstance(a); fmi2FreeInstance(b);
    }
    qsort(tf, R, sizeof(double), cmp); qsort(td, R, sizeof(double), cmp);
    printf("%.6g %.6g\n", tf[R / 2], td[R / 2]);
    return 0;
}
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=2000)
    a = ap.parse_args(argv)
    from modelgen.description import spec, urdf
    from modelgen.fmi import fmu
    from modelgen.native.build import compiler
    from modelgen.studies.simulate import Settings, gains
    r = spec.load("thesis-3dof")
    kp, kd = gains(r, Settings())
    th0 = [0.95164408, -0.42018823, -0.53145585]
    cases = [("thesis-3dof", r, "plant", {}), ("thesis-3dof", r, "feedforward", {}),
             ("thesis-3dof", r, "closed-loop", dict(kp=list(kp), kd=list(kd))),
             ("dd-arm", urdf.load("dd-arm"), "plant", {})]
    print(f"{'model':<12} {'kind':<12} {'size KiB':>9} {'FMU us/step':>12} {'direct us/step':>15} "
          f"{'ratio':>6}")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for name, robot, kind, kw in cases:
            path = d / f"{name}-{kind}.fmu"
            info = fmu.build(robot, kind, path, 2, theta0=None if name == "dd-arm" else th0, **kw)
            src = d / f"{name}-{kind}"
            with zipfile.ZipFile(path) as z:
                z.extractall(src)
            (src / "bench.c").write_text(BENCH_C)
            exe = src / "bench"
            srcs = sorted(str(p) for p in (src / "sources").glob("*.c"))
            cmd = [compiler(), "-std=c99", "-O2", "-DMGF_BENCH", "-I", str(src / "sources"),
                   "-o", str(exe), *srcs, str(src / "bench.c"), "-lm"]
            subprocess.run(cmd, check=True)
            res = subprocess.run([str(exe), str(a.rounds), str(a.steps)], check=True,
                                 capture_output=True, text=True).stdout.split()
            tf, td = float(res[0]), float(res[1])
            print(f"{name:<12} {kind:<12} {info['size'] / 1024:>9.0f} {tf * 1e6:>12.2f} "
                  f"{td * 1e6:>15.2f} {tf / td:>6.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
