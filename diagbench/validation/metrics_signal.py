"""Metrics of one signal: NRMSE fit, lag, residual auto- and cross-correlation (MATLAB ``compare``, ``resid``).

The conventions (error = measurement minus model, positive lag = model late,
NaN samples ignored, lags in samples and seconds) are those listed in
:mod:`diagbench.validation.metrics`, which re-exports these names.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

from diagbench.core.errors import ConfigError, DataError

__all__ = ["Z99", "estimate_lag", "signal_metrics", "resid_correlation", "as_signal", "check_same_length"]

Z99 = 2.58  # two-sided 99 % normal quantile, as MATLAB resid


def as_signal(x, where: str) -> np.ndarray:
    """1-D float array; a leading batch axis of one is dropped.

    Parameters
    ----------
    x : array_like
        A signal (T,) or a batch of one (1, T).
    where : str
        Prefix of the error message.

    Returns
    -------
    ndarray (T,)

    Raises
    ------
    DataError
        Not a non-empty 1-D signal (or a batch of one).
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 2 and a.shape[0] == 1:
        a = a[0]
    if a.ndim != 1 or a.size == 0:
        raise DataError(f"{where}: expected a non-empty 1-D signal (or a batch of one), got shape {a.shape}")
    return a


def check_same_length(a: np.ndarray, b: np.ndarray, where: str) -> None:
    """Refuse two signals of different shapes.

    Parameters
    ----------
    a, b : ndarray
        The signals.
    where : str
        Prefix of the error message.

    Raises
    ------
    DataError
        The shapes differ (the message gives both lengths).
    """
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
    y, yhat = as_signal(y, "lag"), as_signal(yhat, "lag")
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
    y, yhat = as_signal(y, name), as_signal(yhat, name)
    check_same_length(y, yhat, name)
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
    e = as_signal(e, "resid e")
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
        x = as_signal(x, f"resid input '{name}'")
        check_same_length(x, e, f"resid input '{name}'")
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
