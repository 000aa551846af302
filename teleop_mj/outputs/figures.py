"""Paper-style figures (Figs. 4-9 of Sect. 4.2) of one run, or of several controllers overlaid.

A figure is a tuple of panels and a panel a tuple of curves (a label and a function of the
Result); :func:`_draw_panel` draws any panel for one run or for several:

* one run: one colour per curve;
* several runs: one colour per controller (the same in every figure), one line style per curve.

Error panels (e_P, e_F, estimation errors) plot log |e| with a floor (FLOOR), in both modes: e_P
spans 1e-12 m (ENDOB, converged) to mm (touch-down), and its converged sign flips every few
steps, so a linear or symlog axis shows either nothing or a solid band. The paper's claimed
bounds (5e-8 m, 1e-4 N) are drawn as reference lines, and named in the legend only when the line
is on the plotted scale. The lifted window (metrics.windows) is
shaded and the turn of the desired hand path (t = 5 s) is marked.

Figures are ``matplotlib.figure.Figure`` objects on an Agg canvas (no pyplot state), closed
after saving; every PNG is SIZE * DPI pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from teleop_mj import metrics

FIGURES: tuple[str, ...] = ("fig4_positions.png", "fig5_position_tracking.png", "fig6_force_tracking.png",
                            "fig7_virtual_control.png", "fig8_torques.png", "fig9_disturbance.png")

FLOOR = 1e-14      # log axes plot max(|e|, FLOOR)
SIZE = (9.0, 6.0)  # in
DPI = 110
ENVELOPE_BINS = 2000  # time bins drawn per curve (min and max of each; about two per pixel column)
STYLE = {"font.size": 11, "axes.titlesize": 11, "axes.labelsize": 11, "xtick.labelsize": 10,
         "ytick.labelsize": 10, "legend.fontsize": 10, "figure.titlesize": 12}
CONTROLLER_COLOURS = {"endob": "tab:blue", "ndob": "tab:orange", "baseline": "tab:green"}
SPARE_COLOURS = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
CURVE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
LINE_STYLES = ("-", "--", ":", "-.", (0, (6, 2, 1, 2, 1, 2)))
SHADE = dict(color="0.85", alpha=0.6, lw=0)
TURN = dict(color="0.35", ls=":", lw=1.1)
LIMIT = dict(color="k", ls="--", lw=1.0)
BOUND = dict(color="tab:red", ls="-.", lw=1.0)


@dataclass(frozen=True)
class Curve:
    label: str
    value: Callable  # Result -> array, one sample per control step


@dataclass(frozen=True)
class Panel:
    ylabel: str
    curves: tuple[Curve, ...]
    error: bool = False          # plot log |value|
    bound: float | None = None   # the paper's claimed convergence bound (error panels)
    limit: bool = False          # dashed lines at +-tau_max
    twin_f_h: bool = False       # right axis = -beta * left: reads the -f_h/beta curve as f_h
    symlog: bool = False         # symlog axis (signals with huge spikes), linear band from the data


GREEK = {"tau": r"\tau"}


def _tex(name: str) -> str:
    """'s_h_ref' -> $s_{h}^r$, 'd_P_hat' -> $\\hat{d}_{P}$, 'tau_m' -> $\\tau_{m}$."""
    base, _, sub = name.partition("_")
    hat, ref = sub.endswith("_hat"), sub.endswith("_ref")
    sub = sub.removesuffix("_hat").removesuffix("_ref")
    sym = GREEK.get(base, base)
    sym = r"\hat{" + sym + "}" if hat else sym
    return f"${sym}_{{{sub}}}" + ("^r$" if ref else "$")


def sig(name: str) -> Curve:
    return Curve(_tex(name), lambda r: r[name])


def est_error(name: str) -> Curve:
    return Curve(rf"$|{_tex(name + '_hat')[1:-1]} - {_tex(name)[1:-1]}|$", lambda r: r[name + "_hat"] - r[name])


SPECS: dict[str, tuple[str, tuple[Panel, ...]]] = {
    "fig4_positions.png": ("Fig. 4  Positions", (
        Panel("position [m]", tuple(sig(n) for n in ("s_h_ref", "s_h", "s_m", "s_s", "s_e"))),)),
    "fig5_position_tracking.png": ("Fig. 5  Position tracking", (
        Panel("(a) position [m]", (sig("s_m"), sig("s_s"),
                                   Curve(r"$\alpha\, s_s$", lambda r: r.scenario.teleop.alpha * r["s_s"]))),
        Panel(r"(b) $|e_P|$, $|e_P^{tip}|$ [m]",
              (Curve(r"$e_P$ (controller's kinematics)", lambda r: r["e_P"]),
               Curve(r"$e_P^{tip}$ (tips: $s_m^{tip} - \alpha s_s^{tip}$)", lambda r: r["e_P_tip"])),
              error=True, bound=5e-8))),
    "fig6_force_tracking.png": ("Fig. 6  Force tracking", (
        Panel(r"(a) $f_e$ [N]", (sig("f_e"), Curve(r"$-f_h/\beta$ (right axis: $f_h$)",
                                                   lambda r: -r["f_h"] / r.scenario.teleop.beta)), twin_f_h=True),
        Panel(r"(b) $|e_F|$ [N]", (sig("e_F"),), error=True, bound=1e-4))),
    "fig7_virtual_control.png": ("Fig. 7  Virtual control actions", (
        Panel(r"(a) $u_P$ [m/s$^2$]", (sig("u_P"),)),
        Panel(r"(b) $u_F$ [N/s]", (sig("u_F"),)))),
    "fig8_torques.png": ("Fig. 8  Motor torques", (
        Panel(r"(a) $\tau_m$ [N m]", (sig("tau_m"),), limit=True),
        Panel(r"(b) $\tau_s$ [N m]", (sig("tau_s"),), limit=True))),
    "fig9_disturbance.png": ("Fig. 9  Lumped disturbances and their estimates", (
        Panel(r"(a) $d_P$ [m/s$^2$]", (sig("d_P"), sig("d_P_hat"))),
        Panel(r"(b) $d_F$ [N/s] (symlog)", (sig("d_F"), sig("d_F_hat")), symlog=True),
        Panel(r"(c) $|\hat{d}_P - d_P|$ [m/s$^2$]", (est_error("d_P"),), error=True),
        Panel(r"(d) $|\hat{d}_F - d_F|$ [N/s]", (est_error("d_F"),), error=True))),
}
assert tuple(SPECS) == FIGURES


def controller_colours(names) -> dict[str, str]:
    """A fixed colour per known controller, spare colours (in order) for the others."""
    spare = iter(SPARE_COLOURS * 8)
    return {n: CONTROLLER_COLOURS.get(n) or next(spare) for n in names}


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """The contiguous True runs of mask as (t_start, t_end)."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(float(t[a]), float(t[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def _log_limits(values: list[np.ndarray], bound: float | None) -> tuple[float, float]:
    """A log axis from a low quantile (not the dips of zero crossings) to above the peak; exact zeros
    (at FLOOR) are left out of the quantile unless they are a large part of the curve."""
    v = np.concatenate([x[np.isfinite(x)] for x in values] + [np.array([bound or FLOOR])])
    if (v <= FLOOR).mean() < 0.25:
        v = v[v > FLOOR]
    lo = max(FLOOR, 10.0 ** np.floor(np.log10(np.quantile(v, 0.01))))
    hi = 10.0 ** np.ceil(np.log10(max(v.max(), bound or 0.0) * 1.5))
    return lo, max(hi, lo * 100)


