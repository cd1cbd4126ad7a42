"""The catalogue of shipped effects, registered in catalogue order (the order of this file).

Each class is an :class:`~vehicle_models.effects.registry.Effect` registered
under its ``name`` in :data:`~vehicle_models.effects.registry.EFFECTS`;
:func:`~vehicle_models.effects.registry.effects_of` sorts by this order and
``explain`` tries its candidates in it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from diagbench.core.signals import G
from vehicle_models.effects.registry import Effect, ParamSpec, register

__all__ = [
    "SteeringDeadTime", "SteeringLag", "TireSaturation", "TireRelaxation", "AccelLeverArm", "RollGravity",
    "AccelHeight", "SensorBias", "SensorDelay", "SteeringCompliance", "CorneringStiffnessScale", "SteerOffset",
    "ImuMisalignment", "mount_rotation", "LongitudinalLoadTransfer", "axle_stiffness_scale", "RollBumpStop",
    "roll_stop_balance",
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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"dead_time": (0.0, 0.01)}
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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"time_constant": (0.0, 0.01)}
    doc = "First-order lag between steer and road-wheel angle (steering compliance, actuator bandwidth)."
    observers = "one filter state in series with the steer input"

    def input_lag(self) -> float:
        return self.values["time_constant"]


@register
class TireSaturation(Effect):
    """Nonlinear, load-sensitive Magic Formula tyres limited by friction.

    Replaces the linear cornering stiffness in the plant (nonlinear plant,
    :class:`~vehicle_models.component_params.TyreParams`); the observers keep the linear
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
    saturates_tyres = True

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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"relaxation_length": (0.0, 0.1)}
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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"x": (0.0, 0.15)}
    doc = "The accelerometer sits x metres ahead of the CG: a_y,meas = a_y + x * yaw acceleration."
    category = "sensor"
    #: the sensors it acts on (explain scores it there)
    signals = ("ay",)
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
    #: the sensors it acts on (explain scores it there)
    signals = ("ay",)
    observers = "output row of a_y: C_ay[roll] += g (small-angle form of g sin(roll))"

    def output_terms(self, m):
        m.C[..., 0, 3] += G

    def nonlinear_output(self, sig):
        sig["ay"] = sig["ay"] + G * np.sin(sig["roll"])
        sig["az"] = G * np.cos(sig["roll"])  # the body-z specific force (used by imu_misalignment)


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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"z": (0.0, 0.1)}
    doc = ("The accelerometer sits z metres above the roll axis: a_y,meas = a_y - z * roll acceleration "
           "(a point above the axis moves right when the body rolls right side down).")
    category = "sensor"
    #: the sensors it acts on (explain scores it there)
    signals = ("ay",)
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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"ay": (0.0, 0.05), "yaw_rate": (0.0, 0.00175), "roll_rate": (0.0, 0.00175)}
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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"ay": (0.0, 0.01), "yaw_rate": (0.0, 0.01), "roll_rate": (0.0, 0.01)}
    doc = ("Per-sensor latency: a positive value means the sensor reports late (bus, filtering, logger). Only "
           "differences between the channels and the steer are visible in a log.")
    category = "sensor"
    #: the sensors it acts on (explain scores it there)
    signals = ("ay", "roll_rate")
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
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"scale": (1.0, 0.03)}
    doc = ("Both cornering stiffnesses scaled by one factor: a wrong parameter rather than missing physics "
           "(use `diagbench fit` on the stiffnesses instead).")
    category = "parameter"
    refit_params = ("cornering_stiffness_front", "cornering_stiffness_rear")
    observers = "the scaled stiffnesses enter A and B directly"

    def vehicle(self, v):
        s = self.values["scale"]
        return dataclasses.replace(v, cornering_stiffness_front=v.cornering_stiffness_front * s,
                                   cornering_stiffness_rear=v.cornering_stiffness_rear * s)


