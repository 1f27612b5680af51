"""MCAP logs without ROS nodes: the rosbag2 layout of the writer, the tolerant reader,
the CDR codecs, and `maglev analyze` on a log made from the model.

Independent readers: rosbags (typestore ROS2_JAZZY) and the mcap package's own reader.
"""
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from maglev_interfaces import cdr
from maglev_interfaces import contract
from maglev_log import mcap_log
from maglev_core.model import Gains
from maglev_core.model.params import load_vehicle_params
from maglev_core.analysis.eigen import operating_point


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """20 s at 1.03 v*_T of the dynamic case (C_L 0.6, kp 1800, kd 200, 1 kHz: ERRATA 468.3 km/h)."""
    from maglev_log.synthetic_log import write_synthetic_log
    out = tmp_path_factory.mktemp("syn") / "dyn"
    info = write_synthetic_log(out, duration_s=20.0, speed_kmh=1.03 * 468.3)
    return out, info


def _rosbags_reader(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    return AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY))


SEP = "=" * 80

#: Each type's complete definition in the order rosbag2 Jazzy's LocalMessageDefinitionSource
#: (rosbag2_cpp/src/rosbag2_cpp/message_definitions/local_message_definition_source.cpp,
#: get_full_text) writes it: the type's .msg, then each dependency once, depth first, the
#: dependencies of one .msg in sorted order, named as the .msg's field type names it.
ROSBAG2_JAZZY_ORDER = {
    "rosgraph_msgs/msg/Clock": ["builtin_interfaces/Time"],
    "sensor_msgs/msg/JointState": ["std_msgs/Header", "builtin_interfaces/Time"],
    "geometry_msgs/msg/WrenchStamped": ["geometry_msgs/Wrench", "geometry_msgs/Vector3", "std_msgs/Header",
                                        "builtin_interfaces/Time"],
    "std_msgs/msg/Float64": [],
    "std_msgs/msg/String": [],
    "std_msgs/msg/Float64MultiArray": ["std_msgs/MultiArrayLayout", "std_msgs/MultiArrayDimension"],
    "diagnostic_msgs/msg/DiagnosticArray": ["diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue",
                                            "std_msgs/Header", "builtin_interfaces/Time"],
    "std_msgs/msg/Header": ["builtin_interfaces/Time"],
    "geometry_msgs/msg/TwistStamped": ["geometry_msgs/Twist", "geometry_msgs/Vector3", "std_msgs/Header",
                                       "builtin_interfaces/Time"],
}


def _msg_bytes(type_name):
    return Path(mcap_log._msg_file(type_name)).read_bytes().decode()


@pytest.mark.parametrize("type_name", sorted(ROSBAG2_JAZZY_ORDER))
def test_message_definition_is_rosbag2_jazzys(type_name):
    """Byte for byte what rosbag2 Jazzy records: the .msg texts as the files hold them, joined
    by "\n" + 80 '=' + "\nMSG: pkg/Type\n" (the name as the field type spells it, no /msg/)."""
    expected = _msg_bytes(type_name) + "".join(f"\n{SEP}\nMSG: {dep}\n" + _msg_bytes(dep)
                                               for dep in ROSBAG2_JAZZY_ORDER[type_name])
    d = mcap_log.complete_definition(type_name)
    assert (d.encoding, d.type) == ("ros2msg", type_name)
    assert d.text == expected
    assert mcap_log.message_definition(type_name) == expected
    # an independent parser builds the type from the text alone
    from rosbags.typesys import get_types_from_msg
    types = get_types_from_msg(d.text, type_name)
    assert {type_name} | {dep.replace("/", "/msg/") for dep in ROSBAG2_JAZZY_ORDER[type_name]} <= set(types)


def test_every_recorded_type_is_checked():
    assert set(contract.all_topics().values()) <= set(ROSBAG2_JAZZY_ORDER)


def _fake_package(root, files):
    """A prefix holding share/fake_msgs/msg/<files> (found through AMENT_PREFIX_PATH)."""
    d = root / "share" / "fake_msgs" / "msg"
    d.mkdir(parents=True)
    for name, text in files.items():
        (d / name).write_bytes(text.encode())
    return str(root)


