"""A fingerprint of today's results: sha256 of every array of a fixed set of runs, for refactors.

    python scripts/snapshot.py            # compare this tree's runs with tests/snapshots/runs.json
    python scripts/snapshot.py --write    # record them (only on purpose: a change of results)

Each run is a short scenario on one engine; its fingerprint hashes every signal of the Result
(network columns included) and the channel's statistics, so a refactor that changes one bit of
one array in one run shows here. tests/test_snapshot.py runs the same comparison.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

FILE = Path(__file__).resolve().parents[1] / "tests" / "snapshots" / "runs.json"

NET = {"channel.delay": 0.05, "channel.jitter": 0.005, "channel.loss": 0.01}
# (name, preset, controller, engine, settings); 2 s each (the lift has begun: contact, force loop, TDPA acts)
RUNS = (
    ("lift-endob", "lift", "endob", "compiled", {}),
    ("lift-endob-python", "lift", "endob", "python", {}),
    ("lift-ndob", "lift", "ndob", "compiled", {}),
    ("lift-baseline", "lift", "baseline", "compiled", {}),
    ("paper-endob", "paper", "endob", "compiled", {}),
    ("lift-endob-noise-delay", "lift", "endob", "compiled",
     {"sensors.q_noise": 1e-6, "sensors.f_noise": 0.01, "sim.compute_delay": 1}),
    ("lift-endob-decimated", "lift", "endob", "compiled", {"sim.log_every": 3, "sim.control_every": 2}),
    ("lift-endob-net", "lift", "endob", "compiled", {"channel.delay": 0.001}),
    ("lift-endob-applied-lossy", "lift", "endob-applied", "compiled", {**NET, "channel.delay": 0.002}),
    ("lift-ndob-applied-python", "lift", "ndob-applied", "python", {"channel.delay": 0.001, "channel.loss": 0.05}),
    ("lift-pp-tdpa", "lift", "pp", "compiled", {**NET, "passivity.tdpa": True}),
    ("lift-pp-tdpa-python", "lift", "pp", "python", {**NET, "passivity.tdpa": True}),
    ("lift-pf-tdpa", "lift", "pf", "compiled", {**NET, "passivity.tdpa": True}),
    ("lift-4ch-tdpa", "lift", "4ch", "compiled", {**NET, "passivity.tdpa": True, "coupling.C_2": 1.5}),
    ("lift-wave", "lift", "wave", "compiled", {"channel.delay": 0.05}),
    ("lift-pp-drift", "lift", "pp", "compiled",
     {"channel.delay": 0.02, "passivity.tdpa": True, "passivity.drift_comp": True, "channel.rate_hz": 1000.0}),
    ("lift-endob-multisine", "lift", "endob", "compiled", {"operator.excitation": "multisine"}),
    ("lift-plugin-halves", "lift", "scripts/compiled_halves_example.py:factory", "compiled", {"channel.delay": 0.001}),
    ("lift-plugin-law", "lift", "scripts/compiled_plugin_example.py:factory", "compiled", {}),
)
DURATION = 2.0


def fingerprint(result) -> dict:
    """{signal: sha256 of its float64 bytes} for every signal, plus the status and the channel's statistics."""
    out = {"status": result.status}
    for name in sorted(result.signals):
        a = np.ascontiguousarray(result.signals[name], dtype=np.float64)
        out[name] = hashlib.sha256(a.tobytes()).hexdigest()[:16]
    if result.channel:
        out["channel"] = hashlib.sha256(json.dumps(result.channel, sort_keys=True, default=str)
                                        .encode()).hexdigest()[:16]
    return out


def run(name: str) -> dict:
    import teleop_mj as tm

    _, preset, controller, engine, settings = next(r for r in RUNS if r[0] == name)
    root = Path(__file__).resolve().parents[1]
    if controller.startswith("scripts/"):
        controller = str(root / controller)
    sc = tm.preset(preset).replace({**settings, "sim.duration": DURATION, "sim.engine": engine})
    return fingerprint(tm.simulate(sc, controller, seed=1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="record this tree's fingerprints in " + str(FILE))
    ap.add_argument("--only", nargs="*", help="these runs only (names as in RUNS)")
    args = ap.parse_args(argv)
    names = args.only or [r[0] for r in RUNS]
    now = {n: run(n) for n in names}
    if args.write:
        old = json.loads(FILE.read_text()) if FILE.exists() else {}
        FILE.parent.mkdir(parents=True, exist_ok=True)
        FILE.write_text(json.dumps({**old, **now}, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(now)} runs to {FILE}")
        return 0
    old = json.loads(FILE.read_text())
    bad = 0
    for n, fp in now.items():
        diff = sorted(k for k in set(fp) | set(old.get(n, {})) if fp.get(k) != old.get(n, {}).get(k))
        print(f"{n:32s} {'same' if not diff else 'DIFFERS: ' + ', '.join(diff)}")
        bad += bool(diff)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
