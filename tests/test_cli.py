"""The command line, in-process: exit codes, one-line messages, files written, --out never overwritten."""

import json
import subprocess
import sys

import numpy as np
import pytest

import teleop_mj
from teleop_mj import scenario
from teleop_mj.cli import main
from teleop_mj.result import SIGNALS

NO_ARTIFACTS = ["--no-video", "--no-rerun", "--no-figures"]
SHORT = ["--duration", "0.3", "--quiet", *NO_ARTIFACTS]


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("teleop-mj: error: ")
    return lines[0]


def test_run_writes_timeseries_and_summary(tmp_path, capsys):
    out = tmp_path / "r"
    code, stdout, _ = run_cli(capsys, "run", "--out", str(out), "--duration", "0.3", "--set", "teleop.beta=0.05",
                              *NO_ARTIFACTS)
    assert code == 0
    assert "| e_P_max_steady |" in stdout and str(out) in stdout  # 0.3 s: no lift, the steady window
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.npz"]
    ts = np.load(out / "timeseries.npz")
    assert set(ts.files) == set(SIGNALS)
    n = len(ts["t"])
    assert n == 3000 and all(len(ts[k]) == n for k in ts.files)
    assert set(np.unique(ts["contact_h"])) <= {0, 1}
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["scenario"] == "lift" and s["controller"] == "endob"
    assert s["parameters"]["teleop"]["beta"] == 0.05 and s["steps"] == 3000 and s["dt_s"] == 1e-4
    assert s["versions"]["mujoco"] and s["sim_wall_s"] > 0 and s["realtime_factor"] > 0
    assert "--set teleop.beta=0.05" in s["command"]
    for key in ("e_P_max_after_1s", "e_P_rms_lifted", "e_F_max_lifted", "lift_off_s", "touch_down_s", "s_e_max_m",
                "f_e_max_N", "tau_m_absmax", "tau_s_absmax", "saturated_fraction", "tau_m_total_variation",
                "tau_s_total_variation", "d_P_est_rms_after_1s", "d_F_est_rms_after_1s"):
        assert key in s["metrics"]


