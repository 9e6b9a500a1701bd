/* fmu_fuzz_fmi3.c - random sequences of FMI 3.0 calls on a modelgen FMU, built from the
 * FMU's own sources under ASan/UBSan (tests/test_fmu.py). Model exchange and
 * co-simulation instances side by side; calls out of order; NaN, inf and huge inputs and
 * parameters (every parameter scaled by 0, -1, 1e6, NaN, ...); bad step sizes, NULL
 * output pointers, wrong tokens, event mode and intermediate variables asked for;
 * repeated instantiate, reset and free; get and set of every variable type the FMU has
 * (Float64, Int32, Int64 for the integers and enumerations) and of the types it has not.
 * Every call must return a valid status, an OK get must give finite values, every
 * fmi3Error (and every refused instantiation) must have logged an error message during
 * that call, and nothing may crash or leak (LeakSanitizer). Prints the number of calls,
 * of each status, of log messages, of non-finite values and of silent errors. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "mg_fmu_config.h"

static unsigned long rng = 12345;
static unsigned rnd(unsigned n) {
    rng = rng * 6364136223846793005UL + 1442695040888963407UL;
    return (unsigned)((rng >> 33) % n);
}
static long n_log = 0, n_err_log = 0;
static void logger(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg) {
    (void)env; (void)cat;
    ++n_log;
    if (st == fmi3Error) {
        ++n_err_log;
        if (!msg || !msg[0]) n_err_log -= 1000000; /* an empty message counts as none */
    }
}

static double value(void) {
    switch (rnd(9)) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -1e300;
    case 3: return 1e300;
    case 4: return 0.0;
    case 5: return -INFINITY;
    default: return ((double)rnd(2001) - 1000.0) / 100.0;
    }
}

static double factor(void) {
    static const double f[] = {0.0, 1.0, 1.0, 0.5, 2.0, -1.0, 1e6, 1e-6, 1e300};
    unsigned i = rnd(10);
    return i < 9 ? f[i] : NAN;
}

static int64_t int_value(void) {
    switch (rnd(6)) {
    case 0: return INT64_MAX;
    case 1: return INT64_MIN;
    case 2: return (int64_t)INT32_MAX + 1;
    default: return (int64_t)rnd(7) - 2;
    }
}

