"""``monitor``: online stability monitor of the running loop.

Inputs: ``/maglev/gaps`` (sim time from their stamps), ``/maglev/aero`` and
``/maglev/speed``, the controllers' latched gain declarations
``/maglev/frame{j}/gains``, and the other nodes' ``/diagnostics`` (for their
rejected-message counts). Outputs: ``/diagnostics`` (status "maglev stability
monitor": level, a sentence, and values failure_mode, largest real part,
critical frequency, predicted critical speed, margin, measured verdict, first
failure; past_boundary_status, past_boundary_bifurcation and past_boundary: the nonlinear outcome
just past the predicted critical speed, a JSON list, computed once per loop in a worker process,
:mod:`maglev_monitor.past_worker`) and ``/maglev/monitor/eigenvalues`` (std_msgs/Float64MultiArray:
real and imaginary parts interleaved, continuous equivalents of the sampled
loop).

The loop's control rate, computation delay and vehicle come from the plant's latched
declaration ``/maglev/loop`` (for a log recorded before it existed: the rate and delay the
controllers declared with their gains); until one arrives the monitor predicts the continuous
loop of the installed vehicle. With no gain declaration it judges from the measurements only
and says so (WARN). Parameters: :data:`maglev_monitor.monitor_params.MONITOR`.

A train (``n_cars`` N > 1, docs/train.md): every car's gaps, load and gains are read under
``/maglev/car{i}/``; a step counts once the gaps of all N cars of its stamp are in, and the failure
names its car (:class:`maglev_monitor.train_monitor.TrainStabilityMonitor`).

Sim time comes only from the gaps stamps: the aero load and speed samples (stamped with
the sim time they apply from, published ahead by the aero node) take effect when the
gaps reach their stamp. The monitor reads the gaps RELIABLE and acknowledges on
``/maglev/progress`` (frame_id = its node name, stamp = the last gaps stamp it has
taken) every ``ack_period_steps`` gaps and whenever it has caught up, so a plant with
``ack_from: [maglev_monitor]`` never runs away from it. Its parameters are served by an
executor thread; its subscriptions live on the companion node ``maglev_monitor_io``.
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from maglev_core import jsonio
from maglev_core import model as core_model
from maglev_core.errors import MaglevError
from maglev_core.faults import reported_magnets_out
from maglev_core.model import Gains
from maglev_core.model.params import load_vehicle_params
from maglev_interfaces import contract, handover, identity, lockstep
from maglev_interfaces.codecs import JointStateCodec, set_stamp
from maglev_interfaces.inputs import CarInputs
from maglev_interfaces.qos import qos_for
from maglev_interfaces.ros_node import (Rejects, SimClock, check_parameter_changes, declare_table,
                                        diagnostic_status, io_node, run_node)
from maglev_interfaces.wait import Batcher, WaitLoop, take_all, take_raw

from .fault_watch import FaultWatch
from .monitor_core import ERROR, OK, WARN, StabilityMonitor
from .monitor_params import MONITOR
from .past_worker import PastWorker
from .train_steps import TrainSteps

EIGENVALUES_TOPIC = contract.MONITOR_EIGENVALUES
STATUS_NAME = "maglev stability monitor"
_LEVEL = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}
#: the largest gain magnitude a declaration may give (V/m, V s/m, V/(m s)): a loop beyond it is
#: no vehicle's, and its matrices overflow; a negative gain is predicted (it is unstable)
GAIN_LIMIT = 1.0e9


class MonitorNode(Node):
    def __init__(self):
        super().__init__("maglev_monitor")
        self.sim_clock = SimClock(self)     # use_sim_time: the ROS clock follows the gaps stamps
        P = declare_table(self, MONITOR)
        self._core_options = dict(update_rate_hz=P["update_rate_hz"], warn_margin_kmh=P["warn_margin_kmh"],
                                  window_s=P["window_s"], past_boundary=P["past_boundary"])
        # what lies past the boundary: a table per loop, computed in a worker process
        self.past = PastWorker() if P["past_boundary"] else None
        self.vehicle_file = None        # the loop's, once declared ("" = the installed TR08)
        self.params = load_vehicle_params(None)
        self.n_cars = P["n_cars"]
        self.cars = contract.cars_of(self.n_cars)
        from maglev_core.faults import FaultError, faults_from_json
        try:
            self.faults = faults_from_json(P["faults_json"], "parameter faults_json")
        except FaultError as exc:
            raise MaglevError(str(exc)) from None
        if self.faults and P["n_cars"] > 1:
            raise MaglevError("parameter faults_json: faults act on the lone car (n_cars 1), not a train")
        self.missing_readings = 0        # sensor_dropout: gaps the monitor held at their last reading
        self.core = self._make_core(self.params, None)
        self.stale_after, self.diag_period = P["stale_after_s"], P["diagnostics_period_s"]
        self.result_file = P["result_file"]
        # the plant never runs more than its window ahead: at most a quarter of it per nap
        self.batch = Batcher(P["batch_period_s"], contract.ACK_WINDOW_STEPS)
        self.add_on_set_parameters_callback(self._on_params)
        self.io = io_node(self)
        reader = lambda t, msg_type, **kw: self.io.create_subscription(  # noqa: E731
            msg_type, contract.local(t), lambda m: None, qos_for(t, "reader", **kw), **(
                {"raw": True} if msg_type is JointState else {}))
        # the gaps RELIABLE with a deep queue: the plant waits for our acknowledgements, so
        # nothing is overwritten; the queue covers the acknowledgement window many times
        ct = contract.car_topic
        self.gaps_topics = [ct(contract.GAPS, i) for i in self.cars]
        self.subs_gaps = [reader(t, JointState, depth=1000) for t in self.gaps_topics]
        self.sub_gaps = self.subs_gaps[0]
        self.aero_topics = [ct(contract.AERO, i) for i in self.cars]
        self.subs_aero = [reader(t, WrenchStamped) for t in self.aero_topics]
        self.sub_speed = reader(contract.SPEED, TwistStamped)
        # gains by (car, frame) (car 0: the lone car)
        self.sub_gains = {(i, j): reader(ct(contract.gains_topic(j), i), String) for i in self.cars
                          for j in range(1, 5)}
        self.sub_diag = reader(contract.DIAGNOSTICS, DiagnosticArray)
        self.rejects = Rejects(self.get_logger())
        self.loop_decl = lockstep.LoopListener(self.io, self.rejects, P["run_id"])
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos_for(contract.DIAGNOSTICS, "publisher"))
        self.ack = lockstep.Acknowledger(self, period_steps=P["ack_period_steps"], run=P["run_id"])
        # latched history: a recorder or plot tool joining late still gets the track
        self.pub_eig = self.create_publisher(Float64MultiArray, contract.local(EIGENVALUES_TOPIC),
                                             qos_for(EIGENVALUES_TOPIC, "publisher"))
        self.pub_state = self.create_publisher(JointState, contract.local(contract.MONITOR_STATE),
                                               qos_for(contract.MONITOR_STATE, "publisher"))
        # fault detection and isolation (the lone car): currents and voltages beside the gaps
        self.fault_watch = (FaultWatch(self.io, self.rejects) if self.n_cars == 1 and P["fault_detection"]
                            else None)
        self.loop = WaitLoop(self.io, [*self.subs_gaps, *self.subs_aero, self.sub_speed, self.sub_diag,
                                       self.loop_decl.sub, *self.sub_gains.values(),
                                       *(self.fault_watch.subscriptions if self.fault_watch else [])])
        self._gaps_ptrs = {s.handle.pointer for s in self.subs_gaps}
        self._partial = TrainSteps(self.n_cars)   # a train: each car's gaps of a stamp, until all are in
        self.c_gaps = JointStateCodec(contract.magnet_names(), frame_id=P["run_id"])
        self.prediction_errors = 0
        self.index = {n: i for i, n in enumerate(contract.magnet_names())}
        self.declared = {}         # (car, frame) -> (gains, rate, delay) of the frame's driver now
        # every controller's declaration per frame, and which one drives it at the sim time
        # (maglev_interfaces.handover): the loop predicted is the one that runs at that time
        self.declarations = handover.Roster()
        self._decl_values = {}     # (key, node) -> (gains, rate, delay)
        self._decl_dirty = False
        self._decl_next_edge = 0
        self.drivers = {}          # (car, frame) -> node driving it now
        self.handovers = []        # {"t_s", "frame", "car", "from", "to"}
        self.others_rejected = {}
        self.sim_t = 0.0
        self.sim_ns = 0
        self.last_gaps_wall = None
        self.n_gaps = 0
        # stamped inputs (the load and speed of a stamp, this run's; a train's: each car's load
        # with the train's speed), applied at their stamp
        self.car_inputs = CarInputs(self.rejects, self.loop_decl.ours, self.aero_topics)
        self.inputs = self.car_inputs.cars[0]
        self._in_i = -1
        self._last_diag = -math.inf
        self._reported_first = False
        self._t_start = time.monotonic()

    def _make_core(self, params, rate):
        if self.n_cars == 1:
            core = StabilityMonitor(params, rate, **self._core_options)
            if getattr(self, "faults", ()):
                core.set_magnets_out(reported_magnets_out(self.faults, 0.0))   # out from the start
            return core
        from .train_monitor import TrainStabilityMonitor
        return TrainStabilityMonitor(params, rate, self.n_cars, **self._core_options)

    def _on_params(self, params):
        result = check_parameter_changes(MONITOR, params)
        if result.successful:
            for p in params:
                if p.name == "stale_after_s":
                    self.stale_after = float(p.value)
                elif p.name == "diagnostics_period_s":
                    self.diag_period = float(p.value)
        return result

    # ---- inputs -------------------------------------------------------------
    def _on_gains(self, key, m):
        car, j = key
        topic = contract.car_topic(contract.gains_topic(j), car)
        try:
            d = json.loads(m.data)
            if not isinstance(d, dict):
                raise TypeError(f"expected a JSON object, got {type(d).__name__}")
            vals = [float(d["kp"]), float(d["kd"]), float(d.get("ki", 0.0))]
            delay = int(d.get("delay_samples", 0) or 0)
        except (ValueError, KeyError, TypeError, OverflowError) as exc:
            self.rejects.reject(topic, "malformed declaration", str(exc))
            return
        if not self.loop_decl.ours(str(d.get("run", ""))):
            self.rejects.ignore(topic, "another run", repr(d.get("run")))
            return
        bad = [f"{k}={v!r}" for k, v in zip(("kp", "kd", "ki"), vals)
               if not (math.isfinite(v) and abs(v) <= GAIN_LIMIT)]
        if bad or delay < 0:
            self.rejects.reject(topic, "gain out of range",
                                ", ".join(bad) or f"delay_samples={delay}"
                                + f" (finite, |gain| <= {GAIN_LIMIT:g})")
            return
        g = Gains(*vals)
        try:
            decl = handover.parse_declaration(m.data)
        except handover.DeclarationError as exc:
            self.rejects.reject(topic, "malformed declaration", str(exc))
            return
        # a log recorded before /maglev/loop: the controllers declared the rate and delay
        self.declarations.add(key, decl)
        self._decl_values[(key, decl.node)] = (g, d.get("control_rate_hz"), delay)
        self._decl_dirty = True
        self._select_drivers(self.sim_ns)

    def _select_drivers(self, t_ns):
        """Each frame's declaration that covers the sim time ``t_ns`` (its window; none covering:
        the one that starts latest, a frame between two drivers), and re-predict when one changed."""
        if not self._decl_dirty and t_ns < self._decl_next_edge:
            return
        changed = False
        for key in self.declarations.by_slot:
            d = self.declarations.latest(key, t_ns)
            value = self._decl_values[(key, d.node)]
            if self.declared.get(key) != value:
                self.declared[key] = value
                changed = True
            if self.drivers.get(key, d.node) != d.node:
                self.handovers.append({"t_s": t_ns * 1e-9, "car": key[0], "frame": key[1],
                                       "from": self.drivers[key], "to": d.node})
                self.get_logger().info(f"frame {key[1]}: now {d.node}'s declaration (t = {t_ns * 1e-9:.6f} s)")
            self.drivers[key] = d.node
        self._decl_dirty = False
        edge = self.declarations.next_edge(t_ns)
        self._decl_next_edge = 1 << 62 if edge is None else edge
        if changed:
            self._apply_loop()

    def _on_loop(self):
        """The plant declared its loop: its vehicle, rate, delay and run."""
        decl = self.loop_decl.declaration
        if decl.n_cars != self.n_cars:
            self.rejects.reject(contract.LOOP, "another number of cars",
                                f"the plant declares {decl.n_cars} cars, this monitor has n_cars {self.n_cars}")
            self.get_logger().error(f"the plant runs {decl.n_cars} cars, this monitor's n_cars is {self.n_cars}: "
                                    "its predictions are not of that loop", throttle_duration_sec=5.0)
        if self.c_gaps.frame_id != decl.run:
            self.c_gaps = JointStateCodec(contract.magnet_names(), frame_id=decl.run)
            self.ack.set_run(decl.run)
            if not self.loop_decl.fixed_run:
                self.car_inputs.reset()    # a new run: its own inputs from its start
                self._in_i = -1
                self._partial.clear()
        if decl.vehicle_file != self.vehicle_file:
            try:
                params = load_vehicle_params(decl.vehicle_file or None)
            except MaglevError as exc:
                self.rejects.reject(contract.LOOP, "unreadable vehicle file", str(exc))
                self.get_logger().error(f"the plant's vehicle file cannot be read here: {exc}; "
                                        "predicting for the installed vehicle")
                params = None
            if params is not None:
                self.vehicle_file, self.params = decl.vehicle_file, params
                old = self.core
                self.core = self._make_core(params, decl.control_rate_hz)
                if self.n_cars == 1:
                    self.core.set_load(old.load)
                else:
                    self.core.set_loads(old.loads)
                self.core.set_speed(old.speed_mps)
        self._apply_loop()         # the declared rate and delay, whatever the vehicle
        if self.fault_watch is not None:
            self.fault_watch.configure(self.params, decl)     # (its run: the declared one)

    def _apply_loop(self):
        """The model of the loop that runs: the declared gains of every frame (a frame not
        declared yet takes frame 1's, or the first one's), at the plant's rate and delay."""
        decl = self.loop_decl.declaration
        if not self.declared:
            gains = None
        else:
            # a frame not declared yet takes its car's frame 1, or the first declared one
            first = next(iter(self.declared.values()))
            per_car = []
            for i in self.cars:
                own = self.declared.get((i, 1)) or next(
                    (v for (c, _), v in self.declared.items() if c == i), first)
                per_car.append(core_model.LoopGains.per_frame(
                    [self.declared.get((i, j), own)[0] for j in range(1, 5)]))
            gains = per_car[0] if self.n_cars == 1 else per_car
        if decl is not None:
            rate, delay = decl.control_rate_hz, decl.delay_samples
        elif self.declared:
            first = self.declared.get((self.cars[0], 1)) or next(iter(self.declared.values()))
            rate, delay = first[1], first[2]
        else:
            rate, delay = self.core.control_rate_hz, self.core.delay_samples
        self.core.set_loop(gains, rate, delay)

    def _on_diag(self, arr):
        if not self.loop_decl.ours(arr.header.frame_id):
            self.rejects.ignore(contract.DIAGNOSTICS, "another run")
            return
        for s in arr.status:
            if s.name == STATUS_NAME:
                continue
            for kv in s.values:
                if kv.key == "rejected_total":
                    try:
                        self.others_rejected[s.name] = int(kv.value)
                    except ValueError:
                        self.rejects.reject(contract.DIAGNOSTICS, "malformed rejected_total",
                                            f"{s.name}: {kv.value!r}")

    def _apply_inputs(self, t_ns):
        """The aero load and speed stamped at or before t_ns (the gaps' sim time; a train's: every
        car's latest load)."""
        if self.n_cars > 1:
            inp = self.car_inputs
            idx = inp.at(t_ns)
            if idx is None:
                return
            if inp.stamps(idx) != self._in_i:
                self._in_i = inp.stamps(idx)
                self.core.set_loads(inp.loads(idx))
                self.core.set_speed(inp.speed(idx))
            inp.forget_before(idx)
            return
        inp = self.inputs
        i = inp.at(t_ns)
        if i >= 0 and i != self._in_i:
            self._in_i = i
            self.core.set_load(inp.loads[i])
            self.core.set_speed(inp.speeds[i])
        if i >= 0:
            self._in_i = inp.forget_before(i)

    def _drain(self, ready):
        ptr = lambda s: s.handle.pointer  # noqa: E731
        if ptr(self.loop_decl.sub) in ready and self.loop_decl.poll():
            self._on_loop()
        if ptr(self.sub_speed) in ready:
            for m in take_raw(self.sub_speed, TwistStamped):
                self.car_inputs.add_speed(m, self.sim_ns)
        for n, sub in enumerate(self.subs_aero):
            if ptr(sub) in ready:
                for m in take_raw(sub, WrenchStamped):
                    self.car_inputs.add_load(n, m, self.sim_ns)
        self._apply_inputs(self.sim_ns)
        for key, sub in self.sub_gains.items():
            if ptr(sub) in ready:
                for m in take_all(sub, String):
                    self._on_gains(key, m)
        if ptr(self.sub_diag) in ready:
            for m in take_all(self.sub_diag, DiagnosticArray):
                self._on_diag(m)
        if self.fault_watch is not None:
            self._found(self.fault_watch.drain(ready, ptr))
        if not self._gaps_ptrs.isdisjoint(ready):
            for n, (topic, sub) in enumerate(zip(self.gaps_topics, self.subs_gaps)):
                if ptr(sub) not in ready:
                    continue
                for raw in take_raw(sub, JointState):
                    if self.loop_decl.run is not None and not self.c_gaps.frame_ok(raw):
                        self.rejects.ignore(topic, "another run")
                        continue
                    ns, vals, why = self.c_gaps.decode(raw, fields=("position", "velocity"), index=self.index,
                                                       missing_ok=True)
                    if why:
                        self.rejects.reject(topic, why.split(":")[0], why)
                        continue
                    if self.n_cars == 1:
                        if self.fault_watch is not None:
                            self._found(self.fault_watch.take_gaps(ns, vals["position"], vals["velocity"]))
                        self._take_gaps(ns, vals["position"])
                    else:
                        self._take_car_gaps(n, ns, vals["position"])

    def _take_car_gaps(self, n, ns, gaps):
        """Car n's gaps of stamp ns (0-based): the step is taken once every car's are in
        (:class:`maglev_monitor.train_steps.TrainSteps`; a stamp given up is counted)."""
        if self.n_gaps and self.sim_ns - 1_000_000_000 <= ns <= self.sim_ns and ns not in self._partial:
            return                               # a step the plant said again, taken already
        complete, given_up = self._partial.add(n, ns, gaps)
        for t, missing in given_up:
            self.rejects.reject(self.gaps_topics[missing], "incomplete step",
                                f"stamp {t * 1e-9:.6f} s: not every car's gaps")
        if complete is not None:
            self._take_gaps(*complete)

    def _take_gaps(self, ns, gaps):
        miss = np.isnan(gaps)
        if miss.any():
            # a dropped sensor (NaN: no reading): its last reading stands in, counted
            held = getattr(self, "_last_gaps", None)
            gaps = np.where(miss, held if held is not None else np.nanmean(gaps), gaps)
            self.missing_readings += int(miss.sum())
        self._last_gaps = gaps
        if ns != self.sim_ns or not self.n_gaps:
            self._apply_inputs(ns)
            self._select_drivers(ns)
            if self.faults:
                self.core.set_magnets_out(reported_magnets_out(self.faults, ns * 1e-9))
        self.sim_ns = ns
        self.sim_t = ns * 1e-9
        self.core.add_gaps(self.sim_t, gaps)
        self.last_gaps_wall = time.monotonic()
        self.n_gaps += 1
        self.ack.took(ns)

    # ---- outputs ------------------------------------------------------------
    def _publish_eigenvalues(self):
        lam = self.core.state.eigenvalues
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=identity.eigenvalue_label(self.loop_decl.run or ""),
                                              size=len(lam), stride=2 * len(lam)),
                          MultiArrayDimension(label="re,im", size=2, stride=2)]
        msg.data = [x for z in lam for x in (float(z.real), float(z.imag))]
        self.pub_eig.publish(msg)
        self._publish_state()

    def _publish_state(self):
        """The verdict as numbers a plot takes (contract.MONITOR_STATE), at sim time."""
        msg = JointState()
        msg.header.frame_id = self.loop_decl.run or ""
        set_stamp(msg.header.stamp, int(round(self.sim_t * 1e9)))
        msg.name = list(contract.MONITOR_STATE_NAMES)
        msg.position = self.core.plot_values()
        self.pub_state.publish(msg)

    def _found(self, findings):
        """Faulty parts just named: said at once (log and /diagnostics)."""
        for f in findings:
            est = "" if f.estimate is None else f", estimate {f.estimate * 1e3:+.3f} mm"
            self.get_logger().error(f"fault: {f.kind} of {f.part} at t = {f.detected_t_s:.3f} s{est}")
        if findings:
            self._diagnostics(force=True)

    def _fault_text(self) -> str:
        fs = self.fault_watch.findings if self.fault_watch is not None else []
        return "; ".join(f"{f.kind.replace('_', ' ')} of {f.part} at {f.detected_t_s:.3f} s"
                         + ("" if f.estimate is None else f" ({f.estimate * 1e3:+.3f} mm)") for f in fs)

    def _diagnostics(self, force=False):
        now = time.monotonic()
        if not force and now - self._last_diag < self.diag_period:
            return
        self._last_diag = now
        s = self.core.state
        level, message = _LEVEL[s.level], s.message
        stale = self.last_gaps_wall is None or now - self.last_gaps_wall > self.stale_after
        if stale:
            if level == DiagnosticStatus.OK:
                level = DiagnosticStatus.WARN
            message = ("no gaps received yet; " if self.last_gaps_wall is None else
                       f"gaps stale for {now - self.last_gaps_wall:.1f} s; ") + message
        vals = {**self.core.values(), "sim_time_s": self.sim_t, "gaps_received": self.n_gaps,
                "inputs_stale": stale, "eigen_updates": self.core.n_updates,
                **self.rejects.diagnostic_values(), "prediction_errors": self.prediction_errors,
                "rejected_by_other_nodes": json.dumps(self.others_rejected, sort_keys=True),
                "frame_drivers": json.dumps(self._driver_names()), "handovers": len(self.handovers),
                "missing_readings": self.missing_readings}
        if vals.get("past_boundary") is not None:
            vals["past_boundary"] = json.dumps(vals["past_boundary"])
        if self.fault_watch is not None:
            fv = self.fault_watch.values()
            vals.update(fv, faults=json.dumps(fv["faults"]))
            if fv["faults"]:
                level = DiagnosticStatus.ERROR
                message = "FAULT: " + self._fault_text() + "; " + message
        arr = DiagnosticArray()
        arr.header.frame_id = self.loop_decl.run or ""
        set_stamp(arr.header.stamp, int(self.sim_t * 1e9))
        arr.status = [diagnostic_status(STATUS_NAME, "maglev_monitor", level, message, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)

    def spin(self):
        while True:
            ready = self.loop.wait(0.1)
            if ready:
                self._drain(ready)
                self.sim_clock.advance(self.sim_ns)
                self.ack.flush()            # all that was taken, before the work below or a nap
            # sim time only from the gaps stamps (a gain change is shown at once by the core);
            # while no gaps flow (no plant yet, a paused log) sim time stands still, and an input
            # that changed is shown at once rather than held back by the sim-time rate limit
            idle = self.last_gaps_wall is None or time.monotonic() - self.last_gaps_wall > self.stale_after
            updated = False
            try:
                updated = (self.core.update_now if idle else self.core.update_model)(self.sim_t)
                if updated:
                    self._publish_eigenvalues()
            except (ValueError, ArithmeticError, MaglevError) as exc:
                # a loop the model cannot take (never a reason to stop watching): said and counted
                self.prediction_errors += 1
                self.get_logger().error(f"prediction failed: {type(exc).__name__}: {exc}",
                                        throttle_duration_sec=5.0)
            if self.past is not None and self.past.poll(self.core):
                self._diagnostics(force=True)      # the table is in: said at once
            if not updated:
                # one of the two computations a pass (a train's each takes milliseconds): the
                # gaps that came meanwhile are taken and acknowledged between them
                self.core.judge_measurement(self.sim_t)
            f = self.core.state.first_failure
            if f is not None and not self._reported_first:
                self._reported_first = True
                self.get_logger().warning(f"{f.mode} first at {f.speed_kmh:.1f} km/h, "
                                          f"t = {f.sim_time_s:.3f} s ({f.source})")
                self._diagnostics(force=True)
            self._diagnostics()
            if ready and not self._gaps_ptrs.isdisjoint(ready):
                self.batch.nap(self.n_gaps)

    def _driver_names(self) -> dict:
        """``frame{j}`` (a train's ``car{i}/frame{j}``) -> the node whose declaration the
        prediction uses now."""
        return {handover.slot_name((c, j) if c else j): n for (c, j), n in sorted(self.drivers.items())}

    def write_result(self):
        if not self.result_file:
            return
        out = {**self.core.values(), "message": self.core.state.message, "sim_time_s": self.sim_t,
               "level": self.core.state.level, "gaps_received": self.n_gaps,
               "eigen_updates": self.core.n_updates, "rejected": self.rejects.as_dict(),
               "ignored": self.rejects.ignored_dict(), "prediction_errors": self.prediction_errors,
               "rejected_by_other_nodes": self.others_rejected,
               "frame_drivers": self._driver_names(), "handovers": self.handovers,
               "missing_readings": self.missing_readings,
               **(self.fault_watch.values() if self.fault_watch is not None else {"faults": []})}
        # written whole or not at all (a full disk leaves no empty or cut file): a sibling, renamed
        tmp = self.result_file + ".tmp"
        try:
            with open(tmp, "w") as f:
                f.write(jsonio.dumps(out, indent=1))
            os.replace(tmp, self.result_file)
        except OSError as exc:
            self.get_logger().error(f"result_file {self.result_file}: cannot write: {exc}")
            try:
                os.unlink(tmp)
            except OSError:
                pass

    def destroy_node(self):
        try:
            if self.past is not None:
                self.past.poll(self.core)
                self.past.finish(self.core)        # the result holds the table of the loop that ran
            self.write_result()
        finally:
            if self.past is not None:
                self.past.close()
            self.loop.destroy()
            self.io.destroy_node()
            super().destroy_node()


def main(args=None):
    return run_node("monitor", MonitorNode, MonitorNode.spin, args, own_signals="raise")


if __name__ == "__main__":
    import sys
    sys.exit(main())
