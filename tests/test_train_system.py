"""The train's ROS side without ROS (issue 21, part 3): the topic names of every car, the
scenario's ``train`` section, the nodes a train scenario brings up, the train's history file,
and the static equilibrium that the plant starts from and the controllers' feedforward holds."""
import re

import numpy as np
import pytest

from maglev_interfaces import contract


def test_per_car_topics_move_under_car_i_and_the_trains_own_do_not():
    assert contract.car_topic("/maglev/frame3/voltage", 2) == "/maglev/car2/frame3/voltage"
    assert contract.car_topic("/maglev/gaps", 3) == "/maglev/car3/gaps"
    assert contract.car_topic("/maglev/aero", 1) == "/maglev/car1/aero"
    for shared in ("/maglev/speed", "/maglev/loop", "/maglev/progress", "/clock", "/diagnostics"):
        assert contract.car_topic(shared, 2) == shared
    assert contract.car_topic("/maglev/gaps", 0) == "/maglev/gaps"       # the lone car
    assert contract.qos_class("/maglev/car2/frame3/voltage") == contract.qos_class("/maglev/frame3/voltage")
    assert contract.qos_class("/maglev/car2/aero") == "state"
    three = contract.all_topics(3)
    assert "/maglev/car3/frame4/gains" in three and "/maglev/gaps" not in three
    assert contract.all_topics(1) == contract.all_topics()
    with pytest.raises(ValueError, match="car must be"):
        contract.car_topic("/maglev/gaps", contract.MAX_CARS + 1)


def _scenario(**over):
    from maglev_bringup.scenario import scenario_from_dict
    d = {"duration_s": 1.0, "speed": {"profile": "constant", "kmh": 400.0},
         "train": {"cars": [{"cl": 0.6, "cth": 1.0}, {"cl": 0.1, "cth": 0.035}, {"cl": 0.35, "cth": 0.78}]},
         "monitor": {"enabled": False}}
    d.update(over)
    return scenario_from_dict(d, "t.yaml")


def test_a_train_scenario_brings_up_one_plant_twelve_controllers_and_aero_per_car():
    from maglev_bringup.system import composed_controllers, composed_loop, node_parameters
    sc = _scenario(record=True)
    assert sc.n_cars == 3 and sc.cars[2] == (0.35, 0.78)
    nodes = node_parameters(sc, "", None, run_id="r1")
    ctl = {k: v for k, v in nodes.items() if k.startswith("controller")}
    assert len(ctl) == 12
    assert ctl["controller2_3"][1] == "maglev_pd_car2_frame3"
    assert ctl["controller2_3"][2]["car"] == 2 and ctl["controller2_3"][2]["n_cars"] == 3
    assert nodes["plant"][2]["n_cars"] == 3 and nodes["recorder"][2]["n_cars"] == 3
    assert nodes["aero"][2]["cars_cl"] == [0.6, 0.1, 0.35] and nodes["aero"][2]["cars_cth"] == [1.0, 0.035, 0.78]
    loop = composed_loop(composed_controllers(nodes))
    key, _, sections = loop["plant"]
    assert key == "loop" and sections["maglev_controllers"] == {"law": "pd", "n_cars": 3}
    assert len([n for n in sections if n.startswith("maglev_pd_car")]) == 12
    # the lone car keeps its names
    from maglev_bringup.scenario import scenario_from_dict
    one = node_parameters(scenario_from_dict({"duration_s": 1.0, "speed": {"profile": "constant", "kmh": 1.0}}),
                          "", None)
    assert one["controller1"][1] == "maglev_pd_frame1" and "car" not in one["controller1"][2]
    assert "n_cars" not in one["plant"][2]


@pytest.mark.parametrize("over,key", [
    ({"aero": {"cl": 0.6}}, "aero.cl"),
    ({"plant": {"model": "linear"}}, "plant.model"),
    ({"plant": {"mode": "freerun"}}, "plant.mode"),
    ({"train": {"cars": [{"cl": 0.6, "cth": 1.0}]}}, "train.cars"),
    ({"train": {"cars": [{"cl": 0.6}, {"cl": 0.1, "cth": 0.0}]}}, "train.cars[0].cth"),
    ({"train": {"cars": [{"cl": 0.6, "cth": 1.0}, {"cl": "x", "cth": 0.0}]}}, "train.cars[1].cl"),
    ({"train": {"cars": [{"cl": 0.6, "cth": 1.0}, {"cl": 0.1, "cth": 0.0}], "disturbance_car": 3}},
     "train.disturbance_car"),
    ({"train": {"file": "no_such_train.yaml"}}, "train.file"),
    ({"train": {"cars": [], "file": "x.yaml"}}, "train"),
])
def test_a_bad_train_section_names_its_key(over, key):
    from maglev_core.errors import ScenarioError
    with pytest.raises(ScenarioError, match=re.escape(f"t.yaml: {key}:")):
        _scenario(**over)


def test_the_shipped_train_ramp_scenario_is_the_papers_train():
    from maglev_bringup.scenario import load_scenario
    from maglev_core.model.params import default_config_dir
    sc = load_scenario(default_config_dir() / "scenarios" / "train3_ramp.yaml")
    assert sc.cars == ((0.6, 1.0), (0.1, 0.035), (0.35, 0.78)) and sc.record


def test_a_trains_history_has_sixteen_columns_per_car(tmp_path):
    from maglev_sim.history import HistoryError, open_history, read_history
    names = [f"car{i}/f{j}m{k}" for i in (1, 2) for j in range(1, 5) for k in range(1, 5)]
    h = open_history(tmp_path / "h.npz", {"names": names}, n_magnets=32, block_rows=3)
    for n in range(5):
        h.append(n * 1e-3, np.full(32, 0.01 + n), np.zeros(32), np.arange(32.0), 100.0)
    h.flush()
    a, _ = read_history(tmp_path / "h.npz")          # the stream, before close
    assert a["gaps"].shape == (5, 32) and a["currents"][4, 31] == 31.0
    h.close({"steps": 4})
    a, meta = read_history(tmp_path / "h.npz")
    assert a["gaps"].shape == (5, 32) and a["gaps"][4, 0] == 4.01 and meta["names"][16] == "car2/f1m1"
    with pytest.raises(HistoryError, match="16 per car"):
        open_history(tmp_path / "bad.npz", {}, n_magnets=20)


def test_the_static_train_is_the_one_the_analysis_linearises_about():
    """static_train (the ROS plant's start, the controllers' feedforward) under each car's real load
    gives the effective loads of Train.loads (the search's operating point) to 1e-9 relative, and
    the couplers' forces on the bodies sum to zero."""
    from maglev_core import model
    from maglev_core.model.params import load_vehicle_params
    from maglev_core.model.train import train_from
    from maglev_core.model.train import static_train
    p = load_vehicle_params()
    tr = train_from(p, [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)])
    v = 150.0
    body, eff = static_train(p, tr, [model.aero_load(p, v, a, b) for a, b in tr.cars])
    want = tr.loads(p, v)
    for e, w in zip(eff, want):
        assert e.lift == pytest.approx(w.lift, rel=1e-9) and e.moment == pytest.approx(w.moment, rel=1e-9)
    assert np.allclose(body, tr.body_positions(p, model.dynamic_pressure(p, v)), rtol=1e-12, atol=0)
    real = [model.aero_load(p, v, a, b) for a, b in tr.cars]
    assert sum(e.lift - r.lift for e, r in zip(eff, real)) == pytest.approx(0.0, abs=1e-6 * abs(real[0].lift))
