"""The catalogue of shipped effects, registered in catalogue order (the order of this file).

Each class is an :class:`~vehicle_models.effect_registry.Effect` registered
under its ``name`` in :data:`~vehicle_models.effect_registry.EFFECTS`;
:func:`~vehicle_models.effect_registry.effects_of` sorts by this order and
``explain`` tries its candidates in it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from diagbench.signals import G
from .effect_registry import Effect, ParamSpec, register

__all__ = [
    "SteeringDeadTime", "SteeringLag", "TireSaturation", "TireRelaxation", "AccelLeverArm", "RollGravity",
    "AccelHeight", "SensorBias", "SensorDelay", "SteeringCompliance", "CorneringStiffnessScale",
]


@register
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
    doc = ("A pure delay between the measured steer and the tyres (actuator, compliance, or logger/bus latency). "
           "A negative value means the logged steer lags the vehicle (the logger's latency, not physics).")
    observers = ("first-order Padé state in series with the steer input (a negative value, a logging artefact, "
                 "is not passed to the observers)")

    def input_delay(self) -> float:
        return self.values["dead_time"]


@register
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
    doc = "First-order lag between steer and road-wheel angle (steering compliance, actuator bandwidth)."
    observers = "one filter state in series with the steer input"

    def input_lag(self) -> float:
        return self.values["time_constant"]


@register
class TireSaturation(Effect):
    """Nonlinear, load-sensitive Magic Formula tyres limited by friction.

    Replaces the linear cornering stiffness in the plant (nonlinear plant,
    :class:`~vehicle_models.params.TyreParams`); the observers keep the linear
    tyres.

    Parameters
    ----------
    friction : float
        Tyre-road friction coefficient ``mu`` [-]; replaces the vehicle's
        ``friction``.
    """

    name = "tire_saturation"
    params = {"friction": ParamSpec("dimensionless", 1.0, 0.2, 1.5, 0.9, "tyre-road friction coefficient")}
    doc = "Nonlinear, load-sensitive Magic Formula tyres limited by friction, instead of linear cornering stiffness."
    observers = "not linear: the observers keep the linear tyres (their linearisation at straight running)"
    linear = False
    nonlinear = True

    def vehicle(self, v):
        return dataclasses.replace(v, friction=self.values["friction"])


@register
class TireRelaxation(Effect):
    """Tyre lateral force builds up over a rolling distance.

    The slip angles lag: ``(sigma / v_x) a' = alpha - a`` per axle, with time
    constant ``sigma / v_x``.

    Parameters
    ----------
    relaxation_length : float
        Relaxation length ``sigma`` [m].
    """

    name = "tire_relaxation"
    params = {"relaxation_length": ParamSpec("length", 0.5, 0.01, 3.0, 0.3, "tyre relaxation length [m]")}
    doc = "Tyre lateral force builds up over a rolling distance: slip angles lag with time constant sigma / v_x."
    observers = "two lagged-slip states (front, rear) in the body model, scheduled with speed"

    def relaxation_length(self) -> float:
        return self.values["relaxation_length"]


@register
class AccelLeverArm(Effect):
    """The accelerometer sits ``x`` ahead of the CG: ``a_y,meas = a_y + x r'``.

    ``r'`` is the yaw acceleration [rad/s^2].

    Parameters
    ----------
    x : float
        Accelerometer position ahead of the CG (ISO x, forward) [m].
    """

    name = "accel_lever_arm"
    params = {"x": ParamSpec("length", 0.0, -3.0, 3.0, 0.1, "accelerometer position ahead of the CG [m]")}
    doc = "The accelerometer sits x metres ahead of the CG: a_y,meas = a_y + x * yaw acceleration."
    category = "sensor"
    observers = "output row of a_y: C_ay += x * A[yaw_rate], D_ay += x * B[yaw_rate]"

    def output_terms(self, m):
        x = self.values["x"]
        m.C[..., 0, :] += x * m.A[..., 1, :]
        m.D[..., 0, :] += x * m.B[..., 1, :]

    def nonlinear_output(self, sig):
        sig["ay"] = sig["ay"] + self.values["x"] * sig["yaw_acc"]


@register
class RollGravity(Effect):
    """The accelerometer rolls with the body and also reads gravity: ``a_y,meas = a_y + g sin(phi)``.

    ``phi`` is the body roll angle [rad] (ISO, right side down positive).
    The observers use the small-angle form ``g phi``.  The effect has no
    parameters.
    """

    name = "roll_gravity"
    params = {}
    doc = "The accelerometer rolls with the body and also reads g sin(roll)."
    category = "sensor"
    observers = "output row of a_y: C_ay[roll] += g (small-angle form of g sin(roll))"

    def output_terms(self, m):
        m.C[..., 0, 3] += G

    def nonlinear_output(self, sig):
        sig["ay"] = sig["ay"] + G * np.sin(sig["roll"])


@register
class AccelHeight(Effect):
    """The accelerometer sits ``z`` above the roll axis: ``a_y,meas = a_y - z phi''``.

    ``phi''`` is the roll acceleration [rad/s^2]; a point above the axis moves
    right (-y) when the body rolls right side down.

    Parameters
    ----------
    z : float
        Accelerometer height above the roll axis (ISO z, up) [m].
    """

    name = "accel_height"
    params = {"z": ParamSpec("length", 0.0, -1.0, 1.5, 0.3, "accelerometer height above the roll axis [m]")}
    doc = ("The accelerometer sits z metres above the roll axis: a_y,meas = a_y - z * roll acceleration "
           "(a point above the axis moves right when the body rolls right side down).")
    category = "sensor"
    observers = "output row of a_y: C_ay -= z * A[roll_rate], D_ay -= z * B[roll_rate]"

    def output_terms(self, m):
        z = self.values["z"]
        m.C[..., 0, :] -= z * m.A[..., 2, :]
        m.D[..., 0, :] -= z * m.B[..., 2, :]

    def nonlinear_output(self, sig):
        sig["ay"] = sig["ay"] - self.values["z"] * sig["roll_acc"]


@register
class SensorBias(Effect):
    """Constant offsets of the three sensors: measured = true + bias.

    Parameters
    ----------
    ay : float
        Lateral accelerometer offset [m/s^2].
    yaw_rate, roll_rate : float
        Yaw-rate and roll-rate gyro offsets [rad/s].
    """

    name = "sensor_bias"
    params = {
        "ay": ParamSpec("acceleration", 0.0, -2.0, 2.0, 0.0, "a_y sensor offset [m/s^2]"),
        "yaw_rate": ParamSpec("angular_rate", 0.0, -0.2, 0.2, 0.0, "yaw-rate sensor offset [rad/s]"),
        "roll_rate": ParamSpec("angular_rate", 0.0, -0.2, 0.2, 0.0, "roll-rate sensor offset [rad/s]"),
    }
    doc = "Constant offsets of the three sensors (measured = true + bias)."
    category = "sensor"
    observers = "known offsets, subtracted from the measurements before the observers use them"

    def output_terms(self, m):
        m.offset = m.offset + np.array([self.values["ay"], self.values["yaw_rate"], self.values["roll_rate"]])

    def nonlinear_output(self, sig):
        for k in ("ay", "yaw_rate", "roll_rate"):
            sig[k] = sig[k] + self.values[k]


@register
class SensorDelay(Effect):
    """Per-sensor latency: ``y_meas(t) = y(t - latency)``.

    A positive value means the sensor reports late (bus, filtering, logger);
    only differences between the channels and the steer are visible in a log,
    so ``explain`` holds ``yaw_rate`` at 0 (:attr:`Effect.explain_fixed`).

    Parameters
    ----------
    ay, yaw_rate, roll_rate : float
        Latency of each sensor [s].
    """

    name = "sensor_delay"
    params = {
        "ay": ParamSpec("time", 0.0, -0.2, 0.2, 0.0, "a_y sensor latency [s]"),
        "yaw_rate": ParamSpec("time", 0.0, -0.2, 0.2, 0.0, "yaw-rate sensor latency [s]"),
        "roll_rate": ParamSpec("time", 0.0, -0.2, 0.2, 0.0, "roll-rate sensor latency [s]"),
    }
    doc = ("Per-sensor latency: a positive value means the sensor reports late (bus, filtering, logger). Only "
           "differences between the channels and the steer are visible in a log.")
    category = "sensor"
    observers = ("a first-order Padé state on each late sensor's output row; the other observers leave it "
                 "unobserved at its own pole -2/T (a negative value, a logging artefact, is not passed on)")
    #: a latency common to all channels is a steering dead time in a log: explain fits them relative to the gyro
    explain_fixed = {"yaw_rate": 0.0}

    def output_delays(self) -> dict:
        return {k: v for k, v in self.values.items() if abs(v) > 1e-9}


@register
class SteeringCompliance(Effect):
    """Steering-system elasticity: the road wheels lose ``compliance * F_yf`` of the steer angle.

    The effective front cornering stiffness is ``C_af / (1 + compliance C_af)``,
    why a fitted front stiffness comes out low on real cars.  Added to the
    vehicle's :attr:`~vehicle_models.params.SteeringParams.compliance`.

    Parameters
    ----------
    compliance : float
        Road-wheel angle lost per front axle lateral force [rad/N], >= 0.
    """

    name = "steering_compliance"
    params = {"compliance": ParamSpec("compliance", 2e-6, 0.0, 2e-5, 2e-6,
                                      "road-wheel angle lost per front lateral force [rad/N]")}
    doc = ("Steering-system elasticity: the road wheels lose compliance * F_yf of the steer angle, so a fitted front "
           "cornering stiffness comes out low (C_af / (1 + compliance * C_af)) on real cars.")
    observers = "the effective front stiffness C_af / (1 + compliance * C_af) in A and B"

    def vehicle(self, v):
        s = v.steering
        return dataclasses.replace(v, steering=dataclasses.replace(s, compliance=s.compliance
                                                                   + self.values["compliance"]))


@register
class CorneringStiffnessScale(Effect):
    """Both cornering stiffnesses scaled by one factor: ``C_af, C_ar -> scale C_af, scale C_ar``.

    A wrong parameter rather than missing physics (category ``parameter``:
    use ``diagbench fit`` on the stiffnesses instead).

    Parameters
    ----------
    scale : float
        Factor on both axle cornering stiffnesses [-].
    """

    name = "cornering_stiffness_scale"
    params = {"scale": ParamSpec("dimensionless", 1.0, 0.3, 3.0, 1.0, "factor on both cornering stiffnesses")}
    doc = ("Both cornering stiffnesses scaled by one factor: a wrong parameter rather than missing physics "
           "(use `diagbench fit` on the stiffnesses instead).")
    category = "parameter"
    refit_params = ("cornering_stiffness_front", "cornering_stiffness_rear")
    observers = "the scaled stiffnesses enter A and B directly"

    def vehicle(self, v):
        s = self.values["scale"]
        return dataclasses.replace(v, cornering_stiffness_front=v.cornering_stiffness_front * s,
                                   cornering_stiffness_rear=v.cornering_stiffness_rear * s)
