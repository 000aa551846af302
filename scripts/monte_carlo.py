"""Monte Carlo over the plant mismatch: how much mismatch the paper's bounds survive, ENDOB and NDOB.

Every point draws the seven mismatch parameters of Sect. 4.1 (da, db, dg of both levers and
tau_ext) as the paper's value times a factor u uniform in [0, 3], each its own factor: u = 1 is the
paper's plant, u = 0 the nominal model. The sign stays the paper's (db_m = -0.1 gives db_m in
[-0.3, 0]); da_s reaches 0.6 < 1, so the inertia a_s = a_sn (1 + da_s cos(pi t)) stays positive.
Each sample runs with both controllers (a paired comparison), on the full 10 s lift scenario.

A point meets the paper's bounds when, in the lifted window, max |e_P| <= 5e-8 m and
max |e_F| <= 1e-4 N (a point that diverged or never lifted does not). The report gives the fraction
per controller, the fraction per factor bin of each parameter, and each parameter's rank
correlation with the error margin max(e_P / 5e-8, e_F / 1e-4): the parameter whose rise most
drives the margin up is the one that breaks the bounds first.

    python scripts/monte_carlo.py                      # 1000 points into runs/monte-carlo/
    python scripts/monte_carlo.py --n 20 --out /tmp/mc # a quick look
    python scripts/monte_carlo.py --executor dask --address tcp://127.0.0.1:8786
    python scripts/monte_carlo.py --kinematics ideal --out runs/monte-carlo-ideal   # the paper's s = l q

Resumable like any sweep: the same command again runs only the missing points. Writes, in --out:
results.csv (the sweep's table), monte_carlo.md and .json (the report), monte_carlo.png (e_P and
e_F against each factor).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from teleop_mj.metrics import E_F_BOUND, E_P_BOUND
from teleop_mj.sweep import command
from teleop_mj.sweep.table import read

PAPER = {"plant.da_m": 0.1, "plant.db_m": -0.1, "plant.dg_m": 0.1, "plant.da_s": 0.2, "plant.db_s": 0.1,
         "plant.dg_s": 0.1, "plant.tau_ext": 0.1}  # Sect. 4.1 (teleop_mj.params.Plant's defaults)
SCALE = 3.0
CONTROLLERS = ("endob", "ndob")
BINS = (0.0, 1.0, 2.0, 3.0)  # factor bins: up to the paper's value, up to twice, up to three times


def sweep_file(n_samples: int, duration: float, seed: int, kinematics: str = "geometric") -> str:
    lines = [f"controllers = {json.dumps(list(CONTROLLERS))}", "seeds = [0]", "[set]",
             f'"sim.duration" = {duration!r}', f'"plant.kinematics" = "{kinematics}"', "[random]",
             f"n = {n_samples}", f"seed = {seed}"]
    for key, v in PAPER.items():
        low, high = sorted((0.0, round(SCALE * v, 12)))
        lines.append(f'"{key}" = [{low!r}, {high!r}]')
    lines += ["[figure]", 'metric = "e_P_max_lifted"', 'x = "plant.da_s"', 'y = "plant.tau_ext"']
    return "\n".join(lines) + "\n"


def _num(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    if x.size < 3:
        return math.nan
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    c = np.corrcoef(rx, ry)[0, 1]
    return float(c)


def analyse(rows: list[dict]) -> dict:
    report: dict = {"bounds": {"e_P_max_lifted": E_P_BOUND, "e_F_max_lifted": E_F_BOUND},
                    "factor_range": [0.0, SCALE], "paper": PAPER, "controllers": {}}
    for c in CONTROLLERS:
        mine = [r for r in rows if r["controller"] == c]
        if not mine:
            continue
        e_p = np.array([_num(r.get("e_P_max_lifted", "")) for r in mine])
        e_f = np.array([_num(r.get("e_F_max_lifted", "")) for r in mine])
        u = {k: np.array([_num(r[k]) for r in mine]) / v for k, v in PAPER.items()}
        ok_p, ok_f = e_p <= E_P_BOUND, e_f <= E_F_BOUND  # NaN (no lift, diverged) fails
        meets = ok_p & ok_f
        margin = np.fmax(e_p / E_P_BOUND, e_f / E_F_BOUND)
        margin = np.where(np.isfinite(margin), margin, np.inf)  # no lifted window: as bad as it gets
        per: dict = {}
        for k in PAPER:
            bins = []
            for lo, hi in zip(BINS[:-1], BINS[1:]):
                sel = (u[k] >= lo) & ((u[k] < hi) | (hi == BINS[-1]))
                bins.append({"factor": [lo, hi], "points": int(sel.sum()),
                             "meets": float(meets[sel].mean()) if sel.any() else None})
            finite = np.isfinite(margin)
            per[k] = {"bins": bins, "spearman_margin": _spearman(u[k][finite], np.log10(margin[finite]))}
        ranked = sorted(PAPER, key=lambda k: -np.nan_to_num(per[k]["spearman_margin"], nan=-2.0))
        statuses: dict = {}
        for r in mine:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        report["controllers"][c] = {
            "points": len(mine), "status": statuses, "meets_both": float(meets.mean()),
            "meets_e_P": float(ok_p.mean()), "meets_e_F": float(ok_f.mean()),
            "e_P_max_lifted_median": float(np.nanmedian(e_p)) if np.isfinite(e_p).any() else None,
            "e_F_max_lifted_median": float(np.nanmedian(e_f)) if np.isfinite(e_f).any() else None,
            "parameters": per, "breaks_first": ranked[0], "ranking": ranked}
    return report


def markdown(report: dict, command_line: str) -> str:
    out = [f"`{command_line}`", "",
           f"Bounds: max |e_P| lifted <= {E_P_BOUND:g} m and max |e_F| lifted <= {E_F_BOUND:g} N;"
           f" each parameter = the paper's value x u, u uniform in [0, {SCALE:g}].", "",
           "| controller | points | status | meets both | meets e_P | meets e_F | median e_P [m] | median e_F [N] |"
           " breaks first (rank correlation with the margin) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for c, r in report["controllers"].items():
        st = ", ".join(f"{n} {s}" for s, n in sorted(r["status"].items()))
        first = r["breaks_first"]
        med = [f"{v:.3g}" if v is not None else "n/a" for v in (r["e_P_max_lifted_median"], r["e_F_max_lifted_median"])]
        out.append(f"| {c} | {r['points']} | {st} | {r['meets_both']:.1%} | {r['meets_e_P']:.1%} |"
                   f" {r['meets_e_F']:.1%} | {med[0]} | {med[1]} |"
                   f" {first} ({r['parameters'][first]['spearman_margin']:+.2f}) |")
    out += ["", "Fraction meeting both bounds per factor bin (u = value / paper's value), and the rank"
            " correlation of u with log of the margin max(e_P / bound, e_F / bound):", ""]
    heads = [f"u in [{lo:g}, {hi:g}{']' if hi == BINS[-1] else ')'}" for lo, hi in zip(BINS[:-1], BINS[1:])]
    out.append("| parameter | controller | " + " | ".join(heads) + " | rank corr. |")
    out.append("|---|---|" + "---|" * (len(heads) + 1))
    for k in PAPER:
        for c, r in report["controllers"].items():
            p = r["parameters"][k]
            cells = [f"{b['meets']:.0%} ({b['points']})" if b["meets"] is not None else "-" for b in p["bins"]]
            out.append(f"| {k} | {c} | " + " | ".join(cells) + f" | {p['spearman_margin']:+.2f} |")
    return "\n".join(out) + "\n"


def figure(rows: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(16, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(PAPER), sharey="row", squeeze=False)
    for j, (k, v) in enumerate(PAPER.items()):
        for i, (metric, bound) in enumerate((("e_P_max_lifted", E_P_BOUND), ("e_F_max_lifted", E_F_BOUND))):
            ax = axes[i, j]
            for c in CONTROLLERS:
                mine = [r for r in rows if r["controller"] == c]
                ax.plot([_num(r[k]) / v for r in mine], [_num(r.get(metric, "")) for r in mine], ".", ms=3,
                        alpha=0.6, label=c)
            ax.axhline(bound, color="k", ls="--", lw=0.8)
            ax.set_yscale("log")
            ax.set_xlabel(f"{k.split('.')[1]} / paper's")
            if j == 0:
                ax.set_ylabel(f"{metric} [{'m' if i == 0 else 'N'}]")
    axes[0, 0].legend(fontsize=8)
    fig.savefig(path, dpi=90)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1000, help="points in all: n / 2 samples x (endob, ndob) (default 1000)")
    ap.add_argument("--out", type=Path, default=Path("runs/monte-carlo"))
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time of a point [s] (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    ap.add_argument("--kinematics", choices=("geometric", "ideal"), default="geometric",
                    help="plant.kinematics (default geometric; ideal is the paper's s = l q)")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--executor", default="local")
    ap.add_argument("--address")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.n < len(CONTROLLERS) or args.n % len(CONTROLLERS):
        ap.error(f"--n {args.n}: give an even number >= 2 (n / 2 samples, each with endob and ndob)")
    text = sweep_file(args.n // len(CONTROLLERS), args.duration, args.seed, args.kinematics)
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "monte_carlo.toml"
        f.write_text(text, encoding="utf-8")
        sweep_argv = ["sweep", str(f), "--out", str(args.out), "--executor", args.executor]
        sweep_argv += ["--workers", str(args.workers)] if args.workers else []
        sweep_argv += ["--address", args.address] if args.address else []
        sweep_argv += ["--quiet"] if args.quiet else []
        code = command.main(sweep_argv)
    if code != 0:
        return code
    _, rows = read(args.out)
    report = analyse(rows)
    line = "python scripts/monte_carlo.py " + " ".join(sys.argv[1:] if argv is None else argv)
    md = markdown(report, line.strip())
    (args.out / "monte_carlo.md").write_text(md, encoding="utf-8")
    (args.out / "monte_carlo.json").write_text(json.dumps(report, indent=2, allow_nan=True) + "\n", encoding="utf-8")
    figure(rows, args.out / "monte_carlo.png")
    print(md)
    print(f"written: {args.out / 'results.csv'}, monte_carlo.md, monte_carlo.json, monte_carlo.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
