"""What the calibration of a vehicle changes in a robust diagnosis of measured logs.

A vehicle file written by ``diagbench fit`` or ``explain`` carries its model's measured error
(``model_error:``, :mod:`vehicle_models.model_error`); the robust filters size their limits by
it (:class:`observers.ekf.EKFBank`).  Here: the real-driving states a log diagnosis turns on
(:func:`real_driving`), the warnings when the limits do not rest on a measured error or the
logs leave what it covers (:func:`calibration_warnings`), and the steps not judged beyond it
(:func:`beyond_calibration`).  Used by :func:`diagbench.diagnosis.logs.diagnose_inputs` and the
studies on logs.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

__all__ = ["BEYOND_HOLD", "real_driving", "calibration_warnings", "beyond_calibration"]

#: seconds without decisions after the log leaves the |a_y| its model error was calibrated on
BEYOND_HOLD = 1.0
#: what ``robust.beyond_calibration`` does there, in words
BEYOND_WORDS = {"widen": "their limits add the filters' default 3 % parameter uncertainty to the highest band's error",
                "suspend": "no decision is taken there (robust.beyond_calibration: suspend)",
                "extrapolate": "their limits use the nearest band's error alone"}


def real_driving(diagnosis):
    """``diagnosis`` with the robust filters' real-driving states on unless it sets ``robust.real_driving``.

    Measured logs hold what a simulation leaves out: a steer zero offset, the road's bank and
    crown, a_x through the manoeuvre (:data:`observers.real_driving.BIAS_STATES`).  The paper's method is
    returned as it is.

    Parameters
    ----------
    diagnosis : Diagnosis

    Returns
    -------
    Diagnosis
    """
    if getattr(diagnosis, "method", "paper") != "robust" or "real_driving" in diagnosis.robust:
        return diagnosis
    return replace(diagnosis, robust={**diagnosis.robust, "real_driving": True})


def calibration_warnings(vehicle, diagnosis, coverage=None) -> list:
    """What the robust method's limits rest on, when it is not a measured model error.

    Parameters
    ----------
    vehicle : VehicleParams
    diagnosis : Diagnosis
    coverage : dict, optional
        ``outside_share`` (of the diagnosed samples whose logged ``|a_y|`` lies outside the
        calibrated bands, :meth:`~vehicle_models.model_error.ModelError.lookup`) and ``max_abs_ay``.

    Returns
    -------
    list of str
        The robust method on a vehicle without ``model_error`` (and no ``robust.uncertainty``):
        the default uncertainty is used; logs beyond the calibrated ``|a_y|``.
    """
    if getattr(diagnosis, "method", "paper") != "robust":
        return []
    out = []
    me = getattr(vehicle, "model_error", None)
    if me is None or diagnosis.robust.get("use_model_error") is False:
        if "uncertainty" not in diagnosis.robust:
            out.append("the vehicle has no measured model_error: the robust limits use the default 3 % parameter "
                       "uncertainty, which knows nothing of how well this model matches this car; calibrate it "
                       "with `diagbench fit` or `diagbench explain` on a log of the car (they write model_error "
                       "into the vehicle file), or set diagnosis.robust.uncertainty")
        return out
    cov = coverage or {}
    policy = diagnosis.robust.get("beyond_calibration", "widen")
    if cov.get("outside_share", 0.0) > 0.0:
        out.append(f"{100 * cov['outside_share']:.1f} % of the diagnosed samples lie outside the |a_y| bands the "
                   f"model error was measured in ({me.source or 'model_error'}: up to {me.max_abs_ay:g} "
                   f"m/s^2; the logs reach {cov['max_abs_ay']:.2f} m/s^2): {BEYOND_WORDS[policy]}; "
                   "calibrate on a log that reaches these regimes")
    return out


def beyond_calibration(vehicle, diagnosis, abs_ay, rate: float):
    """The ECU steps a calibrated robust diagnosis does not judge: beyond the |a_y| its model error covers.

    Where the log's |a_y| exceeds the highest band of the vehicle's ``model_error`` the model's
    error is not known.  By default (``robust.beyond_calibration: widen``) the filters add their
    default parameter uncertainty there (:class:`observers.ekf.EKFBank`); ``suspend`` takes no
    decision there and for :data:`BEYOND_HOLD` s after, while the filters recover, as a chassis
    controller suspends its diagnostics at the limit; ``extrapolate`` judges with the nearest
    band's error alone.

    Parameters
    ----------
    vehicle : VehicleParams
    diagnosis : Diagnosis
    abs_ay : ndarray (T,)
        The logged |a_y| of a piece [m/s^2].
    rate : float
        ECU rate [Hz].

    Returns
    -------
    ndarray (T,) of bool or None
        None when nothing is suspended (paper method, no ``model_error``, ``widen``, ``extrapolate``).
    """
    me = getattr(vehicle, "model_error", None)
    rob = getattr(diagnosis, "robust", {}) or {}
    if (getattr(diagnosis, "method", "paper") != "robust" or me is None or rob.get("use_model_error") is False
            or rob.get("beyond_calibration", "widen") != "suspend"):
        return None
    over = np.asarray(abs_ay, float) > me.max_abs_ay
    if not over.any():
        return None
    hold = int(round(BEYOND_HOLD * rate))
    return np.convolve(over.astype(float), np.ones(hold + 1))[:over.size] > 0
