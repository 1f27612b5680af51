"""Scenario files: every error names the file and the key."""
from pathlib import Path

import pytest
import yaml

from maglev_core.model.params import default_config_dir
from maglev_bringup.scenario import ScenarioError, load_scenario, scenario_from_dict

BASE = {"duration_s": 5.0, "speed": {"profile": "constant", "kmh": 400},
        "aero": {"cl": 0.6}, "controller": {"type": "pd", "kp": 1800, "kd": 200}}


def test_shipped_scenarios_load():
    files = sorted((default_config_dir() / "scenarios").glob("*.yaml"))
    assert files
    for f in files:
        sc = load_scenario(f)
        assert sc.duration_s > 0


@pytest.mark.parametrize("patch,needle", [
    ({"duration_s": -1}, "duration_s: must be positive"),
    ({"duration_s": "ten"}, "duration_s: expected a number, got 'ten'"),
    ({"speed": {"profile": "warp"}}, "speed.profile: expected one of constant, ramp, table"),
    ({"speed": {"profile": "ramp", "from_kmh": 0, "to_kmh": 10}}, "speed.rate_kmh_per_s: missing"),
    ({"speed": {"profile": "constant", "kmh": 400, "kph": 3}}, "speed.kph: unknown key"),
    ({"controller": {"type": "lqr"}}, "controller.type: expected one of pd, pid, external"),
    ({"controller": {"type": "pd", "ki": 5}}, "controller.ki: a pd controller has no integral gain"),
    ({"controller": {"type": "pd", "process": "cloud"}}, "controller.process: expected one of with_plant, own"),
    ({"plant": {"model": "quantum"}}, "plant.model: expected one of nonlinear, linear"),
    ({"disturbance": {"frame": 7}}, "disturbance.frame: expected a value in [1, 4], got 7"),
    ({"disturbance": {"dz_m": 0.02}}, "disturbance.dz_m: expected a value in (-0.009, 0.009) m, got 0.02"),
    ({"disturbance": {"dz_m": 0.009}}, "disturbance.dz_m: expected a value in (-0.009, 0.009) m, got 0.009"),
    ({"control_rate_hz": 25000}, "control_rate_hz: expected a value in [1.0, 20000] Hz"),
    ({"controller": {"type": "pd", "delay_samples": 1000000000}}, "controller.delay_samples: expected a value in [0, 100]"),
    ({"controller": {"type": "pd", "kp": -100.0}}, "controller.kp: expected a value in [0.0, 10000000] V/m"),
    ({"controller": {"type": "pd", "delay_samples": 0.5}}, "controller.delay_samples: expected a whole number"),
    ({"control_rate_hz": float("inf")}, "control_rate_hz: expected a finite number"),
    ({"record": "yes"}, "record: expected true, false or a mapping"),
    ({"record": {"max_bag_size": 1}}, "record.max_bag_size: unknown key"),
    ({"record": {"max_bag_duration_s": -1.0}}, "record.max_bag_duration_s: expected a value"),
    ({"plant": {"history_max_bytes": -5}}, "plant.history_max_bytes: expected a value"),
    ({"speeed": 1}, "speeed: unknown key"),
    ({"controller": {"type": "pd", "external_frames": [5]}}, "controller.external_frames: expected a list of distinct"),
    ({"controller": {"type": "pd", "external_frames": [1, 2, 3, 4]}}, "controller.external_frames: all four"),
    ({"controller": {"type": "external", "external_frames": [2]}}, "controller.external_frames: type external"),
    ({"live": {"port": 70000}}, "live.port: expected a value in [0, 65535]"),
    ({"live": {"colour": 1}}, "live.colour: unknown key"),
    ({"speed": {"profile": "table", "points": [[0, 1], [0, 2]]}}, "speed.points[1]: times must increase"),
])
def test_bad_scenarios_name_the_key(patch, needle):
    data = {**BASE, **patch}
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(data, source="scn.yaml")
    assert str(e.value).startswith("scn.yaml: ")
    assert needle in str(e.value)


def test_external_frames_leave_those_frames_to_you(tmp_path):
    """controller.external_frames [2]: no node of the law for frame 2; the composed process
    hosts frames 1, 3 and 4 (its ``frames``); the live section becomes the live view's node."""
    from maglev_bringup.system import composed_controllers, composed_loop, node_parameters
    sc = scenario_from_dict({**BASE, "controller": {"type": "pd", "external_frames": [2]},
                             "live": {"port": 9000}})
    assert sc.external_frames == (2,)
    nodes = node_parameters(sc, "", tmp_path)
    assert sorted(n for n in nodes if n.startswith("controller")) == ["controller1", "controller3", "controller4"]
    assert nodes["live_view"][1:] == ("maglev_live_view", {"port": 9000, "stats_file": str(tmp_path / "live_view_stats.json"),
                                                           "use_sim_time": True})
    _, _, sections = composed_loop(composed_controllers(nodes))["plant"]
    assert sections["maglev_controllers"]["frames"] == [1, 3, 4]
    assert "maglev_pd_frame2" not in sections


