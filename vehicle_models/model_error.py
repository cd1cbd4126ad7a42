"""How well a vehicle's model matched a real car: the ``model_error:`` section of a vehicle file.

``diagbench fit`` and ``diagbench explain`` measure it on the calibration log and
write it into the vehicle file they produce
(:func:`diagbench.validation.model_error.measure_model_error`): per sensor signal,
the error of the model's prediction against the log, from *out-of-sample*
predictions (the model re-fitted on one fold of interleaved blocks, or of logs,
and scored on the other), by regime of lateral acceleration ``|a_y|`` and, where
the data cover it, of speed.  The robust diagnosis reads it
(:class:`observers.ekf.EKFBank`): its limits are wide where this car's model was
poor and narrow where it was good.

Section format (SI; units allowed, e.g. ``"0.2 deg/s"``)::

    model_error:
      source: explain on slalom.csv           # free text: what measured it
      method: out-of-sample, 2 folds of interleaved blocks
      cells:
        - abs_ay: [0.0, 2.0]                  # m/s^2, |a_y| band (null upper edge: no limit)
          speed: null                         # m/s band, or null: every speed of the band
          seconds: 31.2                       # measured time in the cell
          ay:        {mean: 0.01, std: 0.06, correlation_time: 0.12, p999: 0.21}
          yaw_rate:  {mean: 0.0, std: 0.0021, correlation_time: 0.25}
          roll_rate: {mean: 0.0, std: 0.0030, correlation_time: 0.08}

``mean`` and ``std`` are the mean and the standard deviation of
``measured - model`` in the cell, ``p999`` (optional) the 99.9th percentile of
its magnitude, ``correlation_time`` the lag [s] at which the residual's
autocorrelation falls below ``1/e``.  The diagnosis sizes the error by
:attr:`ErrorStat.sigma`, the root mean square (a bias is a model error too) or,
for a heavy-tailed error, ``p999 / 3.29``.  The measured residual includes the
sensor's noise.

Look-up (:meth:`ModelError.lookup`): a sample falls in the cell of its
``|a_y|`` band and speed band; without a speed cell there, the band's own cell
(``speed: null``).  Outside every band measured, it takes the nearest band
(between two, the larger of them) and is marked *not covered*: the calibration
log did not reach that regime.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.schema import check_keys
from diagbench.core.signals import SENSOR_DIMENSIONS, SENSORS
from diagbench.core.units import parse_quantity

__all__ = ["ErrorStat", "ModelErrorCell", "ModelError", "model_error_from_dict", "MODEL_ERROR_KEYS"]

#: the 99.9th percentile of |x| for a normal x, in standard deviations
TAIL_Z = 3.2905
#: keys of the ``model_error:`` section and of each cell
MODEL_ERROR_KEYS = ("source", "method", "cells")
CELL_KEYS = ("abs_ay", "speed", "seconds") + tuple(SENSORS)
STAT_KEYS = ("mean", "std", "correlation_time", "p999")


@dataclass(frozen=True)
class ErrorStat:
    """The model's error on one signal in one cell [SI].

    Parameters
    ----------
    mean, std : float
        Mean and standard deviation of ``measured - model``.
    correlation_time : float
        Lag [s] at which the error's autocorrelation falls below ``1/e``.
    p999 : float or None
        The 99.9th percentile of ``|measured - model|`` (None: not measured).
    """

    mean: float
    std: float
    correlation_time: float
    p999: float | None = None

    @property
    def rms(self) -> float:
        """Root mean square ``sqrt(mean^2 + std^2)``."""
        return float(np.hypot(self.mean, self.std))

    @property
    def sigma(self) -> float:
        """The error's size for a limit: ``max(rms, p999 / 3.29)``.

        3.29 is the 99.9th percentile of ``|x|`` for a normal ``x``: for a Gaussian error both
        agree; a heavy-tailed one (an IMU's vibration, spikes) is sized by its tail.
        """
        return float(max(self.rms, (self.p999 or 0.0) / TAIL_Z))


@dataclass(frozen=True)
class ModelErrorCell:
    """One regime of :class:`ModelError`.

    Parameters
    ----------
    abs_ay : (float, float)
        ``|a_y|`` band [m/s^2]; the upper edge may be ``inf``.
    speed : (float, float) or None
        Speed band [m/s]; None: every speed of the ``|a_y|`` band.
    seconds : float
        Time measured in the cell [s].
    stats : tuple of (str, ErrorStat)
        Signal (:data:`~diagbench.core.signals.SENSORS`) -> its error.
    """

    abs_ay: tuple
    speed: tuple | None
    seconds: float
    stats: tuple

    def stat(self, signal: str) -> ErrorStat:
        """The :class:`ErrorStat` of ``signal``."""
        return dict(self.stats)[signal]

    def to_dict(self) -> dict:
        """Plain SI mapping (the vehicle file's cell)."""
        def edge(x):
            return None if not np.isfinite(x) else round(float(x), 6)

        out = {"abs_ay": [edge(self.abs_ay[0]), edge(self.abs_ay[1])],
               "speed": None if self.speed is None else [edge(self.speed[0]), edge(self.speed[1])],
               "seconds": round(float(self.seconds), 3)}
        for s, st in self.stats:
            out[s] = {"mean": float(f"{st.mean:.6g}"), "std": float(f"{st.std:.6g}"),
                      "correlation_time": round(float(st.correlation_time), 4)}
            if st.p999 is not None:
                out[s]["p999"] = float(f"{st.p999:.6g}")
        return out


@dataclass(frozen=True)
class ModelError:
    """The ``model_error:`` section: the model's measured error by regime (module docstring).

    Parameters
    ----------
    cells : tuple of ModelErrorCell
        At least one band cell (``speed`` None) per ``|a_y|`` band measured.
    source, method : str
        What measured it, and how.
    """

    cells: tuple
    source: str = ""
    method: str = ""

    def bands(self) -> list:
        """The band cells (``speed`` None), by increasing ``|a_y|``."""
        return sorted((c for c in self.cells if c.speed is None), key=lambda c: c.abs_ay[0])

    @property
    def max_abs_ay(self) -> float:
        """The highest ``|a_y|`` band edge measured [m/s^2] (``inf`` for an open last band)."""
        return max(c.abs_ay[1] for c in self.bands())

    def lookup(self, signal: str, abs_ay, speed) -> tuple:
        """The model's error on ``signal`` at each ``(|a_y|, speed)``.

        Parameters
        ----------
        signal : str
            One of :data:`~diagbench.core.signals.SENSORS`.
        abs_ay, speed : array_like
            ``|a_y|`` [m/s^2] and speed [m/s], broadcast together.

        Returns
        -------
        sigma : ndarray
            The error's size [SI] (:attr:`ErrorStat.sigma`: its root mean square, or its tail's).
        correlation_time : ndarray
            [s].
        covered : ndarray of bool
            The sample lies in a measured band (module docstring).
        """
        a, v = np.broadcast_arrays(np.abs(np.asarray(abs_ay, float)), np.asarray(speed, float))
        bands = self.bands()
        rms = np.zeros(a.shape)
        tau = np.zeros(a.shape)
        covered = np.zeros(a.shape, bool)
        lo = np.array([c.abs_ay[0] for c in bands])
        hi = np.array([c.abs_ay[1] for c in bands])
        r_b = np.array([c.stat(signal).sigma for c in bands])
        t_b = np.array([c.stat(signal).correlation_time for c in bands])
        inside = (a[..., None] >= lo) & (a[..., None] < hi)  # (..., n_bands)
        covered = inside.any(axis=-1)
        k = np.argmax(inside, axis=-1)
        # outside every band: the nearest band below and above, the larger of the two
        below = np.clip(np.searchsorted(hi, a, side="right") - 1, 0, len(bands) - 1)
        above = np.clip(np.searchsorted(lo, a, side="right"), 0, len(bands) - 1)
        alt = np.where(r_b[above] > r_b[below], above, below)
        k = np.where(covered, k, alt)
        rms, tau = r_b[k], t_b[k]
        for c in self.cells:
            if c.speed is None:
                continue
            m = covered & (a >= c.abs_ay[0]) & (a < c.abs_ay[1]) & (v >= c.speed[0]) & (v < c.speed[1])
            rms = np.where(m, c.stat(signal).sigma, rms)
            tau = np.where(m, c.stat(signal).correlation_time, tau)
        return rms, tau, covered

    def to_dict(self) -> dict:
        """Plain SI mapping that :func:`model_error_from_dict` reads back."""
        return {"source": self.source, "method": self.method, "cells": [c.to_dict() for c in self.cells]}


def _range(raw, dim: str, where: str, allow_none: bool):
    if raw is None and allow_none:
        return None
    if not isinstance(raw, (list, tuple)) or len(raw) != 2:
        raise ConfigError(f"{where}: expected a band [low, high] (high may be null: no limit), got {raw!r}")
    lo = parse_quantity(raw[0], dim, f"{where}[0]")
    hi = np.inf if raw[1] is None else parse_quantity(raw[1], dim, f"{where}[1]")
    if not (np.isfinite(lo) and lo >= 0 and hi > lo):
        raise ConfigError(f"{where}: expected 0 <= low < high, got {raw!r}")
    return (float(lo), float(hi))


def _stat(raw, signal: str, where: str) -> ErrorStat:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping {{mean, std, correlation_time}}, got {raw!r}")
    check_keys(raw, STAT_KEYS, where)
    vals = {}
    for k in STAT_KEYS:
        if k not in raw:
            if k == "p999":
                continue
            raise ConfigError(f"{where}.{k}: missing required key")
        dim = "time" if k == "correlation_time" else SENSOR_DIMENSIONS[signal]
        vals[k] = float(parse_quantity(raw[k], dim, f"{where}.{k}"))
        if not np.isfinite(vals[k]) or (k != "mean" and vals[k] < 0):
            raise ConfigError(f"{where}.{k}: expected a finite value" + (" >= 0" if k != "mean" else "")
                              + f", got {raw[k]!r}")
    return ErrorStat(**vals)


def _cell(raw, where: str) -> ModelErrorCell:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping (abs_ay, speed, seconds, {', '.join(SENSORS)})")
    check_keys(raw, CELL_KEYS, where)
    for k in ("abs_ay", "seconds") + tuple(SENSORS):
        if k not in raw:
            raise ConfigError(f"{where}.{k}: missing required key")
    seconds = float(parse_quantity(raw["seconds"], "time", f"{where}.seconds"))
    if not (np.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"{where}.seconds: expected a time > 0, got {raw['seconds']!r}")
    return ModelErrorCell(abs_ay=_range(raw["abs_ay"], "acceleration", f"{where}.abs_ay", False),
                          speed=_range(raw.get("speed"), "speed", f"{where}.speed", True), seconds=seconds,
                          stats=tuple((s, _stat(raw[s], s, f"{where}.{s}")) for s in SENSORS))


def model_error_from_dict(data, where: str = "vehicle.model_error") -> ModelError | None:
    """Read a ``model_error:`` section (strictly validated).

    Parameters
    ----------
    data : mapping or None
        The section (module docstring); None: no section.
    where : str
        Location for error messages.

    Returns
    -------
    ModelError or None

    Raises
    ------
    ConfigError
        Unknown or missing key, a bad band or value, a speed cell outside a band, or no band cell.
    """
    if data is None:
        return None
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping with {', '.join(MODEL_ERROR_KEYS)}")
    check_keys(data, MODEL_ERROR_KEYS, where)
    raw = data.get("cells")
    if not isinstance(raw, (list, tuple)) or not raw:
        raise ConfigError(f"{where}.cells: expected a non-empty list of cells")
    cells = tuple(_cell(c, f"{where}.cells[{i}]") for i, c in enumerate(raw))
    bands = [c for c in cells if c.speed is None]
    if not bands:
        raise ConfigError(f"{where}.cells: expected at least one band cell (speed: null)")
    for i, c in enumerate(cells):
        if c.speed is not None and not any(b.abs_ay == c.abs_ay for b in bands):
            raise ConfigError(f"{where}.cells[{i}].abs_ay: a speed cell needs its band's own cell (speed: null) "
                              f"with the same abs_ay {list(c.abs_ay)}")
    edges = sorted(b.abs_ay for b in bands)
    for (a0, a1), (b0, _) in zip(edges, edges[1:]):
        if b0 < a1:
            raise ConfigError(f"{where}.cells: the abs_ay bands [{a0:g}, {a1:g}] and [{b0:g}, ...] overlap")
    return ModelError(cells=cells, source=str(data.get("source") or ""), method=str(data.get("method") or ""))
