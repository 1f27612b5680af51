"""The degraded vehicle (magnets out) in the core: the sharing rule, its critical speed, and the
check against the nonlinear plant (docs/faults.md)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from maglev_core import model
from maglev_core.analysis.degraded import single_magnet_table
from maglev_core.analysis.eigen import loop_eigenvalues
from maglev_core.analysis.observe import dominant_mode
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.errors import ParameterError
from maglev_core.laws import PDLaw
from maglev_core.model.degraded import (parse_magnets_out, shared_equilibrium, sharing_matrix,
                                        unreported_equilibrium, unreported_loop_eigenvalues)
from maglev_core.model.plant import NonlinearPlant

G = model.Gains(1800.0, 200.0)


@pytest.fixture(scope="module")
def p():
    return model.load_vehicle_params()


def test_share_keeps_each_frames_force_and_moment(p):
    """Reported rule: the remaining magnets carry what the frame's four carried, force and moment
    about its centre (relative 1e-12), none on an open coil; the identity with none out."""
    assert np.allclose(sharing_matrix(p, ()), np.eye(16), atol=1e-15)
    load = model.aero_load(p, 420 / 3.6, 0.6, 0.3)
    F0 = model.equilibrium_forces(p, load)
    l_e = np.array(p.l_e)
    for out in [(n,) for n in range(16)] + [(0, 3), (5, 6), (0, 15)]:
        d = shared_equilibrium(p, load, out)
        F = d.force.reshape(4, 4)
        assert np.allclose(F.sum(1), F0.sum(1), rtol=1e-12)
        assert np.allclose((F * l_e).sum(1), (F0 * l_e).sum(1), rtol=1e-12, atol=1e-6)
        assert np.all(d.force[list(out)] == 0.0) and np.all(d.k_i[list(out)] == 0.0)
        assert np.all(d.gap == p.delta0)


def test_no_magnet_out_is_the_healthy_search(p):
    """magnets_out=() gives the healthy solver's numbers exactly (continuous and sampled)."""
    for rate in (None, 1000.0):
        a = CriticalSpeedSolver(p).critical_speed(0.6, 0.2, G, rate)
        b = CriticalSpeedSolver(p, magnets_out=()).critical_speed(0.6, 0.2, G, rate)
        assert a.critical_speed_kmh == b.critical_speed_kmh and a.mode == b.mode


def test_reduced_loop_is_the_full_state_space(p):
    """With a magnet out the reduced loop (its k_i, k_c) has the spectrum of the full 36 states of
    Eq. (16) built from the same equilibrium, less the structural poles at -R/L0 (1e-7 relative)."""
    load = model.aero_load(p, 500 / 3.6, 0.6, 0.0)
    d = shared_equilibrium(p, load, (1,))
    lam_r, _ = loop_eigenvalues(p, d.k_i, d.k_c, G)
    eq = model.Equilibrium(load, d.force.reshape(4, 4), d.current.reshape(4, 4),
                           d.k_i.reshape(4, 4), d.k_c.reshape(4, 4))
    lam_f = np.linalg.eigvals(model.state_space(p, eq, G).A_cl)
    structural = -p.R / p.inductance
    rest = [x for x in lam_f if abs(x - structural) > 1e-6]
    assert len(rest) == len(lam_r)
    for x in lam_r:
        assert np.min(np.abs(np.array(rest) - x)) < 1e-7 * max(1.0, abs(x))


def test_names_and_limits_are_named(p):
    with pytest.raises(ParameterError, match="f9m1"):
        parse_magnets_out(p, "f9m1")
    with pytest.raises(ParameterError, match="named twice"):
        parse_magnets_out(p, "f1m1,f1m1")
    with pytest.raises(ParameterError, match="frame 1 has 1 magnet left"):
        CriticalSpeedSolver(p, magnets_out=("f1m1", "f1m2", "f1m3"))
    with pytest.raises(ParameterError, match="integral action"):
        unreported_equilibrium(p, model.AeroLoad(0.0, 0.0), (0,), model.Gains(1800, 200, 50))
    assert parse_magnets_out(p, "f2m4, f1m1") == (0, 7)


def test_single_magnet_table_is_mirror_symmetric(p):
    """The vehicle is symmetric fore and aft: f1m1 out under C_theta is f4m4 out under -C_theta,
    and under lift f{j}m{k} is f{5-j}m{5-k} (to 1e-6 relative)."""
    t = single_magnet_table(p, G, 1000.0, load_cases=((0.6, 0.0), (0.0, 1.0), (0.0, -1.0)))
    rows = dict(t.rows)
    for j in range(1, 5):
        for k in range(1, 5):
            a, b = rows[f"f{j}m{k}"], rows[f"f{5 - j}m{5 - k}"]
            assert a[0].critical_speed_kmh == pytest.approx(b[0].critical_speed_kmh, rel=1e-6)
            assert a[1].critical_speed_kmh == pytest.approx(b[2].critical_speed_kmh, rel=1e-6)
            assert a[1].mode == b[2].mode
    assert rows["none"][0].critical_speed_kmh == pytest.approx(
        CriticalSpeedSolver(p).critical_speed(0.6, 0.0, G, 1000.0).critical_speed_kmh, rel=1e-12)


