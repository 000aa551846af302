"""Parameters and scenarios: validation that names the key, presets, --set strings, TOML files, describe()."""

import dataclasses
import math
import re

import pytest

from teleop_mj import params as P
from teleop_mj.scenario import PRESETS, describe, load, parse_set, preset

LIFT = preset("lift")

BAD = [  # (overrides, key the message must name)
    ({"tsm.gamma_p": 4}, "tsm.gamma_p"),                       # even
    ({"tsm.gamma_p": 3, "tsm.gamma_q": 3}, "tsm.gamma_p"),     # q < p < 2q fails
    ({"tsm.gamma_p": 7, "tsm.gamma_q": 3}, "tsm.gamma_p"),
    ({"tsm.gamma_q": -3}, "tsm.gamma_q"),
    ({"tsm.rho_1": 1.0}, "tsm.rho_1"),
    ({"tsm.rho_2": 0}, "tsm.rho_2"),
    ({"tsm.K_P": -1}, "tsm.K_P"),
    ({"tsm.c_1": 0.0}, "tsm.c_1"),
    ({"observer.o_P": 0}, "observer.o_P"),
    ({"observer.r": 0}, "observer.r"),
    ({"observer.r": 9}, "observer.r"),
    ({"observer.r": 2.5}, "observer.r"),
    ({"operator.M_h": 0}, "operator.M_h"),
    ({"body.M_e": -80}, "body.M_e"),
    ({"sim.dt": 0}, "sim.dt"),
    ({"sim.dt": math.nan}, "sim.dt"),
    ({"sim.dt": math.inf}, "sim.dt"),
    ({"sim.dt": 0.01}, "sim.dt"),                              # too coarse for the contact stiffness
    ({"sim.duration": 0}, "sim.duration"),
    ({"teleop.alpha": 0}, "teleop.alpha"),
    ({"teleop.tau_max": -500}, "teleop.tau_max"),
    ({"plant.kinematics": "banana"}, "plant.kinematics"),
    ({"plant.kinematics": 3}, "plant.kinematics"),
    ({"plant.da_s": 1.5}, "plant.da_s"),
    ({"sim.control_every": 1.5}, "sim.control_every"),
    ({"sim.control_every": 0}, "sim.control_every"),
    ({"teleop.beta": "abc"}, "teleop.beta"),
    ({"observer.r": "three"}, "observer.r"),
    ({"teleop.beta": True}, "teleop.beta"),
    ({"sim.control_every": False}, "sim.control_every"),
    ({"sensors.q_noise": -1e-3}, "sensors.q_noise"),
]


@pytest.mark.parametrize("overrides, key", BAD, ids=[f"{k}={list(o.values())}" for o, k in BAD])
def test_bad_values_raise_naming_the_key(overrides, key):
    with pytest.raises(ValueError, match=re.escape(key)):
        LIFT.replace(overrides)


@pytest.mark.parametrize("item, key", [
    ("tsm.rho_1=1.0", "tsm.rho_1"),
    ("sim.dt=nan", "sim.dt"),
    ("sim.dt=inf", "sim.dt"),
    ("teleop.beta=abc", "teleop.beta"),
    ("sim.control_every=2.5", "sim.control_every"),
    ("observer.r=0", "observer.r"),
    ("plant.kinematics=banana", "plant.kinematics"),
])
def test_bad_set_strings_raise_naming_the_key(item, key):
    with pytest.raises(ValueError, match=re.escape(key)):
        LIFT.replace(parse_set([item]), from_text=True)


def test_set_strings_are_parsed_to_the_field_types():
    s = LIFT.replace(parse_set([" teleop.beta = 0.05", "observer.r=4", "plant.kinematics=ideal", "sim.dt=5e-5"]),
                     from_text=True)
    assert s.teleop.beta == 0.05 and s.observer.r == 4 and isinstance(s.observer.r, int)
    assert s.plant.kinematics == "ideal" and s.sim.dt == 5e-5
    assert LIFT.teleop.beta == 0.04 and LIFT.observer.r == 3       # the original is untouched


def test_numbers_are_coerced_to_the_field_types():
    s = LIFT.replace({"sim.control_every": 2.0, "teleop.alpha": 1, "tsm.gamma_p": 7, "tsm.gamma_q": 5})
    assert s.sim.control_every == 2 and isinstance(s.sim.control_every, int)
    assert s.teleop.alpha == 1.0 and isinstance(s.teleop.alpha, float)
    assert s.tsm.gamma == 7 / 5


@pytest.mark.parametrize("item", ["teleop.beta", "=0.05", "  =1"])
def test_parse_set_needs_key_equals_value(item):
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_set([item])


@pytest.mark.parametrize("key", ["tsm.nope", "nosection.x", "noDot", "tsm.SECTION"])
def test_unknown_keys_raise_naming_the_key(key):
    with pytest.raises(ValueError, match=re.escape(f"unknown key {key!r}")):
        LIFT.replace({key: 1.0})


