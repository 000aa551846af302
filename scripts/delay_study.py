"""The delay study: every architecture, with and without TDPA, over one-way delays, jitter, loss and rate.

    python scripts/delay_study.py [--workers 2] [--duration 10] [--out docs]   # 233 runs, compiled engine
    python scripts/delay_study.py --replot docs/delay_study.json              # redraw from the JSON

Runs the `lift` scenario (10 s) for each controller (the two directions' delays equal, one way = half the
round trip; the constants below are round trips, every label and table one way):
* the sweep: the paper's methods at round trips PAPER_RTS_MS (0.2 ms: one control step each way), the
  classic architectures at CLASSIC_RTS_MS, with and without TDPA;
* the paper's methods at COMPUTE_RTS_MS with sim.compute_delay = 1;
* the lossy case (20 ms round trip + 10 ms jitter + 10 % loss) over SEEDS, LOSSY_PAPER and the classic
  architectures with and without TDPA;
* the reduced packet rates RATES_HZ at RATE_RTS_MS, the classic architectures with and without TDPA.
Writes OUT/delay_study.json (every run) and OUT/delay_study.png, and the tables into OUT/delay_study.md
between the markers TABLES_BEGIN / TABLES_END (the note around them is kept; a file without them gets the
tables alone).

Per run: status, every hop (lifts, max s_e), RMS and max e_P and RMS e_F in the lifted window (the steady
one if the body never lifted), peak |f_h|, the final drift |s_m - alpha s_s|, the fraction of steps with an
applied torque at the limit, the oscillation of tau_s after 1 s (FFT peak above OSC_F_MIN and the swing
(max - min) / 2), the delayed errors e_P_D, e_F_D and the floor |ds_m/dt| T_fwd, min E_2port, min E_net,
E_step_max_J (one control period's largest port energy), the largest deficit carried past a clipped motor and
TDPA's bound: "held" (min(E_net + carried) >= -1e-9 J), "warned" (below, with the passivity warning) or
"BROKEN" (below and silent: the study exits 1). Stochastic cases report mean [min, max] over the seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

PAPER = ("endob", "ndob", "baseline", "endob-applied", "ndob-applied")  # the splits and the causal splits
CLASSIC = ("pp", "pf", "4ch", "wave")
PAPER_RTS_MS = (0, 0.2, 2, 10, 20, 50, 100, 200, 500, 1000)
CLASSIC_RTS_MS = (0, 2, 10, 20, 50, 100, 200, 500, 1000)
LOSSY = {"channel.delay": 0.01, "channel.jitter": 0.01, "channel.loss": 0.1}
LOSSY_LABEL = "10 ms + jitter 10 ms + 10 % loss"  # one way
SEEDS = (0, 1, 2, 3, 4)
LOSSY_PAPER = PAPER
COMPUTE_RTS_MS = (0, 0.2, 2, 10, 20, 100)  # the paper's methods with sim.compute_delay = 1 (one sample
# between sensing and actuation, as in a real digital controller)
RATES_HZ = (100.0, 10.0)
RATE_RTS_MS = (0,)
OSC_F_MIN = 1.0  # Hz: below it, tau_s follows the lift itself (the load, the operator's path)
TABLES_BEGIN, TABLES_END = "<!-- delay_study tables: begin -->", "<!-- delay_study tables: end -->"
PASSIVITY_WARNING = "passivity was not guaranteed"


def case_label(group: str, rt_ms: float, rate_hz: float | None = None) -> str:
    """A case's label from its group and round trip [ms]: the one-way delay (half of it)."""
    ow = f"{rt_ms / 2:g} ms"
    if group == "lossy":
        return LOSSY_LABEL
    if group == "compute":
        return f"{ow}, compute_delay 1"
    if group == "rate":
        return f"{ow} at {rate_hz:g} Hz"
    return ow + (" (1 step)" if rt_ms == 0.2 else "")


