"""Outcome maps: what the nonlinear vehicle does, over two of the gains, the speed and C_L.

A map sweeps one or two of ``kp, kd, ki, cl, cth, speed_kmh, speed_ratio`` (``speed_ratio``: the
speed as a fraction of each point's own critical speed, so a map over the gains stays at the same
place relative to its boundary) for every initial disturbance of ``disturbances_mm`` (the last
dimension), at one control rate and delay. Every point is the outcome
:func:`maglev_core.analysis.beyond.outcome` gives there: ``decays``, ``limit_cycle`` (amplitude,
frequency), ``contact`` (time, magnet) or ``drifts``; or ``no_equilibrium`` where a magnet cannot
carry its load (Eq. 14: no loop to disturb) and ``no_critical_speed`` where a ``speed_ratio`` has
no speed to be a fraction of (the loop is stable up to the search's top speed, or unstable at
rest).

The points are run in chunks on the engines of :mod:`maglev_core.study.engine` (local processes
by default, a Dask cluster on request); the points of a chunk run together in one
:class:`maglev_core.analysis.batch_loop.BatchLoop`, each judged alone, so the map does not depend
on the engine or the chunking. Finished chunks can be kept in a partial-results folder, so an
interrupted map resumes.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field

import numpy as np

from maglev_core.analysis.beyond import MAX_S, OUTCOMES
from maglev_core.model.params import VehicleParams

#: the parameters an outcome map can sweep (also the netCDF dimension names)
OUTCOME_AXES = ("kp", "kd", "ki", "cl", "cth", "speed_kmh", "speed_ratio")
AXIS_UNITS = {"kp": "V/m", "kd": "V s/m", "ki": "V/(m s)", "cl": "1", "cth": "1",
              "speed_kmh": "km/h", "speed_ratio": "1", "disturbance_mm": "mm"}
#: the map's outcome codes: the four outcomes, then the points with no run
MAP_OUTCOMES = OUTCOMES + ("no_equilibrium", "no_critical_speed")
CODE = {k: i for i, k in enumerate(MAP_OUTCOMES)}
_FIELDS = ("outcome", "settled", "speed", "critical_speed", "amplitude", "frequency", "contact_time",
           "departure_time", "magnet", "growth")


@dataclass(frozen=True)
class OutcomeMapSpec:
    """What to compute.

    Attributes
    ----------
    axes : ((name, values), ...) one or two swept parameters of :data:`OUTCOME_AXES`
    disturbances_mm : the initial heaves of frame 1 (mm): the last dimension
    fixed : the other parameters (kp, kd, ki, cl, cth and one of speed_kmh / speed_ratio)
    control_rate_hz, delay_samples : the loop's sampling (control_rate_hz None: the continuous loop)
    max_s : the longest run before a point is called unsettled (s of sim time)
    """

    axes: tuple
    disturbances_mm: tuple = (0.1,)
    fixed: tuple = ()
    control_rate_hz: float = 1000.0
    delay_samples: int = 0
    max_s: float = MAX_S

    def __post_init__(self):
        from maglev_core.study.maps import check_axes
        names = check_axes(self.axes, OUTCOME_AXES, "an outcome map")
        speed = [n for n in ("speed_kmh", "speed_ratio") if n in names or n in dict(self.fixed)]
        if len(speed) != 1:
            raise ValueError("give the speed once: speed_kmh (absolute) or speed_ratio (a fraction of "
                             f"each point's critical speed), got {speed or 'neither'}")
        for n in speed:
            vals = dict(self.axes).get(n, [dict(self.fixed).get(n)])
            if not all(math.isfinite(v) and v > 0 for v in vals):
                raise ValueError(f"{n}: speeds must be positive, got {list(vals)}")
        if not self.disturbances_mm or not all(math.isfinite(d) and d >= 0 for d in self.disturbances_mm):
            raise ValueError(f"disturbances_mm: finite heaves >= 0 mm, got {list(self.disturbances_mm)}")
        if self.control_rate_hz is not None and not (self.control_rate_hz > 0 and math.isfinite(self.control_rate_hz)):
            raise ValueError(f"control_rate_hz must be positive (None: continuous), got {self.control_rate_hz!r}")
        if self.delay_samples != int(self.delay_samples) or self.delay_samples < 0:
            raise ValueError(f"delay_samples: a whole number >= 0, got {self.delay_samples!r}")
        if self.control_rate_hz is None and self.delay_samples:
            raise ValueError("delay_samples > 0 needs a sampled loop (control_rate_hz)")
        if not (self.max_s > 0 and math.isfinite(self.max_s)):
            raise ValueError(f"max_s must be positive, got {self.max_s!r}")

    @property
    def fixed_dict(self) -> dict:
        d = {"kp": 1800.0, "kd": 200.0, "ki": 0.0, "cl": 0.0, "cth": 0.0}
        d.update(dict(self.fixed))
        return d

    @property
    def dims(self) -> tuple:
        return tuple(a for a, _ in self.axes) + ("disturbance_mm",)

    @property
    def shape(self) -> tuple:
        return tuple(len(v) for _, v in self.axes) + (len(self.disturbances_mm),)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def points(self):
        """Every point's parameter dict, C order (the disturbance fastest)."""
        fx = self.fixed_dict
        names = [a for a, _ in self.axes]
        for combo in itertools.product(*[v for _, v in self.axes], self.disturbances_mm):
            p = dict(fx)
            p.update(zip(names + ["disturbance_mm"], (float(x) for x in combo)))
            yield p

    def key(self, params: VehicleParams) -> str:
        """Digest of the study (spec and vehicle): partial results belong to one key."""
        blob = json.dumps({"kind": "outcome_map", "axes": [[a, list(map(float, v))] for a, v in self.axes],
                           "disturbances_mm": list(map(float, self.disturbances_mm)),
                           "fixed": self.fixed_dict, "control_rate_hz": self.control_rate_hz,
                           "delay_samples": int(self.delay_samples), "max_s": self.max_s,
                           "params": repr(params)}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------
# one chunk (runs on a worker)
# --------------------------------------------------------------------------
def _outcome_chunk(params, points, control_rate_hz, delay_samples, max_s):
    import time

    from maglev_core import model
    from maglev_core.analysis.beyond import OutcomePoint, outcomes
    from maglev_core.analysis.search import CriticalSpeedSolver
    from maglev_core.model import Gains
    c0 = time.process_time()
    n = len(points)
    out = {k: np.full(n, np.nan) for k in _FIELDS}
    out["outcome"] = np.full(n, -1, dtype=np.int8)
    out["settled"] = np.zeros(n, dtype=np.int8)
    out["magnet"] = np.zeros(n, dtype=np.int8)
    solver = CriticalSpeedSolver(params)
    crit = {}
    runs, where = [], []
    for i, p in enumerate(points):
        gains = Gains(p["kp"], p["kd"], p["ki"])
        key = (p["kp"], p["kd"], p["ki"], p["cl"], p["cth"])
        if key not in crit:
            crit[key] = solver.critical_speed(p["cl"], p["cth"], gains, control_rate_hz,
                                              delay_samples).critical_speed_kmh
        v_star = crit[key]
        out["critical_speed"][i] = np.nan if v_star is None else v_star
        if "speed_ratio" in p:
            if not v_star:                  # none, or 0: unstable at rest
                out["outcome"][i] = CODE["no_critical_speed"]
                continue
            v = p["speed_ratio"] * v_star
        else:
            v = p["speed_kmh"]
        out["speed"][i] = v
        eq = model.equilibrium(params, model.aero_load(params, v * model.KMH, p["cl"], p["cth"]))
        if eq.locked:
            out["outcome"][i] = CODE["no_equilibrium"]
            continue
        runs.append(OutcomePoint(v, p["cl"], p["cth"], gains, 1e-3 * p["disturbance_mm"]))
        where.append(i)
    names = params.magnet_names()
    for i, o in zip(where, outcomes(params, runs, control_rate_hz, delay_samples, max_s)):
        out["outcome"][i] = CODE[o.outcome]
        out["settled"][i] = o.settled
        for k, a in (("amplitude", o.amplitude_mm), ("frequency", o.frequency_hz),
                     ("contact_time", o.contact_time_s), ("departure_time", o.departure_time_s),
                     ("growth", o.linear_growth_rate_per_s)):
            if a is not None:
                out[k][i] = a
        if o.magnet:
            out["magnet"][i] = names.index(o.magnet) + 1
    out["cpu_s"] = np.float64(time.process_time() - c0)
    return out


def default_chunk_size(n_points: int, workers: int) -> int:
    """10-100 points a chunk, about 4 chunks per worker: a chunk's rows step together (the
    batch's cost is its slowest row's, so wider is cheaper per point), and the workers share
    the load."""
    return int(min(100, max(10, math.ceil(n_points / max(1, 4 * workers)))))


def compute_outcome_map(params: VehicleParams, spec: OutcomeMapSpec, engine=None, chunk_size=None,
                        partial_dir=None, progress=None) -> "OutcomeMap":
    """Compute an outcome map on an engine (default: local worker processes).

    Parameters
    ----------
    engine : :class:`maglev_core.study.engine.Engine` or None (LocalEngine on all cores)
    chunk_size : points per chunk (default :func:`default_chunk_size`)
    partial_dir : folder for finished chunks; chunks already there (same study) are not
        recomputed, so an interrupted map resumes
    progress : None (a bar when stderr is a terminal), True or False
    """
    from maglev_core.study.engine import LocalEngine
    from maglev_core.study.maps import _PartialStore, run_chunked
    own = engine is None
    engine = engine or LocalEngine()
    try:
        pts = list(spec.points())
        n = len(pts)
        cs = int(chunk_size or default_chunk_size(n, engine.workers))
        starts = list(range(0, n, cs))
        store = _PartialStore(partial_dir, spec.key(params), len(starts)) if partial_dir else None
        done, resumed = run_chunked(engine, _outcome_chunk,
                                    [(params, pts[s:s + cs], spec.control_rate_hz, int(spec.delay_samples),
                                      spec.max_s) for s in starts],
                                    [len(pts[s:s + cs]) for s in starts], store, "outcome map", progress)
        flat = {f: np.concatenate([np.asarray(done[k][f]) for k in range(len(starts))]) for f in _FIELDS}
        arrays = {f: a.reshape(spec.shape) for f, a in flat.items()}
        info = {"engine": engine.describe(), "chunks": len(starts), "chunk_size": cs,
                "resumed_chunks": resumed,
                "worker_cpu_s": float(sum(float(d.get("cpu_s", 0.0)) for d in done.values()))}
        if store:
            store.finish()
        return OutcomeMap(spec, arrays, params.source, info, params.magnet_names(), 1e3 * params.delta0)
    finally:
        if own:
            engine.close()


@dataclass
class OutcomeMap:
    """A computed outcome map: arrays of shape ``spec.shape`` on dimensions ``spec.dims``.

    ``arrays`` holds ``outcome`` (codes of :data:`MAP_OUTCOMES`), ``settled`` (0/1), ``speed``
    (km/h), ``critical_speed`` (km/h, NaN: none), ``amplitude`` (mm, of a cycle or a decay),
    ``frequency`` (Hz), ``contact_time`` (s), ``departure_time`` (s: a magnet lost its hold),
    ``magnet`` (n = 4(j - 1) + k, 0: none) and ``growth`` (the linear growth rate, 1/s); NaN where
    it does not apply.
    """

    #: the names of the outcome codes
    outcome_names = MAP_OUTCOMES

    spec: OutcomeMapSpec
    arrays: dict
    params_source: str = ""
    info: dict = field(default_factory=dict)
    magnet_names: tuple = ()
    nominal_gap_mm: float = 10.0

    @property
    def outcome(self) -> np.ndarray:
        return np.asarray(MAP_OUTCOMES, dtype=object)[self.arrays["outcome"]]

    def counts(self) -> dict:
        return {k: int(np.sum(self.arrays["outcome"] == i)) for i, k in enumerate(MAP_OUTCOMES)}

    def coords(self) -> dict:
        c = {a: np.asarray(v, dtype=float) for a, v in self.spec.axes}
        c["disturbance_mm"] = np.asarray(self.spec.disturbances_mm, dtype=float)
        return c

    def to_rows(self) -> list:
        """One dict per point (the table form): the point's parameters and its outcome."""
        rows = []
        a = self.arrays
        for i, p in enumerate(self.spec.points()):
            ix = np.unravel_index(i, self.spec.shape)
            row = {n: p[n] for n in self.spec.dims}
            for k, out in (("speed", "speed_kmh"), ("critical_speed", "critical_speed_kmh")):
                if k == "speed" and "speed_kmh" in row:
                    continue
                row[out] = _num(a[k][ix])
            row["outcome"] = MAP_OUTCOMES[int(a["outcome"][ix])]
            row["settled"] = bool(a["settled"][ix]) if row["outcome"] in OUTCOMES else None
            for k, out in (("amplitude", "amplitude_mm"), ("frequency", "frequency_hz"),
                           ("contact_time", "contact_time_s"), ("departure_time", "departure_time_s")):
                row[out] = _num(a[k][ix])
            m = int(a["magnet"][ix])
            row["magnet"] = self.magnet_names[m - 1] if m and self.magnet_names else None
            rows.append(row)
        return rows

    def to_xarray(self):
        """An ``xarray.Dataset`` (needs the ``study`` extra)."""
        from maglev_core.study.engine import require
        xr = require("xarray", "study")
        dims = self.spec.dims
        a = self.arrays
        meta = {"speed": ("speed_kmh", "km/h", "speed of the run"),
                "critical_speed": ("critical_speed_kmh", "km/h", "the loop's linear critical speed"),
                "amplitude": ("amplitude_mm", "mm", "half the peak-to-peak gap of the last chunk"),
                "frequency": ("frequency_hz", "Hz", "frequency of the oscillation"),
                "contact_time": ("contact_time_s", "s", "time a magnet reached the stop"),
                "departure_time": ("departure_time_s", "s", "time a magnet lost its hold"),
                "growth": ("linear_growth_rate_per_s", "1/s", "growth rate of the linear loop")}
        dv = {"outcome": (dims, self.outcome.astype(str), {"long_name": "outcome of the nonlinear run"}),
              "outcome_code": (dims, a["outcome"].astype(np.int8),
                               {"flag_values": np.arange(len(MAP_OUTCOMES), dtype=np.int8),
                                "flag_meanings": " ".join(MAP_OUTCOMES)}),
              "settled": (dims, a["settled"].astype(np.int8), {"long_name": "the outcome settled within max_s"}),
              "magnet": (dims, a["magnet"].astype(np.int8),
                         {"long_name": "magnet of the contact or departure, n = 4(j-1)+k", "comment": "0: none"})}
        for k, (name, unit, what) in meta.items():
            if name in dims:
                continue
            dv[name] = (dims, a[k], {"units": unit, "long_name": what})
        coords = {d: (d, v, {"units": AXIS_UNITS[d]}) for d, v in self.coords().items()}
        attrs = {"title": "maglev outcome map", "vehicle": self.params_source,
                 "control_rate_hz": ("continuous" if self.spec.control_rate_hz is None
                                     else self.spec.control_rate_hz), "delay_samples": int(self.spec.delay_samples),
                 "max_s": self.spec.max_s}
        for k, v in self.spec.fixed_dict.items():
            if k not in dict(self.spec.axes):
                attrs[k] = v
        return xr.Dataset(dv, coords=coords, attrs=attrs)

    def save(self, path):
        """Write ``.nc`` (netCDF3 through scipy) or ``.zarr`` (needs zarr)."""
        from maglev_core.study.maps import save_dataset
        return save_dataset(self.to_xarray(), path)

    def plot(self, title=None):
        """One panel per disturbance: the outcome regions over the swept parameters, with the
        cycle amplitude's contours (2-D), or the amplitude against the parameter (1-D)."""
        from maglev_core.plot.study import plot_outcome_map
        return plot_outcome_map(self, title=title)


def _num(x):
    x = float(x)
    return None if math.isnan(x) else x
