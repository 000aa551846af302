"""The network link: delays in whole control steps, jitter, loss, newest-packet-wins, reproducible draws."""

import math

import numpy as np
import pytest

from teleop_mj.network.channel import Link

T = 1e-3


def _run(link: Link, n: int) -> list:
    """Push step j's index every step; what the receiver holds at each step (None before the first)."""
    held = []
    for j in range(n):
        link.push(j, j * T, (float(j),))
        p = link.pull(j)
        held.append(None if p is None else p.payload[0])
    return held


def test_zero_delay_is_a_wire():
    link = Link(delay=0.0, jitter=0.0, loss=0.0, every=1, period=T)
    assert link.ideal and _run(link, 5) == [0.0, 1.0, 2.0, 3.0, 4.0]


@pytest.mark.parametrize("delay, steps", [(3e-3, 3), (2.5e-3, 3), (3e-3 + 1e-15, 3), (1e-4, 1)])
def test_a_delay_is_rounded_up_to_whole_control_steps(delay, steps):
    link = Link(delay=delay, jitter=0.0, loss=0.0, every=1, period=T)
    held = _run(link, 10)
    assert held[:steps] == [None] * steps
    assert held[steps:] == [float(j - steps) for j in range(steps, 10)]
    assert link.stats()["delay_max_s"] == pytest.approx(steps * T)


def test_packets_at_a_lower_rate_are_held_between_arrivals():
    link = Link(delay=0.0, jitter=0.0, loss=0.0, every=4, period=T)
    assert _run(link, 9) == [0.0] * 4 + [4.0] * 4 + [8.0]
    assert link.sent == 3


def test_loss_fraction_and_holding_the_last_value():
    link = Link(delay=0.0, jitter=0.0, loss=0.3, every=1, period=T, rng=np.random.default_rng(1))
    held = _run(link, 20_000)
    s = link.stats()
    assert s["lost_fraction"] == pytest.approx(0.3, abs=0.015)  # binomial: sd 0.0032
    # a lost step keeps the previous value; a received one is the current step
    for j in range(1, len(held)):
        assert held[j] in (float(j), held[j - 1])


def test_jitter_is_uniform_on_its_range_and_late_packets_are_dropped():
    link = Link(delay=2e-3, jitter=5e-3, loss=0.0, every=1, period=T, rng=np.random.default_rng(2))
    held = _run(link, 20_000)
    d = np.array(link.delays)
    assert d.min() >= 2e-3 - 1e-12 and d.max() <= 7e-3 + 1e-12
    # uniform extra delay on [0, 5 ms] rounded up: every whole step 3..7 ms occurs among kept packets
    assert set(np.round(d / T).astype(int)) == {3, 4, 5, 6, 7}
    assert link.dropped_late > 0  # jitter reorders: an overtaken packet is stale on arrival
    kept = [h for h in held if h is not None]
    assert all(b >= a for a, b in zip(kept, kept[1:]))  # the receiver never goes back in time


def test_same_seed_same_draws_other_seed_differs():
    def arrivals(seed):
        link = Link(delay=1e-3, jitter=3e-3, loss=0.1, every=1, period=T, rng=np.random.default_rng(seed))
        return _run(link, 2000)
    assert arrivals(5) == arrivals(5) and arrivals(5) != arrivals(6)


def test_age_of_the_held_packet():
    link = Link(delay=2e-3, jitter=0.0, loss=0.0, every=1, period=T)
    assert math.isnan(link.age(0))
    _run(link, 5)
    assert link.age(4) == pytest.approx(2e-3)


@pytest.mark.parametrize("kw", [dict(delay=-1e-3), dict(jitter=-1.0), dict(loss=1.0), dict(loss=-0.1), dict(every=0)])
def test_bad_link_parameters_are_refused(kw):
    args = dict(delay=0.0, jitter=0.0, loss=0.0, every=1, period=T, rng=np.random.default_rng(0)) | kw
    with pytest.raises(ValueError, match="need delay, jitter >= 0, 0 <= loss < 1"):
        Link(**args)
