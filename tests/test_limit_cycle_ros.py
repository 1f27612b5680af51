"""The issue 25 case over ROS, as a new user would try it: an outside PD controller (1800/200,
written from docs/interfaces.md; tests/test_closed_loop_ros.py's) at 560 km/h with C_L 0.6,
1.2 times the 1 kHz critical speed. The gaps settle into a 3 Hz cycle between about 0.75 and
20.8 mm; summary.json said "observed: stable". It is a dynamic instability, a limit cycle, for
maglev run and for the monitor. The demo's recorded onset is the crossing, and its monitor's table
of what lies past the boundary is the core's for that loop (issue 25, part 5)."""
import pytest

from test_closed_loop_ros import _start_external, _stop, maglev_exe, run, scenario  # noqa: F401

pytestmark = pytest.mark.ros


def test_a_limit_cycle_over_ros_is_a_dynamic_instability(maglev_exe, tmp_path):  # noqa: F811
    ext = _start_external(tmp_path, "good")
    try:
        s, out = run(maglev_exe, tmp_path, scenario(560.0, 0.6, 1800, 200, duration=25.0,
                                                    controller={"type": "external"}, record=True), "cycle")
    finally:
        _stop(ext)
    o = s["observed"]
    assert s["steps"] == 25000
    assert o["verdict"] == "dynamic_instability" and o["limit_cycle"]
    assert 8e-3 < o["amplitude_m"] < 11e-3 and abs(o["frequency_hz"] - 3.0) < 0.2
    assert s["transient"]["min_gap_mm"] < 1.5 and s["transient"]["verdict"] == "margin_violated"
    m = s["monitor"]
    assert m["measured_verdict"] == "dynamic_instability" and m["measured_limit_cycle"]
    assert s["failure_mode"] == "dynamic_instability"
    # an outside controller declares no gains: the monitor cannot know what lies past the boundary
    assert m["past_boundary_status"] == "waiting for the controllers to declare their gains"
    # maglev analyze of the recording: the measured outcome past the boundary is the cycle
    import json
    import subprocess
    a = subprocess.run([maglev_exe, "analyze", str(out / "recording"), "--out", str(out / "report"),
                        "--no-plots", "--quiet", "--json"], capture_output=True, text=True, timeout=300)
    assert a.returncode == 0, a.stderr
    mo = json.loads(a.stdout)["measured_outcome"]
    assert mo["outcome"] == "limit_cycle" and 8.0 < mo["amplitude_mm"] < 11.0
    assert abs(mo["frequency_hz"] - 3.0) < 0.2 and mo["contact_time_s"] is None

def test_the_demo_recordings_onset_is_the_crossing(maglev_exe, tmp_path, repo_root):  # noqa: F811
    """The demo (config/scenarios/demo_ramp_dynamic.yaml: C_L 0.6, kp 1800, kd 200, 380 -> 520
    km/h at 6 km/h/s, 1 kHz) recorded and analysed: the onset maglev analyze reports is the 1 kHz
    critical speed of the core within 1 % (the envelope's minimum; a fit of the growth put it at
    488 km/h, 4 % late)."""
    import json
    import subprocess
    from maglev_core import CriticalSpeedSolver, Gains, load_vehicle_params
    v_T = CriticalSpeedSolver(load_vehicle_params()).critical_speed(0.6, 0.0, Gains(1800, 200), 1000)
    out = tmp_path / "demo"
    p = subprocess.run([maglev_exe, "run", str(repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml"),
                        "--out", str(out), "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    a = subprocess.run([maglev_exe, "analyze", str(out / "recording"), "--out", str(out / "report"),
                        "--no-plots", "--quiet", "--json"], capture_output=True, text=True, timeout=300)
    assert a.returncode == 0, a.stderr
    rep = json.loads(a.stdout)
    assert rep["failure_mode"] == "dynamic_instability"
    assert rep["onset_speed_kmh"] == pytest.approx(v_T.critical_speed_kmh, rel=0.01)
    # 8 s past the crossing the oscillation still grows (at about the linear rate there): said so
    mo = rep["measured_outcome"]
    assert mo["outcome"] == "growing" and mo["growth_rate_per_s"] > 0.02
    # what lies past the boundary for the loop that ran (issue 25, part 5): the core's table
    from maglev_core.analysis.beyond import past_boundary
    m = json.loads((out / "monitor_result.json").read_text())
    want = past_boundary(load_vehicle_params(), 0.6, 0.0, Gains(1800, 200), 1000.0)
    assert m["past_boundary_status"] == "ready" and m["past_boundary_bifurcation"] == want["bifurcation"]
    assert [p["outcome"] for p in m["past_boundary"]] == [p["outcome"] for p in want["points"]]
    for a, b in zip(m["past_boundary"], want["points"]):
        assert a["amplitude_mm"] == pytest.approx(b["amplitude_mm"], abs=1e-9)
