"""Issue 15, items 5 and 6: TDPA keeps its energy bound or says it did not; metrics count what was applied."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from teleop_mj import health, metrics
from teleop_mj.cli import main
from teleop_mj.control.sites import LocalReading, PaperSite
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

LIFT = preset("lift")


def tdpa_run(name, delay, duration, **over):
    r = simulate(LIFT.replace({"sim.duration": duration, "channel.delay": delay, "passivity.tdpa": True, **over}), name)
    m = metrics.compute(r)
    return r, m, health.check(r, m)


def passivity_warning(warnings):
    return [w for w in warnings if w.startswith("passivity was not guaranteed")]


@pytest.mark.parametrize("name, delay, duration", [("pp", 0.5, 1.5), ("pf", 0.05, 1.5)])
def test_uncapped_tdpa_keeps_min_E_net_within_one_period(name, delay, duration):
    """The defaults have no cap: every deficit is dissipated in the step after it appears, so the observers'
    balance never falls below minus one control period's port energy, and no warning is given."""
    r, m, warnings = tdpa_run(name, delay, duration)
    assert r.status == "ok"
    assert m["tdpa_active_fraction_m"] > 0 or m["tdpa_active_fraction_s"] > 0  # TDPA did act
    assert m["E_step_max_J"] > 0
    assert m["E_net_min_J"] >= -m["E_step_max_J"]
    assert m["tdpa_capped_fraction_m"] == m["tdpa_capped_fraction_s"] == 0.0
    assert passivity_warning(warnings) == []


def test_a_cap_that_binds_is_counted_and_warned():
    """The old caps (a = m_tip / T, dv_max = 0.05 m/s) on pp at 0.5 s: the deficit outgrows them."""
    r, m, warnings = tdpa_run("pp", 0.5, 1.5, **{"passivity.a_max": 1.0, "coupling.dv_max": 0.05})
    assert r.status == "ok"
    assert m["tdpa_capped_fraction_m"] > 0.05 and m["tdpa_capped_fraction_s"] > 0.05
    assert m["E_net_min_J"] < -10 * m["E_step_max_J"]  # the promise broken, as issue 15 found
    assert np.mean(r["capped_m"]) == pytest.approx(m["tdpa_capped_fraction_m"])
    (w,) = passivity_warning(warnings)
    assert f"{m['tdpa_capped_fraction_m']:.1%} (master)" in w and f"{m['E_net_min_J']:.3g} J" in w


