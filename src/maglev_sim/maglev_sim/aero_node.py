"""``aero``: vehicle speed and steady aerodynamic load (Eq. 4) on the sim clock.

The profile is a function of sim time, so the node publishes each sample ahead of
time, stamped with the sim time it applies from: samples at t_m = m / publish_rate_hz
up to ``lead_periods`` (5) periods beyond the latest ``/clock`` (and t_0 .. t_lead at
start-up, before any clock). ``/maglev/speed`` (m/s) goes out just before the
``/maglev/aero`` sample of the same t_m (force.z = lift N, torque.y = pitching moment
N m, header.stamp = t_m). The plant and the controllers apply at step k the latest
sample stamped at or before t_k, and the plant does not step before it holds a sample
stamped at or after t_k: the load takes effect at a stated sim time, not on arrival, and
two runs of a scenario are identical.

Parameters: profile (constant|ramp|table), kmh, from_kmh, to_kmh,
rate_kmh_per_s, start_s, table_t_s, table_kmh, cl, cth, publish_rate_hz,
lead_periods, vehicle_file (all read-only), batch_period_s (0.005: after reading /clock the
node naps this long, at most a quarter of the lead at the measured sim-time rate, so it
wakes once per batch of steps, not once per step).
"""
from __future__ import annotations

import struct
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from maglev_interfaces import contract
from maglev_interfaces import ros_io
from maglev_core.model import aero_load
from maglev_core.model.params import ParameterError, load_vehicle_params
from maglev_core.scenario import ScenarioError, scenario_from_dict


