"""One site of the rig as its own process, paced at wall-clock time, talking to the other over real UDP.

What a site simulates: its own side of the rig only. The master site: the hand (the operator's path), the
master lever, its motor, encoder and force sensor f_h. The slave site: the slave lever and the body, its
motor, encoder and f_e. Both run the same MJCF and LiftPlant (``SitePlant``); the other side's two joints
are held at rest (set back to their rest pose and speed after every physics step). The two sides share no
joint, no MuJoCo contact and no term of eqs. (1)-(5), so the held side changes nothing of the simulated one:
what couples them is the controller, and it crosses the network.

What a site runs: its half of a two-site controller, built by teleop_mj.control.registry exactly as the
one-process rig builds it (the causal splits endob-applied / ndob-applied, pp, pf, 4ch, wave, each with
TDPA if passivity.tdpa, and users' site halves). Per control step j, as teleop_mj.control.sites.TwoSites
does for both halves:

1. wait until the step is due (session start + j T on this site's clock), reading datagrams meanwhile;
2. read its sensors (teleop_mj.engine.loop.Loop: the scenario's noise from the seed, the same draws as
   the one-process run), put its payload together (``send``) and, when a packet is due (channel.rate_hz),
   send it as a DATA datagram (teleop_mj.live.datagram);
3. take what has arrived (teleop_mj.live.peer.Inbox: the newest packet wins), compute its torque
   (``step``) and integrate its side over the period.

A step "misses its deadline" when its work ends after the next step is due; the next steps then run back to
back until the site has caught up (simulated time never skips). The session ends at sim.duration; a site
stopped early (Ctrl-C, SIGTERM, a divergence) sends BYE and the other ends at its next step. Then both
exchange what they received (TRACE), so each site's folder holds the whole session's trace.npz, which
``channel.trace`` replays offline (teleop_mj.network.trace).
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import threading
import time
import uuid

import numpy as np

from teleop_mj import metrics as metrics_mod
from teleop_mj.control.registry import build
from teleop_mj.network.channel import packet_every
from teleop_mj.control.sites import LocalReading, TwoSites
from teleop_mj.engine.loop import Loop
from teleop_mj.live import datagram as D
from teleop_mj.live.peer import Endpoint, HandshakeError, handshake, now, quieter_timers
from teleop_mj.network import trace as trace_mod
from teleop_mj.outputs.folders import Staging, write_json
from teleop_mj.outputs.summary import versions
from teleop_mj.physics.plant import LiftPlant

# the site's own signals in its folder (teleop_mj.result's names)
OWN = {
    "master": ("t", "s_h", "s_h_ref", "q_m", "dq_m", "s_m", "s_m_tip", "f_h", "contact_h", "u_P", "u_F", "d_P_hat",
               "d_F_hat", "tau_m", "tau_m_applied", "saturated"),
    "slave": ("t", "q_s", "dq_s", "s_s", "s_s_tip", "s_e", "ds_e", "f_e", "contact_e", "u_P", "u_F", "d_P_hat",
              "d_F_hat", "tau_s", "tau_s_applied", "saturated"),
}
HELD_JOINTS = {"master": (2, 3), "slave": (0, 1)}  # qpos / qvel indices of the other side (plant.JOINTS)
PEER_TIMEOUT = 2.0  # s of silence after which the peer counts as gone
CLOSE_TIMEOUT = 5.0  # s the trace exchange waits for a peer that has stopped talking
STREAM_EVERY = 0.05  # s of wall time between sends to a live viewer
STREAM_HZ = 200.0  # samples per second streamed
COLORS = {"s_h": (31, 119, 180), "s_m": (44, 160, 44), "s_s": (255, 127, 14), "s_e": (214, 39, 40),
          "f_h": (31, 119, 180), "f_e": (255, 127, 14), "tau_m": (31, 119, 180), "tau_s": (255, 127, 14)}


class PeerEnded(Exception):
    """The other site stopped the session (its BYE) or went silent."""

    def __init__(self, status: str, message: str, signal_name: str = "peer"):
        super().__init__(message)
        self.status, self.signal_name = status, signal_name


class SitePlant(LiftPlant):
    """The rig's MJCF with the other side's lever and hand (or body) held at rest: after every physics step
    their joints are set back to the rest pose with zero speed. The held side drifts by at most one physics
    step from rest, and nothing of this site's side depends on it."""

    def __init__(self, scenario, side: str):
        self.side = side
        super().__init__(scenario)

    def reset(self) -> None:
        super().reset()
        self.held = list(HELD_JOINTS[self.side])
        self.rest = self.data.qpos[self.held].copy()

    def advance(self, tau_m: float, tau_s: float) -> None:
        super().advance(tau_m, tau_s)
        d = self.data
        d.qpos[self.held] = self.rest
        d.qvel[self.held] = 0.0


