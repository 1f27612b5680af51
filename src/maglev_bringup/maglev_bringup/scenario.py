"""Scenario files for ``maglev run``: schema, defaults and validation.

Example (all keys; see config/scenarios/ and the README)::

    duration_s: 30.0
    control_rate_hz: 1000
    vehicle: vehicle_tr08.yaml        # optional: parameter file (relative to config/)
    plant: {model: nonlinear, mode: lockstep, substeps: 1, stop_on_lock_s: 0.5,
            history_max_duration_s: 3600}      # optional: rotate the history (and record: below)
    speed: {profile: ramp, from_kmh: 400, to_kmh: 560, rate_kmh_per_s: 8}
    aero: {cl: 0.6, cth: 0.0, publish_rate_hz: 100,
           events: [{preset: passing_train, t0: 1.0}]}   # optional: unsteady events (docs/events.md)
    controller: {type: pd, kp: 1800, kd: 200, ki: 0, delay_samples: 0,
                 external_frames: [],         # optional: frames left to your own controller
                 frames: [{kp: 1800, kd: 200}, {kp: 1800, kd: 200}, {kp: 1400, kd: 160},
                          {kp: 1400, kd: 160}]}       # optional: per-frame gains
    disturbance: {frame: 1, dz_m: 1.0e-4}
    guideway: {spectrum: german_low, band_m: [1, 200], seed: 1}   # optional (docs/guideway.md)
    record: false             # or {max_bag_size_bytes: 1.0e9, max_bag_duration_s: 600}: a split bag
    live: {port: 8765}        # optional: serve the run to Foxglove (maglev_monitor live_view)
    faults: [{t_s: 2.0, type: magnet_out, target: f1m4},      # optional (docs/faults.md)
             {t_s: 4.0, type: sensor_bias, target: f2m1, bias_m: 5.0e-4}]
    train: {cars: [{cl: 0.6, cth: 1.0}, {cl: 0.1, cth: 0.035}, {cl: 0.35, cth: 0.78}],
            disturbance_car: 1}   # optional: a train (or {file: train_tr08_3car.yaml}); docs/train.md

Every error names the file and the key (``speed.rate_kmh_per_s``) and says
what was expected.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from maglev_core.files import read_text
from maglev_core.errors import ScenarioError  # noqa: F401 (raised here; importable from here)
from maglev_core.speed import SPEED_PROFILES, SpeedProfile, speed_profile
from maglev_interfaces.parameters import Param, ParameterTable
from maglev_controller.controller_params import CONTROLLER, LAWS, table_for
from maglev_log.nodes.recorder_params import RECORDER
from maglev_monitor.live_view_params import LIVE_VIEW
from maglev_monitor.monitor_params import MONITOR
from maglev_sim.aero_params import AERO
from maglev_sim.plant_params import PLANT

#: the controller types of a scenario: the laws of the frame nodes, or your own (external)
CONTROLLER_TYPES = LAWS + ("external",)
#: ``controller.process``: where ``maglev run`` hosts the four frame nodes of a pd/pid
#: controller. ``with_plant``: in the plant's process (``maglev_bringup loop``, ROS 2
#: composition: the step's gaps and voltages pass in one thread, no wake-up of another
#: process per step); ``own``: in a process of their own (``maglev_controller controllers``).
#: The topics, node names and parameters are the same either way.
CONTROLLER_PROCESSES = ("with_plant", "own")

#: the options of ``maglev run`` itself (not of a node): one table like the nodes'
RUNNER = ParameterTable("maglev run", [
    Param("realtime_priority", "integer", 0, "SCHED_FIFO priority of the node processes (needs "
          "CAP_SYS_NICE); 0 = normal scheduling", range=(0, 99)),
    Param("controller_process", "string", "with_plant", "where the four frame nodes run",
          choices=CONTROLLER_PROCESSES),
], summary="the options of a run that are no node's parameters")

#: scenario key -> (table, parameter) for every scenario value a node or the runner takes
SCENARIO_PARAMETERS = {
    "control_rate_hz": (PLANT, "control_rate_hz"), "duration_s": (PLANT, "duration_s"),
    "plant.model": (PLANT, "model"), "plant.mode": (PLANT, "mode"),
    "plant.substeps": (PLANT, "substeps"), "plant.stop_on_lock_s": (PLANT, "stop_on_lock_s"),
    "plant.startup_timeout_s": (PLANT, "startup_timeout_s"),
    "plant.voltage_timeout_s": (PLANT, "voltage_timeout_s"),
    "plant.real_time_factor": (PLANT, "real_time_factor"),
    "plant.realtime_priority": (RUNNER, "realtime_priority"),
    "disturbance.frame": (PLANT, "disturbance_frame"), "disturbance.dz_m": (PLANT, "disturbance_dz_m"),
    "speed.kmh": (AERO, "kmh"), "speed.from_kmh": (AERO, "from_kmh"), "speed.to_kmh": (AERO, "to_kmh"),
    "speed.rate_kmh_per_s": (AERO, "rate_kmh_per_s"), "speed.start_s": (AERO, "start_s"),
    "aero.cl": (AERO, "cl"), "aero.cth": (AERO, "cth"), "aero.publish_rate_hz": (AERO, "publish_rate_hz"),
    "controller.kp": (CONTROLLER, "kp"), "controller.kd": (CONTROLLER, "kd"),
    "controller.ki": (CONTROLLER, "ki"), "controller.delay_samples": (PLANT, "delay_samples"),
    "controller.process": (RUNNER, "controller_process"),
    "monitor.update_rate_hz": (MONITOR, "update_rate_hz"),
    "monitor.warn_margin_kmh": (MONITOR, "warn_margin_kmh"), "monitor.window_s": (MONITOR, "window_s"),
    "monitor.fault_detection": (MONITOR, "fault_detection"),
    "live.port": (LIVE_VIEW, "port"), "live.host": (LIVE_VIEW, "host"),
    "live.viewer_backlog": (LIVE_VIEW, "viewer_backlog"),
    "record.max_bag_size_bytes": (RECORDER, "max_bag_size_bytes"),
    "plant.history_max_bytes": (PLANT, "history_max_bytes"),
    "plant.history_max_duration_s": (PLANT, "history_max_duration_s"),
    "record.max_bag_duration_s": (RECORDER, "max_bag_duration_s"),
}
_REQUIRED = object()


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
    #: a train's cars ((C_L, C_theta), car 1 first), None: the lone car (cl, cth)
    cars: tuple | None = None
    #: the car of the initial disturbance (a train)
    disturbance_car: int = 1
    #: ``aero.events``: unsteady aerodynamic events (maglev_core.model.events.AeroEvent)
    events: tuple = ()
    #: ``controller.external_frames``: frames left to a controller of your own (no node started)
    external_frames: tuple = ()
    #: ``live``: the live view's parameters (port, host, viewer_backlog); None: no live view
    live: dict | None = field(default=None, compare=False)
    #: ``faults``: what the plant breaks at stated sim times (maglev_core.faults.Fault)
    faults: tuple = ()
    #: ``record: {max_bag_size_bytes, max_bag_duration_s}``: the recorder's split of the bag
    record_params: dict = field(default_factory=dict, compare=False)
    #: ``plant: {history_max_bytes, history_max_duration_s}``: the history's rotation
    history_params: dict = field(default_factory=dict, compare=False)

    @property
    def n_cars(self) -> int:
        return 1 if self.cars is None else len(self.cars)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def steps(self) -> int:
        return int(round(self.duration_s * self.control_rate_hz))

    @property
    def gains(self):
        """The loop's gains for the model core: a ``Gains`` (uniform) or a ``LoopGains``."""
        from maglev_core.model import Gains, LoopGains, simplify_gains
        if self.frame_gains is None:
            return Gains(self.kp, self.kd, self.ki)
        return simplify_gains(LoopGains.per_frame([Gains(*g) for g in self.frame_gains]))


