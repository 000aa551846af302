"""teleop-mj margin: the integer bisection, the task verdict, the command end to end."""

import json

import pytest

from teleop_mj.analysis import margin
from teleop_mj.cli import main
from teleop_mj.scenario import preset


@pytest.mark.parametrize("boundary, hi", [(0, 50), (1, 50), (17, 50), (49, 50), (37, 1000), (3, 4)])
def test_bisection_finds_the_exact_boundary_of_a_step_function(boundary, hi):
    calls = []

    def passes(n):
        calls.append(n)
        return n <= boundary

    found = margin.largest_passing(passes, hi)
    assert found["largest"] == boundary and found["smallest_failing"] == boundary + 1
    assert [n for n, _ in found["probes"]] == calls and len(calls) <= 3 + hi.bit_length() + len(margin.CHECKS)
    assert found["monotone"]


def test_bisection_says_when_zero_fails_or_the_largest_passes():
    assert margin.largest_passing(lambda n: False, 20) == {"largest": None, "smallest_failing": 0, "monotone": True,
                                                           "probes": [(0, False)]}
    found = margin.largest_passing(lambda n: True, 20)
    assert found["largest"] == 20 and found["smallest_failing"] is None


def test_a_pass_above_a_failing_delay_does_not_make_a_margin():
    """Fails from 7 steps on, does the task again at 30-60 (a limit cycle that lifts): bisection alone lands on 60;
    the checks below it find the failure at 10 and the margin is 6, with the pass at 60 reported beside it."""
    found = margin.largest_passing(lambda n: n < 7 or 30 <= n <= 60, 100)
    assert found["largest"] == 6 and found["smallest_failing"] == 7
    assert found["monotone"] is False and found["largest_seen"] == 60
    row = {"rtt_margin_s": 1.2e-3, "rtt_first_fail_s": 1.4e-3, "monotone": False, "rtt_largest_passing_s": 12e-3}
    assert margin.cell(row) == "1.2 ms (passes again at 12 ms)"
    assert margin.cell(row, margin.OW) == "0.6 ms (passes again at 6 ms)"  # the one-way table


def test_the_checks_below_the_boundary_are_probed_in_order_and_a_failing_one_moves_it():
    """The exact probes of a run that fails at 7-29 steps and passes again at 30-60 (hi = 100): 0, 100, then the
    bisection 50 75 62 56 59 60 61 (lands on 60), then the checks below 60 in increasing order until one fails
    (1 2 5 pass, 10 fails), then the bisection between the largest pass below 10 (5) and 10: 7 fails, 6 passes."""
    found = margin.largest_passing(lambda n: n < 7 or 30 <= n <= 60, 100)
    assert [n for n, _ in found["probes"]] == [0, 100, 50, 75, 62, 56, 59, 60, 61, 1, 2, 5, 10, 7, 6]
    assert (found["largest"], found["smallest_failing"], found["largest_seen"]) == (6, 7, 60)
    # a monotone run: every check below the boundary (37) is probed once, in order, none at or above it, and a
    # check the bisection already probed is not probed again
    found = margin.largest_passing(lambda n: n <= 37, 1000)
    bisection = [0, 1000, 500, 250, 125, 62, 31, 46, 38, 34, 36, 37]
    assert [n for n, _ in found["probes"]] == bisection + [1, 2, 5, 10, 20]
    assert found["monotone"] and found["largest"] == 37
    # the checks are the ones given, sorted; a failing check's new boundary is below it
    found = margin.largest_passing(lambda n: n < 3 or 8 <= n, 20, checks=(40, 8, 3, 1))
    assert [n for n, _ in found["probes"]] == [0, 20, 1, 3, 2]
    assert (found["largest"], found["smallest_failing"], found["monotone"]) == (2, 3, False)


def test_the_probe_has_equal_delays_of_whole_control_steps():
    sc = preset("lift").replace({"sim.control_every": 2})
    p = margin.probe_scenario(sc, 7, tdpa=True, compute_delay=1, duration=3.0)
    assert p.channel.delay == p.channel.delay_back == 7 * 2e-4 and p.passivity.tdpa and p.sim.compute_delay == 1


