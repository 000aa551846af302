"""summary.json says what its numbers are: every metric's unit (``units``, from teleop_mj.metrics.UNITS), which
wall time is which (the simulation's, the JIT's, the whole command's), and the figures an interruption left."""

from __future__ import annotations

import json

import pytest

from teleop_mj import metrics
from teleop_mj.cli import main
from teleop_mj.engine import simulate
from teleop_mj.outputs import figures
from teleop_mj.outputs.artifacts import Artifacts
from teleop_mj.runner import write_run
from teleop_mj.scenario import preset

NO_ARTIFACTS = ["--no-video", "--no-rerun", "--no-figures", "--quiet"]
# every family of metric: a lift with two operator cycles (per-cycle entries), two sites over a lossy
# channel with TDPA (the network's and the passivity controllers'), the paper's scenario (steady window)
RUNS = {
    "lift, 2 cycles": ("endob", {"operator.cycles": 2, "sim.duration": 3.0}),
    "pp over a lossy channel, TDPA": ("pp", {"channel.delay": 0.01, "channel.loss": 0.05, "passivity.tdpa": True,
                                             "sim.duration": 1.5}),
    "endob-applied, delayed": ("endob-applied", {"channel.delay": 0.002, "sim.duration": 1.5}),
    "paper": ("baseline", {"sim.duration": 1.5}),
}


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name, (controller, keys) in RUNS.items():
        sc = (preset("paper") if name == "paper" else preset("lift")).replace(keys)
        out[name] = simulate(sc, controller)
    return out


@pytest.mark.parametrize("name", RUNS)
def test_every_metric_has_a_unit(runs, name):
    """A new metric without an entry in teleop_mj.metrics.UNITS fails here, named."""
    m = metrics.compute(runs[name])
    units = metrics.units(m)
    assert set(units) >= set(m)
    assert [k for k, u in units.items() if u is None] == [], f"{name}: add these to teleop_mj.metrics.UNITS"
    if name == "lift, 2 cycles":
        assert m["cycles"] and units["start_s"] == "s"
    if name.startswith("pp"):
        assert units["E_net_min_J"] == "J" and units["tdpa_capped_fraction_m"] == "-"


def test_the_units_of_the_table_and_the_windows():
    assert metrics.unit("e_P_max_lifted") == metrics.unit("e_P_rms_steady") == metrics.unit("e_P_tip_max_after_1s") == "m"
    assert metrics.unit("e_F_rms_after_1s") == "N" and metrics.unit("d_F_est_rms_lifted") == "N/s"
    assert metrics.unit("e_P_max_sometimes") is None and metrics.unit("no_such_metric") is None


def test_summary_json_names_its_wall_times_and_units(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--out", str(out), "--duration", "0.5", *NO_ARTIFACTS]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "wall_s" not in s  # it did not say what it covered
    assert 0 < s["sim_wall_s"] < s["command_wall_s"]
    assert s["realtime_factor"] == pytest.approx(s["simulated_s"] / s["sim_wall_s"])
    assert s["engine"]["name"] == "compiled" and s["jit_load_s"] == pytest.approx(s["engine"]["compile_s"])
    assert s["sim_wall_s"] + s["jit_load_s"] <= s["command_wall_s"]
    assert s["units"] == metrics.units(s["metrics"]) and s["units"]["f_e_max_N"] == "N"
    s_py = json.loads(_run_python(tmp_path, capsys))
    assert s_py["jit_load_s"] is None  # the Python engine compiles nothing


def _run_python(tmp_path, capsys) -> str:
    out = tmp_path / "py"
    assert main(["run", "--out", str(out), "--duration", "0.05", "--set", "sim.engine=python", *NO_ARTIFACTS]) == 0
    return (out / "summary.json").read_text()


def test_the_figures_written_before_an_interruption_are_listed(tmp_path, monkeypatch):
    """Ctrl-C while the figures are drawn: the finished PNGs are in the folder and in summary.json."""
    result = simulate(preset("lift").replace({"sim.duration": 1.5}), "endob")
    drawn = []
    make = figures.make_figure

    def interrupted_at_the_third(fname, results, compare):
        if len(drawn) == 2:
            raise KeyboardInterrupt
        drawn.append(fname)
        return make(fname, results, compare)

    monkeypatch.setattr(figures, "make_figure", interrupted_at_the_third)
    s = write_run(tmp_path, result, command="test", art=Artifacts(figures=True, rerun=False, video=False))
    fig = s["artifacts"]["figures"]
    assert s["artifacts"]["interrupted"] == "SIGINT" and fig["interrupted"] == "SIGINT"
    assert fig["written"] == sorted(f"figures/{f}" for f in drawn) and len(drawn) == 2
    assert sorted(f"figures/{p.name}" for p in (tmp_path / "figures").iterdir()) == fig["written"]
    assert json.loads((tmp_path / "summary.json").read_text())["artifacts"] == s["artifacts"]
