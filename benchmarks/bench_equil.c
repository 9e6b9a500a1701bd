/* Times mg_equilibrium (mg_equil.h) from C at varied joint angles.
 * Build: cc -O2 -DMODEL_HEADER='"<m>_model.h"' -DMODEL=<m>_model bench_equil.c mg_equil.c
 *           mg_linalg.c <m>_casadi.c <m>_model.c -lm
 * Prints the median over REPEATS of the time per solve in ns, the minimum, the maximum and
 * the Newton steps of the last solve. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include MODEL_HEADER
#include "mg_bench.h"
#include "mg_equil.h"

#define NSTATES 64
#define REPEATS 9
#define CALLS 2000

int main(void) {
  const mg_model *m = &MODEL;
  static double th[NSTATES][16], q[64], tau[16], rw[1 << 16];
  static mg_int iw[1 << 12];
  double t[REPEATS], sink = 0;
  mg_worksize ws = mg_equilibrium_work_size(m);
  unsigned long s = 1;
  int i, k, r, it = 0, st = 0;
  if (m->n_q > 64 || m->n_joints > 16 || ws.n_real > (1u << 16) || ws.n_int > (1u << 12))
    return 2;
  for (k = 0; k < NSTATES; ++k)
    for (i = 0; i < m->n_joints; ++i) {
      th[k][i] = bench_uniform(&s) * 6;
    }
  for (r = 0; r < REPEATS; ++r) {
    double t0 = bench_now();
    for (k = 0; k < CALLS; ++k) {
      st |= mg_equilibrium(m, th[k % NSTATES], q, tau, &it, rw, ws.n_real, iw, ws.n_int);
      sink += q[m->n_q - 1];
    }
    t[r] = (bench_now() - t0) / CALLS * 1e9;
  }
  bench_sort(t, REPEATS);
  printf("median %.1f min %.1f max %.1f steps %d status %d %g\n", t[REPEATS / 2], t[0],
         t[REPEATS - 1], it, st, sink * 0);
  return st ? 1 : 0;
}
