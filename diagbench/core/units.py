"""Quantities with units at the edges, SI inside.

A quantity is written either as a bare number (already SI) or as a string
``"<number> <unit>"`` such as ``"12 deg/s"``, ``"85 km/h"`` or
``"0.5 m/s^2"``.  :func:`parse_quantity` checks the unit's dimension against
the one the key expects and returns the SI value.

Dimensions are exponent vectors over (m, kg, s, rad).  The radian is kept as a
dimension of its own so that ``"12 m/s"`` given for a yaw rate is an error
rather than a silent 12 rad/s.
"""
from __future__ import annotations

import math
import re
from typing import Any

from diagbench.core.errors import UnitError
from diagbench.core.signals import G

__all__ = ["DIMENSIONS", "parse_quantity", "parse_unit", "convert_to_si", "format_dimension"]

# (m, kg, s, rad)
_BASE = {
    "m": (1.0, (1, 0, 0, 0)),
    "mm": (1e-3, (1, 0, 0, 0)),
    "cm": (1e-2, (1, 0, 0, 0)),
    "km": (1e3, (1, 0, 0, 0)),
    "kg": (1.0, (0, 1, 0, 0)),
    "t": (1e3, (0, 1, 0, 0)),
    "s": (1.0, (0, 0, 1, 0)),
    "ms": (1e-3, (0, 0, 1, 0)),
    "min": (60.0, (0, 0, 1, 0)),
    "h": (3600.0, (0, 0, 1, 0)),
    "Hz": (1.0, (0, 0, -1, 0)),
    "kHz": (1e3, (0, 0, -1, 0)),
    "rad": (1.0, (0, 0, 0, 1)),
    "mrad": (1e-3, (0, 0, 0, 1)),
    "deg": (math.pi / 180.0, (0, 0, 0, 1)),
    "°": (math.pi / 180.0, (0, 0, 0, 1)),
    "N": (1.0, (1, 1, -2, 0)),
    "kN": (1e3, (1, 1, -2, 0)),
    "g": (G, (1, 0, -2, 0)),  # standard gravity, as used in vehicle dynamics
    "mph": (0.44704, (1, 0, -1, 0)),
    "kph": (1.0 / 3.6, (1, 0, -1, 0)),
    "%": (0.01, (0, 0, 0, 0)),
    "1": (1.0, (0, 0, 0, 0)),
}

#: Named dimensions used by the schemas.
DIMENSIONS: dict[str, tuple[int, int, int, int]] = {
    "dimensionless": (0, 0, 0, 0),
    "length": (1, 0, 0, 0),
    "mass": (0, 1, 0, 0),
    "time": (0, 0, 1, 0),
    "frequency": (0, 0, -1, 0),
    "speed": (1, 0, -1, 0),
    "acceleration": (1, 0, -2, 0),
    "jerk": (1, 0, -3, 0),
    "angle": (0, 0, 0, 1),
    "angular_rate": (0, 0, -1, 1),
    "angular_acceleration": (0, 0, -2, 1),
    "inertia": (2, 1, 0, 0),
    "force": (1, 1, -2, 0),
    "force_per_angle": (1, 1, -2, -1),
    "moment_per_angle": (2, 1, -2, -1),
    "moment_damping": (2, 1, -1, -1),
    "angle_per_angle": (0, 0, 0, 0),
    "compliance": (-1, -1, 2, 1),  # angle per force, rad/N (steering compliance)
    "noise_density_accel": (1, 0, -1.5, 0),
}

_SUPER = str.maketrans({"²": "^2", "³": "^3", "·": "*", "⋅": "*"})
_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def format_dimension(dim) -> str:
    """Human-readable name of a dimension vector.

    Parameters
    ----------
    dim : sequence of 4 numbers
        Exponents over (m, kg, s, rad).

    Returns
    -------
    str
        The name in :data:`DIMENSIONS` if there is one, else the exponents
        spelled out, e.g. ``"m^3 kg^0 s^0 rad^0"``.

    Examples
    --------
    >>> format_dimension((1, 0, -1, 0))
    'speed'
    """
    for name, vec in DIMENSIONS.items():
        if tuple(vec) == tuple(dim):
            return name
    return "m^%g kg^%g s^%g rad^%g" % tuple(dim)


