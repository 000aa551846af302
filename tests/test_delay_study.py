"""scripts/delay_study.py's own measurements: the oscillation of tau_s, TDPA's bound, the seeds' spread."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("delay_study", ROOT / "scripts" / "delay_study.py")
ds = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ds)


def test_oscillation_finds_a_saturated_limit_cycle_and_the_sampling_limit():
    t = np.arange(0, 10, 1e-4)
    square = 500.0 * np.sign(np.sin(2 * np.pi * 11.0 * t)) + 50.0 * t  # a slow load under an 11 Hz cycle
    osc = ds.oscillation(t, square)
    assert osc["f_Hz"] == pytest.approx(11.0, abs=0.12)
    assert osc["amp"] == pytest.approx(4 / np.pi * 500.0, rel=0.02)  # a square wave's fundamental
    alternating = 100.0 + 0.55 * (-1.0) ** np.arange(t.size)  # +-0.55 N m every step: 1.1 N m swings
    osc = ds.oscillation(t, alternating)
    assert osc["f_Hz"] == pytest.approx(5000.0)
    assert osc["amp"] == pytest.approx(0.55, rel=1e-6)
    assert osc["swing"] == pytest.approx(0.55)


def test_bound_marks_a_silent_breach_apart_from_a_warned_one():
    """The standard observer's promise: min(E_net + carried) >= -1e-9 J (rounding)."""
    assert ds.bound(True, -1e-10, False) == "held"
    assert ds.bound(True, -1e-8, True) == "warned"
    assert ds.bound(True, -1e-8, False) == "BROKEN"
    assert ds.bound(False, -1e-8, False) is None
    assert ds.bound(True, None, False) is None


def test_labels_are_one_way_delays():
    cases = ds.cases(10.0)
    sweep = {c["case"] for c in cases if c["group"] == "sweep"}
    assert {"0 ms", "0.1 ms (1 step)", "1 ms", "500 ms"} <= sweep and "1000 ms" not in sweep
    one = next(c for c in cases if c["case"] == "50 ms" and c["controller"] == "pp")
    assert one["overrides"]["channel.delay"] == 0.05 and one["rt_ms"] == 100


def test_stochastic_cases_run_over_seeds_and_rates_have_tdpa_off_rows():
    cases = ds.cases(10.0)
    lossy = [c for c in cases if c["group"] == "lossy"]
    for c in ds.LOSSY_PAPER + ds.CLASSIC:
        seeds = {x["seed"] for x in lossy if x["controller"] == c}
        assert len(seeds) >= 5
    rate = [c for c in cases if c["group"] == "rate"]
    assert {c["overrides"]["passivity.tdpa"] for c in rate} == {False, True}
    assert len(rate) == 2 * len({(c["case"], c["controller"]) for c in rate})


def test_spread_reports_mean_min_max():
    assert ds._spread([1.0, 2.0, 6.0]) == "3 [1, 6]"
    assert ds._spread([None, 2.0]) == "2"


def test_replot_flags_a_silent_breach(tmp_path):
    row = {"group": "sweep", "case": "0 ms", "controller": "pp", "seed": 0, "rt_ms": 0, "tdpa": True,
           "status": "ok", "diverged_at_s": None, "lifts": 1, "s_e_max_m": 0.2, "window": "lifted",
           "e_P_rms": 1e-3, "e_P_max": 2e-3, "e_F_rms": 4.0, "f_h_peak_N": 30.0, "drift_m": 1e-4,
           "saturated_fraction": 0.0, "E_net_min_J": -1e-3, "E_step_max_J": 1e-4, "capped_m": 0.0,
           "capped_s": 0.0, "passivity_warning": False, "bound": "BROKEN", "tau_s_f_Hz": 1.0,
           "tau_s_amp_Nm": 1.0, "tau_s_swing_Nm": 1.0}
    js = tmp_path / "delay_study.json"
    js.write_text(json.dumps({"command": "x", "wall_s": 1.0, "workers": 1, "rows": [row]}))
    (tmp_path / "delay_study.md").write_text(f"# note\n\n{ds.TABLES_BEGIN}\nold\n{ds.TABLES_END}\ntail\n")
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "delay_study.py"), "--replot", str(js),
                        "--out", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 1
    md = (tmp_path / "delay_study.md").read_text()
    assert md.startswith("# note") and md.rstrip().endswith("tail") and "old" not in md
    assert "1 fell below it silently" in md and "BROKEN" in md
    assert (tmp_path / "delay_study.png").stat().st_size > 0


def test_bad_replot_file_is_one_line(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "delay_study.py"), "--replot",
                        str(tmp_path / "none.json")], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
