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
    actions.SetEnvironmentVariable = lambda name, value: ("env", name, value)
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
    for pkg in ("maglev_sim", "maglev_controller", "maglev_monitor", "maglev_log", "maglev_bringup"):
        text = (repo_root / "src" / pkg / "setup.py").read_text()
        eps[pkg] = set(re.findall(r"'(\w+) = ", text))
    return eps


def test_arguments_declared(launch_module):
    names = {e[1] for e in launch_module.generate_launch_description() if e[0] == "arg"}
    assert {"scenario", "controller", "record", "namespace"} <= names


def _by_name(nodes) -> dict:
    """Every node the launch brings up by its name, also those of a composed process (its
    params-file sections, namespace stripped): name -> the launch Node, or its section."""
    out = {}
    for n in nodes:
        if "name" in n:
            out[n["name"]] = n
        else:
            for k, p in _sections(n).items():
                out[k.rsplit("/", 1)[-1]] = {"parameters": [p], "executable": n["executable"],
                                             "package": n["package"], "process": n}
    return out


def _sections(node) -> dict:
    """The node sections of a composed process's params file."""
    (f,) = node["parameters"]
    return {k: v["ros__parameters"] for k, v in yaml.safe_load(Path(f).read_text()).items()}


def test_scenario_with_record_and_namespace(launch_module, repo_root, tmp_path):
    """As maglev run: the four frame nodes composed into the plant's process (maglev_bringup
    loop, one params-file section per node, by full name), the recorder, aero and monitor apart,
    use_sim_time on every node but the plant; the launch ends when that process ends, and with
    out_dir it writes summary.json first."""
    sc = repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml"
    nodes = _nodes(launch_module, scenario=str(sc), record="true", namespace="veh1",
                   bag=str(tmp_path / "bag"), out_dir=str(tmp_path / "out"))
    by_name = {n["name"]: n for n in nodes if "name" in n}
    assert set(by_name) == {"maglev_recorder", "maglev_aero", "maglev_monitor"}
    (loop,) = [n for n in nodes if "name" not in n]
    assert (loop["package"], loop["executable"]) == ("maglev_bringup", "loop")
    assert all(n["namespace"] == "veh1" for n in nodes)
    eps = _entry_points(repo_root)
    assert all(n["executable"] in eps[n["package"]] for n in nodes)
    sections = _sections(loop)
    assert set(sections) == {"/veh1/maglev_plant", "/veh1/maglev_controllers",
                             *(f"/veh1/maglev_pd_frame{j}" for j in range(1, 5))}
    rec = by_name["maglev_recorder"]["parameters"][0]
    assert rec["output"] == str(tmp_path / "bag")
    plant = sections["/veh1/maglev_plant"]
    scenario = yaml.safe_load(sc.read_text())
    assert plant["duration_s"] == scenario["duration_s"] and plant["model"] == "nonlinear"
    assert "use_sim_time" not in plant                        # the plant makes /clock
    assert all(p["use_sim_time"] is True for k, p in sections.items() if k != "/veh1/maglev_plant")
    assert all(n["parameters"][0]["use_sim_time"] is True for n in by_name.values())
    # the participants the plant waits for, by name; the loop's facts are the plant's alone
    assert plant["ack_from"] == ["maglev_recorder", "maglev_monitor"]
    assert all("control_rate_hz" not in n["parameters"][0] and "vehicle_file" not in n["parameters"][0]
               for n in by_name.values())
    assert plant["history_file"] == str(tmp_path / "out" / "plant_history.npz")
    aero = by_name["maglev_aero"]["parameters"][0]
    assert (aero["profile"], aero["from_kmh"], aero["to_kmh"], aero["cl"]) == ("ramp", 380.0, 520.0, 0.6)
    assert sections["/veh1/maglev_pd_frame3"]["frame"] == 3 and sections["/veh1/maglev_pd_frame3"]["kp"] == 1800.0
    # the launch ends when the plant's process ends (and only then); summary.json is written
    # once the recorder, stopped after it, has closed its log
    assert all("on_exit" not in n for name, n in by_name.items() if name != "maglev_recorder")

    class _Exit:
        returncode = 0
    summary = tmp_path / "out" / "summary.json"
    assert loop["on_exit"](_Exit(), None) == [("shutdown", "the maglev plant ended")]
    assert not summary.exists() or "the plant wrote no history" not in summary.read_text()
    assert by_name["maglev_recorder"]["on_exit"](_Exit(), None) == []
    s = yaml.safe_load(summary.read_text())
    assert s["scenario"].endswith("demo_ramp_dynamic.yaml") and s["error"] == "the plant wrote no history"
    assert s["predicted_critical_speed_kmh"] == pytest.approx(468.3, abs=0.1)


