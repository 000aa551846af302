"""`teleop-mj tradeoff --family NAME[,NAME...]`: precision at zero delay against delay margin, per gain setting.

For each family (one scenario key, a few values) and each controller (default the causal splits
``endob-applied``, ``ndob-applied``), each value gets:

- its precision at zero delay: RMS e_P_tip and RMS e_F in the lifted window (teleop_mj.metrics) of the
  zero-delay probe of its margin search (the paper's loop, compute_delay 0), and over t >= 1 s (``TRANSIENT``:
  the contact transients and the lift-off included);
- its delay margin: ``teleop_mj.analysis.margin.margin_row`` (bisection with the checks below the
  boundary; the same task criteria ``Criteria``), compute_delay 0;
- whether it survives each of ``TARGETS``: a wire (for E_2port at zero delay), one control step of computation
  delay on a wire (sim.compute_delay = 1), and a constant 10 ms and 100 ms round trip (compute_delay 0), each one probe
  judged by ``margin.verdict``, with its precision there and ``E_2port_min_J``.

``E_2port``: the paper's method sends states, not a power pair, so the channel has no E_net of TDPA's
kind; what it can be asked is whether the scaled teleoperator is passive as a two-port between the hand
and the body: every run's signal E_2port (teleop_mj.metrics, its docstring; >= 0: no energy generated).

The output folder (never an existing non-empty one) gets tradeoff.json (every point, every probe),
tradeoff.md and tradeoff.csv (the table) and tradeoff.png (the curve).
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from teleop_mj.analysis import margin
from teleop_mj.metrics import two_port_energy  # E_2port(t) of a result: one function, every run's signal
from teleop_mj.usage import EXIT_OK


@dataclass(frozen=True)
class Family:
    """One knob: a scenario key and its values, the paper's default first."""

    key: str
    values: tuple[float, ...]
    doc: str


# one-parameter families (the first value is the paper's default): what each buys in margin, and costs
FAMILIES = {
    "eta_2": Family("tsm.eta_2", (50.0, 40.0, 30.0, 20.0, 10.0, 5.0, 2.0, 1.0),
                    "force TSM gain eta_2 of eq. (28) (the |e_F|^rho_2 term)"),
    "K_F": Family("tsm.K_F", (20.0, 10.0, 5.0, 2.0, 1.0, 0.5), "force loop's linear gain K_F of eq. (28)"),
    "rho_2": Family("tsm.rho_2", (0.5, 0.6, 0.7, 0.8, 0.9, 0.99),
                    "force TSM exponent rho_2 of eq. (28) (-> 1: the term turns linear, its gain at e_F = 0 finite)"),
    "T_eF": Family("tsm.T_eF", (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05),
                   "time constant [s] of the e_F low-pass in the force loop's feedback terms (0: off)"),
    "o_F": Family("observer.o_F", (200.0, 100.0, 50.0, 20.0, 10.0, 5.0), "force observer pole o_F (bandwidth)"),
    "o_P": Family("observer.o_P", (100.0, 50.0, 20.0, 10.0, 5.0, 2.0), "position observer pole o_P (bandwidth)"),
    "eta_1": Family("tsm.eta_1", (10.0, 5.0, 2.0, 1.0, 0.5, 0.2), "position TSM gain eta_1 of eq. (27)"),
    "K_P": Family("tsm.K_P", (10.0, 5.0, 2.0, 1.0, 0.5, 0.2), "position loop's linear gain K_P of eq. (27)"),
}
CONTROLLERS = ("endob-applied", "ndob-applied")
# the precision over t >= 1 s (teleop_mj.metrics' after_1s: with the contact transients and the lift-off, which the
# lifted window leaves out), of the zero-delay run: where a softer force loop pays
TRANSIENT = ("e_P_tip_rms_after_1s", "e_F_rms_after_1s")
# (name, compute_delay, round trip [s]) each point is probed at besides its margin search
TARGETS = (("0", 0, 0.0), ("1 step", 1, 0.0), ("10 ms", 0, 0.010), ("100 ms", 0, 0.100))


