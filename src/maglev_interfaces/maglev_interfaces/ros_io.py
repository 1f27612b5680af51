"""Thin ROS helpers shared by the nodes: QoS, message packing, validation,
a light wait loop, rejected-message accounting and diagnostics.

Everything about *which* topics exist is in :mod:`maglev_interfaces.contract`.
"""
from __future__ import annotations

import math
import os
import sys
import time

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from maglev_core.blas import one_blas_thread
from maglev_interfaces import contract


_STOP = {"requested": False}
#: limits held for the life of the process (run_node: one BLAS thread)
_LIMITS = {}


def stop_requested() -> bool:
    """With ``run_node(own_signals=True)``: whether SIGINT or SIGTERM has arrived."""
    return _STOP["requested"]


def run_node(name, make_node, spin, config_errors=(ValueError,), args=None, own_signals=False) -> int:
    """The ``main()`` of a node executable: init, build, spin, clean shutdown.

    A configuration error (``config_errors``, or a parameter of the wrong type) prints one
    line naming it and returns 2; SIGINT/SIGTERM (also when it interrupts a publish) end the
    node quietly with 0. ``own_signals``: rclpy installs no signal handlers; SIGINT and
    SIGTERM only set :func:`stop_requested`, which ``spin`` must poll (the context stays
    valid for the shutdown work of ``destroy_node``).
    """
    import signal
    import sys

    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, ParameterException
    prepare_process()
    if own_signals:
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)

        def _request_stop(signum, frame):
            _STOP["requested"] = True
        signal.signal(signal.SIGINT, _request_stop)
        signal.signal(signal.SIGTERM, _request_stop)
    else:
        rclpy.init(args=args)
    node = None
    services = None
    code = 0
    try:
        node = make_node()
        services = ServiceThread(*getattr(node, "service_nodes", [node]))
        spin(node)
    except config_errors as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        code = 2
    except (InvalidParameterTypeException, ParameterException) as exc:
        print(f"{name}: parameter: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, SystemExit):
        pass
    except Exception:  # noqa: BLE001 - a publish racing SIGINT/SIGTERM is a normal exit
        if rclpy.ok():
            raise
    finally:
        if services is not None:
            services.stop()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


class ServiceThread:
    """Spins the given nodes (parameter services, timers, graph events) with a
    SingleThreadedExecutor in a daemon thread, while the data path runs its own wait loop on a
    companion node (:func:`io_node`) that no executor spins. The executor sleeps in its wait set
    (GIL released) until a request arrives, so the 1 kHz path pays nothing for it."""

    def __init__(self, *nodes):
        import threading
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=nodes[0].context)
        for n in nodes:
            self.executor.add_node(n)
        self._context = nodes[0].context
        self._stop = threading.Event()
        self.error = None           # what ended the thread, if it was not a shutdown
        self.thread = threading.Thread(target=self._spin, daemon=True, name="ros-services")
        self.thread.start()

    def _spin(self):
        # spin_once with a short timeout rather than spin(): the thread ends within 0.1 s of
        # stop(), before the nodes are destroyed, whatever state the context is in
        try:
            while not self._stop.is_set() and self._context.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except Exception as exc:  # noqa: BLE001 - sorted below
            if self._stop.is_set() or not self._context.ok():
                return              # a shutdown race: the node is going anyway
            self.error = exc        # a real failure: the parameter services are gone; say so
            import traceback
            print(f"parameter services stopped: {type(exc).__name__}: {exc}", file=sys.stderr)
            traceback.print_exc()

    def stop(self):
        self._stop.set()
        self.thread.join(timeout=5.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception as exc:  # noqa: BLE001 - at shutdown: kept for whoever asks
            self.error = self.error or exc


def io_node(node, suffix: str = "_io"):
    """The companion node that carries a node's hot-path subscriptions.

    It is created without the global command-line arguments (a ``-r __node:=NAME`` remap would
    otherwise give it the main node's name: duplicate names in ``ros2 node list``), in the
    main node's namespace, without parameter services and rosout; nothing spins it, the node's
    own wait loop (:class:`WaitLoop`) takes its messages."""
    import rclpy
    return rclpy.create_node(f"{node.get_name()}{suffix}", namespace=node.get_namespace(),
                             context=node.context, use_global_arguments=False,
                             start_parameter_services=False, enable_rosout=False)


def declare(node, name, default, description, read_only=True, lo=None, hi=None, ptype=None):
    """Declare a parameter with a descriptor (description, range, read-only) and return its
    value. ``lo``/``hi`` give a FloatingPointRange for floats, an IntegerRange for ints (a value
    outside it is refused by rclpy, at start-up and on ``ros2 param set``)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    d = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if lo is not None or hi is not None:
        if isinstance(default, bool):
            pass
        elif isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(lo if lo is not None else -2**31),
                                            to_value=int(hi if hi is not None else 2**31 - 1), step=0)]
        elif isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(lo if lo is not None else -1e308),
                to_value=float(hi if hi is not None else 1e308), step=0.0)]
    return node.declare_parameter(name, default if ptype is None else ptype, d).value


def default_env():
    """Keep DDS on this machine unless the user chose otherwise (and pick no domain)."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def prepare_process():
    """What every node process does first: :func:`default_env`, and one BLAS thread (the
    nodes' matrices are small; OpenBLAS's spinning idle threads would take a core from the
    loop; the variables cover a BLAS loaded later, e.g. scipy.linalg on first use)."""
    default_env()
    _LIMITS["blas"] = one_blas_thread(environ=True)


def ros_domain() -> str:
    """The domain and discovery range this process uses, for messages."""
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID') or '0 (unset)'}, "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or 'SUBNET (unset)'}")


#: rclpy policies by the names the contract (and rosbag2's YAML) spells them
RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
DURABILITY = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}


