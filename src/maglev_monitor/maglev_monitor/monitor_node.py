"""``monitor``: online stability monitor of the running loop.

Inputs: ``/maglev/gaps`` (sim time from their stamps), ``/maglev/aero`` and
``/maglev/speed``, the controllers' latched gain declarations
``/maglev/frame{j}/gains``, and the other nodes' ``/diagnostics`` (for their
rejected-message counts). Outputs: ``/diagnostics`` (status "maglev stability
monitor": level, a sentence, and values failure_mode, largest real part,
critical frequency, predicted critical speed, margin, measured verdict, first
failure) and ``/maglev/monitor/eigenvalues`` (std_msgs/Float64MultiArray:
real and imaginary parts interleaved, continuous equivalents of the sampled
loop).

With no gain declaration the monitor judges from the measurements only and
says so (WARN). Parameters: vehicle_file, control_rate_hz (used when a
declaration gives none), update_rate_hz (50), warn_margin_kmh (20),
window_s (4), stale_after_s (1.0 wall), diagnostics_period_s (0.2 wall),
result_file (JSON written at exit), ack_period_steps (10), batch_period_s (0.005: after
taking gaps it naps this long, at most a quarter of the acknowledgement window at the
measured step rate, so it wakes once per batch, not once per step).

Sim time comes only from the gaps stamps: the aero load and speed samples (stamped with
the sim time they apply from, published ahead by the aero node) take effect when the
gaps reach their stamp. The monitor reads the gaps RELIABLE and acknowledges on
``/maglev/progress`` (frame_id = its node name, stamp = the last gaps stamp it has
taken) every ``ack_period_steps`` gaps and whenever it has caught up, so a plant with
``ack_from: [maglev_monitor]`` never runs away from it. Its parameters are served by an
executor thread; its subscriptions live on the companion node ``maglev_monitor_io``.
"""
from __future__ import annotations

import bisect
import collections
import json
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, String

from maglev_interfaces import contract
from maglev_interfaces import ros_io
from maglev_core import model as core_model
from maglev_core.model import AeroLoad, Gains
from maglev_core.model.params import ParameterError, load_vehicle_params

from .monitor_core import ERROR, OK, WARN, StabilityMonitor

EIGENVALUES_TOPIC = contract.MONITOR_EIGENVALUES
STATUS_NAME = "maglev stability monitor"
_LEVEL = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}


