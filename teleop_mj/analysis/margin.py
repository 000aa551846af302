"""`teleop-mj margin`: two delay margins of each controller, by bisection on the round-trip delay: the
stability margin (the largest round trip below which the loop is stable: no divergence, no growing limit
cycle, no energy generated) and the task margin (below which it still does the task within the thresholds).

    teleop-mj margin [--controllers A,B,...] [--tdpa off,on] [--compute-delay 0,1] [--scenario NAME|FILE]
                     [--set KEY=VALUE]... [--duration S] [--max-rtt S] [--lift-min M] [--e-p-tip-max M]
                     [--e-f-max N] [--sensitivity F] [--workers N] [--seed N] [--out DIR] [--quiet]

The table and figure give one-way delays (the same both ways, half the round trip); margin.json keeps the round
trips (rtt_*) the bisection runs on.

writes margin.json, margin.md (the table) and margin.png into a fresh DIR (never an existing
non-empty one). For each controller, TDPA (passivity.tdpa) off and on where the controller takes it
(the paper's methods refuse it: n/a), and each sim.compute_delay: the largest constant round trip
RTT = 2 m T (channel.delay = channel.delay_back = m T, T the control period) at which a probe run
passes ``verdict``. The channel rounds a delay up to whole control steps, so the bisection runs on
the integer m in [0, max_rtt / (2 T)] and is exact to one step of the one-way delay (2 T of RTT).

A probe is stable (``stability``, the constants below, stated in margin.json) unless

* **divergence**: its status is not ok (the run diverged or failed) or MuJoCo warned;
* **a growing limit cycle**: osc(t) = max over both motors of |tau - (tau averaged over OSC_WINDOW = 20 ms)|,
  the torques' oscillation above the task's slow motion, is taken over the probe's second half without
  +-EVENT_GUARD = 0.5 s around every lift-off and touch-down (the contact transients); split in two halves
  of equal length, the later half's RMS exceeds OSC_FLOOR = 2 % of tau_max and the earlier half's RMS (the
  oscillation grows), or more than SATURATED_MAX (5 %) of those steps have a torque at tau_max (a cycle held
  at the limit);
* **energy generated**: the scaled two-port at the physical ports (E_2port, teleop_mj.metrics) returned
  more than ENERGY_FRACTION = 10 % of the energy the hand put in: min E_2port < -0.1 E_h, E_h the integral of
  max(P_h, 0) (on a wire the paper's method shows 0.04-0.06 %, the sampling's residue).

A probe passes the task (``verdict``, the task criteria ``Criteria``, all stated in margin.json):

1. status ok (no divergence, no lost contact) and no MuJoCo warning;
2. the body lifts: ``lifts`` >= 1 and s_e_max >= lift_min;
3. RMS e_P_tip <= e_P_tip_max and RMS e_F <= e_F_max in the lifted window (teleop_mj.metrics);
4. no saturation warning (teleop_mj.health: at most SATURATED_MAX of the steps after 0.1 s at tau_max).

Each margin is its own bisection over the same probes (a probe runs once; both verdicts are judged on it).
``--sensitivity F`` (default 0.2) adds the task margin at thresholds loosened and tightened by F (e_P_tip_max
and e_F_max times 1 +- F, lift_min times 1 -+ F). Bisection assumes one boundary: pass below, fail above. Where passing is not monotone in the delay
(a limit cycle that lets the body lift again at larger delays) it finds *a* boundary with a passing
m below it and a failing m + 1 above, not necessarily the first: every probe is kept in margin.json.
"""

from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from teleop_mj.usage import EXIT_OK

DURATION = 4.0  # s: covers the lift-off at ~1.7 s and ~2 s lifted (the path turns at t_turn = 5 s)
# the stability criteria (module docstring)
OSC_WINDOW = 0.02  # s: the moving average the torques' oscillation is taken against
OSC_FLOOR = 0.02  # of tau_max: an oscillation below this is no limit cycle (on a wire: ~0.1 %)
EVENT_GUARD = 0.5  # s: left out around every lift-off and touch-down
ENERGY_FRACTION = 0.1  # of the hand's input energy: the two-port may return at most this much
SENSITIVITY = 0.2  # the task thresholds' relative change for the sensitivity margins
SATURATED_MAX_CYCLE = 0.05  # of the late steps at tau_max: a cycle held at the limit (health.SATURATED_MAX)
MAX_RTT = 1.0  # s: the largest round trip searched


