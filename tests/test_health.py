"""Run warnings (teleop_mj.health): each fires on a run it should, none on the default lift run."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from teleop_mj import health, metrics
from teleop_mj.cli import main
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate
from teleop_mj.result import Result

LIFT = preset("lift")
NO_ARTIFACTS = ["--no-video", "--no-rerun", "--no-figures"]


@pytest.fixture(scope="module")
def default_lift():
    r = simulate(LIFT, "endob")
    return r, metrics.compute(r)


def test_the_default_lift_run_has_no_warnings(default_lift):
    r, m = default_lift
    assert r.status == "ok" and health.check(r, m) == []


def test_the_lift_estimate_brackets_the_real_lift_off(default_lift):
    """The estimate from eq. (4) at rest comes before the real lift-off, within the slack allowed."""
    r, m = default_lift
    # by hand: the hand's steady force b_h s_h^r / lambda_h, scaled by 1 / beta, meets M_e g
    by_hand = -math.log(1 - 80.0 * 9.81 * 0.5 * 0.04 / (101.0 * 0.2))
    assert health.expected_lift_s(LIFT) == pytest.approx(by_hand) == pytest.approx(1.501, abs=1e-3)
    assert by_hand < m["lift_off_s"] < by_hand + health.LIFT_SLACK
    # the paper scenario cannot lift (f_e <= b_h A / (lambda_h beta) ~ 404 N < M_e g), nor a hand that never moves
    assert health.expected_lift_s(preset("paper")) is None
    assert health.expected_lift_s(LIFT.replace({"operator.s_ref_amp": 0.0})) is None


def test_a_noisy_force_sensor_run_is_flagged_three_ways(tmp_path, capsys):
    """The issue's case: 'ok', yet saturated most of the time, e_P ~ 0.1 m, and the body stays down."""
    out = tmp_path / "r"
    code = main(["run", "--set", "sensors.f_noise=0.5", "--duration", "3", "--out", str(out), *NO_ARTIFACTS])
    stdout, err = capsys.readouterr()
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["metrics"]["lifts"] == 0
    w = s["warnings"]
    assert len(w) == 3, w
    assert w[0].startswith("the motors were saturated") and "more than 5%" in w[0]
    assert w[1].startswith("the body never lifted") and "t ~ 1.50 s" in w[1]
    assert w[2].startswith("e_P is far above its usual level")
    frac = float(w[0].split(") ")[1].split("%")[0]) / 100
    assert frac > 0.5  # measured 72 % on this scenario
    # printed after the table, on stderr, one line each
    assert "| saturated_fraction |" in stdout
    lines = [ln for ln in err.splitlines() if ln.startswith("teleop-mj: warning: endob: ")]
    assert [ln.removeprefix("teleop-mj: warning: endob: ") for ln in lines] == w


def test_saturation_alone_is_flagged():
    """A smaller noise chatters the torques into the limit (~18 %) while the body still lifts."""
    r = simulate(LIFT.replace({"sensors.f_noise": 0.05, "sim.duration": 3.0}), "endob")
    m = metrics.compute(r)
    w = health.check(r, m)
    assert m["lifts"] == 1 and len(w) == 1 and w[0].startswith("the motors were saturated"), w


class _Result(SimpleNamespace):
    def __getitem__(self, key):
        return self.signals[key]

    samples, blocks, value = Result.samples, Result.blocks, Result.value  # health reads a run block by block


def fake(scenario, *, t_end=10.0, saturated=0.0, status="ok", warnings=None):
    """A stand-in for a Result: the signals health reads, with a chosen saturated fraction (at the end)."""
    t = np.arange(0.0, t_end, 1e-3)
    sat = (np.arange(t.size) >= t.size - round(saturated * t.size)).astype(float)
    return _Result(t=t, status=status, message="diverged at t = 1 s", scenario=scenario,
                   mujoco_warnings=warnings or {}, signals={"t": t, "saturated": sat})


QUIET = {"lifts": 1, "e_P_rms_steady": 2e-4, "e_F_rms_steady": 2e-3}


@pytest.mark.parametrize("frac, fires", [(0.04, False), (0.06, True)])
def test_the_saturation_threshold(frac, fires):
    w = health.check(fake(LIFT, saturated=frac), QUIET)
    assert bool(w) == fires and (not w or "6%" in w[0])


@pytest.mark.parametrize("t_end, lifts, fires", [(3.0, 0, True), (2.4, 0, False), (10.0, 1, False)])
def test_never_lifted_waits_for_the_estimate_and_its_slack(t_end, lifts, fires):
    w = health.check(fake(LIFT, t_end=t_end), {**QUIET, "lifts": lifts})
    assert bool(w) == fires and (not w or w[0].startswith("the body never lifted"))


