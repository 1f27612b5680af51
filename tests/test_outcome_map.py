"""The outcome at scale (issue 25, part 3): many nonlinear loops stepped together
(maglev_core.analysis.batch_loop), outcome maps on the study engines
(maglev_core.study.outcome_map) and ``maglev outcome-map``.

Checked:
- a BatchLoop row is the serial closed loop (analysis.event.ClosedLoop, the frame laws of
  maglev_core.laws on the core's plant): gaps within 1e-9 m over 2 s for PD, PID, a delay of two
  periods, and binding chopper limits (voltage and current: the serial loop reports them hit);
- every point of a map is `outcome()` at that point alone: the same outcome, amplitude and
  times to 1e-9 (mm, s);
- the map does not depend on the engine (serial, two local processes) or the chunking (the same
  outcomes; numbers to 1e-9 relative, as BLAS rounds a wider batch differently), and a map with a
  finished chunk in its partial folder resumes from it to the same arrays, bit for bit;
- speed_ratio places each point at its own critical speed (the point's speed / v* = the ratio to
  1e-12), and a loop unstable at rest has no speed to be a fraction of;
- the CLI's JSON counts every point once, its table holds them, and bad flags name themselves.
Runs are short (max_s 6 s of sim): unsettled points are as good as settled for equality."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from maglev_core import model
from maglev_core.analysis.batch_loop import BatchLoop
from maglev_core.analysis.beyond import outcome
from maglev_core.analysis.event import ClosedLoop
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.model import Gains, load_vehicle_params
from maglev_core.study.engine import LocalEngine, SerialEngine
from maglev_core.study.maps import _PartialStore
from maglev_core.study.outcome_map import (CODE, MAP_OUTCOMES, OutcomeMapSpec, _outcome_chunk,
                                           compute_outcome_map)

P = load_vehicle_params()
MAX_S = 6.0
SPEC = OutcomeMapSpec((("kp", (1600.0, 1800.0)), ("speed_kmh", (400.0, 560.0))), (0.1, 3.0),
                      (("kd", 200.0), ("cl", 0.6)), 1000.0, 0, MAX_S)


def _limited():
    eq = model.equilibrium(P, model.aero_load(P, 400 * model.KMH, 0.6, 0.0))
    return dataclasses.replace(P, voltage_limit=1.05 * P.R * float(eq.current.max()),
                               current_limit=1.1 * float(eq.current.max()))


@pytest.mark.parametrize("case", ["pd", "pid_delay", "limits"])
def test_a_batch_row_is_the_serial_closed_loop(case):
    params = _limited() if case == "limits" else P
    rows = [(400.0, 0.6, 0.0, Gains(1800, 200), 1e-3), (480.0, 0.6, 0.1, Gains(1800, 200), 1e-4),
            (300.0, -0.3, 0.0, Gains(2000, 220, 500 if case == "pid_delay" else 0), 3e-3)]
    d = 2 if case == "pid_delay" else 0
    batch = BatchLoop(params, [r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows],
                      [(r[3].kp, r[3].kd, r[3].ki) for r in rows], 1e-3, d, [r[4] for r in rows])
    loops = [ClosedLoop(params, r[0], r[1], r[2], r[3], 1e-3, d, 1, {"z_b1": r[4]}) for r in rows]
    err = 0.0
    for _ in range(2000):
        g = batch.gaps()
        for i, lp in enumerate(loops):
            err = max(err, float(np.abs(lp.plant.gaps() - g[i]).max()))
            lp.advance(lp.voltages())
        batch.step()
    assert err < 1e-9
    if case == "limits":                 # the limits bind: the comparison covers the clipping
        assert {h.what for lp in loops for h in lp.limits()} == {"voltage", "current"}
    batch.keep([True, False, True])      # dropping a row leaves the others as they were
    assert list(batch.rows) == [0, 2]
    batch.step()
    for lp in (loops[0], loops[2]):
        lp.advance(lp.voltages())
    assert np.abs(batch.gaps() - np.array([loops[0].plant.gaps(), loops[2].plant.gaps()])).max() < 1e-9


@pytest.fixture(scope="module")
def serial_map():
    return compute_outcome_map(P, SPEC, engine=SerialEngine(), chunk_size=3, progress=False)


def test_every_point_of_a_map_is_its_outcome_alone(serial_map):
    a = serial_map.arrays
    for i, p in enumerate(SPEC.points()):
        ix = np.unravel_index(i, SPEC.shape)
        o = outcome(P, p["speed_kmh"], p["cl"], p["cth"], Gains(p["kp"], p["kd"]), 1000.0,
                    1e-3 * p["disturbance_mm"], max_s=MAX_S)
        assert MAP_OUTCOMES[a["outcome"][ix]] == o.outcome
        assert bool(a["settled"][ix]) == o.settled
        for k, v in (("amplitude", o.amplitude_mm), ("contact_time", o.contact_time_s),
                     ("departure_time", o.departure_time_s), ("frequency", o.frequency_hz)):
            if v is None:
                assert np.isnan(a[k][ix]), (k, p)
            else:
                assert a[k][ix] == pytest.approx(v, abs=1e-9), (k, p)
    # the map holds more than one kind of outcome: the comparison is not of like with like
    assert len({int(c) for c in a["outcome"].ravel()}) >= 2


def _same(a, b):
    """The same outcomes (codes, settled, magnet: exactly) and numbers to 1e-9 relative: a chunk's
    width is the batch's, and BLAS rounds a wider product differently (1e-12 of a mm)."""
    for k, v in b.arrays.items():
        if k in ("outcome", "settled", "magnet"):
            np.testing.assert_array_equal(a.arrays[k], v, err_msg=k)
        else:
            np.testing.assert_allclose(a.arrays[k], v, rtol=1e-9, atol=0, equal_nan=True, err_msg=k)


