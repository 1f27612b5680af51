"""``replay``: republishes a recorded MCAP log with its original timing.

Messages go out as the recorded CDR bytes in log-time order, each at
``t0 + (log_time - first_log_time) / rate`` of wall time, on its recorded topic
with the QoS its publishers offered (from the channel's
``offered_qos_profiles``; TRANSIENT_LOCAL topics such as ``/maglev/aero`` and
the gain declarations stay latched, so a node started during the replay
still gets them). The log's ``/clock`` (the plant's sim time) is replayed
with it, so nodes with ``use_sim_time`` follow the log; a log without
``/clock`` gets one published at ``clock_rate_hz`` from the log time, like
``ros2 bag play --clock``. Run ``monitor`` beside it to judge a log again.

Parameters: input (log file or bag directory; required), rate (1.0; 2.0 =
twice as fast), include / exclude (regular expressions on topic names;
default: everything), start_delay_s (1.0: time for subscribers to match
before the first message; then until the matched subscriptions stop changing),
wait_for_subscribers (topics that must have a subscriber before the replay
starts; up to start_timeout_s, 30), clock_rate_hz (100; 0: never synthesise /clock),
progress_period_s (2.0 wall: a progress line and /diagnostics), diagnostics_prefix ("replayed: ",
put before the name of every recorded /diagnostics status, so that the recorded monitor's status
is never taken for that of a monitor judging the replay live).
"""
from __future__ import annotations

import re
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from maglev_core.errors import MaglevError
from maglev_interfaces import contract
from maglev_interfaces.codecs import ClockCodec, set_stamp
from maglev_interfaces.msg_types import UnknownType, message_class
from maglev_interfaces.qos import profile, qos_for
from maglev_interfaces.ros_node import declare_table, diagnostic_status, run_node
from maglev_log import mcap_log
from maglev_log.nodes.replay_params import REPLAY

STATUS_NAME = "maglev replay"


def _renamed_diagnostics(data, prefix: str) -> bytes:
    """A recorded DiagnosticArray with ``prefix`` before each status name (as recorded when the
    bytes do not parse as one: they go out as they are)."""
    from maglev_interfaces import cdr
    try:
        d = cdr.parse_diagnostic_array(data)
    except cdr.CdrError:
        return bytes(data)
    for st in d["status"]:
        if not st["name"].startswith(prefix):
            st["name"] = prefix + st["name"]
    return cdr.encode_diagnostic_array(d["stamp_ns"], d["status"], d["frame_id"])


class ReplayError(MaglevError, ValueError):
    pass


def _qos_from_profiles(profiles):
    """The offer to make for a recorded topic: its first recorded offer (rosbag2 keeps
    the offer when all publishers agreed), depth at least 100."""
    p = profiles[0] if profiles else {}
    rel = "best_effort" if p.get("reliability") == "best_effort" else "reliable"
    dur = "transient_local" if p.get("durability") == "transient_local" else "volatile"
    return profile(rel, dur, max(int(p.get("depth") or 0), contract.QOS_DEPTH))


