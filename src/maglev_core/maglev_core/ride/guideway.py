"""Guideway irregularity: profiles and what the 16 magnets see (the spectra they are realised
from: :mod:`maglev_core.ride.spectra`).

Conventions (docs/guideway.md)
------------------------------
* The guideway displacement r(X) is positive **downward**, like the heave z
  of :mod:`maglev_core.model`; X is the distance along the guideway (m).
* The gap of magnet n is delta0 + s_n - r_n with s_n = z_bj + l_ek theta_bj:
  a rail that moves down closes the gap.
* Magnet n sits at x_n = l_cj + l_ek from the car-body centre (front
  positive) and meets the profile at X = X_c(t) + x_n, X_c(t) = X_0 + v t the
  position of the car-body centre: one realisation of the guideway seen by
  the 16 magnets, the front magnets first (their delay behind the leading
  magnet is (x_1 - x_n)/v).
* Spectra S(Omega) are one-sided in the spatial angular frequency Omega
  (rad/m), in m^2/(rad/m): the variance of r over a wavelength band
  [lambda_min, lambda_max] is the integral of S over
  [2 pi/lambda_max, 2 pi/lambda_min].

Spectra: :mod:`maglev_core.ride.spectra` (German high-speed spectra, PSD tables).

Profiles (anything with ``r(X)`` and ``slope(X)`` = dr/dX)
---------------------------------------------------------
:class:`HarmonicProfile`  sum of cosines r = sum a_i cos(Omega_i X + phi_i):
a sinusoid, or a seeded realisation of a spectrum (:func:`realise`) whose
line amplitudes carry exactly the spectrum's variance in each of its bins.
:class:`TableProfile`     a measured profile (X, r) from a file, band-passed to
the wavelength band and scaled, cubic-spline interpolated.

:class:`GuidewayInput` turns a profile, the position of the car body and the
speed into the 16 magnets' r_n and dr_n/dt: what the plant applies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from maglev_core.errors import GuidewayError  # noqa: F401 (raised here; importable from here)
# the spectra a profile is realised from (and what a scenario names)
from maglev_core.ride.spectra import (DEFAULT_BAND_M, DEFAULT_LINES, SPECTRUM_NAMES,  # noqa: F401
                                      Spectrum, band_to_omega, load_psd_table, read_columns,
                                      spectrum_by_name)





# --------------------------------------------------------------------------
# profiles
# --------------------------------------------------------------------------
class Profile:
    """A guideway profile r(X) (m, positive down) with slope dr/dX."""

    def r(self, X):
        raise NotImplementedError

    def slope(self, X):
        raise NotImplementedError

    def r_and_slope(self, X):
        return self.r(X), self.slope(X)

    def describe(self) -> dict:
        return {}


@dataclass(frozen=True, eq=False)
class HarmonicProfile(Profile):
    """r(X) = sum_i a_i cos(Omega_i X + phi_i).

    Attributes
    ----------
    amplitude : (n,) m
    omega : (n,) rad/m
    phase : (n,) rad
    info : what it was made from (spectrum, band, seed, ...)
    """

    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    info: dict = field(default_factory=dict, compare=False)

    @property
    def variance(self) -> float:
        """Mean square of r over a long stretch, sum a_i^2 / 2 (m^2)."""
        return float(0.5 * np.sum(np.asarray(self.amplitude) ** 2))

    def _eval(self, X, want_r=True, want_slope=True):
        """r and/or dr/dX at X (any shape), in chunks of about 2 million terms."""
        X = np.asarray(X, float)
        flat = X.reshape(-1)
        a = np.asarray(self.amplitude, float)
        om = np.asarray(self.omega, float)
        ph = np.asarray(self.phase, float)
        aw = a * om
        r = np.empty(flat.shape) if want_r else None
        sl = np.empty(flat.shape) if want_slope else None
        step = max(1, 2_000_000 // max(len(om), 1))
        for i in range(0, len(flat), step):
            arg = np.multiply.outer(flat[i:i + step], om)
            arg += ph
            if want_r:
                r[i:i + step] = np.cos(arg) @ a
            if want_slope:
                sl[i:i + step] = -(np.sin(arg) @ aw)
        return (None if r is None else r.reshape(X.shape)), (None if sl is None else sl.reshape(X.shape))

    def r(self, X):
        return self._eval(X, want_slope=False)[0]

    def slope(self, X):
        return self._eval(X, want_r=False)[1]

    def r_and_slope(self, X):
        return self._eval(X)

    def describe(self):
        return {"kind": "harmonic", "lines": int(len(self.omega)), **self.info}


def sine(wavelength_m: float, amplitude_m: float, phase_rad: float = 0.0) -> HarmonicProfile:
    """One harmonic r(X) = a cos(2 pi X / lambda + phase)."""
    if not wavelength_m > 0:
        raise GuidewayError(f"sine: wavelength must be positive, got {wavelength_m!r}")
    w = 2.0 * math.pi / float(wavelength_m)
    return HarmonicProfile(np.array([float(amplitude_m)]), np.array([w]), np.array([float(phase_rad)]),
                           info={"sine_wavelength_m": float(wavelength_m),
                                 "sine_amplitude_m": float(amplitude_m)})


def spectral_lines(spectrum: Spectrum, band_m=DEFAULT_BAND_M, lines: int = DEFAULT_LINES,
                   scale: float = 1.0):
    """``(omega, variance)`` of ``lines`` bins spaced evenly in log(Omega) over the band.

    ``omega`` is each bin's geometric centre (rad/m), ``variance`` the integral of
    ``scale^2 S`` over the bin (m^2): the lines together carry exactly the band's
    variance.
    """
    lines = int(lines)
    if lines < 1:
        raise GuidewayError(f"lines must be >= 1, got {lines}")
    a, b = band_to_omega(band_m)
    edges = np.geomspace(a, b, lines + 1)
    var = spectrum.band_variance(edges[:-1], edges[1:]) * float(scale) ** 2
    return np.sqrt(edges[:-1] * edges[1:]), np.asarray(var, float)


def realise(spectrum: Spectrum, band_m=DEFAULT_BAND_M, lines: int = DEFAULT_LINES, seed: int = 0,
            scale: float = 1.0) -> HarmonicProfile:
    """A seeded realisation: sum of cosines with uniformly random phases.

    Line i has the amplitude sqrt(2 var_i) of its bin's variance
    (:func:`spectral_lines`), so the profile's mean square over a long stretch
    is the integral of ``scale^2 S`` over the band. The same seed gives the same
    profile (NumPy ``default_rng(seed)``).
    """
    omega, var = spectral_lines(spectrum, band_m, lines, scale)
    rng = np.random.default_rng(int(seed))
    phase = rng.uniform(0.0, 2.0 * math.pi, len(omega))
    return HarmonicProfile(np.sqrt(2.0 * var), omega, phase,
                           info={**spectrum.to_dict(), "band_m": [float(band_m[0]), float(band_m[1])],
                                 "seed": int(seed), "scale": float(scale)})


class TableProfile(Profile):
    """A measured profile (X, r) band-passed to a wavelength band, scaled, spline-interpolated.

    Outside the measured stretch the guideway is taken as flat at the end value
    (r constant, slope 0). The band-pass is an FFT filter over the record
    (the mean and the straight line through the end points are removed first, so that the
    periodic extension has no jump); ``band_m=None`` keeps the
    profile as measured.
    """

    def __init__(self, x, r, band_m=None, scale: float = 1.0, source: str = "<table>"):
        from scipy.interpolate import CubicSpline
        x = np.asarray(x, float)
        r = np.asarray(r, float)
        if x.ndim != 1 or len(x) < 4 or len(x) != len(r):
            raise GuidewayError(f"{source}: a profile needs at least four (x_m, r_m) rows")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))):
            raise GuidewayError(f"{source}: profile values must be finite")
        if np.any(np.diff(x) <= 0):
            raise GuidewayError(f"{source}: profile positions x_m must increase")
        if band_m is not None:
            dx = float(np.median(np.diff(x)))
            n = int(round((x[-1] - x[0]) / dx)) + 1
            xg = x[0] + dx * np.arange(n)
            rg = np.interp(xg, x, r)
            rg = rg - (rg[0] + (rg[-1] - rg[0]) * (xg - xg[0]) / (xg[-1] - xg[0]))
            spec = np.fft.rfft(rg - rg.mean())
            om = 2.0 * math.pi * np.fft.rfftfreq(n, dx)
            a, b = band_to_omega(band_m)
            spec[(om < a) | (om > b)] = 0.0
            x, r = xg, np.fft.irfft(spec, n)
        self.x = x
        self.values = r * float(scale)
        self.band_m = None if band_m is None else (float(band_m[0]), float(band_m[1]))
        self.scale = float(scale)
        self.source = source
        self._spl = CubicSpline(self.x, self.values)
        self._dspl = self._spl.derivative()

    def _clip(self, X):
        return np.clip(np.asarray(X, float), self.x[0], self.x[-1])

    def r(self, X):
        return self._spl(self._clip(X))

    def slope(self, X):
        X = np.asarray(X, float)
        inside = (X >= self.x[0]) & (X <= self.x[-1])
        return np.where(inside, self._dspl(self._clip(X)), 0.0)

    @property
    def variance(self) -> float:
        return float(np.var(self.values))

    def describe(self):
        return {"kind": "measured", "profile_file": self.source, "band_m": self.band_m, "scale": self.scale,
                "length_m": float(self.x[-1] - self.x[0])}


def load_profile(path, band_m=None, scale: float = 1.0) -> TableProfile:
    """A measured profile file: two columns ``x_m, r_m`` (header optional; r positive down)."""
    path = Path(path)
    header, a = read_columns(path)
    if header and (header[0] != "x_m" or header[1] != "r_m"):
        raise GuidewayError(f"{path}: expected the columns x_m, r_m, got {', '.join(header[:2])}")
    return TableProfile(a[:, 0], a[:, 1], band_m=band_m, scale=scale, source=str(path))


class HermiteProfile(Profile):
    """A profile tabulated with its exact slope on an even grid, cubic Hermite between nodes:
    O(1) per evaluation whatever the number of lines (what a 1 kHz plant wants). Outside the
    grid the end values hold (slope 0)."""

    def __init__(self, x0: float, dx: float, r, slope, info=None):
        self.x0, self.dx = float(x0), float(dx)
        self.values = np.asarray(r, float)
        self.slopes = np.asarray(slope, float)
        self.info = dict(info or {})

    def _locate(self, X):
        X = np.asarray(X, float)
        u = (X - self.x0) / self.dx
        n = len(self.values) - 1
        i = np.clip(np.floor(u).astype(np.int64), 0, n - 1)
        t = np.clip(u - i, 0.0, 1.0)
        inside = (u >= 0.0) & (u <= n)
        return i, t, inside

    def r_and_slope(self, X):
        i, t, inside = self._locate(X)
        y0, y1 = self.values[i], self.values[i + 1]
        m0, m1 = self.slopes[i] * self.dx, self.slopes[i + 1] * self.dx
        t2, t3 = t * t, t * t * t
        r = (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * m0 + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * m1
        dr = ((6 * t2 - 6 * t) * y0 + (3 * t2 - 4 * t + 1) * m0 + (-6 * t2 + 6 * t) * y1
              + (3 * t2 - 2 * t) * m1) / self.dx
        return r, np.where(inside, dr, 0.0)

    def r(self, X):
        return self.r_and_slope(X)[0]

    def slope(self, X):
        return self.r_and_slope(X)[1]

    def describe(self):
        return {"kind": "tabulated", "x0_m": self.x0, "dx_m": self.dx, "nodes": len(self.values), **self.info}


def tabulate(profile: Profile, x_min: float, x_max: float, dx: float = None) -> HermiteProfile:
    """``profile`` on [x_min, x_max] as a :class:`HermiteProfile` (r and slope exact at the nodes).

    ``dx`` defaults to a twentieth of the shortest wavelength (harmonic profiles; relative
    error below 1e-4) or 0.05 m.
    """
    if dx is None:
        om = np.asarray(getattr(profile, "omega", []), float)
        dx = min(0.05, 2 * math.pi / float(om.max()) / 20.0) if len(om) else 0.05
    n = int(math.ceil((x_max - x_min) / dx)) + 1
    X = x_min + dx * np.arange(n)
    r, sl = profile.r_and_slope(X)
    return HermiteProfile(x_min, dx, r, sl, info=profile.describe())


def spec_to_json(spec: dict) -> str:
    """A validated spec (:func:`parse_spec`) as JSON, for a ROS parameter."""
    import json
    return json.dumps(spec, sort_keys=True)


def spec_from_json(text: str, where: str = "guideway_json") -> dict:
    """The spec back from :func:`spec_to_json` (errors name ``where``)."""
    import json
    try:
        spec = json.loads(text)
    except ValueError as exc:
        raise GuidewayError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(spec, dict) or spec.get("kind") not in ("spectrum", "psd_table", "profile_file", "sine"):
        raise GuidewayError(f"{where}: expected a guideway spec with kind spectrum, psd_table, "
                            f"profile_file or sine, got {text[:80]!r}")
    return spec


def plant_profile(spec: dict, params, duration_s: float, max_speed_mps: float) -> Profile:
    """The profile a plant node should apply: the spec's profile tabulated over the stretch the
    car body can cover in ``duration_s`` at up to ``max_speed_mps`` (plus the vehicle's length),
    so that each step costs O(1) whatever the number of lines."""
    prof = profile_from_spec(spec)
    if not isinstance(prof, HarmonicProfile) or len(prof.omega) <= 4:
        return prof
    reach = float(np.max(np.abs(magnet_positions(params)))) + 5.0
    x0 = spec.get("start_m", 0.0) - reach
    x1 = spec.get("start_m", 0.0) + max_speed_mps * duration_s + reach
    return tabulate(prof, x0, x1)


# --------------------------------------------------------------------------
# what the magnets see
# --------------------------------------------------------------------------
def magnet_positions(params) -> np.ndarray:
    """x_n = l_cj + l_ek of the 16 magnets, f1m1..f4m4 (m, front positive)."""
    return np.asarray(params.magnet_x, float).reshape(-1)


class GuidewayInput:
    """The 16 magnets' guideway displacement r_n and its rate dr_n/dt.

    r_n(t) = r(X_c(t) + x_n), dr_n/dt = v r'(X_c(t) + x_n), with X_c the
    position of the car-body centre along the guideway (m), ``start_m`` at
    t = 0, advanced by the speed.

    Parameters
    ----------
    profile : Profile
    params : VehicleParams (for the magnet positions x_n)
    start_m : X_c at t = 0
    """

    def __init__(self, profile: Profile, params, start_m: float = 0.0):
        self.profile = profile
        self.x_n = magnet_positions(params)
        self.position_m = float(start_m)

    def at(self, position_m: float, speed_mps: float):
        """(r (16,), dr/dt (16,)) with the car-body centre at ``position_m``."""
        r, sl = self.profile.r_and_slope(position_m + self.x_n)
        return np.asarray(r, float), float(speed_mps) * np.asarray(sl, float)

    def series(self, positions_m, speed_mps: float):
        """(r (n, 16), dr/dt (n, 16)) for the car-body centre at each of ``positions_m``."""
        X = np.add.outer(np.asarray(positions_m, float), self.x_n)
        r, sl = self.profile.r_and_slope(X)
        return np.asarray(r, float), float(speed_mps) * np.asarray(sl, float)

    def advance(self, speed_mps: float, dt: float):
        self.position_m += float(speed_mps) * float(dt)


# --------------------------------------------------------------------------
# scenario key ``guideway``
# --------------------------------------------------------------------------
GUIDEWAY_KEYS = {"spectrum", "psd_table", "profile_file", "sine", "band_m", "scale", "seed", "lines",
                 "start_m"}


def parse_spec(d, src: str = "<dict>", path: str = "guideway.", base_dir=None) -> dict:
    """Validate the scenario's ``guideway`` mapping; returns a normalised dict.

    Exactly one source: ``spectrum: german_low|german_high``, ``psd_table: FILE``,
    ``profile_file: FILE`` or ``sine: {wavelength_m, amplitude_m}``; options
    ``band_m: [min, max]`` (default [1, 200] for spectra, none for a profile file),
    ``scale`` (1.0), ``seed`` (0), ``lines`` (2000), ``start_m`` (0.0). Files are
    relative to ``base_dir`` (the scenario's directory). Errors name ``src`` and the key.
    """
    def err(key, msg):
        return GuidewayError(f"{src}: {path}{key}: {msg}")

    if not isinstance(d, dict):
        raise GuidewayError(f"{src}: {path.rstrip('.')}: expected a mapping, got {d!r}")
    for k in d:
        if k not in GUIDEWAY_KEYS:
            raise err(k, f"unknown key; allowed: {', '.join(sorted(GUIDEWAY_KEYS))}")
    sources = [k for k in ("spectrum", "psd_table", "profile_file", "sine") if k in d]
    if len(sources) != 1:
        raise GuidewayError(f"{src}: {path.rstrip('.')}: give exactly one of spectrum, psd_table, "
                            f"profile_file, sine (got {', '.join(sources) or 'none'})")
    kind = sources[0]

    def num(key, default, positive=False, integer=False, nonneg=False):
        if key not in d:
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise err(key, f"expected a finite number, got {v!r}")
        if positive and v <= 0:
            raise err(key, f"must be positive, got {v!r}")
        if nonneg and v < 0:
            raise err(key, f"must be non-negative, got {v!r}")
        if integer and v != int(v):
            raise err(key, f"expected a whole number, got {v!r}")
        return int(v) if integer else float(v)

    out = {"kind": kind, "scale": num("scale", 1.0, nonneg=True), "seed": num("seed", 0, integer=True),
           "lines": num("lines", DEFAULT_LINES, positive=True, integer=True), "start_m": num("start_m", 0.0)}
    if out["lines"] > 100000:
        raise err("lines", f"at most 100000, got {out['lines']}")
    band = d.get("band_m", None if kind == "profile_file" else list(DEFAULT_BAND_M))
    if band is not None:
        if (not isinstance(band, (list, tuple)) or len(band) != 2
                or any(isinstance(b, bool) or not isinstance(b, (int, float)) for b in band)
                or not 0 < band[0] < band[1] or not math.isfinite(band[1])):
            raise err("band_m", f"expected [min_m, max_m] with 0 < min < max, got {band!r}")
        band = [float(band[0]), float(band[1])]
    out["band_m"] = band
    base = Path(base_dir) if base_dir is not None else Path(".")
    if kind == "spectrum":
        if d["spectrum"] not in SPECTRUM_NAMES:
            raise err("spectrum", f"expected one of {', '.join(SPECTRUM_NAMES)}, got {d['spectrum']!r}")
        out["spectrum"] = d["spectrum"]
    elif kind in ("psd_table", "profile_file"):
        f = d[kind]
        if not isinstance(f, str) or not f:
            raise err(kind, f"expected a file name, got {f!r}")
        p = Path(f) if Path(f).is_absolute() else base / f
        if not p.is_file():
            raise err(kind, f"no such file {str(p)!r}")
        out[kind] = str(p)
        # read and checked now, not when a plant first needs it: an error names the key
        try:
            load_psd_table(p) if kind == "psd_table" else load_profile(p)
        except GuidewayError as exc:
            raise err(kind, str(exc)) from None
    else:
        s = d["sine"]
        if not isinstance(s, dict) or set(s) - {"wavelength_m", "amplitude_m", "phase_rad"} \
                or not {"wavelength_m", "amplitude_m"} <= set(s):
            raise err("sine", f"expected {{wavelength_m: .., amplitude_m: ..[, phase_rad: ..]}}, got {s!r}")
        vals = {}
        for k, v in s.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise err(f"sine.{k}", f"expected a finite number, got {v!r}")
            vals[k] = float(v)
        if vals["wavelength_m"] <= 0:
            raise err("sine.wavelength_m", f"must be positive, got {s['wavelength_m']!r}")
        out["sine"] = vals
    return out


def profile_from_spec(spec: dict) -> Profile:
    """The profile a validated ``guideway`` spec (:func:`parse_spec`) describes."""
    kind = spec["kind"]
    band = spec.get("band_m")
    if kind == "sine":
        s = spec["sine"]
        p = sine(s["wavelength_m"], s["amplitude_m"] * spec.get("scale", 1.0), s.get("phase_rad", 0.0))
        return p
    if kind == "profile_file":
        return load_profile(spec["profile_file"], band_m=band, scale=spec.get("scale", 1.0))
    sp = spectrum_by_name(spec["spectrum"]) if kind == "spectrum" else load_psd_table(spec["psd_table"])
    return realise(sp, band_m=band or DEFAULT_BAND_M, lines=spec.get("lines", DEFAULT_LINES),
                   seed=spec.get("seed", 0), scale=spec.get("scale", 1.0))


def spectrum_from_spec(spec: dict):
    """The spectrum of a spec (None for a sine or a measured profile)."""
    if spec["kind"] == "spectrum":
        return spectrum_by_name(spec["spectrum"])
    if spec["kind"] == "psd_table":
        return load_psd_table(spec["psd_table"])
    return None
