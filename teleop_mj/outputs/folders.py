"""Output folders: never overwrite a user's results, never leave a half-written folder looking complete.

A run writes into a temporary folder beside DIR (``.DIR.partial-XXXX``) and renames it into place
when complete; ``summary.json`` is written last. An existing non-empty DIR is an error unless
``force``, and then it is replaced only once the new results are complete, and only if it holds
teleop_mj results (a summary.json or comparison.json): --force never deletes anything else, nor the
current folder or one of its parents. A run whose summary.json was written is kept even when
something after it (an artifact, an interruption) stops the command.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path



class OutputError(ValueError):
    """Bad --out: exists and is not empty, is a file, or cannot be written."""


RESULT_MARKERS = ("summary.json", "comparison.json", "transparency.json")


def check_out(out: Path, *, force: bool) -> None:
    """Fail early (before simulating) if ``out`` cannot receive results."""
    here = Path.cwd().resolve()
    full = Path(out).resolve()
    if full == here or full in here.parents:
        raise OutputError(f"--out {out} is the current folder or one of its parents: give a new folder")
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file: give a folder path")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise OutputError(f"--out {out} exists and is not empty: choose another folder or pass --force to replace it")
        if not any((out / m).exists() for m in RESULT_MARKERS):
            raise OutputError(f"--out {out} is not empty and holds no teleop_mj results (no summary.json or"
                              " comparison.json): --force replaces only earlier results; choose another folder")
    parent = out.parent if out.parent != Path("") else Path(".")
    probe = parent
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


class Staging:
    """``with Staging(out, force=...) as tmp:`` write into tmp; on success it becomes ``out``."""

    def __init__(self, out: Path, *, force: bool):
        self.out = out
        self.force = force
        self.tmp: Path | None = None

    def __enter__(self) -> Path:
        check_out(self.out, force=self.force)
        self.out = Path(self.out).resolve()
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.partial-", dir=self.out.parent))
        umask = os.umask(0)
        os.umask(umask)
        self.tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; a result folder is like any other
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> bool:
        assert self.tmp is not None
        # keep what was saved (a summary.json exists: the run is complete or honestly marked as not)
        saved = any((self.tmp / m).exists() for m in RESULT_MARKERS)
        if exc_type is not None and not saved:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return False
        try:
            self._commit()
        except BaseException:
            shutil.rmtree(self.tmp, ignore_errors=True)
            raise
        return False  # an exception (an interruption) still propagates, after what was saved is in place

    def _commit(self) -> None:
        if self.out.exists():
            check_out(self.out, force=self.force)  # someone filled it meanwhile
            old = self.out.with_name(f".{self.out.name}.replaced")
            shutil.rmtree(old, ignore_errors=True)
            self.out.rename(old)
            self.tmp.rename(self.out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            self.tmp.rename(self.out)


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
