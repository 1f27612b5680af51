"""Plain-Python CDR (XCDR1, little endian) parsing for the message types of the
contract, so that logs can be read without a ROS installation.

Only what the system publishes is covered: sensor_msgs/JointState,
rosgraph_msgs/Clock, std_msgs/Float64, std_msgs/String,
std_msgs/Float64MultiArray, geometry_msgs/WrenchStamped, geometry_msgs/TwistStamped and
diagnostic_msgs/DiagnosticArray. Each ``parse_*`` takes the serialized bytes
(with the 4-byte encapsulation header) and raises :class:`CdrError` on a
malformed buffer. The JointState layout walk is shared with the raw codecs
of :mod:`maglev_interfaces.codecs`.
"""
from __future__ import annotations

import struct

import numpy as np

from maglev_core.errors import MaglevError

#: encapsulation header of little-endian plain CDR, as Fast DDS writes it
CDR_LE = b"\x00\x01"
#: alignment is relative to the end of the 4-byte encapsulation header
ORIGIN = 4


class CdrError(MaglevError, ValueError):
    """A serialized message that does not parse as its type."""


def align(offset: int, n: int) -> int:
    return ORIGIN + ((offset - ORIGIN + n - 1) // n) * n


class Cursor:
    """Sequential reader over one CDR buffer."""

    __slots__ = ("b", "o")

    def __init__(self, b):
        if len(b) < 4 or bytes(b[0:2]) != CDR_LE:
            raise CdrError("not little-endian CDR (bad encapsulation header)")
        self.b = b
        self.o = ORIGIN

    def _unpack(self, fmt, size):
        self.o = align(self.o, size)
        try:
            v = struct.unpack_from(fmt, self.b, self.o)
        except struct.error as exc:
            raise CdrError(f"truncated message at byte {self.o}") from exc
        self.o += struct.calcsize(fmt)
        return v

    def u8(self) -> int:
        return self._unpack("<B", 1)[0]

    def u32(self) -> int:
        return self._unpack("<I", 4)[0]

    def i32(self) -> int:
        return self._unpack("<i", 4)[0]

    def f64(self) -> float:
        return self._unpack("<d", 8)[0]

    def f64s(self, n: int) -> tuple:
        return self._unpack(f"<{n}d", 8) if n else ()

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.o + n > len(self.b):
            raise CdrError(f"bad string length {n} at byte {self.o - 4}")
        s = bytes(self.b[self.o:self.o + n - 1]).decode("utf-8", "replace")
        self.o += n
        return s

    def stamp_ns(self) -> int:
        sec, nsec = self._unpack("<iI", 4)
        return sec * 1_000_000_000 + nsec

    def f64_array(self) -> np.ndarray:
        n = self.u32()
        if n == 0:
            return np.zeros(0)
        self.o = align(self.o, 8)
        if self.o + 8 * n > len(self.b):
            raise CdrError(f"truncated float64 sequence of {n} at byte {self.o}")
        v = np.frombuffer(self.b, dtype="<f8", count=n, offset=self.o)
        self.o += 8 * n
        return v


def joint_state_layout(b):
    """Offsets of everything in a serialized JointState, or None if malformed.

    Returns a dict: ``stamp`` (sec, nanosec), ``names`` (bytes, without NUL),
    ``name_spans`` (byte spans of the names sequence length and each name's
    length, characters and NUL, padding excluded), ``names_block`` (those
    spans joined), ``fields`` {position|velocity|effort: (count, offset)},
    ``count_offsets`` {field: offset of its sequence length}.
    """
    try:
        if bytes(b[0:2]) != CDR_LE:
            return None
        o = 4
        sec, nsec = struct.unpack_from("<iI", b, o)
        o += 8
        (L,) = struct.unpack_from("<I", b, o)
        o += 4 + L
        o = align(o, 4)
        names_start = o
        (count,) = struct.unpack_from("<I", b, o)
        o += 4
        names = []
        spans = [(names_start, names_start + 4)]
        for _ in range(count):
            o = align(o, 4)
            (L,) = struct.unpack_from("<I", b, o)
            if L == 0 or o + 4 + L > len(b):
                return None
            spans.append((o, o + 4 + L))
            o += 4
            names.append(bytes(b[o:o + L - 1]))
            o += L
        fields = {}
        counts = {}
        for f in ("position", "velocity", "effort"):
            o = align(o, 4)
            counts[f] = o
            (cnt,) = struct.unpack_from("<I", b, o)
            o += 4
            if cnt:
                o = align(o, 8)
            if o + 8 * cnt > len(b):
                return None
            fields[f] = (cnt, o)
            o += 8 * cnt
        return {"stamp": (sec, nsec), "names": names, "name_spans": spans,
                "names_block": b"".join(bytes(b[i:j]) for i, j in spans), "fields": fields,
                "count_offsets": counts}
    except (struct.error, IndexError):
        return None


def parse_joint_state(b) -> dict:
    """``{"stamp_ns", "frame_id", "name", "position", "velocity", "effort"}``."""
    lay = joint_state_layout(b)
    if lay is None:
        raise CdrError("malformed sensor_msgs/JointState")
    c = Cursor(b)
    c.stamp_ns()
    out = {"stamp_ns": lay["stamp"][0] * 1_000_000_000 + lay["stamp"][1], "frame_id": c.string(),
           "name": [n.decode("utf-8", "replace") for n in lay["names"]]}
    for f, (cnt, off) in lay["fields"].items():
        out[f] = np.frombuffer(b, dtype="<f8", count=cnt, offset=off) if cnt else np.zeros(0)
    return out


def parse_clock(b) -> int:
    """rosgraph_msgs/Clock: the time in ns."""
    return Cursor(b).stamp_ns()


def parse_float64(b) -> float:
    return Cursor(b).f64()


def parse_string(b) -> str:
    return Cursor(b).string()


def parse_header(c: Cursor) -> tuple:
    return c.stamp_ns(), c.string()


def _parse_stamped_pair(b, first, second) -> dict:
    """A Header and two 3-vectors (WrenchStamped, TwistStamped)."""
    c = Cursor(b)
    stamp, frame = parse_header(c)
    v = c.f64s(6)
    return {"stamp_ns": stamp, "frame_id": frame, first: v[:3], second: v[3:]}


def parse_wrench_stamped(b) -> dict:
    """``{"stamp_ns", "frame_id", "force": (x, y, z), "torque": (x, y, z)}``."""
    return _parse_stamped_pair(b, "force", "torque")


def parse_twist_stamped(b) -> dict:
    """``{"stamp_ns", "frame_id", "linear": (x, y, z), "angular": (x, y, z)}``."""
    return _parse_stamped_pair(b, "linear", "angular")


def parse_float64_multiarray(b) -> dict:
    """``{"dim": [(label, size, stride)], "data_offset", "data": array}``."""
    c = Cursor(b)
    dims = [(c.string(), c.u32(), c.u32()) for _ in range(c.u32())]
    off = c.u32()
    return {"dim": dims, "data_offset": off, "data": c.f64_array()}


def parse_diagnostic_array(b) -> dict:
    """``{"stamp_ns", "status": [{"level", "name", "message", "hardware_id", "values": {k: v}}]}``."""
    c = Cursor(b)
    stamp, frame = parse_header(c)
    status = []
    for _ in range(c.u32()):
        level = c.u8()
        name, message, hw = c.string(), c.string(), c.string()
        values = {}
        for _ in range(c.u32()):
            k = c.string()
            values[k] = c.string()
        status.append({"level": level, "name": name, "message": message, "hardware_id": hw,
                       "values": values})
    return {"stamp_ns": stamp, "frame_id": frame, "status": status}


#: parser of each message type the system publishes
PARSERS = {
    "sensor_msgs/msg/JointState": parse_joint_state,
    "rosgraph_msgs/msg/Clock": parse_clock,
    "std_msgs/msg/Float64": parse_float64,
    "std_msgs/msg/String": parse_string,
    "std_msgs/msg/Float64MultiArray": parse_float64_multiarray,
    "geometry_msgs/msg/WrenchStamped": parse_wrench_stamped,
    "geometry_msgs/msg/TwistStamped": parse_twist_stamped,
    "diagnostic_msgs/msg/DiagnosticArray": parse_diagnostic_array,
}


# ---------------------------------------------------------------------------
# encoding (for logs made without ROS: tests, benchmarks). Padding is zeroed (rclpy
# leaves it uninitialised), so the bytes differ from rclpy's where it pads; the
# values read back the same with any CDR reader (a test checks rclpy's and rosbags')
# ---------------------------------------------------------------------------
class Builder:
    """Sequential CDR writer; ``bytes()`` gives the message with its header."""

    def __init__(self):
        self.b = bytearray(CDR_LE + b"\x00\x00")

    def _pad(self, n):
        self.b += bytes(align(len(self.b), n) - len(self.b))

    def u8(self, v):
        self.b += struct.pack("<B", v)

    def u32(self, v):
        self._pad(4)
        self.b += struct.pack("<I", v)

    def f64(self, v):
        self._pad(8)
        self.b += struct.pack("<d", v)

    def stamp(self, ns):
        self._pad(4)
        self.b += struct.pack("<iI", int(ns // 1_000_000_000), int(ns % 1_000_000_000))

    def string(self, s):
        e = s.encode() + b"\x00"
        self.u32(len(e))
        self.b += e

    def f64_array(self, v):
        v = np.asarray(v, dtype="<f8")
        self.u32(len(v))
        if len(v):
            self._pad(8)
            self.b += v.tobytes()

    def __bytes__(self):
        return bytes(self.b)


def encode_joint_state(stamp_ns, names, position=(), velocity=(), effort=(), frame_id="") -> bytes:
    w = Builder()
    w.stamp(stamp_ns)
    w.string(frame_id)
    w.u32(len(names))
    for n in names:
        w.string(n)
    for v in (position, velocity, effort):
        w.f64_array(v)
    return bytes(w)


def _single(field: str, value) -> bytes:
    w = Builder()
    getattr(w, field)(value)
    return bytes(w)


def encode_clock(ns) -> bytes:
    return _single("stamp", ns)


def encode_float64(v) -> bytes:
    return _single("f64", v)


def encode_string(s) -> bytes:
    return _single("string", s)


def _encode_stamped_pair(stamp_ns, first, second, frame_id) -> bytes:
    w = Builder()
    w.stamp(stamp_ns)
    w.string(frame_id)
    for v in (*first, *second):
        w.f64(v)
    return bytes(w)


def encode_wrench_stamped(stamp_ns, force, torque, frame_id="") -> bytes:
    return _encode_stamped_pair(stamp_ns, force, torque, frame_id)


def encode_twist_stamped(stamp_ns, linear, angular=(0.0, 0.0, 0.0), frame_id="") -> bytes:
    return _encode_stamped_pair(stamp_ns, linear, angular, frame_id)


def encode_float64_multiarray(data, dims=(), data_offset=0) -> bytes:
    w = Builder()
    w.u32(len(dims))
    for label, size, stride in dims:
        w.string(label)
        w.u32(size)
        w.u32(stride)
    w.u32(data_offset)
    w.f64_array(data)
    return bytes(w)


def encode_diagnostic_array(stamp_ns, status, frame_id="") -> bytes:
    """``status``: dicts with level, name, message, hardware_id, values {k: v}."""
    w = Builder()
    w.stamp(stamp_ns)
    w.string(frame_id)
    w.u32(len(status))
    for s in status:
        w.u8(int(s.get("level", 0)))
        w.string(s.get("name", ""))
        w.string(s.get("message", ""))
        w.string(s.get("hardware_id", ""))
        vals = s.get("values", {})
        w.u32(len(vals))
        for k, v in vals.items():
            w.string(str(k))
            w.string(str(v))
    return bytes(w)
