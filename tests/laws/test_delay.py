"""teleop_mj.laws.delay, the law functions called directly: the clip, the damper's band-pass (one Euler step in
closed form, no feed-through, DC blocked), and the slave's servo (its error is e_P_D = r - alpha s_s, and the
torque it asks inverts to the virtual input it computed). The controller endob-delay: tests/test_endob_delay.py."""

import pytest

from teleop_mj.control import endob_delay
from teleop_mj.laws import delay as law
from teleop_mj.scenario import preset


def test_clip_limits_and_says_so():
    assert law.clip(3.0, 5.0) == (3.0, False)
    assert law.clip(7.0, 5.0) == (5.0, True)
    assert law.clip(-7.0, 5.0) == (-5.0, True)


def test_one_band_pass_step_from_rest_and_its_dc_gain():
    d = law.Damper(B=1.0, n=1.0, w0sq=4.0, a=0.5, dt=1e-3)
    w, dw, z = law.band_pass(d, (0.0, 0.0, 0.0, 0.0), 1.0)
    assert (w, dw) == (0.0, 0.5) and z == (0.0, 1e-3 * 0.5, 0.0, 0.0)  # w is the state's: no feed-through
    for _ in range(200_000):  # a constant input: the band-pass passes none of it in the end
        w, dw, z = law.band_pass(d, z, 1.0)
    assert abs(w) < 1e-6 and abs(dw) < 1e-5
    d2 = d._replace(n=2.0)
    w, dw, z = law.band_pass(d2, (0.0, 0.0, 0.0, 0.0), 1.0)
    assert (w, dw) == (0.0, 0.0) and z == (0.0, 1e-3 * 0.5, 0.0, 0.0)  # the second section sees the first's y


@pytest.mark.parametrize("q_s, r", [(0.10, 0.02), (0.10, 0.0205), (-0.05, -0.0098)])
def test_the_slave_servo_tracks_the_received_tip_and_its_torque_inverts_to_its_input(q_s, r):
    sc = preset("lift")
    dt = sc.sim.dt * sc.sim.steps_per_control
    _, slave = endob_delay.halves(sc, l_m=1.0, l_s=1.0, dt=dt)
    c = slave.constants
    tau, sat, u_P, d_hat, e, _ = law.slave_step(c.law, c.spec, c.L, endob_delay.load(slave.state), q_s, 0.01, 200.0,
                                                r, 0.0, 0.0)
    assert e == r - c.law.al_s * q_s  # e_P_D against the master's tip as received
    assert not sat
    assert -c.law.al_s * tau * c.law.inv_a_sn == pytest.approx(u_P, rel=1e-12)  # the torque map inverted
