"""Chunked, compressed columns of float64: the file a run streams its log into as it runs.

A file is a sequence of frames, appended and flushed one at a time, so a run killed part-way (kill -9)
leaves every frame it finished; a reader stops at the first frame that is not whole. The first frame
holds ``meta`` (a JSON object the writer is given: what the columns mean), each later one a chunk of
``CHUNK_ROWS`` rows of every column (the last chunk may be shorter). Layout of a frame::

    b"TMC1"  uint32 header bytes  uint64 payload bytes  header (UTF-8 JSON)  payload

A chunk's header is ``{"start": first row, "rows": n, "columns": [[name, codec, offset, bytes], ...]}``;
its payload holds each column's bytes at ``offset``. Codecs (all lossless for float64, NaN and -0 included):

* ``d3``: the float64 bits as int64, differenced three times (wrapping; cumsum three times undoes it),
  the 8 bytes of each value split into 8 planes, zstd. Smooth signals leave small differences whose high
  bytes are zero planes: the default run's log takes 0.52 MB per simulated second, 4.5x less than the
  uncompressed signals of timeseries.npz (README, "Files and memory").
* ``=NAME``: bit for bit the column NAME of the same chunk (tau_m_applied without a computation delay).

zstd is pyarrow's (pyarrow comes with rerun-sdk); nothing here knows what the columns mean.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np

MAGIC = b"TMC1"
_HEAD = struct.Struct("<4sIQ")
CHUNK_ROWS = 65536  # rows per chunk: 6.6 s of the default 10 kHz log; 2.2 MB of the raw log, ~0.3 MB written
ORDER = 3  # differences of the int64 bits before the byte planes


class StorageError(ValueError):
    """A file that is not a chunked signals file (or a column it does not hold)."""


_POOL: list = []  # the C allocator's pool: pyarrow's default (jemalloc) keeps freed chunks, and RSS grew with a run


def _codec():
    import pyarrow as pa

    if not _POOL:
        _POOL.append(pa.system_memory_pool())
    return pa.Codec("zstd", compression_level=3)


def planes(v: np.ndarray) -> np.ndarray:
    """int64 ``v`` differenced ORDER times (wrapping), as 8 byte planes (8 n bytes, plane b = byte b of each)."""
    with np.errstate(over="ignore"):
        for _ in range(ORDER):
            v = np.diff(v, prepend=np.int64(0))
    return np.ascontiguousarray(v.view(np.uint8).reshape(-1, 8).T).reshape(-1)


def unplanes(p: np.ndarray, n: int) -> np.ndarray:
    """``planes`` undone: the int64 values."""
    v = p.reshape(8, n).T.copy().view(np.int64).reshape(n)
    for _ in range(ORDER):
        np.cumsum(v, out=v)
    return v


try:  # the same transforms in one pass each (4x faster than numpy's passes); numpy's where numba is missing
    import numba

    @numba.njit(cache=True, boundscheck=False)
    def _planes(v, out):
        n = len(v)
        d1 = d2 = d3 = np.int64(0)  # the previous value and its first two differences
        for i in range(n):
            x = v[i]
            e1 = x - d1
            e2 = e1 - d2
            e3 = e2 - d3
            d1, d2, d3 = x, e1, e2
            for b in range(8):
                out[b * n + i] = (e3 >> (8 * b)) & 0xFF
        return out

    @numba.njit(cache=True, boundscheck=False)
    def _unplanes(p, n, out):
        s1 = s2 = s3 = np.int64(0)
        for i in range(n):
            v = np.int64(0)
            for b in range(8):
                v |= np.int64(p[b * n + i]) << (8 * b)
            s1 += v
            s2 += s1
            s3 += s2
            out[i] = s3
        return out

    def fast_planes(v: np.ndarray) -> np.ndarray:
        return _planes(v, np.empty(8 * len(v), dtype=np.uint8))

    def fast_unplanes(p: np.ndarray, n: int) -> np.ndarray:
        return _unplanes(p, n, np.empty(n, dtype=np.int64))
except ImportError:  # pragma: no cover
    fast_planes, fast_unplanes = planes, unplanes
assert ORDER == 3  # the compiled transforms' order


def encode(x: np.ndarray, codec) -> bytes:
    """The ``d3`` bytes of float64 ``x``."""
    return codec.compress(fast_planes(np.ascontiguousarray(x, dtype=np.float64).view(np.int64)), asbytes=True,
                          memory_pool=_POOL[0])


def decode(data: bytes, n: int, codec) -> np.ndarray:
    """float64 ``x`` back from its ``d3`` bytes (n values)."""
    raw = codec.decompress(data, decompressed_size=8 * n, memory_pool=_POOL[0])
    return fast_unplanes(np.frombuffer(raw, dtype=np.uint8), n).view(np.float64)


def _frame(header: dict, payload: bytes = b"") -> bytes:
    head = json.dumps(header, separators=(",", ":")).encode()
    return _HEAD.pack(MAGIC, len(head), len(payload)) + head + payload


class Writer:
    """Appends chunks of the float64 columns ``names`` to ``path`` (created; an existing file is replaced).

    ``append`` takes rows (a 2-D array whose columns are ``names``, in order) in blocks of any size; every
    CHUNK_ROWS of them are written as one chunk and flushed to the OS, ``close`` writes the rest."""

    def __init__(self, path, names, meta: dict, chunk_rows: int = CHUNK_ROWS):
        self.path, self.names, self.chunk_rows = Path(path), tuple(names), chunk_rows
        self.codec = _codec()
        self.buf = np.empty((chunk_rows, len(self.names)))
        self.fill = 0  # rows in buf
        self.rows = 0  # rows written to the file
        self.file = open(self.path, "wb")  # noqa: SIM115 (open for the run's length, closed by close)
        self.file.write(_frame({"meta": meta, "names": self.names}))
        self.file.flush()

    def append(self, rows: np.ndarray) -> None:
        rows = np.asarray(rows, dtype=np.float64).reshape(-1, len(self.names))
        at = 0
        while at < len(rows):
            take = min(len(rows) - at, self.chunk_rows - self.fill)
            self.buf[self.fill:self.fill + take] = rows[at:at + take]
            self.fill += take
            at += take
            if self.fill == self.chunk_rows:
                self._flush()

    def _flush(self) -> None:
        n = self.fill
        if not n:
            return
        cols, payload, seen = [], [], {}
        offset = 0
        for i, name in enumerate(self.names):
            x = np.ascontiguousarray(self.buf[:n, i])
            key = x.tobytes()
            if key in seen:  # a column repeated bit for bit: its name, no bytes
                cols.append([name, "=" + seen[key], offset, 0])
                continue
            seen[key] = name
            data = encode(x, self.codec)
            cols.append([name, "d3", offset, len(data)])
            payload.append(data)
            offset += len(data)
        self.file.write(_frame({"start": self.rows, "rows": n, "columns": cols}, b"".join(payload)))
        self.file.flush()
        self.rows += n
        self.fill = 0

    def close(self) -> None:
        """Write the rows not yet written and close the file (again: nothing)."""
        if self.file.closed:
            return
        self._flush()
        self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Reader:
    """The whole frames of a chunked file: ``meta``, ``names``, ``rows`` (the rows of every whole chunk),
    columns whole, over a range of rows, or block by block. A torn last frame (a killed writer) is left out."""

    def __init__(self, path):
        self.path = Path(path)
        self.codec = _codec()
        self.chunks: list[tuple[int, int, int, dict]] = []  # (start, rows, payload offset, {name: (codec, off, n)})
        self._cache: dict = {}  # the columns decoded from the chunk read last: a block's lookahead row reuses them
        size = os.path.getsize(self.path)
        with open(self.path, "rb") as f:
            first = self._frame(f, size)
            if first is None or "meta" not in first[0]:
                raise StorageError(f"{self.path}: not a chunked signals file (no header frame)")
            self.meta, self.names = first[0]["meta"], tuple(first[0]["names"])
            while (frame := self._frame(f, size)) is not None:
                head, at = frame
                cols = {name: (codec, off, n) for name, codec, off, n in head["columns"]}
                self.chunks.append((head["start"], head["rows"], at, cols))
        self.rows = sum(c[1] for c in self.chunks)

    @staticmethod
    def _frame(f, size: int):
        """(header, payload offset) of the frame at f's position, f past it; None at the end or a torn frame."""
        at = f.tell()
        raw = f.read(_HEAD.size)
        if len(raw) < _HEAD.size:
            return None
        magic, n_head, n_payload = _HEAD.unpack(raw)
        if magic != MAGIC or at + _HEAD.size + n_head + n_payload > size:
            return None
        try:
            head = json.loads(f.read(n_head))
        except ValueError:
            return None
        payload = f.tell()
        f.seek(n_payload, os.SEEK_CUR)
        return head, payload

    def _column(self, f, chunk, name: str) -> np.ndarray:
        held = self._cache.setdefault(chunk[0], {})
        if name not in held:
            held[name] = self._decoded(f, chunk, name)
        while len(self._cache) > 2:  # the last two chunks (a block and its neighbour's row)
            del self._cache[next(iter(self._cache))]
        return held[name]

    def _decoded(self, f, chunk, name: str) -> np.ndarray:
        _, n, at, cols = chunk
        if name not in cols:
            raise StorageError(f"{self.path}: no column {name!r} (it holds {', '.join(self.names)})")
        codec, off, nbytes = cols[name]
        if codec.startswith("="):
            return self._decoded(f, chunk, codec[1:])
        f.seek(at + off)
        return decode(f.read(nbytes), n, self.codec)

    def read(self, names, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """{name: rows start..stop-1 of column name} (stop None: to the last whole chunk)."""
        stop = self.rows if stop is None else min(stop, self.rows)
        start = max(0, min(start, stop))
        out = {name: np.empty(stop - start) for name in names}
        with open(self.path, "rb") as f:
            for chunk in self.chunks:
                c0, n = chunk[0], chunk[1]
                a, b = max(start, c0), min(stop, c0 + n)
                if a >= b:
                    continue
                for name in names:
                    out[name][a - start:b - start] = self._column(f, chunk, name)[a - c0:b - c0]
        return out

    def blocks(self, names, size: int = CHUNK_ROWS):
        """(start, {name: rows start..start+size-1}) in order, every whole row once: flat memory."""
        for start in range(0, self.rows, size):
            yield start, self.read(names, start, start + size)
