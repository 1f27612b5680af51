"""The recorder and replay nodes in the running system.

A default-style run with ``record: true`` is recorded without loss and read back by two
independent readers (rosbags, mcap); the recorder finalises on SIGINT/SIGTERM and leaves
a readable file after SIGKILL; replay drives a fresh monitor from the log.
"""
import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from maglev_interfaces import cdr
from maglev_interfaces import contract
from maglev_log import mcap_log

pytestmark = pytest.mark.ros


def _exe(install_dir, pkg, name):
    return str(install_dir / pkg / "lib" / pkg / name)


@pytest.fixture(scope="module")
def recorded_run(install_dir, tmp_path_factory):
    """A 3 s run at 400 km/h (stable; C_L 0.6, PD 1800/200, 1 kHz) with record: true, paced
    at 0.5 x real time: the recorder (one priority below the loop) needs idle CPU, and at
    1.0 x on 2 cores a host hiccup can cost it ~50 ms of samples (the default run's figures
    are measured by scripts/bench_recorder.py and bench_closed_loop.py)."""
    tmp = tmp_path_factory.mktemp("rec")
    sc = {"duration_s": 3.0, "record": True, "plant": {"model": "nonlinear", "real_time_factor": 0.5},
          "speed": {"profile": "constant", "kmh": 400}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800, "kd": 200}}
    f = tmp / "rec.yaml"
    f.write_text(yaml.safe_dump(sc))
    p = subprocess.run([_exe(install_dir, "maglev_bringup", "maglev"), "run", str(f), "--out", str(tmp / "out"),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return tmp / "out", json.loads(p.stdout)


def test_run_records_every_message(recorded_run):
    out, s = recorded_run
    assert s["mcap"] == str(out / "recording" / "recording_0.mcap") and Path(s["mcap"]).is_file()
    assert s["recording_closed"] and s["recording_complete"]
    rec, pub = s["recorded"], s["published"]
    for t in (contract.CLOCK, contract.GAPS, contract.CURRENTS):
        assert rec[t] == pub[t], t          # every message the plant published
    # each frame answered every step (a re-published step may be answered twice)
    for j in range(1, 5):
        assert rec[contract.voltage_topic(j)] >= s["steps"], j
        assert rec[contract.gains_topic(j)] == 1
    assert rec[contract.AERO] > 0 and rec[contract.SPEED] > 0
    assert rec[contract.MONITOR_EIGENVALUES] >= 1 and rec[contract.DIAGNOSTICS] > 0


def test_recorded_file_reads_with_rosbags_and_mcap(recorded_run):
    out, s = recorded_run
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with open(s["mcap"], "rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        summ = r.get_summary()
        chans = {c.topic: c for c in summ.channels.values()}
        stats = {chans_t: summ.statistics.channel_message_counts[c.id] for chans_t, c in chans.items()}
        assert stats == s["recorded"]
        assert all(summ.schemas[c.schema_id].encoding == "ros2msg" for c in chans.values())
        assert "MSG: std_msgs/Header\n" in summ.schemas[chans["/maglev/gaps"].schema_id].data.decode()  # rosbag2's
        q = yaml.safe_load(chans["/maglev/gaps"].metadata["offered_qos_profiles"])
        assert q and q[0]["reliability"] == "reliable"        # what the plant offered (REP 2003)
        assert chans["/maglev/gaps"].metadata["topic_type_hash"].startswith("RIHS01_")
        assert yaml.safe_load(chans["/maglev/aero"].metadata["offered_qos_profiles"])[0]["durability"] == \
            "transient_local"
        assert "rosbag2" in {m.name for m in r.iter_metadata()}
    hist = np.load(out / "plant_history.npz")
    with AnyReader([out / "recording"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as ar:
        conns = {c.topic: c for c in ar.connections}
        assert conns["/maglev/gaps"].msgcount == s["recorded"]["/maglev/gaps"]
        gaps = {}
        for c, _, raw in ar.messages(connections=[conns["/maglev/gaps"]]):
            m = ar.deserialize(raw, c.msgtype)
            gaps.setdefault(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, np.asarray(m.position))
        # decoded content = what the plant integrated, step by step
        t = np.round(hist["t"] * 1e9).astype(np.int64)
        missing = sorted(set(t.tolist()) - set(gaps))
        assert not missing and len(gaps) == len(t), f"{len(missing)} steps missing, from {missing[:3]}"
        np.testing.assert_array_equal(np.array([gaps[k] for k in t]), hist["gaps"])
        c = conns["/maglev/frame2/gains"]
        d = json.loads(ar.deserialize(next(ar.messages(connections=[c]))[2], c.msgtype).data)
        assert (d["kp"], d["kd"]) == (1800.0, 200.0)


def test_analyze_recorded_run(recorded_run, tmp_path):
    from maglev_log.report import analyze_log_file
    out, s = recorded_run
    rep, files = analyze_log_file(s["mcap"], tmp_path)
    assert rep.failure_mode == s["observed"]["verdict"] == "stable"
    assert rep.growth_rate_per_s == pytest.approx(s["observed"]["growth_rate_per_s"], rel=1e-6)
    assert rep.samples == s["steps"] + 1 and rep.counts == s["recorded"]
    assert rep.final_speed_kmh == pytest.approx(400.0)
    assert rep.monitor_prediction["predicted_critical_speed_kmh"] == pytest.approx(468.3, abs=0.1)
    assert "eigenvalues" in files


COUNTER = "/maglev/test_counter"


def _speed_publisher(n, rate_hz, topic=COUNTER[1:]):
    """A process publishing std_msgs/Float64 0..n-1 at rate_hz (RELIABLE, transient local) on a
    topic outside the contract (found by the recorder's discovery, recorded whatever its run)."""
    code = f"""
import time, rclpy
from std_msgs.msg import Float64
from maglev_interfaces.qos import qos_for
rclpy.init(); node = rclpy.create_node("speed_pub")
pub = node.create_publisher(Float64, "{topic}", qos_for("/maglev/speed", "publisher", depth=1000))
t0 = time.monotonic()
while pub.get_subscription_count() < 1 and time.monotonic() - t0 < 20: time.sleep(0.02)
time.sleep(0.3)
for i in range({n}):
    pub.publish(Float64(data=float(i))); print(i, time.monotonic(), flush=True); time.sleep({1.0 / rate_hz})
from rclpy.duration import Duration
pub.wait_for_all_acked(Duration(seconds=10))   # every sample delivered before the process ends
"""
    import sys
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def _recorder(install_dir, out, *params):
    args = [_exe(install_dir, "maglev_monitor", "recorder"), "--ros-args", "-p", f"output:={out}"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_recorder_finalises_on_signal(install_dir, tmp_path, sig):
    rec = _recorder(install_dir, tmp_path / "bag", r"exclude:=['/maglev/frame.*']")
    pub = _speed_publisher(100, 200.0)
    pub.wait(timeout=60)
    time.sleep(0.3)
    rec.send_signal(sig)
    log = rec.communicate(timeout=30)[0]
    assert rec.returncode == 0, log
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / "bag"]) as ar:       # needs the summary and metadata.yaml
        counts = {c.topic: c.msgcount for c in ar.connections}
    assert counts.get(COUNTER) == 100
    stats = [t for t in counts if t.startswith("/maglev/frame")]
    assert not stats          # excluded


def test_recorder_after_sigkill_keeps_flushed_chunks(install_dir, tmp_path):
    """SIGKILL: the file reads without its summary up to the last completed chunk, which is
    at most flush_period_s old (here 0.5 s)."""
    rec = _recorder(install_dir, tmp_path / "bag", "flush_period_s:=0.5")
    pub = _speed_publisher(400, 100.0)
    sent = []
    t_kill = None
    for line in pub.stdout:
        i, t = line.split()
        sent.append((int(i), float(t)))
        if int(i) == 300:
            time.sleep(0.05)
            t_kill = time.monotonic()
            rec.send_signal(signal.SIGKILL)
            break
    rec.wait(timeout=10)
    pub.kill()
    pub.wait()
    r = mcap_log.LogReader(tmp_path / "bag")
    vals = [int(cdr.parse_float64(d)) for _, _, _, d in r.messages([COUNTER])]
    assert r.truncated
    assert vals == list(range(len(vals)))          # a prefix, in order, nothing corrupt
    older = [i for i, t in sent if t < t_kill - 0.5 - 0.25]   # bound + scheduling slack
    assert len(vals) >= len(older) > 100


def test_recorder_bad_parameter_is_named(install_dir, tmp_path):
    p = subprocess.run([_exe(install_dir, "maglev_monitor", "recorder"), "--ros-args", "-p",
                        f"output:={tmp_path / 'b'}", "-p", "include:=['(unclosed']"],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and "include" in p.stderr and "(unclosed" in p.stderr


def test_replay_drives_a_fresh_monitor(recorded_run, install_dir, tmp_path):
    """Replaying the log (the monitor's inputs only: the old monitor's outputs left out) lets a
    new monitor judge it again: it gets the gaps, the aero load and the gains from the log."""
    out, s = recorded_run
    result = tmp_path / "monitor.json"
    mon = subprocess.Popen([_exe(install_dir, "maglev_monitor", "monitor"), "--ros-args", "-p",
                            f"result_file:={result}"], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    # the replay waits for the monitor's subscription of the gaps; the latched inputs reach it late too
    rp = subprocess.run([_exe(install_dir, "maglev_monitor", "replay"), "--ros-args", "-p", f"input:={s['mcap']}",
                         "-p", "rate:=1.0", "-p", r"include:=['/clock', '/maglev/(gaps|aero|speed|loop|frame./gains)']",
                         "-p", "wait_for_subscribers:=['/maglev/gaps']"],
                        capture_output=True, text=True, timeout=120)
    assert rp.returncode == 0, rp.stderr
    assert "finished" in rp.stdout
    time.sleep(0.5)
    mon.send_signal(signal.SIGINT)
    mon.wait(timeout=20)
    m = json.loads(result.read_text())
    assert m["gaps_received"] > 0.95 * s["recorded"]["/maglev/gaps"], rp.stdout
    assert m["gains"] == {"kp": 1800.0, "kd": 200.0, "ki": 0.0}
    assert m["predicted_critical_speed_kmh"] == pytest.approx(468.3, abs=0.1)
    assert m["first_failure_mode"] is None and m["failure_mode"] == "none"   # 400 km/h < 468.3


def test_replay_imports_nothing_named_in_the_log(install_dir, tmp_path):
    """A log whose schema names a Python module (``this/msg/Foo``) is replayed without importing
    it: the topic is skipped, its messages counted, the rest replayed (issue: nothing in a file is
    executed)."""
    from maglev_log import mcap_log
    bag = tmp_path / "hostile"
    w = mcap_log.BagWriter(str(bag))
    ok = w.add_topic("/maglev/speed", "std_msgs/msg/Float64",
                     [mcap_log.qos_profile("reliable", "volatile", 10)])
    evil = w.add_topic("/maglev/evil", "this/msg/Foo", [mcap_log.qos_profile("reliable", "volatile", 10)],
                       definition="int32 x")
    for k in range(5):
        w.write(ok, 10**9 + k * 10**7, cdr.encode_float64(float(k)))
        w.write(evil, 10**9 + k * 10**7, b"\x00\x01\x00\x00\x07\x00\x00\x00")
    w.close()
    p = subprocess.run([_exe(install_dir, "maglev_monitor", "replay"), "--ros-args", "-p", f"input:={bag}",
                        "-p", "start_delay_s:=0.0", "-p", "clock_rate_hz:=0.0"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert "Zen of Python" not in p.stdout + p.stderr          # `import this` never ran
    assert "finished: 5 of 5 messages" in p.stdout, p.stdout
    assert "skipped 5 messages of unknown types on /maglev/evil" in p.stdout, p.stdout
    assert "this/msg/Foo" in p.stderr


def test_replay_missing_input_is_named(install_dir, tmp_path):
    missing = tmp_path / "none.mcap"
    p = subprocess.run([_exe(install_dir, "maglev_monitor", "replay"), "--ros-args", "-p", f"input:={missing}"],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and str(missing) in p.stderr


def _clock_listener(seconds):
    """A process printing (receive time, /clock sim time) for every /clock message it gets, until
    none came for 1.5 s (or ``seconds`` have passed). The receive time is the middleware's
    (``received_timestamp`` of the sample), so a listener that is slow to take them on a loaded
    host does not bend the measured rate."""
    code = f"""
import time, rclpy
from rosgraph_msgs.msg import Clock
from maglev_interfaces.codecs import ClockCodec
from maglev_interfaces.qos import qos_for
from maglev_interfaces.wait import WaitLoop
rclpy.init(); node = rclpy.create_node("clock_listener")
out = []
sub = node.create_subscription(Clock, "/clock", lambda m: None, qos_for("/clock", "lockstep", depth=10000), raw=True)
loop = WaitLoop(node, [sub])
print("ready", flush=True)
t0 = time.monotonic()
last = None
while time.monotonic() - t0 < {seconds} and not (last and time.monotonic() - last > 1.5):
    if loop.wait(0.05):
        while True:
            r = sub.handle.take_message(Clock, True)
            if r is None:
                break
            data, info = r
            out.append((info["received_timestamp"] * 1e-9, ClockCodec.decode(data) * 1e-9))
            last = time.monotonic()
for w, s in out: print(w, s)
"""
    import sys
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


@pytest.mark.parametrize("rate,clock", [(2.0, "recorded"), (0.5, "synthesised")])
def test_replay_keeps_the_timing(install_dir, tmp_path, rate, clock):
    """/clock from a replay advances at `rate` x wall time: the recorded one (the log's sim
    time), or, with /clock left out of the replay, the one synthesised from the log time."""
    from maglev_log.synthetic_log import write_synthetic_log
    info = write_synthetic_log(tmp_path / "log", duration_s=3.0, speed_kmh=400.0, with_monitor=False)
    listen = _clock_listener(3.0 / rate + 20.0)
    assert listen.stdout.readline().strip() == "ready"
    # the replay starts once the listener has matched its /clock (recorded or synthesised)
    args = [_exe(install_dir, "maglev_monitor", "replay"), "--ros-args", "-p", f"input:={info['path']}",
            "-p", f"rate:={rate}", "-p", "wait_for_subscribers:=['/clock']"]
    if clock == "synthesised":
        args += ["-p", r"include:=['/maglev/speed', '/maglev/aero']"]
    rp = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert rp.returncode == 0, rp.stderr
    pts = np.array([[float(x) for x in line.split()] for line in listen.communicate(timeout=60)[0].splitlines()])
    assert len(pts) > 50
    wall, sim = pts[:, 0], pts[:, 1]
    slope = np.polyfit(wall - wall[0], sim - sim[0], 1)[0]
    assert slope == pytest.approx(rate, rel=0.05)
    assert sim[-1] - sim[0] == pytest.approx(3.0, abs=0.1), (sim[0], sim[-1], rp.stdout[-500:])
    if clock == "recorded":
        assert np.all(np.diff(sim) > 0)              # in time order
        assert len(pts) > 0.9 * info["counts"]["/clock"]


def test_recorder_takes_what_is_queued_when_stopped(install_dir, tmp_path):
    """Messages that arrived just before SIGINT (a batch still queued) end up in the file."""
    rec = _recorder(install_dir, tmp_path / "bag", "batch_period_s:=0.5")
    pub = _speed_publisher(200, 1000.0)
    lines = []
    for line in pub.stdout:
        lines.append(line)
        if len(lines) == 200:
            rec.send_signal(signal.SIGINT)     # within half a second of the last messages
            break
    pub.wait(timeout=30)
    rec.wait(timeout=30)
    assert rec.returncode == 0
    r = mcap_log.LogReader(tmp_path / "bag")
    vals = [int(cdr.parse_float64(d)) for _, _, _, d in r.messages([COUNTER])]
    assert vals == list(range(200)) and not r.truncated
