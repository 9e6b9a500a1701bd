/* fmu_driver.c - a co-simulation master on the FMI 2 (default) or FMI 3 (-DMG_FMI3) C API,
 * driving a modelgen FMU's binary the way other importers do rather than the way FMPy
 * does (tests/test_fmu.py builds and runs it):
 *   - the binary is opened with dlopen and every function looked up with dlsym;
 *   - time advances by summing steps of Ts in floating point, and the last step is the
 *     remainder stop - t (OMSimulator's loop: 2500 steps of 1 ms end at 2.5 - 1.6e-13 s,
 *     then one step of 1.6e-13 s);
 *   - two instances A and B run side by side, B starting `lag` steps after A;
 *   - A is reset, re-initialised and run again (the same outputs bit for bit);
 *   - with `dd N vr... M vr...`: after A's run, getDirectionalDerivative of the N unknowns
 *     for each unit seed of the M knowns, printed as "D j d_1 .. d_N" (column j);
 *   - with `state 1`: A's FMU state is taken half way, A runs on, the state is set back
 *     and the second half rerun (bit for bit), then serialised, deserialised into B after
 *     B's run and the second half rerun on B (bit for bit);
 * and every status is checked (anything but OK ends the run with exit 1).
 *
 * Input (stdin, whitespace separated):
 *   lib PATH  token TOKEN  Ts X  stop X  state 0|1  lag L
 *   out N vr...  in N vr...  rows K  (K rows of the N inputs: the input of sample k)
 *   end
 * Output: "A t y..." after every communication point of A's first run (the initial
 * outputs first, %.17g), "remainder h" for each step shorter than Ts / 2, and finally
 * "ok steps S remainders R compared C".
 * Written from the FMI 2.0 and 3.0 standards for this project. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef MG_FMI3
#include "fmi3FunctionTypes.h"
typedef fmi3Instance inst_t;
typedef fmi3ValueReference vr_t;
typedef fmi3FMUState fstate_t;
typedef fmi3Byte byte_t;
#define OK fmi3OK
#else
#include "fmi2FunctionTypes.h"
typedef fmi2Component inst_t;
typedef fmi2ValueReference vr_t;
typedef fmi2FMUstate fstate_t;
typedef fmi2Byte byte_t;
#define OK fmi2OK
#endif

#define MAXV 256

static void *lib;
static char token[256], path[4096];
static double Ts, stop_t;
static int use_state, lag, nout, nin, n_unk, n_kn;
static long K;
static vr_t vout[MAXV], vin[MAXV], vunk[MAXV], vkn[MAXV];
static double *rows;

static void die(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "driver: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    exit(1);
}

static void *sym(const char *name) {
    void *p = dlsym(lib, name);
    if (!p) die("symbol %s missing: %s", name, dlerror());
    return p;
}

/* dlsym's object pointer into a function pointer, the POSIX way */
#define LOAD(fp, name) (*(void **)(&(fp)) = sym(name))

#define CHECK(call)                                                                      \
    do {                                                                                 \
        int st_ = (int)(call);                                                           \
        if (st_ != OK) die("%s returned status %d (line %d)", #call, st_, __LINE__);     \
    } while (0)

#ifdef MG_FMI3
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env;
    if (status != fmi3OK) fprintf(stderr, "[%d %s] %s\n", (int)status, category, message);
}
static fmi3InstantiateCoSimulationTYPE *f_inst;
static fmi3FreeInstanceTYPE *f_free;
static fmi3EnterInitializationModeTYPE *f_enter;
static fmi3ExitInitializationModeTYPE *f_exit;
static fmi3DoStepTYPE *f_step;
static fmi3GetFloat64TYPE *f_get;
static fmi3SetFloat64TYPE *f_set;
static fmi3ResetTYPE *f_reset;
static fmi3TerminateTYPE *f_term;
static fmi3GetFMUStateTYPE *f_gstate;
static fmi3SetFMUStateTYPE *f_sstate;
static fmi3FreeFMUStateTYPE *f_fstate;
static fmi3SerializedFMUStateSizeTYPE *f_ssize;
static fmi3SerializeFMUStateTYPE *f_ser;
static fmi3DeserializeFMUStateTYPE *f_deser;
static fmi3GetDirectionalDerivativeTYPE *f_dd;

