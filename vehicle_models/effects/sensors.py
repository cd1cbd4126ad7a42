"""The effects of the measurement chain: the accelerometer's position and mounting, roll gravity, sensor
biases and latencies, and the steer sensor's zero error.

Registered, in catalogue order, by :mod:`vehicle_models.effects.catalogue`.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.signals import G
from vehicle_models.effects.registry import Effect, ParamSpec

__all__ = [
    "AccelLeverArm", "RollGravity", "AccelHeight", "SensorBias", "SensorDelay", "SteerOffset", "mount_rotation",
    "ImuMisalignment",
]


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
