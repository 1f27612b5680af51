"""The topic contract: every topic name, message type and QoS of the system.

This is the one place that defines them (documented in docs/interfaces.md);
an outside controller is written against this table. No ROS import here, so
tools and tests can read the contract without a ROS environment.

=============================  ==========================  ===============================
topic                          type                        content
=============================  ==========================  ===============================
/clock                         rosgraph_msgs/Clock         sim time, published by the plant
/maglev/gaps                   sensor_msgs/JointState      name[16] f{j}m{k}; position = gap
                                                           delta (m); velocity = d delta/dt
                                                           (m/s); stamp = sim time of step k
/maglev/currents               sensor_msgs/JointState      same names; effort = coil current (A)
/maglev/frame{j}/voltage       sensor_msgs/JointState      stamp = stamp of the gaps message it
                                                           answers; names f{j}m1..f{j}m4;
                                                           effort = absolute coil voltage (V)
/maglev/aero                   geometry_msgs/WrenchStamped force.z = lift F_Az (N, up +);
                                                           torque.y = pitching moment (N m,
                                                           sign of Eqs. 12-13 as printed)
/maglev/guideway               sensor_msgs/JointState      names f{j}m{k}; position = guideway
                                                           displacement r_n under magnet n (m,
                                                           down +); velocity = dr_n/dt (m/s);
                                                           stamp = sim time of step k (with a
                                                           scenario guideway only)
/maglev/car_body               sensor_msgs/JointState      names z_c, theta_c; position (m, rad),
                                                           velocity, effort = acceleration
                                                           (m/s^2 down +, rad/s^2 front down +)
                                                           of the car body; stamp = step k
/maglev/speed                  geometry_msgs/TwistStamped  twist.linear.x = vehicle speed (m/s),
                                                           stamped like the /maglev/aero sample
                                                           it goes with (applies from that stamp)
/maglev/progress               std_msgs/Header             acknowledgement: frame_id = consumer
                                                           node name, stamp = last sim time taken
=============================  ==========================  ===============================

**A train of cars** (``n_cars`` > 1, issue 21): the topics of each car i move under
``/maglev/car{i}/`` (:func:`car_topic`): ``/maglev/car2/gaps``, ``/maglev/car2/frame3/voltage``,
``/maglev/car2/aero``; the train's speed, the loop declaration, the acknowledgements, ``/clock``
and ``/diagnostics`` stay the train's, under their one-car names. A one-car run keeps the names
above (car 0: "the lone car").

Every stamped message of a run carries the run identity as ``header.frame_id``
(:mod:`maglev_interfaces.identity`): a message of another run is ignored and counted.

QoS follows REP 2003: every data source publishes RELIABLE, VOLATILE (system
default); the lock-step consumers subscribe BEST_EFFORT (sensor-data QoS), which
matches a reliable writer at no extra cost; a recorder subscribes RELIABLE and gets
every sample (the plant waits for its acknowledgements, see PROGRESS).
"""
from __future__ import annotations

N_FRAMES = 4
MAGNETS_PER_FRAME = 4
#: a run of one car (the lone car, the one-car topic names)
ONE_CAR = 1
#: the most cars a train over ROS may have (each adds 4 frame controllers and 16 magnets)
MAX_CARS = 8

CLOCK = "/clock"
GAPS = "/maglev/gaps"
CURRENTS = "/maglev/currents"
AERO = "/maglev/aero"
SPEED = "/maglev/speed"
#: the increments of the load that unsteady aerodynamic events add (geometry_msgs/WrenchStamped:
#: force.z = dF N, torque.y = dM N m, the sign of AERO), stamped like AERO and published with
#: each of its samples when the scenario has events (docs/events.md): a disturbance the plant
#: adds to the load; the controllers feed forward AERO only
AERO_EVENT = "/maglev/aero_event"
#: the increments of the *known* events alone (same message and stamps as AERO_EVENT), published
#: when a scenario marks an event ``known: true``: what the controllers feed forward
AERO_KNOWN = "/maglev/aero_known"
VOLTAGE_TEMPLATE = "/maglev/frame{j}/voltage"
#: the guideway irregularity each magnet sees (docs/guideway.md), published by the plant each
#: step when the scenario has a ``guideway``
GUIDEWAY = "/maglev/guideway"
#: the car body's heave and pitch with their rates and accelerations (effort), every step
CAR_BODY = "/maglev/car_body"
CAR_BODY_NAMES = ("z_c", "theta_c")
#: latched (transient local) std_msgs/String, JSON {"frame", "law", "kp", "kd", "ki", "node"}:
#: how a controller declares its gains to the monitor
GAINS_TEMPLATE = "/maglev/frame{j}/gains"

#: latched (transient local) std_msgs/String, JSON {"control_rate_hz", "delay_samples",
#: "vehicle_file", "model", "node"}: the plant's declaration of the loop's run-wide facts, which
#: every other node learns from here (maglev_interfaces.lockstep.LoopDeclaration)
LOOP = "/maglev/loop"