static void load(void) {
    LOAD(f_inst, "fmi3InstantiateCoSimulation");
    LOAD(f_free, "fmi3FreeInstance");
    LOAD(f_enter, "fmi3EnterInitializationMode");
    LOAD(f_exit, "fmi3ExitInitializationMode");
    LOAD(f_step, "fmi3DoStep");
    LOAD(f_get, "fmi3GetFloat64");
    LOAD(f_set, "fmi3SetFloat64");
    LOAD(f_reset, "fmi3Reset");
    LOAD(f_term, "fmi3Terminate");
    LOAD(f_gstate, "fmi3GetFMUState");
    LOAD(f_sstate, "fmi3SetFMUState");
    LOAD(f_fstate, "fmi3FreeFMUState");
    LOAD(f_ssize, "fmi3SerializedFMUStateSize");
    LOAD(f_ser, "fmi3SerializeFMUState");
    LOAD(f_deser, "fmi3DeserializeFMUState");
    LOAD(f_dd, "fmi3GetDirectionalDerivative");
}

static inst_t instantiate(const char *name) {
    inst_t c = f_inst(name, token, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                      NULL, logger, NULL);
    if (!c) die("fmi3InstantiateCoSimulation(%s) returned NULL", name);
    return c;
}
static void initialise(inst_t c) {
    CHECK(f_enter(c, fmi3False, 0.0, 0.0, fmi3True, stop_t));
    CHECK(f_exit(c));
}
static void do_step(inst_t c, double t, double h) {
    fmi3Boolean ev = fmi3True, term = fmi3True, early = fmi3True;
    double last = -1.0;
    CHECK(f_step(c, t, h, fmi3True, &ev, &term, &early, &last));
    if (ev || term || early) die("fmi3DoStep at t = %.17g: event/terminate/early return set", t);
    if (fabs(last - (t + h)) > 1e-9 * (fabs(t) > Ts ? fabs(t) : Ts))
        die("fmi3DoStep at t = %.17g, h = %.17g: lastSuccessfulTime %.17g", t, h, last);
}
static void get(inst_t c, double *y) { CHECK(f_get(c, vout, (size_t)nout, y, (size_t)nout)); }
static void set(inst_t c, const double *u) {
    if (nin) CHECK(f_set(c, vin, (size_t)nin, u, (size_t)nin));
}
static void reset(inst_t c) { CHECK(f_reset(c)); }
static void terminate(inst_t c) { CHECK(f_term(c)); }
static void free_inst(inst_t c) { f_free(c); }
static void state_get(inst_t c, fstate_t *s) { CHECK(f_gstate(c, s)); }
static void state_set(inst_t c, fstate_t s) { CHECK(f_sstate(c, s)); }
static void state_free(inst_t c, fstate_t *s) { CHECK(f_fstate(c, s)); }
static void state_size(inst_t c, fstate_t s, size_t *n) { CHECK(f_ssize(c, s, n)); }
static void state_ser(inst_t c, fstate_t s, byte_t *b, size_t n) { CHECK(f_ser(c, s, b, n)); }
static void state_deser(inst_t c, const byte_t *b, size_t n, fstate_t *s) {
    CHECK(f_deser(c, b, n, s));
}
static void dd(inst_t c, const double *seed, double *out) {
    CHECK(f_dd(c, vunk, (size_t)n_unk, vkn, (size_t)n_kn, seed, (size_t)n_kn, out,
               (size_t)n_unk));
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list ap;
    (void)env;
    if (status == fmi2OK) return;
    fprintf(stderr, "[%s %d %s] ", name, (int)status, category);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fprintf(stderr, "\n");
}
static fmi2InstantiateTYPE *f_inst;
static fmi2FreeInstanceTYPE *f_free;
static fmi2SetupExperimentTYPE *f_setup;
static fmi2EnterInitializationModeTYPE *f_enter;
static fmi2ExitInitializationModeTYPE *f_exit;
static fmi2DoStepTYPE *f_step;
static fmi2GetRealTYPE *f_get;
static fmi2SetRealTYPE *f_set;
static fmi2ResetTYPE *f_reset;
static fmi2TerminateTYPE *f_term;
static fmi2GetFMUstateTYPE *f_gstate;
static fmi2SetFMUstateTYPE *f_sstate;
static fmi2FreeFMUstateTYPE *f_fstate;
static fmi2SerializedFMUstateSizeTYPE *f_ssize;
static fmi2SerializeFMUstateTYPE *f_ser;
static fmi2DeSerializeFMUstateTYPE *f_deser;
static fmi2GetDirectionalDerivativeTYPE *f_dd;
static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

