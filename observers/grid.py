"""The scheduling speed grid and linear interpolation over it.

Every observer is tabulated on a grid of speeds (:func:`speed_grid`) and its
matrices are interpolated linearly in speed at run time, vectorised over
runs: speeds ``(n,)`` -> matrices ``(n, ...)`` (:func:`weights` once, then
:func:`blend` per table; :func:`interpolate` does both).
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ConfigError
from vehicle_models.linear import MIN_SPEED

__all__ = ["DEFAULT_GRID", "speed_grid", "interpolate", "weights", "blend"]

#: Default scheduling grid: 3 to 70 m/s in 0.5 m/s steps (finer below REFINE_BELOW).
DEFAULT_GRID = (3.0, 70.0, 0.5)
REFINE_BELOW = 10.0


def speed_grid(speed_range=None, step: float = DEFAULT_GRID[2], margin: float = 0.0,
               refine_below: float = REFINE_BELOW) -> np.ndarray:
    """Scheduling speeds [m/s].

    Parameters
    ----------
    speed_range : (float, float), optional
        Lowest and highest speed of the scenario; default (3, 70) m/s.  The
        grid starts at ``lo - margin`` (at least the model's ``MIN_SPEED``)
        and its last point is ``>= hi + margin``.
    step : float
        Grid step [m/s] above ``refine_below``.
    margin : float
        Extra speed [m/s] added below ``lo`` and above ``hi``.
    refine_below : float
        Below this speed [m/s] the spacing is relative, ``step / refine_below`` of
        the speed (geometric grid, 0.15 m/s at 3 m/s by default), because the
        model's ``1/v_x`` terms change fastest there.  0 disables it.

    Returns
    -------
    ndarray (g,)
        Strictly increasing speeds [m/s], ``g >= 2``.

    Raises
    ------
    ConfigError
        ``lo > hi``, a non-finite bound, ``step <= 0``, or a range entirely
        below ``MIN_SPEED``.

    Examples
    --------
    >>> speed_grid((12.0, 14.0)).tolist()
    [12.0, 12.5, 13.0, 13.5, 14.0]
    """
    lo, hi = DEFAULT_GRID[:2] if speed_range is None else (float(speed_range[0]), float(speed_range[1]))
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ConfigError(f"speed_range: expected (low, high) with low <= high in m/s, got {speed_range!r}")
    if not step > 0:
        raise ConfigError(f"speed grid step must be > 0 m/s, got {step!r}")
    lo, hi = max(lo - margin, MIN_SPEED), hi + margin
    if lo > hi:
        raise ConfigError(f"speed_range: {speed_range!r} lies below the model's minimum speed {MIN_SPEED:g} m/s")
    parts = []
    if refine_below > 0 and lo < refine_below:
        top = min(hi, refine_below)
        ratio = 1.0 + step / refine_below
        num = max(int(np.ceil(np.log(top / lo) / np.log(ratio) - 1e-9)) + 1, 2)
        parts.append(np.geomspace(lo, top, num) if top > lo else np.array([lo]))
        lo = top
    if hi > lo or not parts:
        count = max(int(np.ceil((hi - lo) / step - 1e-9)) + 1, 2)
        parts.append(lo + step * np.arange(count))
    grid = np.unique(np.concatenate(parts))
    return grid if grid.size >= 2 else np.array([grid[0], grid[0] + step])


def interpolate(grid: np.ndarray, table: np.ndarray, speed, what: str = "observer") -> np.ndarray:
    """Linear interpolation of ``table`` (g, ...) at ``speed`` (n,) -> (n, ...).

    Parameters
    ----------
    grid : ndarray (g,)
        Increasing grid speeds [m/s].
    table : ndarray (g, ...)
        Values at the grid speeds.
    speed : float or array_like (n,)
        Speeds [m/s]; a scalar is treated as ``n = 1``.
    what : str
        Name of the table's owner, for the error message.

    Returns
    -------
    ndarray (n, ...)

    Raises
    ------
    ConfigError
        For a non-finite speed or one outside the grid (beyond a relative
        tolerance of 1e-9; no silent extrapolation: widen the observer's
        ``speed_range`` instead).

    Examples
    --------
    >>> interpolate(np.array([10.0, 20.0]), np.array([1.0, 3.0]), [12.5, 20.0]).tolist()
    [1.5, 3.0]
    """
    return blend(table, *weights(grid, speed, what))


def weights(grid: np.ndarray, speed, what: str = "observer") -> tuple[np.ndarray, np.ndarray]:
    """Grid interval and weight of each speed: the part of :func:`interpolate` shared by all tables.

    Parameters
    ----------
    grid : ndarray (g,)
        Increasing grid speeds [m/s].
    speed : float or array_like (n,)
        Speeds [m/s]; a scalar is treated as ``n = 1``.
    what : str
        Name of the table's owner, for the error message.

    Returns
    -------
    i : ndarray (n,) of int
        Index of the grid interval ``[grid[i], grid[i + 1]]``.
    w : ndarray (n,)
        Weight of ``grid[i + 1]`` (0 .. 1).

    Raises
    ------
    ConfigError
        As :func:`interpolate`.
    """
    speed = np.asarray(speed, dtype=float)
    if speed.ndim == 0:
        speed = speed[None]
    lo, hi = grid[0], grid[-1]
    tol = 1e-9 * max(1.0, hi)
    if np.any(~np.isfinite(speed)) or np.any(speed < lo - tol) or np.any(speed > hi + tol):
        bad = speed[~np.isfinite(speed) | (speed < lo - tol) | (speed > hi + tol)][0]
        raise ConfigError(
            f"{what}: speed {bad:.4g} m/s is outside the scheduling grid [{lo:g}, {hi:g}] m/s; "
            "widen the observer's speed_range"
        )
    s = np.clip(speed, lo, hi)
    i = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, grid.size - 2)
    return i, (s - grid[i]) / (grid[i + 1] - grid[i])


def blend(table: np.ndarray, i: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``table`` (g, ...) interpolated with the intervals and weights of :func:`weights` -> (n, ...).

    Parameters
    ----------
    table : ndarray (g, ...)
        Values at the grid speeds.
    i, w : ndarray (n,)
        From :func:`weights`.

    Returns
    -------
    ndarray (n, ...)
    """
    w = w.reshape(w.shape + (1,) * (table.ndim - 1))
    return (1.0 - w) * table[i] + w * table[i + 1]
