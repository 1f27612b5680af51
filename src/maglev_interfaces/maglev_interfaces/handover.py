"""Which controller drives a frame at step k: the controllers' declared windows, and the rule
the plant and the monitor apply to them (docs/interfaces.md, "Handing a frame over"). No ROS.

Every frame controller declares itself, latched, on ``/maglev/frame{j}/gains`` (JSON: frame,
law, gains, node, run, and the window it answers in): ``state`` ``"active"`` or
``"inactive"`` (a lifecycle node that is not ACTIVE), ``active_from_s`` (default 0) and
``active_until_s`` (null: no end). It answers the gaps stamped t_k when, and only when, it is
active and ``active_from_s <= t_k < active_until_s``. A handover at sim time T is two windows
that meet at T: the outgoing controller's ``active_until_s`` T, the incoming one's
``active_from_s`` T. Sim time, not wall time: the run is the same whenever the declarations
were made, as long as they are in before step T.

The plant takes frame j's voltages at step k only when exactly one declared controller covers
t_k (:meth:`Roster.problem`); while none or two do, it waits for the declarations to settle
(its voltage timeout), then stops naming them. A frame nobody has declared is served by whoever
answers (a controller written before declarations, the old external ones).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

#: the lifecycle states a declaration can give
STATES = ("active", "inactive")


class DeclarationError(ValueError):
    """A declaration whose window cannot be read (the message names the field)."""


@dataclass(frozen=True)
class Declaration:
    """One controller's declaration of a frame: its node and the window it answers in."""

    node: str
    state: str = "active"
    active_from_ns: int = 0
    active_until_ns: int | None = None
    run: str = ""
    gains: dict | None = None

    def covers(self, t_ns: int) -> bool:
        """Whether this controller answers the step stamped ``t_ns``."""
        return (self.state == "active" and t_ns >= self.active_from_ns
                and (self.active_until_ns is None or t_ns < self.active_until_ns))

    def drove(self, t_ns: int) -> bool:
        """Whether its ended window covers ``t_ns``, whatever its state now: a controller
        deactivated after it handed over still drove the steps before its ``active_until``."""
        return self.active_until_ns is not None and self.active_from_ns <= t_ns < self.active_until_ns

    def window(self) -> str:
        end = "no end" if self.active_until_ns is None else f"{self.active_until_ns * 1e-9:.6g} s"
        return f"{self.node} ({self.state}, from {self.active_from_ns * 1e-9:.6g} s, until {end})"


def slot_name(slot) -> str:
    """A frame's name in a run's account: slot ``2`` (the lone car) ``frame2``, slot ``(1, 2)``
    (car 1 of a train) ``car1/frame2``."""
    return f"frame{slot}" if isinstance(slot, int) else f"car{slot[0]}/frame{slot[1]}"


def seconds_to_ns(t_s: float) -> int:
    return int(round(float(t_s) * 1e9))


def window_fields(active_from_s: float, active_until_s: float | None, active: bool) -> dict:
    """The window part of a declaration (``active_until_s`` None or 0: no end)."""
    return {"state": "active" if active else "inactive", "active_from_s": float(active_from_s),
            "active_until_s": float(active_until_s) if active_until_s else None}


def parse_declaration(text: str) -> Declaration:
    """A declaration's JSON text; :class:`DeclarationError` naming the bad field."""
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise DeclarationError(f"not JSON: {exc}") from None
    if not isinstance(d, dict):
        raise DeclarationError(f"expected a JSON object, got {type(d).__name__}")
    node = d.get("node", "")
    if not isinstance(node, str):
        raise DeclarationError(f"node: expected a name, got {node!r}")
    state = d.get("state", "active")
    if state not in STATES:
        raise DeclarationError(f"state: expected one of {', '.join(STATES)}, got {state!r}")

    def time_field(key, default):
        v = d.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise DeclarationError(f"{key}: expected a sim time >= 0 s (or null), got {v!r}")
        return seconds_to_ns(v)
    t0 = time_field("active_from_s", 0.0)
    t1 = time_field("active_until_s", None)
    if t0 is None:
        t0 = 0
    return Declaration(node=node, state=state, active_from_ns=t0, active_until_ns=t1,
                       run=str(d.get("run", "") or ""), gains=d)


class Roster:
    """The declarations of every frame (slot), the latest of each node."""

    def __init__(self):
        self.by_slot = {}

    def add(self, slot, decl: Declaration) -> bool:
        """Take a declaration; True when it changed what this slot's roster says."""
        nodes = self.by_slot.setdefault(slot, {})
        changed = nodes.get(decl.node) != decl
        nodes[decl.node] = decl
        return changed

    def forget(self, slot, keep_nodes) -> list:
        """Drop the declarations of nodes not in ``keep_nodes`` (gone from the graph); the
        dropped names."""
        nodes = self.by_slot.get(slot, {})
        gone = [n for n in nodes if n not in keep_nodes]
        for n in gone:
            del nodes[n]
        return gone

    def declared(self, slot) -> bool:
        return bool(self.by_slot.get(slot))

    def covering(self, slot, t_ns: int) -> list:
        return [d for d in self.by_slot.get(slot, {}).values() if d.covers(t_ns)]

    def driver(self, slot, t_ns: int):
        """The one declaration covering ``t_ns`` (None: none or several)."""
        c = self.covering(slot, t_ns)
        return c[0] if len(c) == 1 else None

    def latest(self, slot, t_ns: int):
        """The declaration to read frame ``slot`` by at ``t_ns`` (a monitor's): the one covering
        it, else the one whose ended window covers it (deactivated since), else (none or
        several) the one that starts latest; None when nobody declared it."""
        decls = list(self.by_slot.get(slot, {}).values())
        # a reader behind the plant (the monitor, up to the acknowledgement window) may take a
        # deactivation before it reaches the handover's time: the ended window still names
        # the driver of the steps before it
        pool = ([d for d in decls if d.covers(t_ns)] or [d for d in decls if d.drove(t_ns)]
                or decls)
        return max(pool, key=lambda d: d.active_from_ns) if pool else None

    def next_edge(self, t_ns: int) -> int | None:
        """The first window edge of any declaration after ``t_ns`` (None: none): until then what
        :meth:`problem`, :meth:`driver` and :meth:`latest` say does not change."""
        edges = [e for ds in self.by_slot.values() for d in ds.values()
                 for e in (d.active_from_ns, d.active_until_ns) if e is not None and e > t_ns]
        return min(edges, default=None)

    def problem(self, slot, t_ns: int) -> str | None:
        """Why frame ``slot``'s voltages of the step stamped ``t_ns`` cannot be taken (None: they
        can): no declared controller covers it, or more than one does. A slot without any
        declaration has none."""
        decls = self.by_slot.get(slot)
        if not decls:
            return None
        c = [d for d in decls.values() if d.covers(t_ns)]
        if len(c) == 1:
            return None
        t = f"t = {t_ns * 1e-9:.6f} s"
        if not c:
            return (f"no declared controller answers {t} (declared: "
                    + "; ".join(d.window() for d in decls.values()) + ")")
        return (f"{len(c)} controllers declare {t}, a frame takes one: "
                + "; ".join(d.window() for d in c) + " (give the outgoing one active_until_s)")
