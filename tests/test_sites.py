"""The paper's controller split across two sites: a wire reproduces the centralised run bit for bit."""

import numpy as np
import pytest

from teleop_mj.control.registry import build
from teleop_mj.control.sites import TwoSites
from teleop_mj.result import SIGNALS
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

SHORT = preset("lift").replace({"sim.duration": 0.5})


def _split(name, scenario, seed=0):
    """The two-site controller even on a wire (build() picks the centralised one there)."""
    c = build(name, scenario.replace({"channel.jitter": 1e-9}), l_m=0.5, l_s=0.5, dt=1e-4, seed=seed)
    assert isinstance(c, TwoSites)
    c.forward.jitter = c.backward.jitter = 0.0  # back to a wire, still two sites
    return c


@pytest.mark.parametrize("name", ["endob", "ndob", "baseline"])
def test_split_on_a_wire_is_the_centralised_run_bit_for_bit(name):
    a = simulate(SHORT, name)
    b = simulate(SHORT, _split(name, SHORT))
    for s in SIGNALS:
        assert np.array_equal(a[s], b[s]), s


@pytest.mark.parametrize("name, method", [("endob-applied", "endob"), ("ndob-applied", "ndob")])
@pytest.mark.parametrize("extra", [{}, {"sensors.f_noise": 0.01, "sensors.q_noise": 1e-7},
                                   {"nominal.kinematics": "sine", "teleop.tau_max": 60.0}])
def test_causal_split_on_a_wire_is_the_centralised_run_bit_for_bit(name, method, extra):
    """Always two sites (a wire included), its observers' update deferred a step: still the centralised bits,
    through clipped torques (tau_max 60 N m) and the sine kinematics too."""
    sc = SHORT.replace(extra)
    a, b = simulate(sc, method, seed=3), simulate(sc.replace({"sim.engine": "python"}), name, seed=3)
    assert b.network and "tau_s_rx" in b.network and "tau_m_rx" in b.network
    if "teleop.tau_max" in extra:
        assert a["saturated"].any()
    for s in SIGNALS:
        assert np.array_equal(a[s], b[s]), s


def test_causal_split_pairs_the_remote_state_with_its_applied_torque():
    """Each packet carries the torque its site applied the step before; the master's observer, deferred one
    step, is fed exactly the slave's torque of the reading it paired with (a constant 1 ms delay)."""
    sc = SHORT.replace({"channel.delay": 1e-3})
    r = simulate(sc, "endob-applied")
    D = 10  # 1 ms at 10 kHz
    held = np.isfinite(r["tau_s_rx"])
    assert not held[:D].any() and held[D:].all()
    # tau_s_rx at step j is the slave's applied torque of step j - D - 1 (0 in the first packet: none yet)
    assert r["tau_s_rx"][D] == 0.0 and np.array_equal(r["tau_s_rx"][D + 1:], r["tau_s"][:-D - 1])
    assert np.array_equal(r["tau_m_rx"][D + 1:], r["tau_m"][:-D - 1])


def test_causal_split_tracks_the_disturbance_under_delay_where_the_old_split_does_not():
    """At 1 ms one way the old split's observers, fed torques the other site never applied, drift to
    d_P_hat errors of several m/s^2 (true d_P ~0.4 RMS); the causal split's stay near the true d_P."""
    sc = preset("lift").replace({"sim.duration": 1.0, "channel.delay": 1e-3})
    err = {}
    for name in ("endob", "endob-applied"):
        r = simulate(sc, name)
        assert r.status == "ok"
        err[name] = float(np.sqrt(np.mean((r["d_P_hat"] - r["d_P"]) ** 2)))
    assert err["endob-applied"] < 0.2 and err["endob"] > 10 * err["endob-applied"], err


def test_causal_split_over_jitter_and_loss_repeats_for_a_seed():
    sc = SHORT.replace({"channel.delay": 2e-3, "channel.jitter": 2e-3, "channel.loss": 0.1})
    a, b, c = (simulate(sc, "endob-applied", seed=s) for s in (4, 4, 5))
    assert a.status == "ok"
    for s in (*SIGNALS, "tau_s_rx", "tau_m_rx"):
        assert np.array_equal(a[s], b[s], equal_nan=True), s
    assert not np.array_equal(a["tau_m"], c["tau_m"])


@pytest.mark.parametrize("name, extra", [
    ("endob-applied", {"channel.delay": 1e-3, "channel.delay_back": 1.3e-3, "teleop.tau_max": 60.0}),
    ("ndob-applied", {"channel.delay": 2e-3, "sensors.f_noise": 0.5, "sim.control_every": 2}),
    ("endob-applied", {"nominal.kinematics": "sine"}),  # on a wire: two sites all the same
])
def test_causal_split_on_the_compiled_engine_is_the_python_engine_bit_for_bit(name, extra):
    sc = SHORT.replace(extra)
    rc, rp = (simulate(sc.replace({"sim.engine": e}), name, seed=3) for e in ("compiled", "python"))
    assert rc.engine["name"] == "compiled" and rp.engine["name"] == "python"
    assert rc.status == rp.status == "ok" and rc.network == rp.network and "tau_s_rx" in rc.network
    for s in rp.signals:
        assert np.array_equal(rc.signals[s], rp.signals[s], equal_nan=True), s
    assert rc.channel == rp.channel


