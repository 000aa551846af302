"""Property-based: any value for any scenario key is either taken exactly or refused naming the key."""

import dataclasses
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from teleop_mj import params as P
from teleop_mj.cli import build_parser, main, resolve_scenario
from teleop_mj.scenario import preset

LIFT = preset("lift")
FIELDS = [(section, f) for section, cls in P.SECTIONS.items() for f in dataclasses.fields(cls)]
KEYS = st.sampled_from(FIELDS)
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6), st.booleans(),
    st.text(max_size=8), st.sampled_from(["geometric", "ideal", "", "nan", "inf", "-1", "0", "1e-5", "3"]),
    st.none(), st.lists(st.integers(), max_size=2),
)


# The independent oracle: what each key accepts on top of the lift preset, written out from the paper (Sect. 4.1,
# eqs. 1-28) and the README / `teleop-mj scenarios`, not read from params.py. "int": a whole number (3.0 is 3);
# every number must be finite. The cross-field rules are evaluated with the lift defaults of the other keys
# (dt = 1e-4 s, floor time constant 1e-3 s, observer r = 3, o_P = 100, o_F = 200, gamma = 5/3).
DT, T_FLOOR, R, O_FAST = 1e-4, 1e-3, 3, 200.0


def _period_ok(period):  # observer poles: o T <= min(1, 2/r) for the faster pole
    return O_FAST * period <= min(1.0, 2.0 / R)


def _whole_steps(x):  # a control period that is a whole number >= 1 of physics steps
    n = x / DT
    return n <= 2e8 and round(n) >= 1 and abs(n - round(n)) <= 1e-9 * n