class Fake:
    """What verdict reads of a Result."""

    def __init__(self, status="ok", **m):
        import numpy as np

        self.status, self.message, self.mujoco_warnings = status, "why", {}
        self.t = np.linspace(0, 1, 11)
        self.signals = {"saturated": np.zeros(11)}
        self._m = {"lifts": 1, "s_e_max_m": 0.15, "e_P_tip_rms_lifted": 1e-3, "e_F_rms_lifted": 1.0, **m}

    def __getitem__(self, k):
        return self.signals[k]

    def metrics(self):
        return self._m

    def blocks(self, names, size):  # Result.blocks: the whole run as one block
        yield {k: self.t if k == "t" else self.signals[k] for k in names}


@pytest.mark.parametrize("fake, passes, text", [
    (Fake(), True, "lifts"),
    (Fake(status="diverged"), False, "diverged"),
    (Fake(lifts=0), False, "no lift"),
    (Fake(s_e_max_m=0.01), False, "no lift"),
    (Fake(e_P_tip_rms_lifted=0.02), False, "e_P_tip"),
    (Fake(e_F_rms_lifted=6.0), False, "e_F"),
    (Fake(e_F_rms_lifted=None), False, "e_F"),
])
def test_the_verdict_applies_each_criterion(fake, passes, text):
    ok, why, _ = margin.verdict(fake, margin.Criteria())
    assert ok is passes and text in why


@pytest.mark.parametrize("fake, why", [
    (Fake(status="diverged"), "diverged: why"),
    (Fake(lifts=0), "no lift: s_e_max 0.15 m (needs >= 0.05 m)"),
    (Fake(s_e_max_m=0.01), "no lift: s_e_max 0.01 m (needs >= 0.05 m)"),
    (Fake(e_P_tip_rms_lifted=0.02), "e_P_tip_rms_lifted = 0.02 m (needs <= 0.01 m)"),
    (Fake(e_F_rms_lifted=6.0), "e_F_rms_lifted = 6 N (needs <= 5 N)"),
    (Fake(e_F_rms_lifted=None), "e_F_rms_lifted = None N (needs <= 5 N)"),
    (Fake(e_P_tip_rms_lifted=0.02, e_F_rms_lifted=6.0), "e_P_tip_rms_lifted = 0.02 m (needs <= 0.01 m)"),
    (Fake(), "lifts 0.15 m, RMS e_P_tip 0.001 m, RMS e_F 1 N"),
])
def test_the_verdict_says_which_criterion_failed_with_its_value_and_limit(fake, why):
    assert margin.verdict(fake, margin.Criteria())[1] == why


def test_each_row_reports_the_reason_of_its_first_failing_probe(monkeypatch):
    """margin_row on a fake engine whose RMS e_P_tip grows 2.1 mm per step of one-way delay: passes to 4 steps,
    fails from 5; the row's why_failed is the verdict at 5 steps (not at the bisection's other failures), and a
    run that passes again above a failure reports the failure the checks found."""
    import teleop_mj.engine

    def fake(e_P_tip):
        def simulate(sc, name, seed=0):
            f = Fake(e_P_tip_rms_lifted=e_P_tip(round(sc.channel.delay / T)))
            f.engine = {"name": "fake"}
            return f
        return simulate

    sc = preset("lift")
    T = sc.sim.dt * sc.sim.steps_per_control
    job = (sc, "pp", False, 0, {}, 1.0, 40, 0)
    monkeypatch.setattr(teleop_mj.engine, "simulate", fake(lambda m: 0.0021 * m))
    row = margin.margin_row(job)
    assert (row["one_way_steps"], row["rtt_first_fail_s"]) == (4, pytest.approx(10 * T))
    assert row["why_failed"] == "e_P_tip_rms_lifted = 0.0105 m (needs <= 0.01 m)"
    assert row["zero_delay"]["passed"] and row["zero_delay"]["one_way_steps"] == 0
    # fails at 5-19 (1.05 cm and up), passes from 20 (a fake limit cycle); bisection alone lands on 40 (passes)
    monkeypatch.setattr(teleop_mj.engine, "simulate", fake(lambda m: 0.0021 * m if 5 <= m < 20 else 1e-3))
    row = margin.margin_row(job)
    assert (row["one_way_steps"], row["monotone"], row["rtt_largest_passing_s"]) == (4, False, pytest.approx(80 * T))
    assert row["why_failed"] == "e_P_tip_rms_lifted = 0.0105 m (needs <= 0.01 m)"


