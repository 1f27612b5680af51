"""The lock-step protocol: how the plant and the other nodes take step k together.

One module for both sides (``docs/interfaces.md`` describes the protocol from it):

**The step server** (:class:`StepServer`, the plant). Step k at t_k = k T:

1. *window*: the plant holds step k until every acknowledging participant (``ack_from``: node
   names, e.g. ``maglev_recorder``, ``maglev_monitor``) has acknowledged t_(k - W) on
   ``/maglev/progress`` (W = ``ack_window_steps``), and until its own inputs for t_k are there;
2. *call*: it publishes the gaps stamped t_k (then ``/clock`` and the rest of the step);
3. *answers*: it waits (``voltage_timeout_s``) for every frame's voltages stamped t_k; when the
   step is not complete after ``stall_republish_s`` it says the gaps again (an answering
   participant answers a stamp it has answered before with the same voltages, without
   advancing its law: :class:`AnswerStamps`); an answer stamped before t_k is stale, one ahead
   of it unknown: both are rejected and counted, a late second answer to a re-published step is
   counted apart;
4. at the end it gives the acknowledging participants the time to acknowledge the last step.

Readiness is by participant name, not by counted subscribers: before step 0 every frame has a
voltage publisher, and every named participant is on the graph (its acknowledgement publisher
and its subscription of the gaps) and matched by every step publisher it subscribes to
(:mod:`maglev_interfaces.step_readiness`).

**The participants.** *Answering* ones (the frame controllers: :class:`AnswerStamps`) answer each
gaps stamp once; *acknowledging* ones (the recorder, the monitor, a logger of yours:
:class:`Acknowledger`) say what they have fully taken; the *leading* one (aero: :class:`Lead`)
publishes its stamped samples ahead of ``/clock``. The run-wide facts of the loop (control rate,
delay, vehicle file, model) are the plant's: it declares them, latched, on ``/maglev/loop``
(:class:`LoopDeclaration`), and every other node learns them from there.
"""
from __future__ import annotations

import collections
import math
import time

import numpy as np

from maglev_core.errors import MaglevError
from maglev_interfaces import cdr, contract, identity
from maglev_interfaces.codecs import JointStateCodec
from maglev_interfaces.qos import qos_for
from maglev_interfaces.wait import WaitLoop, take_raw

#: :meth:`StepServer.hand_over` outside :meth:`StepServer.serve_cohosted`: not taken there
_NOT_SERVING = object()
#: the queued DDS copies of handed-over answers are taken (and dropped) every this many calls
#: (a frame whose answer was not handed over is taken from at every call)
COPY_DRAIN_STEPS = 16

#: the protocol's constants live with the topic contract (no ROS import), so that the nodes'
#: parameter tables can name them: the default window and the aero lead
ACK_WINDOW_STEPS = contract.ACK_WINDOW_STEPS
AERO_LEAD_PERIODS = contract.AERO_LEAD_PERIODS
#: the plant may run this far ahead of the wall clock before it sleeps (s)
PACE_SLACK_S = 0.005
#: a wait for the participants (their acknowledgements, an input) longer than this (wall s) is a
#: pause (SIGSTOP, a stalled disk): the paced loop goes on from its end. A shorter one is lag like
#: a slow step's, made up after it (a consumer's burst of work must not cost the run its pace)
PACE_PAUSE_S = 0.25


class StepTimeout(MaglevError, RuntimeError):
    """A participant did not answer or acknowledge in time (the message names it)."""


