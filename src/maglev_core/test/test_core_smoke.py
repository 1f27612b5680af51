"""maglev_core's own tests: they need only the core (numpy, scipy, PyYAML), no ROS and no
extras, so they run in a plain ``pip install maglev_core`` (tests/test_core_standalone.py
runs them in a fresh virtual environment)."""
import importlib.util

import numpy as np
import pytest

from maglev_core import Gains, critical_speed, load_vehicle_params
from maglev_core.study.engine import SerialEngine
from maglev_core.analysis.batch import solve_batch
from maglev_core.modes import MODE_CODE
from maglev_core.study.maps import MapSpec, compute_map
from maglev_core.study.robust import robust_study
from maglev_core.study.uncertainty import uncertainty_from_dict


@pytest.fixture(scope="module")
def params():
    return load_vehicle_params()    # the vehicle file packaged with the distribution


def test_no_ros_needed():
    """The core imports no ROS: the distribution works where none is installed."""
    import maglev_core.study.maps  # noqa: F401
    import maglev_core.study.robust  # noqa: F401
    import sys
    assert not [m for m in sys.modules if m.startswith(("rclpy", "rosidl", "ament_index"))]


def test_table1_entries(params):
    """Table 1, C_L 0.6: kp 1800 kd 200 -> 518.9 km/h, kp 1400 kd 160 -> 621.4 km/h (dynamic)."""
    for (kp, kd), v in (((1800, 200), 518.9), ((1400, 160), 621.4)):
        r = critical_speed(params, 0.6, 0.0, Gains(kp, kd))
        assert r.critical_speed_kmh == pytest.approx(v, abs=0.05)
        assert r.mode == "dynamic_instability"


def test_batched_search_equals_per_point(params):
    """The batched search gives the per-point solver's critical speed and mode (rtol 1e-4)."""
    kp = np.array([1400.0, 1800.0, 1800.0, 2200.0])
    kd = np.array([160.0, 200.0, 150.0, 300.0])
    r = solve_batch(params, 0.6, 0.0, kp, kd)
    for i in range(len(kp)):
        ref = critical_speed(params, 0.6, 0.0, Gains(kp[i], kd[i]))
        assert r.critical_speed_kmh[i] == pytest.approx(ref.critical_speed_kmh, rel=1e-4, abs=1e-6)
        assert r.mode[i] == MODE_CODE[ref.mode]


def test_small_map_serial_engine(params):
    """A 2 x 2 (kp, kd) map through the serial engine passes through Table 1."""
    spec = MapSpec((("kp", (1400.0, 1800.0)), ("kd", (160.0, 200.0))), (("cl", 0.6),))
    m = compute_map(params, spec, engine=SerialEngine())
    assert m.critical_speed_kmh.shape == (2, 2)
    assert m.critical_speed_kmh[1, 1] == pytest.approx(518.9, abs=0.05)
    assert m.critical_speed_kmh[0, 0] == pytest.approx(621.4, abs=0.05)


def test_robust_without_extras(params):
    """Monte Carlo and elasticities work without SALib (Sobol off)."""
    spec = uncertainty_from_dict({"nominal": {"cl": 0.6}, "operating_speed_kmh": 500,
                                  "parameters": {"car_body_mass": {"distribution": "uniform",
                                                                   "bounds": ["-5%", "+5%"]}}},
                                 params)
    r = robust_study(params, spec, 16, seed=3, engine=SerialEngine(), sobol=False)
    assert np.all(np.isfinite(r.critical_speed_kmh))
    assert r.elasticities["car_body_mass"] == pytest.approx(r.elasticities_fd["car_body_mass"], rel=1e-3)


@pytest.mark.skipif(importlib.util.find_spec("xarray") is not None, reason="xarray installed")
def test_missing_extra_is_named(params):
    """Without the study extra, writing a map names the extra to install."""
    spec = MapSpec((("kp", (1800.0,)),), (("cl", 0.6),))
    m = compute_map(params, spec, engine=SerialEngine())
    with pytest.raises(ImportError, match=r"maglev_core\[study\]"):
        m.to_xarray()
