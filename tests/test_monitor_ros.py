"""The monitor node in the running system: speed ramps at 1 kHz through each failure mode;
`maglev run` fills failure_mode and failure_speed_kmh from it."""
import json
import subprocess

import pytest
import yaml

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def _run(maglev_exe, tmp_path, name, sc):
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(sc))
    p = subprocess.run([maglev_exe, "run", str(f), "--out", str(tmp_path / name), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.mark.parametrize("case,cl,cth,kp,kd,v0,v1,mode,v_pred", [
    ("dynamic: C_L 0.6, kp 1800, kd 200 (ERRATA 1 kHz: 468.3)", 0.6, 0.0, 1800, 200, 455, 485,
     "dynamic_instability", 468.3),
    ("static: C_L -0.6, kp 1400, kd 160 (Table 1: 757.0)", -0.6, 0.0, 1400, 160, 745, 775,
     "static_instability", 757.0),
    ("magnet lock: C_theta 1.2, kp 1800, kd 260 (ERRATA: 902.5)", 0.0, 1.2, 1800, 260, 890, 960,
     "magnet_lock", 902.5),
])
def test_monitor_flags_failure_on_ramp(maglev_exe, tmp_path, case, cl, cth, kp, kd, v0, v1, mode, v_pred):
    rate = 5.0
    sc = {"duration_s": (v1 - v0) / rate, "plant": {"model": "nonlinear", "stop_on_lock_s": 0.5},
          "speed": {"profile": "ramp", "from_kmh": v0, "to_kmh": v1, "rate_kmh_per_s": rate},
          "aero": {"cl": cl, "cth": cth}, "controller": {"type": "pd", "kp": kp, "kd": kd}}
    s = _run(maglev_exe, tmp_path, "ramp", sc)
    assert s["failure_mode"] == mode, (case, s["monitor"]["message"])
    assert s["failure_speed_kmh"] == pytest.approx(v_pred, rel=0.01), case
    assert s["predicted_mode"] == mode
    m = s["monitor"]
    # it follows the 1 kHz gaps (the keep-up figure of the default run is in bench_monitor.py;
    # here the plant's contact substeps near the stop can starve it for a moment at the end)
    assert m["gaps_received"] > 0.8 * s["steps"]
    assert m["gains"] == {"kp": kp, "kd": kd, "ki": 0.0}   # learned from the declarations
    if mode == "magnet_lock":
        # the nonlinear plant shows the lock physically: a gap at the mechanical stop
        assert s["observed"]["verdict"] == "magnet_lock"
        assert s["observed"]["onset_speed_kmh"] > v_pred
        assert s["plant_status"] == "stopped: magnet lock"
        assert s["plant_exit_code"] == 6      # the plant says so in its status; maglev run exits 0


def test_runtime_gain_change_moves_prediction(install_dir):
    """kp/kd set on a running controller: its latched declaration changes and the monitor's
    predicted critical speed moves at once (1 kHz sampled: 468.3 -> 592.3 km/h, ERRATA)."""
    import signal
    import time

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import TwistStamped

    from maglev_core import aero_load, load_vehicle_params

    ctl = subprocess.Popen([str(install_dir / "maglev_controller" / "lib" / "maglev_controller" / "pd"),
                            "--ros-args", "-r", "__node:=maglev_pd_frame1", "-p", "frame:=1"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    mon = subprocess.Popen([str(install_dir / "maglev_monitor" / "lib" / "maglev_monitor" / "monitor"),
                            "--ros-args", "-p", "diagnostics_period_s:=0.1"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node("monitor_tester")
    try:
        p = load_vehicle_params()
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pa = node.create_publisher(WrenchStamped, "/maglev/aero", latched)
        ps = node.create_publisher(TwistStamped, "/maglev/speed", latched)
        # what the plant declares: the loop runs at 1 kHz with no delay, the installed vehicle
        from std_msgs.msg import String
        pl = node.create_publisher(String, "/maglev/loop", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pl.publish(String(data=json.dumps({"control_rate_hz": 1000.0, "delay_samples": 0, "vehicle_file": "",
                                           "model": "nonlinear", "node": "/monitor_tester"})))
        load = aero_load(p, 400 / 3.6, 0.6, 0.0)
        w = WrenchStamped()
        w.wrench.force.z = load.lift
        pa.publish(w)
        sp = TwistStamped()
        sp.twist.linear.x = 400 / 3.6
        ps.publish(sp)
        pred = []

        rejected_gains = []

        def on_diag(arr):
            for s in arr.status:
                if s.name == "maglev stability monitor":
                    vals = {kv.key: kv.value for kv in s.values}
                    if vals.get("predicted_critical_speed_kmh") not in (None, "None"):
                        pred.append(float(vals["predicted_critical_speed_kmh"]))
                    if "rejected /maglev/frame2/gains gain out of range" in vals:
                        rejected_gains.append(int(vals["rejected /maglev/frame2/gains gain out of range"]))

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)

        def wait_for(cond, timeout=30.0):
            t0 = time.time()
            while time.time() - t0 < timeout and not cond():
                rclpy.spin_once(node, timeout_sec=0.05)
            return cond()

        assert wait_for(lambda: pred and abs(pred[-1] - 468.3) < 0.5), pred[-3:]
        cli = node.create_client(SetParameters, "/maglev_pd_frame1/set_parameters")
        assert cli.wait_for_service(timeout_sec=20.0)
        req = SetParameters.Request(parameters=[
            Parameter(name="kp", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1400.0)),
            Parameter(name="kd", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=160.0))])
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        assert all(r.successful for r in fut.result().results)
        t_set = time.time()
        assert wait_for(lambda: pred and abs(pred[-1] - 592.3) < 0.5, timeout=10.0), pred[-3:]
        assert time.time() - t_set < 3.0
        # issue 26 case 4: a declaration {kp: 1e308, kd: -1e308} of this run (run "", the loop's)
        # on frame 2 is rejected and counted; the monitor keeps running and predicting the loop
        pg = node.create_publisher(String, "/maglev/frame2/gains", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pg.publish(String(data=json.dumps({"frame": 2, "law": "pd", "kp": 1e308, "kd": -1e308, "run": ""})))
        assert wait_for(lambda: rejected_gains and rejected_gains[-1] >= 1, timeout=10.0), rejected_gains
        n = len(pred)
        assert wait_for(lambda: len(pred) > n, timeout=10.0) and abs(pred[-1] - 592.3) < 0.5, pred[-3:]
        assert mon.poll() is None
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for proc in (ctl, mon):
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=10)
