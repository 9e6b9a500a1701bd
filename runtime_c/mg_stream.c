/* mg_stream.c - the feedforward as a filter: tip samples on stdin, torques out.
 *
 * Built per model by `modelgen stream` (-DMODEL_HEADER="<m>_model.h" -DMODEL=<m>_model).
 * argv: ff (modified-tip | inner-outer | rigid), mu, lambda, d, zeta, rigid_damping, Ts,
 * theta0[N] (inner-outer: full model, d's singular values clamped at 0.05).
 * Each input line: p_d, pd_d, pdd_d (n_out numbers each; spaces or commas; '#' comments).
 * Each output line: tau_ff[N] theta_d[N] thetad_d[N] p_ff[n_out], or on a bad sample
 * a message on stderr naming the line (the controller would hold its last torque).
 * Exit status: 0, 1 if any sample failed, 2 on bad arguments. */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include MODEL_HEADER
#include "mg_mtip.h"
#include "mg_rigid.h"

#define MAXN 64
#define RW 65536
#define IW 1024

static int parse_line(char *s, double *x, int want) {
    int got = 0;
    char *end;
    while (*s) {
        while (*s && (isspace((unsigned char)*s) || *s == ',')) ++s;
        if (!*s || *s == '#') break;
        if (got == want) return -1;
        x[got] = strtod(s, &end);
        if (end == s) return -1;
        s = end;
        ++got;
    }
    return got;
}

int main(int argc, char **argv) {
    static double rw[RW], D[MAXN * MAXN], dw[2 * MAXN * MAXN + MAXN];
    static mg_int iw[IW];
    const mg_model *m = &MODEL;
    int N = m->n_joints, no = m->n_out, n = m->n_q, rigid, io, i, st, bad = 0;
    double x[3 * MAXN], th0[MAXN], tau[MAXN], th[MAXN], thd[MAXN], pff[MAXN];
    char line[4096];
    long ln = 0;
    mg_mtip mt;
    mg_rigid rg;
    mg_mtip_params p;
    mg_worksize ws;
    if (argc != 8 + N || n > MAXN) {
        fprintf(stderr, "usage: %s modified-tip|inner-outer|rigid mu lambda d zeta rigid_damping Ts theta0[%d]\n",
                argv[0], N);
        return 2;
    }
    rigid = strcmp(argv[1], "rigid") == 0;
    io = strcmp(argv[1], "inner-outer") == 0;
    if (!rigid && !io && strcmp(argv[1], "modified-tip") != 0) {
        fprintf(stderr, "unknown feedforward '%s'\n", argv[1]);
        return 2;
    }
    for (i = 0; i < N; ++i) th0[i] = atof(argv[8 + i]);
    ws = rigid ? mg_rigid_work_size(m) : mg_mtip_work_size(m);
    if (ws.n_real > RW || ws.n_int > IW) { fprintf(stderr, "workspace too small\n"); return 2; }
    if (rigid) {
        st = mg_rigid_init(&rg, m, th0, rw, RW, iw, IW);
    } else {
        st = mg_damping(m, atof(argv[4]), atof(argv[5]), atof(argv[6]), D, dw,
                        sizeof dw / sizeof dw[0]);
        p.mu = atof(argv[2]); p.lambda = atof(argv[3]); p.D = D; p.Ts = atof(argv[7]);
        if (!st && io) {
            mg_io_params q;
            q.lambda = p.lambda; q.Ts = p.Ts; q.D = D; q.sigma_min = 0.05; q.delta = 1e-6;
            st = mg_io_init(&mt, m, &q, th0, rw, RW, iw, IW);
        } else if (!st) {
            st = mg_mtip_init(&mt, m, &p, th0, rw, RW, iw, IW);
        }
    }
    if (st) { fprintf(stderr, "init: %s\n", mg_status_str(st)); return 2; }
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
            fprintf(stderr, "line %ld: expected %d numbers (p, pd, pdd), got %s\n", ln, 3 * no,
                    got < 0 ? "something else" : "fewer");
            bad = 1;
            continue;
        }
        st = rigid ? mg_rigid_step(&rg, x, x + no, x + 2 * no, tau, th, thd, pff)
                   : mg_mtip_step(&mt, x, x + no, x + 2 * no, tau, th, thd, pff);
        if (st) {
            fprintf(stderr, "line %ld: %s\n", ln, mg_status_str(st));
            bad = 1;
            continue;
        }
        for (i = 0; i < N; ++i) printf("%.17g ", tau[i]);
        for (i = 0; i < N; ++i) printf("%.17g ", th[i]);
        for (i = 0; i < N; ++i) printf("%.17g ", thd[i]);
        for (i = 0; i < no; ++i) printf(i + 1 < no ? "%.17g " : "%.17g\n", pff[i]);
        fflush(stdout);
    }
    return bad;
}
