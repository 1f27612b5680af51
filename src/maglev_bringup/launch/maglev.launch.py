"""Bring up the maglev system with ``ros2 launch maglev_bringup maglev.launch.py``.

Arguments:
  scenario                a scenario YAML (as for ``maglev run``): speed profile, load, gains,
                          plant options, monitor and ``record`` are taken from it; ""
                          (default): the parameter files below, a run until stopped
  controller              pd | pid | none (none: bring your own controller nodes); ""
                          (default): the scenario's type, else pd
  external_frames         frames left to your own controller, e.g. "2" or "2,3" (the others
                          get the law's nodes); "" (default): the scenario's, else none
  record                  true | false: start the MCAP recorder; "" (default): the
                          scenario's ``record``, else false
  bag                     the recorder's output (bag directory; default maglev_<date-time>
                          in the working directory, or OUT_DIR/recording)
  out_dir                 with a scenario: where the plant history, monitor result and
                          recorder stats go ("" = not written)
  monitor                 true | false: start the stability monitor (default true)
  namespace               ROS namespace for the whole system ("" = /maglev/...)
  params_file             plant and aero parameters without a scenario
                          (default: share/maglev_bringup/config/maglev_params.yaml)
  controller_params_file  controller gains without a scenario
                          (default: share/maglev_bringup/config/controller_pd.yaml)
  use_sim_time            nodes other than the plant follow /clock (default true)
  live                    PORT: serve the system to Foxglove on ws://127.0.0.1:PORT (the live
                          view, maglev_monitor live_view; open config/foxglove/maglev_layout.json);
                          "" (default): the scenario's ``live``, else none

With a scenario the nodes get exactly the parameters ``maglev run`` gives them
(:func:`maglev_bringup.system.node_parameters`) in the same processes: the four frame
controllers composed into the plant's process (``maglev_bringup loop``, each node with its own
section of a params file written to ``out_dir``, or a temporary folder without one) unless the
scenario says ``controller: {process: own}``; and with ``out_dir`` the same ``summary.json`` is
written when the plant has ended and the recorder closed its log
(:func:`maglev_bringup.runner.finish_summary`). The launch shuts
down when the plant process ends (its scenario finished, or it failed), like ``maglev run``.
Every node but the plant gets ``use_sim_time`` (default true): whatever it schedules on ROS time
follows the plant's ``/clock``.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from maglev_bringup.system import EXECUTABLES as _EXE


def _flag(context, name, default):
    v = LaunchConfiguration(name).perform(context).strip().lower()
    if v == "":
        return default
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("0", "false", "no", "off"):
        return False
    raise RuntimeError(f"{name}:={v!r}: expected true or false")


def _live(context):
    """``live:=PORT``: the live view's parameters, or None."""
    v = LaunchConfiguration("live").perform(context).strip()
    if v == "":
        return None
    if not v.isdigit() or not 0 <= int(v) <= 65535:
        raise RuntimeError(f"live:={v!r}: expected a TCP port 0..65535")
    return {"port": int(v)}


def _external_frames(context):
    """``external_frames:=2,3``: the frames left to the user's controller, or None (not given)."""
    v = LaunchConfiguration("external_frames").perform(context).strip()
    if v == "":
        return None
    try:
        frames = tuple(sorted({int(x) for x in v.replace(" ", "").split(",")}))
    except ValueError:
        frames = ()
    if not frames or any(not 1 <= j <= 4 for j in frames) or len(frames) == 4:
        raise RuntimeError(f"external_frames:={v!r}: expected frame numbers 1..4 (not all four: "
                           "controller:=none), e.g. 2 or 2,3")
    return frames


