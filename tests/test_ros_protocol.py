"""What a ROS user relies on (issue 10): the parameter services of every node while the loop
runs at 1 kHz, unique node names, the user's domain, REP 2003 QoS from the graph, bit-identical
runs (deterministic lock-step) and lossless recording through the /maglev/progress
acknowledgements (a SIGSTOPped recorder pauses the loop and loses nothing; a killed one ends the
run with an error naming it).

Outcomes are asserted through the protocol (stamps, counts, acknowledgements, the graph); the
only wall-clock figures are the issue's own requirement (a parameter request answered within
1 s) and the 2 s the recorder is stopped for.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def _ramp(duration, law="pd", rtf=1.0, record=False, monitor=True):
    """The issue's reproduction case, shortened: C_L 0.6, a ramp from 400 km/h, nonlinear plant."""
    ctl = {"type": law, "kp": 1800, "kd": 200}
    if law == "pid":
        ctl["ki"] = 50
    return {"duration_s": duration, "record": record,
            "plant": {"model": "nonlinear", "real_time_factor": rtf},
            "speed": {"profile": "ramp", "from_kmh": 400, "to_kmh": 480, "rate_kmh_per_s": 13.3},
            "aero": {"cl": 0.6, "cth": 0.0}, "controller": ctl, "monitor": {"enabled": monitor}}


