"""Guideway irregularity spectra (docs/guideway.md): the one-sided spatial PSDs a profile is
realised from (:mod:`maglev_core.ride.guideway`) and the ride's frequency-domain estimate
(:mod:`maglev_core.ride.quality`) is taken over.

Spectra S(Omega) are one-sided in the spatial angular frequency Omega (rad/m), in
m^2/(rad/m): the variance of r over a wavelength band [lambda_min, lambda_max] is the integral
of S over [2 pi/lambda_max, 2 pi/lambda_min].

:class:`GermanSpectrum`  the German high-speed spectra (low and high disturbance),
S = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2)).
:class:`TableSpectrum`   a user's PSD table (log-log interpolation, :func:`load_psd_table`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from maglev_core.files import MAX_TABLE_BYTES, read_text
from maglev_core.errors import GuidewayError

#: German high-speed spectra: Omega_c, Omega_r (rad/m) and A_v (m rad) per disturbance level.
GERMAN_OMEGA_C = 0.8246
GERMAN_OMEGA_R = 0.0206
GERMAN_A_V = {"low": 4.032e-7, "high": 1.080e-6}
#: Spectrum names accepted by :func:`spectrum_by_name` (scenario key ``guideway.spectrum``).
SPECTRUM_NAMES = ("german_low", "german_high")
#: Default wavelength band, m (ride-relevant: 1 m to 200 m).
DEFAULT_BAND_M = (1.0, 200.0)
#: Default number of lines of a realisation.
DEFAULT_LINES = 2000


# --------------------------------------------------------------------------
# spectra
# --------------------------------------------------------------------------
def band_to_omega(band_m) -> tuple:
    """Wavelength band (lambda_min, lambda_max) in m -> (Omega_min, Omega_max) in rad/m."""
    lo, hi = (float(band_m[0]), float(band_m[1]))
    if not (lo > 0 and hi > lo and math.isfinite(hi)):
        raise GuidewayError(f"wavelength band: need 0 < min < max, got {band_m!r}")
    return 2.0 * math.pi / hi, 2.0 * math.pi / lo


class Spectrum:
    """One-sided spatial PSD S(Omega), m^2/(rad/m), Omega in rad/m."""

    name = "spectrum"

    def psd(self, omega):
        raise NotImplementedError

    def band_variance(self, omega_lo, omega_hi):
        """Integral of S over [omega_lo, omega_hi] (arrays allowed), m^2."""
        omega_lo = np.atleast_1d(np.asarray(omega_lo, float))
        omega_hi = np.atleast_1d(np.asarray(omega_hi, float))
        # composite Simpson on a log grid inside each interval (smooth spectra)
        n = 16
        u = np.linspace(0.0, 1.0, 2 * n + 1)
        llo, lhi = np.log(omega_lo)[:, None], np.log(omega_hi)[:, None]
        lw = llo + (lhi - llo) * u[None, :]
        w = np.exp(lw)
        f = self.psd(w) * w                      # dOmega = Omega dlnOmega
        wts = np.ones(2 * n + 1)
        wts[1:-1:2], wts[2:-1:2] = 4.0, 2.0
        return (f @ wts) * (lhi - llo)[:, 0] / (6.0 * n)

    def variance(self, band_m=DEFAULT_BAND_M) -> float:
        """Variance of r over a wavelength band (m^2)."""
        a, b = band_to_omega(band_m)
        return float(self.band_variance(a, b)[0])

    def to_dict(self) -> dict:
        return {"spectrum": self.name}


@dataclass(frozen=True)
class GermanSpectrum(Spectrum):
    """S(Omega) = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2)), m^2/(rad/m).

    ``level``: ``low`` (A_v = 4.032e-7 m rad) or ``high`` (1.080e-6 m rad)
    disturbance.
    """

    level: str = "low"
    A_v: float = field(default=None)
    omega_c: float = GERMAN_OMEGA_C
    omega_r: float = GERMAN_OMEGA_R

    def __post_init__(self):
        if self.level not in GERMAN_A_V:
            raise GuidewayError(f"German spectrum: level must be 'low' or 'high', got {self.level!r}")
        if self.A_v is None:
            object.__setattr__(self, "A_v", GERMAN_A_V[self.level])

    @property
    def name(self):
        return f"german_{self.level}"

    def psd(self, omega):
        w2 = np.asarray(omega, float) ** 2
        return self.A_v * self.omega_c ** 2 / ((w2 + self.omega_r ** 2) * (w2 + self.omega_c ** 2))

    def band_variance(self, omega_lo, omega_hi):
        """Exact: S = A Wc^2/(Wc^2 - Wr^2) [1/(W^2 + Wr^2) - 1/(W^2 + Wc^2)]."""
        a = np.asarray(omega_lo, float)
        b = np.asarray(omega_hi, float)
        wc, wr = self.omega_c, self.omega_r
        k = self.A_v * wc * wc / (wc * wc - wr * wr)
        prim = lambda w: np.arctan(w / wr) / wr - np.arctan(w / wc) / wc  # noqa: E731
        return np.atleast_1d(k * (prim(b) - prim(a)))


@dataclass(frozen=True)
class TableSpectrum(Spectrum):
    """A PSD table, log-log interpolated (zero outside the table).

    omega : rad/m, increasing; psd : m^2/(rad/m), positive.
    """

    omega: tuple
    psd_values: tuple
    source: str = "<table>"

    def __post_init__(self):
        w = np.asarray(self.omega, float)
        s = np.asarray(self.psd_values, float)
        if w.ndim != 1 or len(w) < 2 or len(w) != len(s):
            raise GuidewayError(f"{self.source}: a PSD table needs at least two (frequency, psd) rows")
        if not np.all(np.isfinite(w)) or not np.all(np.isfinite(s)):
            raise GuidewayError(f"{self.source}: PSD table values must be finite numbers")
        if np.any(w <= 0) or np.any(np.diff(w) <= 0):
            raise GuidewayError(f"{self.source}: PSD table frequencies must be positive and increasing "
                                "(wavelengths decreasing)")
        if np.any(s <= 0):
            raise GuidewayError(f"{self.source}: PSD table values must be positive")
        object.__setattr__(self, "omega", tuple(w))
        object.__setattr__(self, "psd_values", tuple(s))

    name = "table"

    def psd(self, omega):
        w = np.asarray(omega, float)
        lw, ls = np.log(np.asarray(self.omega)), np.log(np.asarray(self.psd_values))
        out = np.exp(np.interp(np.log(np.maximum(w, 1e-300)), lw, ls))
        return np.where((w >= self.omega[0]) & (w <= self.omega[-1]), out, 0.0)

    def to_dict(self):
        return {"psd_table": self.source}


def spectrum_by_name(name: str) -> Spectrum:
    """``german_low`` or ``german_high``."""
    if name == "german_low":
        return GermanSpectrum("low")
    if name == "german_high":
        return GermanSpectrum("high")
    raise GuidewayError(f"unknown spectrum {name!r}; choose from {', '.join(SPECTRUM_NAMES)}")


def read_columns(path: Path, what: str = "table"):
    """(header names or None, rows of floats) of a CSV / whitespace table with '#' comments."""
    text = read_text(path, what, GuidewayError, max_bytes=MAX_TABLE_BYTES)
    header, rows = None, []
    for ln, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [p for p in line.replace(",", " ").replace(";", " ").split()]
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            if header is None and not rows:
                header = [p.strip().lower() for p in parts]
                continue
            raise GuidewayError(f"{path}: line {ln}: expected numbers, got {line!r}") from None
        if len(rows[-1]) < 2:
            raise GuidewayError(f"{path}: line {ln}: expected two columns, got {line!r}")
    if len(rows) < 2:
        raise GuidewayError(f"{path}: expected at least two rows of numbers")
    return header, np.array([r[:2] for r in rows])


def load_psd_table(path) -> TableSpectrum:
    """Read a PSD table: two columns, the first ``omega_rad_per_m`` (default),
    ``wavelength_m`` or ``cycles_per_m`` (named in a header line), the second the PSD in
    m^2/(rad/m) (``psd_m2_per_rad_per_m``, default) or m^2/(cycle/m) (``psd_m2_per_cycle_per_m``)."""
    path = Path(path)
    header, a = read_columns(path)
    xname = header[0] if header else "omega_rad_per_m"
    yname = header[1] if header and len(header) > 1 else "psd_m2_per_rad_per_m"
    x, s = a[:, 0], a[:, 1]
    if xname == "omega_rad_per_m":
        w = x
    elif xname == "wavelength_m":
        if np.any(x <= 0):
            raise GuidewayError(f"{path}: wavelength_m must be positive")
        w = 2.0 * math.pi / x
    elif xname == "cycles_per_m":
        w = 2.0 * math.pi * x
    else:
        raise GuidewayError(f"{path}: first column {xname!r}: expected omega_rad_per_m, "
                            "wavelength_m or cycles_per_m")
    if yname == "psd_m2_per_rad_per_m":
        pass
    elif yname == "psd_m2_per_cycle_per_m":
        s = s / (2.0 * math.pi)
    else:
        raise GuidewayError(f"{path}: second column {yname!r}: expected psd_m2_per_rad_per_m or "
                            "psd_m2_per_cycle_per_m")
    o = np.argsort(w)
    return TableSpectrum(tuple(w[o]), tuple(s[o]), source=str(path))
