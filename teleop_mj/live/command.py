"""`teleop-mj site master|slave --bind HOST:PORT --peer HOST:PORT [run options]`: one site of a live session.

Two such processes (or one and a device's bridge speaking docs/sites.md's datagrams) make a session: each
simulates its side of the rig at wall-clock pace and exchanges packets over UDP (teleop_mj.live.site).
Exit codes: 0 the session ran to its end; 2 bad input, or no peer answered the handshake in --wait S, or
it answered with another controller or control period; 4 this site diverged, or the peer ended the session
because it failed or went silent; 130 / 143 interrupted by SIGINT / SIGTERM, here or at the peer.
"""

from __future__ import annotations

import argparse
import math
from datetime import datetime
from pathlib import Path

from teleop_mj import scenario as scenario_mod
from teleop_mj.usage import EXIT_DIVERGED, EXIT_INTERRUPTED, EXIT_OK


def _positive(name: str):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {text!r}: must be a number") from None
        if not 0 < v < float("inf"):
            raise argparse.ArgumentTypeError(f"{name} {text!r}: must be a positive finite number")
        return v
    return parse


def _seed(text: str) -> int:
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"--seed {text!r}: must be a whole number >= 0")
    return int(text)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("site", help="run one site (master or slave) of a live session over UDP, paced at"
                              " wall-clock time (docs/sites.md)")
    p.add_argument("side", choices=("master", "slave"), help="which site this process is")
    p.add_argument("--bind", required=True, metavar="HOST:PORT", help="this site's UDP address, e.g. 127.0.0.1:47001")
    p.add_argument("--peer", required=True, metavar="HOST:PORT", help="the other site's UDP address")
    p.add_argument("--controller", default="endob-applied", metavar="NAME|SPEC",
                   help="a two-site controller (default endob-applied): endob-applied, ndob-applied, pp, pf, 4ch, wave,"
                        " or a plugin returning (master, slave) halves; the same at both sites")
    p.add_argument("--scenario", default="lift", metavar="NAME|FILE", help="preset or .toml file (default lift)")
    p.add_argument("--duration", type=_positive("--duration"), metavar="S", help="session length [s] (default 10)")
    p.add_argument("--dt", type=_positive("--dt"), metavar="S", help="physics step [s] (default 1e-4)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set sim.control_dt=0.001 (a 1 kHz site; see docs/sites.md)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N", help="seed of the sensor noise (default 0)")
    p.add_argument("--out", type=Path, metavar="DIR", help="this site's folder (default runs/site-<side>-<time>/)")
    p.add_argument("--force", action="store_true", help="replace a non-empty --out folder")
    p.add_argument("--wait", type=_positive("--wait"), default=30.0, metavar="S",
                   help="how long to wait for the peer's handshake (default 30 s)")
    p.add_argument("--connect", metavar="URL", help="stream this site's signals live to a running Rerun viewer"
                   " (both sites to the same URL: one recording, master/ and slave/)")
    p.add_argument("--realtime", action="store_true", help="run under SCHED_FIFO priority 10 (Linux; needs root or"
                   " CAP_SYS_NICE): the site then gets a CPU the moment a step is due, as a lab's control PC would")
    p.add_argument("--quiet", action="store_true", help="no report on stdout")
    return p


def resolve(args) -> scenario_mod.Scenario:
    sc = scenario_mod.resolve(args.scenario, args.set, duration=args.duration, dt=args.dt)
    if sc.sim.engine == "compiled":
        raise ValueError("sim.engine = compiled: a live site runs the Python loop (it talks to the network every"
                         " control step); leave sim.engine at auto or python")
    return sc


def run(args, argv) -> int:
    import shlex

    from teleop_mj.live import peer as peer_mod
    from teleop_mj.live import site as site_mod
    from teleop_mj.outputs.folders import check_out

    sc = resolve(args)
    site_mod.check_scenario(sc)
    bind = peer_mod.address(args.bind, "--bind")
    peer = peer_mod.address(args.peer, "--peer")
    out = args.out or Path("runs") / f"site-{args.side}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    check_out(out, force=args.force)
    if args.connect:
        from teleop_mj.outputs.artifacts import viewer_listens

        viewer_listens(args.connect)  # before the handshake: a wrong URL is one line, not a broken session
    if args.realtime:
        realtime()
    command = "teleop-mj " + " ".join(shlex.quote(a) for a in argv)
    s = site_mod.run_site(args.side, sc, args.controller, bind=bind, peer=peer, out=out, force=args.force,
                          seed=args.seed, command=command, wait_s=args.wait, connect=args.connect, quiet=args.quiet)
    if not args.quiet:
        print(report(s))
        print(f"results: {out}", flush=True)
    if s["status"] == "ok":
        return EXIT_OK
    import sys

    print(f"teleop-mj: site {args.side}: {s['message']}; what it ran is saved", file=sys.stderr)
    if s["status"] == "interrupted":
        return EXIT_INTERRUPTED.get(s["stop_signal"], 130)
    return EXIT_DIVERGED


REALTIME_PRIORITY = 10


def realtime() -> None:
    """SCHED_FIFO for this process (Linux's real-time throttling still leaves 5 % of each second to the rest)."""
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
    except (AttributeError, OSError) as exc:
        raise ValueError(f"--realtime: cannot run under SCHED_FIFO ({getattr(exc, 'strerror', None) or exc}): it needs"
                         " Linux and root, CAP_SYS_NICE or an rtprio limit (ulimit -r); leave --realtime out") from None


def report(s: dict) -> str:
    """A site's summary in a few lines: status, pace, deadlines, the network as received."""
    d, rx = s["deadlines"], s["network"]["received"]
    lines = [f"site {s['site']} ({s['controller']}): {s['status']}, {s['steps']} control steps of"
             f" {s['control_dt_s'] * 1e3:g} ms, simulated {s['simulated_s']:.3f} s in {s['wall_s']:.3f} s wall"
             f" ({(s['wall_over_simulated'] or 0):.3f}x)"]
    if d.get("steps"):
        lines.append(f"  deadlines: {d['missed']} periods missed ({100 * d['missed_fraction']:.2f} %), worst"
                     f" lateness {d['worst_lateness_s'] * 1e3:.3f} ms, step cost mean {d['step_cost_mean_s'] * 1e6:.0f} us"
                     f" p99 {d['step_cost_p99_s'] * 1e6:.0f} us")
    if rx.get("delay_mean_s") is not None:
        lines.append(f"  received: {rx['received']} of {rx['sent']} packets ({rx['lost']} lost,"
                     f" {rx['dropped_late']} late), one-way delay mean {rx['delay_mean_s'] * 1e6:.0f} us,"
                     f" p99 {rx['delay_p99_s'] * 1e6:.0f} us, jitter (std) {rx['jitter_std_s'] * 1e6:.0f} us,"
                     f" lag {rx.get('lag_mean_steps', math.nan):.2f} steps mean")
    m = s.get("metrics") or {}
    if "lifts" in m:
        lines.append(f"  body: {m['lifts']} lift(s), s_e max {m['s_e_max_m']:.4f} m")
    return "\n".join(lines)
