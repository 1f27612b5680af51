"""Unsteady aerodynamic events (maglev_core.model.events, maglev_core.analysis.event, maglev event).

Each number is tied to an independent calculation:
- the linear responses against a time integration of the state space (scipy's solve_ivp, rtol
  1e-10) that knows nothing of the discretisation, continuous and sampled with hold and delay;
- a tiny event in the nonlinear plant against the linear response (smallest gap within 1 %);
- a step_ramp settling to the static offset of the loop's static stiffness per magnet,
  k_i k_p / R - k_c (Eq. 6), and to the vehicle's force and moment balance;
- a known event fed forward: no gap moves in the linear continuous loop (to 1e-12 m).
"""
import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from maglev_core import model
from maglev_core.analysis.event import _load_input, event_response, survivable_factor
from maglev_core.errors import EventError, ParameterError
from maglev_core.model import Gains, load_vehicle_params
from maglev_core.model.events import (AeroEvent, event_from_dict, parse_event, preset)

P = load_vehicle_params()
PD = Gains(1800, 200)
V, CL = 400.0, 0.6


def _d(params, ev, t):
    """(dF, dM) of the events at time t, from the coefficients (Eq. 4 by hand)."""
    q = 0.5 * params.rho * (V / 3.6) ** 2
    cl = sum(e.coefficients(t)[0] for e in ev)
    cth = sum(e.coefficients(t)[1] for e in ev)
    return np.array([q * params.A_v * cl, q * params.A_v * params.L_ref * cth])


def test_shapes_follow_their_definitions():
    """one_minus_cos: A/2 (1 - cos 2 pi (t - t0)/tau) on [t0, t0 + tau], 0 outside; step_ramp:
    linear from t0 to A at t0 + tau and held; table: linear between rows, 0 before, last held."""
    e = AeroEvent("one_minus_cos", dcl=0.4, dcth=-0.2, tau=0.5, t0=1.0)
    t = np.array([0.9, 1.0, 1.125, 1.25, 1.5, 1.6])
    cl, cth = e.coefficients(t)
    want = 0.4 / 2 * (1 - np.cos(2 * np.pi * (t - 1.0) / 0.5)) * ((t >= 1.0) & (t <= 1.5))
    np.testing.assert_allclose(cl, want, atol=1e-15)
    np.testing.assert_allclose(cth, -0.5 * want, atol=1e-15)
    assert cl[3] == pytest.approx(0.4)
    r = AeroEvent("step_ramp", dcl=0.3, dcth=0.1, tau=0.2, t0=0.5)
    np.testing.assert_allclose(r.coefficients([0.4, 0.6, 0.7, 9.0])[0], [0, 0.15, 0.3, 0.3], atol=1e-15)
    tab = AeroEvent("table", rows=((0.2, 0.0, 0.0), (0.4, 0.2, -0.1), (0.6, 0.1, 0.0)))
    cl, cth = tab.coefficients([0.1, 0.3, 0.5, 2.0])
    np.testing.assert_allclose(cl, [0, 0.1, 0.15, 0.1], atol=1e-15)
    np.testing.assert_allclose(cth, [0, -0.05, -0.05, 0.0], atol=1e-15)


def test_bad_events_are_named():
    with pytest.raises(EventError, match="unknown shape 'bogus'"):
        parse_event("bogus:1:2:3")
    with pytest.raises(EventError, match="TAU 'x' is not a number"):
        parse_event("one_minus_cos:0.1:0.1:x")
    with pytest.raises(EventError, match="positive duration"):
        parse_event("step_ramp:0.1:0.1:0")
    with pytest.raises(EventError, match="unknown event preset"):
        preset("meteor")
    with pytest.raises(EventError, match=r"aero.events\[0\]: unknown key\(s\) amp"):
        event_from_dict({"shape": "step_ramp", "amp": 1}, "aero.events[0]")
    with pytest.raises(EventError, match="times must increase"):
        AeroEvent("table", rows=((0.1, 0, 0), (0.1, 1, 0)))
    assert parse_event("passing_train:0.5").t0 == 0.5
    assert event_from_dict({"preset": "gust", "known": True}).known


def _closed_loop(params, gains, speed=V, cl=CL, cth=0.0):
    eq = model.equilibrium(params, model.aero_load(params, speed / 3.6, cl, cth))
    return eq, model.state_space(params, eq, gains)