def test_definition_rules_of_rosbag2(tmp_path, monkeypatch):
    """rosbag2's rules on a package made up here: a field type without a package is in the
    type's package; one dependency named two ways (``Inner``, ``fake_msgs/Inner``) appears
    once; constants, comments and bounded strings are no dependencies; CRLF is kept; a type
    with a field rosbag2 does not know as primitive (``wstring``) or a missing .msg falls
    back to the .idl files (``ros2idl``, every part after ``IDL: pkg/msg/Type``); no
    definition at all: encoding ``unknown``, and the writer records the topic as rosbag2 does."""
    import os
    prefix = _fake_package(tmp_path, {
        "Outer.msg": "# Inner x comment\nuint8 K=1\nInner a\r\n  fake_msgs/Inner[<=3] b\nstring<=8 s\n"
                     "std_msgs/Header h\n",
        "Inner.msg": "float64 v\n",
        "Wide.msg": "wstring w\nInner i\n",
        "Wide.idl": '#include "fake_msgs/msg/Inner.idl"\nmodule fake_msgs { module msg { struct Wide {\n'
                    "wstring w; fake_msgs::msg::Inner i; }; }; };\n",
        "Inner.idl": "module fake_msgs { module msg { struct Inner { double v; }; }; };\n",
    })
    monkeypatch.setenv("AMENT_PREFIX_PATH", prefix + os.pathsep + os.environ.get("AMENT_PREFIX_PATH", ""))
    d = mcap_log.complete_definition("fake_msgs/msg/Outer")
    assert d.encoding == "ros2msg"
    assert d.text == ("# Inner x comment\nuint8 K=1\nInner a\r\n  fake_msgs/Inner[<=3] b\nstring<=8 s\n"
                      "std_msgs/Header h\n"
                      f"\n{SEP}\nMSG: fake_msgs/Inner\nfloat64 v\n"
                      f"\n{SEP}\nMSG: std_msgs/Header\n" + _msg_bytes("std_msgs/msg/Header")
                      + f"\n{SEP}\nMSG: builtin_interfaces/Time\n" + _msg_bytes("builtin_interfaces/msg/Time"))
    w = mcap_log.complete_definition("fake_msgs/msg/Wide")
    assert w.encoding == "ros2idl"
    assert w.text == (f"{SEP}\nIDL: fake_msgs/msg/Wide\n" + (tmp_path / "share/fake_msgs/msg/Wide.idl").read_text()
                      + f"\n{SEP}\nIDL: fake_msgs/msg/Inner\n"
                      + (tmp_path / "share/fake_msgs/msg/Inner.idl").read_text())
    with pytest.raises(mcap_log.LogError, match="fake_msgs/msg/Wide"):
        mcap_log.message_definition("fake_msgs/msg/Wide")
    u = mcap_log.complete_definition("fake_msgs/msg/Nothing")
    assert (u.encoding, u.text) == ("unknown", "")
    bw = mcap_log.BagWriter(tmp_path / "bag")
    bw.write(bw.add_topic("/odd", "fake_msgs/msg/Nothing", [mcap_log.qos_profile()]), 1, b"\0\1\0\0")
    bw.write(bw.add_topic("/wide", "fake_msgs/msg/Wide", [mcap_log.qos_profile()]), 2, b"\0\1\0\0")
    bw.close()
    r = mcap_log.LogReader(bw.path)
    assert len(list(r.messages())) == 2
    chans = {c.topic: c for c in r.channels.values()}
    assert (chans["/odd"].definition_encoding, chans["/odd"].definition) == ("unknown", "")
    assert (chans["/wide"].definition_encoding, chans["/wide"].definition) == ("ros2idl", w.text)


def test_unknown_type_names_the_type():
    with pytest.raises(mcap_log.LogError, match="nosuch_msgs/msg/Foo"):
        mcap_log.message_definition("nosuch_msgs/msg/Foo")