class ReplayNode(Node):
    def __init__(self):
        super().__init__("maglev_replay")
        P = declare_table(self, REPLAY)
        path = P["input"]
        if not path:
            raise ReplayError("parameter input: give the log to replay (a .mcap file or bag directory)")
        self.rate = P["rate"]
        self.include = [self._re("include", v) for v in P["include"] if v]
        self.exclude = [self._re("exclude", v) for v in P["exclude"] if v]
        self.start_delay = P["start_delay_s"]
        self.wait_for = [t for t in P["wait_for_subscribers"] if t]
        self.start_timeout = P["start_timeout_s"]
        self.clock_rate = P["clock_rate_hz"]
        self.progress_period = P["progress_period_s"]
        self.diag_prefix = P["diagnostics_prefix"]
        try:
            self.reader = mcap_log.LogReader(path)
        except mcap_log.LogError as exc:
            raise ReplayError(f"parameter input: {exc}") from exc
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos_for(contract.DIAGNOSTICS, "publisher"))
        self.pubs = {}           # channel id -> publisher (None: not replayed)
        self.counts = {}
        self.unknown = {}        # topic -> why its type is not replayed (not an installed ROS message)
        self.skipped = {}        # topic -> messages not replayed for that
        self.sent = 0
        self.clock_pub = None
        self._clock_codec = None
        self.done = False

    @staticmethod
    def _re(key, v):
        try:
            return re.compile(v)
        except re.error as exc:
            raise ReplayError(f"parameter {key}: bad regular expression {v!r}: {exc}") from exc

    def _wanted(self, topic):
        return ((not self.include or any(p.fullmatch(topic) for p in self.include))
                and not any(p.fullmatch(topic) for p in self.exclude))

    def _publisher(self, ch):
        if ch.id in self.pubs:
            return self.pubs[ch.id]
        pub = None
        if self._wanted(ch.topic) and ch.message_encoding == mcap_log.MESSAGE_ENCODING:
            # the type name comes from the file: only a message of an installed ROS interface
            # package is resolved, nothing named in the log is imported otherwise
            try:
                cls = message_class(ch.type)
                pub = self.create_publisher(cls, ch.topic, _qos_from_profiles(ch.qos_profiles))
            except (UnknownType, ValueError) as exc:
                self.unknown[ch.topic] = str(exc)
                self.get_logger().warning(f"cannot replay {ch.topic} ({ch.type!r}): {exc}; its messages "
                                          "are skipped and counted")
        self.pubs[ch.id] = pub
        return pub

    def _prepare(self):
        """Make every publisher before the first message so subscribers can match."""
        summary = self.reader.summary()
        self.span_ns = (summary["end_ns"] or 0) - (summary["start_ns"] or 0)
        for ch in self.reader.channels.values():
            self._publisher(ch)
        self.total = sum(v["count"] for k, v in summary["topics"].items() if self._wanted(k)
                         and k not in self.unknown)
        has_clock = any(ch.topic == contract.CLOCK and self.pubs.get(ch.id) for ch in self.reader.channels.values())
        if not has_clock and self.clock_rate > 0:
            self.clock_pub = self.create_publisher(Clock, contract.CLOCK, qos_for(contract.CLOCK, "lockstep"))
            self._clock_codec = ClockCodec()
        topics = sorted(ch.topic for ch in self.reader.channels.values() if self.pubs.get(ch.id))
        self.get_logger().info(f"replaying {self.total} messages on {len(topics)} topics from "
                               f"{self.reader.path} at rate {self.rate:g}"
                               + (" (log is truncated: up to its last complete chunk)"
                                  if summary["truncated"] else ""))

    def _wait_for_matching(self, settle_s=0.5, max_extra_s=5.0):
        """Sleep ``start_delay_s``, then until the number of matched subscriptions has not
        changed for ``settle_s`` (discovery done), at most ``max_extra_s`` longer."""
        time.sleep(max(0.0, self.start_delay))
        by_topic = {ch.topic: self.pubs.get(ch.id) for ch in self.reader.channels.values()}
        if self.clock_pub is not None:
            by_topic[contract.CLOCK] = self.clock_pub      # the /clock synthesised from log time
        for topic in self.wait_for:
            pub = by_topic.get(topic)
            if pub is None:
                raise ReplayError(f"parameter wait_for_subscribers: {topic} is not replayed "
                                  f"(replayed: {', '.join(sorted(t for t, p in by_topic.items() if p))})")
            t0 = time.monotonic()
            while pub.get_subscription_count() < 1:
                if time.monotonic() - t0 > self.start_timeout:
                    raise ReplayError(f"no subscriber of {topic} within start_timeout_s = "
                                      f"{self.start_timeout:g} s")
                time.sleep(0.05)
        pubs = [p for p in self.pubs.values() if p is not None]
        if self.clock_pub is not None:
            pubs.append(self.clock_pub)

        def matched():
            return sum(p.get_subscription_count() for p in pubs)
        last, since = matched(), time.monotonic()
        deadline = since + max_extra_s
        while time.monotonic() < deadline:
            time.sleep(0.05)
            n = matched()
            if n != last:
                last, since = n, time.monotonic()
            elif time.monotonic() - since >= settle_s:
                break
        self.get_logger().info(f"{last} subscriptions matched; starting")

    def spin(self):
        self._prepare()
        self._wait_for_matching()
        wall0 = log0 = None
        tick_ns = int(1e9 / self.clock_rate) if self.clock_pub is not None else None
        next_clock = None
        next_progress = time.monotonic() + self.progress_period
        for ch, log_t, _, data in self.reader.messages_in_time_order():
            pub = self.pubs.get(ch.id) if ch.id in self.pubs else self._publisher(ch)
            if pub is None:
                if ch.topic in self.unknown:
                    self.skipped[ch.topic] = self.skipped.get(ch.topic, 0) + 1
                continue
            if wall0 is None:
                wall0, log0 = time.monotonic(), log_t
                next_clock = log_t
            target = wall0 + (log_t - log0) * 1e-9 / self.rate
            while True:
                now = time.monotonic()
                if tick_ns is not None:
                    # the synthesised clock: every tick up to the log time reached now
                    reached = log0 + int((now - wall0) * self.rate * 1e9)
                    while next_clock <= min(reached, log_t):
                        self.clock_pub.publish(self._clock_codec.encode(next_clock))
                        next_clock += tick_ns
                if target - now <= 5e-4:
                    break
                wake = target
                if tick_ns is not None:
                    wake = min(wake, wall0 + (next_clock - log0) * 1e-9 / self.rate)
                time.sleep(min(max(wake - now, 1e-4), 0.05))
                if not self.context.ok():
                    raise SystemExit(0)
            if self.diag_prefix and ch.topic == contract.DIAGNOSTICS:
                data = _renamed_diagnostics(data, self.diag_prefix)
            pub.publish(bytes(data))
            self.sent += 1
            self.counts[ch.topic] = self.counts.get(ch.topic, 0) + 1
            if now >= next_progress:
                next_progress = now + self.progress_period
                self._report()
        self.done = True
        self._report()
        if self.reader.damaged:
            self.get_logger().warning(f"part of the log could not be read: {self.reader.damaged}")
        # give reliable subscribers a moment to receive the last messages
        time.sleep(0.5)

    def _report(self):
        frac = self.sent / self.total if self.total else 1.0
        msg = (f"{'finished' if self.done else 'replaying'}: {self.sent} of {self.total} messages "
               f"({100 * frac:.0f} %) from {self.reader.path.name}")
        if self.skipped:
            msg += f"; skipped {sum(self.skipped.values())} messages of unknown types on {', '.join(sorted(self.skipped))}"
        print(f"replay: {msg}", flush=True)
        arr = DiagnosticArray()
        set_stamp(arr.header.stamp, time.time_ns())
        vals = {"input": str(self.reader.path), "sent": self.sent, "total": self.total, "rate": self.rate,
                **{f"count {k}": v for k, v in sorted(self.counts.items())},
                **{f"skipped {k}": v for k, v in sorted(self.skipped.items())},
                **{f"unknown type {k}": v for k, v in sorted(self.unknown.items())}}
        level = DiagnosticStatus.WARN if self.unknown else DiagnosticStatus.OK
        arr.status = [diagnostic_status(STATUS_NAME, "maglev_replay", level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)


def main(args=None):
    return run_node("replay", ReplayNode, ReplayNode.spin, args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
