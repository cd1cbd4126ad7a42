"""Sample-and-hold channels: detect a channel that changes only every k log samples, rebuild it.

A CAN signal at 20 Hz in a 100 Hz log repeats each value for five samples.  It is judged by
the run lengths of identical consecutive values inside the segments (runs cut by a segment
edge or touching a non-finite value do not count): a held channel has almost no run of one
sample and its runs are about one update period long, or a multiple of it where the value
did not change.  A real signal that repeats a value now and then has a median run of one;
a coarsely quantized slow signal has irregular runs.
"""
from __future__ import annotations

import numpy as np

__all__ = ["HELD_MIN_RUNS", "HELD_MAX_SINGLE", "HELD_MIN_REGULAR", "HELD_CHOICES", "run_starts", "detect_held",
           "reconstruct_held"]

HELD_MIN_RUNS = 10       #: fewest interior runs needed to judge a channel
HELD_MAX_SINGLE = 0.1    #: largest fraction of runs one sample long in a held channel
HELD_MIN_REGULAR = 0.8   #: smallest fraction of runs within tolerance of a multiple of the period
HELD_CHOICES = ("reconstruct", "keep")


def run_starts(x: np.ndarray) -> np.ndarray:
    """Index of the first sample of each run of identical consecutive values (NaN never repeats).

    Parameters
    ----------
    x : ndarray (T,)

    Returns
    -------
    int ndarray
        Starts of the runs; ``x[starts]`` are the values as they were updated.
    """
    x = np.asarray(x, dtype=float)
    change = np.ones(x.size, dtype=bool)
    change[1:] = x[1:] != x[:-1]
    return np.flatnonzero(change)


def _interior_runs(x: np.ndarray, pieces) -> np.ndarray:
    lengths = []
    for a, b in pieces:
        seg = x[a:b]
        if seg.size < 3:
            continue
        s = run_starts(seg)
        n = np.diff(np.append(s, seg.size))
        fin = np.isfinite(seg[s])
        ok = fin.copy()
        ok[0] = ok[-1] = False  # cut by the segment edges
        ok[1:] &= fin[:-1]
        ok[:-1] &= fin[1:]
        lengths.append(n[ok])
    return np.concatenate(lengths) if lengths else np.zeros(0, dtype=int)


def _tol(period: float) -> float:
    return max(1.0, 0.2 * period)


def detect_held(x, pieces) -> tuple[float, int] | None:
    """Is ``x`` held for several samples between updates?

    Parameters
    ----------
    x : ndarray (T,)
        One channel over the whole file.
    pieces : list of (int, int)
        Ranges of uniform sampling to judge (runs do not span them).

    Returns
    -------
    (period, updates) or None
        Mean samples between updates and the number of value changes; None when the
        channel is not held or there are fewer than :data:`HELD_MIN_RUNS` runs to judge.
    """
    n = _interior_runs(np.asarray(x, dtype=float), pieces).astype(float)
    if n.size < HELD_MIN_RUNS:
        return None
    p = float(np.median(n))
    if p < 2.0 or np.mean(n == 1) > HELD_MAX_SINGLE:
        return None
    tol = _tol(p)
    mult = np.maximum(np.round(n / p), 1.0)
    if np.mean((n >= 2) & (np.abs(n - mult * p) <= tol)) < HELD_MIN_REGULAR:
        return None
    one = n[np.abs(n - p) <= tol]
    return float(one.mean()), int(n.size)


def reconstruct_held(t, x, good, pieces, period: float) -> np.ndarray:
    """Place each new value at the sample where it changed and interpolate linearly between them.

    A run longer than one update (the value really stayed) keeps its value until one
    period before the next change, so that a constant stretch stays constant.  Samples
    not ``good`` are no anchors: they are bridged by the same interpolation.

    Parameters
    ----------
    t : ndarray (T,)
        Time [s].
    x : ndarray (T,)
        The held channel (raw values).
    good : bool ndarray (T,)
        Valid samples.
    pieces : list of (int, int)
        Kept segments; outside them the result equals ``x``.
    period : float
        Samples between updates (from :func:`detect_held`).

    Returns
    -------
    ndarray (T,)
    """
    y = np.array(x, dtype=float)
    step, tol = int(round(period)), _tol(period)
    for a, b in pieces:
        seg, ok, ts = y[a:b].copy(), good[a:b], t[a:b]
        change = np.ones(seg.size, dtype=bool)
        change[1:] = (seg[1:] != seg[:-1]) | ~ok[:-1]
        bounds = np.flatnonzero(change | ~ok)
        anchors = [np.flatnonzero(change & ok)]
        ends = np.append(bounds[1:], seg.size) - 1  # last sample of the run starting at each bound
        long = ok[bounds] & (ends - bounds + 1 > period + tol) & (ends + 1 < seg.size)
        anchors.append(ends[long] + 1 - step)
        idx = np.unique(np.concatenate(anchors))
        idx = idx[(idx >= 0) & ok[idx]]
        if idx.size:
            y[a:b] = np.interp(ts, ts[idx], seg[idx])
    return y