def test_continuous_linear_response_matches_an_integration_of_the_state_space():
    """x' = A_cl x + E d(t) integrated by solve_ivp (rtol 1e-10): every gap within 1e-6 of the
    largest deviation at every output instant (the first-order hold of the load over dt = 0.1 ms
    is the only approximation: O(dt^2), about 3e-7 of it for this 0.1 s pulse)."""
    ev = [preset("passing_train")]
    res = event_response(P, V, CL, 0.0, PD, ev, duration_s=1.5, dt=1e-4)
    _, ss = _closed_loop(P, PD)
    E = _load_input(P)
    sol = solve_ivp(lambda t, x: ss.A_cl @ x + E @ _d(P, ev, t), (0, 1.5), np.zeros(36),
                    t_eval=res.t, rtol=1e-10, atol=1e-14, max_step=2e-3)
    Cs, _ = model.gap_output_matrix(P)
    s = sol.y.T @ Cs.T
    scale = np.max(np.abs(s))
    assert scale > 1e-3                           # a real response: millimetres
    assert np.max(np.abs((res.gap - P.delta0) - s)) < 1e-6 * scale


@pytest.mark.parametrize("delay", [0, 1])
def test_sampled_linear_response_matches_an_integration_with_held_voltages(delay):
    """The plant x' = A x + B u + E d integrated by solve_ivp period by period with the PD
    voltage of the sample D periods before held (the controllers' loop): the gaps at the samples
    within 1e-5 of the largest deviation (the load first-order held over T = 1 ms: O(T^2), about
    3e-6 of it for this 1 s gust)."""
    rate, T = 1000.0, 1e-3
    ev = [preset("gust")]
    speed = 300.0
    res = event_response(P, speed, CL, 0.0, PD, ev, control_rate_hz=rate, delay_samples=delay,
                         duration_s=0.6)
    eq, ss = _closed_loop(P, PD, speed)
    E = _load_input(P)
    Ku = ss.K[20:36, :]
    x = np.zeros(36)
    queue = [np.zeros(16)] * delay
    Cs, _ = model.gap_output_matrix(P)
    gaps = [Cs @ x]
    q = 0.5 * P.rho * (speed / 3.6) ** 2

    def d(t):
        cl, cth = ev[0].coefficients(t)
        return np.array([q * P.A_v * cl, q * P.A_v * P.L_ref * cth])

    for k in range(len(res.t) - 1):
        u = Ku @ x
        queue.append(u)
        u = queue.pop(0)
        uu = np.zeros(36)
        uu[20:36] = u
        sol = solve_ivp(lambda t, y: ss.A @ y + ss.B @ uu + E @ d(t), (k * T, (k + 1) * T), x,
                        rtol=1e-11, atol=1e-15)
        x = sol.y[:, -1]
        gaps.append(Cs @ x)
    s = np.array(gaps)
    scale = np.max(np.abs(s))
    assert scale > 1e-4
    assert np.max(np.abs((res.gap - P.delta0) - s)) < 1e-5 * scale


@pytest.mark.parametrize("gains,cth", [(PD, 0.0), (PD, 0.2), (Gains(1800, 200, 50), 0.0)],
                         ids=["pd", "pd-moment", "pid"])
def test_a_tiny_event_in_the_nonlinear_plant_is_the_linear_response(gains, cth):
    """Amplitude x 1e-3 at 1 kHz: the nonlinear plant's gap deviation due to the event (the run
    with the event less the run without: with a moment the plant starts at the paper's
    equilibrium, Eq. 12, some 30 um from its own) has its extreme within 1 % of the linear
    sampled loop's, at the same magnet (the load held over a period there, first-order held here)."""
    ev = [preset("passing_train").scaled(1e-3)]
    kw = dict(control_rate_hz=1000.0, duration_s=1.5)
    a = event_response(P, 350.0, CL, cth, gains, ev, **kw)
    b = event_response(P, 350.0, CL, cth, gains, ev, plant="nonlinear", **kw)
    b0 = event_response(P, 350.0, CL, cth, gains, [e.scaled(0.0) for e in ev], plant="nonlinear", **kw)
    assert a.stable and b.stable
    sa = a.gap - P.delta0
    sb = b.gap - b0.gap
    assert np.min(sa) < -1e-6
    assert abs(np.min(sb) / np.min(sa) - 1) < 0.01
    assert np.argmin(np.min(sa, axis=0)) == np.argmin(np.min(sb, axis=0))
    if cth == 0.0:                       # no start transient: the verdict's own numbers agree
        assert abs((b.min_gap_m - P.delta0) / (a.min_gap_m - P.delta0) - 1) < 0.01


