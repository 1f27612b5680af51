"""The launch file's arguments: scenario, controller (pd|pid|none), record, namespace.

`launch` and `launch_ros` are not installable here (no PyPI wheels for Jazzy), so they
are replaced by minimal stand-ins that record what the launch file asks for; the launch
file's own logic (argument handling, which nodes with which parameters) runs for real,
and every node it names must be an installed executable.
"""
import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

LAUNCH_FILE = Path(__file__).resolve().parent.parent / "src" / "maglev_bringup" / "launch" / "maglev.launch.py"


class _Config:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context.args[self.name]


class _Context:
    def __init__(self, args):
        self.args = args


@pytest.fixture()
def launch_module(monkeypatch):
    launch = types.ModuleType("launch")
    launch.LaunchDescription = lambda entities: list(entities)
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = lambda name, default_value="", description="": ("arg", name, default_value)
    actions.OpaqueFunction = lambda function: ("fn", function)
    actions.Shutdown = lambda reason="": ("shutdown", reason)
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = _Config
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = lambda **kw: kw
    for name, mod in {"launch": launch, "launch.actions": actions, "launch.substitutions": subs,
                      "launch_ros": launch_ros, "launch_ros.actions": ros_actions}.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("maglev_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _nodes(mod, **overrides):
    desc = mod.generate_launch_description()
    args = {e[1]: e[2] for e in desc if e[0] == "arg"}
    assert set(overrides) <= set(args), set(overrides) - set(args)
    args.update(overrides)
    fn = next(e[1] for e in desc if e[0] == "fn")
    return fn(_Context(args))


def _entry_points(repo_root):
    import re
    eps = {}
    for pkg in ("maglev_sim", "maglev_controller", "maglev_monitor", "maglev_log"):
        text = (repo_root / "src" / pkg / "setup.py").read_text()
        eps[pkg] = set(re.findall(r"'(\w+) = ", text))
    return eps


def test_arguments_declared(launch_module):
    names = {e[1] for e in launch_module.generate_launch_description() if e[0] == "arg"}
    assert {"scenario", "controller", "record", "namespace"} <= names


def test_scenario_with_record_and_namespace(launch_module, repo_root, tmp_path):
    sc = repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml"
    nodes = _nodes(launch_module, scenario=str(sc), record="true", namespace="veh1",
                   bag=str(tmp_path / "bag"), out_dir=str(tmp_path / "out"))
    by_name = {n["name"]: n for n in nodes}
    assert set(by_name) == {"maglev_recorder", "maglev_aero", "maglev_pd_frame1", "maglev_pd_frame2",
                            "maglev_pd_frame3", "maglev_pd_frame4", "maglev_monitor", "maglev_plant"}
    assert all(n["namespace"] == "veh1" for n in nodes)
    eps = _entry_points(repo_root)
    assert all(n["executable"] in eps[n["package"]] for n in nodes)
    rec = by_name["maglev_recorder"]["parameters"][0]
    assert rec["output"] == str(tmp_path / "bag")
    plant = by_name["maglev_plant"]["parameters"][0]
    scenario = yaml.safe_load(sc.read_text())
    assert plant["duration_s"] == scenario["duration_s"] and plant["model"] == "nonlinear"
    # the participants the plant waits for, by name; the loop's facts are the plant's alone
    assert plant["ack_from"] == ["maglev_recorder", "maglev_monitor"]
    assert all("control_rate_hz" not in n["parameters"][0] and "vehicle_file" not in n["parameters"][0]
               for name, n in by_name.items() if name != "maglev_plant")
    assert plant["history_file"] == str(tmp_path / "out" / "plant_history.npz")
    aero = by_name["maglev_aero"]["parameters"][0]
    assert (aero["profile"], aero["from_kmh"], aero["to_kmh"], aero["cl"]) == ("ramp", 380.0, 520.0, 0.6)
    assert by_name["maglev_pd_frame3"]["parameters"][0]["frame"] == 3
    assert by_name["maglev_pd_frame3"]["parameters"][0]["kp"] == 1800.0
    # the launch ends when the plant ends its scenario (and only then)
    assert by_name["maglev_plant"]["on_exit"] == [("shutdown", "the maglev plant ended")]
    assert all("on_exit" not in n for name, n in by_name.items() if name != "maglev_plant")
    # lossless recording: the plant waits for the recorder's and the monitor's acknowledgements
    assert plant["ack_from"] == ["maglev_recorder", "maglev_monitor"]


def test_the_train_scenario_launches_every_cars_nodes(launch_module, repo_root):
    """ros2 launch of config/scenarios/train3_ramp.yaml: one plant of 3 cars, 12 frame controllers
    maglev_pd_car{i}_frame{j} (each its own process, with car, frame and n_cars), aero with every
    car's coefficients, the monitor and the recorder of 3 cars."""
    sc = repo_root / "config" / "scenarios" / "train3_ramp.yaml"
    by_name = {n["name"]: n for n in _nodes(launch_module, scenario=str(sc))}
    ctl = {k: v for k, v in by_name.items() if k.startswith("maglev_pd_")}
    assert set(ctl) == {f"maglev_pd_car{i}_frame{j}" for i in (1, 2, 3) for j in (1, 2, 3, 4)}
    p = ctl["maglev_pd_car2_frame3"]["parameters"][0]
    assert (p["car"], p["frame"], p["n_cars"]) == (2, 3, 3) and p["kp"] == 1800.0
    assert by_name["maglev_plant"]["parameters"][0]["n_cars"] == 3
    assert by_name["maglev_aero"]["parameters"][0]["cars_cl"] == [0.6, 0.1, 0.35]
    assert by_name["maglev_monitor"]["parameters"][0]["n_cars"] == 3
    assert by_name["maglev_recorder"]["parameters"][0]["n_cars"] == 3
    eps = _entry_points(repo_root)
    assert all(n["executable"] in eps[n["package"]] for n in by_name.values())


def test_controller_override_and_record_off(launch_module, repo_root):
    sc = repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml"
    nodes = _nodes(launch_module, scenario=str(sc), controller="pid", record="false")
    names = {n["name"] for n in nodes}
    assert "maglev_recorder" not in names and "maglev_pid_frame1" in names
    assert next(n for n in nodes if n["name"] == "maglev_pid_frame1")["executable"] == "pid"
    none = {n["name"] for n in _nodes(launch_module, scenario=str(sc), controller="none")}
    assert not any(n.startswith("maglev_pd") or n.startswith("maglev_pid") for n in none)


def test_without_scenario_uses_params_files(launch_module):
    nodes = _nodes(launch_module, record="on", controller="pd")
    names = [n["name"] for n in nodes]
    assert names[:2] == ["maglev_plant", "maglev_aero"] and "maglev_recorder" in names
    assert all(isinstance(n["parameters"][0], str) for n in nodes if n["name"] in ("maglev_plant", "maglev_aero"))
    assert nodes[0]["on_exit"] == [("shutdown", "the maglev plant ended")]


def test_live_brings_up_the_live_view(launch_module, repo_root):
    """``live:=PORT``: the live view with that port, in a scenario's launch (the parameters
    ``maglev run --live`` gives it) and without a scenario; none by default."""
    sc = repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml"
    assert "maglev_live_view" not in {n["name"] for n in _nodes(launch_module, scenario=str(sc))}
    for kw in ({"scenario": str(sc)}, {}):
        by_name = {n["name"]: n for n in _nodes(launch_module, live="9876", **kw)}
        lv = by_name["maglev_live_view"]
        assert (lv["package"], lv["executable"]) == ("maglev_monitor", "live_view")
        assert lv["executable"] in _entry_points(repo_root)["maglev_monitor"]
        assert lv["parameters"][0]["port"] == 9876 and lv["parameters"][0]["use_sim_time"] is True


@pytest.mark.parametrize("arg,value", [("controller", "lqr"), ("record", "maybe"), ("live", "http"),
                                       ("live", "70000")])
def test_bad_argument_is_named(launch_module, arg, value):
    with pytest.raises(RuntimeError, match=f"{arg}:="):
        _nodes(launch_module, **{arg: value})
