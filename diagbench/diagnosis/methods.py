"""Diagnosis methods: from steer, speed and the three sensors to residuals and decisions.

One entry point for simulated and measured signals alike
(:func:`run_diagnosis`), so ``run``, ``sweep``, ``tune`` and ``diagnose``
evaluate a method the same way, and one registry (:data:`METHODS`: a method
name -> how to build its observer bank and its residual evaluator) that they
all read.  Methods (``diagnosis: {method: ...}`` in a scenario):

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

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from diagbench.core.errors import ConfigError, closest
from diagbench.core.signals import SENSORS
from diagbench.diagnosis.adaptive import AdaptiveEvaluator
from diagbench.diagnosis.residuals import ThresholdEvaluator, residual_values

__all__ = ["METHODS", "Method", "EVALUATORS", "NAMED_EVALUATORS", "DiagnosisOutput", "method_of", "make_bank",
           "make_evaluator", "evaluator_of", "run_diagnosis", "evaluate"]

#: evaluator name -> class, the residual evaluators of every method
EVALUATORS = {ThresholdEvaluator.name: ThresholdEvaluator, AdaptiveEvaluator.name: AdaptiveEvaluator}
#: the evaluators ``diagnosis.evaluator`` can name (the paper method's; the robust method's is always ``adaptive``)
NAMED_EVALUATORS = (ThresholdEvaluator.name,)


def make_evaluator(kind: str, **kwargs):
    """Registry lookup of a residual evaluator by the name ``diagnosis.evaluator`` gives.

    Parameters
    ----------
    kind : str
        One of :data:`NAMED_EVALUATORS`.
    **kwargs
        Arguments of the evaluator's constructor.

    Returns
    -------
    ThresholdEvaluator
        Or another evaluator of :data:`NAMED_EVALUATORS`.

    Raises
    ------
    ConfigError
        Unknown ``kind``.
    """
    if kind not in NAMED_EVALUATORS:
        raise ConfigError(f"diagnosis.evaluator: unknown kind '{kind}'{closest(kind, NAMED_EVALUATORS)}; "
                          f"known: {sorted(NAMED_EVALUATORS)}")
    return EVALUATORS[kind](**kwargs)


def _paper_bank(vehicle, diagnosis, speed_range):
    from observers.bank import ObserverBank

    return ObserverBank(vehicle, diagnosis.poles, 1.0 / diagnosis.ecu_rate, speed_range=speed_range)


def _robust_bank(vehicle, diagnosis, speed_range):
    from observers.ekf import EKFBank

    return EKFBank(vehicle, 1.0 / diagnosis.ecu_rate, speed_range=speed_range, settings=diagnosis.robust,
                   linear=_paper_bank(vehicle, diagnosis, speed_range))


@dataclass(frozen=True)
class Method:
    """A diagnosis method of :data:`METHODS`: how to build its observer bank and its residual evaluator.

    Parameters
    ----------
    name : str
        ``diagnosis.method``.
    bank : callable
        ``bank(vehicle, diagnosis, speed_range)``: the observer bank (its ``run(measured, steer, speed)``
        gives the estimates, or estimates and their standard deviation).
    evaluator : callable
        ``evaluator(diagnosis)``: the residual evaluator (``evaluate(measured, estimates, std)``,
        ``scores(values, std)``).
    """

    name: str
    bank: Callable
    evaluator: Callable


#: diagnosis method name (``diagnosis.method``) -> :class:`Method`
METHODS = {
    "paper": Method("paper", _paper_bank,
                    lambda d: make_evaluator(d.evaluator, thresholds=d.thresholds, persistence=d.persistence)),
    "robust": Method("robust", _robust_bank, lambda d: AdaptiveEvaluator(d.thresholds, d.persistence, d.robust)),
}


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
    residuals : ResidualResult or None
        Residual values, bits, sums and decisions; None when the runs had their own thresholds
        (see :attr:`groups`).
    bank : object
        The observer bank that ran.
    groups : tuple of (list of int, ResidualResult)
        With per-run thresholds: the runs evaluated together (one group per distinct
        thresholds, in the order of their first run) and their residuals; else empty.
    scores : dict name -> ndarray (n, T), or None
        Each residual's score, the statistic whose crossing of a sensor's threshold (paper) or
        ``k_sigma`` (robust) sets the raw bit: ``|r|`` or ``(|r| - floor) / std``
        (:meth:`~diagbench.diagnosis.adaptive.AdaptiveEvaluator.scores`); None unless asked for.
    """

    estimates: np.ndarray
    std: np.ndarray | None
    residuals: object
    bank: object
    groups: tuple = ()
    scores: dict | None = None


def method_of(diagnosis) -> Method:
    """The :class:`Method` of a scenario's ``diagnosis``.

    Parameters
    ----------
    diagnosis : Diagnosis
        ``method`` (default ``paper``).

    Returns
    -------
    Method

    Raises
    ------
    ConfigError
        A method not in :data:`METHODS`.
    """
    m = getattr(diagnosis, "method", "paper")
    if m not in tuple(METHODS):  # a tuple: an unhashable value is refused, not a TypeError
        raise ConfigError(f"diagnosis.method: unknown method {m!r}{closest(str(m), METHODS)}; expected one of {list(METHODS)}")
    return METHODS[m]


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
    return method_of(diagnosis).bank(vehicle, diagnosis, speed_range)


def evaluator_of(diagnosis):
    """The residual evaluator of ``diagnosis.method`` with the diagnosis's settings.

    Parameters
    ----------
    diagnosis : Diagnosis

    Returns
    -------
    ThresholdEvaluator or AdaptiveEvaluator
    """
    return method_of(diagnosis).evaluator(diagnosis)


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
    return evaluator_of(diagnosis).evaluate(measured, estimates, std)


def _groups(diagnosis, thresholds) -> list:
    """(diagnosis, runs) per distinct per-run thresholds, in the order of their first run."""
    by: dict = {}
    for j, thr in enumerate(thresholds):
        by.setdefault(tuple(thr[k] for k in SENSORS), []).append(j)
    return [(dataclasses.replace(diagnosis, thresholds=dict(zip(SENSORS, thr))), idx) for thr, idx in by.items()]


def run_diagnosis(vehicle, diagnosis, steer, speed, measured, bank=None, thresholds=None,
                  scores: bool = False) -> DiagnosisOutput:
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
    thresholds : sequence of dict, optional
        Each run's own thresholds (sensor -> SI; a study's ``thresholds.<sensor>`` axis): the
        runs of equal thresholds are evaluated together (:attr:`DiagnosisOutput.groups`).
    scores : bool
        Also give each residual's score (:attr:`DiagnosisOutput.scores`, what ``tune`` reduces).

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
    res, groups = None, ()
    if thresholds is None:
        res = evaluate(diagnosis, y, est, std)
    else:
        groups = tuple((idx, evaluate(d, y[idx], est[idx], None if std is None else std[idx]))
                       for d, idx in _groups(diagnosis, thresholds))
    z = evaluator_of(diagnosis).scores(residual_values(y, est), std) if scores else None
    return DiagnosisOutput(est, std, res, bank, groups, z)
