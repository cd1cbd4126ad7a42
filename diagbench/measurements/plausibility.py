"""Is the unit of a channel right?  Judged on the whole channel, never on a few samples.

Three checks, all switched off by ``check_units: false``:

* time unit: a time column without a unit (none in the header, none in the mapping) whose
  steps read as seconds give a log sampled below :data:`MS_MAX_RATE_HZ` whose signals change
  over tens of seconds is in milliseconds (a 100 Hz log read as 0.1 Hz): refused, with the fix;

* range: the 99th percentile of ``|x|`` in SI beyond the physical limit of
  :data:`~.cleaning.LIMITS` (``yaw_rate`` of 40 "rad/s" is deg/s); a few samples beyond
  the limit are invalid values for :mod:`.cleaning`, not a unit problem;
* kinematics over cornering samples: ``ay / (speed * yaw_rate)`` near 1 and
  ``steer / (yaw_rate / speed)`` a wheelbase plus the understeer (0.5 to 40 m), so that a
  factor of g, 3.6 or 57.3 in one of them shows.
"""
from __future__ import annotations

import math

import numpy as np

from diagbench.core.errors import DataError
from diagbench.core.signals import G
from diagbench.core.units import parse_unit
from diagbench.measurements.cleaning import LIMITS
from diagbench.measurements.quality import QualityReport
from diagbench.measurements.records import Finding

__all__ = ["STEER_LENGTH", "MS_MAX_RATE_HZ", "MS_MIN_CHANGE_S", "check_time_unit", "check_channel_unit",
           "check_kinematics"]

#: the unit a value probably has when it is implausible for the given one (same dimension)
_LIKELY = {"rad/s": "deg/s", "rad": "deg", "g": "m/s^2", "m/s": "km/h"}
#: the unit of a steer angle that reads too small in the given unit
_SMALL = {"deg": "rad", "°": "rad"}
#: ratio ay / (speed * yaw_rate) -> what it means (speed, ay and yaw_rate all in SI)
_RATIOS = [
    (1.0 / G, "ay", "g", "ay looks like it is in g"),
    (G, "ay", "m/s^2", "ay looks like it is in m/s^2, not g"),
    (1.0 / 3.6, "speed", "km/h", "speed looks like it is in km/h"),
    (3.6, "speed", "m/s", "speed looks like it is in m/s, not km/h"),
    (math.pi / 180.0, "yaw_rate", "deg/s", "yaw_rate looks like it is in deg/s"),
    (180.0 / math.pi, "yaw_rate", "rad/s", "yaw_rate looks like it is in rad/s, not deg/s"),
]
#: plausible range of steer / (yaw_rate / speed) [m] (road-wheel angle; wheelbase + understeer * v^2)
STEER_LENGTH = (0.5, 40.0)


#: a log without a time unit sampled below this rate [Hz] (read as seconds) may be in milliseconds
MS_MAX_RATE_HZ = 5.0
#: ... and it is, when its signals change over at least this long [s] (read as seconds): driving changes
#: in seconds (a lane change, a steering reversal), a log in ms read as s in thousands of seconds
MS_MIN_CHANGE_S = 20.0
#: sampling rates a log in milliseconds may have [Hz] (read as ms)
_MS_RATES = (MS_MAX_RATE_HZ, 20000.0)


def change_time(x: np.ndarray, dt: float) -> float:
    """Time over which a signal changes: the lag where its autocorrelation first falls below 0.5 [s].

    Parameters
    ----------
    x : ndarray
        Samples on a uniform grid (NaN are taken as the mean).
    dt : float
        Its step [s].

    Returns
    -------
    float
        NaN for a constant signal.
    """
    x = np.asarray(x, dtype=float)
    fin = np.isfinite(x)
    if fin.sum() < 8:
        return float("nan")
    y = np.where(fin, x - np.mean(x[fin]), 0.0)
    if not np.any(y):
        return float("nan")
    f = np.fft.rfft(y, 2 * y.size)
    ac = np.fft.irfft(f * np.conj(f))[:y.size]
    below = np.flatnonzero(ac < 0.5 * ac[0])
    return float(below[0] * dt) if below.size else float(y.size * dt)


