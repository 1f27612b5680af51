"""The rclpy QoS profiles of the contract's QoS classes (REP 2003): one function,
:func:`qos_for`, gives every node the profile for a topic and its role."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from maglev_interfaces import contract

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


def qos_text(q) -> str:
    """``RELIABLE/VOLATILE/KEEP_LAST(100)`` for a QoSProfile."""
    rel = getattr(q.reliability, "name", str(q.reliability))
    dur = getattr(q.durability, "name", str(q.durability))
    return f"{rel}/{dur}/depth {q.depth}"


#: the roles a node takes on a topic
ROLES = ("publisher", "lockstep", "reader")


def qos_for(topic: str, role: str, depth: int | None = None) -> QoSProfile:
    """The profile of ``role`` on a contract topic (``/maglev/frame3/voltage`` and the like too).

    ``publisher``  what a publisher of the topic's class offers (contract.OFFERED_QOS: REP 2003,
                   every data source RELIABLE, KEEP_LAST(100), VOLATILE; stamped slow inputs
                   and declarations TRANSIENT_LOCAL);
    ``lockstep``   how a lock-step participant (plant, controllers, aero) reads it: the 1 kHz
                   ``sensor`` streams BEST_EFFORT (REP 2003's sensor-data QoS, which matches any
                   writer; a lost sample is covered by the plant's stall re-publish), every
                   other class as offered;
    ``reader``     a reader that must get every sample (a recorder, the monitor): as offered.

    A topic outside the contract has the ``reliable`` class. ``depth`` overrides the queue depth
    (a reader that takes in batches may want a deeper one).
    """
    if role not in ROLES:
        raise ValueError(f"QoS role must be one of {ROLES}, got {role!r}")
    cls = contract.qos_class(topic) or "reliable"
    rel, dur, d = contract.OFFERED_QOS[cls]
    if role == "lockstep" and cls == "sensor":
        rel, dur, _ = contract.LOCKSTEP_READER_QOS
    if role != "publisher" and cls == "state":
        # the stamped inputs: a reader's history is shared by every writer of the topic, so a
        # neighbour flooding it must not push this run's samples out before they are taken
        d = max(d, contract.STATE_READER_DEPTH)
    return profile(rel, dur, d if depth is None else depth)


def can_match(offered, requested) -> bool:
    """Whether a reader with QoS ``requested`` can match a writer offering ``offered`` (the
    reliability and durability rules of DDS: a reliable reader needs a reliable writer, a
    transient-local reader a transient-local writer)."""
    if requested.reliability == ReliabilityPolicy.RELIABLE and offered.reliability != ReliabilityPolicy.RELIABLE:
        return False
    return not (requested.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and offered.durability != DurabilityPolicy.TRANSIENT_LOCAL)
