"""``plant``: integrates the 36-state vehicle and closes the loop over topics.

Lock-step (default): for step k it publishes ``/clock`` = t_k, the gaps and
currents stamped t_k, waits for all four frames' voltages stamped t_k, and
advances the model over [t_k, t_k + T) with them held (zero-order hold, no
computation delay). Waits use wall-clock timeouts: a frame that never
answers ends the run with an error naming it. Free-run: steps on a wall
timer and holds the latest good voltages.

The aerodynamic load is the latest ``/maglev/aero``; the plant waits for the
first one before step 0 and starts at the equilibrium of that load plus the
disturbance (z_bj += dz, default the paper's z_b1 = 0.1 mm).

Parameters (ROS): vehicle_file, model (nonlinear|linear), mode
(lockstep|freerun), control_rate_hz, duration_s (0: until stopped),
substeps, disturbance_frame, disturbance_dz_m, voltage_timeout_s,
startup_timeout_s, stop_on_lock_s (<0: never), history_file (.npz at exit: t,
gaps, gap rates, currents, speed, run metadata; streamed to history_file.part
as the run goes, see :mod:`maglev_sim.history`), diagnostics_period_s,
real_time_factor, stall_republish_s, min_gap_subscribers (1) and
min_stream_subscribers (0: on /clock and the currents), which start-up waits
for (``maglev run`` counts the controllers, the monitor and the recorder).

The aerodynamic load of step k is the ``/maglev/aero`` sample stamped at or before
t_k (the aero node publishes them ahead of time), the speed the ``/maglev/speed``
sample published with it; the plant does not publish step k before it holds a sample
stamped at or after t_k, so every input takes effect at a stated sim time and two runs
are identical. It starts at the equilibrium of the load stamped 0 plus the
disturbance.

Computation delay ``delay_samples`` d: the voltages that answer step k are applied
from step k + d; before that the equilibrium voltages R I0 of the initial load.

Acknowledgements (``ack_from``: node names, e.g. the recorder and the monitor): the
plant does not publish step k until each of them has said on ``/maglev/progress``
that it has taken everything up to t_(k - ack_window_steps); a consumer that pauses
pauses the loop, one whose acknowledgement publisher disappears ends the run with an
error naming it.

The node serves its parameters (``ros2 param list|get|set``) from an executor thread;
the loop's subscriptions live on a companion node ``maglev_plant_io``.
"""
from __future__ import annotations

import bisect
import collections
import math
import sys
import time

import numpy as np
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock  # noqa: F401 - the /clock type
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from maglev_interfaces import contract
from maglev_interfaces import ros_io
from maglev_core.ride import guideway
from maglev_core import model as core_model
from maglev_core.model import AeroLoad
from maglev_core.model.params import ParameterError, load_vehicle_params
from maglev_core.model.plant import STOP_TOLERANCE_M, make_plant
from maglev_core.scenario import RUN_DEFAULTS
from maglev_sim.history import HistoryError, RecentStamps, open_history
from maglev_core.errors import MaglevError

EXIT_OK = 0
EXIT_TIMEOUT = 3
EXIT_CONFIG = 2


class PlantError(MaglevError, RuntimeError):
    pass


