"""Robust critical speed (issue 12, item 3): uncertainty files, reproducibility, failure
probability, Sobol indices and the eigenvalue-derivative elasticities."""
import json

import numpy as np
import pytest

from maglev_core import load_vehicle_params
from maglev_core.study.engine import LocalEngine, SerialEngine
from maglev_core.study.robust import UncertaintyError, clopper_pearson, local_elasticities, robust_study
from maglev_core.study.uncertainty import load_uncertainty, uncertainty_from_dict

EXAMPLE = "config/uncertainty_tr08.yaml"


@pytest.fixture(scope="module")
def params():
    return load_vehicle_params()


def _spec(params, nominal, parameters, **top):
    return uncertainty_from_dict({"nominal": nominal, "parameters": parameters, **top}, params,
                                 source="test.yaml")


@pytest.mark.parametrize("nominal, mode", [
    ({"cl": 0.6, "kp": 1800, "kd": 200}, "dynamic_instability"),                        # Table 1
    ({"cl": 0.6, "kp": 1800, "kd": 200, "control_rate_hz": 1000}, "dynamic_instability"),
    ({"cl": -0.6, "kp": 1400, "kd": 160}, "static_instability"),                        # 757.0
    ({"cth": 1.2, "kp": 1800, "kd": 260}, "magnet_lock"),                               # 902.5
], ids=["table1_continuous", "table1_1kHz", "downward_static", "pitch_magnet_lock"])
def test_elasticities_match_finite_differences(params, nominal, mode):
    """d ln v*/d ln p from the eigenvalue derivative (or Eq. 14 in closed form for magnet lock)
    equals central finite differences of the full critical-speed search."""
    spec = _spec(params, nominal, {"kp": {"distribution": "normal", "std": "1%"}})
    keys = ["car_body_mass", "frame_mass", "secondary_stiffness", "secondary_damping",
            "coil_resistance", "coil_turns", "nominal_gap", "air_density", "kp", "kd"]
    el, fd, info = local_elasticities(params, spec, keys)
    assert info["mode"] == mode
    for k in keys:
        assert el[k] == pytest.approx(fd[k], rel=2e-3, abs=2e-4), k
    # v ~ 1/sqrt(rho) at a fixed critical dynamic pressure
    assert el["air_density"] == pytest.approx(-0.5, abs=1e-6)
    if mode == "magnet_lock":
        assert el["kp"] == pytest.approx(0.0, abs=1e-9)   # the lock speed ignores the gains


def test_same_seed_same_numbers_any_engine_and_chunking(params):
    """Samples keyed by index: serial with chunks of 7 and worker processes with chunks of 16
    give identical samples, critical speeds and modes."""
    spec = _spec(params, {"cl": 0.6}, {
        "car_body_mass": {"distribution": "normal", "std": "5%", "bounds": ["-15%", "+15%"]},
        "coil_resistance": {"distribution": "triangular", "mode": 0.61, "bounds": [0.58, 0.7]},
        "secondary_damping": {"distribution": "lognormal", "sigma": 0.2},
        "cl": {"distribution": "uniform", "bounds": [0.5, 0.7]}}, operating_speed_kmh=500)
    a = robust_study(params, spec, 40, seed=7, engine=SerialEngine(), chunk_size=7, sobol=False, local=False)
    with LocalEngine(2) as eng:
        b = robust_study(params, spec, 40, seed=7, engine=eng, chunk_size=16, sobol=False, local=False)
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(a.critical_speed_kmh, b.critical_speed_kmh)
    np.testing.assert_array_equal(a.mode, b.mode)
    c = robust_study(params, spec, 40, seed=8, engine=SerialEngine(), sobol=False, local=False)
    assert not np.array_equal(a.samples, c.samples)
    # first samples do not depend on the sample count either
    d = robust_study(params, spec, 10, seed=7, engine=SerialEngine(), sobol=False, local=False)
    np.testing.assert_array_equal(d.samples, a.samples[:10])
    lo, hi = spec.parameters[0].lower, spec.parameters[0].upper
    assert np.all((a.samples[:, 0] >= lo) & (a.samples[:, 0] <= hi))


def test_failure_probability_and_sobol(params):
    """P(v* < v_op) with its 95 % interval, per mode; Sobol: a parameter the critical speed does
    not depend on (reference_height at C_theta = 0) has S_T ~ 0, the lift coefficient carries it."""
    spec = _spec(params, {"cl": 0.6}, {
        "cl": {"distribution": "uniform", "bounds": [0.45, 0.75]},
        "reference_height": {"distribution": "uniform", "bounds": ["-20%", "+20%"]}},
        operating_speed_kmh=518.9)
    r = robust_study(params, spec, 200, seed=1, engine=SerialEngine(), sobol_base=64, local=False)
    fp = r.failure_probability()
    # v* ~ 1/sqrt(cl): below 518.9 exactly when cl > 0.6, i.e. half the uniform range
    assert fp["all"]["p"] == pytest.approx(0.5, abs=0.1)
    lo, hi = fp["all"]["ci95"]
    assert lo < fp["all"]["p"] < hi
    assert fp["dynamic_instability"]["count"] == fp["all"]["count"]
    assert fp["magnet_lock"]["p"] == 0.0 and fp["magnet_lock"]["ci95"][1] < 0.02
    s = r.sobol
    i_cl, i_h = s["names"].index("cl"), s["names"].index("reference_height")
    assert s["ST"][i_cl] == pytest.approx(1.0, abs=0.1)
    assert abs(s["ST"][i_h]) < 0.02
    q = r.quantiles()
    assert q["0.05"] < q["0.5"] < q["0.95"]


