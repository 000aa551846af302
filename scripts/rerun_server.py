"""A live Rerun receiver on this machine: the Rerun gRPC server, saving what arrives to an .rrd file.

    python scripts/rerun_server.py --save received.rrd [--port 0] [--timeout S]
    teleop-mj run --connect rerun+http://127.0.0.1:PORT/proxy ...     # in another shell

Starts the ``rerun`` executable of rerun-sdk as ``rerun --bind 127.0.0.1 --port PORT --save FILE``:
the gRPC message proxy a Viewer runs (re_grpc_server), listening on 127.0.0.1 only, writing every
message it receives to FILE instead of showing it. Prints the URL to pass to ``--connect`` on one
line of stdout once the port accepts connections, then waits until SIGTERM / Ctrl-C, or --timeout
seconds, and stops the server. Read the file back with teleop_mj.outputs.recording.read_scalars.

Why not ``rr.serve_grpc``: in rerun-sdk 0.41 it binds every interface (0.0.0.0) and has no bind
argument, and it only relays; it keeps nothing a test can read back.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HOST = "127.0.0.1"
START_TIMEOUT_S = 15.0
ATTEMPTS = 3  # a free port picked here can be taken before rerun binds it: try another


def rerun_executable() -> str:
    """The ``rerun`` CLI of the installed rerun-sdk: next to this interpreter, else on PATH."""
    for cand in (Path(sys.executable).parent / "rerun", Path(sys.executable).parent / "rerun.exe"):
        if cand.exists():
            return str(cand)
    found = shutil.which("rerun")
    if found is None:
        raise SystemExit("error: the `rerun` executable of rerun-sdk is not installed (pip install rerun-sdk)")
    return found


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex((HOST, port)) == 0


def start(save: Path, port: int) -> tuple[subprocess.Popen, int]:
    """The server process and its port, once it accepts connections."""
    exe = rerun_executable()
    for _ in range(ATTEMPTS):
        p_port = port or free_port()
        log = tempfile.TemporaryFile()  # not a pipe: a full pipe would block the server
        proc = subprocess.Popen([exe, "--bind", HOST, "--port", str(p_port), "--save", str(save)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log)
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline and proc.poll() is None:
            if listening(p_port):
                return proc, p_port
            time.sleep(0.05)
        stop(proc)
        log.seek(0)
        err = log.read().decode(errors="replace").strip().splitlines()
        if port:  # the port was asked for: no other to try
            break
    why = err[-1] if err else f"port {p_port} not listening after {START_TIMEOUT_S:g} s"
    raise SystemExit(f"error: the Rerun gRPC server did not start: {why}")


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", required=True, type=Path, help="the .rrd file to write what arrives to")
    ap.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: a free one)")
    ap.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds (0: never)")
    args = ap.parse_args(argv)
    done = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.append(True))
    proc, port = start(args.save, args.port)
    try:
        print(f"rerun+http://{HOST}:{port}/proxy", flush=True)
        deadline = time.monotonic() + args.timeout if args.timeout > 0 else float("inf")
        while not done and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop(proc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
