"""Wait loops for the 1 kHz data path: one rcl wait set per node (:class:`WaitLoop`),
taking what waits on a subscription (:func:`take_all`, :func:`take_raw`), and the naps of a
consumer that reads in batches (:class:`Batcher`)."""
from __future__ import annotations

import math
import time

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
    """Every message waiting on a subscription, oldest first (CDR bytes when ``raw``).

    Taken serialized either way, and deserialized here unless ``raw`` (the same message as a
    typed take): the 1 kHz loop looks at some twenty subscriptions a step that mostly hold
    nothing, and a typed take of an empty one costs rclpy about twice a serialized one
    (scripts/bench_take.py: ~1.1 us against ~0.5 us)."""
    take = subscription.handle.take_message
    out = []
    while True:
        r = take(msg_type, True)
        if r is None:
            return out
        out.append(r[0])
        if not raw:
            out[-1] = _deserialize(r[0], msg_type)


def _deserialize(data, msg_type):
    """rclpy's ``deserialize_message`` (imported at the first message: this module imports
    without ROS)."""
    global _deserialize
    from rclpy.serialization import deserialize_message
    _deserialize = deserialize_message
    return deserialize_message(data, msg_type)


def take_raw(subscription, msg_type):
    """Every serialised message waiting on a raw subscription, oldest first."""
    return take_all(subscription, msg_type, raw=True)
