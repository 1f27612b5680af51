"""The run identity and the stamped inputs (issue 26, cases 1-3): what a consumer keeps of the aero
node's samples when other processes publish on the same topics. No DDS: messages are built here."""
from types import SimpleNamespace as NS

import pytest

from maglev_interfaces import cdr, identity
from maglev_interfaces.inputs import StampedInputs


class _Counts:
    def __init__(self):
        self.rejected, self.ignored = {}, {}

    def reject(self, topic, reason, detail=""):
        self.rejected[(topic, reason)] = self.rejected.get((topic, reason), 0) + 1

    def ignore(self, topic, reason="another run", detail=""):
        self.ignored[(topic, reason)] = self.ignored.get((topic, reason), 0) + 1


def _stamp(ns):
    return NS(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def load(ns, lift, moment=0.0, run="R"):
    return NS(header=NS(stamp=_stamp(ns), frame_id=run), wrench=NS(force=NS(z=lift), torque=NS(y=moment)))


def speed(ns, v, run="R"):
    return NS(header=NS(stamp=_stamp(ns), frame_id=run), twist=NS(linear=NS(x=v)))


MS = 1_000_000


def test_loads_and_speeds_pair_by_stamp_whatever_their_order():
    c = _Counts()
    inp = StampedInputs(c, lambda f: f == "R")
    inp.add_load(load(0, 1.0), 0)
    assert inp.t == []                       # the speed of t = 0 is not there yet
    inp.add_speed(speed(10 * MS, 2.0), 0)    # the next stamp's speed first
    inp.add_speed(speed(0, 1.5), 0)
    inp.add_load(load(10 * MS, 3.0), 0)
    assert inp.t == [0, 10 * MS] and inp.speeds == [1.5, 2.0] and [x.lift for x in inp.loads] == [1.0, 3.0]
    assert inp.at(5 * MS) == 0 and inp.at(10 * MS) == 1 and inp.known(10 * MS) and not inp.known(11 * MS)
    assert not c.rejected and not c.ignored


def test_another_runs_samples_are_ignored_and_counted():
    """Cases 1 and 3 from a neighbour: a NaN load and a finite one at t = 1000 s, another identity."""
    c = _Counts()
    inp = StampedInputs(c, lambda f: f == "R")
    inp.add_load(load(0, float("nan"), run=""), 0)
    inp.add_load(load(1000 * 10**9, 5e4, run="other"), 0)
    inp.add_speed(speed(0, 1e9, run=""), 0)
    assert inp.t == [] and not c.rejected
    assert c.ignored == {("/maglev/aero", "another run"): 2, ("/maglev/speed", "another run"): 1}


def test_bad_samples_of_the_run_are_rejected_and_counted_never_held():
    """The same inputs with the run's identity: rejected by value and stamp, the run's own samples
    still taken (no stall: the next good sample pairs)."""
    c = _Counts()
    inp = StampedInputs(c, lambda f: f == "R")
    inp.add_load(load(0, float("nan")), 0)                 # non-finite
    inp.add_load(load(1000 * 10**9, 5e4), 0)               # beyond the input horizon of step 0
    inp.add_speed(speed(0, -1.0), 0)                       # negative speed
    inp.add_load(load(0, 1.0), 0)
    inp.add_speed(speed(0, 100.0), 0)
    inp.add_load(load(20 * MS, 2.0), 0)
    inp.add_speed(speed(20 * MS, 100.0), 0)
    inp.add_load(load(10 * MS, 9.0), 0)                    # behind the last held: out of order
    assert inp.t == [0, 20 * MS] and [x.lift for x in inp.loads] == [1.0, 2.0]
    assert c.rejected == {("/maglev/aero", "non-finite value"): 1,
                          ("/maglev/aero", "stamp beyond the input horizon"): 1,
                          ("/maglev/speed", "non-finite or negative speed"): 1,
                          ("/maglev/aero", "out-of-order stamp"): 1}
    inp.add_load(load(20 * MS, 2.0), 0)                    # the same sample again (latched replay)
    assert len(inp.t) == 2 and sum(c.rejected.values()) == 4


def test_identity_of_each_contract_type():
    assert identity.identity_of("sensor_msgs/msg/JointState",
                                cdr.encode_joint_state(5, ["f1m1"], [0.01], frame_id="abc")) == "abc"
    assert identity.identity_of("geometry_msgs/msg/TwistStamped",
                                cdr.encode_twist_stamped(5, (1.0, 0, 0), frame_id="r1")) == "r1"
    assert identity.identity_of("diagnostic_msgs/msg/DiagnosticArray",
                                cdr.encode_diagnostic_array(5, [], frame_id="r2")) == "r2"
    assert identity.identity_of("std_msgs/msg/String", cdr.encode_string('{"run": "r3", "kp": 1}')) == "r3"
    assert identity.identity_of("std_msgs/msg/String", cdr.encode_string('{"kp": 1}')) == ""
    assert identity.identity_of("std_msgs/msg/Float64MultiArray", cdr.encode_float64_multiarray(
        [1.0, 2.0], [(identity.eigenvalue_label("r4"), 1, 2)])) == "r4"
    assert identity.identity_of("rosgraph_msgs/msg/Clock", cdr.encode_clock(5)) is None
    assert identity.identity_of("sensor_msgs/msg/JointState", b"\x00\x01\x00\x00\xff") is None  # unreadable
    assert identity.parse_ack_frame(identity.ack_frame("maglev_recorder", "r5")) == ("maglev_recorder", "r5")
    assert identity.parse_ack_frame("maglev_recorder") == ("maglev_recorder", "")


def test_the_run_filter_follows_the_declared_run_unless_fixed():
    """RunFilter (the recorder's and the live view's): everything before a declaration, then only
    the declared run (a framed type by its frame_id bytes, others by their identity); a fixed run
    ignores another run's declaration."""
    js = lambda run: cdr.encode_joint_state(5, ["f1m1"], [0.01], frame_id=run)     # noqa: E731
    loop = lambda run: cdr.encode_string('{"run": "%s"}' % run)                     # noqa: E731
    f = identity.RunFilter()
    assert f.run is None and f.ours("sensor_msgs/msg/JointState", js("a"))
    assert f.ours("std_msgs/msg/String", loop("r1"), is_loop=True) and f.run == "r1"
    assert f.ours("sensor_msgs/msg/JointState", js("r1")) and not f.ours("sensor_msgs/msg/JointState", js("r2"))
    assert not f.ours("sensor_msgs/msg/JointState", js("r11"))          # a longer name is another run
    assert f.ours("rosgraph_msgs/msg/Clock", cdr.encode_clock(5))       # no identity: taken
    assert not f.ours("std_msgs/msg/String", cdr.encode_string('{"run": "r2"}'))
    fixed = identity.RunFilter("r1")
    assert not fixed.ours("std_msgs/msg/String", loop("r2"), is_loop=True) and fixed.run == "r1"
    assert fixed.follow("r1") is False


@pytest.mark.parametrize("bad", ["a b", "x" * 65, "run/1", "ü"])
def test_run_ids_are_checked(bad):
    with pytest.raises(ValueError, match="run identity"):
        identity.check_run_id(bad)
    assert identity.check_run_id("") == "" and identity.RUN_ID_RE.fullmatch(identity.new_run_id())


def test_a_later_stamp_complete_first_waits_for_the_earlier():
    """The speed of t1 arrives after the load and speed of t2 (two topics, delivered apart): t1 is
    not skipped (a run with neighbours departed from a clean one at 0.91 s when it was)."""
    c = _Counts()
    inp = StampedInputs(c, lambda f: f == "R")
    inp.add_load(load(0, 1.0), 0)
    inp.add_speed(speed(0, 1.0), 0)
    inp.add_load(load(10 * MS, 2.0), 0)
    inp.add_load(load(20 * MS, 3.0), 0)
    inp.add_speed(speed(20 * MS, 3.0), 0)
    assert inp.t == [0] and not inp.known(20 * MS)       # 20 ms waits for 10 ms's speed
    inp.add_speed(speed(10 * MS, 2.0), 0)
    assert inp.t == [0, 10 * MS, 20 * MS] and inp.speeds == [1.0, 2.0, 3.0] and not c.rejected


def test_a_sample_whose_pair_never_comes_is_dropped_and_counted():
    c = _Counts()
    inp = StampedInputs(c, lambda f: f == "R")
    inp.add_load(load(0, 1.0), 0)                        # its speed was lost (or rejected)
    for k in range(1, 4):
        inp.add_speed(speed(k * 10 * MS, 1.0), 0)
        inp.add_load(load(k * 10 * MS, 1.0), 0)
    assert inp.t == [10 * MS, 20 * MS, 30 * MS]
    assert c.rejected == {("/maglev/speed", "sample without its pair"): 1}


def _raw_load(ns, lift, moment=0.0, run="R"):
    return cdr.encode_wrench_stamped(ns, (0.0, 0.0, lift), (0.0, moment, 0.0), frame_id=run)


def _raw_speed(ns, v, run="R"):
    return cdr.encode_twist_stamped(ns, (v, 0.0, 0.0), frame_id=run)


def test_the_cdr_bytes_of_a_sample_are_held_as_the_message_is():
    """The hot path takes loads and speeds serialized (no message object): the same sequence as
    bytes and as messages leaves the same samples and the same counts, values bit for bit; bytes
    that are no WrenchStamped / TwistStamped are rejected as malformed and counted, never raised."""
    seq = [("load", 0, 1.25, -0.5, "R"), ("speed", 0, 150.0, 0, "R"), ("load", 10 * MS, 0.1 + 0.2, 3e-17, "R"),
           ("speed", 10 * MS, 149.99999999999997, 0, "R"), ("load", 20 * MS, float("nan"), 0.0, "R"),
           ("load", 20 * MS, 5.0, 0.0, "other"), ("speed", 20 * MS, -1.0, 0, "R"), ("load", 5 * MS, 2.0, 0.0, "R")]
    held = []
    for raw in (False, True):
        c = _Counts()
        inp = StampedInputs(c, lambda f: f == "R")
        for kind, ns, a, b, run in seq:
            if kind == "load":
                inp.add_load(_raw_load(ns, a, b, run) if raw else load(ns, a, b, run), 0)
            else:
                inp.add_speed(_raw_speed(ns, a, run) if raw else speed(ns, a, run), 0)
        held.append((inp.t, [(x.lift, x.moment) for x in inp.loads], inp.speeds, c.rejected, c.ignored))
    assert held[0] == held[1]
    assert held[1][0] == [0, 10 * MS] and held[1][1][1] == (0.1 + 0.2, 3e-17)
    c = _Counts()
    inp = StampedInputs(c, lambda f: f == "R")
    inp.add_load(_raw_load(0, 1.0)[:20], 0)                  # truncated
    inp.add_speed(b"\x01\x00\x00\x00" + bytes(40), 0)         # big-endian encapsulation
    assert inp.t == [] and c.rejected == {("/maglev/aero", "malformed message"): 1,
                                          ("/maglev/speed", "malformed message"): 1}