class MonitorNode(Node):
    def __init__(self):
        super().__init__("maglev_monitor")
        D = lambda name, default, desc, **kw: ros_io.declare(self, name, default, desc, **kw)  # noqa: E731
        self.params = load_vehicle_params(D("vehicle_file", "", "vehicle parameter file (\"\" = TR08)") or None)
        self.default_rate = float(D("control_rate_hz", 1000.0, "control rate when no declaration gives one (Hz)",
                                    lo=1e-3, hi=1e6))
        self.core = StabilityMonitor(self.params, self.default_rate,
                                     update_rate_hz=float(D("update_rate_hz", 50.0, "eigen updates per s of "
                                                            "sim time, at most", lo=1e-3, hi=1e6)),
                                     warn_margin_kmh=float(D("warn_margin_kmh", 20.0, "WARN below this margin "
                                                             "to the predicted critical speed (km/h)", lo=0.0)),
                                     window_s=float(D("window_s", 4.0, "sliding window of the measured "
                                                      "verdict (s of sim time)", lo=1e-3)))
        self.stale_after = float(D("stale_after_s", 1.0, "inputs stale after this wall time (s)", lo=1e-3,
                                   read_only=False))
        self.diag_period = float(D("diagnostics_period_s", 0.2, "period of /diagnostics (wall s)", lo=1e-3,
                                   read_only=False))
        self.result_file = D("result_file", "", "JSON written at exit (\"\" = none)")
        self.ack_period = int(D("ack_period_steps", 10, "acknowledge on /maglev/progress every this many "
                                "gaps", lo=1, hi=contract.ACK_WINDOW_STEPS))
        self.batch = ros_io.Batcher(float(D("batch_period_s", 0.005, "nap after taking gaps, to take "
                                            "them in batches (wall s; never more than a quarter of "
                                            "the acknowledgement window at the measured rate)",
                                            lo=0.0, hi=1.0)), contract.ACK_WINDOW_STEPS)
        self.add_on_set_parameters_callback(self._on_params)
        self.delay_samples = 0
        # the gaps RELIABLE with a deep queue: the plant waits for our acknowledgements, so
        # nothing is overwritten; the queue covers the acknowledgement window many times
        rq, st = ros_io.source_qos(depth=1000), ros_io.state_qos()
        self.io = ros_io.io_node(self)
        self.sub_gaps = self.io.create_subscription(JointState, contract.local(contract.GAPS),
                                                    lambda m: None, rq, raw=True)
        self.sub_aero = self.io.create_subscription(WrenchStamped, contract.local(contract.AERO),
                                                    lambda m: None, st)
        self.sub_speed = self.io.create_subscription(Float64, contract.local(contract.SPEED),
                                                     lambda m: None, st)
        self.sub_gains = {j: self.io.create_subscription(String, contract.local(contract.gains_topic(j)),
                                                         lambda m: None, ros_io.latched_qos())
                          for j in range(1, 5)}
        self.sub_diag = self.io.create_subscription(DiagnosticArray, "/diagnostics", lambda m: None,
                                                    ros_io.stream_qos())
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", ros_io.source_qos())
        self.pub_progress = self.create_publisher(Header, contract.local(contract.PROGRESS), ros_io.source_qos())
        # latched history: a recorder or plot tool joining late still gets the track
        self.pub_eig = self.create_publisher(Float64MultiArray, contract.local(EIGENVALUES_TOPIC),
                                             ros_io.state_qos())
        self.loop = ros_io.WaitLoop(self.io, [self.sub_gaps, self.sub_aero, self.sub_speed,
                                              self.sub_diag, *self.sub_gains.values()])
        self.c_gaps = ros_io.JointStateCodec(contract.magnet_names())
        self.index = {n: i for i, n in enumerate(contract.magnet_names())}
        self.rejects = ros_io.Rejects(self.get_logger())
        self.declared = {}
        self.others_rejected = {}
        self.sim_t = 0.0
        self.sim_ns = 0
        self.last_gaps_wall = None
        self.n_gaps = 0
        # stamped inputs (aero with the speed published just before it), applied at their stamp
        self._q_aero, self._q_speed = collections.deque(), collections.deque()
        self.in_t, self.in_load, self.in_speed = [], [], []
        self._in_i = -1
        self._acked_ns = -1
        self._since_ack = 0
        self.m_ack = Header(frame_id=self.get_name())
        self._last_diag = -math.inf
        self._reported_first = False
        self._t_start = time.monotonic()

    def _on_params(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for p in params:
            if p.name == "stale_after_s":
                self.stale_after = float(p.value)
            elif p.name == "diagnostics_period_s":
                self.diag_period = float(p.value)
        return SetParametersResult(successful=True)

    # ---- inputs -------------------------------------------------------------
    def _on_gains(self, j, m):
        try:
            d = json.loads(m.data)
            g = Gains(float(d["kp"]), float(d["kd"]), float(d.get("ki", 0.0)))
            delay = int(d.get("delay_samples", 0) or 0)
        except (ValueError, KeyError, TypeError) as exc:
            self.rejects.reject(contract.gains_topic(j), "malformed declaration", str(exc))
            return
        self.declared[j] = (g, d.get("control_rate_hz"), delay)
        first = self.declared.get(1) or next(iter(self.declared.values()))
        rate = first[1] or self.default_rate
        # every frame's declaration (a frame not declared yet takes frame 1's, or the first one's)
        frames = [self.declared.get(i, first)[0] for i in range(1, 5)]
        timing = {(v[1] or self.default_rate, v[2]) for v in self.declared.values()}
        if len(timing) > 1:
            self.get_logger().warning(f"frames declare different control rates or delays {sorted(timing)}; "
                                      "the model uses frame 1's", throttle_duration_sec=5.0)
        self.core.set_loop(core_model.LoopGains.per_frame(frames), rate, first[2])

    def _on_diag(self, arr):
        for s in arr.status:
            if s.name == STATUS_NAME:
                continue
            for kv in s.values:
                if kv.key == "rejected_total":
                    try:
                        self.others_rejected[s.name] = int(kv.value)
                    except ValueError:
                        pass

    def _apply_inputs(self, t_ns):
        """The aero load and speed stamped at or before t_ns (the gaps' sim time)."""
        while self._q_aero and self._q_speed:
            m, v = self._q_aero.popleft(), self._q_speed.popleft()
            lift, mom = m.wrench.force.z, m.wrench.torque.y
            if not (math.isfinite(lift) and math.isfinite(mom)):
                self.rejects.reject(contract.AERO, "non-finite value")
                continue
            t = ros_io.stamp_to_ns(m.header.stamp)
            if self.in_t and t <= self.in_t[-1]:
                if self.in_t[-1] - t <= 10**9:
                    continue                          # a sample again
                self.in_t, self.in_load, self.in_speed = [], [], []   # a new run
                self._in_i = -1
            self.in_t.append(t)
            self.in_load.append(AeroLoad(lift, mom))
            self.in_speed.append(v if v is not None and math.isfinite(v) else 0.0)
        i = bisect.bisect_right(self.in_t, t_ns) - 1
        if i >= 0 and i != self._in_i:
            self._in_i = i
            self.core.set_load(self.in_load[i])
            self.core.set_speed(self.in_speed[i])
        if i > 512:
            del self.in_t[:i], self.in_load[:i], self.in_speed[:i]
            self._in_i = 0

    def _ack(self, force=False):
        """Acknowledge the gaps taken so far (every ack_period_steps, or when caught up)."""
        if self.sim_ns > self._acked_ns and (force or self._since_ack >= self.ack_period):
            ros_io.set_stamp(self.m_ack.stamp, self.sim_ns)
            if self.context.ok():
                self.pub_progress.publish(self.m_ack)
            self._acked_ns = self.sim_ns
            self._since_ack = 0

    def _drain(self, ready):
        ptr = lambda s: s.handle.pointer  # noqa: E731
        if ptr(self.sub_speed) in ready:
            for m in ros_io.take_all(self.sub_speed, Float64):
                self._q_speed.append(float(m.data))
        if ptr(self.sub_aero) in ready:
            self._q_aero.extend(ros_io.take_all(self.sub_aero, WrenchStamped))
        self._apply_inputs(self.sim_ns)
        for j, sub in self.sub_gains.items():
            if ptr(sub) in ready:
                for m in ros_io.take_all(sub, String):
                    self._on_gains(j, m)
        if ptr(self.sub_diag) in ready:
            for m in ros_io.take_all(self.sub_diag, DiagnosticArray):
                self._on_diag(m)
        if ptr(self.sub_gaps) in ready:
            for raw in ros_io.take_raw(self.sub_gaps, JointState):
                ns, vals, why = self.c_gaps.decode(raw, fields=("position",), index=self.index)
                if why:
                    self.rejects.reject(contract.GAPS, why.split(":")[0], why)
                    continue
                if ns != self.sim_ns or not self.n_gaps:
                    self._apply_inputs(ns)
                self.sim_ns = ns
                self.sim_t = ns * 1e-9
                self.core.add_gaps(self.sim_t, vals["position"])
                self.last_gaps_wall = time.monotonic()
                self.n_gaps += 1
                self._since_ack += 1
                self._ack()

    # ---- outputs ------------------------------------------------------------
    def _publish_eigenvalues(self):
        lam = self.core.state.eigenvalues
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label="eigenvalue", size=len(lam), stride=2 * len(lam)),
                          MultiArrayDimension(label="re,im", size=2, stride=2)]
        msg.data = [x for z in lam for x in (float(z.real), float(z.imag))]
        self.pub_eig.publish(msg)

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
                "rejected_total": self.rejects.total,
                "rejected_by_other_nodes": json.dumps(self.others_rejected, sort_keys=True)}
        arr = DiagnosticArray()
        ros_io.set_stamp(arr.header.stamp, int(self.sim_t * 1e9))
        arr.status = [ros_io.diagnostic_status(STATUS_NAME, "maglev_monitor", level, message, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)

    def spin(self):
        while True:
            ready = self.loop.wait(0.1)
            if ready:
                self._drain(ready)
            # sim time only from the gaps stamps (a gain change is shown at once by the core);
            # while no gaps flow (no plant yet, a paused log) sim time stands still, and an input
            # that changed is shown at once rather than held back by the sim-time rate limit
            idle = self.last_gaps_wall is None or time.monotonic() - self.last_gaps_wall > self.stale_after
            if (self.core.update_now if idle else self.core.update_model)(self.sim_t):
                self._publish_eigenvalues()
            self.core.judge_measurement(self.sim_t)
            f = self.core.state.first_failure
            if f is not None and not self._reported_first:
                self._reported_first = True
                self.get_logger().warning(f"{f.mode} first at {f.speed_kmh:.1f} km/h, "
                                          f"t = {f.sim_time_s:.3f} s ({f.source})")
                self._diagnostics(force=True)
            self._diagnostics()
            self._ack(force=True)           # all that was taken, before a nap or when caught up
            if ready and self.sub_gaps.handle.pointer in ready:
                self.batch.nap(self.n_gaps)

    def write_result(self):
        if not self.result_file:
            return
        out = {**self.core.values(), "message": self.core.state.message, "sim_time_s": self.sim_t,
               "level": self.core.state.level, "gaps_received": self.n_gaps,
               "eigen_updates": self.core.n_updates, "rejected": self.rejects.as_dict(),
               "rejected_by_other_nodes": self.others_rejected}
        with open(self.result_file, "w") as f:
            json.dump(out, f, indent=1)

    def destroy_node(self):
        try:
            self.write_result()
        finally:
            self.loop.destroy()
            self.io.destroy_node()
            super().destroy_node()


def main(args=None):
    return ros_io.run_node("monitor", MonitorNode, MonitorNode.spin, (ValueError, ParameterError), args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
