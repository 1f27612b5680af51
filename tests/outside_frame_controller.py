"""A frame controller written against docs/interfaces.md only: no import of the maglev packages.

usage: python outside_frame_controller.py FRAME ACTIVE_FROM_S KP KD NODE_NAME

Takes frame FRAME over from sim time ACTIVE_FROM_S: declares itself, latched, on
/maglev/frame{j}/gains with that window ("Handing a frame over"), and answers the gaps stamped
from then on with the PD law of docs/interfaces.md ("The law, bit for bit"), evaluated in the
order given there, so that with the same gains its voltages are those of maglev_pd, bit for bit.
Prints "first t_ns=<stamp>" when it answers its first step, and "answered <n>" at exit.
"""
import json
import math
import sys

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

FRAME, T_FROM, KP, KD, NAME = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
# TR08 (config/vehicle_tr08.yaml, as docs/interfaces.md lists them)
M_C, M_B, G = 39000.0, 3000.0, 9.8
MU0, DELTA0, TURNS, R, AREA = 1.2566370614359173e-06, 0.010, 290.0, 0.61, 0.311
W = M_C * G / 16 + M_B * G / 4                       # one magnet's share of the weight, N
T_FROM_NS = int(round(T_FROM * 1e9))

rclpy.init()
node = rclpy.create_node(NAME)
sensor = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
state_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
# voltages RELIABLE (REP 2003: a data source offers the default; the plant reads either way, and a
# recorder already recording the frame's reliable stream goes on without switching)
reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
pub_v = node.create_publisher(JointState, f"/maglev/frame{FRAME}/voltage", reliable)
pub_decl = node.create_publisher(String, f"/maglev/frame{FRAME}/gains", latched)


def declare(run):
    """The declaration (latched): gains, node, the run answered ("" before it is known) and the
    window, docs/interfaces.md "Handing a frame over"."""
    pub_decl.publish(String(data=json.dumps({
        "frame": FRAME, "law": "pd", "kp": KP, "kd": KD, "ki": 0.0, "node": node.get_fully_qualified_name(),
        "run": run, "state": "active", "active_from_s": T_FROM, "active_until_s": None})))


declare("")
names = [f"f{FRAME}m{k}" for k in range(1, 5)]
loads = []                       # (stamp ns, lift N, moment N m), as published
state = {"n": 0, "run": ""}


def on_aero(m):
    loads.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.wrench.force.z, m.wrench.torque.y))


def load_at(t_ns):
    """The load stamped at or before t_ns (the aero node publishes ahead)."""
    best = None
    for s, lift, moment in loads:
        if s <= t_ns and (best is None or s >= best[0]):
            best = (s, lift, moment)
    return best


def on_gaps(m):
    if m.header.frame_id != state["run"]:
        state["run"] = m.header.frame_id        # the run the plant runs: declared again with it
        declare(state["run"])
    t_ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
    if t_ns < T_FROM_NS:
        return                              # not this controller's step yet
    load = load_at(t_ns)
    if load is None:
        return                              # no load for t_k yet: the plant says the step again
    _, lift, moment = load
    if moment != 0.0:
        raise SystemExit("this controller feeds forward lift only")
    force = W - lift / 16
    i0 = 2.0 * DELTA0 / TURNS * math.sqrt(force) / math.sqrt(MU0 * AREA)
    ff = R * i0
    idx = {n: i for i, n in enumerate(m.name)}
    v = [ff + KP * (m.position[idx[n]] - DELTA0) + KD * m.velocity[idx[n]] for n in names]
    out = JointState(name=names, effort=v)
    out.header = m.header                   # the gaps' header: its stamp and the run identity
    pub_v.publish(out)
    if state["n"] == 0:
        print(f"first t_ns={t_ns}", flush=True)
    state["n"] += 1


node.create_subscription(WrenchStamped, "/maglev/aero", on_aero, state_qos)
node.create_subscription(JointState, "/maglev/gaps", on_gaps, sensor)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, Exception):
    pass
print(f"answered {state['n']}", flush=True)