@dataclass(frozen=True)
class Criteria:
    """What "does the task" means (defaults: the classic architectures' zero-delay levels with a margin).

    At zero delay, 4 s lift run: s_e_max is 0.15-0.24 m for every built-in controller; RMS e_P_tip in
    the lifted window 0.2-4.5 mm (pp the largest), RMS e_F 8e-6 N (endob) to 2.1 N (pf). The limits
    sit ~2x above the worst, so every controller passes at zero delay and a delay that doubles the
    worst controller's error, or stops the lift, fails."""

    lift_min: float = 0.05  # m: s_e_max at least this (and lifts >= 1)
    e_P_tip_max: float = 0.01  # m: RMS e_P_tip in the lifted window
    e_F_max: float = 5.0  # N: RMS e_F in the lifted window


# one-way delays (control steps) checked below a bisection's answer: bisection finds one pass/fail boundary,
# and a run that fails at 10 steps may pass again at 500 (a limit cycle that happens to lift)
CHECKS = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000)


def largest_passing(passes: Callable[[int], bool], hi: int, *, checks=CHECKS) -> dict:
    """The margin on integers 0..hi: {"largest": the largest n with every probe at or below n passing and n + 1
    failing (hi if every probe passes, None if 0 fails), "smallest_failing": its failing neighbour (None if hi
    passes), "monotone": False when a check below a boundary failed (a pass above it was found:
    "largest_seen"), "probes": [(n, passed)] in order}. Bisection, then each of ``checks`` below the boundary it
    found; a failing check moves the boundary below it (bisection between the nearest passing probe and it)."""
    probes: list[tuple[int, bool]] = []

    def probe(n: int) -> bool:
        ok = bool(passes(n))
        probes.append((n, ok))
        return ok

    def bisect(lo: int, hi: int) -> tuple[int, int]:  # lo passes, hi fails
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if probe(mid):
                lo = mid
            else:
                hi = mid
        return lo, hi

    if not probe(0):
        return {"largest": None, "smallest_failing": 0, "monotone": True, "probes": probes}
    top = hi
    lo, hi = (hi, None) if hi == 0 or probe(hi) else bisect(0, hi)
    seen = lo
    for n in sorted(c for c in checks if 0 < c < lo):
        done = dict(probes)
        if (done[n] if n in done else probe(n)):
            continue
        below = max(k for k, ok in probes if ok and k < n)
        lo, hi = bisect(below, n)
        break
    return {"largest": lo, "smallest_failing": hi if lo < top else None, "monotone": lo == seen,
            "largest_seen": seen, "probes": probes}


def probe_scenario(scenario, m: int, *, tdpa: bool, compute_delay: int, duration: float):
    """The scenario of one probe: a constant one-way delay of m control steps each way."""
    T = scenario.sim.dt * scenario.sim.steps_per_control
    return scenario.replace({"channel.delay": m * T, "channel.delay_back": m * T, "passivity.tdpa": tdpa,
                             "sim.compute_delay": compute_delay, "sim.duration": duration})


def verdict(result, criteria: Criteria) -> tuple[bool, str, dict]:
    """(passes, why, the metrics it was judged on) of one probe run (the module docstring's criteria)."""
    from teleop_mj import health

    m = result.metrics()
    seen = {"status": result.status, "s_e_max_m": m["s_e_max_m"], "lifts": m["lifts"],
            "e_P_tip_rms_lifted": m["e_P_tip_rms_lifted"], "e_F_rms_lifted": m["e_F_rms_lifted"],
            "saturated_late": health.saturated_fraction_late(result), "E_net_min_J": m.get("E_net_min_J")}
    ok, why = judge({**seen, "mujoco_warnings": result.mujoco_warnings}, criteria, result.status, result.message)
    return ok, why, seen


