"""Output folders: a mount point as --out, results kept when the final move fails, one run per folder."""

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teleop_mj.cli import main
from teleop_mj.errors import ResultsNotPlaced
from teleop_mj.outputs import folders
from teleop_mj.outputs.folders import OutputError, Staging, check_out

SHORT = ["--duration", "0.1", "--quiet", "--no-video", "--no-rerun", "--no-figures"]


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("teleop-mj: error: ")
    return lines[0]


def _busy_renames(monkeypatch, refuse):
    """os.rename raises EBUSY when ``refuse(src, dst)``, as the kernel does for a mount point."""
    real = os.rename

    def rename(src, dst, *a, **kw):
        if refuse(Path(src).resolve(), Path(dst).resolve()):
            raise OSError(errno.EBUSY, os.strerror(errno.EBUSY), str(src))
        return real(src, dst, *a, **kw)

    monkeypatch.setattr(os, "rename", rename)


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_a_mount_point_as_out_receives_the_results(tmp_path, capsys, monkeypatch):
    """A volume's mount point cannot be renamed (EBUSY): the results go into it, in place, and a
    --force run replaces them there."""
    out = tmp_path / "volume"
    out.mkdir()
    inode = out.stat().st_ino
    _busy_renames(monkeypatch, lambda src, dst: out.resolve() in (src, dst))
    assert main(["run", "--out", str(out), "--seed", "1", *SHORT]) == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.chunks"]
    assert main(["run", "--out", str(out), "--force", "--seed", "2", *SHORT]) == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.chunks"]
    assert json.loads((out / "summary.json").read_text())["seed"] == 2
    assert out.stat().st_ino == inode  # the folder itself was never replaced
    assert _hidden(tmp_path) == [] and _hidden(out) == []  # no lock, no staging left


def test_when_the_final_move_fails_the_results_are_kept_and_shown(tmp_path, capsys, monkeypatch):
    out = tmp_path / "r"
    _busy_renames(monkeypatch, lambda src, dst: dst == out.resolve())
    code = main(["run", "--out", str(out), "--duration", "0.1", "--no-video", "--no-rerun", "--no-figures"])
    stdout, err = capsys.readouterr()
    assert code == 5
    [kept] = [p for p in tmp_path.iterdir() if p.name.startswith(".r.partial-")]
    line = one_line_error(err)
    assert line == f"teleop-mj: error: could not move the results into {out} (Device or resource busy): they are kept in {kept}"
    assert "| e_P_max_steady |" in stdout and f"results: {kept}" in stdout  # the table is still shown
    assert json.loads((kept / "summary.json").read_text())["status"] == "ok"
    assert (kept / "timeseries.chunks").exists() and not out.exists()
    assert not (tmp_path / ".r.lock").exists()


def test_a_comparison_whose_move_fails_is_kept_and_shown(tmp_path, capsys, monkeypatch):
    out = tmp_path / "c"
    _busy_renames(monkeypatch, lambda src, dst: dst == out.resolve())
    code = main(["compare", "--controllers", "endob,baseline", "--out", str(out), "--duration", "0.1",
                 "--no-video", "--no-rerun", "--no-figures"])
    stdout, err = capsys.readouterr()
    [kept] = [p for p in tmp_path.iterdir() if p.name.startswith(".c.partial-")]
    assert code == 5 and str(kept) in one_line_error(err.splitlines()[-1])  # after each run's "done in"
    assert "| metric | unit | endob | baseline |" in stdout and f"results: {kept}" in stdout
    assert (kept / "comparison.json").exists() and (kept / "endob" / "summary.json").exists()


def test_a_failed_replacement_keeps_both_the_old_and_the_new_results(tmp_path, capsys, monkeypatch):
    """--force over earlier results: if moving the new ones up fails half-way, the old ones are put
    back and the new ones stay, complete, in their staging folder inside DIR."""
    out = tmp_path / "r"
    assert main(["run", "--out", str(out), "--seed", "1", *SHORT]) == 0
    _busy_renames(monkeypatch, lambda src, dst: src.name == "summary.json" and src.parent.name.startswith(".teleop_mj.partial"))
    assert main(["run", "--out", str(out), "--force", "--seed", "2", *SHORT]) == 5
    assert json.loads((out / "summary.json").read_text())["seed"] == 1
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["summary.json", "timeseries.chunks"]
    [kept] = [p for p in out.iterdir() if p.name.startswith(".teleop_mj.partial-")]
    assert json.loads((kept / "summary.json").read_text())["seed"] == 2 and (kept / "timeseries.chunks").exists()
    assert str(kept) in capsys.readouterr().err
    # the kept results are never counted as DIR's content, nor deleted by the next --force run
    monkeypatch.undo()
    assert main(["run", "--out", str(out), "--force", "--seed", "3", *SHORT]) == 0
    assert json.loads((out / "summary.json").read_text())["seed"] == 3 and kept.exists()


