"""Stability maps (issue 12, items 2, 4-7): every map point equals `maglev critical`.

Reference values: Table 1 (C_L 0.6, continuous): kp 1800 kd 200 -> 518.9 km/h,
kp 1400 kd 160 -> 621.4 km/h; 1 kHz sampled: 468.3 and 592.3; Table 2 C_theta 1.2,
kp 1800 kd 260 -> 902.5 km/h magnet lock.
"""
import json

import numpy as np
import pytest

from maglev_core import Gains, load_vehicle_params
from maglev_core.study.engine import LocalEngine, SerialEngine
from maglev_core.modes import MODE_CODE, MODES
from maglev_core.study.maps import MapSpec, compute_map, load_map
from maglev_core.analysis.search import CriticalSpeedSolver

#: the name of the check: relative agreement with the per-point solver (its rtol is 1e-6)
EQUALS_CRITICAL_RTOL = 1e-4


@pytest.fixture(scope="module")
def params():
    return load_vehicle_params()


def _reference(params, spec):
    solver = CriticalSpeedSolver(params, max_speed_kmh=spec.max_speed_kmh)
    v, m = [], []
    from maglev_core.analysis.search import point_gains
    for p in spec.points():
        g = point_gains(p, spec.frame_gains)
        kw = {"delay_samples": p["delay_samples"]} if p["delay_samples"] else {}
        r = solver.critical_speed(p["cl"], p["cth"], g, p["control_rate"], **kw)
        v.append(np.nan if r.critical_speed_kmh is None else r.critical_speed_kmh)
        m.append(MODE_CODE[r.mode])
    return np.array(v).reshape(spec.shape), np.array(m).reshape(spec.shape)


def _assert_equals_critical(params, m):
    v_ref, m_ref = _reference(params, m.spec)
    np.testing.assert_allclose(m.critical_speed_kmh, v_ref, rtol=EQUALS_CRITICAL_RTOL, atol=1e-9,
                               err_msg="map point differs from `maglev critical` at that point")
    bad = np.argwhere(m.mode_code != m_ref)
    assert not len(bad), (f"failure mode differs at {len(bad)} points, e.g. {bad[0]}: "
                          f"{MODES[m.mode_code[tuple(bad[0])]]} vs {MODES[m_ref[tuple(bad[0])]]}")


def test_map_passes_through_table1(params):
    """Item 7: the continuous-loop map for C_L 0.6 passes through Table 1."""
    spec = MapSpec((("kp", (1400.0, 1800.0)), ("kd", (160.0, 200.0))), (("cl", 0.6),))
    m = compute_map(params, spec, engine=SerialEngine())
    assert m.critical_speed_kmh[1, 1] == pytest.approx(518.9, abs=0.05)   # kp 1800 kd 200
    assert m.critical_speed_kmh[0, 0] == pytest.approx(621.4, abs=0.05)   # kp 1400 kd 160
    assert set(m.mode[[0, 1], [0, 1]]) == {"dynamic_instability"}


@pytest.mark.parametrize("rate", [None, 1000.0], ids=["continuous", "1kHz"])
def test_kp_kd_map_equals_critical(params, rate):
    """A (kp, kd) map with dynamic, static and unstable-at-rest regions, point for point."""
    spec = MapSpec((("kp", tuple(np.linspace(800, 2600, 7))), ("kd", tuple(np.linspace(80, 400, 6)))),
                   (("cl", 0.6), ("control_rate", rate)))
    m = compute_map(params, spec, engine=SerialEngine(), chunk_size=17)
    assert {"dynamic_instability", "static_instability"} <= set(m.mode.ravel())
    _assert_equals_critical(params, m)
    if rate:
        # 1 kHz Table 1 entries through the same batched path
        s2 = MapSpec((("kp", (1400.0, 1800.0)),), (("cl", 0.6), ("kd", 160.0), ("control_rate", rate)))
        s3 = MapSpec((("kp", (1800.0,)),), (("cl", 0.6), ("kd", 200.0), ("control_rate", rate)))
        assert compute_map(params, s2, engine=SerialEngine()).critical_speed_kmh[0] == pytest.approx(592.3, abs=0.05)
        assert compute_map(params, s3, engine=SerialEngine()).critical_speed_kmh[0] == pytest.approx(468.3, abs=0.05)