def test_writer_layout_matches_rosbag2(synthetic):
    out, info = synthetic
    from mcap.reader import make_reader
    mfile = Path(info["path"])
    assert mfile == out / "dyn_0.mcap"
    with open(mfile, "rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        s = r.get_summary()
        assert s.statistics.message_count == sum(info["counts"].values())
        assert s.statistics.chunk_count > 1
        assert {c.compression for c in s.chunk_indexes} == {"zstd"}
        assert all(sc.encoding == "ros2msg" for sc in s.schemas.values())
        by_topic = {c.topic: c for c in s.channels.values()}
        assert all(c.message_encoding == "cdr" for c in by_topic.values())
        qos = yaml.safe_load(by_topic["/maglev/gaps"].metadata["offered_qos_profiles"])
        # the offer of the contract (REP 2003: data sources publish reliable)
        assert qos[0]["reliability"] == contract.offered_qos(contract.GAPS)[0] == "reliable"
        assert qos[0]["history"] == "keep_last"
        qos = yaml.safe_load(by_topic["/maglev/aero"].metadata["offered_qos_profiles"])
        assert qos[0]["durability"] == "transient_local"
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        bag = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])
        assert bag["version"] == 9 and bag["storage_identifier"] == "mcap" and bag["ros_distro"] == "jazzy"
        counts = {t["topic_metadata"]["name"]: t["message_count"] for t in bag["topics_with_message_count"]}
        assert counts == info["counts"]
    disk = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert disk["relative_file_paths"] == ["dyn_0.mcap"]


def test_rosbags_reads_file_and_directory(synthetic):
    out, info = synthetic
    p = load_vehicle_params()
    for path in (out, Path(info["path"])):
        with _rosbags_reader(path) as r:
            conns = {c.topic: c for c in r.connections}
            assert {t: c.msgcount for t, c in conns.items()} == info["counts"]
            first = next(r.messages(connections=[conns["/maglev/gaps"]]))
            m = r.deserialize(first[2], conns["/maglev/gaps"].msgtype)
            assert list(m.name) == contract.magnet_names()
            assert m.header.stamp.sec == 0 and m.header.stamp.nanosec == 0
            # t = 0: delta_0 everywhere except frame 1's magnets, moved by z_b1 = 0.1 mm
            assert m.position[4:] == pytest.approx([p.delta0] * 12, abs=1e-12)
            assert np.all(np.asarray(m.position[:4]) > p.delta0)
            qos = conns["/maglev/speed"].ext.offered_qos_profiles
            assert qos[0].durability.name.lower() == "transient_local"


def test_reader_after_kill_reads_up_to_last_flushed_chunk(tmp_path):
    """A writer that never closes (SIGKILL): everything flushed is readable, the rest not."""
    w = mcap_log.BagWriter(tmp_path / "k")
    rec = w.add_topic("/maglev/speed", "std_msgs/msg/Float64", [mcap_log.qos_profile()])
    for i in range(500):
        w.write(rec, 1000 + i, cdr.encode_float64(float(i)))
    w.flush()
    for i in range(500, 520):        # in the open chunk: lost with the process
        w.write(rec, 1000 + i, cdr.encode_float64(float(i)))
    snapshot = tmp_path / "killed.mcap"
    shutil.copy(w.path, snapshot)    # the file as a kill would leave it
    r = mcap_log.LogReader(snapshot)
    vals = [cdr.parse_float64(d) for _, _, _, d in r.messages()]
    assert vals == [float(i) for i in range(500)]
    assert r.truncated
    w.close()
    r2 = mcap_log.LogReader(w.path)
    assert len(list(r2.messages())) == 520 and not r2.truncated


def test_writer_refuses_to_overwrite_and_bad_options(tmp_path):
    mcap_log.BagWriter(tmp_path / "a").close()
    with pytest.raises(mcap_log.LogError, match="exists already"):
        mcap_log.BagWriter(tmp_path / "a")
    with pytest.raises(mcap_log.LogError, match="compression"):
        mcap_log.BagWriter(tmp_path / "b", compression="gzip")
    with pytest.raises(mcap_log.LogError, match="not an MCAP file"):
        (tmp_path / "x.mcap").write_bytes(b"hello world, not a log")
        mcap_log.LogReader(tmp_path / "x.mcap")