static void load(void) {
    LOAD(f_inst, "fmi2Instantiate");
    LOAD(f_free, "fmi2FreeInstance");
    LOAD(f_setup, "fmi2SetupExperiment");
    LOAD(f_enter, "fmi2EnterInitializationMode");
    LOAD(f_exit, "fmi2ExitInitializationMode");
    LOAD(f_step, "fmi2DoStep");
    LOAD(f_get, "fmi2GetReal");
    LOAD(f_set, "fmi2SetReal");
    LOAD(f_reset, "fmi2Reset");
    LOAD(f_term, "fmi2Terminate");
    LOAD(f_gstate, "fmi2GetFMUstate");
    LOAD(f_sstate, "fmi2SetFMUstate");
    LOAD(f_fstate, "fmi2FreeFMUstate");
    LOAD(f_ssize, "fmi2SerializedFMUstateSize");
    LOAD(f_ser, "fmi2SerializeFMUstate");
    LOAD(f_deser, "fmi2DeSerializeFMUstate");
    LOAD(f_dd, "fmi2GetDirectionalDerivative");
}

static inst_t instantiate(const char *name) {
    inst_t c = f_inst(name, fmi2CoSimulation, token, "file:///nonexistent", &cb, fmi2False,
                      fmi2False);
    if (!c) die("fmi2Instantiate(%s) returned NULL", name);
    return c;
}
static void initialise(inst_t c) {
    CHECK(f_setup(c, fmi2False, 0.0, 0.0, fmi2True, stop_t));
    CHECK(f_enter(c));
    CHECK(f_exit(c));
}
static void do_step(inst_t c, double t, double h) { CHECK(f_step(c, t, h, fmi2True)); }
static void get(inst_t c, double *y) { CHECK(f_get(c, vout, (size_t)nout, y)); }
static void set(inst_t c, const double *u) {
    if (nin) CHECK(f_set(c, vin, (size_t)nin, u));
}
static void reset(inst_t c) { CHECK(f_reset(c)); }
static void terminate(inst_t c) { CHECK(f_term(c)); }
static void free_inst(inst_t c) { f_free(c); }
static void state_get(inst_t c, fstate_t *s) { CHECK(f_gstate(c, s)); }
static void state_set(inst_t c, fstate_t s) { CHECK(f_sstate(c, s)); }
static void state_free(inst_t c, fstate_t *s) { CHECK(f_fstate(c, s)); }
static void state_size(inst_t c, fstate_t s, size_t *n) { CHECK(f_ssize(c, s, n)); }
static void state_ser(inst_t c, fstate_t s, byte_t *b, size_t n) { CHECK(f_ser(c, s, b, n)); }
static void state_deser(inst_t c, const byte_t *b, size_t n, fstate_t *s) {
    CHECK(f_deser(c, b, n, s));
}
static void dd(inst_t c, const double *seed, double *out) {
    CHECK(f_dd(c, vunk, (size_t)n_unk, vkn, (size_t)n_kn, seed, out));
}
#endif

/* one master: its instance, its clock and the outputs after each step */
typedef struct {
    inst_t c;
    double t;
    long steps, remainders;
    double *y; /* (max steps + 1) x nout */
    double *tt; /* the master's time of each row of y */
    long cap;
} run_t;

static void record(run_t *r) {
    if (r->steps >= r->cap) die("more steps than expected");
    get(r->c, r->y + (size_t)(r->steps + 1) * (size_t)nout);
}

/* one step of OMSimulator's loop: h = min(Ts, stop - t), inputs of sample round(t / Ts);
 * returns 0 when the run is over */
