"""MCAP logs the way rosbag2 (Jazzy, storage plugin ``mcap``) writes them, and a
fast reader for them. Plain Python: no rclpy import.

A log is a *bag directory* ``NAME/`` holding ``NAME_0.mcap`` and
``metadata.yaml`` (what ``ros2 bag record -s mcap -o NAME`` makes; ``ros2 bag
info|play`` take the directory or the file). The MCAP file is complete on its
own:

* header profile ``ros2``;
* one schema per message type, encoding ``ros2msg``, data = the complete message
  definition byte for byte as rosbag2 Jazzy's recorder builds it
  (``LocalMessageDefinitionSource``, see :func:`complete_definition`): the ``.msg`` text,
  then every nested type once after a line of 80 ``=`` and ``MSG: pkg/Type`` named as the
  field names it (``MSG: std_msgs/Header``: the form Foxglove's ``@foxglove/rosmsg``
  needs; the reader here accepts any form, it decodes by type name);
* one channel per topic, message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (YAML list, rosbag2 metadata version 9 spelling)
  and ``topic_type_hash`` when known;
* messages as the raw serialized bytes from the subscription, log time =
  receive time, publish time = the publisher's source timestamp;
* chunked and compressed (zstd by default), message indexes, a ``rosbag2``
  metadata record (``serialized_metadata``: the bag metadata YAML) and the
  summary with statistics at the end.

Channel and schema records are written in a chunk of their own that is
flushed at once, and :meth:`BagWriter.flush` completes the open chunk, so a
writer killed without warning leaves every flushed chunk readable
(:func:`iter_messages` reads such a file without its summary).
"""
from __future__ import annotations

import datetime as _dt
import os
import re
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from maglev_core.errors import MaglevError

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
METADATA_NAME = "rosbag2"
METADATA_KEY = "serialized_metadata"
#: rosbag2 metadata version of ROS 2 Jazzy
ROSBAG2_VERSION = 9
ROS_DISTRO = "jazzy"
SEPARATOR = "=" * 80
#: RMW_DURATION_INFINITE as rosbag2 writes it
DURATION_INFINITE = {"sec": 9223372036, "nsec": 854775807}
DURATION_UNSPECIFIED = {"sec": 0, "nsec": 0}
COMPRESSIONS = ("zstd", "lz4", "none")
MAGIC = b"\x89MCAP0\r\n"

_BUILTIN = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
            "int32", "uint32", "int64", "uint64", "string", "wstring"}


class LogError(MaglevError, RuntimeError):
    """A log that cannot be written or read; the message names the file."""


# ---------------------------------------------------------------------------
# message definitions
# ---------------------------------------------------------------------------
def _share_dirs():
    seen = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            seen.append(Path(prefix) / "share")
    venv = os.environ.get("VIRTUAL_ENV")
    if venv:
        seen.append(Path(venv) / "share")
    import sys
    seen.append(Path(sys.prefix) / "share")
    return seen


