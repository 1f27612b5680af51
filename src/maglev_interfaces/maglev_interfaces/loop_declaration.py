"""The plant's run-wide facts of the loop (control rate, delay, vehicle file, model, number of cars,
the run's identity), declared latched on ``/maglev/loop`` (:class:`LoopDeclaration`,
:func:`publish_loop`) and learnt from there by every other node (:class:`LoopListener`). Part of
the lock-step protocol (:mod:`maglev_interfaces.lockstep`, which imports these names too)."""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

from maglev_interfaces import contract, identity
from maglev_interfaces.qos import qos_for
from maglev_interfaces.wait import take_all


# --------------------------------------------------------------------------
# the loop declaration (the plant's run-wide facts)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopDeclaration:
    """What the plant declares, latched, on ``/maglev/loop`` (std_msgs/String, JSON)."""

    control_rate_hz: float
    delay_samples: int
    vehicle_file: str
    model: str
    node: str = ""
    #: the run identity (maglev_interfaces.identity): "" for a log from before identities
    run: str = ""
    #: cars of the train (1: the lone car and its one-car topics)
    n_cars: int = contract.ONE_CAR
    #: the plant adds the aero node's event increments (/maglev/aero_event) to the load; an aero
    #: node with events publishes nothing to a plant that would not take them
    aero_events: bool = False

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "LoopDeclaration":
        """Parse a declaration; ValueError names what is wrong."""
        try:
            d = json.loads(text)
            rate, delay = float(d["control_rate_hz"]), d["delay_samples"]
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"malformed loop declaration: {type(exc).__name__}: {exc}") from None
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"loop declaration: control_rate_hz must be > 0, got {rate!r}")
        if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
            raise ValueError(f"loop declaration: delay_samples must be a whole number >= 0, got {delay!r}")
        run = str(d.get("run", ""))
        identity.check_run_id(run, "loop declaration: run")
        n_cars = d.get("n_cars", contract.ONE_CAR)
        if isinstance(n_cars, bool) or not isinstance(n_cars, int) or not 1 <= n_cars <= contract.MAX_CARS:
            raise ValueError(f"loop declaration: n_cars must be a whole number 1..{contract.MAX_CARS}, "
                             f"got {n_cars!r}")
        events = d.get("aero_events", False)
        if not isinstance(events, bool):
            raise ValueError(f"loop declaration: aero_events must be true or false, got {events!r}")
        return cls(rate, delay, str(d.get("vehicle_file", "")), str(d.get("model", "")),
                   str(d.get("node", "")), run, n_cars, events)


def loop_publisher(node):
    """The plant's latched publisher of its :class:`LoopDeclaration`."""
    from std_msgs.msg import String
    return node.create_publisher(String, contract.local(contract.LOOP), qos_for(contract.LOOP, "publisher"))


def publish_loop(publisher, decl: LoopDeclaration):
    from std_msgs.msg import String
    publisher.publish(String(data=decl.to_json()))


class LoopListener:
    """A participant's subscription of ``/maglev/loop`` (on its data-path node): the latest valid
    declaration, malformed ones rejected and counted.

    ``run_id`` (the node's parameter): follow only that run's declarations (another run's are
    ignored and counted); "" follows the latest declaration, whatever its run. :attr:`run` is the
    run followed: its messages are the node's (None before any declaration, when it follows the
    latest: a log from before declarations is taken whole)."""

    def __init__(self, io, rejects, run_id: str = ""):
        from std_msgs.msg import String
        self._String = String
        self.sub = io.create_subscription(String, contract.local(contract.LOOP), lambda m: None,
                                          qos_for(contract.LOOP, "reader"))
        self.rejects = rejects
        self.fixed_run = identity.check_run_id(run_id)
        self.declaration = None

    @property
    def run(self):
        if self.fixed_run:
            return self.fixed_run
        return None if self.declaration is None else self.declaration.run

    def ours(self, frame_id: str) -> bool:
        """Whether a message with this identity belongs to the run followed."""
        run = self.run
        return run is None or frame_id == run

    def poll(self) -> bool:
        """Take what waits; True when the declaration changed."""
        changed = False
        for m in take_all(self.sub, self._String):
            try:
                d = LoopDeclaration.from_json(m.data)
            except ValueError as exc:
                self.rejects.reject(contract.LOOP, "malformed declaration", str(exc))
                continue
            if self.fixed_run and d.run != self.fixed_run:
                self.rejects.ignore(contract.LOOP, "another run", f"run {d.run!r} of {d.node or '?'}")
                continue
            if d != self.declaration:
                self.declaration, changed = d, True
        return changed


# --------------------------------------------------------------------------
# participants