def target_probe(sc, name: str, cd: int, rtt: float, crit: margin.Criteria, duration: float, seed: int) -> dict:
    """One run at compute_delay cd and a constant round trip rtt: the verdict, its metrics, min E_2port."""
    from teleop_mj.engine import simulate

    T = sc.sim.dt * sc.sim.steps_per_control
    m = int(round(rtt / (2 * T)))
    r = simulate(margin.probe_scenario(sc, m, tdpa=False, compute_delay=cd, duration=duration), name, seed=seed)
    ok, why, seen = margin.verdict(r, crit)
    E = r["E_2port"] if r.t.size > 1 else np.zeros(1)
    met = r.metrics()
    return {"compute_delay": cd, "rtt_s": 2 * m * T, "passed": ok, "why": why,
            **{k: met.get(k) for k in ("e_P_rms_lifted", *TRANSIENT)}, **seen,
            "E_2port_min_J": float(E.min()), "E_2port_final_J": float(E[-1])}


def trade_point(job) -> dict:
    """One point of a family (a worker's job): its margin search and its target probes."""
    from teleop_mj.errors import check_stop

    sc, name, fam, key, value, crit, duration, max_steps, seed = job
    t0 = time.perf_counter()
    scv = sc.replace({key: value})
    row = margin.margin_row((scv, name, False, 0, crit, duration, max_steps, seed))
    z = row["zero_delay"]
    c = margin.Criteria(**crit)
    targets = {}
    for label, cd, rtt in TARGETS:
        check_stop()
        targets[label] = target_probe(scv, name, cd, rtt, c, duration, seed)
    return {"controller": name, "family": fam, "key": key, "value": value,
            "zero_delay_passed": z["passed"], "e_P_tip_rms_0": z["e_P_tip_rms_lifted"], "e_F_rms_0": z["e_F_rms_lifted"],
            **{f"{k}_0": targets["0"][k] for k in TRANSIENT},
            "rtt_margin_s": row["rtt_margin_s"], "monotone": row["monotone"],
            "rtt_largest_passing_s": row["rtt_largest_passing_s"], "rtt_first_fail_s": row["rtt_first_fail_s"],
            "why_failed": row["why_failed"], "targets": targets, "margin_probes": row["probes"],
            "wall_s": time.perf_counter() - t0}


# ------------------------------------------------------------------ the command
def add_parser(subparsers):
    p = subparsers.add_parser("tradeoff", help="precision / delay-margin trade: RMS e_P_tip and e_F at zero delay"
                              " against the delay margin over one-parameter families of gains")
    p.add_argument("--family", default="eta_2", metavar="NAME[,NAME...]",
                   help=f"gain families, comma-separated: {', '.join(f'{n} ({f.key})' for n, f in FAMILIES.items())}"
                        " (default eta_2)")
    p.add_argument("--values", default=None, metavar="V1,V2,...",
                   help="the values of a single --family instead of its own")
    p.add_argument("--controllers", default=",".join(CONTROLLERS), metavar="A,B,...",
                   help=f"comma-separated controllers (default {','.join(CONTROLLERS)})")
    margin.probe_options(p)
    return p