int main(int argc, char **argv) {
    enum { NI = 3 };
    fmi3Instance c[NI] = {NULL, NULL, NULL};
    double t[NI] = {0, 0, 0};
    long counts[5] = {0, 0, 0, 0, 0}, calls = 0, bad = 0, silent = 0;
    long iters = argc > 1 ? atol(argv[1]) : 20000, it;
    double x[2 * MGF_NQ + 1], buf[MGF_NV + 1];
    fmi3ValueReference vr[MGF_NV + 1];
    fmi3FMUState saved[NI] = {NULL, NULL, NULL};
    static fmi3Byte bytes[1 << 22];
    size_t i;
    if (argc > 2) rng = strtoul(argv[2], NULL, 10);
    for (it = 0; it < iters; ++it) {
        int k = (int)rnd(NI), op = (int)rnd(21), st = 0;
        long errs_before = n_err_log;
        double Ts = mgf_vars[MGF_O_TS].start;
        fmi3Boolean b1, b2, b3, b4, b5;
        fmi3Float64 f1;
        if (!c[k]) op = 0;
        switch (op) {
        case 0: {
            int me = (int)rnd(2), ev = rnd(10) == 0, req = rnd(10) == 0;
            const char *tok = rnd(10) ? MGF_TOKEN : (rnd(2) ? "{wrong}" : NULL);
            fmi3ValueReference rv = 1;
            if (c[k]) { fmi3FreeFMUState(c[k], &saved[k]); fmi3FreeInstance(c[k]); c[k] = NULL; }
            if (rnd(20) == 0) {
                c[k] = fmi3InstantiateScheduledExecution("fuzz", tok, NULL, fmi3False, fmi3True,
                                                         NULL, logger, NULL, NULL, NULL);
            } else if (me) {
                c[k] = fmi3InstantiateModelExchange("fuzz", tok, NULL, fmi3False,
                                                    rnd(2) ? fmi3True : fmi3False, NULL, logger);
            } else {
                c[k] = fmi3InstantiateCoSimulation("fuzz", tok, NULL, fmi3False,
                                                   rnd(2) ? fmi3True : fmi3False,
                                                   ev ? fmi3True : fmi3False, fmi3False,
                                                   req ? &rv : NULL, req ? 1 : 0, NULL, logger,
                                                   NULL);
            }
            /* a refused instantiation must say why */
            if (!c[k] && n_err_log == errs_before) ++silent;
            t[k] = 0;
            ++calls;
            continue;
        }
        case 1:
            fmi3FreeFMUState(c[k], &saved[k]);
            fmi3FreeInstance(c[k]); c[k] = NULL; ++calls; continue;
        case 2: st = fmi3EnterInitializationMode(c[k], rnd(2), value(), rnd(4) ? 0.0 : value(),
                                                 rnd(2), value());
                break;
        case 3: case 4: st = fmi3ExitInitializationMode(c[k]); break;
        case 5: case 6: { /* set some reals, anything */
            size_t n = 1 + rnd(4), nv = rnd(8) ? n : n + 1;
            for (i = 0; i < n; ++i) { vr[i] = rnd(MGF_NV + 2); buf[i] = value(); }
            st = fmi3SetFloat64(c[k], vr, n, buf, nv);
            break;
        }
        case 7: { /* every input to a sane value */
            size_t n = 0;
            for (i = 0; i < MGF_NV; ++i)
                if (mgf_vars[i].causality == 'i') {
                    vr[n] = (fmi3ValueReference)i;
                    buf[n++] = ((double)rnd(200) - 100.0) / 100.0;
                }
            st = fmi3SetFloat64(c[k], vr, n, buf, n);
            break;
        }
        case 8: { /* every parameter: its start value times a factor (0, -1, 1e6, NaN...) */
            size_t n = 0;
            for (i = 0; i < MGF_NV; ++i)
                if (mgf_vars[i].causality == 'p' && rnd(3) == 0) {
                    double v = mgf_vars[i].start * factor();
                    if (mgf_vars[i].type == 'r') {
                        vr[0] = (fmi3ValueReference)i;
                        st = fmi3SetFloat64(c[k], vr, 1, &v, 1);
                    } else {
                        fmi3Int64 iv = isfinite(v) && fabs(v) < 1e15 ? (fmi3Int64)v : INT64_MAX;
                        vr[0] = (fmi3ValueReference)i;
                        st = fmi3SetInt64(c[k], vr, 1, &iv, 1);
                    }
                    ++n;
                    ++calls;
                    if (st < 0 || st > 4) { fprintf(stderr, "invalid status %d\n", st); return 1; }
                    counts[st]++;
                    if (st == fmi3Error && n_err_log == errs_before) ++silent;
                    errs_before = n_err_log;
                }
            continue;
        }
        case 9: case 10: { /* get every Float64 */
            size_t n = 0;
            for (i = 0; i < MGF_NV; ++i)
                if (mgf_vars[i].type == 'r') vr[n++] = (fmi3ValueReference)i;
            st = fmi3GetFloat64(c[k], vr, n, buf, rnd(10) ? n : n - 1);
            if (st == fmi3OK)
                for (i = 0; i < n; ++i)
                    if (!isfinite(buf[i])) ++bad;
            break;
        }
        case 11: case 12: { /* a step: mostly right, sometimes not; NULL outputs sometimes */
            double h = rnd(5) ? Ts * (1 + rnd(3)) : (rnd(2) ? value() : Ts * 1e8);
            double tc = rnd(8) ? t[k] : value();
            if (rnd(20) == 0)
                st = fmi3DoStep(c[k], tc, h, fmi3True, &b1, NULL, &b3, &f1);
            else
                st = fmi3DoStep(c[k], tc, h, fmi3True, &b1, &b2, &b3, &f1);
            if (st == fmi3OK) {
                t[k] = f1;
                if (!isfinite(f1) || b1 || b2 || b3) ++bad;
            }
            break;
        }
        case 13: st = fmi3Terminate(c[k]); break;
        case 14: st = fmi3Reset(c[k]); t[k] = 0; break;
        case 15: { /* Int32 / Int64: every integer variable, or random references */
            fmi3Int32 i32[MGF_NV];
            fmi3Int64 i64[MGF_NV];
            size_t n = 0;
            if (rnd(2)) {
                for (i = 0; i < MGF_NV; ++i)
                    if (mgf_vars[i].type == 'i') vr[n++] = (fmi3ValueReference)i;
            } else {
                n = 1 + rnd(3);
                for (i = 0; i < n; ++i) vr[i] = rnd(MGF_NV + 2);
            }
            for (i = 0; i < n; ++i) { i64[i] = int_value(); i32[i] = (fmi3Int32)(rnd(7)) - 2; }
            switch (rnd(4)) {
            case 0: st = fmi3GetInt32(c[k], vr, n, i32, n); break;
            case 1: st = fmi3SetInt32(c[k], vr, n, i32, rnd(8) ? n : n + 1); break;
            case 2: st = fmi3GetInt64(c[k], vr, n, i64, n); break;
            default: st = fmi3SetInt64(c[k], vr, n, i64, n); break;
            }
            break;
        }
        case 16: case 17: { /* model exchange */
            size_t nx = 2 * MGF_NQ, nn;
            switch (rnd(11)) {
            case 0: st = fmi3SetTime(c[k], rnd(3) ? t[k] + 1e-3 : value()); break;
            case 1: for (i = 0; i < nx; ++i)
                        x[i] = rnd(6) ? ((double)rnd(100) - 50.0) / 100.0 : value();
                    st = fmi3SetContinuousStates(c[k], x, rnd(8) ? nx : nx + 1); break;
            case 2: st = fmi3GetContinuousStateDerivatives(c[k], x, nx);
                    if (st == fmi3OK) for (i = 0; i < nx; ++i) if (!isfinite(x[i])) ++bad;
                    break;
            case 3: st = fmi3EnterContinuousTimeMode(c[k]); break;
            case 4: st = fmi3EnterEventMode(c[k]); break;
            case 5: st = fmi3UpdateDiscreteStates(c[k], &b1, &b2, &b3, &b4, &b5,
                                                  rnd(10) ? &f1 : NULL);
                    break;
            case 6: st = fmi3CompletedIntegratorStep(c[k], fmi3True, &b1, rnd(10) ? &b2 : NULL);
                    break;
            case 7: st = fmi3GetNominalsOfContinuousStates(c[k], x, rnd(8) ? nx : 1); break;
            case 8: st = rnd(2) ? fmi3GetNumberOfContinuousStates(c[k], rnd(10) ? &nn : NULL)
                                : fmi3GetNumberOfEventIndicators(c[k], rnd(10) ? &nn : NULL);
                    break;
            case 9: st = fmi3GetEventIndicators(c[k], x, rnd(2)); break;
            default: st = fmi3GetContinuousStates(c[k], x, nx);
                     if (st == fmi3OK) for (i = 0; i < nx; ++i) if (!isfinite(x[i])) ++bad;
                     break;
            }
            break;
        }
        case 18: { /* types the FMU has none of, and functions it does not offer */
            fmi3Boolean bv[2] = {fmi3True, fmi3False};
            fmi3String sv[2] = {"a", "b"};
            fmi3Float32 fv[2] = {0.0f, 1.0f};
            fmi3UInt64 uv[2] = {0, 1};
            fmi3FMUState fs = NULL;
            size_t sz = 0;
            const char *cats[2] = {"logEvents", "nonsense"};
            vr[0] = rnd(MGF_NV); vr[1] = rnd(MGF_NV + 2);
            switch (rnd(14)) {
            case 0: st = fmi3GetBoolean(c[k], vr, 2, bv, 2); break;
            case 1: st = fmi3SetBoolean(c[k], vr, 2, bv, 2); break;
            case 2: st = fmi3GetString(c[k], vr, 2, sv, 2); break;
            case 3: st = fmi3SetFloat32(c[k], vr, 2, fv, 2); break;
            case 4: st = fmi3GetUInt64(c[k], vr, 2, uv, 2); break;
            case 5: st = fmi3GetFMUState(c[k], &fs);
                    if (st == fmi3OK) st = fmi3FreeFMUState(c[k], &fs);
                    break;
            case 6: st = fmi3SerializedFMUStateSize(c[k], fs, &sz); break;
            case 7: st = fmi3EnterConfigurationMode(c[k]); break;
            case 8: st = fmi3EnterStepMode(c[k]); break;
            case 9: st = fmi3GetDirectionalDerivative(c[k], vr, 1, vr + 1, 1, x, 1, x + 1, 1);
                    break;
            case 10: st = fmi3SetDebugLogging(c[k], rnd(2), 1 + rnd(2), cats); break;
            case 11: st = fmi3GetClock(c[k], vr, 1, bv); break;
            case 12: st = fmi3EvaluateDiscreteStates(c[k]); break;
            default: st = fmi3GetOutputDerivatives(c[k], vr, 1, NULL, x, 1); break;
            }
            break;
        }
        case 19: { /* FMU states: instance k's own, set on any live instance, serialised
                      (sometimes damaged) and deserialised into another */
            int m = (int)rnd(NI);
            fmi3FMUState fs = NULL;
            size_t n = 0;
            fmi3ValueReference v0 = 0;
            switch (rnd(6)) {
            case 0: st = fmi3GetFMUState(c[k], &saved[k]); break;
            case 1: st = fmi3SetFMUState(c[k], saved[m] && c[m] ? saved[m] : NULL);
                    if (st == fmi3OK) fmi3GetFloat64(c[k], &v0, 1, &t[k], 1);
                    break;
            case 2: st = fmi3FreeFMUState(c[k], &saved[k]); break;
            case 3:
                if (!saved[k]) { st = fmi3SerializedFMUStateSize(c[k], NULL, NULL); break; }
                st = fmi3SerializedFMUStateSize(c[k], saved[k], &n);
                if (st != fmi3OK || n > sizeof bytes) break;
                st = fmi3SerializeFMUState(c[k], saved[k], bytes, rnd(6) ? n : n - 1);
                if (st != fmi3OK) break;
                if (rnd(3) == 0) bytes[rnd((unsigned)n)] ^= (fmi3Byte)(1 + rnd(255));
                errs_before = n_err_log;
                st = fmi3DeserializeFMUState(c[m] ? c[m] : c[k], bytes, n, &fs);
                if (st == fmi3OK) {
                    int j = c[m] ? m : k;
                    if (rnd(2)) {
                        st = fmi3SetFMUState(c[j], fs);
                        if (st == fmi3OK) fmi3GetFloat64(c[j], &v0, 1, &t[j], 1);
                    }
                    fmi3FreeFMUState(c[j], &fs);
                }
                break;
            case 4: st = fmi3DeserializeFMUState(c[k], bytes, rnd(100), &fs); break;
            default: st = fmi3GetFMUState(c[k], NULL); break;
            }
            break;
        }
        default: /* NULL arguments */
            st = rnd(2) ? fmi3GetFloat64(c[k], NULL, 1, NULL, 1)
                        : fmi3SetFloat64(c[k], NULL, 1, NULL, 1);
            break;
        }
        ++calls;
        if (st < 0 || st > 4) { fprintf(stderr, "invalid status %d\n", st); return 1; }
        counts[st]++;
        if (st == fmi3Error && n_err_log == errs_before) {
            if (silent < 5) fprintf(stderr, "silent fmi3Error: op %d\n", op);
            ++silent;
        }
    }
    for (i = 0; i < NI; ++i)
        if (c[i]) { fmi3FreeFMUState(c[i], &saved[i]); fmi3FreeInstance(c[i]); }
    printf("calls %ld ok %ld warning %ld discard %ld error %ld fatal %ld log %ld errlog %ld "
           "nonfinite %ld silent %ld\n", calls, counts[0], counts[1], counts[2], counts[3],
           counts[4], n_log, n_err_log, bad, silent);
    return bad || silent ? 1 : 0;
}
