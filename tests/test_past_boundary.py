"""What lies past the boundary, as the monitor reports it (issue 25, part 5): the small table
maglev_core.analysis.beyond.past_boundary computes once per loop (the nonlinear outcome at 1.05,
1.1 and 1.2 of the loop's critical speed after a 0.1 mm heave, and the bifurcation kind), run by
the monitor in a worker process (maglev_monitor.past_worker) and carried in its values, its
message and its result.

Checked, for PD 1800/200 at 1 kHz, C_L 0.6 (v* 468.3 km/h, subcritical: a cycle of about the gap
at once), at 400 km/h:
- the monitor's table is the core's, point for point (outcome, amplitude to 1e-9 mm), and its
  message says what lies past the boundary;
- a table computed for a loop that no longer runs is dropped (the gains changed meanwhile);
- none is computed where the nonlinear table cannot be had (per-frame gains, a continuous loop,
  past_boundary false), each with its reason;
- the static mode (C_L -0.6, PD 1400/160): past its boundary the loop drifts until a magnet loses
  its hold, sooner the faster (time to it falls with speed)."""
import pytest

from maglev_core import model
from maglev_core.analysis.beyond import PAST_RATIOS, past_boundary
from maglev_core.model import Gains, LoopGains, load_vehicle_params
from maglev_monitor.monitor_core import StabilityMonitor
from maglev_monitor.past_worker import PastWorker

P = load_vehicle_params()
PD = Gains(1800, 200)


def _monitor(gains=PD, rate=1000.0, **kw):
    m = StabilityMonitor(P, rate, **kw)
    m.set_loop(gains, rate, 0)
    m.set_load(model.aero_load(P, 400 * model.KMH, 0.6, 0.0))
    m.set_speed(400 * model.KMH)
    m.update_model(0.0)
    return m


@pytest.fixture(scope="module")
def table():
    return past_boundary(P, 0.6, 0.0, PD, 1000.0)


def test_the_core_table_past_the_dynamic_boundary(table):
    assert table["critical_speed_kmh"] == pytest.approx(468.30, abs=0.01)
    assert [p["speed_ratio"] for p in table["points"]] == list(PAST_RATIOS)
    assert all(p["outcome"] == "limit_cycle" and p["settled"] for p in table["points"])
    assert all(8.0 < p["amplitude_mm"] < 11.0 and abs(p["frequency_hz"] - 3.0) < 0.1 for p in table["points"])
    assert table["bifurcation"] == "subcritical"


def test_the_monitor_reports_the_table_of_the_loop_that_runs(table):
    m = _monitor()
    assert m.state.past_status == "computing" and m.past_wanted is not None
    w = PastWorker()
    try:
        w.poll(m)
        assert w.busy and w.jobs == 1
        w.finish(m, timeout=300)
    finally:
        w.close()
    assert m.state.past_status == "ready"
    got = m.values()["past_boundary"]
    assert [p["outcome"] for p in got] == [p["outcome"] for p in table["points"]]
    for a, b in zip(got, table["points"]):
        assert a["amplitude_mm"] == pytest.approx(b["amplitude_mm"], abs=1e-9)
    assert m.values()["past_boundary_bifurcation"] == "subcritical"
    assert "past it (0.1 mm heave): limit cycle of" in m.state.message and "(subcritical)" in m.state.message


def test_a_table_of_a_loop_that_no_longer_runs_is_dropped(table):
    m = _monitor()
    old = m.past_wanted[0]
    m.set_loop(Gains(1700, 200), 1000.0, 0)
    m.update_model(1.0)
    assert m.past_wanted[0] != old and m.state.past_status == "computing"
    assert not m.set_past(old, table)
    assert m.state.past_status == "computing" and m.state.past_table is None


def test_no_table_where_the_nonlinear_loop_cannot_be_had():
    per_frame = LoopGains.per_frame([Gains(1800, 200)] * 3 + [Gains(1700, 200)])
    assert _monitor(per_frame).state.past_status.startswith("not computed: per-frame gains")
    assert _monitor(rate=None).state.past_status.startswith("not computed: a continuous loop")
    off = _monitor(past_boundary=False)
    assert off.state.past_status == "not computed: past_boundary is false" and off.past_wanted is None


def test_past_the_static_boundary_the_loop_drifts_sooner_the_faster():
    t = past_boundary(P, -0.6, 0.0, Gains(1400, 160), 1000.0)
    assert t["mode"] == "static_instability" and t["bifurcation"] == "static"
    times = [p["departure_time_s"] or p["contact_time_s"] for p in t["points"]]
    assert all(p["outcome"] == "drifts" for p in t["points"]) and all(x is not None for x in times)
    assert times[0] > times[1] > times[2]
