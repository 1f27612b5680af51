"""No early alarms from the measurement (issue 11, item 4), in a closed loop without ROS.

The nonlinear plant of the core and the PD law of the controllers close the 1 kHz loop
in-process; the monitor core gets what the node gets (gaps at every step, speed and load at
100 Hz). A measured failure must mean that the loop itself diverges, not that the gaps follow
a changing load: on a ramp through a boundary the measurement never flags before 0.99 of the
critical speed, with declared gains the first failure is within 1 % of it, and a ramp that
ends at 0.97 of it flags nothing.

Boundaries (1 kHz loop): static, C_L -0.6, kp 1400 / kd 160: 757.0 km/h (Table 1 / ERRATA
sampled table); dynamic, C_L 0.6, kp 1800 / kd 200: 468.3 km/h (ERRATA sampled table).
"""
import numpy as np
import pytest

from maglev_controller.laws import PDLaw
from maglev_core import aero_load, load_vehicle_params
from maglev_core.model import Gains
from maglev_core.model.plant import NonlinearPlant
from maglev_monitor.monitor_core import StabilityMonitor

T = 1e-3
AERO_STEPS = 10       # the aero node's 100 Hz


@pytest.fixture(scope="module")
def p():
    return load_vehicle_params()


def closed_loop_ramp(p, cl, gains, v0, v1, rate_kmh_per_s, hold_s, monitors):
    """Run the loop from v0 to v1 at the rate, then hold v1; feed every monitor."""
    plant = NonlinearPlant(p)
    laws = [PDLaw(p, j, gains) for j in range(1, 5)]
    load = aero_load(p, v0 / 3.6, cl, 0.0)
    plant.reset(load, {"z_b1": 1e-4})
    n = int(round(((v1 - v0) / rate_kmh_per_s + hold_s) / T))
    for k in range(n):
        t = k * T
        if k % AERO_STEPS == 0:
            v = min(v0 + rate_kmh_per_s * t, v1)
            load = aero_load(p, v / 3.6, cl, 0.0)
            plant.set_load(load)
            for law in laws:
                law.set_load(load)
            for m in monitors:
                m.set_speed(v / 3.6)
                m.set_load(load)
        g, r = plant.gaps(), plant.gap_rates()
        u = np.concatenate([law.voltages(g[4 * j:4 * j + 4], r[4 * j:4 * j + 4], T)
                            for j, law in enumerate(laws)])
        for m in monitors:
            m.add_gaps(t, g)
            m.update_model(t)
            m.judge_measurement(t)
        plant.step(u, T)
        if not plant.is_finite() or plant.min_gap() <= 0.0 or plant.min_gap() > 0.03:
            break           # diverged: the run is over, as the plant node would stop it
    return monitors


def _monitors(p, gains):
    declared = StabilityMonitor(p, 1000.0)
    declared.set_gains(gains)
    return declared, StabilityMonitor(p, 1000.0)        # and one with nothing declared


@pytest.mark.parametrize("case,cl,kp,kd,v_star,mode,v0,v1,rate", [
    ("static boundary 757.0 (C_L -0.6, kp 1400 kd 160), 4 km/h per s", -0.6, 1400, 160, 757.0,
     "static_instability", 735.0, 800.0, 4.0),
    ("static boundary 757.0 (C_L -0.6, kp 1400 kd 160), 10 km/h per s", -0.6, 1400, 160, 757.0,
     "static_instability", 700.0, 820.0, 10.0),
    ("dynamic boundary 468.3 (C_L 0.6, kp 1800 kd 200), 4 km/h per s", 0.6, 1800, 200, 468.3,
     "dynamic_instability", 450.0, 490.0, 4.0),
])
def test_ramp_through_a_boundary(p, case, cl, kp, kd, v_star, mode, v0, v1, rate):
    declared, blind = closed_loop_ramp(p, cl, Gains(kp, kd), v0, v1, rate, 4.0,
                                       _monitors(p, Gains(kp, kd)))
    f = declared.state.first_failure
    assert f is not None and f.mode == mode, case
    assert f.speed_kmh == pytest.approx(v_star, rel=0.01), case
    # no monitor's measurement ever flagged a failure before 0.99 v*
    for m in (declared, blind):
        first = m.state.first_failure
        if first is not None and first.source == "measurement":
            assert first.speed_kmh >= 0.99 * v_star, case
    # without any declaration the measurement alone still names the mode once it is clear
    g = blind.state.first_failure
    assert g is not None and g.mode == mode and g.source == "measurement", case


def test_fast_ramp_that_ends_below_the_boundary_flags_nothing(p):
    """C_L -0.6, kp 1400 kd 160: 600 to 734.3 km/h (0.97 of 757.0) at 10 km/h per s, then held:
    the load rises fast and the gaps follow it, but the loop never diverges."""
    declared, blind = closed_loop_ramp(p, -0.6, Gains(1400, 160), 600.0, 0.97 * 757.0, 10.0, 4.0,
                                       _monitors(p, Gains(1400, 160)))
    assert declared.state.first_failure is None
    assert blind.state.first_failure is None
    assert blind.state.measured_verdict == "stable"
