"""Outside the catalogue: which physical terms explain what is left of a residual (a hint, never a verdict).

When no catalogue effect passes ``explain``, :func:`residual_hint` regresses
the remaining residual ``y - yhat`` of each signal (``ay, yaw_rate,
roll_rate``) on a small library of physically named terms and reports those
that explain a real share of it *out of sample*.

Method: forward orthogonal regression (FROLS, as in SysIdentPy) in numpy, with
the error-reduction ratio (ERR) measured on held-out data.  At each step the
term with the largest in-sample ERR given the terms already chosen is taken
(the one whose addition most reduces the least-squares error on all the
samples); then its share is measured out of sample.  The record is cut into
blocks of ``block`` seconds (2 s), numbered across the segments; the even
blocks and the odd blocks are the two folds; the fit is made on one fold and
scored on the other, both ways::

    share = (SSE_out(chosen) - SSE_out(chosen + term)) / SSE_out(nothing)

The term counts only if ``share >= min_share`` pooled *and* in each fold;
selection stops at the first term that does not, or after ``max_terms``.
``SSE`` is the plain sum of squares (a constant offset is part of what is
left, so the ``bias`` term can explain it).  The terms are scaled to unit RMS
for the fit (the ``bias`` column is ones); the reported coefficient is refitted
on all the samples with the chosen terms and given in SI, unscaled.  A
white-noise residual gives an empty list.

Terms (all from the measured signals unless said; derivatives are
Savitzky-Golay, cubic over :data:`SMOOTH` seconds, computed per segment so
none crosses a segment boundary; a sample within half a window of a missing
one is dropped):

============== ================= ==============================================
term           unit              meaning
============== ================= ==============================================
yaw_acc        rad/s^2           yaw acceleration r' (lever arm: a_y += x r')
roll_acc       rad/s^2           roll acceleration p' (height: a_y -= z p')
roll           rad               roll angle phi: integral of the measured roll
                                 rate, linearly detrended per segment (gravity
                                 through roll: a_y += g phi)
steer          rad               road-wheel angle delta (a gain error)
steer_rate     rad/s             steer rate delta' (a lag, first order)
ay_abs_ay      m^2/s^4           a_y |a_y| (saturation, odd nonlinearity)
ax             m/s^2             longitudinal acceleration, d(speed)/dt
                                 (accelerometer yaw misalignment)
speed_yaw_rate m/s^2             v r (a scale error of the accelerometer)
bias           1                 constant (a sensor offset)
steer_delay_*  rad               delta(t - tau) - delta(t), tau = 50, 100,
                                 200 ms (a dead time's first-order signature)
model_rate     (signal unit)/s   d/dt of the model's own output of the signal
                                 (a latency: coefficient = -latency)
============== ================= ==============================================

The library is fixed and small; a reported term is a *direction to look*,
not an effect: several terms are strongly correlated (``yaw_acc`` and
``model_rate`` on ``yaw_rate``, ``steer_rate`` and the ``steer_delay_*``),
and the first one taken stands for all of them.  On a short record with a
narrow-band residual (few independent samples, e.g. 10 s) a term can still
pass by chance; on 30 s logs the tests see none.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.signal import detrend, savgol_filter

from diagbench.core.errors import ArgumentError
from vehicle_models.response import OUT

__all__ = ["residual_hint", "hint_terms", "TERMS", "DELAYS", "SMOOTH"]

#: Savitzky-Golay window of the derivatives [s] (cubic)
SMOOTH = 0.2
#: delays of the ``steer_delay_*`` terms [s]
DELAYS = (0.05, 0.1, 0.2)

_SIGNAL_UNIT = {"ay": {"m": 1, "s": -2}, "yaw_rate": {"rad": 1, "s": -1}, "roll_rate": {"rad": 1, "s": -1}}

#: term -> (meaning, unit as {base: exponent}); ``model_rate`` has the signal's unit / s
TERMS = {
    "yaw_acc": ("yaw acceleration r' (derivative of the measured yaw rate); on a_y an accelerometer "
                "x = coefficient ahead of the CG (accel_lever_arm)", {"rad": 1, "s": -2}),
    "roll_acc": ("roll acceleration p' (derivative of the measured roll rate); on a_y an accelerometer "
                 "z = -coefficient above the roll axis (accel_height)", {"rad": 1, "s": -2}),
    "roll": ("roll angle phi (integral of the measured roll rate, detrended per segment); on a_y gravity "
             "read through body roll, coefficient about g (roll_gravity)", {"rad": 1}),
    "steer": ("road-wheel angle delta: a steering-gain or cornering-stiffness error", {"rad": 1}),
    "steer_rate": ("steer rate delta': a steering lag or dead time (first order)", {"rad": 1, "s": -1}),
    "ay_abs_ay": ("a_y |a_y| (measured): tyre saturation or another odd nonlinearity in a_y",
                  {"m": 2, "s": -4}),
    "ax": ("longitudinal acceleration a_x (derivative of the speed); on a_y an accelerometer yawed by "
           "coefficient [rad] (misalignment)", {"m": 1, "s": -2}),
    "speed_yaw_rate": ("v r (speed times measured yaw rate): on a_y a scale error of the accelerometer, "
                       "on the rates a speed-dependent gain (understeer)", {"m": 1, "s": -2}),
    "bias": ("constant: a sensor offset (sensor_bias)", {}),
    **{f"steer_delay_{round(1000 * tau)}ms": (
        f"delta(t - {tau:g} s) - delta(t): a steering dead time of about {1000 * tau:g} ms "
        "(its first-order signature)", {"rad": 1}) for tau in DELAYS},
    "model_rate": ("d/dt of the model's own output of this signal: a latency of the sensor, "
                   "latency = -coefficient (sensor_delay)", None),
}

_ORDER = ("m", "rad", "s")


def _unit(exps: dict) -> str:
    """Unit string of ``{base: exponent}``: ``m/s^2``, ``rad/s``, ``1``; a radian in the denominator is dropped."""
    def part(b, e):
        return b if e == 1 else f"{b}^{e}"
    num = [part(b, exps[b]) for b in _ORDER if exps.get(b, 0) > 0]
    den = [part(b, -exps[b]) for b in _ORDER if exps.get(b, 0) < 0 and b != "rad"]  # per radian: implicit
    top = " ".join(num) or "1"
    if not den:
        return top
    return f"{top}/{den[0]}" if len(den) == 1 else f"{top}/({' '.join(den)})"


def _div(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, e in b.items():
        out[k] = out.get(k, 0) - e
    return {k: e for k, e in out.items() if e}


def _segs(n: int, segments) -> list:
    if segments is None:
        return [(0, n)]
    try:
        out = [(int(a), int(b)) for a, b in segments]
    except (TypeError, ValueError):
        raise ArgumentError("segments", f"give (start, stop) index pairs, got {segments!r}") from None
    if any(not 0 <= a < b <= n for a, b in out):
        raise ArgumentError("segments", f"(start, stop) index pairs must lie within 0..{n}, got {segments!r}")
    return out


def _filled(x: np.ndarray):
    """``x`` with its NaNs linearly interpolated, and the NaN mask; None if under 2 finite samples."""
    bad = ~np.isfinite(x)
    if bad.sum() > x.size - 2:
        return None, bad
    if not bad.any():
        return x, bad
    i = np.arange(x.size)
    return np.where(bad, np.interp(i, i[~bad], x[~bad]), x), bad


def _dilate(bad: np.ndarray, half: int) -> np.ndarray:
    if not bad.any() or half <= 0:
        return bad
    return np.convolve(bad.astype(float), np.ones(2 * half + 1), mode="same") > 0.5


def _deriv(x: np.ndarray, dt: float, win: int) -> np.ndarray:
    """Savitzky-Golay derivative of one segment's ``x``; NaN near missing samples and on short segments."""
    out = np.full(x.size, np.nan)
    f, bad = _filled(x)
    if f is None or x.size < win:
        return out
    d = savgol_filter(f, win, 3, deriv=1, delta=dt, mode="interp")
    d[_dilate(bad, win // 2)] = np.nan
    return d


def hint_terms(t, steer, speed, y, yhat, segments=None) -> dict:
    """The library of candidate terms on a log, computed per segment.

    Parameters
    ----------
    t : (T,) array
        Time [s], uniform within each segment.
    steer : (T,) array
        Road-wheel angle [rad].
    speed : (T,) array
        Forward speed [m/s].
    y : (T, 3) array
        Measured ``ay`` [m/s^2], ``yaw_rate``, ``roll_rate`` [rad/s]; NaN for missing samples.
    yhat : (T, 3) array
        The model's outputs, same columns.
    segments : list of (start, stop), optional
        Index ranges simulated separately; no derivative, integral or delay crosses their boundaries.

    Returns
    -------
    dict of str to (T,) array
        Term name (:data:`TERMS`) -> values in SI, NaN where undefined;
        ``model_rate`` is given per signal as ``model_rate:<signal>``.
    """
    t = np.asarray(t, float)
    n = t.size
    steer = np.asarray(steer, float).reshape(-1)
    speed = np.asarray(speed, float).reshape(-1)
    y = np.asarray(y, float)
    yhat = np.asarray(yhat, float)
    if t.ndim != 1 or steer.size != n or speed.size != n or y.shape != (n, 3) or yhat.shape != (n, 3):
        raise ArgumentError("y", f"give t, steer, speed of shape (T,) and y, yhat of shape (T, 3) with T = {n}; "
                                 f"got steer {steer.shape}, speed {speed.shape}, y {y.shape}, yhat {yhat.shape}")
    names = [k for k in TERMS if k != "model_rate"] + [f"model_rate:{k}" for k in OUT]
    out = {k: np.full(n, np.nan) for k in names}
    for a, b in _segs(n, segments):
        m = b - a
        if m < 2:
            continue
        dt = float(np.median(np.diff(t[a:b])))
        if not dt > 0:
            continue
        win = max(5, 2 * int(round(SMOOTH / dt / 2)) + 1)
        sl = slice(a, b)
        r, p, ay, d, v = y[sl, 1], y[sl, 2], y[sl, 0], steer[sl], speed[sl]
        out["yaw_acc"][sl] = _deriv(r, dt, win)
        out["roll_acc"][sl] = _deriv(p, dt, win)
        pf, pbad = _filled(p)
        if pf is not None:
            phi = detrend(cumulative_trapezoid(pf, dx=dt, initial=0.0), type="linear")
            phi[pbad] = np.nan
            out["roll"][sl] = phi
        out["steer"][sl] = d
        out["steer_rate"][sl] = _deriv(d, dt, win)
        out["ay_abs_ay"][sl] = ay * np.abs(ay)
        out["ax"][sl] = _deriv(v, dt, win)
        out["speed_yaw_rate"][sl] = v * r
        out["bias"][sl] = 1.0
        for tau in DELAYS:
            k = int(round(tau / dt))
            z = np.full(m, np.nan)
            if 0 < k < m:
                z[k:] = d[:-k] - d[k:]
            out[f"steer_delay_{round(1000 * tau)}ms"][sl] = z
        for i, s in enumerate(OUT):
            out[f"model_rate:{s}"][sl] = _deriv(yhat[sl, i], dt, win)
    return out


def _blocks(t: np.ndarray, segs: list, block: float) -> np.ndarray:
    """Block number of every sample, counted on across the segments."""
    idx = np.zeros(t.size, int)
    nxt = 0
    for a, b in segs:
        k = np.floor((t[a:b] - t[a]) / block + 1e-9).astype(int)
        idx[a:b] = nxt + k
        nxt += int(k.max()) + 1
    return idx


def _sse(X: np.ndarray, r: np.ndarray, cols: list, fit, score) -> float:
    """Sum of squares on rows ``score`` of ``r`` minus its least-squares fit on ``cols`` over rows ``fit``."""
    beta = np.linalg.lstsq(X[fit][:, cols], r[fit], rcond=None)[0]
    e = r[score] - X[score][:, cols] @ beta
    return float(e @ e)


def _select(X: np.ndarray, r: np.ndarray, even: np.ndarray, min_share: float, max_terms: int) -> list:
    """FROLS order (in sample), each step kept if it holds out of sample: list of (column, share)."""
    folds = [(even, ~even), (~even, even)]
    every = np.ones(r.size, bool)
    sse0 = float(r @ r)
    if not sse0 > 0:
        return []
    base = [float(r[te] @ r[te]) for _, te in folds]
    prev, picked = list(base), []
    while len(picked) < max_terms:
        chosen = [c for c, _ in picked]
        cand = [j for j in range(X.shape[1]) if j not in chosen]
        if not cand:
            break
        j = cand[int(np.argmin([_sse(X, r, chosen + [j], every, every) for j in cand]))]
        sse = [_sse(X, r, chosen + [j], tr, te) for tr, te in folds]
        gain = [p - s for p, s in zip(prev, sse)]
        if any(g < min_share * b for g, b in zip(gain, base)) or sum(gain) < min_share * sse0:
            break
        picked.append((j, sum(gain) / sse0))
        prev = sse
    return picked


def residual_hint(t, steer, speed, y, yhat, segments=None, min_share: float = 0.1, max_terms: int = 3,
                  block: float = 2.0) -> list:
    """Physical terms that explain a real share of the residual ``y - yhat``, out of sample.

    Parameters
    ----------
    t : (T,) array
        Time [s], uniform within each segment.
    steer : (T,) array
        Road-wheel angle [rad].
    speed : (T,) array
        Forward speed [m/s].
    y : (T, 3) array
        Measured ``ay`` [m/s^2], ``yaw_rate``, ``roll_rate`` [rad/s]; NaN samples are dropped.
    yhat : (T, 3) array
        The model's outputs on the same inputs (NaN allowed).
    segments : list of (start, stop), optional
        Index ranges simulated separately; default one segment.
    min_share : float
        A term counts if it removes at least this share of the residual's sum of squares out of sample
        (over both folds and in each).
    max_terms : int
        At most this many terms per signal.
    block : float
        Length of the interleaved cross-validation blocks [s].

    Returns
    -------
    list of dict
        One entry per term kept: ``signal``, ``term``, ``meaning``,
        ``share_explained`` (out of sample, of the residual's sum of squares),
        ``coefficient`` (SI, ``y - yhat = coefficient * term``) and ``unit`` (of
        the coefficient; "per radian" is left out, so a lever arm is in m); sorted by ``share_explained``, largest first.  Empty when
        nothing explains a real share.

    Raises
    ------
    ArgumentError
        For arrays of mismatched shapes, bad ``segments`` or bad rule values.
    """
    if not 0 < float(min_share) < 1:
        raise ArgumentError("min_share", f"give a share in (0, 1), got {min_share!r}")
    if int(max_terms) < 1:
        raise ArgumentError("max_terms", f"give at least 1, got {max_terms!r}")
    if not float(block) > 0:
        raise ArgumentError("block", f"give a block length > 0 s, got {block!r}")
    terms = hint_terms(t, steer, speed, y, yhat, segments)
    t = np.asarray(t, float)
    segs = _segs(t.size, segments)
    inside = np.zeros(t.size, bool)
    for a, b in segs:
        inside[a:b] = True
    even = _blocks(t, segs, float(block)) % 2 == 0
    res = np.asarray(y, float) - np.asarray(yhat, float)
    common = [k for k in terms if not k.startswith("model_rate:")]
    out = []
    for i, sig in enumerate(OUT):
        names = common + [f"model_rate:{sig}"]
        X = np.column_stack([terms[k] for k in names])
        r = res[:, i]
        ok = inside & np.isfinite(r) & np.all(np.isfinite(X), axis=1)
        X, r, ev = X[ok], r[ok], even[ok]
        if min(ev.sum(), (~ev).sum()) < 4 * len(names):
            continue
        scale = np.sqrt(np.mean(X ** 2, axis=0))
        keep = np.flatnonzero(scale > 0)
        Xs = X[:, keep] / scale[keep]
        picked = _select(Xs, r, ev, float(min_share), int(max_terms))
        if not picked:
            continue
        cols = [c for c, _ in picked]
        beta = np.linalg.lstsq(Xs[:, cols], r, rcond=None)[0] / scale[keep][cols]
        for (c, share), coef in zip(picked, beta):
            name = names[keep[c]]
            base = "model_rate" if name.startswith("model_rate:") else name
            meaning, tu = TERMS[base]
            if tu is None:  # model_rate: the signal's unit per second
                tu = {**_SIGNAL_UNIT[sig], "s": _SIGNAL_UNIT[sig]["s"] - 1}
            out.append({"signal": sig, "term": base, "meaning": meaning, "share_explained": float(share),
                        "coefficient": float(coef), "unit": _unit(_div(_SIGNAL_UNIT[sig], tu))})
    out.sort(key=lambda d: -d["share_explained"])
    return out
