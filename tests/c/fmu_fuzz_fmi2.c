/* fmu_fuzz_fmi2.c - random sequences of FMI 2.0 calls on a modelgen FMU, built from the
 * FMU's own sources under ASan/UBSan (tests/test_fmu.py). Calls out of order, NaN, inf
 * and huge inputs and parameters, bad step sizes, wrong GUIDs, repeated instantiate and
 * free, FMU states taken, set on any instance, serialised (sometimes damaged) and
 * deserialised: every call must return a valid status, an OK get must give finite values, and
 * nothing may crash or leak. Prints the number of calls and of each status. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "mg_fmu_config.h"

static unsigned long rng = 12345;
static unsigned rnd(unsigned n) {
    rng = rng * 6364136223846793005UL + 1442695040888963407UL;
    return (unsigned)((rng >> 33) % n);
}
static long n_log = 0;
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st,
                   fmi2String cat, fmi2String msg, ...) {
    (void)env; (void)name; (void)st; (void)cat; (void)msg;
    ++n_log;
}
static long n_alloc = 0;
static void *my_alloc(size_t n, size_t sz) { ++n_alloc; return calloc(n, sz); }
static void my_free(void *p) { if (p) --n_alloc; free(p); }

static double value(void) {
    switch (rnd(8)) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -1e300;
    case 3: return 1e300;
    case 4: return 0.0;
    default: return ((double)rnd(2001) - 1000.0) / 100.0;
    }
}

int main(int argc, char **argv) {
    const fmi2CallbackFunctions cb = {logger, my_alloc, my_free, NULL, NULL};
    enum { NI = 3 };
    fmi2Component c[NI] = {NULL, NULL, NULL};
    double t[NI] = {0, 0, 0};
    long counts[5] = {0, 0, 0, 0, 0}, calls = 0, bad = 0;
    long iters = argc > 1 ? atol(argv[1]) : 20000, it;
    double x[2 * MGF_NQ + 1], buf[MGF_NV];
    fmi2ValueReference vr[MGF_NV];
    fmi2FMUstate saved[NI] = {NULL, NULL, NULL};
    static fmi2Byte bytes[1 << 22];
    size_t i;
    if (argc > 2) rng = strtoul(argv[2], NULL, 10);
    for (it = 0; it < iters; ++it) {
        int k = (int)rnd(NI), op = (int)rnd(19), st = 0;
        double Ts = mgf_vars[MGF_O_TS].start;
        if (!c[k]) op = 0;
        switch (op) {
        case 0:
            if (c[k]) { fmi2FreeFMUstate(c[k], &saved[k]); fmi2FreeInstance(c[k]); c[k] = NULL; }
            c[k] = fmi2Instantiate("fuzz", rnd(2) ? fmi2CoSimulation : fmi2ModelExchange,
                                   rnd(10) ? MGF_TOKEN : "{wrong}", NULL, &cb, fmi2False,
                                   rnd(2) ? fmi2True : fmi2False);
            t[k] = 0;
            continue;
        case 1: fmi2FreeFMUstate(c[k], &saved[k]); fmi2FreeInstance(c[k]); c[k] = NULL; continue;
        case 2: st = fmi2SetupExperiment(c[k], fmi2False, 0, rnd(4) ? 0.0 : value(), fmi2False, 0); break;
        case 3: st = fmi2EnterInitializationMode(c[k]); break;
        case 4: case 5: st = fmi2ExitInitializationMode(c[k]); break;
        case 6: case 7: { /* set some reals */
            size_t n = 1 + rnd(4);
            for (i = 0; i < n; ++i) { vr[i] = rnd(MGF_NV + 2); buf[i] = value(); }
            st = fmi2SetReal(c[k], vr, n, buf);
            break;
        }
        case 8: { /* set every input to a sane value */
            size_t n = 0;
            for (i = 0; i < MGF_NV; ++i)
                if (mgf_vars[i].causality == 'i') { vr[n] = (fmi2ValueReference)i; buf[n++] = ((double)rnd(200) - 100.0) / 100.0; }
            st = fmi2SetReal(c[k], vr, n, buf);
            break;
        }
        case 9: case 10: { /* get every real */
            size_t n = 0;
            for (i = 0; i < MGF_NV; ++i)
                if (mgf_vars[i].type == 'r') vr[n++] = (fmi2ValueReference)i;
            st = fmi2GetReal(c[k], vr, n, buf);
            if (st == fmi2OK)
                for (i = 0; i < n; ++i)
                    if (!isfinite(buf[i])) ++bad;
            break;
        }
        case 11: case 12: { /* a step: mostly right, sometimes not */
            double h = rnd(5) ? Ts * (1 + rnd(3)) : value();
            double tc = rnd(8) ? t[k] : value();
            st = fmi2DoStep(c[k], tc, h, fmi2True);
            if (st == fmi2OK) t[k] = tc + h;
            break;
        }
        case 13: st = fmi2Terminate(c[k]); break;
        case 14: st = fmi2Reset(c[k]); t[k] = 0; break;
        case 15: {
            fmi2Integer iv[2]; fmi2ValueReference ir[2];
            ir[0] = rnd(MGF_NV); ir[1] = rnd(MGF_NV); iv[0] = (int)rnd(7) - 2; iv[1] = (int)rnd(7);
            st = rnd(2) ? fmi2SetInteger(c[k], ir, 2, iv) : fmi2GetInteger(c[k], ir, 2, iv);
            break;
        }
        case 16: { /* model exchange */
            size_t nx = 2 * MGF_NQ;
            switch (rnd(6)) {
            case 0: st = fmi2SetTime(c[k], value()); break;
            case 1: for (i = 0; i < nx; ++i) x[i] = rnd(6) ? ((double)rnd(100) - 50.0) / 100.0 : value();
                    st = fmi2SetContinuousStates(c[k], x, rnd(8) ? nx : nx + 1); break;
            case 2: st = fmi2GetDerivatives(c[k], x, nx);
                    if (st == fmi2OK) for (i = 0; i < nx; ++i) if (!isfinite(x[i])) ++bad;
                    break;
            case 3: st = fmi2EnterContinuousTimeMode(c[k]); break;
            case 4: st = fmi2EnterEventMode(c[k]); break;
            default: st = fmi2GetContinuousStates(c[k], x, nx); break;
            }
            break;
        }
        case 17: { /* FMU states: instance k's own, set on any live instance */
            int m = (int)rnd(NI);
            fmi2FMUstate fs = NULL;
            size_t n = 0;
            fmi2ValueReference v0 = 0;
            switch (rnd(6)) {
            case 0: st = fmi2GetFMUstate(c[k], &saved[k]); break;
            case 1: st = fmi2SetFMUstate(c[k], saved[m] && c[m] ? saved[m] : NULL);
                    if (st == fmi2OK) fmi2GetReal(c[k], &v0, 1, &t[k]);
                    break;
            case 2: st = fmi2FreeFMUstate(c[k], &saved[k]); break;
            case 3:
                if (!saved[k]) { st = fmi2SerializedFMUstateSize(c[k], NULL, NULL); break; }
                st = fmi2SerializedFMUstateSize(c[k], saved[k], &n);
                if (st != fmi2OK || n > sizeof bytes) break;
                st = fmi2SerializeFMUstate(c[k], saved[k], bytes, rnd(6) ? n : n - 1);
                if (st != fmi2OK) break;
                if (rnd(3) == 0) bytes[rnd((unsigned)n)] ^= (fmi2Byte)(1 + rnd(255));
                st = fmi2DeSerializeFMUstate(c[m] ? c[m] : c[k], bytes, n, &fs);
                if (st == fmi2OK) {
                    int j = c[m] ? m : k;
                    if (rnd(2)) {
                        st = fmi2SetFMUstate(c[j], fs);
                        if (st == fmi2OK) fmi2GetReal(c[j], &v0, 1, &t[j]);
                    }
                    fmi2FreeFMUstate(c[j], &fs);
                }
                break;
            case 4: st = fmi2DeSerializeFMUstate(c[k], bytes, rnd(100), &fs); break;
            default: st = fmi2GetFMUstate(c[k], NULL); break;
            }
            break;
        }
        default: { /* calls with NULL arguments */
            st = fmi2GetReal(c[k], NULL, 1, NULL);
            break;
        }
        }
        ++calls;
        if (st < 0 || st > 4) { fprintf(stderr, "invalid status %d\n", st); return 1; }
        counts[st]++;
    }
    for (i = 0; i < NI; ++i)
        if (c[i]) { fmi2FreeFMUstate(c[i], &saved[i]); fmi2FreeInstance(c[i]); }
    printf("calls %ld ok %ld warning %ld discard %ld error %ld fatal %ld log %ld nonfinite %ld "
           "leaked %ld\n", calls, counts[0], counts[1], counts[2], counts[3], counts[4], n_log,
           bad, n_alloc);
    return bad || n_alloc ? 1 : 0;
}