def check_time_unit(t, signals: dict, stated: bool, column: str, path, check: bool) -> Finding | None:
    """Refuse a time column without a unit that is in milliseconds, judged on the whole log.

    Read as seconds, a log in ms is sampled below :data:`MS_MAX_RATE_HZ` (a 100 Hz log reads as
    0.1 Hz) and its signals (``steer``, ``yaw_rate``, ``ay``) change over thousands of seconds
    (:func:`change_time`, at least :data:`MS_MIN_CHANGE_S`); read as ms both are plausible.

    Parameters
    ----------
    t : ndarray
        Time as read [file values = s].
    signals : dict
        SI signals of the whole file.
    stated : bool
        The header or the mapping gives the time unit (then nothing is judged).
    column : str
        The time column, for the message.
    path : str or Path
        The file, for the message.
    check : bool
        ``check_units``: raise; else return a finding.

    Returns
    -------
    Finding or None
        None when the time unit is stated or plausible.

    Raises
    ------
    DataError
        The time looks like milliseconds and ``check`` is True.
    """
    if stated or t.size < 8:
        return None
    dt = np.diff(t)
    pos = dt[dt > 0]
    if pos.size < 8:
        return None
    step = float(np.median(pos))
    rate = 1.0 / step
    if not (rate < MS_MAX_RATE_HZ and _MS_RATES[0] <= 1000.0 * rate <= _MS_RATES[1]):
        return None
    changes = [change_time(signals[k], step) for k in ("steer", "yaw_rate", "ay") if k in signals]
    changes = [c for c in changes if math.isfinite(c)]
    if not changes:
        return None
    change = float(np.median(changes))
    if change < MS_MIN_CHANGE_S:
        return None
    span = float(t[-1] - t[0])
    why = (f"read as seconds, the log is sampled at {rate:.3g} Hz (median step {step:.4g} s) for {span:.6g} s and "
           f"its steer and yaw rate change over {change:.3g} s (autocorrelation 0.5), implausible for driving; "
           f"read as ms, {1000.0 * rate:.4g} Hz for {span / 1000.0:.4g} s")
    if not check:
        return Finding("units", f"{path}: column '{column}' (time): time looks like milliseconds ({why}); loaded as "
                                "seconds anyway (check_units is off)", "time")
    raise DataError(f"{path}: column '{column}' (time) has no unit and time looks like milliseconds: give the unit "
                    f"in the header (`{column} [ms]`) or the mapping (`time: {{column: {column}, unit: ms}}`); {why} "
                    f"(if it really is in seconds, write `{column} [s]`)")


def _likely(unit: str) -> str | None:
    try:
        factor, dim = parse_unit(unit)
    except Exception:  # an unknown unit cannot be mistaken for another
        return None
    for given, likely in _LIKELY.items():
        f, d = parse_unit(given)
        if d == dim and math.isclose(factor, f, rel_tol=1e-9):
            return likely
    return None


def check_channel_unit(name: str, x, unit: str, factor: float, column: str, via_mapping: bool, path,
                       check: bool) -> Finding | None:
    """Raise when the whole channel is implausible for its unit (99th percentile of ``|x|``).

    Parameters
    ----------
    name : str
        Canonical signal.
    x : ndarray
        Its SI values (after ``start``/``end``).
    unit : str
        The unit the values were read in.
    factor : float
        SI per ``unit`` (to quote the level in the file's unit).
    column : str
        The file column, for the message.
    via_mapping : bool
        The signal is named in the mapping (the fix is ``unit:`` there, not the header).
    path : str or Path
        The file, for the message.
    check : bool
        ``check_units``: raise; else return a finding and let the caller skip the limits.

    Returns
    -------
    Finding or None
        None when the level is plausible.

    Raises
    ------
    DataError
        The level is implausible and ``check`` is True; the message asks for the likely unit.
    """
    x = np.asarray(x, dtype=float)
    fin = np.abs(x[np.isfinite(x)])
    if name not in LIMITS or fin.size == 0:
        return None
    p99 = float(np.percentile(fin, 99))
    if p99 <= max(abs(v) for v in LIMITS[name]):
        return None
    head = f"{path}: column '{column}': typical |value| {p99 / factor:.3g} (99th percentile) is implausible for {unit}"
    if not check:
        return Finding("limits", f"{head}; loaded anyway (check_units is off), its physical limits are not "
                                 "applied", name)
    likely = _likely(unit)
    if likely is None:
        raise DataError(f"{head} ({name}); check the unit")
    fix = f"set unit: {likely} for {name} in the mapping" if via_mapping else f"write '{name} [{likely}]'"
    extra = " Or is it the steering-wheel angle (map it to steering_wheel)?" if name == "steer" else ""
    raise DataError(f"{head}; is it {likely}? {fix}.{extra}")


