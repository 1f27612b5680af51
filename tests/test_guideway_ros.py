"""A scenario's guideway over ROS (issue 13, item 2): the plant applies it, the profile and
the car body's motion are recorded, and the recorded acceleration is the model's.

Case: 300 km/h, no aero load, PD 1800/200 at 1 kHz, linear plant, guideway sine of 100 m
wavelength and 1 mm amplitude: the car-body centre's vertical acceleration in
``/maglev/car_body`` has the amplitude of ``maglev_core.ride.quality.sine_ride`` (sampled loop).
"""
import json
import math
import subprocess

import numpy as np
import pytest
import yaml

from maglev_core import Gains, load_vehicle_params
from maglev_core.ride.quality import sine_ride
from maglev_log.log_data import load_log

pytestmark = pytest.mark.ros
SPEED_KMH, WAVELENGTH_M, AMPLITUDE_M = 300.0, 100.0, 1e-3


def test_recorded_car_body_acceleration_over_a_sine_guideway(install_dir, tmp_path):
    # the transient of the guideway's abrupt start decays slowly (lightly damped pitch modes):
    # 24 s, judged over the last 6 periods, as tests/test_guideway.py does without ROS
    sc = {"duration_s": 24.0, "control_rate_hz": 1000,
          "plant": {"model": "linear", "real_time_factor": 0.0},
          "speed": {"profile": "constant", "kmh": SPEED_KMH}, "aero": {"cl": 0.0, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800.0, "kd": 200.0},
          "disturbance": {"frame": 1, "dz_m": 0.0}, "record": True,
          "guideway": {"sine": {"wavelength_m": WAVELENGTH_M, "amplitude_m": AMPLITUDE_M}}}
    f = tmp_path / "gw.yaml"
    f.write_text(yaml.safe_dump(sc))
    exe = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    p = subprocess.run([exe, "run", str(f), "--out", str(tmp_path / "out"), "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr + p.stdout
    summary = json.loads(p.stdout)
    assert summary["recording_complete"], summary.get("recording_incomplete")
    log = load_log(summary["mcap"])
    assert log.has_guideway and len(log.t_body) == summary["steps"] + 1
    # the profile each magnet saw: amplitude 1 mm, the front magnet ahead of the rear one
    r = log.guideway_r
    assert np.max(np.abs(r)) == pytest.approx(AMPLITUDE_M, rel=1e-3)
    # steady state: the last 6 periods of the guideway frequency v / lambda
    f_hz = SPEED_KMH / 3.6 / WAVELENGTH_M
    t, a = log.t_body, log.body_accel[:, 0]
    sel = t >= t[-1] - 6.0 / f_hz
    w = 2 * math.pi * f_hz * t[sel]
    X = np.column_stack([np.cos(w), np.sin(w), np.ones_like(w)])
    c, *_ = np.linalg.lstsq(X, a[sel], rcond=None)
    measured = math.hypot(c[0], c[1])
    model = sine_ride(load_vehicle_params(), SPEED_KMH, 0.0, 0.0, Gains(1800, 200), WAVELENGTH_M,
                      AMPLITUDE_M, control_rate_hz=1000).accel_amplitude_mps2["centre"]
    assert measured == pytest.approx(model, rel=0.01)
