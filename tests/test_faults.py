"""Faults of a run without ROS: the schema (every error names the entry and the key), the
schedule the plant applies, the open coil of the nonlinear plant, the scenario key."""
import numpy as np
import pytest

from maglev_bringup.scenario import scenario_from_dict
from maglev_core import model
from maglev_core.errors import ScenarioError
from maglev_core.faults import (FaultError, FaultSchedule, faults_from_json, faults_from_list,
                                faults_to_json, reported_magnets_out)
from maglev_core.model.plant import NonlinearPlant


@pytest.mark.parametrize("raw,match", [
    ([{"t_s": 1.0, "type": "magnet_gone", "target": "f1m1"}], r"faults\[0\]\.type"),
    ([{"type": "magnet_out", "target": "f1m1"}], r"faults\[0\]\.t_s: missing"),
    ([{"t_s": -1.0, "type": "magnet_out", "target": "f1m1"}], r"faults\[0\]\.t_s"),
    ([{"t_s": 1.0, "type": "magnet_out", "target": "f5m1"}], r"faults\[0\]\.target"),
    ([{"t_s": 1.0, "type": "controller_silent", "target": "f1m1"}], r"faults\[0\]\.target: expected a frame"),
    ([{"t_s": 1.0, "type": "sensor_bias", "target": "f1m1"}], r"faults\[0\]\.bias_m: missing"),
    ([{"t_s": 1.0, "type": "sensor_bias", "target": "f1m1", "bias_m": 0.02}], r"bias_m: expected \|bias\|"),
    ([{"t_s": 1.0, "type": "sensor_noise", "target": "f1m1", "rms_m": 0.0}], r"rms_m: expected a positive"),
    ([{"t_s": 1.0, "type": "sensor_noise", "target": "f1m1", "rms_m": 1e-4, "seed": -1}], r"seed"),
    ([{"t_s": 1.0, "type": "magnet_out", "target": "f1m1", "bias_m": 1e-4}], r"faults\[0\]\.bias_m: unknown key"),
    ([{"t_s": 1.0, "type": "magnet_out", "target": "f1m1", "reported": "yes"}], r"reported"),
    ([{"t_s": 1.0, "type": "sensor_stuck", "target": "f1m1"},
      {"t_s": 2.0, "type": "sensor_dropout", "target": "f1m1"}], r"faults\[1\]: f1m1 already has a sensor fault"),
    ([{"t_s": 1.0, "type": "magnet_out", "target": f"f2m{k}"} for k in (1, 2, 3)],
     r"faults\[2\]: a third reported magnet_out on frame 2"),
])
def test_bad_faults_are_named(raw, match):
    with pytest.raises(FaultError, match=match):
        faults_from_list(raw)


def test_json_round_trip_and_order():
    raw = [{"t_s": 2.0, "type": "sensor_noise", "target": "f4m1", "rms_m": 1e-4, "seed": 3},
           {"t_s": 0.5, "type": "magnet_out", "target": "f2m2", "reported": False}]
    f = faults_from_list(raw)
    assert [x.t_s for x in f] == [0.5, 2.0]
    assert faults_from_json(faults_to_json(f)) == f
    with pytest.raises(FaultError, match="faults_json: not JSON"):
        faults_from_json("[{")
    assert reported_magnets_out(f, 10.0) == ()          # that one was not reported
    assert reported_magnets_out(faults_from_list([{"t_s": 1.0, "type": "magnet_out", "target": "f2m2"}]),
                                0.999) == ()


def test_schedule_measures_as_stated():
    f = faults_from_list([{"t_s": 0.0, "type": "sensor_bias", "target": "f1m2", "bias_m": 1e-3},
                          {"t_s": 0.002, "type": "sensor_stuck", "target": "f2m1"},
                          {"t_s": 0.001, "type": "sensor_noise", "target": "f3m3", "rms_m": 2e-4, "seed": 5},
                          {"t_s": 0.003, "type": "sensor_dropout", "target": "f4m4"},
                          {"t_s": 0.003, "type": "controller_silent", "target": "f2"}])
    s = FaultSchedule(f)
    rng = np.random.default_rng([5, 10])
    for k in range(5):
        t = k * 1e-3
        true = 0.01 + 1e-4 * np.arange(16) + k * 1e-5
        rate = np.full(16, 0.02)
        s.begin_step(t, true)
        g, r = s.measure(true, rate)
        assert g[1] == true[1] + 1e-3 and r[1] == rate[1]
        if t >= 0.002:
            assert g[4] == 0.01 + 1e-4 * 4 + 2e-5 and r[4] == 0.0
        else:
            assert g[4] == true[4]
        if t >= 0.001:
            assert g[10] == true[10] + 2e-4 * rng.standard_normal()
        assert np.isnan(g[15]) == (t >= 0.003) and np.isnan(r[15]) == (t >= 0.003)
        assert s.silent(2) == (t >= 0.003) and not s.silent(1)
        others = [0, 2, 3, 5, 6, 7, 8, 9, 11, 12, 13, 14]
        assert np.array_equal(g[others], true[others])
    assert [a["applied_t_s"] for a in s.account()] == [0.0, 0.001, 0.002, 0.003, 0.003]


def test_open_coil_has_no_current_and_no_force():
    p = model.load_vehicle_params()
    plant = NonlinearPlant(p)
    load = model.AeroLoad(0.0, 0.0)
    plant.reset(load)
    plant.open_coil(6)
    V = p.R * plant.currents() + 50.0           # a voltage that would drive any coil
    plant.step(V, 1e-3)
    assert plant.currents()[6] == 0.0 and plant.currents()[5] != 0.0
    plant.reset(load, magnets_out=(6,))
    assert plant.currents()[6] == 0.0 and plant.open_coils[6]
    plant.reset(load)
    assert not plant.open_coils.any()


def test_scenario_faults_key():
    base = {"duration_s": 1.0, "speed": {"profile": "constant", "kmh": 100.0}}
    sc = scenario_from_dict({**base, "faults": [{"t_s": 0.5, "type": "magnet_out", "target": "f1m1"}]}, "s.yaml")
    assert sc.faults[0].target == "f1m1"
    with pytest.raises(ScenarioError, match=r"s\.yaml: faults\[0\]\.target"):
        scenario_from_dict({**base, "faults": [{"t_s": 0.5, "type": "magnet_out", "target": "x"}]}, "s.yaml")
    with pytest.raises(ScenarioError, match=r"s\.yaml: plant\.model"):
        scenario_from_dict({**base, "plant": {"model": "linear"},
                            "faults": [{"t_s": 0.5, "type": "magnet_out", "target": "f1m1"}]}, "s.yaml")
    with pytest.raises(ScenarioError, match=r"s\.yaml: faults: expected a non-empty list"):
        scenario_from_dict({**base, "faults": {}}, "s.yaml")
