"""Parameter file validation: errors name the file, the key and the expected unit."""
import copy

import pytest
import yaml

from maglev_core.model.params import ParameterError, default_vehicle_file, load_vehicle_params


@pytest.fixture
def data():
    return yaml.safe_load(default_vehicle_file().read_text())


def _write(tmp_path, data):
    f = tmp_path / "vehicle.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def test_default_file_holds_errata_values():
    p = load_vehicle_params()
    assert (p.m_b, p.I_b, p.k_s, p.g) == (3000.0, 2400.0, 2.0e5, 9.8)
    assert (p.m_c, p.I_c, p.c_s) == (39000.0, 175450.0, 1.0e4)
    assert p.l_c == (9.288, 3.096, -3.096, -9.288)
    assert (p.A_v, p.L_ref, p.rho) == (11.86, 4.1, 1.225)


def test_missing_key(tmp_path, data):
    del data["vehicle"]["frame_mass"]
    f = _write(tmp_path, data)
    with pytest.raises(ParameterError) as e:
        load_vehicle_params(f)
    msg = str(e.value)
    assert str(f) in msg and "vehicle.frame_mass" in msg and "kg" in msg and "missing" in msg


def test_non_numeric_value(tmp_path, data):
    data["magnet"]["coil_resistance"]["value"] = "0.61 ohm"
    f = _write(tmp_path, data)
    with pytest.raises(ParameterError) as e:
        load_vehicle_params(f)
    msg = str(e.value)
    assert str(f) in msg and "magnet.coil_resistance" in msg and "ohm" in msg


@pytest.mark.parametrize("section,key,unit", [("vehicle", "car_body_mass", "kg"),
                                               ("vehicle", "frame_pitch_inertia", "kg*m^2"),
                                               ("magnet", "nominal_gap", "m"),
                                               ("aero", "reference_height", "m")])
def test_non_positive_value(tmp_path, data, section, key, unit):
    data[section][key]["value"] = -1.0 if key != "nominal_gap" else 0.0
    f = _write(tmp_path, data)
    with pytest.raises(ParameterError) as e:
        load_vehicle_params(f)
    msg = str(e.value)
    assert f"{section}.{key}" in msg and "positive" in msg and f"in {unit}" in msg


def test_wrong_unit(tmp_path, data):
    data["vehicle"]["car_body_mass"]["unit"] = "t"
    f = _write(tmp_path, data)
    with pytest.raises(ParameterError, match=r"car_body_mass: unit is 't', expected 'kg'"):
        load_vehicle_params(f)


def test_wrong_list_length(tmp_path, data):
    data["vehicle"]["magnet_positions"]["value"] = [1.9, 1.1, -1.1]
    f = _write(tmp_path, data)
    with pytest.raises(ParameterError, match=r"magnet_positions: expected a list of 4 numbers in m"):
        load_vehicle_params(f)


def test_missing_section_and_file_and_bad_yaml(tmp_path, data):
    d = copy.deepcopy(data)
    del d["aero"]
    with pytest.raises(ParameterError, match="missing section 'aero'"):
        load_vehicle_params(_write(tmp_path, d))
    with pytest.raises(ParameterError, match="cannot read parameter file"):
        load_vehicle_params(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle: [unclosed\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_vehicle_params(bad)


def test_yaml_exponent_without_sign_is_caught(tmp_path, data):
    """PyYAML reads 2.0e5 (no exponent sign) as a string; the loader must say so, not crash."""
    text = default_vehicle_file().read_text().replace("value: 200000.0,", "value: 2.0e5,")
    f = tmp_path / "v.yaml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=r"secondary_stiffness: expected a number in N/m, got '2.0e5'"):
        load_vehicle_params(f)
