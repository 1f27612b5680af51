"""Per-frame (and per-magnet) gains and computation delay in the analysis core (issue 11).

Reference cases (issue 11, "Reference values"):
- per-frame gains, frames 1-2 kp 1800 / kd 200, frames 3-4 kp 1400 / kd 160, C_L 0.6:
  625.6 km/h continuous, 594.3 km/h at 1 kHz (dynamic instability);
- one sample of computation delay, 1 kHz, C_L 0.6, kp 1800 / kd 200: 332.2 km/h.
"""
import json
import subprocess

import numpy as np
import pytest

from maglev_core import model
from maglev_core.analysis import eigen, search as stability
from maglev_core.model import Gains, LoopGains, loop_gains, simplify_gains
from maglev_core.model.params import load_vehicle_params
from maglev_core.analysis.response import closed_loop_transition, linear_response
from maglev_bringup.scenario import ScenarioError, scenario_from_dict
from maglev_core.modes import DYNAMIC, STATIC
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.analysis.sweeps import critical_speed_sweep, eigenvalue_locus

REL_TOL = 1e-3
FRONT_REAR = LoopGains.per_frame([Gains(1800, 200)] * 2 + [Gains(1400, 160)] * 2)


@pytest.fixture(scope="module")
def params():
    return load_vehicle_params()


@pytest.mark.parametrize("case,rate,delay,expected", [
    ("issue 11 per-frame 1800/200 front, 1400/160 rear, C_L 0.6, continuous", None, 0, 625.6),
    ("issue 11 per-frame 1800/200 front, 1400/160 rear, C_L 0.6, 1 kHz", 1000, 0, 594.3),
])
def test_per_frame_reference(params, case, rate, delay, expected):
    r = CriticalSpeedSolver(params).critical_speed(0.6, 0.0, FRONT_REAR, rate, delay)
    assert r.critical_speed_kmh == pytest.approx(expected, rel=REL_TOL), case
    assert r.mode == DYNAMIC
    assert r.to_dict()["frame_gains"] == [[1800, 200, 0]] * 2 + [[1400, 160, 0]] * 2


def test_one_sample_delay_reference(params):
    """issue 11: 1 kHz, d = 1, C_L 0.6, kp 1800 / kd 200 -> 332.2 km/h (not 468.3 with d = 0)."""
    s = CriticalSpeedSolver(params)
    r = s.critical_speed(0.6, 0.0, Gains(1800, 200), 1000, 1)
    assert r.critical_speed_kmh == pytest.approx(332.2, rel=REL_TOL)
    assert r.mode == DYNAMIC and r.delay_samples == 1
    assert s.critical_speed(0.6, 0.0, Gains(1800, 200), 1000, 0).critical_speed_kmh == pytest.approx(
        468.3, rel=REL_TOL)        # ERRATA sampled table, 1 kHz, no delay


def test_more_delay_is_never_safer(params):
    s = CriticalSpeedSolver(params)
    v = [s.critical_speed(0.6, 0.0, Gains(1800, 200), 1000, d).critical_speed_kmh for d in range(4)]
    assert v == sorted(v, reverse=True) and v[3] < v[0]


def test_uniform_gains_either_way_give_identical_numbers(params):
    """The short form and a uniform LoopGains are the same computation, bit for bit."""
    g = Gains(1800, 200, 50)
    for rate in (None, 1000):
        a = CriticalSpeedSolver(params).critical_speed(-0.6, 0.0, g, rate)
        b = CriticalSpeedSolver(params).critical_speed(-0.6, 0.0, LoopGains.uniform(g), rate)
        assert a.critical_speed_kmh == b.critical_speed_kmh and a.mode == b.mode
    assert simplify_gains(LoopGains.per_frame([g] * 4)) == g
    assert loop_gains(g).frames == (g,) * 4


def _spectra_agree(params, gains, rate, delay):
    """Every eigenvalue of the reduced loop is one of the full 36-state model's (Eq. 15 with
    the gains row by row), and the full spectrum is the reduced one plus the structural modes."""
    eq = model.equilibrium(params, model.aero_load(params, 450 / 3.6, 0.6, 0.3))
    ea = eigen.eigen_analysis(params, eq, gains, None if rate is None else 1.0 / rate, delay)
    F, _, _ = closed_loop_transition(params, 450, 0.6, 0.3, gains, rate, 1e-3, delay)
    full = np.linalg.eigvals(F)
    red = np.exp(ea.eigenvalues * 1e-3) if rate is None else ea.z
    struct = model.structural_eigenvalues(params, gains, None if rate is None else 1.0 / rate, delay)
    struct = np.exp(struct * 1e-3) if rate is None else struct
    both = np.concatenate([red, struct])
    assert len(both) == len(full)
    assert max(np.min(np.abs(full - z)) for z in red) < 1e-9
    assert max(np.min(np.abs(both - z)) for z in full) < 1e-6