def test_same_command_same_arrays(tmp_path, capsys):
    for name in ("a", "b"):
        assert main(["run", "--out", str(tmp_path / name), "--seed", "3", "--set", "sensors.f_noise=0.01", *SHORT]) == 0
    a, b = np.load(tmp_path / "a" / "timeseries.npz"), np.load(tmp_path / "b" / "timeseries.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)


def test_existing_out_is_never_overwritten_without_force(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "mine.txt").write_text("precious")
    code, _, err = run_cli(capsys, "run", "--out", str(out), *SHORT)
    assert code == 2 and "exists and is not empty" in one_line_error(err) and "--force" in err
    # --force replaces earlier results only, never a folder of anything else
    code, _, err = run_cli(capsys, "run", "--out", str(out), "--force", *SHORT)
    assert code == 2 and "holds no teleop_mj results" in one_line_error(err)
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    (out / "mine.txt").unlink()
    assert main(["run", "--out", str(out), "--seed", "1", *SHORT]) == 0
    first = json.loads((out / "summary.json").read_text())
    assert main(["run", "--out", str(out), "--force", "--seed", "2", *SHORT]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.npz"]
    assert json.loads((out / "summary.json").read_text())["seed"] == 2 != first["seed"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folders left
    assert oct(out.stat().st_mode & 0o777) != oct(0o700)  # a result folder, not a private temp dir


@pytest.mark.parametrize("where", [".", ".."])
def test_out_is_never_the_current_folder_or_a_parent(tmp_path, capsys, monkeypatch, where):
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "sub")
    (tmp_path / "sub" / "summary.json").write_text("{}")
    code, _, err = run_cli(capsys, "run", "--out", where, "--force", *SHORT)
    assert code == 2 and "is the current folder or one of its parents" in one_line_error(err)
    assert (tmp_path / "sub" / "summary.json").exists()


def test_an_empty_existing_out_is_fine(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["run", "--out", str(tmp_path / "empty"), *SHORT]) == 0


@pytest.mark.parametrize("argv, message", [
    (["run", "--set", "tsm.rho_1=1.5"], "tsm.rho_1 = 1.5: must be in the open interval (0, 1)"),
    (["run", "--set", "teleop.nope=1"], "unknown key 'teleop.nope'"),
    (["run", "--set", "teleop.beta"], "expected KEY=VALUE"),
    (["run", "--set", "teleop.beta=abc"], "teleop.beta = 'abc': must be a number"),
    (["run", "--controller", "pid"], "unknown controller 'pid': choose one of endob, ndob, baseline, endob-applied, ndob-applied, pp, pf, 4ch, wave"),
    (["run", "--duration", "0"], "--duration '0': must be a positive finite number"),
    (["run", "--dt=-1e-4"], "--dt '-1e-4': must be a positive finite number"),
    (["run", "--dt", "nan"], "--dt 'nan': must be a positive finite number"),
    (["run", "--scenario", "moon"], "unknown scenario 'moon'"),
    (["run", "--scenario", "missing.toml"], "cannot read scenario file 'missing.toml'"),
    (["run", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["run", "--seed", "-1"], "--seed '-1': must be a whole number >= 0"),
    (["compare", "--seed", "-1"], "--seed '-1': must be a whole number >= 0"),
    (["run", "--seed", "1.5"], "--seed '1.5': must be a whole number >= 0"),
    (["compare", "--controllers", "endob,pid"], "unknown controller 'pid'"),
    # the network (issue 8): each refused before anything is simulated, naming the key and the fix
    (["run", "--set", "channel.delay=-0.01"], "channel.delay = -0.01: must be >= 0"),
    (["run", "--set", "channel.jitter=-1"], "channel.jitter = -1.0: must be >= 0"),
    (["run", "--set", "channel.loss=1"], "channel.loss = 1.0: must be in [0, 1)"),
    (["run", "--set", "channel.loss=-0.1"], "channel.loss = -0.1: must be in [0, 1)"),
    (["run", "--set", "channel.rate_hz=300"], "channel.rate_hz = 300 Hz does not divide the control rate 10000 Hz"),
    (["run", "--set", "passivity.tdpa=true"], "passivity.tdpa = true with controller 'endob'"),
    (["run", "--controller", "wave", "--set", "wave.b=0"], "wave.b = 0.0: must be > 0"),
    (["run", "--set", "passivity.tdpa=on"], "passivity.tdpa = 'on': must be true or false (or 1/0, yes/no)"),
    (["run", "--controller", "wave", "--set", "wave.b=-5"], "wave.b = -5.0: must be > 0"),
    (["walk"], "invalid choice: 'walk'"),
    ([], "the following arguments are required"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    code, stdout, err = run_cli(capsys, *argv, *(["--out", str(tmp_path / "x")] if argv[:1] in (["run"], ["compare"]) else []))
    assert code == 2
    assert message in one_line_error(err)
    assert not (tmp_path / "x").exists()


def test_bad_toml_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[teleop\nbeta = 1")
    code, _, err = run_cli(capsys, "run", "--scenario", str(bad), *SHORT)
    assert code == 2 and "is not valid TOML" in one_line_error(err)


def test_an_unknown_preset_in_a_toml_file_says_so(tmp_path, capsys):
    f = tmp_path / "moon.toml"
    f.write_text('preset = "moon"\n')
    code, _, err = run_cli(capsys, "run", "--scenario", str(f), *SHORT)
    line = one_line_error(err)
    assert code == 2 and f"scenario file {str(f)!r}: unknown scenario preset 'moon' (its `preset` key): choose one of lift," in line
    assert "give a .toml file" not in line


def test_a_file_that_is_not_utf8_is_named(tmp_path, capsys):
    f = tmp_path / "latin1.toml"
    f.write_bytes('[body]\n# Körper\nM_e = 90.0\n'.encode("latin-1"))
    code, _, err = run_cli(capsys, "run", "--scenario", str(f), *SHORT)
    line = one_line_error(err)
    assert code == 2 and f"scenario file {str(f)!r} is not UTF-8 text (byte 0xf6 at offset 10)" in line


def test_a_file_without_preset_starts_from_lift_and_says_so(tmp_path, capsys):
    f = tmp_path / "plain.toml"
    f.write_text("[body]\nM_e = 70.0\n")
    out = tmp_path / "r"
    assert main(["run", "--scenario", str(f), "--out", str(out), *SHORT]) == 0
    p = json.loads((out / "summary.json").read_text())["parameters"]
    assert p["body"]["M_e"] == 70.0 and p["teleop"]["beta"] == 0.04 == scenario.preset("lift").teleop.beta
    assert "starts from ``lift``" in scenario.load.__doc__
    assert main(["run", "--help"]) == 0
    assert "(lift if the file names none)" in " ".join(capsys.readouterr().out.split())


def test_duration_and_dt_override_the_file_and_set(tmp_path, capsys):
    """Precedence, last wins: preset < file < --set < --duration/--dt; --help says so."""
    f = tmp_path / "long.toml"
    f.write_text("[sim]\nduration = 5.0\ndt = 1e-4\n")

    def resolved(*extra):
        out = tmp_path / f"r{len(list(tmp_path.iterdir()))}"
        assert main(["run", "--scenario", str(f), "--out", str(out), "--quiet", *NO_ARTIFACTS, *extra]) == 0
        return json.loads((out / "summary.json").read_text())["parameters"]["sim"]

    assert resolved("--set", "sim.duration=0.2")["duration"] == 0.2
    sim = resolved("--set", "sim.duration=0.3", "--duration", "0.1", "--set", "sim.dt=1e-4", "--dt", "2e-4")
    assert sim["duration"] == 0.1 and sim["dt"] == 2e-4
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "overrides sim.duration of the scenario and of --set" in text
    assert "overrides sim.dt of the scenario and of --set" in text
    assert "preset < .toml file < --set < --duration/--dt" in text


def test_version(capsys):
    import tomllib
    from pathlib import Path

    expected = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["version"]
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"teleop-mj {expected}"
    s_version = teleop_mj.__version__
    assert s_version == expected


def test_toml_scenario_overrides_and_is_named_after_the_file(tmp_path, capsys):
    f = tmp_path / "heavy.toml"
    f.write_text('preset = "paper"\n[body]\nM_e = 90.0\n')
    out = tmp_path / "r"
    assert main(["run", "--scenario", str(f), "--out", str(out), *SHORT]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "heavy" and s["parameters"]["body"]["M_e"] == 90.0
    assert s["parameters"]["teleop"]["beta"] == 0.1


def test_compare_writes_one_run_per_controller_and_a_table(tmp_path, capsys):
    out = tmp_path / "c"
    code, stdout, _ = run_cli(capsys, "compare", "--controllers", "endob,baseline", "--duration", "0.3", "--out", str(out),
                              *NO_ARTIFACTS)
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["baseline", "comparison.json", "comparison.md", "endob"]
    for c in ("endob", "baseline"):
        assert (out / c / "summary.json").exists() and (out / c / "timeseries.npz").exists()
    comp = json.loads((out / "comparison.json").read_text())
    assert comp["controllers"] == ["endob", "baseline"] and set(comp["metrics"]) == {"endob", "baseline"}
    md = (out / "comparison.md").read_text()
    assert "| metric | unit | endob | baseline |" in md and "| e_P_max_steady |" in md
    assert "| metric | unit | endob | baseline |" in stdout
    assert comp["warnings"] == {"endob": [], "baseline": []}


def test_a_stop_during_the_comparisons_artifacts_shows_what_was_saved(tmp_path, capsys, monkeypatch):
    from teleop_mj import runner

    def stop(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "write_compare_artifacts", stop)
    out = tmp_path / "c"
    code, stdout, err = run_cli(capsys, "compare", "--controllers", "endob,baseline", "--duration", "0.2",
                                "--out", str(out), *NO_ARTIFACTS)
    assert code == 130 and "interrupted by SIGINT" in err and "Traceback" not in err
    assert "| metric | unit | endob | baseline |" in stdout and f"results: {out}" in stdout
    comp = json.loads((out / "comparison.json").read_text())
    assert comp["artifacts"] == {"interrupted": "SIGINT"} and set(comp["status"].values()) == {"ok"}


def test_scenarios_lists_presets_and_keys(capsys):
    code, stdout, _ = run_cli(capsys, "scenarios")
    assert code == 0
    for needle in ("lift", "paper", "teleop.beta", "observer.o_P", "rad/s", "plant.kinematics", "geometric, ideal"):
        assert needle in stdout


def test_help_exits_0(capsys):
    assert main(["run", "--help"]) == 0
    assert "--controller" in capsys.readouterr().out


def test_python_dash_m_entry_point(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "teleop_mj", "run", "--set", "sim.dt=x", "--out", str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "teleop-mj: error: sim.dt = 'x': must be a number"


def test_debug_after_the_subcommand_shows_the_traceback(tmp_path):
    from teleop_mj.cli import main

    with pytest.raises(ValueError, match="channel.delay = 'abc': must be a number"):
        main(["run", "--set", "channel.delay=abc", "--debug", "--out", str(tmp_path / "x")])


@pytest.mark.parametrize("command, folder", [("run", "runs/<scenario>-<controller>-<time>/"),
                                             ("compare", "runs/<scenario>-compare-<time>/")])
def test_help_gives_the_real_default_folder(command, folder, capsys):
    assert main([command, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"output folder (default {folder})" in text
