"""teleop_mj.laws.tsm: one control step of eqs. (26)-(28) on the law's functions directly: the e_F low-pass and
its restart at contact onset, the force observer's restart, the deferred update."""

import math

import pytest

from teleop_mj.laws import observer as obs
from teleop_mj.laws import tsm
from teleop_mj.params import TSM, Nominal

DT = 1e-4
ALPHA, BETA = 0.2, 0.04
NONE = (obs.NONE, obs.ZERO, (obs.ZERO, obs.ZERO))  # an absent observer: spec, gains, state


def law(**tsm_kw):
    return tsm.constants(Nominal(), TSM(**tsm_kw), alpha=ALPHA, beta=BETA, l_m=0.5, l_s=0.5, tau_max=500.0, dt=DT)


def spow(x, p):
    return math.copysign(abs(x) ** p, x)


def observer(r, o):
    """(spec, gains, state) of an order-r observer with all poles at -o (gains l^i = C(r, i) o^i)."""
    L = tuple(math.comb(r, i) * o**i for i in range(1, r + 1)) + (0.0,) * (obs.WIDTH - r)
    return obs.Spec(True, r <= 3, r, DT), L, (obs.ZERO, obs.ZERO)


# a state in the middle of the range; e_F = f_h + beta f_e is set by f_h
Q = dict(q_m=0.02, dq_m=0.01, q_s=0.09, dq_s=0.04)


def step(c, force_loop, e_F_lp, e_F, *, contact=(True, True), P=NONE, F=NONE, defer=False):
    f_e = 250.0
    return tsm.step(c, *P, *F, force_loop, e_F_lp, Q["q_m"], Q["dq_m"], Q["q_s"], Q["dq_s"], e_F - BETA * f_e, f_e,
                    contact[0], contact[1], defer)


U_F, FORCE_LOOP, E_F, E_F_LP = 3, 7, 10, 16  # indices in step's result


def test_the_e_F_low_pass_restarts_at_the_e_F_of_contact_onset_not_at_0_nor_where_it_stood():
    """At contact onset (force_loop False) the low-pass starts at this step's e_F, whatever it held before (a
    stale value from an earlier contact): u_F is the unfiltered law's, bit for bit. It then follows
    y <- y + a (e_F - y), a = 1 - exp(-dt / T_eF); it is left alone while the contact is open, and restarts at
    the new e_F when the contact closes again."""
    c, raw = law(T_eF=2e-3), law()
    a = 1.0 - math.exp(-DT / 2e-3)
    assert c.lp_F and c.a_F == a and not raw.lp_F
    onset = step(c, False, 123.0, 3.0)
    assert onset[FORCE_LOOP] and onset[E_F] == pytest.approx(3.0, abs=1e-12)
    assert onset[E_F_LP] == onset[E_F] != 0.0
    assert onset[U_F] == step(raw, False, 0.0, 3.0)[U_F]  # the feedback saw e_F itself
    nxt = step(c, True, onset[E_F_LP], 5.0)
    assert nxt[E_F_LP] == pytest.approx(onset[E_F] + a * (nxt[E_F] - onset[E_F]), rel=1e-15)
    # the feedback terms of eq. (28) on the filtered value: u_F - u_F(raw) is their difference
    y, e = nxt[E_F_LP], nxt[E_F]
    want = -(c.eta_2 * spow(y, c.rho_2) + c.K_F * y) + (c.eta_2 * spow(e, c.rho_2) + c.K_F * e)
    assert nxt[U_F] - step(raw, True, 0.0, 5.0)[U_F] == pytest.approx(want, rel=1e-9)
    opened = step(c, True, nxt[E_F_LP], 7.0, contact=(True, False))
    assert not opened[FORCE_LOOP] and opened[U_F] == 0.0 and opened[E_F_LP] == nxt[E_F_LP]
    again = step(c, False, opened[E_F_LP], -2.0)
    assert again[E_F_LP] == again[E_F] == pytest.approx(-2.0, abs=1e-12)


def test_the_force_observer_restarts_at_contact_onset_so_its_estimate_starts_from_0():
    F = observer(3, 50.0)
    c = law()
    first = step(c, False, 0.0, 3.0, F=F)
    assert first[5] == 0.0  # d_F_hat at onset
    state_F = first[13]
    later = tsm.step(c, *NONE, F[0], F[1], state_F, True, 0.0, Q["q_m"], Q["dq_m"], Q["q_s"], Q["dq_s"],
                     4.0 - BETA * 250.0, 250.0, True, True, False)
    assert later[5] != 0.0  # then it estimates (e_F moved by more than the inputs explain)


def test_the_deferred_update_with_no_torque_correction_is_the_steps_own_update():
    """defer=True leaves the observers' update to ``observe``; with dtau = 0 (a wire) it is the update ``step``
    would have made, bit for bit."""
    c, P, F = law(), observer(3, 40.0), observer(3, 60.0)
    now = step(c, True, 0.0, 3.0, P=P, F=F)
    later = step(c, True, 0.0, 3.0, P=P, F=F, defer=True)
    assert later[:12] == now[:12]
    state_P, state_F = tsm.observe(c, P[0], P[1], later[12], F[0], F[1], later[13], True, later[14], later[15],
                                   0.0, 0.0, Q["q_m"], Q["q_s"])
    assert (state_P, state_F) == (now[12], now[13])


def test_the_low_pass_coefficient_is_the_exact_sampling_of_the_first_order_lag():
    assert tsm.lowpass_coefficient(1e-3, 1e-4) == 1.0 - math.exp(-0.1)
    with pytest.raises(ValueError, match="tsm.T_eF.*control period"):
        tsm.constants(Nominal(), TSM(T_eF=1e-3), alpha=ALPHA, beta=BETA, l_m=0.5, l_s=0.5, tau_max=500.0)
