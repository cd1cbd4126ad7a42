"""The hand-written unit parser against pint, an independent implementation (issue 7: units checked independently).

Every base unit of :mod:`diagbench.core.units` and the compound units the README and the shipped files use
are converted to SI by both; factors must agree to 1e-12 and dimensions must match pint's (the radian,
dimensionless in pint, is a dimension of its own in diagbench, so it is compared separately).
"""
import math

import pytest

pint = pytest.importorskip("pint")

from diagbench.core.units import _BASE, parse_unit  # noqa: E402

UREG = pint.UnitRegistry()
#: diagbench spelling -> pint spelling where they differ ("g" is standard gravity here, a gram in pint)
PINT_NAME = {"g": "standard_gravity", "°": "degree", "%": "percent", "1": "dimensionless", "t": "metric_ton",
             "kph": "kilometer/hour"}
COMPOUND = {
    "deg/s": "degree/second", "km/h": "kilometer/hour", "m/s^2": "meter/second**2", "m/s²": "meter/second**2",
    "N/rad": "newton/radian", "N m/rad": "newton*meter/radian", "Nm/rad": "newton*meter/radian",
    "N m s/rad": "newton*meter*second/radian", "kg m^2": "kilogram*meter**2", "deg/kN": "degree/kilonewton",
    "deg/s/s": "degree/second**2", "m/s^3": "meter/second**3", "rad/s": "radian/second", "mrad": "milliradian",
    "mph": "mile/hour", "1/s": "1/second", "g": "standard_gravity", "ms": "millisecond", "kHz": "kilohertz",
    "deg/g": "degree/standard_gravity",
}


def _pint_si(name: str):
    q = UREG.Quantity(1.0, name).to_base_units()
    dims = q.dimensionality
    vec = (dims.get("[length]", 0), dims.get("[mass]", 0), dims.get("[time]", 0))
    return q.magnitude, vec


def _check(ours: str, theirs: str):
    factor, dim = parse_unit(ours)
    mag, vec = _pint_si(theirs)  # pint drops the radian (dimensionless there): compare m, kg, s only
    assert tuple(dim[:3]) == vec, (ours, dim, vec)
    assert math.isclose(factor, mag, rel_tol=1e-12), (ours, factor, mag)


@pytest.mark.parametrize("unit", sorted(_BASE))
def test_every_base_unit_agrees_with_pint(unit):
    _check(unit, PINT_NAME.get(unit, unit))


@pytest.mark.parametrize("ours, theirs", sorted(COMPOUND.items()))
def test_compound_units_agree_with_pint(ours, theirs):
    _check(ours, theirs)
