"""Wave variables over the network: the impedance a scenario sets, and a delayed wave channel's stored energy
(closed form). The transform itself: tests/laws/test_wave.py."""

import math

import pytest

from teleop_mj.network.channel import Link
from teleop_mj.network.wave import check_impedance, master_end, slave_end


@pytest.mark.parametrize("b", [0.0, -1.0, math.inf, math.nan])
def test_impedance_must_be_positive(b):
    with pytest.raises(ValueError, match="wave.b"):
        check_impedance(b)


@pytest.mark.parametrize("n_fwd, n_back", [(1, 1), (7, 3), (50, 50)])
def test_delayed_channel_stores_the_waves_in_transit(n_fwd, n_back):
    """Master (velocity source) and slave (force source) joined by two Links of constant delay: the energy
    that has entered the channel, sum (F_m v_m - F_s v_s) T, equals the waves in transit,
    sum of (u^2 + w^2) / 2 T over the last n_fwd (u) and n_back (w) steps: never negative."""
    T, b = 1e-3, 25.0
    fwd = Link(delay=n_fwd * T, jitter=0, loss=0, every=1, period=T)
    back = Link(delay=n_back * T, jitter=0, loss=0, every=1, period=T)
    us, ws, E = [], [], 0.0
    for j in range(400):
        t = j * T
        v_m, F_s = 0.3 * math.sin(7 * t) + 0.1 * math.cos(31 * t), 20 * math.sin(3 * t + 1) ** 2 - 5
        got = back.pull(j)
        w_m = got.payload[0] if got else 0.0
        F_m, u = master_end(v_m, w_m, b)
        fwd.push(j, t, (u,))
        u_s = fwd.pull(j).payload[0] if j >= n_fwd else 0.0
        v_s, w = slave_end(u_s, F_s, b)
        back.push(j, t, (w,))
        us.append(u)
        ws.append(w)
        E += (F_m * v_m - F_s * v_s) * T
        in_transit = (sum(x * x for x in us[-n_fwd:]) + sum(x * x for x in ws[-n_back:])) / 2 * T
        assert E == pytest.approx(in_transit, rel=1e-9, abs=1e-12)
        assert E >= 0.0
