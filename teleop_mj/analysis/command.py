"""`teleop-mj transparency`: Z_t / Z_e over frequency and the Z-width of each controller.

    teleop-mj transparency [--controllers a,b,...] [--scenario NAME|FILE] [--set KEY=VALUE]...
                           [--delay S] [--damping D1,D2,...] [--no-zwidth] [--jobs N]
                           [--seed N] [--out DIR] [--force] [--quiet]

writes DIR/transparency.json and DIR/figures/{transparency,impedances,zwidth}.png. Wired into
teleop_mj.cli by ``add_parser(subparsers)`` and ``run(args, argv)``; a ValueError raised before
anything is simulated is bad input (exit 2 in the CLI); a transparency run that diverges gives exit 4.
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime
from pathlib import Path

import numpy as np

from teleop_mj.analysis import transparency, zwidth
from teleop_mj.usage import EXIT_DIVERGED, EXIT_OK

FIGURES = ("transparency.png", "impedances.png", "zwidth.png")


def add_parser(subparsers):
    """The `transparency` subcommand's parser."""
    from teleop_mj.control.registry import CONTROLLERS

    p = subparsers.add_parser("transparency", help="transparency |Z_t / Z_e| over frequency and the Z-width"
                              " of each controller")
    p.add_argument("--controllers", default=",".join(CONTROLLERS), metavar="A,B,...",
                   help=f"comma-separated controllers (default {','.join(CONTROLLERS)})")
    p.add_argument("--scenario", default="lift", metavar="NAME|FILE", help="preset or .toml file (default lift)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (repeatable), e.g. --set operator.exc_f_hi=20")
    p.add_argument("--delay", type=float, metavar="S", help="one-way channel delay [s] (sets channel.delay)")
    p.add_argument("--damping", metavar="D1,D2,...",
                   help="contact.D_e values [N s/m] of the Z-width bisections (default: the scenario's)")
    p.add_argument("--no-zwidth", action="store_true", help="skip the Z-width bisections")
    p.add_argument("--jobs", type=int, default=1, help="worker processes, one controller each (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the runs (sensor noise, channel)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default runs/transparency-<time>/)")
    p.add_argument("--force", action="store_true", help="replace a non-empty --out folder of earlier results")
    p.add_argument("--quiet", action="store_true", help="no progress lines, no table")
    return p


def _scenario(args):
    from teleop_mj import scenario as scenario_mod

    sc = scenario_mod.load(args.scenario).replace(scenario_mod.parse_set(args.set), from_text=True)
    if args.delay is not None:
        if not args.delay >= 0 or args.delay == float("inf"):
            raise ValueError(f"--delay {args.delay!r}: must be a finite number of seconds >= 0")
        sc = sc.replace({"channel.delay": args.delay})
    return sc


def _controllers(text: str, scenario) -> list[str]:
    from teleop_mj import engine

    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise ValueError(f"--controllers {text!r}: name at least one (see `teleop-mj controllers`)")
    for c in names:  # built-in or your own: an unknown or broken one is refused here, naming it
        try:
            engine.check(c, scenario)
        except ValueError as exc:
            raise ValueError(f"--controllers {text!r}: {exc}") from None
    if len(set(names)) != len(names):
        raise ValueError(f"--controllers {text!r}: each controller once")
    return names


def _damping(text: str | None, sc) -> list[float]:
    if text is None:
        return [sc.contact.D_e]
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--damping {text!r}: give comma-separated numbers [N s/m], e.g. 0,18,180") from None
    if not values or any(not (v >= 0 and np.isfinite(v)) for v in values):
        raise ValueError(f"--damping {text!r}: each contact.D_e must be a finite number >= 0")
    return values


def measure_controller(job) -> tuple[str, dict]:
    """Everything for one controller (a worker's job): both conditions and the Z-width bisections."""
    sc, name, seed, dampings = job
    t0 = time.perf_counter()
    entry = {"conditions": {c: transparency.measure(sc, name, c, seed=seed) for c in transparency.CONDITIONS}}
    entry["zwidth"] = [zwidth.bisect(sc, name, d, seed=seed) for d in dampings]
    entry["wall_s"] = time.perf_counter() - t0
    return name, entry


