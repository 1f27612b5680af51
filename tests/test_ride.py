"""Ride quality (issue 13, items 3-6): the exact frequency response guideway -> car-body
acceleration (continuous and sampled with delay), PSD/RMS, Sperling W_z, ISO 2631-1 W_k, the
time response, ``maglev ride`` and ``maglev analyze`` on a log with a guideway."""
import json
import math

import numpy as np
import pytest

from maglev_core.ride import guideway as gw
from maglev_core import model
from maglev_core.ride import indices
from maglev_core.ride import quality as ride
from maglev_core.ride.time_response import time_response
from maglev_core.model.params import load_vehicle_params

P = load_vehicle_params(None)
G = model.Gains(1800.0, 200.0)


def test_reference_sperling_1hz_sine():
    """Issue 13 reference: a pure 1 Hz sinusoid of 0.1 m/s^2 RMS has W_z = 1.774."""
    assert indices.sperling_index([1.0], [0.1 * math.sqrt(2.0)]) == pytest.approx(1.774, abs=5e-4)
    t = np.arange(0.0, 20.0, 1e-3)
    ix = indices.indices_from_signal(t, 0.1 * math.sqrt(2.0) * np.sin(2 * math.pi * t))
    assert ix.sperling_wz == pytest.approx(1.774, abs=5e-4)
    assert ix.accel_rms_mps2 == pytest.approx(0.1, rel=1e-6)


def test_sperling_weighting_gbt5599():
    """F(f) = 0.325 f^2 (0.5-5.9 Hz), 400/f^2 (5.9-20 Hz), 1 above."""
    assert indices.sperling_weight([1.0, 5.0, 10.0, 30.0]) == pytest.approx([0.325, 8.125, 4.0, 1.0])
    # W_i = 3.57 (A^3 F/f)^0.1 and the 10th-power sum
    w1 = 3.57 * (0.2 ** 3 * 0.325 * 4 / 2.0) ** 0.1
    w2 = 3.57 * (0.1 ** 3 * 400 / 100 / 10.0) ** 0.1
    assert indices.sperling_index([2.0, 10.0], [0.2, 0.1]) == pytest.approx((w1 ** 10 + w2 ** 10) ** 0.1)


def test_iso2631_wk_weighting_table():
    """ISO 2631-1 Table 3, W_k (x1000): 0.5 Hz 418, 1 Hz 482, 2 Hz 531, 4 Hz 967, 5 Hz 1039,
    8 Hz 1036, 16 Hz 768, 31.5 Hz 405, 63 Hz 186."""
    f = [0.5, 1.0, 2.0, 4.0, 5.0, 8.0, 16.0, 31.5, 63.0]
    ref = [0.418, 0.482, 0.531, 0.967, 1.039, 1.036, 0.768, 0.405, 0.186]
    assert indices.iso_weighting(f) == pytest.approx(ref, abs=2e-3)


def test_reference_body_centre_430kmh_100m_sine():
    """Issue 13 reference: 430 km/h, no aero load, kp 1800 / kd 200, guideway sinusoid of 100 m
    wavelength and 1 mm amplitude: car-body centre acceleration amplitude 0.0896 m/s^2 (continuous)."""
    s = ride.sine_ride(P, 430.0, 0.0, 0.0, G, 100.0, 1e-3)
    assert s.accel_amplitude_mps2["centre"] == pytest.approx(0.0896, abs=5e-5)
    assert s.freq_hz == pytest.approx(430 / 3.6 / 100.0)


def test_sampled_frf_tends_to_continuous():
    """The zero-order-hold FRF converges to the continuous one as the rate rises (20 kHz within
    0.5 %, 20 times closer than 1 kHz)."""
    Om = 2 * math.pi / np.array([150.0, 60.0, 25.0, 8.0])
    c = ride.frequency_response(P, 350.0, 0.3, 0.0, G, Om)
    s20 = ride.frequency_response(P, 350.0, 0.3, 0.0, G, Om, control_rate_hz=20000.0)
    s1 = ride.frequency_response(P, 350.0, 0.3, 0.0, G, Om, control_rate_hz=1000.0)
    for pt in ("centre", "front"):
        e20 = np.max(np.abs(s20.H[pt] - c.H[pt]) / np.abs(c.H[pt]))
        e1 = np.max(np.abs(s1.H[pt] - c.H[pt]) / np.abs(c.H[pt]))
        assert e20 < 5e-3 and e20 < e1 / 15.0