def _a(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


def parse_unit(unit: str) -> tuple[float, tuple]:
    """Factor to SI and dimension of a unit string such as ``"deg/s"``.

    A unit is a product of base units (``m``, ``mm``, ``km``, ``kg``, ``s``,
    ``ms``, ``h``, ``Hz``, ``rad``, ``deg``, ``N``, ``g``, ``mph``, ``%``, ...) with optional integer or decimal powers
    (``m^2``, ``s-2``, ``²``), separated by ``*`` or spaces, with ``/`` dividing
    by everything after it; ``km/h``, ``Nm`` and ``""``/``"-"`` (dimensionless)
    are also accepted.

    Parameters
    ----------
    unit : str
        The unit, e.g. ``"deg/s"``, ``"m/s^2"``, ``"N*m/rad"``.

    Returns
    -------
    factor : float
        Multiply a value in ``unit`` by this to get SI.
    dimension : tuple of 4 numbers
        Exponents over (m, kg, s, rad).

    Raises
    ------
    UnitError
        A token is not a known unit.

    Examples
    --------
    >>> parse_unit("m/s^2")
    (1.0, (1, 0, -2, 0))
    >>> factor, dim = parse_unit("deg/s")
    >>> round(factor, 6), dim
    (0.017453, (0, 0, -1, 1))
    """
    text = unit.strip().translate(_SUPER)
    if text in ("", "-"):
        return 1.0, (0, 0, 0, 0)
    if text in ("km/h", "kmh", "kph"):
        return 1.0 / 3.6, (1, 0, -1, 0)
    if text in ("Nm", "N.m"):
        text = "N*m"
    text = text.replace("Nm/", "N*m/").replace("Nms/", "N*m*s/")
    factor, dim = 1.0, [0.0, 0.0, 0.0, 0.0]
    parts = text.split("/")
    for i, part in enumerate(parts):
        sign = 1 if i == 0 else -1
        for tok in re.split(r"[*\s]+", part.strip()):
            if not tok:
                continue
            m = re.fullmatch(r"([A-Za-z°%1]+)(?:\^?([-+]?\d+(?:\.\d+)?))?", tok)
            if not m or m.group(1) not in _BASE:
                raise UnitError(f"unknown unit '{tok}' in '{unit}'")
            f, d = _BASE[m.group(1)]
            p = float(m.group(2)) if m.group(2) else 1.0
            factor *= f ** (sign * p)
            for k in range(4):
                dim[k] += sign * p * d[k]
    return factor, tuple(int(x) if float(x).is_integer() else x for x in dim)


def convert_to_si(value: float, unit: str, dimension: str, where: str = "value") -> float:
    """Convert ``value`` given in ``unit`` to SI, checking it has ``dimension``.

    Parameters
    ----------
    value : float
        The number, in ``unit``.
    unit : str
        Its unit (see :func:`parse_unit`).
    dimension : str
        The expected dimension, a key of :data:`DIMENSIONS`.
    where : str
        Where the value came from (file and key), used in error messages.

    Returns
    -------
    float
        The value in SI units.

    Raises
    ------
    UnitError
        The unit is unknown or not of ``dimension``.
    KeyError
        ``dimension`` is not a key of :data:`DIMENSIONS`.

    Examples
    --------
    >>> round(convert_to_si(85, "km/h", "speed"), 4)
    23.6111
    """
    factor, dim = parse_unit(unit)
    want = DIMENSIONS[dimension]
    if tuple(dim) != tuple(want):
        # a plain angle may stand for an angle ratio (rad/rad) and vice versa
        raise UnitError(f"{where}: unit '{unit}' is {_a(format_dimension(dim))}, expected {_a(dimension)}")
    return float(value) * factor


def parse_quantity(value: Any, dimension: str, where: str = "value") -> float:
    """Parse a number or a ``"<number> <unit>"`` string into SI.

    A bare number is taken as already SI.

    Parameters
    ----------
    value : float, int or str
        ``12``, ``"12 deg/s"``, ``"85 km/h"``.
    dimension : str
        One of :data:`DIMENSIONS`.
    where : str
        Where the value came from (file and key), used in error messages.

    Returns
    -------
    float
        The finite value in SI units.

    Raises
    ------
    UnitError
        ``value`` is a bool, not a number or string, cannot be read as
        ``"<number> <unit>"``, has an unknown unit or one of another dimension,
        or is not finite.  The message starts with ``where``.

    Examples
    --------
    >>> round(parse_quantity("85 km/h", "speed"), 4)
    23.6111
    >>> round(parse_quantity("12 deg/s", "angular_rate"), 6)
    0.20944
    >>> parse_quantity(0.5, "acceleration")
    0.5
    >>> parse_quantity("12 m/s", "angular_rate", where="scenario.yaml.x")
    Traceback (most recent call last):
    ...
    diagbench.core.errors.UnitError: scenario.yaml.x: unit 'm/s' is a speed, expected an angular_rate
    """
    if isinstance(value, bool):
        raise UnitError(f"{where}: expected a number ({_a(dimension)}), got {value!r}")
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        m = _NUMBER.match(value)
        if not m:
            raise UnitError(f"{where}: cannot read {value!r} as a number with a unit (a {dimension})")
        try:
            out = convert_to_si(float(m.group(1)), m.group(2), dimension, where)
        except UnitError as err:
            msg = str(err)
            if not msg.startswith(where):
                msg = f"{where}: {msg}"
            raise UnitError(msg) from None
    else:
        raise UnitError(f"{where}: expected a number (a {dimension}), got {type(value).__name__}")
    if not math.isfinite(out):
        raise UnitError(f"{where}: value must be finite, got {value!r}")
    return out
