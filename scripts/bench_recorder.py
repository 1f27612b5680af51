#!/usr/bin/env python3
"""Benchmark of the MCAP recorder and of ``maglev analyze`` (issue: MCAP recording).

1. Recorder throughput. A load generator process publishes the default run's
   topic mix (every contract topic with the nodes' QoS and message sizes: /clock,
   gaps, currents and four voltages per step, aero and speed at 100 Hz per
   1 kHz, diagnostics, gain declarations, the monitor's eigenvalues) at FACTOR
   times the default rate (default 5: 5000 steps/s, ~36,000 messages/s) for
   SECONDS; the installed ``recorder`` records it. Printed: the rate offered,
   per topic published vs recorded (read back from the closed MCAP file), the
   loss, the recorder's CPU share and the file size.
2. ``maglev analyze`` of a 60 s log (made with
   :func:`maglev_log.synthetic_log.write_synthetic_log`, the default run's
   topic mix at 1 kHz): wall time of the whole command, target <= 5 s.

Usage: ``python scripts/bench_recorder.py [--factor 5] [--seconds 10]`` after
``source ros2_ws/activate.sh`` (or ``make bench``).
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

GENERATOR = textwrap.dedent(r'''
    import json, sys, time
    import numpy as np
    import rclpy
    from rclpy.node import Node
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, String
    from maglev_interfaces import cdr
    from maglev_interfaces import contract
    from maglev_interfaces import codecs
    from maglev_interfaces.qos import qos_for
    factor, seconds = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    n = Node("maglev_load_generator")
    sq, st, rq = (qos_for(contract.CLOCK, "lockstep"), qos_for(contract.AERO, "publisher"),
                  qos_for(contract.DIAGNOSTICS, "publisher"))
    names = contract.magnet_names()
    pubs = {
        contract.CLOCK: (n.create_publisher(Clock, contract.CLOCK, sq), None),
        contract.GAPS: (n.create_publisher(JointState, "maglev/gaps", sq), None),
        contract.CURRENTS: (n.create_publisher(JointState, "maglev/currents", sq), None),
        contract.AERO: (n.create_publisher(WrenchStamped, "maglev/aero", st), None),
        contract.SPEED: (n.create_publisher(Float64, "maglev/speed", st), None),
        contract.DIAGNOSTICS: (n.create_publisher(DiagnosticArray, "/diagnostics", rq), None),
        contract.MONITOR_EIGENVALUES: (n.create_publisher(Float64MultiArray, "maglev/monitor/eigenvalues", st), None),
    }
    volt = {j: n.create_publisher(JointState, f"maglev/frame{j}/voltage", sq) for j in range(1, 5)}
    gains = {j: n.create_publisher(String, f"maglev/frame{j}/gains", qos_for(contract.gains_topic(j), "publisher")) for j in range(1, 5)}
    allpubs = [p for p, _ in pubs.values()] + list(volt.values()) + list(gains.values())
    t0 = time.monotonic()
    while any(p.get_subscription_count() < 1 for p in allpubs):
        if time.monotonic() - t0 > 20:
            print(json.dumps({"error": "recorder did not subscribe"})); sys.exit(1)
        time.sleep(0.05)
    time.sleep(0.5)
    cg = codecs.JointStateCodec(names, fields=("position", "velocity"))
    cc = codecs.JointStateCodec(names, fields=("effort",))
    cv = {j: codecs.JointStateCodec(contract.frame_magnet_names(j), fields=("effort",)) for j in range(1, 5)}
    clk = codecs.ClockCodec()
    diag = cdr.encode_diagnostic_array(0, [{"level": 0, "name": "maglev stability monitor", "message": "ok",
                                            "hardware_id": "m", "values": {f"k{i}": "1.0" for i in range(18)}}])
    eig = cdr.encode_float64_multiarray(np.zeros(56), [("eigenvalue", 28, 56), ("re,im", 2, 2)])
    count = {k: 0 for k in list(pubs) + [contract.voltage_topic(j) for j in range(1, 5)]
             + [contract.gains_topic(j) for j in range(1, 5)]}
    for j in range(1, 5):
        gains[j].publish(String(data=json.dumps({"frame": j, "kp": 1800, "kd": 200, "ki": 0})))
        count[contract.gains_topic(j)] += 1
    g = np.full(16, 0.01); z = np.zeros(16)
    rate = 1000.0 * factor
    steps = int(seconds * rate)
    wall0 = time.monotonic()
    for k in range(steps):
        due = wall0 + k / rate
        d = due - time.monotonic()
        if d > 2e-4:
            time.sleep(d)
        ns = k * 1_000_000
        pubs[contract.GAPS][0].publish(cg.encode(ns, position=g, velocity=z)); count[contract.GAPS] += 1
        pubs[contract.CLOCK][0].publish(clk.encode(ns)); count[contract.CLOCK] += 1
        pubs[contract.CURRENTS][0].publish(cc.encode(ns, effort=g)); count[contract.CURRENTS] += 1
        for j in range(1, 5):
            volt[j].publish(cv[j].encode(ns, effort=g[:4])); count[contract.voltage_topic(j)] += 1
        if k % 10 == 0:
            w = WrenchStamped(); w.wrench.force.z = 1.0
            pubs[contract.AERO][0].publish(w); count[contract.AERO] += 1
            pubs[contract.SPEED][0].publish(Float64(data=100.0)); count[contract.SPEED] += 1
        if k % 20 == 0:
            pubs[contract.MONITOR_EIGENVALUES][0].publish(eig); count[contract.MONITOR_EIGENVALUES] += 1
        if k % 100 == 0:
            pubs[contract.DIAGNOSTICS][0].publish(diag); count[contract.DIAGNOSTICS] += 1
    wall = time.monotonic() - wall0
    time.sleep(1.0)
    print(json.dumps({"published": count, "wall_s": wall, "steps": steps}))
    n.destroy_node(); rclpy.try_shutdown()
''')


def _cpu_s(pid):
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def recorder_exe():
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix("maglev_monitor")) / "lib" / "maglev_monitor" / "recorder")


def bench_recorder(factor, seconds, tmp):
    from maglev_log import mcap_log
    out = Path(tmp) / "bench_bag"
    stats = Path(tmp) / "stats.json"
    rec = subprocess.Popen([recorder_exe(), "--ros-args", "-p", f"output:={out}", "-p", f"stats_file:={stats}"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(1.0)
    cpu0, t0 = _cpu_s(rec.pid), time.monotonic()
    gen = subprocess.run([sys.executable, "-c", GENERATOR, str(factor), str(seconds)], capture_output=True,
                         text=True, timeout=120 + 3 * seconds)
    cpu1, t1 = _cpu_s(rec.pid), time.monotonic()
    rec.send_signal(signal.SIGINT)
    log = rec.communicate(timeout=60)[0]
    if gen.returncode != 0:
        raise SystemExit(f"load generator failed: {gen.stderr.strip()[-2000:]}")
    res = json.loads(gen.stdout.strip().splitlines()[-1])
    reader = mcap_log.LogReader(out)
    reader.summary()
    recorded = reader.counts
    total_pub = sum(res["published"].values())
    offered = total_pub / res["wall_s"]
    print(f"recorder at {factor:g}x the default rate: {res['steps']} steps in {res['wall_s']:.2f} s "
          f"({res['steps'] / res['wall_s']:.0f} steps/s, {offered:,.0f} messages/s offered)")
    lost_total = 0
    for topic, n in sorted(res["published"].items()):
        r = recorded.get(topic, 0)
        lost_total += max(0, n - r)
        extra = "  (+ the recorder's own status)" if topic == "/diagnostics" and r > n else ""
        print(f"  {topic:32s} published {n:7d}  recorded {r:7d}  lost {max(0, n - r):5d}{extra}")
    print(f"  total: published {total_pub}, recorded {sum(recorded.values())}, lost {lost_total} "
          f"({100.0 * lost_total / max(total_pub, 1):.3f} %); recorder CPU {100 * (cpu1 - cpu0) / (t1 - t0):.0f} % "
          f"of one core; file {reader.size / 1e6:.1f} MB, exit {rec.returncode}"
          f"  [target: no loss at 5x]")
    if rec.returncode != 0:
        print(log[-2000:])
    return lost_total


def bench_analyze(tmp, seconds=60.0):
    from maglev_log.synthetic_log import write_synthetic_log
    t = time.perf_counter()
    info = write_synthetic_log(Path(tmp) / "log60", duration_s=seconds)
    made = time.perf_counter() - t
    exe = shutil.which("maglev")
    cmd = [exe] if exe else [sys.executable, "-m", "maglev_bringup.cli"]
    times = []
    for _ in range(3):
        t = time.perf_counter()
        p = subprocess.run(cmd + ["analyze", info["path"], "--out", str(Path(tmp) / "report"), "--quiet"],
                           capture_output=True, text=True, timeout=120)
        times.append(time.perf_counter() - t)
        if p.returncode != 0:
            raise SystemExit(f"maglev analyze failed: {p.stderr}")
    rep = json.loads((Path(tmp) / "report" / "report.json").read_text())
    n = sum(info["counts"].values())
    print(f"maglev analyze of a {seconds:g} s log ({n:,} messages, {Path(info['path']).stat().st_size / 1e6:.1f} MB; "
          f"made in {made:.1f} s): {min(times):.2f} s best, {max(times):.2f} s worst of 3, with plots "
          f"[target <= 5 s]; found {rep['failure_mode']} at {rep['growth_rate_per_s']:+.4f} 1/s, "
          f"{rep['frequency_hz']:.2f} Hz")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--factor", type=float, default=5.0)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--skip-analyze", action="store_true")
    a = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    with tempfile.TemporaryDirectory(prefix="maglev_bench_rec_") as tmp:
        bench_recorder(a.factor, a.seconds, tmp)
        if not a.skip_analyze:
            bench_analyze(tmp)


if __name__ == "__main__":
    main()
