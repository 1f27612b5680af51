"""Fault detection and isolation without ROS (maglev_core.analysis.fault_isolation): the flux
observer on the core's nonlinear plant, closed by the frame laws as the ROS nodes close it, with
the faults applied as the plant node applies them (maglev_core.faults).

Issue checks: a sensor bias of 0.5 mm on any one of the 16 magnets is isolated to that magnet
within 0.5 s of sim time (estimate within 2 %); no part is named over a 60 s fault-free run at the
demo's ramp rate (6 km/h per s, 100 to 460 km/h, below the 468.3 km/h boundary) over a German
low-disturbance guideway (scaled 0.3: the full spectrum puts a magnet on the stop in the first
20 ms, the plant's abrupt start on it)."""
import numpy as np
import pytest

from maglev_core import model
from maglev_core.analysis.fault_isolation import FaultDetector
from maglev_core.faults import FaultSchedule, faults_from_list
from maglev_core.laws import PDLaw
from maglev_core.model.plant import NonlinearPlant

G = model.Gains(1800.0, 200.0)
T = 1e-3


@pytest.fixture(scope="module")
def p():
    return model.load_vehicle_params()


def closed_loop(p, faults, duration, v0=380.0, rate=6.0, vmax=520.0, guideway=None, cl=0.6):
    """Findings of the detector over a run of the nonlinear plant and the PD laws; the faults as
    the plant node applies them (open coils, measured gaps, a silent frame's held voltages) and
    the controllers' hold of a missing reading."""
    plant = NonlinearPlant(p)
    if guideway is not None:
        from maglev_core.ride import guideway as gw
        spec = gw.parse_spec(guideway, "test", "guideway.")
        plant.set_guideway(gw.plant_profile(spec, p, duration_s=duration, max_speed_mps=vmax / 3.6))
    speed = lambda t: min(v0 + rate * t, vmax)  # noqa: E731
    load = model.aero_load(p, speed(0.0) / 3.6, cl, 0.0)
    plant.reset(load, {"z_b1": 1e-4})
    plant.set_speed(speed(0.0) / 3.6)
    laws = [PDLaw(p, j, G) for j in range(1, 5)]
    for law in laws:
        law.set_load(load)
    sched = FaultSchedule(faults_from_list(faults))
    fd = FaultDetector(p, T)
    held = plant.gaps(), plant.gap_rates()
    v_held = None
    # what the currents message of step k carries: the voltages over the step before, and the
    # answer they carried out (the equilibrium's before the first step)
    last_applied = last_command = p.R * plant.currents()
    for k in range(int(round(duration / T))):
        t = k * T
        if k % 10 == 0:                           # the aero node's 100 Hz samples
            load = model.aero_load(p, speed(t) / 3.6, cl, 0.0)
            plant.set_load(load)
            plant.set_speed(speed(t) / 3.6)
            for law in laws:
                law.set_load(load)
        for f in sched.begin_step(t, plant.gaps()):
            if f.type == "magnet_out":
                plant.open_coil(f.index)
        g, r = sched.measure(plant.gaps(), plant.gap_rates())
        miss = np.isnan(g) | np.isnan(r)
        gc, rc = np.where(miss, held[0], g), np.where(miss, held[1], r)
        held = gc, rc
        fd.step(t, g, r, plant.currents(), last_applied, last_command)
        V = np.concatenate([laws[j].voltages(gc[4 * j:4 * j + 4], rc[4 * j:4 * j + 4], T) for j in range(4)])
        applied = V.copy()
        if v_held is not None:
            for j in range(1, 5):
                if sched.silent(j):
                    applied[4 * (j - 1):4 * j] = v_held[4 * (j - 1):4 * j]
        v_held = applied
        last_applied, last_command = applied, V
        plant.step(applied, T)
    return fd.findings


@pytest.mark.parametrize("magnet", range(16))
def test_a_half_millimetre_bias_is_isolated_within_half_a_second(p, magnet):
    name = p.magnet_names()[magnet]
    found = closed_loop(p, [{"t_s": 2.0, "type": "sensor_bias", "target": name, "bias_m": 5e-4}], 2.6)
    assert [(f.part, f.kind) for f in found] == [(name, "sensor_bias")], found
    f = found[0]
    assert 2.0 < f.detected_t_s <= 2.5
    assert f.estimate == pytest.approx(5e-4, rel=0.02)


def test_no_false_alarm_over_a_minute_on_a_guideway(p):
    found = closed_loop(p, [], 60.0, v0=100.0, vmax=460.0,
                        guideway={"spectrum": "german_low", "band_m": [1, 200], "scale": 0.3, "seed": 1})
    assert found == []


@pytest.mark.parametrize("fault,kind,estimate,within_s", [
    ({"type": "sensor_noise", "target": "f2m2", "rms_m": 1e-4, "seed": 3}, "sensor_noise", 1e-4, 0.5),
    ({"type": "sensor_stuck", "target": "f3m1"}, "sensor_stuck", None, 0.5),
    ({"type": "sensor_dropout", "target": "f4m3"}, "sensor_dropout", None, 0.5),
    ({"type": "magnet_out", "target": "f2m4", "reported": False}, "magnet_out", None, 0.5),
    # the coils given other voltages than their controller answered, a window long
    ({"type": "controller_silent", "target": "f3"}, "controller", None, 0.5),
])
def test_each_kind_is_named_for_its_part(p, fault, kind, estimate, within_s):
    found = closed_loop(p, [{"t_s": 1.0, **fault}], 1.0 + within_s + 0.1)
    assert found, "nothing found"
    f = found[0]
    assert (f.part, f.kind) == (fault["target"], kind), found
    assert 1.0 <= f.detected_t_s <= 1.0 + within_s
    if estimate is not None:
        assert f.estimate == pytest.approx(estimate, rel=0.25)
    if kind == "sensor_stuck":
        assert f.estimate > 0.0
