"""The online monitor of a train (maglev_monitor.train_monitor, no ROS): along the paper's
three-car train's speed ramp it predicts the search's critical speed, mode and car, says the
loop is stable below it and flags the failure with the right car above it, and names the car
that locks. Reference: maglev_core.analysis.train.train_critical_speed (the same model), to
0.05 km/h for the operating-point verdict (the update rate's speed step on this ramp)."""
import numpy as np
import pytest

from maglev_core import model
from maglev_core.analysis.train import TOL_KMH, train_critical_speed
from maglev_core.model import Gains
from maglev_core.model.params import load_vehicle_params
from maglev_core.model.train import train_from
from maglev_monitor.train_monitor import TrainStabilityMonitor

CARS = [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)]


@pytest.fixture(scope="module")
def params():
    return load_vehicle_params()


def _feed(mon, p, kmh, cars=CARS, t=0.0):
    v = kmh / 3.6
    mon.set_speed(v)
    mon.set_loads([model.aero_load(p, v, a, b) for a, b in cars])
    mon.update_now(t)


def test_the_train_monitor_flags_the_searchs_failure_and_car_on_a_ramp(params):
    g = Gains(1800.0, 200.0)
    ref = train_critical_speed(params, train_from(params, CARS), g, 1000.0)
    mon = TrainStabilityMonitor(params, 1000.0, 3)
    mon.set_loop([g] * 3, 1000.0, 0)
    _feed(mon, params, 500.0)
    s = mon.state
    assert s.failure_mode is None and s.level == "OK"
    # (the monitor's coefficients are the loads over the dynamic pressure: the same search to
    # within its tolerance, TOL_KMH)
    assert s.predicted_critical_speed_kmh == pytest.approx(ref.critical_speed_kmh, abs=TOL_KMH)
    assert (s.predicted_mode, s.predicted_car, s.predicted_frame) == (ref.mode, ref.car, ref.frame)
    assert s.margin_kmh == pytest.approx(ref.critical_speed_kmh - 500.0, abs=TOL_KMH)
    assert f"car {ref.car}" in s.message
    # just below and just above the crossing
    _feed(mon, params, ref.critical_speed_kmh - 0.05, t=1.0)
    assert mon.state.failure_mode is None and mon.state.first_failure is None
    _feed(mon, params, ref.critical_speed_kmh + 0.05, t=2.0)
    s = mon.state
    assert s.failure_mode == ref.mode == "dynamic_instability"
    assert s.failure_car == ref.car == 3 and s.level == "ERROR" and "car 3" in s.message
    f = s.first_failure
    assert (f.mode, f.car, f.source) == ("dynamic_instability", 3, "model")
    assert f.speed_kmh == pytest.approx(ref.critical_speed_kmh, abs=0.06)
    assert s.eigenvalues.size > 0 and np.max(s.eigenvalues.real) == pytest.approx(s.largest_real_part)
    v = mon.values()
    assert v["first_failure_car"] == 3 and v["predicted_car"] == 3 and len(v["gains"]) == 3


def test_the_train_monitor_names_the_car_that_locks(params):
    cars = [(0.0, 0.0), (0.0, 8.0), (0.0, 0.0)]          # car 2 pitched hard (continuous loop)
    g = Gains(2500.0, 400.0)
    ref = train_critical_speed(params, train_from(params, cars), g, None)
    assert ref.mode == "magnet_lock" and ref.car == 2
    mon = TrainStabilityMonitor(params, None, 3)
    mon.set_loop([g] * 3, None, 0)
    _feed(mon, params, ref.critical_speed_kmh * 0.98, cars)
    assert mon.state.failure_mode != "magnet_lock"
    _feed(mon, params, ref.critical_speed_kmh * 1.02, cars, t=1.0)
    assert mon.state.failure_mode == "magnet_lock" and mon.state.failure_car == 2
    assert mon.state.first_failure.car == 2


def test_the_train_monitor_judges_every_cars_gaps_and_names_the_car_that_moved(params):
    mon = TrainStabilityMonitor(params, 1000.0, 3, window_s=1.0)
    t = np.arange(0, 1.2, 1e-3)
    for tk in t:
        g = np.full(48, params.delta0)
        g[32:48] += 1e-4 * np.exp(3.0 * tk) * np.sin(2 * np.pi * 3.0 * tk)   # car 3 grows
        mon.add_gaps(float(tk), g)
    assert mon.judge_measurement(float(t[-1]))
    s = mon.state
    assert s.measured_verdict == "dynamic_instability"
    assert s.first_failure.car == 3 and s.first_failure.source == "measurement"


def test_the_monitor_keeps_one_loop_along_a_ramp_and_its_numbers_are_a_fresh_loops(params):
    """The monitor builds the train's loop once per set of coefficients and gains (what no speed
    changes) and evaluates it at each speed: at the next speed its eigenvalues and its continuous
    largest real part equal those of a loop built afresh there (1e-9 relative; a real part to
    1e-8 1/s: the coefficients the monitor derives from the loads differ from the fresh loop's in
    their last bits, and the loop's eigenvalues are that sensitive), and a change of gains builds
    a new one."""
    from maglev_core.analysis.train import TrainLoop, train_operating_point
    g = Gains(1800.0, 200.0)
    mon = TrainStabilityMonitor(params, 1000.0, 3)
    mon.set_loop([g] * 3, 1000.0, 0)
    _feed(mon, params, 500.0)
    first = mon._loops_value
    _feed(mon, params, 560.0, t=1.0)
    assert mon._loops_value is first                       # kept along the ramp
    cars = mon.coefficients()
    fresh = train_operating_point(params, train_from(params, cars), g, 560.0, 1000.0)
    s = mon.state
    key = lambda e: np.lexsort((e.imag, e.real))
    np.testing.assert_allclose(s.eigenvalues[key(s.eigenvalues)], fresh.eigenvalues[key(fresh.eigenvalues)],
                               rtol=1e-9, atol=1e-9)
    assert s.largest_real_part == pytest.approx(fresh.critical.real, abs=1e-8)
    cont = np.linalg.eigvals(TrainLoop(params, train_from(params, cars), g).matrix(560.0))
    assert s.continuous_largest_real_part == pytest.approx(float(np.max(cont.real)), abs=1e-8)
    mon.set_loop([Gains(1900.0, 200.0)] * 3, 1000.0, 0)
    _feed(mon, params, 560.0, t=2.0)
    assert mon._loops_value is not first
