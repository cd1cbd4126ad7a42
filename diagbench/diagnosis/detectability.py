"""Minimal detectable fault: the smallest sensor bias a diagnosis would isolate, from fault-free runs.

A constant bias ``b`` on sensor ``j`` adds exactly ``b`` to both residuals of
``j`` (they compare sensor ``j`` with observers that never see it), so at
each fault-free step the bias that sets both bits is::

    b_min[k] = max over the pair (limit[k] + |r0[k]|)

with ``r0`` the fault-free residual (signed, worst sign) and ``limit`` the fixed
threshold (paper) or the adaptive limit (robust).  The minimal detectable
fault of a condition is a high quantile of ``b_min`` over its time steps and
runs: a bias that large is isolated at that share of the instants.  Where the
fault-free residual itself crosses the limit, the method false-alarms and has
no meaningful detectable fault (NaN).

This assumes the faulty sensor does not feed back into its own residual pair,
which holds by construction of the observer structure; it ignores the
persistence for the bias itself (a bias is held for many samples) and the
observer ``j``'s own reaction (which only matters for the ``X`` entries of the
signature table).
"""
from __future__ import annotations

import numpy as np

from diagbench.diagnosis.residuals import RESIDUALS, SUMS
from diagbench.core.signals import SENSORS

__all__ = ["minimal_detectable_bias"]


def minimal_detectable_bias(result, sensor: str, quantile: float = 0.95, start: float = 0.0) -> float:
    """Minimal isolated bias [SI] of ``sensor`` from a fault-free batch (module docstring).

    Parameters
    ----------
    result : BatchResult
        Fault-free runs (any method).
    sensor : {'ay', 'yaw_rate', 'roll_rate'}
    quantile : float
        Share of the instants at which a bias of the returned size is isolated.
    start : float
        Ignore steps before this time [s] (the entry of a manoeuvre).

    Returns
    -------
    float
        The bias [SI]; NaN if a residual of the pair crosses its limit without a fault.
    """
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}")
    keep = result.t >= start
    if not keep.any():
        raise ValueError(f"start {start:g} s is after the end of the record ({result.t[-1]:g} s)")
    y = result.measured_array()
    idx = {s: i for i, s in enumerate(SENSORS)}
    need = None
    for name in SUMS[sensor]:
        meas, obs = RESIDUALS[name]
        r0 = np.abs(y[..., idx[meas]] - result.estimates[..., idx[obs], idx[meas]])[:, keep]
        lim = (result.residuals.limits[name][:, keep] if result.residuals.limits is not None
               else np.full(r0.shape, result.scenario.diagnosis.thresholds[meas]))
        if result.residuals.bits[name][:, keep].any():  # a bit set without a fault (persistence counted)
            return float("nan")
        b = lim + r0
        need = b if need is None else np.maximum(need, b)
    return float(np.quantile(need, quantile))
