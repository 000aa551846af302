"""Output folders: never overwrite a user's results, never lose a finished run, one run per folder.

Where a run writes (decided before anything is simulated, by ``Staging.__enter__``):

* **DIR does not exist**: into a hidden staging folder beside it (``.DIR.partial-XXXX``), renamed
  to DIR when complete.
* **DIR exists** (an empty folder, or with --force one holding earlier results): into a hidden
  staging folder *inside* it (``DIR/.teleop_mj.partial-XXXX``); when complete the old entries are
  moved aside, the new ones moved up, and the old ones deleted. DIR itself is never renamed, so a
  mount point (a container's output volume, where renaming DIR fails with EBUSY) works like any
  folder, and nothing has to be moved across file systems.

``summary.json`` is written last, so a folder without it never looks complete. An existing
non-empty DIR is an error unless ``force``, and then it is replaced only once the new results are
complete, and only if it holds teleop_mj results (a summary.json or comparison.json): --force never
deletes anything else, nor the current folder or one of its parents.

**Reservation.** A run takes an exclusive ``fcntl.flock`` on ``.DIR.lock`` beside DIR (inside DIR,
as ``DIR/.teleop_mj.lock``, when only DIR is writable) for its whole length, with its pid written
in the file, so a second run into the same DIR, with --force or not, is refused at once with the
first run's pid. The kernel drops a flock when its process dies: a lock file left by a killed run
is simply taken over. The file is removed when the run ends.

**A finished run is never deleted.** Once a summary.json exists, whatever fails afterwards (an
artifact, an interruption, the final move) keeps it: if the move into DIR fails, the results stay
in the staging folder and ``ResultsNotPlaced`` names it. Only a run stopped before it saved
anything is cleaned up.
"""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

from teleop_mj.errors import ResultsNotPlaced


class OutputError(ValueError):
    """Bad --out: exists and is not empty, is a file, cannot be written, or is in use by another run."""


RESULT_MARKERS = ("summary.json", "comparison.json", "transparency.json")
INNER_LOCK = ".teleop_mj.lock"  # the lock's name inside DIR, when DIR's parent is not writable
INNER_PREFIX = ".teleop_mj."  # staging (partial-*) and old results (replaced-*) inside DIR


def _entries(out: Path) -> list[Path]:
    """What DIR holds, leaving out our own hidden entries: a lock, a run's staging folder (a running
    run's, or one a failed move left behind with its results: never deleted, never replaced)."""
    return [p for p in out.iterdir() if not p.name.startswith(INNER_PREFIX)]


def lock_paths(out: Path) -> tuple[Path, Path]:
    """Where a reservation of ``out`` may be: beside it, or inside it."""
    return out.parent / f".{out.name}.lock", out / INNER_LOCK


def in_use_by(out: Path) -> str | None:
    """The pid (as written in its lock file) of another process that has reserved ``out``, or None."""
    for path in lock_paths(Path(out).resolve()):
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
        except OSError:
            return _read_pid(path)
        finally:
            os.close(fd)
    return None


def _read_pid(path: Path) -> str:
    try:
        return path.read_text(encoding="ascii").strip() or "unknown"
    except (OSError, UnicodeDecodeError):
        return "unknown"


def _in_use_error(out: Path, pid: str) -> OutputError:
    return OutputError(f"--out {out} is in use by another teleop-mj run (pid {pid}): wait for it to finish or"
                       " choose another folder")


def check_out(out: Path, *, force: bool, reserved: bool = False) -> None:
    """Fail early (before simulating) if ``out`` cannot receive results.

    ``reserved``: this process holds the folder's reservation (do not report it as in use).
    """
    here = Path.cwd().resolve()
    full = Path(out).resolve()
    if full == here or full in here.parents:
        raise OutputError(f"--out {out} is the current folder or one of its parents: give a new folder")
    if not reserved and (pid := in_use_by(out)) is not None:
        raise _in_use_error(out, pid)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file: give a folder path")
    if out.is_dir():
        if _entries(out):
            if not force:
                raise OutputError(f"--out {out} exists and is not empty: choose another folder or pass --force to"
                                  " replace it")
            if not any((out / m).exists() for m in RESULT_MARKERS):
                raise OutputError(f"--out {out} is not empty and holds no teleop_mj results (no"
                                  f" {', '.join(RESULT_MARKERS)}): --force replaces only earlier results; choose"
                                  " another folder")
        if not _writable(out):  # the results are staged inside it
            raise OutputError(f"--out {out}: cannot write in {out}: choose a writable folder")
        return
    probe = out.parent if out.parent != Path("") else Path(".")
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not _writable(probe):
        raise OutputError(f"--out {out}: cannot write in {probe}: choose a writable folder")