def _err(src, key, msg):
    return ScenarioError(f"{src}: {key}: {msg}")


def _param(d, key, src, path, default=None):
    """The value of scenario key ``path + key`` checked by the node parameter it sets
    (SCENARIO_PARAMETERS): its table's type, range and default. ``default``: _REQUIRED, or a
    default other than the table's (None: the table's)."""
    table, name = SCENARIO_PARAMETERS[path + key]
    p = table[name]
    if key not in d:
        if default is _REQUIRED:
            raise _err(src, f"{path}{key}", "missing (required)")
        return p.default if default is None else default
    v, why = p.problem(d[key])
    if why:
        raise _err(src, f"{path}{key}", why)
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
            "disturbance", "record", "monitor", "name", "description", "guideway", "train", "live",
            "faults"}


def scenario_from_dict(data, source: str = "<dict>") -> Scenario:
    src = source
    if not isinstance(data, dict):
        raise ScenarioError(f"{src}: expected a mapping at the top level, got {type(data).__name__}")
    _check_keys(data, TOP_KEYS, src, "")
    d = data.get("duration_s")
    if isinstance(d, (int, float)) and not isinstance(d, bool) and d <= 0:
        raise _err(src, "duration_s", f"must be positive, got {d!r}")      # a run has a length
    duration = _param(data, "duration_s", src, "", default=_REQUIRED)
    rate = _param(data, "control_rate_hz", src, "")

    plant = _section(data, "plant", src)
    _check_keys(plant, {"model", "mode", "substeps", "stop_on_lock_s", "startup_timeout_s",
                        "voltage_timeout_s", "real_time_factor", "realtime_priority",
                        "history_max_bytes", "history_max_duration_s"}, src, "plant.")
    # the history's rotation (plant parameters of the same names)
    history_params = {k: _param(plant, k, src, "plant.") for k in ("history_max_bytes", "history_max_duration_s")
                      if k in plant}
    rt_prio = _param(plant, "realtime_priority", src, "plant.")
    rtf = _param(plant, "real_time_factor", src, "plant.")
    startup_timeout = _param(plant, "startup_timeout_s", src, "plant.")
    voltage_timeout = _param(plant, "voltage_timeout_s", src, "plant.")
    model = _choice(plant, "model", PLANT["model"].choices, src, "plant.", PLANT.default("model"))
    mode = _choice(plant, "mode", PLANT["mode"].choices, src, "plant.", PLANT.default("mode"))
    substeps = _param(plant, "substeps", src, "plant.")
    stop_on_lock = PLANT.default("stop_on_lock_s")
    if "stop_on_lock_s" in plant:        # null: never stop on a lock (the node's < 0)
        stop_on_lock = None if plant["stop_on_lock_s"] is None else _param(plant, "stop_on_lock_s", src, "plant.")
        if stop_on_lock is not None and stop_on_lock < 0:
            raise _err(src, "plant.stop_on_lock_s", f"must be non-negative (null: never), got {stop_on_lock!r}")

    speed = _section(data, "speed", src, required=True)
    prof = _choice(speed, "profile", SPEED_PROFILES, src, "speed.", None)
    keys = {"constant": {"kmh"}, "ramp": {"from_kmh", "to_kmh", "rate_kmh_per_s", "start_s"},
            "table": {"points"}}[prof]
    _check_keys(speed, {"profile"} | keys, src, "speed.")
    required = {"kmh", "from_kmh", "to_kmh", "rate_kmh_per_s"}
    values = {k: _param(speed, k, src, "speed.", default=_REQUIRED if k in required else None)
              for k in keys if k != "points"}
    sp = speed_profile(prof, points=speed.get("points") or (), where=f"{src}: speed", **values)

    aero = _section(data, "aero", src)
    _check_keys(aero, {"cl", "cth", "publish_rate_hz", "events"}, src, "aero.")
    cl = _param(aero, "cl", src, "aero.")
    cth = _param(aero, "cth", src, "aero.")
    aero_rate = _param(aero, "publish_rate_hz", src, "aero.")
    events = _events(aero, src)

    ctl = _section(data, "controller", src)
    _check_keys(ctl, {"type", "kp", "kd", "ki", "delay_samples", "frames", "process", "external_frames"},
                src, "controller.")
    ctype = _choice(ctl, "type", CONTROLLER_TYPES, src, "controller.", "pd")
    cprocess = _choice(ctl, "process", CONTROLLER_PROCESSES, src, "controller.",
                       RUNNER.default("controller_process"))
    kp = _param(ctl, "kp", src, "controller.")
    kd = _param(ctl, "kd", src, "controller.")
    integral = ctype != "external" and "ki" in table_for(ctype)
    ki = _param(ctl, "ki", src, "controller.", default=None if integral else 0.0)
    if ctype != "external" and not integral and ki != 0.0:
        raise _err(src, "controller.ki", f"a {ctype} controller has no integral gain; use type: pid")
    delay = _param(ctl, "delay_samples", src, "controller.")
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
            g = {}
            for k, dflt in (("kp", kp), ("kd", kd), ("ki", ki)):
                v, why = CONTROLLER[k].problem(f.get(k, dflt))
                if why:
                    raise _err(src, f"{path}{k}", why)
                g[k] = v
            if ctype != "external" and not integral and g["ki"] != 0.0:
                raise _err(src, f"{path}ki", f"a {ctype} controller has no integral gain; use type: pid")
            fg.append((g["kp"], g["kd"], g["ki"]))
        frame_gains = tuple(fg)

    external_frames = _external_frames(ctl, src)
    if external_frames and ctype == "external":
        raise _err(src, "controller.external_frames", "type external leaves every frame to you already")

    dist = _section(data, "disturbance", src)
    _check_keys(dist, {"frame", "dz_m"}, src, "disturbance.")
    frame = _param(dist, "frame", src, "disturbance.")
    dz = _param(dist, "dz_m", src, "disturbance.")

    guideway_spec = None
    if "guideway" in data:
        from maglev_core.ride.guideway import GuidewayError, parse_spec
        try:
            guideway_spec = parse_spec(data["guideway"], src, "guideway.",
                                       base_dir=Path(src).parent if src != "<dict>" else None)
        except GuidewayError as exc:
            raise ScenarioError(str(exc)) from None
    record = data.get("record", False)
    record_params = {}
    if isinstance(record, dict):
        # record: {max_bag_size_bytes, max_bag_duration_s}: recorded, the bag split as the recorder does
        _check_keys(record, {"max_bag_size_bytes", "max_bag_duration_s"}, src, "record.")
        record_params = {k: _param(record, k, src, "record.") for k in record}
        record = True
    if not isinstance(record, bool):
        raise _err(src, "record", f"expected true, false or a mapping {{max_bag_size_bytes, "
                   f"max_bag_duration_s}}, got {record!r}")
    vehicle = data.get("vehicle")
    if vehicle is not None and not isinstance(vehicle, str):
        raise _err(src, "vehicle", f"expected a file name, got {vehicle!r}")
    monitor = _section(data, "monitor", src)
    _check_keys(monitor, {"enabled", "update_rate_hz", "warn_margin_kmh", "window_s", "fault_detection"},
                src, "monitor.")
    mon_enabled = monitor.get("enabled", True)
    if not isinstance(mon_enabled, bool):
        raise _err(src, "monitor.enabled", f"expected true or false, got {mon_enabled!r}")
    mon_params = {k: _param(monitor, k, src, "monitor.")
                  for k in ("update_rate_hz", "warn_margin_kmh", "window_s", "fault_detection") if k in monitor}
    live = None
    if "live" in data:
        sec = _section(data, "live", src)
        _check_keys(sec, {"port", "host", "viewer_backlog"}, src, "live.")
        live = {k: _param(sec, k, src, "live.") for k in ("port", "host", "viewer_backlog") if k in sec}
    cars, dist_car = _train(data, src, aero, plant, guideway_spec)
    n_cars = 1 if cars is None else len(cars)
    if events:       # as the aero node takes them (its events_json), with the run's cars
        from maglev_core.errors import EventError
        from maglev_core.model.events import events_from_json, events_to_json
        try:
            events_from_json(events_to_json(events), n_cars, where="aero.events")
        except EventError as exc:
            raise ScenarioError(f"{src}: {exc}") from None
    return Scenario(duration_s=duration, control_rate_hz=rate, speed=sp, cl=cl, cth=cth,
                    aero_rate_hz=aero_rate, controller_type=ctype, kp=kp, kd=kd, ki=ki,
                    plant_model=model, plant_mode=mode, substeps=substeps,
                    stop_on_lock_s=stop_on_lock, startup_timeout_s=startup_timeout,
                    voltage_timeout_s=voltage_timeout, real_time_factor=rtf, history_params=history_params,
                    realtime_priority=rt_prio, disturbance_frame=frame, disturbance_dz_m=dz,
                    record=record, record_params=record_params, vehicle_file=vehicle, monitor_enabled=mon_enabled,
                    monitor_params=mon_params, source=src, frame_gains=frame_gains,
                    delay_samples=delay, controller_process=cprocess,
                    extra={"monitor": monitor, "name": data.get("name", Path(src).stem)},
                    guideway=guideway_spec, cars=cars, disturbance_car=dist_car, events=events,
                    faults=_faults(data, src, cars, plant),
                    live=live, external_frames=external_frames)


