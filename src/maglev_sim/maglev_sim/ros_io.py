"""Thin ROS helpers shared by the nodes: QoS, message packing, validation,
a light wait loop, rejected-message accounting and diagnostics.

Everything about *which* topics exist is in :mod:`maglev_sim.contract`.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import contract


def default_env():
    """Keep DDS on this machine unless the user chose otherwise (and pick no domain)."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def stream_qos(depth: int = contract.QOS_DEPTH) -> QoSProfile:
    """RELIABLE, KEEP_LAST(depth), VOLATILE: every data topic of the contract."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """RELIABLE, KEEP_LAST(1), TRANSIENT_LOCAL: state that late joiners must see."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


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

    ``wait(timeout_s)`` returns True when something may be ready, False on
    timeout, and raises :class:`SystemExit` once the context is shut down.
    """

    def __init__(self, node, subscriptions):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _r
        from rclpy.signals import SignalHandlerGuardCondition
        self._ctx = node.context
        self._sigint = SignalHandlerGuardCondition(self._ctx)
        self._subs = [s.handle for s in subscriptions]
        self._ws = _r.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self._ctx.handle)

    def wait(self, timeout_s) -> bool:
        ws = self._ws
        ws.clear_entities()
        for h in self._subs:
            ws.add_subscription(h)
        ws.add_guard_condition(self._sigint.handle)
        ws.wait(-1 if timeout_s is None else max(0, int(timeout_s * 1e9)))
        if not self._ctx.ok():
            raise SystemExit(0)
        return bool(ws.get_ready_entities("subscription"))

    def destroy(self):
        try:
            self._sigint.destroy()
        except Exception:  # noqa: BLE001 - best effort at shutdown
            pass


def take_all(subscription, msg_type):
    """Every message waiting on a subscription (deserialized), oldest first."""
    take = subscription.handle.take_message
    out = []
    while True:
        r = take(msg_type, False)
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
