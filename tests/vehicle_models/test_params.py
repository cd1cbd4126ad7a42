import copy

import pytest
import yaml

from diagbench.core.errors import ConfigError
from vehicle_models.params import VEHICLE_FIELDS, load_vehicle, shipped_vehicles, vehicle_from_dict


@pytest.fixture()
def sedan_dict():
    return yaml.safe_load(shipped_vehicles()["sedan"].read_text())


def test_shipped_vehicles_load_and_round_trip():
    names = shipped_vehicles()
    assert {"sedan", "suv"} <= set(names)
    for name in names:
        v = load_vehicle(name)
        again = vehicle_from_dict(v.to_dict(), "round-trip")
        for key in VEHICLE_FIELDS:
            assert getattr(again, key) == pytest.approx(getattr(v, key))
        assert again.steering == v.steering and again.tyres == v.tyres


def test_units_in_vehicle_file(sedan_dict):
    sedan_dict["steering"]["max_rate"] = "60 deg/s"
    v = vehicle_from_dict(sedan_dict)
    assert v.steering.max_rate == pytest.approx(1.0471975511965976)


def test_unknown_key_names_key_and_closest(sedan_dict):
    sedan_dict["cornering_stifness_front"] = sedan_dict.pop("cornering_stiffness_front")
    with pytest.raises(ConfigError, match=r"unknown key 'cornering_stifness_front' \(did you mean 'cornering_stiffness_front'\?\)"):
        vehicle_from_dict(sedan_dict, "car.yaml")


def test_unknown_key_in_section(sedan_dict):
    sedan_dict["steering"]["ratoi"] = 15
    with pytest.raises(ConfigError, match=r"car.yaml.steering: unknown key 'ratoi' \(did you mean 'ratio'\?\)"):
        vehicle_from_dict(sedan_dict, "car.yaml")


@pytest.mark.parametrize(
    "change, msg",
    [
        ({"mass": -1650}, r"car.yaml.mass: must be > 0"),
        ({"mass": "1650 m"}, r"car.yaml.mass: unit 'm' is a length, expected a mass"),
        ({"sprung_mass": 2000}, r"sprung_mass .* cannot exceed mass"),
        ({"roll_stiffness": 5000}, r"roll_stiffness .* must exceed sprung_mass\*roll_arm\*g"),
        ({"roll_arm": 0.9}, r"roll_arm .* exceeds cg_height"),
        ({"ixz": 2000}, r"ixz\^2 must be smaller"),
        ({"friction": 3.0}, r"car.yaml.friction: must be <= 2"),
    ],
)
def test_bad_values(sedan_dict, change, msg):
    d = copy.deepcopy(sedan_dict)
    d.update(change)
    with pytest.raises(ConfigError, match=msg):
        vehicle_from_dict(d, "car.yaml")


def test_missing_key(sedan_dict):
    del sedan_dict["izz"]
    with pytest.raises(ConfigError, match=r"car.yaml.izz: missing required key"):
        vehicle_from_dict(sedan_dict, "car.yaml")


def test_missing_vehicle_file(tmp_path):
    with pytest.raises(ConfigError, match=r"vehicle file not found"):
        load_vehicle("no_such_car.yaml", base=tmp_path)


def test_replace_revalidates():
    v = load_vehicle("sedan")
    assert v.replace(cornering_stiffness_front=1.1e5).cornering_stiffness_front == 1.1e5
    with pytest.raises(ConfigError):
        v.replace(sprung_mass=1e5)