static int master_step(run_t *r) {
    double h;
    long k;
    if (!(r->t < stop_t)) return 0;
    h = stop_t - r->t < Ts ? stop_t - r->t : Ts;
    k = (long)floor(r->t / Ts + 0.5);
    if (k >= K) k = K - 1;
    if (k < 0) k = 0;
    if (K) set(r->c, rows + (size_t)k * (size_t)nin);
    do_step(r->c, r->t, h);
    if (h < 0.5 * Ts) {
        r->remainders += 1;
        printf("remainder %.17g\n", h);
    }
    r->t += h;
    record(r);
    r->tt[r->steps + 1] = r->t;
    r->steps += 1;
    return 1;
}

static void start(run_t *r, const char *name, long cap) {
    r->c = instantiate(name);
    r->t = 0.0;
    r->steps = r->remainders = 0;
    r->cap = cap;
    r->y = (double *)calloc((size_t)(cap + 1) * (size_t)nout, sizeof(double));
    r->tt = (double *)calloc((size_t)(cap + 1), sizeof(double));
    if (!r->y || !r->tt) die("out of memory");
    initialise(r->c);
    get(r->c, r->y);
}

static long compared;
static void same(const char *what, const double *a, const double *b, long n) {
    long i;
    for (i = 0; i < n; ++i)
        if (memcmp(a + i, b + i, sizeof(double)) != 0)
            die("%s: value %ld differs: %.17g vs %.17g", what, i, a[i], b[i]);
    compared += n;
}

static void read_input(void) {
    char key[64];
    int i;
    long j;
    while (scanf("%63s", key) == 1) {
        if (!strcmp(key, "end")) return;
        if (!strcmp(key, "lib") && scanf("%4095s", path) == 1) continue;
        if (!strcmp(key, "token") && scanf("%255s", token) == 1) continue;
        if (!strcmp(key, "Ts") && scanf("%lf", &Ts) == 1) continue;
        if (!strcmp(key, "stop") && scanf("%lf", &stop_t) == 1) continue;
        if (!strcmp(key, "state") && scanf("%d", &use_state) == 1) continue;
        if (!strcmp(key, "lag") && scanf("%d", &lag) == 1) continue;
        if (!strcmp(key, "out") && scanf("%d", &nout) == 1 && nout > 0 && nout <= MAXV) {
            for (i = 0; i < nout; ++i)
                if (scanf("%u", &vout[i]) != 1) die("bad out list");
            continue;
        }
        if (!strcmp(key, "in") && scanf("%d", &nin) == 1 && nin >= 0 && nin <= MAXV) {
            for (i = 0; i < nin; ++i)
                if (scanf("%u", &vin[i]) != 1) die("bad in list");
            continue;
        }
        if (!strcmp(key, "dd") && scanf("%d", &n_unk) == 1 && n_unk > 0 && n_unk <= MAXV) {
            for (i = 0; i < n_unk; ++i)
                if (scanf("%u", &vunk[i]) != 1) die("bad dd unknowns");
            if (scanf("%d", &n_kn) != 1 || n_kn < 1 || n_kn > MAXV) die("bad dd knowns");
            for (i = 0; i < n_kn; ++i)
                if (scanf("%u", &vkn[i]) != 1) die("bad dd knowns");
            continue;
        }
        if (!strcmp(key, "rows") && scanf("%ld", &K) == 1 && K >= 0 && K < 100000000L) {
            rows = (double *)calloc((size_t)(K * nin + 1), sizeof(double));
            if (!rows) die("out of memory");
            for (j = 0; j < K * nin; ++j)
                if (scanf("%lf", rows + j) != 1) die("bad rows");
            continue;
        }
        die("bad input at %s", key);
    }
    die("input not terminated by end");
}

