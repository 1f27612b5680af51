"""The plant's watch of its domain: who else publishes on the topics only this run's plant
publishes (another plant, another clock: a replay, a second run, a tool). Before step 0 the
plant refuses to start beside one (:class:`~maglev_sim.plant_node.NeighbourError`); during the
run it names each new one (their messages carry another run's identity and are ignored)."""
from __future__ import annotations

import time

from maglev_interfaces import contract
from maglev_interfaces.ros_node import ros_domain

#: the topics only this run's plant publishes
OWN_TOPICS = (contract.CLOCK, contract.GAPS, contract.CURRENTS, contract.LOOP, contract.GUIDEWAY,
              contract.CAR_BODY)


class NeighbourWatch:
    """``node``: the plant (its name, its logger); ``io``: the node whose graph is asked;
    ``cars``: the run's cars (contract.cars_of); ``publishes``: the optional streams this plant
    does publish (GUIDEWAY, CAR_BODY); ``on_graph_error``: called when the graph cannot be read."""

    def __init__(self, node, io, cars, publishes=(), on_graph_error=None, period_s: float = 1.0):
        self.node, self.io, self.cars = node, io, cars
        self.period = max(period_s, 1.0)
        self.on_graph_error = on_graph_error or (lambda: None)
        self.mine = {contract.CLOCK, contract.LOOP, *publishes}
        self.mine |= {contract.car_topic(t, i) for t in (contract.GAPS, contract.CURRENTS) for i in cars}
        own = [t for t in OWN_TOPICS if t not in (contract.GAPS, contract.CURRENTS)]
        own[1:1] = [contract.car_topic(t, i) for i in cars for t in (contract.GAPS, contract.CURRENTS)]
        self.topics = own
        self.found = {}            # topic -> nodes of another run publishing on this run's topics
        self._next = 0.0

    def foreign_publishers(self) -> dict:
        """Topic -> the nodes other than this plant that publish on a topic only the plant
        publishes."""
        me = (self.node.get_namespace(), self.node.get_name())
        out = {}
        for topic in self.topics:
            try:
                infos = self.io.get_publishers_info_by_topic(self.io.resolve_topic_name(contract.local(topic)))
            except Exception:  # noqa: BLE001 - counted by the server's queries; never fatal here
                self.on_graph_error()
                continue
            # this plant has one publisher on each topic it publishes; any other endpoint is
            # someone else's (another plant of the same name too: names are not unique on a domain)
            others = list(infos)
            if topic in self.mine:
                for n, i in enumerate(others):
                    if (i.node_namespace, i.node_name) == me:
                        del others[n]
                        break
            if others:
                out[topic] = sorted({(i.node_namespace.rstrip("/") + "/" + i.node_name) for i in others})
        return out

    def watch(self):
        """At most once a period: name each new publisher of another run on this run's topics."""
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.period
        for topic, nodes in self.foreign_publishers().items():
            new = [n for n in nodes if n not in self.found.get(topic, [])]
            if new:
                self.found[topic] = sorted(set(self.found.get(topic, [])) | set(new))
                self.node.get_logger().warning(f"another publisher on {topic}: {', '.join(new)} "
                                               f"({ros_domain()}); its messages are not this run's and are ignored")
