/* Times one model function called from C in a loop, through the model descriptor.
 * Build: cc -O2 -DMODEL_HEADER='"thesis_3dof_model.h"' -DMODEL=thesis_3dof_model \
 *           bench_bundle.c <m>_casadi.c <m>_model.c -lm
 * Prints the median over REPEATS of the time per call in ns, and every repeat. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include MODEL_HEADER
#include "mg_bench.h"

#define NSTATES 64
#define REPEATS 9
#define CALLS 200000

int main(void) {
  const mg_model *m = &MODEL;
  static double q[NSTATES][64], qd[NSTATES][64];
  static double out[5][4096];
  static mg_int iw[4096];
  static double w[65536];
  double t[REPEATS], sink = 0;
  const double *arg[2];
  double *res[5];
  unsigned long s = 1;
  int i, k, r;
  if (m->n_q > 64 || m->sz_w > 65536 || m->sz_iw > 4096) return 2;
  for (k = 0; k < NSTATES; ++k)
    for (i = 0; i < m->n_q; ++i) {
      q[k][i] = bench_uniform(&s) * (i < m->n_joints ? 6 : 0.02);
      qd[k][i] = bench_uniform(&s) * 2;
    }
  for (i = 0; i < 5; ++i) res[i] = out[i];
  for (r = 0; r < REPEATS; ++r) {
    double t0 = bench_now();
    for (i = 0; i < CALLS; ++i) {
      arg[0] = q[i & (NSTATES - 1)]; arg[1] = qd[i & (NSTATES - 1)];
      if (m->bundle.eval(arg, res, iw, w, 0)) return 1;
      sink += out[0][0];
    }
    t[r] = (bench_now() - t0) / CALLS * 1e9;
  }
  bench_sort(t, REPEATS);
  printf("median_ns %.1f min_ns %.1f max_ns %.1f sink %g\n", t[REPEATS / 2], t[0], t[REPEATS - 1], sink);
  return 0;
}
