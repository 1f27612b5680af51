"""``aero``: vehicle speed and steady aerodynamic load (Eq. 4) on the sim clock.

The profile is a function of sim time, so the node publishes each sample ahead of
time, stamped with the sim time it applies from: samples at t_m = m / publish_rate_hz
up to ``lead_periods`` (5) periods beyond the latest step of the run (the stamp of the
latest ``/maglev/gaps`` of this run; t_0 .. t_lead at start-up, before any step).
``/maglev/speed`` (TwistStamped: twist.linear.x = speed m/s) goes out just before the
``/maglev/aero`` sample of the same t_m (force.z = lift N, torque.y = pitching moment
N m), both stamped t_m with the run identity as frame_id (maglev_interfaces.identity). The
node takes its time from this run's gaps, never from ``/clock``: another clock on the domain
does not move it. A train (``cars_cl``, ``cars_cth``: one pair per car) gets each car's load
on ``/maglev/car{i}/aero``, all of the stamps of the one ``/maglev/speed``, and the node takes
its time from car 1's gaps. With ``events_json`` (unsteady events, docs/events.md) each sample's
load increments of the events go out on ``/maglev/aero_event`` (a train's, per car) just
before its load, to a plant that declares it takes them (``aero_events``; to any other, nothing
is published at all: a run never goes on without its events); the increments of the events
marked ``known`` alone go out on ``/maglev/aero_known`` for the controllers to feed forward. The plant and the controllers apply at step k the latest
sample stamped at or before t_k, and the plant does not step before it holds a sample
stamped at or after t_k: the load takes effect at a stated sim time, not on arrival, and
two runs of a scenario are identical.

Parameters: :data:`maglev_sim.aero_params.AERO` (the profile, the coefficients, the rate
and lead of the samples; after reading /clock the node naps ``batch_period_s``, at most a
quarter of the lead at the measured sim-time rate, so it wakes once per batch of steps). The
vehicle (air density, reference area and length of Eq. 4) is the one the plant declares on
``/maglev/loop``: the node publishes nothing before that declaration.
"""
from __future__ import annotations

import struct
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from maglev_core.errors import MaglevError
from maglev_core.model import aero_load
from maglev_core.model.events import event_coefficients, events_from_json
from maglev_core.model.params import load_vehicle_params
from maglev_core.speed import speed_profile
from maglev_interfaces import contract, lockstep
from maglev_interfaces.codecs import JointStateCodec, set_stamp
from maglev_interfaces.qos import qos_for
from maglev_interfaces.ros_node import Rejects, SimClock, declare_table, diagnostic_status, io_node, run_node
from maglev_interfaces.wait import Batcher, WaitLoop, take_raw
from maglev_sim.aero_params import AERO