class LiveSite:
    """One half of a two-site controller behind a UDP endpoint: a controller of the Loop's kind (step(meas) ->
    (tau_m, tau_s), the other side's torque 0), with the network columns it logs."""

    def __init__(self, half, ep: Endpoint, *, name: str, period: float, every: int, peer_payload: tuple[str, ...],
                 stream: bool = False, stream_every: int = 1, plant=None, l: float = 0.0):
        self.half, self.ep, self.name, self.T, self.every = half, ep, name, period, every
        self.side = half.side
        self.is_master = self.side == "master"
        self.local = LocalReading()
        self.peer_payload = peer_payload
        self.has_W = hasattr(half, "W")
        self.NETWORK_COLUMNS = ("rx_age", "arrived", *(f"{n}_rx" for n in peer_payload), *getattr(half, "LOG", ()),
                                *(("W",) if self.has_W else ()))
        self.stream, self.stream_every, self.plant, self.l = stream, stream_every, plant, l  # l: its lever [m]
        self.peer_bye: dict | None = None
        self.reset()

    def reset(self) -> None:
        self.half.reset()
        self.j = self.seq = 0
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0
        self.tau = 0.0
        self.rows: list[tuple] = []  # what the live viewer gets, since the last send

    def step(self, m) -> tuple[float, float]:
        j, lc, ep, half = self.j, self.local, self.ep, self.half
        if self.is_master:
            lc.t, lc.q, lc.dq, lc.f, lc.contact = m.t, m.q_m, m.dq_m, m.f_h, m.contact_h
        else:
            lc.t, lc.q, lc.dq, lc.f, lc.contact = m.t, m.q_s, m.dq_s, m.f_e, m.contact_e
        payload = half.send(lc)  # every step, as TwoSites: a half may keep state in send
        if j % self.every == 0:
            t = now()
            ew, eh = ep.echo(t)
            ep.send(D.data(ep.side, ep.session, self.seq, j, m.t, t, ew, eh, payload))
            self.seq += 1
        ep.drain()
        ep.inbox.take(j)
        self.check_peer()
        held = ep.inbox.held
        tau = half.step(lc, None if held is None else held.payload)
        self.u_P, self.u_F = getattr(half, "u_P", 0.0), getattr(half, "u_F", 0.0)
        self.d_P_hat, self.d_F_hat = getattr(half, "d_P_hat", 0.0), getattr(half, "d_F_hat", 0.0)
        self.saturated = half.saturated
        self.tau = tau
        if self.stream and j % self.stream_every == 0:
            self.rows.append(self.view(m, held))
        self.j = j + 1
        return (tau, 0.0) if self.is_master else (0.0, tau)

    def check_peer(self) -> None:
        """A BYE that is not "done" ends this site now; so does a peer silent for PEER_TIMEOUT."""
        ep = self.ep
        for d in ep.pop(D.BYE):
            self.peer_bye = d.info()
            reason = self.peer_bye.get("reason", "done")
            if reason != "done":
                status = "interrupted" if reason == "interrupted" else "failed"
                raise PeerEnded(status, f"the {D.SIDES[1 - ep.side]} site ended the session at its step"
                                        f" {self.peer_bye.get('steps')} ({reason}: {self.peer_bye.get('message', '')})")
        if self.peer_bye is None and now() - ep.last_heard > PEER_TIMEOUT:
            raise PeerEnded("failed", f"the {D.SIDES[1 - ep.side]} site went silent: no datagram for"
                                      f" {PEER_TIMEOUT:g} s at t = {self.local.t:.4f} s")

    def view(self, m, held) -> tuple:
        """(t, this site's position, force, torque, the peer's payload as held) for the live viewer."""
        rx = held.payload if held is not None else (math.nan,) * len(self.peer_payload)
        if self.is_master:
            return (m.t, self.plant.s_h, self.l * m.q_m, m.f_h, self.tau, *rx)
        return (m.t, self.plant.s_e, self.l * m.q_s, m.f_e, self.tau, *rx)

    def network_row(self) -> tuple:
        j = self.j - 1
        inbox = self.ep.inbox
        held = inbox.held
        rx = held.payload if held is not None else (math.nan,) * len(self.peer_payload)
        row = ((j - held.step) * self.T if held is not None else math.nan, float(inbox.arrived), *rx)
        if hasattr(self.half, "log_values"):
            row += tuple(self.half.log_values())
        if self.has_W:
            row += (self.half.W,)
        return row

    def channel_stats(self) -> dict:
        return {}