@register
class SteerOffset(Effect):
    """Zero error of the steering sensor: the logged road-wheel angle reads ``delta_true + offset``.

    The model is driven by ``delta_meas - offset`` (before the dead time and
    lags of the steer path): :meth:`EffectChain.steer_series
    <vehicle_models.effects.chain.EffectChain.steer_series>` for a measured
    series, :class:`~vehicle_models.effects.chain.SteerPath` in a scenario (the
    actuator's angle is what the sensor reads), and the observers subtract the
    known offset from the steer measurement
    (:attr:`~vehicle_models.statespace.AugmentedModel.input_offset`).  With a
    linear model a constant input offset is a constant response: the yaw rate,
    for example, is biased by ``-G_r(v_x) offset`` in steady state, ``G_r`` the
    steady-state yaw-rate gain.

    The value is a **road-wheel** angle.  An offset read on the steering wheel
    (``theta_sw``) is ``theta_sw / steering.ratio`` here (a 15.5 ratio: 1 deg at
    the steering wheel is 0.065 deg = 1.13 mrad of road wheel); write it as such
    in the vehicle file, e.g. ``steer_offset: {offset: 0.065 deg}``.

    Parameters
    ----------
    offset : float
        Measured minus true road-wheel angle [rad], positive to the left (ISO),
        in [-2, 2] deg for the search.
    """

    name = "steer_offset"
    params = {"offset": ParamSpec("angle", 0.0, -0.035, 0.035, 0.0,
                                  "zero error of the road-wheel angle sensor, measured - true [rad road wheel]")}
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"offset": (0.0, 0.00087)}
    doc = ("Zero error of the steering sensor: the logged road-wheel angle reads delta_true + offset, so the model is "
           "driven by delta_meas - offset (a road-wheel angle: a steering-wheel offset divided by steering.ratio).")
    category = "sensor"
    observers = "known offset subtracted from the steer measurement before the observers use it (input_offset)"

    def input_offset(self) -> float:
        return self.values["offset"]


def mount_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """``R = R_z(yaw) R_y(pitch) R_x(roll)``: the sensor block's axes in body axes (ZYX, intrinsic).

    Column ``j`` of ``R`` is the sensor's axis ``j`` (x, y, z) written in the
    body frame (ISO 8855: x forward, y left, z up); a body-frame vector ``v_B``
    reads ``R.T @ v_B`` in the sensor frame.  The same matrix as
    ``scipy.spatial.transform.Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()``.

    Parameters
    ----------
    yaw, pitch, roll : float
        Mounting angles [rad]: about the body z axis, then the once-turned y
        axis, then the twice-turned x axis.

    Returns
    -------
    (3, 3) array
    """
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


