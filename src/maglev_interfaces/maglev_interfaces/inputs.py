"""The stamped inputs: the aero node's samples as every consumer holds them (the plant, the
controllers, the monitor). Each sample (the load on ``/maglev/aero`` and, with it, the speed on
``/maglev/speed``) carries the sim time it applies from; a consumer keeps the run's own, paired by
stamp, in stamp order, and applies at step k the latest stamped at or before t_k
(docs/interfaces.md, "The run identity" and "Lock-step")."""
from __future__ import annotations

import bisect
import math

from maglev_interfaces import cdr, contract
from maglev_interfaces.codecs import stamp_to_ns

_RAW = (bytes, bytearray, memoryview)


def _wrench(m, topic, rejects):
    """``(frame_id, stamp ns, force.z, torque.y)`` of a WrenchStamped or of its CDR bytes (a
    raw take builds no message object: scripts/bench_take.py, a load taken and held in ~12 us
    against ~34 us); None when the bytes are no WrenchStamped (rejected, counted)."""
    if isinstance(m, _RAW):
        try:
            d = cdr.parse_wrench_stamped(m)
        except cdr.CdrError as exc:
            rejects.reject(topic, "malformed message", str(exc))
            return None
        return d["frame_id"], d["stamp_ns"], d["force"][2], d["torque"][1]
    return m.header.frame_id, stamp_to_ns(m.header.stamp), m.wrench.force.z, m.wrench.torque.y


def _speed(m, rejects):
    """``(frame_id, stamp ns, twist.linear.x)`` of a TwistStamped or of its CDR bytes (as
    :func:`_wrench`)."""
    if isinstance(m, _RAW):
        try:
            d = cdr.parse_twist_stamped(m)
        except cdr.CdrError as exc:
            rejects.reject(contract.SPEED, "malformed message", str(exc))
            return None
        return d["frame_id"], d["stamp_ns"], d["linear"][0]
    return m.header.frame_id, stamp_to_ns(m.header.stamp), m.twist.linear.x