def _ament_share(pkg: str):
    """The share directory of ``pkg`` from the ament index, or None when there is no index
    (no ROS here) or it does not know the package: the callers then search the prefixes."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(pkg))
    except (KeyError, ValueError):       # PackageNotFoundError is a KeyError
        return None


def _msg_file(type_name: str) -> Path:
    pkg, kind, name = _split_type(type_name)
    share = _ament_share(pkg)
    if share is not None:
        p = share / kind / f"{name}.{kind}"
        if p.is_file():
            return p
    for share in _share_dirs():
        p = share / pkg / kind / f"{name}.{kind}"
        if p.is_file():
            return p
    raise LogError(f"no definition file {pkg}/{kind}/{name}.{kind} for message type {type_name!r} "
                   "in AMENT_PREFIX_PATH")


def _split_type(type_name: str):
    parts = type_name.split("/")
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    raise LogError(f"not a ROS type name (package/msg/Type): {type_name!r}")


# rosbag2 Jazzy, rosbag2_cpp/src/rosbag2_cpp/message_definitions/local_message_definition_source.cpp:
# the same patterns, the same primitive set (it has no "wstring": a .msg with a wstring field
# has no complete .msg definition there and falls back to IDL, and so it does here).
_TYPENAME_RE = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$", re.ASCII)
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+", re.ASCII)
_IDL_INCLUDE_RE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)", re.ASCII)
_ROSBAG2_PRIMITIVES = frozenset(_BUILTIN - {"wstring"})
_MAX_DEPTH = 50        # ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH


class _NotFound(Exception):
    pass


class _NotUnderstood(Exception):
    pass


def _dependencies(text: str, package: str) -> list:
    """The field types a ``.msg`` text names, rosbag2's way: every line that starts (after
    blanks) with a name and whitespace; a name without ``/`` is in ``package``; each name
    as the file writes it (``std_msgs/Header``), sorted (a C++ ``std::set``)."""
    deps = set()
    for m in _MSG_FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _ROSBAG2_PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def _idl_dependencies(text: str) -> list:
    return sorted({m.group(1) for m in _IDL_INCLUDE_RE.finditer(text)})


def _definition_file(type_name: str, ext: str) -> Path:
    """``share/<pkg>/msg/<Type><ext>`` of a type name in rosbag2's spelling (``pkg/Type``,
    ``pkg/msg/Type``)."""
    m = _TYPENAME_RE.match(type_name)
    if not m:
        raise _NotUnderstood(type_name)
    pkg, name = m.group(1), m.group(2)
    cands = [d for d in (_ament_share(pkg),) if d is not None]
    cands += [share / pkg for share in _share_dirs()]
    for d in cands:
        p = d / "msg" / f"{name}{ext}"
        if p.is_file():
            return p
    raise _NotFound(type_name)


@dataclass(frozen=True)
class MessageDefinition:
    """A complete message definition as rosbag2 stores it in a schema record.

    ``encoding``: ``ros2msg``, ``ros2idl`` (no ``.msg`` file for the type or one of its
    dependencies) or ``unknown`` (no definition found; ``text`` is empty).
    """

    type: str
    encoding: str
    text: str


def _full_text(root: str, kind: str) -> str:
    ext = {"MSG": ".msg", "IDL": ".idl"}[kind]
    seen = set()
    cache = {}

    def spec(tn):
        if tn not in cache:
            path = _definition_file(tn, ext)
            text = path.read_bytes().decode("utf-8", "surrogateescape")
            pkg = _TYPENAME_RE.match(tn).group(1)
            cache[tn] = (text, _dependencies(text, pkg) if kind == "MSG" else _idl_dependencies(text))
        return cache[tn]

    def append(tn, depth):
        if depth <= 0:
            raise LogError(f"reached the maximum depth resolving the definition of {root!r}")
        text, deps = spec(tn)
        out = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                out.append(f"\n{SEPARATOR}\n{kind}: {dep}\n")
                out.append(append(dep, depth - 1))
        return "".join(out)

    head = "" if kind == "MSG" else f"{SEPARATOR}\n{kind}: {root}\n"
    return head + append(root, _MAX_DEPTH)


def complete_definition(type_name: str) -> MessageDefinition:
    """The complete definition of ``type_name`` exactly as rosbag2 (Jazzy) records it
    (``LocalMessageDefinitionSource::get_full_text``): the type's ``.msg`` text, then every
    dependency once, depth first, each after a line of 80 ``=`` and ``MSG: <name>`` where
    ``<name>`` is the field type as the ``.msg`` writes it (``std_msgs/Header``; a type of the
    same package gets its package: ``diagnostic_msgs/KeyValue``), dependencies of one
    definition in sorted order. No ``.msg`` for it or a dependency: the ``.idl`` files
    (``ros2idl``, every part after ``IDL: pkg/msg/Type``); none either: encoding ``unknown``
    and no text (rosbag2 records the topic all the same)."""
    for kind, enc in (("MSG", "ros2msg"), ("IDL", "ros2idl")):
        try:
            return MessageDefinition(type_name, enc, _full_text(type_name, kind))
        except _NotFound:
            continue
        except _NotUnderstood:
            break
    return MessageDefinition(type_name, "unknown", "")


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` text of ``pkg/msg/Type`` (see :func:`complete_definition`);
    :class:`LogError` naming the type when it has no complete ``.msg`` definition."""
    _split_type(type_name)
    d = complete_definition(type_name)
    if d.encoding != SCHEMA_ENCODING:
        raise LogError(f"no definition file for message type {type_name!r} (or one of its field types) "
                       "in AMENT_PREFIX_PATH (share/<package>/msg/<Type>.msg)")
    return d.text


