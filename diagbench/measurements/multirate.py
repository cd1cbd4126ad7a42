"""Channels on their own time bases (a folder of per-channel arrays, MDF4 channel groups) -> one uniform grid.

Real logs record each source at its own rate: CAN messages at 50-100 Hz with arrival jitter, a
phone IMU at 100-200 Hz, GPS at 10 Hz; the samples of two channels never share a time stamp.
:func:`resample` puts them on one uniform grid, and says what it did (one note per channel and
one for the grid):

* the grid spans the time all channels cover (the latest start to the earliest end): nothing is
  extrapolated; what each channel loses at either end is said;
* its step is the median step of the fastest channel; when that channel's own time stamps are
  uniform (every step within :data:`UNIFORM_TOL` of the median) they *are* the grid, and that
  channel is used as recorded;
* a channel's gap (a step longer than :data:`GAP_STEPS` times its median step) takes the grid
  points inside it out, so the loader sees a gap in the time and splits the log there;
* continuous channels are interpolated linearly between their samples; a sample-and-hold
  channel (the same value repeated until the next update, :func:`~.held.detect_held`) is first
  rebuilt between its updates (:func:`~.held.reconstruct_held`), so the grid does not inherit its
  staircase; a coarsely quantised channel (a CAN steering angle in 0.1 deg steps, changing in
  fewer than half of its messages, always by whole steps) takes the nearest sample in time, so
  its values stay on its steps (linear interpolation would turn each step into a ramp, which the
  loader's spike test, floored at three steps of the signal, would then flag as spikes).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diagbench.core.errors import DataError
from diagbench.measurements.held import detect_held, reconstruct_held

__all__ = ["GAP_STEPS", "UNIFORM_TOL", "Grid", "resample"]

GAP_STEPS = 5.0      #: a step longer than this many median steps of a channel is a gap in it
UNIFORM_TOL = 0.01   #: time stamps are uniform when every step is within this fraction of the median


@dataclass
class Grid:
    """The result of :func:`resample`.

    Attributes
    ----------
    time : ndarray (T,)
        The grid [the channels' time unit]: uniform except where a channel has a gap.
    values : dict
        Channel name -> ndarray (T,) or (T, k) on the grid.
    notes : list of str
        What was done, one line per channel and one for the grid.
    """

    time: np.ndarray
    values: dict
    notes: list


def _steps(name: str, t: np.ndarray, where: str) -> np.ndarray:
    if t.ndim != 1 or t.size < 2:
        raise DataError(f"{where}: channel '{name}': its time base needs at least 2 samples in one dimension, "
                        f"got shape {t.shape}")
    bad = ~np.isfinite(t)
    if bad.any():
        raise DataError(f"{where}: channel '{name}': time value {int(np.argmax(bad))} is not a number")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise DataError(f"{where}: channel '{name}': its time does not increase at sample {i} ({t[i - 1]:.9g} "
                        f"then {t[i]:.9g}); each channel's time base must increase")
    return dt


def _quantum(x: np.ndarray) -> float | None:
    """The step of a coarsely quantised signal: it changes in fewer than half of its samples, always by a
    multiple of its smallest change; else None."""
    if x.size < 3:
        return None
    d = np.abs(np.diff(x))
    steps = d[d > 0]
    if not steps.size or steps.size >= 0.5 * d.size:
        return None
    q = float(steps.min())
    k = steps / q
    return q if np.all(np.abs(k - np.round(k)) <= 1e-3 * np.maximum(1.0, k)) else None


def _interp_channel(t: np.ndarray, x: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, str]:
    """One column onto the grid: rebuilt between its updates if held; nearest sample if coarsely quantised
    (its values stay on its steps); else linear between its samples."""
    fin = np.isfinite(x)
    span = (t >= grid[0]) & (t <= grid[-1])
    if int(span.sum()) == grid.size and np.array_equal(t[span], grid):
        return x[span].copy(), "its time stamps are the grid's (not interpolated)"
    res = detect_held(x, [(0, x.size)])
    q = _quantum(x[fin]) if res is None else None
    if res is not None:
        period, _ = res
        y = reconstruct_held(t, x, fin, [(0, x.size)], period)
        how = (f"sample-and-hold (a new value every {period:.3g} samples): rebuilt by linear interpolation "
               "between its updates, then linearly interpolated onto the grid")
    elif q is not None:
        changes = float(np.mean(np.diff(x[fin]) != 0))
        y = x
        how = (f"coarsely quantised (steps of {q:.3g}, a change in {100 * changes:.0f} % of its samples; not "
               "sample-and-hold): the nearest sample in time on the grid (at most half a step of its own "
               "away), so its values stay on its steps")
    else:
        y = x
        how = "linearly interpolated between its samples"
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return np.full(grid.size, np.nan), how
    if q is not None:
        tk, yk = t[ok], y[ok]
        j = np.clip(np.searchsorted(tk, grid), 1, tk.size - 1)
        out = np.where(grid - tk[j - 1] <= tk[j] - grid, yk[j - 1], yk[j])
    else:
        out = np.interp(grid, t[ok], y[ok])
    if not ok.all():  # a NaN sample stays NaN on the grid around it (the loader bridges or cuts it)
        nan_t = t[~ok]
        j = np.searchsorted(t, grid)
        lo, hi = t[np.clip(j - 1, 0, t.size - 1)], t[np.clip(j, 0, t.size - 1)]
        near = np.isin(lo, nan_t) | np.isin(hi, nan_t)
        out[near] = np.nan
        how += f"; {int((~ok).sum())} not-a-number samples left NaN"
    return out, how


def resample(channels: dict, where: str, unit: str = "s") -> Grid:
    """Put channels on their own time bases onto one uniform grid.

    Parameters
    ----------
    channels : dict
        Name -> ``(t, x)``: time stamps (T_i,), increasing, and values (T_i,) or (T_i, k).
    where : str
        The file or folder, for messages.
    unit : str
        Unit of the time stamps, for the notes.

    Returns
    -------
    Grid

    Raises
    ------
    DataError
        A time base that is not numeric or does not increase, values whose length is not the
        time base's, or channels that do not overlap in time.
    """
    if not channels:
        raise DataError(f"{where}: no channel to read")
    info = {}
    for name, (t, x) in channels.items():
        t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
        if t.ndim == 2 and t.shape[1] == 1:
            t = t[:, 0]
        if x.ndim == 2 and x.shape[1] == 1:
            x = x[:, 0]
        if x.ndim not in (1, 2) or x.shape[0] != t.size:
            raise DataError(f"{where}: channel '{name}': {x.shape[0] if x.ndim else 0} values for "
                            f"{t.size} time stamps (shape {x.shape}); they must match")
        dt = _steps(name, t, where)
        info[name] = (t, x, dt, float(np.median(dt)))
    lo = max(v[0][0] for v in info.values())
    hi = min(v[0][-1] for v in info.values())
    if not hi > lo:
        spans = ", ".join(f"{n} {v[0][0]:.6g}-{v[0][-1]:.6g} {unit}" for n, v in info.items())
        raise DataError(f"{where}: the channels do not overlap in time ({spans})")
    fastest = min(info, key=lambda n: info[n][3])
    t_f, _, dt_f, step = info[fastest]
    gaps = {n: v[2] > GAP_STEPS * v[3] for n, v in info.items()}
    regular = ~gaps[fastest]
    if np.all(np.abs(dt_f[regular] - step) <= UNIFORM_TOL * step):
        grid = t_f[(t_f >= lo) & (t_f <= hi)]
        how = f"the time stamps of {fastest}, the fastest channel (uniform within {100 * UNIFORM_TOL:g} %)"
    else:
        grid = lo + step * np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1)
        how = f"a uniform step of {step:.6g} {unit}, the median step of {fastest}, the fastest channel"
    inside = np.zeros(grid.size, dtype=bool)
    gap_text = []
    for n, (t, _, dt, _) in info.items():
        for j in np.flatnonzero(gaps[n]):
            a, b = t[j], t[j + 1]
            hit = (grid > a) & (grid < b)
            if a < hi and b > lo:
                inside |= hit
                what = f"{int(hit.sum())} grid points there are left out" if hit.any() else "no grid point there"
                gap_text.append(f"{n} has no sample for {b - a:.4g} {unit} (from {a:.6g} to {b:.6g} {unit}): "
                                f"{what} (the log is split there)")
    grid = grid[~inside]
    if grid.size < 2:
        raise DataError(f"{where}: fewer than 2 grid points are left where all channels have samples")
    values, notes = {}, []
    for n, (t, x, dt, med) in info.items():
        cols = x[:, None] if x.ndim == 1 else x
        done = [_interp_channel(t, cols[:, i], grid) for i in range(cols.shape[1])]
        values[n] = done[0][0] if x.ndim == 1 else np.column_stack([d[0] for d in done])
        hows = sorted({d[1] for d in done})
        if n == fastest and how.startswith("the time stamps"):
            hows = ["its own time stamps are the grid (not interpolated)"]
        cols_text = f", {cols.shape[1]} columns" if x.ndim == 2 else ""
        lost = [f"{a:.4g} {unit} at the start" for a in [lo - t[0]] if a > 0] + \
               [f"{b:.4g} {unit} at the end" for b in [t[-1] - hi] if b > 0]
        tail = f"; outside the common span: {' and '.join(lost)} left out" if lost else ""
        notes.append(f"channel '{n}': {t.size} samples at {1.0 / med:.4g} Hz (median step {med:.4g} {unit}, steps "
                     f"{dt.min():.3g} to {dt.max():.3g} {unit}){cols_text}; {'; '.join(hows)}{tail}")
    notes.append(f"grid: {grid.size} samples at {1.0 / step:.4g} Hz from {lo:.6g} to {hi:.6g} {unit} (the span all "
                 f"{len(info)} channels cover), {how}" + (f"; {len(gap_text)} gap(s): " + "; ".join(gap_text)
                                                          if gap_text else ""))
    return Grid(grid, values, notes)
