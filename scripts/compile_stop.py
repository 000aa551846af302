"""How fast SIGINT / SIGTERM stop `teleop-mj run` while numba compiles (README, "The first run").

Each trial starts `python -m teleop_mj run` on a new, empty NUMBA_CACHE_DIR, waits for the compile notice on
stderr, waits DELAY s more (to land in different phases of the compile: typing, lowering, LLVM), sends the
signal and measures the wall time until the process has exited; it also checks the exit code and that no
output folder (nor a staging folder or lock beside it) was left.

    python scripts/compile_stop.py [--delays 0,3,10,20] [--signals SIGINT,SIGTERM]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTICE = "numba is compiling"


def trial(sig: signal.Signals, delay: float) -> tuple[int, float, list[str]]:
    with tempfile.TemporaryDirectory() as tmp:
        cache, work = Path(tmp, "cache"), Path(tmp, "work")
        cache.mkdir()
        work.mkdir()
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
        proc = subprocess.Popen([sys.executable, "-m", "teleop_mj", "run", "--no-video", "--no-rerun", "--no-figures",
                                 "--duration", "0.2", "--out", str(work / "r")], env=env, cwd=work,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        for line in proc.stderr:
            if NOTICE in line:
                break
        time.sleep(delay)
        if proc.poll() is not None:
            raise SystemExit(f"the compile ended within {delay} s of the notice: use shorter delays")
        sent = time.perf_counter()
        proc.send_signal(sig)
        proc.wait()
        took = time.perf_counter() - sent
        proc.stderr.close()
        return proc.returncode, took, sorted(p.name for p in work.iterdir())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--delays", default="0,3,10,20", help="s after the notice at which to send the signal")
    ap.add_argument("--signals", default="SIGINT,SIGTERM")
    args = ap.parse_args()
    worst = 0.0
    for name in args.signals.split(","):
        for delay in (float(d) for d in args.delays.split(",")):
            code, took, left = trial(signal.Signals[name], delay)
            worst = max(worst, took)
            print(f"{name} {delay:5.1f} s after the notice: exit {code} after {took:.3f} s; left behind: {left or 'nothing'}",
                  flush=True)
    print(f"slowest exit: {worst:.3f} s")


if __name__ == "__main__":
    main()
