#!/usr/bin/env python3
"""Benchmark rclpy (ROS 2 Jazzy, Fast DDS) patterns for a 1 kHz lock-step simulation.

Question answered: can 1 plant process + 4 controller processes, all Python rclpy,
run >= 1000 lock-step rounds per second of wall time on a 2-core machine, and with
which implementation pattern?

One round (= one 1 ms simulation step k):
  plant  -> /maglev/gaps            sensor_msgs/JointState, 16 names, position[16], velocity[16],
                                     header.stamp = k * 1 ms
  plant  -> /clock                  rosgraph_msgs/Clock        (optional, "extras")
  plant  -> /maglev/currents        sensor_msgs/JointState, 16 names, effort[16] (optional, "extras")
  ctrl j -> /maglev/frame{j}/voltage sensor_msgs/JointState, 4 names, effort[4], stamp copied
  The plant advances to k+1 only when all four voltages stamped k have arrived.

Sections (all by default, pick with --sections):
  ops       per-operation costs inside one process (build/publish/take/(de)serialize ...)
  pingpong  two-process round trip of std_msgs/Float64, per pattern
  lockstep  1 plant + 4 controllers (+ optional monitor/recorder processes), per pattern

Patterns ("modes"):
  executor  the standard rclpy executor: callbacks + SingleThreadedExecutor.spin_once()
            (rclpy.spin() is a loop around the same spin_once)
  events    rclpy.experimental.EventsExecutor (C++ executor shipped in rclpy 7.1), same callbacks
  waitset   hand-made loop over rclpy's C-level WaitSet + Subscription.take_message()
            (deserialized messages, Publisher.publish(msg) with a reused message object)
  raw       waitset loop, but take_message(raw=True) + struct parsing of the CDR bytes and
            publish_raw() of a pre-serialized template patched with struct.pack_into()
  events_raw / executor_raw   EventsExecutor / SingleThreadedExecutor with raw=True subscriptions
            and the same CDR handling as "raw"

Lock-step configs are "mode[:opt:opt...]" (see parse_lockstep_cfg): noextras, be, d100, all,
mon, rec, pm=<mode of monitor/recorder>, pace=1, rt, rtx, nogc, udp, async, pin=0/1.

Usage:
  python scripts/bench_rclpy_lockstep.py               # default set, about a minute
  python scripts/bench_rclpy_lockstep.py --full        # whole matrix, 5 s per config (~6 min)
  python scripts/bench_rclpy_lockstep.py --sections lockstep --duration 5 --repeat 3
  python scripts/bench_rclpy_lockstep.py --sections lockstep --lockstep-configs raw:noextras,raw:be:d100
  python scripts/bench_rclpy_lockstep.py --json out.json

ROS_AUTOMATIC_DISCOVERY_RANGE (default LOCALHOST) and ROS_DOMAIN_ID (default 42) are set for
the children unless already set in the environment. Children are started with
sys.executable and this same file (--role ...); they are sent SIGINT (then SIGKILL) when a
run ends, on exit, on Ctrl-C, and they also get SIGTERM if this parent dies (PR_SET_PDEATHSIG).
"""

import argparse
import array
import atexit
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time

NAMES16 = [f"f{f}m{m}" for f in range(1, 5) for m in range(1, 5)]
G0 = 0.010          # nominal gap [m]
DT = 0.001          # sim step [s]
STALL_S = 0.05      # plant re-publishes the current step if no complete round after this


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------
# child-side helpers (only import rclpy inside children)
# ----------------------------------------------------------------------------------------

def _child_setup(cfg):
    """Die with the parent; apply CPU affinity / real-time priority before DDS threads exist."""
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:
        pass
    if os.getppid() == 1:
        sys.exit(1)
    if cfg.get("cpus"):
        os.sched_setaffinity(0, cfg["cpus"])          # inherited by threads created later
    if cfg.get("rt"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(cfg["rt"])))
        except OSError as e:
            log(f"SCHED_FIFO not permitted: {e}")


def _emit(tag, obj=None):
    line = tag if obj is None else f"{tag} {json.dumps(obj)}"
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def _qos(cfg):
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, DurabilityPolicy
    rel = ReliabilityPolicy.BEST_EFFORT if cfg.get("qos", "rel") == "be" else ReliabilityPolicy.RELIABLE
    hist = HistoryPolicy.KEEP_ALL if cfg.get("history", "last") == "all" else HistoryPolicy.KEEP_LAST
    return QoSProfile(depth=int(cfg.get("depth", 10)), reliability=rel, history=hist,
                      durability=DurabilityPolicy.VOLATILE)


def _stamp_to_k(sec, nsec):
    return sec * 1000 + (nsec + 500_000) // 1_000_000


def _k_to_stamp(k):
    return k // 1000, (k % 1000) * 1_000_000


class _Cdr:
    """Offsets into little-endian XCDR1 serialized messages (4-byte encapsulation header).

    Templates are serialized once with rclpy.serialization and patched in place; offsets of
    float64 arrays are located with sentinel values, so no hand-written layout is trusted.
    """

    @staticmethod
    def template(msg, field, n):
        from rclpy.serialization import serialize_message
        sentinel = [1.0e300 + i * 1.0e290 for i in range(n)]
        setattr(msg, field, sentinel)
        b = serialize_message(msg)
        off = b.find(struct.pack(f"<{n}d", *sentinel))
        assert off > 0 and b[1] == 1, "unexpected CDR layout"
        setattr(msg, field, [0.0] * n)
        b = bytearray(serialize_message(msg))
        return b, off

    @staticmethod
    def js_offsets(b):
        """Walk a serialized sensor_msgs/JointState; return (pos_off, n, vel_off, n, eff_off, n)."""
        uI = struct.unpack_from
        o = 4 + 8                                   # encapsulation + stamp
        n = uI("<I", b, o)[0]; o += 4 + n           # frame_id
        o = ((o + 3) & ~3)
        cnt = uI("<I", b, o)[0]; o += 4
        for _ in range(cnt):                        # names
            o = ((o + 3) & ~3)
            n = uI("<I", b, o)[0]; o += 4 + n
        res = []
        for _ in range(3):                          # position, velocity, effort
            o = ((o + 3) & ~3)
            n = uI("<I", b, o)[0]; o += 4
            if n:
                o = ((o - 4 + 7) & ~7) + 4          # 8-alignment relative to CDR body
            res += [o, n]
            o += 8 * n
        return res


