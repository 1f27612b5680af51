"""Stability maps: critical speed, failure mode and margin over two design parameters.

A map sweeps one or two of ``kp, kd, ki, control_rate, delay_samples, cl, cth`` with
the others fixed (fixed gains may be per frame), for one or several load cases
(C_L, C_theta). Every point is the critical speed ``maglev critical`` gives at the
same point (to the solver's tolerance); the paper's Figs. 11-15 and 19 are 1-D cuts.

With a train (``MapSpec.train``, a :class:`maglev_core.model.train.Train`) every point is the
train's critical speed (:func:`maglev_core.analysis.train.train_critical_speed`) at the point's
gains (the same on every frame of every car), control rate and delay; each car has its own
(C_L, C_theta), so cl, cth and load cases are not map parameters then. A train of one car is
the lone car at that car's (C_L, C_theta), on the lone car's path.

Computation is split into chunks of consecutive points (C order, last axis fastest)
run on an :mod:`maglev_core.study.engine`; within a chunk the points go through the batched
search of :mod:`maglev_core.analysis.batch` (shared zero-order hold, stacked eigenvalue
solves, brackets seeded from the neighbour's root). Finished chunks can be written to
a partial-results folder so an interrupted map resumes.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from maglev_core.analysis.batch import BatchResult
from maglev_core.analysis.search import critical_speeds
from maglev_core.modes import MODE_CODE, MODES
from maglev_core.model.params import VehicleParams
from maglev_core.modes import STABLE
from maglev_core.analysis.eigen import DEFAULT_MAX_SPEED_KMH

#: the parameters a map can sweep (also the netCDF dimension names)
MAP_AXES = ("kp", "kd", "ki", "control_rate", "delay_samples", "cl", "cth")
AXIS_UNITS = {"kp": "V/m", "kd": "V s/m", "ki": "V/(m s)", "control_rate": "Hz",
              "delay_samples": "1", "cl": "1", "cth": "1"}



def check_axes(axes, allowed, what: str) -> list:
    """The names of a study's swept ``axes`` ((name, values), ...): one or two, each of
    ``allowed``, none twice, none without values; else a ValueError that says which."""
    names = [a for a, _ in axes]
    if not 1 <= len(names) <= 2:
        raise ValueError(f"{what} sweeps one or two parameters, got {len(names)}")
    for n in names:
        if n not in allowed:
            raise ValueError(f"cannot sweep {n!r}; choose from {', '.join(allowed)}")
    if len(set(names)) != len(names):
        raise ValueError(f"parameter {names[0]!r} swept twice")
    for n, vals in axes:
        if len(vals) == 0:
            raise ValueError(f"{n}: no values")
    return names


@dataclass(frozen=True)
class MapSpec:
    """What to compute.

    Attributes
    ----------
    axes : ((name, values), ...) one or two swept parameters, in dimension order
    fixed : the other parameters: kp, kd, ki, cl, cth, control_rate (None: continuous),
        delay_samples
    frame_gains : None, or 4 (kp, kd, ki) of frames 1-4 (then kp/kd/ki cannot be swept)
    load_cases : None, or several (C_L, C_theta): an extra leading dimension ``load_case``
    operating_speed_kmh : margin_kmh = critical speed - this (None: no margin)
    max_speed_kmh : top of the search when no magnet can lock
    train : None, or a :class:`maglev_core.model.train.Train`: every point is the train's
        critical speed (then cl, cth and load_cases are not given: each car has its own)
    """

    axes: tuple
    fixed: tuple = ()
    frame_gains: tuple | None = None
    load_cases: tuple | None = None
    operating_speed_kmh: float | None = None
    max_speed_kmh: float = DEFAULT_MAX_SPEED_KMH
    train: object = None

    def __post_init__(self):
        names = check_axes(self.axes, MAP_AXES, "a map")
        if self.frame_gains is not None and set(names) & {"kp", "kd", "ki"}:
            raise ValueError("with per-frame gains (the fixed part) kp, kd and ki cannot be swept; "
                             "sweep cl, cth, control_rate or delay_samples")
        if self.load_cases is not None and set(names) & {"cl", "cth"}:
            raise ValueError("load cases fix C_L and C_theta: do not sweep cl or cth as well")
        if self.train is not None:
            both = sorted((set(names) | set(dict(self.fixed))) & {"cl", "cth"})
            if both:
                raise ValueError(f"a train's cars each have their own C_L and C_theta: "
                                 f"{' and '.join(both)} cannot be map parameters as well")
            if self.load_cases is not None:
                raise ValueError("a train's cars each have their own C_L and C_theta: "
                                 "no load cases as well")
        fx = self.fixed_dict
        rates = dict(self.axes).get("control_rate", [fx.get("control_rate")])
        delays = dict(self.axes).get("delay_samples", [fx.get("delay_samples", 0)])
        for r in rates:
            if r is not None and not (r > 0 and math.isfinite(r)):
                raise ValueError(f"control_rate: rates must be positive (Hz), got {r!r}")
        for d in delays:
            if d != int(d) or d < 0:
                raise ValueError(f"delay_samples: whole numbers >= 0, got {d!r}")
            if d and any(r is None for r in rates):
                raise ValueError("delay_samples > 0 needs sampled control (control_rate)")

    @property
    def fixed_dict(self) -> dict:
        d = {"kp": 1800.0, "kd": 200.0, "ki": 0.0, "cl": 0.0, "cth": 0.0,
             "control_rate": None, "delay_samples": 0}
        d.update(dict(self.fixed))
        return d

    @property
    def dims(self) -> tuple:
        names = tuple(a for a, _ in self.axes)
        return (("load_case",) + names) if self.load_cases else names

    @property
    def shape(self) -> tuple:
        s = tuple(len(v) for _, v in self.axes)
        return ((len(self.load_cases),) + s) if self.load_cases else s

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def points(self):
        """Every point's parameter dict, C order (last dimension fastest)."""
        fx = self.fixed_dict
        cases = self.load_cases or [None]
        grids = [v for _, v in self.axes]
        names = [a for a, _ in self.axes]
        for case in cases:
            for combo in itertools.product(*grids):
                p = dict(fx)
                if case is not None:
                    p["cl"], p["cth"] = case
                p.update(zip(names, combo))
                p["delay_samples"] = int(p["delay_samples"])
                yield p

    def key(self, params: VehicleParams) -> str:
        """Digest of the study (spec and vehicle): partial results belong to one key."""
        blob = json.dumps({"spec": _jsonable(self), "params": repr(params)}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _jsonable(spec):
    out = {"axes": [[a, list(map(float, v))] for a, v in spec.axes], "fixed": spec.fixed_dict,
           "frame_gains": spec.frame_gains, "load_cases": spec.load_cases,
           "operating_speed_kmh": spec.operating_speed_kmh, "max_speed_kmh": spec.max_speed_kmh}
    if spec.train is not None:          # (only then: the key of a lone-car map is unchanged)
        t = spec.train
        out["train"] = {"cars": [list(map(float, c)) for c in t.cars],
                        "coupler_stiffness": t.coupler_stiffness, "coupler_damping": t.coupler_damping,
                        "coupler_offset": t.coupler_offset}
    return out


def train_summary(train) -> dict:
    """The train of a map as JSON: n_cars, cars [{cl, cth}], coupler_stiffness/damping."""
    return {"n_cars": train.n_cars, "cars": [{"cl": a, "cth": b} for a, b in train.cars],
            "coupler_stiffness": train.coupler_stiffness, "coupler_damping": train.coupler_damping}



# --------------------------------------------------------------------------
# one chunk (runs on a worker)
# --------------------------------------------------------------------------

def _map_chunk(params, points, frame_gains, max_speed_kmh, fast, train=None):
    import time
    c0 = time.process_time()
    if train is not None and train.n_cars > 1:
        out = _train_chunk(params, points, frame_gains, max_speed_kmh, train)
    else:
        if train is not None:               # one car: the lone car at its (C_L, C_theta)
            (cl, cth), = train.cars
            points = [dict(p, cl=cl, cth=cth) for p in points]
        out = _pack(critical_speeds(params, points, frame_gains, max_speed_kmh, fast))
    out["cpu_s"] = np.float64(time.process_time() - c0)   # the worker's compute time
    return out


def _train_chunk(params, points, frame_gains, max_speed_kmh, train) -> dict:
    """The train's critical speed at every point (per point: the train search is not batched);
    ``car``/``frame`` (1-based, 0: none) of the failure as well."""
    from maglev_core.analysis.search import point_gains
    from maglev_core.analysis.train import train_critical_speed
    n = len(points)
    r = BatchResult.empty(n)
    car = np.zeros(n, dtype=np.int8)
    frame = np.zeros(n, dtype=np.int8)
    for i, p in enumerate(points):
        t = train_critical_speed(params, train, point_gains(p, frame_gains), p["control_rate"],
                                 p["delay_samples"], max_speed_kmh)
        r.critical_speed_kmh[i] = np.nan if t.critical_speed_kmh is None else t.critical_speed_kmh
        r.mode[i] = MODE_CODE[t.mode]
        if t.eigenvalue is not None:
            r.eig_real[i], r.eig_imag[i] = t.eigenvalue.real, t.eigenvalue.imag
        locks = [v for v in t.magnet_lock_speeds_kmh if v is not None]
        r.magnet_lock_speed_kmh[i] = min(locks) if locks else np.nan
        car[i], frame[i] = t.car or 0, t.frame or 0
    out = _pack(r)
    out["car"], out["frame"] = car, frame
    return out


def _pack(r: BatchResult) -> dict:
    return {f: getattr(r, f) for f in ("critical_speed_kmh", "mode", "eig_real", "eig_imag",
                                       "magnet_lock_speed_kmh")}


def _unpack(d) -> BatchResult:
    return BatchResult(*(np.asarray(d[f]) for f in ("critical_speed_kmh", "mode", "eig_real",
                                                    "eig_imag", "magnet_lock_speed_kmh")))


# --------------------------------------------------------------------------
# the map
# --------------------------------------------------------------------------
@dataclass
class StabilityMap:
    """A computed map: arrays of shape ``spec.shape`` on dimensions ``spec.dims``.

    critical_speed_kmh : NaN where stable up to ``spec.max_speed_kmh``
    mode : failure-mode names (``stable``, ``dynamic_instability``, ...)
    frequency_hz : of the crossing eigenvalue (NaN for magnet lock, stable)
    growth_rate : real part of that eigenvalue at the root (~0), 1/s
    magnet_lock_speed_kmh : where Eq. (14) would fail (a train: its first car to lock)
    margin_kmh : critical speed minus the operating speed (+inf where stable)
    car, frame : a train of several cars: the car and frame of the failure (1-based, 0: none);
        None otherwise
    """

    spec: MapSpec
    critical_speed_kmh: np.ndarray
    mode_code: np.ndarray
    frequency_hz: np.ndarray
    magnet_lock_speed_kmh: np.ndarray
    params_source: str = ""
    info: dict = field(default_factory=dict)
    car: np.ndarray | None = None
    frame: np.ndarray | None = None

    @property
    def mode(self) -> np.ndarray:
        return np.asarray(MODES, dtype=object)[self.mode_code]

    @property
    def margin_kmh(self):
        if self.spec.operating_speed_kmh is None:
            return None
        v = np.where(np.isnan(self.critical_speed_kmh) & (self.mode_code == MODE_CODE[STABLE]),
                     np.inf, self.critical_speed_kmh)
        return v - self.spec.operating_speed_kmh

    def coords(self) -> dict:
        c = {a: np.asarray(v, dtype=float) for a, v in self.spec.axes}
        if "delay_samples" in c:
            c["delay_samples"] = c["delay_samples"].astype(int)
        if self.spec.load_cases:
            c["load_case"] = np.arange(len(self.spec.load_cases))
        return c

    def to_xarray(self):
        """An ``xarray.Dataset`` (needs the ``study`` extra)."""
        from maglev_core.study.engine import require
        xr = require("xarray", "study")
        dims = self.spec.dims
        dv = {
            "critical_speed_kmh": (dims, self.critical_speed_kmh,
                                   {"units": "km/h", "long_name": "critical speed",
                                    "comment": f"NaN: stable up to {self.spec.max_speed_kmh:g} km/h"}),
            "mode": (dims, self.mode.astype(str), {"long_name": "failure mode at the critical speed"}),
            "mode_code": (dims, self.mode_code.astype(np.int8),
                          {"flag_values": np.arange(len(MODES), dtype=np.int8),
                           "flag_meanings": " ".join(MODES)}),
            "frequency_hz": (dims, self.frequency_hz,
                             {"units": "Hz", "long_name": "frequency of the crossing eigenvalue"}),
            "magnet_lock_speed_kmh": (dims, self.magnet_lock_speed_kmh,
                                      {"units": "km/h", "long_name": "speed of magnet lock (Eq. 14)"}),
        }
        if self.car is not None:
            for k, what in (("car", "car"), ("frame", "frame of that car")):
                dv[k] = (dims, getattr(self, k).astype(np.int8),
                         {"long_name": f"{what} of the failure (1-based)", "comment": "0: none (stable)"})
        m = self.margin_kmh
        if m is not None:
            dv["margin_kmh"] = (dims, np.where(np.isinf(m), np.nan, m),
                                {"units": "km/h", "long_name": "critical speed minus operating speed",
                                 "operating_speed_kmh": self.spec.operating_speed_kmh,
                                 "comment": "NaN where stable up to the maximum speed"})
        coords = {}
        for a, v in self.coords().items():
            if a == "load_case":
                continue
            coords[a] = (a, v, {"units": AXIS_UNITS[a]})
        if self.spec.load_cases:
            lc = np.asarray(self.spec.load_cases, dtype=float)
            coords["load_case"] = ("load_case", np.arange(len(lc)))
            coords["case_cl"] = ("load_case", lc[:, 0])
            coords["case_cth"] = ("load_case", lc[:, 1])
        fx = {k: v for k, v in self.spec.fixed_dict.items() if k not in dict(self.spec.axes)}
        attrs = {"title": "maglev stability map", "vehicle": self.params_source,
                 "max_speed_kmh": self.spec.max_speed_kmh}
        if self.spec.train is not None:
            t = self.spec.train
            attrs.update(n_cars=t.n_cars, cars=",".join(f"{a:g}/{b:g}" for a, b in t.cars),
                         coupler_stiffness=t.coupler_stiffness, coupler_damping=t.coupler_damping)
        for k, v in fx.items():
            if (self.spec.load_cases or self.spec.train is not None) and k in ("cl", "cth"):
                continue
            if self.spec.frame_gains is not None and k in ("kp", "kd", "ki"):
                continue                    # the gains are the frame_gains attribute
            attrs[k] = "continuous" if v is None else v
        if self.spec.frame_gains is not None:
            attrs["frame_gains"] = ",".join("/".join(f"{x:g}" for x in g) for g in self.spec.frame_gains)
        return xr.Dataset(dv, coords=coords, attrs=attrs)

    def save(self, path):
        """Write ``.nc`` (netCDF3 through scipy) or ``.zarr`` (needs zarr)."""
        return save_dataset(self.to_xarray(), path)

    def to_rows(self) -> list:
        """One dict per point (the table form)."""
        rows = []
        names = [a for a, _ in self.spec.axes]
        flat = list(self.spec.points())
        m = self.margin_kmh
        for i, p in enumerate(flat):
            ix = np.unravel_index(i, self.spec.shape)
            v = self.critical_speed_kmh[ix]
            row = {}
            if self.spec.load_cases:
                row["load_case"] = int(ix[0])
                row["cl"], row["cth"] = p["cl"], p["cth"]
            for n_ in names:
                row[n_] = p[n_]
            row.update({"critical_speed_kmh": None if np.isnan(v) else float(v),
                        "mode": MODES[int(self.mode_code[ix])],
                        "frequency_hz": None if np.isnan(self.frequency_hz[ix]) else float(self.frequency_hz[ix])})
            if self.car is not None:
                row["car"] = int(self.car[ix]) or None
                row["frame"] = int(self.frame[ix]) or None
            if m is not None:
                row["margin_kmh"] = None if np.isinf(m[ix]) or np.isnan(m[ix]) else float(m[ix])
            rows.append(row)
        return rows

    def cut(self, **sel) -> "StabilityMap":
        """The 1-D (or smaller) map at given values of some dimensions (nearest grid value).

        ``cut(kd=200)`` of a (kp, kd) map is the paper's Fig. 11-type curve.
        """
        axes = list(self.spec.axes)
        index = []
        keep = []
        fixed = dict(self.spec.fixed)
        dims = self.spec.dims
        for d in dims:
            if d in sel:
                if d == "load_case":
                    index.append(int(sel[d]))
                    continue
                vals = np.asarray(dict(axes)[d], dtype=float)
                k = int(np.argmin(np.abs(vals - float(sel[d]))))
                index.append(k)
                fixed[d] = float(vals[k]) if d != "delay_samples" else int(vals[k])
            else:
                index.append(slice(None))
                if d != "load_case":
                    keep.append((d, dict(axes)[d]))
        unknown = set(sel) - set(dims)
        if unknown:
            raise ValueError(f"cannot cut at {sorted(unknown)}: the map's dimensions are {dims}")
        if not keep:
            raise ValueError("a cut must leave at least one swept dimension")
        ix = tuple(index)
        cases = self.spec.load_cases if ("load_case" in dims and "load_case" not in sel) else None
        if "load_case" in sel:
            fixed["cl"], fixed["cth"] = self.spec.load_cases[int(sel["load_case"])]
        spec = MapSpec(tuple(keep), tuple(fixed.items()), self.spec.frame_gains, cases,
                       self.spec.operating_speed_kmh, self.spec.max_speed_kmh, self.spec.train)
        return StabilityMap(spec, self.critical_speed_kmh[ix], self.mode_code[ix],
                            self.frequency_hz[ix], self.magnet_lock_speed_kmh[ix],
                            self.params_source, dict(self.info),
                            None if self.car is None else self.car[ix],
                            None if self.frame is None else self.frame[ix])

    def worst_case(self) -> "StabilityMap":
        """Over the load cases: the lowest critical speed and its mode at every point."""
        if not self.spec.load_cases:
            return self
        v = np.where(np.isnan(self.critical_speed_kmh), np.inf, self.critical_speed_kmh)
        k = np.argmin(v, axis=0)
        take = lambda a: np.take_along_axis(a, k[None], axis=0)[0]  # noqa: E731
        spec = MapSpec(self.spec.axes, self.spec.fixed, self.spec.frame_gains, None,
                       self.spec.operating_speed_kmh, self.spec.max_speed_kmh, self.spec.train)
        return StabilityMap(spec, take(self.critical_speed_kmh), take(self.mode_code),
                            take(self.frequency_hz), take(self.magnet_lock_speed_kmh),
                            self.params_source, {**self.info, "worst_case_of": self.spec.load_cases})

    def plot(self, ax=None, title=None):
        """2-D: mode regions and critical-speed contours; 1-D: the paper's curve by mode."""
        from maglev_core.plot.study import plot_map
        if title is None and self.spec.train is not None:
            title = self._train_title()
        return plot_map(self, ax=ax, title=title)

    def _train_title(self) -> str:
        t = self.spec.train
        fx = {k: v for k, v in self.spec.fixed_dict.items() if k not in dict(self.spec.axes)}
        parts = [f"{t.n_cars} car{'s' if t.n_cars > 1 else ''} ({', '.join(f'{a:g}/{b:g}' for a, b in t.cars)})"]
        if self.spec.frame_gains is not None:
            parts.append("frames " + ", ".join("/".join(f"{x:g}" for x in g[:2]) for g in self.spec.frame_gains))
        else:
            parts += [f"{k} = {fx[k]:g}" for k in ("kp", "kd", "ki") if k in fx and not (k == "ki" and fx[k] == 0)]
        if "control_rate" in fx:
            parts.append("continuous control" if fx["control_rate"] is None else f"{fx['control_rate']:g} Hz")
        if fx.get("delay_samples"):
            parts.append(f"delay {fx['delay_samples']} T")
        names = [a for a, _ in self.spec.axes]
        head = "Stability map" if len(names) == 2 else f"Critical speed vs {names[0]}"
        return f"{head}: {', '.join(parts)}"


def default_chunk_size(n_points: int, workers: int) -> int:
    """Chunks of 100-1000 points, about 4 per worker, so that per-chunk scheduling (a few ms)
    stays well under 1 % of a chunk's work (~0.1 s and more) and the batching stays wide."""
    return int(min(1000, max(100, math.ceil(n_points / max(1, 4 * workers)))))


def compute_map(params: VehicleParams, spec: MapSpec, engine=None, chunk_size=None,
                partial_dir=None, progress=None, fast=True) -> StabilityMap:
    """Compute a stability map on an engine (default: local worker processes).

    Parameters
    ----------
    engine : :class:`maglev_core.study.engine.Engine` or None (LocalEngine on all cores)
    chunk_size : points per chunk (default :func:`default_chunk_size`)
    partial_dir : folder for finished chunks; chunks already there (same study) are
        not recomputed, so an interrupted map resumes
    progress : None (a bar when stderr is a terminal), True or False
    fast : False sends every point through the per-point solver (the reference); a train of
        several cars is always solved point by point (``train_critical_speed``)
    """
    from maglev_core.study.engine import LocalEngine
    own = engine is None
    engine = engine or LocalEngine()
    try:
        pts = list(spec.points())
        n = len(pts)
        cs = int(chunk_size or default_chunk_size(n, engine.workers))
        starts = list(range(0, n, cs))
        store = _PartialStore(partial_dir, spec.key(params), len(starts)) if partial_dir else None
        done, resumed = run_chunked(engine, _map_chunk,
                                    [(params, pts[s:s + cs], spec.frame_gains, spec.max_speed_kmh, fast,
                                      spec.train) for s in starts],
                                    [len(pts[s:s + cs]) for s in starts], store, "map", progress)
        cpu = float(sum(float(d.get("cpu_s", 0.0)) for d in done.values()))
        flat = BatchResult.empty(n)
        for k, s in enumerate(starts):
            flat.put(np.arange(s, min(s + cs, n)), _unpack(done[k]))
        shape = spec.shape
        car = frame = None
        if spec.train is not None and spec.train.n_cars > 1:
            car, frame = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8)
            for k, s in enumerate(starts):
                car[s:s + cs], frame[s:s + cs] = done[k]["car"], done[k]["frame"]
            car, frame = car.reshape(shape), frame.reshape(shape)
        out = StabilityMap(spec, flat.critical_speed_kmh.reshape(shape), flat.mode.reshape(shape),
                           flat.frequency_hz.reshape(shape), flat.magnet_lock_speed_kmh.reshape(shape),
                           params.source, {"engine": engine.describe(), "chunks": len(starts),
                                           "chunk_size": cs, "resumed_chunks": resumed,
                                           "worker_cpu_s": cpu}, car, frame)
        if store:
            store.finish()
        return out
    finally:
        if own:
            engine.close()


