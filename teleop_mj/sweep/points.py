"""A sweep's points (one scenario, controller and seed each) and running one of them into a table row.

Every point carries a key: a hash of its resolved settings (every parameter, the controller, the
seed), so a resumed sweep recognises the points it has done even when the sweep file grew (more
grid values, a larger random n: the random samples of a key do not depend on n or on the other keys).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import shutil
import tempfile
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teleop_mj import scenario as scenario_mod
from teleop_mj.errors import Interrupted
from teleop_mj.sweep.spec import Sweep

KEEP = ("metrics", "timeseries", "all")
# the columns every row has, before the swept keys and after them (then the metrics)
HEAD = ("point", "index", "controller", "seed")
TAIL = ("status", "message", "wall_s")


@dataclass(frozen=True)
class Point:
    index: int
    key: str
    scenario: Any  # teleop_mj.scenario.Scenario
    controller: str
    seed: int
    values: tuple[tuple[str, Any], ...]  # the swept keys' values, in the sweep's order
    keep: str | None = None  # KEEP, or None: no run folder
    folder: str | None = None
    command: str = "teleop-mj sweep"


def point_key(scenario, controller: str, seed: int) -> str:
    """Stable hash of what a run depends on (its name does not change the run)."""
    settings = scenario.to_dict()
    settings.pop("name", None)
    text = json.dumps({"parameters": settings, "controller": controller, "seed": seed}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def random_samples(sweep: Sweep) -> list[dict[str, float]]:
    """``sweep.n`` samples of the [random] keys; each key has its own stream of the sweep's seed."""
    columns = {}
    for key, (low, high) in sweep.random.items():
        rng = np.random.default_rng([sweep.random_seed, zlib.crc32(key.encode())])
        columns[key] = [float(v) for v in rng.uniform(low, high, size=sweep.n)]
    return [{k: columns[k][i] for k in columns} for i in range(sweep.n)]


def settings(sweep: Sweep) -> list[dict[str, Any]]:
    """Every combination of the grid, crossed with every random sample (grid keys first)."""
    combos = [dict(zip(sweep.grid, values)) for values in itertools.product(*sweep.grid.values())]
    samples = random_samples(sweep) if sweep.random else [{}]
    return [{**g, **r} for g in combos for r in samples]


def expand(sweep: Sweep, *, keep: str | None = None, out: Path | None = None,
           command: str = "teleop-mj sweep") -> list[Point]:
    """Every point, its scenario resolved and validated (ValueError naming the key, before any run)."""
    base = scenario_mod.load(sweep.scenario)
    try:
        base = base.replace(sweep.set)
    except ValueError as exc:
        raise ValueError(f"[set]: {exc}") from None
    for key, (low, high) in sweep.random.items():  # the whole closed range, not only the samples drawn
        for end in (low, high):
            try:
                base.replace({key: end})
            except ValueError as exc:
                raise ValueError(f"[random] {key!r} = [{low!r}, {high!r}]: {exc}") from None
    points = []
    for values in settings(sweep):
        try:
            sc = base.replace(values)
        except ValueError as exc:
            shown = ", ".join(f"{k} = {v!r}" for k, v in values.items())
            raise ValueError(f"the point {shown}: {exc}") from None
        for controller in sweep.controllers:
            for seed in sweep.seeds:
                key = point_key(sc, controller, seed)
                folder = str(out / "runs" / key) if keep and out is not None else None
                points.append(Point(index=len(points), key=key, scenario=sc, controller=controller, seed=seed,
                                    values=tuple(values.items()), keep=keep, folder=folder, command=command))
    return points


def base_row(p: Point) -> dict[str, Any]:
    return {"point": p.key, "index": p.index, "controller": p.controller, "seed": p.seed, **dict(p.values)}


def scalar_metrics(m: dict) -> dict[str, Any]:
    """The metrics that fit in a table cell (per-cycle lists are left to the run folders)."""
    return {k: v for k, v in m.items() if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))}


def run_point(p: Point) -> dict[str, Any]:
    """Simulate one point into its row. Never raises for the point's own failure: a point that raises
    becomes status "error" with the exception as message; "interrupted" rows are not results."""
    from teleop_mj import metrics
    from teleop_mj.engine import simulate

    t0 = time.perf_counter()
    row = base_row(p)
    found: dict[str, Any] = {}
    try:
        result = simulate(p.scenario, p.controller, seed=p.seed)
        status, message = result.status, result.message
        if status != "interrupted":
            try:
                found = scalar_metrics(metrics.compute(result))
            except Exception as exc:  # a run that stopped at once can leave too little to measure
                message = f"{message}; metrics failed: {type(exc).__name__}: {exc}".lstrip("; ")
            if p.keep:
                _keep(p, result)
    except (KeyboardInterrupt, Interrupted) as exc:
        status, message = "interrupted", f"interrupted by {getattr(exc, 'signal_name', 'SIGINT')}"
    except Exception as exc:
        status, message = "error", f"{type(exc).__name__}: {exc}"
    row.update(status=status, message=" ".join(str(message).split()), wall_s=time.perf_counter() - t0)
    row.update(found)
    return row


def _keep(p: Point, result) -> None:
    """The point's run folder, complete or absent: written beside it and renamed into place."""
    from teleop_mj.outputs.artifacts import NONE, Artifacts
    from teleop_mj.result import SIGNALS_FILE
    from teleop_mj.runner import write_run

    folder = Path(p.folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.partial-", dir=folder.parent))
    try:
        # "all": the figures and the recording too; never a video (minutes of rendering per point)
        art = Artifacts(figures=True, rerun=True, video=False) if p.keep == "all" else NONE
        write_run(tmp, result, command=f"{p.command}  # point {p.key}", art=art)
        if p.keep == "metrics":
            (tmp / SIGNALS_FILE).unlink()
        if folder.exists():  # a point run before a crash, whose row was never written
            shutil.rmtree(folder)
        os.rename(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