def cases(duration: float) -> list[dict]:
    """Every run: group, label, controller, seed, overrides."""
    base = {"sim.duration": duration}
    out = []

    def add(group, label, controller, overrides, seed=0, rt=None, rate=None):
        out.append({"group": group, "case": label, "controller": controller, "seed": seed, "rt_ms": rt,
                    "rate_hz": rate, "overrides": base | overrides})

    for rt in sorted(set(PAPER_RTS_MS) | set(CLASSIC_RTS_MS)):
        delay = {"channel.delay": rt / 2000.0}
        label = case_label("sweep", rt)
        if rt in PAPER_RTS_MS:
            for c in PAPER:
                add("sweep", label, c, delay, rt=rt)
        if rt in CLASSIC_RTS_MS:
            for c in CLASSIC:
                for tdpa in (False, True):
                    add("sweep", label, c, delay | {"passivity.tdpa": tdpa}, rt=rt)
    for rt in COMPUTE_RTS_MS:
        for c in PAPER:
            add("compute", case_label("compute", rt), c, {"channel.delay": rt / 2000.0, "sim.compute_delay": 1},
                rt=rt)
    for seed in SEEDS:
        for c in LOSSY_PAPER + CLASSIC:
            for tdpa in ((False,) if c in PAPER else (False, True)):
                add("lossy", LOSSY_LABEL, c, LOSSY | {"passivity.tdpa": tdpa}, seed=seed, rt=20)
    for rate in RATES_HZ:
        for rt in RATE_RTS_MS:
            for c in CLASSIC:
                for tdpa in (False, True):
                    add("rate", case_label("rate", rt, rate), c, {"channel.delay": rt / 2000.0,
                                                                "channel.rate_hz": rate, "passivity.tdpa": tdpa},
                        rt=rt, rate=rate)
    return out


def oscillation(t, x, t_from: float = 1.0, f_min: float = OSC_F_MIN) -> dict:
    """The dominant oscillation of x after t_from: the FFT peak at or above f_min (frequency [Hz] and the
    amplitude of that sine), and the swing (max - min) / 2. None for fewer than 16 samples."""
    import numpy as np

    keep = t >= t_from
    y = np.asarray(x, dtype=float)[keep]
    if y.size < 16:
        return {"f_Hz": None, "amp": None, "swing": None}
    dt = float(t[1] - t[0])
    spec = np.abs(np.fft.rfft(y - y.mean())) / y.size
    spec[1:] *= 2.0  # one-sided amplitude ...
    if y.size % 2 == 0:
        spec[-1] /= 2.0  # ... except the Nyquist bin, which has no mirror
    f = np.fft.rfftfreq(y.size, dt)
    band = f >= f_min
    k = int(np.argmax(np.where(band, spec, -1.0)))
    return {"f_Hz": float(f[k]), "amp": float(spec[k]), "swing": float((y.max() - y.min()) / 2.0)}


BOUND_J = 1e-9  # J: the standard observer's rounding


def bound(tdpa: bool, e_own, warned: bool) -> str | None:
    """TDPA's promise for one run: held (min(E_net + carried) >= -BOUND_J: no deficit but what the motors'
    clip left, which is warned apart), warned, or BROKEN (below and silent)."""
    if not tdpa or e_own is None:
        return None
    if e_own >= -BOUND_J:
        return "held"
    return "warned" if warned else "BROKEN"