def test_causal_split_over_any_channel_runs_compiled():
    from teleop_mj.engine.compiled import uncovered

    for ch in ({"channel.delay": 1e-3, "channel.jitter": 1e-3}, {"channel.loss": 0.1}, {"channel.rate_hz": 5000.0}):
        assert uncovered(SHORT.replace(ch), "endob-applied", None) == "", ch
    assert uncovered(SHORT, "endob-applied", None) == ""
    # a decimated log too: the kernels count applied torques' saturation (tests/test_engine.py's bit identity)
    assert uncovered(SHORT.replace({"sim.log_every": 2}), "endob-applied", None) == ""


def test_split_with_sensor_noise_on_a_wire_is_bit_identical():
    sc = SHORT.replace({"sensors.f_noise": 0.01, "sensors.q_noise": 1e-7})
    a, b = simulate(sc, "endob", seed=3), simulate(sc, _split("endob", sc, seed=3), seed=3)
    for s in SIGNALS:
        assert np.array_equal(a[s], b[s]), s


def test_jittered_lossy_runs_repeat_for_a_seed_and_differ_for_another():
    sc = SHORT.replace({"channel.delay": 2e-3, "channel.jitter": 2e-3, "channel.loss": 0.1})
    a, b, c = (simulate(sc, "endob", seed=s) for s in (4, 4, 5))
    for s in SIGNALS:
        assert np.array_equal(a[s], b[s]), s
    assert not np.array_equal(a["tau_m"], c["tau_m"])


def test_a_delay_reaches_the_remote_site_late():
    """With 5 ms one way, the slave half's view of the master is the master's reading 50 steps before."""
    sc = SHORT.replace({"channel.delay": 5e-3})
    c = build("endob", sc, l_m=0.5, l_s=0.5, dt=1e-4)
    r = simulate(sc, c)
    assert r.status == "ok"
    assert c.slave.law.e_P != c.master.law.e_P  # each site's error mixes its own now with the other's then
    assert c.forward.stats()["delay_max_s"] == pytest.approx(5e-3)


@pytest.mark.parametrize("name", ["endob", "endob-applied"])
def test_tdpa_is_refused_for_the_papers_method(name):
    with pytest.raises(ValueError, match=f"passivity.tdpa = true with controller '{name}'"):
        build(name, SHORT.replace({"passivity.tdpa": True}), l_m=0.5, l_s=0.5, dt=1e-4)


@pytest.mark.parametrize("rate, ok", [(100.0, True), (10.0, True), (10_000.0, True), (300.0, False), (20_000.0, False),
                                      (2.2e-313, False)])  # subnormal: control_hz / rate overflows (hypothesis found it)
def test_packet_rate_must_divide_the_control_rate(rate, ok):
    if ok:
        assert preset("lift").replace({"channel.rate_hz": rate}).channel.rate_hz == rate
    else:
        with pytest.raises(ValueError, match=r"channel.rate_hz = .* does not divide the control rate 10000 Hz"):
            preset("lift").replace({"channel.rate_hz": rate})


def test_a_lower_packet_rate_sends_every_nth_step():
    sc = SHORT.replace({"channel.rate_hz": 100.0})
    c = build("endob", sc, l_m=0.5, l_s=0.5, dt=1e-4)
    simulate(sc, c)
    assert c.forward.every == 100 and c.forward.sent == 50


def test_a_two_site_run_logs_the_network_and_summarises_the_channel(tmp_path):
    from teleop_mj.result import Result
    from teleop_mj.runner import summarize, write_run

    sc = SHORT.replace({"channel.delay": 3e-3, "channel.loss": 0.2})
    r = simulate(sc, "endob", seed=2)
    for name in ("rx_age_m", "rx_age_s", "arrived_m", "lost_ms", "q_s_rx", "f_e_rx", "q_m_rx", "f_h_rx"):
        assert name in r.network and r[name].shape == r.t.shape
    # the master holds the slave's reading of 3 ms (30 steps) ago, or older after a loss
    held = np.isfinite(r["q_s_rx"])
    assert np.all(r["rx_age_m"][held] >= 3e-3 - 1e-12) and not held[:30].any() and held[30:].all()
    fresh = held & (r["rx_age_m"] < 3e-3 + 1e-9)
    assert fresh.sum() > 1000 and np.array_equal(r["q_s_rx"][fresh], r["q_s"][np.flatnonzero(fresh) - 30])
    s = summarize(r, command="test")
    assert s["channel"]["forward"]["lost_fraction"] == pytest.approx(0.2, abs=0.03)
    assert s["channel"]["forward"]["delay_max_s"] >= 3e-3 and s["metrics"]["lost_ms"] > 0
    write_run(tmp_path, r, command="test")
    back = Result.load(tmp_path)
    assert back.network == r.network and np.array_equal(back["q_s_rx"], r["q_s_rx"], equal_nan=True)


def test_a_wire_run_has_no_network_signals():
    r = simulate(SHORT, "endob")
    assert r.network == () and "rx_age_m" not in r.signals
