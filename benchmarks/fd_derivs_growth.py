"""Growth of `fd_derivs` with the model size: CasADi instructions per call (each one C
statement of the generated code; deterministic) of the one-piece straight-line form
(used up to FD_DERIVS_MAX_NQ coordinates) and of the calls form above it
(modelgen/planar/functions.py `_fd_derivs_large`), on the family of benchmarks/growth.py
(thesis-3dof with K modes per arm, n_q = 3 + 2 K).

    python3 benchmarks/fd_derivs_growth.py [--modes 2 4 ... 16] [--straight-max K]

Per size: the calls form's instructions executed per call (the factor and qdd, dID/dq of
the Lagrangian form, 2 C + D, M^-1 B, and 2 n_q solves), its code size (each distinct
function once: the solve function is emitted once and called 2 n_q times), the part of
the executed count spent in the solves, and the straight-line form's instructions (for
K <= --straight-max, default 11: it is slow to build beyond). Then the exponent b of
count ~ a n_q^b (least squares on the logarithms) of each column. Pieces are counted
unsplit (`chunked` cuts a large piece into C functions with the same instructions).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from growth import fit  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--modes", type=int, nargs="+", default=[2, 4, 6, 8, 10, 12, 14, 16])
    ap.add_argument("--straight-max", type=int, default=11)
    a = ap.parse_args()
    if len(a.modes) < 2 or min(a.modes) < 1:
        ap.error("--modes: at least two mode counts >= 1")
    import casadi as ca

    from modelgen.description import spec
    from modelgen.dynamics import derivatives, forward_dynamics
    from modelgen.planar import functions as pf
    from modelgen.planar.chain import derive
    pf.chunked = lambda g, part=pf.PART: g          # count the pieces unsplit
    rows = []
    for K in a.modes:
        r = spec.load("thesis-3dof").with_modes(K)
        dv = derive(r)
        q, qd, n, N = dv.q, dv.qd, dv.n, r.n_joints
        M, h = dv.composite.M, dv.composite.h
        Kd, D = ca.DM(dv.K), ca.DM(dv.D)
        tau = ca.SX.sym("tau", N)
        B = ca.vertcat(ca.SX.eye(N), ca.SX(n - N, N))
        qdd, factor = forward_dynamics(M, h + Kd @ q + D @ qd, B, tau)
        t0 = time.perf_counter()
        g = pf._fd_derivs_large(dv, r.cname, tau, qdd, factor, B, "")
        t_calls = time.perf_counter() - t0
        executed = sum(c.fn.n_instructions() for c in g.calls)
        solves = sum(c.fn.n_instructions() for c in g.calls if c.fn.name().endswith("_solve"))
        code = sum(f.n_instructions() for f in {c.fn.name(): c.fn for c in g.calls}.values())
        straight = t_straight = None
        if K <= a.straight_max:
            t0 = time.perf_counter()
            aa = ca.SX.sym("a", n)
            inv = ca.Function("inverse_dynamics", [q, qd, aa], [M @ aa + h + Kd @ q + D @ qd])
            outs = derivatives(inv, q, qd, qdd, factor, B)
            straight = ca.Function("s", [q, qd, tau], [qdd, *outs],
                                   {"cse": True}).n_instructions()
            t_straight = time.perf_counter() - t0
        rows.append((K, n, executed, code, solves, straight, t_calls, t_straight))
        print(f"K = {K:2d}  n_q = {n:2d}: calls form {executed} executed, {code} code "
              f"({solves} in the solves; built in {t_calls:.1f} s); straight-line "
              f"{straight if straight is not None else '-'}"
              + (f" (built in {t_straight:.1f} s)" if t_straight is not None else ""),
              flush=True)
    ns = [r[1] for r in rows]
    print("| K | n_q | calls form: executed | code | solves | straight-line |")
    print("|---|---|---|---|---|---|")
    for K, n, e, c, s, st, *_ in rows:
        print(f"| {K} | {n} | {e} | {c} | {s} | {st if st is not None else '-'} |")
    print(f"exponents over n_q = {ns[0]}..{ns[-1]}: executed {fit(ns, [r[2] for r in rows]):.2f}, "
          f"code {fit(ns, [r[3] for r in rows]):.2f}, executed without the solves "
          f"{fit(ns, [r[2] - r[4] for r in rows]):.2f}")
    st = [(r[1], r[5]) for r in rows if r[5] is not None]
    if len(st) >= 2:
        print(f"straight-line over n_q = {st[0][0]}..{st[-1][0]}: "
              f"{fit([x for x, _ in st], [y for _, y in st]):.2f}")


if __name__ == "__main__":
    main()