def _envelope(t: np.ndarray, y: np.ndarray, bins: int = ENVELOPE_BINS) -> tuple[np.ndarray, np.ndarray]:
    """Per time bin the samples at min and max of y (in time order): the same picture, few points."""
    m = len(y) // bins
    if m < 3:
        return t, y
    n = m * bins
    rows = np.arange(bins) * m
    blocks = np.nan_to_num(y[:n], nan=0.0).reshape(bins, m)
    keep = np.unique(np.r_[rows + blocks.argmin(axis=1), rows + blocks.argmax(axis=1), np.arange(n, len(y))])
    return t[keep], y[keep]


def _turns_in(result) -> np.ndarray:
    tt = metrics.turns(result)
    if not result.t.size:  # no sample logged (the controller failed at its first step)
        return tt[:0]
    return tt[(tt >= result.t[0]) & (tt <= result.t[-1])]


def _longest(results: dict):
    """The run whose time axis the shading and turns follow: the first, unless another logged more
    (a run that stopped early, even before its first sample, must not blank the others' marks)."""
    return max(results.values(), key=lambda r: len(r.t))


def _draw_panel(ax, panel: Panel, results: dict, colours: dict[str, str], compare: bool) -> bool:
    """Every curve of ``panel`` for every run, the shading and marks, and a legend of the curves.
    Returns whether the panel shows the paper's bound (its line within the axis limits)."""
    first = _longest(results)
    for a, b in _spans(first.t, metrics.windows(first)["lifted"]):
        ax.axvspan(a, b, zorder=0, **SHADE)
    for turn in _turns_in(first):
        ax.axvline(turn, zorder=1, **TURN)
    drawn = []
    widths = np.linspace(2.6, 1.0, len(results)) if compare and len(results) > 1 else [1.4]
    for k, (name, r) in enumerate(results.items()):  # wide first, narrower on top: overlaps stay visible
        for i, c in enumerate(panel.curves):
            y = np.asarray(c.value(r), dtype=float)
            y = np.maximum(np.abs(y), FLOOR) if panel.error else y
            ax.plot(*_envelope(r.t, y), color=colours[name] if compare else CURVE_COLOURS[i % len(CURVE_COLOURS)],
                    ls=LINE_STYLES[i % len(LINE_STYLES)], lw=widths[k], zorder=2 + k)
            drawn.append(y)
    if panel.limit:
        for s in (1, -1):
            ax.axhline(s * first.scenario.teleop.tau_max, zorder=1, **LIMIT)
    bound_shown = False
    if panel.error:
        ax.set_yscale("log")
        lo, hi = _log_limits(drawn, panel.bound)
        ax.set_ylim(lo, hi)
        bound_shown = bool(panel.bound) and lo <= panel.bound <= hi
        if bound_shown:
            ax.axhline(panel.bound, zorder=1, **BOUND)
    if panel.symlog:  # linear up to the decade above the typical size: the spikes go logarithmic
        v = np.abs(np.concatenate(drawn))
        typical = np.quantile(v[np.isfinite(v)], 0.9) if np.isfinite(v).any() else 1.0
        ax.set_yscale("symlog", linthresh=10.0 ** np.ceil(np.log10(max(typical, FLOOR))))
    if panel.twin_f_h:
        beta = first.scenario.teleop.beta
        ax.secondary_yaxis("right", functions=(lambda x: -beta * x, lambda y: -y / beta)).set_ylabel(r"$f_h$ [N]")
    ax.set_ylabel(panel.ylabel)
    if first.t.size and first.t[-1] > first.t[0]:
        ax.set_xlim(first.t[0], first.t[-1])
    ax.grid(True, color="0.93", lw=0.6)
    if len(panel.curves) > 1:
        ax.legend(handles=[Line2D([], [], color="0.3" if compare else CURVE_COLOURS[i % len(CURVE_COLOURS)],
                                  ls=LINE_STYLES[i % len(LINE_STYLES)], lw=1.5, label=c.label)
                           for i, c in enumerate(panel.curves)], loc="best", framealpha=0.85, handlelength=2.6)
    return bound_shown