# ----------------------------------------------------------------------------------------
# role: ops (per-operation costs in one process)
# ----------------------------------------------------------------------------------------

def role_ops(cfg):
    from rclpy.node import Node
    from rclpy.serialization import serialize_message, deserialize_message
    from rclpy.impl.implementation_singleton import rclpy_implementation as _r
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    node = Node("bench_ops")
    qos = _qos({"depth": 1000})
    pub = node.create_publisher(JointState, "/bench_ops/js", qos)
    sub = node.create_subscription(JointState, "/bench_ops/js", lambda m: None, qos)
    pub_nosub = node.create_publisher(JointState, "/bench_ops/nosub", 10)
    pub_clock = node.create_publisher(Clock, "/bench_ops/clock", 10)
    sh = sub.handle
    res = {}
    scale = float(cfg.get("scale", 1.0))

    def bench(key, fn, n=20000):
        n = max(200, int(n * scale))
        fn()
        t = time.perf_counter()
        for _ in range(n):
            fn()
        res[key] = (time.perf_counter() - t) / n * 1e6

    pos = [G0] * 16
    vel = [0.0] * 16
    pos_arr = array.array("d", pos)

    def build():
        m = JointState()
        m.header.stamp.sec = 1
        m.header.stamp.nanosec = 2
        m.name = NAMES16
        m.position = pos
        m.velocity = vel
        return m
    bench("build new JointState(16 names,pos,vel)", build)
    msg = build()

    def update():
        st = msg.header.stamp
        st.sec = 1
        st.nanosec = 3
        msg.position = pos
        msg.velocity = vel
    bench("update reused msg (stamp + 2 lists)", update)

    def update_arr():
        msg.position = pos_arr
        msg.velocity = pos_arr
    bench("update reused msg (2 array.array)", update_arr)

    deadline = time.monotonic() + 2.0
    while sub.handle.get_publisher_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)

    def drain():
        while sh.take_message(JointState, True) is not None:
            pass
    bench("publish(reused JointState16), no subscriber", lambda: pub_nosub.publish(msg), 5000)
    cmsg = Clock()

    def pub_clk():
        cmsg.clock.sec = 1
        cmsg.clock.nanosec = 4
        pub_clock.publish(cmsg)
    bench("publish(Clock) no subscriber", pub_clk, 5000)

    # publish with 1 local subscriber; drain in between so history never fills
    # publish with 1 subscriber in the same process (KEEP_LAST: its queue just overwrites)
    bench("publish(reused JointState16), 1 local subscriber", lambda: pub.publish(msg), 5000)
    bench("build new JointState16 + publish, 1 local subscriber", lambda: pub.publish(build()), 5000)
    drain()
    ser = serialize_message(msg)
    res["serialized size JointState16 [bytes]"] = len(ser)
    bench("serialize_message(JointState16)", lambda: serialize_message(msg))
    bench("deserialize_message(JointState16)", lambda: deserialize_message(ser, JointState))
    tmpl, _ = _Cdr.template(build(), "position", 16)
    offs = _Cdr.js_offsets(bytes(tmpl))

    def patch_pub():
        b = tmpl
        struct.pack_into("<iI", b, 4, 1, 5)
        struct.pack_into("<16d", b, offs[0], *pos)
        struct.pack_into("<16d", b, offs[2], *vel)
        pub.handle.publish_raw(bytes(b))
    bench("patch CDR template + publish_raw, 1 local subscriber", patch_pub, 5000)
    drain()

    import random
    rnd = random.Random(7)
    for _ in range(300):                  # self-check of the CDR walker against rclpy's deserializer
        m = JointState()
        m.header.frame_id = "f" * rnd.randint(0, 9)
        m.header.stamp.sec, m.header.stamp.nanosec = rnd.randint(0, 10**6), rnd.randint(0, 999999999)
        m.name = ["n" * rnd.randint(0, 7) for _ in range(rnd.randint(0, 17))]
        m.position = [rnd.random() for _ in range(rnd.randint(0, 17))]
        m.velocity = [rnd.random() for _ in range(rnd.randint(0, 17))]
        m.effort = [rnd.random() for _ in range(rnd.randint(0, 17))]
        b = serialize_message(m)
        o = _Cdr.js_offsets(b)
        assert struct.unpack_from("<iI", b, 4) == (m.header.stamp.sec, m.header.stamp.nanosec)
        for (off, n), f in zip(((o[0], o[1]), (o[2], o[3]), (o[4], o[5])),
                               ("position", "velocity", "effort")):
            assert list(struct.unpack_from(f"<{n}d", b, off)) == list(getattr(m, f)), "CDR walker mismatch"

    def parse_raw():
        o = _Cdr.js_offsets(ser)
        struct.unpack_from("<iI", ser, 4)
        struct.unpack_from("<16d", ser, o[0])
        struct.unpack_from("<16d", ser, o[2])
    bench("parse raw CDR (walk + unpack stamp,pos,vel)", parse_raw)

    def take_batch(raw, batches=6, n=200):
        per = []
        for _ in range(batches):
            drain()
            for _ in range(n):
                pub.publish(msg)
            time.sleep(0.05)
            got = 0
            t = time.perf_counter()
            while True:
                r = sh.take_message(JointState, raw)
                if r is None:
                    break
                got += 1
            dt = time.perf_counter() - t
            if got:
                per.append(dt / got * 1e6)
        return min(per) if per else float("nan")
    res["take_message(JointState16) deserialized"] = take_batch(False)
    res["take_message(JointState16, raw=True)"] = take_batch(True)
    drain()
    bench("take_message on empty subscription", lambda: sh.take_message(JointState, False))

    ctx = node.context.handle
    gc = _r.GuardCondition(ctx)
    ws = _r.WaitSet(1, 1, 0, 0, 0, 0, ctx)

    def ws_wait(tmo):
        ws.clear_entities()
        ws.add_subscription(sh)
        ws.add_guard_condition(gc)
        ws.wait(tmo)
    bench("WaitSet clear+add+wait(0), nothing ready", lambda: ws_wait(0), 3000)
    bench("WaitSet construct", lambda: _r.WaitSet(1, 1, 0, 0, 0, 0, ctx))

    def gc_wait():
        gc.trigger_guard_condition()
        ws_wait(-1)
    bench("GuardCondition trigger + WaitSet wait (ready)", gc_wait)

    # same-process publish -> wait -> take loops (no context switch to another process)
    fp = node.create_publisher(Float64, "/bench_ops/f", 10)
    fs = node.create_subscription(Float64, "/bench_ops/f", lambda m: None, 10)
    fmsg = Float64()
    ws1 = _r.WaitSet(1, 0, 0, 0, 0, 0, ctx)

    def pwt():
        fp.publish(fmsg)
        ws1.clear_entities()
        ws1.add_subscription(fs.handle)
        ws1.wait(100_000_000)
        fs.handle.take_message(Float64, False)
    bench("Float64 publish+WaitSet wait+take (same process)", pwt, 5000)
    node.destroy_subscription(sub)

    ex = SingleThreadedExecutor()
    ex.add_node(node)
    bench("SingleThreadedExecutor.spin_once(0) idle", lambda: ex.spin_once(timeout_sec=0), 1000)

    def pex():
        fp.publish(fmsg)
        ex.spin_once(timeout_sec=0.1)
    bench("Float64 publish+SingleThreadedExecutor.spin_once (same proc)", pex, 2000)
    ex.remove_node(node)
    ex.shutdown()
    ee = EventsExecutor()
    ee.add_node(node)

    def pee():
        fp.publish(fmsg)
        ee.spin_once(timeout_sec=0.1)
    bench("Float64 publish+EventsExecutor.spin_once (same proc)", pee, 2000)
    ee.shutdown()
    node.destroy_node()
    _emit("RESULT", res)


