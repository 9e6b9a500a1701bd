"""Assumed-mode shape functions and their constant integrals.

The polynomial basis is built exactly in sympy (rational coefficients, one square
root per function for the normalisation) so a reviewer can read the polynomials and
the derivation carries no quadrature error. The clamped-free eigenfunctions are
transcendental; they are evaluated with mpmath at 40 digits.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mpmath
import numpy as np
import sympy as sp

from modelgen.description.spec import Arm

X = sp.Symbol("x", real=True)
_DPS = 40


@dataclass(frozen=True)
class ArmIntegrals:
    """Constant integrals of one arm; x runs from the arm root, dm = rho A dx."""
    mass: float
    Sx: float              # int x dm
    Jx: float              # int x^2 dm
    Spsi: np.ndarray       # int psi dm             (k,)
    Sxpsi: np.ndarray      # int x psi dm           (k,)
    Mee: np.ndarray        # int psi psi^T dm       (k, k)  (identity by construction)
    Kee: np.ndarray        # EI int psi'' psi''^T dx (k, k)
    psi_l: np.ndarray      # psi(l)                 (k,)
    dpsi_l: np.ndarray     # psi'(l)                (k,)


def _rat(v: float) -> sp.Rational:
    """The decimal the user wrote, exactly (0.392 -> 49/125, not the binary double)."""
    return sp.Rational(repr(float(v)))


@lru_cache(maxsize=64)
def _stieltjes(length: float, mass: float, k: int):
    """Unnormalised exact polynomials phi_k (sympy Poly) and scales 1/sqrt(rho A int phi^2).

    phi0 = 6 l^2 x^2 - 4 l x^3 + x^4 satisfies u(0) = u'(0) = u''(l) = u'''(l) = 0;
    the three-term (Stieltjes) recurrence keeps phi_k = P_k(x) phi0 so the set is
    L2-orthogonal, and scaling makes int psi psi^T dm the identity.
    """
    l, rhoA = _rat(length), _rat(mass) / _rat(length)
    x = sp.Poly(X, X)
    phis = [sp.Poly(6 * l**2 * X**2 - 4 * l * X**3 + X**4, X, domain="QQ")]
    norms = [_pint(phis[0] * phis[0], l)]
    while len(phis) < k:
        p1 = phis[-1]
        nxt = (x - _pint(x * p1 * p1, l) / norms[-1]) * p1
        if len(phis) >= 2:
            nxt = nxt - (norms[-1] / norms[-2]) * phis[-2]
        phis.append(nxt)
        norms.append(_pint(nxt * nxt, l))
    return tuple(phis), tuple(1 / sp.sqrt(rhoA * n) for n in norms)


def _pint(p: sp.Poly, l) -> sp.Rational:
    """Exact int_0^l p dx."""
    return p.integrate().eval(l)


def polynomial_basis(length: float, mass: float, k: int) -> tuple[sp.Expr, ...]:
    """Orthonormal clamped polynomials psi_1..psi_k as exact sympy expressions."""
    phis, scales = _stieltjes(length, mass, k)
    return tuple(s * p.as_expr() for p, s in zip(phis, scales))


def _eigen_betas(k: int) -> list[mpmath.mpf]:
    with mpmath.workdps(_DPS):
        f = lambda b: 1 / mpmath.cosh(b) + mpmath.cos(b)   # 1 + cos b cosh b = 0, scaled
        return [mpmath.findroot(f, (2 * i - 1) * mpmath.pi / 2) for i in range(1, k + 1)]


def eigen_basis(length: float, mass: float, k: int):
    """Clamped-free eigenfunctions psi_i(x) as mpmath callables (value, d/dx, d2/dx2)."""
    with mpmath.workdps(_DPS):
        l = mpmath.mpf(repr(float(length)))
        c = 1 / mpmath.sqrt(mpmath.mpf(repr(float(mass))))  # int phi^2 dx = l for this form
        out = []
        for b in _eigen_betas(k):
            s = (mpmath.cosh(b) + mpmath.cos(b)) / (mpmath.sinh(b) + mpmath.sin(b))
            g = b / l

            def fn(x, d=0, g=g, s=s):
                z = g * x
                ch, cs, sh, sn = mpmath.cosh(z), mpmath.cos(z), mpmath.sinh(z), mpmath.sin(z)
                if d == 0:
                    v = ch - cs - s * (sh - sn)
                elif d == 1:
                    v = g * (sh + sn - s * (ch - cs))
                else:
                    v = g * g * (ch + cs - s * (sh + sn))
                return c * v
            out.append(fn)
        return out


@lru_cache(maxsize=64)
def arm_integrals(arm: Arm) -> ArmIntegrals:
    k, l = arm.modes, arm.length
    if arm.basis == "polynomial":
        phis, scales = _stieltjes(arm.length, arm.mass, k)
        lr, rhoA = _rat(l), _rat(arm.mass) / _rat(l)
        sc = np.array([float(v.evalf(_DPS)) for v in scales])
        ev = lambda r: float(sp.Float(r, _DPS))
        outer = np.outer(sc, sc)
        x = sp.Poly(X, X)
        d2 = [p.diff(X).diff(X) for p in phis]
        return ArmIntegrals(
            mass=arm.mass, Sx=arm.mass * l / 2, Jx=arm.mass * l * l / 3,
            Spsi=sc * np.array([ev(rhoA * _pint(p, lr)) for p in phis]),
            Sxpsi=sc * np.array([ev(rhoA * _pint(x * p, lr)) for p in phis]),
            Mee=outer * np.array([[ev(rhoA * _pint(a * b, lr)) for b in phis] for a in phis]),
            Kee=outer * np.array([[ev(_rat(arm.EI) * _pint(a * b, lr)) for b in d2]
                                  for a in d2]),
            psi_l=sc * np.array([ev(p.eval(lr)) for p in phis]),
            dpsi_l=sc * np.array([ev(p.diff(X).eval(lr)) for p in phis]))
    fns = eigen_basis(arm.length, arm.mass, k)
    with mpmath.workdps(_DPS):
        L = mpmath.mpf(repr(float(l)))
        rhoA = mpmath.mpf(repr(float(arm.mass))) / L
        q = lambda f: float(mpmath.quad(f, [0, L / 2, L]))
        # Orthogonal eigenfunctions: int psi psi^T dm = I, and psi'''' = (beta/l)^4 psi
        # with vanishing clamped-free boundary terms gives a diagonal K (the tests
        # check both against quadrature).
        M = np.eye(k)
        K = np.diag([float(arm.EI * (b / L) ** 4 / rhoA) for b in _eigen_betas(k)])
        return ArmIntegrals(
            mass=arm.mass, Sx=arm.mass * l / 2, Jx=arm.mass * l * l / 3,
            Spsi=np.array([q(lambda x, a=a: rhoA * a(x)) for a in fns]),
            Sxpsi=np.array([q(lambda x, a=a: rhoA * x * a(x)) for a in fns]),
            Mee=M, Kee=K,
            psi_l=np.array([float(a(L)) for a in fns]),
            dpsi_l=np.array([float(a(L, 1)) for a in fns]))


def shape_at(arm: Arm, s: float) -> tuple[np.ndarray, np.ndarray]:
    """psi(s), psi'(s) at a point s of the arm (for an end-effector on the arm)."""
    if arm.basis == "polynomial":
        phis, scales = _stieltjes(arm.length, arm.mass, arm.modes)
        sr = _rat(s)
        sc = np.array([float(v.evalf(_DPS)) for v in scales])
        return (sc * np.array([float(p.eval(sr)) for p in phis]),
                sc * np.array([float(p.diff(X).eval(sr)) for p in phis]))
    fns = eigen_basis(arm.length, arm.mass, arm.modes)
    with mpmath.workdps(_DPS):
        S = mpmath.mpf(repr(float(s)))
        return (np.array([float(f(S)) for f in fns]), np.array([float(f(S, 1)) for f in fns]))


