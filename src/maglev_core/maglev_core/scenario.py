"""Scenario files for ``maglev run``: schema, defaults and validation.

Example (all keys; see config/scenarios/ and the README)::

    duration_s: 30.0
    control_rate_hz: 1000
    vehicle: vehicle_tr08.yaml        # optional: parameter file (relative to config/)
    plant: {model: nonlinear, mode: lockstep, substeps: 1, stop_on_lock_s: 0.5}
    speed: {profile: ramp, from_kmh: 400, to_kmh: 560, rate_kmh_per_s: 8}
    aero: {cl: 0.6, cth: 0.0, publish_rate_hz: 100}
    controller: {type: pd, kp: 1800, kd: 200, ki: 0, delay_samples: 0,
                 frames: [{kp: 1800, kd: 200}, {kp: 1800, kd: 200}, {kp: 1400, kd: 160},
                          {kp: 1400, kd: 160}]}       # optional: per-frame gains
    disturbance: {frame: 1, dz_m: 1.0e-4}
    guideway: {spectrum: german_low, band_m: [1, 200], seed: 1}   # optional (docs/guideway.md)
    record: false

Every error names the file and the key (``speed.rate_kmh_per_s``) and says
what was expected.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from maglev_core.errors import ScenarioError  # noqa: F401 (raised here; importable from here)




SPEED_PROFILES = ("constant", "ramp", "table")
PLANT_MODELS = ("nonlinear", "linear")
PLANT_MODES = ("lockstep", "freerun")
CONTROLLER_TYPES = ("pd", "pid", "external")

#: The defaults of a run's options: the scenario schema and the plant node's ROS parameters
#: (maglev_sim.plant_node) both take them from here.
RUN_DEFAULTS = {
    "control_rate_hz": 1000.0,
    "model": "nonlinear",
    "mode": "lockstep",
    "substeps": 1,
    "stop_on_lock_s": 0.5,          # < 0 (node) or null (scenario): never stop on a lock
    "startup_timeout_s": 60.0,
    "voltage_timeout_s": 2.0,
    "real_time_factor": 1.0,        # 0: as fast as possible
    "realtime_priority": 0,         # 0: normal scheduling
    "disturbance_frame": 1,
    "disturbance_dz_m": 1.0e-4,     # the paper's z_b1 = 0.1 mm (Section 5)
    "controller_process": "with_plant",
}
#: ``controller.process``: where ``maglev run`` hosts the four frame nodes of a pd/pid
#: controller. ``with_plant``: in the plant's process (``maglev_bringup loop``, ROS 2
#: composition: the step's gaps and voltages pass in one thread, no wake-up of another
#: process per step); ``own``: in a process of their own (``maglev_controller controllers``).
#: The topics, node names and parameters are the same either way.
CONTROLLER_PROCESSES = ("with_plant", "own")


@dataclass(frozen=True)
class SpeedProfile:
    """Vehicle speed versus sim time (km/h in, m/s out)."""

    profile: str
    kmh: float = 0.0
    from_kmh: float = 0.0
    to_kmh: float = 0.0
    rate_kmh_per_s: float = 0.0
    start_s: float = 0.0
    points: tuple = ()           # ((t_s, kmh), ...) for 'table'

    def speed_kmh(self, t: float) -> float:
        if self.profile == "constant":
            return self.kmh
        if self.profile == "ramp":
            if t <= self.start_s:
                return self.from_kmh
            dv = self.rate_kmh_per_s * (t - self.start_s)
            if self.to_kmh >= self.from_kmh:
                return min(self.from_kmh + dv, self.to_kmh)
            return max(self.from_kmh - dv, self.to_kmh)
        ts = [p[0] for p in self.points]
        vs = [p[1] for p in self.points]
        if t <= ts[0]:
            return vs[0]
        if t >= ts[-1]:
            return vs[-1]
        for i in range(1, len(ts)):
            if t <= ts[i]:
                f = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
                return vs[i - 1] + f * (vs[i] - vs[i - 1])
        return vs[-1]

    def speed_mps(self, t: float) -> float:
        return self.speed_kmh(t) / 3.6

    def time_at_kmh(self, kmh: float):
        """First sim time at which the profile reaches ``kmh`` (None if never)."""
        if self.profile == "constant":
            return 0.0 if self.kmh >= kmh else None
        if self.profile == "ramp":
            lo, hi = sorted((self.from_kmh, self.to_kmh))
            if not lo <= kmh <= hi:
                return None
            if self.rate_kmh_per_s == 0:
                return None
            return self.start_s + abs(kmh - self.from_kmh) / self.rate_kmh_per_s
        for (t0, v0), (t1, v1) in zip(self.points, self.points[1:]):
            if (v0 - kmh) * (v1 - kmh) <= 0 and v0 != v1:
                return t0 + (kmh - v0) / (v1 - v0) * (t1 - t0)
        return None

    def to_dict(self):
        d = {"profile": self.profile}
        if self.profile == "constant":
            d["kmh"] = self.kmh
        elif self.profile == "ramp":
            d.update(from_kmh=self.from_kmh, to_kmh=self.to_kmh,
                     rate_kmh_per_s=self.rate_kmh_per_s, start_s=self.start_s)
        else:
            d["points"] = [list(p) for p in self.points]
        return d


@dataclass(frozen=True)
class Scenario:
    duration_s: float
    control_rate_hz: float
    speed: SpeedProfile
    cl: float
    cth: float
    aero_rate_hz: float
    controller_type: str
    kp: float
    kd: float
    ki: float
    plant_model: str
    plant_mode: str
    substeps: int
    stop_on_lock_s: float | None
    startup_timeout_s: float
    voltage_timeout_s: float
    real_time_factor: float
    realtime_priority: int
    disturbance_frame: int
    disturbance_dz_m: float
    record: bool
    vehicle_file: str | None
    monitor_enabled: bool = True
    monitor_params: dict = field(default_factory=dict, compare=False)
    #: per-frame gains ((kp, kd, ki) for frames 1..4), overriding kp, kd, ki; None: uniform
    frame_gains: tuple | None = None
    #: computation delay of the controllers, control periods (the plant applies it)
    delay_samples: int = 0
    #: where maglev run hosts the four frame nodes (CONTROLLER_PROCESSES)
    controller_process: str = "with_plant"
    source: str = "<dict>"
    extra: dict = field(default_factory=dict, compare=False)
    #: validated ``guideway`` section (maglev_core.ride.guideway.parse_spec), None: flat guideway
    guideway: dict | None = field(default=None, compare=False)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def steps(self) -> int:
        return int(round(self.duration_s * self.control_rate_hz))

    @property
    def gains(self):
        """The loop's gains for the model core: a ``Gains`` (uniform) or a ``LoopGains``."""
        from .model import Gains, LoopGains, simplify_gains
        if self.frame_gains is None:
            return Gains(self.kp, self.kd, self.ki)
        return simplify_gains(LoopGains.per_frame([Gains(*g) for g in self.frame_gains]))


