"""``plant``: integrates the 36-state vehicle and serves the lock-step loop.

The node holds the plant's parameters (:data:`maglev_sim.plant_params.PLANT`), the model and
its inputs, and steps the model; the protocol with the other nodes is
:class:`maglev_interfaces.lockstep.StepServer` (lock-step, the default) or the free-running
driver :mod:`maglev_sim.freerun`.

Lock-step step k at t_k = k T: hold the aero sample stamped for t_k and the acknowledging
participants' window; apply the load and speed stamped at or before t_k; publish the gaps,
``/clock``, the currents (and the guideway and car body when asked) stamped t_k; collect every
frame's voltages stamped t_k; hold them over [t_k, t_k + T) (zero-order hold; with
``delay_samples`` d the answer to step k acts from step k + d, the equilibrium voltages R I0
of the initial load before that) and integrate. Every input takes effect at a stated sim time,
so two runs of a scenario are identical.

The plant owns the loop's run-wide facts: it declares its control rate, delay, vehicle file
and model, latched, on ``/maglev/loop`` at construction; the controllers, the monitor and
aero learn them from there. It starts at the equilibrium of the load stamped 0 plus the
disturbance (z_bj += dz, default the paper's z_b1 = 0.1 mm), and streams its history to
``history_file`` (:mod:`maglev_sim.history`).

The node serves its parameters (``ros2 param list|get|set``) from an executor thread; the
loop's subscriptions live on a companion node ``maglev_plant_io``.
"""
from __future__ import annotations

import collections
import gc
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from maglev_core import model as core_model
from maglev_core.errors import MaglevError
from maglev_core.model.params import load_vehicle_params
from maglev_core.model.plant import STOP_TOLERANCE_M, make_plant
from maglev_core.ride import guideway
from maglev_interfaces import contract, identity, lockstep
from maglev_interfaces.codecs import ClockCodec, JointStateCodec, set_stamp
from maglev_interfaces.inputs import CarInputs
from maglev_interfaces.qos import qos_for
from maglev_interfaces.ros_node import (Rejects, check_parameter_changes, declare_table,
                                        diagnostic_status, io_node, ros_domain, run_node, stop_requested,
                                        unmatched)
from maglev_interfaces.wait import take_raw
from maglev_sim.history import HistoryError, open_history
from maglev_sim.neighbours import NeighbourWatch
from maglev_sim.plant_params import PLANT

from maglev_sim.exit_status import (EXIT_CONFIG, EXIT_DISK, EXIT_DIVERGED, EXIT_LOCKED,  # noqa: F401,E402
                                   EXIT_OK, EXIT_TIMEOUT)
#: a gap this far from nominal (m) is a diverged state, whatever the model (100 times the gap)
DIVERGED_GAP_M = 1.0


#: the plant looks for another plant or clock on its domain for at least this long (wall s, from
#: its creation) before step 0: discovery on a loopback domain completes well within it, and a
#: run's start-up with a monitor or recorder takes longer anyway
NEIGHBOUR_SETTLE_S = 1.0


class PlantError(MaglevError, RuntimeError):
    """A plant that cannot start or go on (the message names the parameter, topic or input)."""


class NeighbourError(PlantError):
    """Another plant or clock is on the domain at start: this run does not start (exit 2)."""


