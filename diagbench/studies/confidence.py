"""Binomial statistics of false alarms: Clopper-Pearson bounds of a proportion, and rates per hour.

What :mod:`~diagbench.studies.tune` states about ``k`` false alarms in ``n``
fault-free runs: the exact (Clopper-Pearson) interval and one-sided upper
bound of the per-run probability, and the rate per hour of driving it means
for runs of a given length (a Poisson process).
"""
from __future__ import annotations

import numpy as np

__all__ = ["clopper_pearson", "upper_bound", "rate_per_hour", "per_run_probability"]


def clopper_pearson(k, n, confidence: float = 0.95):
    """Two-sided Clopper-Pearson (exact binomial) interval of a proportion.

    Parameters
    ----------
    k : int or array of int
        Successes.
    n : int or array of int
        Trials (> 0).
    confidence : float
        Confidence level, e.g. 0.95.

    Returns
    -------
    lo, hi : float or ndarray
        Bounds of ``k / n``; 0 when ``k = 0`` and 1 when ``k = n``.

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 100)
    >>> round(float(hi), 4)
    0.0362
    """
    from scipy.stats import beta

    k, n = np.asarray(k, dtype=float), np.asarray(n, dtype=float)
    a = 1.0 - confidence
    with np.errstate(invalid="ignore", divide="ignore"):
        lo = np.where(k > 0, beta.ppf(a / 2, k, n - k + 1), 0.0)
        hi = np.where(k < n, beta.ppf(1 - a / 2, k + 1, n - k), 1.0)
    return (float(lo), float(hi)) if lo.ndim == 0 else (lo, hi)


def rate_per_hour(p, run_time: float):
    """Events per hour from a per-run probability (Poisson: ``p = 1 - exp(-rate T)``).

    Parameters
    ----------
    p : float or ndarray
        Probability of at least one event in a run.
    run_time : float
        Run length ``T`` [s].

    Returns
    -------
    float or ndarray
        Rate [1/h]; ``inf`` for ``p = 1``.
    """
    with np.errstate(divide="ignore"):
        return -np.log1p(-np.asarray(p, dtype=float)) / run_time * 3600.0


def per_run_probability(rate_si: float, run_time: float) -> float:
    """Probability of at least one event in a run of ``run_time`` at ``rate_si`` events per second (Poisson).

    Parameters
    ----------
    rate_si : float
        Events per second.
    run_time : float
        Run length [s].

    Returns
    -------
    float
        ``1 - exp(-rate_si * run_time)``.
    """
    return float(-np.expm1(-rate_si * run_time))


def upper_bound(k, n, confidence: float = 0.95):
    """One-sided Clopper-Pearson upper bound of a proportion (``k`` of ``n``) at ``confidence``.

    Parameters
    ----------
    k : int or array of int
    n : int or array of int
    confidence : float

    Returns
    -------
    float or ndarray
        1 when ``k = n``.
    """
    from scipy.stats import beta

    k, n = np.asarray(k, dtype=float), np.asarray(n, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        hi = np.where(k < n, beta.ppf(confidence, k + 1, n - k), 1.0)
    return float(hi) if hi.ndim == 0 else hi
