"""Logs open in Foxglove with every topic decoded: checked with the readers the Foxglove
apps use (tests/foxglove/decode.mjs: @mcap/core's McapIndexedReader, @mcap/support's
decompression, @foxglove/rosmsg's ``parse(schema, {ros2: true})``,
@foxglove/rosmsg2-serialization's MessageReader; versions pinned in
tests/foxglove/package-lock.json, installed by ``make setup``).

Also: the project's reader, ``maglev analyze`` and replay read the logs other writers make
(rosbags' rosbag2 writer with MCAP storage, metadata versions 8 and 9) and logs whose
definitions name dependencies ``MSG: std_msgs/msg/Header`` (this project's old form).
"""
import json
import os
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from maglev_interfaces import cdr
from maglev_interfaces import contract
from maglev_log import mcap_log
from foxglove_npm import node_with

FOXGLOVE = Path(__file__).resolve().parent / "foxglove"
PINNED = {"@mcap/core": "2.2.2", "@mcap/support": "1.1.0", "@foxglove/rosmsg": "5.0.5",
          "@foxglove/rosmsg2-serialization": "3.1.0"}
#: the error Foxglove's rosmsg parser gives for ``MSG: std_msgs/msg/Header`` (issue 15)
OLD_FORM_ERROR = "Expected 1 top level type definition for 'std_msgs/Header' but found 0"
#: payload and schema agree: at most CDR alignment padding is left after the decoded message
#: (rclpy/Fast CDR align an empty sequence of 8-byte elements at the end: up to 7 bytes)
MAX_PADDING = 7