#: std_msgs/Header acknowledgements of consumers that must not lose a sample (a recorder, the
#: monitor): frame_id = the consumer's node name, stamp = the last sim time whose messages it
#: has fully taken. A plant with ``ack_from`` listing that name does not publish step k until
#: the consumer has acknowledged t_(k - ack_window_steps).
PROGRESS = "/maglev/progress"

DIAGNOSTICS = "/diagnostics"
#: the stability monitor's eigenvalue track (std_msgs/Float64MultiArray, re/im interleaved)
MONITOR_EIGENVALUES = "/maglev/monitor/eigenvalues"
#: the stability monitor's verdict as numbers a plot can take (sensor_msgs/JointState, stamped
#: with sim time, frame_id the run; the names below, in this order, each value in ``position``)
MONITOR_STATE = "/maglev/monitor/state"
#: ``level``: 0 OK, 1 WARN, 2 ERROR (diagnostic_msgs' levels); ``re_1..re_4``: the real parts of the
#: four rightmost eigenvalues of the loop that runs (1/s, conjugate pairs once, largest first; NaN
#: where there are fewer); speeds in km/h; NaN where the monitor has no value yet
MONITOR_STATE_NAMES = ("speed_kmh", "predicted_critical_speed_kmh", "margin_kmh",
                       "largest_real_part_per_s", "level", "re_1", "re_2", "re_3", "re_4")

#: type names as ROS spells them (package/msg/Type)
TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    GAPS: "sensor_msgs/msg/JointState",
    CURRENTS: "sensor_msgs/msg/JointState",
    AERO: "geometry_msgs/msg/WrenchStamped",
    AERO_EVENT: "geometry_msgs/msg/WrenchStamped",
    AERO_KNOWN: "geometry_msgs/msg/WrenchStamped",
    SPEED: "geometry_msgs/msg/TwistStamped",
    GUIDEWAY: "sensor_msgs/msg/JointState",
    CAR_BODY: "sensor_msgs/msg/JointState",
    PROGRESS: "std_msgs/msg/Header",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    MONITOR_EIGENVALUES: "std_msgs/msg/Float64MultiArray",
    MONITOR_STATE: "sensor_msgs/msg/JointState",
    LOOP: "std_msgs/msg/String",
}

#: Queue depth (KEEP_LAST) of every topic's publisher: deeper than the plant's acknowledgement
#: window (ACK_WINDOW_STEPS), so a reliable writer never overwrites a sample a waited-for
#: reader has not acknowledged.
QOS_DEPTH = 100

#: queue depth of a reader of a ``state`` topic (the stamped aero load and speed): the history of
#: a reader is shared by all the topic's writers, and this many samples (10 s of the aero node's
#: 100 Hz) keep another process flooding the topic from pushing this run's out
STATE_READER_DEPTH = 1000

#: default window of the acknowledgement protocol: the plant publishes step k only once every
#: consumer it waits for has acknowledged t_(k - ACK_WINDOW_STEPS). 80 (was 50): the train's
#: monitor, at nice +5 beside a busy loop, takes 13-30 ms of wall time for one eigen-update of
#: the three cars' loop and then drains what came meanwhile; at 50 the loop waited for it a few
#: times a second (docs/train.md, Speed). Unacknowledged samples stay below QOS_DEPTH.
ACK_WINDOW_STEPS = 80

#: the farthest ahead of the step being taken (s of sim time) that a stamped input (an aero
#: sample) may be: one stamped later is refused and counted (the aero node's lead must be shorter)
INPUT_HORIZON_S = 10.0

#: how far ahead (in publish periods) the aero node publishes the stamped load and speed, so
#: the plant and the controllers hold the input for t_k before they reach step k
AERO_LEAD_PERIODS = 5

#: QoS class of each topic (:func:`maglev_interfaces.qos.qos_for` builds the profiles):
#: ``sensor``  published RELIABLE, KEEP_LAST(100), VOLATILE (REP 2003: a data source offers
#:             the system default); the lock-step consumers subscribe BEST_EFFORT (sensor-data
#:             QoS; a lost sample is covered by the plant's stall re-publish), a recorder
#:             RELIABLE; voltages may be published with either reliability;
#: ``state``   RELIABLE, KEEP_LAST(100), TRANSIENT_LOCAL: stamped slow inputs a late joiner must
#:             get (subscribe RELIABLE: every stamped sample counts for the lock-step);
#: ``latched`` RELIABLE, KEEP_LAST(1), TRANSIENT_LOCAL: declarations;
#: ``reliable`` RELIABLE, KEEP_LAST(100), VOLATILE: diagnostics, acknowledgements.
QOS_CLASS = {
    "/clock": "sensor",
    "/maglev/gaps": "sensor",
    "/maglev/currents": "sensor",
    "/maglev/frame{j}/voltage": "sensor",
    "/maglev/aero": "state",
    "/maglev/aero_event": "state",
    "/maglev/aero_known": "state",
    "/maglev/speed": "state",
    "/maglev/guideway": "sensor",
    "/maglev/car_body": "sensor",
    "/maglev/frame{j}/gains": "latched",
    "/diagnostics": "reliable",
    "/maglev/progress": "reliable",
    "/maglev/monitor/eigenvalues": "state",
    "/maglev/monitor/state": "state",
    "/maglev/loop": "latched",
}


