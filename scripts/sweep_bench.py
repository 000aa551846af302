"""Sweep throughput, in one run: points per minute on 1 and 2 pool workers, and the Dask executor
(a LocalCluster on 127.0.0.1) against the pool at the same number of workers.

    python scripts/sweep_bench.py [--points 24] [--duration 2] [--repeats 1]

Each configuration runs the same short points (lift, endob, sim.duration 2 s by default) into a fresh
folder, timed from the command's start to its end (worker start-up included: a sweep pays it
once). The machine's own ceiling is measured too: two busy pure-Python processes against one.
The Dask overhead per point is (Dask time - pool time) / points, start-up included, and again
without it (the cluster's and the pool's start-up measured by a 1-point sweep each).
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from teleop_mj.sweep import command


CORES: dict[str, float] = {}  # CPU time of the sweep's processes / wall time, per configuration


def _cpu() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def timed(sweep_file: Path, out: Path, *extra: str, label: str = "") -> float:
    t0, c0 = time.perf_counter(), _cpu()
    code = command.main(["sweep", str(sweep_file), "--out", str(out), "--quiet", *extra])
    if code != 0:
        raise SystemExit(f"sweep failed with exit code {code}")
    wall = time.perf_counter() - t0
    if label:  # the workers are children, counted once they have exited (at the sweep's end)
        CORES[label] = max(CORES.get(label, 0.0), (_cpu() - c0) / wall)
    return wall


def _burn(n: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i
    return time.perf_counter() - t0


def machine_ratio(n: int = 10_000_000) -> float:
    """What two busy processes get here against one (pure Python loops, no sweep): the ceiling of
    any 2-worker speed-up on this machine now (2.0 on two free cores; less on shared or SMT ones)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.map(_burn, [1000, 1000])  # started
        one = pool.apply(_burn, (n,))
        two = max(pool.map(_burn, [n, n]))
    return 2 * one / two


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=24)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=1, help="rounds of the three sweeps, interleaved (best of each)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)

        def file(n: int) -> Path:
            f = tmp / f"s{n}.toml"
            f.write_text(f'controllers = ["endob"]\n[set]\n"sim.duration" = {args.duration!r}\n'
                         f'[random]\nn = {n}\n"plant.da_m" = [0.0, 0.3]\n')
            return f

        many, one = file(args.points), file(1)
        runs = {"pool1": ("--workers", "1"), "pool2": ("--workers", "2"),
                "dask2": ("--executor", "dask", "--workers", "2")}
        t: dict[str, float] = {}
        ceilings = []
        for r in range(args.repeats):  # interleaved, best of each: the load of a shared machine drifts
            ceilings.append(machine_ratio())
            for k, extra in runs.items():
                t[k] = min(t.get(k, float("inf")), timed(many, tmp / f"{k}-{r}", *extra, label=k))
        ceilings.append(machine_ratio())
        t["pool_start"] = timed(one, tmp / "p0", "--workers", "1")
        t["dask_start"] = timed(one, tmp / "d0", "--executor", "dask", "--workers", "1")
    n = args.points
    ppm = {k: 60 * n / t[k] for k in ("pool1", "pool2", "dask2")}
    print(f"{n} points of lift/endob, sim.duration {args.duration:g} s")
    print("| executor | workers | wall [s] | points/min | cores used (CPU time / wall) |")
    print("|---|---|---|---|---|")
    for k, label, w in (("pool1", "local pool", 1), ("pool2", "local pool", 2), ("dask2", "dask LocalCluster", 2)):
        print(f"| {label} | {w} | {t[k]:.1f} | {ppm[k]:.1f} | {CORES.get(k, float('nan')):.2f} |")
    print(f"speed-up, 2 workers / 1: {ppm['pool2'] / ppm['pool1']:.2f}x; two busy processes against one on"
          f" this machine, before and after each round (pure Python, no sweep):"
          f" {', '.join(f'{c:.2f}x' for c in ceilings)}")
    over = (t["dask2"] - t["pool2"]) / n
    start = t["dask_start"] - t["pool_start"]
    print(f"Dask overhead per point against the pool (2 workers): {over * 1e3:+.0f} ms with start-up,"
          f" {(t['dask2'] - t['pool2'] - start) / n * 1e3:+.0f} ms without"
          f" (1-point sweeps: pool {t['pool_start']:.1f} s, Dask {t['dask_start']:.1f} s)")


if __name__ == "__main__":
    main()