ANY = lambda v: True  # noqa: E731
POS = lambda v: v > 0  # noqa: E731
NONNEG = lambda v: v >= 0  # noqa: E731
ORACLE = {
    "sim.duration": ("float", lambda v: DT <= v and v / DT <= 2e8),
    # a fine enough step for K_h, at most 2e8 steps in the 10 s run, >= 2 steps per floor time constant
    "sim.dt": ("float", lambda v: 0 < v <= 1e-3 and 10.0 / v <= 2e8 and v <= T_FLOOR / 2 and O_FAST * v <= 2 / R),
    "sim.control_every": ("int", lambda v: v >= 1 and _period_ok(v * DT)),
    "sim.control_dt": ("float", lambda v: v == 0 or (v > 0 and _whole_steps(v) and _period_ok(v))),
    "sim.log_every": ("int", lambda v: v >= 1),
    "sim.compute_delay": ("int", lambda v: v >= 0),
    "sim.engine": ("str", lambda v: v in ("auto", "compiled", "python")),
    # the geometric contact blocks hold 0.13 m (hand) and 0.17 m (body) of penetration, and a motor at its
    # limit can press 2 tau_max / (l K) deep (README, "contact"): with l = 0.5, K_h = 0.95 x 28683, K_e = 1.1 x 30000
    "teleop.alpha": ("float", POS), "teleop.beta": ("float", POS),
    "teleop.tau_max": ("float", lambda v: 0 < v and 2 * v / (0.5 * 0.95 * 28683) <= 0.13),
    "operator.M_h": ("float", POS), "operator.k_h": ("float", NONNEG), "operator.b_h": ("float", POS),
    "operator.lambda_h": ("float", NONNEG), "operator.s_ref_amp": ("float", NONNEG),
    "operator.t_turn": ("float", POS), "operator.cycles": ("int", lambda v: v >= 1),
    "body.M_e": ("float", POS), "body.g": ("float", NONNEG),
    "body.floor_timeconst": ("float", lambda v: v >= 2 * DT),
    "contact.D_h": ("float", NONNEG), "contact.K_h": ("float", lambda v: v > 0 and 2 * 500 / (0.5 * v) <= 0.13),
    "contact.D_e": ("float", NONNEG), "contact.K_e": ("float", lambda v: v > 0 and 2 * 500 / (0.5 * v) <= 0.17),
    # a_m, a_s stay positive: 0 <= da < 1; the other multiples and tau_ext may take any sign
    "plant.da_m": ("float", lambda v: 0 <= v < 1), "plant.db_m": ("float", ANY), "plant.dg_m": ("float", ANY),
    "plant.da_s": ("float", lambda v: 0 <= v < 1), "plant.db_s": ("float", ANY), "plant.dg_s": ("float", ANY),
    "plant.tau_ext": ("float", ANY), "plant.kinematics": ("str", lambda v: v in ("geometric", "ideal")),
    "nominal.a_mn": ("float", POS), "nominal.b_mn_q": ("float", ANY), "nominal.b_mn_dq": ("float", ANY),
    "nominal.g_mn": ("float", ANY), "nominal.a_sn": ("float", POS), "nominal.b_sn_q": ("float", ANY),
    "nominal.b_sn_dq": ("float", ANY), "nominal.g_sn": ("float", ANY),
    "nominal.D_hn": ("float", POS), "nominal.K_hn": ("float", POS), "nominal.D_en": ("float", POS),
    "nominal.K_en": ("float", POS),
    # gamma = p/q with p, q odd and 1 < gamma < 2 (eq. 26): with q = 3 only p = 5, with p = 5 only q = 3
    "tsm.gamma_p": ("int", lambda v: v == 5), "tsm.gamma_q": ("int", lambda v: v == 3),
    "tsm.c_1": ("float", POS), "tsm.eta_1": ("float", POS), "tsm.rho_1": ("float", lambda v: 0 < v < 1),
    "tsm.K_P": ("float", POS), "tsm.eta_2": ("float", POS), "tsm.rho_2": ("float", lambda v: 0 < v < 1),
    "tsm.K_F": ("float", POS), "tsm.T_eF": ("float", NONNEG),
    "observer.r": ("int", lambda v: 1 <= v <= 8 and O_FAST * DT <= min(1.0, 2.0 / v)),
    "observer.o_P": ("float", lambda v: v > 0 and v * DT <= 2 / R),
    "observer.o_F": ("float", lambda v: v > 0 and v * DT <= 2 / R),
    "sensors.q_noise": ("float", NONNEG), "sensors.dq_noise": ("float", NONNEG), "sensors.f_noise": ("float", NONNEG),
    "nominal.kinematics": ("str", lambda v: v in ("linear", "sine")),
    # the operator's excitation (transparency): with the default "none" the other keys are only range-checked
    "operator.excitation": ("str", lambda v: v in ("none", "multisine", "chirp")),
    "operator.exc_f_lo": ("float", POS), "operator.exc_f_hi": ("float", POS), "operator.exc_amp": ("float", NONNEG),
    "operator.exc_t0": ("float", NONNEG), "operator.exc_fade": ("float", NONNEG), "operator.exc_sweep": ("float", POS),
    # the network (docs/network.md): delays and jitter >= 0, loss in [0, 1), a packet rate dividing 10 kHz
    "channel.delay": ("float", NONNEG), "channel.delay_back": ("float", NONNEG), "channel.jitter": ("float", NONNEG),
    "channel.loss": ("float", lambda v: 0 <= v < 1),
    "channel.rate_hz": ("float", lambda v: v == 0 or (0 < v <= 1e4 and abs(1e4 / v - round(1e4 / v)) <= 1e-6 * 1e4 / v)),
    # a live session's trace.npz: any path here; the file is read (and checked) when the run's links are built
    "channel.trace": ("str", ANY),
    "passivity.tdpa": ("bool", None), "passivity.drift_comp": ("bool", None),
    # TDPA's impedance cap in m_tip / T: 0 (none) or below 2 (a larger damper flips the velocity each step)
    "passivity.a_max": ("float", lambda v: v == 0 or 0 < v < 2), "passivity.drift_tau": ("float", POS),
    # the classic architectures' gains (README, "Two sites"): gains >= 0, a wave impedance > 0
    **{f"coupling.{k}": ("float", NONNEG) for k in ("K_s", "D_s", "K_m", "D_m", "B_m", "k_ff", "C_2", "C_3", "z",
                                                    "a_filter", "dv_max")},
    "wave.b": ("float", POS),
}


def test_the_oracle_covers_every_key():
    assert sorted(ORACLE) == sorted(f"{s}.{f.name}" for s, f in FIELDS)