def test_a_saturated_run_fails_the_verdict():
    import numpy as np

    f = Fake()
    f.signals["saturated"] = (np.arange(11) % 2).astype(float)
    ok, why, _ = margin.verdict(f, margin.Criteria())
    assert not ok and "saturated" in why


def test_margin_end_to_end_writes_table_json_and_figure(tmp_path, capsys):
    out = tmp_path / "m"
    code = main(["margin", "--controllers", "baseline,pp", "--tdpa", "off,on", "--compute-delay", "1",
                 "--max-rtt", "0.0008", "--duration", "2.5", "--lift-min", "0.02", "--out", str(out), "--quiet"])
    assert code == 0
    doc = json.loads((out / "margin.json").read_text())
    rows = {(r["controller"], r["tdpa"]): r for r in doc["rows"]}
    assert rows[("baseline", True)]["rtt_margin_s"] is None and "na" in rows[("baseline", True)]
    pp = rows[("pp", False)]
    assert pp["compute_delay"] == 1 and doc["max_rtt_s"] == pytest.approx(8e-4)
    # the bisection's answer agrees with its probes: the margin passed, the next one-way step failed
    by = {p["one_way_steps"]: p["passed"] for p in pp["probes"]}
    if pp["rtt_first_fail_s"] is None:
        assert by[4] and pp["one_way_steps"] == 4
    else:
        assert by[pp["one_way_steps"]] and not by[pp["one_way_steps"] + 1]
    assert doc["criteria"]["lift_min"] == 0.02
    assert (out / "margin.png").stat().st_size > 1000
    md = (out / "margin.md").read_text()
    assert "| baseline |" in md and "n/a" in md
    # both margins, each its own bisection over the same probes, and the task margin at thresholds +- 20 %
    st = pp["stability"]
    stable = {p["one_way_steps"]: p["stable"] for p in pp["probes"]}
    if st["rtt_first_fail_s"] is None:
        assert all(stable.values())
    else:
        assert stable[st["one_way_steps"]] and not stable[st["one_way_steps"] + 1]
    assert set(pp["task_sensitivity"]) == {"-0.2", "+0.2"}
    assert "stability margin / task margin" in md and "tightened" in md and "One-way delays" in md