def _err(src, key, msg):
    return ScenarioError(f"{src}: {key}: {msg}")


def _num(d, key, src, path, default=None, positive=False, nonneg=False, integer=False):
    if key not in d:
        if default is None:
            raise _err(src, f"{path}{key}", "missing (required)")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(src, f"{path}{key}", f"expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _err(src, f"{path}{key}", f"expected a finite number, got {d[key]!r}")
    if positive and v <= 0:
        raise _err(src, f"{path}{key}", f"must be positive, got {d[key]!r}")
    if nonneg and v < 0:
        raise _err(src, f"{path}{key}", f"must be non-negative, got {d[key]!r}")
    if integer:
        if v != int(v):
            raise _err(src, f"{path}{key}", f"expected a whole number, got {d[key]!r}")
        return int(v)
    return v


def _section(data, key, src, required=False):
    if key not in data:
        if required:
            raise _err(src, key, "missing (required)")
        return {}
    v = data[key]
    if not isinstance(v, dict):
        raise _err(src, key, f"expected a mapping, got {type(v).__name__} {v!r}")
    return v


def _check_keys(d, allowed, src, path):
    for k in d:
        if k not in allowed:
            raise _err(src, f"{path}{k}", f"unknown key; allowed: {', '.join(sorted(allowed))}")


def _choice(d, key, choices, src, path, default):
    v = d.get(key, default)
    if v not in choices:
        raise _err(src, f"{path}{key}", f"expected one of {', '.join(choices)}, got {v!r}")
    return v


TOP_KEYS = {"duration_s", "control_rate_hz", "vehicle", "plant", "speed", "aero", "controller",
            "disturbance", "record", "monitor", "name", "description", "guideway"}


def scenario_from_dict(data, source: str = "<dict>") -> Scenario:
    src = source
    if not isinstance(data, dict):
        raise ScenarioError(f"{src}: expected a mapping at the top level, got {type(data).__name__}")
    _check_keys(data, TOP_KEYS, src, "")
    duration = _num(data, "duration_s", src, "", positive=True)
    rate = _num(data, "control_rate_hz", src, "", default=RUN_DEFAULTS["control_rate_hz"], positive=True)
    if rate > 20000:
        raise _err(src, "control_rate_hz", f"at most 20000 Hz supported, got {rate:g}")

    plant = _section(data, "plant", src)
    _check_keys(plant, {"model", "mode", "substeps", "stop_on_lock_s", "startup_timeout_s",
                        "voltage_timeout_s", "real_time_factor", "realtime_priority"}, src, "plant.")
    rt_prio = _num(plant, "realtime_priority", src, "plant.", default=RUN_DEFAULTS["realtime_priority"],
                   nonneg=True, integer=True)
    if rt_prio > 99:
        raise _err(src, "plant.realtime_priority", f"expected 0 (off) .. 99, got {rt_prio}")
    rtf = _num(plant, "real_time_factor", src, "plant.", default=RUN_DEFAULTS["real_time_factor"], nonneg=True)
    startup_timeout = _num(plant, "startup_timeout_s", src, "plant.", default=RUN_DEFAULTS["startup_timeout_s"],
                           positive=True)
    voltage_timeout = _num(plant, "voltage_timeout_s", src, "plant.", default=RUN_DEFAULTS["voltage_timeout_s"],
                           positive=True)
    model = _choice(plant, "model", PLANT_MODELS, src, "plant.", RUN_DEFAULTS["model"])
    mode = _choice(plant, "mode", PLANT_MODES, src, "plant.", RUN_DEFAULTS["mode"])
    substeps = _num(plant, "substeps", src, "plant.", default=RUN_DEFAULTS["substeps"], positive=True,
                    integer=True)
    stop_on_lock = RUN_DEFAULTS["stop_on_lock_s"]
    if "stop_on_lock_s" in plant:
        stop_on_lock = (None if plant["stop_on_lock_s"] is None
                        else _num(plant, "stop_on_lock_s", src, "plant.", nonneg=True))

    speed = _section(data, "speed", src, required=True)
    prof = _choice(speed, "profile", SPEED_PROFILES, src, "speed.", None)
    if prof == "constant":
        _check_keys(speed, {"profile", "kmh"}, src, "speed.")
        sp = SpeedProfile("constant", kmh=_num(speed, "kmh", src, "speed.", nonneg=True))
    elif prof == "ramp":
        _check_keys(speed, {"profile", "from_kmh", "to_kmh", "rate_kmh_per_s", "start_s"}, src, "speed.")
        sp = SpeedProfile("ramp", from_kmh=_num(speed, "from_kmh", src, "speed.", nonneg=True),
                          to_kmh=_num(speed, "to_kmh", src, "speed.", nonneg=True),
                          rate_kmh_per_s=_num(speed, "rate_kmh_per_s", src, "speed.", positive=True),
                          start_s=_num(speed, "start_s", src, "speed.", default=0.0, nonneg=True))
    else:
        _check_keys(speed, {"profile", "points"}, src, "speed.")
        pts = speed.get("points")
        if not isinstance(pts, list) or len(pts) < 2:
            raise _err(src, "speed.points", "expected a list of at least two [t_s, kmh] pairs")
        clean = []
        for i, pt in enumerate(pts):
            if (not isinstance(pt, (list, tuple)) or len(pt) != 2
                    or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in pt)):
                raise _err(src, f"speed.points[{i}]", f"expected [t_s, kmh], got {pt!r}")
            if pt[1] < 0:
                raise _err(src, f"speed.points[{i}]", f"speed must be non-negative, got {pt[1]!r}")
            if clean and pt[0] <= clean[-1][0]:
                raise _err(src, f"speed.points[{i}]", "times must increase")
            clean.append((float(pt[0]), float(pt[1])))
        sp = SpeedProfile("table", points=tuple(clean))

    aero = _section(data, "aero", src)
    _check_keys(aero, {"cl", "cth", "publish_rate_hz"}, src, "aero.")
    cl = _num(aero, "cl", src, "aero.", default=0.0)
    cth = _num(aero, "cth", src, "aero.", default=0.0)
    aero_rate = _num(aero, "publish_rate_hz", src, "aero.", default=100.0, positive=True)

    ctl = _section(data, "controller", src)
    _check_keys(ctl, {"type", "kp", "kd", "ki", "delay_samples", "frames", "process"}, src, "controller.")
    ctype = _choice(ctl, "type", CONTROLLER_TYPES, src, "controller.", "pd")
    cprocess = _choice(ctl, "process", CONTROLLER_PROCESSES, src, "controller.", RUN_DEFAULTS["controller_process"])
    kp = _num(ctl, "kp", src, "controller.", default=1800.0)
    kd = _num(ctl, "kd", src, "controller.", default=200.0)
    ki = _num(ctl, "ki", src, "controller.", default=50.0 if ctype == "pid" else 0.0)
    if ctype == "pd" and ki != 0.0:
        raise _err(src, "controller.ki", "a pd controller has no integral gain; use type: pid")
    delay = _num(ctl, "delay_samples", src, "controller.", default=0, nonneg=True, integer=True)
    frame_gains = None
    if "frames" in ctl:
        frames = ctl["frames"]
        if not isinstance(frames, list) or len(frames) != 4:
            raise _err(src, "controller.frames",
                       f"expected a list of 4 mappings {{kp, kd, ki}} (frames 1 to 4), got {frames!r}")
        fg = []
        for j, f in enumerate(frames, start=1):
            path = f"controller.frames[{j - 1}]."
            if not isinstance(f, dict):
                raise _err(src, f"controller.frames[{j - 1}]",
                           f"expected a mapping {{kp, kd, ki}} for frame {j}, got {f!r}")
            _check_keys(f, {"kp", "kd", "ki"}, src, path)
            fki = _num(f, "ki", src, path, default=ki)
            if ctype == "pd" and fki != 0.0:
                raise _err(src, f"{path}ki", "a pd controller has no integral gain; use type: pid")
            fg.append((_num(f, "kp", src, path, default=kp), _num(f, "kd", src, path, default=kd), fki))
        frame_gains = tuple(fg)

    dist = _section(data, "disturbance", src)
    _check_keys(dist, {"frame", "dz_m"}, src, "disturbance.")
    frame = _num(dist, "frame", src, "disturbance.", default=RUN_DEFAULTS["disturbance_frame"], integer=True)
    if not 1 <= frame <= 4:
        raise _err(src, "disturbance.frame", f"expected a frame 1..4, got {dist['frame']!r}")
    dz = _num(dist, "dz_m", src, "disturbance.", default=RUN_DEFAULTS["disturbance_dz_m"])
    if abs(dz) >= 0.009:
        raise _err(src, "disturbance.dz_m", f"must be smaller than the 10 mm gap, got {dz!r} m")

    guideway_spec = None
    if "guideway" in data:
        from maglev_core.ride.guideway import GuidewayError, parse_spec
        try:
            guideway_spec = parse_spec(data["guideway"], src, "guideway.",
                                       base_dir=Path(src).parent if src != "<dict>" else None)
        except GuidewayError as exc:
            raise ScenarioError(str(exc)) from None
    record = data.get("record", False)
    if not isinstance(record, bool):
        raise _err(src, "record", f"expected true or false, got {record!r}")
    vehicle = data.get("vehicle")
    if vehicle is not None and not isinstance(vehicle, str):
        raise _err(src, "vehicle", f"expected a file name, got {vehicle!r}")
    monitor = _section(data, "monitor", src)
    _check_keys(monitor, {"enabled", "update_rate_hz", "warn_margin_kmh", "window_s"}, src, "monitor.")
    mon_enabled = monitor.get("enabled", True)
    if not isinstance(mon_enabled, bool):
        raise _err(src, "monitor.enabled", f"expected true or false, got {mon_enabled!r}")
    mon_params = {k: _num(monitor, k, src, "monitor.", positive=True)
                  for k in ("update_rate_hz", "warn_margin_kmh", "window_s") if k in monitor}
    return Scenario(duration_s=duration, control_rate_hz=rate, speed=sp, cl=cl, cth=cth,
                    aero_rate_hz=aero_rate, controller_type=ctype, kp=kp, kd=kd, ki=ki,
                    plant_model=model, plant_mode=mode, substeps=substeps,
                    stop_on_lock_s=stop_on_lock, startup_timeout_s=startup_timeout,
                    voltage_timeout_s=voltage_timeout, real_time_factor=rtf,
                    realtime_priority=rt_prio, disturbance_frame=frame, disturbance_dz_m=dz,
                    record=record, vehicle_file=vehicle, monitor_enabled=mon_enabled,
                    monitor_params=mon_params, source=src, frame_gains=frame_gains,
                    delay_samples=delay, controller_process=cprocess,
                    extra={"monitor": monitor, "name": data.get("name", Path(src).stem)},
                    guideway=guideway_spec)


def load_scenario(path) -> Scenario:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario file ({exc.strerror})") from None
    import yaml
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML ({exc})") from None
    return scenario_from_dict(data, source=str(path))
