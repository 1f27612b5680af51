"""The closed loop over ROS 2: plant, aero and controller nodes as processes (maglev run).

The ROS loop is a sampled-data loop at the scenario's control rate, so its boundary is the
sampled critical speed v*_T of the core (ERRATA "Beyond the paper"), checked at 0.97 and
1.03 v*_T with the nonlinear plant.
"""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import yaml

from maglev_core import CriticalSpeedSolver, Gains, load_vehicle_params, operating_point

pytestmark = pytest.mark.ros

DURATION = 10.0


@pytest.fixture(scope="module")
def params():
    return load_vehicle_params()


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def run(maglev_exe, tmp_path, scenario: dict, name="s", check=True, timeout=300):
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(scenario))
    out = tmp_path / name
    p = subprocess.run([maglev_exe, "run", str(f), "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=timeout)
    if check:
        assert p.returncode == 0, p.stderr + p.stdout
        return json.loads(p.stdout), out
    return p, out


def scenario(kmh, cl, kp, kd, model="nonlinear", duration=DURATION, **extra):
    s = {"duration_s": duration, "control_rate_hz": 1000, "plant": {"model": model},
         "speed": {"profile": "constant", "kmh": float(kmh)}, "aero": {"cl": cl, "cth": 0.0},
         "controller": {"type": "pd", "kp": kp, "kd": kd}, "disturbance": {"frame": 1, "dz_m": 1e-4}}
    s.update(extra)
    return s


@pytest.mark.parametrize("case,cl,kp,kd,v_T,mode", [
    ("dynamic: C_L 0.6, kp 1800, kd 200 (ERRATA 1 kHz: 468.3)", 0.6, 1800, 200, 468.3, "dynamic_instability"),
    ("static: C_L -0.6, kp 1400, kd 160 (Table 1 / ERRATA: 757.0)", -0.6, 1400, 160, 757.0, "static_instability"),
])
def test_nonlinear_loop_over_ros_sampled_boundary(params, maglev_exe, tmp_path, case, cl, kp, kd, v_T, mode):
    r = CriticalSpeedSolver(params).critical_speed(cl, 0.0, Gains(kp, kd), 1000)
    assert r.critical_speed_kmh == pytest.approx(v_T, rel=1e-3)
    lo, _ = run(maglev_exe, tmp_path, scenario(0.97 * v_T, cl, kp, kd), "lo")
    hi, _ = run(maglev_exe, tmp_path, scenario(1.03 * v_T, cl, kp, kd), "hi")
    assert lo["observed"]["verdict"] == "stable", lo["observed"]
    assert hi["observed"]["verdict"] == mode, hi["observed"]
    for s in (lo, hi):
        assert s["steps"] == int(DURATION * 1000)
        assert s["predicted_critical_speed_kmh"] == pytest.approx(v_T, rel=1e-3)
        assert s["predicted_mode"] == mode
        assert s["predicted_continuous_critical_speed_kmh"] >= s["predicted_critical_speed_kmh"] - 0.5
        assert s["rejected_messages"] == {}
        assert s["real_time_factor"] > 0


def test_linear_plant_growth_matches_sampled_eigenvalue(params, maglev_exe, tmp_path):
    """Linear plant (exactly Eq. 15) above v*_T: growth and frequency within 10 % of the
    critical eigenvalue of the 1 kHz sampled loop."""
    v = 1.03 * 468.3
    s, _ = run(maglev_exe, tmp_path, scenario(v, 0.6, 1800, 200, model="linear"), "lin")
    ev = operating_point(params, v, 0.6, 0.0, Gains(1800, 200), 1000).critical
    obs = s["observed"]
    assert obs["verdict"] == "dynamic_instability"
    assert obs["growth_rate_per_s"] == pytest.approx(ev.growth_rate, rel=0.10)
    assert obs["frequency_hz"] == pytest.approx(ev.frequency_hz, rel=0.10)


EXTERNAL_CONTROLLER = textwrap.dedent('''
    # A controller written against the topic contract only: no import of the maglev packages.
    import math, sys
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, DurabilityPolicy
    from sensor_msgs.msg import JointState
    from geometry_msgs.msg import WrenchStamped

    KP, KD, R, DELTA0 = 1800.0, 200.0, 0.61, 0.010
    MU0, AREA, TURNS = 4e-7 * math.pi, 0.311, 290.0
    WEIGHT = 39000 * 9.8 / 16 + 3000 * 9.8 / 4          # per magnet at rest, N
    BAD = sys.argv[1] == "bad"
    DEFAULT_QOS = sys.argv[1] == "default"

    rclpy.init()
    node = rclpy.create_node("outside_controller")
    # sensor-data QoS (BEST_EFFORT) for the lock-step streams, voltages published best effort;
    # "default": written the way every ROS tutorial writes it, depth 10 (RELIABLE) both ways
    qos = 10 if DEFAULT_QOS else QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                                            history=HistoryPolicy.KEEP_LAST)
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pubs = {j: node.create_publisher(JointState, f"/maglev/frame{j}/voltage", qos) for j in range(1, 5)}
    state = {"lift": 0.0, "n": 0, "last": None}

    def on_aero(m):
        state["lift"] = m.wrench.force.z

    def on_gaps(m):
        force = WEIGHT - state["lift"] / 16                  # Eq. 13 with lift only
        i0 = 2 * DELTA0 / TURNS * math.sqrt(force / (MU0 * AREA))
        idx = {n: i for i, n in enumerate(m.name)}
        stamp = (m.header.stamp.sec, m.header.stamp.nanosec)
        first = stamp != state["last"]      # a step said again (a stall) is answered, not spoilt
        if first:
            state["n"] += 1                  # steps, not messages: n = k + 1
            state["last"] = stamp
        for j in range(1, 5):
            names = [f"f{j}m{k}" for k in range(1, 5)]
            v = [R * i0 + KP * (m.position[idx[n]] - DELTA0) + KD * m.velocity[idx[n]] for n in names]
            if BAD and first and state["n"] in (5, 6, 7, 8) and j == 2:
                junk = JointState(name=names, effort=v)
                junk.header.stamp.sec = m.header.stamp.sec       # a copy: m's stamp stays intact
                junk.header.stamp.nanosec = m.header.stamp.nanosec
                junk.header.frame_id = m.header.frame_id          # this run's (a bad message of it)
                if state["n"] == 5:
                    junk.effort = [float("nan")] * 4
                elif state["n"] == 6:
                    junk.effort = v[:3]
                    junk.name = names[:3]
                elif state["n"] == 7:
                    junk.name = ["f2m1", "f2m2", "f2m3", "bogus"]
                else:
                    # a stale stamp: 1 ns before this step's, so never the stamp of a step the
                    # plant said twice (a late second answer to one is not an error)
                    ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec - 1
                    junk.header.stamp.sec, junk.header.stamp.nanosec = divmod(ns, 10**9)
                pubs[j].publish(junk)
            out = JointState(name=names, effort=v)
            out.header = m.header          # the gaps' header: its stamp and the run identity
            pubs[j].publish(out)

    node.create_subscription(WrenchStamped, "/maglev/aero", on_aero, latched)
    node.create_subscription(JointState, "/maglev/gaps", on_gaps, qos)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):
        pass
''')


def _start_external(tmp_path, mode):
    f = tmp_path / "outside_controller.py"
    f.write_text(EXTERNAL_CONTROLLER)
    return subprocess.Popen([sys.executable, str(f), mode], env=dict(os.environ),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _stop(p):
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()


@pytest.mark.parametrize("qos", ["good", "default"], ids=["sensor-data-qos", "default-qos"])
def test_external_controller_closes_the_loop(maglev_exe, tmp_path, qos):
    """controller.type external: maglev run starts no controllers; one written here closes the loop,
    with sensor-data QoS (voltages best effort) and with default QoS (REP 2003: the plant
    publishes reliable, so a default reliable subscription matches)."""
    ext = _start_external(tmp_path, qos)
    try:
        s, out = run(maglev_exe, tmp_path,
                     scenario(400.0, 0.6, 1800, 200, duration=3.0, controller={"type": "external"}), "ext")
    finally:
        _stop(ext)
    assert s["steps"] == 3000 and s["controller"] == "external"
    assert s["observed"]["verdict"] == "stable"
    assert not any(f.startswith("controller") for f in json.loads((out / "commands.json").read_text()))


def test_malformed_voltages_are_rejected_counted_and_survived(maglev_exe, tmp_path):
    """NaN, wrong length, unknown name and stale stamp: rejected, counted, the run goes on."""
    ext = _start_external(tmp_path, "bad")
    try:
        s, out = run(maglev_exe, tmp_path,
                     scenario(400.0, 0.6, 1800, 200, duration=2.0, controller={"type": "external"}), "bad")
    finally:
        _stop(ext)
    rej = s["rejected_messages"]["/maglev/frame2/voltage"]
    assert rej["non-finite value in effort"] == 1
    assert rej["wrong length"] == 1
    assert rej["unknown name 'bogus'"] == 1
    assert rej["stale stamp"] == 1
    assert s["steps"] == 2000 and s["observed"]["verdict"] == "stable"
    assert "rejected message on /maglev/frame2/voltage" in (out / "plant.log").read_text()


def test_silent_controller_ends_with_clear_error(maglev_exe, tmp_path):
    """A scenario whose controllers never appear fails with an error naming the topics."""
    sc = scenario(400.0, 0.6, 1800, 200, duration=1.0, controller={"type": "external"},
                  plant={"model": "nonlinear", "startup_timeout_s": 3.0})
    p, out = run(maglev_exe, tmp_path, sc, "silent", check=False, timeout=120)
    assert p.returncode == 2
    assert "startup timed out after 3 s" in p.stderr and "/maglev/frame1/voltage" in p.stderr
    # the user's domain and discovery range are named: a controller in another domain never meets it
    assert f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}" in p.stderr
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE=" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_malformed_scenario_names_the_key(maglev_exe, tmp_path):
    sc = scenario(400.0, 0.6, 1800, 200)
    sc["speed"] = {"profile": "ramp", "from_kmh": 1, "to_kmh": 2, "rate_kmh_per_s": "fast"}
    p, _ = run(maglev_exe, tmp_path, sc, "malformed", check=False)
    assert p.returncode == 2
    assert "speed.rate_kmh_per_s: expected a number, got 'fast'" in p.stderr


def _node_processes(out_dir):
    """Node processes started for this run (their --params-file lies in out_dir)."""
    ps = subprocess.run(["ps", "-eww", "-o", "pid,args"], capture_output=True, text=True).stdout
    return [line for line in ps.splitlines() if str(out_dir) in line and "--ros-args" in line]


def test_ctrl_c_stops_everything(maglev_exe, tmp_path):
    f = tmp_path / "long.yaml"
    f.write_text(yaml.safe_dump(scenario(400.0, 0.6, 1800, 200, duration=600.0)))
    out = tmp_path / "long"
    p = subprocess.Popen([maglev_exe, "run", str(f), "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 90
        log = out / "plant.log"
        while time.time() < deadline and not (log.exists() and "loop closed" in log.read_text()):
            time.sleep(0.2)
        # aero, monitor, and the plant with the controllers (5 nodes, one process: maglev run's
        # default controller.process: with_plant)
        assert len(_node_processes(out)) == len(json.loads((out / "commands.json").read_text())) == 3
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, stderr
    time.sleep(0.5)
    assert _node_processes(out) == []
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["steps"] > 0


@pytest.mark.parametrize("exe", [("maglev_controller", "pd"), ("maglev_controller", "pid"),
                                 ("maglev_controller", "controllers"),
                                 ("maglev_sim", "aero"), ("maglev_sim", "plant"),
                                 ("maglev_bringup", "loop"), ("maglev_monitor", "monitor")])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, "SIGINT burst"])
def test_nodes_exit_on_signal(install_dir, exe, sig):
    """Each node ends promptly on SIGINT/SIGTERM (no busy loop left behind), once it is up
    (its node is in the graph and its parameter service answers). "SIGINT burst": SIGINT again
    and again, 5 ms apart, until the process has ended, as a terminal's Ctrl-C (to the whole
    process group) followed by ``ros2 launch``'s own SIGINT does: the node still shuts down
    cleanly (status 0, no traceback), however often it is interrupted."""
    import rclpy
    from rclpy.parameter_client import AsyncParameterClient
    pkg, name = exe
    node_name = {"pd": "maglev_pd", "pid": "maglev_pid", "controllers": "maglev_pd_frame4",
                 "aero": "maglev_aero", "plant": "maglev_plant", "loop": "maglev_pd_frame3",
                 "monitor": "maglev_monitor"}[name]
    path = install_dir / pkg / "lib" / pkg / name
    p = subprocess.Popen([str(path), "--ros-args", "-p", "startup_timeout_s:=100.0"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    probe = rclpy.create_node("signal_probe")
    try:
        client = AsyncParameterClient(probe, f"/{node_name}")
        assert client.wait_for_services(timeout_sec=60.0), f"{node_name} never came up"
        for _ in range(3):
            # a reply sent before the service's reply path has matched this client is lost (the
            # client sees the request path only): ask again, as any client would
            fut = client.list_parameters()
            rclpy.spin_until_future_complete(probe, fut, timeout_sec=10.0)
            if fut.done() or p.poll() is not None:
                break
        # (the node's stderr is read only once it has ended: reading a live one blocks)
        assert p.poll() is None, p.communicate()[1]
        assert fut.done(), f"{node_name} did not answer list_parameters in 3 tries"
        if sig == "SIGINT burst":
            for _ in range(1000):                 # at most 5 s of it
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=0.005)
                    break
                except subprocess.TimeoutExpired:
                    pass
        else:
            p.send_signal(sig)
        p.wait(timeout=5)
    finally:
        probe.destroy_node()
        rclpy.try_shutdown()
        if p.poll() is None:
            p.kill()
            p.wait()
            pytest.fail(f"{name} did not exit within 5 s of {sig!r}")
    err = p.stderr.read()
    assert "Traceback" not in err and "terminate called" not in err, err
    assert p.returncode == 0, (p.returncode, err)


def test_controller_gains_at_runtime(install_dir):
    """kp set at runtime is taken and re-declared on /maglev/frame1/gains; NaN, a negative gain and
    text are refused; an integer (``ros2 param set ... kp 1500``) and a number as text (``kp
    1.5e3``, which the CLI's YAML 1.1 sends as a string) are the same double."""
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    path = install_dir / "maglev_controller" / "lib" / "maglev_controller" / "pd"
    p = subprocess.Popen([str(path), "--ros-args", "-r", "__node:=maglev_pd_frame1", "-p", "frame:=1"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node("gain_tester")
    try:
        cli = node.create_client(SetParameters, "/maglev_pd_frame1/set_parameters")
        assert cli.wait_for_service(timeout_sec=20.0)
        declared = []
        node.create_subscription(String, "/maglev/frame1/gains", lambda m: declared.append(json.loads(m.data)),
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

        def set_param(name, value):
            v = ParameterValue()
            if isinstance(value, str):
                v.type, v.string_value = ParameterType.PARAMETER_STRING, value
            elif isinstance(value, int):
                v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
            else:
                v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
            fut = cli.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=v)]))
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
            return fut.result().results[0]

        ok = set_param("kp", 1500.0)
        assert ok.successful
        nan = set_param("kd", float("nan"))
        assert not nan.successful and "kd" in nan.reason      # refused by the table's range
        negative = set_param("kp", -100.0)
        assert not negative.successful and "kp" in negative.reason
        text = set_param("kp", "fast")
        assert not text.successful
        assert set_param("kd", 210).successful and set_param("kd", "2.0e2").successful
        assert not set_param("kd", -5).successful              # an integer, still in the range
        t0 = time.time()
        while time.time() - t0 < 10 and not any(d.get("kp") == 1500.0 for d in declared):
            rclpy.spin_once(node, timeout_sec=0.1)
        assert any(d["kp"] == 1500.0 and d["kd"] == 200.0 and d["law"] == "pd" for d in declared)
        while time.time() - t0 < 10 and not any(d.get("kd") == 210.0 for d in declared):
            rclpy.spin_once(node, timeout_sec=0.1)
        assert any(d["kd"] == 210.0 for d in declared)              # the integer, as a double
    finally:
        node.destroy_node()
        rclpy.shutdown()
        p.send_signal(signal.SIGINT)
        p.wait(timeout=10)


def test_a_diverged_state_is_an_error_with_valid_json(maglev_exe, tmp_path):
    """Issue 26 case 16: a loop that diverges (the linear plant, kp = 1e7, kd = 0: a sampled-loop
    pole far outside the unit circle) stops when the state is no longer finite: the plant exits 4,
    maglev run 2 naming it, and summary.json is valid JSON (no bare NaN)."""
    sc = scenario(400.0, 0.6, 1.0e7, 0.0, model="linear", duration=5.0)
    sc["plant"]["stop_on_lock_s"] = None          # never stop at the stop: the linear state grows on
    p, out = run(maglev_exe, tmp_path, sc, "div", check=False)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "diverged" in p.stderr, p.stderr

    def no_nan(x):
        raise AssertionError(f"not JSON: {x}")
    s = json.loads((out / "summary.json").read_text(), parse_constant=no_nan)
    assert s["plant_exit_code"] == 4 and s["plant_status"] == "stopped: state diverged", s
    assert 0 < s["steps"] < 5000


def test_a_topic_remap_applies_to_every_topic_of_a_node(install_dir, tmp_path):
    """``--ros-args -r /maglev/gaps:=/sensors/gaps`` remaps a controller's subscription of the
    gaps as well as its publishers (the subscriptions live on its ``_io`` companion, which takes
    the process's topic remaps but not its name remap); and the plant's start-up timeout names
    the topics as remapped."""
    import rclpy
    path = install_dir / "maglev_controller" / "lib" / "maglev_controller" / "pd"
    p = subprocess.Popen([str(path), "--ros-args", "-r", "__node:=maglev_pd_frame1", "-p", "frame:=1",
                          "-r", "/maglev/gaps:=/sensors/gaps"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    probe = rclpy.create_node("remap_probe")
    try:
        subs = []
        for _ in range(200):                      # until discovery shows it (at most 20 s)
            subs = [i.node_name for i in probe.get_subscriptions_info_by_topic("/sensors/gaps")]
            if (subs and "_NODE_NAME_UNKNOWN_" not in subs) or p.poll() is not None:
                break                             # (a name comes a little after its endpoint)
            rclpy.spin_once(probe, timeout_sec=0.1)
        assert subs == ["maglev_pd_frame1_io"], (subs, p.poll())
        assert not probe.get_subscriptions_info_by_topic("/maglev/gaps")
        names = probe.get_node_names()
        assert names.count("maglev_pd_frame1") == 1 and names.count("maglev_pd_frame1_io") == 1
    finally:
        probe.destroy_node()
        rclpy.try_shutdown()
        p.send_signal(signal.SIGINT)
        p.wait(timeout=10)
    plant = install_dir / "maglev_sim" / "lib" / "maglev_sim" / "plant"
    r = subprocess.run([str(plant), "--ros-args", "-p", "startup_timeout_s:=1.0",
                        "-r", "/maglev/frame2/voltage:=/x/frame2/voltage"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "/x/frame2/voltage," in r.stderr, r.stderr
    assert "/maglev/frame1/voltage," in r.stderr and "/maglev/frame2/voltage," not in r.stderr
