"""Step 0's readiness, read from the ROS graph: the part of the plant's
:class:`maglev_interfaces.lockstep.StepServer` that decides whether every participant it waits
for is there and matched before the first call (by participant name, not by counted
subscribers), and which acknowledging participants have gone (a process that ended)."""
from __future__ import annotations

import time

from maglev_interfaces import contract
from maglev_interfaces.qos import can_match
from maglev_interfaces.ros_node import COMPANION_SUFFIXES

#: step 0 waits until what the graph shows of the step's streams has not changed for this long
#: (wall s): one participant's endpoints are discovered one by one, and a subscription not yet
#: listed is one nobody waits for (a recorder missing a train's first steps of some frames).
#: It also covers the reader's side of a match, which the graph does not show: a writer that has
#: matched the recorder's reader can publish before that reader has matched it, and a volatile
#: reader then never gets those samples (0.3 s was too short once the frame nodes, being
#: lifecycle nodes, had five services more each: a recorder missed a frame's first 30 steps
#: under a loaded CI)
GRAPH_SETTLE_S = 1.0


def owner_name(node_name: str) -> str:
    """The participant a graph endpoint belongs to (a data-path companion node carries its
    main node's name plus a suffix)."""
    for suffix in COMPANION_SUFFIXES:
        if node_name.endswith(suffix):
            return node_name[: -len(suffix)]
    return node_name


class GraphReadiness:
    """What :class:`~maglev_interfaces.lockstep.StepServer` reads of the graph: mixed into it,
    using its ``io``, ``node``, ``frames``, ``sub_v``, ``v_topics``, ``gaps_topics``, ``cars``,
    ``ack_from`` and the co-hosted hands."""

    def _graph(self, query, topic) -> list | None:
        try:
            return query(self.io.resolve_topic_name(contract.local(topic)))
        except Exception as exc:  # noqa: BLE001 - counted and said, never read as "nobody there"
            self.graph_errors += 1
            self.node.get_logger().warning(f"graph query on {topic} failed: {type(exc).__name__}: {exc}",
                                           throttle_duration_sec=5.0)
            return None

    def _graph_names(self, query, topic) -> set | None:
        """The participants on ``topic``: each endpoint's node name, and the main node's name of
        a data-path companion (a participant named ``data_io`` is found as itself too)."""
        try:
            return {n for i in query(self.io.resolve_topic_name(contract.local(topic)))
                    for n in (i.node_name, owner_name(i.node_name))}
        except Exception as exc:  # noqa: BLE001 - counted and said, never read as "nobody there"
            self.graph_errors += 1
            self.node.get_logger().warning(f"graph query on {topic} failed: {type(exc).__name__}: {exc}",
                                           throttle_duration_sec=5.0)
            return None

    def participants_gone(self) -> list:
        """Acknowledging participants without a publisher on /maglev/progress (a process that
        ended). A graph query that fails says nothing is gone (and is counted)."""
        names = self._graph_names(self.io.get_publishers_info_by_topic, contract.PROGRESS)
        if names is None:
            return []
        return [a for a in self.ack_from if a not in names]

    def unready(self, step_publishers: dict) -> list:
        """What keeps step 0 from starting, in words (empty: ready). ``step_publishers``: topic ->
        publisher of every stream of a step. Ready when every frame has a voltage publisher and
        every named participant is on the graph (its acknowledgement publisher, its subscription
        of the gaps) and matched by each step publisher (and co-hosted voltage publisher) it
        subscribes to."""
        if self._cohost_poll is not None:
            self._cohost_poll(None)
        out = []
        # a dormant slot's publisher is its co-hosted controller's (answers_handed)
        missing = [j for j in self.frames if j in self.sub_v and self.sub_v[j].get_publisher_count() < 1]
        if missing:
            # the topics as resolved (namespace, remaps), as ros2 topic list shows them
            out.append("no voltage publisher on " + ", ".join(self.voltage_topic_name(j) for j in missing))
        if not self.ack_from:
            out += [f"no subscriber of {step_publishers[t].topic_name}" for t in self.gaps_topics
                    if self._answered_on_dds(t) and step_publishers[t].get_subscription_count() < 1]
            return out
        acking = self._graph_names(self.io.get_publishers_info_by_topic, contract.PROGRESS)
        if acking is None:
            return out + ["the graph could not be read"]
        absent = [a for a in self.ack_from if a not in acking]
        if absent:
            out.append(f"no acknowledgement publisher on {contract.PROGRESS} from " + ", ".join(absent))
        pubs = dict(step_publishers)
        if self._cohost_voltage_pubs is not None:
            pubs.update({self.v_topics[j]: p for j, p in self._cohost_voltage_pubs().items()})
        seen = [tuple(sorted(acking))]
        for topic, pub in pubs.items():
            infos = self._graph(self.io.get_subscriptions_info_by_topic, topic)
            if infos is None:
                return out + ["the graph could not be read"]
            seen.append((topic, pub.get_subscription_count(), tuple(sorted(i.node_name for i in infos))))
            subs = {n for i in infos for n in (i.node_name, owner_name(i.node_name))}
            named = [a for a in self.ack_from if a in subs]
            if topic in self.gaps_topics:
                not_there = [a for a in self.ack_from if a not in subs]
                if not_there:
                    out.append(f"{', '.join(not_there)} not subscribed to {topic}")
            # every subscription the graph lists that can match this publisher (a reader asking
            # for a durability the publisher does not offer never will) must have matched it:
            # then no named participant is still waiting to, whoever else listens
            compatible = [i for i in infos if can_match(pub.qos_profile, i.qos_profile)]
            answerer = topic in self._subscribed_v_topics() or (topic in self.gaps_topics
                                                           and self._answered_on_dds(topic))
            need = max(len(compatible), len(named) + (1 if answerer else 0))
            have = pub.get_subscription_count()
            if have < need:
                out.append(f"{topic}: {have} matched subscriptions, expected {need} "
                           f"({', '.join(named) or 'an answering participant'})")
        now = time.monotonic()
        if self._graph_seen is None or self._graph_seen[0] != seen:
            self._graph_seen = (seen, now)
        if not out and now - self._graph_seen[1] < GRAPH_SETTLE_S:
            out.append(f"the graph of the step's streams changed {now - self._graph_seen[1]:.2f} s ago "
                       f"(waiting {GRAPH_SETTLE_S:g} s for it to settle)")
        return out

    def _subscribed_v_topics(self) -> set:
        """The voltage topics this server subscribes to (a dormant slot's: not)."""
        return {self.v_topics[j] for j in self.sub_v}

    def _answered_on_dds(self, gaps_topic) -> bool:
        """Whether a frame of that car reads its gaps from DDS: one not co-hosted, or every one
        when the co-hosted controllers are not handed the gaps."""
        if self._cohost_gaps is None:
            return True
        car = self.cars[self.gaps_topics.index(gaps_topic)]
        cohosted = set(self._cohost_voltage_pubs()) if self._cohost_voltage_pubs is not None else set()
        mine = self.frames if car == 0 else [s for s in self.frames if s[0] == car]
        return any(s not in cohosted for s in mine)