def make_half(controller: str, scenario, side: str, *, l_m: float, l_s: float, seed: int):
    """(this site's half, the other's, the whole TwoSites) of ``controller`` as the one-process rig builds it."""
    period = scenario.sim.dt * scenario.sim.steps_per_control
    made = build(controller, scenario, l_m=l_m, l_s=l_s, dt=period, seed=seed)
    if not isinstance(made, TwoSites):
        raise ValueError(f"controller {controller!r} is centralised here (one law sees both levers): a live site"
                         " needs two site halves; use endob-applied or ndob-applied (the paper's method split"
                         " causally), pp, pf, 4ch, wave, or a plugin that returns (master, slave) halves")
    return (made.master, made.slave, made) if side == "master" else (made.slave, made.master, made)


def check_scenario(scenario) -> None:
    """What a live site refuses up front: a channel the real network replaces."""
    ch = scenario.channel
    if ch.delay or ch.delay_back or ch.jitter or ch.loss or ch.trace:
        raise ValueError("channel.delay, delay_back, jitter, loss and trace describe a simulated network: a live site"
                         " talks over the real one (only channel.rate_hz applies); set them to 0")
    if scenario.sim.log_every != 1:
        raise ValueError(f"sim.log_every = {scenario.sim.log_every}: a live site logs every control step (its trace"
                         " and deadlines are per step); set sim.log_every = 1")


def hello_info(controller: str, scenario, side: str, half, other, seed: int = 0) -> dict:
    sim = scenario.sim
    return {"protocol": D.VERSION, "side": side, "controller": controller,
            "control_dt": sim.dt * sim.steps_per_control, "packet_every": packet_every(scenario),
            "duration": sim.duration, "payload": list(half.PAYLOAD), "expects": list(other.PAYLOAD),
            "alpha": scenario.teleop.alpha, "beta": scenario.teleop.beta, "trace": True, "pid": os.getpid(),
            "seed": seed, "scenario_sha256": scenario_digest(scenario)}


def scenario_digest(scenario) -> str:
    """sha256 of the scenario's parameters (its name and sim.duration aside: each site may run its own length)."""
    import hashlib
    import json

    d = scenario.to_dict()
    d.pop("name", None)
    d["sim"] = {k: v for k, v in d["sim"].items() if k != "duration"}
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode("utf-8")).hexdigest()