def _external_frames(ctl, src) -> tuple:
    """``controller.external_frames``: the frames (1..4) left to a controller of your own: no
    node of the scenario's law is started for them (every car's, of a train)."""
    v = ctl.get("external_frames", [])
    if not isinstance(v, list) or any(isinstance(j, bool) or not isinstance(j, int)
                                      or not 1 <= j <= 4 for j in v) or len(set(v)) != len(v):
        raise _err(src, "controller.external_frames",
                   f"expected a list of distinct frame numbers 1..4, got {v!r}")
    if len(v) == 4:
        raise _err(src, "controller.external_frames", "all four frames: use type: external")
    return tuple(sorted(v))


def _events(aero, src) -> tuple:
    """``aero.events``: the unsteady events (maglev_core.model.events), checked as the aero node
    takes them (its ``events_json``)."""
    if "events" not in aero:
        return ()
    from maglev_core.errors import EventError
    from maglev_core.model.events import event_from_dict
    raw = aero["events"]
    if not isinstance(raw, list) or not raw:
        raise _err(src, "aero.events", f"expected a non-empty list of events, got {raw!r}")
    try:
        return tuple(event_from_dict(d, f"aero.events[{i}]") for i, d in enumerate(raw))
    except EventError as exc:
        raise ScenarioError(f"{src}: {exc}") from None