def test_a_step_ramp_settles_to_the_static_stiffness_offset():
    """A lift increment dF held: every magnet's gap settles to -dF / (16 (k_i k_p / R - k_c))
    (the loop's static stiffness per magnet, Eq. 6 and Eq. 11 with V = R i); a moment increment:
    the settled magnet forces balance it (no net force, moment dM about the car's centre)."""
    ev = [AeroEvent("step_ramp", dcl=0.2, dcth=0.0, tau=0.3)]
    res = event_response(P, V, CL, 0.0, PD, ev, duration_s=80.0, dt=5e-3)
    eq, _ = _closed_loop(P, PD)
    knet = eq.k_i.reshape(-1) * PD.kp / P.R - eq.k_c.reshape(-1)
    dF = model.aero_load(P, V / 3.6, 0.2, 0.0).lift
    np.testing.assert_allclose(res.gap[-1] - P.delta0, -dF / 16 / knet, rtol=1e-6)
    ev = [AeroEvent("step_ramp", dcl=0.0, dcth=0.3, tau=0.3)]
    res = event_response(P, V, CL, 0.0, PD, ev, duration_s=80.0, dt=5e-3)
    dM = model.aero_load(P, V / 3.6, 0.0, 0.3).moment
    df = knet * (res.gap[-1] - P.delta0)              # each magnet's extra upward force, N
    x = P.magnet_x.reshape(-1)
    assert abs(df.sum()) < 1e-6 * dM / np.max(np.abs(x))
    assert df @ x == pytest.approx(dM, rel=1e-6)


def test_a_known_event_is_fed_forward_and_moves_no_gap_in_the_linear_loop():
    """known: true: the feedforward carries the event's load through the car body's suspension:
    the gaps stay at delta0 (1e-12 m) while the currents do the work."""
    ev = [preset("passing_train", known=True), preset("tunnel_entry", known=True)]
    res = event_response(P, V, CL, 0.3, Gains(1800, 200, 500), ev, duration_s=2.0)
    assert np.max(np.abs(res.gap - P.delta0)) < 1e-12
    assert res.max_abs_current_change_a > 0.1
    unknown = event_response(P, V, CL, 0.3, Gains(1800, 200, 500),
                             [replace(e, known=False) for e in ev], duration_s=2.0)
    assert np.max(np.abs(unknown.gap - P.delta0)) > 1e-4


def test_a_known_event_in_the_sampled_and_nonlinear_loops_moves_the_gaps_little():
    """Sampled (the feedforward computed each period from the known load of its start, as the
    controller nodes do) and nonlinear: the known pulse moves the gaps by under 2 % of what it
    does unknown."""
    ev = [preset("passing_train", known=True)]
    kw = dict(control_rate_hz=1000.0, duration_s=1.5)
    for plant in ("linear", "nonlinear"):
        k = event_response(P, V, CL, 0.0, PD, ev, plant=plant, **kw)
        u = event_response(P, V, CL, 0.0, PD, [replace(e, known=False) for e in ev], plant=plant, **kw)
        assert np.max(np.abs(k.gap - P.delta0)) < 0.02 * np.max(np.abs(u.gap - P.delta0)), plant


def test_the_survivable_factor_is_the_linear_ratio():
    """Linear: the gap deviation is linear in the amplitude, so the largest factor is
    (delta0 - min_allowed_gap) / (delta0 - smallest gap at factor 1); the bisection finds it."""
    ev = [preset("passing_train")]
    one = event_response(P, V, CL, 0.0, PD, ev)
    want = (P.delta0 - P.min_allowed_gap) / (P.delta0 - one.min_gap_m)
    got = survivable_factor(P, V, CL, 0.0, PD, ev, rtol=1e-6)
    assert got.factor == pytest.approx(want, rel=1e-5)
    assert got.min_gap_mm_at_factor >= 1e3 * P.min_allowed_gap