def test_a_tiny_cap_warns_even_when_E_net_stays_small(tmp_path, capsys):
    """dv_max = 1e-6 m/s at the pf slave: the cap binds; summary.json and stderr carry the warning."""
    out = tmp_path / "r"
    code = main(["run", "--controller", "pf", "--out", str(out), "--no-video", "--no-rerun", "--no-figures",
                 "--set", "sim.duration=0.6", "--set", "channel.delay=0.05", "--set", "passivity.tdpa=true",
                 "--set", "coupling.dv_max=1e-6"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["tdpa_capped_fraction_s"] > 0
    assert passivity_warning(summary["warnings"])
    assert "passivity was not guaranteed" in capsys.readouterr().err


def test_drift_compensation_returns_the_command_to_the_master():
    """pp at 50 ms one way: TDPA's yields leave the slave's command off the master's position (drift_s); with
    passivity.drift_comp the surplus energy pulls it back, and the balance still holds."""
    off, m_off, _ = tdpa_run("pp", 0.05, 2.0)
    on, m_on, w_on = tdpa_run("pp", 0.05, 2.0, **{"passivity.drift_comp": True})
    assert on.status == off.status == "ok"
    drift_off, drift_on = np.abs(off["drift_s"]), np.abs(on["drift_s"])
    assert drift_off[-1] > 1e-3
    # it may spend only the surplus (W > 0), which a controller dissipating just the deficit leaves small
    assert drift_on[-1] < 0.9 * drift_off[-1] and np.sqrt(np.mean(drift_on**2)) < np.sqrt(np.mean(drift_off**2))
    assert m_on["E_net_min_J"] >= -m_on["E_step_max_J"] and passivity_warning(w_on) == []


def test_drift_compensation_is_refused_where_there_is_no_drift(tmp_path, capsys):
    code = main(["run", "--controller", "4ch", "--out", str(tmp_path / "r"), "--set", "passivity.tdpa=true",
                 "--set", "passivity.drift_comp=true", "--set", "sim.duration=0.01"])
    assert code == 2
    assert "passivity.drift_comp = true with controller '4ch'" in capsys.readouterr().err


# ---------------------------------------------------------------- a user's site halves

PLUGIN = '''
class Master:
    side, PAYLOAD = "master", ("x",)
    def reset(self): pass
    def send(self, local): return (local.q,)
    def step(self, local, remote, *pc): return 0.0

class Slave:
    side, PAYLOAD = "slave", ("y",)
    def reset(self): pass
    def send(self, local): return (local.q,)
    def step(self, local, remote, *pc): return 0.0

class PortMaster(Master):
    PORT_KIND = "impedance"
    def port(self, local, remote): return (1.0, 0.5 * local.dq)

class PortSlave(Slave):
    PORT_KIND = "admittance"
    def port(self, local, remote): return (1.0, -0.5 * local.dq)

def plain(scenario, *, l_m, l_s, dt): return Master(), Slave()
def ported(scenario, *, l_m, l_s, dt): return PortMaster(), PortSlave()
'''


def test_tdpa_on_a_plugin_without_a_power_port_is_refused(tmp_path, capsys):
    f = tmp_path / "halves.py"
    f.write_text(PLUGIN)
    code = main(["run", "--controller", f"{f}:plain", "--out", str(tmp_path / "r"), "--set", "passivity.tdpa=true",
                 "--set", "sim.duration=0.01", "--set", "channel.delay=0.001"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert any("passivity.tdpa = true" in e and "declares no power port" in e for e in err)
    assert not (tmp_path / "r").exists()


def test_tdpa_runs_on_a_plugin_that_declares_its_port(tmp_path):
    f = tmp_path / "halves.py"
    f.write_text(PLUGIN)
    out = tmp_path / "r"
    code = main(["run", "--controller", f"{f}:ported", "--out", str(out), "--no-video", "--no-rerun", "--no-figures",
                 "--set", "passivity.tdpa=true", "--set", "sim.duration=0.05", "--set", "channel.delay=0.002"])
    assert code in (0, 4)  # the halves apply no torque: what matters is that TDPA ran
    ts = np.load(out / "timeseries.npz")
    assert {"E_in_m", "E_out_s", "damping_m", "capped_s", "E_net"} <= set(ts.files)
    assert ts["E_in_m"][-1] > 0 or ts["E_in_s"][-1] > 0


# ---------------------------------------------------------------- metrics


class FakeLaw:
    """Computes (100, -700) N m and clips the slave's row: only the slave site applies a clipped torque."""

    tau_max, saturated = 500.0, 0.0

    def reset(self):
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = 0.0

    def step(self, m):
        self.saturated = 1.0
        return 100.0, -500.0


def test_a_site_counts_only_the_torque_it_applies():
    master, slave = PaperSite("master", FakeLaw()), PaperSite("slave", FakeLaw())
    assert master.step(LocalReading(), None) == 100.0 and master.saturated == 0.0
    assert slave.step(LocalReading(), None) == -500.0 and slave.saturated == 1.0


def test_saturated_fraction_counts_applied_torques_at_1ms():
    """Issue 15's case: endob at 1 ms one way. The logged flag is 1 exactly where an applied torque sits at
    the limit (each site clips only its own row), and saturated_fraction is its mean."""
    sc = LIFT.replace({"sim.duration": 0.3, "channel.delay": 0.001, "sim.engine": "python"})
    r = simulate(sc, "endob")
    lim = sc.teleop.tau_max
    at_limit = (np.abs(r["tau_m"]) >= lim) | (np.abs(r["tau_s"]) >= lim)
    assert at_limit.any() and not at_limit.all()
    assert np.array_equal(r["saturated"] > 0, at_limit)
    assert metrics.compute(r)["saturated_fraction"] == pytest.approx(at_limit.mean())


class Fake(SimpleNamespace):
    """The part of a Result that teleop_mj.metrics reads."""

    def __getitem__(self, name):
        return self.signals[name]


def fake_result(t, s_e):
    zeros = np.zeros(t.size)
    base = {name: zeros for name in ("e_P", "e_P_tip", "e_F", "d_P", "d_P_hat", "d_F", "d_F_hat", "contact_h",
                                     "contact_e", "f_e", "f_h", "tau_m", "tau_s", "saturated")}
    return Fake(t=t, signals={"t": t, "s_e": s_e, **base}, scenario=LIFT.replace({"sim.duration": float(t[-1])}),
                sample_dt=float(t[1] - t[0]), loop_stats={}, network=())


def test_every_hop_is_listed():
    t = np.arange(0, 10, 0.01)
    s_e = np.zeros_like(t)
    for a, b in ((1.0, 2.0), (3.0, 3.5), (9.0, 10.1)):  # three hops, the last one still up at the end
        s_e[(t >= a) & (t < b)] = 0.05
    r = fake_result(t, s_e)
    m = metrics.compute(r)
    assert m["lifts"] == 3 == len(m["lift_offs_s"]) == len(m["touch_downs_s"])
    assert m["lift_offs_s"] == pytest.approx([1.0, 3.0, 9.0])
    assert m["touch_downs_s"][:2] == pytest.approx([2.0, 3.5]) and m["touch_downs_s"][2] is None
    assert (m["lift_off_s"], m["touch_down_s"]) == (m["lift_offs_s"][0], m["touch_downs_s"][0])


def test_estimates_a_controller_cannot_have_read_n_a():
    short = LIFT.replace({"sim.duration": 0.3})
    base, endob = metrics.compute(simulate(short, "baseline")), metrics.compute(simulate(short, "endob"))
    keys = [k for k in base if k.startswith(("d_P_est_rms_", "d_F_est_rms_"))]
    assert keys and all(base[k] is None for k in keys)
    # a 0.3 s run has no t >= 1 s window, so neither has the steady one (inside it)
    assert endob["d_P_est_rms_after_1s"] is None and endob["d_P_est_rms_steady"] is None
    e = metrics.compute(simulate(short.replace({"sim.duration": 1.2}), "endob"))
    assert e["d_P_est_rms_after_1s"] > 0  # there is a window now, and the observer's estimate is not exact


def test_cap_fractions_are_n_a_with_tdpa_off():
    r = simulate(LIFT.replace({"sim.duration": 0.05, "channel.delay": 0.002}), "pf")
    m = metrics.compute(r)
    assert m["tdpa_capped_fraction_m"] is None and m["tdpa_capped_fraction_s"] is None
    assert "E_net_min_J" in m and passivity_warning(health.check(r, m)) == []
