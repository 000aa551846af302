"""The classic architectures: closed forms on the nominal levers, limiting cases, and the MuJoCo rig."""

import math

import pytest

from teleop_mj import metrics
from teleop_mj.control.architectures import ARCHITECTURES, make_sites
from teleop_mj.control.sites import LocalReading, TwoSites
from teleop_mj.measurement import Measurement
from teleop_mj.network.channel import Link
from teleop_mj.params import Coupling, Nominal, Wave
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

ALPHA, BETA, L, DT = 0.2, 0.04, 0.5, 1e-4
N = Nominal()


def sites(name, gains=None, *, delay=0.0, tdpa=False):
    m, s = make_sites(name, gains or Coupling(), l_m=L, l_s=L, alpha=ALPHA, beta=BETA, period=DT, tau_max=500.0,
                      nominal=N, tdpa=tdpa)
    link = lambda: Link(delay=delay, jitter=0.0, loss=0.0, every=1, period=DT)  # noqa: E731
    return TwoSites(m, s, forward=link(), backward=link(), name=name)


def nominal_rig(ts, *, F_hand, wall, K_w=2e5, D_w=2e3, seconds=4.0):
    """The nominal levers (a qdd + b_n + g_n = tau - f l, no MuJoCo) joined by ``ts``: a constant hand push
    F_hand [N] up on the master tip (f_h = -F_hand) and a stiff floor-like wall above the slave tip at
    s = wall [m] (f_e = K_w (s_s - wall) + D_w ds_s while touching). Semi-implicit Euler at DT.
    Returns the final (s_m, s_s, f_h, f_e)."""
    q_m = dq_m = q_s = dq_s = 0.0
    m = Measurement()
    ts.reset()
    for k in range(int(round(seconds / DT))):
        s_s = L * q_s
        f_e = max(0.0, K_w * (s_s - wall) + D_w * L * dq_s) if s_s > wall else 0.0
        m.t, m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e = k * DT, q_m, dq_m, q_s, dq_s, -F_hand, f_e
        m.contact_h, m.contact_e = True, f_e > 0
        tau_m, tau_s = ts.step(m)
        ddq_m = (tau_m - (N.b_mn_q * q_m + N.b_mn_dq * dq_m) - N.g_mn + F_hand * L) / N.a_mn
        ddq_s = (tau_s - (N.b_sn_q * q_s + N.b_sn_dq * dq_s) - N.g_sn - f_e * L) / N.a_sn
        dq_m += ddq_m * DT
        dq_s += ddq_s * DT
        q_m += dq_m * DT
        q_s += dq_s * DT
    return L * q_m, L * q_s, -F_hand, f_e


def test_pp_coupling_force_closed_form():
    """pp: the slave's PD spring K_s (s_m / alpha - s_s) + D_s (ds_m / alpha - ds_s), the master feels beta of it."""
    g = Coupling()
    ts = sites("pp", g)
    m, s = ts.master.half, ts.slave.half
    lm, ls = LocalReading(q=0.02, dq=0.01, f=-5.0), LocalReading(q=0.15, dq=0.03, f=300.0)
    x_m, v_m, x_s, v_s = L * lm.q, L * lm.dq, L * ls.q, L * ls.dq
    s.step(ls, m.send(lm))  # the slave learns the master's state
    (f_c,) = s.send(ls)
    assert f_c == pytest.approx(g.K_s * (x_m / ALPHA - x_s) + g.D_s * (v_m / ALPHA - v_s))
    tau_m = m.step(lm, (f_c,))
    assert tau_m == pytest.approx(N.b_mn_q * lm.q + N.b_mn_dq * lm.dq + N.g_mn + L * (-BETA * f_c - g.B_m * v_m))
    # in the master's coordinates: a PD coupling to alpha s_s with (beta / alpha) K_s
    assert m.F_c == pytest.approx(-(BETA / ALPHA) * g.K_s * (x_m - ALPHA * x_s)
                                  - (BETA / ALPHA) * g.D_s * (v_m - ALPHA * v_s))


