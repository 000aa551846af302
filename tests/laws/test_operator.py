"""teleop_mj.laws.operator: the paper's desired path (Sect. 4.1) in closed form, its cycles, the excitation added
to it, and the muscles' force of eq. (4)."""

import math

import pytest

from teleop_mj.laws import operator as op

PATH = op.Path(0.1, 5.0, 1)


@pytest.mark.parametrize("t", [0.0, 0.3, 4.999, 5.0, 7.2, 9.999, 10.0, 12.0])
def test_the_path_by_hand(t):
    A, T = PATH.s_ref_amp, PATH.t_turn
    if t < T:
        want = (A - A * math.exp(-t), A * math.exp(-t), -A * math.exp(-t))
    elif t < 2 * T:
        e = A * math.exp(t - 2 * T)
        want = (A - e, -e, -e)
    else:
        want = (0.0, 0.0, 0.0)
    assert op.base_path(PATH, t) == want


def test_cycles_repeat_the_path_and_then_rest():
    three = op.Path(0.1, 5.0, 3)
    assert op.path_end(three) == 30.0 and op.path_end(PATH) == 10.0
    for t in (0.3, 6.1, 9.7):
        assert op.base_path(three, t + 10.0) == pytest.approx(op.base_path(PATH, t), abs=1e-15)
        assert op.base_path(three, t + 20.0) == pytest.approx(op.base_path(PATH, t), abs=1e-15)
    assert op.base_path(three, 30.5) == (0.0, 0.0, 0.0)
    s, _, _ = op.base_path(three, 10.0 - 1e-9)  # continuous through the end of a cycle
    assert abs(s) < 1e-9


def test_the_excitation_adds_to_the_path_and_its_derivatives():
    assert op.excited_path(PATH, 1.0, 0.01, 0.2, -3.0) == pytest.approx(
        tuple(a + b for a, b in zip(op.base_path(PATH, 1.0), (0.01, 0.2, -3.0))), rel=1e-15)


def test_the_muscles_force_is_eq_4_less_the_contacts_own():
    hand = op.Hand(0.25, 10.0, 100.0, -0.5)
    got = op.muscle_force(hand, 0.06, 0.1, -0.2, 0.05, 0.15, -12.0)
    assert got == pytest.approx(0.25 * -0.2 + 10.0 * (0.1 - 0.15) + 100.0 * (0.06 - 0.05) - 0.5 * -12.0, rel=1e-15)
