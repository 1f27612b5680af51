"""``recorder``: records the system's topics into one rosbag2-compatible MCAP log.

What is recorded: every topic whose fully qualified name matches one of the
``include`` regular expressions and none of ``exclude`` (default: every
``/maglev/...`` topic under any namespace, ``/diagnostics`` and ``/clock``).
The topics of the contract are subscribed at start-up with their contract QoS
(so nothing published after the recorder is up is missed); any other
matching topic is found by graph discovery every ``discovery_period_s`` and
subscribed with QoS adapted to its publishers, as rosbag2 does (RELIABLE only
if every publisher offers it, TRANSIENT_LOCAL likewise).

Messages are taken as the raw CDR bytes of the subscription and written with
their receive time as log time and the publisher's source time as publish
time (see :mod:`maglev_log.mcap_log` for the file layout). BEST_EFFORT topics
are read RELIABLE with a deep queue (``sensor_depth``, default 10000 = 10 s at 1 kHz;
REP 2003: the plant publishes them reliable).

Only this run's messages (maglev_interfaces.identity): a message of a contract topic that
carries another run's identity is not recorded, and counted (``ignored``). The run is
``run_id`` (``maglev run`` gives it), or else the one of the latest ``/maglev/loop``
declaration (everything before the first). ``/clock`` is not subscribed: the log's ``/clock``
is the run's, written from the stamp of every gaps message recorded (the plant publishes
``/clock`` with that time each step), so another clock on the domain never enters the log.

Lossless by design: the recorder acknowledges on ``/maglev/progress`` (std_msgs/Header,
frame_id = its node name, stamp = the oldest of the latest stamps it has taken on /clock,
the gaps, the currents and each frame's voltages) after every batch, and a plant started
with ``ack_from: [maglev_recorder]`` never runs more than ``ack_window_steps`` ahead of
it: a recorder that is paused (SIGSTOP, a slow disk) pauses the loop and loses nothing.
Loss that still happens (a publisher's sequence numbers jump on a topic with one
publisher, or its first sample taken is numbered above 1: what it published before this reader
had matched it) is counted per topic (``lost``) in ``/diagnostics`` and the stats file.

The open chunk is completed and handed to the OS every ``flush_period_s``
(1 s) of wall time, or sooner when it holds ``chunk_size_bytes``: after a
SIGKILL the file reads (without its summary) up to the last completed chunk,
so at most the last ``flush_period_s`` of messages is lost. SIGINT and
SIGTERM finalise the file: it keeps taking until nothing has arrived for
0.3 s (at most 3 s), then writes the summary, statistics, rosbag2 metadata
record and ``metadata.yaml``.

Parameters: output (bag directory, or a ``*.mcap`` path; "" or a path ending
in ``/``: a new bag ``maglev_<date-time>`` there), include, exclude, compression (zstd|lz4|none),
chunk_size_bytes, flush_period_s, discovery_period_s, sensor_depth,
batch_period_s (0.01: messages are taken in batches, one wake-up per period),
stats_file (JSON with the per-topic counts and matched publishers, written
every discovery period and at exit), diagnostics_period_s.
"""
from __future__ import annotations

import sys
import math
import re
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

import struct as _struct


from maglev_core import jsonio
from maglev_interfaces import contract, identity
from maglev_log import mcap_log
from maglev_interfaces import lockstep
from maglev_interfaces.codecs import set_stamp
from maglev_interfaces.msg_types import UnknownType, message_class
from maglev_interfaces.qos import is_keep_all, policy_names, profile, qos_for
from maglev_interfaces.ros_node import (Rejects, SimClock, declare_table, diagnostic_status, io_node,
                                        run_node, stop_requested)
from maglev_interfaces.wait import Batcher, WaitLoop
from maglev_log.nodes.recorder_params import RECORDER
from maglev_core.errors import MaglevError

STATUS_NAME = "maglev recorder"
#: the reader depth per contract class (the recorder's lag allowance; None: sensor_depth). It
#: records RELIABLE with the durability its publishers offer (contract.OFFERED_QOS).
_RECORD_DEPTH = {"sensor": None, "state": 1000, "latched": 10, "reliable": 1000}


class RecorderError(MaglevError, ValueError):
    pass




