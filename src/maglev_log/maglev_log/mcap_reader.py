"""The reader of MCAP logs (:class:`LogReader`): a log written by :class:`maglev_log.mcap_log.BagWriter`
or by rosbag2 (MCAP, ``ros2`` profile), scanned record by record, so a file cut short (no summary:
the recorder was killed) reads up to its last complete chunk, and a damaged part is skipped,
counted and named. Plain Python: no rclpy import. The names are importable from
:mod:`maglev_log.mcap_log` too (the writer and the message definitions live there).
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path

import yaml

from maglev_log.mcap_log import MAGIC, METADATA_KEY, METADATA_NAME, LogError, load_qos_profiles


@dataclass
class ChannelInfo:
    id: int
    topic: str
    type: str
    message_encoding: str
    qos_profiles: list
    definition: str
    metadata: dict
    #: the schema's encoding (``ros2msg``, ``ros2idl``, ``unknown``, or "" without a schema)
    definition_encoding: str = ""


def _split_index(p: Path):
    m = re.search(r"_(\d+)\.mcap$", p.name)
    return (int(m.group(1)) if m else -1, p.name)


def resolve_log_paths(path) -> list:
    """The MCAP files of ``path``: a ``.mcap`` file, or every file of a bag directory in split
    order (``NAME_0.mcap``, ``NAME_1.mcap``, ...: a bag split by size or duration, as
    ``ros2 bag record --max-bag-size`` writes it)."""
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob("*.mcap"), key=_split_index)
        if not files:
            raise LogError(f"{p}: bag directory holds no .mcap file")
        listed = _listed(p)
        if listed:
            # metadata.yaml's files, then any later split file of the same bag (a recorder
            # killed after its last split had not listed the file it was writing)
            stem = re.sub(r"_\d+$", "", Path(listed[-1]).stem)
            have = [p / n for n in listed if (p / n).is_file()]
            last = _split_index(have[-1])[0] if have else -1
            have += [f for f in files if f not in have and re.sub(r"_\d+$", "", f.stem) == stem
                     and _split_index(f)[0] > last]
            if have:
                return have
        stems = sorted({re.sub(r"_\d+$", "", f.stem) for f in files})
        if len(stems) > 1:
            raise LogError(f"{p}: holds the files of more than one bag ({', '.join(f.name for f in files)}) "
                           "and no metadata.yaml naming its own; give the file")
        return files
    if not p.is_file():
        raise LogError(f"{p}: no such log file or bag directory")
    return [p]


def _listed(bag: Path) -> list:
    """The files ``metadata.yaml`` of a bag directory lists (``relative_file_paths``), or []."""
    f = bag / "metadata.yaml"
    try:
        info = yaml.safe_load(f.read_text()) or {}
        names = (info.get("rosbag2_bagfile_information") or {}).get("relative_file_paths") or []
        return [str(n) for n in names if isinstance(n, str) and "/" not in n and n.endswith(".mcap")]
    except (OSError, yaml.YAMLError, AttributeError):
        return []


def resolve_log_path(path) -> Path:
    """The (first) MCAP file of ``path`` (a ``.mcap`` file, or a bag directory)."""
    return resolve_log_paths(path)[0]


_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA, _OP_DATA_END, _OP_FOOTER = (
    0x03, 0x04, 0x05, 0x06, 0x0C, 0x0F, 0x02)
_REC = struct.Struct("<BQ")
#: the largest chunk a reader decompresses (rosbag2 writes chunks of about 768 KiB, BagWriter of
#: 4 MiB): a chunk record that says more is damaged, and reading it would take unbounded memory
MAX_CHUNK_BYTES = 256 << 20
_MSG = struct.Struct("<HIQQ")


def _read_str(b, o):
    (n,) = struct.unpack_from("<I", b, o)
    return bytes(b[o + 4:o + 4 + n]).decode(), o + 4 + n


def _parse_schema(b):
    (sid,) = struct.unpack_from("<H", b, 0)
    name, o = _read_str(b, 2)
    enc, o = _read_str(b, o)
    (n,) = struct.unpack_from("<I", b, o)
    return sid, name, enc, bytes(b[o + 4:o + 4 + n]).decode("utf-8", "replace")


def _read_map(b, o):
    """An MCAP ``Map<string, string>`` at ``o``: (dict, offset after it)."""
    (n,) = struct.unpack_from("<I", b, o)
    o += 4
    end = o + n
    d = {}
    while o < end:
        k, o = _read_str(b, o)
        d[k], o = _read_str(b, o)
    return d, o


def _parse_channel(b):
    cid, sid = struct.unpack_from("<HH", b, 0)
    topic, o = _read_str(b, 4)
    enc, o = _read_str(b, o)
    meta, _ = _read_map(b, o)
    return cid, sid, topic, enc, meta


def _decompress(kind, data, size):
    if kind == "":
        return data
    if kind == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if kind == "lz4":
        import lz4.frame
        return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size)
    raise LogError(f"unsupported chunk compression {kind!r}")


class LogReader:
    """Reads a log written by :class:`BagWriter` or rosbag2 (MCAP, ``ros2`` profile).

    It scans the data section record by record, so a file cut short (no
    summary: the recorder was killed) reads up to its last complete chunk;
    ``truncated`` then says so, and ``damaged`` names a part that could not be
    read (bad CRC, garbage at the end). ``messages(topics)`` yields
    ``(channel, log_time_ns, publish_time_ns, data)`` in file order, which is
    receive order only roughly (the recorder takes in batches); sort by log
    time where order matters.
    """

    def __init__(self, path):
        #: the bag's files in split order (one for a bag that was not split); ``path`` the first
        self.paths = resolve_log_paths(path)
        self.path = self.paths[0]
        self.size = sum(f.stat().st_size for f in self.paths)
        self.schemas = {}
        #: channels by an id of the whole bag: a split bag's files each register their channels,
        #: and the same topic and type keep one id (the first file's) across them
        self.channels = {}
        self._by_key = {}         # (topic, type, encoding) -> id of the bag
        self._local = {}          # this file's channel id -> id of the bag
        self.metadata = {}
        self.truncated = False
        self.damaged = None       # why part of the file was skipped, if it was
        self.bad_records = 0      # message records too short to hold a message
        self.counts = {}
        with open(self.path, "rb") as f:
            head = f.read(8)
        if head != MAGIC:
            raise LogError(f"{self.path}: not an MCAP file (bad magic)")

    # -- record scanning ---------------------------------------------------
    def _records(self, progress=None):
        """Top-level (opcode, body) pairs; chunks are opened (CRC checked), their records yielded.

        A file cut short ends the scan (``truncated``); a damaged part (bad CRC, a chunk that
        does not decompress, a record running past its end, an unknown opcode) is skipped or
        ends the scan, and ``damaged`` says where and why: what was read before stays good.
        """
        for i, path in enumerate(self.paths):
            self.schemas, self._local = {}, {}
            yield None, None                    # a new file: its own channel ids
            if i:
                with open(path, "rb") as f:
                    head = f.read(8)
                if head != MAGIC:
                    self._damage(f"{path.name}: not an MCAP file (bad magic); skipped")
                    continue
            was = self.truncated
            self.truncated = False
            yield from self._records_of(path, progress)
            if self.truncated and i < len(self.paths) - 1:
                self._damage(f"{path.name}: cut short (not the bag's last file)")
            self.truncated = self.truncated or was

    def _records_of(self, path, progress=None):
        import mmap
        with open(path, "rb") as f:
            if path.stat().st_size <= 8:
                self.truncated = True
                return
            data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)

        def release(upto):
            # the pages read so far need not stay mapped: a long replay or analysis would
            # otherwise hold the whole file resident (RssFile; issue 16). They are
            # re-read from the file if a message still referenced is touched again.
            try:
                data.madvise(mmap.MADV_DONTNEED, 0, upto - upto % mmap.PAGESIZE)
            except (AttributeError, OSError, ValueError):
                pass
        try:
            yield from self._scan(memoryview(data), progress, release)
        except (struct.error, UnicodeDecodeError, IndexError) as exc:
            raise LogError(f"{path}: malformed record ({exc})") from None

    def _damage(self, why):
        if self.damaged is None:
            self.damaged = why

    #: bytes of the file kept mapped behind the read position (see ``_records``)
    RELEASE_BEHIND = 32 << 20

    def _scan(self, b, progress, release=None):
        o = 8
        n = len(b)
        done_report = 0
        released = 0
        while o + 9 <= n:
            op, length = _REC.unpack_from(b, o)
            body_start = o + 9
            if op == 0 or op > 0x0F:
                self.truncated = True
                self._damage(f"unknown record opcode {op:#x} at byte {o} (the end of the file is damaged)")
                return
            if body_start + length > n:
                self.truncated = True
                return
            body = b[body_start:body_start + length]
            at = o
            o = body_start + length
            if progress is not None and o - done_report > (1 << 22):
                done_report = o
                progress(o, n)
            if release is not None and o - released > 2 * self.RELEASE_BEHIND:
                released = o - self.RELEASE_BEHIND
                release(released)
            if op == _OP_CHUNK:
                chunk = self._open_chunk(body, at)
                if chunk is None:
                    continue
                q = 0
                m = len(chunk)
                while q + 9 <= m:
                    op2, l2 = _REC.unpack_from(chunk, q)
                    if q + 9 + l2 > m:
                        self._damage(f"chunk at byte {at}: a record runs past the chunk's end")
                        break
                    if op2 == _OP_MESSAGE and l2 < _MSG.size:
                        self.bad_records += 1
                    else:
                        yield op2, chunk[q + 9:q + 9 + l2]
                    q += 9 + l2
            elif op == _OP_DATA_END:
                if progress is not None:
                    progress(n, n)
                return
            else:
                yield op, body
        self.truncated = True

    def _open_chunk(self, body, at):
        """The decompressed records of a chunk, or None (damaged: noted, skipped)."""
        import zlib
        _, _, usize, crc = struct.unpack_from("<QQQI", body, 0)
        kind, p = _read_str(body, 28)
        (clen,) = struct.unpack_from("<Q", body, p)
        if usize > MAX_CHUNK_BYTES:
            self._damage(f"chunk at byte {at} says it holds {usize} bytes (more than "
                         f"{MAX_CHUNK_BYTES >> 20} MiB: no writer's chunk); skipped")
            return None
        try:
            chunk = _decompress(kind, bytes(body[p + 8:p + 8 + clen]), usize)
        except LogError:
            raise
        except Exception as exc:  # noqa: BLE001 - zstd/lz4 errors of a damaged chunk
            self._damage(f"chunk at byte {at} does not decompress ({exc}); skipped")
            return None
        if len(chunk) != usize or (crc and zlib.crc32(chunk) != crc):
            self._damage(f"chunk at byte {at}: size or CRC does not match; skipped")
            return None
        return memoryview(chunk)

    def _note(self, op, body):
        """Take a schema, channel or metadata record; a malformed one is skipped, counted in
        ``bad_records`` and named in ``damaged`` (the messages of the other channels read on).
        Returns whether it was taken."""
        try:
            self._take_record(op, body)
        except (struct.error, UnicodeDecodeError, IndexError, ValueError) as exc:
            self.bad_records += 1
            kind = {_OP_SCHEMA: "schema", _OP_CHANNEL: "channel", _OP_METADATA: "metadata"}.get(op, f"{op:#x}")
            self._damage(f"a malformed {kind} record ({exc}); skipped")
            return False
        return True

    def _take_record(self, op, body):
        if op == _OP_SCHEMA:
            sid, name, enc, text = _parse_schema(body)
            self.schemas[sid] = (name, enc, text)
        elif op == _OP_CHANNEL:
            cid, sid, topic, enc, meta = _parse_channel(body)
            name, senc, text = self.schemas.get(sid, ("", "", ""))
            key = (topic, name, enc)
            gid = self._by_key.get(key)
            if gid is None:
                gid = cid if cid not in self.channels else max(self.channels) + 1
                self._by_key[key] = gid
            self._local[cid] = gid
            self.channels[gid] = ChannelInfo(gid, topic, name, enc,
                                             load_qos_profiles(meta.get("offered_qos_profiles", "")),
                                             text, meta, senc)
        elif op == _OP_METADATA:
            name, o = _read_str(body, 0)
            self.metadata[name], _ = _read_map(body, o)

    def messages(self, topics=None, progress=None):
        """Yield ``(channel, log_time_ns, publish_time_ns, data)`` of the chosen topics.

        ``topics``: None (all), a collection of topic names, or a predicate on the
        :class:`ChannelInfo`. Every message scanned is counted in ``self.counts``
        (per topic), chosen or not.
        """
        if topics is None:
            pick = None
        elif callable(topics):
            pick = topics
        else:
            names = set(topics)
            pick = lambda ch: ch.topic in names  # noqa: E731
        wanted = {}           # channel id -> ChannelInfo or False
        per_id = {}
        unpack = _MSG.unpack_from
        unknown = {}          # messages of a channel id no channel record of its file named
        try:
            for op, body in self._records(progress):
                if op == _OP_MESSAGE:
                    if len(body) < _MSG.size:
                        self.bad_records += 1            # a message record too short to be one
                        continue
                    cid, _, log_t, pub_t = unpack(body, 0)
                    w = wanted.get(cid)
                    if w is None:
                        gid = self._local.get(cid)
                        c = None if gid is None else self.channels.get(gid)
                        if c is None:                    # no channel record (yet) in its file
                            unknown[cid] = unknown.get(cid, 0) + 1
                            continue
                        w = wanted[cid] = (c, pick is None or pick(c))
                    c, chosen = w
                    per_id[c.id] = per_id.get(c.id, 0) + 1
                    if chosen:
                        yield c, log_t, pub_t, body[22:]
                elif op is None:
                    wanted.clear()                       # a new file of the bag: its own ids
                elif self._note(op, body) and op == _OP_CHANNEL:
                    wanted.pop(struct.unpack_from("<H", body, 0)[0], None)
        finally:
            self.counts = {}
            for gid, n in per_id.items():
                t = self.channels[gid].topic if gid in self.channels else f"<channel {gid}>"
                self.counts[t] = self.counts.get(t, 0) + n
            for cid, n in unknown.items():
                self.counts[f"<channel {cid}>"] = self.counts.get(f"<channel {cid}>", 0) + n

    def messages_in_time_order(self, topics=None, window_ns: int = 2_000_000_000, progress=None):
        """Like :meth:`messages`, sorted by log time through a reorder buffer of
        ``window_ns`` of log time (the file is in time order but for batches; a message
        more out of order than the window comes as soon as it is read, and is counted in
        ``self.reordered_late``)."""
        import heapq
        heap = []
        seq = 0
        newest = None
        self.reordered_late = 0
        last = [None]

        def pop():
            out = heapq.heappop(heap)[2]
            if last[0] is not None and out[1] < last[0]:
                self.reordered_late += 1
            last[0] = out[1] if last[0] is None else max(last[0], out[1])
            return out

        for item in self.messages(topics, progress):
            t = item[1]
            newest = t if newest is None else max(newest, t)
            heapq.heappush(heap, (t, seq, item))
            seq += 1
            while heap and heap[0][0] < newest - window_ns:
                yield pop()
        while heap:
            yield pop()

    def summary(self) -> dict:
        """Per-topic counts and times from a full scan (works on truncated files)."""
        counts = {}
        first = last = None
        for ch, t, _, _ in self.messages():
            c = counts.setdefault(ch.topic, [0, ch.type])
            c[0] += 1
            first = t if first is None else min(first, t)
            last = t if last is None else max(last, t)
        return {"topics": {k: {"type": v[1], "count": v[0]} for k, v in counts.items()},
                "start_ns": first, "end_ns": last, "truncated": self.truncated}

    def bag_metadata(self) -> dict | None:
        """The ``rosbag2`` metadata record, parsed (after a full scan), or None."""
        m = self.metadata.get(METADATA_NAME, {}).get(METADATA_KEY)
        return yaml.safe_load(m) if m else None