@pytest.mark.parametrize("name,gains", [
    ("per-frame PD", FRONT_REAR),
    ("PID on frames 1-2 only", LoopGains.per_frame([Gains(1800, 200, 50)] * 2 + [Gains(1400, 160)] * 2)),
    ("per-magnet PID", LoopGains(tuple(np.linspace(1400, 1800, 16)), tuple(np.linspace(160, 220, 16)),
                                 tuple(np.linspace(0, 60, 16)))),
    ("uniform PID", Gains(1800, 200, 50)),
])
@pytest.mark.parametrize("rate,delay", [(None, 0), (1000, 0), (1000, 1), (1000, 2)])
def test_reduced_loop_has_the_spectrum_of_eq15(params, name, gains, rate, delay):
    _spectra_agree(params, gains, rate, delay)


def test_delay_needs_sampled_control(params):
    with pytest.raises(ValueError, match="sampled control"):
        CriticalSpeedSolver(params).critical_speed(0.6, 0.0, Gains(1800, 200), None, 1)
    with pytest.raises(ValueError, match="whole number"):
        CriticalSpeedSolver(params).critical_speed(0.6, 0.0, Gains(1800, 200), 1000, -1)


def test_sweeps_locus_response_take_per_frame_gains_and_delay(params):
    sw = critical_speed_sweep(params, "delay_samples", [0, 1], 0.6, 0.0, Gains(1800, 200), 1000)
    assert [r.critical_speed_kmh for r in sw.results] == pytest.approx([468.3, 332.2], rel=REL_TOL)
    kp = critical_speed_sweep(params, "kp", [1800], 0.6, 0.0, FRONT_REAR)
    # kp 1800 on every frame, the rear frames keep kd 160
    assert kp.results[0].gains.frames[3] == Gains(1800, 160)
    loc = eigenvalue_locus(params, [300, 340], 0.6, 0.0, Gains(1800, 200), 1000, delay_samples=1)
    assert loc.largest_real_part[0] < 0 < loc.largest_real_part[1]     # 332.2 lies between
    r = linear_response(params, 340, 0.6, 0.0, Gains(1800, 200), 8.0, control_rate_hz=1000,
                        delay_samples=1)
    assert r.envelope_growth_rate(5) > 0 and r.delay_samples == 1


def test_pid_static_mode_is_classified_static_at_the_operating_point(params):
    """config/scenarios/pid_static.yaml (PID ki 50, C_L -0.6, kp 1400 kd 160, 770 km/h): the
    slow unstable pair is the static mode of Fig. 10b, as the critical-speed search says."""
    ea = eigen.operating_point(params, 770.0, -0.6, 0.0, Gains(1400, 160, 50), 1000)
    assert ea.largest_real_part > 0 and ea.critical.is_oscillatory
    assert ea.failure_mode == STATIC
    r = CriticalSpeedSolver(params).critical_speed(-0.6, 0.0, Gains(1400, 160, 50), 1000)
    assert r.mode == STATIC


def test_scenario_frames_and_delay():
    sc = scenario_from_dict({"duration_s": 1, "speed": {"profile": "constant", "kmh": 400},
                             "controller": {"type": "pd", "delay_samples": 1,
                                            "frames": [{"kp": 1800, "kd": 200}] * 2
                                            + [{"kp": 1400, "kd": 160}] * 2}}, "s.yaml")
    assert sc.delay_samples == 1 and sc.gains == FRONT_REAR
    base = {"duration_s": 1, "speed": {"profile": "constant", "kmh": 400}}
    for ctl, key in (({"frames": [{"kp": 1}] * 3}, "controller.frames"),
                     ({"frames": [{"kp": 1, "kx": 2}] * 4}, "controller.frames[0].kx"),
                     ({"frames": [{"ki": 5}] * 4}, "controller.frames[0].ki"),
                     ({"delay_samples": 0.5}, "controller.delay_samples")):
        with pytest.raises(ScenarioError, match=key.replace("[", r"\[").replace("]", r"\]")):
            scenario_from_dict({**base, "controller": ctl}, "s.yaml")


