"""The effects on the steer path: the actuator's dead time and lag, and the steering system's compliance.

Registered, in catalogue order, by :mod:`vehicle_models.effects.catalogue`.
"""
from __future__ import annotations

import dataclasses

from vehicle_models.effects.registry import Effect, ParamSpec

__all__ = ["SteeringDeadTime", "SteeringLag", "SteeringCompliance"]


class SteeringDeadTime(Effect):
    """Pure delay between the measured steer and the tyres: ``delta_tyre(t) = delta(t - dead_time)``.

    Actuator, compliance or logger/bus latency.  A negative value means the
    logged steer lags the vehicle (the logger's latency, not physics).

    Parameters
    ----------
    dead_time : float
        Delay of the steer input [s], in [-0.3, 0.3] for the search.
    """

    name = "steering_dead_time"
    params = {"dead_time": ParamSpec("time", 0.05, -0.3, 0.3, 0.02, "pure delay of the steer input [s]")}
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"dead_time": (0.0, 0.01)}
    doc = ("A pure delay between the measured steer and the tyres (actuator, compliance, or logger/bus latency). "
           "A negative value means the logged steer lags the vehicle (the logger's latency, not physics).")
    observers = ("first-order Padé state in series with the steer input (a negative value, a logging artefact, "
                 "is not passed to the observers)")

    def input_delay(self) -> float:
        return self.values["dead_time"]


class SteeringLag(Effect):
    """First-order lag between steer and road-wheel angle: ``tau delta_tyre' = delta - delta_tyre``.

    Steering compliance or actuator bandwidth.

    Parameters
    ----------
    time_constant : float
        Lag time constant ``tau`` [s].
    """

    name = "steering_lag"
    params = {"time_constant": ParamSpec("time", 0.05, 0.001, 0.5, 0.03, "first-order lag of the steer input [s]")}
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"time_constant": (0.0, 0.01)}
    doc = "First-order lag between steer and road-wheel angle (steering compliance, actuator bandwidth)."
    observers = "one filter state in series with the steer input"

    def input_lag(self) -> float:
        return self.values["time_constant"]


class SteeringCompliance(Effect):
    """Steering-system elasticity: the road wheels lose ``compliance * F_yf`` of the steer angle.

    The effective front cornering stiffness is ``C_af / (1 + compliance C_af)``,
    why a fitted front stiffness comes out low on real cars.  Added to the
    vehicle's :attr:`~vehicle_models.component_params.SteeringParams.compliance`.

    Parameters
    ----------
    compliance : float
        Road-wheel angle lost per front axle lateral force [rad/N], >= 0.
    """

    name = "steering_compliance"
    params = {"compliance": ParamSpec("compliance", 2e-6, 0.0, 2e-5, 2e-6,
                                      "road-wheel angle lost per front lateral force [rad/N]")}
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"compliance": (0.0, 3e-7)}
    doc = ("Steering-system elasticity: the road wheels lose compliance * F_yf of the steer angle, so a fitted front "
           "cornering stiffness comes out low (C_af / (1 + compliance * C_af)) on real cars.")
    observers = "the effective front stiffness C_af / (1 + compliance * C_af) in A and B"

    def vehicle(self, v):
        s = v.steering
        return dataclasses.replace(v, steering=dataclasses.replace(s, compliance=s.compliance
                                                                   + self.values["compliance"]))
