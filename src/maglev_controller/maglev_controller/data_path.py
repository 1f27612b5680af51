"""The data path of the frame controllers: gaps in, voltages out, for one or more frame nodes
(:class:`maglev_controller.controller_node.ControllerNode`) of one car in one process
(:class:`ControllerIO`), the stamped aero loads they feed forward (:class:`LoadReader`), and a
train's cars served as one (:class:`CarGroups`). One wait loop, every frame answered per wake-up;
the nodes keep the parameters, the lifecycle, the declaration and the law."""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from maglev_core import model as core_model
from maglev_core.errors import MaglevError
from maglev_core.model.params import load_vehicle_params
from maglev_interfaces import contract, lockstep
from maglev_interfaces.codecs import JointStateCodec
from maglev_interfaces.inputs import CarInputs
from maglev_interfaces.qos import qos_for
from maglev_interfaces.ros_node import io_node
from maglev_interfaces.wait import WaitLoop, take_raw

from .known_feedforward import RunFeedforward
from .laws import PDLaw


class ControllerIO:
    """The data path of one or more frame controllers of one car in one process: one companion
    node with the car's gaps subscription and the loads (:class:`LoadReader`: its own, or with
    ``shared_loads`` one a :class:`CarGroups` gives it), one wait loop, every frame answered per
    wake-up."""

    #: stamped loads kept (the aero node publishes at 100 Hz, a few periods ahead)
    KEEP_LOADS = 256

    def __init__(self, controllers, io_suffix="_io", shared_loads: bool = False):
        self.controllers = list(controllers)
        first = self.controllers[0]
        if any(c.car != first.car for c in self.controllers):
            raise MaglevError("one data path serves the frames of one car: cars "
                              + ", ".join(str(c.car) for c in self.controllers))
        self.car, self.n_cars = first.car, first.n_cars
        self.gaps_topic = contract.car_topic(contract.GAPS, self.car)
        self.io = io_node(first, io_suffix)
        self.sub_gaps = self.io.create_subscription(JointState, contract.local(self.gaps_topic), lambda m: None,
                                                    qos_for(contract.GAPS, "lockstep"), raw=True)
        self.train = None         # a train's couplers (the vehicle file's), once declared
        self.loop_decl = lockstep.LoopListener(self.io, first.rejects, first.run_id)
        self.params = None        # the vehicle of the plant's loop declaration
        self.names = contract.magnet_names()
        self.index = {n: i for i, n in enumerate(self.names)}
        self.c_gaps = JointStateCodec(self.names, fields=("position", "velocity"), frame_id=first.run_id)
        self.pending = []         # gaps waiting for their load (raw, or handed: (ns, gaps, rates))
        self._handed = None       # gaps handed by a plant in this process (take_gaps_from_host)
        self.rejects = first.rejects
        # the run's stamped loads (another run's ignored; non-finite, out of order, beyond the
        # horizon rejected: all counted); a car of a train holds it at the train's equilibrium:
        # every car's load
        if any(c.known_events != first.known_events for c in self.controllers):
            raise MaglevError("parameter known_events: the frame nodes of one process must agree")
        self.known_events = first.known_events
        self.loads = None if shared_loads else LoadReader(self.io, self.rejects, self._ours,
                                                          self.n_cars if self.car else 1, self.known_events)
        self._eq_stamp, self._eq = None, None    # the equilibrium of the load applied now
        self._current0 = None     # its currents, 0 where NaN (the frames' feedforward)
        self._pd_terms = None      # (laws, R I0, kp, kd, delta0) of the frames' PD laws in one pass
        # the known events' feedforward, advanced once per step of the run, whatever the frames
        self._known = None
        self._clock_due = -1      # the first sim time that moves a frame node's ROS clock
        self._hand_many = None    # a co-hosting loop's hand for the frames' answers together
        self._slots = [c.slot for c in self.controllers]   # (what hand_over_many is given)

    @property
    def car_inputs(self) -> CarInputs:
        return self.loads.inputs

    def _ours(self, frame_id) -> bool:
        return frame_id == self.loop_decl.run

    def _now_ns(self) -> int:
        last = self.controllers[0].last_ns
        return 0 if last is None else last

    def _serve(self, item):
        """Answer one gaps message (raw CDR, or handed by the plant of this process: ``(ns,
        gaps, gap rates)``); False when its load is not there yet (keep it)."""
        if self.params is None:
            return False            # no loop declaration yet: no feedforward, hold the gaps
        if isinstance(item, tuple):
            ns, pos, vel = item     # the plant's own, of this run: nothing to check or decode
        else:
            if not self.c_gaps.frame_ok(item):
                self.rejects.ignore(self.gaps_topic, "another run")
                return True
            ns, vals, why = self.c_gaps.decode(item, index=self.index, missing_ok=True)
            if why:
                self.rejects.reject(self.gaps_topic, why.split(":")[0], why)
                return True
            pos, vel = vals["position"], vals["velocity"]
        inputs = self.loads.inputs
        if not inputs.known(ns):
            # the load for t_k has not arrived (or only loads stamped after t_k: wait for the
            # run's own): hold the gaps
            return False
        idx = inputs.at(ns)
        key = inputs.stamps(idx)
        if self._eq_stamp != key:
            self._eq_stamp = key
            self._load = self._feedforward_load(inputs.loads(idx), key)
            self._eq = core_model.equilibrium(self.params, self._load)
            self._current0 = None
        known_ff = self._known_feedforward(ns, inputs.events(idx)[0]) if self.known_events else None
        # a missing reading (sensor dropout: NaN) looked for once for every frame (a NaN makes
        # either product NaN; an infinity alone cannot: as the per-frame check, it is no NaN)
        maybe_missing = math.isnan(pos.dot(pos) + vel.dot(vel))
        if known_ff is None and not maybe_missing and self._all_plain_pd(ns):
            for c in self.controllers:
                if c.load_stamp != key:
                    if self._current0 is None:      # (the frames' I0 rows, NaN as 0, taken once)
                        self._current0 = np.nan_to_num(self._eq.current, nan=0.0)
                    c.take_load(key, self._load, self._eq, current0=self._current0)  # as answer() would
            self._answer_pd(ns, pos, vel)
        else:
            for c in self.controllers:
                c.answer(ns, pos, vel, key, self._load, self._eq, known_ff, maybe_missing)
        if ns >= self._clock_due:
            for c in self.controllers:
                c.sim_clock.advance(ns)
            self._clock_due = min(c.sim_clock.next_ns for c in self.controllers)
        for inp in inputs.cars:
            if len(inp.t) - self.KEEP_LOADS > inp.FORGET_AFTER:   # (what forget_before drops)
                inp.forget_before(len(inp.t) - self.KEEP_LOADS)
        return True

    def _all_plain_pd(self, ns) -> bool:
        """Whether every frame answers the new stamp ``ns`` with our PD law: each active in its
        window, no faults given to it. Then :meth:`_answer_pd` evaluates the frames' laws in one
        pass (the load of the step set first, as :meth:`ControllerNode.answer` sets it)."""
        for c in self.controllers:
            if type(c.law) is not PDLaw or c.faults or not c.covers(ns):
                return False
            if c.stamps.classify(ns) != lockstep.AnswerStamps.NEW:
                return False
        return True

    def _answer_pd(self, ns, pos, vel):
        """The PD laws of every frame in one pass over the car's 16 magnets: the per-frame law's
        operations element by element (``V = R I0 + kp (delta - delta0) + kd ddelta/dt``, left
        to right), hence its voltages bit for bit; each frame then publishes its answer."""
        cs = self.controllers
        laws = [(c.law.feedforward, c.law.gains) for c in cs]
        cache = self._pd_terms
        if cache is None or any(a is not b or g is not h for (a, g), (b, h) in zip(laws, cache[0])):
            ff, kp, kd = np.zeros(len(pos)), np.zeros(len(pos)), np.zeros(len(pos))
            for c, (f, g) in zip(cs, laws):
                ff[c.sl], kp[c.sl], kd[c.sl] = f, g.kp, g.kd
            self._pd_terms = cache = (laws, ff, kp, kd, cs[0].law.params.delta0)
        _, ff, kp, kd, delta0 = cache
        v = ff + kp * (pos - delta0) + kd * vel
        many = self._hand_many
        if many is None:
            for c in cs:
                c.answer_with(ns, pos, vel, v[c.sl])
            return
        # co-hosted with the plant: each frame publishes its answer, then the car's are handed
        # over together (StepServer.hand_over_many judges each as hand_over would)
        parts = [v[c.sl] for c in cs]
        raws = [c.answer_with(ns, pos, vel, e, hand=False) for c, e in zip(cs, parts)]
        many(self._slots, ns, raws, parts, v)

    def _known_feedforward(self, ns, inc):
        """The known events' voltage changes for the step stamped ``ns`` (``inc``: their load
        increments of the sample applying then; :mod:`maglev_controller.known_feedforward`)."""
        if self._known is None or self._known.params is not self.params:
            self._known = RunFeedforward(self.params)
        return self._known.voltages(ns, self._load, self._eq, inc,
                                    1.0 / self.loop_decl.declaration.control_rate_hz)

    def _feedforward_load(self, loads, key=None):
        """The load the car's magnets carry at equilibrium: its aero load; of a car of a train,
        plus what the couplers exert at the train's equilibrium (``loads``: every car's, car 1
        first; ``key``: their stamps, under which the train's equilibrium is kept once for every
        car the shared load reader serves)."""
        if self.train is None:
            return loads[0]
        from maglev_core.model.train import static_train
        cache = self.loads.static
        decl = self.loop_decl.declaration
        which = (key, self.train, decl.run, decl.vehicle_file)
        if key is None or cache[0] != which:
            cache[:] = [which, static_train(self.params, self.train, loads)[1]]
        return cache[1][self.car - 1]

    @property
    def subscriptions(self) -> list:
        """What :meth:`poll` takes from (for a wait set that serves it: :meth:`spin`, or a host's)."""
        gaps = [] if self.sub_gaps is None else [self.sub_gaps]
        return [*gaps, *(self.loads.subs if self.loads is not None else []), self.loop_decl.sub]

    def _on_loop(self):
        """The plant declared its loop: the vehicle of the feedforward and the run answered."""
        decl = self.loop_decl.declaration
        if self.c_gaps.frame_id != decl.run:
            # a new run (only when run_id is "": a fixed run_id ignores other declarations)
            self.c_gaps = JointStateCodec(self.names, fields=("position", "velocity"), frame_id=decl.run)
            self.car_inputs.reset()
            self.pending = []
            self._eq_stamp = None
        for c in self.controllers:
            c.set_run(decl.run)
        try:
            params = load_vehicle_params(decl.vehicle_file or None)
        except MaglevError as exc:
            self.rejects.reject(contract.LOOP, "unreadable vehicle file", str(exc))
            self.controllers[0].get_logger().error(f"the plant's vehicle file cannot be read here: {exc}; "
                                                   "no feedforward, gaps held")
            return
        if self.car and decl.n_cars != self.n_cars:
            self.rejects.reject(contract.LOOP, "another number of cars",
                                f"the plant declares {decl.n_cars} cars, this node has n_cars {self.n_cars}")
            self.controllers[0].get_logger().error(f"the plant runs {decl.n_cars} cars, this node's n_cars is "
                                                   f"{self.n_cars}: no feedforward, gaps held")
            return
        if not self.car and decl.n_cars != 1:
            self.rejects.reject(contract.LOOP, "another number of cars",
                                f"the plant declares a train of {decl.n_cars} cars; this node is the lone car's")
            self.controllers[0].get_logger().error(f"the plant runs a train of {decl.n_cars} cars: give this "
                                                   "node its car and n_cars; gaps held")
            return
        if self.car:
            from maglev_core.model.train import train_from
            self.train = train_from(params, [(0.0, 0.0)] * self.n_cars)
        self.params = params
        self._eq_stamp = None
        for c in self.controllers:
            c.set_vehicle(params)

    def poll(self, ready=None):
        """One pass without waiting: take the stamped loads and the gaps waiting now and answer
        every gaps message whose load is there (``ready``: the wait set's ready pointers; None:
        look at both subscriptions)."""
        self.poll_declaration(ready)
        self.loads.take(ready, self.loop_decl.run is not None, self._now_ns())
        self.poll_gaps()

    def poll_declaration(self, ready=None):
        if (ready is None or self.loop_decl.sub.handle.pointer in ready) and self.loop_decl.poll():
            self._on_loop()

    def poll_gaps(self):
        """Answer the gaps waiting whose load is there (and hold the others)."""
        if self._handed is None:
            new = take_raw(self.sub_gaps, JointState)
        else:
            new, self._handed = self._handed, []
        if self.pending:
            new = self.pending + new
            self.pending = []
        for k, raw in enumerate(new):
            if not self._serve(raw):
                # without the load for t_k the feedforward would be wrong: hold it (and
                # what came after) until the load is there
                self.pending = new[k:][-100:]
                for c in self.controllers:
                    c.waiting_for_load += 1
                break

    def voltage_publishers(self) -> dict:
        """Slot (frame j, or (car i, frame j)) -> its voltage publisher (readiness of a host: who
        has matched it)."""
        return {c.slot: c.pub_v for c in self.controllers}

    def answering_nodes(self) -> dict:
        """Slot -> the fully qualified name of the controller answering it here (a host that is
        handed every answer needs no DDS copy of them while only these have declared the slots)."""
        return {c.slot: c.get_fully_qualified_name() for c in self.controllers}

    def take_gaps_from_host(self):
        """A host running the plant's loop in this process hands each step's gaps (ROS 2's
        intra-process shortcut, as :meth:`hand_answers_to` for the answers): the gaps
        subscription goes (no DDS sample of them to deliver, take and decode here). Returns the
        hand, ``hand(t_ns, values)`` with ``values`` [(gaps, gap rates)] of this car."""
        if self._handed is None:
            self._handed = []
            self.io.destroy_subscription(self.sub_gaps)
            self.sub_gaps = None
        return self.hand_gaps

    def hand_gaps(self, t_ns: int, values):
        """The gaps of the step stamped ``t_ns`` (``values``: [(gaps, gap rates)] of this car),
        answered at the next :meth:`poll`."""
        (pos, vel), = values
        self._handed.append((t_ns, pos, vel))

    def hand_answers_to(self, hand_over, hand_over_many=None):
        """A host running the plant's loop in this process takes each answer as it is published
        (``hand_over(slot, ns, raw, effort)``; None: no longer); with ``hand_over_many(slots,
        ns, raws, efforts, values)`` the frames the one-pass path answers (:meth:`_answer_pd`)
        are handed over together (``values``: every effort, one array to check for finiteness)."""
        for c in self.controllers:
            c.hand_over = hand_over
        self._hand_many = hand_over_many if hand_over is not None else None

    def spin(self):
        loop = WaitLoop(self.io, self.subscriptions)
        import gc
        gc.collect()
        gc.freeze()
        try:
            while True:
                ready = loop.wait(0.5)
                if ready:
                    self.poll(ready)
        finally:
            loop.destroy()

    # ---- run_node protocol -----------------------------------------------------
    @property
    def service_nodes(self):
        return self.controllers

    def destroy_node(self):
        self.io.destroy_node()
        for c in self.controllers:
            c.destroy_node()