class AeroNode(Node):
    def __init__(self):
        super().__init__("maglev_aero")
        D = lambda name, default, desc, **kw: ros_io.declare(self, name, default, desc, **kw)  # noqa: E731
        prof = D("profile", "constant", "speed profile: constant | ramp | table")
        speed = {"profile": prof}
        if prof == "constant":
            speed["kmh"] = D("kmh", 0.0, "constant speed (km/h)", lo=0.0)
        elif prof == "ramp":
            speed.update(from_kmh=D("from_kmh", 0.0, "ramp start speed (km/h)", lo=0.0),
                         to_kmh=D("to_kmh", 0.0, "ramp end speed (km/h)", lo=0.0),
                         rate_kmh_per_s=D("rate_kmh_per_s", 1.0, "ramp rate (km/h per s of sim time)"),
                         start_s=D("start_s", 0.0, "sim time the ramp starts (s)", lo=0.0))
        else:
            ts = list(D("table_t_s", [0.0, 1.0], "table: sim times (s), increasing"))
            vs = list(D("table_kmh", [0.0, 0.0], "table: speeds (km/h) at table_t_s"))
            if len(ts) != len(vs):
                raise ScenarioError(f"parameters table_t_s and table_kmh: lengths differ ({len(ts)} vs {len(vs)})")
            speed["points"] = [[float(a), float(b)] for a, b in zip(ts, vs)]
        cl = D("cl", 0.0, "lift coefficient C_L (up +)")
        cth = D("cth", 0.0, "pitching-moment coefficient C_theta")
        rate = D("publish_rate_hz", 100.0, "samples per second of sim time", lo=1e-3, hi=1e5)
        self.lead = int(D("lead_periods", contract.AERO_LEAD_PERIODS,
                          "samples published ahead of the latest /clock", lo=1, hi=100000))
        # validate through the scenario schema so errors read the same
        sc = scenario_from_dict({"duration_s": 1.0, "speed": speed,
                                 "aero": {"cl": cl, "cth": cth, "publish_rate_hz": rate}},
                                source="aero parameters")
        self.profile = sc.speed
        self.cl, self.cth = sc.cl, sc.cth
        self.period_ns = int(round(1e9 / sc.aero_rate_hz))
        self.params = load_vehicle_params(D("vehicle_file", "", "vehicle parameter file (\"\" = TR08)") or None)
        lq = ros_io.state_qos()
        self.pub_speed = self.create_publisher(Float64, contract.local(contract.SPEED), lq)
        self.pub_aero = self.create_publisher(WrenchStamped, contract.local(contract.AERO), lq)
        self.io = ros_io.io_node(self)
        self.sub_clock = self.io.create_subscription(Clock, contract.local(contract.CLOCK), lambda m: None,
                                                     ros_io.sensor_qos(), raw=True)
        self.loop = ros_io.WaitLoop(self.io, [self.sub_clock])
        # /clock comes every step; the samples go out lead_periods ahead, so the node can read
        # the clock in batches (at most a quarter of the lead at the measured sim-time rate)
        self.batch = ros_io.Batcher(float(D("batch_period_s", 0.005, "nap after reading /clock (wall s; "
                                            "at most a quarter of the lead at the measured rate)",
                                            lo=0.0, hi=1.0)), self.lead * self.period_ns * 1e-9)
        self.next_m = 0           # index of the next sample to publish (stamp next_m * period)
        self.m_speed = Float64()
        self.m_aero = WrenchStamped()
        self.m_aero.header.frame_id = "car_body"
        self.rejects = ros_io.Rejects(self.get_logger())
        self.last_clock_ns = None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", ros_io.source_qos())
        self.create_timer(1.0, self._diagnostics)       # served by the parameter-service thread

    def publish_at(self, t_ns: int):
        t = t_ns * 1e-9
        v = self.profile.speed_mps(t)
        load = aero_load(self.params, v, self.cl, self.cth)
        self.m_speed.data = v
        ros_io.set_stamp(self.m_aero.header.stamp, t_ns)
        self.m_aero.wrench.force.z = load.lift
        self.m_aero.wrench.torque.y = load.moment
        self.pub_speed.publish(self.m_speed)     # first: the plant pairs it with the next load
        self.pub_aero.publish(self.m_aero)

    def publish_until(self, t_ns: int):
        """Every sample stamped up to ``t_ns`` + the lead not sent yet, in stamp order."""
        last_m = t_ns // self.period_ns + self.lead
        while self.next_m <= last_m:
            self.publish_at(self.next_m * self.period_ns)
            self.next_m += 1

    def spin(self):
        self.publish_until(0)          # t_0 .. t_lead before any clock (latched for late joiners)
        while True:
            got = self.loop.wait(0.5)
            last = None
            if got:
                for raw in ros_io.take_raw(self.sub_clock, Clock):
                    try:
                        last = ros_io.ClockCodec.decode(raw)
                    except struct.error as exc:       # a truncated message
                        self.rejects.reject(contract.CLOCK, "malformed message",
                                            f"{len(raw)} bytes: {type(exc).__name__}")
            if last is None:
                continue
            self.last_clock_ns = last
            if last < (self.next_m - self.lead - 1) * self.period_ns - 10**9:
                # the clock jumped back by more than a second: a new run, start the samples again
                self.next_m = 0
            self.publish_until(last)
            self.batch.nap(last * 1e-9)

    def _diagnostics(self):
        level = DiagnosticStatus.WARN if self.rejects.total else DiagnosticStatus.OK
        msg = f"published {self.next_m} samples (up to t = {max(self.next_m - 1, 0) * self.period_ns * 1e-9:.3f} s)"
        if self.rejects.total:
            msg += f"; rejected {self.rejects.total} messages"
        vals = {"samples_published": self.next_m, "lead_periods": self.lead,
                "last_clock_s": None if self.last_clock_ns is None else self.last_clock_ns * 1e-9,
                "rejected_total": self.rejects.total}
        for (topic, reason), n in list(self.rejects.counts.items()):
            vals[f"rejected {topic} {reason}"] = n
        arr = DiagnosticArray()
        if self.last_clock_ns is not None:
            ros_io.set_stamp(arr.header.stamp, self.last_clock_ns)
        arr.status = [ros_io.diagnostic_status("maglev aero", self.get_name(), level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)

    def destroy_node(self):
        self.loop.destroy()
        self.io.destroy_node()
        super().destroy_node()


def main(args=None):
    return ros_io.run_node("aero", AeroNode, AeroNode.spin, (ScenarioError, ParameterError), args)


if __name__ == "__main__":
    sys.exit(main())
