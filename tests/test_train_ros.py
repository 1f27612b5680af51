"""The three-car train over ROS 2 (issue 21, part 3): one plant for the train, a frame controller
per frame of every car (12, co-hosted by the plant's process), aero publishing each car's load,
the recorder taking every car's topics.

What is checked: the lock-step run over ROS is the core's closed loop of the same train
(maglev_core TrainPlant, the frame laws of maglev_controller with each car's feedforward at the
train's equilibrium), sample for sample to 1e-12 m; every car's topics are under
/maglev/car{i}/ and recorded completely; the summary carries the train's prediction.
"""
import json
import subprocess

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

CARS = [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)]     # the paper's Sec. 6 train


def _core_loop(steps, kmh, dz, gains=(1800.0, 200.0)):
    """The same train closed in plain Python: gaps (steps + 1, 48)."""
    from maglev_controller.laws import make_law
    from maglev_core import model
    from maglev_core.model import Gains
    from maglev_core.model.params import load_vehicle_params
    from maglev_core.model.train import train_from
    from maglev_core.model.train import static_train
    from maglev_core.model.train_plant import TrainPlant
    p = load_vehicle_params()
    tr = train_from(p, CARS)
    loads = [model.aero_load(p, kmh / 3.6, a, b) for a, b in CARS]
    plant = TrainPlant(p, tr)
    plant.reset_loads(loads, {"z_b1": dz})
    eff = static_train(p, tr, loads)[1]
    laws = []
    for i in range(len(CARS)):
        for j in range(1, 5):
            law = make_law("pd", p, j, Gains(*gains))
            law.set_load(eff[i])
            laws.append(law)
    out = []
    for _ in range(steps + 1):
        g, gr = plant.gaps(), plant.gap_rates()
        out.append(g)
        plant.step(np.concatenate([law.voltages(g[4 * m:4 * m + 4], gr[4 * m:4 * m + 4], 1e-3)
                                   for m, law in enumerate(laws)]), 1e-3)
    return np.array(out)


def test_three_car_train_over_ros_is_the_core_closed_loop(install_dir, tmp_path):
    from maglev_interfaces import contract
    from maglev_sim.history import read_history
    maglev = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    sc = {"duration_s": 0.6, "control_rate_hz": 1000, "speed": {"profile": "constant", "kmh": 400.0},
          "train": {"cars": [{"cl": a, "cth": b} for a, b in CARS]},
          "controller": {"type": "pd", "kp": 1800.0, "kd": 200.0},
          "disturbance": {"frame": 1, "dz_m": 1e-4}, "monitor": {"enabled": False}, "record": True}
    f = tmp_path / "train.yaml"
    f.write_text(yaml.safe_dump(sc))
    p = subprocess.run([maglev, "run", str(f), "--out", str(tmp_path / "out"), "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr + p.stdout
    s = json.loads(p.stdout)
    assert s["steps"] == 600 and s["plant_status"] == "finished" and not s["rejected_messages"]
    assert s["n_cars"] == 3 and s["predicted_car"] == 3 and s["predicted_mode"] == "dynamic_instability"

    # the run is the core's loop of the same train, sample for sample
    h, meta = read_history(tmp_path / "out" / "plant_history.npz")
    assert meta["n_cars"] == 3 and h["gaps"].shape == (601, 48)
    assert meta["names"][16] == "car2/f1m1" and meta["names"][-1] == "car3/f4m4"
    ref = _core_loop(600, 400.0, 1e-4)
    assert np.max(np.abs(h["gaps"] - ref)) < 1e-12

    # every car's topics under /maglev/car{i}/, recorded completely (a voltage per step and frame)
    assert s["recording_complete"], s.get("recording_incomplete")
    rec = s["recorded"]
    for i in (1, 2, 3):
        for topic in ("/maglev/car{i}/gaps", "/maglev/car{i}/currents"):
            assert rec.get(topic.format(i=i), 0) >= 601, (topic, rec)
        assert rec.get(f"/maglev/car{i}/aero", 0) > 0
        for j in (1, 2, 3, 4):
            assert rec.get(contract.car_topic(contract.voltage_topic(j), i), 0) >= 601
            assert rec.get(contract.car_topic(contract.gains_topic(j), i), 0) >= 1
    assert rec.get("/clock", 0) >= 601 and rec.get("/maglev/speed", 0) > 0
    # no one-car topic in a train's run
    assert not any(rec.get(t) for t in ("/maglev/gaps", "/maglev/aero", "/maglev/frame1/voltage")), rec


def test_the_shipped_train_ramp_is_flagged_with_its_car_at_the_predicted_speed(install_dir, tmp_path):
    """config/scenarios/train3_ramp.yaml (issue 21): the monitor flags the predicted mode and car
    within 1 % of the predicted 1 kHz critical speed, and the recording is complete."""
    from maglev_core.model.params import default_config_dir
    maglev = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    p = subprocess.run([maglev, "run", str(default_config_dir() / "scenarios" / "train3_ramp.yaml"),
                        "--out", str(tmp_path / "out"), "--json"], capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr + p.stdout
    s = json.loads(p.stdout)
    assert s["n_cars"] == 3 and s["plant_status"] == "finished"
    assert s["predicted_mode"] == "dynamic_instability" and s["predicted_car"] == 3
    assert s["failure_mode"] == s["predicted_mode"] and s["failure_car"] == s["predicted_car"]
    assert s["failure_speed_kmh"] == pytest.approx(s["predicted_critical_speed_kmh"], rel=0.01)
    mon = s["monitor"]
    assert mon["prediction_errors"] == 0 and not mon["rejected"] and mon["gaps_received"] == s["steps"] + 1
    assert mon["predicted_critical_speed_kmh"] == pytest.approx(s["predicted_critical_speed_kmh"], abs=0.01)
    assert s["recording_complete"] and s["observed"]["verdict"] == "dynamic_instability"

    # maglev analyze reads the train's log: every car, the train's outcome and its car
    out = tmp_path / "report"
    a = subprocess.run([maglev, "analyze", s["mcap"], "--out", str(out), "--json", "--quiet", "--no-plots"],
                       capture_output=True, text=True, timeout=600)
    assert a.returncode == 0, a.stderr
    rep = json.loads(a.stdout)
    assert rep["n_cars"] == 3 and [c["car"] for c in rep["cars"]] == [1, 2, 3]
    assert rep["failure_mode"] == "dynamic_instability" and rep["failure_car"] == 3
    assert rep["frequency_hz"] == pytest.approx(s["predicted_frequency_hz"], rel=0.05)
    one = subprocess.run([maglev, "analyze", s["mcap"], "--out", str(tmp_path / "car2"), "--car", "2", "--json",
                          "--quiet", "--no-plots"], capture_output=True, text=True, timeout=600)
    assert one.returncode == 0 and json.loads(one.stdout)["failure_mode"] == "dynamic_instability"
    bad = subprocess.run([maglev, "analyze", s["mcap"], "--out", str(tmp_path / "car5"), "--car", "5", "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and "no car 5" in bad.stderr