def _nonlinear_growth(p, speed_kmh, cl, cth, out, duration=20.0, T=1e-3):
    """The dominant mode's growth rate (1/s) of the nonlinear plant with ``out`` open, closed by
    the PD laws told of it (the reported rule), sampled at 1/T, after a 0.1 mm heave of frame 2."""
    load = model.aero_load(p, speed_kmh / 3.6, cl, cth)
    plant = NonlinearPlant(p)
    plant.reset(load, {"z_b2": 1e-4}, magnets_out=out)
    laws = [PDLaw(p, j, G) for j in range(1, 5)]
    for law in laws:
        law.set_magnets_out(out)
        law.set_load(load)
    n = int(round(duration / T))
    gaps = np.empty((n, 16))
    for k in range(n):
        g, gr = plant.gaps(), plant.gap_rates()
        gaps[k] = g
        plant.step(np.concatenate([laws[j].voltages(g[4 * j:4 * j + 4], gr[4 * j:4 * j + 4], T)
                                   for j in range(4)]), T)
    t = np.arange(n) * T
    keep = t >= 6.0
    return dominant_mode(t[keep], gaps[keep] - p.delta0).growth_rate_per_s


@pytest.mark.parametrize("magnet", ["f1m1", "f2m2"])
def test_nonlinear_plant_agrees_with_the_degraded_critical_speed(p, magnet):
    """Issue check: with one magnet out (C_L = 0.6, PD 1800/200 at 1 kHz) the nonlinear plant is
    stable at 0.97 and unstable at 1.03 of the predicted degraded critical speed (the sign of the
    fitted growth rate of the gaps after 6 s, over 14 s)."""
    out = parse_magnets_out(p, magnet)
    r = CriticalSpeedSolver(p, magnets_out=(magnet,)).critical_speed(0.6, 0.0, G, 1000.0)
    assert r.mode == "dynamic_instability"
    healthy = CriticalSpeedSolver(p).critical_speed(0.6, 0.0, G, 1000.0).critical_speed_kmh
    assert abs(r.critical_speed_kmh - healthy) > 10.0     # the degraded number is its own
    assert _nonlinear_growth(p, 0.97 * r.critical_speed_kmh, 0.6, 0.0, out) < 0.0
    assert _nonlinear_growth(p, 1.03 * r.critical_speed_kmh, 0.6, 0.0, out) > 0.0


def test_unreported_equilibrium_is_where_the_nonlinear_plant_settles(p):
    """Unreported rule: laws that were not told keep the healthy feedforward; the nonlinear plant
    with the coil open settles on the Newton solution's gaps (within 1e-6 m), away from delta0,
    and that loop's linearisation is stable there (as the settling shows)."""
    load = model.aero_load(p, 300 / 3.6, 0.6, 0.0)
    d = unreported_equilibrium(p, load, (5,), G)
    assert np.max(np.abs(d.gap - p.delta0)) > 1e-3
    lam, _ = unreported_loop_eigenvalues(p, d, G, 1e-3)
    assert np.max(lam.real) < 0.0
    plant = NonlinearPlant(p)
    plant.reset(load)
    plant.open_coil(5)
    laws = [PDLaw(p, j, G) for j in range(1, 5)]
    for law in laws:
        law.set_load(load)
    T = 1e-3
    for _ in range(int(30 / T)):
        g, gr = plant.gaps(), plant.gap_rates()
        plant.step(np.concatenate([laws[j].voltages(g[4 * j:4 * j + 4], gr[4 * j:4 * j + 4], T)
                                   for j in range(4)]), T)
    assert plant.currents()[5] == 0.0
    assert np.max(np.abs(plant.gaps() - d.gap)) < 1e-6
    healthy = unreported_equilibrium(p, load, (), G)
    assert np.allclose(healthy.gap, p.delta0, atol=1e-12)


def test_cli_magnets_out_json(p):
    """``maglev critical --magnets-out --json``: the healthy fields, plus magnets_out; exit 2 and
    the name for a bad magnet."""
    cmd = [sys.executable, "-m", "maglev_bringup.cli", "critical", "--cl", "0.6", "--control-rate", "1000"]
    healthy = json.loads(subprocess.run(cmd + ["--json"], capture_output=True, text=True, check=True).stdout)
    deg = json.loads(subprocess.run(cmd + ["--json", "--magnets-out", "f1m1"], capture_output=True,
                                    text=True, check=True).stdout)
    assert set(deg) == set(healthy) and deg["magnets_out"] == ["f1m1"] and healthy["magnets_out"] == []
    r = CriticalSpeedSolver(p, magnets_out=("f1m1",)).critical_speed(0.6, 0.0, G, 1000.0)
    assert deg["critical_speed_kmh"] == pytest.approx(r.critical_speed_kmh, rel=1e-12)
    bad = subprocess.run(cmd + ["--magnets-out", "f1m9"], capture_output=True, text=True)
    assert bad.returncode == 2 and "f1m9" in bad.stderr
