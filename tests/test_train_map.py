"""`maglev map --cars` (issue 21, item 2): every map point is the train's critical speed
(maglev_core.analysis.train.train_critical_speed) at the point's gains, the same gains on every
frame of every car; one car is the lone car's map; C_L / C_theta are each car's, not map axes."""
import json

import numpy as np
import pytest

from maglev_core.analysis.train import train_critical_speed
from maglev_core.model import Gains
from maglev_core.model.params import load_vehicle_params
from maglev_core.model.train import train_from
from maglev_core.study.engine import LocalEngine, SerialEngine
from maglev_core.study.maps import MapSpec, compute_map

P = load_vehicle_params()
PAPER_CARS = [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)]
PAPER_CARS_ARG = "0.6/1.0,0.1/0.035,0.35/0.78"
KP, KD = (1600.0, 1800.0), (180.0, 200.0)


def _cli_map(tmp_path, capsys, *argv, name="map.json"):
    """`maglev map ... --table FILE.json --json`: (rows of the table, the JSON summary)."""
    from maglev_bringup.cli import main
    table = tmp_path / name
    capsys.readouterr()
    rc = main(["map", *argv, "--table", str(table), "--json", "--engine", "serial", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    return json.loads(table.read_text()), json.loads(capsys.readouterr().out)


def test_train_map_points_equal_train_critical_speed(tmp_path, capsys):
    """(a) A 2x2 kp-kd map with --cars of the paper's three cars equals train_critical_speed at
    those gains, point for point (1e-9 relative), with its mode, car and frame; the summary
    names the train."""
    rows, summary = _cli_map(tmp_path, capsys, "--kp", "1600,1800", "--kd", "180,200",
                             "--cars", PAPER_CARS_ARG)
    train = train_from(P, PAPER_CARS)
    assert len(rows) == 4
    for row in rows:
        ref = train_critical_speed(P, train, Gains(row["kp"], row["kd"]), None, 0, 5000.0)
        assert row["critical_speed_kmh"] == pytest.approx(ref.critical_speed_kmh, rel=1e-9), row
        assert (row["mode"], row["car"], row["frame"]) == (ref.mode, ref.car, ref.frame), row
    kp1800kd200 = next(r for r in rows if r["kp"] == 1800.0 and r["kd"] == 200.0)
    assert kp1800kd200["critical_speed_kmh"] == pytest.approx(617.2, abs=0.05)   # docs/train.md
    assert summary["train"] == {"n_cars": 3, "cars": [{"cl": a, "cth": b} for a, b in PAPER_CARS],
                                "coupler_stiffness": P.coupler_stiffness,
                                "coupler_damping": P.coupler_damping}
    assert summary["best_point"] == {"kp": 1600.0, "kd": 200.0}
    assert summary["best_point_failure"] == {"car": 3, "frame": 4}


def test_train_map_coupler_flag_reaches_every_point(tmp_path, capsys):
    """--coupler K/C is the train's couplers at every point (here k = c = 0: independent cars)."""
    rows, summary = _cli_map(tmp_path, capsys, "--kp", "1800", "--kd", "200,220",
                             "--cars", PAPER_CARS_ARG, "--coupler", "0/0")
    train = train_from(P, PAPER_CARS, 0.0, 0.0)
    for row in rows:
        ref = train_critical_speed(P, train, Gains(1800.0, row["kd"]))
        assert row["critical_speed_kmh"] == pytest.approx(ref.critical_speed_kmh, rel=1e-9)
    assert (summary["train"]["coupler_stiffness"], summary["train"]["coupler_damping"]) == (0.0, 0.0)


@pytest.mark.parametrize("reference", [False, True], ids=["batched", "reference"])
def test_one_car_via_cars_equals_the_cl_cth_map(tmp_path, capsys, reference):
    """(b) --cars with one car gives the --cl/--cth map exactly (batched and --reference); with
    --reference both are train_critical_speed's one-car numbers bit for bit."""
    extra = ["--reference"] if reference else []
    grid = ["--kp", "1600,1800", "--kd", "180,200", *extra]
    a, sa = _cli_map(tmp_path, capsys, *grid, "--cars", "0.6/1.0", name="a.json")
    b, _ = _cli_map(tmp_path, capsys, *grid, "--cl", "0.6", "--cth", "1.0", name="b.json")
    assert a == b
    assert sa["train"]["n_cars"] == 1
    if reference:
        train = train_from(P, [(0.6, 1.0)])
        for row in a:
            ref = train_critical_speed(P, train, Gains(row["kp"], row["kd"]))
            assert row["critical_speed_kmh"] == ref.critical_speed_kmh and row["mode"] == ref.mode


def test_sweeping_cl_or_cth_with_cars_is_a_usage_error(capsys):
    """(c) --cl / --cth (swept or fixed) or --load-case with --cars: exit 2 naming both flags and
    why (each car has its own C_L/C_theta); --coupler without --cars too."""
    from maglev_bringup.cli import main
    cases = [(["--kp", "1600,1800", "--cl", "0:0.6:0.3"], ("--cl", "--cars", "each car")),
             (["--kp", "1600,1800", "--cth", "0.5,1.0"], ("--cth", "--cars", "each car")),
             (["--kp", "1600,1800", "--cl", "0.6"], ("--cl", "--cars")),
             (["--kp", "1600,1800", "--load-case", "0.6,1.0"], ("--load-case", "--cars"))]
    for argv, words in cases:
        capsys.readouterr()
        assert main(["map", *argv, "--cars", PAPER_CARS_ARG]) == 2, argv
        err = capsys.readouterr().err
        assert all(w in err for w in words), (argv, err)
    assert main(["map", "--kp", "1600,1800", "--coupler", "1e6/5e4"]) == 2
    assert "--coupler" in capsys.readouterr().err
    with pytest.raises(ValueError, match="own C_L"):        # the spec says so too
        MapSpec((("cl", (0.0, 0.6)),), train=train_from(P, PAPER_CARS))


def test_train_map_on_worker_processes_equals_serial_and_keys_the_train():
    """The train travels in the spec to worker processes (picklable): same numbers as serial,
    car and frame included; the study key (partial results) depends on the train."""
    train = train_from(P, PAPER_CARS)
    spec = MapSpec((("kp", KP), ("kd", KD)), train=train)
    a = compute_map(P, spec, engine=SerialEngine(), chunk_size=3)
    with LocalEngine(2) as eng:
        b = compute_map(P, spec, engine=eng, chunk_size=1)
    np.testing.assert_array_equal(a.critical_speed_kmh, b.critical_speed_kmh)
    np.testing.assert_array_equal(a.car, b.car)
    np.testing.assert_array_equal(a.frame, b.frame)
    assert (a.car == 3).all()
    keys = {spec.key(P), MapSpec(spec.axes).key(P),
            MapSpec(spec.axes, train=train_from(P, PAPER_CARS, 0.0, 0.0)).key(P)}
    assert len(keys) == 3