class AeroNode(Node):
    def __init__(self):
        super().__init__("maglev_aero")
        self.sim_clock = SimClock(self)     # use_sim_time: the ROS clock follows the gaps stamps
        P = declare_table(self, AERO)
        if len(P["table_t_s"]) != len(P["table_kmh"]):
            raise MaglevError(f"parameters table_t_s and table_kmh: lengths differ "
                              f"({len(P['table_t_s'])} vs {len(P['table_kmh'])})")
        self.profile = speed_profile(P["profile"], P["kmh"], P["from_kmh"], P["to_kmh"], P["rate_kmh_per_s"],
                                     P["start_s"], list(zip(P["table_t_s"], P["table_kmh"])),
                                     where="aero parameters")
        self.cl, self.cth = P["cl"], P["cth"]
        if len(P["cars_cl"]) != len(P["cars_cth"]):
            raise MaglevError(f"parameters cars_cl and cars_cth: lengths differ "
                              f"({len(P['cars_cl'])} vs {len(P['cars_cth'])})")
        if len(P["cars_cl"]) > contract.MAX_CARS:
            raise MaglevError(f"parameter cars_cl: {len(P['cars_cl'])} cars, at most {contract.MAX_CARS}")
        for name, single in (("cars_cl", "cl"), ("cars_cth", "cth")):
            for i, v in enumerate(P[name]):
                _, why = AERO[single].problem(v)      # each car's coefficient as the lone car's
                if why:
                    raise MaglevError(f"parameter {name}[{i}] (car {i + 1}): {why}")
        #: (C_L, C_theta) of each car: the lone car's (cl, cth; or a one-car cars_cl), or the train's
        self.coefficients = (list(zip(P["cars_cl"], P["cars_cth"])) if P["cars_cl"]
                             else [(self.cl, self.cth)])
        self.n_cars = len(self.coefficients)
        cars = contract.cars_of(self.n_cars)
        self.events = events_from_json(P["events_json"], self.n_cars)
        self.period_ns = int(round(1e9 / P["publish_rate_hz"]))
        if P["lead_periods"] * self.period_ns > contract.INPUT_HORIZON_S * 1e9:
            raise MaglevError(f"parameters lead_periods and publish_rate_hz: a lead of {P['lead_periods']} "
                              f"periods at {P['publish_rate_hz']:g} Hz is beyond the "
                              f"{contract.INPUT_HORIZON_S:g} s that the plant accepts ahead of a step")
        self.lead = lockstep.Lead(self.period_ns, P["lead_periods"])
        self.params = None        # the vehicle of the plant's /maglev/loop declaration
        pub = lambda t, m: self.create_publisher(m, contract.local(t), qos_for(t, "publisher"))  # noqa: E731
        self.pub_speed = pub(contract.SPEED, TwistStamped)
        self.pubs_aero = [pub(contract.car_topic(contract.AERO, i), WrenchStamped) for i in cars]
        # the events' increments, per car: made when the plant declares that it takes them
        self._event_topics = [contract.car_topic(contract.AERO_EVENT, i) for i in cars]
        self._pub = pub
        self.pubs_event = []
        self.m_event = WrenchStamped()
        # the known events' increments (what the controllers feed forward), when there are any
        self.known = [e for e in self.events if e.known]
        self.pubs_known = ([pub(contract.car_topic(contract.AERO_KNOWN, i), WrenchStamped) for i in cars]
                           if self.known else [])
        self.pub_diag = pub(contract.DIAGNOSTICS, DiagnosticArray)
        self.io = io_node(self)
        self.rejects = Rejects(self.get_logger())
        # the run's time: the stamps of its gaps (sensor-data QoS, taken raw, only the header read)
        self.gaps_topic = contract.car_topic(contract.GAPS, cars[0])
        self.sub_gaps = self.io.create_subscription(JointState, contract.local(self.gaps_topic), lambda m: None,
                                                    qos_for(contract.GAPS, "lockstep"), raw=True)
        self.loop_decl = lockstep.LoopListener(self.io, self.rejects, P["run_id"])
        self.c_gaps = None        # the run's gaps (frame_id = its identity), once declared
        self.loop = WaitLoop(self.io, [self.sub_gaps, self.loop_decl.sub])
        # /clock comes every step; the samples go out lead_periods ahead, so the node can read
        # the clock in batches (at most a quarter of the lead at the measured sim-time rate)
        self.batch = Batcher(P["batch_period_s"], self.lead.lead * self.period_ns * 1e-9)
        self.m_speed = TwistStamped()
        self.m_aero = WrenchStamped()
        self.last_clock_ns = None
        self.create_timer(1.0, self._diagnostics)       # served by the parameter-service thread

    @property
    def next_m(self) -> int:
        return self.lead.next_m

    def publish_at(self, t_ns: int):
        t = t_ns * 1e-9
        v = self.profile.speed_mps(t)
        self.m_speed.twist.linear.x = v
        set_stamp(self.m_speed.header.stamp, t_ns)
        set_stamp(self.m_aero.header.stamp, t_ns)
        self.pub_speed.publish(self.m_speed)     # first: a consumer pairs them by stamp
        if self.pubs_event:                       # before the load: the load completes a sample
            set_stamp(self.m_event.header.stamp, t_ns)
            for pubs, events in ((self.pubs_known, self.known), (self.pubs_event, self.events)):
                for car, pub in enumerate(pubs, start=1):
                    dcl, dcth = event_coefficients(events, t, car=car)
                    inc = aero_load(self.params, v, float(dcl), float(dcth))
                    self.m_event.wrench.force.z = inc.lift
                    self.m_event.wrench.torque.y = inc.moment
                    pub.publish(self.m_event)
        for pub, (cl, cth) in zip(self.pubs_aero, self.coefficients):
            load = aero_load(self.params, v, cl, cth)
            self.m_aero.wrench.force.z = load.lift
            self.m_aero.wrench.torque.y = load.moment
            pub.publish(self.m_aero)

    def publish_until(self, t_ns: int):
        """Every sample stamped up to ``t_ns`` + the lead not sent yet, in stamp order."""
        for m in self.lead.due(t_ns):
            self.publish_at(m * self.period_ns)

    def _on_loop(self) -> bool:
        """The plant declared its loop: the vehicle of Eq. 4 and the run identity. True once there
        is one."""
        decl = self.loop_decl.declaration
        if decl.n_cars != self.n_cars:
            self.rejects.reject(contract.LOOP, "another number of cars",
                                f"the plant declares {decl.n_cars} cars, this node has {self.n_cars}")
            self.get_logger().error(f"the plant runs {decl.n_cars} cars, this node's cars_cl/cars_cth give "
                                    f"{self.n_cars}: nothing published")
            return False
        if self.events and not decl.aero_events:
            self.rejects.reject(contract.LOOP, "a plant that takes no events",
                                "this node has events; the plant's aero_events is false")
            self.get_logger().error(f"this node has {len(self.events)} event(s) but the plant does not add "
                                    f"them to the load (its parameter aero_events is false): nothing "
                                    "published, so no run goes on without its events")
            return False
        if decl.aero_events and not self.pubs_event:
            self.pubs_event = [self._pub(t, WrenchStamped) for t in self._event_topics]
        run = decl.run
        if self.c_gaps is None or self.c_gaps.frame_id != run:
            if self.c_gaps is not None:
                self.lead.next_m = 0          # a new run: its samples from t_0 again
            self.c_gaps = JointStateCodec(contract.magnet_names(), frame_id=run)
            self.m_speed.header.frame_id = self.m_aero.header.frame_id = run
            self.m_event.header.frame_id = run
            if self.params is not None:
                self.publish_until(0)
        try:
            self.params = load_vehicle_params(self.loop_decl.declaration.vehicle_file or None)
        except MaglevError as exc:
            self.rejects.reject(contract.LOOP, "unreadable vehicle file", str(exc))
            self.get_logger().error(f"the plant's vehicle file cannot be read here: {exc}; nothing published")
        return self.params is not None

    def spin(self):
        while self.params is None:      # nothing to publish before the plant says which vehicle
            ready = self.loop.wait(0.5)
            if ready and self.loop_decl.poll():
                self._on_loop()
            if ready:
                take_raw(self.sub_gaps, JointState)   # steps already running: nothing to lead yet
        self.publish_until(0)          # t_0 .. t_lead before any step (latched for late joiners)
        while True:
            got = self.loop.wait(0.5)
            last = None
            if got:
                if self.loop_decl.sub.handle.pointer in got and self.loop_decl.poll():
                    self._on_loop()
                for raw in take_raw(self.sub_gaps, JointState):
                    if not self.c_gaps.frame_ok(raw):
                        self.rejects.ignore(self.gaps_topic, "another run")
                        continue
                    try:
                        sec, nsec = struct.unpack_from("<iI", raw, 4)
                    except struct.error as exc:       # a truncated message
                        self.rejects.reject(self.gaps_topic, "malformed message",
                                            f"{len(raw)} bytes: {type(exc).__name__}")
                        continue
                    ns = sec * 1_000_000_000 + nsec
                    last = ns if last is None else max(last, ns)
            if last is None:
                continue
            self.last_clock_ns = last
            self.sim_clock.advance(last)       # use_sim_time: the ROS clock follows the gaps
            self.publish_until(last)
            self.batch.nap(last * 1e-9)

    def _diagnostics(self):
        level = DiagnosticStatus.WARN if self.rejects.total else DiagnosticStatus.OK
        msg = f"published {self.next_m} samples (up to t = {max(self.next_m - 1, 0) * self.period_ns * 1e-9:.3f} s)"
        if self.rejects.total:
            msg += f"; rejected {self.rejects.total} messages"
        vals = {"samples_published": self.next_m, "lead_periods": self.lead.lead, "n_cars": self.n_cars,
                "events": len(self.events),
                "have_loop_declaration": self.params is not None,
                "last_step_s": None if self.last_clock_ns is None else self.last_clock_ns * 1e-9,
                "run_id": self.loop_decl.run or "", **self.rejects.diagnostic_values()}
        arr = DiagnosticArray()
        arr.header.frame_id = self.loop_decl.run or ""
        if self.last_clock_ns is not None:
            set_stamp(arr.header.stamp, self.last_clock_ns)
        arr.status = [diagnostic_status("maglev aero", self.get_name(), level, msg, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)

    def destroy_node(self):
        self.loop.destroy()
        self.io.destroy_node()
        super().destroy_node()


def main(args=None):
    return run_node("aero", AeroNode, AeroNode.spin, args, own_signals="raise")


if __name__ == "__main__":
    sys.exit(main())
