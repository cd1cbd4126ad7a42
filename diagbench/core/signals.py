"""Canonical signal names and standard gravity: the one place they are declared.

Every stage (sensors, faults, observers, residuals, measurements, validation)
names the three inertial sensors by :data:`SENSORS`, in this order; arrays
with a sensor axis follow it.  Units are SI (``ay`` [m/s^2], rates [rad/s]),
signs ISO 8855 (left turn: ``ay``, ``yaw_rate`` > 0; roll rate positive right
side down).
"""
from __future__ import annotations

__all__ = ["G", "SENSORS", "SENSOR_DIMENSIONS"]

#: standard gravity [m/s^2]
G = 9.80665
#: the three inertial sensors, in the order of every sensor axis
SENSORS = ("ay", "yaw_rate", "roll_rate")
#: physical dimension of each sensor (for unit parsing, :mod:`diagbench.core.units`)
SENSOR_DIMENSIONS = {"ay": "acceleration", "yaw_rate": "angular_rate", "roll_rate": "angular_rate"}
