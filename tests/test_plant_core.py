"""Plant models and control laws without ROS: the sampled closed loop of the core."""
import numpy as np
import pytest

from maglev_controller.laws import PDLaw, PIDLaw, make_law
from maglev_core import Gains, aero_load, equilibrium, load_vehicle_params, operating_point
from maglev_core.model import AeroLoad
from maglev_core.analysis.observe import dominant_mode, judge
from maglev_core.model.plant import LinearPlant, NonlinearPlant


@pytest.fixture(scope="module")
def p():
    return load_vehicle_params()


def closed_loop(p, plant, speed_kmh, cl, cth, gains, duration, law="pd", T=1e-3):
    load = aero_load(p, speed_kmh / 3.6, cl, cth)
    plant.reset(load, {"z_b1": 1e-4})
    laws = [make_law(law, p, j, gains) for j in range(1, 5)]
    for lw in laws:
        lw.set_load(load)
    n = int(round(duration / T))
    gaps = np.empty((n, 16))
    for k in range(n):
        g, gr = plant.gaps(), plant.gap_rates()
        gaps[k] = g
        v = np.concatenate([laws[j].voltages(g[4 * j:4 * j + 4], gr[4 * j:4 * j + 4], T) for j in range(4)])
        plant.step(v, T)
    return np.arange(n) * T, gaps


def test_nonlinear_plant_rests_at_equilibrium(p):
    """Lift-only load: Eq. 13's equilibrium with R*I0 feedforward is an exact equilibrium."""
    pl = NonlinearPlant(p)
    t, g = closed_loop(p, pl, 450.0, 0.6, 0.0, Gains(1800, 200), 1.0)
    pl2 = NonlinearPlant(p)
    load = aero_load(p, 450 / 3.6, 0.6, 0.0)
    pl2.reset(load)
    laws = [PDLaw(p, j, Gains(1800, 200)) for j in range(1, 5)]
    for lw in laws:
        lw.set_load(load)
    for _ in range(500):
        gg, gr = pl2.gaps(), pl2.gap_rates()
        pl2.step(np.concatenate([laws[j].voltages(gg[4 * j:4 * j + 4], gr[4 * j:4 * j + 4], 1e-3)
                                 for j in range(4)]), 1e-3)
    assert np.max(np.abs(pl2.gaps() - p.delta0)) < 1e-9
    eq = equilibrium(p, load)
    assert np.allclose(pl2.currents(), eq.current.reshape(-1), rtol=1e-9)


@pytest.mark.parametrize("kind", ["nonlinear", "linear"])
def test_sampled_boundary_dynamic(p, kind):
    """ERRATA sampled table (1 kHz, C_L 0.6, kp 1800, kd 200: 468.3 km/h): decays at 0.97, grows at 1.03."""
    out = {}
    for f in (0.97, 1.03):
        plant = NonlinearPlant(p) if kind == "nonlinear" else LinearPlant(p)
        t, g = closed_loop(p, plant, f * 468.3, 0.6, 0.0, Gains(1800, 200), 15.0)
        out[f] = judge(t, g, p.delta0)
    assert out[0.97].verdict == "stable"
    assert out[1.03].verdict == "dynamic_instability"
    ev = operating_point(p, 1.03 * 468.3, 0.6, 0.0, Gains(1800, 200), 1000).critical
    assert out[1.03].growth_rate_per_s == pytest.approx(ev.growth_rate, rel=0.1)
    assert out[1.03].frequency_hz == pytest.approx(ev.frequency_hz, rel=0.1)


def test_linear_plant_matches_sampled_eigenvalue_closely(p):
    """The linear plant closed by the PD laws is exactly the sampled loop of the core."""
    plant = LinearPlant(p)
    t, g = closed_loop(p, plant, 1.03 * 757.0, -0.6, 0.0, Gains(1400, 160), 15.0)
    v = judge(t, g, p.delta0)
    ev = operating_point(p, 1.03 * 757.0, -0.6, 0.0, Gains(1400, 160), 1000).critical
    assert v.verdict == "static_instability"
    assert v.growth_rate_per_s == pytest.approx(ev.growth_rate, rel=0.02)