def test_verdicts_margin_contact_and_unstable():
    ev = [preset("passing_train")]
    r = event_response(P, V, CL, 0.0, PD, [e.scaled(1.5) for e in ev])
    assert r.verdict == "margin_violated" and 0 < r.min_gap_m < P.min_allowed_gap
    big = event_response(P, V, CL, 0.0, PD, [e.scaled(4.0) for e in ev], control_rate_hz=1000,
                         plant="nonlinear", duration_s=1.0)
    assert big.verdict == "contact" and big.min_gap_m < 2e-4     # on the stop
    fast = event_response(P, 600.0, CL, 0.0, PD, ev, duration_s=1.0)
    assert not fast.stable and fast.verdict == "unstable"


def test_the_choppers_limits_hold_and_are_reported():
    """Vehicle-file limits: the voltage applied never exceeds the limit, the current never the
    current limit; when and where each was first reached is reported; no limits, no report."""
    ev = [preset("passing_train")]
    free = event_response(P, V, CL, 0.0, PD, ev, control_rate_hz=1000, plant="nonlinear", duration_s=1.0)
    assert free.limits == ()
    lim = replace(P, voltage_limit=15.0, current_limit=25.0)
    r = event_response(lim, V, CL, 0.0, PD, ev, control_rate_hz=1000, plant="nonlinear", duration_s=1.0)
    assert np.max(np.abs(r.voltage)) <= 15.0 + 1e-12
    assert np.max(np.abs(r.current)) <= 25.0 + 1e-9
    hits = {h.what: h for h in r.limits}
    assert set(hits) == {"voltage", "current"}
    assert hits["voltage"].t_s >= ev[0].t0 and hits["voltage"].steps > 0
    assert 1 <= hits["voltage"].magnet <= 16
    assert np.max(np.abs(free.voltage)) > 15.0      # the limit did bind


def test_the_vehicle_file_limits_are_checked(tmp_path):
    import yaml
    src = yaml.safe_load(open(P.source))
    src["limits"] = {"min_allowed_gap": {"value": 0.02, "unit": "m"}}
    f = tmp_path / "v.yaml"
    f.write_text(yaml.safe_dump(src))
    with pytest.raises(ParameterError, match="limits.min_allowed_gap.*not below the nominal gap"):
        load_vehicle_params(f)
    src["limits"] = {"voltage_limit": {"value": -5, "unit": "V"}}
    f.write_text(yaml.safe_dump(src))
    with pytest.raises(ParameterError, match="limits.voltage_limit: must be positive"):
        load_vehicle_params(f)
    src["limits"] = {"voltage_limt": 5}
    f.write_text(yaml.safe_dump(src))
    with pytest.raises(ParameterError, match="limits: unknown key.*voltage_limt"):
        load_vehicle_params(f)
    text = open(P.source).read() + "\nlimits:\n  current_limit: 40.0\n"
    f.write_text(text)
    with pytest.raises(ParameterError, match="key 'limits' is given twice"):
        load_vehicle_params(f)


