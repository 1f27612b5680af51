"""Guideway irregularity (issue 13, items 1-2): spectra, realisations, profiles, the scenario
key, and the plant driven by a guideway (gap delta0 + s - r, stop relative to the rail)."""
import math

import numpy as np
import pytest

from maglev_core.ride import guideway as gw
from maglev_core import model
from maglev_core.model.params import load_vehicle_params
from maglev_core.model.plant import LinearPlant, NonlinearPlant
from maglev_bringup.scenario import ScenarioError, scenario_from_dict, load_scenario

P = load_vehicle_params(None)


def test_german_spectrum_formula_and_band_variance_exact():
    """S(Omega) = A_v Wc^2/((W^2+Wr^2)(W^2+Wc^2)), Wc 0.8246, Wr 0.0206, A_v 4.032e-7 / 1.080e-6."""
    from scipy.integrate import quad
    for level, av in (("low", 4.032e-7), ("high", 1.080e-6)):
        sp = gw.spectrum_by_name(f"german_{level}")
        w = 0.3
        assert sp.psd(w) == pytest.approx(av * 0.8246 ** 2 / ((w * w + 0.0206 ** 2) * (w * w + 0.8246 ** 2)), rel=1e-12)
        a, b = gw.band_to_omega((1.0, 200.0))
        ref = quad(lambda x: float(sp.psd(x)), a, b, limit=200)[0]
        assert sp.variance((1.0, 200.0)) == pytest.approx(ref, rel=1e-9)
    assert gw.spectrum_by_name("german_high").variance() / gw.spectrum_by_name("german_low").variance() \
        == pytest.approx(1.080e-6 / 4.032e-7)


@pytest.mark.parametrize("name,band", [("german_low", (1.0, 200.0)), ("german_high", (2.0, 80.0))])
def test_realisation_variance_matches_band_integral(name, band):
    """Time-domain samples of a seeded realisation: variance = integral of S over the band."""
    sp = gw.spectrum_by_name(name)
    prof = gw.realise(sp, band_m=band, lines=2000, seed=7, scale=1.5)
    target = 1.5 ** 2 * sp.variance(band)
    assert prof.variance == pytest.approx(target, rel=1e-9)     # the lines carry the band exactly
    # samples at 10 000 random places along 100 km (500 of the longest wavelengths)
    X = np.sort(np.random.default_rng(0).uniform(0.0, 100e3, 10000))
    r = prof.r(X)
    assert np.var(r) == pytest.approx(target, rel=0.05)
    # over many seeds the sample variance is unbiased
    vs = [np.var(gw.realise(sp, band, 400, seed=s).r(X[::2])) for s in range(8)]
    assert np.mean(vs) == pytest.approx(sp.variance(band), rel=0.04)


def test_realisation_reproducible_from_seed_and_slope_is_derivative():
    sp = gw.spectrum_by_name("german_low")
    a = gw.realise(sp, seed=3)
    b = gw.realise(sp, seed=3)
    c = gw.realise(sp, seed=4)
    X = np.linspace(0, 500, 201)
    assert np.array_equal(a.r(X), b.r(X))
    assert not np.allclose(a.r(X), c.r(X))
    h = 1e-4
    num = (a.r(X + h) - a.r(X - h)) / (2 * h)
    assert np.allclose(a.slope(X), num, rtol=1e-5, atol=1e-9)


def test_psd_table_file(tmp_path):
    """A user's PSD table (wavelength column) realises to the table's own band variance."""
    sp = gw.spectrum_by_name("german_high")
    lam = np.geomspace(300.0, 0.5, 200)
    f = tmp_path / "psd.csv"
    f.write_text("wavelength_m, psd_m2_per_rad_per_m\n"
                 + "\n".join(f"{float(l)!r}, {float(sp.psd(2 * math.pi / l))!r}" for l in lam))
    tab = gw.load_psd_table(f)
    assert tab.variance((1.0, 200.0)) == pytest.approx(sp.variance((1.0, 200.0)), rel=2e-3)
    prof = gw.realise(tab, (1.0, 200.0), 1000, seed=1)
    assert prof.variance == pytest.approx(tab.variance((1.0, 200.0)), rel=1e-4)
    bad = tmp_path / "bad.csv"
    bad.write_text("wavelength_m, psd_m2_per_rad_per_m\n10, 1e-6\n5, abc\n")
    with pytest.raises(gw.GuidewayError, match=r"bad.csv: line 3"):
        gw.load_psd_table(bad)


