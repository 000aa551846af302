"""Pacing of live sites: two-process sessions on 127.0.0.1, their deadlines and delays, and the offline replay.

    python scripts/site_bench.py                                  # endob-applied and pp + TDPA, 10 s at 1 kHz
    python scripts/site_bench.py --control-dt 1e-4 --duration 2   # the default 10 kHz control rate
    python scripts/site_bench.py --json bench.json --keep DIR
    python scripts/site_bench.py --replay runs/s1/master runs/s1/slave   # an existing session's replay only

Per session: `teleop-mj site slave` and `teleop-mj site master` as two processes (--bind / --peer on free
127.0.0.1 ports), then the one-process rig over ``channel.trace`` = the session's trace (teleop_mj.live.replay).
Prints, per site: exit code, wall time of the session against the simulated time, control periods missed and
the worst lateness, the step's own cost (mean, p99), the one-way delays (kernel receive stamp minus send stamp,
both CLOCK_MONOTONIC on one host) and their jitter, the lags in control steps, losses; the slave's lift; the
replay's largest difference over every signal both have; and the load average (1 min) before and after.
This is the measurement the tests leave out: they assert no timing.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CONFIGS = {"endob-applied": ("endob-applied", []), "pp+tdpa": ("pp", ["--set", "passivity.tdpa=true"]),
           "pp": ("pp", [])}


def session(name: str, folder: Path, *, duration: float, control_dt: float, realtime: bool = False) -> dict:
    from teleop_mj.live.peer import free_ports
    from teleop_mj.live.replay import compare, replay

    controller, extra = CONFIGS[name]
    pm, ps = free_ports(2)
    common = ["--controller", controller, "--duration", str(duration), "--set", f"sim.control_dt={control_dt}",
              "--quiet", "--force", *extra, *(["--realtime"] if realtime else [])]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}

    def site(side, me, peer):
        return subprocess.Popen([sys.executable, "-m", "teleop_mj", "site", side, "--bind", f"127.0.0.1:{me}",
                                 "--peer", f"127.0.0.1:{peer}", "--out", str(folder / side), *common],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)

    load0 = os.getloadavg()[0]
    slave, master = site("slave", ps, pm), site("master", pm, ps)
    codes = {}
    for side, p in (("master", master), ("slave", slave)):
        _, err = p.communicate()
        codes[side] = (p.returncode, err.strip())
    out = {"config": name, "controller": controller, "duration_s": duration, "control_dt_s": control_dt,
           "realtime": realtime,
           "load_1min_before": load0, "load_1min_after": os.getloadavg()[0], "exit": {k: v[0] for k, v in codes.items()}}
    if any(c for c, _ in codes.values()):
        out["errors"] = {k: v[1] for k, v in codes.items() if v[0]}
        return out
    result, sm, ss = replay(folder / "master", folder / "slave")
    out["sites"] = {}
    for side, s in (("master", sm), ("slave", ss)):
        d, rx = s["deadlines"], s["network"]["received"]
        out["sites"][side] = {
            "wall_s": s["wall_s"], "simulated_s": s["simulated_s"], "wall_over_simulated": s["wall_over_simulated"],
            "missed": d["missed"], "missed_fraction": d["missed_fraction"], "overran": d["overran"],
            "worst_lateness_s": d["worst_lateness_s"], "start_late_p50_s": d["start_late_p50_s"],
            "step_cost_mean_s": d["step_cost_mean_s"], "step_cost_p99_s": d["step_cost_p99_s"],
            "cpu_per_step_s": d["cpu_per_step_s"],
            "received": rx["received"], "sent": rx["sent"], "lost": rx["lost"], "dropped_late": rx["dropped_late"],
            "delay_mean_s": rx["delay_mean_s"], "delay_p99_s": rx["delay_p99_s"], "delay_max_s": rx["delay_max_s"],
            "jitter_std_s": rx["jitter_std_s"], "read_delay_mean_s": rx["read_delay_mean_s"],
            "lag_mean_steps": rx.get("lag_mean_steps"), "lag_max_steps": rx.get("lag_max_steps"),
            "load_1min": s["load_average_1min"], "clock_offset_estimate_s": s["clock"]["offset_estimate_s"],
            "replay_max_abs_diff": max(compare(result, folder / side, side).values()),
            "replay_signals": len(compare(result, folder / side, side)),
            "replay_differing": sorted(k for k, v in compare(result, folder / side, side).items() if v),
            "replay_max_rel_diff": max(compare(result, folder / side, side, relative=True).values()),
        }
    out["slave_metrics"] = ss["metrics"]
    out["offline_lifts"] = result.metrics()["lifts"]
    return out


def show(r: dict) -> str:
    lines = [f"{r['config']}: {r['duration_s']:g} s at {r['control_dt_s'] * 1e3:g} ms"
             f"{' (SCHED_FIFO)' if r['realtime'] else ''}, exit {r['exit']},"
             f" load {r['load_1min_before']:.2f} -> {r['load_1min_after']:.2f}"]
    if "errors" in r:
        return "\n".join(lines + [f"  {k}: {v}" for k, v in r["errors"].items()])
    for side, s in r["sites"].items():
        lines.append(
            f"  {side:6} wall {s['wall_s']:.3f} s / sim {s['simulated_s']:.3f} s = {s['wall_over_simulated']:.3f};"
            f" missed {s['missed']} ({100 * s['missed_fraction']:.1f} %), overran {s['overran']}, worst lateness"
            f" {s['worst_lateness_s'] * 1e3:.2f} ms; step cost {s['step_cost_mean_s'] * 1e6:.0f} us mean,"
            f" {s['step_cost_p99_s'] * 1e6:.0f} us p99, CPU {s['cpu_per_step_s'] * 1e6:.0f} us/step; start late p50"
            f" {s['start_late_p50_s'] * 1e6:.0f} us")
        lines.append(
            f"         received {s['received']}/{s['sent']} (lost {s['lost']}, late {s['dropped_late']}); delay mean"
            f" {s['delay_mean_s'] * 1e6:.1f} us, p99 {s['delay_p99_s'] * 1e6:.1f} us, max {s['delay_max_s'] * 1e6:.0f} us,"
            f" jitter {s['jitter_std_s'] * 1e6:.1f} us; read {s['read_delay_mean_s'] * 1e6:.0f} us; lag"
            f" {s['lag_mean_steps']:.2f} mean, {s['lag_max_steps']} max steps; replay max |diff|"
            f" {s['replay_max_abs_diff']:.3g} (relative to the signal's range {s['replay_max_rel_diff']:.2g}) over"
            f" {s['replay_signals']} signals, {len(s['replay_differing'])} differ"
            + (f" ({', '.join(s['replay_differing'][:4])}{', ...' if len(s['replay_differing']) > 4 else ''})"
               if s['replay_differing'] else ""))
    m = r["slave_metrics"]
    lines.append(f"  body: {m['lifts']} lift(s), s_e max {m['s_e_max_m']:.4f} m (offline replay: {r['offline_lifts']})")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", default="endob-applied,pp+tdpa", help=f"comma-separated, of {', '.join(CONFIGS)}")
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--control-dt", type=float, default=1e-3, help="sim.control_dt of both sites [s] (default 1e-3)")
    p.add_argument("--realtime", action="store_true", help="both sites under SCHED_FIFO (teleop-mj site --realtime)")
    p.add_argument("--keep", type=Path, help="keep the site folders here")
    p.add_argument("--json", type=Path, help="write the results here")
    p.add_argument("--replay", nargs=2, type=Path, metavar=("MASTER", "SLAVE"),
                   help="only replay the session whose site folders these are, and compare")
    args = p.parse_args(argv)
    if args.replay:
        from teleop_mj.live.replay import compare, replay

        result, _, _ = replay(*args.replay)
        for side, folder in zip(("master", "slave"), args.replay):
            diffs, rel = compare(result, folder, side), compare(result, folder, side, relative=True)
            print(f"{side}: {len(diffs)} signals, max |diff| {max(diffs.values()):.3g}, relative {max(rel.values()):.2g};"
                  f" differing: {', '.join(k for k, v in diffs.items() if v) or 'none'}")
        return 0
    results = []
    for name in args.configs.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            folder = (args.keep / name) if args.keep else Path(tmp)
            t0 = time.perf_counter()
            r = session(name, folder, duration=args.duration, control_dt=args.control_dt, realtime=args.realtime)
            r["bench_wall_s"] = time.perf_counter() - t0
        print(show(r), flush=True)
        results.append(r)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0 if all(not any(r["exit"].values()) for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