@register
class ImuMisalignment(Effect):
    """The sensor block is mounted turned by ``yaw, pitch, roll`` (ZYX) against the body axes.

    **Convention.**  ``R = R_z(yaw) R_y(pitch) R_x(roll)`` (:func:`mount_rotation`,
    intrinsic ZYX, ISO axes) takes sensor-frame coordinates to body-frame ones;
    the sensors read the body-frame vectors rotated into their frame,
    ``M = R^T``.  Positive yaw: the sensor's x axis points left of forward;
    positive pitch: its x axis points down (nose down); positive roll: its y
    axis points up (right side down, as a body roll).

    **Specific force.**  In body axes the accelerometer block sees
    ``f_B = (a_x, a_y, f_z)``: ``a_x = dv_x/dt`` (signal ``ax``), ``a_y`` the
    lateral signal as the measurement chain has it so far (with ``roll_gravity``
    it already holds ``+ g sin(phi)``), and ``f_z = g`` (gravity on the body z
    axis; ``g cos(phi)`` with ``roll_gravity``, which sets ``az``).  The lateral
    sensor is the sensor's y axis::

        a_y,meas = M[1,0] a_x + M[1,1] a_y + M[1,2] f_z
                 = (-cR sY + sR sP cY) a_x + (cR cY + sR sP sY) a_y + sR cP f_z
                 ~ a_y - yaw a_x + roll g                    (small angles)

    with ``cY = cos(yaw)``, ``sP = sin(pitch)``, ``cR = cos(roll)`` etc.

    so the effect adds only the rotation: the body's own roll reaches the
    accelerometer through ``roll_gravity`` (with both, ``a_y + g sin(phi) + g
    roll_mount``: the two angles add, ``g sin(phi + roll_mount)`` to first
    order).  Body pitch and the ``-v_y r`` part of the body-x acceleration are
    not modelled.

    **Angular rate.**  ``omega_B = (p, q, r)`` with ``q = 0`` (no pitch motion in
    the model); the roll-rate gyro is the sensor's x axis, the yaw-rate gyro
    its z axis::

        roll_rate,meas = M[0,0] p + M[0,2] r = cP cY p - sP r                    ~ p - pitch r
        yaw_rate,meas  = M[2,0] p + M[2,2] r = (sR sY + cR sP cY) p + cR cP r    ~ r + pitch p

    **Observers** (linear, exact in the angles): the output rows become
    ``T C``, ``T D`` and the offset ``T offset + (M[1,2] g, 0, 0)`` with
    ``T = [[M11, 0, 0], [0, M22, M20], [0, M02, M00]]`` (rows ``ay, yaw_rate,
    roll_rate``); the ``a_x`` term is left out (the lateral model has no
    longitudinal input: level running at constant speed).  At constant speed a
    roll mount angle is a constant ``a_y`` offset ``g sin(roll) cos(pitch)``
    (indistinguishable from ``sensor_bias.ay``); the yaw angle shows only
    while the car brakes or accelerates.

    Parameters
    ----------
    yaw, pitch, roll : float
        Mounting angles [rad], in [-10, 10] deg for the search.
    """

    name = "imu_misalignment"
    params = {
        "yaw": ParamSpec("angle", 0.0, -0.1745, 0.1745, 0.0, "mounting yaw of the sensor block (ZYX, first) [rad]"),
        "pitch": ParamSpec("angle", 0.0, -0.1745, 0.1745, 0.0, "mounting pitch, nose down positive (second) [rad]"),
        "roll": ParamSpec("angle", 0.0, -0.1745, 0.1745, 0.0, "mounting roll, right side down positive (third) [rad]"),
    }
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"yaw": (0.0, 0.0087), "pitch": (0.0, 0.0087), "roll": (0.0, 0.0087)}
    doc = ("The sensor block is mounted turned by yaw, pitch, roll (ZYX) against the body: a_y reads "
           "-yaw a_x + roll g more (small angles), the yaw-rate gyro + pitch * roll rate, the roll-rate gyro "
           "- pitch * yaw rate.")
    category = "sensor"
    observers = ("output rows rotated: C, D -> T C, T D with the mount rotation's rows, a_y offset += "
                 "g sin(roll) cos(pitch) (the a_x term is left out: level running)")

    def matrix(self) -> np.ndarray:
        """``M = R^T``: body-frame vector -> sensor-frame reading (see the class docstring)."""
        return mount_rotation(self.values["yaw"], self.values["pitch"], self.values["roll"]).T

    def output_terms(self, m):
        M = self.matrix()
        T = np.array([[M[1, 1], 0.0, 0.0], [0.0, M[2, 2], M[2, 0]], [0.0, M[0, 2], M[0, 0]]])
        m.C = np.einsum("ij,...jk->...ik", T, m.C)
        m.D = np.einsum("ij,...jk->...ik", T, m.D)
        m.offset = T @ m.offset + np.array([M[1, 2] * G, 0.0, 0.0])

    def nonlinear_output(self, sig):
        M = self.matrix()
        fx, fy, fz = sig.get("ax", 0.0), sig["ay"], sig.get("az", G)
        p, r = sig["roll_rate"], sig["yaw_rate"]
        sig["ay"] = M[1, 0] * fx + M[1, 1] * fy + M[1, 2] * fz
        sig["roll_rate"] = M[0, 0] * p + M[0, 2] * r
        sig["yaw_rate"] = M[2, 0] * p + M[2, 2] * r