#: What a publisher of each QoS class offers, (reliability, durability, depth): the one table of
#: the system's QoS. The nodes build their rclpy profiles from it (maglev_interfaces.qos), the
#: recorder records with its durability, synthetic logs carry it as the offered profile.
OFFERED_QOS = {
    "sensor": ("reliable", "volatile", QOS_DEPTH),
    "state": ("reliable", "transient_local", QOS_DEPTH),
    "latched": ("reliable", "transient_local", 1),
    "reliable": ("reliable", "volatile", QOS_DEPTH),
}
#: How the lock-step consumers (plant, controllers, aero) read the 1 kHz ``sensor`` streams:
#: REP 2003's sensor-data QoS, which matches a reliable or a best-effort writer.
LOCKSTEP_READER_QOS = ("best_effort", "volatile", QOS_DEPTH)


def offered_qos(topic: str) -> tuple:
    """(reliability, durability, depth) a publisher of a contract topic offers (``reliable``
    class for a topic outside the contract)."""
    return OFFERED_QOS[qos_class(topic) or "reliable"]


def qos_class(topic: str) -> str:
    """QoS class of a contract topic (``/maglev/frame3/voltage`` -> ``sensor``), or None."""
    import re
    generic = re.sub(r"/frame\d+/", "/frame{j}/", re.sub(r"^/maglev/car\d+/", "/maglev/", topic))
    return QOS_CLASS.get(generic)


#: the topics each car of a train has of its own (the rest are the train's)
PER_CAR = (GAPS, CURRENTS, AERO, AERO_EVENT, AERO_KNOWN, GUIDEWAY, CAR_BODY, VOLTAGE_TEMPLATE, GAINS_TEMPLATE)


def car_topic(topic: str, car: int = 0) -> str:
    """The name of a per-car topic for car ``car`` of a train (``/maglev/gaps`` ->
    ``/maglev/car2/gaps``); car 0 is the lone car and keeps the one-car name. A topic that is the
    train's (speed, loop, progress, clock, diagnostics) is returned unchanged."""
    car = int(car)
    if not 0 <= car <= MAX_CARS:
        raise ValueError(f"car must be 0 (the lone car) or 1..{MAX_CARS}, got {car!r}")
    import re
    generic = re.sub(r"/frame\d+/", "/frame{j}/", topic)
    if car == 0 or generic not in PER_CAR:
        return topic
    return f"/maglev/car{car}/" + topic[len("/maglev/"):]


def cars_of(n_cars: int) -> range:
    """The car indices of a run of ``n_cars`` cars: (0,) for the lone car, 1..N for a train."""
    n = int(n_cars)
    if not 1 <= n <= MAX_CARS:
        raise ValueError(f"n_cars must be 1..{MAX_CARS}, got {n_cars!r}")
    return range(0, 1) if n == 1 else range(1, n + 1)


def local(topic: str) -> str:
    """The name a node creates the topic with: ``/maglev/...`` becomes
    ``maglev/...`` so a node namespace (``ros2 launch ... namespace:=veh1``)
    moves the whole system to ``/veh1/maglev/...``; ``/clock`` and
    ``/diagnostics`` stay global, as ROS tools expect."""
    return topic[1:] if topic.startswith("/maglev/") else topic


def voltage_topic(frame: int) -> str:
    """``/maglev/frame{j}/voltage`` for frame j = 1..4."""
    if not 1 <= int(frame) <= N_FRAMES:
        raise ValueError(f"frame must be 1..{N_FRAMES}, got {frame!r}")
    return VOLTAGE_TEMPLATE.format(j=int(frame))


def gains_topic(frame: int) -> str:
    """``/maglev/frame{j}/gains``: the latched gain declaration of frame j's controller."""
    voltage_topic(frame)  # validates the frame
    return GAINS_TEMPLATE.format(j=int(frame))


def magnet_name(frame: int, magnet: int) -> str:
    return f"f{frame}m{magnet}"


def magnet_names() -> list:
    """The 16 names in state order (Eq. 16): f1m1, f1m2, ..., f4m4."""
    return [magnet_name(j, k) for j in range(1, N_FRAMES + 1) for k in range(1, MAGNETS_PER_FRAME + 1)]


def frame_magnet_names(frame: int) -> list:
    return [magnet_name(frame, k) for k in range(1, MAGNETS_PER_FRAME + 1)]


def all_topics(n_cars: int = ONE_CAR) -> dict:
    """Every topic of the contract with its type name (of a train of ``n_cars``: every car's)."""
    t = {}
    for car in cars_of(n_cars):
        for topic, type_name in TYPES.items():
            t[car_topic(topic, car)] = type_name
        for j in range(1, N_FRAMES + 1):
            t[car_topic(voltage_topic(j), car)] = "sensor_msgs/msg/JointState"
            t[car_topic(gains_topic(j), car)] = "std_msgs/msg/String"
    return t
