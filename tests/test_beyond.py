"""Past the boundary (issue 25, part 1): the settled outcome of the nonlinear loop near and past its
critical speed (maglev_core.analysis.beyond, maglev beyond).

Checked, with the core's nonlinear plant closed by the frame laws at 1 kHz (PD 1800/200, C_L 0.6,
whose 1 kHz critical speed is 468.3 km/h; and the static case C_L -0.6, PD 1400/160, 757.0 km/h):
- below it a 0.1 mm heave decays; past it the oscillation saturates into a cycle of about the
  gap (the 560 km/h cycle of 0.75..20.8 mm: amplitude 10 mm within 5 %, at the linear 3.0 Hz
  within 2 %), and the judge of measured records (analysis.observe) agrees;
- past the static boundary the loop drifts (no oscillation) until a magnet reaches the stop or
  loses its hold (a gap beyond 3 nominal gaps);
- the bifurcation rule on given points (sqrt law: supercritical; a finite cycle at once, or
  contact below v*: subcritical; the static mode: static).
The speed where decay turns into growth is tested against v*_T in
tests/test_nonlinear_small_amplitude.py (0.5 %)."""
import json
import subprocess
import sys

import pytest

from maglev_core.analysis.beyond import Outcome, OutcomePoint, bifurcation_kind, outcome, outcomes
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.model import Gains, load_vehicle_params

P = load_vehicle_params()
PD = Gains(1800, 200)


def test_below_the_boundary_a_small_heave_decays():
    o = outcome(P, 0.9 * 468.3, 0.6, 0.0, PD, 1000.0, 1e-4)
    assert o.outcome == "decays" and o.settled and o.linear_growth_rate_per_s < 0


def test_past_the_dynamic_boundary_the_oscillation_saturates_into_a_cycle():
    o = outcome(P, 560.0, 0.6, 0.0, PD, 1000.0, 1e-4)
    assert o.outcome == "limit_cycle" and o.settled
    assert o.amplitude_mm == pytest.approx(10.0, rel=0.05)
    assert o.frequency_hz == pytest.approx(o.linear_frequency_hz, rel=0.02)


def test_past_the_static_boundary_the_loop_drifts_to_the_stop():
    o = outcome(P, 1.2 * 757.0, -0.6, 0.0, Gains(1400, 160), 1000.0, 1e-4)
    assert o.outcome == "drifts" and o.settled and o.magnet is not None
    assert (o.contact_time_s or o.departure_time_s) is not None
    assert o.linear_frequency_hz < 0.05 and o.linear_growth_rate_per_s > 0


def _pt(v, outcome, amp=None, d=0.1):
    return Outcome(speed_kmh=v, disturbance_mm=d, outcome=outcome, settled=True, sim_time_s=10.0,
                   linear_growth_rate_per_s=0.0, linear_frequency_hz=3.0, amplitude_mm=amp)


def test_the_bifurcation_rule():
    v = 500.0
    sqrt_law = [_pt(v * 0.95, "decays")] + [_pt(v * (1 + e), "limit_cycle", 10 * e ** 0.5) for e in
                                             (0.0004, 0.0016, 0.0036)]
    assert bifurcation_kind(sqrt_law, v, "dynamic_instability") == "supercritical"
    at_once = [_pt(v * 0.95, "decays"), _pt(v * 1.01, "limit_cycle", 9.6), _pt(v * 1.05, "limit_cycle", 9.8)]
    assert bifurcation_kind(at_once, v, "dynamic_instability") == "subcritical"
    contact_below = [_pt(v * 0.95, "contact", d=3.0), _pt(v * 1.05, "limit_cycle", 0.2)]
    assert bifurcation_kind(contact_below, v, "dynamic_instability") == "subcritical"
    assert bifurcation_kind(at_once, v, "static_instability") == "static"
    assert bifurcation_kind([_pt(v * 0.95, "decays")], v, "dynamic_instability") == "undetermined"


def test_maglev_beyond_cli():
    cmd = [sys.executable, "-m", "maglev_bringup.cli", "beyond", "--cl", "0.6", "--kp", "1800", "--kd", "200",
           "--control-rate", "1000", "--speeds", "420,560", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["critical_speed_kmh"] == pytest.approx(468.3, abs=0.1) and r["mode"] == "dynamic_instability"
    assert [p["outcome"] for p in r["points"]] == ["decays", "limit_cycle"]
    assert r["bifurcation"] == "subcritical"        # a cycle of about the gap at once
    assert r["largest_decaying_disturbance_mm"] == {"420.0": 0.1}
    bad = subprocess.run(cmd[:-1] + ["--disturbance-mm", "x"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--disturbance-mm" in bad.stderr


@pytest.mark.parametrize("rate", [1000.0, None], ids=["1kHz", "continuous"])
@pytest.mark.parametrize("cl,kp,kd,mode", [(0.6, 1800, 200, "dynamic_instability"),
                                           (-0.6, 1400, 160, "static_instability")],
                         ids=["dynamic", "static"])
def test_the_outcome_turns_from_decays_at_the_critical_speed(cl, kp, kd, mode, rate):
    """Issue 25, part 2, through the outcome itself: 0.5 % below the critical speed (of the 1 kHz
    loop, or of the continuous one: the law evaluated in every RK4 stage) a 0.1 mm heave decays
    (its amplitude measured falling), 0.5 % above it grows (measured rising; the outcome is no
    decay), so the outcome changes within 0.5 % of v*; for the dynamic mode the amplitude's measured
    rate and the frequency are the eigenvalue's within 2 % (the static drift's amplitude still holds
    a slow stable mode of the heave there: its rate is tested by Prony in
    test_nonlinear_small_amplitude.py)."""
    crit = CriticalSpeedSolver(P).critical_speed(cl, 0.0, Gains(kp, kd), rate)
    assert crit.mode == mode
    v = crit.critical_speed_kmh
    below, above = outcomes(P, [OutcomePoint(f * v, cl, 0.0, Gains(kp, kd), 1e-4) for f in (0.995, 1.005)],
                            rate, max_s=40.0)
    assert below.outcome == "decays" and below.amplitude_rate_per_s < 0
    assert above.outcome != "decays" and above.amplitude_rate_per_s > 0
    if mode == "dynamic_instability":    # the oscillation's amplitude grows at the eigenvalue's rate
        for o in (below, above):
            assert o.amplitude_rate_per_s == pytest.approx(o.linear_growth_rate_per_s, rel=0.02)
            assert o.frequency_hz == pytest.approx(o.linear_frequency_hz, rel=0.02)
