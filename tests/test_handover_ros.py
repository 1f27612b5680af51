"""A frame handed over mid-run (issue 23, part 3): our PD on frame 2 hands over to a controller
written against docs/interfaces.md (tests/outside_frame_controller.py, importing nothing from the
project) at a stated sim time, through the parameter and lifecycle services as ``ros2 param set``
and ``ros2 lifecycle set`` call them.

What is checked:
* the run goes on through the handover; the plant took frame 2 from one declared controller at
  every step and says when the driver changed (summary.json ``handovers``: t = 3.000 s exactly);
* with the same gains the outside controller computes the same law bit for bit: the gaps and
  currents of the whole run equal, bit for bit, those of a run without the handover;
* with other gains the monitor re-predicts from the new declaration: after the handover its
  predicted critical speed is the core's for the per-frame gains (to 0.1 km/h; the same solver);
* the plant takes no DDS copy of what its co-hosted controllers hand it (no subscription of
  frame 1's voltages), and subscribes to frame 2's once an outside node declares it;
* the outgoing node, deactivated by its lifecycle service after the handover, says so, and its
  window edge cannot be set to a time the frame has passed;
* two controllers declared for one step stop the run with a message naming both.
"""
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.model import Gains, LoopGains, load_vehicle_params
from maglev_sim.history import read_history

pytestmark = pytest.mark.ros

OUTSIDE = Path(__file__).resolve().parent / "outside_frame_controller.py"
T_SWAP = 3.0
OLD, NEW = "/maglev_pd_frame2", "/outside_frame2"


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def _scenario(tmp_path, name="s", duration=6.0):
    sc = {"duration_s": duration, "control_rate_hz": 1000, "plant": {"model": "nonlinear"},
          "speed": {"profile": "constant", "kmh": 400.0}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800, "kd": 200}, "disturbance": {"frame": 1, "dz_m": 1e-4},
          "record": True}
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(sc))
    return f