@dataclass(frozen=True)
class Foreshortening:
    """Integrals of the second-order axial shortening w(x) = 1/2 q_e^T H(x) q_e of one
    arm, H(x) = int_0^x psi' psi'^T dxi (docs/theory.md section 1.8). Pairs (r, s), r <= s,
    in `pairs` order index the symmetric H; x runs from the arm root, dm = rho A dx."""
    pairs: tuple            # ((r, s), ...) r <= s
    H_l: np.ndarray         # H(l)                   (k, k)
    SH: np.ndarray          # int H_p dm             (P,)
    SxH: np.ndarray         # int x H_p dm           (P,)
    PsiH: np.ndarray        # int psi_t H_p dm       (k, P)
    HH: np.ndarray          # int H_p H_p' dm        (P, P)


def _fs_polys(arm: Arm):
    phis, scales = _stieltjes(arm.length, arm.mass, arm.modes)
    k = arm.modes
    d1 = [p.diff(X) for p in phis]
    pairs = tuple((r, s) for r in range(k) for s in range(r, k))
    # antiderivatives vanishing at x = 0 (Poly.integrate has no constant term)
    Hs = [(d1[r] * d1[s]).integrate() for r, s in pairs]
    return phis, scales, pairs, Hs


@lru_cache(maxsize=64)
def foreshortening(arm: Arm) -> Foreshortening:
    """Exact foreshortening integrals of the polynomial basis (sympy, rational)."""
    if arm.basis != "polynomial":
        raise ValueError(f"foreshortening integrals need the polynomial basis, got "
                         f"{arm.basis!r}")
    phis, scales, pairs, Hs = _fs_polys(arm)
    k = arm.modes
    lr, rhoA = _rat(arm.length), _rat(arm.mass) / _rat(arm.length)
    sc = scales
    ev = lambda r: float(sp.N(r, _DPS))
    x = sp.Poly(X, X)
    # scale of pair p: sc_r sc_s (exact, one square root each)
    psc = [sc[r] * sc[s] for r, s in pairs]
    P = len(pairs)
    H_l = np.zeros((k, k))
    for p, (r, s) in enumerate(pairs):
        H_l[r, s] = H_l[s, r] = ev(psc[p] * Hs[p].eval(lr))
    SH = np.array([ev(psc[p] * rhoA * _pint(Hs[p], lr)) for p in range(P)])
    SxH = np.array([ev(psc[p] * rhoA * _pint(x * Hs[p], lr)) for p in range(P)])
    PsiH = np.array([[ev(sc[t] * psc[p] * rhoA * _pint(phis[t] * Hs[p], lr))
                      for p in range(P)] for t in range(k)]).reshape(k, P)
    HH = np.zeros((P, P))
    for p in range(P):
        for p2 in range(p, P):
            HH[p, p2] = HH[p2, p] = ev(psc[p] * psc[p2] * rhoA * _pint(Hs[p] * Hs[p2], lr))
    return Foreshortening(pairs, H_l, SH, SxH, PsiH, HH)


def foreshortening_at(arm: Arm, s: float) -> np.ndarray:
    """H(s) (k, k) at a point s of the arm (an end-effector on a stiffened arm)."""
    phis, scales, pairs, Hs = _fs_polys(arm)
    k, sr = arm.modes, _rat(s)
    H = np.zeros((k, k))
    for p, (r, t) in enumerate(pairs):
        H[r, t] = H[t, r] = float(sp.N(scales[r] * scales[t] * Hs[p].eval(sr), _DPS))
    return H