def _start(maglev_exe, tmp_path, name, sc):
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(sc))
    out = tmp_path / name
    p = subprocess.Popen([maglev_exe, "run", str(f), "--out", str(out), "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return p, out


def _finish(p, timeout=300):
    try:
        stdout, stderr = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, stdout, stderr


def _pids(out_dir, name):
    """PIDs of the node process ``name`` (its params file lies in out_dir)."""
    ps = subprocess.run(["ps", "-eww", "-o", "pid,args"], capture_output=True, text=True).stdout
    key = str(out_dir / f"{name}.params.yaml")
    return [int(line.split()[0]) for line in ps.splitlines() if key in line and "ros-args" in line]


class _Probe:
    """An rclpy node in this process following /clock and the acknowledgements."""

    def __init__(self):
        import rclpy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Header

        from maglev_interfaces.qos import qos_for
        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node("maglev_test_probe")
        self.clock = []
        self.acks = {}
        self.node.create_subscription(Clock, "/clock", lambda m: self.clock.append(
            m.clock.sec + m.clock.nanosec * 1e-9), qos_for("/clock", "lockstep", depth=1000))
        self.node.create_subscription(Header, "/maglev/progress", self._on_ack, qos_for("/maglev/progress", "reader"))

    def _on_ack(self, m):
        self.acks[m.frame_id.partition("@")[0]] = m.stamp.sec + m.stamp.nanosec * 1e-9   # name@run

    def spin_until(self, cond, proc=None, limit_s=120.0):
        """Spin until ``cond()``; fails if ``proc`` ended first (or after limit_s, a safety net)."""
        t0 = time.monotonic()
        while not cond():
            assert proc is None or proc.poll() is None, "the run ended early"
            assert time.monotonic() - t0 < limit_s, "condition not reached"
            self.rclpy.spin_once(self.node, timeout_sec=0.05)

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


@pytest.fixture()
def probe():
    p = _Probe()
    yield p
    p.close()


# ---- 2. the user's domain -------------------------------------------------------------------

def test_maglev_run_uses_the_users_domain():
    """No domain is invented: ROS_DOMAIN_ID as set (0 when unset, as every ROS tool), --domain-id
    overrides it."""
    from maglev_bringup.runner import RunError, ros_env
    assert "ROS_DOMAIN_ID" not in ros_env({"PATH": "/bin"})
    assert ros_env({"ROS_DOMAIN_ID": "17"})["ROS_DOMAIN_ID"] == "17"
    assert ros_env({"ROS_DOMAIN_ID": "17"}, domain_id=5)["ROS_DOMAIN_ID"] == "5"
    with pytest.raises(RunError, match="--domain-id"):
        ros_env({}, domain_id=300)


def test_maglev_run_gives_the_shipped_dds_profile_unless_the_user_names_one():
    """The nodes get config/fastdds.xml (the writers' nack suppression 20 ms, heartbeat 50 ms,
    no heartbeat piggybacked on a write, as parsed from the file) through
    FASTRTPS_DEFAULT_PROFILES_FILE; a profile the user names (either variable Fast DDS reads) is
    kept and no other is added."""
    import xml.etree.ElementTree as ET

    from maglev_bringup.runner import ros_env
    env = ros_env({"PATH": "/bin"})
    path = env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert Path(path).name == "fastdds.xml" and Path(path).is_file()
    ns = {"d": "http://www.eprosima.com"}
    w = ET.parse(path).getroot().find("d:profiles/d:data_writer", ns)
    assert w.get("is_default_profile") == "true"

    def duration(tag):
        d = w.find(f"d:times/d:{tag}", ns)
        return int(d.find("d:sec", ns).text) + int(d.find("d:nanosec", ns).text) * 1e-9
    assert duration("nackSupressionDuration") == pytest.approx(0.020)
    assert duration("heartbeatPeriod") == pytest.approx(0.050)
    assert w.find("d:qos/d:disable_heartbeat_piggyback", ns).text == "true"
    assert ros_env({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"})["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/mine.xml"
    mine = ros_env({"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"})
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in mine and mine["FASTDDS_DEFAULT_PROFILES_FILE"] == "/mine.xml"


def test_graph_names_incompatible_qos():
    """The start-up report reads the graph: a BEST_EFFORT writer of a topic read RELIABLE is
    named with both profiles (what rclpy's incompatible-QoS event would say)."""
    import rclpy
    from std_msgs.msg import Float64

    from maglev_interfaces.qos import qos_for
    from maglev_interfaces.ros_node import unmatched
    rclpy.init()
    try:
        a = rclpy.create_node("qos_reader")
        b = rclpy.create_node("qos_writer")
        sub = a.create_subscription(Float64, "/maglev/aero_test", lambda m: None, qos_for("/maglev/aero", "reader"))
        b.create_publisher(Float64, "/maglev/aero_test", qos_for("/clock", "lockstep"))
        report = []
        while not report or "no publisher" in report[0]:
            report = unmatched(a, [("/maglev/aero_test", sub)])
            rclpy.spin_once(a, timeout_sec=0.05)
        assert "incompatible QoS" in report[0] and "qos_writer offers BEST_EFFORT" in report[0]
        assert "requested RELIABLE" in report[0]
    finally:
        rclpy.try_shutdown()


# ---- 3. full ROS nodes ------------------------------------------------------------------------
#: the parameters rclpy declares on every node of its own
RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def test_every_node_serves_parameters_while_the_loop_runs(maglev_exe, tmp_path, probe):
    """With the loop at 1 kHz (recorder and monitor on), every node answers list/get/describe
    within 1 s and lists exactly its parameter table, read-only parameters are refused, a gain is
    taken and a gain outside its range refused; node names are unique; the loop runs on."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from maglev_controller.controller_params import PD
    from maglev_log.nodes.recorder_params import RECORDER
    from maglev_monitor.monitor_params import MONITOR
    from maglev_sim.aero_params import AERO
    from maglev_sim.plant_params import PLANT
    tables = {"maglev_plant": PLANT, "maglev_aero": AERO, "maglev_monitor": MONITOR,
              "maglev_recorder": RECORDER, **{f"maglev_pd_frame{j}": PD for j in range(1, 5)}}
    run, out = _start(maglev_exe, tmp_path, "params", _ramp(600.0, record=True))
    try:
        probe.spin_until(lambda: probe.clock and probe.clock[-1] > 0.5, run)
        names = ["maglev_plant", "maglev_aero", "maglev_monitor", "maglev_recorder"] + \
            [f"maglev_pd_frame{j}" for j in range(1, 5)]
        # node names reach the graph on their own discovery topic, which may trail the data
        probe.spin_until(lambda: set(names) <= set(probe.node.get_node_names()), run)
        graph = probe.node.get_node_names()
        assert all(graph.count(n) == 1 for n in names), graph     # unique, each once
        assert len(graph) == len(set(graph)), graph

        def call(future_fn):
            t0 = time.monotonic()
            fut = future_fn()
            probe.rclpy.spin_until_future_complete(probe.node, fut, timeout_sec=5.0)
            assert fut.done(), "no answer within 5 s"
            return fut.result(), time.monotonic() - t0

        clock_start = probe.clock[-1]
        for n in names:
            c = AsyncParameterClient(probe.node, f"/{n}")
            assert c.wait_for_services(timeout_sec=10.0), n
            res, dt = call(lambda: c.list_parameters())
            assert dt < 1.0 and res.result.names, (n, dt)
            # the node declares its table, nothing more and nothing less (beside rclpy's own)
            assert set(res.result.names) - RCLPY_PARAMETERS == set(tables[n].names), n
            res, dt = call(lambda: c.describe_parameters(list(res.result.names)))
            assert dt < 1.0, (n, dt)
            assert all(d.description for d in res.descriptors if d.name not in RCLPY_PARAMETERS), n
            _, dt = call(lambda: c.get_parameters(["use_sim_time"]))
            assert dt < 1.0, (n, dt)
        # the loop ran on while we asked (a stalled loop would time this out)
        probe.spin_until(lambda: probe.clock[-1] > clock_start + 0.1, run)
        c = AsyncParameterClient(probe.node, "/maglev_pd_frame2")
        d, _ = call(lambda: c.describe_parameters(["frame", "kp"]))
        frame, kp = d.descriptors
        assert frame.read_only and frame.integer_range[0].from_value == 1 and frame.integer_range[0].to_value == 4
        assert not kp.read_only
        r, _ = call(lambda: c.set_parameters([Parameter("frame", value=3)]))
        assert not r.results[0].successful
        r, _ = call(lambda: c.set_parameters([Parameter("kp", value=1700.0)]))
        assert r.results[0].successful
        r, _ = call(lambda: c.set_parameters([Parameter("kp", value=-100.0)]))
        assert not r.results[0].successful                       # outside the table's range
        g, _ = call(lambda: c.get_parameters(["kp"]))
        assert g.values[0].double_value == 1700.0
        p = AsyncParameterClient(probe.node, "/maglev_plant")
        g, _ = call(lambda: p.get_parameters(["control_rate_hz", "delay_samples"]))
        assert g.values[0].double_value == 1000.0 and g.values[1].integer_value == 0     # the owner
        d, _ = call(lambda: p.describe_parameters(["model", "ack_from"]))
        assert d.descriptors[0].read_only
        g, _ = call(lambda: p.get_parameters(["ack_from"]))
        assert list(g.values[0].string_array_value) == ["maglev_recorder", "maglev_monitor"]
    finally:
        run.send_signal(signal.SIGINT)
        code, _, err = _finish(run, 120)
    assert code == 130, err


# ---- 4. deterministic lock-step ---------------------------------------------------------------

@pytest.fixture()
def cpu_burner():
    """A process burning one core beside the run (killed at the end)."""
    p = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    yield p
    p.kill()
    p.wait()


@pytest.mark.parametrize("law,rtf,burn", [("pd", 1.0, False), ("pid", 0.0, True)],
                         ids=["pd-paced", "pid-unpaced-cpu-burner"])
def test_two_runs_are_bit_identical(maglev_exe, tmp_path, request, law, rtf, burn):
    """The issue's case (C_L 0.6, ramp from 400 km/h, nonlinear plant), run twice: identical
    plant_history.npz (the aero load takes effect at its stamp, not on arrival)."""
    if burn:
        request.getfixturevalue("cpu_burner")
    hist = []
    for i in (1, 2):
        run, out = _start(maglev_exe, tmp_path, f"{law}{i}", _ramp(2.0, law, rtf))
        code, stdout, err = _finish(run)
        assert code == 0, err
        s = json.loads(stdout)
        assert s["steps"] == 2000 and s["rejected_messages"] == {}
        hist.append(np.load(out / "plant_history.npz"))
    a, b = hist
    assert a["speed"][-1] > a["speed"][0]        # the ramp went on
    for k in ("t", "gaps", "gap_rates", "currents", "speed"):
        assert np.array_equal(a[k], b[k]), (k, np.max(np.abs(a[k] - b[k])))


def test_controllers_in_the_plant_process_change_nothing(maglev_exe, tmp_path):
    """``controller.process: with_plant`` (maglev run's default: the four frame nodes in the
    plant's process, ``maglev_bringup loop``) and ``own`` (their own process) run the same loop:
    bit-identical plant_history.npz (PID, unpaced), and both record every step."""
    from maglev_interfaces import contract
    hist, summaries = {}, {}
    for where in ("with_plant", "own"):
        sc = _ramp(2.0, "pid", 0.0, record=True)
        sc["controller"]["process"] = where
        run, out = _start(maglev_exe, tmp_path, where, sc)
        code, stdout, err = _finish(run)
        assert code == 0, err
        s = summaries[where] = json.loads(stdout)
        assert s["steps"] == 2000 and s["rejected_messages"] == {} and s["recording_complete"], s
        assert s["controller_process"] == where
        hist[where] = np.load(out / "plant_history.npz")
    # the process table: one process for plant and controllers, or two
    assert (tmp_path / "with_plant" / "plant.params.yaml").is_file()
    assert not (tmp_path / "with_plant" / "controllers.params.yaml").exists()
    assert (tmp_path / "own" / "controllers.params.yaml").is_file()
    a, b = hist["with_plant"], hist["own"]
    for k in ("t", "gaps", "gap_rates", "currents", "speed"):
        assert np.array_equal(a[k], b[k]), (k, np.max(np.abs(a[k] - b[k])))
    for j in range(1, 5):
        t = contract.voltage_topic(j)
        assert summaries["with_plant"]["recorded"][t] == summaries["own"]["recorded"][t] >= 2000, t


# ---- 5. lossless recording ---------------------------------------------------------------------

def test_sigstop_of_the_recorder_pauses_the_loop_and_loses_nothing(maglev_exe, tmp_path, probe):
    """The recorder stopped for 2 s: the plant runs at most ack_window_steps past the recorder's
    last acknowledgement, goes on when it resumes, and the log has every message."""
    run, out = _start(maglev_exe, tmp_path, "stop", _ramp(4.0, record=True))
    try:
        # this run's loop is past 1 s (its /clock) and its recorder has acknowledged 1 s
        probe.spin_until(lambda: probe.clock and probe.clock[-1] > 1.0
                         and probe.acks.get("maglev_recorder", 0) > 1.0, run)
        (pid,) = _pids(out, "maglev_recorder")
        os.kill(pid, signal.SIGSTOP)
        try:
            t_stop = time.monotonic()
            while time.monotonic() - t_stop < 2.0:
                probe.rclpy.spin_once(probe.node, timeout_sec=0.05)
            acked = probe.acks["maglev_recorder"]
            during = probe.clock[-1]
        finally:
            os.kill(pid, signal.SIGCONT)
        # paused: at most the window (ACK_WINDOW_STEPS at 1 kHz) past what the recorder had acknowledged
        from maglev_interfaces import contract
        assert during <= acked + contract.ACK_WINDOW_STEPS * 1e-3 + 1e-9, (acked, during)
        assert during < 3.9
    finally:
        code, stdout, err = _finish(run)
    assert code == 0, err
    s = json.loads(stdout)
    assert s["steps"] == 4000 and s["recording_complete"], s.get("recorded")
    assert s["recording_lost"] == {}
    for t in (contract.CLOCK, contract.GAPS, contract.CURRENTS):
        assert s["recorded"][t] == s["published"][t], t
    for j in range(1, 5):
        assert s["recorded"][contract.voltage_topic(j)] >= s["steps"], j
    # What held the loop: nearly always the acknowledgement window (the plant waits in it, counted
    # in ack_wait_s: 19 of 20 SIGSTOPs sampled beside a CPU burner). Once, in a fresh-clone run
    # beside a CPU burner, the clock stood still (the assertion above held) and nothing was lost,
    # but ack_wait_s was 0.04 s: the loop was held elsewhere, most likely in the transport (a
    # recorder stopped while its DDS thread holds its shared-memory port blocks the writers).
    # The outcome is what is asserted; the mechanism is reported.
    print(f"waited {s['ack_wait_s']:.2f} s for acknowledgements (first waits {s.get('ack_waits')})")


def test_killed_recorder_ends_the_run_with_an_error(maglev_exe, tmp_path, probe):
    """SIGKILL of the recorder: the run ends with an error naming it; the log reads to its last
    flushed chunk."""
    from maglev_log import mcap_log
    run, out = _start(maglev_exe, tmp_path, "kill", _ramp(600.0, record=True))
    try:
        probe.spin_until(lambda: probe.acks.get("maglev_recorder", 0) > 1.5, run)
        (pid,) = _pids(out, "maglev_recorder")
        os.kill(pid, signal.SIGKILL)
    finally:
        code, _, err = _finish(run)
    assert code == 2
    assert "recorder was killed by signal 9" in err and "last flushed chunk" in err
    r = mcap_log.LogReader(out / "recording")
    n = sum(1 for _ in r.messages(["/maglev/gaps"]))
    assert r.truncated and n > 0
