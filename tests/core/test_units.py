import math

import pytest

from diagbench.core.errors import UnitError
from diagbench.core.units import parse_quantity, parse_unit


@pytest.mark.parametrize(
    "text, dim, expected",
    [
        ("12 deg/s", "angular_rate", 12 * math.pi / 180),
        ("85 km/h", "speed", 85 / 3.6),
        ("0.5 m/s^2", "acceleration", 0.5),
        ("0.5 m/s²", "acceleration", 0.5),
        ("0.3 g", "acceleration", 0.3 * 9.80665),
        ("100 Hz", "frequency", 100.0),
        ("10 ms", "time", 0.01),
        ("1200 N*m/rad", "moment_per_angle", 1200.0),
        ("1200 Nm/rad", "moment_per_angle", 1200.0),
        ("3000 kg*m^2", "inertia", 3000.0),
        ("1 deg/s/s", "angular_acceleration", math.pi / 180),
        ("2 kN/deg", "force_per_angle", 2000 * 180 / math.pi),
        (42, "mass", 42.0),
    ],
)
def test_parse_quantity_to_si(text, dim, expected):
    assert parse_quantity(text, dim) == pytest.approx(expected, rel=1e-12)


def test_wrong_dimension_names_key_and_expectation():
    with pytest.raises(UnitError, match=r"maneuver.speed: unit 'kg' is a mass, expected a speed"):
        parse_quantity("85 kg", "speed", "maneuver.speed")


def test_angle_is_its_own_dimension():
    # a yaw rate given in m/s is an error, not 12 rad/s
    with pytest.raises(UnitError, match="expected an angular_rate"):
        parse_quantity("12 m/s", "angular_rate", "faults[0].magnitude")


@pytest.mark.parametrize("bad", ["fast", "12 furlongs", "nan", True, [1]])
def test_unreadable_values(bad):
    with pytest.raises(UnitError):
        parse_quantity(bad, "speed", "x")


def test_parse_unit_dimensions():
    f, d = parse_unit("km/h")
    assert f == pytest.approx(1 / 3.6) and d == (1, 0, -1, 0)