def test_dataclasses_validate_directly():
    with pytest.raises(ValueError, match="tsm.rho_1"):
        dataclasses.replace(P.TSM(), rho_1=1.0)
    with pytest.raises(ValueError, match="observer.o_F"):
        P.Observer(o_F=-1.0)


def test_presets():
    paper = preset("paper")
    assert LIFT.name == "lift" and paper.name == "paper"
    assert LIFT.teleop.beta == 0.04 and paper.teleop.beta == 0.1
    for s in (LIFT, paper):
        assert s.teleop.alpha == 0.2 and s.teleop.tau_max == 500.0
        t = s.tsm
        assert (t.gamma, t.c_1, t.eta_1, t.rho_1, t.K_P) == (5 / 3, 5.0, 10.0, 0.5, 10.0)
        assert (t.eta_2, t.rho_2, t.K_F) == (50.0, 0.5, 20.0)
        assert (s.observer.r, s.observer.o_P, s.observer.o_F) == (3, 100.0, 200.0)
    # the presets differ only in beta (and the name)
    assert dataclasses.replace(paper, name="lift", teleop=LIFT.teleop) == LIFT
    with pytest.raises(ValueError, match="'nope'.*lift, paper"):
        preset("nope")


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_load_toml_overrides_and_names_by_stem(tmp_path):
    s = load(write(tmp_path, "stiff_paper.toml", 'preset = "paper"\n[tsm]\nK_P = 12\n[observer]\nr = 4\n'))
    assert s.name == "stiff_paper"
    assert s.teleop.beta == 0.1 and s.tsm.K_P == 12.0 and s.observer.r == 4
    s = load(write(tmp_path, "beta.toml", "[teleop]\nbeta = 0.05\n"))         # default preset: lift
    assert s.name == "beta" and s.teleop.beta == 0.05 and s.tsm.K_P == 10.0
    assert load("paper") == preset("paper")


@pytest.mark.parametrize("name, text, match", [
    ("broken.toml", "[teleop\nbeta = 0.05\n", "not valid TOML"),
    ("unknown.toml", "[tsm]\nnope = 1\n", "unknown key 'tsm.nope'"),
    ("nosection.toml", "[gains]\nK_P = 1\n", "unknown key 'gains.K_P'"),
    ("toplevel.toml", "beta = 0.05\n", "top-level key 'beta'"),
    ("badword.toml", '[teleop]\nbeta = "abc"\n', "teleop.beta"),
    ("boolean.toml", "[teleop]\nbeta = true\n", "teleop.beta"),
    ("range.toml", "[tsm]\nrho_1 = 1.5\n", "tsm.rho_1"),
    ("preset.toml", 'preset = "nope"\n', "unknown scenario preset 'nope'"),
    ("presetnum.toml", "preset = 3\n", "preset must be a string"),
])
def test_bad_toml_raises_naming_the_file(tmp_path, name, text, match):
    spec = write(tmp_path, name, text)
    with pytest.raises(ValueError, match=re.escape(name)) as info:
        load(spec)
    assert re.search(match, str(info.value))


def test_toml_string_for_a_number_is_a_wrong_type(tmp_path):
    spec = write(tmp_path, "string.toml", '[teleop]\nbeta = "0.05"\n')
    with pytest.raises(ValueError, match=re.escape("string.toml") + ".*teleop.beta"):
        load(spec)


def test_load_folder_missing_file_and_unknown_name(tmp_path):
    (tmp_path / "folder.toml").mkdir()
    with pytest.raises(ValueError, match="folder.toml.*is a folder"):
        load(str(tmp_path / "folder.toml"))
    with pytest.raises(ValueError, match="cannot read scenario file .*missing.toml"):
        load(str(tmp_path / "missing.toml"))
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        load("nope")


def test_describe_lists_every_key_and_preset():
    text = describe()
    for name in PRESETS:
        assert re.search(rf"^\s+{name}\s", text, re.M)
    keys = [f"{section}.{f.name}" for section, cls in P.SECTIONS.items() for f in dataclasses.fields(cls)]
    assert len(keys) > 50
    for key in keys:
        assert re.search(rf"^\s+{re.escape(key)}\s", text, re.M), key


@pytest.mark.parametrize("over, match", [
    ({"sim.control_dt": 1e-4, "sim.dt": 3e-5}, "sim.dt = 3e-05 is not a whole fraction of the control period"),
    ({"sim.control_dt": 5e-5, "sim.dt": 1e-4}, "is not a whole fraction"),
    ({"sim.control_dt": 2e-4, "sim.control_every": 2}, "give one of the two"),
    ({"sim.duration": 1e-5}, "must be at least one step"),
])
def test_control_period_must_be_a_whole_number_of_steps(over, match):
    with pytest.raises(ValueError, match=re.escape(match)):
        LIFT.replace(over)


