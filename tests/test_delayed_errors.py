"""Issue 22, item 1 and the two-port energy: the delayed errors e_P_D, e_F_D, the floor |ds_m/dt| T_fwd, and
E_2port in every run (teleop_mj.metrics)."""

from types import SimpleNamespace

import numpy as np
import pytest

from teleop_mj import metrics
from teleop_mj.engine import simulate
from teleop_mj.scenario import preset

DT = 1e-3
ALPHA, BETA = 0.2, 0.04


class Sig(SimpleNamespace):
    """A Result's look: signals by name, t, scenario."""

    def __getitem__(self, k):
        return self.signals[k]


def delayed_teleoperator(n_fwd: int, n_bwd: int, network: bool = True) -> Sig:
    """A slave that tracks the master exactly n_fwd samples late, a hand force that matches the body's n_bwd
    samples late: the delayed errors are 0, the undelayed ones are not."""
    t = np.arange(400) * DT
    s_m = 0.01 * np.sin(7 * t)
    f_e = 50 + 10 * np.cos(5 * t)
    s_s = np.concatenate((np.zeros(n_fwd), s_m[: t.size - n_fwd])) / ALPHA
    f_h = -BETA * np.concatenate((np.zeros(n_bwd), f_e[: t.size - n_bwd]))
    sig = {"t": t, "s_m": s_m, "s_s": s_s, "f_h": f_h, "f_e": f_e}
    if network:
        age_s, age_m = np.full(t.size, n_fwd * DT), np.full(t.size, n_bwd * DT)
        age_s[:n_fwd], age_m[:n_bwd] = np.nan, np.nan  # nothing held before the first packet
        sig.update(rx_age_s=age_s, rx_age_m=age_m)
    return Sig(t=t, signals=sig, scenario=SimpleNamespace(teleop=SimpleNamespace(alpha=ALPHA, beta=BETA)))


def test_delayed_errors_are_zero_for_a_teleoperator_that_tracks_the_delayed_master():
    r = delayed_teleoperator(3, 7)  # asymmetric: a swap of the two delays shows
    d = metrics.delayed(r)
    ok = np.isfinite(d["e_P_D"]) & np.isfinite(d["e_F_D"])
    assert ok.sum() == 400 - 7 and np.isnan(d["e_P_D"][:3]).all() and np.isnan(d["e_F_D"][:7]).all()
    np.testing.assert_allclose(d["e_P_D"][ok], 0.0, atol=1e-15)
    np.testing.assert_allclose(d["e_F_D"][ok], 0.0, atol=1e-12)
    e_P = r["s_m"] - ALPHA * r["s_s"]
    assert np.abs(e_P[ok]).max() > 1e-4  # the undelayed error is not 0
    # the floor |ds_m/dt| T_fwd is e_P here, to first order in T_fwd
    np.testing.assert_allclose(d["e_P_floor"][ok], np.abs(e_P[ok]), atol=5e-6)  # + s_m'' T^2 / 2


def test_a_centralised_run_has_delayed_errors_equal_to_its_errors():
    r = delayed_teleoperator(0, 0, network=False)
    r.signals["s_s"] = r["s_s"] * 1.01
    d = metrics.delayed(r)
    np.testing.assert_array_equal(d["e_P_D"], r["s_m"] - ALPHA * r["s_s"])
    np.testing.assert_array_equal(d["e_F_D"], r["f_h"] + BETA * r["f_e"])
    assert not d["e_P_floor"].any()


@pytest.fixture(scope="module")
def split_run():
    return simulate(preset("lift").replace({"sim.duration": 0.6, "channel.delay": 0.002,
                                            "channel.delay_back": 0.001}), "endob-applied", seed=1)


def test_every_run_reports_the_delayed_errors_and_the_two_port_energy(split_run):
    m = split_run.metrics()
    for w in ("after_1s", "steady", "lifted"):
        for k in ("e_P_D", "e_F_D", "e_P_floor"):
            assert f"{k}_rms_{w}" in m and f"{k}_max_{w}" in m
    d = metrics.delayed(split_run)
    i = 400  # a sample well after the first packets: the slave held the master's data of 2 steps ago
    T = split_run.control_dt
    assert split_run["rx_age_s"][i] == pytest.approx(0.002) and split_run["rx_age_m"][i] == pytest.approx(0.001)
    assert d["e_P_D"][i] == split_run["s_m"][i - round(0.002 / T)] - split_run.scenario.teleop.alpha * split_run["s_s"][i]
    E = split_run["E_2port"]
    assert E.shape == split_run.t.shape and E[0] == 0.0
    np.testing.assert_array_equal(E, metrics.two_port_energy(split_run))
    assert m["E_2port_min_J"] == E.min() and m["E_2port_final_J"] == E[-1]


def test_the_two_port_energy_counts_what_the_teleoperator_generates():
    s_s = np.linspace(0.0, 0.01, 11)
    f_e = np.full(11, 800.0)
    E = metrics.two_port_trace(-BETA * f_e, ALPHA * s_s, f_e, s_s, ALPHA, BETA)
    np.testing.assert_allclose(E, 0.0, atol=1e-15)
    E = metrics.two_port_trace(-BETA * f_e, ALPHA * s_s, 2 * f_e, s_s, ALPHA, BETA)
    assert E[-1] == pytest.approx(-32.0 * 0.002, rel=1e-12) and np.all(np.diff(E) < 0)


def test_a_result_saved_without_E_2port_gets_it_derived_on_load(split_run, tmp_path):
    import teleop_mj as tm
    from teleop_mj.result import SIGNALS_FILE, Result

    tm.save(split_run, tmp_path / "r")
    (tmp_path / "r" / SIGNALS_FILE).unlink()
    ts = tmp_path / "r" / "timeseries.npz"
    split_run.save_npz(ts)
    with np.load(ts) as npz:
        old = {k: npz[k] for k in npz.files if k != "E_2port"}
    np.savez(ts, **old)  # an older folder, saved before E_2port was a signal
    back = Result.load(tmp_path / "r")
    np.testing.assert_array_equal(back["E_2port"], split_run["E_2port"])