# ----------------------------------------------------------------------------------------
# dispatch: one object hiding executor / EventsExecutor / hand-made wait set
# ----------------------------------------------------------------------------------------

MODES = {                       # name: (dispatch, raw CDR bytes instead of message objects)
    "executor": ("executor", False),
    "executor_raw": ("executor", True),
    "events": ("events", False),
    "events_raw": ("events", True),
    "waitset": ("waitset", False),
    "raw": ("waitset", True),
}


class WaitLoop:
    """Minimal replacement for an executor: one rcl wait set, N subscriptions + SIGINT guard.

    wait(timeout_s) returns after something became ready or the timeout expired (None: forever).
    Raises SystemExit when the context was shut down (Ctrl-C / SIGINT / rclpy.shutdown()).
    """

    def __init__(self, node, sub_handles, extra_guards=()):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _r
        from rclpy.signals import SignalHandlerGuardCondition
        self._ctx = node.context
        self._sigint_gc = SignalHandlerGuardCondition(self._ctx)   # rclpy triggers it on SIGINT
        self._gcs = [self._sigint_gc.handle] + [g.handle for g in extra_guards]
        self._subs = list(sub_handles)
        self._ws = _r.WaitSet(len(self._subs), len(self._gcs), 0, 0, 0, 0, self._ctx.handle)

    def wait(self, timeout_s):
        ws = self._ws
        ws.clear_entities()              # rcl_wait() nulls the non-ready slots: re-add every time
        for h in self._subs:
            ws.add_subscription(h)
        for g in self._gcs:
            ws.add_guard_condition(g)
        ws.wait(-1 if timeout_s is None else int(timeout_s * 1e9))   # releases the GIL
        if not self._ctx.ok():
            raise SystemExit(0)

    def destroy(self):
        try:
            self._sigint_gc.destroy()
        except Exception:
            pass


class Dispatcher:
    """subscribe(type, topic, cb, qos) then start(); spin_once(timeout_s) runs ready callbacks.

    cb gets a message object, or the serialized CDR bytes when the mode is a *raw one.
    """

    def __init__(self, node, mode):
        self.kind, self.raw = MODES[mode]
        self.node = node
        self._subs = []
        self._ex = None
        self._loop = None

    def subscribe(self, typ, topic, cb, qos, raw=None):
        raw = self.raw if raw is None else raw
        if self.kind == "waitset":
            sub = self.node.create_subscription(typ, topic, lambda m: None, qos, raw=raw)
            self._subs.append((sub.handle, typ, cb, raw))
        else:
            sub = self.node.create_subscription(typ, topic, cb, qos, raw=raw)
        return sub

    def start(self):
        if self.kind == "waitset":
            self._loop = WaitLoop(self.node, [s[0] for s in self._subs])
            subs, wait = self._subs, self._loop.wait

            def once(timeout_s):
                wait(timeout_s)
                for h, typ, cb, raw in subs:
                    take = h.take_message
                    while True:
                        r = take(typ, raw)          # (msg_or_bytes, info) or None
                        if r is None:
                            break
                        cb(r[0])
        else:
            if self.kind == "executor":
                from rclpy.executors import SingleThreadedExecutor
                self._ex = SingleThreadedExecutor()
            else:
                from rclpy.experimental import EventsExecutor
                self._ex = EventsExecutor()
            self._ex.add_node(self.node)
            ex_once, ctx = self._ex.spin_once, self.node.context

            def once(timeout_s):
                ex_once(timeout_sec=timeout_s)
                if not ctx.ok():
                    raise SystemExit(0)
        self.spin_once = once
        return once

    def shutdown(self):
        if self._ex is not None:
            self._ex.shutdown()
        if self._loop is not None:
            self._loop.destroy()


def _run_child(fn, cfg):
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init()
    try:
        fn(cfg)
    except (KeyboardInterrupt, ExternalShutdownException, SystemExit):
        pass
    finally:
        rclpy.try_shutdown()


def _hot_loop_start(cfg):
    if cfg.get("nogc"):
        import gc
        gc.collect()
        gc.freeze()
        gc.disable()


# ----------------------------------------------------------------------------------------
# roles: ping / pong
# ----------------------------------------------------------------------------------------