def run_chunked(engine, func, chunk_args, sizes, store, desc: str, progress) -> tuple:
    """Run ``func(*chunk_args[k])`` on ``engine`` for every chunk k the partial ``store`` (None:
    none) does not hold yet, saving each as it finishes, with a progress bar over the points
    (``sizes[k]`` in chunk k). Returns ``({k: result} of every chunk, the number resumed)``."""
    from maglev_core.study.engine import progress_bar
    done = store.load() if store else {}
    todo = [(k, a) for k, a in enumerate(chunk_args) if k not in done]
    bar = progress_bar(sum(sizes), desc, progress)
    bar.update(sum(sizes[k] for k in done))
    for k, res in engine.run(func, todo):
        done[k] = res
        if store:
            store.save(k, res)
        bar.update(sizes[k])
    bar.close()
    return done, len(chunk_args) - len(todo)


class _PartialStore:
    """Finished chunks of one study as ``chunk_NNNNN.npz`` in a folder with the study key."""

    def __init__(self, folder, key, n_chunks):
        self.folder = Path(folder)
        self.key = key
        meta = self.folder / "study.json"
        if self.folder.exists() and meta.is_file():
            old = json.loads(meta.read_text())
            if old.get("key") != key or old.get("n_chunks") != n_chunks:
                raise ValueError(f"{self.folder}: partial results of a different study "
                                 f"(key {old.get('key')}, this one {key}); delete the folder "
                                 "or write to another --out")
        self.folder.mkdir(parents=True, exist_ok=True)
        meta.write_text(json.dumps({"key": key, "n_chunks": n_chunks}))

    def load(self) -> dict:
        out = {}
        for f in sorted(self.folder.glob("chunk_*.npz")):
            try:
                with np.load(f, allow_pickle=False) as z:
                    out[int(f.stem.split("_")[1])] = {k: z[k] for k in z.files}
            except (OSError, ValueError, KeyError):   # a chunk cut short by the interruption
                f.unlink(missing_ok=True)
        return out

    def save(self, k, res):
        tmp = self.folder / f".chunk_{k:05d}.tmp.npz"
        np.savez(tmp, **{a: np.asarray(b) for a, b in res.items()})
        os.replace(tmp, self.folder / f"chunk_{k:05d}.npz")    # atomic: never a half chunk

    def finish(self):
        for f in self.folder.glob("*"):
            f.unlink(missing_ok=True)
        try:
            self.folder.rmdir()
        except OSError:
            pass


def save_dataset(ds, path) -> str:
    """Write a study's ``xarray.Dataset`` to ``.nc`` (netCDF3 through scipy) or ``.zarr`` (needs
    zarr); another name is a ValueError that names it."""
    path = str(path)
    if path.endswith(".nc"):
        ds.to_netcdf(path, engine="scipy")
    elif path.endswith(".zarr"):
        from maglev_core.study.engine import require
        require("zarr", "study")
        ds.to_zarr(path, mode="w")
    else:
        raise ValueError(f"{path}: expected a .nc or .zarr file name")
    return path


def partial_dir_for(out_path) -> Path:
    """The partial-results folder next to an output file: ``FILE.partial``."""
    p = Path(out_path)
    return p.with_name(p.name + ".partial")


def load_map(path):
    """Open a map written by :meth:`StabilityMap.save` as an xarray Dataset."""
    from maglev_core.study.engine import require
    xr = require("xarray", "study")
    path = str(path)
    if path.endswith(".zarr"):
        return xr.open_zarr(path)
    return xr.open_dataset(path, engine="scipy")