def test_cdr_codecs_agree_with_rclpy_and_rosbags():
    from rclpy.serialization import deserialize_message, serialize_message
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    names = contract.frame_magnet_names(2)
    ours = cdr.encode_joint_state(3_000_000_005, names, effort=[1.0, -2.0, 3.5, 4.25])
    m = deserialize_message(ours, JointState)
    assert list(m.name) == names and list(m.effort) == [1.0, -2.0, 3.5, 4.25] and m.header.stamp.nanosec == 5
    msg = JointState(name=names, position=[0.01] * 4, velocity=[0.2] * 4)
    msg.header.stamp.sec = 7
    back = cdr.parse_joint_state(serialize_message(msg))
    assert back["stamp_ns"] == 7_000_000_000 and back["name"] == names
    assert list(back["position"]) == [0.01] * 4 and list(back["velocity"]) == [0.2] * 4 and not len(back["effort"])
    d = DiagnosticArray(status=[DiagnosticStatus(level=b"\x01", name="n", message="msg", hardware_id="hw",
                                                 values=[KeyValue(key="a", value="1"), KeyValue(key="b", value="")])])
    pd = cdr.parse_diagnostic_array(serialize_message(d))["status"][0]
    assert pd == {"level": 1, "name": "n", "message": "msg", "hardware_id": "hw", "values": {"a": "1", "b": ""}}
    w = WrenchStamped()
    w.wrench.force.z, w.wrench.torque.y = 12.5, -3.0
    assert cdr.parse_wrench_stamped(serialize_message(w))["force"][2] == 12.5
    a = Float64MultiArray(data=[1.0, 2.0, 3.0])
    assert list(cdr.parse_float64_multiarray(serialize_message(a))["data"]) == [1.0, 2.0, 3.0]
    eig = cdr.encode_float64_multiarray([0.5, -1.5], [("eigenvalue", 1, 2)])
    assert list(deserialize_message(eig, Float64MultiArray).data) == [0.5, -1.5]
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    dd = ts.deserialize_cdr(cdr.encode_diagnostic_array(0, [{"level": 2, "name": "x", "values": {"k": "v"}}]),
                            "diagnostic_msgs/msg/DiagnosticArray")
    assert dd.status[0].name == "x" and dd.status[0].values[0].value == "v"
    with pytest.raises(cdr.CdrError):
        cdr.parse_joint_state(b"\x00\x01\x00\x00\x01")


