"""A real network between the plant and its controllers (docs/faults.md, "A cut network").

The four frame controllers run in a network namespace of their own, joined to the plant's by a
veth pair: each namespace has only its loopback and its end of the pair, Fast DDS is told to use
UDPv4 alone (no shared memory: ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``) and discovery on the subnet
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``), so the gaps and voltages cross the link, and nothing
leaves the two namespaces. Checked: the veth's counters carry the traffic; with the link taken
down for good mid-run the plant stops after voltage_timeout_s (status "stopped: controller
timeout", exit EXIT_TIMEOUT, the step and the voltage topics it waited for named in summary.json, the
history and the recording up to the last step taken); with the link down for less than that and
back, the run goes on to its end, the steps said again while it was down counted.

Needs root (ip netns); skipped, with the reason, where namespaces cannot be made.
"""
import json
import os
import shutil
import subprocess
import time

import pytest
import yaml

from maglev_sim.exit_status import EXIT_TIMEOUT
from maglev_sim.history import read_history

pytestmark = pytest.mark.ros

NET = "10.231.{}.{}"


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


@pytest.fixture
def netns(request):
    """Two namespaces (plant, controllers) and the veth pair between them; removed after."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2")
    tag = f"{os.getpid() % 10000}{abs(hash(request.node.name)) % 100}"
    a, b = f"mgp{tag}", f"mgc{tag}"
    sub = int(tag) % 250 + 1
    try:
        _ip("netns", "add", a)
        _ip("netns", "add", b)
    except subprocess.CalledProcessError as exc:
        for n in (a, b):
            _ip("netns", "del", n, check=False)
        pytest.skip(f"cannot make a network namespace here: {exc.stderr.strip()}")
    va, vb = f"va{tag}"[:15], f"vb{tag}"[:15]
    try:
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        for ns, dev, host in ((a, va, 1), (b, vb, 2)):
            _ip("-n", ns, "addr", "add", NET.format(sub, host) + "/24", "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)   # discovery's multicast
        yield {"plant": a, "controllers": b, "plant_dev": va, "controllers_dev": vb}
    finally:
        for n in (a, b):
            _ip("netns", "del", n, check=False)


def _bytes(ns, dev):
    out = json.loads(_ip("-n", ns, "-s", "-j", "link", "show", dev).stdout)[0]["stats64"]
    return out["rx"]["bytes"], out["tx"]["bytes"]


def _env():
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
    env.pop("ROS_STATIC_PEERS", None)
    return env


def _scenario(tmp_path, duration, voltage_timeout):
    sc = {"duration_s": duration, "control_rate_hz": 1000,
          "plant": {"model": "nonlinear", "voltage_timeout_s": voltage_timeout, "real_time_factor": 1.0},
          "speed": {"profile": "constant", "kmh": 300.0}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800.0, "kd": 200.0}, "disturbance": {"frame": 1, "dz_m": 1e-4},
          "record": True}
    return sc


def _controllers_argv(sc, out):
    """The ``controllers`` process maglev run would start for ``sc`` (its four frame nodes)."""
    from maglev_bringup.runner import node_commands
    from maglev_bringup.scenario import scenario_from_dict
    own = scenario_from_dict({**sc, "controller": {**sc["controller"], "process": "own"}}, "net.yaml")
    out.mkdir(parents=True, exist_ok=True)
    return node_commands(own, out, "")["controllers"]


def _start(tmp_path, netns, maglev_exe, duration, voltage_timeout):
    sc = _scenario(tmp_path, duration, voltage_timeout)
    ctl_argv = _controllers_argv(sc, tmp_path / "ctl")
    plant_sc = {**sc, "controller": {"type": "external"}}
    f = tmp_path / "net.yaml"
    f.write_text(yaml.safe_dump(plant_sc))
    out = tmp_path / "run"
    env = _env()
    run = subprocess.Popen(["ip", "netns", "exec", netns["plant"], maglev_exe, "run", str(f), "--out", str(out),
                            "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    ctl = subprocess.Popen(["ip", "netns", "exec", netns["controllers"], *ctl_argv],
                           stdout=open(tmp_path / "controllers.log", "w"), stderr=subprocess.STDOUT, env=env)
    return run, ctl, out


def _wait_loop_closed(out, run, timeout_s=120.0):
    """Until the plant's log says the loop closed with all frames (step 0 answered)."""
    t0 = time.monotonic()
    log = out / "plant.log"
    while time.monotonic() - t0 < timeout_s:
        if log.exists() and "loop closed with all 4 frames" in log.read_text():
            return
        assert run.poll() is None, run.communicate()
        time.sleep(0.05)
    raise AssertionError(f"the loop did not close within {timeout_s} s: {log.read_text() if log.exists() else ''}")


