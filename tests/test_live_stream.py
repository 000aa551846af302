"""--connect against a real receiver: the Rerun gRPC server (scripts/rerun_server.py) in a subprocess.

The server listens on 127.0.0.1 on a free port and saves what arrives; the run streams to it and
the test reads back the received file: every signal's entity path, and as many samples as the
run's own recording.rrd holds, with the same values.
"""

import json
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import cli
from teleop_mj.outputs.recording import SIGNAL_PATHS, read_scalars

HELPER = Path(__file__).resolve().parents[1] / "scripts" / "rerun_server.py"
ARRIVAL_TIMEOUT_S = 10.0


def _read_line(proc: subprocess.Popen, timeout: float) -> str:
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    if not sel.select(timeout):
        raise TimeoutError(f"the Rerun server printed no URL within {timeout:g} s")
    return proc.stdout.readline().strip()


@pytest.fixture
def receiver(request, tmp_path):
    """(URL, file the server saves to) of a Rerun gRPC server that is always stopped afterwards."""
    saved = tmp_path / "received.rrd"
    # its own process group: the finalizer stops the helper and the rerun server it started together
    proc = subprocess.Popen([sys.executable, str(HELPER), "--save", str(saved), "--timeout", "120"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)

    def stop():
        for sig, wait in ((signal.SIGTERM, 5), (signal.SIGKILL, 5)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait)
                break
            except subprocess.TimeoutExpired:
                continue
        for pipe in (proc.stdout, proc.stderr):
            pipe.close()

    request.addfinalizer(stop)
    url = _read_line(proc, 20.0)
    assert url.startswith("rerun+http://127.0.0.1:") and url.endswith("/proxy"), (url, proc.stderr)
    return url, saved


def _received(path: Path) -> dict:
    """The signals in the server's file so far ({} before the first recording message)."""
    if not path.exists():
        return {}
    try:
        return read_scalars(path)
    except (ValueError, RuntimeError):  # only the file header yet ("no recording store", "too small")
        return {}


def _arrived(path: Path, expected: dict) -> dict:
    """The signals received once they have all arrived with their sample counts (or at timeout)."""
    deadline = time.monotonic() + ARRIVAL_TIMEOUT_S
    got = {}
    while time.monotonic() < deadline:
        got = _received(path)
        if all(len(got.get(k, ((), ()))[0]) == len(v[0]) for k, v in expected.items()):
            return got
        time.sleep(0.2)
    return got


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the live file is still open on the server
def test_connect_streams_the_runs_signals_to_a_live_rerun_server(receiver, tmp_path):
    url, saved = receiver
    assert _received(saved) == {}  # nothing there before the run
    out = tmp_path / "run"
    code = cli.main(["run", "--duration", "0.2", "--no-video", "--no-figures", "--quiet", "--connect", url,
                     "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "viewer_error" not in summary["artifacts"]["rerun"]  # the stream was flushed to the server

    local = read_scalars(out / "recording.rrd")
    assert set(local) == set(SIGNAL_PATHS.values())
    n = len(local["signals/position/s_m"][0])
    assert n == 200  # 0.2 s of 1e-4 s control steps, decimated to the default 1 kHz
    remote = _arrived(saved, local)
    assert set(remote) == set(SIGNAL_PATHS.values())
    for entity in ("signals/position/s_m", "signals/position/s_s", "signals/force/f_h", "signals/error/e_P"):
        assert entity in remote
    for entity, (t, v) in local.items():
        assert len(remote[entity][0]) == n, entity
        np.testing.assert_array_equal(remote[entity][0], t, err_msg=entity)
        np.testing.assert_array_equal(remote[entity][1], v, err_msg=entity)


def test_connect_to_a_viewer_that_is_not_there_is_refused_before_the_run(tmp_path, capsys):
    """No viewer at the URL: exit 2 with one line naming it, before simulating; no folder is made."""
    import socket

    with socket.socket() as s:  # a port nothing listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        out = tmp_path / "run"
        code = cli.main(["run", "--duration", "0.2", "--no-video", "--no-figures", "--quiet", "--connect", url,
                         "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert f"--connect {url}: no Rerun viewer answers at 127.0.0.1:{port}" in err[0]
    assert not out.exists()
