"""The uncertainty file of a robust study (YAML, see ``config/uncertainty_tr08.yaml``): the
nominal configuration (load coefficients, gains, control rate, an operating speed) and a
distribution with bounds for each uncertain parameter: vehicle, magnet and aero entries keyed as
in the vehicle file (``car_body_mass``, ``coil_resistance``, ...), control gains ``kp, kd, ki``
and aerodynamic coefficients ``cl, cth``. Every error names the file and the key. The study is
:mod:`maglev_core.study.robust`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core.analysis.eigen import DEFAULT_MAX_SPEED_KMH
from maglev_core.files import read_text
from maglev_core.model.params import _SCHEMA, VehicleParams
from maglev_core.errors import UncertaintyError


#: vehicle-file key -> VehicleParams attribute (scalar entries only)
VEHICLE_KEYS = {key: attr for attr, (_s, key, _u, kind, _c) in _SCHEMA.items() if kind != "list"}
VEHICLE_UNITS = {key: unit for attr, (_s, key, unit, kind, _c) in _SCHEMA.items() if kind != "list"}
#: keys of the control loop and the aerodynamic coefficients
CONTROL_KEYS = ("kp", "kd", "ki")
AERO_KEYS = ("cl", "cth")
ALL_KEYS = tuple(VEHICLE_KEYS) + CONTROL_KEYS + AERO_KEYS
DISTRIBUTIONS = ("uniform", "normal", "lognormal", "triangular")
#: keys whose value must stay positive
_POSITIVE = {k for a, (_s, k, _u, kind, _c) in _SCHEMA.items() if kind == "positive"}
_NONNEG = {k for a, (_s, k, _u, kind, _c) in _SCHEMA.items() if kind == "nonnegative"}


# --------------------------------------------------------------------------
# the uncertainty file
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Uncertain:
    """One uncertain parameter: distribution over [lower, upper] (absolute values)."""

    key: str
    distribution: str
    nominal: float
    lower: float
    upper: float
    mean: float | None = None      # normal: centre; lognormal: median; triangular: mode
    std: float | None = None       # normal: standard deviation; lognormal: sigma of ln

    def ppf(self, u):
        """Inverse CDF: u in (0, 1) -> values (truncated to the bounds)."""
        from scipy.special import ndtr, ndtri   # fast to import (scipy.stats is not)
        u = np.clip(np.asarray(u, dtype=float), 1e-12, 1.0 - 1e-12)
        lo, hi = self.lower, self.upper
        if self.distribution == "uniform":
            return lo + (hi - lo) * u
        if self.distribution == "triangular":
            c = self.mean
            fc = (c - lo) / (hi - lo)
            return np.where(u < fc, lo + np.sqrt(u * (hi - lo) * (c - lo)),
                            hi - np.sqrt((1.0 - u) * (hi - lo) * (hi - c)))
        if self.distribution == "normal":
            mu, s = self.mean, self.std
            Fa, Fb = ndtr((lo - mu) / s), ndtr((hi - mu) / s)
        else:   # lognormal truncated to [lo, hi]
            mu, s = math.log(self.mean), self.std
            Fa = ndtr((math.log(lo) - mu) / s) if lo > 0 else 0.0
            Fb = ndtr((math.log(hi) - mu) / s) if math.isfinite(hi) else 1.0
        x = mu + s * ndtri(Fa + u * (Fb - Fa))
        x = np.exp(x) if self.distribution == "lognormal" else x
        return np.clip(x, lo, hi)

    def to_dict(self):
        d = {"distribution": self.distribution, "nominal": self.nominal,
             "bounds": [self.lower, self.upper]}
        if self.mean is not None:
            d["mean" if self.distribution == "normal" else
              "median" if self.distribution == "lognormal" else "mode"] = self.mean
        if self.std is not None:
            d["std" if self.distribution == "normal" else "sigma"] = self.std
        return d


@dataclass(frozen=True)
class UncertaintySpec:
    """Nominal configuration and the uncertain parameters of a robust study."""

    cl: float
    cth: float
    kp: float
    kd: float
    ki: float
    control_rate_hz: float | None
    operating_speed_kmh: float | None
    parameters: tuple          # of Uncertain
    source: str = "<dict>"
    max_speed_kmh: float = DEFAULT_MAX_SPEED_KMH

    @property
    def names(self):
        return tuple(p.key for p in self.parameters)

    def nominal_value(self, params: VehicleParams, key: str) -> float:
        if key in VEHICLE_KEYS:
            return float(getattr(params, VEHICLE_KEYS[key]))
        return float(getattr(self, key))


def _value(text, nominal, where, relative_to_nominal):
    """A number, or 'x%' relative to the nominal value (offset for bounds, scale for spreads)."""
    if isinstance(text, str) and text.strip().endswith("%"):
        try:
            frac = float(text.strip()[:-1]) / 100.0
        except ValueError:
            raise UncertaintyError(f"{where}: expected a number or a percentage, got {text!r}") from None
        if nominal == 0.0:
            raise UncertaintyError(f"{where}: a percentage needs a nonzero nominal value, got {text!r}")
        return nominal * (1.0 + frac) if relative_to_nominal else abs(nominal) * frac
    if isinstance(text, bool) or not isinstance(text, (int, float)):
        raise UncertaintyError(f"{where}: expected a number or a percentage like '5%', got {text!r}")
    v = float(text)
    if not math.isfinite(v):
        raise UncertaintyError(f"{where}: expected a finite number, got {text!r}")
    return v


def uncertainty_from_dict(data, params: VehicleParams, source="<dict>") -> UncertaintySpec:
    """Validate the YAML structure of an uncertainty file (see config/uncertainty_tr08.yaml)."""
    if not isinstance(data, dict):
        raise UncertaintyError(f"{source}: expected a mapping with 'nominal' and 'parameters', "
                               f"got {type(data).__name__}")
    unknown = set(data) - {"nominal", "parameters", "operating_speed_kmh", "max_speed_kmh"}
    if unknown:
        raise UncertaintyError(f"{source}: unknown top-level key(s) {sorted(unknown)}; expected "
                               "nominal, parameters, operating_speed_kmh, max_speed_kmh")
    nom = data.get("nominal", {}) or {}
    if not isinstance(nom, dict):
        raise UncertaintyError(f"{source}: nominal: expected a mapping, got {nom!r}")
    allowed_nom = {"cl", "cth", "kp", "kd", "ki", "control_rate_hz"}
    bad = set(nom) - allowed_nom
    if bad:
        raise UncertaintyError(f"{source}: nominal: unknown key(s) {sorted(bad)}; "
                               f"expected {sorted(allowed_nom)}")
    defaults = {"cl": 0.0, "cth": 0.0, "kp": 1800.0, "kd": 200.0, "ki": 0.0, "control_rate_hz": None}
    vals = {}
    for k, d in defaults.items():
        v = nom.get(k, d)
        if k == "control_rate_hz" and v in (None, 0, "continuous"):
            vals[k] = None
            continue
        vals[k] = _value(v, 0.0, f"{source}: nominal.{k}", True)
        if k == "control_rate_hz" and vals[k] <= 0:
            raise UncertaintyError(f"{source}: nominal.control_rate_hz: must be positive (Hz), got {v!r}")
    v_op = data.get("operating_speed_kmh")
    if v_op is not None:
        v_op = _value(v_op, 0.0, f"{source}: operating_speed_kmh", True)
        if v_op <= 0:
            raise UncertaintyError(f"{source}: operating_speed_kmh: must be positive, got {v_op!r}")
    vmax = _value(data.get("max_speed_kmh", DEFAULT_MAX_SPEED_KMH), 0.0, f"{source}: max_speed_kmh", True)
    plist = data.get("parameters")
    if not isinstance(plist, dict) or not plist:
        raise UncertaintyError(f"{source}: parameters: expected a mapping of at least one "
                               f"uncertain parameter (keys: {', '.join(ALL_KEYS)})")
    out = []
    for key, entry in plist.items():
        where = f"{source}: parameters.{key}"
        if key not in ALL_KEYS:
            raise UncertaintyError(f"{where}: unknown parameter; expected a vehicle-file key "
                                   f"({', '.join(VEHICLE_KEYS)}) or {', '.join(CONTROL_KEYS + AERO_KEYS)}")
        if not isinstance(entry, dict):
            raise UncertaintyError(f"{where}: expected a mapping with 'distribution' and its "
                                   f"parameters, got {entry!r}")
        dist = entry.get("distribution")
        if dist not in DISTRIBUTIONS:
            raise UncertaintyError(f"{where}.distribution: expected one of {', '.join(DISTRIBUTIONS)}, "
                                   f"got {dist!r}")
        allowed = {"distribution", "bounds", "unit"} | {
            "uniform": set(), "normal": {"mean", "std"}, "lognormal": {"median", "sigma"},
            "triangular": {"mode"}}[dist]
        extra = set(entry) - allowed
        if extra:
            raise UncertaintyError(f"{where}: key(s) {sorted(extra)} do not belong to a {dist} "
                                   f"distribution (allowed: {sorted(allowed)})")
        if "unit" in entry and key in VEHICLE_UNITS and str(entry["unit"]) != VEHICLE_UNITS[key]:
            raise UncertaintyError(f"{where}.unit: {entry['unit']!r}, the vehicle file uses "
                                   f"{VEHICLE_UNITS[key]!r}")
        nominal = float(getattr(params, VEHICLE_KEYS[key])) if key in VEHICLE_KEYS else vals[key]
        mean = std = None
        if dist == "normal":
            mean = _value(entry.get("mean", nominal), nominal, f"{where}.mean", True)
            if "std" not in entry:
                raise UncertaintyError(f"{where}: a normal distribution needs 'std' (a number or '3%')")
            std = _value(entry["std"], nominal, f"{where}.std", False)
            if std <= 0:
                raise UncertaintyError(f"{where}.std: must be positive, got {entry['std']!r}")
        elif dist == "lognormal":
            mean = _value(entry.get("median", nominal), nominal, f"{where}.median", True)
            if "sigma" not in entry:
                raise UncertaintyError(f"{where}: a lognormal distribution needs 'sigma' (std of ln)")
            std = _value(entry["sigma"], 0.0, f"{where}.sigma", True)
            if std <= 0 or mean <= 0:
                raise UncertaintyError(f"{where}: lognormal needs median > 0 and sigma > 0, "
                                       f"got median {mean!r}, sigma {entry['sigma']!r}")
        elif dist == "triangular":
            mean = _value(entry.get("mode", nominal), nominal, f"{where}.mode", True)
        b = entry.get("bounds")
        if b is None:
            if dist in ("uniform", "triangular"):
                raise UncertaintyError(f"{where}: a {dist} distribution needs bounds: [lower, upper]")
            lo, hi = ((mean - 4 * std, mean + 4 * std) if dist == "normal"
                      else (mean * math.exp(-4 * std), mean * math.exp(4 * std)))
        else:
            if not isinstance(b, (list, tuple)) or len(b) != 2:
                raise UncertaintyError(f"{where}.bounds: expected [lower, upper], got {b!r}")
            lo = _value(b[0], nominal, f"{where}.bounds[0]", True)
            hi = _value(b[1], nominal, f"{where}.bounds[1]", True)
        if not lo < hi:
            raise UncertaintyError(f"{where}.bounds: need lower < upper, got [{lo:g}, {hi:g}]")
        if mean is not None and not lo <= mean <= hi:
            raise UncertaintyError(f"{where}: centre {mean:g} lies outside the bounds [{lo:g}, {hi:g}]")
        if key in _POSITIVE and lo <= 0:
            raise UncertaintyError(f"{where}.bounds: {key} must stay positive, lower bound is {lo:g}")
        if key in _NONNEG and lo < 0:
            raise UncertaintyError(f"{where}.bounds: {key} must stay non-negative, lower bound is {lo:g}")
        out.append(Uncertain(key, dist, nominal, lo, hi, mean, std))
    if any(p.key == "ki" for p in out) and any(p.lower < 0 < p.upper or p.lower == 0 for p in out if p.key == "ki"):
        raise UncertaintyError(f"{source}: parameters.ki: bounds must not include 0 (PD and PID loops "
                               "are different models); fix ki at 0 or keep it on one side")
    return UncertaintySpec(vals["cl"], vals["cth"], vals["kp"], vals["kd"], vals["ki"],
                           vals["control_rate_hz"], v_op, tuple(out), source, vmax)


def load_uncertainty(path, params: VehicleParams) -> UncertaintySpec:
    """Read and validate an uncertainty file."""
    from maglev_core.files import load_yaml
    text = read_text(path, "uncertainty file", UncertaintyError)
    data = load_yaml(text, path, "uncertainty file", UncertaintyError)
    return uncertainty_from_dict(data, params, source=str(path))