def compatible(mine: dict):
    """The check of the peer's HELLO: the same controller, control period, packet rate, and the payload this
    site's controller expects from the other half."""

    def check(peer: dict) -> None:
        side = mine["side"]
        want = "slave" if side == "master" else "master"
        problems = []
        if peer.get("side") != want:
            problems.append(f"it says it is the {peer.get('side')!r} site, not the {want}")
        if peer.get("protocol") != D.VERSION:
            problems.append(f"protocol {peer.get('protocol')!r}, not {D.VERSION}")
        if peer.get("controller") != mine["controller"]:
            problems.append(f"controller {peer.get('controller')!r}, not {mine['controller']!r}")
        dt = peer.get("control_dt")
        if not isinstance(dt, (int, float)) or abs(dt - mine["control_dt"]) > 1e-12:
            problems.append(f"control period {dt!r} s, not {mine['control_dt']:g} s (sim.control_dt)")
        if peer.get("packet_every", 1) != mine["packet_every"]:
            problems.append(f"a packet every {peer.get('packet_every')} steps, not {mine['packet_every']}"
                            " (channel.rate_hz)")
        if list(peer.get("payload", ())) != mine["expects"]:
            problems.append(f"its payload is {peer.get('payload')}, the {mine['controller']} {side} expects"
                            f" {mine['expects']}")
        # a device's bridge sends neither: only two sites of teleop_mj must agree (the replay needs one scenario)
        if "scenario_sha256" in peer and peer["scenario_sha256"] != mine["scenario_sha256"]:
            problems.append("its scenario's parameters differ from this site's (give both the same --scenario and"
                            " --set)")
        if "seed" in peer and peer["seed"] != mine["seed"]:
            problems.append(f"--seed {peer['seed']}, not {mine['seed']}")
        if problems:
            raise HandshakeError(f"the peer cannot run this session with this {side} site: " + "; ".join(problems))

    return check


def run_site(side: str, scenario, controller: str, *, bind: tuple[str, int], peer: tuple[str, int], out,
             force: bool, seed: int, command: str, wait_s: float = 30.0, connect: str | None = None,
             quiet: bool = True, on_ready=None) -> dict:
    """Run one site of a live session into the folder ``out``; returns its summary (status, deadlines, network).

    ``on_ready(bound address)`` is called once the socket is bound (a test that binds port 0)."""
    sim = scenario.sim
    period = sim.dt * sim.steps_per_control
    every = packet_every(scenario)
    plant = SitePlant(scenario, side)
    half, other, _ = make_half(controller, scenario, side, l_m=plant.l_m, l_s=plant.l_s, seed=seed)
    mine = hello_info(controller, scenario, side, half, other, seed)
    ep = Endpoint(bind, peer, side)
    try:
        site = LiveSite(half, ep, name=controller, period=period, every=every, peer_payload=tuple(other.PAYLOAD),
                        stream=bool(connect), stream_every=max(1, int(round(1.0 / (STREAM_HZ * period)))),
                        plant=plant, l=plant.l_m if side == "master" else plant.l_s)
        loop = Loop(scenario, plant, site, seed)
        if on_ready is not None:
            on_ready(ep.bound)
        quieter_timers()
        start, peer_hello = handshake(ep, mine, compatible(mine), wait_s=wait_s)
        return _session(site, loop, scenario, start=start, seed=seed, out=out, force=force, command=command,
                        peer_hello=peer_hello, connect=connect, bind=bind, peer=peer, quiet=quiet)
    finally:
        ep.close()