@pytest.mark.parametrize("rate,delay,gains", [
    (None, 0, G),
    (1000.0, 0, G),
    (1000.0, 1, G),
    (500.0, 0, model.Gains(1800.0, 200.0, 50.0)),
])
def test_frf_agrees_with_time_response(rate, delay, gains):
    """The exact FRF (continuous, or sampled with zero-order hold and a computation delay, with or
    without integral action) against the loop simulated in time over a guideway sinusoid, at the
    car-body centre and front end: component at the excitation frequency within 0.1 %."""
    kmh = 300.0
    f = 2.0
    lam = kmh / 3.6 / f
    prof = gw.sine(lam, 1e-3)
    tr = time_response(P, kmh, 0.2, 0.1, gains, prof, 30.0, control_rate_hz=rate, delay_samples=delay,
                            substeps=5)
    fr = ride.frequency_response(P, kmh, 0.2, 0.1, gains, [2 * math.pi / lam], rate, delay)
    assert fr.stable
    for pt in ("centre", "front"):
        A = tr.fundamental(f, pt, skip_s=22.0)
        H = 1e-3 * fr.H[pt][0]
        assert abs(A - H) / abs(H) < 1e-3, pt


def test_unstable_loop_has_no_steady_state():
    """1 kHz with a 2-period delay is unstable at 300 km/h: no FRF (NaN), rows marked unstable."""
    fr = ride.frequency_response(P, 300.0, 0.0, 0.0, G, [0.1], control_rate_hz=1000.0, delay_samples=2)
    assert not fr.stable and np.isnan(fr.H["centre"][0])
    r = ride.ride_at_speed(P, 600.0, 0.6, 0.0, G, gw.spectrum_by_name("german_low"), lines=200)
    assert not r.stable and r.indices["centre"] is None        # above the 518.9 km/h critical speed


def test_realisation_response_is_the_frf_superposition():
    """The loop's time response to a seeded 300-line realisation of german_high equals, after the
    start-up transient, the sum of the FRF's steady-state harmonics (centre and front), and the
    model's RMS is that sum's mean square; a 40 s record's indices are near the model's (a finite
    record of a random guideway differs by its statistics, hence 15 %)."""
    sp = gw.spectrum_by_name("german_high")
    band = (2.0, 200.0)
    kmh = 250.0
    v = kmh / 3.6
    prof = gw.realise(sp, band, 300, seed=11)
    tr = time_response(P, kmh, 0.0, 0.0, G, prof, 45.0, dt=2e-3)
    fr = ride.frequency_response(P, kmh, 0.0, 0.0, G, prof.omega)
    model_ride = ride.ride_at_speed(P, kmh, 0.0, 0.0, G, sp, band, lines=300)
    sel = tr.t >= 25.0
    t = tr.t[sel]
    for pt in ("centre", "front"):
        H = fr.H[pt]
        sup = np.real(np.exp(1j * (np.multiply.outer(t, prof.omega * v) + prof.phase)) @ (prof.amplitude * H))
        a = tr.accel[pt][sel]
        assert np.sqrt(np.mean((a - sup) ** 2)) < 2e-3 * np.sqrt(np.mean(sup ** 2)), pt
        assert model_ride.indices[pt].accel_rms_mps2 == pytest.approx(
            np.sqrt(0.5 * np.sum(np.abs(H * prof.amplitude) ** 2)), rel=1e-9)
    meas = tr.indices("centre", skip_s=5.0)
    mod = model_ride.indices["centre"]
    assert meas.accel_rms_mps2 == pytest.approx(mod.accel_rms_mps2, rel=0.15)
    assert meas.iso_aw_mps2 == pytest.approx(mod.iso_aw_mps2, rel=0.15)
    assert meas.sperling_wz == pytest.approx(mod.sperling_wz, rel=0.15)


def test_ride_degrades_toward_critical_speed():
    """With the upward lift C_L = 0.6 (critical 518.9 km/h, Table 1) the lightly damped mode makes
    the end-of-body ride worse near the critical speed than at 400 km/h."""
    t = ride.ride_table(P, [400.0, 500.0, 515.0], 0.6, 0.0, G, gw.spectrum_by_name("german_low"), lines=800)
    assert t.critical_speed_kmh == pytest.approx(518.9, abs=0.2)
    wz = [r.indices["front"].sperling_wz for r in t.rows]
    assert wz[0] < wz[1] < wz[2]


