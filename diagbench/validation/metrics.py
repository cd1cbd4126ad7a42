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
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

from diagbench.errors import ConfigError, DataError, closest
from diagbench.signals import SENSORS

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

DEFAULT_BANDS = ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 5.0))
OVERALL_SIGNALS = SENSORS
Z99 = 2.58  # two-sided 99 % normal quantile, as MATLAB resid


def _vec(x, where: str) -> np.ndarray:
    """1-D float array; a leading batch axis of one is dropped."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 2 and a.shape[0] == 1:
        a = a[0]
    if a.ndim != 1 or a.size == 0:
        raise DataError(f"{where}: expected a non-empty 1-D signal (or a batch of one), got shape {a.shape}")
    return a


def _same_length(a: np.ndarray, b: np.ndarray, where: str) -> None:
    if a.shape != b.shape:
        raise DataError(f"{where}: signals have different lengths ({a.size} and {b.size})")


def estimate_lag(y, yhat, dt: float, max_lag: float = 0.5) -> tuple[float, bool]:
    """Lag [s] of ``yhat`` behind ``y`` (positive: model late); sub-sample by parabola.

    Means are removed; for each integer shift the correlation coefficient over the
    overlapping finite samples is used, so edge effects do not bias the estimate
    towards zero.

    Parameters
    ----------
    y : array_like (N,)
        Measurement (a leading batch axis of one is dropped).
    yhat : array_like (N,)
        Model output, same sampling.
    dt : float
        Sample period [s].
    max_lag : float
        Largest shift searched [s], either way.

    Returns
    -------
    lag : float
        Shift ``L`` [s] maximising the correlation of ``y(t)`` with ``yhat(t + L)``;
        NaN when no shift has a defined correlation (e.g. a flat signal).
    at_limit : bool
        True when the best shift is ``±max_lag`` (no interpolation, the true
        lag may be larger).

    Raises
    ------
    DataError
        A signal is empty or not 1-D.

    Examples
    --------
    A model 0.1 s late gives a positive lag:

    >>> import numpy as np
    >>> t = np.arange(0.0, 10.0, 0.01)
    >>> lag, at_limit = estimate_lag(np.sin(np.pi * t), np.sin(np.pi * (t - 0.1)), dt=0.01)
    >>> round(lag, 3), at_limit
    (0.1, False)
    """
    y, yhat = _vec(y, "lag"), _vec(yhat, "lag")
    n = y.size
    m = int(min(math.floor(max_lag / dt + 1e-9), n - 2))
    my, mh = np.isfinite(y), np.isfinite(yhat)
    if m < 0 or not my.any() or not mh.any():
        return float("nan"), False
    y0 = np.where(my, y - (y[my].mean()), 0.0)
    h0 = np.where(mh, yhat - (yhat[mh].mean()), 0.0)
    shifts = np.arange(-m, m + 1)
    rho = np.full(shifts.size, np.nan)
    for i, k in enumerate(shifts):
        t0, t1 = max(0, -k), min(n, n - k)
        a, b = y0[t0:t1], h0[t0 + k:t1 + k]
        den = math.sqrt(np.dot(a * a, mh[t0 + k:t1 + k]) * np.dot(b * b, my[t0:t1]))
        if den > 0:
            rho[i] = np.dot(a, b) / den
    if not np.isfinite(rho).any():
        return float("nan"), False
    i = int(np.nanargmax(rho))
    if i in (0, shifts.size - 1):
        return float(shifts[i] * dt), True
    r_m, r_0, r_p = rho[i - 1], rho[i], rho[i + 1]
    curv = r_m - 2.0 * r_0 + r_p
    delta = 0.0 if not (np.isfinite(curv) and curv < 0) else float(np.clip(0.5 * (r_m - r_p) / curv, -0.5, 0.5))
    return float((shifts[i] + delta) * dt), False


def signal_metrics(y, yhat, dt: float, max_lag: float = 0.5, name: str = "signal") -> dict:
    """Fit metrics of one signal, as MATLAB ``compare``.

    Samples where ``y`` or ``yhat`` is NaN are ignored.

    Parameters
    ----------
    y : array_like (N,)
        Measurement, SI.
    yhat : array_like (N,)
        Model output, SI.
    dt : float
        Sample period [s].
    max_lag : float
        Largest shift searched for the lag [s].
    name : str
        Signal name for error messages.

    Returns
    -------
    dict
        ``fit_percent, nrmse, rmse, max_abs_error, bias, lag, lag_at_limit, n_used,
        n_ignored`` (``bias = mean(y - yhat)``; ``lag`` see :func:`estimate_lag`).

    Raises
    ------
    DataError
        Not 1-D, different lengths, or no sample where both are finite.
    """
    y, yhat = _vec(y, name), _vec(yhat, name)
    _same_length(y, yhat, name)
    ok = np.isfinite(y) & np.isfinite(yhat)
    n = int(ok.sum())
    if n == 0:
        raise DataError(f"{name}: no sample where both the measurement and the model are finite")
    r, yv = y[ok] - yhat[ok], y[ok]
    num, den = float(np.linalg.norm(r)), float(np.linalg.norm(yv - yv.mean()))
    nrmse = num / den if den > 0 else (float("inf") if num > 0 else float("nan"))
    lag, at_limit = estimate_lag(y, yhat, dt, max_lag)
    return {
        "fit_percent": 100.0 * (1.0 - nrmse),
        "nrmse": nrmse,
        "rmse": float(np.sqrt(np.mean(r * r))),
        "max_abs_error": float(np.max(np.abs(r))),
        "bias": float(np.mean(r)),
        "lag": lag,
        "lag_at_limit": at_limit,
        "n_used": n,
        "n_ignored": int(y.size - n),
    }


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
    t, err = _vec(t, "failure_intervals t"), _vec(err, "failure_intervals err")
    _same_length(t, err, "failure_intervals")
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
    err = _vec(err, "binned_errors err")
    bins = dict(bins or {})
    for key in bins:
        if key not in operating_point:
            raise ConfigError(f"bins: unknown operating point '{key}'{closest(key, operating_point)}; "
                              f"expected one of {sorted(operating_point)}")
    out = {}
    for name, x in operating_point.items():
        x = _vec(x, f"operating point '{name}'")
        _same_length(x, err, f"operating point '{name}'")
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
    e = _vec(err, "band_errors err")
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


def _xcorr(a: np.ndarray, b: np.ndarray, ok: np.ndarray, m: int) -> np.ndarray:
    """Normalised ``sum_t a(t) b(t-k) / sqrt(sum a^2 sum b^2)`` for k = -m..m (biased, means removed)."""
    a0 = np.where(ok, a - a[ok].mean(), 0.0)
    b0 = np.where(ok, b - b[ok].mean(), 0.0)
    den = math.sqrt(float(np.dot(a0, a0)) * float(np.dot(b0, b0)))
    n = a0.size
    r = np.zeros(2 * m + 1)
    if den == 0:
        return r
    for i, k in enumerate(range(-m, m + 1)):
        r[i] = np.dot(a0[k:], b0[:n - k]) if k >= 0 else np.dot(a0[:n + k], b0[-k:])
    return r / den


def _allowed(n_lags: int) -> int:
    """Most lags a white residual leaves outside a 99 % band, at 99 % confidence (binomial)."""
    return int(stats.binom.ppf(0.99, n_lags, 0.01))


def resid_correlation(e, u: dict, dt: float, max_lag_samples: int = 25) -> dict:
    """Residual auto- and cross-correlation tests with 99 % bands, as MATLAB ``resid``.

    ``auto[k]`` is the normalised autocorrelation of ``e``; ``cross[name][k]`` the
    normalised correlation of ``e(t)`` with ``u(t - k)`` (k = -M..M): a significant value
    at ``k > 0`` means the input's effect ``k`` samples later is not modelled.
    ``band99 = 2.58 / sqrt(N)`` bounds ``auto``.  The cross band accounts for colour,
    ``cross_band99[name] = 2.58 sqrt(P / N)``, ``P = sum_|k|<=M (1 - |k|/(M+1)) auto_e(k) auto_u(k)``
    (equal to ``band99`` when either signal is white).  A test passes when the lags
    outside (auto: k = 1..M; cross: k = 0..M, past inputs only) are no more than a
    white residual leaves outside at 99 % confidence (binomial count, 2 of 25).

    Parameters
    ----------
    e : array_like (N,)
        Residual (simulation error), NaN samples ignored.
    u : dict
        Input name -> (N,) signal (e.g. ``steer``, ``speed``); may be empty.
    dt : float
        Sample period [s]; only converts the lags to seconds (``lags_s = dt * lags``,
        ``peak_lag_s``).
    max_lag_samples : int
        ``M``, the largest lag [samples], ``>= 1``.

    Returns
    -------
    dict
        ``lags`` [samples], ``lags_s`` [s], ``n``, ``auto``, ``cross`` (name -> list),
        ``band99``, ``cross_band99``, ``auto_outside``, ``cross_outside``
        (name -> counts, ``lags_outside`` [samples], ``peak_lag`` [samples],
        ``peak_lag_s`` [s], ``peak_value``), ``whiteness_ok``, ``independence_ok``.

    Raises
    ------
    ConfigError
        ``max_lag_samples < 1``.
    DataError
        Too few finite samples (``<= M + 1``), or an input of another length.
    """
    e = _vec(e, "resid e")
    m = int(max_lag_samples)
    if m < 1:
        raise ConfigError(f"max_lag_samples: expected an integer >= 1, got {max_lag_samples!r}")
    ok_e = np.isfinite(e)
    n = int(ok_e.sum())
    if n <= m + 1:
        raise DataError(f"resid: {n} finite residual samples, need more than max_lag_samples + 1 = {m + 1}")
    lags = np.arange(-m, m + 1)
    auto = _xcorr(e, e, ok_e, m)
    band = Z99 / math.sqrt(n)
    pos = lags > 0
    n_auto = int(np.sum(np.abs(auto[pos]) > band))
    wts = 1.0 - np.abs(lags) / (m + 1.0)
    cross, cband, cout = {}, {}, {}
    independent = True
    for name, x in u.items():
        x = _vec(x, f"resid input '{name}'")
        _same_length(x, e, f"resid input '{name}'")
        ok = ok_e & np.isfinite(x)
        nj = int(ok.sum())
        if nj <= m + 1:
            raise DataError(f"resid: input '{name}' has {nj} finite samples jointly with the residual")
        r, ru = _xcorr(e, x, ok, m), _xcorr(x, x, ok, m)
        # a constant input (or residual) correlates with nothing: white band, r = 0
        p = float(np.sum(wts * _xcorr(e, e, ok, m) * ru)) if ru[m] > 0 else 1.0
        b = Z99 * math.sqrt(max(p, 1.0 / nj) / nj)
        outside = np.abs(r) > b
        past = lags >= 0
        n_past = int(np.sum(outside & past))
        independent &= n_past <= _allowed(m + 1)
        i_pk = int(np.argmax(np.abs(r))) if np.any(r) else m
        cross[name], cband[name] = r.tolist(), b
        cout[name] = {"count_past": n_past, "fraction_past": n_past / (m + 1),
                      "count_future": int(np.sum(outside & ~past)),
                      "lags_outside": lags[outside].tolist(),
                      "peak_lag": int(lags[i_pk]), "peak_lag_s": float(lags[i_pk] * dt),
                      "peak_value": float(r[i_pk])}
    return {
        "lags": lags.tolist(), "lags_s": (lags * dt).tolist(), "n": n,
        "auto": auto.tolist(), "cross": cross, "band99": band, "cross_band99": cband,
        "auto_outside": {"count": n_auto, "fraction": n_auto / m, "allowed": _allowed(m)},
        "cross_outside": cout, "whiteness_ok": n_auto <= _allowed(m), "independence_ok": bool(independent),
    }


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
    t = _vec(t, "time")
    src = {**meas, **inputs}
    op = {}
    if "ay" in meas:
        op["abs_ay"] = np.abs(_vec(meas["ay"], "ay"))
    if "speed" in src:
        op["speed"] = _vec(src["speed"], "speed")
    if "steer" in src:
        op["abs_steer_rate"] = np.abs(np.gradient(_vec(src["steer"], "steer"), t))
    return op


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
    t = _vec(t, "time")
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
        y, yhat = _vec(signals_meas[name], name), _vec(model, name)
        _same_length(y, t, name)
        _same_length(yhat, t, name)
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