@pytest.mark.parametrize("argv, text", [
    (["--tdpa", "maybe"], "--tdpa"),
    (["--compute-delay", "-1"], "--compute-delay"),
    (["--max-rtt", "0"], "--max-rtt"),
    (["--controllers", "nosuch"], "nosuch"),
    (["--workers", "0"], "--workers"),
])
def test_bad_input_is_one_line_and_exit_2(argv, text, tmp_path, capsys):
    code = main(["margin", *argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and text in err and "Traceback" not in err and not (tmp_path / "x").exists()


def test_an_existing_output_folder_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "full"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code = main(["margin", "--controllers", "baseline", "--tdpa", "off", "--compute-delay", "0",
                 "--max-rtt", "0.0002", "--duration", "0.5", "--out", str(out)])
    assert code == 2 and (out / "keep.txt").read_text() == "mine"


# ---------------------------------------------------------------- the stability criteria (issue 22, item 4)
class Probe:
    """What stability reads of a Result: 10 s at 1 kHz, a body lifted from 2 s to 8 s, quiet torques."""

    def __init__(self, status="ok"):
        import numpy as np
        from types import SimpleNamespace

        self.status, self.message, self.mujoco_warnings = status, "", {}
        self.sample_dt = 1e-3
        t = self.t = np.arange(10000) * 1e-3
        z = np.zeros_like(t)
        s_m = 0.01 * np.minimum(t, 5.0)
        f_h = np.full_like(t, -20.0)  # the hand pushes down while the master moves up: it puts energy in
        self.signals = {"t": t, "tau_m_applied": 100 + z, "tau_s_applied": 200 + z, "saturated": z.copy(),
                        "s_e": np.where((t > 2) & (t < 8), 0.1, 0.0), "s_m_tip": s_m, "f_h": f_h,
                        "E_2port": z.copy()}
        self.scenario = SimpleNamespace(teleop=SimpleNamespace(tau_max=500.0))

    def __getitem__(self, k):
        return self.signals[k]

    def oscillate(self, amp):
        import numpy as np

        self.signals["tau_s_applied"] = 200 + amp * np.sin(2 * np.pi * 50 * self.t)
        return self


def test_a_quiet_probe_is_stable():
    ok, why, seen = margin.stability(Probe())
    assert ok and "stable" in why and seen["E_hand_J"] == pytest.approx(20 * 0.05, rel=1e-9)


def test_a_growing_oscillation_is_a_limit_cycle_and_a_decaying_one_is_not():
    import numpy as np

    p = Probe()
    grow = 10 + 50 * (p.t - 5) / 5  # 10 -> 60 N m over the second half
    ok, why, seen = margin.stability(p.oscillate(np.where(p.t > 5, grow, 10)))
    assert not ok and why.startswith("growing limit cycle") and seen["osc_rms_late_Nm"] > seen["osc_rms_early_Nm"]
    ok, _, _ = margin.stability(Probe().oscillate(np.where(p.t > 5, 70 - grow, 60)))  # large but dying out
    assert ok
    ok, _, _ = margin.stability(Probe().oscillate(np.where(p.t > 5, grow / 10, 1)))  # growing, below the floor
    assert ok


def test_an_oscillation_at_a_touch_down_is_left_out():
    import numpy as np

    p = Probe()
    ok, _, _ = margin.stability(p.oscillate(np.where(np.abs(p.t - 8) < 0.4, 200.0, 0.0)))
    assert ok
    ok, why, _ = margin.stability(Probe().oscillate(np.where(np.abs(p.t - 9) < 0.4, 200.0, 0.0)))
    assert not ok and "limit cycle" in why


def test_a_cycle_held_at_the_torque_limit_is_unstable():
    p = Probe()
    p.signals["saturated"][p.t > 6] = (p.t[p.t > 6] * 1000 % 10 < 1)  # 10 % of the late steps
    ok, why, _ = margin.stability(p)
    assert not ok and "torque limit" in why


@pytest.mark.parametrize("E_min, stable", [(-0.05, True), (-0.2, False)])
def test_energy_generated_is_judged_against_the_hands_input(E_min, stable):
    p = Probe()
    p.signals["E_2port"][5000:] = E_min  # the hand put 1 J in
    ok, why, _ = margin.stability(p)
    assert ok is stable and (stable or "energy generated" in why)


def test_a_diverged_probe_is_unstable():
    ok, why, _ = margin.stability(Probe(status="diverged"))
    assert not ok and why.startswith("divergence")


def test_the_sensitivity_scales_the_thresholds_both_ways():
    c = margin.Criteria()
    loose, tight = margin.scaled(c, 0.2), margin.scaled(c, -0.2)
    assert loose.e_P_tip_max == pytest.approx(0.012) and loose.lift_min == pytest.approx(0.04)
    assert tight.e_F_max == pytest.approx(4.0) and tight.lift_min == pytest.approx(0.06)
    seen = {"lifts": 1, "s_e_max_m": 0.15, "e_P_tip_rms_lifted": 0.011, "e_F_rms_lifted": 1.0, "saturated_late": 0.0}
    assert not margin.judge(seen, c)[0] and margin.judge(seen, loose)[0]
