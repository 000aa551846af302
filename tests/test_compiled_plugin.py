"""A user's compiled law (teleop_mj.control.plugins.CompiledLaw): it runs inside the compiled engine, the same
file runs on the Python engine with the same bits, a warm cache never runs an old plugin, and a step numba
cannot compile is refused in one line."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teleop_mj.cli import main
from teleop_mj.control.plugins import CompiledLaw
from teleop_mj.engine import simulate
from teleop_mj.physics.geometry import L_M, L_S
from teleop_mj.scenario import preset

pytest.importorskip("numba")
ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "scripts" / "compiled_plugin_example.py"
SPEC = f"{EXAMPLE}:factory"


def _same(a, b) -> list[str]:
    """The signals that differ between two results (none: bit for bit)."""
    assert a.signals.keys() == b.signals.keys()
    return [k for k in a.signals if not np.array_equal(a.signals[k], b.signals[k], equal_nan=True)]


def _law(sc, **kw) -> CompiledLaw:
    """The example's law for this scenario (its factory's keywords: tau_f)."""
    return _module().factory(sc, l_m=L_M, l_s=L_S, dt=sc.sim.dt * sc.sim.steps_per_control, **kw)


def _module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("compiled_plugin_example", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("overrides", [{}, {"sensors.f_noise": 0.05, "sensors.q_noise": 1e-5, "sim.log_every": 3,
                                            "sim.compute_delay": 2}])
def test_the_example_runs_compiled_and_in_python_bit_for_bit(overrides):
    sc = preset("lift").replace({"sim.duration": 0.4, **overrides})
    rc = simulate(sc.replace({"sim.engine": "auto"}), SPEC, seed=3)
    rp = simulate(sc.replace({"sim.engine": "python"}), SPEC, seed=3)
    assert rc.engine["name"] == "compiled" and rc.engine["plugin_jit"] in ("compiled", "cached", "loaded")
    assert rp.engine["name"] == "python" and rc.status == rp.status == "ok"
    assert _same(rc, rp) == []
    assert np.abs(rc.signals["tau_m"]).sum() > 0 and np.abs(rc.signals["d_P_hat"]).sum() > 0  # logged outputs


def test_the_example_without_its_filter_is_the_builtin_endob_bit_for_bit():
    """The same law through the plugin's C function and through the kernels' own law_step: the call through
    the function pointer moves every input and output intact."""
    sc = preset("lift").replace({"sim.duration": 0.4, "sim.engine": "compiled", "sensors.f_noise": 0.05})
    plugin = simulate(sc, _law(sc, tau_f=0.0), seed=1)
    builtin = simulate(sc, "endob", seed=1)
    assert _same(plugin, builtin) == []
    filtered = simulate(sc, _law(sc), seed=1)  # the filter on: another run, so the test above can fail
    assert "tau_m" in _same(filtered, builtin) and filtered.engine["plugin_jit"] == "loaded"  # same code, new gains


def test_a_compiled_law_object_runs_on_both_engines_and_reset_restores_its_state():
    sc = preset("lift").replace({"sim.duration": 0.2})
    law = _law(sc)
    x0 = law.state.copy()
    rc = simulate(sc.replace({"sim.engine": "compiled"}), law)
    assert not np.array_equal(law.state, x0)  # the compiled step wrote the state in place
    rp = simulate(sc.replace({"sim.engine": "python"}), law)  # reset() first: the same run again
    assert _same(rc, rp) == []


def test_a_two_value_step_and_a_plain_python_plugin(tmp_path):
    f = tmp_path / "pd.py"
    f.write_text(
        "import numpy as np\n"
        "from teleop_mj.control.plugins import CompiledLaw\n"
        "def step(c, x, m):\n"
        "    x[0] += 1.0\n"
        "    return c[0] * (m.q_s - m.q_m) - c[1] * m.dq_m, c[0] * (m.q_m - m.q_s) - c[1] * m.dq_s\n"
        "def factory(scenario, *, l_m, l_s, dt):\n"
        "    return CompiledLaw(step, (20.0, 2.0), np.zeros(1), name='pd')\n")
    sc = preset("lift").replace({"sim.duration": 0.1})
    rc = simulate(sc, f"{f}:factory")
    rp = simulate(sc.replace({"sim.engine": "python"}), f"{f}:factory")
    assert rc.engine["name"] == "compiled" and _same(rc, rp) == [] and rc.controller == "pd"
    assert np.all(rc.signals["u_P"] == 0.0) and np.abs(rc.signals["tau_m"]).sum() > 0
    py = simulate(sc, f"{ROOT}/scripts/my_controller.py:factory")  # the Python form: the Python engine, as before
    assert py.engine["name"] == "python" and "Python plugin" in py.engine["reason"] and py.status == "ok"


def test_constants_that_are_not_numbers_are_refused():
    with pytest.raises(ValueError, match=r"constants\.b is a str"):
        from collections import namedtuple
        CompiledLaw(lambda c, x, m: (0.0, 0.0), namedtuple("C", "a b")(1.0, "x"), np.zeros(1))


BROKEN = """
import numpy as np
from teleop_mj.control.plugins import CompiledLaw
def step(c, x, m):
    gains = {"k": c[0]}  # a dict: numba cannot type it here
    return gains["k"] * m.q_m, object()
