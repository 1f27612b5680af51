"""Equilibrium (Eqs. 4, 6, 12-14) and the state space of Eq. (15) / Appendix 2."""
import math

import numpy as np
import pytest

from maglev_core import Gains, aero_load, equilibrium, load_vehicle_params, state_space
from maglev_core import model
from maglev_core.model import AeroLoad


@pytest.fixture(scope="module")
def p():
    return load_vehicle_params()


def test_static_load_per_magnet_errata(p):
    """ERRATA: W = m_c g/16 + m_b g/4 = 31 237.5 N exactly."""
    assert p.static_magnet_load == pytest.approx(31237.5, abs=1e-9)
    eq = equilibrium(p, AeroLoad(0.0, 0.0))
    assert np.allclose(eq.force, 31237.5)


def test_eq4_aero_load(p):
    """Eq. 4 with A_v 11.86 m^2, L 4.1 m, rho 1.225 kg/m^3."""
    v = 500 / 3.6
    load = aero_load(p, v, 0.6, 1.0)
    q = 0.5 * 1.225 * v * v
    assert load.lift == pytest.approx(0.6 * q * 11.86)
    assert load.moment == pytest.approx(1.0 * q * 11.86 * 4.1)


def test_eq12_13_force_distribution(p):
    """Eq. 13: lift is shared evenly; Eq. 12 distributes the moment linearly in x."""
    load = AeroLoad(lift=1.6e5, moment=8.0e5)
    eq = equilibrium(p, load)
    x = p.magnet_x
    total = eq.force.sum()
    assert total == pytest.approx(16 * p.static_magnet_load - load.lift)
    dF = eq.force - (p.static_magnet_load - load.lift / 16)
    assert np.sum(dF) == pytest.approx(0.0, abs=1e-6)
    assert np.sum(dF * x) == pytest.approx(load.moment, rel=1e-12)
    # printed form of Eq. 12 for the front half (j = 1, 2), reference magnet (2, 4)
    x24 = x[1, 3]
    denom = np.sum(x[:2] ** 2 / x24)
    printed = 0.5 * load.moment / denom * x[:2] / x24
    assert np.allclose(dF[:2], printed)
    # positive moment loads the front magnets
    assert eq.force[0, 0] > eq.force[3, 3]


def test_eq6_linearisation_constants(p):
    """Eq. 6: k_i, k_c and I0 from the same F_m0; k_i^2 = k_c L0 exactly (ERRATA)."""
    eq = equilibrium(p, aero_load(p, 400 / 3.6, 0.6, 0.8))
    mu, A, N, d0 = p.mu0, p.A_m, p.N_m, p.delta0
    I0 = eq.current
    assert np.allclose(mu * A * N ** 2 * I0 ** 2 / (4 * d0 ** 2), eq.force)           # Eq. 5
    assert np.allclose(eq.k_i, mu * A * N ** 2 * I0 / (2 * d0 ** 2))
    assert np.allclose(eq.k_c, mu * A * N ** 2 * I0 ** 2 / (2 * d0 ** 3))
    assert np.allclose(eq.k_i ** 2, eq.k_c * p.inductance, rtol=1e-13)
    assert p.inductance == pytest.approx(mu * A * N ** 2 / (2 * d0))               # Eq. 9


def test_eq14_magnet_lock_criterion(p):
    """Eq. 14 / ERRATA: C_theta=1.2 -> the smallest F_m0 reaches 0 near 902.5 km/h."""
    q_lock, mag = model.magnet_lock_pressure(p, 0.0, 1.2)
    v_lock = math.sqrt(2 * q_lock / p.rho) * 3.6
    assert v_lock == pytest.approx(902.5, rel=1e-3)
    assert mag == (4, 4)
    assert not equilibrium(p, aero_load(p, (v_lock - 0.5) / 3.6, 0.0, 1.2)).locked
    eq = equilibrium(p, aero_load(p, (v_lock + 0.5) / 3.6, 0.0, 1.2))
    assert eq.locked and eq.weakest_magnet == (4, 4)
    assert np.isnan(eq.current[3, 3]) and eq.k_i[3, 3] == 0.0


def _appendix2(p, eq, g):
    """A few entries of Appendix 2, written out as printed (1-based indices)."""
    ks, cs, mc, Ic, mb, Ib = p.k_s, p.c_s, p.m_c, p.I_c, p.m_b, p.I_b
    lc, lb, le = p.l_c, p.l_b, p.l_e
    kc, ki, L0, R = eq.k_c, eq.k_i, p.inductance, p.R
    s = lambda f: sum(f(j, i) for j in range(4) for i in range(2))
    return {
        (2, 1): -8 * ks / mc,
        (2, 2): -8 * cs / mc,
        (2, 5): 2 * ks / mc,
        (4, 3): -s(lambda j, i: (lc[j] + lb[i]) ** 2) * ks / Ic,
        (4, 4): -s(lambda j, i: (lc[j] + lb[i]) ** 2) * cs / Ic,
        (4, 5): sum(lc[0] + lb[i] for i in range(2)) * ks / Ic,
        (4, 7): sum((lc[0] + lb[i]) * lb[i] for i in range(2)) * ks / Ic,
        (6, 3): sum(ks * (lc[0] + lb[i]) for i in range(2)) / mb,
        (6, 5): (-2 * ks - sum(-kc[0, k] for k in range(4))) / mb,
        (6, 7): (-ks * (lb[0] + lb[1]) - sum(-kc[0, k] * le[k] for k in range(4))) / mb,
        (6, 21): -ki[0, 0] / mb,
        (8, 3): sum(lb[i] * ks * (lc[0] + lb[i]) for i in range(2)) / Ib,
        (8, 7): (-(lb[0] ** 2 + lb[1] ** 2) * ks - sum(-le[k] ** 2 * kc[0, k] for k in range(4))) / Ib,
        (8, 8): -(lb[0] ** 2 + lb[1] ** 2) * cs / Ib,
        (8, 24): -le[3] * ki[0, 3] / Ib,
        (16, 29): -le[0] * ki[2, 0] / Ib,
        (20, 19): (-(lb[0] ** 2 + lb[1] ** 2) * ks - sum(-le[k] ** 2 * kc[3, k] for k in range(4))) / Ib,
        (21, 6): ki[0, 0] / L0,
        (21, 8): ki[0, 0] / L0 * le[0],
        (21, 21): -R / L0,
        (36, 20): ki[3, 3] / L0 * le[3],
    }