def test_cli_frame_gains_and_delay(install_dir):
    exe = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    out = subprocess.run([exe, "critical", "--cl", "0.6", "--frame-gains",
                          "1800/200,1800/200,1400/160,1400/160", "--control-rate", "1000", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["critical_speed_kmh"] == pytest.approx(594.3, rel=REL_TOL)
    assert d["continuous_critical_speed_kmh"] == pytest.approx(625.6, rel=REL_TOL)
    bad = subprocess.run([exe, "critical", "--cl", "0.6", "--delay-samples", "1"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--control-rate" in bad.stderr
    bad = subprocess.run([exe, "critical", "--frame-gains", "1800/200,1400/160"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "4 comma-separated" in bad.stderr


def _count_eigen_solves(monkeypatch, solver):
    """Wrap ``solver._eigs``, the search's eigenvalue evaluation: the list returned gets one
    entry per eigen-solve."""
    calls = []
    inner = solver._eigs

    def counted(*args, **kwargs):
        calls.append(args)
        return inner(*args, **kwargs)
    monkeypatch.setattr(solver, "_eigs", counted)
    return calls


@pytest.mark.parametrize("rate", [None, 1000])
def test_solver_cache_answers_a_repeat_without_eigen_solves(params, monkeypatch, rate):
    """A repeated configuration (or the same load direction at another scale) is answered from
    the cache, with no new eigen-solve, and equals what a solver that cannot cache (an LRU of
    size 0) computes afresh on every call."""
    g = Gains(1800, 200)
    s = CriticalSpeedSolver(params)
    calls = _count_eigen_solves(monkeypatch, s)
    first = s.critical_speed(0.6, 0.0, g, rate)
    searched = len(calls)
    assert searched > 0                                  # the counter sees the search
    second = s.critical_speed(0.6, 0.0, g, rate)
    scaled = s.critical_speed(1.2, 0.0, g, rate)         # same direction: same critical load
    assert len(calls) == searched
    assert scaled.critical_speed_kmh == pytest.approx(first.critical_speed_kmh / np.sqrt(2), rel=1e-12)

    uncached = CriticalSpeedSolver(params)
    uncached._cache = stability._LRU(0)
    ucalls = _count_eigen_solves(monkeypatch, uncached)
    a = uncached.critical_speed(0.6, 0.0, g, rate)
    b = uncached.critical_speed(0.6, 0.0, g, rate)
    assert len(ucalls) == 2 * searched                   # without the cache each call searches
    assert first == second == a == b
    assert first.critical_speed_kmh == pytest.approx(518.9 if rate is None else 468.3, rel=REL_TOL)


def test_solver_caches_are_bounded_and_evict_the_least_recently_used(params, monkeypatch):
    """A long-lived solver (the monitor's) forgets old gain sets and loads: each cache holds at
    most CACHE_SIZE entries and drops the least recently used first (shown with CACHE_SIZE 3)."""
    s = CriticalSpeedSolver(params)
    assert s._cache.size == s._builders.size == s._slopes.size == stability.CACHE_SIZE
    monkeypatch.setattr(stability, "CACHE_SIZE", 3)
    s = CriticalSpeedSolver(params)
    calls = _count_eigen_solves(monkeypatch, s)

    def solves(g, cth=0.0):
        n = len(calls)
        s.critical_speed(0.6, cth, g)
        return len(calls) - n
    g = [Gains(1800 + 20 * i, 200) for i in range(4)]
    assert all(solves(gi) > 0 for gi in g[:3])           # the cache is full: g0, g1, g2
    assert solves(g[0]) == 0                             # a hit, now the most recently used
    assert solves(g[3]) > 0                              # evicts g1, the least recently used
    assert len(s._cache) == len(s._builders) == 3
    assert solves(g[0]) == 0 and solves(g[2]) == 0 and solves(g[3]) == 0
    assert solves(g[1]) > 0                              # forgotten: searched again
    assert solves(g[1]) == 0
    for k in range(1, 5):                                # other load directions, one slope each
        assert solves(g[1], cth=0.1 * k) > 0
    assert len(s._slopes) == len(s._cache) == 3
