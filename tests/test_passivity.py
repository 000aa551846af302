"""TDPA: passivity observer + controller on synthetic ports (closed forms), the wrapper, and the whole rig."""

import numpy as np
import pytest

from teleop_mj.control.architectures import make_sites
from teleop_mj.params import Coupling
from teleop_mj.control.sites import LocalReading, TwoSites
from teleop_mj.network.channel import Link
from teleop_mj.network.passivity import TDPA, PassivityPort, split
from teleop_mj.params import Nominal
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

T = 1e-3


def test_observer_idle_while_the_other_side_supplies_enough():
    """Output at 2 W, the other side reports 3 W of input (this step's included): W grows by 1 W x T a step,
    this step's output counted; nothing acts."""
    port = PassivityPort("impedance", period=T)
    for k in range(100):
        a = port.step(0.0, 2.0, -2.0, 1.0, E_in_there=3.0 * (k + 1) * T)
        assert a == 0.0
        assert port.W == pytest.approx((k + 1) * T)
    assert port.E_out == pytest.approx(200 * T)


@pytest.mark.parametrize("v", [0.5, -2.0])
def test_impedance_controller_dissipates_exactly_the_deficit(v):
    """Constant output p = 4 W into a side that supplies nothing: the observer counts the current sample before
    the controller acts (Hannaford-Ryu), so from the first step on each step's damping a = p / v^2 dissipates
    that step's output exactly and W after the controller stays 0."""
    p = 4.0
    port = PassivityPort("impedance", period=T)
    damping, W = [], []
    for _ in range(50):
        damping.append(port.step(0.0, p, -p / v, v, 0.0))
        W.append(port.W)
    assert damping == pytest.approx([p / v**2] * 50, rel=1e-9)
    assert W == pytest.approx([0.0] * 50, abs=1e-15)
    assert port.E_pc == pytest.approx(50 * p * T)
    assert port.E_out == pytest.approx(50 * p * T)


def test_damping_limit_leaves_the_rest_of_the_deficit():
    """With a <= a_max < p / v^2 the controller dissipates a_max v^2 T a step; W falls by (p - a_max v^2) T."""
    p, v, a_max = 4.0, 1.0, 1.5
    port = PassivityPort("impedance", period=T, a_max=a_max)
    for k in range(20):
        port.step(0.0, p, -p, v, 0.0)
    # after step k = 19: E_out = 20 p T, E_pc = 20 a_max T
    assert port.W == pytest.approx(-(20 * p - 20 * a_max) * T)
    assert port.damping == a_max


def test_admittance_controller_acts_on_the_force():
    """Admittance type: v <- v + c F with c = -W / (T F^2), capped so |c F| <= dv_max."""
    p, F = 4.0, 8.0
    port = PassivityPort("admittance", period=T)
    assert port.step(0.0, p, F, -p / F, 0.0) == pytest.approx(p / F**2)  # this step's output, this step
    assert port.step(0.0, p, F, -p / F, 0.0) == pytest.approx(p / F**2)
    capped = PassivityPort("admittance", period=T, dv_max=0.1)
    assert capped.step(0.0, p, F, -p / F, 0.0) == pytest.approx(0.1 / F)


def test_no_velocity_no_damping():
    port = PassivityPort("impedance", period=T)
    port.step(0.0, 1.0, 1.0, 0.0, 0.0)
    assert port.step(0.0, 0.0, 1.0, 0.0, 0.0) == 0.0  # deficit, but v = 0: cannot dissipate
    assert port.W < 0


def test_split():
    assert split(2.0, 3.0) == (6.0, 0.0, 2.0, 3.0)
    assert split(2.0, -3.0) == (0.0, 6.0, 2.0, -3.0)


class _Half:
    side, PAYLOAD, PORT_KIND = "master", ("x",), "impedance"

    def reset(self):
        self.saturated = 0.0

    def send(self, local):
        return (1.0,)

    def port(self, local, remote):
        return split(2.0, local.dq)  # 2 N against the velocity: input when dq > 0

    def step(self, local, remote, pc=0.0):
        self.pc = pc
        return 0.0


