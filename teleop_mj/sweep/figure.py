"""The sweep's summary figure: a metric against one swept key (lines, or dots for random keys) or
two (a heat map for two grid keys, coloured dots otherwise), per controller.

Where several points share the plotted keys' values (seeds, the other keys), a line shows their
mean and a band their min to max; a heat map cell shows their mean. Only points with a finite
value of the metric are drawn. The paper's bounds are drawn on e_P_max_* and e_F_max_* metrics.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from teleop_mj import metrics
from teleop_mj.sweep.spec import Sweep

NAME = "summary.png"


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _bound(metric: str) -> float | None:
    if metric.startswith("e_P_max"):
        return metrics.E_P_BOUND
    if metric.startswith("e_F_max"):
        return metrics.E_F_BOUND
    return None


def _log(values: np.ndarray) -> bool:
    """A log scale where the values are positive and span more than two decades."""
    return values.size > 0 and bool(np.all(values > 0)) and values.max() > 100 * values.min()


def draw(sweep: Sweep, header: list[str], rows: list[dict[str, str]], path: Path) -> str:
    """Write the figure to ``path``; return "" or why there is none."""
    metric, x, y = sweep.figure["metric"], sweep.figure.get("x"), sweep.figure.get("y")
    if x is None:
        return "nothing is swept: no figure"
    if metric not in header:
        return f"the metric {metric!r} is not in the table (no point finished with it): no figure"
    data = {}
    for c in sweep.controllers:
        mine = [r for r in rows if r["controller"] == c]
        cols = [np.array([_float(r.get(k, "")) for r in mine]) for k in (x, y or x, metric)]
        keep = np.isfinite(cols[2]) & np.isfinite(cols[0]) & np.isfinite(cols[1])
        data[c] = [v[keep] for v in cols]
    if not any(d[2].size for d in data.values()):
        return f"no point has a finite {metric}: no figure"
    fig = Figure(figsize=(6.4 if y is None else 4.2 * len(data) + 1.0, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    if y is None:
        _lines(fig.add_subplot(), data, sweep, x, metric)
    else:
        _maps(fig, data, sweep, x, y, metric)
    fig.suptitle(f"{metric}: {Path(sweep.path).name}, {sum(d[2].size for d in data.values())} points", fontsize=10)
    fig.savefig(path, dpi=110)
    return ""


def _lines(ax, data: dict, sweep: Sweep, x: str, metric: str) -> None:
    every = np.concatenate([d[2] for d in data.values()])
    for c, (xs, _, ms) in data.items():
        if x in sweep.grid:
            levels = np.unique(xs)
            groups = [ms[xs == v] for v in levels]
            mean = np.array([g.mean() for g in groups])
            line, = ax.plot(levels, mean, "o-", label=c)
            ax.fill_between(levels, [g.min() for g in groups], [g.max() for g in groups], alpha=0.2,
                            color=line.get_color())
        else:
            ax.plot(xs, ms, ".", alpha=0.6, label=c)
    bound = _bound(metric)
    if bound is not None:
        ax.axhline(bound, color="k", ls="--", lw=0.8, label=f"paper's bound {bound:g}")
    if _log(every):
        ax.set_yscale("log")
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _maps(fig, data: dict, sweep: Sweep, x: str, y: str, metric: str) -> None:
    every = np.concatenate([d[2] for d in data.values()])
    norm = LogNorm(every.min(), every.max()) if _log(every) else Normalize(every.min(), every.max())
    axes = fig.subplots(1, len(data), squeeze=False)[0]
    for ax, (c, (xs, ys, ms)) in zip(axes, data.items()):
        if x in sweep.grid and y in sweep.grid:
            xv, yv = np.unique(xs), np.unique(ys)
            cells = np.full((yv.size, xv.size), np.nan)
            for i, b in enumerate(yv):
                for j, a in enumerate(xv):
                    sel = (xs == a) & (ys == b)
                    if sel.any():
                        cells[i, j] = ms[sel].mean()
            im = ax.imshow(cells, origin="lower", aspect="auto", norm=norm, cmap="viridis")
            ax.set_xticks(range(xv.size), [f"{v:g}" for v in xv])
            ax.set_yticks(range(yv.size), [f"{v:g}" for v in yv])
        else:
            im = ax.scatter(xs, ys, c=ms, s=14, norm=norm, cmap="viridis")
        ax.set_title(c, fontsize=10)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
    fig.colorbar(im, ax=list(axes), label=metric)
