"""The plant's history file, written as the run goes (bounded memory, no ROS).

A run that lasts (``ros2 launch`` without a scenario runs until it is stopped)
must not keep its samples in memory. :class:`HistoryWriter` holds one block of
samples (``block_rows`` steps, 50 doubles a step: t, 16 gaps, 16 gap rates,
16 coil currents, speed) and appends it to a stream file ``<history_file>.part``
when it is full or ``flush_period_s`` of wall time has passed, whichever comes
first. A plant killed with SIGKILL leaves that stream readable up to its last
flushed block (every block carries its row count and a CRC-32, so a block cut
short by the kill is recognised and dropped).

At a clean close the writer appends the run's metadata to the stream, writes
``history_file`` (an ``.npz`` with the arrays ``t``, ``gaps``, ``gap_rates``,
``currents``, ``speed`` and ``meta``, a JSON string: the same contract as
``numpy.savez`` gave before) from the blocks on disk, one column segment at a
time, then removes the stream. Nothing is held in memory but one block.

:func:`read_history` reads either form: a finished ``.npz``, or (when only the
stream is there: the plant was killed) the stream up to its last complete
block, with ``meta["history_complete"]`` False. :func:`recover` turns such a
stream into the ``.npz`` (``maglev run`` does this after a killed plant).

Stream layout (little-endian)::

    b"MAGLEVHS" u32 version u32 n   n bytes of JSON header (columns, start metadata),
                                    zero-padded to a multiple of 8
    b"BLCK" u32 rows f64 wall_s u32 crc32 u32 0   then the block, column after column:
                                    t[rows], gaps[rows,16], gap_rates[rows,16],
                                    currents[rows,16], speed[rows] (float64)
    ...
    b"META" u32 n u32 crc32 u32 0   n bytes of JSON: the metadata at close
"""
from __future__ import annotations

import json
import math
import os
import struct
import time
import zipfile
import zlib
from array import array
from pathlib import Path

import numpy as np

from maglev_core.errors import MaglevError

#: the arrays of a history, in stream order, with their widths (16: one column per magnet)
COLUMNS = (("t", 1), ("gaps", 16), ("gap_rates", 16), ("currents", 16), ("speed", 1))
ROW_DOUBLES = sum(w for _, w in COLUMNS)      # 50


def columns(n_magnets: int = 16) -> tuple:
    """The columns of a history of ``n_magnets`` magnets (16 N for a train of N cars, car by
    car); 16 gives :data:`COLUMNS`."""
    n = int(n_magnets)
    if n < 1 or n % 16:
        raise HistoryError(f"history: {n_magnets!r} magnets, expected 16 per car")
    return (("t", 1), ("gaps", n), ("gap_rates", n), ("currents", n), ("speed", 1))
MAGIC = b"MAGLEVHS"
VERSION = 1
PART_SUFFIX = ".part"
_BLOCK = struct.Struct("<4sIdII")             # tag, rows, wall_s, crc32, reserved
_META = struct.Struct("<4sIII")               # tag, length, crc32, reserved
_BLOCK_TAG, _META_TAG = b"BLCK", b"META"
#: default rows per block: one second of steps at 1 kHz (400 kB)
DEFAULT_BLOCK_ROWS = 1000


class HistoryError(MaglevError, RuntimeError):
    """A history file that cannot be written or read (the message names the file)."""


def stream_path(path) -> Path:
    """The stream file of ``history_file`` ``path`` (``plant_history.npz.part``)."""
    p = Path(path)
    return p if p.name.endswith(PART_SUFFIX) else p.with_name(p.name + PART_SUFFIX)


def _final_path(path) -> Path:
    p = Path(path)
    return p.with_name(p.name[:-len(PART_SUFFIX)]) if p.name.endswith(PART_SUFFIX) else p


class NullHistory:
    """No history file asked for: keeps nothing."""

    rows = 0
    path = None

    def append(self, t, gaps, rates, currents, speed):
        pass

    def flush(self):
        pass

    def close(self, meta=None):
        return None