def test_a_scenario_with_its_controllers_apart(launch_module, repo_root, tmp_path):
    """controller.process own: the plant alone, the four frame nodes in one controllers process."""
    sc = yaml.safe_load((repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml").read_text())
    sc["controller"]["process"] = "own"
    f = tmp_path / "own.yaml"
    f.write_text(yaml.safe_dump(sc))
    nodes = _nodes(launch_module, scenario=str(f))
    by_exe = {n["executable"]: n for n in nodes}
    assert by_exe["plant"]["name"] == "maglev_plant" and by_exe["plant"]["on_exit"]
    assert set(_sections(by_exe["controllers"])) == {"/maglev_controllers", *(f"/maglev_pd_frame{j}" for j in range(1, 5))}


def test_the_train_scenario_launches_every_cars_nodes(launch_module, repo_root):
    """ros2 launch of config/scenarios/train3_ramp.yaml: one plant of 3 cars, 12 frame controllers
    maglev_pd_car{i}_frame{j} (composed into the plant's process as maglev run does, each with its
    car, frame and n_cars), aero with every
    car's coefficients, the monitor and the recorder of 3 cars."""
    sc = repo_root / "config" / "scenarios" / "train3_ramp.yaml"
    by_name = _by_name(_nodes(launch_module, scenario=str(sc)))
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
    names = set(_by_name(nodes))
    assert "maglev_recorder" not in names and "maglev_pid_frame1" in names
    assert _by_name(nodes)["maglev_controllers"]["parameters"][0]["law"] == "pid"
    none = set(_by_name(_nodes(launch_module, scenario=str(sc), controller="none")))
    assert not any(n.startswith("maglev_pd") or n.startswith("maglev_pid") for n in none)


def test_the_loops_consumers_yield_to_it_and_every_node_gets_the_dds_profile(launch_module, repo_root,
                                                                             monkeypatch):
    """As under maglev run: the monitor and live view start under ``nice -n 5``
    (runner.CONSUMER_NICE), the plant's process, aero and the recorder as they are, with a
    scenario and without; the shipped Fast DDS profile is set for every node unless the user
    names one."""
    sc = repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml"
    for kw in ({"scenario": str(sc)}, {}):
        nodes = _nodes(launch_module, record="true", live="9876", **kw)
        prefix = {n.get("name", n["executable"]): n.get("prefix") for n in nodes}
        assert "maglev_recorder" in prefix and prefix.pop("maglev_monitor") == "nice -n 5", prefix
        assert prefix.pop("maglev_live_view") == "nice -n 5"
        assert set(prefix.values()) == {None}, prefix
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(launch_module, "get_package_share_directory", lambda pkg: str(repo_root), raising=False)
    env = [e for e in launch_module.generate_launch_description() if e[0] == "env"]
    assert env == [("env", "FASTRTPS_DEFAULT_PROFILES_FILE", str(repo_root / "config" / "fastdds.xml"))]
    monkeypatch.setenv("FASTDDS_DEFAULT_PROFILES_FILE", "/mine.xml")
    assert not [e for e in launch_module.generate_launch_description() if e[0] == "env"]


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
    assert "maglev_live_view" not in _by_name(_nodes(launch_module, scenario=str(sc)))
    for kw in ({"scenario": str(sc)}, {}):
        by_name = _by_name(_nodes(launch_module, live="9876", **kw))
        lv = by_name["maglev_live_view"]
        assert (lv["package"], lv["executable"]) == ("maglev_monitor", "live_view")
        assert lv["executable"] in _entry_points(repo_root)["maglev_monitor"]
        assert lv["parameters"][0]["port"] == 9876 and lv["parameters"][0]["use_sim_time"] is True


def test_external_frames_leave_those_frames_to_you(launch_module, repo_root):
    sc = repo_root / "config" / "scenarios" / "demo_ramp_dynamic.yaml"
    for kw in ({"scenario": str(sc)}, {}):
        names = set(_by_name(_nodes(launch_module, external_frames="2,3", **kw)))
        assert {"maglev_pd_frame1", "maglev_pd_frame4"} <= names
        assert not {"maglev_pd_frame2", "maglev_pd_frame3"} & names


@pytest.mark.parametrize("arg,value", [("controller", "lqr"), ("record", "maybe"), ("live", "http"),
                                       ("live", "70000"), ("external_frames", "5"),
                                       ("external_frames", "1,2,3,4"), ("external_frames", "two")])
def test_bad_argument_is_named(launch_module, arg, value):
    with pytest.raises(RuntimeError, match=f"{arg}:="):
        _nodes(launch_module, **{arg: value})
