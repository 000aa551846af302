"""Runs stream their signals to disk (teleop_mj.storage, timeseries.chunks): lossless, chunk by chunk, readable
after a kill -9, and every signal bit for bit the in-memory run's."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import teleop_mj as tm
from teleop_mj import metrics, storage
from teleop_mj.engine import simulate
from teleop_mj.engine.loop import Loop
from teleop_mj.network import metrics as network_metrics
from teleop_mj.result import SIGNALS_FILE, LogStream, Result

ROOT = Path(__file__).resolve().parents[1]


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


# ------------------------------------------------------------------ the file format
def test_d3_is_lossless_for_every_float64():
    rng = np.random.default_rng(0)
    bits = rng.integers(-2**63, 2**63 - 1, 5001, dtype=np.int64)  # every pattern: NaN payloads, denormals, inf
    special = np.array([0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 5e-324, -5e-324, 1.7976931348623157e308])
    smooth = 0.01 * np.sin(np.linspace(0.0, 3.0, 3000)) + 0.002 * np.linspace(0.0, 1.0, 3000) ** 2
    codec = storage._codec()
    for x in (bits.view(np.float64), special, smooth, smooth[:1], smooth[:0]):
        assert same_bits(storage.decode(storage.encode(x, codec), len(x), codec), x)
        v = x.view(np.int64)
        assert np.array_equal(storage.fast_planes(v), storage.planes(v))  # numba's transform is numpy's
        assert np.array_equal(storage.fast_unplanes(storage.planes(v), len(v)), v)
    # the differences make a smooth signal small: it compresses (the point of d3)
    assert len(storage.encode(smooth, codec)) < 0.6 * len(codec.compress(smooth.tobytes(), asbytes=True))


def _write(path, x: np.ndarray, chunk_rows: int, pieces=(1, 5, 13, 2)):
    with storage.Writer(path, ("a", "b", "c"), {"what": "test"}, chunk_rows) as w:
        at, k = 0, 0
        while at < len(x):
            n = pieces[k % len(pieces)]
            w.append(x[at:at + n])
            at, k = at + n, k + 1


def test_chunks_read_whole_by_range_and_by_block(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.standard_normal((101, 3))
    x[:, 1] = x[:, 0]  # a repeated column is stored as its name
    _write(tmp_path / "f", x, chunk_rows=7)
    r = storage.Reader(tmp_path / "f")
    assert r.meta == {"what": "test"} and r.names == ("a", "b", "c") and r.rows == 101
    assert [c[1] for c in r.chunks] == [7] * 14 + [3]
    assert all(c[3]["b"][0] == "=a" for c in r.chunks)
    whole = r.read(("a", "b", "c"))
    assert all(same_bits(whole[k], x[:, i]) for i, k in enumerate("abc"))
    for a, b in ((0, 1), (5, 9), (6, 22), (99, 101), (40, 40), (95, 500)):
        part = r.read(("c", "b"), a, b)
        assert same_bits(part["c"], x[a:b, 2]) and same_bits(part["b"], x[a:b, 1])
    blocks = list(r.blocks(("c",), 10))
    assert [s for s, _ in blocks] == list(range(0, 101, 10))
    assert same_bits(np.concatenate([b["c"] for _, b in blocks]), x[:, 2])
    with pytest.raises(storage.StorageError, match="no column 'z'"):
        r.read(("z",))


def test_a_torn_last_chunk_is_left_out_and_the_others_read(tmp_path):
    x = np.random.default_rng(2).standard_normal((30, 3))
    _write(tmp_path / "f", x, chunk_rows=10)
    whole = (tmp_path / "f").read_bytes()
    last = storage.Reader(tmp_path / "f").chunks[-1][2]  # the last chunk's payload offset
    for cut in (len(whole) - 1, last, last - 5, last - 60):  # inside the payload, the header, the frame's start
        (tmp_path / "g").write_bytes(whole[:cut])
        r = storage.Reader(tmp_path / "g")
        assert r.rows == 20 and same_bits(r.read(("c",))["c"], x[:20, 2])
    (tmp_path / "h").write_bytes(b"PK\x03\x04 not ours")
    with pytest.raises(storage.StorageError, match="not a chunked signals file"):
        storage.Reader(tmp_path / "h")


# ------------------------------------------------------------------ a streamed run is the in-memory run
NET = {"channel.delay": 0.02, "channel.jitter": 0.002, "channel.loss": 0.02}
CASES = (
    ("endob", "compiled", {}),
    ("endob", "python", {}),
    ("endob", "compiled", {"sim.log_every": 3, "sim.control_every": 2}),
    ("endob", "compiled", {"sim.log_every": 2}),  # every flush holds an open decimated row
    ("endob", "python", {"sim.log_every": 2}),
    ("ndob", "python", {"sim.log_every": 3}),
    ("pp", "compiled", {**NET, "passivity.tdpa": True}),
    ("endob-applied", "python", NET),
    ("endob", "compiled", {"sim.compute_delay": 1, "sensors.q_noise": 1e-6}),
)


@pytest.mark.parametrize("controller,engine,settings", CASES, ids=[f"{c}-{e}-{len(s)}" for c, e, s in CASES])
def test_a_streamed_run_is_bit_for_bit_the_in_memory_run(tmp_path, monkeypatch, controller, engine, settings):
    """Small chunks and a small loop buffer: rows cross every boundary (a decimated row open at a flush too)."""
    monkeypatch.setattr(Loop, "CHUNK", 301)
    sc = tm.preset("lift").replace({**settings, "sim.duration": 0.4, "sim.engine": engine})
    mem = simulate(sc, controller, seed=1)
    disk = simulate(sc, controller, seed=1, stream=LogStream(tmp_path, chunk_rows=500))
    assert len(storage.Reader(tmp_path / SIGNALS_FILE).chunks) >= 2
    assert list(mem.signals) == list(disk.signals) and mem.network == disk.network
    assert all(same_bits(mem[k], disk[k]) for k in mem.signals), [k for k in mem.signals if not same_bits(mem[k], disk[k])]
    names = list(mem.signals)
    parts = list(disk.blocks(names, 333))
    assert all(same_bits(np.concatenate([p[k] for p in parts]), mem[k]) for k in names)
    assert mem.loop_stats == disk.loop_stats and mem.channel == disk.channel and mem.steps == disk.steps
    assert metrics.compute(mem) == metrics.compute(disk)
    assert disk.value("t", -1) == mem.t[-1] and disk.samples == len(mem.t)


def test_a_run_folder_loads_bit_for_bit(tmp_path):
    """The CLI's folder (the streamed log) and tm.save's (an in-memory run's signals) load to the run."""
    from teleop_mj import runner

    sc = tm.preset("lift").replace({**NET, "sim.duration": 0.5})
    mem = tm.simulate(sc, "endob-applied", seed=3)
    summary = runner.run(sc, "endob-applied", out=tmp_path / "cli", force=False, seed=3, command="test")
    tm.save(mem, tmp_path / "api")
    for folder in ("cli", "api"):
        back = tm.load(tmp_path / folder)
        assert sorted(p.name for p in (tmp_path / folder).iterdir()) == ["summary.json", SIGNALS_FILE]
        assert set(back.signals) == set(mem.signals) and back.network == mem.network
        assert all(same_bits(back[k], mem[k]) for k in mem.signals)
        assert back.metrics() == mem.metrics() == summary["metrics"] or folder == "api"
    assert json.loads((tmp_path / "cli" / "summary.json").read_text())["samples"] == len(mem.t)


def test_an_older_timeseries_npz_folder_still_loads(tmp_path):
    r = tm.simulate(tm.preset("lift").replace({"sim.duration": 0.2}), "baseline", seed=0)
    tm.save(r, tmp_path / "old")
    (tmp_path / "old" / SIGNALS_FILE).unlink()
    r.save_npz(tmp_path / "old" / "timeseries.npz")
    back = tm.load(tmp_path / "old")
    assert all(same_bits(back[k], r[k]) for k in r.signals) and back.status == "ok"


def test_kill_9_keeps_every_chunk_written(tmp_path):
    """A real run killed with SIGKILL once two chunks are on disk (waiting for the file, not a time): its folder
    loads, its signals cover what it wrote and are the uninterrupted run's, bit for bit."""
    out = tmp_path / "long"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "teleop_mj", "run", "--duration", "600", "--out", str(out),
                             "--no-video", "--no-rerun", "--no-figures"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 400
        rows = 0
        while rows < 2 * storage.CHUNK_ROWS:
            assert proc.poll() is None and time.monotonic() < deadline, "the run ended or never wrote two chunks"
            time.sleep(0.2)
            found = list(tmp_path.glob(f".{out.name}.partial-*/{SIGNALS_FILE}"))
            rows = storage.Reader(found[0]).rows if found else 0
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    [folder] = [p.parent for p in tmp_path.glob(f".{out.name}.partial-*/{SIGNALS_FILE}")]
    assert not (folder / "summary.json").exists()
    r = tm.load(folder)
    n = r.samples
    assert n >= rows and n % storage.CHUNK_ROWS == 0 and r.status == "interrupted" and "killed" in r.message
    dt = r.scenario.sim.dt
    assert r.value("t", -1) == pytest.approx((n - 1) * dt) and r.scenario.sim.duration == 600
    whole = tm.simulate(r.scenario.replace({"sim.duration": (n + 10) * dt}), "endob", seed=0)
    # the last row's forward differences need the row after it, which the file does not hold
    assert all(same_bits(r[k][:n - 1], whole[k][:n - 1]) for k in r.signals)
    assert same_bits(r["q_m"], whole["q_m"][:n])


# ------------------------------------------------------------------ metrics block by block
def test_metrics_block_by_block(monkeypatch):
    """Maxima, events, settling times, counts and per-cycle values are exact whatever the blocks; sums of
    squares differ by rounding only; one block of the whole run is numpy's reduction of the whole run."""
    sc = tm.preset("lift").replace({**NET, "sim.duration": 9.0, "operator.cycles": 2, "operator.t_turn": 2.5})
    r = tm.simulate(sc, "endob-applied", seed=0)
    whole = metrics.compute(r)
    t = r.t
    assert whole["s_e_max_m"] == float(np.max(r["s_e"])) and whole["lifts"] == len(metrics.lifts(t, r["s_e"])) >= 2
    after = t >= 1.0
    assert whole["e_P_rms_after_1s"] == float(np.sqrt(np.mean(r["e_P"][after] ** 2)))
    assert whole["tau_m_total_variation"] == float(np.abs(np.diff(r["tau_m"])).sum())
    monkeypatch.setattr(metrics, "BLOCK", 997)
    monkeypatch.setattr(network_metrics, "BLOCK", 997)
    small = metrics.compute(r)
    assert small.keys() == whole.keys()
    for k, v in whole.items():
        if "rms" in k or "total_variation" in k:
            assert small[k] == (None if v is None else pytest.approx(v, rel=1e-12)), k
        elif k == "cycles":
            assert [{a: b for a, b in c.items() if "rms" not in a} for c in small[k]] == \
                   [{a: b for a, b in c.items() if "rms" not in a} for c in v]
        else:
            assert small[k] == v, k


def _settle(t, e, bound, end):
    """The settling time as one numpy expression over the whole run (what _Settle computes block by block)."""
    span = t < end
    if not span.any():
        return None
    above = np.flatnonzero(np.abs(e[span]) >= bound)
    if above.size == 0:
        return float(t[0])
    return float(t[above[-1] + 1]) if above[-1] + 1 < span.sum() else None


def test_the_settling_time_block_by_block_is_the_whole_runs():
    rng = np.random.default_rng(4)
    t = np.arange(200) * 0.01
    for trial in range(300):
        e = np.where(rng.random(200) < rng.choice([0.0, 0.02, 0.3]), 1.0, 0.0)
        e[: rng.integers(0, 60)] = 1.0  # a start transient
        end = rng.choice([0.005, 0.5, 1.234, 1.99, 5.0])
        cuts = np.unique(np.r_[0, np.flatnonzero(e)[-1:] + 1, rng.integers(1, 200, 4), 200])  # a block ends at the last
        s = metrics._Settle(0.5, end)
        for a, b in zip(cuts[:-1], cuts[1:]):
            s.add(t[a:b], e[a:b])
        assert s.get() == _settle(t, e, 0.5, end), trial


def test_the_artifacts_read_a_stored_run_as_the_in_memory_one(tmp_path, monkeypatch):
    """Events, frame samples and recording rows of a stored run (block by block) are the in-memory run's; the
    figures' samples of a long run keep every curve's extremes."""
    from teleop_mj.outputs import figures, recording

    sc = tm.preset("lift").replace({**NET, "passivity.tdpa": True, "sim.duration": 2.0})
    mem = simulate(sc, "pp", seed=2)
    disk = simulate(sc, "pp", seed=2, stream=LogStream(tmp_path, chunk_rows=777))
    monkeypatch.setattr(storage, "CHUNK_ROWS", 999)  # Result.blocks' default: blocks cross the file's chunks
    assert recording.run_events(disk) == recording.run_events(mem) and recording.network_events(mem)
    times = np.linspace(-0.1, 2.5, 97)
    assert np.array_equal(disk.sample_at(times), mem.sample_at(times))
    idx = np.r_[0, 0, 5, 998, 999, 1000, 5000, 19999]
    part = disk.take(idx, ("t", "e_P", "rx_age_m"))
    assert all(same_bits(part[k], mem[k][idx]) for k in ("t", "e_P", "rx_age_m")) and list(part.signals) == ["t", "e_P", "rx_age_m"]
    monkeypatch.setattr(figures, "FULL", 1000)
    monkeypatch.setattr(figures, "ENVELOPE_BINS", 50)
    drawn = figures.drawable(disk)
    assert 100 < drawn.samples < 0.5 * mem.samples
    for k in ("e_P", "f_e", "tau_m", "d_F", "E_net"):
        assert drawn[k].max() == mem[k].max() and drawn[k].min() == mem[k].min()
    assert np.all(np.diff(drawn.t) > 0) and drawn.t[0] == mem.t[0] and drawn.t[-1] == mem.t[-1]


def test_the_recording_sent_piece_by_piece_is_the_same(tmp_path, monkeypatch):
    from teleop_mj.outputs import recording

    sc = tm.preset("lift").replace({**NET, "passivity.tdpa": True, "sim.duration": 0.5})
    disk = simulate(sc, "pp", seed=2, stream=LogStream(tmp_path, chunk_rows=777))
    recording.write_recording(disk, tmp_path / "whole.rrd", log_hz=2000.0, scene_hz=200.0)
    monkeypatch.setattr(recording, "PIECE", 37)
    recording.write_recording(disk, tmp_path / "pieces.rrd", log_hz=2000.0, scene_hz=200.0)
    for prefix in ("signals/", "network/"):
        whole, pieces = (recording.read_scalars(tmp_path / f, prefix) for f in ("whole.rrd", "pieces.rrd"))
        assert whole.keys() == pieces.keys() and len(whole) > 5
        for k in whole:
            assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(whole[k], pieces[k])) and len(whole[k][0]) == 1000, k
