"""``pd``, ``pid`` and ``controllers``: the per-frame gap controller nodes.

One node per maglev frame (parameter ``frame`` = 1..4), named
``maglev_{law}_frame{j}`` by ``maglev run``. ``pd`` and ``pid`` run one frame per
process (``ros2 run maglev_controller pd --ros-args -p frame:=2``); ``controllers``
hosts the four nodes ``maglev_{law}_frame1..4`` in one process (parameter ``law`` of
the process, ``--ros-args -p law:=pid``; each node reads its own section of a params
file) and serves them from one wait loop: one wake-up per step instead of four, which
is what ``maglev run`` starts.

On every ``/maglev/gaps`` message stamped t_k a node computes the four coil voltages of
its frame with a :mod:`maglev_controller.laws` law and publishes them on
``/maglev/frame{j}/voltage`` with the header of the gaps message it answers (stamp t_k, and
the run identity as frame_id: messages of another run are ignored and counted,
:mod:`maglev_interfaces.identity`). The feedforward R I0 follows the aero load
*stamped* at or before t_k (``/maglev/aero`` samples carry the sim time they apply
from, published ahead by the aero node); a gaps message whose load is not there yet is
held until it is, so the answer does not depend on when the load arrived. A gaps
message the plant says again (same stamp) is answered with the same voltages, without
advancing the law (the PID's integral advances by the stamp difference only).

Gains are ROS parameters (kp, kd, and ki for pid), changeable at runtime
(``ros2 param set /maglev_pd_frame1 kp 1500.0``); a non-finite or non-numeric value is
refused with a reason (the table :data:`maglev_controller.controller_params.CONTROLLER` gives
types and ranges); ``frame`` is read-only. The vehicle (for the feedforward) is the one the
plant declares on ``/maglev/loop``: gaps are held until that declaration is there. The node
declares its gains, latched, on ``/maglev/frame{j}/gains`` (std_msgs/String, JSON: frame, law,
kp, kd, ki, node, run) so a monitor can follow them.

Malformed gaps messages (wrong length, unknown names, NaN/inf, stale stamp) are
rejected, counted and logged (rate-limited); the node keeps running and reports the
counts on ``/diagnostics``.

A managed node (``rclpy.lifecycle``): ``ros2 lifecycle set NODE configure|activate|deactivate|
cleanup``. It answers only while ACTIVE, and only the gaps stamped inside its window
[``active_from_s``, ``active_until_s``) of sim time; the declaration says its state and window
(:mod:`maglev_interfaces.handover`), and the plant takes a frame's voltages at step k only from
the one controller whose declared window covers t_k. With ``autostart`` (the default) it
configures and activates itself at start-up, as every node of ``maglev run`` does. A handover of
frame j at sim time T: ``ros2 param set`` the outgoing node's ``active_until_s`` to T and start
the incoming one with ``active_from_s`` T (docs/interfaces.md, "Handing a frame over").
"""
from __future__ import annotations

import json
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from maglev_core.errors import MaglevError
from maglev_core.faults import reported_magnets_out
from maglev_core.model import Gains
from maglev_interfaces import contract, handover, lockstep
from maglev_interfaces.codecs import JointStateCodec, set_stamp
from maglev_interfaces.qos import qos_for
from maglev_interfaces.ros_node import (Rejects, SimClock, check_parameter_changes, declare_table,
                                        diagnostic_status, run_node)
from maglev_controller.controller_params import COMPOSED, CONTROLLER, frame_node_name, table_for

from .data_path import CarGroups, ControllerIO, LoadReader  # noqa: F401 (their home; imported from here)
from .laws import ControlLaw, make_law