def profile(reliability: str, durability: str, depth: int) -> QoSProfile:
    """A KEEP_LAST QoSProfile from the contract's spelling (``reliable``/``best_effort``,
    ``volatile``/``transient_local``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=RELIABILITY[reliability], durability=DURABILITY[durability])


def policy_names(qos) -> tuple:
    """(reliability, durability) of an rclpy QoSProfile in the contract's spelling."""
    rel = "reliable" if qos.reliability == ReliabilityPolicy.RELIABLE else "best_effort"
    dur = "transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile"
    return rel, dur


def is_keep_all(qos) -> bool:
    return qos.history == HistoryPolicy.KEEP_ALL


def _offered(cls, depth=None):
    rel, dur, d = contract.OFFERED_QOS[cls]
    return profile(rel, dur, d if depth is None else depth)


def source_qos(depth: int = contract.QOS_DEPTH) -> QoSProfile:
    """RELIABLE, KEEP_LAST(depth), VOLATILE: what every data source publishes with (REP 2003,
    system default; contract class ``sensor``). A BEST_EFFORT reader (sensor-data QoS) matches
    it and pays nothing extra; a RELIABLE reader (a recorder) gets every sample."""
    return _offered("sensor", depth)


def sensor_qos(depth: int = contract.QOS_DEPTH) -> QoSProfile:
    """BEST_EFFORT, KEEP_LAST(depth), VOLATILE: how the lock-step consumers subscribe to the
    1 kHz streams (/clock, gaps, currents, voltages), REP 2003's sensor-data QoS
    (contract.LOCKSTEP_READER_QOS); a lost sample stalls one step for ``stall_republish_s``
    and is sent again."""
    rel, dur, _ = contract.LOCKSTEP_READER_QOS
    return profile(rel, dur, depth)


def stream_qos(depth: int = contract.QOS_DEPTH) -> QoSProfile:
    """RELIABLE, KEEP_LAST(depth), VOLATILE: /diagnostics, acknowledgements (class ``reliable``)."""
    return _offered("reliable", depth)


def state_qos(depth: int = contract.QOS_DEPTH) -> QoSProfile:
    """RELIABLE, KEEP_LAST(depth), TRANSIENT_LOCAL: the stamped slow inputs (/maglev/aero,
    /maglev/speed; class ``state``) that a node joining late must still get; VOLATILE
    subscribers match it too."""
    return _offered("state", depth)


def latched_qos() -> QoSProfile:
    """RELIABLE, KEEP_LAST(1), TRANSIENT_LOCAL: declarations late joiners must see (``latched``)."""
    return _offered("latched")


def qos_text(q) -> str:
    """``RELIABLE/VOLATILE/KEEP_LAST(100)`` for a QoSProfile."""
    rel = getattr(q.reliability, "name", str(q.reliability))
    dur = getattr(q.durability, "name", str(q.durability))
    return f"{rel}/{dur}/depth {q.depth}"