def test_analysis_of_model_log_matches_sampled_eigenvalue(synthetic, tmp_path):
    """A 1.03 v*_T log of the dynamic case: the report finds dynamic instability with the
    growth and frequency of the sampled loop's critical eigenvalue (ERRATA 1 kHz case)."""
    from maglev_log.report import analyze_log_file
    out, info = synthetic
    p = load_vehicle_params()
    v = 1.03 * 468.3
    lam = np.asarray(operating_point(p, v, 0.6, 0.0, Gains(1800, 200), 1000.0).eigenvalues)
    crit = lam[np.argmax(lam.real)]
    rep, files = analyze_log_file(out, tmp_path / "rep")
    assert rep.failure_mode == "dynamic_instability"
    assert rep.growth_rate_per_s == pytest.approx(crit.real, rel=0.05)
    assert rep.frequency_hz == pytest.approx(abs(crit.imag) / (2 * np.pi), rel=0.01)
    assert rep.onset_speed_kmh == pytest.approx(v, abs=0.05)
    assert rep.onset_time_s is not None and rep.onset_time_s < 10.0
    assert rep.monitor_prediction["predicted_critical_speed_kmh"] == pytest.approx(468.3, abs=0.1)
    assert rep.monitor_first_failure["mode"] == "dynamic_instability"
    assert rep.counts == info["counts"] and rep.samples == info["counts"]["/maglev/gaps"]
    assert rep.gains[1]["kp"] == 1800.0 and rep.gains[4]["law"] == "pd"
    for name in ("gaps", "currents", "speed_aero", "eigenvalues"):
        assert Path(files[name]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    doc = json.loads(Path(files["json"]).read_text())
    assert doc["failure_mode"] == "dynamic_instability"
    md = Path(files["markdown"]).read_text()
    assert "**Outcome: dynamic instability**" in md and "gaps.png" in md


def test_analysis_of_stable_log(tmp_path):
    from maglev_core.analysis.records import analyze
    from maglev_log.log_data import load_log
    from maglev_log.synthetic_log import write_synthetic_log
    write_synthetic_log(tmp_path / "st", duration_s=8.0, speed_kmh=0.97 * 468.3)
    rep = analyze(load_log(tmp_path / "st"), load_vehicle_params().delta0)
    assert rep.failure_mode == "stable" and rep.onset_time_s is None
    assert rep.growth_rate_per_s < 0


def test_cli_analyze(synthetic, tmp_path, install_dir):
    exe = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    out, _ = synthetic
    p = subprocess.run([exe, "analyze", str(out), "--out", str(tmp_path / "r"), "--no-plots"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "dynamic instability" in p.stdout and "reading log" in p.stderr   # progress
    assert not (tmp_path / "r" / "gaps.png").exists()
    bad = tmp_path / "nothing.mcap"
    p = subprocess.run([exe, "analyze", str(bad), "--out", str(tmp_path / "r2")], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and str(bad) in p.stderr and "Traceback" not in p.stderr


def _rewrite(src_dir, dst, keep=lambda topic, i, data: data, rename=lambda topic: topic):
    """Copy a log message by message through BagWriter, editing or dropping messages."""
    r = mcap_log.LogReader(src_dir)
    w = mcap_log.BagWriter(dst)
    recs, idx = {}, {}
    for ch, t, pt, data in r.messages():
        name = rename(ch.topic)
        if name not in recs:
            recs[name] = w.add_topic(name, ch.type, ch.qos_profiles, definition=ch.definition)
        i = idx[ch.topic] = idx.get(ch.topic, -1) + 1
        out = keep(ch.topic, i, bytes(data))
        if out is not None:
            w.write(recs[name], t, out, pt)
    w.close()
    return w.path


def test_lossy_log_still_judged(synthetic, tmp_path):
    """15 % of the gap samples missing: interpolated, counted, same verdict and growth."""
    from maglev_core.analysis.records import analyze
    from maglev_log.log_data import load_log
    out, _ = synthetic
    rng = np.random.default_rng(1)
    drop = set(rng.choice(20001, size=3000, replace=False).tolist()) - {0}
    path = _rewrite(out, tmp_path / "lossy",
                    keep=lambda tp, i, d: None if tp == "/maglev/gaps" and i in drop else d)
    rep = analyze(load_log(path), load_vehicle_params().delta0)
    assert rep.missing_samples == len(drop)
    assert rep.failure_mode == "dynamic_instability"
    full = analyze(load_log(out), load_vehicle_params().delta0)
    assert rep.growth_rate_per_s == pytest.approx(full.growth_rate_per_s, rel=0.02)
    assert any("missing" in n for n in rep.notes)


def test_two_vehicles_need_a_namespace(synthetic, tmp_path):
    from maglev_log.log_data import load_log
    out, _ = synthetic
    a = _rewrite(out, tmp_path / "veh1", rename=lambda tp: "/veh1" + tp if tp.startswith("/maglev/") else tp)
    # a second vehicle: the same log under /veh2 with every gap 1 mm larger
    w = mcap_log.BagWriter(tmp_path / "two")
    recs = {}
    for src, ns, shift in ((a, "", 0.0), (a, "/veh2x", 1e-3)):
        for ch, t, pt, data in mcap_log.LogReader(src).messages():
            name = ch.topic.replace("/veh1", "/veh2") if ns else ch.topic
            if name not in recs:
                recs[name] = w.add_topic(name, ch.type, ch.qos_profiles, definition=ch.definition)
            d = bytes(data)
            if shift and name.endswith("/maglev/gaps"):
                m = cdr.parse_joint_state(d)
                d = cdr.encode_joint_state(m["stamp_ns"], m["name"], m["position"] + shift, m["velocity"])
            w.write(recs[name], t, d, pt)
    w.close()
    with pytest.raises(mcap_log.LogError, match="2 vehicles.*namespace"):
        load_log(w.path)
    d1, d2 = load_log(w.path, namespace="veh1"), load_log(w.path, namespace="/veh2")
    assert d1.namespace == "/veh1" and d2.namespace == "/veh2"
    np.testing.assert_allclose(d2.gaps - d1.gaps, 1e-3, atol=1e-12)
    with pytest.raises(mcap_log.LogError, match="no /veh3/maglev/gaps"):
        load_log(w.path, namespace="veh3")


def test_gap_messages_of_another_layout_are_placed_by_name(synthetic, tmp_path):
    """Names in reverse order, and messages with 8 names: values go where their names say,
    NaN where a name is missing; never uninitialised memory."""
    from maglev_log.log_data import load_log
    out, _ = synthetic

    def edit(tp, i, d):
        if tp != "/maglev/gaps" or i == 0 or i % 2:
            return d
        m = cdr.parse_joint_state(d)
        if i % 4 == 0:
            return cdr.encode_joint_state(m["stamp_ns"], m["name"][::-1], m["position"][::-1],
                                          m["velocity"][::-1])
        return cdr.encode_joint_state(m["stamp_ns"], m["name"][:8], m["position"][:8], m["velocity"][:8])
    ref = load_log(out)
    d = load_log(_rewrite(out, tmp_path / "mixed", keep=edit))
    assert len(d.t) == len(ref.t) and np.array_equal(d.t, ref.t)
    whole = np.isfinite(d.gaps).all(axis=1)
    np.testing.assert_array_equal(d.gaps[whole], ref.gaps[whole])
    half = ~whole
    assert half.sum() == len(range(2, len(ref.t), 4))
    np.testing.assert_array_equal(d.gaps[half][:, :8], ref.gaps[half][:, :8])
    assert np.isnan(d.gaps[half][:, 8:]).all()


def test_damaged_log_reads_up_to_the_damage(synthetic, tmp_path):
    """A flipped byte in a chunk (CRC), and a zero-filled end (power cut): the chunks before
    read, the damage is named, nothing raises."""
    from maglev_log.log_data import load_log
    out, info = synthetic
    src = Path(info["path"]).read_bytes()
    from mcap.reader import make_reader
    with open(info["path"], "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    mid = chunks[len(chunks) // 2]
    bad = bytearray(src)
    bad[mid.chunk_start_offset + mid.chunk_length - 50] ^= 0xFF
    (tmp_path / "crc.mcap").write_bytes(bytes(bad))
    r = mcap_log.LogReader(tmp_path / "crc.mcap")
    n = sum(1 for _ in r.messages(["/maglev/gaps"]))
    assert r.damaged and "CRC" in r.damaged
    assert 0 < n < info["counts"]["/maglev/gaps"]
    cut = src[:chunks[-3].chunk_start_offset] + bytes(100_000)
    (tmp_path / "zeros.mcap").write_bytes(cut)
    d = load_log(tmp_path / "zeros.mcap")
    assert d.truncated and d.damaged and "opcode" in d.damaged
    assert 0 < len(d.t) < info["counts"]["/maglev/gaps"]


def test_ramp_onset_speed_from_measurement(tmp_path):
    """A 440 -> 488 km/h ramp through the 1 kHz dynamic boundary (ERRATA: 468.3 km/h for
    C_L 0.6, kp 1800, kd 200): the onset read from the gaps alone, where the growth of the
    3 Hz mode crosses zero, lies within 1.5 % of it."""
    from maglev_core.analysis.records import analyze
    from maglev_log.log_data import load_log
    from maglev_log.synthetic_log import write_synthetic_log
    write_synthetic_log(tmp_path / "ramp", duration_s=16.0, speed_kmh=440.0, ramp_kmh_per_s=3.0)
    rep = analyze(load_log(tmp_path / "ramp"), load_vehicle_params().delta0)
    assert rep.failure_mode == "dynamic_instability"
    assert rep.onset_speed_kmh == pytest.approx(468.3, rel=0.015)
    assert rep.monitor_first_failure["speed_kmh"] == pytest.approx(468.3, abs=0.1)


def test_time_order_from_batched_file(tmp_path):
    """The recorder writes per-topic batches; replay reads them back merged by log time."""
    w = mcap_log.BagWriter(tmp_path / "b")
    a = w.add_topic("/maglev/speed", "std_msgs/msg/Float64", [mcap_log.qos_profile()])
    b = w.add_topic("/maglev/monitor/eigenvalues", "std_msgs/msg/Float64MultiArray", [mcap_log.qos_profile()])
    for batch in range(20):                      # 10 ms batches: first all of a, then all of b
        for rec in (a, b):
            for k in range(5):
                t = batch * 10_000_000 + 2_000_000 * k + (1_000_000 if rec is b else 0)
                w.write(rec, t, cdr.encode_float64(t) if rec is a else cdr.encode_float64_multiarray([t]))
    w.close()
    r = mcap_log.LogReader(w.path)
    file_order = [t for _, t, _, _ in r.messages()]
    assert file_order != sorted(file_order)
    merged = [t for _, t, _, _ in r.messages_in_time_order(window_ns=50_000_000)]
    assert merged == sorted(file_order) and r.reordered_late == 0


def test_replay_renames_the_recorded_diagnostics():
    """A replay puts "replayed: " before every recorded /diagnostics status name (the replay's
    diagnostics_prefix), so a monitor judging the replay live is never confused with the one
    recorded; the values, levels and stamp go out as recorded, and bytes that are no
    DiagnosticArray go out as they are."""
    from maglev_log.nodes.replay_node import _renamed_diagnostics
    rec = cdr.encode_diagnostic_array(7_000_000_001, [
        {"level": 2, "name": "maglev stability monitor", "message": "dynamic instability",
         "hardware_id": "maglev_monitor", "values": {"failure_mode": "dynamic_instability"}},
        {"level": 0, "name": "maglev plant", "message": "ok", "hardware_id": "maglev_plant", "values": {}}],
        frame_id="run-1")
    out = cdr.parse_diagnostic_array(_renamed_diagnostics(rec, "replayed: "))
    assert [s["name"] for s in out["status"]] == ["replayed: maglev stability monitor", "replayed: maglev plant"]
    assert out["stamp_ns"] == 7_000_000_001 and out["frame_id"] == "run-1"
    assert out["status"][0]["values"] == {"failure_mode": "dynamic_instability"} and out["status"][0]["level"] == 2
    again = cdr.parse_diagnostic_array(_renamed_diagnostics(_renamed_diagnostics(rec, "replayed: "), "replayed: "))
    assert again["status"][0]["name"] == "replayed: maglev stability monitor"      # once only
    assert _renamed_diagnostics(b"\x00\x01\x00\x00junk", "replayed: ") == b"\x00\x01\x00\x00junk"


@pytest.mark.parametrize("split", [{"max_bag_size": 200_000}, {"max_bag_duration_s": 3.0}])
def test_a_bag_split_by_size_or_duration(tmp_path, split):
    """rosbag2's --max-bag-size / --max-bag-duration: one bag directory of NAME_0.mcap,
    NAME_1.mcap...; metadata.yaml lists them (their counts add up to the bag's); every file is
    read alone by our reader, by rosbags and by the mcap package, with its own channels; the whole
    bag reads as the unsplit one, message for message, in maglev analyze's loader and rosbags."""
    from mcap.reader import make_reader
    from maglev_log.log_data import load_log
    from maglev_log.synthetic_log import write_synthetic_log
    whole = write_synthetic_log(tmp_path / "whole", duration_s=10.0, speed_kmh=450.0)
    info = write_synthetic_log(tmp_path / "split", duration_s=10.0, speed_kmh=450.0, **split)
    files = [Path(f) for f in info["paths"]]
    assert len(files) >= 3 and [f.name for f in files] == [f"split_{i}.mcap" for i in range(len(files))]
    meta = yaml.safe_load((tmp_path / "split" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [f.name for f in files]
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"] == sum(info["counts"].values())
    if "max_bag_duration_s" in split:
        assert all(f["duration"]["nanoseconds"] < 3.0e9 for f in meta["files"])
    else:
        assert all(f.stat().st_size < 200_000 + 4 * 1024 * 1024 for f in files)
    total = {}
    for f, entry in zip(files, meta["files"]):
        r = mcap_log.LogReader(f)                      # alone
        n = sum(1 for _ in r.messages())
        assert n == entry["message_count"] and not r.truncated and r.damaged is None
        with open(f, "rb") as fh:                      # the mcap package's reader, alone
            assert sum(1 for _ in make_reader(fh).iter_messages()) == n
        with _rosbags_reader(f) as rb:                 # rosbags, alone
            assert sum(c.msgcount for c in rb.connections) == n
        for t, c in r.counts.items():
            total[t] = total.get(t, 0) + c
    assert total == info["counts"]
    with _rosbags_reader(tmp_path / "split") as rb:    # the whole bag
        assert {c.topic: 0 for c in rb.connections} and sum(c.msgcount for c in rb.connections) == meta["message_count"]
    a, b = load_log(tmp_path / "whole"), load_log(tmp_path / "split")
    assert np.array_equal(a.t, b.t) and np.array_equal(a.gaps, b.gaps) and np.array_equal(a.currents, b.currents)
    assert a.counts == b.counts
