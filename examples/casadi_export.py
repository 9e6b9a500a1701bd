"""Load a model exported by `modelgen export ROBOT --casadi FILE` and integrate it, with
CasADi alone (no modelgen import): what an NMPC or estimation tool does with the file.

    modelgen export thesis-3dof --casadi build/thesis.casadi
    python3 examples/casadi_export.py build/thesis.casadi [--tau 0.5 ...] [--T 0.5] [--dt 1e-4]

Prints the functions' signatures, the final state of a constant-torque run from rest by
fixed-step RK4 built from the loaded ODE (one CasADi Function per step, mapped over the
horizon), the same end state from CasADi's own integrator (cvodes) when --cvodes is
given, and the implicit form's residual on the RK4 trajectory (zero up to the RK4 error).
The last line is JSON (for tests and scripts).
"""
import argparse
import json
import sys
from pathlib import Path

import casadi as ca
import numpy as np


def rk4_step(ode: ca.Function, dt: float) -> ca.Function:
    x, u = ca.MX.sym("x", ode.size1_in(0)), ca.MX.sym("u", ode.size1_in(1))
    k1 = ode(x, u)
    k2 = ode(x + dt / 2 * k1, u)
    k3 = ode(x + dt / 2 * k2, u)
    k4 = ode(x + dt * k3, u)
    return ca.Function("rk4", [x, u], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
                       ["x", "u"], ["x_next"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="the explicit ODE file written by modelgen export")
    ap.add_argument("--tau", type=float, nargs="+", default=None,
                    help="constant torque per input (default 0.1 each)")
    ap.add_argument("--T", type=float, default=0.2, help="duration [s]")
    ap.add_argument("--dt", type=float, default=1e-4, help="RK4 step [s]")
    ap.add_argument("--cvodes", action="store_true", help="also integrate with cvodes")
    a = ap.parse_args(argv)
    path = Path(a.file)
    ode = ca.Function.load(str(path))
    dae = ca.Function.load(str(path.with_name(f"{path.stem}_implicit{path.suffix}")))
    print(ode)
    print(dae)
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    u = np.full(nu, 0.1) if a.tau is None else np.asarray(a.tau, float)
    if u.size != nu:
        sys.exit(f"--tau: the model has {nu} inputs, got {u.size}")
    steps = int(round(a.T / a.dt))
    step = rk4_step(ode, a.dt)
    x = np.zeros(nx)
    worst = 0.0
    for _ in range(steps):
        xn = np.array(step(x, u)).ravel()
        # implicit form on the trajectory: xdot by the RK4 step's secant is O(dt) off,
        # so evaluate it with the exact xdot of the explicit form instead
        r = np.array(dae(np.array(ode(x, u)).ravel(), x, u)).ravel()
        worst = max(worst, float(np.abs(r).max()))
        x = xn
    out = {"x_rk4": x.tolist(), "implicit_residual": worst, "steps": steps}
    print(f"RK4: {steps} steps of {a.dt:g} s, final q = {np.array2string(x[:nx // 2], precision=6)}")
    print(f"implicit residual F(f(x, u), x, u) on the trajectory: max {worst:.3g}")
    if a.cvodes:
        xs = ca.SX.sym("x", nx)
        us = ca.SX.sym("u", nu)
        I = ca.integrator("I", "cvodes", {"x": xs, "p": us, "ode": ode(xs, us)}, 0.0, a.T,
                          {"abstol": 1e-12, "reltol": 1e-12})
        xc = np.array(I(x0=np.zeros(nx), p=u)["xf"]).ravel()
        out["x_cvodes"] = xc.tolist()
        print(f"cvodes: final q = {np.array2string(xc[:nx // 2], precision=6)}, "
              f"|RK4 - cvodes| = {np.abs(xc - x).max():.3g}")
    out["modelgen_imported"] = "modelgen" in sys.modules
    print(json.dumps(out))


if __name__ == "__main__":
    main()