def _scenario_nodes(context, path, ns, sim_time):
    from dataclasses import replace
    from pathlib import Path

    from maglev_bringup.scenario import load_scenario, resolve_scenario_path
    from maglev_bringup.system import node_parameters, resolve_vehicle_file
    path = resolve_scenario_path(path)       # as given, else the installed share's
    sc = load_scenario(path)
    controller = LaunchConfiguration("controller").perform(context) or sc.controller_type
    if controller not in ("pd", "pid", "none", "external"):
        raise RuntimeError(f"controller:={controller!r}: expected pd, pid or none")
    sc = replace(sc, controller_type="external" if controller in ("none", "external") else controller,
                 record=_flag(context, "record", sc.record),
                 monitor_enabled=_flag(context, "monitor", sc.monitor_enabled))
    live = _live(context)
    if live is not None:
        sc = replace(sc, live={**(sc.live or {}), **live})
    ext = _external_frames(context)
    if ext is not None:
        sc = replace(sc, external_frames=ext)
    out = LaunchConfiguration("out_dir").perform(context)
    bag = LaunchConfiguration("bag").perform(context) or None
    summary = None
    if out:
        from maglev_bringup.run_output import prepare_output
        prepare_output(Path(out), sc.record)      # refuses, naming it, what another program wrote
        summary = _summary_writer(sc, path, Path(out))
    from maglev_bringup.system import composed_controllers, composed_loop, params_file_text
    nodes = []
    from maglev_interfaces.identity import new_run_id
    run_id = new_run_id()        # this launch's run: every node follows its messages only
    table = node_parameters(sc, resolve_vehicle_file(sc, path), Path(out) if out else None, bag, run_id)
    # the processes maglev run starts: the frame nodes in one process, by default the plant's
    table = composed_controllers(table)
    if sc.controller_process == "with_plant":
        table = composed_loop(table)
    files = Path(out) if out else None
    for name, (key, node_name, params) in table.items():
        pkg, exe = _EXE[key]
        if node_name is None:
            # several nodes in one process: a params file with a section each (by full name)
            sections = {n: {**p, **({} if n == "maglev_plant" else {"use_sim_time": sim_time})}
                        for n, p in params.items()}
            if files is None:
                import tempfile
                files = Path(tempfile.mkdtemp(prefix="maglev_launch_"))
            f = files / f"{name}.params.yaml"
            f.write_text(params_file_text(sections, ns, full_names=True))
            nodes.append(Node(package=pkg, executable=exe, namespace=ns, parameters=[str(f)],
                              output="screen", **_on_exit(name, summary)))
            continue
        extra = {} if key == "plant" else {"use_sim_time": sim_time}
        nodes.append(Node(package=pkg, executable=exe, name=node_name, namespace=ns,
                          parameters=[{**params, **extra}], output="screen", **_on_exit(name, summary),
                          **_nice(name)))
    return nodes


def _nice(name):
    """The consumers of the loop that yield to it (monitor, live view) as under ``maglev run``
    (``nice -n`` :data:`maglev_bringup.runner.CONSUMER_NICE`); every other node as is."""
    from maglev_bringup.node_env import consumer_nice
    n = consumer_nice(name)
    return {"prefix": f"nice -n {n}"} if n else {}


def _summary_writer(sc, path, out):
    """The run's summary.json with ``out_dir``, as maglev run writes it (the prediction made now,
    before the run): written when the plant has ended, and with a recorder once the recorder has
    closed its log too (the launch stops it after the plant; its counts are final only then).
    ``write(event)`` is called with each of those processes' exit."""
    import time

    from maglev_bringup import runner
    from maglev_core.model.params import load_vehicle_params
    from maglev_bringup.system import resolve_vehicle_file
    params = load_vehicle_params(resolve_vehicle_file(sc, path) or None)
    prediction = runner.run_prediction(sc, params)
    t0 = time.monotonic()
    state = {"plant": None, "waiting": {"plant", "recorder"} if sc.record else {"plant"}}

    def write(name, returncode):
        if name == "plant":
            state["plant"] = returncode
        state["waiting"].discard(name)
        if state["waiting"]:
            return None
        summary, err = runner.finish_summary(sc, params, out, prediction, time.monotonic() - t0,
                                             False, state["plant"], dict(os.environ))
        print(f"maglev launch: {out / 'summary.json'}" + (f" ({err})" if err else ""), flush=True)
        return summary
    return write


def _on_exit(name, summary=None):
    """The plant ending (scenario done, or an error) ends the launch; with an ``out_dir`` the
    plant's and the recorder's exits write summary.json (once both are in)."""
    if name not in ("plant", "recorder"):
        return {}
    if summary is None:
        return {"on_exit": [Shutdown(reason="the maglev plant ended")]} if name == "plant" else {}

    def on_exit(event, context):
        summary(name, event.returncode)
        return [Shutdown(reason="the maglev plant ended")] if name == "plant" else []
    return {"on_exit": on_exit}


