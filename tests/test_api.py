"""The public API (import teleop_mj as tm), the README's session, and user controllers (plugins)."""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import teleop_mj as tm
from teleop_mj.control import plugins
from teleop_mj.control.sites import TwoSites
from teleop_mj.result import SIGNALS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = f"{ROOT}/scripts/my_controller.py:factory"
SHORT = tm.preset("lift").replace({"sim.duration": 0.3})


def test_the_namespace_is_small_and_lazy():
    code = "import sys, teleop_mj; print('mujoco' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
    assert set(tm.__all__) == {"Result", "Scenario", "compare", "controllers", "load_scenario", "preset", "presets",
                               "save", "simulate"}
    for name in tm.__all__:
        assert getattr(tm, name).__doc__, name


def test_simulate_save_load_metrics_round_trip(tmp_path):
    r = tm.simulate(SHORT, "endob", seed=0)
    summary = tm.save(r, tmp_path / "run")
    back = tm.Result.load(tmp_path / "run")
    for s in SIGNALS:
        assert np.array_equal(back[s], r[s]), s
    assert back.metrics() == summary["metrics"] == r.metrics()
    assert back.health == summary["warnings"] == r.health
    with pytest.raises(ValueError, match="exists and is not empty: give a new folder, or overwrite=True"):
        tm.save(r, tmp_path / "run")


def test_save_overwrites_only_an_earlier_result_and_only_when_asked(tmp_path):
    first = tm.simulate(SHORT, "endob", seed=0)
    second = tm.simulate(SHORT, "baseline", seed=0)
    tm.save(first, tmp_path / "run")
    with pytest.raises(ValueError, match="not empty"):
        tm.save(second, tmp_path / "run")
    assert tm.Result.load(tmp_path / "run").controller == "endob"  # refused: untouched
    tm.save(second, tmp_path / "run", overwrite=True)
    back = tm.Result.load(tmp_path / "run")
    assert back.controller == "baseline" and np.array_equal(back["tau_s"], second["tau_s"])
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["summary.json", "timeseries.npz"]
    # a folder of the user's own files is never replaced, overwrite or not
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(ValueError, match=r"save\(.*mine'\): .*holds no teleop_mj results.*overwrite=True"
                                         " replaces only earlier results"):
        tm.save(first, tmp_path / "mine", overwrite=True)
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
    tm.save(first, tmp_path / "new" / "nested")  # created with its parents
    assert (tmp_path / "new" / "nested" / "summary.json").is_file()


def test_compare_is_the_same_as_separate_runs():
    res = tm.compare(SHORT, ["endob", "baseline"], workers=1)
    assert list(res) == ["endob", "baseline"]
    assert np.array_equal(res["baseline"]["tau_s"], tm.simulate(SHORT, "baseline")["tau_s"])


def test_bad_seed_is_refused():
    with pytest.raises(ValueError, match="seed = -1: must be a non-negative integer"):
        tm.simulate(SHORT, "endob", seed=-1)


def test_load_scenario_from_a_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('preset = "paper"\n[body]\nM_e = 60.0\n')
    sc = tm.load_scenario(f)
    assert sc.body.M_e == 60.0 and sc.teleop.beta == 0.1


def test_readme_session_runs_as_written(tmp_path):
    """The README's "Python API" session, extracted from README.md and run in a fresh interpreter, twice in
    the same folder (a user runs it again): the second run replaces the first's result, and says what the
    health checks found (the 5 ms run saturates its motors)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("<!-- api-session -->")
    block = text[text.index("```python", start) + len("```python"): text.index("```", text.index("```python", start) + 9)]
    (tmp_path / "session.py").write_text(textwrap.dedent(block))  # as a user would: saved to a file and run
    outputs = []
    for _ in range(2):
        proc = subprocess.run([sys.executable, "session.py"], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
        assert proc.returncode == 0, proc.stderr[-2000:]
        outputs.append(proc.stdout)
    assert outputs[0] == outputs[1]  # same seed, same numbers; the printed controllers' list too
    assert "warning: the motors were saturated" in outputs[0]
    assert tm.Result.load(tmp_path / "my-run").health == [ln.removeprefix("warning: ") for ln in
                                                          outputs[0].splitlines() if ln.startswith("warning: ")]


# ---------------------------------------------------------------- your own controller

def test_the_example_controller_runs_over_a_wire_and_a_delayed_channel():
    sc = tm.preset("lift").replace({"sim.duration": 3.0})
    r = tm.simulate(sc, EXAMPLE)
    assert r.status == "ok", r.message
    assert r.metrics()["s_e_max_m"] > 0.05  # it lifts the body
    d = tm.simulate(sc.replace({"channel.delay": 0.01}), EXAMPLE)
    assert d.status == "ok" and d.network and d.channel["forward"]["delay_max_s"] == pytest.approx(0.01)


def _write(tmp_path, body: str) -> str:
    f = tmp_path / "ctl.py"
    f.write_text(textwrap.dedent(body))
    return f"{f}:factory"


def test_a_centralised_controller_by_module_path(tmp_path, monkeypatch):
    (tmp_path / "my_ctl_mod.py").write_text(textwrap.dedent("""
        class Hold:
            name = "hold"
            def reset(self): pass
            def step(self, m): return (0.5 + 8.0 * m.dq_m * 0 - 16 * m.q_m * 0, 0.5)
        def factory(scenario, *, l_m, l_s, dt):
            assert l_m == l_s == 0.5 and dt == 1e-4
            return Hold()
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    r = tm.simulate(SHORT, "my_ctl_mod:factory")
    assert r.status == "ok" and r.controller == "hold" and np.all(r["tau_m"] == 0.5)


