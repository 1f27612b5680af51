"""Vehicle parameter record and its validated YAML loader.

The record is plain data (SI units) and holds no behaviour beyond derived
geometry; the physics lives in :mod:`maglev_core.model`.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from maglev_core.files import read_text
from maglev_core.errors import ParameterError  # noqa: F401 (raised here; importable from here)

#: Name of the default parameter file (TR08 with the ERRATA values).
DEFAULT_VEHICLE_FILE = "vehicle_tr08.yaml"




# key -> (section, yaml key, unit, kind, count)
#   kind: "positive" (> 0), "any" (finite), "list" (finite list of length count)
_SCHEMA = {
    "m_c": ("vehicle", "car_body_mass", "kg", "positive", None),
    "I_c": ("vehicle", "car_body_pitch_inertia", "kg*m^2", "positive", None),
    "m_b": ("vehicle", "frame_mass", "kg", "positive", None),
    "I_b": ("vehicle", "frame_pitch_inertia", "kg*m^2", "positive", None),
    "k_s": ("vehicle", "secondary_stiffness", "N/m", "positive", None),
    "c_s": ("vehicle", "secondary_damping", "N*s/m", "nonnegative", None),
    "l_c": ("vehicle", "frame_positions", "m", "list", 4),
    "l_b": ("vehicle", "spring_positions", "m", "list", 2),
    "l_e": ("vehicle", "magnet_positions", "m", "list", 4),
    "g": ("vehicle", "gravity", "m/s^2", "positive", None),
    "mu0": ("magnet", "permeability", "N/A^2", "positive", None),
    "delta0": ("magnet", "nominal_gap", "m", "positive", None),
    "N_m": ("magnet", "coil_turns", "1", "positive", None),
    "R": ("magnet", "coil_resistance", "ohm", "positive", None),
    "A_m": ("magnet", "pole_area", "m^2", "positive", None),
    "A_v": ("aero", "frontal_area", "m^2", "positive", None),
    "L_ref": ("aero", "reference_height", "m", "positive", None),
    "rho": ("aero", "air_density", "kg/m^3", "positive", None),
}


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the 10-DOF vehicle with 16 electromagnets (SI units).

    Attributes follow the paper's symbols: ``m_c, I_c`` car body, ``m_b, I_b``
    one maglev frame, ``k_s, c_s`` one secondary spring/damper, ``l_c[j]``
    frame positions, ``l_b[i]`` spring positions on a frame, ``l_e[k]`` magnet
    positions on a frame, ``mu0, delta0, N_m, R, A_m`` electromagnet,
    ``A_v, L_ref, rho`` aerodynamics (Eq. 4), ``g`` gravity.
    """

    m_c: float
    I_c: float
    m_b: float
    I_b: float
    k_s: float
    c_s: float
    l_c: tuple
    l_b: tuple
    l_e: tuple
    g: float
    mu0: float
    delta0: float
    N_m: float
    R: float
    A_m: float
    A_v: float
    L_ref: float
    rho: float
    source: str = field(default="<built-in>", compare=False)
    #: a train's couplers (optional section ``train``; maglev_core.model.train)
    coupler_stiffness: float = 1.0e6
    coupler_damping: float = 5.0e4
    coupler_offset: float = 12.5
    #: the optional section ``limits`` (maglev_core.analysis.event): the smallest gap a transient
    #: may reach before its verdict says so (m; the stop at gap 0 is the hard limit), and the
    #: magnet supply's voltage limit (V) and the coil current limit (A), None: no limit
    min_allowed_gap: float = 0.004
    voltage_limit: float | None = None
    current_limit: float | None = None

    # ---- derived quantities -------------------------------------------------
    @property
    def n_frames(self) -> int:
        return len(self.l_c)

    @property
    def n_magnets_per_frame(self) -> int:
        return len(self.l_e)

    @property
    def n_magnets(self) -> int:
        return self.n_frames * self.n_magnets_per_frame

    @property
    def magnet_x(self) -> np.ndarray:
        """Longitudinal position x_jk = l_cj + l_ek of every magnet, shape (4, 4)."""
        return np.add.outer(np.asarray(self.l_c), np.asarray(self.l_e))

    @property
    def static_magnet_load(self) -> float:
        """Weight carried by one magnet at rest, W = m_c g/16 + m_b g/4 (N)."""
        return (self.m_c * self.g / self.n_magnets
                + self.m_b * self.g / self.n_magnets_per_frame)

    @property
    def inductance(self) -> float:
        """Nominal coil inductance L0 = mu0 A_m N_m^2 / (2 delta0) (Eq. 9), H."""
        return self.mu0 * self.A_m * self.N_m ** 2 / (2.0 * self.delta0)

    @property
    def force_constant(self) -> float:
        """C = mu0 A_m N_m^2 / 4, so that F = C (I / delta)^2 (Eq. 5), N m^2/A^2."""
        return self.mu0 * self.A_m * self.N_m ** 2 / 4.0

    def magnet_names(self) -> list:
        """``f{j}m{k}`` for frame j, magnet k (1-based), in state order (Eq. 16)."""
        return [f"f{j + 1}m{k + 1}" for j in range(self.n_frames)
                for k in range(self.n_magnets_per_frame)]