class HistoryWriter:
    """Appends the plant's samples to ``<path>.part`` in blocks; writes ``path`` at close.

    Parameters
    ----------
    path : the history file (``.npz``); its stream is ``path + ".part"``
    meta : metadata known at the start (model, rate, magnet names...), kept in the
        stream's header so that a killed run's history still says what it was
    block_rows : samples per block (the memory held: 400 bytes a sample)
    flush_period_s : a block is written at the latest after this much wall time
        (a killed plant loses at most this much of its history); <= 0: only full blocks
    compress : deflate the arrays of the final ``.npz`` (level 1; default off: an hour at
        1 kHz, 1.4 GB, is stored in ~2 s but deflated in ~30 s, longer than launch waits
        before it escalates to SIGKILL, and saves only ~20 %)
    """

    def __init__(self, path, meta: dict | None = None, block_rows: int = DEFAULT_BLOCK_ROWS,
                 flush_period_s: float = 1.0, compress: bool = False, n_magnets: int = 16):
        if int(block_rows) < 1:
            raise HistoryError(f"history block_rows: expected >= 1, got {block_rows!r}")
        self.path = Path(path)
        self.part = stream_path(self.path)
        self.block_rows = int(block_rows)
        self.flush_period_s = float(flush_period_s)
        self.compress = bool(compress)
        self.rows = 0                 # samples appended so far
        self.flushed_rows = 0         # samples on disk
        self.blocks = 0
        self.closed = False
        n = self.block_rows
        self.columns = columns(n_magnets)
        self._cols = [np.empty((n, w)) if w > 1 else np.empty(n) for _, w in self.columns]
        self._t, self._g, self._gr, self._c, self._v = self._cols
        self._n = 0
        header = json.dumps({"format": "maglev plant history stream", "version": VERSION,
                             "columns": [list(c) for c in self.columns], "dtype": "<f8",
                             "meta": meta or {}}).encode()
        header += b"\0" * (-(len(MAGIC) + 8 + len(header)) % 8)
        try:
            if self.path.exists():
                self.path.unlink()    # a finished history of an earlier run: not ours
            self._fd = os.open(self.part, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.write(self._fd, MAGIC + struct.pack("<II", VERSION, len(header)) + header)
        except OSError as exc:
            raise HistoryError(f"history_file {self.path}: cannot write {self.part}: {exc}") from exc
        self._t0 = time.monotonic()
        self._due = self._t0 + self.flush_period_s if self.flush_period_s > 0 else math.inf

    def append(self, t, gaps, rates, currents, speed):
        """One sample (SI units: s, m, m/s, A, m/s)."""
        i = self._n
        self._t[i] = t
        self._g[i] = gaps
        self._gr[i] = rates
        self._c[i] = currents
        self._v[i] = speed
        self._n = i + 1
        self.rows += 1
        if self._n == self.block_rows or time.monotonic() >= self._due:
            self.flush()

    def flush(self):
        """Write the samples held to the stream (one block; readable after a SIGKILL)."""
        n = self._n
        if self.flush_period_s > 0:
            self._due = time.monotonic() + self.flush_period_s
        if n == 0 or self.closed:
            return
        parts = [memoryview(np.ascontiguousarray(c[:n])).cast("B") for c in self._cols]
        crc = 0
        for p in parts:
            crc = zlib.crc32(p, crc)
        head = _BLOCK.pack(_BLOCK_TAG, n, time.monotonic() - self._t0, crc, 0)
        _write_all(self._fd, [head, *parts], self.part)
        self._n = 0
        self.flushed_rows += n
        self.blocks += 1

    def close(self, meta: dict | None = None, final: bool = True) -> Path:
        """Flush, append ``meta`` to the stream, write ``path`` (.npz) and remove the stream
        (``final`` False: the stream is left complete, its ``.npz`` made later by :func:`finalize`)."""
        if self.closed:
            return self.path
        self.flush()
        self.closed = True
        body = json.dumps(meta or {}).encode()
        try:
            _write_all(self._fd, [_META.pack(_META_TAG, len(body), zlib.crc32(body), 0), body], self.part)
        finally:
            os.close(self._fd)
        if final:
            finalize(self.part, self.path, compress=self.compress)
        return self.path


def _write_all(fd, buffers, where):
    try:
        total = sum(len(b) for b in buffers)
        done = os.writev(fd, buffers)
        if done != total:         # a short write (rare): finish it piece by piece
            data = b"".join(bytes(b) for b in buffers)[done:]
            while data:
                data = data[os.write(fd, data):]
    except OSError as exc:
        raise HistoryError(f"history stream {where}: write failed: {exc}") from exc


def segment_path(path, i: int) -> Path:
    """Segment ``i`` of a rotated history ``path``: ``plant_history.npz`` -> ``plant_history_3.npz``."""
    p = Path(path)
    return p.with_name(f"{p.stem}_{int(i)}{p.suffix or '.npz'}")


def segments_of(path) -> list:
    """The segments of a rotated history on disk, in order (each its ``.npz`` or, not finished,
    its stream), or [] for a history that did not rotate."""
    p = Path(path)
    found = {}
    for f in p.parent.glob(f"{p.stem}_*{p.suffix or '.npz'}*"):
        rest = f.name[len(p.stem) + 1:]
        num = rest.split(".", 1)[0]
        if not num.isdigit() or not (rest == f"{num}{p.suffix}" or rest == f"{num}{p.suffix}{PART_SUFFIX}"):
            continue
        i = int(num)
        if i not in found or not f.name.endswith(PART_SUFFIX):
            found[i] = f                      # a finished segment before its stream
    return [found[i] for i in sorted(found)]


class RotatingHistory:
    """A history in segments, rotated as the recorder splits its bag: a new segment once the
    current one holds ``max_bytes`` of samples or spans ``max_duration_s`` of sim time.

    Segment i is ``plant_history_i.npz`` (each a history of its own, readable alone by
    :func:`read_history`, with its stream while it is written); at close ``path`` itself is
    written as the index: no samples, the run's metadata with ``segments`` (their file names).
    :func:`read_history` of ``path`` reads the segments back to back; of a killed run (no index),
    whatever segments are on disk. Nothing is ever deleted: rotation bounds each file, not the
    disk (a full disk stops the run, as it does an unrotated history).
    """

    def __init__(self, path, meta: dict | None = None, max_bytes: int = 0, max_duration_s: float = 0.0,
                 n_magnets: int = 16, **kw):
        if int(max_bytes) < 0 or not float(max_duration_s) >= 0:
            raise HistoryError(f"history rotation: expected max_bytes, max_duration_s >= 0, got "
                               f"{max_bytes!r}, {max_duration_s!r}")
        self.path = Path(path)
        self.meta = dict(meta or {})
        self.kw = dict(kw, n_magnets=n_magnets)
        width = sum(w for _, w in columns(n_magnets))
        self.max_rows = (max(1, int(max_bytes) // (8 * width)) if max_bytes else 0)
        self.max_duration_s = float(max_duration_s)
        self.segments = []                    # file names of the finished segments
        self.closed = False
        self._done_rows = 0
        for old in [self.path, *segments_of(self.path)]:
            for f in (old, stream_path(old)):
                if f.exists():
                    f.unlink()                # a history (or a killed run's stream) of an earlier run: not ours
        self._open()

    def _open(self):
        i = len(self.segments)
        self._seg = HistoryWriter(segment_path(self.path, i), {**self.meta, "segment": i}, **self.kw)
        self._seg_t0 = None

    @property
    def rows(self) -> int:
        return self._done_rows + self._seg.rows

    @property
    def flushed_rows(self) -> int:
        return self._done_rows + self._seg.flushed_rows

    def append(self, t, gaps, rates, currents, speed):
        seg = self._seg
        if seg.rows and ((self.max_rows and seg.rows >= self.max_rows) or
                         (self.max_duration_s and t - self._seg_t0 >= self.max_duration_s)):
            self._rotate()
            seg = self._seg
        if self._seg_t0 is None:
            self._seg_t0 = float(t)
        seg.append(t, gaps, rates, currents, speed)

    def _rotate(self):
        # the segment's stream is closed (its metadata appended) but made its .npz only at the
        # end of the run: no column-by-column rewrite of hundreds of MB inside the loop
        seg = self._seg
        seg.close({**self.meta, "segment": len(self.segments), "history_complete": True,
                   "steps": max(seg.rows - 1, 0), "wall_time_s": time.monotonic() - seg._t0}, final=False)
        self.segments.append(seg.path.name)
        self._done_rows += seg.rows
        self._open()

    def flush(self):
        self._seg.flush()

    def close(self, meta: dict | None = None) -> Path:
        """Close the last segment (with ``meta``), then write the index ``path``."""
        if self.closed:
            return self.path
        full = {**self.meta, **(meta or {})}
        self._seg.close({**full, "segment": len(self.segments)})
        self.segments.append(self._seg.path.name)
        self._done_rows += self._seg.rows
        self.closed = True
        for name in self.segments[:-1]:
            f = self.path.with_name(name)
            if stream_path(f).exists():
                finalize(stream_path(f), f, compress=self.kw.get("compress", False))
        _write_index(self.path, {**full, "segments": list(self.segments)}, self.kw["n_magnets"])
        return self.path


def _write_index(path, meta, n_magnets=16):
    tmp = Path(path).with_name(Path(path).name + ".tmp")
    try:
        arrays = {name: np.zeros((0, w)) if w > 1 else np.zeros(0) for name, w in columns(n_magnets)}
        with open(tmp, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)
    except OSError as exc:
        raise HistoryError(f"history_file {path}: cannot write the index of its segments: {exc}") from exc


def open_history(path, meta: dict | None = None, max_bytes: int = 0, max_duration_s: float = 0.0, **kw):
    """A :class:`HistoryWriter` for ``path`` (a :class:`RotatingHistory` with ``max_bytes`` or
    ``max_duration_s``), or a :class:`NullHistory` when ``path`` is ""."""
    if not path:
        return NullHistory()
    if max_bytes or max_duration_s:
        return RotatingHistory(path, meta, max_bytes, max_duration_s, **kw)
    return HistoryWriter(path, meta, **kw)


# ---------------------------------------------------------------------------
# reading the stream
# ---------------------------------------------------------------------------
class _Stream:
    """The blocks of a stream file: offsets and row counts (``array``s), metadata."""

    def __init__(self, part: Path):
        self.path = part
        try:
            self._f = open(part, "rb")
        except OSError as exc:
            raise HistoryError(f"history stream {part}: {exc}") from exc
        f = self._f
        head = f.read(len(MAGIC) + 8)
        if len(head) < len(MAGIC) + 8 or head[:len(MAGIC)] != MAGIC:
            f.close()
            raise HistoryError(f"history stream {part}: not a maglev history stream (no {MAGIC!r} header)")
        version, n = struct.unpack_from("<II", head, len(MAGIC))
        if version != VERSION:
            f.close()
            raise HistoryError(f"history stream {part}: version {version}, this reader knows {VERSION}")
        try:
            self.header = json.loads(f.read(n).rstrip(b"\0"))
        except ValueError as exc:
            f.close()
            raise HistoryError(f"history stream {part}: damaged header: {exc}") from exc
        cols = [tuple(c) for c in self.header.get("columns", [])]
        n = cols[1][1] if len(cols) == len(COLUMNS) and len(cols[1]) == 2 else None
        try:
            expected = columns(n) if isinstance(n, int) else COLUMNS
        except HistoryError:
            expected = COLUMNS
        if cols != [tuple(c) for c in expected]:
            f.close()
            raise HistoryError(f"history stream {part}: columns {cols}, expected {list(expected)} "
                               "(16 per car)")
        self.columns = expected
        self.row_doubles = sum(w for _, w in expected)
        self.offsets = array("q")     # payload offset of each complete block
        self.counts = array("q")
        self.rows = 0
        self.wall_s = None
        self.closing_meta = None
        self.damaged = None           # what ended the scan early, if not the end of the file
        size = os.fstat(f.fileno()).st_size
        pos = f.tell()
        while pos < size:
            tag = f.read(4)
            f.seek(pos)
            if tag == _BLOCK_TAG:
                h = f.read(_BLOCK.size)
                if len(h) < _BLOCK.size:
                    self.damaged = f"block header cut short at byte {pos}"
                    break
                _, rows, wall, crc, _ = _BLOCK.unpack(h)
                nbytes = rows * self.row_doubles * 8
                payload = pos + _BLOCK.size
                if rows < 1 or payload + nbytes > size:
                    self.damaged = f"block at byte {pos} cut short ({rows} rows announced)"
                    break
                if _crc_of(f, payload, nbytes) != crc:
                    self.damaged = f"block at byte {pos}: CRC mismatch"
                    break
                self.offsets.append(payload)
                self.counts.append(rows)
                self.rows += rows
                self.wall_s = wall
                pos = payload + nbytes
                f.seek(pos)
            elif tag == _META_TAG:
                h = f.read(_META.size)
                _, n, crc, _ = _META.unpack(h) if len(h) == _META.size else (None, -1, 0, 0)
                body = f.read(n) if n >= 0 else b""
                if n < 0 or len(body) < n or zlib.crc32(body) != crc:
                    self.damaged = f"closing metadata at byte {pos} cut short or damaged"
                    break
                self.closing_meta = json.loads(body)
                pos = f.tell()
            else:
                self.damaged = f"unknown record at byte {pos}"
                break

    def column(self, k):
        """Byte segments of column ``k``: (offset, nbytes) per block."""
        before = sum(w for _, w in self.columns[:k])
        w = self.columns[k][1]
        for off, rows in zip(self.offsets, self.counts):
            yield off + before * rows * 8, w * rows * 8

    def read(self, off, n):
        self._f.seek(off)
        return self._f.read(n)

    def meta(self) -> dict:
        """The run's metadata: the closing record, or the header's plus what the blocks say."""
        if self.closing_meta is not None:
            return {**self.header.get("meta", {}), **self.closing_meta, "history_complete": True}
        m = dict(self.header.get("meta", {}))
        t_last = None
        if self.rows:
            self._f.seek(self.offsets[-1] + (self.counts[-1] - 1) * 8)
            t_last = struct.unpack("<d", self._f.read(8))[0]
        m.update(steps=max(self.rows - 1, 0), sim_time_s=t_last if t_last is not None else 0.0,
                 wall_time_s=self.wall_s, status="killed",
                 error=(f"the plant did not close its history (killed?): it ends at its last "
                        f"flush, {self.rows} samples" + (f" to t = {t_last:.3f} s" if t_last is not None else "")
                        + (f"; {self.damaged}" if self.damaged else "")),
                 rejected=m.get("rejected", {}), history_complete=False)
        return m

    def close(self):
        self._f.close()


def _crc_of(f, off, n, chunk=1 << 20):
    f.seek(off)
    crc = 0
    while n > 0:
        b = f.read(min(chunk, n))
        if not b:
            break
        crc = zlib.crc32(b, crc)
        n -= len(b)
    return crc


def finalize(part, path=None, meta: dict | None = None, compress: bool = False) -> Path:
    """Write the ``.npz`` of stream ``part`` (default: next to it, without ``.part``),
    streamed column by column, then remove the stream. ``meta`` overrides the stream's."""
    part = Path(part)
    path = Path(path) if path is not None else _final_path(part)
    s = _Stream(part)
    tmp = path.with_name(path.name + ".tmp")
    mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    try:
        with zipfile.ZipFile(tmp, "w", compression=mode, compresslevel=1 if compress else None,
                             allowZip64=True) as zf:
            for k, (name, w) in enumerate(s.columns):
                shape = (s.rows,) if w == 1 else (s.rows, w)
                with zf.open(name + ".npy", "w", force_zip64=True) as out:
                    np.lib.format.write_array_header_1_0(
                        out, {"descr": "<f8", "fortran_order": False, "shape": shape})
                    for off, n in s.column(k):
                        out.write(s.read(off, n))
            with zf.open("meta.npy", "w") as out:
                np.lib.format.write_array(out, np.array(json.dumps(meta if meta is not None else
                                                                   s.meta())))
        os.replace(tmp, path)
    except OSError as exc:
        raise HistoryError(f"history_file {path}: cannot write it from {part}: {exc}") from exc
    finally:
        s.close()
        if tmp.exists():
            tmp.unlink()
    part.unlink()
    return path


def recover(path) -> Path | None:
    """After a killed plant: turn the stream of ``history_file`` ``path`` into the ``.npz``
    (up to its last complete block). Returns the ``.npz`` path, or None if there is no stream."""
    part = stream_path(path)
    if not part.exists():
        segs = segments_of(path)
        if not segs:
            return None
        # a rotated history: each segment's stream made its .npz, then the index of them all
        done = [finalize(f, _final_path(f)) if f.name.endswith(PART_SUFFIX) else f for f in segs]
        _, meta = _read_segments(done, None)
        meta = {**meta, "history_complete": False}
        _write_index(_final_path(path), meta, len(meta.get("names") or []) or 16)
        return _final_path(path)
    return finalize(part, _final_path(path))


def read_history(path) -> tuple:
    """``(arrays, meta)`` of a history: ``arrays`` maps t (N,), gaps, gap_rates, currents
    (N, 16) and speed (N,) (SI units), ``meta`` is the run's metadata with
    ``history_complete`` (False: the plant was killed; the arrays end at its last flush).
    A train's history has 16 N magnet columns, car by car (``meta["names"]``).

    ``path``: the ``history_file`` (.npz); when it is absent its stream ``path + ".part"``
    is read. A stream may be given directly.
    """
    p = Path(path)
    part = stream_path(p)
    if not p.name.endswith(PART_SUFFIX) and p.exists():
        try:
            with np.load(p) as h:
                arrays = {name: h[name] for name, _ in COLUMNS}
                meta = json.loads(str(h["meta"]))
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            if not part.exists():
                raise HistoryError(f"history_file {p}: unreadable: {exc}") from exc
        else:
            meta.setdefault("history_complete", True)
            if "segments" in meta:              # a rotated history's index: its segments in order
                return _read_segments([p.with_name(n) for n in meta["segments"]], meta)
            return arrays, meta
    if not part.exists():
        segs = segments_of(p)
        if segs:                                 # a rotated history whose plant was killed
            arrays, meta = _read_segments(segs, None)
            meta["history_complete"] = False
            return arrays, meta
        raise HistoryError(f"history_file {p}: no such file (nor its stream {part.name})")
    s = _Stream(part)
    try:
        arrays = {}
        for k, (name, w) in enumerate(s.columns):
            buf = bytearray()
            for off, n in s.column(k):
                buf += s.read(off, n)
            a = np.frombuffer(bytes(buf), dtype="<f8")
            arrays[name] = a.reshape(-1, w) if w > 1 else a
        meta = s.meta()
    finally:
        s.close()
    return arrays, meta


def _read_segments(files, meta):
    parts, metas = [], []
    last = None
    for f in files:
        if not f.exists() and not stream_path(f).exists():
            raise HistoryError(f"history_file {f}: a segment of the history is missing")
        a, m = read_history(f)
        parts.append(a)
        metas.append(m)
        last = m
    arrays = {name: np.concatenate([a[name] for a in parts]) for name, _ in COLUMNS}
    out = dict(meta if meta is not None else (last or {}))
    out["segments"] = [f.name for f in files]
    if meta is None:
        # a killed run's segments: the totals of them all, not of the last one alone
        n = len(arrays["t"])
        out.update(steps=max(n - 1, 0), sim_time_s=float(arrays["t"][-1]) if n else 0.0,
                   wall_time_s=sum(float(m.get("wall_time_s") or 0.0) for m in metas))
    return arrays, out


def stream_rows(path) -> int:
    """Samples flushed so far to the stream of ``history_file`` ``path`` (block headers
    only, no CRC check: cheap enough to poll while the plant runs; a rotated history's: every
    segment's); 0 if there is none."""
    part = stream_path(path)
    if not part.exists() and segments_of(path):
        total = 0
        for f in segments_of(path):
            if f.name.endswith(PART_SUFFIX):
                total += stream_rows(_final_path(f))
            else:
                with np.load(f) as h:
                    total += len(h["t"])
        return total
    try:
        f = open(part, "rb")
    except OSError:
        return 0
    with f:
        head = f.read(len(MAGIC) + 8)
        if len(head) < len(MAGIC) + 8 or head[:len(MAGIC)] != MAGIC:
            return 0
        n_head = struct.unpack_from("<I", head, len(MAGIC) + 4)[0]
        try:
            row_doubles = sum(w for _, w in json.loads(f.read(n_head).rstrip(b"\0"))["columns"])
        except (ValueError, KeyError, TypeError):
            return 0
        pos = len(head) + n_head
        size = os.fstat(f.fileno()).st_size
        rows = 0
        while pos + _BLOCK.size <= size:
            f.seek(pos)
            tag, n, _, _, _ = _BLOCK.unpack(f.read(_BLOCK.size))
            end = pos + _BLOCK.size + n * row_doubles * 8
            if tag != _BLOCK_TAG or end > size:
                break
            rows += n
            pos = end
        return rows
