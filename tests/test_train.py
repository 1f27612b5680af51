"""A train of cars (issue 21, the model and the command line): each car the 36-state vehicle with
its own load, adjacent car bodies joined by a coupler (k, c) between x = -e of car i and x = +e of
car i + 1."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.analysis.train import train_critical_speed
from maglev_core.model import Gains, aero_load, equilibrium, state_space
from maglev_core.model.params import load_vehicle_params
from maglev_core.model.train import Train, train_from, train_system

P = load_vehicle_params()
G = Gains(1800.0, 200.0)
PAPER_CARS = [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)]


@pytest.mark.parametrize("cl,cth,g,rate", [
    (0.6, 0.0, Gains(1800, 200), None),      # Table 1: 518.9 dynamic
    (-0.6, 0.0, Gains(1400, 160), None),     # Table 1: static
    (0.0, 1.0, Gains(1800, 200), None),      # Table 2
    (0.6, 0.0, Gains(1800, 200), 1000.0),    # ERRATA 1 kHz: 468.3
])
def test_a_train_of_one_car_is_the_lone_vehicle_exactly(cl, cth, g, rate):
    """N = 1: the same critical speed and mode as the single-car solver, bit for bit."""
    r = train_critical_speed(P, train_from(P, [(cl, cth)]), g, rate)
    ref = CriticalSpeedSolver(P).critical_speed(cl, cth, g, rate)
    assert r.critical_speed_kmh == ref.critical_speed_kmh and r.mode == ref.mode and r.car == 1


def test_uncoupled_cars_fail_at_the_lowest_of_their_own_critical_speeds():
    """k = c = 0: the train's critical speed is the lowest lone car's (within the 0.01 km/h
    tolerance of the two searches), named with that car."""
    r = train_critical_speed(P, train_from(P, PAPER_CARS, 0.0, 0.0), G)
    own = [CriticalSpeedSolver(P).critical_speed(a, b, G).critical_speed_kmh for a, b in PAPER_CARS]
    assert r.critical_speed_kmh == pytest.approx(min(own), abs=0.02)
    assert r.car == int(np.argmin(own)) + 1 and r.mode == "dynamic_instability"


def _independent_train_matrix(cars, k, c, e, speed_kmh, gains):
    """The coupled train's closed loop assembled here from the full Eq. (15) of each car, with
    the couplers' static forces and dynamics written out point by point (no code of the train
    module)."""
    n = len(cars)
    # static: car bodies on their secondary springs (frames held at the nominal gap) and couplers
    xs = [lc + lb for lc in P.l_c for lb in P.l_b]
    kb = P.k_s * np.array([[len(xs), sum(xs)], [sum(xs), sum(x * x for x in xs)]])
    K = np.zeros((2 * n, 2 * n))
    for i in range(n):
        K[2 * i:2 * i + 2, 2 * i:2 * i + 2] = kb
    rear, front = np.array([1.0, -e]), np.array([1.0, e])      # displacement (down +) of a point
    for i in range(n - 1):
        a, b = slice(2 * i, 2 * i + 2), slice(2 * i + 2, 2 * i + 4)
        K[a, a] += k * np.outer(rear, rear)
        K[b, b] += k * np.outer(front, front)
        K[a, b] -= k * np.outer(rear, front)
        K[b, a] -= k * np.outer(front, rear)
    v = speed_kmh / 3.6
    loads = [aero_load(P, v, a, b) for a, b in cars]
    f = np.array([x for ld in loads for x in (-ld.lift, ld.moment)])
    q = np.linalg.solve(K, f)
    # what the couplers exert on each body: its springs hold the aero load and the couplers' force
    fc = np.concatenate([kb @ q[2 * i:2 * i + 2] for i in range(n)]) - f
    eqs = [equilibrium(P, type(ld)(ld.lift - fc[2 * i], ld.moment + fc[2 * i + 1])) for i, ld in enumerate(loads)]
    blocks = [state_space(P, eq, gains).A_cl for eq in eqs]
    N = sum(b.shape[0] for b in blocks)
    A = np.zeros((N, N))
    off = [0]
    for b in blocks:
        A[off[-1]:off[-1] + b.shape[0], off[-1]:off[-1] + b.shape[0]] = b
        off.append(off[-1] + b.shape[0])
    m_inv = (1.0 / P.m_c, 1.0 / P.I_c)
    for i in range(n - 1):
        o1, o2 = off[i], off[i + 1]
        # coupler extension: rear point of car i minus front point of car i + 1
        pos = [(o1 + 0, 1.0), (o1 + 2, -e), (o2 + 0, -1.0), (o2 + 2, -e)]   # (state index, coefficient)
        for (row_o, rows) in ((o1, ((1, m_inv[0], 1.0), (3, m_inv[1], -e))),
                              (o2, ((1, m_inv[0], -1.0), (3, m_inv[1], -e)))):
            for r, minv, arm in rows:
                for idx, coef in pos:
                    A[row_o + r, idx] -= minv * arm * k * coef
                    A[row_o + r, idx + 1] -= minv * arm * c * coef
    return A


@pytest.mark.parametrize("gains", [Gains(1800, 200), Gains(1800, 200, 50)], ids=["pd", "pid"])
def test_the_coupled_trains_spectrum_is_that_of_an_independent_assembly(gains):
    """The spectrum of the train module's loop equals, to 1e-8 (relative to the largest
    eigenvalue), that of the full model assembled independently (above), at 500 km/h."""
    k, c = 1.0e6, 5.0e4
    tr = Train(tuple(PAPER_CARS), k, c, 12.5)
    A = train_system(P, tr, 500 / 3.6, gains).A_cl
    B = _independent_train_matrix(PAPER_CARS, k, c, 12.5, 500.0, gains)
    if gains.has_integral:      # the train module orders the integrals after all cars' states
        n = len(PAPER_CARS)
        per = 52
        order = [i * per + s for i in range(n) for s in range(36)] + [i * per + s for i in range(n) for s in range(36, 52)]
        B = B[np.ix_(order, order)]
        np.testing.assert_allclose(A, B, atol=1e-9 * np.abs(B).max())
    la = np.sort_complex(np.linalg.eigvals(A))
    lb = np.sort_complex(np.linalg.eigvals(B))
    assert np.max(np.abs(la - lb)) < 1e-8 * np.max(np.abs(lb))


def test_a_load_on_car_3_reaches_cars_1_and_2_only_through_the_couplers():
    """A lift on car 3 alone: without couplers cars 1 and 2 stay at the unloaded equilibrium;
    with them the couplers share it out (the cars' effective lifts sum to car 3's lift: force
    balance) and the front car gets the least."""
    cars = [(0.0, 0.0), (0.0, 0.0), (0.6, 0.0)]
    free = train_from(P, cars, 0.0, 0.0).effective_coefficients(P)
    np.testing.assert_array_equal(free, np.array(cars))
    eff = train_from(P, cars).effective_coefficients(P)
    assert eff[:, 0].sum() == pytest.approx(0.6, rel=1e-12)
    assert abs(eff[0, 0]) < abs(eff[1, 0]) < eff[2, 0] < 0.6
    sysm = train_system(P, train_from(P, cars, 0.0, 0.0), 500 / 3.6, G)
    rest = equilibrium(P, aero_load(P, 0.0, 0.0, 0.0))
    for eq in sysm.equilibria[:2]:
        np.testing.assert_array_equal(eq.current, rest.current)


def test_the_cli_prints_the_trains_failure(repo_root):
    """``maglev critical --cars FILE --json`` (the shipped three-car train) prints the train's
    critical speed, mode, car, frame and frequency as the core computes them; a bad car is named."""
    exe = [sys.executable, "-m", "maglev_bringup.cli", "critical"]
    p = subprocess.run(exe + ["--cars", str(repo_root / "config" / "train_tr08_3car.yaml"), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    ref = train_critical_speed(P, train_from(P, PAPER_CARS), G)
    assert d["critical_speed_kmh"] == pytest.approx(ref.critical_speed_kmh, abs=1e-9)
    assert d["mode"] == ref.mode and d["car"] == ref.car and d["frame"] == ref.frame
    assert d["frequency_hz"] == pytest.approx(ref.frequency_hz) and len(d["magnet_lock_speeds_kmh"]) == 3
    bad = subprocess.run(exe + ["--cars", "0.6/1.0,oops"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "car 2" in bad.stderr
    lone = subprocess.run(exe + ["--cars", "0.6/0.0", "--json"], capture_output=True, text=True, timeout=120)
    assert math.isclose(json.loads(lone.stdout)["critical_speed_kmh"],
                        CriticalSpeedSolver(P).critical_speed(0.6, 0.0, G).critical_speed_kmh)


@pytest.mark.parametrize("train,match", [
    ({"coupler_stiffnes": 1.0}, "unknown key"),
    ({"coupler_stiffness": -5.0}, "non-negative"),
    ({"coupler_offset": 0.0}, "positive"),
    ({"coupler_damping": {"value": 1.0, "unit": "N/m"}}, "unit"),
])
def test_the_vehicle_files_train_section_is_checked(train, match):
    import yaml
    from maglev_core.errors import ParameterError
    from maglev_core.model.params import default_vehicle_file, params_from_dict
    data = yaml.safe_load(default_vehicle_file().read_text())
    data["train"] = train
    with pytest.raises(ParameterError, match=match):
        params_from_dict(data, "v.yaml")
    assert (P.coupler_stiffness, P.coupler_damping, P.coupler_offset) == (1.0e6, 5.0e4, 12.5)


@pytest.mark.parametrize("gains", [Gains(1800, 200), Gains(1800, 200, 50)], ids=["pd", "pid"])
def test_the_searchs_reduced_train_loop_is_the_full_one_less_its_structural_modes(gains):
    """The search works on the reduced train loop (28 states per car, + 8 integrals with PID): its
    eigenvalues are among the full loop's (to 1e-8 relative), and what it leaves out is the
    structural modes, the currents at -R/L0 and (PID) gap integrals at 0."""
    from maglev_core.model.train import reduced_train
    tr = train_from(P, PAPER_CARS)
    full = np.linalg.eigvals(train_system(P, tr, 500 / 3.6, gains).A_cl)
    red = np.linalg.eigvals(reduced_train(P, tr, 500 / 3.6, gains).continuous())
    scale = np.max(np.abs(full))
    left = list(full)
    for lam in red:
        k = int(np.argmin(np.abs(np.array(left) - lam)))
        assert abs(left[k] - lam) < 1e-8 * scale, lam
        left.pop(k)
    structural = [-P.R / P.inductance, 0.0]
    assert all(min(abs(lam - s) for s in structural) < 1e-6 for lam in left), left


def test_a_pid_train_is_not_unstable_at_rest():
    """Two uncoupled PID cars fail where one does (the integrators that never reach the
    mechanics sit at 0 in the full loop; the search must not read them as a crossing)."""
    g = Gains(1800, 200, 50)
    r = train_critical_speed(P, train_from(P, [(0.6, 0.0), (0.6, 0.0)], 0.0, 0.0), g)
    assert r.critical_speed_kmh == pytest.approx(CriticalSpeedSolver(P).critical_speed(0.6, 0.0, g).critical_speed_kmh,
                                                 abs=0.02)


def test_the_trains_locus_agrees_with_its_search_and_with_one_car():
    """``maglev locus --cars``: for one car the train locus is the single car's (same eigenvalues,
    1e-9 relative); for the three cars its largest real part changes sign at the train's critical
    speed (continuous) within a km/h either side."""
    from maglev_core.analysis.sweeps import eigenvalue_locus
    from maglev_core.analysis.sweeps import train_locus
    speeds = [300.0, 450.0, 510.0]
    one = train_locus(P, train_from(P, [(0.6, 0.0)]), speeds, G)
    ref = eigenvalue_locus(P, speeds, 0.6, 0.0, G)
    assert one.eigenvalues.shape == ref.eigenvalues.shape
    np.testing.assert_allclose(np.sort_complex(one.eigenvalues), np.sort_complex(ref.eigenvalues),
                               rtol=1e-9, atol=1e-9)
    tr = train_from(P, PAPER_CARS)
    v = train_critical_speed(P, tr, G).critical_speed_kmh
    lo = train_locus(P, tr, [v - 1.0, v + 1.0], G).largest_real_part
    assert lo[0] < 0 < lo[1]


def test_a_gain_sweep_of_the_train(tmp_path):
    """``maglev sweep --cars``: each row is the train's critical speed at that gain (as the core
    computes it), with its mode, car and frame."""
    from maglev_core.analysis.sweeps import critical_speed_sweep
    tr = train_from(P, PAPER_CARS)
    res = critical_speed_sweep(P, "kd", [180.0, 220.0], 0.0, 0.0, G, train=tr)
    rows = res.to_rows()
    for kd, row in zip((180.0, 220.0), rows):
        ref = train_critical_speed(P, tr, Gains(1800.0, kd))
        assert row["critical_speed_kmh"] == ref.critical_speed_kmh and row["car"] == ref.car
        assert row["frequency_hz"] == ref.frequency_hz
    out = tmp_path / "kd.json"
    p = subprocess.run([sys.executable, "-m", "maglev_bringup.cli", "sweep", "--param", "kd", "--values",
                        "180,220", "--cars", "0.6/1.0,0.1/0.035,0.35/0.78", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    got = json.loads(out.read_text())
    assert [r["critical_speed_kmh"] for r in got] == [r["critical_speed_kmh"] for r in rows]


@pytest.mark.parametrize("rate,gains", [(None, Gains(1800, 200)), (1000.0, Gains(1800, 200, 50))],
                         ids=["continuous-pd", "1kHz-pid"])
def test_one_cars_train_response_is_the_lone_vehicles(rate, gains):
    """``maglev response --cars``: a train of one car responds as the lone vehicle does (same
    gaps and currents to 1e-12 of their largest)."""
    from maglev_core.analysis.response import linear_response
    from maglev_core.analysis.train import train_response
    a = train_response(P, train_from(P, [(0.6, 0.0)]), 450.0, gains, 1.0, control_rate_hz=rate)
    b = linear_response(P, 450.0, 0.6, 0.0, gains, 1.0, control_rate_hz=rate)
    assert a.names == b.names
    np.testing.assert_allclose(a.gap, b.gap, rtol=0, atol=1e-12 * np.abs(b.gap).max())
    np.testing.assert_allclose(a.current, b.current, rtol=0, atol=1e-12 * np.abs(b.current).max())


def test_a_disturbance_of_the_front_car_reaches_the_others_only_through_the_couplers():
    """z_b1 = 0.1 mm on car 1: uncoupled, cars 2 and 3 stay at rest (exactly); coupled, they move,
    less than car 1; and the front car's growth rate past the train's critical speed is positive."""
    from maglev_core.analysis.train import train_response
    free = train_response(P, train_from(P, PAPER_CARS, 0.0, 0.0), 400.0, G, 2.0)
    assert np.all(free.gap[:, 16:] == 0.0) and np.abs(free.gap[:, :16]).max() > 1e-5
    tied = train_response(P, train_from(P, PAPER_CARS), 400.0, G, 2.0)
    m1, m2 = np.abs(tied.gap[:, :16]).max(), np.abs(tied.gap[:, 16:32]).max()
    assert 0 < m2 < m1
    v = train_critical_speed(P, train_from(P, PAPER_CARS), G).critical_speed_kmh
    past = train_response(P, train_from(P, PAPER_CARS), v + 20.0, G, 20.0, dt=5e-3)
    assert past.envelope_growth_rate("car3/f4m4") > 0


def test_the_operating_point_is_the_loops_spectrum_and_turns_at_the_search_crossing():
    """TrainLoop.operating_point: one eigen-decomposition of the loop matrix. Its eigenvalues are
    log(eig(Phi)) / T of the sampled transition matrix (1e-9), its critical eigenvalue the one of
    largest |z|; it is stable 0.05 km/h below the search's 1 kHz critical speed and fails with the
    search's mode, car and frame 0.05 km/h above it."""
    from maglev_core.analysis.train import TrainLoop, train_critical_speed
    P = load_vehicle_params()
    tr = train_from(P, [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)])
    g = Gains(1800.0, 200.0)
    ref = train_critical_speed(P, tr, g, 1000.0)
    loop = TrainLoop(P, tr, g, 1000.0)
    z = np.linalg.eigvals(loop.matrix(500.0))
    op = loop.operating_point(500.0)
    want = np.log(z.astype(complex)) * 1000.0
    np.testing.assert_allclose(np.sort_complex(op.eigenvalues), np.sort_complex(want), rtol=1e-9, atol=1e-9)
    zc = z[np.argmax(np.abs(z))]
    assert op.critical.real == pytest.approx(float(np.log(abs(zc)) * 1000.0), rel=1e-9)
    assert loop.operating_point(ref.critical_speed_kmh - 0.05).failure_mode == "stable"
    above = loop.operating_point(ref.critical_speed_kmh + 0.05)
    assert (above.failure_mode, above.car, above.frame) == (ref.mode, ref.car, ref.frame)