def test_wrapper_sends_its_input_energy_one_step_late():
    h = TDPA(_Half(), period=T)
    assert h.PAYLOAD == ("x", "E_in_m")
    assert h.LOG == ("E_in_m", "E_out_m", "damping_m", "capped_m", "carried_m")
    loc = LocalReading(dq=0.5)
    assert h.send(loc) == (1.0, 0.0)
    h.step(loc, None)
    assert h.send(loc) == (1.0, pytest.approx(1.0 * T))  # E_in up to the previous step
    assert h.log_values() == (pytest.approx(T), 0.0, 0.0, 0.0, 0.0)


def test_no_port_refused():
    class NoPort:
        side, PAYLOAD = "master", ()

    with pytest.raises(ValueError, match="passivity.tdpa"):
        TDPA(NoPort(), period=T)


@pytest.mark.parametrize("method", ["endob", "ndob", "baseline"])
def test_factory_refuses_tdpa_for_the_papers_methods(method):
    with pytest.raises(ValueError, match="passivity.tdpa"):
        make_sites(method, l_m=0.5, l_s=0.5, alpha=0.2, beta=0.04, period=1e-4, tau_max=500.0,
                   nominal=Nominal(), tdpa=True)


# ---------------------------------------------------------------- the whole rig


class Recorder:
    """TwoSites that keeps every step's network row (what the lead's loop will log)."""

    def __init__(self, sites):
        self.sites, self.name, self.rows = sites, sites.name, []

    def reset(self):
        self.sites.reset()
        self.rows = []

    def step(self, m):
        out = self.sites.step(m)
        self.rows.append(self.sites.network_row())
        return out

    def __getattr__(self, name):
        return getattr(self.sites, name)

    def column(self, name):
        return np.array([r[self.sites.NETWORK_COLUMNS.index(name)] for r in self.rows])


def rig(name, *, round_trip, tdpa, duration):
    sc = preset("lift").replace({"sim.duration": duration})
    T = sc.sim.dt * sc.sim.steps_per_control
    m, s = make_sites(name, Coupling(), l_m=0.5, l_s=0.5, alpha=sc.teleop.alpha, beta=sc.teleop.beta, period=T,
                      tau_max=sc.teleop.tau_max, nominal=sc.nominal, tdpa=tdpa)
    link = lambda: Link(delay=round_trip / 2, jitter=0.0, loss=0.0, every=1, period=T)  # noqa: E731
    rec = Recorder(TwoSites(m, s, forward=link(), backward=link(), name=name))
    return simulate(sc, rec), rec


@pytest.mark.parametrize("name", ["pf", "pp", "wave"])
def test_zero_delay_tdpa_acts_only_on_the_one_step_lag_of_the_energy_sent(name):
    """A zero-delay link: the observer counts this step's output, the other side's input of this step arrives with
    the next packet; the controller dissipates that one sample where the output rises (pp, pf), W stays >= 0
    after every step, and the run stays within 2 % of the plain one. The wave loop's energy balance is in the
    waves it holds (one step in transit): it never acts."""
    result, rec = rig(name, round_trip=0.0, tdpa=True, duration=2.0)
    assert result.status == "ok"
    assert rec.column("E_net").min() >= -1e-12
    assert rec.column("E_in_m")[-1] > 0.01  # the ports did exchange energy
    plain, _ = rig(name, round_trip=0.0, tdpa=False, duration=2.0)
    acted = (rec.column("damping_m") > 0).any() or (rec.column("damping_s") > 0).any()
    if name == "wave":
        assert not acted
        for sig in ("s_m", "s_s", "f_h", "f_e", "tau_m", "tau_s"):
            assert np.array_equal(plain[sig], result[sig])
    else:
        assert acted and np.mean(rec.column("damping_s") > 0) < 0.3
        assert np.abs(result["s_s"] - plain["s_s"]).max() < 0.02 * plain["s_s"].max()


def test_long_delay_tdpa_keeps_the_channel_passive():
    """pp at 100 ms round trip: the plain coupling's channel generates energy (E_net < 0); with TDPA the
    observers' balance stays >= 0 after every step (the current sample counted before the controller acts) but
    for steps where the port barely moves (v ~ 0): a residual below 1e-9 J."""
    plain, rec = rig("pp", round_trip=0.1, tdpa=False, duration=3.0)
    assert rec.column("E_net").min() < -0.1
    assert np.all(rec.column("damping_m") == 0.0)
    passive, rec = rig("pp", round_trip=0.1, tdpa=True, duration=3.0)
    assert passive.status == "ok"
    assert rec.column("E_net").min() > -1e-9
    assert (rec.column("damping_m") > 0).any() and (rec.column("damping_s") > 0).any()
