"""use_sim_time (issue 23, part 4): what a user's node schedules on ROS time follows the run's
/clock, in a run and in a replay of its log.

A node of the test process with ``use_sim_time`` true and a 0.25 s timer watches a ``maglev
run`` paced at a quarter of real time (2 s of sim in about 8 s of wall time, time enough to ask
every node of the run for its use_sim_time), then a replay of that run's log at twice real time:
the timer fires at the quarter seconds of sim time, as many times as the sim time allows (8 in
2 s; a wall-clock timer would fire about 32 and 4 times), and the node's clock reads the sim
time, never the wall's.
"""
import json
import subprocess
import threading
import time

import pytest
import yaml

pytestmark = pytest.mark.ros

PERIOD_S = 0.25
DURATION_S = 2.0


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


#: the nodes of a maglev run and whether each runs on sim time (the plant makes /clock)
RUN_NODES = {"/maglev_plant": False, "/maglev_aero": True, "/maglev_monitor": True, "/maglev_recorder": True,
             **{f"/maglev_pd_frame{j}": True for j in range(1, 5)}}


def _use_sim_time(node, names) -> dict:
    """``use_sim_time`` of each named node, through its get_parameters service (as ``ros2 param
    get`` asks)."""
    import rclpy
    from rcl_interfaces.srv import GetParameters
    out = {}
    for n in names:
        cli = node.create_client(GetParameters, f"{n}/get_parameters")
        assert cli.wait_for_service(timeout_sec=60.0), n
        for _ in range(3):
            # a reply sent before the service's reply path has matched this client is lost: ask
            # again, as any client would
            fut = cli.call_async(GetParameters.Request(names=["use_sim_time"]))
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
            if fut.done() and fut.result() is not None:
                break
        assert fut.done() and fut.result() is not None, f"{n} did not answer get_parameters in 3 tries"
        out[n] = fut.result().values[0].bool_value
        node.destroy_client(cli)
    return out


def _watch(proc, timeout_s=300.0, ask=None) -> list:
    """Spin a use_sim_time node with a PERIOD_S timer until ``proc`` ends: the node's clock at
    each firing (s); ``ask``: node names whose use_sim_time is read first (into ``ask``)."""
    import rclpy
    from rclpy.parameter import Parameter
    rclpy.init()
    node = rclpy.create_node("sim_time_user", parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    fired = []
    node.create_timer(PERIOD_S, lambda: fired.append(node.get_clock().now().nanoseconds * 1e-9))
    t0 = time.monotonic()
    # the timer's node spins in a thread of its own while the questions are asked
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)])
    spinner.start()
    asker = rclpy.create_node("sim_time_asker")
    try:
        if ask is not None:
            ask.update(_use_sim_time(asker, list(ask)))
        while proc.poll() is None and time.monotonic() - t0 < timeout_s:
            time.sleep(0.05)
    finally:
        stop.set()
        spinner.join()
        asker.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()
    return fired


def _check(fired, sim_end_s):
    assert fired, "the sim-time timer never fired"
    assert all(t <= sim_end_s + 0.05 for t in fired), fired       # sim seconds, not the wall's
    ticks = [round(t / PERIOD_S) for t in fired]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), fired     # every quarter, in order
    assert all(abs(t - k * PERIOD_S) < 0.02 for t, k in zip(fired, ticks)), fired
    assert len(fired) >= int(sim_end_s / PERIOD_S) - 1


def test_a_users_timer_follows_the_run_and_its_replay(maglev_exe, install_dir, tmp_path):
    sc = {"duration_s": DURATION_S, "control_rate_hz": 1000, "record": True,
          "plant": {"model": "nonlinear", "real_time_factor": 0.25},
          "speed": {"profile": "constant", "kmh": 400}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800, "kd": 200}}
    f = tmp_path / "st.yaml"
    sc["plant"]["startup_timeout_s"] = 60.0
    f.write_text(yaml.safe_dump(sc))
    run = subprocess.Popen([maglev_exe, "run", str(f), "--out", str(tmp_path / "out"), "--json"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    asked = dict.fromkeys(RUN_NODES)
    fired = _watch(run, ask=asked)
    stdout, stderr = run.communicate(timeout=60)
    assert asked == RUN_NODES          # every node of the run on sim time, but the plant
    assert run.returncode == 0, stderr
    s = json.loads(stdout)
    assert s["sim_time_s"] == pytest.approx(DURATION_S) and s["wall_time_s"] > 1.5 * DURATION_S
    _check(fired, DURATION_S)
    assert len(fired) <= DURATION_S / PERIOD_S + 1          # a wall timer: ~32 over the run's wall time

    replay = subprocess.Popen([str(install_dir / "maglev_log" / "lib" / "maglev_log" / "replay"), "--ros-args",
                               "-p", f"input:={s['mcap']}", "-p", "rate:=2.0", "-p", "clock_rate_hz:=1000.0",
                               "-p", "wait_for_subscribers:=['/clock']"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    fired = _watch(replay)
    out = replay.communicate(timeout=60)[0]
    assert replay.returncode == 0, out
    _check(fired, DURATION_S)