def unmatched(node, subscriptions=(), publishers=()) -> list:
    """Sentences about topics that lack a match: for each ``(topic, subscription)`` with no
    matched publisher, whether the graph knows publishers there and which QoS they offer
    (incompatible with ours, e.g. a BEST_EFFORT writer for a RELIABLE reader); likewise each
    ``(topic, publisher)`` with no matched subscriber. Read from the graph, so it needs no
    executor (rclpy's incompatible-QoS events fire only through one)."""
    out = []
    for topic, sub in subscriptions:
        if sub.get_publisher_count() >= 1:
            continue
        try:
            infos = node.get_publishers_info_by_topic(sub.topic_name)
        except Exception:  # noqa: BLE001
            infos = []
        if infos:
            offers = "; ".join(f"{i.node_name} offers {qos_text(i.qos_profile)}" for i in infos)
            out.append(f"{topic}: publishers with incompatible QoS ({offers}; "
                       f"requested {qos_text(sub.qos_profile)})")
        else:
            out.append(f"{topic}: no publisher")
    for topic, pub in publishers:
        if pub.get_subscription_count() >= 1:
            continue
        try:
            infos = node.get_subscriptions_info_by_topic(pub.topic_name)
        except Exception:  # noqa: BLE001
            infos = []
        if infos:
            req = "; ".join(f"{i.node_name} requests {qos_text(i.qos_profile)}" for i in infos)
            out.append(f"{topic}: subscribers with incompatible QoS ({req}; "
                       f"offered {qos_text(pub.qos_profile)})")
        else:
            out.append(f"{topic}: no subscriber")
    return out


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp, ns: int):
    stamp.sec = int(ns // 1_000_000_000)
    stamp.nanosec = int(ns % 1_000_000_000)


class Rejects:
    """Counts of rejected messages per topic and reason, with rate-limited logging."""

    def __init__(self, logger, log_period_s: float = 2.0):
        self._logger = logger
        self._period = log_period_s
        self._last = {}
        self.counts = {}

    def reject(self, topic: str, reason: str, detail: str = ""):
        key = (topic, reason)
        self.counts[key] = self.counts.get(key, 0) + 1
        now = time.monotonic()
        if now - self._last.get(key, -1e9) >= self._period:
            self._last[key] = now
            n = self.counts[key]
            self._logger.warning(f"rejected message on {topic}: {reason}"
                                 f"{(' (' + detail + ')') if detail else ''}; {n} so far")

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self) -> dict:
        out = {}
        for (topic, reason), n in sorted(self.counts.items()):
            out.setdefault(topic, {})[reason] = n
        return out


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


class WaitLoop:
    """A minimal executor replacement for hot loops: one rcl wait set over
    the given subscriptions plus the SIGINT guard condition.

    ``wait(timeout_s)`` returns the set of ready subscription pointers
    (``sub.handle.pointer``; empty on timeout), and raises
    :class:`SystemExit` once the context is shut down. Never poll with a
    zero timeout in a hot loop: an empty wait costs ~60 us.
    """

    def __init__(self, node, subscriptions):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _r
        from rclpy.signals import SignalHandlerGuardCondition
        self._ctx = node.context
        self._sigint = SignalHandlerGuardCondition(self._ctx)
        self._subs = [s.handle for s in subscriptions]
        self._ws = _r.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self._ctx.handle)
        self.destroy_error = None

    def wait(self, timeout_s) -> bool:
        ws = self._ws
        ws.clear_entities()
        for h in self._subs:
            ws.add_subscription(h)
        ws.add_guard_condition(self._sigint.handle)
        ws.wait(-1 if timeout_s is None else max(0, int(timeout_s * 1e9)))
        if not self._ctx.ok():
            raise SystemExit(0)
        return set(ws.get_ready_entities("subscription"))

    def destroy(self):
        try:
            self._sigint.destroy()
        except Exception as exc:  # noqa: BLE001 - the context went first at shutdown
            self.destroy_error = exc