# step 0's readiness from the graph (StepServer's part), importable from here as before
from maglev_interfaces.step_readiness import GRAPH_SETTLE_S, GraphReadiness, owner_name  # noqa: E402,F401
# the loop declaration and the participants' side, importable from here as before
from maglev_interfaces.loop_declaration import LoopDeclaration, LoopListener, loop_publisher, publish_loop  # noqa: E402,F401
from maglev_interfaces.participants import Acknowledger, AnswerStamps, Lead  # noqa: E402,F401


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived (:attr:`StepServer.stop` says so): the run ends between two
    steps, never in the middle of one."""


class RecentStamps:
    """The last ``maxlen`` stamps added (a set with bounded memory), and how many in all.

    The plant keeps the stamps of steps it published twice so that a late second answer
    is not counted as an error; only recent ones can still be answered.
    """

    def __init__(self, maxlen: int = 1000, keep_first: int = 200):
        from collections import deque
        self._order = deque()
        self._set = set()
        self.maxlen = int(maxlen)
        self.first = []               # the first ``keep_first`` stamps, for the metadata
        self._keep_first = int(keep_first)
        self.count = 0

    def add(self, x):
        if x in self._set:
            return
        self.count += 1
        if len(self.first) < self._keep_first:
            self.first.append(x)
        self._set.add(x)
        self._order.append(x)
        if len(self._order) > self.maxlen:
            self._set.discard(self._order.popleft())

    def __contains__(self, x):
        return x in self._set

    def __len__(self):
        return self.count

    def __iter__(self):
        return iter(self.first)


def _all_finite(v) -> bool:
    """Whether every value of ``v`` is finite: a finite v . v says so at once (a NaN or an
    infinity makes it NaN or infinite); else, or when v is no array, each value is looked at
    (a finite v whose square overflows is still finite)."""
    try:
        if math.isfinite(v.dot(v)):
            return True
    except (AttributeError, TypeError, ValueError):
        pass
    return all(map(math.isfinite, v))


class StepServer(GraphReadiness):
    """The plant's side of the protocol, over its data-path node ``io``.

    Parameters
    ----------
    node : the plant node (logger, graph of the main node)
    io : its data-path companion node (subscriptions taken by this server's wait loop)
    pub_gaps : the publisher of the step's call (``/maglev/gaps``); of a train, one per car
        (``/maglev/car{i}/gaps``, a list in car order)
    rate_hz : the step rate
    ack_from : names of the acknowledging participants
    ack_window : W, steps
    stall_s, voltage_timeout_s, startup_timeout_s : wall-clock times (s)
    rejects : the node's reject counter
    extra_subscriptions : the plant's own inputs, served by the same wait set
    n_cars : 1 (the lone car, the one-car topics) or the train's N: every frame of every car
        answers (``/maglev/car{i}/frame{j}/voltage``)

    A step's answers are keyed by *slot*: frame j for the lone car, (car i, frame j) of a train;
    slot s holds the 4 voltages at :attr:`offset` [s] of the step's 16 N.
    """

    def __init__(self, node, io, pub_gaps, rate_hz: float, ack_from, ack_window: int,
                 stall_s: float, voltage_timeout_s: float, startup_timeout_s: float, rejects,
                 extra_subscriptions=(), run: str = "", n_cars: int = contract.ONE_CAR):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Header
        self._JointState, self._Header = JointState, Header
        self.node, self.io = node, io
        self.pub_gaps = list(pub_gaps) if isinstance(pub_gaps, (list, tuple)) else [pub_gaps]
        self.cars = contract.cars_of(n_cars)
        self.gaps_topics = [contract.car_topic(contract.GAPS, i) for i in self.cars]
        if len(self.pub_gaps) != len(self.cars):
            raise ValueError(f"{len(self.pub_gaps)} gaps publishers for {len(self.cars)} cars")
        self.T_ns = int(round(1e9 / rate_hz))
        self.ack_from = list(ack_from)
        self.ack_window = int(ack_window)
        self.stall_s = float(stall_s)
        self.voltage_timeout = float(voltage_timeout_s)
        self.startup_timeout = float(startup_timeout_s)
        self.rejects = rejects
        nf = contract.N_FRAMES
        #: the answering slots: frame j (the lone car) or (car i, frame j)
        self.frames = ([j for j in range(1, nf + 1)] if n_cars == 1
                       else [(i, j) for i in self.cars for j in range(1, nf + 1)])
        frame_of = (lambda s: s) if n_cars == 1 else (lambda s: s[1])   # noqa: E731
        car_of = (lambda s: 0) if n_cars == 1 else (lambda s: s[0])     # noqa: E731
        self.offset = {s: contract.MAGNETS_PER_FRAME * ((max(car_of(s), 1) - 1) * nf + frame_of(s) - 1)
                       for s in self.frames}
        self.frame_names = {s: contract.frame_magnet_names(frame_of(s)) for s in self.frames}
        self.frame_index = {s: {n: i for i, n in enumerate(v)} for s, v in self.frame_names.items()}
        self.v_topics = {s: contract.car_topic(contract.voltage_topic(frame_of(s)), car_of(s))
                         for s in self.frames}
        self.sub_v = {j: io.create_subscription(JointState, contract.local(self.v_topics[j]), lambda m: None,
                                                qos_for(self.v_topics[j], "lockstep"), raw=True)
                      for j in self.frames}
        self.sub_progress = io.create_subscription(Header, contract.local(contract.PROGRESS), lambda m: None,
                                                   qos_for(contract.PROGRESS, "lockstep"))
        # who drives each frame: the controllers' declared windows (maglev_interfaces.handover)
        from maglev_interfaces.frame_roster import FrameRoster
        self.roster = FrameRoster(io, {s: contract.car_topic(contract.gains_topic(frame_of(s)), car_of(s))
                                       for s in self.frames}, run, rejects, node.get_logger())
        self.run = run
        self.c_volt = {j: JointStateCodec(self.frame_names[j], fields=("effort",), frame_id=run)
                       for j in self.frames}
        self._ptr = {j: s.handle.pointer for j, s in self.sub_v.items()}
        self._extra = list(extra_subscriptions)
        self._roster_ptrs = {s.handle.pointer for s in self.roster.subscriptions}
        self._input_ptrs = {s.handle.pointer for s in self._extra} | {self.sub_progress.handle.pointer}
        self._cohost_poll = None
        self._cohost_voltage_pubs = None
        self._cohost_gaps = None   # the co-hosted data path's hand for each step's gaps, or None
        self._gaps_values = None   # of the step called: each car's (gaps, gap rates) as published
        # answers handed over by co-hosted controllers whose DDS copy has not been taken yet
        # (a few: the copy comes within the same step; bounded should one never come)
        self._handed = {j: collections.deque(maxlen=4 * COPY_DRAIN_STEPS) for j in self.frames}
        #: slots whose every answer is handed over by the one co-hosted controller declared for
        #: them (:meth:`answers_handed`): no DDS subscription of their voltages here (DDS would
        #: deliver each answer twice in this process: ~12 us a write); slot -> that node's name
        self._dormant = {}
        #: of a dormant slot, the answers handed over but not taken at once (judged by
        #: :meth:`take_answers` as the subscription's would be)
        self._inbox = {j: collections.deque() for j in self.frames}
        self._cohost_subs = []
        self._roster_seen = None
        self._serving_ns = _NOT_SERVING
        self._copies_due = 0
        self.loop = WaitLoop(io, self._subscriptions())
        self.voltages = np.zeros(len(self.frames) * contract.MAGNETS_PER_FRAME)
        self.got = {}
        self.acked = {}            # participant -> last acknowledged sim time (ns)
        self.published_ns = -1     # the last step called
        self.stale_acks = 0        # acknowledgements of steps not called (another run's)
        self.republished = RecentStamps()
        self.republish_count = 0   # every call said again
        self.late_duplicates = 0
        self.ack_wait_s = 0.0
        self.ack_waits = []        # the first waits longer than PACE_SLACK_S: (sim t, wall s, waited for)
        self.graph_errors = 0
        self._graph_seen = None    # (what the graph showed of the step's streams, since when)
        self._gaps_bytes = None
        self.on_inputs = None      # the plant's drain of its own inputs (called with progress)
        self.stop = lambda: False  # whether the run is to end (ros_node.stop_requested)

    def _subscriptions(self, cohosted=()):
        return (list(self.sub_v.values()) + [self.sub_progress] + self.roster.subscriptions
                + self._extra + list(cohosted))

    def cohost(self, subscriptions, poll, voltage_publishers=None, hand_gaps=None):
        """Serve other nodes' data path from this loop, in this thread (ROS 2 composition):
        ``poll(ready)`` takes what waits on ``subscriptions`` and answers without waiting; it is
        called right after each call and after every wake-up of the wait set. DDS hands a message
        to a subscriber of the same process inside ``publish``, so a step's gaps and voltages pass
        without waking another thread. ``voltage_publishers()`` -> {frame j: its publisher}
        (readiness: a named participant that subscribes to a frame's voltages is matched; keyed
        by slot, :attr:`frames`). ``hand_gaps(t_ns, values)``: the co-hosted controllers take
        each step's gaps from the loop's hand rather than from a subscription (``values``: each
        car's (gaps, gap rates) as published, car order), once per call."""
        self._cohost_subs = list(subscriptions)
        self._rebuild_loop()
        self._cohost_poll = poll
        self._cohost_voltage_pubs = voltage_publishers
        self._cohost_gaps = hand_gaps

    def answers_handed(self, nodes: dict):
        """The co-hosted controllers hand every answer over (:meth:`hand_over`): ``nodes`` slot ->
        the fully qualified name of the one that answers it. Their slots keep no subscription of
        their voltages while only that node has declared them (:class:`FrameRoster`); a
        declaration of any other node (a frame handed over to an outside controller) brings the
        subscription back at once, before its window opens (and should its first answers come
        before the match, the stall's call said again gets them)."""
        for slot, name in nodes.items():
            if slot in self.sub_v and slot not in self._dormant:
                self._dormant[slot] = name
                sub = self.sub_v.pop(slot)
                self._ptr.pop(slot, None)
                self._handed[slot].clear()
                self.io.destroy_subscription(sub)
        self._wake_declared(rebuild=False)
        self._rebuild_loop()

    def _rebuild_loop(self):
        self.loop.destroy()
        self.loop = WaitLoop(self.io, self._subscriptions(self._cohost_subs))

    def _wake_declared(self, rebuild=True):
        """A dormant slot declared by another node than its co-hosted one gets its voltage
        subscription back (the handover's outside controller answers on DDS)."""
        self._roster_seen = self.roster.version
        woke = []
        for slot, name in list(self._dormant.items()):
            if any(n != name for n in self.roster.declarers(slot)):
                del self._dormant[slot]
                self.sub_v[slot] = self.io.create_subscription(
                    self._JointState, contract.local(self.v_topics[slot]), lambda m: None,
                    qos_for(self.v_topics[slot], "lockstep"), raw=True)
                self._ptr[slot] = self.sub_v[slot].handle.pointer
                woke.append(slot)
        if woke and rebuild:
            self._rebuild_loop()
        return woke

    def voltage_topic_name(self, slot) -> str:
        """Slot's voltage topic as resolved (namespace, remaps), as ros2 topic list shows it."""
        sub = self.sub_v.get(slot)
        if sub is not None:
            return sub.topic_name
        return self.io.resolve_topic_name(contract.local(self.v_topics[slot]))

    def hand_over(self, slot, ns: int, raw, effort) -> bool:
        """A co-hosted controller's answer, handed to this loop as it is published (ROS 2's
        intra-process shortcut: the 16 voltages without a take and a decode). Taken as
        :meth:`take_answers` would take it (this run's, finite, stamped the step being served);
        its DDS copy is then dropped unread when it comes. False: not taken here (its copy, or of
        a slot with no subscription here the answer itself, is judged as any message, and
        counted if refused)."""
        if self._take_handed(slot, ns, raw, effort):
            return True
        if slot in self._dormant:
            self._inbox[slot].append(raw)     # no DDS copy comes: judged as one would be
        return False

    def hand_over_many(self, slots, ns: int, raws, efforts, values=None):
        """:meth:`hand_over` of several answers to the stamp ``ns`` at once (a car's frames
        answered in one pass): each slot's answer taken exactly as :meth:`hand_over` takes it,
        its finiteness looked at once over ``values`` (every effort, one array); any answer
        that is not simply taken (not finite, not the step served, not this run's, older than
        the latest taken) goes through :meth:`hand_over` itself."""
        stamp_ns = self._serving_ns
        if (stamp_ns is _NOT_SERVING or (stamp_ns is not None and ns != stamp_ns)
                or not _all_finite(np.concatenate(efforts) if values is None else values)):
            for slot, raw, effort in zip(slots, raws, efforts):
                self.hand_over(slot, ns, raw, effort)
            return
        c_volt, got, offset, dormant, handed = self.c_volt, self.got, self.offset, self._dormant, self._handed
        m = contract.MAGNETS_PER_FRAME
        for slot, raw, effort in zip(slots, raws, efforts):
            codec = c_volt.get(slot)
            if codec is None or not codec.frame_ok(raw) or (stamp_ns is None and got.get(slot, ns) > ns):
                self.hand_over(slot, ns, raw, effort)
                continue
            o = offset[slot]
            self.voltages[o:o + m] = effort
            got[slot] = ns
            if slot not in dormant:
                handed[slot].append(raw)

    def _take_handed(self, slot, ns, raw, effort) -> bool:
        stamp_ns = self._serving_ns
        codec = self.c_volt.get(slot)
        if stamp_ns is _NOT_SERVING or codec is None or not codec.frame_ok(raw):
            return False
        if not _all_finite(effort):
            return False
        if stamp_ns is not None:
            if ns != stamp_ns:
                return False
        else:
            last = self.got.get(slot)
            if last is not None and ns < last:
                return False
        o = self.offset[slot]
        self.voltages[o:o + contract.MAGNETS_PER_FRAME] = effort
        self.got[slot] = ns
        if slot not in self._dormant:
            self._handed[slot].append(raw)    # its DDS copy comes to this process's subscription
        return True

    # ---- acknowledgements ---------------------------------------------------
    def take_progress(self):
        for raw in take_raw(self.sub_progress, self._Header):
            try:        # (the CDR read at once: no message object for each of ~300 a second)
                ns, frame_id = cdr.parse_header(cdr.Cursor(raw))
            except cdr.CdrError as exc:
                self.rejects.reject(contract.PROGRESS, "malformed message", str(exc))
                continue
            if not frame_id:
                continue
            name, run = identity.parse_ack_frame(frame_id)
            if run != self.run:
                self.rejects.ignore(contract.PROGRESS, "another run", f"{frame_id!r}")
                continue
            if ns > self.published_ns:        # not a step of this run (one still closing)
                self.stale_acks += 1
                continue
            if ns > self.acked.get(name, -1):
                self.acked[name] = ns

    def window_open(self, k: int) -> bool:
        if not self.ack_from or k < self.ack_window:
            return True
        need = (k - self.ack_window) * self.T_ns
        return all(self.acked.get(a, -1) >= need for a in self.ack_from)

    def _behind(self, need_ns: int) -> list:
        """The acknowledging participants that have not acknowledged ``need_ns`` yet."""
        return [a for a in self.ack_from if self.acked.get(a, -1) < need_ns]

    def wait_window(self, k: int, inputs_ready, limit_s: float, pace=None):
        """Before step k: the acknowledgements of step k - W, and ``inputs_ready()`` (the plant's
        own inputs for t_k; its drain is :attr:`on_inputs`). A participant gone ends the run
        (:class:`StepTimeout`); so do inputs missing for ``limit_s``."""
        t_ns = k * self.T_ns
        if inputs_ready() and self.window_open(k):
            return 0.0
        self.drain_inputs()
        ok_in, ok_ack = inputs_ready(), self.window_open(k)
        if ok_in and ok_ack:
            return 0.0
        t0 = time.monotonic()
        need = (k - self.ack_window) * self.T_ns
        # who the step waits for (the summary's ack_waits): the consumers behind the window, the input
        waited_for = ([] if ok_ack else self._behind(need)) + ([] if ok_in else [contract.AERO])
        next_check = t0 + 0.5
        warned = False
        while True:
            self.drain_inputs()
            ok_in, ok_ack = inputs_ready(), self.window_open(k)
            if ok_in and ok_ack:
                break
            if self.stop():
                raise Interrupted
            now = time.monotonic()
            if not ok_in and now - t0 > limit_s:
                raise StepTimeout(f"no {contract.AERO} sample stamped at or after t = {t_ns * 1e-9:.3f} s "
                                  f"within {limit_s:g} s (step {k}; the aero node publishes them ahead of "
                                  f"/clock)")
            if now >= next_check:
                next_check = now + 0.5
                gone = [a for a in self.participants_gone() if self.acked.get(a, -1) < need]
                if gone:
                    raise StepTimeout(f"acknowledging consumer gone: {', '.join(gone)} no longer "
                                      f"publishes on {contract.PROGRESS} (step {k}, t = {t_ns * 1e-9:.3f} s)")
                if not warned and now - t0 > 1.0 and not ok_ack:
                    warned = True
                    late = self._behind(need)
                    self.node.get_logger().warning(f"step {k} waits for {', '.join(late)} to acknowledge "
                                                   f"t = {need * 1e-9:.3f} s on {contract.PROGRESS}")
            self.loop.wait(0.05)
        waited = time.monotonic() - t0
        self.ack_wait_s += waited
        if waited > PACE_SLACK_S and len(self.ack_waits) < 20:
            self.ack_waits.append((round(t_ns * 1e-9, 6), round(waited, 4), waited_for))
        return waited

    def final_acks(self, t_ns: int, limit_s: float = 10.0):
        """At the end: give the acknowledging participants the time to acknowledge the last step
        (at most ``limit_s``), so what they recorded is complete when the run ends."""
        t0 = time.monotonic()
        while self.ack_from and time.monotonic() - t0 < limit_s and not self.stop():
            self.drain_inputs()
            late = [a for a in self.ack_from if self.acked.get(a, -1) < t_ns]
            if not late or all(a in self.participants_gone() for a in late):
                return
            self.loop.wait(0.05)

    def drain_inputs(self):
        """Take the acknowledgements and (:attr:`on_inputs`) the plant's own inputs waiting."""
        self.take_progress()
        if self.on_inputs is not None:
            self.on_inputs()

    # ---- a step -------------------------------------------------------------
    def call(self, t_ns: int, gaps_bytes, new_step: bool = True, values=None):
        """Publish the step's gaps (first: the answering participants start at once; of a train,
        a list of each car's in car order). With ``new_step`` the answers of the last step are
        forgotten first (lock-step); free-run keeps the latest of each frame. ``values``: each
        car's (gaps, gap rates) the messages carry, handed to co-hosted controllers that take
        them so (:meth:`cohost`; required then)."""
        self._gaps_bytes = [gaps_bytes] if isinstance(gaps_bytes, (bytes, bytearray, memoryview)) else gaps_bytes
        if new_step:
            self.got = {}
        self._say_gaps()
        if self._cohost_gaps is not None:
            if values is None or len(values) != len(self._gaps_bytes):
                raise ValueError("the co-hosted controllers take their gaps from the call: give "
                                 "each car's (gaps, gap rates)")
            # handed once: unlike a DDS sample it cannot be lost (a stall says it again on DDS
            # for the other participants only)
            self._cohost_gaps(t_ns, values)
        self.published_ns = max(self.published_ns, t_ns)

    def _say_gaps(self):
        for pub, raw in zip(self.pub_gaps, self._gaps_bytes):
            pub.publish(raw)

    def serve_cohosted(self, t_ns=None, ready=None):
        """Let co-hosted participants answer what waits for them, and take their answers (handed
        over as they publish them, :meth:`hand_over`; any other's from its subscription)."""
        if self._cohost_poll is not None:
            self._serving_ns = t_ns
            try:
                self._cohost_poll(ready)
            finally:
                self._serving_ns = _NOT_SERVING
            # the subscriptions of frames whose answer was handed over hold only its copies:
            # drained every COPY_DRAIN_STEPS calls (well within their queue's depth)
            self._copies_due -= 1
            if self._copies_due <= 0:
                self._copies_due = COPY_DRAIN_STEPS
                self.take_answers(t_ns)
            else:
                self.take_answers(t_ns, handed_skip=True)

    def collect(self, k: int, t_ns: int) -> np.ndarray:
        """Wait for every frame's voltages stamped t_k (the call said again on a stall) and
        return the 16 voltages; :class:`StepTimeout` names the frames that did not answer.
        Step 0 may also wait for late discovery (up to the start-up timeout)."""
        if self._cohost_poll is not None:
            self.serve_cohosted(t_ns)
        now = time.monotonic()
        deadline = now + (self.voltage_timeout if k > 0 else max(self.voltage_timeout, self.startup_timeout))
        stall = now + self.stall_s
        n = len(self.frames)
        problems = []
        while True:
            if len(self.got) >= n:
                # every frame answered: from the one controller each declares for t_k?
                problems = self.roster.problems(t_ns)
                if self._dormant and self.roster.version != self._roster_seen:
                    self._wake_declared()
                if not problems:
                    break
            if self.stop():
                raise Interrupted
            now = time.monotonic()
            if now >= stall:
                # discovery can match before the first sample gets through: say it again (the
                # stamp makes the participants answer the same step, idempotently)
                self._say_gaps()
                if t_ns not in self.republished:
                    # said once per stalled step (a run stalls rarely; a link down stalls it long)
                    late = [self.voltage_topic_name(j) for j in self.frames if j not in self.got]
                    self.node.get_logger().warning(f"step {k} (t = {t_ns * 1e-9:.3f} s) said again: no answer "
                                                   f"yet on {', '.join(late) or 'none (a declaration)'}")
                self.republished.add(t_ns)
                self.republish_count += 1
                stall = now + self.stall_s
                if self._cohost_poll is not None:
                    self.serve_cohosted(t_ns)
                    continue
            remaining = deadline - now
            if remaining <= 0:
                missing = [self.voltage_topic_name(j) for j in self.frames if j not in self.got]
                if not missing and problems:
                    raise StepTimeout(f"no single controller for step {k} (t = {t_ns * 1e-9:.3f} s) "
                                      f"within {self.voltage_timeout:g} s: " + "; ".join(problems))
                raise StepTimeout(f"no voltage for step {k} (t = {t_ns * 1e-9:.3f} s) within "
                                  f"{self.voltage_timeout:g} s on {', '.join(missing)}"
                                  + ("; " + "; ".join(problems) if problems else ""))
            ready = self.loop.wait(min(remaining, max(stall - now, 0.001)))
            if not ready:
                continue
            if self._cohost_poll is not None:
                self.serve_cohosted(t_ns, ready)
            else:
                self.take_answers(t_ns, ready)
            if not ready.isdisjoint(self._input_ptrs):
                self.drain_inputs()
            if self._dormant and not ready.isdisjoint(self._roster_ptrs):
                # a declaration while the step waits: another node's for a dormant slot brings
                # its subscription back before that node's answers are looked for
                self.roster.take()
                if self.roster.version != self._roster_seen:
                    self._wake_declared()
        return self.voltages

    def take_answers(self, stamp_ns=None, ready=None, handed_skip=False):
        """Take the voltages waiting; with ``stamp_ns`` only answers to that step count (free-run:
        None, the latest good voltages of each frame are held). ``handed_skip``: leave the
        frames whose answer to ``stamp_ns`` was handed over (their queue holds its copies)."""
        for j in self.frames:
            sub, inbox = self.sub_v.get(j), self._inbox[j]
            if sub is None or (ready is not None and self._ptr[j] not in ready) or (
                    handed_skip and self._handed[j] and self.got.get(j) == stamp_ns):
                if not inbox:
                    continue
                new = []
            else:
                new = take_raw(sub, self._JointState)
            if inbox:
                new = list(inbox) + new
                inbox.clear()
            topic, codec = self.v_topics[j], self.c_volt[j]
            handed = self._handed[j]
            for raw in new:
                if handed and raw in handed:
                    handed.remove(raw)        # the copy of an answer handed over: taken already
                    continue
                if not codec.frame_ok(raw):
                    self.rejects.ignore(topic, "another run")
                    continue
                ns, vals, why = codec.decode(raw, index=self.frame_index[j])
                if why:
                    self.rejects.reject(topic, why.split(":")[0], why)
                    continue
                if stamp_ns is not None:
                    if ns < stamp_ns and ns in self.republished:
                        self.late_duplicates += 1
                        continue
                    if ns < stamp_ns:
                        self.rejects.reject(topic, "stale stamp",
                                            f"stamp {ns * 1e-9:.6f} s, expected {stamp_ns * 1e-9:.6f} s")
                        continue
                    if ns > stamp_ns:
                        self.rejects.reject(topic, "unknown stamp",
                                            f"stamp {ns * 1e-9:.6f} s is ahead of step {stamp_ns * 1e-9:.6f} s")
                        continue
                else:
                    last = self.got.get(j)
                    if last is not None and ns < last:
                        self.rejects.reject(topic, "stale stamp", f"{ns} < {last}")
                        continue
                o = self.offset[j]
                self.voltages[o:o + 4] = vals["effort"]
                self.got[j] = ns

    # ---- readiness ----------------------------------------------------------
    def destroy(self):
        self.loop.destroy()