def _session(site: LiveSite, loop: Loop, scenario, *, start: float, seed: int, out, force: bool, command: str,
             peer_hello: dict, connect, bind, peer, quiet: bool) -> dict:
    ep, side, T = site.ep, site.side, site.T
    n = loop.n_control
    late_start = np.full(n, np.nan)  # step start - its due time [s]
    late_done = np.full(n, np.nan)  # step end - the next step's due time [s]: > 0 is a missed deadline
    measure, step, wait = loop.measure, loop.step, ep.wait
    stream, stream_note, next_stream = None, "", 0.0
    ep.last_heard = now()
    cpu0 = time.process_time()
    try:
        with loop.running():  # from here a Ctrl-C ends the session cleanly: BYE, the trace, the folder
            if connect:
                from teleop_mj.outputs.recording import LiveStream  # rerun only when asked

                stream = LiveStream(connect, name=f"live session {ep.session:08x} ({site.name})",
                                    recording_id=str(uuid.UUID(int=ep.session)), colors=COLORS)
            for j in range(n):
                due = start + j * T
                if now() < due:
                    wait(due)
                t0 = now()
                tau_m, tau_s = site.step(measure(j))
                step(j, tau_m, tau_s, site.saturated)
                t1 = now()
                late_start[j], late_done[j] = t0 - due, t1 - due - T
                if j == 0 and not quiet:
                    print(f"teleop-mj: site {side}: session {ep.session:08x} with {peer[0]}:{peer[1]} started",
                          file=sys.stderr, flush=True)
                if stream is not None and t1 >= next_stream and site.rows:
                    _stream(stream, site)
                    next_stream = t1 + STREAM_EVERY
    except PeerEnded as exc:
        loop.status, loop.message, loop.stop_signal = exc.status, str(exc), exc.signal_name
    end_wall = now()
    cpu = time.process_time() - cpu0  # this process's CPU time: the steps' cost without the time it waited for a CPU
    steps_done = int(np.count_nonzero(np.isfinite(late_done)))
    if stream is not None:
        if site.rows:
            _stream(stream, site)
        stream_note = stream.close()
    reason = {"ok": "done", "interrupted": "interrupted"}.get(loop.status, loop.status)
    incoming = "backward" if side == "master" else "forward"
    with Staging(out, force=force) as tmp, _ctrl_c_ends_the_exchange() as again:
        peer_stats, peer_lags = _close(ep, site, reason=reason, message=loop.message, steps=steps_done,
                                       incoming=incoming, period=T, again=again)
        rows, net = loop.rows()
        result = loop.result(rows, net, wall_s=end_wall - start, engine={"name": "python", "reason": "a live site"})
        own = {k: result[k] for k in OWN[side]}
        own.update({k: result[k] for k in result.network})
        np.savez(tmp / "timeseries.npz", **own)
        np.savez(tmp / "deadlines.npz", late_start_s=late_start[:steps_done], late_done_s=late_done[:steps_done])
        sent_in = site.peer_bye.get("sent") if site.peer_bye else None
        lags = {incoming: ep.inbox.lags(sent_in if sent_in is not None else
                                        (max(ep.inbox.packets) + 1 if ep.inbox.packets else 0)),
                ("forward" if incoming == "backward" else "backward"): peer_lags}  # None: the peer sent none
        empty = np.zeros(0, np.int32)
        trace_mod.save(tmp / "trace.npz", trace_mod.Trace(T, site.every, *(empty if lags[k] is None else lags[k]
                                                                           for k in ("forward", "backward"))))
        _packets(tmp / "packets.npz", ep)
        summary = _summary(site, result, scenario, late_start[:steps_done], late_done[:steps_done],
                           steps=steps_done, wall=end_wall - start, seed=seed, command=command, peer_hello=peer_hello,
                           bind=bind, peer=peer, peer_stats=peer_stats, lags=lags, stream_note=stream_note)
        summary["deadlines"]["cpu_per_step_s"] = cpu / steps_done if steps_done else None
        write_json(tmp / "summary.json", summary)
    return summary


def _stream(stream, site: LiveSite) -> None:
    cols = np.array(site.rows, dtype=np.float64)
    site.rows = []
    side = site.side
    own = ("s_h", "s_m", "f_h", "tau_m") if side == "master" else ("s_e", "s_s", "f_e", "tau_s")
    groups = {"s_h": "position", "s_m": "position", "s_s": "position", "s_e": "position", "f_h": "force",
              "f_e": "force", "tau_m": "torque", "tau_s": "torque"}
    columns = {f"{side}/{groups[k]}/{k}": cols[:, 1 + i] for i, k in enumerate(own)}
    columns.update({f"{side}/received/{k}": cols[:, 5 + i] for i, k in enumerate(site.peer_payload)})
    stream.send(cols[:, 0], columns)


@contextlib.contextmanager
def _ctrl_c_ends_the_exchange():
    """While the sites exchange their traces and the folder is written, Ctrl-C ends the exchange early (the
    folder is still written, with what arrived) instead of losing the folder; yields a list it appends to."""
    pressed: list = []
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, lambda *_: pressed.append(1)) if main else None
    try:
        yield pressed
    finally:
        if main:
            signal.signal(signal.SIGINT, old)


