"""Live sites (teleop_mj.live): the datagram codec, the receive law at a live site, and whole sessions of two
site processes (or a scripted device and a site) over UDP on 127.0.0.1.

No test asserts a time: pacing is measured by scripts/site_bench.py. Waits are for states (a packet
arriving, a process printing that its session started, a process ending), with generous deadlines.
"""

from __future__ import annotations

import json
import math
import os
import selectors
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from teleop_mj.laws import channel as law
from teleop_mj.live import datagram as D
from teleop_mj.live.peer import Arrival, Endpoint, Inbox, free_ports, now
from teleop_mj.live.replay import compare, replay
from teleop_mj.network.channel import Link

ROOT = Path(__file__).resolve().parents[1]
DEVICE = ROOT / "scripts" / "site_device.py"
SESSION_S = "0.3"  # simulated seconds of a test session: long enough for every packet kind, short to run
FAST = ["--set", "sim.control_dt=0.001"]  # 1 kHz sites: the Python loop keeps up on a loaded machine
END_TIMEOUT = 240.0  # s: a generous bound for a process to end (a loaded CI machine)


# ----------------------------------------------------------------------------------------- the codec


def test_a_data_datagram_round_trips_with_the_documented_byte_layout():
    payload = (0.1, -2.5, 1e-300, 7.0)
    buf = D.data(1, 0xDEADBEEF, 41, 41, 41e-3, 12.5, 12.25, 1e-5, payload)
    assert len(buf) == D.HEADER_SIZE + 8 * len(payload) == 56 + 32
    # docs/sites.md's offsets, read with struct directly (what a device bridge does)
    assert buf[:4] == b"TMJL" and buf[4] == 1 and buf[5] == D.DATA and buf[6] == 1 and buf[7] == 4
    assert struct.unpack_from("<I", buf, 8)[0] == 0xDEADBEEF and struct.unpack_from("<I", buf, 12)[0] == 41
    assert struct.unpack_from("<q", buf, 16)[0] == 41
    assert struct.unpack_from("<4d", buf, 24) == (41e-3, 12.5, 12.25, 1e-5)
    assert struct.unpack_from("<4d", buf, 56) == payload
    d = D.decode(buf)
    assert (d.kind, d.side, d.session, d.seq, d.step, d.payload) == (D.DATA, 1, 0xDEADBEEF, 41, 41, payload)
    assert (d.t_sent, d.wall_sent, d.echo_wall, d.echo_hold) == (41e-3, 12.5, 12.25, 1e-5)


def test_messages_and_trace_chunks_round_trip():
    info = {"controller": "pp", "payload": ["s_m", "ds_m", "E_in_m"], "control_dt": 0.001}
    d = D.decode(D.message(D.HELLO, 0, 7, info, wall_sent=3.0))
    assert d.kind == D.HELLO and d.session == 7 and d.info() == info and math.isnan(d.echo_wall)
    lags = np.array([0, 3, -1, 2], dtype="<i4")
    t = D.decode(D.encode(D.Datagram(D.TRACE, 1, 7, seq=2, step=5, body=lags.tobytes())))
    assert (t.seq, t.step) == (2, 5) and np.array_equal(np.frombuffer(t.body, "<i4"), lags)


GOOD = D.data(0, 1, 0, 0, 0.0, 0.0, math.nan, 0.0, (1.0, 2.0))


@pytest.mark.parametrize("buf, why", [
    (GOOD[:40], "shorter than"),
    (b"XXXX" + GOOD[4:], "magic"),
    (GOOD[:4] + bytes([2]) + GOOD[5:], "version"),
    (GOOD[:5] + bytes([9]) + GOOD[6:], "unknown kind"),
    (GOOD[:6] + bytes([2]) + GOOD[7:], "sender 2"),
    (GOOD[:-1], "body"),  # a DATA whose length is not 56 + 8 n
    (GOOD + bytes(8), "body"),
    (D.encode(D.Datagram(D.HELLO, 0, 1, body=b"{not json")), "JSON"),
    (D.encode(D.Datagram(D.BYE, 0, 1, body=b"[1, 2]")), "JSON"),
    (D.encode(D.Datagram(D.TRACE, 0, 1, body=b"abc")), "TRACE"),
])
def test_a_malformed_datagram_is_refused_by_the_codec(buf, why):
    with pytest.raises(D.Malformed, match=why):
        D.decode(buf)


