"""Canonical signal names, their display units and standard gravity: the one place they are declared.

Every stage (sensors, faults, observers, residuals, measurements, validation)
names the three inertial sensors by :data:`SENSORS`, in this order; arrays
with a sensor axis follow it.  Units are SI (``ay`` [m/s^2], rates [rad/s]),
signs ISO 8855 (left turn: ``ay``, ``yaw_rate`` > 0; roll rate positive right
side down).  Reports, figures and terminal lines show the sensors in the units
of :data:`DISPLAY_UNITS` (m/s² for ``ay``, deg/s for the rates).
"""
from __future__ import annotations

import math
from typing import NamedTuple

__all__ = ["G", "SENSORS", "SENSOR_DIMENSIONS", "DisplayUnit", "DISPLAY_UNITS"]

#: standard gravity [m/s^2]
G = 9.80665
#: the three inertial sensors, in the order of every sensor axis
SENSORS = ("ay", "yaw_rate", "roll_rate")
#: physical dimension of each sensor (for unit parsing, :mod:`diagbench.core.units`)
SENSOR_DIMENSIONS = {"ay": "acceleration", "yaw_rate": "angular_rate", "roll_rate": "angular_rate"}


class DisplayUnit(NamedTuple):
    """The unit a sensor signal is shown in, and the factors between SI and it.

    Attributes
    ----------
    unit : str
        The unit in reports and figures (``"m/s²"``, ``"deg/s"``).
    ascii : str
        The same unit in ASCII (``"m/s^2"``): YAML snippets and terminal lines
        (:func:`~diagbench.core.units.parse_quantity` reads it back).
    scale : float
        SI value times ``scale`` = the value in ``unit`` (``180 / pi`` for deg/s).
    to_si : float
        A value in ``unit`` times ``to_si`` = the SI value (``pi / 180`` for deg/s).
    """

    unit: str
    ascii: str
    scale: float
    to_si: float


#: display unit of each sensor signal (:class:`DisplayUnit`)
DISPLAY_UNITS = {
    "ay": DisplayUnit("m/s²", "m/s^2", 1.0, 1.0),
    "yaw_rate": DisplayUnit("deg/s", "deg/s", 180 / math.pi, math.pi / 180),
    "roll_rate": DisplayUnit("deg/s", "deg/s", 180 / math.pi, math.pi / 180),
}