class Batcher:
    """Naps between drains so a consumer of a 1 kHz stream takes its messages in batches.

    Every wake-up of a sleeping thread costs more than the takes (on this 2-core VM a wake-up
    and its context switches cost tens of microseconds; the rclpy takes a few): a recorder, a
    monitor or the aero node that wakes for every message takes CPU from the lock-step loop
    itself. After a drain that took something, :meth:`nap` sleeps ``period_s``, but never
    longer than ``share`` of the slack the producer gives it (``budget``, in the units of
    progress the caller reports: steps of the acknowledgement window, or seconds of sim time
    of the aero lead), at the rate of progress measured over the last drains; so a faster
    loop (an unpaced linear plant) gets shorter naps and never waits for us.
    """

    def __init__(self, period_s: float, budget: float, share: float = 0.25):
        if not (math.isfinite(period_s) and period_s >= 0):
            raise ValueError(f"batch period: expected a finite time >= 0 s, got {period_s!r}")
        self.period = float(period_s)
        self.budget = float(budget)
        self.share = float(share)
        self._t0 = None
        self._p0 = 0.0
        self.rate = 0.0          # progress per wall second, smoothed
        self.naps = 0

    def nap(self, progress: float) -> float:
        """After a drain: ``progress`` is the cumulative progress so far (steps taken, or the
        sim time reached); sleeps and returns the nap (0 when the period is 0). The rate is
        measured from one call to the next, naps included: what the consumer keeps up with."""
        now = time.monotonic()
        if self._t0 is not None and now > self._t0 and progress > self._p0:
            r = (progress - self._p0) / (now - self._t0)
            self.rate = r if not self.rate else 0.8 * self.rate + 0.2 * r
        self._t0, self._p0 = now, progress
        s = self.period
        if self.rate > 0:
            s = min(s, self.share * self.budget / self.rate)
        if s > 0:
            time.sleep(s)
            self.naps += 1
        return s


def take_all(subscription, msg_type, raw: bool = False):
    """Every message waiting on a subscription, oldest first (CDR bytes when ``raw``)."""
    take = subscription.handle.take_message
    out = []
    while True:
        r = take(msg_type, raw)
        if r is None:
            return out
        out.append(r[0])


def diagnostic_status(name: str, hardware_id: str, level: int, message: str, values: dict):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    st = DiagnosticStatus()
    st.level = level
    st.name = name
    st.hardware_id = hardware_id
    st.message = message
    st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return st


def _fmt(v):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return str(v)


def diagnostic_level(name: str) -> int:
    from diagnostic_msgs.msg import DiagnosticStatus
    return {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
            "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}[name]


# ---------------------------------------------------------------------------
# raw CDR for the hot topics
# ---------------------------------------------------------------------------
import struct as _struct  # noqa: E402

from maglev_interfaces import cdr as _cdr  # noqa: E402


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
        self._fast = {f: (layout["count_offsets"][f], layout["fields"][f][0], layout["fields"][f][1])
                      for f in self.FIELDS}
        self._count_n = _struct.pack("<I", self.n)
        self._count_0 = _struct.pack("<I", 0)
        self._views = {f: np.frombuffer(self.template, dtype="<f8", count=self.n, offset=o)
                       for f, o in self._offsets.items()}

    _walk = staticmethod(_cdr.joint_state_layout)

    def encode(self, stamp_ns: int, **values) -> bytes:
        t = self.template
        _struct.pack_into("<iI", t, 4, int(stamp_ns // 1_000_000_000), int(stamp_ns % 1_000_000_000))
        for f, v in values.items():
            self._views[f][:] = v
        return bytes(t)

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

    def decode(self, b, fields=None, index=None):
        """``(stamp_ns, {field: array}, None)`` or ``(stamp_ns|None, None, reason)``.

        Validates like :func:`check_joint_state` (lengths, names, finiteness);
        names may come in any order when ``index`` maps name -> position.
        """
        fields = fields or self.fields
        fast = self._decode_fast(b, fields) if all(self._fast[f][1] for f in fields) else None
        if fast is not None:
            sec, nsec = _struct.unpack_from("<iI", b, 4)
            for f, v in fast.items():
                if not np.isfinite(v).all():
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
            if not np.all(np.isfinite(v)):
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
        sec, nsec = _struct.unpack_from("<iI", b, 4)
        return sec * 1_000_000_000 + nsec


def take_raw(subscription, msg_type):
    """Every serialised message waiting on a raw subscription, oldest first."""
    return take_all(subscription, msg_type, raw=True)
