/* mg_stream.c - the feedforward as a filter: tip samples on stdin, torques out.
 *
 * Built per model by `modelgen stream` (-DMODEL_HEADER="<m>_model.h" -DMODEL=<m>_model).
 * argv: METHOD key=value... theta0=a,b,... where METHOD is a row of the feedforward table
 * (mg_ff.h) and the keys are the fields of mg_ff_args (mu, lambda, Ts, damping, zeta,
 * joint_damping, sigma_min, delta; defaults mg_ff_defaults()), plus theta_star=... for the
 * modal rows (default theta0). The former key d is refused with its new name, damping.
 * Each input line: p_d, pd_d, pdd_d (n_out numbers each; spaces or commas; '#' comments).
 * Each output line: tau_ff[N] theta_d[N] thetad_d[N] p_ff[n_out], or on a bad sample
 * a message on stderr naming the line (the controller would hold its last torque).
 * Exit status: 0, 1 if any sample failed, 2 on bad arguments or when the output cannot
 * be written (a full disk, a closed file: reported on stderr, nothing further read). */
#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include MODEL_HEADER
#include "mg_ff.h"

#define MAXN 64
#define RW 262144
#define IW 2048

/* "a,b,c" -> exactly n doubles; 0 on success */
static int parse_list(const char *s, mg_real *x, int n) {
    int i;
    char *end;
    for (i = 0; i < n; ++i) {
        x[i] = mg_strtor(s, &end);
        if (end == s) return -1;
        s = end;
        if (i + 1 < n) {
            if (*s != ',') return -1;
            ++s;
        }
    }
    return *s ? -1 : 0;
}

/* key=value into the argument struct; 0 on success */
static int parse_arg(const char *kv, mg_ff_args *a, mg_real *th0, int *have_th0, mg_real *ths,
                     int *have_ths, int N) {
    static const char *const keys[] = {"mu", "lambda", "Ts", "damping", "zeta", "joint_damping",
                                       "sigma_min", "delta"};
    mg_real *const vals[] = {&a->mu, &a->lambda, &a->Ts, &a->damping, &a->zeta, &a->joint_damping,
                            &a->sigma_min, &a->delta};
    const char *eq = strchr(kv, '=');
    size_t k, len;
    char *end;
    if (!eq) return -1;
    len = (size_t)(eq - kv);
    if (len == 6 && strncmp(kv, "theta0", 6) == 0) {
        *have_th0 = 1;
        return parse_list(eq + 1, th0, N);
    }
    if (len == 10 && strncmp(kv, "theta_star", 10) == 0) {
        *have_ths = 1;
        return parse_list(eq + 1, ths, N);
    }
    for (k = 0; k < sizeof keys / sizeof keys[0]; ++k)
        if (strlen(keys[k]) == len && strncmp(kv, keys[k], len) == 0) {
            *vals[k] = mg_strtor(eq + 1, &end);
            return (end == eq + 1 || *end) ? -1 : 0;
        }
    return -1;
}

/* The output could not be written (errno from the failed write): say so, exit 2. */
static int write_failed(long ln)
{
    int e = errno;
    fprintf(stderr, "modelgen: error: the output (stdout), at input line %ld: %s\n", ln,
            e ? strerror(e) : "write error");
    return 2;
}

/* The numbers of one input line into x (at most want of them are stored); returns how
 * many the line holds, or -1 if something that is not a number comes before a comment. */
static int parse_line(char *s, mg_real *x, int want) {
    int got = 0;
    char *end;
    while (*s) {
        mg_real v;
        while (*s && (isspace((unsigned char)*s) || *s == ',')) ++s;
        if (!*s || *s == '#') break;
        v = mg_strtor(s, &end);
        if (end == s) return -1;
        if (got < want) x[got] = v;
        s = end;
        ++got;
    }
    return got;
}