def test_cli_ride_json(capsys):
    """``maglev ride --json`` for one speed: sine amplitude and spectrum RMS."""
    from maglev_bringup.cli import main
    assert main(["ride", "--json", "--speed", "430", "--sine", "100:0.001", "--kp", "1800", "--kd", "200"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["body_centre_accel_amplitude_mps2"] == pytest.approx(0.0896, abs=5e-5)
    assert main(["ride", "--json", "--speed", "430", "--spectrum", "german_low", "--band", "1:200",
                 "--control-rate", "1000"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = ride.ride_at_speed(P, 430.0, 0.0, 0.0, G, gw.spectrum_by_name("german_low"), (1.0, 200.0), 2000,
                             control_rate_hz=1000.0)
    assert out["body_centre_accel_rms_mps2"] == pytest.approx(ref.indices["centre"].accel_rms_mps2, rel=1e-12)
    assert main(["ride", "--json", "--speed", "430", "--band", "5:1"]) == 2
    assert "--band" in capsys.readouterr().err


def test_cli_ride_table_and_plots(tmp_path, capsys):
    from maglev_bringup.cli import main
    rc = main(["ride", "--speeds", "200:500:100", "--spectrum", "german_high", "--cl", "0.6", "--lines", "300",
               "--plot", str(tmp_path / "wz.png"), "--plot-psd", str(tmp_path / "psd.png"),
               "--out", str(tmp_path / "rows.csv")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "critical speed: 518.9 km/h (dynamic instability)" in out
    assert (tmp_path / "wz.png").stat().st_size > 1000 and (tmp_path / "psd.png").stat().st_size > 1000
    assert (tmp_path / "rows.csv").read_text().count("\n") == 5


def test_analyze_log_with_guideway(tmp_path):
    """``maglev analyze`` on a synthetic log with a guideway (sampled 1 kHz loop) reports W_z, ISO a_w
    and acceleration RMS at the centre and the ends, exactly those of the run it was written from."""
    from maglev_log.report import analyze_log_file
    from maglev_log.synthetic_log import write_synthetic_log
    sp = gw.spectrum_by_name("german_high")
    band = (2.0, 200.0)
    prof = gw.realise(sp, band, 100, seed=2, scale=0.2)     # gap errors well inside the 10 mm gap
    info = write_synthetic_log(tmp_path / "gw", duration_s=12.0, speed_kmh=250.0, cl=0.0, gains=G,
                               guideway=prof, with_monitor=False)
    rep, files = analyze_log_file(info["path"], tmp_path / "out", plots=False)
    assert rep.ride is not None and rep.ride["window_s"][0] == pytest.approx(2.0)
    # the same run computed directly: the log carries it faithfully
    tr = time_response(P, 250.0, 0.0, 0.0, G, prof, 12.0, control_rate_hz=1000.0, substeps=4)
    k = slice(0, None, 4)
    t = tr.t[k]
    sel = t >= 2.0 - 1e-9
    pos = ride.point_positions(P)
    assert rep.failure_mode == "stable"
    for pt in ("centre", "front", "rear"):
        ref = indices.indices_from_signal(t[sel], tr.accel[pt][k][sel])
        got = rep.ride["points"][pt]
        assert got["x_m"] == pos[pt]
        assert got["accel_rms_mps2"] == pytest.approx(ref.accel_rms_mps2, rel=1e-6), pt
        assert got["sperling_wz"] == pytest.approx(ref.sperling_wz, rel=1e-6), pt
        assert got["iso_aw_mps2"] == pytest.approx(ref.iso_aw_mps2, rel=1e-6), pt
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Ride (car body, vertical)" in md and "Sperling W_z" in md
    assert json.loads((tmp_path / "out" / "report.json").read_text())["ride"]["points"]["centre"]["sperling_wz"] > 0
    # a log without a guideway has no ride section
    plain = write_synthetic_log(tmp_path / "plain", duration_s=3.0, speed_kmh=300.0, with_monitor=False)
    rep2, _ = analyze_log_file(plain["path"], tmp_path / "out2", plots=False)
    assert rep2.ride is None


@pytest.mark.parametrize("f0", [1.0, 1.5, 1.13, 2.37, 4.9, 7.3])
def test_a_sinusoids_index_does_not_depend_on_where_its_frequency_falls(f0):
    """Issue 26 case 18: a 0.2 m/s^2 RMS sinusoid (20 s at 1 kHz) reads the W_z of its one line
    (sperling_index at f0, amplitude 0.2 sqrt 2) within 0.1 %, on the 0.2 Hz lines of the 5 s
    records (1.0, 4.9) or between them (1.5 read 2.14 before); ISO a_w = W_k(f0) 0.2 within 0.5 %."""
    t = np.arange(0.0, 20.0, 1e-3)
    a = 0.2 * math.sqrt(2.0) * np.sin(2 * math.pi * f0 * t + 0.3)
    ix = indices.indices_from_signal(t, a)
    assert ix.sperling_wz == pytest.approx(indices.sperling_index(f0, 0.2 * math.sqrt(2.0)), rel=1e-3)
    assert ix.iso_aw_mps2 == pytest.approx(0.2 * float(indices.iso_weighting(f0)), rel=5e-3)


def test_two_tones_and_noise_read_as_their_lines():
    """Two tones off the lines over a weak broadband floor: W_z within 1 % of the two lines' (the
    floor adds its own small share, bounded here by the index of the floor alone)."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 40.0, 1e-3)
    a1, a2 = 0.15, 0.08
    floor = 0.005 * rng.standard_normal(len(t))
    a = a1 * np.sin(2 * math.pi * 1.33 * t) + a2 * np.sin(2 * math.pi * 6.71 * t + 1.0) + floor
    lines = indices.sperling_index([1.33, 6.71], [a1, a2])
    wz = indices.indices_from_signal(t, a).sperling_wz
    wz_floor = indices.indices_from_signal(t, floor).sperling_wz
    assert lines <= wz * 1.01 and wz ** 10 <= (lines ** 10 + wz_floor ** 10) * 1.05