def _close(ep: Endpoint, site: LiveSite, *, reason: str, message: str, steps: int, incoming: str,
           period: float, again: list = ()) -> tuple[dict | None, np.ndarray | None]:
    """BYE (how many packets we sent), then the trace exchange: once the peer's BYE says how many it sent, our
    received lags go out in TRACE chunks (until ACKed) and the peer's come in. Returns (the peer's statistics
    of what it received from us, the peer's lags), as far as the peer sent them."""
    bye = {"reason": reason, "message": message, "sent": site.seq, "steps": steps, "trace": True}
    chunks: list | None = None
    acked: set[int] = set()
    peer_chunks: dict[int, np.ndarray] = {}
    peer_total = None
    give_up, next_send = now() + 60.0, 0.0

    def ours_done() -> bool:
        return chunks is not None and (len(acked) == len(chunks) or not site.peer_bye.get("trace", True))

    def theirs_done() -> bool:
        if site.peer_bye is None:
            return False
        if not site.peer_bye.get("trace", True):
            return True  # a peer that sends no trace (a device bridge)
        return peer_total is not None and len(peer_chunks) >= peer_total and "received" in site.peer_bye

    while True:
        if chunks is None and site.peer_bye is not None:  # the peer's count of packets sent: our lags are final
            stats = ep.inbox.stats(site.peer_bye.get("sent"), ep.clock.theta, period)
            lags = ep.inbox.lags(stats["sent"])
            chunks = [lags[i:i + D.TRACE_CHUNK] for i in range(0, len(lags), D.TRACE_CHUNK)] or [lags]
            bye = {**bye, "trace_chunks": len(chunks), "received": stats}
            next_send = 0.0
        t = now()
        if ours_done() and theirs_done():
            ep.message(D.BYE, bye)  # the last word: our statistics, whatever the peer saw before
            break
        if t > give_up or t - ep.last_heard > CLOSE_TIMEOUT or again:
            break
        if t >= next_send:
            ep.message(D.BYE, bye)
            for i, c in enumerate(chunks or ()):
                if i not in acked:
                    ep.send(D.encode(D.Datagram(D.TRACE, ep.side, ep.session, seq=i, step=len(chunks), wall_sent=now(),
                                                body=np.asarray(c, dtype="<i4").tobytes())))
            next_send = t + 0.05
        ep.wait(min(next_send, now() + 0.02))
        for d in ep.pop(D.BYE):
            site.peer_bye = d.info()
        for d in ep.pop(D.ACK):
            acked.add(d.seq)
        for d in ep.pop(D.TRACE):
            peer_chunks[d.seq] = np.frombuffer(d.body, dtype="<i4").astype(np.int32)
            peer_total = d.step
            ep.send(D.encode(D.Datagram(D.ACK, ep.side, ep.session, seq=d.seq, wall_sent=now())))
    # ACK the peer's chunks a little longer, in case one of our ACKs was lost
    end = now() + 0.1
    while now() < end and peer_total is not None and not again:
        ep.wait(now() + 0.02)
        for d in ep.pop(D.TRACE):
            ep.send(D.encode(D.Datagram(D.ACK, ep.side, ep.session, seq=d.seq, wall_sent=now())))
    lags = None
    if peer_total is not None and len(peer_chunks) >= peer_total:
        lags = np.concatenate([peer_chunks[i] for i in range(peer_total)]) if peer_total else np.zeros(0, np.int32)
    return (site.peer_bye or {}).get("received"), lags


def _packets(path, ep: Endpoint) -> None:
    """Every received DATA packet: seq, the step it was sent at, the step that took it (-1: none), the clocks."""
    pk = sorted(ep.inbox.packets.values(), key=lambda a: a.seq)
    np.savez(path, seq=np.array([a.seq for a in pk], dtype=np.int64), step=np.array([a.step for a in pk], np.int64),
             taken_at=np.array([ep.inbox.taken_at.get(a.seq, -1) for a in pk], np.int64),
             wall_sent=np.array([a.wall_sent for a in pk]), wall_recv=np.array([a.wall_recv for a in pk]),
             wall_read=np.array([a.wall_read for a in pk]),
             offset_used=np.float64(ep.clock.theta))


