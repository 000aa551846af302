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


def _allowed(f, value) -> bool:
    """The rule of params.py, restated: what a field accepts (before cross-field checks)."""
    if f.metadata.get("choices"):
        return value in f.metadata["choices"]
    if f.type == "bool":
        return isinstance(value, bool)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return False
    if f.type == "int" and not float(value).is_integer():
        return False
    return P._CHECKS[f.metadata["check"]][0](value)


@settings(max_examples=400, deadline=None)
@given(key=KEYS, value=VALUES)
def test_a_value_is_taken_exactly_or_refused_naming_the_key(key, value):
    section, f = key
    name = f"{section}.{f.name}"
    try:
        sc = LIFT.replace({name: value})
    except ValueError as exc:
        assert name in str(exc), str(exc)
        return
    assert _allowed(f, value), f"{name} = {value!r} was accepted"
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
    if f.type == "bool":
        assert text.strip().lower() in ("true", "false", "1", "0", "yes", "no")
        return
    expect = int(text) if f.type == "int" else float(text) if f.type in ("float", "float | None") else text.strip()
    assert got == expect and math.isfinite(got) if f.type != "str" else got == expect


def test_cli_bad_set_exits_2_without_running(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--set", "sim.duration=-3", "--out", str(out)]) == 2
    assert "sim.duration = -3.0: must be > 0" in capsys.readouterr().err and not out.exists()
