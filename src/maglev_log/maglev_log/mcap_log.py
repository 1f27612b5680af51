"""MCAP logs the way rosbag2 (Jazzy, storage plugin ``mcap``) writes them (the fast reader
is :mod:`maglev_log.mcap_reader`; its names are importable from here too). Plain Python: no
rclpy import.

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
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from maglev_core.errors import MaglevError
from maglev_log.mcap_fast import message_appender as _message_appender
from maglev_log.mcap_fast import pack_chunk_indexes as _pack_chunk_indexes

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


class BagWriter:
    """Writes one rosbag2-compatible MCAP log (see the module docstring).

    Parameters
    ----------
    output : bag directory (created; must not hold a log already) or ``*.mcap`` path
    compression : ``zstd`` (default), ``lz4`` or ``none``
    chunk_size : bytes of uncompressed messages per chunk
    max_bag_size : split the bag into a new file once the file holds this many bytes (0: never),
        as ``ros2 bag record --max-bag-size`` does; the file is closed at the first message past
        the size of its completed chunks, so it may exceed it by up to one chunk
    max_bag_duration_s : split once a file's messages span this much log time (0: never), as
        ``--max-bag-duration``

    A split bag is one directory of files ``NAME_0.mcap``, ``NAME_1.mcap``, ... (of an output
    ``x.mcap``: ``x.mcap``, ``x_1.mcap``, ...). Every file is a complete MCAP of its own: its
    schemas and channels (the same ids in every file), its messages, its summary and the rosbag2
    metadata record of the bag so far; ``metadata.yaml`` lists them all (``relative_file_paths``,
    ``files`` with each one's start, duration and message count) and is rewritten at every split,
    so a recorder killed later leaves the completed files listed.
    """

    def __init__(self, output, compression: str = "zstd", chunk_size: int = 4 * 1024 * 1024,
                 overwrite: bool = False, max_bag_size: int = 0, max_bag_duration_s: float = 0.0):
        if compression not in COMPRESSIONS:
            raise LogError(f"compression: expected one of {', '.join(COMPRESSIONS)}, got {compression!r}")
        if int(chunk_size) < 1024:
            raise LogError(f"chunk_size: expected at least 1024 bytes, got {chunk_size!r}")
        if int(max_bag_size) < 0 or not (max_bag_duration_s >= 0):
            raise LogError(f"max_bag_size / max_bag_duration_s: expected >= 0 (0: no split), got "
                           f"{max_bag_size!r} / {max_bag_duration_s!r}")
        self.bag_dir, self.path = bag_paths(output)
        self._dir_output = Path(output).suffix != ".mcap"
        if self.path.exists() and not overwrite:
            raise LogError(f"{self.path} exists already; choose another output or remove it")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.compression = compression
        self._chunk_size = int(chunk_size)
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(round(float(max_bag_duration_s) * 1e9))
        self._overwrite = overwrite
        self._first_path = self.path
        self._registered = []     # (type_name, encoding, text) then ("channel", name, ...) in order
        self._schemas = {}
        self.topics = {}          # name -> TopicRecord
        self._by_channel = {}
        self.files = []           # the files closed so far: {path, start, duration, count}
        self.start_wall_ns = time.time_ns()
        self.closed = False
        self._open(self.path)

    def _open(self, path):
        from mcap.writer import CompressionType, Writer
        if path.exists() and not self._overwrite and path != self._first_path:
            raise LogError(f"{path} exists already; choose another output or remove it")
        self.path = path
        self._file = open(path, "wb")
        ctype = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE}[self.compression]
        self._w = Writer(self._file, chunk_size=self._chunk_size, compression=ctype)
        _pack_chunk_indexes(self._w)
        self._append = _message_appender(self._w)
        self._w.start(profile=PROFILE, library=f"maglev recorder (mcap python), rosbag2 v{ROSBAG2_VERSION}")
        self._file.flush()
        self._cur = {"path": path.name, "first": None, "last": None, "count": 0}
        # a new file of a split bag: every schema and channel again, in order (the same ids)
        for kind, *args in self._registered:
            if kind == "schema":
                self._w.register_schema(*args)
            else:
                self._w.register_channel(*args)
        if self._registered:
            self._file.flush()

    def _split_path(self, n: int) -> Path:
        if self._dir_output:
            return self.bag_dir / f"{self.bag_dir.name}_{n}.mcap"
        p = self._first_path
        return p.with_name(f"{p.stem}_{n}{p.suffix}")

    def _finish_file(self):
        meta = self.metadata()
        self._w.add_metadata(METADATA_NAME, {METADATA_KEY: yaml.safe_dump(meta, sort_keys=False)})
        self._w.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self.files.append(self._file_entry(self._cur))

    @staticmethod
    def _file_entry(cur) -> dict:
        first = cur["first"] or 0
        return {"path": cur["path"], "starting_time": {"nanoseconds_since_epoch": int(first)},
                "duration": {"nanoseconds": int((cur["last"] or first) - first)},
                "message_count": int(cur["count"])}

    def _write_metadata_yaml(self, meta):
        if self._dir_output:
            tmp = self.bag_dir / "metadata.yaml.tmp"
            tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False))
            os.replace(tmp, self.bag_dir / "metadata.yaml")

    def _split(self):
        """Close the file and go on in the next one (``max_bag_size`` / ``max_bag_duration_s``)."""
        self._finish_file()
        self._write_metadata_yaml(self.metadata(current=False))
        self._open(self._split_path(len(self.files)))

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
            args = (type_name, enc, text.encode("utf-8", "surrogateescape"))
            sid = self._w.register_schema(*args)
            self._registered.append(("schema", *args))
            self._schemas[type_name] = sid
        meta = {"offered_qos_profiles": dump_qos_profiles(qos_profiles)}
        if type_hash:
            meta["topic_type_hash"] = type_hash
        args = (name, MESSAGE_ENCODING, sid, meta)
        cid = self._w.register_channel(*args)
        self._registered.append(("channel", *args))
        rec = TopicRecord(name, type_name, cid, list(qos_profiles), type_hash)
        self.topics[name] = rec
        self._by_channel[cid] = rec
        # the channel must reach the disk before its first message (readable after a kill)
        self.flush()
        return rec

    def write(self, rec: TopicRecord, log_time_ns: int, data, publish_time_ns: int | None = None,
              sequence: int = 0):
        """Append one serialized message to ``rec``'s channel (in a new file of the bag first when
        the current one reached ``max_bag_size`` or ``max_bag_duration_s``)."""
        cur = self._cur
        if cur["count"] and ((self.max_bag_size and self._file.tell() >= self.max_bag_size) or
                             (self.max_bag_duration_ns and log_time_ns - cur["first"] >= self.max_bag_duration_ns)):
            self._split()
            cur = self._cur
        add = self._w.add_message if self._append is None else self._append.add
        add(rec.channel_id, log_time_ns, data, log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence & 0xFFFFFFFF)
        rec.count += 1
        if rec.first_ns is None:
            rec.first_ns = log_time_ns
        rec.last_ns = log_time_ns
        cur["count"] += 1
        if cur["first"] is None or log_time_ns < cur["first"]:
            cur["first"] = log_time_ns
        if cur["last"] is None or log_time_ns > cur["last"]:
            cur["last"] = log_time_ns

    def flush(self):
        """Complete the open chunk and hand everything to the OS."""
        self._w.flush()

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def counts(self) -> dict:
        return {t.name: t.count for t in self.topics.values()}

    @property
    def file_paths(self) -> list:
        """Every file of the bag so far (the one being written last)."""
        return [self.bag_dir / f["path"] for f in self.files] + ([] if self.closed else [self.path])

    def metadata(self, current: bool = True) -> dict:
        """The rosbag2 bag metadata (``rosbag2_bagfile_information``) of every file so far (with
        ``current`` the one being written too)."""
        firsts = [t.first_ns for t in self.topics.values() if t.first_ns is not None]
        lasts = [t.last_ns for t in self.topics.values() if t.last_ns is not None]
        start = min(firsts) if firsts else self.start_wall_ns
        duration = (max(lasts) - start) if lasts else 0
        n = self.message_count
        files = list(self.files)
        if current and not (self.files and self.files[-1]["path"] == self._cur["path"]):
            entry = self._file_entry(self._cur)
            if self._cur["first"] is None:
                entry["starting_time"]["nanoseconds_since_epoch"] = int(start if not self.files else
                                                                        self.files[-1]["starting_time"]
                                                                        ["nanoseconds_since_epoch"])
            files.append(entry)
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
            "relative_file_paths": [f["path"] for f in files],
            "files": files,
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
        self._finish_file()
        self.closed = True
        self._write_metadata_yaml(self.metadata(current=False))


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------


def default_output(prefix: str = "maglev") -> str:
    """``maglev_YYYY_MM_DD-HH_MM_SS``, like rosbag2's default bag name."""
    return f"{prefix}_{_dt.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')}"


#: the reader's names, importable from here as before (maglev_log.mcap_reader holds them)
_READER_NAMES = ("ChannelInfo", "LogReader", "resolve_log_path", "MAX_CHUNK_BYTES")


def __getattr__(name):
    if name in _READER_NAMES:
        from maglev_log import mcap_reader
        return getattr(mcap_reader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
