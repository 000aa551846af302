"""The steps every loop shares (teleop_mj.engine.step): one range check with the rig's bounds included, in
the Python engine, the environment and the compiled kernels alike; the sensor noise of a seed; the log row."""

import math
import types

import numpy as np
import pytest

from teleop_mj.engine import kernels as K
from teleop_mj.engine.step import NOISE_BLOCK, Diverged, Sensors, check_state, log_row, next_row
from teleop_mj.laws.rig import in_range
from teleop_mj.measurement import Measurement
from teleop_mj.physics.plant import RANGE
from teleop_mj.result import LOG_COLUMNS, NEXT_COLUMNS
from teleop_mj.scenario import preset

SC = preset("lift")
ON_STATE = ("q_m", "q_s", "dq_m", "dq_s", "f_h", "f_e")  # the Measurement's; s_h, s_e are the plant's
S_INDEX = {"q_m": K.S_Q_M, "q_s": K.S_Q_S, "s_h": K.S_S_H, "s_e": K.S_S_E, "dq_m": K.S_DQ_M, "dq_s": K.S_DQ_S,
           "f_h": K.S_F_H, "f_e": K.S_F_E}


def _at(name: str, value: float):
    """(Measurement, plant view, tau_m, tau_s): a state in the middle of the range but for ``name``."""
    mid = {n: 0.0 for n in RANGE}
    mid["f_h"], mid["f_e"], mid["s_e"] = -1.0, 1.0, 0.5
    mid[name] = value
    st = Measurement(t=1.0, contact_h=True, contact_e=True, **{n: mid[n] for n in ON_STATE})
    plant = types.SimpleNamespace(s_h=mid["s_h"], s_e=mid["s_e"], scenario=SC)
    return st, plant, mid["tau_m"], mid["tau_s"]


def _law_accepts(st, plant, tau_m, tau_s) -> bool:
    return in_range(st.q_m, st.q_s, plant.s_h, plant.s_e, st.dq_m, st.dq_s, st.f_h, st.f_e, tau_m, tau_s)


def _kernels_accept(st, plant, tau_m, tau_s) -> bool:
    """The compiled engine's check (numba-compiled when numba is there) on the same state."""
    S = np.zeros(K.S_SIZE)
    for name, i in S_INDEX.items():
        S[i] = getattr(plant if name in ("s_h", "s_e") else st, name)
    return bool(K.in_range(S, tau_m, tau_s))


CASES = [(name, bound, where) for name in RANGE for bound, where in ((0, "at"), (1, "at"), (0, "beyond"), (1, "beyond"))]


@pytest.mark.parametrize("name, bound, where", CASES)
def test_one_range_check_with_the_bounds_included(name, bound, where):
    lo, hi = RANGE[name][:2]
    edge = (lo, hi)[bound]
    value = edge if where == "at" else float(np.nextafter(edge, -math.inf if bound == 0 else math.inf))
    state = _at(name, value)
    inside = where == "at"
    assert _law_accepts(*state) is inside
    assert _kernels_accept(*state) is inside  # the same law, compiled into the kernels
    if inside:
        check_state(*state)
    else:
        with pytest.raises(Diverged, match=rf"{name} = .* outside the rig's range"):
            check_state(*state)


@pytest.mark.parametrize("name", sorted(RANGE))
def test_nan_is_out_of_range_everywhere(name):
    state = _at(name, math.nan)
    assert not _law_accepts(*state)
    assert not _kernels_accept(*state)
    with pytest.raises(Diverged, match=rf"{name} = nan is not finite"):
        check_state(*state)


def test_sensors_add_the_seeds_draws_in_blocks():
    sc = SC.replace({"sensors.q_noise": 1e-4, "sensors.dq_noise": 1e-3, "sensors.f_noise": 0.1})
    truth = Measurement(t=0.5, q_m=0.1, dq_m=0.2, q_s=0.3, dq_s=0.4, f_h=-5.0, f_e=6.0, contact_h=True)
    sensors = Sensors(sc, 7, truth)
    assert sensors.noisy and sensors.meas is not truth
    sigma = [1e-4, 1e-3, 1e-4, 1e-3, 0.1, 0.1]
    draws = np.random.default_rng(7).standard_normal((2 * NOISE_BLOCK, 6)) * sigma
    for j in range(NOISE_BLOCK + 2):  # every control step in order, as a loop measures them: into a second block
        m = sensors.measure(j)
        got = [m.q_m - truth.q_m, m.dq_m - truth.dq_m, m.q_s - truth.q_s, m.dq_s - truth.dq_s, m.f_h - truth.f_h,
               m.f_e - truth.f_e]
        np.testing.assert_allclose(got, draws[j], rtol=1e-6, atol=1e-15)
    assert (m.t, m.contact_h, m.contact_e) == (truth.t, truth.contact_h, truth.contact_e)


def test_without_noise_the_controller_reads_the_plants_sensors():
    truth = Measurement(q_m=0.1)
    sensors = Sensors(SC, 0, truth)
    assert not sensors.noisy and sensors.measure(0) is truth


def test_the_log_row_is_the_results_columns():
    st = Measurement(t=0.1, q_m=0.2, dq_m=0.3, q_s=0.4, dq_s=0.5, f_h=-0.6, f_e=0.7, contact_h=True, contact_e=False)
    plant = types.SimpleNamespace(s_h=1.1, s_h_ref=1.2, s_e=1.3, ds_e=1.4)
    row = dict(zip(LOG_COLUMNS, log_row(st, plant, 2.1, 2.2, 2.3, 2.4, 2.5, 2.6, 1.0, 2.7, 2.8), strict=True))
    assert row == {"t": 0.1, "s_h": 1.1, "s_h_ref": 1.2, "q_m": 0.2, "dq_m": 0.3, "q_s": 0.4, "dq_s": 0.5, "s_e": 1.3,
                   "ds_e": 1.4, "f_h": -0.6, "f_e": 0.7, "u_P": 2.1, "u_F": 2.2, "tau_m": 2.3, "tau_s": 2.4,
                   "d_P_hat": 2.5, "d_F_hat": 2.6, "contact_h": True, "contact_e": False, "saturated": 1.0,
                   "tau_m_applied": 2.7, "tau_s_applied": 2.8}
    nxt = dict(zip(NEXT_COLUMNS, next_row(st), strict=True))
    assert [nxt[c] for c in NEXT_COLUMNS] == [getattr(st, c.removesuffix("_next")) for c in NEXT_COLUMNS]