class LoadReader:
    """The run's stamped aero loads of every car (``n_cars`` 1: the lone car's ``/maglev/aero``),
    on a data path's node: one subscription per car's topic, held as :class:`CarInputs`."""

    def __init__(self, io, rejects, ours, n_cars: int, known_events: bool = False):
        topics = [contract.car_topic(contract.AERO, i) for i in contract.cars_of(n_cars)]
        self.subs = [io.create_subscription(WrenchStamped, contract.local(t), lambda m: None,
                                            qos_for(contract.AERO, "lockstep")) for t in topics]
        # known events: their increments, a second part of each sample (the loads stay steady)
        known = [contract.car_topic(contract.AERO_KNOWN, i) for i in contract.cars_of(n_cars)] if known_events else []
        self.subs_known = [io.create_subscription(WrenchStamped, contract.local(t), lambda m: None,
                                                  qos_for(contract.AERO_KNOWN, "lockstep")) for t in known]
        self.inputs = CarInputs(rejects, ours, topics, with_speed=False, event_topics=known or None,
                                add_event=False)
        self.subs = self.subs + self.subs_known
        self._n_aero = len(topics)
        #: [(stamps, train, run, vehicle file), each car's load at the train's equilibrium] of the loads
        #: applying now (maglev_controller.data_path.ControllerIO._feedforward_load)
        self.static = [None, None]
        self._ptrs = {s.handle.pointer for s in self.subs}

    def take(self, ready, run_known: bool, now_ns: int):
        """Take the loads waiting (``ready``: the wait set's ready pointers; None: look at every
        subscription). Before the run is known they wait in their queue: they are latched."""
        if run_known and (ready is None or not self._ptrs.isdisjoint(ready)):
            for n, sub in enumerate(self.subs[:self._n_aero]):
                for m in take_raw(sub, WrenchStamped):
                    self.inputs.add_load(n, m, now_ns)
            for n, sub in enumerate(self.subs_known):
                for m in take_raw(sub, WrenchStamped):
                    self.inputs.add_event(n, m, now_ns)


