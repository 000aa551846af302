"""No stale law, and no needless compile: an edit to a law in teleop_mj/laws/ reaches both engines on the next
run with a warm JIT cache, and recompiles only the controller blocks that reach it (never the loop).

numba's own cache=True checks only the compiled function's own file; teleop_mj.engine.jitcache keys the loop's
cache on LOOP_SOURCES and each block's on the sources it reaches. Here a copy of the package is run, its cache
warmed, one law edited (the master's torque scaled by 0), and run again in a fresh process.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = """
import json
import numpy as np
import teleop_mj
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate
sc = preset("lift").replace({"sim.duration": 0.02})
rc = simulate(sc.replace({"sim.engine": "compiled"}), "endob")
rp = simulate(sc.replace({"sim.engine": "python"}), "endob")
print(json.dumps({"file": teleop_mj.__file__, "jit": rc.engine["jit"], "key": rc.engine["jit_key"],
                  "blocks": [(b["jit"], b["key"]) for b in rc.engine["blocks"]],
                  "tau_m": [float(np.abs(r["tau_m"]).sum()) for r in (rc, rp)],
                  "same": all(np.array_equal(rc.signals[k], rp.signals[k], equal_nan=True) for k in rp.signals)}))
"""
LAW = "teleop_mj/laws/torque_map.py"
LINE = "    tau_m = c.tm_uP * u_P + c.tm_uF * u_F\n"


def _run(tree: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # the tree's own cache
    env["PYTHONPATH"] = str(tree)
    out = subprocess.run([sys.executable, "-c", RUN], cwd=tree, env=env, check=True, capture_output=True, text=True)
    got = json.loads(out.stdout.splitlines()[-1])
    assert Path(got["file"]).is_relative_to(tree)  # the copy ran, not the installed package
    return got


def test_an_edited_law_reaches_both_engines_through_a_warm_cache(tmp_path):
    tree = tmp_path / "tree"
    shutil.copytree(ROOT / "teleop_mj", tree / "teleop_mj", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "assets", tree / "assets")
    _run(tree)  # warms the cache (compiles)
    warm = _run(tree)
    assert warm["jit"] == "cached" and warm["same"] and warm["tau_m"][0] == warm["tau_m"][1] > 0
    assert [jit for jit, _ in warm["blocks"]] == ["cached"]

    law = tree / LAW
    text = law.read_text()
    assert text.count(LINE) == 1, f"{LAW} no longer holds the line this test edits"
    law.write_text(text.replace(LINE, "    tau_m = 0.0 * (c.tm_uP * u_P + c.tm_uF * u_F)\n"))
    edited = _run(tree)
    assert edited["key"] == warm["key"] and edited["jit"] == "cached"  # the loop reaches no controller's law
    (jit, key), = edited["blocks"]
    assert jit == "compiled" and key != warm["blocks"][0][1]  # the law's block recompiled, on its new key
    assert edited["same"] and edited["tau_m"] == [0.0, 0.0]  # both engines run the new law, bit for bit


def test_the_loop_key_covers_every_source_the_loop_reaches_and_no_controller_law():
    """LOOP_SOURCES is what the loop's cache is keyed on: every file the compiled callback reaches must be in it
    (else an edit there would run stale), and no controller's law may be (else its edit would recompile the loop)."""
    pytest.importorskip("numba")
    from teleop_mj.engine import compiled, jitcache

    reached = {p.relative_to(jitcache.PACKAGE).as_posix() for p in jitcache.sources(compiled._callback)}
    assert reached <= set(jitcache.LOOP_SOURCES), sorted(reached - set(jitcache.LOOP_SOURCES))
    assert "engine/kernels.py" in reached and "laws/plant.py" in reached and "laws/channel.py" in reached
    for law in ("laws/tsm.py", "laws/observer.py", "laws/torque_map.py", "laws/architectures.py", "laws/passivity.py"):
        assert law not in jitcache.LOOP_SOURCES


def test_a_block_key_follows_its_own_sources_only():
    """The paper's law reaches tsm.py, not architectures.py; a TDPA half the reverse: each block's key is its own."""
    pytest.importorskip("numba")
    from teleop_mj.control import tdpa_blocks, tsm_blocks
    from teleop_mj.engine import jitcache

    def files(fn):
        return {p.name for p in jitcache.sources(fn)}

    assert {"tsm.py", "observer.py", "torque_map.py"} <= files(tsm_blocks.central_step)
    assert "architectures.py" not in files(tsm_blocks.central_step) and "kernels.py" not in files(tsm_blocks.paper_step)
    send, step, log = tdpa_blocks.functions("fm")
    assert {"architectures.py", "passivity.py", "wave.py"} <= files(step) and "tsm.py" not in files(step)
