"""Every result of a fixed set of runs, bit for bit as recorded (scripts/snapshot.py): a refactor changes none.

A change of results made on purpose rewrites the record (``python scripts/snapshot.py --write --only NAME``)
in the same commit, which says why.
"""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("snapshot", ROOT / "scripts" / "snapshot.py")
snapshot = importlib.util.module_from_spec(spec)
spec.loader.exec_module(snapshot)
RECORD = json.loads(snapshot.FILE.read_text())


@pytest.mark.parametrize("name", [r[0] for r in snapshot.RUNS])
def test_run_is_bit_for_bit_as_recorded(name):
    now = snapshot.run(name)
    assert now["status"] == "ok"
    assert now == RECORD[name], sorted(k for k in now if now[k] != RECORD[name].get(k))


def test_a_changed_bit_changes_the_fingerprint():
    import numpy as np

    import teleop_mj as tm

    r = tm.simulate(tm.preset("lift").replace({"sim.duration": 0.05}), "endob")
    fp = snapshot.fingerprint(r)
    r.signals["tau_m"][-1] = np.nextafter(r.signals["tau_m"][-1], np.inf)
    assert snapshot.fingerprint(r)["tau_m"] != fp["tau_m"]