def _wait_for(cond, what: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout:g} s")
        time.sleep(0.005)


def test_a_site_counts_a_malformed_datagram_and_ignores_it():
    """Junk, another session's DATA and our own side's DATA are counted, not taken; the good packet is."""
    slave = Endpoint(("127.0.0.1", 0), ("127.0.0.1", 9), "slave")
    master = Endpoint(("127.0.0.1", 0), slave.bound, "master")
    try:
        slave.session = master.session = 77
        junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        junk.sendto(b"not a datagram of ours", slave.bound)
        junk.sendto(GOOD[:-3], slave.bound)
        junk.sendto(D.data(0, 78, 0, 0, 0.0, now(), math.nan, 0.0, (9.0,)), slave.bound)  # another session
        junk.sendto(D.data(1, 77, 0, 0, 0.0, now(), math.nan, 0.0, (9.0,)), slave.bound)  # the slave's own side
        master.send(D.data(0, 77, 0, 0, 0.0, now(), math.nan, 0.0, (0.25, -1.0)))
        junk.close()

        def arrived():
            slave.drain()
            return len(slave.inbox.packets) == 1 and slave.malformed + slave.foreign == 4

        _wait_for(arrived, "the good packet and the four bad ones")
        assert (slave.malformed, slave.foreign) == (2, 2)
        slave.inbox.take(0)
        assert slave.inbox.held.payload == (0.25, -1.0) and slave.inbox.arrived
    finally:
        slave.close()
        master.close()


# ----------------------------------------------------------------------------------------- the receive law


def test_a_live_inbox_holds_what_the_channel_law_holds_for_the_same_lags():
    """For random lags (reordering, late drops) and losses, a site's Inbox holds at every step the packet the
    one-process link (teleop_mj.laws.channel, replaying the same lags) holds, and records those lags."""
    rng = np.random.default_rng(3)
    n = 3000
    lags = rng.integers(0, 12, n)
    lags[rng.random(n) < 0.1] = -1
    link = Link(delay=0.0, jitter=0.0, loss=0.0, every=1, period=1e-3, trace=lags)
    inbox = Inbox()
    by_arrival: dict[int, list[int]] = {}
    for seq, lag in enumerate(lags):
        if lag >= 0:
            by_arrival.setdefault(seq + int(lag), []).append(seq)
    for j in range(n):
        link.push(j, j * 1e-3, (float(j),))
        held = link.pull(j)
        for seq in reversed(by_arrival.get(j, [])):  # arriving in any order within a step
            inbox.add(Arrival(seq, seq, seq * 1e-3, 0.0, 0.0, 0.0, (float(seq),)))
        inbox.take(j)
        assert (held is None) == (inbox.held is None), j
        if held is not None:
            assert held.step_sent == inbox.held.step and inbox.arrived == link.arrived, j
    assert inbox.dropped_late == link.dropped_late and inbox.kept == int(link.state[law.KEPT])
    taken = inbox.lags(n)
    assert np.array_equal(taken[taken >= 0], lags[(lags >= 0) & (np.arange(n) + lags < n)])


def test_a_packet_from_a_peer_running_ahead_waits_for_the_step_it_was_sent_at():
    inbox = Inbox()
    inbox.add(Arrival(5, 5, 5e-3, 0.0, 0.0, 0.0, (1.0,)))  # arrived while this site is at step 3
    inbox.take(3)
    assert inbox.held is None
    inbox.take(5)
    assert inbox.held.seq == 5 and inbox.lags(6)[5] == 0


# ----------------------------------------------------------------------------------------- sessions



def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _site(side: str, me: int, peer: int, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "teleop_mj", "site", side, "--bind", f"127.0.0.1:{me}",
                             "--peer", f"127.0.0.1:{peer}", "--out", str(out), "--wait", "120", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=ROOT)


