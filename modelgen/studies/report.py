"""The review document of a derivation: `modelgen derive ROBOT [--format md|tex]`.

What an engineer checks by eye before trusting the generated code: the parameters as
they were read, the coordinates, the exact shape functions with their boundary checks,
the constant integrals, the Gram matrix of every segment, which coordinates each entry
of M(q) depends on, the entries themselves for small models, and the cost of every
generated function before and after common-subexpression elimination.

Nothing here feeds the generated code. The document only reads what spec, shapes,
bodies, chain and codegen produce, so it shows the numbers the code is built from.
Numbers are printed with 12 significant digits; the output is deterministic (no
dates, no absolute paths), so two documents can be diffed.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import mpmath
import numpy as np
import sympy as sp
from sympy.printing.latex import LatexPrinter
from sympy.printing.str import StrPrinter

from modelgen import __version__
from modelgen.planar import shapes
from modelgen.planar.bodies import body_integrals
from modelgen.planar.chain import Derivation, derive
from modelgen.planar.functions import functions
from modelgen.symbolic import GenFunction
from modelgen.emit.documents import article, tex_escape
from modelgen.description.outputs import OUTPUTS
from modelgen.description.spec import Robot

FORMATS = ("md", "tex")
SMALL = 4             # print the entries of M when n_q <= SMALL
DIGITS = 12           # significant digits of every printed number
_DEP_POINTS = 5       # random configurations for the numerical dependency check
_DEP_TOL = 1e-9       # |dM_ij/dq_k| <= _DEP_TOL * max|M| at every point: no dependence
_TEX_COLS = 5         # numeric columns per LaTeX table before it is split


# ----------------------------------------------------------------- formatting

class Raw:
    """Cell or text whose markdown and LaTeX forms differ (LaTeX is not escaped)."""
    __slots__ = ("md", "tex")

    def __init__(self, md: str, tex: str | None = None):
        self.md, self.tex = md, md if tex is None else tex

    def __add__(self, other):
        o = other if isinstance(other, Raw) else Raw(other, tex_escape(other))
        return Raw(self.md + o.md, self.tex + o.tex)

    def __radd__(self, other):
        return Raw(other, tex_escape(other)) + self




def _fmt(v: float) -> str:
    v = float(v)
    if v == 0:
        return "0"
    return f"{v:.{DIGITS}g}"


def _tex_fmt(v: float) -> str:
    s = _fmt(v)
    if "e" in s:
        m, e = s.split("e")
        return rf"{m}\times 10^{{{int(e)}}}"
    if s in ("inf", "-inf", "nan"):
        return r"\mathrm{" + s + "}"
    return s


def num(v: float) -> Raw:
    return Raw(_fmt(v), f"${_tex_fmt(v)}$")


def _math(md: str, tex: str) -> Raw:
    return Raw(md, f"${tex}$")


def _tex_long_int(s: str, group: int = 10) -> str:
    """A long digit string with break points, for inline math."""
    neg = s.startswith("-")
    d = s[1:] if neg else s
    parts = [d[max(0, i - group):i] for i in range(len(d), 0, -group)][::-1]
    return ("-" if neg else "") + r"\allowbreak{}".join(parts)


class _Str(StrPrinter):
    def _print_Float(self, e):
        return _fmt(float(e))


class _Tex(LatexPrinter):
    def _print_Float(self, e):
        return _tex_fmt(float(e))


def sym_str(e: sp.Expr) -> str:
    return _Str().doprint(e)


def sym_tex(e: sp.Expr, names: dict | None = None) -> str:
    return _Tex({"symbol_names": names or {}}).doprint(e)


class _Doc:
    """Accumulates one document in markdown or LaTeX."""

    def __init__(self, fmt: str):
        self.fmt, self.out = fmt, []

    @property
    def md(self) -> bool:
        return self.fmt == "md"

    def text(self, x) -> str:
        if isinstance(x, Raw):
            return x.md if self.md else x.tex
        return str(x) if self.md else tex_escape(x)

    def join(self, *parts) -> str:
        return "".join(self.text(p) for p in parts)

    def h(self, level: int, *title):
        t = self.join(*title)
        if self.md:
            self.out += ["#" * level + " " + t, ""]
        else:
            # level 1 is the title (\maketitle in LaTeX)
            cmd = {1: "section", 2: "section", 3: "subsection"}.get(level, "subsubsection")
            self.out += [f"\\{cmd}{{{t}}}", ""]

    def p(self, *parts):
        """A paragraph of parts (plain strings are escaped for LaTeX, Raw parts are not)."""
        self.out += [self.join(*parts), ""]

    def para(self, md: str, tex: str):
        """A paragraph given verbatim in both formats."""
        self.out += [md if self.md else tex, ""]

    def raw(self, tex: str):
        """A verbatim LaTeX paragraph (only called on the LaTeX path)."""
        self.out += [tex, ""]

    def items(self, rows):
        if self.md:
            self.out += ["- " + self.join(*r) if isinstance(r, tuple) else "- " + self.text(r)
                         for r in rows] + [""]
        else:
            self.out.append(r"\begin{itemize}")
            self.out += [r"\item " + (self.join(*r) if isinstance(r, tuple) else self.text(r))
                         for r in rows]
            self.out += [r"\end{itemize}", ""]

    def code(self, lines):
        """A verbatim block (markdown only; LaTeX uses `display`)."""
        self.out += ["```"] + list(lines) + ["```", ""]

    def display(self, lines: list[str]):
        """LaTeX display math; several lines become an aligned block (use & in them)."""
        if len(lines) == 1 and "&" not in lines[0]:
            self.out += [r"\[", lines[0], r"\]", ""]
        else:
            self.out += [r"\begin{align*}", " \\\\\n".join(lines), r"\end{align*}", ""]

    def table(self, header, rows, align: str | list | None = None, split: int | None = None):
        """A table; `split` caps the LaTeX columns after the first (repeated) one."""
        ncol = len(header)
        if align is None:
            align = ["l"] + ["r"] * (ncol - 1)
        elif isinstance(align, str):
            align = re.findall(r"[lrc]|p\{[^}]*\}", align)
        align = list(align)
        assert len(align) == ncol, (align, header)
        if self.md:
            cell = lambda x: self.text(x).replace("|", r"\|").replace("\n", " ")
            sep = {"l": ":--", "r": "--:", "c": ":-:"}
            self.out.append("| " + " | ".join(cell(h) for h in header) + " |")
            self.out.append("|" + "|".join(sep.get(a, ":--") for a in align) + "|")
            for r in rows:
                self.out.append("| " + " | ".join(cell(c) for c in r) + " |")
            self.out.append("")
            return
        groups = [list(range(ncol))]
        if split and ncol - 1 > split:
            groups = [[0] + list(range(s, min(s + split, ncol))) for s in range(1, ncol, split)]

        def cell(x, i):   # p{} columns are set ragged right (rows end in \tabularnewline)
            t = self.text(x)
            return r"\raggedright " + t if align[i].startswith("p") and t else t
        for g in groups:
            spec = "".join(align[i] for i in g)
            self.out.append(r"\begingroup\small")
            self.out.append(rf"\begin{{longtable}}{{{spec}}}")
            self.out.append(r"\toprule")
            self.out.append(" & ".join(cell(header[i], i) for i in g) + r" \tabularnewline")
            self.out.append(r"\midrule")
            self.out.append(r"\endhead")
            for r in rows:
                self.out.append(" & ".join(cell(r[i], i) for i in g) + r" \tabularnewline")
            self.out.append(r"\bottomrule")
            self.out.append(r"\end{longtable}")
            self.out.append(r"\endgroup")
            self.out.append("")

    def matrix(self, row_labels, col_labels, A, corner=""):
        A = np.atleast_2d(np.asarray(A, dtype=float))
        rows = [[row_labels[i]] + [num(v) for v in A[i]] for i in range(A.shape[0])]
        self.table([corner] + list(col_labels), rows, split=_TEX_COLS)

    def render(self) -> str:
        return "\n".join(self.out).rstrip("\n") + "\n"


# ----------------------------------------------------------------- coordinates

@dataclass(frozen=True)
class Coord:
    index: int      # position in q
    md: str         # θ1, q1_2
    tex: str        # \theta_{1}, q_{1,2}
    body: int       # 1-based
    mode: int       # 0: the joint angle, r >= 1: mode r of the body's arm

    @property
    def label(self) -> Raw:
        return _math(self.md, self.tex)


def coordinates(robot: Robot) -> list[Coord]:
    """q = [θ1..θN, q_{1,1}..q_{1,k1}, q_{2,1}..]: the order of the generated q vector."""
    out = [Coord(j, f"θ{j + 1}", rf"\theta_{{{j + 1}}}", j + 1, 0)
           for j in range(robot.n_joints)]
    i = robot.n_joints
    for n, k in enumerate(robot.arm_modes, 1):
        for r in range(1, k + 1):
            out.append(Coord(i, f"q{n}_{r}", f"q_{{{n},{r}}}", n, r))
            i += 1
    return out


def coord_set(coords: list[Coord], idx) -> Raw:
    """'θ2, θ3, q1_1…q1_10' (runs of three or more consecutive coordinates shortened)."""
    idx = sorted(idx)
    if not idx:
        return Raw("const", r"const")
    group = lambda c: ("q", c.body) if c.mode else ("θ",)
    runs, cur = [], [idx[0]]
    for i in idx[1:]:
        if i == cur[-1] + 1 and group(coords[i]) == group(coords[cur[-1]]):
            cur.append(i)
        else:
            runs.append(cur)
            cur = [i]
    runs.append(cur)
    md, tex = [], []
    for r in runs:
        if len(r) >= 3:
            md.append(f"{coords[r[0]].md}…{coords[r[-1]].md}")
            tex.append(f"${coords[r[0]].tex}\\ldots {coords[r[-1]].tex}$")
        else:
            md += [coords[i].md for i in r]
            tex += [f"${coords[i].tex}$" for i in r]
    return Raw(", ".join(md), ", ".join(tex))


def _symbols(coords):
    syms = [sp.Symbol(c.md, real=True) for c in coords]
    return syms, {s: c.tex for s, c in zip(syms, coords)}


# ----------------------------------------------------------------- CasADi -> sympy

class _Unsupported(Exception):
    pass


_UNARY = {ca.OP_SIN: sp.sin, ca.OP_COS: sp.cos, ca.OP_TAN: sp.tan, ca.OP_EXP: sp.exp,
          ca.OP_LOG: sp.log, ca.OP_SQRT: sp.sqrt, ca.OP_NEG: lambda a: -a,
          ca.OP_SQ: lambda a: a ** 2, ca.OP_TWICE: lambda a: 2 * a, ca.OP_INV: lambda a: 1 / a,
          ca.OP_FABS: sp.Abs, ca.OP_ASSIGN: lambda a: a, ca.OP_ASIN: sp.asin,
          ca.OP_ACOS: sp.acos, ca.OP_ATAN: sp.atan, ca.OP_SINH: sp.sinh, ca.OP_COSH: sp.cosh,
          ca.OP_TANH: sp.tanh}
_BINARY = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b,
           ca.OP_MUL: lambda a, b: a * b, ca.OP_DIV: lambda a, b: a / b,
           ca.OP_POW: lambda a, b: a ** b, ca.OP_CONSTPOW: lambda a, b: a ** b,
           ca.OP_ATAN2: sp.atan2}


def to_sympy(exprs, q: ca.SX, syms) -> list[sp.Expr]:
    """sympy expressions of scalar CasADi SX expressions in q (constants kept as doubles)."""
    f = ca.Function("to_sympy", [q], [ca.vertcat(*[ca.densify(e) for e in exprs])])
    w: dict[int, sp.Expr] = {}
    out: list = [sp.Integer(0)] * len(exprs)
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            w[o[0]] = syms[i[1]]
        elif op == ca.OP_OUTPUT:
            out[o[1]] = w[i[0]]
        elif op == ca.OP_CONST:
            c = f.instruction_constant(k)
            w[o[0]] = sp.Integer(int(c)) if c == int(c) and abs(c) < 2 ** 53 else sp.Float(c)
        elif op in _UNARY:
            w[o[0]] = _UNARY[op](w[i[0]])
        elif op in _BINARY:
            w[o[0]] = _BINARY[op](w[i[0]], w[i[1]])
        else:
            raise _Unsupported(f"CasADi operation {op}")
    return out


def _chop(e: sp.Expr, rel: float = 1e-12) -> sp.Expr:
    terms = sp.Add.make_args(sp.expand(e))
    coef = [(t.as_coeff_Mul()) for t in terms]
    big = max([abs(float(c)) for c, _ in coef] + [0.0])
    return sp.Add(*[c * m for c, m in coef if abs(float(c)) > rel * big])


def simplify_trig(e: sp.Expr) -> sp.Expr:
    """Cancel cos^2 + sin^2 and recombine angle sums; the caller checks the result."""
    e = sp.expand(sp.expand_trig(e))
    e = e.replace(lambda t: t.is_Pow and isinstance(t.base, sp.sin) and t.exp.is_Integer
                  and t.exp >= 2,
                  lambda t: t.base ** (int(t.exp) % 2)
                  * (1 - sp.cos(t.base.args[0]) ** 2) ** (int(t.exp) // 2))
    e = _chop(e)
    e = sp.trigsimp(e)
    e = _chop(e)
    trig = sorted(e.atoms(sp.sin, sp.cos), key=sp.default_sort_key)
    return sp.collect(e, trig) if trig else e


# ----------------------------------------------------------------- analyses

def _random_points(robot: Robot, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    N, n = robot.n_joints, robot.n_q
    pts = np.empty((count, n))
    pts[:, :N] = rng.uniform(-math.pi, math.pi, (count, N))
    pts[:, N:] = rng.uniform(-0.1, 0.1, (count, n - N))
    return pts


@dataclass
class Dependencies:
    """Coordinates each M_ij depends on (i <= j), and those that only appear structurally."""
    deps: dict          # (i, j) -> tuple of coordinate indices
    cancelled: dict     # (i, j) -> coordinates in the expression graph whose derivative vanishes


@lru_cache(maxsize=16)
def mass_dependencies(robot: Robot, points: int = _DEP_POINTS, seed: int = 0) -> Dependencies:
    """Structural dependence (jacobian sparsity of M w.r.t. q), confirmed numerically.

    A coordinate that occurs in an entry's expression graph can still cancel exactly
    (cos^2 + sin^2 of an absolute angle): such a structural dependence whose derivative
    vanishes at `points` random configurations is reported as `cancelled`, not as a
    dependence.
    """
    dv = derive(robot)
    n = dv.n
    JM = ca.jacobian(ca.vec(dv.M), dv.q)
    S = JM.sparsity()
    rows, cols = S.get_triplet()
    struct = {}
    for r, c in zip(rows, cols):
        struct.setdefault(r, set()).add(c)
    f = ca.Function("dM", [dv.q], [ca.densify(JM), ca.densify(dv.M)])
    dmax = np.zeros((n * n, n))
    mmax = 0.0
    for pt in _random_points(robot, points, seed):
        d, m = f(pt)
        dmax = np.maximum(dmax, np.abs(np.array(d.full())))
        mmax = max(mmax, float(np.max(np.abs(np.array(m.full())))))
    tol = _DEP_TOL * max(mmax, 1.0)
    deps, cancelled = {}, {}
    for j in range(n):
        for i in range(j + 1):
            r = i + j * n           # ca.vec is column-major
            s = struct.get(r, set())
            deps[i, j] = tuple(sorted(k for k in s if dmax[r, k] > tol))
            cancelled[i, j] = tuple(sorted(k for k in s if dmax[r, k] <= tol))
    return Dependencies(deps, cancelled)


@dataclass
class MassEntry:
    i: int
    j: int
    expr: sp.Expr | None      # simplified and checked, or None
    raw: str                  # CasADi's own printout (fallback)


@lru_cache(maxsize=16)
def mass_entries(robot: Robot) -> tuple[MassEntry, ...]:
    """The upper triangle of M, row by row, as sympy expressions checked against CasADi.

    An entry whose conversion or simplification fails, or whose simplified form does
    not reproduce CasADi's value at 4 random configurations, has expr None.
    """
    dv = derive(robot)
    coords = coordinates(robot)
    syms, _ = _symbols(coords)
    n = dv.n
    idx = [(i, j) for i in range(n) for j in range(i, n)]
    exprs = [dv.M[i, j] for i, j in idx]
    try:
        conv = to_sympy(exprs, dv.q, syms)
    except _Unsupported:
        conv = [None] * len(idx)
    f = ca.Function("M", [dv.q], [ca.densify(dv.M)])
    pts = _random_points(robot, 4, seed=1)
    Mnum = [np.array(f(p).full()) for p in pts]
    out = []
    for (i, j), e, c in zip(idx, exprs, conv):
        s = None
        if c is not None:
            try:
                s = simplify_trig(c)
                g = sp.lambdify(syms, s, "math")
                for p, Mv in zip(pts, Mnum):
                    v = float(g(*p))
                    if not abs(v - Mv[i, j]) <= 1e-9 * max(1.0, np.max(np.abs(Mv))):
                        s = None
                        break
            except Exception:   # best effort: any sympy failure falls back to CasADi's print
                s = None
        out.append(MassEntry(i, j, s, str(e)))
    return tuple(out)



@dataclass
class GravityTerms:
    """g(q) = dV_g/dq of a model with [gravity]: which coordinates each g_i depends on
    (structural, confirmed numerically like M's), and V_g and g at the undeformed
    configuration q = (theta, 0) as sympy expressions checked against CasADi (None where
    the simplification failed its check)."""
    deps: tuple               # per coordinate i: coordinate indices g_i depends on
    cancelled: tuple          # per i: structural dependences whose derivative vanishes
    V0: sp.Expr | None        # V_g(theta, 0)
    g0: tuple                 # g_i(theta, 0), sp.Expr or None


@lru_cache(maxsize=16)
def gravity_terms(robot: Robot, points: int = _DEP_POINTS, seed: int = 0) -> GravityTerms:
    dv = derive(robot)
    n, N = dv.n, robot.n_joints
    Jg = ca.jacobian(dv.gravity, dv.q)
    rows, cols = Jg.sparsity().get_triplet()
    struct: dict = {}
    for r_, c_ in zip(rows, cols):
        struct.setdefault(r_, set()).add(c_)
    f = ca.Function("dg", [dv.q], [ca.densify(Jg), ca.densify(dv.gravity)])
    dmax, gmax = np.zeros((n, n)), 0.0
    for pt in _random_points(robot, points, seed):
        d_, g_ = f(pt)
        dmax = np.maximum(dmax, np.abs(np.array(d_.full())))
        gmax = max(gmax, float(np.max(np.abs(np.array(g_.full())))))
    tol = _DEP_TOL * max(gmax, 1.0)
    deps = tuple(tuple(sorted(k for k in struct.get(i, ()) if dmax[i, k] > tol))
                 for i in range(n))
    canc = tuple(tuple(sorted(k for k in struct.get(i, ()) if dmax[i, k] <= tol))
                 for i in range(n))
    # V_g and g at q_e = 0: functions of the joint angles only, small enough to print
    coords = coordinates(robot)
    syms, _ = _symbols(coords)
    sub = ca.vertcat(dv.q[:N], ca.SX.zeros(n - N))
    exprs = ca.substitute([dv.potential] + [dv.gravity[i] for i in range(n)], [dv.q], [sub])
    fv = ca.Function("Vg0", [dv.q], [ca.vertcat(*exprs)])
    pts = _random_points(robot, 4, seed=1)
    pts[:, N:] = 0.0
    vals = [np.array(fv(p).full()).ravel() for p in pts]
    try:
        conv = to_sympy(exprs, dv.q, syms)
    except _Unsupported:
        conv = [None] * len(exprs)
    out = []
    for k, c in enumerate(conv):
        e = None
        if c is not None:
            try:
                e = simplify_trig(c)
                fn = sp.lambdify(syms, e, "math")
                scale = max(1.0, max(float(np.max(np.abs(v))) for v in vals))
                if not all(abs(float(fn(*p)) - v[k]) <= 1e-9 * scale for p, v in zip(pts, vals)):
                    e = None
            except Exception:   # best effort, like mass_entries
                e = None
        out.append(e)
    return GravityTerms(deps, canc, out[0], tuple(out[1:]))


@dataclass
class OpCount:
    slot: str
    name: str
    doc: str
    before: int | None        # instructions without CSE
    after: int                # instructions of the generated function (CSE)
    nodes_before: int | None
    nodes_after: int


def uncse_functions(robot: Robot) -> dict:
    """slot -> the generated function's outputs built without CSE (by codegen itself: a
    CSE'd casadi.Function cannot give back its original graph)."""
    return {g.slot: g.fn for g in functions(robot, cse=False)}


def _same_signature(f: ca.Function, g: GenFunction) -> bool:
    return (f.n_in() == g.fn.n_in() and f.n_out() == g.fn.n_out()
            and all(f.size_in(i) == g.fn.size_in(i) for i in range(f.n_in()))
            and all(f.size_out(i) == g.fn.size_out(i) for i in range(f.n_out())))


def operation_counts(robot: Robot) -> list[OpCount]:
    raws = uncse_functions(robot)
    out = []
    for g in functions(robot):
        raw = raws.get(g.slot)
        raw = raw if raw is not None and _same_signature(raw, g) else None
        out.append(OpCount(g.slot, g.fn.name(), g.doc,
                           raw.n_instructions() if raw is not None else None,
                           g.fn.n_instructions(),
                           raw.n_nodes() if raw is not None else None, g.fn.n_nodes()))
    return out


# ----------------------------------------------------------------- shape functions

def _rat(v: float) -> sp.Rational:
    return sp.Rational(repr(float(v)))


@dataclass
class PolyShape:
    """psi_k = scale * monic, scale = rational * sqrt(integer), monic in QQ[x]."""
    psi: sp.Expr
    scale: sp.Expr
    monic: sp.Poly


def _split(psi: sp.Expr) -> PolyShape:
    X = shapes.X
    scale, rest = psi.as_independent(X, as_Add=False)
    try:
        monic = sp.Poly(rest, X, domain="QQ")
    except (sp.PolynomialError, sp.CoercionFailed):   # not scale * rational polynomial
        lc = sp.Poly(psi, X).LC()
        scale, monic = lc, sp.Poly(sp.expand(psi / lc), X, domain="QQ")
    return PolyShape(psi, scale * monic.LC(), monic.monic())


@dataclass
class PolyChecks:
    at0: list            # exact psi_k(0)
    d_at0: list          # exact psi_k'(0)
    d2_l: list           # exact psi_k''(l)
    d3_l: list           # exact psi_k'''(l)
    gram: list           # exact rho A int psi_i psi_j dx, (k, k)


def polynomial_checks(arm, ps: list[PolyShape]) -> PolyChecks:
    l, rhoA = _rat(arm.length), _rat(arm.mass) / _rat(arm.length)
    X = shapes.X
    at0 = [s.scale * s.monic.eval(0) for s in ps]
    d_at0 = [s.scale * s.monic.diff(X).eval(0) for s in ps]
    d2 = [s.scale * s.monic.diff((X, 2)).eval(l) for s in ps]
    d3 = [s.scale * s.monic.diff((X, 3)).eval(l) for s in ps]
    gram = [[rhoA * a.scale * b.scale * (a.monic * b.monic).integrate().eval(l)
             for b in ps] for a in ps]
    return PolyChecks(at0, d_at0, d2, d3, gram)


def _tex_exact(v: sp.Expr) -> str:
    """An exact p/q or p/q sqrt(r) for inline math, with break points in long integers."""
    if v == 0:
        return "0"
    c, r = sp.sympify(v).as_coeff_Mul()
    if not (c.is_Rational and (r == 1 or (r.is_Pow and r.exp == sp.Rational(1, 2)
                                          and r.base.is_Integer))):
        return sp.latex(v)
    s = _tex_long_int(str(c.p))
    if r != 1:
        b = str(r.base)   # \sqrt{} cannot break across lines: long radicands get sqrt( )
        s += (r"\sqrt{" + b + "}") if len(b) <= 24 else \
            (r"\operatorname{sqrt}(" + _tex_long_int(b) + ")")
    if c.q != 1:
        s += r"\,/\," + _tex_long_int(str(c.q))
    return s


def _eigen_constants(arm):
    with mpmath.workdps(40):
        betas = shapes._eigen_betas(arm.modes)
        sig = [(mpmath.cosh(b) + mpmath.cos(b)) / (mpmath.sinh(b) + mpmath.sin(b))
               for b in betas]
        L = mpmath.mpf(repr(float(arm.length)))
        c = 1 / mpmath.sqrt(mpmath.mpf(repr(float(arm.mass))))

        def d3(b, s, x):   # psi''' (eigen_basis gives up to the second derivative)
            g = b / L
            z = g * x
            return c * g ** 3 * (mpmath.sinh(z) - mpmath.sin(z)
                                 - s * (mpmath.cosh(z) + mpmath.cos(z)))
        fns = shapes.eigen_basis(arm.length, arm.mass, arm.modes)
        checks = [(f(0), f(0, 1), f(L, 2), d3(b, s, L)) for f, b, s in zip(fns, betas, sig)]
        return ([float(b) for b in betas], [float(s) for s in sig], float(c),
                [[float(v) for v in ch] for ch in checks])


# ----------------------------------------------------------------- segments

@dataclass
class SegmentInfo:
    body: int                 # 1-based
    kind: str                 # "hub" (joint frame) or "tip" (arm-end frame)
    parts: list
    modes: int


def segment_layout(robot: Robot) -> list[SegmentInfo]:
    """Which parts each chain segment carries, in chain.derive's order."""
    out = []
    bis = body_integrals(robot)
    N = robot.n_joints
    for j, bi in enumerate(bis):
        A = SegmentInfo(j + 1, "hub", ["hub"], bi.n_modes)
        out.append(A)
        end = A
        if bi.arm is not None:
            A.parts.append("arm" if bi.n_modes else "arm (rigid)")
            if bi.n_modes:
                end = SegmentInfo(j + 1, "tip", [], 0)
                out.append(end)
        if bi.tip is not None:
            end.parts.append("tip")
        if j == N - 1 and robot.payload is not None:
            end.parts.append("payload")
    return out


# ----------------------------------------------------------------- the document

def render(robot: Robot, fmt: str = "md") -> str:
    """The review document of `robot` as markdown ("md") or a LaTeX article ("tex")."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r} (choose {' or '.join(FORMATS)})")
    dv = derive(robot)
    coords = coordinates(robot)
    d = _Doc(fmt)
    _title(d, robot)
    _parameters(d, robot)
    _coordinates(d, robot, coords)
    _shape_functions(d, robot)
    _segments(d, robot, dv, coords)
    if robot.gravity is not None:
        _gravity(d, robot, dv, coords)
    if robot.stiffening != "none" and not robot.rigid and robot.n_elastic:
        _stiffening(d, robot)
    deps = mass_dependencies(robot)
    _dependencies(d, robot, coords, deps)
    if robot.n_q <= SMALL:
        _mass_entries(d, robot, coords)
    _op_counts(d, operation_counts(robot))
    body = d.render()
    if fmt == "md":
        return body
    return article(f"modelgen review: {robot.name}", body)




def _title(d: _Doc, r: Robot):
    if d.md:
        d.h(1, f"modelgen review: {r.name}")
    if r.description:
        d.p(r.description)
    d.items([
        ("source: ", Raw(f"`{Path(r.source).name}`", r"\texttt{" + tex_escape(Path(r.source).name)
                         + "}"), f" (modelgen {__version__})"),
        f"{r.n_joints} joint(s), {r.n_elastic} elastic coordinate(s): n_q = {r.n_q}, "
        f"output '{r.output}' ({r.n_out} component(s))"
        + ("; rigid robot (every arm rigid, no elastic coordinates)" if r.rigid else ""),
        _gravity_line(r) + "; SI units throughout; inertias are about each "
        "part's connecting face, com is the distance from that face to the centroid",
    ])


def _gravity_line(r: Robot) -> str:
    if r.gravity is None:
        text = "no gravity (planar, horizontal)"
    else:
        dx, dy = r.gravity.direction
        text = (f"gravity g = {_fmt(r.gravity.g)} m/s^2 along [{_fmt(dx)}, {_fmt(dy)}] (x "
                "along theta = 0 of joint 1; section Gravity)")
    if r.stiffening != "none" and not r.rigid:
        text += f"; geometric stiffening: {r.stiffening} (section Geometric stiffening)"
    return text


def _parameters(d: _Doc, r: Robot):
    d.h(2, "Parameters")
    d.h(3, "Rigid parts")
    rows = []
    for n, b in enumerate(r.bodies, 1):
        for part, rg in (("hub", b.hub), ("tip", b.tip)):
            if rg is not None:
                rows.append([str(n), part, num(rg.length), num(rg.mass), num(rg.inertia),
                             num(rg.com)])
    if r.payload is not None:
        p = r.payload
        rows.append([str(r.n_joints), "payload (on the end face)", num(p.length), num(p.mass),
                     num(p.inertia), num(p.com)])
    d.table(["body", "part", "length [m]", "mass [kg]", "inertia [kg m^2]", "com [m]"], rows,
            "llrrrr")
    arms = [(n, b.arm, k) for (n, b), k in zip(enumerate(r.bodies, 1), r.arm_modes) if b.arm]
    if arms:
        d.h(3, "Flexible arms")
        d.table(["body", "length l [m]", "mass [kg]", "rho A [kg/m]", "EI [N m^2]",
                 "modes (used)", "basis"],
                [[str(n), num(a.length), num(a.mass), num(a.mass / a.length), num(a.EI),
                  f"{a.modes} ({k})", a.basis] for n, a, k in arms], "lrrrrrl")
    d.h(3, "Joints")
    bis = body_integrals(r)
    d.table(["joint", "armature [kg m^2]", "joint to next joint [m]",
             "own first moment about the joint [kg m]"],
            [[str(n), num(b.armature), num(b.length), num(bi.first_moment)]
             for (n, b), bi in zip(enumerate(r.bodies, 1), bis)])
    d.h(3, "End-effector, damping, analysis")
    comp = OUTPUTS[r.output].formula
    dm = r.damping
    dee = (f"D_ee = 2 zeta sqrt(K_ee) with zeta = {_fmt(dm.zeta)}" if dm.zeta
           else f"D_ee = d K_ee with d = {_fmt(dm.d)} s")
    d.items([
        f"end-effector: body {r.ee_body + 1}, x = {_fmt(r.ee_x)} m from joint {r.ee_body + 1} "
        f"along the undeformed axis; output '{r.output}' = [{comp}]",
        f"damping: D_rr = {_fmt(dm.joint)} I; {dee}",
        f"analysis joints: {r.joints}",
    ])


def _coordinates(d: _Doc, r: Robot, coords):
    d.h(2, "Coordinates")
    d.para("q = [θ; q_e] in this order (the order of the generated functions' q). Elastic "
           "coordinates are modal amplitudes in m·sqrt(kg) (the arm’s own ∫ψψᵀ dm = I).",
           r"$q = [\theta;\, q_e]$ in this order (the order of the generated functions' $q$). "
           r"Elastic coordinates are modal amplitudes in m$\sqrt{\mathrm{kg}}$ "
           r"(the arm's own $\int \psi\psi^\top\,dm = I$).")
    rows = []
    for c in coords:
        meaning = f"joint {c.body} angle [rad]" if c.mode == 0 else \
            f"arm {c.body}, mode {c.mode}: the term ψ{c.mode}(x)·{c.md} of u{c.body}(x)"
        if not d.md and c.mode:
            meaning = Raw("", rf"arm {c.body}, mode {c.mode}: $\psi_{{{c.mode}}}(x)\,"
                          rf"{c.tex}$ in $u_{{{c.body}}}(x)$")
        rows.append([f"q[{c.index}]", c.label, meaning])
    d.table(["index", "symbol", "meaning"], rows, "llp{11cm}" if not d.md else "lll")


def _psi(k) -> Raw:
    return _math(f"ψ{k}", rf"\psi_{{{k}}}")


def _shape_functions(d: _Doc, r: Robot):
    d.h(2, "Shape functions and arm integrals")
    bis = body_integrals(r)
    flexible = [(n, b.arm, bi) for (n, b), bi in zip(enumerate(r.bodies, 1), bis)
                if b.arm is not None and bi.n_modes]
    if not flexible:
        d.p("No elastic coordinates: every arm is rigid in this model."
            if any(b.arm for b in r.bodies) else "No flexible arm.")
    for n, arm, bi in flexible:
        d.h(3, f"Arm of body {n}: l = {_fmt(arm.length)} m, {arm.modes} mode(s), "
               f"{arm.basis} basis")
        if arm.basis == "polynomial":
            _polynomial_section(d, arm)
        else:
            _eigen_section(d, arm)
        _integrals_section(d, n, arm, bi.arm)


def _polynomial_section(d: _Doc, arm):
    k = arm.modes
    ps = [_split(p) for p in shapes.polynomial_basis(arm.length, arm.mass, k)]
    l, rhoA = _rat(arm.length), _rat(arm.mass) / _rat(arm.length)
    if d.md:
        d.p(f"Exact (sympy), x in m from the arm root, l = {l} m, rho A = {rhoA} kg/m "
            "(the decimals of the description, as exact rationals):")
        d.code([f"ψ{i}(x) = {s.psi}" for i, s in enumerate(ps, 1)])
    else:
        d.raw(r"Exact (sympy), $x$ in m from the arm root, "
              f"$l = {sp.latex(l)}$ m, $\\rho A = {sp.latex(rhoA)}$ kg/m "
              "(the decimals of the description, as exact rationals).")
        short = [sp.latex(s.psi) for s in ps]
        if all(len(t) <= 200 for t in short):
            d.display([rf"\psi_{{{i}}}(x) &= {t}" for i, t in enumerate(short, 1)])
        else:
            d.raw(r"Each $\psi_k(x) = s_k\, p_k(x)$ with $p_k$ monic; exact $s_k$ and "
                  r"coefficients of $p_k$:")
            for i, s in enumerate(ps, 1):
                d.raw(f"{{\\raggedright $s_{{{i}}} = {_tex_exact(s.scale)}$\\par}}")
                coeffs = s.monic.all_coeffs()[::-1]
                rows = [[Raw("", f"$x^{{{e}}}$"), Raw("", f"${_tex_exact(c)}$")]
                        for e, c in enumerate(coeffs) if c != 0]
                d.table([Raw("", f"$p_{{{i}}}$"), "exact coefficient"], rows, "lp{14cm}")
    d.para("Decimal coefficients of x^j:", r"Decimal coefficients of $x^j$:")
    deg = max(s.monic.degree() for s in ps)
    rows = []
    for e in range(deg + 1):
        vals = [float(sp.N(s.scale * s.monic.coeff_monomial(shapes.X ** e), 30)) for s in ps]
        if any(vals):
            rows.append([_math(f"x^{e}", f"x^{{{e}}}")] + [num(v) for v in vals])
    d.table([""] + [_psi(i) for i in range(1, k + 1)], rows, split=_TEX_COLS)
    ch = polynomial_checks(arm, ps)

    def ex(v):
        if v == 0:
            return Raw("0", "$0$")
        return num(float(sp.N(v, 30)))
    d.para("Exact checks (sympy, rational arithmetic): the clamped conditions at the root; "
           "psi_1 also meets the free-end conditions psi''(l) = psi'''(l) = 0, later members "
           "keep the clamped ones only (intended: the arm ends in a mass).",
           r"Exact checks (sympy, rational arithmetic): the clamped conditions at the root; "
           r"$\psi_1$ also meets the free-end conditions $\psi''(l) = \psi'''(l) = 0$, later "
           r"members keep the clamped ones only (intended: the arm ends in a mass).")
    hdr = [Raw("k", "$k$"), _math("ψk(0)", r"\psi_k(0)"), _math("ψk'(0)", r"\psi_k'(0)"),
           _math("ψk''(l)", r"\psi_k''(l)"), _math("ψk'''(l)", r"\psi_k'''(l)"),
           _math("∫ψk² dm", r"\int\psi_k^2\,dm")]
    d.table(hdr, [[str(i + 1), ex(ch.at0[i]), ex(ch.d_at0[i]), ex(ch.d2_l[i]), ex(ch.d3_l[i]),
                   ex(ch.gram[i][i])] for i in range(k)])
    off = all(ch.gram[i][j] == 0 for i in range(k) for j in range(k) if i != j)
    diag = all(ch.gram[i][i] == 1 for i in range(k))
    verdict = "holds." if off and diag else "FAILS."
    d.para("Orthonormality, exact: ∫ψi ψj dm = δij for all i, j: " + verdict,
           r"Orthonormality, exact: $\int \psi_i\psi_j\,dm = \delta_{ij}$ for all $i, j$: "
           + verdict)


def _eigen_section(d: _Doc, arm):
    betas, sig, c, checks = _eigen_constants(arm)
    if d.md:
        d.p("Clamped-free beam eigenfunctions, x in m from the arm root:")
        d.code(["ψk(x) = c [cosh(βk x/l) - cos(βk x/l) - σk (sinh(βk x/l) - sin(βk x/l))]",
                f"c = 1/sqrt(m) = {_fmt(c)} 1/sqrt(kg),  l = {_fmt(arm.length)} m",
                "σk = (cosh βk + cos βk)/(sinh βk + sin βk),  1 + cos βk cosh βk = 0"])
    else:
        d.raw(r"Clamped-free beam eigenfunctions, $x$ in m from the arm root:")
        d.display([r"\psi_k(x) &= c\left[\cosh\frac{\beta_k x}{l} - \cos\frac{\beta_k x}{l}"
                   r" - \sigma_k\left(\sinh\frac{\beta_k x}{l} - \sin\frac{\beta_k x}{l}"
                   r"\right)\right]",
                   rf"c &= 1/\sqrt{{m}} = {_tex_fmt(c)}\ \mathrm{{kg}}^{{-1/2}},\quad "
                   rf"l = {_tex_fmt(arm.length)}\ \mathrm{{m}}",
                   r"\sigma_k &= \frac{\cosh\beta_k + \cos\beta_k}{\sinh\beta_k + \sin\beta_k},"
                   r"\quad 1 + \cos\beta_k\cosh\beta_k = 0"])
    d.table([Raw("k", "$k$"), _math("βk", r"\beta_k"), _math("σk", r"\sigma_k"),
             _math("βk/l [1/m]", r"\beta_k/l\ [1/\mathrm{m}]")],
            [[str(i + 1), num(b), num(s), num(b / arm.length)]
             for i, (b, s) in enumerate(zip(betas, sig))])
    d.para("Checks: ψk(0) = c[(1 - 1) - σk(0 - 0)] = 0 and "
           "ψk'(0) = c βk/l [(0 + 0) - σk(1 - 1)] = 0 exactly; the free-end values below are "
           "evaluated at 40 digits.",
           r"Checks: $\psi_k(0) = c[(1 - 1) - \sigma_k(0 - 0)] = 0$ and "
           r"$\psi_k'(0) = c\,\frac{\beta_k}{l}[(0 + 0) - \sigma_k(1 - 1)] = 0$ exactly; "
           r"the free-end values below are evaluated at 40 digits.")
    d.table([Raw("k", "$k$"), _math("ψk(0)", r"\psi_k(0)"), _math("ψk'(0)", r"\psi_k'(0)"),
             _math("ψk''(l)", r"\psi_k''(l)"), _math("ψk'''(l)", r"\psi_k'''(l)")],
            [[str(i + 1)] + [num(v) for v in ch] for i, ch in enumerate(checks)])


def _integrals_section(d: _Doc, n: int, arm, ai):
    k = arm.modes
    d.para(f"Constant integrals of arm {n} (x from the arm root, dm = rho A dx):",
           rf"Constant integrals of arm {n} ($x$ from the arm root, $dm = \rho A\,dx$):")
    d.table(["quantity", "value"],
            [[Raw("mass [kg]", r"mass [kg]"), num(ai.mass)],
             [_math("∫x dm [kg m]", r"\int x\,dm\ [\mathrm{kg\,m}]"), num(ai.Sx)],
             [_math("∫x² dm [kg m²]", r"\int x^2\,dm\ [\mathrm{kg\,m^2}]"), num(ai.Jx)]])
    d.table([Raw("k", "$k$"), _math("∫ψk dm", r"\int\psi_k\,dm"),
             _math("∫x ψk dm", r"\int x\psi_k\,dm"), _math("ψk(l)", r"\psi_k(l)"),
             _math("ψk'(l)", r"\psi_k'(l)")],
            [[str(i + 1), num(ai.Spsi[i]), num(ai.Sxpsi[i]), num(ai.psi_l[i]),
              num(ai.dpsi_l[i])] for i in range(k)])
    lab = [_psi(i) for i in range(1, k + 1)]
    d.para("∫ψ ψ^T dm:", r"$\int\psi\psi^\top\,dm$:")
    d.matrix(lab, lab, ai.Mee)
    d.para("K_ee = EI ∫ψ'' ψ''^T dx [1/s²] (with ∫ψψ^T dm = I, its eigenvalues are squared "
           "frequencies of the arm clamped at the root, without hub, tip or payload):",
           r"$K_{ee} = EI\int\psi''\psi''^\top\,dx$ [1/s$^2$] (with "
           r"$\int\psi\psi^\top dm = I$, its eigenvalues are squared frequencies of the arm "
           r"clamped at the root, without hub, tip or payload):")
    d.matrix(lab, lab, ai.Kee)


def _segments(d: _Doc, r: Robot, dv: Derivation, coords):
    d.h(2, "Segments and Gram matrices")
    if d.md:
        d.p("chain.derive splits the chain into rigid-frame segments: a body's hub frame (its "
            "joint o_n, angle β = sum of the joint angles so far plus the elastic end rotations "
            "of the arms before it) carries the hub and the arm, and, when the arm is flexible, "
            "the arm-end frame (the deflected end e_n, angle β + ψ'(l)ᵀ q_e) carries the tip "
            "and the payload. Every material point of a segment is r(s) = Σ_j f_j(s) c_j(q) with "
            "s the distance from the reference point along the undeformed axis: c_1 = P, "
            "c_2 = R(β) e1, c_{2+r} = q_{n,r} R(β) e2, and f_1 = 1, f_2 = s, "
            "f_{2+r} = ψ_r(s - a) (a the hub length; zero off the arm). The Gram matrix "
            "G_jl = ∫ f_j f_l dm holds the constant integrals (mass, first and second moments "
            "about P, ∫ψ dm, a∫ψ dm + ∫xψ dm, ∫ψψᵀ dm), and with J_j = ∂c_j/∂q the kinetic "
            "energy ½ Σ G_jl ċ_jᵀ ċ_l gives M = Σ_jl G_jl J_jᵀ J_l and "
            "C = Σ_jl G_jl J_jᵀ dJ_l/dt, h = C q̇. For particles the Christoffel symbols "
            "reduce to r_i · r_jk, so this C is the Christoffel matrix (Ṁ − 2C "
            "skew-symmetric). The armatures are added to the diagonal of M afterwards.")
    else:
        d.raw(r"\texttt{chain.derive} splits the chain into rigid-frame segments: a body's hub "
              r"frame (its joint $o_n$, angle $\beta$ = sum of the joint angles so far plus the "
              r"elastic end rotations of the arms before it) carries the hub and the arm, and, "
              r"when the arm is flexible, the arm-end frame (the deflected end $e_n$, angle "
              r"$\beta + \psi'(l)^\top q_e$) carries the tip and the payload. Every material point "
              r"of a segment is $r(s) = \sum_j f_j(s)\, c_j(q)$ with $s$ the distance from the "
              r"reference point along the undeformed axis: $c_1 = P$, $c_2 = R(\beta) e_1$, "
              r"$c_{2+r} = q_{n,r} R(\beta) e_2$, and $f_1 = 1$, $f_2 = s$, "
              r"$f_{2+r} = \psi_r(s - a)$ ($a$ the hub length; zero off the arm). The Gram matrix "
              r"$G_{jl} = \int f_j f_l\,dm$ holds the constant integrals (mass, first and second "
              r"moments about $P$, $\int\psi\,dm$, $a\int\psi\,dm + \int x\psi\,dm$, "
              r"$\int\psi\psi^\top dm$), and with $J_j = \partial c_j/\partial q$ the kinetic "
              r"energy $\frac12\sum G_{jl}\,\dot c_j^\top \dot c_l$ gives "
              r"$M = \sum_{jl} G_{jl} J_j^\top J_l$ and "
              r"$C = \sum_{jl} G_{jl} J_j^\top \dot J_l$, $h = C\dot q$. For particles the "
              r"Christoffel symbols reduce to $r_i\cdot r_{jk}$, so this $C$ is the Christoffel "
              r"matrix ($\dot M - 2C$ skew-symmetric). The armatures are added to the diagonal of "
              r"$M$ afterwards.")
    layout = segment_layout(r)
    if len(layout) != len(dv.segments) or any(
            len(s.bases) != 2 + li.modes + len(_fs_pairs(r, li))
            for s, li in zip(dv.segments, layout)):
        layout = None
    syms, names = _symbols(coords)
    for si, seg in enumerate(dv.segments):
        li = layout[si] if layout else None
        if li is None:
            d.h(3, f"Segment {si + 1}")
        else:
            frame = "hub frame" if li.kind == "hub" else "arm-end frame"
            d.h(3, f"Segment {si + 1}: body {li.body}, {frame} ({', '.join(li.parts)})")
        try:
            b = to_sympy([seg.beta], dv.q, syms)[0]
            beta = sym_str(b), sym_tex(b, names)
        except _Unsupported:
            beta = str(seg.beta), r"\text{\texttt{" + tex_escape(str(seg.beta)) + "}}"
        nb = len(seg.bases)
        if li is not None:
            P = (f"o{li.body}", f"o_{{{li.body}}}") if li.kind == "hub" else \
                (f"e{li.body}", f"e_{{{li.body}}}")
            labels = [("P", "P")] + _basis_labels(r, li, _fs_pairs(r, li), coords)[1:]
            d.p(_math(f"P = {P[0]}", f"P = {P[1]}"), ", ",
                _math(f"β = {beta[0]}", rf"\beta = {beta[1]}"), "; bases: ",
                *sum(([_math(f"c{j + 1} = {a}", f"c_{{{j + 1}}} = {b}"), ", "]
                      for j, (a, b) in enumerate(labels)), [])[:-1])
        else:
            d.p(_math(f"β = {beta[0]}", rf"\beta = {beta[1]}"))
        lab = [_math(f"c{j + 1}", f"c_{{{j + 1}}}") for j in range(nb)]
        d.matrix(lab, lab, seg.G, corner="G")


def _basis_labels(r: Robot, li, fs_pairs, coords):
    """(md, tex) labels of a segment's bases c_j: P, R(beta) e1, q R(beta) e2 per mode and
    the foreshortening bases -gamma q_r q_s R(beta) e1 (gamma 1/2 when r = s, else 1)."""
    P = (f"o{li.body}", f"o_{{{li.body}}}") if li.kind == "hub" else \
        (f"e{li.body}", f"e_{{{li.body}}}")
    labels = [(f"P = {P[0]}", f"P = {P[1]}"), ("R(β) e1", r"R(\beta)e_1")]
    labels += [(f"{coords[_elastic_index(r, li.body, m)].md} R(β) e2",
                rf"{coords[_elastic_index(r, li.body, m)].tex}\,R(\beta)e_2")
               for m in range(1, li.modes + 1)]
    for a, b in fs_pairs:
        ca_, cb_ = (coords[_elastic_index(r, li.body, m + 1)] for m in (a, b))
        g = "1/2 " if a == b else ""
        gt = r"\tfrac12 " if a == b else ""
        labels.append((f"-{g}{ca_.md} {cb_.md} R(β) e1",
                       rf"-{gt}{ca_.tex}{cb_.tex}\,R(\beta)e_1"))
    return labels


def _fs_pairs(r: Robot, li) -> tuple:
    if li is None or li.kind != "hub" or not li.modes or r.stiffening == "none" or r.rigid:
        return ()
    return shapes.foreshortening(r.bodies[li.body - 1].arm).pairs


def _gravity(d: _Doc, r: Robot, dv: Derivation, coords):
    d.h(2, "Gravity")
    dx, dy = r.gravity.direction
    d.para(
        f"Uniform gravity of g = {_fmt(r.gravity.g)} m/s² along d = [{_fmt(dx)}, {_fmt(dy)}] "
        "(base frame, x along θ = 0 of joint 1) acts on every rigid part, the beams' "
        "distributed mass and their deflection. Its potential is V_g(q) = −g d·∫r dm "
        "= −Σ_segments Σ_j G_1j (g d · c_j(q)): with f_1 = 1 the first row of each segment's "
        "Gram matrix holds the mass moment of every basis, so the constants below are all "
        "of V_g. The generalised force g(q) = ∂V_g/∂q (CasADi's reverse derivative of V_g) is "
        "part of h: h = C q̇ + g(q), in the bundle, fd, every inverse and the plant; at rest "
        "B τ = g(q) + K q (modelgen equilibrium).",
        rf"Uniform gravity of $g = {_tex_fmt(r.gravity.g)}$ m/s$^2$ along "
        rf"$d = [{_tex_fmt(dx)}, {_tex_fmt(dy)}]$ (base frame, $x$ along $\theta = 0$ of "
        r"joint 1) acts on every rigid part, the beams' distributed mass and their "
        r"deflection. Its potential is $V_g(q) = -g\,d\cdot\int r\,dm = "
        r"-\sum_{\mathrm{seg}}\sum_j G_{1j}\,(g\,d\cdot c_j(q))$: with $f_1 = 1$ the first "
        r"row of each segment's Gram matrix holds the mass moment of every basis, so the "
        r"constants below are all of $V_g$. The generalised force "
        r"$g(q) = \partial V_g/\partial q$ (CasADi's reverse derivative of $V_g$) is part of "
        r"$h$: $h = C\dot q + g(q)$, in the bundle, fd, every inverse and the plant; at rest "
        r"$B\tau = g(q) + Kq$ (\texttt{modelgen equilibrium}).")
    layout = segment_layout(r)
    if len(layout) != len(dv.segments):
        layout = [None] * len(dv.segments)
    rows = []
    for si, (seg, li) in enumerate(zip(dv.segments, layout)):
        labels = _basis_labels(r, li, _fs_pairs(r, li), coords) if li is not None else None
        if labels is not None and len(labels) != len(seg.bases):
            labels = None
        for j in range(len(seg.bases)):
            if not seg.G[0, j]:
                continue
            lab = labels[j] if labels else (f"c{j + 1}", f"c_{{{j + 1}}}")
            rows.append([str(si + 1), _math(f"c{j + 1}", f"c_{{{j + 1}}}"),
                         _math(lab[0], lab[1]), num(float(seg.G[0, j]))])
    d.table(["segment", "basis", Raw("c_j(q)", "$c_j(q)$"),
             Raw("G_1j = ∫f_j dm", r"$G_{1j} = \int f_j\,dm$")], rows, "llll" if not d.md
            else "llll")
    gt = gravity_terms(r)
    d.h(3, "Which coordinates each entry of g depends on")
    d.para("From the jacobian sparsity of g with respect to q, confirmed numerically as for M "
           "(a structural dependence whose derivative vanishes at every sample is listed as "
           "cancelling).",
           r"From the jacobian sparsity of $g$ with respect to $q$, confirmed numerically as "
           r"for $M$ (a structural dependence whose derivative vanishes at every sample is "
           r"listed as cancelling).")
    rows = [[c.label, coord_set(coords, gt.deps[i]),
             coord_set(coords, gt.cancelled[i]) if gt.cancelled[i] else Raw("-", "--")]
            for i, c in enumerate(coords)]
    d.table([Raw("g_i", "$g_i$"), "depends on", "occurs but cancels"], rows,
            "lp{8cm}p{4cm}" if not d.md else "lll")
    N = r.n_joints
    d.h(3, "V_g and g at the undeformed configuration" if d.md else
        "Gravity at the undeformed configuration")
    d.para(f"At q = (θ, 0), checked against CasADi at 4 random joint configurations; "
           f"{DIGITS} significant digits. The elastic rows are the gravity loads on the "
           "undeformed arms (the static sag is K_ee q_e ≈ −g_e there).",
           r"At $q = (\theta, 0)$, checked against CasADi at 4 random joint configurations; "
           rf"{DIGITS} significant digits. The elastic rows are the gravity loads on the "
           r"undeformed arms (the static sag is $K_{ee} q_e \approx -g_e$ there).")
    _, names = _symbols(coords)
    pairs = [("V_g", "V_g", gt.V0)] + [(f"g[{c.md}]", f"g_{{{c.tex}}}", e)
                                        for c, e in zip(coords, gt.g0)]
    if d.md:
        d.code([f"{a}(θ, 0) = " + (sym_str(e) if e is not None else
                                    "(simplification failed its check)")
                for a, _, e in pairs])
    else:
        lines = []
        for _, b, e in pairs:
            lhs = rf"{b}(\theta, 0)"
            if e is None:
                lines.append(rf"{lhs} &= \text{{(simplification failed its check)}}")
            else:
                lines += _tex_lines(lhs, e, names)
        d.display(lines)
    del N


def _tex_lines(lhs: str, e: sp.Expr, names: dict, width: int = 110) -> list[str]:
    """`lhs &= e` as align* rows of at most about `width` characters of terms each."""
    terms = [sym_tex(t, names) for t in e.as_ordered_terms()] \
        if isinstance(e, sp.Add) else [sym_tex(e, names)]
    chunk, cur = [], ""
    for n_t, t in enumerate(terms):
        piece = t if n_t == 0 or t.startswith("-") else "+ " + t
        if cur and len(cur) + len(piece) > width:
            chunk.append(cur)
            cur = ""
        cur = (cur + " " + piece).strip()
    chunk.append(cur)
    return [f"{lhs} &= {chunk[0]}"] + [rf"&\quad {c}" for c in chunk[1:]]


def _stiffening(d: _Doc, r: Robot):
    d.h(2, "Geometric stiffening (foreshortening)")
    d.para("The second-order axial shortening of each flexible arm: a point at x from the arm "
           "root moves back along the arm by w(x) = ½ q_eᵀ H(x) q_e, "
           "H(x) = ∫_0^x ψ'(ξ) ψ'(ξ)ᵀ dξ, so that an axial load (centrifugal, gravity) "
           "changes the bending stiffness. In the segments it enters as the bases "
           "c = −γ q_r q_s R(β) e1 (γ = ½ for r = s, 1 otherwise) with f = H_rs(x); the end "
           "of the arm moves by −½ q_eᵀ H(l) q_e along it. Exact integrals of the polynomial "
           "basis (sympy, rational):",
           r"The second-order axial shortening of each flexible arm: a point at $x$ from the "
           r"arm root moves back along the arm by $w(x) = \tfrac12 q_e^\top H(x) q_e$, "
           r"$H(x) = \int_0^x \psi'(\xi)\psi'(\xi)^\top d\xi$, so that an axial load "
           r"(centrifugal, gravity) changes the bending stiffness. In the segments it enters "
           r"as the bases $c = -\gamma\, q_r q_s R(\beta) e_1$ ($\gamma = \tfrac12$ for "
           r"$r = s$, 1 otherwise) with $f = H_{rs}(x)$; the end of the arm moves by "
           r"$-\tfrac12 q_e^\top H(l) q_e$ along it. Exact integrals of the polynomial basis "
           r"(sympy, rational):")
    for n, b in enumerate(r.bodies, 1):
        if b.arm is None or not r.arm_modes[n - 1]:
            continue
        fs = shapes.foreshortening(b.arm)
        k = r.arm_modes[n - 1]
        d.h(3, f"Arm of body {n}")
        lab = [_psi(i) for i in range(1, k + 1)]
        d.para("H(l):", "$H(l)$:")
        d.matrix(lab, lab, fs.H_l)
        pl = [_math(f"H{a + 1}{b_ + 1}", f"H_{{{a + 1}{b_ + 1}}}") for a, b_ in fs.pairs]
        rows = [[pl[p], num(fs.SH[p]), num(fs.SxH[p])] +
                [num(fs.PsiH[t, p]) for t in range(k)] for p in range(len(fs.pairs))]
        d.table([Raw("pair", "pair"), _math("∫H dm", r"\int H\,dm"),
                 _math("∫x H dm", r"\int xH\,dm")] +
                [_math(f"∫ψ{t + 1} H dm", rf"\int\psi_{{{t + 1}}}H\,dm") for t in range(k)],
                rows)
        d.para("∫H Hᵀ dm over the pairs:", r"$\int H H^\top dm$ over the pairs:")
        d.matrix(pl, pl, fs.HH)


def _elastic_index(r: Robot, body: int, mode: int) -> int:
    return r.n_joints + sum(r.arm_modes[:body - 1]) + mode - 1


def _dependencies(d: _Doc, r: Robot, coords, deps: Dependencies):
    n = r.n_q
    d.h(2, "Which coordinates each entry of M depends on")
    d.para("Upper triangle of the symmetric M(q); 'const' marks a constant entry. Decided from "
           "the jacobian sparsity of M with respect to q, then confirmed numerically: a "
           f"coordinate that occurs in an entry's expression but whose derivative is at most "
           f"{_DEP_TOL:g}·max|M| at {_DEP_POINTS} random configurations cancels identically "
           "(cos² + sin² of an absolute angle) and is not listed.",
           r"Upper triangle of the symmetric $M(q)$; `const' marks a constant entry. Decided "
           r"from the jacobian sparsity of $M$ with respect to $q$, then confirmed numerically: "
           r"a coordinate that occurs in an entry's expression but whose derivative is at most "
           rf"${_tex_fmt(_DEP_TOL)}\cdot\max|M|$ at {_DEP_POINTS} random configurations cancels "
           r"identically ($\cos^2 + \sin^2$ of an absolute angle) and is not listed.")
    rows = []
    for i in range(n):
        row = [coords[i].label]
        for j in range(n):
            row.append(coord_set(coords, deps.deps[i, j]) if i <= j else Raw("", ""))
        rows.append(row)
    width = "p{2.1cm}" if n > 3 else "p{4cm}"
    d.table([Raw("M", "$M$")] + [c.label for c in coords], rows, ["l"] + [width] * n,
            split=6)
    counts: dict[int, int] = {}
    for v in deps.cancelled.values():
        for k in v:
            counts[k] = counts.get(k, 0) + 1
    if counts:
        d.p("Occur in the expressions but cancel identically: ",
            *sum(([coords[k].label, f" (in {counts[k]} entr{'y' if counts[k] == 1 else 'ies'})",
                   ", "] for k in sorted(counts)), [])[:-1], ".")
    free = [k for k in range(n) if not any(k in v for v in deps.deps.values())]
    if free:
        d.p("M does not depend on ", coord_set(coords, free), ".")


def _mass_entries(d: _Doc, robot: Robot, coords):
    d.h(2, "Entries of M")
    ents = mass_entries(robot)
    _, names = _symbols(coords)
    d.para("Converted from the CasADi expressions to sympy, with cos² + sin² cancelled and angle "
           "sums recombined; each printed entry was checked against the CasADi M at 4 random "
           f"configurations. Constants have {DIGITS} significant digits.",
           r"Converted from the CasADi expressions to sympy, with $\cos^2 + \sin^2$ cancelled and "
           r"angle sums recombined; each printed entry was checked against the CasADi $M$ at 4 "
           f"random configurations. Constants have {DIGITS} significant digits.")
    lab = lambda c: c.md
    if d.md:
        lines = []
        for e in ents:
            a, b = coords[e.i], coords[e.j]
            rhs = sym_str(e.expr) if e.expr is not None else \
                f"{e.raw}    (CasADi printout, 6 digits: simplification failed its check)"
            lines.append(f"M[{lab(a)},{lab(b)}] = {rhs}")
        d.code(lines)
        return
    lines = []
    for e in ents:
        a, b = coords[e.i], coords[e.j]
        lhs = f"M_{{{a.tex},{b.tex}}}"
        if e.expr is None:
            d.raw(f"${lhs}$ (CasADi printout, 6 digits; simplification failed its check): "
                  r"\texttt{" + tex_escape(e.raw) + "}")
            continue
        terms = [sym_tex(t, names) for t in e.expr.as_ordered_terms()] \
            if isinstance(e.expr, sp.Add) else [sym_tex(e.expr, names)]
        chunk, cur = [], ""
        for n_t, t in enumerate(terms):
            piece = t if n_t == 0 or t.startswith("-") else "+ " + t
            if cur and len(cur) + len(piece) > 110:
                chunk.append(cur)
                cur = ""
            cur = (cur + " " + piece).strip()
        chunk.append(cur)
        lines.append(f"{lhs} &= {chunk[0]}")
        lines += [rf"&\quad {c}" for c in chunk[1:]]
    if lines:
        d.display(lines)


def _op_counts(d: _Doc, counts: list[OpCount]):
    d.h(2, "Operation counts of the generated functions")
    prefix = counts[0].name[:-len(counts[0].slot)] if counts else ""
    d.para("CasADi instructions of each generated function without common-subexpression "
           "elimination (the same outputs built as a casadi.Function without the cse option) and "
           "as generated (with cse), and the expression-graph nodes of both.",
           r"CasADi instructions of each generated function \texttt{" + tex_escape(prefix)
           + r"}\emph{slot} without common-subexpression elimination (the same outputs built "
           r"as a \texttt{casadi.Function} without the \texttt{cse} option) and as generated "
           r"(with cse), and the expression-graph nodes of both.")
    opt = lambda v: "n/a" if v is None else str(v)
    rows = []
    for c in counts:
        saved = "n/a" if not c.before else f"{100 * (1 - c.after / c.before):.1f}%"
        rows.append([Raw(f"`{c.name}`", r"\texttt{" + tex_escape(c.slot) + "}"),
                     c.doc, opt(c.before), str(c.after), saved, opt(c.nodes_before),
                     str(c.nodes_after)])
    if d.md:
        d.table(["function", "computes", "instructions before CSE", "instructions after CSE",
                 "saved", "nodes before CSE", "nodes after CSE"], rows, "llrrrrr")
    else:
        d.table(["slot", "computes", "instr.", "w/ CSE", "saved", "nodes", "w/ CSE"], rows,
                "lp{4.5cm}rrrrr")