def test_pid_map_modes_follow_continuation_to_pd(params):
    """With k_i the crossing pair is complex, classified by its continuation to k_i = 0 (Fig. 10b)."""
    spec = MapSpec((("kd", (160.0, 200.0, 260.0)), ("ki", (20.0, 200.0, 2000.0))),
                   (("cl", -0.6), ("kp", 1400.0)))
    m = compute_map(params, spec, engine=SerialEngine())
    _assert_equals_critical(params, m)
    assert "static_instability" in set(m.mode.ravel())


def test_pitch_map_magnet_lock_and_bump(params):
    """C_theta map: magnet lock (Table 2 C_theta 1.2, kp 1800 kd 260 -> 902.5 km/h) and the
    kd 230 window the grid steps over (the golden bump check)."""
    spec = MapSpec((("kd", (200.0, 230.0, 260.0)), ("cth", (0.6, 1.2, 1.8))), (("kp", 1800.0),))
    m = compute_map(params, spec, engine=SerialEngine())
    _assert_equals_critical(params, m)
    assert m.mode[2, 1] == "magnet_lock"
    assert m.critical_speed_kmh[2, 1] == pytest.approx(902.5, abs=0.05)


def test_control_rate_and_cl_axes(params):
    spec = MapSpec((("control_rate", (250.0, 500.0, 2000.0)), ("cl", (-0.6, 0.6, 1.2))),
                   (("kp", 1400.0), ("kd", 160.0)))
    m = compute_map(params, spec, engine=SerialEngine())
    _assert_equals_critical(params, m)


def test_frame_gains_and_delay_through_per_point_solver(params):
    """Per-frame gains as the fixed part and a delay axis: the per-point solver's numbers."""
    fg = ((1800.0, 200.0, 0.0), (1700.0, 210.0, 0.0), (1700.0, 210.0, 0.0), (1800.0, 200.0, 0.0))
    spec = MapSpec((("delay_samples", (0, 1)), ("cl", (0.6, 1.0))), (("control_rate", 1000.0),),
                   frame_gains=fg)
    m = compute_map(params, spec, engine=SerialEngine())
    _assert_equals_critical(params, m)
    with pytest.raises(ValueError, match="per-frame gains"):
        MapSpec((("kp", (1.0, 2.0)),), frame_gains=fg)


def test_load_cases_worst_case_and_cut(params):
    """Several load cases: a load_case dimension; worst case is the lowest per point; a cut at
    kd = 200 is the paper's Fig. 11-type curve, equal to `maglev sweep` there."""
    from maglev_core.analysis.sweeps import critical_speed_sweep
    spec = MapSpec((("kp", (1400.0, 1600.0, 1800.0)), ("kd", (160.0, 200.0))), (),
                   load_cases=((0.6, 0.0), (-0.6, 0.0)))
    m = compute_map(params, spec, engine=SerialEngine())
    assert m.critical_speed_kmh.shape == (2, 3, 2)
    w = m.worst_case()
    np.testing.assert_array_equal(w.critical_speed_kmh, np.nanmin(m.critical_speed_kmh, axis=0))
    c = m.cut(load_case=0, kd=200)
    sw = critical_speed_sweep(params, "kp", [1400, 1600, 1800], 0.6, 0.0, Gains(1800, 200))
    np.testing.assert_allclose(c.critical_speed_kmh, [r.critical_speed_kmh for r in sw.results],
                               rtol=EQUALS_CRITICAL_RTOL)


def test_local_engine_equals_serial(params):
    """Item 4: the default engine (worker processes) gives the serial numbers exactly."""
    spec = MapSpec((("kp", tuple(np.linspace(1200, 2000, 5))), ("kd", (150.0, 200.0, 250.0))),
                   (("cl", 0.6), ("control_rate", 1000.0)))
    a = compute_map(params, spec, engine=SerialEngine(), chunk_size=4)
    with LocalEngine(2) as eng:
        b = compute_map(params, spec, engine=eng, chunk_size=4)
    np.testing.assert_array_equal(a.critical_speed_kmh, b.critical_speed_kmh)
    np.testing.assert_array_equal(a.mode_code, b.mode_code)


class _Interrupt(Exception):
    pass


class _StopAfter(SerialEngine):
    """A serial engine that is 'killed' after n chunks."""

    def __init__(self, n):
        self.n = n

    def run(self, func, chunks, progress=None):
        for k, (i, args) in enumerate(chunks):
            if k == self.n:
                raise _Interrupt
            yield i, func(*args)