def _finish(*procs: subprocess.Popen) -> list[tuple[int, str, str]]:
    out = []
    try:
        for p in procs:
            so, se = p.communicate(timeout=END_TIMEOUT)
            out.append((p.returncode, so, se))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    return out


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


@pytest.mark.parametrize("controller, extra", [("endob-applied", []), ("pp", ["--set", "passivity.tdpa=true"])])
def test_a_session_of_two_site_processes_and_its_offline_replay_agree_bit_for_bit(tmp_path, controller, extra):
    pm, ps = free_ports(2)
    args = ["--controller", controller, "--duration", SESSION_S, *FAST, *extra]
    slave = _site("slave", ps, pm, tmp_path / "slave", *args)
    master = _site("master", pm, ps, tmp_path / "master", *args)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:  # junk at the slave while the session lasts: counted, ignored
        while slave.poll() is None and master.poll() is None:
            junk.sendto(b"\x00" * 20, ("127.0.0.1", ps))
            time.sleep(0.01)
    finally:
        junk.close()
    (rm, _, em), (rs, _, es) = _finish(master, slave)
    assert rm == 0 and rs == 0, (em, es)
    sm, ss = _summary(tmp_path / "master"), _summary(tmp_path / "slave")
    n = int(round(float(SESSION_S) / 1e-3))
    for s in (sm, ss):
        assert s["status"] == "ok" and s["steps"] == n and s["session"] == sm["session"]
        d = s["deadlines"]
        assert d["steps"] == n and 0 <= d["missed"] <= n and math.isfinite(d["worst_lateness_s"])
        rx = s["network"]["received"]
        assert rx["sent"] == n and rx["received"] + rx["lost"] == n and rx["delay_mean_s"] > 0
        assert s["clock"]["same_host"] and s["trace"] == {"forward": n, "backward": n}
        assert s["network"]["peer_received"]["sent"] == n
    assert ss["network"]["malformed"] > 0 and sm["network"]["malformed"] == 0
    with np.load(tmp_path / "master" / "trace.npz") as a, np.load(tmp_path / "slave" / "trace.npz") as b:
        for k in ("forward", "backward", "period", "every"):  # both folders hold the whole session's trace
            assert np.array_equal(a[k], b[k]), k
        assert (a["forward"] >= 0).sum() == ss["network"]["received"]["kept"] + ss["network"]["received"]["dropped_late"]
    result, _, _ = replay(tmp_path / "master", tmp_path / "slave")
    for side in ("master", "slave"):  # docs/sites.md's tolerance; bit for bit but the body on MuJoCo's floor
        diffs = compare(result, tmp_path / side, side)
        assert len(diffs) >= 12 and any(k.endswith("_rx") for k in diffs), diffs
        assert all(v == 0.0 for k, v in diffs.items() if k not in ("s_e", "ds_e")), {k: v for k, v in diffs.items() if v}
        assert max(compare(result, tmp_path / side, side, relative=True).values()) <= 1e-12


