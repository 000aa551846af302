"""Issue 22, item 2: TDPA's controller books only the dissipation the motor applies (teleop_mj.laws.passivity:
``applied``, ``book``); the rest stays in W as ``carried`` and is warned about when it grows."""

import pytest

from teleop_mj import health
from teleop_mj.control.architectures import make_sites
from teleop_mj.control.sites import LocalReading
from teleop_mj.laws import passivity as law
from teleop_mj.params import Nominal

L, ALPHA, BETA, DT = 0.5, 0.2, 0.04, 1e-4


@pytest.mark.parametrize("tau_0, tau_pc, phi", [
    (10.0, 30.0, 1.0),     # both within the limit: all applied
    (10.0, 70.0, 0.5),     # the clip at 40 takes half of the damping's torque
    (50.0, 70.0, 0.0),     # already saturated, the damping pushes further out: nothing applied
    (50.0, 20.0, 1.0),     # saturated without it, the damping pulls the torque into range: applied whole
    (50.0, -70.0, 2 / 3),  # across the whole range: 80 of its 120 N m
    (-10.0, -70.0, 0.5),   # the same at the lower limit
    (5.0, 5.0, 1.0),       # no torque from the damping
])
def test_applied_is_the_clipped_share_of_the_dampings_torque(tau_0, tau_pc, phi):
    assert law.applied(tau_0, tau_pc, 40.0) == pytest.approx(phi, rel=1e-15)


def test_book_keeps_the_applied_share_and_carries_the_rest():
    s = law.State(1.0, 2.0, 0.5, 0.0, 3.0, 0.0, 0.0, 0.4, 0.0)  # this step booked 0.4 J, W = 0 after it
    b = law.book(s, 0.25)
    assert b.E_pc == pytest.approx(0.2) and b.booked == pytest.approx(0.1)
    assert b.carried == pytest.approx(0.3) and b.W == pytest.approx(-0.3)
    assert (b.E_in, b.E_out) == (1.0, 2.0) and b.damping == pytest.approx(0.75)  # the damping applied
    assert law.book(s, 1.0) is s


def master(tau_max):
    m, _ = make_sites("pf", l_m=L, l_s=L, alpha=ALPHA, beta=BETA, period=DT, tau_max=tau_max,
                      nominal=Nominal(), tdpa=True)
    return m


def test_a_clipped_master_books_only_what_its_motor_applies():
    """pf master pushed by a force it outputs into (-100 N received, moving up): the controller's damping would
    need more torque than tau_max allows; the half applies the share the motor can (the clip's torque), E_pc
    books that share, W carries the rest."""
    local, remote = LocalReading(q=0.1, dq=0.2), (-100.0, 0.0)
    free, twin = master(1e9), master(1e9)
    twin.port.constants = twin.port.constants._replace(act=0.0)  # observer only: the torque without damping
    twin.reset()  # the block takes its constants at reset
    for h in (free, twin):
        h.send(local)
    tau_pc, tau_0 = free.step(local, remote), twin.step(local, remote)
    assert free.port.damping > 0 and tau_pc != tau_0
    lim = (tau_0 + tau_pc) / 2  # the clip lets half of the damping's torque through
    clipped = master(abs(lim)) if tau_0 * tau_pc > 0 and abs(tau_0) < abs(tau_pc) else None
    assert clipped is not None, (tau_0, tau_pc)
    clipped.send(local)
    tau = clipped.step(local, remote)
    assert tau == pytest.approx(lim, rel=1e-12)  # the torque the clip would have given
    assert clipped.port.damping == pytest.approx(free.port.damping / 2, rel=1e-9)
    assert clipped.port.E_pc == pytest.approx(free.port.E_pc / 2, rel=1e-9)
    assert clipped.port.carried == pytest.approx(free.port.E_pc / 2, rel=1e-9)
    assert clipped.port.W == pytest.approx(-clipped.port.carried, rel=1e-9)
    assert free.port.carried == 0.0 and free.port.W == pytest.approx(0.0, abs=1e-15)


def test_a_growing_remainder_is_warned_and_a_small_one_is_not():
    class R:
        scenario = type("S", (), {"passivity": type("P", (), {"tdpa": True})()})()

    m = {"tdpa_capped_fraction_m": 0.0, "tdpa_capped_fraction_s": 0.0, "E_net_min_J": -1e-3, "E_step_max_J": 2e-3,
         "tdpa_carried_max_m_J": 0.0, "tdpa_carried_max_s_J": 1e-3}
    assert health.passivity_warnings(R(), m) == []
    m["tdpa_carried_max_s_J"], m["E_net_min_J"] = 5e-3, -5e-3
    (w,) = [x for x in health.passivity_warnings(R(), m) if x.startswith("TDPA's dissipation was cut")]
    assert "0.005 J (slave)" in w


def test_both_engines_book_the_same_clipped_dissipation():
    """pf at 50 ms one way: its slave saturates while TDPA acts; both engines carry the same remainder, bit for bit."""
    from teleop_mj.engine import simulate
    from teleop_mj.scenario import preset

    sc = preset("lift").replace({"sim.duration": 3.0, "channel.delay": 0.05, "passivity.tdpa": True})
    c, p = (simulate(sc.replace({"sim.engine": e}), "pf", seed=1) for e in ("compiled", "python"))
    assert c["carried_s"].max() > 0
    for name in ("carried_s", "carried_m", "E_net", "tau_s", "damping_s"):
        assert (c[name] == p[name]).all(), name