@pytest.mark.parametrize("body, match", [
    ("x = 1\n", "has no attribute 'factory'"),
    ("factory = 3\n", "int object is not callable"),
    ("def factory(scenario, *, l_m, l_s, dt):\n    raise RuntimeError('boom')\n", "the factory raised RuntimeError: boom"),
    ("def factory(scenario, *, l_m, l_s, dt):\n    return object()\n", "lacks reset, step"),
    ("def factory(scenario, *, l_m, l_s, dt):\n    return (1, 2, 3)\n", "returned a tuple of 3"),
    ("import nonexistent_module_xyz\n", "cannot be imported: ModuleNotFoundError"),
])
def test_a_broken_factory_is_refused_before_the_run(tmp_path, body, match):
    with pytest.raises(ValueError, match=match):
        plugins.make(_write(tmp_path, body), SHORT, l_m=0.5, l_s=0.5, dt=1e-4)


@pytest.mark.parametrize("ret, match", [("(float('nan'), 0.0)", "expected two finite torques"),
                                        ("(1.0,)", "expected two finite torques"),
                                        ("1 / 0", "step\\(\\) raised ZeroDivisionError")])
def test_a_controller_that_misbehaves_mid_run_fails_with_partial_results(tmp_path, ret, match):
    spec = _write(tmp_path, f"""
        class C:
            def reset(self): self.k = 0
            def step(self, m):
                self.k += 1
                return (0.0, 0.0) if self.k < 100 else {ret}
        def factory(scenario, *, l_m, l_s, dt):
            return C()
    """)
    r = tm.simulate(SHORT, spec)
    assert r.status == "failed" and len(r.t) == 99
    assert r.message.startswith("failed at t = 0.0099 s: controller") and spec in r.message
    assert __import__("re").search(match, r.message)


def test_a_centralised_controller_is_refused_on_a_network(tmp_path):
    spec = _write(tmp_path, """
        class C:
            def reset(self): pass
            def step(self, m): return (0.0, 0.0)
        def factory(scenario, *, l_m, l_s, dt):
            return C()
    """)
    with pytest.raises(ValueError, match="is centralised .* cannot run over the network channel"):
        tm.simulate(SHORT.replace({"channel.delay": 0.01}), spec)


def test_site_halves_are_joined_by_the_channel():
    from teleop_mj.control.registry import build

    c = build(EXAMPLE, SHORT.replace({"channel.delay": 2e-3}), l_m=0.5, l_s=0.5, dt=1e-4)
    assert isinstance(c, TwoSites) and c.forward.delay == 2e-3


def test_an_installed_plugin_is_found_by_its_entry_point(tmp_path, monkeypatch, capsys):
    """A distribution that declares teleop_mj.controllers = {mine = pkg:factory} is named by 'mine'."""
    pkg = tmp_path / "site"
    (pkg / "my_plugin_pkg").mkdir(parents=True)
    (pkg / "my_plugin_pkg" / "__init__.py").write_text(
        "import importlib.util\n"
        f"_spec = importlib.util.spec_from_file_location('myc', {str(ROOT / 'scripts' / 'my_controller.py')!r})\n"
        "_mod = importlib.util.module_from_spec(_spec)\n_spec.loader.exec_module(_mod)\nfactory = _mod.factory\n")
    dist = pkg / "my_plugin_pkg-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-plugin-pkg\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[teleop_mj.controllers]\nmine = my_plugin_pkg:factory\n")
    monkeypatch.syspath_prepend(str(pkg))
    assert "mine" in plugins.installed()
    from teleop_mj.cli import main

    assert main(["controllers"]) == 0
    assert "mine       [plugin, Python] my_plugin_pkg:factory" in capsys.readouterr().out
    r = tm.simulate(SHORT, "mine")
    assert r.status == "ok" and r.network  # two site halves, over the (wire) channel


def test_compare_mixes_built_in_names_and_a_plugin(tmp_path, capsys):
    from teleop_mj.cli import main

    out = tmp_path / "cmp"
    code = main(["compare", "--controllers", f"endob,{EXAMPLE}", "--duration", "0.3", "--no-video", "--no-rerun",
                 "--no-figures", "--quiet", "--out", str(out)])
    assert code == 0
    import json

    comparison = json.loads((out / "comparison.json").read_text())
    assert comparison["status"] == {"endob": "ok", EXAMPLE: "ok"}
    # each run in its own folder inside --out, a plugin spec made a folder name (never a path elsewhere)
    assert (out / "endob" / "summary.json").exists() and (out / "my_controller-factory" / "summary.json").exists()
    assert not (ROOT / "scripts" / "my_controller.py:factory").exists()


def test_your_own_controller_in_a_sweep_and_in_transparency(tmp_path):
    from teleop_mj.analysis import command as transparency_command
    from teleop_mj.sweep import spec

    (tmp_path / "s.toml").write_text(f'controllers = ["endob", "{EXAMPLE}"]\n[set]\n"sim.duration" = 0.2\n')
    sweep = spec.load(tmp_path / "s.toml")
    assert EXAMPLE in sweep.controllers
    (tmp_path / "bad.py").write_text("def factory(:\n")
    (tmp_path / "b.toml").write_text(f'controllers = ["{tmp_path / "bad.py"}:factory"]\n')
    with pytest.raises(ValueError, match="cannot be imported: SyntaxError"):
        spec.load(tmp_path / "b.toml")
    assert transparency_command._controllers(f"endob,{EXAMPLE}", SHORT) == ["endob", EXAMPLE]
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        transparency_command._controllers("endob,nope", SHORT)