class StampedInputs:
    """The aero node's stamped samples as a consumer holds them: the load (``/maglev/aero``,
    WrenchStamped) and, with ``with_speed``, the speed (``/maglev/speed``, TwistStamped) of the
    same stamp, paired by stamp. Only the run's own (``ours(frame_id)``), finite ones, each stamp
    once, in stamp order and within :data:`contract.INPUT_HORIZON_S` of the step being taken
    (``now_ns``): anything else is ignored (another run's) or rejected, and counted.

    ``t`` (ns, increasing), ``loads`` (AeroLoad), ``speeds`` (m/s) are the samples held;
    :meth:`at` gives the index applying at a sim time."""

    #: pending halves kept for pairing (the aero node sends the speed just before the load)
    MAX_PENDING = 4096
    #: an incomplete earliest stamp is given up once this many later stamps are complete (fewer
    #: than the aero node's lead, so the plant, waiting for it, is never held up for good)
    UNPAIRED_AFTER = 3

    def __init__(self, rejects, ours, with_speed: bool = True, aero_topic: str = contract.AERO,
                 event_topic: str | None = None, add_event: bool = True):
        from maglev_core.model import AeroLoad
        self._AeroLoad = AeroLoad
        self.rejects, self.ours, self.with_speed = rejects, ours, with_speed
        #: the load's topic (a car's of a train: /maglev/car{i}/aero), as counts name it
        self.aero_topic = aero_topic
        #: with events (the plant of a scenario with ``aero.events``): the increments'
        #: topic, a third part of each sample; :attr:`loads` then hold the load acting (the
        #: steady load plus the events') and :attr:`events` the increments
        self.event_topic = event_topic
        self.with_event = event_topic is not None
        #: False (a controller's known increments): :attr:`loads` stay the steady loads
        self.adds_event = bool(add_event)
        self.reset()
        self.horizon_ns = int(contract.INPUT_HORIZON_S * 1e9)

    def reset(self):
        self.t, self.loads, self.speeds, self.events = [], [], [], []
        self._load, self._speed, self._event = {}, {}, {}

    def _parts(self):
        """The pending parts of a sample that must all be there: (topic, stamp -> value)."""
        parts = [(self.aero_topic, self._load)]
        if self.with_speed:
            parts.append((contract.SPEED, self._speed))
        if self.with_event:
            parts.append((self.event_topic, self._event))
        return parts

    def _stamp_ok(self, topic, t, now_ns) -> bool:
        if self.t and t <= self.t[-1]:
            if t in self._seen_recent():
                return False                 # a sample again (a late joiner's latched replay)
            # (a new run is a new identity: the consumer resets when the run it follows changes)
            self.rejects.reject(topic, "out-of-order stamp",
                                f"{t * 1e-9:.6f} s after {self.t[-1] * 1e-9:.6f} s")
            return False
        if t > now_ns + self.horizon_ns:
            self.rejects.reject(topic, "stamp beyond the input horizon",
                                f"{t * 1e-9:.3f} s at step {now_ns * 1e-9:.3f} s "
                                f"(horizon {contract.INPUT_HORIZON_S:g} s)")
            return False
        return True

    def _seen_recent(self):
        return set(self.t[-64:])

    def add_load(self, m, now_ns: int):
        """A load sample: a WrenchStamped (force.z = lift, torque.y = moment) or its CDR bytes."""
        w = _wrench(m, self.aero_topic, self.rejects)
        if w is None:
            return
        frame_id, t, lift, mom = w
        if not self.ours(frame_id):
            self.rejects.ignore(self.aero_topic, "another run", repr(frame_id))
            return
        if not (math.isfinite(lift) and math.isfinite(mom)):
            self.rejects.reject(self.aero_topic, "non-finite value", f"lift={lift}, moment={mom}")
            return
        if not self._stamp_ok(self.aero_topic, t, now_ns):
            return
        self._load[t] = self._AeroLoad(float(lift), float(mom))
        self._commit()

    def add_event(self, m, now_ns: int):
        """An event increment (``event_topic``): force.z = dF, torque.y = dM."""
        topic = self.event_topic
        w = _wrench(m, topic, self.rejects)
        if w is None:
            return
        frame_id, t, lift, mom = w
        if not self.ours(frame_id):
            self.rejects.ignore(topic, "another run", repr(frame_id))
            return
        if not (math.isfinite(lift) and math.isfinite(mom)):
            self.rejects.reject(topic, "non-finite value", f"lift={lift}, moment={mom}")
            return
        if not self._stamp_ok(topic, t, now_ns):
            return
        self._event[t] = self._AeroLoad(float(lift), float(mom))
        self._commit()

    def add_speed(self, m, now_ns: int):
        """A speed sample: a TwistStamped (twist.linear.x) or its CDR bytes."""
        sp = _speed(m, self.rejects)
        if sp is not None:
            self.add_speed_of(*sp, now_ns)

    def add_speed_of(self, frame_id, t: int, v: float, now_ns: int):
        """:meth:`add_speed` of a sample read already: its frame_id, stamp (ns) and speed."""
        if not self.ours(frame_id):
            self.rejects.ignore(contract.SPEED, "another run", repr(frame_id))
            return
        if not (math.isfinite(v) and v >= 0):
            self.rejects.reject(contract.SPEED, "non-finite or negative speed", repr(v))
            return
        if not self._stamp_ok(contract.SPEED, t, now_ns):
            return
        self._speed[t] = float(v)
        self._commit()

    def _commit(self):
        """Move the pending stamps to the samples held, in stamp order. The topics arrive
        independently, so a later stamp complete first waits for the earliest; an earliest stamp
        still missing a part when :data:`UNPAIRED_AFTER` later ones are complete will not be
        completed (its part was rejected, or lost): it is dropped and counted."""
        parts = self._parts()
        load = self._load
        while load:
            t = min(min(d, default=math.inf) for _, d in parts)
            if all(t in d for _, d in parts):
                x = load.pop(t)
                v = self._speed.pop(t, 0.0)
                e = self._event.pop(t, None)
                if not self.t or t > self.t[-1]:
                    self.t.append(t)
                    if e is not None and self.adds_event:
                        x = self._AeroLoad(x.lift + e.lift, x.moment + e.moment)
                    self.loads.append(x)
                    self.speeds.append(v)
                    self.events.append(e)
                continue
            later = sum(1 for u in load if u > t and all(u in d for _, d in parts))
            if later < self.UNPAIRED_AFTER:
                break                               # waiting for its other part(s)
            missing = [topic for topic, d in parts if t not in d]
            for _, d in parts:
                d.pop(t, None)
            self.rejects.reject(missing[0], "sample without its pair",
                                f"stamp {t * 1e-9:.6f} s: no {missing[0]} of that stamp")
        for _, d in parts:
            if len(d) > self.MAX_PENDING:        # parts that never pair (a broken publisher)
                for t in sorted(d)[: len(d) - self.MAX_PENDING]:
                    del d[t]

    def at(self, t_ns: int) -> int:
        """Index of the sample applying at ``t_ns`` (the latest stamped at or before it; -1:
        none)."""
        return bisect.bisect_right(self.t, t_ns) - 1

    def known(self, t_ns: int) -> bool:
        """Whether the input for ``t_ns`` is known: a sample stamped at or after it is held (and
        one at or before it)."""
        return bool(self.t) and self.t[-1] >= t_ns and self.t[0] <= t_ns

    #: :meth:`forget_before` drops nothing before this many samples can go (one deletion of
    #: many rather than one a sample)
    FORGET_AFTER = 512

    def forget_before(self, i: int) -> int:
        """Drop the samples before index ``i`` (they can no longer apply) once more than
        :data:`FORGET_AFTER` can go; the new index of ``i``."""
        if i > self.FORGET_AFTER:
            del self.t[:i], self.loads[:i], self.speeds[:i], self.events[:i]
            return 0
        return i