int main(int argc, char **argv) {
    static mg_real rw[RW];
    static mg_int iw[IW];
    const mg_model *m = &MODEL;
    const mg_ff_method *ff;
    mg_ff_args a = mg_ff_defaults();
    mg_ff_state state;
    mg_worksize ws;
    int N = m->n_joints, no = m->n_out, n = m->n_q, i, st, bad = 0, have_th0 = 0, have_ths = 0;
    mg_real x[3 * MAXN], th0[MAXN], ths[MAXN], tau[MAXN], th[MAXN], thd[MAXN], pff[MAXN];
    char line[4096];
    long ln = 0;
    if (argc < 3 || n > MAXN) {
        fprintf(stderr, "usage: %s METHOD [key=value ...] theta0=a,b,...\n", argv[0]);
        return 2;
    }
    if (!(ff = mg_ff_find(argv[1]))) {
        fprintf(stderr, "unknown feedforward '%s'; the table has:", argv[1]);
        for (i = 0; i < mg_ff_count(); ++i) fprintf(stderr, " %s", mg_ff_method_at(i)->name);
        fprintf(stderr, "\n");
        return 2;
    }
    for (i = 2; i < argc; ++i) {
        if (strncmp(argv[i], "d=", 2) == 0) {
            fprintf(stderr, "bad argument '%s': the key d is renamed damping\n", argv[i]);
            return 2;
        }
        if (parse_arg(argv[i], &a, th0, &have_th0, ths, &have_ths, N)) {
            fprintf(stderr, "bad argument '%s' (key=value, lists of %d for theta0/theta_star)\n",
                    argv[i], N);
            return 2;
        }
    }
    if (!have_th0) { fprintf(stderr, "theta0=... (%d joint angles) is required\n", N); return 2; }
    if (have_ths) a.theta_star = ths;
    ws = ff->work_size(m);
    if (ws.n_real > RW || ws.n_int > IW) { fprintf(stderr, "workspace too small\n"); return 2; }
    if ((st = ff->init(&state, m, &a, th0, rw, RW, iw, IW))) {
        fprintf(stderr, "init: %s\n", mg_status_str(st));
        return 2;
    }
    while (fgets(line, sizeof line, stdin)) {
        int got;
        ++ln;
        if (!strchr(line, '\n') && !feof(stdin)) {
            fprintf(stderr, "line %ld: too long\n", ln); bad = 1;
            while (fgets(line, sizeof line, stdin) && !strchr(line, '\n')) {}
            continue;
        }
        got = parse_line(line, x, 3 * no);
        if (got == 0) continue;
        if (got != 3 * no) {
            if (got < 0)
                fprintf(stderr, "line %ld: expected %d numbers (p, pd, pdd), got text that is "
                        "not a number\n", ln, 3 * no);
            else
                fprintf(stderr, "line %ld: expected %d numbers (p, pd, pdd), got %d\n", ln,
                        3 * no, got);
            bad = 1;
            continue;
        }
        st = ff->step(&state, x, x + no, x + 2 * no, tau, th, thd, pff);
        if (st) {
            fprintf(stderr, "line %ld: %s\n", ln, mg_status_str(st));
            bad = 1;
            continue;
        }
        /* + 0.0: -0.0 prints as 0 (IEEE: -0 + +0 = +0 when rounding to nearest) */
        for (i = 0; i < N; ++i) printf("%.17g ", (double)tau[i] + 0.0);
        for (i = 0; i < N; ++i) printf("%.17g ", (double)th[i] + 0.0);
        for (i = 0; i < N; ++i) printf("%.17g ", (double)thd[i] + 0.0);
        for (i = 0; i < no; ++i)
            printf(i + 1 < no ? "%.17g " : "%.17g\n", (double)pff[i] + 0.0);
        if (fflush(stdout) != 0 || ferror(stdout)) return write_failed(ln);
    }
    if (fflush(stdout) != 0 || ferror(stdout)) return write_failed(ln);
    return bad;
}
