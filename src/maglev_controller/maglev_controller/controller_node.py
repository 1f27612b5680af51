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
``/maglev/frame{j}/voltage`` stamped t_k. The feedforward R I0 follows the aero load
*stamped* at or before t_k (``/maglev/aero`` samples carry the sim time they apply
from, published ahead by the aero node); a gaps message whose load is not there yet is
held until it is, so the answer does not depend on when the load arrived. A gaps
message the plant says again (same stamp) is answered with the same voltages, without
advancing the law (the PID's integral advances by the stamp difference only).

Gains are ROS parameters (kp, kd, and ki for pid), changeable at runtime
(``ros2 param set /maglev_pd_frame1 kp 1500.0``); a non-finite or non-numeric value is
refused with a reason. ``frame``, ``control_rate_hz``, ``delay_samples`` and
``vehicle_file`` are read-only. The node declares its gains, latched, on
``/maglev/frame{j}/gains`` (std_msgs/String, JSON: frame, law, kp, kd, ki,
control_rate_hz, delay_samples, node) so a monitor can follow them.

Malformed gaps messages (wrong length, unknown names, NaN/inf, stale stamp) are
rejected, counted and logged (rate-limited); the node keeps running and reports the
counts on ``/diagnostics``.
"""
from __future__ import annotations

import bisect
import json
import math
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from maglev_interfaces import contract
from maglev_interfaces import ros_io
from maglev_core import model as core_model
from maglev_core.model import AeroLoad, Gains
from maglev_core.model.params import ParameterError, load_vehicle_params

from .laws import ControlLaw, make_law


class ControllerNode(Node):
    """One frame's controller: parameters, gain declaration, diagnostics and the law. The
    data path (gaps in, voltages out) is driven by :class:`ControllerIO`."""

    def __init__(self, law_kind: str, node_name: str | None = None, frame: int = 1):
        super().__init__(node_name or f"maglev_{law_kind}")
        D = lambda name, default, desc, **kw: ros_io.declare(self, name, default, desc, **kw)  # noqa: E731
        frame = D("frame", int(frame), "maglev frame j this node controls (1 = front)", lo=1, hi=4)
        if not isinstance(frame, int) or not 1 <= frame <= 4:
            raise ValueError(f"parameter frame: expected an integer 1..4, got {frame!r}")
        self.frame = frame
        self.law_kind = law_kind
        self.params = load_vehicle_params(D("vehicle_file", "", "vehicle parameter file (\"\" = TR08)") or None)
        kp = float(D("kp", 1800.0, "proportional gain (V/m)", read_only=False))
        kd = float(D("kd", 200.0, "derivative gain (V s/m)", read_only=False))
        ki = float(D("ki", 50.0, "integral gain (V/(m s))", read_only=False)) if law_kind == "pid" else 0.0
        self.control_rate = float(D("control_rate_hz", 1000.0, "control rate the gains are meant for (Hz)",
                                    lo=1e-3, hi=1e6))
        self.delay_samples = int(D("delay_samples", 0, "computation delay d of the loop (samples): "
                                   "the plant applies the answer to step k from step k + d", lo=0, hi=10**6))
        self.law = make_law(law_kind, self.params, frame, Gains(kp, kd, ki))
        self.add_on_set_parameters_callback(self._on_params)
        self.sl = slice(4 * (frame - 1), 4 * frame)
        self.pub_v = self.create_publisher(JointState, contract.local(contract.voltage_topic(frame)),
                                           ros_io.source_qos())
        self.pub_gains = self.create_publisher(String, contract.local(contract.gains_topic(frame)),
                                               ros_io.latched_qos())
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", ros_io.source_qos())
        self._publish_raw = self.pub_v.handle.publish_raw   # skip rclpy's type dispatch
        self.rejects = ros_io.Rejects(self.get_logger())
        self.c_v = ros_io.JointStateCodec(contract.frame_magnet_names(frame), fields=("effort",))
        self.last_ns = None
        self._last_v = None
        self.load_stamp = None
        self.waiting_for_load = 0
        self.n_answered = 0
        self.create_timer(1.0, self._diagnostics)
        self._publish_gains()

    # ---- parameters ---------------------------------------------------
    def _on_params(self, params):
        g = {"kp": self.law.gains.kp, "kd": self.law.gains.kd, "ki": self.law.gains.ki}
        for p in params:
            if p.name in ("kp", "kd", "ki"):
                if p.name == "ki" and self.law_kind == "pd":
                    return SetParametersResult(successful=False,
                                               reason="ki: a pd controller has no integral gain")
                v = p.value
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    return SetParametersResult(successful=False,
                                               reason=f"{p.name}: expected a number, got {v!r}")
                if not math.isfinite(float(v)):
                    return SetParametersResult(successful=False,
                                               reason=f"{p.name}: must be finite, got {v!r}")
                g[p.name] = float(v)
            elif p.name in ("frame", "vehicle_file", "control_rate_hz", "delay_samples"):
                return SetParametersResult(successful=False,
                                           reason=f"{p.name} cannot change at runtime")
        self.law.set_gains(Gains(**g))
        self.get_logger().info(f"gains now kp={g['kp']:g} kd={g['kd']:g} ki={g['ki']:g}")
        self._publish_gains(g)
        return SetParametersResult(successful=True)

    def declaration(self, g=None) -> dict:
        g = g or {"kp": self.law.gains.kp, "kd": self.law.gains.kd, "ki": self.law.gains.ki}
        return {"frame": self.frame, "law": self.law_kind, **g, "control_rate_hz": self.control_rate,
                "delay_samples": self.delay_samples, "node": self.get_fully_qualified_name()}

    def _publish_gains(self, g=None):
        self.pub_gains.publish(String(data=json.dumps(self.declaration(g))))

    # ---- data -----------------------------------------------------------
    def answer(self, ns, pos, vel, load_stamp, load, eq=None):
        """Answer the gaps stamped ``ns`` with the load stamped ``load_stamp`` (<= ns); ``eq``: the
        equilibrium of that load, computed once for every frame of the process."""
        if self.last_ns is not None and ns <= self.last_ns:
            if ns < self.last_ns:   # the plant restarted or the message is old
                self.rejects.reject(contract.GAPS, "stale stamp",
                                    f"{ns * 1e-9:.6f} s after {self.last_ns * 1e-9:.6f} s")
                if self.last_ns - ns < 10**9:
                    return
                self.law.reset()    # clock jumped back by > 1 s: a new run
                self.last_ns = None
            else:
                # the plant said step k again (its first sample may not have got through):
                # answer it again with the same voltages, without advancing the law
                if self._last_v is not None:
                    self._publish_raw(self._last_v)
                return
        if load_stamp != self.load_stamp:
            if eq is not None and type(self.law).set_load is ControlLaw.set_load:
                # what ControlLaw.set_load computes, from the equilibrium shared by the frames
                self.law.feedforward = self.law.params.R * np.nan_to_num(eq.current[self.frame - 1], nan=0.0)
            else:
                self.law.set_load(load)
            self.load_stamp = load_stamp
        dt = 0.0 if self.last_ns is None else (ns - self.last_ns) * 1e-9
        self.last_ns = ns
        v = self.law.voltages(pos[self.sl], vel[self.sl], dt)
        self._last_v = self.c_v.encode(ns, effort=v)
        self._publish_raw(self._last_v)
        self.n_answered += 1

    def _diagnostics(self):
        level = DiagnosticStatus.WARN if self.rejects.total else DiagnosticStatus.OK
        msg = f"frame {self.frame} {self.law_kind}: answered {self.n_answered} gap messages"
        if self.rejects.total:
            msg += f", rejected {self.rejects.total}"
        vals = {"frame": self.frame, "law": self.law_kind, "have_aero_load": self.load_stamp is not None,
                "gaps_held_waiting_for_load": self.waiting_for_load, "kp": self.law.gains.kp,
                "kd": self.law.gains.kd, "ki": self.law.gains.ki, "answered": self.n_answered,
                "delay_samples": self.delay_samples, "rejected_total": self.rejects.total}
        for (topic, reason), n in list(self.rejects.counts.items()):
            vals[f"rejected {topic} {reason}"] = n
        arr = DiagnosticArray()
        if self.last_ns is not None:
            ros_io.set_stamp(arr.header.stamp, self.last_ns)
        arr.status = [ros_io.diagnostic_status(f"maglev controller frame {self.frame}",
                                               self.get_name(), level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)


class ControllerIO:
    """The data path of one or more frame controllers in one process: one companion node with
    one gaps and one aero subscription, one wait loop, every frame answered per wake-up."""

    #: stamped loads kept (the aero node publishes at 100 Hz, a few periods ahead)
    KEEP_LOADS = 256

    def __init__(self, controllers, io_suffix="_io"):
        self.controllers = list(controllers)
        first = self.controllers[0]
        self.io = ros_io.io_node(first, io_suffix)
        q = ros_io.sensor_qos()
        self.sub_gaps = self.io.create_subscription(JointState, contract.local(contract.GAPS),
                                                    lambda m: None, q, raw=True)
        self.sub_aero = self.io.create_subscription(WrenchStamped, contract.local(contract.AERO),
                                                    lambda m: None, ros_io.state_qos())
        self.names = contract.magnet_names()
        self.index = {n: i for i, n in enumerate(self.names)}
        self.c_gaps = ros_io.JointStateCodec(self.names, fields=("position", "velocity"))
        self.load_t = []          # stamps (ns), increasing
        self.loads = []           # AeroLoad at each stamp
        self.pending = []         # raw gaps waiting for their load
        self.rejects = first.rejects
        self._eq_stamp, self._eq = None, None    # the equilibrium of the load applied now
        self._p_aero = self.sub_aero.handle.pointer

    def _on_aero(self, m):
        lift, mom = m.wrench.force.z, m.wrench.torque.y
        if not (math.isfinite(lift) and math.isfinite(mom)):
            for c in self.controllers:
                c.rejects.reject(contract.AERO, "non-finite value", f"lift={lift}, moment={mom}")
            return
        t = ros_io.stamp_to_ns(m.header.stamp)
        if self.load_t and t <= self.load_t[-1]:
            if t == self.load_t[-1]:
                return                      # the same sample again (a late-joiner replay)
            if self.load_t[-1] - t > 10**9:  # the clock went back by > 1 s: a new run
                self.load_t, self.loads = [], []
            else:
                return
        self.load_t.append(t)
        self.loads.append(AeroLoad(float(lift), float(mom)))
        if len(self.load_t) > 2 * self.KEEP_LOADS:
            del self.load_t[:self.KEEP_LOADS]
            del self.loads[:self.KEEP_LOADS]

    def _serve(self, raw):
        """Answer one gaps message; False when its load is not there yet (keep it)."""
        ns, vals, why = self.c_gaps.decode(raw, index=self.index)
        if why:
            self.rejects.reject(contract.GAPS, why.split(":")[0], why)
            return True
        if not self.load_t or self.load_t[-1] < ns:
            return False            # the load for t_k has not arrived: hold the gaps
        i = bisect.bisect_right(self.load_t, ns) - 1
        if i < 0:
            return False            # only loads stamped after t_k: wait for the run's own
        pos, vel = vals["position"], vals["velocity"]
        if self._eq_stamp != self.load_t[i]:
            self._eq_stamp = self.load_t[i]
            self._eq = core_model.equilibrium(self.controllers[0].params, self.loads[i])
        for c in self.controllers:
            c.answer(ns, pos, vel, self.load_t[i], self.loads[i], self._eq)
        return True

    @property
    def subscriptions(self) -> list:
        """What :meth:`poll` takes from (for a wait set that serves it: :meth:`spin`, or a host's)."""
        return [self.sub_gaps, self.sub_aero]

    def poll(self, ready=None):
        """One pass without waiting: take the stamped loads and the gaps waiting now and answer
        every gaps message whose load is there (``ready``: the wait set's ready pointers; None:
        look at both subscriptions)."""
        if ready is None or self._p_aero in ready:
            for m in ros_io.take_all(self.sub_aero, WrenchStamped):
                self._on_aero(m)
        new = ros_io.take_raw(self.sub_gaps, JointState)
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

    def voltage_subscribers(self) -> dict:
        """Frame j -> subscriptions matched by its voltage publisher (start-up of a host)."""
        return {c.frame: c.pub_v.get_subscription_count() for c in self.controllers}

    def spin(self):
        loop = ros_io.WaitLoop(self.io, self.subscriptions)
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

    # ---- ros_io.run_node protocol ---------------------------------------------
    @property
    def service_nodes(self):
        return self.controllers

    def destroy_node(self):
        self.io.destroy_node()
        for c in self.controllers:
            c.destroy_node()


def _single(law_kind):
    ctl = ControllerNode(law_kind)
    return ControllerIO([ctl])


def composed() -> ControllerIO:
    """Four frame nodes maglev_{law}_frame1..4 in this process (``law`` from -p law:=...), and
    their data path (also what a host process co-hosts: ``maglev_bringup loop``)."""
    import rclpy.node
    probe = rclpy.node.Node("maglev_controllers", start_parameter_services=False, enable_rosout=False)
    try:
        law = ros_io.declare(probe, "law", "pd", "control law of the four frame nodes: pd | pid")
        ns = probe.get_namespace()
    finally:
        probe.destroy_node()
    if law not in ("pd", "pid"):
        raise ValueError(f"parameter law: expected pd or pid, got {law!r}")
    nodes = [ControllerNode(law, f"maglev_{law}_frame{j}", frame=j) for j in range(1, 5)]
    del ns
    return ControllerIO(nodes, io_suffix="_group_io")


def _main(make, args=None, name="controller"):
    return ros_io.run_node(name, make, ControllerIO.spin, (ValueError, ParameterError), args)


def main_pd(args=None):
    return _main(lambda: _single("pd"), args, "pd")


def main_pid(args=None):
    return _main(lambda: _single("pid"), args, "pid")


def main_controllers(args=None):
    return _main(composed, args, "controllers")


if __name__ == "__main__":
    sys.exit(main_pd())
