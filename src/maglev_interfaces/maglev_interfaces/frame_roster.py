"""The plant's view of who drives each frame: the controllers' latched declarations on
``/maglev/frame{j}/gains`` (of a train ``/maglev/car{i}/frame{j}/gains``), read into a
:class:`maglev_interfaces.handover.Roster`, checked at every step (:meth:`FrameRoster.problems`)
and the handovers it saw (:attr:`FrameRoster.handovers`)."""
from __future__ import annotations

import time

from maglev_interfaces import contract
from maglev_interfaces.handover import DeclarationError, Roster, parse_declaration, slot_name
from maglev_interfaces.qos import qos_for
from maglev_interfaces.wait import take_all

#: how long a frame's roster may show a problem before the graph is asked which declaring nodes
#: are gone (a controller process that ended leaves its latched declaration behind)
FORGET_AFTER_S = 0.5


class FrameRoster:
    """Reads every slot's declarations on the companion node ``io``.

    ``slots``: slot -> its gains topic (contract name); ``run``: this run's identity (a
    declaration of another run is ignored and counted); ``rejects``: the node's counter."""

    def __init__(self, io, slots: dict, run: str, rejects, logger=None):
        from std_msgs.msg import String
        self._String = String
        self.io, self.run, self.rejects, self.logger = io, run, rejects, logger
        self.topics = dict(slots)
        self.subs = {s: io.create_subscription(String, contract.local(t), lambda m: None,
                                               qos_for(t, "reader", depth=contract.QOS_DEPTH))
                     for s, t in self.topics.items()}
        self.roster = Roster()
        self.handovers = []          # {"t_s", "slot", "from", "to"}: a frame's driver changed
        self._driver = {}            # slot -> node driving it at the last step checked
        self._dirty = True           # a declaration came in since the last check
        self._next_edge = 0          # the next window edge after the last check (ns)
        self._problem_since = None
        self.version = 0             # counts the declarations that changed a slot's roster

    @property
    def subscriptions(self) -> list:
        return list(self.subs.values())

    def take(self) -> bool:
        """Take the declarations waiting; True when one changed a slot's roster."""
        changed = False
        for slot, sub in self.subs.items():
            for m in take_all(sub, self._String):
                try:
                    d = parse_declaration(m.data)
                except DeclarationError as exc:
                    self.rejects.reject(self.topics[slot], "malformed declaration", str(exc))
                    continue
                if d.run not in ("", self.run):
                    self.rejects.ignore(self.topics[slot], "another run")
                    continue
                if not d.node:
                    continue        # an anonymous declaration cannot be told from another
                changed |= self.roster.add(slot, d)
        if changed:
            self._dirty = True
            self.version += 1
        return changed

    def problems(self, t_ns: int) -> list:
        """What keeps the step stamped ``t_ns`` from taking its voltages: per slot, none or
        several declared controllers covering it (empty: every frame has its one driver or no
        declarations at all). Cheap when nothing changed: the rosters are looked at again only
        after a declaration or at the next edge of a declared window."""
        self.take()
        if not self._dirty and t_ns < self._next_edge:
            return []
        out = []
        for slot in self.topics:
            why = self.roster.problem(slot, t_ns)
            if why:
                out.append(f"{self.topics[slot]}: {why}")
                continue
            d = self.roster.driver(slot, t_ns)
            node = None if d is None else d.node
            if node != self._driver.get(slot, node):
                self.handovers.append({"t_s": t_ns * 1e-9, "slot": slot, "from": self._driver.get(slot),
                                       "to": node})
                if self.logger is not None:
                    self.logger.info(f"{self.topics[slot]}: {self._driver.get(slot)} hands over to {node} "
                                     f"at t = {t_ns * 1e-9:.6f} s")
            self._driver[slot] = node
        if out:
            self._forget_gone(out)
            return out
        self._problem_since = None
        self._dirty = False
        edge = self.roster.next_edge(t_ns)
        self._next_edge = 1 << 62 if edge is None else edge
        return []

    def _forget_gone(self, out):
        """After FORGET_AFTER_S of problems, drop the declarations of nodes that no longer
        publish on their gains topic (an ended process)."""
        now = time.monotonic()
        if self._problem_since is None:
            self._problem_since = now
            return
        if now - self._problem_since < FORGET_AFTER_S:
            return
        self._problem_since = now
        for slot, topic in self.topics.items():
            try:
                infos = self.io.get_publishers_info_by_topic(self.subs[slot].topic_name)
            except Exception:  # noqa: BLE001 - the graph cannot be read now: ask again later
                return
            alive = {(i.node_namespace.rstrip("/") + "/" + i.node_name) for i in infos}
            gone = self.roster.forget(slot, alive)
            if gone:
                self._dirty = True
                if self.logger is not None:
                    self.logger.warning(f"{topic}: {', '.join(gone)} left the graph; its declaration is dropped")

    def declarers(self, slot) -> list:
        """The nodes whose declarations of ``slot`` are held (whatever their windows)."""
        return list(self.roster.by_slot.get(slot, {}))

    def drivers(self) -> dict:
        """Slot -> the node that drove it at the last step checked (None: undeclared)."""
        return dict(self._driver)

    def account(self) -> dict:
        """What a run's history says of it: ``frame_drivers`` (frame -> the node that drove it
        at the end) and ``handovers`` (each change), frames named ``frame2`` (a train's
        ``car1/frame2``)."""
        return {"frame_drivers": {slot_name(k): v for k, v in self._driver.items()},
                "handovers": [{**h, "slot": slot_name(h["slot"])} for h in self.handovers]}