def test_magnet_lock_physically_at_the_stop(p):
    """C_theta 1.2, kp 1800, kd 260 above the 902.5 km/h of Eq. 14: the rear magnet pulls itself onto the rail."""
    plant = NonlinearPlant(p)
    t, g = closed_loop(p, plant, 930.0, 0.0, 1.2, Gains(1800, 260), 0.6)
    assert plant.at_stop().any()
    assert plant.at_stop()[15]          # f4m4, the magnet whose F_m0 went negative first
    v = judge(t, g, p.delta0, names=p.magnet_names())
    assert v.verdict == "magnet_lock" and "f4m4" in v.locked_magnets
    assert np.min(g) > -1e-3            # the stop holds (no deep penetration)


def test_below_lock_speed_no_lock(p):
    plant = NonlinearPlant(p)
    closed_loop(p, plant, 880.0, 0.0, 1.2, Gains(1800, 260), 3.0)
    assert not plant.at_stop().any()


def test_pid_law_integrates_forward_euler(p):
    law = PIDLaw(p, 2, Gains(1000, 100, 50))
    law.set_load(AeroLoad(0.0, 0.0))
    g = np.full(4, p.delta0 + 1e-3)
    v1 = law.voltages(g, np.zeros(4), 1e-3)
    v2 = law.voltages(g, np.zeros(4), 1e-3)
    assert np.allclose(v2 - v1, 50 * 1e-3 * 1e-3)   # ki * (T * e) added after the first output
    law.reset()
    assert np.allclose(law.voltages(g, np.zeros(4), 1e-3), v1)


def test_laws_reject_bad_frame(p):
    with pytest.raises(ValueError, match="frame must be 1..4"):
        PDLaw(p, 5, Gains(1800, 200))
    with pytest.raises(ValueError, match="unknown control law"):
        make_law("lqr", p, 1, Gains(1, 1))


def test_dominant_mode_recovers_a_known_signal():
    t = np.arange(0, 10, 1e-3)
    x = np.column_stack([1e-4 * np.exp(0.05 * t) * np.cos(2 * np.pi * 3.0 * t + ph) for ph in (0, 1, 2)])
    est = dominant_mode(t, x)
    assert est.growth_rate_per_s == pytest.approx(0.05, rel=1e-3)
    assert est.frequency_hz == pytest.approx(3.0, rel=1e-4)


def test_contact_with_the_stop_reports_the_approach(p):
    """A magnet at the stop is magnet lock from the gaps alone, and the verdict carries the
    approach: a 3 Hz oscillation growing at 0.8 1/s until magnets touch the rail."""
    t = np.arange(0, 8, 1e-3)
    osc = 1e-4 * np.exp(0.8 * t) * np.cos(2 * np.pi * 3.0 * t)
    g = np.clip(p.delta0 + np.column_stack([osc * (1 + 0.1 * i) for i in range(16)]), 0.0, None)
    v = judge(t, g, p.delta0, names=p.magnet_names())
    assert v.verdict == "magnet_lock"
    assert v.growth_rate_per_s == pytest.approx(0.8, rel=0.05)
    assert v.frequency_hz == pytest.approx(3.0, rel=0.02)
    assert v.contact_time_s == v.onset_time_s and v.locked_magnets
    # a monotone approach to the stop stays magnet lock
    drift = p.delta0 * (1 - np.clip(t / 6.0, 0, 1) ** 3)
    v2 = judge(t, np.column_stack([drift] * 16), p.delta0, names=p.magnet_names())
    assert v2.verdict == "magnet_lock" and v2.onset_time_s == v2.contact_time_s
