"""Invalid values: NaN/inf, beyond a physical limit, isolated spikes; short runs bridged, long runs cut.

The physical limits are in :data:`LIMITS` (SI, ISO 8855).  A value outside them cannot come
from a road vehicle's sensor: it is a logger error code, a bus error or a glitch.  When a
whole channel lies outside (its 99th percentile of ``|x|``), the unit is wrong instead:
that is judged by :mod:`.plausibility`, not here.
"""
from __future__ import annotations

import math

import numpy as np

from diagbench.core.signals import G
from diagbench.measurements.held import run_starts
from diagbench.measurements.quality import find_spikes

__all__ = ["LIMITS", "LIMIT_TEXT", "BRIDGE_MAX_S", "INVALID_KINDS", "invalid_masks", "invalid_runs",
           "bridge_linear"]

#: canonical signal -> (lowest, highest) physically possible value in SI
LIMITS: dict[str, tuple[float, float]] = {
    "speed": (-0.5, 100.0),                      # m/s; GPS/wheel speed noise at standstill allowed
    "steer": (-1.0, 1.0),                        # rad, front road-wheel angle (57 deg)
    "steering_wheel": (-6 * math.pi, 6 * math.pi),  # rad, three turns of the steering wheel
    "ay": (-2.5 * G, 2.5 * G),                   # m/s^2, 2.5 g
    "yaw_rate": (-3.0, 3.0),                     # rad/s (172 deg/s)
    "roll_rate": (-3.0, 3.0),                    # rad/s
    "roll": (-0.5, 0.5),                         # rad (29 deg)
}
#: the limits as the user reads them in messages
LIMIT_TEXT = {"speed": "-0.5 <= speed <= 100 m/s", "steer": "|steer| <= 1 rad (57 deg)",
              "steering_wheel": "|steering_wheel| <= 3 turns (18.8 rad)", "ay": "|ay| <= 2.5 g",
              "yaw_rate": "|yaw_rate| <= 3 rad/s", "roll_rate": "|roll_rate| <= 3 rad/s",
              "roll": "|roll| <= 0.5 rad (29 deg)"}
BRIDGE_MAX_S = 0.05  #: longest invalid run bridged by interpolation [s] (one sample or one update always is)
INVALID_KINDS = ("nonfinite", "limit", "spike")


def invalid_masks(name: str, x, limits: bool = True, held: bool = False) -> dict:
    """Masks of the impossible samples of one channel, by kind.

    Parameters
    ----------
    name : str
        Canonical signal (its entry of :data:`LIMITS`).
    x : ndarray (T,)
        SI values.
    limits : bool
        Apply the physical limits (False when the whole channel failed the unit check
        and the user loads it anyway).
    held : bool
        The channel is sample-and-hold: spikes are judged on its updates (the first
        sample of each run) and a spike marks the whole run.

    Returns
    -------
    dict
        ``{"nonfinite", "limit", "spike"}`` -> bool ndarray (T,), disjoint.
    """
    x = np.asarray(x, dtype=float)
    nonfinite = ~np.isfinite(x)
    lo, hi = LIMITS.get(name, (-np.inf, np.inf))
    with np.errstate(invalid="ignore"):
        limit = ~nonfinite & ((x < lo) | (x > hi)) if limits else np.zeros(x.size, dtype=bool)
    y = np.where(nonfinite | limit, np.nan, x)
    spike = np.zeros(x.size, dtype=bool)
    if held:
        s = run_starts(x)
        hit = find_spikes(y[s])
        ends = np.append(s[1:], x.size)
        for j in hit:
            spike[s[j]:ends[j]] = True
        spike &= ~(nonfinite | limit)
    else:
        spike[find_spikes(y)] = True
    return {"nonfinite": nonfinite, "limit": limit, "spike": spike}


def invalid_runs(bad: np.ndarray, pieces, max_len: int) -> tuple[np.ndarray, np.ndarray]:
    """Split invalid samples into bridgeable runs and runs that cut the segment.

    A run is bridged when it has at most ``max_len`` samples and valid samples on both
    sides inside its piece; otherwise (too long, or at a piece edge) it cuts.

    Parameters
    ----------
    bad : bool ndarray (T,)
    pieces : list of (int, int)
    max_len : int
        Longest bridgeable run [samples].

    Returns
    -------
    bridge, cut : bool ndarray (T,)
    """
    bridge, cut = np.zeros(bad.size, dtype=bool), np.zeros(bad.size, dtype=bool)
    for a, b in pieces:
        d = np.diff(np.concatenate([[0], bad[a:b].astype(int), [0]]))
        for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            inner = s > 0 and e < b - a and e - s <= max_len
            (bridge if inner else cut)[a + s:a + e] = True
    return bridge, cut


def bridge_linear(t, x, good, pieces) -> np.ndarray:
    """Replace the samples not ``good`` inside each piece by linear interpolation in time.

    Parameters
    ----------
    t, x : ndarray (T,)
    good : bool ndarray (T,)
    pieces : list of (int, int)
        Each starts and ends on a good sample.

    Returns
    -------
    ndarray (T,)
    """
    y = np.array(x, dtype=float)
    for a, b in pieces:
        ok = good[a:b]
        if not ok.all() and ok.any():
            ts = t[a:b]
            y[a:b][~ok] = np.interp(ts[~ok], ts[ok], y[a:b][ok])
    return y