def test_clopper_pearson():
    lo, hi = clopper_pearson(0, 100)
    assert lo == 0.0 and hi == pytest.approx(0.0362, abs=1e-4)
    lo, hi = clopper_pearson(50, 100)
    assert lo == pytest.approx(0.3983, abs=1e-4) and hi == pytest.approx(0.6017, abs=1e-4)


def test_example_file_loads(params, repo_root):
    spec = load_uncertainty(repo_root / EXAMPLE, params)
    assert "car_body_mass" in spec.names and "coil_resistance" in spec.names
    assert spec.cl == 0.6 and spec.operating_speed_kmh == 500.0
    m = dict((p.key, p) for p in spec.parameters)
    assert m["car_body_mass"].lower == pytest.approx(39000 * 0.85)


@pytest.mark.parametrize("parameters, match", [
    ({"car_mass": {"distribution": "uniform", "bounds": [1, 2]}}, r"parameters\.car_mass: unknown parameter"),
    ({"frame_mass": {"distribution": "gauss"}}, r"frame_mass\.distribution: expected one of"),
    ({"frame_mass": {"distribution": "uniform"}}, r"frame_mass: a uniform distribution needs bounds"),
    ({"frame_mass": {"distribution": "uniform", "bounds": [-1, 2]}}, r"frame_mass must stay positive"),
    ({"frame_mass": {"distribution": "normal"}}, r"frame_mass: a normal distribution needs 'std'"),
    ({"frame_mass": {"distribution": "uniform", "bounds": [3, 2]}}, r"need lower < upper"),
    ({"frame_mass": {"distribution": "uniform", "bounds": ["x%", 2]}}, r"bounds\[0\]: expected a number"),
    ({"frame_mass": {"distribution": "uniform", "bounds": [1, 2], "std": 3}}, r"do not belong"),
    ({"frame_mass": {"distribution": "uniform", "bounds": [1, 2], "unit": "g"}}, r"unit: 'g'"),
    ({"ki": {"distribution": "uniform", "bounds": [-1, 1]}}, r"ki: bounds must not include 0"),
], ids=["unknown_key", "bad_distribution", "no_bounds", "negative_mass", "no_std", "inverted",
        "bad_percent", "stray_key", "wrong_unit", "ki_across_zero"])
def test_bad_uncertainty_file_errors(params, parameters, match):
    """Clear errors naming the file, the key and the value."""
    with pytest.raises(UncertaintyError, match=match) as exc:
        _spec(params, {"cl": 0.6}, parameters)
    assert str(exc.value).startswith("test.yaml: ")


def test_cli_robust_json(repo_root, tmp_path, capsys):
    """Item 6: `maglev robust --uncertainty FILE --samples N --seed S --json` with elasticities
    keyed by the vehicle file's keys."""
    from maglev_bringup.cli import main
    rc = main(["robust", "--uncertainty", str(repo_root / EXAMPLE), "--samples", "24", "--seed", "5",
               "--sobol-samples", "8", "--engine", "serial", "--json",
               "--plot", str(tmp_path / "cdf.png"), "--sobol-plot", str(tmp_path / "sobol.png"),
               "--tornado-plot", str(tmp_path / "tornado.png")])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for k in ("car_body_mass", "frame_mass", "secondary_stiffness", "secondary_damping",
              "coil_resistance", "coil_turns", "kp", "kd"):
        assert isinstance(d["elasticities"][k], float), k
    assert d["nominal"]["critical_speed_kmh"] == pytest.approx(518.9, abs=0.05)
    assert d["samples"] == 24 and d["seed"] == 5
    assert set(d["failure_probability"]) >= {"all", "dynamic_instability", "static_instability", "magnet_lock"}
    assert len(d["sobol"]["ST"]) == len(d["parameters"])
    for f in ("cdf.png", "sobol.png", "tornado.png"):
        assert (tmp_path / f).stat().st_size > 5000


def test_cli_robust_bad_file(tmp_path, capsys):
    from maglev_bringup.cli import main
    f = tmp_path / "u.yaml"
    f.write_text("parameters:\n  frame_mass: {distribution: uniform}\n")
    assert main(["robust", "--uncertainty", str(f), "--engine", "serial"]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and "frame_mass" in err and "bounds" in err


def test_a_study_too_large_for_memory_is_refused_up_front(params):
    """``--samples 1000000000000`` was killed for memory after 74 s: it is refused before any task
    is made or any engine used, with the estimate of the memory it would take."""
    from maglev_core.study.robust import MAX_STUDY_BYTES, study_bytes

    class Untouchable:
        def __getattr__(self, name):
            raise AssertionError(f"the engine was used ({name}) for a study that must be refused")
    spec = _spec(params, {"cl": 0.6, "kp": 1800, "kd": 200}, {"kp": {"distribution": "normal", "std": "1%"}})
    assert study_bytes(10**12, 1) > MAX_STUDY_BYTES > study_bytes(10**6, 14)
    with pytest.raises(UncertaintyError, match=r"1000000000000 samples of 1 parameters would hold about "
                                               r"32000\.0 GB"):
        robust_study(params, spec, 10**12, sobol=False, local=False, engine=Untouchable())