class PlantNode(Node):
    def __init__(self):
        super().__init__("maglev_plant")
        D = lambda name, default, desc, **kw: ros_io.declare(self, name, default, desc, **kw)  # noqa: E731
        self.vehicle_file = D("vehicle_file", "", "vehicle parameter file (\"\" = TR08)")
        self.model_kind = D("model", RUN_DEFAULTS["model"], "plant model: nonlinear | linear")
        self.mode = D("mode", RUN_DEFAULTS["mode"], "lockstep | freerun")
        self.rate = float(D("control_rate_hz", RUN_DEFAULTS["control_rate_hz"], "control (and plant step) rate (Hz), 0 < rate <= 20000"))
        self.duration = float(D("duration_s", 0.0, "sim time to run (s); 0 = until stopped", lo=0.0))
        self.substeps = int(D("substeps", RUN_DEFAULTS["substeps"], "integration substeps per control step (>= 1)"))
        self.dist_frame = int(D("disturbance_frame", RUN_DEFAULTS["disturbance_frame"], "frame j of the initial heave disturbance (1..4)"))
        self.dist_dz = float(D("disturbance_dz_m", RUN_DEFAULTS["disturbance_dz_m"], "initial heave disturbance of that frame (m)"))
        self.voltage_timeout = float(D("voltage_timeout_s", RUN_DEFAULTS["voltage_timeout_s"], "wall-clock wait for a step's voltages (s)",
                                       lo=1e-3, read_only=False))
        self.startup_timeout = float(D("startup_timeout_s", RUN_DEFAULTS["startup_timeout_s"], "wall-clock wait for discovery (s)", lo=0.0))
        self.stop_on_lock = float(D("stop_on_lock_s", RUN_DEFAULTS["stop_on_lock_s"], "stop this long after a magnet locks (s); <0 never"))
        self.history_file = D("history_file", "", "the .npz history written at exit (\"\" = none)")
        self.min_voltage_subs = int(D("min_voltage_subscribers", 1, "co-hosted controllers (maglev_bringup "
                                      "loop): start once each frame's voltage publisher has this many "
                                      "subscriptions (this plant, and a recorder)", lo=0, hi=1000))
        self.diag_period = float(D("diagnostics_period_s", 1.0, "period of /diagnostics (wall s)", lo=1e-3,
                                   read_only=False))
        self.rtf_target = float(D("real_time_factor", RUN_DEFAULTS["real_time_factor"], "pace to this real-time factor (>= 0); "
                                  "0 = as fast as possible", read_only=False))
        self.stall_s = float(D("stall_republish_s", 0.05, "say a step again after this wall time (s)", lo=1e-4,
                               read_only=False))
        # start-up waits for this many subscribers of the gaps, and of /clock and the
        # currents (a recorder: maglev run sets them so the log misses no step)
        self.min_gap_subs = int(D("min_gap_subscribers", 1, "start-up waits for this many gaps subscribers",
                                  lo=0))
        self.min_stream_subs = int(D("min_stream_subscribers", 0,
                                     "start-up waits for this many /clock and currents subscribers", lo=0))
        self.delay_samples = int(D("delay_samples", 0, "computation delay d (samples): the answer to step k "
                                   "is applied from step k + d", lo=0, hi=10**6))
        self.ack_from = [a for a in D("ack_from", [""], "node names whose /maglev/progress acknowledgements "
                                      "the loop waits for (a recorder, the monitor)") if a]
        self.ack_window = int(D("ack_window_steps", contract.ACK_WINDOW_STEPS,
                                "step k waits for acknowledgement of t_(k - window)", lo=1,
                                hi=contract.QOS_DEPTH - 2))
        guideway_json = D("guideway_json", "", "the scenario's guideway irregularity (JSON of "
                          "maglev_core.ride.guideway.parse_spec, docs/guideway.md); \"\" = a flat guideway")
        gw_speed = float(D("guideway_max_speed_mps", 200.0, "fastest speed of the run (m/s): how much "
                           "guideway to tabulate", lo=0.0))
        gw_duration = float(D("guideway_duration_s", 60.0, "length of the run (s): how much guideway "
                              "to tabulate", lo=0.0))
        self.publish_car_body = bool(D("publish_car_body", bool(guideway_json),
                                       "publish /maglev/car_body every step (default: with a guideway)"))
        self.add_on_set_parameters_callback(self._on_params)
        self._validate()
        self.params = load_vehicle_params(self.vehicle_file or None)
        opts = {"substeps": self.substeps} if self.model_kind == "nonlinear" else {}
        self.plant = make_plant(self.params, self.model_kind, **opts)
        self.guideway = None
        if guideway_json:
            try:
                spec = guideway.spec_from_json(guideway_json)
                prof = guideway.plant_profile(spec, self.params, duration_s=gw_duration or 60.0,
                                              max_speed_mps=gw_speed)
            except guideway.GuidewayError as exc:
                raise PlantError(f"parameter guideway_json: {exc}") from exc
            self.plant.set_guideway(prof, start_m=spec.get("start_m", 0.0))
            self.guideway = spec
        self.T = 1.0 / self.rate
        self.plant_stop_check = STOP_TOLERANCE_M + getattr(self.plant, "stop_gap", 0.0)
        self.T_ns = int(round(1e9 / self.rate))
        self.names = contract.magnet_names()
        self.frame_names = {j: contract.frame_magnet_names(j) for j in range(1, 5)}
        self.frame_index = {j: {n: i for i, n in enumerate(v)} for j, v in self.frame_names.items()}
        # REP 2003: publish reliable (a best-effort reader matches it), read the lock-step
        # answers best effort (any writer matches)
        src = ros_io.source_qos()
        self.pub_clock = self.create_publisher(Clock, contract.local(contract.CLOCK), src)
        self.pub_gaps = self.create_publisher(JointState, contract.local(contract.GAPS), src)
        self.pub_cur = self.create_publisher(JointState, contract.local(contract.CURRENTS), src)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", ros_io.source_qos())
        # the guideway each magnet sees and the car body's motion (ride quality), stamped t_k
        self.pub_gw = (self.create_publisher(JointState, contract.local(contract.GUIDEWAY), src)
                       if self.guideway is not None else None)
        self.pub_body = (self.create_publisher(JointState, contract.local(contract.CAR_BODY), src)
                         if self.publish_car_body else None)
        noop = lambda m: None  # noqa: E731 - messages are taken in the loop
        self.io = ros_io.io_node(self)
        q = ros_io.sensor_qos()
        self.sub_v = {j: self.io.create_subscription(JointState, contract.local(contract.voltage_topic(j)),
                                                     noop, q, raw=True)
                      for j in range(1, 5)}
        self.sub_aero = self.io.create_subscription(WrenchStamped, contract.local(contract.AERO), noop,
                                                    ros_io.state_qos())
        self.sub_speed = self.io.create_subscription(Float64, contract.local(contract.SPEED), noop,
                                                     ros_io.state_qos())
        self.sub_progress = self.io.create_subscription(Header, contract.local(contract.PROGRESS), noop,
                                                        ros_io.stream_qos())
        self.loop = ros_io.WaitLoop(self.io, list(self.sub_v.values())
                                    + [self.sub_aero, self.sub_speed, self.sub_progress])
        self._cohost_poll = None    # co-hosted controllers' data path (cohost)
        self._cohost_voltage_subs = None
        self.v_topics = {j: contract.voltage_topic(j) for j in range(1, 5)}
        self._ptr = {j: s.handle.pointer for j, s in self.sub_v.items()}
        self._aero_ptrs = {self.sub_aero.handle.pointer, self.sub_speed.handle.pointer,
                           self.sub_progress.handle.pointer}
        self.rejects = ros_io.Rejects(self.get_logger())
        self.speed = 0.0
        self.load = None
        # stamped inputs: load_t (ns, increasing), loads, speeds; the index applied now
        self.load_t, self.loads, self.speeds = [], [], []
        self._load_i = None
        self._q_aero, self._q_speed = collections.deque(), collections.deque()
        self.acked = {}             # consumer node name -> last acknowledged sim time (ns)
        self.published_ns = -1      # stamp of the last step published
        self.stale_acks = 0         # acknowledgements ahead of what was published (another run's)
        self.ack_wait_s = 0.0       # wall time spent waiting for acknowledgements
        self.ack_waits = []         # the first waits longer than PACE_SLACK_S: (sim t, wall s)
        self._v_queue = collections.deque()   # delay_samples: answers not applied yet
        # hot topics go out as raw CDR patched into templates (same bytes as publish(msg))
        self.c_clock = ros_io.ClockCodec()
        self.c_gaps = ros_io.JointStateCodec(self.names, fields=("position", "velocity"))
        self.c_cur = ros_io.JointStateCodec(self.names, fields=("effort",))
        self.c_volt = {j: ros_io.JointStateCodec(self.frame_names[j], fields=("effort",)) for j in range(1, 5)}
        self.c_gw = ros_io.JointStateCodec(self.names, fields=("position", "velocity"))
        self.c_body = ros_io.JointStateCodec(list(contract.CAR_BODY_NAMES),
                                             fields=("position", "velocity", "effort"))
        self.voltages = np.zeros(16)
        self.got = {}
        self.republished = RecentStamps()   # stamps sent twice (recent ones): a late second answer is not an error
        self.late_duplicates = 0
        self.republish_count = 0
        self.n_published = 0       # steps published (each: /clock, gaps, currents once)
        self.step = 0
        self.lock_since = None
        self.locked_magnets = []
        self.status = "running"
        self.error = None
        # streamed to history_file + ".part" as the run goes (bounded memory), .npz at exit
        try:
            self._hist = open_history(self.history_file, {
                "model": self.model_kind, "mode": self.mode, "control_rate_hz": self.rate,
                "real_time_factor_target": self.rtf_target, "names": self.names})
        except HistoryError as exc:
            raise PlantError(f"parameter history_file: {exc}") from exc
        self._last_diag = -1e9
        self.wall_start = None      # wall time of the loop's start (what the real-time factor counts from)
        self.final_ack_wait_s = None  # the wait for the last step's acknowledgements (wall s)
        self._loop_end = None       # wall time the last step was published (before the final acknowledgements)
        self.pace_origin = None     # pacing: step k is due at pace_origin + k T / rtf (shifted by pauses)
        self.pace_lag_max_s = 0.0   # paced: the most a step started behind its due time (wall s)
        self.pace_late_steps = 0    # paced: steps started more than one period behind
        self.wall_loop = 0.0

    # ---- co-hosted nodes (maglev_bringup loop) -----------------------------------
    def cohost(self, subscriptions, poll, voltage_subscribers=None):
        """Serve other nodes' data path from this loop, in this thread (ROS 2 composition).

        ``poll(ready)`` (ready: the wait set's ready pointers, or None) takes what waits on
        ``subscriptions`` and answers without waiting; it is called right after each step's
        publish and after every wake-up of the wait set, which now holds ``subscriptions`` too.
        Publisher and subscriber share the process, so DDS hands a message over in the
        publishing thread: the step's gaps reach the controllers and their voltages reach this
        plant without a wake-up of another thread. ``voltage_subscribers()`` -> {frame j:
        subscriptions of its voltage publisher}: start-up waits until each has
        ``min_voltage_subscribers`` (this plant and a recorder: the log misses no answer).
        """
        self.loop.destroy()
        self.loop = ros_io.WaitLoop(self.io, list(self.sub_v.values())
                                    + [self.sub_aero, self.sub_speed, self.sub_progress] + list(subscriptions))
        self._cohost_poll = poll
        self._cohost_voltage_subs = voltage_subscribers

    def _serve_cohosted(self, t_ns, ready=None):
        """Let the co-hosted nodes answer what waits for them, and take their answers."""
        self._cohost_poll(ready)
        self._drain_voltages(t_ns)

    def _validate(self):
        if self.model_kind not in ("nonlinear", "linear"):
            raise PlantError(f"parameter model: expected nonlinear or linear, got {self.model_kind!r}")
        if self.mode not in ("lockstep", "freerun"):
            raise PlantError(f"parameter mode: expected lockstep or freerun, got {self.mode!r}")
        if not (math.isfinite(self.rate) and 0 < self.rate <= 20000):
            raise PlantError(f"parameter control_rate_hz: expected 0 < rate <= 20000, got {self.rate!r}")
        if not 1 <= self.dist_frame <= 4:
            raise PlantError(f"parameter disturbance_frame: expected 1..4, got {self.dist_frame!r}")
        if self.substeps < 1:
            raise PlantError(f"parameter substeps: expected >= 1, got {self.substeps!r}")
        if not (math.isfinite(self.rtf_target) and self.rtf_target >= 0):
            raise PlantError(f"parameter real_time_factor: expected >= 0 (0: as fast as possible), "
                             f"got {self.rtf_target!r}")

    # ---- inputs -----------------------------------------------------------
    def _on_params(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for p in params:
            v = p.value
            if p.name == "real_time_factor" and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                return SetParametersResult(successful=False, reason=f"real_time_factor: expected >= 0, got {v!r}")
        for p in params:
            if p.name == "real_time_factor":
                self.rtf_target = float(p.value)
                if self.wall_start is not None:
                    self._repace = True
            elif p.name == "voltage_timeout_s":
                self.voltage_timeout = float(p.value)
            elif p.name == "stall_republish_s":
                self.stall_s = float(p.value)
            elif p.name == "diagnostics_period_s":
                self.diag_period = float(p.value)
        return SetParametersResult(successful=True)

    def _drain_aero(self):
        """Take speed, aero and acknowledgements; pair each load with the speed published just
        before it (the aero node sends them in that order, both reliable)."""
        for m in ros_io.take_all(self.sub_speed, Float64):
            if math.isfinite(m.data) and m.data >= 0:
                self._q_speed.append(float(m.data))
            else:
                self.rejects.reject(contract.SPEED, "non-finite or negative speed", repr(m.data))
                self._q_speed.append(None)
        for m in ros_io.take_all(self.sub_aero, WrenchStamped):
            self._q_aero.append(m)
        for m in ros_io.take_all(self.sub_progress, Header):
            if m.frame_id:
                ns = ros_io.stamp_to_ns(m.stamp)
                # an acknowledgement of a step this plant has not published is not for this run
                # (a consumer of an earlier run, still closing, with the same name)
                if ns > self.published_ns:
                    self.stale_acks += 1
                    continue
                if ns > self.acked.get(m.frame_id, -1):
                    self.acked[m.frame_id] = ns
        while self._q_aero and self._q_speed:
            m, v = self._q_aero.popleft(), self._q_speed.popleft()
            lift, mom = m.wrench.force.z, m.wrench.torque.y
            if not (math.isfinite(lift) and math.isfinite(mom)):
                self.rejects.reject(contract.AERO, "non-finite value", f"lift={lift}, moment={mom}")
                continue
            t = ros_io.stamp_to_ns(m.header.stamp)
            if self.load_t and t <= self.load_t[-1]:
                continue            # a sample again (late-joiner replay of the latched history)
            self.load_t.append(t)
            self.loads.append(AeroLoad(float(lift), float(mom)))
            self.speeds.append(self.speeds[-1] if v is None and self.speeds else (v or 0.0))
        if self.load is None and self.load_t and self.load_t[0] <= 0:
            self.load = self.loads[0]
            self.speed = self.speeds[0]

    def _horizon_ok(self, t_ns) -> bool:
        """Whether the input for t_ns is known: a sample stamped at or after it has arrived."""
        return bool(self.load_t) and self.load_t[-1] >= t_ns and self.load_t[0] <= t_ns

    def _apply_inputs(self, t_ns):
        """The load and speed stamped at or before t_ns take effect (for step k at t_k)."""
        i = bisect.bisect_right(self.load_t, t_ns) - 1
        if i < 0:
            return
        if i != self._load_i:
            self._load_i = i
            self.load = self.loads[i]
            self.speed = self.speeds[i]
            self.plant.set_load(self.load)
            self.plant.set_speed(self.speed)    # carries the car body along the guideway
        if i > 512:             # forget what can no longer apply
            del self.load_t[:i], self.loads[:i], self.speeds[:i]
            self._load_i = 0

    def _acks_ok(self, k) -> bool:
        if not self.ack_from or k < self.ack_window:
            return True
        need = (k - self.ack_window) * self.T_ns
        return all(self.acked.get(a, -1) >= need for a in self.ack_from)

    def _consumers_gone(self) -> list:
        """ack_from names without a publisher on /maglev/progress (a process that ended)."""
        try:
            names = {i.node_name for i in self.io.get_publishers_info_by_topic(self.sub_progress.topic_name)}
        except Exception:  # noqa: BLE001
            return []
        return [a for a in self.ack_from if a not in names]

    def _wait_inputs(self, k, t_ns):
        """Before step k: hold the load stamped for t_k and the acknowledgements of step k - W."""
        if self._horizon_ok(t_ns) and self._acks_ok(k):
            return
        self._drain_aero()      # what has arrived already (not a wait)
        if self._horizon_ok(t_ns) and self._acks_ok(k):
            return
        t0 = time.monotonic()
        next_check = t0 + 0.5
        warned = False
        limit = max(self.voltage_timeout, 5.0)
        while True:
            self._drain_aero()
            if self._horizon_ok(t_ns) and self._acks_ok(k):
                break
            now = time.monotonic()
            if not self._horizon_ok(t_ns) and now - t0 > limit:
                raise PlantError(f"no {contract.AERO} sample stamped at or after t = {t_ns * 1e-9:.3f} s "
                                 f"within {limit:g} s (step {k}; the aero node publishes them ahead of "
                                 f"/clock)")
            if now >= next_check:
                next_check = now + 0.5
                need = (k - self.ack_window) * self.T_ns
                gone = [a for a in self._consumers_gone() if self.acked.get(a, -1) < need]
                if gone:
                    raise PlantError(f"acknowledging consumer gone: {', '.join(gone)} no longer "
                                     f"publishes on {contract.PROGRESS} (step {k}, t = {t_ns * 1e-9:.3f} s)")
                if not warned and now - t0 > 1.0 and not self._acks_ok(k):
                    warned = True
                    late = [a for a in self.ack_from if self.acked.get(a, -1) < need]
                    self.get_logger().warning(f"step {k} waits for {', '.join(late)} to acknowledge "
                                              f"t = {need * 1e-9:.3f} s on {contract.PROGRESS}")
            self.loop.wait(0.05)
        waited = time.monotonic() - t0
        self.ack_wait_s += waited
        if waited > self.PACE_SLACK_S and len(self.ack_waits) < 20:
            self.ack_waits.append((round(t_ns * 1e-9, 6), round(waited, 4)))
        if waited > self.PACE_SLACK_S and self.pace_origin is not None:
            self.pace_origin += waited      # a paused consumer pauses the loop; pacing goes on from now

    def _drain_voltages(self, stamp_ns, ready=None):
        for j, sub in self.sub_v.items():
            if ready is not None and self._ptr[j] not in ready:
                continue
            topic = self.v_topics[j]
            codec = self.c_volt[j]
            for raw in ros_io.take_raw(sub, JointState):
                ns, vals, why = codec.decode(raw, index=self.frame_index[j])
                if why:
                    self.rejects.reject(topic, why.split(":")[0], why)
                    continue
                vals = vals["effort"]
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
                self.voltages[4 * (j - 1):4 * j] = vals
                self.got[j] = ns

    # ---- outputs ----------------------------------------------------------
    def _publish(self, t_ns):
        p = self.plant
        g, gr, cur = p.gaps(), p.gap_rates(), p.currents()
        self._gaps_bytes = self.c_gaps.encode(t_ns, position=g, velocity=gr)
        self.pub_gaps.publish(self._gaps_bytes)      # first: the controllers start at once
        self.pub_clock.publish(self.c_clock.encode(t_ns))
        self.pub_cur.publish(self.c_cur.encode(t_ns, effort=cur))
        self.published_ns = max(self.published_ns, t_ns)
        if self.pub_gw is not None:
            r, rd = p.guideway_inputs()
            self.pub_gw.publish(self.c_gw.encode(t_ns, position=r, velocity=rd))
        if self.pub_body is not None:
            pos, vel, acc = p.car_body_state()
            self.pub_body.publish(self.c_body.encode(t_ns, position=pos, velocity=vel, effort=acc))
        self._hist.append(t_ns * 1e-9, g, gr, cur, self.speed)
        self.n_published += 1
        return g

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
        vals = {"step": self.step, "sim_time_s": self.plant.time, "model": self.model_kind,
                "republished_steps": self.republish_count,
                "mode": self.mode, "rejected_total": self.rejects.total,
                "locked_magnets": ",".join(self.locked_magnets)}
        for (topic, reason), n in self.rejects.counts.items():
            vals[f"rejected {topic} {reason}"] = n
        arr = DiagnosticArray()
        ros_io.set_stamp(arr.header.stamp, self.step * self.T_ns)
        arr.status = [ros_io.diagnostic_status("maglev plant", "maglev_plant", level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)

    # ---- run --------------------------------------------------------------
    def _wait_startup(self):
        """Wait for discovery of the controllers, the consumers we wait for and the load
        stamped 0."""
        t0 = time.monotonic()
        while True:
            self.loop.wait(0.02)
            self._drain_aero()
            missing = [j for j in range(1, 5) if self.sub_v[j].get_publisher_count() < 1]
            n_gap_subs = self.pub_gaps.get_subscription_count()
            # one controller process may serve several frames, so one subscriber of the
            # gaps is enough; a frame whose subscription matches late is covered by the
            # stall re-publish of the lock-step loop
            n_stream_subs = min(self.pub_clock.get_subscription_count(),
                                self.pub_cur.get_subscription_count())
            absent = self._consumers_gone() if self.ack_from else []
            unheard = []            # co-hosted frames whose voltages are not matched enough yet
            if self._cohost_voltage_subs is not None:
                self._cohost_poll(None)
                unheard = [j for j, n in sorted(self._cohost_voltage_subs().items())
                           if n < self.min_voltage_subs]
            if (not missing and self.load is not None and n_gap_subs >= max(1, self.min_gap_subs)
                    and n_stream_subs >= self.min_stream_subs and not absent and not unheard):
                break
            if time.monotonic() - t0 > self.startup_timeout:
                what = []
                if missing:
                    what.append("no voltage publisher on "
                                + ", ".join(contract.voltage_topic(j) for j in missing))
                if n_gap_subs < max(1, self.min_gap_subs):
                    what.append(f"{n_gap_subs} subscribers of {contract.GAPS}, "
                                f"expected {max(1, self.min_gap_subs)}")
                if n_stream_subs < self.min_stream_subs:
                    what.append(f"{n_stream_subs} subscribers of {contract.CLOCK} and {contract.CURRENTS}, "
                                f"expected {self.min_stream_subs}")
                if self.load is None:
                    what.append(f"no message on {contract.AERO} stamped 0" if self.load_t
                                else f"no message on {contract.AERO}")
                if absent:
                    what.append(f"no acknowledgement publisher on {contract.PROGRESS} from "
                                + ", ".join(absent))
                if unheard:
                    what.append("fewer than " + str(self.min_voltage_subs) + " subscribers (this plant, "
                                "the recorder) of " + ", ".join(contract.voltage_topic(j) for j in unheard))
                subs = [(contract.voltage_topic(j), self.sub_v[j]) for j in missing]
                if self.load is None:
                    subs.append((contract.AERO, self.sub_aero))
                qos = [u for u in ros_io.unmatched(self.io, subs) if "incompatible" in u]
                if qos:
                    what.append("incompatible QoS: " + "; ".join(qos))
                raise PlantError(f"startup timed out after {self.startup_timeout:g} s: " + "; ".join(what)
                                 + f" ({ros_io.ros_domain()}: a node started with another domain or "
                                 "discovery range never meets this one)")
        dz = {f"z_b{self.dist_frame}": self.dist_dz} if self.dist_dz else {}
        self.plant.reset(self.load, dz)
        self.plant.set_speed(self.speed)
        self._load_i = 0
        eq = core_model.equilibrium(self.params, self.load)
        # delay_samples: until the first answer applies, the equilibrium voltages R I0
        self._v_eq = self.params.R * np.nan_to_num(np.asarray(eq.current, dtype=float).reshape(-1), nan=0.0)
        # let the subscribers of gaps finish matching (controllers subscribe before they publish)
        time.sleep(0.2)

    def run(self) -> int:
        try:
            self._wait_startup()
        except PlantError as exc:
            self.error = str(exc)
            self.get_logger().error(self.error)
            self.status = "startup failed"
            self._diagnostics(force=True)
            return EXIT_TIMEOUT
        steps = int(round(self.duration * self.rate)) if self.duration > 0 else None
        self.get_logger().info(
            f"running {self.model_kind} plant, {self.mode}, {self.rate:g} Hz"
            + (f", {steps} steps" if steps else ", until stopped"))
        import gc
        gc.collect()
        gc.freeze()   # start-up objects need no more collecting: keeps GC pauses out of the loop
        self.wall_start = self.pace_origin = time.monotonic()
        code = EXIT_OK
        try:
            code = self._run_lockstep(steps) if self.mode == "lockstep" else self._run_freerun(steps)
        except PlantError as exc:
            self.error = str(exc)
            self.get_logger().error(self.error)
            self.status = "stopped: input missing"
            code = EXIT_TIMEOUT
        except RCLError:
            if self.context.ok():
                raise
            self.status = "interrupted"     # shut down (SIGINT/SIGTERM) in the middle of a publish
            code = EXIT_OK
        finally:
            self.wall_loop = (self._loop_end or time.monotonic()) - self.wall_start
            self._diagnostics(force=True)
        return code

    def _check_state(self):
        if not self.plant.is_finite():
            self.error = f"state diverged to non-finite values at t = {self.plant.time:.3f} s"
            return False
        if self.plant.min_gap() > self.plant_stop_check:
            return True
        at = self.plant.at_stop()
        if at.any():
            self.locked_magnets = [n for n, a in zip(self.names, at) if a]
            if self.lock_since is None:
                self.lock_since = self.plant.time
                self.get_logger().warning(
                    f"magnet lock: {', '.join(self.locked_magnets)} at the stop at t = {self.plant.time:.3f} s")
            if 0 <= self.stop_on_lock <= self.plant.time - self.lock_since:
                self.status = "stopped: magnet lock"
                return False
        return True

    #: the plant may run this far ahead of the wall clock before it sleeps (s): fewer,
    #: longer sleeps keep the loop's throughput; the sim clock leads by at most this
    PACE_SLACK_S = 0.005

    def _pace(self, k):
        """Hold the real-time factor at its target (0: as fast as possible)."""
        if self.rtf_target > 0:
            if getattr(self, "_repace", False):     # the target changed at run time
                self._repace = False
                self.pace_origin = time.monotonic() - k * self.T / self.rtf_target
            due = self.pace_origin + k * self.T / self.rtf_target
            delay = due - time.monotonic()
            if delay > self.PACE_SLACK_S:
                time.sleep(delay)
            elif delay < 0 and k > 1:
                self.pace_lag_max_s = max(self.pace_lag_max_s, -delay)
                if -delay > self.T / self.rtf_target:
                    self.pace_late_steps += 1

    def _run_lockstep(self, steps):
        k = 0
        while steps is None or k < steps:
            t_ns = k * self.T_ns
            self.step = k
            self._pace(k)
            self._wait_inputs(k, t_ns)     # the load stamped for t_k; the consumers' window
            self._apply_inputs(t_ns)
            self._publish(t_ns)
            self.got = {}
            if self._cohost_poll is not None:
                self._serve_cohosted(t_ns)
            now = time.monotonic()
            # step 0 may still be waiting for late discovery (a controller answers only once it
            # has the aero load): allow it the start-up timeout
            deadline = now + (self.voltage_timeout if k > 0 else max(self.voltage_timeout,
                                                                     self.startup_timeout))
            stall = now + self.stall_s
            while len(self.got) < 4:
                now = time.monotonic()
                if now >= stall:
                    # discovery can match before the first sample gets through: say it again
                    # (the stamp makes the controllers answer the same step, idempotently)
                    self.pub_gaps.publish(self._gaps_bytes)
                    self.republished.add(t_ns)
                    self.republish_count += 1
                    stall = now + self.stall_s
                    if self._cohost_poll is not None:
                        self._serve_cohosted(t_ns)
                        continue
                remaining = deadline - now
                if remaining <= 0:
                    missing = [contract.voltage_topic(j) for j in range(1, 5) if j not in self.got]
                    self.error = (f"no voltage for step {k} (t = {t_ns * 1e-9:.3f} s) within "
                                  f"{self.voltage_timeout:g} s on {', '.join(missing)}")
                    self.get_logger().error(self.error)
                    self.status = "stopped: controller timeout"
                    return EXIT_TIMEOUT
                ready = self.loop.wait(min(remaining, max(stall - now, 0.001)))
                if ready and self._cohost_poll is not None:
                    self._serve_cohosted(t_ns, ready)
                    if not ready.isdisjoint(self._aero_ptrs):
                        self._drain_aero()
                elif ready:
                    self._drain_voltages(t_ns, ready)
                    if not ready.isdisjoint(self._aero_ptrs):
                        self._drain_aero()
            if self.delay_samples:
                # the answer to step k applies from step k + d; the equilibrium before that
                self._v_queue.append(self.voltages.copy())
                applied = (self._v_queue.popleft() if len(self._v_queue) > self.delay_samples
                           else self._v_eq)
            else:
                applied = self.voltages
            self.plant.step(applied, self.T)
            k += 1
            self.step = k
            if k == 1:
                # step 0 doubled as the first contact with every controller (late discovery,
                # controllers waiting for the aero load): the real-time clock starts now
                self.get_logger().info(f"loop closed with all 4 frames after "
                                       f"{time.monotonic() - self.wall_start:.2f} s")
                self.wall_start = self.pace_origin = time.monotonic() - self.T / max(self.rtf_target, 1.0)
            if not self._check_state():
                break
            self._diagnostics()
        self._wait_inputs(k, k * self.T_ns)
        self._apply_inputs(k * self.T_ns)
        self._publish(k * self.T_ns)
        if self._cohost_poll is not None:
            self._serve_cohosted(k * self.T_ns)     # the controllers answer the last step too
        self._loop_end = time.monotonic()     # the loop's wall time ends here; what follows is closing
        self._wait_final_acks(k * self.T_ns)
        self.final_ack_wait_s = time.monotonic() - self._loop_end
        if self.status == "running":
            self.status = "finished"
        return EXIT_OK

    def _wait_final_acks(self, t_ns, limit_s=10.0):
        """At the end: give the consumers we wait for the time to acknowledge the last step, so
        that what they recorded is complete when the run ends (at most ``limit_s``)."""
        t0 = time.monotonic()
        while self.ack_from and time.monotonic() - t0 < limit_s:
            self._drain_aero()
            late = [a for a in self.ack_from if self.acked.get(a, -1) < t_ns]
            if not late or all(a in self._consumers_gone() for a in late):
                return
            self.loop.wait(0.05)

    def _run_freerun(self, steps):
        k = 0
        next_t = time.monotonic()
        while steps is None or k < steps:
            t_ns = k * self.T_ns
            self.step = k
            self._drain_aero()
            self._apply_inputs(t_ns)      # free-run: the latest sample stamped <= t_k held so far
            self._publish(t_ns)
            if self._cohost_poll is not None:
                self._cohost_poll(None)
            next_t += self.T
            while True:
                remaining = next_t - time.monotonic()
                if remaining <= 0:
                    break
                ready = self.loop.wait(remaining)
                if ready and self._cohost_poll is not None:
                    self._cohost_poll(ready)
                self._drain_voltages(None)
                self._drain_aero()
            self.plant.step(self.voltages, self.T)
            k += 1
            self.step = k
            if not self._check_state():
                break
            self._diagnostics()
        if self.status == "running":
            self.status = "finished"
        return EXIT_OK

    def write_history(self):
        if not self.history_file:
            return
        meta = {"steps": self.step, "sim_time_s": self.step * self.T, "wall_time_s": self.wall_loop,
                "status": self.status, "error": self.error, "model": self.model_kind,
                "mode": self.mode, "control_rate_hz": self.rate,
                "rejected": self.rejects.as_dict(), "rejected_total": self.rejects.total,
                "republished_steps": self.republish_count, "late_duplicates": self.late_duplicates,
                "published": {contract.CLOCK: self.n_published, contract.CURRENTS: self.n_published,
                              contract.GAPS: self.n_published + self.republish_count},
                "republished_at_s": sorted(ns * 1e-9 for ns in self.republished)[:200],
                "delay_samples": self.delay_samples, "ack_from": self.ack_from,
                "ack_window_steps": self.ack_window, "ack_wait_s": self.ack_wait_s,
                "ack_waits": self.ack_waits,
                "acknowledged_s": {a: ns * 1e-9 for a, ns in self.acked.items()},
                "real_time_factor_target": self.rtf_target,
                "pace_lag_max_s": self.pace_lag_max_s, "pace_late_steps": self.pace_late_steps,
                "final_ack_wait_s": self.final_ack_wait_s,
                "lock_time_s": self.lock_since, "locked_magnets": self.locked_magnets,
                "names": self.names}
        self._hist.close(meta)


def main(args=None, make=None):
    """The ``plant`` executable. ``make`` (a host process, e.g. ``maglev_bringup loop``): returns
    ``(plant, others)``: nodes, or hosts of nodes with ``service_nodes`` (like
    ``ControllerIO``), whose parameter services are served beside the plant's and which are
    destroyed after it (their data path: :meth:`PlantNode.cohost`)."""
    ros_io.prepare_process()
    from rclpy.exceptions import ParameterException
    rclpy.init(args=args)
    node = None
    others = []
    services = None
    code = EXIT_OK
    try:
        if make is None:
            node = PlantNode()
        else:
            node, others = make()
        served = [n for o in others for n in getattr(o, "service_nodes", [o])]
        services = ros_io.ServiceThread(node, *served)     # ros2 param list|get|set while the loop runs
        code = node.run()
    except (PlantError, ParameterError) as exc:
        print(f"plant: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except ParameterException as exc:
        print(f"plant: parameter: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except (KeyboardInterrupt, SystemExit):
        if node is not None:
            node.status = "interrupted"
    except Exception:  # noqa: BLE001 - a publish racing SIGINT/SIGTERM is a normal exit
        if rclpy.ok():
            raise
        if node is not None:
            node.status = "interrupted"
    finally:
        if services is not None:
            services.stop()
        if node is not None:
            try:
                node.write_history()
            finally:
                node.loop.destroy()
                node.io.destroy_node()
                node.destroy_node()
        for n in others:
            n.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
