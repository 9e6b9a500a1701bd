"""The optimal noncausal feedforward: the torque sequence at the controller rate that
minimises the tip tracking error of the nominal model over the whole manoeuvre.

Problem (docs/optimal.md). The model is the full flexible planar model with the damping
the plant uses (the description's D; runtime_c/mg_loop.c simulates the same)

    M(q) a = B tau - h(q, v) - K q - D v,     q' = v,  v' = a,

started at rest at theta_0 (q_e = 0) at t = -preview, with the torque held over each
controller period Ts (zero-order hold, as the C loop applies it). The desired tip is
held at its first sample during the preview window [-preview, 0) and at its last
during the post window (T, T + post]. With e_k = p(q(t_k)) - p_d(t_k) and
tau_{-1} = 0 (the rest state holds with zero torque) the cost is

    J = sum_k Ts |e_k|^2 / e_ref^2 + w_rate sum_k Ts |(tau_k - tau_{k-1}) / Ts|^2 / e_ref^2

i.e. (1 / e_ref^2) (int |e|^2 dt + w_rate int |tau'|^2 dt) by the rectangle rule:
e in the output's units (m, rad; the coordinates of a pose are weighted alike),
w_rate in unit^2 s^2 / (N m)^2, e_ref = 1e-3 unit only scales J to O(1) for IPOPT.

Discretisation: one Radau IIA collocation interval per controller period (3 stages,
order 5, L-stable and stiffly accurate, so the elastic modes - up to about 460 rad/s on
thesis-3dof - are integrated accurately at Ts = 1 ms and the end state is the last
stage). Per interval the unknowns are the start state (q, v), the stage accelerations
a_j and the torque; the stage states are linear in them,

    V_j = v_0 + h sum_l A_jl a_l,   Q_j = q_0 + h sum_l A_jl V_l,

and the constraints are M(Q_j) a_j - f(Q_j, V_j, tau) = 0 (no inverse of M anywhere) and
continuity x_{k+1} = (Q_s, V_s). The derivatives are generated once per interval and
mapped over the horizon (see "the transcription" below), so the Jacobian and the exact
Hessian of the Lagrangian are block banded and sparse; IPOPT (MUMPS) solves the NLP.

Long horizons (more than AUTO_FULL intervals, or --window) are solved in overlapping
receding-horizon windows: each window is one NLP started from the state and torque the
previous one committed; its first window - overlap seconds are committed. The overlap
sets how closely the result agrees with the full-horizon optimum (docs/optimal.md).
"""
from __future__ import annotations

import contextlib
import io
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

E_REF = 1e-3               # scale of the tip error in J (unit of the output)
MAX_INTERVALS = 60_000     # per NLP (~40 variables per interval and joint on thesis-3dof)
MAX_HORIZON = 2_000_000    # intervals over the whole horizon (in receding-horizon windows)
MAX_WINDOWS = 1000         # NLPs per horizon (the automatic plan needs at most this many)
AUTO_FULL = 4000           # automatic: one NLP up to this many intervals, else windows
AUTO_WINDOW = 3000         # automatic window: this many intervals (at least 3 overlaps)
MAX_ITER = 200             # IPOPT iterations (the bundled manoeuvres need 3 to 5)
TOL = 1e-8                 # IPOPT tol: the scaled KKT error at which it stops
SQ6 = math.sqrt(6.0)


def _default(name: str) -> float:
    from modelgen.native.feedforward import PARAMS
    return PARAMS[name].default


OVERLAP = _default("overlap")   # s: default overlap of consecutive windows (docs/optimal.md)
# Radau IIA Butcher tableaux (c, A), stiffly accurate (c_s = 1, b = last row of A)
RADAU = {
    1: (np.array([1.0]), np.array([[1.0]])),          # implicit Euler
    2: (np.array([1 / 3, 1.0]), np.array([[5 / 12, -1 / 12], [3 / 4, 1 / 4]])),
    3: (np.array([(4 - SQ6) / 10, (4 + SQ6) / 10, 1.0]),
        np.array([[(88 - 7 * SQ6) / 360, (296 - 169 * SQ6) / 1800, (-2 + 3 * SQ6) / 225],
                  [(296 + 169 * SQ6) / 1800, (88 + 7 * SQ6) / 360, (-2 - 3 * SQ6) / 225],
                  [(16 - SQ6) / 36, (16 + SQ6) / 36, 1 / 9]])),
}


class OptimalFailed(RuntimeError):
    """IPOPT did not reach Solve_Succeeded; nothing is reported or written."""


@dataclass
class Solution:
    tau: np.ndarray          # (K, N) torque held over [t_k, t_k+1)
    q: np.ndarray            # (K, n) model state at t_k
    v: np.ndarray            # (K, n)
    p: np.ndarray            # (K, n_out) model tip at t_k
    status: str
    success: bool
    iterations: int
    tol: float
    solve_s: float
    build_s: float
    cost: float
    cost_tip: float
    cost_rate: float
    inf_pr: float = math.nan
    inf_du: float = math.nan
    n_var: int = 0
    n_con: int = 0
    stages: int = 3
    info: dict = field(default_factory=dict)


