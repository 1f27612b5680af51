"""Critical speeds against the paper's published entries and ERRATA.md.

Each test names the table/figure entry it checks. Tolerance: 0.1 % of the
published value (the ERRATA parameter set reproduces them to 0.05 %).
"""
import math

import pytest

from maglev_core import (DYNAMIC, MAGNET_LOCK, STATIC, CriticalSpeedSolver, Gains,
                             load_vehicle_params)

REL_TOL = 1e-3


@pytest.fixture(scope="module")
def params():
    return load_vehicle_params()


@pytest.fixture(scope="module")
def solver(params):
    return CriticalSpeedSolver(params)


# (entry name, C_L, C_theta, kp, kd, published km/h, expected mode)
VISIBLE_ENTRIES = [
    ("Table 1, C_L=0.6 upward, kp=1800 kd=200", 0.6, 0.0, 1800, 200, 518.9, DYNAMIC),
    ("Table 1, C_L=0.6 upward, kp=1400 kd=160", 0.6, 0.0, 1400, 160, 621.4, DYNAMIC),
    ("Table 1, C_L=0.6 downward, kp=1800 kd=200", -0.6, 0.0, 1800, 200, 1384.8, STATIC),
    ("Table 1, C_L=0.6 downward, kp=1400 kd=160", -0.6, 0.0, 1400, 160, 757.0, STATIC),
    ("Table 2, C_theta=1.0 positive, kp=1800 kd=200", 0.0, 1.0, 1800, 200, 760.7, DYNAMIC),
    ("Table 2, C_theta=1.0 positive, kp=1400 kd=160", 0.0, 1.0, 1400, 160, 636.7, None),
    ("Table 2, C_theta=1.0 negative, kp=1800 kd=200", 0.0, -1.0, 1800, 200, 760.7, DYNAMIC),
    ("Table 2, C_theta=1.0 negative, kp=1400 kd=160", 0.0, -1.0, 1400, 160, 636.7, None),
]


@pytest.mark.parametrize("entry,cl,cth,kp,kd,published,mode", VISIBLE_ENTRIES,
                         ids=[e[0] for e in VISIBLE_ENTRIES])
def test_visible_table_entry(params, entry, cl, cth, kp, kd, published, mode):
    # a fresh solver per entry: no cached direction is reused
    r = CriticalSpeedSolver(params).critical_speed(cl, cth, Gains(kp, kd))
    assert r.critical_speed_kmh == pytest.approx(published, rel=REL_TOL), entry
    if mode is not None:  # Sections 5 (Figs. 5-9): upward load -> dynamic, downward -> static
        assert r.mode == mode, entry


def test_fig2_fig3_dynamic_mode_is_near_3_hz(solver):
    """Fig. 2/3 (C_L=0.6, kp 1800, kd 200): the crossing pair is the ~3 Hz mode (ERRATA)."""
    r = solver.critical_speed(0.6, 0.0, Gains(1800, 200))
    assert r.eigenvalue.frequency_hz == pytest.approx(3.0, abs=0.3)
    assert abs(r.eigenvalue.growth_rate) < 1e-3


def test_errata_magnet_lock_cth_1_2_kd_260(solver):
    """ERRATA / Sec. 6.2 (Fig. 18): C_theta=1.2, kp 1800, kd 260 fails by magnet lock at ~902.5 km/h."""
    r = solver.critical_speed(0.0, 1.2, Gains(1800, 260))
    assert r.mode == MAGNET_LOCK
    assert r.critical_speed_kmh == pytest.approx(902.5, rel=REL_TOL)
    assert "Eq. 14" in r.criterion and r.eigenvalue is None
    # the rearmost magnet of the rear frame is the one that loses its load
    assert r.locked_magnet == "f4m4"


@pytest.mark.parametrize("kd,mode", [(200, DYNAMIC), (230, DYNAMIC), (260, MAGNET_LOCK)])
def test_figs_16_to_18_kd_moves_mode(solver, kd, mode):
    """Figs. 16-18 (C_theta=1.2, kp=1800): kd 200 and 230 go dynamically unstable, kd 260 locks."""
    r = solver.critical_speed(0.0, 1.2, Gains(1800, kd))
    assert r.mode == mode
    if mode == DYNAMIC:
        assert r.critical_speed_kmh < r.magnet_lock_speed_kmh


def test_errata_dynamic_mode_vanishes_above_kd_240(solver):
    """ERRATA: at kd >= ~240 (kp 1800, C_theta 1.2) the dynamic mode no longer precedes mode 3."""
    modes = {kd: solver.critical_speed(0.0, 1.2, Gains(1800, kd)).mode for kd in (225, 235, 245, 255)}
    assert modes[225] == DYNAMIC and modes[255] == MAGNET_LOCK
    assert modes[245] == MAGNET_LOCK


def test_errata_table1_cl_minus_1_2_kp1400_typo(solver):
    """ERRATA: published T1 (C_L=-1.2, kp=1400) 535.5 is a typo; the column's 1/sqrt(C) law gives 535.2-535.3."""
    r = solver.critical_speed(-1.2, 0.0, Gains(1400, 160))
    assert 535.1 < r.critical_speed_kmh < 535.4