#: The vehicle file shipped inside this distribution (works without ROS and without the repo).
PACKAGED_VEHICLE_FILE = Path(__file__).resolve().parent.parent / "data" / DEFAULT_VEHICLE_FILE


def default_config_dir() -> Path:
    """Where ``vehicle_tr08.yaml`` and the scenarios live.

    Order: ``$MAGLEV_CONFIG_DIR``; the installed share directory of maglev_bringup
    (through the ament index, when there is one); a ``config/`` folder above this file (the
    repository); the data folder of this distribution (the vehicle file only).
    """
    env = os.environ.get("MAGLEV_CONFIG_DIR")
    if env:
        return Path(env)
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:      # no ROS here: a plain pip install of maglev_core
        pass
    else:
        try:
            cand = Path(get_package_share_directory("maglev_bringup")) / "config"
            if (cand / DEFAULT_VEHICLE_FILE).is_file():
                return cand
        except (PackageNotFoundError, ValueError, LookupError):
            pass
    for parent in Path(__file__).resolve().parents:
        cand = parent / "config"
        if (cand / DEFAULT_VEHICLE_FILE).is_file():
            return cand
    return PACKAGED_VEHICLE_FILE.parent


def default_vehicle_file() -> Path:
    cand = default_config_dir() / DEFAULT_VEHICLE_FILE
    return cand if cand.is_file() else PACKAGED_VEHICLE_FILE


def _number(value, where, unit):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(
            f"{where}: expected a number in {unit}, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{where}: expected a finite number in {unit}, got {value!r}")
    return v


