"""The results table: ``DIR/results.csv``, one row per point, appended and fsynced row by row.

Why CSV: a row is one ``write`` of one line followed by ``fsync``, so a sweep killed at any instant
(Ctrl-C, ``kill -9``, a power cut) keeps every finished row; a torn last line is cut on the next
open. A Parquet file cannot be appended (its footer is written last: a killed writer leaves an
unreadable file), so it would need a journal beside it. pandas (``read_csv``) and polars read the
CSV directly; floats are written with ``repr`` and read back bit for bit.

Only one process writes (the sweep's, holding ``DIR/.sweep.lock``); rows are deduplicated on read by
their ``point`` key, first one kept. A row with a column the header lacks (the first finished point
after a failed one brings the metrics) rewrites the file under the wider header, atomically
(a temporary file renamed over it). At the end of a sweep the table is rewritten in point order.
"""

from __future__ import annotations

import csv
import fcntl
import io
import os
from pathlib import Path
from typing import Any, Iterable

NAME = "results.csv"
LOCK = ".sweep.lock"


def cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # round-trips exactly; nan and inf as pandas reads them
    return str(v)


def _line(values: Iterable[str]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(list(values))
    return buf.getvalue().encode("utf-8")


class Table:
    """``with Table(folder) as t:`` t.done (key -> row of strings), t.append(row), t.compact(order)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.path = self.folder / NAME
        self.header: list[str] = []
        self.done: dict[str, dict[str, str]] = {}
        self._lock_fd: int | None = None

    def __enter__(self) -> "Table":
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.folder / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ValueError(f"--out {self.folder}: another sweep is writing there now: wait for it,"
                             " or choose another folder") from None
        self._lock_fd = fd
        (self.folder / f".{NAME}.tmp").unlink(missing_ok=True)
        self._read()
        return self

    def __exit__(self, *exc) -> bool:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # releases the lock (a killed process releases it too)
            self._lock_fd = None
        return False

    def _read(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):  # a torn last line: the row of a point that did not finish writing
            with open(self.path, "r+b") as f:
                f.truncate(end)
                os.fsync(f.fileno())
            data = data[:end]
        rows = list(csv.reader(io.StringIO(data.decode("utf-8"))))
        if not rows:
            return
        self.header = rows[0]
        if "point" not in self.header:
            raise ValueError(f"{self.path} is not a sweep's results table (no 'point' column):"
                             " choose another --out folder")
        for values in rows[1:]:
            row = dict(zip(self.header, values))
            self.done.setdefault(row["point"], row)

    def append(self, row: dict[str, Any]) -> None:
        """Add one finished point, durably, before returning."""
        text = {k: cell(v) for k, v in row.items()}
        if text["point"] in self.done:  # never twice
            return
        new = [k for k in text if k not in self.header]
        self.done[text["point"]] = text
        if new or not self.path.exists():
            self.header += new
            self._rewrite(list(self.done.values()))
            return
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, _line(text.get(k, "") for k in self.header))
            os.fsync(fd)
        finally:
            os.close(fd)

    def compact(self, current: dict[str, dict[str, Any]]) -> None:
        """Rewrite the table deduplicated and in the order of ``current`` (point key -> the columns
        it sets: its index, its swept values), rows of points not in it last. A grown sweep file
        shifts the indices and can name a swept key that earlier rows did not have a column for."""
        order = {key: i for i, key in enumerate(current)}
        rows = sorted(self.done.values(), key=lambda r: order.get(r["point"], len(order)))
        for row in rows:
            for k, v in current.get(row["point"], {}).items():
                if k not in self.header:
                    self.header.append(k)
                row[k] = cell(v)
        self._rewrite(rows)

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        tmp = self.folder / f".{NAME}.tmp"
        with open(tmp, "wb") as f:
            f.write(_line(self.header))
            for row in rows:
                f.write(_line(row.get(k, "") for k in self.header))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        dir_fd = os.open(self.folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def read(folder: Path) -> tuple[list[str], list[dict[str, str]]]:
    """(header, rows as strings) of a sweep's table, deduplicated by point key."""
    t = Table(folder)
    t._read()
    return t.header, list(t.done.values())
