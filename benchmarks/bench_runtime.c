/* Times the runtime step functions for one model over the line-type manoeuvre built in
 * (a quintic between the first and last sample given on the command line).
 * Build: cc -O2 -DMODEL_HEADER='"<m>_model.h"' -DMODEL=<m>_model -I gen -I runtime_c ...
 * argv: theta0[N] p_start[n_out] p_end[n_out] theta_star[N]
 * Prints, per kind, the median over REPEATS runs of the mean time per step (ns).
 *
 * With -DMG_COUNT_INSTRUCTIONS (benchmarks/instructions.py, run under valgrind
 * --tool=callgrind --collect-atstart=no): one run of COUNT_STEPS steps per kind, each
 * bracketed by callgrind's client requests, so that callgrind counts the instructions of
 * the steps alone (not the init, nor the I/O) and dumps them under the kind's name; also
 * COUNT_CALLS calls of the model bundle and of mg_care0. Instruction counts are
 * deterministic: the same binary on the same input gives the same count on any load. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include MODEL_HEADER
#include "mg_bench.h"
#include "mg_loop.h"
#include "mg_mtip.h"
#include "mg_rigid.h"
#include "mg_sdre.h"

#define MAXN 72
#define RW (1 << 20)
#define IW (1 << 16)
#ifdef MG_COUNT_INSTRUCTIONS
#include <valgrind/callgrind.h>
#ifndef MG_COUNT_STEPS /* overridable for profiling large models (benchmarks/instructions.py uses 500) */
#define MG_COUNT_STEPS 500
#endif
#define STEPS MG_COUNT_STEPS
#define REPEATS 1
#define COUNT_CALLS 100
#define COUNT_ON() CALLGRIND_TOGGLE_COLLECT
#define COUNT_OFF(name) do { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_DUMP_STATS_AT(name); } while (0)
#else
#ifndef MG_BENCH_STEPS /* overridable for large models (the line manoeuvre's first steps) */
#define MG_BENCH_STEPS 2500
#endif
#define STEPS MG_BENCH_STEPS
#define REPEATS 7
#define COUNT_ON() ((void)0)
#define COUNT_OFF(name) ((void)0)
#endif

static double p_s[MAXN], p_f[MAXN], P[STEPS][MAXN], PD[STEPS][MAXN], PDD[STEPS][MAXN];

static void make_samples(int no) {
  int k, i;
  for (k = 0; k < STEPS; ++k) {
    double t = k * 1e-3, tf = 1.5, s = t / tf > 1 ? 1 : t / tf;
    double a = s * s * s * (10 - 15 * s + 6 * s * s);
    double b = t < tf ? 30 * s * s * (1 - 2 * s + s * s) / tf : 0;
    double c = t < tf ? 60 * s * (1 - 3 * s + 2 * s * s) / (tf * tf) : 0;
    for (i = 0; i < no; ++i) {
      P[k][i] = p_s[i] + (p_f[i] - p_s[i]) * a;
      PD[k][i] = (p_f[i] - p_s[i]) * b;
      PDD[k][i] = (p_f[i] - p_s[i]) * c;
    }
  }
}

static double rw[RW], rw2[RW], D[MAXN * MAXN], dw[2 * MAXN * MAXN + MAXN];
static mg_int iw[IW], iw2[IW];