@register
class LongitudinalLoadTransfer(Effect):
    """Braking or accelerating moves load between the axles, and load-sensitive tyres change stiffness with it.

    Rigid-body pitch balance: the front axle load is ``F_zf = M g l_r / L - gain
    M a_x h_cg / L`` and the rear's ``F_zr = M g l_f / L + gain M a_x h_cg / L``
    (``a_x = dv_x/dt``; braking, ``a_x < 0``, loads the front).  With the tyre
    law of :mod:`vehicle_models.tyres` (wheel stiffness ``(C/2) r (1 - eps_c (r
    - 1))`` at the relative load ``r = F_z / F_z0``: linear in load, softened by
    the vehicle's ``tyres.stiffness_load_sensitivity`` ``eps_c``) the axle
    stiffnesses become::

        C_f(a_x) = C_f r_f (1 - eps_c (r_f - 1)),   r_f = 1 - gain a_x h_cg / (g l_r)
        C_r(a_x) = C_r r_r (1 - eps_c (r_r - 1)),   r_r = 1 + gain a_x h_cg / (g l_f)

    (:func:`axle_stiffness_scale`; to first order ``C_f (1 - (1 - eps_c) gain
    a_x h_cg / (g l_r))``): braking makes the car more oversteering.  The
    nonlinear plant moves the wheel loads at every step (its third input
    ``a_x``), so grip and stiffness both follow.  ``gain`` scales the rigid-body
    transfer (1: the CG height of the vehicle file is the pitch lever; a
    fitted value away from 1 says ``h_cg`` or the tyres' load sensitivity is off).

    Parameters
    ----------
    gain : float
        Factor on the transferred load ``M a_x h_cg / L`` [-], in [0, 3] for the search.
    """

    name = "longitudinal_load_transfer"
    params = {"gain": ParamSpec("dimensionless", 1.0, 0.0, 3.0, 1.0,
                                "factor on the rigid-body longitudinal load transfer M a_x h_cg / L [-]")}
    #: smallest sizes that matter (explain names nothing smaller)
    negligible = {"gain": (0.0, 0.2)}
    doc = ("Braking or accelerating moves load between the axles (dF_zf = -gain M a_x h_cg / L): with load-sensitive "
           "tyres the front cornering stiffness rises when braking and the rear's falls (the plant moves the wheel "
           "loads with a_x at every step).")
    observers = ("not passed: the observers keep the static-load stiffnesses (their lateral model has no a_x input; "
                 "the linear form scheduled on a_x is axle_stiffness_scale)")
    linear = False
    nonlinear = True

    def vehicle(self, v):
        return dataclasses.replace(v, pitch_transfer=v.pitch_transfer + self.values["gain"])

    def vehicle_at(self, v, ax):
        sf, sr = axle_stiffness_scale(v, ax, self.values["gain"])
        return dataclasses.replace(v, cornering_stiffness_front=v.cornering_stiffness_front * float(sf),
                                   cornering_stiffness_rear=v.cornering_stiffness_rear * float(sr),
                                   camber_thrust_front=v.camber_thrust_front * float(sf))


def axle_stiffness_scale(v, ax, gain: float = 1.0):
    """Factors ``(s_f, s_r)`` on the axle cornering stiffnesses at longitudinal acceleration ``ax``.

    The linear form of ``longitudinal_load_transfer`` (its class docstring):
    the tyre law's stiffness at the axle loads moved by ``gain M a_x h_cg / L``.
    The camber thrust of the front axle scales with ``s_f`` too (the plant's
    camber slip acts through the same tyre).

    Parameters
    ----------
    v : VehicleParams
    ax : float or array
        Longitudinal acceleration [m/s^2] (braking < 0).
    gain : float
        The effect's ``gain``.

    Returns
    -------
    s_f, s_r : float or array
    """
    ax = np.asarray(ax, dtype=float)
    eps = v.tyres.stiffness_load_sensitivity
    r_f = 1.0 - gain * ax * v.cg_height / (G * v.lr)
    r_r = 1.0 + gain * ax * v.cg_height / (G * v.lf)

    def scale(r):
        return r * np.maximum(1.0 - eps * (r - 1.0), 0.0)

    return scale(r_f), scale(r_r)