class PlantNode(Node):
    def __init__(self):
        super().__init__("maglev_plant")
        self._created = time.monotonic()
        P = declare_table(self, PLANT)
        self.vehicle_file, self.model_kind, self.mode = P["vehicle_file"], P["model"], P["mode"]
        if self.vehicle_file:
            # declared as an absolute path: the nodes that learn it may run elsewhere in the tree
            from pathlib import Path
            self.vehicle_file = str(Path(self.vehicle_file).expanduser().resolve())
        self.rate, self.delay_samples = P["control_rate_hz"], P["delay_samples"]
        self.duration, self.substeps = P["duration_s"], P["substeps"]
        self.dist_frame, self.dist_dz = P["disturbance_frame"], P["disturbance_dz_m"]
        self.n_cars, self.dist_car = P["n_cars"], P["disturbance_car"]
        #: the cars' topic indices: (0,) for the lone car (one-car names), 1..N of a train
        self.cars = contract.cars_of(self.n_cars)
        self.voltage_timeout, self.startup_timeout = P["voltage_timeout_s"], P["startup_timeout_s"]
        self.stop_on_lock, self.history_file = P["stop_on_lock_s"], P["history_file"]
        self.diag_period, self.rtf_target = P["diagnostics_period_s"], P["real_time_factor"]
        self.ack_from = [a for a in P["ack_from"] if a]
        try:
            # the run identity every message of this run carries (maglev_interfaces.identity)
            self.run_id = identity.check_run_id(P["run_id"]) or identity.new_run_id()
        except ValueError as exc:
            raise PlantError(str(exc)) from None
        guideway_json = P["guideway_json"]
        self.add_on_set_parameters_callback(self._on_params)
        self.params = load_vehicle_params(self.vehicle_file or None)
        # the chopper's limits of the vehicle file (none by default: every number as it was)
        opts = ({"substeps": self.substeps, "voltage_limit": self.params.voltage_limit,
                 "current_limit": self.params.current_limit} if self.model_kind == "nonlinear" else {})
        limits = [k for k in ("voltage_limit", "current_limit") if getattr(self.params, k) is not None]
        if limits and (self.n_cars > 1 or self.model_kind != "nonlinear"):
            raise PlantError(f"{self.params.source}: limits.{limits[0]}: the chopper's limits act in the lone "
                             f"car's nonlinear plant only, not in {'a train' if self.n_cars > 1 else 'the linear plant'}"
                             "; leave them out (null) for this run")
        if self.n_cars > 1:
            self._check_train(P)
            from maglev_core.model.train import train_from
            from maglev_core.model.train_plant import TrainPlant
            # the cars' coefficients are the aero node's: the loads come from its messages
            self.plant = TrainPlant(self.params, train_from(self.params, [(0.0, 0.0)] * self.n_cars),
                                    substeps=self.substeps)
        else:
            self.plant = make_plant(self.params, self.model_kind, **opts)
        self.guideway = None
        if guideway_json:
            try:
                spec = guideway.spec_from_json(guideway_json)
                prof = guideway.plant_profile(spec, self.params, duration_s=P["guideway_duration_s"] or 60.0,
                                              max_speed_mps=P["guideway_max_speed_mps"])
            except guideway.GuidewayError as exc:
                raise PlantError(f"parameter guideway_json: {exc}") from exc
            self.plant.set_guideway(prof, start_m=spec.get("start_m", 0.0))
            self.guideway = spec
        self.publish_car_body = P["publish_car_body"] or self.guideway is not None
        self.faults = self._faults(P)
        self.T = 1.0 / self.rate
        self.T_ns = int(round(1e9 / self.rate))
        self.plant_stop_check = STOP_TOLERANCE_M + getattr(self.plant, "stop_gap", 0.0)
        self.names = contract.magnet_names()
        #: the names of the history's 16 N columns (a train's: car{i}/f{j}m{k})
        self.all_names = (self.names if self.n_cars == 1 else
                          [f"car{i}/{n}" for i in self.cars for n in self.names])
        # the loop's run-wide facts, declared (latched) for every other node
        self.pub_loop = lockstep.loop_publisher(self)
        lockstep.publish_loop(self.pub_loop, lockstep.LoopDeclaration(
            self.rate, self.delay_samples, self.vehicle_file, self.model_kind, self.get_fully_qualified_name(),
            self.run_id, self.n_cars, bool(P["aero_events"])))
        pub = lambda t: self.create_publisher(JointState if t != contract.CLOCK else Clock,  # noqa: E731
                                              contract.local(t), qos_for(t, "publisher"))
        # per car (one for the lone car): /maglev/gaps, /maglev/currents or /maglev/car{i}/...
        self.pubs_gaps = [pub(contract.car_topic(contract.GAPS, i)) for i in self.cars]
        self.pubs_cur = [pub(contract.car_topic(contract.CURRENTS, i)) for i in self.cars]
        self.pub_gaps, self.pub_cur = self.pubs_gaps[0], self.pubs_cur[0]
        self.pub_clock = pub(contract.CLOCK)
        self.pub_gw = pub(contract.GUIDEWAY) if self.guideway is not None else None
        self.pub_body = pub(contract.CAR_BODY) if self.publish_car_body else None
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos_for(contract.DIAGNOSTICS, "publisher"))
        self.io = io_node(self)
        noop = lambda m: None  # noqa: E731 - messages are taken in the loop
        self.aero_topics = [contract.car_topic(contract.AERO, i) for i in self.cars]
        self.subs_aero = [self.io.create_subscription(WrenchStamped, contract.local(t), noop,
                                                      qos_for(t, "lockstep")) for t in self.aero_topics]
        self.sub_aero = self.subs_aero[0]
        # unsteady events: their load increments, a third part of each stamped sample
        self.event_topics = ([contract.car_topic(contract.AERO_EVENT, i) for i in self.cars]
                             if P["aero_events"] else None)
        self.subs_event = [self.io.create_subscription(WrenchStamped, contract.local(t), noop,
                                                       qos_for(t, "lockstep"))
                           for t in (self.event_topics or [])]
        self.sub_speed = self.io.create_subscription(TwistStamped, contract.local(contract.SPEED), noop,
                                                     qos_for(contract.SPEED, "lockstep"))
        self.rejects = Rejects(self.get_logger())
        self.server = lockstep.StepServer(
            self, self.io, self.pubs_gaps, self.rate, self.ack_from, P["ack_window_steps"],
            P["stall_republish_s"], self.voltage_timeout, self.startup_timeout, self.rejects,
            extra_subscriptions=[*self.subs_aero, *self.subs_event, self.sub_speed], run=self.run_id,
            n_cars=self.n_cars)
        self.server.on_inputs = self._drain_aero

        def graph_error():
            self.server.graph_errors += 1
        self.neighbour_watch = NeighbourWatch(
            self, self.io, self.cars, on_graph_error=graph_error, period_s=self.diag_period,
            publishes=[t for t, pub in ((contract.GUIDEWAY, self.pub_gw), (contract.CAR_BODY, self.pub_body))
                       if pub is not None])
        # SIGINT/SIGTERM only set a flag (run_node(own_signals=True)): the loop ends between
        # two steps, so the history, the counts and what was published agree
        self.server.stop = stop_requested
        self.speed = 0.0
        self.load = None
        # stamped inputs (this run's, paired by stamp); the index applied now
        # (a train: each car's load paired with the train's speed; the step applies them together)
        self.car_inputs = CarInputs(self.rejects, lambda f: f == self.run_id, self.aero_topics,
                                    event_topics=self.event_topics)
        self.inputs = self.car_inputs.cars[0]
        self.loads = None          # a train: each car's load applied now
        self._load_i = None
        self._v_queue = collections.deque()   # delay_samples: answers not applied yet
        # hot topics go out as raw CDR patched into templates (same bytes as publish(msg))
        self.c_clock = ClockCodec()
        run = self.run_id
        self.c_gaps = JointStateCodec(self.names, fields=("position", "velocity"), frame_id=run)
        # currents: effort = coil current; position = the voltage each coil was given over the step
        # that ends at the stamp (after the delay, a silent frame's hold and the chopper's limit),
        # velocity = the controllers' answer that step carried out (docs/interfaces.md)
        self.c_cur = JointStateCodec(self.names, fields=("position", "velocity", "effort"), frame_id=run)
        self._coil_applied = self._coil_command = None
        self.c_gw = JointStateCodec(self.names, fields=("position", "velocity"), frame_id=run)
        self.c_body = JointStateCodec(list(contract.CAR_BODY_NAMES), fields=("position", "velocity", "effort"),
                                      frame_id=run)
        self.n_published = 0       # steps published (each: /clock, gaps, currents once)
        self.step = 0
        self.lock_since = None
        self.locked_magnets = []
        #: the chopper's limits reached (None: the plant has none)
        self.limit_hits = ({} if getattr(self.plant, "voltage_limit", None) is not None
                           or getattr(self.plant, "current_limit", None) is not None else None)
        self.status = "running"
        self.error = None
        self.others = []           # co-hosted hosts of nodes (maglev_bringup loop)
        # streamed to history_file + ".part" as the run goes (bounded memory), .npz at exit
        try:
            self._hist = open_history(self.history_file, {
                "model": self.model_kind, "mode": self.mode, "control_rate_hz": self.rate,
                "real_time_factor_target": self.rtf_target, "names": self.all_names,
                "n_cars": self.n_cars}, n_magnets=len(self.all_names),
                max_bytes=P["history_max_bytes"], max_duration_s=P["history_max_duration_s"])
        except HistoryError as exc:
            raise PlantError(f"parameter history_file: {exc}") from exc
        self._last_diag = -1e9
        self.wall_start = None      # wall time of the loop's start (what the real-time factor counts from)
        self.final_ack_wait_s = None  # the wait for the last step's acknowledgements (wall s)
        self._loop_end = None       # wall time the last step was published (before the final acknowledgements)
        self.pace_origin = None     # pacing: step k is due at pace_origin + k T / rtf (shifted by pauses)
        self._repace = False
        self.pace_lag_max_s = 0.0   # paced: the most a step started behind its due time (wall s)
        self.pace_late_steps = 0    # paced: steps started more than one period behind
        self.wall_loop = 0.0
        self.cpu_loop = 0.0     # the loop thread's CPU over the same span (time.thread_time)
        self.cpu_start, self._loop_cpu_end = 0.0, None

    def _check_train(self, P):
        """A train runs the nonlinear plant in lock-step on a flat guideway (what TrainPlant is)."""
        why = [(name, f"{P[name]!r}", want) for name, want in (
            ("model", "nonlinear"), ("mode", "lockstep")) if P[name] != want]
        if P["guideway_json"]:
            why.append(("guideway_json", "a guideway", "\"\" (a flat guideway)"))
        if P["publish_car_body"]:
            why.append(("publish_car_body", "true", "false"))
        if P["disturbance_car"] > self.n_cars:
            why.append(("disturbance_car", str(P["disturbance_car"]), f"1..{self.n_cars}"))
        if why:
            raise PlantError(f"a train (n_cars = {self.n_cars}) runs the nonlinear model in lock-step on a "
                             "flat guideway: " + "; ".join(f"parameter {n} is {v}, expected {w}" for n, v, w in why))

    def _faults(self, P):
        """The run's fault schedule (maglev_core.faults), or None: the lone car's nonlinear plant
        in lock-step applies faults."""
        from maglev_core.faults import FaultError, FaultSchedule, faults_from_json
        try:
            faults = faults_from_json(P["faults_json"], "parameter faults_json", self.params.delta0)
        except FaultError as exc:
            raise PlantError(str(exc)) from None
        if not faults:
            return None
        why = [(n, f"{P[n]!r}", w) for n, w in (("model", "nonlinear"), ("mode", "lockstep"))
               if P[n] != w]
        if self.n_cars > 1:
            why.append(("n_cars", str(self.n_cars), "1"))
        if why:
            raise PlantError("parameter faults_json: faults act in the lone car's nonlinear plant in "
                             "lock-step: " + "; ".join(f"parameter {n} is {v}, expected {w}" for n, v, w in why))
        self._held_v = None          # the voltages the silent frames' choppers hold
        return FaultSchedule(faults)

    def _begin_faults(self, t_ns):
        """The faults stamped at or before t_k start now (before step k's gaps are published)."""
        if self.faults is None:
            return
        for f in self.faults.begin_step(t_ns / 1e9, self.plant.gaps()):
            if f.type == "magnet_out":
                self.plant.open_coil(f.index)
            self.get_logger().warning(f"fault at t = {t_ns / 1e9:.3f} s: {f.type} of {f.target}")

    def _coil_given(self, command, applied):
        """What the coils are given over the step now taken (published with the next currents):
        ``applied`` after the chopper's limit, beside the ``command`` it carried out."""
        lim = getattr(self.plant, "voltage_limit", None)
        self._coil_applied = np.clip(applied, -lim, lim) if lim is not None else np.array(applied, dtype=float)
        self._coil_command = np.array(command, dtype=float)

    def _silence(self, voltages):
        """controller_silent: a silent frame's chopper holds the last voltages it was given."""
        if self.faults is None:
            return voltages
        if self._held_v is None:
            self._held_v = self._v_eq.copy()       # a frame silent from t = 0 holds the equilibrium
        m = contract.MAGNETS_PER_FRAME
        for j in range(1, contract.N_FRAMES + 1):
            if self.faults.silent(j):
                voltages[(j - 1) * m:j * m] = self._held_v[(j - 1) * m:j * m]
        self._held_v = voltages.copy()
        return voltages

    # ---- co-hosted nodes (maglev_bringup loop) -----------------------------------
    def cohost(self, host):
        """Serve another host's data path from this loop, in this thread (ROS 2 composition):
        ``host`` has ``subscriptions``, ``poll(ready)`` and ``voltage_publishers()``, and
        ``service_nodes`` whose parameters are served beside the plant's; with
        ``hand_answers_to(callback)`` its controllers hand each answer to the loop as they
        publish it (:meth:`maglev_interfaces.lockstep.StepServer.hand_over`; with
        ``answering_nodes()`` too, the loop takes no DDS copy of them); with
        ``take_gaps_from_host()`` (which returns the hand) they are handed each step's gaps."""
        hand_gaps = None
        if hasattr(host, "take_gaps_from_host"):
            # the co-hosted controllers are handed each step's gaps (no DDS sample of them in
            # this process: their subscription goes)
            hand_gaps = host.take_gaps_from_host()
        self.server.cohost(host.subscriptions, host.poll, host.voltage_publishers, hand_gaps)
        if hasattr(host, "hand_answers_to"):
            # the co-hosted controllers hand their answers to the loop as they publish them
            host.hand_answers_to(self.server.hand_over, self.server.hand_over_many)
            if hasattr(host, "answering_nodes"):
                # every answer comes by hand: no DDS copy of them to this process while only
                # these nodes declare their frames (an outside declaration brings it back)
                self.server.answers_handed(host.answering_nodes())
        self.others.append(host)

    @property
    def service_nodes(self):
        return [self] + [n for o in self.others for n in getattr(o, "service_nodes", [o])]

    # ---- parameters at run time -------------------------------------------------
    def _on_params(self, params):
        result = check_parameter_changes(PLANT, params)
        if not result.successful:
            return result
        for p in params:
            if p.name == "real_time_factor":
                self.rtf_target = float(p.value)
                self._repace = self.wall_start is not None
            elif p.name == "voltage_timeout_s":
                self.server.voltage_timeout = self.voltage_timeout = float(p.value)
            elif p.name == "stall_republish_s":
                self.server.stall_s = float(p.value)
            elif p.name == "diagnostics_period_s":
                self.diag_period = float(p.value)
        return result

    # ---- inputs -----------------------------------------------------------
    def _drain_aero(self):
        """Take this run's speed and load samples (paired by stamp; another run's ignored, a bad
        one rejected, both counted: maglev_interfaces.inputs)."""
        now = self.step * self.T_ns
        inp = self.car_inputs
        for m in take_raw(self.sub_speed, TwistStamped):
            inp.add_speed(m, now)
        for n, sub in enumerate(self.subs_aero):
            for m in take_raw(sub, WrenchStamped):
                inp.add_load(n, m, now)
        for n, sub in enumerate(self.subs_event):
            for m in take_raw(sub, WrenchStamped):
                inp.add_event(n, m, now)
        if self.load is None and inp.at(0) is not None:
            self.loads = inp.loads(inp.at(0))
            self.load, self.speed = self.loads[0], inp.speed(inp.at(0))

    def horizon_ok(self, t_ns) -> bool:
        """Whether the input for t_ns is known: a sample stamped at or after it has arrived (of
        every car's load)."""
        return self.car_inputs.known(t_ns)

    def apply_inputs(self, t_ns):
        """The load and speed stamped at or before t_ns take effect (for step k at t_k); a train's
        loads, each car's latest, together."""
        if self.n_cars > 1:
            return self._apply_train_inputs(t_ns)
        inp = self.inputs
        i = inp.at(t_ns)
        if i < 0:
            return
        if i != self._load_i:
            self._load_i = i
            self.load = inp.loads[i]
            self.speed = inp.speeds[i]
            self.plant.set_load(self.load)
            self.plant.set_speed(self.speed)    # carries the car body along the guideway
        self._load_i = inp.forget_before(i)     # forget what can no longer apply

    def _apply_train_inputs(self, t_ns):
        inp = self.car_inputs
        idx = inp.at(t_ns)
        if idx is None:
            return
        key = inp.stamps(idx)
        if key != self._load_i:
            self._load_i = key
            self.loads = inp.loads(idx)
            self.load, self.speed = self.loads[0], inp.speed(idx)
            self.plant.set_loads(self.loads)   # (the speed moves nothing else: a flat guideway)
        inp.forget_before(idx)

    @property
    def neighbours(self) -> dict:
        """Topic -> nodes of another run publishing on this run's topics (seen so far)."""
        return self.neighbour_watch.found

    # ---- outputs ----------------------------------------------------------
    def publish_step(self, t_ns, new_step=True):
        """Step k's gaps (the call: first), /clock, currents, guideway and car body, stamped t_k."""
        p = self.plant
        g, gr, cur = p.gaps(), p.gap_rates(), p.currents()
        if self.n_cars == 1:
            # the gaps as measured (the faults' sensors); the history keeps the true ones
            mg, mgr = (g, gr) if self.faults is None else self.faults.measure(g, gr)
            self.server.call(t_ns, self.c_gaps.encode(t_ns, position=mg, velocity=mgr), new_step,
                             [(np.array(mg, dtype=float), np.array(mgr, dtype=float))])
            self.pub_clock.publish(self.c_clock.encode(t_ns))
            self.pub_cur.publish(self.c_cur.encode(t_ns, position=self._coil_applied, velocity=self._coil_command,
                                                   effort=cur))
        else:
            # every car's gaps (the call), then /clock and every car's currents
            m = contract.N_FRAMES * contract.MAGNETS_PER_FRAME
            cuts = [slice(m * n, m * (n + 1)) for n in range(self.n_cars)]
            self.server.call(t_ns, [self.c_gaps.encode(t_ns, position=g[c], velocity=gr[c]) for c in cuts],
                             new_step, [(g[c], gr[c]) for c in cuts])   # (g, gr: this step's own arrays)
            self.pub_clock.publish(self.c_clock.encode(t_ns))
            for pub, c in zip(self.pubs_cur, cuts):
                pub.publish(self.c_cur.encode(t_ns, position=self._coil_applied[c], velocity=self._coil_command[c],
                                              effort=cur[c]))
        if self.pub_gw is not None:
            r, rd = p.guideway_inputs()
            self.pub_gw.publish(self.c_gw.encode(t_ns, position=r, velocity=rd))
        if self.pub_body is not None:
            pos, vel, acc = p.car_body_state()
            self.pub_body.publish(self.c_body.encode(t_ns, position=pos, velocity=vel, effort=acc))
        self._hist.append(t_ns * 1e-9, g, gr, cur, self.speed)
        self.n_published += 1

    def step_publishers(self) -> dict:
        out = {contract.CLOCK: self.pub_clock}
        for i, pg, pc in zip(self.cars, self.pubs_gaps, self.pubs_cur):
            out[contract.car_topic(contract.GAPS, i)] = pg
            out[contract.car_topic(contract.CURRENTS, i)] = pc
        if self.pub_gw is not None:
            out[contract.GUIDEWAY] = self.pub_gw
        if self.pub_body is not None:
            out[contract.CAR_BODY] = self.pub_body
        return out

    def _diagnostics(self, force=False):
        now = time.monotonic()
        if not force and now - self._last_diag < self.diag_period:
            return
        self._last_diag = now
        level = DiagnosticStatus.OK
        msg = f"{self.status}: step {self.step}, sim time {self.plant.time:.3f} s"
        if self.rejects.total:
            level = DiagnosticStatus.WARN
            msg += f", {self.rejects.total} rejected messages"
        if self.locked_magnets:
            level = DiagnosticStatus.ERROR
            msg += f", magnets at the stop: {', '.join(self.locked_magnets)}"
        if self.error:
            level = DiagnosticStatus.ERROR
            msg = self.error
        if self.neighbours:
            level = max(level, DiagnosticStatus.WARN)
            msg += ", other publishers on this run's topics: " + "; ".join(
                f"{t}: {', '.join(n)}" for t, n in self.neighbours.items())
        vals = {"step": self.step, "sim_time_s": self.plant.time, "model": self.model_kind,
                "run_id": self.run_id,
                "republished_steps": self.server.republish_count,
                "mode": self.mode,
                "graph_query_errors": self.server.graph_errors,
                "locked_magnets": ",".join(self.locked_magnets),
                "handovers": len(self.server.roster.handovers)}
        vals.update(self.rejects.diagnostic_values())
        arr = DiagnosticArray()
        arr.header.frame_id = self.run_id
        set_stamp(arr.header.stamp, self.step * self.T_ns)
        arr.status = [diagnostic_status("maglev plant", "maglev_plant", level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)

    # ---- run --------------------------------------------------------------
    def _wait_startup(self):
        """Wait for the participants (by name) and the load stamped 0; refuse to start beside
        another plant or clock."""
        t0 = time.monotonic()
        first_seen = None
        while True:
            if stop_requested():
                raise lockstep.Interrupted
            self.server.loop.wait(0.02)
            self.server.take_progress()
            self._drain_aero()
            others = self.neighbour_watch.foreign_publishers()
            if others and first_seen is None:
                first_seen = time.monotonic()
            unnamed = any("_NODE_NAME_UNKNOWN_" in n for v in others.values() for n in v)
            if others and (not unnamed or time.monotonic() - first_seen > NEIGHBOUR_SETTLE_S):
                # (an endpoint is discovered before its node's name: wait a moment to name it)
                raise NeighbourError("another plant or clock is on this domain (" + ros_domain() + "): "
                                 + "; ".join(f"{t} is published by {', '.join(n)}" for t, n in others.items())
                                 + "; stop it or give this run another ROS_DOMAIN_ID")
            what = self.server.unready(self.step_publishers())
            if self.load is None:
                for t, inp in zip(self.aero_topics, self.car_inputs.cars):
                    if not (inp.t and inp.t[0] <= 0):
                        what.append(f"no message on {t} stamped 0" if inp.t
                                    else f"no message on {t} of this run ({self.run_id})")
            if not what and not others and time.monotonic() - self._created >= NEIGHBOUR_SETTLE_S:
                break
            if time.monotonic() - t0 > self.startup_timeout:
                subs = [(self.server.v_topics[j], self.server.sub_v[j]) for j in self.server.frames
                        if self.server.sub_v[j].get_publisher_count() < 1]
                if self.load is None:
                    subs += [(t, sub) for t, sub, inp in zip(self.aero_topics, self.subs_aero,
                                                             self.car_inputs.cars) if not inp.t]
                qos = [u for u in unmatched(self.io, subs) if "incompatible" in u or "failed" in u]
                if qos:
                    what.append("incompatible QoS: " + "; ".join(qos))
                raise PlantError(f"startup timed out after {self.startup_timeout:g} s: " + "; ".join(what)
                                 + f" ({ros_domain()}: a node started with another domain or "
                                 "discovery range never meets this one)")
        dz = {f"z_b{self.dist_frame}": self.dist_dz} if self.dist_dz else {}
        if self.n_cars > 1:
            self.plant.reset_loads(self.loads, dz, car=self.dist_car)
            self._load_i = self.car_inputs.stamps(self.car_inputs.at(0))
            # delay_samples: the equilibrium voltages R I0 of every car's start
            self._v_eq = self.params.R * self.plant.currents()
        else:
            # a magnet reported out from t = 0: the vehicle starts at its degraded equilibrium
            start_out = [] if self.faults is None else [
                f.index for f in self.faults.faults if f.type == "magnet_out" and f.reported and f.t_s == 0.0]
            if start_out:
                self.plant.reset(self.load, dz, magnets_out=start_out)
            else:
                self.plant.reset(self.load, dz)
            self.plant.set_speed(self.speed)
            self._load_i = 0
            # delay_samples: until the first answer applies, the equilibrium voltages R I0 (of the
            # degraded equilibrium when magnets are out from the start)
            self._v_eq = self.params.R * self.plant.currents()
        # before the first step: the equilibrium voltages (what held the start)
        self._coil_applied = self._v_eq.copy()
        self._coil_command = self._v_eq.copy()
        # let the subscribers of gaps finish matching (controllers subscribe before they publish)
        time.sleep(0.2)

    def run(self) -> int:
        try:
            self._wait_startup()
        except lockstep.Interrupted:
            self.status = "interrupted"
            return EXIT_OK
        except PlantError as exc:
            self.error = str(exc)
            self.get_logger().error(self.error)
            refused = isinstance(exc, NeighbourError)
            self.status = "startup refused: another plant on the domain" if refused else "startup failed"
            self._diagnostics(force=True)
            return EXIT_CONFIG if refused else EXIT_TIMEOUT
        steps = int(round(self.duration * self.rate)) if self.duration > 0 else None
        self.get_logger().info(
            f"running {self.model_kind} plant, {self.mode}, {self.rate:g} Hz"
            + (f", {steps} steps" if steps else ", until stopped"))
        gc.collect()
        gc.freeze()   # start-up objects need no more collecting: keeps GC pauses out of the loop
        self.wall_start = self.pace_origin = time.monotonic()
        self.cpu_start, self._loop_cpu_end = time.thread_time(), None
        code = EXIT_OK
        try:
            if self.mode == "lockstep":
                code = self._run_lockstep(steps)
            else:
                from maglev_sim.freerun import run_freerun
                code = run_freerun(self, steps)
        except lockstep.Interrupted:
            self.status = "interrupted"     # SIGINT/SIGTERM, taken between two steps
            code = EXIT_OK
        except lockstep.StepTimeout as exc:
            self.error = str(exc)
            self.get_logger().error(self.error)
            self.status = ("stopped: controller timeout" if "no voltage" in self.error
                           else "stopped: input missing")
            code = EXIT_TIMEOUT
        except RCLError:
            if self.context.ok():
                raise
            self.status = "interrupted"     # shut down (SIGINT/SIGTERM) in the middle of a publish
            code = EXIT_OK
        except HistoryError as exc:
            # a full disk: the run stops, its stream keeps the samples up to its last flush
            self.error = (f"history_file: {exc}; the run stopped at t = {self.plant.time:.3f} s and "
                          f"its history keeps {self._hist.flushed_rows} samples (the last flushed)")
            self.get_logger().error(self.error)
            self.status = "stopped: history write failed"
            code = EXIT_DISK
        finally:
            self.wall_loop = (self._loop_end or time.monotonic()) - self.wall_start
            self.cpu_loop = (self._loop_cpu_end or time.thread_time()) - self.cpu_start
            self._diagnostics(force=True)
        if self.status == "stopped: state diverged":
            self.get_logger().error(self.error)
            return EXIT_DIVERGED
        if self.status == "stopped: magnet lock" and code == EXIT_OK:
            self.get_logger().error(f"stopped: magnet lock of {', '.join(self.locked_magnets)} at "
                                    f"t = {self.lock_since:.3f} s (exit {EXIT_LOCKED})")
            return EXIT_LOCKED
        return code

    def _track_limits(self):
        """When and where the chopper's limits were first reached, and for how many steps."""
        for what in ("voltage", "current"):
            flags = getattr(self.plant, f"{what}_limited", None)
            if flags is not None and flags.any():
                h = self.limit_hits.get(what)
                if h is None:
                    n = int(np.argmax(flags))
                    h = self.limit_hits[what] = {"limit": what, "first_t_s": self.plant.time,
                                                 "first_magnet": n + 1, "first_magnet_name": self.all_names[n],
                                                 "steps_at_limit": 0}
                    self.get_logger().warning(f"{what} limit reached: {self.all_names[n]} at "
                                              f"t = {self.plant.time:.3f} s")
                h["steps_at_limit"] += 1

    def check_state(self):
        if self.limit_hits is not None:
            self._track_limits()
        if not self.plant.is_finite():
            self.error = f"state diverged to non-finite values at t = {self.plant.time:.3f} s"
            self.status = "stopped: state diverged"
            return False
        dev = float(np.max(np.abs(self.plant.gaps() - self.params.delta0)))
        if dev > DIVERGED_GAP_M:
            # past this no number describes a vehicle (the linear plant has no stop to hold it)
            self.error = (f"state diverged at t = {self.plant.time:.3f} s: a gap {dev:.3g} m from "
                          f"nominal (the {self.params.delta0 * 1e3:g} mm gap; stopped beyond {DIVERGED_GAP_M:g} m)")
            self.status = "stopped: state diverged"
            return False
        if self.plant.min_gap() > self.plant_stop_check:
            return True
        at = self.plant.at_stop()
        if at.any():
            self.locked_magnets = [n for n, a in zip(self.all_names, at) if a]
            if self.lock_since is None:
                self.lock_since = self.plant.time
                self.get_logger().warning(
                    f"magnet lock: {', '.join(self.locked_magnets)} at the stop at t = {self.plant.time:.3f} s")
            if 0 <= self.stop_on_lock <= self.plant.time - self.lock_since:
                self.status = "stopped: magnet lock"
                return False
        return True

    def _pace(self, k):
        """Hold the real-time factor at its target (0: as fast as possible)."""
        if self.rtf_target > 0:
            if self._repace:                        # the target changed at run time
                self._repace = False
                self.pace_origin = time.monotonic() - k * self.T / self.rtf_target
            due = self.pace_origin + k * self.T / self.rtf_target
            delay = due - time.monotonic()
            if delay > lockstep.PACE_SLACK_S:
                time.sleep(delay)
            elif delay < 0 and k > 1:
                self.pace_lag_max_s = max(self.pace_lag_max_s, -delay)
                if -delay > self.T / self.rtf_target:
                    self.pace_late_steps += 1

    def _open_step(self, k, t_ns):
        """Before step k: the window and the load stamped for t_k. A pause of the participants
        (a wait longer than ``PACE_PAUSE_S``) pauses the loop, and pacing goes on from its end; a
        shorter wait is lag, made up as a slow step's is. The stamped inputs are taken every step
        (a neighbour flooding their topics must not overrun the reader's queue)."""
        self._drain_aero()
        waited = self.server.wait_window(k, lambda: self.horizon_ok(t_ns), max(self.voltage_timeout, 5.0))
        if waited > lockstep.PACE_PAUSE_S and self.pace_origin is not None:
            self.pace_origin += waited

    def _run_lockstep(self, steps):
        k = 0
        server = self.server
        while steps is None or k < steps:
            if stop_requested():
                raise lockstep.Interrupted
            t_ns = k * self.T_ns
            self.step = k
            self._pace(k)
            self._open_step(k, t_ns)
            self.apply_inputs(t_ns)
            self._begin_faults(t_ns)
            self.publish_step(t_ns)
            voltages = server.collect(k, t_ns)
            if self.delay_samples:
                # the answer to step k applies from step k + d; the equilibrium before that
                self._v_queue.append(voltages.copy())
                command = (self._v_queue.popleft() if len(self._v_queue) > self.delay_samples
                           else self._v_eq)
            else:
                command = voltages
            applied = self._silence(np.array(command, dtype=float))
            self._coil_given(command, applied)
            self.plant.step(applied, self.T)
            k += 1
            self.step = k
            if k == 1:
                # step 0 doubled as the first contact with every participant (late discovery,
                # controllers waiting for the aero load): the real-time clock starts now
                self.get_logger().info(f"loop closed with all {len(server.frames)} frames after "
                                       f"{time.monotonic() - self.wall_start:.2f} s")
                self.wall_start = self.pace_origin = time.monotonic() - self.T / max(self.rtf_target, 1.0)
                self.cpu_start = time.thread_time()
            if not self.check_state():
                break
            self._diagnostics()
            self.neighbour_watch.watch()
        t_ns = k * self.T_ns
        self._open_step(k, t_ns)
        self.apply_inputs(t_ns)
        self._begin_faults(t_ns)
        self.publish_step(t_ns)
        server.serve_cohosted(t_ns)           # the co-hosted controllers answer the last step too
        self._loop_end = time.monotonic()     # the loop's wall time ends here; what follows is closing
        self._loop_cpu_end = time.thread_time()
        server.final_acks(t_ns)
        self.final_ack_wait_s = time.monotonic() - self._loop_end
        if self.status == "running":
            self.status = "finished"
        return EXIT_OK

    def write_history(self):
        if not self.history_file:
            return
        s = self.server
        meta = {"steps": self.step, "sim_time_s": self.step * self.T, "wall_time_s": self.wall_loop,
                "loop_cpu_s": self.cpu_loop,
                "status": self.status, "error": self.error, "model": self.model_kind,
                "mode": self.mode, "control_rate_hz": self.rate,
                "rejected": self.rejects.as_dict(), "rejected_total": self.rejects.total,
                "republished_steps": s.republish_count, "late_duplicates": s.late_duplicates,
                "published": {contract.CLOCK: self.n_published,
                              **{contract.car_topic(contract.CURRENTS, i): self.n_published for i in self.cars},
                              **{contract.car_topic(contract.GAPS, i): self.n_published + s.republish_count
                                 for i in self.cars}},
                "republished_at_s": sorted(ns * 1e-9 for ns in s.republished)[:200],
                "delay_samples": self.delay_samples, "ack_from": self.ack_from,
                "ack_window_steps": s.ack_window, "ack_wait_s": s.ack_wait_s,
                "ack_waits": s.ack_waits,
                "stale_acknowledgements": s.stale_acks,
                "run_id": self.run_id, "ignored": self.rejects.ignored_dict(),
                "ignored_total": self.rejects.ignored_total, "neighbours": self.neighbours,
                "graph_query_errors": s.graph_errors,
                **s.roster.account(),      # who drove each frame, and every handover
                "acknowledged_s": {a: ns * 1e-9 for a, ns in s.acked.items()},
                "real_time_factor_target": self.rtf_target,
                "pace_lag_max_s": self.pace_lag_max_s, "pace_late_steps": self.pace_late_steps,
                "final_ack_wait_s": self.final_ack_wait_s,
                "lock_time_s": self.lock_since, "locked_magnets": self.locked_magnets,
                "limits_reached": list((self.limit_hits or {}).values()),
                "faults_injected": [] if self.faults is None else self.faults.account(),
                "open_coils": [n for n, o in zip(self.all_names, getattr(self.plant, "open_coils", [])) if o],
                "names": self.all_names, "n_cars": self.n_cars}
        try:
            self._hist.close(meta)
        except HistoryError as exc:
            self.get_logger().error(f"history_file: cannot close: {exc}; the stream "
                                    f"{self.history_file}.part keeps what was flushed")

    def destroy_node(self):
        """Write the history, then destroy the data path, this node and the co-hosted ones."""
        try:
            self.write_history()
        finally:
            self.server.destroy()
            self.io.destroy_node()
            super().destroy_node()
            for o in self.others:
                o.destroy_node()


def _interrupted(node):
    node.status = "interrupted"


def main(args=None, make=None):
    """The ``plant`` executable; ``make`` (a host process, e.g. ``maglev_bringup loop``) builds the
    plant with its co-hosted nodes."""
    return run_node("plant", make or PlantNode, PlantNode.run, args, own_signals=True,
                    on_interrupt=_interrupted)


if __name__ == "__main__":
    sys.exit(main())