def role_pong(cfg):
    from rclpy.node import Node
    from std_msgs.msg import Float64
    node = Node("bench_pong")
    qos = _qos(cfg)
    pub = node.create_publisher(Float64, cfg["prefix"] + "/pong", qos)
    disp = Dispatcher(node, cfg["mode"])
    out = Float64()
    if disp.raw:
        pr = pub.handle.publish_raw

        def cb(b):
            pr(b)                       # echo the CDR bytes unchanged
    else:
        def cb(m):
            out.data = m.data
            pub.publish(out)
    disp.subscribe(Float64, cfg["prefix"] + "/ping", cb, qos)
    once = disp.start()
    _hot_loop_start(cfg)
    try:
        while True:
            once(0.5)
    finally:
        disp.shutdown()
        node.destroy_node()


def role_ping(cfg):
    from rclpy.node import Node
    from std_msgs.msg import Float64
    from rclpy.serialization import serialize_message
    dur = float(cfg["duration"])
    t_start = time.monotonic()
    node = Node("bench_ping")
    qos = _qos(cfg)
    pub = node.create_publisher(Float64, cfg["prefix"] + "/ping", qos)
    disp = Dispatcher(node, cfg["mode"])
    raw = disp.raw
    state = {"seq": 0, "got": -1}
    msg = Float64()
    tmpl = bytearray(serialize_message(Float64()))
    if raw:
        def cb(b):
            state["got"] = int(struct.unpack_from("<d", b, 4)[0])
    else:
        def cb(m):
            state["got"] = int(m.data)
    sub = disp.subscribe(Float64, cfg["prefix"] + "/pong", cb, qos)
    once = disp.start()

    def send():
        if raw:
            struct.pack_into("<d", tmpl, 4, float(state["seq"]))
            pub.handle.publish_raw(bytes(tmpl))
        else:
            msg.data = float(state["seq"])
            pub.publish(msg)

    while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
        once(0.01)
        if time.monotonic() - t_start > 20:
            raise RuntimeError("pong not discovered")
    t_match = time.monotonic() - t_start
    retx = 0

    def run(seconds):
        nonlocal retx
        n = 0
        end = time.monotonic() + seconds
        while True:
            state["seq"] += 1
            send()
            ts = time.monotonic()
            while state["got"] != state["seq"]:
                once(0.05)
                if state["got"] != state["seq"] and time.monotonic() - ts > STALL_S:
                    retx += 1
                    send()
                    ts = time.monotonic()
            n += 1
            if (n & 63) == 0 and time.monotonic() > end:
                return n
    run(0.3)                      # warm-up (also absorbs messages lost before the match was complete)
    retx_warm, retx = retx, 0
    _hot_loop_start(cfg)
    _emit("MEASURE_START")
    t = time.perf_counter()
    n = run(dur)
    el = time.perf_counter() - t
    _emit("MEASURE_END")
    _emit("RESULT", {"rt_per_s": n / el, "rtt_us": el / n * 1e6, "n": n, "retx": retx,
                     "retx_warmup": retx_warm, "match_s": t_match})
    disp.shutdown()
    node.destroy_node()


# ----------------------------------------------------------------------------------------
# roles: controller / plant / monitor / recorder
# ----------------------------------------------------------------------------------------

def _ctrl_law(pos, vel, base):
    # the "4 numbers": PD law on the 4 magnets of this frame
    return [-800.0 * (pos[base + i] - G0) - 20.0 * vel[base + i] for i in range(4)]


def role_ctrl(cfg):
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    j = int(cfg["frame"])
    base = 4 * (j - 1)
    p = cfg["prefix"]
    node = Node(f"bench_ctrl{j}")
    qos = _qos(cfg)
    pub = node.create_publisher(JointState, f"{p}/maglev/frame{j}/voltage", qos)
    disp = Dispatcher(node, cfg["mode"])
    out = JointState()                              # pre-built, reused every step
    out.name = [f"f{j}m{m}" for m in range(1, 5)]
    out.effort = [0.0] * 4
    if disp.raw:
        tmpl, eoff = _Cdr.template(out, "effort", 4)
        pr = pub.handle.publish_raw
        offs_cache = {}
        unpack_from, pack_into = struct.unpack_from, struct.pack_into

        def cb(b):
            offs = offs_cache.get(len(b))
            if offs is None:           # layout depends only on frame_id/names, i.e. here on the size
                offs = offs_cache.setdefault(len(b), _Cdr.js_offsets(b))
            pos = unpack_from(f"<{offs[1]}d", b, offs[0])
            vel = unpack_from(f"<{offs[3]}d", b, offs[2])
            tmpl[4:12] = b[4:12]                      # header.stamp (sec, nanosec) bytes
            pack_into("<4d", tmpl, eoff, *_ctrl_law(pos, vel, base))
            pr(bytes(tmpl))
    else:
        def cb(m):
            out.header.stamp = m.header.stamp
            out.effort = _ctrl_law(m.position, m.velocity, base)
            pub.publish(out)
    disp.subscribe(JointState, f"{p}/maglev/gaps", cb, qos)
    once = disp.start()
    _hot_loop_start(cfg)
    try:
        while True:
            once(0.5)
    finally:
        disp.shutdown()
        node.destroy_node()


