"""A run as a diagram (teleop_mj.control.diagram): blocks with ports, signals with a shape, wires; printed by
`teleop-mj controllers --diagram NAME`, written into summary.json, and the source of the compiled engine's
two-site sizes. And a plugin's factory is called once per run."""

import json
from pathlib import Path

import pytest

from teleop_mj.cli import main
from teleop_mj.control.diagram import Block, Diagram, Signal, build, sizes
from teleop_mj.engine import diagram as run_diagram
from teleop_mj.scenario import preset

ROOT = Path(__file__).resolve().parents[1]
NET = {"channel.delay": 0.002}


@pytest.mark.parametrize("name, over", [("endob", NET), ("endob-applied", {}), ("pp", {"passivity.tdpa": True}),
                                        ("pf", {}), ("4ch", {}), ("wave", {}),
                                        (f"{ROOT}/scripts/compiled_halves_example.py:factory", NET),
                                        (f"{ROOT}/scripts/my_controller.py:factory", NET)])
def test_the_diagram_gives_the_network_row_its_width(name, over):
    """The two-site path's sizes come from the diagram: payloads, the halves' own columns and E_net add up to the
    network columns the Python engine logs (TwoSites.NETWORK_COLUMNS)."""
    made = run_diagram(name, preset("lift").replace(over))
    z = sizes(made)
    from teleop_mj.engine.compiled import build_named

    c = build_named(preset("lift").replace(over), name)
    assert 6 + z["n_m"] + z["n_s"] + z["log_m"] + z["log_s"] + z["energy"] == len(c.NETWORK_COLUMNS)
    assert made.signal("forward.payload").fields == tuple(c.master.PAYLOAD)
    assert made.signal("backward.held") == made.signal("master.remote")  # what the master holds is what it reads
    assert z["energy"] == ("E_net" in c.NETWORK_COLUMNS)


def test_a_centralised_run_is_one_law_block():
    d = run_diagram("endob", preset("lift"))
    names = [b.name for b in d.blocks]
    assert "law" in names and "master" not in names and "forward" not in names and sizes(d) == {}
    assert ("sensors.master", "law.master") in d.wires and d.signal("law.master").shape == (4,)


def test_a_wire_between_ports_of_different_shapes_is_refused():
    a = Block("a", "source", outputs={"x": Signal.of("x", ("p", "q"))})
    b = Block("b", "sink", inputs={"x": Signal("x")})
    with pytest.raises(ValueError, match=r"wire a.x -> b.x joins shapes \(2,\) and \(\)"):
        Diagram("bad", (a, b), (("a.x", "b.x"),)).check()
    Diagram("good", (a, Block("c", "sink", inputs={"x": Signal.of("x", ("p", "q"))})), (("a.x", "c.x"),)).check()