def run(args, argv) -> int:
    """Run the command: check every input, measure, write transparency.json and the figures."""
    from teleop_mj import runner
    from teleop_mj.outputs.folders import Staging, check_out, write_json

    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: must be a whole number >= 0")
    sc = _scenario(args)
    names = _controllers(args.controllers, sc)
    dampings = [] if args.no_zwidth else _damping(args.damping, sc)
    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs}: must be >= 1")
    for c in transparency.CONDITIONS:  # the experiment's scenarios are valid before anything runs
        transparency.experiment(sc, c)
    if dampings:
        zwidth.probe_scenario(sc, sc.contact.K_e, dampings[0])
    out = args.out or Path("runs") / f"transparency-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    check_out(out, force=args.force)

    t0 = time.perf_counter()
    jobs = [(sc, n, args.seed, dampings) for n in names]
    results: dict[str, dict] = {}
    if args.jobs > 1 and len(jobs) > 1:
        import multiprocessing

        from teleop_mj.runner import die_with

        with ProcessPoolExecutor(min(args.jobs, len(jobs)), mp_context=multiprocessing.get_context("spawn"),
                                 initializer=die_with, initargs=(os.getpid(),)) as pool:
            for name, entry in pool.map(measure_controller, jobs):
                results[name] = entry
                _progress(args, name, entry)
    else:
        for job in jobs:
            name, entry = measure_controller(job)
            results[name] = entry
            _progress(args, name, entry)
    doc = {"command": runner.command_line(argv), "scenario": sc.to_dict(), "seed": args.seed,
           "ideal_ratio": sc.teleop.beta / sc.teleop.alpha, "coherence_min": transparency.COHERENCE_MIN,
           "channel_delay_s": sc.channel.delay, "zwidth_criterion": zwidth.__doc__.split("Instability criterion")[1]
           .split("The bisection")[0].strip(), "versions": runner.versions(),
           "wall_s": time.perf_counter() - t0, "controllers": results}
    with Staging(out, force=args.force) as tmp:
        (tmp / "figures").mkdir()
        draw(doc, tmp / "figures")
        write_json(tmp / "transparency.json", doc)
    if not args.quiet:
        print(table(doc))
        print(f"results: {out}")
    code = EXIT_OK
    for name, entry in results.items():
        for cond in entry["conditions"].values():
            if cond["status"] != "ok":
                print(f"teleop-mj: {name}: {cond['condition']}: {cond['message']}", file=sys.stderr)
                code = EXIT_DIVERGED
    return code


def _progress(args, name: str, entry: dict) -> None:
    if not args.quiet:
        print(f"{name}: done in {entry['wall_s']:.1f} s", file=sys.stderr)


def table(doc: dict) -> str:
    """Markdown table: worst error of |Z_t / Z_e| against beta / alpha and its phase, and K_max."""
    rows = ["| controller | condition | reliable lines | max abs(abs(Z_t/Z_e) / (beta/alpha) - 1) |"
            " max abs phase [deg] | K_max [N/m] (D_e) |", "|---|---|---|---|---|---|"]
    for name, entry in doc["controllers"].items():
        zw = ", ".join(f"{_fmt(z['K_max'])} ({z['D_e']:g})" for z in entry["zwidth"]) or "-"
        for cond, m in entry["conditions"].items():
            if m["status"] != "ok":
                rows.append(f"| {name} | {cond} | {m['status']} | - | - | {zw} |")
                continue
            rows.append(f"| {name} | {cond} | {m['reliable_points']}/{len(m['f_hz'])} |"
                        f" {_fmt(m['max_rel_error_reliable'])} | {_fmt(m['max_abs_phase_deg_reliable'])} | {zw} |")
    return "\n".join(rows)


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    return f"{v:.3g}"