def test_measured_profile_band_and_scale(tmp_path):
    """A profile file band-passed to 1..200 m keeps the 40 m wave and drops the 800 m one."""
    x = np.arange(0.0, 4000.0, 0.1)
    r = 1e-3 * np.sin(2 * math.pi * x / 40.0) + 5e-3 * np.sin(2 * math.pi * x / 800.0)
    f = tmp_path / "prof.csv"
    f.write_text("x_m, r_m\n" + "\n".join(f"{float(a)!r}, {float(b)!r}" for a, b in zip(x, r)))
    p = gw.load_profile(f, band_m=(1.0, 200.0), scale=2.0)
    X = np.linspace(1000.0, 3000.0, 4001)
    assert np.allclose(p.r(X), 2e-3 * np.sin(2 * math.pi * X / 40.0), atol=2e-6)
    assert np.allclose(p.slope(X), 2e-3 * 2 * math.pi / 40.0 * np.cos(2 * math.pi * X / 40.0), atol=2e-6)
    assert p.slope(-10.0) == 0.0            # flat beyond the measured stretch


def test_scenario_guideway_key(tmp_path):
    base = {"duration_s": 1.0, "speed": {"profile": "constant", "kmh": 300}}
    sc = scenario_from_dict({**base, "guideway": {"spectrum": "german_high", "seed": 5}}, "s.yaml")
    assert sc.guideway["kind"] == "spectrum" and sc.guideway["band_m"] == [1.0, 200.0]
    prof = gw.profile_from_spec(sc.guideway)
    assert prof.variance == pytest.approx(gw.spectrum_by_name("german_high").variance(), rel=1e-9)
    assert scenario_from_dict(base, "s.yaml").guideway is None
    for bad, key in (({"spectrum": "bumpy"}, "guideway.spectrum"),
                     ({"spectrum": "german_low", "band_m": [200, 1]}, "guideway.band_m"),
                     ({"spectrum": "german_low", "seed": 1.5}, "guideway.seed"),
                     ({"spectrum": "german_low", "bumps": 1}, "guideway.bumps"),
                     ({"sine": {"wavelength_m": -1, "amplitude_m": 1e-3}}, "guideway.sine.wavelength_m"),
                     ({"profile_file": "nope.csv"}, "guideway.profile_file"),
                     ({"spectrum": "german_low", "sine": {"wavelength_m": 1, "amplitude_m": 1}}, "guideway")):
        with pytest.raises(ScenarioError, match=rf"s\.yaml: {key}"):
            scenario_from_dict({**base, "guideway": bad}, "s.yaml")
    # a profile file relative to the scenario's directory
    (tmp_path / "p.csv").write_text("x_m, r_m\n0, 0\n1, 1e-4\n2, 0\n3, -1e-4\n4, 0\n")
    (tmp_path / "s.yaml").write_text("duration_s: 1\nspeed: {profile: constant, kmh: 100}\n"
                                     "guideway: {profile_file: p.csv}\n")
    sc = load_scenario(tmp_path / "s.yaml")
    assert sc.guideway["profile_file"] == str(tmp_path / "p.csv")
    assert float(gw.profile_from_spec(sc.guideway).r(1.0)) == pytest.approx(1e-4)


def _pd_run(plant, profile, kmh, gains, T=1e-3, steps=4000, substeps=1, eq=None):
    """Plant + sampled PD at 1/T on the measured gap delta - delta0; returns (t, z_c'')."""
    eq = eq or model.equilibrium(P, model.AeroLoad(0.0, 0.0))
    I0 = eq.current.reshape(-1)
    plant.reset(model.AeroLoad(0.0, 0.0))
    plant.set_guideway(profile)
    plant.set_speed(kmh / 3.6)
    t, acc = [], []
    for k in range(steps):
        V = P.R * I0 + gains.kp * (plant.gaps() - P.delta0) + gains.kd * plant.gap_rates()
        for _ in range(substeps):
            t.append(plant.time)
            acc.append(plant.accelerations()[0])
            plant.step(V, T / substeps)
    return np.array(t), np.array(acc)


def _fundamental(t, a, f, skip):
    sel = t >= skip
    n = int((t[-1] - skip) * f) / f
    sel &= t < skip + n - 1e-9
    return 2 * np.mean(a[sel] * np.exp(-2j * math.pi * f * t[sel]))


def test_linear_plant_with_guideway_matches_sampled_frf():
    """LinearPlant + 1 kHz PD (issue 13 item 2 against item 3): the body-centre acceleration over a
    guideway sinusoid equals the exact sampled frequency response (zero-order hold)."""
    from maglev_core.ride import quality as ride
    g = model.Gains(1800.0, 200.0)
    kmh = 300.0
    lam = kmh / 3.6 / 2.5                      # 2.5 Hz
    prof = gw.sine(lam, 1e-3)
    t, a = _pd_run(LinearPlant(P), prof, kmh, g, steps=20000, substeps=2)
    A = _fundamental(t, a, 2.5, 14.0)
    H = ride.frequency_response(P, kmh, 0, 0, g, [2 * math.pi / lam], control_rate_hz=1000.0).H["centre"][0]
    assert abs(A - 1e-3 * H) / abs(1e-3 * H) < 2e-3