def _ay_ratio(sig: dict, path: str, check: bool, quality: QualityReport) -> None:
    v, r, ay = sig["speed"], sig["yaw_rate"], sig["ay"]
    vr = v * r
    ok = np.isfinite(vr) & np.isfinite(ay) & (np.abs(v) > 5.0) & (np.abs(vr) > 1.0)
    n = int(ok.sum())
    if n < 20:
        quality.consistency.update({"ay_over_speed_yaw_rate": None, "samples": n})
        return
    k = float(np.dot(ay[ok], vr[ok]) / np.dot(vr[ok], vr[ok]))
    quality.consistency.update({"ay_over_speed_yaw_rate": k, "samples": n})
    if k < 0:
        quality.warnings.append(f"ay and speed*yaw_rate have opposite signs (ratio {k:.3g}): check the sign "
                                "convention (ISO 8855: both positive in a left turn; mapping 'sign: -1')")
    for ratio, name, unit, text in _RATIOS:
        if check and k != 0.0 and abs(math.log(abs(k) / ratio)) < math.log(1.35):
            raise DataError(f"{path}: {text}: ay = {abs(k):.3g} x speed*yaw_rate over {n} cornering samples "
                            f"(expected about 1); write '{name} [{unit}]' or set its unit in the mapping "
                            "(check_units: false to load anyway)")


def _steer_ratio(sig: dict, path: str, check: bool, quality: QualityReport, origin: dict, mapped) -> None:
    v, r, d = sig["speed"], sig["yaw_rate"], sig["steer"]
    ok = np.isfinite(v) & np.isfinite(r) & np.isfinite(d) & (np.abs(v) > 5.0) & (np.abs(r) > 0.05)
    n = int(ok.sum())
    if n < 20:
        quality.consistency.update({"steer_over_curvature": None, "steer_samples": n})
        return
    c = r[ok] / v[ok]
    length = float(np.dot(d[ok], c) / np.dot(c, c))
    quality.consistency.update({"steer_over_curvature": length, "steer_samples": n})
    if length < 0:
        quality.warnings.append(f"steer and yaw_rate have opposite signs (steer / (yaw_rate/speed) = {length:.3g} m):"
                                " check the sign convention (ISO 8855: both positive in a left turn)")
    lo, hi = STEER_LENGTH
    if not check or lo <= abs(length) <= hi:
        return
    name = origin["steer"].get("from", "steer")
    col, unit = origin[name]["column"], origin[name]["unit"]
    big = abs(length) > hi
    head = (f"{path}: column '{col}' ({name}): steer / (yaw_rate / speed) = {abs(length):.3g} m over {n} cornering "
            f"samples, where a wheelbase plus the understeer ({lo:g} to {hi:g} m) is expected: the steer is too "
            f"{'large' if big else 'small'} for the yaw rate")
    likely = _likely(unit) if big else _SMALL.get(unit)
    if name == "steering_wheel":
        hint = f"check its unit ({unit}) and the steering ratio"
    elif likely:
        fix = f"set unit: {likely} for {name} in the mapping" if name in mapped else f"write '{name} [{likely}]'"
        hint = f"is it {likely} (a factor of 57.3)? {fix}"
    else:
        hint = f"check its unit ({unit})" + (" or is it the steering-wheel angle (map it to steering_wheel)?"
                                             if big else "")
    raise DataError(f"{head}; {hint} (check_units: false to load anyway)")


def check_kinematics(sig: dict, path, check: bool, quality: QualityReport, origin: dict, mapped=()) -> None:
    """Kinematic unit and sign checks over cornering samples; results in ``quality.consistency``.

    Parameters
    ----------
    sig : dict
        Cleaned SI signals (``ay``, ``speed``, ``yaw_rate``, ``steer`` as present).
    path : str or Path
        The file, for messages.
    check : bool
        ``check_units``: raise on a unit mix-up (sign mismatches are always warnings).
    quality : QualityReport
        Receives ``consistency`` entries and warnings.
    origin : dict
        ``Measurement.origin`` (column and unit of each signal, for messages).
    mapped : collection of str
        Signals named in the mapping (the fix goes there).

    Raises
    ------
    DataError
        A ratio betrays a unit mix-up and ``check`` is True.
    """
    if all(k in sig for k in ("ay", "speed", "yaw_rate")):
        _ay_ratio(sig, str(path), check, quality)
    if all(k in sig for k in ("steer", "speed", "yaw_rate")):
        _steer_ratio(sig, str(path), check, quality, origin, mapped)
