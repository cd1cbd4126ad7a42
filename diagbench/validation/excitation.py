"""What a log can and cannot say: the excitation it holds and how well it pins each fitted parameter.

``excitation`` summarises the inputs and the response a record holds — the
lateral acceleration range, the steer-rate spectrum (the frequency below which
half and 90 % of the steer rate's power lie), the speed and longitudinal
acceleration ranges — for ``compare``, ``fit`` and ``explain``.

``parameter_spread`` gives every fitted parameter a standard deviation from
the Jacobian of the weighted output error at the optimum (the Gauss-Newton
covariance ``s^2 (J^T J)^-1``, as MATLAB's ``getpvec(..., 'free')`` with its
covariance).  The simulation error of a real log is coloured, not white, so
each signal's sample count is reduced to its effective size
``N (1 - rho_1) / (1 + rho_1)`` (``rho_1`` the lag-one autocorrelation of its
residual): the standard deviation is then not the optimistic white-noise
one.  A parameter whose standard deviation exceeds :data:`IDENTIFIABLE_SHARE`
of its search range is *not identifiable* from the record: the log does not
excite what it describes, and ``explain`` says so instead of naming it.
"""
from __future__ import annotations

import numpy as np

from vehicle_models.effects.chain import longitudinal_acceleration
from vehicle_models.response import OUT

__all__ = ["excitation", "parameter_spread", "IDENTIFIABLE_SHARE"]

#: a parameter whose standard deviation exceeds this share of its search range is not identifiable
IDENTIFIABLE_SHARE = 0.1
#: the steer rate is the slope of the steer over this window [s] (a CAN steer is quantised to 0.1 deg)
STEER_RATE_WINDOW = 0.1


def _spectrum_quantiles(x: np.ndarray, dt: float, segments) -> tuple:
    """Frequencies [Hz] below which 50 % and 90 % of the power of ``x`` lie (pieces pooled)."""
    freqs, power = [], []
    for a, b in segments:
        seg = x[a:b]
        seg = seg[np.isfinite(seg)]
        if seg.size < 16:
            continue
        seg = (seg - seg.mean()) * np.hanning(seg.size)
        p = np.abs(np.fft.rfft(seg)) ** 2
        freqs.append(np.fft.rfftfreq(seg.size, dt))
        power.append(p)
    if not freqs:
        return None, None
    f, p = np.concatenate(freqs), np.concatenate(power)
    order = np.argsort(f)
    f, c = f[order], np.cumsum(p[order])
    if c[-1] <= 0:
        return None, None
    c /= c[-1]
    return float(f[np.searchsorted(c, 0.5)]), float(f[min(np.searchsorted(c, 0.9), f.size - 1)])


def excitation(t, steer, speed, y, segments=None) -> dict:
    """The excitation a record holds.

    Parameters
    ----------
    t, steer, speed : (T,) arrays
        Model time [s] (uniform within pieces), road-wheel angle [rad], speed [m/s].
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (SI, NaN allowed).
    segments : sequence of (int, int), optional
        Pieces (derivatives do not cross them); default one.

    Returns
    -------
    dict
        ``duration_s``, ``ay_range`` [m/s²] (1st and 99th percentile), ``abs_ay_max``,
        ``speed_range`` [m/s], ``ax_range`` [m/s²] (1st and 99th percentile),
        ``steer_rms`` [rad], ``steer_rate_rms`` [rad/s], ``steer_rate_f50_hz`` and
        ``steer_rate_f90_hz`` (half and 90 % of the steer rate's power below),
        ``roll_rate_rms`` [rad/s].
    """
    t, steer, speed, y = (np.asarray(a, float) for a in (t, steer, speed, y))
    segments = list(segments) if segments else [(0, t.size)]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.01
    rate = np.full(t.size, np.nan)
    ax = np.full(t.size, np.nan)
    for a, b in segments:
        if b - a > 2:  # slopes over a window: a logged steer is quantised, a logged speed noisy
            rate[a:b] = longitudinal_acceleration(steer[a:b], dt, window=STEER_RATE_WINDOW)
            ax[a:b] = longitudinal_acceleration(speed[a:b], dt)
    ay = y[:, 0][np.isfinite(y[:, 0])]
    f50, f90 = _spectrum_quantiles(rate, dt, segments)

    def pct(x, q):
        x = x[np.isfinite(x)]
        return round(float(np.percentile(x, q)), 4) if x.size else None

    rr = y[:, 2][np.isfinite(y[:, 2])]
    return {"duration_s": round(float(sum(b - a for a, b in segments) * dt), 3),
            "ay_range": [pct(ay, 1), pct(ay, 99)],
            "abs_ay_max": round(float(np.max(np.abs(ay))), 4) if ay.size else None,
            "speed_range": [round(float(np.nanmin(speed)), 3), round(float(np.nanmax(speed)), 3)],
            "ax_range": [pct(ax, 1), pct(ax, 99)],
            "steer_rms": round(float(np.sqrt(np.nanmean((steer - np.nanmean(steer)) ** 2))), 6),
            "steer_rate_rms": round(float(np.sqrt(np.nanmean(rate ** 2))), 6),
            "steer_rate_f50_hz": None if f50 is None else round(f50, 3),
            "steer_rate_f90_hz": None if f90 is None else round(f90, 3),
            "roll_rate_rms": round(float(np.sqrt(np.mean(rr ** 2))), 6) if rr.size else None}