# ---------------------------------------------------------------------------
# QoS profiles
# ---------------------------------------------------------------------------
def qos_profile(reliability: str = "reliable", durability: str = "volatile", depth: int = 10,
                history: str = "keep_last") -> dict:
    """One offered QoS profile in rosbag2's (metadata version 9) spelling."""
    for key, v, ok in (("reliability", reliability, ("reliable", "best_effort")),
                       ("durability", durability, ("volatile", "transient_local")),
                       ("history", history, ("keep_last", "keep_all"))):
        if v not in ok:
            raise ValueError(f"QoS {key}: expected one of {', '.join(ok)}, got {v!r}")
    return {"history": history, "depth": int(depth), "reliability": reliability,
            "durability": durability, "deadline": dict(DURATION_INFINITE),
            "lifespan": dict(DURATION_INFINITE), "liveliness": "automatic",
            "liveliness_lease_duration": dict(DURATION_INFINITE),
            "avoid_ros_namespace_conventions": False}


def dump_qos_profiles(profiles) -> str:
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False)


# rmw enum values, as rosbag2 before metadata version 9 (Humble, Iron) and rosbags' version 8
# writer spell the policies
_QOS_ENUMS = {"history": {0: "system_default", 1: "keep_last", 2: "keep_all"},
              "reliability": {0: "system_default", 1: "reliable", 2: "best_effort"},
              "durability": {0: "system_default", 1: "transient_local", 2: "volatile"},
              "liveliness": {0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic"}}


def load_qos_profiles(text: str) -> list:
    """The offered QoS profiles of a channel's ``offered_qos_profiles``, in the metadata
    version 9 spelling (``reliability: best_effort``) whichever version wrote them (older
    rosbag2 writes the rmw enum numbers: ``reliability: 2``); [] when absent or unreadable."""
    if not text:
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    if not isinstance(data, list):
        return []
    out = []
    for p in data:
        if not isinstance(p, dict):
            continue
        p = dict(p)
        for key, names in _QOS_ENUMS.items():
            v = p.get(key)
            if isinstance(v, int) and not isinstance(v, bool) and v in names:
                p[key] = names[v]
            elif isinstance(v, str):
                p[key] = v.lower()
        out.append(p)
    return out


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------
@dataclass
class TopicRecord:
    """What the writer knows of one recorded topic."""

    name: str
    type: str
    channel_id: int
    qos_profiles: list = field(default_factory=list)
    type_hash: str = ""
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


def bag_paths(output) -> tuple:
    """``(bag directory, mcap file)`` for an output path: ``run1`` -> ``run1/run1_0.mcap``;
    a path ending in ``.mcap`` is taken as the file, its directory as the bag."""
    p = Path(output)
    if p.suffix == ".mcap":
        return p.parent, p
    return p, p / f"{p.name}_0.mcap"


class _PackedChunkIndexes:
    """Stands in for the mcap writer's list of ``ChunkIndex`` objects, which it keeps until
    ``finish()`` writes them into the summary: here each is kept as its serialized record
    (~200 bytes for the default run's 13 channels instead of ~1.35 kB of Python objects).
    The recorder of a run that lasts completes a chunk every second or so (more at 1 MiB of
    messages): its memory grows by ~1 MB an hour instead of ~5-8 MB (issue 16)."""

    def __init__(self):
        self._data = bytearray()
        self.count = 0

    def append(self, index):
        from mcap.data_stream import RecordBuilder
        b = RecordBuilder()
        index.write(b)
        self._data += b.end()
        self.count += 1

    def __len__(self):
        return self.count

    def __iter__(self):
        if self._data:
            yield self          # one write of every record, in order

    def write(self, builder):
        builder.write(bytes(self._data))


def _pack_chunk_indexes(writer):
    """Swap ``writer``'s chunk-index list for :class:`_PackedChunkIndexes` (mcap 1.x keeps
    it in ``_Writer__chunk_indices``; another layout is left alone)."""
    attr = "_Writer__chunk_indices"
    if isinstance(getattr(writer, attr, None), list) and not getattr(writer, attr):
        setattr(writer, attr, _PackedChunkIndexes())


class BagWriter:
    """Writes one rosbag2-compatible MCAP log (see the module docstring).

    Parameters
    ----------
    output : bag directory (created; must not hold a log already) or ``*.mcap`` path
    compression : ``zstd`` (default), ``lz4`` or ``none``
    chunk_size : bytes of uncompressed messages per chunk
    """

    def __init__(self, output, compression: str = "zstd", chunk_size: int = 4 * 1024 * 1024,
                 overwrite: bool = False):
        from mcap.writer import CompressionType, Writer
        if compression not in COMPRESSIONS:
            raise LogError(f"compression: expected one of {', '.join(COMPRESSIONS)}, got {compression!r}")
        if int(chunk_size) < 1024:
            raise LogError(f"chunk_size: expected at least 1024 bytes, got {chunk_size!r}")
        self.bag_dir, self.path = bag_paths(output)
        self._dir_output = Path(output).suffix != ".mcap"
        if self.path.exists() and not overwrite:
            raise LogError(f"{self.path} exists already; choose another output or remove it")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.compression = compression
        self._file = open(self.path, "wb")
        ctype = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE}[compression]
        self._w = Writer(self._file, chunk_size=int(chunk_size), compression=ctype)
        _pack_chunk_indexes(self._w)
        self._w.start(profile=PROFILE, library=f"maglev recorder (mcap python), rosbag2 v{ROSBAG2_VERSION}")
        self._file.flush()
        self._schemas = {}
        self.topics = {}          # name -> TopicRecord
        self._by_channel = {}
        self.start_wall_ns = time.time_ns()
        self.closed = False

    def add_topic(self, name: str, type_name: str, qos_profiles=(), type_hash: str = "",
                  definition: "str | MessageDefinition | None" = None,
                  definition_encoding: str = SCHEMA_ENCODING) -> TopicRecord:
        """Register a topic (once); returns its record (``channel_id`` for :meth:`write`).

        The schema (one per type) holds ``definition``: by default the type's complete
        definition as rosbag2 records it (:func:`complete_definition`; a type without one is
        recorded as rosbag2 does, schema encoding ``unknown``, no text); a string is taken as
        it is, in ``definition_encoding`` (copying a log).
        """
        if name in self.topics:
            return self.topics[name]
        sid = self._schemas.get(type_name)
        if sid is None:
            if definition is None:
                definition = complete_definition(type_name)
            if isinstance(definition, MessageDefinition):
                enc, text = definition.encoding, definition.text
            else:
                enc, text = definition_encoding, definition
            sid = self._w.register_schema(name=type_name, encoding=enc,
                                          data=text.encode("utf-8", "surrogateescape"))
            self._schemas[type_name] = sid
        meta = {"offered_qos_profiles": dump_qos_profiles(qos_profiles)}
        if type_hash:
            meta["topic_type_hash"] = type_hash
        cid = self._w.register_channel(topic=name, message_encoding=MESSAGE_ENCODING,
                                       schema_id=sid, metadata=meta)
        rec = TopicRecord(name, type_name, cid, list(qos_profiles), type_hash)
        self.topics[name] = rec
        self._by_channel[cid] = rec
        # the channel must reach the disk before its first message (readable after a kill)
        self.flush()
        return rec

    def write(self, rec: TopicRecord, log_time_ns: int, data, publish_time_ns: int | None = None,
              sequence: int = 0):
        """Append one serialized message to ``rec``'s channel."""
        self._w.add_message(rec.channel_id, log_time_ns, data,
                            log_time_ns if publish_time_ns is None else publish_time_ns,
                            sequence & 0xFFFFFFFF)
        rec.count += 1
        if rec.first_ns is None:
            rec.first_ns = log_time_ns
        rec.last_ns = log_time_ns

    def flush(self):
        """Complete the open chunk and hand everything to the OS."""
        self._w.flush()

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def counts(self) -> dict:
        return {t.name: t.count for t in self.topics.values()}

    def metadata(self) -> dict:
        """The rosbag2 bag metadata (``rosbag2_bagfile_information``)."""
        firsts = [t.first_ns for t in self.topics.values() if t.first_ns is not None]
        lasts = [t.last_ns for t in self.topics.values() if t.last_ns is not None]
        start = min(firsts) if firsts else self.start_wall_ns
        duration = (max(lasts) - start) if lasts else 0
        n = self.message_count
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": int(duration)},
            "starting_time": {"nanoseconds_since_epoch": int(start)},
            "message_count": n,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": MESSAGE_ENCODING,
                                    "offered_qos_profiles": t.qos_profiles,
                                    "type_description_hash": t.type_hash},
                 "message_count": t.count}
                for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name, "starting_time": {"nanoseconds_since_epoch": int(start)},
                       "duration": {"nanoseconds": int(duration)}, "message_count": n}],
            "custom_data": {"writer": "maglev recorder", "mcap_compression": self.compression},
            "ros_distro": ROS_DISTRO,
        }

    def abandon(self):
        """Stop writing without finishing the file (it cannot be written on: a full disk): the
        file keeps its completed chunks and reads without its summary, as after a SIGKILL."""
        if self.closed:
            return
        self.closed = True
        try:
            self._file.close()
        except OSError:
            pass

    def close(self):
        """Write the rosbag2 metadata record, the summary and ``metadata.yaml``."""
        if self.closed:
            return
        self.closed = True
        meta = self.metadata()
        self._w.add_metadata(METADATA_NAME, {METADATA_KEY: yaml.safe_dump(meta, sort_keys=False)})
        self._w.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        if self._dir_output:
            (self.bag_dir / "metadata.yaml").write_text(
                yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False))


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------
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