def _run(maglev_exe, f, out):
    return subprocess.Popen([maglev_exe, "run", str(f), "--out", str(out), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(p, ok=True):
    stdout, stderr = p.communicate(timeout=300)
    if ok:
        assert p.returncode == 0, stderr + stdout
        return json.loads(stdout)
    return p.returncode, stdout, stderr


def _outside(kp, kd, log):
    return subprocess.Popen([sys.executable, str(OUTSIDE), "2", str(T_SWAP), str(kp), str(kd), NEW[1:]],
                            stdout=open(log, "w"), stderr=subprocess.STDOUT, text=True)


class _Services:
    """The services ``ros2 param set`` and ``ros2 lifecycle set|get`` call."""

    def __init__(self):
        import rclpy
        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node("handover_tester")

    def _call(self, srv, name, req, timeout_s=30.0):
        cli = self.node.create_client(srv, name)
        assert cli.wait_for_service(timeout_sec=timeout_s), f"no service {name}"
        fut = cli.call_async(req)
        self.rclpy.spin_until_future_complete(self.node, fut, timeout_sec=timeout_s)
        assert fut.done(), f"{name}: no answer"
        return fut.result()

    def set_double(self, node, name, value):
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        r = self._call(SetParameters, f"{node}/set_parameters",
                       SetParameters.Request(parameters=[Parameter(name=name, value=v)]))
        return r.results[0]

    def lifecycle(self, node, transition: str):
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        t = Transition(id=getattr(Transition, f"TRANSITION_{transition.upper()}"))
        return self._call(ChangeState, f"{node}/change_state", ChangeState.Request(transition=t)).success

    def state(self, node) -> str:
        from lifecycle_msgs.srv import GetState
        return self._call(GetState, f"{node}/get_state", GetState.Request()).current_state.label

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def _end(p):
    """Stop a helper process: SIGTERM, then SIGKILL if it has not gone in 10 s (a loaded host)."""
    p.terminate()
    try:
        p.wait(10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(10)


def _wait_line(log: Path, prefix: str, proc, timeout_s=120.0) -> str:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        for line in log.read_text().splitlines():
            if line.startswith(prefix):
                return line
        assert proc.poll() is None, log.read_text()
        time.sleep(0.05)
    raise AssertionError(f"{log.name}: no line {prefix!r} within {timeout_s} s: {log.read_text()}")


def _readers(srv, topic) -> set:
    """The node names subscribed to ``topic``, as the graph (``ros2 topic info -v``) lists them."""
    return {i.node_name for i in srv.node.get_subscriptions_info_by_topic(topic)}


def _spin_graph_until(srv, proc, cond, limit_s=60.0):
    """Until ``cond()`` holds of the graph; fails if ``proc`` ended first (limit_s: a safety net)."""
    t0 = time.monotonic()
    while not cond():
        assert proc.poll() is None, "the run ended first"
        assert time.monotonic() - t0 < limit_s, "the graph never showed it"
        srv.rclpy.spin_once(srv.node, timeout_sec=0.05)


def _swap_run(maglev_exe, tmp_path, name, kp, kd):
    """A run in which frame 2 goes from our PD to the outside controller at T_SWAP: the outside
    one declares [T_SWAP, no end) from its start, ours is given active_until_s T_SWAP through its
    parameter service, and is deactivated through its lifecycle service once the outside one has
    answered."""
    log = tmp_path / f"{name}_outside.log"
    ext = _outside(kp, kd, log)
    srv = _Services()
    run = None
    try:
        run = _run(maglev_exe, _scenario(tmp_path, name), tmp_path / name)
        r = srv.set_double(OLD, "active_until_s", T_SWAP)
        assert r.successful, r.reason
        assert srv.state(OLD) == "active"
        first = int(_wait_line(log, "first t_ns=", ext).split("=")[1])
        assert first == int(T_SWAP * 1e9)
        # the plant takes the answers of its co-hosted controllers by hand, with no DDS copy:
        # frame 1 (only ours declared it) has no subscription of the plant's; frame 2, declared
        # by the outside controller too, has one again (its answers come over DDS)
        _spin_graph_until(srv, run, lambda: "maglev_plant_io" in _readers(srv, "/maglev/frame2/voltage"))
        frame1 = _readers(srv, "/maglev/frame1/voltage")
        assert frame1 == {"maglev_recorder_io"}, frame1          # the recorder's data path only
        assert srv.lifecycle(OLD, "deactivate")
        assert srv.state(OLD) == "inactive"
        late = srv.set_double(OLD, "active_until_s", 1.0)        # a time the frame has passed
        assert not late.successful and "not ahead of the run" in late.reason
        s = _finish(run)
    finally:
        if run is not None and run.poll() is None:
            run.kill()
        srv.close()
        _end(ext)
    return s


def _arrays(out):
    arrays, _ = read_history(out / "plant_history.npz")
    return arrays


def test_a_handover_to_the_same_law_is_bit_identical(maglev_exe, tmp_path):
    base = _finish(_run(maglev_exe, _scenario(tmp_path, "base"), tmp_path / "base"))
    s = _swap_run(maglev_exe, tmp_path, "swap", 1800.0, 200.0)
    assert s["steps"] == base["steps"] == 6000
    assert s["handovers"] == [{"t_s": pytest.approx(T_SWAP, abs=1e-12), "slot": "frame2", "from": OLD, "to": NEW}]
    assert s["frame_drivers"]["frame2"] == NEW and s["frame_drivers"]["frame1"] == "/maglev_pd_frame1"
    a, b = _arrays(tmp_path / "base"), _arrays(tmp_path / "swap")
    for key in ("t", "gaps", "currents"):
        assert np.array_equal(a[key], b[key]), key                  # bit for bit
    assert s["recording_complete"] and not s["rejected_messages"]
    mon = s["monitor"]
    assert mon["frame_drivers"]["frame2"] == NEW
    assert [h["t_s"] for h in mon["handovers"]] == [pytest.approx(T_SWAP, abs=1e-3)]


def test_the_monitor_re_predicts_from_the_new_declaration(maglev_exe, tmp_path):
    s = _swap_run(maglev_exe, tmp_path, "swap", 1500.0, 180.0)
    P = load_vehicle_params()
    expect = CriticalSpeedSolver(P).critical_speed(
        0.6, 0.0, LoopGains.per_frame([Gains(1800, 200), Gains(1500, 180), Gains(1800, 200), Gains(1800, 200)]),
        1000).critical_speed_kmh
    before = s["predicted_critical_speed_kmh"]          # the runner's: the scenario's gains
    assert abs(expect - before) > 1.0                   # the handover changes the prediction
    assert s["monitor"]["predicted_critical_speed_kmh"] == pytest.approx(expect, abs=0.1)
    assert s["steps"] == 6000 and s["handovers"][0]["to"] == NEW


def test_two_controllers_for_one_step_stop_the_run(maglev_exe, tmp_path):
    """The outside controller declares frame 2 from T_SWAP while ours keeps no end: at T_SWAP
    two controllers cover the step; the plant waits its voltage timeout for the declarations to
    settle, then stops naming both."""
    f = _scenario(tmp_path, "two", duration=4.0)
    sc = yaml.safe_load(f.read_text())
    sc["plant"]["voltage_timeout_s"] = 2.0
    f.write_text(yaml.safe_dump(sc))
    log = tmp_path / "two_outside.log"
    ext = _outside(1800.0, 200.0, log)
    try:
        code, stdout, stderr = _finish(_run(maglev_exe, f, tmp_path / "two"), ok=False)
    finally:
        _end(ext)
    s = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert code != 0
    msg = json.dumps(s) + stderr + (tmp_path / "two" / "plant.log").read_text()
    assert "2 controllers declare t = 3.000000 s" in msg and OLD in msg and NEW in msg, msg
    assert s["steps"] == 3000


def test_one_frame_left_to_your_own_controller(maglev_exe, tmp_path):
    """controller.external_frames [2]: maglev run starts maglev_pd for frames 1, 3, 4 only; the
    outside controller drives frame 2 from t = 0; the monitor predicts from its declaration."""
    f = _scenario(tmp_path, "ext", duration=3.0)
    sc = yaml.safe_load(f.read_text())
    sc["controller"]["external_frames"] = [2]
    f.write_text(yaml.safe_dump(sc))
    log = tmp_path / "ext_outside.log"
    ext = subprocess.Popen([sys.executable, str(OUTSIDE), "2", "0.0", "1800", "200", NEW[1:]],
                           stdout=open(log, "w"), stderr=subprocess.STDOUT, text=True)
    try:
        s = _finish(_run(maglev_exe, f, tmp_path / "ext"))
    finally:
        _end(ext)
    assert s["steps"] == 3000 and s["observed"]["verdict"] == "stable"
    assert s["frame_drivers"] == {"frame1": "/maglev_pd_frame1", "frame2": NEW, "frame3": "/maglev_pd_frame3",
                                  "frame4": "/maglev_pd_frame4"}
    assert s["handovers"] == []
    assert "maglev_pd_frame2" not in (tmp_path / "ext" / "commands.json").read_text()
    assert s["predicted_critical_speed_kmh"] is None         # the runner does not know frame 2's law
    assert s["monitor"]["frame_drivers"]["frame2"] == NEW
    assert s["monitor"]["predicted_critical_speed_kmh"] == pytest.approx(468.3, abs=0.1)   # ERRATA 1 kHz


def test_a_standby_controller_follows_its_lifecycle(install_dir):
    """``pd`` with autostart false waits unconfigured; configure, activate, deactivate, cleanup
    through its lifecycle services (as ``ros2 lifecycle set`` calls them) move it, and its
    declaration says the state each time."""
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String
    exe = install_dir / "maglev_controller" / "lib" / "maglev_controller" / "pd"
    p = subprocess.Popen([str(exe), "--ros-args", "-r", "__node:=standby_pd", "-p", "frame:=3",
                          "-p", "autostart:=false"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    srv = _Services()
    seen = []
    srv.node.create_subscription(String, "/maglev/frame3/gains", lambda m: seen.append(json.loads(m.data)),
                                 QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def declared_state():
        n = len(seen)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10 and len(seen) == n:
            srv.rclpy.spin_once(srv.node, timeout_sec=0.1)
        return seen[-1]["state"]
    try:
        assert srv.state("/standby_pd") == "unconfigured"
        t0 = time.monotonic()
        while not seen and time.monotonic() - t0 < 10:
            srv.rclpy.spin_once(srv.node, timeout_sec=0.1)
        assert seen and seen[-1]["state"] == "inactive" and seen[-1]["node"] == "/standby_pd"
        assert srv.lifecycle("/standby_pd", "configure") and srv.state("/standby_pd") == "inactive"
        assert srv.lifecycle("/standby_pd", "activate") and srv.state("/standby_pd") == "active"
        assert declared_state() == "active"
        assert not srv.lifecycle("/standby_pd", "configure")       # not a transition of ACTIVE
        assert srv.lifecycle("/standby_pd", "deactivate") and declared_state() == "inactive"
        assert srv.lifecycle("/standby_pd", "cleanup") and srv.state("/standby_pd") == "unconfigured"
    finally:
        srv.close()
        p.terminate()
        p.wait(10)
