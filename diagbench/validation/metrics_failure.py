"""Where the model fails: failure intervals and their severity, errors by operating point and by frequency band.

The conventions (error = measurement minus model, NaN samples ignored,
intervals in time order with a severity rank) are those listed in
:mod:`diagbench.validation.metrics`, which re-exports these names.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ConfigError, DataError, closest
from diagbench.validation.metrics_signal import as_signal, check_same_length

__all__ = [
    "DEFAULT_BANDS", "failure_intervals", "severity_order", "binned_errors", "band_errors",
    "default_operating_points",
]

DEFAULT_BANDS = ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 5.0))


def failure_intervals(t, err, tolerance, min_duration: float = 0.0, merge_gap: float = 0.0) -> list[dict]:
    """Intervals where ``|err| > tolerance``.

    Boundaries are the crossing times of ``|err| - tolerance`` through zero, linearly
    interpolated between samples (the first/last sample when the interval touches the
    record end or a NaN).  Intervals whose failing samples are at most ``merge_gap``
    apart are merged; those shorter than ``min_duration`` are dropped.  NaN errors never fail.

    Parameters
    ----------
    t : array_like (N,)
        Times [s], increasing.
    err : array_like (N,)
        Error ``y - yhat``, SI.
    tolerance : float or array_like (N,)
        Allowed ``|err|`` (finite, ``>= 0``), in the unit of ``err``.
    min_duration : float
        Shortest interval kept [s].
    merge_gap : float
        Largest time between failing samples that still joins two intervals [s].

    Returns
    -------
    list of dict
        ``start, end, duration, n_samples, peak_abs_error, peak_error, peak_time``
        (times in [s]) and ``rank`` (1 = most severe, see :func:`severity_order`);
        the list is in time order.

    Raises
    ------
    ConfigError
        ``tolerance`` is negative or not finite.
    DataError
        ``t`` and ``err`` are not 1-D signals of the same length.

    Examples
    --------
    >>> import numpy as np
    >>> iv = failure_intervals(np.arange(6.0), np.array([0, 0, 2, 3, 0, 0.0]), 1.0)
    >>> [(round(i["start"], 3), round(i["end"], 3), i["n_samples"]) for i in iv]
    [(1.5, 3.667, 2)]
    """
    t, err = as_signal(t, "failure_intervals t"), as_signal(err, "failure_intervals err")
    check_same_length(t, err, "failure_intervals")
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), err.shape)
    if np.any(~np.isfinite(tol)) or np.any(tol < 0):
        raise ConfigError(f"tolerance: expected a finite value >= 0, got {tolerance!r}")
    margin = np.abs(err) - tol
    bad = np.isfinite(margin) & (margin > 0)
    d = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
    runs = list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))
    merged: list[list[int]] = []
    for s, e in runs:
        if merged and t[s] - t[merged[-1][1]] <= merge_gap:
            merged[-1][1] = e
        else:
            merged.append([s, e])

    def cross(i_out: int, i_in: int) -> float:
        if not (0 <= i_out < t.size) or not np.isfinite(margin[i_out]):
            return float(t[i_in])
        m0, m1 = margin[i_out], margin[i_in]
        return float(t[i_out] + (t[i_in] - t[i_out]) * (-m0) / (m1 - m0))

    out = []
    for s, e in merged:
        start, end = cross(s - 1, s), cross(e + 1, e)
        if end - start < min_duration:
            continue
        seg = np.where(bad[s:e + 1], np.abs(err[s:e + 1]), -np.inf)
        p = s + int(np.argmax(seg))
        out.append({"start": start, "end": end, "duration": end - start, "n_samples": int(bad[s:e + 1].sum()),
                    "peak_abs_error": float(abs(err[p])), "peak_error": float(err[p]), "peak_time": float(t[p])})
    for r, i in enumerate(severity_order(out), start=1):
        out[i]["rank"] = r
    return out


def severity_order(intervals) -> list[int]:
    """Indices of failure intervals, most severe first.

    Severity is the peak ``|error|``, then the duration (longer is worse); equal
    intervals keep their time order.  ``None`` (JSON null) counts as zero.

    Parameters
    ----------
    intervals : sequence of dict
        :func:`failure_intervals` (or their JSON form), with ``peak_abs_error``
        and ``duration``.

    Returns
    -------
    list of int
        Positions in ``intervals``, the worst first.

    Examples
    --------
    >>> severity_order([{"peak_abs_error": 1.0, "duration": 0.5}, {"peak_abs_error": 2.0, "duration": 0.1},
    ...                 {"peak_abs_error": 1.0, "duration": 0.9}])
    [1, 2, 0]
    """
    def key(i):
        iv = intervals[i]
        return (-(iv.get("peak_abs_error") or 0.0), -(iv.get("duration") or 0.0), i)

    return sorted(range(len(intervals)), key=key)


def binned_errors(err, operating_point: dict, bins: dict | None = None, n_default: int = 5) -> dict:
    """RMSE and bias of ``err`` binned by operating-point variables.

    Samples with a NaN error or variable, and values outside the edges, are not
    counted.

    Parameters
    ----------
    err : array_like (N,)
        Error ``y - yhat``, SI.
    operating_point : dict
        Name -> (N,) variable (e.g. ``abs_ay`` [m/s^2], ``speed`` [m/s],
        ``abs_steer_rate`` [rad/s]).
    bins : dict, optional
        Name -> increasing edges (at least two).  Bins are ``[lo, hi)``, the
        last ``[lo, hi]``.
    n_default : int
        Number of equal-width bins over its finite range for a variable
        without edges.

    Returns
    -------
    dict
        name -> list of ``{lo, hi, count, rmse, bias}`` (``rmse``/``bias`` NaN when empty).

    Raises
    ------
    ConfigError
        ``bins`` names an unknown variable or has bad edges.
    DataError
        A variable is not a 1-D signal of the length of ``err``.
    """
    err = as_signal(err, "binned_errors err")
    bins = dict(bins or {})
    for key in bins:
        if key not in operating_point:
            raise ConfigError(f"bins: unknown operating point '{key}'{closest(key, operating_point)}; "
                              f"expected one of {sorted(operating_point)}")
    out = {}
    for name, x in operating_point.items():
        x = as_signal(x, f"operating point '{name}'")
        check_same_length(x, err, f"operating point '{name}'")
        ok = np.isfinite(x) & np.isfinite(err)
        if name in bins:
            edges = np.asarray(bins[name], dtype=float)
            if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
                raise ConfigError(f"bins.{name}: expected at least two increasing edges, got {bins[name]!r}")
        elif ok.any():
            lo, hi = float(x[ok].min()), float(x[ok].max())
            edges = np.linspace(lo, hi if hi > lo else lo + 1.0, n_default + 1)
        else:
            edges = np.array([0.0, 1.0])
        idx = np.searchsorted(edges, x, side="right") - 1
        idx[x == edges[-1]] = edges.size - 2
        rows = []
        for b in range(edges.size - 1):
            e = err[ok & (idx == b)]
            rows.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "count": int(e.size),
                         "rmse": float(np.sqrt(np.mean(e * e))) if e.size else float("nan"),
                         "bias": float(np.mean(e)) if e.size else float("nan")})
        out[name] = rows
    return out


def band_errors(err, dt: float, bands=DEFAULT_BANDS) -> dict:
    """RMS of the error in frequency bands (FFT, Parseval).

    The error (NaN gaps filled by linear interpolation) is transformed with one
    ``rfft`` over the whole record (rectangular window, no detrending); the RMS in a
    band ``[lo, hi)`` [Hz] is the RMS of the inverse transform of the bins in the band.
    Bands partition the energy exactly: the squared band RMS values plus
    ``rmse_outside**2`` sum to ``rmse_total**2`` (when the bands do not overlap).  A
    band starting at 0 contains the bias.

    Parameters
    ----------
    err : array_like (N,)
        Error ``y - yhat``, SI, uniformly sampled.
    dt : float
        Sample period [s].
    bands : sequence of (lo, hi)
        Frequency bands [Hz], ``0 <= lo < hi``.

    Returns
    -------
    dict
        ``method, bands: [{lo, hi, rmse}], rmse_total, rmse_outside, n_interpolated``
        (RMS values in the unit of ``err``).

    Raises
    ------
    ConfigError
        A band is not ``0 <= lo < hi``.
    DataError
        The error is not 1-D or has no finite sample.
    """
    e = as_signal(err, "band_errors err")
    ok = np.isfinite(e)
    if not ok.any():
        raise DataError("band_errors: the error has no finite sample")
    idx = np.arange(e.size)
    e = np.where(ok, e, np.interp(idx, idx[ok], e[ok]))
    n = e.size
    spec = np.abs(np.fft.rfft(e)) ** 2
    w = np.full(spec.size, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    power = w * spec / n**2  # mean-square contribution of each rfft bin
    f = np.fft.rfftfreq(n, dt)
    used = np.zeros(f.size, dtype=bool)
    rows = []
    for band in bands:
        lo, hi = (float(v) for v in band)
        if not (0 <= lo < hi):
            raise ConfigError(f"bands: expected 0 <= lo < hi [Hz], got {band!r}")
        sel = (f >= lo) & (f < hi)
        used |= sel
        rows.append({"lo": lo, "hi": hi, "rmse": float(np.sqrt(power[sel].sum()))})
    return {"method": "fft", "bands": rows, "rmse_total": float(np.sqrt(power.sum())),
            "rmse_outside": float(np.sqrt(power[~used].sum())), "n_interpolated": int((~ok).sum())}


def default_operating_points(t, meas: dict, inputs: dict) -> dict:
    """``abs_ay``, ``speed`` and ``abs_steer_rate`` from whichever of meas / inputs holds them.

    Parameters
    ----------
    t : array_like (N,)
        Times [s].
    meas : dict
        Measured signals (``ay`` [m/s^2] is used, and ``speed``/``steer`` if there).
    inputs : dict
        Inputs (``speed`` [m/s], ``steer`` [rad]); they win over ``meas``.

    Returns
    -------
    dict
        Name -> (N,) array, only for the variables that can be formed:
        ``abs_ay`` [m/s^2], ``speed`` [m/s], ``abs_steer_rate`` [rad/s].
    """
    t = as_signal(t, "time")
    src = {**meas, **inputs}
    op = {}
    if "ay" in meas:
        op["abs_ay"] = np.abs(as_signal(meas["ay"], "ay"))
    if "speed" in src:
        op["speed"] = as_signal(src["speed"], "speed")
    if "steer" in src:
        op["abs_steer_rate"] = np.abs(np.gradient(as_signal(src["steer"], "steer"), t))
    return op