def test_controllers_prints_the_diagram(capsys):
    assert main(["controllers", "--diagram", "pf", "--set", "passivity.tdpa=true"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("diagram of pf:")
    for block in ("master", "slave", "forward", "backward", "passivity_m", "passivity_s", "log"):
        assert f"  {block} " in out, block
    assert "master.payload -> forward.payload (s_m, ds_m, E_in_m)" in out
    assert "passivity_m.damping -> master.damping" in out


def test_summary_json_holds_the_diagram(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "--controller", "pp", "--set", "channel.delay=0.002", "--duration", "0.02", "--out", str(out),
                 "--quiet", "--no-video", "--no-rerun", "--no-figures"]) == 0
    d = json.loads((out / "summary.json").read_text())["diagram"]
    blocks = {b["name"]: b for b in d["blocks"]}
    assert d["name"] == "pp" and {"master", "slave", "forward", "backward", "passivity_m"} <= set(blocks)
    assert blocks["forward"]["inputs"]["payload"] == {"name": "payload_m", "shape": [3], "fields": ["s_m", "ds_m",
                                                                                                  "E_in_m"]}
    assert {"from": "backward.held", "to": "master.remote"} in d["wires"]


COUNTED = """
import os
from teleop_mj.control.plugins import CompiledLaw
import numpy as np
def step(c, x, m):
    return c[0] * (m.q_s - m.q_m), c[0] * (m.q_m - m.q_s)
def factory(scenario, *, l_m, l_s, dt):
    with open(os.environ["TELEOP_COUNT"], "a") as f:
        f.write("x")
    return CompiledLaw(step, (20.0,), np.zeros(1), name="counted")
"""


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_a_plugin_factory_is_called_once_per_run(tmp_path, monkeypatch, engine):
    plugin, count = tmp_path / "counted.py", tmp_path / "count"
    plugin.write_text(COUNTED)
    count.write_text("")
    monkeypatch.setenv("TELEOP_COUNT", str(count))
    assert main(["run", "--controller", f"{plugin}:factory", "--duration", "0.02", "--out", str(tmp_path / "r"),
                 "--set", f"sim.engine={engine}", "--quiet", "--no-video", "--no-rerun", "--no-figures"]) == 0
    assert count.read_text() == "x"
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["engine"]["name"] == ("compiled" if engine == "auto" else "python")


NEW_BUILTIN = '''
"""A built-in controller in one file: a PD position-position coupling as two compiled halves."""
from collections import namedtuple

import numpy as np

from teleop_mj.control.form import CompiledHalf
from teleop_mj.control.registry import two_sites

Gains = namedtuple("Gains", ("K", "D", "l", "l_other", "tau_max"))


def send(c, x, local):
    return local.q, local.dq


def step(c, x, local, remote, got):
    tau = c.K * (c.l_other * remote[0] - c.l * local.q) + c.D * (c.l_other * remote[1] - c.l * local.dq)
    return max(-c.tau_max, min(c.tau_max, tau))


def build(scenario, *, l_m, l_s, dt, seed):
    t = scenario.teleop.tau_max
    return two_sites(CompiledHalf("master", send, step, Gains(200.0, 20.0, l_m, l_s, t), np.zeros(0), ("q_m", "dq_m")),
                     CompiledHalf("slave", send, step, Gains(400.0, 40.0, l_s, l_m, t), np.zeros(0), ("q_s", "dq_s")),
                     scenario, name="pd-coupling", dt=dt, seed=seed)
'''


def test_a_new_builtin_controller_is_one_file_and_one_registration_line(tmp_path, monkeypatch):
    """docs/architecture.md's recipe: the file above and register(...) make a controller that runs on both engines,
    bit for bit, over the channel, with its diagram and compiled blocks."""
    import numpy as np

    from teleop_mj.control import registry
    from teleop_mj.engine import simulate

    (tmp_path / "pd_coupling.py").write_text(NEW_BUILTIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "CONTROLLERS", dict(registry.CONTROLLERS))
    monkeypatch.setattr(registry, "BUILDERS", dict(registry.BUILDERS))
    registry.register("pd-coupling", "a PD coupling in one file", "pd_coupling:build")  # the one line
    sc = preset("lift").replace({"sim.duration": 0.1, "channel.delay": 0.002})
    rc = simulate(sc, "pd-coupling", seed=1)
    rp = simulate(sc.replace({"sim.engine": "python"}), "pd-coupling", seed=1)
    assert rc.engine["name"] == "compiled" and rp.engine["name"] == "python" and rc.controller == "pd-coupling"
    assert [b["side"] for b in rc.engine["blocks"]] == ["master", "slave"]
    assert all(np.array_equal(rc.signals[k], rp.signals[k], equal_nan=True) for k in rp.signals)
    assert np.abs(rc.signals["tau_s"]).sum() > 0 and "pd-coupling" in registry.describe()


def test_compiled_halves_with_their_own_columns_give_the_same_network_row_on_the_python_engine():
    """The TDPA halves' compiled form (log and energy declared) run as CompiledHalf objects on the Python engine:
    the network row TwoSites writes from their log() is the compiled engine's, bit for bit."""
    import numpy as np

    from teleop_mj.control.registry import two_sites
    from teleop_mj.engine import simulate
    from teleop_mj.engine.compiled import build_named

    sc = preset("lift").replace({"sim.duration": 0.3, "channel.delay": 0.01, "passivity.tdpa": True})
    dt = sc.sim.steps_per_control * sc.sim.dt
    master, slave = build_named(sc, "pf").compiled()
    assert master.log_names == ("F_c_m", "E_in_m", "E_out_m", "damping_m", "capped_m", "carried_m") and master.energy
    halves = two_sites(master, slave, sc, name="pf", dt=dt, seed=4)
    rp = simulate(sc.replace({"sim.engine": "python"}), halves, seed=4)
    rc = simulate(sc, "pf", seed=4)
    assert rc.engine["name"] == "compiled" and rp.engine["name"] == "python" and rp.status == "ok"
    assert set(rp.signals) == set(rc.signals) and "E_net" in rp.signals
    assert [k for k in rc.signals if not np.array_equal(rc.signals[k], rp.signals[k], equal_nan=True)] == []
