#!/usr/bin/env python3
"""What a take costs the 1 kHz loop in rclpy: of an empty subscription (typed and serialized)
and of an aero load (a typed take builds the WrenchStamped object; the hot path takes the CDR
bytes and reads the two numbers it needs, maglev_interfaces.inputs).

Prints microseconds per take, the median of ``--repeat`` runs, in one process (publisher and
subscription of one node: what is measured is the take, not the transport).

    python scripts/bench_take.py [--repeat 5] [--n 2000]

Sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and, unless set, a ``ROS_DOMAIN_ID`` of its
own (derived from the pid).
"""
import argparse
import os
import statistics
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--n", type=int, default=2000, help="messages (takes) per run")
    a = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile
    from maglev_interfaces import cdr
    from maglev_interfaces.inputs import StampedInputs

    class _Counts:
        def reject(self, *a):
            raise AssertionError(a)

        def ignore(self, *a):
            raise AssertionError(a)

    rclpy.init()
    node = rclpy.create_node("bench_take")
    qos = QoSProfile(depth=a.n + 10)
    sub = node.create_subscription(WrenchStamped, "/bench_take/aero", lambda m: None, qos)
    pub = node.create_publisher(WrenchStamped, "/bench_take/aero", qos)
    take = sub.handle.take_message
    out = {k: [] for k in ("empty, typed", "empty, serialized", "load, typed + held",
                           "load, serialized + held")}

    def fill():
        for k in range(a.n):
            m = WrenchStamped()
            m.header.frame_id = "R"
            m.header.stamp.nanosec = 1000 * k
            m.wrench.force.z = 1.0
            pub.publish(m)
        deadline = time.monotonic() + 5.0
        while sub.handle.take_message(WrenchStamped, True) is None and time.monotonic() < deadline:
            time.sleep(0.01)        # matched and delivered (the first taken: one fewer below)

    try:
        for _ in range(a.repeat):
            for raw, key in ((False, "empty, typed"), (True, "empty, serialized")):
                t0 = time.perf_counter()
                for _ in range(a.n):
                    take(WrenchStamped, raw)
                out[key].append((time.perf_counter() - t0) / a.n)
            for raw, key in ((False, "load, typed + held"), (True, "load, serialized + held")):
                fill()
                inp = StampedInputs(_Counts(), lambda f: f == "R", with_speed=False)
                n = 0
                t0 = time.perf_counter()
                while True:
                    r = take(WrenchStamped, raw)
                    if r is None:
                        break
                    inp.add_load(r[0], 0)
                    n += 1
                out[key].append((time.perf_counter() - t0) / max(n, 1))
    finally:
        node.destroy_node()
        rclpy.shutdown()
    print(f"rclpy take, us per take (median of {a.repeat} runs of {a.n}):")
    for k, v in out.items():
        print(f"  {k:26s} {1e6 * statistics.median(v):7.2f}")
    print(f"  (a WrenchStamped's CDR read alone: "
          f"{1e6 * _time(lambda b=cdr.encode_wrench_stamped(5, (0, 0, 1.0), (0, 2.0, 0)): cdr.parse_wrench_stamped(b)):.2f})")


def _time(f, n=20000):
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


if __name__ == "__main__":
    main()