class CarInputs:
    """The stamped inputs of every car of a run as a consumer holds them: each car's load
    (``/maglev/car{i}/aero``; the lone car's ``/maglev/aero``) paired, with ``with_speed``, with the
    run's one speed, a :class:`StampedInputs` per car (``cars``). A sim time's inputs are known
    once every car's are; :meth:`at` gives the sample of each car applying then."""

    def __init__(self, rejects, ours, aero_topics, with_speed: bool = True, event_topics=None,
                 add_event: bool = True):
        ev = event_topics if event_topics is not None else [None] * len(aero_topics)
        self.cars = [StampedInputs(rejects, ours, with_speed, t, e, add_event)
                     for t, e in zip(aero_topics, ev)]

    def reset(self):
        for c in self.cars:
            c.reset()

    def add_speed(self, m, now_ns: int):
        """The run's speed sample (a TwistStamped or its CDR bytes), for every car's pairing."""
        sp = _speed(m, self.cars[0].rejects)
        if sp is not None:
            for c in self.cars:
                c.add_speed_of(*sp, now_ns)

    def add_load(self, n: int, m, now_ns: int):
        """A load of car ``n`` (0-based: the order of ``aero_topics``)."""
        self.cars[n].add_load(m, now_ns)

    def add_event(self, n: int, m, now_ns: int):
        """An event increment of car ``n`` (0-based)."""
        self.cars[n].add_event(m, now_ns)

    # (known, at and stamps are asked by every car's data path at every step: plain loops)
    def known(self, t_ns: int) -> bool:
        for c in self.cars:
            t = c.t
            if not t or t[-1] < t_ns or t[0] > t_ns:
                return False
        return True

    def at(self, t_ns: int):
        """The index of each car's sample applying at ``t_ns`` (a tuple), or None while a car has
        none stamped at or before it."""
        right = bisect.bisect_right
        idx = tuple([right(c.t, t_ns) - 1 for c in self.cars])
        return None if min(idx) < 0 else idx

    def stamps(self, idx) -> tuple:
        """The stamps of the samples ``idx`` (what identifies the inputs applying)."""
        cars = self.cars
        return tuple([cars[n].t[i] for n, i in enumerate(idx)])

    def loads(self, idx) -> list:
        return [c.loads[i] for c, i in zip(self.cars, idx)]

    def events(self, idx) -> list:
        """Each car's event increment of the samples ``idx`` (None without events)."""
        return [c.events[i] for c, i in zip(self.cars, idx)]

    def speed(self, idx) -> float:
        return self.cars[0].speeds[idx[0]]

    def forget_before(self, idx):
        """Drop every car's samples before ``idx`` (they can no longer apply)."""
        for c, i in zip(self.cars, idx):
            c.forget_before(i)
