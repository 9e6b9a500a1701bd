"""The CasADi functions of a planar flexible model, one per descriptor slot of `mg_model`.

This is the numeric model API: evaluation (checks, references, studies) and code
emission both start here.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca

from modelgen.description.spec import Robot
from modelgen.dynamics import derivatives, forward_dynamics, ldl_solve
from modelgen.symbolic import GenFunction

# (descriptor slot, inputs, outputs) in the order of mg_model
FUNCTIONS = ("fk", "jac", "jdot", "jdot_qd", "mass", "coriolis", "bias", "bundle",
             "rigid_fk", "rigid_jac", "rigid_jdot_qd", "rigid_mass", "rigid_coriolis",
             "rigid_ik", "fd", "fd_derivs")

# Up to this many coordinates fd_derivs is one expression graph (the Jacobians of
# M a + h + K q + D qd, then 2 n_q + N solves with the factor of M, all straight-line
# code: about 10 n_q^3 instructions after CSE, 6k at n_q = 7, 160k at n_q = 25). Above
# it, `_fd_derivs_large` builds it from pieces (the factor, the Lagrangian form's
# dID/dq, 2 C + D for dID/dqd, and one solve function called once per column), so
# that its code grows like the pieces, not like n_q^3.
FD_DERIVS_MAX_NQ = 24


# GCC's -O2 time per instruction grows with the size of one C function (tree PRE and
# register allocation work on the whole straight-line body): a 4-body, 10-mode model's
# mass matrix as one 7k-instruction function compiles at a third of the rate of the
# same work in 2k-instruction pieces (benchmarks/compile_size.py). A slot function of
# more than SPLIT instructions is therefore emitted as several C functions of about
# PART instructions each, run in turn by a wrapper of the slot's name and semantics
# (templates/model.c.j2); smaller models keep their single function.
SPLIT = 4000
PART = 2500


@dataclass(frozen=True)
class Call:
    """One C function the wrapper of a split slot runs: inputs ("arg", k) or
    ("w", offset) and outputs ("res", k, offset) or ("w", offset)."""
    fn: ca.Function
    ins: tuple
    outs: tuple

    @property
    def needs(self) -> tuple:
        """Results whose pointers decide whether the call runs (all NULL: skipped)."""
        return tuple(sorted({o[1] for o in self.outs if o[0] == "res"}))


@dataclass
class SplitFunction(GenFunction):
    """A slot emitted as `calls` (stage values in w[0:nz], the calls' own work after
    them), then the upper triangles of the `mirror` results copied below the diagonal.
    `fn` is the same function in one piece, for evaluation."""
    calls: tuple = ()
    nz: int = 0
    mirror: tuple = ()

    @property
    def sz_arg(self) -> int:
        return self.fn.n_in()

    @property
    def sz_res(self) -> int:
        return self.fn.n_out()

    @property
    def sz_iw(self) -> int:
        return max(int(c.fn.sz_iw()) for c in self.calls)

    @property
    def sz_w(self) -> int:
        return self.nz + max(int(c.fn.sz_w()) for c in self.calls)

    def guard(self, c: Call) -> tuple:
        """Results that make `c` necessary: its own, or those of the calls reading
        what it writes to w."""
        written = {o[1] for o in c.outs if o[0] == "w"}
        return tuple(sorted(set(c.needs) | {k for d in self.calls if d is not c
                                            if any(i[0] == "w" and i[1] in written
                                                   for i in d.ins)
                                            for k in d.needs}))


@dataclass
class ChunkedFunction(SplitFunction):
    """A slot whose one-piece function is cut along its instruction sequence (`chunked`):
    every call may feed every later one, so each runs when any result is wanted."""

    def guard(self, c: Call) -> tuple:
        return tuple(range(self.fn.n_out()))


def chunked(g: GenFunction, part: int = PART) -> GenFunction:
    """`g` as consecutive C functions of about `part` instructions each, its own CasADi
    instruction sequence cut into pieces. A value computed in one piece and used in a
    later one is exported to w (each piece appends its exports after the previous
    pieces'); piece k reads the slot's inputs and w[0:nz_k]; the last piece writes every
    output. Same operations in the same order as the one-piece function."""
    f = g.fn
    ni = f.n_instructions()
    if ni <= SPLIT:
        return g
    ops = [(f.instruction_id(k), f.instruction_input(k), f.instruction_output(k))
           for k in range(ni)]
    # value ids: per instruction that writes a register, the value it creates
    reg, prod, uses, outs = {}, [], {}, []
    work = [k for k, (op, _, _) in enumerate(ops) if op not in (ca.OP_INPUT, ca.OP_OUTPUT,
                                                                 ca.OP_CONST)]
    cut = {w: i // part for i, w in enumerate(work)}
    n_chunks = max(cut.values()) + 1
    chunk_of = []
    cur = 0
    for k, (op, i, o) in enumerate(ops):
        if k in cut:
            cur = cut[k]
        if op == ca.OP_OUTPUT:
            outs.append((o[0], o[1], reg[i[0]]))
            continue
        src = [] if op in (ca.OP_INPUT, ca.OP_CONST) else [reg[r] for r in i]
        vid = len(prod)
        prod.append((k, op, src))
        chunk_of.append(cur)
        for s in src:
            uses.setdefault(s, set()).add(cur)
        reg[o[0]] = vid
    last = n_chunks - 1
    for _, _, vid in outs:
        uses.setdefault(vid, set()).add(last)
    # exported: used in a later chunk than the one computing it (inputs and constants
    # are recomputed where used: they cost no work)
    exports = [[] for _ in range(n_chunks)]
    for vid, (k, op, _) in enumerate(prod):
        if op in (ca.OP_INPUT, ca.OP_CONST):
            continue
        if any(u > chunk_of[vid] for u in uses.get(vid, ())):
            exports[chunk_of[vid]].append(vid)
    slot, off = {}, [0]
    for c in range(n_chunks):
        for j, vid in enumerate(exports[c]):
            slot[vid] = off[-1] + j
        off.append(off[-1] + len(exports[c]))
    ins = [ca.SX.sym(f.name_in(j), f.sparsity_in(j)) for j in range(f.n_in())]
    members = [[] for _ in range(n_chunks)]     # per chunk, the values it computes
    for vid, (k, op, _) in enumerate(prod):
        if op not in (ca.OP_INPUT, ca.OP_CONST):
            members[chunk_of[vid]].append(vid)
    calls = []
    for c in range(n_chunks):
        wz = ca.SX.sym("wz", off[c])
        val = {}

        def get(vid):
            if vid in val:
                return val[vid]
            k, op, src = prod[vid]
            if op == ca.OP_INPUT:
                x = ins[ops[k][1][0]].nz[ops[k][1][1]]
            elif op == ca.OP_CONST:
                x = ca.SX(f.instruction_constant(k))
            elif chunk_of[vid] < c:
                x = wz[slot[vid]]
            else:
                raise AssertionError("value used before it is computed")
            val[vid] = x
            return x

        for vid in members[c]:
            k, op, src = prod[vid]
            a = [get(s) for s in src]
            val[vid] = ca.SX.unary(op, a[0]) if len(a) == 1 else ca.SX.binary(op, a[0], a[1])
        fins = ins + ([wz] if off[c] else [])
        cins = tuple(("arg", j) for j in range(f.n_in())) + ((("w", 0),) if off[c] else ())
        fouts = [ca.vertcat(*[val[v] for v in exports[c]])] if exports[c] else []
        couts = ((("w", off[c]),) if exports[c] else ())
        if c == last:
            res = [[ca.SX(0)] * f.nnz_out(j) for j in range(f.n_out())]
            for j, nz, vid in outs:
                res[j][nz] = get(vid)
            fouts += [ca.SX(f.sparsity_out(j), ca.vertcat(*res[j])) if res[j] else
                      ca.SX(f.sparsity_out(j)) for j in range(f.n_out())]
            couts += tuple(("res", j, 0) for j in range(f.n_out()))
        fn = ca.Function(f"{f.name()}_part{c}", fins, fouts, {"cse": True})
        calls.append(Call(fn, cins, couts))
    return ChunkedFunction(g.slot, f, g.doc, tuple(calls), off[-1])


def _stages(name: str, cut, ins, n: int) -> tuple[list, int]:
    """The calls computing matrix X of `cut` (chain._Cut) into result 0: the stage
    values z from `ins` into w[0:nz], then X in column blocks of whole groups of at most
    about PART instructions (a group alone may exceed it)."""
    nz = cut.z.numel()
    zfn = ca.Function(f"{name}_z", ins, [cut.defs], {"cse": True})
    calls = [Call(zfn, tuple(("arg", k) for k in range(len(ins))), (("w", 0),))]

    def block(c0, c1, k=0):
        return ca.Function(f"{name}_part{k}", [cut.z], [ca.densify(cut.X[:, c0:c1])],
                           {"cse": True})

    blocks, cur = [], None
    for g0, g1 in sorted(cut.groups):     # in the order of q: joints, then each arm
        if cur is not None and block(cur[0], g1).n_instructions() <= PART:
            cur = (cur[0], g1)
            continue
        if cur is not None:
            blocks.append(cur)
        cur = (g0, g1)
    blocks.append(cur)
    for k, (c0, c1) in enumerate(blocks):
        calls.append(Call(block(c0, c1, k), (("w", 0),), (("res", 0, c0 * n),)))
    return calls, nz


@lru_cache(maxsize=32)
def functions(robot: Robot, cse: bool = True) -> tuple[GenFunction, ...]:
    """The CasADi functions of a model, named <model>_<slot> (cached). cse=False gives
    the same outputs without common-subexpression elimination, for operation counts."""
    # imported here: the derivation pulls in sympy (shape functions), which a caller that
    # only needs the slot names (FUNCTIONS) should not pay for
    from modelgen.planar.chain import derive, rigid_expressions
    from modelgen.planar.kinematics import closed_form_ik, has_closed_form
    dv = derive(robot)
    m = robot.cname
    q, qd = dv.q, dv.qd
    opts = {"cse": True} if cse else {}
    d = ca.densify

    def F(slot, ins, outs, names_in, names_out, doc):
        return GenFunction(slot, ca.Function(f"{m}_{slot}", ins, [d(o) for o in outs],
                                             names_in, names_out, opts), doc)

    th, thd, Mrr, Crr, Jr, Jrd, pr = rigid_expressions(dv)
    # the Gram sums dv.M, dv.C, dv.h to rounding, in O(n_q^2) (chain._composite)
    M, C, h = dv.composite.M, dv.composite.C, dv.composite.h

    def split(g: GenFunction) -> GenFunction:
        """The slot in bounded pieces when it is large (see SPLIT)."""
        if isinstance(g, SplitFunction):
            return g                # fd_derivs above FD_DERIVS_MAX_NQ: already in calls
        if cse and g.slot in ("fd", "fd_derivs"):
            return chunked(g)
        if not cse or g.fn.n_instructions() <= SPLIT or g.slot not in (
                "mass", "coriolis", "bundle"):
            return g
        if not dv.composite.cut:     # Gram-form models (stiffening): no staged cut
            return chunked(g)
        n = dv.n
        if g.slot == "coriolis":
            calls, nz = _stages(g.fn.name(), dv.composite.cut["C"], [q, qd], n)
            return SplitFunction(g.slot, g.fn, g.doc, tuple(calls), nz)
        calls, nz = _stages(f"{m}_mass", dv.composite.cut["M"], [q], n)
        if g.slot == "mass":
            return SplitFunction(g.slot, g.fn, g.doc, tuple(calls), nz, (0,))
        # the bundle's first stage computes M's stage values with h, p, J, Jdot qd, so
        # the chain's kinematics are evaluated once per call (the mass blocks follow)
        first = ca.Function(f"{m}_bundle_z", [q, qd],
                            [dv.composite.cut["M"].defs] + [d(o) for o in (h, dv.p, dv.J,
                                                                          dv.Jdqd)],
                            {"cse": True})
        calls[0] = Call(first, (("arg", 0), ("arg", 1)),
                        (("w", 0),) + tuple(("res", k, 0) for k in range(1, 5)))
        return SplitFunction(g.slot, g.fn, g.doc, tuple(calls), nz, (0,))

    out = [
        F("fk", [q], [dv.p], ["q"], ["p"], "end-effector output p(q)"),
        F("jac", [q], [dv.J], ["q"], ["J"], "J(q) = dp/dq"),
        F("jdot", [q, qd], [ca.jtimes(dv.J, q, qd)], ["q", "qd"], ["Jdot"],
          "dJ/dt as a matrix (for modified outputs J S)"),
        F("jdot_qd", [q, qd], [dv.Jdqd], ["q", "qd"], ["Jdot_qd"], "dJ/dt qd"),
        F("mass", [q], [M], ["q"], ["M"], "mass matrix M(q), armatures included"),
        F("coriolis", [q, qd], [C], ["q", "qd"], ["C"],
          "Christoffel Coriolis matrix C(q, qd)"),
        F("bias", [q, qd], [h], ["q", "qd"], ["h"], "h = C(q, qd) qd"),
        F("bundle", [q, qd], [M, h, dv.p, dv.J, dv.Jdqd], ["q", "qd"],
          ["M", "h", "p", "J", "Jdot_qd"], "M, h, p, J, Jdot qd in one call"),
        F("rigid_fk", [th], [pr], ["theta"], ["p"], "rigid equivalent p_r(theta)"),
        F("rigid_jac", [th], [Jr], ["theta"], ["J_r"], "rigid equivalent J_r(theta)"),
        F("rigid_jdot_qd", [th, thd], [Jrd], ["theta", "thetad"], ["Jdot_r_thetad"],
          "rigid equivalent dJ_r/dt thetad"),
        F("rigid_mass", [th], [Mrr], ["theta"], ["M_rr"], "rigid equivalent M_rr(theta)"),
        F("rigid_coriolis", [th, thd], [Crr], ["theta", "thetad"], ["C_rr"],
          "rigid equivalent C_rr(theta, thetad)"),
    ]
    # forward dynamics of the plant mg_loop.c simulates: M qdd = B tau - h - K q - D qd,
    # B = [I_N; 0] (the torques act on the joint rows), K and D the descriptor's
    N, n = robot.n_joints, dv.n
    tau = ca.SX.sym("tau", N)
    K, D = ca.DM(dv.K), ca.DM(dv.D)
    B = ca.vertcat(ca.SX.eye(N), ca.SX(n - N, N))
    qdd, factor = forward_dynamics(M, h + K @ q + D @ qd, B, tau)
    fd_doc = "qdd = M^-1 (B tau - h - K q - D qd), B = [I_N; 0], by M = L diag(d) L^T"
    fd = [F("fd", [q, qd, tau], [qdd], ["q", "qd", "tau"], ["qdd"], fd_doc)]
    fdd_doc = "qdd and its Jacobians d/dq, d/dqd, d/dtau (-M^-1 dID/dx at fixed qdd)"
    if n <= FD_DERIVS_MAX_NQ:
        a = ca.SX.sym("a", n)
        inverse = ca.Function("inverse_dynamics", [q, qd, a], [M @ a + h + K @ q + D @ qd])
        dq, dqd, dtau = derivatives(inverse, q, qd, qdd, factor, B)
        fd.append(F("fd_derivs", [q, qd, tau], [qdd, dq, dqd, dtau], ["q", "qd", "tau"],
                    ["qdd", "dqdd_dq", "dqdd_dqd", "dqdd_dtau"], fdd_doc))
    else:
        fd.append(_fd_derivs_large(dv, m, tau, qdd, factor, B, fdd_doc))
    if has_closed_form(robot):
        p, br, thik, ok = closed_form_ik(robot)
        out.append(F("rigid_ik", [p, br], [thik, ok], ["p", "branch"], ["theta", "ok"],
                     "closed-form inverse kinematics of the rigid equivalent"))
    out += fd
    return tuple(split(g) for g in out)


def lagrangian_inverse(dv):
    """(a, ID): the inverse dynamics M a + h + K q + D qd of the chain at acceleration a
    (a fresh symbol) from its kinetic energy T = 1/2 sum_s sum_jl G_jl c_j' . c_l'
    (the segments' bases c_j and Gram matrices, the armatures' 1/2 I qd_j^2) by
    Lagrange's equations, ID = d/dt dT/dqd - dT/dq + g + K q + D qd with
    d/dt dT/dqd = (d(dT/dqd)/dqd) a + (d(dT/dqd)/dq) qd: each term one reverse or
    forward sweep of T, whose graph is O(n_q) (the chain's points are shared between
    segments), so each column of d ID / dq costs O(n_q) more rather than the O(n_q^2)
    of differentiating the assembled M a. Equal to the composite form to rounding."""
    q, qd, robot = dv.q, dv.qd, dv.robot
    cd = ca.jtimes(ca.vertcat(*[c for s in dv.segments for c in s.bases]), q, qd)
    T, off = ca.SX(0), 0
    for s in dv.segments:
        nb = len(s.bases)
        c = [cd[off + 2 * j: off + 2 * j + 2] for j in range(nb)]
        off += 2 * nb
        for j in range(nb):
            cols = [l for l in range(nb) if s.G[j, l]]
            if cols:
                u = sum((float(s.G[j, l]) * c[l] for l in cols[1:]), float(s.G[j, cols[0]]) * c[cols[0]])
                T = T + 0.5 * ca.dot(c[j], u)
    for j, b in enumerate(robot.bodies):
        if b.armature:
            T = T + 0.5 * b.armature * qd[j] ** 2
    a = ca.SX.sym("a", dv.n)
    p = ca.gradient(T, qd)
    ID = ca.jtimes(p, q, qd) + ca.jtimes(p, qd, a) - ca.gradient(T, q)
    if dv.gravity is not None:
        ID = ID + dv.gravity
    return a, ID + ca.DM(dv.K) @ q + ca.DM(dv.D) @ qd


def _embed(fn: ca.Function, ins: tuple, outs: tuple, base: int) -> tuple[list, int]:
    """The calls computing fn (in pieces of about PART instructions when large, see
    `chunked`), its input k read from ins[k] and output j written to outs[j] (("arg",
    k), ("w", offset) or ("res", k, offset)); values passed between the pieces at
    w[base:]. Returns the calls and the number of such values."""
    # the last piece also writes every output: leave room for them under SPLIT
    part = max(PART // 4, PART - fn.nnz_out())
    return _place(chunked(GenFunction("piece", fn, ""), part), ins, outs, base)


def _place(g: GenFunction, ins: tuple, outs: tuple, base: int) -> tuple[list, int]:
    """The calls of `g` (one function, or the pieces `chunked` cut it into) reading ins and
    writing outs as in `_embed`; a function called many times is cut once and placed
    per call, so its pieces are emitted once."""
    if not isinstance(g, SplitFunction):
        return [Call(g.fn, tuple(ins), tuple(outs))], 0
    calls = [Call(c.fn, tuple(ins[i[1]] if i[0] == "arg" else ("w", base + i[1])
                              for i in c.ins),
                  tuple(outs[o[1]] if o[0] == "res" else ("w", base + o[1]) for o in c.outs))
             for c in g.calls]
    return calls, g.nz


def _fd_derivs_large(dv, m: str, tau, qdd, factor, B, doc: str) -> GenFunction:
    """fd_derivs of a model above FD_DERIVS_MAX_NQ coordinates as calls, in order:
    1. the factor of M (L's structural nonzeros, 1/d) into w[0:nl] and qdd (the same
       operations as `fd`) into w[nl:nl+n] and result 0;
    2. R = -d ID/dq at a = qdd (`lagrangian_inverse`) into w[r:r+n^2]; then per column
       j one call of the solve function, column j of result 1 = M^-1 R e_j;
    3. R = -(2 C + D) (dh/dqd = 2 C for the Christoffel C, h = C qd quadratic in qd;
       Gram-form models differentiate the Lagrangian form instead) and its n solves
       into result 2;
    4. M^-1 B into result 3.
    Work per call: the factor O(n^3 / 6), the Jacobian O(n^2) (n sweeps of an O(n)
    graph), 2 n + N solves of 2 n^2 each; the code holds one solve, not 2 n + N."""
    q, qd = dv.q, dv.qd
    n = dv.n
    L, dinv = factor
    lpos = [(i, k) for i in range(n) for k in range(i) if L[i][k] is not None]
    nl = len(lpos) + n
    z = ca.SX.sym("z", nl)
    Lz = [[None] * n for _ in range(n)]
    for t, (i, k) in enumerate(lpos):
        Lz[i][k] = z[t]
    dz = [z[len(lpos) + i] for i in range(n)]
    b = ca.SX.sym("b", n)
    solve = ca.Function(f"{m}_fd_derivs_solve", [z, b], [ldl_solve(Lz, dz, b)], {"cse": True})
    pack = ca.vertcat(*[L[i][k] for i, k in lpos], *dinv)
    first = ca.Function(f"{m}_fd_derivs_factor", [q, qd, tau], [pack, qdd, qdd], {"cse": True})
    a, ID = lagrangian_inverse(dv)
    dq_fn = ca.Function(f"{m}_fd_derivs_dq", [q, qd, a], [ca.densify(-ca.jacobian(ID, q))],
                        {"cse": True})
    if dv.composite.cut:
        Rqd = -(2 * dv.composite.C + ca.DM(dv.D))
    else:       # Gram-form C (stiffening) is not the Christoffel one: differentiate ID
        Rqd = -ca.jacobian(ID, qd)
    dqd_fn = ca.Function(f"{m}_fd_derivs_dqd", [q, qd], [ca.densify(Rqd)], {"cse": True})
    dtau_fn = ca.Function(f"{m}_fd_derivs_dtau", [z], [ca.densify(ldl_solve(Lz, dz, B))],
                          {"cse": True})
    r = nl + n                      # R's place in w; the pieces' exchanges after it
    base = r + n * n
    # the solve, cut once when large (n_q ~ 36: ~4.5k statements), placed per column
    solve_g = chunked(GenFunction("piece", solve, ""), max(PART // 4, PART - n))
    calls, extra = [], 0
    args = (("arg", 0), ("arg", 1), ("arg", 2))
    for fn, ins, outs in (
            (first, args, (("w", 0), ("w", nl), ("res", 0, 0))),
            (dq_fn, (("arg", 0), ("arg", 1), ("w", nl)), (("w", r),)),
            (dqd_fn, (("arg", 0), ("arg", 1)), (("w", r),)),
            (dtau_fn, (("w", 0),), (("res", 3, 0),))):
        cs, nx = _embed(fn, ins, outs, base)
        calls += cs
        extra = max(extra, nx)
        if fn is dq_fn or fn is dqd_fn:     # the n solves of R's columns
            k = 1 if fn is dq_fn else 2
            for j in range(n):
                cs, nx = _place(solve_g, (("w", 0), ("w", r + j * n)), (("res", k, j * n),),
                                base)
                calls += cs
                extra = max(extra, nx)
    # the same function in one piece, for evaluation (SX: the checks replay it)
    Q, QD, TAU = (ca.MX.sym(x, v.numel()) for x, v in (("q", q), ("qd", qd), ("tau", tau)))
    pk, acc, _ = first(Q, QD, TAU)
    many = solve.map(n)
    X1 = many(ca.repmat(pk, 1, n), dq_fn(Q, QD, acc))
    X2 = many(ca.repmat(pk, 1, n), dqd_fn(Q, QD))
    fn = ca.Function(f"{m}_fd_derivs", [Q, QD, TAU], [acc, X1, X2, dtau_fn(pk)],
                     ["q", "qd", "tau"], ["qdd", "dqdd_dq", "dqdd_dqd", "dqdd_dtau"]).expand()
    return ChunkedFunction("fd_derivs", fn, doc, tuple(calls), base + extra)
