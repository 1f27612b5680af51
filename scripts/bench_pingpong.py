#!/usr/bin/env python3
"""Two-process rclpy round trips through the shipped transport (maglev_interfaces.wait, .codecs, .qos).

The ceiling of any lock-step loop on this host right now: a ``ping`` process publishes the
/clock-sized message of step k (``codecs.ClockCodec``, raw CDR, reliable as the plant
publishes), a ``pong`` process takes it raw through ``wait.WaitLoop``/``take_raw`` (best
effort, as the controllers read) and answers with the same stamp; ping waits for the answer
before step k + 1. Prints the round trips per second. Used by scripts/bench_closed_loop.py;
the findings behind the node design are in docs/lockstep_findings.md.

    python scripts/bench_pingpong.py [--seconds 3]
"""
import argparse
import os
import subprocess
import sys
import time


def _role(name, seconds):
    import rclpy
    from rosgraph_msgs.msg import Clock

    from maglev_interfaces import codecs, wait
    from maglev_interfaces.qos import qos_for
    rclpy.init()
    node = rclpy.create_node(f"maglev_pingpong_{name}")
    mine, theirs = ("/maglev_bench/ping", "/maglev_bench/pong") if name == "ping" else \
        ("/maglev_bench/pong", "/maglev_bench/ping")
    pub = node.create_publisher(Clock, mine, qos_for("/clock", "publisher"))
    sub = node.create_subscription(Clock, theirs, lambda m: None, qos_for("/clock", "lockstep"), raw=True)
    loop = wait.WaitLoop(node, [sub])
    codec = codecs.ClockCodec()
    publish = pub.handle.publish_raw
    try:
        if name == "pong":
            while True:
                if loop.wait(0.5):
                    for raw in wait.take_raw(sub, Clock):
                        publish(raw)
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            loop.wait(0.05)
        k, n, t0, end = 0, 0, None, None
        while True:
            publish(codec.encode(k))
            got = False
            deadline = time.monotonic() + 0.05
            while not got:
                if loop.wait(max(deadline - time.monotonic(), 0.0)):
                    got = any(codecs.ClockCodec.decode(r) == k for r in wait.take_raw(sub, Clock))
                elif time.monotonic() >= deadline:
                    break            # lost before the match settled: say it again
            if not got:
                continue
            k += 1
            if k == 200:             # warm-up done
                t0 = time.monotonic()
                end = t0 + seconds
            elif t0 is not None:
                n += 1
                if time.monotonic() >= end:
                    print(f"{n / (time.monotonic() - t0):.0f}", flush=True)
                    return
    finally:
        loop.destroy()
        node.destroy_node()
        rclpy.try_shutdown()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--role", choices=("ping", "pong"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role:
        return _role(args.role, args.seconds)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    me = [sys.executable, os.path.abspath(__file__), "--seconds", str(args.seconds), "--role"]
    pong = subprocess.Popen(me + ["pong"])
    try:
        out = subprocess.run(me + ["ping"], capture_output=True, text=True, timeout=60 + 2 * args.seconds)
    finally:
        pong.terminate()
        pong.wait(timeout=10)
    if out.returncode != 0:
        print(out.stderr, file=sys.stderr)
        return out.returncode
    print(f"{out.stdout.strip()} round trips/s (two processes, the raw wait-set path, "
          "reliable writer, best-effort reader)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