def test_controller_process_and_the_process_table(tmp_path):
    """controller.process: with_plant (default) puts the plant and the four frame nodes in one
    ``loop`` process keyed plant (whose end ends the run); own keeps ``controllers`` apart."""
    from maglev_bringup.system import composed_controllers, composed_loop, node_parameters
    sc = scenario_from_dict({**BASE, "record": True})
    assert sc.controller_process == "with_plant"
    table = composed_loop(composed_controllers(node_parameters(sc, "", tmp_path)))
    assert list(table) == ["recorder", "aero", "monitor", "plant"]
    key, name, sections = table["plant"]
    assert key == "loop" and name is None
    assert list(sections) == ["maglev_plant", "maglev_controllers"] + [f"maglev_pd_frame{j}" for j in range(1, 5)]
    # readiness by participant name: the plant waits for the recorder and the monitor
    assert sections["maglev_plant"]["ack_from"] == ["maglev_recorder", "maglev_monitor"]
    own = scenario_from_dict({**BASE, "controller": {**BASE["controller"], "process": "own"}})
    assert own.controller_process == "own"
    ext = scenario_from_dict({**BASE, "controller": {"type": "external"}})
    assert "plant" in composed_loop(composed_controllers(node_parameters(ext, "", tmp_path)))
    assert composed_loop(composed_controllers(node_parameters(ext, "", tmp_path)))["plant"][0] == "plant"


def test_missing_speed_section():
    data = dict(BASE)
    del data["speed"]
    with pytest.raises(ScenarioError, match="scn.yaml: speed: missing"):
        scenario_from_dict(data, source="scn.yaml")


def test_profiles():
    ramp = scenario_from_dict({**BASE, "speed": {"profile": "ramp", "from_kmh": 100, "to_kmh": 200,
                                                  "rate_kmh_per_s": 10, "start_s": 1}}).speed
    assert ramp.speed_kmh(0.5) == 100 and ramp.speed_kmh(6.0) == 150 and ramp.speed_kmh(100) == 200
    assert ramp.time_at_kmh(150) == pytest.approx(6.0)
    tab = scenario_from_dict({**BASE, "speed": {"profile": "table", "points": [[0, 0], [10, 100]]}}).speed
    assert tab.speed_kmh(2.5) == pytest.approx(25.0)


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "none.yaml")
    f = tmp_path / "bad.yaml"
    f.write_text("duration_s: [1\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(f)
    f.write_text(yaml.safe_dump({**BASE, "aero": {"cl": "high"}}))
    with pytest.raises(ScenarioError, match=f"{f}: aero.cl: expected a number"):
        load_scenario(f)


def test_a_scenario_is_found_as_given_else_among_the_shipped_ones(tmp_path, monkeypatch):
    """``maglev run config/scenarios/quick_const.yaml`` and ``ros2 launch ... scenario:=`` the
    same from any directory: a path that exists is taken as given (relative to the current
    directory); else it is read against the shipped config's folder, and a bare name in the
    shipped scenarios; a name found nowhere is an error that names it."""
    from maglev_bringup.scenario import load_scenario, resolve_scenario_path
    from maglev_core.model.params import default_config_dir
    shipped = default_config_dir() / "scenarios" / "quick_const.yaml"
    assert shipped.is_file()
    monkeypatch.chdir(tmp_path)
    assert resolve_scenario_path("config/scenarios/quick_const.yaml").resolve() == shipped.resolve()
    assert resolve_scenario_path("quick_const").resolve() == shipped.resolve()
    assert resolve_scenario_path("quick_const.yaml").resolve() == shipped.resolve()
    mine = tmp_path / "config" / "scenarios" / "quick_const.yaml"
    mine.parent.mkdir(parents=True)
    mine.write_text(shipped.read_text())
    assert resolve_scenario_path("config/scenarios/quick_const.yaml") == Path("config/scenarios/quick_const.yaml")
    with pytest.raises(ScenarioError, match="no_such_scenario.yaml"):
        load_scenario("no_such_scenario.yaml")