class CarGroups:
    """The data paths of a train's frame controllers in one process: one :class:`ControllerIO`
    per car, served as one (their subscriptions in one wait set, one poll) and sharing one
    :class:`LoadReader` of every car's load."""

    def __init__(self, groups):
        self.groups = list(groups)
        first = self.groups[0]
        self.loads = LoadReader(first.io, first.rejects, first._ours, first.n_cars)
        for g in self.groups:
            g.loads = self.loads

    @property
    def subscriptions(self) -> list:
        return [s for g in self.groups for s in g.subscriptions] + self.loads.subs

    def poll(self, ready=None):
        for g in self.groups:
            g.poll_declaration(ready)
        first = self.groups[0]
        self.loads.take(ready, first.loop_decl.run is not None, first._now_ns())
        for g in self.groups:
            g.poll_gaps()

    def voltage_publishers(self) -> dict:
        return {k: v for g in self.groups for k, v in g.voltage_publishers().items()}

    def hand_answers_to(self, hand_over, hand_over_many=None):
        for g in self.groups:
            g.hand_answers_to(hand_over, hand_over_many)

    def answering_nodes(self) -> dict:
        return {k: v for g in self.groups for k, v in g.answering_nodes().items()}

    def take_gaps_from_host(self):
        """As :meth:`ControllerIO.take_gaps_from_host`, for every car: the hand takes each car's
        (gaps, gap rates), car order."""
        hands = {g.car: g.take_gaps_from_host() for g in self.groups}
        cars = contract.cars_of(self.groups[0].n_cars)

        def hand(t_ns, values):
            for car, v in zip(cars, values):
                h = hands.get(car)
                if h is not None:
                    h(t_ns, [v])
        return hand

    @property
    def io(self):
        return self.groups[0].io          # (the wait set's context)

    spin = ControllerIO.spin

    @property
    def service_nodes(self):
        return [c for g in self.groups for c in g.controllers]

    def destroy_node(self):
        for g in self.groups:
            g.destroy_node()
