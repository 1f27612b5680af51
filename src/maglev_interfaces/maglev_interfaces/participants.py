"""The lock-step participants' side (:mod:`maglev_interfaces.lockstep` is the plant's, and
imports these names too): an *answering* participant (a frame controller) answers each gaps stamp
once (:class:`AnswerStamps`); an *acknowledging* one (the recorder, the monitor, a logger of
yours) says on ``/maglev/progress`` what it has fully taken (:class:`Acknowledger`); the
*leading* one (aero) publishes its stamped samples ahead of ``/clock`` (:class:`Lead`)."""
from __future__ import annotations

import math
import time

from maglev_interfaces import contract, identity
from maglev_interfaces.codecs import set_stamp
from maglev_interfaces.qos import qos_for


class AnswerStamps:
    """An answering participant's view of the gaps stamps: each stamp is answered once, a stamp
    said again is answered again with the same answer, a stamp older than the last answered is
    stale (a jump back by more than ``restart_ns`` is a new run)."""

    NEW, AGAIN, STALE, RESTART = "new", "again", "stale", "restart"

    def __init__(self, restart_ns: int = 10**9):
        self.last_ns = None
        self.restart_ns = restart_ns

    def classify(self, ns: int) -> str:
        last = self.last_ns
        if last is None or ns > last:
            return self.NEW
        if ns == last:
            return self.AGAIN
        return self.RESTART if last - ns >= self.restart_ns else self.STALE

    def dt(self, ns: int) -> float:
        """Seconds since the last answered stamp (0 for the first), and take ``ns`` as answered."""
        d = 0.0 if self.last_ns is None else (ns - self.last_ns) * 1e-9
        self.last_ns = ns
        return d

    def reset(self):
        self.last_ns = None


class Acknowledger:
    """An acknowledging participant: says on ``/maglev/progress`` the last sim time whose
    messages it has fully taken (``frame_id`` = its node name), every ``period_steps`` takes
    (or at most once per ``period_s`` of wall time), and on :meth:`flush`."""

    def __init__(self, node, period_steps: int = 1, period_s: float = 0.0, run: str = ""):
        from std_msgs.msg import Header
        self.pub = node.create_publisher(Header, contract.local(contract.PROGRESS),
                                         qos_for(contract.PROGRESS, "publisher"))
        self._name = node.get_name()
        self.msg = Header(frame_id=identity.ack_frame(self._name, run))
        self._context = node.context
        self.period_steps = max(1, int(period_steps))
        self.period_s = float(period_s)
        self.acked_ns = -1
        self.taken_ns = -1
        self._since = 0
        self._last_wall = -math.inf

    def set_run(self, run: str):
        """The run whose steps this participant acknowledges (frame_id ``<name>@<run>``)."""
        self.msg.frame_id = identity.ack_frame(self._name, run or "")

    def took(self, ns: int):
        """One more message of the step stamped ``ns`` fully taken."""
        if ns > self.taken_ns:
            self.taken_ns = ns
        self._since += 1
        if self._since >= self.period_steps:
            self.flush(force=False)

    def flush(self, ns: int | None = None, force: bool = True):
        """Acknowledge ``ns`` (default: everything taken) if it is new (and, unless ``force``,
        the wall-time period has passed)."""
        ns = self.taken_ns if ns is None else ns
        now = time.monotonic()
        if ns > self.acked_ns and (force or now - self._last_wall >= self.period_s):
            set_stamp(self.msg.stamp, ns)
            if self._context.ok():
                self.pub.publish(self.msg)
            self.acked_ns = ns
            self._since = 0
            self._last_wall = now


class Lead:
    """The leading participant's schedule: samples stamped t_m = m P published up to ``lead``
    periods beyond the latest ``/clock`` (and t_0 .. t_lead before any clock); a clock that
    jumps back by more than a second is a new run."""

    def __init__(self, period_ns: int, lead: int = contract.AERO_LEAD_PERIODS):
        self.period_ns = int(period_ns)
        self.lead = int(lead)
        self.next_m = 0

    def due(self, clock_ns: int) -> range:
        """The sample indices m to publish now that the clock reads ``clock_ns``."""
        if clock_ns < (self.next_m - self.lead - 1) * self.period_ns - 10**9:
            self.next_m = 0
        last_m = clock_ns // self.period_ns + self.lead
        out = range(self.next_m, max(self.next_m, last_m + 1))
        self.next_m = out.stop
        return out


# --------------------------------------------------------------------------
# the server (the plant)
# --------------------------------------------------------------------------
