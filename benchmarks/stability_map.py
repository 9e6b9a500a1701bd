"""The mu_max map (target: 201 x 201 in <= 60 s here).

Times modelgen.studies.stability.stability_map over an N x N (theta2, theta3) grid as
`modelgen stability ROBOT --out DIR --grid N` runs it (lambda = 30, the feedforward's
default damping), with the reduced zero dynamics and the C runtime's batched
eigenvalues (the default), and, on a smaller grid, the former path (all of A~_mu,
numpy's eigenvalues) for the ratio and to confirm the maps are equal. Wall and CPU
seconds (CPU shows the cost when the machine is shared).

    python3 benchmarks/stability_map.py [--robot thesis-3dof] [--grid 201] [--small 41]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from modelgen.description.spec import load
from modelgen.native import feedforward as ffreg
from modelgen.planar.bodies import damping
from modelgen.studies import stability


def timed(f):
    w, c = time.perf_counter(), time.process_time()
    out = f()
    return out, time.perf_counter() - w, time.process_time() - c


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="thesis-3dof")
    ap.add_argument("--grid", type=int, default=201)
    ap.add_argument("--small", type=int, default=41)
    a = ap.parse_args(argv)
    r = load(a.robot)
    v = ffreg.resolve("modified-tip", {})
    D = damping(r, d=v["damping"], zeta=v["zeta"], joint_damping=v["joint_damping"])
    stability.native_eigenvalues(r)                  # build (or load) the runtime first
    print(f"{r.name}: lambda = {v['lambda']:g}, {stability.describe_damping(r, D)}")
    gs = np.linspace(-3.0, 3.0, a.small)
    new, wn, cn = timed(lambda: stability.stability_map(r, v["lambda"], D, gs, gs))
    old, wo, co = timed(lambda: stability.stability_map(r, v["lambda"], D, gs, gs,
                                                        reduced=False))
    same = new.intervals == old.intervals and np.array_equal(new.mu_max, old.mu_max)
    print(f"{a.small} x {a.small}: former path {wo:.2f} s wall ({co:.2f} s CPU), reduced + "
          f"native {wn:.2f} s wall ({cn:.2f} s CPU): x {co / cn:.2f} in CPU; maps "
          f"{'identical' if same else 'DIFFER'}")
    g = np.linspace(-3.0, 3.0, a.grid)
    m, w, c = timed(lambda: stability.stability_map(r, v["lambda"], D, g, g))
    print(f"{a.grid} x {a.grid}: {w:.1f} s wall ({c:.1f} s CPU), "
          f"{1e6 * c / g.size ** 2:.0f} us CPU per configuration; mu_max median "
          f"{np.median(m.mu_max):.4f}, min {m.mu_max.min():.4f}")


if __name__ == "__main__":
    main()