def test_the_map_does_not_depend_on_engine_or_chunking_and_resumes(serial_map, tmp_path):
    with LocalEngine(2) as eng:
        local = compute_outcome_map(P, SPEC, engine=eng, chunk_size=5, progress=False)
    _same(local, serial_map)
    assert local.info["chunks"] == 2 and local.info["engine"].startswith("local")
    # an interrupted map: its first chunk is in the partial folder; the rest is computed
    pts = list(SPEC.points())
    store = _PartialStore(tmp_path / "m.partial", SPEC.key(P), 2)
    store.save(0, _outcome_chunk(P, pts[:5], 1000.0, 0, MAX_S))
    resumed = compute_outcome_map(P, SPEC, engine=SerialEngine(), chunk_size=5,
                                  partial_dir=tmp_path / "m.partial", progress=False)
    assert resumed.info["resumed_chunks"] == 1
    for k, v in local.arrays.items():               # the same chunking: the same bits
        np.testing.assert_array_equal(resumed.arrays[k], v, err_msg=k)
    assert not (tmp_path / "m.partial").exists()      # finished: the folder is gone


def test_speed_ratio_places_each_point_at_its_own_boundary():
    spec = OutcomeMapSpec((("kp", (1500.0, 2100.0)),), (0.1,), (("kd", 200.0), ("cl", 0.6), ("speed_ratio", 1.02)),
                          1000.0, 0, 2.0)
    m = compute_outcome_map(P, spec, engine=SerialEngine(), progress=False)
    v1500 = CriticalSpeedSolver(P).critical_speed(0.6, 0.0, Gains(1500, 200), 1000.0).critical_speed_kmh
    assert m.arrays["critical_speed"][0, 0] == pytest.approx(v1500, rel=1e-12)
    assert m.arrays["speed"][0, 0] == pytest.approx(1.02 * v1500, rel=1e-12)
    # kp 2100 at 1 kHz is unstable at rest: no critical speed to take a fraction of, no run
    assert m.arrays["critical_speed"][1, 0] == 0.0
    assert m.arrays["outcome"][1, 0] == CODE["no_critical_speed"] and np.isnan(m.arrays["speed"][1, 0])
    assert m.to_rows()[1]["outcome"] == "no_critical_speed"


def test_spec_errors_name_the_problem():
    with pytest.raises(ValueError, match="give the speed once"):
        OutcomeMapSpec((("kp", (1.0,)),), (0.1,), (("speed_kmh", 400.0), ("speed_ratio", 1.0)))
    with pytest.raises(ValueError, match="cannot sweep 'control_rate'"):
        OutcomeMapSpec((("control_rate", (100.0,)),), (0.1,), (("speed_kmh", 400.0),))
    with pytest.raises(ValueError, match="disturbances_mm"):
        OutcomeMapSpec((("kp", (1.0,)),), (-1.0,), (("speed_kmh", 400.0),))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "maglev_bringup.cli", "outcome-map", *args],
                          capture_output=True, text=True, timeout=300)


def test_outcome_map_cli(tmp_path, serial_map):
    table = tmp_path / "om.csv"
    out = _cli("--kp", "1600,1800", "--speed", "400,560", "--cl", "0.6", "--disturbance-mm", "0.1,3",
               "--max-time", str(MAX_S), "--engine", "serial", "--table", str(table), "--json")
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s["dims"] == ["kp", "speed_kmh", "disturbance_mm"] and s["points"] == 8
    assert s["outcome_counts"] == serial_map.counts() and sum(s["outcome_counts"].values()) == 8
    lines = table.read_text().strip().splitlines()
    assert len(lines) == 9 and lines[0].startswith("kp,speed_kmh,disturbance_mm,")
    both = _cli("--kp", "1600,1800", "--speed", "400", "--around", "1.0")
    assert both.returncode == 2 and "--speed" in both.stderr and "--around" in both.stderr
    none = _cli("--kp", "1600,1800")
    assert none.returncode == 2 and "give the speed" in none.stderr
    bad = _cli("--kp", "1600,1800", "--around", "1", "--out", str(tmp_path / "m.txt"))
    assert bad.returncode == 2 and "m.txt" in bad.stderr
    rate = _cli("--kp", "1600,1800", "--around", "1", "--continuous", "--control-rate", "500")
    assert rate.returncode == 2 and "--continuous" in rate.stderr and "--control-rate" in rate.stderr