def extend(p_d: np.ndarray, Ts: float, preview: float, post: float):
    """The desired tip on the extended grid: p_d[0] for `preview` seconds before, p_d[-1]
    for `post` after (whole samples: round(preview / Ts)). Returns (p, n_pre, n_post)."""
    n_pre, n_post = int(round(preview / Ts)), int(round(post / Ts))
    p_d = np.asarray(p_d, float)
    p = np.vstack([np.repeat(p_d[:1], n_pre, 0), p_d, np.repeat(p_d[-1:], n_post, 0)])
    return p, n_pre, n_post


def _model(robot, Ts: float, stages: int):
    """The interval function F(x0, a, u) -> (defects, x1) and the tip p(q), as SX."""
    import casadi as ca
    from modelgen.planar.bodies import damping, stiffness
    from modelgen.planar.functions import functions
    f = {g.slot: g.fn for g in functions(robot)}
    n, N = robot.n_q, robot.n_joints
    K, D = stiffness(robot), damping(robot)          # the plant's own damping
    c, A = RADAU[stages]
    x0 = ca.SX.sym("x0", 2 * n)
    a = ca.SX.sym("a", n * stages)
    u = ca.SX.sym("u", N)
    q0, v0 = x0[:n], x0[n:]
    aj = [a[j * n:(j + 1) * n] for j in range(stages)]
    h = Ts
    V = [v0 + h * sum(A[j, l] * aj[l] for l in range(stages)) for j in range(stages)]
    Q = [q0 + h * sum(A[j, l] * V[l] for l in range(stages)) for j in range(stages)]
    Bu = ca.vertcat(u, ca.SX.zeros(n - N))
    Kd, Dd = ca.DM(K), ca.DM(D)
    g = []
    for j in range(stages):
        Mj = f["mass"](Q[j])
        hj = f["bias"](Q[j], V[j])
        g.append(ca.mtimes(Mj, aj[j]) - (Bu - hj - ca.mtimes(Kd, Q[j]) - ca.mtimes(Dd, V[j])))
    F = ca.Function("interval", [x0, a, u], [ca.vertcat(*g), ca.vertcat(Q[-1], V[-1])],
                    {"cse": True})
    qs = ca.SX.sym("q", n)
    P = ca.Function("tip", [qs], [f["fk"](qs)], {"cse": True})
    return F, P


# --------------------------------------------------------------------- the transcription
#
# The NLP is a sum of identical pieces, one per interval k, each a function of the local
# vector z_k = (x_k, u_{k-1}, w_k) with w_k = (x_{k+1}, a_k, u_k) the interval's own
# unknowns (x_0 and u_{-1} are parameters): its constraints c_k (the collocation defects
# and the continuity), its cost f_k (the tip error at x_{k+1} and the torque rate
# (u_k - u_{k-1}) / Ts) and the Lagrangian piece sigma f_k + lambda_k' c_k. The gradient,
# the constraint Jacobian and the Hessian of each piece are generated ONCE, symbolically
# (SX), for one interval; they are mapped over the horizon and their nonzeros scattered
# into the global sparse matrices by one constant sparse matrix each (entries that two
# pieces share, x_k and u_{k-1}, are summed). Nothing is differentiated at the size of
# the horizon and the whole NLP is never expanded to SX, so the construction costs a few
# milliseconds per thousand intervals plus IPOPT's own set-up, and evaluating the exact
# Hessian costs one small SX function per interval.

_PIECES: dict = {}
_NLPS: dict = {}
NLP_CACHE = 2             # solvers kept per process (a window length and the last one)


@dataclass
class _Pieces:
    n: int
    N: int
    no: int
    nx: int                # 2 n: (q, v)
    nw: int                # per interval: x_{k+1}, stages a_k, u_k
    nc: int                # constraints per interval
    iu: int                # offset of u_k in w_k
    fg: object             # (z, pd, wr) -> (f_tip, f_rate, c)
    grad: object           # (z, pd, wr) -> nonzeros of d f / d z
    jac: object            # (z) -> nonzeros of d c / d z
    hess: object           # (z, lam, sigma, pd, wr) -> nonzeros of triu d2 L / d z2
    sp_grad: np.ndarray    # local rows of the gradient's nonzeros
    sp_jac: tuple          # (rows, cols) of the Jacobian's nonzeros
    sp_hess: tuple         # (rows, cols), rows <= cols
    tip: object            # p(q)
    stages: int