def _figure_legend(fig, panels, results: dict, colours: dict[str, str], compare: bool, bound_shown: bool) -> None:
    """Below the panels: the controllers (compare), the shading and the reference lines drawn."""
    first = _longest(results)
    h = [Line2D([], [], color=colours[n], lw=2.2, label=n) for n in results] if compare else []
    if metrics.windows(first)["lifted"].any():
        h.append(Patch(label="lifted window", **SHADE))
    shown = _turns_in(first)
    if len(shown):
        h.append(Line2D([], [], label=f"turn of $s_h^r$ (t = {', '.join(f'{x:g}' for x in shown[:3])}"
                                      f"{', ...' if len(shown) > 3 else ''} s)", **TURN))
    if bound_shown:
        h.append(Line2D([], [], label="paper's bound", **BOUND))
    if any(p.limit for p in panels):
        h.append(Line2D([], [], label=rf"$\pm\tau_{{max}}$ = $\pm${first.scenario.teleop.tau_max:g} N m", **LIMIT))
    if h:
        fig.legend(handles=h, loc="outside lower center", ncols=len(h), frameon=False, handlelength=2.4,
                   columnspacing=1.4)


def make_figure(fname: str, results: dict, compare: bool) -> Figure:
    """Figure ``fname`` (one of FIGURES) of ``results`` ({controller name: Result}), on an Agg canvas."""
    title, panels = SPECS[fname]
    colours = controller_colours(results)
    first = next(iter(results.values()))
    scenarios = ", ".join(dict.fromkeys(r.scenario.name for r in results.values()))
    who = " vs ".join(results) if compare else first.controller
    fig = Figure(figsize=SIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ncols = 2 if len(panels) > 2 else 1
    grid = fig.subplots(-(-len(panels) // ncols), ncols, sharex=True, squeeze=False)
    shown = [_draw_panel(ax, panel, results, colours, compare) for ax, panel in zip(grid.ravel(order="F"), panels)]
    for ax in grid[-1]:
        ax.set_xlabel("t [s]")
    _figure_legend(fig, panels, results, colours, compare, any(shown))
    fig.suptitle(f"{title}  -  scenario '{scenarios}', {who}")
    return fig


NETWORK_FIGURE = "fig10_network.png"


def network_figure(results: dict) -> Figure | None:
    """Two-site runs: the channel's energy as its passivity observers see it (E_net >= 0: passive), the
    passivity controllers' damping, and the age of the data each site holds. None if no run has a network."""
    nets = {name: r for name, r in results.items() if r.network}
    if not nets:
        return None
    colours = controller_colours(results)
    fig = Figure(figsize=SIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax_e, ax_d, ax_a = fig.subplots(3, 1, sharex=True)
    # the two sides' dampings differ in unit and by decades (a master's a ~ 1e3 N s/m, an admittance slave's
    # c ~ 1e-4 m/(N s)): each on its own axis, symlog so that the bursts and the idle zeros both show
    ax_s = ax_d.twinx()
    for name, r in nets.items():
        c = colours[name] if len(nets) > 1 else None
        if "E_net" in r.signals:
            ax_e.plot(r.t, r["E_net"], color=c or "k", lw=1.2, label=f"{name} E_net")
            if len(nets) == 1:
                for key, style in (("E_in_m", "-"), ("E_out_m", "--"), ("E_in_s", "-"), ("E_out_s", "--")):
                    ax_e.plot(r.t, r[key], ls=style, lw=0.8, label=key)
        for ax, key, style in ((ax_d, "damping_m", "-"), (ax_s, "damping_s", "--")):
            if key in r.signals:
                ax.plot(r.t, r[key], color=c or ("tab:blue" if ax is ax_d else "tab:red"), ls=style, lw=0.9,
                        label=f"{name} {key}" if c else key)
        for key, style in (("rx_age_m", "-"), ("rx_age_s", "--")):
            ax_a.plot(r.t, r[key], color=c, ls=style, lw=0.9, label=f"{name} {key}" if c else key)
    ax_e.axhline(0.0, color="0.5", lw=0.6)
    ax_e.set_ylabel("energy [J]")
    ax_e.set_title("Channel energy seen by the passivity observers (E_net >= 0: the channel stayed passive)")
    for ax, unit in ((ax_d, "master a [N s/m]"), (ax_s, "slave a [N s/m] (4ch) or c [m/(N s)]")):
        ax.set_ylabel(unit, fontsize="small")
        peak = max((float(np.nanmax(np.abs(ln.get_ydata()))) for ln in ax.lines if len(ln.get_ydata())), default=0.0)
        if np.isfinite(peak) and peak > 0:
            ax.set_yscale("symlog", linthresh=peak * 1e-3)
            ax.set_ylim(0.0, peak * 2.0)  # a damping is never negative
    ax_d.set_title("Passivity controllers' damping (0: idle; solid master, left axis; dashed slave, right axis)")
    ax_a.set_ylabel("age [s]")
    ax_a.set_title("Age of the remote data each site holds")
    ax_a.set_xlabel("t [s]")
    handles, labels = (a + b for a, b in zip(ax_d.get_legend_handles_labels(), ax_s.get_legend_handles_labels()))
    if labels:
        ax_d.legend(handles, labels, fontsize="x-small", ncol=3, loc="best")
    for ax in (ax_e, ax_a):
        if ax.get_legend_handles_labels()[1]:  # the zero line has no label: no empty legend (and no warning)
            ax.legend(fontsize="x-small", ncol=3, loc="best")
    first = next(iter(nets.values()))
    ch = first.scenario.channel
    fig.suptitle(f"Network  -  delay {ch.delay:g} s / {ch.back:g} s, jitter {ch.jitter:g} s, loss {ch.loss:g},"
                 f" passivity.tdpa = {'true' if first.scenario.passivity.tdpa else 'false'}  -  {' vs '.join(nets)}")
    return fig


FULL = 1 << 18  # samples (26 s of the default log) up to which a run is drawn from all of them


def drawable(result):
    """``result``, or for a run of more than FULL samples the samples the figures show of it (``Result.take``,
    read block by block: flat memory): in each of 2 ENVELOPE_BINS time bins, those at the minimum and maximum
    of every curve and at the minimum of its magnitude (the log panels' dips)."""
    n = result.samples
    if n <= FULL:
        return result
    m = max(1, n // (2 * ENVELOPE_BINS))
    curves = [c.value for _, panels in SPECS.values() for p in panels for c in p.curves]
    curves += [(lambda r, k=k: r[k]) for k in result.network]
    keep = [np.array([0, n - 1])]
    at = 0
    for block in result.blocks(tuple(result.signals), metrics.BLOCK):
        view = result.replace(signals=block)
        size = len(block["t"])
        bins = -(-size // m)
        pad = bins * m - size
        for value in curves:
            y = np.nan_to_num(np.asarray(value(view), dtype=float), nan=0.0)
            y = np.r_[y, np.full(pad, y[-1])].reshape(bins, m)  # the last bin padded with its last sample
            rows = np.arange(bins) * m + at
            keep += [rows + y.argmin(axis=1), rows + y.argmax(axis=1), rows + np.abs(y).argmin(axis=1)]
        at += size
    idx = np.unique(np.concatenate(keep))
    return result.take(idx[idx < n])


def _write(results: dict, folder: Path, compare: bool) -> list[Path]:
    results = {name: drawable(r) for name, r in results.items()}
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    with matplotlib.rc_context(STYLE):
        figures = [(fname, lambda f=fname: make_figure(f, results, compare)) for fname in SPECS]
        figures.append((NETWORK_FIGURE, lambda: network_figure(results)))
        for fname, make in figures:
            fig = make()
            if fig is None:
                continue
            path = folder / fname
            fig.savefig(path, dpi=DPI)
            fig.clear()
            paths.append(path)
    return paths


def write_run_figures(result, folder: Path) -> list[Path]:
    """The six figures (FIGURES) of one run into ``folder`` (created); returns their paths."""
    return _write({result.controller: result}, folder, compare=False)


def write_compare_figures(results: dict, folder: Path) -> list[Path]:
    """The six figures with every run of ``results`` ({controller name: Result}) overlaid."""
    if not results:
        raise ValueError("write_compare_figures needs at least one result")
    return _write(dict(results), folder, compare=True)
