"""The system a scenario brings up: which nodes, from which executables, with which
ROS parameters. One table shared by ``maglev run`` (:mod:`maglev_bringup.runner`) and the
launch file (``ros2 launch maglev_bringup maglev.launch.py``). No ROS import.
"""
from __future__ import annotations

from pathlib import Path

from maglev_core.model.params import default_config_dir
from maglev_bringup.scenario import Scenario
from maglev_controller.controller_params import frame_node_name

#: Where each node lives: (package, executable).
EXECUTABLES = {
    "plant": ("maglev_sim", "plant"),
    "aero": ("maglev_sim", "aero"),
    "pd": ("maglev_controller", "pd"),
    "pid": ("maglev_controller", "pid"),
    "controllers": ("maglev_controller", "controllers"),
    "loop": ("maglev_bringup", "loop"),
    "monitor": ("maglev_monitor", "monitor"),
    "recorder": ("maglev_log", "recorder"),
    "live_view": ("maglev_monitor", "live_view"),
}
#: Fallback module entry points when no install space is found (development trees).
MODULES = {
    "plant": ("maglev_sim.plant_node", "main"),
    "aero": ("maglev_sim.aero_node", "main"),
    "pd": ("maglev_controller.controller_node", "main_pd"),
    "pid": ("maglev_controller.controller_node", "main_pid"),
    "controllers": ("maglev_controller.controller_node", "main_controllers"),
    "loop": ("maglev_bringup.loop_node", "main"),
    "monitor": ("maglev_monitor.monitor_node", "main"),
    "recorder": ("maglev_log.nodes.recorder_node", "main"),
    "live_view": ("maglev_monitor.live_view_node", "main"),
}


#: where ``maglev run`` puts the log of a scenario with ``record: true`` (a bag directory)
RECORDING_DIR = "recording"
RECORDER_STATS = "recorder_stats.json"
#: what the live view served (its stats_file), in a run's output folder
LIVE_VIEW_STATS = "live_view_stats.json"


def recording_paths(out: Path) -> tuple:
    """``(bag directory, mcap file)`` of the recording of a run in ``out``."""
    bag = out / RECORDING_DIR
    return bag, bag / f"{RECORDING_DIR}_0.mcap"


def _max_speed_kmh(sp) -> float:
    """The fastest the speed profile goes, km/h."""
    if sp.profile == "constant":
        return float(sp.kmh)
    if sp.profile == "ramp":
        return float(max(sp.from_kmh, sp.to_kmh))
    return float(max(p[1] for p in sp.points))