def test_maglev_event_cli_json_and_errors():
    cmd = [sys.executable, "-m", "maglev_bringup.cli", "event", "--speed", "400", "--cl", "0.6",
           "--event", "passing_train", "--kp", "1800", "--kd", "200", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    r = event_response(P, 400.0, 0.6, 0.0, PD, [preset("passing_train")])
    assert s["min_gap_mm"] == pytest.approx(1e3 * r.min_gap_m, rel=1e-12)
    assert s["worst_magnet"] == r.worst_magnet and s["verdict"] == r.verdict
    for key in ("max_gap_mm", "max_abs_current_change_a", "max_abs_voltage_change_v", "t_min_gap_s"):
        assert math.isfinite(s[key])
    bad = subprocess.run(cmd[:-1] + ["--event", "one_minus_cos:0.1:0.1"], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "SHAPE:DCL:DCTH:TAU" in bad.stderr
    nl = subprocess.run(cmd[:-1] + ["--plant", "nonlinear"], capture_output=True, text=True, timeout=120)
    assert nl.returncode == 2 and "give a control rate" in nl.stderr


# ---- the plant's inputs with events (maglev_interfaces.inputs; no DDS: messages built here) ----
def _inputs():
    from test_identity import _Counts
    from maglev_interfaces.inputs import StampedInputs
    c = _Counts()
    return c, StampedInputs(c, lambda f: f == "R", event_topic="/maglev/aero_event")


def test_a_sample_with_events_is_the_load_plus_its_increment_paired_by_stamp():
    """Load, speed and event increment of a stamp, in any order: the plant holds load + increment
    (the load acting), the increment apart; a sample waits for all three parts."""
    from test_identity import MS, load, speed
    c, inp = _inputs()
    inp.add_load(load(0, 100.0, 10.0), 0)
    inp.add_speed(speed(0, 50.0), 0)
    assert inp.t == []                                    # its increment is not there yet
    inp.add_event(load(0, 5.0, -2.0), 0)
    assert inp.t == [0] and inp.loads[0].lift == 105.0 and inp.loads[0].moment == 8.0
    assert inp.events[0].lift == 5.0
    inp.add_event(load(10 * MS, 1.0), 0)
    inp.add_speed(speed(10 * MS, 50.0), 0)
    inp.add_load(load(10 * MS, 100.0), 0)
    assert inp.t == [0, 10 * MS] and inp.loads[1].lift == 101.0 and not c.rejected


def test_an_increment_of_another_run_or_nan_is_not_applied_and_counted():
    from test_identity import MS, load, speed
    c, inp = _inputs()
    inp.add_event(load(0, 9e9, run="other"), 0)
    inp.add_event(load(0, float("nan")), 0)
    inp.add_load(load(0, 100.0), 0)
    inp.add_speed(speed(0, 50.0), 0)
    assert inp.t == []
    assert c.ignored == {("/maglev/aero_event", "another run"): 1}
    assert c.rejected == {("/maglev/aero_event", "non-finite value"): 1}
    for k in range(1, 4):                                 # its increment never comes: dropped
        for add, m in ((inp.add_event, load(k * 10 * MS, 1.0)), (inp.add_speed, speed(k * 10 * MS, 50.0)),
                       (inp.add_load, load(k * 10 * MS, 100.0))):
            add(m, 0)
    assert inp.t == [10 * MS, 20 * MS, 30 * MS]
    assert c.rejected[("/maglev/aero_event", "sample without its pair")] == 1


def test_scenario_events_are_checked_and_given_to_aero_and_plant():
    from maglev_bringup.scenario import ScenarioError, scenario_from_dict
    from maglev_bringup.system import node_parameters
    from maglev_core.model.events import events_from_json
    base = {"duration_s": 1.0, "speed": {"profile": "constant", "kmh": 400.0},
            "aero": {"cl": 0.6, "events": [{"preset": "passing_train", "t0": 0.5},
                                           {"shape": "step_ramp", "dcl": 0.1, "dcth": 0.0, "tau": 0.2}]}}
    sc = scenario_from_dict(base)
    nodes = node_parameters(sc, "")
    assert nodes["plant"][2]["aero_events"] is True
    ev = events_from_json(nodes["aero"][2]["events_json"])
    assert [e.shape for e in ev] == ["one_minus_cos", "step_ramp"] and ev[0].t0 == 0.5
    assert ev[0].dcth == preset("passing_train").dcth
    plain = scenario_from_dict({**base, "aero": {"cl": 0.6}})
    assert "aero_events" not in node_parameters(plain, "")["plant"][2]
    known = scenario_from_dict({**base, "aero": {"cl": 0.6, "events": [{"preset": "gust", "known": True}]}})
    kn = node_parameters(known, "")
    assert kn["controller1"][2]["known_events"] is True and kn["plant"][2]["aero_events"] is True
    assert "known_events" not in nodes["controller1"][2]
    train = {**base, "aero": {"events": [{"preset": "gust", "known": True, "car": 2}]},
             "train": {"cars": [{"cl": 0.6, "cth": 1.0}, {"cl": 0.1, "cth": 0.035}]}}
    with pytest.raises(ScenarioError, match=r"aero.events\[0\].known: true: .*train"):
        scenario_from_dict(train)
    for bad, msg in (([{"preset": "gust", "car": 2}], r"aero.events\[0\].car: 2.*1 car"),
                     ([{"shape": "one_minus_cos", "dcl": 0.1}], "positive duration"),
                     ([], "non-empty list")):
        with pytest.raises(ScenarioError, match=msg):
            scenario_from_dict({**base, "aero": {"cl": 0.6, "events": bad}})