def deadline_stats(late_start: np.ndarray, late_done: np.ndarray, period: float) -> dict:
    """Control periods missed (a step's work ending after the next step was due) and the worst lateness."""
    n = len(late_done)
    if not n:
        return {"steps": 0}
    cost = late_done - late_start + period  # the step's work [s]
    return {"period_s": period, "steps": n, "missed": int(np.count_nonzero(late_done > 0)),
            "overran": int(np.count_nonzero(cost > period)),  # steps whose own work took longer than a period
            "missed_fraction": float(np.count_nonzero(late_done > 0) / n),
            "worst_lateness_s": float(late_done.max()),
            "start_late_p50_s": float(np.percentile(late_start, 50)),
            "start_late_p99_s": float(np.percentile(late_start, 99)), "start_late_max_s": float(late_start.max()),
            "step_cost_mean_s": float(cost.mean()), "step_cost_p50_s": float(np.percentile(cost, 50)),
            "step_cost_p99_s": float(np.percentile(cost, 99)), "step_cost_max_s": float(cost.max())}


def site_metrics(result, side: str) -> dict:
    """The metrics of one site's side (the other side's signals are not in its folder)."""
    r = result
    sat = float(np.mean(r["saturated"])) if len(r.t) else 0.0
    if side == "master":
        return {"s_m_max_m": float(np.max(r["s_m"])), "f_h_max_N": float(np.max(np.abs(r["f_h"]))),
                "tau_m_absmax": float(np.max(np.abs(r["tau_m"]))), "saturated_fraction": sat}
    hops = metrics_mod.lifts(r.t, r["s_e"])
    return {"lifts": len(hops), "lift_off_s": hops[0][0] if hops else None, "s_e_max_m": float(np.max(r["s_e"])),
            "f_e_max_N": float(np.max(np.abs(r["f_e"]))), "tau_s_absmax": float(np.max(np.abs(r["tau_s"]))),
            "saturated_fraction": sat}


def _scheduling() -> str:
    try:
        policy = os.sched_getscheduler(0)
        name = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}.get(policy, policy)
        return f"{name} {os.sched_getparam(0).sched_priority}"
    except (AttributeError, OSError):
        return "unknown"


def _summary(site, result, scenario, late_start, late_done, *, steps, wall, seed, command, peer_hello, bind, peer,
             peer_stats, lags, stream_note) -> dict:
    ep, T = site.ep, site.T
    sent_in = site.peer_bye.get("sent") if site.peer_bye else None
    simulated = steps * T
    out = {
        "command": command, "site": site.side, "controller": site.name, "status": result.status,
        "message": result.message, "stop_signal": result.stop_signal, "scenario": scenario.name, "seed": seed,
        "bind": f"{bind[0]}:{ep.bound[1]}", "peer": f"{peer[0]}:{peer[1]}", "session": f"{ep.session:08x}",
        "duration_s": scenario.sim.duration, "simulated_s": simulated, "steps": steps, "control_dt_s": T,
        "dt_s": scenario.sim.dt, "packet_every": site.every,
        "wall_s": wall, "wall_over_simulated": wall / simulated if simulated else None,
        "deadlines": deadline_stats(late_start, late_done, T),
        "network": {"received": ep.inbox.stats(sent_in, ep.clock.theta, T), "sent": site.seq,
                    "peer_received": peer_stats, "malformed": ep.malformed, "foreign": ep.foreign},
        "clock": ep.clock.stats(),
        "trace": {d: (None if v is None else int(len(v))) for d, v in lags.items()},
        "metrics": site_metrics(result, site.side) if len(result.t) else {},
        "load_average_1min": os.getloadavg()[0],
        "scheduling": _scheduling(),
        "peer_hello": peer_hello,
        "versions": versions(),
        "parameters": scenario.to_dict(),
    }
    if stream_note:
        out["viewer_error"] = stream_note
    return out