def test_never_lifted_is_not_said_of_a_scenario_that_cannot_lift():
    assert health.check(fake(preset("paper")), {**QUIET, "lifts": 0}) == []


@pytest.mark.parametrize("key, value, fires", [("e_P_rms_steady", 9e-3, False), ("e_P_rms_steady", 2e-2, True),
                                               ("e_F_rms_steady", 0.9, False), ("e_F_rms_steady", 1.5, True),
                                               ("e_P_rms_steady", None, False)])
def test_the_tracking_thresholds(key, value, fires):
    w = health.check(fake(LIFT), {**QUIET, key: value})
    assert bool(w) == fires and (not w or w[0].startswith(key[:3] + " is far above its usual level"))


def test_a_diverged_run_and_mujoco_warnings_are_named():
    w = health.check(fake(LIFT, status="diverged", warnings={"mjWARN_BADQACC": 3}), QUIET)
    assert w[0].startswith("the run diverged (diverged at t = 1 s)") and "mjWARN_BADQACC x3" in w[1]


def test_a_real_diverged_run_records_why(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--out", str(out), "--set", "contact.K_h=1e8", "--duration", "2", "--quiet", *NO_ARTIFACTS]) == 4
    s = json.loads((out / "summary.json").read_text())
    assert s["warnings"][0].startswith("the run diverged (diverged at t = ")
    assert "warning" not in capsys.readouterr().err  # its stop line says it; the rest is in summary.json


def test_the_api_result_carries_the_warnings_the_cli_prints(tmp_path, capsys):
    """The issue's case: tm.simulate at a 5 ms delay said "ok", its motors saturated 98 % of the time (counting
    either site's computed torque; 34 % of the control steps have an applied torque at the limit).
    Result.health holds the CLI's warnings (the same list, from the same run), MuJoCo's stay apart."""
    import teleop_mj as tm

    sc = LIFT.replace({"sim.duration": 3.0, "channel.delay": 0.005})
    r = tm.simulate(sc, "endob", seed=0)
    assert r.status == "ok" and r.mujoco_warnings == {} and r.warnings is r.mujoco_warnings
    assert r.health[0].startswith("the motors were saturated") and "more than 5%" in r.health[0]
    assert float(r.health[0].split(") ")[1].split("%")[0]) > 20  # measured 34 % of applied torques
    assert r.health == health.check(r, r.metrics())
    out = tmp_path / "cli"
    assert main(["run", "--duration", "3", "--set", "channel.delay=0.005", "--quiet", "--out", str(out),
                 *NO_ARTIFACTS]) == 0
    printed = [ln.removeprefix("teleop-mj: warning: endob: ") for ln in capsys.readouterr().err.splitlines()
               if ln.startswith("teleop-mj: warning: endob: ")]
    assert printed == r.health == json.loads((out / "summary.json").read_text())["warnings"]
    # saved and loaded: as it was computed, not recomputed from a changed rule
    assert tm.save(r, tmp_path / "api")["warnings"] == r.health
    back = tm.Result.load(tmp_path / "api")
    assert back.health == r.health
    summary = json.loads((tmp_path / "api" / "summary.json").read_text())
    summary["warnings"] = ["as saved"]
    (tmp_path / "api" / "summary.json").write_text(json.dumps(summary))
    assert tm.Result.load(tmp_path / "api").health == ["as saved"]


def test_health_is_checked_afresh_for_a_changed_result(default_lift):
    r, _ = default_lift
    assert r.health == []
    stopped = r.replace(status="interrupted", message="interrupted by SIGINT at t = 5 s")
    assert stopped.health[0].startswith("the run interrupted (interrupted by SIGINT")
    assert r.health == []


def test_a_passivity_layer_that_let_its_balance_fall_is_warned():
    """endob-passive promises passivity at its ports without TDPA: E_net below minus one period's port energy is
    named; within it, or for a controller that promises nothing, no word."""
    from teleop_mj import health

    class R:
        controller = "endob-passive"
        scenario = type("S", (), {"passivity": type("P", (), {"tdpa": False})()})()

    m = {"E_net_min_J": -0.3, "E_step_max_J": 1e-3, "E_2port_min_J": -0.29}
    (w,) = health.passivity_warnings(R(), m)
    assert "passivity was not kept" in w and "-0.3 J" in w and "0.001 J" in w
    assert health.passivity_warnings(R(), {**m, "E_net_min_J": -5e-4}) == []
    R.controller = "endob-applied"
    assert health.passivity_warnings(R(), m) == []