def test_the_scripted_device_drives_the_slave_site_and_the_body_lifts(tmp_path):
    pm, ps = free_ports(2)
    slave = _site("slave", ps, pm, tmp_path / "slave", "--controller", "pp", "--duration", "1.5", *FAST)
    device = subprocess.Popen([sys.executable, str(DEVICE), "--bind", f"127.0.0.1:{pm}", "--peer", f"127.0.0.1:{ps}",
                               "--duration", "1.5", "--control-dt", "0.001", "--wait", "120"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    (rd, od, ed), (rs, _, es) = _finish(device, slave)
    assert rd == 0 and rs == 0, (ed, es)
    s = _summary(tmp_path / "slave")
    assert s["status"] == "ok" and s["peer_hello"]["trace"] is False
    assert s["metrics"]["lifts"] >= 1 and s["metrics"]["s_e_max_m"] > 0.05
    assert s["network"]["received"]["received"] > 0 and s["trace"]["forward"] == 1500
    assert "packets received" in od


def _read_until(proc: subprocess.Popen, text: str, timeout: float = 120.0) -> str:
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    deadline, seen = time.monotonic() + timeout, ""
    while time.monotonic() < deadline:
        if sel.select(0.5):
            line = proc.stderr.readline()
            if not line:
                break
            seen += line
            if text in line:
                return seen
    raise AssertionError(f"{text!r} not printed within {timeout:g} s: {seen!r}")


def test_ctrl_c_at_one_site_ends_both_cleanly(tmp_path):
    pm, ps = free_ports(2)
    args = ["--controller", "endob-applied", "--duration", "600", *FAST]
    slave = _site("slave", ps, pm, tmp_path / "slave", *args)
    master = _site("master", pm, ps, tmp_path / "master", *args)
    try:  # both have run a step: the session is on
        _read_until(master, "started")
        _read_until(slave, "started")
    except BaseException:
        for p in (master, slave):
            p.kill()
            p.communicate()
        raise
    master.send_signal(signal.SIGINT)
    (rm, _, em), (rs, _, es) = _finish(master, slave)
    assert rm == 130 and rs == 130, (em, es)
    sm, ss = _summary(tmp_path / "master"), _summary(tmp_path / "slave")
    assert sm["status"] == ss["status"] == "interrupted"
    assert "the master site ended the session" in ss["message"]
    assert 0 < sm["steps"] < 600_000 and 0 < ss["steps"] < 600_000
    assert es.strip().splitlines()[-1].startswith("teleop-mj: site slave: the master site ended the session")


@pytest.mark.parametrize("master_args, says", [
    (["--controller", "endob-applied"], "controller 'endob-applied', not 'pp'"),
    (["--controller", "pp", "--set", "coupling.K_s=30000"], "scenario's parameters differ"),
])
def test_sites_that_differ_refuse_each_other(tmp_path, master_args, says):
    pm, ps = free_ports(2)
    slave = _site("slave", ps, pm, tmp_path / "slave", "--controller", "pp", *FAST)
    master = _site("master", pm, ps, tmp_path / "master", *master_args, *FAST)
    (rm, _, em), (rs, _, es) = _finish(master, slave)
    for code, err in ((rm, em), (rs, es)):
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert "cannot run this session" in err
    assert says.replace("'endob-applied', not 'pp'", "'pp', not 'endob-applied'") in em and says in es
    assert not (tmp_path / "master").exists() and not (tmp_path / "slave").exists()


@pytest.mark.parametrize("args, says", [
    (["--set", "channel.delay=0.01"], "describe a simulated network"),
    (["--controller", "endob"], "centralised"),
    (["--bind", "127.0.0.1"], "expected HOST:PORT"),
    (["--set", "sim.log_every=10"], "sim.log_every"),
    (["--connect", "rerun+http://127.0.0.1:9/proxy"], "no Rerun viewer answers"),
])
def test_a_site_refuses_bad_input_in_one_line(tmp_path, capsys, args, says):
    from teleop_mj import cli

    argv = ["site", "master", "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:9", "--wait", "1",
            "--out", str(tmp_path / "m")]
    for i in range(0, len(args), 2):  # a given option replaces the default one
        if args[i] in argv:
            argv[argv.index(args[i]) + 1] = args[i + 1]
        else:
            argv += args[i:i + 2]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "m").exists()


# ----------------------------------------------------------------------------------------- the live viewer

RERUN_SERVER = ROOT / "scripts" / "rerun_server.py"


@pytest.fixture
def viewer(request, tmp_path):
    """(URL, file it saves to) of a Rerun gRPC server on 127.0.0.1 (scripts/rerun_server.py), always stopped."""
    saved = tmp_path / "received.rrd"
    proc = subprocess.Popen([sys.executable, str(RERUN_SERVER), "--save", str(saved), "--timeout", "300"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)

    def stop():
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(proc.pid, sig)
                proc.wait(timeout=5)
                break
            except (ProcessLookupError, subprocess.TimeoutExpired):
                continue
        proc.stdout.close()
        proc.stderr.close()

    request.addfinalizer(stop)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    assert sel.select(60), "the Rerun server printed no URL"
    url = proc.stdout.readline().strip()
    assert url.startswith("rerun+http://127.0.0.1:"), url
    return url, saved


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_both_sites_stream_to_one_live_viewer(tmp_path, viewer):
    from teleop_mj.outputs.recording import read_scalars

    url, saved = viewer
    pm, ps = free_ports(2)
    args = ["--controller", "pp", "--duration", SESSION_S, *FAST, "--connect", url]
    slave = _site("slave", ps, pm, tmp_path / "slave", *args)
    master = _site("master", pm, ps, tmp_path / "master", *args)
    (rm, _, em), (rs, _, es) = _finish(master, slave)
    assert rm == 0 and rs == 0, (em, es)
    for side in ("master", "slave"):
        assert "viewer_error" not in _summary(tmp_path / side)
    want = {"master/position/s_m", "master/force/f_h", "master/received/f_c", "slave/position/s_e",
            "slave/force/f_e", "slave/received/s_m"}
    got: dict = {}

    def arrived():
        nonlocal got
        try:
            got = read_scalars(saved, prefix="") if saved.exists() else {}
        except (ValueError, RuntimeError):  # only the file's header yet
            got = {}
        return want <= set(got) and all(len(got[k][0]) == 60 for k in want)

    _wait_for(arrived, f"both sites' signals at the viewer (got {sorted(got)})", timeout=60)
    t = got["slave/position/s_e"][0]
    assert np.allclose(np.diff(t), 5e-3) and t[0] == 0.0  # 200 samples per second of session time


def test_a_site_plant_holds_the_other_side_at_rest_and_simulates_its_own():
    from teleop_mj.live.site import SitePlant
    from teleop_mj.physics.plant import LiftPlant
    from teleop_mj.scenario import preset

    sc = preset("lift").replace({"sim.duration": 0.2})
    site, full = SitePlant(sc, "master"), LiftPlant(sc)
    rest = site.data.qpos[2:4].copy()
    for k in range(2000):  # the slave lever with no torque would fall: held, it stays
        site.advance(3.0, 0.0)
        full.advance(3.0, 0.0)
    assert np.array_equal(site.data.qpos[2:4], rest) and not site.data.qvel[2:4].any()
    assert abs(full.data.qpos[2] - rest[0]) > 1e-4
    assert np.array_equal(site.data.qpos[:2], full.data.qpos[:2])  # the master side: bit for bit


def test_two_hosts_clock_offset_from_the_echoed_round_trips():
    """NTP's estimate from a datagram's echo: exact for equal ways, biased by half the asymmetry otherwise;
    the smallest round trip wins; one host uses 0."""
    from teleop_mj.live.peer import Clock

    theta = 5.0  # the peer's clock minus ours

    def echo(t1, out, back, hold):  # we send at t1 (ours); the peer answers after ``hold``
        t3 = t1 + out + theta + hold  # its send, its clock
        return D.Datagram(D.DATA, 1, 1, wall_sent=t3, echo_wall=t1, echo_hold=hold), t3 - theta + back

    c = Clock()
    d, t4 = echo(100.0, 2e-3, 2e-3, 3e-4)
    c.sample(d, t4)
    assert c.theta == pytest.approx(theta, abs=1e-12) and c.best_rtt == pytest.approx(4e-3)
    d, t4 = echo(101.0, 1e-3, 3e-3, 1e-4)  # a longer way back: theta - 1 ms, and a round trip no shorter
    c.sample(d, t4)
    assert c.theta == pytest.approx(theta, abs=1e-12)
    d, t4 = echo(102.0, 0.5e-3, 1.5e-3, 1e-4)  # the shortest round trip, asymmetric: biased by half of it
    c.sample(d, t4)
    assert c.best_rtt == pytest.approx(2e-3) and c.theta == pytest.approx(theta - 0.5e-3, abs=1e-12)
    c.same_host = True
    assert c.theta == 0.0 and c.estimate == pytest.approx(theta - 0.5e-3, abs=1e-12)
