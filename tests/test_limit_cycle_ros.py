"""The issue 25 case over ROS, as a new user would try it: an outside PD controller (1800/200,
written from docs/interfaces.md; tests/test_closed_loop_ros.py's) at 560 km/h with C_L 0.6,
1.2 times the 1 kHz critical speed. The gaps settle into a 3 Hz cycle between about 0.75 and
20.8 mm; summary.json said "observed: stable". It is a dynamic instability, a limit cycle, for
maglev run and for the monitor."""
import pytest

from test_closed_loop_ros import _start_external, _stop, maglev_exe, run, scenario  # noqa: F401

pytestmark = pytest.mark.ros


def test_a_limit_cycle_over_ros_is_a_dynamic_instability(maglev_exe, tmp_path):  # noqa: F811
    ext = _start_external(tmp_path, "good")
    try:
        s, _ = run(maglev_exe, tmp_path, scenario(560.0, 0.6, 1800, 200, duration=25.0,
                                                  controller={"type": "external"}), "cycle")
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
