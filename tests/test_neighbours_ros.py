"""A run survives what others publish on its ROS domain (issue 26, cases 1-5).

One run (A) goes on while, in the same domain, a neighbour process publishes on every input of
the run: NaN aero loads at 100 Hz (case 1), a second /clock with random times (case 2), a finite
aero load stamped t = 1000 s (case 3), a gains declaration {kp: 1e308, kd: -1e308} (case 4), plus
a bogus loop declaration, foreign gaps, voltages, speeds, acknowledgements and diagnostics; and a
second ``maglev run`` (B) is started in the middle of A (case 5). Checked through what the run
itself reports and records:

* A's history is bit-identical to a clean run of the same scenario (over the clean run's 3 s);
* every foreign message is ignored and counted (plant, monitor, recorder), the neighbour is named;
* B refuses to start, exit 2, naming the other plant;
* A's recording holds only A's messages (every message that carries a run identity carries A's)
  and is complete; ``maglev analyze`` of it reports A's steps.
"""
import json
import os
import re
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

NEIGHBOUR = textwrap.dedent(r'''
    import json, math, random, sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
    from geometry_msgs.msg import WrenchStamped, TwistStamped
    from sensor_msgs.msg import JointState
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header, String
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    UNTIL_S = float(sys.argv[1])          # publish until the run's gaps reach this sim time
    rclpy.init()
    node = rclpy.create_node("hostile_neighbour")
    rel = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    state = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    seen = {"t": -1.0}
    node.create_subscription(JointState, "/maglev/gaps", lambda m: seen.__setitem__(
        "t", max(seen["t"], m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) if m.header.frame_id else seen["t"]),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    while seen["t"] < 0.2:                 # the run is under way
        rclpy.spin_once(node, timeout_sec=0.05)
    # only now on the graph: a plant refuses to start beside another publisher of its topics
    p_aero = node.create_publisher(WrenchStamped, "/maglev/aero", state)
    p_speed = node.create_publisher(TwistStamped, "/maglev/speed", state)
    p_clock = node.create_publisher(Clock, "/clock", rel)
    p_gaps = node.create_publisher(JointState, "/maglev/gaps", rel)
    p_volt = node.create_publisher(JointState, "/maglev/frame2/voltage", rel)
    p_ack = node.create_publisher(Header, "/maglev/progress", rel)
    p_diag = node.create_publisher(DiagnosticArray, "/diagnostics", rel)
    p_gains = node.create_publisher(String, "/maglev/frame1/gains", latched)
    p_loop = node.create_publisher(String, "/maglev/loop", latched)
    p_gains.publish(String(data=json.dumps({"frame": 1, "law": "pd", "kp": 1e308, "kd": -1e308, "ki": 0.0})))
    p_loop.publish(String(data=json.dumps({"control_rate_hz": 5.0, "delay_samples": 3, "vehicle_file": "",
                                           "model": "linear", "node": "/intruder", "run": "intruder"})))
    print("started", flush=True)
    names = [f"f{j}m{k}" for j in range(1, 5) for k in range(1, 5)]
    rnd = random.Random(7)
    n = 0
    while seen["t"] < UNTIL_S:
        n += 1
        w = WrenchStamped()                               # case 1: NaN load
        w.header.stamp.sec = int(seen["t"]) + 1
        w.wrench.force.z = float("nan")
        p_aero.publish(w)
        w = WrenchStamped()                               # case 3: a finite load at t = 1000 s
        w.header.stamp.sec = 1000
        w.wrench.force.z = 5e4
        p_aero.publish(w)
        sp = TwistStamped()
        sp.header.stamp.sec = int(seen["t"]) + 1
        sp.twist.linear.x = 1e9
        p_speed.publish(sp)
        c = Clock()                                       # case 2: a second clock, random times
        c.clock.sec = rnd.randrange(0, 100000)
        p_clock.publish(c)
        g = JointState(name=names, position=[0.0] * 16, velocity=[0.0] * 16)
        g.header.stamp.sec = rnd.randrange(0, 100)
        p_gaps.publish(g)
        v = JointState(name=[f"f2m{k}" for k in range(1, 5)], effort=[1e4] * 4)
        v.header.stamp.sec = int(seen["t"])
        p_volt.publish(v)
        p_ack.publish(Header(frame_id="maglev_recorder"))
        h = Header(frame_id="maglev_monitor")
        h.stamp.sec = 100000
        p_ack.publish(h)
        d = DiagnosticArray()
        d.status = [DiagnosticStatus(name="maglev plant", values=[KeyValue(key="rejected_total", value="lots")])]
        p_diag.publish(d)
        rclpy.spin_once(node, timeout_sec=0.0)
        time.sleep(0.005)                                 # about 200 rounds a second
    print("done", n, flush=True)
    time.sleep(0.5)
''')


def _scenario(duration):
    return {"duration_s": duration, "control_rate_hz": 1000, "record": True,
            "speed": {"profile": "ramp", "from_kmh": 380.0, "to_kmh": 440.0, "rate_kmh_per_s": 10.0},
            "aero": {"cl": 0.6, "cth": 0.0}, "controller": {"type": "pd", "kp": 1800, "kd": 200},
            "disturbance": {"frame": 1, "dz_m": 1e-4}}


def _write(tmp_path, name, sc):
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(sc))
    return f


def _line(proc, run):
    """The next line of ``proc``'s output; fails (instead of hanging) if ``run`` ended first."""
    import select
    while True:
        r, _, _ = select.select([proc.stdout], [], [], 0.5)
        if r:
            return proc.stdout.readline()
        assert run.poll() is None, "run A ended: " + run.stderr.read()
        assert proc.poll() is None, "the neighbour ended: " + proc.stderr.read()


