"""Forward dynamics and its derivatives as CasADi SX expressions, shared by the planar and
the spatial models (docs/forward_dynamics.md).

For a model with mass matrix M(q) (symmetric positive definite) and inverse dynamics
ID(q, qd, a) = M(q) a + n(q, qd) (n: everything that does not depend on a: Coriolis,
gravity, K q, D qd, minus the input map's B tau),

    qdd = M^-1 (B tau - n),
    d qdd / dx = -M^-1 d ID(q, qd, a) / dx   at a = qdd (fixed),  x = q, qd,
    d qdd / d tau = M^-1 B.

M is factorised once, symbolically, as M = L diag(d) L^T (L unit lower triangular, no
square roots): the factor's entries are SX expressions that CSE shares between qdd and
every column of the derivatives, and a structurally zero entry of M (or of a partial
sum) is never multiplied, so a sparse M costs only its fill-in. No inverse is formed:
each right-hand side is one forward substitution, a scaling by 1/d and one backward
substitution.
"""
from __future__ import annotations

import casadi as ca


def ldl(M: ca.SX):
    """Unit lower L (as rows of lists, None where structurally zero) and 1/d of
    M = L diag(d) L^T, M symmetric (only its lower triangle is read)."""
    n = M.size1()
    L = [[None] * n for _ in range(n)]
    d, dinv = [None] * n, [None] * n
    for j in range(n):
        # v_k = L_jk d_k for the nonzero L_jk
        v = [(k, L[j][k] * d[k]) for k in range(j) if L[j][k] is not None]
        s = M[j, j]
        for k, vk in v:
            s = s - L[j][k] * vk
        d[j] = s
        dinv[j] = 1 / s
        for i in range(j + 1, n):
            s = M[i, j]
            nz = not s.is_zero()
            for k, vk in v:
                if L[i][k] is not None:
                    s = s - L[i][k] * vk
                    nz = True
            L[i][j] = s * dinv[j] if nz else None
    return L, dinv


def ldl_solve(L, dinv, B: ca.SX) -> ca.SX:
    """M^-1 B from the factor of `ldl`, B n x m (row operations on all m columns)."""
    n = len(dinv)
    rows = [B[i, :] for i in range(n)]
    for i in range(n):                          # L y = B
        for k in range(i):
            if L[i][k] is not None:
                rows[i] = rows[i] - L[i][k] * rows[k]
    rows = [rows[i] * dinv[i] for i in range(n)]   # diag(d) z = y
    for i in range(n - 1, -1, -1):              # L^T x = z
        for k in range(i + 1, n):
            if L[k][i] is not None:
                rows[i] = rows[i] - L[k][i] * rows[k]
    return ca.vertcat(*rows)


def forward_dynamics(M: ca.SX, rest: ca.SX, B: ca.SX, tau: ca.SX):
    """(qdd, factor): qdd = M^-1 (B tau - rest)."""
    L, dinv = ldl(M)
    return ldl_solve(L, dinv, B @ tau - rest), (L, dinv)


def derivatives(inverse: ca.Function, q: ca.SX, qd: ca.SX, qdd: ca.SX, factor, B: ca.SX):
    """(dqdd/dq, dqdd/dqd, dqdd/dtau) from `inverse` (q, qd, a) -> ID (without B tau),
    differentiated with a held fixed and evaluated at a = qdd, and the factor of M."""
    n = q.numel()
    a = ca.SX.sym("a", n)
    idv = inverse(q, qd, a)
    grads = ca.Function("id_derivs", [q, qd, a], [ca.jacobian(idv, q), ca.jacobian(idv, qd)],
                        {"cse": True})
    Gq, Gqd = grads(q, qd, qdd)
    X = ldl_solve(*factor, ca.horzcat(-Gq, -Gqd, B))
    return X[:, :n], X[:, n:2 * n], X[:, 2 * n:]
