"""The effects on the tyres and the body: tyre saturation and relaxation, a cornering-stiffness scale,
longitudinal load transfer and the roll bump stop.

Registered, in catalogue order, by :mod:`vehicle_models.effects.catalogue`.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from diagbench.core.signals import G
from vehicle_models.effects.registry import Effect, ParamSpec

__all__ = [
    "TireSaturation", "TireRelaxation", "CorneringStiffnessScale", "LongitudinalLoadTransfer",
    "axle_stiffness_scale", "RollBumpStop", "roll_stop_balance",
]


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