def run_case(case: dict) -> dict:
    import numpy as np

    from teleop_mj import health
    from teleop_mj.engine import simulate
    from teleop_mj.scenario import preset

    sc = preset("lift").replace(case["overrides"])
    t0 = time.perf_counter()
    r = simulate(sc, case["controller"], seed=case["seed"])
    wall = time.perf_counter() - t0
    m = r.metrics()
    win = "lifted" if m.get("e_P_rms_lifted") is not None else "steady"
    drift = r["s_m"][-1] - sc.teleop.alpha * r["s_s"][-1]
    warnings = r.health
    warned = bool(health.passivity_warnings(r, m))
    osc = oscillation(r.t, r["tau_s"])
    tdpa = bool(sc.passivity.tdpa)
    e_min, e_step = m.get("E_net_min_J"), m.get("E_step_max_J")
    carried = [m.get(f"tdpa_carried_max_{x}_J") for x in ("m", "s")]
    carried = None if None in carried else max(carried)
    # the observers' balance with the deficit the motors' clip left in it put back: TDPA's own promise
    e_own = (float(np.min(r["E_net"] + r["carried_m"] + r["carried_s"])) if tdpa and "carried_m" in r.signals
             and r.t.size else None)
    row = dict(case) | {
        "tdpa": tdpa, "engine": r.engine["name"], "status": r.status,
        "diverged_at_s": float(r.t[-1]) if r.status == "diverged" else None, "message": r.message,
        "window": win, "e_P_rms": m.get(f"e_P_rms_{win}"), "e_P_max": m.get(f"e_P_max_{win}"),
        "e_P_tip_rms": m.get(f"e_P_tip_rms_{win}"), "e_F_rms": m.get(f"e_F_rms_{win}"),
        "f_h_peak_N": float(np.abs(r["f_h"]).max()), "drift_m": float(abs(drift)),
        "lifts": m["lifts"], "lift_offs_s": m["lift_offs_s"], "s_e_max_m": m["s_e_max_m"],
        "saturated_fraction": m["saturated_fraction"],
        "tau_s_f_Hz": osc["f_Hz"], "tau_s_amp_Nm": osc["amp"], "tau_s_swing_Nm": osc["swing"],
        "E_net_min_J": e_min, "E_step_max_J": e_step, "E_net_own_min_J": e_own, "carried_max_J": carried,
        "E_2port_min_J": m.get("E_2port_min_J"), "e_P_D_rms": m.get(f"e_P_D_rms_{win}"),
        "e_F_D_rms": m.get(f"e_F_D_rms_{win}"), "e_P_floor_rms": m.get(f"e_P_floor_rms_{win}"),
        "capped_m": m.get("tdpa_capped_fraction_m"), "capped_s": m.get("tdpa_capped_fraction_s"),
        "passivity_warning": warned, "bound": bound(tdpa, e_own, warned),
        "warnings": warnings, "wall_s": wall}
    if case["controller"] in PAPER and case["group"] == "sweep":  # tau_s over 0.5 s at 1 kHz, for the figure
        span = (r.t >= 3.0) & (r.t < 3.5)
        every = max(1, round(1e-3 / r.sample_dt))
        row["tau_s_trace"] = [r.t[span][::every].tolist(), r["tau_s"][span][::every].tolist()]
    return row


# ---- tables