def params_from_dict(data, source: str = "<dict>") -> VehicleParams:
    """Build and validate :class:`VehicleParams` from the YAML structure.

    Raises
    ------
    ParameterError
        naming ``source``, the key and the expected unit.
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected a mapping with sections "
                             f"'vehicle', 'magnet', 'aero', got {type(data).__name__}")
    values = {}
    for attr, (section, key, unit, kind, count) in _SCHEMA.items():
        where = f"{source}: {section}.{key}"
        sec = data.get(section)
        if not isinstance(sec, dict):
            raise ParameterError(f"{source}: missing section '{section}' "
                                 f"(needed for {section}.{key} in {unit})")
        if key not in sec:
            raise ParameterError(f"{where}: missing key (expected a value in {unit})")
        entry = sec[key]
        if isinstance(entry, dict):
            if "value" not in entry:
                raise ParameterError(f"{where}: missing 'value' (expected {unit})")
            given_unit = entry.get("unit")
            if given_unit is not None and str(given_unit) != unit:
                raise ParameterError(
                    f"{where}: unit is {given_unit!r}, expected {unit!r}")
            raw = entry["value"]
        else:
            raw = entry
        if kind == "list":
            if not isinstance(raw, (list, tuple)) or len(raw) != count:
                raise ParameterError(
                    f"{where}: expected a list of {count} numbers in {unit}, got {raw!r}")
            vals = tuple(_number(x, f"{where}[{i}]", unit) for i, x in enumerate(raw))
            if len(set(vals)) != len(vals):
                raise ParameterError(f"{where}: positions must be distinct, got {vals}")
            values[attr] = vals
        else:
            v = _number(raw, where, unit)
            if kind == "positive" and v <= 0.0:
                raise ParameterError(f"{where}: must be positive (in {unit}), got {v}")
            if kind == "nonnegative" and v < 0.0:
                raise ParameterError(f"{where}: must be non-negative (in {unit}), got {v}")
            values[attr] = v
    for section, schema in (("train", _TRAIN_SCHEMA), ("limits", _LIMITS_SCHEMA)):
        _optional_section(data, section, schema, values, source)
    if values.get("min_allowed_gap", 0.0) >= values["delta0"]:
        raise ParameterError(f"{source}: limits.min_allowed_gap: {values['min_allowed_gap']} m is not "
                             f"below the nominal gap magnet.nominal_gap ({values['delta0']} m)")
    return VehicleParams(source=source, **values)


def _optional_section(data, section, schema, values, source):
    """Read the optional ``section`` (attr -> (key, unit, kind) in ``schema``) into ``values``;
    absent keys keep the defaults. kind: ``positive``, ``nonnegative``, or ``positive_or_none``
    (null: no limit)."""
    sec = data.get(section, {})
    if not isinstance(sec, dict):
        raise ParameterError(f"{source}: section '{section}' must be a mapping, got {type(sec).__name__}")
    for attr, (key, unit, kind) in schema.items():
        if key not in sec:
            continue
        where = f"{source}: {section}.{key}"
        entry = sec[key]
        if isinstance(entry, dict):
            if entry.get("unit") is not None and str(entry["unit"]) != unit:
                raise ParameterError(f"{where}: unit is {entry['unit']!r}, expected {unit!r}")
            entry = entry.get("value")
        if entry is None and kind == "positive_or_none":
            values[attr] = None
            continue
        v = _number(entry, where, unit)
        if kind == "positive_or_none" and v <= 0.0:
            raise ParameterError(f"{where}: must be positive (in {unit}) or null for no limit, got {v}")
        if kind == "positive" and v <= 0.0:
            raise ParameterError(f"{where}: must be positive (in {unit}), got {v}")
        if kind == "nonnegative" and v < 0.0:
            raise ParameterError(f"{where}: must be non-negative (in {unit}), got {v}")
        values[attr] = v
    unknown = sorted(set(sec) - {k for k, _, _ in schema.values()})
    if unknown:
        raise ParameterError(f"{source}: {section}: unknown key(s) {', '.join(unknown)} (known: "
                             f"{', '.join(k for k, _, _ in schema.values())})")


#: the optional ``train`` section: attr -> (key, unit, kind); absent keys keep the defaults
_TRAIN_SCHEMA = {
    "coupler_stiffness": ("coupler_stiffness", "N/m", "nonnegative"),
    "coupler_damping": ("coupler_damping", "N*s/m", "nonnegative"),
    "coupler_offset": ("coupler_offset", "m", "positive"),
}


#: the optional ``limits`` section: attr -> (key, unit, kind); absent keys keep the defaults
_LIMITS_SCHEMA = {
    "min_allowed_gap": ("min_allowed_gap", "m", "nonnegative"),
    "voltage_limit": ("voltage_limit", "V", "positive_or_none"),
    "current_limit": ("current_limit", "A", "positive_or_none"),
}


def load_vehicle_params(path=None) -> VehicleParams:
    """Load and validate a vehicle parameter file (default: TR08 with ERRATA values)."""
    path = Path(path) if path is not None else default_vehicle_file()
    text = read_text(path, "parameter file", ParameterError)
    from maglev_core.files import load_yaml
    data = load_yaml(text, path, "parameter file", ParameterError)
    return params_from_dict(data, source=str(path))


# the vehicle's dimensions (Eq. 1, 16)
#: Names of the 10 mechanical degrees of freedom, in the order of Eq. (1)/(16).
DOF_NAMES = ("z_c", "theta_c", "z_b1", "theta_b1", "z_b2", "theta_b2",
             "z_b3", "theta_b3", "z_b4", "theta_b4")
N_DOF = 10
N_MAGNETS = 16
N_STATES = 36

#: Names of the 36 states of Eq. (16).
STATE_NAMES = tuple(
    [n for d in DOF_NAMES for n in (d, d + "_dot")]
    + [f"i_{j}{k}" for j in range(1, 5) for k in range(1, 5)])

