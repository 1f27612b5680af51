"""The nodes' parameter tables are the one source: the checked-in params files and the
parameter reference are what the tables generate (a stale copy fails here), a table refuses a
value outside its type, range or choices with a message naming the parameter, and a scenario
validates through the same tables."""
from pathlib import Path

import pytest

from maglev_bringup import param_docs
from maglev_bringup.scenario import ScenarioError, scenario_from_dict
from maglev_interfaces.parameters import ParameterValueError
from maglev_sim.plant_params import PLANT

ROOT = Path(__file__).resolve().parent.parent


def test_checked_in_copies_are_what_the_tables_generate():
    stale = param_docs.stale(ROOT)
    assert not stale, ("stale generated files (run `python -m maglev_bringup.param_docs --write`): "
                       + ", ".join(str(p.relative_to(ROOT)) for p in stale))


def test_the_check_notices_a_stale_copy(tmp_path):
    for rel in param_docs.OUTPUTS:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
    assert param_docs.main(["--root", str(tmp_path), "--write"]) == 0
    assert param_docs.stale(tmp_path) == []
    doc = tmp_path / "docs/parameters.md"
    doc.write_text(doc.read_text().replace("`1000.0`", "`500.0`", 1))
    assert param_docs.stale(tmp_path) == [doc]
    assert param_docs.main(["--root", str(tmp_path), "--check"]) == 1


@pytest.mark.parametrize("name,value,needle", [
    ("control_rate_hz", 0.0, "expected a value in [1.0, 20000] Hz, got 0.0"),
    ("delay_samples", 101, "expected a value in [0, 100] samples, got 101"),
    ("control_rate_hz", 25000.0, "got 25000.0"),
    ("control_rate_hz", "fast", "expected a number, got 'fast'"),
    ("delay_samples", 1.5, "expected a whole number, got 1.5"),
    ("model", "quantum", "expected nonlinear | linear, got 'quantum'"),
    ("ack_from", "maglev_recorder", "expected a list of text"),
])
def test_a_table_names_the_parameter_and_what_it_allows(name, value, needle):
    with pytest.raises(ParameterValueError) as e:
        PLANT.check(name, value, "maglev_plant")
    assert str(e.value).startswith(f"maglev_plant: parameter {name}: ") and needle in str(e.value)


def test_integers_are_taken_for_doubles():
    assert PLANT.check("control_rate_hz", 500) == 500.0
    assert isinstance(PLANT.check("control_rate_hz", 500), float)


def test_the_scenario_and_the_node_give_the_same_answer():
    """One range, two entry points: what the plant node refuses, the scenario refuses, naming
    the file and key."""
    base = {"duration_s": 1.0, "speed": {"profile": "constant", "kmh": 100}}
    for rate in (1.0, 20000.0):
        assert scenario_from_dict({**base, "control_rate_hz": rate}).control_rate_hz == PLANT.check(
            "control_rate_hz", rate)
    for rate in (25000.0, 0.5, -1.0):
        with pytest.raises(ParameterValueError):
            PLANT.check("control_rate_hz", rate)
        with pytest.raises(ScenarioError, match="scn.yaml: control_rate_hz: expected a value in"):
            scenario_from_dict({**base, "control_rate_hz": rate}, source="scn.yaml")
    assert scenario_from_dict(base).control_rate_hz == PLANT.default("control_rate_hz")


def test_declared_from_the_table_with_descriptors_and_values():
    """A node declared from its table carries the table's descriptors (ranges rclpy enforces,
    read-only) and every parameter has a value, an empty list included (rclpy answers a get of
    a parameter without one, ``ros2 param get|dump``, with nothing at all)."""
    import rclpy
    from rclpy.parameter import Parameter
    from maglev_interfaces.ros_node import declare_table
    rclpy.init()
    try:
        node = rclpy.create_node("table_probe", start_parameter_services=False, enable_rosout=False)
        values = declare_table(node, PLANT)
        assert values == {p.name: p.default for p in PLANT}
        got = node.get_parameters(list(PLANT.names))
        assert [g.value for g in got] == [p.default for p in PLANT]
        assert node.get_parameter("ack_from").type_ == Parameter.Type.STRING_ARRAY
        d = node.describe_parameter("control_rate_hz")
        assert d.read_only and d.floating_point_range[0].from_value == 1.0
        assert d.floating_point_range[0].to_value == 20000.0 and "Hz" in d.description
        r = node.set_parameters([Parameter("real_time_factor", value=-1.0)])[0]
        assert not r.successful                  # outside the table's range
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_the_law_names_have_one_home():
    """The laws of maglev_controller/laws.py are the choices of the composed process's ``law``,
    the scenario's controller types and the gains a frame node declares."""
    from maglev_bringup.scenario import CONTROLLER_TYPES
    from maglev_controller import laws
    from maglev_controller.controller_params import COMPOSED, table_for
    assert COMPOSED["law"].choices == tuple(laws.LAWS)
    assert CONTROLLER_TYPES == tuple(laws.LAWS) + ("external",)
    for name, cls in laws.LAWS.items():
        assert {"kp", "kd", "ki"} & set(table_for(name).names) == set(cls.gain_names)


def test_a_companion_node_takes_the_topic_remaps_of_its_node():
    """The ``_io`` companion of a node gets the topic remaps of the process's ROS arguments (for
    all nodes, and those ``NODE:FROM:=TO`` for its node), never the name or namespace remaps
    (it keeps its own name), nor what follows ``--`` (not ROS arguments)."""
    from maglev_interfaces.ros_node import topic_remaps
    argv = ["pd", "--ros-args", "-r", "__node:=a", "-r", "/maglev/gaps:=/s/g", "--remap", "b:/maglev/x:=/y",
            "-r", "a:/maglev/z:=/w", "-p", "k:=1", "-r", "__ns:=/n", "-r", "a:__node:=c", "--", "-r", "/q:=/r"]
    assert topic_remaps(argv, "a") == ["/maglev/gaps:=/s/g", "/maglev/z:=/w"]
    assert topic_remaps(argv, "b") == ["/maglev/gaps:=/s/g", "/maglev/x:=/y"]
    assert topic_remaps(["pd"], "a") == [] and topic_remaps(None, "a") == []
