"""Faults applied by the plant at stated sim times, over ROS 2 (maglev run; docs/faults.md).

What is checked, against the plant's own history (the true gaps) and the recorded MCAP (the
published, measured gaps), bit for bit where the rule is arithmetic:

* ``magnet_out`` at t = 0, reported: the coil's current is 0 in every step, the vehicle starts at
  the degraded equilibrium and keeps hovering (the run finishes, no magnet at the stop);
* ``sensor_bias``: measured - true = bias_m from the first step stamped at or after t_s, 0 before;
* ``sensor_stuck``: the measured gap is the true gap of the step at t_s from then on, its rate 0;
* ``sensor_noise``: measured - true is rms_m times the draws of numpy's generator seeded
  [seed, magnet], one per step from t_s (so two runs read the same noise);
* ``sensor_dropout``: the gap and its rate are NaN from t_s, and no node rejects those messages;
* ``controller_silent``: the frame's chopper holds the last voltages; the frame is then open loop
  and falls away from the rail after t_s, never before.
"""
import json
import subprocess

import numpy as np
import pytest
import yaml

from maglev_log.log_data import load_log
from maglev_sim.history import read_history

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def _run(maglev_exe, tmp_path, sc, name):
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(sc))
    out = tmp_path / name
    p = subprocess.run([maglev_exe, "run", str(f), "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr + p.stdout
    return json.loads(p.stdout), out


def _scenario(duration, faults, **extra):
    s = {"duration_s": duration, "control_rate_hz": 1000, "plant": {"model": "nonlinear"},
         "speed": {"profile": "constant", "kmh": 400.0}, "aero": {"cl": 0.6, "cth": 0.0},
         "controller": {"type": "pd", "kp": 1800.0, "kd": 200.0}, "disturbance": {"frame": 1, "dz_m": 1e-4},
         "faults": faults, "record": True}
    s.update(extra)
    return s


def test_magnet_and_sensor_faults_at_their_sim_times(maglev_exe, tmp_path):
    faults = [{"t_s": 0.0, "type": "magnet_out", "target": "f1m1"},
              {"t_s": 0.3, "type": "sensor_noise", "target": "f4m1", "rms_m": 1e-4, "seed": 7},
              {"t_s": 0.5, "type": "sensor_bias", "target": "f2m3", "bias_m": 5e-4},
              {"t_s": 0.7, "type": "sensor_stuck", "target": "f3m2"},
              {"t_s": 1.0, "type": "sensor_dropout", "target": "f2m1"}]
    s, out = _run(maglev_exe, tmp_path, _scenario(1.5, faults), "faults")
    assert s["plant_status"] == "finished" and s["steps"] == 1500
    assert not s["rejected_messages"], s["rejected_messages"]
    assert s["recording_complete"], s.get("recording_incomplete")
    assert s["open_coils"] == ["f1m1"]
    assert [(f["type"], f["target"], f["applied_t_s"]) for f in s["faults_injected"]] == [
        (f["type"], f["target"], f["t_s"]) for f in faults]
    assert s["predicted_magnets_out"] == ["f1m1"]

    h, meta = read_history(out / "plant_history.npz")
    log = load_log(out / "recording")
    assert np.array_equal(log.t, h["t"])
    t, true_g, true_r = h["t"], h["gaps"], h["gap_rates"]
    g, r = log.gaps, log.gap_rates
    names = meta["names"]
    n = {m: names.index(m) for m in ("f1m1", "f2m3", "f3m2", "f4m1", "f2m1")}
    # the open coil: no current from the start; the degraded vehicle hovers (every gap clear)
    assert np.all(h["currents"][:, n["f1m1"]] == 0.0)
    assert np.nanmin(true_g) > 5e-3
    # magnets without a sensor fault: measured = true, bit for bit
    clean = [i for i in range(16) if i not in n.values() or i == n["f1m1"]]
    assert np.array_equal(g[:, clean], true_g[:, clean]) and np.array_equal(r[:, clean], true_r[:, clean])
    # bias
    k = n["f2m3"]
    on = t >= 0.5 - 1e-9
    assert np.array_equal(g[~on, k], true_g[~on, k])
    assert np.allclose(g[on, k] - true_g[on, k], 5e-4, rtol=0, atol=1e-15)
    assert np.array_equal(r[:, k], true_r[:, k])
    # stuck: the true gap of the step at 0.7 s, rate 0
    k = n["f3m2"]
    i0 = int(np.argmax(t >= 0.7 - 1e-9))
    assert np.all(g[i0:, k] == true_g[i0, k]) and np.all(r[i0:, k] == 0.0)
    assert np.array_equal(g[:i0, k], true_g[:i0, k])
    assert np.ptp(true_g[i0:, k]) > 0.0              # the true gap moved on
    # noise: the seeded draws, one per step
    k = n["f4m1"]
    i0 = int(np.argmax(t >= 0.3 - 1e-9))
    draws = np.random.default_rng([7, k]).standard_normal(len(t) - i0)
    assert np.allclose(g[i0:, k] - true_g[i0:, k], 1e-4 * draws, rtol=0, atol=1e-15)
    assert np.array_equal(g[:i0, k], true_g[:i0, k])
    # dropout: NaN position and rate from 1.0 s
    k = n["f2m1"]
    on = t >= 1.0 - 1e-9
    assert np.all(np.isnan(g[on, k])) and np.all(np.isnan(r[on, k]))
    assert np.all(np.isfinite(g[~on, k]))
    assert np.all(np.isfinite(true_g[:, k]))

    # what the monitor found (summary.json "faults"): each part, its kind, within 0.5 s of sim time
    # (the open coil, out from the first sample, once a window of samples is in)
    found = {f["part"]: f for f in s["faults"]}
    want = {"f1m1": "magnet_out", "f4m1": "sensor_noise", "f2m3": "sensor_bias", "f3m2": "sensor_stuck",
            "f2m1": "sensor_dropout"}
    assert {k: v["kind"] for k, v in found.items()} == want, s["faults"]
    for fault in faults:
        f = found[fault["target"]]
        assert fault["t_s"] <= f["detected_t_s"] <= fault["t_s"] + 0.5, f
    assert found["f2m3"]["estimate"] == pytest.approx(5e-4, rel=0.02)
    assert found["f4m1"]["estimate"] == pytest.approx(1e-4, rel=0.25)
    # and maglev analyze finds the same in the log
    p = subprocess.run([maglev_exe, "analyze", str(out / "recording"), "--out", str(out / "report"),
                        "--no-plots", "--quiet", "--json"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["fault_detection"] == "on"
    assert rep["faults"] == s["faults"]


def test_a_silent_frame_holds_its_voltages_and_falls(maglev_exe, tmp_path):
    """controller_silent: from t_s the plant takes none of frame 3's voltages and holds the last
    ones (the chopper's hold, the stated policy). A coil at a held voltage keeps its flux, and a
    magnet's force at constant flux does not pull it back: without feedback frame 3 leaves its
    equilibrium and falls away from the rail (a gap beyond DEPARTED_GAPS nominal gaps), after t_s
    only, while the frames that answer stay on it; the run goes on to its end."""
    from maglev_core.analysis.beyond import DEPARTED_GAPS
    faults = [{"t_s": 0.5, "type": "controller_silent", "target": "f3"}]
    s, out = _run(maglev_exe, tmp_path, _scenario(2.0, faults), "silent")
    assert [(f["type"], f["applied_t_s"]) for f in s["faults_injected"]] == [("controller_silent", 0.5)]
    assert s["plant_status"] == "finished"
    h, meta = read_history(out / "plant_history.npz")
    t, gaps = h["t"], h["gaps"]
    before = t < 0.5
    assert np.min(gaps[before]) > 5e-3 and np.max(gaps[before]) < 15e-3   # the healthy transient
    f3 = slice(8, 12)
    gone = np.flatnonzero(np.max(gaps[:, f3], axis=1) > DEPARTED_GAPS * 1e-2)
    assert len(gone) and t[gone[0]] > 0.5
    others = np.r_[0:8, 12:16]
    assert np.max(gaps[t <= t[gone[0]]][:, others]) < DEPARTED_GAPS * 1e-2


def test_a_controller_that_dies_stops_the_run_as_stated(maglev_exe, tmp_path):
    """The policy for a controller that really stops answering (docs/faults.md): the plant takes no
    step without every frame's answer; it waits voltage_timeout_s, then stops with status
    "stopped: controller timeout" and exit status EXIT_TIMEOUT, the error naming the step it
    waited for; history and recording end at the last step taken. Frame 2 is served by a
    controller outside the project (tests/outside_frame_controller.py), killed once it answered."""
    import signal
    import sys
    import time
    from pathlib import Path

    from maglev_sim.exit_status import EXIT_TIMEOUT
    outside = Path(__file__).resolve().parent / "outside_frame_controller.py"
    sc = _scenario(30.0, [{"t_s": 0.0, "type": "sensor_bias", "target": "f1m1", "bias_m": 1e-4}],
                   controller={"type": "pd", "kp": 1800.0, "kd": 200.0, "external_frames": [2]},
                   plant={"model": "nonlinear", "voltage_timeout_s": 2.0, "real_time_factor": 1.0})
    f = tmp_path / "dies.yaml"
    f.write_text(yaml.safe_dump(sc))
    out = tmp_path / "dies"
    log = tmp_path / "outside.log"
    ext = subprocess.Popen([sys.executable, str(outside), "2", "0.0", "1800", "200", "outside_frame2"],
                           stdout=open(log, "w"), stderr=subprocess.STDOUT, text=True)
    run = subprocess.Popen([maglev_exe, "run", str(f), "--out", str(out), "--json"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        while not any(line.startswith("first t_ns") for line in log.read_text().splitlines()):
            assert ext.poll() is None and run.poll() is None, log.read_text()
            assert time.monotonic() - t0 < 120, log.read_text()
            time.sleep(0.05)
        ext.send_signal(signal.SIGKILL)          # the controller's process dies
        ext.wait(10)
        stdout, stderr = run.communicate(timeout=300)
    finally:
        if ext.poll() is None:
            ext.kill()
        if run.poll() is None:
            run.kill()
    s = json.loads((out / "summary.json").read_text())
    assert s["plant_status"] == "stopped: controller timeout", s["plant_status"]
    assert s["plant_exit_code"] == EXIT_TIMEOUT
    assert run.returncode != 0
    k = s["steps"]
    assert 0 < k < 30000
    assert f"no voltage for step {k}" in s["error"], s["error"]
    h, meta = read_history(out / "plant_history.npz")
    assert len(h["t"]) == k + 1 and h["t"][-1] == pytest.approx(k * 1e-3)
    assert s["recording_complete"], s.get("recording_incomplete")