def families(text: str, values: str | None) -> list[tuple[str, Family]]:
    """The --family families, with --values replacing the values of a single family."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in FAMILIES]
    if not names or bad or len(set(names)) != len(names):
        raise ValueError(f"--family {text!r}: give families from {', '.join(FAMILIES)}, comma-separated, each once")
    out = [(n, FAMILIES[n]) for n in names]
    if values is not None:
        if len(out) != 1:
            raise ValueError(f"--values {values!r}: give it with a single --family")
        try:
            vals = tuple(float(v) for v in values.split(",") if v.strip())
        except ValueError:
            vals = ()
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"--values {values!r}: give numbers, comma-separated")
        n, f = out[0]
        out = [(n, Family(f.key, vals, f.doc))]
    return out


def run(args, argv) -> int:
    """`teleop-mj tradeoff`: every point checked (each value a valid scenario) before any run."""
    from teleop_mj import engine, runner
    from teleop_mj import scenario as scenario_mod
    from teleop_mj.outputs.folders import Staging, write_json

    sc = scenario_mod.load(args.scenario).replace(scenario_mod.parse_set(args.set), from_text=True)
    fams = families(args.family, args.values)
    names = margin.choices("--controllers", args.controllers, str,
                           "controller names (see `teleop-mj controllers`)")
    margin.check_numbers(args)
    T = sc.sim.dt * sc.sim.steps_per_control
    max_steps = int(math.floor(args.max_rtt / (2 * T) + 1e-9))
    crit = asdict(margin.Criteria(args.lift_min, args.e_p_tip_max, args.e_f_max))
    jobs = []
    for fam, f in fams:
        for v in f.values:
            try:
                scv = sc.replace({f.key: v})
            except ValueError as exc:
                raise ValueError(f"--family {fam}: {exc}") from None
            for name in names:
                try:
                    engine.check(name, margin.probe_scenario(scv, max(1, max_steps), tdpa=False, compute_delay=1,
                                                             duration=args.duration))
                except ValueError as exc:
                    raise ValueError(f"--controllers {name!r}: {exc}") from None
                jobs.append((sc, name, fam, f.key, v, crit, args.duration, max_steps, args.seed))
    out = margin.out_folder(args, "tradeoff")
    t0 = time.perf_counter()
    rows = margin.run_jobs(trade_point, jobs, args.workers, None if args.quiet else lambda r: (
        f"{r['controller']} {r['key']}={r['value']:g}: margin {margin.ms(r['rtt_margin_s'])}, RMS e_P_tip"
        f" {_g(r['e_P_tip_rms_0'], 1e3)} mm, RMS e_F {_g(r['e_F_rms_0'])} N ({r['wall_s']:.0f} s)"))
    doc = {"command": runner.command_line(argv), "scenario": sc.to_dict(), "seed": args.seed, "control_dt_s": T,
           "duration_s": args.duration, "max_rtt_s": 2 * max_steps * T, "criteria": crit,
           "families": {n: {"key": f.key, "values": list(f.values), "doc": f.doc} for n, f in fams},
           "targets": [{"name": n, "compute_delay": cd, "rtt_s": rtt} for n, cd, rtt in TARGETS],
           "versions": runner.versions(), "wall_s": time.perf_counter() - t0, "rows": rows}
    with Staging(out, force=False) as tmp:
        write_json(tmp / "tradeoff.json", doc)
        (tmp / "tradeoff.md").write_text(table(doc) + "\n", encoding="utf-8")
        (tmp / "tradeoff.csv").write_text(to_csv(doc), encoding="utf-8")
        draw(doc, tmp / "tradeoff.png")
    if not args.quiet:
        print(table(doc))
        print(f"results: {out}")
    return EXIT_OK


def _g(v, scale: float = 1.0) -> str:
    return "n/a" if v is None else f"{v * scale:.3g}"


def _survives(row: dict, target: dict) -> str:
    t = row["targets"][target["name"]]
    how = (f"({_g(t['e_P_tip_rms_lifted'], 1e3)} mm, {_g(t['e_F_rms_lifted'])} N,"
           f" E_2port_min {_g(t['E_2port_min_J'])} J)")
    if survives(row, target):
        return f"yes {how}"
    if t["passed"]:
        return f"no: passes {how}, but fails below it"
    return f"no: {t['why'][:60]}"


def survives(row: dict, target: dict) -> bool:
    """The point does the task at the target and, for a round trip, every delay up to it: its probe passes and
    its margin reaches it (a pass above a failing delay, inside a limit cycle's window, is no survival)."""
    ok = row["targets"][target["name"]]["passed"]
    return ok and (target["rtt_s"] == 0 or (row["rtt_margin_s"] is not None
                                            and row["rtt_margin_s"] >= target["rtt_s"] - 1e-12))


def survivors(doc: dict) -> list[dict]:
    """Per (controller, target, family): the surviving value nearest the paper's (first in the family's order),
    with its precision at zero delay and at the target, against the paper's value at zero delay."""
    out = []
    for r0 in doc["rows"]:
        if r0["value"] != doc["families"][r0["family"]]["values"][0]:
            continue
        for t in doc["targets"]:
            pts = [r for r in doc["rows"] if (r["controller"], r["family"]) == (r0["controller"], r0["family"])
                   and survives(r, t)]
            first = pts[0] if pts else None
            out.append({"controller": r0["controller"], "target": t["name"], "family": r0["family"], "key": r0["key"],
                        "paper_value": r0["value"], "value": None if first is None else first["value"],
                        "e_P_tip_rms_0": None if first is None else first["e_P_tip_rms_0"],
                        "e_F_rms_0": None if first is None else first["e_F_rms_0"],
                        "e_F_rms_after_1s_0": None if first is None else first["e_F_rms_after_1s_0"],
                        "paper_e_P_tip_rms_0": r0["e_P_tip_rms_0"], "paper_e_F_rms_0": r0["e_F_rms_0"],
                        "paper_e_F_rms_after_1s_0": r0["e_F_rms_after_1s_0"],
                        "at_target": None if first is None else first["targets"][t["name"]]})
    return out


def survivors_table(doc: dict) -> str:
    """Markdown: the gains that survive each target (``survivors``) and what they cost at zero delay."""
    lines = ["| controller | survives | family | nearest surviving value (paper's) | RMS e_P_tip at 0 [mm]"
             " (paper's) | RMS e_F at 0 [N] (paper's) | RMS e_F at 0, t >= 1 s [N] (paper's) |"
             " at the target: RMS e_P_tip [mm], RMS e_F [N], min E_2port [J] |",
             "|---|---|---|---|---|---|---|---|"]
    for s in survivors(doc):
        if s["target"] == "0":
            continue
        if s["value"] is None:
            lines.append(f"| {s['controller']} | {s['target']} | {s['key']} | none of {doc['families'][s['family']]['values']}"
                         f" ({s['paper_value']:g}) | | | | |")
            continue
        t = s["at_target"]
        lines.append(f"| {s['controller']} | {s['target']} | {s['key']} | {s['value']:g} ({s['paper_value']:g}) |"
                     f" {_g(s['e_P_tip_rms_0'], 1e3)} ({_g(s['paper_e_P_tip_rms_0'], 1e3)}) |"
                     f" {_g(s['e_F_rms_0'])} ({_g(s['paper_e_F_rms_0'])}) |"
                     f" {_g(s['e_F_rms_after_1s_0'])} ({_g(s['paper_e_F_rms_after_1s_0'])}) |"
                     f" {_g(t['e_P_tip_rms_lifted'], 1e3)}, {_g(t['e_F_rms_lifted'])}, {_g(t['E_2port_min_J'])} |")
    return "\n".join(lines)


def table(doc: dict) -> str:
    """Markdown: one line per point, precision at zero delay, margin, and each target; then ``survivors_table``."""
    labels = [t["name"] for t in doc["targets"] if t["name"] != "0"]
    targets = {t["name"]: t for t in doc["targets"]}
    lines = ["| controller | key = value | RMS e_P_tip at 0 [mm] | RMS e_F at 0 [N] | RMS e_F at 0, t >= 1 s [N] |"
             " RTT margin | " + " | ".join(f"survives {x}" for x in labels) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(labels)]
    for r in doc["rows"]:
        cell = margin.cell(r)
        lines.append(f"| {r['controller']} | {r['key']} = {r['value']:g} | {_g(r['e_P_tip_rms_0'], 1e3)} |"
                     f" {_g(r['e_F_rms_0'])} | {_g(r['e_F_rms_after_1s_0'])} | {cell} | " + " | ".join(_survives(r, targets[x]) for x in labels) + " |")
    lines += ["", "The gains that survive each target, nearest the paper's first, and what they cost at zero delay:", "",
              survivors_table(doc)]
    return "\n".join(lines)


CSV_COLUMNS = ("controller", "family", "key", "value", "e_P_tip_rms_0", "e_F_rms_0", "e_P_tip_rms_after_1s_0",
               "e_F_rms_after_1s_0", "rtt_margin_s", "monotone",
               "rtt_largest_passing_s", "rtt_first_fail_s")


def to_csv(doc: dict) -> str:
    """One line per point: CSV_COLUMNS, then per target passed, RMS e_P_tip, RMS e_F, min E_2port."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    labels = [t["name"] for t in doc["targets"]]
    tcols = [f"{x.replace(' ', '_')}_{c}" for x in labels
             for c in ("passed", "e_P_tip_rms_lifted", "e_F_rms_lifted", "E_2port_min_J")]
    w.writerow([*CSV_COLUMNS, *tcols])
    for r in doc["rows"]:
        tv = [r["targets"][x][c] for x in labels for c in ("passed", "e_P_tip_rms_lifted", "e_F_rms_lifted",
                                                            "E_2port_min_J")]
        w.writerow([r[c] for c in CSV_COLUMNS] + tv)
    return buf.getvalue()


def draw(doc: dict, path: Path) -> None:
    """Four panels: RMS e_P_tip and RMS e_F at zero delay (lifted window; t >= 1 s) against the RTT margin, one
    line per (controller, family), the paper's default point ringed; 10 ms and 100 ms marked."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from teleop_mj.outputs.figures import DPI

    fig = Figure(figsize=(12, 9), dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2).ravel()
    floor = doc["control_dt_s"] * 1e3  # ms: a margin of 0 drawn at one control period
    groups = list(dict.fromkeys((r["controller"], r["family"]) for r in doc["rows"]))
    markers = {c: m for c, m in zip(dict.fromkeys(g[0] for g in groups), "os^vD")}
    colors = matplotlib.colormaps["tab20"]  # one colour per (controller, family): the default cycle has 10
    panels = ((axes[0], "e_P_tip_rms_0", 1e3, "mm", "lifted window"), (axes[1], "e_F_rms_0", 1.0, "N", "lifted window"),
              (axes[2], "e_P_tip_rms_after_1s_0", 1e3, "mm", "t >= 1 s"), (axes[3], "e_F_rms_after_1s_0", 1.0, "N", "t >= 1 s"))
    for ax, key, scale, unit, window in panels:
        for g in groups:
            pts = [r for r in doc["rows"] if (r["controller"], r["family"]) == g and r[key] is not None]
            if not pts:
                continue
            xs = [max(floor, (r["rtt_margin_s"] or 0.0) * 1e3) for r in pts]
            ys = [r[key] * scale for r in pts]
            line, = ax.plot(xs, ys, marker=markers[g[0]], ms=5, lw=1, label=f"{g[0]}: {pts[0]['key']}",
                            color=colors(groups.index(g) % 20))
            ax.plot(xs[:1], ys[:1], marker="o", ms=11, mfc="none", color=line.get_color())
            for x, y, r in zip(xs, ys, pts):
                ax.annotate(f"{r['value']:g}", (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
        for x in (10.0, 100.0):
            ax.axvline(x, color="k", ls=":", lw=1)
        ax.set_xscale("log")
        if unit == "N":  # e_F spans decades; e_P_tip barely moves (the linear map's geometric error): linear
            ax.set_yscale("log")
        else:
            ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel("round-trip delay margin [ms] (left edge: none)")
        ax.set_ylabel(f"RMS {key.split('_rms')[0]} at zero delay, {window} [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_title("Precision at zero delay vs delay margin: position (lifted window)")
    axes[1].set_title("force (lifted window; ringed: the paper's gains)")
    axes[2].set_title("position, t >= 1 s (with the lift-off transient)")
    axes[3].set_title("force, t >= 1 s (with the lift-off transient)")
    axes[0].legend(fontsize=7, loc="lower right", ncol=2)  # the position panels are flat: room for it
    fig.tight_layout()
    fig.savefig(path)
