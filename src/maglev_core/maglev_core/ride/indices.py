"""Ride indices of a vertical acceleration: Sperling W_z and the ISO 2631-1 weighted RMS a_w,
of a spectrum of lines (the model's) or of a recorded signal.

* Sperling W_z in the GB/T 5599 form for a spectrum of harmonics,
  W = (sum W_i^10)^0.1, W_i = 3.57 (A_i^3 F(f_i)/f_i)^0.1, A_i the amplitude
  (m/s^2), vertical F = 0.325 f^2 (0.5 <= f < 5.9 Hz), 400/f^2 (5.9 <= f < 20),
  1 (f >= 20), 0 below 0.5 Hz. From a PSD or a record: harmonics of an
  analysis record of ``record_s`` (5 s) in 0.5..40 Hz, A_k = sqrt(2 S_a(f_k) df),
  df = 1/record_s; a recorded signal is cut into such windows (Hann, half overlap) and their
  mean squared amplitudes used, a tone gathered into one line at its frequency (the model and a
  recorded run then compare, and a sinusoid reads the same wherever its frequency falls).
* ISO 2631-1 W_k-weighted RMS a_w (Annex A filter: band limiting 0.4/100 Hz,
  a-v transition 12.5 Hz, upward step 2.37/3.35 Hz) over 0.5..80 Hz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Sperling frequency range (Hz) and analysis record (s) for PSDs and records.
SPERLING_BAND_HZ = (0.5, 40.0)
SPERLING_RECORD_S = 5.0
#: ISO 2631-1 evaluation range (Hz).
ISO_BAND_HZ = (0.5, 80.0)


def sperling_weight(f):
    """Vertical frequency weighting F(f) of the Sperling index (GB/T 5599)."""
    f = np.asarray(f, float)
    return np.where(f < 0.5, 0.0,
                    np.where(f < 5.9, 0.325 * f * f, np.where(f < 20.0, 400.0 / np.maximum(f, 1e-300) ** 2, 1.0)))


def sperling_index(freq_hz, amplitude_mps2) -> float:
    """W_z = (sum W_i^10)^0.1, W_i = 3.57 (A_i^3 F(f_i)/f_i)^0.1, harmonics (f_i Hz, A_i m/s^2 amplitude)."""
    f = np.atleast_1d(np.asarray(freq_hz, float))
    a = np.abs(np.atleast_1d(np.asarray(amplitude_mps2, float)))
    ok = f > 0
    s = float(np.sum(a[ok] ** 3 * sperling_weight(f[ok]) / f[ok]))
    return 3.57 * s ** 0.1 if s > 0 else 0.0


# ISO 2631-1 Annex A, W_k (Table A.1)
_WK = dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, Q4=0.63, f5=2.37, Q5=0.91, f6=3.35, Q6=0.91)


def iso_weighting(freq_hz):
    """|W_k(f)| of ISO 2631-1 Annex A (vertical, seated/standing): band limiting
    (2nd-order Butterworth high-pass 0.4 Hz, low-pass 100 Hz), acceleration-velocity
    transition (f3 = f4 = 12.5 Hz, Q4 = 0.63) and upward step (f5 = 2.37 Hz, Q5 = 0.91,
    f6 = 3.35 Hz, Q6 = 0.91)."""
    f = np.asarray(freq_hz, float)
    p = 2j * math.pi * f
    c = _WK
    w1, w2, w3, w4, w5, w6 = (2 * math.pi * c[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6"))
    q1 = 1.0 / math.sqrt(2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        Hh = 1.0 / (1.0 + w1 / (q1 * p) + (w1 / p) ** 2)
        Hl = 1.0 / (1.0 + p / (q1 * w2) + (p / w2) ** 2)
        Ht = (1.0 + p / w3) / (1.0 + p / (c["Q4"] * w4) + (p / w4) ** 2)
        Hs = ((1.0 + p / (c["Q5"] * w5) + (p / w5) ** 2) / (1.0 + p / (c["Q6"] * w6) + (p / w6) ** 2)
              * (w5 / w6) ** 2)
        H = np.abs(Hh * Hl * Ht * Hs)
    return np.where(f > 0, H, 0.0)


def iso_rms_lines(freq_hz, variance, band_hz=ISO_BAND_HZ) -> float:
    """a_w of lines (f_i, mean square var_i in (m/s^2)^2) in the ISO band."""
    f = np.asarray(freq_hz, float)
    var = np.asarray(variance, float)
    sel = (f >= band_hz[0]) & (f <= band_hz[1])
    return float(math.sqrt(np.sum(iso_weighting(f[sel]) ** 2 * var[sel])))


@dataclass(frozen=True)
class RideIndices:
    """Ride indices of one point of the car body (vertical).

    accel_rms_mps2 : unweighted RMS acceleration
    sperling_wz : Sperling W_z
    iso_aw_mps2 : ISO 2631-1 W_k-weighted RMS
    """

    accel_rms_mps2: float
    sperling_wz: float
    iso_aw_mps2: float

    def to_dict(self):
        return {"accel_rms_mps2": self.accel_rms_mps2, "sperling_wz": self.sperling_wz,
                "iso_aw_mps2": self.iso_aw_mps2}


def sperling_from_psd(freq_hz, psd, record_s: float = SPERLING_RECORD_S, band_hz=SPERLING_BAND_HZ,
                      psd_fn=None) -> float:
    """W_z of an acceleration PSD (one-sided, (m/s^2)^2/Hz) on the harmonics of a ``record_s`` record.

    ``psd_fn(f)`` evaluates the PSD at the harmonics f_k = k/record_s; by default it is
    interpolated from (freq_hz, psd).
    """
    df = 1.0 / float(record_s)
    k0 = max(1, int(math.ceil(band_hz[0] / df - 1e-9)))
    k1 = int(math.floor(band_hz[1] / df + 1e-9))
    fk = df * np.arange(k0, k1 + 1)
    if psd_fn is None:
        Sk = np.interp(fk, freq_hz, psd, left=0.0, right=0.0)
    else:
        Sk = psd_fn(fk)
    return sperling_index(fk, np.sqrt(2.0 * np.maximum(Sk, 0.0) * df))


#: a spectral peak whose Hann main lobe (5 lines) carries this many times the mean power of the
#: lines around it is a tone: its power is given to one line at its frequency
TONE_PROMINENCE = 10.0
#: half-width (lines) of the Hann window's main lobe, and of the neighbourhood a tone stands out of
_LOBE, _AROUND = 2, 8


def record_lines(t, a, record_s: float = SPERLING_RECORD_S):
    """The spectral lines of a recorded acceleration a(t) (m/s^2, evenly sampled) on the harmonics
    of a ``record_s`` record: ``(f (Hz), amplitude^2 ((m/s^2)^2))``.

    Welch: Hann-windowed ``record_s`` windows overlapping by half (mean removed in each; a record
    shorter than ``record_s`` is one window), power normalised so the lines' mean squares sum to
    the signal's. A tone between two harmonics leaks into several lines of any window; since W_z
    grows with the cube of each line's amplitude, split energy would lower it (a 1.5 Hz tone on the
    0.2 Hz lines of 5 s records read 2.14 instead of 2.27). So each tone (a peak whose main lobe
    stands :data:`TONE_PROMINENCE` times above the lines around it) is estimated as one line: the
    lobe's power, at the lobe's power-weighted frequency. A broadband spectrum keeps its lines.
    """
    t = np.asarray(t, float)
    a = np.asarray(a, float)
    if len(t) < 4:
        raise ValueError("need at least 4 acceleration samples")
    dt = float(np.median(np.diff(t)))
    n = max(4, min(len(a), int(round(record_s / dt))))
    step = max(1, n // 2)
    segs = [a[i:i + n] for i in range(0, len(a) - n + 1, step)] or [a]
    n = len(segs[0])
    w = np.hanning(n + 2)[1:-1]                  # no zero end points (n = 4 still works)
    norm = 4.0 / (n * float(np.sum(w * w)))
    power = np.zeros(n // 2 + 1)
    for sg in segs:
        X = np.fft.rfft(w * (sg - sg.mean()))
        power += norm * np.abs(X) ** 2           # amplitude^2 of each harmonic
    power /= len(segs)
    power[0] = 0.0
    if n % 2 == 0:
        power[-1] /= 2.0
    f = np.fft.rfftfreq(n, dt)
    return _tones_as_lines(f, power)


def _tones_as_lines(f, power):
    """Each tone's main lobe gathered into one line (see :func:`record_lines`)."""
    p = power.copy()
    fl = f.copy()
    m = len(p)
    taken = np.zeros(m, bool)
    peaks = [k for k in range(1, m - 1) if p[k] > 0 and p[k] >= p[k - 1] and p[k] >= p[k + 1]]
    for k in sorted(peaks, key=lambda k: -power[k]):
        lo, hi = max(1, k - _LOBE), min(m, k + _LOBE + 1)
        if taken[lo:hi].any():
            continue
        around = np.r_[power[max(1, k - _AROUND):lo], power[hi:min(m, k + _AROUND + 1)]]
        lobe = power[lo:hi]
        if not len(around) or lobe.mean() < TONE_PROMINENCE * max(around.mean(), 1e-300):
            continue
        tot = float(lobe.sum())
        fl[k] = float(np.sum(f[lo:hi] * lobe) / tot)
        p[lo:hi] = 0.0
        p[k] = tot
        taken[lo:hi] = True
    return fl, p


def indices_from_signal(t, a, record_s: float = SPERLING_RECORD_S) -> RideIndices:
    """Ride indices of a recorded acceleration a(t) (m/s^2, evenly sampled).

    RMS over the record (mean removed); Sperling and ISO from the lines of
    :func:`record_lines` (Welch-averaged Hann windows of ``record_s``, a tone as one line at its
    frequency, so a sinusoid's index does not depend on where its frequency falls on the lines).
    """
    f, power = record_lines(t, a, record_s)
    sel = (f >= SPERLING_BAND_HZ[0]) & (f <= SPERLING_BAND_HZ[1]) & (power > 0)
    wz = sperling_index(f[sel], np.sqrt(power[sel]))
    aw = iso_rms_lines(f, power / 2.0)
    return RideIndices(float(np.std(np.asarray(a, float))), wz, aw)
