"""The parameters of a vehicle's components: tyres, steering actuator and sensors (with their vehicle-file
sections' schemas :data:`TYRE_FIELDS`, :data:`STEERING_FIELDS`, :data:`SENSOR_FIELDS`).

:class:`~vehicle_models.params.VehicleParams` holds one of each.
"""
from __future__ import annotations

from dataclasses import dataclass

from diagbench.core.schema import Field, read_mapping
from diagbench.core.signals import G, SENSORS

__all__ = ["TyreParams", "SteeringParams", "SensorSpec", "TYRE_FIELDS", "STEERING_FIELDS", "SENSOR_FIELDS",
           "SENSOR_NAMES"]

SENSOR_NAMES = SENSORS


@dataclass(frozen=True)
class TyreParams:
    """Simplified Magic Formula, per wheel, load sensitive.

    ``Fy = D sin(C atan(B a - E (B a - atan(B a))))`` with ``D = mu(Fz) Fz``
    and ``B C D`` the wheel's cornering stiffness at its load.  The load
    sensitivities act through ``1 - eps (Fz/Fz0 - 1)`` with ``Fz0`` the
    wheel's static load (:mod:`vehicle_models.tyres`).  The linear model does
    not use them (the nonlinear plant of ``tire_saturation`` does); the
    friction coefficient itself is :attr:`VehicleParams.friction`.

    Parameters
    ----------
    shape : float
        Magic Formula shape factor ``C`` [-], in [1, 1.99].
    curvature : float
        Magic Formula curvature factor ``E`` [-], in [-5, 0.99].
    stiffness_load_sensitivity : float
        ``eps_c`` [-]: relative drop of the wheel cornering stiffness per unit
        relative load change, in [0, 0.9].
    friction_load_sensitivity : float
        ``eps_mu`` [-]: relative drop of the friction coefficient per unit
        relative load change, in [0, 0.9].
    roll_stiffness_front_share : float
        Front axle's share of the total roll stiffness [-], in [0, 1]; splits
        the lateral load transfer between the axles.
    """

    shape: float = 1.3
    curvature: float = -0.5
    stiffness_load_sensitivity: float = 0.15
    friction_load_sensitivity: float = 0.05
    roll_stiffness_front_share: float = 0.55


TYRE_FIELDS = {
    "shape": Field("dimensionless", default=1.3, minimum=1.0, maximum=1.99, doc="Magic Formula C"),
    "curvature": Field("dimensionless", default=-0.5, minimum=-5.0, maximum=0.99, doc="Magic Formula E"),
    "stiffness_load_sensitivity": Field("dimensionless", default=0.15, minimum=0.0, maximum=0.9,
                                        doc="cornering stiffness drop per unit relative load change"),
    "friction_load_sensitivity": Field("dimensionless", default=0.05, minimum=0.0, maximum=0.9,
                                       doc="friction drop per unit relative load change"),
    "roll_stiffness_front_share": Field("dimensionless", default=0.55, minimum=0.0, maximum=1.0,
                                        doc="front share of roll stiffness (load transfer split)"),
}


@dataclass(frozen=True)
class SteeringParams:
    """Steering actuator from measurable quantities (road-wheel angle).

    Order as in vehicle_dynamics_sim: dead time -> angle limit -> low pass ->
    rate limit.  ``compliance`` is the steering system's elasticity: the
    road-wheel angle lost per newton of front lateral force.

    Parameters
    ----------
    ratio : float or None
        Steering-wheel to road-wheel ratio; None when the vehicle file does not
        give it (a ``steering_wheel`` log column then needs it from the mapping).
    dead_time : float
        Actuator dead time [s].
    time_constant : float
        Actuator first-order lag [s].
    max_angle : float
        Road-wheel angle limit [rad].
    max_rate : float
        Road-wheel rate limit [rad/s].
    compliance : float
        Road-wheel angle lost per front lateral force [rad/N], >= 0.
    """

    ratio: float | None = None
    dead_time: float = 0.0
    time_constant: float = 0.0
    max_angle: float = 0.6
    max_rate: float = 2.0
    compliance: float = 0.0


STEERING_FIELDS = {
    "ratio": Field("dimensionless", default=None, positive=True,
                   doc="steering-wheel to road-wheel ratio (none if not given: a steering_wheel log column needs it)"),
    "dead_time": Field("time", default=0.0, minimum=0.0, maximum=1.0, doc="actuator dead time [s]"),
    "time_constant": Field("time", default=0.0, minimum=0.0, maximum=2.0, doc="first-order lag [s]"),
    "max_angle": Field("angle", default=0.6, positive=True, doc="road-wheel angle limit [rad]"),
    "max_rate": Field("angular_rate", default=2.0, positive=True, doc="road-wheel rate limit [rad/s]"),
    "compliance": Field("compliance", default=0.0, minimum=0.0, maximum=1e-4,
                        doc="road-wheel angle lost per front lateral force [rad/N], e.g. '0.1 deg/kN'"),
}


@dataclass(frozen=True)
class SensorSpec:
    """One inertial sensor: white noise, constant bias, quantization, range.

    Values are in the sensor's SI unit: [m/s^2] for ``ay``, [rad/s] for
    ``yaw_rate`` and ``roll_rate``.  Applied in the order true -> + bias ->
    + white noise -> clip to +-range -> round to resolution
    (:mod:`diagbench.simulation.sensors`).

    Parameters
    ----------
    noise_std : float
        Standard deviation of the white noise per ECU sample, >= 0.
    bias : float
        Constant offset added to the true signal (measured = true + bias).
    resolution : float
        Quantization step, >= 0 (0: no quantization).
    range : float
        Measurement range, > 0: the output is clipped to ``[-range, range]``
        (``inf``: no clipping).
    """

    noise_std: float = 0.0
    bias: float = 0.0
    resolution: float = 0.0
    range: float = float("inf")


def _sensor_fields(dim: str, noise: float, res: float, rng: float) -> dict[str, Field]:
    return {
        "noise_std": Field(dim, default=noise, minimum=0.0, doc="white-noise standard deviation"),
        "bias": Field(dim, default=0.0, doc="constant offset"),
        "resolution": Field(dim, default=res, minimum=0.0, doc="quantization step (0 = none)"),
        "range": Field(dim, default=rng, positive=True, doc="output clipped to +-range"),
    }


SENSOR_FIELDS = {
    "ay": _sensor_fields("acceleration", 0.05, 0.01, 2.0 * G),
    "yaw_rate": _sensor_fields("angular_rate", 0.003, 0.0005, 1.3),
    "roll_rate": _sensor_fields("angular_rate", 0.003, 0.0005, 1.3),
}


def default_sensors() -> dict[str, SensorSpec]:
    """The default :class:`SensorSpec` of every sensor (the defaults of :data:`SENSOR_FIELDS`)."""
    return {k: SensorSpec(**read_mapping({}, f, "")) for k, f in SENSOR_FIELDS.items()}