def _pieces(robot, Ts: float, stages: int) -> _Pieces:
    key = (robot, float(Ts), stages, COMPILE)
    if key in _PIECES:
        return _PIECES[key]
    import casadi as ca
    F, P = _model(robot, Ts, stages)
    n, N, no = robot.n_q, robot.n_joints, robot.n_out
    nx = 2 * n
    nw = nx + stages * n + N
    iu = nx + stages * n
    z = ca.SX.sym("z", nx + N + nw)
    x0, up, w = z[:nx], z[nx:nx + N], z[nx + N:]
    x1, a, u = w[:nx], w[nx:iu], w[iu:]
    pd, wr, sig = ca.SX.sym("pd", no), ca.SX.sym("wr"), ca.SX.sym("sigma")
    G, X1 = F(x0, a, u)
    # defects scaled by h so the collocation residual is in units of velocity change
    c = ca.vertcat(Ts * G, x1 - X1)
    nc = c.numel()
    lam = ca.SX.sym("lam", nc)
    f_tip = Ts * ca.sumsqr(P(x1[:n]) - pd) / E_REF ** 2
    f_rate = wr * Ts * ca.sumsqr((u - up) / Ts) / E_REF ** 2
    f = f_tip + f_rate
    gr = ca.gradient(f, z)
    Jc = ca.jacobian(c, z)
    H = ca.triu(ca.hessian(sig * f + ca.dot(lam, c), z)[0])
    nzv = lambda m: ca.vertcat(*m.nonzeros())
    opt = {"cse": True}
    fns = {"fg": ca.Function("piece_fg", [z, pd, wr], [f_tip, f_rate, c], opt),
           "grad": ca.Function("piece_grad", [z, pd, wr], [nzv(gr)], opt),
           "jac": ca.Function("piece_jac", [z], [nzv(Jc)], opt),
           "hess": ca.Function("piece_hess", [z, lam, sig, pd, wr], [nzv(H)], opt)}
    for k in ("grad", "jac", "hess"):   # fg stays SX: IPOPT's interface differentiates it
        fns[k] = _compiled(fns[k]) or fns[k]
    pc = _Pieces(
        n=n, N=N, no=no, nx=nx, nw=nw, nc=nc, iu=iu, **fns,
        sp_grad=np.array(gr.sparsity().get_triplet()[0], dtype=np.int64),
        sp_jac=tuple(np.array(v, dtype=np.int64) for v in Jc.sparsity().get_triplet()),
        sp_hess=tuple(np.array(v, dtype=np.int64) for v in H.sparsity().get_triplet()),
        tip=P, stages=stages)
    _PIECES[key] = pc
    return pc


COMPILE = True             # the piece functions as C (system compiler, -O1), cached on disk
COMPILE_MAX = 400_000      # instructions: a larger piece is evaluated by CasADi's VM
COMPILE_FLAGS = ("-O1",)   # -O1: ~10x the VM's speed; -O2 compiles much slower for ~1.1x


def _compiled(f):
    """f as a compiled CasADi external: its C (CasADi's code generator) built once into
    the modelgen build cache (native/build.cache_root()/optimal, named by a hash of the
    code, the compiler and its flags; written to a private name and renamed into place,
    so concurrent processes agree). None when COMPILE is off, the function is too big or
    the compiler fails (the caller keeps the VM function: same values, slower)."""
    import hashlib
    import os
    import subprocess
    import tempfile
    from pathlib import Path
    import casadi as ca
    from modelgen.native.build import BuildError, cache_root, compiler
    if not COMPILE or f.n_instructions() > COMPILE_MAX:
        return None
    try:
        cc = compiler()
    except BuildError:
        return None
    code = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    code.add(f)
    tag = hashlib.sha256((code.dump() + repr((cc, COMPILE_FLAGS, ca.__version__))).encode())
    name = f"mg_opt_{f.name()}_{tag.hexdigest()[:16]}"
    g = ca.Function(name, f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out())
    root = cache_root() / "optimal"
    lib = root / f"{name}.so"
    if not lib.is_file() or os.environ.get("MODELGEN_NO_CACHE") == "1":
        try:
            root.mkdir(parents=True, exist_ok=True)
            d = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
        except OSError:
            return None
        try:
            cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            cg.add(g)
            src = d / f"{name}.c"
            src.write_text(cg.dump())
            r = subprocess.run([cc, *COMPILE_FLAGS, "-fPIC", "-shared", "-o", str(d / lib.name),
                                str(src), "-lm"], capture_output=True, text=True)
            if r.returncode:
                return None
            os.replace(d / lib.name, lib)
        finally:
            for x in d.iterdir():
                x.unlink()
            d.rmdir()
    try:
        return ca.external(name, str(lib))
    except RuntimeError:                # an unloadable library: the VM gives the same values
        return None


def _scatter(rows: np.ndarray, cols: np.ndarray, nrow: int, ncol: int):
    """Global sparsity of entries (rows[j, k], cols[j, k]) of piece k (negative: a
    parameter, dropped) and the 0/1 matrix that sums the pieces' stacked nonzeros
    (index k m + j) into its nonzeros."""
    import casadi as ca
    from scipy.sparse import csc_matrix
    m = rows.shape[0]
    ok = ((rows >= 0) & (cols >= 0)).ravel(order="F")
    local = np.flatnonzero(ok)
    key = (cols.ravel(order="F")[ok] * nrow + rows.ravel(order="F")[ok]).astype(np.int64)
    uniq, inv = np.unique(key, return_inverse=True)        # column-major = CCS order
    gc, gr = uniq // nrow, uniq % nrow
    colind = np.searchsorted(gc, np.arange(ncol + 1))
    sp = ca.Sparsity(nrow, ncol, colind.tolist(), gr.tolist())   # (lists: numpy is slow)
    S = csc_matrix((np.ones(local.size), (inv, local)), shape=(uniq.size, m * rows.shape[1]))
    S.sort_indices()
    Sd = ca.DM(ca.Sparsity(S.shape[0], S.shape[1], S.indptr.tolist(), S.indices.tolist()),
               1.0)                                # every entry is one
    return sp, Sd