int main(int argc, char **argv) {
  const mg_model *m = &MODEL;
  int N = m->n_joints, no = m->n_out, i, r, kind, st;
  long k;
  double th0[MAXN], ths[MAXN], tau[MAXN], th[MAXN], thd[MAXN], pff[MAXN], t[REPEATS];
  const char *names[6] = {"modified-tip full", "modified-tip modal", "rigid inverse",
                          "plant + PD loop", "inner-outer full", "inner-outer modal"};
  if (argc != 1 + 2 * N + 2 * no) { fprintf(stderr, "bad arguments\n"); return 2; }
  for (i = 0; i < N; ++i) th0[i] = atof(argv[1 + i]);
  for (i = 0; i < no; ++i) { p_s[i] = atof(argv[1 + N + i]); p_f[i] = atof(argv[1 + N + no + i]); }
  for (i = 0; i < N; ++i) ths[i] = atof(argv[1 + N + 2 * no + i]);
  make_samples(no);
  st = mg_damping(m, 0.03, 0, 0.01, D, dw, sizeof dw / sizeof dw[0]);
  if (st) return 1;
  for (kind = 0; kind < 6; ++kind) {
    for (r = 0; r < REPEATS; ++r) {
      mg_mtip ff; mg_rigid rg; mg_loop lo;
      double t0, Kp[MAXN], Kd[MAXN];
      for (i = 0; i < N; ++i) { Kp[i] = 50; Kd[i] = 20; tau[i] = 0; th[i] = th0[i]; thd[i] = 0; }
      if (kind == 0) {
        mg_mtip_params p; p.mu = 0.75; p.lambda = 30; p.D = D; p.Ts = 1e-3;
        st = mg_mtip_init(&ff, m, &p, th0, rw, RW, iw, IW);
      } else if (kind == 1) {
        mg_mtip_modal_params p; p.mu = 0.75; p.lambda = 30; p.Ts = 1e-3; p.damping = 0; p.zeta = 0.5;
        p.joint_damping = 0.01; p.theta_star = ths;
        st = mg_mtip_init_modal(&ff, m, &p, th0, rw, RW, iw, IW);
      } else if (kind == 2) {
        st = mg_rigid_init(&rg, m, th0, rw, RW, iw, IW);
      } else if (kind == 4) {
        mg_io_params p; p.lambda = 30; p.Ts = 1e-3; p.D = D; p.sigma_min = 0.05; p.delta = 1e-6;
        st = mg_io_init(&ff, m, &p, th0, rw, RW, iw, IW);
      } else if (kind == 5) {
        mg_io_params p; mg_mtip_modal_params q;
        p.lambda = 30; p.Ts = 1e-3; p.D = D; p.sigma_min = 0.05; p.delta = 1e-6;
        q.mu = 1; q.lambda = 30; q.Ts = 1e-3; q.damping = 0; q.zeta = 0.5; q.joint_damping = 0.01; q.theta_star = ths;
        st = mg_io_init_modal(&ff, m, &p, &q, th0, rw, RW, iw, IW);
      } else {
        mg_loop_params lp; lp.Kp = Kp; lp.Kd = Kd; lp.Ts = 1e-3; lp.tau_max = 0; lp.quantum = 0;
        lp.noise = 0; lp.seed = 0;
        lp.friction = NULL; lp.bandwidth = 0; lp.delay = 0;
        st = mg_loop_init(&lo, m, &lp, th0, rw2, RW, iw2, IW);
      }
      if (st) { fprintf(stderr, "%s init: %s\n", names[kind], mg_status_str(st)); return 1; }
      t0 = bench_now();
      COUNT_ON();
      for (k = 0; k < STEPS; ++k) {
        if (kind <= 1 || kind >= 4) st = mg_mtip_step(&ff, P[k], PD[k], PDD[k], tau, th, thd, pff);
        else if (kind == 2) st = mg_rigid_step(&rg, P[k], PD[k], PDD[k], tau, th, thd, pff);
        else st = mg_loop_step(&lo, tau, th, thd, pff, NULL, NULL);
        if (st) { fprintf(stderr, "%s step %ld: %s\n", names[kind], k, mg_status_str(st)); return 1; }
      }
      COUNT_OFF(names[kind]);
      t[r] = (bench_now() - t0) / STEPS * 1e9;
    }
    bench_sort(t, REPEATS);
    printf("%s: median_ns %.0f min_ns %.0f max_ns %.0f\n", names[kind], t[REPEATS / 2], t[0],
           t[REPEATS - 1]);
  }
  { /* one SDRE solve on the full-model A~, b d^-1 at the start (at rest: unstable zeros) */
    static double A[MAXN * MAXN], Bt[MAXN * MAXN], P[MAXN * MAXN], cw[16 * MAXN * MAXN + 16 * MAXN];
    mg_mtip ff; mg_io_params p; int nx, rank;
    p.lambda = 30; p.Ts = 1e-3; p.D = D; p.sigma_min = 0.05; p.delta = 1e-6;
    st = mg_io_init(&ff, m, &p, th0, rw, RW, iw, IW);
    for (k = 0; k < 1 && !st; ++k) st = mg_mtip_step(&ff, PD[k], PD[k], PDD[k], tau, th, thd, pff);
    if (st) return 1;
    nx = ff.nx;
    for (i = 0; i < nx * nx; ++i) A[i] = ff.Atl[i];
    for (i = 0; i < nx * N; ++i) Bt[i] = ff.Bt[i];
#ifdef MG_COUNT_INSTRUCTIONS
    COUNT_ON();
    for (k = 0; k < COUNT_CALLS; ++k) st |= mg_care0(nx, N, A, Bt, 1e-6, P, &rank, cw, sizeof cw / sizeof cw[0]);
    COUNT_OFF("SDRE solve");
    printf("SDRE rank %d, n %d\n", rank, nx);
    { /* the bundle (M, h, p, J, Jdot qd) at the states of the inner-outer run */
      const mg_real *arg[2];
      mg_real *res[5];
      arg[0] = ff.z; arg[1] = ff.z + ff.n;
      res[0] = ff.M; res[1] = ff.h; res[2] = ff.pn; res[3] = ff.J; res[4] = ff.jdq;
      COUNT_ON();
      for (k = 0; k < COUNT_CALLS; ++k) st |= mg_call(&m->bundle, arg, res, ff.miw, ff.mw);
      COUNT_OFF("model bundle");
    }
    if (st) return 1;
    return 0;
#endif
    for (r = 0; r < REPEATS; ++r) {
      double t0 = bench_now();
      for (k = 0; k < 2000; ++k) st |= mg_care0(nx, N, A, Bt, 1e-6, P, &rank, cw, sizeof cw / sizeof cw[0]);
      t[r] = (bench_now() - t0) / 2000 * 1e9;
    }
    if (st) return 1;
    bench_sort(t, REPEATS);
    printf("SDRE solve (n = %d, rank %d): median_ns %.0f min_ns %.0f max_ns %.0f\n", nx, rank,
           t[REPEATS / 2], t[0], t[REPEATS - 1]);
  }
  return 0;
}