def _nodes(context):
    ns = LaunchConfiguration("namespace").perform(context)
    sim_time = _flag(context, "use_sim_time", True)
    scenario = LaunchConfiguration("scenario").perform(context)
    if scenario:
        return _scenario_nodes(context, scenario, ns, sim_time)
    params = LaunchConfiguration("params_file").perform(context)
    ctl_params = LaunchConfiguration("controller_params_file").perform(context)
    controller = LaunchConfiguration("controller").perform(context) or "pd"
    if controller not in ("pd", "pid", "none"):
        raise RuntimeError(f"controller:={controller!r}: expected pd, pid or none")
    nodes = [
        Node(package="maglev_sim", executable="plant", name="maglev_plant", namespace=ns,
             parameters=[params], output="screen", **_on_exit("plant")),
        Node(package="maglev_sim", executable="aero", name="maglev_aero", namespace=ns,
             parameters=[params, {"use_sim_time": sim_time}], output="screen"),
    ]
    ext = _external_frames(context) or ()
    if controller != "none":
        for j in (j for j in range(1, 5) if j not in ext):
            nodes.append(Node(package="maglev_controller", executable=controller,
                              name=f"maglev_{controller}_frame{j}", namespace=ns,
                              parameters=[ctl_params, {"frame": j, "use_sim_time": sim_time}],
                              output="screen"))
    if _flag(context, "monitor", True):
        nodes.append(Node(package="maglev_monitor", executable="monitor", name="maglev_monitor",
                          namespace=ns, parameters=[params, {"use_sim_time": sim_time}], output="screen",
                          **_nice("monitor")))
    if _flag(context, "record", False):
        bag = LaunchConfiguration("bag").perform(context)
        nodes.append(Node(package="maglev_log", executable="recorder", name="maglev_recorder",
                          namespace=ns, parameters=[{"output": bag, "use_sim_time": sim_time} if bag
                                                    else {"use_sim_time": sim_time}], output="screen",
                          **_nice("recorder")))
    live = _live(context)
    if live is not None:
        nodes.append(Node(package="maglev_monitor", executable="live_view", name="maglev_live_view",
                          namespace=ns, parameters=[{**live, "use_sim_time": sim_time}], output="screen",
                          **_nice("live_view")))
    return nodes


def _dds_profile(share):
    """The shipped Fast DDS profile (config/fastdds.xml) for every node, as ``maglev run`` gives
    it, unless the user names a profile of their own."""
    from maglev_bringup.node_env import FASTDDS_PROFILE, FASTDDS_PROFILE_VARS
    path = os.path.join(share, "config", FASTDDS_PROFILE)
    if any(os.environ.get(v) for v in FASTDDS_PROFILE_VARS) or not os.path.isfile(path):
        return []
    return [SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", path)]


def generate_launch_description():
    share = get_package_share_directory("maglev_bringup")
    return LaunchDescription(_dds_profile(share) + [
        DeclareLaunchArgument("scenario", default_value="", description="scenario YAML (as for maglev run)"),
        DeclareLaunchArgument("controller", default_value="", description="pd | pid | none"),
        DeclareLaunchArgument("record", default_value="", description="true | false: MCAP recorder"),
        DeclareLaunchArgument("bag", default_value="", description="recorder output (bag directory)"),
        DeclareLaunchArgument("out_dir", default_value="", description="plant history, monitor result"),
        DeclareLaunchArgument("monitor", default_value="true", description="true | false"),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument("params_file",
                              default_value=os.path.join(share, "config", "maglev_params.yaml")),
        DeclareLaunchArgument("controller_params_file",
                              default_value=os.path.join(share, "config", "controller_pd.yaml")),
        DeclareLaunchArgument("use_sim_time", default_value="true"),
        DeclareLaunchArgument("live", default_value="", description="PORT: the Foxglove live view"),
        DeclareLaunchArgument("external_frames", default_value="",
                              description="frames left to your own controller, e.g. 2 or 2,3"),
        OpaqueFunction(function=_nodes),
    ])