def _faults(data, src, cars, plant) -> tuple:
    """``faults``: checked as the plant takes them (its ``faults_json``); the lone car's nonlinear
    plant in lock-step."""
    if "faults" not in data:
        return ()
    from maglev_core.faults import FaultError, faults_from_list
    raw = data["faults"]
    if not isinstance(raw, list) or not raw:
        raise _err(src, "faults", f"expected a non-empty list of faults, got {raw!r}")
    try:
        faults = faults_from_list(raw)
    except FaultError as exc:
        raise ScenarioError(f"{src}: {exc}") from None
    if cars is not None:
        raise _err(src, "faults", "faults act on the lone car (not with train)")
    for key, want in (("model", "nonlinear"), ("mode", "lockstep")):
        if plant.get(key, want) != want:
            raise _err(src, f"plant.{key}", f"faults act in the {want} plant's {key}"
                       if key == "model" else "faults act in lock-step")
    return faults


def _train(data, src, aero, plant, guideway_spec):
    """The ``train`` section: ``(cars, disturbance_car)``, or ``(None, 1)`` for the lone car.
    ``cars: [{cl, cth}, ...]`` or ``file:`` a train file (maglev_core.model.train.cars_from_file,
    relative to the scenario or config/); the couplers are the vehicle file's ``train`` section."""
    if "train" not in data:
        return None, 1
    from maglev_core.errors import MaglevError
    from maglev_core.model.params import default_config_dir
    from maglev_core.model.train import cars_from_file
    t = _section(data, "train", src)
    _check_keys(t, {"cars", "file", "disturbance_car"}, src, "train.")
    if ("cars" in t) == ("file" in t):
        raise _err(src, "train", "give either cars: [{cl, cth}, ...] or file: (a train file), not both or neither")
    if "file" in t:
        f = t["file"]
        if not isinstance(f, str):
            raise _err(src, "train.file", f"expected a file name, got {f!r}")
        path = Path(f) if Path(f).is_absolute() else Path(src).parent / f
        if not path.is_file():
            path = default_config_dir() / f
        try:
            cars, k, c = cars_from_file(path)
        except MaglevError as exc:
            raise _err(src, "train.file", str(exc)) from None
        if k is not None or c is not None:
            raise _err(src, "train.file", f"{path} sets coupler_stiffness/coupler_damping; a run takes the "
                       "couplers from the vehicle file's train section (scenario key vehicle)")
    else:
        raw = t["cars"]
        if not isinstance(raw, list) or not raw:
            raise _err(src, "train.cars", f"expected a non-empty list of {{cl, cth}}, got {raw!r}")
        cars = []
        for i, c in enumerate(raw):
            if not isinstance(c, dict):
                raise _err(src, f"train.cars[{i}]", f"expected a mapping {{cl, cth}}, got {c!r}")
            _check_keys(c, {"cl", "cth"}, src, f"train.cars[{i}].")
            cars.append((_coef(c, "cl", src, i), _coef(c, "cth", src, i)))
    n = len(cars)
    if not 2 <= n <= PLANT["n_cars"].range[1]:
        raise _err(src, "train.cars", f"a train has 2..{PLANT['n_cars'].range[1]} cars, got {n} "
                   "(one car: leave train out and use aero.cl, aero.cth)")
    dist_car = t.get("disturbance_car", PLANT.default("disturbance_car"))
    if isinstance(dist_car, bool) or not isinstance(dist_car, int) or not 1 <= dist_car <= n:
        raise _err(src, "train.disturbance_car", f"expected a car 1..{n}, got {dist_car!r}")
    conflicts = [k for k in ("cl", "cth") if k in aero]
    if conflicts:
        raise _err(src, "aero." + conflicts[0], "a train's coefficients are its cars' (train.cars); "
                   "leave aero.cl and aero.cth out")
    for key, value, want in (("plant.model", plant.get("model", "nonlinear"), "nonlinear"),
                             ("plant.mode", plant.get("mode", "lockstep"), "lockstep")):
        if value != want:
            raise _err(src, key, f"a train runs {want} (got {value!r})")
    if guideway_spec is not None:
        raise _err(src, "guideway", "a train runs on a flat guideway (no guideway section)")
    return tuple(cars), dist_car


