"""Measured verdicts that see a cycle (issue 25, part 4): a sustained oscillation is judged by its
amplitude as well as its growth (maglev_core.analysis.observe.judge, the one rule of the monitor,
maglev run and maglev analyze).

The case of the issue, from the core's nonlinear plant closed by the frame laws at 1 kHz (the loop
maglev run closes): PD 1800/200 at 560 km/h with C_L 0.6, 1.2 times the 1 kHz critical speed,
settles into a 3 Hz cycle between 0.75 mm and 20.8 mm. Its growth over the window is -0.03 1/s, and
it was judged stable; it is a dynamic instability (a limit cycle of about 10 mm)."""
import numpy as np
import pytest

from maglev_core.analysis.event import event_response, nonlinear_response
from maglev_core.analysis.observe import (DYNAMIC, LIMIT_CYCLE_FRACTION, STABLE, judge,
                                          judge_record)
from maglev_core.model import Gains, load_vehicle_params
from maglev_core.model.events import preset

P = load_vehicle_params()


@pytest.fixture(scope="module")
def cycle_560():
    return nonlinear_response(P, 560.0, 0.6, 0.0, Gains(1800, 200), 1000.0, 25.0, {"z_b1": 1e-4})


def test_the_saturated_cycle_past_the_critical_speed_is_a_dynamic_instability(cycle_560):
    r = cycle_560
    late = r.t > 15.0
    lo, hi = float(r.gap[late].min()), float(r.gap[late].max())
    assert lo < 1.5e-3 and hi > 0.019                       # the 0.75 .. 20.8 mm cycle
    v = judge_record(r.t, r.gap, P.delta0, False, names=r.names)
    assert v.verdict == DYNAMIC and v.limit_cycle
    assert v.growth_rate_per_s < 0.004                      # growth alone says "stable"
    assert v.amplitude_m == pytest.approx((hi - lo) / 2, rel=0.05)
    assert v.frequency_hz == pytest.approx(3.0, abs=0.2)


def test_a_decaying_ring_after_a_pulse_stays_stable():
    """The passing-train pulse at 400 km/h rings at 3 Hz with 4-5 mm, decaying at 0.12 1/s: a
    transient, however large (the run of config/scenarios/passing_train_400.yaml)."""
    r = event_response(P, 400.0, 0.6, 0.0, Gains(1800, 200), [preset("passing_train", t0=0.5)],
                       control_rate_hz=1000.0, plant="nonlinear", duration_s=3.0, load_rate_hz=1000.0)
    v = judge_record(r.t, r.gap, P.delta0, False, names=r.names)
    assert v.verdict == STABLE and not v.limit_cycle
    assert v.amplitude_m > LIMIT_CYCLE_FRACTION * P.delta0      # large: it is the decay that clears it


@pytest.mark.parametrize("amp_mm,decay,want", [(3.0, 0.0, DYNAMIC), (1.5, 0.0, STABLE), (3.0, 0.2, STABLE),
                                               (3.0, -0.01, DYNAMIC)],
                         ids=["3mm-sustained", "1.5mm-sustained", "3mm-decaying", "3mm-slowly-growing"])
def test_the_amplitude_rule_on_synthetic_cycles(amp_mm, decay, want):
    """A sinusoid of 3 Hz on every magnet: sustained above a quarter of the gap (2.5 mm) is a
    limit cycle; below it, or decaying at 0.2 1/s, it is not."""
    t = np.arange(0, 10, 1e-3)
    s = 1e-3 * amp_mm * np.exp(-decay * t) * np.sin(2 * np.pi * 3.0 * t)
    g = P.delta0 + np.tile(s[:, None], (1, 16)) * np.linspace(0.5, 1.0, 16)
    v = judge(t, g, P.delta0, min_amplitude_m=2e-5)
    assert v.verdict == want
    assert v.limit_cycle == (want == DYNAMIC and decay <= 0.0)


def test_the_measured_outcome_past_the_boundary(cycle_560):
    """maglev analyze's measured outcome (analysis.records.measured_outcome, issue 25 part 5), in
    the words of analysis.beyond: the 560 km/h cycle is a limit cycle of its judged amplitude; a
    run that hits the stop (PD 1200/200, C_L 0.6, 1.07 times its 914.6 km/h critical speed, after a
    1 mm heave) is a contact at the time and magnet the core's outcome gives (4.266 s, f4m1: the
    same loop), with the time to contact from the onset."""
    from maglev_core.analysis.beyond import outcome
    from maglev_core.analysis.records import measured_outcome
    r = cycle_560
    v = judge_record(r.t, r.gap, P.delta0, False, names=r.names)
    mo = measured_outcome(v, 1.0)
    assert mo["outcome"] == "limit_cycle" and mo["amplitude_mm"] == pytest.approx(1e3 * v.amplitude_m, rel=1e-12)
    assert mo["contact_time_s"] is None and mo["frequency_hz"] == v.frequency_hz
    speed = 1.07 * 914.6276304069895
    core = outcome(P, speed, 0.6, 0.0, Gains(1200, 200), 1000.0, 1e-3)
    assert core.outcome == "contact"
    hit = nonlinear_response(P, speed, 0.6, 0.0, Gains(1200, 200), 1000.0, core.contact_time_s + 0.5,
                             {"z_b1": 1e-3})
    v = judge_record(hit.t, hit.gap, P.delta0, False, names=hit.names)
    mo = measured_outcome(v, 1.25)
    assert mo["outcome"] == "contact" and mo["magnet"] == core.magnet
    assert mo["contact_time_s"] == pytest.approx(core.contact_time_s, abs=1e-9)
    assert mo["time_to_contact_s"] == pytest.approx(core.contact_time_s - 1.25, abs=1e-9)
    ok = judge_record(r.t[r.t < 2.0], P.delta0 + 0 * r.gap[r.t < 2.0], P.delta0, False, names=r.names)
    assert measured_outcome(ok, None) is None            # a stable (flat) record has none