def node_parameters(sc: Scenario, vehicle_file: str, out: Path | None = None,
                    bag: str | None = None, run_id: str = "") -> dict:
    """The nodes of a scenario: name -> (executable key, node name, ROS parameters), the
    recorder first and the plant last. Shared by ``maglev run`` and the launch file.

    ``out``: where the plant's history, the monitor's result and the recorder's stats go
    (None: not written). ``bag``: the recorder's output (default ``out/recording``).
    ``run_id``: the run's identity, given to every node (maglev_interfaces.identity: each
    follows only this run's messages); "" lets the plant pick one and the others follow it.
    """
    nodes = {}
    files = (lambda name: str(out / name)) if out is not None else (lambda name: "")
    if sc.record:
        rec = {"output": bag or (str(recording_paths(out)[0]) if out is not None else ""),
               "stats_file": files(RECORDER_STATS)}
        if sc.n_cars > 1:
            rec["n_cars"] = sc.n_cars
        rec.update(getattr(sc, "record_params", None) or {})
        nodes["recorder"] = ("recorder", "maglev_recorder", {k: v for k, v in rec.items() if v})
    sp = sc.speed
    aero = {"profile": sp.profile, "cl": float(sc.cl), "cth": float(sc.cth),
            "publish_rate_hz": float(sc.aero_rate_hz)}
    n_cars = sc.n_cars
    if n_cars > 1:
        aero["cars_cl"] = [float(a) for a, _ in sc.cars]
        aero["cars_cth"] = [float(b) for _, b in sc.cars]
    if sp.profile == "constant":
        aero["kmh"] = float(sp.kmh)
    elif sp.profile == "ramp":
        aero.update(from_kmh=float(sp.from_kmh), to_kmh=float(sp.to_kmh),
                    rate_kmh_per_s=float(sp.rate_kmh_per_s), start_s=float(sp.start_s))
    else:
        aero["table_t_s"] = [p[0] for p in sp.points]
        aero["table_kmh"] = [p[1] for p in sp.points]
    if getattr(sc, "events", ()):
        from maglev_core.model.events import events_to_json
        aero["events_json"] = events_to_json(sc.events)
    nodes["aero"] = ("aero", "maglev_aero", aero)
    delay = int(getattr(sc, "delay_samples", 0) or 0)
    frame_gains = getattr(sc, "frame_gains", None)
    if sc.controller_type != "external":
        # the lone car: controller1..4 (maglev_{law}_frame{j}); a train: controller{i}_{j}
        # (maglev_{law}_car{i}_frame{j}), the same gains on every car
        external = getattr(sc, "external_frames", ())
        for i in ([0] if n_cars == 1 else range(1, n_cars + 1)):
            for j in range(1, 5):
                if j in external:
                    continue            # left to the user's own controller
                kp, kd, ki = (sc.kp, sc.kd, sc.ki) if not frame_gains else tuple(frame_gains[j - 1])[:3]
                p = {"frame": j, "kp": float(kp), "kd": float(kd)}
                if i:
                    p.update(car=i, n_cars=n_cars)
                if sc.controller_type == "pid":
                    p["ki"] = float(ki)
                if any(e.known for e in getattr(sc, "events", ())):
                    p["known_events"] = True
                if getattr(sc, "faults", ()):
                    from maglev_core.faults import faults_to_json
                    p["faults_json"] = faults_to_json(sc.faults)
                nodes[f"controller{j}" if not i else f"controller{i}_{j}"] = (
                    sc.controller_type, frame_node_name(sc.controller_type, j, i), p)
    plant = {"model": sc.plant_model, "mode": sc.plant_mode,
             "control_rate_hz": float(sc.control_rate_hz), "duration_s": float(sc.duration_s),
             "substeps": int(sc.substeps), "disturbance_frame": int(sc.disturbance_frame),
             "disturbance_dz_m": float(sc.disturbance_dz_m),
             "stop_on_lock_s": -1.0 if sc.stop_on_lock_s is None else float(sc.stop_on_lock_s),
             "history_file": files("plant_history.npz"), "vehicle_file": vehicle_file,
             "startup_timeout_s": float(sc.startup_timeout_s),
             "voltage_timeout_s": float(sc.voltage_timeout_s),
             "real_time_factor": float(sc.real_time_factor), "delay_samples": delay}
    if n_cars > 1:
        plant.update(n_cars=n_cars, disturbance_car=int(sc.disturbance_car))
    if getattr(sc, "events", ()):
        plant["aero_events"] = True
    if getattr(sc, "faults", ()):
        from maglev_core.faults import faults_to_json
        plant["faults_json"] = faults_to_json(sc.faults)
    plant.update(getattr(sc, "history_params", None) or {})
    if getattr(sc, "guideway", None) is not None:
        from maglev_core.ride import guideway
        plant["guideway_json"] = guideway.spec_to_json(sc.guideway)
        plant["guideway_max_speed_mps"] = _max_speed_kmh(sp) / 3.6
        plant["guideway_duration_s"] = float(sc.duration_s)
    # lossless by design: the plant starts once the recorder and the monitor (named
    # participants) are on the graph and matched, and runs at most ack_window_steps ahead of
    # them (their /maglev/progress acknowledgements). The control rate, delay and vehicle file
    # are the plant's alone: the other nodes learn them from its /maglev/loop declaration.
    ack_from = (["maglev_recorder"] if sc.record else []) + (["maglev_monitor"] if sc.monitor_enabled else [])
    if ack_from:
        plant["ack_from"] = ack_from
    if sc.monitor_enabled:
        mon = {"result_file": files("monitor_result.json"), **sc.monitor_params}
        if getattr(sc, "faults", ()):
            from maglev_core.faults import faults_to_json
            mon["faults_json"] = faults_to_json(sc.faults)
        if sc.n_cars > 1:
            mon["n_cars"] = sc.n_cars
        nodes["monitor"] = ("monitor", "maglev_monitor", mon)
    if getattr(sc, "live", None) is not None:
        live = {**sc.live, "stats_file": files(LIVE_VIEW_STATS)}
        if sc.n_cars > 1:
            live["n_cars"] = sc.n_cars
        nodes["live_view"] = ("live_view", "maglev_live_view", {k: v for k, v in live.items() if v != ""})
    nodes["plant"] = ("plant", "maglev_plant", plant)
    if run_id:
        for _, _, params in nodes.values():
            params["run_id"] = run_id
    # every node but the plant (which makes /clock) keeps ROS time on the run's sim time: what it
    # schedules on ROS time follows /clock (maglev_interfaces.ros_node.SimClock: from the gaps
    # stamps, no /clock callback per step)
    for name, (_, _, params) in nodes.items():
        if name != "plant":
            params["use_sim_time"] = True
    return nodes