def test_state_space_matches_appendix2(p):
    """Appendix 2: entries of A, B and K (the A(20,18) typo of ERRATA is zero anyway)."""
    eq = equilibrium(p, aero_load(p, 450 / 3.6, 0.5, 0.7))
    g = Gains(1800, 200)
    ss = state_space(p, eq, g)
    for (r, c), val in _appendix2(p, eq, g).items():
        assert ss.A[r - 1, c - 1] == pytest.approx(val, rel=1e-12, abs=1e-12), (r, c)
    assert ss.A[19, 17] == 0.0  # ERRATA: "A(16,18)" is A(20,18) and it is 0
    L0 = p.inductance
    assert ss.B[20, 20] == pytest.approx(1 / L0) and ss.B[35, 35] == pytest.approx(1 / L0)
    assert np.count_nonzero(ss.B) == 16
    assert ss.K[20, 4] == 1800 and ss.K[20, 5] == 200
    assert ss.K[20, 6] == pytest.approx(1800 * p.l_e[0]) and ss.K[23, 7] == pytest.approx(200 * p.l_e[3])
    assert ss.K[35, 18] == pytest.approx(1800 * p.l_e[3])
    assert np.count_nonzero(ss.K) == 64
    # the 20 mechanical rows of K are zero: voltages only (Eq. 17)
    assert not ss.K[:20].any()
    assert ss.A_cl.shape == (36, 36)
    assert np.allclose(ss.A_cl, ss.A + ss.B @ ss.K)


@pytest.mark.parametrize("gains", [Gains(1800, 200), Gains(1400, 160, 50)])
def test_reduced_model_has_the_spectrum_of_eq15(p, gains):
    """The fast 28/36-state loop has the eigenvalues of Eq. (15) plus the structural modes."""
    eq = equilibrium(p, aero_load(p, 420 / 3.6, 0.4, -0.9))
    full = np.linalg.eigvals(state_space(p, eq, gains).A_cl)
    red = np.concatenate([np.linalg.eigvals(model.reduced_closed_loop(p, eq.k_i, eq.k_c, gains)),
                          model.structural_eigenvalues(p, gains)])
    assert len(full) == len(red)
    # match each full eigenvalue with its nearest reduced one
    used = np.zeros(len(red), bool)
    for lam in full:
        d = np.abs(red - lam) + used * 1e9
        i = int(np.argmin(d))
        assert d[i] < 1e-6 * max(1.0, abs(lam)), lam
        used[i] = True


def test_pid_state_space_has_integral_states(p):
    """PID variant: 16 more states, xi' = s_jk, and u gains ki*xi."""
    eq = equilibrium(p, AeroLoad(0.0, 0.0))
    ss = state_space(p, eq, Gains(1400, 160, 50))
    assert ss.A_cl.shape == (52, 52)
    assert ss.A_cl[36, 4] == 1.0 and ss.A_cl[36, 6] == pytest.approx(p.l_e[0])
    assert ss.A_cl[20, 36] == pytest.approx(50 / p.inductance)


def test_stable_at_rest_with_paper_gains(p):
    """ERRATA: with m_b = 3000 kg both published gain sets are stable at rest."""
    from maglev_core import operating_point
    for kp, kd in ((1800, 200), (1400, 160)):
        assert operating_point(p, 0.0, 0.0, 0.0, Gains(kp, kd)).stable


def test_gains_reject_non_finite():
    with pytest.raises(ValueError, match="kp"):
        Gains(float("nan"), 200)
    with pytest.raises(ValueError, match="kd"):
        Gains(1800, "200")


def test_the_feedforward_numbers_docs_interfaces_gives_a_third_party_controller():
    """docs/interfaces.md, "Writing your own controller": F_m0 31 237.5 N, I0 19.498 A and R I0
    11.894 V at rest; I0 18.418 A and 11.235 V at 400 km/h with C_L 0.6 (F_Az 53 809 N), for the
    shipped vehicle (to the digits printed there)."""
    from maglev_core import model
    from maglev_core.model import load_vehicle_params
    p = load_vehicle_params()
    rest = model.equilibrium(p, model.AeroLoad(0.0, 0.0))
    assert float(rest.force[0, 0]) == pytest.approx(31237.5, abs=0.05)
    assert float(rest.current[0, 0]) == pytest.approx(19.498, abs=5e-4)
    assert p.R * float(rest.current[0, 0]) == pytest.approx(11.894, abs=5e-4)
    load = model.aero_load(p, 400 * model.KMH, 0.6, 0.0)
    assert load.lift == pytest.approx(53809, abs=0.5)
    eq = model.equilibrium(p, load)
    assert float(eq.current.max()) == pytest.approx(18.418, abs=5e-4)
    assert float(eq.current.min()) == pytest.approx(18.418, abs=5e-4)
    assert p.R * float(eq.current[0, 0]) == pytest.approx(11.235, abs=5e-4)