def _fmt(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


def _spread(vals, digits=3) -> str:
    """mean [min, max] of the runs' values (one value: itself)."""
    vals = [v for v in vals if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return "-"
    if len(vals) == 1:
        return _fmt(float(vals[0]), digits)
    mean = sum(vals) / len(vals)
    return f"{_fmt(float(mean), digits)} [{_fmt(float(min(vals)), digits)}, {_fmt(float(max(vals)), digits)}]"


def _status(runs) -> str:
    if len(runs) == 1:
        r = runs[0]
        return r["status"] if r["status"] != "diverged" else f"diverged at {r['diverged_at_s']:.2f} s"
    bad = [r for r in runs if r["status"] != "ok"]
    return f"{len(runs) - len(bad)}/{len(runs)} ok"


def _bound(runs) -> str:
    marks = [r["bound"] for r in runs if r["bound"]]
    if not marks:
        return "-"
    if len(marks) == 1:
        return marks[0]
    return ", ".join(f"{marks.count(k)} {k}" for k in ("held", "warned", "BROKEN") if marks.count(k))


def groups(rows: list[dict]) -> list[list[dict]]:
    """The runs of one (case, controller, TDPA) together, in the order they first appear."""
    out: dict = {}
    for r in rows:
        out.setdefault((r["case"], r["controller"], r["tdpa"]), []).append(r)
    return list(out.values())


COLUMNS = (  # header, cell of a group of runs
    ("case", lambda g: g[0]["case"]),
    ("controller", lambda g: g[0]["controller"]),
    ("TDPA", lambda g: "on" if g[0]["tdpa"] else "off"),
    ("runs", lambda g: str(len(g))),
    ("status", _status),
    ("lifts", lambda g: _spread([r["lifts"] for r in g], 2)),
    ("max s_e [m]", lambda g: _spread([r["s_e_max_m"] for r in g])),
    ("window", lambda g: "/".join(sorted({r["window"] for r in g}))),
    ("RMS e_P [m]", lambda g: _spread([r["e_P_rms"] for r in g])),
    ("max e_P [m]", lambda g: _spread([r["e_P_max"] for r in g])),
    ("RMS e_F [N]", lambda g: _spread([r["e_F_rms"] for r in g])),
    ("peak abs f_h [N]", lambda g: _spread([r["f_h_peak_N"] for r in g])),
    ("final drift [m]", lambda g: _spread([r["drift_m"] for r in g])),
    ("saturated", lambda g: _spread([r["saturated_fraction"] for r in g], 2)),
    ("min E_net [J]", lambda g: _spread([r["E_net_min_J"] for r in g])),
    ("E_step_max [J]", lambda g: _spread([r["E_step_max_J"] for r in g], 2)),
    ("carried max [J]", lambda g: _spread([r.get("carried_max_J") for r in g], 2)),
    ("min E_2port [J]", lambda g: _spread([r.get("E_2port_min_J") for r in g], 3)),
    ("capped m / s", lambda g: "-" if g[0]["capped_m"] is None else
     f"{_spread([r['capped_m'] for r in g], 2)} / {_spread([r['capped_s'] for r in g], 2)}"),
    ("bound", _bound),
)
PAPER_COLUMNS = (  # the paper's methods: no E_net; the delayed errors, E_2port and tau_s's oscillation instead
    *COLUMNS[:10],
    ("RMS e_P_D [m]", lambda g: _spread([r.get("e_P_D_rms") for r in g])),
    ("RMS e_P floor [m]", lambda g: _spread([r.get("e_P_floor_rms") for r in g])),
    COLUMNS[10],
    ("RMS e_F_D [N]", lambda g: _spread([r.get("e_F_D_rms") for r in g])),
    *COLUMNS[11:14],
    ("min E_2port [J]", lambda g: _spread([r.get("E_2port_min_J") for r in g], 3)),
    ("tau_s peak f [Hz]", lambda g: _spread([r["tau_s_f_Hz"] for r in g], 3)),
    ("tau_s peak amp [N m]", lambda g: _spread([r["tau_s_amp_Nm"] for r in g], 3)),
    ("tau_s swing [N m]", lambda g: _spread([r["tau_s_swing_Nm"] for r in g], 3)),
)


def table(rows: list[dict], columns=COLUMNS) -> str:
    lines = ["| " + " | ".join(h for h, _ in columns) + " |", "|" + "---|" * len(columns)]
    for g in groups(rows):
        lines.append("| " + " | ".join(cell(g) for _, cell in columns) + " |")
    return "\n".join(lines)


def bound_summary(rows: list[dict]) -> dict:
    """TDPA's promise over every TDPA-on run: how many held, were warned, broke silently."""
    on = [r for r in rows if r["tdpa"]]
    out = {k: [r for r in on if r["bound"] == k] for k in ("held", "warned", "BROKEN")}
    out["no E_net"] = [r for r in on if r["bound"] is None]
    out["held, cap bound (warned)"] = [r for r in out["held"] if r["passivity_warning"]]
    return out


def _name(r) -> str:
    return f"{r['case']} {r['controller']}" + (f" seed {r['seed']}" if r["group"] == "lossy" else "")


def tables(rows: list[dict], cmd: str, wall: float, workers) -> str:
    sweep = [r for r in rows if r["group"] == "sweep"]
    b = bound_summary(rows)
    n_on = sum(len(v) for k, v in b.items() if k in ("held", "warned", "BROKEN", "no E_net"))
    lines = [f"Made by `{cmd}` ({len(rows)} runs, {wall / 60:.1f} min on {workers} workers). Cells of the lossy"
             f" case: mean [min, max] over seeds {', '.join(map(str, SEEDS))}. \"window\": the lifted window where"
             " the body lifted, else the steady one. \"saturated\": fraction of control steps with an applied"
             " torque at teleop.tau_max. e_P is the controller's error (its kinematics), e_P_D = s_m(t - T_fwd) -"
             " alpha s_s(t) its delayed form, \"e_P floor\" = |ds_m/dt| T_fwd (teleop_mj.metrics); e_P_tip (the tips'"
             " physical error) is in delay_study.json. \"carried max\": the largest deficit TDPA's controllers asked of"
             " a clipped motor (teleop_mj.laws.passivity.book). \"bound\": TDPA's promise min(E_net + carried) >="
             " -1e-9 J held, was broken with the passivity warning (warned), or broken silently (BROKEN).", "",
             "#### The paper's methods over one-way delay", "",
             table([r for r in sweep if r["controller"] in PAPER], PAPER_COLUMNS), "",
             "#### The paper's methods with one control step of computation delay (sim.compute_delay = 1)", "",
             table([r for r in rows if r["group"] == "compute"], PAPER_COLUMNS), "",
             "#### The classic architectures over one-way delay", "",
             table([r for r in sweep if r["controller"] in CLASSIC]), "",
             f"#### {LOSSY_LABEL}, {len(SEEDS)} seeds", "",
             "The paper's methods:", "",
             table([r for r in rows if r["group"] == "lossy" and r["controller"] in PAPER], PAPER_COLUMNS), "",
             "The classic architectures:", "",
             table([r for r in rows if r["group"] == "lossy" and r["controller"] in CLASSIC]), "",
             "#### Reduced packet rates", "",
             table([r for r in rows if r["group"] == "rate"]), "",
             "#### TDPA's bound over every TDPA-on run", "",
             f"{n_on} TDPA-on runs: {len(b['held'])} kept min(E_net + carried) >= -1e-9 J"
             f" ({len(b['held, cap bound (warned)'])} of them still warned, a cap having bound),"
             f" {len(b['warned'])} fell below it and carry the passivity warning, {len(b['BROKEN'])} fell below"
             f" it silently, {len(b['no E_net'])} logged no E_net."]
    if b["warned"]:
        lines.append("Below the bound, warned: " + "; ".join(
            f"{_name(r)} ({_fmt(r['E_net_min_J'])} J vs {_fmt(r['E_step_max_J'], 2)} J)" for r in b["warned"]) + ".")
    if b["BROKEN"]:
        lines.append("BROKEN (below the bound, no warning): " + "; ".join(_name(r) for r in b["BROKEN"]) + ".")
    return "\n".join(lines)


# ---- figure


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(19, 9.5), constrained_layout=True)
    ax_p, ax_f, ax_d, ax_b, ax_tau, ax_l = axes.ravel()
    sweep = [r for r in rows if r["group"] == "sweep"]
    colours = dict(zip(PAPER + CLASSIC, plt.get_cmap("tab10").colors))
    for c in PAPER + CLASSIC:
        for tdpa in (False, True):
            pts = [r for r in sweep if r["controller"] == c and r["tdpa"] == tdpa]
            if not pts:
                continue
            rt = [max(r["rt_ms"] / 2, 0.05) for r in pts]  # one way; 0 ms drawn at 0.05 ms on the log axis
            style = dict(marker="o" if not tdpa else "s", ls="-" if not tdpa else "--", color=colours[c],
                         mfc="none" if tdpa else colours[c], label=c + (" + TDPA" if tdpa else ""))
            ok = [r["status"] == "ok" and r["lifts"] > 0 for r in pts]
            ax_p.plot(rt, [r["e_P_rms"] if k and r["e_P_rms"] else math.nan for r, k in zip(pts, ok)], **style)
            ax_f.plot(rt, [r["e_F_rms"] if k and r["e_F_rms"] else math.nan for r, k in zip(pts, ok)], **style)
            ax_d.plot(rt, [r["drift_m"] if r["status"] == "ok" else math.nan for r in pts], **style)
            for r, x, k in zip(pts, rt, ok):
                if not k:
                    ax_p.plot([x], [1e-1], marker="x", color=colours[c], ms=10, mew=2)
    for ax, title in ((ax_p, "RMS e_P [m], lifted window"), (ax_f, "RMS e_F [N], lifted window"),
                      (ax_d, "final drift |s_m - alpha s_s| [m] (ok runs)")):
        ax.set_xscale("log")
        if any(math.isfinite(y) and y > 0 for ln in ax.lines for y in ln.get_ydata()):
            ax.set_yscale("log")
        ax.set_xlabel("one-way delay [ms] (0 drawn at 0.05)")
        ax.set_title(title + (" (x: diverged or never lifted)" if ax is ax_p else ""))
        ax.grid(True, which="both", alpha=0.3)
    ax_p.legend(fontsize=7, ncol=2)
    # TDPA's bound: min E_net in units of one period's port energy, every TDPA-on run
    on = [r for r in rows if r["bound"]]
    for i, r in enumerate(on):
        ratio = r["E_net_min_J"] / r["E_step_max_J"] if r["E_step_max_J"] else 0.0
        mark = {"held": "o", "warned": "^", "BROKEN": "X"}[r["bound"]]
        ax_b.plot([i], [ratio], marker=mark, ls="none", color=colours[r["controller"]],
                  mfc=colours[r["controller"]] if r["bound"] == "held" else "none", ms=6)
    ax_b.axhline(-1.0, color="k", lw=1, ls=":")
    ax_b.set_yscale("symlog", linthresh=1e-3)
    ax_b.set_xlabel("TDPA-on run (sweep, lossy seeds, rates, in the study's order)")
    ax_b.set_title("min E_net / E_step_max (o: min(E_net + carried) >= -1e-9 J held, ^: broken, warned;\n"
                   "below 0: a deficit carried past a clipped motor; line: -1, where that is warned)", fontsize=9)
    ax_b.grid(True, alpha=0.3)
    # the paper's split: tau_s at three delays
    for rt, colour in ((0, "k"), (0.2, "tab:blue"), (2, "tab:red"), (100, "tab:green")):
        r = next((r for r in sweep if r["controller"] == "endob" and r["rt_ms"] == rt and "tau_s_trace" in r), None)
        if r:
            ax_tau.plot(r["tau_s_trace"][0], r["tau_s_trace"][1], color=colour, lw=0.8, label=f"{rt / 2:g} ms one way")
    ax_tau.set_title("endob split: tau_s [N m], 3.0-3.5 s (1 kHz samples)")
    ax_tau.set_xlabel("t [s]")
    ax_tau.legend(fontsize=8)
    ax_tau.grid(True, alpha=0.3)
    # the lossy case: spread over the seeds
    lossy = groups([r for r in rows if r["group"] == "lossy"])
    for i, g in enumerate(lossy):
        v = [r["e_P_rms"] for r in g if r["e_P_rms"] is not None]
        if not v:
            continue
        mean = sum(v) / len(v)
        ax_l.errorbar([i], [mean], yerr=[[mean - min(v)], [max(v) - mean]], marker="s" if g[0]["tdpa"] else "o",
                      color=colours[g[0]["controller"]], mfc="none" if g[0]["tdpa"] else colours[g[0]["controller"]],
                      capsize=4)
    ax_l.set_xticks(range(len(lossy)), [g[0]["controller"] + (" +T" if g[0]["tdpa"] else "") for g in lossy],
                    rotation=45, fontsize=8)
    if ax_l.lines:
        ax_l.set_yscale("log")
    ax_l.set_title(f"{LOSSY_LABEL}: RMS e_P [m], mean and min-max over {len(SEEDS)} seeds")
    ax_l.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write(out: Path, rows: list[dict], cmd: str, wall: float, workers) -> None:
    """The tables into OUT/delay_study.md (between the markers, keeping the note around them) and the figure."""
    md = out / "delay_study.md"
    body = f"{TABLES_BEGIN}\n{tables(rows, cmd, wall, workers)}\n{TABLES_END}"
    text = md.read_text() if md.exists() else ""
    if TABLES_BEGIN in text and TABLES_END in text:
        head, rest = text.split(TABLES_BEGIN, 1)
        text = head + body + rest.split(TABLES_END, 1)[1]
    else:
        text = body + "\n"
    md.write_text(text)
    figure(rows, out / "delay_study.png")


def run_all(todo: list[dict], workers: int, progress=None) -> list[dict]:
    """Every case on a pool of ``workers`` fresh processes (they die with this one), rows in order."""
    from teleop_mj.runner import die_with

    rows = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=die_with, initargs=(os.getpid(),)) as pool:
        for i, row in enumerate(pool.map(run_case, todo), 1):
            rows.append(row)
            if progress is not None:
                progress(i, row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=Path("docs"))
    ap.add_argument("--only", default="", help="comma-separated controllers (default: all)")
    ap.add_argument("--replot", type=Path, metavar="JSON", help="redraw the tables and figure from a delay_study.json")
    args = ap.parse_args(argv)
    if args.workers < 1:
        print(f"delay_study: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    if args.replot:
        try:
            data = json.loads(args.replot.read_text())
            rows, cmd, wall, workers = data["rows"], data["command"], data["wall_s"], data.get("workers", "?")
        except (OSError, ValueError, KeyError) as e:
            print(f"delay_study: cannot replot {args.replot}: {e}; give a delay_study.json this script wrote",
                  file=sys.stderr)
            return 2
        for r in rows:  # a JSON written with round-trip labels: the one-way ones
            r["case"] = case_label(r["group"], r["rt_ms"], r.get("rate_hz"))
        args.out.mkdir(parents=True, exist_ok=True)
        write(args.out, rows, cmd, wall, workers)
        return 1 if bound_summary(rows)["BROKEN"] else 0
    todo = cases(args.duration)
    if args.only:
        keep = set(args.only.split(","))
        unknown = keep - set(PAPER + CLASSIC)
        if unknown:
            print(f"delay_study: unknown controller(s) in --only: {', '.join(sorted(unknown))};"
                  f" pick from {', '.join(PAPER + CLASSIC)}", file=sys.stderr)
            return 2
        todo = [c for c in todo if c["controller"] in keep]
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    def progress(i: int, row: dict) -> None:
        print(f"[{i}/{len(todo)}] {row['case']} {row['controller']} tdpa={row['tdpa']} seed={row['seed']}:"
              f" {row['status']} ({row['wall_s']:.1f} s, {(time.perf_counter() - t0) / 60:.1f} min)",
              file=sys.stderr, flush=True)

    rows = run_all(todo, args.workers, progress)
    wall = time.perf_counter() - t0
    cmd = "python scripts/delay_study.py" + (" " + " ".join(argv) if argv else "")
    (args.out / "delay_study.json").write_text(json.dumps({"command": cmd, "wall_s": wall, "workers": args.workers,
                                                           "rows": rows}, indent=1) + "\n")
    write(args.out, rows, cmd, wall, args.workers)
    broken = bound_summary(rows)["BROKEN"]
    if broken:
        print(f"delay_study: TDPA's bound broke silently in {len(broken)} run(s): "
              + "; ".join(_name(r) for r in broken), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