int main(void) {
    run_t A, B, R;
    long cap, i, half;
    read_input();
    if (!(Ts > 0) || !(stop_t > 0) || !nout || !path[0] || !token[0]) die("incomplete input");
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) die("dlopen %s: %s", path, dlerror());
    load();
    cap = (long)(stop_t / Ts) + 3;
    start(&A, "A", cap);
    start(&B, "B", cap);
    /* side by side: A alone for `lag` steps, then A and B alternately */
    for (i = 0; i < lag; ++i) master_step(&A);
    for (;;) {
        int a = master_step(&A), b = master_step(&B);
        if (!a && !b) break;
    }
    if (A.steps != B.steps) die("A made %ld steps, B %ld", A.steps, B.steps);
    same("B vs A", B.y, A.y, (A.steps + 1) * nout);
    for (i = 0; i <= A.steps; ++i) {
        int j;
        printf("A %.17g", A.tt[i]);
        for (j = 0; j < nout; ++j) printf(" %.17g", A.y[(size_t)i * (size_t)nout + (size_t)j]);
        printf("\n");
    }
    if (n_kn) { /* A's partial derivatives at the end of its run, one column per known */
        double seed[MAXV], col[MAXV];
        int j, q;
        for (j = 0; j < n_kn; ++j) {
            for (q = 0; q < n_kn; ++q) seed[q] = q == j ? 1.0 : 0.0;
            dd(A.c, seed, col);
            printf("D %d", j);
            for (q = 0; q < n_unk; ++q) printf(" %.17g", col[q]);
            printf("\n");
        }
    }
    /* reset and re-initialise A: the same run */
    terminate(A.c);
    reset(A.c);
    R = A;
    R.t = 0.0;
    R.steps = R.remainders = 0;
    R.y = (double *)calloc((size_t)(cap + 1) * (size_t)nout, sizeof(double));
    R.tt = (double *)calloc((size_t)(cap + 1), sizeof(double));
    if (!R.y || !R.tt) die("out of memory");
    initialise(R.c);
    get(R.c, R.y);
    half = A.steps / 2;
    if (use_state) {
        fstate_t s = NULL, s2 = NULL;
        size_t n = 0;
        byte_t *bytes;
        double *y2 = (double *)calloc((size_t)(cap + 1) * (size_t)nout, sizeof(double));
        double t_half;
        long steps_half;
        if (!y2) die("out of memory");
        while (R.steps < half) master_step(&R);
        state_get(R.c, &s);
        t_half = R.t;
        steps_half = R.steps;
        while (master_step(&R)) {}
        same("rerun after reset vs A", R.y, A.y, (A.steps + 1) * nout);
        memcpy(y2, R.y, (size_t)(cap + 1) * (size_t)nout * sizeof(double));
        /* back to half way on the same instance: the second half again */
        state_set(R.c, s);
        R.t = t_half;
        R.steps = steps_half;
        memset(R.y + (size_t)(steps_half + 1) * (size_t)nout, 0,
               (size_t)(cap - steps_half) * (size_t)nout * sizeof(double));
        while (master_step(&R)) {}
        same("second half after setFMUstate", R.y, A.y, (A.steps + 1) * nout);
        /* serialised, freed, deserialised into B (which finished its own run) */
        state_size(R.c, s, &n);
        bytes = (byte_t *)malloc(n ? n : 1);
        if (!bytes) die("out of memory");
        state_ser(R.c, s, bytes, n);
        state_free(R.c, &s);
        if (s) die("freeFMUstate did not clear the state pointer");
        state_deser(B.c, bytes, n, &s2);
        free(bytes);
        state_set(B.c, s2);
        state_free(B.c, &s2);
        B.t = t_half;
        B.steps = steps_half;
        memset(B.y + (size_t)(steps_half + 1) * (size_t)nout, 0,
               (size_t)(cap - steps_half) * (size_t)nout * sizeof(double));
        while (master_step(&B)) {}
        same("second half on B from the deserialised state", B.y, A.y, (A.steps + 1) * nout);
        free(y2);
    } else {
        while (master_step(&R)) {}
        same("rerun after reset vs A", R.y, A.y, (A.steps + 1) * nout);
    }
    terminate(R.c);
    terminate(B.c);
    free_inst(R.c);
    free_inst(B.c);
    free(A.y); free(B.y); free(R.y); free(A.tt); free(B.tt); free(R.tt); free(rows);
    dlclose(lib);
    printf("ok steps %ld remainders %ld compared %ld\n", A.steps, A.remainders,
           compared);
    return 0;
}
