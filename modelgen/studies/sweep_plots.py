"""Summary plots of a sweep, written beside its data (matplotlib, Agg).

- `heatmap_*.png`: for a grid with two numeric dimensions, the closed-loop L2 tip error
  over them (one panel per combination of the other dimensions, at most 12); points
  that failed are blank and counted in the title;
- `error_vs_<dim>.png`: the closed-loop and feedforward-alone L2 tip errors against each
  numeric dimension (failed points marked along the bottom);
- `distributions.png`: histograms of both errors and the count of each status.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

ERR = "cl_L2_tip"
ERR_FF = "ff_L2_tip"
_LABEL = "closed-loop L2 tip error [m s^1/2]"


def _numeric(spec, name) -> bool:
    from modelgen.studies.sweep_spec import inputs
    return inputs()[name].kind == "float"


def write(table, spec, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from modelgen.studies.output import staged
    cols = {n: np.asarray(table.column(n).to_pylist(), dtype=object) for n in table.column_names}
    ok = cols["status"] == "ok"
    err = np.array([np.nan if v is None else v for v in cols[ERR]], float)
    err_ff = np.array([np.nan if v is None else v for v in cols[ERR_FF]], float)
    err[~ok], err_ff[~ok] = np.nan, np.nan
    dims = spec.varying()
    num = [d for d in dims if _numeric(spec, d)]
    files = []
    with staged(out) as tmp:
        if spec.design == "grid" and len(num) >= 2:
            files += _heatmaps(plt, tmp, spec, cols, err, num[:2],
                               [d for d in dims if d not in num[:2]])
        for d in num:
            x = np.asarray(cols[d], float)
            fig, ax = plt.subplots(figsize=(6.5, 4))
            ax.scatter(x[ok], err[ok], s=10, label="closed loop")
            ax.scatter(x[ok], err_ff[ok], s=10, marker="x", label="inverse model")
            if (~ok).any():
                lo = np.nanmin(np.concatenate([err[ok], err_ff[ok]])) if ok.any() else 1.0
                ax.scatter(x[~ok], np.full((~ok).sum(), lo), s=14, c="r", marker="v",
                           label=f"failed ({(~ok).sum()})")
            if ok.any() and np.nanmin(err[ok]) > 0:
                ax.set_yscale("log")
            if _log_dim(spec, d):
                ax.set_xscale("log")
            ax.set_xlabel(d); ax.set_ylabel("L2 tip error [m s^1/2]")
            ax.grid(True, alpha=0.3); ax.legend(fontsize=8)
            ax.set_title(f"tip error against {d} ({len(x)} points)", fontsize=9)
            fig.tight_layout()
            f = tmp / f"error_vs_{d}.png"
            fig.savefig(f, dpi=100); plt.close(fig); files.append(f)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
        for e, name in ((err, "closed loop"), (err_ff, "inverse model")):
            v = e[np.isfinite(e)]
            if v.size:
                a1.hist(v, bins=min(40, max(5, int(np.sqrt(v.size)))), alpha=0.6, label=name)
        a1.set_xlabel("L2 tip error [m s^1/2]"); a1.set_ylabel("points"); a1.legend(fontsize=8)
        a1.set_title("error distribution (points that ran)", fontsize=9)
        names, counts = np.unique(cols["status"].astype(str), return_counts=True)
        a2.bar(names, counts); a2.set_ylabel("points"); a2.set_title("status", fontsize=9)
        fig.tight_layout()
        f = tmp / "distributions.png"
        fig.savefig(f, dpi=100); plt.close(fig); files.append(f)
    return [out / f.name for f in files]


def _log_dim(spec, name) -> bool:
    for d in spec.dims:
        if d.name == name:
            return d.scale == "log"
    return False


def _heatmaps(plt, tmp, spec, cols, err, xy, others) -> list[Path]:
    dx, dy = xy
    fx = np.array([np.nan if v is None else float(v) for v in cols[dx]])
    fy = np.array([np.nan if v is None else float(v) for v in cols[dy]])
    has = np.isfinite(fx) & np.isfinite(fy)      # NaN: the input does not apply there
    gx = sorted(set(fx[has].tolist()))
    gy = sorted(set(fy[has].tolist()))
    if not gx or not gy:
        return []
    combos = list(itertools.product(*[sorted(set(map(str, cols[o]))) for o in others]))
    combos = combos[:12]
    n = len(combos)
    ncol = min(n, 3)
    nrow = -(-n // ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.8 * nrow), squeeze=False)
    ix = {v: i for i, v in enumerate(gx)}
    iy = {v: i for i, v in enumerate(gy)}
    finite = err[np.isfinite(err)]
    vmin, vmax = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    from matplotlib.colors import LogNorm, Normalize
    norm = LogNorm(vmin, vmax) if finite.size and vmin > 0 and vmax > vmin else Normalize(vmin, vmax)
    im = None
    for a, combo in zip(axs.flat, combos):
        sel = has.copy()
        for o, v in zip(others, combo):
            sel &= cols[o].astype(str) == v
        Z = np.full((len(gy), len(gx)), np.nan)
        for i in np.flatnonzero(sel):
            Z[iy[fy[i]], ix[fx[i]]] = err[i]
        im = a.pcolormesh(np.arange(len(gx) + 1), np.arange(len(gy) + 1), Z, norm=norm,
                          cmap="viridis")
        a.set_xticks(np.arange(len(gx)) + 0.5, [f"{v:.3g}" for v in gx], fontsize=7,
                     rotation=45 if len(gx) > 6 else 0)
        a.set_yticks(np.arange(len(gy)) + 0.5, [f"{v:.3g}" for v in gy], fontsize=7)
        a.set_xlabel(dx); a.set_ylabel(dy)
        failed = int(np.isnan(err[sel]).sum())
        title = ", ".join(f"{o} = {v}" for o, v in zip(others, combo)) or "all points"
        if not sel.any():
            title += f" ({dx} or {dy} does not apply)"
        a.set_title(title + (f" ({failed} failed)" if failed else ""), fontsize=8)
    for a in list(axs.flat)[n:]:
        a.axis("off")
    if im is not None:
        fig.colorbar(im, ax=axs, label=_LABEL, shrink=0.8)
    f = tmp / f"heatmap_{dx}_{dy}.png"
    fig.savefig(f, dpi=100); plt.close(fig)
    return [f]