def test_a_run_that_saved_nothing_leaves_an_existing_out_as_it_was(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    with pytest.raises(RuntimeError):
        with Staging(out, force=False) as tmp:
            (tmp / "timeseries.npz").write_text("half")
            raise RuntimeError("the simulation failed")
    assert list(out.iterdir()) == [] and _hidden(tmp_path) == []


def test_a_second_reservation_is_refused_naming_the_first_pid(tmp_path, capsys):
    out = tmp_path / "r"
    with Staging(out, force=False):
        assert (tmp_path / ".r.lock").read_text().strip() == str(os.getpid())
        with pytest.raises(OutputError, match=f"--out {out} is in use by another teleop-mj run \\(pid {os.getpid()}\\)"):
            check_out(out, force=True)
        with pytest.raises(OutputError, match="is in use by another teleop-mj run"):
            Staging(out, force=True).__enter__()
        for force in ([], ["--force"]):
            assert main(["run", "--out", str(out), *force, *SHORT]) == 2
            assert f"is in use by another teleop-mj run (pid {os.getpid()})" in one_line_error(capsys.readouterr().err)
    assert not (tmp_path / ".r.lock").exists()
    assert main(["run", "--out", str(out), *SHORT]) == 0  # free again


def test_an_existing_out_in_use_is_refused_with_the_pid_too(tmp_path, capsys):
    """While a run stages inside an existing DIR, a second run (even --force) is told it is in use,
    not that DIR is non-empty."""
    out = tmp_path / "r"
    out.mkdir()
    with Staging(out, force=False) as tmp:
        (tmp / "summary.json").write_text("{}")
        for force in ([], ["--force"]):
            assert main(["run", "--out", str(out), *force, *SHORT]) == 2
            assert "is in use by another teleop-mj run" in one_line_error(capsys.readouterr().err)


def test_two_processes_into_one_out(tmp_path, capsys):
    out = tmp_path / "r"
    # 1000 s simulated, the operator lifting all along: the first run holds --out for minutes at any speed
    first = subprocess.Popen([sys.executable, "-m", "teleop_mj", "run", "--duration", "1000", "--set",
                              "operator.cycles=100", "--set", "sim.log_every=100", "--out", str(out),
                              "--no-video", "--no-rerun", "--no-figures", "--quiet"],
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 600  # a state, not a pace: the bound only ends a hung test
        while folders.in_use_by(out) != str(first.pid):  # locked, its pid written
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.05)
        for force in ([], ["--force"]):
            t0 = time.monotonic()
            assert main(["run", "--out", str(out), *force, "--no-video", "--no-rerun", "--no-figures"]) == 2
            assert time.monotonic() - t0 < 60  # refused at once: waiting for the lock would take the first's minutes
            assert f"(pid {first.pid})" in one_line_error(capsys.readouterr().err)
        assert first.poll() is None  # the first still runs: it was the one in the way
    finally:
        first.terminate()
        first.communicate(timeout=600)
    assert first.returncode == 143
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"  # the first run is intact
    assert not (tmp_path / ".r.lock").exists()


def test_a_stale_lock_of_a_dead_run_is_taken_over(tmp_path, capsys):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / ".r.lock").write_text(f"{dead.pid}\n")
    assert folders.in_use_by(tmp_path / "r") is None
    assert main(["run", "--out", str(tmp_path / "r"), *SHORT]) == 0
    assert not (tmp_path / ".r.lock").exists()


def test_the_lock_goes_inside_out_when_only_out_is_writable(tmp_path, capsys, monkeypatch):
    out = tmp_path / "volume"
    out.mkdir()
    real = folders._writable
    monkeypatch.setattr(folders, "_writable", lambda f: Path(f).resolve() != tmp_path.resolve() and real(f))
    with Staging(out, force=False):
        assert (out / folders.INNER_LOCK).read_text().strip() == str(os.getpid())
        assert main(["run", "--out", str(out), *SHORT]) == 2
        assert "is in use by another teleop-mj run" in one_line_error(capsys.readouterr().err)
    assert list(out.iterdir()) == []
    assert main(["run", "--out", str(out), *SHORT]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.chunks"]


def test_results_not_placed_names_both_folders():
    exc = ResultsNotPlaced(Path("out"), Path(".out.partial-x"), "OSError: busy")
    assert str(exc) == "could not move the results into out (OSError: busy): they are kept in .out.partial-x"