def draw(doc: dict, folder: Path) -> None:
    """The three figures: Z_t / Z_e (magnitude, phase, coherence), Z_t and Z_e, and the Z-width."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from teleop_mj.outputs.figures import CONTROLLER_COLOURS, DPI, SPARE_COLOURS

    names = list(doc["controllers"])
    colour = {n: CONTROLLER_COLOURS.get(n, SPARE_COLOURS[i % len(SPARE_COLOURS)]) for i, n in enumerate(names)}
    conds = list(transparency.CONDITIONS)
    ideal = doc["ideal_ratio"]

    fig = Figure(figsize=(11, 9), dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, len(conds), sharex=True, squeeze=False)
    for j, cond in enumerate(conds):
        mag, ph, coh = axes[0, j], axes[1, j], axes[2, j]
        for name in names:
            m = doc["controllers"][name]["conditions"][cond]
            if m["status"] != "ok":
                continue
            f, T = np.array(m["f_hz"]), m["T"]
            ok = np.array(T["reliable"])
            left = int((~ok).sum())
            label = name + (f" ({left} unreliable points left out)" if left else "")
            mag.plot(f[ok], np.array(T["magnitude"])[ok], "o-", color=colour[name], label=label, ms=4)
            ph.plot(f[ok], np.array(T["phase_deg"])[ok], "o-", color=colour[name], ms=4)
            coh.plot(f, np.minimum(m["Z_t"]["coherence"], m["Z_e"]["coherence"]), "o-", color=colour[name], ms=4)
        mag.axhline(ideal, color="k", ls="--", lw=1, label=f"ideal beta / alpha = {ideal:g}")
        ph.axhline(0.0, color="k", ls="--", lw=1)
        coh.axhline(doc["coherence_min"], color="tab:red", ls="-.", lw=1, label=f"reliable >= {doc['coherence_min']:g}")
        mag.set_yscale("log")
        mag.set_title(f"{cond}: {transparency.CONDITIONS[cond].doc}".replace(": a", ":\na", 1), fontsize=9)
        mag.set_ylabel("|Z_t / Z_e|")
        ph.set_ylabel("phase of Z_t / Z_e [deg]")
        coh.set_ylabel("coherence (min of Z_t, Z_e)")
        coh.set_xlabel("frequency [Hz]")
        coh.set_ylim(0, 1.05)
        mag.legend(fontsize=8)
        coh.legend(fontsize=8, loc="lower left")
        for ax in (mag, ph, coh):
            ax.set_xscale("log")
            ax.grid(True, which="both", alpha=0.3)
    delay = doc["channel_delay_s"]
    fig.suptitle(f"Transparency: Z_t = F_h / V_m against Z_e = F_e / V_s (one-way delay {delay:g} s)")
    fig.savefig(folder / "transparency.png")

    fig = Figure(figsize=(11, 5), dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(conds), squeeze=False)[0]
    for ax, cond in zip(axes, conds):
        shown = False
        for name in names:
            m = doc["controllers"][name]["conditions"][cond]
            if m["status"] != "ok":
                continue
            f = np.array(m["f_hz"])
            ok = np.array(m["T"]["reliable"])
            ax.plot(f[ok], np.array(m["Z_t"]["magnitude"])[ok], "o-", color=colour[name], ms=4,
                    label=f"|Z_t| {name}")
            if not shown:
                ax.plot(f[ok], ideal * np.array(m["Z_e"]["magnitude"])[ok], "k--", lw=1.2,
                        label=f"(beta / alpha) |Z_e| ({name}'s run)")
                shown = True
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("impedance [N s/m]")
        ax.set_title(cond)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("What the operator feels (|Z_t|) against the scaled environment ((beta / alpha) |Z_e|)")
    fig.savefig(folder / "impedances.png")

    fig = Figure(figsize=(8, 5), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for i, name in enumerate(names):
        for z in doc["controllers"][name]["zwidth"]:
            x = z["D_e"] * (1 + 0.04 * (i - (len(names) - 1) / 2))  # side by side at equal D_e
            st = [p["K_e"] for p in z["probes"] if p["stable"]]
            un = [p["K_e"] for p in z["probes"] if not p["stable"]]
            ax.plot([x] * len(st), st, "o", color=colour[name], ms=4, alpha=0.5)
            ax.plot([x] * len(un), un, "x", color=colour[name], ms=5, alpha=0.5)
            if z["K_stable"] is not None:
                ax.plot([x, x], [min(st), z["K_stable"]], "-", color=colour[name], lw=5, alpha=0.6)
        ks = [(z["D_e"], z["K_max"]) for z in doc["controllers"][name]["zwidth"] if z["K_max"] is not None]
        if ks:
            ax.plot(*zip(*ks), "s-", color=colour[name], label=f"{name}: K_max")
    ax.set_yscale("log")
    if any(z["D_e"] > 0 for e in doc["controllers"].values() for z in e["zwidth"]):
        ax.set_xscale("symlog", linthresh=1.0)
    ax.set_xlabel("contact damping D_e [N s/m]")
    ax.set_ylabel("contact stiffness K_e [N/m]")
    ax.set_title(f"Z-width: stable (o) and unstable (x) probes, one-way delay {delay:g} s")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no Z-width bisection in this run (--no-zwidth)", ha="center", transform=ax.transAxes)
    fig.savefig(folder / "zwidth.png")
