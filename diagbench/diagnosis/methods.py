"""Diagnosis methods: from steer, speed and the three sensors to residuals and decisions.

One entry point for simulated and measured signals alike
(:func:`run_diagnosis`), so ``run``, ``sweep`` and ``diagnose`` evaluate a
method the same way.  Methods (``diagnosis: {method: ...}`` in a scenario):

``paper`` (default)
    The study's method: one speed-scheduled Luenberger observer per sensor on
    the linear 3-DOF model (:class:`observers.bank.ObserverBank`), fixed
    thresholds (:class:`diagbench.diagnosis.residuals.ThresholdEvaluator`).
``robust``
    One extended Kalman filter per sensor on the nonlinear plant model
    (Magic Formula tyres, :class:`observers.ekf.EKFBank`) and adaptive
    thresholds from each estimate's own uncertainty plus a model-error
    envelope (:class:`diagbench.diagnosis.adaptive.AdaptiveEvaluator`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diagbench.core.errors import ConfigError, closest

__all__ = ["METHODS", "DiagnosisOutput", "make_bank", "run_diagnosis", "evaluate"]

#: diagnosis method names (``diagnosis.method``)
METHODS = ("paper", "robust")


@dataclass
class DiagnosisOutput:
    """What a diagnosis method produced for ``n`` runs of ``T`` ECU steps.

    Parameters
    ----------
    estimates : ndarray (n, T, 3, 3)
        ``[run, step, observer, output]`` [SI] (both in :data:`~diagbench.core.signals.SENSORS` order).
    std : ndarray (n, T, 3, 3) or None
        The residuals' standard deviation [SI] (robust method: estimate uncertainty plus the
        compared sensor's noise), None for the paper's.
    residuals : ResidualResult
        Residual values, bits, sums and decisions.
    bank : object
        The observer bank that ran.
    """

    estimates: np.ndarray
    std: np.ndarray | None
    residuals: object
    bank: object


def _method(diagnosis) -> str:
    m = getattr(diagnosis, "method", "paper")
    if m not in METHODS:
        raise ConfigError(f"diagnosis.method: unknown method {m!r}{closest(str(m), METHODS)}; expected one of {list(METHODS)}")
    return m


def make_bank(vehicle, diagnosis, speed_range):
    """The observer bank of ``diagnosis.method`` for ``vehicle`` over ``speed_range``.

    Parameters
    ----------
    vehicle : VehicleParams
    diagnosis : Diagnosis
        A scenario's ``diagnosis`` (``method``, ``poles``, ``ecu_rate``, ...).
    speed_range : (float, float)
        Lowest and highest speed [m/s] the signals reach.

    Returns
    -------
    ObserverBank or EKFBank

    Raises
    ------
    ConfigError, ObservabilityError
        The bank cannot be built for that vehicle and speed range.
    """
    from observers.bank import ObserverBank

    bank = ObserverBank(vehicle, diagnosis.poles, 1.0 / diagnosis.ecu_rate, speed_range=speed_range)
    if _method(diagnosis) == "robust":
        from observers.ekf import EKFBank

        return EKFBank(vehicle, 1.0 / diagnosis.ecu_rate, speed_range=speed_range, settings=diagnosis.robust,
                       linear=bank)
    return bank


def evaluate(diagnosis, measured: np.ndarray, estimates: np.ndarray, std: np.ndarray | None = None):
    """Residuals and decisions of ``diagnosis`` from measurements and estimates.

    Parameters
    ----------
    diagnosis : Diagnosis
    measured : ndarray (n, T, 3)
        Sensor values [SI], :data:`~diagbench.core.signals.SENSORS` order.
    estimates : ndarray (n, T, 3, 3)
        ``[run, step, observer, output]`` [SI].
    std : ndarray (n, T, 3, 3), optional
        The residuals' standard deviation (robust method; required there).

    Returns
    -------
    ResidualResult
    """
    from diagbench.diagnosis.residuals import make_evaluator

    if _method(diagnosis) == "robust":
        from diagbench.diagnosis.adaptive import AdaptiveEvaluator

        return AdaptiveEvaluator(diagnosis.thresholds, diagnosis.persistence, diagnosis.robust).evaluate(
            measured, estimates, std)
    ev = make_evaluator(diagnosis.evaluator, thresholds=diagnosis.thresholds, persistence=diagnosis.persistence)
    return ev.evaluate(measured, estimates)


def run_diagnosis(vehicle, diagnosis, steer, speed, measured, bank=None) -> DiagnosisOutput:
    """Run ``diagnosis`` on steer, speed and sensor signals (simulated or measured).

    Parameters
    ----------
    vehicle : VehicleParams
        The vehicle model of the observers.
    diagnosis : Diagnosis
        A scenario's ``diagnosis``.
    steer, speed : array_like (n, T)
        Front road-wheel angle [rad] and speed [m/s] at the ECU rate.
    measured : array_like (n, T, 3)
        Sensor values [SI], :data:`~diagbench.core.signals.SENSORS` order.
    bank : observer bank, optional
        A bank from :func:`make_bank` (built here if not given).

    Returns
    -------
    DiagnosisOutput

    Raises
    ------
    ConfigError, ObservabilityError
        As for :func:`make_bank`; a speed outside the bank's range.
    """
    steer = np.asarray(steer, dtype=float)
    speed = np.asarray(speed, dtype=float)
    y = np.asarray(measured, dtype=float)
    if bank is None:
        bank = make_bank(vehicle, diagnosis, (float(np.min(speed)), float(np.max(speed))))
    out = bank.run(y, steer, speed)
    est, std = (out if isinstance(out, tuple) else (out, None))
    res = evaluate(diagnosis, y, est, std)
    return DiagnosisOutput(est, std, res, bank)