def _log_count(out, text) -> int:
    log = out / "plant.log"
    return log.read_text().count(text) if log.exists() else 0


def _wait_log(out, run, text, after=0, timeout_s=120.0):
    """Until the plant's log has more than ``after`` lines with ``text``."""
    t0 = time.monotonic()
    while _log_count(out, text) <= after:
        assert run.poll() is None, run.communicate()
        assert time.monotonic() - t0 < timeout_s, f"no {text!r} in plant.log within {timeout_s} s"
        time.sleep(0.05)


def _wait_steps(out, run, rows=1000, timeout_s=120.0):
    """Until the plant has flushed ``rows`` steps of its history (steps taken over the link)."""
    from maglev_sim.history import stream_rows
    t0 = time.monotonic()
    while stream_rows(out / "plant_history.npz") < rows:
        assert run.poll() is None, run.communicate()
        assert time.monotonic() - t0 < timeout_s, f"fewer than {rows} steps within {timeout_s} s"
        time.sleep(0.05)


def _stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def test_link_down_stops_the_run_as_stated(netns, maglev_exe, tmp_path):
    run, ctl, out = _start(tmp_path, netns, maglev_exe, duration=60.0, voltage_timeout=2.0)
    try:
        _wait_loop_closed(out, run)
        before = _bytes(netns["plant"], netns["plant_dev"])
        _wait_steps(out, run)                             # steps taken over the link
        after = _bytes(netns["plant"], netns["plant_dev"])
        _ip("-n", netns["controllers"], "link", "set", netns["controllers_dev"], "down")
        stdout, stderr = run.communicate(timeout=120)
    finally:
        _stop(run, ctl)
    # the voltages crossed the veth: at 1 kHz, four frames' answers are megabytes a second
    assert after[0] - before[0] > 100_000 and after[1] - before[1] > 100_000, (before, after)
    s = json.loads((out / "summary.json").read_text())
    assert s["plant_status"] == "stopped: controller timeout", s["plant_status"]
    assert s["plant_exit_code"] == EXIT_TIMEOUT and run.returncode != 0
    k = s["steps"]
    assert 1000 <= k < 60000
    assert f"no voltage for step {k}" in s["error"]
    # the frames whose answer to step k had not crossed when the link went (one or more)
    import re
    named = re.findall(r"/maglev/frame(\d)/voltage", s["error"])
    assert named and set(named) <= {"1", "2", "3", "4"}, s["error"]
    h, _ = read_history(out / "plant_history.npz")
    assert len(h["t"]) == k + 1
    assert s["recording_complete"], s.get("recording_incomplete")
    assert s["monitor"]["gaps_received"] >= k


def test_link_back_within_the_timeout_goes_on(netns, maglev_exe, tmp_path):
    run, ctl, out = _start(tmp_path, netns, maglev_exe, duration=4.0, voltage_timeout=10.0)
    try:
        _wait_loop_closed(out, run)
        _wait_steps(out, run)                             # steps taken over the link
        said = _log_count(out, "said again: no answer yet on")     # (a start-up stall says it too)
        _ip("-n", netns["controllers"], "link", "set", netns["controllers_dev"], "down")
        # the outage lasts until the plant has said a step again for want of its answer
        _wait_log(out, run, "said again: no answer yet on", after=said)
        _ip("-n", netns["controllers"], "link", "set", netns["controllers_dev"], "up")
        stdout, stderr = run.communicate(timeout=120)
    finally:
        _stop(run, ctl)
    s = json.loads((out / "summary.json").read_text())
    assert run.returncode == 0, stderr
    assert s["plant_status"] == "finished" and s["steps"] == 4000
    assert s["republished_steps"] > 0                    # the step said again while the link was down
    assert s["recording_complete"], s.get("recording_incomplete")
    assert not s["rejected_messages"], s["rejected_messages"]