def _coef(c, key, src, i):
    """Car i's coefficient ``key`` (cl, cth), checked as the aero node's parameter of that name."""
    if key not in c:
        raise _err(src, f"train.cars[{i}].{key}", "missing (required)")
    v, why = AERO[key].problem(c[key])
    if why:
        raise _err(src, f"train.cars[{i}].{key}", why)
    return v


def resolve_scenario_path(path) -> Path:
    """The scenario file a user names (``maglev run FILE``, ``ros2 launch ... scenario:=FILE``):
    the path as given when it exists (relative to the current directory); else a shipped one: a
    relative path against the folder that holds the shipped ``config/`` (the installed share of
    maglev_bringup: ``config/scenarios/quick_const.yaml`` from any directory), or a bare name
    (``quick_const`` or ``quick_const.yaml``) in the shipped ``config/scenarios/``. A name found
    nowhere is left as given, for the reader to name."""
    from maglev_core.model.params import default_config_dir
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    config = default_config_dir()
    cands = [config.parent / p]
    if len(p.parts) == 1:
        name = p.name if p.suffix in (".yaml", ".yml") else p.name + ".yaml"
        cands.append(config / "scenarios" / name)
    for c in cands:
        if c.is_file():
            return c
    return p


def load_scenario(path) -> Scenario:
    path = resolve_scenario_path(path)
    text = read_text(path, "scenario file", ScenarioError)
    from maglev_core.files import load_yaml
    data = load_yaml(text, path, "scenario file", ScenarioError)
    return scenario_from_dict(data, source=str(path))