def test_control_period_in_seconds():
    sc = LIFT.replace({"sim.control_dt": 5e-4, "sim.dt": 5e-5})
    assert sc.sim.steps_per_control == 10
    assert LIFT.sim.steps_per_control == 1 and LIFT.replace({"sim.control_every": 3}).sim.steps_per_control == 3


def test_unreadable_scenario_file(tmp_path, monkeypatch):
    """As root every file is readable: simulate the permission error the way the OS reports it."""
    spec = write(tmp_path, "locked.toml", "[teleop]\nbeta = 0.05\n")

    def denied(self, *a, **k):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(type(tmp_path), "read_text", denied)
    with pytest.raises(ValueError, match=r"cannot read scenario file .*locked.toml.*: Permission denied"):
        load(spec)


# ---------------------------------------------------------------- observer poles against the control period
def test_observer_too_fast_for_the_control_period_is_refused():
    """The issue's repro: o_F T = 1.9 passed the old o T < 2, saturated 65% of the time and diverged at 1.06 s.
    The limit is o T <= min(1, 2/r) (teleop_mj.control.observer): 666.667 rad/s for r = 3 at T = 1 ms."""
    with pytest.raises(ValueError) as exc:
        LIFT.replace({"observer.o_F": 1900, "sim.control_dt": 1e-3})
    msg = str(exc.value)
    assert msg.startswith("observer.o_F = 1900 rad/s with a control period of 0.001 s")
    assert "observer.r = 3" in msg and "114x" in msg and "need observer.o_F <= 666.667 rad/s" in msg


@pytest.mark.parametrize("r", range(1, 9))
def test_scenario_and_observer_agree_on_the_pole_limit(r):
    """Every order up to 8, around the limit: the scenario refuses exactly what ENDOB refuses (both use the
    closed form in o T and r; eigenvalues of the r = 8 companion matrix are off by ~1% in round-off)."""
    from teleop_mj.control.observer import ENDOB, binomial_gains

    T = 1e-3
    o_max = min(1.0, 2.0 / r) / T  # the documented limit, restated
    for f in (0.3, 0.999, 1.0, 1.001, 1.2, 1.9 / min(1.0, 2.0 / r)):
        o = f * o_max
        try:
            LIFT.replace({"observer.r": r, "observer.o_F": o, "sim.control_dt": T})
            scenario_ok = True
        except ValueError as exc:
            assert "observer.o_F" in str(exc)
            scenario_ok = False
        try:
            ENDOB(binomial_gains(r, o), T)
            observer_ok = True
        except ValueError:
            observer_ok = False
        assert scenario_ok == observer_ok == (f <= 1.0), (r, f)


def test_default_scenarios_fit_the_pole_limit():
    for name in PRESETS:
        sc = preset(name)
        assert sc.observer.o_F * sc.sim.dt * sc.sim.steps_per_control <= 2.0 / sc.observer.r
    LIFT.replace({"sim.control_dt": 5e-4})  # the README's coarser period


# ---------------------------------------------------------------- the floor's time constant against the step
def test_floor_timeconst_below_two_steps_is_refused():
    """MuJoCo silently clamps a solref time constant to 2 dt: the documented rule is enforced instead."""
    with pytest.raises(ValueError, match=re.escape("body.floor_timeconst = 0.0005 s with sim.dt = 0.0004 s: must be"
                                                   " >= 2 sim.dt = 0.0008 s")):
        LIFT.replace({"body.floor_timeconst": 5e-4, "sim.dt": 4e-4})
    with pytest.raises(ValueError, match=r"^body\.floor_timeconst = 0\.001 s with sim\.dt = 0\.001 s"):
        LIFT.replace({"sim.dt": 1e-3})
    assert LIFT.replace({"body.floor_timeconst": 2e-4}).body.floor_timeconst == 2e-4  # exactly 2 dt


def test_describe_says_nominal_keys_create_no_mismatch():
    """nominal.a_mn = 6 scales the true a_m too (a_m = a_mn (1 + da_m cos pi t)): say so, point to plant.*."""
    text = " ".join(describe().split())
    assert "changing those nominal.* keys changes plant and controller together and creates no model mismatch" in text
    assert "use the plant.* multiples" in text


def test_nominal_lever_keys_move_the_true_plant_with_the_controller():
    """What the note says, checked on the plant: the true inertia follows nominal.a_mn."""
    from teleop_mj.physics.plant import LiftPlant

    a6 = LiftPlant(LIFT.replace({"nominal.a_mn": 6.0, "sim.duration": 0.01})).true_inertia(0.0)[0]
    assert a6 == pytest.approx(6.0 * (1 + LIFT.plant.da_m))