def params_file_text(sections: dict, namespace: str = "", full_names: bool = False) -> str:
    """A ROS params file (YAML): one ``ros__parameters`` section per node of ``sections`` (node
    name -> parameters), keyed by the node's name, or with ``full_names`` by its fully qualified
    name in ``namespace``. What ``maglev run`` and the launch file give a process of nodes."""
    import yaml
    ns = namespace.strip("/")
    prefix = f"/{ns}/" if ns else ("/" if full_names else "")
    return yaml.safe_dump({f"{prefix}{n}": {"ros__parameters": p} for n, p in sections.items()},
                          sort_keys=False)


def composed_controllers(nodes: dict) -> dict:
    """``maglev run``'s process table: the four controller nodes of ``nodes`` (from
    :func:`node_parameters`) hosted by one ``controllers`` process (one wake-up per step instead
    of four; still four nodes ``maglev_{law}_frame1..4``), keyed ``controllers`` with
    ``(key, None, {node name: parameters})``; the other entries unchanged, in order."""
    ctl = {n: v for n, v in nodes.items() if n.startswith("controller")}
    if not ctl:
        return dict(nodes)
    law = next(iter(ctl.values()))[0]
    out = {}
    for name, v in nodes.items():
        if name in ctl:
            if "controllers" not in out:
                n_cars = max(p.get("car", 0) for _, _, p in ctl.values()) or 1
                frames = sorted({p["frame"] for _, _, p in ctl.values()})
                sections = {"maglev_controllers": {"law": law, **({"n_cars": n_cars} if n_cars > 1 else {}),
                                                   **({"frames": frames} if frames != [1, 2, 3, 4] else {})}}
                sections.update({node_name: params for _, node_name, params in ctl.values()})
                out["controllers"] = ("controllers", None, sections)
            continue
        out[name] = v
    return out


def composed_loop(nodes: dict) -> dict:
    """``maglev run``'s process table with ``controller.process: with_plant``: the plant and the
    composed controllers of ``nodes`` (from :func:`composed_controllers`) hosted by one ``loop``
    process (``maglev_bringup loop``), keyed ``plant`` (the process whose end ends the run), with
    ``(key, None, {node name: parameters})``; the other entries unchanged, in order."""
    if "controllers" not in nodes or "plant" not in nodes:
        return dict(nodes)
    _, _, sections = nodes["controllers"]
    _, plant_name, plant = nodes["plant"]
    out = {n: v for n, v in nodes.items() if n not in ("controllers", "plant")}
    out["plant"] = ("loop", None, {plant_name: plant, **sections})
    return out


def resolve_vehicle_file(sc: Scenario, scenario_path) -> str:
    """The scenario's vehicle file as an absolute path ("" = the default)."""
    if not sc.vehicle_file:
        return ""
    vf = Path(sc.vehicle_file)
    if not vf.is_absolute():
        cand = Path(scenario_path).parent / vf
        vf = cand if cand.is_file() else default_config_dir() / vf
    return str(vf.resolve())


