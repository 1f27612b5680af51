"""The 1 kHz path's shortcuts give what the general path gives: a frame's voltages encoded
without keywords (JointStateCodec.encode_one) are the bytes of encode(effort=...), which rclpy
reads back as the message; an acknowledgement read from its CDR bytes (cdr.parse_header, as the plant
takes /maglev/progress) is what rclpy deserializes; a handed answer's finiteness check
(lockstep._all_finite) agrees with looking at each value, overflow of v . v included."""
import math

import numpy as np
import pytest

from maglev_interfaces import cdr, contract
from maglev_interfaces.codecs import JointStateCodec
from maglev_interfaces.lockstep import _all_finite


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234, np.int64(7_000_000_003)])
def test_encode_one_is_encode_and_rclpys_bytes(ns):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    names = contract.frame_magnet_names(3)
    c = JointStateCodec(names, fields=("effort",), frame_id="run@abc")
    v = np.array([1.5, -2.25, 1e-300, 3.0e5])
    one = c.encode_one(ns, v)
    assert one == c.encode(ns, effort=v)
    m = deserialize_message(one, JointState)          # (its padding is zeroed; rclpy's is not)
    assert list(m.name) == names and list(m.effort) == list(v) and m.header.frame_id == "run@abc"
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == divmod(int(ns), 1_000_000_000)
    assert not len(m.position) and not len(m.velocity)


def test_an_acknowledgement_read_from_its_bytes_is_rclpys():
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header
    for frame, sec, nsec in (("maglev_recorder@run1", 3, 5), ("", 0, 0), ("é@x", 2**31 - 1, 999_999_999)):
        h = Header(frame_id=frame)
        h.stamp.sec, h.stamp.nanosec = sec, nsec
        assert cdr.parse_header(cdr.Cursor(serialize_message(h))) == (sec * 1_000_000_000 + nsec, frame)
    with pytest.raises(cdr.CdrError):
        cdr.parse_header(cdr.Cursor(serialize_message(Header(frame_id="abc"))[:14]))


@pytest.mark.parametrize("v", [
    np.zeros(4), np.array([1.0, -2.0, 3.0, 4.0]), np.array([1e200, 1.0, 0.0, -1e200]),   # v . v overflows
    np.array([np.nan, 0.0, 0.0, 0.0]), np.array([0.0, np.inf, 0.0, 0.0]), np.array([-np.inf, np.inf, 1.0, 1.0]),
    np.array([1e308, 1e308, 1e308, np.nan]), [1.0, 2.0, float("nan")], (0.5, 0.25)])
def test_all_finite_is_every_value_finite(v):
    assert _all_finite(v) == all(math.isfinite(x) for x in v)