def _offered_profile(qos) -> dict:
    """An rclpy QoSProfile (as offered by a publisher) in rosbag2's YAML spelling."""
    rel, dur = policy_names(qos)
    hist = "keep_all" if is_keep_all(qos) else "keep_last"
    p = mcap_log.qos_profile(rel, dur, int(qos.depth or 0), hist)
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        d = getattr(qos, key, None)
        ns = getattr(d, "nanoseconds", None)
        if ns is not None and 0 < ns < 9223372036854775807:
            p[key] = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
    return p


class _Topic:
    __slots__ = ("name", "type", "msg_class", "sub", "qos_class", "request", "rec", "count",
                 "last_seq", "lost", "last_stamp", "stamped", "contract", "framed")

    def __init__(self, name, type_name, msg_class, qos_class, request):
        self.name, self.type, self.msg_class = name, type_name, msg_class
        self.qos_class, self.request = qos_class, request
        self.sub = None
        self.rec = None
        self.count = 0
        self.last_seq = 0
        self.lost = 0
        self.last_stamp = -1
        # the lock-step streams carry the sim time in bytes 4..12 of their CDR (Clock, Header)
        self.stamped = qos_class == "sensor"
        self.contract = False     # a contract topic: only this run's messages are recorded
        # its run identity is the header's frame_id (a fast byte comparison)
        self.framed = type_name in identity.FRAMED_TYPES