def _allowed(name, value) -> bool:
    kind, rule = ORACLE[name]
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "str":
        return isinstance(value, str) and rule(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return False
    if kind == "int" and not float(value).is_integer():
        return False
    return rule(value)


@settings(max_examples=400, deadline=None)
@given(key=KEYS, value=VALUES)
def test_a_value_is_taken_exactly_or_refused_naming_the_key(key, value):
    section, f = key
    name = f"{section}.{f.name}"
    try:
        sc = LIFT.replace({name: value})
    except ValueError as exc:
        assert name in str(exc), str(exc)
        assert not _allowed(name, value), f"{name} = {value!r} was refused: {exc}"
        return
    assert _allowed(name, value), f"{name} = {value!r} was accepted"
    got = getattr(getattr(sc, section), f.name)
    kind = {"int": int, "float": float, "float | None": float, "bool": bool}.get(f.type, str)
    assert got == value and type(got) is kind


@settings(max_examples=300, deadline=None)
@given(key=KEYS, text=st.text(alphabet="0123456789.-+eEnaif x", max_size=8))
def test_cli_set_text_is_parsed_exactly_or_refused(key, text):
    """--set KEY=TEXT (the CLI's own parser and resolver): refused naming the key, or exactly that value."""
    section, f = key
    name = f"{section}.{f.name}"
    args = build_parser().parse_args(["run", "--set", f"{name}={text}"])
    try:
        sc = resolve_scenario(args)
    except ValueError as exc:
        assert name in str(exc), str(exc)
        return
    got = getattr(getattr(sc, section), f.name)
    assert _allowed(name, got), f"--set {name}={text!r} was accepted as {got!r}"
    if f.type == "bool":  # --set text for a switch: true/false, 1/0, yes/no
        assert got == (text.strip().lower() in ("true", "1", "yes")), (name, text, got)
        return
    expect = int(text) if f.type == "int" else float(text) if f.type in ("float", "float | None") else text.strip()
    assert got == expect and math.isfinite(got) if f.type != "str" else got == expect


def test_cli_bad_set_exits_2_without_running(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--set", "sim.duration=-3", "--out", str(out)]) == 2
    assert "sim.duration = -3.0: must be > 0" in capsys.readouterr().err and not out.exists()


def test_cli_observer_too_fast_for_the_period_exits_2(tmp_path, capsys):
    """The issue's repro is refused up front with one line naming the key, the period and the largest pole."""
    out = tmp_path / "r"
    assert main(["run", "--set", "observer.o_F=1900", "--set", "sim.control_dt=1e-3", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "observer.o_F = 1900 rad/s with a control period of 0.001 s" in err
    assert "need observer.o_F <= 666.667 rad/s" in err and "Traceback" not in err and not out.exists()


PROBES = [-1, 0, 0.0, 1e-8, 5e-8, 1e-5, 1e-4, 2e-4, 3e-4, 5e-4, 6e-4, 1e-3, 2e-3, 3.3e-3, 3.4e-3, 0.5, 0.9999, 1, 1.0, 2, 3, 4, 5,
          7, 8, 9, 2.5, 6666.0, 6667.0, 2e4, 2.1e4, math.inf, "ideal"]


def test_edge_values_are_taken_exactly_when_the_oracle_allows_them():
    """Deterministic probes at the documented edges (dt = 5e-4 vs the floor, 3.3 ms vs the observer, r = 8, ...),
    both ways: refused naming the key when the oracle says no, taken when it says yes."""
    for section, f in FIELDS:
        name = f"{section}.{f.name}"
        for value in PROBES:
            try:
                LIFT.replace({name: value})
                taken = True
            except ValueError as exc:
                assert name in str(exc), str(exc)
                taken = False
            assert taken == _allowed(name, value), f"{name} = {value!r}: taken {taken}"


def test_a_control_period_of_more_steps_than_a_run_can_have_is_refused_naming_the_key():
    """Found by hypothesis: sim.control_dt = 1.8e304 made control_dt / dt overflow round() (an OverflowError)."""
    import pytest

    for value in (1.8e304, 1e6):
        with pytest.raises(ValueError, match=r"sim.control_dt = .*: at most 2e8 physics steps"):
            preset("lift").replace({"sim.control_dt": value})