def test_interrupted_map_resumes(params, tmp_path):
    """Item 4: finished chunks are on disk; a restart computes only the rest, same numbers."""
    spec = MapSpec((("kp", (1400.0, 1600.0, 1800.0, 2000.0)), ("kd", (160.0, 200.0))), (("cl", 0.6),))
    part = tmp_path / "map.nc.partial"
    with pytest.raises(_Interrupt):
        compute_map(params, spec, engine=_StopAfter(2), chunk_size=2, partial_dir=part)
    assert len(list(part.glob("chunk_*.npz"))) == 2
    m = compute_map(params, spec, engine=SerialEngine(), chunk_size=2, partial_dir=part)
    assert m.info["resumed_chunks"] == 2
    full = compute_map(params, spec, engine=SerialEngine(), chunk_size=2)
    np.testing.assert_array_equal(m.critical_speed_kmh, full.critical_speed_kmh)
    assert not part.exists()                     # cleaned up once the map is complete
    other = MapSpec((("kp", (1.0, 2.0)),), (("cl", 0.6),))
    part.mkdir()
    (part / "study.json").write_text(json.dumps({"key": "something else", "n_chunks": 1}))
    with pytest.raises(ValueError, match="different study"):
        compute_map(params, other, engine=SerialEngine(), partial_dir=part)


def test_cli_map_netcdf(tmp_path):
    """Item 6: `maglev map --kp --kd --out FILE.nc`: critical_speed_kmh and mode on (kp, kd)."""
    from maglev_bringup.cli import main
    out = tmp_path / "map.nc"
    rc = main(["map", "--kp", "1400:1800:400", "--kd", "160:200:40", "--cl", "0.6",
               "--operating-speed", "550", "--out", str(out), "--table", str(tmp_path / "map.csv"),
               "--plot", str(tmp_path / "map.png"), "--cut", "kd=200", "--cut-plot",
               str(tmp_path / "cut.png"), "--engine", "serial"])
    assert rc == 0
    ds = load_map(out)
    assert ds["critical_speed_kmh"].dims == ("kp", "kd")
    assert ds["mode"].dims == ("kp", "kd")
    assert float(ds["critical_speed_kmh"].sel(kp=1800, kd=200)) == pytest.approx(518.9, abs=0.05)
    assert str(ds["mode"].sel(kp=1400, kd=160).values) == "dynamic_instability"
    assert float(ds["margin_kmh"].sel(kp=1400, kd=160)) == pytest.approx(621.4 - 550, abs=0.05)
    assert (tmp_path / "map.png").stat().st_size > 10000
    assert (tmp_path / "map.csv").read_text().startswith("kp,kd,critical_speed_kmh,mode")


def test_cli_map_errors(capsys):
    from maglev_bringup.cli import main
    assert main(["map", "--cl", "0.6"]) == 2
    assert "sweep one or two" in capsys.readouterr().err
    assert main(["map", "--kp", "1:3:1", "--kd", "1:3:1", "--ki", "1,2"]) == 2
    assert "at most two" in capsys.readouterr().err
    assert main(["map", "--kp", "1:3:1", "--out", "x.txt"]) == 2
    assert ".nc" in capsys.readouterr().err


def test_fore_aft_mirror_split_keeps_the_spectrum(params):
    """Lift only (C_theta = 0) on the symmetric TR08: the batched search splits every matrix
    into its symmetric and antisymmetric halves; the union of their eigenvalues is the full
    spectrum (continuous and 1 kHz sampled). A pitching moment breaks the symmetry: no split."""
    from maglev_core.analysis import batch
    P = batch._Plant([params] * 2, np.array([0.6, 0.6]), np.zeros(2), 1800.0, 200.0, 0.0)
    assert P.mirror_basis is not None
    idx, q = np.arange(2), np.array([5e3, 2e4])
    for M in (P.continuous(idx, q), P.discrete(idx, q, 1e-3)):
        full = np.sort_complex(np.linalg.eigvals(M))
        ev = batch._Evaluator(P, None)
        split = np.sort_complex(ev._eigvals(M))
        np.testing.assert_allclose(split, full, rtol=1e-8, atol=1e-8)
    assert batch._Plant([params], np.array([0.0]), np.array([1.2]), 1800.0, 200.0, 0.0).mirror_basis is None