def _writable(folder: Path) -> bool:
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


class Reservation:
    """An exclusive flock on a lock file holding the owner's pid; ``release()`` removes the file."""

    def __init__(self, path: Path, given: Path):
        self.path, self.given = path, given
        self.fd: int | None = None

    def acquire(self) -> "Reservation":
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise _in_use_error(self.given, _read_pid(self.path)) from None
            # the holder we waited on may have removed the file between our open and our lock: retry on the new one
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            self.path.unlink()  # while still locked: a waiting run then retries on a fresh file
        except FileNotFoundError:
            pass
        os.close(self.fd)
        self.fd = None


def reserve(out: Path, given: Path | None = None) -> Reservation:
    """Lock ``out`` (resolved) for this process: ``.DIR.lock`` beside it, or inside it if only DIR is
    writable. ``given``: the path as the user wrote it, for the message."""
    beside, inner = lock_paths(out)
    if out.is_dir() and not _writable(out.parent):
        return Reservation(inner, given or out).acquire()
    out.parent.mkdir(parents=True, exist_ok=True)
    return Reservation(beside, given or out).acquire()


class Staging:
    """``with Staging(out, force=...) as tmp:`` write into tmp; on success its content becomes ``out``.

    ``where`` is the folder the results ended in (``out``, or the staging folder if they could not
    be moved there, in which case ``__exit__`` raises ResultsNotPlaced).
    """

    def __init__(self, out: Path, *, force: bool):
        self.given = Path(out)
        self.out = Path(out)
        self.force = force
        self.tmp: Path | None = None
        self.where: Path | None = None
        self.inside = False
        self._lock: Reservation | None = None

    def __enter__(self) -> Path:
        check_out(self.given, force=self.force)
        self.out = self.given.resolve()
        self._lock = reserve(self.out, self.given)
        try:
            check_out(self.given, force=self.force, reserved=True)  # again, now that no other run can change it
            self.inside = self.out.is_dir()
            if self.inside:
                self.tmp = Path(tempfile.mkdtemp(prefix=f"{INNER_PREFIX}partial-", dir=self.out))
            else:
                self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.partial-", dir=self.out.parent))
            umask = os.umask(0)
            os.umask(umask)
            self.tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; a result folder is like any other
        except BaseException:
            self._lock.release()
            raise
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> bool:
        assert self.tmp is not None and self._lock is not None
        try:
            # keep what was saved (a summary.json exists: the run is complete or honestly marked as not)
            saved = any((self.tmp / m).exists() for m in RESULT_MARKERS)
            if exc_type is not None and not saved:
                shutil.rmtree(self.tmp, ignore_errors=True)
                return False
            try:
                self._commit()
            except OSError as err:  # never delete a finished run: leave it where it is and say so
                self.where = self.tmp
                raise ResultsNotPlaced(self.given, self.tmp, err.strerror or str(err)) from err
            self.where = self.out
            return False  # an exception (an interruption) still propagates, after what was saved is in place
        finally:
            self._lock.release()

    def _commit(self) -> None:
        if self.inside:
            self._commit_inside()
        elif self.out.exists():  # someone made DIR while we ran (a reservation covers only teleop-mj runs)
            raise OSError(errno.EEXIST, f"{self.out} appeared while the run went on")
        else:
            os.rename(self.tmp, self.out)

    def _commit_inside(self) -> None:
        """Swap DIR's old entries for the staged ones by renames inside DIR; undo them if one fails."""
        old = [p for p in _entries(self.out) if p != self.tmp]
        aside = self.out / f"{INNER_PREFIX}replaced-{self.tmp.name.rsplit('-', 1)[-1]}"
        done: list[tuple[Path, Path]] = []
        try:
            if old:
                aside.mkdir()
                for p in old:
                    os.rename(p, aside / p.name)
                    done.append((p, aside / p.name))
            new = sorted(self.tmp.iterdir(), key=lambda p: p.name in RESULT_MARKERS)  # summary.json last
            for p in new:
                os.rename(p, self.out / p.name)
                done.append((p, self.out / p.name))
        except OSError:
            for src, dst in reversed(done):
                try:
                    os.rename(dst, src)
                except OSError:
                    pass
            if aside.exists() and not any(aside.iterdir()):
                aside.rmdir()
            raise
        self.tmp.rmdir()
        shutil.rmtree(aside, ignore_errors=True)


def _clean(obj):
    """JSON without NaN/inf (written as null)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(_clean(data), indent=2, allow_nan=False) + "\n", encoding="utf-8")