def test_full_tables_have_96_entries_and_follow_the_scaling_law(params):
    """Tables 1 and 2: 96 entries; v* scales as 1/sqrt(C) in each column (only q*C matters)."""
    from maglev_core.analysis.sweeps import paper_tables
    entries = paper_tables(params)
    assert len(entries) == 96
    ref = {}
    for table, r in entries:
        c = abs(r.cl) if table == "table1" else abs(r.cth)
        key = (table, math.copysign(1, r.cl + r.cth), r.gains)
        if r.mode in (DYNAMIC, STATIC):
            ref.setdefault((key, r.mode), []).append(r.critical_speed_kmh * math.sqrt(c))
    for vals in ref.values():
        assert max(vals) == pytest.approx(min(vals), rel=1e-5)


def test_scaling_law_checked_without_the_cache(params):
    """Hint of the issue, checked independently: a fresh solver at C_L=1.2 gives 518.9*sqrt(0.6/1.2)."""
    r = CriticalSpeedSolver(params).critical_speed(1.2, 0.0, Gains(1800, 200))
    assert r.critical_speed_kmh == pytest.approx(518.93 * math.sqrt(0.5), rel=2e-4)


# ---- qualitative laws of Sections 6 and 7 --------------------------------
def test_static_critical_speed_independent_of_kd(solver):
    """Fig. 19 / Conclusion (2): downward lift, static critical speed does not depend on kd."""
    speeds = [solver.critical_speed(-0.6, 0.0, Gains(1400, kd)).critical_speed_kmh
              for kd in (120, 160, 250, 400)]
    assert max(speeds) - min(speeds) < 0.01


def test_static_critical_speed_rises_with_kp(solver):
    """Fig. 12 / Conclusion (2): static critical speed increases with kp."""
    speeds = [solver.critical_speed(-0.6, 0.0, Gains(kp, 200)).critical_speed_kmh
              for kp in (1200, 1400, 1600, 1800, 1900)]
    assert all(b > a for a, b in zip(speeds, speeds[1:]))


def test_dynamic_critical_speed_falls_with_kp(solver):
    """Fig. 11 / Conclusion (2) (ERRATA: the conclusions, not Sec. 6.1's sentence): falls with kp."""
    res = [solver.critical_speed(0.6, 0.0, Gains(kp, 200)) for kp in (1400, 1600, 1800, 2000)]
    assert all(r.mode == DYNAMIC for r in res)
    speeds = [r.critical_speed_kmh for r in res]
    assert all(b < a for a, b in zip(speeds, speeds[1:]))


def test_dynamic_critical_speed_rises_with_kd(solver):
    """Fig. 14 / Conclusion (2): upward lift, dynamic critical speed increases with kd."""
    speeds = [solver.critical_speed(0.6, 0.0, Gains(1800, kd)).critical_speed_kmh
              for kd in (160, 180, 200, 220, 240)]
    assert all(b > a for a, b in zip(speeds, speeds[1:]))


def test_sign_of_pitching_moment_changes_nothing(params):
    """Table 2 / Conclusion (2): same critical speed and mode for positive and negative C_theta."""
    for cth in (0.3, 0.8, 1.2, 1.7):
        for kp, kd in ((1800, 200), (1400, 160), (1800, 260)):
            a = CriticalSpeedSolver(params).critical_speed(0.0, cth, Gains(kp, kd))
            b = CriticalSpeedSolver(params).critical_speed(0.0, -cth, Gains(kp, kd))
            assert a.mode == b.mode
            assert a.critical_speed_kmh == pytest.approx(b.critical_speed_kmh, rel=1e-6)


def test_larger_coefficients_lower_critical_speed(solver):
    """Conclusion (1): the larger the coefficients, the lower the critical speed."""
    for sign in (1, -1):
        speeds = [solver.critical_speed(sign * c, 0.0, Gains(1800, 200)).critical_speed_kmh
                  for c in (0.4, 0.8, 1.2, 1.6)]
        assert all(b < a for a, b in zip(speeds, speeds[1:]))


def test_magnet_lock_speed_independent_of_gains(solver):
    """Conclusion (3): the mode-3 speed depends on the coefficients only."""
    lock = {solver.critical_speed(0.0, 1.2, Gains(kp, kd)).magnet_lock_speed_kmh
            for kp, kd in ((1800, 200), (1400, 160), (2200, 300))}
    assert len({round(v, 6) for v in lock}) == 1


def test_fig10_pid_static_instability_near_757(params):
    """Fig. 10 (C_L=-0.6, kp 1400, ki 50, kd 160, PID): critical ~757 km/h, classed as static
    instability although the crossing pair oscillates slowly (it comes from the integral term)."""
    r = CriticalSpeedSolver(params).critical_speed(-0.6, 0.0, Gains(1400, 160, 50))
    assert r.critical_speed_kmh == pytest.approx(757.0, rel=2e-3)
    assert r.mode == STATIC
    assert r.eigenvalue.is_oscillatory
    assert r.eigenvalue.frequency_hz < 0.5
    assert "integral" in r.criterion


def test_pid_upward_lift_stays_dynamic(params):
    """With integral action an upward lift still fails dynamically (the ~3 Hz mode)."""
    r = CriticalSpeedSolver(params).critical_speed(0.6, 0.0, Gains(1800, 200, 50))
    assert r.mode == DYNAMIC and r.eigenvalue.frequency_hz > 2.0


def test_unstable_at_rest_is_reported_as_zero_speed(params):
    """Gains that cannot levitate even at rest (kp too low: k_i kp/R < k_c) give 0 km/h."""
    r = CriticalSpeedSolver(params).critical_speed(-0.6, 0.0, Gains(1000, 160))
    assert r.critical_speed_kmh == 0.0 and r.mode == STATIC
    assert "at rest" in r.criterion