def resolve_log_path(path) -> Path:
    """The MCAP file of ``path`` (a ``.mcap`` file, or a bag directory holding one)."""
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob("*.mcap"))
        if not files:
            raise LogError(f"{p}: bag directory holds no .mcap file")
        if len(files) > 1:
            raise LogError(f"{p}: more than one .mcap file ({', '.join(f.name for f in files)}); "
                           "give the file")
        return files[0]
    if not p.is_file():
        raise LogError(f"{p}: no such log file or bag directory")
    return p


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
        self.path = resolve_log_path(path)
        self.size = self.path.stat().st_size
        self.schemas = {}
        self.channels = {}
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
        import mmap
        with open(self.path, "rb") as f:
            if self.size <= 8:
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
            raise LogError(f"{self.path}: malformed record ({exc})") from None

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
            self.channels[cid] = ChannelInfo(cid, topic, name, enc,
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
        try:
            for op, body in self._records(progress):
                if op == _OP_MESSAGE:
                    if len(body) < _MSG.size:
                        self.bad_records += 1            # a message record too short to be one
                        continue
                    cid, _, log_t, pub_t = unpack(body, 0)
                    per_id[cid] = per_id.get(cid, 0) + 1
                    ch = wanted.get(cid)
                    if ch is None:
                        c = self.channels.get(cid)
                        ch = wanted[cid] = c if c is not None and (pick is None or pick(c)) else False
                    if ch:
                        yield ch, log_t, pub_t, body[22:]
                elif self._note(op, body) and op == _OP_CHANNEL:
                    wanted.pop(struct.unpack_from("<H", body, 0)[0], None)
        finally:
            self.counts = {}
            for cid, n in per_id.items():
                t = self.channels[cid].topic if cid in self.channels else f"<channel {cid}>"
                self.counts[t] = self.counts.get(t, 0) + n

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


def default_output(prefix: str = "maglev") -> str:
    """``maglev_YYYY_MM_DD-HH_MM_SS``, like rosbag2's default bag name."""
    return f"{prefix}_{_dt.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')}"