def factory(scenario, *, l_m, l_s, dt):
    return CompiledLaw(step, (1.0,), np.zeros(1))
"""


def test_a_step_numba_cannot_compile_is_one_line_naming_the_file(tmp_path, capsys):
    f = tmp_path / "broken.py"
    f.write_text(BROKEN)
    argv = ["run", "--controller", f"{f}:factory", "--out", str(tmp_path / "r"), "--duration", "0.05", "--quiet",
            "--no-video", "--no-rerun", "--no-figures"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert f"compiled plugin {f}" in err and "numba cannot compile step()" in err and "sim.engine=python" in err
    assert not (tmp_path / "r").exists()
    with pytest.raises(ValueError, match="numba cannot compile") as info:  # --debug: the whole story
        main([*argv, "--debug"])
    assert "TypingError" in repr(info.value.__cause__)
    # on the Python engine the same file runs (its object() is no torque: the run fails there, exit 4)
    assert main([*argv, "--set", "sim.engine=python"]) == 4


def test_controllers_says_how_each_runs(capsys):
    assert main(["controllers", SPEC, f"{ROOT}/scripts/my_controller.py:factory"]) == 0
    out = capsys.readouterr().out
    assert "endob      [built-in, compiled]" in out and "[plugin, compiled]" in out and "[plugin, Python]" in out
    assert "[built-in, Python only]" in out or "[built-in, compiled] position-position" in out


RUN = """
import json, sys
import numpy as np
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate
sc = preset("lift").replace({"sim.duration": 0.05})
spec = sys.argv[1] + ":factory"
rc = simulate(sc.replace({"sim.engine": "compiled"}), spec)
rp = simulate(sc.replace({"sim.engine": "python"}), spec)
print(json.dumps({"jit": rc.engine["jit"], "plugin_jit": rc.engine["plugin_jit"], "key": rc.engine["plugin_key"],
                  "tau_m": [float(np.abs(r["tau_m"]).sum()) for r in (rc, rp)],
                  "same": all(np.array_equal(rc.signals[k], rp.signals[k], equal_nan=True) for k in rp.signals)}))
"""
LINE = "    return tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat\n"


def _run(plugin: Path, cache: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", RUN, str(plugin)], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.splitlines()[-1])


def test_an_edited_plugin_reaches_both_engines_through_a_warm_cache(tmp_path):
    plugin = tmp_path / "mine.py"
    shutil.copy(EXAMPLE, plugin)
    cache = tmp_path / "cache"
    _run(plugin, cache)  # warms the cache
    warm = _run(plugin, cache)
    assert warm["plugin_jit"] == "cached" and warm["jit"] == "cached" and warm["same"]
    assert warm["tau_m"][0] == warm["tau_m"][1] > 0

    text = plugin.read_text()
    assert text.count(LINE) == 1, f"{EXAMPLE.name} no longer holds the line this test edits"
    plugin.write_text(text.replace(LINE, "    return 0.0 * tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat\n"))
    edited = _run(plugin, cache)
    assert edited["key"] != warm["key"] and edited["plugin_jit"] == "compiled"
    assert edited["jit"] == "cached"  # the engine's own callback does not depend on the plugin
    assert edited["same"] and edited["tau_m"] == [0.0, 0.0]  # both engines run the new step, bit for bit


HALVES = f"{ROOT}/scripts/compiled_halves_example.py:factory"


@pytest.mark.parametrize("channel", [{}, {"channel.delay": 0.01},
                                     {"channel.delay": 0.02, "channel.jitter": 0.005, "channel.loss": 0.02,
                                      "channel.rate_hz": 500}])
def test_compiled_halves_run_over_the_channel_as_my_controller_bit_for_bit(channel):
    """scripts/compiled_halves_example.py is scripts/my_controller.py's law in the compiled form: compiled, and on
    the Python engine, over a wire, a delay, and jitter with loss at a reduced packet rate, the same arrays as
    my_controller.py on the Python engine (the network's signals and the channel's counts too)."""
    sc = preset("lift").replace({"sim.duration": 0.5, "sensors.f_noise": 0.05, **channel})
    mine = simulate(sc.replace({"sim.engine": "python"}), f"{ROOT}/scripts/my_controller.py:factory", seed=2)
    python = simulate(sc.replace({"sim.engine": "python"}), HALVES, seed=2)
    compiled = simulate(sc, HALVES, seed=2)
    assert compiled.engine["name"] == "compiled" and "plugin_key" in compiled.engine
    for r in (python, compiled):
        assert r.network == mine.network and _same(r, mine) == [] and r.channel == mine.channel
    assert np.abs(compiled.signals["tau_s"]).sum() > 0


def test_a_half_whose_send_does_not_match_its_payload_is_refused_in_one_line(tmp_path, capsys):
    f = tmp_path / "halves.py"
    f.write_text(open(ROOT / "scripts" / "compiled_halves_example.py").read().replace(
        "    return local.q, local.dq\n", "    return local.q, local.dq, local.f\n"))
    code = main(["run", "--controller", f"{f}:factory", "--out", str(tmp_path / "r"), "--duration", "0.05",
                 "--quiet", "--no-video", "--no-rerun", "--no-figures"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"compiled plugin {f}: the master half's send_master() returns 3 values where its PAYLOAD names 2" in err