class ControllerNode(LifecycleNode):
    """One frame's controller: parameters, gain declaration, lifecycle, diagnostics and the law.
    The data path (gaps in, voltages out) is driven by :class:`ControllerIO`."""

    def __init__(self, law_kind: str, node_name: str | None = None,
                 frame: int = CONTROLLER.default("frame"), car: int = CONTROLLER.default("car"),
                 n_cars: int = CONTROLLER.default("n_cars")):
        super().__init__(node_name or f"maglev_{law_kind}")
        self.sim_clock = SimClock(self)     # use_sim_time: the ROS clock follows the gaps stamps
        self._guard_change_state()
        self.table = table_for(law_kind)
        # a composed process gives each node its frame (and car) as the default (a params file
        # may still set it)
        defaults = {"frame": frame, "car": car, "n_cars": n_cars}
        P = declare_table(self, self.table if all(CONTROLLER.default(k) == v for k, v in defaults.items())
                          else self._with_defaults(defaults))
        self.frame, self.car = P["frame"], P["car"]
        self.n_cars = P["n_cars"] if self.car else 1
        if self.car > self.n_cars:
            raise MaglevError(f"parameters car and n_cars: car {self.car} of a train of {self.n_cars} cars")
        self.known_events = P["known_events"]
        if self.known_events and self.car:
            raise MaglevError("parameter known_events: a known event's feedforward models one car body on "
                              "its suspension; a car of a train (parameter car > 0) has none")
        from maglev_core.faults import FaultError, faults_from_json
        try:
            # delta0 of the TR08 bounds a bias; the plant checks the faults against its own vehicle
            self.faults = faults_from_json(P["faults_json"], "parameter faults_json")
        except FaultError as exc:
            raise MaglevError(str(exc)) from None
        self._magnets_out = ()      # the coils reported open by the step answered last
        #: sensor_dropout: this frame's gaps held at their last reading (steps, per magnet k)
        self.held_readings = [0] * contract.MAGNETS_PER_FRAME
        self._last_reading = None
        #: the answering slot of this frame in the plant's step (maglev_interfaces.lockstep)
        self.slot = self.frame if not self.car else (self.car, self.frame)
        self.run_id = P["run_id"]
        # the run answered (the declared one when run_id is ""; None until declared)
        self.run = self.run_id or None
        self.law_kind = law_kind
        self.gains = Gains(P["kp"], P["kd"], P.get("ki", 0.0))
        self.params = None          # the vehicle the plant declares on /maglev/loop
        self.law = None
        self.add_on_set_parameters_callback(self._on_params)
        self.sl = slice(4 * (self.frame - 1), 4 * self.frame)
        vt = contract.car_topic(contract.voltage_topic(self.frame), self.car)
        gt = contract.car_topic(contract.gains_topic(self.frame), self.car)
        self.gaps_topic = contract.car_topic(contract.GAPS, self.car)
        self.pub_v = self.create_publisher(JointState, contract.local(vt), qos_for(vt, "publisher"))
        self.pub_gains = self.create_publisher(String, contract.local(gt), qos_for(gt, "publisher"))
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos_for(contract.DIAGNOSTICS, "publisher"))
        self._publish_raw = self.pub_v.handle.publish_raw   # skip rclpy's type dispatch
        self.rejects = Rejects(self.get_logger())
        self.c_v = JointStateCodec(contract.frame_magnet_names(self.frame), fields=("effort",),
                                   frame_id=self.run or "")
        self.stamps = lockstep.AnswerStamps()
        self._last_v = self._last_effort = None
        #: set by a host that runs the plant's loop in this process (maglev_interfaces.lockstep
        #: StepServer.hand_over): called with each answer as it is published
        self.hand_over = None
        self.load_stamp = None
        self.waiting_for_load = 0
        self.n_answered = 0
        self.active = False               # the lifecycle state is ACTIVE
        self.window_ns = (handover.seconds_to_ns(P["active_from_s"]),
                          handover.seconds_to_ns(P["active_until_s"]) if P["active_until_s"] else None)
        self.seen_ns = None               # the latest gaps stamp offered (answered or not)
        self.create_timer(1.0, self._diagnostics)
        if P["autostart"]:
            self.trigger_configure()
            self.trigger_activate()         # declares the gains, active
        else:
            self._publish_gains()           # declared inactive until activated

    # ---- lifecycle ------------------------------------------------------
    def _guard_change_state(self):
        """A transition the current state does not have (``ros2 lifecycle set NODE configure``
        while ACTIVE) is answered ``success: false``, as rclcpp answers it: rclpy 7.1's
        change_state raises instead, which would end the node's service thread."""
        from rclpy._rclpy_pybind11 import RCLError
        srv = self._service_change_state
        inner = srv.callback

        def guarded(req, resp):
            try:
                return inner(req, resp)
            except RCLError as exc:
                self.get_logger().warning(f"lifecycle transition {req.transition.id} "
                                          f"{req.transition.label!r} refused: {exc}".strip())
                resp.success = False
                return resp
        srv.callback = guarded

    def on_configure(self, state):
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self.active = True
        self.stamps.reset()             # the PID's first step after a pause integrates nothing
        self._last_v = None
        self._publish_gains()
        self.get_logger().info(f"active: answers frame {self.frame} from {self.window_ns[0] * 1e-9:g} s"
                               + ("" if self.window_ns[1] is None else f" until {self.window_ns[1] * 1e-9:g} s"))
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        self.active = False
        self._publish_gains()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        self.active = False
        if self.law is not None:
            self.law.reset()
        self.stamps.reset()
        self._last_v = None
        self._publish_gains()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self.active = False
        self._publish_gains()
        return TransitionCallbackReturn.SUCCESS

    def covers(self, ns: int) -> bool:
        """Whether this node answers the gaps stamped ``ns`` (ACTIVE, inside its window)."""
        t0, t1 = self.window_ns
        return self.active and ns >= t0 and (t1 is None or ns < t1)

    def _with_defaults(self, defaults):
        """The table with ``defaults`` (frame, car) as this node's (a composed process)."""
        from dataclasses import replace
        from maglev_interfaces.parameters import ParameterTable
        rows = [replace(p, default=defaults[p.name]) if p.name in defaults else p for p in self.table]
        return ParameterTable(self.table.node, rows, self.table.summary)

    def set_run(self, run: str):
        """Answer the run ``run`` from now on (its gaps; voltages carry its identity)."""
        if run != self.run or self.c_v.frame_id != run:
            self.run = run
            self.c_v = JointStateCodec(contract.frame_magnet_names(self.frame), fields=("effort",),
                                       frame_id=run)
            self._last_v = None
            self.stamps.reset()
            if self.law is not None:
                self.law.reset()
            self._publish_gains()

    def set_vehicle(self, params):
        """The vehicle of the loop (from the plant's declaration): the law's feedforward needs it."""
        self.params = params
        self.law = make_law(self.law_kind, params, self.frame, self.gains)
        self.load_stamp = None

    @property
    def last_ns(self):
        return self.stamps.last_ns

    # ---- parameters ---------------------------------------------------
    def _on_params(self, params):
        result = check_parameter_changes(self.table, params)
        if not result.successful:
            return result
        g = {"kp": self.gains.kp, "kd": self.gains.kd, "ki": self.gains.ki}
        window = list(self.window_ns)
        for p in params:
            if p.name in ("kp", "kd", "ki"):
                g[p.name] = float(p.value)
            elif p.name in ("frame", "car", "n_cars"):
                return SetParametersResult(successful=False, reason=f"{p.name} cannot change at runtime")
            elif p.name in ("active_from_s", "active_until_s"):
                ns = handover.seconds_to_ns(p.value)
                if p.name == "active_until_s" and ns == 0:
                    window[1] = None
                    continue
                if self.seen_ns is not None and ns <= self.seen_ns:
                    # a window edge the frame has passed: the run could not say when it acted
                    return SetParametersResult(successful=False, reason=(
                        f"{p.name} {float(p.value):g} s is not ahead of the run: frame {self.frame} "
                        f"is at t = {self.seen_ns * 1e-9:.6f} s (a handover takes effect at a sim time "
                        "still to come)"))
                window[0 if p.name == "active_from_s" else 1] = ns
        if window[1] is not None and window[1] <= window[0]:
            return SetParametersResult(successful=False, reason=(
                f"active_until_s {window[1] * 1e-9:g} s must be after active_from_s {window[0] * 1e-9:g} s"))
        changed_window = tuple(window) != self.window_ns
        self.window_ns = tuple(window)
        if changed_window and all(p.name not in ("kp", "kd", "ki") for p in params):
            self._publish_gains(g)
            return result
        self.gains = Gains(**g)
        if self.law is not None:
            self.law.set_gains(self.gains)
        self.get_logger().info(f"gains now kp={g['kp']:g} kd={g['kd']:g} ki={g['ki']:g}")
        self._publish_gains(g)
        return result

    def declaration(self, g=None) -> dict:
        g = g or {"kp": self.gains.kp, "kd": self.gains.kd, "ki": self.gains.ki}
        t0, t1 = self.window_ns
        d = {"frame": self.frame, "law": self.law_kind, **g, "node": self.get_fully_qualified_name(),
             "run": self.run or "",
             **handover.window_fields(t0 * 1e-9, None if t1 is None else t1 * 1e-9, self.active)}
        if self.car:
            d["car"] = self.car
        return d

    def _publish_gains(self, g=None):
        """Declare the gains (latched), naming the run answered ("" before one is known; declared
        again when it is)."""
        self.pub_gains.publish(String(data=json.dumps(self.declaration(g))))

    # ---- data -----------------------------------------------------------
    def answer(self, ns, pos, vel, load_stamp, load, eq=None, known_ff=None, maybe_missing=True):
        """Answer the gaps stamped ``ns`` with the load stamped ``load_stamp`` (<= ns); ``eq``: the
        equilibrium of that load, computed once for every frame of the process; ``known_ff``: the
        16 voltage changes of the known events' feedforward for this step (None: no known events);
        ``maybe_missing`` False: the caller found no missing reading (NaN) in ``pos``, ``vel``."""
        if self.seen_ns is None or ns > self.seen_ns:
            self.seen_ns = ns
        if not self.covers(ns):
            return                  # not ACTIVE, or the step is outside the declared window
        kind = self.stamps.classify(ns)
        if kind == lockstep.AnswerStamps.AGAIN:
            # the plant said step k again (its first sample may not have got through): answer
            # it again with the same voltages, without advancing the law
            if self._last_v is not None:
                self._publish_raw(self._last_v)
                if self.hand_over is not None:
                    self.hand_over(self.slot, ns, self._last_v, self._last_effort)
            return
        if kind == lockstep.AnswerStamps.STALE:      # the message is old
            self.rejects.reject(self.gaps_topic, "stale stamp",
                                f"{ns * 1e-9:.6f} s after {self.stamps.last_ns * 1e-9:.6f} s")
            return
        if kind == lockstep.AnswerStamps.RESTART:    # clock jumped back by > 1 s: a new run
            self.rejects.reject(self.gaps_topic, "stale stamp",
                                f"{ns * 1e-9:.6f} s after {self.stamps.last_ns * 1e-9:.6f} s")
            self.law.reset()
            self.stamps.reset()
            self._last_reading = None             # a new run: no reading of the old one held
            self.held_readings = [0] * len(self.held_readings)
        out = reported_magnets_out(self.faults, ns * 1e-9) if self.faults else ()
        if out != self._magnets_out:
            # a reported open coil: the feedforward shares its frame's load from this step on
            self._magnets_out = out
            self.law.magnets_out = out
            self.load_stamp = None
        if load_stamp != self.load_stamp:
            self.take_load(load_stamp, load, eq, out)
        dt = self.stamps.dt(ns)
        p, d = pos[self.sl], vel[self.sl]
        if maybe_missing and (np.isnan(p).any() or np.isnan(d).any()):
            p, d = self._hold_missing(p, d)
        else:
            self._last_reading = (p, d)
        v = self.law.voltages(p, d, dt)
        if known_ff is not None:
            v = v + known_ff[self.sl]
        self._send(ns, v)

    def _send(self, ns, v, hand: bool = True):
        """Publish the answer to the stamp ``ns`` (the voltages ``v``), kept for a call said
        again; its CDR bytes. ``hand`` False: not handed to a co-hosting loop here (the caller
        hands the frames of a car together, :meth:`ControllerIO._answer_pd`)."""
        self._last_v = raw = self.c_v.encode_one(ns, v)
        self._last_effort = v
        self._publish_raw(raw)
        if hand and self.hand_over is not None:
            # co-hosted with the plant: the answer handed to its loop as well (its DDS copy,
            # for every other subscriber, is then not decoded there)
            self.hand_over(self.slot, ns, raw, v)
        self.n_answered += 1
        return raw

    def take_load(self, load_stamp, load, eq=None, out=(), current0=None):
        """The load stamped ``load_stamp`` applies from this step: the law's feedforward (with
        ``eq``, its equilibrium shared by the frames, and ``current0``, its currents with 0 for a
        NaN, shared too; ``out``: the magnets reported open)."""
        if out:
            self.law.set_load(load)
        elif eq is not None and type(self.law).set_load is ControlLaw.set_load:
            # what ControlLaw.set_load computes, from the equilibrium shared by the frames
            i0 = np.nan_to_num(eq.current[self.frame - 1], nan=0.0) if current0 is None else current0[self.frame - 1]
            self.law.feedforward = self.law.params.R * i0
        else:
            self.law.set_load(load)
        self.load_stamp = load_stamp

    def answer_with(self, ns, pos, vel, v, hand: bool = True):
        """:meth:`answer` of the new stamp ``ns`` with the voltages ``v`` its law gives, computed
        with the other frames' (:meth:`ControllerIO._answer_pd`, which checked what
        :meth:`answer` checks first: active, in the window, a new stamp, the load set, no fault);
        the answer's CDR bytes (``hand`` False: not handed over here, :meth:`_send`)."""
        if self.seen_ns is None or ns > self.seen_ns:
            self.seen_ns = ns
        self.stamps.dt(ns)
        self._last_reading = (pos[self.sl], vel[self.sl])
        return self._send(ns, v, hand)

    def _hold_missing(self, p, d):
        """sensor_dropout: a magnet's missing reading (NaN) is its last one (the nominal gap and
        rate 0 before any), each held step counted."""
        if self._last_reading is None:
            self._last_reading = (np.full(len(p), self.law.params.delta0), np.zeros(len(d)))
        lp, ld = self._last_reading
        miss = np.isnan(p) | np.isnan(d)
        for k in np.flatnonzero(miss):
            self.held_readings[k] += 1
        p, d = np.where(miss, lp, p), np.where(miss, ld, d)
        self._last_reading = (p, d)
        return p, d

    def _diagnostics(self):
        level = DiagnosticStatus.WARN if self.rejects.total or any(self.held_readings) else DiagnosticStatus.OK
        msg = (f"car {self.car} " if self.car else "") + \
            f"frame {self.frame} {self.law_kind}: answered {self.n_answered} gap messages"
        if self.rejects.total:
            msg += f", rejected {self.rejects.total}"
        vals = {"frame": self.frame, "car": self.car, "law": self.law_kind, "have_aero_load": self.load_stamp is not None,
                "gaps_held_waiting_for_load": self.waiting_for_load, "known_events": self.known_events,
                "kp": self.gains.kp,
                "kd": self.gains.kd, "ki": self.gains.ki, "answered": self.n_answered,
                "have_loop_declaration": self.params is not None,
                "lifecycle_active": self.active, "active_from_s": self.window_ns[0] * 1e-9,
                "held_readings": ",".join(str(n) for n in self.held_readings),
                "magnets_out_reported": ",".join(f"f{n // 4 + 1}m{n % 4 + 1}" for n in self._magnets_out),
                "active_until_s": None if self.window_ns[1] is None else self.window_ns[1] * 1e-9,
                **self.rejects.diagnostic_values()}
        if not self.active:
            msg += " (not active: answers nothing)"
        arr = DiagnosticArray()
        arr.header.frame_id = self.run or ""
        if self.last_ns is not None:
            set_stamp(arr.header.stamp, self.last_ns)
        arr.status = [diagnostic_status("maglev controller " + (f"car {self.car} " if self.car else "")
                                        + f"frame {self.frame}",
                                               self.get_name(), level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)


def _single(law_kind):
    ctl = ControllerNode(law_kind)
    return ControllerIO([ctl])


def composed():
    """The frame nodes of this process and their data path (also what a host process co-hosts:
    ``maglev_bringup loop``): maglev_{law}_frame1..4 (``law`` from -p law:=...), or with
    ``n_cars`` N > 1 the train's maglev_{law}_car{i}_frame{j}, one data path per car."""
    import rclpy.node
    probe = rclpy.node.Node("maglev_controllers", start_parameter_services=False, enable_rosout=False)
    try:
        P = declare_table(probe, COMPOSED)
    finally:
        probe.destroy_node()
    law, n, frames = P["law"], P["n_cars"], list(P["frames"])
    if not frames or any(not 1 <= j <= contract.N_FRAMES for j in frames) or len(set(frames)) != len(frames):
        raise MaglevError(f"parameter frames: expected distinct frame numbers 1..{contract.N_FRAMES}, got {frames}")
    if n == 1:
        nodes = [ControllerNode(law, frame_node_name(law, j), frame=j) for j in frames]
        return ControllerIO(nodes, io_suffix="_group_io")
    return CarGroups(ControllerIO([ControllerNode(law, frame_node_name(law, j, i), frame=j, car=i, n_cars=n)
                                   for j in frames], io_suffix="_group_io", shared_loads=True)
                     for i in range(1, n + 1))


def _main(make, args=None, name="controller"):
    return run_node(name, make, lambda host: host.spin(), args, own_signals="raise")


def main_pd(args=None):
    return _main(lambda: _single("pd"), args, "pd")


def main_pid(args=None):
    return _main(lambda: _single("pid"), args, "pid")


def main_controllers(args=None):
    return _main(composed, args, "controllers")


if __name__ == "__main__":
    sys.exit(main_pd())
