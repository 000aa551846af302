"""`teleop-mj sweep --executor dask` on a real dask.distributed LocalCluster on 127.0.0.1 (no mock):
the same table as the process pool, row for row; an unreachable scheduler is bad input."""

import csv
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from teleop_mj.sweep import command, executors  # noqa: E402
from teleop_mj.sweep.table import NAME  # noqa: E402

SWEEP = ('controllers = ["endob", "ndob"]\nseeds = [0, 1]\n[set]\n"sim.duration" = 0.3\n"sensors.f_noise" = 0.01\n'
         '[grid]\n"observer.o_P" = [50.0, 200.0]\n[random]\nn = 2\n"plant.da_m" = [0.0, 0.3]\n')  # 16 points


def table(out: Path) -> list[dict]:
    with open(out / NAME, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_s")
    return rows


def sweep(capsys, *argv) -> tuple[int, str]:
    code = command.main(["sweep", *map(str, argv), "--quiet"])
    return code, capsys.readouterr().err


@pytest.fixture(scope="module")
def cluster():
    """A scheduler and two single-threaded worker processes, listening on 127.0.0.1 only."""
    client, cl = executors.connect(None, 2)
    yield cl
    executors.close(client, cl)


def test_local_cluster_listens_on_loopback_only(cluster):
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    with distributed.Client(cluster.scheduler_address, timeout=10) as client:
        workers = client.scheduler_info()["workers"]
    assert len(workers) == 2 and all(a.startswith("tcp://127.0.0.1:") for a in workers)
    assert all(w["nthreads"] == 1 for w in workers.values())
    # the scheduler's HTTP server (the dashboard's, where bokeh is installed) on loopback, not on 8787
    http = [sock.getsockname() for sock in cluster.scheduler.http_server._sockets.values()]
    assert http and all(host == "127.0.0.1" and port != 8787 for host, port in http)


def test_dask_table_equals_the_pool_row_for_row(tmp_path, capsys, cluster):
    f = tmp_path / "s.toml"
    f.write_text(SWEEP)
    code, err = sweep(capsys, f, "--out", tmp_path / "pool", "--workers", "2")
    assert code == 0, err
    code, err = sweep(capsys, f, "--out", tmp_path / "dask", "--executor", "dask", "--address",
                      cluster.scheduler_address)
    assert code == 0, err
    pool, dask = table(tmp_path / "pool"), table(tmp_path / "dask")
    assert len(pool) == 16 and all(r["status"] == "ok" for r in pool)
    assert dask == pool  # every cell as text: floats bit for bit
    # resumed on the cluster: nothing runs again
    before = (tmp_path / "dask" / NAME).read_bytes()
    code, err = sweep(capsys, f, "--out", tmp_path / "dask", "--executor", "dask", "--address",
                      cluster.scheduler_address)
    assert code == 0 and (tmp_path / "dask" / NAME).read_bytes() == before


def test_dask_without_address_starts_its_own_local_cluster(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.replace("seeds = [0, 1]", "seeds = [0]").replace("n = 2", "n = 1"))  # 4 points
    code, err = sweep(capsys, f, "--out", tmp_path / "d", "--executor", "dask", "--workers", "1")
    assert code == 0, err
    rows = table(tmp_path / "d")
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)


def test_unreachable_scheduler_exits_2_naming_address(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SWEEP)
    t0 = time.perf_counter()
    code, err = sweep(capsys, f, "--out", tmp_path / "o", "--executor", "dask", "--address", "tcp://127.0.0.1:9")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "--address tcp://127.0.0.1:9: cannot reach" in lines[0], err
    assert time.perf_counter() - t0 < executors.CONNECT_TIMEOUT + 10
    assert not (tmp_path / "o").exists()  # refused before the output folder was made