@register
class RollBumpStop(Effect):
    """Roll bump stop: beyond a roll angle the suspension stiffens (jounce bumpers, progressive springs).

    The roll moment of the suspension becomes::

        M_s(phi) = k_s phi + c_s p + K_b (|phi| - phi_0) sign(phi)   for |phi| > phi_0   (else k_s phi + c_s p)

    in the roll equation and in the lateral load transfer (split between the
    axles like ``k_s``).  Below ``phi_0`` the model is unchanged (the linear
    roll stiffness fitted in normal driving stays valid); at the limit of a
    1 g step steer or a sine with dwell (sedan: about 4.5 deg of roll) the
    stop caps the roll angle and cuts the roll-rate overshoot the linear
    suspension shows.  A stop was chosen over a cubic ``K_3 phi^3`` because
    it has no effect below ``phi_0``: it cannot trade against ``k_s`` or the
    roll damping on the small-amplitude part of a log.  Steady state under a
    constant ``a_y`` (roll balance ``M_s h_s (a_y + g phi) = M_s(phi)``)::

        phi = M_s h_s a_y / (k_s - M_s h_s g)                              below the stop
        phi = (M_s h_s a_y + K_b phi_0) / (k_s + K_b - M_s h_s g)           beyond it

    (``a_y = v_x r`` in steady state; the balance of :func:`roll_stop_balance`).

    Parameters
    ----------
    angle : float
        Roll angle ``phi_0`` at which the stop engages [rad], in [0.5, 8] deg for the search.
    stiffness : float
        Extra roll stiffness ``K_b`` beyond it [N m/rad], in [0, 2e6] for the search.
    """

    name = "roll_bump_stop"
    params = {
        "angle": ParamSpec("angle", 0.05, 0.0087, 0.14, 0.02, "roll angle at which the bump stop engages [rad]"),
        "stiffness": ParamSpec("moment_per_angle", 2e5, 0.0, 2e6, 2e5,
                               "extra roll stiffness beyond the stop angle [N m/rad]"),
    }
    doc = ("Roll bump stop: beyond |roll| > angle the suspension adds stiffness * (|roll| - angle) of roll moment "
           "(jounce bumpers at the limit); no effect below the angle.")
    observers = "not linear: zero below the stop angle, so the observers' small-roll linear model is unchanged"
    linear = False
    nonlinear = True

    def vehicle(self, v):
        return dataclasses.replace(v, roll_stop_angle=self.values["angle"],
                                   roll_stop_stiffness=v.roll_stop_stiffness + self.values["stiffness"])


def roll_stop_balance(v, ay, angle: float, stiffness: float):
    """Steady-state roll angle [rad] under a constant lateral acceleration ``ay`` with a roll bump stop.

    Solves ``M_s h_s (a_y + g phi) = k_s phi + K_b (|phi| - phi_0) sign(phi)``
    (the roll equation of :mod:`vehicle_models.plant` with ``p = p' = 0``).

    Parameters
    ----------
    v : VehicleParams
    ay : float or array
        Lateral acceleration [m/s^2].
    angle, stiffness : float
        ``phi_0`` [rad] and ``K_b`` [N m/rad].

    Returns
    -------
    float or array
    """
    ay = np.asarray(ay, dtype=float)
    mh = v.sprung_mass * v.roll_arm
    free = mh * ay / (v.roll_stiffness - mh * G)
    stopped = np.sign(ay) * (mh * np.abs(ay) + stiffness * angle) / (v.roll_stiffness + stiffness - mh * G)
    return np.where(np.abs(free) > angle, stopped, free)