@dataclass
class _NLP:
    solver: object
    pc: _Pieces
    Ni: int
    n_var: int
    n_con: int
    build_s: float


def _nlp(robot, Ts: float, stages: int, Ni: int, tol: float, max_iter: int,
         linear_solver: str, verbose: bool) -> _NLP:
    """IPOPT on the transcription over Ni intervals, parameters p = (x_0, u_{-1}, w_rate,
    desired tip at samples 1..Ni); cached per robot, Ts, stages, Ni and options (the
    windows of a long manoeuvre, and manoeuvres of one length, share one solver)."""
    key = (robot, float(Ts), stages, Ni, tol, max_iter, linear_solver, verbose, COMPILE)
    if key in _NLPS:
        hit = _NLPS.pop(key)
        _NLPS[key] = hit                       # most recently used last
        return _NLP(hit.solver, hit.pc, Ni, hit.n_var, hit.n_con, 0.0)
    import casadi as ca
    t0 = time.perf_counter()
    pc = _pieces(robot, Ts, stages)
    nx, nw, nc, N, no, iu = pc.nx, pc.nw, pc.nc, pc.N, pc.no, pc.iu
    nz = nx + N + nw
    nv = nw * Ni
    x = ca.MX.sym("w", nv)
    p = ca.MX.sym("p", nx + N + 1 + no * Ni)
    W = ca.reshape(x, nw, Ni)
    wr = p[nx + N]
    Pd = ca.reshape(p[nx + N + 1:], no, Ni)
    Z = ca.vertcat(ca.horzcat(p[:nx], W[:nx, :Ni - 1]),
                   ca.horzcat(p[nx:nx + N], W[iu:, :Ni - 1]), W)
    ft, fr, C = pc.fg.map(Ni)(Z, Pd, wr)
    f = ca.sum2(ft) + ca.sum2(fr)
    g = ca.vec(C)
    # global index of each local variable of piece k (-1: a parameter)
    k = np.arange(Ni)
    gidx = np.empty((nz, Ni), dtype=np.int64)
    gidx[:nx] = (k - 1) * nw + np.arange(nx)[:, None]
    gidx[nx:nx + N] = (k - 1) * nw + iu + np.arange(N)[:, None]
    gidx[nx + N:] = k * nw + np.arange(nw)[:, None]
    gidx[:nx + N, 0] = -1
    # gradient of f
    rg = pc.sp_grad
    sp_g, S_g = _scatter(gidx[rg], np.zeros((rg.size, Ni), np.int64), nv, 1)
    gv = ca.vec(pc.grad.map(Ni)(Z, Pd, wr))
    grad = ca.densify(ca.MX(sp_g, ca.mtimes(S_g, gv)))
    # Jacobian of g (rows: nc per interval, in interval order as g = vec(C))
    jr, jc = pc.sp_jac
    sp_j, S_j = _scatter(k * nc + jr[:, None], gidx[jc], nc * Ni, nv)
    jv = ca.vec(pc.jac.map(Ni)(Z))
    Jg = ca.MX(sp_j, ca.mtimes(S_j, jv))
    # Hessian of the Lagrangian, upper triangle (the local order is the global one)
    hr, hc = pc.sp_hess
    a_, b_ = gidx[hr], gidx[hc]
    lo, hi = np.minimum(a_, b_), np.maximum(a_, b_)
    lo[(a_ < 0) | (b_ < 0)] = -1
    sp_h, S_h = _scatter(lo, hi, nv, nv)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nc * Ni)
    hv = ca.vec(pc.hess.map(Ni)(Z, ca.reshape(lam_g, nc, Ni), lam_f, Pd, wr))
    H = ca.MX(sp_h, ca.mtimes(S_h, hv))
    opts = {"ipopt.tol": tol, "ipopt.max_iter": max_iter,
            "ipopt.linear_solver": linear_solver, "ipopt.print_level": 5 if verbose else 0,
            "print_time": False, "ipopt.sb": "yes", "ipopt.mu_strategy": "adaptive",
            "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad]),
            "jac_g": ca.Function("nlp_jac_g", [x, p], [g, Jg]),
            "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [H])}
    solver = ca.nlpsol("optimal_ff", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
    nlp = _NLP(solver, pc, Ni, nv, nc * Ni, time.perf_counter() - t0)
    _NLPS[key] = nlp
    while len(_NLPS) > NLP_CACHE:
        _NLPS.pop(next(iter(_NLPS)))
    return nlp


def _w0(pc: _Pieces, guess: dict, k0: int, Ni: int) -> np.ndarray:
    """IPOPT's start for intervals k0 .. k0 + Ni - 1 from a guess on the samples: the
    joint part of the states, rates and (differenced) accelerations and the torque;
    elastic coordinates zero."""
    n, N, nx, iu = pc.n, pc.N, pc.nx, pc.iu
    th, thd, tau = (np.asarray(guess[k], float) for k in ("theta", "thetad", "tau"))
    thdd = guess.get("thetadd")
    if thdd is None:
        thdd = np.gradient(thd, guess.get("Ts", 1.0), axis=0)
    w0 = np.zeros((pc.nw, Ni))
    s = slice(k0 + 1, k0 + Ni + 1)
    w0[:N] = th[s].T
    w0[n:n + N] = thd[s].T
    for j in range(pc.stages):
        w0[nx + j * n:nx + j * n + N] = thdd[k0:k0 + Ni].T
    w0[iu:] = tau[k0:k0 + Ni].T
    return w0


@contextlib.contextmanager
def _interruptible():
    """Around one IPOPT call: a Ctrl-C (SIGINT) lands in CasADi's interrupt check, which
    makes IPOPT stop with NonIpopt_Exception_Thrown and print a warning; this turns that
    into KeyboardInterrupt (an interrupt, never a solver failure). In the main thread a
    flag-setting handler (chained to the one installed, which still runs) records the
    signal, and CasADi's warning is held back (written out if there was no interrupt).
    In other threads no handler can be set; CasADi's check does not fire there either."""
    hit = {"sigint": False, "warning": ""}
    old = (signal.getsignal(signal.SIGINT)
           if threading.current_thread() is threading.main_thread() else None)
    if not callable(old):            # not the main thread, or SIGINT ignored / default
        yield hit
        return

    def handler(signum, frame):
        hit["sigint"] = True
        old(signum, frame)
        raise KeyboardInterrupt      # the installed handler did not raise: stop IPOPT

    signal.signal(signal.SIGINT, handler)
    err, sys.stderr = sys.stderr, io.StringIO()
    try:
        yield hit
    finally:
        hit["warning"], sys.stderr = sys.stderr.getvalue(), err
        signal.signal(signal.SIGINT, old)
        if hit["warning"] and not hit["sigint"]:
            err.write(hit["warning"])
    if hit["sigint"]:
        raise KeyboardInterrupt


def _solve_nlp(nlp: _NLP, p_d: np.ndarray, x_init: np.ndarray, u_prev: np.ndarray,
               w_rate: float, w0: np.ndarray) -> dict:
    """One IPOPT solve: desired tip p_d at the Ni + 1 samples (the first one is not
    weighted: x_0 is given). The raw result and IPOPT's statistics."""
    pc, Ni = nlp.pc, nlp.Ni
    par = np.concatenate([x_init, u_prev, [w_rate], np.asarray(p_d[1:Ni + 1], float).ravel()])
    t0 = time.perf_counter()
    with _interruptible() as hit:
        r = nlp.solver(x0=w0.ravel(order="F"), p=par, lbg=0, ubg=0)
    dt = time.perf_counter() - t0
    st = nlp.solver.stats()
    it = st.get("iterations", {})
    status = str(st.get("return_status", "unknown"))
    if status == "NonIpopt_Exception_Thrown" and "KeyboardInterrupt" in hit.get("warning", ""):
        raise KeyboardInterrupt
    W = np.array(r["x"]).reshape((pc.nw, Ni), order="F")
    return {"W": W, "status": status, "solve_s": dt,
            "success": bool(st.get("success", False)) and status == "Solve_Succeeded",
            "iterations": int(st.get("iter_count", -1)),
            "inf_pr": float(it["inf_pr"][-1]) if it.get("inf_pr") else math.nan,
            "inf_du": float(it["inf_du"][-1]) if it.get("inf_du") else math.nan,
            "t_hess": float(st.get("t_wall_nlp_hess_l", math.nan)),
            "t_jac": float(st.get("t_wall_nlp_jac_g", math.nan))}


def plan(Ni: int, Ts: float, window: float = 0.0, overlap: float | None = None):
    """The receding-horizon plan for Ni intervals: (L, O) intervals per NLP and overlap,
    L >= Ni meaning one NLP over the whole horizon. window 0: automatic (the whole
    horizon up to AUTO_FULL intervals, else windows of max(AUTO_WINDOW, 3 O) intervals);
    window > 0: NLPs of that many seconds. ValueError names the option."""
    overlap = OVERLAP if overlap is None else overlap
    for name, v in (("--window", window), ("--overlap", overlap)):
        kk = v / Ts
        if not (math.isfinite(v) and v >= 0) or abs(kk - round(kk)) > 1e-6 * max(1.0, kk):
            raise ValueError(f"{name} {v:g}: must be a whole number of controller periods "
                             f"(Ts = {Ts:g} s), at least 0")
    O = int(round(overlap / Ts))
    if window == 0:
        if Ni <= AUTO_FULL:
            return Ni, O
        L = max(AUTO_WINDOW, 3 * O)
    else:
        L = int(round(window / Ts))
    if L >= Ni:
        return Ni, O
    if L - O < 1:
        raise ValueError(f"--window {L * Ts:g} s must be longer than --overlap {O * Ts:g} s "
                         f"(each window commits window - overlap)")
    if L > MAX_INTERVALS:
        raise ValueError(f"--window {L * Ts:g} s: {L} collocation intervals per NLP (at most "
                         f"{MAX_INTERVALS}); use a shorter --window")
    count = 1 + -(-(Ni - L) // (L - O))           # windows: each one commits L - O
    if count > MAX_WINDOWS:
        raise ValueError(f"--window {L * Ts:g} s with --overlap {O * Ts:g} s commits "
                         f"{(L - O) * Ts:g} s per NLP: {count} NLPs over the {Ni * Ts:g} s "
                         f"horizon (at most {MAX_WINDOWS}); use a longer --window or a "
                         "shorter --overlap")
    return L, O


def solve(robot, p_d: np.ndarray, theta0, Ts: float, w_rate: float = 1e-6,
          guess: dict | None = None, stages: int = 3, tol: float | None = None,
          max_iter: int | None = None, linear_solver: str = "mumps", verbose: bool = False,
          window: float = 0.0, overlap: float | None = None) -> Solution:
    """The optimal torque sequence for the desired tip samples p_d (K x n_out) at Ts,
    the model at rest at theta0 at sample 0. guess: optional "theta", "thetad", "tau"
    (K x N each) to start IPOPT from (else the rest state and zero torque).
    window/overlap [s]: receding-horizon windows (plan()); window 0 = automatic.
    OptimalFailed unless IPOPT reports Solve_Succeeded (in every window)."""
    tol = TOL if tol is None else tol
    max_iter = MAX_ITER if max_iter is None else max_iter
    p_d = np.asarray(p_d, float)
    Kn = p_d.shape[0]
    n, N = robot.n_q, robot.n_joints
    if stages not in RADAU:
        raise ValueError(f"stages: 1, 2 or 3 Radau IIA stages, got {stages}")
    if Kn < 2:
        raise ValueError("the optimal feedforward needs at least 2 samples")
    Ni = Kn - 1                                   # intervals: sample k -> k + 1
    if Ni > MAX_HORIZON:
        raise ValueError(f"the optimal feedforward over {Kn} samples: at most "
                         f"{MAX_HORIZON + 1}; use a longer --Ts or a shorter manoeuvre")
    L, O = plan(Ni, Ts, window, overlap)
    if L > MAX_INTERVALS:
        raise ValueError(f"the optimal feedforward over {Kn} samples would need {Kn - 1} "
                         f"collocation intervals in one NLP (at most {MAX_INTERVALS}); "
                         "use --window")
    x_init = np.concatenate([np.asarray(theta0, float).ravel(), np.zeros(2 * n - N)])
    if getattr(robot, "gravity", None) is not None and robot.n_elastic:
        # at rest under gravity: the static equilibrium (docs/theory.md section 1.9)
        from modelgen.planar.equilibrium import equilibrium
        x_init[:n] = equilibrium(robot, x_init[:N]).q
    if guess is None:
        guess = {"theta": np.repeat(x_init[None, :N], Kn, 0), "thetad": np.zeros((Kn, N)),
                 "tau": np.zeros((Kn, N))}
    guess = dict(guess, Ts=Ts)
    X = np.empty((Kn, 2 * n))
    X[0] = x_init
    U = np.empty((Ni, N))
    build = solve_s = 0.0
    iters, inf_pr, inf_du, windows, t_hess, t_jac = 0, 0.0, 0.0, [], 0.0, 0.0
    k0, u_prev, prev = 0, np.zeros(N), None
    while k0 < Ni:
        Lw = min(L, Ni - k0)
        last = k0 + Lw >= Ni
        commit = Lw if last else L - O
        nlp = _nlp(robot, Ts, stages, Lw, tol, max_iter, linear_solver, verbose)
        build += nlp.build_s
        w0 = _w0(nlp.pc, guess, k0, Lw)
        if prev is not None:                       # the previous window's overlap
            pk0, pW = prev
            m = pk0 + pW.shape[1] - k0
            w0[:, :m] = pW[:, k0 - pk0:]
        r = _solve_nlp(nlp, p_d[k0:k0 + Lw + 1], X[k0], u_prev, w_rate, w0)
        solve_s += r["solve_s"]
        iters += r["iterations"]
        t_hess += r["t_hess"]
        t_jac += r["t_jac"]
        inf_pr, inf_du = max(inf_pr, r["inf_pr"]), max(inf_du, r["inf_du"])
        windows.append({"start": k0, "intervals": Lw, "commit": commit,
                        "iterations": r["iterations"], "solve_s": r["solve_s"]})
        if not r["success"]:
            where = (f" in window {len(windows)} (samples {k0} to {k0 + Lw})"
                     if L < Ni else "")
            raise OptimalFailed(f"the optimal feedforward's NLP ({nlp.n_var} variables) was "
                                f"not solved{where}: IPOPT returned {r['status']} after "
                                f"{r['iterations']} iterations (tol {tol:g}, max_iter "
                                f"{max_iter}); no torques are reported")
        W = r["W"]
        if prev is not None:       # the a-posteriori check: the torque at the commit point
            pk0, pW = prev         # as the previous window had it and as re-solved here
            seam = float(np.max(np.abs(pW[nlp.pc.iu:, k0 - pk0] - W[nlp.pc.iu:, 0])))
            windows[-2]["seam_dtau"] = seam
        X[k0 + 1:k0 + commit + 1] = W[:2 * n, :commit].T
        U[k0:k0 + commit] = W[nlp.pc.iu:, :commit].T
        u_prev = U[k0 + commit - 1]
        prev = (k0, W)
        k0 += commit
    tau = np.vstack([U, U[-1:]])                   # the last sample's torque: held
    if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(X))):
        raise OptimalFailed("the optimal feedforward's solution is not finite")
    pc = _pieces(robot, Ts, stages)
    pv = np.array(pc.tip.map(Kn)(X[:, :n].T)).T
    jt, jr = cost_parts(pv, p_d, tau, Ts, w_rate)
    nlp_vars = min(L, Ni) * pc.nw
    return Solution(tau=tau, q=X[:, :n], v=X[:, n:], p=pv, status="Solve_Succeeded",
                    success=True, iterations=iters, tol=tol, solve_s=solve_s,
                    build_s=build, cost=jt + jr, cost_tip=jt, cost_rate=jr,
                    inf_pr=inf_pr, inf_du=inf_du, n_var=nlp_vars,
                    n_con=min(L, Ni) * pc.nc, stages=stages,
                    info={"windows": windows, "window_intervals": min(L, Ni),
                          "seam_dtau": max((w.get("seam_dtau", 0.0) for w in windows),
                                           default=0.0),
                          "overlap_intervals": O if L < Ni else 0,
                          "t_hess_s": t_hess, "t_jac_s": t_jac})


def cost_parts(p, p_d, tau, Ts: float, w_rate: float):
    """J's tip and rate parts (module docstring) of a solution on the samples:
    tau[k] held over [t_k, t_k+1), tau_{-1} = 0, the last sample's torque unused."""
    e = np.asarray(p, float)[1:] - np.asarray(p_d, float)[1:]
    u = np.vstack([np.zeros((1, tau.shape[1])), np.asarray(tau, float)[:-1]])
    return (Ts * float(np.sum(e ** 2)) / E_REF ** 2,
            w_rate * Ts * float(np.sum((np.diff(u, axis=0) / Ts) ** 2)) / E_REF ** 2)



def rigid_guess(robot, p_d: np.ndarray, theta0, Ts: float, every: int | None = None) -> dict:
    """A starting point for IPOPT: the equivalent rigid robot along the desired tip
    (IK at every `every`-th sample, continued from theta0, linear in between),
    its rates and accelerations by differences, and the rigid inverse-dynamics torque
    M_rr thetadd + C_rr thetad + joint damping thetad. Elastic coordinates start at 0."""
    import casadi as ca
    from modelgen.planar import kinematics
    from modelgen.planar.functions import functions
    p_d = np.asarray(p_d, float)
    Kn, N = p_d.shape[0], robot.n_joints
    every = every or max(1, Kn // 400)
    ks = np.unique(np.r_[np.arange(0, Kn, every), Kn - 1])
    th = np.asarray(theta0, float).ravel()
    pts = []
    for k in ks:
        th = kinematics.ik(robot, p_d[k], guess=th)
        pts.append(th)
    pts = np.array(pts)
    theta = np.column_stack([np.interp(np.arange(Kn), ks, pts[:, j]) for j in range(N)])
    thetad = np.gradient(theta, Ts, axis=0)
    thetadd = np.gradient(thetad, Ts, axis=0)
    f = {g.slot: g.fn for g in functions(robot)}
    Mm = f["rigid_mass"].map(Kn)(theta.T)
    Cm = f["rigid_coriolis"].map(Kn)(theta.T, thetad.T)
    Mm, Cm = np.array(Mm).reshape(N, N, Kn, order="F"), np.array(Cm).reshape(N, N, Kn, order="F")
    tau = (np.einsum("ijk,kj->ki", Mm, thetadd) + np.einsum("ijk,kj->ki", Cm, thetad)
           + robot.damping.joint * thetad)
    del ca
    return {"theta": theta, "thetad": thetad, "tau": tau}


def extended_trajectory(traj, preview: float, post: float):
    """The manoeuvre with the preview and post windows (t from -preview; desired tip held
    at its start and end values, zero rates there). ValueError for a window that is not a
    whole number of controller periods."""
    from modelgen.studies.manoeuvres import Trajectory
    Ts = traj.Ts
    for name, w in (("--preview", preview), ("--post", post)):
        k = w / Ts
        if abs(k - round(k)) > 1e-6 * max(1.0, k):
            raise ValueError(f"{name} {w:g}: must be a whole number of controller periods "
                             f"(Ts = {Ts:g} s)")
    p, n_pre, n_post = extend(traj.p, Ts, preview, post)
    z = lambda a: np.vstack([np.zeros((n_pre, a.shape[1])), a, np.zeros((n_post, a.shape[1]))])
    t = (np.arange(p.shape[0]) - n_pre) * Ts + traj.t[0]
    return Trajectory(t, p, z(traj.pd), z(traj.pdd), Ts=Ts, name=traj.name,
                      branch=traj.branch), n_pre, n_post


def _fmt_metrics(label: str, m: dict, labels) -> str:
    return (f"  {label:<26}" + "  ".join(
        f"{l}: L_inf {m['Linf'][i]:.3e} L2 {m['L2'][i]:.3e} final {m['final'][i]:+.2e}"
        for i, l in enumerate(labels)))


def run(robot, traj, theta0, s, values: dict, kp, kd, rt=None, plant=None):
    """`modelgen simulate --ff optimal`: the optimum on the nominal model, then its torques
    and joint references (theta_d, thetad_d from the optimal state's joint part) through
    the same C PD loop and plant as the causal methods. Returns a simulate.Result whose
    traj is the extended manoeuvre (t from -preview)."""
    from modelgen.checks.metrics import metrics
    from modelgen.description.outputs import OUTPUTS
    from modelgen.native.runtime import Runtime
    from modelgen.studies.runs import Result
    if s.model != "full":
        raise ValueError(f"--model {s.model}: the optimal feedforward uses the full model")
    Ts = s.Ts
    ext, n_pre, n_post = extended_trajectory(traj, values["preview"], values["post"])
    Kn = ext.t.size
    if Kn - 1 > MAX_HORIZON:
        raise ValueError(f"--ff optimal: {Kn} samples (manoeuvre, preview and post at Ts = "
                         f"{Ts:g} s) exceed the {MAX_HORIZON + 1} the optimiser takes; use "
                         "a longer --Ts or shorter windows")
    window, overlap = values.get("window", 0.0), values.get("overlap", OVERLAP)
    L, O = plan(Kn - 1, Ts, window, overlap)      # refused here, before anything is built
    rt = rt or Runtime(robot)          # compiled (or a build error) before the long solve
    from modelgen.studies.runs import plant_build_s
    plant_build = plant_build_s(rt, plant)         # so is the plant's; not in the wall time
    guess = rigid_guess(robot, ext.p, theta0, Ts)
    if n_pre:
        guess["theta"][:n_pre] = theta0
        guess["thetad"][:n_pre] = 0.0
        guess["tau"][:n_pre] = 0.0
    sol = solve(robot, ext.p, theta0, Ts, w_rate=values["rate_weight"], guess=guess,
                window=window, overlap=overlap)
    N = robot.n_joints
    out = {"tau_ff": sol.tau, "theta_d": np.ascontiguousarray(sol.q[:, :N]),
           "thetad_d": np.ascontiguousarray(sol.v[:, :N]), "p_ff": sol.p}
    t0 = time.perf_counter()
    cl = rt.replay(out["tau_ff"], out["theta_d"], out["thetad_d"], theta0, Ts, kp, kd,
                   s.tau_max, s.quantum, plant=plant, noise=s.noise, seed=s.seed)
    ol = rt.replay(out["tau_ff"], out["theta_d"], out["thetad_d"], theta0, Ts,
                   plant=plant)
    wall = time.perf_counter() - t0
    out.update(cl)
    out["p_open_loop"] = ol["p_tip"]
    ffm = metrics(ext.t, ext.p, out["p_ff"], out["tau_ff"])
    clm = metrics(ext.t, ext.p, out["p_tip"], out["tau"])
    olm = metrics(ext.t, ext.p, ol["p_tip"])
    labels = list(OUTPUTS[robot.output].labels)
    info = {"status": sol.status, "iterations": sol.iterations, "ipopt_tol": sol.tol,
            "inf_pr": sol.inf_pr, "inf_du": sol.inf_du, "solve_s": sol.solve_s,
            "build_s": sol.build_s, "cost": sol.cost, "cost_tip": sol.cost_tip,
            "cost_rate": sol.cost_rate, "variables": sol.n_var, "constraints": sol.n_con,
            "collocation": f"Radau IIA, {sol.stages} stages per Ts", "e_ref": E_REF,
            "preview_s": n_pre * Ts, "post_s": n_post * Ts,
            "windows": len(sol.info["windows"]),
            "window_s": sol.info["window_intervals"] * Ts,
            "overlap_s": sol.info["overlap_intervals"] * Ts,
            "seam_dtau": sol.info["seam_dtau"],
            "open_loop": {k: {l: float(v) for l, v in zip(labels, olm[k])}
                          for k in ("Linf", "L2", "final")}}
    lines = [
        f"optimal: IPOPT {sol.status} in {sol.iterations} iterations, tol {sol.tol:g} "
        f"(final primal {sol.inf_pr:.1e}, dual {sol.inf_du:.1e} infeasibility), "
        f"{sol.n_var} variables, solve {sol.solve_s:.1f} s + build {sol.build_s:.1f} s",
        (f"  one NLP over the whole horizon ({Kn - 1} intervals)"
         if len(sol.info["windows"]) == 1 else
         f"  receding horizon: {len(sol.info['windows'])} NLPs of "
         f"{sol.info['window_intervals'] * Ts:g} s, overlap "
         f"{sol.info['overlap_intervals'] * Ts:g} s (variables: per NLP, iterations: "
         f"summed); largest torque change at a commit point when the next window "
         f"re-solves it: {sol.info['seam_dtau']:.1e} N m"),
        f"  cost J = {sol.cost:.4g} (tip {sol.cost_tip:.4g} + rate {sol.cost_rate:.4g}; "
        f"e_ref = {E_REF:g}, rate weight {values['rate_weight']:g}); preview "
        f"{n_pre * Ts:g} s, post {n_post * Ts:g} s, errors over t in "
        f"[{ext.t[0]:g}, {ext.t[-1]:g}] s",
        _fmt_metrics("feedforward (model)", ffm, labels),
        _fmt_metrics("feedforward, plant open", olm, labels),
        _fmt_metrics("closed loop", clm, labels)]
    extra = {"optimal": info, "lines": lines}
    if plant is not None:
        extra["plant"] = plant
        extra["plant_build_s"] = plant_build
    return Result(robot, s, ext, np.asarray(theta0, float), out, ffm, clm, wall, values,
                  extra)