def test_pp_rigid_wall_steady_state():
    """pp against a stiff wall: f_h = -beta f_e and s_m - alpha s_s = alpha f_e / K_s (the spring's stretch);
    with K_s -> large the limiting case s_m = alpha s_s."""
    g = Coupling()
    s_m, s_s, f_h, f_e = nominal_rig(sites("pp", g), F_hand=10.0, wall=0.05)
    assert f_e == pytest.approx(10.0 / BETA, rel=1e-4)
    assert f_h / f_e == pytest.approx(-BETA, rel=1e-4)
    assert s_m - ALPHA * s_s == pytest.approx(ALPHA * f_e / g.K_s, rel=1e-3)
    stiff = Coupling(K_s=10 * g.K_s, D_s=math.sqrt(10) * g.D_s)
    s_m, s_s, _, _ = nominal_rig(sites("pp", stiff), F_hand=10.0, wall=0.05)
    assert abs(s_m - ALPHA * s_s) < 0.11 * ALPHA * f_e / g.K_s


def test_pf_static_force_reflection():
    """pf against a stiff wall (K_w = 2e4 N/m: the master then feels (beta / alpha) K_w = 4000 N/m; at 2e5 N/m
    the reflected stiffness outruns the master's damper B_m and the loop does not settle): the master displays beta f_e, so f_h / f_e = -beta; the slave's f_e feedforward
    makes its PD track exactly: s_m = alpha s_s."""
    s_m, s_s, f_h, f_e = nominal_rig(sites("pf"), F_hand=10.0, wall=0.05, K_w=2e4)
    assert f_e > 100.0
    assert f_h / f_e == pytest.approx(-BETA, rel=1e-6)
    assert s_m - ALPHA * s_s == pytest.approx(0.0, abs=1e-8)
    # without the feedforward the PD carries the load: s_s lags by f_e / K_s
    g = Coupling(k_ff=0.0)
    s_m, s_s, f_h, f_e = nominal_rig(sites("pf", g), F_hand=10.0, wall=0.05, K_w=2e4)
    assert s_m / ALPHA - s_s == pytest.approx(f_e / g.K_s, rel=1e-3)


def test_4ch_transparent_in_the_static_limit():
    """4ch with the transparent choice (C_2 = 1, C_3 = 1): statically both s_m = alpha s_s and f_h = -beta f_e."""
    s_m, s_s, f_h, f_e = nominal_rig(sites("4ch"), F_hand=10.0, wall=0.05)
    assert f_h / f_e == pytest.approx(-BETA, rel=1e-6)
    assert s_m - ALPHA * s_s == pytest.approx(0.0, abs=1e-8)


def test_wave_static_force_reflection():
    """wave: at rest the waves carry the force unchanged (F_m = F_s), so f_h = -beta f_e."""
    s_m, s_s, f_h, f_e = nominal_rig(sites("wave"), F_hand=10.0, wall=0.05, K_w=2e4)
    assert f_h / f_e == pytest.approx(-BETA, rel=1e-4)
    assert s_s > 0.05  # pressing the wall


def test_free_motion_zero_force_rests():
    """No hand force, no contact: nothing moves (the nominal compensation cancels b_n, g_n)."""
    for name in ARCHITECTURES:
        s_m, s_s, _, _ = nominal_rig(sites(name), F_hand=0.0, wall=1.0, seconds=0.2)
        assert abs(s_m) < 1e-9 and abs(s_s) < 1e-9, name


def test_gains_checked():
    with pytest.raises(ValueError, match="wave.b"):
        Wave(b=0.0)
    with pytest.raises(ValueError, match="K_s"):
        Coupling(K_s=-1.0)
    with pytest.raises(ValueError, match="unknown architecture"):
        make_sites("xx", l_m=L, l_s=L, alpha=ALPHA, beta=BETA, period=DT, tau_max=500.0, nominal=N)


def test_torque_is_clipped():
    ts = sites("pf")
    tau = ts.master.half.step(LocalReading(q=0.0, dq=0.0), (1e6,))
    assert tau == -500.0 and ts.master.half.saturated == 1.0


@pytest.mark.parametrize("name", list(ARCHITECTURES))
def test_lifts_the_body_at_zero_delay(name):
    """The MuJoCo rig, lift scenario, 10 s, zero-delay links: the body lifts, the run stays stable, and the
    tracking is sensible in the lifted window."""
    sc = preset("lift").replace({"sim.duration": 10.0})
    result = simulate(sc, sites(name))
    m = metrics.compute(result)
    assert result.status == "ok", result.message
    assert m["s_e_max_m"] > 0.1
    assert m["e_P_rms_lifted"] < 0.01  # m
    # under 25 % of the reflected weight (31 N): measured 2.9 (pf), 3.2 (4ch), 4.2 (pp), 6.2 N (wave)
    assert m["e_F_rms_lifted"] < 0.25 * BETA * sc.body.M_e * sc.body.g