def _effective_share(r: np.ndarray) -> float:
    """``(1 - rho_1) / (1 + rho_1)`` of a residual series (its effective share of independent samples)."""
    r = r[np.isfinite(r)]
    if r.size < 4 or not np.any(r):
        return 1.0
    r = r - r.mean()
    den = float(r @ r)
    rho = float(r[1:] @ r[:-1]) / den if den > 0 else 0.0
    rho = min(max(rho, 0.0), 0.999)
    return (1.0 - rho) / (1.0 + rho)


def parameter_spread(simulate, names, values, lower, upper, y, signals=OUT) -> dict:
    """Standard deviation and identifiability of fitted parameters from the Jacobian at the optimum.

    Parameters
    ----------
    simulate : callable
        ``simulate(list of value vectors) -> (n, T, 3)`` model outputs.
    names : sequence of str
        Parameter names.
    values, lower, upper : (p,) arrays
        Fitted values and search bounds [SI].
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate``.
    signals : sequence of str
        The signals the parameters act on (the error is taken there).

    Returns
    -------
    dict
        Name -> ``{"std": float or None, "identifiable": bool}``.
    """
    values = np.asarray(values, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    span = np.maximum(upper - lower, 1e-12)
    h = 1e-3 * span
    h = np.where(values + h > upper, -h, h)  # step into the search box
    X = [values] + [values + h[i] * np.eye(values.size)[i] for i in range(values.size)]
    Y = simulate(X)
    cols = [OUT.index(k) for k in signals]
    res, jac = [], []
    for c in cols:
        sd = np.nanstd(y[:, c])
        ok = np.isfinite(y[:, c]) & np.all(np.isfinite(Y[:, :, c]), axis=0)
        if not ok.any() or not sd > 0:
            continue
        r = (y[ok, c] - Y[0, ok, c]) / sd
        w = np.sqrt(_effective_share(r))  # coloured error: fewer independent samples
        res.append(r)
        jac.append(w * np.stack([(Y[i + 1, ok, c] - Y[0, ok, c]) / (sd * h[i]) for i in range(values.size)], -1))
    out = {n: {"std": None, "identifiable": False} for n in names}
    if not res:
        return out
    r, J = np.concatenate(res), np.concatenate(jac)
    s2 = float(r @ r) / max(r.size - values.size, 1)  # residual variance (signals normalised by their spread)
    try:  # cov = s2 (J^T J)^-1 with each signal's rows weighted by its effective share of samples
        cov = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return out
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    for i, n in enumerate(names):
        s = float(std[i])
        out[n] = {"std": s if np.isfinite(s) else None,
                  "identifiable": bool(np.isfinite(s) and s <= IDENTIFIABLE_SHARE * span[i])}
    return out
