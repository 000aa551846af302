"""channel.trace = FILE: a live session's per-packet lags replayed offline (teleop_mj.network.trace)."""

from __future__ import annotations

import numpy as np
import pytest

from teleop_mj import cli
from teleop_mj.engine import simulate
from teleop_mj.network.trace import Trace, save
from teleop_mj.scenario import preset

T = 1e-4
SHORT = preset("lift").replace({"sim.duration": 0.3})
N = 3000


def _same(a, b) -> bool:
    return set(a.signals) == set(b.signals) and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a.signals)


def test_a_constant_trace_is_the_constant_delay_bit_for_bit(tmp_path):
    path = tmp_path / "trace.npz"
    save(path, Trace(T, 1, np.full(N, 12, np.int32), np.full(N, 7, np.int32)))
    a = simulate(SHORT.replace({"channel.delay": 12 * T, "channel.delay_back": 7 * T}), "endob-applied")
    b = simulate(SHORT.replace({"channel.trace": str(path)}), "endob-applied")
    assert _same(a, b)
    assert b.channel["forward"]["delay_max_s"] == pytest.approx(12 * T)


@pytest.mark.parametrize("controller, tdpa", [("endob-applied", False), ("pp", True)])
def test_a_random_trace_runs_the_same_on_both_engines_and_realises_its_lags(tmp_path, controller, tdpa):
    rng = np.random.default_rng(5)
    fwd, back = rng.integers(0, 30, N).astype(np.int32), rng.integers(3, 9, N).astype(np.int32)
    fwd[rng.random(N) < 0.05] = -1
    path = tmp_path / "trace.npz"
    save(path, Trace(T, 1, fwd, back))
    sc = SHORT.replace({"channel.trace": str(path), "passivity.tdpa": tdpa})
    c = simulate(sc, controller)
    p = simulate(sc.replace({"sim.engine": "python"}), controller)
    assert c.engine["name"] == "compiled" and p.engine["name"] == "python" and _same(c, p)
    assert c.channel == p.channel
    assert c.channel["forward"]["lost"] == int((fwd < 0).sum())
    # every packet's delay is its lag: the arrivals the receiver saw are the trace's
    arrived = np.flatnonzero(c["arrived_s"] > 0)
    sent_at = np.rint(arrived - c["rx_age_s"][arrived] / T).astype(int)
    assert np.array_equal(arrived - sent_at, fwd[sent_at])


def test_a_trace_that_does_not_fit_the_run_is_refused_naming_the_fix(tmp_path, capsys):
    path = tmp_path / "trace.npz"
    save(path, Trace(1e-3, 1, np.zeros(100, np.int32), np.zeros(100, np.int32)))
    cases = [
        ([], "control period of 0.001 s, this run's is 0.0001 s: set sim.control_dt = 0.001"),
        (["--set", "sim.control_dt=0.001"], "holds 100 packets (0.1 s)"),
        (["--set", "sim.control_dt=0.001", "--set", "channel.rate_hz=500", "--duration", "0.1"],
         "set channel.rate_hz = 1000"),
        (["--set", "sim.control_dt=0.001", "--set", "channel.delay=0.01", "--duration", "0.1"],
         "set those keys to 0"),
    ]
    for extra, says in cases:
        out = tmp_path / "run"
        code = cli.main(["run", "--controller", "endob-applied", "--no-video", "--no-figures", "--no-rerun", "--quiet",
                         "--set", f"channel.trace={path}", "--out", str(out), *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and says in err[0], (extra, err)
        assert not out.exists()
    (tmp_path / "other.npz").write_bytes(b"no npz")
    code = cli.main(["run", "--set", f"channel.trace={tmp_path / 'other.npz'}", "--quiet", "--no-video",
                     "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "cannot be read" in err[0]
