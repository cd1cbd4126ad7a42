"""Model-versus-measurement metrics for ``diagbench compare`` (pure numpy / scipy).

Conventions used throughout
---------------------------
* The error is **measurement minus model**: ``err = y - yhat``; ``bias = mean(err)``.
* ``nrmse = ||y - yhat|| / ||y - mean(y)||`` and ``fit_percent = 100 (1 - nrmse)``,
  as MATLAB ``compare`` (NRMSE fit).  Undefined values (flat measurement) are NaN/inf
  in the Python results and ``null`` in :func:`compare_summary`.
* ``lag`` [s] is the shift ``L`` that maximises the correlation coefficient of
  ``y(t)`` with ``yhat(t + L)``: if ``yhat(t) = y(t - L)`` the result is ``+L``, so a
  **positive lag means the model is late** (lags the measurement).
* NaN anywhere (in ``y``, ``yhat``, an input) removes that sample from the sums; the
  number of samples used is reported.
* Residual analysis follows MATLAB ``resid``: normalised correlations at lags
  ``-M..M`` with 99 % bands.  ``cross[k]`` correlates ``e(t)`` with ``u(t - k)``:
  significance at ``k >= 0`` (past inputs) means dynamics from that input that the
  model does not describe (or a wrong delay); at ``k < 0`` (future inputs) it means
  feedback, e.g. the driver steering against the yaw response, and is not by itself
  a model error.  The residual here is the *simulation* error (an output-error
  model), so the independence test matters more than the whiteness test.
  Lags are given in samples (``lags``) and in seconds (``lags_s``).
* Failure intervals are listed in time order; ``rank`` (1 = worst) and
  ``worst_intervals`` (positions, worst first) give the severity order: the largest
  peak ``|err|`` first, then the longest.

The metrics of one signal (fit, lag, residual correlation) are in
:mod:`diagbench.validation.metrics_signal`, where it fails (intervals, errors
by operating point and band) in :mod:`diagbench.validation.metrics_failure`;
this module assembles them in :func:`compare_summary` and re-exports them.
"""
from __future__ import annotations

import math

import numpy as np

from diagbench.core.errors import ConfigError, DataError, closest
from diagbench.core.signals import SENSORS
from diagbench.validation.metrics_failure import (
    DEFAULT_BANDS, band_errors, binned_errors, default_operating_points, failure_intervals, severity_order,
)
from diagbench.validation.metrics_signal import (
    Z99, as_signal, check_same_length, estimate_lag, resid_correlation, signal_metrics,
)

__all__ = [
    "DEFAULT_BANDS",
    "OVERALL_SIGNALS",
    "Z99",
    "signal_metrics",
    "estimate_lag",
    "failure_intervals",
    "severity_order",
    "binned_errors",
    "band_errors",
    "resid_correlation",
    "default_operating_points",
    "compare_summary",
    "to_jsonable",
]

OVERALL_SIGNALS = SENSORS


def to_jsonable(obj):
    """Plain Python copy for JSON: numpy scalars/arrays -> float/int/list, NaN/inf -> None.

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples, arrays and scalars; other objects are
        returned unchanged.

    Returns
    -------
    object
        The copy; dict keys become ``str``, tuples and arrays become lists.

    Examples
    --------
    >>> import numpy as np
    >>> to_jsonable({"a": np.float64("nan"), "b": (np.int64(2), np.bool_(True))})
    {'a': None, 'b': [2, True]}
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def compare_summary(signals_meas: dict, signals_model: dict, t, inputs: dict, tolerance: dict, *,
                    operating_point: dict | None = None, bins: dict | None = None, bands=DEFAULT_BANDS,
                    max_lag: float = 0.5, max_lag_samples: int = 25, min_duration: float = 0.0,
                    merge_gap: float = 0.0) -> dict:
    """The ``compare.json`` structure for every signal of ``signals_model``.

    Parameters
    ----------
    signals_meas, signals_model : dict
        Name -> (N,) signal in SI; every model signal must be measured.
    t : array_like (N,)
        Uniformly sampled time [s] (at least 3 samples).
    inputs : dict
        Name -> (N,) inputs for the residual cross-correlation (e.g. steer, speed).
    tolerance : dict
        Name -> error tolerance (SI) of every compared signal, exactly the model's names.
    operating_point : dict, optional
        Name -> (N,) variable; default :func:`default_operating_points`.
    bins : dict, optional
        Bin edges per operating-point variable (:func:`binned_errors`).
    bands : sequence of (lo, hi)
        Frequency bands [Hz] (:func:`band_errors`).
    max_lag : float
        Largest shift for the lag [s] (:func:`estimate_lag`).
    max_lag_samples : int
        Largest lag of the residual correlations (:func:`resid_correlation`).
    min_duration, merge_gap : float
        Failure-interval options [s] (:func:`failure_intervals`).

    Returns
    -------
    dict
        ``signals``, ``overall_nrmse`` (mean nrmse over those of ay, yaw_rate, roll_rate
        compared), ``where_it_fails`` (per signal: ``tolerance``, ``intervals`` in time
        order, each with its ``rank``; ``worst_intervals``, the positions in ``intervals``
        most severe first (:func:`severity_order`); ``by_operating_point``, ``by_band``),
        ``residual_analysis`` (lags in samples and in seconds, ``lags_s``, from the
        median time step); plain JSON types, undefined numbers as ``None``.

    Raises
    ------
    DataError
        Bad or non-uniform time, a model signal that is not measured, or signals
        of another length.
    ConfigError
        ``tolerance`` misses a model signal or names an unknown one, or a bad option.
    """
    t = as_signal(t, "time")
    dt_all = np.diff(t)
    if t.size < 3 or not np.all(np.isfinite(t)) or np.any(dt_all <= 0):
        raise DataError("time: expected at least 3 finite, strictly increasing samples")
    dt = float(np.median(dt_all))
    if np.max(np.abs(dt_all - dt)) > 0.01 * dt:
        raise DataError(f"time: sampling is not uniform (median step {dt:g} s); resample the measurement first")
    for name in signals_model:
        if name not in signals_meas:
            raise DataError(f"model signal '{name}' is not in the measurement{closest(name, signals_meas)}")
        if name not in tolerance:
            raise ConfigError(f"tolerance: missing an entry for '{name}'")
    for name in tolerance:
        if name not in signals_model:
            raise ConfigError(f"tolerance: unknown signal '{name}'{closest(name, signals_model)}")
    if operating_point is None:
        operating_point = default_operating_points(t, signals_meas, inputs)
    res = {"signals": {}, "overall_nrmse": None, "where_it_fails": {}, "residual_analysis": {}}
    for name, model in signals_model.items():
        y, yhat = as_signal(signals_meas[name], name), as_signal(model, name)
        check_same_length(y, t, name)
        check_same_length(yhat, t, name)
        err = y - yhat
        res["signals"][name] = signal_metrics(y, yhat, dt, max_lag, name)
        ivs = failure_intervals(t, err, tolerance[name], min_duration, merge_gap)
        res["where_it_fails"][name] = {
            "tolerance": float(tolerance[name]),
            "intervals": ivs,
            "worst_intervals": severity_order(ivs),
            "by_operating_point": binned_errors(err, operating_point, bins),
            "by_band": band_errors(err, dt, bands),
        }
        res["residual_analysis"][name] = resid_correlation(err, inputs, dt, max_lag_samples)
    vals = [res["signals"][s]["nrmse"] for s in OVERALL_SIGNALS if s in res["signals"]]
    res["overall_nrmse"] = float(np.mean(vals)) if vals else None  # inf/NaN -> None below
    return to_jsonable(res)
