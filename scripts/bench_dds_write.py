#!/usr/bin/env python3
"""What one DDS write of the 1 kHz loop costs, with Fast DDS's defaults and with the shipped
profile (config/fastdds.xml), in CPU of the writing process (its thread and DDS's own).

A writer process publishes a voltage-sized ``sensor_msgs/JointState`` (raw CDR, as the frame
controllers do) on 12 topics, 2000 times each 0.5 ms apart (a three-car step's 12 voltage
writes), to a reader in another process that subscribes RELIABLE (as the recorder does).
Prints, for each profile, the writing thread's and the whole process's CPU per write, and its
Fast DDS event thread's, each the median over ``--repeat`` runs.

    python scripts/bench_dds_write.py [--repeat 3] [--steps 2000]

Sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and, unless set, a ``ROS_DOMAIN_ID`` of its
own (the pid's).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

TOPICS = 12
ROOT = Path(__file__).resolve().parent.parent


def _thread_cpu() -> dict:
    """CPU seconds of each thread of this process, by thread name (summed over equal names)."""
    tck = os.sysconf("SC_CLK_TCK")
    out = {}
    for t in Path("/proc/self/task").iterdir():
        try:
            fields = (t / "stat").read_text().rsplit(")", 1)[1].split()
            name = (t / "comm").read_text().strip()
        except OSError:
            continue
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tck
    return out


def _writer(steps: int) -> dict:
    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from maglev_interfaces.qos import qos_for
    rclpy.init()
    node = rclpy.create_node("maglev_bench_dds_writer")
    pubs = [node.create_publisher(JointState, f"/maglev_bench/car1/frame{j}/voltage",
                                  qos_for("/maglev/frame1/voltage", "publisher")) for j in range(TOPICS)]
    reader = subprocess.Popen([sys.executable, __file__, "--role", "reader"], stdin=subprocess.PIPE)
    try:
        while any(p.get_subscription_count() < 1 for p in pubs):
            time.sleep(0.02)
        m = JointState(name=["f1m1", "f1m2", "f1m3", "f1m4"], effort=[200.0, 201.0, 202.0, 203.0])
        m.header.frame_id = "maglev-bench-run"
        raw = serialize_message(m)
        publish = [p.handle.publish_raw for p in pubs]
        for _ in range(200):                  # warm-up: the match settled, the queues primed
            for w in publish:
                w(raw)
            time.sleep(0.0005)
        t0, th0 = time.process_time(), time.thread_time()
        by0 = _thread_cpu()
        for _ in range(steps):
            for w in publish:
                w(raw)
            time.sleep(0.0005)
        t1, th1 = time.process_time(), time.thread_time()
        by1 = _thread_cpu()
        n = steps * TOPICS
        ev = sum(v - by0.get(k, 0.0) for k, v in by1.items() if k.startswith("dds.ev"))
        return {"thread_us": 1e6 * (th1 - th0) / n, "process_us": 1e6 * (t1 - t0) / n,
                "event_thread_us": 1e6 * ev / n}
    finally:
        reader.terminate()
        reader.wait()
        node.destroy_node()
        rclpy.try_shutdown()


def _reader():
    import rclpy
    from sensor_msgs.msg import JointState

    from maglev_interfaces.qos import qos_for
    rclpy.init()
    node = rclpy.create_node("maglev_bench_dds_reader")
    subs = [node.create_subscription(JointState, f"/maglev_bench/car1/frame{j}/voltage", lambda m: None,
                                     qos_for("/maglev/frame1/voltage", "reader"), raw=True)
            for j in range(TOPICS)]
    try:
        rclpy.spin(node)
    except BaseException:  # noqa: BLE001 - ended by the writer
        pass
    del subs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--role", choices=["writer", "reader"], help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.role == "reader":
        _reader()
        return 0
    if a.role == "writer":
        print(json.dumps(_writer(a.steps)))
        return 0
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    profiles = {"Fast DDS defaults": None, "config/fastdds.xml": str(ROOT / "config" / "fastdds.xml")}
    runs = {k: [] for k in profiles}
    for _ in range(a.repeat):                # interleaved: the machine's drift hits both alike
        for label, path in profiles.items():
            e = dict(env)
            if path is None:
                e.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
            else:
                e["FASTRTPS_DEFAULT_PROFILES_FILE"] = path
            out = subprocess.run([sys.executable, __file__, "--role", "writer", "--steps", str(a.steps)],
                                 env=e, capture_output=True, text=True, check=True).stdout
            runs[label].append(json.loads(out.strip().splitlines()[-1]))
    print(f"one write of a voltage message to a RELIABLE reader of another process "
          f"({TOPICS} topics x {a.steps} writes, median of {a.repeat}):")
    print(f"  {'profile':22s} {'writer thread':>14s} {'event thread':>13s} {'whole process':>14s}")
    for label, rs in runs.items():
        med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
        print(f"  {label:22s} {med['thread_us']:11.1f} us {med['event_thread_us']:10.1f} us "
              f"{med['process_us']:11.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