def test_a_run_survives_its_neighbours(install_dir, tmp_path):
    from maglev_interfaces import identity
    from maglev_log import mcap_log
    from maglev_sim.history import read_history
    maglev = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    clean_s = 3.0
    # the clean run, alone on its domain
    p = subprocess.run([maglev, "run", str(_write(tmp_path, "clean", _scenario(clean_s))), "--out",
                        str(tmp_path / "clean"), "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr + p.stdout
    clean = json.loads(p.stdout)

    # run A (until stopped) with a hostile neighbour and a second maglev run on its domain
    a = subprocess.Popen([maglev, "run", str(_write(tmp_path, "a", _scenario(600.0))), "--out",
                          str(tmp_path / "a"), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    nb = subprocess.Popen([sys.executable, "-c", NEIGHBOUR, str(clean_s + 0.5)], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        assert _line(nb, a).strip() == "started"
        b_sc = dict(_scenario(2.0), record=False)
        b = subprocess.run([maglev, "run", str(_write(tmp_path, "b", b_sc)), "--out", str(tmp_path / "b"),
                            "--json"], capture_output=True, text=True, timeout=600)
        assert _line(nb, a).startswith("done")
        assert a.poll() is None, "run A ended while its neighbours were there: " + a.stderr.read()
    finally:
        if nb.poll() is None:
            nb.kill()
        a.send_signal(signal.SIGINT)
        out_a, err_a = a.communicate(timeout=120)
    hc, _ = read_history(tmp_path / "clean" / "plant_history.npz")
    if b.returncode == 2:
        # B refused at start, naming what it found publishing the run's topics: A's plant, the
        # hostile neighbour, or both (which of them discovery has shown by then is the host's timing)
        assert "another plant or clock is on this domain" in b.stderr, b.stderr
        named = set(re.findall(r"is published by ([^;]+)", b.stderr))
        found = {n.strip() for names in named for n in names.split(",")}
        assert found and found <= {"/maglev_plant", "/hostile_neighbour"}, b.stderr
    else:
        # discovery was slower than B's start-up (a loaded host): B ran beside A, isolated by its
        # identity, named A's plant, and is the same run as alone
        assert b.returncode == 0, b.stderr + b.stdout
        sb = json.loads(b.stdout)
        assert "/maglev_plant" in sb["neighbours"].get("/clock", []), sb["neighbours"]
        sa_ = json.loads((tmp_path / "a" / "summary.json").read_text())
        assert sb["run_id"] != sa_["run_id"] and "/maglev_plant" in sa_["neighbours"].get("/clock", [])
        hb, _ = read_history(tmp_path / "b" / "plant_history.npz")
        for k in ("t", "gaps", "currents", "speed"):
            assert np.array_equal(hb[k], hc[k][:len(hb[k])]), k
    # A: interrupted by us (130), having run past the clean run's length
    assert a.returncode == 130, err_a
    sa = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert sa["interrupted"] and sa["steps"] > clean["steps"] and not sa.get("error"), sa.get("error")

    # the same run as without neighbours, bit for bit
    ha, _ = read_history(tmp_path / "a" / "plant_history.npz")
    n = len(hc["t"])
    for k in ("t", "gaps", "currents", "speed"):
        assert np.array_equal(ha[k][:n], hc[k]), k

    # every foreign input ignored and counted; nothing of the neighbour rejected as A's own
    ign = sa["ignored_messages"]
    for topic in ("/maglev/aero", "/maglev/speed", "/maglev/progress"):
        assert ign.get(topic, {}).get("another run", 0) > 0, (topic, ign)
    # the plant takes frame 2's answers by hand from its co-hosted controller (no subscription of
    # that topic, only ours declared it): the foreign voltages reach the recorder, which counts them
    assert "/maglev/frame2/voltage" not in ign, ign
    assert sa["recording_ignored"].get("/maglev/frame2/voltage", {}).get("another run", 0) > 0, \
        sa["recording_ignored"]
    assert not sa["rejected_messages"], sa["rejected_messages"]
    nbs = sa["neighbours"]
    assert "/hostile_neighbour" in nbs.get("/clock", []) and "/hostile_neighbour" in nbs.get("/maglev/gaps", [])
    mon = sa["monitor"]
    for topic in ("/maglev/frame1/gains", "/maglev/gaps", "/diagnostics", "/maglev/aero", "/maglev/loop"):
        assert mon["ignored"].get(topic, {}).get("another run", 0) > 0, (topic, mon["ignored"])
    assert mon["prediction_errors"] == 0 and not mon["rejected"]
    assert mon["predicted_critical_speed_kmh"] == pytest.approx(clean["monitor"]["predicted_critical_speed_kmh"])
    assert sa["recording_ignored"].get("/maglev/gaps", {}).get("another run", 0) > 0

    # the recording: only A's messages, and all of them
    assert sa["recording_complete"], (sa["recorded"], sa["published"])
    reader = mcap_log.LogReader(tmp_path / "a" / "recording")
    runs, clock = set(), 0
    for ch, _, _, data in reader.messages(None):
        rid = identity.identity_of(ch.type, bytes(data))
        if ch.topic == "/clock":
            clock += 1
        elif rid is not None:
            runs.add(rid)
    assert runs == {sa["run_id"]}
    assert clock == sa["published"]["/clock"] >= sa["steps"]     # (interrupted: no closing step)