def foxglove_decode(path, sample_topics=(), expect_ok=True) -> dict:
    """Run decode.mjs on ``path``: per topic the message count, how many decoded, the first
    error, the first and last decoded message (and every one of ``sample_topics``)."""
    node = node_with(PINNED, "the Foxglove reader check")
    p = subprocess.run([node, str(FOXGLOVE / "decode.mjs"), str(path), *sample_topics],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode in (0, 1), p.stderr
    out = json.loads(p.stdout)
    assert out["versions"] == PINNED
    if expect_ok:
        bad = {t: (v["error"], v["decoded"], v["count"]) for t, v in out["topics"].items()
               if v["error"] or v["decoded"] != v["count"]}
        assert not bad and out["ok"] and p.returncode == 0, bad
        assert max(v["max_trailing_bytes"] for v in out["topics"].values()) <= MAX_PADDING
    return out


def _old_form(text: str) -> str:
    """This project's definitions before issue 15: ``MSG: pkg/msg/Type``."""
    return re.sub(r"(?m)^MSG: ([A-Za-z0-9_]+)/([A-Za-z0-9_]+)$", r"MSG: \1/msg/\2", text)


def _copy(src, dst, definition=lambda ch: ch.definition):
    """Copy a log message by message through BagWriter with another definition text."""
    w = mcap_log.BagWriter(dst)
    recs = {}
    for ch, t, pt, data in mcap_log.LogReader(src).messages():
        if ch.topic not in recs:
            recs[ch.topic] = w.add_topic(ch.topic, ch.type, ch.qos_profiles, definition=definition(ch))
        w.write(recs[ch.topic], t, bytes(data), pt)
    w.close()
    return w.path


def _rosbags_copy(src, dst, version, reliability=None):
    """The same messages written by rosbags' rosbag2 writer (MCAP storage, its own
    definitions from the Jazzy typestore, QoS in metadata version ``version``'s spelling;
    ``reliability``: offer that instead of the source's)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    inf = QosTime(9223372036, 854775807)
    with Writer(dst, version=version, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for ch, t, _, data in mcap_log.LogReader(src).messages():
            if ch.topic not in conns:
                q = ch.qos_profiles[0]
                qos = Qos(QosHistory.KEEP_LAST, q["depth"], QosReliability[(reliability or q["reliability"]).upper()],
                          QosDurability[q["durability"].upper()], inf, inf, QosLiveliness.AUTOMATIC, inf, False)
                conns[ch.topic] = w.add_connection(ch.topic, ch.type, typestore=store, offered_qos_profiles=[qos])
            w.write(conns[ch.topic], t, bytes(data))
    return dst


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """3 s at 400 km/h (stable; C_L 0.6, PD 1800/200, 1 kHz: below the ERRATA's 468.3 km/h),
    every topic of the contract, as the recorder writes it."""
    from maglev_log.synthetic_log import write_synthetic_log
    out = tmp_path_factory.mktemp("fox") / "syn"
    info = write_synthetic_log(out, duration_s=3.0, speed_kmh=400.0)
    return out, info


# ---------------------------------------------------------------------------
# Foxglove's readers
# ---------------------------------------------------------------------------
def _plain(msg):
    """An rclpy message as Foxglove's reader gives it (dicts, lists; byte as int)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: _plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if isinstance(msg, bytes):
        return int.from_bytes(msg, "little", signed=True)
    if isinstance(msg, (list, tuple)) or hasattr(msg, "tolist"):
        return [_plain(x) for x in (msg.tolist() if hasattr(msg, "tolist") else msg)]
    return msg


def _rclpy_messages():
    """One message of every type the system records (and std_msgs/Header, TwistStamped),
    with values in every field."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import TwistStamped, Vector3, WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, String
    hdr = Header(stamp=Time(sec=12, nanosec=345_678_901), frame_id="guideway")
    js = JointState(header=hdr, name=contract.magnet_names(), position=[0.01 + 1e-6 * k for k in range(16)],
                    velocity=[-1e-4 * k for k in range(16)], effort=[25.0 + k for k in range(16)])
    ws = WrenchStamped(header=hdr)
    ws.wrench.force, ws.wrench.torque = Vector3(x=1.0, y=-2.0, z=3.5e4), Vector3(x=0.0, y=-1.25e3, z=7.0)
    tw = TwistStamped(header=hdr)
    tw.twist.linear, tw.twist.angular = Vector3(x=111.1, y=0.0, z=-0.5), Vector3(x=0.25, y=0.5, z=1.0)
    arr = Float64MultiArray(data=[-1.5, 18.8, -1.5, -18.8, -3.0, 0.0])
    arr.layout.dim = [MultiArrayDimension(label="eigenvalue", size=3, stride=6),
                      MultiArrayDimension(label="re,im", size=2, stride=2)]
    arr.layout.data_offset = 0
    st = DiagnosticStatus(level=DiagnosticStatus.WARN, name="maglev stability monitor", message="margin small",
                          hardware_id="maglev_monitor", values=[KeyValue(key="margin_kmh", value="12.5")])
    return {"/t/clock": Clock(clock=Time(sec=3, nanosec=1000)), "/t/joint_state": js, "/t/wrench": ws,
            "/t/float64": Float64(data=111.11), "/t/string": String(data='{"frame": 1, "kp": 1800.0}'),
            "/t/multiarray": arr, "/t/diagnostics": DiagnosticArray(header=hdr, status=[st, st]),
            "/t/header": hdr, "/t/twist": tw}


def test_foxglove_decodes_rclpy_cdr_of_every_type(tmp_path):
    """rclpy's own CDR (serialize_message) of every recorded type, written with our
    definitions: Foxglove's readers decode each message to the values that were sent."""
    from rclpy.serialization import serialize_message
    msgs = _rclpy_messages()
    w = mcap_log.BagWriter(tmp_path / "types")
    for i, (topic, m) in enumerate(msgs.items()):
        t = type(m)
        name = f"{t.__module__.split('.')[0]}/msg/{t.__name__}"
        w.write(w.add_topic(topic, name, [mcap_log.qos_profile()]), 1_000 + i, serialize_message(m))
    w.close()
    assert {r.type for r in w.topics.values()} >= set(contract.all_topics().values())
    out = foxglove_decode(w.path)
    assert set(out["topics"]) == set(msgs)
    for topic, m in msgs.items():
        assert out["topics"][topic]["count"] == 1
        assert out["topics"][topic]["first"] == _plain(m), topic


def test_foxglove_decodes_every_installed_message_type(tmp_path):
    """Topics outside the contract get their definitions the same way: every message type
    installed (share/*/msg/*.msg on AMENT_PREFIX_PATH), one rclpy-serialized message each,
    decodes with Foxglove's readers, but the types with constants only (such as
    rcl_interfaces/ParameterType: Foxglove's MessageReader finds no root definition, the
    constants are all the parsed text holds; std_msgs/Empty, no constants, decodes)."""
    import importlib
    from rclpy.serialization import serialize_message
    types = {}
    for prefix in os.environ["AMENT_PREFIX_PATH"].split(os.pathsep):
        for f in sorted(Path(prefix, "share").glob("*/msg/*.msg")):
            types.setdefault(f"{f.parent.parent.name}/msg/{f.stem}", f)
    assert len(types) > 100
    w = mcap_log.BagWriter(tmp_path / "all")
    placeholders = set()
    for i, name in enumerate(sorted(types)):
        pkg, _, cls_name = name.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.msg"), cls_name)
        constants = any(v for k, v in vars(type(cls)).items() if k.endswith("__constants"))
        if not cls.get_fields_and_field_types() and constants:
            placeholders.add(f"/{name}")
        assert mcap_log.complete_definition(name).encoding == "ros2msg", name
        w.write(w.add_topic(f"/{name}", name, [mcap_log.qos_profile()]), i, serialize_message(cls()))
    w.close()
    fx = foxglove_decode(w.path, expect_ok=False)
    failed = {t: v["error"] for t, v in fx["topics"].items() if v["error"] or v["decoded"] != v["count"]}
    assert set(failed) == placeholders and len(placeholders) < 5, failed


def test_foxglove_decodes_every_message_of_a_synthetic_log(synthetic):
    """Every message of every contract topic decodes; the gaps Foxglove reads are the
    project's (cdr.parse_joint_state) sample by sample."""
    out, info = synthetic
    fx = foxglove_decode(info["path"], [contract.GAPS])
    assert {t: v["count"] for t, v in fx["topics"].items()} == info["counts"]
    ours = [cdr.parse_joint_state(bytes(d)) for _, _, _, d in
            mcap_log.LogReader(info["path"]).messages([contract.GAPS])]
    theirs = fx["topics"][contract.GAPS]["samples"]
    assert len(theirs) == len(ours) == info["counts"][contract.GAPS]
    np.testing.assert_array_equal(np.array([m["position"] for m in theirs]), np.array([m["position"] for m in ours]))
    assert [m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"] for m in theirs] == \
        [m["stamp_ns"] for m in ours]
    d = fx["topics"][contract.DIAGNOSTICS]["last"]["status"][0]
    assert d["name"] == "maglev stability monitor"
    assert float({kv["key"]: kv["value"] for kv in d["values"]}["predicted_critical_speed_kmh"]) == \
        pytest.approx(468.3, abs=0.1)        # ERRATA: 1 kHz, C_L 0.6, kp 1800 kd 200


def test_foxglove_rejects_the_old_form_and_reads_rosbags_logs(synthetic, tmp_path):
    """The check is the one of the issue: the old ``MSG: std_msgs/msg/Header`` form stops
    Foxglove on every type with a Header; rosbags' rosbag2 writer's log decodes whole."""
    out, info = synthetic
    old = foxglove_decode(_copy(out, tmp_path / "old", lambda ch: _old_form(ch.definition)), expect_ok=False)
    failed = {t for t, v in old["topics"].items() if v["error"]}
    with_header = {t for t, ty in contract.all_topics().items() if ty in (
        "sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/TwistStamped",
            "diagnostic_msgs/msg/DiagnosticArray")}
    assert failed == with_header & set(info["counts"])
    assert all(old["topics"][t]["error"] == OLD_FORM_ERROR for t in failed)
    rb = _rosbags_copy(out, tmp_path / "rb", 9)
    fx = foxglove_decode(rb / "rb.mcap")
    assert fx["library"].startswith("rosbags-")
    assert {t: v["count"] for t, v in fx["topics"].items()} == info["counts"]


# ---------------------------------------------------------------------------
# the project's reader on other writers' logs
# ---------------------------------------------------------------------------
def _same_log_data(a, b):
    assert np.array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.gaps, b.gaps)
    np.testing.assert_array_equal(a.currents, b.currents)
    assert a.counts == b.counts


@pytest.mark.parametrize("writer", ["old_form", "rosbags_v9", "rosbags_v8"])
def test_reader_and_analyze_read_other_writers(synthetic, tmp_path, writer, install_dir):
    """The old-form log and rosbags' MCAP logs (file ``NAME/NAME.mcap``, no chunk CRC, QoS
    as names in v9 and as rmw enum numbers in v8) read to the same data and the same
    `maglev analyze` verdict as the original (400 km/h < 468.3 km/h: stable)."""
    from maglev_log.log_data import load_log
    out, info = synthetic
    if writer == "old_form":
        path = _copy(out, tmp_path / "old", lambda ch: _old_form(ch.definition))
        raw = mcap_log.LogReader(path)
        list(raw.messages([]))
        gaps = next(c for c in raw.channels.values() if c.topic == contract.GAPS)
        assert "\nMSG: std_msgs/msg/Header\n" in gaps.definition
    else:
        path = _rosbags_copy(out, tmp_path / "rb", int(writer[-1]))
        assert (path / "rb.mcap").is_file() and (path / "metadata.yaml").is_file()
        raw = mcap_log.LogReader(path)
        list(raw.messages())
        gaps = next(c for c in raw.channels.values() if c.topic == contract.GAPS)
        aero = next(c for c in raw.channels.values() if c.topic == contract.AERO)
        assert gaps.qos_profiles[0]["reliability"] == "reliable"       # the synthetic log's offer (contract)
        assert aero.qos_profiles[0]["durability"] == "transient_local"
        assert gaps.qos_profiles[0]["history"] == "keep_last" and gaps.qos_profiles[0]["liveliness"] == "automatic"
        if writer == "rosbags_v8":
            assert re.search(r"reliability: 1\b", gaps.metadata["offered_qos_profiles"])   # RELIABLE
    _same_log_data(load_log(path), load_log(out))
    exe = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    reps = {}
    for name, p in (("ref", out), ("other", path)):
        r = subprocess.run([exe, "analyze", str(p), "--out", str(tmp_path / name), "--no-plots"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        reps[name] = json.loads((tmp_path / name / "report.json").read_text())
    assert reps["other"]["failure_mode"] == reps["ref"]["failure_mode"] == "stable"
    assert reps["other"]["growth_rate_per_s"] == reps["ref"]["growth_rate_per_s"] < 0


def test_qos_of_older_rosbag2_metadata_reads_as_names():
    text = yaml.safe_dump([{"history": 1, "depth": 10, "reliability": 2, "durability": 1, "liveliness": 1},
                           {"history": 2, "depth": 0, "reliability": 1, "durability": 2, "liveliness": 3}])
    q = mcap_log.load_qos_profiles(text)
    assert [(p["history"], p["reliability"], p["durability"], p["liveliness"]) for p in q] == [
        ("keep_last", "best_effort", "transient_local", "automatic"),
        ("keep_all", "reliable", "volatile", "manual_by_topic")]
    assert mcap_log.load_qos_profiles("") == [] and mcap_log.load_qos_profiles("{unclosed") == []


# ---------------------------------------------------------------------------
# a recorded run, and replay of another writer's log
# ---------------------------------------------------------------------------
def _exe(install_dir, pkg, name):
    return str(install_dir / pkg / "lib" / pkg / name)


@pytest.mark.ros
def test_foxglove_decodes_a_recorded_run(install_dir, tmp_path):
    """A real ``maglev run`` with ``record: true`` (1 s at 400 km/h, C_L 0.6, PD 1800/200,
    1 kHz, paced at 0.5 x real time like tests/test_recorder_ros.py): Foxglove's readers
    decode every message of every recorded topic, the recorder's discovered ones included,
    and the gaps they read are the ones the plant integrated."""
    sc = {"duration_s": 1.0, "record": True, "plant": {"model": "nonlinear", "real_time_factor": 0.5},
          "speed": {"profile": "constant", "kmh": 400}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800, "kd": 200}}
    f = tmp_path / "rec.yaml"
    f.write_text(yaml.safe_dump(sc))
    p = subprocess.run([_exe(install_dir, "maglev_bringup", "maglev"), "run", str(f), "--out", str(tmp_path / "out"),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    fx = foxglove_decode(s["mcap"], [contract.GAPS])
    assert {t: v["count"] for t, v in fx["topics"].items()} == s["recorded"]
    for t in (contract.CLOCK, contract.GAPS, contract.CURRENTS, contract.AERO, contract.SPEED,
              contract.DIAGNOSTICS, contract.MONITOR_EIGENVALUES, contract.MONITOR_STATE, *map(contract.voltage_topic, range(1, 5))):
        assert fx["topics"][t]["count"] > 0, t
    assert all(v["schema_encoding"] == "ros2msg" for v in fx["topics"].values())
    hist = np.load(tmp_path / "out" / "plant_history.npz")
    gaps = {}
    for m in fx["topics"][contract.GAPS]["samples"]:
        gaps.setdefault(m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"], m["position"])
    t = np.round(hist["t"] * 1e9).astype(np.int64)
    np.testing.assert_array_equal(np.array([gaps[k] for k in t]), hist["gaps"])
    assert json.loads(fx["topics"][contract.gains_topic(3)]["first"]["data"])["kp"] == 1800.0
    # the shipped layout's plots read numbers off the log (the car body: runs with a guideway)
    from test_foxglove_layout import evaluate, layout_paths, load_layout, parse_path
    for pid, _, path in layout_paths(load_layout()):
        topic = parse_path(path)[0]
        if topic == contract.CAR_BODY:
            continue
        v = evaluate(path, fx["topics"][topic]["last"])
        assert v is None or isinstance(v, (int, float)), (pid, path, v)
        if topic != contract.MONITOR_STATE:
            assert isinstance(v, (int, float)), (pid, path, v)


@pytest.mark.ros
def test_replay_of_a_rosbags_log_drives_a_fresh_monitor(synthetic, install_dir, tmp_path):
    """rosbags' writer, metadata version 8 (QoS as rmw enum numbers: the gains latched,
    ``durability: 1``; every topic offered reliable, ``reliability: 1``, which every
    subscriber accepts): replay offers what the log says, so the monitor (a transient-local
    subscriber of the gains) gets the gains, the gaps and the aero load, and predicts the
    ERRATA's 468.3 km/h for C_L 0.6, PD 1800/200 at 1 kHz."""
    out, info = synthetic
    rb = _rosbags_copy(out, tmp_path / "rb", 8, reliability="reliable")
    gains = mcap_log.LogReader(rb)
    list(gains.messages([]))
    meta = next(c.metadata for c in gains.channels.values() if c.topic == contract.gains_topic(1))
    assert re.search(r"durability: 1\b", meta["offered_qos_profiles"])
    result = tmp_path / "monitor.json"
    mon = subprocess.Popen([_exe(install_dir, "maglev_monitor", "monitor"), "--ros-args", "-p",
                            f"result_file:={result}"], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        rp = subprocess.run([_exe(install_dir, "maglev_monitor", "replay"), "--ros-args", "-p", f"input:={rb}",
                             "-p", "rate:=1.0", "-p",
                             r"include:=['/clock', '/maglev/(gaps|aero|speed|loop|frame./gains)']",
                             "-p", "wait_for_subscribers:=['/maglev/gaps', '/maglev/frame1/gains']"],
                            capture_output=True, text=True, timeout=120)
        assert rp.returncode == 0, rp.stderr
        assert "finished" in rp.stdout
    finally:
        mon.send_signal(signal.SIGINT)
        mon.wait(timeout=30)
    m = json.loads(result.read_text())
    assert m["gains"] == {"kp": 1800.0, "kd": 200.0, "ki": 0.0}
    assert m["gaps_received"] > 0.9 * info["counts"][contract.GAPS]
    assert m["predicted_critical_speed_kmh"] == pytest.approx(468.3, abs=0.1)
    assert m["failure_mode"] == "none"
