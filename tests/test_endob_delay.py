"""endob-delay (docs/endob_delay.md): one servo per site on the delayed errors e_P_D, e_F_D; both engines give the
same bits; the loop both targets define is unstable from 2.7 ms one way, and the damped variant holds it."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from teleop_mj.engine import simulate
from teleop_mj.metrics import E_F_BOUND, E_P_BOUND
from teleop_mj.scenario import preset

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("endob_delay_script", ROOT / "scripts" / "endob_delay.py")
script = importlib.util.module_from_spec(spec)
spec.loader.exec_module(script)
DAMPED, BAND = "teleop_mj.control.endob_delay:damped", "teleop_mj.control.endob_delay:band_damped"


def run(delay, duration=1.0, controller="endob-delay", **over):
    return simulate(preset("lift").replace({"channel.delay": delay, "sim.duration": duration, **over}), controller)


@pytest.mark.parametrize("name", ["endob-delay", DAMPED, BAND])
def test_both_engines_give_the_same_bits(name):
    over = {"channel.delay": 0.001, "sim.duration": 0.3}
    rc = simulate(preset("lift").replace(over), name)
    rp = simulate(preset("lift").replace({**over, "sim.engine": "python"}), name)
    assert rc.engine["name"] == "compiled" and rp.engine["name"] == "python" and rc.status == rp.status == "ok"
    assert set(rc.signals) == set(rp.signals) and {"e_P_D_s", "e_F_D_m", "a_m_rx"} <= set(rc.signals)
    assert [k for k in rc.signals if not np.array_equal(rc.signals[k], rp.signals[k], equal_nan=True)] == []
    assert np.abs(rc.signals["tau_s"]).max() > 1.0 and np.abs(rc.signals["tau_m"]).max() > 1.0


@pytest.mark.parametrize("delay", [0.0, 0.001])
def test_each_site_drives_its_delayed_error_below_the_papers_bounds(delay):
    """From 0.5 s to 1 s (both contacts closed, the operator pressing): the delayed errors, computed from the
    signals with the realised ages, are below the paper's bounds; the sites' own logged e_P_D and e_F_D are the
    same numbers; over a delay, the current e_P is not (the slave tracks where the master was, not where it is)."""
    r = run(delay)
    s, w = r.signals, r.t >= 0.5
    e = script.delayed_errors(r)
    assert np.all(s["contact_h"][w] > 0) and np.all(s["contact_e"][w] > 0) and not s["saturated"][w].any()
    assert script.rms(e["e_P_D"], w) < E_P_BOUND and script.rms(e["e_F_D"], w) < E_F_BOUND
    assert np.allclose(s["e_P_D_s"][w], e["e_P_D"][w], rtol=0, atol=1e-15)
    assert np.allclose(s["e_F_D_m"][w], e["e_F_D"][w], rtol=0, atol=1e-12)  # the master's own, B = 0
    assert np.array_equal(s["rx_age_s"][w], np.full(w.sum(), delay)) or delay == 0.0
    if delay:
        # e_P is bounded below by about |ds_m/dt| T: the physical floor, three orders above e_P_D
        assert script.rms(s["e_P"], w) > 0.5 * script.rms(e["floor_P"], w) > 1e3 * script.rms(e["e_P_D"], w)
    else:  # on a wire the delayed errors are the paper's own
        assert np.array_equal(e["e_P_D"], s["e_P"]) and script.rms(s["e_P"], w) < E_P_BOUND


def test_the_ideal_loop_is_stable_up_to_26_steps_one_way_and_not_from_27():
    """The loop that e_P_D = e_F_D = 0 defines (the controller cannot change it): its least stable mode."""
    sc = preset("lift")
    assert script.growth(sc, 0.0026)[0] < 0 < script.growth(sc, 0.0027)[0]
    g, f = script.growth(sc, 0.01)
    assert g > 20 and 10 < f < 13
    assert script.growth(sc, 0.01, B=100.0)[0] < 0 and script.growth(sc, 0.01, B=100.0, band=(1, 8.0, 0.5))[0] < 0


def band(r, w, lo=8.0, hi=15.0):
    """(peak frequency [Hz], amplitude [N] of the largest sine) of f_h in [lo, hi] Hz over the window w."""
    x = r.signals["f_h"][w] - r.signals["f_h"][w].mean()
    win = np.hanning(x.size)
    spec_ = np.abs(np.fft.rfft(x * win)) * 2 / win.sum()
    f = np.fft.rfftfreq(x.size, r.sample_dt)
    k = np.flatnonzero((f >= lo) & (f <= hi))
    return f[k[np.argmax(spec_[k])]], spec_[k].max()


def test_at_10_ms_the_servos_oscillate_as_the_ideal_loop_predicts_and_the_damper_holds_them():
    r, rd = run(0.01), run(0.01, controller=DAMPED)
    w = r.t >= 0.5
    peak, amp = band(r, w)
    assert 10 < peak < 13 and amp > 1.0, (peak, amp)
    assert band(rd, w)[1] < 0.01 * amp
    e = script.delayed_errors(rd)
    assert script.rms(e["e_P_D"], w) < E_P_BOUND
    # the damper's price: e_F_D is B ds_m, far above the bound
    v = np.gradient(rd.signals["s_m"], rd.sample_dt)
    assert script.rms(e["e_F_D"], w) == pytest.approx(100.0 * script.rms(v, w), rel=0.05)


@pytest.mark.parametrize("kicked", ["master", "slave"])
def test_a_change_at_one_site_reaches_the_other_no_sooner_than_the_delay(kicked):
    """Causality: an extra torque at one site from t0 on leaves the other site's torque bit for bit as it was
    until t0 + T (that site's data of t0 arrives T later), and changes it afterwards."""
    from teleop_mj.control import endob_delay
    from teleop_mj.control.form import CompiledHalf
    from teleop_mj.control.registry import two_sites
    from teleop_mj.physics.geometry import L_M, L_S

    t0, T = 0.02, 0.001
    sc = preset("lift").replace({"channel.delay": T, "sim.duration": 0.05, "sim.engine": "python"})
    dt = sc.sim.steps_per_control * sc.sim.dt

    class Kicked(CompiledHalf):
        def step(self, local, remote):
            return super().step(local, remote) + (1.0 if local.t >= t0 - 1e-12 else 0.0)

    def run_(kick):
        m, s = endob_delay.halves(sc, l_m=L_M, l_s=L_S, dt=dt)
        if kick:
            (m if kicked == "master" else s).__class__ = Kicked
        return simulate(sc, two_sites(m, s, sc, name="endob-delay", dt=dt, seed=0))

    a, b = run_(False), run_(True)
    other = "tau_s" if kicked == "master" else "tau_m"
    differs = np.flatnonzero(a.signals[other] != b.signals[other])
    assert differs.size and a.t[differs[0]] >= t0 + T - 1e-9, a.t[differs[0]] if differs.size else None
    assert a.t[differs[0]] <= t0 + T + 2 * dt + 1e-9  # and it does arrive
