"""Message (de)serialisation on the hot path: stamps, JointState validation, and raw CDR
codecs for sensor_msgs/JointState and rosgraph_msgs/Clock that patch a template (the same
bytes as rclpy's ``publish(msg)``)."""
from __future__ import annotations

import struct as _struct

import numpy as np

from maglev_interfaces import cdr as _cdr

#: a Header stamp (sec, nanosec) as CDR writes it
_STAMP = _struct.Struct("<iI")

def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp, ns: int):
    stamp.sec = int(ns // 1_000_000_000)
    stamp.nanosec = int(ns % 1_000_000_000)


def check_joint_state(msg, expected_names, field: str, index=None):
    """Validate a JointState against the contract; return (values, reason).

    ``values`` is a float array ordered like ``expected_names`` (None on
    failure) and ``reason`` a short text for the reject counter.
    ``index`` may map name -> position to accept any order.
    """
    names = list(msg.name)
    n = len(expected_names)
    data = getattr(msg, field)
    if len(data) != n:
        return None, f"wrong length: {field} has {len(data)} entries, expected {n}"
    if len(names) != n:
        return None, f"wrong length: name has {len(names)} entries, expected {n}"
    vals = np.asarray(data, dtype=float)
    if names != list(expected_names):
        idx = index or {nm: i for i, nm in enumerate(expected_names)}
        try:
            order = [idx[nm] for nm in names]
        except KeyError as exc:
            return None, f"unknown name {exc.args[0]!r}"
        if len(set(order)) != n:
            return None, "duplicate names"
        out = np.empty(n)
        out[order] = vals
        vals = out
    if not np.all(np.isfinite(vals)):
        return None, f"non-finite value in {field}"
    return vals, None


class JointStateCodec:
    """Fast (de)serialisation of sensor_msgs/JointState with fixed names.

    Encoding patches a serialised template (built once with rclpy's own
    serializer) with the stamp and values, so the bytes are exactly what
    ``publish(msg)`` would send. Decoding walks the CDR buffer (little-endian
    XCDR1, as Fast DDS writes it); names are compared as a byte block against
    the expected ones and only parsed when they differ.
    """

    FIELDS = ("position", "velocity", "effort")

    def __init__(self, names, fields=("position", "velocity"), frame_id=""):
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        self.names = list(names)
        self.n = len(self.names)
        self.fields = tuple(fields)
        self.frame_id = frame_id
        msg = JointState(name=self.names)
        msg.header.frame_id = frame_id
        for f in self.fields:
            setattr(msg, f, [0.0] * self.n)
        self.template = bytearray(serialize_message(msg))
        layout = self._walk(bytes(self.template))
        if layout is None:
            raise RuntimeError("unexpected CDR layout for sensor_msgs/JointState")
        # serialize_message() returns a few bytes past the message; publish(msg) sends the exact
        # length, and strict readers (rosbags) refuse more than 3 bytes of trailing padding
        cnt, off = layout["fields"]["effort"]
        del self.template[off + 8 * cnt:]
        # CDR padding between strings is not initialised by every serializer: compare
        # only the spans that carry the names (length, characters, NUL)
        self._names_block = layout["names_block"]
        self._name_spans = layout["name_spans"]
        for (i, j), (k, _) in zip(self._name_spans, self._name_spans[1:] + [(None, None)]):
            if k is not None:
                self.template[j:k] = bytes(k - j)   # deterministic zero padding in what we send
        self._offsets = {f: layout["fields"][f][1] for f in self.fields}
        # fast path: where the names block and every field sit in a message like the template
        self._frame_len = bytes(self.template[12:16])
        # the frame_id as it is serialised (length, characters, NUL): the run identity
        self._frame_block = bytes(self.template[12:16 + 1 + len(frame_id.encode())])
        self._fast = {f: (layout["count_offsets"][f], layout["fields"][f][0], layout["fields"][f][1])
                      for f in self.FIELDS}
        self._count_n = _struct.pack("<I", self.n)
        self._count_0 = _struct.pack("<I", 0)
        self._views = {f: np.frombuffer(self.template, dtype="<f8", count=self.n, offset=o)
                       for f, o in self._offsets.items()}
        self._view_one = self._views[self.fields[0]] if len(self.fields) == 1 else None

    _walk = staticmethod(_cdr.joint_state_layout)

    def encode(self, stamp_ns: int, **values) -> bytes:
        t = self.template
        _STAMP.pack_into(t, 4, *divmod(int(stamp_ns), 1_000_000_000))
        views = self._views
        for f, v in values.items():
            views[f][:] = v
        return bytes(t)

    def encode_one(self, stamp_ns: int, values) -> bytes:
        """:meth:`encode` of a codec of one field (a frame's voltages: ``effort``), without the
        keywords (12 answers a step of a three-car train)."""
        t = self.template
        _STAMP.pack_into(t, 4, *divmod(int(stamp_ns), 1_000_000_000))
        self._view_one[:] = values
        return bytes(t)

    def frame_ok(self, b) -> bool:
        """Whether a serialised JointState carries this codec's frame_id (the run identity,
        :mod:`maglev_interfaces.identity`)."""
        return b[12:12 + len(self._frame_block)] == self._frame_block

    def _decode_fast(self, b, fields):
        """Values when the message has the template's layout, else None."""
        if len(b) != len(self.template) or b[12:16] != self._frame_len:
            return None
        if b"".join([b[i:j] for i, j in self._name_spans]) != self._names_block:
            return None
        out = {}
        for f in self.FIELDS:
            co, cnt, off = self._fast[f]
            if b[co:co + 4] != (self._count_n if cnt else self._count_0):
                return None
        for f in fields:
            out[f] = np.frombuffer(b, dtype="<f8", count=self.n, offset=self._fast[f][2])
        return out

    def decode(self, b, fields=None, index=None, missing_ok=False):
        """``(stamp_ns, {field: array}, None)`` or ``(stamp_ns|None, None, reason)``.

        Validates like :func:`check_joint_state` (lengths, names, finiteness);
        names may come in any order when ``index`` maps name -> position. With ``missing_ok`` a
        NaN is a missing reading (a gaps message's dropped sensor, docs/interfaces.md) and only
        an infinite value is refused.
        """
        fields = fields or self.fields
        bad = np.isinf if missing_ok else (lambda v: ~np.isfinite(v))
        fast = self._decode_fast(b, fields) if all(self._fast[f][1] for f in fields) else None
        if fast is not None:
            sec, nsec = _struct.unpack_from("<iI", b, 4)
            for f, v in fast.items():
                if bad(v).any():
                    return sec * 1_000_000_000 + nsec, None, f"non-finite value in {f}"
            return sec * 1_000_000_000 + nsec, fast, None
        lay = self._walk(b)
        if lay is None:
            return None, None, "malformed message"
        sec, nsec = lay["stamp"]
        stamp = sec * 1_000_000_000 + nsec
        order = None
        if lay["names_block"] != self._names_block:
            names = [n.decode("utf-8", "replace") for n in lay["names"]]
            if len(names) != self.n:
                return stamp, None, f"wrong length: name has {len(names)} entries, expected {self.n}"
            idx = index or {nm: i for i, nm in enumerate(self.names)}
            try:
                order = [idx[nm] for nm in names]
            except KeyError as exc:
                return stamp, None, f"unknown name {exc.args[0]!r}"
            if len(set(order)) != self.n:
                return stamp, None, "duplicate names"
        out = {}
        for f in fields:
            cnt, off = lay["fields"][f]
            if cnt != self.n:
                return stamp, None, f"wrong length: {f} has {cnt} entries, expected {self.n}"
            v = np.frombuffer(b, dtype="<f8", count=cnt, offset=off)
            if order is not None:
                w = np.empty(self.n)
                w[order] = v
                v = w
            if bad(v).any():
                return stamp, None, f"non-finite value in {f}"
            out[f] = v
        return stamp, out, None


class ClockCodec:
    """rosgraph_msgs/Clock as 12 raw bytes."""

    def __init__(self):
        from rclpy.serialization import serialize_message
        from rosgraph_msgs.msg import Clock
        self.template = bytearray(serialize_message(Clock()))[:12]   # header + sec + nanosec

    def encode(self, stamp_ns: int) -> bytes:
        _struct.pack_into("<iI", self.template, 4, int(stamp_ns // 1_000_000_000),
                          int(stamp_ns % 1_000_000_000))
        return bytes(self.template)

    @staticmethod
    def decode(b):
        """The stamp (ns) of a serialized Clock; :class:`maglev_interfaces.cdr.CdrError` when the
        bytes are no little-endian CDR Clock."""
        from maglev_interfaces.cdr import CDR_LE, CdrError
        if len(b) < 12 or bytes(b[0:2]) != CDR_LE:
            raise CdrError(f"not a serialized Clock ({len(b)} bytes)")
        sec, nsec = _struct.unpack_from("<iI", b, 4)
        return sec * 1_000_000_000 + nsec