def role_passive(cfg):
    """monitor: subscribes /maglev/gaps; recorder: every topic, raw=True (like rosbag2)."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from rosgraph_msgs.msg import Clock
    kind = cfg["kind"]
    p = cfg["prefix"]
    node = Node(f"bench_{kind}")
    qos = _qos(cfg)
    disp = Dispatcher(node, cfg.get("passive_mode", "executor"))
    count = [0]
    store = []
    worst = [1.0]
    if kind == "monitor":
        if disp.raw:
            def cb(b):
                count[0] += 1
                o = _Cdr.js_offsets(b)
                g = min(struct.unpack_from(f"<{o[1]}d", b, o[0]) or (1.0,))
                worst[0] = min(worst[0], g)
        else:
            def cb(m):
                count[0] += 1
                g = min(m.position) if len(m.position) else 1.0
                worst[0] = min(worst[0], g)
        disp.subscribe(JointState, f"{p}/maglev/gaps", cb, qos)
    else:
        topics = [(JointState, f"{p}/maglev/gaps"), (JointState, f"{p}/maglev/currents"),
                  (Clock, f"{p}/clock")] + [(JointState, f"{p}/maglev/frame{j}/voltage") for j in range(1, 5)]
        for typ, t in topics:
            def cb(b, t=t):
                count[0] += 1
                if len(store) < 300000:
                    store.append((t, time.monotonic_ns(), b))
            disp.subscribe(typ, t, cb, qos, raw=True)
    once = disp.start()
    _hot_loop_start(cfg)
    try:
        while True:
            once(0.5)
    finally:
        _emit("RESULT", {"kind": kind, "received": count[0]})
        disp.shutdown()
        node.destroy_node()


def role_plant(cfg):
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from rosgraph_msgs.msg import Clock
    from rclpy.serialization import serialize_message
    dur = float(cfg["duration"])
    extras = bool(cfg.get("extras", True))
    p = cfg["prefix"]
    t_start = time.monotonic()
    node = Node("bench_plant")
    qos = _qos(cfg)
    pub_g = node.create_publisher(JointState, f"{p}/maglev/gaps", qos)
    pub_c = node.create_publisher(JointState, f"{p}/maglev/currents", qos) if extras else None
    pub_k = node.create_publisher(Clock, f"{p}/clock", qos) if extras else None
    disp = Dispatcher(node, cfg["mode"])
    raw = disp.raw

    # plant state (pure python, 16 channels)
    pos = [G0 + 0.0005 * ((i % 4) - 1.5) for i in range(16)]
    vel = [0.0] * 16
    cur = [0.0] * 16
    volt = [0.0] * 16
    k = 0                      # step whose voltages we are waiting for
    have = [False] * 4

    def integrate():
        for i in range(16):
            cur[i] += DT * (volt[i] - 2.0 * cur[i]) * 50.0
            acc = 4000.0 * (pos[i] - G0) - 30.0 * cur[i]
            vel[i] += DT * acc
            pos[i] += DT * vel[i]

    gmsg = JointState()        # pre-built messages, only stamp/arrays updated per step
    gmsg.name = NAMES16
    gmsg.position = pos
    gmsg.velocity = vel
    cmsg = JointState()
    cmsg.name = NAMES16
    cmsg.effort = cur
    kmsg = Clock()
    pack_into, unpack_from = struct.pack_into, struct.unpack_from
    if raw:
        gt, _ = _Cdr.template(gmsg, "position", 16)
        goff = _Cdr.js_offsets(bytes(gt))
        ct, coff = _Cdr.template(cmsg, "effort", 16)
        kt = bytearray(serialize_message(kmsg))
        pr_g = pub_g.handle.publish_raw
        pr_c = pub_c.handle.publish_raw if extras else None
        pr_k = pub_k.handle.publish_raw if extras else None

    def publish_step():
        sec, nsec = _k_to_stamp(k)
        if raw:
            pack_into("<iI", gt, 4, sec, nsec)
            pack_into("<16d", gt, goff[0], *pos)
            pack_into("<16d", gt, goff[2], *vel)
            pr_g(bytes(gt))            # gaps first: the controllers start while we publish the rest
            if extras:
                pack_into("<iI", kt, 4, sec, nsec)
                pr_k(bytes(kt))
                pack_into("<iI", ct, 4, sec, nsec)
                pack_into("<16d", ct, coff, *cur)
                pr_c(bytes(ct))
        else:
            st = gmsg.header.stamp
            st.sec, st.nanosec = sec, nsec
            gmsg.position = pos
            gmsg.velocity = vel
            pub_g.publish(gmsg)        # gaps first: the controllers start while we publish the rest
            if extras:
                kmsg.clock = st
                pub_k.publish(kmsg)
                cmsg.header.stamp = st
                cmsg.effort = cur
                pub_c.publish(cmsg)

    def on_voltage(j, sec, nsec, eff):
        if have[j] or _stamp_to_k(sec, nsec) != k:
            return                     # duplicate (after a re-publish) or stale
        have[j] = True
        volt[4 * j:4 * j + 4] = eff

    subs = []
    ecache = {}
    for j in range(4):
        if raw:
            def cb(b, j=j):
                off = ecache.get(len(b))
                if off is None:
                    off = ecache.setdefault(len(b), _Cdr.js_offsets(b))
                sec, nsec = unpack_from("<iI", b, 4)
                on_voltage(j, sec, nsec, unpack_from(f"<{off[5]}d", b, off[4]))
        else:
            def cb(m, j=j):
                st = m.header.stamp
                on_voltage(j, st.sec, st.nanosec, m.effort)
        subs.append(disp.subscribe(JointState, f"{p}/maglev/frame{j + 1}/voltage", cb, qos))
    once = disp.start()

    # ---- discovery: wait until every reader/writer is matched
    need_g = 4 + int(cfg.get("extra_gap_subs", 0))
    need_x = int(cfg.get("extra_all_subs", 0))
    t_seen = {}
    while True:
        ok_g = pub_g.get_subscription_count() >= need_g
        ok_v = all(s.get_publisher_count() >= 1 for s in subs)
        now = time.monotonic() - t_start
        if ok_g:
            t_seen.setdefault("gaps_readers", now)
        if ok_v:
            t_seen.setdefault("voltage_writers", now)
        ok = ok_g and ok_v
        if extras and need_x:
            ok = ok and pub_c.get_subscription_count() >= need_x and pub_k.get_subscription_count() >= need_x
        if ok:
            break
        once(0.01)
        if time.monotonic() - t_start > 30:
            raise RuntimeError(f"discovery timeout: gaps subs={pub_g.get_subscription_count()}/{need_g}, "
                               f"voltage pubs={[s.get_publisher_count() for s in subs]}")
    t_matched = time.monotonic() - t_start
    retx = 0
    durs = array.array("d")

    pace = float(cfg.get("pace", 0.0))          # >0: run at pace * 1000 rounds/s of wall time
    lag = [0.0]

    def run(seconds, record):
        nonlocal k, retx
        n = 0
        pc = time.perf_counter
        t0 = pc()
        end = t0 + seconds
        while True:
            have[0] = have[1] = have[2] = have[3] = False
            ts = pc()
            publish_step()
            while not (have[0] and have[1] and have[2] and have[3]):
                once(0.05)
                if not (have[0] and have[1] and have[2] and have[3]) and pc() - ts > STALL_S:
                    retx += 1                 # lost message (BEST_EFFORT) or late match: resend step k
                    publish_step()
                    ts = pc()
            integrate()
            k += 1
            n += 1
            tnow = pc()
            if record:
                durs.append(tnow - ts)        # round latency: publish gaps -> 4 voltages in, integrated
            if pace > 0.0:
                ahead = t0 + n * DT / pace - tnow
                if ahead > 0.0:
                    time.sleep(ahead)
                elif -ahead > lag[0] and record:
                    lag[0] = -ahead
            if (n & 63) == 0 and tnow > end:
                return n

    t1 = time.monotonic()
    run(0.0, False)               # first round (after match)
    t_first = time.monotonic() - t1
    run(0.3, False)               # warm-up
    retx_warm, retx = retx, 0
    _hot_loop_start(cfg)
    _emit("MEASURE_START")
    t = time.perf_counter()
    n = run(dur, True)
    el = time.perf_counter() - t
    _emit("MEASURE_END")
    s = sorted(durs)

    def pct(q):
        return s[min(len(s) - 1, int(q * len(s)))] * 1e6 if s else float("nan")
    _emit("RESULT", {"rounds_per_s": n / el, "n": n, "elapsed": el, "retx": retx, "retx_warmup": retx_warm,
                     "match_s": t_matched, "match_detail": t_seen, "first_round_s": t_first,
                     "p50_us": pct(0.5), "p99_us": pct(0.99),
                     "max_us": s[-1] * 1e6 if s else float("nan"),
                     "late_rounds": sum(1 for x in s if x > 0.001), "k_total": k, "max_lag_ms": lag[0] * 1e3})
    disp.shutdown()
    node.destroy_node()


ROLES = {"ops": role_ops, "ping": role_ping, "pong": role_pong, "ctrl": role_ctrl,
         "plant": role_plant, "passive": role_passive}


# ----------------------------------------------------------------------------------------
# parent side
# ----------------------------------------------------------------------------------------

_children = []
_children_lock = threading.Lock()


def _cpu_ticks(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            parts = f.read().rsplit(")", 1)[1].split()
        return int(parts[11]) + int(parts[12])          # utime + stime (incl. all threads)
    except Exception:
        return 0


class Child:
    def __init__(self, role, cfg, name):
        self.name = name
        self.lines = []
        self.events = {}
        self.callbacks = {}
        self.interrupted = False
        env = dict(os.environ, **cfg.get("env", {}))
        self.p = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--role", role,
                                   "--cfg", json.dumps(cfg)], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  stdin=subprocess.DEVNULL)
        with _children_lock:
            _children.append(self)
        self.err = []
        self._to = threading.Thread(target=self._read_out, daemon=True)
        self._te = threading.Thread(target=self._read_err, daemon=True)
        self._to.start()
        self._te.start()

    def _read_out(self):
        for line in self.p.stdout:
            line = line.rstrip("\n")
            tag = line.split(" ", 1)[0]
            cb = self.callbacks.get(tag)
            if cb:
                cb()
            self.events[tag] = time.monotonic()
            self.lines.append(line)

    def _read_err(self):
        for line in self.p.stderr:
            self.err.append(line.rstrip("\n"))

    def result(self):
        for line in self.lines:
            if line.startswith("RESULT "):
                return json.loads(line[7:])
        return None

    def interrupt(self):
        if self.p.poll() is None and not self.interrupted:
            self.interrupted = True
            try:
                self.p.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass

    def stop(self, timeout=3.0):
        if self.p.poll() is None:
            try:
                self.interrupt()
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
            except ProcessLookupError:
                pass
        self._to.join(1.0)
        self._te.join(1.0)
        with _children_lock:
            if self in _children:
                _children.remove(self)


def _kill_all():
    with _children_lock:
        kids = list(_children)
    for c in kids:
        if c.p.poll() is None:
            try:
                c.p.send_signal(signal.SIGINT)
            except Exception:
                pass
    t = time.monotonic() + 2.0
    for c in kids:
        try:
            c.p.wait(max(0.05, t - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.p.kill()
            c.p.wait()
    with _children_lock:
        _children.clear()


_run_counter = [0]


def _prefix():
    _run_counter[0] += 1
    return f"/b{os.getpid()}r{_run_counter[0]}"   # fresh topic names per run: no stale matches


def run_pair(master_role, master_cfg, helpers, timeout):
    """Start helper children, then the master; measure CPU between MEASURE_START/END."""
    kids = [Child(r, c, n) for (r, c, n) in helpers]
    m = Child(master_role, master_cfg, "master")
    allp = kids + [m]
    cpu = {}

    def start():
        cpu["t0"] = time.monotonic()
        cpu["c0"] = [_cpu_ticks(c.p.pid) for c in allp]

    def end():
        cpu["t1"] = time.monotonic()
        cpu["c1"] = [_cpu_ticks(c.p.pid) for c in allp]
    m.callbacks["MEASURE_START"] = start
    m.callbacks["MEASURE_END"] = end
    try:
        m.p.wait(timeout)
    except subprocess.TimeoutExpired:
        log(f"  ! timeout after {timeout}s")
    res = m.result()
    for c in allp:                       # signal all at once, then reap (teardown in parallel)
        c.interrupt()
    for c in allp:
        c.stop()
    extra = [k.result() for k in kids]
    if res is None:
        log("  ! master produced no result; stderr tail:")
        for line in (m.err[-15:] or ["(empty)"]):
            log("    " + line)
        for k in kids:
            if k.err:
                log(f"  [{k.name}] " + " | ".join(k.err[-3:]))
    if res is not None and "c1" in cpu:
        hz = os.sysconf("SC_CLK_TCK")
        wall = cpu["t1"] - cpu["t0"]
        res["cpu_pct"] = {c.name: 100.0 * (b - a) / hz / wall for c, a, b in zip(allp, cpu["c0"], cpu["c1"])}
    return res, extra


def section_ops(args):
    print("\n=== 1. per-operation costs (one process, microseconds per call) ===", flush=True)
    c = Child("ops", {"scale": 0.5 if not args.full else 1.0}, "ops")
    try:
        c.p.wait(60)
    except subprocess.TimeoutExpired:
        pass
    c.stop()
    r = c.result()
    if r is None:
        log("ops failed:", "\n".join(c.err[-20:]))
        return None
    for k, v in r.items():
        print(f"  {k:62s} {v:9.2f}")
    return r


def section_pingpong(args):
    print("\n=== 2. ping-pong std_msgs/Float64 between two processes (RELIABLE, depth 10) ===", flush=True)
    print(f"  {'pattern':10s} {'round trips/s':>14s} {'RTT us':>8s} {'retx':>5s} {'match s':>8s}"
          f" {'CPUus/rt':>8s}  CPU% ping/pong", flush=True)
    out = {mode: [] for mode in args.pp_modes}
    for _ in range(args.repeat):
        for mode in args.pp_modes:
            cfg = {"mode": mode, "duration": args.pp_duration, "prefix": _prefix(), "rt": args.pp_rt}
            res, _ = run_pair("ping", cfg, [("pong", dict(cfg), "pong")], timeout=args.pp_duration + 40)
            if res:
                out[mode].append(res)
                cp = res.get("cpu_pct", {})
                res["cpu_us_per_rt"] = sum(cp.values()) / 100.0 / res["rt_per_s"] * 1e6
                print(f"  {mode:10s} {res['rt_per_s']:14.0f} {res['rtt_us']:8.1f} {res['retx']:5d} "
                      f"{res['match_s']:8.2f} {res['cpu_us_per_rt']:8.0f}  "
                      f"{cp.get('master', 0):.0f}/{cp.get('pong', 0):.0f}", flush=True)
            else:
                print(f"  {mode:10s} FAILED", flush=True)
    _median_summary("ping-pong round trips/s", out, "rt_per_s", "rt/s")
    return out


def parse_lockstep_cfg(spec):
    """spec: mode[:opt[:opt...]], mode in MODES; opts: extras|noextras, rel|be, d<N>, all (KEEP_ALL),
    mon, rec, pm=<mode of monitor/recorder>, rt[=prio] (SCHED_FIFO for plant+controllers; rtx: for
    monitor/recorder too), pin=<plant cpus>/<ctrl cpus>[/<extra>]
    e.g. pin=0/1, nogc (gc.freeze+disable in hot loop), udp (Fast DDS UDPv4 only, no SHM), async
    (RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS)."""
    parts = spec.split(":")
    cfg = {"mode": parts[0], "extras": True, "qos": "rel", "depth": 10, "history": "last",
           "monitor": False, "recorder": False, "passive_mode": "executor"}
    for o in parts[1:]:
        if o == "extras":
            cfg["extras"] = True
        elif o == "noextras":
            cfg["extras"] = False
        elif o in ("rel", "be"):
            cfg["qos"] = o
        elif o.startswith("d") and o[1:].isdigit():
            cfg["depth"] = int(o[1:])
        elif o == "all":
            cfg["history"] = "all"
        elif o == "mon":
            cfg["monitor"] = True
        elif o == "rec":
            cfg["recorder"] = True
        elif o.startswith("pm="):
            cfg["passive_mode"] = o[3:]
        elif o == "rt" or o.startswith("rt="):
            cfg["rt"] = int(o[3:]) if "=" in o else 10
        elif o.startswith("pin="):
            cfg["pin"] = [[int(c) for c in grp] for grp in o[4:].split("/")]
        elif o.startswith("pace="):
            cfg["pace"] = float(o[5:])
        elif o == "rtx":
            cfg["rt_passive"] = True
        elif o == "nogc":
            cfg["nogc"] = True
        elif o == "udp":
            cfg.setdefault("env", {})["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
        elif o == "async":
            cfg.setdefault("env", {})["RMW_FASTRTPS_PUBLICATION_MODE"] = "ASYNCHRONOUS"
        else:
            raise SystemExit(f"bad lockstep option {o!r} in {spec!r}")
    return cfg


DEFAULT_LOCKSTEP = ["executor", "events", "waitset", "raw", "events_raw", "raw:be",
                    "raw:mon:rec", "raw:pace=1:mon:rec:pm=events_raw"]
FULL_LOCKSTEP = ["executor", "executor:noextras", "events", "events:noextras",
                 "waitset", "waitset:noextras", "raw", "raw:noextras", "events_raw", "events_raw:noextras",
                 "waitset:be", "waitset:d100", "raw:be", "raw:d100", "raw:all", "raw:d100:be",
                 "raw:mon", "raw:rec", "raw:mon:rec", "raw:mon:rec:pm=events", "raw:mon:rec:pm=events_raw",
                 "raw:mon:rec:pm=raw", "waitset:mon:rec:pm=events",
                 "raw:pace=1:mon:rec", "raw:pace=1:mon:rec:pm=events_raw", "waitset:pace=1:mon:rec:pm=events",
                 "executor:rt", "events:rt", "waitset:rt", "raw:rt", "events_raw:rt",
                 "raw:udp", "raw:async", "raw:nogc", "raw:pin=0/1"]


def _median_summary(title, out, key, unit):
    if not any(len(v) > 1 for v in out.values()):
        return
    print(f"  --- {title}: median of runs (min..max) ---", flush=True)
    for spec, runs in out.items():
        v = sorted(r[key] for r in runs)
        if v:
            print(f"  {spec:28s} {v[len(v) // 2]:7.0f} {unit}  ({v[0]:.0f}..{v[-1]:.0f}, n={len(v)})", flush=True)


def section_lockstep(args):
    print(f"\n=== 3. lock-step 1 plant + 4 controllers, {args.duration:.1f} s per config ===", flush=True)
    print("  config = mode[:opts], see --help: noextras = no /clock,/maglev/currents; be = BEST_EFFORT; "
          "dN = depth; all = KEEP_ALL;\n  mon/rec = + monitor/recorder process (pm= their pattern); "
          "rt = SCHED_FIFO; nogc = gc off in loops; pace=R: plant paced to R*1000 rounds/s.\n"
          "  p50/p99/max = round latency (gaps out -> 4 voltages in); >1ms = share of rounds slower than 1 ms;"
          " lagms = worst lag behind the paced schedule;\n  CPUus/rnd = CPU time of all processes per round",
          flush=True)
    hdr = (f"  {'config':28s} {'rounds/s':>9s} {'RTF':>5s} {'p50us':>6s} {'p99us':>6s} {'maxus':>7s}"
           f" {'>1ms':>6s} {'retx':>4s} {'match':>5s} {'lagms':>6s} {'CPUus/rnd':>9s}  CPU% plant/ctrl(sum)/extra")
    print(hdr, flush=True)
    plans = []
    for spec in args.lockstep_configs:
        cfg = parse_lockstep_cfg(spec)
        cfg["duration"] = args.duration
        pin = cfg.pop("pin", None)

        def cpus(i, pin=pin):
            return {"cpus": pin[min(i, len(pin) - 1)]} if pin else {}
        helpers = []
        for j in range(1, 5):
            helpers.append(("ctrl", dict(cfg, frame=j, **cpus(1)), f"ctrl{j}"))
        prt = {"rt": cfg.get("rt", 0) if cfg.get("rt_passive") else 0}   # passive ones: normal priority
        if cfg["monitor"]:
            helpers.append(("passive", dict(cfg, kind="monitor", **cpus(2), **prt), "monitor"))
        if cfg["recorder"]:
            helpers.append(("passive", dict(cfg, kind="recorder", **cpus(2), **prt), "recorder"))
        pcfg = dict(cfg, extra_gap_subs=int(cfg["monitor"]) + int(cfg["recorder"]),
                    extra_all_subs=int(cfg["recorder"]), **cpus(0))
        plans.append((spec, cfg, pcfg, helpers))
    out = {spec: [] for spec in args.lockstep_configs}
    for _ in range(args.repeat):             # interleaved repeats: drifts hit every config alike
        for spec, cfg, pcfg, helpers in plans:
            pcfg["prefix"] = _prefix()
            for h in helpers:
                h[1]["prefix"] = pcfg["prefix"]
            res, extra = run_pair("plant", pcfg, helpers, timeout=args.duration + 60)
            if not res:
                print(f"  {spec:28s} FAILED", flush=True)
                continue
            res["passive"] = [e for e in extra if e and "kind" in e]
            out[spec].append(res)
            cp = res.get("cpu_pct", {})
            csum = sum(v for k2, v in cp.items() if k2.startswith("ctrl"))
            xs = "+".join(f"{cp[k2]:.0f}" for k2 in ("monitor", "recorder") if k2 in cp) or "-"
            res["cpu_us_per_round"] = sum(cp.values()) / 100.0 / res["rounds_per_s"] * 1e6
            print(f"  {spec:28s} {res['rounds_per_s']:9.0f} {res['rounds_per_s'] / 1000:5.2f} "
                  f"{res['p50_us']:6.0f} {res['p99_us']:6.0f} {res['max_us']:7.0f} "
                  f"{res['late_rounds'] / max(1, res['n']) * 100:5.1f}% {res['retx']:4d} {res['match_s']:5.2f}"
                  f" {res['max_lag_ms']:6.1f} {res['cpu_us_per_round']:9.0f}"
                  f"  {cp.get('master', 0):.0f}/{csum:.0f}/{xs}", flush=True)
            for e in res["passive"]:
                per_round = 1 if e["kind"] == "monitor" else (7 if cfg["extras"] else 5)
                exp = per_round * (res["k_total"] + res["retx"] + res["retx_warmup"])
                print(f"      {e['kind']}: received {e['received']} of ~{exp} msgs published "
                      f"({100.0 * e['received'] / max(1, exp):.1f}%)", flush=True)
    _median_summary("lock-step rounds/s", out, "rounds_per_s", "rounds/s")
    _median_summary("lock-step CPU us per round", out, "cpu_us_per_round", "us/round")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--role", help=argparse.SUPPRESS)
    ap.add_argument("--cfg", help=argparse.SUPPRESS)
    ap.add_argument("--sections", default="ops,pingpong,lockstep")
    ap.add_argument("--duration", type=float, default=None,
                    help="seconds per lock-step config (default 2.5, --full 5)")
    ap.add_argument("--pp-duration", type=float, default=None,
                    help="seconds per ping-pong pattern (1; --full 3)")
    ap.add_argument("--pp-modes", default="executor,events,waitset,raw,events_raw")
    ap.add_argument("--pp-rt", type=int, default=0, help="SCHED_FIFO priority for ping/pong (0: off)")
    ap.add_argument("--lockstep-configs", default=None, help="comma list, e.g. raw:noextras,waitset:be:d100")
    ap.add_argument("--repeat", type=int, default=1, help="run every configuration N times")
    ap.add_argument("--full", action="store_true", help="run the whole configuration matrix")
    ap.add_argument("--json", help="also write all figures to this file")
    args = ap.parse_args()

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "42")

    if args.role:
        cfg = json.loads(args.cfg or "{}")
        _child_setup(cfg)
        _run_child(ROLES[args.role], cfg)
        return

    if args.duration is None:
        args.duration = 5.0 if args.full else 2.5
    if args.pp_duration is None:
        args.pp_duration = 3.0 if args.full else 1.0
    args.pp_modes = [m for m in args.pp_modes.split(",") if m]
    if args.lockstep_configs:
        args.lockstep_configs = [c for c in args.lockstep_configs.split(",") if c]
    else:
        args.lockstep_configs = FULL_LOCKSTEP if args.full else DEFAULT_LOCKSTEP

    atexit.register(_kill_all)

    def on_sig(signum, frame):
        _kill_all()
        sys.exit(128 + signum)
    signal.signal(signal.SIGINT, signal.default_int_handler)   # even if started with SIGINT ignored
    signal.signal(signal.SIGTERM, on_sig)
    signal.signal(signal.SIGHUP, on_sig)

    import platform
    try:
        import importlib.metadata as md
        rv = md.version("rclpy")
    except Exception:
        rv = "?"
    print(f"rclpy {rv}, python {platform.python_version()}, {os.cpu_count()} CPUs, "
          f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, "
          f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}, "
          f"RMW_IMPLEMENTATION={os.environ.get('RMW_IMPLEMENTATION', '(default)')}", flush=True)
    t0 = time.monotonic()
    allres = {}
    try:
        secs = args.sections.split(",")
        if "ops" in secs:
            allres["ops"] = section_ops(args)
        if "pingpong" in secs:
            allres["pingpong"] = section_pingpong(args)
        if "lockstep" in secs:
            allres["lockstep"] = section_lockstep(args)
    except KeyboardInterrupt:
        print("\ninterrupted", flush=True)
        _kill_all()
        sys.exit(130)
    finally:
        _kill_all()
    print(f"\ntotal {time.monotonic() - t0:.1f} s", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(allres, f, indent=1)


if __name__ == "__main__":
    main()