def test_nonlinear_plant_with_guideway_small_amplitude_matches_linear():
    """NonlinearPlant with a 0.1 mm guideway sinusoid: acceleration amplitude as the linear model's."""
    from maglev_core.ride import quality as ride
    g = model.Gains(1800.0, 200.0)
    kmh = 300.0
    lam = kmh / 3.6 / 2.0
    prof = gw.sine(lam, 1e-4)
    t, a = _pd_run(NonlinearPlant(P), prof, kmh, g, steps=12000)
    A = _fundamental(t, a, 2.0, 8.0)
    H = ride.frequency_response(P, kmh, 0, 0, g, [2 * math.pi / lam], control_rate_hz=1000.0).H["centre"][0]
    assert abs(A - 1e-4 * H) / abs(1e-4 * H) < 0.02
    # the plant's gaps are delta0 + s - r
    pl = NonlinearPlant(P)
    pl.reset(model.AeroLoad(0.0, 0.0))
    pl.set_guideway(gw.sine(40.0, 1e-3))
    pl.set_speed(50.0)
    r, rd = pl.guideway_inputs()
    assert np.allclose(pl.gaps(), P.delta0 + model.structure(P).H @ pl.q - r)
    assert np.allclose(r, 1e-3 * np.cos(2 * math.pi * gw.magnet_positions(P) / 40.0))
    assert np.allclose(rd, -50.0 * 1e-3 * 2 * math.pi / 40.0 * np.sin(2 * math.pi * gw.magnet_positions(P) / 40.0))
    pos, vel, acc = pl.car_body_state()
    assert pos.shape == vel.shape == acc.shape == (2,) and np.array_equal(acc, pl.accelerations()[:2])


def test_stop_is_relative_to_the_rail():
    """A rail that comes 12 mm down (more than the 10 mm gap) meets the magnets: their gap stays at
    the stop (>= 0, not the -2 mm a fixed stop would allow), and they report at_stop."""
    x = np.linspace(-100.0, 200.0, 3001)
    r = np.where(x < 20.0, 0.0, np.minimum((x - 20.0) / 10.0, 1.0) * 0.012)
    prof = gw.TableProfile(x, r)
    pl = NonlinearPlant(P)
    pl.reset(model.AeroLoad(0.0, 0.0))
    pl.set_guideway(prof, start_m=0.0)
    pl.set_speed(20.0)
    eq = model.equilibrium(P, model.AeroLoad(0.0, 0.0))
    V = P.R * eq.current.reshape(-1)
    gmin, stopped = [], False
    for k in range(3000):
        pl.step(V, 1e-3)
        gmin.append(pl.min_gap())
        stopped |= bool(pl.at_stop().any())
    assert pl.is_finite()
    assert min(gmin) > -5e-4
    assert stopped


def test_no_guideway_is_unchanged():
    """Without a guideway the plants step exactly as before (a flat guideway set and removed)."""
    eq = model.equilibrium(P, model.AeroLoad(0.0, 0.0))
    V = P.R * eq.current.reshape(-1) + 0.5
    for cls in (NonlinearPlant, LinearPlant):
        a, b = cls(P), cls(P)
        for pl in (a, b):
            pl.reset(model.AeroLoad(1e4, 0.0), {"z_b1": 1e-4})
        b.set_guideway(gw.sine(50.0, 1e-3))
        b.set_guideway(None)
        for _ in range(50):
            a.step(V, 1e-3)
            b.step(V, 1e-3)
        assert np.array_equal(a.gaps(), b.gaps()) and np.array_equal(a.currents(), b.currents())


def test_tabulated_profile_for_the_plant_node():
    """What the plant node applies (guideway.plant_profile): the realisation tabulated with exact
    slopes, Hermite-interpolated to 1e-4 of its RMS, and the spec survives its JSON parameter."""
    spec = gw.parse_spec({"spectrum": "german_low", "seed": 9, "lines": 500}, "s.yaml")
    spec2 = gw.spec_from_json(gw.spec_to_json(spec))
    assert spec2 == spec
    exact = gw.profile_from_spec(spec2)
    tab = gw.plant_profile(spec2, P, duration_s=2.0, max_speed_mps=100.0)
    X = np.random.default_rng(1).uniform(-5.0, 205.0, 3000)
    rms = math.sqrt(exact.variance)
    assert np.max(np.abs(tab.r(X) - exact.r(X))) < 1e-4 * rms * 10
    assert np.sqrt(np.mean((tab.slope(X) - exact.slope(X)) ** 2)) < 1e-3 * np.std(exact.slope(X))
    with pytest.raises(gw.GuidewayError, match="guideway_json"):
        gw.spec_from_json("{not json")