class RecorderNode(Node):
    def __init__(self):
        super().__init__("maglev_recorder")
        self.sim_clock = SimClock(self)     # use_sim_time: the ROS clock follows the gaps stamps
        P = declare_table(self, RECORDER)
        out = P["output"]
        if not out or out.endswith("/"):      # "" or "DIR/": a new bag named by the date-time
            out = str(Path(out or ".") / mcap_log.default_output())
        self.include = self._patterns("include", P["include"])
        self.exclude = self._patterns("exclude", P["exclude"])
        compression, chunk = P["compression"], P["chunk_size_bytes"]
        self.flush_period, self.discovery_period = P["flush_period_s"], P["discovery_period_s"]
        # take in batches: one wake-up per batch_period_s instead of one per message burst
        # (the wait set costs more than the takes at 1 kHz); the queues hold 10 s; never more
        # than a quarter of the plant's acknowledgement window at the measured rate
        self.batch_period = P["batch_period_s"]
        self.batch = Batcher(self.batch_period, contract.ACK_WINDOW_STEPS)
        self.sensor_depth = P["sensor_depth"]
        self.stats_file = P["stats_file"]
        self.diag_period = P["diagnostics_period_s"]
        try:
            self.writer = mcap_log.BagWriter(out, compression=compression, chunk_size=chunk,
                                             max_bag_size=P["max_bag_size_bytes"],
                                             max_bag_duration_s=P["max_bag_duration_s"])
        except (mcap_log.LogError, OSError) as exc:
            raise RecorderError(f"parameter output/compression/chunk_size_bytes: {exc}") from exc
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos_for(contract.DIAGNOSTICS, "publisher"))
        try:
            self.fixed_run = identity.check_run_id(P["run_id"])
        except ValueError as exc:
            raise RecorderError(str(exc)) from None
        # the run recorded: the fixed one, else the declared one (everything, until declared)
        self.runs = identity.RunFilter(self.fixed_run)
        self.ack = None           # created after the contract's subscriptions (below)
        self.io = io_node(self)
        self.rejects = Rejects(self.get_logger())
        self.topics = {}          # fully qualified name -> _Topic
        self._by_ptr = {}
        self._loop = None
        self._skipped = {}        # topics seen but not recordable: name -> reason
        self.drain_error = None   # why taking the last messages at close failed, if it did
        self.write_error = None   # why the log could not be written on (a full disk), if so
        self.not_written = 0      # messages taken after that (counted, acknowledged, not written)
        self.clock = None         # the run's /clock, written from the gaps recorded
        n_cars = P["n_cars"]
        # the run's /clock comes from the gaps of its (first) car
        first_car = contract.cars_of(n_cars)[0]
        self._gaps_name = self.resolve_topic_name(contract.local(contract.car_topic(contract.GAPS, first_car)))
        self._loop_name = self.resolve_topic_name(contract.local(contract.LOOP))
        for topic, type_name in contract.all_topics(n_cars).items():
            name = self.resolve_topic_name(contract.local(topic))
            if not self._wanted(name):
                continue
            cls = contract.qos_class(topic) or "reliable"
            if topic == contract.CLOCK:
                self.clock = _Topic(name, type_name, None, cls, self._contract_request(cls, name))
                self.clock.contract = True
                self.topics[name] = self.clock
                from maglev_interfaces.codecs import ClockCodec
                self._clock_codec = ClockCodec()
                continue
            self._subscribe(name, type_name, self._contract_request(cls, name), cls)
            if name in self.topics:
                self.topics[name].contract = True
        # the acknowledgement publisher last: a plant that sees it on the graph has been told of
        # every subscription made before it (one participant's entities come in one message)
        self.ack = lockstep.Acknowledger(self, period_s=P["ack_period_s"], run=self.fixed_run)
        if self.run is not None:
            self.ack.set_run(self.run)
        self._rebuild_loop()
        self._lower_main_thread()
        self.get_logger().info(f"recording to {self.writer.path} ({len(self.topics)} topics so far)")
        self._next_flush = time.monotonic() + self.flush_period
        self._next_discovery = time.monotonic()
        self._last_diag = -math.inf
        self.t_start = time.monotonic()

    @staticmethod
    def _lower_main_thread():
        """Under SCHED_FIFO (``maglev run``) put this thread one priority below the DDS
        receive threads, which were started at the process's priority: a chunk being
        compressed here must not keep them from draining the transport (threads of equal
        FIFO priority do not preempt each other; starved for ~50 ms they lose samples)."""
        import os
        try:
            if os.sched_getscheduler(0) == os.SCHED_FIFO:
                prio = os.sched_getparam(0).sched_priority
                if prio > 1:
                    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio - 1))
        except (AttributeError, OSError):
            pass

    # ---- configuration ------------------------------------------------------
    @staticmethod
    def _patterns(key, values):
        out = []
        for v in values or []:
            if not v:
                continue
            try:
                out.append(re.compile(v))
            except re.error as exc:
                raise RecorderError(f"parameter {key}: bad regular expression {v!r}: {exc}") from exc
        return out

    def _wanted(self, name: str) -> bool:
        return (any(p.fullmatch(name) for p in self.include)
                and not any(p.fullmatch(name) for p in self.exclude))

    def _contract_request(self, cls: str, topic: str = "") -> dict:
        _, dur, _ = contract.OFFERED_QOS[cls]
        rel, depth = "reliable", _RECORD_DEPTH[cls]

        return {"reliability": rel, "durability": dur, "depth": depth or self.sensor_depth}

    # ---- subscriptions ------------------------------------------------------
    def _subscribe(self, name, type_name, request, qos_class=None):
        try:
            # a type name another process put on the graph: only an installed ROS message
            msg_class = message_class(type_name)
        except (UnknownType, ValueError) as exc:
            if name not in self._skipped:
                self._skipped[name] = f"not recordable ({exc})"
                self.get_logger().warning(f"cannot record {name}: {self._skipped[name]}")
            return
        qos = profile(request["reliability"], request["durability"], request["depth"])
        t = _Topic(name, type_name, msg_class, qos_class, request)
        t.sub = self.io.create_subscription(msg_class, name, lambda m: None, qos, raw=True)
        self.topics[name] = t
        self._by_ptr[t.sub.handle.pointer] = t

    def _rebuild_loop(self):
        if self._loop is not None:
            self._loop.destroy()
        self._loop = WaitLoop(self.io, [t.sub for t in self.topics.values() if t.sub is not None])

    # ---- the run recorded ---------------------------------------------------
    @property
    def run(self):
        """The run recorded (None: everything, until a declaration names one)."""
        return self.runs.run

    def _ours(self, t: _Topic, data) -> bool:
        """Whether a contract topic's message is this run's (and follow a new declared run)."""
        before = self.runs.run
        ok = self.runs.ours(t.type, data, is_loop=t.name == self._loop_name, framed=t.framed)
        if self.runs.run != before and self.ack is not None:
            self.ack.set_run(self.runs.run)
        return ok

    def _adapt(self):
        """A contract stream read RELIABLE whose publisher offers BEST_EFFORT (a controller may
        publish its voltages so) would not match: read it best effort from then on."""
        changed = False
        for t in list(self.topics.values()):
            if t.request["reliability"] != "reliable" or t.qos_class != "sensor" or t.sub is None:
                continue
            try:
                infos = self.io.get_publishers_info_by_topic(t.name)
            except Exception:  # noqa: BLE001
                continue
            if any(policy_names(i.qos_profile)[0] == "best_effort" for i in infos):
                batch = []
                self._take(t, batch)
                self._write(batch)
                self._by_ptr.pop(t.sub.handle.pointer, None)
                self.io.destroy_subscription(t.sub)
                t.request = dict(t.request, reliability="best_effort")
                qos = profile("best_effort", t.request["durability"], t.request["depth"])
                t.sub = self.io.create_subscription(t.msg_class, t.name, lambda m: None, qos, raw=True)
                self._by_ptr[t.sub.handle.pointer] = t
                self.get_logger().info(f"{t.name}: a publisher offers BEST_EFFORT; recording it best effort")
                changed = True
        return changed

    def _discover(self):
        added = self._adapt()
        for name, types in self.get_topic_names_and_types():
            if name in self.topics or name in self._skipped or not self._wanted(name):
                continue
            if len(types) != 1:
                self._skipped[name] = f"more than one type on the topic: {types}"
                self.get_logger().warning(f"cannot record {name}: {self._skipped[name]}")
                continue
            pubs = self.get_publishers_info_by_topic(name)
            if not pubs:
                continue
            offers = [policy_names(p.qos_profile) for p in pubs]
            rel = all(r == "reliable" for r, _ in offers)
            dur = all(d == "transient_local" for _, d in offers)
            request = {"reliability": "reliable" if rel else "best_effort",
                       "durability": "transient_local" if dur else "volatile",
                       "depth": 1000 if rel else self.sensor_depth}
            self._subscribe(name, types[0], request)
            added = added or name in self.topics
        if added:
            self._rebuild_loop()

    def _register(self, t: _Topic):
        """The channel of a topic, made at its first message with the publishers' offered QoS."""
        profiles, type_hash = [], ""
        try:
            for p in ([] if t is self.clock else self.get_publishers_info_by_topic(t.name)):
                profiles.append(_offered_profile(p.qos_profile))
                type_hash = type_hash or str(getattr(p, "topic_type_hash", "") or "")
        except Exception as exc:  # noqa: BLE001 - a graph query failing at shutdown
            self.get_logger().warning(f"{t.name}: publishers' QoS not readable ({exc}); "
                                      "the log carries the requested profile")
        if not profiles:   # the publisher is gone already: the contract's profile
            r = t.request
            profiles = [mcap_log.qos_profile(r["reliability"], r["durability"], r["depth"])]
        t.rec = self.writer.add_topic(t.name, t.type, profiles, type_hash=type_hash)

    # ---- the loop -------------------------------------------------------------
    def _take(self, t: _Topic, batch: list) -> int:
        """Append every message waiting on ``t`` to ``batch`` as (receive time, topic, data,
        source time, sequence)."""
        if t.sub is None:
            return 0
        take = t.sub.handle.take_message
        cls = t.msg_class
        n = 0
        while True:
            r = take(cls, True)
            if r is None:
                break
            data, info = r
            if t.contract and not self._ours(t, data):
                self.rejects.ignore(t.name, "another run")
                continue
            recv = info.get("received_timestamp") or time.time_ns()
            seq = info.get("publication_sequence_number") or 0
            batch.append((recv, n, t, data, info.get("source_timestamp") or recv, seq))
            n += 1
            if t.stamped:
                if seq > t.last_seq + 1 and t.sub.get_publisher_count() == 1:
                    # a hole in the one publisher's sequence; before its first sample taken: what it
                    # published before this reader had matched it (writers number from 1)
                    t.lost += seq - t.last_seq - 1
                    self.get_logger().error(f"lost {seq - t.last_seq - 1} messages on {t.name}"
                                            + ("" if t.last_seq else " (published before the recorder matched it)"),
                                            throttle_duration_sec=1.0)
                if seq > t.last_seq:
                    t.last_seq = seq
                if len(data) >= 12:
                    sec, nsec = _struct.unpack_from("<iI", data, 4)
                    ns = sec * 1_000_000_000 + nsec
                    if ns > t.last_stamp:
                        t.last_stamp = ns
                    if self.clock is not None and t.name == self._gaps_name:
                        self._clock_of(ns, recv, batch, n)
        t.count += n
        return n

    def _clock_of(self, ns, recv, batch, n):
        """The run's /clock at a step (the gaps stamp), as the plant publishes it (just after
        the gaps)."""
        c = self.clock
        batch.append((recv, n - 0.5, c, self._clock_codec.encode(ns), recv, c.count + 1))
        c.count += 1
        if ns > c.last_stamp:
            c.last_stamp = ns

    def _ack(self, force=False):
        """Acknowledge the oldest latest stamp over the lock-step streams taken so far."""
        stamps = [t.last_stamp for t in self.topics.values() if t.stamped and t.last_stamp >= 0]
        if stamps:
            self.ack.flush(min(stamps), force=force)

    def _write(self, batch: list):
        """Write a batch in receive order (the file is then in time order but for messages
        received while the previous batch was being taken)."""
        batch.sort(key=lambda m: (m[0], m[1]))
        w = self.writer
        if self.write_error is not None:
            self.not_written += len(batch)
            return
        try:
            self._write_batch(w, batch)
        except OSError as exc:
            self._failed(exc)

    def _failed(self, exc):
        """The log cannot be written on (ENOSPC, EIO ...): stop writing, say so once, and go on
        taking and acknowledging (the run is not held up by a log that can no longer grow); the
        file keeps what its completed chunks hold."""
        if self.write_error is None:
            self.write_error = f"{self.writer.path}: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"recording stopped: cannot write {self.write_error}; the log keeps "
                                    "its completed chunks (readable without its summary)")

    def _write_batch(self, w, batch):
        for recv, _, t, data, src, seq in batch:
            if t.rec is None:
                try:
                    self._register(t)
                except mcap_log.LogError as exc:
                    self._drop(t, str(exc))
            if t.rec is not None:
                w.write(t.rec, recv, data, src, seq)

    def _drop(self, t: _Topic, why: str):
        """Stop recording a topic that cannot be written (no message definition)."""
        if t.name in self.topics:
            self._skipped[t.name] = why
            self.get_logger().warning(f"cannot record {t.name}: {why}")
            del self.topics[t.name]
            if t is self.clock:
                self.clock = None
                return
            self._by_ptr.pop(t.sub.handle.pointer, None)
            self.io.destroy_subscription(t.sub)
            self._rebuild_loop()

    def spin(self):
        while not stop_requested():
            now = time.monotonic()
            timeout = max(0.0, min(self._next_flush, self._next_discovery, self._last_diag + self.diag_period)
                          - now)
            ready = self._loop.wait(min(timeout, 0.1))
            if ready:
                batch = []
                for ptr in ready:
                    t = self._by_ptr.get(ptr)
                    if t is not None:
                        self._take(t, batch)
                self._write(batch)
                self._ack(force=False)
                gaps = self.topics.get(self._gaps_name)
                if gaps is not None:
                    self.sim_clock.advance(gaps.last_stamp)
            elif self.ack.acked_ns >= 0:
                self._ack(force=True)       # idle: whatever was taken is acknowledged
            now = time.monotonic()
            if now >= self._next_flush:
                self._next_flush = now + self.flush_period
                if self.write_error is None:
                    try:
                        self.writer.flush()
                    except OSError as exc:
                        self._failed(exc)
                self.write_stats()
            if now >= self._next_discovery:
                self._next_discovery = now + self.discovery_period
                self._discover()
                self.write_stats()
            if now - self._last_diag >= self.diag_period:
                self._last_diag = now
                self._diagnostics()
            if ready and self.batch_period:
                self.batch.nap(self._steps_taken())

    def _steps_taken(self) -> int:
        """Messages taken on the busiest lock-step stream (one per step: steps, for naps; a
        stream of this contract that no one publishes in this run stays at 0)."""
        return max((t.count for t in self.topics.values() if t.stamped), default=0)

    # ---- reporting --------------------------------------------------------------
    def _loop_pending(self) -> bool:
        return False

    def counts(self) -> dict:
        return {name: t.count for name, t in sorted(self.topics.items()) if t.count}

    def stats(self) -> dict:
        return {"output": str(self.writer.path), "bag": str(self.writer.bag_dir),
                "message_count": sum(t.count for t in self.topics.values()),
                "topics": {n: {"type": t.type, "count": t.count}
                           for n, t in sorted(self.topics.items()) if t.count},
                "lost": {n: t.lost for n, t in sorted(self.topics.items()) if t.lost},
                "drain_error": self.drain_error, "write_error": self.write_error,
                "not_written": self.not_written, "rejected": self.rejects.as_dict(),
                "ignored": self.rejects.ignored_dict(), "run_id": self.run,
                "acknowledged_s": self.ack.acked_ns * 1e-9 if self.ack.acked_ns >= 0 else None,
                "subscribed": sorted(self.topics), "not_recorded": dict(self._skipped),
                "publishers": self._publisher_counts(),
                "closed": self.writer.closed, "wall_time_s": time.monotonic() - self.t_start}

    def _publisher_counts(self) -> dict:
        """Matched publishers per subscribed topic (``maglev run`` waits on these)."""
        out = {}
        for n, t in self.topics.items():
            if t.sub is None:
                continue          # written, not subscribed (the run's /clock)
            try:
                out[n] = t.sub.get_publisher_count()
            except Exception:  # noqa: BLE001 - after shutdown
                out[n] = None
        return out

    def write_stats(self):
        if not self.stats_file:
            return
        tmp = Path(self.stats_file).with_suffix(".tmp")
        try:
            tmp.write_text(jsonio.dumps(self.stats(), indent=1))
            tmp.replace(self.stats_file)
        except OSError as exc:          # a full disk: the last stats written stay; said once
            if not getattr(self, "_stats_failed", False):
                self._stats_failed = True
                self.get_logger().error(f"stats_file {self.stats_file}: cannot write: {exc}")
            try:
                tmp.unlink()
            except OSError:
                pass

    def _diagnostics(self):
        st = self.stats()
        level = DiagnosticStatus.WARN if self._skipped else DiagnosticStatus.OK
        msg = (f"recording {len(st['topics'])} topics, {st['message_count']} messages to {st['output']}"
               + (f"; not recorded: {', '.join(self._skipped)}" if self._skipped else ""))
        lost = sum(st["lost"].values())
        if lost:
            level = DiagnosticStatus.ERROR
            msg += f"; LOST {lost} messages: " + ", ".join(f"{n} {v}" for n, v in st["lost"].items())
        if self.write_error:
            level = DiagnosticStatus.ERROR
            msg += f"; RECORDING STOPPED ({self.write_error}), {self.not_written} messages not written"
        vals = {"output": st["output"], "message_count": st["message_count"],
                **self.rejects.diagnostic_values(), "lost_total": lost,
                "acknowledged_s": st["acknowledged_s"],
                **{f"lost {n}": v for n, v in st["lost"].items()},
                **{f"count {n}": v["count"] for n, v in st["topics"].items()}}
        arr = DiagnosticArray()
        arr.header.frame_id = self.run or ""
        set_stamp(arr.header.stamp, time.time_ns())
        arr.status = [diagnostic_status(STATUS_NAME, "maglev_recorder", level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)

    def _drain(self, quiet_s=0.3, max_s=3.0):
        """Take until nothing has arrived for ``quiet_s`` (at most ``max_s``): what is queued,
        and what reliable publishers are still sending."""
        deadline = time.monotonic() + max_s
        last = time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - last < quiet_s:
            batch = []
            for t in list(self.topics.values()):
                try:
                    self._take(t, batch)
                except Exception as exc:  # noqa: BLE001 - one topic failing must not cost the others
                    self.rejects.reject(t.name, "take failed while closing", str(exc))
            if batch:
                self._write(batch)
                last = time.monotonic()
            else:
                try:
                    self._loop.wait(0.05)
                except SystemExit:
                    break           # the context is gone: nothing more can arrive

    def close(self):
        if self.writer.closed:
            return
        # whatever is still queued or in flight is taken before the file is finalised
        try:
            self._drain()
        except Exception as exc:  # noqa: BLE001 - never lose the file for it
            self.drain_error = f"{type(exc).__name__}: {exc}"
            print(f"recorder: taking the last messages failed ({self.drain_error}); "
                  "closing the file with what was taken", file=sys.stderr, flush=True)
        try:
            if self.write_error is None:
                self.writer.close()
        except OSError as exc:
            self._failed(exc)
        if self.write_error is not None:
            self.writer.abandon()
        self.write_stats()
        st = self.stats()
        print(f"recorder: closed {st['output']}: {st['message_count']} messages on "
              f"{len(st['topics'])} topics", flush=True)

    def destroy_node(self):
        try:
            self.close()
        finally:
            if self._loop is not None:
                self._loop.destroy()
            self.io.destroy_node()
            super().destroy_node()


def main(args=None):
    # SIGINT/SIGTERM only set a flag: the loop ends between batches and the file is closed
    # with everything taken (never interrupted in the middle of a chunk)
    return run_node("recorder", RecorderNode, RecorderNode.spin, args, own_signals=True)


if __name__ == "__main__":
    sys.exit(main())