def oscillation(result) -> tuple[np.ndarray, np.ndarray]:
    """(osc, keep): osc(t) the larger motor's |tau - its OSC_WINDOW moving average| [N m] (0 where the window
    does not fit), keep the samples the limit-cycle test reads (second half, away from lift-offs and
    touch-downs)."""
    from teleop_mj import metrics

    t = result.t
    n = max(1, int(round(OSC_WINDOW / result.sample_dt)))
    osc = np.zeros_like(t)
    if t.size > n:
        k, lo = np.ones(n) / n, n // 2
        for name in ("tau_m_applied", "tau_s_applied"):
            x = result[name]
            r = np.zeros_like(x)
            r[lo:lo + x.size - n + 1] = x[lo:lo + x.size - n + 1] - np.convolve(x, k, mode="valid")
            osc = np.maximum(osc, np.abs(r))
    keep = t >= (t[-1] / 2 if t.size else 0.0)
    if t.size > n:
        keep[:n // 2] = keep[t.size - n + 1 + n // 2:] = False
    for lift_off, touch_down in metrics.lifts(t, result["s_e"]):
        for ev in (lift_off, touch_down):
            if ev is not None:
                keep &= np.abs(t - ev) >= EVENT_GUARD
    return osc, keep


def stability(result) -> tuple[bool, str, dict]:
    """(stable, why, what it was judged on) of one probe run: divergence, a growing limit cycle, energy generated
    (the module docstring's criteria, in that order)."""
    osc, keep = oscillation(result)
    x, sat = osc[keep], result["saturated"][keep]
    half = x.size // 2
    rms = [float(np.sqrt(np.mean(v * v))) if v.size else 0.0 for v in (x[:half], x[half:])]
    tau_max = result.scenario.teleop.tau_max
    E = result["E_2port"]
    P_h = -result["f_h"][:-1] * np.diff(result["s_m_tip"])
    E_h = float(np.sum(np.maximum(P_h, 0.0)))
    seen = {"osc_rms_early_Nm": rms[0], "osc_rms_late_Nm": rms[1],
            "saturated_cycle": float(np.mean(sat)) if sat.size else 0.0,
            "E_2port_min_J": float(E.min()) if E.size else 0.0, "E_hand_J": E_h}
    if result.status != "ok" or result.mujoco_warnings:
        return False, f"divergence: {result.status} {result.message} {result.mujoco_warnings or ''}".strip(), seen
    if rms[1] > OSC_FLOOR * tau_max and rms[1] > rms[0]:
        return False, (f"growing limit cycle: torque oscillation RMS {rms[0]:.3g} -> {rms[1]:.3g} N m"
                       f" (floor {OSC_FLOOR * tau_max:g} N m)"), seen
    if seen["saturated_cycle"] > SATURATED_MAX_CYCLE:
        return False, f"limit cycle at the torque limit: saturated {seen['saturated_cycle']:.1%} of the late steps", seen
    if seen["E_2port_min_J"] < -ENERGY_FRACTION * E_h:
        return False, (f"energy generated: min E_2port {seen['E_2port_min_J']:.3g} J, more than"
                       f" {ENERGY_FRACTION:.0%} of the hand's {E_h:.3g} J"), seen
    return True, f"stable: oscillation {rms[1]:.3g} N m, min E_2port {seen['E_2port_min_J']:.3g} J", seen


def judge(seen: dict, criteria: Criteria, status: str = "ok", message: str = "") -> tuple[bool, str]:
    """The task verdict from a probe's metrics ``seen`` (verdict's, below) at ``criteria``."""
    from teleop_mj import health

    if status != "ok":
        return False, f"{status}: {message}"
    if seen.get("mujoco_warnings"):
        return False, f"MuJoCo warned: {seen['mujoco_warnings']}"
    if not seen["lifts"] or not seen["s_e_max_m"] >= criteria.lift_min:
        return False, f"no lift: s_e_max {seen['s_e_max_m']:.4g} m (needs >= {criteria.lift_min:g} m)"
    sat = seen["saturated_late"]
    if sat is not None and sat > health.SATURATED_MAX:
        return False, f"saturated {sat:.2%} of the steps (more than {health.SATURATED_MAX:.0%})"
    for key, limit, unit in (("e_P_tip_rms_lifted", criteria.e_P_tip_max, "m"),
                             ("e_F_rms_lifted", criteria.e_F_max, "N")):
        v = seen[key]
        if v is None or not v <= limit:
            return False, f"{key} = {v if v is None else f'{v:.4g}'} {unit} (needs <= {limit:g} {unit})"
    return True, (f"lifts {seen['s_e_max_m']:.3g} m, RMS e_P_tip {seen['e_P_tip_rms_lifted']:.3g} m,"
                  f" RMS e_F {seen['e_F_rms_lifted']:.3g} N")


def scaled(criteria: Criteria, f: float) -> Criteria:
    """The thresholds loosened (f > 0) or tightened (f < 0) by the fraction |f|."""
    return Criteria(criteria.lift_min * (1 - f), criteria.e_P_tip_max * (1 + f), criteria.e_F_max * (1 + f))


def margin_row(job) -> dict:
    """One row of the table (a worker's job): the bisection for one controller, TDPA, compute_delay."""
    from teleop_mj.engine import simulate
    from teleop_mj.errors import check_stop

    sc, name, tdpa, cd, crit, duration, max_steps, seed, *extra = job
    # extra: (two_margins, sensitivity): also the stability margin and the task margin at thresholds +- sensitivity
    two, sens = (extra[0] if extra else (False, 0.0))
    crit = Criteria(**crit)
    T = sc.sim.dt * sc.sim.steps_per_control
    row = {"controller": name, "tdpa": tdpa, "compute_delay": cd}
    t0 = time.perf_counter()
    probes: dict[int, dict] = {}  # one run per one-way delay, judged by every criterion

    def run(m: int) -> dict:
        if m not in probes:
            r = simulate(probe_scenario(sc, m, tdpa=tdpa, compute_delay=cd, duration=duration), name, seed=seed)
            check_stop()
            ok, why, seen = verdict(r, crit)
            p = {"one_way_steps": m, "rtt_s": 2 * m * T, "passed": ok, "why": why, "engine": r.engine["name"],
                 "status": r.status, "message": r.message, "mujoco_warnings": r.mujoco_warnings, **seen}
            if two:
                p["stable"], p["why_unstable"], st = stability(r)
                p.update(st)
            probes[m] = p
        return probes[m]

    def search(key: str, passes) -> dict:
        found = largest_passing(lambda m: passes(run(m)), max_steps)
        lo, hi, seen = found["largest"], found["smallest_failing"], found.get("largest_seen")
        return {"one_way_steps": lo, "rtt_margin_s": None if lo is None else 2 * lo * T,
                "monotone": found["monotone"], "rtt_largest_passing_s": None if seen is None else 2 * seen * T,
                "rtt_first_fail_s": None if hi is None else 2 * hi * T,
                "why_failed": "" if hi is None else passes(run(hi), why=True)}

    def task(c: Criteria):
        def passes(p, why=False):
            ok, text = judge(p, c, p["status"], p["message"])
            return text if why else ok
        return passes

    def stable(p, why=False):
        return p["why_unstable"] if why else p["stable"]

    row.update(search("task", task(crit)))
    if two:
        row["stability"] = search("stability", stable)
        if sens > 0:
            row["task_sensitivity"] = {f"{f:+g}": search("task", task(scaled(crit, f))) for f in (-sens, sens)}
    row.update({"zero_delay": probes[0], "probes": [probes[m] for m in sorted(probes)],
                "wall_s": time.perf_counter() - t0})
    return row


# ------------------------------------------------------------------ the command
def add_parser(subparsers):
    from teleop_mj.control.registry import CONTROLLERS

    p = subparsers.add_parser("margin", help="delay margin: the largest round-trip delay at which each controller"
                              " still lifts the body within the error limits (bisection)")
    p.add_argument("--controllers", default=",".join(CONTROLLERS), metavar="A,B,...",
                   help=f"comma-separated controllers (default {','.join(CONTROLLERS)})")
    p.add_argument("--tdpa", default="off,on", metavar="off,on", help="passivity.tdpa values (default off,on)")
    p.add_argument("--compute-delay", default="0,1", metavar="D1,D2,...",
                   help="sim.compute_delay values [control steps] (default 0,1)")
    p.add_argument("--sensitivity", type=float, default=SENSITIVITY, metavar="F",
                   help=f"also the task margin at thresholds loosened and tightened by F (default {SENSITIVITY:g}; 0: none)")
    probe_options(p)
    return p


def probe_options(p) -> None:
    """The options of a margin search's probes (shared with `teleop-mj tradeoff`)."""
    c = Criteria()
    p.add_argument("--scenario", default="lift", metavar="NAME|FILE", help="preset or .toml file (default lift)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    p.add_argument("--duration", type=float, default=DURATION, help=f"s per probe run (default {DURATION:g})")
    p.add_argument("--max-rtt", type=float, default=MAX_RTT, help=f"largest round trip searched [s] (default {MAX_RTT:g})")
    p.add_argument("--lift-min", type=float, default=c.lift_min, help=f"s_e_max needed [m] (default {c.lift_min:g})")
    p.add_argument("--e-p-tip-max", type=float, default=c.e_P_tip_max,
                   help=f"RMS e_P_tip allowed in the lifted window [m] (default {c.e_P_tip_max:g})")
    p.add_argument("--e-f-max", type=float, default=c.e_F_max,
                   help=f"RMS e_F allowed in the lifted window [N] (default {c.e_F_max:g})")
    p.add_argument("--workers", type=int, default=1, help="worker processes, one table row each (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the runs")
    p.add_argument("--out", type=Path, metavar="DIR", help="a new output folder (default runs/<command>-<time>/)")
    p.add_argument("--quiet", action="store_true", help="no progress lines, no table")


def choices(flag: str, text: str, parse, what: str) -> list:
    try:
        values = [parse(v.strip()) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or len(set(values)) != len(values):
        raise ValueError(f"{flag} {text!r}: give {what}, comma-separated, each once")
    return values


def check_numbers(args) -> None:
    """The numeric options shared with `teleop-mj tradeoff` (teleop_mj.analysis.tradeoff)."""
    for flag, v in (("--duration", args.duration), ("--max-rtt", args.max_rtt), ("--lift-min", args.lift_min),
                    ("--e-p-tip-max", args.e_p_tip_max), ("--e-f-max", args.e_f_max)):
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{flag} {v!r}: must be a finite number > 0")
    if args.workers < 1:
        raise ValueError(f"--workers {args.workers}: must be >= 1")
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: must be a whole number >= 0")


def _tdpa(v: str) -> bool:
    if v not in ("off", "on"):
        raise ValueError(v)
    return v == "on"


def _steps(v: str) -> int:
    n = int(v)
    if n < 0:
        raise ValueError(v)
    return n


def _jobs(args):
    """Every row's job, checked before anything is simulated; the rows a controller cannot run (n/a)."""
    from teleop_mj import engine
    from teleop_mj import scenario as scenario_mod

    sc = scenario_mod.load(args.scenario).replace(scenario_mod.parse_set(args.set), from_text=True)
    names = choices("--controllers", args.controllers, str, "controller names (see `teleop-mj controllers`)")
    tdpas = choices("--tdpa", args.tdpa, _tdpa, "off and/or on")
    delays = choices("--compute-delay", args.compute_delay, _steps, "whole numbers of control steps >= 0")
    check_numbers(args)
    sens = getattr(args, "sensitivity", 0.0)
    if not (0 <= sens < 1):
        raise ValueError(f"--sensitivity {sens!r}: must be a fraction in [0, 1)")
    T = sc.sim.dt * sc.sim.steps_per_control
    max_steps = int(math.floor(args.max_rtt / (2 * T) + 1e-9))
    crit = asdict(Criteria(args.lift_min, args.e_p_tip_max, args.e_f_max))
    jobs, na = [], []
    for name in names:
        for tdpa in tdpas:
            for cd in delays:
                probe = probe_scenario(sc, max(1, max_steps), tdpa=tdpa, compute_delay=cd, duration=args.duration)
                try:
                    engine.check(name, probe)
                except ValueError as exc:
                    if not tdpa:  # an unknown or broken controller: bad input
                        raise ValueError(f"--controllers {args.controllers!r}: {exc}") from None
                    na.append({"controller": name, "tdpa": tdpa, "compute_delay": cd, "one_way_steps": None,
                               "rtt_margin_s": None, "rtt_first_fail_s": None, "na": str(exc)})
                    continue
                jobs.append((sc, name, tdpa, cd, crit, args.duration, max_steps, args.seed, (True, sens)))
    return sc, jobs, na, crit, max_steps


def out_folder(args, command: str) -> Path:
    """--out, or runs/<command>-<time>/; refused (OutputError, exit 2) when it exists and is not empty."""
    from datetime import datetime

    from teleop_mj.outputs.folders import check_out

    out = args.out or Path("runs") / f"{command}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    check_out(out, force=False)
    return out


def run(args, argv) -> int:
    from teleop_mj import runner
    from teleop_mj.outputs.folders import Staging, write_json

    sc, jobs, na, crit, max_steps = _jobs(args)
    out = out_folder(args, "margin")
    t0 = time.perf_counter()
    rows = run_jobs(margin_row, jobs, args.workers, None if args.quiet else lambda row: (
        f"{row['controller']} tdpa={'on' if row['tdpa'] else 'off'} compute_delay={row['compute_delay']}:"
        f" one-way margins: stability {cell(row['stability'], OW)}, task {cell(row, OW)} ({len(row['probes'])} probes,"
        f" {row['wall_s']:.0f} s)"))
    order = {(j[1], j[2], j[3]): i for i, j in enumerate(jobs)}
    rows.sort(key=lambda r: order[(r["controller"], r["tdpa"], r["compute_delay"])])
    T = sc.sim.dt * sc.sim.steps_per_control
    doc = {"command": runner.command_line(argv), "scenario": sc.to_dict(), "seed": args.seed, "control_dt_s": T,
           "duration_s": args.duration, "max_rtt_s": 2 * max_steps * T, "criteria": crit,
           "criteria_text": __doc__.split("A probe passes the task")[1].split("Each margin is")[0].strip(),
           "stability_text": __doc__.split("A probe is stable")[1].split("A probe passes the task")[0].strip(),
           "stability": {"osc_window_s": OSC_WINDOW, "osc_floor_of_tau_max": OSC_FLOOR, "event_guard_s": EVENT_GUARD,
                         "saturated_max": SATURATED_MAX_CYCLE, "energy_fraction": ENERGY_FRACTION},
           "sensitivity": getattr(args, "sensitivity", 0.0),
           "versions": runner.versions(), "wall_s": time.perf_counter() - t0, "rows": rows + na}
    with Staging(out, force=False) as tmp:
        write_json(tmp / "margin.json", doc)
        (tmp / "margin.md").write_text(table(doc) + "\n", encoding="utf-8")
        draw(doc, tmp / "margin.png")
    if not args.quiet:
        print(table(doc))
        print(f"results: {out}")
    return EXIT_OK


def run_jobs(fn, jobs: list, workers: int, say=None) -> list:
    """[fn(job) for job in jobs], in this process or on ``workers`` spawned processes; say(row), if given, is
    printed to stderr as each row is done (the progress lines)."""
    def collect(results) -> list:
        rows = []
        for row in results:
            rows.append(row)
            if say is not None:
                print(say(row), file=sys.stderr)
        return rows

    if workers > 1 and len(jobs) > 1:
        import multiprocessing

        from teleop_mj.runner import die_with

        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn"),
                                 initializer=die_with, initargs=(os.getpid(),)) as pool:
            return collect(pool.map(fn, jobs))
    return collect(map(fn, jobs))


def ms(v) -> str:
    return "n/a" if v is None else f"{v * 1e3:.4g} ms"


def cell(row: dict, scale: float = 1.0) -> str:
    """A margin's cell in ms: the round trip (scale 1) or the one-way delay (scale 0.5)."""
    if "na" in row:
        return "n/a"
    if row["rtt_margin_s"] is None:
        return "none (fails at 0)"
    if row["rtt_first_fail_s"] is None:
        return f">= {row['rtt_margin_s'] * scale * 1e3:.4g} ms"
    cell = f"{row['rtt_margin_s'] * scale * 1e3:.4g} ms"
    if not row.get("monotone", True):  # it does the task again at a longer delay: say so
        cell += f" (passes again at {row['rtt_largest_passing_s'] * scale * 1e3:.4g} ms)"
    return cell


OW = 0.5  # the table's delays: one way, half the round trip (margin.json keeps the round trips, rtt_*)


def table(doc: dict) -> str:
    """Markdown: one line per controller, per (TDPA, compute_delay) the stability and the task RTT margins; the
    task margin at the thresholds +- the sensitivity; what failed first."""
    keys = sorted({(r["tdpa"], r["compute_delay"]) for r in doc["rows"]})
    two = any("stability" in r for r in doc["rows"])
    head = [f"TDPA {'on' if t else 'off'}, compute_delay {d}" for t, d in keys]
    lines = ["One-way delays (half the round trip; margin.json keeps round trips, rtt_*)."
             + (" Each cell: stability margin / task margin." if two else ""),
             "", f"| controller | {' | '.join(head)} |", "|---|" + "---|" * len(keys)]
    by = {(r["controller"], r["tdpa"], r["compute_delay"]): r for r in doc["rows"]}
    names = list(dict.fromkeys(r["controller"] for r in doc["rows"]))

    def both(r):
        return cell(r, OW) if "stability" not in r else f"{cell(r['stability'], OW)} / {cell(r, OW)}"

    for n in names:
        lines.append(f"| {n} | " + " | ".join(both(by[(n, *k)]) if (n, *k) in by else "-" for k in keys) + " |")
    sens = [r for r in doc["rows"] if r.get("task_sensitivity")]
    if sens:
        f = doc.get("sensitivity", SENSITIVITY)
        lines += ["", f"Task margin at the thresholds tightened / as given / loosened by {f:.0%} (e_P_tip_max, e_F_max"
                  f" x (1 -+ {f:g}), lift_min x (1 +- {f:g})):", "",
                  "| controller | TDPA | compute_delay | tightened | as given | loosened |", "|---|---|---|---|---|---|"]
        for r in sens:
            ts = r["task_sensitivity"]
            lines.append(f"| {r['controller']} | {'on' if r['tdpa'] else 'off'} | {r['compute_delay']} |"
                         f" {cell(ts[f'{-f:+g}'], OW)} | {cell(r, OW)} | {cell(ts[f'{f:+g}'], OW)} |")
    lines += ["", "First failing round trip and why:", ""]
    for r in doc["rows"]:
        if "na" in r:
            continue
        for label, x in (("stability", r.get("stability")), ("task", r)):
            if x is None or x["rtt_first_fail_s"] is None:
                continue
            lines.append(f"- {r['controller']}, TDPA {'on' if r['tdpa'] else 'off'}, compute_delay {r['compute_delay']},"
                         f" {label}: {ms(x['rtt_first_fail_s'] * OW)} one way: {x['why_failed'][:160]}")
    return "\n".join(lines)


def draw(doc: dict, path: Path) -> None:
    """Bars of the RTT margin per controller, one per (TDPA, compute_delay); n/a left empty."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from teleop_mj.outputs.figures import DPI

    keys = sorted({(r["tdpa"], r["compute_delay"]) for r in doc["rows"]})
    names = list(dict.fromkeys(r["controller"] for r in doc["rows"]))
    by = {(r["controller"], r["tdpa"], r["compute_delay"]): r for r in doc["rows"]}
    fig = Figure(figsize=(10, 5), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    width = 0.8 / max(1, len(keys))
    floor = doc["control_dt_s"] * 1e3 * OW  # ms: bars of margin 0 drawn at half a control period, marked
    for i, k in enumerate(keys):
        xs, hs, ss = [], [], []
        for j, n in enumerate(names):
            r = by.get((n, *k))
            if r is None or "na" in r:
                continue
            xs.append(j + (i - (len(keys) - 1) / 2) * width)
            hs.append(max(floor, (r["rtt_margin_s"] or 0.0) * OW * 1e3))
            if "stability" in r:
                ss.append((xs[-1], max(floor, (r["stability"]["rtt_margin_s"] or 0.0) * OW * 1e3)))
        bars = ax.bar(xs, hs, width, label=f"TDPA {'on' if k[0] else 'off'}, compute_delay {k[1]}: task margin")
        if ss:
            ax.plot(*zip(*ss), "v", ms=9, color=bars.patches[0].get_facecolor(), mec="k",
                    label=f"TDPA {'on' if k[0] else 'off'}, compute_delay {k[1]}: stability margin")
    ax.axhline(doc["max_rtt_s"] * OW * 1e3, color="k", ls="--", lw=1, label="largest delay searched")
    ax.set_yscale("log")
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("one-way delay margin [ms] (bottom: none)")
    ax.set_title("Delay margins (one way): bars the task margin, triangles the stability margin")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path)
