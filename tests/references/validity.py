"""Validity range of the model's flexible arm against Exudyn: open-loop swings of the
bundled single-link in a vertical plane, with growing torque pulses.

The arm hangs at rest at theta = -pi/2 (gravity along it: no sag, q_e = 0 is its
equilibrium in both codes), and a one-period sine torque tau = A sin(2 pi t / T) over
T = 0.2 s swings it, then it moves freely until t = 1 s. The model (the bundled data with
gravity and without damping, 2 or 4 modes, foreshortening on or off) is integrated from
its `fd` function; Exudyn from its geometrically exact beam. Reported per amplitude: the
peak tip deflection / link length in Exudyn and the model's error in the tip deflection
history (max |w_model - w_exudyn| / max |w_exudyn|) and in the joint angle.

Run from the repository root:

    PYTHONPATH=.:tests python3 -m references.validity
"""
from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "modelgen" / "description" / "robots"
T_PULSE, T_END = 0.2, 1.0
THETA0 = -math.pi / 2
AMPLITUDES = (2.0, 5.0, 10.0, 20.0, 40.0)       # N m


def variant_text(modes: int, stiffening: bool) -> str:
    """The bundled single-link with gravity, no damping, `modes` modes."""
    text = (ROBOTS / "single-link.toml").read_text()
    lines = text.split("\n")
    i = lines.index("[damping]")
    lines = lines[:i] + [ln for ln in lines[i + 3:]]
    text = "\n".join(lines).replace("modes = 2", f"modes = {modes}")
    text = text.replace('name = "single-link"', f'name = "single-link-g{modes}{"s" if stiffening else ""}"')
    text += "\n[gravity]\ng = 9.81\ndirection = [0, -1]\n"
    if stiffening:
        text += '\n[model]\nstiffening = "foreshortening"\n'
    return text


def torque(A):
    return lambda t: A * math.sin(2 * math.pi * t / T_PULSE) if t < T_PULSE else 0.0


def model_swing(path, A, t_eval):
    """(theta, tip deflection) of the model at t_eval."""
    from scipy.integrate import solve_ivp

    from modelgen.description.spec import load
    from modelgen.planar.equilibrium import tip_rows
    from modelgen.planar.functions import functions
    r = load(str(path))
    fd = {g.slot: g.fn for g in functions(r)}["fd"]
    n = r.n_q
    tau = torque(A)
    (i0, psi), = tip_rows(r)

    def rhs(t, y):
        return np.concatenate([y[n:], np.array(fd(y[:n], y[n:], [tau(t)]), float).ravel()])

    y0 = np.zeros(2 * n)
    y0[0] = THETA0
    sol = solve_ivp(rhs, (0.0, T_END), y0, method="DOP853", rtol=1e-9, atol=1e-11,
                    t_eval=t_eval, max_step=T_PULSE / 50)
    assert sol.success, sol.message
    return sol.y[0], sol.y[i0:i0 + psi.size].T @ psi


def exudyn_swing(A, n_el=32, dt=5e-4):
    from references.exudyn_ref import simulate_link
    from references.fe import FEChain
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "sl.toml"
        p.write_text(variant_text(2, True))
        link = FEChain.from_toml(p, n_el=1).links[0]
    return simulate_link(link, gravity=(0.0, -9.81), theta0=THETA0, t_end=T_END, dt=dt,
                         n_el=n_el, tau=torque(A))


def errors(A, cases=((2, True), (4, True), (2, False))):
    """Exudyn's peak deflection / arm length and the model errors, per (modes, stiffening)."""
    ex = exudyn_swing(A)
    t = ex[:, 0]
    L = 0.978
    peak = np.abs(ex[:, 2]).max()
    th_range = np.abs(ex[:, 1] - THETA0).max()
    out = {"ratio": peak / L}
    with tempfile.TemporaryDirectory() as d:
        for modes, stiff in cases:
            p = Path(d) / f"m{modes}{int(stiff)}.toml"
            p.write_text(variant_text(modes, stiff))
            th, w = model_swing(p, A, t)
            out[(modes, stiff)] = (np.abs(w - ex[:, 2]).max() / peak,
                                   np.abs(th - ex[:, 1]).max() / th_range)
    return out


def main(argv=None) -> int:
    amps = [float(a) for a in (argv or sys.argv[1:])] or AMPLITUDES
    print("A [N m]  max|w|/L   tip error (2 modes, stiff / 4 modes, stiff / 2 modes, none)"
          "   joint-angle error (same)")
    for A in amps:
        e = errors(A)
        keys = [(2, True), (4, True), (2, False)]
        print(f"{A:7.1f}  {e['ratio']:8.4f}   " +
              " / ".join(f"{100 * e[k][0]:6.2f} %" for k in keys) + "   " +
              " / ".join(f"{100 * e[k][1]:6.3f} %" for k in keys))
    return 0


if __name__ == "__main__":
    sys.exit(main())
